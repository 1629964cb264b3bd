//! Throughput of the firmware and the plant in one process: simulated seconds per wall-clock
//! second while tracking, with the 1 kHz board tick, the 10 kHz plant substep, telemetry
//! every tick, and a host that streams 32-point trajectory batches through the core's
//! reliable sender and decodes every byte the board sends.
//!
//! Run: `cargo bench -p firmware-sim --bench firmware`. Criterion reports the time for one
//! simulated second (1000 ticks, 10 000 plant substeps); the bench also prints the real-time
//! factor (1 s divided by that time) of the fastest and the median of repeated runs: this
//! machine is a VM whose cores are shared, and single runs vary by tens of percent. Target:
//! at least 1000x real time.
//!
//! The host is not part of firmware + plant, so the bench also measures the board alone: the
//! bytes the host wrote at every tick of a recorded run are replayed, at the same ticks, into
//! a simulator in the same starting state (the run is deterministic, and the replay is
//! checked to end in the same plant state), and the board's output is encoded into the pipe
//! as before but not decoded. Both figures are printed.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use firmware_sim::plant::PlantConfig;
use firmware_sim::sim::Simulator;
use zeroslack_core::params::CatheterParams;
use zeroslack_core::protocol::{
    BoardMsg, BoardState, FrameDecoder, HostMsg, ReliableSender, TRAJ_POINTS_MAX, TrajPoint,
};
use zeroslack_firmware::FirmwareConfig;

/// The host side of the run: reliable sender, decoder and the stream's progress.
struct Host {
    sim: Simulator,
    sender: ReliableSender,
    decoder: FrameDecoder,
    rx: Vec<u8>,
    next_tick: u32,
    telemetry: u64,
    /// When recording: the bytes written to the board before each tick, one entry per tick.
    recorded: Option<Vec<Vec<u8>>>,
    pending: Vec<u8>,
}

impl Host {
    fn now_us(&self) -> u64 {
        u64::from(self.sim.board_tick()) * 1000
    }

    fn pump(&mut self) {
        self.rx.clear();
        self.sim.host_read(&mut self.rx);
        for b in &self.rx {
            if let Some(Ok((_, msg))) = self.decoder.push_msg::<BoardMsg>(*b) {
                if matches!(msg, BoardMsg::Telemetry(_)) {
                    self.telemetry += 1;
                }
                let _ = self.sender.on_board_msg(&msg);
            }
        }
        let now = self.now_us();
        while let Some(f) = self.sender.poll(now) {
            let f = f.to_vec();
            self.write(&f);
        }
    }

    fn write(&mut self, bytes: &[u8]) {
        self.sim.host_write(bytes);
        if self.recorded.is_some() {
            self.pending.extend_from_slice(bytes);
        }
    }

    fn send(&mut self, msg: &HostMsg) {
        let now = self.now_us();
        let (_, f) = self.sender.send(msg, now).expect("send");
        let f = f.to_vec();
        self.write(&f);
    }

    fn tick(&mut self) {
        if let Some(r) = self.recorded.as_mut() {
            r.push(std::mem::take(&mut self.pending));
        }
        self.sim.tick().unwrap();
        self.pump();
    }

    /// One simulated second of tracking a 30 degree, 0.5 Hz sinusoid in both planes,
    /// keeping ~64 ms of points queued ahead of the board.
    fn one_second(&mut self) {
        for _ in 0..1000 {
            let now = self.sim.board_tick();
            if self.next_tick < now + 64 && self.sender.in_flight() < 4 {
                let mut points = heapless::Vec::new();
                for _ in 0..TRAJ_POINTS_MAX {
                    let t = f64::from(self.next_tick) * 1e-3;
                    let a = 30f64.to_radians();
                    let w = std::f64::consts::PI;
                    let _ = points.push(TrajPoint {
                        tick: self.next_tick,
                        ap_rad: (a * (w * t).sin()) as f32,
                        rl_rad: (a * (w * t).cos() - a) as f32,
                    });
                    self.next_tick += 1;
                }
                self.send(&HostMsg::Trajectory { points });
            }
            self.tick();
        }
    }
}

fn ready_host(fw: FirmwareConfig) -> Host {
    let sim = Simulator::new(PlantConfig::default(), CatheterParams::default(), fw).unwrap();
    let mut h = Host {
        sim,
        sender: ReliableSender::new(0, 20_000),
        decoder: FrameDecoder::new(),
        rx: Vec::new(),
        next_tick: 0,
        telemetry: 0,
        recorded: None,
        pending: Vec::new(),
    };
    h.tick();
    h.send(&HostMsg::hello(1));
    for _ in 0..5 {
        h.tick();
    }
    h.send(&HostMsg::Engage);
    for _ in 0..20_000 {
        h.tick();
        if h.sim.firmware().state() == BoardState::Ready {
            break;
        }
    }
    assert_eq!(h.sim.firmware().state(), BoardState::Ready);
    h.next_tick = h.sim.board_tick() + 10;
    h
}

fn bench(c: &mut Criterion) {
    let mut host = ready_host(FirmwareConfig::default());
    host.one_second();
    assert_eq!(host.sim.firmware().state(), BoardState::Tracking);
    c.bench_function("firmware + plant: 1 simulated second of tracking", |b| {
        b.iter(|| black_box(&mut host).one_second())
    });
    assert_eq!(
        host.sim.firmware().state(),
        BoardState::Tracking,
        "the run must still be tracking: {:?}",
        host.sim.firmware().fault()
    );

    report(&mut host, "telemetry every tick");
    // The same run without telemetry: the share of the run the telemetry stream costs.
    let mut fw = FirmwareConfig::default();
    fw.boot_config.telemetry_every_ticks = 0;
    let mut quiet = ready_host(fw);
    quiet.one_second();
    report(&mut quiet, "telemetry off");

    board_alone(c);
}

/// The board alone: a recorded host's bytes replayed into the simulator at the same ticks;
/// the board encodes its answers and telemetry into the pipe, nobody decodes them.
fn board_alone(c: &mut Criterion) {
    let seconds = 21;
    let mut host = ready_host(FirmwareConfig::default());
    let start = host.sim.clone();
    host.recorded = Some(Vec::new());
    for _ in 0..seconds {
        host.one_second();
    }
    let script = host.recorded.take().unwrap();
    assert_eq!(script.len(), seconds * 1000);

    let mut sink = Vec::new();
    // The replay reproduces the recorded run exactly.
    let mut check = start.clone();
    replay(&mut check, &script, &mut sink);
    assert_eq!(
        check.plant().rod_positions(),
        host.sim.plant().rod_positions()
    );
    assert_eq!(check.firmware().state(), BoardState::Tracking);

    // Criterion: consecutive simulated seconds of the recorded run, as an experiment runs
    // them (the state carries over; after the last recorded second the run starts again from
    // a copy of the start, outside the timing). Timing fresh copies instead would measure a
    // board whose state is not in the cache, which no run is.
    c.bench_function(
        "firmware + plant + board encoding (host replayed): 1 simulated second",
        |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                let mut sim = start.clone();
                let mut chunks = script.chunks(1000);
                for _ in 0..iters {
                    let chunk = match chunks.next() {
                        Some(c) => c,
                        None => {
                            sim = start.clone();
                            chunks = script.chunks(1000);
                            chunks.next().unwrap()
                        }
                    };
                    let t0 = Instant::now();
                    replay(black_box(&mut sim), chunk, &mut sink);
                    total += t0.elapsed();
                }
                total
            })
        },
    );

    // All 21 recorded seconds, replayed in 7 runs of 3 s each from the matching recorded
    // state, 5 times over: the fastest run is what the machine can do, the median what it
    // did (this VM shares its cores, so single runs vary by tens of percent).
    let mut starts = vec![start.clone()];
    for chunk in script.chunks(3000).take(6) {
        let mut next = starts.last().cloned().unwrap();
        replay(&mut next, chunk, &mut sink);
        starts.push(next);
    }
    let mut runs = Vec::new();
    for _ in 0..5 {
        for (from, chunk) in starts.iter().zip(script.chunks(3000)) {
            let mut sim = from.clone();
            let t0 = Instant::now();
            replay(&mut sim, chunk, &mut sink);
            runs.push(t0.elapsed().as_secs_f64() / chunk.len() as f64);
            assert_eq!(sim.firmware().state(), BoardState::Tracking);
        }
    }
    runs.sort_by(f64::total_cmp);
    let best = runs.first().copied().unwrap();
    let median = runs.get(runs.len() / 2).copied().unwrap();
    println!(
        "firmware + plant + board encoding (host replayed, telemetry every tick), {} runs of \
         3 simulated s: best {:.3} us per 1 ms tick ({:.0}x real time), median {:.3} us \
         ({:.0}x)",
        runs.len(),
        best * 1e6,
        1e-3 / best,
        median * 1e6,
        1e-3 / median,
    );
}

/// Runs 20 simulated seconds, one at a time, and prints the fastest and the median second.
fn report(host: &mut Host, what: &str) {
    let telemetry0 = host.telemetry;
    let mut runs = Vec::new();
    for _ in 0..20 {
        let t0 = Instant::now();
        host.one_second();
        runs.push(t0.elapsed().as_secs_f64());
    }
    assert_eq!(
        host.sim.firmware().state(),
        BoardState::Tracking,
        "{:?}",
        host.sim.firmware().fault()
    );
    runs.sort_by(f64::total_cmp);
    let best = runs.first().copied().unwrap();
    let median = runs.get(runs.len() / 2).copied().unwrap();
    println!(
        "firmware + plant + host ({what}; {} telemetry frames decoded), 20 simulated s: best \
         {:.3} us per 1 ms tick ({:.0}x real time), median {:.3} us ({:.0}x)",
        host.telemetry - telemetry0,
        best * 1e3,
        1.0 / best,
        median * 1e3,
        1.0 / median,
    );
}

/// Writes each tick's recorded bytes to the board and runs the tick; the board's output is
/// moved out of the pipe and dropped.
fn replay(sim: &mut Simulator, chunks: &[Vec<u8>], sink: &mut Vec<u8>) {
    for bytes in chunks {
        sim.host_write(bytes);
        sim.tick().unwrap();
        sink.clear();
        sim.host_read(sink);
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
