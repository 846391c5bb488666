#!/usr/bin/env bash
# Merges the N shard files of a render in SHARD_DIR into IMAGE (.exr, with a PNG preview beside
# it, or .png), once the array of render-shard.sbatch has finished (submit.sh makes this job
# depend on it with --dependency=afterok). A missing or damaged shard fails the job.
#
#   sbatch --dependency=afterok:ARRAY_JOB merge.sbatch SHARD_DIR N IMAGE [MERGE ARGS...]
#
# Environment: TANDEM, the tandem binary (default: tandem on PATH).
#SBATCH --job-name=tandem-merge
#SBATCH --cpus-per-task=1
set -euo pipefail

if [ $# -lt 3 ]; then
  echo "usage: sbatch merge.sbatch SHARD_DIR N IMAGE [MERGE ARGS...]" >&2
  exit 2
fi
dir=$1
n=$2
image=$3
shift 3
files=()
for k in $(seq 1 "$n"); do
  files+=("$dir/shard-$(printf "%0${#n}d" "$k")-of-$n.shard")
done
"${TANDEM:-tandem}" merge "${files[@]}" --out "$image" "$@"
