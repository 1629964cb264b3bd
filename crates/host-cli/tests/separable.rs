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

use std::process::{Command, Output};

use firmware_sim::plant::{FrontConfig, PlantConfig};
use firmware_sim::server::{self, ServerConfig};
use host_cli::calibration_file::{FitReport, to_toml_for};
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::BoardState;

fn zeroslack(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_zeroslack"))
        .args(args)
        .output()
        .unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn release_swap_engage_and_the_calibration_of_another_catheter_is_refused() {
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
