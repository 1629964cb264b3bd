#!/usr/bin/env bash
# Proves that the nostd guard can fail: builds it against copies of zeroslack-core and
# zeroslack-firmware with std leaked in three ways, and passes only if rustc refuses each with
# E0152 (duplicate lang item `panic_impl`), and accepts the unmodified copies.
#
#   1. `extern crate std;` in the core itself;
#   2. a dependency of the core with its `std` feature on (serde);
#   3. `extern crate std;` in the firmware.
#
# The copies live in a temporary workspace; the real sources are never touched. They build into
# a target directory of their own (kept under the workspace's, for reuse): cargo names a path
# package's artifacts relative to its workspace root, so a copy sharing the real target
# directory would overwrite the real core's artifacts with the leaky ones.
#
#   bash crates/nostd-guard/self-check.sh
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
TARGET_DIR="$(cd "$ROOT" && cargo metadata --format-version 1 --no-deps |
    python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')/nostd-guard-self-check"

mkdir -p "$TMP/crates"
cp -r "$ROOT/crates/core" "$ROOT/crates/firmware" "$ROOT/crates/nostd-guard" "$TMP/crates/"
rm -rf "$TMP/crates/core/tests" "$TMP/crates/core/benches"
cp "$ROOT/Cargo.lock" "$TMP/"
python3 - "$ROOT/Cargo.toml" "$TMP" <<'EOF'
import pathlib, re, sys
root_manifest, tmp = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
ws = root_manifest.read_text()
ws = re.sub(r"members = \[.*?\]\n", 'members = ["crates/core", "crates/firmware", "crates/nostd-guard"]\n', ws, count=1, flags=re.S)
ws = re.sub(r"default-members = \[.*?\]\n", "", ws, count=1, flags=re.S)
(tmp / "Cargo.toml").write_text(ws)
core = tmp / "crates/core/Cargo.toml"
text = core.read_text()
# Tests and benches are not copied: drop what only they need.
text = re.sub(r"\[dev-dependencies\].*?(?=\n\[(?!\[)|\Z)", "", text, flags=re.S)
text = re.sub(r"\[\[bench\]\][^\[]*", "", text, flags=re.S)
core.write_text(text)
EOF

build() {
    (cd "$TMP" && CARGO_TARGET_DIR="$TARGET_DIR" cargo build --quiet \
        -p nostd-guard --features guard 2>&1)
}

expect_refused() {
    local what="$1" out
    if out="$(build)"; then
        echo "FAIL: the guard built although $what" >&2
        exit 1
    fi
    if ! grep -q "E0152" <<<"$out"; then
        echo "FAIL: with $what the build failed, but not with E0152:" >&2
        echo "$out" >&2
        exit 1
    fi
    echo "ok: refused with E0152 when $what"
}

lib="$TMP/crates/core/src/lib.rs"
manifest="$TMP/crates/core/Cargo.toml"

build >/dev/null || { echo "FAIL: the unmodified copy does not build" >&2; build >&2; exit 1; }
echo "ok: the unmodified core and firmware pass the guard"

cp "$lib" "$lib.orig"
sed -i 's/^pub mod alloc;/extern crate std;\npub mod alloc;/' "$lib"
grep -q '^extern crate std;' "$lib" || { echo "FAIL: could not inject std into $lib" >&2; exit 1; }
expect_refused "the core says extern crate std"
mv "$lib.orig" "$lib"

cp "$manifest" "$manifest.orig"
sed -i 's/^serde = { workspace = true }/serde = { workspace = true, features = ["std"] }/' "$manifest"
grep -q 'features = \["std"\]' "$manifest" ||
    { echo "FAIL: could not turn on serde's std in $manifest" >&2; exit 1; }
expect_refused "a dependency of the core (serde) has std on"
mv "$manifest.orig" "$manifest"

fw_lib="$TMP/crates/firmware/src/lib.rs"
sed -i 's/^#!\[no_std\]$/#![no_std]\nextern crate std;/' "$fw_lib"
grep -q '^extern crate std;' "$fw_lib" || { echo "FAIL: could not inject std into $fw_lib" >&2; exit 1; }
expect_refused "the firmware says extern crate std"
