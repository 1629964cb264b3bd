//! The paper's parameter identification as `zeroslack calibrate`: the controller's bending
//! stiffnesses `K = diag(Kb_x, Kb_y)` and tendon layout `D` found by running the robot.
//!
//! # The paper's loop
//!
//! 1. Guess `K` and `D` (`--calibration FILE`, else the paper's defaults).
//! 2. Follow a bending-angle trajectory with the motor positions the model gives for it: the
//!    controller solves eq (1) `K q = D tau` for tensions with the redundant fourth tendon
//!    (the allocation) and commands the tendon displacements of eq (2) `y = G tau`,
//!    `G = D^T L0 K^-1 D + Lt Kt^-1`.
//! 3. Compare the desired and measured (EM tracker) bending angles and update the guesses.
//! 4. Repeat 2 and 3 until the parameters converge.
//!
//! # What one iteration does
//!
//! Iteration `k` loads the current guess `(Kb_k, phi_k)` and runs, per axis, one eased
//! sinusoid of amplitude `--amplitude-deg` without compensation: the full-amplitude cycles
//! sweep both branches of the hysteresis loop, so backlash widens the scatter but leaves the
//! fitted slope unbiased. Over the evaluation window the tracker samples are aligned with the
//! desired angles ([`crate::metrics::align`]) and fitted by least squares with an intercept:
//!
//! - gain `g_a = cov(desired_a, measured_a) / var(desired_a)` on the run's axis `a`;
//! - coupling `c_a = cov(desired_a, measured_b) / var(desired_a)`, `b` the other axis.
//!
//! **Stiffness.** A larger `Kb` makes the controller ask for more tension for the same
//! curvature, so every tendon is pulled further (the stretch term `Lt Kt^-1 tau` of eq 2
//! grows with it) and the tip bends further: `g` increases with `Kb`. Each axis is driven to
//! `g = 1` by a secant on `ln g(ln Kb)`:
//! `ln Kb_{k+1} = ln Kb_k - ln g_k / s_k`, with `s_k` the slope through the last two
//! iterations (the first from the model, `s_0 = Kb c_t / (L0 r^2 + Kb c_t)`, `c_t = lt/kt`,
//! `r` the tendon offset), at most a factor of 2 per step ([`identify::GainSecant`]).
//!
//! **Layout.** If the real tendons sit rotated by `phi` about the catheter axis from where
//! `D` puts them, each moment arm `[-dy_i, dx_i]` is rotated by `phi` too and the tip bends
//! along `R(phi) q_desired`: the AP run couples `c_ap = g sin(phi)` into RL and the RL run
//! `c_rl = -g sin(phi)` into AP. The estimate
//! `dphi = atan2((c_ap - c_rl) / 2, (g_ap + g_rl) / 2)` is added to the rotation of the
//! initial layout: `(dx_i, dy_i) <- R(phi_{k+1}) (dx_i, dy_i)_0`.
//!
//! **Stop** when every relative parameter change, `|Kb_{k+1} / Kb_k - 1|` per axis and
//! `|dphi|` (the relative change of `D`'s columns), is below `--tolerance`, or after
//! `--iterations`. The file written holds the last update; every other value is the initial
//! guess's.

pub mod identify;

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use zeroslack_core::geometry::Axis;
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{BoardState, DriveMode, HostMsg};
use zeroslack_core::trajectory::{Sinusoid, TrajectoryError};

use self::identify::{AxisFit, GainSecant, fit_axis, model_sensitivity, rotated, rotation_error};
use crate::board::{Board, BoardError, Transport, open};
use crate::cli::{CalibrateArgs, check_output, prepare_log_output};
use crate::error::CliError;
use crate::experiment::{ExperimentError, drain, per_tick, prepare};
use crate::log::records::{RunMarker, RunPhase};
use crate::log::{LogError, LogWriter};
use crate::metrics::{self, MetricsError};
use crate::recorder::Recorder;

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
            iterations: args.iterations,
            tolerance: args.tolerance,
            lead_ticks: 60,
        }
    }

    /// The sinusoid of one run.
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
    /// Fit of the AP run.
    pub ap: AxisFit,
    /// Fit of the RL run.
    pub rl: AxisFit,
    /// Mean angle error of both runs (rad), as in Table 1.
    pub angle_mae: f64,
    /// The next `Kb` (N m^2).
    pub next_kb: [f64; 2],
    /// The next rotation (rad).
    pub next_rotation: f64,
    /// Largest relative parameter change of the update.
    pub change: f64,
}

impl Iteration {
    /// The printed line.
    pub fn line(&self) -> String {
        format!(
            "iter {}: gain ap {:.4} rl {:.4}  coupling ap->rl {:+.4} rl->ap {:+.4}  Kb [{:.4e}, {:.4e}] N m^2  rotation {:+.3} deg  angle MAE {:.2} deg  -> Kb [{:.4e}, {:.4e}] rotation {:+.3} deg (change {:.2} %)",
            self.index,
            self.ap.gain,
            self.rl.gain,
            self.ap.coupling,
            self.rl.coupling,
            self.kb[0],
            self.kb[1],
            self.rotation.to_degrees(),
            self.angle_mae.to_degrees(),
            self.next_kb[0],
            self.next_kb[1],
            self.next_rotation.to_degrees(),
            100.0 * self.change
        )
    }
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

/// One uncompensated sinusoid on `id.axis` with calibration `cal` loaded; `None` when
/// `stop` was set (the board is then held and stopped by the caller).
fn run_axis<T: Transport>(
    board: &mut Board<T>,
    rec: &mut Recorder,
    log: &mut LogWriter,
    plan: &CalibrationPlan,
    cal: &CatheterParams<4>,
    id: &RunId,
    stop: &AtomicBool,
) -> Result<Option<metrics::Run>, ExperimentError> {
    let hz = board.tick_hz();
    let lead = plan.lead_ticks.max(board.transport().min_lead_ticks());
    let sinus = plan.sinusoid(id.axis)?;
    let targets = per_tick(&sinus, hz);
    let (w0, w1) = sinus.window();
    let first = board.board_tick().unwrap_or(0) + u64::from(lead);
    let t_first = first as f64 / f64::from(hz);
    let marker = |phase, wall_s| RunMarker {
        phase,
        run: id.index,
        axis: id.axis,
        trial: id.iteration,
        compensated: false,
        compensator: "none".to_owned(),
        amplitude_deg: plan.amplitude.to_degrees(),
        period_s: plan.period_s,
        cycles: plan.cycles,
        l0_mm: cal.l0 * 1e3,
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
    streamed?;
    if stop.load(Ordering::Relaxed) {
        return Ok(None);
    }
    board.wait_for(BoardState::Holding, 5_000 + u64::from(lead))?;
    drain(board, rec, log, &mut tracker)?;
    let end = board.board_tick().unwrap_or(first);
    log.write(
        rec.ns(end),
        &marker(RunPhase::End, Some(wall.elapsed().as_secs_f64())),
    )?;
    Ok(Some(metrics::Run {
        axis: id.axis,
        trial: id.iteration,
        compensated: false,
        l0: cal.l0,
        window_s: (t_first + w0, t_first + w1),
        desired: rec.take_desired(),
        tracker,
    }))
}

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
    let mut rec = Recorder::new(hz, initial.l0);
    let mut params = *initial;
    let mut rotation = 0.0;
    let mut secants = [
        GainSecant::new(model_sensitivity(initial, initial.kb[0])),
        GainSecant::new(model_sensitivity(initial, initial.kb[1])),
    ];
    let mut iterations = Vec::new();
    let mut converged = false;
    let mut index = 0u32;
    for iteration in 1..=plan.iterations {
        // Loads the guess (the catheter is straight between runs) and turns compensation off.
        prepare(board, &params, DriveMode::ZeroSlack)?;
        let mut fits = Vec::with_capacity(2);
        let mut errors = Vec::new();
        for axis in [Axis::Ap, Axis::Rl] {
            let id = RunId {
                index,
                iteration,
                axis,
            };
            index += 1;
            let Some(run) = run_axis(board, &mut rec, log, plan, &params, &id, stop)? else {
                return Err(interrupt(board, &mut rec, log));
            };
            let samples = metrics::align(&run)?;
            errors.extend(samples.iter().map(|s| s.angle_error));
            let fit = fit_axis(&samples, axis).ok_or_else(|| CalibrateError::Fit {
                iteration,
                axis: crate::experiment::axis_label(axis),
                reason: "the desired angle does not vary over the evaluation window".to_owned(),
            })?;
            fits.push(fit);
        }
        let (Some(ap), Some(rl)) = (fits.first().copied(), fits.get(1).copied()) else {
            continue;
        };
        let mut next_kb = params.kb;
        for ((kb, secant), (fit, axis)) in next_kb
            .iter_mut()
            .zip(secants.iter_mut())
            .zip([(ap, Axis::Ap), (rl, Axis::Rl)])
        {
            *kb = secant
                .next(*kb, fit.gain)
                .ok_or_else(|| CalibrateError::Fit {
                    iteration,
                    axis: crate::experiment::axis_label(axis),
                    reason: format!(
                        "gain {:.4}: the tip does not follow the target (check the tendons and the tracker)",
                        fit.gain
                    ),
                })?;
        }
        let dphi = rotation_error(&ap, &rl);
        let next_rotation = rotation + dphi;
        let change = next_kb
            .iter()
            .zip(params.kb.iter())
            .map(|(n, o)| (n / o - 1.0).abs())
            .fold(dphi.abs(), f64::max);
        let angle_mae = errors.iter().sum::<f64>() / errors.len().max(1) as f64;
        let it = Iteration {
            index: iteration,
            kb: params.kb,
            rotation,
            ap,
            rl,
            angle_mae,
            next_kb,
            next_rotation,
            change,
        };
        on_iteration(&it);
        iterations.push(it);
        params = rotated(initial, &params, next_rotation);
        params.kb = next_kb;
        rotation = next_rotation;
        if change < plan.tolerance {
            converged = true;
            break;
        }
    }
    let end_tick = board.board_tick().unwrap_or(0);
    let status = board.status()?;
    rec.status(log, end_tick, &status, board.retransmissions())?;
    Ok(Outcome {
        iterations,
        params,
        converged,
    })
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
    let mut board = open::open(&args.board, &initial)?;
    let mut log = LogWriter::create(&out)
        .map_err(|e| CliError::input(format!("--out {}: {e}", out.display())))?;
    crate::log::provenance::record_session(&mut log, &args.board, &initial, &mut board)
        .map_err(CliError::failure)?;
    let result = calibrate(&mut board, &plan, &initial, &mut log, stop, &mut |it| {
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
        if outcome.converged {
            format!("converged (change below {})", plan.tolerance)
        } else {
            "not converged".to_owned()
        },
        args.amplitude_deg,
        args.period_s,
        board.transport().describe()
    );
    let text = crate::calibration_file::to_toml(&outcome.params, &header)?;
    let path = &args.write_calibration;
    crate::output::write_bytes_atomic(path, text.as_bytes()).map_err(|e| {
        CliError::input(format!(
            "--write-calibration {}: cannot write: {e}",
            path.display()
        ))
    })?;
    let p = &outcome.params;
    let text = format!(
        "{}: Kb [{:.4e}, {:.4e}] N m^2, layout rotated {:+.3} deg\ncalibration: {}\nlog: {} ({} bytes)\n",
        if outcome.converged {
            format!("converged after {n} iteration(s)")
        } else {
            format!(
                "not converged after {n} iteration(s) (last change above {})",
                plan.tolerance
            )
        },
        p.kb[0],
        p.kb[1],
        outcome
            .iterations
            .last()
            .map_or(0.0, |i| i.next_rotation.to_degrees()),
        path.display(),
        summary.path.display(),
        summary.bytes,
    );
    Ok(CalibrateReport { outcome, text })
}
