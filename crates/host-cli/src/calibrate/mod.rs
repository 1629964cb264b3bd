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
pub mod envelope_fit;
pub mod generalized_fit;
pub mod identify;
pub mod nnls;
pub mod pi_fit;

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use zeroslack_core::control::compensation_frame;
use zeroslack_core::droop::Droop;
use zeroslack_core::generalized_play::GeneralizedPlay;
use zeroslack_core::geometry::{Axis, BendFrame};
use zeroslack_core::hysteresis::{AxisHysteresis, EnvelopePlay, PiModel};
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{BoardState, DriveMode, HostMsg};
use zeroslack_core::trajectory::{Sinusoid, Trajectory, TrajectoryError};

use self::envelope_fit::EnvelopeFit;
use self::generalized_fit::GeneralizedFit;
use self::identify::{
    AxisFit, DroopFit, Transmission, droop_fit, fit_axis, rotated, rotation_error, section_length,
    stiffness_for_gain_secant,
};
use self::pi_fit::{AxisRun, PiFit, backlash, select_and_fit};
use crate::board::{Board, BoardError, Transport, open};
use crate::calibration_file::{Estimate, FitReport};
use crate::cli::{CalibrateArgs, check_output, prepare_log_output};
use crate::error::CliError;
use crate::experiment::{
    ExperimentError, Span, check_followed, drain, held_first, per_tick, prepare,
};
use crate::log::records::{RunMarker, RunPhase, axis_name};
use crate::log::{LogError, LogWriter};
use crate::metrics::{self, MetricsError};
use crate::pose::{angles_from_quaternion, on_axis};
use crate::recorder::Recorder;

/// The default plan's iterations: at least this many, then more while the last measured a
/// gain further than [`SETTLED_GAIN`] from 1, up to [`SETTLED_MAX_ITERATIONS`].
pub const SETTLED_MIN_ITERATIONS: u32 = 2;
/// The most iterations of the default plan.
pub const SETTLED_MAX_ITERATIONS: u32 = 4;
/// The default plan's largest relative gain error `|g - 1|` of the last iteration at which
/// the loop stops (module docs, "Stop").
pub const SETTLED_GAIN: f64 = 0.10;

/// What one calibration does.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationPlan {
    /// Sinusoid amplitude (rad).
    pub amplitude: f64,
    /// Period (s).
    pub period_s: f64,
    /// Full-amplitude cycles per run.
    pub cycles: f64,
    /// Ease-in and ease-out (s).
    pub ease_s: f64,
    /// Most iterations.
    pub iterations: u32,
    /// Relative parameter change below which the loop stops.
    pub tolerance: f64,
    /// Where set, the loop also stops after [`SETTLED_MIN_ITERATIONS`] once every axis's
    /// measured gain is within this of 1 (relative).
    pub settled_gain: Option<f64>,
    /// How far ahead of the board the trajectory is streamed (ticks).
    pub lead_ticks: u32,
}

impl CalibrationPlan {
    /// The plan the flags describe.
    pub fn from_args(args: &CalibrateArgs) -> Self {
        Self {
            amplitude: args.amplitude_deg.to_radians(),
            period_s: args.period_s,
            cycles: args.cycles,
            ease_s: args.ease_s,
            iterations: args.iterations.unwrap_or(SETTLED_MAX_ITERATIONS),
            tolerance: args.tolerance,
            settled_gain: args.iterations.is_none().then_some(SETTLED_GAIN),
            lead_ticks: 60,
        }
    }

    /// The sinusoid of the main run.
    pub fn sinusoid(&self, axis: Axis) -> Result<Sinusoid, TrajectoryError> {
        Sinusoid::new(
            axis,
            self.amplitude,
            self.period_s,
            self.cycles,
            0.0,
            self.ease_s,
        )
    }

    /// The runs of one axis: the main sinusoid and one of half its amplitude at four times
    /// its speed (module docs).
    pub fn sinusoids(&self, axis: Axis) -> Result<[Sinusoid; 2], TrajectoryError> {
        Ok([
            self.sinusoid(axis)?,
            Sinusoid::new(
                axis,
                0.5 * self.amplitude,
                0.25 * self.period_s,
                self.cycles,
                0.0,
                0.25 * self.ease_s,
            )?,
        ])
    }

    /// Board time (s) of the band run ([`band`]), made after the last iteration where a
    /// generalized play was selected.
    pub fn band_s(&self) -> f64 {
        let hz = 1000;
        band::targets(self.amplitude, [band::MAX_SWING_RAD; 2], hz)
            .0
            .len()
            .saturating_sub(1) as f64
            / f64::from(hz)
    }

    /// Board time (s) of one iteration's runs.
    pub fn iteration_s(&self) -> f64 {
        self.sinusoids(Axis::Ap).map_or(0.0, |r| {
            2.0 * r.iter().map(Trajectory::duration).sum::<f64>()
        })
    }
}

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

/// Ctrl-C: hold, then stop (tensions ramp to tmin), log what came.
fn interrupt<T: Transport>(
    board: &mut Board<T>,
    rec: &mut Recorder,
    log: &mut LogWriter,
) -> CalibrateError {
    let mut sink = Vec::new();
    let result = board
        .request(HostMsg::Hold)
        .and_then(|()| board.request(HostMsg::Stop))
        .map_err(ExperimentError::from)
        .and_then(|()| {
            let stopped = board.wait_for(BoardState::Stopped, 5_000);
            drain(board, rec, log, &mut sink)?;
            stopped.map_err(ExperimentError::from)
        });
    match result {
        Ok(()) => ExperimentError::Interrupted.into(),
        Err(e) => e.into(),
    }
}

/// Where a run goes in the log and what it is.
struct RunId {
    index: u32,
    iteration: u32,
    axis: Axis,
}

/// A run's data for the fits: the Table 1 run (window: the whole run) and the axis's
/// commanded angle per tick with the tracker samples.
struct Recorded {
    run: metrics::Run,
    axis: AxisRun,
}

/// A calibration run's sinusoid on one axis of the layout's frame (the layout's rotation,
/// however small): the axis one tendon pair bends, so the other pair holds still and its play
/// cannot hide the coupling that measures the rotation. The compensators act in that frame
/// from a rotation of a degree on ([`zeroslack_core::control::compensation_frame`]).
struct Along<'a> {
    sinus: &'a Sinusoid,
    frame: BendFrame,
}

/// One uncompensated sinusoid `along` its axis `id.axis` of the frame, with calibration
/// `cal` loaded; `None` when `stop` was set (the board is then held and stopped by the
/// caller). The fits' run holds the command and the measured angle along that axis.
#[allow(clippy::too_many_arguments)]
fn run_axis<T: Transport>(
    board: &mut Board<T>,
    rec: &mut Recorder,
    log: &mut LogWriter,
    plan: &CalibrationPlan,
    along: &Along<'_>,
    cal: &CatheterParams<4>,
    id: &RunId,
    stop: &AtomicBool,
) -> Result<Option<Recorded>, ExperimentError> {
    let hz = board.tick_hz();
    let sinus = along.sinus;
    let in_frame = per_tick(sinus, hz);
    let shape = RunShape {
        amplitude_deg: sinus.peak().to_degrees(),
        period_s: {
            let (a, b) = sinus.window();
            (b - a) / plan.cycles
        },
        cycles: plan.cycles,
    };
    let Some(r) = run_targets(
        board,
        rec,
        log,
        plan,
        &in_frame,
        along.frame,
        &shape,
        cal,
        id,
        stop,
    )?
    else {
        return Ok(None);
    };
    let axis = r.along(&in_frame, id.axis);
    Ok(Some(Recorded { run: r.run, axis }))
}

/// What a calibration run's marker says of its trajectory.
struct RunShape {
    amplitude_deg: f64,
    period_s: f64,
    cycles: f64,
}

/// A streamed calibration run: the Table 1 run (window: the whole run) and the tracker's
/// angles in the run's frame, each at its tick index from the run's first.
struct Streamed {
    run: metrics::Run,
    dt: f64,
    samples: Vec<(usize, [f64; 2])>,
}

impl Streamed {
    /// The fits' run of `axis`: the command `in_frame` and the measured angle along it.
    fn along(&self, in_frame: &[[f64; 2]], axis: Axis) -> AxisRun {
        AxisRun {
            commanded: in_frame.iter().map(|t| on_axis(*t, axis)).collect(),
            dt: self.dt,
            samples: self
                .samples
                .iter()
                .map(|(k, a)| (*k, on_axis(*a, axis)))
                .collect(),
        }
    }
}

/// Streams the uncompensated targets `in_frame` (one per tick, in `frame`), with calibration
/// `cal` loaded; `None` when `stop` was set.
#[allow(clippy::too_many_arguments)]
fn run_targets<T: Transport>(
    board: &mut Board<T>,
    rec: &mut Recorder,
    log: &mut LogWriter,
    plan: &CalibrationPlan,
    in_frame: &[[f64; 2]],
    frame: BendFrame,
    shape: &RunShape,
    cal: &CatheterParams<4>,
    id: &RunId,
    stop: &AtomicBool,
) -> Result<Option<Streamed>, ExperimentError> {
    let hz = board.tick_hz();
    let lead = board.stream_lead(plan.lead_ticks);
    let targets: Vec<[f64; 2]> = in_frame.iter().map(|t| frame.from_frame(*t)).collect();
    let duration = in_frame.len().saturating_sub(1) as f64 / f64::from(hz.max(1));
    let (w0, w1) = (0.0, duration);
    let first = board.board_tick().unwrap_or(0) + u64::from(lead);
    let t_first = first as f64 / f64::from(hz);
    let marker = |phase, wall_s| RunMarker {
        phase,
        run: id.index,
        axis: id.axis,
        trial: id.iteration,
        compensated: false,
        drive: DriveMode::ZeroSlack,
        compensator: "none".to_owned(),
        amplitude_deg: shape.amplitude_deg,
        period_s: shape.period_s,
        cycles: shape.cycles,
        l0_mm: cal.l0 * 1e3,
        tip_offset_mm: [0.0; 3],
        eval_start_s: t_first + w0,
        eval_end_s: t_first + w1,
        wall_s,
    };
    let wall = std::time::Instant::now();
    log.write(rec.ns(first), &marker(RunPhase::Start, None))?;
    let _ = rec.take_desired();
    let mut tracker = Vec::new();
    let mut failure = None;
    let streamed = board.stream(&targets, lead, |b| {
        if let Err(e) = drain(b, rec, log, &mut tracker) {
            failure = Some(e);
            return false;
        }
        !stop.load(Ordering::Relaxed)
    });
    if let Some(e) = failure {
        return Err(e);
    }
    let label = || {
        format!(
            "calibration run {} ({} iteration {})",
            id.index,
            axis_name::as_str(id.axis),
            id.iteration
        )
    };
    let span = Span {
        first,
        ticks: targets.len(),
        tick_hz: hz,
    };
    held_first(board, rec, log, &mut tracker, streamed, label, span)?;
    if stop.load(Ordering::Relaxed) {
        return Ok(None);
    }
    board.wait_for(BoardState::Holding, 5_000 + u64::from(lead))?;
    drain(board, rec, log, &mut tracker)?;
    check_followed(rec, first, targets.len(), hz, label)?;
    let end = board.board_tick().unwrap_or(first);
    log.write(
        rec.ns(end),
        &marker(RunPhase::End, Some(wall.elapsed().as_secs_f64())),
    )?;
    let desired = rec.take_desired();
    let dt = 1.0 / f64::from(hz);
    let samples = tracker
        .iter()
        .filter_map(|s| {
            let k = ((s.time_s - t_first) / dt).round();
            let angles = angles_from_quaternion(s.quaternion).ok()?;
            (k >= 0.0 && (k as usize) < in_frame.len())
                .then(|| (k as usize, frame.to_frame(angles)))
        })
        .collect();
    Ok(Some(Streamed {
        run: metrics::Run {
            axis: id.axis,
            trial: id.iteration,
            compensated: false,
            drive: DriveMode::ZeroSlack,
            l0: cal.l0,
            tip_offset_m: [0.0; 3],
            window_s: (t_first + w0, t_first + w1),
            desired,
            tracker,
        },
        dt,
        samples,
    }))
}

/// The smallest droop corrected (rad), at the calibration's amplitude: the accuracy the
/// fitted compensator aims at (1 degree).
const MIN_DROOP_RAD: f64 = 1.0 * std::f64::consts::PI / 180.0;

/// The largest rotation update (rad) after which the droop the iteration measured is applied:
/// 3 degrees.
const MAX_DROOP_ROTATION_RAD: f64 = 3.0 * std::f64::consts::PI / 180.0;

/// The droop the compensator applies on an axis whose idle runs fitted `fit`, with the
/// linear term `linear` (rad/rad, [`droop_linear`]): both where the offset they remove at the
/// calibration's `amplitude` (rad), `|q| A^2 + |b| A`, reaches [`MIN_DROOP_RAD`] and the
/// layout the runs had was within [`MAX_DROOP_ROTATION_RAD`] of the identified one (`dphi`,
/// the iteration's rotation update), else none.
///
/// A smaller droop is not worth correcting: removing it drives the idle axis's inverse to its
/// play's edge and back every half cycle of the other axis (about 13 degrees of command swing
/// on the default plant), which costs more than the droop. Under a layout still rotated, the
/// other axis couples into the idle one by a slope that differs between bending one way and
/// the other (the sheath passes a pulled tendon's tension differently from a released one's),
/// which is even in the bend too, and the rotation update changes it.
fn applied_droop(fit: &DroopFit, linear: f64, amplitude: f64, dphi: f64) -> Droop {
    let removed = fit.q.abs() * amplitude * amplitude + linear.abs() * amplitude;
    if removed >= MIN_DROOP_RAD && dphi.abs() <= MAX_DROOP_ROTATION_RAD {
        Droop {
            quadratic: fit.q as f32,
            linear: linear as f32,
        }
    } else {
        Droop::NONE
    }
}

/// The linear term `b` (rad/rad) of an idle axis's droop ([`zeroslack_core::droop`]) in the
/// frame the updated guess compensates in: the fit's `b`, measured in the runs' frame (turned
/// by `run_frame`, rad), moved to the compensation frame of the update (turned by
/// `next_frame`). For `d = next_frame - run_frame` a bend `(s, o)` of the swept and idle axes
/// in the runs' frame is `(s, o - d s)` on AP's sweep and `(s, o + d s)` on RL's there, to
/// first order: so AP's `b` (idle over the RL runs) gains `d` and RL's loses it. On a plant
/// whose pairs are only turned, and compensated in the frame, that leaves no coupling; where
/// the compensators stay in AP and RL ([`zeroslack_core::control::compensation_frame`]) the
/// other pair's share of the update is held in its play, so the coupling is the pairs' own,
/// seen from AP and RL.
fn droop_linear(fit: &DroopFit, idle: Axis, run_frame: f64, next_frame: f64) -> f64 {
    let d = next_frame - run_frame;
    match idle {
        Axis::Ap => fit.b + d,
        Axis::Rl => fit.b - d,
    }
}

/// The droop line of the summary: each idle axis's measured droop and whether the fitted
/// compensator removes it (see [`applied_droop`]).
/// The summary's line of the section's length and the tip's offset from its arc.
fn tip_summary(outcome: &Outcome) -> String {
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

fn droop_summary(outcome: &Outcome) -> String {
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

/// Why the loop stopped, for the printed summary and the file's header.
fn stop_reason(outcome: &Outcome, tolerance: f64) -> String {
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
fn compensator_summary(outcome: &Outcome) -> String {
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
fn band_summary(outcome: &Outcome) -> String {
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

/// The Bayesian information criterion `n ln(rms^2) + p ln(n)` of a fit of `p` parameters
/// to `n` samples with residual `rms`: the smaller wins.
fn bic(rms: f64, p: usize, n: usize) -> f64 {
    let n = n.max(1) as f64;
    n * (rms * rms).max(f64::MIN_POSITIVE).ln() + p as f64 * n.ln()
}

/// The PI model's parameter count: `w0`, the play weights, the lag and the offset.
fn pi_parameters(fit: &PiFit) -> usize {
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
fn measured_hysteresis(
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

fn initial_for_report(p: &CatheterParams<4>) -> CatheterParams<4> {
    *p
}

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

/// What `zeroslack calibrate` produced.
#[derive(Debug, Clone)]
pub struct CalibrateReport {
    /// The calibration.
    pub outcome: Outcome,
    /// The summary printed after the iteration lines.
    pub text: String,
}

/// Checks that `path` can be written: its directory exists and a file can be created in it
/// (a probe under the temporary name, removed again).
fn check_writable(flag: &str, path: &Path) -> Result<(), CliError> {
    check_output(flag, path)?;
    let probe = crate::output::temp_path(path);
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .map_err(|e| CliError::input(format!("{flag} {}: cannot write: {e}", path.display())))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Runs `zeroslack calibrate`: checks the outputs, opens and prepares the board, runs the
/// loop (each iteration's line to `on_line`), finishes the log whatever happened, and on
/// success writes the calibration file atomically. After Ctrl-C nothing is written.
pub fn run_report(
    args: &CalibrateArgs,
    stop: &AtomicBool,
    on_line: &mut dyn FnMut(&str),
) -> Result<CalibrateReport, CliError> {
    let (initial, plan) = checked(args)?;
    let mut board = open::open(&args.board, &initial)?;
    run_opened(args, &initial, &plan, &mut board, stop, on_line)
}

/// [`run_report`] on a board the caller holds open (the Python package's in-process board):
/// of the board options only the initial calibration (and `ignore_catheter_id`) apply, the
/// calibration refused when it was identified on another catheter than the attached one.
pub fn run_on<T: Transport>(
    args: &CalibrateArgs,
    board: &mut Board<T>,
    stop: &AtomicBool,
    on_line: &mut dyn FnMut(&str),
) -> Result<CalibrateReport, CliError> {
    let (initial, plan) = checked(args)?;
    open::check_calibration_catheter(&args.board, board)?;
    run_opened(args, &initial, &plan, board, stop, on_line)
}

/// Checks the options, the initial calibration, the trajectory and the outputs before a
/// board is touched; the initial calibration and the plan.
fn checked(args: &CalibrateArgs) -> Result<(CatheterParams<4>, CalibrationPlan), CliError> {
    let initial = open::calibration(&args.board)?;
    let plan = CalibrationPlan::from_args(args);
    if plan.amplitude > initial.max_bending_angle {
        return Err(CliError::input(format!(
            "--amplitude-deg {}: past the catheter's bending envelope of {:.1} deg",
            args.amplitude_deg,
            initial.max_bending_angle.to_degrees()
        )));
    }
    plan.sinusoid(Axis::Ap)
        .map_err(|e| CliError::input(format!("trajectory: {e}")))?;
    check_writable("--write-calibration", &args.write_calibration)?;
    let out = args.out_path();
    prepare_log_output(args.out.is_some(), &out)?;
    Ok((initial, plan))
}

/// Runs the checked calibration on the open `board` (see [`run_report`]).
fn run_opened<T: Transport>(
    args: &CalibrateArgs,
    initial: &CatheterParams<4>,
    plan: &CalibrationPlan,
    board: &mut Board<T>,
    stop: &AtomicBool,
    on_line: &mut dyn FnMut(&str),
) -> Result<CalibrateReport, CliError> {
    let (initial, plan) = (*initial, plan);
    let out = args.out_path();
    let log = LogWriter::create(&out)
        .map_err(|e| CliError::input(format!("--out {}: {e}", out.display())))?;
    let mut log = args.live.serve(log)?;
    crate::log::provenance::record_session(&mut log, &args.board, &initial, board)
        .map_err(CliError::failure)?;
    let result = calibrate(board, plan, &initial, &mut log, stop, &mut |it| {
        on_line(&it.line());
    });
    // The log is finished whatever happened, so it keeps what ran.
    let summary = log.finish().map_err(CliError::failure)?;
    let outcome = result.map_err(|e| match e {
        CalibrateError::Run(ExperimentError::Trajectory(t)) => {
            CliError::input(format!("trajectory: {t}"))
        }
        other => CliError::failure(other),
    })?;
    outcome
        .params
        .validate()
        .map_err(|e| CliError::failure(format!("the identified parameters are invalid: {e}")))?;
    let n = outcome.iterations.len();
    let header = format!(
        "zeroslack calibrate: {n} iteration(s), {}; amplitude {} deg, period {} s, on {}",
        stop_reason(&outcome, plan.tolerance),
        args.amplitude_deg,
        args.period_s,
        board.transport().describe()
    );
    let report = fit_report(initial_for_report(&initial), &outcome);
    let catheter = board
        .status()
        .map_err(|e| CliError::failure(format!("{}: {e}", board.transport().describe())))?
        .catheter_id;
    let text = crate::calibration_file::to_toml_for(&outcome.params, &report, &header, catheter)?;
    let path = &args.write_calibration;
    crate::output::write_bytes_atomic(path, text.as_bytes()).map_err(|e| {
        CliError::input(format!(
            "--write-calibration {}: cannot write: {e}",
            path.display()
        ))
    })?;
    let p = &outcome.params;
    let text = format!(
        "{} after {n} iteration(s): Kb [{:.4e}, {:.4e}] N m^2, layout rotated {:+.3} deg\n{}\n{}\n{}\n{}\ncalibration: {}\nlog: {} ({} bytes)\n",
        stop_reason(&outcome, plan.tolerance),
        p.kb[0],
        p.kb[1],
        outcome
            .iterations
            .last()
            .map_or(0.0, |i| i.next_rotation.to_degrees()),
        compensator_summary(&outcome),
        band_summary(&outcome),
        droop_summary(&outcome),
        tip_summary(&outcome),
        path.display(),
        summary.path.display(),
        summary.bytes,
    );
    Ok(CalibrateReport { outcome, text })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_droop_is_applied_from_one_degree_at_the_amplitude_after_a_settled_layout() {
        let amp = 60f64.to_radians();
        let one_deg_at_60 = 1f64.to_radians() / (amp * amp);
        let settled = 0.5f64.to_radians();
        let fit = |q: f64| DroopFit {
            q,
            q_se: 0.0,
            b: 0.0,
            b_se: 0.0,
        };
        let applied = |q: f64, b: f64, a: f64, dphi: f64| applied_droop(&fit(q), b, a, dphi);
        let both = |q: f64, b: f64| Droop {
            quadratic: q as f32,
            linear: b as f32,
        };
        let q = 1.01 * one_deg_at_60;
        assert_eq!(applied(q, 0.0, amp, settled), both(q, 0.0));
        assert_eq!(applied(-q, 0.0, amp, settled), both(-q, 0.0));
        assert_eq!(
            applied(0.99 * one_deg_at_60, 0.0, amp, settled),
            Droop::NONE
        );
        // The linear part counts towards the degree, whatever its sign.
        let half = 0.5 * one_deg_at_60;
        let b = 0.51f64.to_radians() / amp;
        assert_eq!(applied(half, -b, amp, settled), both(half, -b));
        assert_eq!(applied(half, 0.45 * b, amp, settled), Droop::NONE);
        // The same droop at half the amplitude is a quarter as large.
        assert_eq!(
            applied(2.0 * one_deg_at_60, 0.0, 0.5 * amp, settled),
            Droop::NONE
        );
        // Measured under a layout the update then turned by more than 3 degrees.
        for dphi in [3.1, -3.1] {
            let dphi = f64::to_radians(dphi);
            assert_eq!(applied(5.0 * one_deg_at_60, b, amp, dphi), Droop::NONE);
        }
        assert_ne!(
            applied(5.0 * one_deg_at_60, 0.0, amp, -2.9f64.to_radians()),
            Droop::NONE
        );
        assert_eq!(applied(f64::NAN, 0.0, amp, settled), Droop::NONE);
    }

    #[test]
    fn the_linear_term_moves_with_the_frame_the_update_compensates_in() {
        let fit = DroopFit {
            q: 0.0,
            q_se: 0.0,
            b: 0.01,
            b_se: 0.0,
        };
        // Runs in a frame turned by 0.012 rad; the update compensates in AP and RL.
        assert!((droop_linear(&fit, Axis::Ap, -0.012, 0.0) - 0.022).abs() < 1e-12);
        assert!((droop_linear(&fit, Axis::Rl, -0.012, 0.0) + 0.002).abs() < 1e-12);
        // A plant whose pairs are turned by 0.2 rad from a guess at 0: the AP runs' idle RL
        // couples by +0.2, the RL runs' idle AP by -0.2, and in the frame of the update,
        // turned by 0.2 as well, neither is left.
        let turned = |b| DroopFit { b, ..fit };
        assert!(droop_linear(&turned(-0.2), Axis::Ap, 0.0, 0.2).abs() < 1e-12);
        assert!(droop_linear(&turned(0.2), Axis::Rl, 0.0, 0.2).abs() < 1e-12);
    }
}
