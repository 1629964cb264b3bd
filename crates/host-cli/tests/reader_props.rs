//! The host's file readers on damaged and arbitrary input (property tests; the cargo-fuzz
//! targets in `fuzz/` do the same unguided): the trajectory CSV, the calibration TOML and the
//! MCAP log never panic, never allocate what a damaged length states, and answer with an
//! error naming the file; what they accept satisfies their documented rules. A killed run's
//! partial log is recovered whole up to its damage.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use host_cli::log::synthetic::{SyntheticRun, write_run};
use host_cli::log::{Log, LogOptions, LogWriter};
use host_cli::stream::{MAX_STREAM_TICKS, resample};
use host_cli::trajectory_csv::{MAX_T_S, bending_envelope, parse_with};
use proptest::prelude::*;

/// A small complete log (2 s of synthetic telemetry, flushed every 0.25 s) and its bytes.
fn log_bytes() -> &'static Vec<u8> {
    static LOG: OnceLock<Vec<u8>> = OnceLock::new();
    LOG.get_or_init(|| {
        let dir = common::tmp_dir("reader-props");
        let path = dir.join("small.mcap");
        let mut log = LogWriter::create_with(&path, LogOptions::default()).unwrap();
        let run = SyntheticRun {
            duration_s: 2.0,
            tick_hz: 200.0,
            ..SyntheticRun::default()
        };
        write_run(&mut log, &run, 0, 1_000_000_000).unwrap();
        log.finish().unwrap();
        std::fs::read(&path).unwrap()
    })
}

/// `bytes` written to `name` in a scratch directory of its own (named for the file, so
/// tests running at once keep apart), which goes with the returned guard.
fn write(name: &str, bytes: &[u8]) -> (common::TmpDir, PathBuf) {
    let dir = common::tmp_dir(&format!("reader-props-{name}"));
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    (dir, p)
}

fn check_read(path: &Path) {
    if let Err(e) = Log::read(path) {
        assert!(
            e.to_string().starts_with(&path.display().to_string()),
            "{e}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// Any 8 bytes overwritten anywhere (the report's 7.6e18-byte allocation was one).
    #[test]
    fn an_overwritten_log_is_an_error_or_a_log(offset in 0usize..1_000_000, value: u64) {
        let mut bad = log_bytes().clone();
        let at = offset % bad.len().saturating_sub(8).max(1);
        bad[at..at + 8].copy_from_slice(&value.to_le_bytes());
        let (_dir, path) = write("overwritten.mcap", &bad);
        check_read(&path);
        for complete in [true, false] {
            for m in host_cli::log::read::messages(&bad, complete) {
                if m.is_err() { break; }
            }
        }
    }

    /// A log cut anywhere reads as a killed run's: every message up to the damage, and
    /// `recover` writes exactly those into a complete file.
    #[test]
    fn a_truncated_log_recovers_what_it_holds(cut in 0usize..1_000_000) {
        let good = log_bytes();
        let cut = cut % good.len();
        let (_dir, partial) = write("cut.mcap.partial", &good[..cut]);
        let read = Log::read(&partial);
        let out = partial.with_file_name("cut-recovered.mcap");
        match host_cli::log::recover::recover(&partial, &out) {
            Ok(r) => {
                let total: u64 = read.as_ref().unwrap().counts.values().sum();
                prop_assert_eq!(r.messages, total);
                let again = Log::read(&out).unwrap();
                prop_assert!(!again.truncated);
                prop_assert_eq!(again.counts.values().sum::<u64>(), total);
            }
            Err(e) => prop_assert!(cut < 8, "{} bytes: {}", cut, e),
        }
    }

    /// Arbitrary text as a trajectory file: an error naming the file, or points that keep
    /// the file's rules and resample within a stream's limit.
    #[test]
    fn any_text_as_a_trajectory(text in "(t_s|ap_deg|rl_deg|[-+]?[0-9.eE]{1,12}|[,#\n ]|x){0,80}") {
        let envelope = bending_envelope(160f64.to_radians());
        match parse_with("p.csv", &text, &envelope) {
            Ok(points) => {
                let mut prev = -1.0;
                for p in &points {
                    prop_assert!(p.t_s.is_finite() && p.t_s > prev && p.t_s <= MAX_T_S);
                    prev = p.t_s;
                }
                prop_assert!(resample(&points, 1000).unwrap().len() <= MAX_STREAM_TICKS);
            }
            Err(e) => prop_assert!(e.to_string().starts_with("p.csv"), "{}", e),
        }
    }

    /// Trajectory times anywhere in f64 are refused past the horizon, by line and column.
    #[test]
    fn times_past_the_horizon_are_refused(t in 3600.0001f64..1e300) {
        let text = format!("t_s,ap_deg,rl_deg\n0,0,0\n{t},1,0\n");
        let e = parse_with("h.csv", &text, &|_, _| Ok(())).unwrap_err().to_string();
        prop_assert!(e.starts_with("h.csv:3: t_s:") && e.contains("horizon"), "{}", e);
    }

    /// Arbitrary text as a calibration file: an error naming the file, or valid parameters.
    #[test]
    fn any_text_as_a_calibration(text in "([a-z_0-9]{1,12} ?= ?[-+]?[0-9.eE]{1,10}|\\[[0-9., ]{0,20}\\]|[\n#\"=])*") {
        match host_cli::calibration_file::parse("c.toml", &text) {
            Ok(p) => prop_assert!(p.validate().is_ok()),
            Err(e) => prop_assert!(e.message.starts_with("c.toml"), "{}", e.message),
        }
    }
}

#[test]
fn report_of_a_damaged_log_is_bad_input_not_an_abort() {
    let good = log_bytes();
    for at in [584usize, 600, 1000, good.len() / 2] {
        let mut bad = good.clone();
        bad[at..at + 8].copy_from_slice(&[0xff; 8]);
        let (_dir, path) = write("damaged.mcap", &bad);
        let out = Command::new(env!("CARGO_BIN_EXE_zeroslack"))
            .arg("report")
            .arg(&path)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        // Damage that the chunk's compression or CRC does not notice may still read.
        let code = out.status.code();
        assert!(
            code == Some(2) || (code == Some(0) && at != 584),
            "offset {at}: {err}"
        );
        if code == Some(2) {
            assert!(err.contains("damaged.mcap"), "offset {at}: {err}");
        }
        assert!(!err.contains("memory allocation"), "offset {at}: {err}");
    }
}
