//! Constant-curvature geometry of the bending section: tip pose from curvature, and bending
//! angles <-> curvature.
//!
//! With `q = [kx, ky]`, `k = |q|` and `t = k l0` (the total bending angle), the tip sits at
//! `p = [ky (1 - cos t) / k^2, -kx (1 - cos t) / k^2, sin t / k]` and points along
//! `[ky sin t / k, -kx sin t / k, cos t]`; its orientation is the rotation by `t` about
//! `[kx, ky, 0] / k`, i.e. the rotation vector `l0 q`. All of it is evaluated through `sinc` so
//! that it is exact and smooth through `k = 0`.

use crate::num::{all_finite, hypot, sinc};

/// Axis of a planar bend: AP bends about x (curvature `kx`), RL about y (`ky`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Axis {
    /// Anterior/posterior: rotation about x, `kx`.
    Ap,
    /// Right/left: rotation about y, `ky`.
    Rl,
}

impl Axis {
    /// Index of this axis in `q = [kx, ky]` and in per-axis angle pairs `[ap, rl]`.
    pub const fn index(self) -> usize {
        match self {
            Self::Ap => 0,
            Self::Rl => 1,
        }
    }
}

/// Bend angles `[ap, rl]` (rad) along axes turned by `angle` (rad) about the catheter's axis,
/// counter-clockwise from AP toward RL: the frame of a tendon layout rotated by `angle`
/// ([`crate::params::CatheterParams::layout_rotation`]), whose pairs each bend along one of
/// its axes. A bend `v` is `u = R(-angle) v` in the frame and `v = R(angle) u` back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BendFrame {
    cos: f64,
    sin: f64,
}

impl BendFrame {
    /// The AP and RL axes themselves.
    pub const IDENTITY: Self = Self { cos: 1.0, sin: 0.0 };

    /// The frame turned by `angle` (rad); the identity for a non-finite angle.
    pub fn new(angle: f64) -> Self {
        if angle.is_finite() {
            Self {
                cos: libm::cos(angle),
                sin: libm::sin(angle),
            }
        } else {
            Self::IDENTITY
        }
    }

    /// The angle (rad) the frame is turned by, in `[-pi, pi]`.
    pub fn angle(&self) -> f64 {
        libm::atan2(self.sin, self.cos)
    }

    /// `v` (AP, RL) in this frame: `R(-angle) v`.
    pub fn to_frame(&self, v: [f64; 2]) -> [f64; 2] {
        [
            self.cos * v[0] + self.sin * v[1],
            -self.sin * v[0] + self.cos * v[1],
        ]
    }

    /// `u` (this frame) in AP and RL: `R(angle) u`.
    pub fn from_frame(&self, u: [f64; 2]) -> [f64; 2] {
        [
            self.cos * u[0] - self.sin * u[1],
            self.sin * u[0] + self.cos * u[1],
        ]
    }
}

/// Pose of the catheter tip relative to the base of the bending section.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipPose {
    /// Tip position (m).
    pub position: [f64; 3],
    /// Unit tangent at the tip.
    pub direction: [f64; 3],
    /// Orientation as a unit quaternion `[w, x, y, z]`.
    pub quaternion: [f64; 4],
    /// Total bending angle `t = |q| l0` (rad), in [0, inf).
    pub bending_angle: f64,
}

/// Errors of the geometric maps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GeometryError {
    /// An input is NaN or infinite.
    NonFinite,
    /// The length is not strictly positive.
    NonPositiveLength,
    /// A direction vector has zero length.
    ZeroDirection,
}

impl core::fmt::Display for GeometryError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFinite => write!(f, "input contains NaN or infinity"),
            Self::NonPositiveLength => write!(f, "bending-section length must be > 0"),
            Self::ZeroDirection => write!(f, "direction vector has zero length"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for GeometryError {}

fn check(q: [f64; 2], l0: f64) -> Result<(), GeometryError> {
    if !all_finite(&[q[0], q[1], l0]) {
        return Err(GeometryError::NonFinite);
    }
    if l0 <= 0.0 {
        return Err(GeometryError::NonPositiveLength);
    }
    Ok(())
}

/// Tip pose of a constant-curvature section of length `l0` (m) at curvature `q` (1/m).
pub fn tip_pose(q: [f64; 2], l0: f64) -> Result<TipPose, GeometryError> {
    check(q, l0)?;
    let [kx, ky] = q;
    let t = hypot(kx, ky) * l0;
    // (1 - cos t) / k^2 = l0^2 (1 - cos t) / t^2 = l0^2 sinc(t/2)^2 / 2, without cancellation.
    let s_half = sinc(0.5 * t);
    let bow = 0.5 * l0 * l0 * s_half * s_half;
    let s = sinc(t);
    let position = [ky * bow, -kx * bow, l0 * s];
    let direction = [ky * l0 * s, -kx * l0 * s, libm::cos(t)];
    // Rotation by t about [kx, ky, 0]/k: q = [cos(t/2), sin(t/2)/k * [kx, ky, 0]].
    let h = 0.5 * l0 * s_half; // sin(t/2) / k
    let quaternion = [libm::cos(0.5 * t), kx * h, ky * h, 0.0];
    Ok(TipPose {
        position,
        direction,
        quaternion,
        bending_angle: t,
    })
}

/// Per-axis bending angles `[ap, rl] = l0 q` (rad) for curvature `q` (1/m): the components of
/// the tip's rotation vector.
pub fn angles_from_curvature(q: [f64; 2], l0: f64) -> Result<[f64; 2], GeometryError> {
    check(q, l0)?;
    Ok([q[0] * l0, q[1] * l0])
}

/// Curvature `q = [ap, rl] / l0` (1/m) for per-axis bending angles (rad).
pub fn curvature_from_angles(angles: [f64; 2], l0: f64) -> Result<[f64; 2], GeometryError> {
    check(angles, l0)?;
    Ok([angles[0] / l0, angles[1] / l0])
}

/// Curvature (1/m) that bends the tip by `angle` (rad) in the plane at `plane` (rad) from +x
/// toward +y (the direction the tip moves in the x-y plane).
pub fn curvature_from_bend(angle: f64, plane: f64, l0: f64) -> Result<[f64; 2], GeometryError> {
    check([angle, plane], l0)?;
    let k = angle / l0;
    // The tip moves along [ky, -kx] / k.
    Ok([-k * libm::sin(plane), k * libm::cos(plane)])
}

/// Per-axis bending angles `[ap, rl]` (rad) of a tip pointing along `direction` (any length),
/// assuming constant curvature: the inverse of the tangent in [`tip_pose`]. This is how a
/// measured sensor orientation becomes bending angles.
pub fn angles_from_direction(direction: [f64; 3]) -> Result<[f64; 2], GeometryError> {
    if !all_finite(&direction) {
        return Err(GeometryError::NonFinite);
    }
    let [x, y, z] = direction;
    let lateral = hypot(x, y);
    if lateral == 0.0 && z == 0.0 {
        return Err(GeometryError::ZeroDirection);
    }
    let t = libm::atan2(lateral, z);
    // Rotation vector components: t / sin t * [-y, x] / |dir| = t * [-y, x] / lateral. The
    // unit vector [-y, x] / lateral is formed first, so nothing overflows however small the
    // lateral part is (a tip pointing straight back, t = pi, keeps its plane).
    if lateral > 0.0 {
        Ok([t * (-y / lateral), t * (x / lateral)])
    } else {
        Ok([0.0, 0.0])
    }
}

/// Angle (rad) between two direction vectors, in [0, pi]; robust for nearly equal vectors.
pub fn angle_between(a: [f64; 3], b: [f64; 3]) -> Result<f64, GeometryError> {
    if !all_finite(&a) || !all_finite(&b) {
        return Err(GeometryError::NonFinite);
    }
    // Scale both to a largest component of 1 so the products cannot overflow or underflow.
    let unit = |v: [f64; 3]| {
        let s = v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        if s > 0.0 { v.map(|x| x / s) } else { v }
    };
    let (a, b) = (unit(a), unit(b));
    let cross = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    let c = hypot(hypot(cross[0], cross[1]), cross[2]);
    let d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    if c == 0.0 && d == 0.0 {
        return Err(GeometryError::ZeroDirection);
    }
    Ok(libm::atan2(c, d))
}

#[cfg(test)]
mod tests {
    use super::*;

    const L0: f64 = 0.06;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn straight_section_points_up() {
        let p = tip_pose([0.0, 0.0], L0).unwrap();
        assert_eq!(p.position, [0.0, 0.0, L0]);
        assert_eq!(p.direction, [0.0, 0.0, 1.0]);
        assert_eq!(p.quaternion, [1.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn quarter_circle_by_hand() {
        // 90 degrees about y (ky > 0): the tip ends at x = r, z = r, pointing along +x.
        let k = core::f64::consts::FRAC_PI_2 / L0;
        let p = tip_pose([0.0, k], L0).unwrap();
        let r = 1.0 / k;
        assert!(close(p.position[0], r, 1e-15));
        assert!(close(p.position[1], 0.0, 1e-15));
        assert!(close(p.position[2], r, 1e-15));
        assert!(close(p.direction[0], 1.0, 1e-15));
        assert!(close(p.direction[2], 0.0, 1e-15));
        // kx > 0 moves the tip toward -y.
        let p = tip_pose([k, 0.0], L0).unwrap();
        assert!(close(p.position[1], -r, 1e-15));
    }

    #[test]
    fn continuous_through_zero_curvature() {
        // The series and the closed form agree where they meet, and the pose is Lipschitz
        // across k = 0 with the analytic slope: dp_x/dky = l0^2 / 2 at 0.
        let mut prev = tip_pose([-0.3e-3, -1e-3], L0).unwrap();
        let mut ky = -1e-3;
        while ky < 1e-3 {
            ky += 1e-6;
            let p = tip_pose([0.3 * ky, ky], L0).unwrap();
            for (a, b) in p.position.iter().zip(prev.position.iter()) {
                // |dp/dk| <= l0^2 / 2 = 1.8e-3 m^2 near 0, so a 1e-6 step moves < 2e-9 m.
                assert!((a - b).abs() < 2e-9, "jump at ky = {ky}");
            }
            prev = p;
        }
        for eps in [1e-3, 1e-5, 1e-7, 1e-9, 1e-12] {
            let p = tip_pose([0.0, eps], L0).unwrap();
            assert!(close(p.position[0] / eps, L0 * L0 / 2.0, 1e-6 * L0 * L0));
        }
        // Across the series threshold t = 1e-4 (x/2 crosses it at t = 2e-4).
        for t in [0.99e-4, 1.01e-4, 1.99e-4, 2.01e-4] {
            let k = t / L0;
            let p = tip_pose([0.0, k], L0).unwrap();
            // p_x = ky (1 - cos t) / k^2 with 1 - cos t = 2 sin^2(t/2), without the series.
            let exact_x = 2.0 * libm::sin(t / 2.0).powi(2) / k;
            assert!(close(
                p.position[0],
                exact_x,
                1e-12 * exact_x.max(1e-30) + 1e-20
            ));
        }
    }

    #[test]
    fn quaternion_rotates_z_onto_direction() {
        let p = tip_pose([12.0, -30.0], L0).unwrap();
        let [w, x, y, z] = p.quaternion;
        // R e_z = [2(xz + wy), 2(yz - wx), 1 - 2(x^2 + y^2)].
        let rz = [
            2.0 * (x * z + w * y),
            2.0 * (y * z - w * x),
            1.0 - 2.0 * (x * x + y * y),
        ];
        for (a, b) in rz.iter().zip(p.direction.iter()) {
            assert!(close(*a, *b, 1e-14));
        }
    }

    #[test]
    fn angles_round_trip_through_direction() {
        for q in [
            [0.0, 0.0],
            [10.0, 0.0],
            [0.0, -25.0],
            [-20.0, 31.0],
            [1e-9, 2e-9],
        ] {
            let p = tip_pose(q, L0).unwrap();
            let a = angles_from_direction(p.direction).unwrap();
            let expect = angles_from_curvature(q, L0).unwrap();
            assert!(
                close(a[0], expect[0], 1e-12) && close(a[1], expect[1], 1e-12),
                "{q:?}"
            );
            let back = curvature_from_angles(a, L0).unwrap();
            assert!(close(back[0], q[0], 1e-9) && close(back[1], q[1], 1e-9));
        }
    }

    #[test]
    fn bend_plane_is_where_the_tip_goes() {
        let q = curvature_from_bend(1.0, 0.0, L0).unwrap();
        let p = tip_pose(q, L0).unwrap();
        assert!(p.position[0] > 0.0 && close(p.position[1], 0.0, 1e-15));
        let q = curvature_from_bend(1.0, core::f64::consts::FRAC_PI_2, L0).unwrap();
        let p = tip_pose(q, L0).unwrap();
        assert!(p.position[1] > 0.0 && close(p.position[0], 0.0, 1e-15));
        assert!(close(p.bending_angle, 1.0, 1e-15));
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert_eq!(tip_pose([f64::NAN, 0.0], L0), Err(GeometryError::NonFinite));
        assert_eq!(
            tip_pose([0.0, 0.0], 0.0),
            Err(GeometryError::NonPositiveLength)
        );
        assert_eq!(
            angles_from_direction([0.0; 3]),
            Err(GeometryError::ZeroDirection)
        );
        assert!(angle_between([1.0, 0.0, 0.0], [f64::INFINITY, 0.0, 0.0]).is_err());
    }
}
