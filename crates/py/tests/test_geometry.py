"""tip_pose and the angle <-> curvature maps of the constant-curvature section."""

from __future__ import annotations

import math

import numpy as np
import pytest

import zeroslack as zs

L0 = 0.06


def test_the_pose_is_a_named_tuple() -> None:
    pose = zs.tip_pose([0.0, 2.0], L0)
    assert isinstance(pose, zs.TipPose) and isinstance(pose, tuple)
    assert pose._fields == ("bending_angle_rad", "position_m")
    assert pose.bending_angle_rad == pose[0] == pytest.approx(2.0 * L0)
    assert pose.position_m is pose[1] and pose.position_m.shape == (3,)


def test_stacked_curvatures_keep_their_leading_axes(rng: np.random.Generator) -> None:
    q = rng.uniform(-40.0, 40.0, (4, 5, 2))
    pose = zs.tip_pose(q, L0)
    assert pose.bending_angle_rad.shape == (4, 5) and pose.position_m.shape == (4, 5, 3)
    flat = zs.tip_pose(q.reshape(20, 2), L0)
    np.testing.assert_array_equal(pose.bending_angle_rad.ravel(), flat.bending_angle_rad)
    np.testing.assert_array_equal(pose.position_m.reshape(20, 3), flat.position_m)
    for f in (zs.angles_from_curvature, zs.curvature_from_angles):
        out = f(q, L0)
        assert out.shape == (4, 5, 2)
        np.testing.assert_array_equal(out.reshape(20, 2), f(q.reshape(20, 2), L0))
    # A failing row of a stack is named by its index.
    q[2, 3] = [np.nan, 0.0]
    with pytest.raises(ValueError, match=r"^row \(2, 3\): q = \[NaN"):
        zs.tip_pose(q, L0)
    # Empty stacks stay empty with their shape.
    empty = zs.tip_pose(np.zeros((0, 3, 2)), L0)
    assert empty.bending_angle_rad.shape == (0, 3) and empty.position_m.shape == (0, 3, 3)


def test_straight_section_points_up() -> None:
    angle, position = zs.tip_pose([0.0, 0.0], L0)
    assert isinstance(angle, float) and angle == 0.0
    assert position.shape == (3,) and position.dtype == np.float64
    np.testing.assert_array_equal(position, [0.0, 0.0, L0])


def test_quarter_circles_by_hand() -> None:
    k = math.pi / 2 / L0
    r = 1 / k
    # ky > 0 bends toward +x; kx > 0 toward -y.
    angle, p = zs.tip_pose([0.0, k], L0)
    assert angle == pytest.approx(math.pi / 2, rel=1e-15)
    np.testing.assert_allclose(p, [r, 0.0, r], atol=1e-15)
    _, p = zs.tip_pose([k, 0.0], L0)
    np.testing.assert_allclose(p, [0.0, -r, r], atol=1e-15)


def test_batch_matches_the_closed_form(rng: np.random.Generator) -> None:
    q = rng.uniform(-50.0, 50.0, (1000, 2))
    q[0] = [0.0, 0.0]
    q[1] = [1e-12, -1e-12]
    angle, p = zs.tip_pose(q, L0)
    assert angle.shape == (1000,) and p.shape == (1000, 3)
    k = np.hypot(q[:, 0], q[:, 1])
    np.testing.assert_allclose(angle, k * L0, rtol=1e-15)
    t = k[2:] * L0
    bow = (1 - np.cos(t)) / k[2:] ** 2
    expect = np.column_stack([q[2:, 1] * bow, -q[2:, 0] * bow, np.sin(t) / k[2:]])
    np.testing.assert_allclose(p[2:], expect, rtol=1e-9, atol=1e-15)
    # Continuous through k = 0: p_x / ky -> l0^2 / 2.
    assert p[1, 0] / q[1, 1] == pytest.approx(L0 * L0 / 2, rel=1e-9)
    np.testing.assert_allclose(p[0], [0.0, 0.0, L0])
    # One row gives the same numbers as the batch.
    a5, p5 = zs.tip_pose(q[5], L0)
    assert a5 == np.asarray(angle)[5]
    np.testing.assert_array_equal(p5, p[5])


def test_tip_pose_errors() -> None:
    with pytest.raises(ValueError, match=r"^row 1: q = \[NaN, 0\.0\]: input contains NaN"):
        zs.tip_pose([[0.0, 0.0], [math.nan, 0.0]], L0)
    with pytest.raises(ValueError, match="bending-section length must be > 0"):
        zs.tip_pose(np.zeros((0, 2)), 0.0)
    with pytest.raises(ValueError, match="NaN or infinity"):
        zs.tip_pose([0.0, 0.0], math.inf)
    with pytest.raises(ValueError, match=r"q: expected shape \(2,\), \(M, 2\) or \(\.\.\., 2\), got \(4,\)"):
        zs.tip_pose([0.0, 0.0, 0.0, 0.0], L0)
    assert zs.tip_pose(np.zeros((0, 2)), L0)[1].shape == (0, 3)


def test_angles_and_curvature_round_trip(rng: np.random.Generator) -> None:
    q = rng.uniform(-40.0, 40.0, (100, 2))
    angles = zs.angles_from_curvature(q, L0)
    np.testing.assert_allclose(angles, q * L0, rtol=1e-15)
    np.testing.assert_allclose(zs.curvature_from_angles(angles, L0), q, rtol=1e-14)
    np.testing.assert_allclose(
        zs.curvature_from_angles([math.radians(90), 0.0], L0), [math.pi / 2 / L0, 0.0]
    )
    assert zs.angles_from_curvature([1.0, 2.0], L0).shape == (2,)
    with pytest.raises(ValueError, match=r"^row 2: angles = \[inf, 0\.0\]"):
        zs.curvature_from_angles([[0.0, 0.0], [0.0, 0.0], [math.inf, 0.0]], L0)
    with pytest.raises(ValueError, match="length must be > 0"):
        zs.angles_from_curvature([1.0, 2.0], -L0)
