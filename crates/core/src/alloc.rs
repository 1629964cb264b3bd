//! The paper's redundant control: minimum-energy tendon tensions with a minimum-tension bound.
//!
//! Solve exactly
//!
//! ```text
//! minimise 0.5 tau^T W tau   subject to   D tau = K q,   tmin <= tau <= tmax
//! ```
//!
//! with `W` positive diagonal (identity by default). The problem has two equality rows, so its
//! optimality (KKT) conditions say: for multipliers `lambda` in R^2 each tension is
//! `tau_i = clamp(d_i . lambda / w_i, tmin, tmax)`. A candidate *active set* (which tendons sit
//! at a bound) fixes those tensions, leaves a 2x2 system for `lambda`, and is optimal exactly
//! when the free tensions lie within their bounds and the bound ones have multipliers of the
//! right sign. The primal problem is strictly convex, so the optimal tensions are unique even
//! where `lambda` is not (fewer than two independent free tendons); those cases are checked
//! exactly too.
//!
//! The solver first runs a primal-dual active-set iteration (semismooth Newton on the dual,
//! without line search). Its first candidate frees the tendons that pull along the
//! unconstrained minimum-norm multiplier `lambda_0 = (D W^-1 D^T)^-1 m` (`d_i . lambda_0 > 0`)
//! and puts the others at `tmin`: for the paper's symmetric layout that is the closed form (the
//! slack side of each antagonistic pair at `tmin`), and in general layouts it is usually optimal
//! at once. A caller's hint, such as the previous tick's active set, replaces that guess. A
//! rejected candidate with two independent free tendons hands its multiplier to the next
//! classification; one whose free tendons cannot make the moment (rank below 2) releases the
//! bound tendons that pull toward the missing moment.
//!
//! That iteration can overshoot and cycle, so after `FAST_CANDIDATES` candidates the solver
//! switches to a globally convergent ascent on the concave, piecewise-quadratic dual: Newton
//! steps on the current piece (or, where fewer than two free tendons are independent, a climb
//! along the direction in which the dual is linear) with an exact line search over the at most
//! `2N` breakpoints of the ray. On seeded random layouts with N = 3..8 it confirms the optimum
//! within 9 candidates in every case seen. Should it still not settle within
//! `ASCENT_ITERATIONS`, an exact test on the zonotope `D [tmin, tmax]^N` decides feasibility,
//! and a feasible request falls back to enumerating all `3^N` active sets. The work is
//! therefore bounded (at most `FAST_CANDIDATES + ASCENT_ITERATIONS + 3^N` candidates of
//! `O(N)` to `O(N^2)` each), needs no heap, and an infeasible request is always reported as
//! [`AllocError::Infeasible`], never clipped.
//!
//! Every per-tendon constant the candidates need (`d_i d_i^T / w_i`, the moments at the bounds,
//! the dual thresholds) is precomputed in [`Allocator::with_weights`].

use crate::num::{all_finite, hypot};
use crate::params::{CatheterParams, ParamError};

/// Where a tendon's tension sits in the solution.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
pub enum Bound {
    /// Strictly between the bounds (or, degenerately, on one with zero multiplier).
    #[default]
    Free,
    /// At `tmin`.
    Lower,
    /// At `tmax`.
    Upper,
}

/// A solved allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocation<const N: usize> {
    /// Tendon tensions (N), within `[tmin, tmax]`, with `D tau = K q`.
    pub tension: [f64; N],
    /// Which bound each tension sits at.
    pub active: [Bound; N],
    /// Active sets examined (1 when the first guess was optimal).
    pub candidates: u32,
}

/// Why no allocation was returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AllocError {
    /// The requested curvature or moment is NaN or infinite.
    NonFinite,
    /// No tensions within `[tmin, tmax]` produce the requested moment (for example the moment
    /// needs more than `tmax`).
    Infeasible,
}

impl core::fmt::Display for AllocError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::NonFinite => write!(f, "requested curvature is NaN or infinite"),
            Self::Infeasible => write!(
                f,
                "requested curvature needs tensions outside [tmin, tmax]: infeasible"
            ),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for AllocError {}

/// Relative tolerance of the optimality checks.
const TOL: f64 = 1e-10;

/// Candidates the fast primal-dual active-set iteration may try before the robust one.
const FAST_CANDIDATES: u32 = 3;

/// Iterations of the robust dual ascent before the exhaustive fallback; per iteration one
/// candidate and one exact line search over at most `2N` breakpoints.
const ASCENT_ITERATIONS: u32 = 24;

/// One tendon's constants for the solver.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tendon {
    /// Moment arm `d_i = [-dy_i, dx_i]` (m), column `i` of D.
    d: [f64; 2],
    /// Energy weight `w_i` and its inverse.
    w: f64,
    winv: f64,
    /// Tension bounds (N).
    lo: f64,
    hi: f64,
    /// `d_i d_i^T / w_i` as `[a, b, c]` of `[[a, b], [b, c]]`.
    dd: [f64; 3],
    /// Moments at the bounds, `d_i lo` and `d_i hi` (N*m).
    m_lo: [f64; 2],
    m_hi: [f64; 2],
    /// Dual thresholds with tolerance: a tendon at `tmin` needs `d_i . lambda <= lo_edge`, one
    /// at `tmax` needs `d_i . lambda >= hi_edge`.
    lo_edge: f64,
    hi_edge: f64,
    /// `|d_i|` (m).
    arm: f64,
}

/// The tension allocator for one catheter: `D`, `W`, the bounds and `K`, with the
/// unconstrained solution's 2x2 inverse and every per-tendon constant precomputed.
#[derive(Debug, Clone, PartialEq)]
pub struct Allocator<const N: usize> {
    tendons: [Tendon; N],
    kb: [f64; 2],
    /// Inverse of `sum_i d_i d_i^T / w_i` as `[a, b, c]` of `[[a, b], [b, c]]`.
    m_all_inv: [f64; 3],
    /// Absolute tolerance on tensions (N): `TOL * tmax`.
    tol_t: f64,
    /// Absolute tolerance on moments (N*m).
    moment_tol: f64,
}

/// What a rejected candidate suggests trying next.
#[derive(Debug, Clone, Copy)]
enum Next {
    /// Classify the tendons by these multipliers.
    Lambda([f64; 2]),
    /// The free tendons cannot make this part of the moment (N*m): release bound tendons that
    /// pull toward it.
    Release([f64; 2]),
}

/// One active set, evaluated.
struct Candidate<const N: usize> {
    tau: [f64; N],
    optimal: bool,
    next: Next,
    /// The free tendons' 2x2 system was ill-conditioned or singular: refine the answer.
    refine: bool,
}

#[inline]
fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// `v / |v|` for a non-zero `v`, scaled first so that the squares can neither overflow nor
/// underflow (cheaper than `hypot`, and as accurate for this use).
fn unit(v: [f64; 2]) -> [f64; 2] {
    let k = v[0].abs().max(v[1].abs());
    let w = [v[0] / k, v[1] / k];
    let n = libm::sqrt(w[0] * w[0] + w[1] * w[1]);
    [w[0] / n, w[1] / n]
}

impl<const N: usize> Allocator<N> {
    /// The allocator of the paper: `W = I`, bounds `[tmin, tmax]` for every tendon.
    pub fn new(params: &CatheterParams<N>) -> Result<Self, ParamError> {
        Self::with_weights(params, [1.0; N])
    }

    /// An allocator minimising `0.5 tau^T diag(weights) tau`; every weight must be finite and
    /// positive.
    pub fn with_weights(params: &CatheterParams<N>, weights: [f64; N]) -> Result<Self, ParamError> {
        params.validate()?;
        if !all_finite(&weights) {
            return Err(ParamError::NonFinite("weights"));
        }
        if weights.iter().any(|w| *w <= 0.0) {
            return Err(ParamError::NotPositive("weights"));
        }
        let (lo, hi) = (params.tmin, params.tmax);
        let tol_t = TOL * hi.max(1e-300);
        let arms = params.moment_arms();
        let mut tendons = [Tendon {
            d: [0.0; 2],
            w: 1.0,
            winv: 1.0,
            lo,
            hi,
            dd: [0.0; 3],
            m_lo: [0.0; 2],
            m_hi: [0.0; 2],
            lo_edge: 0.0,
            hi_edge: 0.0,
            arm: 0.0,
        }; N];
        let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
        let mut arm_scale: f64 = 0.0;
        for (t, (d, w)) in tendons.iter_mut().zip(arms.iter().zip(weights.iter())) {
            let winv = 1.0 / w;
            let dd = [d[0] * d[0] * winv, d[0] * d[1] * winv, d[1] * d[1] * winv];
            a += dd[0];
            b += dd[1];
            c += dd[2];
            let arm = hypot(d[0], d[1]);
            arm_scale = arm_scale.max(arm);
            *t = Tendon {
                d: *d,
                w: *w,
                winv,
                lo,
                hi,
                dd,
                m_lo: [d[0] * lo, d[1] * lo],
                m_hi: [d[0] * hi, d[1] * hi],
                lo_edge: w * (lo + tol_t),
                hi_edge: w * (hi - tol_t),
                arm,
            };
        }
        let det = a * c - b * b;
        if det.is_nan() || det <= 0.0 || det.is_infinite() {
            return Err(ParamError::RankDeficient);
        }
        let m_all_inv = [c / det, -b / det, a / det];
        if !all_finite(&m_all_inv) {
            return Err(ParamError::RankDeficient);
        }
        Ok(Self {
            tendons,
            kb: params.kb,
            m_all_inv,
            tol_t,
            moment_tol: TOL * arm_scale * hi * (N as f64),
        })
    }

    /// Tensions (N) that hold curvature `q` (1/m) with least energy: `D tau = K q`.
    pub fn allocate(&self, q: [f64; 2]) -> Result<Allocation<N>, AllocError> {
        self.allocate_moment([self.kb[0] * q[0], self.kb[1] * q[1]], None)
    }

    /// As [`Self::allocate`], starting from `hint` (for example the previous tick's active set),
    /// which makes consecutive solves along a trajectory cheaper. The result does not depend on
    /// the hint.
    pub fn allocate_from(
        &self,
        q: [f64; 2],
        hint: &[Bound; N],
    ) -> Result<Allocation<N>, AllocError> {
        self.allocate_moment([self.kb[0] * q[0], self.kb[1] * q[1]], Some(hint))
    }

    /// Tensions (N) that produce moment `m` (N*m), `D tau = m`, with least energy.
    pub fn allocate_moment(
        &self,
        m: [f64; 2],
        hint: Option<&[Bound; N]>,
    ) -> Result<Allocation<N>, AllocError> {
        if !all_finite(&m) {
            return Err(AllocError::NonFinite);
        }
        let mut set = match hint {
            Some(h) => *h,
            None => self.first_guess(m),
        };
        let mut candidates = 0u32;
        // Fast path: the primal-dual active-set iteration, which usually confirms its first or
        // second candidate.
        while candidates < FAST_CANDIDATES {
            candidates += 1;
            let cand = self.evaluate(m, &set);
            if cand.optimal {
                return Ok(self.finish(m, set, cand.tau, cand.refine, candidates));
            }
            let mut next = match cand.next {
                Next::Lambda(lambda) => self.classify(lambda),
                Next::Release(r) => Self::release(&self.tendons, &set, r),
            };
            if candidates == 1 && hint.is_some() {
                // A stale hint (the active set changed since the last tick): the first guess
                // is usually right at once, where iterating from the stale set may not be.
                let guess = self.first_guess(m);
                if guess != set {
                    next = guess;
                }
            }
            if next == set {
                break;
            }
            set = next;
        }
        // Robust path: Newton ascent on the dual with exact line search.
        if let Some(found) = self.dual_ascent(m, &mut candidates) {
            return Ok(found);
        }
        if !self.is_feasible(m) {
            return Err(AllocError::Infeasible);
        }
        self.enumerate(m, candidates)
    }

    /// The optimal candidate as an [`Allocation`], after (where the candidate's 2x2 system was
    /// ill-conditioned or singular) one step of iterative refinement of the free tensions: the
    /// residual `m - D tau` is computed as it stands and taken up by the free tendons through
    /// the same 2x2 system (its least-squares solution when they are not independent). Where two free arms are nearly parallel the 2x2 solve loses digits; this
    /// brings `D tau = m` back to rounding level, which `forward(inverse(q)) = q` to 1e-12
    /// relies on. The change is of the order of that loss, far inside the tolerances.
    #[inline]
    fn finish(
        &self,
        m: [f64; 2],
        set: [Bound; N],
        tau: [f64; N],
        refine: bool,
        candidates: u32,
    ) -> Allocation<N> {
        Allocation {
            tension: if refine {
                self.refine(m, &set, tau)
            } else {
                tau
            },
            active: set,
            candidates,
        }
    }

    /// The refinement step of [`Self::finish`].
    #[inline(never)]
    fn refine(&self, m: [f64; 2], set: &[Bound; N], mut tau: [f64; N]) -> [f64; N] {
        let mut res = m;
        let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
        for (t, (s, x)) in self.tendons.iter().zip(set.iter().zip(tau.iter())) {
            res[0] -= t.d[0] * x;
            res[1] -= t.d[1] * x;
            if *s == Bound::Free {
                a += t.dd[0];
                b += t.dd[1];
                c += t.dd[2];
            }
        }
        let trace = a + c;
        let det = a * c - b * b;
        let delta = if det > 1e-14 * trace * trace {
            Some([
                (c * res[0] - b * res[1]) / det,
                (a * res[1] - b * res[0]) / det,
            ])
        } else if trace > 0.0 {
            let u = if a >= c { [a, b] } else { [b, c] };
            let nu = hypot(u[0], u[1]);
            let ur = (u[0] * res[0] + u[1] * res[1]) / (nu * nu * trace);
            Some([u[0] * ur, u[1] * ur])
        } else {
            None
        };
        if let Some(dl) = delta {
            let mut refined = tau;
            for (t, (s, x)) in self.tendons.iter().zip(set.iter().zip(refined.iter_mut())) {
                if *s == Bound::Free {
                    *x += dot(t.d, dl) * t.winv;
                }
            }
            if all_finite(&refined) {
                tau = refined;
            }
        }
        tau
    }

    /// Maximises the dual function `h(lambda) = m . lambda - sum_i phi_i(d_i . lambda)`, where
    /// `phi_i(s) = max over tau in [lo, hi] of (s tau - w_i tau^2 / 2)`: concave, continuously
    /// differentiable and piecewise quadratic, with gradient `m - sum_i d_i tau_i(lambda)` and
    /// `tau_i(lambda) = clamp(d_i . lambda / w_i, lo, hi)`. Each iteration evaluates the
    /// active set `lambda` implies (returning it if optimal), steps along the Newton direction
    /// of that piece (where fewer than two free tendons are independent: along the direction
    /// in which the piece is linear, or the pseudo-inverse Newton step once that is level) and
    /// lands on the exact maximiser along that ray.
    /// `None` when the iteration stalls, when the dual is unbounded along the ray (then the
    /// request is infeasible, which the caller confirms exactly) or after
    /// `ASCENT_ITERATIONS` candidates.
    #[cold]
    #[inline(never)]
    fn dual_ascent(&self, m: [f64; 2], candidates: &mut u32) -> Option<Allocation<N>> {
        let [ia, ib, ic] = self.m_all_inv;
        let mut lambda = [ia * m[0] + ib * m[1], ib * m[0] + ic * m[1]];
        // The scale of sum_i d_i d_i^T / w_i, for gradient steps.
        let scale: f64 = self.tendons.iter().map(|t| t.dd[0] + t.dd[2]).sum();
        for _ in 0..ASCENT_ITERATIONS {
            let set = self.classify(lambda);
            *candidates = candidates.saturating_add(1);
            let cand = self.evaluate(m, &set);
            if cand.optimal {
                return Some(self.finish(m, set, cand.tau, cand.refine, *candidates));
            }
            // Gradient r = m - sum d_i tau_i(lambda) and the piece's Hessian J (negated).
            let mut r = m;
            let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
            for (t, s) in self.tendons.iter().zip(set.iter()) {
                let tau = (dot(t.d, lambda) * t.winv).clamp(t.lo, t.hi);
                r[0] -= t.d[0] * tau;
                r[1] -= t.d[1] * tau;
                if *s == Bound::Free {
                    a += t.dd[0];
                    b += t.dd[1];
                    c += t.dd[2];
                }
            }
            let trace = a + c;
            let det = a * c - b * b;
            let step = if det > 1e-8 * trace * trace {
                // Newton: the piece's own optimum.
                [(c * r[0] - b * r[1]) / det, (a * r[1] - b * r[0]) / det]
            } else if trace > 0.0 {
                // One independent free direction u (J = trace u u^T): the dual is linear along
                // the null direction n, so first climb along n out of this piece, then Newton
                // along u.
                let u = if a >= c { [a, b] } else { [b, c] };
                let nu = hypot(u[0], u[1]);
                let u = [u[0] / nu, u[1] / nu];
                let n = [-u[1], u[0]];
                let (rn, ru) = (dot(n, r), dot(u, r));
                if rn.abs() > 1e-9 * hypot(r[0], r[1]) {
                    [n[0] * rn / scale, n[1] * rn / scale]
                } else {
                    [u[0] * ru / trace, u[1] * ru / trace]
                }
            } else {
                // No free tendon: the dual is linear here; climb along the gradient.
                [r[0] / scale, r[1] / scale]
            };
            let t = self.line_search(m, lambda, step)?;
            if t.is_nan() || t <= 0.0 {
                return None;
            }
            lambda = [lambda[0] + t * step[0], lambda[1] + t * step[1]];
            if !all_finite(&lambda) {
                return None;
            }
        }
        None
    }

    /// The maximiser `t >= 0` of the dual along `lambda + t step`: where the directional
    /// derivative `m . step - sum_i (d_i . step) tau_i(lambda + t step)`, a non-increasing
    /// piecewise-linear function of `t` with breakpoints where a tension reaches a bound,
    /// crosses zero. `None` if it stays positive past the last breakpoint (the dual is unbounded
    /// along the ray) or is not positive at 0.
    fn line_search(&self, m: [f64; 2], lambda: [f64; 2], step: [f64; 2]) -> Option<f64> {
        let slope = |t: f64| {
            let x = [lambda[0] + t * step[0], lambda[1] + t * step[1]];
            let mut s = dot(m, step);
            for tendon in self.tendons.iter() {
                let tau = (dot(tendon.d, x) * tendon.winv).clamp(tendon.lo, tendon.hi);
                s -= dot(tendon.d, step) * tau;
            }
            s
        };
        // Breakpoints: t where d_i . (lambda + t step) = w_i lo or w_i hi.
        let mut lo_bp = [f64::INFINITY; N];
        let mut hi_bp = [f64::INFINITY; N];
        for (t, (l, h)) in self
            .tendons
            .iter()
            .zip(lo_bp.iter_mut().zip(hi_bp.iter_mut()))
        {
            let alpha = dot(t.d, lambda);
            let beta = dot(t.d, step);
            if beta != 0.0 {
                let tl = (t.w * t.lo - alpha) / beta;
                let th = (t.w * t.hi - alpha) / beta;
                if tl > 0.0 {
                    *l = tl;
                }
                if th > 0.0 {
                    *h = th;
                }
            }
        }
        let (mut t_prev, mut s_prev) = (0.0, slope(0.0));
        if s_prev.is_nan() || s_prev <= 0.0 {
            return None;
        }
        // Visit the breakpoints in increasing order (at most 2N of them).
        for _ in 0..(2 * N) {
            let next = lo_bp
                .iter()
                .chain(hi_bp.iter())
                .copied()
                .filter(|t| *t > t_prev)
                .fold(f64::INFINITY, f64::min);
            if !next.is_finite() {
                return None;
            }
            let s_next = slope(next);
            if s_next <= 0.0 {
                // Linear between the two breakpoints: interpolate the zero.
                return Some(t_prev + (next - t_prev) * s_prev / (s_prev - s_next));
            }
            (t_prev, s_prev) = (next, s_next);
        }
        None
    }

    /// The first active set without a hint: with `lambda_0` the unconstrained minimum-norm
    /// multiplier, tendons with `d_i . lambda_0 <= 0` (the slack side) at `tmin`, those whose
    /// unconstrained tension exceeds `tmax` at `tmax`, the others free.
    fn first_guess(&self, m: [f64; 2]) -> [Bound; N] {
        let [a, b, c] = self.m_all_inv;
        let lambda = [a * m[0] + b * m[1], b * m[0] + c * m[1]];
        let mut set = [Bound::Free; N];
        for (s, t) in set.iter_mut().zip(self.tendons.iter()) {
            let g = dot(t.d, lambda);
            *s = if g <= 0.0 {
                Bound::Lower
            } else if g * t.winv > t.hi {
                Bound::Upper
            } else {
                Bound::Free
            };
        }
        set
    }

    /// The active set that multipliers `lambda` imply: each tension's unconstrained value
    /// `d_i . lambda / w_i` against its bounds.
    fn classify(&self, lambda: [f64; 2]) -> [Bound; N] {
        let mut set = [Bound::Free; N];
        for (s, t) in set.iter_mut().zip(self.tendons.iter()) {
            let v = dot(t.d, lambda) * t.winv;
            *s = if v < t.lo {
                Bound::Lower
            } else if v > t.hi {
                Bound::Upper
            } else {
                Bound::Free
            };
        }
        set
    }

    /// Frees the bound tendons whose release moves the moment toward the missing part `r`:
    /// those at `tmin` with `d_i . r > 0` and those at `tmax` with `d_i . r < 0`.
    fn release(tendons: &[Tendon; N], set: &[Bound; N], r: [f64; 2]) -> [Bound; N] {
        let mut next = *set;
        for (s, t) in next.iter_mut().zip(tendons.iter()) {
            let p = dot(t.d, r);
            if (*s == Bound::Lower && p > 0.0) || (*s == Bound::Upper && p < 0.0) {
                *s = Bound::Free;
            }
        }
        next
    }

    /// Solves the equality-constrained problem of one active set and checks its KKT conditions.
    fn evaluate(&self, m: [f64; 2], set: &[Bound; N]) -> Candidate<N> {
        let mut r = m;
        let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
        for (t, s) in self.tendons.iter().zip(set.iter()) {
            match s {
                Bound::Free => {
                    a += t.dd[0];
                    b += t.dd[1];
                    c += t.dd[2];
                }
                Bound::Lower => {
                    r[0] -= t.m_lo[0];
                    r[1] -= t.m_lo[1];
                }
                Bound::Upper => {
                    r[0] -= t.m_hi[0];
                    r[1] -= t.m_hi[1];
                }
            }
        }
        let trace = a + c;
        let det = a * c - b * b;
        if det > 1e-12 * trace * trace {
            // Two independent free tendons: lambda is unique.
            let lambda = [(c * r[0] - b * r[1]) / det, (a * r[1] - b * r[0]) / det];
            let mut tau = [0.0; N];
            let mut ok = true;
            for (tau_i, (t, s)) in tau.iter_mut().zip(self.tendons.iter().zip(set.iter())) {
                let g = dot(t.d, lambda);
                match s {
                    Bound::Free => {
                        let v = g * t.winv;
                        *tau_i = v;
                        ok &= v >= t.lo - self.tol_t && v <= t.hi + self.tol_t;
                    }
                    Bound::Lower => {
                        *tau_i = t.lo;
                        ok &= g <= t.lo_edge;
                    }
                    Bound::Upper => {
                        *tau_i = t.hi;
                        ok &= g >= t.hi_edge;
                    }
                }
            }
            return Candidate {
                tau,
                optimal: ok && all_finite(&tau),
                next: Next::Lambda(lambda),
                // The solve loses about log10(trace^2 / det) digits.
                refine: det < 1e-4 * trace * trace,
            };
        }
        self.evaluate_deficient(set, r, [a, b, c])
    }

    /// The rest of [`Self::evaluate`] when fewer than two free tendons are independent:
    /// `lambda = lambda_p + s n` with `s` free along the null direction `n`, constrained by the
    /// bound tendons' multiplier signs.
    fn evaluate_deficient(&self, set: &[Bound; N], r: [f64; 2], abc: [f64; 3]) -> Candidate<N> {
        let [a, b, c] = abc;
        let trace = a + c;
        let mut tau = [0.0; N];
        for (tau_i, (t, s)) in tau.iter_mut().zip(self.tendons.iter().zip(set.iter())) {
            match s {
                Bound::Lower => *tau_i = t.lo,
                Bound::Upper => *tau_i = t.hi,
                Bound::Free => {}
            }
        }
        if trace.is_nan() || trace <= 0.0 {
            // No free tendon can pull: the bound tensions alone must make the moment.
            if r[0] * r[0] + r[1] * r[1] > self.moment_tol * self.moment_tol {
                return Candidate {
                    tau,
                    optimal: false,
                    next: Next::Release(r),
                    refine: false,
                };
            }
            return match self.bound_multipliers(set) {
                Some(lambda) => Candidate {
                    tau,
                    optimal: all_finite(&tau),
                    next: Next::Lambda(lambda),
                    refine: false,
                },
                None => Candidate {
                    tau,
                    optimal: false,
                    next: Next::Lambda([0.0, 0.0]),
                    refine: false,
                },
            };
        }
        // Rank one: M = trace * u u^T.
        let u = unit(if a >= c { [a, b] } else { [b, c] });
        let ur = dot(u, r);
        let lp = [u[0] * ur / trace, u[1] * ur / trace];
        let off = [r[0] - u[0] * ur, r[1] - u[1] * ur];
        let off2 = off[0] * off[0] + off[1] * off[1];
        if off2 > self.moment_tol * self.moment_tol {
            return Candidate {
                tau,
                optimal: false,
                next: Next::Release(off),
                refine: false,
            };
        }
        let n = [-u[1], u[0]];
        // Free tensions within bounds; bound ones with multipliers of the right sign, which
        // bounds s to [s_min, s_max].
        let (mut s_min, mut s_max) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut ok = true;
        for (tau_i, (t, s)) in tau.iter_mut().zip(self.tendons.iter().zip(set.iter())) {
            let g = dot(t.d, lp);
            let (sign, slack) = match s {
                Bound::Free => {
                    let v = g * t.winv;
                    *tau_i = v;
                    ok &= v >= t.lo - self.tol_t && v <= t.hi + self.tol_t;
                    continue;
                }
                // Lower: d.lambda <= lo_edge; Upper: d.lambda >= hi_edge.
                Bound::Lower => (1.0, t.lo_edge - g),
                Bound::Upper => (-1.0, g - t.hi_edge),
            };
            let dn = sign * dot(t.d, n);
            if dn.abs() <= 1e-12 * t.arm {
                ok &= slack >= 0.0;
            } else if dn > 0.0 {
                s_max = s_max.min(slack / dn);
            } else {
                s_min = s_min.max(slack / dn);
            }
        }
        ok &= s_min <= s_max;
        let s = if s_min > 0.0 { s_min } else { s_max.min(0.0) };
        let s = if s.is_finite() { s } else { 0.0 };
        Candidate {
            tau,
            optimal: ok && all_finite(&tau),
            next: Next::Lambda([lp[0] + s * n[0], lp[1] + s * n[1]]),
            // Accepted with a moment left over (nearly parallel free arms): refine.
            refine: off2 > 1e-26 * (r[0] * r[0] + r[1] * r[1]),
        }
    }

    /// Multipliers for an active set with no free tendon: any `lambda` with `d_i . lambda <=
    /// w_i tmin` for tendons at the lower bound and `>= w_i tmax` at the upper one. The set of
    /// such `lambda` is a polygon; when it is not empty it contains the origin, a vertex (two
    /// constraint lines meeting) or, when all arms are parallel, a point of a constraint line.
    fn bound_multipliers(&self, set: &[Bound; N]) -> Option<[f64; 2]> {
        let half_plane = |i: usize| -> Option<([f64; 2], f64)> {
            let t = self.tendons.get(i)?;
            match set.get(i)? {
                Bound::Lower => Some((t.d, t.lo_edge)),
                Bound::Upper => Some(([-t.d[0], -t.d[1]], -t.hi_edge)),
                Bound::Free => None,
            }
        };
        let inside = |lambda: [f64; 2]| {
            (0..N).all(|i| match half_plane(i) {
                Some((a, c)) => dot(a, lambda) <= c * (1.0 + TOL) + TOL * self.moment_tol,
                None => true,
            })
        };
        if inside([0.0, 0.0]) {
            return Some([0.0, 0.0]);
        }
        for i in 0..N {
            let Some((ai, ci)) = half_plane(i) else {
                continue;
            };
            let n2 = dot(ai, ai);
            if n2 > 0.0 {
                let foot = [ai[0] * ci / n2, ai[1] * ci / n2];
                if inside(foot) {
                    return Some(foot);
                }
            }
            for j in (i + 1)..N {
                let Some((aj, cj)) = half_plane(j) else {
                    continue;
                };
                let det = ai[0] * aj[1] - ai[1] * aj[0];
                if det.abs() <= 1e-12 * n2.max(dot(aj, aj)) {
                    continue;
                }
                let v = [
                    (ci * aj[1] - cj * ai[1]) / det,
                    (ai[0] * cj - aj[0] * ci) / det,
                ];
                if inside(v) {
                    return Some(v);
                }
            }
        }
        None
    }

    /// Whether some `tau` in the box makes `D tau = m`: `m` must lie in the zonotope
    /// `D [lo, hi]^N`, whose facet normals in 2D are the arms turned by 90 degrees.
    #[inline(never)]
    fn is_feasible(&self, m: [f64; 2]) -> bool {
        self.tendons.iter().all(|ti| {
            let n = [-ti.d[1], ti.d[0]];
            [1.0, -1.0].iter().all(|sign| {
                let v = [sign * n[0], sign * n[1]];
                let support: f64 = self
                    .tendons
                    .iter()
                    .map(|tj| {
                        let p = dot(v, tj.d);
                        (p * tj.lo).max(p * tj.hi)
                    })
                    .sum();
                dot(v, m) <= support + self.moment_tol * hypot(v[0], v[1])
            })
        })
    }

    /// Tries every active set: the bounded fallback when the iteration does not settle.
    #[cold]
    #[inline(never)]
    fn enumerate(&self, m: [f64; 2], mut candidates: u32) -> Result<Allocation<N>, AllocError> {
        let total = 3u32.saturating_pow(N as u32);
        for code in 0..total {
            let mut set = [Bound::Free; N];
            let mut rest = code;
            for s in set.iter_mut() {
                *s = match rest % 3 {
                    0 => Bound::Free,
                    1 => Bound::Lower,
                    _ => Bound::Upper,
                };
                rest /= 3;
            }
            candidates = candidates.saturating_add(1);
            let cand = self.evaluate(m, &set);
            if cand.optimal {
                return Ok(self.finish(m, set, cand.tau, cand.refine, candidates));
            }
        }
        Err(AllocError::Infeasible)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default() -> Allocator<4> {
        Allocator::new(&CatheterParams::default()).unwrap()
    }

    fn moment_of(p: &CatheterParams<4>, tau: &[f64; 4]) -> [f64; 2] {
        let mut m = [0.0; 2];
        for (d, t) in p.moment_arms().iter().zip(tau) {
            m[0] += d[0] * t;
            m[1] += d[1] * t;
        }
        m
    }

    #[test]
    fn straight_means_every_tendon_at_tmin() {
        let a = default().allocate([0.0, 0.0]).unwrap();
        assert_eq!(a.tension, [CatheterParams::<4>::default().tmin; 4]);
        assert_eq!(a.active, [Bound::Lower; 4]);
    }

    #[test]
    fn symmetric_closed_form() {
        // Bending about y by ky: tendon 0 (+x) pulls, its antagonist 2 (-x) sits at tmin, the
        // other pair at tmin too: T0 = tmin + Kb ky / r.
        let p = CatheterParams::<4>::default();
        let alloc = default();
        for ky in [1.0, 10.0, 40.0] {
            let a = alloc.allocate([0.0, ky]).unwrap();
            let t0 = p.tmin + p.kb[1] * ky / 1.2e-3;
            assert!((a.tension[0] - t0).abs() < 1e-12 * t0);
            for t in [a.tension[1], a.tension[2], a.tension[3]] {
                assert!((t - p.tmin).abs() < 1e-12);
            }
            assert_eq!(a.active[0], Bound::Free);
        }
        // Both axes: each antagonistic pair independently.
        let a = alloc.allocate([-20.0, 15.0]).unwrap();
        let m = moment_of(&p, &a.tension);
        assert!((m[0] - p.kb[0] * -20.0).abs() < 1e-15);
        assert!((m[1] - p.kb[1] * 15.0).abs() < 1e-15);
        assert!((a.tension[2] - p.tmin).abs() < 1e-12);
        assert!((a.tension[3] - p.tmin).abs() < 1e-12);
    }

    #[test]
    fn zero_tmin_spreads_the_load() {
        // Without a lower bound that binds, the least-norm solution pushes and pulls: with
        // tmin = 0 the push side is cut at zero and the pull side carries everything.
        let p = CatheterParams::<4> {
            tmin: 0.0,
            ..CatheterParams::default()
        };
        let a = Allocator::new(&p).unwrap().allocate([0.0, 10.0]).unwrap();
        assert!((a.tension[0] - p.kb[1] * 10.0 / 1.2e-3).abs() < 1e-12);
        assert_eq!(a.tension[2], 0.0);
    }

    #[test]
    fn beyond_tmax_is_infeasible_not_clipped() {
        let p = CatheterParams::<4>::default();
        // (tmax - tmin) * r / Kb is the largest curvature one tendon can hold.
        let k_max = (p.tmax - p.tmin) * 1.2e-3 / p.kb[1];
        assert!(default().allocate([0.0, 0.999 * k_max]).is_ok());
        assert_eq!(
            default().allocate([0.0, 1.001 * k_max]),
            Err(AllocError::Infeasible)
        );
        assert_eq!(
            default().allocate([f64::NAN, 0.0]),
            Err(AllocError::NonFinite)
        );
        assert_eq!(
            default().allocate([1e308, 1e308]),
            Err(AllocError::Infeasible)
        );
    }

    #[test]
    fn hint_does_not_change_the_answer() {
        let alloc = default();
        let q = [12.0, -7.0];
        let cold = alloc.allocate(q).unwrap();
        for hint in [[Bound::Upper; 4], [Bound::Free; 4], [Bound::Lower; 4]] {
            let warm = alloc.allocate_from(q, &hint).unwrap();
            for (a, b) in warm.tension.iter().zip(cold.tension.iter()) {
                assert!((a - b).abs() <= 1e-12 * b.abs());
            }
        }
        let warm = alloc.allocate_from(q, &cold.active).unwrap();
        assert_eq!(warm.candidates, 1);
    }

    #[test]
    fn weights_shift_load_to_cheap_tendons() {
        // Six tendons: a heavy weight on tendon 5 makes the optimum load it much less than
        // with equal weights.
        let mut p = CatheterParams::<6>::symmetric(1e-3);
        p.tmin = 0.0;
        let even = Allocator::new(&p).unwrap().allocate([5.0, 5.0]).unwrap();
        let mut w = [1.0; 6];
        w[5] = 10.0;
        let heavy = Allocator::with_weights(&p, w)
            .unwrap()
            .allocate([5.0, 5.0])
            .unwrap();
        assert!(even.tension[5] > 0.5 && heavy.tension[5] < 0.5 * even.tension[5]);
        assert!(Allocator::with_weights(&p, [0.0; 6]).is_err());
    }

    /// The two slow paths, on their own, agree with the fast one: the robust dual ascent and
    /// the exhaustive enumeration (which the seeded problems of the reference tests almost
    /// never reach).
    #[test]
    fn ascent_and_enumeration_agree_with_the_iteration() {
        let mut p = CatheterParams::<5>::symmetric(1.1e-3);
        for (i, (deg, r)) in [
            (5.0_f64, 1.2e-3),
            (80.0, 0.9e-3),
            (150.0, 1.3e-3),
            (230.0, 1.0e-3),
            (300.0, 1.1e-3),
        ]
        .iter()
        .enumerate()
        {
            p.dx[i] = r * deg.to_radians().cos();
            p.dy[i] = r * deg.to_radians().sin();
        }
        let alloc = Allocator::with_weights(&p, [1.0, 2.0, 0.5, 1.5, 1.0]).unwrap();
        let mut checked = 0;
        for k in 0..400 {
            let angle = k as f64 * 0.7;
            let size = 0.05 * (k % 20) as f64;
            let m = [size * 1e-2 * angle.cos(), size * 1e-2 * angle.sin()];
            let Ok(fast) = alloc.allocate_moment(m, None) else {
                assert!(alloc.enumerate(m, 0).is_err());
                continue;
            };
            let mut n = 0;
            let ascent = alloc.dual_ascent(m, &mut n).unwrap();
            let all = alloc.enumerate(m, 0).unwrap();
            for ((a, b), c) in fast
                .tension
                .iter()
                .zip(ascent.tension.iter())
                .zip(all.tension.iter())
            {
                assert!((a - b).abs() <= 1e-9 * p.tmax && (a - c).abs() <= 1e-9 * p.tmax);
            }
            checked += 1;
        }
        assert!(checked > 200);
    }
}
