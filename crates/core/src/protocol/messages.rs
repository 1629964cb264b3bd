//! The message table: every message either end may send, in two enums ([`HostMsg`] host ->
//! board, [`BoardMsg`] board -> host).
//!
//! postcard encodes an enum as its variant index (a varint) followed by the fields in order, so
//! **the order of variants and fields is the wire format**. Append new variants at the end and
//! bump [`super::PROTOCOL_VERSION`]; never reorder. `Hello` and `HelloAck` are variant 0 with
//! fixed fields in every version, so a peer of another version still parses the handshake and
//! refuses the session with a reason instead of misparsing it.
//!
//! Floats are `f32` on the hot paths (trajectory points, telemetry: 4 bytes each, enough for
//! 1e-7 relative resolution) and `f64` for calibration and configuration (exact round trip of
//! the controller's parameters). Per-tendon values are `heapless::Vec<_, MAX_TENDONS>`.

use heapless::Vec;
use postcard_schema::Schema;
use serde::{Deserialize, Serialize};

use super::calibration::WireCalibration;
use crate::MAX_TENDONS;
use crate::compensate::CompensatorConfig;

/// Most trajectory points carried by one [`HostMsg::Trajectory`] frame (13 bytes each at most
/// on the wire, so a full batch fits in one frame).
pub const TRAJ_POINTS_MAX: usize = 32;

/// Trajectory points a board's setpoint queue holds (1 s at 1 kHz, a point per tick): a host
/// keeps fewer than this queued ahead of the board, or its batches are refused
/// ([`NackReason::QueueFull`]).
pub const SETPOINT_QUEUE_POINTS: usize = 1024;

/// Per-tendon (or per-motor) list of values as carried on the wire.
pub type PerTendon<T> = Vec<T, MAX_TENDONS>;

/// One time-stamped target of the bending angles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Schema)]
pub struct TrajPoint {
    /// Board clock tick at which the target applies (ticks of `1 / tick_hz` s, see
    /// [`BoardMsg::HelloAck`]); the board interpolates linearly between points.
    pub tick: u32,
    /// Bending angle in the anterior-posterior plane (rad).
    pub ap_rad: f32,
    /// Bending angle in the right-left plane (rad).
    pub rl_rad: f32,
}

/// How the board drives the tendons.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Schema)]
pub enum DriveMode {
    /// Zero-slack control: every tendon kept at `tmin` or above by the tension allocation.
    ZeroSlack,
    /// Conventional knob-style drive: each antagonistic pair moved as one (one tendon pulled,
    /// its partner paid out by the same amount), no pretension. Shows the dead zone.
    Knob,
}

/// Run-time configuration of the board's controller and reporting.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Schema)]
pub struct BoardConfig {
    /// Hysteresis compensation of the commanded angle.
    pub compensator: CompensatorConfig,
    /// Send one [`BoardMsg::Telemetry`] every this many ticks; 0 turns telemetry off.
    pub telemetry_every_ticks: u16,
    /// Hold if no valid motion frame arrives for this long while tracking (ms); 0 disables
    /// the watchdog. Issue default: 100 ms.
    pub watchdog_ms: u16,
    /// Zero-slack or knob-style drive.
    pub drive: DriveMode,
    /// Which per-motor fields [`BoardMsg::Telemetry`] carries (the angles, tick and state
    /// are always sent).
    pub telemetry_fields: TelemetryFields,
}

/// The per-motor fields of a [`Telemetry`] frame the board fills; an unselected field goes
/// out as an empty list (1 byte instead of 17 for four motors). The angles, the tick and the
/// state are always sent: they are what Table 1 and Fig. 2 are computed from, with the
/// tracker's samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Schema)]
pub struct TelemetryFields {
    /// [`Telemetry::motor_setpoint_m`].
    pub motor_setpoint: bool,
    /// [`Telemetry::motor_pos_m`].
    pub motor_pos: bool,
    /// [`Telemetry::motor_force_n`].
    pub motor_force: bool,
    /// [`Telemetry::tension_n`].
    pub tension: bool,
}

impl TelemetryFields {
    /// Every field.
    pub const ALL: Self = Self {
        motor_setpoint: true,
        motor_pos: true,
        motor_force: true,
        tension: true,
    };
    /// None of the per-motor fields: angles, tick and state only.
    pub const ANGLES: Self = Self {
        motor_setpoint: false,
        motor_pos: false,
        motor_force: false,
        tension: false,
    };
}

/// Host -> board messages. Every one is sent reliably (acked, retransmitted, applied once and
/// in order; see [`super::reliable`]).
// The calibration (with its hysteresis models) travels by value: no heap on the board.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Schema)]
pub enum HostMsg {
    /// Opens a session. Must stay variant 0 with these fields in every protocol version.
    /// Answered by [`BoardMsg::HelloAck`] or `Nack{VersionMismatch | SchemaMismatch}`.
    Hello {
        /// The host's [`super::PROTOCOL_VERSION`].
        protocol_version: u16,
        /// The host's [`super::SCHEMA_HASH`].
        schema_hash: u64,
        /// Chosen by the host, different for every session (a connection); the board resets
        /// its sequence numbering when it sees a new one and treats a repeat as a duplicate.
        session_id: u32,
    },
    /// Idle -> engaging: move the rods toward the tendon anchors until magnetic contact.
    Engage,
    /// Engaged -> pretensioning: bring every tendon to `tmin` and verify it taut.
    Pretension,
    /// A batch of time-stamped targets, ticks strictly increasing, appended to the queue.
    Trajectory {
        /// The targets, in time order.
        points: Vec<TrajPoint, TRAJ_POINTS_MAX>,
    },
    /// Stop following the queue and hold the current target.
    Hold,
    /// Ramp every tension to `tmin` and stop (never snaps off).
    Stop,
    /// Leave the latched fault state, if its cause is gone.
    ClearFault,
    /// Ask for one [`BoardMsg::Status`].
    GetStatus,
    /// Replace the controller's calibration.
    LoadCalibration {
        /// The calibration.
        cal: WireCalibration,
        /// CRC-32 of `cal`'s postcard bytes ([`WireCalibration::checksum`]).
        checksum: u32,
    },
    /// Change the run-time configuration.
    Configure(BoardConfig),
    /// No more points follow the queued ones: when the last is reached, hold there (state
    /// holding) without reporting an underrun, and stop expecting motion frames (the watchdog
    /// rests until the next trajectory).
    EndTrajectory,
    /// Let go of the catheter, accepted only with it straight and at rest (idle, ready,
    /// stopped, or holding straight): the rods retract to the retracted end of their stroke,
    /// clear of the anchors (the tensions fall to zero on the way), and the board forgets the
    /// contacts and the zero of every motor (state releasing, then released).
    Release,
}

/// The board's safety state machine's states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Schema)]
pub enum BoardState {
    /// Powering up.
    Boot,
    /// Rods away from the tendons; waiting for engage.
    Idle,
    /// Rods moving toward the tendon anchors until contact.
    Engaging,
    /// Bringing every tendon to `tmin`.
    Pretensioning,
    /// Every tendon taut at `tmin`; waiting for a trajectory.
    Ready,
    /// Following the setpoint queue.
    Tracking,
    /// Holding the last target (on request, on queue underrun or when the watchdog fired).
    Holding,
    /// Ramping the tensions down to `tmin`.
    Stopping,
    /// Stopped at `tmin`.
    Stopped,
    /// Latched fault; only `ClearFault` leaves it, once the cause is gone.
    Fault,
    /// Rods retracting from the anchors after `Release`.
    Releasing,
    /// Rods retracted, no catheter engaged, nothing known of the last one: only `Engage`
    /// leads on.
    Released,
}

impl BoardState {
    /// Every state, in declaration order.
    pub const ALL: [Self; 12] = [
        Self::Boot,
        Self::Idle,
        Self::Engaging,
        Self::Pretensioning,
        Self::Ready,
        Self::Tracking,
        Self::Holding,
        Self::Stopping,
        Self::Stopped,
        Self::Fault,
        Self::Releasing,
        Self::Released,
    ];

    /// Lowercase name, as printed by the CLI and Python (`"holding"`).
    pub const fn name(self) -> &'static str {
        match self {
            Self::Boot => "boot",
            Self::Idle => "idle",
            Self::Engaging => "engaging",
            Self::Pretensioning => "pretensioning",
            Self::Ready => "ready",
            Self::Tracking => "tracking",
            Self::Holding => "holding",
            Self::Stopping => "stopping",
            Self::Stopped => "stopped",
            Self::Fault => "fault",
            Self::Releasing => "releasing",
            Self::Released => "released",
        }
    }

    /// The state named `name` (as [`Self::name`] gives it), if any.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }
}

impl core::fmt::Display for BoardState {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why the board refused a host message. The message had no effect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Schema)]
pub enum NackReason {
    /// `Hello` with another protocol version.
    VersionMismatch,
    /// `Hello` with another schema hash (same version, different message table).
    SchemaMismatch,
    /// A sequence number past the expected one: a frame was lost. Retransmit from the oldest
    /// unacked frame (go-back-N).
    OutOfOrder,
    /// The command is not allowed in the current state.
    WrongState,
    /// A target is NaN or infinite.
    NonFiniteTarget,
    /// A target is outside the bending envelope.
    OutOfEnvelope,
    /// No tension allocation reaches the target within `[tmin, tmax]` and the motor limits.
    Infeasible,
    /// The setpoint queue has no room for the batch.
    QueueFull,
    /// `LoadCalibration` whose checksum does not match its calibration.
    BadChecksum,
    /// `LoadCalibration` or `Configure` whose values are refused by validation.
    BadCalibration,
    /// A trajectory point at or before the current tick, or ticks not increasing.
    TimeInPast,
    /// The payload does not parse as a host message.
    Malformed,
    /// The board is in a latched fault.
    Faulted,
    /// A message other than `Hello` before a session was opened.
    HandshakeRequired,
    /// A trajectory point bends faster than the board's rate limit
    /// ([`super::MAX_BEND_RATE_RAD_PER_S`]) from the point before it.
    BendRateLimit,
}

impl NackReason {
    /// Short human-readable explanation.
    pub const fn describe(self) -> &'static str {
        match self {
            Self::VersionMismatch => "protocol version mismatch",
            Self::SchemaMismatch => "message schema mismatch",
            Self::OutOfOrder => "frame out of order (one was lost)",
            Self::WrongState => "not allowed in the current state",
            Self::NonFiniteTarget => "target is not finite",
            Self::OutOfEnvelope => "target outside the bending envelope",
            Self::Infeasible => "no feasible tension allocation",
            Self::QueueFull => "setpoint queue full",
            Self::BadChecksum => "calibration checksum mismatch",
            Self::BadCalibration => "calibration or configuration refused",
            Self::TimeInPast => "trajectory point in the past or ticks not increasing",
            Self::Malformed => "malformed message",
            Self::Faulted => "board is in a latched fault",
            Self::HandshakeRequired => "no session: send Hello first",
            Self::BendRateLimit => "target bends faster than the board's rate limit",
        }
    }
}

impl core::fmt::Display for NackReason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.describe())
    }
}

/// What latched a fault. `motor` is the motor's (and its tendon's) index, from 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Schema)]
pub enum FaultKind {
    /// The motor's position differs from its setpoint by more than the allowed error.
    FollowingError {
        /// Motor index.
        motor: u8,
    },
    /// Tension estimate below `tmin / 2`: the tendon may be slack.
    TensionLow {
        /// Motor index.
        motor: u8,
    },
    /// Tension estimate above `tmax`.
    TensionHigh {
        /// Motor index.
        motor: u8,
    },
    /// Motor position outside its stroke.
    StrokeLimit {
        /// Motor index.
        motor: u8,
    },
    /// Motor force above the allowed maximum.
    ForceLimit {
        /// Motor index.
        motor: u8,
    },
    /// No magnetic contact found within the engage stroke.
    EngageFailed {
        /// Motor index.
        motor: u8,
    },
    /// The tendon did not reach `tmin` or did not prove taut.
    PretensionFailed {
        /// Motor index.
        motor: u8,
    },
    /// The setpoint queue ran dry while tracking.
    Underrun,
    /// At rest, the spool-side tension reads lower than the motor's travel allows: the
    /// encoder-implied stretch minus the sheath's friction range exceeds the measured
    /// tension (a force sensor reading low, or a tendon binding in its sheath).
    TensionImplausible {
        /// Motor index.
        motor: u8,
    },
}

/// Frame and protocol counters since boot (wrapping).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, Schema)]
pub struct Counters {
    /// Frames received with a good CRC.
    pub frames_ok: u32,
    /// Frames with a bad CRC.
    pub crc_errors: u32,
    /// Frames with a bad COBS encoding, too short, too long or not parsing as a message.
    pub malformed: u32,
    /// Nacks sent.
    pub nacks: u32,
    /// Frames received again after being applied (re-acked, not applied).
    pub duplicates: u32,
    /// Frames past the expected sequence number (dropped; the first one of a gap nacked).
    pub out_of_order: u32,
}

/// The board's full status, answer to [`HostMsg::GetStatus`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Schema)]
pub struct StatusReport {
    /// State machine state.
    pub state: BoardState,
    /// Board clock tick.
    pub tick: u32,
    /// Motor positions from the zero-tension contact position (m), one per motor.
    pub motor_pos_m: PerTendon<f32>,
    /// Motor forces (N), one per motor.
    pub motor_force_n: PerTendon<f32>,
    /// Tendon tension estimates (N), one per tendon.
    pub tension_n: PerTendon<f32>,
    /// Trajectory points waiting in the setpoint queue.
    pub queue_depth: u16,
    /// Frame and protocol counters.
    pub counters: Counters,
    /// The latched fault, if any.
    pub fault: Option<FaultKind>,
    /// Whether a catheter (front portion) is attached, as its connector reports.
    pub catheter_attached: bool,
    /// The attached catheter's id, from the memory in its connector (none without one).
    pub catheter_id: Option<u32>,
    /// How far the board's ticks ran behind its clock.
    pub pacing: Pacing,
}

/// Ticks that ran behind the board's clock since boot: a loop that overran its period, or a
/// simulated board too slow for its speed. The bound a tick must exceed to count as late is
/// the clock driver's (the standalone simulated board's is 10 ms of wall time).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, Schema)]
pub struct Pacing {
    /// Ticks that ran later than the bound after they were due (saturating).
    pub late_ticks: u32,
    /// The worst lag of a tick behind its due time (us of wall time, saturating).
    pub max_lag_us: u32,
}

/// One tick's control values, sent every `telemetry_every_ticks` ticks (lossy).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Schema)]
pub struct Telemetry {
    /// Board clock tick of the sample.
    pub tick: u32,
    /// Desired bending angles `[ap, rl]` (rad), interpolated from the queue.
    pub desired_rad: [f32; 2],
    /// Commanded bending angles `[ap, rl]` (rad), after hysteresis compensation.
    pub commanded_rad: [f32; 2],
    /// Motor position setpoints (m), one per motor.
    pub motor_setpoint_m: PerTendon<f32>,
    /// Measured motor positions (m).
    pub motor_pos_m: PerTendon<f32>,
    /// Measured motor forces (N).
    pub motor_force_n: PerTendon<f32>,
    /// Tendon tension estimates (N).
    pub tension_n: PerTendon<f32>,
    /// State machine state.
    pub state: BoardState,
}

/// Something that happened on the board, reported as it happens (lossy).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Schema)]
pub enum EventKind {
    /// The state machine moved.
    StateChanged {
        /// State before.
        from: BoardState,
        /// State after.
        to: BoardState,
    },
    /// A fault latched.
    Fault(FaultKind),
    /// The latched fault was cleared.
    FaultCleared,
    /// The setpoint queue ran dry while tracking; the board holds.
    Underrun,
    /// No valid motion frame within the watchdog time while tracking; the board holds.
    WatchdogHold,
    /// A new calibration is in use.
    CalibrationLoaded {
        /// Its checksum.
        checksum: u32,
    },
    /// A new configuration is in use.
    Configured,
}

/// Board -> host messages. Acks and nacks answer host frames; status, telemetry and events
/// carry the board's own sequence number and are not acknowledged (lossy).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Schema)]
pub enum BoardMsg {
    /// Accepts a session. Must stay variant 0 with these fields in every protocol version.
    HelloAck {
        /// The board's [`super::PROTOCOL_VERSION`].
        protocol_version: u16,
        /// The board's [`super::SCHEMA_HASH`].
        schema_hash: u64,
        /// The `session_id` of the accepted `Hello`.
        session_id: u32,
        /// Number of tendons (and motors) of the board.
        tendons: u8,
        /// Board clock rate (ticks per second). Default 1000.
        tick_hz: u32,
    },
    /// The host frame `seq` was applied.
    Ack {
        /// Sequence number of the host frame.
        seq: u16,
    },
    /// The host frame `seq` was refused, with no effect.
    Nack {
        /// Sequence number of the host frame.
        seq: u16,
        /// Why.
        reason: NackReason,
    },
    /// Answer to `GetStatus`.
    Status(StatusReport),
    /// Periodic control values.
    Telemetry(Telemetry),
    /// Something happened.
    Event {
        /// Board clock tick at which it happened.
        tick: u32,
        /// What happened.
        kind: EventKind,
    },
}
