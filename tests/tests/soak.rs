//! Soak: continuous tracking in process, the board's `u32` tick wrapping in mid-motion, and
//! hosts connecting, running and going away against a standalone board at high speed. No
//! fault, no drift of the tracking error, no growth of memory.
//!
//! `ZEROSLACK_LONG_TESTS=1` makes them long: one simulated hour at 1 kHz in process, and 30
//! minutes of hosts against the standalone board at 20x; otherwise 2 simulated minutes and 8
//! hosts (the CI versions).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::time::{Duration, Instant};

use firmware_sim::plant::PlantConfig;
use firmware_sim::server::{self, ServerConfig};
use firmware_sim::sim::Simulator;
use host_cli::board::{Board, InProcess, Tcp, Transport};
use host_cli::experiment::{Plan, per_tick, prepare};
use host_cli::{metrics, pose};
use zeroslack_core::geometry::Axis;
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{BoardState, DriveMode, TrackerSample};

fn long() -> bool {
    std::env::var("ZEROSLACK_LONG_TESTS").is_ok_and(|v| v == "1")
}

/// Resident memory of this process (kB), from /proc.
fn rss_kb() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

/// `cycles` of the paper's 60-degree, 8 s sinusoid on alternating axes, back to back.
fn targets(cycles: usize, hz: u32) -> Vec<[f64; 2]> {
    let plan = Plan {
        ease_s: 0.0,
        cycles: 1.0,
        ..Plan::default()
    };
    let mut out = Vec::new();
    for k in 0..cycles {
        let axis = if k % 2 == 0 { Axis::Ap } else { Axis::Rl };
        let one = per_tick(&plan.sinusoid(axis).unwrap(), hz);
        out.extend_from_slice(&one[..one.len() - 1]);
    }
    out
}

/// One test at a time: the memory figures are the process's.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Streams `targets` in process; returns the mean |desired - plant| bending error (deg) of
/// each `window` ticks of board time and the resident memory (kB) at the end of each.
fn track(b: &mut Board<InProcess>, targets: &[[f64; 2]], window: u64) -> (Vec<f64>, Vec<u64>) {
    let mut minutes = Vec::new();
    let mut rss = Vec::new();
    let (mut sum, mut n) = (0.0, 0u64);
    let mut next_minute = b.board_tick().unwrap_or(0) + window;
    let lead = b.stream_lead(60);
    b.stream(targets, lead, |b| {
        while let Some((tick, t)) = b.inbox.telemetry.pop_front() {
            assert_ne!(t.state, BoardState::Fault, "fault at tick {tick}");
            if t.state == BoardState::Tracking && tick % 10 == 0 {
                let plant = b.transport().sim().plant().bending_angles();
                let e = (f64::from(t.desired_rad[0]) - plant[0])
                    .abs()
                    .max((f64::from(t.desired_rad[1]) - plant[1]).abs());
                sum += e.to_degrees();
                n += 1;
            }
            if tick >= next_minute {
                minutes.push(sum / n.max(1) as f64);
                rss.push(rss_kb());
                (sum, n) = (0.0, 0);
                next_minute += window;
            }
        }
        b.inbox.events.retain(|(_, e)| {
            assert!(
                !matches!(e, zeroslack_core::protocol::EventKind::Fault(_)),
                "{e:?}"
            );
            false
        });
        true
    })
    .unwrap();
    b.wait_for(BoardState::Holding, 10_000).unwrap();
    (minutes, rss)
}

/// Mean of the larger per-axis |desired - measured| bending angle (deg) over the tracker
/// `samples` inside the `desired` series (time s, [ap, rl] rad).
fn tracking_error_deg(desired: &[(f64, [f64; 2])], samples: &[TrackerSample]) -> f64 {
    let errors: Vec<f64> = samples
        .iter()
        .filter_map(|s| {
            let d = metrics::desired_at(desired, s.time_s)?;
            let m = pose::angles_from_quaternion(s.quaternion).ok()?;
            Some((d[0] - m[0]).abs().max((d[1] - m[1]).abs()).to_degrees())
        })
        .collect();
    assert!(
        errors.len() > 100,
        "{} tracker samples on the trajectory",
        errors.len()
    );
    errors.iter().sum::<f64>() / errors.len() as f64
}

fn no_drift(minutes: &[f64], what: &str) {
    // The first minute against the last: the same motion, the same error (within 20 %).
    let (first, last) = (minutes[0], minutes[minutes.len() - 1]);
    println!("{what}: tracking error (deg): {minutes:.2?}");
    assert!(
        last <= 1.2 * first + 0.2 && first <= 1.2 * last + 0.2,
        "{what}: first {first:.3} deg, last {last:.3} deg"
    );
}

#[test]
fn continuous_tracking_neither_faults_nor_drifts_nor_grows() {
    let _one = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let minutes = if long() { 60 } else { 3 };
    let cal = CatheterParams::<4>::default();
    let mut b = Board::connect(InProcess::new(Simulator::with_defaults().unwrap())).unwrap();
    prepare(&mut b, &cal, DriveMode::ZeroSlack).unwrap();
    let t = targets(minutes * 60 / 8 + 1, b.tick_hz());
    let (errors, rss) = track(&mut b, &t, 60_000);
    no_drift(&errors, &format!("{minutes} min in process"));
    // From the end of the first minute (the log-free host has allocated what it needs).
    let (a, z) = (rss[0], rss[rss.len() - 1]);
    println!(
        "resident memory {a} kB after the first minute, {z} kB after the last ({minutes} min)"
    );
    assert!(z <= a + 16 * 1024, "memory grew from {a} to {z} kB");
    // The run's end leaves the board ready for the next.
    let r = b.transport().sim().firmware().fault();
    assert_eq!(r, None);
    prepare(&mut b, &cal, DriveMode::ZeroSlack).unwrap();
}

#[test]
fn the_tick_counter_wraps_in_mid_motion() {
    let _one = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let cal = CatheterParams::<4>::default();
    // The board boots 30 s before its u32 tick counter wraps.
    let sim = Simulator::with_defaults()
        .unwrap()
        .starting_at_tick(u32::MAX - 30_000);
    let mut b = Board::connect(InProcess::new(sim)).unwrap();
    prepare(&mut b, &cal, DriveMode::ZeroSlack).unwrap();
    let before = b.board_tick().unwrap();
    assert!(before < 1 << 32);
    // Eight sinusoids (64 s), across the wrap.
    let t = targets(8, b.tick_hz());
    let (errors, _) = track(&mut b, &t, 16_000);
    let after = b.board_tick().unwrap();
    assert!(after > 1 << 32, "{after}");
    assert!(b.transport().sim().firmware().board_config().watchdog_ms > 0);
    assert_eq!(b.state(), Some(BoardState::Holding));
    println!("tracked from tick {before} to {after} (the board's counter wrapped at 2^32)");
    no_drift(&errors, "across the wrap");
    prepare(&mut b, &cal, DriveMode::ZeroSlack).unwrap();
}

#[test]
fn hosts_come_and_go_against_a_fast_standalone_board() {
    let _one = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    // The plant's own drifts off (friction and stiffness wandering, friction growing with
    // use: over 30 minutes at 20x, ten hours of board time, they move the tracking error
    // between 11 and 18 deg): what drifts then is the software's.
    let mut plant = PlantConfig::default();
    plant.drift.friction_rms = 0.0;
    plant.drift.stiffness_rms = 0.0;
    plant.drift.friction_wear_per_m = 0.0;
    let config = ServerConfig {
        plant,
        speed: 20.0,
        ..ServerConfig::default()
    };
    let h = server::spawn_tcp(config, "127.0.0.1:0", "127.0.0.1:0").unwrap();
    let addr = h.addr().unwrap().to_string();
    let tracker = h.tracker_addr().unwrap().to_string();
    let cal = CatheterParams::<4>::default();
    let wall = if long() {
        Duration::from_secs(30 * 60)
    } else {
        Duration::ZERO
    };
    let start = Instant::now();
    let mut hosts = 0u32;
    let mut rss = Vec::new();
    let mut errors = Vec::new();
    while hosts < 8 || start.elapsed() < wall {
        let mut b = Board::connect(Tcp::connect(&addr, Some(&tracker)).unwrap()).unwrap();
        prepare(&mut b, &cal, DriveMode::ZeroSlack)
            .unwrap_or_else(|e| panic!("host {hosts}: {e}: {:?}", h.snapshot()));
        let t = targets(1, b.tick_hz());
        let lead = b.stream_lead(60);
        let hz = f64::from(b.tick_hz());
        let (mut desired, mut samples) = (Vec::new(), Vec::new());
        let s = b
            .stream(&t, lead, |b| {
                while let Some((tick, tel)) = b.inbox.telemetry.pop_front() {
                    if tel.state == BoardState::Tracking {
                        desired.push((tick as f64 / hz, tel.desired_rad.map(f64::from)));
                    }
                }
                b.inbox.events.clear();
                samples.extend(b.transport_mut().tracker().unwrap_or_default());
                true
            })
            .unwrap_or_else(|e| panic!("host {hosts}: {e}: {:?}", h.snapshot()));
        b.wait_for(BoardState::Holding, 10_000).unwrap();
        assert_eq!(h.snapshot().fault, None, "host {hosts}");
        errors.push(tracking_error_deg(&desired, &samples));
        if hosts.is_multiple_of(10) {
            let snap = h.snapshot();
            println!(
                "host {hosts}: tick {}, tracking error {:.2} deg, holding with tensions {:.3?} N",
                snap.tick,
                errors[errors.len() - 1],
                snap.tension_n
            );
        }
        if s.late > 0 {
            println!("host {hosts}: {} of {} points late", s.late, t.len());
        }
        drop(b);
        hosts += 1;
        rss.push(rss_kb());
        let gone = Instant::now();
        while h.snapshot().host_connected {
            assert!(gone.elapsed() < Duration::from_secs(5));
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let snap = h.snapshot();
    println!(
        "{hosts} hosts in {:.1} s against the board at 20x: served {}, refused {}, resident memory {} -> {} kB",
        start.elapsed().as_secs_f64(),
        snap.hosts_served,
        snap.hosts_refused,
        rss[0],
        rss[rss.len() - 1]
    );
    // The first host's cycle starts from the freshly pretensioned catheter, its sheath not
    // yet in the friction loop the others start from: the drift is judged from the second.
    println!("first host's tracking error {:.2} deg", errors[0]);
    no_drift(&errors[1..], &format!("hosts 2 to {hosts}, one cycle each"));
    assert_eq!(snap.hosts_served, u64::from(hosts));
    assert!(rss[rss.len() - 1] <= rss[0] + 16 * 1024, "{rss:?}");
    assert!(matches!(
        snap.state,
        BoardState::Holding | BoardState::Ready
    ));
}
