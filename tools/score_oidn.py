#!/usr/bin/env python3
"""Score Intel Open Image Denoise (OIDN 2.x, `pip install pyoidn openexr numpy`) on the
inputs `cargo xtask headroom --export DIR` or `cargo xtask reproduce-table1 --export-inputs DIR`
wrote, with dasr's own rMSE, so that every table can show OIDN beside dasr on identical data.

    python3 tools/score_oidn.py DIR [--out docs/results/headroom-oidn.csv] [--quality high]
                                    [--bias-variance docs/results/bias-variance-oidn.csv]

DIR holds one folder per test view: spp01.exr ... spp32.exr, those present (colour `R,G,B`, `albedo.*`,
`normal.*` and the other buffers, per-pixel means), reference.exr and view.json. OIDN gets
colour, albedo and normal with hdr=True, as its documentation asks for path-traced HDR
images. rMSE is dasr's (crates/dasr-eval/src/metrics.rs): the mean over pixels and channels
of (x - y)^2 / (y^2 + 0.01), in float64. The output CSV (`view,denoiser,spp,rmse,reference,footprint_above`,
the last the output's pixels above twice the brightest input within 23 px, `score_scene.footprint_excess`) is what
`cargo xtask headroom` and `reproduce-table1` read back (a score is used only while the view's
reference is still the one named, the `reference` of view.json); a view whose reference is missing is an error naming it.

With --bias-variance, the second independent renders (`sppNN-alt1.exr`, from `cargo xtask
headroom --bias-variance --export DIR`) are denoised too and OIDN's rMSE is split into bias and
variance exactly as `dasr_eval::metrics::rmse_bias_variance` does; the CSV
(`view,denoiser,spp,bias,variance,reference`) is what `cargo xtask headroom --bias-variance` reads.
"""

import argparse
import json
import os
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from score_scene import ENERGY_FACTOR, FOOTPRINT_RADIUS, footprint_excess  # noqa: E402

RMSE_EPSILON = 0.01


def read_exr(path, names):
    import OpenEXR

    with OpenEXR.File(path) as f:
        ch = f.channels()
        out = []
        for n in names:
            if n in ch:
                out.append(np.asarray(ch[n].pixels, dtype=np.float32))
                continue
            # the OpenEXR module groups R,G,B into "RGB" and albedo.R/G/B into "albedo"
            base, _, comp = n.rpartition(".")
            group = base if base else "RGB"
            if group in ch:
                arr = np.asarray(ch[group].pixels, dtype=np.float32)
                idx = "RGB".index(comp if base else n)
                out.append(arr[..., idx])
                continue
            raise ValueError(f"{path}: no channel '{n}' (has {sorted(ch)})")
        return np.stack(out, axis=-1)


def rmse(x, y):
    x = x.astype(np.float64)
    y = y.astype(np.float64)
    return float(np.mean((x - y) ** 2 / (y * y + RMSE_EPSILON)))


def bias_variance(a, b, y):
    """dasr_eval::metrics::rmse_bias_variance: (bias, variance) of the rMSE from two outputs."""
    a, b, y = (v.astype(np.float64) for v in (a, b, y))
    w = 1.0 / (y * y + RMSE_EPSILON)
    d = a - b
    m = 0.5 * (a + b) - y
    return float(np.mean((m * m - 0.25 * d * d) * w)), float(np.mean(0.5 * d * d * w))


def load_input(p):
    buf = read_exr(p, ["R", "G", "B", "albedo.R", "albedo.G", "albedo.B", "normal.X", "normal.Y", "normal.Z"])
    colour = np.ascontiguousarray(np.maximum(buf[..., 0:3], 0.0))
    albedo = np.ascontiguousarray(np.clip(buf[..., 3:6], 0.0, 1.0))
    normal = np.ascontiguousarray(np.clip(buf[..., 6:9], -1.0, 1.0))
    if not (np.isfinite(colour).all() and np.isfinite(albedo).all() and np.isfinite(normal).all()):
        sys.exit(f"{p}: non-finite input values")
    return colour, albedo, normal


def write_csv(path, header, rows):
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(os.path.abspath(path)), suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(header + "\n")
        for r in rows:
            f.write(",".join(repr(x) if isinstance(x, float) else str(x) for x in r) + "\n")
    os.chmod(tmp, 0o644)
    os.replace(tmp, path)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir")
    ap.add_argument("--out", default="docs/results/headroom-oidn.csv")
    ap.add_argument("--quality", default="high")
    ap.add_argument("--bias-variance", default=None, help="also split the rMSE into bias and variance into this CSV")
    args = ap.parse_args()
    import pyoidn

    rows = []
    bv_rows = []
    views = sorted(d for d in os.listdir(args.dir) if os.path.isdir(os.path.join(args.dir, d)))
    if not views:
        sys.exit(f"{args.dir}: no exported views (run `cargo xtask headroom --export {args.dir}`)")
    for v in views:
        vd = os.path.join(args.dir, v)
        ref_path = os.path.join(vd, "reference.exr")
        if not os.path.exists(ref_path):
            sys.exit(f"{vd}: no reference.exr; the export of view {v} is incomplete")
        with open(os.path.join(vd, "view.json")) as f:
            meta = json.load(f)
        ref = read_exr(ref_path, ["R", "G", "B"])
        line = []
        present = [s for s in [1, 2, 4, 8, 16, 32] if os.path.exists(os.path.join(vd, f"spp{s:02d}.exr"))]
        if not present:
            sys.exit(f"{vd}: no spp??.exr inputs; the export of view {v} is incomplete")
        for spp in present:
            p = os.path.join(vd, f"spp{spp:02d}.exr")
            colour, albedo, normal = load_input(p)
            out = pyoidn.denoise(colour, albedo=albedo, normal=normal, hdr=True, quality=args.quality)
            e = rmse(out, ref)
            rows.append((v, "OIDN", spp, e, meta.get("reference", ""), footprint_excess(out, colour)))
            line.append(f"{e:.5f}")
            if args.bias_variance:
                p1 = os.path.join(vd, f"spp{spp:02d}-alt1.exr")
                if not os.path.exists(p1):
                    sys.exit(f"{p1}: missing; export with `cargo xtask headroom --bias-variance --export`")
                c1, a1, n1 = load_input(p1)
                out1 = pyoidn.denoise(c1, albedo=a1, normal=n1, hdr=True, quality=args.quality)
                b, var = bias_variance(out, out1, ref)
                bv_rows.append((v, "OIDN", spp, b, var, meta.get("reference", "")))
        print(f"{v} OIDN: {' / '.join(line)} (reference error {meta.get('reference_error')})")
    write_csv(args.out, "view,denoiser,spp,rmse,reference,footprint_above", rows)
    for spp in sorted({r[2] for r in rows}):
        above = [r[5] for r in rows if r[2] == spp]
        print(f"OIDN at {spp} spp: {sum(above)} pixels above {ENERGY_FACTOR:g}x the brightest input within "
              f"{FOOTPRINT_RADIUS} px, on {sum(1 for n in above if n)} of {len(above)} views")
    print(f"wrote {args.out} ({len(rows)} scores)")
    if args.bias_variance:
        write_csv(args.bias_variance, "view,denoiser,spp,bias,variance,reference", bv_rows)
        print(f"wrote {args.bias_variance} ({len(bv_rows)} splits)")


if __name__ == "__main__":
    main()
