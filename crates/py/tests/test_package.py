"""The package as installed: names, version, stub and py.typed shipped, stubtest."""

from __future__ import annotations

import ast
import importlib.metadata
import inspect
import os
import pathlib
import pydoc
import subprocess
import sys
import types
from typing import Any

import pytest

import zeroslack as zs
import zeroslack._native as native

HERE = pathlib.Path(__file__).resolve().parent


RESULT_TYPES = {
    "BoardLink",
    "BoardStatus",
    "CalibrationResult",
    "ErrorRow",
    "ExperimentResult",
    "Reduction",
    "RunResult",
    "TipPose",
}


def test_public_names() -> None:
    # Everything of the native module but the helpers of zeroslack.sweep, the types of its
    # results, the plotting and error modules and sweep. (`_experiment_defaults` is for the tests only.)
    helpers = {"sweep_local", "sweep_run", "sweep_runs"}
    assert helpers <= set(native.__all__)
    public = [n for n in native.__all__ if n != "_experiment_defaults" and n not in helpers]
    assert set(zs.__all__) == set(public) | {"errors", "plot", "sweep", "SweepResult"} | RESULT_TYPES
    for name in RESULT_TYPES:
        assert getattr(zs, name).__module__ == "zeroslack._results"
    for name in public:
        assert getattr(zs, name) is getattr(native, name)
    assert isinstance(zs.plot, types.ModuleType) and zs.plot.__name__ == "zeroslack.plot"
    assert callable(zs.plot.figure2)
    assert set(zs.plot.__all__) == {"RunSamples", "figure2", "run_samples"}
    assert set(zs.errors.__all__) == {"ErrorParts", "RunParts", "decompose", "decompose_log", "main"}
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


def _stub_docstrings() -> dict[str, str]:
    """The docstring of every public class, function, method and property of the stub,
    by dotted name (``Model.allocate``)."""
    stub = pathlib.Path(zs.__file__).parent / "_native.pyi"
    docs: dict[str, str] = {}
    for node in ast.parse(stub.read_text()).body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef)):
            doc = ast.get_docstring(node)
            assert doc, f"the stub has no docstring for {node.name}"
            docs[node.name] = doc
        if isinstance(node, ast.ClassDef):
            for member in node.body:
                if isinstance(member, ast.FunctionDef) and not member.name.startswith("_"):
                    doc = ast.get_docstring(member)
                    assert doc, f"the stub has no docstring for {node.name}.{member.name}"
                    docs[f"{node.name}.{member.name}"] = doc
    return docs


def _runtime_member(name: str) -> Any:
    owner, _, member = name.partition(".")
    obj = getattr(native, owner)
    # Properties through the class dict (getattr on the class would be the descriptor too,
    # but this keeps staticmethods and getters alike).
    return inspect.getattr_static(obj, member) if member else obj


def _words(text: str) -> str:
    return " ".join(text.split())


def test_every_public_member_documents_itself_as_the_stub_does() -> None:
    # help(), pydoc and Jupyter's `?` read the docstrings of the built module; type checkers
    # and editors read the stub. Both say the same, word for word.
    docs = _stub_docstrings()
    undocumented = []
    for name, stub_doc in docs.items():
        member = _runtime_member(name)
        if isinstance(member, (staticmethod, classmethod)):
            member = member.__func__
        runtime = inspect.getdoc(member)
        if not runtime:
            undocumented.append(name)
            continue
        assert _words(runtime) == _words(stub_doc), name
    assert undocumented == [], f"no docstring at run time: {undocumented}"
    # And nothing public at run time escapes the stub.
    for cls_name in (n for n in native.__all__ if inspect.isclass(getattr(native, n))):
        cls = getattr(native, cls_name)
        if issubclass(cls, Exception):
            continue
        for member in vars(cls):
            if not member.startswith("_"):
                assert f"{cls_name}.{member}" in docs, f"{cls_name}.{member} is not in the stub"
    assert {n for n in native.__all__ if callable(getattr(native, n))} <= {
        n.partition(".")[0] for n in docs
    } | {"InfeasibleError"}


def test_help_shows_the_documentation() -> None:
    text = pydoc.plain(pydoc.render_doc(zs.Model))
    assert "minimum-energy tension allocation" in text
    assert "Minimum-energy tensions (N) holding curvature" in text  # allocate
    assert "Compliance" in text  # the G property
    assert "see the stub" not in text
    signature = inspect.signature(zs.Model)
    assert list(signature.parameters) == ["params"]
    assert "amplitude_deg=60.0" in pydoc.plain(pydoc.render_doc(zs.run_experiment))
