//! Helpers shared by the end-to-end tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::process::Command;
use std::sync::atomic::AtomicBool;

use clap::Parser;
use host_cli::cli::{Cli, Command as Sub};

/// The arguments (after the program's name) of the short experiment the end-to-end tests
/// run: one AP trial of one 4 s cycle with 1 s of ease, logged to `out`, with `extra` flags.
pub fn short_experiment_args(out: &Path, extra: &[&str]) -> Vec<String> {
    let mut argv: Vec<String> = [
        "experiment",
        "--trials",
        "1",
        "--axes",
        "ap",
        "--period-s",
        "4",
        "--cycles",
        "1",
        "--ease-s",
        "1",
        "--no-progress",
        "--out",
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    argv.push(out.to_str().unwrap().to_owned());
    argv.extend(extra.iter().map(|s| (*s).to_owned()));
    argv
}

/// The `--json` table of `zeroslack experiment` with the arguments `args` (as
/// [`short_experiment_args`] gives them), through the CLI's parser and command in this
/// process.
pub fn run_experiment(args: &[String]) -> serde_json::Value {
    let argv = std::iter::once("zeroslack").chain(args.iter().map(String::as_str));
    let Sub::Experiment(args) = Cli::try_parse_from(argv).unwrap().command else {
        panic!("not an experiment");
    };
    host_cli::experiment::run_command(&args, false, &AtomicBool::new(false)).unwrap()
}

/// Reads every message of `files` with the Python `mcap` package and validates it against its
/// channel's JSON schema (crates/host-cli/tests/check_mcap.py), with the interpreter named by
/// `ZEROSLACK_PYTHON`; prints that it skipped when the variable is unset.
pub fn python_check(files: &[&Path]) {
    let Ok(python) = std::env::var("ZEROSLACK_PYTHON") else {
        println!("skipped the Python mcap check: ZEROSLACK_PYTHON is not set");
        return;
    };
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../crates/host-cli/tests/check_mcap.py");
    let out = Command::new(&python)
        .arg(&script)
        .args(files)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
    assert!(out.status.success(), "check_mcap.py failed:\n{text}");
}
