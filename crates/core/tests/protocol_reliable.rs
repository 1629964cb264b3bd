//! Reliability of host -> board delivery: the receiver's and sender's rules one by one, and a
//! property test of a host and a board talking over links that drop, duplicate, delay,
//! corrupt and pad frames with garbage, in both directions.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::collections::{BTreeMap, VecDeque};

use proptest::prelude::*;
use zeroslack_core::protocol::reliable::{Outcome, Received, SendError, WINDOW};
use zeroslack_core::protocol::*;

const RTO_US: u64 = 20_000;

fn hello(id: u32) -> HostMsg {
    HostMsg::hello(id)
}

fn hello_ack(id: u32) -> BoardMsg {
    BoardMsg::HelloAck {
        protocol_version: PROTOCOL_VERSION,
        schema_hash: SCHEMA_HASH,
        session_id: id,
        tendons: 4,
        tick_hz: 1000,
    }
}

fn ack(seq: u16) -> BoardMsg {
    BoardMsg::Ack { seq }
}

fn nack(seq: u16, reason: NackReason) -> BoardMsg {
    BoardMsg::Nack { seq, reason }
}

fn point(tick: u32) -> HostMsg {
    HostMsg::Trajectory {
        points: heapless::Vec::from_slice(&[TrajPoint {
            tick,
            ap_rad: 0.0,
            rl_rad: 0.0,
        }])
        .unwrap(),
    }
}

fn apply(seq: u16, msg: HostMsg) -> Received {
    Received::Apply { seq, msg }
}

// ---------------------------------------------------------------------------------------------
// Receiver rules

#[test]
fn frames_before_a_session_are_refused() {
    let mut r = ReliableReceiver::new();
    assert_eq!(
        r.receive(0, Some(HostMsg::Engage)),
        Received::Reply(nack(0, NackReason::HandshakeRequired))
    );
    assert_eq!(
        r.receive(1, None),
        Received::Reply(nack(1, NackReason::Malformed))
    );
    assert_eq!(r.session_id(), None);
    assert_eq!(r.stats().nacks, 2);
    assert_eq!(r.stats().applied, 0);
}

#[test]
fn in_order_frames_are_applied_once_and_answered() {
    let mut r = ReliableReceiver::new();
    assert_eq!(r.receive(40, Some(hello(9))), apply(40, hello(9)));
    assert_eq!(r.expected(), Some(41));
    assert_eq!(
        r.receive(41, Some(HostMsg::Engage)),
        apply(41, HostMsg::Engage)
    );
    assert_eq!(r.complete(41, Ok(())), ack(41));
    assert_eq!(r.receive(42, Some(HostMsg::Hold)), apply(42, HostMsg::Hold));
    assert_eq!(
        r.complete(42, Err(NackReason::WrongState)),
        nack(42, NackReason::WrongState)
    );
    // Retransmissions of applied frames: the remembered answer, never a second Apply.
    assert_eq!(
        r.receive(41, Some(HostMsg::Engage)),
        Received::Reply(ack(41))
    );
    assert_eq!(
        r.receive(42, Some(HostMsg::Hold)),
        Received::Reply(nack(42, NackReason::WrongState))
    );
    assert_eq!(r.stats().duplicates, 2);
    assert_eq!(r.stats().applied, 3);
    // A malformed frame in sequence is consumed and nacked (else it would be resent forever).
    assert_eq!(
        r.receive(43, None),
        Received::Reply(nack(43, NackReason::Malformed))
    );
    assert_eq!(
        r.receive(43, None),
        Received::Reply(nack(43, NackReason::Malformed))
    );
    assert_eq!(r.expected(), Some(44));
}

#[test]
fn a_gap_is_nacked_once_and_later_frames_dropped_until_it_is_filled() {
    let mut r = ReliableReceiver::new();
    r.receive(0, Some(hello(1)));
    assert_eq!(r.receive(1, Some(point(1))), apply(1, point(1)));
    // Frame 2 lost.
    assert_eq!(
        r.receive(3, Some(point(3))),
        Received::Reply(nack(3, NackReason::OutOfOrder))
    );
    assert_eq!(r.receive(4, Some(point(4))), Received::Ignore);
    assert_eq!(r.receive(5, None), Received::Ignore);
    assert_eq!(r.stats().out_of_order, 3);
    // Go-back-N: 2, 3, 4 again.
    assert_eq!(r.receive(2, Some(point(2))), apply(2, point(2)));
    assert_eq!(r.receive(3, Some(point(3))), apply(3, point(3)));
    // A new gap is nacked again.
    assert_eq!(
        r.receive(6, Some(point(6))),
        Received::Reply(nack(6, NackReason::OutOfOrder))
    );
    assert_eq!(r.receive(4, Some(point(4))), apply(4, point(4)));
    let c = r.counters(&FrameStats::default());
    assert_eq!((c.out_of_order, c.nacks, c.duplicates), (4, 2, 0));
}

#[test]
fn sequence_numbers_wrap() {
    let mut r = ReliableReceiver::new();
    r.receive(u16::MAX - 1, Some(hello(5)));
    assert_eq!(
        r.receive(u16::MAX, Some(point(0))),
        apply(u16::MAX, point(0))
    );
    assert_eq!(r.receive(0, Some(point(1))), apply(0, point(1)));
    assert_eq!(
        r.receive(u16::MAX, Some(point(0))),
        Received::Reply(ack(u16::MAX))
    );
    assert_eq!(
        r.receive(2, Some(point(2))),
        Received::Reply(nack(2, NackReason::OutOfOrder))
    );
}

#[test]
fn sessions() {
    let mut r = ReliableReceiver::new();
    r.receive(10, Some(hello(1)));
    r.receive(11, Some(HostMsg::Engage));
    // The same Hello again: answered again (handshake is idempotent), nothing reset.
    assert_eq!(r.receive(10, Some(hello(1))), apply(10, hello(1)));
    assert_eq!(r.expected(), Some(12));
    assert_eq!(
        r.receive(11, Some(HostMsg::Engage)),
        Received::Reply(ack(11))
    );
    // A new host: new session id, its own numbering.
    assert_eq!(r.receive(0, Some(hello(2))), apply(0, hello(2)));
    assert_eq!((r.session_id(), r.expected()), (Some(2), Some(1)));
    assert_eq!(
        r.receive(1, Some(HostMsg::Engage)),
        apply(1, HostMsg::Engage)
    );
    // A refused Hello closes the session.
    assert_eq!(r.receive(7, Some(hello(3))), apply(7, hello(3)));
    assert_eq!(
        r.complete(7, Err(NackReason::SchemaMismatch)),
        nack(7, NackReason::SchemaMismatch)
    );
    assert_eq!(r.session_id(), None);
    assert_eq!(
        r.receive(8, Some(HostMsg::Engage)),
        Received::Reply(nack(8, NackReason::HandshakeRequired))
    );
    assert_eq!(r.stats().sessions, 3);
}

#[test]
fn decoder_results_feed_the_receiver() {
    let mut r = ReliableReceiver::new();
    assert_eq!(r.on_frame(Err(FrameError::Crc)), Received::Ignore);
    assert_eq!(r.on_frame(Err(FrameError::Oversize)), Received::Ignore);
    assert_eq!(r.on_frame(Ok((3, hello(4)))), apply(3, hello(4)));
    assert_eq!(
        r.on_frame(Err(FrameError::Malformed { seq: 4 })),
        Received::Reply(nack(4, NackReason::Malformed))
    );
    let frames = FrameStats {
        frames_ok: 5,
        crc_errors: 2,
        cobs_errors: 1,
        too_short: 1,
        oversize: 1,
        malformed: 1,
        ..FrameStats::default()
    };
    let c = r.counters(&frames);
    assert_eq!(
        (c.frames_ok, c.crc_errors, c.malformed, c.nacks),
        (5, 2, 4, 1)
    );
}

// ---------------------------------------------------------------------------------------------
// Sender rules

fn parse(frame: &[u8]) -> (u16, HostMsg) {
    let mut d = FrameDecoder::new();
    let mut got: Vec<_> = d.feed::<HostMsg>(frame).collect();
    assert_eq!(got.len(), 1);
    got.pop().unwrap().unwrap()
}

fn open_sender(first_seq: u16) -> ReliableSender {
    let mut s = ReliableSender::new(first_seq, RTO_US);
    assert_eq!(s.send(&HostMsg::Engage, 0), Err(SendError::NoSession));
    let (seq, f) = s.send(&hello(1), 0).unwrap();
    assert_eq!(parse(f), (first_seq, hello(1)));
    assert_eq!(
        s.send(&HostMsg::Engage, 0),
        Err(SendError::HandshakePending)
    );
    assert_eq!(
        s.on_board_msg(&hello_ack(1)),
        Some(Outcome {
            seq,
            result: Ok(())
        })
    );
    assert!(s.is_open());
    s
}

#[test]
fn the_window_bounds_frames_in_flight() {
    let mut s = open_sender(100);
    for i in 0..WINDOW as u32 {
        let (seq, f) = s.send(&point(i), 0).unwrap();
        assert_eq!(parse(f), (101 + i as u16, point(i)));
        assert_eq!(seq, 101 + i as u16);
    }
    assert_eq!(s.send(&point(99), 0), Err(SendError::WindowFull));
    // Answers for later frames do not open the window while the oldest is unanswered.
    assert!(s.on_board_msg(&ack(105)).is_some());
    assert_eq!(s.send(&point(99), 0), Err(SendError::WindowFull));
    assert_eq!(
        s.on_board_msg(&ack(101)),
        Some(Outcome {
            seq: 101,
            result: Ok(())
        })
    );
    assert_eq!(s.send(&point(8), 0).map(|(q, _)| q), Ok(109));
    assert_eq!(
        s.unanswered().as_slice(),
        &[102, 103, 104, 106, 107, 108, 109]
    );
    assert_eq!(s.in_flight(), 7);
}

#[test]
fn timeout_resends_every_unanswered_frame_oldest_first() {
    let mut s = open_sender(u16::MAX - 1);
    for i in 0..4 {
        s.send(&point(i), 1_000).unwrap();
    }
    // seqs u16::MAX, 0, 1, 2; 0 answered.
    s.on_board_msg(&ack(0));
    assert_eq!(s.poll(1_000 + RTO_US - 1), None);
    let mut again = Vec::new();
    while let Some(f) = s.poll(1_000 + RTO_US) {
        again.push(parse(f).0);
    }
    assert_eq!(again, vec![u16::MAX, 1, 2]);
    assert_eq!(s.stats().retransmissions, 3);
    assert_eq!(s.stats().timeouts, 1);
    // The timer restarted with the resend; a lost frame's timeout keeps the timeout.
    assert_eq!(s.poll(1_000 + 2 * RTO_US - 1), None);
    assert!(s.poll(1_000 + 2 * RTO_US).is_some());
}

/// When `s` next resends at or after `from` (us, in steps of 1 ms); sends the whole round.
fn resend_after(s: &mut ReliableSender, from: u64) -> u64 {
    let mut t = from;
    while s.poll(t).is_none() {
        t += 1_000;
    }
    while s.poll(t).is_some() {}
    t
}

#[test]
fn spurious_retransmissions_back_off_the_timeout_up_to_its_largest() {
    let max = zeroslack_core::protocol::reliable::RTO_MAX_US;
    let mut s = open_sender(0);
    let (mut seq, _) = s.send(&point(0), 0).unwrap();
    let mut now = 0;
    let mut gaps = Vec::new();
    for i in 1..20 {
        let t = resend_after(&mut s, now);
        gaps.push(t - now);
        // Both copies answered (the first copy was not lost): one back-off however many
        // stale answers come.
        for _ in 0..3 {
            s.on_board_msg(&ack(seq));
        }
        now = t;
        seq = s.send(&point(i), now).unwrap().0;
    }
    let expected: Vec<u64> = (0..19).map(|k| (RTO_US << k.min(20)).min(max)).collect();
    assert_eq!(gaps, expected);
    // A frame sent once and answered ends the back-off.
    s.on_board_msg(&ack(seq));
    let (_, _) = s.send(&point(99), now).unwrap();
    assert_eq!(resend_after(&mut s, now) - now, RTO_US);
}

#[test]
fn a_lost_frame_keeps_the_timeout() {
    let mut s = open_sender(0);
    let (a, _) = s.send(&point(0), 0).unwrap();
    assert_eq!(resend_after(&mut s, 0), RTO_US);
    assert_eq!(resend_after(&mut s, RTO_US), 2 * RTO_US);
    // Only the last copy arrived: one answer, no back-off.
    s.on_board_msg(&ack(a));
    s.send(&point(1), 2 * RTO_US).unwrap();
    assert_eq!(resend_after(&mut s, 2 * RTO_US), 3 * RTO_US);
}

#[test]
fn an_out_of_order_nack_resends_at_once_and_final_nacks_are_reported() {
    let mut s = open_sender(0);
    for i in 0..3 {
        s.send(&point(i), 0).unwrap(); // seqs 1, 2, 3
    }
    assert_eq!(s.on_board_msg(&nack(2, NackReason::OutOfOrder)), None);
    let again: Vec<_> = std::iter::from_fn(|| s.poll(1).map(|f| parse(f).0)).collect();
    assert_eq!(again, vec![1, 2, 3]);
    assert_eq!(s.stats().gap_nacks, 1);
    assert_eq!(
        s.on_board_msg(&nack(1, NackReason::QueueFull)),
        Some(Outcome {
            seq: 1,
            result: Err(NackReason::QueueFull)
        })
    );
    // Answers twice, or for frames never sent, are stale.
    assert_eq!(s.on_board_msg(&ack(1)), None);
    assert_eq!(s.on_board_msg(&ack(77)), None);
    assert_eq!(s.stats().stale_answers, 2);
    // Lossy board messages are not answers.
    assert_eq!(
        s.on_board_msg(&BoardMsg::Event {
            tick: 0,
            kind: EventKind::Underrun
        }),
        None
    );
}

#[test]
fn a_refused_or_mismatched_handshake_leaves_no_session() {
    let mut s = ReliableSender::new(0, RTO_US);
    s.send(&hello(1), 0).unwrap();
    // An answer for another session's Hello is stale.
    assert_eq!(s.on_board_msg(&hello_ack(2)), None);
    let mut wrong = hello_ack(1);
    if let BoardMsg::HelloAck { schema_hash, .. } = &mut wrong {
        *schema_hash ^= 1;
    }
    assert_eq!(
        s.on_board_msg(&wrong),
        Some(Outcome {
            seq: 0,
            result: Err(NackReason::SchemaMismatch)
        })
    );
    assert!(!s.is_open());
    s.send(&hello(3), 0).unwrap();
    assert_eq!(
        s.on_board_msg(&nack(1, NackReason::VersionMismatch)),
        Some(Outcome {
            seq: 1,
            result: Err(NackReason::VersionMismatch)
        })
    );
    assert_eq!(s.send(&HostMsg::Engage, 0), Err(SendError::NoSession));
}

#[test]
fn a_new_hello_abandons_the_old_session() {
    let mut s = open_sender(0);
    s.send(&point(0), 0).unwrap();
    s.send(&point(1), 0).unwrap();
    let (seq, _) = s.send(&hello(2), 0).unwrap();
    assert_eq!(s.unanswered().as_slice(), &[seq]);
    assert_eq!(s.on_board_msg(&ack(1)), None, "old session's answer");
}

#[test]
fn seq_and_gap_counters() {
    let mut c = SeqCounter::new();
    assert_eq!((c.next_seq(), c.next_seq()), (0, 1));
    let mut g = GapCounter::new();
    assert_eq!(g.observe(65_534), 0);
    assert_eq!(g.observe(65_535), 0);
    assert_eq!(g.observe(2), 2); // 0 and 1 lost across the wrap
    assert_eq!(g.observe(1), 0); // late
    assert_eq!((g.received, g.lost, g.late), (4, 2, 1));
}

// ---------------------------------------------------------------------------------------------
// Host and board over faulty links

#[derive(Debug, Clone)]
enum Fault {
    Pass,
    Drop,
    Duplicate,
    /// Flip bits of one byte (never the sync byte).
    Corrupt {
        pos: usize,
        xor: u8,
    },
    /// Hold the frame back and deliver it after the next one.
    Delay,
    /// Line noise before the frame, ended by a sync byte.
    Garbage(Vec<u8>),
}

fn arb_fault() -> impl Strategy<Value = Fault> {
    prop_oneof![
        6 => Just(Fault::Pass),
        2 => Just(Fault::Drop),
        1 => Just(Fault::Duplicate),
        2 => (any::<usize>(), 1u8..=255).prop_map(|(pos, xor)| Fault::Corrupt { pos, xor }),
        1 => Just(Fault::Delay),
        1 => proptest::collection::vec(any::<u8>(), 1..40).prop_map(Fault::Garbage),
    ]
}

/// Refused frames a decoder must count for these bytes (ended by a sync byte): one per
/// non-empty run between zeros. (A run passing the CRC-32 by chance has odds of 2^-32.)
fn bad_runs(bytes: &[u8]) -> u32 {
    bytes
        .split(|b| *b == 0)
        .filter(|run| !run.is_empty())
        .count() as u32
}

#[derive(Default)]
struct Link {
    faults: VecDeque<Fault>,
    wire: Vec<u8>,
    delayed: Option<Vec<u8>>,
    /// Refused frames the receiving decoder must count.
    expected_bad: u32,
    frames: u32,
}

impl Link {
    fn new(faults: Vec<Fault>) -> Self {
        Self {
            faults: faults.into(),
            ..Self::default()
        }
    }

    fn send(&mut self, frame: &[u8]) {
        self.frames += 1;
        match self.faults.pop_front().unwrap_or(Fault::Pass) {
            Fault::Pass => self.wire.extend_from_slice(frame),
            Fault::Drop => {}
            Fault::Duplicate => {
                self.wire.extend_from_slice(frame);
                self.wire.extend_from_slice(frame);
            }
            Fault::Corrupt { pos, xor } => {
                let mut f = frame.to_vec();
                let body = f.len() - 1;
                f[pos % body] ^= xor;
                self.expected_bad += bad_runs(&f[..body]);
                self.wire.extend_from_slice(&f);
            }
            Fault::Delay if self.delayed.is_none() => {
                self.delayed = Some(frame.to_vec());
                return;
            }
            Fault::Delay => self.wire.extend_from_slice(frame),
            Fault::Garbage(g) => {
                self.expected_bad += bad_runs(&g);
                self.wire.extend_from_slice(&g);
                self.wire.push(SYNC);
                self.wire.extend_from_slice(frame);
            }
        }
        if let Some(d) = self.delayed.take() {
            self.wire.extend_from_slice(&d);
        }
    }

    fn take(&mut self) -> Vec<u8> {
        if self.faults.is_empty()
            && let Some(d) = self.delayed.take()
        {
            self.wire.extend_from_slice(&d);
        }
        std::mem::take(&mut self.wire)
    }
}

/// The board's side: decoder, receiver and a toy application that nacks `Hold`.
struct Board {
    decoder: FrameDecoder,
    receiver: ReliableReceiver,
    seq: SeqCounter,
    applied: Vec<HostMsg>,
    telemetry_sent: u32,
}

impl Board {
    fn new() -> Self {
        Self {
            decoder: FrameDecoder::new(),
            receiver: ReliableReceiver::new(),
            seq: SeqCounter::new(),
            applied: Vec::new(),
            telemetry_sent: 0,
        }
    }

    fn reply(&mut self, msg: &BoardMsg, out: &mut Link) {
        let mut buf = [0u8; MAX_FRAME];
        out.send(encode_frame(self.seq.next_seq(), msg, &mut buf).unwrap());
    }

    fn step(&mut self, input: &[u8], out: &mut Link, tick: u32) {
        for &b in input {
            let Some(frame) = self.decoder.push_msg::<HostMsg>(b) else {
                continue;
            };
            match self.receiver.on_frame(frame) {
                Received::Apply { seq, msg } => {
                    let answer = match msg {
                        HostMsg::Hello {
                            protocol_version,
                            schema_hash,
                            session_id,
                        } => match check_hello(protocol_version, schema_hash) {
                            Ok(()) => hello_ack(session_id),
                            Err(reason) => self.receiver.complete(seq, Err(reason)),
                        },
                        HostMsg::Hold => {
                            self.applied.push(msg);
                            self.receiver.complete(seq, Err(NackReason::WrongState))
                        }
                        other => {
                            self.applied.push(other);
                            self.receiver.complete(seq, Ok(()))
                        }
                    };
                    self.reply(&answer, out);
                }
                Received::Reply(answer) => self.reply(&answer, out),
                Received::Ignore => {}
            }
        }
        if tick.is_multiple_of(7) {
            self.telemetry_sent += 1;
            let t = BoardMsg::Event {
                tick,
                kind: EventKind::Configured,
            };
            self.reply(&t, out);
        }
    }
}

fn expected_result(msg: &HostMsg) -> Result<(), NackReason> {
    match msg {
        HostMsg::Hold => Err(NackReason::WrongState),
        _ => Ok(()),
    }
}

fn arb_msg() -> impl Strategy<Value = HostMsg> {
    prop_oneof![
        any::<u32>().prop_map(point),
        Just(HostMsg::Hold),
        Just(HostMsg::GetStatus),
        Just(HostMsg::Engage),
        Just(HostMsg::Stop),
    ]
}

/// Runs a host (`msgs` after a handshake) against `board` until every message is answered.
/// Returns the host's outcomes by message index and the host's decoder.
fn run_session(
    board: &mut Board,
    msgs: &[HostMsg],
    session_id: u32,
    first_seq: u16,
    h2b: &mut Link,
    b2h: &mut Link,
) -> (Vec<Result<(), NackReason>>, FrameDecoder, GapCounter) {
    let mut host = ReliableSender::new(first_seq, RTO_US);
    let mut host_decoder = FrameDecoder::new();
    let mut gaps = GapCounter::new();
    let mut seq_of: BTreeMap<u16, usize> = BTreeMap::new();
    let mut outcomes: Vec<Option<Result<(), NackReason>>> = vec![None; msgs.len()];
    let mut next = 0usize;
    let mut hello_sent = false;
    let limit = 200_000u64;
    for step in 0..limit {
        let now_us = step * 1_000;
        // Host: answers first.
        for r in host_decoder.feed::<BoardMsg>(&b2h.take()) {
            let Ok((board_seq, msg)) = r else { continue };
            gaps.observe(board_seq);
            if let Some(Outcome { seq, result }) = host.on_board_msg(&msg) {
                if let Some(&i) = seq_of.get(&seq) {
                    assert!(outcomes[i].is_none(), "message {i} answered twice");
                    outcomes[i] = Some(result);
                } else {
                    assert_eq!(result, Ok(()), "the handshake succeeds");
                }
            }
        }
        if !hello_sent {
            let (_, f) = host.send(&hello(session_id), now_us).unwrap();
            h2b.send(f);
            hello_sent = true;
        }
        while next < msgs.len() {
            match host.send(&msgs[next], now_us) {
                Ok((seq, f)) => {
                    h2b.send(f);
                    seq_of.insert(seq, next);
                    next += 1;
                }
                Err(SendError::WindowFull | SendError::HandshakePending) => break,
                Err(e) => panic!("{e}"),
            }
        }
        while let Some(f) = host.poll(now_us) {
            h2b.send(f);
        }
        // Board.
        let input = h2b.take();
        board.step(&input, b2h, step as u32);
        if next == msgs.len() && outcomes.iter().all(Option::is_some) && host.in_flight() == 0 {
            let outcomes = outcomes.into_iter().map(Option::unwrap).collect();
            return (outcomes, host_decoder, gaps);
        }
    }
    panic!(
        "not everything answered after {limit} steps: {} of {} sent, {:?}",
        next,
        msgs.len(),
        host.stats()
    );
}

/// One fixed, hostile schedule, to be sure the faults above really bite: every kind of fault
/// in both directions, and the counts they must leave.
#[test]
fn a_hostile_schedule_is_survived_and_counted() {
    let msgs: Vec<HostMsg> = (0..40)
        .map(|i| if i % 5 == 4 { HostMsg::Hold } else { point(i) })
        .collect();
    let pattern = [
        Fault::Drop,
        Fault::Pass,
        Fault::Corrupt { pos: 3, xor: 0x40 },
        Fault::Duplicate,
        Fault::Delay,
        Fault::Pass,
        Fault::Garbage(vec![0x13, 0x00, 0x55, 0x66]),
        Fault::Corrupt { pos: 1, xor: 0xFF },
        Fault::Drop,
        Fault::Drop,
    ];
    let faults: Vec<Fault> = pattern.iter().cycle().take(200).cloned().collect();
    let mut board = Board::new();
    let mut h2b = Link::new(faults.clone());
    let mut b2h = Link::new(faults);
    let (outcomes, host_decoder, gaps) =
        run_session(&mut board, &msgs, 77, u16::MAX - 10, &mut h2b, &mut b2h);
    assert_eq!(board.applied, msgs);
    assert_eq!(
        outcomes,
        msgs.iter().map(expected_result).collect::<Vec<_>>()
    );
    assert!(h2b.expected_bad >= 40, "{}", h2b.expected_bad);
    assert_eq!(board.decoder.stats().bad_total(), h2b.expected_bad);
    let mut host_decoder = host_decoder;
    let _ = host_decoder.feed::<BoardMsg>(&b2h.take()).count();
    assert!(b2h.expected_bad >= 20, "{}", b2h.expected_bad);
    assert_eq!(host_decoder.stats().bad_total(), b2h.expected_bad);
    let rs = board.receiver.stats();
    assert!(rs.duplicates > 0 && rs.out_of_order > 0, "{rs:?}");
    assert!(gaps.lost > 0 && gaps.late > 0, "{gaps:?}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Everything the host sends is applied exactly once, in order, and its answer reaches the
    /// host exactly once; every damaged frame is counted by the decoder that saw it.
    #[test]
    fn exactly_once_in_order_over_faulty_links(
        msgs in proptest::collection::vec(arb_msg(), 0..60),
        h2b_faults in proptest::collection::vec(arb_fault(), 0..150),
        b2h_faults in proptest::collection::vec(arb_fault(), 0..150),
        first_seq in prop_oneof![Just(0u16), Just(u16::MAX - 3), any::<u16>()],
        session_id in any::<u32>(),
    ) {
        let mut board = Board::new();
        let mut h2b = Link::new(h2b_faults);
        let mut b2h = Link::new(b2h_faults);
        let (outcomes, host_decoder, gaps) =
            run_session(&mut board, &msgs, session_id, first_seq, &mut h2b, &mut b2h);
        prop_assert_eq!(&board.applied, &msgs);
        let want: Vec<_> = msgs.iter().map(expected_result).collect();
        prop_assert_eq!(outcomes, want);
        // Deliver what is still on the wires, then check the counts.
        board.step(&h2b.take(), &mut b2h, 1);
        let mut host_decoder = host_decoder;
        let _ = host_decoder.feed::<BoardMsg>(&b2h.take()).count();
        prop_assert_eq!(board.decoder.stats().bad_total(), h2b.expected_bad);
        prop_assert_eq!(host_decoder.stats().bad_total(), b2h.expected_bad);
        prop_assert_eq!(board.decoder.stats().malformed, 0);
        let c = board.receiver.counters(board.decoder.stats());
        prop_assert_eq!(c.crc_errors + c.malformed, h2b.expected_bad);
        prop_assert!(gaps.received > 0, "the host hears the board");
    }

    /// A second host (new session id, its own numbering) takes over a board that kept its
    /// state. (A link carries one host's frames at a time: when a host goes, its connection
    /// and its frames in flight go with it.)
    #[test]
    fn a_new_host_resynchronises_with_a_running_board(
        first in proptest::collection::vec(arb_msg(), 1..20),
        second in proptest::collection::vec(arb_msg(), 1..20),
        faults in proptest::collection::vec(arb_fault(), 0..60),
        seqs in (any::<u16>(), any::<u16>()),
    ) {
        let mut board = Board::new();
        let mut h2b = Link::new(faults.clone());
        let mut b2h = Link::new(faults.clone());
        run_session(&mut board, &first, 1, seqs.0, &mut h2b, &mut b2h);
        let mut h2b = Link::new(faults.clone());
        let mut b2h = Link::new(faults);
        let (outcomes, _, _) = run_session(&mut board, &second, 2, seqs.1, &mut h2b, &mut b2h);
        let want: Vec<_> = second.iter().map(expected_result).collect();
        prop_assert_eq!(outcomes, want);
        let mut all = first.clone();
        all.extend(second.iter().cloned());
        prop_assert_eq!(&board.applied, &all);
        prop_assert_eq!(board.receiver.stats().sessions, 2);
    }

    /// Any sequence of (seq, message) frames into a receiver: the applied frames carry
    /// consecutive sequence numbers from the Hello on, each applied once.
    #[test]
    fn receiver_applies_only_the_next_frame(
        start in any::<u16>(),
        offsets in proptest::collection::vec((0u16..24, any::<bool>()), 0..300),
    ) {
        let mut r = ReliableReceiver::new();
        let mut last = start;
        prop_assert_eq!(r.receive(start, Some(hello(7))), apply(start, hello(7)));
        for (off, ok) in offsets {
            let seq = start.wrapping_add(off);
            let msg = ok.then_some(HostMsg::GetStatus);
            match r.receive(seq, msg) {
                Received::Apply { seq: s, .. } => {
                    prop_assert_eq!(s, last.wrapping_add(1));
                    last = s;
                    let _ = r.complete(s, Ok(()));
                }
                Received::Reply(BoardMsg::Nack { seq: s, reason: NackReason::Malformed }) if s == last.wrapping_add(1) => {
                    last = s;
                }
                Received::Reply(_) | Received::Ignore => {}
            }
            prop_assert_eq!(r.expected(), Some(last.wrapping_add(1)));
        }
    }
}
