//! Rounding of floats as they are written to JSON, to keep logs small.
//!
//! A float that keeps all 17 significant digits costs about 7 bytes even after zstd, because
//! its low digits are noise. Each field is therefore rounded to a fixed number of decimals at
//! serialization, to a step far below what the instruments resolve:
//!
//! | step   | used for                                  | vs. the instrument           |
//! |--------|-------------------------------------------|------------------------------|
//! | 1e-4   | degrees, millimetres, newtons, seconds    | EM tracker: 0.3 deg, 0.5 mm  |
//! | 1e-6   | quaternion components, metres (3D view)   | 1e-6 rad, 1 um               |
//!
//! So the worst precision lost is half a step: 5e-5 deg, 5e-5 mm, 5e-5 N, 0.5 um in the 3D
//! view. The rounded value is the nearest `f64` to a decimal with at most that many digits,
//! which `serde_json` prints in its shortest form (`12.3457`).
//!
//! JSON cannot hold NaN or infinity: a non-finite value is an encoding error naming the field
//! path, never a silent `null`.

use serde::Serializer;
use serde::ser::{Error, SerializeSeq};

/// Decimals: 1e-4 steps.
pub const SCALE_E4: f64 = 1e4;
/// Decimals: 1e-6 steps.
pub const SCALE_E6: f64 = 1e6;

/// `v` rounded to a multiple of `1 / scale` (half away from zero).
pub fn round_to(v: f64, scale: f64) -> f64 {
    (v * scale).round() / scale
}

fn finite<E: Error>(v: f64) -> Result<f64, E> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(E::custom(format_args!("non-finite value {v}")))
    }
}

fn scalar<S: Serializer>(v: f64, scale: f64, s: S) -> Result<S::Ok, S::Error> {
    let v = finite::<S::Error>(v)?;
    s.serialize_f64(round_to(v, scale))
}

fn seq<S: Serializer>(v: &[f64], scale: f64, s: S) -> Result<S::Ok, S::Error> {
    let mut out = s.serialize_seq(Some(v.len()))?;
    for x in v {
        let x = finite::<S::Error>(*x)?;
        out.serialize_element(&round_to(x, scale))?;
    }
    out.end()
}

/// A float rounded to 1e-4.
pub fn e4<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    scalar(*v, SCALE_E4, s)
}

/// A float rounded to 1e-6.
pub fn e6<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    scalar(*v, SCALE_E6, s)
}

/// A list of floats, each rounded to 1e-4.
pub fn e4_seq<S: Serializer, T: AsRef<[f64]>>(v: &T, s: S) -> Result<S::Ok, S::Error> {
    seq(v.as_ref(), SCALE_E4, s)
}

/// A list of floats, each rounded to 1e-6.
pub fn e6_seq<S: Serializer, T: AsRef<[f64]>>(v: &T, s: S) -> Result<S::Ok, S::Error> {
    seq(v.as_ref(), SCALE_E6, s)
}

/// A float written in full (17 significant digits), still refused when non-finite.
pub fn full<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    let v = finite::<S::Error>(*v)?;
    s.serialize_f64(v)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[derive(serde::Serialize)]
    struct T {
        #[serde(serialize_with = "e4")]
        a: f64,
        #[serde(serialize_with = "e6_seq")]
        b: [f64; 2],
        #[serde(serialize_with = "e4_seq")]
        c: Vec<f64>,
    }

    #[test]
    fn prints_short_decimals() {
        let t = T {
            a: 12.345_678_9,
            b: [0.123_456_789, -1e-9],
            c: vec![1.0, 2.000_049],
        };
        let s = serde_json::to_string(&t).unwrap();
        assert_eq!(s, r#"{"a":12.3457,"b":[0.123457,-0.0],"c":[1.0,2.0]}"#);
    }

    #[test]
    fn refuses_non_finite() {
        let t = T {
            a: f64::NAN,
            b: [0.0; 2],
            c: vec![],
        };
        let e = serde_json::to_string(&t).unwrap_err();
        assert!(e.to_string().contains("non-finite"), "{e}");
        let t = T {
            a: 0.0,
            b: [0.0, f64::INFINITY],
            c: vec![],
        };
        assert!(serde_json::to_string(&t).is_err());
    }

    #[test]
    fn error_is_at_most_half_a_step() {
        for i in 0..10_000 {
            let v = (i as f64) * 0.001_234_567 - 6.0;
            assert!((round_to(v, SCALE_E4) - v).abs() <= 0.5e-4 + 1e-12);
        }
    }
}
