"""Model: the matrices of eqs (1)-(2), forward kinematics, allocation, inverse and motor maps,
shapes, batches and errors."""

from __future__ import annotations

import threading

import numpy as np
import numpy.typing as npt
import pytest
from conftest import TENDON_COUNTS, curvatures_in_envelope

import zeroslack as zs

R = 1.2e-3


def models() -> list[zs.Model]:
    return [zs.Model(zs.CatheterParams.symmetric(n, 1.5e-3)) for n in TENDON_COUNTS] + [
        zs.Model(zs.CatheterParams.default()),
        # An asymmetric layout, different stiffnesses and a zero lower bound.
        zs.Model(
            zs.CatheterParams(
                0.05,
                [1.5e-4, 2.5e-4],
                [1.0e-3, -0.4e-3, -0.9e-3, 0.2e-3, 0.8e-3],
                [0.1e-3, 1.1e-3, -0.3e-3, -1.2e-3, -0.6e-3],
                [1.0, 1.1, 0.9, 1.0, 1.05],
                [5e3, 6e3, 7e3, 6.5e3, 5.5e3],
                0.0,
                25.0,
            )
        ),
    ]


def test_matrices_match_the_hand_derivation(model: zs.Model) -> None:
    for m in (model.K, model.D, model.G):
        assert m.dtype == np.float64
    assert model.K.shape == (2, 2) and model.D.shape == (2, 4) and model.G.shape == (4, 4)
    np.testing.assert_array_equal(model.K, np.diag([2e-4, 2e-4]))
    # Tendons at +x, +y, -x, -y; column i of D is [-dy_i, dx_i].
    np.testing.assert_allclose(model.D, [[0, -R, 0, R], [R, 0, -R, 0]], atol=1e-18)
    # Opposite tendons couple by -r^2 l0 / Kb, neighbours not at all.
    a = R * R * 0.06 / 2e-4
    c = 1.0 / 6.3e3
    g = model.G
    assert g[0, 0] == pytest.approx(a + c, rel=1e-14)
    assert g[0, 2] == pytest.approx(-a, rel=1e-14)
    assert abs(g[0, 1]) < 1e-18
    assert g[1, 3] == pytest.approx(-a, rel=1e-14)


@pytest.mark.parametrize("model", models(), ids=lambda m: f"N{m.n_tendons}")
def test_matrices_follow_eqs_1_and_2(model: zs.Model) -> None:
    p = model.params
    n = p.n_tendons
    assert model.D.shape == (2, n) and model.G.shape == (n, n)
    np.testing.assert_array_equal(model.K, np.diag(p.kb))
    np.testing.assert_array_equal(model.D, np.vstack([-np.array(p.dy), np.array(p.dx)]))
    expect = model.D.T @ np.linalg.inv(model.K) @ model.D * p.l0 + np.diag(
        np.array(p.lt) / np.array(p.kt)
    )
    np.testing.assert_allclose(model.G, expect, rtol=1e-13, atol=1e-14 * np.abs(expect).max())
    np.testing.assert_allclose(model.G, model.G.T, rtol=1e-15, atol=1e-15 * np.abs(model.G).max())
    # The properties are copies: changing one does not change the model.
    model.G[0, 0] = 1.0
    assert model.G[0, 0] != 1.0


def test_symmetric_closed_form(params: zs.CatheterParams, model: zs.Model) -> None:
    # Bending about y: tendon 0 (+x) pulls, every other tendon sits at tmin.
    tmin = params.tmin
    for ky in (1.0, 10.0, 40.0):
        tau = model.allocate([0.0, ky])
        assert tau.shape == (4,)
        assert tau[0] == pytest.approx(tmin + 2e-4 * ky / R, rel=1e-12)
        np.testing.assert_allclose(tau[1:], tmin, rtol=1e-12)
    np.testing.assert_array_equal(model.allocate([0.0, 0.0]), [tmin] * 4)


@pytest.mark.parametrize("model", models(), ids=lambda m: f"N{m.n_tendons}")
def test_allocation_holds_the_moment_within_bounds(
    model: zs.Model, rng: np.random.Generator
) -> None:
    p = model.params
    q = curvatures_in_envelope(p, 500, rng)
    tau = model.allocate(q)
    assert tau.shape == (500, p.n_tendons) and tau.dtype == np.float64
    moment = q @ model.K.T
    np.testing.assert_allclose(tau @ model.D.T, moment, rtol=1e-12, atol=1e-12 * np.abs(moment).max())
    assert np.all(tau >= p.tmin - 1e-9) and np.all(tau <= p.tmax + 1e-9)
    # A batch gives exactly what one row at a time gives.
    for i in (0, 7, 499):
        np.testing.assert_array_equal(model.allocate(q[i]), tau[i])


@pytest.mark.parametrize("model", models(), ids=lambda m: f"N{m.n_tendons}")
def test_forward_of_inverse_is_the_identity(model: zs.Model, rng: np.random.Generator) -> None:
    q = curvatures_in_envelope(model.params, 2000, rng)
    y = model.inverse(q)
    assert y.shape == (2000, model.n_tendons)
    back = model.forward(y)
    assert back.shape == (2000, 2)
    scale = np.maximum(np.abs(q), 1.0)
    assert np.max(np.abs(back - q) / scale) <= 1e-12
    np.testing.assert_allclose(model.forward(y[5]), back[5], rtol=0, atol=0)


@pytest.mark.parametrize("model", models(), ids=lambda m: f"N{m.n_tendons}")
def test_inverse_and_motor_positions_follow_the_allocation(
    model: zs.Model, rng: np.random.Generator
) -> None:
    q = curvatures_in_envelope(model.params, 300, rng)
    tau = model.allocate(q)
    y = model.inverse(q)
    np.testing.assert_allclose(y, tau @ model.G.T, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(
        model.motor_positions(q), model.params.spool_ratio * y, rtol=1e-15, atol=0
    )
    assert model.motor_positions(q[3]).shape == (model.n_tendons,)


@pytest.mark.parametrize("model", models(), ids=lambda m: f"N{m.n_tendons}")
def test_forward_is_eq_3(model: zs.Model, rng: np.random.Generator) -> None:
    y = rng.normal(0.0, 1e-3, (50, model.n_tendons))
    expect = y @ (np.linalg.inv(model.K) @ model.D @ np.linalg.inv(model.G)).T
    np.testing.assert_allclose(model.forward(y), expect, rtol=1e-9, atol=1e-9)


def test_inputs_of_any_layout_and_type(model: zs.Model) -> None:
    q = np.array([[0.0, 10.0], [5.0, -3.0], [1.0, 2.0], [-7.0, 0.5]])
    expect = model.allocate(q)
    np.testing.assert_array_equal(model.allocate(q.tolist()), expect)
    np.testing.assert_array_equal(model.allocate(np.asfortranarray(q)), expect)
    np.testing.assert_array_equal(model.allocate(q[::2]), expect[::2])
    np.testing.assert_array_equal(model.allocate(q.T.copy().T), expect)
    np.testing.assert_array_equal(model.allocate(q.astype(np.float32)), model.allocate(q.astype(np.float32).astype(np.float64)))
    np.testing.assert_array_equal(model.allocate(np.array([[0, 10]])), expect[:1])
    np.testing.assert_array_equal(model.allocate((0.0, 10.0)), expect[0])
    big_endian = q.astype(">f8")
    np.testing.assert_array_equal(model.allocate(big_endian), expect)


def test_empty_batches_keep_their_shape(model: zs.Model) -> None:
    assert model.allocate(np.zeros((0, 2))).shape == (0, 4)
    assert model.inverse(np.zeros((0, 2))).shape == (0, 4)
    assert model.motor_positions(np.zeros((0, 2))).shape == (0, 4)
    assert model.forward(np.zeros((0, 4))).shape == (0, 2)


@pytest.mark.parametrize("method", ["allocate", "inverse", "motor_positions"])
def test_infeasible_rows_are_named(
    params: zs.CatheterParams, model: zs.Model, method: str
) -> None:
    # tmax - tmin over one moment arm is the largest curvature one tendon can hold.
    k_max = (params.tmax - params.tmin) * R / 2e-4
    q = np.zeros((40, 2))
    q[:, 1] = np.linspace(0.0, 0.99 * k_max, 40)
    getattr(model, method)(q)
    q[17, 1] = 1.01 * k_max
    q[30, 0] = 10 * k_max
    over = int(1.01 * k_max)
    with pytest.raises(zs.InfeasibleError, match=rf"^row 17: q = \[0\.0, {over}\.") as err:
        getattr(model, method)(q)
    assert isinstance(err.value, ValueError)
    assert "infeasible" in str(err.value)
    with pytest.raises(zs.InfeasibleError, match=rf"^q = \[0\.0, {over}\.\d+\]: requested curvature"):
        getattr(model, method)(q[17])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_inputs_are_errors_naming_the_row(model: zs.Model, bad: float) -> None:
    q = np.zeros((10, 2))
    q[3, 1] = bad
    for method in (model.allocate, model.inverse, model.motor_positions):
        with pytest.raises(ValueError, match="^row 3: q = .*NaN or infinite") as err:
            method(q)
        assert not isinstance(err.value, zs.InfeasibleError)
    y = np.zeros((5, 4))
    y[4, 2] = bad
    with pytest.raises(ValueError, match="^row 4: y = .*NaN or infinity"):
        model.forward(y)
    with pytest.raises(ValueError, match="^y = .*NaN or infinity"):
        model.forward(y[4])


def test_overflowing_results_are_errors_not_infinities(model: zs.Model) -> None:
    with pytest.raises(ValueError, match=r"^row 1: y = .*the result is NaN or infinite"):
        model.forward([[0.0] * 4, [1e308, 0.0, -1e308, 0.0]])


@pytest.mark.parametrize(
    ("method", "shape", "expected"),
    [
        ("allocate", (3,), r"q: expected shape \(2,\), \(M, 2\) or \(\.\.\., 2\), got \(3,\)"),
        ("allocate", (5, 3), r"q: expected shape .* got \(5, 3\)"),
        ("inverse", (2, 2, 3), r"q: expected shape .* got \(2, 2, 3\)"),
        ("motor_positions", (), r"q: expected shape .* got \(\)"),
        ("forward", (2,), r"y: expected shape \(4,\), \(M, 4\) or \(\.\.\., 4\), got \(2,\)"),
        ("forward", (7, 2), r"y: expected shape .* got \(7, 2\)"),
    ],
)
def test_wrong_shapes_name_the_expected_shape(
    model: zs.Model, method: str, shape: tuple[int, ...], expected: str
) -> None:
    with pytest.raises(ValueError, match=expected):
        getattr(model, method)(np.zeros(shape))


def test_non_numeric_input_is_refused(model: zs.Model) -> None:
    with pytest.raises(ValueError):
        model.allocate(["a", "b"])
    with pytest.raises(TypeError):
        zs.Model("default")  # type: ignore[arg-type]


def test_model_properties(model: zs.Model, params: zs.CatheterParams) -> None:
    assert model.params == params
    assert model.n_tendons == 4
    assert repr(model) == "Model(n_tendons=4)"


def test_a_batch_releases_the_gil(model: zs.Model, rng: np.random.Generator) -> None:
    # A Python thread counts while the main thread is inside one large allocate call. Holding
    # the GIL for the whole call would stop the counter for its duration.
    q: npt.NDArray[np.float64] = curvatures_in_envelope(model.params, 1_000_000, rng)
    ticks = [0]
    inside = threading.Event()
    done = threading.Event()

    def count() -> None:
        inside.wait()
        while not done.is_set():
            ticks[0] += 1

    worker = threading.Thread(target=count)
    worker.start()
    try:
        before = ticks[0]
        inside.set()
        model.allocate(q)
        model.allocate(q)
        during = ticks[0] - before
    finally:
        done.set()
        worker.join()
    assert during > 1000, f"the counter advanced only {during} times during the batch"


def test_agrees_with_clarabel(rng: np.random.Generator) -> None:
    clarabel = pytest.importorskip("clarabel")
    from scipy import sparse  # clarabel depends on scipy

    for model in (zs.Model(zs.CatheterParams.default()), models()[-1], models()[3]):
        p = model.params
        n = p.n_tendons
        q = curvatures_in_envelope(p, 60, rng)
        ours = model.allocate(q)
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
        P = sparse.csc_matrix(np.eye(n))
        A = sparse.csc_matrix(np.vstack([model.D, np.eye(n), -np.eye(n)]))
        cones = [clarabel.ZeroConeT(2), clarabel.NonnegativeConeT(2 * n)]
        for qi, tau in zip(q, ours):
            b = np.concatenate([model.K @ qi, np.full(n, p.tmax), np.full(n, -p.tmin)])
            solution = clarabel.DefaultSolver(P, np.zeros(n), A, b, cones, settings).solve()
            assert str(solution.status) == "Solved"
            reference = np.array(solution.x)
            # An interior-point solution sits about 1e-6 N inside active bounds.
            np.testing.assert_allclose(tau, reference, atol=2e-5)
            # Ours is exactly feasible, so it can be no worse than the reference's energy.
            assert 0.5 * tau @ tau <= 0.5 * reference @ reference + 1e-8


def test_threads_do_not_change_results_or_errors(
    model: zs.Model, rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    # 100_000 rows are split across threads (blocks of at least 16_384 rows each).
    q = curvatures_in_envelope(model.params, 100_000, rng)
    monkeypatch.setenv("ZEROSLACK_NUM_THREADS", "1")
    one = model.allocate(q)
    for threads in ("2", "5"):
        monkeypatch.setenv("ZEROSLACK_NUM_THREADS", threads)
        np.testing.assert_array_equal(model.allocate(q), one)
        angle, position = zs.tip_pose(q, 0.06)
        assert angle.shape == (100_000,) and position.shape == (100_000, 3)
        # The lowest failing row is reported, whichever block it is in.
        bad = q.copy()
        bad[[95_000, 60_123, 70_000], 0] = np.nan
        with pytest.raises(ValueError, match="^row 60123: "):
            model.allocate(bad)
    monkeypatch.setenv("ZEROSLACK_NUM_THREADS", "not a number")
    np.testing.assert_array_equal(model.allocate(q), one)
