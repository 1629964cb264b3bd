//! `zeroslack clear-fault` and `zeroslack stop`: the ways back from whatever state a board was
//! left in (see [`crate::board::recover`] for what a run does on its own).

use zeroslack_core::protocol::{BoardState, HostMsg, NackReason, StatusReport};

use crate::board::recover::{self, describe_fault};
use crate::board::{Board, BoardError, Transport, open};
use crate::cli::BoardCommandArgs;
use crate::error::CliError;

fn tensions(s: &StatusReport) -> String {
    s.tension_n
        .iter()
        .map(|t| format!("{t:.3}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Clears the board's latched fault; returns what to print. Refused (exit code 1, with the
/// cause the board still sees) while the cause is present.
pub fn clear_fault(args: &BoardCommandArgs) -> Result<String, CliError> {
    let cal = open::calibration(&args.board)?;
    let mut board = open::open(&args.board, &cal)?;
    clear_fault_on(&mut board)
}

/// [`clear_fault`] on an open session.
pub fn clear_fault_on<T: Transport>(board: &mut Board<T>) -> Result<String, CliError> {
    let what = board.transport().describe();
    let fail = |e: BoardError| CliError::failure(format!("{what}: {e}"));
    let before = board.status().map_err(fail)?;
    if before.state != BoardState::Fault {
        return Ok(format!(
            "{what}: no latched fault; the board is {}\n",
            before.state.name()
        ));
    }
    let cause = before
        .fault
        .map_or_else(|| "unknown".to_owned(), describe_fault);
    match board.request(HostMsg::ClearFault) {
        Ok(()) => {}
        Err(BoardError::Refused {
            reason: NackReason::Faulted,
            ..
        }) => {
            let now = board.status().map_err(fail)?;
            let still = now.fault.map_or_else(|| cause.clone(), describe_fault);
            return Err(CliError::failure(format!(
                "{what}: clear-fault refused: the cause is still present: {still}; tensions \
                 (N): {}. Fix it, then run clear-fault again",
                tensions(&now)
            )));
        }
        Err(e) => return Err(fail(e)),
    }
    let after = board.status().map_err(fail)?;
    let next = match after.state {
        BoardState::Holding => "holding where it was; the next run continues from there",
        BoardState::Stopped => {
            "stopped (engaged, tendons not proven taut): the next run pretensions"
        }
        BoardState::Idle => "idle: the next run engages",
        _ => "",
    };
    Ok(format!(
        "{what}: cleared the fault ({cause}); the board is {}{}{next}\n",
        after.state.name(),
        if next.is_empty() { "" } else { ": " }
    ))
}

/// Stops the board (straight, every tendon at `tmin`) and waits until it reports stopped;
/// returns what to print.
pub fn stop(args: &BoardCommandArgs) -> Result<String, CliError> {
    let cal = open::calibration(&args.board)?;
    let mut board = open::open(&args.board, &cal)?;
    stop_on(&mut board)
}

/// [`stop`] on an open session.
pub fn stop_on<T: Transport>(board: &mut Board<T>) -> Result<String, CliError> {
    let what = board.transport().describe();
    let fail = |e: BoardError| CliError::failure(format!("{what}: {e}"));
    let before = board.status().map_err(fail)?;
    recover::stop(board).map_err(fail)?;
    let after = board.status().map_err(fail)?;
    Ok(format!(
        "{what}: stopped (was {}); tensions (N): {}\n",
        before.state.name(),
        tensions(&after)
    ))
}
