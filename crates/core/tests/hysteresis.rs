//! Properties of the Prandtl-Ishlinskii model, the generalized play and their inverse
//! compensators: the inverse composed with the model is the identity (both ways for the PI
//! model, rate-dependent or not), the models are monotone, and the compensators never panic
//! and stay bounded in size and time.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

#[path = "support/plays.rs"]
mod plays;

use proptest::prelude::*;
use zeroslack_core::compensate::{
    AnyCompensator, Compensator, CompensatorConfig, CompensatorError, GeneralizedInverse, PiInverse,
};
use zeroslack_core::generalized_play::{GeneralizedPlay, GeneralizedState, MAX_KNOTS};
use zeroslack_core::hysteresis::{AxisHysteresis, Backlash, MAX_PLAYS, PiModel};
use zeroslack_core::params::{CatheterParams, ParamError};

/// A valid model: `n` plays with increasing thresholds (rad) and non-negative weights.
fn model() -> impl Strategy<Value = PiModel> {
    (
        0..=MAX_PLAYS,
        prop::collection::vec((0.005f64..0.3, 0.0f64..2.0), MAX_PLAYS),
        0.02f64..2.0,
        -0.2f64..0.2,
        0.0f64..0.2,
    )
        .prop_map(|(n, plays, w0, offset, c)| {
            let mut m = PiModel::identity();
            m.linear = w0;
            m.offset_rad = offset;
            m.rate_lag_s = c;
            m.count = n as u8;
            let mut r = 0.0;
            for (i, (dr, w)) in plays.into_iter().take(n).enumerate() {
                r += dr;
                m.thresholds_rad[i] = r;
                m.weights[i] = w;
            }
            m
        })
}

/// A valid generalized play: a centre line of slopes 0.3-2 and a band whose half-width
/// `h0 + k |x - mid|` grows away from the middle of the knots, so the edges rise with slopes of
/// at least 0.05 and do not cross past the ends.
fn generalized() -> impl Strategy<Value = GeneralizedPlay> {
    (
        2..=MAX_KNOTS,
        prop::collection::vec(0.3f64..2.0, MAX_KNOTS),
        0.05f64..0.5,
        -0.5f64..0.5,
        0.0f64..0.3,
        0.0f64..0.25,
        -0.2f64..0.2,
        0.0f64..0.2,
    )
        .prop_map(|(n, slopes, d, first, h0, k, offset, c)| {
            let first = first - 0.5 * d * (n - 1) as f64;
            let mut m = GeneralizedPlay {
                first_knot_rad: first as f32,
                knot_step_rad: d as f32,
                count: n as u8,
                rising_rad: [0.0; MAX_KNOTS],
                falling_rad: [0.0; MAX_KNOTS],
                rate_lag_s: c as f32,
                narrowing_per_rad2: 0.0,
            };
            let mid =
                f64::from(m.knot_step_rad) * 0.5 * (n - 1) as f64 + f64::from(m.first_knot_rad);
            let mut centre = offset;
            for (j, slope) in slopes.iter().enumerate().take(n) {
                if j > 0 {
                    centre += slope * f64::from(m.knot_step_rad);
                }
                let h = h0 + k * (m.knot(j) - mid).abs();
                m.rising_rad[j] = (centre - h) as f32;
                m.falling_rad[j] = (centre + h) as f32;
            }
            m
        })
        .prop_filter("valid after rounding to f32", |m| m.validate().is_ok())
}

/// A bounded random walk of angles (rad) with a reference rate (rad/s) per step.
fn signal() -> impl Strategy<Value = Vec<(f64, f64)>> {
    prop::collection::vec((-0.2f64..0.2, -3.0f64..3.0), 1..400).prop_map(|steps| {
        let mut x = 0.0f64;
        steps
            .into_iter()
            .map(|(dx, s)| {
                x = (x + dx).clamp(-2.5, 2.5);
                (x, s)
            })
            .collect()
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn inverse_after_model_is_the_identity(m in model(), xs in signal()) {
        let mut op = m.operator().unwrap();
        let mut inv = m.inverse().unwrap();
        for (x, v) in xs {
            let y = m.output(&mut op, x, v);
            let back = m.invert(&mut inv, y, v);
            prop_assert!((back - x).abs() < 1e-9 * (1.0 + x.abs()), "{x} -> {y} -> {back}");
        }
    }

    #[test]
    fn model_after_inverse_is_the_identity(m in model(), ys in signal()) {
        // Every angle is in the range of the model (w0 > 0), so the other composition holds too.
        let mut op = m.operator().unwrap();
        let mut inv = m.inverse().unwrap();
        for (y, v) in ys {
            let x = m.invert(&mut inv, y, v);
            let again = m.output(&mut op, x, v);
            prop_assert!((again - y).abs() < 1e-9 * (1.0 + y.abs()), "{y} -> {x} -> {again}");
        }
    }

    #[test]
    fn non_negative_weights_make_the_model_monotone(m in model(), xs in signal()) {
        // Along any monotone stretch of the input the output moves the same way.
        let mut op = m.operator().unwrap();
        let mut last: Option<(f64, f64)> = None;
        for (x, _) in xs {
            let y = m.output(&mut op, x, 0.0);
            if let Some((lx, ly)) = last {
                prop_assert!((y - ly) * (x - lx) >= -1e-12, "x {lx} -> {x}, y {ly} -> {y}");
            }
            last = Some((x, y));
        }
    }

    #[test]
    fn the_compensator_composed_with_the_model_tracks_the_desired_angle(
        m in model(), xs in signal(), dt in 1e-4f64..0.05,
    ) {
        // The compensator estimates the rate from the desired angle; the model here is driven
        // with the same rate, as the calibration fits it.
        let mut comp = PiInverse::new(&m).unwrap();
        let mut op = m.operator().unwrap();
        let mut last = None::<f64>;
        for (d, _) in xs {
            let commanded = comp.compensate(d, dt);
            let rate = last.map_or(0.0, |l| (d - l) / dt);
            last = Some(d);
            let y = m.output(&mut op, commanded, rate);
            prop_assert!((y - d).abs() < 1e-9 * (1.0 + d.abs()), "{d} -> {commanded} -> {y}");
        }
    }

    #[test]
    fn any_input_is_survived(m in model(), xs in prop::collection::vec(any::<f64>(), 1..64),
                             dts in prop::collection::vec(any::<f64>(), 64)) {
        let mut comp = PiInverse::new(&m).unwrap();
        for (x, dt) in xs.iter().zip(dts.iter()) {
            let out = comp.compensate(*x, *dt);
            if x.is_finite() && x.abs() < 1e6 && dt.is_finite() {
                prop_assert!(out.is_finite(), "{x} {dt} -> {out}");
            }
        }
    }

    #[test]
    fn the_generalized_play_after_its_inverse_is_the_identity(
        m in generalized(), ys in signal(),
    ) {
        let mut inv = m.holding(0.0, 0.0, 0.0);
        let mut fwd = m.holding(0.0, 0.0, 0.0);
        for (y, v) in ys {
            let x = m.invert(&mut inv, y, v);
            let again = m.output(&mut fwd, x, v);
            // The lag is clamped alike both ways, so the composition is exact to rounding.
            prop_assert!((again - y).abs() < 1e-6 * (1.0 + y.abs()), "{y} -> {x} -> {again}");
        }
    }

    #[test]
    fn the_generalized_play_is_monotone(m in generalized(), xs in signal()) {
        let mut s = GeneralizedState::default();
        let mut last: Option<(f64, f64)> = None;
        for (x, _) in xs {
            let y = m.output(&mut s, x, 0.0);
            if let Some((lx, ly)) = last {
                prop_assert!((y - ly) * (x - lx) >= -1e-12, "x {lx} -> {x}, y {ly} -> {y}");
            }
            last = Some((x, y));
        }
    }

    #[test]
    fn the_generalized_inverse_survives_any_input(
        m in generalized(),
        xs in prop::collection::vec(any::<f64>(), 1..64),
        dts in prop::collection::vec(any::<f64>(), 64),
        start in any::<f64>(),
    ) {
        let h = AxisHysteresis { generalized: Some(m), ..AxisHysteresis::default() };
        let mut any = AnyCompensator::for_axis(&CompensatorConfig::Fitted, &h).unwrap();
        any.start_at(start);
        let mut comp = GeneralizedInverse::new(&m).unwrap();
        for (x, dt) in xs.iter().zip(dts.iter()) {
            let out = comp.compensate(*x, *dt);
            let out_any = any.compensate(*x, *dt);
            if x.is_finite() && x.abs() < 1e6 && dt.is_finite() {
                prop_assert!(out.is_finite() && out_any.is_finite(), "{x} {dt} -> {out}");
            }
        }
    }

    #[test]
    fn invalid_generalized_plays_are_refused(m in generalized(), which in 0..5usize, j in 0..MAX_KNOTS) {
        let mut bad = m;
        let j = j % usize::from(m.count);
        match which {
            0 => bad.count = MAX_KNOTS as u8 + 1,
            1 => bad.knot_step_rad = -bad.knot_step_rad,
            2 => bad.rising_rad[j] = f32::NAN,
            // Edges that cross.
            3 => bad.rising_rad[j] = bad.falling_rad[j] + 0.1,
            _ => bad.rate_lag_s = -1.0,
        }
        let mut p = CatheterParams::<4>::default();
        p.hysteresis[0].generalized = Some(bad);
        prop_assert!(matches!(p.validate(), Err(ParamError::Hysteresis(0, _))));
        prop_assert_eq!(GeneralizedInverse::new(&bad).err(), Some(CompensatorError("model")));
    }

    #[test]
    fn invalid_models_are_refused_by_the_calibration(m in model(), which in 0..4usize) {
        let mut bad = m;
        match which {
            0 => bad.linear = -bad.linear,
            1 => bad.rate_lag_s = f64::NAN,
            2 => bad.count = MAX_PLAYS as u8 + 1,
            _ => bad.offset_rad = f64::INFINITY,
        }
        let mut p = CatheterParams::<4>::default();
        p.hysteresis[1].model = Some(bad);
        prop_assert!(matches!(p.validate(), Err(ParamError::Hysteresis(1, _))));
        prop_assert_eq!(PiInverse::new(&bad).err(), Some(CompensatorError("model")));
    }
}

#[test]
fn the_compensator_is_small_and_fixed_in_size() {
    // No heap: everything lives in the value; its size bounds the memory and, with MAX_PLAYS
    // play updates per call, the time.
    assert!(core::mem::size_of::<AnyCompensator>() <= 512);
    assert!(core::mem::size_of::<CatheterParams<4>>() <= 1024);
}

#[test]
fn the_control_step_builds_each_axis_from_its_own_calibration() {
    let mut p = CatheterParams::<4>::default();
    let mut m = PiModel::identity();
    m.count = 1;
    m.thresholds_rad[0] = 0.1;
    m.weights[0] = 1.0;
    p.hysteresis[0] = AxisHysteresis {
        backlash: Some(Backlash {
            rising_rad: 0.1,
            falling_rad: 0.05,
        }),
        model: Some(m),
        envelope: None,
        generalized: None,
        droop: None,
    };
    // Only AP is calibrated: the calibrated compensators name what RL lacks.
    let e = zeroslack_core::ControlStep::new(p, &CompensatorConfig::Fitted).unwrap_err();
    assert!(e.to_string().contains("model"), "{e}");
    p.hysteresis[1] = p.hysteresis[0];
    assert!(zeroslack_core::ControlStep::new(p, &CompensatorConfig::Fitted).is_ok());
    let measured = CompensatorConfig::Measured {
        deadband: 0.0,
        ramp_s: 0.0,
    };
    assert!(zeroslack_core::ControlStep::new(p, &measured).is_ok());
}

#[test]
fn a_four_tendon_calibration_with_full_models_fits_in_one_frame() {
    let mut m = PiModel::identity();
    m.count = MAX_PLAYS as u8;
    for i in 0..MAX_PLAYS {
        m.thresholds_rad[i] = 0.01 * (i + 1) as f64;
        m.weights[i] = 0.1;
    }
    // Calibration sends one fitted model per axis; each of the largest two on both axes.
    let g = plays::sheath_play();
    g.validate().unwrap();
    for (model, generalized) in [(Some(m), None), (None, Some(g))] {
        let h = AxisHysteresis {
            backlash: Some(Backlash {
                rising_rad: 0.1,
                falling_rad: 0.1,
            }),
            model,
            envelope: None,
            generalized,
            droop: Some(zeroslack_core::droop::Droop {
                quadratic: 0.02,
                linear: 0.03,
            }),
        };
        let p = CatheterParams::<4> {
            hysteresis: [h, h],
            ..CatheterParams::default()
        };
        let msg = zeroslack_core::protocol::HostMsg::load_calibration(&p).unwrap();
        let mut buf = [0u8; zeroslack_core::protocol::frame::MAX_FRAME];
        let enc = zeroslack_core::protocol::encode_frame(1, &msg, &mut buf);
        let mut raw = [0u8; 1024];
        let payload = postcard::to_slice(&msg, &mut raw).map(|v| v.len());
        assert!(
            enc.is_ok(),
            "{enc:?}: payload {payload:?} of {}",
            zeroslack_core::protocol::frame::MAX_PAYLOAD
        );
        let zeroslack_core::protocol::HostMsg::LoadCalibration { cal, checksum } = msg else {
            panic!()
        };
        assert!(cal.verify(checksum));
        assert_eq!(cal.to_params::<4>().unwrap(), p);
    }
}
