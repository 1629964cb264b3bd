"""The paper's Fig. 2 from a ``zeroslack experiment`` log, drawn with matplotlib.

matplotlib is an optional dependency (``pip install "zeroslack[plot]"``); it is imported when
a figure is drawn, never when this module is.

The data are the log's own (see ``zeroslack.read_mcap``): the ``/experiment/run`` markers pick
the run pair (one axis and trial, without and with compensation) and its evaluation window
(the full-amplitude cycles), ``/tip/measured`` gives the output angle (the EM tracker's
per-axis bending angle of the tip direction) and ``/target`` the input angle (the desired
angle, interpolated linearly at the tracker's sample times within the run), as the Rust
evaluation behind Table 1 and ``zeroslack report --plot`` aligns them.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, Union

import numpy as np
import numpy.typing as npt

from ._native import read_mcap

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["RunSamples", "figure2", "run_samples"]

_Columns = Mapping[str, npt.NDArray[Any]]
#: A log as ``zeroslack.read_mcap`` returns it, or the path of one.
LogLike = Union[Mapping[str, _Columns], str, "os.PathLike[str]"]

_RUNS = "/experiment/run"
_TARGET = "/target"
_MEASURED = "/tip/measured"


@dataclass(frozen=True)
class RunSamples:
    """The tracker samples of one run inside its evaluation window."""

    #: Axis the run bends: ``"ap"`` or ``"rl"``.
    axis: str
    #: Trial number, from 1.
    trial: int
    #: Whether hysteresis compensation was on.
    compensated: bool
    #: Log time of each sample (s), shape (M,).
    time_s: npt.NDArray[np.float64]
    #: Input: the desired angle on the run's axis at each sample (deg), shape (M,).
    input_deg: npt.NDArray[np.float64]
    #: Output: the measured angle on the run's axis (deg), shape (M,).
    output_deg: npt.NDArray[np.float64]


def _topic(log: Mapping[str, _Columns], topic: str, columns: tuple[str, ...]) -> _Columns:
    table = log.get(topic)
    if table is None:
        raise ValueError(f"the log has no {topic} messages: not a log of `zeroslack experiment`")
    missing = [c for c in ("log_time_s", *columns) if c not in table]
    if missing:
        raise ValueError(f"{topic}: no column {', '.join(missing)}")
    return table


def _by_time(table: _Columns, *columns: str) -> list[npt.NDArray[np.float64]]:
    """``log_time_s`` and ``columns`` of ``table`` as float64, sorted by time."""
    t = np.asarray(table["log_time_s"], dtype=np.float64)
    order = np.argsort(t, kind="stable")
    return [t[order]] + [np.asarray(table[c], dtype=np.float64)[order] for c in columns]


def run_samples(
    log: Mapping[str, _Columns],
    axis: str,
    trial: int,
    compensated: bool,
    compensator: str | None = None,
) -> RunSamples:
    """The samples of the run of ``axis`` (``"ap"``/``"rl"``), ``trial`` and condition in
    ``log`` (a dict from ``zeroslack.read_mcap``); with ``compensator``, the run whose
    compensator description (the run marker's ``compensator``: ``none``, ``directional ...``,
    ``fitted ...``) starts with it, as a log with the fitted compensator has two compensated
    runs per trial.

    The run spans its ``start`` marker to its ``end`` marker (the log's last target when it
    has none, as for a killed run). Raises ``ValueError`` naming the run when the log has no
    such run or no tracker sample inside its window.
    """
    axis = axis.lower()
    if axis not in ("ap", "rl"):
        raise ValueError(f"axis must be 'ap' or 'rl', got {axis!r}")
    label = f"{axis} trial {trial} ({'comp' if compensated else 'no comp'})"
    columns: tuple[str, ...] = ("phase", "axis", "trial", "compensated")
    if compensator is not None:
        columns += ("compensator",)
        label += f" with compensator {compensator!r}"
    runs = _topic(log, _RUNS, columns)
    phase = np.asarray(runs["phase"])
    start = (
        (phase == "start")
        & (np.asarray(runs["axis"]) == axis)
        & (np.asarray(runs["trial"]) == trial)
        & (np.asarray(runs["compensated"]) == compensated)
    )
    if compensator is not None:
        start &= np.char.startswith(np.asarray(runs["compensator"], dtype=str), compensator)
    hits = np.flatnonzero(start)
    if hits.size == 0:
        have = sorted(
            {
                f"{a} trial {int(t)} ({'comp' if c else 'no comp'})"
                for p, a, t, c in zip(phase, runs["axis"], runs["trial"], runs["compensated"])
                if p == "start"
            }
        )
        raise ValueError(f"the log has no run {label}; it has: {', '.join(have) or 'none'}")
    return _marked_run(log, int(hits[0]))


def _marked_run(log: Mapping[str, _Columns], i: int) -> RunSamples:
    """The samples of the run whose ``start`` marker is row ``i`` of the log's
    ``/experiment/run`` messages (see ``run_samples``)."""
    runs = _topic(
        log, _RUNS, ("phase", "run", "axis", "trial", "compensated", "eval_start_s", "eval_end_s")
    )
    phase = np.asarray(runs["phase"])
    if not (0 <= i < phase.size and phase[i] == "start"):
        raise ValueError(f"row {i} of {_RUNS} is not a run's start marker")
    axis, trial, compensated = str(runs["axis"][i]), int(runs["trial"][i]), bool(runs["compensated"][i])
    label = f"{axis} trial {trial} ({'comp' if compensated else 'no comp'})"
    times = np.asarray(runs["log_time_s"], dtype=np.float64)
    t0 = float(times[i])
    index = np.asarray(runs["run"])
    ends = np.flatnonzero((phase == "end") & (index == index[i]) & (times >= t0))
    w0, w1 = float(runs["eval_start_s"][i]), float(runs["eval_end_s"][i])

    target_t, *desired = _by_time(
        _topic(log, _TARGET, (f"desired_{axis}_deg",)), f"desired_{axis}_deg"
    )
    t1 = float(times[ends[0]]) if ends.size else float(target_t[-1]) if target_t.size else t0
    in_run = (target_t >= t0) & (target_t <= t1)
    target_t, target = target_t[in_run], desired[0][in_run]

    tip_t, output = _by_time(_topic(log, _MEASURED, (f"{axis}_deg",)), f"{axis}_deg")
    keep = (tip_t >= max(w0, t0)) & (tip_t <= min(w1, t1))
    if target_t.size:
        keep &= (tip_t >= target_t[0]) & (tip_t <= target_t[-1])
    else:
        keep &= False
    if not keep.any():
        raise ValueError(f"run {label}: no tracker sample inside the evaluation window")
    time_s = tip_t[keep]
    return RunSamples(
        axis=axis,
        trial=trial,
        compensated=compensated,
        time_s=time_s,
        input_deg=np.interp(time_s, target_t, target),
        output_deg=output[keep],
    )


def _limits(*series: npt.NDArray[np.float64]) -> tuple[float, float]:
    lo = min(float(s.min()) for s in series)
    hi = max(float(s.max()) for s in series)
    pad = max((hi - lo) * 0.05, 1e-6)
    return lo - pad, hi + pad


def _time_panel(ax: Axes, title: str, run: RunSamples, limits: tuple[float, float]) -> None:
    t = run.time_s - run.time_s[0]
    ax.plot(t, run.input_deg, color="C0", linewidth=1.0, label="input (desired)")
    ax.plot(t, run.output_deg, color="C1", linewidth=1.6, label="output (EM tracker)")
    ax.set(title=title, xlabel="time [s]", ylabel="bending angle [deg]", ylim=limits)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")


def _loop_panel(ax: Axes, title: str, run: RunSamples, limits: tuple[float, float]) -> None:
    ax.plot(limits, limits, color="black", alpha=0.3, linewidth=1.0, label="output = input")
    ax.plot(run.input_deg, run.output_deg, color="C1", linewidth=1.6, label="measured")
    ax.set(
        title=title,
        xlabel="input angle [deg]",
        ylabel="output angle [deg]",
        xlim=limits,
        ylim=limits,
        aspect="equal",
    )
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")


def figure2(
    log: LogLike,
    *,
    axis: Literal["ap", "rl", "AP", "RL"] = "ap",
    trial: int = 1,
    save: str | os.PathLike[str] | None = None,
    dpi: float = 150.0,
) -> Figure:
    """The paper's Fig. 2 for one run pair of a ``zeroslack experiment`` log: (a) time
    against output angle without compensation, (b) with hysteresis compensation, (c) input
    against output angle (the hysteresis loop) without compensation, (d) with. The time
    panels also show the input; the loop panels the line output = input. All four share one
    angle range (deg).

    ``log`` is a dict from ``zeroslack.read_mcap`` or the path of an MCAP log (of which only
    ``/experiment/run``, ``/target`` and ``/tip/measured`` are read); ``axis`` and
    ``trial`` pick the run pair. With ``save``, the figure is also written there (the format
    from the file name's extension, at ``dpi``).

    Returns a ``matplotlib.figure.Figure`` with four axes, in the order (a), (b), (c), (d).
    It is not registered with ``matplotlib.pyplot``: save it, or display it (Jupyter shows it
    inline). Raises ``ImportError`` without matplotlib and ``ValueError`` when the log lacks
    the run pair.
    """
    try:
        from matplotlib.figure import Figure
    except ImportError as e:
        raise ImportError(
            "zeroslack.plot.figure2 needs matplotlib: pip install 'zeroslack[plot]' "
            "(or pip install matplotlib)"
        ) from e
    source = None
    if isinstance(log, (str, os.PathLike)):
        source = os.fspath(log)
        log = read_mcap(log, topics=[_RUNS, _TARGET, _MEASURED])
    if isinstance(trial, bool) or int(trial) != trial:
        raise ValueError(f"trial must be an integer, got {trial!r}")
    off = run_samples(log, axis, int(trial), compensated=False)
    on = run_samples(log, axis, int(trial), compensated=True)
    limits = _limits(off.input_deg, off.output_deg, on.input_deg, on.output_deg)

    fig = Figure(figsize=(11.0, 8.5), layout="constrained")
    (a, b), (c, d) = fig.subplots(2, 2)
    name = off.axis.upper()
    title = f"{name} bending, trial {off.trial}"
    fig.suptitle(f"{title} ({os.path.basename(source)})" if source else title)
    _time_panel(a, "(a) without compensation", off, limits)
    _time_panel(b, "(b) with hysteresis compensation", on, limits)
    _loop_panel(c, "(c) without compensation", off, limits)
    _loop_panel(d, "(d) with compensation", on, limits)
    if save is not None:
        fig.savefig(save, dpi=dpi)
    return fig
