#!/bin/bash
# Submits an evaluation as a Slurm array of SHARDS shards and its merge as a dependent job.
#
#   SHARDS=8 POLICY=openpi:ws://127.0.0.1:8000 SERVER_CMD="uv run scripts/serve_policy.py ..." \
#     EVAL_ARGS="--suite libero --seeds 0,1,2 --episodes 50" RUN=runs/pi05 examples/slurm/submit.sh
#
# WAIT=1 blocks until the merge has finished and exits with its status.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
SHARDS=${SHARDS:-8}
array=$(sbatch --parsable --array="1-$SHARDS" "$here/eval.sbatch")
array=${array%%;*}
echo "submitted shards: job $array (1-$SHARDS)"
if [ "${WAIT:-0}" = 1 ]; then
  exec sbatch --wait --dependency="afterany:$array" "$here/merge.sbatch"
fi
sbatch --dependency="afterany:$array" "$here/merge.sbatch"
