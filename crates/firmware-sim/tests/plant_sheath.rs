//! The tendon-sheath solver against the closed-form quasi-static solution for a sheath of
//! uniform curvature (Kaneko et al. 1991), and the shaft's path-length effect for a uniform
//! arc.
//!
//! # The closed form
//!
//! A tendon of axial stiffness `EA` runs from the spool through a free length `L_f`, a sheath
//! of length `L` and uniform curvature `kappa` (wrap `Phi = kappa L`, friction coefficient
//! `mu`, no other friction), and a distal length `L_d` to a linear load of stiffness `k_L`
//! (the bending section: tension `T_out = k_L w` at distal displacement `w`). Quasi-statically
//! the tendon's tension obeys, where it slides, the capstan law `dT/ds = -s mu kappa T`
//! (`s = +1` while it slides toward the motor), and stays frozen where it sticks.
//!
//! - **Pull from a uniform tension `T_0`.** With the proximal tension at `T_in`, a slip zone
//!   reaches from the spool to `s* = ln(T_in / T_0) / (mu kappa)`; there
//!   `T(s) = T_in exp(-mu kappa s)`, beyond it `T_0`. The load does not move until `s* = L`,
//!   i.e. `T_in = T_0 e^{mu Phi}`; the input travel until then, the equivalent backlash, is
//!   the integral of the added strain:
//!
//!   ```text
//!   B = T_0 [ (e^{mu Phi} - 1) (L_f + L / (mu Phi)) - L ] / EA.
//!   ```
//!
//! - **Full slip.** Then `T_out = T_in e^{-mu Phi}` and the whole strain profile is fixed by
//!   `T_in`, so the input `u = w + (T_in L_f + int T ds + T_out L_d) / EA` is proportional to
//!   the output: `u = S w` with the apparent compliance ratio (the inverse of Kaneko's
//!   apparent stiffness, per unit load stiffness)
//!
//!   ```text
//!   S_pull = 1 + k_L [ e^{mu Phi} L_f + L (e^{mu Phi} - 1) / (mu Phi) + L_d ] / EA,
//!   S_rel  = 1 + k_L [ e^{-mu Phi} L_f + L (1 - e^{-mu Phi}) / (mu Phi) + L_d ] / EA
//!   ```
//!
//!   (pull, and release with `s = -1`).
//! - **Reversal at a peak `T_p`.** Releasing, a new slip zone moves in from the spool with
//!   `T = T_in exp(+mu kappa s)`, meeting the frozen pull profile at
//!   `s_r = ln(T_p / T_in) / (2 mu kappa)`: the stick zone moves in from the proximal end. The
//!   load stays until `s_r = L` (`T_in = T_p e^{-2 mu Phi}`), after an input travel
//!
//!   ```text
//!   B_r = T_p [ (1 - e^{-2 mu Phi}) L_f + L (1 - e^{-mu Phi})^2 / (mu Phi) ] / EA.
//!   ```
//!
//! - **The loop.** On the two full-slip branches `w = u / S_pull` and `w = u / S_rel`: at an
//!   input `u` the loop is `u (1 / S_rel - 1 / S_pull)` wide, proportional to the tension
//!   level (the pretension) and growing with `mu Phi` (the product alone for uniform
//!   curvature).
//!
//! Each test drives the solver's chain (`n` elements) quasi-statically, the load solved with it
//! to convergence at every input step, and compares.
#![allow(
    missing_docs,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic,
    clippy::needless_range_loop
)]

use firmware_sim::plant::lanes::Lanes;
use firmware_sim::plant::routing::{Piece, Routing, arms_from_offsets_mm};
use firmware_sim::plant::tendon::{TendonParams, Tendons};

const EA: f64 = 6300.0;
const LF: f64 = 0.10;
const L: f64 = 0.80;
const LD: f64 = 0.07;
const KL: f64 = 2000.0;
const H: f64 = 2e-4;

struct Chain {
    t: Tendons,
    p: TendonParams,
    /// Distal displacement (m), the same in every lane.
    w: Lanes,
    n: usize,
    mu_phi: f64,
}

impl Chain {
    /// A chain of `n` elements with `mu Phi = mu_phi`, pulled frictionless to a uniform
    /// tension `t0` (N), then given its friction.
    fn new(n: usize, mu_phi: f64, t0: f64) -> Self {
        let le = L / n as f64;
        let seg = |j: usize| {
            if j == 0 {
                LF + 0.5 * le
            } else if j == n {
                0.5 * le + LD
            } else {
                le
            }
        };
        let p = TendonParams {
            k: (0..=n).map(|j| Lanes::splat(EA / seg(j))).collect(),
            slack: Lanes::splat(0.0),
            f: Lanes::splat(0.0),
            cv: Lanes::splat(0.0),
            sheath_len: vec![le; n + 1],
            shaft_compliance: 0.0,
        };
        let mut c = Self {
            t: Tendons::new(n, Lanes::splat(0.0)),
            p,
            w: Lanes::splat(0.0),
            n,
            mu_phi,
        };
        c.t.set_friction(Lanes::splat(0.0), &vec![0.0; n]);
        let u = t0 * ((LF + L + LD) / EA + 1.0 / KL);
        c.settle(u);
        c.t.set_friction(Lanes::splat(1.0), &vec![mu_phi / n as f64; n]);
        c
    }

    /// Solves chain and load at input `u` (m) until the load no longer moves.
    fn settle(&mut self, u: f64) {
        let kn = self.p.distal_k();
        for _ in 0..2000 {
            self.t.solve(Lanes::splat(u), self.w, H, &self.p);
            let z = self.t.last_nodes();
            let w = kn * z / (kn + KL);
            let moved = (w - self.w).abs().to_array()[0];
            self.w = w;
            if moved < 1e-16 {
                return;
            }
        }
        panic!("load did not settle");
    }

    fn out(&self) -> f64 {
        self.w.to_array()[0]
    }

    fn tensions(&self, u: f64) -> Vec<f64> {
        self.t.segment_tensions(0, u, self.out(), &self.p)
    }

    /// Sheath coordinate (m) of segment `j`'s middle, `1 <= j < n`.
    fn s(&self, j: usize) -> f64 {
        j as f64 * L / self.n as f64
    }

    fn kappa_mu(&self) -> f64 {
        self.mu_phi / L
    }
}

fn s_pull(m: f64) -> f64 {
    1.0 + KL * (m.exp() * LF + L * (m.exp() - 1.0) / m + LD) / EA
}

fn s_rel(m: f64) -> f64 {
    1.0 + KL * ((-m).exp() * LF + L * (1.0 - (-m).exp()) / m + LD) / EA
}

fn close(what: &str, got: f64, want: f64, tol: f64) {
    let rel = (got - want).abs() / want.abs();
    println!(
        "{what}: {got:.6e} vs closed form {want:.6e} ({:.2} %)",
        100.0 * rel
    );
    assert!(rel < tol, "{what}: {got} vs {want} ({:.2} %)", 100.0 * rel);
}

/// Pull, reverse and release a uniform-curvature sheath; every stage against the closed form
/// within 2 %.
#[test]
fn uniform_curvature_matches_the_closed_form() {
    let (n, m, t0) = (64, 0.6, 1.0);
    let mut c = Chain::new(n, m, t0);
    let mk = c.kappa_mu();
    let u_start = t0 * ((LF + L + LD) / EA + 1.0 / KL);
    let w0 = c.out();
    let du = 2e-8;
    let mut u = u_start;

    // Pull: the slip zone grows from the spool; the load waits for the backlash.
    let backlash_cf = t0 * ((m.exp() - 1.0) * (LF + L / m) - L) / EA;
    let mut backlash = None;
    let mut checked_half = false;
    while backlash.is_none() {
        u += du;
        c.settle(u);
        let tension = c.tensions(u);
        let t_in = tension[0];
        let front = (t_in / t0).ln() / mk;
        if !checked_half && front > 0.5 * L {
            checked_half = true;
            for j in 1..n {
                let want = (t_in * (-mk * c.s(j)).exp()).max(t0);
                close(
                    &format!("pull profile, segment {j}"),
                    tension[j],
                    want,
                    0.02,
                );
            }
        }
        if c.out() - w0 > 1e-12 {
            backlash = Some(u - u_start);
        }
        assert!(u - u_start < 3.0 * backlash_cf, "the load never moved");
    }
    assert!(checked_half);
    close(
        "equivalent backlash B",
        backlash.unwrap(),
        backlash_cf,
        0.02,
    );

    // Full slip: input proportional to output with S_pull, the capstan profile.
    let (u1, w1) = (u + 20e-6, {
        c.settle(u + 20e-6);
        c.out()
    });
    let (u2, w2) = (u + 60e-6, {
        c.settle(u + 60e-6);
        c.out()
    });
    u = u2;
    close("pull slope du/dw", (u2 - u1) / (w2 - w1), s_pull(m), 0.02);
    close("pull branch u / w", u2 / w2, s_pull(m), 0.02);
    let tension = c.tensions(u);
    for j in 1..n {
        let want = tension[0] * (-mk * c.s(j)).exp();
        close(
            &format!("full-slip profile, segment {j}"),
            tension[j],
            want,
            0.02,
        );
    }

    // Reverse: the stick zone moves in from the proximal end.
    let t_peak = tension[0];
    let w_peak = c.out();
    let u_peak = u;
    let back_cf =
        t_peak * ((1.0 - (-2.0 * m).exp()) * LF + L * (1.0 - (-m).exp()).powi(2) / m) / EA;
    let mut back = None;
    let mut checked_half = false;
    while back.is_none() {
        u -= du;
        c.settle(u);
        let tension = c.tensions(u);
        let t_in = tension[0];
        let front = (t_peak / t_in).ln() / (2.0 * mk);
        if !checked_half && front > 0.5 * L {
            checked_half = true;
            for j in 1..n {
                let s = c.s(j);
                let want = if s < front {
                    t_in * (mk * s).exp()
                } else {
                    t_peak * (-mk * s).exp()
                };
                close(
                    &format!("release profile, segment {j}"),
                    tension[j],
                    want,
                    0.02,
                );
            }
        }
        if w_peak - c.out() > 1e-12 {
            back = Some(u_peak - u);
        }
        assert!(u_peak - u < 3.0 * back_cf, "the load never came back");
    }
    assert!(checked_half);
    close("return backlash B_r", back.unwrap(), back_cf, 0.02);
    let (u3, w3) = (u - 20e-6, {
        c.settle(u - 20e-6);
        c.out()
    });
    let (u4, w4) = (u - 60e-6, {
        c.settle(u - 60e-6);
        c.out()
    });
    close("release slope du/dw", (u3 - u4) / (w3 - w4), s_rel(m), 0.02);
    close("release branch u / w", u4 / w4, s_rel(m), 0.02);
}

/// Loop width at the middle of a cycle between `lo` and `hi` tension levels (N): the output
/// gap between the falling and the rising branch at the mid input.
fn loop_width(n: usize, m: f64, level: f64) -> (f64, f64) {
    let mut c = Chain::new(n, m, 0.2 * level);
    let scale = (LF + L + LD) / EA + 1.0 / KL;
    let (lo, hi) = (0.2 * level * scale, 2.5 * level * scale);
    let mid = 0.5 * (lo + hi);
    let steps = 400;
    let mut rise = f64::NAN;
    let mut fall = f64::NAN;
    for cycle in 0..2 {
        for k in 0..=steps {
            let u = lo + (hi - lo) * k as f64 / steps as f64;
            c.settle(u);
            if cycle == 1 && k == steps / 2 {
                rise = c.out();
            }
        }
        for k in 0..=steps {
            let u = hi - (hi - lo) * k as f64 / steps as f64;
            c.settle(u);
            if cycle == 1 && k == steps / 2 {
                fall = c.out();
            }
        }
    }
    (fall - rise, mid * (1.0 / s_rel(m) - 1.0 / s_pull(m)))
}

/// The loop grows with friction x wrap and with the tension level as the closed form says.
#[test]
fn loop_width_scales_with_friction_wrap_and_pretension() {
    let mut widths = Vec::new();
    for (m, level) in [(0.3, 1.0), (0.6, 1.0), (1.2, 1.0), (0.6, 0.5), (0.6, 2.0)] {
        let (got, want) = loop_width(32, m, level);
        close(
            &format!("loop width, mu Phi {m}, level {level} N"),
            got,
            want,
            0.02,
        );
        widths.push(got);
    }
    // Growing with mu Phi, proportional to the level.
    assert!(widths[0] < widths[1] && widths[1] < widths[2]);
    assert!((widths[3] / widths[1] - 0.5).abs() < 0.01);
    assert!((widths[4] / widths[1] - 2.0).abs() < 0.02);
}

/// Doubling the element count changes the loop and the profile by less than 2 %.
#[test]
fn the_chain_converges_with_the_element_count() {
    let mut prev: Option<(f64, Vec<f64>)> = None;
    for n in [16, 32, 64] {
        let (w, _) = loop_width(n, 0.8, 1.0);
        // Pulled from 0.5 N of pretension to about twice that: slip zone part way along.
        let scale = (LF + L + LD) / EA + 1.0 / KL;
        let mut c = Chain::new(n, 0.8, 0.5);
        let u = 1.0 * scale;
        for k in 1..=200 {
            c.settle(0.5 * scale + (u - 0.5 * scale) * k as f64 / 200.0);
        }
        let tension = c.tensions(u);
        // The profile at 8 points of the sheath (segment middles shared by every n).
        let profile: Vec<f64> = (1..8).map(|q| tension[q * n / 8]).collect();
        println!("n = {n}: loop width {w:.6e} m, profile {profile:?}");
        if let Some((pw, pp)) = &prev {
            assert!((w - pw).abs() / pw < 0.02, "loop {w} vs {pw}");
            for (a, b) in profile.iter().zip(pp) {
                assert!((a - b).abs() / b < 0.02, "profile {a} vs {b}");
            }
        }
        prev = Some((w, profile));
    }
}

/// The shaft's path-length effect for a uniform arc: a frictionless tendon at offset `r` held
/// at both ends, the shaft bent through `theta` toward it, loses `EA r theta / L_total` of
/// tension; the opposite tendon gains as much.
#[test]
fn a_uniform_arc_shortens_the_inner_tendon_by_r_theta() {
    let n = 16;
    let (r_mm, theta_deg) = (1.2, 30.0);
    let le = L / n as f64;
    let seg = |j: usize| {
        if j == 0 {
            LF + 0.5 * le
        } else if j == n {
            0.5 * le + LD
        } else {
            le
        }
    };
    let p = TendonParams {
        k: (0..=n).map(|j| Lanes::splat(EA / seg(j))).collect(),
        slack: Lanes::splat(0.0),
        f: Lanes::splat(0.0),
        cv: Lanes::splat(0.0),
        sheath_len: (0..=n)
            .map(|j| if j == 0 || j == n { 0.5 * le } else { le })
            .collect(),
        shaft_compliance: 0.0,
    };
    let arc = Routing {
        at_s: 0.0,
        ramp_s: 0.0,
        pieces: vec![Piece {
            length_mm: L * 1e3,
            bend_deg: theta_deg,
            toward_deg: 0.0,
        }],
    };
    let arms = arms_from_offsets_mm(&[r_mm, 0.0, -r_mm, 0.0], &[0.0, r_mm, 0.0, -r_mm]);
    let d = arc.discretise(L, n, arms);
    let mut t = Tendons::new(n, Lanes::splat(0.0));
    t.set_friction(Lanes::splat(0.0), &d.wrap);
    let (u, w) = (Lanes::splat(1e-3), Lanes::splat(0.0));
    t.solve(u, w, H, &p);
    let before = t.segment_tensions(0, 1e-3, 0.0, &p)[3];
    assert!((before - 1e-3 * EA / (LF + L + LD)).abs() < 1e-9);
    t.set_bend(&d.shortening, &p);
    t.solve(u, w, H, &p);
    let total = LF + L + LD;
    let drop = EA * r_mm * 1e-3 * theta_deg.to_radians() / total;
    for (i, sign) in [(0, -1.0), (2, 1.0), (1, 0.0)] {
        let after = t.segment_tensions(i, 1e-3, 0.0, &p);
        for v in &after {
            assert!(
                (v - (before + sign * drop)).abs() < 1e-9,
                "tendon {i}: {v} vs {}",
                before + sign * drop
            );
        }
    }
}

/// The shaft's axial compression: four tendons pulled by `x` at both ends fixed, the shaft of
/// stiffness `EA_s` shortened by their total tension over the sheath: `T = x / (C + 4 L / EA_s)`
/// with `C = L_total / EA`.
#[test]
fn the_shaft_shortens_under_the_tendons_load() {
    let n = 16;
    let ea_s = 4000.0;
    let le = L / n as f64;
    let seg = |j: usize| {
        if j == 0 {
            LF + 0.5 * le
        } else if j == n {
            0.5 * le + LD
        } else {
            le
        }
    };
    let p = TendonParams {
        k: (0..=n).map(|j| Lanes::splat(EA / seg(j))).collect(),
        slack: Lanes::splat(0.0),
        f: Lanes::splat(0.0),
        cv: Lanes::splat(0.0),
        sheath_len: (0..=n)
            .map(|j| if j == 0 || j == n { 0.5 * le } else { le })
            .collect(),
        shaft_compliance: 1.0 / ea_s,
    };
    let mut t = Tendons::new(n, Lanes::splat(0.0));
    t.set_friction(Lanes::splat(0.0), &vec![0.0; n]);
    let x = 0.5e-3;
    for _ in 0..200 {
        t.solve(Lanes::splat(x), Lanes::splat(0.0), H, &p);
    }
    let want = x / ((LF + L + LD) / EA + 4.0 * L / ea_s);
    for v in t.segment_tensions(1, x, 0.0, &p) {
        assert!((v - want).abs() / want < 1e-6, "{v} vs {want}");
    }
    assert_eq!(t.stats().unconverged, 0);
}
