//! Link faults end to end: the real `zeroslack` binary streams to the standalone board through
//! a seeded proxy that cuts, stalls or outlives the host (SIGKILL). Every time the board must
//! hold within its watchdog time with every tendon between tmin/2 and tmax, and the next host
//! must run. An impaired link (bit errors with dropped and duplicated chunks; 100 ms of
//! latency with jitter; the board at 50x) must give the experiment's table of a clean one.
//!
//! `ZEROSLACK_FAULT_CYCLES` sets the number of faults (default 100), `ZEROSLACK_FAULT_SEED`
//! the seed.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use clap::Parser;
use common::proxy::{Impairment, Proxy, Rng};
use common::{board_at, wait_until};
use firmware_sim::server::{ServerConfig, ServerHandle};
use host_cli::cli::{Cli, Command as Sub};
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::BoardState;

const SPEED: f64 = 10.0;

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A 30-degree AP sinusoid of `secs` seconds (eased in by starting from 0).
fn trajectory(dir: &Path, secs: f64) -> PathBuf {
    let path = dir.join("sine.csv");
    let mut text = String::from("t_s,ap_deg,rl_deg\n");
    let n = (secs * 20.0) as usize;
    for i in 0..=n {
        let t = i as f64 / 20.0;
        let a = 30.0 * (2.0 * std::f64::consts::PI * t / 4.0).sin();
        text.push_str(&format!("{t},{a:.4},0\n"));
    }
    std::fs::write(&path, text).unwrap();
    path
}

fn zeroslack(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_zeroslack"));
    c.args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
    c
}

/// `zeroslack stream TRAJ` to the board at `addr` with its tracker, logging to `out`.
fn stream(traj: &Path, addr: &str, tracker: &str, out: &Path) -> Command {
    zeroslack(&[
        "stream",
        traj.to_str().unwrap(),
        "--connect",
        addr,
        "--tracker",
        tracker,
        "--no-progress",
        "--out",
        out.to_str().unwrap(),
    ])
}

fn finish(mut child: Child, timeout: Duration) -> String {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let _ = child.kill();
    let out = child.wait_with_output().unwrap();
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fault {
    Kill,
    Cut,
    Stall,
}

fn summary(name: &str, v: &mut [u32]) -> String {
    v.sort_unstable();
    if v.is_empty() {
        return format!("{name}: none");
    }
    format!(
        "{name}: {} faults, held {}-{} ticks after the link went silent (median {})",
        v.len(),
        v[0],
        v[v.len() - 1],
        v[v.len() / 2]
    )
}

/// One test of this file at a time: each runs a board against the wall clock, and the
/// impaired link's run in real time would otherwise share the machine with a hundred hosts
/// killed against a board at 10x, so that a starved host, not the link, let the queue run dry.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn every_link_fault_holds_within_the_watchdog_and_the_next_host_runs() {
    let _one = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let cycles = env_u64("ZEROSLACK_FAULT_CYCLES", 100);
    let seed = env_u64("ZEROSLACK_FAULT_SEED", 12);
    let dir = common::tmp_dir("link-faults");
    let traj = trajectory(&dir, 30.0);
    let h = board_at(SPEED);
    let proxy = Proxy::start(h.addr().unwrap(), Impairment::default(), seed);
    let addr = proxy.addr().to_string();
    let tracker = h.tracker_addr().unwrap().to_string();
    let cal = CatheterParams::<4>::default();
    let mut rng = Rng::new(seed);
    let mut latencies: [Vec<u32>; 3] = Default::default();
    let mut tension_range = (f64::INFINITY, f64::NEG_INFINITY);
    let mut early = 0u32;
    for cycle in 0..cycles {
        let fault = match rng.next_u64() % 3 {
            0 => Fault::Kill,
            1 => Fault::Cut,
            _ => Fault::Stall,
        };
        let out = dir.join(format!("cycle-{cycle}.mcap"));
        let child = stream(&traj, &addr, &tracker, &out).spawn().unwrap();
        let tracking = wait_until(&h, Duration::from_secs(30), |s| {
            s.state == BoardState::Tracking && s.host_connected
        });
        if tracking.is_none() {
            let text = finish(child, Duration::from_secs(1));
            panic!(
                "cycle {cycle}: the new host never got the board tracking ({:?}): {text}",
                h.snapshot()
            );
        }
        // Some motion first: up to 0.4 s of wall time (8 s of board time).
        std::thread::sleep(Duration::from_micros(rng.next_u64() % 400_000));
        let mut child = Some(child);
        let at = h.snapshot().tick;
        match fault {
            Fault::Kill => child.as_mut().unwrap().kill().unwrap(),
            Fault::Cut => proxy.cut(),
            Fault::Stall => proxy.stall(true),
        }
        let held = wait_until(&h, Duration::from_secs(5), |s| {
            s.state != BoardState::Tracking
        })
        .unwrap_or_else(|| panic!("cycle {cycle}: {fault:?}: still tracking 5 s later"));
        assert_eq!(
            held.state,
            BoardState::Holding,
            "cycle {cycle}: {fault:?}: {held:?}"
        );
        // Measured on the board's clock from the last bytes that reached it. The board may
        // have been holding already when the fault came (its watchdog fired on a hiccup of the
        // host longer than the watchdog): counted.
        if held.state_since.wrapping_sub(at) as i32 <= 0 {
            early += 1;
        } else {
            // The host's watchdog setting (ms of board time), so ticks at 1 kHz.
            let watchdog_ticks = u32::from(held.watchdog_ms);
            let after = held.state_since.wrapping_sub(held.last_rx_tick);
            assert!(
                after <= watchdog_ticks + 2,
                "cycle {cycle}: {fault:?}: held {after} ticks after the last bytes arrived: {held:?}"
            );
            latencies[fault as usize].push(after);
        }
        // Every tendon within [tmin/2, tmax] while it holds, once the guard's allowance (the
        // tension floor's whole travel at its rate, then 500 ms) has passed; no fault.
        // Counted from the hold now in force: a board found holding early may have resumed
        // tracking on the host's next batch and held again when the fault came.
        let settle = {
            let fw = ServerConfig::default().firmware;
            let floor_s = fw.floor_travel_m / fw.floor_speed_m_per_s;
            fw.tension_low_ticks + (floor_s * f64::from(fw.tick_hz)).ceil() as u32
        };
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let s = h.snapshot();
            assert!(
                Instant::now() < deadline,
                "cycle {cycle}: {fault:?}: no steady hold: {s:?}"
            );
            let from = s.state_since.wrapping_add(settle);
            let until = from.wrapping_add(100);
            if s.state != BoardState::Holding || s.tick.wrapping_sub(from) > u32::MAX / 2 {
                assert_ne!(
                    s.state,
                    BoardState::Fault,
                    "cycle {cycle}: {fault:?}: {s:?}"
                );
                std::thread::sleep(Duration::from_micros(500));
                continue;
            }
            assert_ne!(
                s.state,
                BoardState::Fault,
                "cycle {cycle}: {fault:?}: {s:?}"
            );
            for t in s.tension_n {
                tension_range = (tension_range.0.min(t), tension_range.1.max(t));
                assert!(
                    (0.5 * cal.tmin..=cal.tmax).contains(&t),
                    "cycle {cycle}: {fault:?}: tension {t} N outside [tmin/2, tmax]: {s:?}"
                );
            }
            if s.tick.wrapping_sub(until) < u32::MAX / 2 {
                break;
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        if fault == Fault::Stall {
            child.as_mut().unwrap().kill().unwrap();
            proxy.cut();
            proxy.stall(false);
        }
        let _ = finish(child.take().unwrap(), Duration::from_secs(10));
        wait_until(&h, Duration::from_secs(5), |s| !s.host_connected).unwrap();
    }
    // And a host runs to the end afterwards, leaving the board ready for the next.
    let short = trajectory(&dir, 2.0);
    let out = dir.join("last.mcap");
    let ok = stream(&short, &addr, &tracker, &out).output().unwrap();
    assert!(
        ok.status.success(),
        "{}{}",
        String::from_utf8_lossy(&ok.stdout),
        String::from_utf8_lossy(&ok.stderr)
    );
    end_state_is_ready(&h);
    let names = ["SIGKILL", "cut", "stall"];
    for (name, v) in names.iter().zip(latencies.iter_mut()) {
        println!("{}", summary(name, v));
    }
    println!(
        "{cycles} faults (seed {seed}), board at {SPEED}x: tensions while holding {:.3}-{:.3} N; {early} found the board holding already",
        tension_range.0, tension_range.1
    );
}

/// After a run that succeeded the board holds (or is ready) and stays so: no fault latches
/// from the run's own end, checked for 2 s of board time.
fn end_state_is_ready(h: &ServerHandle) {
    let until = h.snapshot().tick.wrapping_add(2_000);
    loop {
        let s = h.snapshot();
        assert!(
            matches!(s.state, BoardState::Holding | BoardState::Ready),
            "the board left the run's end state: {s:?}"
        );
        if s.tick.wrapping_sub(until) < u32::MAX / 2 {
            return;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// The short experiment with `extra` flags on a board at `speed` through a proxy impairing
/// its link by `imp`: the table of the clean in-process run, the board's counters seeing the
/// bad frames, the board ready afterwards.
///
/// A board that fell behind its clock (ticks run later than their bound: this machine too
/// loaded for the board's speed) does not run the trajectory in the time asked for, so its
/// run proves nothing either way: it is reported and run again on a fresh board, at most
/// [`ATTEMPTS`] times, and the case is skipped, saying so, when none kept its clock.
fn impaired_experiment(
    name: &str,
    speed: f64,
    imp: Impairment,
    extra: &[&str],
    clean: &serde_json::Value,
) {
    for attempt in 1..=ATTEMPTS {
        let h = common::board_with(ServerConfig {
            speed,
            plant: common::without_drifts(),
            ..ServerConfig::default()
        });
        let late_before = h.snapshot().pacing.late_ticks;
        let run = std::panic::AssertUnwindSafe(|| impaired_run(name, &h, imp, extra, clean));
        let outcome = std::panic::catch_unwind(run);
        let p = h.snapshot().pacing;
        let late = p.late_ticks - late_before;
        match outcome {
            Ok(()) => return,
            Err(_) if late > 0 => println!(
                "{name}: attempt {attempt}: the board fell behind its clock ({late} late ticks, worst lag {:.1} ms): the machine is too loaded for {speed}x; its result does not count",
                f64::from(p.max_lag_us) / 1e3
            ),
            Err(e) => std::panic::resume_unwind(e),
        }
    }
    println!("skipped: {name}: the board fell behind its clock in all {ATTEMPTS} attempts");
}

/// Runs of an impaired case, each on a fresh board, before it is skipped as beyond what this
/// machine can run in real time.
const ATTEMPTS: u32 = 3;

/// One run of [`impaired_experiment`] on the board `h`.
fn impaired_run(
    name: &str,
    h: &ServerHandle,
    imp: Impairment,
    extra: &[&str],
    clean: &serde_json::Value,
) {
    let dir = common::tmp_dir("impaired");
    let proxy = Proxy::start(h.addr().unwrap(), imp, 7);
    let tracker = h.tracker_addr().unwrap().to_string();
    let log = dir.join(format!("{name}.mcap"));
    let result = common::short_experiment(&proxy.addr().to_string(), &tracker, extra, &log);
    let table = match result {
        Ok(t) => t,
        Err(e) => panic!("{name}: {e}: the board: {:?}", h.snapshot()),
    };
    common::tables_close(clean, &table, name);
    // The host's decoder counted a prefix of the frames the proxy delivered to it (it stops
    // reading when it closes): those frames' clean ones as received, every damaged one as
    // refused.
    let link = &table["board_link"];
    let n = |key: &str| link[key].as_u64().unwrap();
    let (received, refused) = (
        n("frames") - n("not_a_message"),
        n("crc_errors") + n("framing_errors") + n("not_a_message"),
    );
    let read = (received + refused) as usize;
    // The proxy counts a chunk once written, so the host may read it first.
    let counted = Instant::now();
    while proxy.to_host.first_frames(read).is_none() && counted.elapsed() < Duration::from_secs(2) {
        std::thread::sleep(Duration::from_millis(1));
    }
    assert_eq!(
        proxy.to_host.first_frames(read),
        Some((received, refused)),
        "{name}: the host's (received, refused) against the proxy's (clean, damaged) first {read} frames it delivered: {link}"
    );
    // Every corrupted frame was refused by the board's or the host's CRC, none accepted as
    // good: the table matches, and the counters saw the bad frames.
    // Asked on a clean connection to the board, once the proxy's is closed.
    proxy.cut();
    wait_until(h, Duration::from_secs(5), |s| !s.host_connected).unwrap();
    let status = |k: u32| {
        let json = dir.join(format!("{name}-status-{k}.json"));
        let argv = [
            "zeroslack",
            "status",
            "--json",
            json.to_str().unwrap(),
            "--connect",
            &h.addr().unwrap().to_string(),
        ];
        let Sub::Status(a) = Cli::try_parse_from(argv).unwrap().command else {
            panic!()
        };
        host_cli::status::run(&a).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
        wait_until(h, Duration::from_secs(5), |s| !s.host_connected).unwrap();
        let n = |key: &str| v[key].as_u64().unwrap();
        (
            n("frames"),
            n("crc_errors") + n("malformed"),
            n("duplicates"),
        )
    };
    // The board's counters are its own since it booted: this run's and then those of each
    // status session, which a second one measures.
    let (ok1, bad1, duplicates) = status(1);
    let (ok2, bad2, _) = status(2);
    let (proxied_ok, proxied_bad) = (ok1 - (ok2 - ok1), bad1 - (bad2 - bad1));
    let get = |c: &std::sync::atomic::AtomicU64| c.load(std::sync::atomic::Ordering::Relaxed);
    let (frames, clean) = (
        get(&proxy.to_board.frames),
        get(&proxy.to_board.clean_frames),
    );
    println!(
        "{name}: host->board {} impairments, {frames} frames delivered of which {clean} clean; the board accepted {proxied_ok} and refused {proxied_bad} ({duplicates} duplicates); board->host {} impairments, the host received {received} and refused {refused} ({} lost, {} late points); table {}",
        proxy.to_board.events(),
        proxy.to_host.events(),
        n("lost"),
        n("late_points"),
        serde_json::json!({"no_comp": table["no_comp"], "comp": table["comp"]}),
    );
    // Every frame the proxy delivered intact was accepted and every other one refused: the
    // counters account for each.
    assert_eq!(
        (proxied_ok, proxied_bad),
        (clean, frames - clean),
        "{name}: the board's (accepted, refused) against the proxy's (clean, damaged) frames"
    );
    assert_eq!(bad2, bad1, "a clean status session counted bad frames");
    end_state_is_ready(h);
    common::python_check(&[&log], &[]);
}

/// A standalone board's plant runs from its start, so its drifts are at other values than an
/// in-process run's when the experiment begins (by tens of seconds of plant time at 50x); the
/// tables are compared on a plant without drifts ([`common::without_drifts`]), so that they
/// differ by the link alone.
#[test]
fn an_impaired_link_gives_the_table_of_a_clean_one() {
    let _one = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let dir = common::tmp_dir("impaired-clean");
    let plant = dir.join("steady.toml");
    std::fs::write(&plant, common::without_drifts().to_toml().unwrap()).unwrap();
    let clean = common::short_experiment(
        "",
        "",
        &["--plant", plant.to_str().unwrap()],
        &dir.join("clean.mcap"),
    )
    .unwrap();
    impaired_experiment(
        "bit errors 1e-3, 1 % dropped and duplicated chunks",
        // Real time, as a bench's link is: at 1e-3 per byte a third of the 32-point batches
        // are corrupted, and each loss costs the go-back-N link a round of retransmissions;
        // at a few times real time those rounds outlast the queue (the experiment then fails
        // naming the underrun).
        1.0,
        Impairment {
            bit_error_per_byte: 1e-3,
            drop_chunk: 0.01,
            dup_chunk: 0.01,
            ..Impairment::default()
        },
        &[],
        &clean,
    );
    impaired_experiment(
        "100 ms latency, 20 ms jitter, real time",
        1.0,
        Impairment {
            latency: Duration::from_millis(100),
            jitter: Duration::from_millis(20),
            ..Impairment::default()
        },
        &[],
        &clean,
    );
    // At 50x the host reads and logs every tick's telemetry 50 times as fast, and the 768
    // points of lead are 15 ms of wall time: a frame every 10 ticks and a point every 4 (the
    // lead then 61 ms; off by at most 0.0003 deg from the dense trajectory) keep that within
    // a loaded machine's reach.
    impaired_experiment(
        "board at 50x",
        50.0,
        Impairment::default(),
        &["--telemetry-every", "10", "--point-every", "4"],
        &clean,
    );
}

/// A link that stalls mid-stream and comes back: the board holds where it was (its queue ran
/// dry, or its watchdog held). The rest of the ramp no longer starts there: the board
/// refuses it (the stream fails) or, when the host's next point is far enough ahead, takes
/// it (the stream ends with a warning). Either way the host reports the hold, when and why,
/// never the refusal that followed, and leaves the board holding, ready for the next stream.
#[test]
fn a_stream_the_board_stopped_following_is_reported_by_its_hold() {
    let _one = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let dir = common::tmp_dir("stopped-following");
    let ramp = dir.join("ramp.csv");
    std::fs::write(&ramp, "t_s,ap_deg,rl_deg\n0,0,0\n6,60,0\n").unwrap();
    let h = board_at(1.0);
    let proxy = Proxy::start(h.addr().unwrap(), Impairment::default(), 3);
    let addr = proxy.addr().to_string();
    let tracker = h.tracker_addr().unwrap().to_string();
    let out = dir.join("ramp.mcap");
    let child = stream(&ramp, &addr, &tracker, &out).spawn().unwrap();
    wait_until(&h, Duration::from_secs(30), |s| {
        s.state == BoardState::Tracking
    })
    .expect("the board never started tracking");
    std::thread::sleep(Duration::from_millis(1_500));
    proxy.stall(true);
    let held = wait_until(&h, Duration::from_secs(5), |s| {
        s.state != BoardState::Tracking
    })
    .expect("still tracking 5 s into the stall");
    assert_eq!(held.state, BoardState::Holding, "{held:?}");
    std::thread::sleep(Duration::from_millis(1_000));
    proxy.stall(false);
    let started = Instant::now();
    let text = finish(child, Duration::from_secs(20));
    println!("{text}");
    assert!(
        started.elapsed() < Duration::from_secs(20),
        "the host did not give up: {text}"
    );
    assert!(
        text.contains("the stream: the board stopped following the trajectory")
            && (text.contains("ran dry") || text.contains("watchdog"))
            && !text.contains("rate limit"),
        "{text}"
    );
    assert_eq!(h.snapshot().state, BoardState::Holding);
    let short = trajectory(&dir, 2.0);
    let o = stream(&short, &addr, &tracker, &dir.join("next.mcap"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    end_state_is_ready(&h);
    std::fs::remove_dir_all(&dir).unwrap();
}
