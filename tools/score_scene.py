#!/usr/bin/env python3
"""Headroom of any scene, outside the dataset: dasr's uniform denoiser and OIDN (OIDN 2.x,
`pip install pyoidn openexr numpy`) against uniform spp 1..32, with dasr's rMSE, against the
mean of two independent high-spp references. Renders with `cargo xtask render` first:

    cargo xtask render SCENE --spp 8192 --width 128 --height 128 --max-depth 5 --seed 1001 --out DIR/ref-a.exr
    cargo xtask render SCENE --spp 8192 --width 128 --height 128 --max-depth 5 --seed 1002 --out DIR/ref-b.exr
    for s in 1 2 4 8 16 32; do
      cargo xtask render SCENE --spp $s --width 128 --height 128 --max-depth 5 --seed 7 --denoise --out DIR/spp$s.exr
    done
    python3 tools/score_scene.py DIR

(`--denoise` writes `sppN.denoised.exr` with the Uniform method's denoiser of `--weights`,
default models/default.) The reference's own error is estimated as rMSE(ref-a, ref-b) / 4 (the
mean of two independent halves); the script refuses a reference whose error is above a tenth
of the smallest denoised error it scores, naming the files. OIDN gets colour, albedo and normal
with hdr=True, as in tools/score_oidn.py.
"""

import argparse
import os
import sys

import numpy as np

SPPS = [1, 2, 4, 8, 16, 32]


def load(path, channels=("R", "G", "B")):
    import Imath
    import OpenEXR

    if not os.path.isfile(path):
        sys.exit(f"{path}: missing")
    f = OpenEXR.InputFile(path)
    dw = f.header()["dataWindow"]
    w, h = dw.max.x - dw.min.x + 1, dw.max.y - dw.min.y + 1
    have = f.header()["channels"].keys()
    for c in channels:
        if c not in have:
            sys.exit(f"{path}: no channel {c} (has {sorted(have)})")
    planes = [np.frombuffer(f.channel(c, Imath.PixelType(Imath.PixelType.FLOAT)), dtype=np.float32).reshape(h, w) for c in channels]
    img = np.ascontiguousarray(np.stack(planes, -1))
    if not np.isfinite(img).all():
        sys.exit(f"{path}: non-finite values")
    return img


def rmse(x, y):
    x, y = x.astype(np.float64), y.astype(np.float64)
    return float(((x - y) ** 2 / (y * y + 0.01)).mean())


# The footprint of dasr's kernel denoisers (`KernelOutput::footprint_radius`: 4 scales of 5x5
# kernels) and the most a denoised value may exceed the brightest input within it
# (`dasr_nn::kernel_prediction::FOOTPRINT_ENERGY_FACTOR`).
FOOTPRINT_RADIUS = 23
ENERGY_FACTOR = 2.0


def footprint_excess(out, noisy, radius=FOOTPRINT_RADIUS, factor=ENERGY_FACTOR):
    """Pixels of a denoised image `out` (H x W x 3) with a channel above `factor` times the
    largest value of that channel of the noisy input within the (2 radius + 1)^2 window
    around it: light the denoiser created rather than spread (counted for any method, OIDN
    included; dasr's kernel denoisers clamp to this bound, so theirs is 0 by construction)."""
    from numpy.lib.stride_tricks import sliding_window_view

    if out.shape != noisy.shape:
        sys.exit(f"footprint check: output {out.shape} and input {noisy.shape} differ")
    k = 2 * radius + 1
    x = np.pad(np.maximum(noisy.astype(np.float32), 0.0), ((radius, radius), (radius, radius), (0, 0)))
    m = sliding_window_view(x, k, axis=0).max(axis=-1)
    m = sliding_window_view(m, k, axis=1).max(axis=-1)
    return int((out > np.float32(factor) * m).any(axis=-1).sum())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir")
    ap.add_argument("--quality", default="high")
    a = ap.parse_args()
    import pyoidn

    ra, rb = load(os.path.join(a.dir, "ref-a.exr")), load(os.path.join(a.dir, "ref-b.exr"))
    ref = 0.5 * (ra + rb)
    ref_error = rmse(ra, rb) / 4
    rows = {"OIDN": [], "dasr": []}
    for s in SPPS:
        f = os.path.join(a.dir, f"spp{s}.exr")
        c = load(f)
        alb = load(f, ("albedo.R", "albedo.G", "albedo.B"))
        nrm = load(f, ("normal.X", "normal.Y", "normal.Z"))
        rows["OIDN"].append(rmse(pyoidn.denoise(c, albedo=alb, normal=nrm, hdr=True, quality=a.quality), ref))
        rows["dasr"].append(rmse(load(os.path.join(a.dir, f"spp{s}.denoised.exr")), ref))
    smallest = min(min(v) for v in rows.values())
    if ref_error > 0.1 * smallest:
        sys.exit(f"{a.dir}/ref-a.exr, ref-b.exr: reference error {ref_error:.3e} is above a tenth of {smallest:.3e}; render more spp")
    print(f"reference error {ref_error:.3e}; rMSE x 1e-3 at {' / '.join(map(str, SPPS))} spp")
    for k, v in rows.items():
        print(f"{k:6s}", " ".join(f"{x * 1e3:7.2f}" for x in v), f"  err8/err4 {v[3] / v[2]:.2f}  err16/err4 {v[4] / v[2]:.2f}")
    print(f"dasr / OIDN at 4 spp: {rows['dasr'][2] / rows['OIDN'][2]:.2f}")


if __name__ == "__main__":
    main()
