#!/bin/bash
# tells workers as a Slurm job array, pointed at a running coordinator:
#   export TELLS_COORDINATOR=head-node:7070 TELLS_TOKEN=<worker token>
#   sbatch --array=1-N deploy/slurm/workers.sbatch
# Each array task runs one tells-worker with one slot per allocated CPU. When Slurm
# preempts or cancels a task it sends SIGTERM first (--signal below asks for it 60 s
# before the time limit too): the worker hands its jobs back and exits.
#SBATCH --job-name=tells-worker
#SBATCH --cpus-per-task=4
#SBATCH --mem=1G
#SBATCH --time=12:00:00
#SBATCH --signal=TERM@60
#SBATCH --output=tells-worker-%A_%a.log
#SBATCH --requeue
set -euo pipefail
: "${TELLS_COORDINATOR:?set TELLS_COORDINATOR=host:port of the coordinator}"
: "${TELLS_TOKEN:?set TELLS_TOKEN to a worker token}"
# The worker program: tells-worker from PATH, or a command such as
# TELLS_WORKER_BIN="apptainer exec tells.sif tells-worker" (docs/deploy.md).
read -r -a worker <<< "${TELLS_WORKER_BIN:-tells-worker}"
name="slurm-${SLURM_ARRAY_JOB_ID:-$SLURM_JOB_ID}-${SLURM_ARRAY_TASK_ID:-0}"
spool="${TMPDIR:-/tmp}/tells-spool-$name"
# exec: the worker gets Slurm's signals directly.
exec "${worker[@]}" --coordinator "$TELLS_COORDINATOR" --slots "${SLURM_CPUS_PER_TASK:-1}" --name "$name" --spool "$spool"
