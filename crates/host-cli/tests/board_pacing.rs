//! A standalone board that falls behind its clock says so: its status counts the ticks that
//! ran more than the bound late (and the worst lag), `zeroslack status` shows them, and the
//! host warns at the end of a run during which the board fell behind (a line on stderr and
//! the count in `--json`). A board at real time reports none. A host that paused without
//! reading the board catches up with its clock before it streams, and calibration refuses a
//! run whose points reached the board too late.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::{board_at, status_json, text, zeroslack};

use std::time::Duration;

use firmware_sim::pacing::LATE_BOUND;

/// The tests of this file measure real-time boards: one at a time.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A speed no machine keeps up with: 10^5 simulated seconds per wall second is 10^8 ticks
/// per second, a few ns per tick of firmware and plant.
const IMPOSSIBLE_SPEED: f64 = 100_000.0;

#[test]
fn a_board_too_slow_for_its_speed_reports_its_lag_and_the_host_warns() {
    let _one = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let handle = board_at(IMPOSSIBLE_SPEED);
    let addr = handle.addr().unwrap().to_string();
    let tracker = handle.tracker_addr().unwrap().to_string();
    std::thread::sleep(Duration::from_millis(500));
    let v = status_json(&addr);
    let ticks = v["tick"].as_u64().unwrap();
    let late = v["late_ticks"].as_u64().unwrap();
    let worst_ms = v["max_lag_ms"].as_f64().unwrap();
    eprintln!(
        "at {IMPOSSIBLE_SPEED}x, 0.5 s in: {late} of {ticks} ticks late, worst {worst_ms} ms"
    );
    // Half a second in, the board's schedule is 5e7 ticks ahead of what it can have run;
    // all but the first few ms of ticks are late.
    assert!(late > ticks / 2, "{late} late of {ticks}");
    assert!(
        worst_ms > LATE_BOUND.as_secs_f64() * 1e3,
        "worst lag {worst_ms} ms"
    );
    // The board serves one host at a time: give it a moment to see the last one go.
    std::thread::sleep(Duration::from_millis(300));
    let o = zeroslack(&["status", "--connect", &addr]);
    assert!(
        text(&o).contains("pacing: BEHIND its clock"),
        "{}",
        text(&o)
    );

    // A run on it: the host says the board fell behind, on stderr and in --json.
    std::thread::sleep(Duration::from_millis(300));
    let dir = common::tmp_dir("board_pacing");
    let json = dir.join("run.json");
    let log = dir.join("run.mcap");
    let o = zeroslack(&[
        "experiment",
        "--connect",
        &addr,
        "--tracker",
        &tracker,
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
        "--out",
        log.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    // The warning comes whether the run completed or not: a board this far behind its clock
    // may drop so many late points that the run fails, and the lag is then why.
    assert!(
        stderr.contains("warning: tcp ") && stderr.contains("fell behind its clock"),
        "{stderr}"
    );
    if !o.status.success() {
        eprintln!("the run failed on the lagging board: {stderr}");
        handle.stop().unwrap();
        return;
    }
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    eprintln!(
        "the run: {} ticks late, worst {} ms; {stderr}",
        v["board_late_ticks"], v["board_max_lag_ms"]
    );
    assert!(v["board_late_ticks"].as_u64().unwrap() > 0, "{v}");
    assert!(v["board_max_lag_ms"].as_f64().unwrap() >= worst_ms, "{v}");
    handle.stop().unwrap();
}

#[test]
fn a_board_at_real_time_reports_no_lag() {
    let _one = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let handle = board_at(1.0);
    let addr = handle.addr().unwrap().to_string();
    std::thread::sleep(Duration::from_millis(1500));
    let v = status_json(&addr);
    let ticks = v["tick"].as_u64().unwrap();
    let late = v["late_ticks"].as_u64().unwrap();
    eprintln!(
        "at 1x, 1.5 s in: {late} of {ticks} ticks late, worst {} ms",
        v["max_lag_ms"]
    );
    // Generous: a loaded machine delays polls past the 10 ms bound (measured: 463 of 1503
    // late with ~10 builds beside it), but a board that keeps real time is on time for most
    // ticks, where one that cannot (above) is late for all but the first few ms.
    assert!(ticks >= 1000, "the board ran {ticks} ticks in 1.5 s");
    assert!(
        late * 2 < ticks,
        "{late} of {ticks} ticks late at real time"
    );
    std::thread::sleep(Duration::from_millis(300));
    let o = zeroslack(&["status", "--connect", &addr]);
    let t = text(&o);
    if late == 0 {
        assert!(t.contains("pacing: on time"), "{t}");
    }
    handle.stop().unwrap();
}

/// A host that computed for a while without reading the board (calibration fits an axis
/// between runs) catches up before a stream picks its first tick from the latest tick heard
/// of: before, that tick is the one from before the pause, so the stream's first points
/// would be due before they could arrive (at 10x a fit's pause cost the next run 191 points,
/// at 20x 1308); after, it is the board's present tick, to what a loaded machine delays.
#[test]
fn after_a_pause_the_host_catches_up_with_the_boards_clock() {
    let _one = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let handle = board_at(1.0);
    let addr = handle.addr().unwrap().to_string();
    let tracker = handle.tracker_addr().unwrap().to_string();
    let transport = host_cli::board::Tcp::connect(&addr, Some(&tracker)).unwrap();
    let mut board = host_cli::board::Board::connect(transport).unwrap();
    for _ in 0..50 {
        board.pump().unwrap();
    }
    let heard = |b: &host_cli::board::Board<_>| b.board_tick().unwrap();
    let present = || u64::from(handle.snapshot().tick);
    let pause = Duration::from_millis(400);
    std::thread::sleep(pause);
    let behind_before = present().saturating_sub(heard(&board));
    board.catch_up().unwrap();
    let behind_after = present().saturating_sub(heard(&board));
    eprintln!(
        "after a {} ms pause the host had heard of a tick {behind_before} behind the board's; after catching up {behind_after}",
        pause.as_millis()
    );
    assert!(behind_before >= 300, "{behind_before} ticks behind before");
    assert!(behind_after <= 100, "{behind_after} ticks behind after");
    drop(board);
    handle.stop().unwrap();
}

/// Calibration fits the command it asked for, point by point: against a board faster than
/// the host can stream, whose points are due before they can reach it, it stops at the first
/// run with the cause, writes no calibration file, and leaves the board holding.
#[test]
fn calibration_refuses_a_run_whose_points_came_too_late() {
    let _one = ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let handle = board_at(IMPOSSIBLE_SPEED);
    let addr = handle.addr().unwrap().to_string();
    let tracker = handle.tracker_addr().unwrap().to_string();
    let dir = common::tmp_dir("calibrate-late");
    let cal = dir.join("cal.toml");
    let log = dir.join("cal.mcap");
    let o = zeroslack(&[
        "calibrate",
        "--connect",
        &addr,
        "--tracker",
        &tracker,
        "--write-calibration",
        cal.to_str().unwrap(),
        "--out",
        log.to_str().unwrap(),
    ]);
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(
        t.contains("calibration run 0") && t.contains("fell behind"),
        "{t}"
    );
    assert!(!cal.exists(), "a calibration file was written: {t}");
    let v = status_json(&addr);
    assert!(
        v["state"] == "holding" && v["fault"].is_null(),
        "the board after the refused run: {v}"
    );
    handle.stop().unwrap();
}
