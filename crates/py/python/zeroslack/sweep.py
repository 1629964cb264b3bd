"""Sweeps: the paper's experiment over a grid or a seeded random sample of plant parameters
and experiment options (``zeroslack sweep`` from Python).

``sweep(spec)`` reads the sweep (a sweep file, or a dict of the same structure) with the
command line's own reader and runs every run in this process on worker threads, the GIL
released. Given a ``dask.distributed.Client``, it submits each run as one task to that
cluster instead: a task carries its run as a JSON string and runs
:func:`run_one` on a worker, so the cluster's workers need ``zeroslack`` installed and
nothing else. Either way every run is seeded, and the same sweep gives the same results.

The results come back as a :class:`SweepResult`: one record per run (the dict that
``zeroslack sweep`` writes to ``results.jsonl``), the same as columns of numpy arrays, and a
pandas ``DataFrame`` of those columns where pandas is installed.
"""

from __future__ import annotations

import importlib
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from . import _native

__all__ = ["TABLE_COLUMNS", "SweepResult", "run_one", "runs", "sweep"]

#: Table 1's figures as columns: (column, path into a record's ``table``).
TABLE_COLUMNS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("no_comp_position_mae_mm", ("no_comp", "position_mae_mm")),
    ("no_comp_position_std_mm", ("no_comp", "position_std_mm")),
    ("no_comp_angle_mae_deg", ("no_comp", "angle_mae_deg")),
    ("no_comp_angle_std_deg", ("no_comp", "angle_std_deg")),
    ("comp_position_mae_mm", ("comp", "position_mae_mm")),
    ("comp_position_std_mm", ("comp", "position_std_mm")),
    ("comp_angle_mae_deg", ("comp", "angle_mae_deg")),
    ("comp_angle_std_deg", ("comp", "angle_std_deg")),
    ("reduction_position_pct", ("reduction_pct", "position")),
    ("reduction_angle_pct", ("reduction_pct", "angle")),
    ("hysteresis_width_deg", ("hysteresis_width_deg",)),
    ("hysteresis_width_comp_deg", ("hysteresis_width_comp_deg",)),
    ("dead_zone_deg", ("dead_zone_deg",)),
    ("dead_zone_comp_deg", ("dead_zone_comp_deg",)),
    ("simulated_s", ("simulated_s",)),
)


@dataclass(frozen=True)
class SweepResult:
    """The runs of a sweep, in run order.

    ``records``: one dict per run (``run``, ``variant``, ``seed``, ``compensator``,
    ``params``, ``status`` (``"ok"``, ``"failed"`` or ``"interrupted"``), ``error``,
    ``table`` (the ``zeroslack experiment --json`` document, ``None`` for a failed run),
    ``wall_s``, ``seeds``, ``experiment_args``, ``calibration``, ``plant_toml``, ``log``).
    ``columns``: the same as numpy arrays of one entry per run: ``run``, ``variant``,
    ``seed`` (int64), ``compensator``, ``status``, ``error`` (object), one column per varied
    key (float64 when every value is a number, else object), Table 1's figures
    (:data:`TABLE_COLUMNS`, float64, NaN where a run has none) and ``wall_s``.
    ``frame``: ``columns`` as a pandas DataFrame, ``None`` without pandas.
    """

    records: list[dict[str, Any]]
    varied: list[str]
    compensators: list[str]
    columns: dict[str, npt.NDArray[Any]] = field(repr=False)
    frame: Any = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.records)


def _number(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return math.nan
    return float(value)


def _lookup(table: Mapping[str, Any] | None, path: Sequence[str]) -> float:
    node: Any = table
    for key in path:
        if not isinstance(node, Mapping) or key not in node:
            return math.nan
        node = node[key]
    return math.nan if node is None else _number(node)


def _columns(records: Sequence[Mapping[str, Any]], varied: Sequence[str]) -> dict[str, npt.NDArray[Any]]:
    cols: dict[str, npt.NDArray[Any]] = {
        "run": np.array([r["run"] for r in records], dtype=np.int64),
        "variant": np.array([r["variant"] for r in records], dtype=np.int64),
        "seed": np.array([r["seed"] for r in records], dtype=np.int64),
        "compensator": np.array([r["compensator"] for r in records], dtype=object),
        "status": np.array([r["status"] for r in records], dtype=object),
        "error": np.array([r["error"] for r in records], dtype=object),
    }
    for key in varied:
        values = [r["params"].get(key) for r in records]
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        cols[key] = (
            np.array(values, dtype=np.float64) if numeric else np.array(values, dtype=object)
        )
    for name, path in TABLE_COLUMNS:
        cols[name] = np.array([_lookup(r["table"], path) for r in records], dtype=np.float64)
    cols["wall_s"] = np.array([r["wall_s"] for r in records], dtype=np.float64)
    return cols


def _frame(columns: Mapping[str, npt.NDArray[Any]]) -> Any:
    try:
        pandas = importlib.import_module("pandas")
    except ImportError:
        return None
    return pandas.DataFrame(dict(columns))


def runs(
    spec: str | os.PathLike[str] | Mapping[str, Any],
    *,
    logs_dir: str | os.PathLike[str] | None = None,
) -> tuple[list[str], list[str], list[str]]:
    """The runs of ``spec`` (a sweep file, or a dict of its structure; relative paths in a
    dict are relative to the working directory) as JSON strings, with the varied keys and
    the compensator names. ``ValueError`` names the file (or ``sweep spec``), line and key of
    a bad sweep."""
    logs = None if logs_dir is None else os.fspath(logs_dir)
    if isinstance(spec, Mapping):
        return _native.sweep_runs(json.dumps(dict(spec)), True, os.getcwd(), logs)
    return _native.sweep_runs(os.fspath(spec), False, None, logs)


def run_one(run: str) -> str:
    """Runs one run (the JSON of one of :func:`runs`) and returns its record as JSON: the
    task a Dask worker runs. The GIL is released while it runs."""
    return _native.sweep_run(run)


def sweep(
    spec: str | os.PathLike[str] | Mapping[str, Any],
    client: Any = None,
    *,
    threads: int | None = None,
    logs_dir: str | os.PathLike[str] | None = None,
) -> SweepResult:
    """Runs the sweep ``spec`` (a sweep file, or a dict of the same structure; see
    ``zeroslack sweep --help``) and returns its results.

    Without ``client``, every run runs in this process on ``threads`` worker threads (default:
    one per core). With a ``dask.distributed.Client``, each run is one task on its cluster
    (``pure=False``: every run runs, even if two were equal). ``logs_dir`` keeps each run's MCAP
    log there (a directory every worker can write to).

    A run that fails is a record with ``status == "failed"`` and its ``error``; the others go
    on. Raises ``ValueError`` for a bad sweep (its file, line and key) and
    ``KeyboardInterrupt`` after Ctrl-C (the runs stopped, their boards held and stopped).
    """
    specs, varied, compensators = runs(spec, logs_dir=logs_dir)
    if client is None:
        texts = _native.sweep_local(specs, threads)
    else:
        futures = client.map(run_one, specs, pure=False)
        texts = client.gather(futures)
    records = [json.loads(t) for t in texts]
    records.sort(key=lambda r: r["run"])
    cols = _columns(records, varied)
    return SweepResult(
        records=records,
        varied=list(varied),
        compensators=list(compensators),
        columns=cols,
        frame=_frame(cols),
    )
