//! `zeroslack calibrate` on the in-process simulator: the loop converges from the paper's
//! defaults, the file it writes loads and does not make the experiment worse, a rotated
//! tendon layout is found, Ctrl-C writes nothing, and a bad output path stops it before any
//! motion.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

mod common;

use std::path::Path;
use std::process::Command;
use std::sync::atomic::AtomicBool;

use clap::Parser;
use firmware_sim::plant::PlantConfig;
use host_cli::calibrate::{self, CalibrateReport};
use host_cli::cli::{Cli, Command as Sub};
use host_cli::log::read::Log;

use common::tmp_dir;

/// Shorter runs than the defaults, to keep the tests quick.
const SHORT: [&str; 4] = ["--period-s", "4", "--ease-s", "1"];

fn calibrate_with(args: &[&str], stop: bool) -> Result<CalibrateReport, host_cli::error::CliError> {
    let cli = Cli::try_parse_from(
        ["zeroslack", "calibrate"]
            .iter()
            .chain(SHORT.iter())
            .chain(args.iter()),
    )
    .unwrap();
    let Sub::Calibrate(a) = cli.command else {
        panic!()
    };
    let mut lines = Vec::new();
    let r = calibrate::run_report(&a, &AtomicBool::new(stop), &mut |l| {
        lines.push(l.to_owned())
    });
    for l in &lines {
        eprintln!("{l}");
    }
    if let Ok(r) = &r {
        assert_eq!(lines.len(), r.outcome.iterations.len());
    }
    r
}

/// Angle MAE (deg) without compensation of a short one-trial experiment.
fn experiment_mae(dir: &Path, calibration: Option<&Path>, name: &str) -> f64 {
    let out = dir.join(format!("{name}.mcap"));
    let mut args: Vec<String> = [
        "zeroslack",
        "experiment",
        "--trials",
        "1",
        "--cycles",
        "1",
        "--amplitude-deg",
        "45",
        "--no-progress",
        "--out",
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    args.push(out.display().to_string());
    args.extend(SHORT.iter().map(|s| (*s).to_owned()));
    if let Some(c) = calibration {
        args.push("--calibration".to_owned());
        args.push(c.display().to_string());
    }
    let Sub::Experiment(a) = Cli::try_parse_from(args).unwrap().command else {
        panic!()
    };
    let json = host_cli::experiment::run_command(&a, false, &AtomicBool::new(false)).unwrap();
    json["no_comp"]["angle_mae_deg"].as_f64().unwrap()
}

#[test]
fn calibration_from_the_defaults_converges_and_does_not_worsen_the_experiment() {
    let dir = tmp_dir("calibrate");
    let cal = dir.join("cal.toml");
    let log = dir.join("cal.mcap");
    let r = calibrate_with(
        &[
            "--write-calibration",
            cal.to_str().unwrap(),
            "--out",
            log.to_str().unwrap(),
        ],
        false,
    )
    .unwrap();
    let its = &r.outcome.iterations;
    assert!(r.outcome.converged, "{}", r.text);
    assert!(its.len() <= 5, "{} iterations", its.len());
    let last = its.last().unwrap();
    for fit in [last.ap, last.rl] {
        assert!((fit.gain - 1.0).abs() < 0.03, "{fit:?}");
        assert!(fit.coupling.abs() < 0.05, "{fit:?}");
    }
    // The first iteration starts from the defaults, which under-bend this plant.
    assert!(
        its[0].ap.gain < 0.99 && its[0].rl.gain < 0.99,
        "{:?}",
        its[0]
    );
    // The file holds the identified parameters.
    let loaded = host_cli::calibration_file::load(&cal).unwrap();
    assert_eq!(loaded.kb, r.outcome.params.kb);
    assert_eq!(loaded.dx, r.outcome.params.dx);
    assert!(
        loaded.kb[0] > 2e-4 && loaded.kb[1] > 2e-4,
        "{:?}",
        loaded.kb
    );
    // Two runs per iteration in the log, each with a start and an end marker.
    let l = Log::read(&log).unwrap();
    assert!(!l.truncated);
    assert_eq!(l.runs.len(), 4 * its.len());
    assert!(l.runs.iter().all(|(_, m)| !m.compensated));
    let before = experiment_mae(&dir, None, "before");
    let after = experiment_mae(&dir, Some(&cal), "after");
    eprintln!(
        "experiment angle MAE without compensation: defaults {before:.3} deg, calibrated {after:.3} deg"
    );
    assert!(
        after <= before,
        "calibrated {after} deg > defaults {before} deg"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_rotated_tendon_layout_is_identified() {
    let dir = tmp_dir("calibrate-rot");
    let mut plant = PlantConfig::default();
    let angle = 4f64.to_radians();
    let (s, c) = angle.sin_cos();
    let (x, y) = (plant.catheter.offset_x_mm, plant.catheter.offset_y_mm);
    for i in 0..4 {
        plant.catheter.offset_x_mm[i] = c * x[i] - s * y[i];
        plant.catheter.offset_y_mm[i] = s * x[i] + c * y[i];
    }
    let plant_file = dir.join("plant.toml");
    std::fs::write(&plant_file, plant.to_toml().unwrap()).unwrap();
    let cal = dir.join("cal.toml");
    let r = calibrate_with(
        &[
            "--plant",
            plant_file.to_str().unwrap(),
            "--write-calibration",
            cal.to_str().unwrap(),
            "--out",
            dir.join("cal.mcap").to_str().unwrap(),
        ],
        false,
    )
    .unwrap();
    let its = &r.outcome.iterations;
    let first = its.first().unwrap();
    let last = its.last().unwrap();
    // The rotation shows as opposite couplings; the identified rotation removes most of it.
    assert!(
        first.ap.coupling > 0.05 && first.rl.coupling < -0.03,
        "{first:?}"
    );
    let found = last.next_rotation.to_degrees();
    assert!((found - 4.0).abs() < 1.5, "rotation {found} deg");
    let antisym = |i: &calibrate::Iteration| (i.ap.coupling - i.rl.coupling).abs();
    assert!(antisym(last) < 0.3 * antisym(first), "{first:?}\n{last:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ctrl_c_stops_the_board_finishes_the_log_and_writes_nothing() {
    let dir = tmp_dir("calibrate-stop");
    let cal = dir.join("cal.toml");
    let log = dir.join("cal.mcap");
    let e = calibrate_with(
        &[
            "--write-calibration",
            cal.to_str().unwrap(),
            "--out",
            log.to_str().unwrap(),
        ],
        true,
    )
    .unwrap_err();
    assert_eq!(e.code, 1);
    assert!(e.message.contains("interrupted"), "{}", e.message);
    assert!(!cal.exists());
    let l = Log::read(&log).unwrap();
    assert!(!l.truncated);
    assert!(
        l.states.iter().any(|(_, s)| s.state == "stopped"),
        "the board was not stopped"
    );
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["cal.mcap".to_owned()]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unwritable_calibration_path_exits_2_before_any_motion() {
    let dir = tmp_dir("calibrate-bad");
    let log = dir.join("never.mcap");
    for bad in [
        dir.join("no-such-dir").join("cal.toml"),
        Path::new("/proc/zeroslack-cal.toml").to_path_buf(),
        dir.clone(),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_zeroslack"))
            .args(["calibrate", "--write-calibration"])
            .arg(&bad)
            .arg("--out")
            .arg(&log)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{}: {stderr}", bad.display());
        assert!(stderr.contains("--write-calibration"), "{stderr}");
        assert!(out.stdout.is_empty());
        assert!(!log.exists(), "a log was written for {}", bad.display());
    }
    // The flag is required.
    let out = Command::new(env!("CARGO_BIN_EXE_zeroslack"))
        .arg("calibrate")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--write-calibration"));
    let _ = std::fs::remove_dir_all(&dir);
}
