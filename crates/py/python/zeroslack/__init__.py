"""zeroslack: the zero-slack separable ICE catheter manipulator from Python.

The model of the paper (eqs 1-3), the minimum-energy tension allocation, the constant-curvature
tip pose, the hysteresis compensators and the bending-angle trajectories, all computed by the
Rust crate ``zeroslack-core`` through the native module ``zeroslack._native``. Units are SI
(m, N, N*m, rad, s); curvature ``q = [kx, ky]`` is in 1/m.

Every function that takes rows accepts one row, shape ``(W,)``, a batch, shape ``(M, W)``, or
a stack of rows, shape ``(..., W)``, and returns the same leading axes; a batch is one call
into Rust with the GIL released. Masked arrays are refused (``TypeError``).

``tip_pose`` returns a ``TipPose`` (a named tuple of arrays) and ``run_experiment`` an
``ExperimentResult`` (a typed dict), both defined in this package.

The paper's validation runs through the host command line's library: ``run_experiment``
(``zeroslack experiment``), ``read_mcap`` (its MCAP logs as numpy columns) and
``zeroslack.plot.figure2`` (Fig. 2 with matplotlib, an optional dependency);
``zeroslack.errors`` splits a run's error into offset, gain, hysteresis and residual; ``sweep`` runs
the experiment over many plant parameters and options, in threads or on a Dask cluster.

``SimulatedBoard`` keeps an in-process board between calls for the separable workflow:
``release``, ``detach_catheter`` and ``attach_catheter`` (the bench between patients),
``engage``, ``status`` (the catheter attached and its id), ``load_calibration`` (refused for
another catheter's calibration unless told to ignore the id), and
``run_experiment(board=...)``; ``write_calibration`` writes a calibration file for a
catheter id.
"""

from ._native import (
    MAX_TENDONS,
    MIN_TENDONS,
    CatheterParams,
    DirectionalShift,
    InfeasibleError,
    MinJerk,
    Model,
    NoCompensation,
    SimulatedBoard,
    Sinusoid,
    __version__,
    angles_from_curvature,
    curvature_from_angles,
    read_mcap,
    run_experiment,
    tip_pose,
    write_calibration,
)
from . import errors, plot
from ._results import BoardLink, BoardStatus, CalibrationResult, ErrorRow, ExperimentResult, Reduction, RunResult, TipPose
from .sweep import SweepResult, sweep

__all__ = [
    "BoardLink",
    "BoardStatus",
    "CalibrationResult",
    "MAX_TENDONS",
    "MIN_TENDONS",
    "CatheterParams",
    "DirectionalShift",
    "ErrorRow",
    "ExperimentResult",
    "InfeasibleError",
    "MinJerk",
    "Model",
    "NoCompensation",
    "Reduction",
    "RunResult",
    "SimulatedBoard",
    "Sinusoid",
    "TipPose",
    "SweepResult",
    "__version__",
    "angles_from_curvature",
    "curvature_from_angles",
    "errors",
    "plot",
    "read_mcap",
    "run_experiment",
    "sweep",
    "tip_pose",
    "write_calibration",
]
