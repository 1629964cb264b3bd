//! The EM tracker: rate, noise level, seeding.
#![allow(
    missing_docs,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing
)]

use firmware_sim::plant::tracker::quat_angle;
use firmware_sim::plant::{Plant, PlantConfig};
use zeroslack_firmware::hal::Motors;

/// A bent, resting plant (so the pose is not the trivial one).
fn bent_plant(cfg: PlantConfig) -> Plant {
    let mut plant = Plant::new(cfg).unwrap();
    plant.set_enabled(true);
    let c = plant.contact_positions();
    let s = plant.config().tendons.slack_mm.map(|v| v * 3e-3);
    plant.set_positions(&std::array::from_fn(|i| {
        c[i] + s[i] + if i == 0 { 3e-3 } else { 0.3e-3 }
    }));
    plant.advance(3.0).unwrap();
    while plant.tracker_sample().is_some() {}
    plant
}

#[test]
fn noise_rms_matches_the_configuration() {
    for (pos_mm, ori_deg) in [(0.5, 0.3), (1.0, 0.1)] {
        let mut cfg = PlantConfig::default();
        cfg.tracker.position_rms_mm = pos_mm;
        cfg.tracker.orientation_rms_deg = ori_deg;
        let mut plant = bent_plant(cfg);
        assert!(plant.bending_angles()[1] > 0.2, "bent toward +x");
        let (mut p2, mut o2, mut n) = (0.0, 0.0, 0usize);
        for _ in 0..100 {
            plant.advance(1.0).unwrap();
            while let Some((s, truth)) = plant.tracker_sample_with_truth() {
                p2 += (0..3)
                    .map(|j| (s.position_m[j] - truth.position[j]).powi(2))
                    .sum::<f64>();
                o2 += quat_angle(s.quaternion, truth.quaternion).powi(2);
                let norm: f64 = s.quaternion.iter().map(|v| v * v).sum();
                assert!((norm - 1.0).abs() < 1e-12);
                n += 1;
            }
        }
        assert!(n >= 3900, "samples {n}");
        let p_rms = (p2 / n as f64).sqrt() * 1e3;
        let o_rms = (o2 / n as f64).sqrt().to_degrees();
        assert!(
            (p_rms / pos_mm - 1.0).abs() < 0.2,
            "position RMS {p_rms} mm"
        );
        assert!(
            (o_rms / ori_deg - 1.0).abs() < 0.2,
            "orientation RMS {o_rms} deg"
        );
    }
}

#[test]
fn samples_arrive_at_the_configured_rate() {
    let mut plant = Plant::default();
    let mut times = Vec::new();
    for _ in 0..10_000 {
        plant.advance(1e-3).unwrap();
        while let Some(s) = plant.tracker_sample() {
            times.push(s.time_s);
        }
    }
    // 10 s at 40 Hz, the first at t = 0 (taken on the first substep).
    assert!((400..=401).contains(&times.len()), "{}", times.len());
    for w in times.windows(2) {
        assert!((w[1] - w[0] - 0.025).abs() < 1.5e-4, "{w:?}");
    }
    // Uncollected samples are kept (up to a bound), then dropped and counted.
    let mut plant = Plant::default();
    plant.advance(60.0).unwrap();
    assert_eq!(plant.tracker_dropped(), 2401 - 1024);
    assert!(plant.tracker_sample().is_some());
}

#[test]
fn seeded_and_reproducible() {
    let run = |seed: u64| {
        let mut cfg = PlantConfig::default();
        cfg.tracker.seed = seed;
        let mut plant = Plant::new(cfg).unwrap();
        plant.advance(0.2).unwrap();
        std::iter::from_fn(|| plant.tracker_sample()).collect::<Vec<_>>()
    };
    assert_eq!(run(1), run(1));
    assert_ne!(run(1), run(2));
}
