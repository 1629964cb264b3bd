//! The messages of a zeroslack log, one type per MCAP channel, in the units of their field
//! names (`_deg`, `_mm`, `_n`, `_s`). Each is the JSON message itself: serialising one gives
//! the channel's message, and its schema is derived from it (`schemars`, [`super::topics::Topic::json_schema`]).
//!
//! Floats are rounded as they are written (see [`super::round`]): 1e-4 for degrees,
//! millimetres, newtons and seconds, 1e-6 for quaternion components. Constructors take SI
//! values (m, rad, N) and convert.
//!
//! Per-motor and per-tendon lists have one entry per tendon, in the board's tendon order.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use zeroslack_core::geometry::{self, Axis, GeometryError};
use zeroslack_core::protocol::DriveMode;
use zeroslack_core::protocol::TrackerSample;

use super::round;
use super::topics::{JsonRecord, Topic};
use crate::pose;

const M_TO_MM: f64 = 1e3;

fn deg(rad: f64) -> f64 {
    rad.to_degrees()
}

/// `/target`: the board's target for one tick. `desired` is the trajectory's bending angle,
/// `commanded` the angle after hysteresis compensation (what the allocation sees).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "zeroslack.Target", deny_unknown_fields)]
pub struct TargetRecord {
    /// Desired AP bending angle (deg).
    #[serde(serialize_with = "round::e4")]
    pub desired_ap_deg: f64,
    /// Desired RL bending angle (deg).
    #[serde(serialize_with = "round::e4")]
    pub desired_rl_deg: f64,
    /// Commanded (compensated) AP angle (deg).
    #[serde(serialize_with = "round::e4")]
    pub commanded_ap_deg: f64,
    /// Commanded (compensated) RL angle (deg).
    #[serde(serialize_with = "round::e4")]
    pub commanded_rl_deg: f64,
}

impl TargetRecord {
    /// From `[ap, rl]` angles in rad.
    pub fn from_rad(desired: [f64; 2], commanded: [f64; 2]) -> Self {
        Self {
            desired_ap_deg: deg(desired[0]),
            desired_rl_deg: deg(desired[1]),
            commanded_ap_deg: deg(commanded[0]),
            commanded_rl_deg: deg(commanded[1]),
        }
    }

    /// Desired `[ap, rl]` (rad).
    pub fn desired_rad(&self) -> [f64; 2] {
        [
            self.desired_ap_deg.to_radians(),
            self.desired_rl_deg.to_radians(),
        ]
    }
}

impl JsonRecord for TargetRecord {
    const TOPIC: Topic = Topic::Target;
}

/// `/tip/measured`: one EM tracker sample of the tip, in the frame of the bending section's
/// base (z along the undeformed section), and the per-axis bending angles of its orientation
/// under the constant-curvature assumption ([`geometry::angles_from_direction`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "zeroslack.TipMeasured", deny_unknown_fields)]
pub struct TipMeasuredRecord {
    /// The tracker's sample number (0, 1, ...); a gap means samples were lost on its link.
    pub seq: u64,
    /// Tip position `[x, y, z]` (mm).
    #[serde(serialize_with = "round::e4_seq")]
    pub position_mm: [f64; 3],
    /// Tip orientation, unit quaternion `[w, x, y, z]`.
    #[serde(serialize_with = "round::e6_seq")]
    pub quaternion_wxyz: [f64; 4],
    /// AP bending angle (deg) of the measured direction.
    #[serde(serialize_with = "round::e4")]
    pub ap_deg: f64,
    /// RL bending angle (deg) of the measured direction.
    #[serde(serialize_with = "round::e4")]
    pub rl_deg: f64,
}

impl TipMeasuredRecord {
    /// From a tracker sample: its position (m) and orientation (normalised here).
    pub fn from_sample(s: &TrackerSample) -> Result<Self, GeometryError> {
        let (position, quaternion_wxyz) = (s.position_m, s.quaternion);
        if !position.iter().all(|v| v.is_finite()) {
            return Err(GeometryError::NonFinite);
        }
        let [ap, rl] = pose::angles_from_quaternion(quaternion_wxyz)?;
        let n = quaternion_wxyz.iter().map(|v| v * v).sum::<f64>().sqrt();
        Ok(Self {
            seq: s.seq,
            position_mm: position.map(|v| v * M_TO_MM),
            quaternion_wxyz: quaternion_wxyz.map(|v| v / n),
            ap_deg: deg(ap),
            rl_deg: deg(rl),
        })
    }

    /// Position (m).
    pub fn position_m(&self) -> [f64; 3] {
        self.position_mm.map(|v| v / M_TO_MM)
    }
}

impl JsonRecord for TipMeasuredRecord {
    const TOPIC: Topic = Topic::TipMeasured;
}

/// `/tip/model`: the model's tip ([`crate::pose::Kinematics`]: the constant-curvature arc and
/// the tip's identified offset from it) for the desired angle at the time of a tracker sample, and its errors against that sample (the quantities of the paper's
/// Table 1, sample by sample).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "zeroslack.TipModel", deny_unknown_fields)]
pub struct TipModelRecord {
    /// Model tip position `[x, y, z]` (mm).
    #[serde(serialize_with = "round::e4_seq")]
    pub position_mm: [f64; 3],
    /// Desired AP angle (deg) the model was evaluated at.
    #[serde(serialize_with = "round::e4")]
    pub ap_deg: f64,
    /// Desired RL angle (deg).
    #[serde(serialize_with = "round::e4")]
    pub rl_deg: f64,
    /// Distance between the model and the measured tip positions (mm).
    #[serde(serialize_with = "round::e4")]
    pub position_error_mm: f64,
    /// Angle between the model and the measured tip directions (deg).
    #[serde(serialize_with = "round::e4")]
    pub angle_error_deg: f64,
}

impl TipModelRecord {
    /// The model tip of `kinematics` for `desired = [ap, rl]` (rad), compared with the
    /// tracker sample `measured`.
    pub fn compare(
        desired: [f64; 2],
        kinematics: &pose::Kinematics,
        measured: &TipMeasuredRecord,
    ) -> Result<Self, GeometryError> {
        let model = kinematics.tip(desired)?;
        let mp = measured.position_m();
        let err = model
            .position
            .iter()
            .zip(mp.iter())
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        let md = pose::direction_from_quaternion(measured.quaternion_wxyz)?;
        let angle = geometry::angle_between(model.direction, md)?;
        Ok(Self {
            position_mm: model.position.map(|v| v * M_TO_MM),
            ap_deg: deg(desired[0]),
            rl_deg: deg(desired[1]),
            position_error_mm: err * M_TO_MM,
            angle_error_deg: deg(angle),
        })
    }
}

impl JsonRecord for TipModelRecord {
    const TOPIC: Topic = Topic::TipModel;
}

/// `/motors`: per-motor setpoint, measured position and force for one tick. Positions are
/// the board's motor positions (the firmware's offsets included).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "zeroslack.Motors", deny_unknown_fields)]
pub struct MotorsRecord {
    /// Position setpoints (mm).
    #[serde(serialize_with = "round::e4_seq")]
    pub setpoint_mm: Vec<f64>,
    /// Measured positions (mm).
    #[serde(serialize_with = "round::e4_seq")]
    pub position_mm: Vec<f64>,
    /// Motor forces (N).
    #[serde(serialize_with = "round::e4_seq")]
    pub force_n: Vec<f64>,
}

impl MotorsRecord {
    /// From SI values: positions in m, forces in N.
    pub fn from_si(setpoint: &[f64], position: &[f64], force_n: &[f64]) -> Self {
        Self {
            setpoint_mm: setpoint.iter().map(|v| v * M_TO_MM).collect(),
            position_mm: position.iter().map(|v| v * M_TO_MM).collect(),
            force_n: force_n.to_vec(),
        }
    }
}

impl JsonRecord for MotorsRecord {
    const TOPIC: Topic = Topic::Motors;
}

/// `/tendons`: per-tendon tension for one tick (the allocation's tensions as the board
/// reports them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "zeroslack.Tendons", deny_unknown_fields)]
pub struct TendonsRecord {
    /// Tensions (N).
    #[serde(serialize_with = "round::e4_seq")]
    pub tension_n: Vec<f64>,
}

impl JsonRecord for TendonsRecord {
    const TOPIC: Topic = Topic::Tendons;
}

/// `/board/state`: the board's state name (for example `holding`, snake case) and tick.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "zeroslack.BoardState", deny_unknown_fields)]
pub struct StateRecord {
    /// State name.
    pub state: String,
    /// Board clock tick (the raw, wrapping `u32`).
    pub tick: u32,
}

impl JsonRecord for StateRecord {
    const TOPIC: Topic = Topic::BoardState;
}

/// `/board/events`: something the board reported once (a state change, a fault, ...).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "zeroslack.BoardEvent", deny_unknown_fields)]
pub struct EventRecord {
    /// Board clock tick of the event.
    pub tick: u32,
    /// Event kind, snake case (`state_changed`, `fault`, `fault_cleared`, `underrun`, ...).
    pub kind: String,
    /// Human-readable detail (`tracking -> holding`, the fault and its values), may be empty.
    pub detail: String,
}

impl JsonRecord for EventRecord {
    const TOPIC: Topic = Topic::BoardEvents;
}

/// `/board/status`: the board's status report and the link counters.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "zeroslack.BoardStatus", deny_unknown_fields)]
pub struct StatusRecord {
    /// State name, as in [`StateRecord`].
    pub state: String,
    /// Board clock tick.
    pub tick: u32,
    /// Trajectory points waiting in the board's queue.
    pub queue_depth: u32,
    /// Frames the board decoded.
    pub frames_ok: u32,
    /// Frames the board dropped for a bad CRC.
    pub crc_errors: u32,
    /// Frames the board could not parse.
    pub malformed: u32,
    /// Nacks the board sent.
    pub nacks: u32,
    /// Duplicate frames the board received (answered, not applied).
    pub duplicates: u32,
    /// Frames the board received out of order.
    pub out_of_order: u32,
    /// Frames the host sent again (host side).
    pub retransmissions: u32,
    /// Current fault, empty when none.
    pub fault: String,
}

impl JsonRecord for StatusRecord {
    const TOPIC: Topic = Topic::BoardStatus;
}

/// Start or end of an experiment run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RunPhase {
    /// The run's trajectory starts at this marker's log time.
    Start,
    /// The run is over (written after its last sample).
    End,
}

/// `/experiment/run`: brackets one run of the paper's validation (one axis, one trial, with or
/// without compensation) and carries what a report needs to evaluate it from the log alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[schemars(title = "zeroslack.RunMarker", deny_unknown_fields)]
pub struct RunMarker {
    /// Start or end.
    pub phase: RunPhase,
    /// Run index in the experiment, from 0.
    pub run: u32,
    /// Axis the sinusoid moves: `ap` or `rl`.
    #[serde(with = "axis_name")]
    #[schemars(schema_with = "axis_schema")]
    pub axis: Axis,
    /// Trial number, from 1.
    pub trial: u32,
    /// Whether hysteresis compensation was on.
    pub compensated: bool,
    /// How the board drove the tendons: `zero-slack` or `knob` (logs without the field are
    /// zero-slack).
    #[serde(with = "drive_name", default = "drive_name::default")]
    #[schemars(schema_with = "drive_schema")]
    pub drive: DriveMode,
    /// Compensator description (`none`, `directional width=20deg ...`).
    pub compensator: String,
    /// Sinusoid amplitude (deg).
    pub amplitude_deg: f64,
    /// Sinusoid period (s).
    pub period_s: f64,
    /// Number of full-amplitude cycles.
    pub cycles: f64,
    /// Bending-section length of the controller's calibration (mm): the constant-curvature
    /// model the errors are measured against.
    pub l0_mm: f64,
    /// The model tip's offset from the constant-curvature arc (mm, base frame) that the
    /// errors are measured against as well ([`crate::pose::Kinematics`]); logs without the
    /// field measured against the arc alone.
    #[serde(default)]
    pub tip_offset_mm: [f64; 3],
    /// Start of the evaluation window, in log time (s of board time).
    pub eval_start_s: f64,
    /// End of the evaluation window, in log time (s).
    pub eval_end_s: f64,
    /// Host wall-clock time the run took (s); only on `end`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_s: Option<f64>,
}

impl JsonRecord for RunMarker {
    const TOPIC: Topic = Topic::ExperimentRun;
}

/// The schema of [`axis_name`]'s text.
fn axis_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
    schemars::json_schema!({"type": "string", "enum": ["ap", "rl"]})
}

/// The schema of [`drive_name`]'s text.
fn drive_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
    schemars::json_schema!({"type": "string", "enum": ["zero-slack", "knob"]})
}

/// Drive names in logs and on the command line: `zero-slack`, `knob`.
pub mod drive_name {
    use serde::{Deserialize, Deserializer, Serializer};
    use zeroslack_core::protocol::DriveMode;

    /// Every drive, in the order the names are listed.
    pub const ALL: [DriveMode; 2] = [DriveMode::ZeroSlack, DriveMode::Knob];

    /// `zero-slack` or `knob`.
    pub fn as_str(drive: DriveMode) -> &'static str {
        match drive {
            DriveMode::ZeroSlack => "zero-slack",
            DriveMode::Knob => "knob",
        }
    }

    /// Parses `zero-slack` or `knob` (any case).
    pub fn parse(s: &str) -> Option<DriveMode> {
        ALL.into_iter()
            .find(|d| as_str(*d).eq_ignore_ascii_case(s.trim()))
    }

    /// Serde default: zero-slack.
    pub fn default() -> DriveMode {
        DriveMode::ZeroSlack
    }

    /// Serde: writes the name.
    pub fn serialize<S: Serializer>(drive: &DriveMode, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(as_str(*drive))
    }

    /// Serde: reads the name.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<DriveMode, D::Error> {
        let s = String::deserialize(d)?;
        parse(&s).ok_or_else(|| {
            serde::de::Error::invalid_value(
                serde::de::Unexpected::Str(&s),
                &"a drive: zero-slack or knob",
            )
        })
    }
}

/// Axis names in logs and on the command line: `ap`, `rl`.
pub mod axis_name {
    use serde::{Deserialize, Deserializer, Serializer};
    use zeroslack_core::geometry::Axis;

    /// `ap` or `rl`.
    pub fn as_str(axis: Axis) -> &'static str {
        match axis {
            Axis::Ap => "ap",
            Axis::Rl => "rl",
        }
    }

    /// Parses `ap` or `rl` (any case).
    pub fn parse(s: &str) -> Option<Axis> {
        match s.to_ascii_lowercase().as_str() {
            "ap" => Some(Axis::Ap),
            "rl" => Some(Axis::Rl),
            _ => None,
        }
    }

    /// Serde: writes the name.
    pub fn serialize<S: Serializer>(axis: &Axis, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(as_str(*axis))
    }

    /// Serde: reads the name.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Axis, D::Error> {
        let s = String::deserialize(d)?;
        parse(&s).ok_or_else(|| {
            serde::de::Error::custom(format_args!("axis must be `ap` or `rl`, got `{s}`"))
        })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn sample(position_m: [f64; 3], quaternion: [f64; 4]) -> TrackerSample {
        TrackerSample {
            seq: 0,
            time_s: 0.0,
            position_m,
            quaternion,
        }
    }

    #[test]
    fn measured_tip_angles_follow_the_orientation() {
        let p = pose::model_tip([0.3, -0.2], 0.06).unwrap();
        let m = TipMeasuredRecord::from_sample(&sample(p.position, p.quaternion)).unwrap();
        assert!((m.ap_deg - 0.3_f64.to_degrees()).abs() < 1e-9);
        assert!((m.rl_deg + 0.2_f64.to_degrees()).abs() < 1e-9);
        // The model at the same angles matches exactly.
        let c = TipModelRecord::compare([0.3, -0.2], &pose::Kinematics::arc(0.06), &m).unwrap();
        assert!(c.position_error_mm < 1e-9 && c.angle_error_deg < 1e-6);
        // In one plane: 1 mm off in x, 2 degrees off in AP.
        let p1 = pose::model_tip([0.3, 0.0], 0.06).unwrap();
        let p2 = pose::model_tip([0.3 + 2f64.to_radians(), 0.0], 0.06).unwrap();
        let mut shifted =
            TipMeasuredRecord::from_sample(&sample(p1.position, p2.quaternion)).unwrap();
        shifted.position_mm[0] += 1.0;
        let c =
            TipModelRecord::compare([0.3, 0.0], &pose::Kinematics::arc(0.06), &shifted).unwrap();
        assert!((c.position_error_mm - 1.0).abs() < 1e-9);
        assert!((c.angle_error_deg - 2.0).abs() < 1e-6);
    }

    #[test]
    fn run_marker_json_round_trips() {
        let m = RunMarker {
            phase: RunPhase::End,
            run: 3,
            axis: Axis::Rl,
            trial: 2,
            compensated: true,
            drive: DriveMode::Knob,
            compensator: "directional".into(),
            amplitude_deg: 60.0,
            period_s: 8.0,
            cycles: 2.0,
            l0_mm: 60.0,
            tip_offset_mm: [0.0, -0.7, 0.0],
            eval_start_s: 1.0,
            eval_end_s: 17.0,
            wall_s: Some(0.3),
        };
        let s = serde_json::to_string(&m).unwrap();
        assert!(
            s.contains(r#""axis":"rl""#) && s.contains(r#""phase":"end""#),
            "{s}"
        );
        assert_eq!(serde_json::from_str::<RunMarker>(&s).unwrap(), m);
        let bad = s.replace(r#""rl""#, r#""xy""#);
        let e = serde_json::from_str::<RunMarker>(&bad).unwrap_err();
        assert!(e.to_string().contains("`xy`"));
        // A log written before the drive was recorded is zero-slack.
        let old = s.replace(r#""drive":"knob","#, "");
        assert_ne!(old, s);
        let m0 = serde_json::from_str::<RunMarker>(&old).unwrap();
        assert_eq!(m0.drive, DriveMode::ZeroSlack);
    }
}
