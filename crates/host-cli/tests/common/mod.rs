//! Helpers shared by the integration tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod proxy;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use firmware_sim::plant::PlantConfig;
use firmware_sim::server::{self, ServerConfig, ServerHandle, Snapshot};

/// Runs the `zeroslack` binary with `args` to its end.
pub fn zeroslack(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_zeroslack"))
        .args(args)
        .output()
        .unwrap()
}

/// What a finished command wrote, stdout then stderr, for messages.
pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A standalone board with `config` on loopback, host and tracker ports chosen by the system.
pub fn board_with(config: ServerConfig) -> ServerHandle {
    server::spawn_tcp(config, "127.0.0.1:0", "127.0.0.1:0").unwrap()
}

/// A standalone default board at `speed` times real time (see [`board_with`]).
pub fn board_at(speed: f64) -> ServerHandle {
    board_with(ServerConfig {
        speed,
        ..ServerConfig::default()
    })
}

/// The first snapshot of the board `h` within `timeout` for which `ok` holds.
pub fn wait_until(
    h: &ServerHandle,
    timeout: Duration,
    ok: impl Fn(&Snapshot) -> bool,
) -> Option<Snapshot> {
    let start = Instant::now();
    while start.elapsed() < timeout {
        let s = h.snapshot();
        if ok(&s) {
            return Some(s);
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    None
}

/// `zeroslack status --json -` of the board at `addr`.
pub fn status_json(addr: &str) -> serde_json::Value {
    let o = zeroslack(&["status", "--connect", addr, "--json", "-"]);
    assert!(o.status.success(), "status: {}", text(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// A fresh directory under the system temp dir, unique to this test process: removed when
/// the test that made it passes, kept (and named on stderr) when it fails, for the logs.
pub fn tmp_dir(name: &str) -> TmpDir {
    let d = std::env::temp_dir().join(format!("zeroslack-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    TmpDir(d)
}

/// A test's scratch directory ([`tmp_dir`]); derefs to its path.
#[derive(Debug)]
pub struct TmpDir(PathBuf);

impl std::ops::Deref for TmpDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for TmpDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TmpDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept for inspection: {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// Runs `tests/check_mcap.py` (the Python `mcap` reader plus `jsonschema` and `mcap-protobuf-support`: every message of
/// every file must validate against its channel's schema) with the interpreter named by
/// `ZEROSLACK_PYTHON`; prints a notice and returns when it is not set.
pub fn python_check(files: &[&Path], extra: &[&str]) {
    let Ok(python) = std::env::var("ZEROSLACK_PYTHON") else {
        println!(
            "skipped: set ZEROSLACK_PYTHON to a python with `mcap`, `mcap-protobuf-support` and `jsonschema`"
        );
        return;
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/check_mcap.py");
    let out = Command::new(&python)
        .arg(&script)
        .args(extra)
        .args(files)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {python}: {e}"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stdout}{stderr}");
    assert!(
        out.status.success(),
        "check_mcap.py failed:\n{stdout}\n{stderr}"
    );
}

/// One AP trial of the paper's experiment (4 s period, one cycle, 1 s ease) on the board at
/// `addr` with its `tracker`, or in process with an empty `addr`, with `extra` flags, logged to
/// `out`; the `--json` table.
pub fn short_experiment(
    addr: &str,
    tracker: &str,
    extra: &[&str],
    out: &Path,
) -> Result<serde_json::Value, host_cli::error::CliError> {
    use clap::Parser;
    use host_cli::cli::{Cli, Command as Sub};
    let out_s = out.to_str().unwrap();
    let mut argv = vec![
        "zeroslack",
        "experiment",
        "--trials",
        "1",
        "--axes",
        "ap",
        "--period-s",
        "4",
        "--cycles",
        "1",
        "--ease-s",
        "1",
        "--no-progress",
        "--out",
        out_s,
    ];
    if !addr.is_empty() {
        argv.extend_from_slice(&["--connect", addr, "--tracker", tracker]);
    }
    argv.extend_from_slice(extra);
    let Sub::Experiment(args) = Cli::try_parse_from(argv).unwrap().command else {
        panic!("not an experiment");
    };
    let stop = std::sync::atomic::AtomicBool::new(false);
    host_cli::experiment::run_command(&args, false, &stop)
}

/// Two tables' MAEs agree within the simulated tracker's noise: 12 % and 0.1 (mm or deg).
pub fn tables_close(a: &serde_json::Value, b: &serde_json::Value, what: &str) {
    for row in ["no_comp", "comp"] {
        for key in ["position_mae_mm", "angle_mae_deg"] {
            let (x, y) = (a[row][key].as_f64().unwrap(), b[row][key].as_f64().unwrap());
            assert!(
                (x - y).abs() <= 0.12 * x.max(y) + 0.1,
                "{what}: {row}.{key} {x} vs {y}"
            );
        }
    }
}

/// The default plant with its friction, stiffness and wear drifts at 0.
pub fn without_drifts() -> PlantConfig {
    let mut p = PlantConfig::default();
    drifts_off(&mut p);
    p
}

/// Turns off `plant`'s drifts: friction, stiffness and wear.
pub fn drifts_off(plant: &mut PlantConfig) {
    plant.drift.friction_rms = 0.0;
    plant.drift.stiffness_rms = 0.0;
    plant.drift.friction_wear_per_m = 0.0;
}
