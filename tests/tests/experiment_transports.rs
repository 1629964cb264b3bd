//! The experiment against the standalone board over TCP and over a pseudo-terminal, and
//! in process: the same table within noise. Every log is read back by the Python `mcap`
//! package when `ZEROSLACK_PYTHON` names an interpreter that has it (the test script does).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::path::{Path, PathBuf};

use firmware_sim::server::{self, BoardPort, Pty, Server, ServerConfig};
use firmware_sim::tracker_server::TrackerPort;

mod common;
use common::python_check;

/// Simulated seconds per wall second of the standalone board.
const SPEED: f64 = 5.0;

/// `name` in the test's temporary directory, which the test removes when it passes.
fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("zeroslack-e2e-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// A short experiment (one AP trial, one 4 s cycle) with the given board flags.
fn experiment(board: &[&str], out: &Path) -> serde_json::Value {
    common::run_experiment(&common::short_experiment_args(out, board))
}

fn mae(v: &serde_json::Value, row: &str, key: &str) -> f64 {
    v[row][key].as_f64().unwrap()
}

fn close(a: &serde_json::Value, b: &serde_json::Value, what: &str) {
    for row in ["no_comp", "comp"] {
        for key in ["position_mae_mm", "angle_mae_deg"] {
            let (x, y) = (mae(a, row, key), mae(b, row, key));
            assert!(
                (x - y).abs() <= 0.12 * x.max(y) + 0.1,
                "{what}: {row}.{key} {x} vs {y}"
            );
        }
    }
    for key in ["position", "angle"] {
        let (x, y) = (
            a["reduction_pct"][key].as_f64().unwrap(),
            b["reduction_pct"][key].as_f64().unwrap(),
        );
        assert!((x - y).abs() <= 8.0, "{what}: reduction {key} {x} vs {y}");
    }
}

fn config() -> ServerConfig {
    ServerConfig {
        speed: SPEED,
        ..ServerConfig::default()
    }
}

#[test]
fn same_table_in_process_over_tcp_and_over_a_pty() {
    let local_log = tmp("inprocess.mcap");
    let local = experiment(&[], &local_log);

    let tcp = server::spawn_tcp(config(), "127.0.0.1:0", "127.0.0.1:0").unwrap();
    let addr = tcp.addr().unwrap().to_string();
    let tracker = tcp.tracker_addr().unwrap().to_string();
    let tcp_log = tmp("tcp.mcap");
    let over_tcp = experiment(&["--connect", &addr, "--tracker", &tracker], &tcp_log);
    drop(tcp);

    let board = BoardPort::Pty(Pty::open().unwrap());
    let tracker = TrackerPort::pty().unwrap();
    let pty = server::spawn(Server::new(config(), board, tracker).unwrap()).unwrap();
    let board_path = pty.pty_path().unwrap().to_str().unwrap().to_owned();
    let tracker_path = pty.tracker_pty_path().unwrap().to_str().unwrap().to_owned();
    let pty_log = tmp("pty.mcap");
    let over_pty = experiment(
        &["--serial", &board_path, "--tracker", &tracker_path],
        &pty_log,
    );
    drop(pty);

    for (name, v) in [
        ("in process", &local),
        ("tcp", &over_tcp),
        ("pty", &over_pty),
    ] {
        println!(
            "{name}: no comp {:.2} mm {:.2} deg, comp {:.2} mm {:.2} deg, reduction {:.1}% / {:.1}%",
            mae(v, "no_comp", "position_mae_mm"),
            mae(v, "no_comp", "angle_mae_deg"),
            mae(v, "comp", "position_mae_mm"),
            mae(v, "comp", "angle_mae_deg"),
            v["reduction_pct"]["position"].as_f64().unwrap(),
            v["reduction_pct"]["angle"].as_f64().unwrap()
        );
        assert!(
            v["reduction_pct"]["angle"].as_f64().unwrap() >= 30.0,
            "{name}"
        );
        assert!(
            v["reduction_pct"]["position"].as_f64().unwrap() >= 20.0,
            "{name}"
        );
    }
    close(&local, &over_tcp, "in process vs tcp");
    close(&local, &over_pty, "in process vs pty");
    python_check(&[&local_log, &tcp_log, &pty_log]);
    let _ = std::fs::remove_dir_all(local_log.parent().unwrap());
}
