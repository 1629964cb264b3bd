//! The link to the host: frames in (decoder -> reliable receiver -> [`Firmware::apply`]) and
//! out (answers, events, telemetry, status), through one transmit buffer written to the link
//! once per tick.

use zeroslack_core::protocol::reliable::Received;
use zeroslack_core::protocol::{
    BoardMsg, EventKind, FrameDecoder, HostMsg, NackReason, PROTOCOL_VERSION, PerTendon,
    ReliableReceiver, SCHEMA_HASH, SeqCounter, StatusReport, Telemetry, encode_frame,
    encode_telemetry_frame, frame::EncodeError,
};

use crate::Firmware;
use crate::hal::Link;

/// Bytes of outgoing frames one tick may queue (answers, events, telemetry).
const TX_CAPACITY: usize = 4096;
/// Bytes decoded per tick at most: a 921,600-baud UART delivers 92 per ms, so this is five
/// times the line's rate and still takes a whole 32-point `Trajectory` batch (362 bytes) in
/// one tick, whatever burst a faster link (TCP to the simulated board, an emulated UART
/// without a baud rate) delivers at once.
const RX_BUDGET: usize = 512;

/// Bytes read from the link at a time.
const RX_CHUNK: usize = 256;

/// Bytes read from the link and not yet decoded: what follows a `Trajectory` batch in the
/// tick that applied one, or what exceeded the tick's [`RX_BUDGET`]. A tick applies at most
/// one batch, since each costs up to about 63,000 instructions on the Cortex-M4F and two in
/// one tick took it to 94,480, past the 84,000 of half a tick; the next batch waits here for
/// the next tick.
#[derive(Debug, Clone)]
struct RxCarry {
    buf: [u8; RX_CHUNK],
    start: usize,
    end: usize,
}

impl RxCarry {
    fn new() -> Self {
        Self {
            buf: [0; RX_CHUNK],
            start: 0,
            end: 0,
        }
    }

    fn len(&self) -> usize {
        self.end - self.start
    }

    /// Reads at most `max` bytes from `link` into the empty carry; how many.
    fn fill<L: Link>(&mut self, link: &mut L, max: usize) -> usize {
        let want = max.min(RX_CHUNK);
        let n = link
            .read(self.buf.get_mut(..want).unwrap_or(&mut []))
            .min(want);
        self.start = 0;
        self.end = n;
        n
    }

    /// The `k`-th byte not yet decoded.
    fn byte(&self, k: usize) -> u8 {
        self.buf.get(self.start + k).copied().unwrap_or(0)
    }

    /// Marks `k` more bytes decoded.
    fn consume(&mut self, k: usize) {
        self.start = (self.start + k).min(self.end);
        if self.start == self.end {
            self.start = 0;
            self.end = 0;
        }
    }
}

/// The frames queued for this tick's write to the link.
#[derive(Clone)]
struct TxBuffer {
    buf: [u8; TX_CAPACITY],
    len: usize,
}

impl core::fmt::Debug for TxBuffer {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "TxBuffer({} bytes)", self.len)
    }
}

impl TxBuffer {
    fn new() -> Self {
        Self {
            buf: [0; TX_CAPACITY],
            len: 0,
        }
    }

    /// The free space after the queued bytes.
    fn spare(&mut self) -> &mut [u8] {
        self.buf.get_mut(self.len..).unwrap_or(&mut [])
    }

    /// Counts `n` more bytes of [`Self::spare`] as queued.
    fn commit(&mut self, n: usize) {
        self.len = self.len.saturating_add(n).min(TX_CAPACITY);
    }

    fn as_slice(&self) -> &[u8] {
        self.buf.get(..self.len).unwrap_or(&[])
    }

    fn clear(&mut self) {
        self.len = 0;
    }
}

/// Both directions of the host link: the incoming frame decoder and reliable receiver, the
/// outgoing sequence numbers and transmit buffer, and the telemetry decimation.
#[derive(Debug, Clone)]
pub(crate) struct Comms {
    decoder: FrameDecoder,
    carry: RxCarry,
    receiver: ReliableReceiver,
    tx_seq: SeqCounter,
    tx: TxBuffer,
    tx_dropped: u32,
    /// Ticks left until the next telemetry frame (0: at the next tick).
    telemetry_countdown: u16,
}

impl Comms {
    pub(crate) fn new() -> Self {
        Self {
            decoder: FrameDecoder::new(),
            carry: RxCarry::new(),
            receiver: ReliableReceiver::new(),
            tx_seq: SeqCounter::new(),
            tx: TxBuffer::new(),
            tx_dropped: 0,
            telemetry_countdown: 0,
        }
    }

    /// Outgoing frames dropped because the link or the buffer was full.
    pub(crate) fn tx_dropped(&self) -> u32 {
        self.tx_dropped
    }

    /// Sends telemetry at the next tick (after a new configuration).
    pub(crate) fn restart_telemetry(&mut self) {
        self.telemetry_countdown = 0;
    }

    /// Whether this tick sends telemetry when every `every` ticks (0: never) is asked for.
    fn telemetry_due(&mut self, every: u16) -> bool {
        if every == 0 {
            return false;
        }
        if self.telemetry_countdown > 1 {
            self.telemetry_countdown -= 1;
            return false;
        }
        self.telemetry_countdown = every;
        true
    }

    fn send(&mut self, msg: &BoardMsg) {
        self.push_frame(|seq, buf| encode_frame(seq, msg, buf));
    }

    /// Queues the frame `encode` writes with the next sequence number.
    fn push_frame(
        &mut self,
        encode: impl for<'b> FnOnce(u16, &'b mut [u8]) -> Result<&'b [u8], EncodeError>,
    ) {
        // Straight into the transmit buffer: a frame that does not fit in what is left of it
        // is dropped (and counted), as a full UART FIFO would drop it.
        let seq = self.tx_seq.next_seq();
        match encode(seq, self.tx.spare()).map(<[u8]>::len) {
            Ok(n) => self.tx.commit(n),
            Err(_) => self.tx_dropped = self.tx_dropped.wrapping_add(1),
        }
    }

    /// Records the outcome of applying frame `seq` and returns its answer.
    pub(crate) fn complete(&mut self, seq: u16, outcome: Result<(), NackReason>) -> BoardMsg {
        self.receiver.complete(seq, outcome)
    }

    /// Writes this tick's frames to the link.
    pub(crate) fn flush<L: Link>(&mut self, link: &mut L) {
        let bytes = self.tx.as_slice();
        if !bytes.is_empty() {
            let n = link.write(bytes);
            if n < bytes.len() {
                self.tx_dropped = self.tx_dropped.wrapping_add(1);
            }
            self.tx.clear();
        }
    }
}

impl<const N: usize> Firmware<N> {
    pub(crate) fn send(&mut self, msg: &BoardMsg) {
        self.comms.send(msg);
    }

    pub(crate) fn event(&mut self, kind: EventKind) {
        self.send(&BoardMsg::Event {
            tick: self.now,
            kind,
        });
    }

    fn per_tendon(values: &[f64; N]) -> PerTendon<f32> {
        values.iter().map(|v| *v as f32).collect()
    }

    /// The per-tendon values `values` gives when the field is selected, else an empty list
    /// (see [`zeroslack_core::protocol::TelemetryFields`]).
    fn selected(on: bool, values: impl FnOnce() -> [f64; N]) -> PerTendon<f32> {
        if on {
            Self::per_tendon(&values())
        } else {
            PerTendon::new()
        }
    }

    /// Absolute motor positions `abs` (m) relative to each motor's zero, once engaged.
    fn relative(&self, abs: &[f64; N]) -> [f64; N] {
        match &self.engagement.offsets {
            Some(off) => {
                let mut r = *abs;
                for (v, o) in r.iter_mut().zip(off.iter()) {
                    *v -= o;
                }
                r
            }
            None => *abs,
        }
    }

    /// Queues this tick's telemetry frame, every `telemetry_every_ticks` ticks, with the
    /// selected `telemetry_fields`.
    pub(crate) fn send_telemetry(&mut self) {
        if !self.comms.telemetry_due(self.board.telemetry_every_ticks) {
            return;
        }
        let fields = self.board.telemetry_fields;
        let t = Telemetry {
            tick: self.now,
            desired_rad: self.desired.map(|v| v as f32),
            commanded_rad: self.commanded.map(|v| v as f32),
            motor_setpoint_m: Self::selected(fields.motor_setpoint, || {
                self.relative(&self.setpoints())
            }),
            motor_pos_m: Self::selected(fields.motor_pos, || self.relative(&self.positions())),
            motor_force_n: Self::selected(fields.motor_force, || self.tendons.map(|t| t.force)),
            tension_n: Self::selected(fields.tension, || self.tensions()),
            state: self.state,
        };
        self.comms
            .push_frame(|seq, buf| encode_telemetry_frame(seq, &t, buf));
    }

    /// The status report of this tick.
    pub fn status(&self) -> StatusReport {
        StatusReport {
            state: self.state,
            tick: self.now,
            motor_pos_m: Self::per_tendon(&self.relative(&self.positions())),
            motor_force_n: Self::per_tendon(&self.tendons.map(|t| t.force)),
            tension_n: Self::per_tendon(&self.tensions()),
            queue_depth: u16::try_from(self.queue.len()).unwrap_or(u16::MAX),
            counters: self.comms.receiver.counters(self.comms.decoder.stats()),
            fault: self.fault,
            catheter_attached: self.connector.attached,
            catheter_id: self.connector.id,
            pacing: self.pacing,
        }
    }

    /// Decodes what has arrived (at most [`RX_BUDGET`] bytes), applies every complete
    /// command and queues its answer, up to and including the first `Trajectory` batch (the
    /// bytes after it wait for the next tick, [`RxCarry`]); returns whether a batch was
    /// among them.
    pub(crate) fn receive<L: Link>(&mut self, link: &mut L) -> bool {
        let mut budget = RX_BUDGET;
        while budget > 0 {
            if self.comms.carry.len() == 0 && self.comms.carry.fill(link, budget) == 0 {
                break;
            }
            let n = self.comms.carry.len().min(budget);
            budget -= n;
            for k in 0..n {
                let b = self.comms.carry.byte(k);
                if self.decode(b) {
                    self.comms.carry.consume(k + 1);
                    return true;
                }
            }
            self.comms.carry.consume(n);
        }
        false
    }

    /// Feeds one byte to the decoder and applies the command it completes; whether that was
    /// a `Trajectory` batch.
    fn decode(&mut self, b: u8) -> bool {
        let Some(frame) = self.comms.decoder.push_msg::<HostMsg>(b) else {
            return false;
        };
        // Frames apply in order and a staged load's answer comes first.
        self.finish_calibration_load();
        match self.comms.receiver.on_frame(frame) {
            Received::Apply { seq, msg } => {
                let batch = matches!(msg, HostMsg::Trajectory { .. });
                let outcome = self.apply(seq, &msg);
                if outcome != Ok(true) {
                    let outcome = outcome.map(|_| ());
                    let answer = self.comms.complete(seq, outcome);
                    self.answer(&msg, outcome.is_ok(), &answer);
                }
                batch
            }
            Received::Reply(answer) => {
                self.send(&answer);
                false
            }
            Received::Ignore => false,
        }
    }

    /// Sends the answer to `msg`; a `Hello` accepted is answered with the handshake, a
    /// `GetStatus` with the answer and the status report.
    fn answer(&mut self, msg: &HostMsg, accepted: bool, answer: &BoardMsg) {
        match (msg, accepted) {
            (HostMsg::Hello { session_id, .. }, true) => {
                let ack = BoardMsg::HelloAck {
                    protocol_version: PROTOCOL_VERSION,
                    schema_hash: SCHEMA_HASH,
                    session_id: *session_id,
                    tendons: N as u8,
                    tick_hz: self.cfg.tick_hz,
                };
                self.send(&ack);
            }
            (HostMsg::GetStatus, true) => {
                self.send(answer);
                let status = BoardMsg::Status(self.status());
                self.send(&status);
            }
            _ => self.send(answer),
        }
    }
}
