"""Benchmark of zeroslack.Model.allocate against the clarabel Python package.

1. ``Model.allocate`` on one (rows, 2) batch of curvatures within the bending envelope (the
   target: at most 150 ms for 1_000_000 rows);
2. the same QP, ``min 0.5 |tau|^2  s.t.  D tau = K q,  tmin <= tau <= tmax``, solved by clarabel
   once per row on a few hundred of those rows (a new solver per row, as a caller would), and
   the per-row ratio (the target: zeroslack at least 1000x faster per row).

Both solve the same problems; the script checks that the answers agree before it reports.

    .venv/bin/python crates/py/bench/bench_allocate.py [--rows 1000000] [--reference-rows 300]

Prints the figures; with ``--check`` it exits 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np
import numpy.typing as npt

import zeroslack as zs

BATCH_TARGET_S = 0.150
RATIO_TARGET = 1000.0


def curvatures(
    params: zs.CatheterParams, rows: int, rng: np.random.Generator
) -> npt.NDArray[np.float64]:
    """Curvatures (1/m) uniform over the disk of bends within the envelope."""
    radius = params.max_bending_angle / params.l0 * np.sqrt(rng.uniform(0.0, 1.0, rows))
    phase = rng.uniform(0.0, 2.0 * np.pi, rows)
    return np.column_stack([radius * np.cos(phase), radius * np.sin(phase)])


def time_batch(
    model: zs.Model, q: npt.NDArray[np.float64], repeats: int
) -> tuple[list[float], list[float], npt.NDArray[np.float64]]:
    """Wall and CPU times (s, CPU summed over threads) of `repeats` calls of
    `model.allocate(q)`, and the last result."""
    model.allocate(q[:1000])  # warm up caches and page in the code
    wall, cpu = [], []
    tau = np.empty((0, model.n_tendons))
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        tau = model.allocate(q)
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return wall, cpu, tau


def time_clarabel(
    model: zs.Model, q: npt.NDArray[np.float64]
) -> tuple[float, npt.NDArray[np.float64]]:
    """Wall time (s) of solving each row of `q` with a fresh clarabel solver, and the answers."""
    import clarabel
    from scipy import sparse

    p = model.params
    n = p.n_tendons
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    P = sparse.csc_matrix(np.eye(n))
    c = np.zeros(n)
    A = sparse.csc_matrix(np.vstack([model.D, np.eye(n), -np.eye(n)]))
    cones = [clarabel.ZeroConeT(2), clarabel.NonnegativeConeT(2 * n)]
    bounds = np.concatenate([np.full(n, p.tmax), np.full(n, -p.tmin)])
    K = model.K
    out = np.empty((len(q), n))
    start = time.perf_counter()
    for i, qi in enumerate(q):
        b = np.concatenate([K @ qi, bounds])
        solution = clarabel.DefaultSolver(P, c, A, b, cones, settings).solve()
        if str(solution.status) != "Solved":
            raise RuntimeError(f"clarabel: row {i}: {solution.status}")
        out[i] = solution.x
    return time.perf_counter() - start, out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=1_000_000, help="rows of the batch")
    parser.add_argument(
        "--reference-rows", type=int, default=300, help="rows solved by clarabel, one at a time"
    )
    parser.add_argument("--repeats", type=int, default=7, help="timed batch calls")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--check", action="store_true", help="exit 1 when a target is missed")
    args = parser.parse_args()

    params = zs.CatheterParams.default()
    model = zs.Model(params)
    rng = np.random.default_rng(args.seed)
    q = curvatures(params, args.rows, rng)

    times, cpu, tau = time_batch(model, q, args.repeats)
    best, median = min(times), statistics.median(times)
    per_row_ours = median / args.rows

    sample = q[: args.reference_rows]
    reference_s, reference = time_clarabel(model, sample)
    per_row_reference = reference_s / len(sample)
    diff = float(np.max(np.abs(tau[: len(sample)] - reference)))
    if diff > 1e-4:
        print(f"zeroslack and clarabel disagree by {diff:.3g} N", file=sys.stderr)
        return 1
    ratio = per_row_reference / per_row_ours

    threads = os.environ.get("ZEROSLACK_NUM_THREADS", f"all ({os.cpu_count()} cores)")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"zeroslack {zs.__version__}, {model.n_tendons} tendons (the paper's catheter); "
        f"threads: {threads}; load average {load:.1f}"
    )
    print(
        f"Model.allocate, ({args.rows}, 2) batch, {args.repeats} calls: "
        f"best {best * 1e3:.1f} ms, median {median * 1e3:.1f} ms "
        f"({per_row_ours * 1e9:.0f} ns per row)   target <= {BATCH_TARGET_S * 1e3:.0f} ms"
        f" for 1e6 rows"
    )
    print(f"  CPU time per call (all threads): median {statistics.median(cpu) * 1e3:.1f} ms")
    print(
        f"clarabel {len(sample)} rows, one solve each: {reference_s * 1e3:.1f} ms "
        f"({per_row_reference * 1e6:.1f} us per row); max |tau difference| {diff:.2g} N"
    )
    print(f"per-row speed-up over clarabel: {ratio:.0f}x   target >= {RATIO_TARGET:.0f}x")

    scaled_batch = median * 1_000_000 / args.rows
    missed = []
    if scaled_batch > BATCH_TARGET_S:
        missed.append(f"batch {scaled_batch * 1e3:.1f} ms per 1e6 rows")
    if ratio < RATIO_TARGET:
        missed.append(f"ratio {ratio:.0f}x")
    print("targets met" if not missed else "targets MISSED: " + ", ".join(missed))
    return 1 if (missed and args.check) else 0


if __name__ == "__main__":
    sys.exit(main())
