#!/usr/bin/env python3
"""Mitsuba 3 reference renders and timings of McGuire's CornellBox-Original.obj.

Mitsuba's OBJ loader ignores MTL files, so this script parses the OBJ and MTL itself, splits the
triangles per material, writes one temporary triangle-only OBJ per material (positions only, no
vertex normals, so Mitsuba uses the geometric face normal (p1 - p0) x (p2 - p0)), and gives each
a `twosided` `diffuse` BSDF with reflectance = Kd; materials with a non-zero Ke also get an
`area` emitter with radiance = Ke (one-sided: emission leaves the side the geometric normal
points to, Tandem's convention).

Sub-commands:

  render   high-sample reference: K independent passes (different seeds), written as an EXR
           (the mean of all passes) and a compact JSON (image mean, 8x8 block means, their
           standard errors from the spread between passes).
  bench    samples per second of the current variant (llvm_ad_rgb by default).
  check    prints the scene bounds, the light's face normal and the image orientation check.
  merge-bench  embeds a bench JSON into a reference JSON as "samples_per_second".

Run `python3 cornell.py -h` for the options. Needs DRJIT_LIBLLVM_PATH (see README.md).
"""

import argparse
import datetime
import json
import os
import platform
import statistics
import sys
import tempfile
import time

import numpy as np

# Camera shared with Tandem (see README.md); the lead renders Tandem with exactly this camera.
CAMERA = {
    "type": "pinhole",
    "position": [0.0, 1.0, 3.9],
    "target": [0.0, 1.0, 0.0],
    "up": [0.0, 1.0, 0.0],
    "fov_y_degrees": 40.0,
    "fov_axis": "y",
    "width": 256,
    "height": 256,
}

GRID = 8  # blocks per side; 256 / 8 = 32-pixel blocks


# --------------------------------------------------------------------------------------------
# OBJ / MTL parsing (only what the McGuire files use: v, f, usemtl, mtllib; Kd, Ke)
# --------------------------------------------------------------------------------------------


def _strip(line):
    return line.split("#", 1)[0].strip()


def parse_mtl(path):
    """Returns {name: {"Kd": [r,g,b], "Ke": [r,g,b], "Ks": [r,g,b], "Ni": x, "illum": n}};
    unknown keys are ignored."""
    mats = {}
    cur = None
    with open(path) as f:
        for lineno, raw in enumerate(f, 1):
            line = _strip(raw)
            if not line:
                continue
            key, *rest = line.split()
            if key == "newmtl":
                cur = rest[0]
                mats[cur] = {
                    "Kd": [0.0, 0.0, 0.0],
                    "Ke": [0.0, 0.0, 0.0],
                    "Ks": [0.0, 0.0, 0.0],
                    "Ni": 1.5,
                    "illum": 2,
                }
            elif key == "Ni" and cur is not None and rest:
                mats[cur]["Ni"] = float(rest[0])
            elif key == "illum" and cur is not None and rest:
                mats[cur]["illum"] = int(rest[0])
            elif key in ("Kd", "Ke", "Ks"):
                if cur is None or len(rest) != 3:
                    raise ValueError(f"{path}:{lineno}: expected '{key} r g b' inside a newmtl")
                mats[cur][key] = [float(x) for x in rest]
    return mats


def parse_obj(path):
    """Returns (positions (N,3) float64, {material: [(i0,i1,i2), ...]}, mtllib path or None).

    Polygons are fan-triangulated from their first vertex: (0,1,2), (0,2,3), ... (what tobj does),
    keeping the file's winding.
    """
    positions = []
    tris = {}
    mtllib = None
    cur = None
    with open(path) as f:
        for lineno, raw in enumerate(f, 1):
            line = _strip(raw)
            if not line:
                continue
            key, *rest = line.split()
            if key == "v":
                positions.append([float(x) for x in rest[:3]])
            elif key == "f":
                idx = []
                for tok in rest:
                    i = int(tok.split("/")[0])
                    i = i - 1 if i > 0 else len(positions) + i
                    if not 0 <= i < len(positions):
                        raise ValueError(f"{path}:{lineno}: vertex index {tok} out of range")
                    idx.append(i)
                if len(idx) < 3:
                    raise ValueError(f"{path}:{lineno}: face with fewer than 3 vertices")
                if cur is None:
                    raise ValueError(f"{path}:{lineno}: face before any usemtl")
                for k in range(1, len(idx) - 1):
                    tris.setdefault(cur, []).append((idx[0], idx[k], idx[k + 1]))
            elif key == "usemtl":
                cur = rest[0]
            elif key == "mtllib":
                mtllib = os.path.join(os.path.dirname(path), rest[0])
    return np.array(positions, dtype=np.float64), tris, mtllib


def face_normal(p, tri):
    a, b, c = (p[i] for i in tri)
    return np.cross(b - a, c - a)


# --------------------------------------------------------------------------------------------
# Scene
# --------------------------------------------------------------------------------------------


def write_material_objs(obj_path, outdir):
    """Writes one triangle-only OBJ (positions, no normals) per material into outdir.

    Returns [(material name, obj file, MTL entry, triangle count)].
    """
    pos, tris, mtllib = parse_obj(obj_path)
    if mtllib is None:
        raise ValueError(f"{obj_path}: no mtllib")
    mats = parse_mtl(mtllib)
    out = []
    for name, tlist in tris.items():
        if name not in mats:
            raise ValueError(f"{obj_path}: material {name} not in {mtllib}")
        used = sorted({i for t in tlist for i in t})
        remap = {old: new for new, old in enumerate(used)}
        fn = os.path.join(outdir, f"{name}.obj")
        with open(fn, "w") as f:
            for i in used:
                f.write("v {:.9g} {:.9g} {:.9g}\n".format(*pos[i]))
            for t in tlist:
                f.write("f {} {} {}\n".format(*(remap[i] + 1 for i in t)))
        out.append((name, fn, mats[name], len(tlist)))
    return out


def bsdf_dict(mtl, glass_ior=None):
    """Tandem's MTL mapping (docs/scene-format.md) in Mitsuba terms: illum 3, 5, 8 a perfect
    mirror of reflectance Ks (1 where Ks is zero); illum 4, 6, 7, 9 a smooth dielectric of index
    Ni (or `glass_ior` where given, as a Tandem `[materials.NAME] ior` override); everything else
    a two-sided diffuse of reflectance Kd (the Cornell boxes have no glossy Ks on other
    models)."""
    illum = mtl["illum"]
    if illum in (3, 5, 8):
        ks = mtl["Ks"] if any(x > 0 for x in mtl["Ks"]) else [1.0, 1.0, 1.0]
        return {
            "type": "conductor",
            "material": "none",
            "specular_reflectance": {"type": "rgb", "value": ks},
        }
    if illum in (4, 6, 7, 9):
        ior = mtl["Ni"] if glass_ior is None else glass_ior
        return {"type": "dielectric", "int_ior": ior, "ext_ior": 1.0}
    return {
        "type": "twosided",
        "material": {"type": "diffuse", "reflectance": {"type": "rgb", "value": mtl["Kd"]}},
    }


def scene_dict(mi, obj_path, tmpdir, max_depth=8, rr_depth=100, camera=CAMERA, glass_ior=None):
    """The Mitsuba scene dictionary (call after mi.set_variant)."""
    T = mi.ScalarTransform4f
    d = {
        "type": "scene",
        "integrator": {
            "type": "path",
            "max_depth": max_depth,
            "rr_depth": rr_depth,
            "hide_emitters": False,
        },
        "sensor": {
            "type": "perspective",
            "fov": camera["fov_y_degrees"],
            "fov_axis": camera["fov_axis"],
            "to_world": T().look_at(
                origin=camera["position"], target=camera["target"], up=camera["up"]
            ),
            "film": {
                "type": "hdrfilm",
                "width": camera["width"],
                "height": camera["height"],
                "rfilter": {"type": "box"},
                "pixel_format": "rgb",
                "component_format": "float32",
            },
            "sampler": {"type": "independent", "sample_count": 1},
        },
    }
    for name, fn, mtl, _ in write_material_objs(obj_path, tmpdir):
        ke = mtl["Ke"]
        shape = {
            "type": "obj",
            "filename": fn,
            "face_normals": True,  # never interpolate normals: flat, geometric normal
            "bsdf": bsdf_dict(mtl, glass_ior),
        }
        if any(x > 0 for x in ke):
            shape["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": ke}}
        d[f"shape_{name}"] = shape
    return d


def add_camera_arguments(p):
    """--fov, --size and --glass-ior, which `camera_of` and `bsdf_dict` read (also used by
    ../luxcore/cornell.py)."""
    p.add_argument(
        "--fov",
        type=float,
        default=CAMERA["fov_y_degrees"],
        help="vertical field of view, degrees (the peers' convention of issue 12: 39.3077)",
    )
    p.add_argument("--size", type=int, default=CAMERA["width"], help="image width = height")
    p.add_argument(
        "--glass-ior",
        type=float,
        help="index of refraction of every dielectric (default: the MTL's Ni; issue 12: 1.5)",
    )


def camera_of(args):
    """CAMERA with the command line's field of view and image size."""
    return dict(CAMERA, fov_y_degrees=args.fov, width=args.size, height=args.size)


def load_scene(args, max_depth, rr_depth):
    import mitsuba as mi

    tmp = tempfile.mkdtemp(prefix="cornell-mi-")
    d = scene_dict(
        mi,
        args.obj,
        tmp,
        max_depth=max_depth,
        rr_depth=rr_depth,
        camera=camera_of(args),
        glass_ior=args.glass_ior,
    )
    return mi.load_dict(d)


def set_variant(name):
    if "DRJIT_LIBLLVM_PATH" not in os.environ and name.startswith("llvm"):
        for cand in (
            "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1",
            "/usr/lib/x86_64-linux-gnu/libLLVM-19.so",
        ):
            if os.path.exists(cand):
                os.environ["DRJIT_LIBLLVM_PATH"] = cand
                break
    import mitsuba as mi

    mi.set_variant(name)
    return mi


# --------------------------------------------------------------------------------------------
# Statistics
# --------------------------------------------------------------------------------------------


def block_means(img, grid=GRID):
    """(grid, grid, 3) means of square blocks, row-major from the top-left."""
    h, w, c = img.shape
    bh, bw = h // grid, w // grid
    return img[: bh * grid, : bw * grid, :3].reshape(grid, bh, grid, bw, 3).mean(axis=(1, 3))


def render_passes(mi, scene, passes, spp, seed0, progress=True):
    """Renders `passes` independent images of `spp` each; returns a (passes, H, W, 3) array."""
    imgs = []
    t0 = time.time()
    for k in range(passes):
        img = np.array(mi.render(scene, spp=spp, seed=seed0 + k), dtype=np.float64)[..., :3]
        imgs.append(img)
        if progress:
            el = time.time() - t0
            print(f"  pass {k + 1}/{passes}: {el:.1f} s elapsed", file=sys.stderr, flush=True)
    return np.stack(imgs)


# --------------------------------------------------------------------------------------------
# Commands
# --------------------------------------------------------------------------------------------


def cmd_check(args):
    mi = set_variant(args.variant)
    pos, tris, mtllib = parse_obj(args.obj)
    mats = parse_mtl(mtllib)
    print("bounds min", pos.min(axis=0), "max", pos.max(axis=0))
    for name, tl in tris.items():
        ns = [face_normal(pos, t) for t in tl]
        ns = [n / np.linalg.norm(n) for n in ns]
        print(f"{name:10s} {len(tl):2d} tris Kd={mats[name]['Kd']} Ke={mats[name]['Ke']}")
        if any(x > 0 for x in mats[name]["Ke"]):
            for t, n in zip(tl, ns):
                print(f"   emitter triangle {t}: unit (p1-p0)x(p2-p0) = {np.round(n, 6)}")
    # Ask Mitsuba itself which side of the light emits: shoot rays up and down at it.
    scene = load_scene(args, 8, 100)
    for origin, d in (([0.0, 1.5, 0.0], [0.0, 1.0, 0.0]), ([0.0, 1.985, 0.0], [0.0, -1.0, 0.0])):
        ray = mi.Ray3f(mi.Point3f(*origin), mi.Vector3f(*d))
        si = scene.ray_intersect(ray)
        em = si.emitter(scene)
        le = em.eval(si) if em is not None else None
        print(
            f"ray from {origin} dir {d}: hit t={si.t[0]:.4f} n={np.array(si.n).ravel()} "
            f"emitted={np.array(le).ravel() if le is not None else None}"
        )
    img = np.array(mi.render(scene, spp=16, seed=0))[..., :3]
    left, right = img[:, :32].mean(axis=(0, 1)), img[:, -32:].mean(axis=(0, 1))
    top, bottom = img[:32].mean(axis=(0, 1)), img[-32:].mean(axis=(0, 1))
    print("left 32 columns mean RGB", left, "(red wall expected: R >> G)")
    print("right 32 columns mean RGB", right, "(green wall expected: G >> R)")
    print("top 32 rows mean", top, " bottom 32 rows mean", bottom)
    if args.out:
        mi.Bitmap(img.astype(np.float32)).write(args.out)


def cmd_render(args):
    mi = set_variant(args.variant)
    scene = load_scene(args, args.max_depth, args.rr_depth)
    print(
        f"rendering {args.passes} passes x {args.spp} spp, max_depth={args.max_depth}, "
        f"rr_depth={args.rr_depth}",
        file=sys.stderr,
    )
    t0 = time.time()
    imgs = render_passes(mi, scene, args.passes, args.spp, args.seed)
    seconds = time.time() - t0
    mean_img = imgs.mean(axis=0)
    k = imgs.shape[0]
    # Standard error of the K-pass mean, per block and for the whole image, from the spread of
    # the independent passes.
    per_pass_blocks = np.stack([block_means(im) for im in imgs])  # (K, 8, 8, 3)
    blocks = per_pass_blocks.mean(axis=0)
    blocks_se = per_pass_blocks.std(axis=0, ddof=1) / np.sqrt(k)
    per_pass_mean = imgs.mean(axis=(1, 2))  # (K, 3)
    img_mean = per_pass_mean.mean(axis=0)
    img_se = per_pass_mean.std(axis=0, ddof=1) / np.sqrt(k)
    # Per-pixel standard error (of the K-pass mean), summarised.
    pix_se = imgs.std(axis=0, ddof=1) / np.sqrt(k)

    if args.exr:
        os.makedirs(os.path.dirname(os.path.abspath(args.exr)), exist_ok=True)
        mi.Bitmap(mean_img.astype(np.float32)).write(args.exr)
        se_path = args.exr.replace(".exr", "-stderr.exr")
        mi.Bitmap(pix_se.astype(np.float32)).write(se_path)
        print(f"wrote {args.exr} and {se_path}", file=sys.stderr)

    import drjit as dr

    ref = {
        "description": (
            "Mitsuba 3 reference of McGuire's CornellBox-Original.obj (see "
            "scripts/mitsuba/README.md): per-material split, twosided diffuse with "
            "reflectance = Kd (also on the light), one-sided area emitter radiance = Ke on the "
            "light, emitting toward -y (the side of (p1-p0)x(p2-p0)); no environment."
        ),
        "scene": os.path.basename(args.obj),
        "camera": camera_of(args),
        "glass_ior": args.glass_ior,
        "settings": {
            "variant": args.variant,
            "integrator": "path",
            "max_depth": args.max_depth,
            "max_depth_meaning": "maximum number of path segments (max_depth - 1 bounces)",
            "rr_depth": args.rr_depth,
            "hide_emitters": False,
            "film": "hdrfilm 256x256 rgb float32",
            "rfilter": "box",
            "sampler": "independent",
            "passes": k,
            "spp_per_pass": args.spp,
            "spp": k * args.spp,
            "seeds": [args.seed + i for i in range(k)],
        },
        "mitsuba_version": mi.__version__,
        "drjit_version": dr.__version__,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.platform()}",
        "render_seconds": round(seconds, 2),
        "image_mean_rgb": img_mean.tolist(),
        "image_mean_rgb_stderr": img_se.tolist(),
        "pixel_stderr_median_rgb": np.median(pix_se, axis=(0, 1)).tolist(),
        "blocks": {
            "grid": GRID,
            "block_pixels": 256 // GRID,
            "order": "row-major from the top-left; image row 0 is the top (+y)",
            "mean_rgb": blocks.tolist(),
            "stderr_rgb": blocks_se.tolist(),
            "stderr_method": (
                f"standard deviation of the block mean over {k} independent passes "
                f"(different seeds) / sqrt({k})"
            ),
        },
    }
    if args.samples_per_second_from:
        with open(args.samples_per_second_from) as f:
            ref["samples_per_second"] = json.load(f)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(ref, f, indent=1)
            f.write("\n")
        print(f"wrote {args.json}", file=sys.stderr)
    print("image mean RGB", img_mean, "+-", img_se)


def cmd_bench(args):
    mi = set_variant(args.variant)
    import drjit as dr

    scene = load_scene(args, args.max_depth, args.rr_depth)
    w = h = args.size
    res = {
        "variant": args.variant,
        "threads": dr.thread_count(),
        "max_depth": args.max_depth,
        "rr_depth": args.rr_depth,
        "resolution": [w, h],
        "uptime_before": os.popen("uptime").read().strip(),
        "runs": {},
    }
    for spp in args.spp:
        firsts, seconds, cpus = [], [], []
        for rep in range(args.repeats):
            times, cpu = [], []
            for i in range(2):  # the first call traces and compiles (or loads the cached kernel)
                c0 = time.process_time()  # CPU time of all of this process's threads
                t0 = time.perf_counter()
                img = mi.render(scene, spp=spp, seed=1000 * rep + i)
                np.array(img)  # force evaluation
                times.append(time.perf_counter() - t0)
                cpu.append(time.process_time() - c0)
            firsts.append(times[0])
            seconds.append(times[1])
            cpus.append(cpu[1])
            print(
                f"spp={spp} rep={rep}: first {times[0]:.3f} s, second {times[1]:.3f} s "
                f"(cpu {cpu[1]:.3f} s) -> {w * h * spp / times[1] / 1e6:.2f} M samples/s wall, "
                f"{w * h * spp / cpu[1] / 1e6:.2f} M samples per CPU-second",
                flush=True,
            )
        med = statistics.median(seconds)
        res["runs"][str(spp)] = {
            "first_call_seconds": firsts,
            "second_call_seconds": seconds,
            "second_call_cpu_seconds": cpus,
            "median_second_call_seconds": med,
            "samples_per_second_median": w * h * spp / med,
            "samples_per_second_first_call_median": w * h * spp / statistics.median(firsts),
            "samples_per_cpu_second_median": w * h * spp / statistics.median(cpus),
        }
    finish_bench(res, args.out)


def finish_bench(res, out):
    """Records the load after a bench in `res`, prints it as JSON and also writes it to `out`
    (when given)."""
    res["uptime_after"] = os.popen("uptime").read().strip()
    print(json.dumps(res, indent=1))
    if out:
        with open(out, "w") as f:
            json.dump(res, f, indent=1)
            f.write("\n")


def cmd_merge_bench(args):
    with open(args.ref) as f:
        ref = json.load(f)
    benches = []
    for b in args.bench:
        with open(b) as f:
            benches.append(json.load(f))
    summary = []
    for b in benches:
        for spp, r in b["runs"].items():
            line = (
                f"{b['uptime_before'].split('load average:')[-1].strip()} load; {spp} spp: "
                f"{r['samples_per_second_median'] / 1e6:.2f} M samples/s (median of "
                f"{len(r['second_call_seconds'])} second calls)"
            )
            if "samples_per_cpu_second_median" in r:
                line += f", {r['samples_per_cpu_second_median'] / 1e6:.2f} M per CPU-second"
            summary.append(line)
    ref["samples_per_second"] = {
        "summary": summary,
        "note": (
            "wall-clock samples/s = 256*256*spp / seconds of the second mi.render call in the "
            "process (the first traces and compiles); the machine (2 cores) was shared with "
            "other builds, the load averages before each run are given"
        ),
        "benches": benches,
    }
    with open(args.ref, "w") as f:
        json.dump(ref, f, indent=1)
        f.write("\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--variant", default="llvm_ad_rgb")
    sub = ap.add_subparsers(dest="cmd", required=True)

    def common(p):
        p.add_argument("obj", help="path to CornellBox-Original.obj")
        p.add_argument("--max-depth", type=int, default=8)
        p.add_argument("--rr-depth", type=int, default=100)
        add_camera_arguments(p)

    p = sub.add_parser("check")
    common(p)
    p.add_argument("--out", help="write a 16 spp preview EXR here")
    p.set_defaults(fn=cmd_check)

    p = sub.add_parser("render")
    common(p)
    p.add_argument("--passes", type=int, default=16)
    p.add_argument("--spp", type=int, default=256, help="samples per pixel per pass")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--exr")
    p.add_argument("--json")
    p.add_argument("--samples-per-second-from", help="bench JSON to embed")
    p.set_defaults(fn=cmd_render)

    p = sub.add_parser("bench")
    common(p)
    p.add_argument("--spp", type=int, nargs="+", default=[64, 256, 1024])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out")
    p.set_defaults(fn=cmd_bench)

    p = sub.add_parser("merge-bench", help="embed a bench JSON into a reference JSON")
    p.add_argument("ref")
    p.add_argument("bench", nargs="+")
    p.set_defaults(fn=cmd_merge_bench)

    args = ap.parse_args()
    args.fn(args)


if __name__ == "__main__":
    main()
