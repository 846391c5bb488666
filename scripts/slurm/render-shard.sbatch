#!/usr/bin/env bash
# One shard of a Tandem render, as one task of a Slurm job array (array indices 1..N).
#
#   sbatch --array=1-N --cpus-per-task=C render-shard.sbatch SCENE SHARD_DIR N [RENDER ARGS...]
#
# Task K renders `tandem render SCENE --shard K/N --threads C RENDER ARGS` into
# SHARD_DIR/shard-K-of-N.shard (K zero-padded to the digits of N). A task whose render fails
# (killed, out of memory, a node problem) requeues itself, up to TANDEM_MAX_REQUEUES times
# (default 3); the shard's samples are the same whichever run renders them. submit.sh submits
# this array and the merge job that waits for it.
#
# Environment: TANDEM, the tandem binary (default: tandem on PATH).
#SBATCH --job-name=tandem-render
#SBATCH --requeue
#SBATCH --open-mode=append
set -uo pipefail

if [ $# -lt 3 ] || [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
  echo "usage: sbatch --array=1-N render-shard.sbatch SCENE SHARD_DIR N [RENDER ARGS...]" >&2
  exit 2
fi
scene=$1
dir=$2
n=$3
shift 3
k=$SLURM_ARRAY_TASK_ID
threads=${SLURM_CPUS_PER_TASK:-1}
out="$dir/shard-$(printf "%0${#n}d" "$k")-of-$n.shard"
mkdir -p "$dir"

echo "shard $k/$n of $scene on $(hostname) with $threads threads, run ${SLURM_RESTART_COUNT:-0}"
"${TANDEM:-tandem}" render "$scene" --shard "$k/$n" --threads "$threads" --quiet --out "$out" "$@"
rc=$?
if [ $rc -ne 0 ]; then
  restarts=${SLURM_RESTART_COUNT:-0}
  if [ "$restarts" -lt "${TANDEM_MAX_REQUEUES:-3}" ]; then
    echo "shard $k/$n failed with exit status $rc: requeueing it (run $((restarts + 1)))"
    # Ends this run; Slurm starts the task again (after the begin-time delay it gives requeued
    # jobs, about two minutes).
    scontrol requeue "${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}"
  else
    echo "shard $k/$n failed with exit status $rc after $restarts requeues: giving up"
  fi
  exit $rc
fi
