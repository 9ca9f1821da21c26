#!/usr/bin/env bash
# The GPU check of BENCHMARKS.md, as one short script for a machine lent with an NVIDIA GPU
# (which may have no network): the EGL devices, image fidelity on the GPU against Python
# LIBERO's recorded images (`verify`), and control steps per second with both cameras on the
# GPU and on the software renderer, 1 job and JOBS jobs. Prints one JSON line per measurement.
#
#   scripts/gpu_check.sh BIN DATA_ROOT [JOBS]
#
# BIN is a release build of libero-integral (with libmujoco beside it or on LD_LIBRARY_PATH),
# DATA_ROOT a copy of the data root holding LIVING_ROOM_SCENE2's files (LIBERO_INTEGRAL_DATA).
# Run it on the CPU first: with no GPU it measures the software device twice.
set -euo pipefail
BIN=$1
export LIBERO_INTEGRAL_DATA=$2
JOBS=${3:-4}
TASK=libero_10/LIVING_ROOM_SCENE2_put_both_the_alphabet_soup_and_the_tomato_sauce_in_the_basket
"$BIN" gpus --jobs "$JOBS"
devices=$("$BIN" gpus | grep -v '^worker' | cut -f1,3)
software=$(echo "$devices" | awk -F'\t' '$2 == "(software)" {print $1; exit}')
gpu=$(echo "$devices" | awk -F'\t' '$2 != "(software)" {print $1; exit}')
gpu=${gpu:-$software}
echo "software device: ${software:-none}, GPU device: $gpu" >&2
# Fidelity: the recorded tasks' images, drawn on the GPU.
MUJOCO_EGL_DEVICE_ID=$gpu "$BIN" verify --jobs 1 || echo '{"verify": "drift on the GPU, see the table above"}'
for dev in $(printf "%s\n" "$gpu" ${software:-} | sort -u); do
  for jobs in 1 "$JOBS"; do
    list=$(printf "$dev,%.0s" $(seq "$jobs")); list=${list%,}
    for run in 1 2 3; do
      LIBERO_INTEGRAL_GPUS=$list "$BIN" bench --task "$TASK" --cameras agentview,wrist --steps 50 --jobs "$jobs" --json \
        | sed "s/^{/{\"device\": $dev, \"run\": $run, /"
    done
  done
done
