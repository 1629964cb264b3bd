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
//! Each node is massless and held by Coulomb friction against the sheath. Where the sheath
//! turns through `phi = wrap / n`, the capstan law `dT/ds = -mu T dphi/ds` gives a node a
//! friction capacity proportional to the local tension; with a tension-independent part `f`
//! (seals, the sheath's own preload) a node sticks while
//!
//! ```text
//! |T_left - T_right| <= a (T_left + T_right) + f,   a = mu phi / 2,  f = coulomb / n
//! ```
//!
//! and slides otherwise, to the position where the inequality holds with equality. This is
//! the discretised capstan-friction model of tendon-sheath transmission (Kaneko et al. 1991;
//! Do et al. 2015): friction grows with tension, the distal end lags the proximal one on
//! pulling and leads it on release, and the lost motion on a reversal makes a backlash-like
//! hysteresis loop that widens with load. It is quasi-static and rate-independent: each
//! substep makes one Gauss-Seidel sweep over the nodes, moving each to its exact local
//! equilibrium (a closed form, since tensions are piecewise linear in the node's position).

/// Fixed values of one tendon in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct TendonParams {
    /// Segment stiffness `k = (n + 1) EA / L` (N/m).
    pub k: f64,
    /// Slack at contact (m of tendon).
    pub slack: f64,
    /// Capstan factor per node `a = mu phi / 2`.
    pub a: f64,
    /// Tension-independent friction per node (N).
    pub f: f64,
}

/// The state of one tendon: its node displacements (m).
#[derive(Debug, Clone, PartialEq)]
pub struct Tendon {
    nodes: Vec<f64>,
}

impl Tendon {
    /// An unloaded tendon with `n` friction nodes (`n >= 1`).
    pub fn new(n: usize) -> Self {
        Self {
            nodes: vec![0.0; n.max(1)],
        }
    }

    /// Node displacements (m), proximal first.
    pub fn nodes(&self) -> &[f64] {
        &self.nodes
    }

    /// Tension (N) of the proximal segment for a proximal-end displacement `u0` (m): what the
    /// spool (and through it the motor) feels.
    pub fn proximal_tension(&self, u0: f64, p: &TendonParams) -> f64 {
        let first = self.nodes.first().copied().unwrap_or(0.0);
        p.k * (u0 - first - p.slack).max(0.0)
    }

    /// Displacement (m) of the last friction node, where the distal segment starts.
    pub fn last_node(&self) -> f64 {
        self.nodes.last().copied().unwrap_or(0.0)
    }

    /// Tension (N) of the distal segment for a distal-end displacement `w` (m): what pulls on
    /// the bending section.
    pub fn distal_tension(&self, w: f64, p: &TendonParams) -> f64 {
        p.k * (self.last_node() - w).max(0.0)
    }

    /// Tensions (N) of every segment, proximal first, for end displacements `u0` and `w`.
    pub fn segment_tensions(&self, u0: f64, w: f64, p: &TendonParams) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.nodes.len() + 1);
        let mut left = u0 - p.slack;
        for u in &self.nodes {
            out.push(p.k * (left - u).max(0.0));
            left = *u;
        }
        out.push(p.k * (left - w).max(0.0));
        out
    }

    /// One Gauss-Seidel sweep, proximal to distal: each node moves to its local stick-slip
    /// equilibrium given its neighbours, the ends at `u0` (proximal) and `w` (distal) (m).
    pub fn relax(&mut self, u0: f64, w: f64, p: &TendonParams) {
        let n = self.nodes.len();
        // A = left neighbour + prestretch of the segment between (slack on the first).
        let mut left = u0 - p.slack;
        for j in 0..n {
            let right = if j + 1 < n {
                self.nodes.get(j + 1).copied().unwrap_or(w)
            } else {
                w
            };
            if let Some(u) = self.nodes.get_mut(j) {
                *u = node_equilibrium(*u, left, right, p);
                left = *u;
            }
        }
    }
}

/// New position of a node at `u` between segments ending at `left` (proximal, prestretch
/// included) and `right` (distal), both of stiffness `k`: unchanged while friction holds it,
/// else the point where the tension difference equals the friction capacity.
///
/// With `T_l = k max(left - u, 0)`, `T_r = k max(u - right, 0)`, `net = T_l - T_r` falls with
/// `u` and the slide conditions `(1 - a) T_l - (1 + a) T_r = f` (sliding proximally) and
/// `(1 - a) T_r - (1 + a) T_l = f` (distally) each have one root, found per linear piece.
fn node_equilibrium(u: f64, left: f64, right: f64, p: &TendonParams) -> f64 {
    let k = p.k;
    let a = p.a;
    let f = p.f;
    let tl = k * (left - u).max(0.0);
    let tr = k * (u - right).max(0.0);
    let net = tl - tr;
    let cap = a * (tl + tr) + f;
    if net > cap {
        // Slides toward the motor; the root lies above u.
        let c1 = left - f / ((1.0 - a) * k);
        if c1 <= right {
            c1
        } else {
            0.5 * ((1.0 - a) * left + (1.0 + a) * right) - f / (2.0 * k)
        }
    } else if -net > cap {
        // Slides toward the tip; the root lies below u.
        let c1 = right + f / ((1.0 - a) * k);
        if c1 >= left {
            c1
        } else {
            0.5 * ((1.0 + a) * left + (1.0 - a) * right) + f / (2.0 * k)
        }
    } else {
        u
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    fn params(a: f64, f: f64) -> TendonParams {
        TendonParams {
            k: 1000.0,
            slack: 0.0,
            a,
            f,
        }
    }

    #[test]
    fn frictionless_node_sits_midway() {
        let p = params(0.0, 0.0);
        assert!((node_equilibrium(0.0, 2e-3, 0.0, &p) - 1e-3).abs() < 1e-15);
    }

    #[test]
    fn sticking_node_holds_the_friction_capacity() {
        let p = params(0.1, 0.2);
        // Left pulled by 1 mm: T_l = 1 N at u = 0 > cap = 0.1 + 0.2; slides.
        let u = node_equilibrium(0.0, 1e-3, 0.0, &p);
        let tl = p.k * (1e-3 - u);
        let tr = p.k * u;
        assert!(((tl - tr) - (0.1 * (tl + tr) + 0.2)).abs() < 1e-12);
        // Then it sticks where it is.
        assert_eq!(node_equilibrium(u, 1e-3, 0.0, &p), u);
        // Left moved back a little: still stuck.
        assert_eq!(node_equilibrium(u, 0.9e-3, 0.0, &p), u);
    }

    #[test]
    fn slack_side_slides_until_friction_balances_one_tension() {
        let p = params(0.0, 0.3);
        // Right end far away (slack), left pulled: node slides until T_l = f.
        let u = node_equilibrium(0.0, 1e-3, -5e-3, &p);
        assert!((p.k * (1e-3 - u) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn capstan_ratio_across_a_node() {
        // Pure capstan friction: sliding proximal, T_r / T_l = (1 - a) / (1 + a).
        let a = 0.05;
        let p = params(a, 0.0);
        let u = node_equilibrium(0.0, 2e-3, 0.0, &p);
        let tl = p.k * (2e-3 - u);
        let tr = p.k * u;
        assert!((tr / tl - (1.0 - a) / (1.0 + a)).abs() < 1e-12);
    }
}
