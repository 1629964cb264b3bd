//! `zeroslack stream TRAJ.csv`: stream a trajectory file to the board at its tick rate, with
//! logging and a live progress line.

use std::sync::atomic::{AtomicBool, Ordering};

use indicatif::{ProgressBar, ProgressStyle};
use zeroslack_core::protocol::{BoardConfig, BoardState, HostMsg, TelemetryFields};

use crate::board::{BoardError, open};
use crate::cli::{StreamArgs, prepare_log_output};
use crate::error::CliError;
use crate::experiment::{check_followed, prepare};
use crate::log::LogWriter;
use crate::recorder::Recorder;
use crate::trajectory_csv::{self, TrajectoryPoint};

/// Most board ticks one stream may last: 4 M, about 67 minutes at 1 kHz (64 MB of
/// targets), above the trajectory file's horizon ([`trajectory_csv::MAX_T_S`]) at 1 kHz.
pub const MAX_STREAM_TICKS: usize = 4_000_000;

/// The targets of `points` resampled at `tick_hz`, linearly between rows, from time 0 to the
/// last row's time (the first row's target is held before its time). Refuses (with why) a
/// trajectory longer than [`MAX_STREAM_TICKS`] at this rate, before allocating anything.
pub fn resample(points: &[TrajectoryPoint], tick_hz: u32) -> Result<Vec<[f64; 2]>, String> {
    let (Some(first), Some(last)) = (points.first(), points.last()) else {
        return Ok(Vec::new());
    };
    let hz = f64::from(tick_hz.max(1));
    let ticks = (last.t_s * hz).round().max(0.0);
    // NaN cannot come from a checked file, but is refused here all the same.
    if ticks.is_nan() || ticks >= MAX_STREAM_TICKS as f64 {
        return Err(format!(
            "the trajectory lasts {} s, {ticks:.0} ticks at the board's {tick_hz} Hz: more than \
             a stream's limit of {MAX_STREAM_TICKS} ticks",
            last.t_s
        ));
    }
    let n = ticks as usize + 1;
    let mut out = Vec::with_capacity(n);
    let mut k = 0usize;
    for i in 0..n {
        let t = i as f64 / hz;
        while points.get(k + 1).is_some_and(|p| p.t_s <= t) {
            k += 1;
        }
        let a = points.get(k).copied().unwrap_or(*first);
        let target = match points.get(k + 1) {
            Some(b) if t > a.t_s => {
                let f = (t - a.t_s) / (b.t_s - a.t_s);
                [
                    a.angles[0] + f * (b.angles[0] - a.angles[0]),
                    a.angles[1] + f * (b.angles[1] - a.angles[1]),
                ]
            }
            _ => a.angles,
        };
        out.push(target);
    }
    Ok(out)
}

/// Runs the stream; returns the lines to print.
pub fn run(args: &StreamArgs, show_progress: bool, stop: &AtomicBool) -> Result<String, CliError> {
    let (cal, kinematics) = open::calibration_with_kinematics(&args.board)?;
    args.compensation.fitted_models(&cal)?;
    let envelope = trajectory_csv::bending_envelope(cal.max_bending_angle);
    let points = trajectory_csv::read_with(&args.trajectory, &envelope)
        .map_err(|e| CliError::input(e.to_string()))?;
    let out = args.out_path();
    prepare_log_output(args.out.is_some(), &out)?;
    let mut board = open::open(&args.board, &cal)?;
    let hz = board.tick_hz();
    let targets = resample(&points, hz)
        .map_err(|e| CliError::input(format!("{}: {e}", args.trajectory.display())))?;
    let log = LogWriter::create(&out)
        .map_err(|e| CliError::input(format!("--out {}: {e}", out.display())))?;
    let mut log = args.live.serve(log)?;
    crate::log::provenance::record_session(&mut log, &args.board, &cal, &mut board)
        .map_err(CliError::failure)?;
    let mut rec = Recorder::new(hz, kinematics);
    let bar = show_progress.then(|| {
        let b = ProgressBar::new(targets.len() as u64);
        b.set_style(
            ProgressStyle::with_template("{spinner} stream {pos}/{len} ticks {msg} ({elapsed})")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    });
    let drive = args.drive.mode();
    let mut result = prepare(&mut board, &cal, drive)
        .map_err(|e| CliError::failure(e.to_string()))
        .and_then(|()| {
            board
                .request(HostMsg::Configure(BoardConfig {
                    compensator: args.compensator(),
                    telemetry_every_ticks: 1,
                    watchdog_ms: board.watchdog_ms(),
                    drive,
                    telemetry_fields: TelemetryFields::ALL,
                }))
                .map_err(|e| CliError::failure(e.to_string()))
        });
    let mut log_error = None;
    let mut late = 0u64;
    let mut held = None;
    if result.is_ok() {
        let lead = board.stream_lead(60);
        let first = board.board_tick().unwrap_or(0) + u64::from(lead);
        let streamed = board.stream(&targets, lead, |b| {
            while let Some((tick, t)) = b.inbox.telemetry.pop_front() {
                if let Err(e) = rec.telemetry(&mut log, tick, &t) {
                    log_error = Some(e);
                }
                if let Some(bar) = &bar {
                    bar.set_position(tick.saturating_sub(first));
                    bar.set_message(format!(
                        "ap {:+.1} deg rl {:+.1} deg {}",
                        f64::from(t.desired_rad[0]).to_degrees(),
                        f64::from(t.desired_rad[1]).to_degrees(),
                        t.state.name()
                    ));
                }
            }
            while let Some((tick, e)) = b.inbox.events.pop_front() {
                let _ = rec.event(&mut log, tick, &e);
            }
            if let Ok(samples) = b.transport_mut().tracker() {
                for s in &samples {
                    let _ = rec.tracker(&mut log, s);
                }
            }
            log_error.is_none() && !stop.load(Ordering::Relaxed)
        });
        if let Ok(s) = &streamed {
            late = s.late;
        }
        let stopped_following = matches!(streamed, Err(BoardError::HeldMidStream { .. }));
        result = streamed
            .map(|_| ())
            .map_err(|e| CliError::failure(e.to_string()));
        if result.is_ok() && stop.load(Ordering::Relaxed) {
            // Ctrl-C: the stream was cut with a hold; now stop, tensions ramping to tmin.
            let _ = board.request(HostMsg::Stop);
            let _ = board.wait_for(BoardState::Stopped, 5_000);
            result = Err(CliError::interrupted(
                "interrupted: the board was held and stopped",
            ));
        } else if result.is_ok() {
            result = board
                .wait_for(BoardState::Holding, 5_000)
                .map_err(|e| CliError::failure(e.to_string()));
        }
        while let Some((tick, t)) = board.inbox.telemetry.pop_front() {
            let _ = rec.telemetry(&mut log, tick, &t);
        }
        while let Some((tick, e)) = board.inbox.events.pop_front() {
            let _ = rec.event(&mut log, tick, &e);
        }
        held = check_followed(&mut rec, first, targets.len(), board.tick_hz(), || {
            "the stream".to_owned()
        })
        .err();
        if stopped_following && let Some(h) = held.take() {
            // The hold, when and why, is the cause; the refusal of the rest followed from it.
            result = Err(CliError::failure(h.to_string()));
        }
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    // A failed stream holds the board before the host goes away.
    board.hold_if_moving();
    let summary = log.finish().map_err(CliError::failure)?;
    if let Some(e) = log_error {
        return Err(CliError::failure(e));
    }
    result?;
    let late_note = if late > 0 {
        format!(" ({late} points arrived too late and were dropped)")
    } else {
        String::new()
    };
    let held_note = held.map_or(String::new(), |e| format!("warning: {e}\n"));
    Ok(format!(
        "{held_note}streamed {} ({} ticks) to {}{late_note}; the board holds the last target\nlog: {} ({} bytes)\n",
        args.trajectory.display(),
        targets.len(),
        board.transport().describe(),
        summary.path.display(),
        summary.bytes
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resamples_linearly_at_the_tick_rate() {
        let pts = [
            TrajectoryPoint {
                t_s: 0.0,
                angles: [0.0, 0.0],
            },
            TrajectoryPoint {
                t_s: 0.004,
                angles: [0.4, -0.4],
            },
        ];
        let r = resample(&pts, 1000).unwrap();
        assert_eq!(r.len(), 5);
        assert!((r[2][0] - 0.2).abs() < 1e-12 && (r[2][1] + 0.2).abs() < 1e-12);
        assert_eq!(r[4], [0.4, -0.4]);
    }

    #[test]
    fn refuses_a_stream_past_its_limit_before_allocating() {
        for t_s in [1e6, 1e9, 1.8e16, f64::MAX] {
            let pts = [
                TrajectoryPoint {
                    t_s: 0.0,
                    angles: [0.0, 0.0],
                },
                TrajectoryPoint {
                    t_s,
                    angles: [0.0, 0.0],
                },
            ];
            let e = resample(&pts, 1000).unwrap_err();
            assert!(e.contains("limit of 4000000 ticks"), "{e}");
        }
    }
}
