"""zeroslack.errors: the parts of a run's error, on closed-form runs and on a real log."""

from __future__ import annotations

import pathlib
import subprocess
import sys

import numpy as np
import pytest

import zeroslack.errors as errors
from conftest import Experiment
from zeroslack.plot import RunSamples, run_samples


def closed_form_run(parts: dict[str, float], noise: float = 0.0) -> RunSamples:
    """Two 60 deg cycles whose error is exactly the model's, with ``parts`` as coefficients
    and optional white noise."""
    t = np.linspace(0.0, 16.0, 4001)
    x = 60.0 * np.sin(2.0 * np.pi * t / 8.0)
    s = np.sign(np.gradient(x, t))
    e = (
        parts["offset"]
        + parts["gain"] * x
        + parts["quad"] * x * x
        + s * (parts["dir"] + parts["dir_per_deg"] * np.abs(x))
    )
    e = e + noise * np.random.default_rng(7).standard_normal(x.size)
    return RunSamples(axis="ap", trial=1, compensated=True, time_s=t, input_deg=x, output_deg=x + e)


def test_each_part_of_a_closed_form_error_is_recovered() -> None:
    truth = {"offset": 0.4, "gain": 0.031, "quad": -3e-4, "dir": 1.2, "dir_per_deg": -0.025}
    p = errors.decompose(closed_form_run(truth))
    got = [p.offset_deg, p.gain, p.quadratic_per_deg, p.direction_deg, p.direction_per_deg]
    np.testing.assert_allclose(got, list(truth.values()), rtol=1e-9, atol=1e-12)
    assert p.residual_mae_deg < 1e-9 and p.samples == 4001
    assert p.mae_deg > 1.0


def test_noise_is_left_in_the_residual() -> None:
    truth = {"offset": 0.0, "gain": 0.0, "quad": 0.0, "dir": 0.0, "dir_per_deg": 0.0}
    p = errors.decompose(closed_form_run(truth, noise=0.5))
    # Mean |N(0, 0.5)| = 0.5 sqrt(2 / pi) = 0.399; the five parts take almost none of it.
    assert p.residual_mae_deg == pytest.approx(0.399, abs=0.02)
    assert abs(p.direction_deg) < 0.05 and abs(p.gain) < 1e-3


def test_a_run_that_does_not_reverse_is_refused() -> None:
    t = np.linspace(0.0, 1.0, 50)
    ramp = RunSamples("rl", 2, False, t, 10.0 * t, 9.0 * t)
    with pytest.raises(ValueError, match="rl trial 2: the input does not both rise and fall"):
        errors.decompose(ramp)
    with pytest.raises(ValueError, match="5 samples, at least 10"):
        errors.decompose(RunSamples("ap", 1, False, t[:5], t[:5], t[:5]))


def test_the_logs_runs_show_the_loop_and_the_shift_that_compensates_it(experiment: Experiment) -> None:
    rows = errors.decompose_log(experiment.log)
    assert [(r.axis, r.trial, r.compensator.split()[0]) for r in rows] == [
        ("ap", 1, "none"),
        ("ap", 1, "directional"),
    ]
    none, shifted = rows[0].parts, rows[1].parts
    # Uncompensated, the tip lags: below the input while it rises, above while it falls,
    # and the loop lowers the gain.
    assert none.direction_deg < -2.0 and none.gain < 0.0
    # The paper's shift leads the command by 10 deg in the direction of motion.
    assert shifted.direction_deg > none.direction_deg + 3.0
    assert [r.axis for r in errors.decompose_log(experiment.log, "none")] == ["ap"]


def test_the_command_line_prints_a_row_per_run_or_names_the_bad_file(
    experiment: Experiment, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert errors.main([str(experiment.log_path), "--compensator", "directional"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:3] == ["axis", "trial", "MAE"] and len(lines) == 2
    assert lines[1].startswith("ap ") and lines[1].endswith("ramp=0s")
    missing = tmp_path / "missing.mcap"
    assert errors.main([str(missing)]) == 2
    assert str(missing) in capsys.readouterr().err
    # The module runs as a program, warning-free.
    run = subprocess.run(
        [sys.executable, "-W", "error", "-m", "zeroslack.errors", str(experiment.log_path)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0 and run.stderr == "", run.stderr
    assert len(run.stdout.splitlines()) == 3


def test_run_samples_picks_a_run_by_its_compensator(experiment: Experiment) -> None:
    shifted = run_samples(experiment.log, "ap", 1, True, compensator="directional")
    rows = errors.decompose_log(experiment.log, "directional")
    assert errors.decompose(shifted) == rows[0].parts
    with pytest.raises(ValueError, match=r"no run ap trial 1 \(comp\) with compensator 'fitted'"):
        run_samples(experiment.log, "ap", 1, True, compensator="fitted")
