//! Every nack reason the board can give, over the byte protocol, and that a refused message
//! changes nothing: a twin board that never got the refused frame moves identically.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod support;

use support::{TestHost, points, quiet_plant};
use zeroslack_core::compensate::CompensatorConfig;
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{
    BoardConfig, BoardMsg, BoardState as S, FrameDecoder, HostMsg, MAX_BEND_RATE_RAD_PER_S,
    NackReason, PROTOCOL_VERSION, SCHEMA_HASH, TrajPoint, WireCalibration, encode_frame,
};
use zeroslack_firmware::{FEASIBILITY_CHECKS_PER_TICK, FirmwareConfig, QUEUE_CAPACITY};

fn deg(d: f64) -> f64 {
    d.to_radians()
}

fn pt(tick: u32, ap: f64, rl: f64) -> TrajPoint {
    TrajPoint {
        tick,
        ap_rad: ap as f32,
        rl_rad: rl as f32,
    }
}

fn batch(pts: &[TrajPoint]) -> HostMsg {
    HostMsg::Trajectory {
        points: heapless::Vec::from_slice(pts).unwrap(),
    }
}

/// Sends `msg` to `host` and expects `reason`; a twin copy of the board that never got the
/// frame must then move exactly as `host` does for `ticks` ticks (same setpoints, same
/// plant, same state, same queue).
fn refused_changes_nothing(host: &mut TestHost, msg: HostMsg, reason: NackReason, ticks: u32) {
    let mut twin = host.clone();
    let nacks = host.get_status().counters.nacks;
    twin.get_status();
    assert_eq!(host.request(msg.clone()), Err(reason), "{msg:?}");
    twin.run(1);
    // Both have now run the same ticks.
    let lag = host.tick() - twin.tick();
    twin.run(lag);
    assert_eq!(host.tick(), twin.tick());
    for _ in 0..ticks {
        assert_eq!(host.state(), twin.state());
        assert_eq!(
            host.sim.firmware().setpoints(),
            twin.sim.firmware().setpoints()
        );
        assert_eq!(
            host.sim.firmware().queue_depth(),
            twin.sim.firmware().queue_depth()
        );
        assert_eq!(
            host.sim.plant().rod_positions(),
            twin.sim.plant().rod_positions()
        );
        host.run(1);
        twin.run(1);
    }
    // Counted.
    assert!(host.get_status().counters.nacks > nacks);
}

fn ready() -> TestHost {
    let mut host = TestHost::quiet();
    host.ready();
    host
}

/// A board tracking a slow ramp (20 deg over 0.62 s, points every 20 ticks), watchdog off.
fn tracking() -> TestHost {
    tracking_with(quiet_plant())
}

fn tracking_with(plant: firmware_sim::plant::PlantConfig) -> TestHost {
    let mut host = TestHost::with_plant(plant);
    host.ready();
    let cfg = BoardConfig {
        watchdog_ms: 0,
        ..*host.sim.firmware().board_config()
    };
    host.request(HostMsg::Configure(cfg)).unwrap();
    let t0 = host.tick() + 5;
    host.batch(points(t0, 20, 32, |t| [deg(20.0) * t / 0.62, 0.0]))
        .unwrap();
    host.run(50);
    assert_eq!(host.state(), S::Tracking);
    host
}

#[test]
fn non_finite_targets_are_refused_without_motion() {
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let mut host = ready();
        // 0.1 rad in 50 ms: within the rate limit.
        let t = host.tick() + 50;
        let msg = batch(&[pt(t, 0.1, 0.0), pt(t + 5, bad, 0.0), pt(t + 10, 0.1, 0.0)]);
        refused_changes_nothing(&mut host, msg, NackReason::NonFiniteTarget, 100);
        assert_eq!(host.state(), S::Ready);
        let mut host = tracking();
        let t = host.tick() + 700;
        let msg = batch(&[pt(t, 0.0, bad)]);
        refused_changes_nothing(&mut host, msg, NackReason::NonFiniteTarget, 100);
    }
}

/// A point past the envelope is accepted (the envelope is checked after queueing, with the
/// allocation) and the board holds before it moves toward it.
#[test]
fn targets_past_the_envelope_are_held_before_motion() {
    // 170 degrees in AP; then 120 + 120 degrees combined (past 160).
    for (ap, rl) in [(170.0, 0.0), (0.0, -170.0), (120.0, 120.0)] {
        let mut host = ready();
        let t = host.tick() + 10;
        // 300 ms ahead: within the bend-rate limit from the straight target at rest;
        // checked in the tick the batch arrives.
        let msg = batch(&[pt(t + 300, deg(ap), deg(rl))]);
        held_without_motion(&mut host, msg, 50);
    }
}

/// Sends `msg` (accepted; one point, checked in the tick it arrives) to `host` at rest: it
/// must hold at once, and move exactly as a twin copy of the board that never got the frame
/// for `ticks` ticks (same target, setpoints, plant).
fn held_without_motion(host: &mut TestHost, msg: HostMsg, ticks: u32) {
    let mut twin = host.clone();
    assert_eq!(host.request(msg.clone()), Ok(()), "{msg:?}");
    twin.run(host.tick() - twin.tick());
    for _ in 0..ticks {
        assert_eq!(host.state(), S::Holding);
        assert_eq!(host.sim.firmware().target(), twin.sim.firmware().target());
        assert_eq!(
            host.sim.firmware().setpoints(),
            twin.sim.firmware().setpoints()
        );
        assert_eq!(host.sim.firmware().queue_depth(), 0);
        assert_eq!(
            host.sim.plant().rod_positions(),
            twin.sim.plant().rod_positions()
        );
        host.run(1);
        twin.run(1);
    }
}

/// A point with no feasible allocation is accepted (the allocation is checked after
/// queueing, a few points a tick) and the board holds before it moves toward it.
#[test]
fn infeasible_targets_are_held_before_motion() {
    // Tensions: with tmax = 1.5 N above tmin, a 60 degree bend needs more than tmax (tmin
    // plus Kb kappa / r, about 2.9 N more).
    let cal = CatheterParams {
        tmax: CatheterParams::<4>::default().tmin + 1.5,
        ..CatheterParams::default()
    };
    let mut host = TestHost::with(quiet_plant(), cal, FirmwareConfig::default());
    host.ready();
    // 150 ms ahead: within the bend-rate limit from the straight target at rest.
    let t = host.tick() + 150;
    held_without_motion(&mut host, batch(&[pt(t, 0.0, deg(60.0))]), 50);
    // Stroke: with motor 1's anchor 3 mm from its retracted end, a 90 degree AP bend (which
    // pays out 1.2 mm of tendon per radian, ~5.6 mm of rod at the 3:1 spool) would take its
    // rod past the end of its stroke. Behind 31 feasible points at the ramp's end, the
    // infeasible one is checked within 16 ticks of the batch's arrival, long before it is due.
    let mut plant = quiet_plant();
    plant.motors.contact_gap_mm[1] = 3.0;
    let mut host = tracking_with(plant);
    let last = host.sim.firmware().queue().iter().last().unwrap().tick;
    let end = deg(20.0);
    let mut pts: Vec<TrajPoint> = (1..=31).map(|k| pt(last + 2 * k, end, 0.0)).collect();
    let due = last + 62 + 150;
    pts.push(pt(due, deg(90.0), 0.0));
    let sent = host.tick();
    assert_eq!(host.request(batch(&pts)), Ok(()));
    let checks = 32usize.div_ceil(FEASIBILITY_CHECKS_PER_TICK) as u32;
    while host.state() == S::Tracking && host.tick() <= sent + checks + 2 {
        host.run(1);
    }
    assert_eq!(host.state(), S::Holding);
    assert!(host.tick() <= sent + checks + 2 && host.tick() < due);
    let held = host.sim.firmware().target().0[0];
    assert!(held <= end + 1e-6, "held at {} deg", held.to_degrees());
}

#[test]
fn a_batch_past_the_queue_room_is_refused_whole() {
    let mut host = ready();
    let cfg = BoardConfig {
        watchdog_ms: 0,
        ..*host.sim.firmware().board_config()
    };
    host.request(HostMsg::Configure(cfg)).unwrap();
    // Points 100 ticks apart: nothing leaves the queue while it fills.
    let mut t = host.tick() + 500;
    let mut sent = 0;
    while sent < QUEUE_CAPACITY {
        let pts: Vec<TrajPoint> = (0..32).map(|k| pt(t + 100 * k, 0.0, 0.0)).collect();
        host.request(batch(&pts)).unwrap();
        t += 3200;
        sent += 32;
    }
    assert_eq!(host.get_status().queue_depth as usize, QUEUE_CAPACITY);
    let msg = batch(&[pt(t, 0.0, 0.0)]);
    refused_changes_nothing(&mut host, msg, NackReason::QueueFull, 50);
    assert_eq!(host.sim.firmware().queue_depth(), QUEUE_CAPACITY);
}

#[test]
fn points_in_the_past_or_out_of_order_are_refused() {
    let mut host = ready();
    let now = host.tick();
    // At or before the present tick, and ticks not increasing within a batch.
    for pts in [
        vec![pt(now, 0.0, 0.0)],
        vec![pt(now.wrapping_sub(100), 0.0, 0.0)],
        vec![pt(now + 10, 0.0, 0.0), pt(now + 10, 0.1, 0.0)],
        vec![pt(now + 20, 0.0, 0.0), pt(now + 15, 0.1, 0.0)],
    ] {
        refused_changes_nothing(&mut host, batch(&pts), NackReason::TimeInPast, 20);
    }
    // While tracking: before the last queued point.
    let mut host = tracking();
    let last = host.tick() + 500;
    refused_changes_nothing(
        &mut host,
        batch(&[pt(last, 0.0, 0.0)]),
        NackReason::TimeInPast,
        50,
    );
}

#[test]
fn bends_faster_than_the_rate_limit_are_refused_without_motion() {
    // The limit per tick (rad) at 1 kHz.
    let step = MAX_BEND_RATE_RAD_PER_S / 1000.0;
    let mut host = ready();
    // (ticks from now, ap, rl)
    for pts in [
        // 0 -> 60 deg in 1 ms: 60 000 deg/s.
        vec![(10, 0.0, 0.0), (11, deg(60.0), 0.0)],
        // Slow to start, then one step past the limit in RL.
        vec![(10, 0.0, 0.0), (20, 0.0, -10.5 * step)],
        // Within it at 1 tick, past it at the next.
        vec![(10, 0.0, 0.0), (11, 0.9 * step, 0.0), (12, 2.0 * step, 0.0)],
        // The first point from the present target (straight, at rest): 40 deg in 10 ticks.
        vec![(10, deg(40.0), 0.0), (11, deg(40.0), 0.0)],
    ] {
        let now = host.tick();
        let pts: Vec<_> = pts.iter().map(|&(d, ap, rl)| pt(now + d, ap, rl)).collect();
        refused_changes_nothing(&mut host, batch(&pts), NackReason::BendRateLimit, 20);
    }
    assert_eq!(host.state(), S::Ready);
    // At the limit is accepted: 10 deg at the limit's rate.
    let now = host.tick();
    let ticks = (deg(10.0) / step).ceil() as u32;
    host.batch(points(now + 5, ticks, 2, |t| {
        [0.0, deg(10.0) * t * 1000.0 / f64::from(ticks)]
    }))
    .unwrap();
    assert_eq!(host.state(), S::Tracking);
    // While tracking, the first point is checked from the last queued one.
    let mut host = tracking();
    let last = host.sim.firmware().queue().iter().last().copied().unwrap();
    refused_changes_nothing(
        &mut host,
        batch(&[pt(
            last.tick + 10,
            f64::from(last.ap_rad) + 11.0 * step,
            0.0,
        )]),
        NackReason::BendRateLimit,
        50,
    );
    assert_eq!(host.state(), S::Tracking);
}

#[test]
fn commands_in_the_wrong_state_are_refused() {
    let mut host = TestHost::quiet();
    host.run(2);
    host.hello();
    let t = host.tick() + 10;
    for msg in [
        batch(&[pt(t, 0.0, 0.0)]),
        HostMsg::Pretension,
        HostMsg::Hold,
        HostMsg::EndTrajectory,
    ] {
        refused_changes_nothing(&mut host, msg, NackReason::WrongState, 20);
    }
    assert_eq!(host.state(), S::Idle);
    let mut host = tracking();
    let cal = WireCalibration::from_params(&CatheterParams::<4>::default());
    let checksum = cal.checksum().unwrap();
    let config = *host.sim.firmware().board_config();
    for msg in [
        HostMsg::Engage,
        HostMsg::Pretension,
        HostMsg::Configure(config),
        HostMsg::LoadCalibration { cal, checksum },
    ] {
        refused_changes_nothing(&mut host, msg, NackReason::WrongState, 50);
    }
    // The drive mode only changes before engaging.
    let mut host = ready();
    let knob = BoardConfig {
        drive: zeroslack_core::protocol::DriveMode::Knob,
        ..config
    };
    refused_changes_nothing(
        &mut host,
        HostMsg::Configure(knob),
        NackReason::WrongState,
        20,
    );
}

#[test]
fn calibrations_with_a_bad_checksum_or_bad_values_are_refused() {
    let mut host = ready();
    let good = CatheterParams::<4>::default();
    let cal = WireCalibration::from_params(&good);
    let checksum = cal.checksum().unwrap();
    refused_changes_nothing(
        &mut host,
        HostMsg::LoadCalibration {
            cal: cal.clone(),
            checksum: checksum ^ 1,
        },
        NackReason::BadChecksum,
        20,
    );
    // A negative length, and three tendons for a four-tendon board, with right checksums.
    let mut negative = cal.clone();
    negative.l0_m = -0.06;
    let mut three = cal.clone();
    three.dx_m.pop();
    three.dy_m.pop();
    three.lt_m.pop();
    three.kt_n.pop();
    for bad in [negative, three] {
        let checksum = bad.checksum().unwrap();
        let msg = HostMsg::LoadCalibration { cal: bad, checksum };
        refused_changes_nothing(&mut host, msg, NackReason::BadCalibration, 20);
    }
    // A compensator the control step refuses.
    let config = BoardConfig {
        compensator: CompensatorConfig::Directional {
            width: f64::NAN,
            deadband: 0.0,
            ramp_s: 0.0,
        },
        ..*host.sim.firmware().board_config()
    };
    refused_changes_nothing(
        &mut host,
        HostMsg::Configure(config),
        NackReason::BadCalibration,
        20,
    );
    // The good one loads.
    host.request(HostMsg::LoadCalibration { cal, checksum })
        .unwrap();
}

#[test]
fn in_fault_commands_are_refused_as_faulted() {
    let mut host = ready();
    let mut faults = firmware_sim::sim::SensorFaults::default();
    faults.force_offset_n[2] = -12.0;
    host.sim.set_sensor_faults(faults);
    assert!(host.run_until(S::Fault, 100));
    let t = host.tick() + 10;
    refused_changes_nothing(
        &mut host,
        batch(&[pt(t, 0.1, 0.0)]),
        NackReason::Faulted,
        20,
    );
    refused_changes_nothing(&mut host, HostMsg::ClearFault, NackReason::Faulted, 20);
}

/// Decodes every board message in `bytes`.
fn decode(bytes: &[u8]) -> Vec<(u16, BoardMsg)> {
    let mut d = FrameDecoder::new();
    bytes
        .iter()
        .filter_map(|b| d.push_msg::<BoardMsg>(*b))
        .filter_map(Result::ok)
        .collect()
}

fn raw_frame(seq: u16, msg: &HostMsg) -> Vec<u8> {
    let mut buf = [0u8; zeroslack_core::protocol::MAX_FRAME];
    encode_frame(seq, msg, &mut buf).unwrap().to_vec()
}

#[test]
fn commands_before_hello_need_a_handshake() {
    let mut host = TestHost::quiet();
    host.run(2);
    let before = host.sim.plant().rod_positions();
    let mut out = Vec::new();
    host.sim.host_read(&mut out);
    for (seq, msg) in [(0u16, HostMsg::Engage), (1, HostMsg::GetStatus)] {
        host.raw(&raw_frame(seq, &msg));
        host.sim.run_ticks(2).unwrap();
        out.clear();
        host.sim.host_read(&mut out);
        let answers: Vec<_> = decode(&out)
            .into_iter()
            .filter_map(|(_, m)| match m {
                BoardMsg::Nack { seq, reason } => Some((seq, reason)),
                BoardMsg::Ack { .. } | BoardMsg::Status(_) => panic!("answered {m:?}"),
                _ => None,
            })
            .collect();
        assert_eq!(answers, vec![(seq, NackReason::HandshakeRequired)]);
    }
    assert_eq!(host.state(), S::Idle);
    for (a, b) in host.sim.plant().rod_positions().iter().zip(before.iter()) {
        assert!((a - b).abs() < 1e-6);
    }
}

#[test]
fn a_hello_of_another_version_or_schema_is_refused() {
    let mut host = TestHost::quiet();
    host.run(2);
    for (version, hash, reason) in [
        (
            PROTOCOL_VERSION + 1,
            SCHEMA_HASH,
            NackReason::VersionMismatch,
        ),
        (
            PROTOCOL_VERSION,
            SCHEMA_HASH ^ 0xff,
            NackReason::SchemaMismatch,
        ),
        (0, 0, NackReason::VersionMismatch),
    ] {
        let hello = HostMsg::Hello {
            protocol_version: version,
            schema_hash: hash,
            session_id: 99,
        };
        assert_eq!(host.request(hello), Err(reason));
        // No session was opened: the next command needs a handshake.
        host.raw(&raw_frame(500, &HostMsg::Engage));
        host.run(2);
        assert_eq!(host.state(), S::Idle);
    }
    // A good hello then works.
    host.hello();
    host.request(HostMsg::Engage).unwrap();
    assert_eq!(host.state(), S::Engaging);
}

#[test]
fn unparsable_payloads_and_gaps_are_nacked() {
    let mut host = TestHost::quiet();
    host.run(2);
    host.hello();
    // The session expects seq 1 next (the hello was seq 0).
    let mut out = Vec::new();
    host.sim.host_read(&mut out);
    // A good CRC around a payload that is no host message: Malformed.
    let mut buf = [0u8; 64];
    let frame = encode_frame(1, &[0xffu8, 0xff, 0xff, 0x7f][..], &mut buf)
        .unwrap()
        .to_vec();
    // (A byte slice serialises with its length first; variant 4 bytes long is no message.)
    host.raw(&frame);
    // Then seq 5 while 2 is expected: OutOfOrder.
    host.raw(&raw_frame(5, &HostMsg::GetStatus));
    host.sim.run_ticks(2).unwrap();
    out.clear();
    host.sim.host_read(&mut out);
    let nacks: Vec<_> = decode(&out)
        .into_iter()
        .filter_map(|(_, m)| match m {
            BoardMsg::Nack { seq, reason } => Some((seq, reason)),
            _ => None,
        })
        .collect();
    assert_eq!(
        nacks,
        vec![(1, NackReason::Malformed), (5, NackReason::OutOfOrder)]
    );
    let c = host.sim.firmware().status().counters;
    assert_eq!((c.malformed, c.out_of_order, c.nacks), (1, 1, 2));
}

/// Holding a bend, the board accepts the calibration it already has (it changes nothing, so a
/// host that left the catheter bent does not make the next straighten, release and pretension
/// it to load it again) and refuses another, which would move the motors for the same bend.
#[test]
fn a_held_bend_accepts_only_the_calibration_already_loaded() {
    let mut host = tracking();
    host.request(HostMsg::Hold).unwrap();
    host.run(20);
    assert_eq!(host.state(), S::Holding);
    assert!(host.sim.firmware().target().0[0] > deg(1.0));
    let loaded = WireCalibration::from_params(host.sim.firmware().calibration());
    let checksum = loaded.checksum().unwrap();
    // Against a twin that never got the frame: the same target and setpoints.
    let mut twin = host.clone();
    host.request(HostMsg::LoadCalibration {
        cal: loaded,
        checksum,
    })
    .unwrap();
    twin.run(host.tick() - twin.tick());
    host.run(20);
    twin.run(20);
    assert_eq!(host.state(), S::Holding);
    assert_eq!(host.sim.firmware().target(), twin.sim.firmware().target());
    assert_eq!(
        host.sim.firmware().setpoints(),
        twin.sim.firmware().setpoints()
    );
    let other = CatheterParams::<4> {
        kb: host.sim.firmware().calibration().kb.map(|k| 1.2 * k),
        ..*host.sim.firmware().calibration()
    };
    let cal = WireCalibration::from_params(&other);
    let checksum = cal.checksum().unwrap();
    refused_changes_nothing(
        &mut host,
        HostMsg::LoadCalibration { cal, checksum },
        NackReason::WrongState,
        50,
    );
}

/// Ticks from sending `msg` to its answer, the calibration in force at each tick before it
/// (`sent` first), and the answer.
fn ticks_to_answer(
    host: &mut TestHost,
    msg: &HostMsg,
) -> (u32, Vec<CatheterParams<4>>, Result<(), NackReason>) {
    let seq = host.send(msg);
    let start = host.tick();
    let mut before = Vec::new();
    loop {
        if let Some(i) = host.outcomes.iter().position(|o| o.seq == seq) {
            return (host.tick() - start, before, host.outcomes.remove(i).result);
        }
        assert!(host.tick() - start < 100, "no answer to {msg:?}");
        before.push(*host.sim.firmware().calibration());
        host.run(1);
    }
}

/// A calibration other than the default: 10 % stiffer.
fn stiffer() -> CatheterParams<4> {
    let cal = CatheterParams::<4>::default();
    CatheterParams {
        kb: cal.kb.map(|k| 1.1 * k),
        ..cal
    }
}

/// A load is answered two ticks later than a command answered at once (its model and its
/// allocator are built in ticks of their own), and the calibration in force until the
/// answer is the old one.
#[test]
fn a_calibration_is_answered_once_in_force_two_ticks_after_arrival() {
    let mut host = ready();
    let old = *host.sim.firmware().calibration();
    let (at_once, _, status) = ticks_to_answer(&mut host, &HostMsg::GetStatus);
    assert_eq!(status, Ok(()));
    let new = stiffer();
    let load = HostMsg::load_calibration(&new).unwrap();
    let (staged, before, answer) = ticks_to_answer(&mut host, &load);
    assert_eq!(answer, Ok(()));
    assert_eq!(staged, at_once + 2);
    assert!(before.iter().all(|c| *c == old));
    assert_eq!(*host.sim.firmware().calibration(), new);
    assert_eq!(host.state(), S::Ready);
    // Loading it again is answered at once (nothing to build).
    let (again, _, answer) = ticks_to_answer(&mut host, &load);
    assert_eq!((again, answer), (at_once, Ok(())));
}

/// A calibration whose parameters pass their checks but whose compliance matrix overflows (a
/// subnormal tendon stiffness) is refused when its model is built, with its reason, and the
/// old calibration stays in force: nothing moves differently from a twin that never got it.
#[test]
fn a_calibration_refused_while_staged_leaves_the_old_in_force() {
    let mut host = ready();
    let old = *host.sim.firmware().calibration();
    let mut bad = old;
    bad.kt[1] = 1e-320;
    assert_eq!(bad.validate(), Ok(()));
    let msg = HostMsg::load_calibration(&bad).unwrap();
    refused_changes_nothing(&mut host, msg, NackReason::BadCalibration, 50);
    assert_eq!(*host.sim.firmware().calibration(), old);
    // The one in force is still the one the board reports having (loading it changes nothing).
    let (_, _, answer) = ticks_to_answer(&mut host, &HostMsg::load_calibration(&old).unwrap());
    assert_eq!(answer, Ok(()));
}

/// A batch sent right behind a load (both in one tick's bytes) applies after it: the load is
/// completed first, answered first, and the board tracks with the new calibration.
#[test]
fn a_command_right_behind_a_load_applies_after_it() {
    let mut host = ready();
    let new = stiffer();
    let load = host.send(&HostMsg::load_calibration(&new).unwrap());
    let t = host.tick() + 50;
    let stream = host.send(&batch(&[pt(t, 0.0, 0.0), pt(t + 100, deg(1.0), 0.0)]));
    assert_eq!(host.wait(stream), Ok(()));
    assert_eq!(host.wait(load), Ok(()));
    let order: Vec<u16> = host
        .log
        .iter()
        .filter_map(|m| match m {
            BoardMsg::Ack { seq } if [load, stream].contains(seq) => Some(*seq),
            _ => None,
        })
        .collect();
    assert_eq!(order, [load, stream]);
    assert_eq!(*host.sim.firmware().calibration(), new);
    assert_eq!(host.state(), S::Tracking);
}

/// A tick applies at most one `Trajectory` batch (checking one costs up to about 63,000
/// instructions on the Cortex-M4F, of a tick's 84,000): two batches whose bytes arrive in
/// the same tick, well within what a tick reads, are answered a tick apart, in order, and the
/// command behind them in the tick after; nothing is lost.
#[test]
fn batches_arriving_together_are_applied_one_a_tick() {
    let mut host = ready();
    let t = host.tick() + 100;
    let points =
        |from: u32| -> Vec<TrajPoint> { (from..from + 12).map(|i| pt(t + i, 0.0, 0.0)).collect() };
    let sent = [
        host.send(&batch(&points(0))),
        host.send(&batch(&points(12))),
        host.send(&HostMsg::GetStatus),
    ];
    let start = host.tick();
    let mut at = [None; 3];
    while at.iter().any(Option::is_none) {
        assert!(host.tick() - start < 50, "answers at {at:?}");
        host.run(1);
        for (a, seq) in at.iter_mut().zip(sent) {
            if let Some(i) = host.outcomes.iter().position(|o| o.seq == seq) {
                assert_eq!(host.outcomes.remove(i).result, Ok(()));
                *a = Some(host.tick());
            }
        }
    }
    let [first, second, status] = at.map(Option::unwrap);
    assert_eq!((second, status), (first + 1, first + 2), "{at:?}");
    assert_eq!(host.state(), S::Tracking);
}
