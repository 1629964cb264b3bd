"""CatheterParams: construction, validation by the core, dict and pickle round trips."""

from __future__ import annotations

import json
import math
import pickle
from typing import Any

import numpy as np
import pytest
from conftest import TENDON_COUNTS

import zeroslack as zs

R = 1.2e-3


def four_tendons(**changes: Any) -> dict[str, Any]:
    values: dict[str, Any] = dict(
        l0=0.06,
        kb=2e-4,
        dx=[R, 0.0, -R, 0.0],
        dy=[0.0, R, 0.0, -R],
        lt=[1.0] * 4,
        kt=[6.3e3] * 4,
        tmin=0.5,
        tmax=30.0,
    )
    values.update(changes)
    return values


def test_default_is_the_papers_robot(params: zs.CatheterParams) -> None:
    assert params.n_tendons == 4
    assert params.l0 == 0.06
    assert params.kb == (2e-4, 2e-4)
    assert (params.tmin, params.tmax, params.spool_ratio) == (2.5, 30.0, 3.0)
    assert params.stroke == 0.080
    assert params.motor_force_max == 10.0
    assert math.isclose(params.max_bending_angle, math.radians(160.0), rel_tol=1e-15)
    # Tendons at 0, 90, 180, 270 degrees on a 1.2 mm radius.
    np.testing.assert_allclose(params.dx, [R, 0.0, -R, 0.0], atol=1e-18)
    np.testing.assert_allclose(params.dy, [0.0, R, 0.0, -R], atol=1e-18)
    assert params.lt == (1.0,) * 4
    assert params.kt == (6.3e3,) * 4


def test_constructor_accepts_sequences_arrays_and_kb_pairs() -> None:
    p = zs.CatheterParams(**four_tendons())
    assert p.kb == (2e-4, 2e-4)
    q = zs.CatheterParams(
        **four_tendons(kb=[2e-4, 3e-4], dx=np.array([R, 0.0, -R, 0.0]), lt=(1.0, 1.0, 1.0, 1.0))
    )
    assert q.kb == (2e-4, 3e-4)
    assert q.dx == p.dx and q.lt == p.lt
    # Integers convert like numpy converts them.
    i = zs.CatheterParams(**four_tendons(lt=[1, 1, 1, 1], tmax=30))
    assert i.lt == (1.0,) * 4 and isinstance(i.tmax, float)


def test_keyword_defaults_are_the_cores(params: zs.CatheterParams) -> None:
    p = zs.CatheterParams(**four_tendons())
    assert p.spool_ratio == params.spool_ratio
    assert p.stroke == params.stroke
    assert p.motor_force_max == params.motor_force_max
    assert p.max_bending_angle == params.max_bending_angle
    q = zs.CatheterParams(
        **four_tendons(), spool_ratio=2.0, stroke=0.05, motor_force_max=3.6, max_bending_angle=1.0
    )
    assert (q.spool_ratio, q.stroke, q.motor_force_max, q.max_bending_angle) == (
        2.0,
        0.05,
        3.6,
        1.0,
    )


@pytest.mark.parametrize("n", TENDON_COUNTS)
def test_every_supported_tendon_count(n: int) -> None:
    sym = zs.CatheterParams.symmetric(n, 1e-3)
    assert sym.n_tendons == n
    phi = 2 * np.pi * np.arange(n) / n
    np.testing.assert_allclose(sym.dx, 1e-3 * np.cos(phi), atol=1e-18)
    np.testing.assert_allclose(sym.dy, 1e-3 * np.sin(phi), atol=1e-18)
    explicit = zs.CatheterParams(
        0.06, 2e-4, sym.dx, sym.dy, [1.0] * n, [6.3e3] * n, 2.5, 30.0
    )
    assert explicit == sym


@pytest.mark.parametrize("n", [0, 1, 2, 9, 12])
def test_unsupported_tendon_counts_are_refused(n: int) -> None:
    with pytest.raises(ValueError, match=f"{n} tendons are not supported"):
        zs.CatheterParams(0.06, 2e-4, [R] * n, [R] * n, [1.0] * n, [1.0] * n, 0.5, 30.0)
    with pytest.raises(ValueError, match="not supported"):
        zs.CatheterParams.symmetric(n, 1e-3)


@pytest.mark.parametrize(
    ("changes", "reason"),
    [
        (dict(l0=0.0), "`l0` must be greater than zero"),
        (dict(l0=-0.06), "`l0` must be greater than zero"),
        (dict(l0=math.nan), "`l0` must be finite"),
        (dict(kb=[2e-4, math.inf]), "`kb` must be finite"),
        (dict(kb=[2e-4, -1.0]), "`kb` must be greater than zero"),
        (dict(kt=[6.3e3, 6.3e3, 0.0, 6.3e3]), "`kt` must be greater than zero"),
        (dict(lt=[1.0, -1.0, 1.0, 1.0]), "`lt` must be greater than zero"),
        (dict(dx=[R, math.nan, -R, 0.0]), "`dx` must be finite"),
        (dict(tmin=40.0), "tension bounds must satisfy 0 <= tmin <= tmax"),
        (dict(tmin=-0.1), "tension bounds"),
        (dict(tmax=math.inf), "`tmax` must be finite"),
        (dict(dy=[0.0] * 4), "D has rank < 2"),
        (dict(spool_ratio=0.0), "`spool_ratio` must be greater than zero"),
        (dict(max_bending_angle=4.0), "`max_bending_angle` is outside its physical range"),
        (dict(stroke=-1.0), "`stroke` must be greater than zero"),
    ],
)
def test_invalid_values_raise_the_cores_reason(changes: dict[str, Any], reason: str) -> None:
    with pytest.raises(ValueError, match=reason.replace("(", r"\(").replace(")", r"\)")):
        zs.CatheterParams(**four_tendons(**changes))


def test_mismatched_and_malformed_lists_are_named() -> None:
    with pytest.raises(ValueError, match="dx has 4, dy has 3, lt has 4, kt has 4"):
        zs.CatheterParams(**four_tendons(dy=[0.0, R, 0.0]))
    with pytest.raises(ValueError, match=r"dx: expected shape \(M,\), got \(2, 2\)"):
        zs.CatheterParams(**four_tendons(dx=[[R, 0.0], [-R, 0.0]]))
    with pytest.raises(ValueError, match="kb: expected a float or a pair"):
        zs.CatheterParams(**four_tendons(kb=[1e-4, 1e-4, 1e-4]))


def test_dict_round_trip_is_exact_and_json_ready(params: zs.CatheterParams) -> None:
    d = params.to_dict()
    assert list(d) == [
        "l0",
        "kb",
        "dx",
        "dy",
        "lt",
        "kt",
        "tmin",
        "tmax",
        "spool_ratio",
        "stroke",
        "motor_force_max",
        "max_bending_angle",
    ]
    assert zs.CatheterParams.from_dict(d) == params
    assert zs.CatheterParams.from_dict(json.loads(json.dumps(d))) == params
    six = zs.CatheterParams.symmetric(6, 2e-3)
    assert zs.CatheterParams.from_dict(six.to_dict()) == six


def test_from_dict_names_bad_keys(params: zs.CatheterParams) -> None:
    with pytest.raises(ValueError, match="unknown key `tmin_n`"):
        zs.CatheterParams.from_dict({**params.to_dict(), "tmin_n": 0.5})
    d = params.to_dict()
    del d["kt"]
    with pytest.raises(ValueError, match="missing key `kt`"):
        zs.CatheterParams.from_dict(d)
    with pytest.raises(ValueError, match="`l0` must be greater than zero"):
        zs.CatheterParams.from_dict({**params.to_dict(), "l0": 0.0})
    with pytest.raises(TypeError, match="expects a dict"):
        zs.CatheterParams.from_dict([("l0", 0.06)])  # type: ignore[arg-type]
    # Optional keys may be left out.
    required = {k: v for k, v in params.to_dict().items() if k not in ("stroke", "spool_ratio")}
    assert zs.CatheterParams.from_dict(required) == params


def test_replace_validates_and_leaves_the_original(params: zs.CatheterParams) -> None:
    changed = params.replace(tmin=1.0, kb=[1e-4, 3e-4])
    assert changed.tmin == 1.0 and changed.kb == (1e-4, 3e-4)
    assert params.tmin == 2.5
    assert changed != params
    with pytest.raises(ValueError, match="tension bounds"):
        params.replace(tmin=31.0)
    with pytest.raises(ValueError, match="unknown key `tmn`"):
        params.replace(tmn=1.0)


def test_immutable_equal_picklable_and_repr_evaluates(params: zs.CatheterParams) -> None:
    with pytest.raises(AttributeError):
        params.l0 = 1.0  # type: ignore[misc]
    assert params == zs.CatheterParams.default()
    assert params != zs.CatheterParams.symmetric(4, 1e-3)
    assert pickle.loads(pickle.dumps(params)) == params
    assert eval(repr(params), {"CatheterParams": zs.CatheterParams}) == params
