//! Property tests of the model's equations against hand-derived forms:
//!
//! - eq (1): `D` has columns `[-dy_i, dx_i]`, and `K q = D tau` holds for the allocation;
//! - eq (2): `G = D^T L0 K^-1 D + Lt Kt^-1` entry by entry, symmetric positive definite;
//! - eq (3): `forward(G tau) = K^-1 D tau`, and `forward(inverse(q)) = q` to 1e-12 relative
//!   wherever `q` is feasible (inverse = allocate, then `y = G tau`);
//! - the symmetric four-tendon closed form: the slack-side tendon of each antagonistic pair at
//!   `tmin`, the other at `tmin + |m| / r`;
//! - the constant-curvature tip pose: equal to the integral of the tangent along the arc, and
//!   Lipschitz-continuous through zero curvature with the analytic constants;
//! - angles <-> curvature, the spool, and the control step's chain.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing,
    clippy::needless_range_loop
)]

use proptest::prelude::*;
use zeroslack_core::compensate::CompensatorConfig;
use zeroslack_core::geometry::{
    angles_from_curvature, angles_from_direction, curvature_from_angles, curvature_from_bend,
    tip_pose,
};
use zeroslack_core::{AllocError, Allocator, Bound, CatheterParams, ControlStep, Model};

/// A valid catheter with N tendons: random angles and radii (asymmetric), per-axis Kb, random
/// tendon lengths and stiffnesses and random bounds, all within physical ranges.
fn params<const N: usize>() -> impl Strategy<Value = CatheterParams<N>> {
    (
        proptest::array::uniform::<_, N>((0.0..core::f64::consts::TAU, 0.4e-3..2.0e-3)),
        proptest::array::uniform::<_, N>((0.8..1.5f64, 2e3..2e4f64)),
        (0.03..0.09f64, 5e-5..8e-4f64, 5e-5..8e-4f64),
        (0.0..3.0f64, 1.0..40.0f64),
    )
        .prop_map(|(polar, tendon, (l0, kbx, kby), (tmin, span))| {
            let mut p = CatheterParams::<N>::symmetric(1e-3);
            for (i, ((phi, r), (lt, kt))) in polar.iter().zip(tendon.iter()).enumerate() {
                p.dx[i] = r * phi.cos();
                p.dy[i] = r * phi.sin();
                p.lt[i] = *lt;
                p.kt[i] = *kt;
            }
            p.l0 = l0;
            p.kb = [kbx, kby];
            p.tmin = tmin;
            p.tmax = tmin + span;
            p
        })
        .prop_filter("rank 2, well conditioned", |p| {
            // Some pair of arms at least ~12 degrees apart: a layout with every tendon on one
            // line is valid but so ill-conditioned that 1e-12 says nothing about the code.
            let arms = p.moment_arms();
            let spread = arms
                .iter()
                .flat_map(|a| arms.iter().map(move |b| (a, b)))
                .map(|(a, b)| {
                    (a[0] * b[1] - a[1] * b[0]).abs() / (a[0].hypot(a[1]) * b[0].hypot(b[1]))
                })
                .fold(0.0, f64::max);
            p.validate().is_ok() && spread > 0.2
        })
}

/// A random tension vector inside the box: its moment is a feasible request.
fn feasible_q<const N: usize>(p: &CatheterParams<N>, u: &[f64; N]) -> [f64; 2] {
    let mut m = [0.0; 2];
    for (d, ui) in p.moment_arms().iter().zip(u.iter()) {
        let t = p.tmin + ui * (p.tmax - p.tmin);
        m[0] += d[0] * t;
        m[1] += d[1] * t;
    }
    [m[0] / p.kb[0], m[1] / p.kb[1]]
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |s, x| s.max(x.abs()))
}

/// Checks `forward(G allocate(q)) == q` and `K q = D tau` to 1e-12 relative. "Relative" is to
/// the curvature the tensions' individual moments would produce, `sum_i |d_i| tau_i / Kb`:
/// the magnitude of the terms whose sum is q, so the bound stays meaningful at q = 0.
fn round_trip<const N: usize>(p: &CatheterParams<N>, q: [f64; 2]) -> Result<(), TestCaseError> {
    let model = Model::new(*p).unwrap();
    let alloc = Allocator::new(p).unwrap().allocate(q).unwrap();
    let y = model.tendon_displacement(&alloc.tension).unwrap();
    let back = model.forward(&y).unwrap();
    let direct = model.curvature_from_tension(&alloc.tension).unwrap();
    let kb_min = p.kb[0].min(p.kb[1]);
    let scale = inf_norm(&q).max(
        p.moment_arms()
            .iter()
            .zip(alloc.tension.iter())
            .map(|(d, t)| d[0].hypot(d[1]) * t.abs())
            .sum::<f64>()
            / kb_min,
    );
    for k in 0..2 {
        prop_assert!(
            (back[k] - q[k]).abs() <= 1e-12 * scale,
            "forward(inverse(q))[{k}] = {} vs q = {}",
            back[k],
            q[k]
        );
        prop_assert!((direct[k] - q[k]).abs() <= 1e-12 * scale, "K q = D tau");
    }
    Ok(())
}

/// `cases` cases from a fixed seed, so CI is reproducible; `PROPTEST_CASES` and
/// `PROPTEST_RNG_SEED` still override both for longer or different searches.
fn config(cases: u32) -> ProptestConfig {
    let base = ProptestConfig::default();
    ProptestConfig {
        cases: if std::env::var_os("PROPTEST_CASES").is_some() {
            base.cases
        } else {
            cases
        },
        rng_seed: if std::env::var_os("PROPTEST_RNG_SEED").is_some() {
            base.rng_seed
        } else {
            proptest::test_runner::RngSeed::Fixed(0x2E50_51AC)
        },
        failure_persistence: None,
        ..base
    }
}

proptest! {
    #![proptest_config(config(512))]

    /// Eq (1): D's columns are `[-dy_i, dx_i]`, element by element.
    #[test]
    fn d_matches_eq1(p in params::<5>()) {
        let m = Model::new(p).unwrap();
        for i in 0..5 {
            prop_assert_eq!(m.d()[(0, i)], -p.dy[i]);
            prop_assert_eq!(m.d()[(1, i)], p.dx[i]);
        }
        prop_assert_eq!(m.k()[(0, 0)], p.kb[0]);
        prop_assert_eq!(m.k()[(1, 1)], p.kb[1]);
        prop_assert_eq!(m.k()[(0, 1)], 0.0);
    }

    /// Eq (2) by hand: `G_ij = l0 (dy_i dy_j / Kb_x + dx_i dx_j / Kb_y) + delta_ij lt_i / kt_i`;
    /// G is symmetric and positive definite (Cholesky succeeds; `x^T G x > 0`).
    #[test]
    fn g_matches_eq2_and_is_spd(p in params::<4>(), x in proptest::array::uniform4(-1.0..1.0f64)) {
        let m = Model::new(p).unwrap();
        let g = m.g();
        for i in 0..4 {
            for j in 0..4 {
                let mut want = p.l0 * (p.dy[i] * p.dy[j] / p.kb[0] + p.dx[i] * p.dx[j] / p.kb[1]);
                if i == j {
                    want += p.lt[i] / p.kt[i];
                }
                prop_assert!((g[(i, j)] - want).abs() <= 1e-14 * want.abs().max(g.amax()));
                // Symmetric up to the rounding of the matrix product.
                prop_assert!((g[(i, j)] - g[(j, i)]).abs() <= 4.0 * f64::EPSILON * g.amax());
            }
        }
        prop_assert!(g.cholesky().is_some());
        let xv = nalgebra::SVector::<f64, 4>::from(x);
        let energy = (xv.transpose() * g * xv)[(0, 0)];
        if xv.norm() > 1e-6 {
            // The compliance part alone bounds it below.
            let floor = (0..4).map(|i| p.lt[i] / p.kt[i]).fold(f64::INFINITY, f64::min);
            prop_assert!(energy >= 0.999 * floor * xv.norm_squared());
        }
        let eig = g.symmetric_eigenvalues();
        prop_assert!(eig.iter().all(|e| *e > 0.0));
    }

    /// Eq (3): `forward(G tau) = K^-1 D tau` for any tensions.
    #[test]
    fn forward_of_displacement_is_curvature(p in params::<6>(), t in proptest::array::uniform6(0.0..30.0f64)) {
        let m = Model::new(p).unwrap();
        let y = m.tendon_displacement(&t).unwrap();
        let q = m.forward(&y).unwrap();
        let q0 = m.curvature_from_tension(&t).unwrap();
        let scale = p.moment_arms().iter().zip(t.iter()).map(|(d, t)| d[0].hypot(d[1]) * t).sum::<f64>()
            / p.kb[0].min(p.kb[1]);
        for k in 0..2 {
            prop_assert!((q[k] - q0[k]).abs() <= 1e-12 * scale.max(1e-300));
        }
        // y = G tau by hand.
        for i in 0..6 {
            let want: f64 = (0..6).map(|j| m.g()[(i, j)] * t[j]).sum();
            prop_assert!((y[i] - want).abs() <= 1e-15 * inf_norm(&y).max(1e-300));
        }
    }

    /// forward(inverse(q)) == q to 1e-12 wherever feasible, N = 3, 4 and 6.
    #[test]
    fn forward_inverse_round_trip_n3(p in params::<3>(), u in proptest::array::uniform3(0.0..1.0f64)) {
        round_trip(&p, feasible_q(&p, &u))?;
    }

    #[test]
    fn forward_inverse_round_trip_n4(p in params::<4>(), u in proptest::array::uniform4(0.0..1.0f64)) {
        round_trip(&p, feasible_q(&p, &u))?;
    }

    #[test]
    fn forward_inverse_round_trip_n6(p in params::<6>(), u in proptest::array::uniform6(0.0..1.0f64)) {
        round_trip(&p, feasible_q(&p, &u))?;
    }

    /// The paper's symmetric layout: each antagonistic pair holds its own axis; the slack side
    /// sits at tmin and the pulling side at `tmin + |m| / r` (W = I). `m_y = r (T0 - T2)`,
    /// `m_x = -r (T1 - T3)`.
    #[test]
    fn symmetric_closed_form(
        r in 0.5e-3..2.0e-3f64,
        kb in (5e-5..8e-4f64, 5e-5..8e-4f64),
        tmin in 0.0..3.0f64,
        span in 1.0..40.0f64,
        frac in (-0.98..0.98f64, -0.98..0.98f64),
    ) {
        let mut p = CatheterParams::<4>::symmetric(r);
        p.kb = [kb.0, kb.1];
        p.tmin = tmin;
        p.tmax = tmin + span;
        // Moments up to 98 % of what one tendon can add above tmin.
        let m = [frac.0 * span * r, frac.1 * span * r];
        let q = [m[0] / kb.0, m[1] / kb.1];
        let a = Allocator::new(&p).unwrap().allocate(q).unwrap();
        let tol = 1e-12 * p.tmax;
        let (pull_y, slack_y) = if m[1] >= 0.0 { (0, 2) } else { (2, 0) };
        let (pull_x, slack_x) = if m[0] <= 0.0 { (1, 3) } else { (3, 1) };
        prop_assert!((a.tension[slack_y] - tmin).abs() <= tol, "{:?}", a);
        prop_assert!((a.tension[slack_x] - tmin).abs() <= tol, "{:?}", a);
        prop_assert!((a.tension[pull_y] - (tmin + m[1].abs() / r)).abs() <= tol, "{:?}", a);
        prop_assert!((a.tension[pull_x] - (tmin + m[0].abs() / r)).abs() <= tol, "{:?}", a);
        prop_assert_eq!(a.active[slack_y], Bound::Lower);
        prop_assert_eq!(a.active[slack_x], Bound::Lower);
    }

    /// Past what one tendon can hold, the symmetric layout is infeasible, never clipped.
    #[test]
    fn symmetric_beyond_tmax_is_infeasible(
        r in 0.5e-3..2.0e-3f64,
        tmin in 0.0..3.0f64,
        span in 1.0..40.0f64,
        over in 1.02..5.0f64,
        axis in 0usize..2,
        sign in prop_oneof![Just(1.0), Just(-1.0)],
    ) {
        let mut p = CatheterParams::<4>::symmetric(r);
        p.tmin = tmin;
        p.tmax = tmin + span;
        let mut q = [0.0; 2];
        q[axis] = sign * over * span * r / p.kb[axis];
        prop_assert_eq!(Allocator::new(&p).unwrap().allocate(q), Err(AllocError::Infeasible));
    }

    /// The tip pose equals the integral of the arc's tangent `R(s q) e_z` over `s in [0, l0]`
    /// (Rodrigues' rotation, composite Simpson rule), its direction equals `R(l0 q) e_z` and
    /// its quaternion is the half-angle form of the rotation vector `l0 q`.
    #[test]
    fn tip_pose_is_the_integrated_arc(
        angle in 0.01..3.0f64,
        plane in 0.0..core::f64::consts::TAU,
        l0 in 0.03..0.09f64,
    ) {
        let q = curvature_from_bend(angle, plane, l0).unwrap();
        let pose = tip_pose(q, l0).unwrap();
        let k = q[0].hypot(q[1]);
        let axis = [q[0] / k, q[1] / k];
        // Rotating e_z by phi about (ax, ay, 0): [ay sin phi, -ax sin phi, cos phi].
        let tangent = |s: f64| {
            let phi = k * s;
            [axis[1] * phi.sin(), -axis[0] * phi.sin(), phi.cos()]
        };
        let n = 2000;
        let h = l0 / n as f64;
        let mut p = [0.0; 3];
        for i in 0..=n {
            let w = if i == 0 || i == n { 1.0 } else if i % 2 == 1 { 4.0 } else { 2.0 };
            let t = tangent(i as f64 * h);
            for c in 0..3 {
                p[c] += w * t[c] * h / 3.0;
            }
        }
        for c in 0..3 {
            prop_assert!((pose.position[c] - p[c]).abs() <= 1e-10 * l0, "position {c}");
            prop_assert!((pose.direction[c] - tangent(l0)[c]).abs() <= 1e-14);
        }
        prop_assert!((pose.bending_angle - angle).abs() <= 1e-14);
        let half = 0.5 * angle;
        let want = [half.cos(), axis[0] * half.sin(), axis[1] * half.sin(), 0.0];
        for c in 0..4 {
            prop_assert!((pose.quaternion[c] - want[c]).abs() <= 1e-14);
        }
    }

    /// Lipschitz continuity everywhere, in particular across q = 0 and across the series
    /// threshold: each tangent along the arc turns by at most `s |dq|`, so
    /// `|dp| <= l0^2 / 2 |dq|`, `|d direction| <= l0 |dq|`, `|d quaternion| <= l0 / 2 |dq|`.
    #[test]
    fn tip_pose_is_continuous(
        q in (-1.0..1.0f64, -1.0..1.0f64),
        scale in prop_oneof![Just(1e-12), Just(1e-8), Just(1e-5), Just(1e-3), Just(1.0), Just(30.0)],
        dq in (-1.0..1.0f64, -1.0..1.0f64),
        step in prop_oneof![Just(1e-9), Just(1e-7), Just(1e-5)],
        l0 in 0.03..0.09f64,
    ) {
        let a = [q.0 * scale, q.1 * scale];
        // Every other case straddles zero: b = -a plus the step.
        let b = [a[0] + dq.0 * step, a[1] + dq.1 * step];
        let pa = tip_pose(a, l0).unwrap();
        let pb = tip_pose(b, l0).unwrap();
        let d = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let dist = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(u, v)| (u - v).powi(2)).sum::<f64>().sqrt();
        let slack = 1e-15;
        prop_assert!(dist(&pa.position, &pb.position) <= 0.5 * l0 * l0 * d * (1.0 + 1e-6) + slack * l0);
        prop_assert!(dist(&pa.direction, &pb.direction) <= l0 * d * (1.0 + 1e-6) + slack);
        prop_assert!(dist(&pa.quaternion, &pb.quaternion) <= 0.5 * l0 * d * (1.0 + 1e-6) + slack);
        // And through zero: -a to a.
        let na = [-a[0], -a[1]];
        let pn = tip_pose(na, l0).unwrap();
        let d0 = 2.0 * a[0].hypot(a[1]);
        prop_assert!(dist(&pa.position, &pn.position) <= 0.5 * l0 * l0 * d0 * (1.0 + 1e-6) + slack * l0);
    }

    /// Angles <-> curvature round trips, and the direction of the pose gives back the angles.
    #[test]
    fn angles_round_trip(a in (-2.7..2.7f64, -2.7..2.7f64), l0 in 0.03..0.09f64) {
        let angles = [a.0, a.1];
        prop_assume!(angles[0].hypot(angles[1]) < 3.1);
        let q = curvature_from_angles(angles, l0).unwrap();
        prop_assert_eq!(q, [a.0 / l0, a.1 / l0]);
        let back = angles_from_curvature(q, l0).unwrap();
        for k in 0..2 {
            prop_assert!((back[k] - angles[k]).abs() <= 1e-15 * 4.0);
        }
        let dir = tip_pose(q, l0).unwrap().direction;
        let from_dir = angles_from_direction(dir).unwrap();
        for k in 0..2 {
            prop_assert!((from_dir[k] - angles[k]).abs() <= 1e-12, "{:?} vs {:?}", from_dir, angles);
        }
    }

    /// The bend plane is where the tip goes: the tip's x-y position points along the plane.
    #[test]
    fn bend_plane_is_tip_direction(angle in 0.01..2.7f64, plane in -3.1..3.1f64, l0 in 0.03..0.09f64) {
        let q = curvature_from_bend(angle, plane, l0).unwrap();
        let p = tip_pose(q, l0).unwrap();
        let got = p.position[1].atan2(p.position[0]);
        let diff = (got - plane + core::f64::consts::PI).rem_euclid(core::f64::consts::TAU) - core::f64::consts::PI;
        prop_assert!(diff.abs() <= 1e-12);
        prop_assert!((p.bending_angle - angle).abs() <= 1e-14);
    }

    /// The spool: motor = 3 y, y = motor / 3, tension = 3 force, exact inverses.
    #[test]
    fn spool_maps(y in proptest::array::uniform4(-0.02..0.02f64), ratio in 1.0..5.0f64) {
        let p = CatheterParams::<4> { spool_ratio: ratio, ..CatheterParams::default() };
        let m = Model::new(p).unwrap();
        let motor = m.motor_from_tendon(&y);
        let back = m.tendon_from_motor(&motor);
        for i in 0..4 {
            prop_assert_eq!(motor[i], ratio * y[i]);
            prop_assert!((back[i] - y[i]).abs() <= 1e-16 * y[i].abs().max(1e-300) * 4.0);
        }
        prop_assert_eq!(m.tension_from_motor_force(&y)[2], ratio * y[2]);
    }

    /// The control step (no compensation) is the chain of the equations: q = angles / l0,
    /// tau = allocation, y = G tau, motor = spool y; and forward(y) l0 gives the target back.
    #[test]
    fn control_step_chain(a in (-1.4..1.4f64, -1.4..1.4f64)) {
        let p = CatheterParams::<4>::default();
        let mut step = ControlStep::new(p, &CompensatorConfig::None).unwrap();
        let target = [a.0, a.1];
        let sp = match step.step(target, 1e-3) {
            Ok(sp) => sp,
            Err(e) => return Err(TestCaseError::reject(format!("{e}"))),
        };
        prop_assert_eq!(sp.commanded, target);
        prop_assert_eq!(sp.curvature, [a.0 / p.l0, a.1 / p.l0]);
        let alloc = Allocator::new(&p).unwrap().allocate(sp.curvature).unwrap();
        for i in 0..4 {
            prop_assert!((sp.tension[i] - alloc.tension[i]).abs() <= 1e-12 * p.tmax);
        }
        let model = step.model();
        let y = model.tendon_displacement(&sp.tension).unwrap();
        prop_assert_eq!(sp.tendon, y);
        prop_assert_eq!(sp.motor, model.motor_from_tendon(&y));
        let q = model.forward(&sp.tendon).unwrap();
        for k in 0..2 {
            prop_assert!((q[k] * p.l0 - target[k]).abs() <= 1e-12 * target[k].abs().max(0.05));
        }
    }
}
