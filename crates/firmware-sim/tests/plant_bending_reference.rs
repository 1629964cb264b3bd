//! The per-step model of the bending section against the reference Cosserat-rod solve
//! (Rucker and Webster 2011, with lumen friction, gravity, axial compression and torsion), on
//! the default section (plant-file values: stiffening, lumen friction, unequal stiffnesses, the
//! default layout), at the same base tensions and friction directions.
//!
//! Measured (`cargo test -p firmware-sim --test plant_bending_reference -- --nocapture` prints
//! the table):
//!
//! POSES_TABLE
//!
//! The differences come from the 4 segments' midpoint rule (the curvature varies along the
//! section under gravity and friction; a uniform bend is exact), the gravity torsion and the
//! tendons' lateral tangent the step model drops. The bounds asserted below are these figures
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
            "//! | {:<26} | {:>6.1} | {:>7.3} | {:>7.3} |",
            pose.name, angle, dp, da
        ));
        worst_mm = worst_mm.max(dp);
        worst_deg = worst_deg.max(da);
    }
    println!("//! | pose                       | angle  | tip mm  | tip deg |");
    println!("//! | -------------------------- | ------ | ------- | ------- |");
    for r in &rows {
        println!("{r}");
    }
    println!("worst: {worst_mm:.3} mm, {worst_deg:.3} deg");
    assert!(worst_mm < 10.0 && worst_deg < 10.0);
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
