//! Independent references for the tension allocation, shared by the tests and the benchmarks:
//! a seeded generator of random valid problems, the exact feasible zonotope, an exhaustive
//! active-set enumeration and clarabel (an interior-point QP solver) with a polishing step.
//!
//! None of this code calls `zeroslack_core::alloc`: it only reads the problem data
//! (`CatheterParams::moment_arms`), so an error in the allocator cannot hide here.
#![allow(
    dead_code,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use zeroslack_core::CatheterParams;

/// SplitMix64: a tiny, seeded, reproducible generator (Steele, Lea, Flood 2014).
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator started from `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Log-uniform in [lo, hi) (both > 0).
    pub fn log_range(&mut self, lo: f64, hi: f64) -> f64 {
        (self.range(lo.ln(), hi.ln())).exp()
    }

    /// Uniform integer in [0, n).
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }
}

/// Kind of tendon layout to draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// Evenly spaced on one radius, the first at +x (the paper's layout for N = 4).
    Symmetric,
    /// Evenly spaced but rotated, with every angle and radius perturbed.
    Perturbed,
    /// Independent random angles and radii: a general, asymmetric layout.
    Random,
}

/// One allocation problem: `min 0.5 tau^T W tau`, `D tau = m`, `tmin <= tau <= tmax`.
#[derive(Debug, Clone)]
pub struct Problem<const N: usize> {
    /// The catheter (layout, bounds, Kb); valid.
    pub params: CatheterParams<N>,
    /// Diagonal of `W`.
    pub weights: [f64; N],
    /// Requested curvature (1/m).
    pub q: [f64; 2],
    /// Requested moment `K q` (N*m).
    pub m: [f64; 2],
    /// Where `m` sits on its ray from the zonotope's centre, as a fraction of the distance to
    /// the boundary: < 1 inside (feasible), > 1 outside (infeasible).
    pub ray_fraction: f64,
}

/// Random catheter parameters of layout `kind`, with random `Kb` per axis and random bounds.
pub fn random_params<const N: usize>(rng: &mut Rng, kind: Layout) -> CatheterParams<N> {
    loop {
        let mut p = CatheterParams::<N>::symmetric(1.2e-3);
        let radius = rng.range(0.6e-3, 2.0e-3);
        let rotation = rng.range(0.0, core::f64::consts::TAU);
        for i in 0..N {
            let even = core::f64::consts::TAU * i as f64 / N as f64;
            let (phi, r) = match kind {
                Layout::Symmetric => (even, radius),
                Layout::Perturbed => (
                    rotation + even + rng.range(-0.3, 0.3),
                    radius * rng.range(0.7, 1.3),
                ),
                Layout::Random => (
                    rng.range(0.0, core::f64::consts::TAU),
                    rng.range(0.3e-3, 2.0e-3),
                ),
            };
            p.dx[i] = r * phi.cos();
            p.dy[i] = r * phi.sin();
            p.lt[i] = rng.range(0.8, 1.5);
            p.kt[i] = rng.log_range(2e3, 2e4);
        }
        p.l0 = rng.range(0.03, 0.09);
        p.kb = [rng.log_range(5e-5, 8e-4), rng.log_range(5e-5, 8e-4)];
        // tmin sometimes exactly zero, so the unconstrained optimum's sign matters.
        p.tmin = if rng.below(8) == 0 {
            0.0
        } else {
            rng.range(0.0, 3.0)
        };
        p.tmax = p.tmin + rng.range(1.0, 40.0);
        // Rank 2 with a margin: the closest-to-parallel pair must still span a clear angle.
        let arms = p.moment_arms();
        let mut best: f64 = 0.0;
        for a in arms.iter() {
            for b in arms.iter() {
                let s = (a[0] * b[1] - a[1] * b[0]).abs() / (norm(*a) * norm(*b));
                best = best.max(s);
            }
        }
        if best > 0.2 && p.validate().is_ok() {
            return p;
        }
    }
}

/// Random positive diagonal weights, or the identity one time in four.
pub fn random_weights<const N: usize>(rng: &mut Rng) -> [f64; N] {
    if rng.below(4) == 0 {
        [1.0; N]
    } else {
        core::array::from_fn(|_| rng.log_range(0.2, 5.0))
    }
}

/// A random problem on a random catheter. The moment is drawn on a random ray from the centre
/// of the feasible zonotope at a random fraction of the distance to its boundary, avoiding a
/// band of +-`margin` around the boundary so that no tolerance decides feasibility.
pub fn random_problem<const N: usize>(rng: &mut Rng, kind: Layout, margin: f64) -> Problem<N> {
    let params = random_params::<N>(rng, kind);
    let weights = random_weights::<N>(rng);
    let zono = Zonotope::new(&params);
    let angle = rng.range(0.0, core::f64::consts::TAU);
    let u = [angle.cos(), angle.sin()];
    let fraction = loop {
        let f = match rng.below(10) {
            // Near the centre, inside, and a good share just inside the boundary, where the
            // active sets change most.
            0 => rng.range(0.0, 0.2),
            1..=4 => rng.range(0.0, 1.0),
            5 | 6 => rng.range(0.8, 1.0),
            7 | 8 => rng.range(1.0, 1.3),
            _ => rng.range(1.0, 4.0),
        };
        if (f - 1.0).abs() > margin {
            break f;
        }
    };
    let t = zono.ray_to_boundary(u) * fraction;
    let m = [zono.centre[0] + t * u[0], zono.centre[1] + t * u[1]];
    let q = [m[0] / params.kb[0], m[1] / params.kb[1]];
    // The allocator receives q and forms K q itself; use that product as the reference moment.
    let m = [params.kb[0] * q[0], params.kb[1] * q[1]];
    Problem {
        params,
        weights,
        q,
        m,
        ray_fraction: fraction,
    }
}

pub fn norm(a: [f64; 2]) -> f64 {
    a[0].hypot(a[1])
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// The set of reachable moments `{D tau : tmin <= tau <= tmax}`, a zonotope: centre
/// `D (tmin + tmax) / 2` plus the Minkowski sum of the segments `[-1, 1] d_i (tmax - tmin) / 2`.
/// In 2D its facet normals are the arms turned by 90 degrees.
#[derive(Debug, Clone)]
pub struct Zonotope<const N: usize> {
    pub centre: [f64; 2],
    /// Half generators `d_i (tmax - tmin) / 2`.
    half: [[f64; 2]; N],
}

impl<const N: usize> Zonotope<N> {
    pub fn new(p: &CatheterParams<N>) -> Self {
        let arms = p.moment_arms();
        let mid = 0.5 * (p.tmin + p.tmax);
        let half_width = 0.5 * (p.tmax - p.tmin);
        let mut centre = [0.0; 2];
        for d in arms.iter() {
            centre[0] += d[0] * mid;
            centre[1] += d[1] * mid;
        }
        Self {
            centre,
            half: arms.map(|d| [d[0] * half_width, d[1] * half_width]),
        }
    }

    /// Support function about the centre: `max over the zonotope of n . (m - centre)`.
    fn support(&self, n: [f64; 2]) -> f64 {
        self.half.iter().map(|g| dot(n, *g).abs()).sum()
    }

    /// Distance from the centre to the boundary along unit direction `u`.
    pub fn ray_to_boundary(&self, u: [f64; 2]) -> f64 {
        let mut t = f64::INFINITY;
        for g in self.half.iter() {
            for n in [[-g[1], g[0]], [g[1], -g[0]]] {
                let nu = dot(n, u);
                if nu > 0.0 {
                    t = t.min(self.support(n) / nu);
                }
            }
        }
        t
    }
}

/// The optimum by brute force: every one of the `3^N` active sets (free / at tmin / at tmax),
/// each solved as an equality-constrained QP; the feasible candidate of least energy wins.
///
/// This is exact without any dual test: the optimum's own active set reproduces it (the free
/// tensions of the optimum minimise the energy of the reduced problem, which is strictly convex),
/// and every other feasible candidate costs at least as much.
pub fn enumerate<const N: usize>(
    p: &CatheterParams<N>,
    w: &[f64; N],
    m: [f64; 2],
) -> Option<[f64; N]> {
    let arms = p.moment_arms();
    let tau_scale = p.tmax;
    let moment_scale = arms.iter().map(|d| norm(*d)).fold(0.0, f64::max) * tau_scale;
    let mut best: Option<([f64; N], f64)> = None;
    let total = 3usize.pow(N as u32);
    for code in 0..total {
        let mut set = [0u8; N];
        let mut rest = code;
        for s in set.iter_mut() {
            *s = (rest % 3) as u8;
            rest /= 3;
        }
        let Some(tau) = solve_active_set(p, w, m, &set) else {
            continue;
        };
        // Primal feasibility, with a tolerance far below the margin the generator keeps.
        let tol_t = 1e-11 * tau_scale;
        if tau
            .iter()
            .any(|t| *t < p.tmin - tol_t || *t > p.tmax + tol_t)
        {
            continue;
        }
        let mut r = m;
        for (d, t) in arms.iter().zip(tau.iter()) {
            r[0] -= d[0] * t;
            r[1] -= d[1] * t;
        }
        if norm(r) > 1e-11 * moment_scale {
            continue;
        }
        let energy: f64 = tau.iter().zip(w.iter()).map(|(t, w)| 0.5 * w * t * t).sum();
        if best.is_none_or(|(_, e)| energy < e) {
            best = Some((tau, energy));
        }
    }
    best.map(|(tau, _)| tau)
}

/// Tensions of one active set (`set[i]`: 0 free, 1 at tmin, 2 at tmax): the bound tendons fixed,
/// the free ones `tau_f = W_f^-1 D_f^T lambda` with `D_f W_f^-1 D_f^T lambda = m - D_b tau_b`
/// (least squares when that 2x2 matrix is singular). `None` when the reduced system has no
/// exact solution.
pub fn solve_active_set<const N: usize>(
    p: &CatheterParams<N>,
    w: &[f64; N],
    m: [f64; 2],
    set: &[u8; N],
) -> Option<[f64; N]> {
    let arms = p.moment_arms();
    let mut tau = [0.0; N];
    let mut r = m;
    let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
    for i in 0..N {
        let d = arms[i];
        match set[i] {
            0 => {
                a += d[0] * d[0] / w[i];
                b += d[0] * d[1] / w[i];
                c += d[1] * d[1] / w[i];
            }
            s => {
                tau[i] = if s == 1 { p.tmin } else { p.tmax };
                r[0] -= d[0] * tau[i];
                r[1] -= d[1] * tau[i];
            }
        }
    }
    let trace = a + c;
    let det = a * c - b * b;
    let lambda = if trace == 0.0 {
        [0.0, 0.0]
    } else if det > 1e-10 * trace * trace {
        [(c * r[0] - b * r[1]) / det, (a * r[1] - b * r[0]) / det]
    } else {
        // Rank one, M = trace * u u^T: the least-squares (minimum-norm) multiplier.
        let u = if a >= c { [a, b] } else { [b, c] };
        let nu = norm(u);
        let u = [u[0] / nu, u[1] / nu];
        let ur = dot(u, r) / trace;
        [u[0] * ur, u[1] * ur]
    };
    for i in 0..N {
        if set[i] == 0 {
            tau[i] = dot(arms[i], lambda) / w[i];
        }
    }
    tau.iter().all(|t| t.is_finite()).then_some(tau)
}

/// Clarabel settings for reference solves: verbose off, presolve off (so `update_b` works),
/// tolerances near machine precision.
pub fn clarabel_settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .max_iter(400)
        .tol_gap_abs(1e-13)
        .tol_gap_rel(1e-13)
        .tol_feas(1e-13)
        .tol_ktratio(1e-10)
        .tol_infeas_abs(1e-10)
        .tol_infeas_rel(1e-10)
        .build()
        .unwrap()
}

/// Clarabel's outcome for one problem.
#[derive(Debug, Clone)]
pub enum ClarabelOutcome<const N: usize> {
    /// Solved: the raw interior-point tensions and the polished ones (see [`polish`]).
    Solved {
        raw: [f64; N],
        polished: Option<[f64; N]>,
    },
    /// Primal infeasible (certificate found).
    Infeasible,
    /// Anything else (iteration limit, numerical trouble).
    Other(SolverStatus),
}

/// A clarabel solver for one catheter: `P = W`, `A = [D; I; -I]`, `b = [m; tmax; -tmin]`
/// over the cones `{0}^2 x R+^2N`. Reuse it across moments with [`Self::solve`].
pub struct ClarabelRef<const N: usize> {
    solver: DefaultSolver<f64>,
    params: CatheterParams<N>,
    weights: [f64; N],
    b: Vec<f64>,
}

impl<const N: usize> ClarabelRef<N> {
    pub fn new(params: &CatheterParams<N>, weights: &[f64; N]) -> Self {
        Self::with_settings(params, weights, clarabel_settings())
    }

    pub fn with_settings(
        params: &CatheterParams<N>,
        weights: &[f64; N],
        settings: DefaultSettings<f64>,
    ) -> Self {
        // Scale tensions to O(1) and moments to O(1) (arms in mm) so that clarabel's absolute
        // tolerances mean the same thing on every problem; the equilibration does the rest.
        let arms = params.moment_arms();
        let mut rows: Vec<Vec<f64>> = Vec::new();
        rows.push(arms.iter().map(|d| d[0] * 1e3).collect());
        rows.push(arms.iter().map(|d| d[1] * 1e3).collect());
        for sign in [1.0, -1.0] {
            for i in 0..N {
                let mut row = vec![0.0; N];
                row[i] = sign;
                rows.push(row);
            }
        }
        // CscMatrix::from drops zeros; keep the pattern fixed by building it explicitly so
        // every moment update reuses it.
        let a = dense_to_csc(&rows, N);
        let p_rows: Vec<Vec<f64>> = (0..N)
            .map(|i| {
                let mut r = vec![0.0; N];
                r[i] = weights[i];
                r
            })
            .collect();
        let p = dense_to_csc(&p_rows, N);
        let mut b = vec![0.0; 2 + 2 * N];
        for i in 0..N {
            b[2 + i] = params.tmax;
            b[2 + N + i] = -params.tmin;
        }
        let cones = [
            SupportedConeT::ZeroConeT(2),
            SupportedConeT::NonnegativeConeT(2 * N),
        ];
        let q = vec![0.0; N];
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).unwrap();
        Self {
            solver,
            params: *params,
            weights: *weights,
            b,
        }
    }

    /// Updates `b` for moment `m` (N*m) and solves.
    pub fn solve_raw(&mut self, m: [f64; 2]) -> SolverStatus {
        self.b[0] = m[0] * 1e3;
        self.b[1] = m[1] * 1e3;
        self.solver.update_b(&self.b).unwrap();
        self.solver.solve();
        self.solver.solution.status
    }

    /// The current solution's tensions.
    pub fn x(&self) -> [f64; N] {
        core::array::from_fn(|i| self.solver.solution.x[i])
    }

    /// Solves for moment `m` and polishes the answer.
    pub fn solve(&mut self, m: [f64; 2]) -> ClarabelOutcome<N> {
        match self.solve_raw(m) {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                let raw = self.x();
                let z = &self.solver.solution.z;
                let s = &self.solver.solution.s;
                // Active set from complementarity: a bound is active where its multiplier
                // exceeds its slack.
                let mut set = [0u8; N];
                for i in 0..N {
                    let (zu, su) = (z[2 + i], s[2 + i]);
                    let (zl, sl) = (z[2 + N + i], s[2 + N + i]);
                    set[i] = if zl > sl && zl >= zu {
                        1
                    } else if zu > su {
                        2
                    } else {
                        0
                    };
                }
                let polished = polish(&self.params, &self.weights, m, &set, &raw);
                ClarabelOutcome::Solved { raw, polished }
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                ClarabelOutcome::Infeasible
            }
            other => ClarabelOutcome::Other(other),
        }
    }
}

/// Polishing (as OSQP does): re-solve the equality-constrained problem of the active set that
/// clarabel's complementarity pairs identify, exactly, and keep it if it is primal feasible
/// and close to clarabel's own answer.
pub fn polish<const N: usize>(
    p: &CatheterParams<N>,
    w: &[f64; N],
    m: [f64; 2],
    set: &[u8; N],
    raw: &[f64; N],
) -> Option<[f64; N]> {
    let tau = solve_active_set(p, w, m, set)?;
    let tol_t = 1e-11 * p.tmax;
    let inside = tau
        .iter()
        .all(|t| *t >= p.tmin - tol_t && *t <= p.tmax + tol_t);
    let close = tau
        .iter()
        .zip(raw.iter())
        .all(|(a, b)| (a - b).abs() <= 1e-5 * p.tmax);
    let arms = p.moment_arms();
    let mut r = m;
    for (d, t) in arms.iter().zip(tau.iter()) {
        r[0] -= d[0] * t;
        r[1] -= d[1] * t;
    }
    let scale = arms.iter().map(|d| norm(*d)).fold(0.0, f64::max) * p.tmax;
    (inside && close && norm(r) <= 1e-11 * scale).then_some(tau)
}

/// A CSC matrix with every entry of `rows` stored, zeros included (fixed sparsity pattern).
fn dense_to_csc(rows: &[Vec<f64>], n: usize) -> CscMatrix<f64> {
    let m = rows.len();
    let mut colptr = vec![0];
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    for col in 0..n {
        for (r, row) in rows.iter().enumerate() {
            // P must be upper triangular: keep only r <= col for square inputs of size n.
            if m == n && r > col {
                continue;
            }
            rowval.push(r);
            nzval.push(row[col]);
        }
        colptr.push(nzval.len());
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

/// `max_i |a_i - b_i| / (max_i |b_i| + floor)`.
pub fn rel_diff<const N: usize>(a: &[f64; N], b: &[f64; N], floor: f64) -> f64 {
    let scale = b.iter().fold(0.0_f64, |s, v| s.max(v.abs())) + floor;
    a.iter()
        .zip(b.iter())
        .fold(0.0_f64, |s, (x, y)| s.max((x - y).abs()))
        / scale
}
