//! `zeroslack report` end to end through the binary: a synthetic experiment log in, Table 1,
//! JSON and Fig. 2 out; bad input ends with exit code 2, one message, and no output file.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use host_cli::log::LogWriter;
use host_cli::log::synthetic::{self, SyntheticRun};

use common::{python_check, tmp_dir};

fn zeroslack(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_zeroslack"))
        .args(args)
        .output()
        .unwrap()
}

/// Two trials without and with compensation, `kill` leaves the last one unfinished.
fn experiment_log(path: &Path, kill: bool) -> PathBuf {
    let mut log = LogWriter::create(path).unwrap();
    let mut t = 0;
    for i in 0..4u32 {
        let run = SyntheticRun {
            duration_s: 8.0,
            period_s: 4.0,
            compensation_deg: if i % 2 == 0 { 0.0 } else { 20.0 },
            trial: i / 2 + 1,
            seed: u64::from(i) + 11,
            ..SyntheticRun::default()
        };
        let (_, end) = synthetic::write_run(&mut log, &run, i, t).unwrap();
        t = end + 1_000_000_000;
    }
    if kill {
        let partial = log.partial_path().to_path_buf();
        std::mem::forget(log);
        partial
    } else {
        log.finish().unwrap().path
    }
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn report_prints_table_and_writes_json_and_plot() {
    let dir = tmp_dir("cli-ok");
    let log = experiment_log(&dir.join("exp.mcap"), false);
    python_check(&[&log], &[]);
    let json = dir.join("table.json");
    let png = dir.join("fig2.png");
    let out = zeroslack(&[
        "report",
        log.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
        "--plot",
        png.to_str().unwrap(),
        "--plot-trial",
        "2",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    println!("{stdout}");
    assert!(
        stdout.contains("Table 1") && stdout.contains("% reduction"),
        "{stdout}"
    );
    assert!(
        stdout.contains("4.80 (1.97)") && stdout.contains("3.26 (2.90)"),
        "{stdout}"
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    for k in [
        "no_comp",
        "comp",
        "reduction_pct",
        "hysteresis_width_deg",
        "simulated_s",
        "wall_s",
    ] {
        assert!(v.get(k).is_some(), "missing {k}");
    }
    let png_bytes = std::fs::read(&png).unwrap();
    assert!(png_bytes.starts_with(b"\x89PNG\r\n\x1a\n"));
    assert!(
        png_bytes.len() > 20_000,
        "a blank figure? {} bytes",
        png_bytes.len()
    );
    assert_eq!(files_in(&dir), ["exp.mcap", "fig2.png", "table.json"]);
    if let Ok(keep) = std::env::var("ZEROSLACK_KEEP_PLOT") {
        std::fs::copy(&png, keep).unwrap();
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_killed_runs_log_still_reports_with_a_warning() {
    let dir = tmp_dir("cli-killed");
    let partial = experiment_log(&dir.join("exp.mcap"), true);
    python_check(&[&partial], &["--partial"]);
    let out = zeroslack(&["report", partial.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("warning:") && stderr.contains("no summary"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_input_exits_2_with_one_message_and_no_output() {
    let dir = tmp_dir("cli-bad");
    let json = dir.join("t.json");
    let missing = dir.join("nope.mcap");
    let out = zeroslack(&[
        "report",
        missing.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("nope.mcap: cannot read"), "{stderr}");
    assert!(files_in(&dir).is_empty());

    // A log with only uncompensated runs: Table 1 cannot be made.
    let path = dir.join("half.mcap");
    let mut log = LogWriter::create(&path).unwrap();
    let run = SyntheticRun {
        compensation_deg: 0.0,
        ..SyntheticRun::default()
    };
    synthetic::write_run(&mut log, &run, 0, 0).unwrap();
    log.finish().unwrap();
    python_check(&[&path], &[]);
    let out = zeroslack(&[
        "report",
        path.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("half.mcap: no runs with compensation"),
        "{stderr}"
    );
    assert_eq!(files_in(&dir), ["half.mcap"]);

    // A usage error.
    let out = zeroslack(&["report", path.to_str().unwrap(), "--plot-axis", "xy"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--plot-axis"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn every_command_has_help_with_an_example() {
    for sub in ["experiment", "stream", "status", "report"] {
        let out = zeroslack(&[sub, "--help"]);
        assert!(out.status.success());
        let help = String::from_utf8_lossy(&out.stdout);
        assert!(help.contains("Examples:"), "{sub}: {help}");
    }
}
