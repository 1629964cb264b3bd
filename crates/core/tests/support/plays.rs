//! A generalized play shaped as the default plant's loop, with every knot in use (the largest
//! a calibration sends), shared by the tests and the benchmarks.
#![allow(dead_code)]

use zeroslack_core::generalized_play::{GeneralizedPlay, MAX_KNOTS};

/// Knots over +-1.6 rad; each edge rises with slope 1.3 where the pulled tendon releases
/// (the falling edge above zero, the rising one below) and 0.9 where it pulls, with a band of
/// +-0.1 rad at zero.
pub fn sheath_play() -> GeneralizedPlay {
    let mut g = GeneralizedPlay {
        first_knot_rad: -1.6,
        knot_step_rad: 3.2 / (MAX_KNOTS - 1) as f32,
        count: MAX_KNOTS as u8,
        rising_rad: [0.0; MAX_KNOTS],
        falling_rad: [0.0; MAX_KNOTS],
        rate_lag_s: 0.003,
        narrowing_per_rad2: 0.5,
    };
    for j in 0..MAX_KNOTS {
        let x = g.knot(j) as f32;
        g.rising_rad[j] = 0.9 * x - 0.1 + if x < 0.0 { 0.4 * x } else { 0.0 };
        g.falling_rad[j] = 0.9 * x + 0.1 + if x > 0.0 { 0.4 * x } else { 0.0 };
    }
    g
}
