//! The calibration file's `[identified]` and `[residuals]`: each identified parameter with its
//! interval, and each fit's residual.

use zeroslack_core::params::CatheterParams;

use super::identify::{rotated, stiffness_for_gain_secant};
use super::{Outcome, axis_gain};
use crate::calibration_file::{Estimate, FitReport};

/// Each identified parameter of the last iteration with its 95 % interval (1.96 standard
/// errors, propagated through the stiffness step's secant), and the fits' residuals.
pub fn fit_report(initial: CatheterParams<4>, outcome: &Outcome) -> FitReport {
    let mut r = FitReport::default();
    let Some(it) = outcome.iterations.last() else {
        return r;
    };
    let z = 1.96;
    let mut est = |key: &str, value: f64, lo: f64, hi: f64| {
        r.identified.insert(
            key.to_owned(),
            Estimate {
                value,
                ci95_low: lo.min(hi),
                ci95_high: hi.max(lo),
            },
        );
    };
    let (l0, l0_se) = it.next_l0;
    est("l0_m", l0, l0 - z * l0_se, l0 + z * l0_se);
    let (offset, offset_se) = it.tip_offset;
    for ((axis, o), se) in ["x", "y", "z"].iter().zip(offset).zip(offset_se) {
        est(&format!("tip_offset_{axis}_m"), o, o - z * se, o + z * se);
    }
    let mut ran = rotated(&initial, &initial, it.rotation);
    ran.kb = it.kb;
    ran.l0 = it.l0;
    for (axis, (key, (fit, env))) in [
        ("kb_x_nm2", (&it.models[0], &it.envelopes[0])),
        ("kb_y_nm2", (&it.models[1], &it.envelopes[1])),
    ]
    .into_iter()
    .enumerate()
    {
        let (g, gain_se) = axis_gain(fit, env.as_ref());
        let before = it.transmission_before.get(axis).copied().flatten();
        let at = |gain: f64| {
            stiffness_for_gain_secant(&ran, axis, gain, l0, before).map_or(f64::NAN, |(kb, _)| kb)
        };
        let kb = it.next_kb.get(axis).copied().unwrap_or(f64::NAN);
        est(key, kb, at(g + z * gain_se), at(g - z * gain_se));
        let name = if axis == 0 { "ap" } else { "rl" };
        est(
            &format!("{name}_static_gain"),
            g,
            g - z * gain_se,
            g + z * gain_se,
        );
        let (y0, se) = env.map_or((fit.model.offset_rad, fit.offset_se), |e| {
            (e.model.offset_rad, e.offset_se)
        });
        let (y0, se) = (y0.to_degrees(), se.to_degrees());
        est(
            &format!("{name}_zero_offset_deg"),
            y0,
            y0 - z * se,
            y0 + z * se,
        );
    }
    let g = 0.5
        * (axis_gain(&it.models[0], it.envelopes[0].as_ref()).0
            + axis_gain(&it.models[1], it.envelopes[1].as_ref()).0);
    let rot_se = 0.5 * it.ap.coupling_se.hypot(it.rl.coupling_se) / g.max(1e-9);
    let rot = it.next_rotation.to_degrees();
    est(
        "layout_rotation_deg",
        rot,
        rot - z * rot_se.to_degrees(),
        rot + z * rot_se.to_degrees(),
    );
    let sym = 0.5 * (it.ap.coupling + it.rl.coupling);
    est(
        "cross_coupling",
        sym,
        sym - z * rot_se * g,
        sym + z * rot_se * g,
    );
    // Per degree of bend, as the file stores the droop.
    for (key, d) in [
        ("rl_droop_per_deg_ap", it.droop[0]),
        ("ap_droop_per_deg_rl", it.droop[1]),
    ] {
        let (q, se) = (d.q.to_radians(), d.q_se.to_radians());
        est(key, q, q - z * se, q + z * se);
    }
    // In the frame the calibration compensates in, deg per deg.
    for (key, d, b) in [
        ("rl_droop_linear", it.droop[0], it.droop_linear[0]),
        ("ap_droop_linear", it.droop[1], it.droop_linear[1]),
    ] {
        est(key, b, b - z * d.b_se, b + z * d.b_se);
    }
    for (name, env) in [("ap", &it.envelopes[0]), ("rl", &it.envelopes[1])] {
        if let Some(e) = env {
            r.residuals
                .insert(format!("{name}_envelope_deg"), e.rms.to_degrees());
            r.residuals.insert(
                format!("{name}_envelope_heldout_deg"),
                e.heldout_rms.to_degrees(),
            );
        }
    }
    for (name, g) in [("ap", &it.generalized[0]), ("rl", &it.generalized[1])] {
        if let Some(g) = g {
            r.residuals
                .insert(format!("{name}_generalized_deg"), g.rms.to_degrees());
        }
    }
    for (name, f) in [("ap", &outcome.band[0]), ("rl", &outcome.band[1])] {
        if let Some(f) = f {
            r.residuals
                .insert(format!("{name}_band_deg"), f.rms.to_degrees());
            r.residuals.insert(
                format!("{name}_band_unscaled_deg"),
                f.rms_unscaled.to_degrees(),
            );
        }
    }
    for (name, fit) in [("ap", &it.models[0]), ("rl", &it.models[1])] {
        r.residuals
            .insert(format!("{name}_hysteresis_deg"), fit.rms.to_degrees());
        r.residuals.insert(
            format!("{name}_hysteresis_heldout_deg"),
            fit.heldout_rms.to_degrees(),
        );
    }
    r.tip_offset_m = Some(it.tip_offset.0);
    r
}
