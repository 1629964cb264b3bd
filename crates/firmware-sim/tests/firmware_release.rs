//! The separable manipulator on the simulator: `Release` retracts the rods and forgets the
//! catheter, the bench detaches it and attaches another (only with the rods retracted), and
//! the board engages the new one where its own anchors are; engaging with no catheter faults
//! within the engage travel.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod support;

use firmware_sim::plant::{AttachError, FAN_LOCK_M, FrontConfig, PlantConfig};
use support::{TestHost, quiet_plant};
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{BoardState as S, FaultKind, HostMsg, NackReason};
use zeroslack_firmware::FirmwareConfig;

/// Catheter B: the quiet plant's catheter with other contact gaps, more slack, a stiffer
/// bending section, and id 2 (A, the quiet plant's own, has id 1).
fn catheter_b() -> FrontConfig {
    let mut p = quiet_plant();
    p.front.id = Some(2);
    p.motors.contact_gap_mm = [13.6, 12.9, 14.2, 13.4];
    p.tendons.slack_mm = [0.55, 0.45, 0.65, 0.5];
    p.catheter.kb_nm2 = [2.3e-4, 2.2e-4];
    FrontConfig::of(&p)
}

fn plant_a() -> PlantConfig {
    let mut p = quiet_plant();
    p.front.id = Some(1);
    p
}

fn released(host: &mut TestHost) {
    host.request(HostMsg::Release).expect("release");
    assert!(
        host.run_until(S::Released, 3_000),
        "not released: {:?} {:?}",
        host.state(),
        host.events
    );
}

/// Sends `Release` (expecting `WrongState`) to `host` and `GetStatus` to a twin of it, runs
/// both on: the rods of the refused one move exactly as the twin's (nothing moved for it).
fn refused_and_nothing_moves(host: &mut TestHost) {
    let mut twin = host.clone();
    let state = host.state();
    assert_eq!(host.request(HostMsg::Release), Err(NackReason::WrongState));
    twin.request(HostMsg::GetStatus).unwrap();
    assert_eq!(host.tick(), twin.tick());
    for _ in 0..30 {
        host.run(1);
        twin.run(1);
        assert_eq!(
            host.sim.firmware().setpoints(),
            twin.sim.firmware().setpoints()
        );
        assert_eq!(
            host.sim.plant().rod_positions(),
            twin.sim.plant().rod_positions()
        );
    }
    assert_eq!(host.state(), twin.state());
    assert_ne!(host.state(), S::Releasing, "was {state:?}");
}

fn max_abs(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn release_retracts_every_rod_off_its_anchor_and_forgets_the_zero() {
    let mut host = TestHost::with_plant(plant_a());
    host.ready();
    assert!(host.sim.firmware().offsets().is_some());
    assert!(host.sim.plant().latched().iter().all(|&l| l));
    released(&mut host);
    let plant = host.sim.plant();
    for (i, x) in plant.rod_positions().iter().enumerate() {
        assert!(*x <= FAN_LOCK_M, "rod {i} at {x} m");
    }
    assert_eq!(
        plant.latched(),
        [false; 4],
        "the anchors stay in the fan lock"
    );
    for t in plant.proximal_tensions() {
        assert!(t.abs() < 1e-6, "tension {t} N after release");
    }
    assert!(host.sim.firmware().offsets().is_none());
    assert_eq!(host.faults(), vec![]);
    // Released: only Engage leads on.
    assert_eq!(
        host.request(HostMsg::Pretension),
        Err(NackReason::WrongState)
    );
    assert_eq!(host.request(HostMsg::Hold), Err(NackReason::WrongState));
    let status = host.get_status();
    assert_eq!(status.state, S::Released);
    assert!(status.catheter_attached);
    assert_eq!(status.catheter_id, Some(1));
    // The same catheter engages again, at the same contacts.
    host.request(HostMsg::Engage).unwrap();
    assert!(host.run_until(S::Ready, 20_000), "{:?}", host.events);
    assert_eq!(host.faults(), vec![]);
}

#[test]
fn release_is_refused_while_bent_or_moving_and_nothing_moves() {
    let mut host = TestHost::with_plant(plant_a());
    host.ready();
    host.bend_to([0.4, 0.0], 400);
    assert_eq!(host.state(), S::Holding);
    refused_and_nothing_moves(&mut host);
    assert_eq!(host.state(), S::Holding);
    // While tracking back to straight: refused, the trajectory goes on.
    host.stream_open(600, |t| [0.4 * (1.0 - (t / 0.5).min(1.0)), 0.0]);
    assert_eq!(host.state(), S::Tracking);
    refused_and_nothing_moves(&mut host);
    assert_eq!(host.state(), S::Tracking);
    host.request(HostMsg::EndTrajectory).unwrap();
    assert!(host.run_until(S::Holding, 1_000));
    assert!(host.sim.firmware().offsets().is_some(), "still engaged");
    // Straight again: accepted.
    released(&mut host);
    assert_eq!(host.faults(), vec![]);
}

#[test]
fn another_catheter_is_engaged_at_its_own_anchors_and_reports_its_id() {
    let mut host = TestHost::with_plant(plant_a());
    host.ready();
    let contact_a = host.sim.plant().contact_positions();
    released(&mut host);
    let a = host.sim.detach_catheter().unwrap();
    assert_eq!(a.id(), Some(1));
    assert!(!host.get_status().catheter_attached);
    let b = catheter_b();
    host.sim.attach_catheter(&b).unwrap();
    let status = host.get_status();
    assert!(status.catheter_attached);
    assert_eq!(status.catheter_id, Some(2));
    host.request(HostMsg::Engage).unwrap();
    assert!(host.run_until(S::Ready, 20_000), "{:?}", host.events);
    assert_eq!(host.faults(), vec![]);
    let contact_b = host.sim.plant().contact_positions();
    let want: [f64; 4] = b.contact_gap_mm.map(|g| g * 1e-3);
    assert!(max_abs(&contact_b, &want) < 1e-12);
    assert!(max_abs(&contact_a, &contact_b) > 1e-3);
    // The board's zeros moved with the anchors: each offset lies past B's contact by its
    // slack (taken up by pretensioning) and well apart from A's, within half the stretch the
    // calibration gives the tendon at tmin (the sheath's friction holds part of it).
    let off = *host.sim.firmware().offsets().unwrap();
    let cal = CatheterParams::<4>::default();
    for i in 0..4 {
        let slack = b.tendons.slack_mm[i] * 1e-3 * 3.0;
        let stretch = cal.tmin * cal.lt[i] / cal.kt[i] * cal.spool_ratio;
        let from_contact = off[i] - contact_b[i];
        assert!(
            (from_contact - slack).abs() < 0.2e-3 + 0.5 * stretch,
            "motor {i}: zero {} mm past contact, slack {} mm of rod",
            from_contact * 1e3,
            slack * 1e3
        );
    }
    // And B tracks.
    host.bend_to([0.3, -0.2], 400);
    assert_eq!(host.faults(), vec![]);
}

#[test]
fn engaging_with_no_catheter_faults_within_the_engage_travel() {
    let mut host = TestHost::with_plant(plant_a());
    host.ready();
    released(&mut host);
    host.sim.detach_catheter().unwrap();
    host.request(HostMsg::Engage).unwrap();
    let mut furthest: f64 = 0.0;
    for _ in 0..5_000 {
        host.run(1);
        furthest = host
            .sim
            .plant()
            .rod_positions()
            .iter()
            .fold(furthest, |m, x| m.max(*x));
        if host.state() == S::Fault {
            break;
        }
    }
    assert_eq!(host.state(), S::Fault);
    assert!(matches!(
        host.faults().as_slice(),
        [FaultKind::EngageFailed { .. }]
    ));
    let travel = FirmwareConfig::default().engage_travel_m;
    let stroke = PlantConfig::default().motors.stroke_mm * 1e-3;
    assert!(
        furthest < travel + 0.5e-3 && furthest < 0.25 * stroke,
        "rods went to {furthest} m"
    );
    // Held there (to within the drivers' servo settling): no run on to the end stop.
    let held = host.sim.plant().rod_positions();
    host.run(200);
    let moved = max_abs(&host.sim.plant().rod_positions(), &held);
    assert!(moved < 50e-6, "moved {moved} m");
    // The rods are forward: the fan lock refuses a catheter.
    let err = host.sim.attach_catheter(&catheter_b()).unwrap_err();
    assert!(matches!(err, AttachError::RodForward { .. }), "{err}");
    assert!(!host.sim.plant().attached(), "nothing attached");
    // Cleared, released, the rods back: B attaches and engages.
    host.request(HostMsg::ClearFault).unwrap();
    assert_eq!(host.state(), S::Idle);
    released(&mut host);
    host.sim.attach_catheter(&catheter_b()).unwrap();
    host.request(HostMsg::Engage).unwrap();
    assert!(host.run_until(S::Ready, 20_000), "{:?}", host.events);
}

#[test]
fn the_fan_lock_refuses_detaching_or_attaching_with_a_rod_forward() {
    let mut host = TestHost::with_plant(plant_a());
    host.ready();
    let before = host.sim.plant().rod_positions();
    let err = host.sim.detach_catheter().unwrap_err();
    assert!(
        matches!(err, AttachError::RodForward { motor: 0, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("Release"), "{err}");
    assert!(host.sim.plant().attached());
    assert_eq!(
        host.sim.attach_catheter(&catheter_b()).unwrap_err(),
        AttachError::Occupied
    );
    host.run(100);
    assert_eq!(host.state(), S::Ready, "{:?}", host.events);
    assert_eq!(host.faults(), vec![]);
    let moved = max_abs(&host.sim.plant().rod_positions(), &before);
    assert!(moved < 50e-6, "moved {moved} m");
}

#[test]
fn a_catheter_file_holds_only_the_front_portion() {
    let ok = "[front]\nid = 7\n[motors]\ncontact_gap_mm = [13.0, 13.0, 13.0, 13.0]\n\
              [tendons]\nslack_mm = [0.5, 0.5, 0.5, 0.5]\n";
    let f = FrontConfig::from_toml_str(ok, "b.toml").unwrap();
    assert_eq!(f.id(), Some(7));
    assert_eq!(f.contact_gap_mm, [13.0; 4]);
    let back = "[motors]\nstroke_mm = 60.0\n";
    let e = FrontConfig::from_toml_str(back, "b.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("b.toml") && e.contains("motors"), "{e}");
    let spools = "[spools]\nratio = 2.0\n";
    let e = FrontConfig::from_toml_str(spools, "b.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("spools"), "{e}");
    let bad = "[tendons]\nslack_mm = [0.5, -0.5, 0.5, 0.5]\n";
    let e = FrontConfig::from_toml_str(bad, "b.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("b.toml") && e.contains("tendons.slack_mm"),
        "{e}"
    );
}
