//! The band of each axis's play in the other axis's bend: the run that measures it and the
//! fit of the generalized play's narrowing ([`zeroslack_core::generalized_play`], "In the
//! other axis's bend").
//!
//! The sweeps of the loop move one pair at a time, so they see each pair's play with the
//! other straight. The fitted compensator also drives an idle axis across its play, to
//! remove the droop and coupling of the other's bend, and there the band is narrower: on
//! the default plant the RL pair's loop under +-10 degrees of command is 12.2 degrees wide
//! with AP straight, 10.8 at AP +60 and 9.7 at -60. The run holds each axis in turn at
//! `+A` and `-A` (the calibration's amplitude) and swings the other through
//! `B sin(2 pi t / T)` for two periods at each. The sheath's play is not one play: the band a
//! swing crosses narrows with the swing (the fit below finds RL's band at AP 60 degrees 89 %
//! of its own with `B` = 10 degrees and 86 % with 7), so `B` is the swing the compensator
//! makes there ([`swing_amplitude`]): half the play's width plus the droop and coupling it
//! removes over the amplitude. The fit scales the axis's fitted play by
//! `s = 1 - n x_o^2` and takes the `n` whose output, plus a constant per swing (the droop and
//! coupling at that bend), is nearest the measured angle after the first trough (by then the
//! swing of `2 B` has put the play on its falling edge from any state a band narrower than
//! that leaves).

use zeroslack_core::droop::Droop;
use zeroslack_core::generalized_play::{GeneralizedPlay, MAX_NARROWING};
use zeroslack_core::geometry::Axis;
use zeroslack_core::hysteresis::RateEstimate;

use super::pi_fit::AxisRun;

/// Least swing amplitude `B` (rad), by which it crosses the play's width: 2 degrees.
pub const MIN_SWING_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;

/// Largest swing amplitude `B` (rad): 15 degrees.
pub const MAX_SWING_RAD: f64 = 15.0 * std::f64::consts::PI / 180.0;

/// Period `T` of the swings (s).
pub const SWING_PERIOD_S: f64 = 0.5;

/// Duration of a move of the held axis by `A` (s); by `2 A`, a third more.
pub const MOVE_S: f64 = 0.75;

/// One swing of the run: which axis swings, the other's bend, and its ticks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Swing {
    /// The swinging axis.
    pub axis: Axis,
    /// The held axis's bend (rad).
    pub other_bend: f64,
    /// First tick of the swing.
    pub start: usize,
    /// First tick fitted (after the first trough, where the play is on its edge).
    pub fit_from: usize,
    /// One past the last tick.
    pub end: usize,
}

/// The command (rad) at which `edge` (increasing) reaches `y`, by bisection within +-4 rad.
fn edge_inverse(edge: impl Fn(f64) -> f64, y: f64) -> f64 {
    let (mut lo, mut hi) = (-4.0, 4.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if edge(mid) < y {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The swing amplitude `B` (rad) the compensator makes on an axis whose play is `play` and
/// whose droop is `droop`, at the other axis's `amplitude` (rad): half of the play's width in
/// command at zero (between its edges at the band's centre there) plus the range of the
/// droop's correction over `+-amplitude`, at least [`MIN_SWING_RAD`] past half the width, at
/// most [`MAX_SWING_RAD`].
pub fn swing_amplitude(play: &GeneralizedPlay, droop: Option<Droop>, amplitude: f64) -> f64 {
    let y = 0.5 * (play.rising(0.0) + play.falling(0.0));
    let width = edge_inverse(|x| play.rising(x), y) - edge_inverse(|x| play.falling(x), y);
    let correction = droop.map_or(0.0, |d| {
        let at = |k: usize| {
            let x = amplitude * (k as f64 / 50.0 - 1.0);
            f64::from(d.quadratic) * x * x + f64::from(d.linear) * x
        };
        let (lo, hi) = (0..=100)
            .map(at)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
                (l.min(v), h.max(v))
            });
        hi - lo
    });
    let b = (0.5 * (width + correction)).max(0.5 * width + MIN_SWING_RAD);
    if b.is_finite() {
        b.min(MAX_SWING_RAD)
    } else {
        MAX_SWING_RAD
    }
}

/// The run's targets in the layout's frame, one per tick at `tick_hz`, and its swings of
/// amplitude `swing` (rad, `[ap, rl]`): AP to `+A`, RL swings; AP to `-A`, RL swings; AP
/// back and RL to `+A`, AP swings; RL to `-A`, AP swings; RL back.
pub fn targets(amplitude: f64, swing: [f64; 2], tick_hz: u32) -> (Vec<[f64; 2]>, Vec<Swing>) {
    let dt = 1.0 / f64::from(tick_hz.max(1));
    let ticks = |s: f64| (s / dt).round() as usize;
    let mut out: Vec<[f64; 2]> = vec![[0.0, 0.0]];
    let mut swings = Vec::new();
    let move_to = |out: &mut Vec<[f64; 2]>, to: [f64; 2]| {
        let from = out.last().copied().unwrap_or_default();
        let span = (to[0] - from[0]).abs().max((to[1] - from[1]).abs());
        let n = ticks(MOVE_S * (1.0 + (span / amplitude.max(1e-9) - 1.0).max(0.0) / 3.0)).max(1);
        for k in 1..n {
            let u = 0.5 - 0.5 * (std::f64::consts::PI * k as f64 / n as f64).cos();
            out.push([
                from[0] + (to[0] - from[0]) * u,
                from[1] + (to[1] - from[1]) * u,
            ]);
        }
        out.push(to);
    };
    let swing = |out: &mut Vec<[f64; 2]>, swings: &mut Vec<Swing>, axis: Axis| {
        let held = out.last().copied().unwrap_or_default();
        let (other_bend, b) = match axis {
            Axis::Ap => (held[1], swing[0]),
            Axis::Rl => (held[0], swing[1]),
        };
        let start = out.len();
        let n = ticks(2.0 * SWING_PERIOD_S);
        for k in 1..=n {
            let x = b * (std::f64::consts::TAU * k as f64 * dt / SWING_PERIOD_S).sin();
            out.push(match axis {
                Axis::Ap => [x, other_bend],
                Axis::Rl => [other_bend, x],
            });
        }
        swings.push(Swing {
            axis,
            other_bend,
            start,
            fit_from: start + ticks(0.75 * SWING_PERIOD_S),
            end: out.len(),
        });
    };
    let a = amplitude;
    move_to(&mut out, [a, 0.0]);
    swing(&mut out, &mut swings, Axis::Rl);
    move_to(&mut out, [-a, 0.0]);
    swing(&mut out, &mut swings, Axis::Rl);
    move_to(&mut out, [0.0, a]);
    swing(&mut out, &mut swings, Axis::Ap);
    move_to(&mut out, [0.0, -a]);
    swing(&mut out, &mut swings, Axis::Ap);
    move_to(&mut out, [0.0, 0.0]);
    (out, swings)
}

/// The fitted narrowing of one axis's play.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NarrowingFit {
    /// `n` (1/rad^2).
    pub narrowing_per_rad2: f64,
    /// RMS residual (rad) with the play's own band.
    pub rms_unscaled: f64,
    /// RMS residual (rad) with the fitted narrowing.
    pub rms: f64,
    /// Tracker samples fitted.
    pub samples: usize,
    /// Amplitude `B` of the swings fitted (rad).
    pub swing_rad: f64,
}

/// The RMS residual (rad) of `play` narrowed by `n` over `swings` (each with its run along
/// the swinging axis), a constant per swing removed, and the samples fitted.
fn residual(play: &GeneralizedPlay, n: f64, swings: &[(Swing, &AxisRun)]) -> (f64, usize) {
    let mut sum = 0.0;
    let mut count = 0usize;
    for (swing, run) in swings {
        let model = GeneralizedPlay {
            narrowing_per_rad2: n as f32,
            ..*play
        }
        .in_other_bend(swing.other_bend);
        let (Some(commanded), Some(x0)) = (
            run.commanded.get(swing.start..swing.end),
            run.commanded.get(swing.start),
        ) else {
            continue;
        };
        let mut state = model.holding(*x0, model.rising(*x0), 0.0);
        let mut rate = RateEstimate::default();
        let outputs: Vec<f64> = commanded
            .iter()
            .map(|x| {
                let v = rate.update(*x, run.dt);
                model.output(&mut state, *x, v)
            })
            .collect();
        let errors: Vec<f64> = run
            .samples
            .iter()
            .filter(|(k, _)| (swing.fit_from..swing.end).contains(k))
            .filter_map(|(k, y)| outputs.get(k - swing.start).map(|m| y - m))
            .collect();
        if errors.is_empty() {
            continue;
        }
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        sum += errors.iter().map(|e| (e - mean) * (e - mean)).sum::<f64>();
        count += errors.len();
    }
    ((sum / count.max(1) as f64).sqrt(), count)
}

/// Points of the scan that brackets the narrowing before the golden section refines it: the
/// residual is flat past the narrowing that reaches the band's floor, which a golden section
/// alone could not tell from a minimum.
const SCAN: usize = 60;

/// The narrowing `n` in `[0, MAX_NARROWING]` of `play` that best explains `swings` (a scan of
/// 60 steps, then a golden section in the best step's neighbours, to 1e-5 of the
/// range); `None` without samples.
pub fn fit(play: &GeneralizedPlay, swings: &[(Swing, &AxisRun)]) -> Option<NarrowingFit> {
    let (rms_unscaled, samples) = residual(play, 0.0, swings);
    if samples == 0 || !rms_unscaled.is_finite() {
        return None;
    }
    let f = |n: f64| residual(play, n, swings).0;
    let step = MAX_NARROWING / SCAN as f64;
    let best = (0..=SCAN)
        .map(|j| (j, f(j as f64 * step)))
        .fold((0, f64::INFINITY), |b, c| if c.1 < b.1 { c } else { b })
        .0 as f64;
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut lo, mut hi) = (
        (best - 1.0).max(0.0) * step,
        (best + 1.0).min(SCAN as f64) * step,
    );
    let (mut a, mut b) = (hi - phi * (hi - lo), lo + phi * (hi - lo));
    let (mut fa, mut fb) = (f(a), f(b));
    while hi - lo > 1e-5 * MAX_NARROWING {
        if fa < fb {
            (hi, b, fb) = (b, a, fa);
            a = hi - phi * (hi - lo);
            fa = f(a);
        } else {
            (lo, a, fa) = (a, b, fb);
            b = lo + phi * (hi - lo);
            fb = f(b);
        }
    }
    let mut n = 0.5 * (lo + hi);
    let mut rms = f(n);
    if rms_unscaled <= rms {
        (n, rms) = (0.0, rms_unscaled);
    }
    let swing_rad = swings
        .iter()
        .filter_map(|(s, r)| {
            r.commanded
                .get(s.start..s.end)
                .map(|x| x.iter().fold(0.0f64, |m, v| m.max(v.abs())))
        })
        .fold(0.0, f64::max);
    Some(NarrowingFit {
        narrowing_per_rad2: n,
        rms_unscaled,
        rms,
        samples,
        swing_rad,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use zeroslack_core::generalized_play::{GeneralizedState, MAX_KNOTS};

    /// A play of band 0.2 rad about a centre line of slope 1, and the band narrowed by `n`.
    fn play(n: f64) -> GeneralizedPlay {
        let mut m = GeneralizedPlay {
            first_knot_rad: -1.5,
            knot_step_rad: 0.25,
            count: MAX_KNOTS as u8,
            rising_rad: [0.0; MAX_KNOTS],
            falling_rad: [0.0; MAX_KNOTS],
            rate_lag_s: 0.002,
            narrowing_per_rad2: n as f32,
        };
        for j in 0..MAX_KNOTS {
            let x = m.knot(j) as f32;
            m.rising_rad[j] = x - 0.1;
            m.falling_rad[j] = x + 0.1;
        }
        m
    }

    /// The run of `truth` through the band run's targets, sampled every 25 ticks, with an
    /// offset `q x_o^2` per swing as a droop would give.
    fn measured(truth: &GeneralizedPlay, axis: Axis) -> (Vec<Swing>, AxisRun) {
        let (targets, swings) = targets(1.05, [0.17, 0.15], 1000);
        let i = if axis == Axis::Ap { 0 } else { 1 };
        let commanded: Vec<f64> = targets.iter().map(|t| t[i]).collect();
        let mut state = GeneralizedState::default();
        let mut rate = RateEstimate::default();
        let samples = targets
            .iter()
            .enumerate()
            .map(|(k, t)| {
                let other = t[1 - i];
                let m = truth.in_other_bend(other);
                let v = rate.update(t[i], 1e-3);
                (k, m.output(&mut state, t[i], v) + 0.03 * other * other)
            })
            .filter(|(k, _)| k % 25 == 0)
            .collect();
        let swings = swings.into_iter().filter(|s| s.axis == axis).collect();
        (
            swings,
            AxisRun {
                commanded,
                dt: 1e-3,
                samples,
            },
        )
    }

    #[test]
    fn the_run_holds_each_axis_at_both_bends_while_the_other_swings() {
        let (t, swings) = targets(1.0, [0.2, 0.15], 1000);
        assert_eq!(t.first(), Some(&[0.0, 0.0]));
        let last = t.last().unwrap();
        assert!(last[0].abs() < 1e-12 && last[1].abs() < 1e-12);
        let bends: Vec<(Axis, f64)> = swings.iter().map(|s| (s.axis, s.other_bend)).collect();
        assert_eq!(
            bends,
            vec![
                (Axis::Rl, 1.0),
                (Axis::Rl, -1.0),
                (Axis::Ap, 1.0),
                (Axis::Ap, -1.0)
            ]
        );
        for s in &swings {
            let i = if s.axis == Axis::Ap { 0 } else { 1 };
            let x: Vec<f64> = t[s.start..s.end].iter().map(|p| p[i]).collect();
            let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let b = if s.axis == Axis::Ap { 0.2 } else { 0.15 };
            assert!((peak - b).abs() < 1e-4);
            assert!(
                t[s.start..s.end]
                    .iter()
                    .all(|p| (p[1 - i] - s.other_bend).abs() < 1e-12)
            );
        }
        // Steps between ticks stay small: no jump the drives could not follow.
        let step = t
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).abs().max((w[1][1] - w[0][1]).abs()))
            .fold(0.0, f64::max);
        assert!(step < 4e-3, "{step}");
        // 9 s of board time at most.
        assert!(t.len() < 9_000, "{}", t.len());
    }

    #[test]
    fn the_swing_crosses_the_play_by_the_correction_the_compensator_makes() {
        // Width 0.2 rad in command at zero (edges of slope 1, 0.1 either side of x).
        let p = play(0.0);
        let droop = |b: f32| {
            Some(Droop {
                quadratic: 0.0,
                linear: b,
            })
        };
        // A correction of 0.2 rad over +-1 rad: half of 0.2 + 0.2.
        assert!((swing_amplitude(&p, droop(0.1), 1.0) - 0.2).abs() < 1e-6);
        // A small one, or none: half the width and the least margin past it.
        let least = 0.1 + MIN_SWING_RAD;
        assert!((swing_amplitude(&p, droop(0.01), 1.0) - least).abs() < 1e-6);
        assert!((swing_amplitude(&p, None, 1.0) - least).abs() < 1e-6);
        // An even droop's range is one-sided: 0.2 over +-1.
        let even = Some(Droop {
            quadratic: 0.2,
            linear: 0.0,
        });
        assert!((swing_amplitude(&p, even, 1.0) - 0.2).abs() < 1e-6);
        // Never past the largest swing.
        assert_eq!(swing_amplitude(&p, droop(0.2), 10.0), MAX_SWING_RAD);
    }

    #[test]
    fn the_fit_finds_the_narrowing_of_a_play_and_none_of_one_without() {
        for n_true in [0.0, 0.15, 0.4] {
            for axis in [Axis::Ap, Axis::Rl] {
                let (swings, run) = measured(&play(n_true), axis);
                let pairs: Vec<(Swing, &AxisRun)> = swings.iter().map(|s| (*s, &run)).collect();
                let f = fit(&play(0.0), &pairs).unwrap();
                assert!(
                    (f.narrowing_per_rad2 - n_true).abs() < 0.01,
                    "{n_true}: {f:?}"
                );
                assert!(f.rms < 1e-4, "{f:?}");
                assert!(f.rms <= f.rms_unscaled);
            }
        }
    }
}
