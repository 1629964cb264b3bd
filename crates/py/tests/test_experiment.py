"""run_experiment: the command line's options, its --json document, its errors."""

from __future__ import annotations

import _thread
import ast
import json
import math
import pathlib
import threading
from typing import Any

import pytest

import zeroslack as zs
from conftest import SHORT_EXPERIMENT, Experiment

ROW_KEYS = {"position_mae_mm", "position_std_mm", "angle_mae_deg", "angle_std_deg"}


def test_result_has_table_1_and_the_timing(experiment: Experiment) -> None:
    r = experiment.result
    assert {
        "no_comp",
        "comp",
        "reduction_pct",
        "hysteresis_width_deg",
        "simulated_s",
        "wall_s",
    } <= set(r)
    for condition in ("no_comp", "comp"):
        row = r[condition]
        assert set(row) == ROW_KEYS
        assert all(isinstance(v, float) and v >= 0.0 for v in row.values()), row
    assert set(r["reduction_pct"]) == {"position", "angle"}
    # The reductions are those of the two rows' MAEs.
    for key, mae in (("position", "position_mae_mm"), ("angle", "angle_mae_deg")):
        expected = 100.0 * (r["no_comp"][mae] - r["comp"][mae]) / r["no_comp"][mae]
        assert r["reduction_pct"][key] == pytest.approx(expected, rel=1e-12)
    # Two 4 s cycles per run; the sweeps are full, so the loop width is measurable.
    assert isinstance(r["hysteresis_width_deg"], float) and r["hysteresis_width_deg"] > 0.0
    # Each run is 1 + 2 * 4 + 1 s of trajectory plus the wait for the board to hold.
    assert 2 * 10.0 <= r["simulated_s"] < 2 * 10.0 + 10.0
    assert isinstance(r["wall_s"], float) and r["wall_s"] > 0.0


def test_one_line_per_run_in_order(experiment: Experiment) -> None:
    runs = experiment.result["runs"]
    assert [(x["axis"], x["trial"], x["compensated"]) for x in runs] == [
        ("ap", 1, False),
        ("ap", 1, True),
    ]
    assert runs[0]["angle_mae_deg"] == experiment.result["no_comp"]["angle_mae_deg"]
    assert all(isinstance(x["samples"], int) and x["samples"] > 0 for x in runs)


def test_result_is_the_json_document_and_names_the_log(experiment: Experiment) -> None:
    assert json.loads(experiment.json_path.read_text()) == experiment.result
    assert experiment.result["log"] == str(experiment.log_path)
    assert experiment.result["log_bytes"] == experiment.log_path.stat().st_size
    assert experiment.result["board"] == "in-process simulator"


def test_compensation_reduces_the_angle_error(experiment: Experiment) -> None:
    # The paper's claim, on the simulated catheter with its ~20 degree backlash.
    r = experiment.result
    assert r["comp"]["angle_mae_deg"] < r["no_comp"]["angle_mae_deg"]
    assert r["reduction_pct"]["angle"] > 10.0


def _stub_options() -> list[str]:
    """The keyword-only parameters of run_experiment in the installed stub."""
    stub = pathlib.Path(zs.__file__).parent / "_native.pyi"
    for node in ast.parse(stub.read_text()).body:
        if isinstance(node, ast.FunctionDef) and node.name == "run_experiment":
            return [a.arg for a in node.args.kwonlyargs]
    raise AssertionError("run_experiment is not in the stub")


def test_unknown_option_is_a_type_error_listing_the_options() -> None:
    with pytest.raises(TypeError, match="unexpected keyword argument 'amplitude'") as e:
        zs.run_experiment(amplitude=45)  # type: ignore[call-arg]
    # The options the command line has, in its order, are the stub's.
    listed = str(e.value).split("(options: ", 1)[1].rstrip(")").split(", ")
    assert listed == _stub_options()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"period_s": -1}, "invalid value '-1' for '--period-s <S>': must be greater than 0, got -1"),
        ({"amplitude_deg": "x"}, "invalid value 'x' for '--amplitude-deg <DEG>': not a number: 'x'"),
        ({"cycles": math.inf}, "invalid value 'inf' for '--cycles <N>': must be finite, got 'inf'"),
        ({"trials": 0}, "invalid value '0' for '--trials <N>': 0 is not in 1..=1000"),
        ({"axes": ["ap", "xy"]}, "invalid value 'xy' for '--axes <AXES>': 'xy' is not an axis (ap or rl)"),
        ({"compensator": "linear"}, "invalid value 'linear' for '--compensator <COMPENSATOR>'"),
        ({"comp_width_deg": -2.0}, "invalid value '-2.0' for '--comp-width-deg <DEG>': must be 0 or more"),
        ({"connect": "localhost"}, "'localhost' is not HOST:PORT"),
        (
            {"connect": "127.0.0.1:7878", "serial": "/dev/null"},
            "the argument '--connect <HOST:PORT>' cannot be used with '--serial <PATH>'",
        ),
        ({"amplitude_deg": 170}, "--amplitude-deg 170: past the catheter's bending envelope"),
        ({"calibration": "/no/such/cal.toml"}, "/no/such/cal.toml: cannot read"),
    ],
)
def test_bad_values_raise_the_command_lines_message(
    options: dict[str, Any], message: str, tmp_path: pathlib.Path
) -> None:
    out = tmp_path / "never.mcap"
    with pytest.raises(ValueError) as e:
        zs.run_experiment(**options, out=out, no_progress=True)
    assert str(e.value).startswith(message) or message in str(e.value), str(e.value)
    assert "\n" not in str(e.value)
    # Refused before anything ran: no log.
    assert list(tmp_path.iterdir()) == []


def test_an_output_directory_that_does_not_exist_is_refused(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "missing" / "log.mcap"
    with pytest.raises(ValueError, match=f"--out {out}: directory .* does not exist"):
        zs.run_experiment(**SHORT_EXPERIMENT, out=out)


def test_an_unreachable_board_is_refused_by_address(tmp_path: pathlib.Path) -> None:
    # Port 1 on loopback: nothing listens there.
    with pytest.raises(ValueError, match="--connect 127.0.0.1:1: cannot reach the board"):
        zs.run_experiment(**SHORT_EXPERIMENT, connect="127.0.0.1:1", out=tmp_path / "x.mcap")


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"no_progress": 1}, "no_progress: a flag, expected True or False, got int"),
        ({"amplitude_deg": True}, "amplitude_deg: takes a value, not a bool"),
        ({"trials": [1, 2]}, "trials: takes one value, not a list"),
        ({"period_s": object()}, "period_s: expected a str, a number or a path, got object"),
    ],
)
def test_values_of_the_wrong_kind_are_type_errors(options: dict[str, Any], message: str) -> None:
    with pytest.raises(TypeError, match="^" + message.replace("(", r"\(")):
        zs.run_experiment(**options)


def test_paths_none_and_sequences_are_accepted(tmp_path: pathlib.Path) -> None:
    # A pathlib out, None for an option left out, a tuple of axes.
    r = zs.run_experiment(
        **{**SHORT_EXPERIMENT, "axes": ("ap",), "cycles": 1, "period_s": 2},
        compensator=None,
        json=None,
        out=tmp_path / "tuple.mcap",
    )
    assert [x["axis"] for x in r["runs"]] == ["ap", "ap"]
    assert (tmp_path / "tuple.mcap").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tuple.mcap"]


def test_the_experiment_releases_the_gil(tmp_path: pathlib.Path) -> None:
    # A Python thread counts while the main thread is inside run_experiment. Holding the GIL
    # for the whole run would stop the counter for its duration.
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
        zs.run_experiment(**SHORT_EXPERIMENT, out=tmp_path / "gil.mcap")
        during = ticks[0] - before
    finally:
        done.set()
        worker.join()
    assert during > 1000, f"the counter advanced only {during} times during the experiment"


def test_ctrl_c_stops_the_experiment_and_finishes_the_log(tmp_path: pathlib.Path) -> None:
    # The paper's full experiment (12 runs of 20 s) interrupted early, as Ctrl-C would.
    out = tmp_path / "interrupted.mcap"
    timer = threading.Timer(0.3, _thread.interrupt_main)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            zs.run_experiment(out=out, no_progress=True)
    finally:
        timer.cancel()
    # The log was finished (not left as .partial) and holds fewer runs than planned.
    log = zs.read_mcap(out)
    phases = list(log["/experiment/run"]["phase"]) if "/experiment/run" in log else []
    assert phases.count("start") < 12
    assert not (tmp_path / "interrupted.mcap.partial").exists()
