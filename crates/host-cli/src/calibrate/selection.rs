//! The hysteresis model an axis keeps: the information criterion that selects it, the gain it
//! gives the update, and the model as the calibration file stores it.

use zeroslack_core::droop::Droop;
use zeroslack_core::generalized_play::GeneralizedPlay;
use zeroslack_core::hysteresis::{AxisHysteresis, EnvelopePlay, PiModel};

use super::envelope_fit::EnvelopeFit;
use super::generalized_fit::GeneralizedFit;
use super::pi_fit::{AxisRun, PiFit, backlash};

/// The Bayesian information criterion `n ln(rms^2) + p ln(n)` of a fit of `p` parameters
/// to `n` samples with residual `rms`: the smaller wins.
pub(super) fn bic(rms: f64, p: usize, n: usize) -> f64 {
    let n = n.max(1) as f64;
    n * (rms * rms).max(f64::MIN_POSITIVE).ln() + p as f64 * n.ln()
}

/// The PI model's parameter count: `w0`, the play weights, the lag and the offset.
pub(super) fn pi_parameters(fit: &PiFit) -> usize {
    3 + usize::from(fit.model.count)
}

/// The gain of an axis and its standard error: the envelope play's centre line where one
/// was selected, else the PI model's static gain.
pub fn axis_gain(fit: &PiFit, envelope: Option<&EnvelopeFit>) -> (f64, f64) {
    match envelope {
        Some(e) => (e.model.gain, e.gain_se),
        None => (fit.model.static_gain(), fit.gain_se),
    }
}

/// The hysteresis of an axis as the file stores it, in the commands of the updated guess:
/// the update removes the gain `g`, so a command `x` of the runs is `x' = g x` of the update,
/// and a model `y = y0 + w F_r[x] - c v` becomes `y0 + (w / g) F_{g r}[x'] - (c / g) v'`
/// (the envelope play: gain 1, half-width `g r`, the same growth `k`; the generalized play:
/// its knots at `g x_j`, its lag `c / g`). The backlash is measured with that gain. The droop
/// is measured against the tip's own angles, so the gain does not change it.
///
/// The generalized play moves with `g`, as the update predicts the plant's gain, not with
/// the ratio of the controller's displacements per angle before and after the update (its
/// map from the tendons' stroke to the angle): the transmission grows with that
/// displacement, so the stroke ratio overshoots. Tried on the default plant without drifts
/// it took the fitted row from 0.91 to 1.21 deg, and on the softer tendons' variant the gain
/// error from -5..-10 % to +4..+9 %.
pub(super) fn measured_hysteresis(
    fit: &PiFit,
    envelope: Option<&EnvelopeFit>,
    generalized: Option<&GeneralizedFit>,
    runs: &[AxisRun],
    droop: Droop,
) -> AxisHysteresis {
    let (g, _) = axis_gain(fit, envelope);
    let offset = envelope.map_or(fit.model.offset_rad, |e| e.model.offset_rad);
    let mut m: PiModel = fit.model;
    let pi_gain = m.static_gain();
    m.linear /= pi_gain;
    for w in m.weights.iter_mut() {
        *w /= pi_gain;
    }
    for r in m.thresholds_rad.iter_mut() {
        *r *= pi_gain;
    }
    m.rate_lag_s /= pi_gain;
    let envelope = envelope.map(|e| EnvelopePlay {
        gain: 1.0,
        half_width_rad: e.model.half_width_rad * g,
        rate_lag_s: e.model.rate_lag_s / g,
        ..e.model
    });
    let generalized = generalized
        .map(|f| GeneralizedPlay {
            first_knot_rad: (f64::from(f.model.first_knot_rad) * g) as f32,
            knot_step_rad: (f64::from(f.model.knot_step_rad) * g) as f32,
            rate_lag_s: (f64::from(f.model.rate_lag_s) / g) as f32,
            ..f.model
        })
        .filter(|m| m.validate().is_ok());
    // The selected model only: two do not fit in one calibration frame.
    let envelope = envelope
        .filter(|e| e.validate().is_ok())
        .filter(|_| generalized.is_none());
    AxisHysteresis {
        backlash: backlash(runs, offset, g),
        model: m
            .validate()
            .is_ok()
            .then_some(m)
            .filter(|_| envelope.is_none() && generalized.is_none()),
        envelope,
        generalized,
        droop: Some(droop).filter(|d| *d != Droop::NONE && d.validate().is_ok()),
    }
}
