//! Telemetry decimation and field selection: the board sends one frame every
//! `telemetry_every_ticks` ticks carrying only the selected per-motor fields, and goes back to
//! every field when asked.
#![allow(clippy::unwrap_used, clippy::indexing_slicing)]

mod support;

use support::TestHost;
use zeroslack_core::protocol::{BoardConfig, HostMsg, TelemetryFields};

fn configure(host: &mut TestHost, every: u16, fields: TelemetryFields) {
    let cfg = BoardConfig {
        telemetry_every_ticks: every,
        telemetry_fields: fields,
        ..*host.sim.firmware().board_config()
    };
    host.request(HostMsg::Configure(cfg)).unwrap();
    host.telemetry.clear();
}

#[test]
fn decimated_telemetry_carries_the_selected_fields_only() {
    let mut host = TestHost::quiet();
    host.ready();
    configure(&mut host, 7, TelemetryFields::ANGLES);
    host.run(700);
    host.pump();
    let ticks: Vec<u32> = host.telemetry.iter().map(|t| t.tick).collect();
    assert!(
        (99..=101).contains(&ticks.len()),
        "{} frames in 700 ticks",
        ticks.len()
    );
    assert!(ticks.windows(2).all(|w| w[1] - w[0] == 7), "{ticks:?}");
    for t in &host.telemetry {
        assert!(t.motor_setpoint_m.is_empty() && t.motor_pos_m.is_empty());
        assert!(t.motor_force_n.is_empty() && t.tension_n.is_empty());
    }

    let only_tension = TelemetryFields {
        tension: true,
        ..TelemetryFields::ANGLES
    };
    configure(&mut host, 1, only_tension);
    host.run(10);
    host.pump();
    assert!(host.telemetry.len() >= 10);
    for t in &host.telemetry {
        assert_eq!(t.tension_n.len(), 4);
        assert!(t.motor_pos_m.is_empty());
        // Ready: every tendon near tmin, so the sent tensions are the board's, not zeros.
        assert!(t.tension_n.iter().all(|&v| v > 0.0), "{:?}", t.tension_n);
    }

    configure(&mut host, 1, TelemetryFields::ALL);
    host.run(5);
    host.pump();
    let last = host.telemetry.last().unwrap();
    assert_eq!(
        [
            last.motor_setpoint_m.len(),
            last.motor_pos_m.len(),
            last.motor_force_n.len(),
            last.tension_n.len()
        ],
        [4; 4]
    );
}
