//! The EM tracker's link over real byte streams (TCP on loopback, a pseudo-terminal): frames
//! corrupted, cut, duplicated or dropped on the way are counted and skipped, every good sample
//! arrives in order, and only silence longer than the stated limit fails the link.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::io::{ErrorKind, Write};
use std::net::TcpListener;
use std::time::{Duration, Instant};

use host_cli::board::TrackerLink;
use zeroslack_core::protocol::{TRACKER_FRAME_MAX, TrackerSample, encode_tracker_frame};

fn sample(seq: u64) -> TrackerSample {
    let h = 0.01 * seq as f64;
    TrackerSample {
        seq,
        time_s: 0.025 * seq as f64,
        position_m: [1e-3 * h.sin(), -2e-3, 0.062],
        quaternion: [h.cos(), h.sin(), 0.0, 0.0],
    }
}

fn frame(s: &TrackerSample) -> Vec<u8> {
    let mut buf = [0u8; TRACKER_FRAME_MAX];
    encode_tracker_frame(s, &mut buf).unwrap().to_vec()
}

/// What a faulty link delivers for samples `0..n`, the samples that must arrive, and the
/// least number of refusals: every 7th frame has a flipped bit, every 11th is dropped, every
/// 13th is cut short, every 17th good one is sent twice, and garbage (ended by a sync byte)
/// precedes every 19th.
fn faulty_stream(n: u64) -> (Vec<u8>, Vec<TrackerSample>, u64) {
    let mut wire = Vec::new();
    let mut expected = Vec::new();
    let mut refusals = 0;
    for seq in 0..n {
        let s = sample(seq);
        let mut f = frame(&s);
        if seq % 19 == 5 {
            wire.extend_from_slice(&[0x55; 40]);
            wire.push(0);
            refusals += 1;
        }
        if seq % 11 == 3 {
            continue;
        }
        if seq % 7 == 2 {
            let bit = (seq as usize * 37) % (8 * (f.len() - 1));
            f[bit / 8] ^= 1 << (bit % 8);
            refusals += 1;
        } else if seq % 13 == 4 {
            let cut = f.len() / 2;
            f.truncate(cut);
            f.push(0);
            refusals += 1;
        } else {
            expected.push(s);
            if seq % 17 == 6 {
                f.extend(frame(&s));
                refusals += 1;
            }
        }
        wire.extend_from_slice(&f);
    }
    (wire, expected, refusals)
}

/// Reads the link until `want` samples have arrived (or 10 s have passed).
fn collect(link: &mut TrackerLink, want: usize) -> Vec<TrackerSample> {
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    while got.len() < want && Instant::now() < deadline {
        got.extend(link.samples().unwrap());
        std::thread::sleep(Duration::from_millis(2));
    }
    got
}

fn check(link: &TrackerLink, got: &[TrackerSample], expected: &[TrackerSample], refusals: u64) {
    assert_eq!(got, expected, "every good sample, in order, nothing else");
    let st = link.stats();
    assert_eq!(st.samples, expected.len() as u64);
    // Every sample not delivered is accounted for as lost (a gap before a later good one).
    let last = expected.last().unwrap().seq;
    assert_eq!(st.lost, last + 1 - expected.len() as u64, "{st:?}");
    // Duplicates are refused as stale; flipped bits, cut frames and garbage by the framing.
    assert!(st.stale >= 1, "{st:?}");
    assert!(st.frames.crc_errors >= 1, "{st:?}");
    assert!(
        st.refused() >= refusals,
        "{} refused, at least {refusals}: {st:?}",
        st.refused()
    );
}

#[test]
fn corrupted_and_dropped_samples_over_tcp_are_counted_and_skipped() {
    let (wire, expected, refusals) = faulty_stream(400);
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let (done, wait) = std::sync::mpsc::channel::<()>();
    let sender = std::thread::spawn(move || {
        let (mut s, _) = listener.accept().unwrap();
        // In uneven pieces, so frames straddle reads.
        for piece in wire.chunks(173) {
            s.write_all(piece).unwrap();
            std::thread::sleep(Duration::from_micros(300));
        }
        // The connection stays open until the host has read everything.
        let _ = wait.recv();
    });
    let mut link = TrackerLink::open(&addr).unwrap();
    let got = collect(&mut link, expected.len());
    done.send(()).unwrap();
    sender.join().unwrap();
    check(&link, &got, &expected, refusals);
}

#[test]
fn corrupted_and_dropped_samples_over_a_pty_are_counted_and_skipped() {
    use nix::fcntl::OFlag;
    use nix::pty::{grantpt, posix_openpt, ptsname_r, unlockpt};
    let (wire, expected, refusals) = faulty_stream(300);
    let mut master = posix_openpt(OFlag::O_RDWR | OFlag::O_NOCTTY).unwrap();
    grantpt(&master).unwrap();
    unlockpt(&master).unwrap();
    let path = ptsname_r(&master).unwrap();
    // Opened raw by the link, as a serial tracker is.
    let mut link = TrackerLink::open(&path).unwrap();
    let (done, wait) = std::sync::mpsc::channel::<()>();
    let sender = std::thread::spawn(move || {
        for piece in wire.chunks(97) {
            master.write_all(piece).unwrap();
            std::thread::sleep(Duration::from_micros(500));
        }
        let _ = wait.recv();
    });
    let got = collect(&mut link, expected.len());
    done.send(()).unwrap();
    sender.join().unwrap();
    check(&link, &got, &expected, refusals);
}

#[test]
fn only_silence_past_the_limit_fails_the_link() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let (go_quiet, quiet) = std::sync::mpsc::channel::<()>();
    let sender = std::thread::spawn(move || {
        let (mut s, _) = listener.accept().unwrap();
        let mut seq = 0;
        // Good samples, then only garbage (refused frames are not a sign of life).
        while quiet.try_recv().is_err() {
            s.write_all(&frame(&sample(seq))).unwrap();
            seq += 1;
            std::thread::sleep(Duration::from_millis(20));
        }
        let mut bad = frame(&sample(seq));
        bad[3] ^= 0x10;
        for _ in 0..40 {
            if s.write_all(&bad).is_err() {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    });
    let limit = Duration::from_millis(300);
    let mut link = TrackerLink::open(&addr).unwrap().with_silence_limit(limit);
    // Samples every 20 ms: never silent for 300 ms.
    let t0 = Instant::now();
    let mut good = 0;
    while t0.elapsed() < Duration::from_millis(600) {
        good += link.samples().unwrap().len();
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(good >= 10, "{good} samples");
    go_quiet.send(()).unwrap();
    let quiet_at = Instant::now();
    let err = loop {
        match link.samples() {
            Ok(_) => assert!(quiet_at.elapsed() < Duration::from_secs(3), "never failed"),
            Err(e) => break e,
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let after = quiet_at.elapsed();
    assert_eq!(err.kind(), ErrorKind::TimedOut);
    // Silence counts from the last good sample, up to one period before the garbage began.
    assert!(
        after + Duration::from_millis(40) >= limit && after < limit + Duration::from_millis(300),
        "{after:?}"
    );
    let text = err.to_string();
    assert!(
        text.contains("no good sample") && text.contains("CRC"),
        "{text}"
    );
    assert!(link.stats().frames.crc_errors >= 1);
    sender.join().unwrap();
}
