"""DirectionalShift and NoCompensation: the paper's +-w/2 shift, state, batches and errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

import zeroslack as zs

DEG = math.pi / 180


def test_paper_settings() -> None:
    c = zs.DirectionalShift.paper()
    assert c.width == pytest.approx(20 * DEG, rel=1e-15)
    assert c.deadband == pytest.approx(0.5 * DEG, rel=1e-15)
    assert c.ramp_s == 0.0
    assert zs.DirectionalShift(20 * DEG).deadband == c.deadband
    assert c.direction == 0.0
    assert repr(zs.DirectionalShift(0.5, 0.01, 0.2)) == (
        "DirectionalShift(width=0.5, deadband=0.01, ramp_s=0.2)"
    )


def test_shifts_by_half_width_in_the_direction_of_motion() -> None:
    c = zs.DirectionalShift(20 * DEG, 0.5 * DEG)
    assert c.compensate(0.0, 1e-3) == 0.0
    up = c.apply(np.arange(1, 101) * 0.1 * DEG, 1e-3)
    assert up.shape == (100,)
    assert up[-1] == pytest.approx(20 * DEG, abs=1e-12)  # +10 degrees on 10 degrees
    assert c.direction == 1.0
    down = c.apply(np.arange(99, -1, -1) * 0.1 * DEG, 1e-3)
    assert down[-1] == pytest.approx(-10 * DEG, abs=1e-12)  # -10 degrees on 0 degrees
    assert c.direction == -1.0
    c.reset()
    assert c.direction == 0.0


def test_apply_is_repeated_compensate(rng: np.random.Generator) -> None:
    desired = np.cumsum(rng.normal(0.0, 0.3 * DEG, 2000))
    one = zs.DirectionalShift(20 * DEG, 0.5 * DEG, ramp_s=0.05)
    batch = zs.DirectionalShift(20 * DEG, 0.5 * DEG, ramp_s=0.05)
    by_one = np.array([one.compensate(d, 1e-3) for d in desired])
    np.testing.assert_array_equal(batch.apply(desired[:700], 1e-3), by_one[:700])
    # The batch continues from the state the previous call left.
    np.testing.assert_array_equal(batch.apply(desired[700:], 1e-3), by_one[700:])
    assert batch.direction == one.direction


def test_ramp_limits_the_rate() -> None:
    c = zs.DirectionalShift(20 * DEG, 0.0, 0.1)
    c.compensate(0.0, 1e-3)
    # 20 degrees over 0.1 s is 0.2 degrees per millisecond.
    assert c.compensate(1e-3, 1e-3) == pytest.approx(1e-3 + 0.2 * DEG, abs=1e-12)


def test_errors_change_nothing() -> None:
    c = zs.DirectionalShift(20 * DEG, 0.5 * DEG)
    c.apply(np.linspace(0, 5 * DEG, 50), 1e-3)
    assert c.direction == 1.0
    bad = np.linspace(5 * DEG, 0, 50)
    bad[30] = math.nan
    with pytest.raises(ValueError, match=r"^row 30: desired = \[NaN\]: the desired angle is NaN"):
        c.apply(bad, 1e-3)
    assert c.direction == 1.0, "a refused batch must leave the state as it was"
    with pytest.raises(ValueError, match="desired angle is NaN or infinite"):
        c.compensate(math.inf, 1e-3)
    for dt in (-1e-3, math.nan, math.inf):
        with pytest.raises(ValueError, match="dt must be finite and >= 0"):
            c.compensate(0.0, dt)
        with pytest.raises(ValueError, match="dt must be finite and >= 0"):
            c.apply([0.0], dt)
    with pytest.raises(ValueError, match=r"desired: expected shape \(M,\), got \(2, 2\)"):
        c.apply(np.zeros((2, 2)), 1e-3)
    assert c.direction == 1.0


@pytest.mark.parametrize(
    ("args", "name"),
    [((math.nan,), "width"), ((-1.0,), "width"), ((1.0, -0.1), "deadband"), ((1.0, 0.0, math.inf), "ramp_s")],
)
def test_invalid_settings_are_named(args: tuple[float, ...], name: str) -> None:
    with pytest.raises(ValueError, match=f"compensator `{name}` must be finite and >= 0"):
        zs.DirectionalShift(*args)


def test_no_compensation_passes_through(rng: np.random.Generator) -> None:
    c = zs.NoCompensation()
    desired = rng.normal(0.0, 1.0, 100)
    np.testing.assert_array_equal(c.apply(desired, 1e-3), desired)
    assert c.compensate(0.25, 0.0) == 0.25
    c.reset()
    assert repr(c) == "NoCompensation()"
    with pytest.raises(ValueError, match="row 1"):
        c.apply([0.0, math.nan], 1e-3)
    with pytest.raises(ValueError, match="dt must be finite"):
        c.compensate(0.0, -1.0)
