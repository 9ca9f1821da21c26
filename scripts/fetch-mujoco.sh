#!/usr/bin/env bash
# Installs the MuJoCo shared library that mujoco-rs links against, from the official PyPI wheel,
# into the user cache, and points third_party/mujoco/lib at it. Idempotent; verifies sha256.
set -euo pipefail
MJ_VERSION=3.3.7
WHEEL_SHA256=1afdf8880badccc6fdbef33e09967b6d8feeed3b951da881c4cc41addd1ecde9
LIB_SHA256=23841520ecf60ad648405674a757f260949f7cf6b44deb284398b9851b3f061d
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
CACHE="${LIBERO_INTEGRAL_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/libero-integral}"
DEST="$CACHE/mujoco-$MJ_VERSION/lib"
LIB="$DEST/libmujoco.so.$MJ_VERSION"

if ! { [ -f "$LIB" ] && echo "$LIB_SHA256  $LIB" | sha256sum -c --quiet - 2>/dev/null; }; then
  echo "fetching MuJoCo $MJ_VERSION from PyPI into $DEST" >&2
  TMP="$(mktemp -d)"; trap 'rm -rf "$TMP"' EXIT
  python3 -m pip download --quiet --no-deps --only-binary=:all: \
    --platform manylinux_2_28_x86_64 --python-version 3.12 "mujoco==$MJ_VERSION" -d "$TMP"
  WHL=$(ls "$TMP"/mujoco-*.whl)
  echo "$WHEEL_SHA256  $WHL" | sha256sum -c --quiet - \
    || { echo "error: $WHL does not match the pinned sha256 $WHEEL_SHA256" >&2; exit 1; }
  mkdir -p "$DEST"
  python3 - "$WHL" "$DEST" "$MJ_VERSION" <<'PY'
import os, shutil, sys, zipfile
whl, dest, ver = sys.argv[1:4]
with zipfile.ZipFile(whl) as z, z.open(f"mujoco/libmujoco.so.{ver}") as s, \
        open(os.path.join(dest, f"libmujoco.so.{ver}.part"), "wb") as d:
    shutil.copyfileobj(s, d)
PY
  mv "$LIB.part" "$LIB"
  echo "$LIB_SHA256  $LIB" | sha256sum -c --quiet -
fi
# mujoco-rs' build script wants the unversioned name.
ln -sfn "libmujoco.so.$MJ_VERSION" "$DEST/libmujoco.so"
mkdir -p "$ROOT/third_party/mujoco"
ln -sfn "$DEST" "$ROOT/third_party/mujoco/lib"
