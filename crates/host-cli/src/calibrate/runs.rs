//! The calibration's runs on the board: one uncompensated trajectory streamed and logged,
//! its tracker samples in the run's frame, and the hold and stop after Ctrl-C.

use std::sync::atomic::{AtomicBool, Ordering};

use zeroslack_core::geometry::{Axis, BendFrame};
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{BoardState, DriveMode, HostMsg};
use zeroslack_core::trajectory::Sinusoid;

use super::pi_fit::AxisRun;
use super::{CalibrateError, CalibrationPlan};
use crate::board::{Board, Transport};
use crate::experiment::{ExperimentError, Span, check_followed, drain, held_first, per_tick};
use crate::log::LogWriter;
use crate::log::records::{RunMarker, RunPhase, axis_name};
use crate::metrics;
use crate::pose::{angles_from_quaternion, on_axis};
use crate::recorder::Recorder;

/// Ctrl-C: hold, then stop (tensions ramp to tmin), log what came.
pub(super) fn interrupt<T: Transport>(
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
pub(super) struct RunId {
    pub(super) index: u32,
    pub(super) iteration: u32,
    pub(super) axis: Axis,
}

/// A run's data for the fits: the Table 1 run (window: the whole run) and the axis's
/// commanded angle per tick with the tracker samples.
pub(super) struct Recorded {
    pub(super) run: metrics::Run,
    pub(super) axis: AxisRun,
}

/// A calibration run's sinusoid on one axis of the layout's frame (the layout's rotation,
/// however small): the axis one tendon pair bends, so the other pair holds still and its play
/// cannot hide the coupling that measures the rotation. The compensators act in that frame
/// from a rotation of a degree on ([`zeroslack_core::control::compensation_frame`]).
pub(super) struct Along<'a> {
    pub(super) sinus: &'a Sinusoid,
    pub(super) frame: BendFrame,
}

/// One uncompensated sinusoid `along` its axis `id.axis` of the frame, with calibration
/// `cal` loaded; `None` when `stop` was set (the board is then held and stopped by the
/// caller). The fits' run holds the command and the measured angle along that axis.
#[allow(clippy::too_many_arguments)]
pub(super) fn run_axis<T: Transport>(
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
pub(super) struct RunShape {
    pub(super) amplitude_deg: f64,
    pub(super) period_s: f64,
    pub(super) cycles: f64,
}

/// A streamed calibration run: the Table 1 run (window: the whole run) and the tracker's
/// angles in the run's frame, each at its tick index from the run's first.
pub(super) struct Streamed {
    pub(super) run: metrics::Run,
    pub(super) dt: f64,
    pub(super) samples: Vec<(usize, [f64; 2])>,
}

impl Streamed {
    /// The fits' run of `axis`: the command `in_frame` and the measured angle along it.
    pub(super) fn along(&self, in_frame: &[[f64; 2]], axis: Axis) -> AxisRun {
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
pub(super) fn run_targets<T: Transport>(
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
    board.catch_up()?;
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
    let streamed = held_first(board, rec, log, &mut tracker, streamed, label, span)?;
    if stop.load(Ordering::Relaxed) {
        return Ok(None);
    }
    board.wait_for(BoardState::Holding, 5_000 + u64::from(lead))?;
    drain(board, rec, log, &mut tracker)?;
    check_followed(rec, first, targets.len(), hz, label)?;
    if streamed.late > 0 {
        return Err(ExperimentError::Skipped {
            run: label(),
            late: streamed.late,
            points: targets.len(),
        });
    }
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
