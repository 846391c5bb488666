#!/usr/bin/env python3
"""Trace a Tandem ray file with Embree 4 (through the `embreex` bindings) and report rays/s.

    pip install embreex numpy
    python3 scripts/embree_bench.py MESH.obj RAYS.bin [MORE.bin ...] [--threads 2] [--repeat 5] [--hits OUT.bin]

Reads the same inputs as `tandem trace`: an OBJ mesh (positions only; polygons fan-triangulated
in file order, like tobj's `triangulate`, so triangle indices match) and a ray file of 8
little-endian f32 per ray (origin xyz, direction xyz, tmin, tmax). Optionally writes hits in
Tandem's hit format (per ray an i32 triangle index, -1 for a miss, and an f32 t, +inf for a
miss), so `scripts/embree_bench.py ... --hits a.bin` and `tandem trace ... --hits b.bin` can be
compared.

Embree runs in robust mode (`RTC_SCENE_FLAG_ROBUST`, `EmbreeScene(robust=True)`). embreex's
`EmbreeScene.run` loops over the rays calling `rtcIntersect1` per ray in compiled code with the
GIL released, so threading is done here: the rays are split into `--threads` contiguous
slices traced by that many Python threads at once (each calling `run` on its slice). Embree's
own TBB threads are used only for the build. embreex's `run` takes no `tmin`: Embree starts at
tnear = 0, so rays with tmin != 0 are rejected; `tmax` is passed as `dists`.
"""

import argparse
import statistics
import sys
import threading
import time

import numpy as np

try:
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh
except ImportError:  # pragma: no cover - a setup error, told plainly
    sys.exit("embreex is not installed: pip install embreex numpy")


def load_obj(path):
    """Triangle vertex positions (T, 3, 3) float32 in file order; fan triangulation."""
    verts = []
    tris = []
    with open(path, "r", encoding="utf-8", errors="replace") as f:
        for lineno, line in enumerate(f, 1):
            # Tokens may be separated by tabs (McGuire's Cornell boxes use "v\t...").
            parts = line.split()
            if not parts:
                continue
            if parts[0] == "v":
                verts.append((float(parts[1]), float(parts[2]), float(parts[3])))
            elif parts[0] == "f":
                idx = []
                for tok in parts[1:]:
                    i = int(tok.split("/")[0])
                    idx.append(i - 1 if i > 0 else len(verts) + i)
                if len(idx) < 3:
                    sys.exit(f"{path}:{lineno}: face with fewer than 3 vertices")
                for k in range(1, len(idx) - 1):
                    tris.append((idx[0], idx[k], idx[k + 1]))
    v = np.asarray(verts, dtype=np.float32)
    t = np.asarray(tris, dtype=np.int64)
    if t.size and (t.max() >= len(v) or t.min() < 0):
        sys.exit(f"{path}: face index out of range")
    return v[t]


def resident_mib():
    """(VmRSS, VmHWM) of this process in MiB from /proc/self/status, or (None, None)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            fields = dict(line.split(":", 1) for line in f if ":" in line)
        return tuple(int(fields[k].split()[0]) / 1024 for k in ("VmRSS", "VmHWM"))
    except (OSError, KeyError, ValueError):
        return (None, None)


def load_rays(path):
    raw = np.fromfile(path, dtype="<f4")
    if raw.size % 8:
        sys.exit(f"{path}: size {raw.size * 4} bytes is not a multiple of 32 bytes per ray")
    rays = raw.reshape(-1, 8)
    return rays


def prepare(path):
    """Origins, directions and tmax of a ray file, as embreex wants them."""
    rays = load_rays(path)
    if np.any(rays[:, 6] != 0.0):
        sys.exit(f"{path}: embreex cannot set tmin; every tmin must be 0")
    origins = np.ascontiguousarray(rays[:, 0:3])
    dirs = np.ascontiguousarray(rays[:, 3:6])
    tmax = np.ascontiguousarray(np.minimum(rays[:, 7], np.float32(1e37)))
    return origins, dirs, tmax


def trace(scene, path, origins, dirs, tmax, args, hits_path):
    """Traces one ray file `args.repeat` times in `args.threads` threads; prints the rates."""
    n = len(origins)
    bounds = np.linspace(0, n, args.threads + 1).astype(int)
    prim = np.empty(n, dtype=np.int32)
    tfar = np.empty(n, dtype=np.float32)

    def work(lo, hi, out):
        out[lo] = scene.run(origins[lo:hi], dirs[lo:hi], dists=tmax[lo:hi].copy(), output=1)

    rates = []
    cpu_rates = []
    for _ in range(args.repeat):
        results = {}
        threads = [
            threading.Thread(target=work, args=(bounds[i], bounds[i + 1], results))
            for i in range(args.threads)
        ]
        t0 = time.perf_counter()
        c0 = time.process_time()
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        rates.append(n / (time.perf_counter() - t0))
        cpu_rates.append(n / max(time.process_time() - c0, 1e-9))
        for i in range(args.threads):
            lo, hi = bounds[i], bounds[i + 1]
            r = results[lo]
            prim[lo:hi] = r["primID"]
            tfar[lo:hi] = r["tfar"]
    hit = prim >= 0
    print(
        f"rays {path}: {n} rays, {int(hit.sum())} hit ({100.0 * hit.mean():.1f} %), "
        f"{args.threads} threads, closest hit"
    )
    print(
        f"median {statistics.median(rates) / 1e6:.2f} Mrays/s over {args.repeat} runs "
        f"(runs: {' '.join(f'{r / 1e6:.2f}' for r in rates)})"
    )
    print(
        f"median {statistics.median(cpu_rates) / 1e6:.2f} Mrays per CPU-second "
        "(all threads' CPU time; less sensitive to a busy machine)"
    )
    if hits_path:
        out = np.empty(n, dtype=[("prim", "<i4"), ("t", "<f4")])
        out["prim"] = np.where(hit, prim, -1)
        out["t"] = np.where(hit, tfar, np.float32(np.inf))
        out.tofile(hits_path)
        print(f"hits written to {hits_path}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mesh")
    ap.add_argument("rays", nargs="+", help="one or more ray files, traced after one build")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--hits", help="write hits in Tandem's hit format (of the first ray file)")
    args = ap.parse_args()

    t0 = time.perf_counter()
    tris = load_obj(args.mesh)
    load = time.perf_counter() - t0
    files = [(path, prepare(path)) for path in args.rays]
    first = files[0][1]

    rss_before, _ = resident_mib()
    start = time.perf_counter()
    scene = rtcore_scene.EmbreeScene(robust=True)
    TriangleMesh(scene, tris)
    # embreex commits lazily on the first run; trace one ray to time the build.
    scene.run(first[0][:1], first[1][:1], dists=first[2][:1].copy(), query="INTERSECT")
    build = time.perf_counter() - start
    print(f"mesh {args.mesh}: {len(tris)} triangles; Embree build (robust) {build * 1e3:.1f} ms")
    print(f"OBJ read by this script in {load:.1f} s (pure Python, not Embree's time)")
    rss_after, hwm = resident_mib()
    if rss_before is not None:
        print(
            f"resident set {rss_after:.1f} MiB after the build, {rss_after - rss_before:.1f} MiB "
            f"more than before it ({(rss_after - rss_before) * 2**20 / max(len(tris), 1):.1f} B "
            f"per triangle: what Embree allocated, its BVH and any copy of the vertices); "
            f"peak {hwm:.1f} MiB"
        )
    for k, (path, (origins, dirs, tmax)) in enumerate(files):
        trace(scene, path, origins, dirs, tmax, args, args.hits if k == 0 else None)


if __name__ == "__main__":
    main()
