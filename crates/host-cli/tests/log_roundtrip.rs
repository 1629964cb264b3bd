//! Writes MCAP logs with every channel, reads them back with the Rust reader and (when
//! `ZEROSLACK_PYTHON` names an interpreter with the `mcap` and `jsonschema` packages) with the
//! independent Python reader, which validates every message against its channel's schema.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

mod common;

use std::path::Path;

use common::{python_check, tmp_dir};

use foxglove::Encode;
use host_cli::log::foxglove::{self as fox, Severity};
use host_cli::log::synthetic::{self, SyntheticRun};
use host_cli::log::{
    EventRecord, Log, LogOptions, LogWriter, StatusRecord, TipMeasuredRecord, Topic,
};

fn write_all_channels(path: &Path, run: &SyntheticRun) -> u64 {
    let mut log = LogWriter::create(path).unwrap();
    let (w, end) = synthetic::write_run(&mut log, run, 0, 1_000_000_000).unwrap();
    log.write(
        end,
        &EventRecord {
            tick: (end / 1_000_000) as u32,
            kind: "state_changed".into(),
            detail: "tracking -> holding".into(),
        },
    )
    .unwrap();
    log.write(
        end,
        &fox::board_log(end, Severity::Error, "fault", "OverTension"),
    )
    .unwrap();
    log.write(
        end,
        &StatusRecord {
            state: "holding".into(),
            tick: (end / 1_000_000) as u32,
            queue_depth: 0,
            frames_ok: 120,
            crc_errors: 1,
            malformed: 0,
            nacks: 1,
            duplicates: 0,
            out_of_order: 0,
            retransmissions: 1,
            fault: String::new(),
        },
    )
    .unwrap();
    let mut meta = std::collections::BTreeMap::new();
    meta.insert("l0_mm".to_owned(), "60".to_owned());
    log.write_metadata("calibration", meta).unwrap();
    assert!(log.partial_path().exists() && !path.exists());
    let summary = log.finish().unwrap();
    assert_eq!(summary.total_messages(), w.messages + 3);
    assert!(path.exists());
    assert!(!host_cli::log::writer::partial_path(path).unwrap().exists());
    w.ticks
}

#[test]
fn every_channel_round_trips_and_meets_the_size_target() {
    let dir = tmp_dir("roundtrip");
    let path = dir.join("all.mcap");
    let run = SyntheticRun::default();
    let ticks = write_all_channels(&path, &run);
    assert_eq!(ticks, 10_000);

    let log = Log::read(&path).unwrap();
    assert!(!log.truncated);
    for t in Topic::ALL {
        assert!(log.count(t) > 0, "no message on {}", t.name());
    }
    assert_eq!(log.targets.len(), 10_000);
    assert_eq!(log.motors.len(), 10_000);
    assert_eq!(log.tip_measured.len(), 400);
    assert_eq!(log.scenes.len(), 500);
    assert_eq!(log.transforms.len(), 800);
    assert_eq!(log.runs.len(), 2);
    // Values come back rounded to 1e-4.
    let (t, first) = &log.targets[1];
    assert_eq!(*t, 1_001_000_000);
    let expect = 45.0 * (2.0 * std::f64::consts::PI * 0.001 / 8.0).sin();
    assert!((first.desired_ap_deg - expect).abs() <= 0.5e-4 + 1e-12);
    assert_eq!(log.motors[5].1.position_mm.len(), 4);
    // Log time is monotonic per channel.
    assert!(log.targets.windows(2).all(|w| w[0].0 < w[1].0));

    let bytes = std::fs::metadata(&path).unwrap().len();
    let per_tick = bytes as f64 / ticks as f64;
    println!(
        "log size: {bytes} bytes for {ticks} ticks at 1 kHz (+ tracker 40 Hz, scene 50 Hz): \
         {per_tick:.1} bytes/tick"
    );
    assert!(per_tick <= 300.0, "{per_tick:.1} bytes/tick > 300");

    python_check(&[&path], &[]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The Foxglove channels carry exactly the schemas and encoding the Foxglove SDK gives for
/// its types, and their messages decode as those types.
#[test]
fn foxglove_channels_carry_the_sdks_schemas() {
    let dir = tmp_dir("foxglove-schemas");
    let path = dir.join("fox.mcap");
    let run = SyntheticRun {
        duration_s: 1.0,
        ..SyntheticRun::default()
    };
    write_all_channels(&path, &run);
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let sdk = [
        ("/transforms", fox::FrameTransform::get_schema().unwrap()),
        ("/scene", fox::SceneUpdate::get_schema().unwrap()),
        ("/board/log", fox::LogMessage::get_schema().unwrap()),
    ];
    for (topic, want) in &sdk {
        let channel = summary
            .channels
            .values()
            .find(|c| c.topic == *topic)
            .unwrap_or_else(|| panic!("no channel {topic}"));
        let got = channel.schema.as_ref().unwrap();
        assert_eq!(got.name, want.name, "{topic}");
        assert_eq!(got.encoding, want.encoding, "{topic}");
        assert_eq!(
            got.data.as_ref(),
            want.data.as_ref(),
            "{topic}: schema bytes differ"
        );
        assert_eq!(
            channel.message_encoding,
            fox::FrameTransform::get_message_encoding(),
            "{topic}"
        );
    }
    let log = Log::read(&path).unwrap();
    assert_eq!(log.transforms.len() as u64, log.count(Topic::Transforms));
    assert_eq!(log.scenes.len() as u64, log.count(Topic::Scene));
    let (_, line) = &log.board_log[0];
    assert_eq!(line.message, "fault: OverTension");
    assert_eq!(line.level, foxglove::schemas::log::Level::Error as i32);
    python_check(&[&path], &[]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_killed_run_leaves_a_readable_partial_file() {
    let dir = tmp_dir("killed");
    let path = dir.join("killed.mcap");
    let options = LogOptions::default();
    let mut log = LogWriter::create_with(&path, options).unwrap();
    let run = SyntheticRun {
        duration_s: 3.5,
        ..SyntheticRun::default()
    };
    synthetic::write_run(&mut log, &run, 0, 0).unwrap();
    let partial = log.partial_path().to_path_buf();
    // Simulate SIGKILL: the process vanishes, nothing more is written, no Drop runs.
    std::mem::forget(log);
    assert!(!path.exists());
    let log = Log::read(&partial).unwrap();
    assert!(log.truncated);
    // Flushed every 1 s of log time: at least the first 3 s are there.
    let last = log.targets.last().unwrap().0;
    assert!(last >= 3_000_000_000, "last flushed target at {last} ns");
    assert!(log.targets.len() >= 3000);
    python_check(&[&partial], &["--partial"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn discard_leaves_nothing_and_bad_records_are_refused() {
    let dir = tmp_dir("discard");
    let path = dir.join("x.mcap");
    let mut log = LogWriter::create(&path).unwrap();
    let bad = TipMeasuredRecord {
        seq: 0,
        position_mm: [f64::NAN, 0.0, 60.0],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        ap_deg: 0.0,
        rl_deg: 0.0,
    };
    let e = log.write(0, &bad).unwrap_err().to_string();
    assert!(
        e.contains("/tip/measured") && e.contains("non-finite"),
        "{e}"
    );
    assert_eq!(log.count(Topic::TipMeasured), 0);
    log.discard().unwrap();
    assert!(std::fs::read_dir(&dir).unwrap().next().is_none());
    // A directory that does not exist: an error naming the file.
    let e = LogWriter::create(dir.join("no/such/dir/x.mcap"))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("x.mcap.partial"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
