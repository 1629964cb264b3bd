#!/usr/bin/env bash
# The main job's speed: `zeroslack experiment` (the paper's 12 runs, 240 s of board time)
# against the in-process simulator, logging included, run REPEAT times (default 3). Prints
# each run's wall time, the median, the real-time factor and the log's bytes per 1 kHz tick.
# Target (issue 4): at most 5 s of wall time; at most 300 bytes per tick.
#
#   bash scripts/bench-experiment.sh
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
REPEAT="${REPEAT:-3}"
cargo build --release -q -p host-cli
dir="$(mktemp -d)"
trap 'rm -rf "$dir"' EXIT
for i in $(seq 1 "$REPEAT"); do
    ./target/release/zeroslack experiment --no-progress --out "$dir/run$i.mcap" \
        --json "$dir/run$i.json" > /dev/null
done
python3 - "$dir" "$REPEAT" <<'PY'
import json, statistics, sys
d, n = sys.argv[1], int(sys.argv[2])
runs = [json.load(open(f"{d}/run{i}.json")) for i in range(1, n + 1)]
walls = [r["wall_s"] for r in runs]
for i, r in enumerate(runs, 1):
    print(f"run {i}: wall {r['wall_s']:.2f} s, board time {r['simulated_s']:.1f} s, "
          f"log {r['log_bytes']} bytes = {r['log_bytes_per_tick']:.0f} bytes/tick")
med = statistics.median(walls)
sim = runs[0]["simulated_s"]
print(f"median wall time {med:.2f} s (target <= 5 s): {sim / med:.0f}x real time, "
      f"{5.0 / med:.1f}x under the target")
print(f"log size {runs[0]['log_bytes_per_tick']:.0f} bytes per 1 kHz tick (target <= 300)")
PY
