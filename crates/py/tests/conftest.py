"""Shared fixtures: the paper's catheter, its model, reproducible random curvatures, and one
short experiment with its MCAP log."""

from __future__ import annotations

import pathlib
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest

import zeroslack as zs

TENDON_COUNTS = list(range(zs.MIN_TENDONS, zs.MAX_TENDONS + 1))


@pytest.fixture
def params() -> zs.CatheterParams:
    return zs.CatheterParams.default()


@pytest.fixture
def model(params: zs.CatheterParams) -> zs.Model:
    return zs.Model(params)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240917)


def curvatures_in_envelope(
    params: zs.CatheterParams, count: int, rng: np.random.Generator
) -> npt.NDArray[np.float64]:
    """Curvatures (1/m) whose bend lies within the envelope: uniform in the disk of radius
    max_bending_angle / l0, with a few exact zeros and axis-aligned rows mixed in."""
    radius = params.max_bending_angle / params.l0 * np.sqrt(rng.uniform(0.0, 1.0, count))
    phase = rng.uniform(0.0, 2.0 * np.pi, count)
    q = np.column_stack([radius * np.cos(phase), radius * np.sin(phase)])
    q[:3] = [[0.0, 0.0], [0.0, 20.0], [-30.0, 0.0]]
    return q


#: A short experiment: one AP trial without and with compensation, two 4 s cycles eased in
#: and out over 1 s (20 s of board time in all), enough for a measurable hysteresis loop.
SHORT_EXPERIMENT: dict[str, Any] = {
    "trials": 1,
    "axes": "ap",
    "period_s": 4,
    "cycles": 2,
    "ease_s": 1.0,
    "no_progress": True,
}


@dataclass(frozen=True, repr=False)
class Experiment:
    """One run of ``zeroslack.run_experiment`` and what it wrote."""

    options: dict[str, Any]
    result: zs.ExperimentResult
    log_path: pathlib.Path
    json_path: pathlib.Path
    log: dict[str, dict[str, npt.NDArray[Any]]]


@pytest.fixture(scope="session")
def experiment(tmp_path_factory: pytest.TempPathFactory) -> Experiment:
    """The short experiment, run once per session, and its log read back."""
    directory = tmp_path_factory.mktemp("experiment")
    log_path = directory / "short.mcap"
    json_path = directory / "short.json"
    result = zs.run_experiment(**SHORT_EXPERIMENT, out=log_path, json=json_path)
    return Experiment(
        options=dict(SHORT_EXPERIMENT),
        result=result,
        log_path=log_path,
        json_path=json_path,
        log=zs.read_mcap(log_path),
    )
