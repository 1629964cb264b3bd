//! `zeroslack calibrate`: identifies the catheter from what the board and the EM tracker
//! report (never from the plant file), and fits the hysteresis compensators.
//!
//! # What the data can identify
//!
//! An uncompensated run commands tendon displacements from the controller's model and the
//! tracker measures the tip. Per axis, the angle data fix one number: the displacement per
//! unit curvature `a = l0 S + c Kb` (eq 2 with the minimum-energy tensions of eq 1; `S` the
//! summed squared moment arms, `c = lt / kt` the tendon compliance). Stiffness, moment arm
//! and tendon compliance enter only through `a`: scaling `Kb` and `c` inversely, or the arms
//! and `l0` inversely, leaves every measurement unchanged. So the tendon radius, `lt` and `kt`
//! are **held** at the initial guess and `Kb` is **identified** as the stiffness that
//! reproduces `a` with them. Where the catheter's arms are shorter than the guess's, `Kb`
//! absorbs them and comes out low; at 20 % shorter the released tendon pays out more than its
//! path shortens and goes slack for part of each cycle (on the plant without friction); a
//! guess given with `--calibration` that holds the catheter's arms avoids it. The other
//! identified parameters:
//!
//! - the bending section's length `l0`, from the tip positions alone: under constant
//!   curvature `|p| = l0 * 2 sin(t/2) / t` for a tip bent by `t` ([`identify::section_length`]);
//! - the tip's offset from that arc at its measured direction, the mean over the last
//!   iteration's samples ([`identify::tip_offset`]): the section's sag under its weight,
//!   which the arc cannot show, and any registration offset of the tracker. The host's
//!   model tip adds it ([`crate::pose::Kinematics`]); the board, which tracks angles, does
//!   not use it;
//! - the layout rotation, from the antisymmetric cross-coupling between the axes (a rotated
//!   layout couples `+g sin(phi)` from AP into RL and `-g sin(phi)` back);
//! - the symmetric cross-coupling is reported (the residual slope into the other axis);
//! - the droop of each axis in the other's bend ([`zeroslack_core::droop`]: the section's
//!   weight sags it less as the bend shortens its reach; the plant also couples one way, with
//!   or without gravity, by a slope no rotation removes), the
//!   `q` and `b` of the fit `o = a + b m + q m^2` of the idle axis's measured angle `o` on the
//!   swept axis's `m` ([`identify::droop_fit`]), `b` moved from the runs' frame to the one the
//!   update compensates in (`droop_linear`). Both are reported with their intervals and
//!   applied where together they reach 1 degree at the calibration's amplitude, after a
//!   layout update of at most 3 degrees (`applied_droop`). An axis's droop in its own bend is
//!   held at 0: the data show no consistent term there (-0.0003 to +0.0002 per degree over
//!   the protocol's runs);
//! - the zero offsets `y0` per axis (the measured angle at zero command), as the offsets of
//!   the hysteresis models;
//! - the hysteresis per axis: a Prandtl-Ishlinskii model ([`pi_fit`]), an envelope play
//!   ([`envelope_fit`], a play whose half-width `r + k |x|` grows with the angle, as the
//!   sheath's capstan friction grows with the tension that holds it), a generalized play
//!   ([`generalized_fit`], whose rising and falling edges are free piecewise-linear curves:
//!   the sheath's loop is steeper where the pulled tendon releases than where it pulls, and
//!   kinks where the pair's other tendon takes over), and the backlash per direction. The
//!   compensator is the inverse of the model of the smallest Bayesian information criterion
//!   `n ln(rms^2) + p ln(n)` (only one fits in the calibration frame). The gain of the update
//!   is the envelope play's centre line `g` (the mean of the slopes while `|x|` grows and
//!   shrinks, not biased by the loop) where it beats the PI model, else the PI model's
//!   static gain: the generalized play has no single gain. Through a sheath with Coulomb
//!   friction that gain does not depend on the speed and, with every tendon taut, little on
//!   the amplitude (a few percent higher for a smaller bend), so `Kb` is the stiffness of
//!   unit centre-line gain at the calibration's amplitude. A gain above what the stiffness
//!   can explain at all (the tip bends more per displacement than the arms alone allow) is an
//!   error naming it: the catheter's arms are shorter than the guess's.
//!
//! The tension bounds, spool ratio, stroke and force limit are held.
//!
//! # The runs
//!
//! Each iteration loads the current guess and runs, per axis and without compensation, an
//! eased sinusoid of `--amplitude-deg` and `--period-s` and one of half the amplitude and a
//! quarter of the period: two amplitudes and two speeds, so the model selection has a run to
//! hold out either way. "Per axis" is per axis of the guess's layout frame (the AP and RL axes
//! turned by its layout rotation, [`zeroslack_core::geometry::BendFrame`]): each run then
//! moves one tendon pair and holds the other still, and every fit below sees the command and
//! the measured angles in that frame.
//!
//! After the last iteration, where an axis's selected model is a generalized play, one more
//! run under the identified guess ([`band`], 8.25 s) holds each axis at plus and minus the
//! amplitude while the other swings across its play by as much as the fitted compensator
//! would (about 8 degrees on the default plant), and fits how much each play's band narrows
//! in the other axis's bend: the fitted compensator crosses an idle axis's play to
//! remove the droop and coupling, and with the other axis bent the band it crosses is
//! narrower than the one the sweeps measured.
//!
//! # The update
//!
//! **Gain jointly with the hysteresis.** The fitted model's static gain `g = w0 + sum w_i`
//! (the slope once every play has engaged) is the gain of the catheter; the in-phase slope of
//! a loop (`cov / var`) is smaller by the loop's width and would bias `Kb`. The run measured
//! `g = a_c l0 / (a_p l0_c)`, so the plant's `a_p` follows and `Kb = (a_p - l0 S) / c` in one
//! step ([`identify::stiffness_for_gain`]) for a linear plant. The sheath's friction makes the
//! plant's transmission `h = g l0_c / a_c` grow with the controller's displacement per
//! curvature (`ln h` rises by about half of `ln a_c` on the default plant), so that step
//! overshoots and the loop oscillates about the stiffness it seeks (on the default plant
//! without drifts, Kb_y 4.00, 3.21, 3.67, 3.37e-4). From the second iteration on the step
//! follows the secant through the last two iterations' `(ln a_c, ln h)` instead
//! ([`identify::stiffness_for_gain_secant`]): the same plant converges to 3.50e-4 in three.
//! At most a factor of 2 per iteration.
//!
//! **Layout.** `dphi = atan2((c_ap - c_rl) / 2, (g_ap + g_rl) / 2)`, the in-phase couplings `c`
//! over the in-phase gains `g` (`cov / var` both: the loop lowers both slopes alike, so the
//! ratio stays the rotation's tangent), is added to the rotation of the initial layout:
//! `(dx_i, dy_i) <- R(phi) (dx_i, dy_i)_0`. Because each run moves one pair only, the pair
//! moves the tip along its own bending direction whatever the guess, and `dphi` is the
//! angle between that direction and the guess's. Runs along AP and RL under a turned guess
//! would move the other pair a little too, inside its sheath's play, so that the tip moves
//! less than the rotation predicts, and the rotation would be overestimated (a 15 degree
//! layout was found at 23.7 that way).
//!
//! **Stop** when every relative change (`Kb` per axis, `l0`, `dphi`) is below `--tolerance`,
//! or after `--iterations`. Without `--iterations`, also after the second iteration once the
//! gain each axis measured is within 10 % of 1 ([`SETTLED_GAIN`]), and after the fourth at
//! most. The file's hysteresis models were fitted at the last iteration's stroke and are
//! rescaled by the update's `1 / g`; the plant's transmission grows by about half of the
//! stroke's change (above), so a model rescaled by `g` mispredicts its gain by about
//! `|ln g| / 2`, and 10 % keeps that within 5 %. On the default plant the second iteration
//! measures 1.04 / 1.03, so the default plan stays at two (50 s of runs, 58.25 s with the band run).
//!
//! The file holds the last update, with the last iteration's hysteresis models normalised to
//! unit static gain (the update removes the gain) and its backlash, and each identified
//! parameter with a 95 % confidence interval and the fits' residuals. The intervals treat the
//! tracker samples as independent, so they are optimistic where the residual is correlated in
//! time.

pub mod band;
mod command;
mod droop_choice;
pub mod envelope_fit;
pub mod generalized_fit;
pub mod identify;
pub mod nnls;
pub mod pi_fit;
mod plan;
mod report;
mod runs;
mod selection;
mod summary;

pub use command::{CalibrateReport, run_on, run_report};
pub use plan::{CalibrationPlan, SETTLED_GAIN, SETTLED_MAX_ITERATIONS, SETTLED_MIN_ITERATIONS};
pub use report::fit_report;
pub use selection::axis_gain;

use std::sync::atomic::AtomicBool;

use zeroslack_core::control::compensation_frame;
use zeroslack_core::generalized_play::GeneralizedPlay;
use zeroslack_core::geometry::{Axis, BendFrame};
use zeroslack_core::hysteresis::AxisHysteresis;
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::DriveMode;

use self::droop_choice::{applied_droop, droop_linear};
use self::envelope_fit::EnvelopeFit;
use self::generalized_fit::GeneralizedFit;
use self::identify::{
    AxisFit, DroopFit, Transmission, droop_fit, fit_axis, rotated, rotation_error, section_length,
    stiffness_for_gain_secant,
};
use self::pi_fit::{AxisRun, PiFit, select_and_fit};
use self::runs::{Along, RunId, RunShape, interrupt, run_axis, run_targets};
use self::selection::{bic, measured_hysteresis, pi_parameters};
use crate::board::{Board, BoardError, Transport};
use crate::experiment::{ExperimentError, prepare};
use crate::log::{LogError, LogWriter};
use crate::metrics::{self, MetricsError};
use crate::recorder::Recorder;

/// Why the calibration stopped.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// A run failed (board, log, trajectory, evaluation) or was interrupted.
    #[error(transparent)]
    Run(#[from] ExperimentError),
    /// A run's samples could not be fitted.
    #[error("iteration {iteration}, {axis} run: {reason}")]
    Fit {
        /// Iteration, from 1.
        iteration: u32,
        /// `ap` or `rl`.
        axis: &'static str,
        /// Why.
        reason: String,
    },
}

impl From<BoardError> for CalibrateError {
    fn from(e: BoardError) -> Self {
        Self::Run(e.into())
    }
}

impl From<LogError> for CalibrateError {
    fn from(e: LogError) -> Self {
        Self::Run(e.into())
    }
}

impl From<MetricsError> for CalibrateError {
    fn from(e: MetricsError) -> Self {
        Self::Run(e.into())
    }
}

/// One iteration: the guess it ran with, what it measured, and the next guess.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Iteration {
    /// Iteration number, from 1.
    pub index: u32,
    /// `Kb` of the runs (N m^2), `[x, y]`.
    pub kb: [f64; 2],
    /// Layout rotation of the runs from the initial guess (rad).
    pub rotation: f64,
    /// `l0` of the runs (m).
    pub l0: f64,
    /// Cross-coupling fit of the AP runs.
    pub ap: AxisFit,
    /// Cross-coupling fit of the RL runs.
    pub rl: AxisFit,
    /// Hysteresis models fitted to the AP and RL runs.
    pub models: [PiFit; 2],
    /// Envelope plays fitted to the AP and RL runs, where they explain them better than the
    /// PI models by the information criterion (the gain then comes from them, and the
    /// compensator unless a generalized play was selected).
    pub envelopes: [Option<EnvelopeFit>; 2],
    /// Generalized plays fitted to the AP and RL runs, where they explain them better than
    /// both by the information criterion (the compensator then comes from them).
    pub generalized: [Option<GeneralizedFit>; 2],
    /// The idle axis's droop and coupling over the AP runs (the RL axis's `q_ap`) and over
    /// the RL runs (the AP axis's `q_rl`).
    pub droop: [DroopFit; 2],
    /// The linear part of the droop of each idle axis (AP runs' RL, RL runs' AP) in the frame
    /// the update compensates in (rad/rad, `droop_linear`).
    pub droop_linear: [f64; 2],
    /// The previous iteration's transmission per axis, which the stiffness step's secant
    /// went through (`None` in the first iteration).
    pub transmission_before: [Option<Transmission>; 2],
    /// Mean angle error of all runs (rad), as in Table 1.
    pub angle_mae: f64,
    /// The next `Kb` (N m^2).
    pub next_kb: [f64; 2],
    /// `l0` measured from the tip positions (m) and its standard error.
    pub next_l0: (f64, f64),
    /// The tip's mean offset from the arc of `next_l0` (m, base frame) and its standard error
    /// per axis ([`identify::tip_offset`]).
    pub tip_offset: ([f64; 3], [f64; 3]),
    /// The next rotation (rad).
    pub next_rotation: f64,
    /// Largest relative parameter change of the update.
    pub change: f64,
}

impl Iteration {
    /// The printed line.
    pub fn line(&self) -> String {
        format!(
            "iter {}: static gain ap {:.4} rl {:.4}, in-phase {:.4} {:.4} (plays {} {}, rate lag {:.3} {:.3} s, held-out RMS {:.2} {:.2} deg; envelope play {} {}; generalized play {} {})  coupling ap->rl {:+.4} rl->ap {:+.4}  droop rl per ap^2 {:+.5} ap per rl^2 {:+.5} /deg (linear {:+.4} {:+.4})  Kb [{:.4e}, {:.4e}] N m^2  l0 {:.2} mm  rotation {:+.3} deg  angle MAE {:.2} deg  -> Kb [{:.4e}, {:.4e}] l0 {:.2} mm rotation {:+.3} deg (change {:.2} %)",
            self.index,
            self.models[0].model.static_gain(),
            self.models[1].model.static_gain(),
            self.ap.gain,
            self.rl.gain,
            self.models[0].model.count,
            self.models[1].model.count,
            self.models[0].model.rate_lag_s,
            self.models[1].model.rate_lag_s,
            self.models[0].heldout_rms.to_degrees(),
            self.models[1].heldout_rms.to_degrees(),
            envelope_text(self.envelopes[0].as_ref()),
            envelope_text(self.envelopes[1].as_ref()),
            generalized_text(self.generalized[0].as_ref()),
            generalized_text(self.generalized[1].as_ref()),
            self.ap.coupling,
            self.rl.coupling,
            self.droop[0].q.to_radians(),
            self.droop[1].q.to_radians(),
            self.droop[0].b,
            self.droop[1].b,
            self.kb[0],
            self.kb[1],
            self.l0 * 1e3,
            self.rotation.to_degrees(),
            self.angle_mae.to_degrees(),
            self.next_kb[0],
            self.next_kb[1],
            self.next_l0.0 * 1e3,
            self.next_rotation.to_degrees(),
            100.0 * self.change
        )
    }
}

/// An envelope play for the iteration line: gain, half-width, growth, held-out RMS.
fn envelope_text(e: Option<&EnvelopeFit>) -> String {
    e.map_or_else(
        || "not selected".to_owned(),
        |e| {
            format!(
                "[g {:.4} r {:.2} deg k {:.3} held-out {:.2} deg]",
                e.model.gain,
                e.model.half_width_rad.to_degrees(),
                e.model.width_per_rad,
                e.heldout_rms.to_degrees()
            )
        },
    )
}

/// A generalized play for the iteration line: its residual.
fn generalized_text(g: Option<&GeneralizedFit>) -> String {
    g.map_or_else(
        || "not selected".to_owned(),
        |g| format!("[RMS {:.2} deg]", g.rms.to_degrees()),
    )
}

/// What the calibration found.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Every iteration, in order.
    pub iterations: Vec<Iteration>,
    /// The identified parameters (the last update applied to the initial guess).
    pub params: CatheterParams<4>,
    /// Whether the last change was below the tolerance.
    pub converged: bool,
    /// Whether the default plan stopped because every axis's measured gain was within
    /// [`SETTLED_GAIN`] of 1.
    pub gain_settled: bool,
    /// The narrowing of each axis's generalized play in the other axis's bend, where one was
    /// selected ([`band`]).
    pub band: [Option<band::NarrowingFit>; 2],
}

/// Largest change of `Kb` per iteration: a factor of 2.
const MAX_KB_STEP: f64 = 2.0;

/// Runs the calibration loop (module docs) on an open board from the guess `initial`,
/// logging into `log`; `on_iteration` sees each iteration as it ends. `stop` (Ctrl-C) holds
/// and stops the board and returns [`ExperimentError::Interrupted`].
pub fn calibrate<T: Transport>(
    board: &mut Board<T>,
    plan: &CalibrationPlan,
    initial: &CatheterParams<4>,
    log: &mut LogWriter,
    stop: &AtomicBool,
    on_iteration: &mut dyn FnMut(&Iteration),
) -> Result<Outcome, CalibrateError> {
    let hz = board.tick_hz();
    let mut rec = Recorder::new(hz, crate::pose::Kinematics::arc(initial.l0));
    let mut params = *initial;
    params.hysteresis = [AxisHysteresis::default(); 2];
    let mut rotation = 0.0;
    let mut transmissions: [Option<Transmission>; 2] = [None; 2];
    let mut iterations = Vec::new();
    let mut converged = false;
    let mut gain_settled = false;
    let mut index = 0u32;
    let r_max = 0.5 * plan.amplitude;
    for iteration in 1..=plan.iterations {
        // Loads the guess (the catheter is straight between runs) and turns compensation off.
        prepare(board, &params, DriveMode::ZeroSlack)?;
        let frame = BendFrame::new(params.layout_rotation());
        let mut errors = Vec::new();
        let mut tracker = Vec::new();
        let mut per_axis = Vec::with_capacity(2);
        for axis in [Axis::Ap, Axis::Rl] {
            let label = crate::experiment::axis_label(axis);
            let fit_error = |reason: String| CalibrateError::Fit {
                iteration,
                axis: label,
                reason,
            };
            let mut runs = Vec::new();
            let mut aligned = Vec::new();
            for sinus in plan.sinusoids(axis).map_err(ExperimentError::from)? {
                let id = RunId {
                    index,
                    iteration,
                    axis,
                };
                index += 1;
                let along = Along {
                    sinus: &sinus,
                    frame,
                };
                let Some(r) = run_axis(board, &mut rec, log, plan, &along, &params, &id, stop)?
                else {
                    return Err(interrupt(board, &mut rec, log));
                };
                let samples = metrics::align(&r.run)?;
                errors.extend(samples.iter().map(|s| s.angle_error));
                aligned.extend(samples.into_iter().map(|s| metrics::AlignedSample {
                    desired: frame.to_frame(s.desired),
                    measured: frame.to_frame(s.measured),
                    ..s
                }));
                tracker.extend(r.run.tracker.iter().copied());
                runs.push(r.axis);
            }
            let coupling = fit_axis(&aligned, axis).ok_or_else(|| {
                fit_error("the desired angle does not vary over the runs".to_owned())
            })?;
            let model = select_and_fit(&runs, r_max).ok_or_else(|| {
                fit_error("too few tracker samples for the hysteresis model".to_owned())
            })?;
            let pi_bic = bic(model.rms, pi_parameters(&model), model.samples);
            let any_envelope = envelope_fit::fit(&runs, 0.5 * r_max);
            let envelope_bic = any_envelope.map_or(f64::INFINITY, |e| bic(e.rms, 5, model.samples));
            let generalized = any_envelope
                .and_then(|e| generalized_fit::fit(&runs, &e.model))
                .filter(|g| bic(g.rms, g.parameters(), model.samples) < pi_bic.min(envelope_bic));
            let envelope = any_envelope.filter(|_| envelope_bic < pi_bic);
            let droop = droop_fit(&aligned, axis).ok_or_else(|| {
                fit_error("the measured angle does not vary over the runs".to_owned())
            })?;
            per_axis.push((coupling, model, envelope, generalized, runs, droop));
        }
        type PerAxis = (
            AxisFit,
            PiFit,
            Option<EnvelopeFit>,
            Option<GeneralizedFit>,
            Vec<AxisRun>,
            DroopFit,
        );
        let [
            (ap, ap_model, ap_env, ap_gen, ap_runs, droop_from_ap),
            (rl, rl_model, rl_env, rl_gen, rl_runs, droop_from_rl),
        ]: [PerAxis; 2] = per_axis.try_into().map_err(|_| CalibrateError::Fit {
            iteration,
            axis: "ap",
            reason: "missing axis".to_owned(),
        })?;
        let next_l0 = section_length(&tracker).ok_or_else(|| CalibrateError::Fit {
            iteration,
            axis: "ap",
            reason: "no usable tracker position for the section length".to_owned(),
        })?;
        let tip_offset =
            identify::tip_offset(&tracker, next_l0.0).ok_or_else(|| CalibrateError::Fit {
                iteration,
                axis: "ap",
                reason: "no usable tracker position for the tip's offset".to_owned(),
            })?;
        let mut next_kb = params.kb;
        let mut gains = [1.0; 2];
        let transmission_before = transmissions;
        for (axis, (kb, (fit, env))) in next_kb
            .iter_mut()
            .zip([(&ap_model, &ap_env), (&rl_model, &rl_env)])
            .enumerate()
        {
            let (gain, _) = axis_gain(fit, env.as_ref());
            if let Some(slot) = gains.get_mut(axis) {
                *slot = gain;
            }
            let previous = transmissions.get(axis).copied().flatten();
            let found = stiffness_for_gain_secant(&params, axis, gain, next_l0.0, previous);
            if let (Some((_, t)), Some(slot)) = (found, transmissions.get_mut(axis)) {
                *slot = Some(t);
            }
            let found = found.map(|(kb, _)| kb).ok_or_else(|| {
                CalibrateError::Fit {
                    iteration,
                    axis: if axis == 0 { "ap" } else { "rl" },
                    reason: format!(
                        "static gain {gain:.4}: the tip does not follow the target as a stiffness would explain (above 1: the tendons' arms may be shorter than the guess's, give them with --calibration; else check the tendons and the tracker)"
                    ),
                }
            })?;
            *kb = found.clamp(*kb / MAX_KB_STEP, *kb * MAX_KB_STEP);
        }
        // The rotation from the in-phase couplings over the in-phase gains: the loop biases
        // both slopes alike, so their ratio is the rotation's tangent.
        let dphi = rotation_error(&ap, &rl);
        let next_rotation = rotation + dphi;
        let change = next_kb
            .iter()
            .zip(params.kb.iter())
            .map(|(n, o)| (n / o - 1.0).abs())
            .fold(dphi.abs(), f64::max)
            .max((next_l0.0 / params.l0 - 1.0).abs());
        let angle_mae = errors.iter().sum::<f64>() / errors.len().max(1) as f64;
        let run_frame = params.layout_rotation();
        let next_frame = compensation_frame(&rotated(initial, &params, next_rotation)).angle();
        let droop_linear = [
            droop_linear(&droop_from_ap, Axis::Rl, run_frame, next_frame),
            droop_linear(&droop_from_rl, Axis::Ap, run_frame, next_frame),
        ];
        let it = Iteration {
            index: iteration,
            kb: params.kb,
            rotation,
            l0: params.l0,
            ap,
            rl,
            models: [ap_model, rl_model],
            envelopes: [ap_env, rl_env],
            generalized: [ap_gen, rl_gen],
            droop: [droop_from_ap, droop_from_rl],
            droop_linear,
            transmission_before,
            angle_mae,
            next_kb,
            next_l0,
            tip_offset,
            next_rotation,
            change,
        };
        on_iteration(&it);
        iterations.push(it);
        let hysteresis = [
            measured_hysteresis(
                &ap_model,
                ap_env.as_ref(),
                ap_gen.as_ref(),
                &ap_runs,
                applied_droop(&droop_from_rl, droop_linear[1], plan.amplitude, dphi),
            ),
            measured_hysteresis(
                &rl_model,
                rl_env.as_ref(),
                rl_gen.as_ref(),
                &rl_runs,
                applied_droop(&droop_from_ap, droop_linear[0], plan.amplitude, dphi),
            ),
        ];
        params = rotated(initial, &params, next_rotation);
        params.kb = next_kb;
        params.l0 = next_l0.0;
        rotation = next_rotation;
        let settled = plan.settled_gain.is_some_and(|t| {
            iteration >= SETTLED_MIN_ITERATIONS && gains.iter().all(|g| (g - 1.0).abs() <= t)
        });
        if change < plan.tolerance || settled || iteration == plan.iterations {
            params.hysteresis = hysteresis;
            converged = change < plan.tolerance;
            gain_settled = settled;
            break;
        }
    }
    let last = iterations.last().map_or(0, |i: &Iteration| i.index);
    let id = RunId {
        index,
        iteration: last,
        axis: Axis::Ap,
    };
    let band = narrowing(board, &mut rec, log, plan, &mut params, &id, stop)?;
    let end_tick = board.board_tick().unwrap_or(0);
    let status = board.status()?;
    rec.status(log, end_tick, &status, board.retransmissions())?;
    Ok(Outcome {
        iterations,
        params,
        converged,
        gain_settled,
        band,
    })
}

/// The band run ([`band`]) under the identified `params`, where an axis's fitted model is a
/// generalized play, and each such play's narrowing fitted and set in `params`. The run is
/// logged as `id`.
fn narrowing<T: Transport>(
    board: &mut Board<T>,
    rec: &mut Recorder,
    log: &mut LogWriter,
    plan: &CalibrationPlan,
    params: &mut CatheterParams<4>,
    id: &RunId,
    stop: &AtomicBool,
) -> Result<[Option<band::NarrowingFit>; 2], CalibrateError> {
    let plays = params.hysteresis.map(|h| h.generalized);
    if plays.iter().all(Option::is_none) {
        return Ok([None; 2]);
    }
    prepare(board, params, DriveMode::ZeroSlack)?;
    let swing = params.hysteresis.map(|h| {
        h.generalized.map_or(band::MAX_SWING_RAD, |g| {
            band::swing_amplitude(&g, h.droop, plan.amplitude)
        })
    });
    let (in_frame, swings) = band::targets(plan.amplitude, swing, board.tick_hz());
    let shape = RunShape {
        amplitude_deg: plan.amplitude.to_degrees(),
        period_s: band::SWING_PERIOD_S,
        cycles: 2.0,
    };
    let frame = BendFrame::new(params.layout_rotation());
    let Some(r) = run_targets(
        board, rec, log, plan, &in_frame, frame, &shape, params, id, stop,
    )?
    else {
        return Err(interrupt(board, rec, log));
    };
    let mut fits = [None; 2];
    for (k, axis) in [Axis::Ap, Axis::Rl].into_iter().enumerate() {
        let (Some(Some(play)), Some(slot)) = (plays.get(k), fits.get_mut(k)) else {
            continue;
        };
        let run = r.along(&in_frame, axis);
        let pairs: Vec<(band::Swing, &AxisRun)> = swings
            .iter()
            .filter(|s| s.axis == axis)
            .map(|s| (*s, &run))
            .collect();
        let found = band::fit(play, &pairs);
        if let (Some(f), Some(h)) = (found, params.hysteresis.get_mut(k)) {
            h.generalized = Some(GeneralizedPlay {
                narrowing_per_rad2: f.narrowing_per_rad2 as f32,
                ..*play
            });
        }
        *slot = found;
    }
    Ok(fits)
}
