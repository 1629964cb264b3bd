//! Every fault kind, each caused physically through the plant (or, for the clear-fault rules
//! in every state, by a sensor fault between the plant and the board), and the rules of
//! `ClearFault`: refused while the cause persists, accepted once it is gone.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod support;

use firmware_sim::sim::SensorFaults;
use support::{TestHost, points, quiet_plant};
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{BoardState as S, EventKind, FaultKind, HostMsg, NackReason};
use zeroslack_firmware::FirmwareConfig;

fn deg(d: f64) -> f64 {
    d.to_radians()
}

/// Runs until the board faults (at most `max` ticks); returns the fault and the state it
/// faulted from.
fn until_fault(host: &mut TestHost, max: u32) -> (FaultKind, S) {
    assert!(
        host.run_until(S::Fault, max),
        "no fault: {:?} {:?}",
        host.state(),
        host.events
    );
    host.run(2);
    let kind = host.sim.firmware().fault().unwrap();
    assert_eq!(host.faults().last(), Some(&kind), "fault event");
    let from = host
        .transitions()
        .iter()
        .rev()
        .find(|(_, to)| *to == S::Fault)
        .map(|(from, _)| *from)
        .unwrap();
    let status = host.get_status();
    assert_eq!((status.state, status.fault), (S::Fault, Some(kind)));
    (kind, from)
}

/// Sends a linear ramp from straight to `target` (rad) over `ms` ticks in one frame of 32
/// points, with the watchdog off (no further frames follow).
fn one_frame_ramp(host: &mut TestHost, target: [f64; 2], ms: u32) {
    let cfg = zeroslack_core::protocol::BoardConfig {
        watchdog_ms: 0,
        ..*host.sim.firmware().board_config()
    };
    host.request(HostMsg::Configure(cfg)).unwrap();
    let step = ms / 31;
    let dur = f64::from(step * 31) / 1000.0;
    let t0 = host.tick() + 5;
    host.batch(points(t0, step, 32, |t| {
        [target[0] * t / dur, target[1] * t / dur]
    }))
    .unwrap();
}

fn engage(host: &mut TestHost) {
    host.run(2);
    host.hello();
    host.request(HostMsg::Engage).unwrap();
}

/// In fault everything but ClearFault, GetStatus and Hello is refused as Faulted.
fn refuses_while_faulted(host: &mut TestHost) {
    for msg in [
        HostMsg::Engage,
        HostMsg::Pretension,
        HostMsg::Hold,
        HostMsg::Stop,
        HostMsg::EndTrajectory,
        HostMsg::Trajectory {
            points: points(host.tick() + 10, 1, 3, |_| [0.0, 0.0]),
        },
    ] {
        assert_eq!(host.request(msg), Err(NackReason::Faulted));
    }
    assert_eq!(host.state(), S::Fault);
}

#[test]
fn a_sticky_rod_guide_on_a_weak_driver_is_a_following_error_cleared_at_once() {
    // Viscous friction of 5000 N*s/m in the rod guides, on drivers limited to 5 N (below
    // the calibration's 10 N limit): the rods creep at 1 mm/s, twenty times slower than the
    // engaging search, and fall behind their setpoints.
    let mut plant = quiet_plant();
    plant.motors.viscous_damping_n_s_per_m = 5000.0;
    plant.motors.force_peak_n = 5.0;
    plant.motors.force_continuous_n = 3.6;
    let mut host = TestHost::with_plant(plant);
    engage(&mut host);
    let (kind, from) = until_fault(&mut host, 2000);
    assert!(matches!(kind, FaultKind::FollowingError { .. }), "{kind:?}");
    assert_eq!(from, S::Engaging);
    refuses_while_faulted(&mut host);
    // The fault holds the rods where they are: the error is gone at once, so the fault
    // clears, to idle (not engaged).
    host.request(HostMsg::ClearFault).unwrap();
    assert_eq!(host.state(), S::Idle);
    assert!(
        host.events
            .iter()
            .any(|(_, e)| *e == EventKind::FaultCleared)
    );
    assert_eq!(host.get_status().fault, None);
}

#[test]
fn a_tendon_binding_in_its_sheath_is_implausible_at_rest() {
    // Tendon 1 (at +y) pays out when bending toward +AP. With Coulomb friction in its sheath
    // beyond the catheter's stated friction range (0.5 N here: the quiet plant's sheath holds
    // a few hundredths of a newton) the tendon stays put while its spool end pays out: at rest
    // the spool side reads slack. The floor starts to take it up, but the travel it needs is
    // more than the stated range can hold slack: the plausibility guard stops the floor and
    // latches, long before the floor's travel is spent.
    let cfg = FirmwareConfig {
        sheath_friction_max_n: 0.5,
        ..FirmwareConfig::default()
    };
    let cal = CatheterParams::default();
    // The travel (m) the stated range can hold slack, with the reading at 0:
    // (F - tmin + tmin) lt / kt * spool_ratio, plus the guard's persistence at the floor's rate.
    let bound = cfg.sheath_friction_max_n * cal.lt[1] / cal.kt[1] * cal.spool_ratio
        + f64::from(cfg.guard_ticks + 1) * cfg.floor_speed_m_per_s / f64::from(cfg.tick_hz);
    for (binding_n, bend_deg) in [(1.5, 20.0), (4.0, 20.0), (4.0, 40.0)] {
        let mut plant = quiet_plant();
        plant.sheath.coulomb_n[1] = binding_n;
        let mut host = TestHost::with(plant, cal, cfg);
        host.ready();
        one_frame_ramp(&mut host, [deg(bend_deg), 0.0], 400);
        host.request(HostMsg::EndTrajectory).unwrap();
        assert!(host.run_until(S::Holding, 1000), "{:?}", host.events);
        let held_at = host.event_ticks(EventKind::StateChanged {
            from: S::Tracking,
            to: S::Holding,
        })[0];
        let tip = host.sim.plant().bending_angles();
        let (kind, from) = until_fault(&mut host, 5000);
        assert_eq!(kind, FaultKind::TensionImplausible { motor: 1 });
        assert_eq!(from, S::Holding);
        let faulted_at = host.event_ticks(EventKind::Fault(kind))[0];
        let floor = host.sim.firmware().tension_floor()[1];
        let moved = host.sim.plant().bending_angles()[0] - tip[0];
        println!(
            "{binding_n} N binding after {bend_deg} deg: TensionImplausible {} ticks after the hold, floor {:.3} mm (bound {:.3} mm), tip moved {:.3} deg",
            faulted_at - held_at,
            floor * 1e3,
            bound * 1e3,
            moved.to_degrees()
        );
        assert!(floor <= bound, "floor {floor} m");
        assert!(floor < cfg.floor_travel_m / 4.0);
        // The friction holds the tendon: the cause persists and the clear is refused.
        host.run(300);
        assert_eq!(
            host.sim.firmware().tension_floor()[1],
            floor,
            "the floor stopped"
        );
        assert_eq!(host.request(HostMsg::ClearFault), Err(NackReason::Faulted));
        assert_eq!(host.state(), S::Fault);
    }
}

#[test]
fn a_binding_within_the_stated_friction_range_is_restored_by_the_floor() {
    // The same 1.5 N binding on a catheter whose stated range covers it (the default 5 N):
    // the slack it holds is friction the floor may take up, and no fault latches.
    let cfg = FirmwareConfig::default();
    let mut plant = quiet_plant();
    plant.sheath.coulomb_n[1] = 1.5;
    let mut host = TestHost::with(plant, CatheterParams::default(), cfg);
    host.ready();
    one_frame_ramp(&mut host, [deg(20.0), 0.0], 400);
    host.request(HostMsg::EndTrajectory).unwrap();
    assert!(host.run_until(S::Holding, 1000), "{:?}", host.events);
    let mut least = f64::INFINITY;
    for _ in 0..5000 {
        host.run(1);
        least = least.min(host.sim.firmware().plausibility_margin()[1]);
    }
    println!(
        "1.5 N binding, 5 N range: floor {:.3} mm, plausibility margin >= {least:.3} N",
        host.sim.firmware().tension_floor()[1] * 1e3
    );
    assert_eq!(host.state(), S::Holding, "{:?}", host.faults());
    assert!(least > 0.0);
}

#[test]
fn sheath_friction_while_moving_is_no_tension_low() {
    // Viscous drag (the default plant's 1100 N*s/m on tendon 1) unloads the spool side of a
    // tendon paying out quickly, below tmin / 2 while it moves; the tension along the
    // sheath stays up, so the board does not fault, and at rest the reading recovers.
    let mut plant = quiet_plant();
    plant.sheath.viscous_n_s_per_m[1] = 1100.0;
    let mut host = TestHost::with_plant(plant);
    host.ready();
    let mut lowest = f64::MAX;
    one_frame_ramp(&mut host, [deg(30.0), 0.0], 310);
    for _ in 0..320 {
        host.run(1);
        lowest = lowest.min(host.sim.plant().proximal_tensions()[1]);
    }
    let half = 0.5 * CatheterParams::<4>::default().tmin;
    assert!(lowest < half, "spool-side tension fell to {lowest} N only");
    assert_eq!(host.state(), S::Holding);
    host.run(1000);
    assert_eq!(host.state(), S::Holding, "{:?}", host.faults());
    assert!(host.sim.plant().proximal_tensions()[1] > half);
}

#[test]
fn tendons_stiffer_than_their_calibration_are_tension_high() {
    // The calibration allows 3 N above a 0.5 N minimum. The tendons are three times stiffer
    // than calibrated: the stretch the controller plans for ~1.5 N above tmin on the pulled
    // tendon takes ~4.5 N.
    let mut plant = quiet_plant();
    for k in plant.tendons.axial_stiffness_n.iter_mut() {
        *k *= 3.0;
    }
    // A section that does not shorten under the load, so the stretch is all the tendons'.
    plant.catheter.axial_stiffness_n = 1e12;
    let cal = CatheterParams {
        tmin: 0.5,
        tmax: 3.0,
        ..CatheterParams::default()
    };
    let mut host = TestHost::with(plant, cal, FirmwareConfig::default());
    host.ready();
    one_frame_ramp(&mut host, [0.0, deg(35.0)], 800);
    let (kind, from) = until_fault(&mut host, 1200);
    assert_eq!(kind, FaultKind::TensionHigh { motor: 0 });
    assert!(matches!(from, S::Tracking | S::Holding), "{from:?}");
    // Latched where the pulled tendon crossed tmax (plant truth at the spool), well before
    // the end of the ramp.
    let t = host.sim.plant().proximal_tensions()[0];
    assert!(t > 2.8, "tension {t} N");
    assert!(host.sim.firmware().target().0[1] < deg(30.0));
}

#[test]
fn a_stroke_shorter_than_the_way_to_the_anchors_is_a_stroke_limit() {
    // The calibration says the stroke is 3 mm; three anchors lie further (3.2 to 4.1 mm).
    let cal = CatheterParams {
        stroke: 3.0e-3,
        ..CatheterParams::default()
    };
    let mut host = TestHost::with(quiet_plant(), cal, FirmwareConfig::default());
    engage(&mut host);
    let (kind, from) = until_fault(&mut host, 1000);
    assert_eq!(kind, FaultKind::StrokeLimit { motor: 0 });
    assert_eq!(from, S::Engaging);
    // Refused at once: no setpoint past 3 mm ever reached the drivers.
    for x in host.sim.plant().rod_positions() {
        assert!(x <= 3.0e-3 + 1e-4, "rod at {x} m");
    }
}

#[test]
fn a_sticky_rod_guide_on_a_strong_driver_is_a_force_limit() {
    // The same sticky guides on drivers that may push 20 N: trying to follow, they push
    // more than the calibration's 10 N limit before they fall 2 mm behind.
    let mut plant = quiet_plant();
    plant.motors.viscous_damping_n_s_per_m = 5000.0;
    plant.motors.force_peak_n = 20.0;
    plant.motors.force_continuous_n = 20.0;
    let mut host = TestHost::with_plant(plant);
    engage(&mut host);
    let (kind, from) = until_fault(&mut host, 2000);
    assert!(matches!(kind, FaultKind::ForceLimit { .. }), "{kind:?}");
    assert_eq!(from, S::Engaging);
}

#[test]
fn an_anchor_beyond_the_engage_travel_is_engage_failed() {
    let mut plant = quiet_plant();
    plant.motors.contact_gap_mm[2] = 30.0;
    let mut host = TestHost::with_plant(plant);
    engage(&mut host);
    let (kind, from) = until_fault(&mut host, 2000);
    assert_eq!(kind, FaultKind::EngageFailed { motor: 2 });
    assert_eq!(from, S::Engaging);
    // 15 mm of travel at 20 mm/s: it gave up after about 0.75 s.
    let engaged_at = host.event_ticks(EventKind::StateChanged {
        from: S::Idle,
        to: S::Engaging,
    })[0];
    let failed_at = host.event_ticks(EventKind::Fault(kind))[0];
    assert!(
        (740..=770).contains(&(failed_at - engaged_at)),
        "{failed_at} {engaged_at}"
    );
    // Nothing persists: cleared to idle, and a retry fails the same way.
    host.request(HostMsg::ClearFault).unwrap();
    assert_eq!(host.state(), S::Idle);
}

#[test]
fn a_tendon_too_slack_to_take_up_in_time_is_pretension_failed() {
    // 20 mm of slack on tendon 3 (60 mm of rod travel at the 3:1 spool) cannot be taken
    // up before the 4 s timeout at the pretension loop's speed.
    let mut plant = quiet_plant();
    plant.tendons.slack_mm[3] = 20.0;
    let fw = FirmwareConfig {
        pretension_timeout_ticks: 4000,
        ..FirmwareConfig::default()
    };
    let mut host = TestHost::with(plant, CatheterParams::default(), fw);
    engage(&mut host);
    let (kind, from) = until_fault(&mut host, 6000);
    assert_eq!(kind, FaultKind::PretensionFailed { motor: 3 });
    assert_eq!(from, S::Pretensioning);
    // Engaged but not taut: the clear leads to stopped, whence Pretension may retry.
    host.request(HostMsg::ClearFault).unwrap();
    assert_eq!(host.state(), S::Stopped);
    assert_eq!(
        host.request(HostMsg::Trajectory {
            points: points(host.tick() + 10, 1, 3, |_| [0.0, 0.0])
        }),
        Err(NackReason::WrongState)
    );
}

/// Brings a fresh board to `state` (quiet plant, default calibration).
fn board_in(state: S) -> TestHost {
    let mut host = TestHost::quiet();
    host.run(2);
    host.hello();
    match state {
        S::Idle => {}
        S::Engaging => {
            host.request(HostMsg::Engage).unwrap();
        }
        S::Pretensioning => {
            host.request(HostMsg::Engage).unwrap();
            assert!(host.run_until(S::Pretensioning, 2000));
            host.run(50);
        }
        S::Ready => host.ready(),
        S::Tracking => {
            host.ready();
            let t0 = host.tick() + 5;
            host.batch(points(t0, 10, 32, |t| [deg(10.0) * t / 0.31, 0.0]))
                .unwrap();
            host.run(20);
        }
        S::Holding => {
            host.ready();
            host.bend_to([deg(10.0), deg(5.0)], 300);
        }
        S::Stopping => {
            host.ready();
            host.bend_to([deg(15.0), 0.0], 300);
            host.request(HostMsg::Stop).unwrap();
            host.run(20);
        }
        S::Stopped => {
            host.ready();
            host.request(HostMsg::Stop).unwrap();
            assert!(host.run_until(S::Stopped, 1200));
        }
        S::Releasing => {
            host.ready();
            host.request(HostMsg::Release).unwrap();
            host.run(20);
        }
        S::Released => {
            host.ready();
            host.request(HostMsg::Release).unwrap();
            assert!(host.run_until(S::Released, 3000));
        }
        S::Boot | S::Fault => unreachable!(),
    }
    assert_eq!(host.state(), state);
    host
}

#[test]
fn every_state_faults_and_clears_only_once_the_cause_is_gone() {
    // A current-sense fault reads 15 N on motor 0's driver (beyond the 10 N limit) in every
    // state the board can be in after boot.
    for (state, after_clear) in [
        (S::Idle, S::Idle),
        (S::Releasing, S::Idle),
        (S::Released, S::Idle),
        (S::Engaging, S::Idle),
        (S::Pretensioning, S::Stopped),
        (S::Ready, S::Holding),
        (S::Tracking, S::Holding),
        (S::Holding, S::Holding),
        (S::Stopping, S::Holding),
        (S::Stopped, S::Holding),
    ] {
        let mut host = board_in(state);
        let mut faults = SensorFaults::default();
        faults.force_offset_n[0] = 15.0;
        host.sim.set_sensor_faults(faults);
        let (kind, from) = until_fault(&mut host, 200);
        assert_eq!(kind, FaultKind::ForceLimit { motor: 0 }, "in {state:?}");
        assert_eq!(from, state);
        // The motors hold where they were.
        let held = host.sim.plant().rod_positions();
        host.run(50);
        for (a, b) in host.sim.plant().rod_positions().iter().zip(held.iter()) {
            assert!((a - b).abs() < 20e-6, "in {state:?}: rod moved {b} -> {a}");
        }
        // While the fault persists the clear is refused, and nothing else is allowed.
        assert_eq!(host.request(HostMsg::ClearFault), Err(NackReason::Faulted));
        assert_eq!(host.state(), S::Fault);
        refuses_while_faulted(&mut host);
        // Once it is gone (and the force filter has settled) the clear is accepted.
        host.sim.set_sensor_faults(SensorFaults::default());
        host.run(100);
        host.request(HostMsg::ClearFault).unwrap();
        assert_eq!(host.state(), after_clear, "cleared from {state:?}");
        // A clear with no fault latched is a no-op.
        host.request(HostMsg::ClearFault).unwrap();
        assert_eq!(host.state(), after_clear);
        if after_clear == S::Holding {
            // Tracking resumes from the target held.
            let held = host.sim.firmware().target().0;
            let t0 = host.tick() + 5;
            host.batch(points(t0, 10, 5, |_| held)).unwrap();
            assert_eq!(host.state(), S::Tracking);
        }
    }
}
