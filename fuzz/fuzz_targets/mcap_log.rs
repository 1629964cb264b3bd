//! Fuzzes the MCAP log reader (`zeroslack report`, `zeroslack recover`, the Python package):
//! never panics and never allocates what a damaged length states (libFuzzer's `-rss_limit_mb`
//! and `-malloc_limit_mb` catch that), whether the file is read as complete or as a killed
//! run's partial file.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    for complete in [true, false] {
        for m in host_cli::log::read::messages(data, complete) {
            if m.is_err() {
                break;
            }
        }
    }
});
