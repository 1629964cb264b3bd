//! Throughput of the plant alone: simulated seconds per wall-clock second at the default
//! 10 kHz substep, with the motors holding a bend (tendons taut, friction nodes active).
//!
//! Run: `cargo bench -p firmware-sim --bench plant`. Criterion reports the time for one
//! simulated second (10 000 substeps); the real-time factor is 1 s divided by it, and the
//! cost per substep is that time / 10 000. The bench also prints both figures.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use firmware_sim::hal::Motors;
use firmware_sim::plant::Plant;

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
            let sp = [
                base[0] + 1.5e-3 * s,
                base[1],
                base[2] - 1.5e-3 * s,
                base[3],
            ];
            plant.set_positions(&sp);
            plant.advance(1e-3).unwrap();
            while plant.tracker_sample().is_some() {}
        }
    };
    c.bench_function("plant: 1 simulated second at 10 kHz", |b| {
        b.iter(|| one_second(black_box(&mut plant)))
    });

    let start = Instant::now();
    let seconds = 20;
    for _ in 0..seconds {
        one_second(&mut plant);
    }
    let wall = start.elapsed().as_secs_f64();
    println!(
        "plant alone: {:.0}x real time, {:.0} ns per 10 kHz substep",
        seconds as f64 / wall,
        wall / (seconds as f64 * 1e4) * 1e9
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
