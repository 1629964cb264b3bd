#!/usr/bin/env bash
# The one command that runs every test of the workspace (and the one that .ci/run calls):
#
#   1. cargo test --workspace             unit, property, reference and end-to-end tests (every
#                                         MCAP log read back by the Python mcap package)
#   2. cargo clippy --workspace ...       lints, warnings are errors, and rustdoc of the crates
#                                         (a broken intra-doc link is an error)
#   3. zeroslack-core and                 the no_std builds the board needs (skipped, with a
#      zeroslack-firmware for thumbv7em   message, where the target cannot be installed)
#   4. nostd-guard                        fails if std leaks into zeroslack-core or
#                                         zeroslack-firmware, and its
#                                         self-check, which leaks std on purpose in a copy
#      board-qemu (with qemu-system-arm)  the board image for both emulated chips, run
#                                         processor-in-the-loop (scripts/board-qemu.sh), and
#                                         the experiment through the host CLI against it, a
#                                         host killed mid-stream (tests/tests/qemu_pil.rs)
#   5. host-cli without the simulator     `zeroslack` built with --no-default-features: a host
#                                         that talks to real hardware (TCP, serial) alone
#      host-cli with the live view        `--live` (feature `live`, off by default): its tests
#                                         and lints
#   6. scripts/test-python.sh             the Python package (when the script exists)
#
# Every step runs even when an earlier one fails; the script prints a summary and exits
# non-zero if any step failed.
#
#   bash scripts/test-all.sh
#   ZEROSLACK_SKIP_CLIPPY=1 ZEROSLACK_SKIP_PYTHON=1 bash scripts/test-all.sh   # quicker loop
set -uo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

THUMB=thumbv7em-none-eabihf
passed=()
failed=()
skipped=()

section() { printf '\n==== %s ====\n' "$*"; }

# run NAME CMD...: runs CMD, records NAME as passed or failed.
run() {
    local name="$1"
    shift
    section "$name"
    printf '+ %s\n' "$*"
    local start=$SECONDS
    if "$@"; then
        printf -- '-- PASS: %s (%ds)\n' "$name" $((SECONDS - start))
        passed+=("$name")
    else
        printf -- '-- FAIL: %s (exit %d, %ds)\n' "$name" "$?" $((SECONDS - start))
        failed+=("$name")
    fi
}

skip() {
    section "$1"
    printf 'SKIPPED: %s\n' "$2"
    skipped+=("$1")
}

# Whether the standard library for the thumb target is present in the active toolchain.
thumb_installed() {
    local sysroot
    sysroot="$(rustc --print sysroot 2>/dev/null)" || return 1
    [ -d "$sysroot/lib/rustlib/$THUMB/lib" ]
}

# The Rust tests read every MCAP log they write back with the Python `mcap` package and check
# each JSON message against its JSON schema and decode each protobuf (Foxglove) message with
# its schema (crates/host-cli/tests/check_mcap.py); they use the
# interpreter named by ZEROSLACK_PYTHON and say they skipped that check when it is unset.
section "python venv for the MCAP log checks"
VENV="${ZEROSLACK_VENV:-$ROOT/.venv}"
if [ -z "${ZEROSLACK_PYTHON:-}" ]; then
    if { [ -x "$VENV/bin/python" ] || python3 -m venv "$VENV"; } &&
        "$VENV/bin/python" -m pip install -q mcap mcap-protobuf-support jsonschema; then
        export ZEROSLACK_PYTHON="$VENV/bin/python"
        echo "ZEROSLACK_PYTHON=$ZEROSLACK_PYTHON"
    else
        echo "SKIPPED: no python venv with mcap, mcap-protobuf-support and jsonschema; the log checks will say they skipped"
        skipped+=("python log checks")
    fi
fi

run "cargo test --workspace" cargo test --workspace

# The live view is an optional feature of host-cli (the SDK's WebSocket server and tokio).
run "host-cli live view (--features live)" \
    cargo test -p host-cli --features live --test live

if [ "${ZEROSLACK_SKIP_CLIPPY:-0}" = 1 ]; then
    skip "cargo clippy --workspace" "ZEROSLACK_SKIP_CLIPPY=1"
else
    run "cargo clippy --workspace" cargo clippy --workspace --all-targets -- -D warnings
    run "cargo clippy host-cli --features live" \
        cargo clippy -p host-cli --features live --all-targets -- -D warnings
    run "rustdoc (broken links are errors)" \
        env RUSTDOCFLAGS="-D warnings" cargo doc --no-deps -p zeroslack-core \
        -p zeroslack-firmware -p firmware-sim -p host-cli --features host-cli/live
fi

section "rustup target add $THUMB"
if ! thumb_installed && command -v rustup >/dev/null 2>&1; then
    rustup target add "$THUMB" || echo "(rustup could not add $THUMB)"
fi
if thumb_installed; then
    echo "$THUMB is installed"
    run "zeroslack-core no_std for $THUMB" \
        cargo build -p zeroslack-core --no-default-features --target "$THUMB"
    run "zeroslack-firmware no_std for $THUMB" \
        cargo build -p zeroslack-firmware --target "$THUMB"
else
    skip "zeroslack-core no_std for $THUMB" "thumbv7em target unavailable"
    skip "zeroslack-firmware no_std for $THUMB" "thumbv7em target unavailable"
fi

# Built on its own: a workspace-wide build would unify zeroslack-core's std feature in.
run "nostd-guard (std must not leak into zeroslack-core)" \
    cargo build -p nostd-guard --features guard
# ...and the guard itself is tested: a core with std leaked in must be refused.
run "nostd-guard self-check (a leak is caught)" bash crates/nostd-guard/self-check.sh

# The board image, built for both emulated chips (its own target and linker script, outside
# the workspace), and run processor-in-the-loop in QEMU for a few thousand ticks; then the
# end-to-end test: the experiment through the host CLI against the M4F image, and a host
# killed mid-stream (tests/tests/qemu_pil.rs, which skips without ZEROSLACK_BOARD_IMAGE).
if command -v qemu-system-arm >/dev/null && rustup target list --installed 2>/dev/null | grep -q thumbv7em-none-eabihf; then
    run "board-qemu images (M4F, M7) build and run PIL (scripts/board-qemu.sh 2001)" \
        bash scripts/board-qemu.sh 2001
    m4f_image="$ROOT/crates/board-qemu/target/m4/$THUMB/release/board-qemu"
    run "board-qemu end to end: the experiment against the M4F image, a host killed (qemu_pil)" \
        bash -c "cargo build -p host-cli --bin zeroslack &&
            ZEROSLACK_BOARD_IMAGE='$m4f_image' cargo test -p zeroslack-e2e --test qemu_pil -- --nocapture"
else
    skip "board-qemu" "qemu-system-arm or the thumbv7em-none-eabihf target is not installed"
    skip "board-qemu end to end" "qemu-system-arm or the thumbv7em-none-eabihf target is not installed"
fi

# Built on its own: in a workspace build another member's dependency turns `sim` back on.
run "host-cli without the simulator (--no-default-features)" \
    cargo build -p host-cli --no-default-features --bin zeroslack

if [ "${ZEROSLACK_SKIP_PYTHON:-0}" = 1 ]; then
    skip "python package" "ZEROSLACK_SKIP_PYTHON=1"
elif [ -f scripts/test-python.sh ]; then
    run "python package (scripts/test-python.sh)" bash scripts/test-python.sh
else
    skip "python package" "scripts/test-python.sh does not exist"
fi

section "summary"
for s in "${passed[@]+"${passed[@]}"}"; do echo "  pass  $s"; done
for s in "${skipped[@]+"${skipped[@]}"}"; do echo "  skip  $s"; done
for s in "${failed[@]+"${failed[@]}"}"; do echo "  FAIL  $s"; done
echo "steps: ${#passed[@]} passed, ${#failed[@]} failed, ${#skipped[@]} skipped"
[ "${#failed[@]}" -eq 0 ]
