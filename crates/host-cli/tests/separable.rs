//! The separable manipulator through the command line against the standalone board: engage
//! catheter A, release, the bench attaches B, A's calibration refused on B by id (unless
//! overridden), engage B; released once more the bench leaves none attached and engaging
//! faults cleanly.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::{text, zeroslack};

use firmware_sim::plant::{FrontConfig, PlantConfig};
use firmware_sim::server::{self, ServerConfig};
use host_cli::calibration_file::{FitReport, to_toml_for};
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::BoardState;

/// The tests of this file share the machine's cores with their real-time boards: one at a
/// time, so neither board falls behind its clock.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn release_swap_engage_and_the_calibration_of_another_catheter_is_refused() {
    let _one = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let mut a = PlantConfig::default();
    a.front.id = Some(1);
    let mut b = a.clone();
    b.front.id = Some(2);
    b.motors.contact_gap_mm = [13.6, 12.9, 14.2, 13.4];
    b.tendons.slack_mm = [0.55, 0.45, 0.65, 0.5];
    b.catheter.kb_nm2 = [2.3e-4, 2.2e-4];
    let config = ServerConfig {
        plant: a,
        speed: 20.0,
        catheters: vec![Some(FrontConfig::of(&b)), None],
        ..ServerConfig::default()
    };
    let handle = server::spawn_tcp(config, "127.0.0.1:0", "127.0.0.1:0").unwrap();
    let addr = handle.addr().unwrap().to_string();
    let tracker = handle.tracker_addr().unwrap().to_string();
    let board = ["--connect", addr.as_str(), "--tracker", tracker.as_str()];
    let run = |cmd: &str, extra: &[&str]| {
        // The board serves one host at a time: let it see the last one leave.
        std::thread::sleep(std::time::Duration::from_millis(300));
        let mut args = vec![cmd];
        args.extend_from_slice(&board);
        args.extend_from_slice(extra);
        zeroslack(&args)
    };

    let o = run("engage", &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        text(&o).contains("ready; catheter: attached, id 1"),
        "{}",
        text(&o)
    );
    let o = run("status", &[]);
    assert!(
        text(&o).contains("catheter: attached, id 1"),
        "{}",
        text(&o)
    );

    let o = run("release", &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("released (was ready)"), "{}", text(&o));
    assert_eq!(handle.snapshot().state, BoardState::Released);
    let o = run("status", &["--json", "-"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["state"], "released");
    assert_eq!(v["catheter_attached"], true);
    assert_eq!(v["catheter_id"], 2, "the bench attached B");

    // A's calibration on B: refused, both ids named; accepted with the override.
    let dir = std::env::temp_dir().join(format!("zeroslack-separable-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cal_a = dir.join("a.toml");
    let p = CatheterParams::<4>::default();
    std::fs::write(
        &cal_a,
        to_toml_for(&p, &FitReport::default(), "catheter A", Some(1)).unwrap(),
    )
    .unwrap();
    let cal = cal_a.to_str().unwrap();
    let o = run("engage", &["--calibration", cal]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("identified on catheter 1") && t.contains("catheter 2 attached"),
        "{t}"
    );
    assert_eq!(handle.snapshot().state, BoardState::Released, "nothing ran");
    let o = run("engage", &["--calibration", cal, "--ignore-catheter-id"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("id 2"), "{}", text(&o));

    // Released again: the bench leaves none attached; engaging faults within its travel.
    let o = run("release", &[]);
    assert!(o.status.success(), "{}", text(&o));
    let o = run("status", &[]);
    assert!(text(&o).contains("catheter: none attached"), "{}", text(&o));
    let o = run("engage", &[]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("no magnetic contact") && t.contains("none attached"),
        "{t}"
    );
    assert_eq!(handle.snapshot().state, BoardState::Fault);
    let o = run("clear-fault", &[]);
    assert!(o.status.success(), "{}", text(&o));
    let o = run("release", &[]);
    assert!(o.status.success(), "{}", text(&o));
    // The cycle comes back to A.
    let o = run("engage", &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("id 1"), "{}", text(&o));
    handle.stop().unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Calibrates the attached catheter of the board at `board` and runs one AP trial with the
/// calibration it identified; returns the experiment's `--json` document.
fn calibrate_and_run(board: &[&str], dir: &std::path::Path, name: &str) -> serde_json::Value {
    let cal = dir.join(format!("{name}.toml"));
    let json = dir.join(format!("{name}.json"));
    let mut args = vec!["calibrate"];
    args.extend_from_slice(board);
    let cal_log = dir.join(format!("{name}-cal.mcap"));
    args.extend_from_slice(&[
        "--write-calibration",
        cal.to_str().unwrap(),
        "--out",
        cal_log.to_str().unwrap(),
    ]);
    let o = zeroslack(&args);
    assert!(o.status.success(), "{name}: calibrate: {}", text(&o));
    std::thread::sleep(std::time::Duration::from_millis(300));
    let mut args = vec!["experiment"];
    args.extend_from_slice(board);
    let log = dir.join(format!("{name}.mcap"));
    args.extend_from_slice(&[
        "--calibration",
        cal.to_str().unwrap(),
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
        log.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    let o = zeroslack(&args);
    assert!(o.status.success(), "{name}: experiment: {}", text(&o));
    serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap()
}

/// Board speed of the swap test: a calibration and a trial per board, slow enough that a
/// loaded machine keeps the boards on their clocks (the rows depend on it) and the host on
/// its stream: the lead is at most 768 ticks, 0.3 s of wall time at this speed.
const SWAP_SPEED: f64 = 2.5;

/// Catheter B, attached to a board that ran catheter A and released it, engaged and
/// calibrated there, runs as B does on a board that never had another catheter. Drifts are
/// off, so the two boards' rows differ only by what the swap leaves behind (and the
/// tracker's noise).
#[test]
fn a_catheter_attached_after_another_runs_as_on_a_fresh_board() {
    let _one = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let mut a = PlantConfig::default();
    a.front.id = Some(1);
    a.drift.friction_rms = 0.0;
    a.drift.stiffness_rms = 0.0;
    a.drift.friction_wear_per_m = 0.0;
    let mut b = a.clone();
    b.front.id = Some(2);
    b.motors.contact_gap_mm = [13.6, 12.9, 14.2, 13.4];
    b.tendons.slack_mm = [0.55, 0.45, 0.65, 0.5];
    b.catheter.kb_nm2 = [2.3e-4, 2.2e-4];
    let dir = std::env::temp_dir().join(format!("zeroslack-swap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();

    let swapped = server::spawn_tcp(
        ServerConfig {
            plant: a,
            speed: SWAP_SPEED,
            catheters: vec![Some(FrontConfig::of(&b))],
            ..ServerConfig::default()
        },
        "127.0.0.1:0",
        "127.0.0.1:0",
    )
    .unwrap();
    let addr = swapped.addr().unwrap().to_string();
    let tracker = swapped.tracker_addr().unwrap().to_string();
    let board = ["--connect", addr.as_str(), "--tracker", tracker.as_str()];
    for cmd in ["engage", "release"] {
        std::thread::sleep(std::time::Duration::from_millis(300));
        let mut args = vec![cmd];
        args.extend_from_slice(&board);
        let o = zeroslack(&args);
        assert!(o.status.success(), "{cmd}: {}", text(&o));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    let after_swap = calibrate_and_run(&board, &dir, "after-swap");
    assert_eq!(swapped.snapshot().state, BoardState::Holding);
    swapped.stop().unwrap();

    let fresh = server::spawn_tcp(
        ServerConfig {
            plant: b,
            speed: SWAP_SPEED,
            ..ServerConfig::default()
        },
        "127.0.0.1:0",
        "127.0.0.1:0",
    )
    .unwrap();
    let addr = fresh.addr().unwrap().to_string();
    let tracker = fresh.tracker_addr().unwrap().to_string();
    let board = ["--connect", addr.as_str(), "--tracker", tracker.as_str()];
    let on_fresh = calibrate_and_run(&board, &dir, "fresh");
    fresh.stop().unwrap();

    for row in ["no_comp", "comp"] {
        for key in ["position_mae_mm", "angle_mae_deg"] {
            let (x, y) = (
                after_swap[row][key].as_f64().unwrap(),
                on_fresh[row][key].as_f64().unwrap(),
            );
            println!("{row}.{key}: after the swap {x:.3}, fresh board {y:.3}");
            assert!(
                (x - y).abs() <= 0.05 * y,
                "{row}.{key}: after the swap {x}, on a fresh board {y}"
            );
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
