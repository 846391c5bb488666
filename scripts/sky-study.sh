#!/usr/bin/env bash
# The equal-time studies of issue 13 (results: docs/performance.md, "External lights"):
#   courtyard  the courtyard lit through its open roof, with and without the portal over it, by
#              the sun and sky and by the sky alone
#   city       the city under the sun and sky, the sun's share chosen by power or by contribution
# Each case renders a converged reference (the mean of several seeds) and then every variant at
# the same samples per pixel with other seeds, one after another, and prints relMSE, the render
# time, relMSE x time (lower is better: the error at equal time, as relMSE falls as 1/time) and
# the ratio of the image's mean to the reference's (1 within noise: the same expected image).
#
#   scripts/sky-study.sh courtyard city
set -euo pipefail
T=${TANDEM:-target/release/tandem}
DIR=${DIR:-/tmp/sky-study}
THREADS=${THREADS:-2}
REF_SPP=${REF_SPP:-1024}
REF_SEEDS=${REF_SEEDS:-4}
SPP=${SPP:-64}
RUNS=${RUNS:-3}
mkdir -p "$DIR"

# render SCENE OUT SEED SPP [ARGS...]: prints the render's wall seconds.
render() {
  local scene=$1 out=$2 seed=$3 spp=$4
  shift 4
  "$T" render "$scene" --out "$out" --seed "$seed" --spp "$spp" --threads "$THREADS" --quiet "$@" \
    | sed -n 's/^  \([0-9.]*\) s render.*/\1/p'
}

# study NAME W H REF_SCENE SCENE...: the reference from REF_SCENE, then each SCENE RUNS times.
study() {
  local name=$1 w=$2 h=$3 ref_scene=$4
  shift 4
  local refs=()
  for s in $(seq 1 "$REF_SEEDS"); do
    local r="$DIR/$name-ref-$s.exr"
    if [ ! -f "$r" ]; then
      echo "reference $s of $REF_SEEDS: $(render "$ref_scene" "$r" $((1000 + s)) "$REF_SPP" --width "$w" --height "$h") s"
    fi
    refs+=(--reference "$r")
  done
  echo "== $name, ${w}x$h, $SPP spp against $((REF_SEEDS * REF_SPP)) spp =="
  printf '%-28s %4s %10s %9s %12s %10s\n' variant run relMSE time_s relMSE_x_s mean_ratio
  for run in $(seq 1 "$RUNS"); do
    for scene in "$@"; do
      local v
      v=$(basename "$scene" .toml)
      local img="$DIR/$name-$v-$run.exr"
      local secs
      secs=$(render "$scene" "$img" "$run" "$SPP" --width "$w" --height "$h")
      local rel ratio
      read -r rel ratio < <("$T" compare "$img" "${refs[@]}" --json |
        python3 -c 'import json,sys; e = json.load(sys.stdin)[0]; print(e["relative_mse"], e["mean_ratio"])')
      printf '%-28s %4d %10.4g %9.3f %12.4g %10.4f\n' "$v" "$run" "$rel" "$secs" "$(python3 -c "print($rel * $secs)")" "$ratio"
    done
  done
}

here=$(cd "$(dirname "$0")/.." && pwd)
for case in "$@"; do
  case $case in
  courtyard)
    study courtyard 128 96 "$here/scenes/courtyard-portal.toml" \
      "$here/scenes/courtyard.toml" "$here/scenes/courtyard-portal.toml"
    # The sky alone (no sun's disk): the light the portal samples.
    for v in courtyard courtyard-portal; do
      sed 's/^\(type = "sky".*\)/\1\nsun = false/' "$here/scenes/$v.toml" >"$DIR/$v-sky-only.toml"
    done
    study courtyard-sky-only 128 96 "$DIR/courtyard-portal-sky-only.toml" \
      "$DIR/courtyard-sky-only.toml" "$DIR/courtyard-portal-sky-only.toml"
    ;;
  city)
    sed 's/^sampling = .*//; s/^\(type = "sky".*\)/\1\nsampling = "power"/' "$here/scenes/city.toml" \
      >"$DIR/city-power.toml"
    sed 's/^sampling = .*//; s/^\(type = "sky".*\)/\1\nsampling = "contribution"/' "$here/scenes/city.toml" \
      >"$DIR/city-contribution.toml"
    study city 192 108 "$DIR/city-contribution.toml" "$DIR/city-power.toml" "$DIR/city-contribution.toml"
    ;;
  *)
    echo "unknown case $case (courtyard, city)" >&2
    exit 2
    ;;
  esac
done
