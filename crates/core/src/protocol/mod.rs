//! The host <-> board wire protocol, shared by the firmware and the host (no_std, no heap).
//!
//! - [`messages`]: the message table, [`HostMsg`] (host -> board) and [`BoardMsg`]
//!   (board -> host);
//! - [`frame`]: `COBS(seq | postcard | crc32) 0x00` frames, [`encode_frame`] and the
//!   resynchronising [`FrameDecoder`];
//! - [`reliable`]: host -> board reliability, [`ReliableSender`] (host) and
//!   [`ReliableReceiver`] (board): sequence numbers, acks, retransmission on timeout,
//!   go-back-N after a gap, duplicates answered but never applied twice;
//! - [`calibration`]: [`WireCalibration`], the wire form of [`crate::CatheterParams`];
//! - [`telemetry`]: [`encode_telemetry_frame`], the board's per-tick telemetry frame without
//!   serde (the same bytes as [`encode_frame`]);
//! - [`tracker`]: the EM tracker's [`TrackerSample`], a device of its own in the same framing,
//!   [`encode_tracker_frame`] and the checking, counting [`TrackerDecoder`];
//! - the handshake: `Hello{protocol_version, schema_hash, session_id}` is answered by
//!   `HelloAck` when [`check_hello`] passes, else by a nack with the reason.
//!
//! Board -> host status, telemetry and events carry the board's own sequence number (from a
//! [`SeqCounter`]) and are not acknowledged; the host counts the gaps with a [`GapCounter`].

pub mod calibration;
pub mod frame;
pub mod messages;
pub mod pil;
pub mod reliable;
mod schema;
pub mod telemetry;
pub mod tracker;

pub use calibration::{CalibrationError, WireCalibration};
pub use frame::{
    EncodeError, FrameDecoder, FrameError, FrameStats, MAX_FRAME, MAX_PAYLOAD, RawFrame, SYNC,
    encode_frame,
};
pub use messages::{
    BoardConfig, BoardMsg, BoardState, Counters, DriveMode, EventKind, FaultKind, HostMsg,
    NackReason, Pacing, PerTendon, SETPOINT_QUEUE_POINTS, StatusReport, TRAJ_POINTS_MAX, Telemetry,
    TelemetryFields, TrajPoint,
};
pub use reliable::{GapCounter, ReliableReceiver, ReliableSender, SeqCounter};
pub use schema::SCHEMA_HASH;
pub use telemetry::encode_telemetry_frame;
pub use tracker::{
    SampleError, TRACKER_FRAME_MAX, TrackerDecoder, TrackerError, TrackerSample, TrackerStats,
    encode_tracker_frame,
};

/// Version of the protocol. Bump it with every change to the message table or the framing.
pub const PROTOCOL_VERSION: u16 = 8;

/// The fastest bend a trajectory may command (rad/s, in each of the AP and RL planes), the
/// board's stated rate limit: 4 pi rad/s (720 deg/s, 0.72 deg per tick at 1 kHz, 45 mm/s of
/// motor travel at 1.2 mm moment arms and a 3:1 spool). About twice the fastest run the
/// host asks for (calibration's quarter-period sinusoid at `--period-s 2`, 377 deg/s), and
/// far below a step (0 -> 60 deg in 1 ms is 60 000 deg/s). The board refuses a `Trajectory`
/// batch that exceeds it between consecutive points (the first from the last point queued
/// ahead, if any) with
/// [`NackReason::BendRateLimit`]; the host checks a trajectory file against it first.
pub const MAX_BEND_RATE_RAD_PER_S: f64 = 2.0 * core::f64::consts::TAU;

/// The board's check of a `Hello`: `Ok` when the host speaks this protocol version and message
/// schema, else the nack reason (version first: a different version implies a different hash).
pub fn check_hello(protocol_version: u16, schema_hash: u64) -> Result<(), NackReason> {
    if protocol_version != PROTOCOL_VERSION {
        Err(NackReason::VersionMismatch)
    } else if schema_hash != SCHEMA_HASH {
        Err(NackReason::SchemaMismatch)
    } else {
        Ok(())
    }
}

impl HostMsg {
    /// This build's `Hello` for session `session_id`.
    pub fn hello(session_id: u32) -> Self {
        Self::Hello {
            protocol_version: PROTOCOL_VERSION,
            schema_hash: SCHEMA_HASH,
            session_id,
        }
    }
}
