//! Running the runs of a sweep: one run as `zeroslack experiment` would run it, and all of
//! them on worker threads.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use clap::Parser;
use firmware_sim::sim::Simulator;
use serde::{Deserialize, Serialize};
use zeroslack_core::geometry::Axis;
use zeroslack_core::params::CatheterParams;
use zeroslack_firmware::FirmwareConfig;

use super::spec::{Calibration, RunSpec};
use crate::board::{Board, InProcess};
use crate::calibrate::{self, CalibrationPlan};
use crate::cli::{Cli, Command};
use crate::experiment::{self, ExperimentError};
use crate::log::LogWriter;
use crate::pose::Kinematics;
use crate::report::table_json;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Table 1 was measured.
    Ok,
    /// The run failed; `error` says why.
    Failed,
    /// Ctrl-C stopped it (the board was held and stopped).
    Interrupted,
}

/// What one run of a sweep gave: its settings (enough to run it again alone) and its
/// Table 1. One line of `results.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Run index, from 0.
    pub run: u32,
    /// Variant index, from 0.
    pub variant: u32,
    /// The run's seed.
    pub seed: i64,
    /// The compensator compared.
    pub compensator: String,
    /// The varied parameters' values, by key as written in the sweep file.
    pub params: BTreeMap<String, serde_json::Value>,
    /// How the run ended.
    pub status: Status,
    /// Why it failed, if it did.
    pub error: Option<String>,
    /// Table 1 of the run: the document of `zeroslack experiment --json` (without the log
    /// keys); `null` when the run failed.
    pub table: Option<serde_json::Value>,
    /// Host wall time of the run, calibration included (s).
    pub wall_s: f64,
    /// The seed of each of the plant's noise generators.
    pub seeds: BTreeMap<String, i64>,
    /// The options of `zeroslack experiment` it ran with (plus `--plant` and
    /// `--calibration` to run it alone).
    pub experiment_args: Vec<String>,
    /// `paper`, `file NAME` or `identify`.
    pub calibration: String,
    /// The identified calibration's file text, with `identify`.
    pub identified_calibration: Option<String>,
    /// The run's plant file.
    pub plant_toml: String,
    /// The run's MCAP log, when kept.
    pub log: Option<PathBuf>,
}

/// The run's calibration, the host's kinematics it describes and, when identified, its text.
fn calibration_of(
    spec: &RunSpec,
    stop: &AtomicBool,
) -> Result<(CatheterParams<4>, Kinematics, Option<String>), String> {
    match &spec.calibration {
        Calibration::Paper => {
            let p = CatheterParams::default();
            Ok((p, Kinematics::arc(p.l0), None))
        }
        Calibration::File { name, text } => {
            crate::calibration_file::parse_with_kinematics(name, text)
                .map(|(c, k)| (c, k, None))
                .map_err(|e| e.message)
        }
        Calibration::Identify { args } => {
            identify(spec, args, stop).map(|(c, k, t)| (c, k, Some(t)))
        }
    }
}

/// `zeroslack calibrate` on the run's plant, on a board of its own, as the command line
/// would run it; the parameters go through the calibration file's text, as they would on
/// their way to `zeroslack experiment --calibration`.
fn identify(
    spec: &RunSpec,
    args: &[String],
    stop: &AtomicBool,
) -> Result<(CatheterParams<4>, Kinematics, String), String> {
    let argv = [
        "zeroslack",
        "calibrate",
        "--write-calibration=identified.toml",
    ]
    .into_iter()
    .map(String::from)
    .chain(args.iter().cloned());
    let cargs = match Cli::try_parse_from(argv)
        .map_err(|e| e.to_string())?
        .command
    {
        Command::Calibrate(a) => a,
        _ => return Err("not the options of `zeroslack calibrate`".to_owned()),
    };
    let initial = CatheterParams::<4>::default();
    let plan = CalibrationPlan::from_args(&cargs);
    let mut board = open(spec, &initial)?;
    let scratch = scratch_log(spec, "calibrate");
    let mut log = LogWriter::create(&scratch).map_err(|e| e.to_string())?;
    let result = calibrate::calibrate(&mut board, &plan, &initial, &mut log, stop, &mut |_| {});
    let _ = log.discard();
    let outcome = result.map_err(|e| format!("calibration: {e}"))?;
    let text = crate::calibration_file::to_toml(
        &outcome.params,
        &calibrate::fit_report(initial, &outcome),
        "identified by zeroslack sweep",
    )
    .map_err(|e| e.message)?;
    let (params, kinematics) =
        crate::calibration_file::parse_with_kinematics("identified calibration", &text)
            .map_err(|e| e.message)?;
    Ok((params, kinematics, text))
}

fn open(spec: &RunSpec, cal: &CatheterParams<4>) -> Result<Board<InProcess>, String> {
    let plant = spec.plant()?;
    let sim = Simulator::new(plant, *cal, FirmwareConfig::default())
        .map_err(|e| format!("in-process simulator: {e}"))?;
    Board::connect(InProcess::new(sim)).map_err(|e| format!("in-process simulator: {e}"))
}

/// A log file that is not kept: in the temporary directory, named for the process, the run
/// and a count of the scratch logs this process made (two sweeps may run at once).
fn scratch_log(spec: &RunSpec, what: &str) -> PathBuf {
    static COUNT: AtomicU64 = AtomicU64::new(0);
    std::env::temp_dir().join(format!(
        "zeroslack-sweep-{}-{}-{what}-run{}.mcap",
        std::process::id(),
        COUNT.fetch_add(1, Ordering::Relaxed),
        spec.run
    ))
}

/// Runs one run of a sweep as `zeroslack experiment --plant P --calibration C ARGS` would
/// (a fresh in-process board, the same plan, the same evaluation); `logs_dir` is where a
/// kept log goes. `progress` gets the fraction of the run's board time done. Never panics:
/// every failure is the record's `error`.
pub fn execute(
    spec: &RunSpec,
    logs_dir: Option<&Path>,
    stop: &AtomicBool,
    progress: &mut dyn FnMut(f64),
) -> RunRecord {
    let wall = Instant::now();
    let mut record = RunRecord {
        run: spec.run,
        variant: spec.variant,
        seed: spec.seed,
        compensator: spec.compensator.clone(),
        params: spec.params.clone(),
        status: Status::Failed,
        error: None,
        table: None,
        wall_s: 0.0,
        seeds: spec.seeds.clone(),
        experiment_args: spec.experiment_args.clone(),
        calibration: spec.calibration.label(),
        identified_calibration: None,
        plant_toml: spec.plant_toml.clone(),
        log: None,
    };
    let log_path = match (&spec.log, logs_dir) {
        (Some(name), Some(dir)) => Some(dir.join(name)),
        (Some(name), None) => Some(name.clone()),
        (None, _) => None,
    };
    match run_table(spec, log_path.as_deref(), stop, progress, &mut record) {
        Ok(table) => {
            record.status = Status::Ok;
            record.table = Some(table);
            record.log = log_path;
        }
        Err(RunFailure::Interrupted) => {
            record.status = Status::Interrupted;
            record.error = Some("interrupted".to_owned());
        }
        Err(RunFailure::Failed(e)) => record.error = Some(e),
    }
    record.wall_s = wall.elapsed().as_secs_f64();
    record
}

enum RunFailure {
    Interrupted,
    Failed(String),
}

impl From<String> for RunFailure {
    fn from(e: String) -> Self {
        Self::Failed(e)
    }
}

fn run_table(
    spec: &RunSpec,
    log_path: Option<&Path>,
    stop: &AtomicBool,
    progress: &mut dyn FnMut(f64),
    record: &mut RunRecord,
) -> Result<serde_json::Value, RunFailure> {
    let args = spec.experiment()?;
    let (cal, kinematics, identified) = calibration_of(spec, stop)?;
    record.identified_calibration = identified;
    if stop.load(Ordering::Relaxed) {
        return Err(RunFailure::Interrupted);
    }
    // The checks `zeroslack experiment` makes before it opens the board.
    let plan = experiment::plan(&args, &cal, &kinematics).map_err(|e| e.message)?;
    plan.sinusoid(Axis::Ap)
        .map_err(|e| format!("trajectory: {e}"))?;
    if plan.amplitude > cal.max_bending_angle {
        return Err(format!(
            "--amplitude-deg {}: past the catheter's bending envelope of {:.1} deg",
            args.amplitude_deg,
            cal.max_bending_angle.to_degrees()
        )
        .into());
    }
    let mut board = open(spec, &cal)?;
    let path = log_path.map_or_else(|| scratch_log(spec, "experiment"), Path::to_path_buf);
    let mut log = LogWriter::create(&path).map_err(|e| e.to_string())?;
    let result = experiment::prepare(&mut board, &cal, plan.drive).and_then(|()| {
        experiment::run(
            &mut board,
            &plan,
            &cal,
            &mut log,
            &mut |done, total| progress(done as f64 / total.max(1) as f64),
            stop,
        )
    });
    let finished = if log_path.is_some() {
        log.finish().map(|_| ()).map_err(|e| e.to_string())
    } else {
        log.discard().map_err(|e| e.to_string())
    };
    let outcome = match result {
        Ok(o) => o,
        Err(ExperimentError::Interrupted) => return Err(RunFailure::Interrupted),
        Err(e) => return Err(e.to_string().into()),
    };
    finished?;
    let json = serde_json::to_value(table_json(
        &outcome.table,
        outcome.simulated_s,
        Some(outcome.wall_s),
    ))
    .map_err(|e| e.to_string())?;
    Ok(json)
}

/// Runs `runs` on `threads` worker threads (at least 1), each run on a board of its own.
/// `on_record` gets each record as it is done, in run order (a record whose predecessors
/// are still running waits for them; at the end, or when `on_record` fails, whatever is
/// left is handed over in order). `on_progress` gets (runs done, fraction of all runs'
/// board time done) every 100 ms. After `stop` is set no new run starts and the running ones
/// are interrupted.
pub fn run_all(
    runs: &[RunSpec],
    threads: usize,
    logs_dir: Option<&Path>,
    stop: &AtomicBool,
    on_progress: &mut dyn FnMut(usize, f64),
    on_record: &mut dyn FnMut(RunRecord) -> Result<(), String>,
) -> Result<(), String> {
    let threads = threads.clamp(1, runs.len().max(1));
    let next = AtomicUsize::new(0);
    // Per worker: the fraction of its present run done, in millionths.
    let partial: Vec<AtomicU64> = (0..threads).map(|_| AtomicU64::new(0)).collect();
    let mut failure = None;
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel::<RunRecord>();
        for slot in &partial {
            let tx = tx.clone();
            let next = &next;
            scope.spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(spec) = runs.get(i) else { break };
                    let record = execute(spec, logs_dir, stop, &mut |f| {
                        slot.store((f.clamp(0.0, 1.0) * 1e6) as u64, Ordering::Relaxed);
                    });
                    slot.store(0, Ordering::Relaxed);
                    if tx.send(record).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        let mut pending = BTreeMap::new();
        let mut expected = runs.first().map_or(0, |r| r.run);
        let mut done = 0usize;
        let total = runs.len().max(1) as f64;
        loop {
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(record) => {
                    done += 1;
                    pending.insert(record.run, record);
                    while let Some(r) = pending.remove(&expected) {
                        expected += 1;
                        if failure.is_none()
                            && let Err(e) = on_record(r)
                        {
                            failure = Some(e);
                            stop.store(true, Ordering::Relaxed);
                        }
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
            let inflight: f64 = partial
                .iter()
                .map(|p| p.load(Ordering::Relaxed) as f64 * 1e-6)
                .sum();
            on_progress(done, (done as f64 + inflight) / total);
        }
        // Runs left out of order (a run before them never ran: Ctrl-C).
        for (_, r) in std::mem::take(&mut pending) {
            if failure.is_none()
                && let Err(e) = on_record(r)
            {
                failure = Some(e);
            }
        }
    });
    match failure {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
