//! Every transition of the board's state machine, firmware against the plant over the byte
//! protocol.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod support;

use firmware_sim::sim::Simulator;
use support::{TestHost, near_tmin, points, quiet_plant};
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{BoardConfig, BoardState as S, EventKind, HostMsg};
use zeroslack_firmware::FirmwareConfig;

fn deg(d: f64) -> f64 {
    d.to_radians()
}

#[test]
fn boots_into_idle_on_the_first_tick() {
    let mut host = TestHost::quiet();
    assert_eq!(host.state(), S::Boot);
    host.run(1);
    assert_eq!(host.state(), S::Idle);
    assert_eq!(host.transitions(), vec![(S::Boot, S::Idle)]);
    // Idle holds the rods where they are (to within the drivers' servo jitter).
    let before = host.sim.plant().rod_positions();
    host.run(50);
    for (a, b) in host.sim.plant().rod_positions().iter().zip(before.iter()) {
        assert!((a - b).abs() < 1e-6, "rod moved from {b} to {a} m");
    }
}

#[test]
fn engages_on_magnetic_contact_then_pretensions_to_tmin() {
    let mut host = TestHost::quiet();
    host.run(2);
    host.hello();
    host.request(HostMsg::Engage).unwrap();
    assert_eq!(host.state(), S::Engaging);
    // Run to the end of engaging: every rod is latched to its anchor at that moment.
    assert!(host.run_until(S::Pretensioning, 2000), "{:?}", host.events);
    assert!(host.sim.plant().latched().iter().all(|l| *l));
    let contact = host.sim.plant().contact_positions();
    let rods = host.sim.plant().rod_positions();
    for (c, r) in contact.iter().zip(rods.iter()) {
        assert!((r - c).abs() < 0.3e-3, "rod {r} m at contact {c} m");
    }
    assert!(host.run_until(S::Ready, 10_000), "{:?}", host.events);
    assert_eq!(
        host.transitions(),
        vec![
            (S::Boot, S::Idle),
            (S::Idle, S::Engaging),
            (S::Engaging, S::Pretensioning),
            (S::Pretensioning, S::Ready),
        ]
    );
    // Zero slack: every tendon carries tmin at the spool (plant truth).
    host.run(20);
    for t in host.sim.plant().proximal_tensions() {
        assert!(near_tmin(t), "tension {t} N after pretension");
    }
    // And the catheter is straight, within what equal spool tensions pull unequally at the
    // tip through sheaths whose friction differs by +-5 %.
    let a = host.sim.plant().bending_angles();
    assert!(a[0].abs() < deg(3.0) && a[1].abs() < deg(3.0), "{a:?}");
}

#[test]
fn pretension_repeats_from_ready() {
    let mut host = TestHost::quiet();
    host.ready();
    host.request(HostMsg::Pretension).unwrap();
    assert_eq!(host.state(), S::Pretensioning);
    assert!(host.run_until(S::Ready, 10_000));
}

#[test]
fn first_batch_starts_tracking_and_the_plant_follows() {
    let mut host = TestHost::quiet();
    host.ready();
    let t0 = host.tick() + 10;
    host.batch(points(t0, 10, 31, |t| [deg(30.0) * t / 0.3, 0.0]))
        .unwrap();
    assert_eq!(host.state(), S::Tracking);
    assert_eq!(host.get_status().state, S::Tracking);
    host.request(HostMsg::EndTrajectory).unwrap();
    assert!(host.run_until(S::Holding, 400));
    host.run(100);
    let a = host.sim.plant().bending_angles();
    assert!(
        (a[0] - deg(30.0)).abs() < deg(5.0),
        "AP {} deg",
        a[0].to_degrees()
    );
}

#[test]
fn hold_stops_following_the_queue() {
    let mut host = TestHost::quiet();
    host.ready();
    let t0 = host.tick() + 10;
    host.batch(points(t0, 10, 32, |t| [deg(40.0) * t / 0.32, 0.0]))
        .unwrap();
    host.run(90);
    host.request(HostMsg::Hold).unwrap();
    assert_eq!(host.state(), S::Holding);
    let (held, _) = host.sim.firmware().target();
    let sp = host.sim.firmware().setpoints();
    host.run(300);
    // The queued rest of the ramp was dropped: the target stays put, and the motors move by
    // no more than the tension floor may add at rest (it restores the spool side's tension).
    assert_eq!(host.sim.firmware().target().0, held);
    let travel = FirmwareConfig::default().floor_travel_m;
    for (now, then) in host.sim.firmware().setpoints().iter().zip(sp.iter()) {
        assert!((now - then).abs() <= travel, "{now} against {then}");
    }
    assert_eq!(host.get_status().queue_depth, 0);
    assert!(
        held[0] > deg(5.0) && held[0] < deg(20.0),
        "held at {held:?}"
    );
    assert!(host.event_ticks(EventKind::Underrun).is_empty());
}

#[test]
fn end_of_trajectory_holds_at_the_last_point_without_an_underrun() {
    let mut host = TestHost::quiet();
    host.ready();
    host.stream(300, |t| [deg(30.0) * (t / 0.3), deg(-10.0) * (t / 0.3)]);
    assert!(host.run_until(S::Holding, 200));
    assert!(host.event_ticks(EventKind::Underrun).is_empty());
    assert!(host.event_ticks(EventKind::WatchdogHold).is_empty());
    let (held, _) = host.sim.firmware().target();
    let last = [deg(30.0) * 299.0 / 300.0, deg(-10.0) * 299.0 / 300.0];
    assert!((held[0] - last[0]).abs() < 1e-6 && (held[1] - last[1]).abs() < 1e-6);
}

#[test]
fn an_underrun_holds_and_reports() {
    let mut host = TestHost::quiet();
    host.ready();
    let t0 = host.tick() + 10;
    let pts = points(t0, 2, 25, |t| [deg(5.0) * t / 0.05, 0.0]);
    let last = pts.last().unwrap().tick;
    host.batch(pts).unwrap();
    assert!(host.run_until(S::Holding, 200));
    // Held at the last point, right after it, with an Underrun event (no watchdog: the
    // stream lasted less than the 100 ms watchdog).
    assert_eq!(host.event_ticks(EventKind::Underrun), vec![last + 1]);
    assert!(host.event_ticks(EventKind::WatchdogHold).is_empty());
    let (held, _) = host.sim.firmware().target();
    assert!((held[0] - deg(5.0) * 48.0 / 50.0).abs() < 1e-6);
}

/// Tracks a sparse 0.64 s ramp sent in one frame, then sends nothing: the watchdog holds
/// `watchdog_ms` after the frame. Returns (tick accepted, tick of WatchdogHold).
fn watchdog_run(watchdog_ms: Option<u16>) -> (u32, u32) {
    let mut host = TestHost::quiet();
    host.ready();
    if let Some(ms) = watchdog_ms {
        let cfg = BoardConfig {
            watchdog_ms: ms,
            ..*host.sim.firmware().board_config()
        };
        host.request(HostMsg::Configure(cfg)).unwrap();
        assert!(host.events.iter().any(|(_, e)| *e == EventKind::Configured));
    }
    let t0 = host.tick() + 5;
    let seq = host.send(&HostMsg::Trajectory {
        points: points(t0, 20, 32, |t| [deg(30.0) * t / 0.64, 0.0]),
    });
    // The frame is read and applied at the next tick.
    let accepted = host.tick();
    host.wait(seq).unwrap();
    assert!(host.run_until(S::Holding, 1000));
    let fired = host.event_ticks(EventKind::WatchdogHold);
    assert_eq!(fired.len(), 1, "{:?}", host.events);
    assert!(host.event_ticks(EventKind::Underrun).is_empty());
    // The queue was still full: the hold came from the watchdog alone.
    assert!(host.sim.firmware().target().0[0] < deg(30.0) * 0.5);
    (accepted, fired[0])
}

#[test]
fn the_watchdog_holds_when_motion_frames_stop() {
    // Default 100 ms: fires at the first tick more than 100 ticks after the frame.
    let (accepted, fired) = watchdog_run(None);
    assert_eq!(fired - accepted, 101);
    let (accepted, fired) = watchdog_run(Some(30));
    assert_eq!(fired - accepted, 31);
    let (accepted, fired) = watchdog_run(Some(250));
    assert_eq!(fired - accepted, 251);
}

#[test]
fn the_watchdog_rests_after_end_of_trajectory_and_can_be_disabled() {
    for (end, watchdog_ms) in [(true, 100), (false, 0)] {
        let mut host = TestHost::quiet();
        host.ready();
        let cfg = BoardConfig {
            watchdog_ms,
            ..*host.sim.firmware().board_config()
        };
        host.request(HostMsg::Configure(cfg)).unwrap();
        let t0 = host.tick() + 5;
        let pts = points(t0, 20, 20, |t| [deg(20.0) * t / 0.4, 0.0]);
        let last = pts.last().unwrap().tick;
        host.batch(pts).unwrap();
        if end {
            host.request(HostMsg::EndTrajectory).unwrap();
        }
        assert!(host.run_until(S::Holding, 1000));
        assert!(host.event_ticks(EventKind::WatchdogHold).is_empty());
        // It ran to the end of the queue.
        assert!(host.tick() >= last);
        let underruns = host.event_ticks(EventKind::Underrun);
        assert_eq!(underruns.is_empty(), end, "{underruns:?}");
    }
}

#[test]
fn holding_resumes_tracking_from_where_it_holds() {
    let mut host = TestHost::quiet();
    host.ready();
    host.bend_to([deg(20.0), 0.0], 600);
    let (held, _) = host.sim.firmware().target();
    let t0 = host.tick() + 50;
    host.batch(points(t0, 10, 32, |t| {
        [deg(20.0) - deg(20.0) * t / 0.31, 0.0]
    }))
    .unwrap();
    assert_eq!(host.state(), S::Tracking);
    // Until the first new point the target moves smoothly from the held angle.
    let mut prev = held;
    for _ in 0..60 {
        host.run(1);
        let (d, _) = host.sim.firmware().target();
        assert!((d[0] - prev[0]).abs() < deg(0.2), "jump {prev:?} -> {d:?}");
        prev = d;
    }
    host.request(HostMsg::EndTrajectory).unwrap();
    assert!(host.run_until(S::Holding, 400));
    assert!(host.sim.firmware().target().0[0].abs() < 1e-6);
    let t = host.transitions();
    assert!(
        t.ends_with(&[(S::Holding, S::Tracking), (S::Tracking, S::Holding)]),
        "{t:?}"
    );
}

/// Stops from `setup`'s state and checks the ramp: no tension step over 20 mN per tick
/// (plant truth, at the spool), stopped straight at tmin within the ramp time.
fn stop_ramps_to_tmin(setup: impl FnOnce(&mut TestHost), from: S) {
    let mut host = TestHost::quiet();
    host.ready();
    setup(&mut host);
    assert_eq!(host.state(), from);
    let mut prev = host.sim.plant().proximal_tensions();
    let start = host.tick();
    let seq = host.send(&HostMsg::Stop);
    let mut saw_stopping = false;
    let mut largest = 0.0f64;
    for _ in 0..1500 {
        host.run(1);
        saw_stopping |= host.state() == S::Stopping;
        let t = host.sim.plant().proximal_tensions();
        for (a, b) in t.iter().zip(prev.iter()) {
            largest = largest.max((a - b).abs());
        }
        prev = t;
        if host.state() == S::Stopped {
            break;
        }
    }
    host.wait(seq).unwrap();
    assert!(saw_stopping);
    assert_eq!(host.state(), S::Stopped, "{:?}", host.events);
    let took = host.tick() - start;
    assert!((995..=1010).contains(&took), "ramp took {took} ticks");
    assert!(largest < 0.02, "tension step {largest} N in one tick");
    host.run(100);
    for t in host.sim.plant().proximal_tensions() {
        assert!(near_tmin(t), "tension {t} N when stopped");
    }
    let a = host.sim.plant().bending_angles();
    assert!(a[0].abs() < deg(3.0) && a[1].abs() < deg(3.0), "{a:?}");
    let t = host.transitions();
    assert!(
        t.ends_with(&[(from, S::Stopping), (S::Stopping, S::Stopped)]),
        "{t:?}"
    );
    // Stopped keeps the tendons taut; Pretension makes it ready again.
    host.request(HostMsg::Pretension).unwrap();
    assert!(host.run_until(S::Ready, 10_000));
}

#[test]
fn stop_from_ready_ramps_to_tmin() {
    stop_ramps_to_tmin(|_| {}, S::Ready);
}

#[test]
fn stop_from_holding_ramps_to_tmin() {
    stop_ramps_to_tmin(|h| h.bend_to([deg(35.0), deg(-20.0)], 800), S::Holding);
}

#[test]
fn stop_from_tracking_ramps_to_tmin() {
    stop_ramps_to_tmin(
        |h| {
            let t0 = h.tick() + 5;
            h.batch(points(t0, 10, 32, |t| [deg(-30.0) * t / 0.31, 0.0]))
                .unwrap();
            // Within the watchdog's 100 ms.
            h.run(90);
        },
        S::Tracking,
    );
}

#[test]
fn stop_before_engaging_stops_in_place_and_engage_still_works() {
    let mut host = TestHost::quiet();
    host.run(2);
    host.hello();
    host.request(HostMsg::Stop).unwrap();
    assert_eq!(host.state(), S::Stopped);
    host.request(HostMsg::Engage).unwrap();
    assert!(host.run_until(S::Ready, 12_000));
}

#[test]
fn stop_while_pretensioning_keeps_the_contacts() {
    let mut host = TestHost::quiet();
    host.run(2);
    host.hello();
    host.request(HostMsg::Engage).unwrap();
    assert!(host.run_until(S::Pretensioning, 2000));
    host.run(100);
    host.request(HostMsg::Stop).unwrap();
    assert_eq!(host.state(), S::Stopped);
    // Engaged already: engaging again is refused, pretensioning resumes.
    assert_eq!(
        host.request(HostMsg::Engage),
        Err(zeroslack_core::protocol::NackReason::WrongState)
    );
    host.request(HostMsg::Pretension).unwrap();
    assert!(host.run_until(S::Ready, 10_000));
}

#[test]
fn simulators_with_the_same_inputs_agree() {
    // The in-process simulator is deterministic: the same bytes give the same run.
    let run = || {
        let sim = Simulator::new(
            quiet_plant(),
            CatheterParams::default(),
            zeroslack_firmware::FirmwareConfig::default(),
        )
        .unwrap();
        let mut host = TestHost::new(sim);
        host.ready();
        host.bend_to([deg(10.0), deg(5.0)], 100);
        (host.tick(), host.sim.plant().rod_positions())
    };
    assert_eq!(run(), run());
}

/// Pretensioning again goes back to the taut positions this engagement found: under the
/// default plant's sheath friction a second search would take the bend the last motion left
/// (the loop's half-width at a straight command) for straight, each cycle adding its residue
/// to the next. Eight cycles of the paper's 60 degree sinusoid, stop and pretension leave
/// every motor's zero where it was and the bend at rest where the first cycle left it.
#[test]
fn pretensioning_again_keeps_the_engagements_zero_through_bend_stop_cycles() {
    let mut plant = firmware_sim::plant::PlantConfig::default();
    plant.drift.friction_rms = 0.0;
    plant.drift.stiffness_rms = 0.0;
    plant.drift.friction_wear_per_m = 0.0;
    let mut host = TestHost::with_plant(plant);
    host.ready();
    let zero = *host.sim.firmware().offsets().unwrap();
    let mut rest = Vec::new();
    for _ in 0..8 {
        host.stream(8_000, |t| {
            [deg(60.0) * (std::f64::consts::TAU * t / 8.0).sin(), 0.0]
        });
        assert!(host.run_until(S::Holding, 2_000), "{:?}", host.events);
        rest.push(host.sim.plant().bending_angles()[0].to_degrees());
        host.request(HostMsg::Stop).unwrap();
        assert!(host.run_until(S::Stopped, 10_000), "{:?}", host.events);
        host.request(HostMsg::Pretension).unwrap();
        assert!(host.run_until(S::Ready, 10_000), "{:?}", host.events);
        assert_eq!(*host.sim.firmware().offsets().unwrap(), zero);
    }
    println!("bend at rest after each cycle (deg): {rest:.3?}");
    // The residue is the loop's, a few degrees, the same every cycle (it settles as the
    // sheath's friction state does); searching again it grew by about 1 degree a cycle.
    assert!(rest[0].abs() > 1.0, "{rest:?}");
    for r in &rest {
        assert!((r - rest[0]).abs() < 0.3, "{rest:?}");
    }
}
