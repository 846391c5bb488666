#!/usr/bin/env bash
# Tandem's CPU tracer against Embree on the same rays, one thread, interleaved rounds: the table
# of docs/performance.md, "Against Embree called directly". Per round and ray file: `tandem
# trace`, then Embree 4 (embreex's library) and Embree 3 (Mitsuba's) called from C++ with single
# rays and eight-ray packets (scripts/embree-direct.sh), then embreex through Python
# (scripts/embree_bench.py). Prints one line per round and file (M rays per CPU-second) and the
# medians of Tandem's per-round ratios at the end.
#
#   pip install mitsuba==3.9.1 embreex numpy      # once; g++ is needed too
#   ROUNDS=5 COUNT=1000000 scripts/trace-vs-embree.sh
#
# Ray files go to $DIR (default /tmp/trace-vs-embree): coherent and incoherent rays for the bunny
# and the dragon, and the path tracer's own rays in the two Cornell boxes of the peers'
# benchmark, with every origin moved 1 mm along its direction (embreex and `rtcIntersect1` here
# start at t = 0; see scripts/city-bench.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
T=${TANDEM:-target/release/tandem}
DIR=${DIR:-/tmp/trace-vs-embree}
ROUNDS=${ROUNDS:-5}
COUNT=${COUNT:-1000000}
M=../shared/data/meshes
C=../shared/data/cornell-box
[ -x "$T" ] || { echo "trace-vs-embree.sh: build first (cargo build --release): $T" >&2; exit 2; }
[ -d "$M" ] && [ -d "$C" ] || { echo "trace-vs-embree.sh: the shared data is missing (../shared/data)" >&2; exit 2; }
mkdir -p "$DIR"

nudge() { # raw.bin out.bin: every origin moved 1 mm along its direction
  python3 -c "import numpy as np, sys; r = np.fromfile(sys.argv[1], '<f4').reshape(-1, 8).copy(); r[:, 0:3] += np.float32(1e-3) * r[:, 3:6]; r.tofile(sys.argv[2])" "$1" "$2"
}
for mesh in bunny dragon; do
  obj=$M/stanford-$mesh.obj; [ $mesh = dragon ] && obj=$M/stanford-dragon-200k.obj
  for kind in coherent incoherent; do
    [ -f "$DIR/$mesh-$kind.bin" ] || "$T" rays "$obj" --kind $kind --count "$COUNT" --out "$DIR/$mesh-$kind.bin" >/dev/null
  done
done
for box in sphere original; do
  if [ ! -f "$DIR/$box.bin" ]; then
    "$T" rays tests/scenes/cornell-$box-peers.toml --kind path --count "$COUNT" --out "$DIR/$box-raw.bin" >/dev/null
    nudge "$DIR/$box-raw.bin" "$DIR/$box.bin"
  fi
done

cases=(
  "$C/CornellBox-Sphere.obj sphere"
  "$C/CornellBox-Original.obj original"
  "$M/stanford-bunny.obj bunny-coherent"
  "$M/stanford-bunny.obj bunny-incoherent"
  "$M/stanford-dragon-200k.obj dragon-coherent"
  "$M/stanford-dragon-200k.obj dragon-incoherent"
)
cpu_rate() { grep '^median.*CPU-second' | awk '{print $2}'; }
out=$DIR/rounds.txt
: >"$out"
for round in $(seq 1 "$ROUNDS"); do
  for c in "${cases[@]}"; do
    set -- $c
    line="round $round $2 tandem $("$T" trace "$1" "$DIR/$2.bin" --threads 1 --repeat 5 2>&1 | cpu_rate)"
    for e in 4 3; do for p in 1 8; do
      line="$line embree${e}x$p $(EMBREE=$e scripts/embree-direct.sh "$1" "$DIR/$2.bin" --repeat 5 --packet $p | cpu_rate)"
    done; done
    line="$line embreex $(python3 scripts/embree_bench.py "$1" "$DIR/$2.bin" --threads 1 --repeat 5 2>&1 | cpu_rate)"
    echo "$line" | tee -a "$out"
  done
done
python3 - "$out" <<'EOF'
import collections, statistics, sys
ratios = collections.defaultdict(lambda: collections.defaultdict(list))
for line in open(sys.argv[1]):
    p = line.split()
    kv = dict(zip(p[3::2], map(float, p[4::2])))
    for k, v in kv.items():
        if k != "tandem" and v > 0:
            ratios[p[2]][k].append(kv["tandem"] / v)
print("Tandem / peer, M rays per CPU-second, median of the per-round ratios:")
for case, kv in ratios.items():
    print(f"  {case:18s} " + "  ".join(f"{k} {statistics.median(v):.2f}" for k, v in kv.items()))
EOF
