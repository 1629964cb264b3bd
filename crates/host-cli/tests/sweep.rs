//! `zeroslack sweep`: every run of a sweep gives, bit for bit, the Table 1 that
//! `zeroslack experiment` gives for the same plant, options and seeds; a failing run is
//! recorded and the others complete; Ctrl-C keeps what was done; a bad sweep file is refused
//! with its file, line and key.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Parser;
use host_cli::cli::{Cli, Command};
use host_cli::sweep::{self, RunRecord, Status, Sweep};

/// Short runs: one AP trial without and with compensation, two 2 s cycles.
const SHORT: &str = r#"
[experiment]
trials = 1
axes = ["ap"]
period_s = 2.0
cycles = 2.0
ease_s = 0.5
amplitude_deg = 40.0
"#;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("zeroslack-sweep-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run_sweep(text: &str, dir: &Path, threads: usize) -> (Sweep, Vec<RunRecord>) {
    let file = dir.join("sweep.toml");
    std::fs::write(&file, text).unwrap();
    let sweep = Sweep::load(&file).unwrap();
    let mut records = Vec::new();
    let stop = AtomicBool::new(false);
    sweep::run_all(
        &sweep.runs,
        threads,
        None,
        &stop,
        &mut |_, _| {},
        &mut |r| {
            records.push(r);
            Ok(())
        },
    )
    .unwrap();
    (sweep, records)
}

/// `zeroslack experiment --plant P ARGS` for the run `r`, its `--json` document.
fn alone(r: &RunRecord, dir: &Path) -> serde_json::Value {
    let plant = dir.join(format!("plant-{}.toml", r.run));
    std::fs::write(&plant, &r.plant_toml).unwrap();
    let mut argv = vec![
        "zeroslack".to_owned(),
        "experiment".to_owned(),
        format!("--plant={}", plant.display()),
        format!(
            "--out={}",
            dir.join(format!("alone-{}.mcap", r.run)).display()
        ),
        "--no-progress".to_owned(),
    ];
    argv.extend(r.experiment_args.iter().cloned());
    let Command::Experiment(args) = Cli::try_parse_from(argv).unwrap().command else {
        panic!()
    };
    host_cli::experiment::run_command(&args, false, &AtomicBool::new(false)).unwrap()
}

/// The document without what depends on the host's clock, the log or the link (a sweep's
/// record keeps the table).
fn figures(mut v: serde_json::Value) -> serde_json::Value {
    let obj = v.as_object_mut().unwrap();
    for k in [
        "wall_s",
        "log",
        "log_bytes",
        "log_bytes_per_tick",
        "board",
        "board_link",
        "board_late_ticks",
        "board_max_lag_ms",
    ] {
        obj.remove(k);
    }
    v
}

#[test]
fn every_run_of_a_sweep_is_the_experiment_run_alone_bit_for_bit() {
    let dir = tmp("alone");
    let text = format!(
        r#"
seeds = [1, 2]
{SHORT}
[[vary]]
key = "plant.sheath.friction_coefficient"
values = [0.03, 0.06]
[[vary]]
key = "plant.catheter.stiffening_per_rad2"
values = [0.0, 0.08]
"#
    );
    let (sweep, records) = run_sweep(&text, &dir, 2);
    assert_eq!(sweep.runs.len(), 8);
    assert_eq!(records.len(), 8);
    assert_eq!(
        records.iter().map(|r| r.run).collect::<Vec<_>>(),
        (0..8).collect::<Vec<_>>(),
        "records come in run order"
    );
    for r in &records {
        assert_eq!(r.status, Status::Ok, "run {}: {:?}", r.run, r.error);
        let swept = figures(r.table.clone().unwrap());
        assert_eq!(swept, figures(alone(r, &dir)), "run {}", r.run);
        // The two seeds reach both of the plant's noise generators.
        assert!(r.seeds.contains_key("tracker.seed") && r.seeds.contains_key("motors.noise_seed"));
        for (k, s) in &r.seeds {
            let leaf = k.rsplit('.').next().unwrap();
            assert!(r.plant_toml.contains(&format!("{leaf} = {s}")), "{k}");
        }
    }
    // The parameters reach the plant: more sheath friction, a wider loop (same seed and
    // stiffening), and the seeds give different trials.
    let width = |r: &RunRecord| {
        r.table.as_ref().unwrap()["hysteresis_width_deg"]
            .as_f64()
            .unwrap()
    };
    let (lo, hi) = (&records[0], &records[4]);
    assert_eq!(
        lo.params["plant.catheter.stiffening_per_rad2"],
        hi.params["plant.catheter.stiffening_per_rad2"]
    );
    assert_eq!(lo.seed, hi.seed);
    assert!(width(hi) > width(lo), "{} vs {}", width(hi), width(lo));
    assert_ne!(
        records[0].table, records[1].table,
        "seeds 1 and 2 gave the same run"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_failing_run_is_recorded_and_the_others_complete() {
    let dir = tmp("failing");
    let text = format!(
        r#"
{SHORT}
[[vary]]
key = "experiment.amplitude_deg"
values = [30.0, 175.0, 35.0]
"#
    );
    let (_, records) = run_sweep(&text, &dir, 2);
    let status: Vec<Status> = records.iter().map(|r| r.status).collect();
    assert_eq!(status, [Status::Ok, Status::Failed, Status::Ok]);
    let e = records[1].error.as_deref().unwrap();
    assert!(e.contains("past the catheter's bending envelope"), "{e}");
    assert!(records[1].table.is_none());
    assert!(records[2].table.is_some());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_stop_keeps_the_runs_done_and_starts_no_more() {
    let dir = tmp("stop");
    let text = format!(
        r#"
seeds = [1, 2, 3]
{SHORT}
"#
    );
    let file = dir.join("sweep.toml");
    std::fs::write(&file, text).unwrap();
    let sweep = Sweep::load(&file).unwrap();
    let stop = AtomicBool::new(false);
    let mut out = sweep::ResultsWriter::create(&dir, &sweep.varied).unwrap();
    sweep::run_all(&sweep.runs, 1, None, &stop, &mut |_, _| {}, &mut |r| {
        stop.store(true, Ordering::Relaxed);
        out.write(&r).map_err(|e| e.to_string())
    })
    .unwrap();
    // The first run is done; the worker may have started the second before the stop, which
    // then stopped it; the third never started.
    let kept = sweep::results::read(&dir).unwrap();
    assert!(kept.len() <= 2, "{kept:?}");
    assert_eq!(kept[0].status, Status::Ok);
    if let Some(second) = kept.get(1) {
        assert_eq!(second.status, Status::Interrupted, "{second:?}");
        assert!(second.table.is_none());
    }
    let csv = std::fs::read_to_string(dir.join("results.csv")).unwrap();
    assert_eq!(csv.lines().count(), kept.len() + 1, "{csv}");
    assert!(
        csv.starts_with("run,variant,seed,compensator,status,error,"),
        "{csv}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

fn load_error(text: &str) -> String {
    let dir = tmp("bad");
    let file = dir.join("bad.toml");
    std::fs::write(&file, text).unwrap();
    let e = Sweep::load(&file).unwrap_err().to_string();
    assert!(e.starts_with(&format!("{}:", file.display())), "{e}");
    // The command line refuses it as bad input (exit code 2) before anything runs.
    let Command::Sweep(args) = Cli::try_parse_from([
        "zeroslack".to_owned(),
        "sweep".to_owned(),
        file.display().to_string(),
        format!("--out={}", dir.join("out").display()),
    ])
    .unwrap()
    .command
    else {
        panic!()
    };
    let ce = sweep::run_command(&args, false, &AtomicBool::new(false)).unwrap_err();
    assert_eq!(ce.code, 2);
    assert!(
        !dir.join("out").exists(),
        "a refused sweep wrote its output directory"
    );
    std::fs::remove_dir_all(&dir).unwrap();
    e.strip_prefix(&format!("{}:", file.display()))
        .unwrap()
        .to_owned()
}

#[test]
fn a_bad_sweep_file_is_refused_with_its_line_and_key() {
    let cases = [
        (
            "[[vary]]\nkey = \"plant.sheath.friction\"\nvalues = [0.1]\n",
            "2: plant.sheath.friction: 'sheath.friction': no key 'friction' here",
        ),
        (
            "[[vary]]\nkey = \"plant.tendons.slack_mm[4]\"\nvalues = [0.1]\n",
            "2: plant.tendons.slack_mm[4]: 'tendons.slack_mm[4]': index 4 is past the end",
        ),
        (
            "\n[[vary]]\nkey = \"plant.sheath.friction_coefficient\"\nvalues = [0.05,\n  -1.0]\n",
            "5: plant.sheath.friction_coefficient: ",
        ),
        (
            "[[vary]]\nkey = \"experiment.period\"\nvalues = [4.0]\n",
            "2: experiment.period: ",
        ),
        (
            "[experiment]\nout = \"x.mcap\"\n",
            "2: experiment.out: set by the sweep itself",
        ),
        (
            "[[vary]]\nkey = \"period_s\"\nvalues = [4.0]\n",
            "2: period_s: a varied key starts with plant. or experiment.",
        ),
        (
            "[[vary]]\nkey = \"plant.catheter.length_mm\"\nuniform = [50.0, 70.0]\n",
            "sample: a sampled parameter needs [sample] count and seed",
        ),
        ("speed = 3\n", "1: "),
        (
            "calibration = \"fitted\"\n",
            "1: calibration: 'fitted': expected paper, none or identify",
        ),
    ];
    for (text, expect) in cases {
        let e = load_error(text);
        assert!(e.starts_with(expect) || e.contains(expect), "{text:?}: {e}");
    }
    // toml's own message for an unknown key names it.
    assert!(load_error("speed = 3\n").contains("speed"));
}

#[test]
fn a_random_sample_is_seeded_and_crossed_with_the_grid() {
    let dir = tmp("sample");
    let text = r#"
seeds = [4]
[[vary]]
key = "plant.sheath.coulomb_n"
values = [0.1, 0.2]
[[vary]]
key = "plant.catheter.length_mm"
uniform = [55.0, 65.0]
[[vary]]
key = "plant.tendons.slack_mm[1]"
normal = [0.3, 0.05]
[sample]
count = 3
seed = 11
"#;
    let file = dir.join("s.toml");
    std::fs::write(&file, text).unwrap();
    let a = Sweep::load(&file).unwrap();
    let b = Sweep::load(&file).unwrap();
    assert_eq!(a, b, "the same file gives the same runs");
    assert_eq!(a.runs.len(), 6);
    let length = |i: usize| {
        a.runs[i].params["plant.catheter.length_mm"]
            .as_f64()
            .unwrap()
    };
    for i in 0..3 {
        assert!((55.0..=65.0).contains(&length(i)));
        // The same draws at each grid point.
        assert_eq!(length(i), length(i + 3));
    }
    assert_ne!(length(0), length(1));
    let plant = a.runs[4].plant().unwrap();
    assert_eq!(plant.catheter.length_mm, length(4));
    assert_eq!(
        plant.sheath.coulomb_n, [0.2; 4],
        "a number sets every entry of a list"
    );
    assert_eq!(
        plant.tendons.slack_mm[1],
        a.runs[4].params["plant.tendons.slack_mm[1]"]
            .as_f64()
            .unwrap()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_command_line_writes_the_results_and_the_report_draws_them() {
    let dir = tmp("binary");
    let file = dir.join("sweep.toml");
    std::fs::write(
        &file,
        format!(
            r#"
seeds = [1, 2]
{SHORT}
[[compensator]]
name = "paper"
[[compensator]]
name = "half"
comp_width_deg = 10.0
[[vary]]
key = "plant.sheath.friction_coefficient"
values = [0.03, 0.06]
"#
        ),
    )
    .unwrap();
    let out = dir.join("out");
    let run = |args: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_zeroslack"))
            .args(args)
            .output()
            .unwrap()
    };
    let o = run(&[
        "sweep",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--threads",
        "2",
        "--logs",
        "--no-progress",
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        text.contains("8 of 8 runs done (8 ok, 0 failed) on 2 threads"),
        "{text}"
    );
    let records = sweep::results::read(&out).unwrap();
    assert_eq!(records.len(), 8);
    for r in &records {
        // Each kept log is a finished MCAP file that `zeroslack report` reads whole.
        let log = r.log.as_ref().unwrap();
        assert!(log.is_file(), "{}", log.display());
    }
    let log = records[3].log.as_ref().unwrap();
    let report = host_cli::report::compute(log).unwrap();
    let table = records[3].table.as_ref().unwrap();
    assert!(
        (report.table.comp.angle_mae_deg - table["comp"]["angle_mae_deg"].as_f64().unwrap()).abs()
            < 1e-3
    );
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    assert!(
        csv.lines()
            .next()
            .unwrap()
            .contains(",plant.sheath.friction_coefficient,status,")
    );
    assert_eq!(csv.lines().count(), 9);

    let png = dir.join("sweep.png");
    let o = run(&[
        "report",
        out.to_str().unwrap(),
        "--plot",
        png.to_str().unwrap(),
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        text.contains("8 runs (8 ok, 0 failed, 0 interrupted)"),
        "{text}"
    );
    assert!(
        text.contains("angle MAE [deg] against plant.sheath.friction_coefficient"),
        "{text}"
    );
    for series in ["no comp.", "paper", "half"] {
        assert!(text.contains(&format!("  {series}")), "{series}: {text}");
    }
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.starts_with(b"\x89PNG"), "not a PNG");

    // A bad sweep file: one message naming the file and line, exit code 2.
    std::fs::write(&file, "[[vary]]\nkey = \"plant.nope\"\nvalues = [1]\n").unwrap();
    let o = run(&[
        "sweep",
        file.to_str().unwrap(),
        "--out",
        dir.join("bad").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains(&format!("{}:2: plant.nope:", file.display())),
        "{e}"
    );
    assert!(!dir.join("bad").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn identify_calibrates_each_run_as_zeroslack_calibrate_would() {
    let dir = tmp("identify");
    let text = format!(
        r#"
calibration = "identify"
{SHORT}
[calibrate]
iterations = 1
period_s = 2.0
cycles = 1.0
ease_s = 0.5
[[vary]]
key = "plant.catheter.length_mm"
values = [58.0]
"#
    );
    let (_, records) = run_sweep(&text, &dir, 1);
    let r = &records[0];
    assert_eq!(r.status, Status::Ok, "{:?}", r.error);
    assert_eq!(r.calibration, "identify");
    let identified = r.identified_calibration.as_deref().unwrap();
    let swept = host_cli::calibration_file::parse("sweep", identified).unwrap();
    // `zeroslack calibrate` on the same plant with the same options.
    let plant = dir.join("plant.toml");
    std::fs::write(&plant, &r.plant_toml).unwrap();
    let cal = dir.join("cal.toml");
    let argv = [
        "zeroslack".to_owned(),
        "calibrate".to_owned(),
        format!("--plant={}", plant.display()),
        format!("--write-calibration={}", cal.display()),
        format!("--out={}", dir.join("cal.mcap").display()),
        "--iterations=1".to_owned(),
        "--period-s=2".to_owned(),
        "--cycles=1".to_owned(),
        "--ease-s=0.5".to_owned(),
    ];
    let Command::Calibrate(args) = Cli::try_parse_from(argv).unwrap().command else {
        panic!()
    };
    host_cli::calibrate::run_report(&args, &AtomicBool::new(false), &mut |_| {}).unwrap();
    let alone = host_cli::calibration_file::load(&cal).unwrap();
    assert_eq!(swept, alone);
    std::fs::remove_dir_all(&dir).unwrap();
}
