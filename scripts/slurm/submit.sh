#!/usr/bin/env bash
# Submits a Tandem render split into N shards to Slurm: a job array that renders one shard per
# task (render-shard.sbatch) and a merge job that runs when every task has succeeded
# (merge.sbatch, --dependency=afterok). Prints the two job ids.
#
#   scripts/slurm/submit.sh [options] SCENE IMAGE [-- RENDER ARGS...]
#
#   -n, --shards N       shards (array tasks), default 8
#   -c, --cpus C         CPUs per task, passed to --threads, default 4
#   -d, --dir DIR        where shards and logs go, default IMAGE's folder/shards
#   -p, --partition P    Slurm partition (default: the cluster's)
#   --sbatch-args ARGS   more sbatch options for both jobs (one string)
#
# Environment: TANDEM, the tandem binary the jobs run (default: tandem on PATH). Watch the
# render with `tandem merge --status DIR` or squeue.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)

n=8
cpus=4
dir=
partition=
extra_sbatch=
positional=()
while [ $# -gt 0 ]; do
  case $1 in
    -n|--shards) n=$2; shift 2 ;;
    -c|--cpus) cpus=$2; shift 2 ;;
    -d|--dir) dir=$2; shift 2 ;;
    -p|--partition) partition=$2; shift 2 ;;
    --sbatch-args) extra_sbatch=$2; shift 2 ;;
    --) shift; break ;;
    -h|--help) sed -n '2,17p' "$0"; exit 0 ;;
    *) positional+=("$1"); shift ;;
  esac
done
if [ ${#positional[@]} -ne 2 ]; then
  echo "usage: $0 [options] SCENE IMAGE [-- RENDER ARGS...] (see --help)" >&2
  exit 2
fi
scene=$(realpath "${positional[0]}")
image=$(realpath -m "${positional[1]}")
dir=$(realpath -m "${dir:-$(dirname "$image")/shards}")
mkdir -p "$dir/logs"

common=(--parsable --export=ALL)
[ -n "$partition" ] && common+=(--partition="$partition")
# shellcheck disable=SC2206
[ -n "$extra_sbatch" ] && common+=($extra_sbatch)

array=$(sbatch "${common[@]}" --array="1-$n" --cpus-per-task="$cpus" \
  --output="$dir/logs/render-%a.log" "$here/render-shard.sbatch" "$scene" "$dir" "$n" "$@")
array=${array%%;*}
merge=$(sbatch "${common[@]}" --dependency="afterok:$array" --kill-on-invalid-dep=yes \
  --output="$dir/logs/merge.log" "$here/merge.sbatch" "$dir" "$n" "$image")
merge=${merge%%;*}
echo "render array $array ($n shards of $cpus CPUs), merge job $merge -> $image"
echo "$array $merge" > "$dir/jobs"
