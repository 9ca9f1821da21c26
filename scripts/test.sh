#!/usr/bin/env bash
# The README's test command: every test of the workspace, with every optional part built.
#
# The Python wheel is built here, before `cargo test`, into the workspace's own target folder
# (so it reuses the core the tests build instead of compiling it a second time: `cargo test`
# holds that folder's lock while tests run, so a test cannot build into it); tests/python.rs
# installs the wheel named by LIBERO_INTEGRAL_WHEEL. Arguments go to `cargo test`.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
./scripts/fetch-mujoco.sh
CACHE="${LIBERO_INTEGRAL_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/libero-integral}"
# maturin, pinned as tests/python.rs pins it.
MATURIN_VENV="$CACHE/maturin-1.16.0"
if [ ! -x "$MATURIN_VENV/bin/maturin" ]; then
  python3 -m venv "$MATURIN_VENV"
  "$MATURIN_VENV/bin/python" -m pip install --quiet maturin==1.16.0
fi
WHEELS="$ROOT/target/wheels"
rm -rf "$WHEELS"
"$MATURIN_VENV/bin/maturin" build --release --compatibility manylinux_2_35 --auditwheel skip -m python/Cargo.toml -o "$WHEELS"
LIBERO_INTEGRAL_WHEEL="$(ls "$WHEELS"/*.whl)"
export LIBERO_INTEGRAL_WHEEL
cargo test --release --workspace --all-features "$@"
