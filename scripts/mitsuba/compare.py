#!/usr/bin/env python3
"""Compare a Tandem render of the Cornell box with the Mitsuba 3 reference.

    python3 compare.py TANDEM.exr [TANDEM2.exr ...] --ref tests/reference/cornell-original-mitsuba.json
        [--tandem-spp N] [--ref-exr /work/ref/cornell-original-mitsuba.exr] [--z-max 4.0]

The reference JSON holds the image mean and an 8x8 grid of 32x32-pixel block means (row-major from
the top-left) with their standard errors. Tandem's own noise enters the z-scores as follows:

  * two or more Tandem EXRs (independent seeds, same settings): their mean is compared; its
    standard error is the reference's times one factor, pooled over all blocks from the spread
    between the EXRs (per-block spreads from a few EXRs alone are too noisy for z-scores);
  * one EXR and --tandem-spp N: Tandem's standard error is taken as the reference's scaled by
    sqrt(ref_spp / N) (assumes a per-sample variance like Mitsuba's MIS path tracer);
  * one EXR alone: only the reference's error is used (the z-scores are then too large; a
    warning says so).

Prints the image mean ratio per channel, per-block z-scores and relative differences, and a
PASS/FAIL summary; the exit status is 0 on PASS, 1 on FAIL, 2 on bad input.

Threshold: a block channel fails when |z| > --z-max (default 4.0: with 192 block channels a
two-sided 1 % family-wise level under Sidak's correction is |z| > 4.05), and the image mean fails
when |z| > --z-max as well. Relative differences are shown for information.
"""

import argparse
import json
import math
import sys

import numpy as np


def read_exr(path):
    """Linear RGB float64 (H, W, 3) from an EXR, via Mitsuba's Bitmap (or OpenEXR if present)."""
    try:
        import mitsuba as mi

        mi.set_variant("scalar_rgb")
        bmp = mi.Bitmap(path)
        names = [f.name for f in bmp.struct_()]
        pf = mi.Bitmap.PixelFormat
        if bmp.pixel_format() not in (pf.RGB, pf.RGBA, pf.Y, pf.YA):
            raise ValueError(f"channels {names}: expected R, G, B (and A) or Y")
        arr = np.array(bmp, dtype=np.float64)
        if arr.ndim == 2:
            arr = arr[..., None]
        if arr.shape[2] == 1:
            arr = np.repeat(arr, 3, axis=2)
        return arr[..., :3]
    except ImportError:
        pass
    import Imath  # noqa: F401  (OpenEXR's companion module)
    import OpenEXR

    f = OpenEXR.InputFile(path)
    dw = f.header()["dataWindow"]
    w, h = dw.max.x - dw.min.x + 1, dw.max.y - dw.min.y + 1
    pt = Imath.PixelType(Imath.PixelType.FLOAT)
    chans = [np.frombuffer(f.channel(c, pt), dtype=np.float32).reshape(h, w) for c in "RGB"]
    return np.stack(chans, axis=-1).astype(np.float64)


def block_means(img, grid):
    h, w, _ = img.shape
    bh, bw = h // grid, w // grid
    return img[: bh * grid, : bw * grid].reshape(grid, bh, grid, bw, 3).mean(axis=(1, 3))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("tandem", nargs="+", help="Tandem EXR(s), 256x256 linear RGB")
    ap.add_argument("--ref", required=True, help="reference JSON")
    ap.add_argument("--ref-exr", help="reference EXR (optional: adds a per-pixel summary)")
    ap.add_argument("--tandem-spp", type=int, help="Tandem samples per pixel (one EXR case)")
    ap.add_argument("--z-max", type=float, default=4.0)
    ap.add_argument("--quiet", action="store_true", help="print only the summary")
    args = ap.parse_args()

    with open(args.ref) as f:
        ref = json.load(f)
    grid = ref["blocks"]["grid"]
    ref_blocks = np.array(ref["blocks"]["mean_rgb"])
    ref_blocks_se = np.array(ref["blocks"]["stderr_rgb"])
    ref_mean = np.array(ref["image_mean_rgb"])
    ref_mean_se = np.array(ref["image_mean_rgb_stderr"])
    ref_spp = ref["settings"]["spp"]
    w, h = ref["camera"]["width"], ref["camera"]["height"]

    imgs = []
    for p in args.tandem:
        try:
            img = read_exr(p)
        except Exception as e:  # noqa: BLE001
            print(f"error: cannot read {p}: {e}", file=sys.stderr)
            return 2
        if img.shape[:2] != (h, w):
            print(f"error: {p} is {img.shape[1]}x{img.shape[0]}, expected {w}x{h}", file=sys.stderr)
            return 2
        bad = ~np.isfinite(img)
        if bad.any():
            print(f"error: {p} has {int(bad.sum())} non-finite values", file=sys.stderr)
            return 2
        imgs.append(img)
    imgs = np.stack(imgs)
    k = imgs.shape[0]
    t_img = imgs.mean(axis=0)
    t_blocks_each = np.stack([block_means(im, grid) for im in imgs])
    t_blocks = t_blocks_each.mean(axis=0)
    t_mean_each = imgs.mean(axis=(1, 2))
    t_mean = t_mean_each.mean(axis=0)

    if k >= 2:
        # The spread of k renders gives each block's error with only k - 1 degrees of freedom
        # (heavy-tailed z-scores for small k), so pool it: one variance ratio between Tandem's
        # block errors and the reference's, averaged over all block channels (E[s^2] = sigma^2,
        # so the mean of the squared ratios is unbiased), then scale the reference's errors.
        raw = t_blocks_each.std(axis=0, ddof=1) / math.sqrt(k)
        use = ref_blocks_se > 0
        f2 = float(np.mean((raw[use] / ref_blocks_se[use]) ** 2))
        f = math.sqrt(f2)
        t_blocks_se = ref_blocks_se * f
        t_mean_se = ref_mean_se * f
        how = (f"Tandem error pooled from the spread of {k} renders: reference error x {f:.3f}"
               f" (equivalent to {ref_spp / f2:.0f} reference spp)")
    elif args.tandem_spp:
        s = math.sqrt(ref_spp / args.tandem_spp)
        t_blocks_se = ref_blocks_se * s
        t_mean_se = ref_mean_se * s
        how = f"Tandem error = reference error x sqrt({ref_spp}/{args.tandem_spp})"
    else:
        t_blocks_se = np.zeros_like(ref_blocks_se)
        t_mean_se = np.zeros_like(ref_mean_se)
        how = "WARNING: Tandem's own noise ignored (give --tandem-spp or several EXRs)"

    se = np.sqrt(ref_blocks_se**2 + t_blocks_se**2)
    se_floor = 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (t_blocks - ref_blocks) / np.maximum(se, se_floor)
        rel = np.where(np.abs(ref_blocks) > 1e-9, t_blocks / ref_blocks - 1.0, np.nan)
    # Blocks where both are exactly zero (no light can reach) have z = 0.
    z = np.where((se <= se_floor) & (np.abs(t_blocks - ref_blocks) <= 1e-12), 0.0, z)
    mean_se = np.sqrt(ref_mean_se**2 + t_mean_se**2)
    mean_z = (t_mean - ref_mean) / mean_se
    ratio = t_mean / ref_mean

    print(f"reference: {args.ref} ({ref_spp} spp, Mitsuba {ref.get('mitsuba_version')}, "
          f"max_depth={ref['settings']['max_depth']}, rr_depth={ref['settings']['rr_depth']})")
    print(f"tandem:    {', '.join(args.tandem)}")
    print(f"errors:    {how}")
    print()
    print("image mean RGB   tandem", np.round(t_mean, 6), " reference", np.round(ref_mean, 6))
    print("ratio tandem/ref per channel", np.round(ratio, 5), " z", np.round(mean_z, 2))

    if not args.quiet:
        for c, name in enumerate("RGB"):
            print(f"\nblock z-scores, channel {name} (rows top to bottom)")
            for r in range(grid):
                print("  " + " ".join(f"{z[r, col, c]:6.2f}" for col in range(grid)))
            print(f"block relative difference tandem/ref - 1, channel {name} (%)")
            for r in range(grid):
                print("  " + " ".join(f"{100 * rel[r, col, c]:6.2f}" for col in range(grid)))

    if args.ref_exr:
        r_img = read_exr(args.ref_exr)
        d = t_img - r_img
        print("\nper-pixel: mean |tandem - ref| RGB", np.round(np.abs(d).mean(axis=(0, 1)), 6),
              " max |diff|", np.round(np.abs(d).max(axis=(0, 1)), 4))
        se_path = args.ref_exr.replace(".exr", "-stderr.exr")
        try:
            r_se = read_exr(se_path)
            if k == 1 and args.tandem_spp:
                pse = np.sqrt(r_se**2 * (1 + ref_spp / args.tandem_spp))
                zp = d / np.maximum(pse, 1e-9)
                print("per-pixel z: fraction |z|>3 per channel",
                      np.round((np.abs(zp) > 3).mean(axis=(0, 1)), 5),
                      "(about 0.0027 expected for Gaussian noise; bright fireflies inflate it)")
        except Exception:  # noqa: BLE001
            pass

    n = z.size
    nfail = int((np.abs(z) > args.z_max).sum())
    worst = np.unravel_index(np.argmax(np.abs(z)), z.shape)
    mean_ok = bool(np.all(np.abs(mean_z) <= args.z_max))
    ok = nfail == 0 and mean_ok
    print()
    print(f"blocks: {n - nfail}/{n} block channels within |z| <= {args.z_max}; worst z = "
          f"{z[worst]:.2f} at row {worst[0]}, col {worst[1]}, channel {'RGB'[worst[2]]} "
          f"(rel diff {100 * rel[worst]:.2f} %)")
    print(f"image mean: {'ok' if mean_ok else 'OFF'} (|z| = {np.round(np.abs(mean_z), 2)})")
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
