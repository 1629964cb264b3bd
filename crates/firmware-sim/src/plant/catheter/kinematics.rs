//! Vectors, rotations and poses of the bending section: the arc of a piece of constant
//! curvature, and the tip pose the EM sensor sees. The plant's own (the controller's geometry is
//! never called from the plant).
//!
//! Frames: the base frame sits at the base of the bending section with z along the straight
//! section (DESIGN.md). A material frame `R` (rotation matrix, rows listed) takes body
//! components to base components. Curvature `u = [ux, uy]` is the rotation rate about the body
//! x and y axes per metre of reference length, so a positive `uy` turns the tip toward +x and a
//! positive `ux` toward -y.

/// A 3-vector.
pub type Vec3 = [f64; 3];

/// A 3x3 matrix, stored as its rows.
pub type Mat3 = [Vec3; 3];

/// The identity rotation.
pub const IDENTITY: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// `a + b`.
#[inline(always)]
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a - b`.
#[inline(always)]
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `s a`.
#[inline(always)]
pub fn scale(s: f64, a: Vec3) -> Vec3 {
    [s * a[0], s * a[1], s * a[2]]
}

/// `a . b`.
#[inline(always)]
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `|a|`.
#[inline(always)]
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

/// `a x b`.
#[inline(always)]
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `m v`.
#[inline(always)]
pub fn mat_vec(m: &Mat3, v: Vec3) -> Vec3 {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

/// `m^T v`.
#[inline(always)]
pub fn mat_t_vec(m: &Mat3, v: Vec3) -> Vec3 {
    add(add(scale(v[0], m[0]), scale(v[1], m[1])), scale(v[2], m[2]))
}

/// `a b`.
#[inline(always)]
pub fn mat_mul(a: &Mat3, b: &Mat3) -> Mat3 {
    a.map(|row| mat_t_vec(b, row))
}

/// The third column of `m`: where a frame's z axis points.
#[inline(always)]
pub fn z_axis(m: &Mat3) -> Vec3 {
    [m[0][2], m[1][2], m[2][2]]
}

/// `sin x / x`, exact through 0.
#[inline(always)]
pub fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 {
        1.0 - x * x / 6.0
    } else {
        x.sin() / x
    }
}

/// `(1 - cos x) / x^2 = sinc(x/2)^2 / 2`, exact through 0.
#[inline(always)]
pub fn versinc(x: f64) -> f64 {
    let s = sinc(0.5 * x);
    0.5 * s * s
}

/// The rotation `exp([phi]x)` of the rotation vector `phi` (rad), by Rodrigues' formula
/// `I + sinc(t) [phi]x + versinc(t) [phi]x^2`, `t = |phi|`.
pub fn rotation(phi: Vec3) -> Mat3 {
    let t = norm(phi);
    let a = sinc(t);
    let b = versinc(t);
    let [x, y, z] = phi;
    [
        [
            1.0 - b * (y * y + z * z),
            -a * z + b * x * y,
            a * y + b * x * z,
        ],
        [
            a * z + b * x * y,
            1.0 - b * (x * x + z * z),
            -a * x + b * y * z,
        ],
        [
            -a * y + b * x * z,
            a * x + b * y * z,
            1.0 - b * (x * x + y * y),
        ],
    ]
}

/// `(x - sin x) / x^3`, exact through 0.
#[inline(always)]
pub fn cubic_sinc(x: f64) -> f64 {
    if x.abs() < 1e-3 {
        1.0 / 6.0 - x * x / 120.0
    } else {
        (x - x.sin()) / (x * x * x)
    }
}

/// A piece of reference length `h` (m) at constant curvature and twist `u = [ux, uy, uz]`
/// (1/m), shortened by the axial strain `1 - vz`: its rotation `exp(h [u]x)` and the position
/// of its end in its start frame, the integral of `exp(s [u]x) e_z vz` over the piece,
///
/// ```text
/// vz (h e_z + h^2 V [u]x e_z + h^3 W [u]x^2 e_z),   V = (1 - cos t) / t^2,
/// W = (t - sin t) / t^3,   t = h |u|,
/// ```
///
/// with `[u]x e_z = [uy, -ux, 0]` and `[u]x^2 e_z = [ux uz, uy uz, uz^2 - |u|^2]`. Without twist
/// this is `vz [uy (1 - cos t) / k^2, -ux (1 - cos t) / k^2, sin t / k]`; it is smooth through
/// `u = 0`.
pub fn arc(u: Vec3, h: f64, vz: f64) -> (Mat3, Vec3) {
    let [ux, uy, uz] = u;
    let k2 = dot(u, u);
    let t = h * k2.sqrt();
    let v = versinc(t) * h * h;
    let w = cubic_sinc(t) * h * h * h;
    let r = rotation(scale(h, u));
    let p = [
        v * uy + w * ux * uz,
        -v * ux + w * uy * uz,
        h + w * (uz * uz - k2),
    ];
    (r, scale(vz, p))
}

/// The unit quaternion `[w, x, y, z]` (w >= 0) of a rotation matrix (Shepperd's method: the
/// largest of the four squared components is taken first, so nothing cancels).
pub fn quaternion(m: &Mat3) -> [f64; 4] {
    let [[m00, m01, m02], [m10, m11, m12], [m20, m21, m22]] = *m;
    let tr = m00 + m11 + m22;
    let q = if tr >= m00.max(m11).max(m22) {
        let w = 0.5 * (1.0 + tr).max(0.0).sqrt();
        let f = 0.25 / w;
        [w, (m21 - m12) * f, (m02 - m20) * f, (m10 - m01) * f]
    } else if m00 >= m11 && m00 >= m22 {
        let x = 0.5 * (1.0 + m00 - m11 - m22).max(0.0).sqrt();
        let f = 0.25 / x;
        [(m21 - m12) * f, x, (m01 + m10) * f, (m02 + m20) * f]
    } else if m11 >= m22 {
        let y = 0.5 * (1.0 - m00 + m11 - m22).max(0.0).sqrt();
        let f = 0.25 / y;
        [(m02 - m20) * f, (m01 + m10) * f, y, (m12 + m21) * f]
    } else {
        let z = 0.5 * (1.0 - m00 - m11 + m22).max(0.0).sqrt();
        let f = 0.25 / z;
        [(m10 - m01) * f, (m02 + m20) * f, (m12 + m21) * f, z]
    };
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let s = if q[0] < 0.0 { -1.0 / n } else { 1.0 / n };
    q.map(|c| c * s)
}

/// The tip of the bending section in the base frame (noiseless truth).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipPose {
    /// Tip position (m).
    pub position: Vec3,
    /// Unit tangent at the tip (the sensor's z axis).
    pub direction: Vec3,
    /// Orientation, unit quaternion `[w, x, y, z]`.
    pub quaternion: [f64; 4],
    /// Angle between the tip's tangent and the base's z axis (rad), in [0, pi].
    pub bending_angle: f64,
}

impl TipPose {
    /// The pose of the frame `r` at `position`.
    pub fn from_frame(position: Vec3, r: &Mat3) -> Self {
        let direction = z_axis(r);
        let lateral = direction[0].hypot(direction[1]);
        Self {
            position,
            direction,
            quaternion: quaternion(r),
            bending_angle: lateral.atan2(direction[2]),
        }
    }

    /// The per-axis bending angles `[ap, rl]` (rad) a sensor at the tip reports: the tip's
    /// tangent read as a single constant-curvature bend, `t [-dy, dx] / |(dx, dy)|` with `t`
    /// the [`Self::bending_angle`] (a tendon at +x pulled gives `rl > 0`; the straight pose
    /// gives `[0, 0]`).
    pub fn angles(&self) -> [f64; 2] {
        let [x, y, _] = self.direction;
        let lateral = x.hypot(y);
        if lateral > 0.0 {
            let t = self.bending_angle;
            [t * (-y / lateral), t * (x / lateral)]
        } else {
            [0.0, 0.0]
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    fn close(a: Vec3, b: Vec3, tol: f64) -> bool {
        a.iter().zip(b.iter()).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn rotation_is_orthonormal_and_turns_z_the_right_way() {
        let r = rotation([0.3, -1.1, 0.4]);
        let rt_r = mat_mul(
            &[
                [r[0][0], r[1][0], r[2][0]],
                [r[0][1], r[1][1], r[2][1]],
                [r[0][2], r[1][2], r[2][2]],
            ],
            &r,
        );
        for (i, row) in rt_r.iter().enumerate() {
            assert!(close(*row, IDENTITY[i], 1e-15));
        }
        // A rotation about +y turns z toward +x.
        let r = rotation([0.0, 0.5, 0.0]);
        assert!(close(
            z_axis(&r),
            [0.5_f64.sin(), 0.0, 0.5_f64.cos()],
            1e-15
        ));
    }

    #[test]
    fn arc_matches_a_fine_polygon() {
        let (u, h) = ([12.0, -20.0], 0.03);
        let n = 20_000;
        let (mut r, mut p) = (IDENTITY, [0.0; 3]);
        let step = rotation([u[0] * h / n as f64, u[1] * h / n as f64, 0.0]);
        let half = rotation([0.5 * u[0] * h / n as f64, 0.5 * u[1] * h / n as f64, 0.0]);
        for _ in 0..n {
            let mid = mat_mul(&r, &half);
            p = add(p, scale(h / n as f64, z_axis(&mid)));
            r = mat_mul(&r, &step);
        }
        let (ra, pa) = arc([u[0], u[1], 0.0], h, 1.0);
        assert!(close(pa, p, 1e-10), "{pa:?} vs {p:?}");
        for (a, b) in ra.iter().zip(r.iter()) {
            assert!(close(*a, *b, 1e-12));
        }
        // Straight and nearly straight agree.
        let (_, p0) = arc([0.0, 0.0, 0.0], h, 1.0);
        let (_, p1) = arc([1e-9, 0.0, 0.0], h, 1.0);
        assert!(close(p0, [0.0, 0.0, h], 0.0) && close(p0, p1, 1e-12));
    }

    #[test]
    fn twisted_arc_matches_a_fine_polygon() {
        let (u, h) = ([12.0, -20.0, 7.0], 0.03);
        let n = 20_000;
        let (mut r, mut p) = (IDENTITY, [0.0; 3]);
        let step = rotation(scale(h / n as f64, u));
        let half = rotation(scale(0.5 * h / n as f64, u));
        for _ in 0..n {
            let mid = mat_mul(&r, &half);
            p = add(p, scale(h / n as f64, z_axis(&mid)));
            r = mat_mul(&r, &step);
        }
        let (_, pa) = arc(u, h, 1.0);
        assert!(close(pa, p, 1e-10), "{pa:?} vs {p:?}");
    }

    #[test]
    fn quaternion_round_trips_in_every_branch() {
        for phi in [
            [0.0, 0.0, 0.0],
            [0.2, -0.1, 0.05],
            [3.0, 0.1, 0.0],
            [0.0, 3.1, 0.2],
            [0.1, 0.0, -3.0],
        ] {
            let r = rotation(phi);
            let q = quaternion(&r);
            let t = norm(phi);
            let expect_w = (0.5 * t).cos();
            assert!((q[0] - expect_w).abs() < 1e-12, "{phi:?}: {q:?}");
            let s = if t > 0.0 { (0.5 * t).sin() / t } else { 0.5 };
            assert!(
                close([q[1], q[2], q[3]], scale(s, phi), 1e-12),
                "{phi:?}: {q:?}"
            );
        }
    }

    #[test]
    fn sensor_angles_of_single_bends() {
        let r = rotation([0.0, 0.7, 0.0]);
        let a = TipPose::from_frame([0.0; 3], &r).angles();
        assert!((a[0]).abs() < 1e-15 && (a[1] - 0.7).abs() < 1e-15);
        let r = rotation([-0.4, 0.0, 0.0]);
        let a = TipPose::from_frame([0.0; 3], &r).angles();
        assert!((a[0] + 0.4).abs() < 1e-15 && a[1].abs() < 1e-15);
        assert_eq!(
            TipPose::from_frame([0.0; 3], &IDENTITY).angles(),
            [0.0, 0.0]
        );
    }
}
