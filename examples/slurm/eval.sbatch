#!/bin/bash
# One shard of a libero-integral evaluation per Slurm array task.
#
#   sbatch --array=1-8 examples/slurm/eval.sbatch      # or examples/slurm/submit.sh
#
# Each array task runs `eval --shard auto`, which reads its shard from SLURM_ARRAY_TASK_ID,
# SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_COUNT (array steps other than 1 are refused), and
# writes its own run directory $RUN/shard-K. `--resume` makes a requeued or resubmitted task
# continue its shard. A shard that leaves episodes not run exits non-zero; the merge job runs
# anyway (afterany) and lists them.
#
# Settings, from the environment (sbatch passes the submitting shell's environment on):
#   LIBERO      the libero-integral binary (default: ./libero-integral, the repository's script)
#   RUN         the run's folder (default: runs/slurm)
#   POLICY      the policy (default: scripted); for an openpi server, e.g.
#               openpi:ws://127.0.0.1:8000 (one server per node, started below), or a shared
#               list openpi:ws://gpu1:8000+ws://gpu2:8000 (workers spread over it)
#   EVAL_ARGS   the rest of the eval arguments (default: --suite libero --seeds 0,1,2 --episodes 50)
#   SERVER_CMD  optional: a command that starts this node's policy server; the shard waits for
#               SERVER_PORT (default 8000) to accept connections before it starts
#
#SBATCH --job-name=libero-eval
#SBATCH --cpus-per-task=1
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail

LIBERO=${LIBERO:-./libero-integral}
RUN=${RUN:-runs/slurm}
POLICY=${POLICY:-scripted}
EVAL_ARGS=${EVAL_ARGS:---suite libero --seeds 0,1,2 --episodes 50}

if [ -n "${SERVER_CMD:-}" ]; then
  bash -c "$SERVER_CMD" &
  server=$!
  trap 'kill $server 2>/dev/null || true' EXIT
  port=${SERVER_PORT:-8000}
  for _ in $(seq 600); do
    (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null && break
    sleep 1
  done
fi

# Word splitting of EVAL_ARGS is intended: it holds several arguments.
# shellcheck disable=SC2086
"$LIBERO" eval $EVAL_ARGS --policy "$POLICY" --jobs "${SLURM_CPUS_PER_TASK:-1}" \
  --shard auto --resume --out "$RUN/shard-$SLURM_ARRAY_TASK_ID"
