//! Finding a board as another host left it, and bringing it back to where a run can start.
//!
//! A board keeps its state across hosts. A new host that connects finds it in one of:
//!
//! | state found                  | what the host does                                     |
//! |------------------------------|--------------------------------------------------------|
//! | boot, idle, ready, stopped   | nothing: the run prepares it as usual                  |
//! | released                     | nothing: the run engages the catheter attached         |
//! | engaging, pretensioning      | waits for the procedure to end (ready)                 |
//! | releasing                    | waits for the rods to retract (released)               |
//! | tracking                     | `Hold` (a stream nobody feeds any more), then holding  |
//! | stopping                     | waits for the stop ramp to end (stopped)               |
//! | holding, bent                | `Stop`: straightens along the stop ramp to `tmin`      |
//! | fault                        | nothing: says which fault and to run `clear-fault`     |
//!
//! A latched fault is never cleared behind the user's back: it is cleared by the command
//! they type (`zeroslack clear-fault`), which the board refuses while the cause is present.

use zeroslack_core::protocol::{BoardState, FaultKind, HostMsg, NackReason, StatusReport};

use super::{Board, BoardError, Transport};

/// Longest wait for an engage or pretension procedure another host started (ms of host
/// time): the firmware's own timeouts end it sooner.
pub const PROCEDURE_WAIT_MS: u64 = 30_000;
/// Longest wait for the stop ramp (ms of host time): the ramp is 1 s of board time.
pub const STOP_WAIT_MS: u64 = 10_000;

/// What a fault means and what to check, for messages.
pub fn describe_fault(f: FaultKind) -> String {
    let n = |m: u8| u32::from(m) + 1;
    match f {
        FaultKind::FollowingError { motor } => format!(
            "following error on motor {}: it did not reach its setpoint (blocked rod, too fast a target?)",
            n(motor)
        ),
        FaultKind::TensionLow { motor } => format!(
            "tension low on tendon {}: below tmin/2 at rest (slack, detached or broken tendon?)",
            n(motor)
        ),
        FaultKind::TensionImplausible { motor } => format!(
            "tension implausible on tendon {}: it reads below what its motor travel allows at rest \
             (force sensor reading low, or the tendon binding in its sheath?)",
            n(motor)
        ),
        FaultKind::TensionHigh { motor } => {
            format!("tension high on tendon {}: above tmax", n(motor))
        }
        FaultKind::StrokeLimit { motor } => {
            format!("motor {} reached the end of its stroke", n(motor))
        }
        FaultKind::ForceLimit { motor } => {
            format!("motor {} exceeded its force limit", n(motor))
        }
        FaultKind::EngageFailed { motor } => format!(
            "motor {} found no magnetic contact within its engage travel (is the catheter mounted?)",
            n(motor)
        ),
        other => format!("{other:?}"),
    }
}

/// The message for a board found in a latched fault.
pub fn fault_advice(status: &StatusReport, board: &str) -> String {
    let cause = status
        .fault
        .map_or_else(|| "unknown cause".to_owned(), describe_fault);
    format!(
        "{board} is in a latched fault ({cause}). Check the catheter, then run `zeroslack \
         clear-fault` with the same --connect/--serial flags (it is refused while the cause is \
         still present), and run this again"
    )
}

/// Brings a board found in any state to one a run can prepare from (boot, idle, released,
/// ready, stopped or holding straight), as the module's table says; returns the state it
/// left.
/// A latched fault is an error carrying [`fault_advice`].
pub fn settle<T: Transport>(board: &mut Board<T>) -> Result<BoardState, BoardError> {
    let status = board.status()?;
    match status.state {
        BoardState::Fault => {
            let what = board.transport().describe();
            Err(BoardError::State(fault_advice(&status, &what)))
        }
        BoardState::Engaging | BoardState::Pretensioning => {
            board.wait_for(BoardState::Ready, PROCEDURE_WAIT_MS)?;
            Ok(BoardState::Ready)
        }
        BoardState::Tracking => {
            board.request(HostMsg::Hold)?;
            board.wait_for(BoardState::Holding, 2_000)?;
            Ok(BoardState::Holding)
        }
        BoardState::Stopping => {
            board.wait_for(BoardState::Stopped, STOP_WAIT_MS)?;
            Ok(BoardState::Stopped)
        }
        BoardState::Releasing => {
            board.wait_for(BoardState::Released, PROCEDURE_WAIT_MS)?;
            Ok(BoardState::Released)
        }
        other => Ok(other),
    }
}

/// `Stop` and wait for stopped: from ready, tracking or holding the bend ramps to straight
/// and every tension to `tmin`; from idle, engaging or pretensioning the rods stop where
/// they are. Refused (with what to do) in a latched fault.
pub fn stop<T: Transport>(board: &mut Board<T>) -> Result<(), BoardError> {
    match board.request(HostMsg::Stop) {
        Err(BoardError::Refused {
            reason: NackReason::Faulted,
            ..
        }) => {
            let status = board.status()?;
            let what = board.transport().describe();
            return Err(BoardError::State(fault_advice(&status, &what)));
        }
        other => other?,
    }
    board.wait_for(BoardState::Stopped, STOP_WAIT_MS)
}
