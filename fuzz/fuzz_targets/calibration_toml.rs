//! Fuzzes the calibration-file reader (`--calibration FILE`): never panics, and an accepted
//! file gives parameters that pass their own validation.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    match host_cli::calibration_file::parse("fuzz.toml", &text) {
        Ok(p) => assert!(p.validate().is_ok()),
        Err(e) => assert!(e.message.starts_with("fuzz.toml"), "{}", e.message),
    }
});
