"""Shared fixtures: the paper's catheter, its model, and reproducible random curvatures."""

from __future__ import annotations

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
