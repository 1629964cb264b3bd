#!/usr/bin/env bash
# Runs per second of `zeroslack sweep` with 1 and 2 worker threads, and of zeroslack.sweep on a
# Dask LocalCluster of 2 single-threaded worker processes; prints each figure, the 2-thread
# speed-up and the load average beside them (the machine is shared: measure when it is quiet).
#
#   scripts/bench-sweep.sh            # 16 runs of 12 s of board time each (in process)
#   RUNS=32 ROUNDS=5 scripts/bench-sweep.sh
#
# The Dask figure needs the test venv (scripts/test-python.sh, which installs dask[distributed]);
# without it that line is skipped.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
RUNS="${RUNS:-16}"
ROUNDS="${ROUNDS:-3}"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT

nice -n 5 cargo build --release -p host-cli --quiet
BIN="$ROOT/target/release/zeroslack"

# RUNS seeds of one short experiment: one AP trial without and with compensation, two 4 s
# cycles eased in and out over 1 s (12 s of board time per run, logs not kept).
SEEDS="$(seq -s, 1 "$RUNS")"
cat > "$WORK/bench.toml" <<TOML
seeds = [${SEEDS}]
[experiment]
trials = 1
axes = ["ap"]
period_s = 4.0
cycles = 2.0
ease_s = 1.0
TOML

rate() {
    # runs/s from the summary line of `zeroslack sweep`
    sed -n 's/.*(\([0-9.]*\) runs\/s).*/\1/p'
}

# 1 and 2 threads interleaved, ROUNDS times, so both see the same load; beside each figure the
# CPU the sweep got (user + system over wall time, 100 % = one core): where 2 threads get no
# more CPU than 1, the machine's load limits the ratio, not the sweep.
echo "sweep of $RUNS runs (12 s of board time each), $(nproc) cores, $ROUNDS rounds"
TIMEFORMAT='%R %U %S'
declare -A SUM=([1]=0 [2]=0)
for round in $(seq 1 "$ROUNDS"); do
    for t in 1 2; do
        load="$(cut -d' ' -f1-3 /proc/loadavg)"
        rm -rf "$WORK/t$t"
        { time "$BIN" sweep "$WORK/bench.toml" --threads "$t" --out "$WORK/t$t" --no-progress \
            > "$WORK/t$t.txt"; } 2> "$WORK/time$t.txt"
        r="$(rate < "$WORK/t$t.txt")"
        cpu="$(awk '{printf "%.0f", 100 * ($2 + $3) / $1}' "$WORK/time$t.txt")"
        SUM[$t]="$(python3 -c "print(${SUM[$t]} + $r)")"
        printf '  round %d, %d worker thread(s): %s runs/s, CPU %s %%   (load average %s)\n' \
            "$round" "$t" "$r" "$cpu" "$load"
    done
done
python3 -c "print(f'  2 threads / 1 thread, mean of the rounds: {${SUM[2]} / ${SUM[1]}:.2f}x (target >= 1.7x)')"

PY="${ZEROSLACK_VENV:-$ROOT/.venv}/bin/python"
if [ -x "$PY" ] && "$PY" -c 'import zeroslack, dask.distributed' 2>/dev/null; then
    "$PY" "$ROOT/crates/py/bench/bench_sweep.py" "$WORK/bench.toml"
    printf '  (load average %s)\n' "$(cut -d' ' -f1-3 /proc/loadavg)"
else
    echo "  Dask LocalCluster: skipped (run scripts/test-python.sh first: it installs zeroslack and dask)"
fi
