//! Helpers shared by the end-to-end tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::process::Command;

/// Reads every message of `files` with the Python `mcap` package and validates it against its
/// channel's JSON schema (crates/host-cli/tests/check_mcap.py), with the interpreter named by
/// `ZEROSLACK_PYTHON`; prints that it skipped when the variable is unset.
pub fn python_check(files: &[&Path]) {
    let Ok(python) = std::env::var("ZEROSLACK_PYTHON") else {
        println!("skipped the Python mcap check: ZEROSLACK_PYTHON is not set");
        return;
    };
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../crates/host-cli/tests/check_mcap.py");
    let out = Command::new(&python)
        .arg(&script)
        .args(files)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
    assert!(out.status.success(), "check_mcap.py failed:\n{text}");
}
