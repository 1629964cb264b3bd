//! The paper's validation (`zeroslack experiment`): engage and pretension, then for each axis
//! and trial follow an eased sinusoid of bending angle without and then with hysteresis
//! compensation, with the EM tracker as ground truth, logging everything; then Table 1.

mod command;
mod options;

pub use command::{
    ExperimentReport, behind_warning, plan, run_checked, run_command, run_on, run_report,
};
pub use options::{OptionError, RunError, TRIALS};

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use zeroslack_core::compensate::CompensatorConfig;
use zeroslack_core::geometry::Axis;
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{
    BoardConfig, BoardState, DriveMode, HostMsg, NackReason, TelemetryFields,
};
use zeroslack_core::trajectory::{Sinusoid, Trajectory, TrajectoryError};

use crate::board::{Board, BoardError, Streamed, Transport, recover};
use crate::log::records::{RunMarker, RunPhase, axis_name};
use crate::log::{LogError, LogWriter};
use crate::metrics::{self, MetricsError, Table1};
use crate::recorder::{HoldCause, Recorder};

/// What one experiment does.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Sinusoid amplitude (rad). Default 60 degrees.
    pub amplitude: f64,
    /// Period (s). Default 8 s.
    pub period_s: f64,
    /// Full-amplitude cycles per trial. Default 2 (the paper).
    pub cycles: f64,
    /// Trials per axis and condition. Default 3 (the paper).
    pub trials: u32,
    /// Axes, in order. Default AP then RL.
    pub axes: Vec<Axis>,
    /// The compensation of the compensated runs. Default the paper's +-10 degrees.
    pub compensator: CompensatorConfig,
    /// Whether each trial also runs the calibration's fitted compensator (a third row).
    pub fitted: bool,
    /// Ease-in and ease-out of each sinusoid (s). Default 2 s.
    pub ease_s: f64,
    /// How far ahead of the board the trajectory is streamed at least (ticks); more when the
    /// measured link needs it ([`Board::stream_lead`]). Default 60.
    pub lead_ticks: u32,
    /// How the board drives the tendons. Default zero-slack control.
    pub drive: DriveMode,
    /// Telemetry every this many ticks. Default 1.
    pub telemetry_every_ticks: u16,
    /// The per-motor fields telemetry carries. Default all.
    pub telemetry_fields: TelemetryFields,
    /// One trajectory point every this many ticks, interpolated linearly by the board.
    /// Default 1 (a point per tick).
    pub point_every_ticks: u32,
    /// The model tip's offset from the arc (m, base frame) the position errors are measured
    /// against, with the calibration's `l0` ([`crate::pose::Kinematics`]). Default none.
    pub tip_offset_m: [f64; 3],
}

impl Default for Plan {
    fn default() -> Self {
        Self {
            amplitude: 60f64.to_radians(),
            period_s: 8.0,
            cycles: 2.0,
            trials: 3,
            axes: vec![Axis::Ap, Axis::Rl],
            compensator: CompensatorConfig::paper(),
            fitted: false,
            ease_s: 2.0,
            lead_ticks: 60,
            drive: DriveMode::ZeroSlack,
            telemetry_every_ticks: 1,
            telemetry_fields: TelemetryFields::ALL,
            point_every_ticks: 1,
            tip_offset_m: [0.0; 3],
        }
    }
}

impl Plan {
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

    /// Number of runs: axes x trials x conditions (2, or 3 with the fitted compensator).
    pub fn runs(&self) -> u32 {
        self.axes.len() as u32 * self.trials * self.conditions().len() as u32
    }

    /// The compensators of one trial's runs, in order: none, then the plan's, then the
    /// fitted one if asked.
    pub fn conditions(&self) -> Vec<CompensatorConfig> {
        let mut c = vec![CompensatorConfig::None, self.compensator];
        if self.fitted {
            c.push(CompensatorConfig::Fitted);
        }
        c
    }

    /// Board ticks of all runs' trajectories at `tick_hz`.
    pub fn total_ticks(&self, tick_hz: u32) -> u64 {
        let per_run = self
            .sinusoid(Axis::Ap)
            .map_or(0.0, |s| s.duration() * f64::from(tick_hz));
        (per_run * f64::from(self.runs())) as u64
    }
}

/// The targets `[ap, rl]` (rad) of `trajectory`, one per board tick at `tick_hz`, from its
/// start to its end.
pub fn per_tick(trajectory: &impl Trajectory, tick_hz: u32) -> Vec<[f64; 2]> {
    let hz = f64::from(tick_hz.max(1));
    let n = (trajectory.duration() * hz).round() as usize + 1;
    (0..n).map(|k| trajectory.sample(k as f64 / hz)).collect()
}

/// Why the experiment stopped.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// Talking to the board failed.
    #[error(transparent)]
    Board(#[from] BoardError),
    /// The log could not be written.
    #[error(transparent)]
    Log(#[from] LogError),
    /// A trajectory setting is invalid.
    #[error("trajectory: {0}")]
    Trajectory(#[from] TrajectoryError),
    /// The evaluation failed.
    #[error(transparent)]
    Metrics(#[from] MetricsError),
    /// Ctrl-C: the board was held and stopped, the log finished.
    #[error("interrupted: the board was held and stopped; the log holds what ran")]
    Interrupted,
    /// The board held before the end of a run's trajectory, so what the tracker measured is
    /// not the response to the trajectory asked for.
    #[error(
        "{run}: the board stopped following the trajectory {at_s:.3} s into it ({holds} time(s)): \
         {cause}; its figures would not be of the trajectory asked for (a lossy or slow link, \
         or a loaded host: see the log's board events and the board's pacing)",
        cause = cause.describe()
    )]
    Held {
        /// The run.
        run: String,
        /// Board time from the trajectory's first point to the first hold (s).
        at_s: f64,
        /// Why, as the board reported it.
        cause: HoldCause,
        /// Holds during the trajectory.
        holds: usize,
    },
    /// Points of a run's trajectory reached the board too late and were skipped, where the
    /// run needs every one (calibration fits the command it asked for, point by point).
    #[error(
        "{run}: {late} of its {points} trajectory points were due before they could reach \
         the board and were skipped, so the board did not run the trajectory asked for (the \
         host fell behind it: a board run faster than this host can stream, or a loaded host)"
    )]
    Skipped {
        /// The run.
        run: String,
        /// Points skipped.
        late: u64,
        /// Points of the trajectory.
        points: usize,
    },
}

/// The trajectory streamed from board tick `first` over `ticks` ticks ran to its last point
/// without a hold; otherwise [`ExperimentError::Held`] for the run `label`. Each hold the
/// board reports as an event and its telemetry shows as a change of state: either is enough,
/// as either may be lost on the way.
pub(crate) fn check_followed(
    rec: &mut Recorder,
    first: u64,
    ticks: usize,
    tick_hz: u32,
    label: impl FnOnce() -> String,
) -> Result<(), ExperimentError> {
    let last = first + (ticks as u64).saturating_sub(1);
    let holds: Vec<(u64, HoldCause)> = rec
        .take_holds()
        .into_iter()
        .filter(|(t, _)| (first..last).contains(t))
        .collect();
    let Some(&(tick, _)) = holds.iter().min_by_key(|h| h.0) else {
        return Ok(());
    };
    let reported = holds.iter().filter(|h| h.1 != HoldCause::Holding).count();
    let seen = holds.len() - reported;
    let cause = holds
        .iter()
        .map(|h| h.1)
        .find(|c| *c != HoldCause::Holding)
        .unwrap_or(HoldCause::Holding);
    Err(ExperimentError::Held {
        run: label(),
        at_s: (tick - first) as f64 / f64::from(tick_hz.max(1)),
        cause,
        holds: reported.max(seen),
    })
}

/// The board ticks a streamed trajectory covers.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Span {
    /// The board tick of its first point.
    pub first: u64,
    /// Its length (ticks).
    pub ticks: usize,
    /// The board's tick rate (Hz).
    pub tick_hz: u32,
}

/// The stream's outcome, except that a stream the board stopped following
/// ([`BoardError::HeldMidStream`]) is reported by its hold, when and why
/// ([`check_followed`]), rather than by the refusal of the rest that followed it.
pub(crate) fn held_first<T: Transport>(
    board: &mut Board<T>,
    rec: &mut Recorder,
    log: &mut LogWriter,
    tracker: &mut Vec<metrics::TrackerSample>,
    streamed: Result<Streamed, BoardError>,
    label: impl FnOnce() -> String,
    span: Span,
) -> Result<Streamed, ExperimentError> {
    match streamed {
        Err(e @ BoardError::HeldMidStream { .. }) => {
            drain(board, rec, log, tracker)?;
            check_followed(rec, span.first, span.ticks, span.tick_hz, label)?;
            Err(e.into())
        }
        other => Ok(other?),
    }
}

/// What the experiment measured.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Table 1 and the per-run results.
    pub table: Table1,
    /// Board time the experiment took (s).
    pub simulated_s: f64,
    /// Host wall-clock time (s).
    pub wall_s: f64,
    /// Board ticks the runs' telemetry covered.
    pub ticks: u64,
}

/// Moves everything the board and the tracker reported into the log; tracker samples also
/// into `tracker` for the evaluation.
pub(crate) fn drain<T: Transport>(
    board: &mut Board<T>,
    rec: &mut Recorder,
    log: &mut LogWriter,
    tracker: &mut Vec<metrics::TrackerSample>,
) -> Result<(), ExperimentError> {
    while let Some((tick, t)) = board.inbox.telemetry.pop_front() {
        rec.telemetry(log, tick, &t)?;
    }
    while let Some((tick, e)) = board.inbox.events.pop_front() {
        rec.event(log, tick, &e)?;
    }
    let samples = board
        .transport_mut()
        .tracker()
        .map_err(|source| BoardError::Io {
            what: "reading the EM tracker".to_owned(),
            source,
        })?;
    for s in &samples {
        rec.tracker(log, s)?;
    }
    tracker.extend(samples);
    if let Some(st) = board.transport().tracker_stats() {
        rec.tracker_link(log, &st)?;
    }
    Ok(())
}

/// Brings the board to `ready` (or leaves it holding straight): finds it as another host
/// left it and settles it ([`recover::settle`]: waits for a procedure, holds a stream, says
/// what to do about a fault), configures it, loads the calibration (straightening a held
/// bend along the stop ramp first, since a calibration may only change while straight),
/// then engages and pretensions as needed, and measures the board's clock
/// ([`Board::measure_clock`]).
pub fn prepare<T: Transport>(
    board: &mut Board<T>,
    cal: &CatheterParams<4>,
    drive: DriveMode,
) -> Result<(), ExperimentError> {
    prepare_reporting(board, cal, drive, 1, TelemetryFields::ALL)
}

/// [`prepare`] with telemetry every `telemetry_every_ticks` ticks carrying `telemetry_fields`
/// (a slow link's budget holds from the first frame).
pub fn prepare_reporting<T: Transport>(
    board: &mut Board<T>,
    cal: &CatheterParams<4>,
    drive: DriveMode,
    telemetry_every_ticks: u16,
    telemetry_fields: TelemetryFields,
) -> Result<(), ExperimentError> {
    recover::settle(board)?;
    board.request(HostMsg::Configure(BoardConfig {
        compensator: CompensatorConfig::None,
        telemetry_every_ticks,
        watchdog_ms: board.watchdog_ms(),
        drive,
        telemetry_fields,
    }))?;
    let load = HostMsg::load_calibration(cal).map_err(|e| BoardError::Send {
        what: "load-calibration".to_owned(),
        reason: e.to_string(),
    })?;
    match board.request(load.clone()) {
        Err(BoardError::Refused {
            reason: NackReason::WrongState,
            ..
        }) if board.state() == Some(BoardState::Holding) => {
            // Held bent by an earlier host: straighten first.
            recover::stop(board)?;
            board.request(load)?;
        }
        other => other?,
    }
    match board.state() {
        Some(BoardState::Idle | BoardState::Boot | BoardState::Released) => {
            board.request(HostMsg::Engage)?;
            board.wait_for(BoardState::Ready, recover::PROCEDURE_WAIT_MS)?;
        }
        Some(BoardState::Stopped) => {
            // Stopped while engaged: pretension again; stopped before contact: engage.
            match board.request(HostMsg::Pretension) {
                Err(BoardError::Refused {
                    reason: NackReason::WrongState,
                    ..
                }) => board.request(HostMsg::Engage)?,
                other => other?,
            }
            board.wait_for(BoardState::Ready, recover::PROCEDURE_WAIT_MS)?;
        }
        _ => {}
    }
    board.measure_clock()?;
    Ok(())
}

/// Runs the plan on a prepared board (see [`prepare`]), logging into `log`. `progress` gets
/// (ticks done, ticks total); `stop` is polled every tick (Ctrl-C): when set, the board is held
/// and stopped and [`ExperimentError::Interrupted`] returned.
pub fn run<T: Transport>(
    board: &mut Board<T>,
    plan: &Plan,
    cal: &CatheterParams<4>,
    log: &mut LogWriter,
    progress: &mut dyn FnMut(u64, u64),
    stop: &AtomicBool,
) -> Result<Outcome, ExperimentError> {
    let wall = Instant::now();
    let hz = board.tick_hz();
    let kinematics = crate::pose::Kinematics {
        l0: cal.l0,
        tip_offset_m: plan.tip_offset_m,
    };
    let mut rec = Recorder::new(hz, kinematics);
    let total = plan.total_ticks(hz);
    let start_tick = board.board_tick().unwrap_or(0);
    let mut done = 0u64;
    let mut runs = Vec::new();
    let mut fitted_runs = Vec::new();
    let mut index = 0u32;
    for &axis in &plan.axes {
        for trial in 1..=plan.trials {
            for (condition, compensator) in plan.conditions().into_iter().enumerate() {
                let compensated = condition > 0;
                board.request(HostMsg::Configure(BoardConfig {
                    compensator,
                    telemetry_every_ticks: plan.telemetry_every_ticks,
                    watchdog_ms: board.watchdog_ms_every(plan.point_every_ticks),
                    drive: plan.drive,
                    telemetry_fields: plan.telemetry_fields,
                }))?;
                let sinus = plan.sinusoid(axis)?;
                let targets = per_tick(&sinus, hz);
                let n = targets.len();
                let (w0, w1) = sinus.window();
                let lead = board.stream_lead_every(plan.lead_ticks, plan.point_every_ticks);
                let first = board.board_tick().unwrap_or(0) + u64::from(lead);
                let t_first = first as f64 / f64::from(hz);
                let marker = |phase, wall_s| RunMarker {
                    phase,
                    run: index,
                    axis,
                    trial,
                    compensated,
                    drive: plan.drive,
                    compensator: describe(&compensator),
                    amplitude_deg: plan.amplitude.to_degrees(),
                    period_s: plan.period_s,
                    cycles: plan.cycles,
                    l0_mm: cal.l0 * 1e3,
                    tip_offset_mm: plan.tip_offset_m.map(|v| v * 1e3),
                    eval_start_s: t_first + w0,
                    eval_end_s: t_first + w1,
                    wall_s,
                };
                let run_wall = Instant::now();
                log.write(rec.ns(first), &marker(RunPhase::Start, None))?;
                let _ = rec.take_desired();
                let mut tracker = Vec::new();
                let mut failure = None;
                let streamed = board.stream_every(&targets, plan.point_every_ticks, lead, |b| {
                    if let Err(e) = drain(b, &mut rec, log, &mut tracker) {
                        failure = Some(e);
                        return false;
                    }
                    let now = b.board_tick().unwrap_or(start_tick);
                    progress(done + now.saturating_sub(first), total);
                    !stop.load(Ordering::Relaxed)
                });
                if let Some(e) = failure {
                    return Err(e);
                }
                let label = || metrics::run_label(axis, trial, compensated);
                let span = Span {
                    first,
                    ticks: n,
                    tick_hz: hz,
                };
                let streamed =
                    held_first(board, &mut rec, log, &mut tracker, streamed, label, span)?;
                debug_assert_eq!(streamed.first, first);
                if stop.load(Ordering::Relaxed) {
                    return interrupt(board, &mut rec, log);
                }
                // Let the board reach the last point and hold there.
                board.wait_for(BoardState::Holding, 5_000 + u64::from(lead))?;
                drain(board, &mut rec, log, &mut tracker)?;
                check_followed(&mut rec, first, n, hz, label)?;
                let end = board.board_tick().unwrap_or(first);
                log.write(
                    rec.ns(end),
                    &marker(RunPhase::End, Some(run_wall.elapsed().as_secs_f64())),
                )?;
                done += n as u64;
                let sink = if condition == 2 {
                    &mut fitted_runs
                } else {
                    &mut runs
                };
                sink.push(metrics::Run {
                    axis,
                    trial,
                    compensated,
                    drive: plan.drive,
                    l0: cal.l0,
                    tip_offset_m: plan.tip_offset_m,
                    window_s: (t_first + w0, t_first + w1),
                    desired: rec.take_desired(),
                    tracker,
                });
                index += 1;
            }
        }
    }
    progress(total, total);
    let end_tick = board.board_tick().unwrap_or(start_tick);
    let status = board.status()?;
    rec.status(log, end_tick, &status, board.retransmissions())?;
    let table = if fitted_runs.is_empty() {
        metrics::table1(&runs)?
    } else {
        metrics::table1_with_fitted(&runs, &fitted_runs)?
    };
    Ok(Outcome {
        table,
        simulated_s: end_tick.saturating_sub(start_tick) as f64 / f64::from(hz),
        wall_s: wall.elapsed().as_secs_f64(),
        ticks: end_tick.saturating_sub(start_tick),
    })
}

/// Ctrl-C: hold, then stop (tensions ramp to tmin), log what came, and report.
fn interrupt<T: Transport>(
    board: &mut Board<T>,
    rec: &mut Recorder,
    log: &mut LogWriter,
) -> Result<Outcome, ExperimentError> {
    let mut sink = Vec::new();
    board.request(HostMsg::Hold)?;
    board.request(HostMsg::Stop)?;
    let stopped = board.wait_for(BoardState::Stopped, 5_000);
    drain(board, rec, log, &mut sink)?;
    stopped?;
    Err(ExperimentError::Interrupted)
}

/// The run marker's compensator description of the fitted compensator (the inverse of each
/// axis's model in the calibration: a Prandtl-Ishlinskii model, an envelope play or a
/// generalized play): what the report sorts its runs by.
pub const FITTED_DESCRIPTION: &str = "fitted hysteresis inverse";

/// Whether a run marker's compensator description names the fitted compensator, as written
/// now or by versions that named every fitted model a Prandtl-Ishlinskii inverse.
pub fn is_fitted(description: &str) -> bool {
    description == FITTED_DESCRIPTION || description == "fitted prandtl-ishlinskii inverse"
}

/// `none`, or `directional width=20deg deadband=0.5deg ramp=0s`.
pub fn describe(c: &CompensatorConfig) -> String {
    match c {
        CompensatorConfig::None => "none".to_owned(),
        CompensatorConfig::Directional {
            width,
            deadband,
            ramp_s,
        } => format!(
            "directional width={:.3}deg deadband={:.3}deg ramp={ramp_s}s",
            width.to_degrees(),
            deadband.to_degrees()
        ),
        CompensatorConfig::Fitted => FITTED_DESCRIPTION.to_owned(),
        CompensatorConfig::Measured { deadband, ramp_s } => format!(
            "directional measured-backlash deadband={:.3}deg ramp={ramp_s}s",
            deadband.to_degrees()
        ),
    }
}

/// `ap` / `rl`.
pub fn axis_label(axis: Axis) -> &'static str {
    axis_name::as_str(axis)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fitted_runs_are_found_by_their_description_old_or_new() {
        assert!(is_fitted(&describe(&CompensatorConfig::Fitted)));
        assert!(is_fitted("fitted prandtl-ishlinskii inverse"));
        for other in [
            CompensatorConfig::None,
            CompensatorConfig::paper(),
            CompensatorConfig::Measured {
                deadband: 0.0,
                ramp_s: 0.0,
            },
        ] {
            assert!(!is_fitted(&describe(&other)), "{other:?}");
        }
    }
}
