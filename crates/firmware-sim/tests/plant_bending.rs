//! The bending section's physics: closed-form cases of the Cosserat reference and of the
//! per-step model (uniform moment, cantilever under its own weight and a tip load, axial
//! compression), the capstan ratio of the lumen friction and its direction, continuity through
//! the straight pose, the layout's AP/RL symmetry, the per-step solve as the minimum of the
//! energy, the stiffness scale, the plant file's `[catheter]` keys, and that the plant shares no
//! code with the controller's model or geometry.
#![allow(
    missing_docs,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use firmware_sim::plant::catheter::{Bending, SEGMENTS, Section, cosserat};
use firmware_sim::plant::lanes::Lanes;
use firmware_sim::plant::{Plant, PlantConfig};

/// The default section with the extras off: no gravity, no lumen friction, no stiffening, a
/// practically rigid axis, and the nominal symmetric layout (1.2 mm at 0/90/180/270 degrees)
/// with equal stiffnesses.
fn plain() -> Section {
    let mut c = PlantConfig::default().catheter;
    c.gravity_m_per_s2 = [0.0; 3];
    c.lumen_friction_coefficient = [0.0; 4];
    c.stiffening_per_rad2 = 0.0;
    c.axial_stiffness_n = 1e12;
    c.kb_nm2 = [1.8e-4, 1.8e-4];
    c.offset_x_mm = [1.2, 0.0, -1.2, 0.0];
    c.offset_y_mm = [0.0, 1.2, 0.0, -1.2];
    Section::from_config(&c)
}

fn step_model(sec: &Section) -> Bending {
    Bending::new(sec.clone(), Lanes::splat(2.0e4), [6300.0; 4])
}

fn settle(sec: &Section, t: [f64; 4], lambda: [f64; 4]) -> Bending {
    let mut b = step_model(sec);
    b.settle_for_tensions(t, lambda).expect("settles");
    b
}

fn reference(sec: &Section, t: [f64; 4], lambda: [f64; 4]) -> cosserat::Solution {
    cosserat::solve(sec, t, lambda, cosserat::DEFAULT_STEPS).unwrap()
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// A uniform moment bends a rod into a circular arc: one tendon at +x with tension `T` puts
/// the moment `T x` about y on every cross-section, so `uy = T x / Kb_y` everywhere and the
/// tip sits at `[(1 - cos t) / k, 0, sin t / k]`, `t = k L`. With stiffening the curvature is
/// still uniform and solves `Kb u (1 + s L^2 u^2) = T x`.
#[test]
fn uniform_moment_gives_a_circular_arc() {
    for (stiffening, tension) in [(0.0, 1.5), (0.0, 6.0), (0.04, 6.0)] {
        let mut sec = plain();
        sec.stiffening = stiffening;
        let l = sec.length;
        let moment = tension * 1.2e-3;
        // Curvature of the law, by bisection (independent of the solvers' cubic).
        let (mut lo, mut hi) = (0.0, moment / sec.kb[1]);
        for _ in 0..200 {
            let k = 0.5 * (lo + hi);
            if sec.kb[1] * k * (1.0 + stiffening * l * l * k * k) > moment {
                hi = k;
            } else {
                lo = k;
            }
        }
        let k = 0.5 * (lo + hi);
        let t = k * l;
        let arc = [(1.0 - t.cos()) / k, 0.0, t.sin() / k];
        let sol = reference(&sec, [tension, 0.0, 0.0, 0.0], [0.0; 4]);
        for u in &sol.curvature {
            assert!(rel(u[1], k) < 1e-9 && u[0].abs() < 1e-9 * k && u[2].abs() < 1e-9 * k);
        }
        for (a, b) in sol.tip.position.iter().zip(arc.iter()) {
            assert!((a - b).abs() < 1e-9, "{:?} vs {arc:?}", sol.tip.position);
        }
        let b = settle(&sec, [tension, 0.0, 0.0, 0.0], [0.0; 4]);
        for u in b.segment_curvatures() {
            assert!(rel(u[1], k) < 1e-9 && u[0].abs() < 1e-9 * k);
        }
        for (a, c) in b.tip_pose().position.iter().zip(arc.iter()) {
            assert!(
                (a - c).abs() < 1e-9,
                "{:?} vs {arc:?}",
                b.tip_pose().position
            );
        }
        // The tendon's path shortens by x t (its arc is shorter by its offset times the angle).
        assert!(rel(sol.tendon_shortening[0], 1.2e-3 * t) < 1e-7);
        assert!(rel(b.tendon_ends().to_array()[0], 1.2e-3 * t) < 1e-9);
    }
}

/// A horizontal cantilever under its own weight `q` per length deflects at the tip by
/// `q L^4 / (8 EI)`, under a tip load `P` by `P L^3 / (3 EI)` (small deflection: here
/// `w / L ~ 1e-3`). The per-step model balances each of its 4 segments at the midpoint: its
/// tip deflection is the midpoint rule of `int kappa (L - s) ds`, `q h / (2 EI) sum x_j^3` and
/// `P h / EI sum x_j^2` at `x_j = (j + 1/2) h`, i.e. 0.96875 and 0.984375 of the exact values.
#[test]
fn cantilever_under_its_own_weight_and_a_tip_load() {
    let sec0 = plain();
    let (l, ei) = (sec0.length, sec0.kb[0]);
    let g = 9.81;
    for (q_n_per_m, p_n, ratio) in [(0.02, 0.0, 0.968_75), (0.0, 5e-4, 0.984_375)] {
        let mut sec = sec0.clone();
        sec.gravity = [0.0, -g, 0.0];
        sec.mass_per_length = q_n_per_m / g;
        sec.tip_mass = p_n / g;
        let exact = q_n_per_m * l.powi(4) / (8.0 * ei) + p_n * l.powi(3) / (3.0 * ei);
        assert!(exact / l > 1e-4 && exact / l < 5e-3);
        let sol = reference(&sec, [0.0; 4], [0.0; 4]);
        let w = -sol.tip.position[1];
        assert!(rel(w, exact) < 2e-3, "Cosserat {w} vs {exact}");
        assert!(sol.tip.position[0].abs() < 1e-12);
        let b = settle(&sec, [0.0; 4], [0.0; 4]);
        let w = -b.tip_pose().position[1];
        assert!(
            rel(w, ratio * exact) < 2e-3,
            "step model {w} vs {}",
            ratio * exact
        );
    }
}

/// Equal tensions on all four tendons do not bend the section; they compress it by
/// `F L / EA`, `F = 4 T`, and every tendon's path shortens by as much.
#[test]
fn axial_compression_is_f_l_over_ea() {
    let mut sec = plain();
    sec.ea = 800.0;
    let t = 2.5;
    let expect = 4.0 * t * sec.length / sec.ea;
    let sol = reference(&sec, [t; 4], [0.0; 4]);
    for w in sol.tendon_shortening {
        assert!(rel(w, expect) < 1e-9, "{w} vs {expect}");
    }
    assert!(rel(sec.length - sol.tip.position[2], expect) < 1e-9);
    let b = settle(&sec, [t; 4], [0.0; 4]);
    assert!(rel(b.compression(), expect) < 1e-12);
    for w in b.tendon_ends().to_array() {
        assert!(rel(w, expect) < 1e-12);
    }
    assert!(rel(sec.length - b.tip_pose().position[2], expect) < 1e-12);
    // Pulled by the sheath, the compression takes its share of the tendons' stretch:
    // T = k (z - c 4 T), so T = k z / (1 + 4 k c).
    let mut b = step_model(&sec);
    let (k, z) = (2.0e4, 1e-4);
    for _ in 0..50 {
        b.solve(Lanes::splat(z));
    }
    let expect_t = k * z / (1.0 + 4.0 * k * sec.length / sec.ea);
    for t in b.base_tensions() {
        assert!(rel(t, expect_t) < 1e-9, "{t} vs {expect_t}");
    }
}

/// Friction in the lumen along the section's bend: the tension falls from base to anchor as
/// `exp(-mu phi)` while the tendon is pulled and rises as `exp(+mu phi)` while it is released,
/// `phi` the angle the tendon's path turns through (for a planar bend, the tip angle).
#[test]
fn lumen_friction_follows_the_capstan_law() {
    let mut sec = plain();
    let mu = 0.1;
    sec.lumen_friction = [mu; 4];
    for lambda in [-1.0, 1.0] {
        let t = [6.0, 0.0, 0.3, 0.0];
        let sol = reference(&sec, t, [lambda; 4]);
        let phi = sol.tip.bending_angle;
        assert!(phi > 1.0);
        let ratio = sol.anchor_tensions[0] / t[0];
        assert!(rel(ratio, (lambda * mu * phi).exp()) < 1e-6, "{ratio}");
        assert!(if lambda < 0.0 {
            ratio < 0.95
        } else {
            ratio > 1.05
        });
        let b = settle(&sec, t, [lambda; 4]);
        let phi = b.tip_pose().bending_angle;
        let ratio = b.anchor_tensions()[0] / b.base_tensions()[0];
        assert!(rel(ratio, (lambda * mu * phi).exp()) < 1e-9, "{ratio}");
        // Less tension toward the tip bends the tip less while pulling.
        let u = b.segment_curvatures();
        assert!(if lambda < 0.0 {
            u[3][1] < u[0][1]
        } else {
            u[3][1] > u[0][1]
        });
    }
}

/// The friction direction follows each tendon's slide in its lumen: pulling tendon 0 (its
/// path shortens, it slides toward the motor) turns its friction to -1 and its antagonist's
/// to +1; a reversal turns both, within a slide of the band `mu phi T L / EA_t`.
#[test]
fn lumen_friction_direction_follows_the_slide() {
    let mut sec = plain();
    sec.lumen_friction = [0.1; 4];
    let mut b = step_model(&sec);
    let pre = 5e-5;
    for k in 0..=400 {
        let d = 2e-4 * f64::from(k) / 400.0;
        b.solve(Lanes::new([pre + d, pre, pre - d, pre]));
    }
    let l = b.friction_directions();
    assert!(l[0] == -1.0 && l[2] == 1.0, "{l:?}");
    let bent = b.mean_curvature()[1];
    // Back a little: both turn, the bend drops by more than the elastic change alone would
    // give (the anchor tension rises from exp(-mu phi) to exp(+mu phi) of the base's).
    for k in 1..=40 {
        let d = 2e-4 - 2e-5 * f64::from(k) / 40.0;
        b.solve(Lanes::new([pre + d, pre, pre - d, pre]));
    }
    let l = b.friction_directions();
    assert!(l[0] == 1.0 && l[2] == -1.0, "{l:?}");
    assert!(b.mean_curvature()[1] < bent);
}

/// Continuity through the straight pose: tip pose and sensor angles are Lipschitz in the
/// tension difference across zero, in both planes, for both models.
#[test]
fn continuous_through_the_straight_pose() {
    let sec = plain();
    for eps in [1e-3, 1e-6, 1e-9] {
        for (a, b) in [(0, 2), (1, 3)] {
            let mut tp = [0.5; 4];
            let mut tm = [0.5; 4];
            tp[a] += eps;
            tm[b] += eps;
            let bp = settle(&sec, tp, [0.0; 4]).tip_pose();
            let bm = settle(&sec, tm, [0.0; 4]).tip_pose();
            let cp = reference(&sec, tp, [0.0; 4]).tip;
            let cm = reference(&sec, tm, [0.0; 4]).tip;
            // d(tip)/dT ~ x L^2 / (2 Kb) = 0.013 m/N, d(angle)/dT ~ x L / Kb = 0.41 rad/N.
            for (p, m) in [(bp, bm), (cp, cm)] {
                let dist = p
                    .position
                    .iter()
                    .zip(m.position.iter())
                    .map(|(x, y)| (x - y).powi(2))
                    .sum::<f64>()
                    .sqrt();
                assert!(dist < 0.03 * eps + 1e-15, "{dist} at {eps}");
                let (ap, am) = (p.angles(), m.angles());
                let da = (ap[0] - am[0]).abs() + (ap[1] - am[1]).abs();
                assert!(da < 1.0 * eps + 1e-12 && da > 0.5 * eps, "{da} at {eps}");
            }
        }
    }
    // The straight pose itself.
    let s = settle(&sec, [0.5; 4], [0.0; 4]).tip_pose();
    assert_eq!(s.angles(), [0.0, 0.0]);
    assert!(s.position[0].abs() < 1e-15 && s.position[1].abs() < 1e-15);
}

/// AP and RL by symmetry of the layout: pulling tendon 1 (+y) bends the tip toward +y exactly
/// as pulling tendon 0 (+x) bends it toward +x (a quarter turn about z maps one onto the
/// other); tendon 2 mirrors tendon 0. Both models, with stiffening and lumen friction.
#[test]
fn ap_and_rl_are_symmetric() {
    let mut sec = plain();
    sec.stiffening = 0.04;
    sec.lumen_friction = [0.08; 4];
    let t = 4.0;
    let quarter = |p: [f64; 3]| [p[1], -p[0], p[2]];
    let mirror = |p: [f64; 3]| [-p[0], p[1], p[2]];
    // Pulled tendons slide toward the motor (friction direction -1), the others toward the tip.
    let dirs = |ts: [f64; 4]| ts.map(|v| if v > 1.0 { -1.0 } else { 1.0 });
    let models: [&dyn Fn([f64; 4]) -> [f64; 3]; 2] = [
        &|ts| settle(&sec, ts, dirs(ts)).tip_pose().position,
        &|ts| reference(&sec, ts, dirs(ts)).tip.position,
    ];
    for model in models {
        let p0 = model([t, 0.5, 0.5, 0.5]);
        let p1 = model([0.5, t, 0.5, 0.5]);
        let p2 = model([0.5, 0.5, t, 0.5]);
        assert!(
            p0[0] > 0.02 && p1[1] > 0.02 && p2[0] < -0.02,
            "{p0:?} {p1:?} {p2:?}"
        );
        for (a, b) in quarter(p1).iter().zip(p0.iter()) {
            assert!((a - b).abs() < 1e-12, "{p1:?} vs {p0:?}");
        }
        for (a, b) in mirror(p2).iter().zip(p0.iter()) {
            assert!((a - b).abs() < 1e-12, "{p2:?} vs {p0:?}");
        }
    }
}

/// Without friction and gravity the loads are conservative, and the per-step solve under the
/// sheath's tendons is the minimum of the total energy
/// `sum_j h W(u_j) + sum_i k_i max(z_i - L d_i . mean(u) - c S, 0)^2 / 2 + EA delta^2 / (2 L)`,
/// the compression `delta` minimised out: perturbing any segment's curvature raises it.
#[test]
fn per_step_solve_minimises_the_energy() {
    let mut sec = plain();
    sec.stiffening = 0.04;
    sec.ea = 3000.0;
    sec.kb = [1.8e-4, 1.6e-4];
    let k = [2.0e4, 2.2e4, 1.9e4, 2.1e4];
    let z = [3.1e-4, 1.2e-4, -0.4e-4, 0.6e-4];
    let mut b = Bending::new(sec.clone(), Lanes::new(k), [6300.0; 4]);
    for _ in 0..100 {
        b.solve(Lanes::new(z));
    }
    let h = sec.length / SEGMENTS as f64;
    let arms = sec.arms();
    let kbar = 0.5 * (sec.kb[0] + sec.kb[1]);
    let energy = |u: &[[f64; 2]; SEGMENTS]| {
        let rod: f64 = u
            .iter()
            .map(|u| {
                let q = sec.kb[0] * u[0] * u[0] + sec.kb[1] * u[1] * u[1];
                h * (0.5 * q + sec.stiffening * sec.length.powi(2) * q * q / (4.0 * kbar))
            })
            .sum();
        let mean = [
            u.iter().map(|u| u[0]).sum::<f64>() / SEGMENTS as f64,
            u.iter().map(|u| u[1]).sum::<f64>() / SEGMENTS as f64,
        ];
        let tendons = |delta: f64| -> f64 {
            (0..4)
                .map(|i| {
                    let e =
                        z[i] - sec.length * (arms[i][0] * mean[0] + arms[i][1] * mean[1]) - delta;
                    0.5 * k[i] * e.max(0.0).powi(2)
                })
                .sum::<f64>()
                + 0.5 * sec.ea / sec.length * delta * delta
        };
        // Minimise over delta by golden-section search.
        let (mut lo, mut hi) = (0.0, 1e-3);
        for _ in 0..200 {
            let (a, c) = (lo + 0.382 * (hi - lo), lo + 0.618 * (hi - lo));
            if tendons(a) < tendons(c) {
                hi = c;
            } else {
                lo = a;
            }
        }
        rod + tendons(0.5 * (lo + hi))
    };
    let u0 = b.segment_curvatures();
    let e0 = energy(&u0);
    assert!(b.base_tensions().iter().filter(|t| **t > 0.0).count() >= 2);
    for j in 0..SEGMENTS {
        for c in 0..2 {
            for d in [-0.05, 0.05] {
                let mut u = u0;
                u[j][c] += d;
                let e = energy(&u);
                assert!(e > e0, "segment {j} component {c} by {d}: {e} <= {e0}");
                // Stationary: the first-order change is below the second-order one.
                let mut v = u0;
                v[j][c] -= d;
                let slope = (e - energy(&v)) / (2.0 * d);
                assert!(
                    slope.abs() < 1e-3 * (e - e0) / (d * d) * d.abs(),
                    "slope {slope}"
                );
            }
        }
    }
}

/// The stiffness scale multiplies the bending stiffness: half as stiff, twice the curvature
/// for the same tensions (linear law); a scale that is not finite and > 0 changes nothing.
#[test]
fn stiffness_scale_multiplies_the_bending_stiffness() {
    let sec = plain();
    let t = [2.0, 0.5, 0.5, 0.5];
    let u1 = settle(&sec, t, [0.0; 4]).mean_curvature()[1];
    let mut b = step_model(&sec);
    b.set_stiffness_scale(0.5);
    for bad in [f64::NAN, 0.0, -1.0, f64::INFINITY] {
        b.set_stiffness_scale(bad);
    }
    b.settle_for_tensions(t, [0.0; 4]).unwrap();
    assert!(rel(b.mean_curvature()[1], 2.0 * u1) < 1e-12);
    assert_eq!(b.section().kb, [0.9e-4, 0.9e-4]);
}

/// The default plant at rest with its tendons slack droops under gravity toward -y (the
/// base's +y is up), by the cantilever's tip angle `q L^3 / (6 EI) + P L^2 / (2 EI)` of a
/// section this soft, within the segments' midpoint rule and the large-deflection change. The
/// shaft is straight and its sheaths frictionless, so that the tendons slide freely as the
/// plant settles (the default routing stretches the outer tendons past their slack, and the
/// sheaths' friction holds tendon 1 stretched by the droop at 0.14 N).
#[test]
fn default_plant_droops_under_gravity() {
    let mut cfg = firmware_sim::plant::PlantConfig::default();
    cfg.shaft.routing = vec![firmware_sim::plant::routing::Routing {
        at_s: 0.0,
        ramp_s: 0.0,
        pieces: vec![],
    }];
    cfg.sheath.friction_coefficient = [0.0; 4];
    cfg.sheath.coulomb_n = [0.0; 4];
    let plant = Plant::new(cfg).unwrap();
    assert!(
        plant.distal_tensions().iter().all(|t| *t < 1e-6),
        "{:?}",
        plant.distal_tensions()
    );
    let c = &plant.config().catheter;
    let (l, ei) = (c.length_mm * 1e-3, c.kb_nm2[0]);
    let q = c.mass_per_length_g_per_m * 1e-3 * 9.81;
    let p = c.tip_mass_g * 1e-3 * 9.81;
    let slope = q * l.powi(3) / (6.0 * ei) + p * l * l / (2.0 * ei);
    let pose = plant.tip_pose();
    assert!(
        pose.position[1] < 0.0 && pose.position[0].abs() < 1e-9,
        "{:?}",
        pose.position
    );
    let a = plant.bending_angles();
    assert!(rel(a[0], slope) < 0.05, "{a:?} vs {slope}");
    assert!(a[1].abs() < 1e-9, "{a:?}");
}

#[test]
fn catheter_keys_are_checked() {
    let err = |text: &str| {
        PlantConfig::from_toml_str(text, "p.toml")
            .map(|_| ())
            .unwrap_err()
            .to_string()
    };
    for (text, key) in [
        (
            "[catheter]\nlumen_friction_coefficient = [0.1, 1.5, 0.1, 0.1]\n",
            "catheter.lumen_friction_coefficient[1] must be <= 1",
        ),
        (
            "[catheter]\nlumen_friction_coefficient = [0.1, 0.1, -0.1, 0.1]\n",
            "catheter.lumen_friction_coefficient[2] must be >= 0",
        ),
        (
            "[catheter]\naxial_stiffness_n = 0.0\n",
            "catheter.axial_stiffness_n must be > 0",
        ),
        (
            "[catheter]\ntorsional_stiffness_nm2 = nan\n",
            "catheter.torsional_stiffness_nm2 must be finite",
        ),
        (
            "[catheter]\nmass_per_length_g_per_m = -1.0\n",
            "catheter.mass_per_length_g_per_m must be >= 0",
        ),
        (
            "[catheter]\ntip_mass_g = inf\n",
            "catheter.tip_mass_g must be finite",
        ),
        (
            "[catheter]\ngravity_m_per_s2 = [0.0, inf, 0.0]\n",
            "catheter.gravity_m_per_s2[1] must be finite",
        ),
        (
            "[catheter]\ngravity_m_per_s2 = [0.0, -200.0, 0.0]\n",
            "catheter.gravity_m_per_s2 must be at most",
        ),
    ] {
        let e = err(text);
        assert!(e.starts_with("p.toml: ") && e.contains(key), "{e}");
    }
    // Gravity off and a frictionless lumen are valid.
    PlantConfig::from_toml_str(
        "[catheter]\ngravity_m_per_s2 = [0.0, 0.0, 0.0]\nlumen_friction_coefficient = [0.0, 0.0, 0.0, 0.0]\n",
        "p.toml",
    )
    .unwrap();
}

/// The plant shares no code with the controller's model or geometry: no source file under
/// `src/plant/` names `zeroslack_core::model` or `zeroslack_core::geometry`, in a path or in a
/// grouped `use zeroslack_core::{...}`.
#[test]
fn plant_does_not_use_the_controllers_model_or_geometry() {
    fn files(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                files(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/plant");
    let mut all = Vec::new();
    files(&root, &mut all);
    assert!(all.len() >= 8, "{all:?}");
    for f in all {
        let text = std::fs::read_to_string(&f).unwrap();
        // Every mention of the core crate up to the end of its path or use statement.
        for (at, _) in text.match_indices("zeroslack_core") {
            let rest = &text[at..];
            let end = rest.find(';').unwrap_or(rest.len()).min(400);
            let path: String = rest[..end].chars().filter(|c| !c.is_whitespace()).collect();
            let path = path.split(['(', '>']).next().unwrap_or("");
            for banned in ["model", "geometry"] {
                assert!(
                    !path.split([':', '{', ',', '}']).any(|seg| seg == banned),
                    "{}: `{path}` reaches zeroslack_core::{banned}",
                    f.display()
                );
            }
        }
    }
}
