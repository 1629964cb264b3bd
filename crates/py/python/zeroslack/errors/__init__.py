"""Where a run's tracking error comes from: its own-axis error split into parts a compensator
or a calibration can act on.

For a run of one axis with input (desired) angle ``x`` and output (measured) angle ``y``, both
in degrees, the error ``e = y - x`` is fitted by least squares as

    e = offset + gain * x + quadratic * x**2 + s * (direction + direction_per_deg * |x|)

with ``s`` the sign of the input's rate (+1 rising, -1 falling, 0 at rest). ``gain`` is the
output's gain error (the output has gain ``1 + gain``); ``direction`` is half the gap between
the rising and the falling branch at zero input (negative: the tip lags, the hysteresis left
uncompensated; positive: over-compensated), and ``direction_per_deg`` how that half-gap grows
with the bend; what none of them explain is the residual. The samples are those of ``zeroslack.plot.run_samples``
(the tracker samples in the run's evaluation window, the input interpolated at their times).

From the command line, one row per run of a ``zeroslack experiment`` or ``zeroslack
calibrate`` log::

    python -m zeroslack.errors runs/experiment.mcap --compensator fitted
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .._native import read_mcap
from ..plot import _MEASURED, _RUNS, _TARGET, RunSamples, _marked_run

__all__ = ["ErrorParts", "RunParts", "decompose", "decompose_log", "main"]



@dataclass(frozen=True)
class ErrorParts:
    """The parts of one run's own-axis error (see the module docs); angles in degrees."""

    #: Mean absolute error (deg).
    mae_deg: float
    #: Constant part (deg).
    offset_deg: float
    #: Gain error: the output's gain over the input's is ``1 + gain``.
    gain: float
    #: Part even in the input (deg per deg^2).
    quadratic_per_deg: float
    #: Half the gap between the rising and the falling branch at zero input (deg).
    direction_deg: float
    #: Growth of that half-gap with ``|x|`` (deg per deg).
    direction_per_deg: float
    #: Mean absolute error left after the five parts (deg).
    residual_mae_deg: float
    #: Samples fitted.
    samples: int


def decompose(run: RunSamples) -> ErrorParts:
    """The parts of ``run``'s error (module docs). Raises ``ValueError`` when the run has
    fewer than 10 samples or does not both rise and fall."""
    x = np.asarray(run.input_deg, dtype=np.float64)
    e = np.asarray(run.output_deg, dtype=np.float64) - x
    t = np.asarray(run.time_s, dtype=np.float64)
    if x.size < 10:
        raise ValueError(f"{run.axis} trial {run.trial}: {x.size} samples, at least 10 needed")
    s = np.sign(np.gradient(x, t))
    if not ((s > 0).any() and (s < 0).any()):
        raise ValueError(f"{run.axis} trial {run.trial}: the input does not both rise and fall")
    a = np.column_stack([np.ones_like(x), x, x * x, s, s * np.abs(x)])
    coef, *_ = np.linalg.lstsq(a, e, rcond=None)
    residual = e - a @ coef
    return ErrorParts(
        mae_deg=float(np.abs(e).mean()),
        offset_deg=float(coef[0]),
        gain=float(coef[1]),
        quadratic_per_deg=float(coef[2]),
        direction_deg=float(coef[3]),
        direction_per_deg=float(coef[4]),
        residual_mae_deg=float(np.abs(residual).mean()),
        samples=int(x.size),
    )


@dataclass(frozen=True)
class RunParts:
    """One run of a log and the parts of its error."""

    #: ``"ap"`` or ``"rl"``.
    axis: str
    #: Trial (the iteration in a calibration log).
    trial: int
    #: The run marker's compensator description.
    compensator: str
    #: The parts.
    parts: ErrorParts


def decompose_log(
    log: Mapping[str, Mapping[str, npt.NDArray[Any]]] | str | os.PathLike[str],
    compensator: str | None = None,
) -> list[RunParts]:
    """Every run of ``log`` (a dict from ``zeroslack.read_mcap`` or a log's path), in the
    order they ran, with the parts of its error; with ``compensator``, only the runs whose
    compensator description starts with it. Raises ``ValueError`` naming what the log
    lacks."""
    if isinstance(log, (str, os.PathLike)):
        log = read_mcap(log, topics=[_RUNS, _TARGET, _MEASURED])
    runs = log.get(_RUNS)
    if runs is None or "compensator" not in runs:
        raise ValueError(f"the log has no {_RUNS} markers with a compensator")
    out = []
    for i, (phase, name) in enumerate(zip(runs["phase"], runs["compensator"])):
        if phase != "start" or (compensator is not None and not str(name).startswith(compensator)):
            continue
        samples = _marked_run(log, i)
        out.append(RunParts(samples.axis, samples.trial, str(name), decompose(samples)))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m zeroslack.errors LOG.mcap [--compensator PREFIX]``: a table of the parts
    of each run's error. Exit code 2 on a log it cannot read."""
    parser = argparse.ArgumentParser(
        prog="python -m zeroslack.errors",
        description="Split each run's own-axis tracking error into offset, gain, even, "
        "direction-dependent (hysteresis) and residual parts.",
    )
    parser.add_argument("log", help="an MCAP log of zeroslack experiment or calibrate")
    parser.add_argument(
        "--compensator",
        metavar="PREFIX",
        help="only the runs whose compensator starts with PREFIX (none, directional, fitted)",
    )
    args = parser.parse_args(argv)
    try:
        rows = decompose_log(args.log, args.compensator)
    except (OSError, ValueError) as e:
        print(f"error: {args.log}: {e}", file=sys.stderr)
        return 2
    print(
        f"{'axis':4} {'trial':>5}  {'MAE':>5} {'offset':>6} {'gain %':>6} {'quad':>8} "
        f"{'dir':>5} {'dir/deg':>7} {'resid':>5}  compensator"
    )
    for r in rows:
        p = r.parts
        print(
            f"{r.axis:4} {r.trial:5d}  {p.mae_deg:5.2f} {p.offset_deg:+6.2f} {100 * p.gain:+6.2f} "
            f"{p.quadratic_per_deg:+8.5f} {p.direction_deg:+5.2f} {p.direction_per_deg:+7.4f} "
            f"{p.residual_mae_deg:5.2f}  {r.compensator}"
        )
    return 0
