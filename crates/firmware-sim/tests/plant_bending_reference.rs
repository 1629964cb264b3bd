//! The per-step model of the bending section against the reference Cosserat-rod solve
//! (Rucker and Webster 2011, with lumen friction, gravity, axial compression and torsion), on
//! the default section (plant-file values: stiffening, lumen friction, unequal stiffnesses, the
//! default layout), at the same base tensions and friction directions.
//!
//! Measured (`cargo test -p firmware-sim --test plant_bending_reference -- --nocapture` prints
//! the table):
//!
//! | pose (base tensions)             | angle  | tip mm  | tip deg |
//! | -------------------------------- | ------ | ------- | ------- |
//! | straight, pretensioned, gravity  |    4.3 |   0.064 |   0.023 |
//! | AP +40 deg                       |   45.4 |   0.023 |   0.002 |
//! | AP +40 deg, gravity              |   48.3 |   0.071 |   0.012 |
//! | AP -40 deg, gravity              |   39.8 |   0.033 |   0.019 |
//! | RL +40 deg                       |   47.6 |   0.024 |   0.002 |
//! | RL +40 deg, gravity              |   47.7 |   0.054 |   0.006 |
//! | combined 60 deg                  |   75.0 |   0.049 |   0.006 |
//! | combined 60 deg, gravity         |   76.3 |   0.073 |   0.067 |
//! | RL +140 deg, gravity             |  139.2 |   0.162 |   0.271 |
//! | AP -140 deg, gravity             |  128.1 |   0.082 |   0.022 |
//!
//! ("angle" is the reference's tip angle; gravity is the default `[0, -9.81, 0]`, so AP bends
//! in the vertical plane and RL out of it.) Worst: 0.16 mm and 0.27 degrees, at the largest
//! bend out of the vertical plane. Without the gravity twist `uz = G_z / GJ` in the step model
//! that pose differed by 1.6 mm and 2.5 degrees; with a torsionally rigid reference every pose
//! agrees within 0.09 mm and 0.023 degrees.
//!
//! The differences left come from the 4 segments' midpoint rule (the curvature varies along
//! the section under gravity and friction; a uniform bend is exact) and the tendons' torsion
//! and lateral tangent, which the step model drops. The bounds asserted below are these figures
//! with a margin.
#![allow(
    missing_docs,
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing
)]

use firmware_sim::plant::PlantConfig;
use firmware_sim::plant::catheter::{Bending, Section, cosserat};
use firmware_sim::plant::lanes::Lanes;

struct Pose {
    name: &'static str,
    tensions: [f64; 4],
    gravity: bool,
}

const POSES: [Pose; 10] = [
    Pose {
        name: "straight, pretensioned",
        tensions: [0.5; 4],
        gravity: true,
    },
    Pose {
        name: "AP +40 deg",
        tensions: [0.5, 0.5, 0.5, 2.5],
        gravity: false,
    },
    Pose {
        name: "AP +40 deg, gravity",
        tensions: [0.5, 0.5, 0.5, 2.5],
        gravity: true,
    },
    Pose {
        name: "AP -40 deg, gravity",
        tensions: [0.5, 2.5, 0.5, 0.5],
        gravity: true,
    },
    Pose {
        name: "RL +40 deg",
        tensions: [2.5, 0.5, 0.5, 0.5],
        gravity: false,
    },
    Pose {
        name: "RL +40 deg, gravity",
        tensions: [2.5, 0.5, 0.5, 0.5],
        gravity: true,
    },
    Pose {
        name: "combined 60 deg",
        tensions: [3.0, 0.5, 0.5, 3.0],
        gravity: false,
    },
    Pose {
        name: "combined 60 deg, gravity",
        tensions: [3.0, 0.5, 0.5, 3.0],
        gravity: true,
    },
    Pose {
        name: "RL +140 deg, gravity",
        tensions: [8.0, 0.5, 0.5, 0.5],
        gravity: true,
    },
    Pose {
        name: "AP -140 deg, gravity",
        tensions: [0.5, 8.0, 0.5, 0.5],
        gravity: true,
    },
];

/// Pulled tendons slide toward the motor (-1), the others toward the tip (+1).
fn directions(t: [f64; 4]) -> [f64; 4] {
    t.map(|v| if v > 0.5 { -1.0 } else { 1.0 })
}

#[test]
fn step_model_against_the_cosserat_reference() {
    let base = PlantConfig::default().catheter;
    let mut rows = Vec::new();
    let (mut worst_mm, mut worst_deg) = (0.0_f64, 0.0_f64);
    for pose in &POSES {
        let mut c = base.clone();
        if !pose.gravity {
            c.gravity_m_per_s2 = [0.0; 3];
        }
        let sec = Section::from_config(&c);
        let lambda = directions(pose.tensions);
        let reference =
            cosserat::solve(&sec, pose.tensions, lambda, cosserat::DEFAULT_STEPS).unwrap();
        let mut b = Bending::new(sec, Lanes::splat(2.0e4), [6300.0; 4]);
        b.settle_for_tensions(pose.tensions, lambda).unwrap();
        let tip = b.tip_pose();
        let dp = tip
            .position
            .iter()
            .zip(reference.tip.position.iter())
            .map(|(a, r)| (a - r).powi(2))
            .sum::<f64>()
            .sqrt()
            * 1e3;
        let cos = tip
            .direction
            .iter()
            .zip(reference.tip.direction.iter())
            .map(|(a, r)| a * r)
            .sum::<f64>();
        let da = cos.clamp(-1.0, 1.0).acos().to_degrees();
        let angle = reference.tip.bending_angle.to_degrees();
        rows.push(format!(
            "//! | {:<32} | {:>6.1} | {:>7.3} | {:>7.3} |",
            pose.name, angle, dp, da
        ));
        if !pose.gravity {
            // A bend without gravity varies along the section only by the lumen friction.
            assert!(dp < 0.06 && da < 0.01, "{}: {dp} mm, {da} deg", pose.name);
        }
        worst_mm = worst_mm.max(dp);
        worst_deg = worst_deg.max(da);
    }
    println!("//! | pose (base tensions)             | angle  | tip mm  | tip deg |");
    println!("//! | -------------------------------- | ------ | ------- | ------- |");
    for r in &rows {
        println!("{r}");
    }
    println!("worst: {worst_mm:.3} mm, {worst_deg:.3} deg");
    assert!(
        worst_mm < 0.25 && worst_deg < 0.4,
        "{worst_mm} mm, {worst_deg} deg"
    );
}

/// The reference itself converges: doubling its RK4 steps moves the tip by less than 1e-9 m
/// (RK4 is fourth order).
#[test]
fn cosserat_converges_with_its_steps() {
    let sec = Section::from_config(&PlantConfig::default().catheter);
    let t = [6.0, 0.5, 0.5, 3.0];
    let l = directions(t);
    let a = cosserat::solve(&sec, t, l, cosserat::DEFAULT_STEPS).unwrap();
    let b = cosserat::solve(&sec, t, l, 2 * cosserat::DEFAULT_STEPS).unwrap();
    let d = a
        .tip
        .position
        .iter()
        .zip(b.tip.position.iter())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(d < 1e-9, "{d}");
    assert!(a.tip.bending_angle > 1.0);
}
