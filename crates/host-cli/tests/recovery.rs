//! The ways back: a latched fault cleared only once its cause is gone, a stop that straightens
//! and releases, a new host that finds the board engaging, pretensioning or holding a bend and
//! carries on, a second host told why it is refused, a board off loopback that wants its
//! token, a killed real-time run's log recovered, Ctrl-C's exit code.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::{text, zeroslack};

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use firmware_sim::server::{ServerConfig, ServerHandle};
use firmware_sim::sim::{SensorFaults, Simulator};
use host_cli::board::{Board, InProcess, Tcp, recover};
use host_cli::control;
use host_cli::experiment::prepare;
use host_cli::log::Log;
use zeroslack_core::protocol::{BoardState, DriveMode, FaultKind, HostMsg};

fn board(speed: f64, token: Option<&str>) -> ServerHandle {
    common::board_with(ServerConfig {
        speed,
        token: token.map(str::to_owned),
        ..ServerConfig::default()
    })
}

fn csv(dir: &Path, name: &str, rows: &[(f64, f64)]) -> PathBuf {
    let mut t = String::from("t_s,ap_deg,rl_deg\n");
    for (s, a) in rows {
        t.push_str(&format!("{s},{a},0\n"));
    }
    let p = dir.join(name);
    std::fs::write(&p, t).unwrap();
    p
}

#[test]
fn a_fault_is_cleared_only_once_its_cause_is_gone() {
    let cal = zeroslack_core::params::CatheterParams::<4>::default();
    let sim = Simulator::with_defaults().unwrap();
    let mut b = Board::connect(InProcess::new(sim)).unwrap();
    prepare(&mut b, &cal, DriveMode::ZeroSlack).unwrap();
    // A force sensor that reads 5 N low on tendon 1 (15 N of tension, beyond the sheath's
    // friction range): at rest it reads below what the motor travel allows.
    let mut faults = SensorFaults::default();
    faults.force_offset_n[0] = -5.0;
    b.transport_mut().sim_mut().set_sensor_faults(faults);
    b.wait_for(BoardState::Fault, 5_000).unwrap();
    let e = recover::settle(&mut b).unwrap_err().to_string();
    assert!(
        e.contains("tension implausible on tendon 1") && e.contains("clear-fault"),
        "{e}"
    );
    // Refused while the cause is there, with the cause.
    let e = control::clear_fault_on(&mut b).unwrap_err();
    assert_eq!(e.code, 1);
    assert!(
        e.message
            .contains("still present: tension implausible on tendon 1"),
        "{}",
        e.message
    );
    assert_eq!(
        b.status().unwrap().fault,
        Some(FaultKind::TensionImplausible { motor: 0 })
    );
    // Gone: cleared, and the next run prepares as usual.
    b.transport_mut()
        .sim_mut()
        .set_sensor_faults(SensorFaults::default());
    for _ in 0..50 {
        b.pump().unwrap();
    }
    let ok = control::clear_fault_on(&mut b).unwrap();
    assert!(ok.contains("cleared the fault"), "{ok}");
    prepare(&mut b, &cal, DriveMode::ZeroSlack).unwrap();
    assert!(matches!(
        b.state(),
        Some(BoardState::Ready | BoardState::Holding)
    ));
    // Stop straightens and releases to tmin.
    let stopped = control::stop_on(&mut b).unwrap();
    assert!(stopped.contains("stopped"), "{stopped}");
    // Stopped and released: every tendon near tmin once the sheath has settled (the
    // tension floor restores a spool side the stop ramp left relaxed).
    for _ in 0..600 {
        b.pump().unwrap();
    }
    let s = b.status().unwrap();
    assert_eq!(s.state, BoardState::Stopped);
    for t in &s.tension_n {
        assert!((f64::from(*t) - cal.tmin).abs() < 0.5 * cal.tmin, "{s:?}");
    }
}

#[test]
fn a_new_host_carries_on_from_engaging_pretensioning_or_a_held_bend() {
    let dir = common::tmp_dir("recovery-states");
    let h = board(10.0, None);
    let addr = h.addr().unwrap().to_string();
    let tracker = h.tracker_addr().unwrap().to_string();
    // One host starts engaging and goes away at once.
    {
        let mut b = Board::connect(Tcp::connect(&addr, None).unwrap()).unwrap();
        b.request(HostMsg::Engage).unwrap();
    }
    let start = Instant::now();
    while !matches!(
        h.snapshot().state,
        BoardState::Engaging | BoardState::Pretensioning
    ) {
        assert!(
            start.elapsed() < Duration::from_secs(2),
            "{:?}",
            h.snapshot()
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    // The next waits for it and streams a bend it leaves held.
    let bend = csv(&dir, "bend.csv", &[(0.0, 0.0), (1.0, 40.0)]);
    let out = dir.join("a.mcap");
    let o = zeroslack(&[
        "stream",
        bend.to_str().unwrap(),
        "--connect",
        &addr,
        "--tracker",
        &tracker,
        "--no-progress",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(h.snapshot().state, BoardState::Holding);
    // The next runs from the held bend (the calibration it loads is the one the board has).
    let out = dir.join("b.mcap");
    let o = zeroslack(&[
        "stream",
        bend.to_str().unwrap(),
        "--connect",
        &addr,
        "--tracker",
        &tracker,
        "--no-progress",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    // And `zeroslack stop` brings it back to straight and tmin.
    let o = zeroslack(&["stop", "--connect", &addr, "--tracker", &tracker]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(h.snapshot().state, BoardState::Stopped);
}

#[test]
fn a_trajectory_faster_than_the_boards_rate_limit_is_refused_by_line_before_anything_moves() {
    let dir = common::tmp_dir("rate-limit");
    let h = board(1.0, None);
    let addr = h.addr().unwrap().to_string();
    let tracker = h.tracker_addr().unwrap().to_string();
    // 0 -> 60 deg in 1 ms (line 3).
    let fast = csv(&dir, "fast.csv", &[(0.0, 0.0), (0.001, 60.0)]);
    let before = h.snapshot();
    let o = zeroslack(&[
        "stream",
        fast.to_str().unwrap(),
        "--connect",
        &addr,
        "--tracker",
        &tracker,
        "--no-progress",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("fast.csv:3: bends at 60000.0 deg/s from line 2"),
        "{}",
        text(&o)
    );
    // Nothing moved: the board is where it booted to.
    let after = h.snapshot();
    assert!(
        matches!(after.state, BoardState::Boot | BoardState::Idle),
        "{before:?} -> {after:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_second_host_is_told_why_and_a_token_is_required_off_loopback() {
    let h = board(1.0, None);
    let addr = h.addr().unwrap().to_string();
    let tracker = h.tracker_addr().unwrap().to_string();
    let first = Board::connect(Tcp::connect(&addr, None).unwrap()).unwrap();
    let o = zeroslack(&["status", "--connect", &addr, "--tracker", &tracker]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("another host is connected"),
        "{}",
        text(&o)
    );
    assert_eq!(h.snapshot().hosts_refused, 1);
    drop(first);

    let h = board(1.0, Some("s3cret"));
    let addr = h.addr().unwrap().to_string();
    let tracker = h.tracker_addr().unwrap().to_string();
    let o = zeroslack(&["status", "--connect", &addr, "--tracker", &tracker]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(
        text(&o).contains("requires a pre-shared token"),
        "{}",
        text(&o)
    );
    let wrong = Command::new(env!("CARGO_BIN_EXE_zeroslack"))
        .args(["status", "--connect", &addr, "--tracker", &tracker])
        .env("ZEROSLACK_TOKEN", "guess")
        .output()
        .unwrap();
    assert!(text(&wrong).contains("wrong token"), "{}", text(&wrong));
    let right = Command::new(env!("CARGO_BIN_EXE_zeroslack"))
        .args([
            "status",
            "--connect",
            &addr,
            "--tracker",
            &tracker,
            "--json",
            "-",
        ])
        .env("ZEROSLACK_TOKEN", "s3cret")
        .output()
        .unwrap();
    assert!(right.status.success(), "{}", text(&right));
    assert_eq!(h.snapshot().hosts_unauthorised, 2);
}

#[test]
fn ctrl_c_leaves_a_complete_log_and_exits_130() {
    let dir = common::tmp_dir("recovery-ctrl-c");
    let traj = csv(&dir, "long.csv", &[(0.0, 0.0), (600.0, 20.0)]);
    let out = dir.join("interrupted.mcap");
    let child = Command::new(env!("CARGO_BIN_EXE_zeroslack"))
        .args([
            "stream",
            traj.to_str().unwrap(),
            "--no-progress",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let partial = dir.join("interrupted.mcap.partial");
    let start = Instant::now();
    while std::fs::metadata(&partial).map_or(0, |m| m.len()) < 100_000 {
        assert!(start.elapsed() < Duration::from_secs(60), "no log written");
        std::thread::sleep(Duration::from_millis(5));
    }
    let pid = child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-INT", &pid])
            .status()
            .unwrap()
            .success()
    );
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", text(&o));
    let log = Log::read(&out).unwrap();
    assert!(!log.truncated);
    assert!(!partial.exists());
    common::python_check(&[&out], &[]);
}

#[test]
fn a_killed_real_time_run_loses_at_most_half_a_second_and_is_recovered() {
    let dir = common::tmp_dir("recovery-kill");
    let h = board(1.0, None);
    let addr = h.addr().unwrap().to_string();
    let tracker = h.tracker_addr().unwrap().to_string();
    let traj = csv(&dir, "long.csv", &[(0.0, 0.0), (30.0, 20.0)]);
    let out = dir.join("killed.mcap");
    let mut child = Command::new(env!("CARGO_BIN_EXE_zeroslack"))
        .args([
            "stream",
            traj.to_str().unwrap(),
            "--connect",
            &addr,
            "--tracker",
            &tracker,
            "--no-progress",
            "--out",
            out.to_str().unwrap(),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while h.snapshot().state != BoardState::Tracking {
        assert!(start.elapsed() < Duration::from_secs(60), "never tracked");
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(2_000));
    let killed_at = h.snapshot().tick;
    child.kill().unwrap();
    child.wait().unwrap();
    let partial = dir.join("killed.mcap.partial");
    let log = Log::read(&partial).unwrap();
    assert!(log.truncated);
    let last = log.targets.iter().map(|(t, _)| *t).max().unwrap();
    let lost_s = f64::from(killed_at) / 1000.0 - last as f64 * 1e-9;
    println!("SIGKILL at board tick {killed_at}: the partial log ends {lost_s:.3} s before");
    assert!(lost_s <= 0.5, "lost {lost_s} s");
    let o = zeroslack(&["recover", partial.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let whole = Log::read(&out).unwrap();
    assert!(!whole.truncated);
    assert_eq!(whole.targets.len(), log.targets.len());
    common::python_check(&[&out], &[]);
}
