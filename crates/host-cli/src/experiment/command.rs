//! `zeroslack experiment` as one call, for the binary and the Python package alike.

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use zeroslack_core::CatheterParams;
use zeroslack_core::compensate::CompensatorConfig;

use super::{ExperimentError, Plan, RunError, prepare_reporting, run};
use crate::board::{Board, Transport, open};
use crate::cli::{CompensatorKind, ExperimentArgs, check_output, prepare_log_output};
use crate::error::CliError;
use crate::log::LogWriter;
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
pub fn plan(args: &ExperimentArgs, cal: &CatheterParams<4>) -> Result<Plan, CliError> {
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
    let cal = open::calibration(&args.board).map_err(|e| RunError::about("calibration", e))?;
    args.check_envelope(cal.max_bending_angle)?;
    let plan = plan(args, &cal).map_err(|e| RunError::about("compensator", e))?;
    plan.sinusoid(zeroslack_core::geometry::Axis::Ap)
        .map_err(|e| CliError::input(format!("trajectory: {e}")))?;
    prepare_log_output(args.out.is_some(), &args.out_path())
        .map_err(|e| RunError::about("out", e))?;
    if let Some(json) = &args.json {
        check_output("--json", json).map_err(|e| RunError::about("json", e))?;
    }
    let mut log = args
        .live
        .serve(log)
        .map_err(|e| RunError::about("live", e))?;
    crate::log::provenance::record_session(&mut log, &args.board, &cal, board)
        RunError::about(
            "out",
            CliError::input(format!("--out {}: {e}", out.display())),
        )
    })?;
    let result = prepare_reporting(
        board,
        &cal,
        plan.drive,
        plan.telemetry_every_ticks,
        plan.telemetry_fields,
    )
    .and_then(|()| {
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
