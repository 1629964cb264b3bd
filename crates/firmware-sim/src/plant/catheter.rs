//! The bending section: quasi-static moment balance with the plant's true parameters.
//!
//! Tendon `i` runs at offset `(x_i, y_i)`; its moment arm is `d_i = [-y_i, x_i]` (eq 1). At
//! curvature `q` the bending section shortens tendon `i`'s path by `w_i = l0 d_i . q` (m),
//! which is the displacement of the tendon's distal end. The tension of its distal segment is
//! `T_i = k_i max(z_i - w_i, 0)`, with `z_i` the last friction node of the tendon (see
//! [`super::tendon`]). Equilibrium solves
//!
//! ```text
//! R(q) = diag(Kb) q (1 + s t^2) - sum_i d_i T_i(q) = 0,   t = l0 |q|
//! ```
//!
//! `s` is a stiffening the controller's linear model lacks. `R` is the gradient of a convex
//! energy, so Newton's method from the previous substep's `q` converges in one or two
//! iterations; the Jacobian is
//! `diag(Kb)(1 + s t^2) + 2 s l0^2 (Kb q) q^T + l0 sum_(taut i) k_i d_i d_i^T`.

use super::lanes::Lanes;

/// The bending section's true values (SI) and its present curvature.
#[derive(Debug, Clone, PartialEq)]
pub struct Bending {
    /// Length `l0` (m).
    pub l0: f64,
    /// Bending stiffness `[Kb_x, Kb_y]` (N*m^2).
    pub kb: [f64; 2],
    /// Bending stiffness as built (N*m^2); [`Self::set_stiffness_scale`] scales it.
    kb_nominal: [f64; 2],
    /// Moment arms `d_i = [-y_i, x_i]` (m): first components, one lane per tendon.
    pub arm_x: Lanes,
    /// Second components of the moment arms (m).
    pub arm_y: Lanes,
    /// Stiffening coefficient `s` (1/rad^2).
    pub stiffening: f64,
    /// Present curvature `[kx, ky]` (1/m).
    pub q: [f64; 2],
    /// Stiffness of each tendon's distal segment `k_i` (N/m).
    k: Lanes,
    /// Each taut tendon's Jacobian term `l0 k_i d_i d_i^T`, entries `[xx, xy, yx, yy]`.
    terms: [Lanes; 4],
}

/// Newton iterations per solve at most.
const MAX_ITER: usize = 8;

/// `v[0] + v[1] + v[2] + v[3]` added to `acc` in lane order.
#[inline(always)]
fn add_lanes(acc: f64, v: Lanes) -> f64 {
    v.to_array().iter().fold(acc, |s, x| s + x)
}

/// `acc - v[0] - v[1] - v[2] - v[3]` in lane order.
#[inline(always)]
fn sub_lanes(acc: f64, v: Lanes) -> f64 {
    v.to_array().iter().fold(acc, |s, x| s - x)
}

impl Bending {
    /// A straight bending section of length `l0` (m), stiffness `kb` (N*m^2), moment arms
    /// `[arm_x, arm_y]` (m), stiffening `stiffening` (1/rad^2), pulled by tendons whose distal
    /// segments have stiffness `k` (N/m).
    pub fn new(l0: f64, kb: [f64; 2], arms: [Lanes; 2], stiffening: f64, k: Lanes) -> Self {
        let [dx, dy] = arms;
        let s = k * l0;
        Self {
            l0,
            kb,
            kb_nominal: kb,
            arm_x: dx,
            arm_y: dy,
            stiffening,
            q: [0.0; 2],
            k,
            terms: [s * dx * dx, s * dx * dy, s * dy * dx, s * dy * dy],
        }
    }

    /// Sets the bending stiffness to `scale` times its value as built (a drift; ignored
    /// unless finite and positive).
    pub fn set_stiffness_scale(&mut self, scale: f64) {
        if scale.is_finite() && scale > 0.0 {
            self.kb = self.kb_nominal.map(|k| k * scale);
        }
    }

    /// Distal-end displacement of every tendon at the present curvature, `w_i = l0 d_i . q`
    /// (m).
    #[inline(always)]
    pub fn tendon_ends(&self) -> Lanes {
        self.l0 * (self.arm_x * self.q[0] + self.arm_y * self.q[1])
    }

    /// Elastic moment `diag(Kb) q (1 + s t^2)` (N*m) at curvature `q`.
    pub fn elastic_moment(&self, q: [f64; 2]) -> [f64; 2] {
        let t2 = self.l0 * self.l0 * (q[0] * q[0] + q[1] * q[1]);
        let g = 1.0 + self.stiffening * t2;
        [self.kb[0] * q[0] * g, self.kb[1] * q[1] * g]
    }

    /// Solves the moment balance for the tendons' last nodes `z` (m), starting from the
    /// present curvature.
    #[inline(always)]
    pub fn solve(&mut self, z: Lanes) {
        let l0 = self.l0;
        let (dx, dy, k) = (self.arm_x, self.arm_y, self.k);
        let [sxx, sxy, syx, syy] = self.terms;
        let zero = Lanes::splat(0.0);
        let mut q = self.q;
        for _ in 0..MAX_ITER {
            let m = self.elastic_moment(q);
            let t2 = l0 * l0 * (q[0] * q[0] + q[1] * q[1]);
            let g = 1.0 + self.stiffening * t2;
            // Jacobian [[j00, j01], [j10, j11]].
            let c = 2.0 * self.stiffening * l0 * l0;
            let stretch = z - l0 * (dx * q[0] + dy * q[1]);
            let taut = stretch.gt(zero);
            let t = k * stretch;
            let r = [
                sub_lanes(m[0], taut.keep(dx * t)),
                sub_lanes(m[1], taut.keep(dy * t)),
            ];
            let j00 = add_lanes(
                self.kb[0] * g + c * self.kb[0] * q[0] * q[0],
                taut.keep(sxx),
            );
            let j01 = add_lanes(c * self.kb[0] * q[0] * q[1], taut.keep(sxy));
            let j10 = add_lanes(c * self.kb[1] * q[1] * q[0], taut.keep(syx));
            let j11 = add_lanes(
                self.kb[1] * g + c * self.kb[1] * q[1] * q[1],
                taut.keep(syy),
            );
            let det = j00 * j11 - j01 * j10;
            if !(det.is_finite() && det > 0.0) {
                break;
            }
            let dq0 = (j11 * r[0] - j01 * r[1]) / det;
            let dq1 = (j00 * r[1] - j10 * r[0]) / det;
            q[0] -= dq0;
            q[1] -= dq1;
            // Newton's error after a step is quadratic in the step (the tensions are piecewise
            // linear, the stiffening smooth); from the previous substep's solution one step of
            // less than 1e-3 1/m (6e-5 rad over 60 mm) leaves an error far below any noise,
            // and the next substep starts from it.
            if dq0.abs().max(dq1.abs()) < 1e-3 {
                break;
            }
        }
        if q[0].is_finite() && q[1].is_finite() {
            self.q = q;
        }
    }
}
