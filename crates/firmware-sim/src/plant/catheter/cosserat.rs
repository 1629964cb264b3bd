//! The reference statics of the bending section: a Cosserat rod with tendon routing (Rucker
//! and Webster, "Statics and dynamics of continuum robots with general tendon routing and
//! external loading", IEEE T-RO 27(6), 2011), solved by shooting. Too slow for the 10 kHz step
//! (milliseconds per solve); the per-step model ([`super::Bending`]) is compared with it in
//! `tests/plant_bending_reference.rs`.
//!
//! The rod (reference arc length `s` in [0, L]) is inextensible in shear, extensible along its
//! axis, with bending, torsion and axial stiffness; tendon `i` runs straight at offset
//! `r_i = (x_i, y_i, 0)` in the cross-section and is anchored at the tip. Instead of the rod's
//! own internal force `n` and moment `m` (whose tendon loads involve the tendon's path
//! curvature and so `u'`), the state carries those of rod and tendons together, cut at `s`:
//! `N = n + sum_i T_i t_i` and `M = m + sum_i T_i (R r_i) x t_i`, `t_i` the tendon's unit
//! tangent (base frame). The friction between tendon and lumen is internal to that composite,
//! so it obeys the plain rod equations with the external loads only:
//!
//! ```text
//! p' = R v,   R' = R [u]x,   N' = -rho_l g,   M' = -p' x N
//! T_i' = lambda_i mu_i T_i |u_xy|                  (capstan along the tendon's bend)
//! l_i' = |v + u x r_i|                             (the tendon's path length)
//! ```
//!
//! with `v = [0, 0, 1 + n_z / EA]`, and `u`, `v` from the constitutive law given the composite
//! loads: `R^T M - sum_i T_i r_i x t_i^b = [m_xy(u_xy), GJ u_z]` (the same stiffening law as
//! step model, `m_xy = diag(Kb) u_xy (1 + s_n L^2 u.Kb u / Kbar)`) and
//! `n_z = (R^T N)_z - sum_i T_i t_i^b . e_z`, `t_i^b = (v + u x r_i) / |v + u x r_i|`, solved
//! by fixed-point iteration at every evaluation. The tendon's path curvature in the capstan
//! term is taken as the backbone's bending curvature `|u_xy|` (they differ by `O(|r| |u|)`,
//! 7 % at the largest bend, of a friction term that is itself a few percent).
//!
//! Boundary conditions: at the base `p = 0`, `R = I`, `T_i` the given base tensions,
//! `N = rho_l g L + m_tip g` (everything distal carries its weight); at the tip `M(L) = 0`
//! (the tip's weight acts at the tip). The unknown `M(0)` is found by Newton's method on
//! `M(L)` with a finite-difference Jacobian; the ODEs are integrated by classical RK4.

use super::Section;
use super::kinematics::{
    IDENTITY, Mat3, TipPose, Vec3, add, cross, dot, mat_mul, mat_t_vec, mat_vec, norm, scale,
};
use crate::plant::config::TENDONS;

/// Why a reference solve failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CosseratError {
    /// An input is not finite, a tension is negative, or `steps` is 0.
    #[error("invalid input to the Cosserat solve: {0}")]
    Input(&'static str),
    /// Newton's method did not bring the tip moment below the tolerance.
    #[error(
        "shooting did not converge: tip moment {residual_nm:e} N*m after {iterations} iterations"
    )]
    NotConverged {
        /// `|M(L)|` left (N*m).
        residual_nm: f64,
        /// Iterations taken.
        iterations: usize,
    },
}

/// The solved rod.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Tip pose (base frame).
    pub tip: TipPose,
    /// Tip frame.
    pub frame: Mat3,
    /// Each tendon's path shortening `L - l_i(L)` (m, toward the motor).
    pub tendon_shortening: [f64; TENDONS],
    /// Tensions at the anchors (N).
    pub anchor_tensions: [f64; TENDONS],
    /// Curvature `u` (body frame, 1/m) at the start of every integration step.
    pub curvature: Vec<Vec3>,
    /// Newton iterations taken.
    pub iterations: usize,
}

/// Integration steps of [`solve`] by default (the tip position converges as `steps^-4`; at
/// 400 it is within 1e-9 m of 800).
pub const DEFAULT_STEPS: usize = 400;

/// The state integrated along the rod.
#[derive(Debug, Clone, Copy)]
struct State {
    p: Vec3,
    r: Mat3,
    m: Vec3,
    n: Vec3,
    t: [f64; TENDONS],
    len: [f64; TENDONS],
}

impl State {
    /// `self + h d`, `d` a derivative.
    fn plus(&self, d: &State, h: f64) -> State {
        let v = |a: Vec3, b: Vec3| add(a, scale(h, b));
        State {
            p: v(self.p, d.p),
            r: [
                v(self.r[0], d.r[0]),
                v(self.r[1], d.r[1]),
                v(self.r[2], d.r[2]),
            ],
            m: v(self.m, d.m),
            n: v(self.n, d.n),
            t: std::array::from_fn(|i| get(&self.t, i) + h * get(&d.t, i)),
            len: std::array::from_fn(|i| get(&self.len, i) + h * get(&d.len, i)),
        }
    }
}

/// The problem's constants.
struct Rod<'a> {
    sec: &'a Section,
    offsets: [Vec3; TENDONS],
    lambda: [f64; TENDONS],
    weight_per_length: Vec3,
}

impl Rod<'_> {
    /// Bending curvature for the bending moment `[mx, my]` (body frame): the inverse of
    /// `m = diag(Kb) u g`, `g = 1 + c u.Kb u`, `c = s_n L^2 / Kbar`. With `u = [mx / Kb_x,
    /// my / Kb_y] / g`, `g` is the root >= 1 of `g^3 - g^2 - c (mx^2 / Kb_x + my^2 / Kb_y) = 0`
    /// (Newton from the upper bound `1 + C`, monotone since the cubic is convex and
    /// increasing there).
    fn bending_curvature(&self, mx: f64, my: f64) -> [f64; 2] {
        let [kx, ky] = self.sec.kb;
        let c = self.sec.stiffening_coefficient() * (mx * mx / kx + my * my / ky);
        let mut g = 1.0 + c;
        for _ in 0..60 {
            let f = g * g * g - g * g - c;
            let d = 3.0 * g * g - 2.0 * g;
            let next = g - f / d;
            if next >= g || next.is_nan() {
                break;
            }
            g = next;
        }
        [mx / (kx * g), my / (ky * g)]
    }

    /// Curvature `u` (body frame) and axial stretch `vz` at `y`, from the guess `u`.
    fn strains(&self, y: &State, guess: Vec3) -> (Vec3, f64) {
        let mb0 = mat_t_vec(&y.r, y.m);
        let nb0 = mat_t_vec(&y.r, y.n);
        let (mut u, mut vz) = (guess, 1.0);
        for _ in 0..50 {
            let (mut mb, mut nz) = (mb0, nb0[2]);
            for (ri, ti) in self.offsets.iter().zip(y.t.iter()) {
                let path = add([0.0, 0.0, vz], cross(u, *ri));
                let tangent = scale(1.0 / norm(path), path);
                mb = add(mb, scale(-ti, cross(*ri, tangent)));
                nz -= ti * tangent[2];
            }
            let [ux, uy] = self.bending_curvature(mb[0], mb[1]);
            let next = [ux, uy, mb[2] / self.sec.gj];
            let next_vz = 1.0 + nz / self.sec.ea;
            let change = norm(add(next, scale(-1.0, u))) + (next_vz - vz).abs();
            u = next;
            vz = next_vz;
            if change <= 1e-15 * (1.0 + norm(u)) || change.is_nan() {
                break;
            }
        }
        (u, vz)
    }

    /// The derivative of `y` (and the curvature there).
    fn derivative(&self, y: &State, guess: &mut Vec3) -> State {
        let (u, vz) = self.strains(y, *guess);
        *guess = u;
        let pd = mat_vec(&y.r, [0.0, 0.0, vz]);
        let skew = [[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]];
        let bend = u[0].hypot(u[1]);
        State {
            p: pd,
            r: mat_mul(&y.r, &skew),
            m: scale(-1.0, cross(pd, y.n)),
            n: scale(-1.0, self.weight_per_length),
            t: std::array::from_fn(|i| {
                get(&self.lambda, i) * get(&self.sec.lumen_friction, i) * get(&y.t, i) * bend
            }),
            len: std::array::from_fn(|i| {
                let r = self.offsets.get(i).copied().unwrap_or([0.0; 3]);
                norm(add([0.0, 0.0, vz], cross(u, r)))
            }),
        }
    }

    /// Integrates from the base with base moment `m0`; returns the tip state and, if asked,
    /// the curvature at each step.
    fn shoot(
        &self,
        y0: State,
        m0: Vec3,
        steps: usize,
        mut record: Option<&mut Vec<Vec3>>,
    ) -> State {
        let h = self.sec.length / steps as f64;
        let mut y = State { m: m0, ..y0 };
        let mut guess = [0.0; 3];
        for _ in 0..steps {
            let k1 = self.derivative(&y, &mut guess);
            if let Some(rec) = record.as_deref_mut() {
                rec.push(guess);
            }
            let k2 = self.derivative(&y.plus(&k1, 0.5 * h), &mut guess);
            let k3 = self.derivative(&y.plus(&k2, 0.5 * h), &mut guess);
            let k4 = self.derivative(&y.plus(&k3, h), &mut guess);
            let sum = k1.plus(&k2, 2.0).plus(&k3, 2.0).plus(&k4, 1.0);
            y = y.plus(&sum, h / 6.0);
        }
        y
    }
}

/// Solves the rod for base tensions `base_tensions` (N) and friction directions `lambda` (in
/// [-1, 1]: -1 while the tendon slides toward the motor), with `steps` RK4 steps.
pub fn solve(
    sec: &Section,
    base_tensions: [f64; TENDONS],
    lambda: [f64; TENDONS],
    steps: usize,
) -> Result<Solution, CosseratError> {
    if steps == 0 {
        return Err(CosseratError::Input("steps must be > 0"));
    }
    if !base_tensions.iter().all(|t| t.is_finite() && *t >= 0.0) {
        return Err(CosseratError::Input(
            "base tensions must be finite and >= 0",
        ));
    }
    if !lambda.iter().all(|l| l.is_finite()) {
        return Err(CosseratError::Input("friction directions must be finite"));
    }
    let rod = Rod {
        sec,
        offsets: sec.offsets.map(|[x, y]| [x, y, 0.0]),
        lambda: lambda.map(|l| l.clamp(-1.0, 1.0)),
        weight_per_length: scale(sec.mass_per_length, sec.gravity),
    };
    let l = sec.length;
    let tip_weight = scale(sec.tip_mass, sec.gravity);
    let y0 = State {
        p: [0.0; 3],
        r: IDENTITY,
        m: [0.0; 3],
        n: add(scale(l, rod.weight_per_length), tip_weight),
        t: base_tensions,
        len: [0.0; TENDONS],
    };
    // Start from the frictionless, straight-pose moment: tendons plus the straight weight.
    let ez = [0.0, 0.0, 1.0];
    let mut m0 = add(
        scale(0.5 * l * l, cross(ez, rod.weight_per_length)),
        scale(l, cross(ez, tip_weight)),
    );
    for ([x, y], t) in sec.offsets.iter().zip(base_tensions.iter()) {
        m0 = add(m0, [-y * t, x * t, 0.0]);
    }
    let scale_nm = norm(m0).max(1e-9);
    let tol = 1e-12 * scale_nm;
    let mut f = rod.shoot(y0, m0, steps, None).m;
    let mut iterations = 0;
    while norm(f) > tol && iterations < 40 {
        iterations += 1;
        let eps = 1e-7 * scale_nm;
        let mut jac = [[0.0; 3]; 3];
        for k in 0..3 {
            let mut e = [0.0; 3];
            if let Some(v) = e.get_mut(k) {
                *v = eps;
            }
            let fk = rod.shoot(y0, add(m0, e), steps, None).m;
            for (row, (a, b)) in jac.iter_mut().zip(fk.iter().zip(f.iter())) {
                if let Some(c) = row.get_mut(k) {
                    *c = (a - b) / eps;
                }
            }
        }
        let Some(step) = solve3(&jac, scale(-1.0, f)) else {
            break;
        };
        // Backtrack while the step does not reduce the tip moment.
        let mut alpha = 1.0;
        loop {
            let trial = add(m0, scale(alpha, step));
            let ft = rod.shoot(y0, trial, steps, None).m;
            if norm(ft) < norm(f) || alpha < 1e-3 {
                m0 = trial;
                f = ft;
                break;
            }
            alpha *= 0.5;
        }
    }
    let residual = norm(f);
    if residual > tol.max(1e-14) || residual.is_nan() {
        return Err(CosseratError::NotConverged {
            residual_nm: residual,
            iterations,
        });
    }
    let mut curvature = Vec::with_capacity(steps);
    let tip = rod.shoot(y0, m0, steps, Some(&mut curvature));
    Ok(Solution {
        tip: TipPose::from_frame(tip.p, &tip.r),
        frame: tip.r,
        tendon_shortening: tip.len.map(|v| l - v),
        anchor_tensions: tip.t,
        curvature,
        iterations,
    })
}

/// `a x = b` by Cramer's rule (`None` if `a` is singular).
fn solve3(a: &Mat3, b: Vec3) -> Option<Vec3> {
    let det = dot(a[0], cross(a[1], a[2]));
    if !(det.abs() > 0.0 && det.is_finite()) {
        return None;
    }
    // Columns of a.
    let c = [
        [a[0][0], a[1][0], a[2][0]],
        [a[0][1], a[1][1], a[2][1]],
        [a[0][2], a[1][2], a[2][2]],
    ];
    Some([
        dot(b, cross(c[1], c[2])) / det,
        dot(c[0], cross(b, c[2])) / det,
        dot(c[0], cross(c[1], b)) / det,
    ])
}

/// `v[i]`, 0 past the end.
fn get(v: &[f64; TENDONS], i: usize) -> f64 {
    v.get(i).copied().unwrap_or(0.0)
}
