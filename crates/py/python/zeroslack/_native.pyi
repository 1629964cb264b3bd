"""Type stub of the native module ``zeroslack._native`` (hand-written, checked by
``mypy.stubtest`` against the built module).

Units are SI: m, N, N*m, rad, s; curvature ``q = [kx, ky]`` in 1/m.

Row functions accept one row, shape ``(W,)``, a batch, shape ``(M, W)``, or any stack of rows,
shape ``(..., W)``, of anything numpy converts to float64, and return float64 arrays with the
same leading axes. A batch is one call into Rust with the GIL released. Errors:

- ``ValueError`` for invalid input: a wrong shape (the message names the expected shape), NaN
  or infinity (never silent NaN output), invalid parameters (the core's reason);
- ``InfeasibleError`` (a ``ValueError``) when no tensions within ``[tmin, tmax]`` hold the
  requested curvature;
- ``TypeError`` for a ``numpy.ma.MaskedArray``: the values under its mask would be used, so
  fill them (``q.filled(value)``) or drop those rows (``numpy.ma.compress_rows(q)``) first.

In a batch the message starts with the offending row: ``"row 17: q = [0.0, 400.0]: ..."``
(``"row (2, 3): ..."`` in a stack).
"""

import os
from collections.abc import Mapping, Sequence
from typing import Any, Literal, final

import numpy as np
import numpy.typing as npt
from typing_extensions import Self, TypeAlias

from ._results import BoardStatus, CalibrationResult, ExperimentResult, TipPose

_FloatArray: TypeAlias = npt.NDArray[np.float64]
_Path: TypeAlias = str | os.PathLike[str]

__all__ = [
    "MAX_TENDONS",
    "MIN_TENDONS",
    "CatheterParams",
    "DirectionalShift",
    "InfeasibleError",
    "MinJerk",
    "Model",
    "NoCompensation",
    "SimulatedBoard",
    "Sinusoid",
    "__version__",
    "angles_from_curvature",
    "curvature_from_angles",
    "read_mcap",
    "run_experiment",
    "sweep_local",
    "sweep_run",
    "sweep_runs",
    "tip_pose",
    "write_calibration",
    "_experiment_defaults",
]

__version__: str
#: Smallest supported number of tendons.
MIN_TENDONS: int
#: Largest supported number of tendons.
MAX_TENDONS: int

class InfeasibleError(ValueError):
    """The requested curvature needs tendon tensions outside [tmin, tmax]."""

@final
class CatheterParams:
    """The controller's calibration of one catheter with N tendons (3 <= N <= 8), in SI units.

    Validated by the core when built (``ValueError`` with the core's reason) and immutable;
    use ``replace`` for a changed copy. Per-tendon values (``dx``, ``dy``, ``lt``, ``kt``) are
    sequences of one entry per tendon; ``kb`` is a float (both axes) or a pair
    ``[kb_x, kb_y]``. Keyword-only values left as ``None`` take the core's defaults (80 mm
    stroke, 10 N motor force, 160 degree envelope).

    Equal parameters compare and hash equal (usable as dict keys and in sets); they pickle
    (for multiprocessing and Dask) through ``to_dict``.
    """

    def __new__(
        cls,
        l0: float,
        kb: float | npt.ArrayLike,
        dx: npt.ArrayLike,
        dy: npt.ArrayLike,
        lt: npt.ArrayLike,
        kt: npt.ArrayLike,
        tmin: float,
        tmax: float,
        spool_ratio: float = 3.0,
        *,
        stroke: float | None = None,
        motor_force_max: float | None = None,
        max_bending_angle: float | None = None,
    ) -> Self: ...
    @staticmethod
    def default() -> CatheterParams:
        """The paper's robot: four tendons at 0/90/180/270 degrees on a 1.2 mm radius, a
        60 mm bending section, tmin 2.5 N at the spool (0.5 N at the tip through the sheath),
        tmax 30 N, a 3:1 spool."""
    @staticmethod
    def symmetric(n_tendons: int, radius: float) -> CatheterParams:
        """``n_tendons`` tendons evenly spaced on a circle of ``radius`` (m), the first at +x,
        everything else at the defaults."""
    @property
    def n_tendons(self) -> int:
        """Number of tendons N."""
    @property
    def l0(self) -> float:
        """Length of the bending section (m)."""
    @property
    def kb(self) -> tuple[float, float]:
        """Bending stiffness about x and y (N*m^2)."""
    @property
    def dx(self) -> tuple[float, ...]:
        """x offset of each tendon from the central axis (m)."""
    @property
    def dy(self) -> tuple[float, ...]:
        """y offset of each tendon from the central axis (m)."""
    @property
    def lt(self) -> tuple[float, ...]:
        """Unstretched length of each tendon (m)."""
    @property
    def kt(self) -> tuple[float, ...]:
        """Length-normalised stiffness E*A of each tendon (N)."""
    @property
    def tmin(self) -> float:
        """Minimum tension of every tendon (N): the zero-slack bound."""
    @property
    def tmax(self) -> float:
        """Maximum tension of every tendon (N)."""
    @property
    def spool_ratio(self) -> float:
        """Motor displacement per unit tendon displacement (the paper's 3:1 spool)."""
    @property
    def stroke(self) -> float:
        """Usable motor stroke (m)."""
    @property
    def motor_force_max(self) -> float:
        """Largest motor force the drive may command (N)."""
    @property
    def max_bending_angle(self) -> float:
        """Largest bending angle the envelope allows in any plane (rad)."""
    def to_dict(self) -> dict[str, Any]:
        """Every field as floats and lists of floats (JSON-ready); ``kb`` is a pair."""
    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CatheterParams:
        """Parameters from a dict like ``to_dict()``'s. Unknown or missing keys raise
        ``ValueError`` naming the key; optional keys take the defaults."""
    def replace(self, **changes: Any) -> CatheterParams:
        """A validated copy with some fields changed: ``p.replace(tmin=1.0)``."""
    def __eq__(self, value: object, /) -> bool: ...
    def __hash__(self) -> int: ...
    def __reduce__(self) -> tuple[Any, tuple[dict[str, Any]]]: ...

@final
class Model:
    """The paper's model, eqs (1)-(3), and the minimum-energy tension allocation:
    ``K q = D tau``, ``y = G tau``, ``q = K^-1 D G^-1 y``, with
    ``tau = argmin 0.5 |tau|^2`` subject to ``D tau = K q`` and ``tmin <= tau <= tmax``.

    Immutable; pickles (for multiprocessing and Dask) as its parameters."""

    def __new__(cls, params: CatheterParams) -> Self: ...
    def __reduce__(self) -> tuple[type[Model], tuple[CatheterParams]]: ...
    @property
    def params(self) -> CatheterParams:
        """The parameters the model was built from."""
    @property
    def n_tendons(self) -> int:
        """Number of tendons N."""
    @property
    def K(self) -> _FloatArray:
        """Bending stiffness ``diag(kb_x, kb_y)`` (N*m^2), shape (2, 2)."""
    @property
    def D(self) -> _FloatArray:
        """Moment arms (m), shape (2, N): column i is ``[-dy_i, dx_i]``."""
    @property
    def G(self) -> _FloatArray:
        """Compliance ``D^T l0 K^-1 D + diag(lt / kt)`` (m/N), shape (N, N)."""
    def forward(self, y: npt.ArrayLike) -> _FloatArray:
        """Curvature ``q = K^-1 D G^-1 y`` (1/m) from tendon displacements ``y`` (m):
        (N,) -> (2,), (M, N) -> (M, 2), (..., N) -> (..., 2)."""
    def allocate(self, q: npt.ArrayLike) -> _FloatArray:
        """Minimum-energy tensions (N) holding curvature ``q`` (1/m): (2,) -> (N,),
        (M, 2) -> (M, N), (..., 2) -> (..., N). Raises ``InfeasibleError`` naming the row
        when no tensions in ``[tmin, tmax]`` do."""
    def inverse(self, q: npt.ArrayLike) -> _FloatArray:
        """Tendon displacements ``y = G tau(q)`` (m) for curvature ``q`` (1/m):
        (2,) -> (N,), (M, 2) -> (M, N), (..., 2) -> (..., N). ``forward(inverse(q)) == q``."""
    def motor_positions(self, q: npt.ArrayLike) -> _FloatArray:
        """Motor positions ``spool_ratio * y`` (m from the zero-tension contact) for
        curvature ``q`` (1/m): (2,) -> (N,), (M, 2) -> (M, N), (..., 2) -> (..., N). Stroke
        limits are not checked here (the control step does)."""

def tip_pose(q: npt.ArrayLike, l0: float) -> TipPose:
    """Constant-curvature tip pose ``TipPose(bending_angle_rad, position_m)`` for curvature
    ``q`` (1/m) and section length ``l0`` (m): ``t = |q| l0``,
    ``p = [ky (1 - cos t), -kx (1 - cos t), k sin t] / k^2`` (continuous through k = 0).

    ``q`` of shape (..., 2) gives a bending angle of shape (...) and a position of shape
    (..., 3): one row, shape (2,), gives a float and an array of shape (3,); a batch,
    shape (M, 2), arrays of shapes (M,) and (M, 3).
    """

def angles_from_curvature(q: npt.ArrayLike, l0: float) -> _FloatArray:
    """Per-axis bending angles ``[ap, rl] = l0 q`` (rad) for curvature ``q`` (1/m):
    (..., 2) -> (..., 2)."""

def curvature_from_angles(angles: npt.ArrayLike, l0: float) -> _FloatArray:
    """Curvature ``q = [ap, rl] / l0`` (1/m) for per-axis bending angles (rad):
    (..., 2) -> (..., 2)."""

@final
class DirectionalShift:
    """The paper's hysteresis compensator on one axis: ``commanded = desired + s`` with
    ``s -> +width/2`` while the desired angle rises and ``-width/2`` while it falls, the
    direction decided by a play operator of width ``deadband`` (rad; ``None``: the paper's
    0.5 degree) and the shift swinging over ``ramp_s`` seconds (0: a step). Stateful."""

    def __new__(cls, width: float, deadband: float | None = None, ramp_s: float = 0.0) -> Self: ...
    @staticmethod
    def paper() -> DirectionalShift:
        """The paper's +-10 degree step (width 20 degrees) with a 0.5 degree deadband."""
    @property
    def width(self) -> float:
        """Backlash width (rad); the shift is +-width/2."""
    @property
    def deadband(self) -> float:
        """Reversal (rad) of the desired angle that flips the direction of motion."""
    @property
    def ramp_s(self) -> float:
        """Time (s) for the shift to swing from -width/2 to +width/2."""
    @property
    def direction(self) -> float:
        """Current direction of motion: +1 rising, -1 falling, 0 not yet known."""
    def compensate(self, desired: float, dt: float) -> float:
        """The angle to command (rad) for ``desired`` (rad), ``dt`` (s, finite, >= 0) after
        the previous call."""
    def apply(self, desired: npt.ArrayLike, dt: float) -> _FloatArray:
        """``compensate`` over a sequence ``desired`` (rad, shape (M,)) sampled every ``dt``
        (s), continuing from the current state; returns shape (M,). On an error (naming the
        row) the state is unchanged."""
    def reset(self) -> None:
        """Forgets the direction of motion, as at power-up."""

@final
class NoCompensation:
    """Commands the desired angle unchanged (the same interface as ``DirectionalShift``)."""

    def __new__(cls) -> Self: ...
    def compensate(self, desired: float, dt: float) -> float:
        """``desired`` itself (rad)."""
    def apply(self, desired: npt.ArrayLike, dt: float) -> _FloatArray:
        """``desired`` (rad, shape (M,)) itself, checked to be finite."""
    def reset(self) -> None:
        """Nothing to forget."""

@final
class Sinusoid:
    """``offset + amplitude e(t) sin(2 pi (t - ease) / period)`` (rad) on one axis, the
    envelope ``e`` easing in over the first ``ease`` seconds and out over the last, with
    ``cycles`` full-amplitude cycles between: the paper's validation target."""

    def __new__(
        cls,
        axis: Literal["ap", "rl", "AP", "RL"],
        amplitude: float,
        period: float,
        cycles: float,
        offset: float = 0.0,
        ease: float = 0.0,
    ) -> Self: ...
    @property
    def axis(self) -> Literal["ap", "rl"]:
        """The axis that moves: ``"ap"`` (about x, kx) or ``"rl"`` (about y, ky)."""
    @property
    def amplitude(self) -> float:
        """Amplitude (rad)."""
    @property
    def period(self) -> float:
        """Period (s)."""
    @property
    def cycles(self) -> float:
        """Number of full-amplitude cycles."""
    @property
    def offset(self) -> float:
        """Centre angle (rad)."""
    @property
    def ease(self) -> float:
        """Ease-in and ease-out time (s)."""
    @property
    def duration(self) -> float:
        """Total length (s): ``cycles * period + 2 * ease``."""
    @property
    def window(self) -> tuple[float, float]:
        """Start and end (s) of the full-amplitude cycles."""
    @property
    def peak(self) -> float:
        """Largest absolute angle (rad) reached."""
    def sample(self, t: float | npt.ArrayLike) -> _FloatArray:
        """Target ``[ap, rl]`` (rad) at time ``t`` (s): a float gives shape (2,), shape (M,)
        gives (M, 2), any shape (...) gives (..., 2). Held at the ends outside
        ``[0, duration]``."""

@final
class MinJerk:
    """Rest-to-rest minimum-jerk segments (``10 s^3 - 15 s^4 + 6 s^5``) through waypoints,
    given as rows ``[t_s, ap_rad, rl_rad]`` with strictly increasing times."""

    def __new__(cls, waypoints: npt.ArrayLike) -> Self: ...
    @property
    def waypoints(self) -> _FloatArray:
        """The waypoints, shape (K, 3)."""
    @property
    def duration(self) -> float:
        """Time (s) from the first waypoint to the last."""
    def sample(self, t: float | npt.ArrayLike) -> _FloatArray:
        """Target ``[ap, rl]`` (rad) at time ``t`` (s, measured on the waypoints' clock): a
        float gives shape (2,), shape (M,) gives (M, 2), any shape (...) gives (..., 2).
        Held outside the waypoints."""

def read_mcap(
    path: _Path, topics: Sequence[str] | None = None
) -> dict[str, dict[str, npt.NDArray[Any]]]:
    """A zeroslack MCAP log as numpy columns: ``{topic: {column: array}}``, read and decoded by
    the Rust reader of ``zeroslack report`` (each message checked against its record type).

    Every topic of ``topics`` (default: all of ``/target``, ``/tip/measured``,
    ``/tip/model``, ``/motors``, ``/tendons``, ``/board/state``, ``/board/events``,
    ``/board/status``, ``/experiment/run``, ``/transforms``, ``/scene``) that has messages in
    the file maps to its columns, one entry per message in file order (naming fewer topics
    decodes less: ``/scene`` is the slowest to convert). An unknown topic name is a
    ``ValueError``. The columns:

    - ``log_time_s``: the message's log time (board time, s), float64;
    - one column per JSON field of the record, named as in the log (units in the names:
      ``desired_ap_deg``, ``position_mm``, ``tension_n``): numbers (integers such as ``tick``
      or ``run`` included) as float64, with NaN where a message lacks the field (``wall_s``
      on ``start`` markers); fixed-length number lists as float64 arrays of shape (M, k)
      (``position_mm`` (M, 3), ``quaternion_wxyz`` (M, 4), per-tendon lists (M, N));
      strings as numpy str arrays; booleans as bool;
    - nested objects flattened with dotted names: the Foxglove ``/transforms`` give
      ``translation.x``, ``rotation.w``, ``timestamp.sec``, ... as float64;
    - anything else (``/scene``'s ``entities``, lists of objects or of varying length) as a
      numpy object array of the JSON values as dicts and lists.

    Channels of other topics are skipped. A killed run's file without its end is read up to
    its last complete chunk.

    Raises ``OSError`` (``FileNotFoundError``, ``IsADirectoryError``, ... with the path as
    ``filename``) when the file cannot be read, and ``ValueError`` naming the file (and the
    topic and time of the message) when it is not MCAP, is damaged, or has a message that
    does not decode as its record.
    """

def run_experiment(
    *,
    connect: str | None = None,
    serial: _Path | None = None,
    plant: _Path | None = None,
    calibration: _Path | None = None,
    ignore_catheter_id: bool = False,
    tracker: str | _Path | None = None,
    amplitude_deg: float = 60.0,
    period_s: float = 8.0,
    cycles: float = 2.0,
    trials: int = 3,
    axes: str | Sequence[str] = ("ap", "rl"),
    ease_s: float = 2.0,
    compensator: Literal["directional", "none", "fitted"] | None = None,
    comp_width_deg: float | None = None,
    comp_deadband_deg: float = 0.5,
    comp_ramp_s: float = 0.0,
    drive: Literal["zero-slack", "knob"] = "zero-slack",
    telemetry_every: int = 1,
    telemetry_fields: Literal["all", "angles"] = "all",
    point_every: int = 1,
    lead_ticks: int = 60,
    out: _Path,
    live: str | None = None,
    json: _Path | None = None,
    no_progress: bool = False,
    board: SimulatedBoard | None = None,
) -> ExperimentResult:
    """Runs the paper's validation experiment (``zeroslack experiment``): per axis and trial an
    eased sinusoid of bending angle without and then with hysteresis compensation, the EM
    tracker as ground truth, everything logged to the MCAP file ``out``; returns the
    ``ExperimentResult`` that ``zeroslack experiment --json`` writes.

    The keyword arguments are the command line's options (``amplitude_deg`` is
    ``--amplitude-deg``), with its defaults; ``None`` keeps the default. The board is the
    in-process simulator unless ``connect`` (``HOST:PORT``) or ``serial`` (a device path)
    names a standalone one; ``plant`` (a plant file) is for the in-process board only and
    ``tracker`` (``HOST:PORT`` or a device path) for a standalone one; ``calibration`` is the
    controller's calibration file, refused when it was identified on another catheter than
    the attached one unless ``ignore_catheter_id``. ``board``, a ``SimulatedBoard``, runs the
    experiment on that board as it stands (its catheter engaged, or engaged first) instead of
    a fresh one, and leaves it ready for the next call; it cannot be combined with
    ``connect``, ``serial``, ``plant`` or ``tracker``. ``axes`` is ``"ap"``, ``"rl"``, ``"ap,rl"`` or a sequence
    of them, in the order to run. ``compensator`` (default ``"directional"``, the paper's) and
    ``comp_width_deg``, ``comp_deadband_deg``, ``comp_ramp_s`` set the compensated runs.
    ``drive`` is ``"zero-slack"`` (the paper's) or ``"knob"`` (the conventional drive).
    ``telemetry_every`` (board ticks between telemetry frames), ``telemetry_fields``
    (``"all"`` or ``"angles"``), ``point_every`` (ticks between trajectory points, which the
    board interpolates) and ``lead_ticks`` size the link for a slow board or UART. ``live``
    (``"IP:PORT"``) also serves the run to Foxglove over its WebSocket protocol, in a build
    with the live view.
    The log is written to ``out`` only (no other file or folder is created); ``json`` also
    writes the result there as JSON.

    The progress bar (``no_progress=False``) is drawn on stderr only when stderr is a
    terminal. Runs with the GIL released. Ctrl-C (``KeyboardInterrupt``) holds and stops the
    board and finishes the log, as on the command line, then raises.

    Raises ``TypeError`` for an argument of the wrong type, ``ValueError`` naming the
    argument for a bad value (``period_s = -1: must be greater than 0``), conflicting
    arguments, an amplitude past the envelope, an output folder that does not exist, an
    unreadable calibration or an unreachable board, and ``RuntimeError`` when the board,
    the link or the log fails during the run."""

@final
class SimulatedBoard:
    """A simulated board (firmware and plant) in this process that keeps its state between
    calls: its catheter can be released, detached and another attached, then engaged, as
    between two patients. ``plant`` is a plant file (the default plant without); the
    controller starts with the default calibration.

    ``zeroslack.run_experiment(board=...)`` runs the experiment on it. Operations the board
    or the fan lock refuses raise ``RuntimeError`` saying what was refused and why; a bad
    file raises ``ValueError`` naming it. Every call runs with the GIL released; one call at
    a time (a call from another thread waits)."""

    def __new__(cls, plant: _Path | None = None) -> Self: ...
    def status(self) -> BoardStatus:
        """The board's status (``zeroslack status --json``): its state, whether a catheter is
        attached and its id, the counters, the motors and tensions, and how far its ticks
        ran behind its clock (``late_ticks``, ``max_lag_ms``; an in-process board has no
        clock to fall behind)."""
    def release(self) -> BoardStatus:
        """Releases the catheter (``zeroslack release``): tensions ramp down, the rods retract
        clear of the anchors and the board forgets the contacts and zeros; returns the status
        once released. Accepted only straight and at rest (stopped, ready, or holding
        straight): otherwise ``RuntimeError`` with the board's state and what to do, and
        nothing moves."""
    def engage(self) -> BoardStatus:
        """Engages the attached catheter (``zeroslack engage``): the rods find the anchors by
        magnetic contact, then pretension; returns the status once ready. With no catheter
        attached the board finds no contact within the engage travel and faults
        (``EngageFailed``): ``RuntimeError`` saying so and what to do (``clear_fault``,
        ``release``, attach a catheter, engage again)."""
    def stop(self) -> BoardStatus:
        """Stops the board straight, every tendon at ``tmin`` (``zeroslack stop``); returns the
        status."""
    def clear_fault(self) -> BoardStatus:
        """Clears a latched fault (``zeroslack clear-fault``); returns the status.
        ``RuntimeError`` while the cause is still present."""
    def detach_catheter(self) -> int | None:
        """The bench operation between patients: detaches the attached catheter and returns its
        id (``None`` for a catheter without one). ``RuntimeError`` when none is attached or a
        rod is forward of the fan lock (``release`` first)."""
    def attach_catheter(self, catheter: _Path) -> int | None:
        """Attaches the catheter of the catheter file ``catheter`` (a plant file's front portion:
        ``[front]`` with its id, ``motors.contact_gap_mm``, ``[tendons]``, ``[sheath]``,
        ``[shaft]``, ``[drift]``, ``[catheter]``) and returns its id. ``ValueError`` naming the
        file and key when it cannot be read; ``RuntimeError`` when a catheter is attached
        already or a rod is forward of the fan lock, as the fan lock would refuse it."""
    def load_calibration(self, calibration: _Path, *, ignore_catheter_id: bool = False) -> None:
        """Loads the calibration file ``calibration`` into the controller (the catheter straight:
        released, idle, stopped or ready). A file identified on another catheter than the
        attached one is refused with ``ValueError`` naming both ids, unless
        ``ignore_catheter_id``; an unreadable file is a ``ValueError`` naming it, and a board
        that refuses the load (the catheter bent) a ``RuntimeError``."""
    def calibrate(
        self,
        write_calibration: _Path,
        *,
        out: _Path,
        iterations: int | None = None,
        tolerance: float = 0.01,
        amplitude_deg: float = 60.0,
        period_s: float = 8.0,
        cycles: float = 1.0,
        ease_s: float = 1.0,
        calibration: _Path | None = None,
        ignore_catheter_id: bool = False,
    ) -> CalibrationResult:
        """Calibrates the attached catheter (``zeroslack calibrate``): per iteration and axis an
        uncompensated sinusoid of ``amplitude_deg`` and ``period_s`` and one of half the
        amplitude and a quarter of the period (``iterations`` of them; without it 2, and up to
        4 while the last measured a gain more than 10 % from 1), the parameters and the
        hysteresis model fitted from the tracker's data, logged to the MCAP file ``out``; writes the calibration file
        ``write_calibration`` with the attached catheter's id and returns a dict:
        ``converged``, ``gain_settled``, ``iterations``, ``kb`` (N m^2 per axis), ``rotation_deg`` (the
        layout's identified rotation), ``catheter_id``, ``calibration`` and ``log`` (the two
        paths) and ``text`` (what the command prints). ``calibration`` is the initial guess
        (the default calibration without), refused when identified on another catheter unless
        ``ignore_catheter_id``. The controller keeps its calibration: load the written file
        with ``load_calibration``. ``ValueError`` names a bad argument or file,
        ``RuntimeError`` a refusal or failure of the board; nothing is written then."""

def write_calibration(
    path: _Path, params: CatheterParams, *, catheter_id: int | None = None
) -> None:
    """Writes a calibration file (as ``zeroslack calibrate --write-calibration`` does) holding
    ``params``, a catheter of 4 tendons, and, when given, the id of the catheter it was
    identified on, ``catheter_id``: a board with another catheter attached refuses it unless
    told to ignore the id. ``ValueError`` for another tendon count or a path that cannot be
    written."""

def _experiment_defaults() -> dict[str, str | list[str] | None]:
    """The options of ``zeroslack experiment`` with their defaults as its parser defines them:
    ``{name: default}`` with names as keyword arguments (``amplitude_deg``), each default as
    the command line's text (``"60"``), a list of texts for a list option (``["ap", "rl"]``),
    ``"false"`` for a bare flag, ``None`` without a default. For the tests, which compare it
    with ``run_experiment``'s signature."""


def sweep_runs(
    spec: _Path,
    is_json: bool = False,
    base_dir: _Path | None = None,
    logs_dir: _Path | None = None,
) -> tuple[list[str], list[str], list[str]]:
    """The runs of a sweep, each as the JSON of its `RunSpec`. `spec` is a path to a sweep
    file, or, with `is_json`, the sweep file's structure as JSON text (relative paths in it
    are relative to `base_dir`). `logs_dir`, when given, keeps each run's MCAP log there.
    """

def sweep_run(run: str) -> str:
    """Runs one run (the JSON of a `RunSpec`) and returns its record's JSON. A failed run is a
    record with `status` `failed`, not an exception.
    """

def sweep_local(runs: Sequence[str], threads: int | None = None) -> list[str]:
    """Runs every run on `threads` worker threads in this process and returns the records'
    JSON in run order.
    """
