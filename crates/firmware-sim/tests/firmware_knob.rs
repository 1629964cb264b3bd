//! The conventional knob-style drive against zero-slack control on the same plant, through
//! the firmware and the byte protocol: knob drive (each antagonistic pair moved as one, no
//! pretension) leaves a dead zone after every reversal; zero-slack control does not.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod support;

use std::f64::consts::PI;

use support::TestHost;
use zeroslack_core::geometry::angles_from_direction;
use zeroslack_core::protocol::{BoardConfig, BoardState, DriveMode, HostMsg};

const AMPLITUDE: f64 = 60.0 * PI / 180.0;
const PERIOD_S: f64 = 8.0;

fn desired(t: f64) -> f64 {
    AMPLITUDE * (2.0 * PI * t / PERIOD_S).sin()
}

/// Output gain across the middle third of the input on the rising branch that follows the
/// trough at 6 s: measured AP angle change over desired AP angle change, from the tracker.
fn mid_gain(drive: DriveMode) -> f64 {
    let mut host = TestHost::defaults();
    if drive == DriveMode::Knob {
        host.run(2);
        host.hello();
        let cfg = BoardConfig {
            drive,
            ..*host.sim.firmware().board_config()
        };
        host.request(HostMsg::Configure(cfg)).unwrap();
        host.request(HostMsg::Engage).unwrap();
        assert!(host.run_until(BoardState::Ready, 20_000));
    } else {
        host.ready();
    }
    let _ = host.sim.tracker_samples();
    let t0 = f64::from(host.sim.board_tick() + 20) / f64::from(host.sim.tick_hz());
    host.stream(10_000, |t| [desired(t), 0.0]);
    assert!(host.run_until(BoardState::Holding, 1_000));
    let samples: Vec<(f64, f64)> = host
        .sim
        .tracker_samples()
        .iter()
        .map(|s| {
            (
                s.time_s - t0,
                angles_from_direction(s.direction()).unwrap()[0],
            )
        })
        .filter(|(t, _)| (6.0..10.0).contains(t))
        .collect();
    let at = |level: f64| {
        // Output where the rising input crosses `level` (nearest sample).
        let t_cross = 6.0 + PERIOD_S / (2.0 * PI) * (PI / 2.0 + (level / AMPLITUDE).asin());
        samples
            .iter()
            .min_by(|a, b| (a.0 - t_cross).abs().total_cmp(&(b.0 - t_cross).abs()))
            .unwrap()
            .1
    };
    let (lo, hi) = (-AMPLITUDE / 3.0, AMPLITUDE / 3.0);
    (at(hi) - at(lo)) / (hi - lo)
}

#[test]
fn knob_drive_has_a_dead_zone_that_zero_slack_removes() {
    let zero_slack = mid_gain(DriveMode::ZeroSlack);
    let knob = mid_gain(DriveMode::Knob);
    eprintln!(
        "output/input gain across the middle third: zero-slack {zero_slack:.2}, knob {knob:.2}"
    );
    assert!(zero_slack > 0.8, "zero-slack gain {zero_slack}");
    assert!(
        knob < 0.5 * zero_slack,
        "knob gain {knob} vs zero-slack {zero_slack}"
    );
}
