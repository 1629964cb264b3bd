//! The log's channels: one [`Topic`] per message type, each with its schema and encoding.

use ::foxglove::{Encode, Schema};
use serde::Serialize;

use super::foxglove::{FrameTransform, LogMessage, SceneUpdate};

/// Why a message could not be encoded (a NaN or infinite value in a JSON record).
pub type EncodeError = Box<dyn std::error::Error + Send + Sync>;

/// A message type that has its own channel.
pub trait Record {
    /// The channel it is written to.
    const TOPIC: Topic;

    /// Appends the message, in its channel's encoding, to `buf`.
    fn encode(&self, buf: &mut Vec<u8>) -> Result<(), EncodeError>;
}

/// A zeroslack record: a JSON message on its channel, with the JSON schema derived from its
/// type.
pub trait JsonRecord: Serialize + schemars::JsonSchema {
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
        use super::records::*;
        let schema = match self {
            Topic::Target => schemars::schema_for!(TargetRecord),
            Topic::TipMeasured => schemars::schema_for!(TipMeasuredRecord),
            Topic::TipModel => schemars::schema_for!(TipModelRecord),
            Topic::Motors => schemars::schema_for!(MotorsRecord),
            Topic::Tendons => schemars::schema_for!(TendonsRecord),
            Topic::BoardState => schemars::schema_for!(StateRecord),
            Topic::BoardEvents => schemars::schema_for!(EventRecord),
            Topic::BoardStatus => schemars::schema_for!(StatusRecord),
            Topic::ExperimentRun => schemars::schema_for!(RunMarker),
            Topic::Transforms | Topic::Scene | Topic::Log => return None,
        };
        Some(schema.to_value())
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

    /// A record's derived schema is closed (no other field) and names exactly the fields the
    /// record writes, each required except the optional ones.
    fn schema_matches<R: JsonRecord>(record: &R, optional: &[&str]) {
        let schema = R::TOPIC.json_schema().unwrap_or_default();
        let value = serde_json::to_value(record).unwrap_or_default();
        assert_eq!(schema["additionalProperties"], false, "{}", R::TOPIC.name());
        let written: Vec<&String> = value
            .as_object()
            .map(|o| o.keys().collect())
            .unwrap_or_default();
        let props: Vec<&String> = schema["properties"]
            .as_object()
            .map(|o| o.keys().collect())
            .unwrap_or_default();
        for k in &written {
            assert!(props.contains(k), "{}: {k} not in schema", R::TOPIC.name());
        }
        let required = schema["required"].as_array().cloned().unwrap_or_default();
        for k in &props {
            let req = required.iter().any(|r| r == k.as_str());
            assert_eq!(
                req,
                !optional.contains(&k.as_str()),
                "{}: {k}",
                R::TOPIC.name()
            );
        }
    }

    #[test]
    fn derived_schemas_describe_the_records() {
        use crate::log::records::*;
        schema_matches(&TargetRecord::from_rad([0.1, 0.2], [0.3, 0.4]), &[]);
        schema_matches(
            &EventRecord {
                tick: 3,
                kind: "fault".into(),
                detail: String::new(),
            },
            &[],
        );
        schema_matches(
            &MotorsRecord {
                setpoint_mm: vec![1.0],
                position_mm: vec![1.0],
                force_n: vec![2.0],
            },
            &[],
        );
        let tip = TipMeasuredRecord::from_sample(&zeroslack_core::protocol::TrackerSample {
            seq: 1,
            time_s: 0.5,
            position_m: [0.0, 0.01, 0.05],
            quaternion: [1.0, 0.0, 0.0, 0.0],
        });
        if let Ok(tip) = tip {
            schema_matches(&tip, &[]);
        }
        let s = Topic::TipMeasured.json_schema().unwrap_or_default();
        assert_eq!(s["properties"]["position_mm"]["maxItems"], 3);
        assert_eq!(s["title"], "zeroslack.TipMeasured");
        let run = Topic::ExperimentRun.json_schema().unwrap_or_default();
        assert_eq!(
            run["properties"]["axis"]["enum"],
            serde_json::json!(["ap", "rl"])
        );
    }
}
