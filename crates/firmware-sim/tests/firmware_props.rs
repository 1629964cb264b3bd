//! Property tests of the board's firmware over faulty links: random garbage, random command
//! sequences, and trajectory streams whose frames are dropped, duplicated, reordered and
//! corrupted in both directions. The board never panics, applies nothing out of order (its
//! queue holds exactly the batches in the order sent), answers every frame, and counts every
//! bad frame.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod support;

use std::collections::VecDeque;
use std::sync::OnceLock;

use firmware_sim::sim::Simulator;
use proptest::prelude::*;
use support::{TestHost, quiet_plant};
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::reliable::Outcome;
use zeroslack_core::protocol::{
    BoardConfig, BoardMsg, BoardState, FrameDecoder, HostMsg, NackReason, ReliableSender, SYNC,
    TrajPoint, WireCalibration,
};

/// A board that is ready (engaged, taut), watchdog off; built once and cloned per case.
fn ready_board() -> TestHost {
    static READY: OnceLock<TestHost> = OnceLock::new();
    READY
        .get_or_init(|| {
            let mut host = TestHost::quiet();
            host.ready();
            let cfg = BoardConfig {
                watchdog_ms: 0,
                ..*host.sim.firmware().board_config()
            };
            host.request(HostMsg::Configure(cfg)).unwrap();
            host
        })
        .clone()
}

fn idle_board() -> Simulator {
    let mut sim = Simulator::new(
        quiet_plant(),
        CatheterParams::default(),
        zeroslack_firmware::FirmwareConfig::default(),
    )
    .unwrap();
    sim.tick().unwrap();
    sim
}

/// Non-empty runs of bytes each ended by a sync byte: the frames a decoder must judge.
fn terminated_segments(bytes: &[u8]) -> u32 {
    let mut n = 0;
    let mut len = 0usize;
    for b in bytes {
        if *b == SYNC {
            if len > 0 {
                n += 1;
            }
            len = 0;
        } else {
            len += 1;
        }
    }
    n
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Garbage into an idle board: no panic, no motion, no answer, and every terminated run
    /// of garbage counted as one bad frame.
    #[test]
    fn garbage_is_counted_and_changes_nothing(
        chunks in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..600), 1..8),
        syncs in prop::collection::vec(any::<u16>(), 0..40),
    ) {
        let mut sim = idle_board();
        let before = sim.plant().rod_positions();
        let mut sent = Vec::new();
        for (i, mut c) in chunks.into_iter().enumerate() {
            // Sprinkle sync bytes so that many short frames end, not only long ones.
            for s in syncs.iter().skip(i) {
                if !c.is_empty() {
                    let at = usize::from(*s) % c.len();
                    c[at] = SYNC;
                }
            }
            sim.host_write(&c);
            sent.extend_from_slice(&c);
            sim.run_ticks(2).unwrap();
        }
        sim.run_ticks(5).unwrap();
        let c = sim.firmware().status().counters;
        // A CRC-32 match by chance is a 2^-32 event; none here.
        prop_assert_eq!(c.frames_ok, 0);
        prop_assert_eq!(c.crc_errors + c.malformed, terminated_segments(&sent));
        prop_assert_eq!(c.nacks, 0);
        prop_assert_eq!(sim.firmware().state(), BoardState::Idle);
        let mut out = Vec::new();
        sim.host_read(&mut out);
        let mut d = FrameDecoder::new();
        for b in &out {
            if let Some(Ok((_, m))) = d.push_msg::<BoardMsg>(*b) {
                prop_assert!(matches!(m, BoardMsg::Telemetry(_) | BoardMsg::Event { .. }), "{:?}", m);
            }
        }
        for (a, b) in sim.plant().rod_positions().iter().zip(before.iter()) {
            prop_assert!((a - b).abs() < 1e-6);
        }
    }
}

/// Any host message, including nonsense values.
fn any_msg() -> impl Strategy<Value = HostMsg> {
    let point = (any::<u32>(), any::<f32>(), any::<f32>()).prop_map(|(tick, ap, rl)| TrajPoint {
        tick,
        ap_rad: ap,
        rl_rad: rl,
    });
    let near = (0u32..3000, -3.0f32..3.0, -3.0f32..3.0).prop_map(|(dt, ap, rl)| (dt, ap, rl));
    prop_oneof![
        Just(HostMsg::Engage),
        Just(HostMsg::Pretension),
        Just(HostMsg::Hold),
        Just(HostMsg::Stop),
        Just(HostMsg::ClearFault),
        Just(HostMsg::GetStatus),
        Just(HostMsg::EndTrajectory),
        prop::collection::vec(point, 0..32).prop_map(|p| HostMsg::Trajectory {
            points: heapless::Vec::from_slice(&p).unwrap()
        }),
        // Plausible points: relative ticks (made absolute when sent), moderate angles.
        prop::collection::vec(near, 1..32).prop_map(|p| {
            let mut pts: Vec<TrajPoint> = p
                .into_iter()
                .map(|(dt, ap, rl)| TrajPoint {
                    tick: dt,
                    ap_rad: ap * 0.3,
                    rl_rad: rl * 0.3,
                })
                .collect();
            pts.sort_by_key(|p| p.tick);
            HostMsg::Trajectory {
                points: heapless::Vec::from_slice(&pts).unwrap(),
            }
        }),
        (any::<u16>(), any::<u16>(), any::<bool>()).prop_map(|(t, w, knob)| {
            HostMsg::Configure(BoardConfig {
                compensator: zeroslack_core::compensate::CompensatorConfig::None,
                telemetry_every_ticks: t % 50,
                watchdog_ms: w % 500,
                drive: if knob {
                    zeroslack_core::protocol::DriveMode::Knob
                } else {
                    zeroslack_core::protocol::DriveMode::ZeroSlack
                },
                telemetry_fields: zeroslack_core::protocol::TelemetryFields::ALL,
            })
        }),
        (any::<f64>(), any::<u32>(), any::<bool>()).prop_map(|(l0, checksum, right)| {
            let mut cal = WireCalibration::from_params(&CatheterParams::<4>::default());
            cal.l0_m = if l0.is_finite() { l0.abs() % 0.2 } else { l0 };
            let sum = cal.checksum().unwrap_or(0);
            HostMsg::LoadCalibration {
                cal,
                checksum: if right { sum } else { checksum },
            }
        }),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Random command sequences from ready: every frame is answered exactly once (ack or a
    /// nack with a reason), the board never panics and always reports a consistent status.
    #[test]
    fn random_commands_are_all_answered(
        msgs in prop::collection::vec((any_msg(), 0u32..80), 1..24),
    ) {
        let mut host = ready_board();
        let mut seqs = Vec::new();
        for (mut msg, gap) in msgs {
            if let HostMsg::Trajectory { points } = &mut msg {
                // Make "plausible" batches (small ticks) relative to now.
                if points.iter().all(|p| p.tick < 3000) {
                    let now = host.tick();
                    for p in points.iter_mut() {
                        p.tick = p.tick.wrapping_add(now + 1);
                    }
                }
            }
            let seq = host.send(&msg);
            seqs.push(seq);
            let r = host.wait(seq);
            if let Err(reason) = r {
                prop_assert!(!matches!(reason, NackReason::OutOfOrder | NackReason::Malformed));
            }
            host.run(gap);
            let s = host.sim.firmware().status();
            prop_assert_eq!(s.state, host.state());
            prop_assert_eq!(s.fault.is_some(), s.state == BoardState::Fault);
            prop_assert!(usize::from(s.queue_depth) <= zeroslack_firmware::QUEUE_CAPACITY);
        }
        prop_assert_eq!(host.outcomes.len(), 0, "answers to frames never waited for");
    }
}

/// A faulty byte pipe in frames: what happens to each frame written into it.
#[derive(Debug, Clone, Copy)]
enum Fate {
    Deliver,
    Drop,
    Duplicate,
    /// Held back until after the next frame.
    Delay,
    /// One byte (not a sync byte) replaced by another non-zero value.
    Corrupt {
        at: u16,
        xor: u8,
    },
}

fn fate() -> impl Strategy<Value = Fate> {
    prop_oneof![
        6 => Just(Fate::Deliver),
        1 => Just(Fate::Drop),
        1 => Just(Fate::Duplicate),
        1 => Just(Fate::Delay),
        1 => (any::<u16>(), 1u8..=255).prop_map(|(at, xor)| Fate::Corrupt { at, xor }),
    ]
}

struct FaultyPipe {
    fates: Vec<Fate>,
    next: usize,
    held: Option<Vec<u8>>,
    corrupted: u32,
}

impl FaultyPipe {
    /// The fate of the next frame: the listed ones, then (the link heals) delivery.
    fn fate(&mut self) -> Fate {
        let f = self.fates.get(self.next).copied();
        self.next += 1;
        f.unwrap_or(Fate::Deliver)
    }

    /// Frames `frame` (ending in a sync byte) through the pipe into `out`.
    fn pass(&mut self, frame: &[u8], out: &mut Vec<u8>) {
        match self.fate() {
            Fate::Deliver => out.extend_from_slice(frame),
            Fate::Drop => {}
            Fate::Duplicate => {
                out.extend_from_slice(frame);
                out.extend_from_slice(frame);
            }
            Fate::Delay => {
                if let Some(h) = self.held.replace(frame.to_vec()) {
                    out.extend_from_slice(&h);
                }
                return;
            }
            Fate::Corrupt { at, xor } => {
                let mut f = frame.to_vec();
                let body = f.len().saturating_sub(1);
                if body > 0 {
                    let i = usize::from(at) % body;
                    let v = f[i] ^ xor;
                    f[i] = if v == SYNC { f[i] ^ 0xff ^ 0x01 } else { v };
                    if f[i] == SYNC || f[i] == frame[i] {
                        f[i] = if frame[i] == 1 { 2 } else { 1 };
                    }
                    self.corrupted += 1;
                }
                out.extend_from_slice(&f);
            }
        }
        if let Some(h) = self.held.take() {
            out.extend_from_slice(&h);
        }
    }

    fn flush(&mut self, out: &mut Vec<u8>) {
        if let Some(h) = self.held.take() {
            out.extend_from_slice(&h);
        }
    }
}

/// Splits a byte stream into sync-terminated frames (a trailing partial frame is kept).
fn frames(bytes: &[u8], partial: &mut Vec<u8>) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    for b in bytes {
        partial.push(*b);
        if *b == SYNC {
            out.push(std::mem::take(partial));
        }
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]

    /// Trajectory batches over a link that drops, duplicates, delays and corrupts frames in
    /// both directions: every batch is acked exactly once, the queue holds exactly the
    /// batches in the order sent, and every corrupted host frame is counted as bad.
    #[test]
    fn batches_over_a_faulty_link_arrive_whole_and_in_order(
        sizes in prop::collection::vec(1usize..=32, 1..16),
        up in prop::collection::vec(fate(), 1..64),
        down in prop::collection::vec(fate(), 1..64),
    ) {
        let mut host = ready_board();
        let mut sim = host.sim.clone();
        let mut sender = ReliableSender::new(1000, 20_000);
        let mut decoder = FrameDecoder::new();
        let mut up = FaultyPipe { fates: up, next: 0, held: None, corrupted: 0 };
        let mut down = FaultyPipe { fates: down, next: 0, held: None, corrupted: 0 };
        let now_us = |sim: &Simulator| u64::from(sim.board_tick()) * 1000;
        // Points far ahead, so none leaves the queue during the test; angle 0 (no motion).
        let t0 = sim.board_tick() + 20_000;
        let mut expected = Vec::new();
        let mut msgs = VecDeque::new();
        let mut k = 0u32;
        for n in &sizes {
            let pts: Vec<TrajPoint> = (0..*n)
                .map(|_| {
                    k += 1;
                    TrajPoint { tick: t0 + 3 * k, ap_rad: 0.0, rl_rad: 0.0 }
                })
                .collect();
            expected.extend_from_slice(&pts);
            msgs.push_back(HostMsg::Trajectory { points: heapless::Vec::from_slice(&pts).unwrap() });
        }
        let batches = msgs.len();
        let mut outcomes: Vec<Outcome> = Vec::new();
        let mut partial = Vec::new();
        let mut hello_done = false;
        let mut wire = Vec::new();
        // Open a session (over the faulty link too).
        let (_, f) = sender.send(&HostMsg::hello(4242), now_us(&sim)).unwrap();
        let f = f.to_vec();
        up.pass(&f, &mut wire);
        for _ in 0..20_000 {
            if hello_done {
                while let Some(m) = msgs.front() {
                    match sender.send(m, now_us(&sim)) {
                        Ok((_, f)) => {
                            let f = f.to_vec();
                            up.pass(&f, &mut wire);
                            msgs.pop_front();
                        }
                        Err(_) => break,
                    }
                }
            }
            up.flush(&mut wire);
            sim.host_write(&wire);
            wire.clear();
            sim.tick().unwrap();
            let mut out = Vec::new();
            sim.host_read(&mut out);
            let mut passed = Vec::new();
            for f in frames(&out, &mut partial) {
                down.pass(&f, &mut passed);
            }
            down.flush(&mut passed);
            for b in &passed {
                if let Some(Ok((_, m))) = decoder.push_msg::<BoardMsg>(*b)
                    && let Some(o) = sender.on_board_msg(&m) {
                        if !hello_done {
                            prop_assert_eq!(o.result, Ok(()));
                            hello_done = true;
                        } else {
                            outcomes.push(o);
                        }
                    }
            }
            while let Some(f) = sender.poll(now_us(&sim)) {
                let f = f.to_vec();
                up.pass(&f, &mut wire);
            }
            if outcomes.len() == batches && msgs.is_empty() {
                break;
            }
        }
        prop_assert_eq!(outcomes.len(), batches, "answers {:?}", outcomes);
        prop_assert!(outcomes.iter().all(|o| o.result.is_ok()), "{:?}", outcomes);
        let mut seqs: Vec<u16> = outcomes.iter().map(|o| o.seq).collect();
        seqs.sort_unstable();
        seqs.dedup();
        prop_assert_eq!(seqs.len(), batches);
        // Applied once each, whole, in order.
        let queued: Vec<TrajPoint> = sim.firmware().queue().iter().copied().collect();
        prop_assert_eq!(queued, expected);
        prop_assert_eq!(sim.firmware().state(), BoardState::Tracking);
        // Every corrupted host frame was counted as a bad frame (CRC or malformed), once the
        // board has read what is still on its way (it reads a bounded number of bytes a tick).
        while sim.host_pending() > 0 {
            sim.tick().unwrap();
        }
        let c = sim.firmware().status().counters;
        prop_assert_eq!(c.crc_errors + c.malformed, up.corrupted);
        host.sim = sim;
    }
}

/// Motors whose readings are whatever the test says (NaN, infinity, huge), recording what
/// the firmware commands.
struct HostileMotors {
    readings: Vec<([f64; 4], [f64; 4])>,
    at: usize,
    commanded: Vec<[f64; 4]>,
}

impl zeroslack_firmware::hal::Motors<4> for HostileMotors {
    fn set_enabled(&mut self, _: bool) {}
    fn set_positions(&mut self, setpoints: &[f64; 4]) {
        self.commanded.push(*setpoints);
        self.at += 1;
    }
    fn positions(&self) -> [f64; 4] {
        self.readings[self.at % self.readings.len()].0
    }
    fn forces(&self) -> [f64; 4] {
        self.readings[self.at % self.readings.len()].1
    }
}

struct HostileClock(u32);

impl zeroslack_firmware::hal::Clock for HostileClock {
    fn ticks(&self) -> u32 {
        self.0
    }
    fn tick_hz(&self) -> u32 {
        1000
    }
}

/// A link that delivers the given bytes in the given chunk sizes and drops what is sent.
struct HostileLink {
    bytes: Vec<u8>,
    at: usize,
    chunk: usize,
}

impl zeroslack_firmware::hal::Link for HostileLink {
    fn read(&mut self, buf: &mut [u8]) -> usize {
        let n = buf.len().min(self.chunk).min(self.bytes.len() - self.at);
        buf[..n].copy_from_slice(&self.bytes[self.at..self.at + n]);
        self.at += n;
        n
    }
    fn write(&mut self, bytes: &[u8]) -> usize {
        bytes.len() / 2
    }
}

fn reading() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -0.01f64..0.09,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => any::<f64>(),
    ]
}

/// Valid frames of random messages, to get past the decoder into the state machine.
fn frames_of(msgs: &[(u16, HostMsg)]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut buf = [0u8; zeroslack_core::protocol::MAX_FRAME];
    for (seq, m) in msgs {
        if let Ok(f) = zeroslack_core::protocol::encode_frame(*seq, m, &mut buf) {
            out.extend_from_slice(f);
        }
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// The firmware loop alone against hostile hardware: random (also non-finite) encoder
    /// and force readings, a clock that jumps and wraps, a link that delivers valid frames
    /// of random messages mixed with garbage and accepts half of what is sent. It never
    /// panics and never commands a non-finite setpoint.
    #[test]
    fn the_firmware_loop_survives_hostile_hardware(
        readings in prop::collection::vec(
            (prop::array::uniform4(reading()), prop::array::uniform4(reading())), 1..16),
        start in any::<u32>(),
        steps in prop::collection::vec(prop_oneof![8 => Just(1u32), 1 => any::<u32>()], 1..200),
        msgs in prop::collection::vec((any::<u16>(), any_msg()), 0..12),
        garbage in prop::collection::vec(any::<u8>(), 0..300),
        chunk in 1usize..600,
    ) {
        let mut fw = zeroslack_firmware::Firmware::<4>::new(
            CatheterParams::default(),
            zeroslack_firmware::FirmwareConfig::default(),
        ).unwrap();
        let mut motors = HostileMotors { readings, at: 0, commanded: Vec::new() };
        // A hello first, so that the messages reach the state machine.
        let mut all = vec![(0u16, HostMsg::hello(1))];
        all.extend(msgs.into_iter().enumerate().map(|(i, (seq, m))| {
            // Mostly in sequence, sometimes anything.
            (if seq % 4 == 0 { seq } else { i as u16 + 1 }, m)
        }));
        let mut bytes = frames_of(&all);
        let split = garbage.len() / 2;
        bytes.splice(0..0, garbage[..split].iter().copied());
        bytes.extend_from_slice(&garbage[split..]);
        let mut link = HostileLink { bytes, at: 0, chunk };
        let mut clock = HostileClock(start);
        for step in steps {
            fw.tick(&mut motors, &clock, &mut link);
            clock.0 = clock.0.wrapping_add(step);
        }
        for sp in &motors.commanded {
            prop_assert!(sp.iter().all(|v| v.is_finite()), "setpoint {:?}", sp);
        }
        let s = fw.status();
        prop_assert_eq!(s.fault.is_some(), s.state == BoardState::Fault);
    }
}
