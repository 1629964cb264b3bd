"""The typed results of ``tip_pose``, ``run_experiment`` and ``SimulatedBoard.status``
(re-exported by ``zeroslack``)."""

from __future__ import annotations

from typing import List, Literal, NamedTuple, Optional, TypedDict, Union

import numpy as np
import numpy.typing as npt

__all__ = ["BoardStatus", "ErrorRow", "ExperimentResult", "Reduction", "RunResult", "TipPose"]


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


class BoardLink(TypedDict):
    """The host's counters of its link to the board, over the experiment's connection."""

    #: Frames received from the board with a good CRC.
    frames: int
    #: Frames refused for a bad CRC.
    crc_errors: int
    #: Frames refused for bad COBS, a short frame or one too long.
    framing_errors: int
    #: Good-CRC frames that were not a board message.
    not_a_message: int
    #: Board frames lost on the way (gaps in the board's sequence numbers).
    lost: int
    #: Host frames sent again.
    retransmissions: int
    #: Trajectory points dropped as late, by the host or by the board.
    late_points: int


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
    #: The host's counters of its link to the board.
    board_link: BoardLink
    #: Ticks the board ran more than its bound behind its clock since it started (a
    #: standalone board too slow for its speed; 0 in process). When above 0 the host also
    #: warns on stderr.
    board_late_ticks: int
    #: The board's worst lag behind its clock since it started (ms of wall time).
    board_max_lag_ms: float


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


class BoardStatus(TypedDict):
    """What ``SimulatedBoard.status`` (and its operations) return: the document
    ``zeroslack status --json`` writes."""

    #: The board's state: ``"idle"``, ``"ready"``, ``"released"``, ``"fault"``, ...
    state: str
    #: The board's tick.
    tick: int
    #: Frames received with a good CRC.
    frames: int
    crc_errors: int
    malformed: int
    nacks: int
    duplicates: int
    out_of_order: int
    retransmissions: int
    #: Trajectory points waiting in the board's queue.
    queue_depth: int
    #: The latched fault (``"EngageFailed { motor: 0 }"``), ``None`` without one.
    fault: Optional[str]
    #: Rod positions from the contact position (mm), one per motor.
    motor_pos_mm: List[float]
    #: Motor forces (N).
    motor_force_n: List[float]
    #: Tendon tension estimates (N).
    tension_n: List[float]
    #: ``"in-process simulator"`` or the board's address.
    board: str
    #: Whether a catheter is attached, as its connector reports.
    catheter_attached: bool
    #: The attached catheter's id (``None`` without one).
    catheter_id: Optional[int]
    #: Ticks that ran more than the clock's bound late since the board started.
    late_ticks: int
    #: The worst lag of a tick behind its clock since the board started (ms).
    max_lag_ms: float


class CalibrationResult(TypedDict):
    """What ``SimulatedBoard.calibrate`` returns (the calibration itself is in the file it
    wrote)."""

    #: Whether the last iteration changed every parameter by less than the tolerance.
    converged: bool
    #: Whether the loop stopped after its second iteration or later because every axis's
    #: measured gain was within 10 % of 1 (without ``iterations`` only).
    gain_settled: bool
    #: Iterations run.
    iterations: int
    #: The identified bending stiffness per axis (AP, RL), N m^2.
    kb: List[float]
    #: The identified rotation of the tendon layout (deg).
    rotation_deg: float
    #: The id of the catheter it was identified on (``None`` for one without an id).
    catheter_id: Optional[int]
    #: The calibration file written.
    calibration: str
    #: The MCAP log written.
    log: str
    #: The summary ``zeroslack calibrate`` prints.
    text: str
