//! Throughput of the plant alone: simulated seconds per wall-clock second at the default
//! 10 kHz substep, with the motors holding a bend (tendons taut, friction nodes active).
//!
//! Run: `cargo bench -p firmware-sim --bench plant`. Criterion reports the time for one
//! simulated second (10 000 substeps); the real-time factor is 1 s divided by it, and the
//! cost per substep is that time / 10 000. The bench also prints both figures for the fastest
//! and the median of 20 runs of one simulated second.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use firmware_sim::plant::Plant;
use zeroslack_firmware::hal::Motors;

/// A plant with every rod latched and every tendon pulled taut, bent toward tendon 0.
fn loaded_plant() -> Plant {
    let mut plant = Plant::default();
    plant.set_enabled(true);
    let contact = plant.contact_positions();
    let mut sp = contact;
    for (s, c) in sp.iter_mut().zip(contact.iter()) {
        *s = c + 2.0e-3;
    }
    sp[0] += 3.0e-3;
    plant.set_positions(&sp);
    plant.advance(1.0).unwrap();
    plant
}

fn bench(c: &mut Criterion) {
    let mut plant = loaded_plant();
    // Sinusoidal setpoints every millisecond keep the friction nodes slipping.
    let base = plant.rod_positions();
    let mut k = 0u64;
    let mut one_second = |plant: &mut Plant| {
        for _ in 0..1000 {
            k += 1;
            let s = (k as f64 * 1e-3 * std::f64::consts::TAU / 8.0).sin();
            let sp = [base[0] + 1.5e-3 * s, base[1], base[2] - 1.5e-3 * s, base[3]];
            plant.set_positions(&sp);
            plant.advance(1e-3).unwrap();
            while plant.tracker_sample().is_some() {}
        }
    };
    c.bench_function("plant: 1 simulated second at 10 kHz", |b| {
        b.iter(|| one_second(black_box(&mut plant)))
    });

    // The fastest and the median of 20 simulated seconds, one at a time (this VM shares its
    // cores: single runs vary by tens of percent).
    let mut runs = Vec::new();
    for _ in 0..20 {
        let t0 = Instant::now();
        one_second(&mut plant);
        runs.push(t0.elapsed().as_secs_f64());
    }
    runs.sort_by(f64::total_cmp);
    let best = runs.first().copied().unwrap();
    let median = runs.get(runs.len() / 2).copied().unwrap();
    println!(
        "plant alone, 20 simulated s: best {:.1} ns per 10 kHz substep ({:.0}x real time), \
         median {:.1} ns ({:.0}x)",
        best * 1e5,
        1.0 / best,
        median * 1e5,
        1.0 / median
    );
    print_digest();
}

/// The state after 5 simulated seconds of the benched motion from a fresh plant, printed in
/// full precision: an optimisation that keeps the arithmetic keeps these digits.
fn print_digest() {
    let mut plant = loaded_plant();
    let base = plant.rod_positions();
    for k in 1..=5000u64 {
        let s = (k as f64 * 1e-3 * std::f64::consts::TAU / 8.0).sin();
        let sp = [base[0] + 1.5e-3 * s, base[1], base[2] - 1.5e-3 * s, base[3]];
        plant.set_positions(&sp);
        plant.advance(1e-3).unwrap();
    }
    println!(
        "plant state digest: rods {:?} curvature {:?} distal tensions {:?}",
        plant.rod_positions(),
        plant.curvature(),
        plant.distal_tensions()
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
