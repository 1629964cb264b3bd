//! The pose-dependent droop of one bending axis: the part of its measured angle that is even
//! in the bend.
//!
//! A section held horizontal sags under its own weight, by `y0` straight (the zero offset of
//! the hysteresis models). Bending it in either plane shortens its horizontal reach and so
//! the moment its weight applies, and the sag changes with the square of the bend:
//!
//! ```text
//! y_k = y0 + (hysteresis of x_k) + q_ap x_ap^2 + q_rl x_rl^2
//! ```
//!
//! for axis `k`, `x` the bend `[ap, rl]` (rad, in the layout's frame, as the compensators
//! see it: [`crate::control`]) and `q` (rad of offset per rad^2 of bend,
//! `1/rad`). Calibration measures `q` from the angle the idle axis shows while the other axis
//! sweeps, and the fitted compensator subtracts the droop from the desired angle before it
//! inverts the hysteresis.

use postcard_schema::Schema;
use serde::{Deserialize, Serialize};

use crate::hysteresis::HysteresisError;

/// Largest `|q|` accepted (1/rad): about 14 times the default bench plant's 0.036.
pub const MAX_DROOP_PER_RAD: f64 = 0.5;

/// Largest droop correction applied (rad), so a bend near the envelope cannot throw the
/// command far.
pub const MAX_DROOP_RAD: f64 = 0.35;

/// One axis's droop coefficients (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, Schema)]
pub struct Droop {
    /// `q_ap`: offset per squared AP bend (1/rad). Single precision (the fit's own error is
    /// a few per cent), so the largest calibration fits in one frame.
    pub per_rad_ap: f32,
    /// `q_rl`: offset per squared RL bend (1/rad).
    pub per_rad_rl: f32,
}

impl Droop {
    /// No droop.
    pub const NONE: Self = Self {
        per_rad_ap: 0.0,
        per_rad_rl: 0.0,
    };

    /// Checks that both coefficients are finite and within [`MAX_DROOP_PER_RAD`].
    pub fn validate(&self) -> Result<(), HysteresisError> {
        for (name, v) in [
            ("droop_per_rad_ap", f64::from(self.per_rad_ap)),
            ("droop_per_rad_rl", f64::from(self.per_rad_rl)),
        ] {
            if !v.is_finite() {
                return Err(HysteresisError::NonFinite(name));
            }
            if v.abs() > MAX_DROOP_PER_RAD {
                return Err(HysteresisError::Invalid(name));
            }
        }
        Ok(())
    }

    /// The droop (rad) at the bend `[ap, rl]` (rad): `q_ap x_ap^2 + q_rl x_rl^2`, within
    /// `+-MAX_DROOP_RAD`; 0 for a non-finite bend.
    pub fn at(&self, bend: [f64; 2]) -> f64 {
        let d = f64::from(self.per_rad_ap) * bend[0] * bend[0]
            + f64::from(self.per_rad_rl) * bend[1] * bend[1];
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
    fn the_droop_is_even_in_each_axis_and_additive() {
        let d = Droop {
            per_rad_ap: 0.02,
            per_rad_rl: -0.03,
        };
        for x in [0.1, 0.5, 1.0] {
            assert_eq!(d.at([x, 0.0]), d.at([-x, 0.0]));
            assert_eq!(d.at([0.0, x]), d.at([0.0, -x]));
            let sum = d.at([x, 0.0]) + d.at([0.0, x]);
            assert!((d.at([x, x]) - sum).abs() < 1e-12);
        }
        assert!((d.at([0.0, 1.0]) + 0.03).abs() < 1e-8);
        assert_eq!(d.at([0.0, 0.0]), 0.0);
    }

    #[test]
    fn the_droop_is_bounded_and_non_finite_input_gives_none() {
        let d = Droop {
            per_rad_ap: MAX_DROOP_PER_RAD as f32,
            per_rad_rl: 0.0,
        };
        assert_eq!(d.at([3.0, 0.0]), MAX_DROOP_RAD);
        assert_eq!(d.at([f64::NAN, 0.0]), 0.0);
        assert_eq!(d.at([f64::INFINITY, 0.0]), 0.0);
        for bad in [f32::NAN, 0.6, -0.6] {
            let e = Droop {
                per_rad_ap: 0.0,
                per_rad_rl: bad,
            };
            assert!(e.validate().is_err());
        }
        assert!(Droop::NONE.validate().is_ok());
    }
}
