//! The bending section: the plant's own statics of a tendon-driven section, with what the
//! controller's linear model leaves out.
//!
//! The section (reference length `L`) is a chain of [`SEGMENTS`] pieces of constant curvature
//! `u_j = [ux, uy]_j` (1/m, rotation rates about the body x and y axes). Tendon `i` runs
//! straight along the section at offset `r_i = (x_i, y_i)` from the central axis and is anchored
//! at the tip; its moment arm is `d_i = [-y_i, x_i]`. Cutting the section at `s` and taking the
//! balance of everything distal of the cut (rod and tendons together: the friction between
//! them is internal) gives the moment that the rod's elastic moment carries:
//!
//! ```text
//! m(u(s)) = sum_i T_i(s) d_i + R(s)^T G(s)
//! m(u)    = diag(Kb) u (1 + s_n L^2 u.Kb u / Kbar)           non-linear (stiffening) law
//! T_i(s)  = T_i(0) exp(lambda_i mu_i phi(s))                  capstan in the lumen
//! G(s)    = int_s^L (p(t) - p(s)) x f dt + (p(L) - p(s)) x F_tip    gravity
//! ```
//!
//! The stiffening law is the gradient of the strain energy per length
//! `W(u) = u.Kb u / 2 + s_n L^2 (u.Kb u)^2 / (4 Kbar)`, `Kbar = (Kb_x + Kb_y) / 2` (for equal
//! stiffnesses `u.Kb u / Kbar = |u|^2`: the section is `s_n (L |u|)^2` stiffer at curvature `u`).
//! `phi(s)` is the angle the section has turned through from its base to `s`, `mu_i` the
//! tendon-lumen friction coefficient and `lambda_i` in [-1, 1] the direction of the friction:
//! -1 while the tendon slides toward the motor (pulled: the tension at the anchor is less than
//! at the base), +1 while it slides toward the tip. `lambda_i` follows the tendon's slide in
//! its lumen as a play operator: it moves by `2 dw / band` per slide `dw` of the tendon's end,
//! where `band = mu_i phi(L) T_i(0) L / EA_t` is the slide over which the tension profile turns
//! from one limiting profile to the other (the difference of their stretches). The update is
//! implicit in the change of `w` that the new direction itself causes (`s = dw / d lambda`,
//! from the solve's Jacobian): while the friction turns, the tendon sticks, and its end moves
//! only by the bend that the turning friction brings (a stick zone of `band + 2 s`).
//! `f = rho_l g` is the weight per length, `F_tip = m_tip g` the tip's, `g` the gravity vector in
//! the base frame (the base's orientation in the room). Each segment is balanced at its midpoint.
//!
//! The tendons' paths shorten by `w_i = L d_i . mean(u) + c S` (m, toward the motor): the first
//! term is the bend (exact for straight routing), the second the section's axial compression
//! under the tendons' load, `c = L / EA` and `S = sum_i T_i(0) mean_j exp(lambda_i mu_i phi_j)`
//! (the mean compressive force). The base tension of a tendon whose last sheath node sits at
//! `z_i` is `T_i(0) = k_i max(z_i - w_i, 0)`; the compression couples all tendons, and is
//! solved for exactly on the taut set.
//!
//! [`Bending::solve`] takes Newton steps on all `2 SEGMENTS` curvatures from the previous
//! solution (the Jacobian of the tendons' tensions enters through the mean curvature, so the
//! step is `SEGMENTS` 2x2 solves and one 2x2 Schur complement). The friction factors and the
//! gravity moments are evaluated at the previous solution (a fixed-point iteration that the
//! next solve continues: its contraction factor is about `rho_l g L^3 / Kb` ~ 0.1 for gravity
//! and `mu phi` for friction). The gravity torque twists each segment by `uz = G_z / GJ`
//! (it matters where the section bends out of the vertical plane); the tendons' own torsion
//! (their tangent's lateral part `uz r`) and shear are neglected. The reference Cosserat-rod
//! solve ([`cosserat`]) carries all of it, and `tests/plant_bending_reference.rs` states the
//! difference.

pub mod cosserat;
pub mod kinematics;

use wide::f64x4;

use super::config::{CatheterConfig, TENDONS};
use super::lanes::Lanes;
pub use kinematics::TipPose;
use kinematics::{IDENTITY, Mat3, Vec3, add, arc, cross, mat_mul, mat_t_vec, mat_vec, scale, sub};

/// Pieces of constant curvature the section is divided into in the per-step model (one lane of
/// an `f64x4` each).
pub const SEGMENTS: usize = 4;

/// One value per segment, base first.
type Seg = f64x4;

/// Newton iterations (and halvings of a step) per solve at most.
const MAX_ITER: usize = 16;

/// A Newton step below this (1/m, 6e-6 rad over the default section) ends the solve: the error
/// left is quadratic in it.
const STEP_TOL: f64 = 1e-4;

/// Least friction band (m of tendon slide), so a slack or straight tendon's friction direction
/// still follows its slide.
const MIN_BAND: f64 = 1e-9;

/// The physical values of the bending section (SI), as the plant file gives them.
#[derive(Debug, Clone, PartialEq)]
pub struct Section {
    /// Reference length `L` (m).
    pub length: f64,
    /// Bending stiffness `[Kb_x, Kb_y]` (N*m^2) at small curvature.
    pub kb: [f64; 2],
    /// Torsional stiffness `GJ` (N*m^2) (the Cosserat solve's; the per-step model has no
    /// torsion).
    pub gj: f64,
    /// Axial stiffness `EA` (N).
    pub ea: f64,
    /// Stiffening `s_n` (1/rad^2): the moment is `diag(Kb) u (1 + s_n L^2 u.Kb u / Kbar)`.
    pub stiffening: f64,
    /// Tendon offsets `(x_i, y_i)` from the central axis (m).
    pub offsets: [[f64; 2]; TENDONS],
    /// Friction coefficient of each tendon in its lumen.
    pub lumen_friction: [f64; TENDONS],
    /// Mass per length of the section (kg/m).
    pub mass_per_length: f64,
    /// Mass at the tip (kg): the transducer.
    pub tip_mass: f64,
    /// Gravity in the base frame (m/s^2).
    pub gravity: Vec3,
}

impl Section {
    /// The section of a plant file's `[catheter]` section (converted to SI).
    pub fn from_config(c: &CatheterConfig) -> Self {
        Self {
            length: c.length_mm * 1e-3,
            kb: c.kb_nm2,
            gj: c.torsional_stiffness_nm2,
            ea: c.axial_stiffness_n,
            stiffening: c.stiffening_per_rad2,
            offsets: std::array::from_fn(|i| {
                let x = c.offset_x_mm.get(i).copied().unwrap_or(0.0);
                let y = c.offset_y_mm.get(i).copied().unwrap_or(0.0);
                [x * 1e-3, y * 1e-3]
            }),
            lumen_friction: c.lumen_friction_coefficient,
            mass_per_length: c.mass_per_length_g_per_m * 1e-3,
            tip_mass: c.tip_mass_g * 1e-3,
            gravity: c.gravity_m_per_s2,
        }
    }

    /// Moment arms `d_i = [-y_i, x_i]` (m).
    pub fn arms(&self) -> [[f64; 2]; TENDONS] {
        self.offsets.map(|[x, y]| [-y, x])
    }

    /// The stiffening factor's coefficient `s_n L^2 / Kbar` (1/(N*m^2) * m^2).
    pub fn stiffening_coefficient(&self) -> f64 {
        2.0 * self.stiffening * self.length * self.length / (self.kb[0] + self.kb[1])
    }

    /// Elastic bending moment `diag(Kb) u (1 + s_n L^2 u.Kb u / Kbar)` (N*m) at curvature `u`
    /// (1/m).
    pub fn moment(&self, u: [f64; 2]) -> [f64; 2] {
        let q = self.kb[0] * u[0] * u[0] + self.kb[1] * u[1] * u[1];
        let g = 1.0 + self.stiffening_coefficient() * q;
        [self.kb[0] * u[0] * g, self.kb[1] * u[1] * g]
    }
}

/// What loads the tendons in a solve.
#[derive(Clone, Copy)]
enum Load {
    /// The sheath: base tension `max(a_i - k_i w_i, 0)` (`a` in N, `k` in N/m).
    Sheath { a: Lanes, k: Lanes },
    /// Given base tensions (N).
    Given([f64; TENDONS]),
}

/// The tendons' base tensions at a mean curvature, their derivatives with respect to it, and
/// the compression they cause.
struct TendonState {
    /// Base tensions `T_i(0)` (N).
    t: [f64; TENDONS],
    /// `d T_i / d mean(u)` (N*m).
    grad: [[f64; 2]; TENDONS],
    /// Shortening of every tendon's path by the section's axial compression, `c S` (m).
    compression: f64,
}

/// What a Newton step's Jacobian leaves for the sensitivities: the tensions, the moment law's
/// Jacobian `J` per segment with `1 / det J`, and the Schur matrix `I - mean(J^-1 A)` with its
/// determinant.
#[derive(Clone, Copy)]
struct LastJacobian {
    t: [f64; TENDONS],
    j: [Seg; 4],
    inv_det: Seg,
    m: [f64; 4],
    det: f64,
}

/// The bending section's state and its per-step solve.
#[derive(Debug, Clone, PartialEq)]
pub struct Bending {
    /// The section, its stiffnesses scaled by [`Self::set_stiffness_scale`].
    section: Section,
    /// Stiffnesses at scale 1: `[Kb_x, Kb_y, GJ]`.
    stiffness_nominal: [f64; 3],
    /// Moment arms' x and y components (m).
    arm_x: [f64; TENDONS],
    arm_y: [f64; TENDONS],
    /// Stiffness of each tendon's distal segment `k_i` (N/m).
    k: [f64; TENDONS],
    /// Axial stiffness of each tendon `EA_t` (N).
    tendon_ea: [f64; TENDONS],
    /// Segment curvatures (1/m).
    ux: Seg,
    uy: Seg,
    /// Capstan factors `exp(lambda_i mu_i phi_j)` at each segment's midpoint.
    friction: [Seg; TENDONS],
    /// Angle turned through from the base to each segment's midpoint (rad).
    phi: Seg,
    /// Friction directions `lambda_i` in [-1, 1].
    lambda: [f64; TENDONS],
    /// `d w_i / d lambda_i` at the last solve (m).
    sensitivity: [f64; TENDONS],
    /// Each tendon's end as the friction directions last saw it: `w` plus the change their
    /// update will bring (m).
    slide_ref: [f64; TENDONS],
    /// Base tensions of the last solve (N).
    tension: [f64; TENDONS],
    /// Path shortening `w_i` of the last solve (m).
    ends: Lanes,
    /// Axial shortening of the section (m).
    compression: f64,
    /// Gravity moments in each segment's frame at its midpoint (N*m).
    gx: Seg,
    gy: Seg,
    /// Each segment's twist `uz = G_z / GJ` (1/m) under the gravity torque.
    uz: Seg,
}

impl Bending {
    /// The section at rest (tendons unloaded, in equilibrium under its own weight), pulled by
    /// tendons whose distal segments have stiffness `k` (N/m) and whose axial stiffness is
    /// `tendon_ea` (N).
    pub fn new(section: Section, k: Lanes, tendon_ea: [f64; TENDONS]) -> Self {
        let arms = section.arms();
        let mut b = Self {
            stiffness_nominal: [section.kb[0], section.kb[1], section.gj],
            arm_x: arms.map(|a| a[0]),
            arm_y: arms.map(|a| a[1]),
            section,
            k: k.to_array(),
            tendon_ea,
            ux: Seg::ZERO,
            uy: Seg::ZERO,
            friction: [Seg::ONE; TENDONS],
            phi: Seg::ZERO,
            lambda: [0.0; TENDONS],
            sensitivity: [0.0; TENDONS],
            slide_ref: [0.0; TENDONS],
            tension: [0.0; TENDONS],
            ends: Lanes::splat(0.0),
            compression: 0.0,
            gx: Seg::ZERO,
            gy: Seg::ZERO,
            uz: Seg::ZERO,
        };
        // Tendons unloaded: the section hangs in its own weight.
        let _ = b.settle_for_tensions([0.0; TENDONS], [0.0; TENDONS]);
        b
    }

    /// The section (stiffnesses as scaled now).
    pub fn section(&self) -> &Section {
        &self.section
    }

    /// Each tendon's distal-end displacement `w_i` (m, positive toward the motor): its path's
    /// shortening by the bend and the compression, as of the last solve.
    #[inline(always)]
    pub fn tendon_ends(&self) -> Lanes {
        self.ends
    }

    /// Multiplies the bending and torsional stiffness of the section by `scale` (of its plant
    /// file value; used for drift). A scale that is not finite and > 0 is ignored.
    pub fn set_stiffness_scale(&mut self, scale: f64) {
        if scale.is_finite() && scale > 0.0 {
            let [kx, ky, gj] = self.stiffness_nominal;
            self.section.kb = [kx * scale, ky * scale];
            self.section.gj = gj * scale;
        }
    }

    /// Mean curvature `[kx, ky]` over the section (1/m): `w_i = L d_i . mean + c S`.
    pub fn mean_curvature(&self) -> [f64; 2] {
        [0.25 * self.ux.reduce_add(), 0.25 * self.uy.reduce_add()]
    }

    /// Each segment's curvature `[kx, ky]` (1/m), base first.
    pub fn segment_curvatures(&self) -> [[f64; 2]; SEGMENTS] {
        let (x, y) = (self.ux.to_array(), self.uy.to_array());
        std::array::from_fn(|j| {
            [
                x.get(j).copied().unwrap_or(0.0),
                y.get(j).copied().unwrap_or(0.0),
            ]
        })
    }

    /// Base tensions `T_i(0)` (N) of the last solve.
    pub fn base_tensions(&self) -> [f64; TENDONS] {
        self.tension
    }

    /// Tensions at the anchors `T_i(L) = T_i(0) exp(lambda_i mu_i phi(L))` (N).
    pub fn anchor_tensions(&self) -> [f64; TENDONS] {
        let wrap = self.wrap();
        std::array::from_fn(|i| {
            let (t, l, mu) = (
                at(&self.tension, i),
                at(&self.lambda, i),
                at(&self.section.lumen_friction, i),
            );
            t * (l * mu * wrap).exp()
        })
    }

    /// Friction directions `lambda_i` in [-1, 1] (-1: sliding toward the motor).
    pub fn friction_directions(&self) -> [f64; TENDONS] {
        self.lambda
    }

    /// Axial shortening of the section (m).
    pub fn compression(&self) -> f64 {
        self.compression
    }

    /// The angle the section turns through from base to tip, `sum_j h |u_j|` (rad).
    pub fn wrap(&self) -> f64 {
        let h = self.section.length / SEGMENTS as f64;
        h * (self.ux * self.ux + self.uy * self.uy).sqrt().reduce_add()
    }

    /// The tip's pose in the base frame.
    pub fn tip_pose(&self) -> TipPose {
        let (p, r) = self.chain(|_, _, _, _| ());
        TipPose::from_frame(p, &r)
    }

    /// Solves the section's equilibrium for the tendons' last sheath nodes at `z` (m), from
    /// the present solution; then moves each tendon's friction direction by its slide and
    /// evaluates friction factors and gravity at the new solution for the next solve. A solve
    /// that would produce a non-finite state changes nothing.
    #[inline]
    pub fn solve(&mut self, z: Lanes) {
        let k = Lanes::new(self.k);
        if self.equilibrium(k * z, k) {
            self.follow_slide();
        }
    }

    /// Solves the section's equilibrium for base tensions `max(a_i - k_i w_i, 0)` (N) from the
    /// present solution, friction factors and gravity as they are; returns whether it was
    /// finite (else nothing changed). [`Self::follow_slide`] completes the step.
    #[inline(always)]
    pub fn equilibrium(&mut self, a: Lanes, k: Lanes) -> bool {
        self.newton(Load::Sheath { a, k })
    }

    /// Moves each tendon's friction direction by its slide since the last call and evaluates
    /// friction factors and gravity at the present solution, for the next solve.
    #[inline(always)]
    pub fn follow_slide(&mut self) {
        // The play operator, implicit in the change its own update causes: with the slide
        // `dw = w - w_ref` at fixed friction factors and `s = d w / d lambda`,
        // `d lambda = -2 (dw + s d lambda) / band`, i.e. `d lambda = -2 dw / (band + 2 s)`.
        let ends = self.ends.to_array();
        let wrap = self.wrap();
        let l = self.section.length;
        for i in 0..TENDONS {
            let (Some(lam), Some(w_ref)) = (self.lambda.get_mut(i), self.slide_ref.get_mut(i))
            else {
                continue;
            };
            let band = at(&self.section.lumen_friction, i) * wrap * at(&self.tension, i) * l
                / at(&self.tendon_ea, i);
            let s = at(&self.sensitivity, i).max(0.0);
            let w = at(&ends, i);
            let next =
                (*lam - 2.0 * (w - *w_ref) / (band + 2.0 * s).max(MIN_BAND)).clamp(-1.0, 1.0);
            *w_ref = w + s * (next - *lam);
            *lam = next;
        }
        self.update_friction();
        self.update_gravity();
    }

    /// Sets the friction directions `lambda` (clamped to [-1, 1]) and iterates the
    /// equilibrium under the given base tensions `t` (N) until the curvatures change by less
    /// than `1e-10` 1/m. Returns the iterations taken, or `None` if 500 did not converge (or the
    /// state went non-finite). For comparisons with [`cosserat`] and for tests.
    pub fn settle_for_tensions(
        &mut self,
        t: [f64; TENDONS],
        lambda: [f64; TENDONS],
    ) -> Option<usize> {
        self.lambda = lambda.map(|l| l.clamp(-1.0, 1.0));
        self.update_friction();
        self.update_gravity();
        for it in 1..=500 {
            let (x0, y0) = (self.ux, self.uy);
            if !self.newton(Load::Given(t)) {
                return None;
            }
            self.update_friction();
            self.update_gravity();
            let d = max_lane((self.ux - x0).abs().max((self.uy - y0).abs()));
            if d < 1e-10 {
                return Some(it);
            }
        }
        None
    }

    /// Tensions, their gradient and the compression at mean curvature `ub`.
    #[inline(always)]
    fn tendons(&self, load: Load, ub: [f64; 2]) -> TendonState {
        let l = self.section.length;
        let c = l / self.section.ea;
        let fbar = self.friction.map(|f| 0.25 * f.reduce_add());
        match load {
            Load::Given(t) => {
                let t = t.map(|v| v.max(0.0));
                let s: f64 = t.iter().zip(fbar.iter()).map(|(t, f)| t * f).sum();
                TendonState {
                    t,
                    grad: [[0.0; 2]; TENDONS],
                    compression: c * s,
                }
            }
            Load::Sheath { a, k } => {
                let (a, kk) = (a.to_array(), k.to_array());
                // Tension before compression, `e_i = a_i - k_i L d_i . ub` (N).
                let e: [f64; TENDONS] = std::array::from_fn(|i| {
                    at(&a, i)
                        - at(&kk, i) * l * (at(&self.arm_x, i) * ub[0] + at(&self.arm_y, i) * ub[1])
                });
                // The taut set and the compressive force `S` on it: `S = sum f (e - k c S)`.
                let mut taut = e.map(|v| v > 0.0);
                let mut s = 0.0;
                let mut den = 1.0;
                for _ in 0..=TENDONS {
                    let (mut num, mut d) = (0.0, 1.0);
                    for i in 0..TENDONS {
                        if at_b(&taut, i) {
                            let f = at(&fbar, i);
                            num += f * at(&e, i);
                            d += c * f * at(&kk, i);
                        }
                    }
                    s = num / d;
                    den = d;
                    let next = std::array::from_fn(|i| at(&e, i) - at(&kk, i) * c * s > 0.0);
                    if next == taut {
                        break;
                    }
                    taut = next;
                }
                // d S / d ub = -L sum_taut f k d / den.
                let (mut sx, mut sy) = (0.0, 0.0);
                for i in 0..TENDONS {
                    if at_b(&taut, i) {
                        let fk = at(&fbar, i) * at(&kk, i);
                        sx -= l * fk * at(&self.arm_x, i) / den;
                        sy -= l * fk * at(&self.arm_y, i) / den;
                    }
                }
                let mut t = [0.0; TENDONS];
                let mut grad = [[0.0; 2]; TENDONS];
                for (i, (ti, gi)) in t.iter_mut().zip(grad.iter_mut()).enumerate() {
                    if at_b(&taut, i) {
                        let k = at(&kk, i);
                        *ti = at(&e, i) - k * c * s;
                        *gi = [
                            -k * (l * at(&self.arm_x, i) + c * sx),
                            -k * (l * at(&self.arm_y, i) + c * sy),
                        ];
                    }
                }
                TendonState {
                    t,
                    grad,
                    compression: c * s,
                }
            }
        }
    }

    /// Newton's method on the segment curvatures for `load`, from the present state; stores
    /// the solution, its tensions and tendon ends. Returns false (and changes nothing) if the
    /// result is not finite.
    #[inline(always)]
    fn newton(&mut self, load: Load) -> bool {
        let sec = &self.section;
        let (kbx, kby) = (Seg::splat(sec.kb[0]), Seg::splat(sec.kb[1]));
        let sc = Seg::splat(sec.stiffening_coefficient());
        let (mut ux, mut uy) = (self.ux, self.uy);
        // The last accepted iterate and its residual's norm, for backtracking: where a step
        // changes which tendons are taut, the piecewise-linear tensions can make full steps
        // cycle between two taut sets.
        let mut last: Option<(Seg, Seg, f64)> = None;
        // The last full step's Jacobian, for the friction directions' sensitivities.
        let mut jac: Option<LastJacobian> = None;
        let l = self.section.length;
        for _ in 0..MAX_ITER {
            let ub = [0.25 * ux.reduce_add(), 0.25 * uy.reduce_add()];
            let ts = self.tendons(load, ub);
            let (mx, my) = (kbx * ux, kby * uy);
            let g = Seg::ONE + sc * (mx * ux + my * uy);
            // Residual r = m(u) - sum T f d - G, and A = sum f d (dT/dub)^T, per segment.
            let mut rx = mx * g - self.gx;
            let mut ry = my * g - self.gy;
            let (mut a00, mut a01, mut a10, mut a11) = (Seg::ZERO, Seg::ZERO, Seg::ZERO, Seg::ZERO);
            for i in 0..TENDONS {
                let f = at_seg(&self.friction, i);
                let (dx, dy) = (at(&self.arm_x, i), at(&self.arm_y, i));
                let tf = f * at(&ts.t, i);
                rx -= tf * dx;
                ry -= tf * dy;
                let [gx, gy] = ts.grad.get(i).copied().unwrap_or([0.0; 2]);
                let (fdx, fdy) = (f * dx, f * dy);
                a00 += fdx * gx;
                a01 += fdx * gy;
                a10 += fdy * gx;
                a11 += fdy * gy;
            }
            let norm = (rx * rx + ry * ry).reduce_add();
            if let Some((px, py, pn)) = last
                && norm > pn
            {
                // Halve the step back toward the last iterate and evaluate there.
                ux = Seg::splat(0.5) * (ux + px);
                uy = Seg::splat(0.5) * (uy + py);
                continue;
            }
            last = Some((ux, uy, norm));
            // Jacobian of m(u): diag(Kb) g + 2 c (Kb u) (Kb u)^T, c = s_n L^2 / Kbar.
            let two = sc + sc;
            let j00 = kbx * g + two * mx * mx;
            let j01 = two * mx * my;
            let j10 = j01;
            let j11 = kby * g + two * my * my;
            let inv_det = Seg::ONE / (j00 * j11 - j01 * j10);
            // X = J^-1 A, y = J^-1 r.
            let x00 = (j11 * a00 - j01 * a10) * inv_det;
            let x01 = (j11 * a01 - j01 * a11) * inv_det;
            let x10 = (j00 * a10 - j10 * a00) * inv_det;
            let x11 = (j00 * a11 - j10 * a01) * inv_det;
            let y0 = (j11 * rx - j01 * ry) * inv_det;
            let y1 = (j00 * ry - j10 * rx) * inv_det;
            // (I - mean X) dub = -mean y, then du_j = X_j dub - y_j.
            let m00 = 1.0 - 0.25 * x00.reduce_add();
            let m01 = -0.25 * x01.reduce_add();
            let m10 = -0.25 * x10.reduce_add();
            let m11 = 1.0 - 0.25 * x11.reduce_add();
            let (yb0, yb1) = (0.25 * y0.reduce_add(), 0.25 * y1.reduce_add());
            let det = m00 * m11 - m01 * m10;
            let dbx = (m01 * yb1 - m11 * yb0) / det;
            let dby = (m10 * yb0 - m00 * yb1) / det;
            let dux = x00 * dbx + x01 * dby - y0;
            let duy = x10 * dbx + x11 * dby - y1;
            ux += dux;
            uy += duy;
            let step = max_lane(dux.abs().max(duy.abs()));
            jac = Some(LastJacobian {
                t: ts.t,
                j: [j00, j01, j10, j11],
                inv_det,
                m: [m00, m01, m10, m11],
                det,
            });
            if step < STEP_TOL || step.is_nan() {
                break;
            }
        }
        let sens = jac.map_or([0.0; TENDONS], |j| self.sensitivities(&j));
        let ub = [0.25 * ux.reduce_add(), 0.25 * uy.reduce_add()];
        let ts = self.tendons(load, ub);
        let ends: [f64; TENDONS] = std::array::from_fn(|i| {
            l * (at(&self.arm_x, i) * ub[0] + at(&self.arm_y, i) * ub[1]) + ts.compression
        });
        let finite = (ux.is_finite() & uy.is_finite()).all()
            && ends.iter().chain(ts.t.iter()).all(|v| v.is_finite());
        if !finite {
            return false;
        }
        self.ux = ux;
        self.uy = uy;
        self.tension = ts.t;
        self.compression = ts.compression;
        self.ends = Lanes::new(ends);
        self.sensitivity = sens;
        true
    }

    /// `d w_k / d lambda_k` (m) at the Jacobian of a Newton step: the friction factors'
    /// change `dr_j = -T_k f_kj mu_k phi_j d_k` moves the mean curvature by
    /// `-(I - mean X)^-1 mean(J^-1 dr)`.
    #[inline(always)]
    fn sensitivities(&self, jac: &LastJacobian) -> [f64; TENDONS] {
        let [j00, j01, j10, j11] = jac.j;
        let [m00, m01, m10, m11] = jac.m;
        let (inv_det, det) = (jac.inv_det, jac.det);
        let l = self.section.length;
        std::array::from_fn(|k| {
            let c = at(&jac.t, k) * at(&self.section.lumen_friction, k);
            let w = at_seg(&self.friction, k) * self.phi * Seg::splat(-c);
            let (dx, dy) = (at(&self.arm_x, k), at(&self.arm_y, k));
            let (rx, ry) = (w * dx, w * dy);
            let v0 = 0.25 * ((j11 * rx - j01 * ry) * inv_det).reduce_add();
            let v1 = 0.25 * ((j00 * ry - j10 * rx) * inv_det).reduce_add();
            let bx = (m01 * v1 - m11 * v0) / det;
            let by = (m10 * v0 - m00 * v1) / det;
            l * (dx * bx + dy * by)
        })
    }

    /// Capstan factors `exp(lambda_i mu_i phi_j)`, `phi_j` the angle turned through from the
    /// base to segment `j`'s midpoint, at the present curvatures.
    #[inline(always)]
    fn update_friction(&mut self) {
        let h = self.section.length / SEGMENTS as f64;
        let [a0, a1, a2, a3] =
            (Seg::splat(h) * (self.ux * self.ux + self.uy * self.uy).sqrt()).to_array();
        let phi = Seg::new([
            0.5 * a0,
            a0 + 0.5 * a1,
            a0 + a1 + 0.5 * a2,
            a0 + a1 + a2 + 0.5 * a3,
        ]);
        self.phi = phi;
        for (i, f) in self.friction.iter_mut().enumerate() {
            *f = (phi * (at(&self.lambda, i) * at(&self.section.lumen_friction, i))).exp();
        }
    }

    /// Compressive force in each segment `sum_i T_i f_ij` (N).
    fn axial_loads(&self) -> Seg {
        self.friction
            .iter()
            .zip(self.tension.iter())
            .fold(Seg::ZERO, |acc, (f, t)| acc + *f * *t)
    }

    /// Walks the chain from base to tip, half a segment at a time, calling
    /// `visit(j, midpoint, midpoint frame, axial stretch)` at every segment's midpoint; returns
    /// the tip's position and frame.
    #[inline(always)]
    fn chain(&self, mut visit: impl FnMut(usize, Vec3, &Mat3, f64)) -> (Vec3, Mat3) {
        let half = 0.5 * self.section.length / SEGMENTS as f64;
        let n = self.axial_loads().to_array();
        let (ux, uy, uz) = (self.ux.to_array(), self.uy.to_array(), self.uz.to_array());
        let mut p = [0.0; 3];
        let mut r = IDENTITY;
        for (j, (((x, y), z), n)) in ux
            .iter()
            .zip(uy.iter())
            .zip(uz.iter())
            .zip(n.iter())
            .enumerate()
        {
            let vz = 1.0 - n / self.section.ea;
            let (rh, ph) = arc([*x, *y, *z], half, vz);
            p = add(p, mat_vec(&r, ph));
            r = mat_mul(&r, &rh);
            visit(j, p, &r, vz);
            p = add(p, mat_vec(&r, ph));
            r = mat_mul(&r, &rh);
        }
        (p, r)
    }

    /// Gravity moments at every segment's midpoint, in its frame: each segment's weight at its
    /// midpoint, the distal half of the segment itself at a quarter segment along its tangent,
    /// the tip's weight at the tip (exact for the straight pose). The moment's axial component
    /// twists the segment by `uz = G_z / GJ`.
    fn update_gravity(&mut self) {
        let sec = &self.section;
        let g = sec.gravity;
        if g == [0.0; 3] || (sec.mass_per_length == 0.0 && sec.tip_mass == 0.0) {
            self.gx = Seg::ZERO;
            self.gy = Seg::ZERO;
            self.uz = Seg::ZERO;
            return;
        }
        let h = sec.length / SEGMENTS as f64;
        let w = scale(sec.mass_per_length * h, g);
        let w_tip = scale(sec.tip_mass, g);
        let mut mids = [[0.0; 3]; SEGMENTS];
        let mut frames = [IDENTITY; SEGMENTS];
        let mut stretch = [1.0; SEGMENTS];
        let (tip, _) = self.chain(|j, p, r, vz| {
            if let (Some(m), Some(f), Some(s)) =
                (mids.get_mut(j), frames.get_mut(j), stretch.get_mut(j))
            {
                *m = p;
                *f = *r;
                *s = vz;
            }
        });
        let mut gx = [0.0; SEGMENTS];
        let mut gy = [0.0; SEGMENTS];
        let mut gz = [0.0; SEGMENTS];
        // Distal segments' midpoints, summed from the tip down.
        let mut distal_sum = [0.0; 3];
        let mut distal_count = 0.0;
        for j in (0..SEGMENTS).rev() {
            let (Some(p), Some(r), Some(vz)) = (mids.get(j), frames.get(j), stretch.get(j)) else {
                continue;
            };
            let lever = sub(distal_sum, scale(distal_count, *p));
            let own = scale(0.25 * h * vz, kinematics::z_axis(r));
            let m = add(
                add(cross(lever, w), cross(own, scale(0.5, w))),
                cross(sub(tip, *p), w_tip),
            );
            let body = mat_t_vec(r, m);
            if let (Some(x), Some(y), Some(z)) = (gx.get_mut(j), gy.get_mut(j), gz.get_mut(j)) {
                *x = body[0];
                *y = body[1];
                *z = body[2];
            }
            distal_sum = add(distal_sum, *p);
            distal_count += 1.0;
        }
        self.gx = Seg::new(gx);
        self.gy = Seg::new(gy);
        self.uz = Seg::new(gz) / Seg::splat(self.section.gj);
    }
}

/// `v[i]`, 0 past the end.
#[inline(always)]
fn at(v: &[f64; TENDONS], i: usize) -> f64 {
    v.get(i).copied().unwrap_or(0.0)
}

/// `v[i]`, false past the end.
#[inline(always)]
fn at_b(v: &[bool; TENDONS], i: usize) -> bool {
    v.get(i).copied().unwrap_or(false)
}

/// `v[i]`, zero past the end.
#[inline(always)]
fn at_seg(v: &[Seg; TENDONS], i: usize) -> Seg {
    v.get(i).copied().unwrap_or(Seg::ZERO)
}

/// The largest lane of `v` (NaN if any lane is).
#[inline(always)]
fn max_lane(v: Seg) -> f64 {
    let [a, b, c, d] = v.to_array();
    let m = a.max(b).max(c).max(d);
    if (a + b + c + d).is_nan() {
        f64::NAN
    } else {
        m
    }
}
