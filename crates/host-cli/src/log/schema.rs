//! JSON schemas of the log's channels.
//!
//! The `zeroslack.*` schemas describe the records of [`super::records`] exactly (every field
//! required, no other field allowed), so a test that validates every message against its
//! schema catches any drift between the two.
//!
//! The `foxglove.*` channels carry the Foxglove SDK's own protobuf schemas
//! ([`super::Topic::foxglove_schema`]).

use serde_json::{Map, Value, json};

fn num(description: &str) -> Value {
    json!({"type": "number", "description": description})
}

fn int(description: &str) -> Value {
    json!({"type": "integer", "minimum": 0, "description": description})
}

fn string(description: &str) -> Value {
    json!({"type": "string", "description": description})
}

fn numbers(len: Option<usize>, description: &str) -> Value {
    let mut v = json!({"type": "array", "items": {"type": "number"}, "description": description});
    if let (Some(n), Some(obj)) = (len, v.as_object_mut()) {
        obj.insert("minItems".into(), n.into());
        obj.insert("maxItems".into(), n.into());
    }
    v
}

/// A closed object: all `props` required, nothing else allowed.
fn record(title: &str, description: &str, props: &[(&str, Value)]) -> Value {
    let mut properties = Map::new();
    for (k, v) in props {
        properties.insert((*k).to_owned(), v.clone());
    }
    let required: Vec<&str> = props.iter().map(|(k, _)| *k).collect();
    json!({
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": required,
        "additionalProperties": false,
    })
}

/// `zeroslack.Target`.
pub fn target() -> Value {
    record(
        "zeroslack.Target",
        "Board target for one tick: desired bending angle from the trajectory and commanded \
         angle after hysteresis compensation",
        &[
            ("desired_ap_deg", num("Desired AP bending angle (deg)")),
            ("desired_rl_deg", num("Desired RL bending angle (deg)")),
            ("commanded_ap_deg", num("Commanded AP bending angle (deg)")),
            ("commanded_rl_deg", num("Commanded RL bending angle (deg)")),
        ],
    )
}

/// `zeroslack.TipMeasured`.
pub fn tip_measured() -> Value {
    record(
        "zeroslack.TipMeasured",
        "EM tracker sample of the tip in the frame of the bending section's base",
        &[
            (
                "seq",
                int("The tracker's sample number; a gap means samples were lost on its link"),
            ),
            (
                "position_mm",
                numbers(Some(3), "Tip position [x, y, z] (mm)"),
            ),
            (
                "quaternion_wxyz",
                numbers(Some(4), "Tip orientation, unit quaternion [w, x, y, z]"),
            ),
            (
                "ap_deg",
                num("AP bending angle of the measured direction (deg)"),
            ),
            (
                "rl_deg",
                num("RL bending angle of the measured direction (deg)"),
            ),
        ],
    )
}

/// `zeroslack.TipModel`.
pub fn tip_model() -> Value {
    record(
        "zeroslack.TipModel",
        "Constant-curvature model tip for the desired angle at a tracker sample, and its \
         errors against the sample",
        &[
            (
                "position_mm",
                numbers(Some(3), "Model tip position [x, y, z] (mm)"),
            ),
            ("ap_deg", num("Desired AP bending angle (deg)")),
            ("rl_deg", num("Desired RL bending angle (deg)")),
            (
                "position_error_mm",
                num("Distance between model and measured tip (mm)"),
            ),
            (
                "angle_error_deg",
                num("Angle between model and measured tip directions (deg)"),
            ),
        ],
    )
}

/// `zeroslack.Motors`.
pub fn motors() -> Value {
    record(
        "zeroslack.Motors",
        "Per-motor values for one tick, in tendon order",
        &[
            (
                "setpoint_mm",
                numbers(None, "Motor position setpoints (mm)"),
            ),
            (
                "position_mm",
                numbers(None, "Measured motor positions (mm)"),
            ),
            ("force_n", numbers(None, "Motor forces (N)")),
        ],
    )
}

/// `zeroslack.Tendons`.
pub fn tendons() -> Value {
    record(
        "zeroslack.Tendons",
        "Per-tendon tensions for one tick",
        &[("tension_n", numbers(None, "Tendon tensions (N)"))],
    )
}

/// `zeroslack.BoardState`.
pub fn board_state() -> Value {
    record(
        "zeroslack.BoardState",
        "The board's state",
        &[
            ("state", string("State name (snake case), e.g. holding")),
            ("tick", int("Board clock tick (wrapping u32)")),
        ],
    )
}

/// `zeroslack.BoardEvent`.
pub fn board_event() -> Value {
    record(
        "zeroslack.BoardEvent",
        "An event the board reported",
        &[
            ("tick", int("Board clock tick of the event")),
            (
                "kind",
                string("Event kind (snake case), e.g. state_changed, fault"),
            ),
            ("detail", string("Human-readable detail, may be empty")),
        ],
    )
}

/// `zeroslack.BoardStatus`.
pub fn board_status() -> Value {
    record(
        "zeroslack.BoardStatus",
        "The board's status report and link counters",
        &[
            ("state", string("State name (snake case)")),
            ("tick", int("Board clock tick")),
            ("queue_depth", int("Trajectory points in the board's queue")),
            ("frames_ok", int("Frames the board decoded")),
            ("crc_errors", int("Frames dropped for a bad CRC")),
            ("malformed", int("Frames the board could not parse")),
            ("nacks", int("Nacks the board sent")),
            ("duplicates", int("Duplicate frames received")),
            ("out_of_order", int("Frames received out of order")),
            ("retransmissions", int("Frames the host sent again")),
            ("fault", string("Current fault, empty when none")),
        ],
    )
}

/// `zeroslack.RunMarker`.
pub fn run_marker() -> Value {
    let mut v = record(
        "zeroslack.RunMarker",
        "Start or end of one experiment run (axis, trial, with or without compensation)",
        &[
            (
                "phase",
                json!({"type": "string", "enum": ["start", "end"], "description": "start or end"}),
            ),
            ("run", int("Run index in the experiment, from 0")),
            (
                "axis",
                json!({"type": "string", "enum": ["ap", "rl"], "description": "Axis of the sinusoid"}),
            ),
            ("trial", int("Trial number, from 1")),
            (
                "compensated",
                json!({"type": "boolean", "description": "Hysteresis compensation on"}),
            ),
            (
                "drive",
                json!({"type": "string", "enum": ["zero-slack", "knob"], "description": "How the board drove the tendons"}),
            ),
            ("compensator", string("Compensator description")),
            ("amplitude_deg", num("Sinusoid amplitude (deg)")),
            ("period_s", num("Sinusoid period (s)")),
            ("cycles", num("Full-amplitude cycles")),
            ("l0_mm", num("Bending-section length of the model (mm)")),
            (
                "eval_start_s",
                num("Start of the evaluation window, log time (s)"),
            ),
            (
                "eval_end_s",
                num("End of the evaluation window, log time (s)"),
            ),
            (
                "wall_s",
                num("Host wall-clock time of the run (s), on end only"),
            ),
        ],
    );
    // `wall_s` is optional.
    if let Some(req) = v.get_mut("required").and_then(Value::as_array_mut) {
        req.retain(|k| k != "wall_s");
    }
    v
}
