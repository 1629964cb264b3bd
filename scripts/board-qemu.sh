#!/usr/bin/env bash
# Builds the board image for both emulated chips (Cortex-M4F on mps2-an386, Cortex-M7 with its
# double-precision FPU on mps2-an500), prints flash and static RAM, and runs each in QEMU
# processor-in-the-loop against `firmware-sim --pil DIR` for TICKS ticks (default 2000) of an
# idle board, or with `experiment` while the host runs one AP trial of the paper's experiment
# against it (`zeroslack experiment --connect`, a point per tick, telemetry every 10 ticks with
# the angles only), printing the image's own figures: instructions per tick (mean, worst; SysTick
# under -icount shift=0, 40 instructions per count), the worst tick broken down by part (sense,
# commands, control step, report), the worst tick while tracking (a stream's batches arriving),
# the stack's high-water mark (the loop's and boot's), and what the host link lost.
#
#   scripts/board-qemu.sh [TICKS]
#   scripts/board-qemu.sh experiment
set -euo pipefail
cd "$(dirname "$0")/.."
ticks="${1:-2000}"
experiment=false
if [ "$ticks" = experiment ]; then
    experiment=true
    ticks=
fi
command -v qemu-system-arm >/dev/null || { echo "board-qemu: qemu-system-arm not installed, skipped"; exit 0; }
cargo build --release -p firmware-sim --bin firmware-sim
sim=target/release/firmware-sim
if $experiment; then
    cargo build --release -p host-cli --bin zeroslack
fi
img() { echo "crates/board-qemu/target/$1/thumbv7em-none-eabihf/release/board-qemu"; }
(cd crates/board-qemu && CARGO_TARGET_DIR=target/m4 cargo build --release --features measure)
(cd crates/board-qemu && CARGO_TARGET_DIR=target/m7 \
    RUSTFLAGS="-C target-cpu=cortex-m7 -C link-arg=-Tlink.x" cargo build --release --features measure)

run() { # chip machine cpu image port
    local chip=$1 machine=$2 cpu=$3 image=$4 port=$5
    echo "== $chip ($machine)"
    if command -v arm-none-eabi-size >/dev/null; then
        arm-none-eabi-size "$image" | awk 'NR==2 {printf "flash %d B (%.1f KiB of 256), static RAM %d B\n", $1+$2, ($1+$2)/1024, $2+$3}'
    else
        echo "size: skipped (arm-none-eabi-size not installed: apt-get install binutils-arm-none-eabi)"
    fi
    # The motor port's named pipes live in the directory QEMU runs in.
    local dir; dir=$(mktemp -d)
    local log="$dir/qemu.log" kernel; kernel=$(realpath "$image")
    (cd "$dir" && exec qemu-system-arm -M "$machine" -cpu "$cpu" -nographic -monitor none \
        -icount shift=0,sleep=off -semihosting-config enable=on,target=native \
        -serial "tcp:127.0.0.1:$port,server=on,wait=off" \
        -kernel "$kernel" >"$log" 2>&1) &
    local qemu=$!
    local start=$SECONDS
    if $experiment; then
        "$sim" --pil "$dir" --speed 1 --listen "127.0.0.1:$((port + 2))" >/dev/null 2>&1 &
        local plant=$!
        sleep 1
        target/release/zeroslack experiment --connect "127.0.0.1:$port" \
            --tracker "127.0.0.1:$((port + 3))" --trials 1 --axes ap --period-s 4 --cycles 1 \
            --ease-s 1 --no-progress --out "$dir/experiment.mcap" \
            --telemetry-every 10 --telemetry-fields angles 2>&1 | grep -E '^(ap |zeroslack)' || true
        kill "$plant" 2>/dev/null || true
        wait "$plant" 2>/dev/null || true
    else
        "$sim" --pil "$dir" --speed 1000 --listen "127.0.0.1:$((port + 2))" --pil-ticks "$ticks" >/dev/null || true
    fi
    local wall=$((SECONDS - start))
    kill "$qemu" 2>/dev/null || true
    wait "$qemu" 2>/dev/null || true
    echo "${ticks:-all} ticks in lockstep with the plant in ${wall} s of wall time"
    grep -q '^ticks' "$log" || { echo "board-qemu: $chip reported no figures:"; cat "$log"; rm -rf "$dir"; return 1; }
    grep '^ticks' "$log" | tail -n 1 | awk '/ticks/ {
        printf "ticks %d: instructions per tick mean %d, worst %d (tick %d; budget 84000 on the M4F), stack high-water %d B in the loop, %d B at boot\n", $2, $4, $6, $8, $10, $47
        printf "  worst tick by part: sense %d, commands (frames in, batch checks) %d, control step %d, report (telemetry, framing) %d\n", $13, $15, $17, $19
        printf "  worst of each part in any tick: sense %d, commands %d, control step %d, report %d\n", $22, $24, $26, $28
        printf "  worst tick while tracking %d (tick %d): sense %d, commands %d, control step %d, report %d\n", $30, $32, $35, $37, $39, $41
        printf "  host link: UART0 bytes lost (ring full or overrun) %d, outgoing frames dropped %d\n", $43, $45
    }'
    rm -rf "$dir"
}
run "Cortex-M4F" mps2-an386 cortex-m4 "$(img m4)" 7410
run "Cortex-M7 (double-precision FPU)" mps2-an500 cortex-m7 "$(img m7)" 7420
