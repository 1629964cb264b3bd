//! JSON schemas of the log's channels.
//!
//! The `zeroslack.*` schemas describe the records of [`super::records`] exactly (every field
//! required, no other field allowed), so a test that validates every message against its
//! schema catches any drift between the two.
//!
//! The `foxglove.*` schemas describe Foxglove's well-known `FrameTransform` and `SceneUpdate`
//! with the field names, nesting, types and required lists of Foxglove's own schema
//! definitions. The `SceneUpdate` schema spells out the parts zeroslack writes (entities with
//! line primitives) and declares the primitive lists it never fills (arrows, cubes, spheres,
//! cylinders, triangles, texts, models) and `deletions` as arrays that must be empty: every
//! message valid here is valid against Foxglove's full schema.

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

fn time(description: &str) -> Value {
    json!({
        "type": "object",
        "title": "time",
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
        "description": description,
    })
}

fn duration(description: &str) -> Value {
    json!({
        "type": "object",
        "title": "duration",
        "properties": {
            "sec": {"type": "integer"},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
        "description": description,
    })
}

fn xyz(title: &str, description: &str) -> Value {
    json!({
        "title": title,
        "description": description,
        "type": "object",
        "properties": {
            "x": {"type": "number", "description": "x coordinate"},
            "y": {"type": "number", "description": "y coordinate"},
            "z": {"type": "number", "description": "z coordinate"},
        },
        "required": ["x", "y", "z"],
    })
}

fn quaternion(description: &str) -> Value {
    json!({
        "title": "foxglove.Quaternion",
        "description": description,
        "type": "object",
        "properties": {
            "x": {"type": "number", "description": "x value"},
            "y": {"type": "number", "description": "y value"},
            "z": {"type": "number", "description": "z value"},
            "w": {"type": "number", "description": "w value"},
        },
        "required": ["x", "y", "z", "w"],
    })
}

fn color(description: &str) -> Value {
    json!({
        "title": "foxglove.Color",
        "description": description,
        "type": "object",
        "properties": {
            "r": {"type": "number", "description": "Red value between 0 and 1"},
            "g": {"type": "number", "description": "Green value between 0 and 1"},
            "b": {"type": "number", "description": "Blue value between 0 and 1"},
            "a": {"type": "number", "description": "Alpha value between 0 and 1"},
        },
        "required": ["r", "g", "b", "a"],
    })
}

fn pose(description: &str) -> Value {
    json!({
        "title": "foxglove.Pose",
        "description": description,
        "type": "object",
        "properties": {
            "position": xyz("foxglove.Vector3", "Position in 3D space"),
            "orientation": quaternion("Orientation in 3D space"),
        },
        "required": ["position", "orientation"],
    })
}

/// `foxglove.FrameTransform`.
pub fn frame_transform() -> Value {
    json!({
        "title": "foxglove.FrameTransform",
        "description": "A transform between two reference frames in 3D space",
        "type": "object",
        "properties": {
            "timestamp": time("Timestamp of transform"),
            "parent_frame_id": {"type": "string", "description": "Name of the parent frame"},
            "child_frame_id": {"type": "string", "description": "Name of the child frame"},
            "translation": xyz("foxglove.Vector3", "Position of the child frame's origin in the parent frame"),
            "rotation": quaternion("Orientation of the child frame in the parent frame"),
        },
        "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
    })
}

fn line_primitive() -> Value {
    json!({
        "title": "foxglove.LinePrimitive",
        "description": "A series of points connected by lines",
        "type": "object",
        "properties": {
            "type": {
                "title": "foxglove.LineType",
                "description": "Drawing primitive to use for lines",
                "oneOf": [
                    {"title": "LINE_STRIP", "const": 0},
                    {"title": "LINE_LOOP", "const": 1},
                    {"title": "LINE_LIST", "const": 2},
                ],
            },
            "pose": pose("Origin of lines relative to reference frame"),
            "thickness": {"type": "number", "description": "Line thickness"},
            "scale_invariant": {"type": "boolean", "description": "Whether thickness is in screen pixels"},
            "points": {"type": "array", "items": xyz("foxglove.Point3", "A position in 3D space"), "description": "Points along the line"},
            "color": color("Solid color to use for the whole line"),
            "colors": {"type": "array", "items": color("A color in RGBA format"), "description": "Per-point colors"},
            "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}, "description": "Indices into points and colors"},
        },
        "required": ["type", "pose", "thickness", "scale_invariant", "points", "color", "colors", "indices"],
    })
}

fn empty_list(what: &str) -> Value {
    json!({
        "type": "array",
        "maxItems": 0,
        "description": format!("{what} (not used by zeroslack: always empty)"),
    })
}

/// `foxglove.SceneUpdate`.
pub fn scene_update() -> Value {
    json!({
        "title": "foxglove.SceneUpdate",
        "description": "An update to the entities displayed in a 3D scene",
        "type": "object",
        "properties": {
            "deletions": empty_list("Scene entities to delete"),
            "entities": {
                "type": "array",
                "description": "Scene entities to add or replace",
                "items": {
                    "title": "foxglove.SceneEntity",
                    "description": "A visual element in a 3D scene",
                    "type": "object",
                    "properties": {
                        "timestamp": time("Timestamp of the entity"),
                        "frame_id": {"type": "string", "description": "Frame of reference"},
                        "id": {"type": "string", "description": "Identifier for the entity"},
                        "lifetime": duration("Time after which the entity is removed; zero keeps it"),
                        "frame_locked": {"type": "boolean", "description": "Whether the entity follows frame_id"},
                        "metadata": {
                            "type": "array",
                            "items": {
                                "title": "foxglove.KeyValuePair",
                                "type": "object",
                                "properties": {
                                    "key": {"type": "string"},
                                    "value": {"type": "string"},
                                },
                                "required": ["key", "value"],
                            },
                            "description": "Additional metadata",
                        },
                        "arrows": empty_list("Arrow primitives"),
                        "cubes": empty_list("Cube primitives"),
                        "spheres": empty_list("Sphere primitives"),
                        "cylinders": empty_list("Cylinder primitives"),
                        "lines": {"type": "array", "items": line_primitive(), "description": "Line primitives"},
                        "triangles": empty_list("Triangle list primitives"),
                        "texts": empty_list("Text primitives"),
                        "models": empty_list("Model primitives"),
                    },
                    "required": [
                        "timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata",
                        "arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts",
                        "models",
                    ],
                },
            },
        },
        "required": ["deletions", "entities"],
    })
}
