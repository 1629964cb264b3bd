//! Which droop of the idle axis the fitted compensator removes, and the frame its linear
//! term is stated in ([`zeroslack_core::droop`]).

use zeroslack_core::droop::Droop;
use zeroslack_core::geometry::Axis;

use super::identify::DroopFit;

/// The smallest droop corrected (rad), at the calibration's amplitude: the accuracy the
/// fitted compensator aims at (1 degree).
const MIN_DROOP_RAD: f64 = 1.0 * std::f64::consts::PI / 180.0;

/// The largest rotation update (rad) after which the droop the iteration measured is applied:
/// 3 degrees.
const MAX_DROOP_ROTATION_RAD: f64 = 3.0 * std::f64::consts::PI / 180.0;

/// The droop the compensator applies on an axis whose idle runs fitted `fit`, with the
/// linear term `linear` (rad/rad, [`droop_linear`]): both where the offset they remove at the
/// calibration's `amplitude` (rad), `|q| A^2 + |b| A`, reaches [`MIN_DROOP_RAD`] and the
/// layout the runs had was within [`MAX_DROOP_ROTATION_RAD`] of the identified one (`dphi`,
/// the iteration's rotation update), else none.
///
/// A smaller droop is not worth correcting: removing it drives the idle axis's inverse to its
/// play's edge and back every half cycle of the other axis (about 13 degrees of command swing
/// on the default plant), which costs more than the droop. Under a layout still rotated, the
/// other axis couples into the idle one by a slope that differs between bending one way and
/// the other (the sheath passes a pulled tendon's tension differently from a released one's),
/// which is even in the bend too, and the rotation update changes it.
pub(super) fn applied_droop(fit: &DroopFit, linear: f64, amplitude: f64, dphi: f64) -> Droop {
    let removed = fit.q.abs() * amplitude * amplitude + linear.abs() * amplitude;
    if removed >= MIN_DROOP_RAD && dphi.abs() <= MAX_DROOP_ROTATION_RAD {
        Droop {
            quadratic: fit.q as f32,
            linear: linear as f32,
        }
    } else {
        Droop::NONE
    }
}

/// The linear term `b` (rad/rad) of an idle axis's droop ([`zeroslack_core::droop`]) in the
/// frame the updated guess compensates in: the fit's `b`, measured in the runs' frame (turned
/// by `run_frame`, rad), moved to the compensation frame of the update (turned by
/// `next_frame`). For `d = next_frame - run_frame` a bend `(s, o)` of the swept and idle axes
/// in the runs' frame is `(s, o - d s)` on AP's sweep and `(s, o + d s)` on RL's there, to
/// first order: so AP's `b` (idle over the RL runs) gains `d` and RL's loses it. On a plant
/// whose pairs are only turned, and compensated in the frame, that leaves no coupling; where
/// the compensators stay in AP and RL ([`zeroslack_core::control::compensation_frame`]) the
/// other pair's share of the update is held in its play, so the coupling is the pairs' own,
/// seen from AP and RL.
pub(super) fn droop_linear(fit: &DroopFit, idle: Axis, run_frame: f64, next_frame: f64) -> f64 {
    let d = next_frame - run_frame;
    match idle {
        Axis::Ap => fit.b + d,
        Axis::Rl => fit.b - d,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_droop_is_applied_from_one_degree_at_the_amplitude_after_a_settled_layout() {
        let amp = 60f64.to_radians();
        let one_deg_at_60 = 1f64.to_radians() / (amp * amp);
        let settled = 0.5f64.to_radians();
        let fit = |q: f64| DroopFit {
            q,
            q_se: 0.0,
            b: 0.0,
            b_se: 0.0,
        };
        let applied = |q: f64, b: f64, a: f64, dphi: f64| applied_droop(&fit(q), b, a, dphi);
        let both = |q: f64, b: f64| Droop {
            quadratic: q as f32,
            linear: b as f32,
        };
        let q = 1.01 * one_deg_at_60;
        assert_eq!(applied(q, 0.0, amp, settled), both(q, 0.0));
        assert_eq!(applied(-q, 0.0, amp, settled), both(-q, 0.0));
        assert_eq!(
            applied(0.99 * one_deg_at_60, 0.0, amp, settled),
            Droop::NONE
        );
        // The linear part counts towards the degree, whatever its sign.
        let half = 0.5 * one_deg_at_60;
        let b = 0.51f64.to_radians() / amp;
        assert_eq!(applied(half, -b, amp, settled), both(half, -b));
        assert_eq!(applied(half, 0.45 * b, amp, settled), Droop::NONE);
        // The same droop at half the amplitude is a quarter as large.
        assert_eq!(
            applied(2.0 * one_deg_at_60, 0.0, 0.5 * amp, settled),
            Droop::NONE
        );
        // Measured under a layout the update then turned by more than 3 degrees.
        for dphi in [3.1, -3.1] {
            let dphi = f64::to_radians(dphi);
            assert_eq!(applied(5.0 * one_deg_at_60, b, amp, dphi), Droop::NONE);
        }
        assert_ne!(
            applied(5.0 * one_deg_at_60, 0.0, amp, -2.9f64.to_radians()),
            Droop::NONE
        );
        assert_eq!(applied(f64::NAN, 0.0, amp, settled), Droop::NONE);
    }

    #[test]
    fn the_linear_term_moves_with_the_frame_the_update_compensates_in() {
        let fit = DroopFit {
            q: 0.0,
            q_se: 0.0,
            b: 0.01,
            b_se: 0.0,
        };
        // Runs in a frame turned by 0.012 rad; the update compensates in AP and RL.
        assert!((droop_linear(&fit, Axis::Ap, -0.012, 0.0) - 0.022).abs() < 1e-12);
        assert!((droop_linear(&fit, Axis::Rl, -0.012, 0.0) + 0.002).abs() < 1e-12);
        // A plant whose pairs are turned by 0.2 rad from a guess at 0: the AP runs' idle RL
        // couples by +0.2, the RL runs' idle AP by -0.2, and in the frame of the update,
        // turned by 0.2 as well, neither is left.
        let turned = |b| DroopFit { b, ..fit };
        assert!(droop_linear(&turned(-0.2), Axis::Ap, 0.0, 0.2).abs() < 1e-12);
        assert!(droop_linear(&turned(0.2), Axis::Rl, 0.0, 0.2).abs() < 1e-12);
    }
}
