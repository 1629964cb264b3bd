"""Runs per second of ``zeroslack.sweep`` on a Dask LocalCluster of 2 single-threaded worker
processes, and in this process on 1 and 2 threads for comparison on the same run.

    python crates/py/bench/bench_sweep.py SWEEP.toml
"""

from __future__ import annotations

import sys
import time

import zeroslack as zs


def rate(label: str, run: object) -> float:
    start = time.perf_counter()
    result = run()  # type: ignore[operator]
    wall = time.perf_counter() - start
    n = len(result)
    failed = sum(1 for r in result.records if r["status"] != "ok")
    print(f"  {label}: {n / wall:.2f} runs/s ({n} runs in {wall:.1f} s, {failed} failed)")
    return n / wall


def main() -> None:
    spec = sys.argv[1]
    from dask.distributed import Client, LocalCluster

    one = rate("zeroslack.sweep, 1 thread", lambda: zs.sweep(spec, threads=1))
    two = rate("zeroslack.sweep, 2 threads", lambda: zs.sweep(spec, threads=2))
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, Client(cluster) as client:
        # One small task per worker first, so the workers have imported zeroslack.
        client.run(lambda: __import__("zeroslack"))
        dask = rate("zeroslack.sweep, Dask LocalCluster (2 workers)", lambda: zs.sweep(spec, client=client))
    print(f"  threads 2/1: {two / one:.2f}x; Dask / 1 thread: {dask / one:.2f}x")


if __name__ == "__main__":
    main()
