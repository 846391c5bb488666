#!/usr/bin/env python3
"""LuxCoreRender renders and timings of McGuire's Cornell boxes, under the conventions of
scripts/mitsuba/cornell.py (the radiance Tandem and Mitsuba compute; see README.md here).

The OBJ/MTL parsing and the material mapping are those of the Mitsuba script, imported from
scripts/mitsuba/cornell.py: fan triangulation from each polygon's first vertex, one mesh per
material with positions only (flat: LuxCore uses the geometric normal (p1 - p0) x (p2 - p0)),
and `bsdf_dict`'s mapping translated to LuxCore materials: Mitsuba `conductor` (illum 3, 5, 8)
-> `mirror` kr = Ks (1 where Ks is 0), `dielectric` (illum 4, 6, 7, 9) -> `glass` kr = kt = 1,
interior index Ni or --glass-ior, exterior 1; `twosided diffuse` (everything else) -> `matte`
kd = Kd (LuxCore's matte is two-sided). A material with Ke != 0 also emits radiance Ke from the
front face (the side of the geometric normal) only, with no power or colour normalisation.

Camera: pinhole at (0, 1, 3.9) looking at (0, 1, 0), up (0, 1, 0), field of view --fov (LuxCore's
`fieldofview` spans the shorter image side; the image is square, so it is the vertical one),
--size x --size pixels, with the screen window lowered by one pixel to undo LuxCore's one-row
offset (see build_scene). Film: one-pixel box filter (LuxCore filter NONE, see README.md), no
tone mapping, no gamma; the EXR holds linear radiance (float32 RGB, row 0 at the top).

Sub-commands:

  render  renders until --spp samples per pixel (LuxCore's batch.haltspp), --passes times with
          seeds --seed, --seed + 1, ...; writes the mean as an EXR and prints a JSON summary
          (render seconds, spp, samples/s, image mean; with --json also the 8x8 block means
          and, for two or more passes, their standard errors, in the layout of the Mitsuba
          reference JSON, so scripts/mitsuba/compare.py accepts it as --ref).
  bench   samples per second: --repeats fresh sessions per --spp value, and their median.

Run `python3 cornell.py -h` (and `cornell.py render -h`) for the options.
"""

import argparse
import datetime
import importlib.util
import json
import os
import platform
import statistics
import struct
import sys
import time

# numpy must be imported before pyluxcore: the other way round the process aborts with
# "free(): invalid pointer" (pyluxcore 2.11.2 preloads TBB's malloc proxy).
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
MITSUBA_SCRIPT = os.path.join(HERE, "..", "mitsuba", "cornell.py")


def _load_mitsuba_helpers():
    """scripts/mitsuba/cornell.py as a module (it imports only numpy and the standard library at
    the top; Mitsuba itself is imported only inside its commands)."""
    spec = importlib.util.spec_from_file_location("mitsuba_cornell", MITSUBA_SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


mc = _load_mitsuba_helpers()
GRID = mc.GRID

ENGINES = ("BIDIRCPU", "PATHCPU")
SAMPLER = "RANDOM"  # independent uniform samples, like Mitsuba's `independent` sampler

_LOG = []  # LuxCore's log lines (printed to stderr with --verbose or on errors)


def import_pyluxcore(verbose=False):
    """Imports and initialises pyluxcore; its import banner ("Checking dynamic libs: ...") goes
    to stderr instead of stdout, and its log to _LOG (and stderr with verbose)."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        import pyluxcore
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)

    def log(msg):
        _LOG.append(msg)
        if verbose:
            print(msg, file=sys.stderr)

    pyluxcore.Init(log)
    return pyluxcore


# --------------------------------------------------------------------------------------------
# Scene and render configuration
# --------------------------------------------------------------------------------------------


def material_props(name, mtl, glass_ior=None):
    """LuxCore properties of one MTL material: the Mitsuba script's `bsdf_dict` mapping,
    translated, plus the emission of Ke (radiance, one-sided, unnormalised)."""
    b = mc.bsdf_dict(mtl, glass_ior)
    pre = f"scene.materials.{name}"
    if b["type"] == "conductor" and b.get("material") == "none":
        props = {".type": "mirror", ".kr": b["specular_reflectance"]["value"]}
    elif b["type"] == "dielectric":
        props = {
            ".type": "glass",
            ".kr": [1.0, 1.0, 1.0],
            ".kt": [1.0, 1.0, 1.0],
            ".interiorior": float(b["int_ior"]),
            ".exteriorior": float(b["ext_ior"]),
            ".cauchyb": 0.0,  # no dispersion
        }
    elif b["type"] == "twosided" and b["material"]["type"] == "diffuse":
        props = {".type": "matte", ".kd": b["material"]["reflectance"]["value"]}
    else:
        raise ValueError(f"material {name}: no LuxCore translation of {b}")
    ke = [float(x) for x in mtl["Ke"]]
    if any(x > 0 for x in ke):
        props.update(
            {
                # Radiance = emission * gain. With power = efficiency = 0 LuxCore applies no
                # power normalisation (normalizebycolor only acts together with a power), and
                # gain.normalizebycolor (default false) would divide by the colour's luminance.
                ".emission": ke,
                ".emission.gain": [1.0, 1.0, 1.0],
                ".emission.gain.normalizebycolor": False,
                ".emission.power": 0.0,
                ".emission.efficiency": 0.0,
                ".emission.normalizebycolor": False,
                ".emission.theta": 90.0,  # a full hemisphere around the front face
            }
        )
    return {pre + k: v for k, v in props.items()}


def build_scene(lux, obj_path, camera, glass_ior=None):
    """The LuxCore scene: camera, materials, one flat mesh per material (no environment)."""
    pos, tris, mtllib = mc.parse_obj(obj_path)
    if mtllib is None:
        raise ValueError(f"{obj_path}: no mtllib")
    mats = mc.parse_mtl(mtllib)
    if camera["width"] != camera["height"]:
        raise ValueError("only square images are supported (see the field of view)")
    # LuxCore's perspective camera maps film row y to raster row (height - y - 1) instead of
    # (height - y), which moves the image down by one pixel (the top row looks above the frame,
    # the bottom one is never seen). Lowering the screen window (default [-1, 1] x [-1, 1] for
    # a square image) by one pixel height, 2 / height, undoes that exactly; its size, and so the
    # field of view, are unchanged.
    dy = 2.0 / camera["height"]
    scene = lux.Scene()
    props = {
        "scene.camera.type": "perspective",
        "scene.camera.lookat.orig": [float(x) for x in camera["position"]],
        "scene.camera.lookat.target": [float(x) for x in camera["target"]],
        "scene.camera.up": [float(x) for x in camera["up"]],
        # LuxCore's field of view spans the shorter image side: for a square image that is the
        # vertical one, Mitsuba's fov_axis "y".
        "scene.camera.fieldofview": float(camera["fov_y_degrees"]),
        "scene.camera.screenwindow": [-1.0, 1.0, -1.0 - dy, 1.0 - dy],
        "scene.camera.lensradius": 0.0,  # pinhole
    }
    for name in tris:
        if name not in mats:
            raise ValueError(f"{obj_path}: material {name} not in {mtllib}")
        props.update(material_props(name, mats[name], glass_ior))
    scene.Parse(to_properties(lux, props))
    for name, tlist in tris.items():
        # Same split as write_material_objs: the material's vertices, renumbered, in file order.
        used = sorted({i for t in tlist for i in t})
        remap = {old: new for new, old in enumerate(used)}
        verts = [tuple(float(np.float32(c)) for c in pos[i]) for i in used]
        faces = [tuple(remap[i] for i in t) for t in tlist]
        # No normals, UVs, colours or alphas: flat shading with the geometric normal.
        scene.DefineMesh(f"mesh_{name}", verts, faces, None, None, None, None)
        scene.Parse(
            to_properties(
                lux,
                {
                    f"scene.objects.{name}.shape": f"mesh_{name}",
                    f"scene.objects.{name}.material": name,
                },
            )
        )
    return scene


def path_depths(engine, max_depth):
    """LuxCore depth settings for Mitsuba's max_depth (the maximum number of path segments).

    PATHCPU: path.pathdepth.total = max_depth bounds the segments exactly (emission is picked up
    at eye vertices 1..max_depth, next-event estimation at vertices 1..max_depth - 1).

    BIDIRCPU: an eye vertex at depth d (the d-th surface hit, 1 <= d <= path.maxdepth) adds
    emission (d segments), light sampling (d + 1) and connections to light vertices of depth k
    (1 <= k <= light.maxdepth: d + k + 1 segments); light vertices also connect to the camera
    (k + 1). LuxCore's MIS weights assume every technique is available, so the techniques of
    each length must all be there: eye max_depth and light max_depth - 1 are the smallest limits
    that sample every path of up to max_depth segments with all its techniques. Longer paths
    (up to 2 max_depth) then still get some of their techniques, with weights summing to less
    than one: see README.md.
    """
    if engine == "PATHCPU":
        return {
            "path.pathdepth.total": max_depth,
            "path.pathdepth.diffuse": max_depth,
            "path.pathdepth.glossy": max_depth,
            "path.pathdepth.specular": max_depth,
        }
    return {"path.maxdepth": max_depth, "light.maxdepth": max(1, max_depth - 1)}


def config_props(args, spp, seed):
    """Render configuration properties (engine, sampler, film, halt condition)."""
    props = {
        "renderengine.type": args.engine,
        "renderengine.seed": max(1, int(seed)),  # LuxCore's seeds start at 1
        "native.threads.count": args.threads,
        "sampler.type": SAMPLER,
        # No adaptive sampling (its default strength is 0.95): every pixel gets the same
        # number of samples, uniformly jittered inside it.
        "sampler.random.adaptive.strength": 0.0,
        "film.width": args.size,
        "film.height": args.size,
        # One-pixel box: each sample counts, with weight 1, only in the pixel it falls in.
        "film.filter.type": "NONE",
        # The RGB output is read raw; a NOP pipeline keeps LuxCore from tone mapping anything.
        "film.imagepipelines.0.0.type": "NOP",
        # Russian roulette starts at this depth; above the maximum depth = none. BIDIRCPU uses
        # the same property for the eye and the light path (it has no light.russianroulette.*).
        "path.russianroulette.depth": args.rr_depth,
        "path.clamping.variance.maxvalue": 0.0,  # no clamping
        "batch.haltspp": int(spp),
    }
    if args.engine == "PATHCPU":
        props["path.hybridbackforward.enable"] = False  # pure path tracing
        props["path.forceblackbackground.enable"] = False
    props.update(path_depths(args.engine, args.max_depth))
    return props


def to_properties(lux, d):
    props = lux.Properties()
    for k, v in d.items():
        props.Set(lux.Property(k, v))
    return props


# --------------------------------------------------------------------------------------------
# Rendering
# --------------------------------------------------------------------------------------------


def render_once(lux, scene, args, spp, seed):
    """One render session until `spp` samples per pixel. Returns (image (H, W, 3) float64 with
    row 0 at the top, timing dict).

    The halt condition is tested only when the session's statistics are updated, so this polls
    every --poll seconds; the threads stop right after the test fires, having rendered slightly
    more than `spp` samples per pixel (the actual count is returned). `seconds` is LuxCore's own
    render clock (the film's, started after the scene preprocessing, just before the render
    threads), read at the update that detected the halt.
    """
    config = lux.RenderConfig(to_properties(lux, config_props(args, spp, seed)), scene)
    session = lux.RenderSession(config)
    w = h = args.size
    t0 = time.perf_counter()
    session.Start()  # preprocesses the scene, then starts the render threads
    t_started = time.perf_counter()
    cpu0 = time.process_time()  # CPU time of all of the process's threads
    seconds = None
    while True:
        session.UpdateStats()  # runs the halt test
        stats = session.GetStats()
        if seconds is None and stats.Get("stats.renderengine.convergence").GetFloat() >= 1.0:
            seconds = stats.Get("stats.renderengine.time").GetFloat()
        if session.HasDone():
            break
        time.sleep(args.poll)
    cpu = time.process_time() - cpu0
    wall = time.perf_counter() - t0
    session.UpdateStats()
    samples = session.GetStats().Get("stats.renderengine.total.samplecount").GetFloat()
    buf = np.zeros(w * h * 3, dtype=np.float32)
    session.GetFilm().GetOutputFloat(lux.FilmOutputType.RGB, buf)
    session.Stop()
    # LuxCore's film buffer starts with the bottom row; flip it so row 0 is the top (+y), as in
    # Mitsuba's and Tandem's images. Columns are already left (-x) to right (+x).
    img = buf.reshape(h, w, 3)[::-1].astype(np.float64)
    if seconds is None:  # not expected (the threads stop only after our halt test fired)
        seconds = wall - (t_started - t0)
    return img, {
        "seconds": seconds,
        "samples": samples,
        "spp": samples / (w * h),
        "samples_per_second": samples / seconds,
        "cpu_seconds": cpu,
        "samples_per_cpu_second": samples / cpu if cpu > 0 else None,
        "start_seconds": t_started - t0,
        "wall_seconds": wall,
    }


def write_exr(path, img):
    """Writes (H, W, 3) linear RGB as an uncompressed scanline OpenEXR file of 32-bit floats
    (no EXR library needed; Mitsuba, OpenEXR and OpenImageIO read it)."""
    img = np.ascontiguousarray(img, dtype="<f4")
    h, w, _ = img.shape

    def attr(name, typ, data):
        return name.encode() + b"\0" + typ.encode() + b"\0" + struct.pack("<i", len(data)) + data

    # Channels in alphabetical order (B, G, R): FLOAT (2), not linear-perceptual, sampling 1x1.
    chlist = b"".join(c.encode() + b"\0" + struct.pack("<iB3xii", 2, 0, 1, 1) for c in "BGR")
    box = struct.pack("<iiii", 0, 0, w - 1, h - 1)
    header = b"".join(
        [
            struct.pack("<ii", 20000630, 2),  # magic, version 2 (single-part scanline)
            attr("channels", "chlist", chlist + b"\0"),
            attr("compression", "compression", b"\0"),  # NO_COMPRESSION
            attr("dataWindow", "box2i", box),
            attr("displayWindow", "box2i", box),
            attr("lineOrder", "lineOrder", b"\0"),  # INCREASING_Y: row 0 is the top
            attr("pixelAspectRatio", "float", struct.pack("<f", 1.0)),
            attr("screenWindowCenter", "v2f", struct.pack("<ff", 0.0, 0.0)),
            attr("screenWindowWidth", "float", struct.pack("<f", 1.0)),
            b"\0",
        ]
    )
    line_bytes = 3 * 4 * w
    first = len(header) + 8 * h  # after the offset table
    offsets = struct.pack(f"<{h}Q", *(first + y * (8 + line_bytes) for y in range(h)))
    with open(path, "wb") as f:
        f.write(header)
        f.write(offsets)
        for y in range(h):
            f.write(struct.pack("<ii", y, line_bytes))
            for c in (2, 1, 0):  # B, G, R
                f.write(img[y, :, c].tobytes())


# --------------------------------------------------------------------------------------------
# Commands
# --------------------------------------------------------------------------------------------


def settings_of(args, lux):
    return {
        "luxcore_version": lux.Version(),
        "engine": args.engine,
        "sampler": SAMPLER + " (adaptive strength 0)",
        "threads": args.threads,
        "filter": "NONE (one-pixel box, weight 1)",
        "max_depth": args.max_depth,
        "max_depth_meaning": "maximum number of path segments (max_depth - 1 bounces)",
        "luxcore_depths": path_depths(args.engine, args.max_depth),
        "rr_depth": args.rr_depth,
        "glass_ior": args.glass_ior,
    }


def cmd_render(args):
    lux = import_pyluxcore(args.verbose)
    scene = build_scene(lux, args.obj, mc.camera_of(args), args.glass_ior)
    imgs, runs = [], []
    for k in range(args.passes):
        img, run = render_once(lux, scene, args, args.spp, args.seed + k)
        imgs.append(img)
        runs.append(run)
        print(
            f"  pass {k + 1}/{args.passes}: seed {args.seed + k}, {run['spp']:.2f} spp in "
            f"{run['seconds']:.3f} s, {run['samples_per_second'] / 1e6:.3f} M samples/s",
            file=sys.stderr,
            flush=True,
        )
    imgs = np.stack(imgs)
    mean_img = imgs.mean(axis=0)
    if args.exr:
        os.makedirs(os.path.dirname(os.path.abspath(args.exr)), exist_ok=True)
        write_exr(args.exr, mean_img)
    seconds = sum(r["seconds"] for r in runs)
    samples = sum(r["samples"] for r in runs)
    summary = {
        "scene": os.path.basename(args.obj),
        "exr": args.exr,
        "seconds": round(seconds, 4),
        "spp": samples / (args.size * args.size),
        "spp_requested": args.spp * args.passes,
        "samples": samples,
        "samples_per_second": samples / seconds,
        "passes": args.passes,
        "seeds": [args.seed + k for k in range(args.passes)],
        "image_mean_rgb": mean_img.mean(axis=(0, 1)).tolist(),
        "runs": runs,
        "settings": settings_of(args, lux),
        "camera": mc.camera_of(args),
    }
    if args.json:
        with open(args.json, "w") as f:
            json.dump(reference_json(args, imgs, runs, summary), f, indent=1)
            f.write("\n")
    print(json.dumps(summary, indent=1))


def reference_json(args, imgs, runs, summary):
    """A JSON in the layout of the Mitsuba reference (image mean, 8x8 block means and, with two
    or more passes, their standard errors from the spread between passes)."""
    k = imgs.shape[0]
    per_pass_blocks = np.stack([mc.block_means(im, GRID) for im in imgs])
    per_pass_mean = imgs.mean(axis=(1, 2))

    def stderr(per_pass):  # standard error of the mean over passes (None for one pass)
        return (per_pass.std(axis=0, ddof=1) / np.sqrt(k)).tolist() if k > 1 else None

    return {
        "description": (
            "LuxCoreRender render of McGuire's Cornell box under the conventions of "
            "scripts/mitsuba/cornell.py (see scripts/luxcore/README.md)"
        ),
        "scene": summary["scene"],
        "camera": summary["camera"],
        "glass_ior": args.glass_ior,
        "settings": dict(
            summary["settings"],
            passes=k,
            spp_per_pass=args.spp,
            spp=summary["spp"],
            seeds=summary["seeds"],
        ),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.platform()}",
        "render_seconds": summary["seconds"],
        "samples_per_second": summary["samples_per_second"],
        "image_mean_rgb": per_pass_mean.mean(axis=0).tolist(),
        "image_mean_rgb_stderr": stderr(per_pass_mean),
        "blocks": {
            "grid": GRID,
            "block_pixels": args.size // GRID,
            "order": "row-major from the top-left; image row 0 is the top (+y)",
            "mean_rgb": per_pass_blocks.mean(axis=0).tolist(),
            "stderr_rgb": stderr(per_pass_blocks),
            "stderr_method": f"standard deviation over {k} passes / sqrt({k})",
        },
        "runs": runs,
    }


def cmd_bench(args):
    lux = import_pyluxcore(args.verbose)
    scene = build_scene(lux, args.obj, mc.camera_of(args), args.glass_ior)
    res = {
        "settings": settings_of(args, lux),
        "resolution": [args.size, args.size],
        "uptime_before": os.popen("uptime").read().strip(),
        "runs": {},
    }
    for spp in args.spp:
        runs = []
        for rep in range(args.repeats):
            _, run = render_once(lux, scene, args, spp, 1000 * rep + 1)
            runs.append(run)
            print(
                f"spp={spp} rep={rep}: {run['seconds']:.3f} s for {run['spp']:.2f} spp "
                f"(cpu {run['cpu_seconds']:.3f} s, start {run['start_seconds']:.3f} s) -> "
                f"{run['samples_per_second'] / 1e6:.3f} M samples/s, "
                f"{run['samples_per_cpu_second'] / 1e6:.3f} M samples per CPU-second",
                file=sys.stderr,
                flush=True,
            )
        rates = [r["samples_per_second"] for r in runs]
        res["runs"][str(spp)] = {
            "samples_per_second": rates,
            "samples_per_second_median": statistics.median(rates),
            "samples_per_cpu_second_median": statistics.median(
                r["samples_per_cpu_second"] for r in runs
            ),
            "runs": runs,
        }
        print(
            f"spp={spp}: median {statistics.median(rates) / 1e6:.3f} M samples/s",
            file=sys.stderr,
        )
    mc.finish_bench(res, args.out)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)

    def common(p):
        p.add_argument("obj", help="path to CornellBox-Original.obj or CornellBox-Sphere.obj")
        p.add_argument("--engine", choices=ENGINES, default="BIDIRCPU")
        p.add_argument("--threads", type=int, default=2, help="native.threads.count")
        p.add_argument(
            "--max-depth",
            type=int,
            default=8,
            help="maximum path segments, Mitsuba's max_depth (1 = directly visible emission)",
        )
        p.add_argument(
            "--rr-depth",
            type=int,
            default=100,
            help="depth where Russian roulette starts (above --max-depth: none)",
        )
        mc.add_camera_arguments(p)
        p.add_argument(
            "--poll",
            type=float,
            default=0.005,
            help="seconds between halt tests (the spp overshoot is about rate x poll)",
        )
        p.add_argument("--verbose", action="store_true", help="print LuxCore's log to stderr")

    p = sub.add_parser("render", help="render to an EXR, print a JSON summary")
    common(p)
    p.add_argument("--spp", type=int, default=256, help="samples per pixel per pass")
    p.add_argument("--passes", type=int, default=1, help="independent passes (seeds S, S+1, ...)")
    p.add_argument("--seed", type=int, default=1, help="LuxCore seed of the first pass (>= 1)")
    p.add_argument("--exr", help="output EXR (mean of the passes; linear float32 RGB)")
    p.add_argument("--json", help="also write a reference-style JSON (block means) here")
    p.set_defaults(fn=cmd_render)

    p = sub.add_parser("bench", help="samples per second")
    common(p)
    p.add_argument("--spp", type=int, nargs="+", default=[64, 256])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", help="also write the JSON here")
    p.set_defaults(fn=cmd_bench)

    args = ap.parse_args()
    if args.max_depth < 1:
        ap.error("--max-depth must be at least 1")
    if args.engine == "BIDIRCPU" and args.max_depth == 1:
        print(
            "warning: BIDIRCPU cannot render max_depth 1 exactly (light.maxdepth >= 1): paths "
            "of 2 and 3 segments are included in part",
            file=sys.stderr,
        )
    code = 0
    try:
        args.fn(args)
    except Exception:
        import traceback

        traceback.print_exc()
        print("\n".join(_LOG[-20:]), file=sys.stderr)
        code = 1
    # pyluxcore 2.11.2 crashes while the interpreter shuts down ("PyThreadState_Get: the
    # function must be called with the GIL held"), so leave without the usual finalisation.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    main()
