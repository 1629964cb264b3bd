//! The paper's experiment against the in-process simulator, through the real byte protocol.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::sync::atomic::AtomicBool;

use firmware_sim::plant::PlantConfig;
use firmware_sim::sim::Simulator;
use host_cli::board::{Board, InProcess};
use host_cli::experiment::{self, Plan};
use host_cli::log::LogWriter;
use zeroslack_core::geometry::Axis;
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::DriveMode;
use zeroslack_firmware::FirmwareConfig;

mod common;

#[test]
fn compensation_reduces_the_errors_in_process() {
    let cal = CatheterParams::default();
    let sim = Simulator::new(PlantConfig::default(), cal, FirmwareConfig::default()).unwrap();
    let mut board = Board::connect(InProcess::new(sim)).unwrap();
    experiment::prepare(&mut board, &cal, DriveMode::ZeroSlack).unwrap();
    let plan = Plan {
        trials: 1,
        axes: vec![Axis::Ap],
        ..Plan::default()
    };
    let path = std::env::temp_dir().join(format!("zs-e2e-{}.mcap", std::process::id()));
    let mut log = LogWriter::create(&path).unwrap();
    let stop = AtomicBool::new(false);
    let out = experiment::run(&mut board, &plan, &cal, &mut log, &mut |_, _| {}, &stop).unwrap();
    log.finish().unwrap();
    let t = &out.table;
    eprintln!(
        "no comp {:.2} mm {:.2} deg; comp {:.2} mm {:.2} deg; reduction {:.1}% {:.1}%; width {:.1} deg; sim {:.1} s wall {:.2} s",
        t.no_comp.position_mae_mm,
        t.no_comp.angle_mae_deg,
        t.comp.position_mae_mm,
        t.comp.angle_mae_deg,
        t.reduction_pct.position,
        t.reduction_pct.angle,
        t.hysteresis_width_deg,
        out.simulated_s,
        out.wall_s
    );
    assert!(t.reduction_pct.angle >= 30.0);
    assert!(t.reduction_pct.position >= 20.0);
    common::python_check(&[&path]);
    let _ = std::fs::remove_file(&path);
}
