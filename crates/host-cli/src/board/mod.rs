//! A session with a board: the handshake, reliable commands, streamed trajectories, and what
//! the board reports (telemetry, events, status), over any [`Transport`].

#[cfg(feature = "sim")]
mod inproc;
pub mod link;
mod net;
pub mod open;
pub mod recover;
pub mod tracker;
mod transport;

#[cfg(feature = "sim")]
pub use inproc::InProcess;
pub use link::LinkTiming;
pub use net::{Serial, Tcp};
pub use tracker::{TRACKER_SILENCE_LIMIT, TrackerLink};
pub use transport::Transport;

use std::collections::VecDeque;
use std::io;

use zeroslack_core::protocol::reliable::{Outcome, SendError};
use zeroslack_core::protocol::{
    BoardMsg, BoardState, EventKind, FrameDecoder, FrameStats, GapCounter, HostMsg, NackReason,
    Pacing, ReliableSender, SETPOINT_QUEUE_POINTS, StatusReport, TRAJ_POINTS_MAX, Telemetry,
    TrajPoint,
};

use crate::ticks::TickExtender;

/// Host time (us) after which an unanswered status request is asked again: several round
/// trips of a slow link (100 ms of latency), far below the 2 s the host waits.
pub const STATUS_REASK_US: u64 = 250_000;
/// Retransmission rounds the lead and the watchdog allow for on a link that can lose
/// frames. At a third of the frames lost (32-point batches at 1e-3 bit errors per byte)
/// a batch needs more than these and the scheduling margin's rounds with a probability of
/// about `0.3^10`, 6e-6.
pub const LOSS_ROUNDS: u64 = 6;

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
    /// The board stopped following a stream (its setpoint queue ran dry or its watchdog
    /// held, because the host fell behind it) and then refused the rest of the stream, which
    /// no longer starts where the board holds.
    #[error(
        "the board stopped following the stream and holds (its setpoint queue ran dry or its \
         watchdog held: the host fell behind it), then refused the rest: {reason}"
    )]
    HeldMidStream {
        /// The board's reason for refusing the rest.
        reason: NackReason,
    },
    /// The host fell behind the board before the stream's first point was taken: it
    /// skipped the points due before they could arrive, and the board, holding where the
    /// stream should have started, refused the next as too far a jump.
    #[error(
        "the host fell behind the board: the stream's first {late} point(s) were due before \
         they could reach it, and the board refused the next: {reason} (a board run faster \
         than this host can stream, or a loaded host)"
    )]
    FellBehind {
        /// Points skipped as late.
        late: u64,
        /// The board's reason for refusing the next.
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
        HostMsg::Release => "release",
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
    /// The board's pacing counters in the latest status report heard.
    pacing: Option<Pacing>,
    ticks: TickExtender,
    state: Option<BoardState>,
    /// What arrived and was not taken yet.
    pub inbox: Inbox,
    tick_hz: u32,
    tendons: u8,
    timing: LinkTiming,
    /// First transmissions awaiting an answer: (seq, host time sent, retransmissions then).
    in_flight: VecDeque<(u16, u64, u32)>,
    /// Host time (us) when the latest board tick was heard.
    heard_us: u64,
    /// Trajectory points dropped because they would have reached the board too late.
    late_points: u64,
    /// A trajectory was sent and not yet ended or held: a host that goes away now holds.
    motion_open: bool,
}

/// The host's counters of its link to the board, since it connected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinkStats {
    /// Frames from the board: decoded, and refused by CRC, COBS, length or parse.
    pub received: FrameStats,
    /// Board frames lost on the way (gaps in the board's sequence numbers).
    pub lost: u64,
    /// Host frames sent again.
    pub retransmissions: u32,
    /// Trajectory points dropped as late, by the host or by the board.
    pub late_points: u64,
}

impl LinkStats {
    /// The counters as the `board_link` object of `--json`.
    pub fn to_json(&self) -> serde_json::Value {
        let f = &self.received;
        serde_json::json!({
            "frames": f.frames_ok,
            "crc_errors": f.crc_errors,
            "framing_errors": f.framing_errors(),
            "not_a_message": f.malformed,
            "lost": self.lost,
            "retransmissions": self.retransmissions,
            "late_points": self.late_points,
        })
    }

    /// One line for the terminal.
    pub fn describe(&self) -> String {
        let f = &self.received;
        format!(
            "board link: {} frames received, {} refused (crc {}, framing {}, not a message {}), {} lost, {} retransmissions, {} late points dropped",
            f.frames_ok,
            f.bad_total(),
            f.crc_errors,
            f.framing_errors(),
            f.malformed,
            self.lost,
            self.retransmissions,
            self.late_points,
        )
    }
}

/// What a stream did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Streamed {
    /// Board tick (64-bit) of the first point.
    pub first: u64,
    /// Targets (one per tick) covered by the points sent.
    pub sent: u64,
    /// Points dropped as late: skipped by the host, or refused by the board (`TimeInPast`).
    pub late: u64,
}

impl<T: Transport> Board<T> {
    /// Opens a session on `transport`: `Hello` until `HelloAck` (or a refusal), within 3 s.
    pub fn connect(transport: T) -> Result<Self, BoardError> {
        let session = session_id();
        let mut board = Self {
            transport,
            sender: ReliableSender::new(0, link::RTO_INITIAL_US),
            decoder: FrameDecoder::new(),
            gaps: GapCounter::new(),
            rx: Vec::new(),
            outcomes: Vec::new(),
            status: None,
            pacing: None,
            ticks: TickExtender::new(),
            state: None,
            inbox: Inbox::default(),
            tick_hz: 1000,
            tendons: 0,
            timing: LinkTiming::new(1000),
            in_flight: VecDeque::new(),
            heard_us: 0,
            late_points: 0,
            motion_open: false,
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

    /// What the host's end of the link counted since it connected.
    pub fn link_stats(&self) -> LinkStats {
        LinkStats {
            received: *self.decoder.stats(),
            lost: self.lost_frames(),
            retransmissions: self.retransmissions(),
            late_points: self.late_points,
        }
    }

    /// The link's measured round trip and clock.
    pub fn timing(&self) -> &LinkTiming {
        &self.timing
    }

    /// Trajectory points dropped as late so far.
    pub fn late_points(&self) -> u64 {
        self.late_points
    }

    /// Pumps until the board's clock rate against the host's has been measured (one window
    /// of [`link::CLOCK_WINDOW_US`]; at most two), so that a stream's lead and the host's
    /// estimate of the board's tick follow a board faster or slower than real time from its
    /// first point. Nothing to measure when the host's clock is the board's.
    pub fn measure_clock(&mut self) -> Result<(), BoardError> {
        let start = self.transport.now_us();
        while !self.transport.clock_is_the_boards()
            && !self.timing.clock_measured()
            && self.transport.now_us().saturating_sub(start) < 2 * link::CLOCK_WINDOW_US
        {
            self.pump()?;
        }
        Ok(())
    }

    /// The lead (ticks) a stream should use now: at least `min_ticks`, and what the measured
    /// link needs (see [`link`]).
    pub fn stream_lead(&self, min_ticks: u32) -> u32 {
        self.stream_lead_every(min_ticks, 1)
    }

    /// [`Self::stream_lead`] for a stream with a point every `every` ticks
    /// ([`Self::stream_every`]), whose points the board's queue holds over longer.
    pub fn stream_lead_every(&self, min_ticks: u32, every: u32) -> u32 {
        self.timing
            .lead_ticks_every(self.recovery_margin_us(), every)
            .max(min_ticks)
    }

    /// The watchdog (ms of board time) to configure: long enough for a lost batch to be sent
    /// again over this link ([`LinkTiming::watchdog_ms`]).
    pub fn watchdog_ms(&self) -> u16 {
        self.watchdog_ms_every(1)
    }

    /// [`Self::watchdog_ms`] for a stream with a point every `every` ticks
    /// ([`Self::stream_every`]): its motion frames are up to `max(TRAJ_POINTS_MAX, every)`
    /// ticks apart, which the watchdog adds.
    pub fn watchdog_ms_every(&self, every: u32) -> u16 {
        let frame_gap_ms =
            u64::from(every.max(TRAJ_POINTS_MAX as u32)) * 1000 / u64::from(self.tick_hz().max(1));
        let ms = u64::from(self.timing.watchdog_ms(self.recovery_margin_us())) + frame_gap_ms;
        u16::try_from(ms).unwrap_or(u16::MAX)
    }

    /// What the lead and the watchdog allow beyond one round trip (us): the host's own
    /// scheduling, and on a link that can lose frames, [`LOSS_ROUNDS`] retransmission timeouts.
    fn recovery_margin_us(&self) -> u64 {
        let rounds = if self.transport.may_lose_frames() {
            LOSS_ROUNDS
        } else {
            0
        };
        self.transport.scheduling_margin_us() + rounds * self.timing.rto_us()
    }

    /// The board tick the host expects the board to be at now (extrapolated from the last
    /// report with the measured clock and round trip).
    pub fn board_now(&self) -> Option<u64> {
        let tick = self.ticks.latest()?;
        Some(
            self.timing
                .board_now(tick, self.heard_us, self.transport.now_us()),
        )
    }

    fn io(what: &str) -> impl FnOnce(io::Error) -> BoardError + '_ {
        move |source| BoardError::Io {
            what: what.to_owned(),
            source,
        }
    }

    /// Reads what the board sent while the host was busy elsewhere, so that the latest tick
    /// heard of is the board's present one (to half a round trip) when a stream picks its
    /// first tick from it: after a pause without pumping (calibration's fits between runs)
    /// that tick is the board's past, and the stream's first points would be late. One pump
    /// reads all that has arrived. In process, where the host's clock is the board's and a
    /// pump is what makes the board tick, there is nothing to catch up.
    pub fn catch_up(&mut self) -> Result<(), BoardError> {
        if self.transport.clock_is_the_boards() {
            Ok(())
        } else {
            self.pump()
        }
    }

    /// Lets one board tick pass: reads and dispatches what arrived, retransmits what timed out.
    pub fn pump(&mut self) -> Result<(), BoardError> {
        self.rx.clear();
        let mut rx = std::mem::take(&mut self.rx);
        let polled = self.transport.poll(&mut rx);
        let now = self.transport.now_us();
        for &b in &rx {
            if let Some(Ok((seq, msg))) = self.decoder.push_msg::<BoardMsg>(b) {
                self.dispatch(seq, msg, now);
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

    fn dispatch(&mut self, seq: u16, msg: BoardMsg, now_us: u64) {
        // Every board frame takes the next number of one counter, answers included.
        self.gaps.observe(seq);
        if let Some(o) = self.sender.on_board_msg(&msg) {
            self.answered(o.seq, now_us);
            self.outcomes.push(o);
        }
        match msg {
            BoardMsg::HelloAck {
                tendons, tick_hz, ..
            } => {
                self.tendons = tendons;
                self.tick_hz = tick_hz;
                self.timing.set_tick_hz(tick_hz);
            }
            BoardMsg::Ack { .. } | BoardMsg::Nack { .. } => {}
            BoardMsg::Status(s) => {
                self.heard(s.tick, now_us);
                self.state = Some(s.state);
                self.pacing = Some(s.pacing);
                self.status = Some(s);
            }
            BoardMsg::Telemetry(t) => {
                let tick = self.heard(t.tick, now_us);
                self.state = Some(t.state);
                self.inbox.telemetry.push_back((tick, t));
            }
            BoardMsg::Event { tick, kind } => {
                let tick = self.heard(tick, now_us);
                if let EventKind::StateChanged { to, .. } = kind {
                    self.state = Some(to);
                }
                self.inbox.events.push_back((tick, kind));
            }
        }
    }

    /// Extends a board tick heard at host time `now_us` and feeds the clock estimate.
    fn heard(&mut self, tick: u32, now_us: u64) -> u64 {
        let before = self.ticks.latest();
        let ext = self.ticks.extend(tick);
        if before.is_none_or(|b| ext > b) {
            self.heard_us = now_us;
            self.timing.clock_sample(now_us, ext);
        }
        ext
    }

    /// Frame `seq` was answered at `now_us`: a round-trip sample when it was sent once and
    /// nothing was retransmitted meanwhile (Karn's rule); the timeout follows.
    fn answered(&mut self, seq: u16, now_us: u64) {
        let Some(i) = self.in_flight.iter().position(|(s, _, _)| *s == seq) else {
            return;
        };
        if let Some((_, sent_us, retx)) = self.in_flight.remove(i)
            && retx == self.sender.stats().retransmissions
        {
            self.timing.rtt_sample(now_us.saturating_sub(sent_us));
            self.sender.set_rto_us(self.timing.rto_us());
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
                    let retx = self.sender.stats().retransmissions;
                    if self.in_flight.len() >= 64 {
                        self.in_flight.pop_front();
                    }
                    self.in_flight.push_back((seq, now, retx));
                    match msg {
                        HostMsg::Trajectory { .. } => self.motion_open = true,
                        HostMsg::Hello { .. } => self.in_flight.retain(|(s, _, _)| *s == seq),
                        _ => {}
                    }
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

    /// Like [`Self::request`] with a timeout of `timeout_ms`.
    pub fn request_within(&mut self, msg: HostMsg, timeout_ms: u64) -> Result<(), BoardError> {
        let what = msg_name(&msg);
        let seq = self.send(&msg)?;
        let start = self.transport.now_us();
        loop {
            if let Some(result) = self.take_outcome(seq) {
                if result.is_ok()
                    && matches!(msg, HostMsg::Hold | HostMsg::Stop | HostMsg::EndTrajectory)
                {
                    self.motion_open = false;
                }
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

    /// The board's pacing counters (ticks run late, worst lag) as of the latest status
    /// report heard, if any was.
    pub fn last_pacing(&self) -> Option<Pacing> {
        self.pacing
    }

    /// Asks for and waits for the board's status. The report is an answer, not a reliable
    /// message: one lost or corrupted on the link is asked for again every
    /// [`STATUS_REASK_US`] until 2 s have passed.
    pub fn status(&mut self) -> Result<StatusReport, BoardError> {
        self.status = None;
        self.request(HostMsg::GetStatus)?;
        let start = self.transport.now_us();
        let mut asked = start;
        loop {
            if let Some(s) = self.status.take() {
                return Ok(s);
            }
            let now = self.transport.now_us();
            if now.saturating_sub(asked) > STATUS_REASK_US {
                self.request(HostMsg::GetStatus)?;
                asked = self.transport.now_us();
            }
            if now.saturating_sub(start) > 2_000_000 {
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

    /// Streams targets `[ap, rl]` (rad), one per board tick, the first `lead_ticks` after the
    /// latest tick heard of (see [`Self::stream_lead`]): batches of up to 32 points are sent
    /// while less than `lead_ticks` of motion is queued ahead of the board's present tick (as
    /// the host estimates it) and the points past the last tick heard of leave room for a
    /// batch in the board's queue ([`SETPOINT_QUEUE_POINTS`]), then `EndTrajectory`. A point
    /// that would reach the board after its tick is dropped and counted instead of sent, and
    /// a batch the board refuses as `TimeInPast` is counted the same way: the board
    /// interpolates across the gap. Any other refusal ends the stream with an error:
    /// [`BoardError::HeldMidStream`] when the board took a batch of this stream and then
    /// holds, or refuses a batch as too fast a bend (the host fell behind it);
    /// [`BoardError::FellBehind`] when it refuses the first batch as too fast a bend after
    /// points were skipped as late.
    /// `each_pump` runs after every pump (to drain telemetry into a log, show progress, or
    /// stop early by returning false, in which case the stream is cut short with `Hold`).
    pub fn stream(
        &mut self,
        targets: &[[f64; 2]],
        lead_ticks: u32,
        each_pump: impl FnMut(&mut Self) -> bool,
    ) -> Result<Streamed, BoardError> {
        self.stream_every(targets, 1, lead_ticks, each_pump)
    }

    /// [`Self::stream`] sending only every `every`-th target (and the last), so that the
    /// board interpolates linearly across the `every` ticks between two points: for a
    /// sinusoid of amplitude `A` and angular frequency `w` the interpolated target is off by
    /// at most `A w^2 (every / tick_hz)^2 / 8`. `every` 0 counts as 1. A batch spans at most
    /// `max(TRAJ_POINTS_MAX, every)` ticks, so motion frames follow each other at that
    /// interval however sparse the points (the watchdog, [`Self::watchdog_ms`], allows for it).
    pub fn stream_every(
        &mut self,
        targets: &[[f64; 2]],
        every: u32,
        lead_ticks: u32,
        mut each_pump: impl FnMut(&mut Self) -> bool,
    ) -> Result<Streamed, BoardError> {
        let every = every.max(1) as usize;
        let last = targets.len().saturating_sub(1);
        let first = self.board_tick().unwrap_or(0) + u64::from(lead_ticks);
        let mut done = Streamed {
            first,
            sent: 0,
            late: 0,
        };
        let mut batches: VecDeque<(u16, u64)> = VecDeque::new();
        // Whether the board took a batch of this stream, so that a hold it is in now is one
        // it came to while following this stream.
        let mut accepted = false;
        let mut next = 0usize;
        while next < targets.len() || !batches.is_empty() {
            let board_now = self.board_now().unwrap_or(first);
            // One way to the board: half a round trip of the board's ticks.
            let transit =
                self.timing.srtt_us().unwrap_or(0.0) * 0.5e-6 * self.timing.ticks_per_host_s();
            let arrival = board_now.saturating_add(transit.max(0.0) as u64);
            // The points queued past the last tick heard of bound what the board holds: an
            // estimate of its clock that runs ahead (a board that stalled, then caught up)
            // never overfills its queue.
            let heard = self.board_tick().unwrap_or(first).max(first) - first;
            let queued = |next: usize| (next as u64).saturating_sub(heard).div_ceil(every as u64);
            while next < targets.len()
                && first + next as u64 <= board_now + u64::from(lead_ticks)
                && queued(next) + (TRAJ_POINTS_MAX as u64) < SETPOINT_QUEUE_POINTS as u64
            {
                // Late points are skipped, never sent to be refused.
                let late_until = (arrival + 1)
                    .saturating_sub(first)
                    .min(targets.len() as u64);
                if (next as u64) < late_until {
                    let skip = late_until as usize - next;
                    done.late += skip as u64;
                    self.late_points += skip as u64;
                    next += skip;
                    continue;
                }
                let mut points: heapless::Vec<TrajPoint, TRAJ_POINTS_MAX> = heapless::Vec::new();
                let mut end = next;
                let span_end = next + TRAJ_POINTS_MAX.max(every);
                let chosen = targets
                    .iter()
                    .enumerate()
                    .skip(next)
                    .take_while(|(i, _)| *i < span_end)
                    .filter(|(i, _)| i % every == 0 || *i == last)
                    .take(TRAJ_POINTS_MAX);
                for (i, a) in chosen {
                    let p = TrajPoint {
                        tick: (first + i as u64) as u32,
                        ap_rad: a[0] as f32,
                        rl_rad: a[1] as f32,
                    };
                    if points.push(p).is_err() {
                        break;
                    }
                    end = i + 1;
                }
                let n = (end - next) as u64;
                next = end;
                let seq = self.send(&HostMsg::Trajectory { points })?;
                batches.push_back((seq, n));
                done.sent += n;
            }
            self.pump()?;
            while let Some(&(seq, n)) = batches.front() {
                match self.take_outcome(seq) {
                    None => break,
                    Some(Ok(())) => accepted = true,
                    Some(Err(NackReason::TimeInPast)) => {
                        done.late += n;
                        done.sent -= n.min(done.sent);
                        self.late_points += n;
                    }
                    // After a batch was taken, a bend-rate refusal means the board no longer
                    // measures from the stream's last point (the host checks its own
                    // trajectory's rate), even when its telemetry saying so was lost on a
                    // link that backed up.
                    Some(Err(reason))
                        if accepted
                            && (self.state == Some(BoardState::Holding)
                                || reason == NackReason::BendRateLimit) =>
                    {
                        return Err(BoardError::HeldMidStream { reason });
                    }
                    Some(Err(reason @ NackReason::BendRateLimit)) if done.late > 0 => {
                        return Err(BoardError::FellBehind {
                            late: done.late,
                            reason,
                        });
                    }
                    Some(Err(reason)) => {
                        return Err(BoardError::Refused {
                            what: "trajectory".to_owned(),
                            reason,
                        });
                    }
                }
                batches.pop_front();
            }
            if !each_pump(self) {
                self.request(HostMsg::Hold)?;
                return Ok(done);
            }
        }
        self.request(HostMsg::EndTrajectory)?;
        Ok(done)
    }

    /// Sends `Hold` if a trajectory is still open (for a host that is going away), waiting
    /// briefly for its answer; errors are ignored: the board's watchdog holds anyway.
    pub fn hold_if_moving(&mut self) {
        if self.motion_open {
            let _ = self.request_within(HostMsg::Hold, 300);
            self.motion_open = false;
        }
    }
}

impl<T: Transport> Drop for Board<T> {
    /// A host that goes away mid-motion (an error, a panic) holds the board first.
    fn drop(&mut self) {
        self.hold_if_moving();
    }
}

/// A session id unlikely to repeat across connections: wall-clock nanoseconds and the pid.
fn session_id() -> u32 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos() ^ (d.as_secs() as u32));
    nanos ^ std::process::id().rotate_left(16)
}
