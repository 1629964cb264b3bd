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
            let sp = [base[0] + 1.5e-3 * s, base[1], base[2] - 1.5e-3 * s, base[3]];
            plant.set_positions(&sp);
            plant.advance(1e-3).unwrap();
            while plant.tracker_sample().is_some() {}
        }
    };
    c.bench_function("plant: 1 simulated second at 10 kHz", |b| {
        b.iter(|| one_second(black_box(&mut plant)))
    });

    // The same figure by wall clock and by this thread's CPU time (Linux schedstat), which
    // does not count time the machine spent on other work.
    let start = Instant::now();
    let cpu0 = cpu_time_s();
    let seconds = 20;
    for _ in 0..seconds {
        one_second(&mut plant);
    }
    let wall = start.elapsed().as_secs_f64();
    let substeps = seconds as f64 * 1e4;
    println!(
        "plant alone, wall clock: {:.0}x real time, {:.0} ns per 10 kHz substep",
        seconds as f64 / wall,
        wall / substeps * 1e9
    );
    if let (Some(a), Some(b)) = (cpu0, cpu_time_s()) {
        let cpu = b - a;
        println!(
            "plant alone, CPU time:   {:.0}x real time, {:.0} ns per 10 kHz substep",
            seconds as f64 / cpu,
            cpu / substeps * 1e9
        );
    }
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

/// CPU time (s) this thread has run, from `/proc/thread-self/schedstat` (Linux only).
fn cpu_time_s() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

criterion_group!(benches, bench);
criterion_main!(benches);
