//! Fuzzes the trajectory-file reader of `zeroslack stream` and the resampler after it.
//!
//! Beyond "never panics": an accepted file has finite, strictly increasing times within the
//! horizon and targets inside the envelope, and resamples at 1 kHz to a bounded number of
//! ticks (so no file reaches the allocator with a size it states).
#![no_main]

use host_cli::stream::{MAX_STREAM_TICKS, resample};
use host_cli::trajectory_csv::{MAX_T_S, bending_envelope, parse_with};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let limit = 160f64.to_radians();
    let envelope = bending_envelope(limit);
    let Ok(points) = parse_with("fuzz.csv", &text, &envelope) else {
        return;
    };
    let mut prev = -1.0;
    for p in &points {
        assert!(p.t_s.is_finite() && p.t_s > prev && p.t_s <= MAX_T_S);
        assert!(p.angles[0].hypot(p.angles[1]) <= limit);
        prev = p.t_s;
    }
    let targets = resample(&points, 1000).expect("the horizon is within a stream's limit");
    assert!(targets.len() <= MAX_STREAM_TICKS);
});
