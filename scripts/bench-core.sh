#!/usr/bin/env bash
# Runs the core's criterion benchmarks (crates/core/benches/alloc.rs) and prints the median of
# each, the speed-up over clarabel on the same problems and the issue's targets:
#
#   allocation, N = 4, asymmetric layout   <= 60 ns median, >= 200x faster than clarabel
#   whole control step                     <= 200 ns median
#
#   bash scripts/bench-core.sh                 # all benchmarks (about a minute)
#   bash scripts/bench-core.sh '^alloc/'       # criterion filter: only some
#   ZEROSLACK_BENCH_SUMMARY_ONLY=1 bash scripts/bench-core.sh   # reprint the last results
#
# Figures depend on the machine and its load: run it on a quiet machine.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

if [ "${ZEROSLACK_BENCH_SUMMARY_ONLY:-0}" != 1 ]; then
    cargo bench -p zeroslack-core --bench alloc -- "$@"
fi

TARGET_DIR="$(cargo metadata --format-version 1 --no-deps |
    python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')"

python3 - "$TARGET_DIR/criterion" <<'EOF'
import json
import pathlib
import sys

root = pathlib.Path(sys.argv[1])
medians = {}
for bench in root.glob("*/new/benchmark.json"):
    full_id = json.loads(bench.read_text())["full_id"]
    estimates = json.loads((bench.parent / "estimates.json").read_text())
    medians[full_id] = estimates["median"]["point_estimate"]

def fmt(ns):
    return f"{ns / 1000:9.2f} us" if ns >= 10_000 else f"{ns:9.1f} ns"

ours = [k for k in sorted(medians) if k.split("/")[0] in
        ("alloc", "alloc_hinted", "clarabel", "control_step", "control_step_with_sample")]
if not ours:
    sys.exit(f"no zeroslack-core criterion results under {root}")
print()
print(f"{'benchmark':44} {'median':>12}")
for k in ours:
    print(f"{k:44} {fmt(medians[k]):>12}")

print()
print(f"{'layout':16} {'allocation':>12} {'clarabel':>12} {'ratio':>8}")
for layout in ("n4_symmetric", "n4_asymmetric", "n6"):
    a, c = medians.get(f"alloc/{layout}"), medians.get(f"clarabel/{layout}")
    if a and c:
        print(f"{layout:16} {fmt(a):>12} {fmt(c):>12} {c / a:7.0f}x")

def check(label, ok):
    print(f"  {'ok  ' if ok else 'MISS'} {label}")

print()
print("targets:")
a = medians.get("alloc/n4_asymmetric")
c = medians.get("clarabel/n4_asymmetric")
s = [v for k, v in medians.items() if k.startswith("control_step/")]
if a is not None:
    check(f"allocation N = 4 asymmetric <= 60 ns median ({a:.1f} ns)", a <= 60)
if a is not None and c is not None:
    check(f"allocation >= 200x faster than clarabel ({c / a:.0f}x)", c / a >= 200)
if s:
    check(f"control step <= 200 ns median ({max(s):.1f} ns, slowest layout)", max(s) <= 200)
EOF
