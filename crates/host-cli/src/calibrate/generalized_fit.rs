//! Fitting a generalized play ([`zeroslack_core::generalized_play`]) to uncompensated runs of
//! one axis: the measured angle against the commanded (= desired) one.
//!
//! The edges' values at the knots and the rate lag `c` are the unknowns. Given which edge the
//! play last touched, and at which tick, before each tracker sample, the model is linear in
//! them: a sample `y` at tick `k` whose play last moved along edge `e` at tick `j` gives the
//! row `gamma_e(x_j) - c v_k = y`, `gamma_e(x_j)` the linear interpolation between the two
//! knots around `x_j`. So the fit alternates: run the play with the current edges (from the
//! state nearest the run's first sample, as the plant's play after the runs before it), take
//! the contacts, solve the linear least squares, and move halfway to the solution (the contact
//! pattern changes with the edges, and the half step keeps the alternation from cycling), up
//! to `ITERATIONS` (40) times or until no knot moves by more than a microradian. Samples before
//! the play first touches an edge are held at the start state and give no row.
//!
//! A penalty `SMOOTHING * (v_{j-1} - 2 v_j + v_{j+1})` per interior knot and edge keeps the
//! edges straight where the data do not reach (the knots span 1.5 times the runs' largest
//! command, so the inverse's larger strokes stay within them) and smooth where they do. Its
//! weight was chosen offline, by fitting one uncompensated run of the default plant (60 deg,
//! 8 s) and predicting runs of 30 and 60 deg at 2, 8 and 32 s: 0.1 and 0.3 predict alike
//! (0.43-0.85 deg RMS), 1 and above start to flatten the edges' kinks (3: 0.63-0.92). `c` is kept `>= 0` by refitting without it when the free solution is negative.

use zeroslack_core::generalized_play::{GeneralizedPlay, GeneralizedState, MAX_KNOTS};
use zeroslack_core::hysteresis::{EnvelopePlay, RateEstimate};

use super::nnls::{Normal, solve_subset};
use super::pi_fit::AxisRun;

/// Weight of the second-difference penalty (per knot, in the units of the residual).
const SMOOTHING: f64 = 0.3;
/// Most alternations.
const ITERATIONS: usize = 40;
/// The knots span this many times the largest command of the runs.
const SPAN: f64 = 1.5;

/// A fitted generalized play with its statistics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeneralizedFit {
    /// The model.
    pub model: GeneralizedPlay,
    /// RMS residual of the fit (rad).
    pub rms: f64,
    /// Samples fitted.
    pub samples: usize,
}

impl GeneralizedFit {
    /// Parameters counted for the information criterion: every knot value and the lag (the
    /// penalty makes the effective count smaller, so this is conservative).
    pub fn parameters(&self) -> usize {
        2 * usize::from(self.model.count) + 1
    }
}

/// The edge's two knots around `x` and their weights.
fn hat(m: &GeneralizedPlay, x: f64) -> [(usize, f64); 2] {
    let n = usize::from(m.count);
    let s = (x - f64::from(m.first_knot_rad)) / f64::from(m.knot_step_rad);
    let j = s.floor().clamp(0.0, n.saturating_sub(2) as f64) as usize;
    let f = s - j as f64;
    [(j, 1.0 - f), (j + 1, f)]
}

/// A sample's contact: the edge (0 rising, 1 falling) and the command where the play last
/// moved along it.
type Contact = Option<(usize, f64)>;

/// The state nearest the run's first sample that its first command can hold: the plant's
/// play after the runs before it.
fn start_state(m: &GeneralizedPlay, run: &AxisRun) -> GeneralizedState {
    let first_y = run.samples.first().map_or(0.0, |(_, y)| *y);
    let first_x = run.commanded.first().copied().unwrap_or(0.0);
    m.holding(first_x, first_y, 0.0)
}

/// Runs the play over `run` from the state nearest its first sample; per tick the contact and
/// the reference rate.
fn contacts(m: &GeneralizedPlay, run: &AxisRun) -> Vec<(Contact, f64)> {
    let mut rate = RateEstimate::default();
    let mut z = start_state(m, run).output();
    let mut contact: Contact = None;
    run.commanded
        .iter()
        .map(|x| {
            let v = rate.update(*x, run.dt);
            let (lo, hi) = (m.rising(*x), m.falling(*x));
            if lo > z {
                z = lo;
                contact = Some((0, *x));
            } else if hi < z {
                z = hi;
                contact = Some((1, *x));
            }
            (contact, v)
        })
        .collect()
}

/// The least-squares system for the contacts of `m` on `runs`: columns the rising edge's
/// knots, the falling edge's, then `c`.
fn normal(m: &GeneralizedPlay, runs: &[AxisRun]) -> Normal {
    let n = usize::from(m.count);
    let k = 2 * n + 1;
    let mut eq = Normal::new(k);
    let mut row = vec![0.0; k];
    for run in runs {
        let ticks = contacts(m, run);
        for (tick, y) in &run.samples {
            let Some((Some((edge, x)), v)) = ticks.get(*tick).copied() else {
                continue;
            };
            row.iter_mut().for_each(|a| *a = 0.0);
            for (j, w) in hat(m, x) {
                if let Some(a) = row.get_mut(edge * n + j) {
                    *a = w;
                }
            }
            if let Some(a) = row.get_mut(2 * n) {
                *a = -v;
            }
            eq.add(&row, *y);
        }
    }
    for edge in 0..2 {
        for j in 1..n - 1 {
            row.iter_mut().for_each(|a| *a = 0.0);
            for (d, w) in [(j - 1, 1.0), (j, -2.0), (j + 1, 1.0)] {
                if let Some(a) = row.get_mut(edge * n + d) {
                    *a = SMOOTHING * w;
                }
            }
            eq.add(&row, 0.0);
        }
    }
    eq
}

/// The model with the solution `p` (knot values, then `c`) in place of `m`'s.
fn with_values(m: &GeneralizedPlay, p: &[f64]) -> GeneralizedPlay {
    let n = usize::from(m.count);
    let mut out = *m;
    for j in 0..n {
        if let (Some(r), Some(f)) = (out.rising_rad.get_mut(j), out.falling_rad.get_mut(j)) {
            *r = p.get(j).copied().unwrap_or(0.0) as f32;
            *f = p.get(n + j).copied().unwrap_or(0.0) as f32;
        }
    }
    out.rate_lag_s = p.get(2 * n).copied().unwrap_or(0.0).max(0.0) as f32;
    out
}

/// The least-squares solution of `eq`, `c >= 0`.
fn solve(eq: &Normal) -> Option<Vec<f64>> {
    let k = eq.k();
    let all: Vec<usize> = (0..k).collect();
    let p = solve_subset(eq, &all)?;
    if p.last().is_some_and(|c| *c >= 0.0) {
        return Some(p);
    }
    let mut p = solve_subset(eq, all.get(..k - 1)?)?;
    p.push(0.0);
    Some(p)
}

/// The sum of squared residuals of `m` on `runs` (from each run's first sample, as fitted)
/// and the number of samples.
fn sse(m: &GeneralizedPlay, runs: &[AxisRun]) -> (f64, usize) {
    let (mut s, mut count) = (0.0, 0);
    for run in runs {
        let mut rate = RateEstimate::default();
        let mut state = start_state(m, run);
        let pred: Vec<f64> = run
            .commanded
            .iter()
            .map(|x| m.output(&mut state, *x, rate.update(*x, run.dt)))
            .collect();
        for (k, y) in &run.samples {
            if let Some(p) = pred.get(*k) {
                s += (p - y) * (p - y);
                count += 1;
            }
        }
    }
    (s, count)
}

/// A play with [`MAX_KNOTS`] knots spanning `SPAN` times `reach` (rad) each way, its edges
/// and lag at 0.
fn knot_grid(reach: f64) -> GeneralizedPlay {
    let half = SPAN * reach;
    GeneralizedPlay {
        first_knot_rad: -half as f32,
        knot_step_rad: (2.0 * half / (MAX_KNOTS - 1) as f64) as f32,
        count: MAX_KNOTS as u8,
        rising_rad: [0.0; MAX_KNOTS],
        falling_rad: [0.0; MAX_KNOTS],
        rate_lag_s: 0.0,
        narrowing_per_rad2: 0.0,
    }
}

/// Fits a generalized play to `runs`, starting from `start` (the envelope play fitted to the
/// same runs, whose straight edges are a generalized play's). `None` without samples, or when
/// the fitted edges are not a valid model (an edge that falls, or edges that cross).
pub fn fit(runs: &[AxisRun], start: &EnvelopePlay) -> Option<GeneralizedFit> {
    let reach = runs
        .iter()
        .flat_map(|r| r.commanded.iter())
        .fold(0.0f64, |m, x| m.max(x.abs()));
    if !(reach > 0.0 && reach.is_finite()) {
        return None;
    }
    let n = MAX_KNOTS;
    let mut m = GeneralizedPlay {
        rate_lag_s: start.rate_lag_s as f32,
        ..knot_grid(reach)
    };
    for j in 0..n {
        let x = m.knot(j);
        let h = start.half_width(x);
        if let (Some(r), Some(f)) = (m.rising_rad.get_mut(j), m.falling_rad.get_mut(j)) {
            *r = (start.offset_rad + start.gain * (x - h)) as f32;
            *f = (start.offset_rad + start.gain * (x + h)) as f32;
        }
    }
    let mut p: Vec<f64> = m
        .rising_rad
        .iter()
        .chain(m.falling_rad.iter())
        .chain([m.rate_lag_s].iter())
        .map(|v| f64::from(*v))
        .collect();
    for _ in 0..ITERATIONS {
        let eq = normal(&m, runs);
        if eq.rows <= eq.k() {
            return None;
        }
        let next = solve(&eq)?;
        let moved = next
            .iter()
            .zip(&p)
            .take(2 * n)
            .fold(0.0f64, |d, (a, b)| d.max((a - b).abs()));
        p = p.iter().zip(&next).map(|(a, b)| 0.5 * (a + b)).collect();
        m = with_values(&m, &p);
        if moved < 1e-6 {
            break;
        }
    }
    m.validate().ok()?;
    let (s, count) = sse(&m, runs);
    (count > 0).then(|| GeneralizedFit {
        model: m,
        rms: (s / count as f64).sqrt(),
        samples: count,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A start with straight edges, far from the truth's.
    const START: EnvelopePlay = EnvelopePlay {
        offset_rad: 0.0,
        gain: 1.0,
        half_width_rad: 0.1,
        width_per_rad: 0.1,
        rate_lag_s: 0.0,
    };

    fn run(truth: &GeneralizedPlay, a: f64, p: f64) -> AxisRun {
        let mut state = GeneralizedState::default();
        AxisRun::sinusoid(a, p, |x, v| truth.output(&mut state, x, v))
    }

    /// A tendon-sheath loop: steep where the pulled tendon releases, shallow where it pulls,
    /// as a generalized play with its knots where the fit puts them.
    fn truth(reach: f64) -> GeneralizedPlay {
        let n = MAX_KNOTS;
        let mut m = GeneralizedPlay {
            rate_lag_s: 0.004,
            ..knot_grid(reach)
        };
        // Rising: release slope 1.35 below zero, pull slope 0.9 above; falling mirrored;
        // both shifted by an offset of 0.01.
        let rising = |x: f64| if x < 0.0 { 1.35 * x } else { 0.9 * x } - 0.07;
        for j in 0..n {
            let x = m.knot(j);
            m.rising_rad[j] = (rising(x) + 0.01) as f32;
            m.falling_rad[j] = (0.01 - rising(-x)) as f32;
        }
        m.validate().unwrap();
        m
    }

    #[test]
    fn the_edges_of_a_known_play_are_recovered_from_an_envelope_start() {
        let t = truth(1.0);
        let runs = [run(&t, 1.0, 8.0), run(&t, 0.5, 2.0)];
        let f = fit(&runs, &START).unwrap();
        assert!(f.rms < 2e-3, "{f:?}");
        // Where the runs reach (|x| <= 1 rad), the edges are the truth's.
        for x in [-0.9, -0.5, -0.1, 0.1, 0.5, 0.9] {
            assert!(
                (f.model.rising(x) - t.rising(x)).abs() < 5e-3,
                "rising at {x}: {f:?}"
            );
            assert!(
                (f.model.falling(x) - t.falling(x)).abs() < 5e-3,
                "falling at {x}: {f:?}"
            );
        }
        assert!(
            (f64::from(f.model.rate_lag_s) - 0.004).abs() < 1e-3,
            "{f:?}"
        );
    }

    #[test]
    fn runs_without_motion_are_refused() {
        let still = AxisRun {
            commanded: vec![0.0; 100],
            dt: 1e-3,
            samples: vec![(0, 0.0), (50, 0.0)],
        };
        assert!(fit(&[still], &START).is_none());
    }
}
