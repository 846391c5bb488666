#!/usr/bin/env bash
# The scale benchmark of issue 13: the generated city at several sizes, Tandem (Wide8) against
# Embree 4 (PyPI embreex, robust mode) on the same rays. Writes under $DIR (default /tmp/city);
# the OBJ of 10 million triangles is about 0.5 GB. Results: docs/performance.md.
#
#   scripts/city-bench.sh 1000000 3000000 10000000
set -euo pipefail
DIR=${DIR:-/tmp/city}
T=${TANDEM:-target/release/tandem}
THREADS=${THREADS:-2}
for n in "$@"; do
  d=$DIR/$n
  mkdir -p "$d"
  echo "== city, $n triangles =="
  /usr/bin/time -f "generate: %e s wall, max RSS %M KiB" "$T" generate city --triangles "$n" --out "$d"
  "$T" rays "$d/city.obj" --kind incoherent --count 1000000 --out "$d/random.bin"
  "$T" rays "$d/city.toml" --kind path --count 1000000 --out "$d/path-raw.bin"
  # Path rays start on surfaces (origins offset by pbrt's error bound, which is zero for a point
  # on the plane y = 0). embreex cannot set tnear, so Embree would report a hit at t = 0 on the
  # surface a ray leaves (13 % of these rays) and stop early; Tandem rejects t not provably
  # positive. Both get the same rays with every origin moved 1 mm along its direction.
  python3 -c "import numpy as np, sys; r = np.fromfile(sys.argv[1], '<f4').reshape(-1, 8).copy(); r[:, 0:3] += np.float32(1e-3) * r[:, 3:6]; r.tofile(sys.argv[2])" "$d/path-raw.bin" "$d/path.bin"
  for kind in path random; do
    echo "-- tandem, $kind rays"
    /usr/bin/time -f "tandem trace: %e s wall, max RSS %M KiB" \
      "$T" trace "$d/city.obj" "$d/$kind.bin" --threads "$THREADS" --repeat 5
  done
  echo "-- embree, path and random rays (one load and build)"
  /usr/bin/time -f "embree_bench: %e s wall, max RSS %M KiB" \
    python3 scripts/embree_bench.py "$d/city.obj" "$d/path.bin" "$d/random.bin" --threads "$THREADS" --repeat 5
done
