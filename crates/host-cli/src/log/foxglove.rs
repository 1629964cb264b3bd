//! Foxglove's well-known message types for the 3D panel, in their JSON form:
//! `foxglove.FrameTransform` (the measured and model tip frames) and `foxglove.SceneUpdate`
//! (the bending section drawn as a line strip along its constant-curvature arc).
//!
//! Field names and nesting follow Foxglove's schema definitions so that the 3D panel
//! recognises them by schema name; lengths are in metres, as Foxglove expects. Coordinates
//! are rounded to 1 um and quaternion components to 1e-6 (see [`super::round`]).
//!
//! Frames: `base` is the base of the bending section (z along the undeformed section);
//! `tip_measured` is the EM tracker's tip frame, `tip_model` the model's tip for the desired
//! angle.

use serde::{Deserialize, Serialize};
use zeroslack_core::geometry::GeometryError;

use super::round;
use super::topics::{Record, Topic};
use crate::pose;

/// Frame of the bending section's base.
pub const BASE_FRAME: &str = "base";
/// Frame of the measured tip.
pub const TIP_MEASURED_FRAME: &str = "tip_measured";
/// Frame of the model tip.
pub const TIP_MODEL_FRAME: &str = "tip_model";
/// Points per arc in [`SceneUpdate::bending_section`]: fractions `0, 1/16, ..., 1` of `l0`.
pub const ARC_POINTS: usize = 17;

/// Foxglove `time`: seconds and nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: u64,
    /// Nanoseconds, `0..1e9`.
    pub nsec: u32,
}

impl Time {
    /// From log time (ns).
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// Foxglove `duration`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct Duration {
    /// Seconds.
    pub sec: i64,
    /// Nanoseconds, `0..1e9`.
    pub nsec: u32,
}

/// `foxglove.Vector3` / `foxglove.Point3` (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x (m).
    #[serde(serialize_with = "round::e6")]
    pub x: f64,
    /// y (m).
    #[serde(serialize_with = "round::e6")]
    pub y: f64,
    /// z (m).
    #[serde(serialize_with = "round::e6")]
    pub z: f64,
}

impl From<[f64; 3]> for Vector3 {
    fn from([x, y, z]: [f64; 3]) -> Self {
        Self { x, y, z }
    }
}

/// `foxglove.Quaternion`, `{x, y, z, w}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    #[serde(serialize_with = "round::e6")]
    pub x: f64,
    /// y.
    #[serde(serialize_with = "round::e6")]
    pub y: f64,
    /// z.
    #[serde(serialize_with = "round::e6")]
    pub z: f64,
    /// w.
    #[serde(serialize_with = "round::e6")]
    pub w: f64,
}

impl Quaternion {
    /// From `[w, x, y, z]` (core's order).
    pub fn from_wxyz([w, x, y, z]: [f64; 4]) -> Self {
        Self { x, y, z, w }
    }

    /// The identity rotation.
    pub const IDENTITY: Self = Self {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };
}

/// `foxglove.Color`, components in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha.
    pub a: f64,
}

/// `foxglove.Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position (m).
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `foxglove.FrameTransform`: `child_frame_id`'s pose in `parent_frame_id`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameTransform {
    /// Time of the transform.
    pub timestamp: Time,
    /// Parent frame.
    pub parent_frame_id: String,
    /// Child frame.
    pub child_frame_id: String,
    /// Child origin in the parent frame (m).
    pub translation: Vector3,
    /// Child orientation in the parent frame.
    pub rotation: Quaternion,
}

impl FrameTransform {
    /// `child`'s pose in [`BASE_FRAME`] at log time `ns`: `position` (m), orientation
    /// `[w, x, y, z]`.
    pub fn in_base(ns: u64, child: &str, position: [f64; 3], quaternion_wxyz: [f64; 4]) -> Self {
        Self {
            timestamp: Time::from_ns(ns),
            parent_frame_id: BASE_FRAME.to_owned(),
            child_frame_id: child.to_owned(),
            translation: position.into(),
            rotation: Quaternion::from_wxyz(quaternion_wxyz),
        }
    }
}

impl Record for FrameTransform {
    const TOPIC: Topic = Topic::Transforms;
}

/// `foxglove.KeyValuePair`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeyValuePair {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// `foxglove.LinePrimitive` (the fields Foxglove requires).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinePrimitive {
    /// 0 = line strip, 1 = line loop, 2 = line list.
    #[serde(rename = "type")]
    pub line_type: u8,
    /// Origin of the points in the entity's frame.
    pub pose: Pose,
    /// Thickness (m, or pixels if `scale_invariant`).
    pub thickness: f64,
    /// Whether `thickness` is in screen pixels.
    pub scale_invariant: bool,
    /// Points (m).
    pub points: Vec<Vector3>,
    /// Colour of the whole line.
    pub color: Color,
    /// Per-point colours (empty: use `color`).
    pub colors: Vec<Color>,
    /// Indices into `points` (empty: all in order).
    pub indices: Vec<u32>,
}

/// `foxglove.SceneEntity` with line primitives only; the other primitive lists are always
/// empty (they are required by Foxglove's schema, so they are written as `[]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneEntity {
    /// Time of the entity.
    pub timestamp: Time,
    /// Frame of the entity.
    pub frame_id: String,
    /// Identifier: replaces the previous entity with this id on the topic.
    pub id: String,
    /// Lifetime; zero keeps it until replaced.
    pub lifetime: Duration,
    /// Whether it follows `frame_id` as that frame moves.
    pub frame_locked: bool,
    /// Key-value metadata.
    pub metadata: Vec<KeyValuePair>,
    /// Unused, always empty.
    pub arrows: [u8; 0],
    /// Unused, always empty.
    pub cubes: [u8; 0],
    /// Unused, always empty.
    pub spheres: [u8; 0],
    /// Unused, always empty.
    pub cylinders: [u8; 0],
    /// Line primitives.
    pub lines: Vec<LinePrimitive>,
    /// Unused, always empty.
    pub triangles: [u8; 0],
    /// Unused, always empty.
    pub texts: [u8; 0],
    /// Unused, always empty.
    pub models: [u8; 0],
}

/// `foxglove.SceneUpdate` (no deletions: entities are replaced by id).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneUpdate {
    /// Unused, always empty.
    pub deletions: [u8; 0],
    /// Entities to add or replace.
    pub entities: Vec<SceneEntity>,
}

/// Colour of the model (desired) arc: blue.
pub const MODEL_COLOR: Color = Color {
    r: 0.12,
    g: 0.47,
    b: 0.71,
    a: 1.0,
};
/// Colour of the measured arc: orange.
pub const MEASURED_COLOR: Color = Color {
    r: 1.0,
    g: 0.5,
    b: 0.05,
    a: 1.0,
};

/// Points along the constant-curvature arc of per-axis angles `angles = [ap, rl]` (rad) on a
/// section of length `l0` (m): the tip pose of the section cut at `s = i l0 / (n - 1)`, which
/// for constant curvature `q = angles / l0` is [`zeroslack_core::geometry::tip_pose`]`(q, s)`.
pub fn arc_points(angles: [f64; 2], l0: f64, n: usize) -> Result<Vec<[f64; 3]>, GeometryError> {
    let q = zeroslack_core::geometry::curvature_from_angles(angles, l0)?;
    let mut out = Vec::with_capacity(n);
    out.push([0.0; 3]);
    for i in 1..n {
        let s = l0 * (i as f64) / ((n - 1) as f64);
        out.push(zeroslack_core::geometry::tip_pose(q, s)?.position);
    }
    Ok(out)
}

fn arc_line(points: Vec<[f64; 3]>, color: Color) -> LinePrimitive {
    LinePrimitive {
        line_type: 0,
        pose: Pose {
            position: [0.0; 3].into(),
            orientation: Quaternion::IDENTITY,
        },
        thickness: 0.0012,
        scale_invariant: false,
        points: points.into_iter().map(Vector3::from).collect(),
        color,
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

impl SceneUpdate {
    /// The bending section at log time `ns` as entity `bending_section` in [`BASE_FRAME`]:
    /// the model arc for the desired angles (blue) and, when given, the arc of constant
    /// curvature through the measured tip direction (orange). Angles `[ap, rl]` in rad, `l0`
    /// in m. Each arc has [`ARC_POINTS`] points.
    pub fn bending_section(
        ns: u64,
        l0: f64,
        desired: [f64; 2],
        measured: Option<[f64; 2]>,
    ) -> Result<Self, GeometryError> {
        let _ = pose::model_tip(desired, l0)?; // validates angles and l0
        let mut lines = vec![arc_line(arc_points(desired, l0, ARC_POINTS)?, MODEL_COLOR)];
        if let Some(m) = measured {
            lines.push(arc_line(arc_points(m, l0, ARC_POINTS)?, MEASURED_COLOR));
        }
        Ok(Self {
            deletions: [],
            entities: vec![SceneEntity {
                timestamp: Time::from_ns(ns),
                frame_id: BASE_FRAME.to_owned(),
                id: "bending_section".to_owned(),
                lifetime: Duration::default(),
                frame_locked: false,
                metadata: Vec::new(),
                arrows: [],
                cubes: [],
                spheres: [],
                cylinders: [],
                lines,
                triangles: [],
                texts: [],
                models: [],
            }],
        })
    }
}

impl Record for SceneUpdate {
    const TOPIC: Topic = Topic::Scene;
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    #[test]
    fn arc_ends_at_the_model_tip() {
        let angles = [0.4, -0.9];
        let pts = arc_points(angles, 0.06, ARC_POINTS).unwrap();
        assert_eq!(pts.len(), ARC_POINTS);
        assert_eq!(pts[0], [0.0; 3]);
        let tip = pose::model_tip(angles, 0.06).unwrap().position;
        for (a, b) in pts[ARC_POINTS - 1].iter().zip(tip.iter()) {
            assert!((a - b).abs() < 1e-15);
        }
        // Arc length: consecutive chords add up to slightly less than l0.
        let len: f64 = pts
            .windows(2)
            .map(|w| {
                let d: f64 = w[0]
                    .iter()
                    .zip(w[1].iter())
                    .map(|(a, b)| (a - b).powi(2))
                    .sum();
                d.sqrt()
            })
            .sum();
        assert!(len < 0.06 && len > 0.0599, "{len}");
    }

    #[test]
    fn scene_json_has_every_required_list() {
        let s = SceneUpdate::bending_section(1_500_000_000, 0.06, [0.3, 0.0], Some([0.2, 0.0]))
            .unwrap();
        let v: serde_json::Value = serde_json::to_value(&s).unwrap();
        let e = &v["entities"][0];
        for k in [
            "arrows",
            "cubes",
            "spheres",
            "cylinders",
            "triangles",
            "texts",
            "models",
        ] {
            assert_eq!(e[k], serde_json::json!([]), "{k}");
        }
        assert_eq!(
            e["timestamp"],
            serde_json::json!({"sec": 1, "nsec": 500_000_000})
        );
        assert_eq!(e["lines"].as_array().unwrap().len(), 2);
        assert_eq!(e["lines"][0]["type"], 0);
    }
}
