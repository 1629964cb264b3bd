//! A session with a board: the handshake, reliable commands, streamed trajectories, and what
//! the board reports (telemetry, events, status), over any [`Transport`].

#[cfg(feature = "sim")]
mod inproc;
mod net;
pub mod open;
pub mod tracker;
mod transport;

#[cfg(feature = "sim")]
pub use inproc::InProcess;
pub use net::{Serial, Tcp};
pub use tracker::{TRACKER_SILENCE_LIMIT, TrackerLink};
pub use transport::Transport;

use std::collections::VecDeque;
use std::io;

use zeroslack_core::protocol::reliable::{Outcome, SendError};
use zeroslack_core::protocol::{
    BoardMsg, BoardState, EventKind, FrameDecoder, GapCounter, HostMsg, NackReason, ReliableSender,
    StatusReport, TRAJ_POINTS_MAX, Telemetry, TrajPoint,
};

use crate::ticks::TickExtender;

/// Retransmission timeout (us).
const RTO_US: u64 = 50_000;

/// Why talking to the board failed.
#[derive(Debug, thiserror::Error)]
pub enum BoardError {
    /// The transport failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// The cause.
        source: io::Error,
    },
    /// No answer in time.
    #[error("{what}: no answer from the board within {timeout_ms} ms")]
    Timeout {
        /// What was waited for.
        what: String,
        /// How long (ms).
        timeout_ms: u64,
    },
    /// The board refused a command.
    #[error("the board refused {what}: {reason}")]
    Refused {
        /// The command.
        what: String,
        /// The board's reason.
        reason: NackReason,
    },
    /// The board faulted or left the expected states.
    #[error("{0}")]
    State(String),
    /// The message could not be framed.
    #[error("cannot send {what}: {reason}")]
    Send {
        /// The command.
        what: String,
        /// Why.
        reason: String,
    },
}

/// Short name of a host message for error messages.
pub fn msg_name(msg: &HostMsg) -> &'static str {
    match msg {
        HostMsg::Hello { .. } => "hello",
        HostMsg::Engage => "engage",
        HostMsg::Pretension => "pretension",
        HostMsg::Trajectory { .. } => "trajectory",
        HostMsg::Hold => "hold",
        HostMsg::Stop => "stop",
        HostMsg::ClearFault => "clear-fault",
        HostMsg::GetStatus => "get-status",
        HostMsg::LoadCalibration { .. } => "load-calibration",
        HostMsg::Configure(_) => "configure",
        HostMsg::EndTrajectory => "end-trajectory",
    }
}

/// What the board said since the host last looked.
#[derive(Debug, Default)]
pub struct Inbox {
    /// Telemetry, oldest first, with its tick extended to 64 bits.
    pub telemetry: VecDeque<(u64, Telemetry)>,
    /// Events, oldest first, with extended ticks.
    pub events: VecDeque<(u64, EventKind)>,
}

/// An open session with a board.
#[derive(Debug)]
pub struct Board<T: Transport> {
    transport: T,
    sender: ReliableSender,
    decoder: FrameDecoder,
    gaps: GapCounter,
    rx: Vec<u8>,
    outcomes: Vec<Outcome>,
    status: Option<StatusReport>,
    ticks: TickExtender,
    state: Option<BoardState>,
    /// What arrived and was not taken yet.
    pub inbox: Inbox,
    tick_hz: u32,
    tendons: u8,
}

impl<T: Transport> Board<T> {
    /// Opens a session on `transport`: `Hello` until `HelloAck` (or a refusal), within 3 s.
    pub fn connect(transport: T) -> Result<Self, BoardError> {
        let session = session_id();
        let mut board = Self {
            transport,
            sender: ReliableSender::new(0, RTO_US),
            decoder: FrameDecoder::new(),
            gaps: GapCounter::new(),
            rx: Vec::new(),
            outcomes: Vec::new(),
            status: None,
            ticks: TickExtender::new(),
            state: None,
            inbox: Inbox::default(),
            tick_hz: 1000,
            tendons: 0,
        };
        board.request_within(HostMsg::hello(session), 3_000)?;
        Ok(board)
    }

    /// The transport.
    pub fn transport(&self) -> &T {
        &self.transport
    }

    /// The transport, mutably (for the tracker).
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    /// Board clock rate (Hz) from the handshake.
    pub fn tick_hz(&self) -> u32 {
        self.tick_hz
    }

    /// Number of tendons from the handshake.
    pub fn tendons(&self) -> u8 {
        self.tendons
    }

    /// The latest board tick heard of (64-bit).
    pub fn board_tick(&self) -> Option<u64> {
        self.ticks.latest()
    }

    /// The latest state heard of.
    pub fn state(&self) -> Option<BoardState> {
        self.state
    }

    /// Retransmissions so far.
    pub fn retransmissions(&self) -> u32 {
        self.sender.stats().retransmissions
    }

    /// Board frames lost on the way (sequence gaps in status, telemetry and events).
    pub fn lost_frames(&self) -> u64 {
        u64::from(self.gaps.lost)
    }

    fn io(what: &str) -> impl FnOnce(io::Error) -> BoardError + '_ {
        move |source| BoardError::Io {
            what: what.to_owned(),
            source,
        }
    }

    /// Lets one board tick pass: reads and dispatches what arrived, retransmits what timed out.
    pub fn pump(&mut self) -> Result<(), BoardError> {
        self.rx.clear();
        let mut rx = std::mem::take(&mut self.rx);
        let polled = self.transport.poll(&mut rx);
        for &b in &rx {
            if let Some(Ok((seq, msg))) = self.decoder.push_msg::<BoardMsg>(b) {
                self.dispatch(seq, msg);
            }
        }
        self.rx = rx;
        polled.map_err(Self::io("reading from the board"))?;
        let now = self.transport.now_us();
        while let Some(frame) = self.sender.poll(now) {
            let frame = frame.to_vec();
            self.transport
                .send(&frame)
                .map_err(Self::io("writing to the board"))?;
        }
        Ok(())
    }

    fn dispatch(&mut self, seq: u16, msg: BoardMsg) {
        // Every board frame takes the next number of one counter, answers included.
        self.gaps.observe(seq);
        if let Some(o) = self.sender.on_board_msg(&msg) {
            self.outcomes.push(o);
        }
        match msg {
            BoardMsg::HelloAck {
                tendons, tick_hz, ..
            } => {
                self.tendons = tendons;
                self.tick_hz = tick_hz;
            }
            BoardMsg::Ack { .. } | BoardMsg::Nack { .. } => {}
            BoardMsg::Status(s) => {
                let _ = self.ticks.extend(s.tick);
                self.state = Some(s.state);
                self.status = Some(s);
            }
            BoardMsg::Telemetry(t) => {
                let tick = self.ticks.extend(t.tick);
                self.state = Some(t.state);
                self.inbox.telemetry.push_back((tick, t));
            }
            BoardMsg::Event { tick, kind } => {
                let tick = self.ticks.extend(tick);
                if let EventKind::StateChanged { to, .. } = kind {
                    self.state = Some(to);
                }
                self.inbox.events.push_back((tick, kind));
            }
        }
    }

    /// Sends `msg` without waiting for its answer (waits only for room in the window);
    /// returns its sequence number. Answers are collected by [`Self::pump`].
    pub fn send(&mut self, msg: &HostMsg) -> Result<u16, BoardError> {
        let what = msg_name(msg);
        let start = self.transport.now_us();
        loop {
            let now = self.transport.now_us();
            match self.sender.send(msg, now) {
                Ok((seq, frame)) => {
                    let frame = frame.to_vec();
                    self.transport
                        .send(&frame)
                        .map_err(Self::io("writing to the board"))?;
                    return Ok(seq);
                }
                Err(SendError::WindowFull) => {
                    if now.saturating_sub(start) > 3_000_000 {
                        return Err(BoardError::Timeout {
                            what: what.to_owned(),
                            timeout_ms: 3_000,
                        });
                    }
                    self.pump()?;
                }
                Err(e) => {
                    return Err(BoardError::Send {
                        what: what.to_owned(),
                        reason: e.to_string(),
                    });
                }
            }
        }
    }

    /// The answer to frame `seq`, if it has arrived (taken once).
    pub fn take_outcome(&mut self, seq: u16) -> Option<Result<(), NackReason>> {
        let i = self.outcomes.iter().position(|o| o.seq == seq)?;
        Some(self.outcomes.swap_remove(i).result)
    }

    /// Sends `msg` and waits (up to 2 s) for the board to apply or refuse it.
    pub fn request(&mut self, msg: HostMsg) -> Result<(), BoardError> {
        self.request_within(msg, 2_000)
    }

    fn request_within(&mut self, msg: HostMsg, timeout_ms: u64) -> Result<(), BoardError> {
        let what = msg_name(&msg);
        let seq = self.send(&msg)?;
        let start = self.transport.now_us();
        loop {
            if let Some(result) = self.take_outcome(seq) {
                return result.map_err(|reason| BoardError::Refused {
                    what: what.to_owned(),
                    reason,
                });
            }
            if self.transport.now_us().saturating_sub(start) > timeout_ms * 1000 {
                return Err(BoardError::Timeout {
                    what: what.to_owned(),
                    timeout_ms,
                });
            }
            self.pump()?;
        }
    }

    /// Asks for and waits for the board's status.
    pub fn status(&mut self) -> Result<StatusReport, BoardError> {
        self.status = None;
        self.request(HostMsg::GetStatus)?;
        let start = self.transport.now_us();
        loop {
            if let Some(s) = self.status.take() {
                return Ok(s);
            }
            if self.transport.now_us().saturating_sub(start) > 2_000_000 {
                return Err(BoardError::Timeout {
                    what: "status".to_owned(),
                    timeout_ms: 2_000,
                });
            }
            self.pump()?;
        }
    }

    /// Pumps until the board reports `target` (Ok), a fault (Err), or `timeout_ms` passes.
    pub fn wait_for(&mut self, target: BoardState, timeout_ms: u64) -> Result<(), BoardError> {
        let start = self.transport.now_us();
        loop {
            match self.state {
                Some(s) if s == target => return Ok(()),
                Some(BoardState::Fault) if target != BoardState::Fault => {
                    let fault = self.inbox.events.iter().rev().find_map(|(_, e)| match e {
                        EventKind::Fault(f) => Some(*f),
                        _ => None,
                    });
                    return Err(BoardError::State(format!(
                        "the board faulted ({}) while waiting for `{}`",
                        fault.map_or("unknown cause".to_owned(), |f| format!("{f:?}")),
                        target.name()
                    )));
                }
                _ => {}
            }
            if self.transport.now_us().saturating_sub(start) > timeout_ms * 1000 {
                return Err(BoardError::Timeout {
                    what: format!("waiting for state `{}`", target.name()),
                    timeout_ms,
                });
            }
            self.pump()?;
        }
    }

    /// Streams targets `[ap, rl]` (rad), one per board tick, starting `lead_ticks` after the
    /// latest tick heard of: batches of up to 32 points are sent while less than `lead_ticks`
    /// of motion is queued ahead of the board, then `EndTrajectory`. `each_pump` runs after
    /// every pump (to drain telemetry into a log, show progress, or stop early by returning
    /// false, in which case the stream is cut short with `Hold`).
    ///
    /// Returns the board tick (64-bit) of the first point.
    pub fn stream(
        &mut self,
        targets: &[[f64; 2]],
        lead_ticks: u32,
        mut each_pump: impl FnMut(&mut Self) -> bool,
    ) -> Result<u64, BoardError> {
        let now = self.board_tick().unwrap_or(0);
        let first = now + u64::from(lead_ticks);
        let mut next = 0usize;
        while next < targets.len() {
            let board_now = self.board_tick().unwrap_or(now);
            let queued_until = first + next as u64;
            if queued_until <= board_now + u64::from(lead_ticks) {
                let mut points: heapless::Vec<TrajPoint, TRAJ_POINTS_MAX> = heapless::Vec::new();
                for (i, a) in targets.iter().enumerate().skip(next).take(TRAJ_POINTS_MAX) {
                    let p = TrajPoint {
                        tick: (first + i as u64) as u32,
                        ap_rad: a[0] as f32,
                        rl_rad: a[1] as f32,
                    };
                    if points.push(p).is_err() {
                        break;
                    }
                }
                next += points.len();
                let seq = self.send(&HostMsg::Trajectory { points })?;
                self.check_refusal(seq, "trajectory")?;
            }
            self.pump()?;
            self.check_outcomes("trajectory")?;
            if !each_pump(self) {
                self.request(HostMsg::Hold)?;
                return Ok(first);
            }
        }
        self.request(HostMsg::EndTrajectory)?;
        Ok(first)
    }

    fn check_refusal(&mut self, seq: u16, what: &str) -> Result<(), BoardError> {
        match self.take_outcome(seq) {
            Some(Err(reason)) => Err(BoardError::Refused {
                what: what.to_owned(),
                reason,
            }),
            Some(Ok(())) | None => Ok(()),
        }
    }

    /// Fails on any refusal collected so far; forgets the acks.
    fn check_outcomes(&mut self, what: &str) -> Result<(), BoardError> {
        let refused = self.outcomes.iter().find_map(|o| o.result.err());
        self.outcomes.clear();
        match refused {
            Some(reason) => Err(BoardError::Refused {
                what: what.to_owned(),
                reason,
            }),
            None => Ok(()),
        }
    }
}

/// A session id unlikely to repeat across connections: wall-clock nanoseconds and the pid.
fn session_id() -> u32 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos() ^ (d.as_secs() as u32));
    nanos ^ std::process::id().rotate_left(16)
}
