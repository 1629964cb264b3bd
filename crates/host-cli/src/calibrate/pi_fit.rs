//! Fitting a Prandtl-Ishlinskii model ([`zeroslack_core::hysteresis`]) to uncompensated runs of
//! one axis: the measured angle against the commanded (= desired) one.
//!
//! For a fixed structure (play count `n`, thresholds `r_i = R (i / n)^2`, with or without the
//! rate lag) the model is linear in its parameters: each tracker sample gives one row
//! `[x, F_r1[x], ..., F_rn[x], -v, 1, -1] . [w0 - w_min, w_1, ..., w_n, c, y0+, y0-] = y - w_min x`,
//! with `x` the commanded angle and `v` its rate at the sample's time, the plays run at the
//! board's tick rate from rest at the start of each run. Non-negative least squares
//! ([`super::nnls`]) keeps every weight and the lag `>= 0` (so the model is monotone and
//! invertible) and `w0 >= w_min`; the offset `y0 = y0+ - y0-` takes either sign.
//!
//! The play count is selected by held-out error: each run is left out in turn, the model
//! fitted to the others predicts it, and the count with the smallest pooled held-out RMS wins
//! (a larger count must win by 1 %). The runs differ in amplitude and speed, so the held-out
//! error rewards what carries over between them. The rate lag is always a column: the
//! non-negative fit sets it to 0 when the data show no rate dependence (with two runs, a
//! held-out test of the lag alone extrapolates from one speed to the other and was found to
//! reject it even where it halves the fit's residual). A pure delay between command and tip
//! shows up in the lag too, as its first-order term `d v`.

use zeroslack_core::hysteresis::{Backlash, MAX_PLAYS, PiModel, RateEstimate, play};

use super::nnls::{Normal, inverse_subset, nnls};

/// Smallest `w0`: keeps the inverse's slope after a reversal bounded (1 / w_min).
pub const W_MIN: f64 = 0.02;

/// The candidate play counts.
const COUNTS: [usize; 5] = [1, 2, 3, 4, MAX_PLAYS];

/// One uncompensated run of one axis.
#[derive(Debug, Clone, PartialEq)]
pub struct AxisRun {
    /// The commanded angle (rad) per board tick, from rest.
    pub commanded: Vec<f64>,
    /// Board tick length (s).
    pub dt: f64,
    /// Tracker samples: (tick index into `commanded`, measured angle on the axis (rad)).
    pub samples: Vec<(usize, f64)>,
}

#[cfg(test)]
impl AxisRun {
    /// Two cycles of a sinusoid of amplitude `a` (rad) and period `p` (s) at 1 kHz through
    /// `output` (command and its rate to the measured angle), sampled every 25 ticks as the
    /// tracker does: the fits' tests' runs.
    pub fn sinusoid(a: f64, p: f64, mut output: impl FnMut(f64, f64) -> f64) -> Self {
        let dt = 1e-3;
        let n = (2.0 * p / dt) as usize;
        let commanded: Vec<f64> = (0..n)
            .map(|k| a * (2.0 * std::f64::consts::PI * k as f64 * dt / p).sin())
            .collect();
        let mut rate = RateEstimate::default();
        let y: Vec<f64> = commanded
            .iter()
            .map(|x| output(*x, rate.update(*x, dt)))
            .collect();
        Self {
            samples: (0..n)
                .step_by(25)
                .filter_map(|k| Some((k, *y.get(k)?)))
                .collect(),
            commanded,
            dt,
        }
    }
}

/// A fitted model with its statistics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PiFit {
    /// The model.
    pub model: PiModel,
    /// RMS residual of the fit (rad).
    pub rms: f64,
    /// Pooled held-out RMS of the selected structure (rad).
    pub heldout_rms: f64,
    /// Standard error of the static gain `w0 + sum w_i`.
    pub gain_se: f64,
    /// Standard error of the offset `y0` (rad).
    pub offset_se: f64,
    /// Samples fitted.
    pub samples: usize,
}

/// The model structure: play count, largest threshold (rad), rate lag on or off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Structure {
    /// Plays.
    pub count: usize,
    /// Largest threshold `R` (rad).
    pub r_max: f64,
    /// Whether the rate lag is fitted.
    pub rate: bool,
}

impl Structure {
    fn thresholds(&self) -> [f64; MAX_PLAYS] {
        let mut r = [0.0; MAX_PLAYS];
        let n = self.count.clamp(1, MAX_PLAYS) as f64;
        for (i, ri) in r.iter_mut().enumerate().take(self.count) {
            let f = (i + 1) as f64 / n;
            *ri = self.r_max * f * f;
        }
        r
    }

    fn columns(&self) -> usize {
        1 + self.count + usize::from(self.rate) + 2
    }
}

/// The rows of `run` for `s`: `(features, target)` per tracker sample.
fn rows(run: &AxisRun, s: &Structure) -> Vec<(Vec<f64>, f64)> {
    let r = s.thresholds();
    let mut z = [0.0; MAX_PLAYS];
    let mut rate = RateEstimate::default();
    let mut features = Vec::with_capacity(run.commanded.len());
    for x in &run.commanded {
        let v = rate.update(*x, run.dt);
        let mut row = Vec::with_capacity(s.columns());
        row.push(*x);
        for (zi, ri) in z.iter_mut().zip(r.iter()).take(s.count) {
            *zi = play(*x, *ri, *zi);
            row.push(*zi);
        }
        if s.rate {
            row.push(-v);
        }
        row.push(1.0);
        row.push(-1.0);
        features.push(row);
    }
    run.samples
        .iter()
        .filter_map(|(k, y)| {
            let f = features.get(*k)?;
            let x = f.first()?;
            Some((f.clone(), y - W_MIN * x))
        })
        .collect()
}

/// The solution of `n` (unscaled) by NNLS on unit-scaled columns.
pub(super) fn solve(n: &Normal) -> Vec<f64> {
    let d = n.scales();
    let mut scaled = n.clone();
    let k = n.k();
    for i in 0..k {
        for j in 0..k {
            if let (Some(g), Some(di), Some(dj)) = (scaled.g.get_mut(i * k + j), d.get(i), d.get(j))
            {
                *g /= di * dj;
            }
        }
        if let (Some(h), Some(di)) = (scaled.h.get_mut(i), d.get(i)) {
            *h /= di;
        }
    }
    nnls(&scaled)
        .iter()
        .zip(d.iter())
        .map(|(x, di)| x / di)
        .collect()
}

fn model_of(s: &Structure, x: &[f64]) -> PiModel {
    let mut m = PiModel::identity();
    m.linear = W_MIN + x.first().copied().unwrap_or(0.0);
    m.count = s.count as u8;
    m.thresholds_rad = s.thresholds();
    for (w, v) in m.weights.iter_mut().zip(x.iter().skip(1)).take(s.count) {
        *w = *v;
    }
    let mut next = 1 + s.count;
    if s.rate {
        m.rate_lag_s = x.get(next).copied().unwrap_or(0.0);
        next += 1;
    }
    m.offset_rad = x.get(next).copied().unwrap_or(0.0) - x.get(next + 1).copied().unwrap_or(0.0);
    m
}

fn fit_structure(runs: &[&AxisRun], s: &Structure) -> Option<(PiModel, Normal, Vec<f64>)> {
    let mut n = Normal::new(s.columns());
    for run in runs {
        for (a, b) in rows(run, s) {
            n.add(&a, b);
        }
    }
    if n.rows <= s.columns() {
        return None;
    }
    let x = solve(&n);
    Some((model_of(s, &x), n, x))
}

/// Sum of squared prediction errors of `m` on `run` and the sample count.
pub fn prediction_sse(m: &PiModel, run: &AxisRun) -> (f64, usize) {
    let Ok(mut op) = m.operator() else {
        return (f64::INFINITY, 0);
    };
    let mut rate = RateEstimate::default();
    let pred: Vec<f64> = run
        .commanded
        .iter()
        .map(|x| {
            let v = rate.update(*x, run.dt);
            m.output(&mut op, *x, v)
        })
        .collect();
    let mut sse = 0.0;
    let mut count = 0;
    for (k, y) in &run.samples {
        if let Some(p) = pred.get(*k) {
            sse += (p - y) * (p - y);
            count += 1;
        }
    }
    (sse, count)
}

/// Selects the structure by leave-one-run-out error and fits it to every run (module docs);
/// `r_max` is the largest threshold (rad). `None` with fewer than two runs or no samples.
pub fn select_and_fit(runs: &[AxisRun], r_max: f64) -> Option<PiFit> {
    if runs.len() < 2 {
        return None;
    }
    let mut best: Option<(f64, Structure)> = None;
    for count in COUNTS {
        {
            let s = Structure {
                count,
                r_max,
                rate: true,
            };
            let (mut sse, mut n) = (0.0, 0usize);
            for left_out in 0..runs.len() {
                let train: Vec<&AxisRun> = runs
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| *i != left_out)
                    .map(|(_, r)| r)
                    .collect();
                let Some((m, _, _)) = fit_structure(&train, &s) else {
                    continue;
                };
                if let Some(run) = runs.get(left_out) {
                    let (e, c) = prediction_sse(&m, run);
                    sse += e;
                    n += c;
                }
            }
            if n == 0 {
                continue;
            }
            let rms = (sse / n as f64).sqrt();
            // A more complex structure must beat the simpler one by 1 %.
            if best.is_none_or(|(b, _)| rms < 0.99 * b) {
                best = Some((rms, s));
            }
        }
    }
    let (heldout_rms, s) = best?;
    let all: Vec<&AxisRun> = runs.iter().collect();
    let (model, normal, x) = fit_structure(&all, &s)?;
    let sse = normal.sse(&x);
    let dof = normal.rows.saturating_sub(s.columns()).max(1);
    let sigma2 = sse / dof as f64;
    // Covariance of the active set (the columns off their bound), as for an unconstrained fit
    // on those columns. Samples are treated as independent: an optimistic interval where the
    // residual is correlated in time.
    let active: Vec<usize> = x
        .iter()
        .enumerate()
        .filter(|(_, v)| **v > 0.0)
        .map(|(i, _)| i)
        .collect();
    let gain_cols: Vec<usize> = (0..=s.count).collect();
    let offset_cols = [s.columns() - 2, s.columns() - 1];
    let (mut gain_var, mut offset_var) = (0.0, 0.0);
    if let Some(inv) = inverse_subset(&normal, &active) {
        let m = active.len();
        for (a, ca) in active.iter().enumerate() {
            for (b, cb) in active.iter().enumerate() {
                let c = inv.get(a * m + b).copied().unwrap_or(0.0) * sigma2;
                if gain_cols.contains(ca) && gain_cols.contains(cb) {
                    gain_var += c;
                }
                if offset_cols.contains(ca) && offset_cols.contains(cb) {
                    let sign = if ca == cb { 1.0 } else { -1.0 };
                    offset_var += sign * c;
                }
            }
        }
    }
    Some(PiFit {
        model,
        rms: (sse / normal.rows.max(1) as f64).sqrt(),
        heldout_rms,
        gain_se: gain_var.max(0.0).sqrt(),
        offset_se: offset_var.max(0.0).sqrt(),
        samples: normal.rows,
    })
}

/// The backlash per direction (rad) measured from the runs, given the fitted offset `y0` and
/// static gain `g`: the median of `x - (y - y0) / g` over samples where the command rises
/// faster than 30 % of its peak rate (the lag), and of `(y - y0) / g - x` where it falls as
/// fast (the lead), each at least 0. `None` without samples in both directions.
pub fn backlash(runs: &[AxisRun], offset: f64, gain: f64) -> Option<Backlash> {
    let (mut up, mut down) = (Vec::new(), Vec::new());
    for run in runs {
        let mut rate = RateEstimate::default();
        let rates: Vec<f64> = run
            .commanded
            .iter()
            .map(|x| rate.update(*x, run.dt))
            .collect();
        let peak = rates.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (k, y) in &run.samples {
            let (Some(x), Some(v)) = (run.commanded.get(*k), rates.get(*k)) else {
                continue;
            };
            let e = x - (y - offset) / gain;
            if *v > 0.3 * peak {
                up.push(e);
            } else if *v < -0.3 * peak {
                down.push(-e);
            }
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    };
    Some(Backlash {
        rising_rad: median(&mut up)?.max(0.0) as f32,
        falling_rad: median(&mut down)?.max(0.0) as f32,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(truth: &PiModel, a: f64, p: f64) -> AxisRun {
        let mut op = truth.operator().unwrap();
        AxisRun::sinusoid(a, p, |x, v| truth.output(&mut op, x, v))
    }

    #[test]
    fn a_model_of_the_fitted_structure_is_recovered() {
        let s = Structure {
            count: 3,
            r_max: 0.3,
            rate: true,
        };
        let mut truth = PiModel::identity();
        truth.linear = 0.3;
        truth.count = 3;
        truth.thresholds_rad = s.thresholds();
        truth.weights[..3].copy_from_slice(&[0.2, 0.0, 0.4]);
        truth.rate_lag_s = 0.03;
        truth.offset_rad = -0.02;
        let runs = [run(&truth, 1.0, 8.0), run(&truth, 0.5, 2.0)];
        let fit = select_and_fit(&runs, 0.3).unwrap();
        assert!(fit.heldout_rms < 1e-6, "{fit:?}");
        assert!((fit.model.static_gain() - 0.9).abs() < 1e-6, "{fit:?}");
        assert!((fit.model.offset_rad + 0.02).abs() < 1e-6);
        assert!((fit.model.rate_lag_s - 0.03).abs() < 1e-6);
        let b = backlash(&runs, fit.model.offset_rad, fit.model.static_gain()).unwrap();
        assert!(b.rising_rad > 0.0 && b.falling_rad > 0.0, "{b:?}");
        assert!(
            (b.rising_rad - b.falling_rad).abs() < 0.02,
            "symmetric loop: {b:?}"
        );
    }

    #[test]
    fn too_few_runs_fit_nothing() {
        let runs = [run(&PiModel::identity(), 1.0, 4.0)];
        assert!(select_and_fit(&runs, 0.3).is_none());
    }
}
