"""The package as installed: names, version, stub and py.typed shipped, stubtest."""

from __future__ import annotations

import importlib.metadata
import os
import pathlib
import subprocess
import sys
import types

import pytest

import zeroslack as zs
import zeroslack._native as native

HERE = pathlib.Path(__file__).resolve().parent


def test_public_names() -> None:
    # Everything of the native module but the helpers of zeroslack.sweep, plus the pure-Python
    # plotting module and sweep.
    helpers = {"sweep_local", "sweep_run", "sweep_runs"}
    assert helpers <= set(native.__all__)
    assert set(zs.__all__) == (set(native.__all__) - helpers) | {"plot", "sweep", "SweepResult"}
    for name in set(native.__all__) - helpers:
        assert getattr(zs, name) is getattr(native, name)
    assert isinstance(zs.plot, types.ModuleType) and zs.plot.__name__ == "zeroslack.plot"
    assert callable(zs.plot.figure2)
    assert set(zs.plot.__all__) == {"RunSamples", "figure2", "run_samples"}
    assert (zs.MIN_TENDONS, zs.MAX_TENDONS) == (3, 8)
    assert callable(zs.read_mcap) and callable(zs.run_experiment)


def test_importing_the_package_does_not_import_matplotlib() -> None:
    # matplotlib is optional: `import zeroslack` (plot included) must not need it.
    code = "import sys, zeroslack, zeroslack.plot; print('matplotlib' in sys.modules)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "False"


def test_version_matches_the_distribution() -> None:
    assert zs.__version__ == importlib.metadata.version("zeroslack")


def test_wheel_ships_the_stub_and_py_typed() -> None:
    package = pathlib.Path(zs.__file__).parent
    assert (package / "py.typed").is_file()
    assert (package / "_native.pyi").is_file()
    assert "site-packages" in str(package), f"tests must run against the installed wheel, not {package}"


def test_infeasible_error_is_a_value_error() -> None:
    assert issubclass(zs.InfeasibleError, ValueError)
    assert zs.InfeasibleError.__module__ == "zeroslack"
    assert zs.Model.__module__ == "zeroslack"


def test_stubtest_accepts_the_stub(tmp_path: pathlib.Path) -> None:
    pytest.importorskip("mypy")
    # Run from an empty directory so mypy sees the installed package only.
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "mypy.stubtest",
            "zeroslack",
            "--allowlist",
            str(HERE / "stubtest-allowlist.txt"),
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        # scripts/test-python.sh shares its stubtest cache (MYPY_CACHE_DIR) to save a rerun.
        env={"MYPY_CACHE_DIR": str(tmp_path / "cache"), **os.environ},
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
