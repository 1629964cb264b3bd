//! The `zeroslack` binary's outputs as a shell user meets them: `-` is standard output, a
//! symlink is written through and stays a symlink, a closed pipe ends quietly, Ctrl-C exits
//! 130 with a finished log, and every log carries the metadata and attachments that let it
//! reproduce its run.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use std::collections::BTreeMap;
use std::os::unix::fs::FileTypeExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{python_check, tmp_dir};

fn zeroslack() -> Command {
    Command::new(env!("CARGO_BIN_EXE_zeroslack"))
}

/// A short in-process experiment: one AP trial of one 2 s cycle.
const SHORT: [&str; 12] = [
    "--trials",
    "1",
    "--axes",
    "ap",
    "--period-s",
    "2",
    "--cycles",
    "1",
    "--ease-s",
    "0.5",
    "--no-progress",
    "--amplitude-deg=30",
];

#[test]
fn status_json_goes_to_standard_output_or_through_a_symlink() {
    let out = zeroslack()
        .args(["status", "--json", "-"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["board"], "in-process simulator");

    let dir = tmp_dir("status-link");
    let target = dir.join("status.json");
    std::fs::write(&target, "old").unwrap();
    let link = dir.join("link.json");
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink(&target, &link).unwrap();
    let out = zeroslack()
        .args(["status", "--json"])
        .arg(&link)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&target).unwrap()).unwrap();
    assert!(v["state"].is_string());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_closed_pipe_ends_quietly() {
    for args in [&["completions", "bash"][..], &["status", "--json", "-"][..]] {
        let mut child = zeroslack()
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // The reader goes away before anything is read: `zeroslack ... | head -c 0`.
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{args:?}: {:?} {err}", out.status);
        assert!(
            !err.contains("panicked") && !err.contains("Broken pipe"),
            "{err}"
        );
    }
}

#[test]
fn ctrl_c_exits_130_after_finishing_the_log() {
    use nix::sys::signal::{Signal, kill};
    use nix::unistd::Pid;
    let dir = tmp_dir("ctrl-c");
    let log = dir.join("cut.mcap");
    let child = zeroslack()
        .args(["experiment", "--no-progress", "--out"])
        .arg(&log)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Until the run has started logging (the partial file exists), then Ctrl-C.
    let partial = dir.join("cut.mcap.partial");
    let t0 = Instant::now();
    while !partial.exists() && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
    kill(Pid::from_raw(child.id() as i32), Signal::SIGINT).unwrap();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted"), "{err}");
    assert!(
        log.exists() && !partial.exists(),
        "the log is finished under its name"
    );
    python_check(&[&log], &[]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The metadata records of `path`, by name.
fn metadata(path: &Path) -> BTreeMap<String, BTreeMap<String, String>> {
    let bytes = std::fs::read(path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    summary
        .metadata_indexes
        .iter()
        .map(|i| {
            let m = mcap::read::metadata(&bytes, i).unwrap();
            (m.name, m.metadata)
        })
        .collect()
}

#[test]
fn every_log_carries_its_command_line_code_calibration_plant_and_clock() {
    let dir = tmp_dir("provenance");
    let cal = dir.join("cal.toml");
    let cal_text = host_cli::calibration_file::to_toml(
        &zeroslack_core::params::CatheterParams::default(),
        "test calibration",
    )
    .unwrap();
    std::fs::write(&cal, &cal_text).unwrap();
    let plant = dir.join("plant.toml");
    std::fs::write(&plant, firmware_sim::plant::config::default_toml()).unwrap();
    let log = dir.join("run.mcap");
    let json = dir.join("table.json");
    let before = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    let out = zeroslack()
        .arg("experiment")
        .args(SHORT)
        .args(["--json", "-", "--out"])
        .arg(&log)
        .arg("--calibration")
        .arg(&cal)
        .arg("--plant")
        .arg(&plant)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    // `--json -`: the JSON alone on standard output, the table on standard error.
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["comp"]["angle_mae_deg"].is_number());
    assert!(err.contains("Table 1") || err.contains("MAE"), "{err}");
    assert!(!json.exists());

    let m = metadata(&log);
    let z = &m["zeroslack"];
    let argv: Vec<String> = serde_json::from_str(&z["command_line"]).unwrap();
    assert_eq!(argv[1], "experiment");
    assert!(argv.iter().any(|a| a == "--plant"));
    assert_eq!(z["version"], env!("CARGO_PKG_VERSION"));
    assert!(!z["git_revision"].is_empty());
    assert_eq!(m["calibration"]["source"], cal.display().to_string());
    // The calibration as used loads back to the same parameters.
    let used = dir.join("used.toml");
    std::fs::write(&used, &m["calibration"]["toml"]).unwrap();
    assert_eq!(
        host_cli::calibration_file::load(&used).unwrap(),
        host_cli::calibration_file::load(&cal).unwrap()
    );
    assert_eq!(m["plant"]["source"], plant.display().to_string());
    let plant_used =
        firmware_sim::plant::PlantConfig::from_toml_str(&m["plant"]["toml"], "metadata").unwrap();
    assert_eq!(plant_used, firmware_sim::plant::PlantConfig::default());
    // Board tick 0 came after the test started and before the run ended.
    let t0: u64 = m["clock"]["tick0_unix_ns"].parse().unwrap();
    let after = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    assert!(
        before <= t0 + 1_000_000_000 && t0 <= after,
        "{before} {t0} {after}"
    );
    assert_eq!(m["clock"]["tick_hz"], "1000");

    // The two files, byte for byte, as attachments.
    let bytes = std::fs::read(&log).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut files = BTreeMap::new();
    for i in &summary.attachment_indexes {
        let a = mcap::read::attachment(&bytes, i).unwrap();
        assert_eq!(a.media_type, "application/toml");
        files.insert(a.name.clone(), a.data.into_owned());
    }
    assert_eq!(files["cal.toml"], cal_text.as_bytes());
    assert_eq!(
        files["plant.toml"],
        firmware_sim::plant::config::default_toml().as_bytes()
    );
    python_check(&[&log], &[]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_log_refuses_a_fifo_and_follows_a_symlink() {
    let dir = tmp_dir("log-special");
    let fifo = dir.join("fifo.mcap");
    nix::unistd::mkfifo(&fifo, nix::sys::stat::Mode::S_IRWXU).unwrap();
    let out = zeroslack()
        .args(["experiment", "--no-progress", "--out"])
        .arg(&fifo)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("not a regular file"), "{err}");
    assert!(
        std::fs::symlink_metadata(&fifo)
            .unwrap()
            .file_type()
            .is_fifo()
    );

    let target = dir.join("real.mcap");
    std::fs::write(&target, b"").unwrap();
    let link = dir.join("link.mcap");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    let out = zeroslack()
        .arg("experiment")
        .args(SHORT)
        .arg("--out")
        .arg(&link)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert!(std::fs::metadata(&target).unwrap().len() > 1000);
    python_check(&[&link], &[]);
    std::fs::remove_dir_all(&dir).unwrap();
}
