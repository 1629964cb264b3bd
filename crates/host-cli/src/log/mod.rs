//! MCAP logs: one JSON channel per zeroslack record with `jsonschema` schemas, so Foxglove
//! plots them without plugins, plus Foxglove's own `FrameTransform` and `SceneUpdate` for the
//! 3D view and `Log` for the Log panel (protobuf, with the Foxglove SDK's schemas).
//!
//! Log time is board time (ns): the board's `u32` tick extended to 64 bits by
//! [`crate::ticks::BoardClock`]. Chunks are zstd-compressed. See [`writer`] for flushing and
//! for what a failure or a kill leaves on disk, [`records`] for the channels' fields and
//! units, [`round`] for the precision kept.
//!
//! | topic             | record                  | schema                    | rate          |
//! |-------------------|-------------------------|---------------------------|---------------|
//! | `/target`         | [`TargetRecord`]        | `zeroslack.Target`        | telemetry     |
//! | `/motors`         | [`MotorsRecord`]        | `zeroslack.Motors`        | telemetry     |
//! | `/tendons`        | [`TendonsRecord`]       | `zeroslack.Tendons`       | telemetry     |
//! | `/board/state`    | [`StateRecord`]         | `zeroslack.BoardState`    | telemetry     |
//! | `/board/events`   | [`EventRecord`]         | `zeroslack.BoardEvent`    | on event      |
//! | `/board/status`   | [`StatusRecord`]        | `zeroslack.BoardStatus`   | on request    |
//! | `/tip/measured`   | [`TipMeasuredRecord`]   | `zeroslack.TipMeasured`   | tracker       |
//! | `/tip/model`      | [`TipModelRecord`]      | `zeroslack.TipModel`      | tracker       |
//! | `/experiment/run` | [`RunMarker`]           | `zeroslack.RunMarker`     | run start/end |
//! | `/transforms`     | [`FrameTransform`]      | `foxglove.FrameTransform` | tracker       |
//! | `/scene`          | [`SceneUpdate`]         | `foxglove.SceneUpdate`    | e.g. 50 Hz    |
//! | `/board/log`      | [`LogMessage`]          | `foxglove.Log`            | on event      |

pub mod foxglove;
#[cfg(feature = "live")]
pub mod live;
pub mod provenance;
pub mod read;
pub mod records;
pub mod recover;
pub mod round;
#[cfg(any(test, feature = "test-support"))]
pub mod synthetic;
pub mod topics;
pub mod writer;

pub use foxglove::{FrameTransform, LogMessage, SceneUpdate};
pub use read::{Log, ReadError};
pub use records::{
    EventRecord, MotorsRecord, RunMarker, RunPhase, StateRecord, StatusRecord, TargetRecord,
    TendonsRecord, TipMeasuredRecord, TipModelRecord,
};
pub use topics::{EncodeError, JsonRecord, Record, Topic};
pub use writer::{LogError, LogOptions, LogSummary, LogWriter};
