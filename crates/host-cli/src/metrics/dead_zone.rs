//! The dead zone after a reversal: the input travel over which the output does not follow.
//!
//! # What it counts
//!
//! Two things hold the output still while the input moves after a reversal:
//!
//! - **Friction backlash**, under every drive. The tension profile along the sheath must turn
//!   over before the distal tension changes: a stick zone moves in from the proximal end after
//!   the reversal, and the output stays until it reaches the distal end (Kaneko et al. 1991).
//!   This stall starts at the reversal.
//! - **Slack**, under a knob-style drive only. Each antagonistic pair moves as one with no
//!   pretension, so on the way back through straight the released tendon goes slack before its
//!   antagonist has taken up its own slack: nothing moves the bend over an input span of about
//!   `(s_a + s_b) / d` (the pair's slack over the moment arm), after the backlash or merged
//!   with it where the bend is small. Zero-slack control keeps every tendon at `tmin` or above
//!   and has no such stall.
//!
//! Tracker angles alone cannot tell the two apart where they merge, so the figure is their sum:
//! under zero-slack control it is the backlash alone, and on one plant the knob drive's excess
//! over it is the slack the paper says driving all four tendons removes.
//!
//! # Definition
//!
//! The samples `(u_i, y_i)` (input = desired angle on the run's axis, output = measured angle
//! on that axis, in time order) are cut into the input's monotonic branches, as for the loop
//! width ([`super::hysteresis`]). Every branch but the first and the last runs from a
//! **reversal** `r` to the next (the first starts where the window does; the last ends there,
//! maybe before its stall). Moving in the branch's direction `s = +1` (rising) or `-1`
//! (falling), let `u_k` be the input (interpolated linearly between samples) at which the
//! output first reaches the level `s (y - y_r) >= k h`, `k = 1, 2, ...`, with `h` the step
//! ([`THRESHOLD_DEG`]), and `u_0 = u_r`. Step `k` takes the input travel `d_k = |u_k - u_{k-1}|`
//! for the output to move `h`; it **stalls** when its mean slope `h / d_k` is below
//! [`STALL_GAIN`]. The branch's dead zone is
//!
//! `D = sum over stalled steps k of (d_k - h)`,
//!
//! the input travel beyond what a unit gain would need. A stall of input width `L` (a backlash
//! or a dead band) between stretches of gain `g` lies inside one step, which takes `L + h / g`:
//! it adds `L + h (1/g - 1)`, exactly `L` at unit gain. A branch whose output never reaches
//! level 1 gives no figure; its last, unfinished step is not counted. The run's dead zone is
//! the mean over its branches.
//!
//! Why a step of `h`: the tracker's noise (about 0.3 degrees RMS on each angle) moves the
//! output at once after any reversal, so "the output moves" must mean "moves past the noise":
//! `h` is about five standard deviations of the difference of two noisy samples, and a stalled
//! step spans more than `h / STALL_GAIN` = 8 degrees of input, several tracker samples at the
//! paper's speeds.

use super::hysteresis::branches;

/// Output step (deg) that counts as "the output moved": the level spacing `h`.
pub const THRESHOLD_DEG: f64 = 2.0;

/// Output-over-input slope below which a step stalls.
pub const STALL_GAIN: f64 = 0.25;

/// The dead zones of one run's reversals (same unit as the input).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeadZone {
    /// Mean over the reversals of the input travel over which the output stalled.
    pub mean: f64,
    /// Largest of them.
    pub max: f64,
    /// Reversals that gave a figure.
    pub reversals: usize,
}

/// The dead zone of `output` against `input` after each reversal of `input`, with the level
/// step `step` (same unit as the output; see the module docs). `None` when the lengths
/// differ, a value is not finite, or no reversal gives a figure.
pub fn dead_zone(input: &[f64], output: &[f64], step: f64) -> Option<DeadZone> {
    if input.len() != output.len()
        || !(step.is_finite() && step > 0.0)
        || input.iter().chain(output.iter()).any(|v| !v.is_finite())
    {
        return None;
    }
    let all = branches(input);
    // Whole branches only: from a reversal to the next.
    let whole = all.get(1..all.len().saturating_sub(1)).unwrap_or_default();
    let zones: Vec<f64> = whole
        .iter()
        .filter_map(|&(start, end, rising)| {
            let u = input.get(start..=end)?;
            let y = output.get(start..=end)?;
            branch_dead_zone(u, y, if rising { 1.0 } else { -1.0 }, step)
        })
        .collect();
    if zones.is_empty() {
        return None;
    }
    Some(DeadZone {
        mean: zones.iter().sum::<f64>() / zones.len() as f64,
        max: zones.iter().copied().fold(0.0, f64::max),
        reversals: zones.len(),
    })
}

/// `D` of one branch `(u, y)` in direction `sign`, from its reversal at index 0; `None` when
/// the output does not reach level 1.
fn branch_dead_zone(u: &[f64], y: &[f64], sign: f64, step: f64) -> Option<f64> {
    let (&u_r, &y_r) = (u.first()?, y.first()?);
    // Inputs at which the output first reaches each level k h, k = 1, 2, ...
    let mut crossings = vec![u_r];
    let mut prev = (u_r, 0.0);
    for (&uk, &yk) in u.iter().zip(y).skip(1) {
        let moved = sign * (yk - y_r);
        loop {
            let level = crossings.len() as f64 * step;
            if moved < level {
                break;
            }
            let f = if moved > prev.1 {
                ((level - prev.1) / (moved - prev.1)).clamp(0.0, 1.0)
            } else {
                1.0
            };
            crossings.push(prev.0 + f * (uk - prev.0));
        }
        prev = (uk, moved);
    }
    if crossings.len() < 2 {
        return None;
    }
    let stalled = crossings
        .windows(2)
        .filter_map(|w| match w {
            [a, b] => Some((b - a).abs()),
            _ => None,
        })
        .filter(|d| step / d < STALL_GAIN)
        .map(|d| d - step)
        .sum();
    Some(stalled)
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

    /// A dead band of full width `l` (rad of input): `x` less its half width, 0 inside.
    fn dead_band(x: f64, l: f64) -> f64 {
        x.signum() * (x.abs() - 0.5 * l).max(0.0)
    }

    #[test]
    fn a_backlash_shows_its_width() {
        // One stall of width w at each reversal, between stretches of gain g:
        // D = w + h (1/g - 1) when that step stalls (w + h / g > h / STALL_GAIN), else 0.
        let u = sinusoid(60.0, 2.0, 20_000);
        let h = 2.0;
        for (w, g, expect) in [
            (20.0, 1.0, 20.0),
            (8.0, 0.5, 10.0),
            (30.0, 0.3, 30.0 + h * (1.0 / 0.3 - 1.0)),
            (0.0, 1.0, 0.0),
            (5.0, 1.0, 0.0),
        ] {
            let d = dead_zone(&u, &backlash(&u, w, g), h).unwrap();
            // Three whole branches in two cycles from zero.
            assert_eq!(d.reversals, 3);
            assert!((d.mean - expect).abs() < 0.02, "w {w} g {g}: {d:?}");
            assert!((d.max - expect).abs() < 0.02, "w {w} g {g}: {d:?}");
        }
    }

    #[test]
    fn a_dead_band_adds_its_width_to_the_backlash() {
        // A backlash of width w, then a dead band of width l around straight, at gain g: each
        // stalled step adds its stall and h (1/g - 1), D = w + l + steps h (1/g - 1) (without
        // backlash the first step does not stall).
        let u = sinusoid(60.0, 2.0, 20_000);
        let h = 2.0;
        for (w, l, g, steps) in [
            (20.0, 10.0, 1.0, 2.0),
            (20.0, 30.0, 1.0, 2.0),
            (8.0, 16.0, 0.5, 2.0),
            (0.0, 12.0, 0.8, 1.0),
        ] {
            let y: Vec<f64> = backlash(&u, w, 1.0)
                .iter()
                .map(|&z| g * dead_band(z, l))
                .collect();
            let d = dead_zone(&u, &y, h).unwrap();
            let expect = w + l + steps * h * (1.0 / g - 1.0);
            assert_eq!(d.reversals, 3);
            // Within an input step between samples (0.04): a crossing interpolated across
            // the dead band's corner.
            assert!((d.mean - expect).abs() < 0.02, "w {w} l {l} g {g}: {d:?}");
            assert!((d.max - expect).abs() < 0.02, "w {w} l {l} g {g}: {d:?}");
        }
    }

    #[test]
    fn noise_on_the_output_moves_the_figure_by_little() {
        // Tracker-like noise (0.3 RMS, a fixed pseudo-random sequence) on 400 samples per
        // cycle: a 25-wide backlash reads about 25, with a 30-wide dead band about 55.
        let u = sinusoid(60.0, 2.0, 800);
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut noise = || {
            // Sum of four uniforms: near Gaussian, variance 4/12 scaled to 0.3 RMS.
            let mut acc = 0.0;
            for _ in 0..4 {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                acc += (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            }
            acc * 0.3 / (4.0f64 / 12.0).sqrt()
        };
        let plain = backlash(&u, 25.0, 1.0);
        let slack: Vec<f64> = plain.iter().map(|&z| dead_band(z, 30.0)).collect();
        let noisy = |y: &[f64], n: &mut dyn FnMut() -> f64| -> Vec<f64> {
            y.iter().map(|v| v + n()).collect()
        };
        let d0 = dead_zone(&u, &noisy(&plain, &mut noise), 2.0).unwrap();
        let d1 = dead_zone(&u, &noisy(&slack, &mut noise), 2.0).unwrap();
        assert!((d0.mean - 25.0).abs() < 2.0, "{d0:?}");
        assert!((d1.mean - 55.0).abs() < 2.0, "{d1:?}");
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
