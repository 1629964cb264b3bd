//! The pose-dependent offset of one bending axis in the other axis's bend: its droop (the
//! part even in that bend) and its coupling (the part linear in it).
//!
//! A section held horizontal sags under its own weight, by `y0` straight (the zero offset of
//! the hysteresis models). Bending it in the other plane shortens its horizontal reach and so
//! the moment its weight applies, and the sag changes with the square of that bend. A part
//! linear in that bend is a coupling no rotation of the layout explains (on the default plant
//! RL couples into AP by about 0.012, with or without gravity, and AP into RL by none):
//!
//! ```text
//! y_k = y0 + (hysteresis of x_k) + q x_j^2 + b x_j
//! ```
//!
//! for axis `k` and the other axis `j`, `x` the bend `[ap, rl]` (rad, in the layout's frame,
//! as the compensators see it: [`crate::control`]), `q` (rad of offset per rad^2 of bend,
//! `1/rad`) and `b` (rad per rad, the coupling a rotation of the layout does not explain).
//! The axis's own bend enters only through its hysteresis: the data show no consistent even
//! term there. Calibration measures `q` and `b` from the angle the idle axis shows while the
//! other axis sweeps, and the fitted compensator subtracts them from the desired angle before
//! it inverts the hysteresis.

use postcard_schema::Schema;
use serde::{Deserialize, Serialize};

use crate::geometry::Axis;
use crate::hysteresis::HysteresisError;

/// Largest `|q|` accepted (1/rad): about 14 times the default bench plant's 0.036.
pub const MAX_DROOP_PER_RAD: f64 = 0.5;

/// Largest `|b|` accepted (rad per rad): a coupling of 0.2 is a layout turned by 11 degrees,
/// which the layout's rotation, not this term, is for.
pub const MAX_COUPLING: f64 = 0.2;

/// Largest droop correction applied (rad), so a bend near the envelope cannot throw the
/// command far.
pub const MAX_DROOP_RAD: f64 = 0.35;

/// One axis's offset in the other axis's bend (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, Schema)]
pub struct Droop {
    /// `q`: offset per squared radian of the other axis's bend (1/rad). Single precision (the
    /// fit's own error is a few per cent), so the largest calibration fits in one frame.
    pub quadratic: f32,
    /// `b`: offset per radian of the other axis's bend (rad/rad).
    pub linear: f32,
}

impl Droop {
    /// No droop.
    pub const NONE: Self = Self {
        quadratic: 0.0,
        linear: 0.0,
    };

    /// Checks that both coefficients are finite, `q` within [`MAX_DROOP_PER_RAD`] and `b`
    /// within [`MAX_COUPLING`].
    pub fn validate(&self) -> Result<(), HysteresisError> {
        for (name, v, limit) in [
            ("droop_quadratic", self.quadratic, MAX_DROOP_PER_RAD),
            ("droop_linear", self.linear, MAX_COUPLING),
        ] {
            let v = f64::from(v);
            if !v.is_finite() {
                return Err(HysteresisError::NonFinite(name));
            }
            if v.abs() > limit {
                return Err(HysteresisError::Invalid(name));
            }
        }
        Ok(())
    }

    /// The offset (rad) of `axis` at the bend `[ap, rl]` (rad): `q x_j^2 + b x_j`, `x_j` the
    /// other axis's bend, within `+-MAX_DROOP_RAD`; 0 for a non-finite bend.
    pub fn at(&self, bend: [f64; 2], axis: Axis) -> f64 {
        let x = match axis {
            Axis::Ap => bend[1],
            Axis::Rl => bend[0],
        };
        let d = (f64::from(self.quadratic) * x + f64::from(self.linear)) * x;
        if d.is_finite() {
            d.clamp(-MAX_DROOP_RAD, MAX_DROOP_RAD)
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_droop_is_even_and_the_coupling_odd_in_the_other_axis_only() {
        let d = Droop {
            quadratic: 0.03,
            linear: 0.01,
        };
        for x in [0.1, 0.5, 1.0] {
            // AP's offset in RL's bend; AP's own bend does not enter.
            let (up, down) = (d.at([0.2, x], Axis::Ap), d.at([-0.7, -x], Axis::Ap));
            assert!((0.5 * (up + down) - 0.03 * x * x).abs() < 1e-9);
            assert!((0.5 * (up - down) - 0.01 * x).abs() < 1e-9);
            // The same coefficients on RL act on AP's bend.
            assert_eq!(d.at([x, 0.4], Axis::Rl), d.at([x, -0.1], Axis::Rl));
            assert!((d.at([x, 0.0], Axis::Rl) - (0.03 * x * x + 0.01 * x)).abs() < 1e-9);
        }
        assert_eq!(d.at([0.3, 0.0], Axis::Ap), 0.0);
    }

    #[test]
    fn the_droop_is_bounded_and_non_finite_input_gives_none() {
        let d = Droop {
            quadratic: MAX_DROOP_PER_RAD as f32,
            linear: 0.0,
        };
        assert_eq!(d.at([3.0, 0.0], Axis::Rl), MAX_DROOP_RAD);
        assert_eq!(d.at([f64::NAN, 0.0], Axis::Rl), 0.0);
        assert_eq!(d.at([0.0, f64::INFINITY], Axis::Ap), 0.0);
        for bad in [f32::NAN, 0.6, -0.6] {
            let e = Droop {
                quadratic: bad,
                ..Droop::NONE
            };
            assert!(e.validate().is_err());
        }
        for bad in [f32::NAN, 0.21, -0.21] {
            let e = Droop {
                linear: bad,
                ..Droop::NONE
            };
            assert!(e.validate().is_err());
        }
        assert!(Droop::NONE.validate().is_ok());
    }
}
