//! The log's channels: one [`Topic`] per message type, each with its schema and encoding.

use ::foxglove::{Encode, Schema};
use serde::Serialize;

use super::foxglove::{FrameTransform, LogMessage, SceneUpdate};
use super::schema;

/// Why a message could not be encoded (a NaN or infinite value in a JSON record).
pub type EncodeError = Box<dyn std::error::Error + Send + Sync>;

/// A message type that has its own channel.
pub trait Record {
    /// The channel it is written to.
    const TOPIC: Topic;

    /// Appends the message, in its channel's encoding, to `buf`.
    fn encode(&self, buf: &mut Vec<u8>) -> Result<(), EncodeError>;
}

/// A zeroslack record: a JSON message on its channel.
pub trait JsonRecord: Serialize {
    /// The channel it is written to.
    const TOPIC: Topic;
}

impl<T: JsonRecord> Record for T {
    const TOPIC: Topic = <T as JsonRecord>::TOPIC;

    fn encode(&self, buf: &mut Vec<u8>) -> Result<(), EncodeError> {
        serde_json::to_writer(buf, self).map_err(Into::into)
    }
}

/// Every channel of a zeroslack log. The `zeroslack.*` channels use `json` messages with
/// `jsonschema` schemas; the `foxglove.*` channels use Foxglove's protobuf messages and
/// schemas, as the Foxglove SDK defines them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// `/target`: [`super::TargetRecord`], every telemetry tick.
    Target,
    /// `/tip/measured`: [`super::TipMeasuredRecord`], every tracker sample.
    TipMeasured,
    /// `/tip/model`: [`super::TipModelRecord`], at the tracker samples.
    TipModel,
    /// `/motors`: [`super::MotorsRecord`], every telemetry tick.
    Motors,
    /// `/tendons`: [`super::TendonsRecord`], every telemetry tick.
    Tendons,
    /// `/board/state`: [`super::StateRecord`].
    BoardState,
    /// `/board/events`: [`super::EventRecord`].
    BoardEvents,
    /// `/board/status`: [`super::StatusRecord`].
    BoardStatus,
    /// `/experiment/run`: [`super::RunMarker`].
    ExperimentRun,
    /// `/transforms`: [`super::FrameTransform`] (`foxglove.FrameTransform`).
    Transforms,
    /// `/scene`: [`super::SceneUpdate`] (`foxglove.SceneUpdate`).
    Scene,
    /// `/board/log`: board events as [`super::foxglove::LogMessage`] (`foxglove.Log`), for
    /// Foxglove's Log panel.
    Log,
}

impl Topic {
    /// Every topic, in channel-id order.
    pub const ALL: [Topic; 12] = [
        Topic::Target,
        Topic::TipMeasured,
        Topic::TipModel,
        Topic::Motors,
        Topic::Tendons,
        Topic::BoardState,
        Topic::BoardEvents,
        Topic::BoardStatus,
        Topic::ExperimentRun,
        Topic::Transforms,
        Topic::Scene,
        Topic::Log,
    ];

    /// Position in [`Topic::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The MCAP topic name.
    pub const fn name(self) -> &'static str {
        match self {
            Topic::Target => "/target",
            Topic::TipMeasured => "/tip/measured",
            Topic::TipModel => "/tip/model",
            Topic::Motors => "/motors",
            Topic::Tendons => "/tendons",
            Topic::BoardState => "/board/state",
            Topic::BoardEvents => "/board/events",
            Topic::BoardStatus => "/board/status",
            Topic::ExperimentRun => "/experiment/run",
            Topic::Transforms => "/transforms",
            Topic::Scene => "/scene",
            Topic::Log => "/board/log",
        }
    }

    /// The topic with MCAP name `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The schema name (`zeroslack.*`, or Foxglove's well-known `foxglove.*`).
    pub const fn schema_name(self) -> &'static str {
        match self {
            Topic::Target => "zeroslack.Target",
            Topic::TipMeasured => "zeroslack.TipMeasured",
            Topic::TipModel => "zeroslack.TipModel",
            Topic::Motors => "zeroslack.Motors",
            Topic::Tendons => "zeroslack.Tendons",
            Topic::BoardState => "zeroslack.BoardState",
            Topic::BoardEvents => "zeroslack.BoardEvent",
            Topic::BoardStatus => "zeroslack.BoardStatus",
            Topic::ExperimentRun => "zeroslack.RunMarker",
            Topic::Transforms => "foxglove.FrameTransform",
            Topic::Scene => "foxglove.SceneUpdate",
            Topic::Log => "foxglove.Log",
        }
    }

    /// The SDK's schema of a `foxglove.*` channel; `None` for the `zeroslack.*` channels.
    pub fn foxglove_schema(self) -> Option<Schema> {
        match self {
            Topic::Transforms => FrameTransform::get_schema(),
            Topic::Scene => SceneUpdate::get_schema(),
            Topic::Log => LogMessage::get_schema(),
            _ => None,
        }
    }

    /// The channel's message encoding: `json` or `protobuf`.
    pub fn message_encoding(self) -> String {
        match self {
            Topic::Transforms => FrameTransform::get_message_encoding(),
            Topic::Scene => SceneUpdate::get_message_encoding(),
            Topic::Log => LogMessage::get_message_encoding(),
            _ => "json".to_owned(),
        }
    }

    /// The channel's schema: the SDK's for `foxglove.*`, the JSON schema (`jsonschema`) of
    /// the record for `zeroslack.*`.
    pub fn schema(self) -> Schema {
        match (self.foxglove_schema(), self.json_schema()) {
            (Some(s), _) => s,
            (None, Some(json)) => Schema::new(
                self.schema_name(),
                "jsonschema",
                json.to_string().into_bytes(),
            ),
            (None, None) => Schema::new(self.schema_name(), "", Vec::new()),
        }
    }

    /// The JSON schema (draft 2020-12 compatible) of a `zeroslack.*` channel; `None` for the
    /// `foxglove.*` channels.
    pub fn json_schema(self) -> Option<serde_json::Value> {
        Some(match self {
            Topic::Target => schema::target(),
            Topic::TipMeasured => schema::tip_measured(),
            Topic::TipModel => schema::tip_model(),
            Topic::Motors => schema::motors(),
            Topic::Tendons => schema::tendons(),
            Topic::BoardState => schema::board_state(),
            Topic::BoardEvents => schema::board_event(),
            Topic::BoardStatus => schema::board_status(),
            Topic::ExperimentRun => schema::run_marker(),
            Topic::Transforms | Topic::Scene | Topic::Log => return None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_round_trip() {
        for (i, t) in Topic::ALL.iter().enumerate() {
            assert_eq!(t.index(), i);
            assert_eq!(Topic::from_name(t.name()), Some(*t));
            assert_eq!(t.schema().name, t.schema_name());
            if let Some(json) = t.json_schema() {
                assert_eq!(json["title"], t.schema_name());
            }
        }
        assert_eq!(Topic::from_name("/nope"), None);
    }
}
