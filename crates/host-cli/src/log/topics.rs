//! The log's channels: one [`Topic`] per message type, each with its JSON schema.

use serde::Serialize;

use super::schema;

/// A message type that has its own channel.
pub trait Record: Serialize {
    /// The channel it is written to.
    const TOPIC: Topic;
}

/// Every channel of a zeroslack log. All use `json` message encoding and `jsonschema`
/// schemas.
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
}

impl Topic {
    /// Every topic, in channel-id order.
    pub const ALL: [Topic; 11] = [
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
        }
    }

    /// The channel's JSON schema (draft 2020-12 compatible).
    pub fn schema(self) -> serde_json::Value {
        match self {
            Topic::Target => schema::target(),
            Topic::TipMeasured => schema::tip_measured(),
            Topic::TipModel => schema::tip_model(),
            Topic::Motors => schema::motors(),
            Topic::Tendons => schema::tendons(),
            Topic::BoardState => schema::board_state(),
            Topic::BoardEvents => schema::board_event(),
            Topic::BoardStatus => schema::board_status(),
            Topic::ExperimentRun => schema::run_marker(),
            Topic::Transforms => schema::frame_transform(),
            Topic::Scene => schema::scene_update(),
        }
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
            assert_eq!(t.schema()["title"], t.schema_name());
        }
        assert_eq!(Topic::from_name("/nope"), None);
    }
}
