"""The typed results of ``tip_pose`` and ``run_experiment`` (re-exported by ``zeroslack``)."""

from __future__ import annotations

from typing import List, Literal, NamedTuple, Optional, TypedDict, Union

import numpy as np
import numpy.typing as npt

__all__ = ["ErrorRow", "ExperimentResult", "Reduction", "RunResult", "TipPose"]


class TipPose(NamedTuple):
    """The tip pose of a constant-curvature section (``zeroslack.tip_pose``)."""

    #: Bending angle ``t = |q| l0`` (rad), shape (...): for one row a ``numpy.float64``
    #: scalar (a float too).
    bending_angle_rad: Union[np.float64, npt.NDArray[np.float64]]
    #: Tip position (m) relative to the base of the section, shape (..., 3).
    position_m: npt.NDArray[np.float64]


class ErrorRow(TypedDict):
    """One row of Table 1: mean absolute error and its standard deviation."""

    #: MAE of the tip position (mm).
    position_mae_mm: float
    #: Standard deviation of the tip position error (mm).
    position_std_mm: float
    #: MAE of the bending angle (deg).
    angle_mae_deg: float
    #: Standard deviation of the bending angle error (deg).
    angle_std_deg: float


class Reduction(TypedDict):
    """Table 1's "% reduction" row: how much compensation lowers each MAE (%)."""

    position: float
    angle: float


class RunResult(ErrorRow):
    """The errors of one run (one axis, trial and condition)."""

    #: The axis the run bends.
    axis: Literal["ap", "rl"]
    #: Trial number, from 1.
    trial: int
    #: Whether hysteresis compensation was on.
    compensated: bool
    #: Tracker samples evaluated.
    samples: int
    #: Mean hysteresis loop width (deg); ``None`` when not measurable.
    hysteresis_width_deg: Optional[float]
    #: Mean dead zone after the reversals (deg); ``None`` when not measurable.
    dead_zone_deg: Optional[float]


class _ExperimentKeys(TypedDict):
    """The keys every ``ExperimentResult`` has."""

    #: Table 1 without compensation, pooled over the runs.
    no_comp: ErrorRow
    #: Table 1 with compensation.
    comp: ErrorRow
    #: MAE reductions (%).
    reduction_pct: Reduction
    #: Mean loop width without compensation (deg); ``None`` when not measurable.
    hysteresis_width_deg: Optional[float]
    #: Board time the experiment took (s).
    simulated_s: float
    #: Wall-clock time (s).
    wall_s: Optional[float]
    #: Mean loop width with compensation (deg); ``None`` when not measurable.
    hysteresis_width_comp_deg: Optional[float]
    #: How the board drove the tendons.
    drive: Literal["zero-slack", "knob"]
    #: Mean dead zone after the reversals without compensation (deg); ``None`` when not
    #: measurable.
    dead_zone_deg: Optional[float]
    #: Mean dead zone with compensation (deg); ``None`` when not measurable.
    dead_zone_comp_deg: Optional[float]
    #: One entry per run, in the order run.
    runs: List[RunResult]
    #: Path of the MCAP log.
    log: str
    #: Size of the log (bytes).
    log_bytes: int
    #: Log bytes per board tick.
    log_bytes_per_tick: float
    #: The board: ``"in-process simulator"`` or its address.
    board: str


class ExperimentResult(_ExperimentKeys, total=False):
    """What ``run_experiment`` returns: the document ``zeroslack experiment --json`` writes.

    ``fitted`` and ``fitted_reduction_pct`` are there only when the calibration (from
    ``zeroslack calibrate``) holds a fitted hysteresis model for both axes: each trial then
    also runs the fitted compensator, a third condition beside ``no_comp`` and ``comp``.
    """

    #: Table 1 with the fitted compensator (the keys of ``no_comp``).
    fitted: ErrorRow
    #: MAE reductions with the fitted compensator against none (%).
    fitted_reduction_pct: Reduction
