#!/usr/bin/env bash
# Builds scripts/embree_direct.cpp and runs it with the given arguments: closest hits of a Tandem
# ray file traced by Embree from C++, one thread, no Python in the loop (docs/performance.md,
# "Against Embree called directly"). EMBREE=3 (default) links the Embree 3 that Mitsuba 3's PyPI
# package ships, the tracer of Mitsuba's renders; EMBREE=4 the Embree 4 of the PyPI package
# embreex (embree_bench.py's). Both use the Embree 3 headers Mitsuba ships. Needs g++.
#
#   pip install mitsuba==3.9.1 embreex     # once
#   [EMBREE=4] scripts/embree-direct.sh MESH.obj RAYS.bin [--packet 1|8] [--quality medium|high]
#                                       [--repeat N] [--hits FILE]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
embree=${EMBREE:-3}
mi=$(python3 -c 'import mitsuba, os; print(os.path.dirname(mitsuba.__file__))' 2>/dev/null) ||
  { echo "embree-direct.sh: Mitsuba is not installed (its Embree headers are used): pip install mitsuba==3.9.1" >&2; exit 2; }
case $embree in
  3) lib=$mi/libembree3.so; flags=() ;;
  4) ex=$(python3 -c 'import embreex, os; print(os.path.dirname(embreex.__file__))' 2>/dev/null) ||
       { echo "embree-direct.sh: embreex is not installed: pip install embreex" >&2; exit 2; }
     lib=$(ls "$ex"/../embreex.libs/libembree4-*.so.4 2>/dev/null | head -1); flags=(-DEMBREE4 -ldl) ;;
  *) echo "embree-direct.sh: EMBREE must be 3 or 4" >&2; exit 2 ;;
esac
[ -f "$lib" ] || { echo "embree-direct.sh: the Embree $embree library was not found ($lib)" >&2; exit 2; }
bin=${EMBREE_DIRECT_BIN:-/tmp/embree_direct$embree}
if [ ! -x "$bin" ] || [ "$here/embree_direct.cpp" -nt "$bin" ]; then
  inc=$mi/include
  if [ "$embree" = 4 ]; then
    # Mitsuba's headers put the API in `namespace mitsuba` (C++ names, as its library exports
    # them); embreex's library exports C names, so a copy without that namespace is used.
    inc=$(mktemp -d)
    cp -r "$mi/include/embree3" "$inc/"
    sed -i 's/^#define EMBREE_API_NAMESPACE$//' "$inc/embree3/rtcore_config.h"
  fi
  g++ -O2 -std=c++17 -o "$bin" "$here/embree_direct.cpp" -I"$inc" "${flags[@]}" "$lib" \
    -Wl,-rpath,"$(dirname "$lib")"
fi
exec "$bin" "$@"
