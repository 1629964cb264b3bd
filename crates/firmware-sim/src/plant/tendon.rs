//! Tendon-sheath transmission: elastic tendons with distributed friction along their sheaths
//! through the proximal shaft, solved to exact quasi-static equilibrium at every step.
//!
//! # Discretisation
//!
//! The sheath (length `L`) is cut into `n` equal friction elements of length `l_e = L / n`;
//! node `j = 1 ..= n` sits in the middle of element `j` and carries that element's friction.
//! The tendon is `n + 1` elastic segments: segment 0 from the spool (displacement `u_0`, the
//! free length `L_f` in the handle plus half an element), segments `1 .. n-1` of length `l_e`
//! between nodes, segment `n` from node `n` to the tip (half an element plus the bending
//! section). Displacements are positive toward the motor (pulled). Segment `j` of stiffness
//! `k_j = EA / l_j` carries
//!
//! ```text
//! T_j = k_j max(u_j - u_{j+1} + p_j, 0)
//! ```
//!
//! (it never pushes: a tendon paid out past its unloaded length goes slack). The prestretch
//! `p_j` is minus the shortening of the tendon's path over that segment: `p_0` holds `-slack`
//! at magnetic contact; every segment holds `-d_i . int q ds`, the shaft's bend
//! ([`super::routing`]), and `-eps_j l_s`, the shaft's axial compression under the tendons'
//! load (`eps_j = sum_i T_ij / EA_shaft` over the segment's sheath length `l_s`).
//!
//! # Friction
//!
//! Coulomb friction along the contact, with the normal load of a tendon pressed into a curved
//! sheath (`N = T kappa` per unit length, the capstan law `dT/ds = -+ mu kappa T`), plus a
//! tension-independent part `f` (the sheath's own preload) and a small viscous part. Element
//! `j` wraps the tendon through `phi_j = int |q| ds` and holds, with `a_j = mu phi_j / 2` (the
//! trapezoidal rule of the capstan integral, second order in `phi_j`):
//!
//! ```text
//! stick:  |T_{j-1} - T_j| <= a_j (T_{j-1} + T_j) + f_j
//! slip:   T_{j-1} - T_j = s (a_j (T_{j-1} + T_j) + f_j) + c_v,j v_j,   s = sign(v_j) = +-1
//! ```
//!
//! with `v_j = (u_j - u_j^prev) / h` over the step `h`. Across a fully slipping sheath the
//! tension ratio is `prod_j (1 - s a_j) / (1 + s a_j) -> exp(-s mu Phi)` as `n` grows.
//!
//! # Solve
//!
//! Every step solves the chain to its exact equilibrium by an active-set (complementarity)
//! method: each node is stuck (`u_j = u_j^prev`), slipping toward the motor or away, each
//! segment taut or slack. For a guessed set the equations are linear and tridiagonal (slip
//! rows `-alpha u_{j-1} + (alpha + beta + c) u_j - beta u_{j+1} = r` with
//! `alpha = k_{j-1} (1 - s a_j)`, `beta = k_j (1 + s a_j)`, `c = c_v / h`; stuck rows
//! `u_j = u_j^prev`), diagonally dominant, and solved exactly by the Thomas algorithm. The
//! set is then checked: a stuck node whose tension difference exceeds its capacity slips in
//! its direction, a slipping node that moved against its direction sticks, a taut segment
//! with negative stretch goes slack and a slack one with positive stretch taut; this repeats
//! until the set is consistent. It starts from the previous step's set, which under a slow
//! motion is right or one node off, so a step takes one or two solves (1.4 on average over the
//! paper's protocol). The first [`FLIP_ALL_SOLVES`] solves change every inconsistency at
//! once; after that each lane changes only its most proximal one per solve (a single-pivot
//! rule: changing all at once can cycle where slack segments meet slipping nodes). A front
//! of slip or of slack advances by at least one element per solve, so a cold start (every
//! node stuck, the spool pulled) takes about `n` solves. At most [`max_solves`]`(n) = 4 n + 8`
//! are made per step; a step that reaches the bound keeps its last solve and is counted
//! ([`SolveStats::unconverged`]; every test that runs the plant asserts that count is zero).
//! Nodes without friction slide always (either sign gives the same equations), and a node
//! between two slack segments stays: neither has a set to search.
//!
//! The four tendons are four lanes of one solve ([`Lanes`]), each with its own set; the
//! chain is stored node-major.
//!
//! The distal end `w` is not fixed: it is where the bending section settles under the distal
//! tensions. For a set the last node is affine in it after the forward sweep
//! (`u_n = d_n + b_n w`, `b_n = beta_n / pivot_n`), so each solve hands the section the
//! distal segment as a spring ([`EndSpring`]), the section solves its equilibrium against it
//! (coupling the lanes), and the back substitution completes the chain for the `w` it
//! returns: chain and section agree at every solve ([`Tendons::solve_with_end`]).
//!
//! The tridiagonal matrix depends only on the set, the friction factors `a_j`, the stiffnesses
//! and the step `h`, not on the positions or the prestretch. Its factorisation (each row's
//! `alpha`, `beta`, `1 / pivot` and `g`) is kept and reused until one of those changes, which
//! under a slow motion is most steps: a reused solve is the forward substitution of the right
//! side and the back substitution, the same IEEE operations on the same values as a fresh one
//! (results bit for bit unchanged) without the chain of divisions. Where every node of every
//! lane is held (stuck, or unable to move), the solution is the previous positions and no
//! solve is made at all. A `Tendons` is solved with one [`TendonParams`] throughout (the
//! plant's are fixed): the stiffnesses are not checked for change.

use super::lanes::{Lanes, Mask};

/// Most tridiagonal solves per step for `n` nodes: `4 n + 8` (see the module's documentation).
pub fn max_solves(n: usize) -> u32 {
    u32::try_from(n)
        .unwrap_or(u32::MAX / 4)
        .saturating_mul(4)
        .saturating_add(8)
}

/// Solves after which each lane changes only its most proximal inconsistency per solve (a
/// single-pivot rule: changing every inconsistency at once can cycle near slack segments).
pub const FLIP_ALL_SOLVES: u32 = 4;

/// A stuck node slips once its tension difference exceeds its capacity by this (N).
const FORCE_TOL: f64 = 1e-10;
/// A slipping node sticks once it moved against its direction by this (m); a segment changes
/// between taut and slack once its stretch is past zero by this (m).
const LENGTH_TOL: f64 = 1e-14;

/// The tendons' fixed values in SI units, one lane per tendon.
#[derive(Debug, Clone, PartialEq)]
pub struct TendonParams {
    /// Stiffness `k_j = EA / l_j` of each segment (N/m), proximal first (`n + 1`).
    pub k: Vec<Lanes>,
    /// Slack at contact (m of tendon).
    pub slack: Lanes,
    /// Tension-independent friction of each element (N).
    pub f: Lanes,
    /// Viscous drag of each element (N*s/m).
    pub cv: Lanes,
    /// Length of sheath in each segment (m), proximal first (`n + 1`): what the shaft's
    /// compression shortens.
    pub sheath_len: Vec<f64>,
    /// `1 / EA` of the shaft (1/N); 0 for an incompressible shaft.
    pub shaft_compliance: f64,
}

impl TendonParams {
    /// Number of friction nodes.
    pub fn nodes(&self) -> usize {
        self.k.len().saturating_sub(1).max(1)
    }

    /// Stiffness of the distal segments (N/m).
    pub fn distal_k(&self) -> Lanes {
        self.k.last().copied().unwrap_or_default()
    }
}

/// A chain's distal segment seen from its distal end `w` (m), for the present set:
/// tension `max(a - k w, 0)` (N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EndSpring {
    /// Tension at `w = 0` (N).
    pub a: Lanes,
    /// Stiffness (N/m): the distal segment's in series with the chain behind it.
    pub k: Lanes,
}

/// How the solves went since the tendons were built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SolveStats {
    /// Steps solved.
    pub steps: u64,
    /// Tridiagonal solves made, over all steps.
    pub solves: u64,
    /// Most solves any step took.
    pub most_solves: u32,
    /// Steps that reached [`max_solves`] without a consistent set.
    pub unconverged: u64,
}

/// The state of the four tendons.
#[derive(Debug, Clone, PartialEq)]
pub struct Tendons {
    /// Node displacements (m), `n`.
    u: Vec<Lanes>,
    /// Node states: -1, 0 (stuck), +1 (slipping toward the motor), `n`.
    slip: Vec<Lanes>,
    /// Segment states, `n + 1`.
    taut: Vec<Mask>,
    /// Prestretch of each segment (m), `n + 1`: slack, the shaft's bend and compression.
    pre: Vec<Lanes>,
    /// Path shortening by the shaft's bend (m), `n + 1`.
    bend: Vec<Lanes>,
    /// Compressive strain of the shaft over each segment, `n + 1`.
    strain: Vec<f64>,
    /// Capstan factor `a_j = mu phi_j / 2` of each element, `n`.
    a: Vec<Lanes>,
    /// Thomas scratch: `g_j = beta_j / pivot_j` and the forward-substituted right side.
    g: Vec<Lanes>,
    d: Vec<Lanes>,
    /// The kept factorisation ([`Factor`]), valid for the drag `c = c_v / h` it was made with.
    factor: Vec<Factor>,
    factor_c: Option<Lanes>,
    /// Every node of every lane is held under the kept factorisation.
    all_held: bool,
    /// The proximal ends of the last solve (m) and `c = d u_1 / d u_0` there: between solves
    /// the first node follows the spool as `u_1 + c (u_0 - u_0^solve)`, the chain's linear
    /// response for its set with the distal ends held.
    solved_u0: Lanes,
    follow: Lanes,
    stats: SolveStats,
}

/// One row of the kept factorisation of the chain's tridiagonal matrix.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Factor {
    /// Sub- and super-diagonal couplings `alpha_j`, `beta_j` (N/m; 0 on a slack segment).
    alpha: Lanes,
    beta: Lanes,
    /// `1 / pivot_j` (m/N; 1 on a held row).
    inv_pivot: Lanes,
    /// Rows that keep their node in place.
    held: Mask,
}

fn lane(v: &Lanes, l: usize) -> f64 {
    v.get(l).unwrap_or(0.0)
}

/// `max(x, 0)` by one comparison.
#[inline(always)]
pub fn positive_part(x: f64) -> f64 {
    if x > 0.0 { x } else { 0.0 }
}

impl Tendons {
    /// Unloaded, straight tendons with `n >= 1` friction nodes, all stuck and slack, slack
    /// `slack` (m) on the proximal segment.
    pub fn new(n: usize, slack: Lanes) -> Self {
        let n = n.max(1);
        let zero = Lanes::splat(0.0);
        let mut pre = vec![zero; n + 1];
        if let Some(p) = pre.first_mut() {
            *p = -slack;
        }
        Self {
            u: vec![zero; n],
            slip: vec![zero; n],
            taut: vec![Mask::splat(false); n + 1],
            pre,
            bend: vec![zero; n + 1],
            strain: vec![0.0; n + 1],
            a: vec![zero; n],
            g: vec![zero; n],
            d: vec![zero; n],
            factor: vec![Factor::default(); n],
            factor_c: None,
            all_held: false,
            solved_u0: zero,
            follow: zero,
            stats: SolveStats::default(),
        }
    }

    /// Number of friction nodes.
    pub fn len(&self) -> usize {
        self.u.len()
    }

    /// Always false: there is at least one node.
    pub fn is_empty(&self) -> bool {
        self.u.is_empty()
    }

    /// How the solves went.
    pub fn stats(&self) -> SolveStats {
        self.stats
    }

    /// Sets the friction: coefficient `mu` per tendon and the wrap angle `wrap` (rad) of each
    /// element (`n` values; missing ones are straight).
    pub fn set_friction(&mut self, mu: Lanes, wrap: &[f64]) {
        for (j, a) in self.a.iter_mut().enumerate() {
            *a = mu * (0.5 * wrap.get(j).copied().unwrap_or(0.0));
        }
        self.factor_c = None;
    }

    /// Sets the path shortening (m) of every segment by the shaft's bend (`n + 1` values).
    pub fn set_bend(&mut self, shortening: &[Lanes], p: &TendonParams) {
        for (j, b) in self.bend.iter_mut().enumerate() {
            *b = shortening.get(j).copied().unwrap_or_default();
        }
        self.update_prestretch(p);
    }

    fn update_prestretch(&mut self, p: &TendonParams) {
        for (j, pre) in self.pre.iter_mut().enumerate() {
            let bend = self.bend.get(j).copied().unwrap_or_default();
            let squeeze = self.strain.get(j).copied().unwrap_or(0.0)
                * p.sheath_len.get(j).copied().unwrap_or(0.0);
            let slack = if j == 0 { p.slack } else { Lanes::splat(0.0) };
            *pre = -(slack + bend) - squeeze;
        }
    }

    /// Every node's displacements (m), proximal first.
    pub fn all_nodes(&self) -> Vec<Lanes> {
        self.u.clone()
    }

    /// The largest distance (m) any node of any lane is from where `nodes` has it.
    pub fn largest_move_since(&self, nodes: &[Lanes]) -> f64 {
        self.u
            .iter()
            .zip(nodes)
            .flat_map(|(a, b)| (*a - *b).abs().to_array())
            .fold(0.0, f64::max)
    }

    /// Starts the solve statistics afresh.
    pub fn reset_stats(&mut self) {
        self.stats = SolveStats::default();
    }

    /// Displacements (m) of every friction node of tendon `i`, proximal first.
    pub fn nodes(&self, i: usize) -> Vec<f64> {
        self.u.iter().map(|n| lane(n, i)).collect()
    }

    /// Where the distal segments start, as the bending section sees them (m): the last node's
    /// displacement plus the distal segment's prestretch, so that the distal tension is
    /// `k_n max(z - w, 0)`.
    pub fn last_nodes(&self) -> Lanes {
        self.u.last().copied().unwrap_or_default() + self.pre.last().copied().unwrap_or_default()
    }

    /// Tensions (N) of the proximal segments for proximal-end displacements `u0` (m): what the
    /// spools carry. `T_0 = k_0 max(u_0 - u_1 + p_0, 0)`, the first node `u_1` following the
    /// spool since the last solve by the chain's linear response ([`Self::first_node`]).
    #[inline(always)]
    pub fn proximal_tensions(&self, u0: Lanes, p: &TendonParams) -> Lanes {
        let k0 = p.k.first().copied().unwrap_or_default();
        let p0 = self.pre.first().copied().unwrap_or_default();
        k0 * (u0 - self.first_node(u0) + p0).positive_part()
    }

    /// Where the first node is (m) for proximal ends at `u0` (m): the last solve's, moved by
    /// `c (u_0 - u_0^solve)` with `c = d u_1 / d u_0` of the chain's equations for its set
    /// with the distal ends held (0 where the first node sticks), so that between solves the
    /// spool feels the chain's stiffness for its set, not the proximal segment's alone.
    #[inline(always)]
    pub fn first_node(&self, u0: Lanes) -> Lanes {
        self.u.first().copied().unwrap_or_default() + self.follow * (u0 - self.solved_u0)
    }

    /// Tensions (N) of the distal segments for distal-end displacements `w` (m).
    pub fn distal_tensions(&self, w: Lanes, p: &TendonParams) -> Lanes {
        p.distal_k() * (self.last_nodes() - w).positive_part()
    }

    /// Tensions (N) of every segment of tendon `i`, proximal first, for end displacements
    /// `u0` and `w` (m).
    pub fn segment_tensions(&self, i: usize, u0: f64, w: f64, p: &TendonParams) -> Vec<f64> {
        let n = self.u.len();
        (0..=n)
            .map(|j| {
                let left = if j == 0 {
                    u0
                } else {
                    self.u.get(j - 1).map_or(0.0, |v| lane(v, i))
                };
                let right = if j == 0 {
                    lane(&self.first_node(Lanes::splat(u0)), i)
                } else {
                    self.u.get(j).map_or(w, |v| lane(v, i))
                };
                let k = p.k.get(j).map_or(0.0, |v| lane(v, i));
                let pre = self.pre.get(j).map_or(0.0, |v| lane(v, i));
                k * positive_part(left - right + pre)
            })
            .collect()
    }

    /// Solves every tendon's chain to equilibrium over a step of `h` (s), proximal ends at
    /// `u0` and distal ends held at `w` (m), then relaxes the shaft's compression toward the
    /// new tensions. Returns the number of tridiagonal solves made.
    pub fn solve(&mut self, u0: Lanes, w: Lanes, h: f64, p: &TendonParams) -> u32 {
        self.solve_with_end(u0, h, p, |_| w)
    }

    /// Solves every tendon's chain together with what its distal end is attached to: for a
    /// set, the chain's last node is affine in the distal end, `u_n = d_n + b_n w`, so the
    /// distal segment is a spring of the end, `T_n = k_n max(u_n + p_n - w, 0)
    /// = max(A - K w, 0)` with `A = k_n (d_n + p_n)` and `K = k_n (1 - b_n)` (N, N/m;
    /// `b_n = 0` on a held node). `end` takes that [`EndSpring`] and returns where the distal
    /// end settles under it (m); the chain is then completed for that end. The equilibrium of
    /// chain and end is solved exactly for each set, so the set search ([`max_solves`]) is the
    /// only iteration. Returns the number of tridiagonal solves made.
    #[inline(always)]
    pub fn solve_with_end(
        &mut self,
        u0: Lanes,
        h: f64,
        p: &TendonParams,
        mut end: impl FnMut(EndSpring) -> Lanes,
    ) -> u32 {
        let c = p.cv * (1.0 / h);
        let mut solves = 0;
        let mut consistent = false;
        let bound = max_solves(self.u.len());
        let mut w = Lanes::splat(0.0);
        while solves < bound {
            solves += 1;
            w = self.thomas(u0, c, p, &mut end);
            if !self.update_set(u0, w, p, solves <= FLIP_ALL_SOLVES) {
                consistent = true;
                break;
            }
        }
        // The shaft's compression: one Newton step of `eps = sum_i T_i / EA` per step, with
        // the segment's own stiffness in the derivative (exact for one segment between fixed
        // ends, an under-relaxation for the softer chain), so the strain follows the load
        // within a few steps and never overshoots.
        if p.shaft_compliance > 0.0 {
            self.relax_compression(u0, w, p);
        }
        self.solved_u0 = u0;
        self.follow = if self.all_held {
            Lanes::splat(0.0)
        } else {
            self.first_node_response()
        };
        let s = &mut self.stats;
        s.steps += 1;
        s.solves += u64::from(solves);
        s.most_solves = s.most_solves.max(solves);
        if !consistent {
            s.unconverged += 1;
        }
        solves
    }

    /// One Thomas solve of the chain for the present set, its distal end where `end` puts it
    /// (returned, m). Stuck rows (and rows whose pivot vanishes: a slipping piece held by no
    /// taut segment and no drag, which cannot move) keep their node in place. The previous
    /// positions are the present ones.
    #[inline(always)]
    fn thomas(
        &mut self,
        u0: Lanes,
        c: Lanes,
        p: &TendonParams,
        end: &mut impl FnMut(EndSpring) -> Lanes,
    ) -> Lanes {
        if self.factor_c == Some(c) {
            if self.all_held {
                // Nothing moves: only the end settles against the held chain.
                let w = end(self.end_spring(p));
                self.d.fill(Lanes::splat(0.0));
                return w;
            }
            self.substitute(u0, c, p);
        } else {
            self.factorise(u0, c, p);
            self.factor_c = Some(c);
        }
        let w = end(self.end_spring(p));
        if let (Some(d), Some(f)) = (self.d.last_mut(), self.factor.last()) {
            *d = f.held.select(*d, *d + f.beta * f.inv_pivot * w);
        }
        self.back_substitute();
        w
    }

    /// The distal segment as a spring of the distal end, after the forward substitution
    /// (`d_n` without the end's term; see [`Self::solve_with_end`]).
    #[inline(always)]
    fn end_spring(&self, p: &TendonParams) -> EndSpring {
        let k = p.distal_k();
        let pre = self.pre.last().copied().unwrap_or_default();
        let (d, b) = match (self.d.last(), self.factor.last()) {
            (Some(d), Some(f)) if !self.all_held => {
                (*d, f.held.select(Lanes::splat(0.0), f.beta * f.inv_pivot))
            }
            _ => (
                self.u.last().copied().unwrap_or_default(),
                Lanes::splat(0.0),
            ),
        };
        EndSpring {
            a: k * (d + pre),
            k: k * (Lanes::splat(1.0) - b),
        }
    }

    /// The forward sweep of [`Self::thomas`] with the factorisation made afresh and kept.
    #[inline(always)]
    fn factorise(&mut self, u0: Lanes, c: Lanes, p: &TendonParams) {
        let n = self.u.len();
        let mut all_held = Mask::splat(true);
        let zero = Lanes::splat(0.0);
        let one = Lanes::splat(1.0);
        let mut g_prev = zero;
        let mut d_prev = zero;
        for j in 0..n {
            let (Some(&s), Some(&a), Some(&prev)) =
                (self.slip.get(j), self.a.get(j), self.u.get(j))
            else {
                continue;
            };
            let (Some(&kl), Some(&kr)) = (p.k.get(j), p.k.get(j + 1)) else {
                continue;
            };
            let (Some(&tl), Some(&tr)) = (self.taut.get(j), self.taut.get(j + 1)) else {
                continue;
            };
            let (Some(&pl), Some(&pr)) = (self.pre.get(j), self.pre.get(j + 1)) else {
                continue;
            };
            let alpha = tl.keep(kl * (one - s * a));
            let beta = tr.keep(kr * (one + s * a));
            let diag = alpha + beta + c;
            let mut r = c * prev - s * p.f + alpha * pl - beta * pr;
            // The known proximal end moves to the right side; the distal end's term is added
            // once it is known (`Self::thomas`).
            let alpha_in = if j == 0 {
                r = r + alpha * u0;
                zero
            } else {
                alpha
            };
            let beta_in = if j + 1 == n { zero } else { beta };
            let pivot = diag - alpha_in * g_prev;
            // A node between two slack segments feels no force: it stays. A frictionless node
            // always slides (its rows for either sign are the same).
            let free = a.eq(zero) & p.f.eq(zero);
            let s = free.select(one, s);
            let stuck = (s.eq(zero) | !pivot.gt(diag * 1e-12) | !(tl | tr)) & !(free & (tl | tr));
            if let Some(sl) = self.slip.get_mut(j) {
                *sl = stuck.select(zero, s);
            }
            let m = one / stuck.select(one, pivot);
            let g = stuck.select(zero, beta_in * m);
            let d = stuck.select(prev, (r + alpha_in * d_prev) * m);
            if let (Some(gj), Some(dj)) = (self.g.get_mut(j), self.d.get_mut(j)) {
                *gj = g;
                *dj = d;
            }
            if let Some(f) = self.factor.get_mut(j) {
                *f = Factor {
                    alpha,
                    beta,
                    inv_pivot: m,
                    held: stuck,
                };
            }
            all_held = all_held & stuck;
            g_prev = g;
            d_prev = d;
        }
        self.all_held = all_held.all();
    }

    /// [`Self::thomas`]'s forward substitution of the right side on the kept factorisation.
    /// Every operation is the one [`Self::factorise`] makes on the same values.
    #[inline(always)]
    fn substitute(&mut self, u0: Lanes, c: Lanes, p: &TendonParams) {
        let n = self.u.len();
        let zero = Lanes::splat(0.0);
        let mut d_prev = zero;
        for j in 0..n {
            let (Some(&s), Some(&prev), Some(f)) =
                (self.slip.get(j), self.u.get(j), self.factor.get(j))
            else {
                continue;
            };
            let (Some(&pl), Some(&pr)) = (self.pre.get(j), self.pre.get(j + 1)) else {
                continue;
            };
            let mut r = c * prev - s * p.f + f.alpha * pl - f.beta * pr;
            let alpha_in = if j == 0 {
                r = r + f.alpha * u0;
                zero
            } else {
                f.alpha
            };
            let d = f.held.select(prev, (r + alpha_in * d_prev) * f.inv_pivot);
            if let Some(dj) = self.d.get_mut(j) {
                *dj = d;
            }
            d_prev = d;
        }
    }

    /// `d u_1 / d u_0` per lane for the kept factorisation, the distal ends held: the forward
    /// sweep of a unit proximal end (`e_0 = alpha_0 / pivot_0`, `e_j = alpha_j e_{j-1} /
    /// pivot_j`, 0 on held rows), then the back substitution `v_j = e_j + g_j v_{j+1}`.
    #[inline(always)]
    fn first_node_response(&mut self) -> Lanes {
        let zero = Lanes::splat(0.0);
        let mut e = Lanes::splat(1.0);
        for (f, scratch) in self.factor.iter().zip(self.d.iter_mut()) {
            e = f.held.select(zero, f.alpha * e * f.inv_pivot);
            *scratch = e;
        }
        let mut next = zero;
        for (g, v) in self.g.iter().zip(self.d.iter()).rev() {
            next = *v + *g * next;
        }
        next
    }

    /// The back substitution `u_j = d_j + g_j u_{j+1}`; leaves in `d_j` how far node `j` moved.
    #[inline(always)]
    fn back_substitute(&mut self) {
        let n = self.u.len();
        let zero = Lanes::splat(0.0);
        // Back substitution; `prev` is read before it is overwritten: keep the old positions
        // for the set update in `d` (no longer needed as the right side).
        let mut next = zero;
        for j in (0..n).rev() {
            if let (Some(u), Some(g), Some(d)) =
                (self.u.get_mut(j), self.g.get(j), self.d.get_mut(j))
            {
                let new = *d + *g * next;
                let old = *u;
                *u = new;
                // `d` now holds how far the node moved this solve, from where it was.
                *d = new - old;
                next = new;
            }
        }
    }

    /// Checks the set against the solution just computed and changes what is inconsistent:
    /// everything if `all`, else the most proximal inconsistency of each lane. Returns
    /// whether anything changed in any lane. On entry `d_j` holds how far node `j`
    /// moved in the solve from its position before it; a rejected solve is undone by
    /// [`Self::thomas`] itself not being accepted: the positions are those of the last solve,
    /// and the next solve starts from the positions *before* this step (kept in `u - d`).
    #[inline(always)]
    fn update_set(&mut self, u0: Lanes, w: Lanes, p: &TendonParams, all: bool) -> bool {
        let n = self.u.len();
        let zero = Lanes::splat(0.0);
        let one = Lanes::splat(1.0);
        let ltol = Lanes::splat(LENGTH_TOL);
        let ftol = Lanes::splat(FORCE_TOL);
        let mut changed = Mask::splat(false);
        // Lanes that may still change in this pass.
        let mut open = Mask::splat(true);
        let mut tension_left = zero;
        let mut left = u0;
        for j in 0..=n {
            let right = self.u.get(j).copied().unwrap_or(w);
            let stretch = left - right + self.pre.get(j).copied().unwrap_or_default();
            if let Some(t) = self.taut.get_mut(j) {
                let now = t.select_mask(stretch.ge(-ltol), stretch.gt(ltol));
                let flip = (now ^ *t) & open;
                *t = flip.select_mask(now, *t);
                changed = changed | flip;
                if !all {
                    open = open & !flip;
                }
            }
            let tension = p.k.get(j).copied().unwrap_or_default() * stretch.positive_part();
            // Node j - 1 sits between segments j - 1 and j.
            if j > 0
                && let (Some(s), Some(&a), Some(&moved)) = (
                    self.slip.get_mut(j - 1),
                    self.a.get(j - 1),
                    self.d.get(j - 1),
                )
            {
                let net = tension_left - tension;
                let cap = a * (tension_left + tension) + p.f;
                let stuck = Lanes::eq(*s, zero);
                // Frictionless nodes have no set to choose (see `thomas`).
                let open_here = open & !(a.eq(zero) & p.f.eq(zero));
                let breaks = stuck & net.abs().gt(cap + ftol) & open_here;
                let wrong_way = !stuck & (*s * moved).lt(-ltol) & open_here;
                let sign = net.gt(zero).select(one, -one);
                let new = breaks.select(sign, wrong_way.select(zero, *s));
                changed = changed | breaks | wrong_way;
                if !all {
                    open = open & !(breaks | wrong_way);
                }
                *s = new;
            }
            tension_left = tension;
            left = right;
        }
        if changed.any() {
            self.factor_c = None;
            // Undo this solve: the next one starts again from the step's initial positions.
            for (u, d) in self.u.iter_mut().zip(self.d.iter()) {
                *u = *u - *d;
            }
            true
        } else {
            false
        }
    }

    fn relax_compression(&mut self, u0: Lanes, w: Lanes, p: &TendonParams) {
        let n = self.u.len();
        let mut left = u0;
        for j in 0..=n {
            let right = self.u.get(j).copied().unwrap_or(w);
            let k = p.k.get(j).copied().unwrap_or_default();
            let pre = self.pre.get(j).copied().unwrap_or_default();
            let stretch = left - right + pre;
            let taut = stretch.gt(Lanes::splat(0.0));
            let load: f64 = (k * stretch.positive_part()).to_array().iter().sum();
            let stiff: f64 = taut.keep(k).to_array().iter().sum();
            let ls = p.sheath_len.get(j).copied().unwrap_or(0.0);
            if let Some(eps) = self.strain.get_mut(j) {
                let target = load * p.shaft_compliance;
                *eps += (target - *eps) / (1.0 + ls * stiff * p.shaft_compliance);
            }
            left = right;
        }
        self.update_prestretch(p);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    /// `n` nodes, segments of stiffness `k` each, no slack, incompressible shaft.
    fn params(n: usize, k: f64, f: f64, cv: f64) -> TendonParams {
        TendonParams {
            k: vec![Lanes::splat(k); n + 1],
            slack: Lanes::splat(0.0),
            f: Lanes::splat(f),
            cv: Lanes::splat(cv),
            sheath_len: vec![0.1; n + 1],
            shaft_compliance: 0.0,
        }
    }

    #[test]
    fn frictionless_chain_stretches_uniformly() {
        let p = params(4, 1000.0, 0.0, 0.0);
        let mut t = Tendons::new(4, Lanes::splat(0.0));
        t.set_friction(Lanes::splat(0.0), &[0.0; 4]);
        t.solve(Lanes::splat(2e-3), Lanes::splat(0.0), 1e-4, &p);
        for v in t.segment_tensions(2, 2e-3, 0.0, &p) {
            assert!((v - 1000.0 * 2e-3 / 5.0).abs() < 1e-12, "{v}");
        }
        assert_eq!(t.stats().unconverged, 0);
    }

    #[test]
    fn sliding_node_holds_its_capacity_and_then_sticks() {
        // One node, a = 0.1, f = 0.2: pulled by 1 mm it slides until T_l - T_r = cap.
        let p = params(1, 1000.0, 0.2, 0.0);
        let mut t = Tendons::new(1, Lanes::splat(0.0));
        t.set_friction(Lanes::splat(0.1), &[2.0]);
        t.solve(Lanes::splat(1e-3), Lanes::splat(0.0), 1e-4, &p);
        let s = t.segment_tensions(0, 1e-3, 0.0, &p);
        assert!(
            (s[0] - s[1] - (0.1 * (s[0] + s[1]) + 0.2)).abs() < 1e-9,
            "{s:?}"
        );
        let u = t.nodes(0)[0];
        // Moved back a little: it sticks where it is.
        t.solve(Lanes::splat(0.9e-3), Lanes::splat(0.0), 1e-4, &p);
        assert_eq!(t.nodes(0)[0], u);
    }

    #[test]
    fn fully_slipping_chain_holds_the_discrete_capstan_ratio() {
        let n = 8;
        let p = params(n, 5000.0, 0.0, 0.0);
        let mut t = Tendons::new(n, Lanes::splat(0.0));
        let a = 0.02;
        t.set_friction(Lanes::splat(1.0), &vec![2.0 * a; n]);
        // Pull far enough that every node slips.
        for k in 1..=100 {
            t.solve(Lanes::splat(k as f64 * 2e-5), Lanes::splat(0.0), 1e-4, &p);
        }
        let s = t.segment_tensions(1, 2e-3, 0.0, &p);
        for w in s.windows(2) {
            assert!((w[1] / w[0] - (1.0 - a) / (1.0 + a)).abs() < 1e-9, "{s:?}");
        }
        assert_eq!(t.stats().unconverged, 0);
    }

    /// Solving on the kept factorisation gives bit for bit what a fresh one gives, through
    /// pulls, reversals, holds (every node held) and slack, in lanes that differ.
    #[test]
    fn a_kept_factorisation_solves_as_a_fresh_one() {
        let n = 8;
        let mut p = params(n, 5000.0, 0.02, 0.05);
        p.slack = Lanes::new([0.0, 1e-4, 3e-4, 0.0]);
        let mu = Lanes::new([0.3, 0.2, 0.4, 0.0]);
        let wrap = vec![0.15; n];
        let mut t = Tendons::new(n, p.slack);
        t.set_friction(mu, &wrap);
        let (mut reused, mut held) = (0, 0);
        for k in 0..600 {
            // Pull, release past slack, hold still, pull again.
            let x = k.min(200) as f64 * 1e-5 - (k.clamp(200, 350) - 200) as f64 * 1.6e-5
                + (k.max(450) - 450) as f64 * 1e-5;
            let u0 = Lanes::new([x, 0.9 * x, 1.1 * x, x]);
            let w = Lanes::splat(0.0);
            if t.factor_c.is_some() {
                reused += 1;
                held += usize::from(t.all_held);
            }
            let mut fresh = t.clone();
            fresh.set_friction(mu, &wrap);
            assert!(fresh.factor_c.is_none());
            t.solve(u0, w, 1e-4, &p);
            fresh.solve(u0, w, 1e-4, &p);
            for i in 0..4 {
                let (a, b) = (t.nodes(i), fresh.nodes(i));
                assert!(
                    a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
                    "step {k} lane {i}: {a:?} vs {b:?}"
                );
            }
        }
        println!("kept factorisation at {reused} of 600 steps, every node held at {held}");
        assert!(reused > 300 && held > 0, "{reused} {held}");
        assert_eq!(t.stats().unconverged, 0);
    }

    #[test]
    fn a_slack_tendon_carries_nothing() {
        let mut p = params(3, 1000.0, 0.1, 0.0);
        p.slack = Lanes::splat(1e-3);
        let mut t = Tendons::new(3, p.slack);
        t.set_friction(Lanes::splat(0.1), &[0.5; 3]);
        for _ in 0..10 {
            t.solve(Lanes::splat(0.8e-3), Lanes::splat(0.0), 1e-4, &p);
        }
        assert!(
            t.segment_tensions(0, 0.8e-3, 0.0, &p)
                .iter()
                .all(|v| *v == 0.0)
        );
    }
}
