//! No public function of the core panics, whatever its f64 input: NaN (quiet and signalling),
//! infinities, subnormals, huge and tiny values, mixed with plausible ones so that the inputs
//! also reach past validation into the solver, the model and the control step.
//!
//! Each case also checks the contract that goes with not panicking: invalid parameters are
//! refused with an error, and whatever is returned as `Ok` is finite.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use proptest::prelude::*;
use zeroslack_core::compensate::{
    AnyCompensator, Compensator, CompensatorConfig, DirectionalShift, NoCompensation,
};
use zeroslack_core::geometry::{
    Axis, angle_between, angles_from_curvature, angles_from_direction, curvature_from_angles,
    curvature_from_bend, tip_pose,
};
use zeroslack_core::trajectory::{MinJerk, Sinusoid, Trajectory, Waypoint, smoothstep5};
use zeroslack_core::{Allocator, Bound, CatheterParams, ControlStep, Model};

/// Any f64 at all, with the awkward ones over-represented.
fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => proptest::num::f64::ANY | proptest::num::f64::SIGNALING_NAN,
        2 => prop_oneof![
            Just(f64::NAN),
            Just(-f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(f64::MAX),
            Just(f64::MIN),
            Just(f64::MIN_POSITIVE),
            Just(-f64::MIN_POSITIVE),
            Just(f64::EPSILON),
            Just(5e-324),
            Just(0.0),
            Just(-0.0),
            Just(1e300),
            Just(-1e300),
            Just(1e-300),
        ],
        3 => -100.0..100.0f64,
        1 => -1e-3..1e-3f64,
    ]
}

/// Usually `typical`, sometimes wild.
fn mostly(typical: f64) -> BoxedStrategy<f64> {
    prop_oneof![
        6 => Just(typical),
        2 => (0.3..3.0f64).prop_map(move |s| typical * s),
        2 => wild(),
    ]
    .boxed()
}

fn hint<const N: usize>() -> impl Strategy<Value = [Bound; N]> {
    proptest::array::uniform::<_, N>(prop_oneof![
        Just(Bound::Free),
        Just(Bound::Lower),
        Just(Bound::Upper)
    ])
}

/// Catheter parameters with every field possibly wild.
fn params<const N: usize>() -> impl Strategy<Value = CatheterParams<N>> {
    let d = CatheterParams::<N>::symmetric(1.2e-3);
    let per_tendon = |v: [f64; N]| {
        let strategies: Vec<BoxedStrategy<f64>> = v.iter().map(|x| mostly(*x)).collect();
        strategies.prop_map(|vals| {
            let mut out = [0.0; N];
            for (o, v) in out.iter_mut().zip(vals) {
                *o = v;
            }
            out
        })
    };
    (
        (mostly(d.l0), mostly(d.kb[0]), mostly(d.kb[1])),
        (
            per_tendon(d.dx),
            per_tendon(d.dy),
            per_tendon(d.lt),
            per_tendon(d.kt),
        ),
        (mostly(d.tmin), mostly(d.tmax), mostly(d.spool_ratio)),
        (
            mostly(d.stroke),
            mostly(d.motor_force_max),
            mostly(d.max_bending_angle),
        ),
    )
        .prop_map(
            |((l0, kbx, kby), (dx, dy, lt, kt), (tmin, tmax, spool), (stroke, force, bend))| {
                CatheterParams {
                    l0,
                    kb: [kbx, kby],
                    dx,
                    dy,
                    lt,
                    kt,
                    tmin,
                    tmax,
                    spool_ratio: spool,
                    stroke,
                    motor_force_max: force,
                    max_bending_angle: bend,
                    hysteresis: Default::default(),
                }
            },
        )
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Every constructor and method over one set of parameters and wild inputs.
fn exercise<const N: usize>(
    p: CatheterParams<N>,
    x: [f64; N],
    q: [f64; 2],
    weights: [f64; N],
    hint: [Bound; N],
) -> Result<(), TestCaseError> {
    let valid = p.validate();
    let _ = p.moment_arms();
    let model = Model::new(p);
    let alloc = Allocator::new(&p);
    let weighted = Allocator::with_weights(&p, weights);
    let step = ControlStep::new(p, &CompensatorConfig::paper());
    // Whatever validation refuses, every constructor refuses.
    if valid.is_err() {
        prop_assert!(model.is_err() && alloc.is_err() && weighted.is_err() && step.is_err());
    }
    if let Ok(m) = &model {
        prop_assert!(finite(m.g().as_slice()) && finite(m.d().as_slice()));
        let _ = m.params();
        let _ = m.k();
        let _ = m.moment(&x);
        let _ = m.moment_for(q);
        for r in [
            m.curvature_from_tension(&x).map(|v| v.to_vec()),
            m.tendon_displacement(&x).map(|v| v.to_vec()),
            m.forward(&x).map(|v| v.to_vec()),
        ] {
            // Refused exactly when the input is not finite.
            prop_assert_eq!(r.is_ok(), finite(&x));
        }
        let _ = m.motor_from_tendon(&x);
        let _ = m.tendon_from_motor(&x);
        let _ = m.tension_from_motor_force(&x);
    }
    for a in [alloc.as_ref().ok(), weighted.as_ref().ok()]
        .into_iter()
        .flatten()
    {
        for r in [
            a.allocate(q),
            a.allocate_from(q, &hint),
            a.allocate_moment(q, None),
            a.allocate_moment(q, Some(&hint)),
            a.allocate([x[0], x[1 % N]]),
        ]
        .into_iter()
        .flatten()
        {
            prop_assert!(finite(&r.tension), "non-finite tensions {r:?}");
            for t in r.tension {
                prop_assert!(t >= p.tmin - 1e-9 * p.tmax && t <= p.tmax * (1.0 + 1e-9));
            }
        }
    }
    if let Ok(mut s) = step {
        let _ = s.check_target(q);
        for dt in [x[0], 1e-3, 0.0, -1.0, f64::NAN] {
            if let Ok(sp) = s.step(q, dt) {
                prop_assert!(finite(&sp.motor) && finite(&sp.tension) && finite(&sp.tendon));
                for m in sp.motor {
                    prop_assert!(m.abs() <= p.stroke);
                }
            }
        }
        let _ = s.plan(q, [x[0], x[1 % N]]);
        let _ = s.model();
        let _ = s.allocator();
        s.reset();
        let _ = s.step([x[0], x[1 % N]], 1e-3);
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
    #![proptest_config(config(3000))]

    #[test]
    fn params_model_allocator_step_n4(
        p in params::<4>(),
        x in proptest::array::uniform4(wild()),
        q in (wild(), wild()),
        w in proptest::array::uniform4(mostly(1.0)),
        h in hint::<4>(),
    ) {
        exercise(p, x, [q.0, q.1], w, h)?;
    }

    #[test]
    fn params_model_allocator_step_n3(
        p in params::<3>(),
        x in proptest::array::uniform3(wild()),
        q in (wild(), wild()),
        w in proptest::array::uniform3(mostly(1.0)),
        h in hint::<3>(),
    ) {
        exercise(p, x, [q.0, q.1], w, h)?;
    }

    #[test]
    fn params_model_allocator_step_n6(
        p in params::<6>(),
        x in proptest::array::uniform6(wild()),
        q in (wild(), wild()),
        w in proptest::array::uniform6(mostly(1.0)),
        h in hint::<6>(),
    ) {
        exercise(p, x, [q.0, q.1], w, h)?;
    }

    /// The default catheter with wild requests: curvature, moments, hints, control targets.
    #[test]
    fn default_catheter_wild_requests(
        q in (wild(), wild()),
        scale in prop_oneof![Just(1.0), Just(1e-3), Just(1e3), Just(1e-200), Just(1e200)],
        h in hint::<4>(),
        dt in wild(),
    ) {
        let p = CatheterParams::<4>::default();
        let a = Allocator::new(&p).unwrap();
        let q = [q.0 * scale, q.1 * scale];
        // Either refused (NaN/inf, or out of reach) or finite.
        for sol in [a.allocate(q), a.allocate_from(q, &h)].into_iter().flatten() {
            prop_assert!(finite(&sol.tension));
        }
        let mut s = ControlStep::new(p, &CompensatorConfig::paper()).unwrap();
        let _ = s.step(q, dt);
        let _ = s.step(q, 1e-3);
    }

    #[test]
    fn geometry(
        q in (wild(), wild()),
        l0 in mostly(0.06),
        dir in (wild(), wild(), wild()),
        other in (wild(), wild(), wild()),
        angle in wild(),
        plane in wild(),
    ) {
        let q = [q.0, q.1];
        if let Ok(pose) = tip_pose(q, l0) {
            prop_assert!(pose.bending_angle >= 0.0);
            // Finite inputs can still overflow |q| l0, but never give NaN with finite k l0.
            if (q[0].hypot(q[1]) * l0).is_finite() {
                prop_assert!(finite(&pose.direction) && finite(&pose.quaternion));
            }
        }
        let _ = angles_from_curvature(q, l0);
        let _ = curvature_from_angles(q, l0);
        let _ = curvature_from_bend(angle, plane, l0);
        let d = [dir.0, dir.1, dir.2];
        if let Ok(a) = angles_from_direction(d) {
            prop_assert!(!a[0].is_nan() && !a[1].is_nan());
        }
        if let Ok(a) = angle_between(d, [other.0, other.1, other.2]) {
            prop_assert!((0.0..=core::f64::consts::PI).contains(&a));
        }
        let _ = Axis::Ap.index() + Axis::Rl.index();
    }

    #[test]
    fn compensators(
        width in wild(),
        deadband in wild(),
        ramp in wild(),
        inputs in proptest::collection::vec((wild(), wild()), 1..40),
    ) {
        let config = CompensatorConfig::Directional { width, deadband, ramp_s: ramp };
        let valid = config.validate().is_ok();
        let any = AnyCompensator::from_config(&config);
        let direct = DirectionalShift::new(width, deadband, ramp);
        prop_assert_eq!(valid, any.is_ok());
        prop_assert_eq!(valid, direct.is_ok());
        let mut comps: Vec<AnyCompensator> = vec![
            AnyCompensator::from_config(&CompensatorConfig::None).unwrap(),
            AnyCompensator::from_config(&CompensatorConfig::paper()).unwrap(),
        ];
        comps.extend(any);
        let mut plain = NoCompensation;
        for (desired, dt) in inputs.iter().copied() {
            for c in comps.iter_mut() {
                let out = c.compensate(desired, dt);
                // Finite, ordinary input gives finite output (the trait's contract).
                if desired.is_finite() && desired.abs() < 1e10 && dt.is_finite() {
                    prop_assert!(out.is_finite());
                }
            }
            let _ = plain.compensate(desired, dt);
        }
        for c in comps.iter_mut() {
            c.reset();
        }
        if let Ok(mut d) = direct {
            let _ = d.compensate(inputs[0].0, inputs[0].1);
            let _ = d.direction();
        }
    }

    #[test]
    fn trajectories(
        amp in wild(),
        period in wild(),
        cycles in wild(),
        offset in wild(),
        ease in wild(),
        t in wild(),
        points in proptest::collection::vec((wild(), wild(), wild()), 0..6),
        sorted in any::<bool>(),
    ) {
        for axis in [Axis::Ap, Axis::Rl] {
            if let Ok(s) = Sinusoid::new(axis, amp, period, cycles, offset, ease) {
                let _ = s.sample(t);
                let _ = s.sample(0.5 * s.duration());
                let _ = (s.axis(), s.window(), s.peak(), s.duration());
            }
        }
        let _ = smoothstep5(t);
        let mut wps: Vec<Waypoint> = points
            .iter()
            .map(|(t, a, b)| Waypoint { t: *t, angles: [*a, *b] })
            .collect();
        if sorted {
            // Give them increasing times so that some pass validation.
            for (i, w) in wps.iter_mut().enumerate() {
                w.t = i as f64 * 0.5;
            }
        }
        if let Ok(mj) = MinJerk::new(&wps) {
            let v = mj.sample(t);
            let _ = mj.duration();
            if t.is_finite() && wps.iter().all(|w| w.angles[0].abs() < 1e300 && w.angles[1].abs() < 1e300) {
                prop_assert!(!v[0].is_nan() && !v[1].is_nan());
            }
        }
    }
}

/// The error types all render.
#[test]
fn errors_display() {
    let p = CatheterParams::<4> {
        l0: f64::NAN,
        ..CatheterParams::default()
    };
    assert!(!p.validate().unwrap_err().to_string().is_empty());
    let a = Allocator::new(&CatheterParams::<4>::default()).unwrap();
    assert!(
        !a.allocate([f64::NAN, 0.0])
            .unwrap_err()
            .to_string()
            .is_empty()
    );
    assert!(!a.allocate([1e9, 0.0]).unwrap_err().to_string().is_empty());
    assert!(
        tip_pose([0.0, 0.0], -1.0)
            .unwrap_err()
            .to_string()
            .contains("length")
    );
}
