//! `zeroslack experiment` as one call, for the binary and the Python package alike.

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use zeroslack_core::CatheterParams;
use zeroslack_core::compensate::CompensatorConfig;
use zeroslack_core::protocol::Pacing;

use super::{ExperimentError, Plan, RunError, prepare_reporting, run};
use crate::board::{Board, Transport, open};
use crate::cli::{CompensatorKind, ExperimentArgs, check_output, prepare_log_output};
use crate::error::CliError;
use crate::log::LogWriter;
use crate::pose::Kinematics;
use crate::report::{format_table, table_json};

/// What `zeroslack experiment` produced.
#[derive(Debug, Clone)]
pub struct ExperimentReport {
    /// The `--json` document.
    pub json: serde_json::Value,
    /// Table 1 beside the paper's figures, as printed.
    pub text: String,
}

fn failure(e: ExperimentError) -> CliError {
    match e {
        ExperimentError::Trajectory(t) => CliError::input(format!("trajectory: {t}")),
        ExperimentError::Interrupted => CliError::interrupted(ExperimentError::Interrupted),
        other => CliError::failure(other),
    }
}

/// The plan the flags describe for a catheter calibrated as `cal`: the compensated runs use
/// the directional compensator (its width measured when `cal` holds the backlash), and when
/// `cal` holds fitted hysteresis models for both axes each trial also runs the fitted
/// compensator. `--compensator fitted` without them is refused (exit code 2).
pub fn plan(
    args: &ExperimentArgs,
    cal: &CatheterParams<4>,
    kinematics: &Kinematics,
) -> Result<Plan, CliError> {
    let fitted = args.compensation.fitted_models(cal)?;
    let compensator = match args.compensation.compensator {
        Some(CompensatorKind::None) => CompensatorConfig::None,
        _ => args.compensation.directional(cal),
    };
    Ok(Plan {
        amplitude: args.amplitude_deg.to_radians(),
        period_s: args.period_s,
        cycles: args.cycles,
        trials: args.trials,
        axes: args.axes.clone(),
        compensator,
        fitted,
        ease_s: args.ease_s,
        drive: args.drive.mode(),
        telemetry_every_ticks: args.link.telemetry_every,
        telemetry_fields: args.link.telemetry_fields.fields(),
        point_every_ticks: args.link.point_every,
        lead_ticks: args.link.lead_ticks,
        tip_offset_m: kinematics.tip_offset_m,
    })
}

/// Runs the experiment the flags describe: opens the board, prepares it, runs every trial,
/// finishes the log (also after Ctrl-C, which `stop` signals), writes `--json` if asked.
pub fn run_report(
    args: &ExperimentArgs,
    show_progress: bool,
    stop: &AtomicBool,
) -> Result<ExperimentReport, CliError> {
    run_checked(args, show_progress, stop).map_err(RunError::into_cli)
}

/// [`run_report`] for options built in code: checks them first ([`ExperimentArgs::check`]),
/// and its errors say which option they concern.
pub fn run_checked(
    args: &ExperimentArgs,
    show_progress: bool,
    stop: &AtomicBool,
) -> Result<ExperimentReport, RunError> {
    let wall = Instant::now();
    let (cal, plan) = checked(args)?;
    let mut board = open::open(&args.board, &cal)?;
    run_opened(args, &cal, &plan, &mut board, show_progress, stop, wall)
}

/// [`run_checked`] on a board the caller holds open (the Python package's in-process board):
/// of the board options only the calibration (and `ignore_catheter_id`) apply, the
/// calibration refused when it was identified on another catheter than the attached one.
pub fn run_on<T: Transport>(
    args: &ExperimentArgs,
    board: &mut Board<T>,
    show_progress: bool,
    stop: &AtomicBool,
) -> Result<ExperimentReport, RunError> {
    let wall = Instant::now();
    let (cal, plan) = checked(args)?;
    open::check_calibration_catheter(&args.board, board)?;
    run_opened(args, &cal, &plan, board, show_progress, stop, wall)
}

/// Checks the options, the calibration, the trajectory and the outputs before a board is
/// touched; the calibration and the plan.
fn checked(args: &ExperimentArgs) -> Result<(CatheterParams<4>, Plan), RunError> {
    args.check()?;
    let (cal, kinematics) = open::calibration_with_kinematics(&args.board)
        .map_err(|e| RunError::about("calibration", e))?;
    args.check_envelope(cal.max_bending_angle)?;
    let plan = plan(args, &cal, &kinematics).map_err(|e| RunError::about("compensator", e))?;
    plan.sinusoid(zeroslack_core::geometry::Axis::Ap)
        .map_err(|e| CliError::input(format!("trajectory: {e}")))?;
    prepare_log_output(args.out.is_some(), &args.out_path())
        .map_err(|e| RunError::about("out", e))?;
    if let Some(json) = &args.json {
        check_output("--json", json).map_err(|e| RunError::about("json", e))?;
    }
    Ok((cal, plan))
}

/// Runs the checked experiment on the open `board` (see [`run_checked`]); `wall` is when
/// the command started.
fn run_opened<T: Transport>(
    args: &ExperimentArgs,
    cal: &CatheterParams<4>,
    plan: &Plan,
    board: &mut Board<T>,
    show_progress: bool,
    stop: &AtomicBool,
    wall: Instant,
) -> Result<ExperimentReport, RunError> {
    let cal = *cal;
    let out = args.out_path();
    let log = LogWriter::create(&out).map_err(|e| {
        RunError::about(
            "out",
            CliError::input(format!("--out {}: {e}", out.display())),
        )
    })?;
    let mut log = args
        .live
        .serve(log)
        .map_err(|e| RunError::about("live", e))?;
    crate::log::provenance::record_session(&mut log, &args.board, &cal, board)
        .map_err(CliError::failure)?;
    let bar = if show_progress {
        let bar = ProgressBar::new(plan.total_ticks(board.tick_hz()));
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} experiment [{bar:32}] {percent:>3}% board time {msg} ({elapsed})",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Some(bar)
    } else {
        None
    };
    let hz = f64::from(board.tick_hz());
    let pacing_before = board.last_pacing();
    let result = prepare_reporting(
        board,
        &cal,
        plan.drive,
        plan.telemetry_every_ticks,
        plan.telemetry_fields,
    )
    .and_then(|()| {
        run(
            board,
            plan,
            &cal,
            &mut log,
            &mut |done, total| {
                if let Some(b) = &bar {
                    b.set_length(total);
                    b.set_position(done);
                    b.set_message(format!("{:.1} s", done as f64 / hz));
                }
            },
            stop,
        )
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    // The log is finished whatever happened, so it keeps what ran.
    let summary = log.finish().map_err(CliError::failure)?;
    // Read after the log is finished: the request changes nothing the run measured. A run
    // that failed on a board that fell behind says so too (the lag may be why it failed).
    let late = late_ticks(board, pacing_before);
    if let Some((n, worst_us)) = late.filter(|(n, _)| *n > 0) {
        eprintln!(
            "{}",
            behind_warning(&board.transport().describe(), n, worst_us)
        );
    }
    let outcome = result.map_err(failure)?;
    let link = board.link_stats();
    let wall_s = wall.elapsed().as_secs_f64();
    let mut json = serde_json::to_value(table_json(
        &outcome.table,
        outcome.simulated_s,
        Some(wall_s),
    ))
    .map_err(CliError::failure)?;
    if let Some(obj) = json.as_object_mut() {
        obj.insert("log".to_owned(), summary.path.display().to_string().into());
        obj.insert("log_bytes".to_owned(), summary.bytes.into());
        let per_tick = summary.bytes as f64 / (outcome.ticks.max(1) as f64);
        obj.insert("log_bytes_per_tick".to_owned(), per_tick.into());
        obj.insert("board".to_owned(), board.transport().describe().into());
        obj.insert("board_link".to_owned(), link.to_json());
        if let Some(st) = board.transport().tracker_stats() {
            obj.insert("tracker".to_owned(), tracker_json(&st));
        }
        if let Some((n, worst_us)) = late {
            obj.insert("board_late_ticks".to_owned(), n.into());
            obj.insert(
                "board_max_lag_ms".to_owned(),
                (f64::from(worst_us) / 1e3).into(),
            );
        }
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&json).map_err(CliError::failure)?;
        crate::output::write_bytes_atomic(path, format!("{text}\n").as_bytes()).map_err(|e| {
            let e = CliError::input(format!("--json {}: cannot write: {e}", path.display()));
            RunError::about("json", e)
        })?;
    }
    let tracker_line = board
        .transport()
        .tracker_stats()
        .map(|st| format!("{}\n", crate::board::tracker::describe_stats(&st)))
        .unwrap_or_default();
    let text = format!(
        "{}\n{} runs on {}: {:.1} s of board time in {:.2} s of wall time\n{}\n{tracker_line}log: {} ({} bytes, {:.0} bytes per tick)\n",
        format_table(&outcome.table),
        outcome.table.runs.len(),
        board.transport().describe(),
        outcome.simulated_s,
        wall_s,
        link.describe(),
        summary.path.display(),
        summary.bytes,
        summary.bytes as f64 / (outcome.ticks.max(1) as f64),
    );
    Ok(ExperimentReport { json, text })
}

/// The ticks the board ran late during the run (its count now less the count in the last
/// status heard before the run, or since it started when none was) and its worst lag (us)
/// since it started, when it answers.
fn late_ticks<T: Transport>(board: &mut Board<T>, before: Option<Pacing>) -> Option<(u32, u32)> {
    let before = before.map_or(0, |p| p.late_ticks);
    board.status().ok().map(|s| {
        (
            s.pacing.late_ticks.saturating_sub(before),
            s.pacing.max_lag_us,
        )
    })
}

/// The line the host prints on stderr after a run on a board that fell behind its clock:
/// `late` ticks of the run ran more than their bound late; `worst_us` is the worst lag since
/// the board started.
pub fn behind_warning(board: &str, late: u32, worst_us: u32) -> String {
    format!(
        "zeroslack: warning: {board} fell behind its clock: {late} tick(s) of this run ran more \
         than their bound late (the worst lag since it started: {:.1} ms); its timing, and so \
         this run's results, are not those of a real-time board. Run it slower (firmware-sim \
         --speed) or alone on the machine",
        f64::from(worst_us) / 1e3
    )
}

/// The tracker link's counters as the `tracker` object of `--json`.
fn tracker_json(st: &zeroslack_core::protocol::TrackerStats) -> serde_json::Value {
    let f = &st.frames;
    serde_json::json!({
        "samples": st.samples,
        "lost": st.lost,
        "refused": st.refused(),
        "crc_errors": f.crc_errors,
        "framing_errors": f.framing_errors(),
        "not_a_sample": f.malformed,
        "invalid": st.invalid,
        "stale": st.stale,
    })
}

/// Runs the experiment and returns its `--json` document (what `zeroslack.run_experiment`
/// returns in Python).
pub fn run_command(
    args: &ExperimentArgs,
    show_progress: bool,
    stop: &AtomicBool,
) -> Result<serde_json::Value, CliError> {
    run_report(args, show_progress, stop).map(|r| r.json)
}
