//! Framing and messages: golden byte streams, batch-mode decoding of a damaged stream, round
//! trips of every message variant, and property tests of the decoder.
//!
//! The golden bytes were produced by an independent reference encoder (postcard written out by
//! hand, zlib's CRC-32, a plain COBS encoder), not by this crate, so they check the wire format
//! itself.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use heapless::Vec as HVec;
use proptest::prelude::*;
use zeroslack_core::CatheterParams;
use zeroslack_core::compensate::CompensatorConfig;
use zeroslack_core::droop::Droop;
use zeroslack_core::hysteresis::{AxisHysteresis, Backlash, PiModel};
use zeroslack_core::protocol::frame::{MAX_ENCODED, MAX_RAW_FRAME};
use zeroslack_core::protocol::*;

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn frame<M: serde::Serialize>(seq: u16, msg: &M) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME];
    encode_frame(seq, msg, &mut buf).unwrap().to_vec()
}

fn decode_all<M: serde::de::DeserializeOwned>(bytes: &[u8]) -> Vec<Result<(u16, M), FrameError>> {
    let mut d = FrameDecoder::new();
    d.feed::<M>(bytes).collect()
}

fn pv<T: Copy, const N: usize>(xs: &[T]) -> HVec<T, N> {
    HVec::from_slice(xs).unwrap()
}

const SESSION: u32 = 0x1234_5678;

fn golden_host() -> Vec<(u16, HostMsg, &'static str)> {
    vec![
        (
            0,
            HostMsg::hello(SESSION),
            "010101150893e3e4ebafd7aeddee01f8acd191018da3718c00",
        ),
        (1, HostMsg::Engage, "02010601b383848900"),
        (
            2,
            HostMsg::Trajectory {
                points: pv(&[
                    TrajPoint {
                        tick: 1000,
                        ap_rad: 0.1,
                        rl_rad: -0.2,
                    },
                    TrajPoint {
                        tick: 1010,
                        ap_rad: 0.15,
                        rl_rad: -0.25,
                    },
                ]),
            },
            "0202130302e807cdcccc3dcdcc4cbef2079a99193e010780beb2f0621700",
        ),
        (3, HostMsg::GetStatus, "02030607e8f2636300"),
        (
            // If this one fails after a change to `CompensatorConfig`, update its hand-written
            // schema in protocol/schema.rs too.
            4,
            HostMsg::Configure(BoardConfig {
                compensator: CompensatorConfig::Directional {
                    width: 0.35,
                    deadband: 0.01,
                    ramp_s: 0.0,
                },
                telemetry_every_ticks: 10,
                watchdog_ms: 100,
                drive: DriveMode::Knob,
                telemetry_fields: zeroslack_core::protocol::TelemetryFields::ALL,
            }),
            "0204130901666666666666d63f7b14ae47e17a843f010101010101010c0a6401010101011bb3713b00",
        ),
        (5, HostMsg::Stop, "0205060576efe08900"),
        (
            6,
            HostMsg::Configure(BoardConfig {
                compensator: CompensatorConfig::Fitted,
                telemetry_every_ticks: 1,
                watchdog_ms: 100,
                drive: DriveMode::ZeroSlack,
                telemetry_fields: zeroslack_core::protocol::TelemetryFields::ALL,
            }),
            "020605090201640901010101f480c48f00",
        ),
        (
            7,
            HostMsg::Configure(BoardConfig {
                compensator: CompensatorConfig::Measured {
                    deadband: 0.01,
                    ramp_s: 0.05,
                },
                telemetry_every_ticks: 1,
                watchdog_ms: 100,
                drive: DriveMode::ZeroSlack,
                telemetry_fields: zeroslack_core::protocol::TelemetryFields::ALL,
            }),
            "02071509037b14ae47e17a843f9a9999999999a93f01640901010101343d075800",
        ),
        (
            8,
            HostMsg::load_calibration(&calibration_with_hysteresis()).unwrap(),
            "02083c08b81e85eb51b8ae3f2d431cebe2362a3f2d431cebe2362a3f04613255302aa9533f406798d9e6aff53b613255302aa953bf704d3223ed4310bc04010101010101011a613255302aa9533f406798d9e6af053c613255302aa953bf04010101010103f03f010101010103f03f010101010103f03f010101010104f03f0401010101049cb84001010101049cb84001010101049cb84001010101049cb840010101010103e03f0101010101033e4001010101010b08407b14ae47e17ab43f01010101013524408744e74a1857064001cdcccc3dcdcc4c3d017b14ae47e17a843f333333333333d33f9a9999999999a93f9a9999999999b93f01010101010101010101010101010101010101010101010101010101010101119a9999999999d93f333333333333d33f010101010101010101010101010101010101010101010101010101010101010a027b14ae47e17a943f010a018fc2f53c0ad7233c010101010ac5c289e104493aca5000",
        ),
        (9, HostMsg::Release, "0209060b153b426700"),
    ]
}

/// The default catheter with a 0.5 N minimum tension (the golden bytes' value) and the AP
/// axis's backlash and a two-play model measured.
fn calibration_with_hysteresis() -> CatheterParams<4> {
    let mut p = CatheterParams::<4> {
        tmin: 0.5,
        ..Default::default()
    };
    let mut m = PiModel::identity();
    m.offset_rad = 0.01;
    m.linear = 0.3;
    m.count = 2;
    m.thresholds_rad[..2].copy_from_slice(&[0.05, 0.1]);
    m.weights[..2].copy_from_slice(&[0.4, 0.3]);
    m.rate_lag_s = 0.02;
    p.hysteresis[0] = AxisHysteresis {
        backlash: Some(Backlash {
            rising_rad: 0.1,
            falling_rad: 0.05,
        }),
        model: Some(m),
        envelope: None,
        generalized: None,
        droop: Some(Droop {
            quadratic: 0.03,
            linear: 0.01,
        }),
    };
    p
}

fn golden_board() -> Vec<(u16, BoardMsg, &'static str)> {
    vec![
        (
            0,
            BoardMsg::HelloAck {
                protocol_version: PROTOCOL_VERSION,
                schema_hash: SCHEMA_HASH,
                session_id: SESSION,
                tendons: 4,
                tick_hz: 1000,
            },
            "010101180893e3e4ebafd7aeddee01f8acd1910104e80756bb4ebb00",
        ),
        (1, BoardMsg::Ack { seq: 1 }, "0201070101aeb9e4f700"),
        (
            2,
            BoardMsg::Nack {
                seq: 2,
                reason: NackReason::QueueFull,
            },
            "0202080202073287341300",
        ),
        (
            3,
            BoardMsg::Event {
                tick: 1234,
                kind: EventKind::StateChanged {
                    from: BoardState::Idle,
                    to: BoardState::Engaging,
                },
            },
            "02030405d209070102e77a48c200",
        ),
        (
            4,
            BoardMsg::Event {
                tick: 1300,
                kind: EventKind::Fault(FaultKind::TensionLow { motor: 2 }),
            },
            "02040b05940a010102ce1b490c00",
        ),
        (
            5,
            BoardMsg::Status(StatusReport {
                state: BoardState::Holding,
                tick: 5000,
                motor_pos_m: pv(&[0.001, -0.002, 0.0, 0.0005]),
                motor_force_n: pv(&[1.0, 2.0, 3.0, 4.0]),
                tension_n: pv(&[3.0, 6.0, 9.0, 12.0]),
                queue_depth: 3,
                counters: Counters {
                    frames_ok: 10,
                    crc_errors: 1,
                    malformed: 2,
                    nacks: 3,
                    duplicates: 4,
                    out_of_order: 5,
                },
                fault: None,
                catheter_attached: true,
                catheter_id: Some(2),
                pacing: Pacing {
                    late_ticks: 7,
                    max_lag_us: 12_345,
                },
            }),
            "02050e03068827046f12833a6f1203bb010101066f12033a040103803f01010240010340400104804004\
             010340400103c04001031041010a4041030a01020304050b01010207b960fca3aab900",
        ),
        (
            6,
            BoardMsg::Event {
                tick: 77,
                kind: EventKind::StateChanged {
                    from: BoardState::Releasing,
                    to: BoardState::Released,
                },
            },
            "020603054d070a0bd6d41f3200",
        ),
    ]
}

#[test]
fn schema_hash_and_version_are_pinned() {
    // Changing any message changes the hash. When this fails on purpose: bump
    // PROTOCOL_VERSION, pin the new hash here and regenerate the golden frames.
    assert_eq!(SCHEMA_HASH, 0xeeba_baba_fd79_3193);
    assert_eq!(PROTOCOL_VERSION, 8);
    assert_eq!(MAX_FRAME, 507);
}

#[test]
fn handshake_check() {
    assert_eq!(check_hello(PROTOCOL_VERSION, SCHEMA_HASH), Ok(()));
    assert_eq!(
        check_hello(PROTOCOL_VERSION + 1, SCHEMA_HASH),
        Err(NackReason::VersionMismatch)
    );
    assert_eq!(
        check_hello(PROTOCOL_VERSION, SCHEMA_HASH ^ 1),
        Err(NackReason::SchemaMismatch)
    );
    assert_eq!(
        check_hello(0, 0),
        Err(NackReason::VersionMismatch),
        "version is checked first"
    );
}

#[test]
fn compensator_schema_matches_its_serde_shape() {
    // A mirror of `CompensatorConfig`: same variant and field names, same types. Its schema
    // hash must equal the real one, and its postcard bytes the real ones.
    #[derive(serde::Serialize, postcard_schema::Schema)]
    #[allow(dead_code)]
    enum Mirror {
        None,
        Directional {
            width: f64,
            deadband: f64,
            ramp_s: f64,
        },
        Fitted,
        Measured {
            deadband: f64,
            ramp_s: f64,
        },
    }
    use postcard_schema::key::Key;
    assert_eq!(
        Key::for_path::<Mirror>("x"),
        Key::for_path::<CompensatorConfig>("x")
    );
    let real = CompensatorConfig::Directional {
        width: 0.3,
        deadband: 0.02,
        ramp_s: 0.1,
    };
    let mirror = Mirror::Directional {
        width: 0.3,
        deadband: 0.02,
        ramp_s: 0.1,
    };
    let mut a = [0u8; 64];
    let mut b = [0u8; 64];
    assert_eq!(
        postcard::to_slice(&real, &mut a).unwrap(),
        postcard::to_slice(&mirror, &mut b).unwrap()
    );
    let mut a = [0u8; 8];
    let mut b = [0u8; 8];
    assert_eq!(
        postcard::to_slice(&CompensatorConfig::None, &mut a).unwrap(),
        postcard::to_slice(&Mirror::None, &mut b).unwrap()
    );
}

#[test]
fn golden_host_frames() {
    let mut stream = Vec::new();
    for (seq, msg, want) in golden_host() {
        let got = frame(seq, &msg);
        assert_eq!(hex(&got), want, "frame {seq} ({msg:?})");
        stream.extend_from_slice(&got);
    }
    let decoded = decode_all::<HostMsg>(&stream);
    let want: Vec<_> = golden_host()
        .into_iter()
        .map(|(s, m, _)| Ok((s, m)))
        .collect();
    assert_eq!(decoded, want);
}

#[test]
fn golden_board_frames() {
    let mut stream = Vec::new();
    for (seq, msg, want) in golden_board() {
        let got = frame(seq, &msg);
        assert_eq!(hex(&got), want, "frame {seq} ({msg:?})");
        stream.extend_from_slice(&got);
    }
    let decoded = decode_all::<BoardMsg>(&stream);
    let want: Vec<_> = golden_board()
        .into_iter()
        .map(|(s, m, _)| Ok((s, m)))
        .collect();
    assert_eq!(decoded, want);
}

/// Klipper's "batch mode": one recorded byte stream with garbage and damaged frames decodes to
/// exactly these frames and errors, in this order.
#[test]
fn damaged_stream_decodes_to_exactly_the_expected_frames_and_errors() {
    let g = golden_host();
    let f = |i: usize| unhex(g[i].2);
    let mut stream = Vec::new();
    // 1. Line noise before the first sync byte: 0x13 claims 18 more bytes, there are 2.
    stream.extend_from_slice(&[0x13, 0x37, 0xff, 0x00]);
    // 2. A good frame.
    stream.extend_from_slice(&f(0));
    // 3. Engage with its last CRC byte flipped (0x89 -> 0x88).
    let mut bad_crc = f(1);
    let n = bad_crc.len();
    bad_crc[n - 2] ^= 0x01;
    stream.extend_from_slice(&bad_crc);
    // 4. The trajectory frame cut after 10 bytes, inside a COBS block, then the line
    //    recovers with a sync byte.
    stream.extend_from_slice(&f(2)[..10]);
    stream.push(0x00);
    // 5. Idle line (extra sync bytes) and a good frame.
    stream.extend_from_slice(&[0x00, 0x00]);
    stream.extend_from_slice(&f(3));
    // 6. 600 bytes without a sync byte: longer than any frame.
    stream.extend(std::iter::repeat_n(0x55, 600));
    stream.push(0x00);
    // 7. A frame whose COBS and CRC are fine but whose payload is not a host message
    //    (variant 200 does not exist).
    stream.extend_from_slice(&frame(9, &200u8));
    // 8. A good frame with nothing after it but a partial frame.
    stream.extend_from_slice(&f(5));
    stream.extend_from_slice(&f(4)[..7]);

    let mut d = FrameDecoder::new();
    let got: Vec<_> = d.feed::<HostMsg>(&stream).collect();
    let want = vec![
        Err(FrameError::Cobs),
        Ok((0, g[0].1.clone())),
        Err(FrameError::Crc),
        Err(FrameError::Cobs),
        Ok((3, HostMsg::GetStatus)),
        Err(FrameError::Oversize),
        Err(FrameError::Malformed { seq: 9 }),
        Ok((5, HostMsg::Stop)),
    ];
    assert_eq!(got, want);
    let s = *d.stats();
    assert_eq!(s.bytes, stream.len() as u64);
    assert_eq!(
        (
            s.frames_ok,
            s.crc_errors,
            s.cobs_errors,
            s.oversize,
            s.malformed
        ),
        (4, 1, 2, 1, 1)
    );
    assert_eq!(s.bad_total(), 5);
    assert_eq!(d.pending(), 7, "the partial frame waits for its sync byte");
    // The rest of the partial frame completes it.
    let rest: Vec<_> = d.feed::<HostMsg>(&f(4)[7..]).collect();
    assert_eq!(rest, vec![Ok((4, g[4].1.clone()))]);
}

#[test]
fn truncated_frames_are_cobs_or_crc_errors() {
    // The trajectory frame starts 02 02 | 13 ...: a block of one byte, then a block of 18
    // bytes ending at offset 21. A cut inside that block leaves a code byte pointing past the
    // end (COBS error); a cut at its end decodes to 20 bytes whose last four are not their
    // CRC (CRC error).
    let f = unhex(golden_host()[2].2);
    assert_eq!(&f[..3], &[0x02, 0x02, 0x13]);
    for (cut, want) in [
        (4, FrameError::Cobs),
        (10, FrameError::Cobs),
        (21, FrameError::Crc),
    ] {
        let mut t = f[..cut].to_vec();
        t.push(SYNC);
        assert_eq!(decode_all::<HostMsg>(&t), vec![Err(want)], "cut at {cut}");
    }
    let mut d = FrameDecoder::new();
    let got: Vec<_> = d.feed::<HostMsg>(&[0x03, 0x01, 0x02, 0x00]).collect();
    assert_eq!(got, vec![Err(FrameError::TooShort)]);
    assert_eq!(d.stats().too_short, 1);
}

#[test]
fn trailing_bytes_after_a_message_are_malformed() {
    // Engage is one byte; a payload of [Engage, 0x00] must not parse as Engage.
    let f = frame(7, &(1u8, 0u8));
    assert_eq!(
        decode_all::<HostMsg>(&f),
        vec![Err(FrameError::Malformed { seq: 7 })]
    );
}

#[test]
fn encode_errors_are_typed() {
    let mut tiny = [0u8; 4];
    assert_eq!(
        encode_frame(0, &HostMsg::GetStatus, &mut tiny),
        Err(EncodeError::BufferTooSmall)
    );
    // Exactly the frame's length fits; one byte less does not.
    let len = frame(0, &HostMsg::GetStatus).len();
    let mut exact = vec![0u8; len];
    assert!(encode_frame(0, &HostMsg::GetStatus, &mut exact).is_ok());
    let mut short = vec![0u8; len - 1];
    assert_eq!(
        encode_frame(0, &HostMsg::GetStatus, &mut short),
        Err(EncodeError::BufferTooSmall)
    );
    let big = [0xAAu8; MAX_PAYLOAD];
    let mut buf = [0u8; MAX_FRAME];
    // A byte string of MAX_PAYLOAD bytes plus its length prefix is one byte too many.
    assert_eq!(
        encode_frame(0, &serde_bytes(&big), &mut buf),
        Err(EncodeError::PayloadTooLarge)
    );
    assert!(encode_frame(0, &serde_bytes(&big[..MAX_PAYLOAD - 2]), &mut buf).is_ok());
}

/// Serializes a slice as a postcard byte string (varint length + bytes).
fn serde_bytes(b: &[u8]) -> impl serde::Serialize + '_ {
    struct Bytes<'a>(&'a [u8]);
    impl serde::Serialize for Bytes<'_> {
        fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            s.serialize_bytes(self.0)
        }
    }
    Bytes(b)
}

#[test]
fn largest_frames_fit_and_one_more_byte_is_oversize() {
    // The largest payload that fits.
    let payload = [0xAAu8; MAX_PAYLOAD - 2];
    let f = frame(0xFFFF, &serde_bytes(&payload));
    assert!(f.len() <= MAX_FRAME);
    let mut d = FrameDecoder::new();
    let mut results = Vec::new();
    for b in &f {
        if let Some(r) = d.push(*b) {
            results.push(r.map(|raw| (raw.seq, raw.payload.len())));
        }
    }
    assert_eq!(results, vec![Ok((0xFFFF, MAX_PAYLOAD))]);
    // MAX_ENCODED bytes before a sync byte are decoded (and refused for their content);
    // one more is oversize.
    let mut at_limit = vec![0x01u8; MAX_ENCODED];
    at_limit.push(SYNC);
    assert_eq!(decode_all::<HostMsg>(&at_limit), vec![Err(FrameError::Crc)]);
    let mut over = vec![0x01u8; MAX_ENCODED + 1];
    over.push(SYNC);
    assert_eq!(
        decode_all::<HostMsg>(&over),
        vec![Err(FrameError::Oversize)]
    );
    assert_eq!(MAX_RAW_FRAME, MAX_PAYLOAD + 6);
}

fn full_calibration() -> WireCalibration {
    let mut p = CatheterParams::<8>::symmetric(1.3e-3);
    p.kt[3] = 5.5e3;
    p.lt[7] = 0.95;
    WireCalibration::from_params(&p)
}

fn every_host_msg() -> Vec<HostMsg> {
    let max_points: HVec<TrajPoint, TRAJ_POINTS_MAX> = (0..TRAJ_POINTS_MAX as u32)
        .map(|i| TrajPoint {
            tick: u32::MAX - 100 + i,
            ap_rad: -1.0e-30 * i as f32,
            rl_rad: f32::MAX,
        })
        .collect();
    let cal = full_calibration();
    let checksum = cal.checksum().unwrap();
    vec![
        HostMsg::hello(u32::MAX),
        HostMsg::Engage,
        HostMsg::Pretension,
        HostMsg::Trajectory { points: max_points },
        HostMsg::Trajectory {
            points: HVec::new(),
        },
        HostMsg::Hold,
        HostMsg::Stop,
        HostMsg::ClearFault,
        HostMsg::GetStatus,
        HostMsg::LoadCalibration { cal, checksum },
        HostMsg::load_calibration(&CatheterParams::<4>::default()).unwrap(),
        HostMsg::Configure(BoardConfig {
            compensator: CompensatorConfig::paper(),
            telemetry_every_ticks: 0,
            watchdog_ms: u16::MAX,
            drive: DriveMode::ZeroSlack,
            telemetry_fields: zeroslack_core::protocol::TelemetryFields::ALL,
        }),
        HostMsg::Configure(BoardConfig {
            compensator: CompensatorConfig::None,
            telemetry_every_ticks: 1,
            watchdog_ms: 0,
            drive: DriveMode::Knob,
            telemetry_fields: zeroslack_core::protocol::TelemetryFields::ALL,
        }),
        HostMsg::EndTrajectory,
        HostMsg::Release,
    ]
}

fn every_board_msg() -> Vec<BoardMsg> {
    let full: PerTendon<f32> = (0..8).map(|i| i as f32 * -1.5e-3).collect();
    let mut out = vec![
        BoardMsg::HelloAck {
            protocol_version: u16::MAX,
            schema_hash: u64::MAX,
            session_id: 7,
            tendons: 8,
            tick_hz: 10_000,
        },
        BoardMsg::Ack { seq: u16::MAX },
        BoardMsg::Telemetry(Telemetry {
            tick: u32::MAX,
            desired_rad: [0.5, -0.5],
            commanded_rad: [0.6, -0.4],
            motor_setpoint_m: full.clone(),
            motor_pos_m: full.clone(),
            motor_force_n: full.clone(),
            tension_n: full.clone(),
            state: BoardState::Tracking,
        }),
    ];
    let reasons = [
        NackReason::VersionMismatch,
        NackReason::SchemaMismatch,
        NackReason::OutOfOrder,
        NackReason::WrongState,
        NackReason::NonFiniteTarget,
        NackReason::OutOfEnvelope,
        NackReason::Infeasible,
        NackReason::QueueFull,
        NackReason::BadChecksum,
        NackReason::BadCalibration,
        NackReason::TimeInPast,
        NackReason::Malformed,
        NackReason::Faulted,
        NackReason::HandshakeRequired,
    ];
    for (i, reason) in reasons.into_iter().enumerate() {
        assert!(!reason.describe().is_empty());
        out.push(BoardMsg::Nack {
            seq: i as u16,
            reason,
        });
    }
    let faults = [
        FaultKind::FollowingError { motor: 0 },
        FaultKind::TensionLow { motor: 1 },
        FaultKind::TensionHigh { motor: 2 },
        FaultKind::StrokeLimit { motor: 3 },
        FaultKind::ForceLimit { motor: 4 },
        FaultKind::EngageFailed { motor: 5 },
        FaultKind::PretensionFailed { motor: 6 },
        FaultKind::Underrun,
    ];
    for fault in faults {
        out.push(BoardMsg::Event {
            tick: 1,
            kind: EventKind::Fault(fault),
        });
        out.push(BoardMsg::Status(StatusReport {
            state: BoardState::Fault,
            tick: 2,
            motor_pos_m: full.clone(),
            motor_force_n: full.clone(),
            tension_n: full.clone(),
            queue_depth: u16::MAX,
            counters: Counters {
                frames_ok: u32::MAX,
                crc_errors: 1,
                malformed: 2,
                nacks: 3,
                duplicates: 4,
                out_of_order: 5,
            },
            fault: Some(fault),
            catheter_attached: false,
            catheter_id: None,
            pacing: Pacing {
                late_ticks: u32::MAX,
                max_lag_us: u32::MAX,
            },
        }));
    }
    for (i, state) in BoardState::ALL.into_iter().enumerate() {
        let to = BoardState::ALL[(i + 1) % BoardState::ALL.len()];
        out.push(BoardMsg::Event {
            tick: i as u32,
            kind: EventKind::StateChanged { from: state, to },
        });
    }
    for kind in [
        EventKind::FaultCleared,
        EventKind::Underrun,
        EventKind::WatchdogHold,
        EventKind::CalibrationLoaded {
            checksum: 0xDEAD_BEEF,
        },
        EventKind::Configured,
    ] {
        out.push(BoardMsg::Event { tick: 9, kind });
    }
    out
}

#[test]
fn every_message_variant_round_trips_through_a_frame() {
    let hosts = every_host_msg();
    let boards = every_board_msg();
    let mut host_stream = Vec::new();
    for (i, m) in hosts.iter().enumerate() {
        host_stream.extend(frame(i as u16, m));
    }
    let mut board_stream = Vec::new();
    for (i, m) in boards.iter().enumerate() {
        board_stream.extend(frame(u16::MAX - i as u16, m));
    }
    let got: Vec<_> = decode_all::<HostMsg>(&host_stream)
        .into_iter()
        .map(Result::unwrap)
        .collect();
    let want: Vec<_> = hosts
        .into_iter()
        .enumerate()
        .map(|(i, m)| (i as u16, m))
        .collect();
    assert_eq!(got, want);
    let got: Vec<_> = decode_all::<BoardMsg>(&board_stream)
        .into_iter()
        .map(Result::unwrap)
        .collect();
    let want: Vec<_> = boards
        .into_iter()
        .enumerate()
        .map(|(i, m)| (u16::MAX - i as u16, m))
        .collect();
    assert_eq!(got, want);
}

#[test]
fn state_names() {
    let names: Vec<_> = BoardState::ALL.iter().map(|s| s.name()).collect();
    assert_eq!(
        names,
        [
            "boot",
            "idle",
            "engaging",
            "pretensioning",
            "ready",
            "tracking",
            "holding",
            "stopping",
            "stopped",
            "fault",
            "releasing",
            "released"
        ]
    );
    for s in BoardState::ALL {
        assert_eq!(BoardState::from_name(s.name()), Some(s));
        assert_eq!(s.to_string(), s.name());
    }
    assert_eq!(BoardState::from_name("Holding"), None);
}

#[test]
fn calibration_round_trips_exactly_and_is_validated() {
    let p = CatheterParams::<4>::default();
    let cal = WireCalibration::from_params(&p);
    assert_eq!(cal.dx_m.len(), 4);
    assert_eq!(cal.to_params::<4>(), Ok(p));
    assert_eq!(
        cal.to_params::<3>(),
        Err(CalibrationError::TendonCount {
            expected: 3,
            found: 4,
            field: "dx_m"
        })
    );
    let mut bad = cal.clone();
    bad.kt_n[2] = -1.0;
    assert_eq!(
        bad.to_params::<4>(),
        Err(CalibrationError::Invalid(
            zeroslack_core::ParamError::NotPositive("kt")
        ))
    );
    let mut bad = cal.clone();
    bad.lt_m.pop();
    assert!(matches!(
        bad.to_params::<4>(),
        Err(CalibrationError::TendonCount {
            field: "lt_m",
            found: 3,
            ..
        })
    ));
    let mut bad = cal.clone();
    bad.tmin_n = f64::NAN;
    assert!(matches!(
        bad.to_params::<4>(),
        Err(CalibrationError::Invalid(_))
    ));
}

#[test]
fn calibration_checksum_is_crc32_of_its_postcard_bytes() {
    let cal = full_calibration();
    let mut buf = [0u8; MAX_PAYLOAD];
    let bytes = postcard::to_slice(&cal, &mut buf).unwrap();
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);
    // The check value of CRC-32/ISO-HDLC, to be sure of the algorithm.
    assert_eq!(crc.checksum(b"123456789"), 0xCBF4_3926);
    assert_eq!(cal.checksum(), Ok(crc.checksum(bytes)));
    assert!(cal.verify(crc.checksum(bytes)));
    let mut other = cal.clone();
    other.kt_n[0] += 1.0;
    assert!(!other.verify(crc.checksum(bytes)));
    match HostMsg::load_calibration(&CatheterParams::<4>::default()).unwrap() {
        HostMsg::LoadCalibration { cal, checksum } => assert!(cal.verify(checksum)),
        m => panic!("{m:?}"),
    }
}

fn arb_point() -> impl Strategy<Value = TrajPoint> {
    (any::<u32>(), any::<f32>(), any::<f32>()).prop_map(|(tick, ap_rad, rl_rad)| TrajPoint {
        tick,
        ap_rad,
        rl_rad,
    })
}

/// Bitwise equality, so NaN payloads count as round-tripping.
fn same_points(a: &[TrajPoint], b: &[TrajPoint]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            x.tick == y.tick
                && x.ap_rad.to_bits() == y.ap_rad.to_bits()
                && x.rl_rad.to_bits() == y.rl_rad.to_bits()
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// Any bytes: no panic, every byte consumed, at most one result per sync byte, and the
    /// counters add up.
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..2000)) {
        let mut d = FrameDecoder::new();
        let mut n = 0u32;
        let mut ok = 0u32;
        let mut feed = d.feed::<HostMsg>(&bytes);
        for r in feed.by_ref() {
            n += 1;
            if r.is_ok() {
                ok += 1;
            }
        }
        prop_assert_eq!(feed.remaining(), 0);
        let s = *d.stats();
        prop_assert_eq!(s.bytes, bytes.len() as u64);
        let zeros = bytes.iter().filter(|b| **b == 0).count() as u32;
        prop_assert!(n <= zeros);
        prop_assert_eq!(n, s.frames_ok + s.bad_total() - s.malformed);
        prop_assert_eq!(ok, s.frames_ok - s.malformed);
    }

    /// Zero-heavy garbage too (COBS code bytes hit the edge cases more often).
    #[test]
    fn small_alphabet_garbage_never_panics(
        bytes in proptest::collection::vec(prop_oneof![Just(0u8), Just(1u8), Just(2u8), Just(0xFFu8), any::<u8>()], 0..1500)
    ) {
        let mut d = FrameDecoder::new();
        let n = d.feed::<BoardMsg>(&bytes).count() as u64;
        prop_assert!(n <= bytes.len() as u64);
        prop_assert_eq!(d.stats().bytes, bytes.len() as u64);
    }

    /// After any garbage, a sync byte and a good frame decode: the decoder resynchronises.
    #[test]
    fn resynchronises_after_garbage(
        garbage in proptest::collection::vec(any::<u8>(), 0..1200),
        points in proptest::collection::vec(arb_point(), 0..=TRAJ_POINTS_MAX),
        seq in any::<u16>(),
    ) {
        let msg = HostMsg::Trajectory { points: HVec::from_slice(&points).unwrap() };
        let mut stream = garbage.clone();
        stream.push(SYNC);
        stream.extend(frame(seq, &msg));
        let got = decode_all::<HostMsg>(&stream);
        match got.last() {
            Some(Ok((s, HostMsg::Trajectory { points: p }))) => {
                prop_assert_eq!(*s, seq);
                prop_assert!(same_points(p, &points));
            }
            other => prop_assert!(false, "last result {:?}", other),
        }
    }

    /// Splitting the stream anywhere gives the same results as feeding it whole.
    #[test]
    fn chunking_does_not_matter(
        bytes in proptest::collection::vec(any::<u8>(), 0..800),
        cuts in proptest::collection::vec(any::<usize>(), 0..8),
    ) {
        let mut stream = bytes;
        stream.extend(frame(3, &HostMsg::Hold));
        stream.extend(frame(4, &HostMsg::Stop));
        let whole = decode_all::<HostMsg>(&stream);
        let mut cuts: Vec<usize> = cuts.into_iter().map(|c| c % (stream.len() + 1)).collect();
        cuts.sort_unstable();
        let mut d = FrameDecoder::new();
        let mut pieces = Vec::new();
        let mut at = 0;
        for c in cuts.into_iter().chain([stream.len()]) {
            pieces.extend(d.feed::<HostMsg>(&stream[at..c]));
            at = c;
        }
        prop_assert_eq!(pieces, whole);
    }

    /// Every single-byte corruption of a frame is refused (COBS, size or CRC), never accepted.
    #[test]
    fn any_single_byte_corruption_is_detected(
        points in proptest::collection::vec(arb_point(), 1..=TRAJ_POINTS_MAX),
        pos in any::<usize>(),
        xor in 1u8..=255,
    ) {
        let msg = HostMsg::Trajectory { points: HVec::from_slice(&points).unwrap() };
        let mut f = frame(1, &msg);
        let last = f.len() - 1;
        let i = pos % last; // never the sync byte
        f[i] ^= xor;
        f.push(SYNC); // in case the corruption removed or added a sync byte
        let got = decode_all::<HostMsg>(&f);
        prop_assert!(!got.is_empty());
        prop_assert!(got.iter().all(Result::is_err), "{:?}", got);
    }

    #[test]
    fn telemetry_round_trips(
        tick in any::<u32>(),
        vals in proptest::collection::vec(-1.0e3f32..1.0e3, 0..=8),
        d in [-3.0f32..3.0, -3.0f32..3.0],
        seq in any::<u16>(),
    ) {
        let v: PerTendon<f32> = HVec::from_slice(&vals).unwrap();
        let t = BoardMsg::Telemetry(Telemetry {
            tick,
            desired_rad: d,
            commanded_rad: [d[1], d[0]],
            motor_setpoint_m: v.clone(),
            motor_pos_m: v.clone(),
            motor_force_n: v.clone(),
            tension_n: v,
            state: BoardState::Tracking,
        });
        prop_assert_eq!(decode_all::<BoardMsg>(&frame(seq, &t)), vec![Ok((seq, t))]);
    }
}
