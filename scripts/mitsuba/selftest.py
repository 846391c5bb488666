#!/usr/bin/env python3
"""Checks that compare.py passes a correct image and fails wrong ones.

Renders fresh Mitsuba images (seeds not used by the reference) of the same scene and runs
compare.py on them against the reference JSON:

  correct, 1 EXR with --tandem-spp         -> must PASS
  correct, 4 EXRs (spread-based error)     -> must PASS
  the same image x 1.01                    -> must FAIL
  max_depth 7 instead of 8                 -> must FAIL
  mirrored left-right                      -> must FAIL

    python3 selftest.py OBJ REF_JSON [--spp 64] [--workdir /tmp/cornell-selftest]
"""

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np

import cornell

HERE = os.path.dirname(os.path.abspath(__file__))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("obj")
    ap.add_argument("ref")
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--workdir", default=None)
    args = ap.parse_args()
    wd = args.workdir or tempfile.mkdtemp(prefix="cornell-selftest-")
    os.makedirs(wd, exist_ok=True)

    mi = cornell.set_variant("llvm_ad_rgb")
    import json

    with open(args.ref) as f:
        ref = json.load(f)
    md, rr = ref["settings"]["max_depth"], ref["settings"]["rr_depth"]

    class A:
        obj = args.obj

    scene = cornell.load_scene(A, md, rr)
    scene7 = cornell.load_scene(A, md - 1, rr)

    def render(sc, seed):
        return np.array(mi.render(sc, spp=args.spp, seed=seed), dtype=np.float32)[..., :3]

    def save(img, name):
        p = os.path.join(wd, name)
        mi.Bitmap(np.ascontiguousarray(img, dtype=np.float32)).write(p)
        return p

    good = [save(render(scene, 900001 + i), f"good{i}.exr") for i in range(4)]
    img0 = np.array(mi.Bitmap(good[0]), dtype=np.float32)
    scaled = save(img0 * 1.01, "scaled.exr")
    mirrored = save(img0[:, ::-1], "mirrored.exr")
    depth7 = save(render(scene7, 900101), "depth7.exr")

    cases = [
        ("correct, one EXR", [good[0], "--tandem-spp", str(args.spp)], 0),
        ("correct, four EXRs", good, 0),
        ("scaled by 1.01", [scaled, "--tandem-spp", str(args.spp)], 1),
        (f"max_depth {md - 1}", [depth7, "--tandem-spp", str(args.spp)], 1),
        ("mirrored", [mirrored, "--tandem-spp", str(args.spp)], 1),
    ]
    bad = 0
    for name, cargs, want in cases:
        r = subprocess.run(
            [sys.executable, os.path.join(HERE, "compare.py"), *cargs, "--ref", args.ref, "--quiet"],
            capture_output=True,
            text=True,
        )
        lines = [ln for ln in r.stdout.splitlines() if ln.strip()]
        summary = " | ".join(lines[-3:])
        ok = r.returncode == want
        bad += not ok
        print(f"{'ok ' if ok else 'BAD'} {name}: exit {r.returncode} (want {want}): {summary}")
    print(f"{len(cases) - bad} passed, {bad} failed")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
