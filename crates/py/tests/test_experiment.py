"""run_experiment: the command line's options as typed keyword arguments, its --json document
as a typed dict, errors that name the argument."""

from __future__ import annotations

import ast
import inspect
import json
import math
import pathlib
import signal
import threading
import typing
from collections.abc import Mapping
from typing import Any

import pytest

import zeroslack as zs
import zeroslack._native as native
from conftest import SHORT_EXPERIMENT, Experiment

ROW_KEYS = {"position_mae_mm", "position_std_mm", "angle_mae_deg", "angle_std_deg"}


def test_result_has_table_1_and_the_timing(experiment: Experiment) -> None:
    r: Mapping[str, Any] = experiment.result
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


def _python_default(cli_default: str | list[str] | None, name: str) -> object:
    """The Python value a command-line default stands for."""
    if cli_default is None:
        return None
    if isinstance(cli_default, list):
        return tuple(cli_default)
    if cli_default in ("true", "false"):
        return cli_default == "true"
    if name in ("trials", "telemetry_every", "point_every", "lead_ticks"):
        return int(cli_default)
    if name == "axes":
        return tuple(cli_default.split(","))
    try:
        return float(cli_default)
    except ValueError:
        return cli_default


def test_keyword_arguments_and_defaults_are_the_command_lines() -> None:
    # The options and defaults as the command line's parser defines them (Rust), against
    # the signature Python shows (help(), inspect, IDEs) and the stub.
    cli = native._experiment_defaults()
    signature = inspect.signature(zs.run_experiment)
    parameters = signature.parameters
    # And `board`, a SimulatedBoard to run on, which the command line has no use for.
    assert list(parameters) == [*cli, "board"] == _stub_options()
    for name, parameter in parameters.items():
        assert parameter.kind is inspect.Parameter.KEYWORD_ONLY, name
        if name == "board":
            assert parameter.default is None
            continue
        if name == "out":
            # Told where to write, never a folder of its own choosing.
            assert parameter.default is inspect.Parameter.empty
            continue
        expected = _python_default(cli[name], name)
        assert parameter.default == expected, (name, parameter.default, cli[name])
        assert type(parameter.default) is type(expected), name


def test_unknown_and_missing_keyword_arguments_are_type_errors(tmp_path: pathlib.Path) -> None:
    with pytest.raises(TypeError, match="unexpected keyword argument 'amplitude'"):
        zs.run_experiment(amplitude=45, out=tmp_path / "x.mcap")  # type: ignore[call-arg]
    with pytest.raises(TypeError, match="missing 1 required keyword argument: 'out'"):
        zs.run_experiment(trials=1)  # type: ignore[call-arg]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"period_s": -1}, "period_s = -1: must be greater than 0"),
        ({"amplitude_deg": 0.0}, "amplitude_deg = 0: must be greater than 0"),
        ({"cycles": math.inf}, "cycles = inf: must be finite"),
        ({"ease_s": -0.5}, "ease_s = -0.5: must be 0 or more"),
        ({"trials": 0}, "trials = 0: must be from 1 to 1000"),
        ({"trials": -3}, "trials = -3: must be from 1 to 1000"),
        ({"trials": 10**30}, f"trials = {10**30}: must be from 1 to 1000"),
        ({"axes": ["ap", "xy"]}, "axes = ['ap', 'xy']: 'xy' is not an axis ('ap' or 'rl')"),
        ({"axes": ""}, "axes = []: name at least one axis"),
        ({"compensator": "linear"}, "compensator = 'linear': not one of 'directional', 'none'"),
        ({"comp_width_deg": -2.0}, "comp_width_deg = -2: must be 0 or more"),
        ({"connect": "localhost"}, "connect = localhost: 'localhost' is not HOST:PORT"),
        (
            {"connect": "127.0.0.1:7878", "serial": "/dev/null"},
            "serial = /dev/null: cannot be used with connect",
        ),
        ({"plant": "p.toml", "serial": "/dev/null"}, "plant = p.toml: only for the in-process"),
        ({"amplitude_deg": 170}, "amplitude_deg = 170: past the catheter's bending envelope"),
        ({"calibration": "/no/such/cal.toml"}, "calibration: /no/such/cal.toml: cannot read"),
    ],
)
def test_bad_values_are_value_errors_naming_the_argument(
    options: dict[str, Any], message: str, tmp_path: pathlib.Path
) -> None:
    out = tmp_path / "never.mcap"
    with pytest.raises(ValueError) as e:
        zs.run_experiment(**options, out=out, no_progress=True)
    text = str(e.value)
    assert text.startswith(message), text
    # Python's words, not the command line's.
    assert "--" not in text and "<" not in text, text
    assert "\n" not in text
    # Refused before anything ran: no log.
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("options", "message"),
    [
        # pyo3's conversions name the argument on their second line.
        ({"amplitude_deg": "x"}, "must be real number, not str\nwhile processing 'amplitude_deg'"),
        ({"trials": 1.5}, "trials: expected an int, got float"),
        ({"trials": True}, "trials: expected an int, got bool"),
        ({"axes": 3}, "axes: expected a str or a list or tuple of str, got int"),
        ({"axes": ["ap", 1]}, "axes: expected axis names"),
        ({"no_progress": 1}, "while processing 'no_progress'"),
        ({"out": 3}, "while processing 'out'"),
        ({"compensator": 1}, "while processing 'compensator'"),
    ],
)
def test_values_of_the_wrong_type_are_type_errors_naming_the_argument(
    options: dict[str, Any], message: str, tmp_path: pathlib.Path
) -> None:
    with pytest.raises(TypeError, match=message.replace("(", r"\(")):
        zs.run_experiment(**{"out": tmp_path / "never.mcap", **options})
    assert list(tmp_path.iterdir()) == []


def test_an_output_directory_that_does_not_exist_is_refused(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "missing" / "log.mcap"
    with pytest.raises(ValueError, match=f"^out = {out}: directory .* does not exist"):
        zs.run_experiment(**SHORT_EXPERIMENT, out=out)
    assert list(tmp_path.iterdir()) == []


def test_an_unreachable_board_is_refused_by_argument(tmp_path: pathlib.Path) -> None:
    # Port 1 on loopback: nothing listens there.
    with pytest.raises(ValueError, match="^connect = 127.0.0.1:1: cannot reach the board"):
        zs.run_experiment(**SHORT_EXPERIMENT, connect="127.0.0.1:1", out=tmp_path / "x.mcap")


def test_the_log_goes_where_it_is_told_and_nowhere_else(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # From an empty working directory: a pathlib out elsewhere, None for options left at
    # their defaults, a tuple of axes. Nothing appears in the working directory (no runs/).
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    logs = tmp_path / "logs"
    logs.mkdir()
    monkeypatch.chdir(cwd)
    r = zs.run_experiment(
        **{**SHORT_EXPERIMENT, "axes": ("ap",), "cycles": 1, "period_s": 2},
        compensator=None,
        json=None,
        out=logs / "tuple.mcap",
    )
    assert [x["axis"] for x in r["runs"]] == ["ap", "ap"]
    assert sorted(p.name for p in logs.iterdir()) == ["tuple.mcap"]
    assert list(cwd.iterdir()) == []
    # A relative out is relative to the working directory.
    zs.run_experiment(**{**SHORT_EXPERIMENT, "cycles": 1, "period_s": 2}, out="rel.mcap")
    assert sorted(p.name for p in cwd.iterdir()) == ["rel.mcap"]


def test_the_result_is_the_typed_dict(experiment: Experiment) -> None:
    r = experiment.result
    hints = typing.get_type_hints(zs.ExperimentResult)
    assert set(r) == zs.ExperimentResult.__required_keys__
    assert set(hints) - set(r) == zs.ExperimentResult.__optional_keys__
    assert zs.ExperimentResult.__optional_keys__ == {"fitted", "fitted_reduction_pct"}
    row_keys = set(typing.get_type_hints(zs.ErrorRow))
    assert set(r["no_comp"]) == set(r["comp"]) == row_keys
    assert set(r["reduction_pct"]) == set(typing.get_type_hints(zs.Reduction))
    run_hints = typing.get_type_hints(zs.RunResult)
    assert row_keys < set(run_hints)
    for run in r["runs"]:
        assert set(run) == set(run_hints)
        assert isinstance(run["trial"], int) and isinstance(run["samples"], int)
        assert isinstance(run["compensated"], bool) and run["axis"] in ("ap", "rl")
    for key in ("simulated_s", "log_bytes_per_tick"):
        assert isinstance(r[key], float), key
    assert isinstance(r["log_bytes"], int) and isinstance(r["log"], str)
    assert isinstance(r["board"], str)
    link = r["board_link"]
    assert set(link) == set(typing.get_type_hints(zs.BoardLink))
    assert link["frames"] > 0 and all(isinstance(v, int) for v in link.values())
    assert link["crc_errors"] == link["framing_errors"] == link["lost"] == 0, link
    assert r["board_late_ticks"] == 0, "an in-process board has no clock to fall behind"


#: A calibration with the defaults' values and one fitted play model per axis (unit static
#: gain), in the file format ``zeroslack calibrate`` writes.
FITTED_CALIBRATION = """version = 2
l0_m = 0.060
kb_nm2 = [2.0e-4, 2.0e-4]
dx_m = [1.2e-3, 0.0, -1.2e-3, 0.0]
dy_m = [0.0, 1.2e-3, 0.0, -1.2e-3]
lt_m = [1.0, 1.0, 1.0, 1.0]
kt_n = [6300.0, 6300.0, 6300.0, 6300.0]
tmin_n = 2.5
tmax_n = 30.0
spool_ratio = 3.0
stroke_m = 0.080
motor_force_max_n = 10.0
max_bending_angle_deg = 160.0
"""
FITTED_AXIS = """backlash_rising_deg = 4.0
backlash_falling_deg = 4.0
pi_offset_deg = 0.0
pi_linear = 0.2
pi_thresholds_deg = [2.0, 4.0]
pi_weights = [0.4, 0.4]
pi_rate_lag_s = 0.0
"""


def test_a_fitted_calibration_adds_the_fitted_row(tmp_path: pathlib.Path) -> None:
    cal = tmp_path / "cal.toml"
    cal.write_text(FITTED_CALIBRATION + "[ap]\n" + FITTED_AXIS + "[rl]\n" + FITTED_AXIS)
    r = zs.run_experiment(
        **{**SHORT_EXPERIMENT, "cycles": 1}, calibration=cal, out=tmp_path / "fitted.mcap"
    )
    hints = typing.get_type_hints(zs.ExperimentResult)
    assert set(r) == set(hints)
    assert set(r["fitted"]) == set(r["no_comp"]) == ROW_KEYS
    assert set(r["fitted_reduction_pct"]) == set(typing.get_type_hints(zs.Reduction))
    m: Mapping[str, Any] = r
    for key, red in (("angle_mae_deg", "angle"), ("position_mae_mm", "position")):
        none, fitted = m["no_comp"][key], m["fitted"][key]
        assert m["fitted_reduction_pct"][red] == pytest.approx(100.0 * (none - fitted) / none)
    # A third condition: without, directional and fitted runs of the one AP trial.
    assert len(r["runs"]) == 3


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


@pytest.mark.skipif(not hasattr(signal, "setitimer"), reason="no interval timer (SIGALRM) here")
def test_ctrl_c_stops_the_experiment_and_finishes_the_log(tmp_path: pathlib.Path) -> None:
    # The paper's full experiment (12 runs of 20 s) interrupted early, as Ctrl-C would: a real
    # signal, whose handler runs on the main thread each time the experiment's wait loop lets
    # Python handle signals, and raises KeyboardInterrupt once the log is being written (so
    # that it lands mid-run however loaded the machine is). No second thread races the run.
    out = tmp_path / "interrupted.mcap"
    partial = tmp_path / "interrupted.mcap.partial"

    def interrupt_once_running(signum: int, frame: object) -> None:
        if partial.exists():
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            raise KeyboardInterrupt

    previous = signal.signal(signal.SIGALRM, interrupt_once_running)
    signal.setitimer(signal.ITIMER_REAL, 0.01, 0.01)
    try:
        with pytest.raises(KeyboardInterrupt):
            zs.run_experiment(out=out, no_progress=True)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
    # The log was finished (not left as .partial) and holds fewer runs than planned.
    log = zs.read_mcap(out)
    phases = list(log["/experiment/run"]["phase"]) if "/experiment/run" in log else []
    assert phases.count("start") < 12
    assert not (tmp_path / "interrupted.mcap.partial").exists()
