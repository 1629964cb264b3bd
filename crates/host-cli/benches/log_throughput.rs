//! Logging speed and size for the paper's whole experiment: 12 runs (2 axes x 3 trials x
//! without/with compensation) of 20 s at 1 kHz, every channel (tracker at 40 Hz, 3D scene at
//! 50 Hz), JSON + zstd into a file. Target: well under 5 s of wall time for all of it.
//!
//! `cargo bench -p host-cli --bench log_throughput`
//!
//! (zstd on a worker thread, `LogOptions::compression_threads = 1`, was slower on this
//! 2-core machine: 2.7 s against 1.9 s under the same load.)
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used)]

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use host_cli::log::synthetic::{self, SyntheticRun};
use host_cli::log::{LogOptions, LogWriter};
use zeroslack_core::geometry::Axis;

const RUNS: u32 = 12;
const RUN_S: f64 = 20.0;

fn log_experiment(path: &std::path::Path, options: &LogOptions) -> (u64, u64, u64) {
    let mut log = LogWriter::create_with(path, options.clone()).unwrap();
    let mut t = 0;
    let mut ticks = 0;
    let mut messages = 0;
    for i in 0..RUNS {
        let run = SyntheticRun {
            duration_s: RUN_S,
            compensation_deg: if i % 2 == 0 { 0.0 } else { 20.0 },
            axis: if i < RUNS / 2 { Axis::Ap } else { Axis::Rl },
            trial: (i % (RUNS / 2)) / 2 + 1,
            seed: u64::from(i) + 1,
            ..SyntheticRun::default()
        };
        let (w, end) = synthetic::write_run(&mut log, &run, i, t).unwrap();
        t = end + 1_000_000_000;
        ticks += w.ticks;
        messages += w.messages;
    }
    let summary = log.finish().unwrap();
    (ticks, messages, summary.bytes)
}

fn bench(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("zeroslack-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("experiment.mcap");
    let default = LogOptions::default();
    let (ticks, messages, bytes) = log_experiment(&path, &default);
    println!(
        "paper experiment log: {RUNS} runs x {RUN_S} s at 1 kHz = {ticks} ticks, {messages} \
         messages, {bytes} bytes, {:.1} bytes/tick",
        bytes as f64 / ticks as f64
    );
    let mut g = c.benchmark_group("log");
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(20));
    g.throughput(Throughput::Elements(messages));
    g.bench_function("paper_experiment_12x20s_1kHz", |b| {
        b.iter(|| black_box(log_experiment(&path, &default)))
    });
    g.finish();
    std::fs::remove_dir_all(&dir).ok();
}

criterion_group!(benches, bench);
criterion_main!(benches);
