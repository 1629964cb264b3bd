//! The bend-rate limit on trajectory batches: the board interpolates linearly between
//! points, so the fastest bend a batch commands is its largest step between consecutive
//! points over their tick spacing. A batch is refused whole, before anything moves, when
//!
//! ```text
//! |a_k - a_(k-1)| > r_max (tick_k - tick_(k-1)) / tick_hz + eps     in either plane
//! ```
//!
//! with `a_0` the last point queued ahead while tracking, else the present target at the
//! present tick (at rest, or after the queue ran dry: a point far from where the board holds
//! is refused rather than ramped to at once), `r_max` =
//! [`MAX_BEND_RATE_RAD_PER_S`] and `eps` the rounding of two `f32` angles. With one tick
//! between points it is the per-tick step limit, `r_max / tick_hz`.

use zeroslack_core::protocol::MAX_BEND_RATE_RAD_PER_S;

/// Rounding allowance (rad): twice an `f32` ulp at pi, the angles' wire precision; it also
/// covers the rounding of the bound and of the difference, both computed in `f32`.
const EPS_RAD: f32 = 1e-6;

/// Whether bending from `from` (rad) to `to` (rad) in `ticks` ticks of `1 / tick_hz` s stays
/// within the rate limit in both planes. In `f32`, the points' own precision: a Cortex-M4F
/// computes it in its single-precision FPU, where `f64` in software costs hundreds of
/// instructions per operation and the check runs for every point of every batch on arrival.
pub(crate) fn within(from: [f32; 2], to: [f32; 2], ticks: u32, tick_hz: u32) -> bool {
    let most = MAX_BEND_RATE_RAD_PER_S as f32 * ticks as f32 / tick_hz.max(1) as f32 + EPS_RAD;
    from.iter()
        .zip(to.iter())
        .all(|(a, b)| (b - a).abs() <= most)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_limit_scales_with_the_tick_spacing() {
        let step = (MAX_BEND_RATE_RAD_PER_S / 1000.0) as f32;
        assert!(within([0.0; 2], [step, -step], 1, 1000));
        assert!(!within([0.0; 2], [step * 1.01, 0.0], 1, 1000));
        assert!(within([0.0; 2], [0.0, 10.0 * step], 10, 1000));
        assert!(!within([0.0; 2], [0.0, 10.5 * step], 10, 1000));
        assert!(!within([0.0; 2], [f32::NAN, 0.0], 10, 1000));
        assert!(!within([0.0; 2], [1.0, 0.0], 0, 1000));
        // Far from 0, where an f32 ulp is 2.4e-7 rad: the limit still holds to its allowance.
        assert!(within([3.0; 2], [3.0 + step, 3.0 - step], 1, 1000));
        assert!(!within([3.0; 2], [3.0 + step * 1.01, 3.0], 1, 1000));
    }
}
