#!/usr/bin/env bash
# Runs each fuzz target briefly: FUZZ_SECONDS (default 30) of libFuzzer per target, starting
# from a copy of the seeds in seeds/TARGET (the run's discoveries stay out of the repo).
# Targets: frame_decoder (the board's frame decoder and receiver), trajectory_csv, calibration_toml
# and mcap_log (the host's file readers); FUZZ_TARGETS="a b" picks some.
#
# - With cargo-fuzz and a nightly toolchain: `cargo +nightly fuzz run frame_decoder`.
# - Without cargo-fuzz: prints that it skipped and succeeds, unless FUZZ_WITHOUT_CARGO_FUZZ=1,
#   in which case it builds the target with the same instrumentation flags cargo-fuzz passes
#   (nightly only; about 3 minutes of build) and runs the binary directly.
# A crash exits non-zero and leaves its input in fuzz/artifacts/frame_decoder/.
# This script installs nothing.
set -euo pipefail
cd "$(dirname "$0")"
secs="${FUZZ_SECONDS:-30}"
if ! cargo +nightly --version >/dev/null 2>&1; then
    echo "fuzz: skipped (no nightly toolchain)"
    exit 0
fi
targets="${FUZZ_TARGETS:-frame_decoder trajectory_csv calibration_toml mcap_log}"
if ! cargo fuzz --version >/dev/null 2>&1 && [ "${FUZZ_WITHOUT_CARGO_FUZZ:-0}" != "1" ]; then
    echo "fuzz: skipped (cargo-fuzz is not installed; FUZZ_WITHOUT_CARGO_FUZZ=1 builds without it)"
    exit 0
fi
triple="$(rustc +nightly -vV | sed -n 's/^host: //p')"
for target in $targets; do
    corpus="$(mktemp -d)"
    cp seeds/"$target"/* "$corpus"/
    mkdir -p artifacts/"$target"
    args=(-max_total_time="$secs" -max_len=65536 -rss_limit_mb=2048 -malloc_limit_mb=512
          -artifact_prefix=artifacts/"$target"/)
    if cargo fuzz --version >/dev/null 2>&1; then
        echo "fuzz: $target for ${secs} s (cargo-fuzz)"
        cargo +nightly fuzz run "$target" "$corpus" -- "${args[@]}"
    else
        RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
-Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
-Cllvm-args=-sanitizer-coverage-trace-compares --cfg fuzzing -Cdebug-assertions -Coverflow-checks" \
            cargo +nightly build --release --target "$triple" --target-dir target/instrumented --bin "$target"
        echo "fuzz: $target for ${secs} s (libFuzzer, built without cargo-fuzz)"
        "target/instrumented/$triple/release/$target" "$corpus" "${args[@]}"
    fi
    rm -rf "$corpus"
done
