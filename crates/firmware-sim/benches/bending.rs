//! Cost of the bending section's per-step solve ([`Bending::solve`]) on the default section,
//! along a motion sampled at 5 kHz (the plant solves at 1 kHz by default): the tendons' last
//! sheath nodes follow a 30 degree two-plane sinusoid of 8 s period, with gravity and lumen
//! friction on; and, for scale, one reference Cosserat-rod solve of a pose of that motion.
//!
//! Run: `cargo bench -p firmware-sim --bench bending`. Criterion reports the time for 1000
//! solves (0.2 s of plant time); the bench also prints the best and the median per solve of 20
//! repeated runs and the ratio to the Cosserat solve.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use firmware_sim::plant::PlantConfig;
use firmware_sim::plant::catheter::{Bending, Section, cosserat};
use firmware_sim::plant::lanes::Lanes;

/// Solve period of the default plant (s): every second 10 kHz substep.
const DT: f64 = 2e-4;

/// Last sheath nodes (m) at plant time `t` (s): 0.1 mm of pretension stretch plus a
/// +-0.35 mm antagonistic swing in each plane (about +-30 degrees).
fn nodes(t: f64) -> Lanes {
    let w = std::f64::consts::TAU / 8.0;
    let (a, b) = (3.5e-4 * (w * t).sin(), 3.5e-4 * (w * t).cos());
    let pre = 1e-4;
    Lanes::new([pre + a, pre + b, pre - a, pre - b])
}

fn bench(c: &mut Criterion) {
    let cfg = PlantConfig::default();
    let sec = Section::from_config(&cfg.catheter);
    let mut b = Bending::new(
        sec.clone(),
        Lanes::splat(1.9e4),
        cfg.tendons.axial_stiffness_n,
    );
    let mut t = 0.0;
    for _ in 0..5000 {
        t += DT;
        b.solve(nodes(t));
    }
    let run = |b: &mut Bending, t: &mut f64| {
        for _ in 0..1000 {
            *t += DT;
            b.solve(black_box(nodes(*t)));
        }
    };
    c.bench_function("bending: 1000 solves along a 30 degree sinusoid", |bench| {
        bench.iter(|| run(black_box(&mut b), &mut t))
    });
    let mut runs = Vec::new();
    for _ in 0..20 {
        let t0 = Instant::now();
        run(&mut b, &mut t);
        runs.push(t0.elapsed().as_secs_f64() / 1000.0);
    }
    runs.sort_by(f64::total_cmp);
    let best = runs.first().copied().unwrap();
    let median = runs.get(runs.len() / 2).copied().unwrap();
    // The reference at the present pose's tensions and friction directions.
    let tensions = b.base_tensions();
    let lambda = b.friction_directions();
    let t0 = Instant::now();
    let n = 5;
    for _ in 0..n {
        black_box(cosserat::solve(&sec, tensions, lambda, cosserat::DEFAULT_STEPS).unwrap());
    }
    let reference = t0.elapsed().as_secs_f64() / f64::from(n);
    println!(
        "bending solve: best {:.1} ns, median {:.1} ns per solve; Cosserat reference {:.2} ms \
         per solve ({:.0}x the median)",
        best * 1e9,
        median * 1e9,
        reference * 1e3,
        reference / median
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
