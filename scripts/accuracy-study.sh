#!/usr/bin/env bash
# The error-against-time study of docs/accuracy.md: for each scene, a reference (the mean of two
# independent renders, whose spread `tandem converge` turns into the reference's own error),
# then `tandem converge` over the techniques at doubling sample counts, with a CSV, an SVG plot
# and the table of times to each target error. Then the settings that trade accuracy for time.
#
#   scripts/accuracy-study.sh [scenes|settings|all]      (default all)
#
# Environment: TANDEM (the binary), DIR (output, default out/accuracy), THREADS (2), REF_SPP
# (samples of each of the two reference renders, 2048), MAX_SPP (largest count measured, 512),
# TIME (seconds each configuration may render, 60), CLOCK (cpu or wall: cpu, since the
# project's machines are shared and CPU-seconds are what a busy machine disturbs least).
# Scenes from ../shared/data are skipped with a message where it is absent.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
T=${TANDEM:-$here/target/release/tandem}
DIR=${DIR:-$here/out/accuracy}
THREADS=${THREADS:-2}
REF_SPP=${REF_SPP:-2048}
MAX_SPP=${MAX_SPP:-512}
TIME=${TIME:-60}
CLOCK=${CLOCK:-cpu}
DATA=$here/../shared/data
mkdir -p "$DIR"
what=${1:-all}

# reference NAME SCENE W H TECHNIQUE: two renders of REF_SPP with seeds 1001 and 1002.
reference() {
  local name=$1 scene=$2 w=$3 h=$4 tech=$5 s
  for s in 1 2; do
    local r="$DIR/$name-ref-$s.exr"
    [ -f "$r" ] || "$T" render "$scene" --out "$r" --seed $((1000 + s)) --spp "$REF_SPP" \
      --width "$w" --height "$h" --integrator "$tech" --threads "$THREADS" --quiet --mode cpu >/dev/null
  done
}

# converge NAME W H SCENE... -- ARGS: converge against NAME's reference, table to NAME.txt.
converge() {
  local name=$1 w=$2 h=$3
  shift 3
  local scenes=()
  while [ "$1" != "--" ]; do scenes+=("$1"); shift; done
  shift
  "$T" converge "${scenes[@]}" --reference "$DIR/$name-ref-1.exr" --reference "$DIR/$name-ref-2.exr" \
    --width "$w" --height "$h" --threads "$THREADS" --clock "$CLOCK" --spp "$MAX_SPP" --time "$TIME" \
    --csv "$DIR/$name.csv" --plot "$DIR/$name.svg" "$@" 2> "$DIR/$name.log" | tee "$DIR/$name.txt"
}

# study NAME SCENE W H REF_TECHNIQUE TECHNIQUES
study() {
  local name=$1 scene=$2 w=$3 h=$4 ref=$5 techs=$6
  echo "== $name ($scene, ${w}x$h; reference 2 x $REF_SPP spp of $ref) =="
  reference "$name" "$scene" "$w" "$h" "$ref"
  converge "$name" "$w" "$h" "$scene" -- --integrators "$techs"
}

have_data() {
  if [ -e "$DATA/$1" ]; then return 0; fi
  echo "skipping: $DATA/$1 is missing" >&2
  return 1
}

if [ "$what" = scenes ] || [ "$what" = all ]; then
  study cornell-box "$here/scenes/cornell-box.toml" 128 128 pt pt,lt,twoway,bdpt,cbdpt
  study cornell-box-dof "$here/scenes/cornell-box-dof.toml" 128 128 pt pt,lt,twoway,bdpt
  study cornell-box-hidden-light "$here/scenes/cornell-box-hidden-light.toml" 128 128 bdpt pt,lt,twoway,bdpt,cbdpt
  if have_data cornell-box/CornellBox-Original.obj; then
    study cornell-original "$here/tests/scenes/cornell-original-mitsuba.toml" 128 128 pt pt,lt,twoway,bdpt,cbdpt
    study cornell-sphere "$here/tests/scenes/cornell-sphere-mitsuba.toml" 128 128 bdpt pt,twoway,bdpt,cbdpt
  fi
  study courtyard "$here/scenes/courtyard.toml" 128 96 pt pt,twoway,bdpt
  study courtyard-portal "$here/scenes/courtyard-portal.toml" 128 96 pt pt,twoway,bdpt
  study spheres-map "$here/scenes/spheres-map.toml" 128 80 bdpt pt,twoway,bdpt,cbdpt
fi

if [ "$what" = settings ] || [ "$what" = all ]; then
  if have_data cornell-box/CornellBox-Original.obj; then
    box=$here/tests/scenes/cornell-original-mitsuba.toml
    reference cornell-original "$box" 128 128 pt
    echo "== max depth without roulette, and roulette at max depth 16 (CornellBox-Original) =="
    for n in depth roulette wave; do
      for f in 1 2; do cp "$DIR/cornell-original-ref-$f.exr" "$DIR/$n-ref-$f.exr"; done
    done
    converge depth 128 128 "$box" -- --vary max_depth=2,3,4,6,8,16 --rr-depth 0
    converge roulette 128 128 "$box" -- --max-depth 16 --vary rr_depth=0,2,3,5,8
    echo "== wave size and waves per worker (CornellBox-Original) =="
    converge wave 128 128 "$box" -- --vary wave_size=256,1024,4096,16384 --vary waves=1,2,4
  fi
  if have_data meshes/stanford-bunny.obj; then
    echo "== BVH build preset (bunny under the dome) =="
    reference bunny "$DATA/meshes/stanford-bunny.obj" 128 128 pt
    for f in 1 2; do cp "$DIR/bunny-ref-$f.exr" "$DIR/bvh-ref-$f.exr"; done
    converge bvh 128 128 "$DATA/meshes/stanford-bunny.obj" -- --vary bvh_build=fast,medium,slow
  fi
  echo "== the sun's share chosen by power or by contribution (courtyard) =="
  sed 's/^type = "sky".*/&\nsampling = "power"/' "$here/scenes/courtyard.toml" > "$here/scenes/.courtyard-power.toml"
  reference courtyard "$here/scenes/courtyard.toml" 128 96 pt
  for f in 1 2; do cp "$DIR/courtyard-ref-$f.exr" "$DIR/sun-share-ref-$f.exr"; done
  converge sun-share 128 96 "$here/scenes/courtyard.toml" "$here/scenes/.courtyard-power.toml" -- --integrators pt
  rm -f "$here/scenes/.courtyard-power.toml"
fi
