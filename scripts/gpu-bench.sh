#!/usr/bin/env bash
# GPU tracer measurements on a lent NVIDIA machine (no Rust toolchain there; see
# /work/shared/device/README.md). Two halves:
#
#   scripts/gpu-bench.sh prepare   # here: build, strip and bundle the binaries and meshes into
#                                  # target/gpu-bench/, and fetch the Vulkan loader into .gl/
#   scripts/gpu-bench.sh run       # there: install the loader, print the adapter, check
#                                  # agreement on a million rays, time the kernels, sweep the
#                                  # pipeline, then `tandem bench` if the CLI has it
#
# Agreement, kernel timing and the sweep run both node layouts (cwbvh, bvh2; a `layout` column
# in each table); the kernel step also times the dragon with its arrays split over several
# storage bindings (--max-binding-bytes), to price the split.
#
# Device call (one call, ~5-7 minutes with both layouts; the tables stream into $OUT, so a run
# cut off by the timeout still returns every step that finished):
#   run(command="bash scripts/gpu-bench.sh run", carry=[".gl", "target/gpu-bench"], timeout_s=480)
# Outputs go to $OUT (6 files); a short table is printed last.
#
# Also useful here on lavapipe: LAVAPIPE=1 scripts/gpu-bench.sh run  (small sizes, --software).
set -euo pipefail
cd "$(dirname "$0")/.."
BUNDLE=target/gpu-bench

prepare() {
    cargo build --release -p tandem-gpu --bin tandem-gpu-bench
    cargo build --release -p tandem-cli --bin tandem
    mkdir -p "$BUNDLE"
    cp target/release/tandem-gpu-bench "$BUNDLE/"
    strip "$BUNDLE/tandem-gpu-bench"
    if [ -x target/release/tandem ]; then
        cp target/release/tandem "$BUNDLE/" && strip "$BUNDLE/tandem"
    fi
    for m in stanford-bunny.obj stanford-dragon-200k.obj; do
        cp /work/shared/data/meshes/$m "$BUNDLE/$m"
    done
    mkdir -p .gl /tmp/amd64/partial
    local o='-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 -oDir::State::Lists=/tmp/amd64'
    if ! ls .gl/libvulkan1_*.deb >/dev/null 2>&1; then
        # shellcheck disable=SC2086
        apt-get $o update >/dev/null
        # shellcheck disable=SC2086
        (cd .gl && apt-get $o download libvulkan1)
    fi
    du -sh "$BUNDLE" .gl
}

run() {
    local out=${OUT:-/tmp/gpu-bench-out}
    mkdir -p "$out"
    local bin=$BUNDLE/tandem-gpu-bench
    local sw=() big=4194304 agree_rays=1000000 soups="sphere:100 sphere:10000 sphere:1000000 soup:1000000"
    if [ "${LAVAPIPE:-0}" = 1 ]; then
        export XDG_RUNTIME_DIR=${XDG_RUNTIME_DIR:-/tmp}
        sw=(--software) big=131072 agree_rays=200000 soups="sphere:100 sphere:10000"
    else
        for f in .gl/*.deb; do dpkg -x "$f" /; done
        ldconfig
        export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
        nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader || true
    fi
    local m=$BUNDLE

    echo "== adapters"
    "$bin" adapters | tee "$out/adapters.txt"
    if [ "${LAVAPIPE:-0}" != 1 ] && ! grep -q "hardware adapter available: true" "$out/adapters.txt"; then
        echo "FAILED: wgpu found no hardware adapter (only llvmpipe?)"; exit 1
    fi

    echo "== agreement (${agree_rays} random rays + hard cases per mesh, both layouts)"
    "$bin" agree "${sw[@]}" --layout both --rays "$agree_rays" "$m/stanford-bunny.obj" \
        "$m/stanford-dragon-200k.obj" 2>&1 | tee "$out/agree.txt" || echo "AGREEMENT FAILED (see agree.txt)"

    echo "== kernel rays/s (${big} rays per batch, one slot-sized dispatch, both layouts)"
    # shellcheck disable=SC2086
    "$bin" kernel "${sw[@]}" --layout both --rays "$big" --batch "$big" --reps 5 \
        $soups "$m/stanford-bunny.obj" "$m/stanford-dragon-200k.obj" 2>&1 | tee "$out/kernel.txt"
    echo "== kernel rays/s with the dragon's arrays split over bindings of at most 3 MB"
    "$bin" kernel "${sw[@]}" --layout both --rays "$big" --batch "$big" --reps 5 \
        --max-binding-bytes 3000000 "$m/stanford-dragon-200k.obj" 2>&1 | tee -a "$out/kernel.txt"

    echo "== round-trip latency"
    "$bin" latency "${sw[@]}" --reps 21 "$m/stanford-dragon-200k.obj" 2>&1 | tee "$out/latency.txt"

    echo "== pipeline sweep: batch size x slots (2 batches in flight per worker)"
    local sweep_rays=$((big * 4))
    "$bin" sweep "${sw[@]}" --layout both --rays "$sweep_rays" --workers 4 \
        --batches 16384,65536,262144,1048576 --slot-list 1,2,3,4 \
        "$m/stanford-dragon-200k.obj" 2>&1 | tee "$out/sweep.txt"

    if [ -x "$m/tandem" ] && "$m/tandem" bench --help 2>/dev/null | grep -- --gpu-layout >/dev/null; then
        echo "== tandem bench: Cornell box, cpu vs hybrid (cwbvh), then hybrid (bvh2)"
        { "$m/tandem" bench --modes cpu,hybrid --gpu-layout cwbvh scenes/cornell-box.toml &&
          "$m/tandem" bench --modes hybrid --gpu-layout bvh2 scenes/cornell-box.toml; } 2>&1 |
            tee "$out/tandem-bench.txt" || true
        # Issue 12: cbdpt against bdpt (and pt, twoway) in both modes. Hybrid renders the same
        # samples as CPU-only (tested bit for bit), so the error per sample is the CPU-only
        # one of docs/performance.md and equal-time error follows from these speeds.
        echo "== tandem bench: techniques, cpu vs hybrid"
        "$m/tandem" bench --modes cpu,hybrid --integrators pt,twoway,bdpt,cbdpt --spp 8 \
            scenes/cornell-box.toml scenes/cornell-box-hidden-light.toml 2>&1 |
            tee "$out/tandem-bench-techniques.txt" || true
    else
        echo "== tandem bench skipped: no bundled tandem with --gpu-layout (run prepare)"
    fi

    echo "== summary"
    grep -E "AGREEMENT|FAILED" "$out/agree.txt" || true
    grep -E "^\| " "$out/kernel.txt" | grep -E "incoherent|scene" || true
    grep -E "layout (cwbvh|bvh2):" "$out/kernel.txt" | sed 's/; adapter.*//' || true
}

case "${1:-}" in
    prepare) prepare ;;
    run) run ;;
    *) echo "usage: $0 prepare|run"; exit 2 ;;
esac
