"""numpy and Python conventions: stacks of rows keep their shape, masked arrays are refused,
Model and CatheterParams pickle (across processes too) and CatheterParams hashes."""

from __future__ import annotations

import multiprocessing
import pickle
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
from conftest import curvatures_in_envelope

import zeroslack as zs

L0 = 0.06


def row_functions(model: zs.Model) -> dict[str, tuple[Callable[[Any], Any], int, int]]:
    """Each function of rows: (function, input width, output width)."""
    n = model.n_tendons
    return {
        "allocate": (model.allocate, 2, n),
        "inverse": (model.inverse, 2, n),
        "motor_positions": (model.motor_positions, 2, n),
        "forward": (model.forward, n, 2),
        "angles_from_curvature": (lambda q: zs.angles_from_curvature(q, L0), 2, 2),
        "curvature_from_angles": (lambda a: zs.curvature_from_angles(a, L0), 2, 2),
        "tip_pose.position_m": (lambda q: zs.tip_pose(q, L0).position_m, 2, 3),
    }


def inputs(
    model: zs.Model, width: int, count: int, rng: np.random.Generator
) -> npt.NDArray[np.float64]:
    """``count`` curvatures well inside the envelope (width 2), or their displacements."""
    q = rng.uniform(-20.0, 20.0, (count, 2))
    return q if width == 2 else model.inverse(q)


@pytest.mark.parametrize("shape", [(6,), (2, 3), (3, 1, 2), (0, 4)])
def test_stacks_of_rows_keep_their_leading_axes(
    model: zs.Model, rng: np.random.Generator, shape: tuple[int, ...]
) -> None:
    count = int(np.prod(shape))
    for name, (f, width, out_width) in row_functions(model).items():
        flat = inputs(model, width, count, rng)
        stacked = flat.reshape(*shape, width)
        out = f(stacked)
        assert out.shape == (*shape, out_width), name
        # The same numbers as the flat batch, row for row.
        np.testing.assert_array_equal(out.reshape(count, out_width), f(flat), err_msg=name)


def test_a_stack_of_row_views_reads_the_logical_rows(
    model: zs.Model, rng: np.random.Generator
) -> None:
    # Non-contiguous and transposed inputs are read in logical order.
    q = curvatures_in_envelope(model.params, 24, rng).reshape(4, 6, 2)
    view = q.transpose(1, 0, 2)[::2]
    np.testing.assert_array_equal(model.allocate(view), model.allocate(np.ascontiguousarray(view)))


def test_masked_arrays_are_refused(model: zs.Model, rng: np.random.Generator) -> None:
    q = curvatures_in_envelope(model.params, 5, rng)
    masked = np.ma.masked_array(q, mask=np.zeros_like(q, dtype=bool))
    masked[2] = np.ma.masked
    for name, (f, width, _) in row_functions(model).items():
        x = masked if width == 2 else np.ma.masked_array(model.inverse(q), mask=False)
        with pytest.raises(TypeError, match="masked arrays are not accepted"):
            f(x)
    # Even without a masked value: the type says the values may not all be valid.
    with pytest.raises(TypeError, match=r"^q: masked arrays .* q\.filled\(value\)"):
        model.allocate(np.ma.masked_array(q))
    sinusoid = zs.Sinusoid("ap", 1.0, 1.0, 1.0)
    with pytest.raises(TypeError, match="^t: masked arrays"):
        sinusoid.sample(np.ma.masked_array([0.0, 0.5]))
    with pytest.raises(TypeError, match="^desired: masked arrays"):
        zs.DirectionalShift.paper().apply(np.ma.masked_array([0.0, 0.1]), 0.001)
    with pytest.raises(TypeError, match="^waypoints: masked arrays"):
        zs.MinJerk(np.ma.masked_array([[0.0, 0.0, 0.0], [1.0, 0.1, 0.0]]))
    d = zs.CatheterParams.default().to_dict()
    with pytest.raises(TypeError, match="^dx: masked arrays"):
        zs.CatheterParams.from_dict({**d, "dx": np.ma.masked_array(d["dx"])})
    # What the message suggests works.
    kept = np.ma.compress_rows(masked)
    assert model.allocate(kept).shape == (4, 4)


def test_model_pickles_as_its_parameters(params: zs.CatheterParams) -> None:
    for p in (params, zs.CatheterParams.symmetric(6, 1.5e-3)):
        model = zs.Model(p)
        copy = pickle.loads(pickle.dumps(model))
        assert isinstance(copy, zs.Model) and copy is not model
        assert copy.params == p
        np.testing.assert_array_equal(copy.G, model.G)
        np.testing.assert_array_equal(copy.allocate([3.0, -4.0]), model.allocate([3.0, -4.0]))


def _allocate_in_worker(model: zs.Model, q: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    return model.allocate(q)


def test_a_model_goes_to_another_process(model: zs.Model, rng: np.random.Generator) -> None:
    # What multiprocessing and Dask do: pickle the model and the rows into a fresh
    # interpreter (spawn, nothing inherited) and the result back.
    q = curvatures_in_envelope(model.params, 100, rng)
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        remote = pool.submit(_allocate_in_worker, model, q).result(timeout=120)
    np.testing.assert_array_equal(remote, model.allocate(q))


def test_catheter_params_hash_as_they_compare(params: zs.CatheterParams) -> None:
    same = zs.CatheterParams.from_dict(params.to_dict())
    assert same == params and hash(same) == hash(params)
    assert pickle.loads(pickle.dumps(params)).__hash__() == hash(params)
    # -0.0 == 0.0, so they hash equal too.
    r = 1.2e-3
    plus = params.replace(dx=[r, 0.0, -r, 0.0])
    minus = params.replace(dx=[r, -0.0, -r, -0.0])
    assert plus == minus and hash(plus) == hash(minus)
    # Usable as keys and in sets; different parameters are different keys.
    others = [
        params.replace(tmin=1.0),
        params.replace(kb=[2e-4, 3e-4]),
        zs.CatheterParams.symmetric(4, 1.0e-3),
    ]
    table = {p: i for i, p in enumerate([params, *others])}
    assert len(table) == 4 and table[same] == 0
    assert len({params, same, *others}) == 4
