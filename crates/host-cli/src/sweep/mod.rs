//! `zeroslack sweep SWEEP.toml`: the paper's experiment over a grid or a seeded random
//! sample of plant parameters and experiment options, every run on its own in-process board,
//! in parallel on the machine's cores.
//!
//! # The sweep file
//!
//! ```toml
//! plant = "plant.toml"        # base plant file (relative to this file); default: the default plant
//! calibration = "paper"       # paper (or none): the paper's nominal calibration, nothing identified;
//!                             # identify: `zeroslack calibrate` on each run's plant first
//! # calibration_file = "cal.toml"   # or one calibration file for every run
//! seeds = [1, 2, 3]           # every variant runs once per seed; default [1]
//! logs = false                # keep each run's MCAP log (also `--logs`)
//!
//! [experiment]                # options of `zeroslack experiment`, named as its flags
//! trials = 1
//! axes = ["ap"]
//! period_s = 4.0
//!
//! [calibrate]                 # options of `zeroslack calibrate`, with calibration = "identify"
//! iterations = 3
//!
//! [[compensator]]             # the compensators compared; default one, the paper's
//! name = "paper"
//! [[compensator]]
//! name = "wide"
//! comp_width_deg = 30.0       # any option of `zeroslack experiment`
//!
//! [[vary]]                    # a grid: every value
//! key = "plant.sheath.friction_coefficient"     # plant.<key of the plant file>
//! values = [0.03, 0.05, 0.08]
//! [[vary]]
//! key = "experiment.period_s"                  # experiment.<option>
//! uniform = [4.0, 16.0]       # or log_uniform = [lo, hi], normal = [mean, std], integers = [lo, hi]
//!
//! [sample]                    # with a sampled parameter: how many draws, from which seed
//! count = 8
//! seed = 7
//! ```
//!
//! A plant key is the dotted path of a key of the plant file (`--print-default-plant`), with
//! `[i]` for one entry of a list (`plant.tendons.slack_mm[2]`); a number for a per-tendon
//! list sets every entry. The value is set in the plant file's value tree (the base plant
//! written out whole), and the result is read by the plant file's own validator, so a key
//! the plant file gains needs no change here. An experiment key is an option of `zeroslack
//! experiment` with `_` for `-`, read by its own parser.
//!
//! The runs are the product of the grid (the first `[[vary]]` slowest), crossed with the
//! `count` draws of the sampled parameters (the same draws at every grid point), each run
//! once per seed and per compensator. A run's seed sets every integer plant key named `seed`
//! or ending in `_seed` (the plant's noise generators), each to its own value derived from the
//! run's seed and the key (a `[[vary]]` of such a key wins). Each run is recorded with its
//! whole plant file and its experiment options, so `zeroslack experiment --plant P ARGS` runs
//! it again alone, bit for bit.
//!
//! Every grid value is checked alone against the base when the file is read: a key that does
//! not exist, a value of the wrong kind or one the plant validator or the option parser
//! refuses is a bad sweep file (its file, line and key; exit code 2). A run that fails later
//! (a combination the validator refuses, a sampled value out of range, a board that faults) is
//! recorded with its error, and the others go on.
//!
//! # Results
//!
//! In the output directory: `results.jsonl`, one [`RunRecord`] per line (settings, seeds,
//! plant file, status, error, the whole Table 1 as `zeroslack experiment --json` writes it),
//! `results.csv` (one row per run: settings, varied values, Table 1's figures), and with
//! `--logs` each run's `run-NNNNN.mcap`. Records are written in run order as the runs finish;
//! after Ctrl-C the running runs are stopped (the board held and stopped) and recorded as
//! interrupted, and the files keep everything done. `zeroslack report DIR` draws the
//! figures ([`report`]).

pub mod report;
pub mod results;
pub mod run;
pub mod spec;
pub mod tree;

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};

pub use results::{ResultsWriter, is_results};
pub use run::{RunRecord, Status, execute, run_all};
pub use spec::{RunSpec, SpecError, Sweep};

use crate::cli::{SweepArgs, check_output};
use crate::error::CliError;

/// The machine's cores (1 if unknown).
pub fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, usize::from)
}

/// Runs `zeroslack sweep`; returns the lines to print.
pub fn run_command(
    args: &SweepArgs,
    show_progress: bool,
    stop: &AtomicBool,
) -> Result<String, CliError> {
    let sweep = Sweep::load(&args.sweep).map_err(CliError::input)?;
    let dir = args.out.clone().unwrap_or_else(|| {
        let p = crate::cli::default_log_path("sweep");
        p.with_extension("")
    });
    std::fs::create_dir_all(&dir)
        .map_err(|e| CliError::input(format!("--out {}: {e}", dir.display())))?;
    check_output("--out", &dir.join("results.csv"))?;
    let threads = args.threads.map_or_else(default_threads, |t| t as usize);
    let logs = args.logs || sweep.logs;
    let mut runs = sweep.runs.clone();
    for r in &mut runs {
        r.log = logs.then(|| std::path::PathBuf::from(format!("run-{:05}.mcap", r.run)));
    }
    if args.dry_run {
        let mut s = format!("{}: {} runs\n", sweep.file, runs.len());
        for r in &runs {
            s += &format!(
                "run {} variant {} seed {} compensator {} {}\n",
                r.run,
                r.variant,
                r.seed,
                r.compensator,
                serde_json::to_string(&r.params).unwrap_or_default()
            );
        }
        return Ok(s);
    }
    let mut out = ResultsWriter::create(&dir, &sweep.varied)
        .map_err(|e| CliError::input(format!("--out {}: {e}", dir.display())))?;
    let wall = Instant::now();
    let bar = show_progress.then(|| {
        let b = ProgressBar::new(1_000_000);
        b.set_style(
            ProgressStyle::with_template(
                "{spinner} sweep [{bar:32}] {percent:>3}% {msg} ({elapsed}, eta {eta})",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    });
    let n = runs.len();
    let (mut ok, mut failed) = (0usize, 0usize);
    let result = run_all(
        &runs,
        threads,
        Some(&dir),
        stop,
        &mut |done, fraction| {
            if let Some(b) = &bar {
                b.set_position((fraction * 1e6) as u64);
                b.set_message(format!("{done}/{n} runs on {threads} threads"));
            }
        },
        &mut |record| {
            match record.status {
                Status::Ok => ok += 1,
                _ => failed += 1,
            }
            if let (Some(b), Some(e)) = (&bar, &record.error) {
                b.println(format!("run {}: {e}", record.run));
            }
            out.write(&record).map_err(|e| e.to_string())
        },
    );
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    result.map_err(|e| CliError::failure(format!("writing the results: {e}")))?;
    let wall_s = wall.elapsed().as_secs_f64();
    let (csv, jsonl) = &out.paths;
    let mut text = format!(
        "{}: {} of {n} runs done ({ok} ok, {failed} failed) on {threads} threads in {wall_s:.1} s ({:.2} runs/s)\nresults: {} and {}\n",
        sweep.file,
        ok + failed,
        (ok + failed) as f64 / wall_s.max(1e-9),
        csv.display(),
        jsonl.display(),
    );
    if stop.load(std::sync::atomic::Ordering::Relaxed) {
        text += "interrupted: the results so far are kept\n";
        return Err(CliError::failure(text.trim_end()));
    }
    Ok(text)
}

/// `zeroslack report` of a sweep's results: the text, and the figure when `plot` is given.
pub fn report_command(
    path: &std::path::Path,
    plot: Option<&std::path::Path>,
) -> Result<String, CliError> {
    let records = results::read(path).map_err(CliError::input)?;
    let source = path.display().to_string();
    let mut text = report::text(&records, &source);
    if let Some(p) = plot {
        report::figure(p, &records, &source)?;
        text += &format!("\nfigure written to {}\n", p.display());
    }
    Ok(text)
}
