#!/usr/bin/env bash
# Builds the Python package `zeroslack` (crates/py) as a real maturin wheel (release, abi3,
# stripped; its size is printed), installs it into a virtual environment and into a second,
# fresh one where a clean environment without a Rust toolchain imports it and runs a smoke
# call, then checks it: mypy.stubtest (the hand-written stub against the built module), mypy
# on the tests and the benchmark (the stub is usable), then pytest with warnings as errors
# (the README's Python example included).
#
#   scripts/test-python.sh            # venv at .venv (created when missing)
#   ZEROSLACK_VENV=/tmp/v scripts/test-python.sh
#
# Works on a fresh machine with python3 (>= 3.9, with venv) and cargo. The wheel is built once,
# in release mode, into a temporary folder.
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

section "test dependencies (maturin, numpy, pytest, mypy, clarabel, mcap, matplotlib, dask, pandas)"
# matplotlib: zeroslack.plot (an optional dependency of the package, tested with Agg).
"$PY" -m pip install --quiet "maturin>=1.9,<2" numpy pytest mypy clarabel mcap matplotlib
# dask[distributed]: zeroslack.sweep on a Dask cluster (the optional extra zeroslack[dask]); where
# it cannot be installed, its test skips and says so.
"$PY" -m pip install --quiet "dask[distributed]" \
    || echo "dask[distributed] could not be installed: the Dask sweep test will be skipped"
# pandas: SweepResult.frame (optional: None without it); where it cannot be installed, its
# test skips and says so.
"$PY" -m pip install --quiet pandas \
    || echo "pandas could not be installed: the sweep's DataFrame test will be skipped"
"$PY" -m pip list --format=freeze 2>/dev/null | grep -iE '^(maturin|numpy|pytest|mypy|clarabel|mcap|matplotlib|dask|distributed|pandas)==' || true

section "build the wheel (maturin build --release, $PY_DIR)"
# Built once; the test venv and a second, fresh venv both install this very file.
WHEELS="$OUTSIDE/wheels"
(cd "$PY_DIR" && nice -n 5 maturin build --release --out "$WHEELS")
WHEEL="$(ls "$WHEELS"/zeroslack-*.whl)"
case "$(basename "$WHEEL")" in
    *-abi3-*) ;;
    *) echo "not an abi3 wheel: $WHEEL" >&2; exit 1 ;;
esac
echo "wheel: $(basename "$WHEEL"), $(stat -c %s "$WHEEL") bytes"

section "install the wheel into the test venv"
# --force-reinstall replaces an older build (or a `maturin develop` editable install) of the
# same version; the dependencies are installed above.
"$PY" -m pip install --quiet --force-reinstall --no-deps "$WHEEL"
# Import from outside the source tree so the installed wheel is what gets tested.
(cd "$OUTSIDE" && "$PY" -c 'import zeroslack, zeroslack._native as n; print("zeroslack", zeroslack.__version__, "from", n.__file__)')

section "the wheel in a fresh venv, without a Rust toolchain"
FRESH="$OUTSIDE/fresh-venv"
python3 -m venv "$FRESH"
"$FRESH/bin/python" -m pip install --quiet "$WHEEL"
# A clean environment whose PATH holds no cargo or rustc: the wheel must not need them.
(cd "$OUTSIDE" && env -i HOME="$HOME" PATH=/usr/bin:/bin LANG=C.UTF-8 "$FRESH/bin/python" - <<'PY'
import pathlib, shutil, struct
import numpy as np
import zeroslack, zeroslack._native as native

assert shutil.which("cargo") is None and shutil.which("rustc") is None, "a Rust toolchain is on PATH"
model = zeroslack.Model(zeroslack.CatheterParams.default())
tau = model.allocate([[0.0, 10.0], [5.0, -5.0]])
assert tau.shape == (2, 4) and np.all(tau >= 0.5 - 1e-12), tau
pose = zeroslack.tip_pose([0.0, 0.0], 0.06)
assert pose.position_m.tolist() == [0.0, 0.0, 0.06], pose
so = pathlib.Path(native.__file__)
data = so.read_bytes()
# The ELF section names (64-bit little-endian): a stripped extension has no .debug_* or
# .symtab section.
shoff, = struct.unpack_from("<Q", data, 0x28)
shentsize, shnum, shstrndx = struct.unpack_from("<HHH", data, 0x3A)
def section(i):
    return struct.unpack_from("<IIQQQQ", data, shoff + i * shentsize)
names_offset = section(shstrndx)[4]
names = [data[names_offset + section(i)[0]:].split(b"\0", 1)[0].decode() for i in range(shnum)]
kept = [n for n in names if n.startswith(".debug") or n == ".symtab"]
assert not kept, f"{so.name} is not stripped: {kept}"
print(f"fresh venv: zeroslack {zeroslack.__version__} imports and allocates; "
      f"{so.name} is {len(data)} bytes, stripped ({shnum} sections, none of debug info)")
PY
)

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
