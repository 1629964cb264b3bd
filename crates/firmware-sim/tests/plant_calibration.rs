//! Calibration of the default plant against the paper's experiment (see `plant_support`):
//! zero-slack control with the controller's default calibration, after pretensioning to
//! `tmin`, following a 60 degree, 8 s sinusoid for two cycles on AP and on RL.
//!
//! - the input/output loop is about 20 degrees wide (largest vertical gap between the rising
//!   and falling branches at the same input, from the noiseless angle at 1 kHz, virgin curve
//!   excluded; the mean gap over the middle half of the input range is reported too) and has
//!   no dead zone;
//! - the paper's +-10 degree directional compensation cuts the angle MAE by >= 30 % and the tip
//!   position MAE by >= 20 % (MAE from the EM tracker's samples, as in the paper);
//! - a knob-style drive of the same plant shows a dead zone.
//!
//! `cargo test -p firmware-sim --test plant_calibration -- --nocapture` prints the figures.
#![allow(
    missing_docs,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing
)]

mod plant_support;

use firmware_sim::plant::PlantConfig;
use plant_support::{DEG, run_knob, run_zero_slack};
use zeroslack_core::compensate::CompensatorConfig;
use zeroslack_core::geometry::Axis;

const AMPLITUDE: f64 = 60.0 * DEG;

#[test]
fn zero_slack_loop_is_about_20_degrees_and_compensation_helps() {
    for axis in [Axis::Ap, Axis::Rl] {
        let none = run_zero_slack(PlantConfig::default(), axis, CompensatorConfig::None);
        let comp = run_zero_slack(PlantConfig::default(), axis, CompensatorConfig::paper());
        let (width_max, width_mid) = none.loop_width(AMPLITUDE);
        let dead = none.dead_zone(AMPLITUDE);
        let (a0, a1) = (none.angle_mae() / DEG, comp.angle_mae() / DEG);
        let (p0, p1) = (none.position_mae() * 1e3, comp.position_mae() * 1e3);
        let (ra, rp) = (100.0 * (1.0 - a1 / a0), 100.0 * (1.0 - p1 / p0));
        println!(
            "{axis:?}: loop width {:.1} deg (largest gap), {:.1} deg (mean, middle half); \
             dead zone {:.1} deg; angle MAE {a0:.2} -> {a1:.2} deg ({ra:.1} %); \
             position MAE {p0:.2} -> {p1:.2} mm ({rp:.1} %); {} tracker samples; \
             proximal tension below tmin/2 {:.0} % of the time",
            width_max / DEG,
            width_mid / DEG,
            dead / DEG,
            none.obs.len(),
            100.0 * none.low_tension_fraction,
        );
        assert!(none.obs.len() > 600, "two cycles of 8 s at 40 Hz");
        assert!(
            (16.0..=24.0).contains(&(width_max / DEG)),
            "{axis:?} width {}",
            width_max / DEG
        );
        assert!(
            (14.0..=24.0).contains(&(width_mid / DEG)),
            "{axis:?} mid width {}",
            width_mid / DEG
        );
        assert!(dead < 2.0 * DEG, "{axis:?} dead zone {}", dead / DEG);
        // The paper's ballpark: 6.11 deg and 4.80 mm without compensation.
        assert!((4.0..=9.0).contains(&a0), "{axis:?} angle MAE {a0}");
        assert!((3.0..=7.0).contains(&p0), "{axis:?} position MAE {p0}");
        assert!(ra >= 30.0, "{axis:?} angle MAE reduction {ra}");
        assert!(rp >= 20.0, "{axis:?} position MAE reduction {rp}");
        // Compensation narrows the loop.
        assert!(comp.loop_width(AMPLITUDE).1 < 0.5 * width_mid);
        // The motors stay within their continuous force.
        assert!(none.max_force < 3.6 && comp.max_force < 3.6);
    }
}

#[test]
fn knob_drive_has_a_dead_zone_on_the_same_plant() {
    for axis in [Axis::Ap, Axis::Rl] {
        let knob = run_knob(PlantConfig::default(), axis);
        let zs = run_zero_slack(PlantConfig::default(), axis, CompensatorConfig::None);
        let (dk, dz) = (knob.dead_zone(AMPLITUDE), zs.dead_zone(AMPLITUDE));
        println!(
            "{axis:?}: dead zone knob {:.1} deg, zero-slack {:.1} deg; knob angle MAE {:.2} deg",
            dk / DEG,
            dz / DEG,
            knob.angle_mae() / DEG
        );
        assert!(dk >= 8.0 * DEG, "{axis:?} knob dead zone {}", dk / DEG);
        assert!(dz < 2.0 * DEG);
        assert!(knob.angle_mae() > zs.angle_mae());
    }
}

#[test]
fn without_friction_the_loop_closes() {
    // The hysteresis comes from the sheaths: remove their friction and the loop is gone.
    let mut cfg = PlantConfig::default();
    cfg.sheath.friction_coefficient = [0.0; 4];
    cfg.sheath.coulomb_n = [0.0; 4];
    cfg.sheath.viscous_n_s_per_m = [0.0; 4];
    let run = run_zero_slack(cfg, Axis::Ap, CompensatorConfig::None);
    let (width_max, _) = run.loop_width(AMPLITUDE);
    println!("frictionless: loop width {:.2} deg", width_max / DEG);
    assert!(width_max < 2.0 * DEG, "{}", width_max / DEG);
}

#[test]
fn solving_the_quasi_static_parts_every_substep_changes_nothing_visible() {
    let mut every = PlantConfig::default();
    every.sim.quasi_static_every = 1;
    let a = run_zero_slack(every, Axis::Ap, CompensatorConfig::None);
    let b = run_zero_slack(PlantConfig::default(), Axis::Ap, CompensatorConfig::None);
    let (wa, wb) = (a.loop_width(AMPLITUDE).0, b.loop_width(AMPLITUDE).0);
    println!(
        "every substep: width {:.2} deg, MAE {:.3} deg; default: {:.2} deg, {:.3} deg",
        wa / DEG,
        a.angle_mae() / DEG,
        wb / DEG,
        b.angle_mae() / DEG
    );
    assert!((wa - wb).abs() < 0.5 * DEG);
    assert!((a.angle_mae() - b.angle_mae()).abs() < 0.02 * a.angle_mae());
}
