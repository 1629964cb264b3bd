//! The dead zone after a reversal: how far the input travels after it turns before the
//! output follows.
//!
//! # Definition
//!
//! The samples `(u_i, y_i)` (input = desired angle on the run's axis, output = measured angle
//! on that axis, in time order) are cut into the input's monotonic branches, as for the loop
//! width ([`super::hysteresis`]). Each branch after the first starts at a **reversal** `r` (the
//! first branch starts where the window does, not at a reversal). Moving in the branch's
//! direction `s = +1` (rising) or `-1` (falling), the dead zone of that reversal is the input
//! travel
//!
//! `d = |u(t*) - u_r|`, with `t*` the first time after `r` at which `s (y - y_r) >= h`,
//!
//! the output having moved by the threshold `h` = [`THRESHOLD_DEG`] in the new direction;
//! `u(t*)` is interpolated linearly between the two samples around the crossing. A reversal
//! whose branch ends before the output moves by `h` gives no figure (its branch is too short to
//! tell). The run's dead zone is the mean over its reversals.
//!
//! Why a threshold: the tracker's noise (about 0.3 degrees RMS on each angle) moves the output
//! at once after any reversal, so "the output moves" must mean "moves past the noise": `h` is
//! about five standard deviations of the difference of two noisy samples. The figure therefore
//! includes the input travel that a system without any dead zone needs to move its output by
//! `h` (`h / gain`, 2 degrees at unit gain): a pure backlash of full width `w` after a gain `g`
//! gives `w + h / g`.

use super::hysteresis::branches;

/// Output motion (deg) that counts as "the output moved" after a reversal.
pub const THRESHOLD_DEG: f64 = 2.0;

/// The dead zones of one run's reversals (same unit as the input).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeadZone {
    /// Mean input travel after a reversal before the output moved by the threshold.
    pub mean: f64,
    /// Largest of them.
    pub max: f64,
    /// Reversals that gave a figure.
    pub reversals: usize,
}

/// The dead zone of `output` against `input` after each reversal of `input`, with the
/// threshold `threshold` (same unit as the output; see the module docs). `None` when the
/// lengths differ, a value is not finite, or no reversal gives a figure.
pub fn dead_zone(input: &[f64], output: &[f64], threshold: f64) -> Option<DeadZone> {
    if input.len() != output.len()
        || !(threshold.is_finite() && threshold > 0.0)
        || input.iter().chain(output.iter()).any(|v| !v.is_finite())
    {
        return None;
    }
    let mut zones = Vec::new();
    for &(start, end, rising) in branches(input).iter().skip(1) {
        let sign = if rising { 1.0 } else { -1.0 };
        let (Some(&u_r), Some(&y_r)) = (input.get(start), output.get(start)) else {
            continue;
        };
        let mut prev = (u_r, 0.0);
        for k in start + 1..=end {
            let (Some(&u), Some(&y)) = (input.get(k), output.get(k)) else {
                break;
            };
            let moved = sign * (y - y_r);
            if moved >= threshold {
                // Linear between the previous sample and this one.
                let f = if moved > prev.1 {
                    (threshold - prev.1) / (moved - prev.1)
                } else {
                    1.0
                };
                let u_cross = prev.0 + f.clamp(0.0, 1.0) * (u - prev.0);
                zones.push((u_cross - u_r).abs());
                break;
            }
            prev = (u, moved);
        }
    }
    if zones.is_empty() {
        return None;
    }
    Some(DeadZone {
        mean: zones.iter().sum::<f64>() / zones.len() as f64,
        max: zones.iter().copied().fold(0.0, f64::max),
        reversals: zones.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sinusoid(amp: f64, cycles: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| amp * (2.0 * std::f64::consts::PI * cycles * i as f64 / n as f64).sin())
            .collect()
    }

    fn backlash(u: &[f64], w: f64, gain: f64) -> Vec<f64> {
        let mut y = 0.0;
        u.iter()
            .map(|x| {
                y = f64::clamp(y, x - 0.5 * w, x + 0.5 * w);
                gain * y
            })
            .collect()
    }

    #[test]
    fn a_backlash_shows_its_width_plus_the_threshold_over_the_gain() {
        let u = sinusoid(60.0, 2.0, 20_000);
        for (w, g) in [(20.0, 1.0), (8.0, 0.5), (0.0, 1.0)] {
            let d = dead_zone(&u, &backlash(&u, w, g), 1.0).unwrap();
            // Four reversals in two cycles (the first branch starts at the window).
            assert_eq!(d.reversals, 4);
            let expect = w + 1.0 / g;
            assert!((d.mean - expect).abs() < 1e-3, "w {w} g {g}: {d:?}");
            assert!((d.max - expect).abs() < 1e-3, "w {w} g {g}: {d:?}");
        }
    }

    #[test]
    fn an_output_that_never_follows_gives_no_figure_and_bad_input_none() {
        let u = sinusoid(30.0, 2.0, 400);
        assert_eq!(dead_zone(&u, &vec![0.0; u.len()], 1.0), None);
        assert_eq!(dead_zone(&u, &u[1..], 1.0), None);
        assert_eq!(dead_zone(&u, &u, 0.0), None);
        let mut bad = u.clone();
        bad[7] = f64::NAN;
        assert_eq!(dead_zone(&u, &bad, 1.0), None);
        // A ramp has no reversal.
        let ramp: Vec<f64> = (0..100).map(f64::from).collect();
        assert_eq!(dead_zone(&ramp, &ramp, 1.0), None);
    }
}
