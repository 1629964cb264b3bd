#!/usr/bin/env bash
# Builds the Python package `zeroslack` (crates/py) as a real maturin wheel, installs it into a
# virtual environment and checks it: mypy.stubtest (the hand-written stub against the built
# module), mypy on the tests and the benchmark (the stub is usable), then pytest with warnings
# as errors.
#
#   scripts/test-python.sh            # venv at .venv (created when missing)
#   ZEROSLACK_VENV=/tmp/v scripts/test-python.sh
#
# Works on a fresh machine with python3 (>= 3.9, with venv) and cargo. The wheel is built once,
# in release mode, into the workspace's target directory.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
VENV="${ZEROSLACK_VENV:-$ROOT/.venv}"
PY_DIR="crates/py"

section() { printf '\n==== %s ====\n' "$*"; }
# An empty directory to run from, so that `import zeroslack` and mypy find the installed wheel,
# never the source tree.
OUTSIDE="$(mktemp -d)"
trap 'rm -rf "$OUTSIDE"' EXIT

section "python virtual environment: $VENV"
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
fi
PY="$VENV/bin/python"
# maturin's build hook runs the `maturin` executable: the venv's bin must be on PATH.
export PATH="$VENV/bin:$PATH"
"$PY" --version

section "test dependencies (maturin, numpy, pytest, mypy, clarabel, mcap, matplotlib)"
# matplotlib: zeroslack.plot (an optional dependency of the package, tested with Agg).
"$PY" -m pip install --quiet "maturin>=1.9,<2" numpy pytest mypy clarabel mcap matplotlib
# dask[distributed]: zeroslack.sweep on a Dask cluster (the optional extra zeroslack[dask]); where
# it cannot be installed, its test skips and says so.
"$PY" -m pip install --quiet "dask[distributed]" \
    || echo "dask[distributed] could not be installed: the Dask sweep test will be skipped"
"$PY" -m pip list --format=freeze 2>/dev/null | grep -iE '^(maturin|numpy|pytest|mypy|clarabel|mcap|matplotlib|dask|distributed)==' || true

section "build and install zeroslack (pip install ./$PY_DIR: maturin wheel, release)"
# maturin is preinstalled above, so skip pip's isolated build environment; --force-reinstall
# replaces an older build (or a `maturin develop` editable install) of the same version.
"$PY" -m pip install --no-build-isolation --force-reinstall --no-deps "./$PY_DIR"
# Import from outside the source tree so the installed wheel is what gets tested.
(cd "$OUTSIDE" && "$PY" -c 'import zeroslack, zeroslack._native as n; print("zeroslack", zeroslack.__version__, "from", n.__file__)')

section "mypy.stubtest: python/zeroslack/_native.pyi against the built module"
# The pytest suite runs stubtest again (so pytest alone checks the stub); sharing the cache
# makes that second run cheap.
export MYPY_CACHE_DIR="$OUTSIDE/mypy-cache"
(cd "$OUTSIDE" && "$PY" -m mypy.stubtest zeroslack \
    --allowlist "$ROOT/$PY_DIR/tests/stubtest-allowlist.txt")

section "mypy: tests and benchmark type-check against the stub"
"$PY" -m mypy --config-file "$PY_DIR/pyproject.toml" --no-incremental --cache-dir=/dev/null \
    "$PY_DIR/tests" "$PY_DIR/bench"

section "pytest ($PY_DIR/tests, warnings are errors)"
set +e
# Agg: no display needed (the plot tests select it too).
MPLBACKEND=Agg "$PY" -m pytest "$PY_DIR/tests" -p no:cacheprovider -W error
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
    echo "pytest collected no tests: that is a failure" >&2
    exit 1
fi
exit "$rc"
