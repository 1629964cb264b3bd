//! Tip poses on the host: the constant-curvature model of a desired bending angle, and the
//! direction and bending angles of a measured (EM tracker) pose.

use zeroslack_core::geometry::{self, Axis, GeometryError, TipPose};

/// The component of a per-axis pair `[ap, rl]` for `axis`.
pub fn on_axis(pair: [f64; 2], axis: Axis) -> f64 {
    let [ap, rl] = pair;
    match axis {
        Axis::Ap => ap,
        Axis::Rl => rl,
    }
}

/// The tip pose the constant-curvature model predicts for per-axis bending angles
/// `angles = [ap, rl]` (rad) on a section of length `l0` (m): `q = angles / l0`, then
/// [`geometry::tip_pose`].
pub fn model_tip(angles: [f64; 2], l0: f64) -> Result<TipPose, GeometryError> {
    let q = geometry::curvature_from_angles(angles, l0)?;
    geometry::tip_pose(q, l0)
}

/// The tip direction `R(q) e_z` of an orientation quaternion `q = [w, x, y, z]` (any non-zero
/// norm; it is normalised): `[2(xz + wy), 2(yz - wx), 1 - 2(x^2 + y^2)] / |q|^2`, which is
/// `[2(xz + wy), 2(yz - wx), w^2 - x^2 - y^2 + z^2] / |q|^2`.
pub fn direction_from_quaternion(q: [f64; 4]) -> Result<[f64; 3], GeometryError> {
    let [w, x, y, z] = q;
    if !q.iter().all(|v| v.is_finite()) {
        return Err(GeometryError::NonFinite);
    }
    let n2 = w * w + x * x + y * y + z * z;
    if n2 == 0.0 || !n2.is_finite() {
        return Err(GeometryError::ZeroDirection);
    }
    Ok([
        2.0 * (x * z + w * y) / n2,
        2.0 * (y * z - w * x) / n2,
        (w * w - x * x - y * y + z * z) / n2,
    ])
}

/// Per-axis bending angles `[ap, rl]` (rad) of a tip with orientation `q = [w, x, y, z]`,
/// assuming constant curvature: [`geometry::angles_from_direction`] of its direction.
pub fn angles_from_quaternion(q: [f64; 4]) -> Result<[f64; 2], GeometryError> {
    geometry::angles_from_direction(direction_from_quaternion(q)?)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn quaternion_direction_matches_core_pose() {
        for angles in [[0.0, 0.0], [0.5, 0.0], [0.0, -1.2], [0.7, 0.9]] {
            let p = model_tip(angles, 0.06).unwrap();
            let d = direction_from_quaternion(p.quaternion).unwrap();
            for (a, b) in d.iter().zip(p.direction.iter()) {
                assert!((a - b).abs() < 1e-12);
            }
            // A scaled quaternion gives the same direction.
            let q2 = p.quaternion.map(|v| 3.0 * v);
            let back = angles_from_quaternion(q2).unwrap();
            assert!((back[0] - angles[0]).abs() < 1e-12 && (back[1] - angles[1]).abs() < 1e-12);
        }
        assert!(direction_from_quaternion([0.0; 4]).is_err());
        assert!(direction_from_quaternion([f64::NAN, 0.0, 0.0, 1.0]).is_err());
    }
}
