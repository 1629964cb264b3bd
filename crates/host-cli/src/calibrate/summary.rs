//! The lines `zeroslack calibrate` prints after its iterations, and the file header's reason
//! for stopping.

use zeroslack_core::droop::Droop;

use super::identify::DroopFit;
use super::{Outcome, SETTLED_GAIN, band};

/// The summary's line of the section's length and the tip's offset from its arc.
pub(super) fn tip_summary(outcome: &Outcome) -> String {
    let Some(it) = outcome.iterations.last() else {
        return "tip: not measured".to_owned();
    };
    let ([x, y, z], [sx, sy, sz]) = it.tip_offset;
    format!(
        "tip: section length {:.2} mm; the tip off its arc by [{:+.3}, {:+.3}, {:+.3}] mm (+-{:.3}, {:.3}, {:.3}; the section's sag, which the model tip adds)",
        it.next_l0.0 * 1e3,
        x * 1e3,
        y * 1e3,
        z * 1e3,
        1.96 * sx * 1e3,
        1.96 * sy * 1e3,
        1.96 * sz * 1e3,
    )
}

/// The droop line of the summary: each idle axis's measured droop and whether the fitted
/// compensator removes it (see [`super::droop_choice::applied_droop`]).
pub(super) fn droop_summary(outcome: &Outcome) -> String {
    let Some(it) = outcome.iterations.last() else {
        return "droop: not measured".to_owned();
    };
    let [h_ap, h_rl] = &outcome.params.hysteresis;
    let part = |name: &str, other: &str, fit: &DroopFit, applied: Option<Droop>| match applied {
        Some(d) => format!(
            "{name} {:+.5} /deg and {:+.4} per deg of {other} (removed)",
            fit.q.to_radians(),
            d.linear
        ),
        None => format!("{name} {:+.5} /deg (not removed)", fit.q.to_radians()),
    };
    format!(
        "droop: {}, {} (the fitted compensator removes a droop and coupling of at least 1 deg at the amplitude, measured before a layout update of at most 3 deg)",
        part("AP per RL^2", "RL", &it.droop[1], h_ap.droop),
        part("RL per AP^2", "AP", &it.droop[0], h_rl.droop),
    )
}

/// Why the loop stopped, for the printed summary and the file's header.
pub(super) fn stop_reason(outcome: &Outcome, tolerance: f64) -> String {
    if outcome.converged {
        format!("converged (change below {tolerance})")
    } else if outcome.gain_settled {
        format!(
            "settled (gains within {:.0} % of 1, last change above {tolerance})",
            100.0 * SETTLED_GAIN
        )
    } else {
        format!("not converged (last change above {tolerance})")
    }
}

/// The line naming each axis's fitted compensator (the model the file holds) with its fit's
/// in-sample residual.
pub(super) fn compensator_summary(outcome: &Outcome) -> String {
    let last = outcome.iterations.last();
    let axes: Vec<String> = ["AP", "RL"]
        .iter()
        .enumerate()
        .map(|(axis, name)| {
            let h = outcome
                .params
                .hysteresis
                .get(axis)
                .copied()
                .unwrap_or_default();
            let rms = |f: Option<f64>| {
                f.map_or(String::new(), |r| {
                    format!(" (residual {:.2} deg)", r.to_degrees())
                })
            };
            let model = if h.generalized.is_some() {
                let r = last
                    .and_then(|i| i.generalized.get(axis).copied().flatten())
                    .map(|g| g.rms);
                format!("generalized play{}", rms(r))
            } else if h.envelope.is_some() {
                let r = last
                    .and_then(|i| i.envelopes.get(axis).copied().flatten())
                    .map(|e| e.rms);
                format!("envelope play{}", rms(r))
            } else if h.model.is_some() {
                let r = last.and_then(|i| i.models.get(axis)).map(|m| m.rms);
                format!("Prandtl-Ishlinskii model{}", rms(r))
            } else {
                "none (no valid model)".to_owned()
            };
            format!("{name} {model}")
        })
        .collect();
    format!(
        "fitted compensator (--compensator fitted): {}",
        axes.join(", ")
    )
}

/// The line of each generalized play's narrowing in the other axis's bend, with the band
/// run's residual before and after it.
pub(super) fn band_summary(outcome: &Outcome) -> String {
    let part = |name: &str, other: &str, f: Option<&band::NarrowingFit>| {
        f.map_or_else(
            || format!("{name} not fitted (no generalized play)"),
            |f| {
                let a = 60f64.to_radians();
                format!(
                    "{name} {:.3e} per deg^2 of {other} (band {:.0} % at {other} 60 deg; swings of {:.1} deg, residual {:.2} -> {:.2} deg)",
                    f.narrowing_per_rad2 * (std::f64::consts::PI / 180.0).powi(2),
                    100.0 * (1.0 - f.narrowing_per_rad2 * a * a).max(zeroslack_core::generalized_play::MIN_BAND_SCALE),
                    f.swing_rad.to_degrees(),
                    f.rms_unscaled.to_degrees(),
                    f.rms.to_degrees()
                )
            },
        )
    };
    format!(
        "band in the other axis's bend: {}, {}",
        part("AP", "RL", outcome.band[0].as_ref()),
        part("RL", "AP", outcome.band[1].as_ref())
    )
}
