#!/usr/bin/env bash
# Runs the frame-decoder fuzz target briefly: FUZZ_SECONDS (default 30) of libFuzzer, starting
# from a copy of the seeds in seeds/frame_decoder (the run's discoveries stay out of the repo).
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
corpus="$(mktemp -d)"
trap 'rm -rf "$corpus"' EXIT
cp seeds/frame_decoder/* "$corpus"/
mkdir -p artifacts/frame_decoder
args=(-max_total_time="$secs" -max_len=4096 -artifact_prefix=artifacts/frame_decoder/)
if cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz: frame_decoder for ${secs} s (cargo-fuzz)"
    exec cargo +nightly fuzz run frame_decoder "$corpus" -- "${args[@]}"
fi
if [ "${FUZZ_WITHOUT_CARGO_FUZZ:-0}" != "1" ]; then
    echo "fuzz: skipped (cargo-fuzz is not installed; FUZZ_WITHOUT_CARGO_FUZZ=1 builds without it)"
    exit 0
fi
triple="$(rustc +nightly -vV | sed -n 's/^host: //p')"
RUSTFLAGS="-Cpasses=sancov-module -Cllvm-args=-sanitizer-coverage-level=4 \
-Cllvm-args=-sanitizer-coverage-inline-8bit-counters -Cllvm-args=-sanitizer-coverage-pc-table \
-Cllvm-args=-sanitizer-coverage-trace-compares --cfg fuzzing -Cdebug-assertions -Coverflow-checks" \
    cargo +nightly build --release --target "$triple" --target-dir target/instrumented --bin frame_decoder
echo "fuzz: frame_decoder for ${secs} s (libFuzzer, built without cargo-fuzz)"
exec "target/instrumented/$triple/release/frame_decoder" "$corpus" "${args[@]}"
