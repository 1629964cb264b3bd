//! Reliable host -> board delivery: every host frame is applied at most once, in order, and
//! answered; the host retransmits until it has the answer.
//!
//! **Sessions.** A `Hello{session_id}` opens a session at its own sequence number `s`: the
//! board then expects `s + 1, s + 2, ...` (wrapping u16). A new host picks a new `session_id`
//! (so a board that kept running across hosts resynchronises), and a repeat of the same
//! `Hello` (same id and seq) is answered again without resetting anything. Frames before any
//! session are nacked with [`NackReason::HandshakeRequired`].
//!
//! **Board ([`ReliableReceiver`]).** A frame with the expected seq is applied once; the board
//! answers `Ack{seq}` or `Nack{seq, reason}` and remembers the answer for the last
//! [`HISTORY`] frames. A frame already applied (a retransmission whose answer was lost) is not
//! applied again: the remembered answer is sent again. A frame past the expected seq means one
//! was lost: the first such frame of a gap is answered `Nack{seq, OutOfOrder}`, the later ones
//! are dropped (counted) until the expected frame arrives (go-back-N, as Klipper does).
//!
//! **Host ([`ReliableSender`]).** Assigns sequence numbers, keeps up to [`WINDOW`] unanswered
//! frames as encoded bytes, and retransmits every unanswered frame from the oldest when the
//! oldest has waited for its answer longer than the retransmission timeout, or at once on an
//! `OutOfOrder` nack. A round whose retransmissions prove spurious (a frame answered twice)
//! doubles the timeout (up to [`RTO_MAX_US`]) until a frame sent only once is answered or the
//! host sets a new one from a fresh round-trip sample. Answers are per frame (not cumulative), so the reason of a nack is never
//! lost: a frame leaves the window only with its own answer. Since the window spans at most
//! `WINDOW <= HISTORY` sequence numbers, the board still remembers the answer of every frame
//! the host may retransmit.

use heapless::Vec;

use super::frame::{EncodeError, FrameError, FrameStats, MAX_FRAME, encode_frame};
use super::messages::{BoardMsg, Counters, HostMsg, NackReason};

/// Most host frames in flight (sent, not yet answered).
pub const WINDOW: usize = 8;
/// Answers the board remembers, to answer retransmissions of applied frames.
pub const HISTORY: usize = 16;
/// Longest retransmission timeout a sender backs off to (us).
pub const RTO_MAX_US: u64 = 2_000_000;

const _: () = assert!(WINDOW <= HISTORY);

/// Wrapping distance from `from` forward to `to`.
fn ahead(from: u16, to: u16) -> u16 {
    to.wrapping_sub(from)
}

/// True when `seq` lies in the half of the sequence space after `expected` (a gap).
fn is_ahead(expected: u16, seq: u16) -> bool {
    let d = ahead(expected, seq);
    d != 0 && d < 0x8000
}

// ---------------------------------------------------------------------------------------------
// Board side

/// What the board must do with a received frame.
// `Apply` holds a whole message (up to ~400 bytes); it is moved once, and boxing needs a heap.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Received {
    /// Apply `msg` (in this order: it is the next one), then send the answer that
    /// [`ReliableReceiver::complete`] returns. For `Hello`, check it ([`super::check_hello`])
    /// and answer `HelloAck` on success, or the nack from `complete(seq, Err(reason))`.
    Apply {
        /// The frame's sequence number.
        seq: u16,
        /// The message.
        msg: HostMsg,
    },
    /// Send this answer; there is nothing to apply.
    Reply(BoardMsg),
    /// Nothing to do: the frame was dropped (and counted).
    Ignore,
}

/// What the receiver has counted (wrapping).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ReceiverStats {
    /// Frames handed out to be applied.
    pub applied: u32,
    /// Frames received again after being applied (answered, not applied).
    pub duplicates: u32,
    /// Frames past the expected sequence number.
    pub out_of_order: u32,
    /// Nacks produced (gap, malformed, refused by the application, no session).
    pub nacks: u32,
    /// Sessions opened by a new `Hello`.
    pub sessions: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Answer {
    seq: u16,
    nack: Option<NackReason>,
}

impl Answer {
    fn to_msg(self) -> BoardMsg {
        match self.nack {
            None => BoardMsg::Ack { seq: self.seq },
            Some(reason) => BoardMsg::Nack {
                seq: self.seq,
                reason,
            },
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Session {
    id: u32,
    hello_seq: u16,
    expected: u16,
    gap_nacked: bool,
    history: [Option<Answer>; HISTORY],
}

impl Session {
    fn slot(&mut self, seq: u16) -> Option<&mut Option<Answer>> {
        self.history.get_mut(usize::from(seq) % HISTORY)
    }

    fn remember(&mut self, seq: u16, nack: Option<NackReason>) {
        if let Some(slot) = self.slot(seq) {
            *slot = Some(Answer { seq, nack });
        }
    }

    fn recall(&mut self, seq: u16) -> Option<Answer> {
        match self.slot(seq) {
            Some(Some(a)) if a.seq == seq => Some(*a),
            _ => None,
        }
    }
}

/// The board's end of the reliable link. Fixed size, no heap.
#[derive(Debug, Clone, Default)]
pub struct ReliableReceiver {
    session: Option<Session>,
    stats: ReceiverStats,
}

impl ReliableReceiver {
    /// A receiver with no session.
    pub const fn new() -> Self {
        Self {
            session: None,
            stats: ReceiverStats {
                applied: 0,
                duplicates: 0,
                out_of_order: 0,
                nacks: 0,
                sessions: 0,
            },
        }
    }

    /// What it has counted.
    pub fn stats(&self) -> &ReceiverStats {
        &self.stats
    }

    /// The open session's id, if any.
    pub fn session_id(&self) -> Option<u32> {
        self.session.map(|s| s.id)
    }

    /// The sequence number the next new frame must carry, if a session is open.
    pub fn expected(&self) -> Option<u16> {
        self.session.map(|s| s.expected)
    }

    /// The status counters from the frame decoder's and this receiver's counts.
    pub fn counters(&self, frames: &FrameStats) -> Counters {
        Counters {
            frames_ok: frames.frames_ok,
            crc_errors: frames.crc_errors,
            malformed: frames.malformed_total(),
            nacks: self.stats.nacks,
            duplicates: self.stats.duplicates,
            out_of_order: self.stats.out_of_order,
        }
    }

    fn nack(&mut self, seq: u16, reason: NackReason) -> Received {
        self.stats.nacks = self.stats.nacks.wrapping_add(1);
        Received::Reply(BoardMsg::Nack { seq, reason })
    }

    /// Takes the result of [`super::FrameDecoder::push_msg`]: frames with a trustworthy
    /// sequence number go to [`Self::receive`]; CRC, COBS and size errors are ignored here
    /// (the decoder counted them; the sender's timeout or the next gap recovers the frame).
    pub fn on_frame(&mut self, frame: Result<(u16, HostMsg), FrameError>) -> Received {
        match frame {
            Ok((seq, msg)) => self.receive(seq, Some(msg)),
            Err(FrameError::Malformed { seq }) => self.receive(seq, None),
            Err(_) => Received::Ignore,
        }
    }

    /// Takes a frame with a good CRC: its sequence number and its message (`None` if the
    /// payload did not parse).
    pub fn receive(&mut self, seq: u16, msg: Option<HostMsg>) -> Received {
        if let Some(HostMsg::Hello { session_id, .. }) = &msg {
            let id = *session_id;
            if let Some(s) = &self.session
                && s.id == id
                && s.hello_seq == seq
            {
                // The same Hello again (its answer was lost): answer again, reset nothing.
                self.stats.duplicates = self.stats.duplicates.wrapping_add(1);
                return self.apply(seq, msg);
            }
            let mut s = Session {
                id,
                hello_seq: seq,
                expected: seq.wrapping_add(1),
                gap_nacked: false,
                history: [None; HISTORY],
            };
            s.remember(seq, None);
            self.session = Some(s);
            self.stats.sessions = self.stats.sessions.wrapping_add(1);
            return self.apply(seq, msg);
        }
        let Some(s) = self.session.as_mut() else {
            let reason = if msg.is_some() {
                NackReason::HandshakeRequired
            } else {
                NackReason::Malformed
            };
            return self.nack(seq, reason);
        };
        if seq == s.expected {
            s.expected = seq.wrapping_add(1);
            s.gap_nacked = false;
            if msg.is_none() {
                s.remember(seq, Some(NackReason::Malformed));
                return self.nack(seq, NackReason::Malformed);
            }
            s.remember(seq, None);
            return self.apply(seq, msg);
        }
        if is_ahead(s.expected, seq) {
            self.stats.out_of_order = self.stats.out_of_order.wrapping_add(1);
            if s.gap_nacked {
                return Received::Ignore;
            }
            s.gap_nacked = true;
            return self.nack(seq, NackReason::OutOfOrder);
        }
        // Behind the expected seq: applied already.
        self.stats.duplicates = self.stats.duplicates.wrapping_add(1);
        match s.recall(seq) {
            Some(answer) => {
                if answer.nack.is_some() {
                    self.stats.nacks = self.stats.nacks.wrapping_add(1);
                }
                Received::Reply(answer.to_msg())
            }
            // Older than the history: no sender in this session can still wait for it.
            None => Received::Ignore,
        }
    }

    fn apply(&mut self, seq: u16, msg: Option<HostMsg>) -> Received {
        match msg {
            Some(msg) => {
                self.stats.applied = self.stats.applied.wrapping_add(1);
                Received::Apply { seq, msg }
            }
            None => Received::Ignore,
        }
    }

    /// Records the outcome of applying frame `seq` (handed out by [`Received::Apply`]) and
    /// returns the answer to send: `Ack{seq}` or `Nack{seq, reason}`. A refused `Hello` closes
    /// the session.
    pub fn complete(&mut self, seq: u16, outcome: Result<(), NackReason>) -> BoardMsg {
        let nack = outcome.err();
        if let Some(s) = self.session.as_mut() {
            if nack.is_some() && seq == s.hello_seq {
                self.session = None;
            } else {
                s.remember(seq, nack);
            }
        }
        if nack.is_some() {
            self.stats.nacks = self.stats.nacks.wrapping_add(1);
        }
        Answer { seq, nack }.to_msg()
    }
}

// ---------------------------------------------------------------------------------------------
// Host side

/// Why the sender refused to send.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SendError {
    /// [`WINDOW`] frames are waiting for their answers; poll and process answers first.
    WindowFull,
    /// No session: send `Hello` first.
    NoSession,
    /// The `Hello` is not answered yet; nothing else may be sent before.
    HandshakePending,
    /// The message could not be framed.
    Encode(EncodeError),
}

impl core::fmt::Display for SendError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::WindowFull => f.write_str("send window full"),
            Self::NoSession => f.write_str("no session: send Hello first"),
            Self::HandshakePending => f.write_str("waiting for the answer to Hello"),
            Self::Encode(e) => write!(f, "{e}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for SendError {}

/// The final answer to one host frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Outcome {
    /// The frame's sequence number.
    pub seq: u16,
    /// `Ok` if applied, else why it was refused (with no effect).
    pub result: Result<(), NackReason>,
}

/// What the sender has counted (wrapping).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SenderStats {
    /// Frames sent for the first time.
    pub sent: u32,
    /// Frames sent again.
    pub retransmissions: u32,
    /// Retransmission rounds started by a timeout.
    pub timeouts: u32,
    /// Retransmission rounds started by an `OutOfOrder` nack.
    pub gap_nacks: u32,
    /// Frames acked.
    pub acked: u32,
    /// Frames nacked (final answers other than `OutOfOrder`).
    pub nacked: u32,
    /// Answers for frames not in the window (already answered, or another session).
    pub stale_answers: u32,
}

#[derive(Debug, Clone)]
struct Slot {
    used: bool,
    seq: u16,
    sent_at_us: u64,
    /// Sent more than once.
    resent: bool,
    len: usize,
    bytes: [u8; MAX_FRAME],
}

impl Slot {
    const EMPTY: Self = Self {
        used: false,
        seq: 0,
        sent_at_us: 0,
        resent: false,
        len: 0,
        bytes: [0; MAX_FRAME],
    };

    fn frame(&self) -> &[u8] {
        self.bytes.get(..self.len).unwrap_or(&[])
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SessionState {
    None,
    Opening { id: u32, hello_seq: u16 },
    Open { id: u32 },
}

/// The host's end of the reliable link. Fixed size (about `WINDOW * MAX_FRAME` bytes), no heap.
#[derive(Debug, Clone)]
pub struct ReliableSender {
    slots: [Slot; WINDOW],
    next_seq: u16,
    /// Oldest unanswered seq, or `next_seq` when none.
    base: u16,
    session: SessionState,
    /// The timeout, backed off from `base_rto_us` by the spurious retransmissions since a
    /// frame sent once was answered.
    rto_us: u64,
    /// The timeout last set (us).
    base_rto_us: u64,
    /// Backed off since the last round of retransmissions began.
    backed_off: bool,
    /// Next seq to retransmit in a go-back-N round.
    resend_from: Option<u16>,
    stats: SenderStats,
}

impl ReliableSender {
    /// A sender with no session whose first frame gets sequence number `first_seq` and that
    /// retransmits after `rto_us` microseconds without an answer.
    pub fn new(first_seq: u16, rto_us: u64) -> Self {
        Self {
            slots: [Slot::EMPTY; WINDOW],
            next_seq: first_seq,
            base: first_seq,
            session: SessionState::None,
            rto_us,
            base_rto_us: rto_us,
            backed_off: false,
            resend_from: None,
            stats: SenderStats::default(),
        }
    }

    /// Changes the retransmission timeout (us), for a host that measures its link.
    pub fn set_rto_us(&mut self, rto_us: u64) {
        self.rto_us = rto_us;
        self.base_rto_us = rto_us;
    }

    /// What it has counted.
    pub fn stats(&self) -> &SenderStats {
        &self.stats
    }

    /// Frames sent and not answered yet.
    pub fn in_flight(&self) -> usize {
        self.slots.iter().filter(|s| s.used).count()
    }

    /// True when a `Hello` has been answered by `HelloAck` and no other `Hello` sent since.
    pub fn is_open(&self) -> bool {
        matches!(self.session, SessionState::Open { .. })
    }

    /// The sequence number the next sent frame gets.
    pub fn next_seq(&self) -> u16 {
        self.next_seq
    }

    fn slot_mut(&mut self, seq: u16) -> Option<&mut Slot> {
        self.slots.get_mut(usize::from(seq) % WINDOW)
    }

    fn slot(&self, seq: u16) -> Option<&Slot> {
        self.slots.get(usize::from(seq) % WINDOW)
    }

    fn is_in_flight(&self, seq: u16) -> bool {
        self.slot(seq).is_some_and(|s| s.used && s.seq == seq)
    }

    /// Frames `msg` with the next sequence number, keeps it for retransmission and returns
    /// `(seq, bytes to write now)`. A `Hello` opens a new session and abandons every frame of
    /// the previous one.
    pub fn send(&mut self, msg: &HostMsg, now_us: u64) -> Result<(u16, &[u8]), SendError> {
        let hello_id = match msg {
            HostMsg::Hello { session_id, .. } => Some(*session_id),
            _ => None,
        };
        match (hello_id, self.session) {
            (Some(_), _) => {
                for s in &mut self.slots {
                    s.used = false;
                }
                self.base = self.next_seq;
                self.resend_from = None;
            }
            (None, SessionState::None) => return Err(SendError::NoSession),
            (None, SessionState::Opening { .. }) => return Err(SendError::HandshakePending),
            (None, SessionState::Open { .. }) => {}
        }
        if usize::from(ahead(self.base, self.next_seq)) >= WINDOW {
            return Err(SendError::WindowFull);
        }
        let seq = self.next_seq;
        let slot = self.slot_mut(seq).ok_or(SendError::WindowFull)?;
        let len = encode_frame(seq, msg, &mut slot.bytes)
            .map_err(SendError::Encode)?
            .len();
        slot.used = true;
        slot.seq = seq;
        slot.sent_at_us = now_us;
        slot.resent = false;
        slot.len = len;
        if let Some(id) = hello_id {
            self.session = SessionState::Opening { id, hello_seq: seq };
        }
        self.next_seq = seq.wrapping_add(1);
        self.stats.sent = self.stats.sent.wrapping_add(1);
        let frame = self.slot(seq).map(Slot::frame).unwrap_or(&[]);
        Ok((seq, frame))
    }

    /// Takes one board message; returns the final answer to a host frame when `msg` is one.
    /// Status, telemetry and events give `None`, as do stale answers and `OutOfOrder` nacks
    /// (which start a retransmission round instead).
    pub fn on_board_msg(&mut self, msg: &BoardMsg) -> Option<Outcome> {
        match *msg {
            BoardMsg::HelloAck {
                protocol_version,
                schema_hash,
                session_id,
                ..
            } => match self.session {
                SessionState::Opening { id, hello_seq } if id == session_id => {
                    let result = super::check_hello(protocol_version, schema_hash);
                    self.session = match result {
                        Ok(()) => SessionState::Open { id },
                        Err(_) => SessionState::None,
                    };
                    self.finish(hello_seq, result)
                }
                _ => {
                    self.stats.stale_answers = self.stats.stale_answers.wrapping_add(1);
                    None
                }
            },
            BoardMsg::Ack { seq } => self.finish(seq, Ok(())),
            BoardMsg::Nack {
                seq,
                reason: NackReason::OutOfOrder,
            } => {
                if self.is_in_flight(seq) && self.resend_from.is_none() {
                    self.stats.gap_nacks = self.stats.gap_nacks.wrapping_add(1);
                    self.resend_from = Some(self.base);
                }
                None
            }
            BoardMsg::Nack { seq, reason } => self.finish(seq, Err(reason)),
            BoardMsg::Status(_) | BoardMsg::Telemetry(_) | BoardMsg::Event { .. } => None,
        }
    }

    fn finish(&mut self, seq: u16, result: Result<(), NackReason>) -> Option<Outcome> {
        if !self.is_in_flight(seq) {
            self.stats.stale_answers = self.stats.stale_answers.wrapping_add(1);
            // A second answer: a retransmission was spurious, the timeout shorter than the
            // round trip. Back off, once per round, until a frame sent once is answered or
            // `set_rto_us` gives a fresh estimate: a host that samples only frames sent once
            // (Karn's rule) gets no sample while every frame is retransmitted, and would
            // resend the whole window for ever, the link's queue growing. A timeout after a
            // lost frame, answered once, keeps the timeout.
            if !self.backed_off {
                self.backed_off = true;
                self.rto_us = self
                    .rto_us
                    .saturating_mul(2)
                    .min(RTO_MAX_US.max(self.rto_us));
            }
            return None;
        }
        if let Some(s) = self.slot_mut(seq) {
            s.used = false;
            // Answered within the timeout it was sent with: the back-off is over.
            if !s.resent {
                self.rto_us = self.base_rto_us;
            }
        }
        match self.session {
            SessionState::Opening { id, hello_seq } if hello_seq == seq => {
                // A plain Ack of the Hello also opens the session.
                self.session = match result {
                    Ok(()) => SessionState::Open { id },
                    Err(_) => SessionState::None,
                };
            }
            _ => {}
        }
        match result {
            Ok(()) => self.stats.acked = self.stats.acked.wrapping_add(1),
            Err(_) => self.stats.nacked = self.stats.nacked.wrapping_add(1),
        }
        while self.base != self.next_seq && !self.is_in_flight(self.base) {
            self.base = self.base.wrapping_add(1);
        }
        Some(Outcome { seq, result })
    }

    /// The next frame to write again at `now_us`, if any: call until `None`. A round of
    /// retransmissions (every unanswered frame, oldest first) starts when the oldest has gone
    /// unanswered for the timeout since it was last sent, or after an `OutOfOrder` nack.
    pub fn poll(&mut self, now_us: u64) -> Option<&[u8]> {
        if self.resend_from.is_none() && self.is_in_flight(self.base) {
            let due = self
                .slot(self.base)
                .is_some_and(|s| now_us.saturating_sub(s.sent_at_us) >= self.rto_us);
            if due {
                self.stats.timeouts = self.stats.timeouts.wrapping_add(1);
                self.resend_from = Some(self.base);
                self.backed_off = false;
            }
        }
        let mut seq = self.resend_from?;
        while seq != self.next_seq && !self.is_in_flight(seq) {
            seq = seq.wrapping_add(1);
        }
        if seq == self.next_seq {
            self.resend_from = None;
            return None;
        }
        let next = seq.wrapping_add(1);
        self.resend_from = (next != self.next_seq).then_some(next);
        self.stats.retransmissions = self.stats.retransmissions.wrapping_add(1);
        let slot = self.slot_mut(seq)?;
        slot.sent_at_us = now_us;
        slot.resent = true;
        Some(slot.frame())
    }

    /// Sequence numbers in flight, oldest first.
    pub fn unanswered(&self) -> Vec<u16, WINDOW> {
        let mut out = Vec::new();
        let mut seq = self.base;
        while seq != self.next_seq {
            if self.is_in_flight(seq) {
                let _ = out.push(seq);
            }
            seq = seq.wrapping_add(1);
        }
        out
    }
}

// ---------------------------------------------------------------------------------------------
// Lossy board -> host stream

/// Sequence numbers of the board's own frames (status, telemetry, events, answers).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SeqCounter {
    next: u16,
}

impl SeqCounter {
    /// Starts at 0.
    pub const fn new() -> Self {
        Self { next: 0 }
    }

    /// The next sequence number (wrapping).
    pub fn next_seq(&mut self) -> u16 {
        let s = self.next;
        self.next = s.wrapping_add(1);
        s
    }
}

/// Counts the frames missing from a lossy stream of sequence numbers (the host's view of the
/// board's frames).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GapCounter {
    last: Option<u16>,
    /// Frames received.
    pub received: u32,
    /// Sequence numbers skipped (frames lost).
    pub lost: u32,
    /// Frames at or before the last one seen (duplicated or reordered).
    pub late: u32,
}

impl GapCounter {
    /// Nothing seen yet.
    pub const fn new() -> Self {
        Self {
            last: None,
            received: 0,
            lost: 0,
            late: 0,
        }
    }

    /// Takes the next sequence number received; returns how many were skipped before it.
    pub fn observe(&mut self, seq: u16) -> u16 {
        self.received = self.received.wrapping_add(1);
        let Some(last) = self.last else {
            self.last = Some(seq);
            return 0;
        };
        if is_ahead(last, seq) {
            let skipped = ahead(last, seq) - 1;
            self.lost = self.lost.wrapping_add(u32::from(skipped));
            self.last = Some(seq);
            skipped
        } else {
            self.late = self.late.wrapping_add(1);
            0
        }
    }
}
