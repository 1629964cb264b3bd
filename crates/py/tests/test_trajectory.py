"""Sinusoid and MinJerk: values, shapes, rest at the ends and errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

import zeroslack as zs


def test_sinusoid_shape_window_and_rest() -> None:
    s = zs.Sinusoid("ap", 1.0, 10.0, 2.0, offset=0.1, ease=2.5)
    assert (s.axis, s.amplitude, s.period, s.cycles, s.offset, s.ease) == (
        "ap",
        1.0,
        10.0,
        2.0,
        0.1,
        2.5,
    )
    assert s.duration == 25.0
    assert s.window == (2.5, 22.5)
    assert s.peak == pytest.approx(1.1)
    one = s.sample(5.0)
    assert one.shape == (2,) and one[1] == 0.0
    t = np.linspace(0.0, s.duration, 2501)
    x = s.sample(t)
    assert x.shape == (2501, 2) and x.dtype == np.float64
    np.testing.assert_array_equal(x[:, 1], 0.0)
    # At rest at both ends, full amplitude inside the window.
    assert x[0, 0] == pytest.approx(0.1, abs=1e-12) and x[-1, 0] == pytest.approx(0.1, abs=1e-12)
    v = np.gradient(x[:, 0], t)
    assert abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3
    assert s.sample(2.5 + 2.5)[0] == pytest.approx(1.1, abs=1e-12)
    np.testing.assert_array_equal(s.sample(t[:10]), x[:10])
    # Held outside [0, duration].
    np.testing.assert_allclose(s.sample([-5.0, 100.0])[:, 0], [0.1, 0.1], atol=1e-12)


def test_sinusoid_without_ease_is_the_papers_target() -> None:
    s = zs.Sinusoid("RL", 0.5, 4.0, 1.0)
    assert s.axis == "rl"
    t = np.linspace(0.0, 4.0, 9)
    np.testing.assert_allclose(s.sample(t)[:, 1], 0.5 * np.sin(2 * np.pi * t / 4.0), atol=1e-15)
    np.testing.assert_array_equal(s.sample(t)[:, 0], 0.0)
    assert "Sinusoid(axis='rl'" in repr(s)


@pytest.mark.parametrize(
    ("kwargs", "reason"),
    [
        (dict(period=0.0), "`period` must be positive"),
        (dict(cycles=-1.0), "`cycles` must be positive"),
        (dict(ease=-1.0), "`ease` must be positive"),
        (dict(amplitude=math.nan), "`amplitude` must be finite"),
        (dict(axis="x"), "axis must be 'ap' or 'rl'"),
    ],
)
def test_sinusoid_errors(kwargs: dict[str, object], reason: str) -> None:
    args: dict[str, object] = dict(axis="ap", amplitude=1.0, period=1.0, cycles=1.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=reason):
        zs.Sinusoid(**args)  # type: ignore[arg-type]


def test_sample_errors() -> None:
    s = zs.Sinusoid("ap", 1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match=r"^row 2: t = \[NaN\]: the time is NaN"):
        s.sample([0.0, 0.1, math.nan])
    with pytest.raises(ValueError, match=r"^t = \[inf\]"):
        s.sample(math.inf)
    # Any array of times is a stack: (2, 3) times give (2, 3, 2) targets.
    t = np.linspace(0.0, 1.0, 6).reshape(2, 3)
    stacked = s.sample(t)
    assert stacked.shape == (2, 3, 2)
    np.testing.assert_array_equal(stacked.reshape(6, 2), s.sample(t.ravel()))
    with pytest.raises(ValueError, match=r"^row \(1, 0\): t = \[NaN\]"):
        s.sample([[0.0, 0.1], [math.nan, 0.2]])


def test_min_jerk_through_waypoints() -> None:
    pts = [[0.0, 0.0, 0.0], [1.0, 1.0, -0.5], [3.0, 0.0, 0.5]]
    mj = zs.MinJerk(pts)
    np.testing.assert_array_equal(mj.waypoints, pts)
    assert mj.duration == 3.0
    np.testing.assert_array_equal(mj.sample(1.0), [1.0, -0.5])
    np.testing.assert_array_equal(mj.sample([-1.0, 9.0]), [[0.0, 0.0], [0.0, 0.5]])
    # The quintic 10 s^3 - 15 s^4 + 6 s^5 at s = 1/2 is 1/2.
    assert mj.sample(0.5)[0] == pytest.approx(0.5, abs=1e-15)
    s = 0.25
    assert mj.sample(0.25)[0] == pytest.approx(10 * s**3 - 15 * s**4 + 6 * s**5, abs=1e-15)
    # At rest at a waypoint.
    dt = 1e-5
    v = (mj.sample(1.0 + dt) - mj.sample(1.0 - dt)) / (2 * dt)
    assert np.all(np.abs(v) < 1e-6)
    t = np.linspace(-1.0, 4.0, 501)
    assert mj.sample(t).shape == (501, 2)
    assert zs.MinJerk([2.0, 0.1, 0.2]).duration == 0.0
    assert repr(mj) == "MinJerk(<3 waypoints>)"


def test_min_jerk_errors() -> None:
    with pytest.raises(ValueError, match="waypoint 1: time must increase"):
        zs.MinJerk([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    with pytest.raises(ValueError, match="at least one waypoint"):
        zs.MinJerk(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="`waypoint` must be finite"):
        zs.MinJerk([[0.0, math.nan, 0.0]])
    with pytest.raises(ValueError, match=r"waypoints: expected shape .* got \(2, 2\)"):
        zs.MinJerk([[0.0, 1.0], [1.0, 2.0]])
    with pytest.raises(ValueError, match=r"waypoints: expected shape \(K, 3\), got \(1, 2, 3\)"):
        zs.MinJerk([[[0.0, 0.0, 0.0], [1.0, 1.0, -0.5]]])
