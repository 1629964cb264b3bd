"""zeroslack.plot: the paper's Fig. 2 from a log, with matplotlib's Agg backend."""

from __future__ import annotations

import math
import pathlib
import sys

import numpy as np
import pytest

import zeroslack as zs
from conftest import Experiment

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

from matplotlib.figure import Figure  # noqa: E402

TITLES = [
    "(a) without compensation",
    "(b) with hysteresis compensation",
    "(c) without compensation",
    "(d) with compensation",
]


def test_figure2_has_the_four_panels_of_the_paper(experiment: Experiment) -> None:
    fig = zs.plot.figure2(experiment.log)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 4
    assert [ax.get_title() for ax in fig.axes] == TITLES
    a, b, c, d = fig.axes
    for ax in (a, b):
        assert (ax.get_xlabel(), ax.get_ylabel()) == ("time [s]", "bending angle [deg]")
    for ax in (c, d):
        assert (ax.get_xlabel(), ax.get_ylabel()) == ("input angle [deg]", "output angle [deg]")
    # One angle range for all four panels.
    assert len({ax.get_ylim() for ax in fig.axes}) == 1
    assert c.get_xlim() == c.get_ylim()
    assert fig.get_suptitle() == "AP bending, trial 1"


def test_the_panels_plot_the_logs_samples(experiment: Experiment) -> None:
    log = experiment.log
    fig = zs.plot.figure2(log)
    a, b, c, d = fig.axes
    runs = log["/experiment/run"]
    tip = log["/tip/measured"]
    for time_ax, loop_ax, start in ((a, c, 0), (b, d, 2)):
        w0, w1 = runs["eval_start_s"][start], runs["eval_end_s"][start]
        inside = (tip["log_time_s"] >= w0) & (tip["log_time_s"] <= w1)
        measured = tip["ap_deg"][inside]
        # (a)/(b): input and output against time from the window's first sample.
        desired_line, output_line = time_ax.get_lines()
        t = np.asarray(output_line.get_xdata(), dtype=float)
        np.testing.assert_allclose(t, tip["log_time_s"][inside] - tip["log_time_s"][inside][0])
        np.testing.assert_array_equal(output_line.get_ydata(), measured)
        # (c)/(d): the loop is output against the same input.
        _, loop = loop_ax.get_lines()
        np.testing.assert_array_equal(loop.get_xdata(), desired_line.get_ydata())
        np.testing.assert_array_equal(loop.get_ydata(), measured)


def test_the_input_is_the_experiments_sinusoid(experiment: Experiment) -> None:
    # The desired angle at the tracker's samples, against the core's own sinusoid: the start
    # marker is the trajectory's t = 0, so the window starts `ease` later.
    o = experiment.options
    runs = experiment.log["/experiment/run"]
    sinusoid = zs.Sinusoid("ap", math.radians(60.0), o["period_s"], o["cycles"], ease=o["ease_s"])
    for start, compensated in ((0, False), (2, True)):
        samples = zs.plot.run_samples(experiment.log, "ap", 1, compensated)
        t0 = runs["eval_start_s"][start] - sinusoid.window[0]
        expected = np.degrees(sinusoid.sample(samples.time_s - t0)[:, 0])
        # Log rounding (1e-4 deg) and linear interpolation between 1 ms targets.
        np.testing.assert_allclose(samples.input_deg, expected, atol=2e-3)
        assert samples.time_s.size == samples.output_deg.size > 100


def test_a_path_is_read_and_the_figure_saved(experiment: Experiment, tmp_path: pathlib.Path) -> None:
    out = tmp_path / "fig2.png"
    fig = zs.plot.figure2(experiment.log_path, save=out, dpi=50)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert fig.get_suptitle() == f"AP bending, trial 1 ({experiment.log_path.name})"
    zs.plot.figure2(str(experiment.log_path), axis="AP", save=tmp_path / "fig2.pdf")
    assert (tmp_path / "fig2.pdf").read_bytes()[:5] == b"%PDF-"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"axis": "rl"}, r"the log has no run rl trial 1 \(no comp\); it has: ap trial 1 \(comp\), ap trial 1 \(no comp\)"),
        ({"trial": 2}, r"the log has no run ap trial 2 \(no comp\)"),
        ({"axis": "xy"}, "axis must be 'ap' or 'rl'"),
        ({"trial": 1.5}, "trial must be an integer"),
    ],
)
def test_a_run_pair_the_log_lacks_is_a_value_error(
    experiment: Experiment, kwargs: dict[str, object], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        zs.plot.figure2(experiment.log, **kwargs)  # type: ignore[arg-type]


def test_a_log_without_runs_is_refused(experiment: Experiment) -> None:
    stream_like = {k: v for k, v in experiment.log.items() if k != "/experiment/run"}
    with pytest.raises(ValueError, match="no /experiment/run messages: not a log of `zeroslack experiment`"):
        zs.plot.figure2(stream_like)


def test_without_matplotlib_the_error_says_what_to_install(
    experiment: Experiment, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A None entry in sys.modules makes the import fail as if matplotlib were not installed.
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(ImportError, match=r"needs matplotlib: pip install 'zeroslack\[plot\]'"):
        zs.plot.figure2(experiment.log)
