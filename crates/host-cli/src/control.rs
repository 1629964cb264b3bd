//! `zeroslack clear-fault`, `zeroslack stop`, `zeroslack release` and `zeroslack engage`: the
//! ways back from whatever state a board was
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
    let mut board = open::open_control(&args.board, &cal)?;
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
    let mut board = open::open_control(&args.board, &cal)?;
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

/// Longest wait for the rods to retract after `Release` (ms of host time): 80 mm of stroke
/// at the engage speed of 20 mm/s is 4 s of board time.
const RELEASE_WAIT_MS: u64 = 10_000;

/// The attached catheter as a status line's words.
pub fn catheter_words(s: &StatusReport) -> String {
    match (s.catheter_attached, s.catheter_id) {
        (false, _) => "none attached".to_owned(),
        (true, None) => "attached (no id)".to_owned(),
        (true, Some(id)) => format!("attached, id {id}"),
    }
}

/// Releases the catheter (straight and at rest only) and waits until the rods are retracted;
/// returns what to print. Refused, with the state and what to do, while the catheter is bent
/// or moving.
pub fn release(args: &BoardCommandArgs) -> Result<String, CliError> {
    let cal = open::calibration(&args.board)?;
    let mut board = open::open_control(&args.board, &cal)?;
    release_on(&mut board)
}

/// [`release`] on an open session.
pub fn release_on<T: Transport>(board: &mut Board<T>) -> Result<String, CliError> {
    let what = board.transport().describe();
    let fail = |e: BoardError| CliError::failure(format!("{what}: {e}"));
    let before = board.status().map_err(fail)?;
    match board.request(HostMsg::Release) {
        Ok(()) => {}
        Err(BoardError::Refused { reason, .. }) => {
            let why = match before.state {
                BoardState::Fault => before.fault.map_or_else(
                    || "in a latched fault".to_owned(),
                    |f| {
                        format!(
                            "in a latched fault ({}): run clear-fault first",
                            describe_fault(f)
                        )
                    },
                ),
                BoardState::Holding => {
                    "holding bent: straighten it first (zeroslack stop)".to_owned()
                }
                s => format!("{}: stop it first (zeroslack stop)", s.name()),
            };
            return Err(CliError::failure(format!(
                "{what}: release refused ({reason}): the catheter must be straight and at rest; \
                 the board is {why}. Nothing moved"
            )));
        }
        Err(e) => return Err(fail(e)),
    }
    board
        .wait_for(BoardState::Released, RELEASE_WAIT_MS)
        .map_err(fail)?;
    let after = board.status().map_err(fail)?;
    Ok(format!(
        "{what}: released (was {}): rods retracted, contacts and zeros forgotten; catheter: {}. \
         Attach the next catheter, then `zeroslack engage`\n",
        before.state.name(),
        catheter_words(&after)
    ))
}

/// Engages the attached catheter (magnetic contact, then pretension) and waits until ready;
/// returns what to print. With no catheter attached the board faults (no contact within the
/// engage travel) and this says so.
pub fn engage(args: &BoardCommandArgs) -> Result<String, CliError> {
    let cal = open::calibration(&args.board)?;
    let mut board = open::open_control(&args.board, &cal)?;
    engage_on(&mut board)
}

/// [`engage`] on an open session.
pub fn engage_on<T: Transport>(board: &mut Board<T>) -> Result<String, CliError> {
    let what = board.transport().describe();
    let fail = |e: BoardError| CliError::failure(format!("{what}: {e}"));
    let before = board.status().map_err(fail)?;
    match board.request(HostMsg::Engage) {
        Ok(()) => {}
        Err(BoardError::Refused { reason, .. }) => {
            return Err(CliError::failure(format!(
                "{what}: engage refused ({reason}): the board is {} (engage from idle, stopped \
                 or released, not engaged)",
                before.state.name()
            )));
        }
        Err(e) => return Err(fail(e)),
    }
    if let Err(e) = board.wait_for(BoardState::Ready, recover::PROCEDURE_WAIT_MS) {
        let now = board.status().map_err(fail)?;
        if now.state == BoardState::Fault {
            return Err(CliError::failure(format!(
                "{what}: engage failed: {}; catheter: {}. Clear the fault (zeroslack \
                 clear-fault), release (zeroslack release), attach a catheter and engage again",
                now.fault
                    .map_or_else(|| "unknown fault".to_owned(), describe_fault),
                catheter_words(&now)
            )));
        }
        return Err(fail(e));
    }
    let after = board.status().map_err(fail)?;
    Ok(format!(
        "{what}: engaged and pretensioned, ready; catheter: {}\n",
        catheter_words(&after)
    ))
}
