#!/bin/bash
# Joins the shards of examples/slurm/eval.sbatch into $RUN/merged: the same episodes as the run
# on one machine, with summary.json and report.md. Submit it as a job that depends on the array
# with afterany, so it runs (and lists what is missing) even when a shard failed:
#
#   sbatch --dependency=afterany:ARRAY_JOB_ID examples/slurm/merge.sbatch
#
# A re-merge after rerunning shards goes into a new folder (MERGED=...).
#SBATCH --job-name=libero-merge
#SBATCH --output=slurm-%j-merge.out
set -euo pipefail

LIBERO=${LIBERO:-./libero-integral}
RUN=${RUN:-runs/slurm}
MERGED=${MERGED:-$RUN/merged}

"$LIBERO" merge "$MERGED" "$RUN"/shard-*
