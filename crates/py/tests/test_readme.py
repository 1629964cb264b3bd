"""The README's Python example runs as written, in a fresh interpreter and an empty folder."""

from __future__ import annotations

import os
import pathlib
import re
import subprocess
import sys

import pytest

README = pathlib.Path(__file__).resolve().parents[3] / "README.md"


def python_blocks(markdown: str) -> list[str]:
    """The fenced ```python blocks of a Markdown text, in order."""
    return re.findall(r"^```python\n(.*?)^```$", markdown, flags=re.MULTILINE | re.DOTALL)


def test_the_readme_example_runs_as_written(tmp_path: pathlib.Path) -> None:
    if not README.is_file():
        pytest.fail(f"{README} not found: the tests run from the repository's crates/py/tests")
    blocks = python_blocks(README.read_text())
    assert len(blocks) == 1, f"expected one Python example in the README, found {len(blocks)}"
    script = tmp_path / "example.py"
    script.write_text(blocks[0])
    env = {**os.environ, "MPLBACKEND": "Agg"}
    result = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    # It wrote what it says, where it says, and nothing else (no runs/ folder).
    assert sorted(p.name for p in tmp_path.iterdir()) == ["example.py", "fig2.png", "py.mcap"]
    assert (tmp_path / "fig2.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The positions (mm), the compensated angle error, then each run's gain error, half-gap
    # of the loop (the uncompensated tip lags: negative) and residual.
    lines = result.stdout.strip().splitlines()
    assert float(lines[-3]) > 0.0
    none, shifted = (line.split() for line in lines[-2:])
    assert none[0] == "none" and shifted[0] == "directional"
    assert float(none[-2]) < 0.0 < float(shifted[-2]) - float(none[-2])
