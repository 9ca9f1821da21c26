#!/usr/bin/env bash
# Python LIBERO and libero-integral side by side on this machine, for each TASK: image fidelity
# (PSNR and SSIM of our agentview and wrist renders against Python LIBERO's, same init state and
# fixture poses), then control steps per second from init state 0 after 10 dummy actions, STEPS
# random actions, physics-only and with agentview + wrist at 256², --jobs 1 and 2 (two Python
# processes at once), RUNS times each, alternating; prints the medians and their ratio.
#
#   scripts/compare_python.sh [TASK ...]        (env: STEPS=50 RUNS=3 MESH_ERRORS="")
#
# MESH_ERRORS="1 2 5" adds, per task, our rate with both cameras at --jobs 1 and the fidelity
# with render meshes simplified to each error in millimetres (`bench/render --mesh-error`).
#
# The Python side is scripts/python-libero.sh's (LIBERO_PYTHON_VENV=DIR reuses a venv).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ $# -eq 0 ]; then
  set -- libero_10/LIVING_ROOM_SCENE2_put_both_the_alphabet_soup_and_the_tomato_sauce_in_the_basket \
    libero_goal/put_the_bowl_on_the_plate libero_object/pick_up_the_alphabet_soup_and_place_it_in_the_basket
fi
STEPS=${STEPS:-50}
RUNS=${RUNS:-3}
SIZE=256
# shellcheck source=scripts/python-libero.sh
source "$ROOT/scripts/python-libero.sh"

"$ROOT/scripts/fetch-mujoco.sh" >/dev/null
(cd "$ROOT" && cargo build --release --quiet -p libero-integral)
BIN="$ROOT/target/release/libero-integral"
rate() { "$V/bin/python" -c 'import json,sys; print(sum(json.loads(l)["steps_per_second"] for l in sys.stdin if l.startswith("{")))'; }
median() { "$V/bin/python" -c 'import statistics,sys; print(statistics.median(float(x) for x in sys.argv[1:]))' "$@"; }

python_rate() { # task cameras|none jobs
  for _ in $(seq "$3"); do
    "$V/bin/python" "$ROOT/tools/python_bench.py" "$1" "$STEPS" "$SIZE" "$2" 2>/dev/null &
  done | rate
}

ours_rate() { # task cameras|none jobs [mesh error mm]
  local cams=none
  [ "$2" = cameras ] && cams=agentview,wrist
  "$BIN" bench --task "$1" --steps "$STEPS" --size "$SIZE" --cameras "$cams" --jobs "$3" --mesh-error "${4:-0}" --json | rate
}

fidelity() { # task [mesh error mm]
  rm -rf "$IMAGES/ours"
  "$BIN" render --task "$1" --set "$IMAGES/python/set.json" --size "$SIZE" --mesh-error "${2:-0}" --out "$IMAGES/ours"
  "$V/bin/python" "$ROOT/tools/python_fidelity.py" compare "$IMAGES/python" "$IMAGES/ours" |
    "$V/bin/python" -c 'import json,sys; print(", ".join("{camera} PSNR {psnr} dB SSIM {ssim}".format(**json.loads(l)) for l in sys.stdin))'
}

IMAGES=$WORK/images
mkdir -p "$IMAGES"
for TASK in "$@"; do
  echo
  echo "$TASK: ${SIZE}² images, $STEPS steps, median of $RUNS runs"
  rm -rf "$IMAGES/python"
  "$V/bin/python" "$ROOT/tools/python_fidelity.py" render "$IMAGES/python" "$TASK" "$SIZE" 2>/dev/null
  echo "image fidelity vs Python LIBERO: $(fidelity "$TASK")"
  printf '| %-22s | %4s | %24s | %24s | %6s |\n' cameras jobs "Python LIBERO (runs)" "libero-integral (runs)" ratio
  printf '|---|---|---|---|---|\n'
  for cams in none cameras; do
    for jobs in 1 2; do
      py=(); ours=()
      for _ in $(seq "$RUNS"); do
        py+=("$(python_rate "$TASK" "$cams" "$jobs")")
        ours+=("$(ours_rate "$TASK" "$cams" "$jobs")")
      done
      mp=$(median "${py[@]}"); mo=$(median "${ours[@]}")
      label=$([ "$cams" = none ] && echo "none" || echo "agentview + wrist")
      list() { "$V/bin/python" -c 'import sys; print(", ".join("%.1f" % float(x) for x in sys.argv[1:]))' "$@"; }
      printf '| %-22s | %4s | %24s | %24s | %5.1f× |\n' "$label" "$jobs" "$(printf '%.1f' "$mp") ($(list "${py[@]}"))" "$(printf '%.1f' "$mo") ($(list "${ours[@]}"))" "$("$V/bin/python" -c "print($mo / $mp)")"
    done
  done
  for err in ${MESH_ERRORS:-}; do
    runs=()
    for _ in $(seq "$RUNS"); do runs+=("$(ours_rate "$TASK" cameras 1 "$err")"); done
    printf 'meshes simplified to %s mm: %.1f steps/s with both cameras at --jobs 1; %s\n' "$err" "$(median "${runs[@]}")" "$(fidelity "$TASK" "$err")"
  done
done
