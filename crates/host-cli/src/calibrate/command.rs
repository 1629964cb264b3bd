//! `zeroslack calibrate` as a command: the checks before the board moves, the loop, the
//! calibration file and the printed summary.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use zeroslack_core::geometry::Axis;
use zeroslack_core::params::CatheterParams;

use super::summary::{band_summary, compensator_summary, droop_summary, stop_reason, tip_summary};
use super::{CalibrateError, CalibrationPlan, Outcome, calibrate, fit_report};
use crate::board::{Board, Transport, open};
use crate::cli::{CalibrateArgs, check_output, prepare_log_output};
use crate::error::CliError;
use crate::experiment::ExperimentError;
use crate::log::LogWriter;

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
    let report = fit_report(initial, &outcome);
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
