//! Quick timing of the plant alone (not a benchmark: see `benches/plant.rs`).
//! `cargo run --release -p firmware-sim --example plant_speed -- [nodes] [quasi_static_every]`
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]
use firmware_sim::plant::{Plant, PlantConfig};
use std::time::Instant;
use zeroslack_firmware::hal::Motors;

fn main() {
    let n: u32 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(16);
    let mut cfg = PlantConfig::default();
    cfg.tendons.friction_nodes = n;
    if let Some(every) = std::env::args().nth(2).and_then(|a| a.parse().ok()) {
        cfg.sim.quasi_static_every = every;
    }
    let mut plant = Plant::new(cfg).unwrap();
    plant.set_enabled(true);
    let contact = plant.contact_positions();
    let mut sp = contact.map(|c| c + 2.0e-3);
    sp[0] += 3.0e-3;
    plant.set_positions(&sp);
    plant.advance(1.0).unwrap();
    let base = plant.rod_positions();
    let s0 = plant.friction_stats();
    let t0 = Instant::now();
    for k in 0..5000u64 {
        let s = (k as f64 * 1e-3 * std::f64::consts::TAU / 8.0).sin();
        plant.set_positions(&[base[0] + 1.5e-3 * s, base[1], base[2] - 1.5e-3 * s, base[3]]);
        plant.advance(1e-3).unwrap();
        while plant.tracker_sample().is_some() {}
    }
    let el = t0.elapsed().as_secs_f64();
    let s1 = plant.friction_stats();
    println!(
        "n {n}: {:.1} ns per substep ({:.0}x real time), {:.2} solves per step, most {}",
        el / 50_000.0 * 1e9,
        5.0 / el,
        (s1.solves - s0.solves) as f64 / (s1.steps - s0.steps) as f64,
        s1.most_solves
    );
    println!(
        "state (full precision, for comparing builds): rods {:?} curvature {:?} distal \
         tensions {:?}",
        plant.rod_positions(),
        plant.curvature(),
        plant.distal_tensions()
    );
}
