//! Helpers shared by the integration tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

pub mod proxy;

use std::path::{Path, PathBuf};
use std::process::Command;

/// A fresh directory under the system temp dir, unique to this test process.
pub fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("zeroslack-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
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
