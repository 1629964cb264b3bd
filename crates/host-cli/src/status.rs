//! `zeroslack status`: the board's state and counters.

use zeroslack_core::protocol::{Pacing, StatusReport};

use crate::board::{Board, Transport, open};
use crate::cli::{StatusArgs, check_output};
use crate::error::CliError;
use crate::output::{is_stdout, write_bytes_atomic};

/// Reads the status and writes `--json` if asked; returns what to print (nothing when the
/// JSON went to standard output).
pub fn run(args: &StatusArgs) -> Result<String, CliError> {
    if let Some(path) = &args.json {
        check_output("--json", path)?;
    }
    let cal = open::calibration(&args.board)?;
    let mut board = open::open_control(&args.board, &cal)?;
    let s = board
        .status()
        .map_err(|e| CliError::failure(format!("{}: {e}", board.transport().describe())))?;
    if let Some(path) = &args.json {
        let v = status_json(&board, &s);
        write_bytes_atomic(path, format!("{v}\n").as_bytes()).map_err(|e| {
            CliError::input(format!("--json {}: cannot write: {e}", path.display()))
        })?;
        if is_stdout(path) {
            return Ok(String::new());
        }
    }
    let c = &s.counters;
    let fault = s.fault.map(|f| format!("{f:?}"));
    let list = |v: &[f32], k: f64| {
        v.iter()
            .map(|x| format!("{:.3}", f64::from(*x) * k))
            .collect::<Vec<_>>()
            .join(", ")
    };
    Ok(format!(
        "board: {}\nstate: {}{}\ncatheter: {}\ntick: {}\nmotor positions (mm): {}\nmotor forces (N): {}\ntensions (N): {}\nqueue depth: {}\nframes {} | crc errors {} | malformed {} | nacks {} | duplicates {} | out of order {} | retransmissions {}\npacing: {}\n",
        board.transport().describe(),
        s.state.name(),
        fault.map(|f| format!(" ({f})")).unwrap_or_default(),
        crate::control::catheter_words(&s),
        s.tick,
        list(&s.motor_pos_m, 1e3),
        list(&s.motor_force_n, 1.0),
        list(&s.tension_n, 1.0),
        s.queue_depth,
        c.frames_ok,
        c.crc_errors,
        c.malformed,
        c.nacks,
        c.duplicates,
        c.out_of_order,
        board.retransmissions(),
        pacing_words(&s.pacing),
    ))
}

/// The board's lag behind its clock in words.
pub fn pacing_words(p: &Pacing) -> String {
    if p.late_ticks == 0 {
        format!(
            "on time (worst lag {:.1} ms)",
            f64::from(p.max_lag_us) / 1e3
        )
    } else {
        format!(
            "BEHIND its clock: {} tick(s) late, the worst by {:.1} ms",
            p.late_ticks,
            f64::from(p.max_lag_us) / 1e3
        )
    }
}

/// The status as `zeroslack status --json` writes it (and `zeroslack.SimulatedBoard.status`
/// returns it).
pub fn status_json<T: Transport>(board: &Board<T>, s: &StatusReport) -> serde_json::Value {
    let c = &s.counters;
    serde_json::json!({
        "state": s.state.name(),
        "tick": s.tick,
        "frames": c.frames_ok,
        "crc_errors": c.crc_errors,
        "malformed": c.malformed,
        "nacks": c.nacks,
        "duplicates": c.duplicates,
        "out_of_order": c.out_of_order,
        "retransmissions": board.retransmissions(),
        "queue_depth": s.queue_depth,
        "fault": s.fault.map(|f| format!("{f:?}")),
        "motor_pos_mm": s.motor_pos_m.iter().map(|v| f64::from(*v) * 1e3).collect::<Vec<_>>(),
        "motor_force_n": s.motor_force_n.iter().map(|v| f64::from(*v)).collect::<Vec<_>>(),
        "tension_n": s.tension_n.iter().map(|v| f64::from(*v)).collect::<Vec<_>>(),
        "board": board.transport().describe(),
        "catheter_attached": s.catheter_attached,
        "catheter_id": s.catheter_id,
        "late_ticks": s.pacing.late_ticks,
        "max_lag_ms": f64::from(s.pacing.max_lag_us) / 1e3,
    })
}
