//! Hand-checkable cases of the plant: statics against the linear model without friction,
//! slack, limits, contact, the 3:1 spool and the substep API.
#![allow(
    missing_docs,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing
)]

use firmware_sim::plant::{Plant, PlantConfig, PlantError};
use zeroslack_core::model::Model;
use zeroslack_firmware::hal::Motors;

/// The default plant without friction (sheath and lumens), stiffening, gravity, axial
/// compression, slack or sensor noise.
fn ideal() -> PlantConfig {
    let mut c = PlantConfig::default();
    c.catheter.lumen_friction_coefficient = [0.0; 4];
    c.catheter.gravity_m_per_s2 = [0.0; 3];
    c.catheter.axial_stiffness_n = 1e12;
    c.sheath.friction_coefficient = [0.0; 4];
    c.sheath.coulomb_n = [0.0; 4];
    c.sheath.viscous_n_s_per_m = [0.0; 4];
    c.catheter.stiffening_per_rad2 = 0.0;
    c.tendons.slack_mm = [0.0; 4];
    c.motors.force_noise_n = 0.0;
    c
}

/// Rods moved to contact + `ratio * y` (m of tendon) and left to settle.
fn hold(plant: &mut Plant, y: [f64; 4], seconds: f64) {
    plant.set_enabled(true);
    let c = plant.contact_positions();
    let r = plant.config().spools.ratio;
    // Come close at full speed, creep to contact so the magnets latch without a jerk on the
    // tendon, then pull.
    plant.set_positions(&c.map(|v| v - 3e-3));
    plant.advance(0.5).unwrap();
    for k in 1..=640 {
        // 3.2 mm at 5 mm/s.
        let d = -3e-3 + 3.2e-3 * f64::from(k) / 640.0;
        plant.set_positions(&c.map(|v| v + d));
        plant.advance(1e-3).unwrap();
    }
    plant.advance(0.3).unwrap();
    plant.set_positions(&std::array::from_fn(|i| c[i] + r * y[i]));
    plant.advance(seconds).unwrap();
}

#[test]
fn frictionless_statics_match_the_linear_model() {
    let cfg = ideal();
    let truth = Model::new(cfg.true_catheter_params()).unwrap();
    for tau in [
        [2.0, 0.8, 0.5, 1.5],
        [0.5, 0.5, 0.5, 0.5],
        [0.6, 3.0, 0.7, 0.6],
    ] {
        let y = truth.tendon_displacement(&tau).unwrap();
        let mut plant = Plant::new(cfg.clone()).unwrap();
        hold(&mut plant, y, 1.5);
        // Compare with the model at the tendon displacements the rods actually reached.
        let y_actual = plant.tendon_proximal_displacements();
        let q_model = truth.forward(&y_actual).unwrap();
        let q = plant.curvature();
        for (a, b) in q.iter().zip(q_model.iter()) {
            assert!(
                (a - b).abs() < 2e-3 * q_model[0].abs().max(q_model[1].abs()).max(1.0),
                "{q:?} vs {q_model:?}"
            );
        }
        // Tensions: uniform along each tendon and equal to G^-1 y.
        let distal = plant.distal_tensions();
        let proximal = plant.proximal_tensions();
        for i in 0..4 {
            assert!(
                (distal[i] - tau[i]).abs() < 0.02,
                "tendon {i}: {distal:?} vs {tau:?}"
            );
            for t in plant.segment_tensions(i).unwrap() {
                assert!(
                    (t - distal[i]).abs() < 2e-3,
                    "tendon {i}: {t} vs {}",
                    distal[i]
                );
            }
        }
        // The spool: tension = 3 x the driver's force at rest.
        let f = plant.driver_forces();
        for i in 0..4 {
            assert!(
                (3.0 * f[i] - proximal[i]).abs() < 0.01,
                "{f:?} {proximal:?}"
            );
        }
    }
}

#[test]
fn slack_tendons_carry_nothing_and_tension_is_never_negative() {
    let mut cfg = PlantConfig::default();
    cfg.motors.force_noise_n = 0.0;
    let slack = cfg.tendons.slack_mm.map(|v| v * 1e-3);
    // Without gravity: a drooping section stretches its upper tendon by ~0.08 mm.
    cfg.catheter.gravity_m_per_s2 = [0.0; 3];
    let mut plant = Plant::new(cfg).unwrap();
    // Pull each tendon by 80 % of its slack: nothing is taut.
    hold(&mut plant, slack.map(|s| 0.8 * s), 1.0);
    assert_eq!(plant.latched(), [true; 4]);
    assert_eq!(plant.proximal_tensions(), [0.0; 4]);
    assert_eq!(plant.distal_tensions(), [0.0; 4]);
    assert!(plant.bending_angles().iter().all(|a| a.abs() < 1e-9));
    assert!(plant.driver_forces().iter().all(|f| f.abs() < 0.01));
    // Pulling past the slack makes tension; paying out again never makes it negative.
    let c = plant.contact_positions();
    let mut min: f64 = 0.0;
    let mut max: f64 = 0.0;
    for k in 0..4000 {
        let t = k as f64 * 1e-3;
        let sp: [f64; 4] = std::array::from_fn(|i| {
            c[i] + 3.0 * (slack[i] + 0.6e-3 * (t * (1.0 + i as f64)).sin())
        });
        plant.set_positions(&sp);
        plant.advance(1e-3).unwrap();
        for i in 0..4 {
            for v in plant.segment_tensions(i).unwrap() {
                min = min.min(v);
                max = max.max(v);
            }
        }
    }
    assert!(min >= 0.0);
    assert!(max > 1.0, "the sweep must load the tendons");
}

#[test]
fn stroke_limits_hold() {
    let mut cfg = PlantConfig::default();
    // Slack beyond the stroke: the rods never meet any load.
    cfg.tendons.slack_mm = [100.0; 4];
    let mut plant = Plant::new(cfg).unwrap();
    plant.set_enabled(true);
    plant.set_positions(&[0.2, 0.09, f64::NAN, -0.05]);
    let mut max: f64 = 0.0;
    let mut min: f64 = 1.0;
    for _ in 0..500 {
        plant.advance(1e-3).unwrap();
        for x in plant.rod_positions() {
            max = max.max(x);
            min = min.min(x);
        }
    }
    let x = plant.rod_positions();
    assert!(max <= 0.080 && min >= 0.0);
    assert!(
        (x[0] - 0.080).abs() < 1e-5 && (x[1] - 0.080).abs() < 1e-5,
        "{x:?}"
    );
    assert!(x[2].abs() < 1e-6, "a NaN setpoint is ignored");
    assert!(x[3].abs() < 1e-6);
    // Encoder readings are multiples of the resolution.
    for p in plant.positions() {
        let n = p / 1e-6;
        assert!((n - n.round()).abs() < 1e-6);
    }
}

#[test]
fn force_limits_hold_peak_then_continuous() {
    let mut cfg = PlantConfig::default();
    cfg.motors.thermal_time_constant_s = 0.5;
    cfg.motors.force_noise_n = 0.0;
    let mut plant = Plant::new(cfg).unwrap();
    hold(&mut plant, [0.0; 4], 0.1);
    // Ask for 20 mm past contact: far more than the motors can pull.
    let c = plant.contact_positions();
    plant.set_positions(&c.map(|v| v + 20e-3));
    let mut peak: f64 = 0.0;
    for _ in 0..300 {
        plant.advance(1e-3).unwrap();
        for f in plant.driver_forces() {
            peak = peak.max(f.abs());
        }
    }
    assert!(peak <= 10.0 + 1e-12 && peak > 9.0, "peak {peak}");
    plant.advance(3.0).unwrap();
    for (f, t) in plant.driver_forces().iter().zip(plant.proximal_tensions()) {
        assert!(f.abs() <= 3.6 + 1e-12, "continuous limit: {f}");
        assert!(t <= 3.0 * 3.6 + 0.05, "tension {t}");
    }
}

#[test]
fn magnetic_contact_shows_in_force_and_position() {
    let mut cfg = PlantConfig::default();
    cfg.motors.force_noise_n = 0.0;
    let mut plant = Plant::new(cfg).unwrap();
    plant.set_enabled(true);
    let contact = plant.contact_positions();
    let mut sp = plant.positions();
    let mut min_force = [0.0_f64; 4];
    let mut latched_at = [None; 4];
    // 2 mm/s for 8 s: past every contact gap (at most 13.1 mm from the start, 16 mm travel).
    for _ in 0..8000 {
        for s in sp.iter_mut() {
            *s += 2e-3 * 1e-3; // 2 mm/s
        }
        plant.set_positions(&sp);
        plant.advance(1e-3).unwrap();
        let f = plant.forces();
        let x = plant.rod_positions();
        for i in 0..4 {
            if latched_at[i].is_none() {
                min_force[i] = min_force[i].min(f[i]);
                if plant.latched()[i] {
                    latched_at[i] = Some(x[i]);
                }
            }
        }
    }
    for i in 0..4 {
        // The driver holds the rod back against the attraction: its force dips toward -0.8 N.
        assert!(min_force[i] < -0.4, "motor {i}: {}", min_force[i]);
        let at = latched_at[i].expect("latched");
        assert!(
            (at - contact[i]).abs() < 0.05e-3,
            "motor {i}: {at} vs {}",
            contact[i]
        );
    }
    // Past contact the tendon is slack for a while (no load), then pulls back.
    let f = plant.forces();
    assert!(
        f.iter().all(|v| *v > 0.0),
        "tendons loaded by the end: {f:?}"
    );
}

#[test]
fn disabled_drivers_hold_no_force() {
    let mut cfg = PlantConfig::default();
    cfg.motors.force_noise_n = 0.0;
    let mut plant = Plant::new(cfg).unwrap();
    {
        let mut port = plant.motor_port();
        port.set_positions(&[0.01; 4]);
        port.set_enabled(false);
    }
    plant.advance(0.1).unwrap();
    assert_eq!(plant.forces(), [0.0; 4]);
    // Nothing holds the rods: the magnets' far field draws them slowly toward contact.
    let drifted = plant.rod_positions();
    assert!(drifted.iter().all(|x| *x > 0.0 && *x < 1e-3), "{drifted:?}");
    // Enabling holds the present position.
    plant.motor_port().set_enabled(true);
    let at = plant.rod_positions();
    plant.advance(0.2).unwrap();
    for (x, a) in plant.rod_positions().iter().zip(at.iter()) {
        assert!((x - a).abs() < 20e-6, "{x} vs {a}");
    }
}

#[test]
fn substep_api() {
    let mut plant = Plant::default();
    assert_eq!(plant.substep_s(), 1e-4);
    assert!(matches!(plant.step(2e-4), Err(PlantError::Step { .. })));
    assert!(plant.step(f64::NAN).is_err());
    assert!(plant.step(0.0).is_err());
    assert!(plant.advance(-1.0).is_err());
    assert!(plant.advance(f64::INFINITY).is_err());
    assert_eq!(plant.substeps(), 0);
    plant.step(1e-4).unwrap();
    plant.step(0.5e-4).unwrap();
    plant.advance(1e-3).unwrap();
    assert_eq!(plant.substeps(), 12);
    assert!((plant.time_s() - 1.15e-3).abs() < 1e-15);
    plant.advance(0.0).unwrap();
    assert_eq!(plant.substeps(), 12);
}

#[test]
fn force_readings_are_noisy_but_reproducible() {
    let mut a = Plant::default();
    let mut b = Plant::default();
    a.advance(0.01).unwrap();
    b.advance(0.01).unwrap();
    assert_eq!(a.forces(), b.forces());
    assert_eq!(a.forces(), a.forces(), "two reads in one substep agree");
    let mut sum2 = 0.0;
    let n = 4000;
    for _ in 0..n {
        a.advance(1e-4).unwrap();
        sum2 += a.forces().iter().map(|f| f * f).sum::<f64>();
    }
    let rms = (sum2 / (4 * n) as f64).sqrt();
    assert!((rms - 0.01).abs() < 0.002, "force noise RMS {rms}");
}
