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
//! The solver runs a primal-dual active-set iteration (semismooth Newton on the dual) from the
//! unconstrained minimum-norm solution, or from a caller's hint such as the previous tick's
//! active set; it usually confirms optimality on the first or second candidate. Should it not
//! within `N + 8` candidates, an exact test on the zonotope `D [tmin, tmax]^N` decides
//! feasibility, and a feasible request falls back to enumerating all `3^N` active sets. The
//! work is therefore bounded (at most `N + 8 + 3^N` candidates of `O(N)` each), needs no heap,
//! and an infeasible request is always reported as [`AllocError::Infeasible`], never clipped.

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

/// The tension allocator for one catheter: `D`, `W`, the bounds and `K`, with the
/// unconstrained solution's 2x2 inverse precomputed.
#[derive(Debug, Clone, PartialEq)]
pub struct Allocator<const N: usize> {
    arms: [[f64; 2]; N],
    w: [f64; N],
    winv: [f64; N],
    lo: [f64; N],
    hi: [f64; N],
    kb: [f64; 2],
    /// Inverse of `sum_i d_i d_i^T / w_i` as `[a, b, c]` of `[[a, b], [b, c]]`.
    m_all_inv: [f64; 3],
    /// Scale of tensions (N) and of moments (N*m) for the tolerances.
    tau_scale: f64,
    moment_tol: f64,
}

/// One active set, evaluated.
struct Candidate<const N: usize> {
    tau: [f64; N],
    lambda: [f64; 2],
    optimal: bool,
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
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
        let arms = params.moment_arms();
        let winv = weights.map(|w| 1.0 / w);
        let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
        let mut arm_scale: f64 = 0.0;
        for (d, wi) in arms.iter().zip(winv.iter()) {
            a += wi * d[0] * d[0];
            b += wi * d[0] * d[1];
            c += wi * d[1] * d[1];
            arm_scale = arm_scale.max(hypot(d[0], d[1]));
        }
        let det = a * c - b * b;
        if det.is_nan() || det <= 0.0 || det.is_infinite() {
            return Err(ParamError::RankDeficient);
        }
        let tau_scale = params.tmax.max(1e-300);
        Ok(Self {
            arms,
            w: weights,
            winv,
            lo: [params.tmin; N],
            hi: [params.tmax; N],
            kb: params.kb,
            m_all_inv: [c / det, -b / det, a / det],
            tau_scale,
            moment_tol: TOL * arm_scale * tau_scale * (N as f64),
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
            None => {
                let [a, b, c] = self.m_all_inv;
                self.classify([a * m[0] + b * m[1], b * m[0] + c * m[1]])
            }
        };
        let mut candidates = 0u32;
        let limit = N as u32 + 8;
        while candidates < limit {
            candidates += 1;
            let cand = self.evaluate(m, &set);
            if cand.optimal {
                return Ok(Allocation {
                    tension: cand.tau,
                    active: set,
                    candidates,
                });
            }
            let next = self.classify(cand.lambda);
            if next == set {
                break;
            }
            set = next;
        }
        if !self.is_feasible(m) {
            return Err(AllocError::Infeasible);
        }
        self.enumerate(m, candidates)
    }

    /// The active set that multipliers `lambda` imply: each tension's unconstrained value
    /// `d_i . lambda / w_i` against its bounds.
    fn classify(&self, lambda: [f64; 2]) -> [Bound; N] {
        let mut set = [Bound::Free; N];
        for (s, (((d, wi), lo), hi)) in set.iter_mut().zip(
            self.arms
                .iter()
                .zip(self.winv.iter())
                .zip(self.lo.iter())
                .zip(self.hi.iter()),
        ) {
            let t = dot(*d, lambda) * wi;
            *s = if t < *lo {
                Bound::Lower
            } else if t > *hi {
                Bound::Upper
            } else {
                Bound::Free
            };
        }
        set
    }

    /// Solves the equality-constrained problem of one active set and checks its KKT conditions.
    fn evaluate(&self, m: [f64; 2], set: &[Bound; N]) -> Candidate<N> {
        let mut tau = [0.0; N];
        let mut r = m;
        let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
        for ((t, s), ((d, wi), (lo, hi))) in tau.iter_mut().zip(set.iter()).zip(
            self.arms
                .iter()
                .zip(self.winv.iter())
                .zip(self.lo.iter().zip(self.hi.iter())),
        ) {
            match s {
                Bound::Free => {
                    a += wi * d[0] * d[0];
                    b += wi * d[0] * d[1];
                    c += wi * d[1] * d[1];
                }
                Bound::Lower | Bound::Upper => {
                    *t = if *s == Bound::Lower { *lo } else { *hi };
                    r[0] -= d[0] * *t;
                    r[1] -= d[1] * *t;
                }
            }
        }
        let trace = a + c;
        let det = a * c - b * b;
        let rejected = |lambda| Candidate {
            tau,
            lambda,
            optimal: false,
        };
        // lambda = lambda_p + s * n, s free when fewer than two free tendons are independent.
        let (lambda_p, null) = if det > 1e-12 * trace * trace {
            (
                [(c * r[0] - b * r[1]) / det, (a * r[1] - b * r[0]) / det],
                None,
            )
        } else if trace > 0.0 {
            // Rank one: M = trace * u u^T.
            let u = if a >= c { [a, b] } else { [b, c] };
            let nu = hypot(u[0], u[1]);
            let u = [u[0] / nu, u[1] / nu];
            let ur = dot(u, r);
            let lp = [u[0] * ur / trace, u[1] * ur / trace];
            if hypot(r[0] - u[0] * ur, r[1] - u[1] * ur) > self.moment_tol {
                return rejected(lp);
            }
            (lp, Some([-u[1], u[0]]))
        } else {
            if hypot(r[0], r[1]) > self.moment_tol {
                return rejected([0.0, 0.0]);
            }
            return match self.bound_multipliers(set) {
                Some(lambda) => Candidate {
                    tau,
                    lambda,
                    optimal: true,
                },
                None => rejected([0.0, 0.0]),
            };
        };
        // Free tensions within bounds; bound ones with multipliers of the right sign.
        let tol_t = TOL * self.tau_scale;
        let (mut s_min, mut s_max) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut ok = true;
        for ((t, s), ((d, (w, wi)), (lo, hi))) in tau.iter_mut().zip(set.iter()).zip(
            self.arms
                .iter()
                .zip(self.w.iter().zip(self.winv.iter()))
                .zip(self.lo.iter().zip(self.hi.iter())),
        ) {
            let g = dot(*d, lambda_p);
            match s {
                Bound::Free => {
                    *t = g * wi;
                    ok &= *t >= lo - tol_t && *t <= hi + tol_t;
                }
                Bound::Lower | Bound::Upper => {
                    // Lower: d.lambda <= w lo; Upper: d.lambda >= w hi, i.e. -d.lambda <= -w hi.
                    let (sign, edge) = if *s == Bound::Lower {
                        (1.0, *lo)
                    } else {
                        (-1.0, *hi)
                    };
                    let slack = sign * (w * edge - g) + w * tol_t;
                    match null {
                        None => ok &= slack >= 0.0,
                        Some(n) => {
                            let dn = sign * dot(*d, n);
                            if dn.abs() <= 1e-12 * hypot(d[0], d[1]) {
                                ok &= slack >= 0.0;
                            } else if dn > 0.0 {
                                s_max = s_max.min(slack / dn);
                            } else {
                                s_min = s_min.max(slack / dn);
                            }
                        }
                    }
                }
            }
        }
        let lambda = match null {
            None => lambda_p,
            Some(n) => {
                ok &= s_min <= s_max;
                let s = if s_min > 0.0 { s_min } else { s_max.min(0.0) };
                let s = if s.is_finite() { s } else { 0.0 };
                [lambda_p[0] + s * n[0], lambda_p[1] + s * n[1]]
            }
        };
        Candidate {
            tau,
            lambda,
            optimal: ok && all_finite(&tau),
        }
    }

    /// Multipliers for an active set with no free tendon: any `lambda` with `d_i . lambda <=
    /// w_i tmin` for tendons at the lower bound and `>= w_i tmax` at the upper one. The set of
    /// such `lambda` is a polygon; when it is not empty it contains the origin, a vertex (two
    /// constraint lines meeting) or, when all arms are parallel, a point of a constraint line.
    fn bound_multipliers(&self, set: &[Bound; N]) -> Option<[f64; 2]> {
        let tol_t = TOL * self.tau_scale;
        let half_plane = |i: usize| -> Option<([f64; 2], f64)> {
            let d = *self.arms.get(i)?;
            let w = *self.w.get(i)?;
            match set.get(i)? {
                Bound::Lower => Some((d, w * (self.lo.get(i)? + tol_t))),
                Bound::Upper => Some(([-d[0], -d[1]], -w * (self.hi.get(i)? - tol_t))),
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
    fn is_feasible(&self, m: [f64; 2]) -> bool {
        self.arms.iter().all(|d| {
            let n = [-d[1], d[0]];
            [1.0, -1.0].iter().all(|sign| {
                let v = [sign * n[0], sign * n[1]];
                let support: f64 = self
                    .arms
                    .iter()
                    .zip(self.lo.iter().zip(self.hi.iter()))
                    .map(|(dj, (lo, hi))| {
                        let p = dot(v, *dj);
                        (p * lo).max(p * hi)
                    })
                    .sum();
                dot(v, m) <= support + self.moment_tol * hypot(v[0], v[1])
            })
        })
    }

    /// Tries every active set: the bounded fallback when the iteration does not settle.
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
            candidates += 1;
            let cand = self.evaluate(m, &set);
            if cand.optimal {
                return Ok(Allocation {
                    tension: cand.tau,
                    active: set,
                    candidates,
                });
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
        assert_eq!(a.tension, [0.5; 4]);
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
                assert!((t - 0.5).abs() < 1e-12);
            }
            assert_eq!(a.active[0], Bound::Free);
        }
        // Both axes: each antagonistic pair independently.
        let a = alloc.allocate([-20.0, 15.0]).unwrap();
        let m = moment_of(&p, &a.tension);
        assert!((m[0] - p.kb[0] * -20.0).abs() < 1e-15);
        assert!((m[1] - p.kb[1] * 15.0).abs() < 1e-15);
        assert!((a.tension[2] - 0.5).abs() < 1e-12);
        assert!((a.tension[3] - 0.5).abs() < 1e-12);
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
}
