//! Fitting an envelope play ([`zeroslack_core::hysteresis::EnvelopePlay`]) to uncompensated
//! runs of one axis: the measured angle against the commanded (= desired) one.
//!
//! For fixed `(r, k)` the model `y = y0 + g z - c v` is linear in `(g, c, y0)`: each tracker
//! sample gives the row `[z, -v, 1, -1] . [g, c, y0+, y0-] = y`, `z` the play
//! `max(x - h(x), min(x + h(x), z-))`, `h(x) = r + k |x|`, run at the board's tick rate from
//! rest at the start of each run, and non-negative least squares keeps `g` and `c >= 0`.
//! `(r, k)` are found by a grid over `r in [0, r_max]`, `k in [0, K_MAX]`, refined twice
//! around the best point at a quarter of the spacing. The held-out RMS fits every run but one
//! and predicts that one, pooled over the runs, as for the PI model ([`super::pi_fit`]), so
//! the two can be compared.

use zeroslack_core::hysteresis::{EnvelopePlay, EnvelopeState, RateEstimate};

use super::nnls::{Normal, inverse_subset};
use super::pi_fit::{AxisRun, solve};

/// Largest growth `k` of the half-width searched.
const K_MAX: f64 = 0.6;
/// Grid points per parameter.
const GRID: usize = 13;

/// A fitted envelope play with its statistics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvelopeFit {
    /// The model.
    pub model: EnvelopePlay,
    /// RMS residual of the fit (rad).
    pub rms: f64,
    /// Pooled held-out RMS (rad).
    pub heldout_rms: f64,
    /// Standard error of the centre-line gain `g`.
    pub gain_se: f64,
    /// Standard error of the offset `y0` (rad).
    pub offset_se: f64,
}

/// The least-squares system of `runs` for half-width `r` and growth `k`.
fn normal(runs: &[&AxisRun], r: f64, k: f64) -> Normal {
    let shape = EnvelopePlay {
        offset_rad: 0.0,
        gain: 1.0,
        half_width_rad: r,
        width_per_rad: k,
        rate_lag_s: 0.0,
    };
    let mut n = Normal::new(4);
    for run in runs {
        let mut state = EnvelopeState::default();
        let mut rate = RateEstimate::default();
        let rows: Vec<[f64; 4]> = run
            .commanded
            .iter()
            .map(|x| {
                let v = rate.update(*x, run.dt);
                [shape.play(&mut state, *x), -v, 1.0, -1.0]
            })
            .collect();
        for (tick, y) in &run.samples {
            if let Some(a) = rows.get(*tick) {
                n.add(a, *y);
            }
        }
    }
    n
}

fn model_of(r: f64, k: f64, x: &[f64]) -> EnvelopePlay {
    let at = |i: usize| x.get(i).copied().unwrap_or(0.0);
    EnvelopePlay {
        offset_rad: at(2) - at(3),
        gain: at(0),
        half_width_rad: r,
        width_per_rad: k,
        rate_lag_s: at(1),
    }
}

/// The best `(r, k)` for `runs` by grid search with refinement, its solution and system.
fn search(runs: &[&AxisRun], r_max: f64) -> Option<(EnvelopePlay, Normal, Vec<f64>)> {
    let (mut r0, mut k0) = (0.5 * r_max, 0.5 * K_MAX);
    let (mut dr, mut dk) = (r_max / (GRID - 1) as f64, K_MAX / (GRID - 1) as f64);
    let mut best: Option<(f64, f64, f64)> = None;
    for _ in 0..3 {
        let half = (GRID / 2) as f64;
        for i in 0..GRID {
            for j in 0..GRID {
                let r = r0 + (i as f64 - half) * dr;
                let k = k0 + (j as f64 - half) * dk;
                if !(0.0..=r_max).contains(&r) || !(0.0..=K_MAX).contains(&k) {
                    continue;
                }
                let n = normal(runs, r, k);
                if n.rows <= 4 {
                    return None;
                }
                let sse = n.sse(&solve(&n));
                if best.is_none_or(|(b, _, _)| sse < b) {
                    best = Some((sse, r, k));
                }
            }
        }
        let (_, r, k) = best?;
        (r0, k0) = (r, k);
        dr *= 0.25;
        dk *= 0.25;
    }
    let n = normal(runs, r0, k0);
    let x = solve(&n);
    let m = model_of(r0, k0, &x);
    m.validate().is_ok().then_some((m, n, x))
}

/// Sum of squared prediction errors of `m` on `run` and the sample count.
fn prediction_sse(m: &EnvelopePlay, run: &AxisRun) -> (f64, usize) {
    let mut state = EnvelopeState::default();
    let mut rate = RateEstimate::default();
    let pred: Vec<f64> = run
        .commanded
        .iter()
        .map(|x| m.output(&mut state, *x, rate.update(*x, run.dt)))
        .collect();
    run.samples
        .iter()
        .filter_map(|(k, y)| pred.get(*k).map(|p| (p - y) * (p - y)))
        .fold((0.0, 0), |(s, n), e| (s + e, n + 1))
}

/// Fits the envelope play to `runs` with half-widths up to `r_max` (rad), and its held-out
/// RMS. `None` with fewer than two runs or too few samples.
pub fn fit(runs: &[AxisRun], r_max: f64) -> Option<EnvelopeFit> {
    if runs.len() < 2 {
        return None;
    }
    let (mut sse, mut count) = (0.0, 0usize);
    for left_out in 0..runs.len() {
        let train: Vec<&AxisRun> = runs
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != left_out)
            .map(|(_, r)| r)
            .collect();
        if let (Some((m, _, _)), Some(run)) = (search(&train, r_max), runs.get(left_out)) {
            let (e, c) = prediction_sse(&m, run);
            sse += e;
            count += c;
        }
    }
    let all: Vec<&AxisRun> = runs.iter().collect();
    let (model, n, x) = search(&all, r_max)?;
    let fit_sse = n.sse(&x);
    let sigma2 = fit_sse / n.rows.saturating_sub(4).max(1) as f64;
    // Standard errors of the active columns, (r, k) held at the optimum (so the intervals
    // are optimistic by their uncertainty too).
    let active: Vec<usize> = (0..4)
        .filter(|i| x.get(*i).is_some_and(|v| *v > 0.0))
        .collect();
    let (mut gain_var, mut offset_var) = (0.0, 0.0);
    if let Some(inv) = inverse_subset(&n, &active) {
        let m = active.len();
        for (a, ca) in active.iter().enumerate() {
            for (b, cb) in active.iter().enumerate() {
                let c = inv.get(a * m + b).copied().unwrap_or(0.0) * sigma2;
                if *ca == 0 && *cb == 0 {
                    gain_var += c;
                }
                if *ca >= 2 && *cb >= 2 {
                    offset_var += if ca == cb { c } else { -c };
                }
            }
        }
    }
    Some(EnvelopeFit {
        model,
        rms: (fit_sse / n.rows.max(1) as f64).sqrt(),
        heldout_rms: if count > 0 {
            (sse / count as f64).sqrt()
        } else {
            f64::INFINITY
        },
        gain_se: gain_var.max(0.0).sqrt(),
        offset_se: offset_var.max(0.0).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(truth: &EnvelopePlay, a: f64, p: f64) -> AxisRun {
        let mut state = EnvelopeState::default();
        AxisRun::sinusoid(a, p, |x, v| truth.output(&mut state, x, v))
    }

    #[test]
    fn a_widening_loop_is_recovered() {
        let truth = EnvelopePlay {
            offset_rad: 0.02,
            gain: 1.05,
            half_width_rad: 0.08,
            width_per_rad: 0.15,
            rate_lag_s: 0.004,
        };
        let runs = [run(&truth, 1.0, 8.0), run(&truth, 0.5, 2.0)];
        let f = fit(&runs, 0.3).unwrap();
        let m = f.model;
        assert!(f.heldout_rms < 2e-3, "{f:?}");
        assert!((m.gain / truth.gain - 1.0).abs() < 0.01, "{f:?}");
        assert!(
            (m.half_width_rad - truth.half_width_rad).abs() < 0.005,
            "{f:?}"
        );
        assert!(
            (m.width_per_rad - truth.width_per_rad).abs() < 0.01,
            "{f:?}"
        );
        assert!((m.offset_rad - truth.offset_rad).abs() < 1e-3, "{f:?}");
        assert!(fit(&runs[..1], 0.3).is_none());
    }
}
