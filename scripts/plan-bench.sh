#!/usr/bin/env bash
# The render-plan benchmark (docs/accuracy.md, "Only the effects a scene calls for"): the
# Cornell box with five spheres (tests/scenes/effects/) rendered
#   1. with every effect on in the plan but hidden where no path meets it, against the plain
#      scene: what unused features cost (nothing, within noise, is the claim);
#   2. with one effect added at a time where paths do meet it, against the plain scene: what
#      each effect costs, with the share of vertices still shaded by the lane kernel;
#   3. with the lane kernels against the generic per-lane code for every vertex: what one
#      effect would cost if it switched the fast path off for the whole scene.
# Every table is one `tandem bench` run: its configurations alternate round by round and each
# row is the median of REPEAT rounds; compare rows within a table only (cost column: time per
# sample relative to its first row, per CPU-second of the process).
#
#   scripts/plan-bench.sh            # SPP=16 REPEAT=7 THREADS=0 (all cores) DIR=out/plan-bench
set -euo pipefail
cd "$(dirname "$0")/.."

SPP=${SPP:-16}
REPEAT=${REPEAT:-7}
THREADS=${THREADS:-0}
DIR=${DIR:-out/plan-bench}
TANDEM=${TANDEM:-target/release/tandem}
if [ ! -x "$TANDEM" ]; then
    cargo build --release -p tandem-cli
fi
mkdir -p "$DIR"
E=tests/scenes/effects
bench() {
    "$TANDEM" bench "$@" --spp "$SPP" --repeat "$REPEAT" --threads "$THREADS" --modes cpu
}

echo "== 1. effects no path meets (tests/render_plan.rs checks the images are bit-identical)"
bench $E/hidden-plain.toml $E/hidden-smooth.toml $E/hidden-all.toml | tee "$DIR/hidden.txt"
echo
echo "== 2. one effect that paths meet, against the plain spheres"
bench $E/visible-plain.toml $E/visible-glass.toml $E/visible-mirror.toml \
    $E/visible-glossy.toml $E/visible-conductor.toml $E/visible-texture.toml \
    $E/visible-smooth.toml $E/visible-sky.toml $E/visible-sky-portal.toml \
    $E/visible-map.toml | tee "$DIR/visible.txt"
echo
echo "== 3. lane kernels against the generic code for every vertex (same images)"
bench $E/visible-plain.toml $E/visible-glass.toml --shading lanes,generic | tee "$DIR/shading.txt"
echo
echo "tables in $DIR/ ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores)"
