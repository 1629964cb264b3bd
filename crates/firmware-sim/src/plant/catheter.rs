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

use super::config::TENDONS;

/// The bending section's true values (SI) and its present curvature.
#[derive(Debug, Clone, PartialEq)]
pub struct Bending {
    /// Length `l0` (m).
    pub l0: f64,
    /// Bending stiffness `[Kb_x, Kb_y]` (N*m^2).
    pub kb: [f64; 2],
    /// Moment arms `d_i = [-y_i, x_i]` (m).
    pub arms: [[f64; 2]; TENDONS],
    /// Stiffening coefficient `s` (1/rad^2).
    pub stiffening: f64,
    /// Present curvature `[kx, ky]` (1/m).
    pub q: [f64; 2],
}

/// Newton iterations per solve at most.
const MAX_ITER: usize = 8;

impl Bending {
    /// Distal-end displacement of every tendon at the present curvature, `w_i = l0 d_i . q`
    /// (m).
    pub fn tendon_ends(&self) -> [f64; TENDONS] {
        self.arms
            .map(|d| self.l0 * (d[0] * self.q[0] + d[1] * self.q[1]))
    }

    /// Elastic moment `diag(Kb) q (1 + s t^2)` (N*m) at curvature `q`.
    pub fn elastic_moment(&self, q: [f64; 2]) -> [f64; 2] {
        let t2 = self.l0 * self.l0 * (q[0] * q[0] + q[1] * q[1]);
        let g = 1.0 + self.stiffening * t2;
        [self.kb[0] * q[0] * g, self.kb[1] * q[1] * g]
    }

    /// Solves the moment balance for the tendons' last nodes `z` (m) and segment stiffnesses
    /// `k` (N/m), starting from the present curvature.
    pub fn solve(&mut self, z: &[f64; TENDONS], k: &[f64; TENDONS]) {
        let l0 = self.l0;
        let mut q = self.q;
        for _ in 0..MAX_ITER {
            let m = self.elastic_moment(q);
            let t2 = l0 * l0 * (q[0] * q[0] + q[1] * q[1]);
            let g = 1.0 + self.stiffening * t2;
            let mut r = m;
            // Jacobian [[j00, j01], [j10, j11]].
            let c = 2.0 * self.stiffening * l0 * l0;
            let mut j00 = self.kb[0] * g + c * self.kb[0] * q[0] * q[0];
            let mut j01 = c * self.kb[0] * q[0] * q[1];
            let mut j10 = c * self.kb[1] * q[1] * q[0];
            let mut j11 = self.kb[1] * g + c * self.kb[1] * q[1] * q[1];
            for ((d, zi), ki) in self.arms.iter().zip(z.iter()).zip(k.iter()) {
                let stretch = zi - l0 * (d[0] * q[0] + d[1] * q[1]);
                if stretch > 0.0 {
                    let t = ki * stretch;
                    r[0] -= d[0] * t;
                    r[1] -= d[1] * t;
                    let s = ki * l0;
                    j00 += s * d[0] * d[0];
                    j01 += s * d[0] * d[1];
                    j10 += s * d[1] * d[0];
                    j11 += s * d[1] * d[1];
                }
            }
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
