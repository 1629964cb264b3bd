//! An elastic tendon in a sheath with friction: the lumped stick-slip model of the
//! tendon-sheath mechanism.
//!
//! The tendon is `n + 1` elastic segments of stiffness `k = (n + 1) EA / L` (N/m) between the
//! proximal end (the spool, displacement `u_0`), `n` friction nodes (`u_1 .. u_n`) and the
//! distal end in the bending section (`u_{n+1}`). Displacements are positive toward the
//! motor (pulled). A segment carries `T_j = k max(u_j - u_{j+1} + p_j, 0)`: it never pushes,
//! so a tendon paid out past its unloaded length goes slack. `p_0 = -slack` models the slack
//! between spool and sheath at magnetic contact; the other segments start unloaded.
//!
//! Each node is massless and held by friction against the sheath. Where the sheath turns
//! through `phi = wrap / n`, the capstan law `dT/ds = -mu T dphi/ds` gives a node a Coulomb
//! capacity proportional to the local tension; with a tension-independent part `f` (seals,
//! the sheath's own preload) a node sticks while
//!
//! ```text
//! |T_left - T_right| <= a (T_left + T_right) + f,   a = mu phi / 2,  f = coulomb / n
//! ```
//!
//! and otherwise slides, against that capacity plus a viscous drag `c_v u'` of the lubricated
//! contact (a rate-dependent part: tendon-sheath friction grows with sliding speed):
//!
//! ```text
//! T_left - T_right = sign(u') (a (T_left + T_right) + f) + c_v u'
//! ```
//!
//! This is the discretised capstan-friction model of tendon-sheath transmission (Kaneko et
//! al. 1991; Do et al. 2015), with viscous drag: friction grows with tension and speed, the
//! distal end lags the proximal one on pulling and leads it on release, and the lost motion
//! on each reversal makes the hysteresis loop. Each substep makes one Gauss-Seidel sweep over
//! the nodes and moves each to its exact local equilibrium, implicit in time
//! (`u' = (u - u_prev) / dt`); tensions are piecewise linear in the node's position, so the
//! equilibrium is closed form.
//!
//! The four tendons are stored node-major ([`Tendons`]: node `j` of every tendon side by side)
//! and node `j` of all four is updated together, so the four independent chains overlap in
//! the processor (one chain alone is latency-bound).

use super::lanes::Lanes;

/// Fixed values of the tendons in SI units, one lane per tendon.
#[derive(Debug, Clone, PartialEq)]
pub struct TendonParams {
    /// Segment stiffness `k = (n + 1) EA / L` (N/m).
    pub k: Lanes,
    /// Slack at contact (m of tendon).
    pub slack: Lanes,
    /// Capstan factor per node `a = mu phi / 2`.
    pub a: Lanes,
    /// Tension-independent friction per node (N).
    pub f: Lanes,
    /// Viscous drag per node (N*s/m).
    pub cv: Lanes,
}

/// The tendons' constants for the sweep at one time step: their parameters, the drag
/// `c = c_v / dt` and the reciprocals of every piece's slope, so the sweep has no division.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Coeffs {
    /// Time step (s) they were computed for; NaN before the first sweep.
    dt: f64,
    k: Lanes,
    a: Lanes,
    f: Lanes,
    /// `c = c_v / dt` (N/m).
    c: Lanes,
    /// `1 / (2 k + c)`.
    both: Lanes,
    /// `1 / (k (1 - a) + c)`.
    minus: Lanes,
    /// `1 / (k (1 + a) + c)`.
    plus: Lanes,
}

impl Coeffs {
    const UNSET: Self = Self {
        dt: f64::NAN,
        k: Lanes::splat(0.0),
        a: Lanes::splat(0.0),
        f: Lanes::splat(0.0),
        c: Lanes::splat(0.0),
        both: Lanes::splat(0.0),
        minus: Lanes::splat(0.0),
        plus: Lanes::splat(0.0),
    };

    fn new(dt: f64, p: &TendonParams) -> Self {
        let (k, a, c) = (p.k, p.a, p.cv.map(|cv| cv / dt));
        let one = Lanes::splat(1.0);
        Self {
            dt,
            k,
            a,
            f: p.f,
            c,
            both: one / (2.0 * k + c),
            minus: one / (k * (1.0 - a) + c),
            plus: one / (k * (1.0 + a) + c),
        }
    }
}

/// `max(x, 0)` by one comparison (a single `maxsd`; `f64::max` adds NaN handling).
#[inline(always)]
pub fn positive_part(x: f64) -> f64 {
    if x > 0.0 { x } else { 0.0 }
}

fn lane(v: &Lanes, l: usize) -> f64 {
    v.get(l).unwrap_or(0.0)
}

/// The state of the four tendons: node displacements (m), node-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Tendons {
    nodes: Vec<Lanes>,
    coeffs: Coeffs,
}

impl Tendons {
    /// Unloaded tendons with `n` friction nodes each (`n >= 1`).
    pub fn new(n: usize) -> Self {
        Self {
            nodes: vec![Lanes::splat(0.0); n.max(1)],
            coeffs: Coeffs::UNSET,
        }
    }

    /// Displacements (m) of every friction node of tendon `i`, proximal first.
    pub fn nodes(&self, i: usize) -> Vec<f64> {
        self.nodes.iter().map(|n| lane(n, i)).collect()
    }

    /// Displacements (m) of the first friction node of every tendon.
    pub fn first_nodes(&self) -> Lanes {
        self.nodes.first().copied().unwrap_or_default()
    }

    /// Displacements (m) of the last friction node of every tendon, where the distal segment
    /// starts.
    pub fn last_nodes(&self) -> Lanes {
        self.nodes.last().copied().unwrap_or_default()
    }

    /// Tensions (N) of the proximal segments for proximal-end displacements `u0` (m): what the
    /// spools (and through them the motors) feel. `T = k max(u0 - u_1 - slack, 0)`.
    #[inline(always)]
    pub fn proximal_tensions(&self, u0: Lanes, p: &TendonParams) -> Lanes {
        p.k * (u0 - self.first_nodes() - p.slack).positive_part()
    }

    /// Tensions (N) of the distal segments for distal-end displacements `w` (m): what pulls
    /// on the bending section. `T = k max(u_n - w, 0)`.
    pub fn distal_tensions(&self, w: Lanes, p: &TendonParams) -> Lanes {
        p.k * (self.last_nodes() - w).positive_part()
    }

    /// Tensions (N) of every segment of tendon `i`, proximal first, for end displacements
    /// `u0` and `w` (m).
    pub fn segment_tensions(&self, i: usize, u0: f64, w: f64, p: &TendonParams) -> Vec<f64> {
        let k = lane(&p.k, i);
        let mut out = Vec::with_capacity(self.nodes.len() + 1);
        let mut left = u0 - lane(&p.slack, i);
        for n in &self.nodes {
            let u = lane(n, i);
            out.push(k * positive_part(left - u));
            left = u;
        }
        out.push(k * positive_part(left - w));
        out
    }

    /// One Gauss-Seidel sweep over `dt` (s), proximal to distal: each node moves to its local
    /// equilibrium given its neighbours, the ends at `u0` (proximal) and `w` (distal) (m).
    #[inline(always)]
    pub fn relax(&mut self, u0: Lanes, w: Lanes, dt: f64, p: &TendonParams) {
        if self.coeffs.dt != dt {
            self.coeffs = Coeffs::new(dt, p);
        }
        let co = &self.coeffs;
        // The proximal neighbour, with the first segment's prestretch (slack).
        let mut left = u0 - p.slack;
        let n = self.nodes.len();
        for j in 0..n {
            let right = self.nodes.get(j + 1).copied().unwrap_or(w);
            if let Some(u) = self.nodes.get_mut(j) {
                *u = node_equilibrium(*u, left, right, co);
                left = *u;
            }
        }
    }
}

/// New positions of one node of every tendon, now at `u`, between segments ending at `left`
/// (proximal, prestretch included) and `right` (distal), both of stiffness `k`.
///
/// With `T_l = k max(left - u, 0)` and `T_r = k max(u - right, 0)`: a node stays while
/// `|T_l - T_r| <= a (T_l + T_r) + f`; otherwise, with `s = sign(T_l - T_r)`, it moves to the
/// root of `h(u') = T_l - T_r - s (a (T_l + T_r) + f) - c (u' - u)` (`c = c_v / dt`), which
/// is decreasing (`a < 1/2`) and linear on each piece (both segments taut, one slack): the
/// piece whose root is consistent holds it. (Where both are slack `h = -s f - c (u' - u)`
/// keeps the sign it has past `u`, so the root is never there.) Each candidate is computed in
/// every lane and the first consistent one selected; the one-segment candidates only when some
/// lane is neither stuck nor both-taut.
#[inline(always)]
fn node_equilibrium(u: Lanes, left: Lanes, right: Lanes, co: &Coeffs) -> Lanes {
    let Coeffs {
        k,
        a,
        f,
        c,
        both,
        minus,
        plus,
        ..
    } = *co;
    let tl = k * (left - u).positive_part();
    let tr = k * (u - right).positive_part();
    let net = tl - tr;
    let stuck = net.abs().le(a * (tl + tr) + f);
    let pos = net.gt(Lanes::splat(0.0));
    // Both taut: a (T_l + T_r) = a k (left - right) does not depend on u', and the root is
    // `(k (left + right) - s a k (left - right) + c u - s f) / (2 k + c)`. It is computed for
    // both signs before the sign is known, which takes the sign's wait off the node's chain
    // of dependent operations; `s = +-1` only flips signs, so these are the IEEE values of
    // the formula with `s` multiplied in.
    let kp = k * (left + right);
    let akd = a * k * (left - right);
    let cu = c * u;
    let b = pos.select((kp - akd + (cu - f)) * both, (kp + akd + (cu + f)) * both);
    let b_fits = b.le(left) & b.ge(right);
    // Under zero-slack control every segment is taut, so every lane is usually settled
    // here; the one-segment pieces are for slack tendons.
    if (stuck | b_fits).all() {
        return stuck.select(u, b);
    }
    let s = pos.select(Lanes::splat(1.0), Lanes::splat(-1.0));
    let cu = cu - s * f;
    // Only the proximal segment taut (u' <= left, u' <= right): slope k (1 - s a) + c.
    let lo = (k * (1.0 - s * a) * left + cu) * pos.select(minus, plus);
    let lo_fits = lo.le(left) & lo.le(right);
    // Only the distal segment taut (u' >= left, u' >= right): slope k (1 + s a) + c.
    let ro = (k * (1.0 + s * a) * right + cu) * pos.select(plus, minus);
    let ro_fits = ro.ge(left) & ro.ge(right);
    // No consistent piece is unreachable for consistent inputs; then it stays put.
    let moved = ro_fits.select(ro, u);
    let moved = lo_fits.select(lo, moved);
    let moved = b_fits.select(b, moved);
    stuck.select(u, moved)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    /// Node update of lane 0 with drag `c_v / dt = c`.
    fn node(u: f64, left: f64, right: f64, c: f64, p: &TendonParams) -> f64 {
        let mut q = p.clone();
        q.cv = Lanes::splat(c * 1e-4);
        let co = Coeffs::new(1e-4, &q);
        let s = Lanes::splat;
        node_equilibrium(s(u), s(left), s(right), &co).to_array()[0]
    }

    fn params(a: f64, f: f64) -> TendonParams {
        TendonParams {
            k: Lanes::splat(1000.0),
            slack: Lanes::splat(0.0),
            a: Lanes::splat(a),
            f: Lanes::splat(f),
            cv: Lanes::splat(0.0),
        }
    }

    const K: f64 = 1000.0;

    #[test]
    fn frictionless_node_sits_midway() {
        let p = params(0.0, 0.0);
        assert!((node(0.0, 2e-3, 0.0, 0.0, &p) - 1e-3).abs() < 1e-15);
    }

    #[test]
    fn sliding_node_holds_the_friction_capacity() {
        let p = params(0.1, 0.2);
        // Left pulled by 1 mm: T_l = 1 N at u = 0 > cap = 0.1 + 0.2; slides.
        let u = node(0.0, 1e-3, 0.0, 0.0, &p);
        let tl = K * (1e-3 - u);
        let tr = K * u;
        assert!(((tl - tr) - (0.1 * (tl + tr) + 0.2)).abs() < 1e-12);
        // Then it sticks where it is.
        assert_eq!(node(u, 1e-3, 0.0, 0.0, &p), u);
        // Left moved back a little: still stuck.
        assert_eq!(node(u, 0.9e-3, 0.0, 0.0, &p), u);
    }

    #[test]
    fn slack_side_slides_until_friction_balances_one_tension() {
        let p = params(0.0, 0.3);
        // Distal segment slack (its end beyond the node), proximal pulled by 1 N: the node
        // slides until T_l = f.
        let u = node(0.0, 1e-3, 5e-3, 0.0, &p);
        assert!((K * (1e-3 - u) - 0.3).abs() < 1e-12);
        // The mirror case: pulled distally with the proximal segment slack.
        let u = node(0.0, -5e-3, -1e-3, 0.0, &p);
        assert!((K * (u + 1e-3) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn capstan_ratio_across_a_node() {
        // Pure capstan friction: sliding proximal, T_r / T_l = (1 - a) / (1 + a).
        let a = 0.05;
        let p = params(a, 0.0);
        let u = node(0.0, 2e-3, 0.0, 0.0, &p);
        let tl = K * (2e-3 - u);
        let tr = K * u;
        assert!((tr / tl - (1.0 - a) / (1.0 + a)).abs() < 1e-12);
    }

    #[test]
    fn viscous_drag_balances_the_excess_force() {
        let p = params(0.0, 0.2);
        let c = 0.5 / 1e-4;
        let u = node(0.0, 1e-3, 0.0, c, &p);
        // T_l - T_r - f = c_v (u - 0) / dt.
        let net = K * (1e-3 - u) - K * u;
        assert!((net - 0.2 - c * u).abs() < 1e-12);
        // Drag slows it: less motion than without.
        let u0 = node(0.0, 1e-3, 0.0, 0.0, &p);
        assert!(u > 0.0 && u < u0);
        // Between two slack segments a node feels nothing and stays.
        assert_eq!(node(0.0, -1e-3, 1e-3, c, &params(0.0, 0.1)), 0.0);
        // Pulled distally out of that gap: it stops where the distal tension equals
        // f + drag, inside the distal-only piece.
        let u = node(2e-3, 0.0, 1e-3, c, &params(0.0, 0.1));
        let tr = K * (u - 1e-3);
        assert!(u > 1e-3 && u < 2e-3);
        assert!((tr - 0.1 - c * (2e-3 - u)).abs() < 1e-12);
    }

    #[test]
    fn relaxation_converges_to_the_static_profile() {
        // Pulled 2 mm against a fixed distal end, frictionless: uniform stretch.
        let p = params(0.0, 0.0);
        let mut t = Tendons::new(4);
        for _ in 0..500 {
            t.relax(Lanes::splat(2e-3), Lanes::splat(0.0), 1e-4, &p);
        }
        let tensions = t.segment_tensions(2, 2e-3, 0.0, &p);
        for v in &tensions {
            assert!((v - K * 2e-3 / 5.0).abs() < 1e-9, "{tensions:?}");
        }
        assert!((t.proximal_tensions(Lanes::splat(2e-3), &p).to_array()[1] - 0.4).abs() < 1e-9);
        assert!((t.distal_tensions(Lanes::splat(0.0), &p).to_array()[3] - 0.4).abs() < 1e-9);
    }

    #[test]
    fn slack_tendon_carries_nothing() {
        let mut p = params(0.0, 0.0);
        p.slack = Lanes::splat(1e-3);
        let mut t = Tendons::new(3);
        for _ in 0..200 {
            t.relax(Lanes::splat(0.8e-3), Lanes::splat(0.0), 1e-4, &p);
        }
        assert!(
            t.segment_tensions(0, 0.8e-3, 0.0, &p)
                .iter()
                .all(|v| *v == 0.0)
        );
    }
}
