//! The link budget of a real board at 1 kHz: the bytes per second each message type needs on
//! the wire (measured by encoding the frames), and the paper's experiment through a proxy that
//! throttles each direction to a 921,600-baud UART (92,160 B/s, 8N1), with telemetry
//! decimated to the angles and the trajectory sent sparse: the same Table 1 as the dense,
//! unthrottled in-process run, within the tracker's noise.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use std::path::Path;
use std::sync::atomic::Ordering;
use std::time::Instant;

use common::proxy::{Impairment, Proxy};
use firmware_sim::server::{self, ServerConfig};
use zeroslack_core::protocol::{
    BoardMsg, BoardState, HostMsg, PerTendon, TRAJ_POINTS_MAX, Telemetry, TrajPoint, encode_frame,
    frame::MAX_FRAME,
};

/// A 921,600-baud UART, 10 bits per byte.
const UART_BYTES_PER_S: f64 = 92_160.0;
/// The link options of the throttled run.
const SPARSE: [&str; 6] = [
    "--telemetry-every",
    "10",
    "--telemetry-fields",
    "angles",
    "--point-every",
    "5",
];

fn frame_len<M: serde::Serialize>(msg: &M) -> usize {
    let mut buf = [0u8; MAX_FRAME];
    encode_frame(0x7fff, msg, &mut buf).unwrap().len()
}

/// A telemetry frame of four motors at a board tick of some minutes, every per-motor field
/// `full` or none.
fn telemetry(full: bool) -> BoardMsg {
    let four = |v: f32| -> PerTendon<f32> {
        if full {
            (0..4).map(|i| v + i as f32 * 1e-4).collect()
        } else {
            PerTendon::new()
        }
    };
    BoardMsg::Telemetry(Telemetry {
        tick: 300_123,
        desired_rad: [0.531_2, -0.001_2],
        commanded_rad: [0.610_9, -0.001_3],
        motor_setpoint_m: four(0.003_1),
        motor_pos_m: four(0.003_2),
        motor_force_n: four(2.31),
        tension_n: four(6.93),
        state: BoardState::Tracking,
    })
}

/// A batch of `points` points of the paper's sinusoid, a point every `every` ticks.
fn batch(every: u32, points: u32) -> HostMsg {
    let points = (0..points)
        .map(|i| {
            let tick = 300_000 + i * every;
            let a =
                60f64.to_radians() * (2.0 * std::f64::consts::PI * f64::from(tick) / 8000.0).sin();
            TrajPoint {
                tick,
                ap_rad: a as f32,
                rl_rad: 0.0,
            }
        })
        .collect();
    HostMsg::Trajectory { points }
}

/// The batch the host sends for a point every `every` ticks: the points of
/// `max(TRAJ_POINTS_MAX, every)` ticks (`Board::stream_every`), and that span (ticks).
fn stream_batch(every: u32) -> (HostMsg, u32) {
    let span = every.max(TRAJ_POINTS_MAX as u32);
    (batch(every, span.div_ceil(every)), span)
}

/// Bytes per second of board time each way at 1 kHz: telemetry every `telemetry_every` ticks
/// (`full` fields or the angles), a trajectory point every `point_every` ticks in the host's
/// batches, each batch acked.
fn budget(telemetry_every: u32, full: bool, point_every: u32) -> (f64, f64) {
    let (frame, span) = stream_batch(point_every);
    let batch_s = f64::from(span) / 1000.0;
    let to_board = frame_len(&frame) as f64 / batch_s;
    let ack = frame_len(&BoardMsg::Ack { seq: 0x7fff }) as f64 / batch_s;
    let to_host = frame_len(&telemetry(full)) as f64 * 1000.0 / f64::from(telemetry_every) + ack;
    (to_board, to_host)
}

#[test]
fn the_link_budget_by_message_type() {
    let full = frame_len(&telemetry(true));
    let angles = frame_len(&telemetry(false));
    let dense = frame_len(&stream_batch(1).0);
    let sparse = frame_len(&stream_batch(5).0);
    println!(
        "frames: telemetry {full} B (every field), {angles} B (angles); trajectory batch of {TRAJ_POINTS_MAX} ticks {dense} B (a point per tick), {sparse} B (a point every 5 ticks); ack {} B",
        frame_len(&BoardMsg::Ack { seq: 0x7fff })
    );
    let (db, dh) = budget(1, true, 1);
    let (sb, sh) = budget(10, false, 5);
    println!(
        "at 1 kHz: default host->board {db:.0} B/s, board->host {dh:.0} B/s; sparse (telemetry every 10, angles, a point every 5) host->board {sb:.0} B/s, board->host {sh:.0} B/s; UART at 921,600 baud {UART_BYTES_PER_S:.0} B/s"
    );
    // Every tick's full telemetry does not fit the UART; the sparse settings fit with room.
    assert!(dh > UART_BYTES_PER_S, "default telemetry {dh} B/s");
    assert!(sh < 0.1 * UART_BYTES_PER_S && sb < 0.1 * UART_BYTES_PER_S);
    // Angles-only frames drop the four per-motor lists of four f32s (16 B each, 64 B).
    assert!(full - angles >= 60, "{full} vs {angles}");
    // A point every 5 ticks: a fifth of the points, each batch's own bytes the same.
    assert!(db / sb > 3.0 && db / sb < 5.0, "{db} vs {sb}");
}

fn experiment(addr: &str, tracker: &str, extra: &[&str], out: &Path) -> serde_json::Value {
    common::short_experiment(addr, tracker, extra, out).unwrap()
}

#[test]
fn the_experiment_through_a_921600_baud_link_gives_the_table_of_the_dense_one() {
    let dir = common::tmp_dir("link-budget");
    let dense = experiment("", "", &[], &dir.join("dense.mcap"));
    let sparse = experiment("", "", &SPARSE, &dir.join("sparse.mcap"));
    common::tables_close(&dense, &sparse, "sparse in process");

    let h = server::spawn_tcp(ServerConfig::default(), "127.0.0.1:0", "127.0.0.1:0").unwrap();
    let proxy = Proxy::start(
        h.addr().unwrap(),
        Impairment {
            rate_bytes_per_s: UART_BYTES_PER_S,
            ..Impairment::default()
        },
        11,
    );
    let tracker = h.tracker_addr().unwrap().to_string();
    let log = dir.join("throttled.mcap");
    let tick0 = h.snapshot().tick;
    let wall = Instant::now();
    let throttled = experiment(&proxy.addr().to_string(), &tracker, &SPARSE, &log);
    let board_s = f64::from(h.snapshot().tick.wrapping_sub(tick0)) / 1000.0;
    let (to_board, to_host) = (
        proxy.to_board.bytes.load(Ordering::Relaxed) as f64 / board_s,
        proxy.to_host.bytes.load(Ordering::Relaxed) as f64 / board_s,
    );
    println!(
        "throttled run: {board_s:.1} s of board time in {:.1} s wall; host->board {to_board:.0} B/s, board->host {to_host:.0} B/s (line {UART_BYTES_PER_S:.0} B/s); tables dense {} sparse {} throttled {}",
        wall.elapsed().as_secs_f64(),
        serde_json::json!({"no_comp": dense["no_comp"], "comp": dense["comp"]}),
        serde_json::json!({"no_comp": sparse["no_comp"], "comp": sparse["comp"]}),
        serde_json::json!({"no_comp": throttled["no_comp"], "comp": throttled["comp"]}),
    );
    common::tables_close(&dense, &throttled, "throttled to 921,600 baud");
    assert!(to_board < 0.5 * UART_BYTES_PER_S && to_host < 0.5 * UART_BYTES_PER_S);
    // The run left the board holding or ready.
    let s = h.snapshot();
    assert!(
        matches!(s.state, BoardState::Holding | BoardState::Ready),
        "the board after the run: {s:?}"
    );
    common::python_check(&[&log], &[]);
}

/// A point every 100 ticks (the short run's 60 deg at a 4 s period): batches of one point
/// each 100 ms, so the board's watchdog must allow for their interval; the table is the dense
/// one within the interpolation's error, `A w^2 h^2 / 8`.
#[test]
fn points_far_apart_give_the_dense_table_within_the_interpolation_error() {
    let dir = common::tmp_dir("link-budget-sparse");
    let dense = experiment("", "", &[], &dir.join("dense.mcap"));
    let sparse = experiment("", "", &["--point-every", "100"], &dir.join("sparse.mcap"));
    let amplitude_deg = 60.0f64;
    let w = 2.0 * std::f64::consts::PI / 4.0;
    let bound_deg = amplitude_deg * w * w * 0.1 * 0.1 / 8.0;
    for row in ["no_comp", "comp"] {
        let (a, b) = (
            dense[row]["angle_mae_deg"].as_f64().unwrap(),
            sparse[row]["angle_mae_deg"].as_f64().unwrap(),
        );
        println!(
            "{row}: angle MAE dense {a:.4} deg, a point every 100 ticks {b:.4} deg (bound {bound_deg:.4})"
        );
        assert!(
            (a - b).abs() <= bound_deg,
            "{row}: {a} vs {b}, bound {bound_deg}"
        );
    }
}
