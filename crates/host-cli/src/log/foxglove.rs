//! Foxglove's well-known message types, as the Foxglove SDK defines them (protobuf messages
//! with the SDK's protobuf schemas): `foxglove.FrameTransform` (the measured and model tip
//! frames), `foxglove.SceneUpdate` (the bending section drawn as a line strip along its
//! constant-curvature arc) and `foxglove.Log` (board events, for Foxglove's Log panel).
//!
//! Lengths are in metres, as Foxglove expects. Times are log time (board time) split into
//! seconds and nanoseconds.
//!
//! Frames: `base` is the base of the bending section (z along the undeformed section);
//! `tip_measured` is the EM tracker's tip frame, `tip_model` the model's tip for the desired
//! angle.

use ::foxglove::schemas::{
    Color, Duration, LinePrimitive, Point3, Pose, Quaternion, SceneEntity, Timestamp, Vector3,
    line_primitive, log,
};
pub use ::foxglove::schemas::{FrameTransform, Log as LogMessage, SceneUpdate};
use zeroslack_core::geometry::GeometryError;

use super::topics::{EncodeError, Record, Topic};
use crate::pose;

/// Frame of the bending section's base.
pub const BASE_FRAME: &str = "base";
/// Frame of the measured tip.
pub const TIP_MEASURED_FRAME: &str = "tip_measured";
/// Frame of the model tip.
pub const TIP_MODEL_FRAME: &str = "tip_model";
/// Points per arc in [`bending_section`]: fractions `0, 1/16, ..., 1` of `l0`.
pub const ARC_POINTS: usize = 17;
/// The `name` of the board's [`LogMessage`]s.
pub const BOARD_LOG_NAME: &str = "board";

/// Foxglove `Timestamp` of log time `ns` (seconds saturate at `u32::MAX`, 136 years).
pub fn timestamp(ns: u64) -> Timestamp {
    let sec = u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX);
    let nsec = (ns % 1_000_000_000) as u32;
    Timestamp::new_checked(sec, nsec).unwrap_or(Timestamp::MAX)
}

/// `child`'s pose in [`BASE_FRAME`] at log time `ns`: `position` (m), orientation
/// `[w, x, y, z]` (core's order).
pub fn in_base(ns: u64, child: &str, position: [f64; 3], [w, x, y, z]: [f64; 4]) -> FrameTransform {
    let [px, py, pz] = position;
    FrameTransform {
        timestamp: Some(timestamp(ns)),
        parent_frame_id: BASE_FRAME.to_owned(),
        child_frame_id: child.to_owned(),
        translation: Some(Vector3 {
            x: px,
            y: py,
            z: pz,
        }),
        rotation: Some(Quaternion { x, y, z, w }),
    }
}

/// Severity of a board event in the Log panel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// Normal operation (state changes, configuration).
    Info,
    /// Something the run survives but the operator should see (underrun, lost samples).
    Warning,
    /// A fault.
    Error,
}

/// The board event `kind` (snake case) with `detail` at log time `ns`, as a `foxglove.Log`
/// named [`BOARD_LOG_NAME`]; the message is `kind` or `kind: detail`.
pub fn board_log(ns: u64, severity: Severity, kind: &str, detail: &str) -> LogMessage {
    let level = match severity {
        Severity::Info => log::Level::Info,
        Severity::Warning => log::Level::Warning,
        Severity::Error => log::Level::Error,
    };
    LogMessage {
        timestamp: Some(timestamp(ns)),
        level: level as i32,
        message: if detail.is_empty() {
            kind.to_owned()
        } else {
            format!("{kind}: {detail}")
        },
        name: BOARD_LOG_NAME.to_owned(),
        file: String::new(),
        line: 0,
    }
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
        r#type: line_primitive::Type::LineStrip as i32,
        pose: Some(Pose {
            position: Some(Vector3::default()),
            orientation: Some(Quaternion {
                w: 1.0,
                ..Quaternion::default()
            }),
        }),
        thickness: 0.0012,
        scale_invariant: false,
        points: points
            .into_iter()
            .map(|[x, y, z]| Point3 { x, y, z })
            .collect(),
        color: Some(color),
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

/// The bending section at log time `ns` as entity `bending_section` in [`BASE_FRAME`]: the
/// model arc for the desired angles (blue) and, when given, the arc of constant curvature
/// through the measured tip direction (orange). The arcs are the constant-curvature shape
/// alone: the model tip's frame adds the tip's identified offset from the arc
/// ([`crate::pose::Kinematics`], under a millimetre), the shape does not. Angles `[ap, rl]` in rad, `l0` in m. Each arc
/// has [`ARC_POINTS`] points; the entity lives until replaced (zero lifetime).
pub fn bending_section(
    ns: u64,
    l0: f64,
    desired: [f64; 2],
    measured: Option<[f64; 2]>,
) -> Result<SceneUpdate, GeometryError> {
    let _ = pose::model_tip(desired, l0)?; // validates angles and l0
    let mut lines = vec![arc_line(arc_points(desired, l0, ARC_POINTS)?, MODEL_COLOR)];
    if let Some(m) = measured {
        lines.push(arc_line(arc_points(m, l0, ARC_POINTS)?, MEASURED_COLOR));
    }
    Ok(SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Some(timestamp(ns)),
            frame_id: BASE_FRAME.to_owned(),
            id: "bending_section".to_owned(),
            lifetime: Some(Duration::default()),
            lines,
            ..SceneEntity::default()
        }],
    })
}

/// A Foxglove message on its channel, encoded as the SDK encodes it.
macro_rules! foxglove_record {
    ($($ty:ty => $topic:expr),* $(,)?) => {$(
        impl Record for $ty {
            const TOPIC: Topic = $topic;

            fn encode(&self, buf: &mut Vec<u8>) -> Result<(), EncodeError> {
                ::foxglove::Encode::encode(self, buf).map_err(Into::into)
            }
        }
    )*};
}

foxglove_record!(
    FrameTransform => Topic::Transforms,
    SceneUpdate => Topic::Scene,
    LogMessage => Topic::Log,
);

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
    fn scene_has_both_arcs_at_the_time() {
        let s = bending_section(1_500_000_000, 0.06, [0.3, 0.0], Some([0.2, 0.0])).unwrap();
        let e = &s.entities[0];
        let t = e.timestamp.unwrap();
        assert_eq!((t.sec(), t.nsec()), (1, 500_000_000));
        assert_eq!(e.lines.len(), 2);
        assert_eq!(e.lines[0].points.len(), ARC_POINTS);
        assert_eq!(e.lines[1].color, Some(MEASURED_COLOR));
    }

    #[test]
    fn timestamps_split_and_saturate() {
        let t = timestamp(3_000_000_007);
        assert_eq!((t.sec(), t.nsec()), (3, 7));
        assert_eq!(timestamp(u64::MAX).sec(), u32::MAX);
    }

    #[test]
    fn board_log_levels_and_text() {
        let l = board_log(5, Severity::Error, "fault", "OverTension");
        assert_eq!(l.level, log::Level::Error as i32);
        assert_eq!(l.message, "fault: OverTension");
        assert_eq!(
            board_log(5, Severity::Info, "configured", "").message,
            "configured"
        );
    }
}
