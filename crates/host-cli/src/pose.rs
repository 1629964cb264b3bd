//! Tip poses on the host: the model tip of a desired bending angle (the constant-curvature
//! arc, shifted by the tip's identified offset from it), and the direction and bending angles
//! of a measured (EM tracker) pose.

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

/// The host's kinematics of the tip, what the position errors are measured against: the
/// constant-curvature arc of length `l0` (m) from the section's base ([`model_tip`]), its tip
/// shifted by `tip_offset_m` (m, base frame). The offset is what calibration measures of the
/// tip's position beyond the arc at its measured direction: under its own weight a section
/// whose tip direction the tendons hold sags below the arc by `(w L^4 / 24 + F L^3 / 12) / EI`
/// (weight `w` per length, tip load `F`; 0.8 mm on the default plant), and a tracker's
/// registration to the base adds its own. The board never uses it: it tracks angles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// Bending-section length (m).
    pub l0: f64,
    /// The tip's offset from the arc (m), in the base frame.
    pub tip_offset_m: [f64; 3],
}

impl Kinematics {
    /// The arc alone: no offset.
    pub fn arc(l0: f64) -> Self {
        Self {
            l0,
            tip_offset_m: [0.0; 3],
        }
    }

    /// The model tip for `angles = [ap, rl]` (rad): [`model_tip`], its position shifted by
    /// the offset; the direction is the arc's.
    pub fn tip(&self, angles: [f64; 2]) -> Result<TipPose, GeometryError> {
        if !self.tip_offset_m.iter().all(|v| v.is_finite()) {
            return Err(GeometryError::NonFinite);
        }
        let mut pose = model_tip(angles, self.l0)?;
        for (p, o) in pose.position.iter_mut().zip(self.tip_offset_m) {
            *p += o;
        }
        Ok(pose)
    }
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
    fn the_offset_shifts_the_arcs_tip_and_keeps_its_direction() {
        let arc = model_tip([0.4, -0.3], 0.06).unwrap();
        let k = Kinematics {
            l0: 0.06,
            tip_offset_m: [1e-4, -8e-4, 2e-5],
        };
        let tip = k.tip([0.4, -0.3]).unwrap();
        for i in 0..3 {
            assert!((tip.position[i] - arc.position[i] - k.tip_offset_m[i]).abs() < 1e-15);
            assert_eq!(tip.direction[i], arc.direction[i]);
        }
        assert_eq!(Kinematics::arc(0.06).tip([0.4, -0.3]).unwrap(), arc);
        let bad = Kinematics {
            tip_offset_m: [f64::NAN, 0.0, 0.0],
            ..k
        };
        assert_eq!(bad.tip([0.0, 0.0]), Err(GeometryError::NonFinite));
    }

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
