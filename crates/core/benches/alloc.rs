//! Criterion benchmarks of the tension allocation and the control step, and of clarabel on the
//! very same allocation problems.
//!
//! - `alloc/n4_symmetric`, `alloc/n4_asymmetric`, `alloc/n6`: one cold `Allocator::allocate`
//!   per iteration, cycling through 256 seeded feasible curvatures spread over the feasible
//!   zonotope (every active set the layout has shows up);
//! - `alloc_hinted/*`: the same along a sinusoid with the previous active set as the hint, as
//!   the control step calls it;
//! - `clarabel/*`: clarabel on the same 256 problems, one solver per layout reused with
//!   `update_b`, presolve off, verbose off, default tolerances (chordal decomposition is
//!   compiled out: it needs clarabel's `sdp` feature, which is not enabled);
//! - `control_step/*`: `ControlStep::step` along a 1 kHz sinusoid with the paper's
//!   compensator, and the same including the trajectory sample;
//! - `compensate/*`: one call of each compensator along the same sinusoid: the paper's shift,
//!   the inverses of a six-play Prandtl-Ishlinskii model, of an envelope play and of a
//!   generalized play with every knot in use (the largest a calibration sends), and that play
//!   as an idle axis's inverse while the other axis sweeps (its band narrowed at every call).
//!
//! Run: `cargo bench -p zeroslack-core --bench alloc` (or `bash scripts/bench-core.sh`, which
//! also prints the medians and the clarabel ratios).
#![allow(
    missing_docs,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

#[path = "../tests/support/plays.rs"]
mod plays;
#[path = "../tests/support/mod.rs"]
mod support;

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use support::{ClarabelRef, Rng, Zonotope};
use zeroslack_core::compensate::{AnyCompensator, Compensator, CompensatorConfig};
use zeroslack_core::geometry::Axis;
use zeroslack_core::hysteresis::{AxisHysteresis, EnvelopePlay, MAX_PLAYS, PiModel};
use zeroslack_core::trajectory::{Sinusoid, Trajectory};
use zeroslack_core::{Allocator, Bound, CatheterParams, ControlStep};

const PROBLEMS: usize = 256;

/// The paper's layout: four tendons at 0/90/180/270 degrees on 1.2 mm.
fn n4_symmetric() -> CatheterParams<4> {
    CatheterParams::default()
}

/// A general four-tendon layout: uneven angles and radii, different Kb per axis.
fn n4_asymmetric() -> CatheterParams<4> {
    let mut p = CatheterParams::<4>::default();
    let polar = [
        (8.0_f64, 1.25e-3),
        (97.0, 1.1e-3),
        (185.0, 1.3e-3),
        (262.0, 1.0e-3),
    ];
    for (i, (deg, r)) in polar.iter().enumerate() {
        p.dx[i] = r * deg.to_radians().cos();
        p.dy[i] = r * deg.to_radians().sin();
    }
    p.kb = [2.2e-4, 1.8e-4];
    p
}

/// Six tendons, perturbed from even spacing.
fn n6() -> CatheterParams<6> {
    let mut p = CatheterParams::<6>::symmetric(1.2e-3);
    let polar = [
        (3.0_f64, 1.2e-3),
        (62.0, 1.1e-3),
        (118.0, 1.25e-3),
        (183.0, 1.15e-3),
        (244.0, 1.2e-3),
        (299.0, 1.3e-3),
    ];
    for (i, (deg, r)) in polar.iter().enumerate() {
        p.dx[i] = r * deg.to_radians().cos();
        p.dy[i] = r * deg.to_radians().sin();
    }
    p
}

/// Seeded feasible curvatures: random rays from the zonotope's centre, at up to 95 % of the
/// distance to its boundary.
fn curvatures<const N: usize>(p: &CatheterParams<N>, seed: u64) -> Vec<[f64; 2]> {
    let mut rng = Rng::new(seed);
    let zono = Zonotope::new(p);
    (0..PROBLEMS)
        .map(|_| {
            let a = rng.range(0.0, core::f64::consts::TAU);
            let u = [a.cos(), a.sin()];
            let t = zono.ray_to_boundary(u) * rng.range(0.0, 0.95);
            let m = [zono.centre[0] + t * u[0], zono.centre[1] + t * u[1]];
            [m[0] / p.kb[0], m[1] / p.kb[1]]
        })
        .collect()
}

fn bench_layout<const N: usize>(c: &mut Criterion, name: &str, p: &CatheterParams<N>, seed: u64) {
    let alloc = Allocator::new(p).unwrap();
    let qs = curvatures(p, seed);
    // Every problem must solve, or the benchmark would time the error path.
    for q in &qs {
        alloc.allocate(*q).unwrap();
    }
    let mut i = 0usize;
    c.bench_function(&format!("alloc/{name}"), |b| {
        b.iter(|| {
            i = (i + 1) % PROBLEMS;
            alloc.allocate(black_box(qs[i]))
        })
    });

    // Along a sinusoidal sweep of the bend plane and amplitude, hinted by the previous answer.
    let path: Vec<[f64; 2]> = (0..1000)
        .map(|k| {
            let s = k as f64 / 1000.0 * core::f64::consts::TAU;
            let bend = 1.2 * s.sin();
            [
                -bend * (0.3 * s).sin() / p.l0,
                bend * (0.3 * s).cos() / p.l0,
            ]
        })
        .collect();
    let mut hint = [Bound::Lower; N];
    let mut k = 0usize;
    c.bench_function(&format!("alloc_hinted/{name}"), |b| {
        b.iter(|| {
            k = (k + 1) % path.len();
            let a = alloc.allocate_from(black_box(path[k]), &hint).unwrap();
            hint = a.active;
            a
        })
    });

    let mut solver = ClarabelRef::with_settings(p, &[1.0; N], clarabel_bench_settings());
    let mut j = 0usize;
    c.bench_function(&format!("clarabel/{name}"), |b| {
        b.iter(|| {
            j = (j + 1) % PROBLEMS;
            let q = qs[j];
            solver.solve_raw(black_box([p.kb[0] * q[0], p.kb[1] * q[1]]))
        })
    });
}

/// Clarabel as one would deploy it: default tolerances, presolve off (for `update_b`),
/// verbose off.
fn clarabel_bench_settings() -> clarabel::solver::DefaultSettings<f64> {
    clarabel::solver::DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .build()
        .unwrap()
}

fn allocation(c: &mut Criterion) {
    bench_layout(c, "n4_symmetric", &n4_symmetric(), 11);
    bench_layout(c, "n4_asymmetric", &n4_asymmetric(), 12);
    bench_layout(c, "n6", &n6(), 13);
}

fn control_step(c: &mut Criterion) {
    let dt = 1e-3;
    // The paper's validation motion: +-70 degrees on AP, 10 s period, eased in and out.
    let traj = Sinusoid::new(Axis::Ap, 70f64.to_radians(), 10.0, 1.0, 0.0, 2.0).unwrap();
    let n = (traj.duration() / dt) as usize;
    let targets: Vec<[f64; 2]> = (0..n).map(|k| traj.sample(k as f64 * dt)).collect();
    for (name, params) in [
        ("n4_symmetric", n4_symmetric()),
        ("n4_asymmetric", n4_asymmetric()),
    ] {
        let mut step = ControlStep::new(params, &CompensatorConfig::paper()).unwrap();
        for t in &targets {
            step.step(*t, dt).unwrap();
        }
        let mut k = 0usize;
        c.bench_function(&format!("control_step/{name}"), |b| {
            b.iter(|| {
                k = (k + 1) % targets.len();
                step.step(black_box(targets[k]), dt)
            })
        });
        let mut k = 0usize;
        c.bench_function(&format!("control_step_with_sample/{name}"), |b| {
            b.iter(|| {
                k = (k + 1) % n;
                step.step(traj.sample(black_box(k as f64 * dt)), dt)
            })
        });
    }
}

fn compensators(c: &mut Criterion) {
    let dt = 1e-3;
    let traj = Sinusoid::new(Axis::Ap, 70f64.to_radians(), 10.0, 1.0, 0.0, 2.0).unwrap();
    let n = (traj.duration() / dt) as usize;
    let desired: Vec<f64> = (0..n).map(|k| traj.sample(k as f64 * dt)[0]).collect();
    let mut pi = PiModel::identity();
    pi.linear = 0.3;
    pi.count = MAX_PLAYS as u8;
    for i in 0..MAX_PLAYS {
        pi.thresholds_rad[i] = 0.02 * (i + 1) as f64;
        pi.weights[i] = 0.15;
    }
    let envelope = EnvelopePlay {
        offset_rad: 0.01,
        gain: 1.0,
        half_width_rad: 0.09,
        width_per_rad: 0.14,
        rate_lag_s: 0.003,
    };
    let generalized = plays::sheath_play();
    let fitted =
        |h: AxisHysteresis| AnyCompensator::for_axis(&CompensatorConfig::Fitted, &h).unwrap();
    for (name, mut comp) in [
        (
            "directional",
            AnyCompensator::from_config(&CompensatorConfig::paper()).unwrap(),
        ),
        (
            "pi_inverse_6_plays",
            fitted(AxisHysteresis {
                model: Some(pi),
                ..AxisHysteresis::default()
            }),
        ),
        (
            "envelope_inverse",
            fitted(AxisHysteresis {
                envelope: Some(envelope),
                ..AxisHysteresis::default()
            }),
        ),
        (
            "generalized_inverse_13_knots",
            fitted(AxisHysteresis {
                generalized: Some(generalized),
                ..AxisHysteresis::default()
            }),
        ),
    ] {
        let mut k = 0usize;
        c.bench_function(&format!("compensate/{name}"), |b| {
            b.iter(|| {
                k = (k + 1) % n;
                comp.compensate(black_box(desired[k]), dt)
            })
        });
    }
    // An idle axis's inverse while the other axis sweeps: the band narrowed at every call.
    let mut idle = fitted(AxisHysteresis {
        generalized: Some(generalized),
        ..AxisHysteresis::default()
    });
    let mut k = 0usize;
    c.bench_function("compensate/generalized_inverse_in_the_other_bend", |b| {
        b.iter(|| {
            k = (k + 1) % n;
            idle.set_other_bend(black_box(desired[k]));
            idle.compensate(black_box(0.02 * desired[k]), dt)
        })
    });
}

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(60)
}

criterion_group! {
    name = benches;
    config = config();
    targets = allocation, control_step, compensators
}
criterion_main!(benches);
