//! What a successful run leaves behind, on the plant as it is: the board holds (not faulted)
//! and the next host runs. After the paper's sinusoid the sheath's friction leaves the spool
//! side of the tendons paid out last relaxed below `tmin / 2` while the tension toward the tip
//! stays up; the firmware's tension floor pulls the spool side back to `tmin` without moving
//! the tip. A reading that is not slack (here: a force sensor reading 3 N low) is still
//! caught, by the plausibility guard on the floor (its reading is below what the encoder
//! travel allows).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use firmware_sim::plant::PlantConfig;
use firmware_sim::sim::{SensorFaults, Simulator};
use host_cli::board::{Board, InProcess};
use host_cli::experiment::{Plan, per_tick, prepare};
use zeroslack_core::geometry::Axis;
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{BoardState, DriveMode, FaultKind};
use zeroslack_firmware::FirmwareConfig;

fn board(fw: FirmwareConfig) -> Board<InProcess> {
    let cal = CatheterParams::<4>::default();
    let sim = Simulator::new(PlantConfig::default(), cal, fw).unwrap();
    let mut b = Board::connect(InProcess::new(sim)).unwrap();
    prepare(&mut b, &cal, DriveMode::ZeroSlack).unwrap();
    b
}

/// The paper's sinusoid on `axis`, streamed to its end; the board then holds.
fn sinusoid(b: &mut Board<InProcess>, axis: Axis) {
    sinusoid_cut(b, axis, usize::MAX);
}

#[derive(Debug, Default)]
struct Rest {
    /// Lowest spool-side tension estimate (N) from `after_ms` on.
    min_tension_after: f64,
    /// Largest tension-floor correction (m).
    max_floor_m: f64,
    /// Largest change of the plant's bending angles (rad) since the hold began.
    max_drift_rad: f64,
    /// Lowest tip-side (distal) tension of the plant (N).
    min_distal_n: f64,
    /// Smallest margin of the tension floor's plausibility guard (N).
    min_margin_n: f64,
    /// The first fault, if one latched.
    fault: Option<FaultKind>,
}

/// Lets `ms` of board time pass at rest, watching the board and the plant.
fn rest(b: &mut Board<InProcess>, ms: u32, after_ms: u32) -> Rest {
    let start = b.transport().sim().plant().bending_angles();
    let mut r = Rest {
        min_tension_after: f64::INFINITY,
        min_distal_n: f64::INFINITY,
        min_margin_n: f64::INFINITY,
        ..Rest::default()
    };
    for i in 0..ms {
        b.pump().unwrap();
        b.inbox.telemetry.clear();
        b.inbox.events.clear();
        let sim = b.transport().sim();
        let fw = sim.firmware();
        if let Some(f) = fw.fault() {
            r.fault = Some(f);
            return r;
        }
        if i >= after_ms {
            for t in &fw.status().tension_n {
                r.min_tension_after = r.min_tension_after.min(f64::from(*t));
            }
        }
        for m in fw.plausibility_margin() {
            r.min_margin_n = r.min_margin_n.min(m);
        }
        for c in fw.tension_floor() {
            r.max_floor_m = r.max_floor_m.max(c);
        }
        let a = sim.plant().bending_angles();
        r.max_drift_rad = r
            .max_drift_rad
            .max((a[0] - start[0]).abs().max((a[1] - start[1]).abs()));
        for t in sim.plant().distal_tensions() {
            r.min_distal_n = r.min_distal_n.min(t);
        }
    }
    r
}

#[test]
fn after_the_papers_sinusoid_the_board_holds_and_the_next_run_starts() {
    let fw = FirmwareConfig::default();
    let cal = CatheterParams::<4>::default();
    let mut b = board(fw);
    for axis in [Axis::Ap, Axis::Rl] {
        sinusoid(&mut b, axis);
        // Five seconds at rest, ten times the guard's allowance.
        let r = rest(&mut b, 5_000, fw.tension_low_ticks);
        println!(
            "{axis:?}: at rest, spool-side tensions >= {:.3} N after {} ms, tension floor <= {:.3} mm, tip moved <= {:.3} deg, tip-side tensions >= {:.3} N",
            r.min_tension_after,
            fw.tension_low_ticks,
            r.max_floor_m * 1e3,
            r.max_drift_rad.to_degrees(),
            r.min_distal_n
        );
        println!("{axis:?}: plausibility margin >= {:.3} N", r.min_margin_n);
        assert_eq!(r.fault, None, "{axis:?}: {r:?}");
        assert_eq!(b.state(), Some(BoardState::Holding));
        // The floor restored the spool side (within the guard's tmin/2 and near tmin), within
        // its bounded travel, without moving the tip: the sheath did not slip.
        assert!(r.min_tension_after >= 0.5 * cal.tmin, "{axis:?}: {r:?}");
        assert!(
            r.max_floor_m <= fw.floor_travel_m + 1e-12,
            "{axis:?}: {r:?}"
        );
        assert!(r.max_drift_rad.to_degrees() < 1.0, "{axis:?}: {r:?}");
        // The next run prepares from here (the calibration reloads: the catheter is straight).
        prepare(&mut b, &cal, DriveMode::ZeroSlack).unwrap();
    }
}

#[test]
fn without_the_floor_the_guard_would_trip_on_friction_and_with_it_still_trips_on_slack() {
    // Floor off: what the board did before (printed: the plant decides whether it trips).
    let off = FirmwareConfig {
        floor_travel_m: 0.0,
        ..FirmwareConfig::default()
    };
    let mut b = board(off);
    sinusoid(&mut b, Axis::Ap);
    let r = rest(&mut b, 3_000, off.tension_low_ticks);
    println!("tension floor off: after the sinusoid at rest: {r:?}");

    // Floor on, a motor force sensor reading 3 N low at rest (9 N of tension, beyond the
    // sheath's friction range): the reading is below what the encoder travel allows, so the
    // floor does not pull and the plausibility guard latches at once.
    let on = FirmwareConfig::default();
    let mut b = board(on);
    let mut faults = SensorFaults::default();
    faults.force_offset_n[2] = -3.0;
    b.transport_mut().sim_mut().set_sensor_faults(faults);
    let r = rest(&mut b, 5_000, 0);
    println!(
        "a sensor reading 3 N low at rest: floor {:.3} mm, tip moved {:.3} deg before {:?}",
        r.max_floor_m * 1e3,
        r.max_drift_rad.to_degrees(),
        r.fault
    );
    assert_eq!(
        r.fault,
        Some(FaultKind::TensionImplausible { motor: 2 }),
        "{r:?}"
    );
    assert!(r.max_drift_rad.to_degrees() < 0.1, "{r:?}");
    assert_eq!(b.transport().sim().firmware().tension_floor(), [0.0; 4]);

    // A sensor reading 1 N low (3 N of tension), inside the sheath's friction range: it looks
    // like slack the sheath holds, and the floor restores it, but never by more travel than
    // the range can hold slack, F lt / kt * spool_ratio (plus the guard's persistence).
    let cal = CatheterParams::<4>::default();
    let mut b = board(on);
    let mut faults = SensorFaults::default();
    faults.force_offset_n[2] = -1.0;
    b.transport_mut().sim_mut().set_sensor_faults(faults);
    let r = rest(&mut b, 5_000, 0);
    let bound = on.sheath_friction_max_n * cal.lt[2] / cal.kt[2] * cal.spool_ratio
        + f64::from(on.guard_ticks + 1) * on.floor_speed_m_per_s / f64::from(on.tick_hz);
    println!(
        "a sensor reading 1 N low at rest: floor {:.3} mm (bound {:.3} mm), tip moved {:.3} deg, {:?}",
        r.max_floor_m * 1e3,
        bound * 1e3,
        r.max_drift_rad.to_degrees(),
        r.fault
    );
    assert!(r.max_floor_m <= bound, "{r:?}");
}

/// The paper's sinusoid on `axis` cut off after `ticks` of it (a host that dies mid-motion):
/// the board holds the last point it got, moving at up to the sinusoid's peak rate.
fn sinusoid_cut(b: &mut Board<InProcess>, axis: Axis, ticks: usize) {
    let plan = Plan::default();
    let targets = per_tick(&plan.sinusoid(axis).unwrap(), b.tick_hz());
    let lead = b.stream_lead(plan.lead_ticks);
    b.stream(&targets[..ticks.min(targets.len())], lead, |b| {
        b.inbox.telemetry.clear();
        b.inbox.events.clear();
        true
    })
    .unwrap();
    b.wait_for(BoardState::Holding, 5_000).unwrap();
}

#[test]
fn a_host_lost_mid_motion_leaves_the_board_holding_within_the_floors_travel() {
    // Cut at every second of the first period (after the 2 s ease): the board holds the last
    // point while moving at up to the sinusoid's peak rate; the sheath holds the tendon being
    // paid out while its spool side goes slack. The floor takes the slack up within its
    // travel, the guard stays quiet, and the tip does not move: the spool side is pulled only
    // up to tmin, inside the band the sticking sheath holds.
    let fw = FirmwareConfig::default();
    let cal = CatheterParams::<4>::default();
    let mut most_floor = 0f64;
    let mut most_drift = 0f64;
    let mut least_margin = f64::INFINITY;
    for k in 2..=10 {
        let mut b = board(fw);
        sinusoid_cut(&mut b, Axis::Ap, k * 1000);
        let restore_ms = (fw.floor_travel_m / fw.floor_speed_m_per_s * 1e3) as u32;
        let r = rest(&mut b, 3_000, restore_ms + fw.tension_low_ticks);
        assert_eq!(r.fault, None, "cut after {k} s: {r:?}");
        assert_eq!(b.state(), Some(BoardState::Holding));
        assert!(
            r.min_tension_after >= 0.5 * cal.tmin,
            "cut after {k} s: {r:?}"
        );
        assert!(
            r.max_floor_m <= fw.floor_travel_m + 1e-12,
            "cut after {k} s: {r:?}"
        );
        assert!(r.max_drift_rad.to_degrees() < 1.0, "cut after {k} s: {r:?}");
        least_margin = least_margin.min(r.min_margin_n);
        most_floor = most_floor.max(r.max_floor_m);
        most_drift = most_drift.max(r.max_drift_rad);
    }
    println!(
        "cut mid-motion at 2..=10 s: tension floor <= {:.3} mm of {:.3} mm, tip moved <= {:.3} deg, plausibility margin >= {:.3} N of {:.1} N",
        most_floor * 1e3,
        fw.floor_travel_m * 1e3,
        most_drift.to_degrees(),
        least_margin,
        fw.sheath_friction_max_n
    );
}
