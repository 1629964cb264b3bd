//! The motor board's firmware loop, written as it runs on the microcontroller: no heap, no
//! panics, generic over the [`crate::hal`] traits, one call of [`Firmware::tick`] per control
//! tick (1 kHz by default).
//!
//! Every tick: read the link (frames -> reliable receiver -> commands), read the motors,
//! advance the state machine (which calls the core's control step while tracking), check the
//! guards, command the motors, and send answers, events and telemetry.
//!
//! ```text
//! boot -> idle -> engaging -> pretensioning -> ready -> tracking <-> holding
//!   any -> fault (latched; clear-fault leaves it once the cause is gone)
//!   ready | tracking | holding -> stopping (ramp to straight, tmin) -> stopped
//! ```
//!
//! `Engage` runs engaging and, under zero-slack drive, pretensioning right after it;
//! `Pretension` repeats pretensioning from a straight, stopped or ready catheter. Under the
//! knob-style drive there is no pretension: the zero of each motor is its contact position.
//!
//! Rules the tests pin down:
//! - A trajectory batch is checked whole before anything is queued: every point finite
//!   (`NonFiniteTarget`), inside the bending envelope (`OutOfEnvelope`), with a tension
//!   allocation in `[tmin, tmax]` whose absolute motor setpoints stay in `[0, stroke]`
//!   (`Infeasible`), after the present tick and, while tracking, after the last queued point
//!   (`TimeInPast`), and fitting in the queue (`QueueFull`). A refused batch changes nothing.
//!   An empty batch while tracking only resets the watchdog (a keep-alive).
//! - `Hold` (or an underrun, reported as `Underrun`, or the watchdog, reported as
//!   `WatchdogHold`) drops the queue and holds the present target; `EndTrajectory` makes the
//!   end of the queue a hold without an underrun and rests the watchdog until the next batch.
//! - `Stop` from ready, tracking or holding ramps the bend to straight (quintic, `stop_ramp_s`)
//!   so the tensions fall smoothly to `tmin`; from boot, idle, engaging or pretensioning it
//!   stops the rods where they are (pretensioning keeps the contacts found).
//! - A fault holds every motor where it is. `ClearFault` is refused (`Faulted`) while any
//!   instantaneous guard still fails; accepted, it leads to holding when engaged and taut,
//!   to stopped when engaged but not taut (then `Pretension`), else to idle.
//! - `LoadCalibration` only while the catheter is straight (idle, ready, stopped, or holding
//!   straight): a new calibration moves the motors for the same bend. `Configure` never while
//!   moving; the drive mode only before engaging.
//! - No driver ever gets a non-finite setpoint, whatever the encoders read.

mod config;
mod guards;
mod queue;

pub use config::FirmwareConfig;
pub use queue::{QUEUE_CAPACITY, SetpointQueue};

use zeroslack_core::control::{ConfigError, ControlStep};
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{
    BoardConfig, BoardMsg, BoardState, DriveMode, EventKind, FaultKind, FrameDecoder, HostMsg,
    NackReason, PROTOCOL_VERSION, PerTendon, ReliableReceiver, SCHEMA_HASH, SeqCounter,
    StatusReport, Telemetry, TrajPoint, WireCalibration, check_hello, encode_frame,
    encode_telemetry_frame, frame::EncodeError,
};
use zeroslack_core::trajectory::smoothstep5;

use crate::hal::{Clock, Link, Motors};
use guards::Guards;
use queue::{Sample, tick_before};

/// Bytes of outgoing frames one tick may queue (answers, events, telemetry).
const TX_CAPACITY: usize = 4096;
/// Bytes read from the link per tick at most (a 1 Mbit/s UART delivers ~100 per ms).
const RX_BUDGET: usize = 2048;

/// Progress of the engaging and pretensioning procedures.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Procedure<const N: usize> {
    start_tick: u32,
    start_pos: [f64; N],
    dip_seen: [bool; N],
    contact: [Option<f64>; N],
    settled: [u32; N],
}

impl<const N: usize> Procedure<N> {
    fn new(tick: u32, pos: [f64; N]) -> Self {
        Self {
            start_tick: tick,
            start_pos: pos,
            dip_seen: [false; N],
            contact: [None; N],
            settled: [0; N],
        }
    }
}

/// The ramp of `Stop`: from `from` (rad) at `start` to straight over `ticks`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Ramp {
    start: u32,
    ticks: u32,
    from: [f64; 2],
}

/// The board firmware for `N` tendons.
#[derive(Debug, Clone)]
pub struct Firmware<const N: usize = 4> {
    cfg: FirmwareConfig,
    /// The tick (s): `1 / cfg.tick_hz`.
    tick_s: f64,
    /// The force filter's gain per tick: `min(tick_s / 10 ms, 1)`.
    force_alpha: f64,
    board: BoardConfig,
    cal: CatheterParams<N>,
    cal_checksum: u32,
    control: ControlStep<N>,
    state: BoardState,
    fault: Option<FaultKind>,
    decoder: FrameDecoder,
    receiver: ReliableReceiver,
    tx_seq: SeqCounter,
    tx: TxBuffer,
    tx_dropped: u32,
    queue: SetpointQueue,
    end_of_stream: bool,
    last_motion_tick: u32,
    /// Desired angles `[ap, rl]` (rad) of the present target.
    desired: [f64; 2],
    commanded: [f64; 2],
    /// Absolute motor setpoints (m along the stroke).
    setpoints: [f64; N],
    /// Absolute motor setpoints (m) last sent to the drivers (always finite).
    sent: [f64; N],
    /// Absolute motor position of each motor's zero (the model's zero-tension contact).
    offsets: Option<[f64; N]>,
    /// Motor positions where every tendon was proven taut at `tmin`.
    taut: Option<[f64; N]>,
    /// The `tmin` (N) of the calibration in use when `taut` was measured.
    taut_tmin: f64,
    procedure: Procedure<N>,
    ramp: Ramp,
    guards: Guards<N>,
    now: u32,
    pos: [f64; N],
    /// Low-passed motor forces (N).
    force: [f64; N],
    force_raw: [f64; N],
    booted: bool,
    telemetry_countdown: u16,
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

impl<const N: usize> Firmware<N> {
    /// Firmware with calibration `cal` and constants `cfg`, in state boot.
    pub fn new(cal: CatheterParams<N>, cfg: FirmwareConfig) -> Result<Self, ConfigError> {
        let control = ControlStep::new(cal, &cfg.boot_config.compensator)?;
        let checksum = WireCalibration::from_params(&cal).checksum().unwrap_or(0);
        let tick_s = 1.0 / f64::from(cfg.tick_hz.max(1));
        Ok(Self {
            cfg,
            tick_s,
            force_alpha: (tick_s / 0.010).min(1.0),
            board: cfg.boot_config,
            cal,
            cal_checksum: checksum,
            control,
            state: BoardState::Boot,
            fault: None,
            decoder: FrameDecoder::new(),
            receiver: ReliableReceiver::new(),
            tx_seq: SeqCounter::new(),
            tx: TxBuffer::new(),
            tx_dropped: 0,
            queue: SetpointQueue::new(0, [0.0; 2]),
            end_of_stream: false,
            last_motion_tick: 0,
            desired: [0.0; 2],
            commanded: [0.0; 2],
            setpoints: [0.0; N],
            sent: [0.0; N],
            offsets: None,
            taut: None,
            taut_tmin: 0.0,
            procedure: Procedure::new(0, [0.0; N]),
            ramp: Ramp {
                start: 0,
                ticks: 1,
                from: [0.0; 2],
            },
            guards: Guards::new(),
            now: 0,
            pos: [0.0; N],
            force: [0.0; N],
            force_raw: [0.0; N],
            booted: false,
            telemetry_countdown: 0,
        })
    }

    /// Present state.
    pub fn state(&self) -> BoardState {
        self.state
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<FaultKind> {
        self.fault
    }

    /// The calibration in use.
    pub fn calibration(&self) -> &CatheterParams<N> {
        &self.cal
    }

    /// The run-time configuration in use.
    pub fn board_config(&self) -> &BoardConfig {
        &self.board
    }

    /// Absolute motor setpoints (m) commanded at the last tick.
    pub fn setpoints(&self) -> &[f64; N] {
        &self.setpoints
    }

    /// Each motor's zero (m): the model's zero-tension contact, once engaged.
    pub fn offsets(&self) -> Option<&[f64; N]> {
        self.offsets.as_ref()
    }

    /// Desired and commanded angles `[ap, rl]` (rad) of the last tick.
    pub fn target(&self) -> ([f64; 2], [f64; 2]) {
        (self.desired, self.commanded)
    }

    /// The setpoint queue (the points waiting, oldest first, for tests and displays).
    pub fn queue(&self) -> &SetpointQueue {
        &self.queue
    }

    /// Trajectory points waiting.
    pub fn queue_depth(&self) -> usize {
        self.queue.len()
    }

    /// Outgoing bytes dropped because the link or the buffer was full.
    pub fn tx_dropped(&self) -> u32 {
        self.tx_dropped
    }

    fn dt(&self) -> f64 {
        self.tick_s
    }

    /// Tension estimates (N): the spool ratio times the filtered motor forces.
    fn tensions(&self) -> [f64; N] {
        self.force.map(|f| f * self.cal.spool_ratio)
    }

    /// One control tick.
    pub fn tick<M: Motors<N>, C: Clock, L: Link>(
        &mut self,
        motors: &mut M,
        clock: &C,
        link: &mut L,
    ) {
        self.now = clock.ticks();
        self.pos = motors.positions();
        self.force_raw = motors.forces();
        if !self.booted {
            self.booted = true;
            self.force = self.force_raw.map(|f| if f.is_finite() { f } else { 0.0 });
            self.sent = self.pos.map(|p| if p.is_finite() { p } else { 0.0 });
            self.setpoints = self.sent;
            self.hold_here();
            motors.set_enabled(true);
            self.transition(BoardState::Idle);
        }
        // First-order low pass with a 10 ms time constant at 1 kHz.
        let alpha = self.force_alpha;
        for (f, raw) in self.force.iter_mut().zip(self.force_raw.iter()) {
            if raw.is_finite() {
                *f += alpha * (raw - *f);
            }
        }
        self.receive(link);
        self.advance();
        self.check_guards();
        // Never a non-finite setpoint to a driver: a motor whose setpoint is not finite (the
        // guards latched a fault for it) keeps the last one sent.
        for (sp, last) in self.setpoints.iter_mut().zip(self.sent.iter_mut()) {
            if sp.is_finite() {
                *last = *sp;
            } else {
                *sp = *last;
            }
        }
        motors.set_positions(&self.setpoints);
        self.send_telemetry();
        self.flush(link);
    }

    // ---------------------------------------------------------------- outgoing messages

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

    fn event(&mut self, kind: EventKind) {
        self.send(&BoardMsg::Event {
            tick: self.now,
            kind,
        });
    }

    fn flush<L: Link>(&mut self, link: &mut L) {
        let bytes = self.tx.as_slice();
        if !bytes.is_empty() {
            let n = link.write(bytes);
            if n < bytes.len() {
                self.tx_dropped = self.tx_dropped.wrapping_add(1);
            }
            self.tx.clear();
        }
    }

    fn per_tendon(values: &[f64; N]) -> PerTendon<f32> {
        values.iter().map(|v| *v as f32).collect()
    }

    fn relative(&self, abs: &[f64; N]) -> [f64; N] {
        match &self.offsets {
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

    fn send_telemetry(&mut self) {
        let every = self.board.telemetry_every_ticks;
        if every == 0 {
            return;
        }
        if self.telemetry_countdown > 1 {
            self.telemetry_countdown -= 1;
            return;
        }
        self.telemetry_countdown = every;
        let t = Telemetry {
            tick: self.now,
            desired_rad: self.desired.map(|v| v as f32),
            commanded_rad: self.commanded.map(|v| v as f32),
            motor_setpoint_m: Self::per_tendon(&self.relative(&self.setpoints)),
            motor_pos_m: Self::per_tendon(&self.relative(&self.pos)),
            motor_force_n: Self::per_tendon(&self.force),
            tension_n: Self::per_tendon(&self.tensions()),
            state: self.state,
        };
        self.push_frame(|seq, buf| encode_telemetry_frame(seq, &t, buf));
    }

    /// The status report of this tick.
    pub fn status(&self) -> StatusReport {
        StatusReport {
            state: self.state,
            tick: self.now,
            motor_pos_m: Self::per_tendon(&self.relative(&self.pos)),
            motor_force_n: Self::per_tendon(&self.force),
            tension_n: Self::per_tendon(&self.tensions()),
            queue_depth: u16::try_from(self.queue.len()).unwrap_or(u16::MAX),
            counters: self.receiver.counters(self.decoder.stats()),
            fault: self.fault,
        }
    }

    // ---------------------------------------------------------------- incoming messages

    fn receive<L: Link>(&mut self, link: &mut L) {
        let mut buf = [0u8; 256];
        let mut budget = RX_BUDGET;
        while budget > 0 {
            let want = budget.min(buf.len());
            let n = link.read(buf.get_mut(..want).unwrap_or(&mut []));
            if n == 0 {
                break;
            }
            budget = budget.saturating_sub(n);
            for &b in buf.get(..n).unwrap_or(&[]) {
                let Some(frame) = self.decoder.push_msg::<HostMsg>(b) else {
                    continue;
                };
                match self.receiver.on_frame(frame) {
                    zeroslack_core::protocol::reliable::Received::Apply { seq, msg } => {
                        let outcome = self.apply(&msg);
                        let answer = self.receiver.complete(seq, outcome);
                        match (&msg, outcome) {
                            (HostMsg::Hello { session_id, .. }, Ok(())) => {
                                let ack = BoardMsg::HelloAck {
                                    protocol_version: PROTOCOL_VERSION,
                                    schema_hash: SCHEMA_HASH,
                                    session_id: *session_id,
                                    tendons: N as u8,
                                    tick_hz: self.cfg.tick_hz,
                                };
                                self.send(&ack);
                            }
                            (HostMsg::GetStatus, Ok(())) => {
                                self.send(&answer);
                                let status = BoardMsg::Status(self.status());
                                self.send(&status);
                            }
                            _ => self.send(&answer),
                        }
                    }
                    zeroslack_core::protocol::reliable::Received::Reply(answer) => {
                        self.send(&answer)
                    }
                    zeroslack_core::protocol::reliable::Received::Ignore => {}
                }
            }
        }
    }

    /// Applies one host message; `Err` means it changed nothing.
    fn apply(&mut self, msg: &HostMsg) -> Result<(), NackReason> {
        use BoardState as S;
        match msg {
            HostMsg::Hello {
                protocol_version,
                schema_hash,
                ..
            } => check_hello(*protocol_version, *schema_hash),
            HostMsg::GetStatus => Ok(()),
            HostMsg::ClearFault => self.clear_fault(),
            _ if self.state == S::Fault => Err(NackReason::Faulted),
            HostMsg::Engage => match self.state {
                S::Idle | S::Stopped if self.offsets.is_none() => {
                    self.procedure = Procedure::new(self.now, self.pos);
                    self.transition(S::Engaging);
                    Ok(())
                }
                _ => Err(NackReason::WrongState),
            },
            HostMsg::Pretension => match (self.state, self.board.drive) {
                (S::Engaging, DriveMode::ZeroSlack) => Ok(()),
                (S::Ready | S::Stopped | S::Holding, DriveMode::ZeroSlack)
                    if self.offsets.is_some() && self.is_straight() =>
                {
                    self.begin_pretension();
                    Ok(())
                }
                _ => Err(NackReason::WrongState),
            },
            HostMsg::Trajectory { points } => self.accept_points(points),
            HostMsg::EndTrajectory => match self.state {
                S::Tracking | S::Holding | S::Ready => {
                    self.end_of_stream = true;
                    Ok(())
                }
                _ => Err(NackReason::WrongState),
            },
            HostMsg::Hold => match self.state {
                S::Tracking | S::Stopping => {
                    self.hold();
                    Ok(())
                }
                S::Ready | S::Holding => Ok(()),
                _ => Err(NackReason::WrongState),
            },
            HostMsg::Stop => {
                match self.state {
                    S::Ready | S::Tracking | S::Holding => {
                        self.queue.clear(self.now, self.desired);
                        self.ramp = Ramp {
                            start: self.now,
                            ticks: ((self.cfg.stop_ramp_s * f64::from(self.cfg.tick_hz)) as u32)
                                .max(1),
                            from: self.desired,
                        };
                        self.transition(S::Stopping);
                    }
                    S::Boot | S::Idle | S::Engaging | S::Pretensioning => {
                        // Stop where the rods are. Pretensioning keeps the contacts found
                        // (so `Pretension` resumes); engaging forgets its partial search.
                        self.hold_here();
                        if self.state == S::Engaging {
                            self.offsets = None;
                        }
                        self.transition(S::Stopped);
                    }
                    S::Stopping | S::Stopped | S::Fault => {}
                }
                Ok(())
            }
            // A new calibration moves the motors for the same bend: only while straight.
            HostMsg::LoadCalibration { cal, checksum } => match self.state {
                S::Idle | S::Ready | S::Stopped | S::Boot => self.load_calibration(cal, *checksum),
                S::Holding if self.is_straight() => self.load_calibration(cal, *checksum),
                _ => Err(NackReason::WrongState),
            },
            HostMsg::Configure(board) => self.configure(board),
        }
    }

    fn is_straight(&self) -> bool {
        self.desired[0].abs() < 1e-9 && self.desired[1].abs() < 1e-9
    }

    fn accept_points(&mut self, points: &[TrajPoint]) -> Result<(), NackReason> {
        use BoardState as S;
        if !matches!(self.state, S::Ready | S::Tracking | S::Holding) {
            return Err(NackReason::WrongState);
        }
        // The batch is checked whole before anything is queued. Every point must lie after
        // the present tick and, while tracking, after the last queued point.
        let tracking = self.state == S::Tracking;
        let mut prev = if tracking && tick_before(self.now, self.queue.last_tick()) {
            self.queue.last_tick()
        } else {
            self.now
        };
        for p in points {
            let a = [f64::from(p.ap_rad), f64::from(p.rl_rad)];
            if !(a[0].is_finite() && a[1].is_finite()) {
                return Err(NackReason::NonFiniteTarget);
            }
            self.control
                .check_target(a)
                .map_err(|_| NackReason::OutOfEnvelope)?;
            if !self.reachable(a) {
                return Err(NackReason::Infeasible);
            }
            if !tick_before(prev, p.tick) {
                return Err(NackReason::TimeInPast);
            }
            prev = p.tick;
        }
        if points.len() > self.queue.room() {
            return Err(NackReason::QueueFull);
        }
        if !tracking {
            self.queue.clear(self.now, self.desired);
            self.end_of_stream = false;
        }
        if !self.queue.extend(points) {
            return Err(NackReason::QueueFull);
        }
        self.last_motion_tick = self.now;
        if !tracking && !points.is_empty() {
            self.transition(S::Tracking);
        }
        Ok(())
    }

    /// Whether the bend `a` (rad), uncompensated, has a tension allocation within
    /// `[tmin, tmax]` whose absolute motor setpoints (offset + relative) lie in the stroke
    /// `[0, stroke]` (zero-slack drive); under the knob drive, whether the pair motion stays
    /// in the stroke.
    fn reachable(&self, a: [f64; 2]) -> bool {
        let off = self.offsets.unwrap_or([0.0; N]);
        let stroke = self.cal.stroke;
        let in_stroke = |x: f64| (0.0..=stroke).contains(&x);
        match self.board.drive {
            DriveMode::ZeroSlack => match self.control.plan(a, a) {
                Ok(sp) => sp
                    .motor
                    .iter()
                    .zip(off.iter())
                    .all(|(m, o)| in_stroke(m + o)),
                Err(_) => false,
            },
            DriveMode::Knob => {
                let ratio = self.cal.spool_ratio;
                self.cal
                    .moment_arms()
                    .iter()
                    .zip(off.iter())
                    .all(|(arm, o)| in_stroke(o + ratio * (arm[0] * a[0] + arm[1] * a[1])))
            }
        }
    }

    fn clear_fault(&mut self) -> Result<(), NackReason> {
        if self.state != BoardState::Fault {
            return Ok(());
        }
        // The cause must be gone: every instantaneous guard passes on present readings.
        self.hold_here();
        if let Some(kind) = self.instant_violation() {
            self.fault = Some(kind);
            return Err(NackReason::Faulted);
        }
        self.fault = None;
        self.guards = Guards::new();
        self.control.reset();
        self.event(EventKind::FaultCleared);
        // Back to holding only where tracking was allowed (engaged and, under zero-slack
        // drive, proven taut); engaged but not taut: stopped, whence `Pretension`; else idle.
        let engaged = match self.board.drive {
            DriveMode::ZeroSlack => self.taut.is_some() && self.offsets.is_some(),
            DriveMode::Knob => self.offsets.is_some(),
        };
        self.queue.clear(self.now, self.desired);
        self.end_of_stream = false;
        if engaged {
            self.transition(BoardState::Holding);
        } else if self.offsets.is_some() {
            self.transition(BoardState::Stopped);
        } else {
            self.transition(BoardState::Idle);
        }
        Ok(())
    }

    fn load_calibration(&mut self, cal: &WireCalibration, checksum: u32) -> Result<(), NackReason> {
        if !cal.verify(checksum) {
            return Err(NackReason::BadChecksum);
        }
        let params = cal
            .to_params::<N>()
            .map_err(|_| NackReason::BadCalibration)?;
        let control = ControlStep::new(params, &self.board.compensator)
            .map_err(|_| NackReason::BadCalibration)?;
        let offsets = match (self.board.drive, self.taut) {
            (DriveMode::ZeroSlack, Some(taut)) => Some(
                Self::offsets_from_taut(&control, &taut, self.taut_tmin)
                    .ok_or(NackReason::BadCalibration)?,
            ),
            _ => self.offsets,
        };
        self.cal = params;
        self.cal_checksum = checksum;
        self.control = control;
        self.offsets = offsets;
        self.event(EventKind::CalibrationLoaded { checksum });
        Ok(())
    }

    fn configure(&mut self, board: &BoardConfig) -> Result<(), NackReason> {
        use BoardState as S;
        if matches!(
            self.state,
            S::Tracking | S::Stopping | S::Engaging | S::Pretensioning
        ) {
            return Err(NackReason::WrongState);
        }
        if board.drive != self.board.drive && !matches!(self.state, S::Idle | S::Boot) {
            return Err(NackReason::WrongState);
        }
        let control = ControlStep::new(self.cal, &board.compensator)
            .map_err(|_| NackReason::BadCalibration)?;
        self.control = control;
        self.board = *board;
        self.telemetry_countdown = 0;
        self.event(EventKind::Configured);
        Ok(())
    }

    // ---------------------------------------------------------------- state machine

    /// Commands every motor to stay where it is; a motor whose encoder reads NaN or
    /// infinity keeps its previous setpoint (never a non-finite setpoint to a driver).
    fn hold_here(&mut self) {
        for (sp, p) in self.setpoints.iter_mut().zip(self.pos.iter()) {
            if p.is_finite() {
                *sp = *p;
            }
        }
    }

    fn transition(&mut self, to: BoardState) {
        if to != self.state {
            let from = self.state;
            self.state = to;
            self.event(EventKind::StateChanged { from, to });
        }
    }

    fn latch(&mut self, kind: FaultKind) {
        if self.state == BoardState::Fault {
            return;
        }
        self.fault = Some(kind);
        self.hold_here();
        self.queue.clear(self.now, self.desired);
        self.event(EventKind::Fault(kind));
        self.transition(BoardState::Fault);
    }

    fn hold(&mut self) {
        self.queue.clear(self.now, self.desired);
        self.end_of_stream = false;
        self.transition(BoardState::Holding);
    }

    fn begin_pretension(&mut self) {
        self.procedure = Procedure::new(self.now, self.pos);
        self.hold_here();
        self.transition(BoardState::Pretensioning);
    }

    /// Each motor's zero-tension position (m): the taut position `taut` (m), where every
    /// tendon carried `tmin` (N), less the motor travel that stretches the tendons to `tmin`
    /// under `control`'s model: `offset = taut - ratio * G * [tmin; N]` (eq 2).
    fn offsets_from_taut(control: &ControlStep<N>, taut: &[f64; N], tmin: f64) -> Option<[f64; N]> {
        let model = control.model();
        let stretch = model.tendon_displacement(&[tmin; N]).ok()?;
        let motor = model.motor_from_tendon(&stretch);
        let mut off = *taut;
        for (o, m) in off.iter_mut().zip(motor.iter()) {
            *o -= m;
        }
        off.iter().all(|o| o.is_finite()).then_some(off)
    }

    fn advance(&mut self) {
        use BoardState as S;
        match self.state {
            S::Engaging => self.engage_step(),
            S::Pretensioning => self.pretension_step(),
            S::Tracking => self.track_step(),
            S::Stopping => self.stop_step(),
            S::Boot | S::Idle | S::Ready | S::Holding | S::Stopped | S::Fault => {}
        }
    }

    fn engage_step(&mut self) {
        let step = self.cfg.engage_speed_m_per_s * self.dt();
        let dip = self.cfg.contact_dip_n;
        let p = &mut self.procedure;
        let mut failed = None;
        for (i, ((((sp, pos), f), seen), contact)) in self
            .setpoints
            .iter_mut()
            .zip(self.pos.iter())
            .zip(self.force_raw.iter())
            .zip(p.dip_seen.iter_mut())
            .zip(p.contact.iter_mut())
            .enumerate()
        {
            if contact.is_some() {
                continue;
            }
            // The magnets' snap-in pulls the rod ahead: the driver's force dips negative, then
            // recovers once the rod has latched onto the anchor.
            if *f < -dip {
                *seen = true;
            } else if *seen && *f > -0.5 * dip {
                *contact = Some(*pos);
                *sp = *pos;
                continue;
            }
            let start = p.start_pos.get(i).copied().unwrap_or(0.0);
            if *sp - start > self.cfg.engage_travel_m {
                failed = Some(i as u8);
            } else {
                *sp += step;
            }
        }
        if let Some(motor) = failed {
            self.latch(FaultKind::EngageFailed { motor });
            return;
        }
        if self.procedure.contact.iter().all(Option::is_some) {
            let contact = self.procedure.contact.map(|c| c.unwrap_or(0.0));
            match self.board.drive {
                DriveMode::Knob => {
                    self.offsets = Some(contact);
                    self.taut = None;
                    self.desired = [0.0; 2];
                    self.commanded = [0.0; 2];
                    self.transition(BoardState::Ready);
                }
                DriveMode::ZeroSlack => {
                    self.offsets = Some(contact);
                    self.begin_pretension();
                }
            }
        }
    }

    fn pretension_step(&mut self) {
        let dt = self.dt();
        let tmin = self.cal.tmin;
        let ratio = self.cal.spool_ratio;
        let band = self.cfg.pretension_tolerance * tmin.max(1e-3);
        let vmax = self.cfg.pretension_speed_m_per_s;
        let gain = self.cfg.pretension_gain_m_per_s_per_n;
        for ((sp, f), settled) in self
            .setpoints
            .iter_mut()
            .zip(self.force.iter())
            .zip(self.procedure.settled.iter_mut())
        {
            let err = tmin - f * ratio;
            *sp += (gain * err).clamp(-vmax, vmax) * dt;
            *settled = if err.abs() <= band {
                settled.saturating_add(1)
            } else {
                0
            };
        }
        if self
            .procedure
            .settled
            .iter()
            .all(|s| *s >= self.cfg.pretension_settle_ticks)
        {
            let taut = self.pos;
            match Self::offsets_from_taut(&self.control, &taut, tmin) {
                Some(off) => {
                    self.taut = Some(taut);
                    self.taut_tmin = tmin;
                    self.offsets = Some(off);
                    self.setpoints = taut;
                    self.desired = [0.0; 2];
                    self.commanded = [0.0; 2];
                    self.control.reset();
                    self.transition(BoardState::Ready);
                }
                None => self.latch(FaultKind::PretensionFailed { motor: 0 }),
            }
            return;
        }
        if self.now.wrapping_sub(self.procedure.start_tick) > self.cfg.pretension_timeout_ticks {
            // Blame the tendon furthest from tmin.
            let mut worst = 0u8;
            let mut worst_err = -1.0;
            for (i, f) in self.force.iter().enumerate() {
                let err = (tmin - f * ratio).abs();
                if err > worst_err {
                    worst_err = err;
                    worst = i as u8;
                }
            }
            self.latch(FaultKind::PretensionFailed { motor: worst });
        }
    }

    /// Motor setpoints (absolute, m) for desired angles `desired` (rad): the core's control
    /// step (zero-slack) or the knob-style pair drive.
    fn command(&mut self, desired: [f64; 2]) -> Result<(), ()> {
        let Some(off) = self.offsets else {
            return Err(());
        };
        let dt = self.dt();
        let sp = self.control.step(desired, dt).map_err(|_| ())?;
        let mut abs = off;
        match self.board.drive {
            DriveMode::ZeroSlack => {
                for (a, m) in abs.iter_mut().zip(sp.motor.iter()) {
                    *a += m;
                }
            }
            DriveMode::Knob => {
                // Each tendon moves by its geometric path change d_i . theta (m), so an
                // antagonistic pair moves as one: one pulled, the other paid out as much.
                let ratio = self.cal.spool_ratio;
                for (a, arm) in abs.iter_mut().zip(self.cal.moment_arms().iter()) {
                    *a += ratio * (arm[0] * sp.commanded[0] + arm[1] * sp.commanded[1]);
                }
            }
        }
        self.desired = sp.desired;
        self.commanded = sp.commanded;
        self.setpoints = abs;
        Ok(())
    }

    fn track_step(&mut self) {
        let watchdog_ticks =
            u64::from(self.board.watchdog_ms) * u64::from(self.cfg.tick_hz.max(1)) / 1000;
        if !self.end_of_stream
            && self.board.watchdog_ms > 0
            && u64::from(self.now.wrapping_sub(self.last_motion_tick)) > watchdog_ticks
        {
            self.hold();
            self.event(EventKind::WatchdogHold);
            return;
        }
        match self.queue.sample(self.now) {
            Sample::Target(a) => {
                if self.command(a).is_err() {
                    self.hold();
                }
            }
            Sample::Drained(a) => {
                let _ = self.command(a);
                let ended = self.end_of_stream;
                self.hold();
                if !ended {
                    self.event(EventKind::Underrun);
                }
            }
        }
    }

    fn stop_step(&mut self) {
        let elapsed = self.now.wrapping_sub(self.ramp.start);
        let s = f64::from(elapsed) / f64::from(self.ramp.ticks.max(1));
        let k = 1.0 - smoothstep5(s);
        let target = [self.ramp.from[0] * k, self.ramp.from[1] * k];
        if self.command(target).is_err() {
            self.hold();
            return;
        }
        if s >= 1.0 {
            self.transition(BoardState::Stopped);
        }
    }

    // ---------------------------------------------------------------- guards

    fn instant_violation(&self) -> Option<FaultKind> {
        guards::instant(
            &self.cal,
            self.guarded_tension(),
            &self.pos,
            &self.setpoints,
            &self.force,
        )
    }

    fn guarded_tension(&self) -> bool {
        use BoardState as S;
        self.board.drive == DriveMode::ZeroSlack
            && self.taut.is_some()
            && matches!(
                self.state,
                S::Ready | S::Tracking | S::Holding | S::Stopping | S::Stopped | S::Fault
            )
    }

    /// The `tension >= tmin / 2` guard watches the tendons at rest (ready, holding, stopped).
    /// While the tendons move, sheath friction unloads the spool side of every tendon being
    /// paid out: its spool-side tension (all the board can measure) drops by up to the
    /// sheath's friction while the tension along the sheath and at the tip stays up, so a low
    /// reading then says nothing about slack in the catheter. At rest it reveals a tendon that
    /// has gone slack, detached or broken. (Lead's decision, from the plant calibration: with
    /// the default plant a ~20 degree loop needs sheath friction that unloads the spool side
    /// below tmin / 2 for seconds during every sinusoid, so a guard during motion would fault
    /// every run of the paper's experiment. Tests of TensionLow must use a tendon at rest.)
    fn low_tension_guard(&self) -> bool {
        use BoardState as S;
        self.guarded_tension() && matches!(self.state, S::Ready | S::Holding | S::Stopped)
    }

    fn check_guards(&mut self) {
        if self.state == BoardState::Fault || self.state == BoardState::Boot {
            return;
        }
        let low = self.low_tension_guard();
        let tension = self.guarded_tension();
        if let Some(kind) = self.guards.check(
            &self.cfg,
            &self.cal,
            tension,
            low,
            guards::Readings {
                pos: &self.pos,
                setpoints: &self.setpoints,
                force: &self.force,
            },
        ) {
            self.latch(kind);
        }
    }
}
