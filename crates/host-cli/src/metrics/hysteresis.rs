//! Width of a hysteresis loop of output angle against input angle.
//!
//! # Definition
//!
//! The samples `(u_i, y_i)` (input = desired angle on the run's axis, output = measured angle
//! on that axis, in time order) are cut into branches where the input rises or falls
//! monotonically. Only branches that sweep the whole middle half of the input range,
//! `[lo + span/4, hi - span/4]`, are kept: a partial sweep at the start or end of the window
//! begins in a play state left by what came before and would bias the width. On a grid of
//! [`GRID_POINTS`] inputs spread evenly over the middle half, each kept branch gives its
//! output at `x` by linear interpolation between its two bracketing samples; the rising
//! branches' outputs are averaged into `rise(x)`, the falling ones' into `fall(x)`.
//! The loop's vertical gap is `g(x) = fall(x) - rise(x)`, and
//!
//! - the **width** is the mean of `g` over the grid points that both directions cover,
//! - the **max width** is its largest value.
//!
//! Why the middle half: near the turning points the output of a backlash stays flat while the
//! play is taken up, so the gap there depends on the amplitude, not on the hysteresis; in the
//! middle the branches of a play of width `w` are `u - w/2` and `u + w/2` and the gap is
//! exactly `w`. Why the mean: tracker noise (about 0.3 degrees RMS) averages out over the grid
//! and the cycles, where a max would report the noise's extreme. The sign is kept: positive
//! for a loop whose output lags its input (falling branch above the rising one), negative for
//! an over-compensated one.

/// Grid points over the middle half of the input range.
pub const GRID_POINTS: usize = 41;

/// A loop's width (same unit as the output).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopWidth {
    /// Mean vertical gap between falling and rising branches over the middle of the range.
    pub mean: f64,
    /// Largest gap over the same grid.
    pub max: f64,
    /// Grid points covered by both a rising and a falling branch.
    pub points: usize,
}

/// Why no width could be measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum LoopError {
    /// Inputs and outputs have different lengths.
    #[error("input and output have different lengths")]
    Length,
    /// A value is NaN or infinite.
    #[error("a loop sample is not finite")]
    NonFinite,
    /// The input does not sweep the middle half of its range both ways.
    #[error("the input does not sweep the middle of its range both ways")]
    NoLoop,
}

/// Monotonic branches of `u`: `(start, end, rising)` index ranges, inclusive of both ends. A
/// sample equal to the one before continues the branch it is in: an input held for a sample
/// (a quantised motor setpoint near its turning point) does not split a sweep.
pub(crate) fn branches(u: &[f64]) -> Vec<(usize, usize, bool)> {
    let mut out = Vec::new();
    let mut start = 0;
    let mut dir: Option<bool> = None;
    for (i, w) in u.windows(2).enumerate() {
        let d = match w {
            [a, b] if b > a => Some(true),
            [a, b] if b < a => Some(false),
            _ => continue,
        };
        if d != dir {
            if let Some(r) = dir {
                out.push((start, i, r));
            }
            start = i;
            dir = d;
        }
    }
    if let Some(r) = dir {
        out.push((start, u.len().saturating_sub(1), r));
    }
    out
}

/// Output of the branch `u[s..=e]`, `y[s..=e]` at input `x`, if the branch covers it.
fn branch_at(u: &[f64], y: &[f64], s: usize, e: usize, rising: bool, x: f64) -> Option<f64> {
    let (us, ys) = (u.get(s..=e)?, y.get(s..=e)?);
    if us.len() < 2 {
        return None;
    }
    let (first, last) = (us.first()?, us.last()?);
    let (lo, hi) = if rising {
        (*first, *last)
    } else {
        (*last, *first)
    };
    if x < lo || x > hi {
        return None;
    }
    // First index whose input is past x in the branch's direction.
    let k = if rising {
        us.partition_point(|v| *v < x)
    } else {
        us.partition_point(|v| *v > x)
    };
    let k = k.clamp(1, us.len() - 1);
    let (u0, u1, y0, y1) = (us.get(k - 1)?, us.get(k)?, ys.get(k - 1)?, ys.get(k)?);
    let f = if u1 == u0 { 0.0 } else { (x - u0) / (u1 - u0) };
    Some(y0 + f * (y1 - y0))
}

/// The loop width of `output` against `input` (see the module docs).
pub fn loop_width(input: &[f64], output: &[f64]) -> Result<LoopWidth, LoopError> {
    if input.len() != output.len() {
        return Err(LoopError::Length);
    }
    if input.iter().chain(output.iter()).any(|v| !v.is_finite()) {
        return Err(LoopError::NonFinite);
    }
    let lo = input.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = input.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = hi - lo;
    if span.is_nan() || span <= 0.0 {
        return Err(LoopError::NoLoop);
    }
    let (a, b) = (lo + 0.25 * span, hi - 0.25 * span);
    let sweeps = |&(s, e, _): &(usize, usize, bool)| match (input.get(s), input.get(e)) {
        (Some(u0), Some(u1)) => u0.min(*u1) <= a && u0.max(*u1) >= b,
        _ => false,
    };
    let branches: Vec<_> = branches(input).into_iter().filter(sweeps).collect();
    let mut sum = 0.0;
    let mut max = f64::NEG_INFINITY;
    let mut points = 0;
    for j in 0..GRID_POINTS {
        let x = a + (b - a) * (j as f64) / ((GRID_POINTS - 1) as f64);
        let (mut rise, mut nr, mut fall, mut nf) = (0.0, 0usize, 0.0, 0usize);
        for &(s, e, rising) in &branches {
            if let Some(v) = branch_at(input, output, s, e, rising, x) {
                if rising {
                    rise += v;
                    nr += 1;
                } else {
                    fall += v;
                    nf += 1;
                }
            }
        }
        if nr > 0 && nf > 0 {
            let gap = fall / nf as f64 - rise / nr as f64;
            sum += gap;
            max = max.max(gap);
            points += 1;
        }
    }
    if points == 0 {
        return Err(LoopError::NoLoop);
    }
    Ok(LoopWidth {
        mean: sum / points as f64,
        max,
        points,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A play operator of full width `w` driven by `u`, starting at `y0`.
    fn backlash(u: &[f64], w: f64, y0: f64) -> Vec<f64> {
        let mut y = y0;
        u.iter()
            .map(|x| {
                y = y.clamp(x - 0.5 * w, x + 0.5 * w);
                y
            })
            .collect()
    }

    fn sinusoid(amp: f64, cycles: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| amp * (2.0 * std::f64::consts::PI * cycles * i as f64 / n as f64).sin())
            .collect()
    }

    #[test]
    fn pure_backlash_of_20_has_width_20() {
        let u = sinusoid(60.0, 2.0, 800);
        let y = backlash(&u, 20.0, 0.0);
        let w = loop_width(&u, &y).unwrap();
        assert!((w.mean - 20.0).abs() < 1e-9, "{w:?}");
        assert!((w.max - 20.0).abs() < 1e-9, "{w:?}");
        assert_eq!(w.points, GRID_POINTS);
    }

    #[test]
    fn width_does_not_depend_on_offset_or_gain_of_the_branches() {
        // A linear system with an offset and a gain has no loop.
        let u = sinusoid(45.0, 2.0, 500);
        let y: Vec<f64> = u.iter().map(|x| 0.8 * x + 3.0).collect();
        let w = loop_width(&u, &y).unwrap();
        assert!(w.mean.abs() < 1e-9 && w.max.abs() < 1e-9, "{w:?}");
        // A backlash of 8 after a gain of 0.9: branches at 0.9 (u -+ 4), gap 0.9 * 8.
        let yb: Vec<f64> = backlash(&u, 8.0, 0.0).iter().map(|v| 0.9 * v).collect();
        let w = loop_width(&u, &yb).unwrap();
        assert!((w.mean - 7.2).abs() < 1e-9, "{w:?}");
    }

    #[test]
    fn a_quantised_input_held_for_samples_keeps_its_branches() {
        // The input rounded to steps that hold it for about 13 samples in a row mid-sweep, as
        // a finely sampled, quantised setpoint is.
        let u: Vec<f64> = sinusoid(60.0, 2.0, 20_000)
            .iter()
            .map(|x| (x / 0.5).round() * 0.5)
            .collect();
        assert!(u.windows(2).filter(|w| w[0] == w[1]).count() > 15_000);
        let y = backlash(&u, 20.0, 0.0);
        let w = loop_width(&u, &y).unwrap();
        assert!((w.mean - 20.0).abs() < 1e-9, "{w:?}");
        assert_eq!(w.points, GRID_POINTS);
    }

    #[test]
    fn noise_averages_out() {
        let u = sinusoid(60.0, 2.0, 2000);
        let mut seed = 1u64;
        let y: Vec<f64> = backlash(&u, 20.0, 0.0)
            .into_iter()
            .map(|v| {
                // Uniform noise in +-0.5 (std 0.29), deterministic.
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                v + ((seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
            })
            .collect();
        let w = loop_width(&u, &y).unwrap();
        assert!((w.mean - 20.0).abs() < 0.15, "{w:?}");
    }

    #[test]
    fn over_compensation_is_negative_and_bad_input_is_refused() {
        let u = sinusoid(30.0, 2.0, 400);
        // Output leads: falling branch below the rising one.
        let y: Vec<f64> = backlash(&u, 6.0, 0.0)
            .iter()
            .zip(&u)
            .map(|(b, x)| 2.0 * x - b)
            .collect();
        assert!(loop_width(&u, &y).unwrap().mean < -5.9);
        assert_eq!(loop_width(&u, &y[1..]), Err(LoopError::Length));
        let ramp: Vec<f64> = (0..100).map(f64::from).collect();
        assert_eq!(loop_width(&ramp, &ramp), Err(LoopError::NoLoop));
        assert_eq!(loop_width(&[1.0; 10], &[1.0; 10]), Err(LoopError::NoLoop));
        assert_eq!(
            loop_width(&[f64::NAN, 1.0], &[0.0, 1.0]),
            Err(LoopError::NonFinite)
        );
    }
}
