//! The firmware against the plant: engage, pretension and track over the byte protocol.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod support;

use support::TestHost;
use zeroslack_core::protocol::BoardState;

#[test]
fn engages_pretensions_and_tracks_a_sinusoid() {
    let mut host = TestHost::defaults();
    host.ready();
    // Every tendon taut near tmin.
    let tension = host.telemetry.last().unwrap().tension_n.clone();
    for t in &tension {
        assert!(
            support::near_tmin(f64::from(*t)),
            "tension {t} after pretension"
        );
    }
    let amp = 40f64.to_radians();
    host.stream(8000, |t| {
        [amp * (2.0 * std::f64::consts::PI * t / 4.0).sin(), 0.0]
    });
    assert!(
        host.run_until(BoardState::Holding, 2000),
        "{:?}",
        host.state()
    );
    let samples = host.sim.tracker_samples();
    assert!(samples.len() > 300, "{} tracker samples", samples.len());
    // The plant followed: the tip moved to both sides by more than 15 degrees.
    let ap: Vec<f64> = samples
        .iter()
        .map(|s| zeroslack_core::geometry::angles_from_direction(s.direction()).unwrap()[0])
        .collect();
    let max = ap.iter().cloned().fold(f64::MIN, f64::max).to_degrees();
    let min = ap.iter().cloned().fold(f64::MAX, f64::min).to_degrees();
    eprintln!("AP range {min:.1} .. {max:.1} deg");
    // By less than the commanded 40 degrees: the sheath's friction and gravity's droop.
    assert!(max > 15.0 && min < -15.0);
    assert!(
        !host
            .events
            .iter()
            .any(|(_, e)| matches!(e, zeroslack_core::protocol::EventKind::Underrun))
    );
}
