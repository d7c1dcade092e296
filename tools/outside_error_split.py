#!/usr/bin/env python3
"""Where dasr's denoiser loses to OIDN on one outside scene: splits each denoiser's rMSE on
the uniform renders `tools/outside_eval.py` made (its `--seeds` draws) into the squared error
of the draws' mean (bias, plus a 1/draws share of the variance) and the variance over draws,
and the single-draw error into bands of the reference's luminance (each band's share of the
image mean, so the bands sum to the total). Also the mean level of each denoiser's output
against the reference's (energy lost or gained), and the rMSE once each output is scaled to
the reference's mean (whether the lost energy is what costs).

    python3 tools/outside_eval.py scenes/outside/attic_slit.toml --out results/outside
    python3 tools/outside_error_split.py results/outside/attic_slit/weights-<hash> [--spp 4]

`weights-<hash>` is the directory outside_eval.py wrote for the weights in question (the hash
of their bytes); the references are the two `ref-*.exr` in its parent. Needs pyoidn.
"""

import argparse
import glob
import os
import re
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from score_scene import load, rmse  # noqa: E402

BANDS = [0, 0.01, 0.03, 0.1, 0.3, 1, float("inf")]


def rel(x, ref):
    """Per pixel, the terms `score_scene.rmse` averages (the paper's relative squared error),
    averaged over channels."""
    x, ref = x.astype(np.float64), ref.astype(np.float64)
    return ((x - ref) ** 2 / (ref ** 2 + 0.01)).mean(axis=2)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("weights_dir")
    ap.add_argument("--spp", type=int, default=4)
    ap.add_argument("--quality", default="high")
    a = ap.parse_args()
    import pyoidn

    scene_dir = os.path.dirname(os.path.normpath(a.weights_dir))
    refs = [os.path.join(scene_dir, f"ref-{k}.exr") for k in ("a", "b")]
    for r in refs:
        if not os.path.isfile(r):
            sys.exit(f"{r}: no reference (run tools/outside_eval.py on the scene first)")
    ref = 0.5 * (load(refs[0]) + load(refs[1]))
    pattern = re.compile(rf"uniform{a.spp}-seed(\d+)\.exr$")
    inputs = sorted(p for p in glob.glob(os.path.join(a.weights_dir, f"uniform{a.spp}-seed*.exr")) if pattern.search(p))
    if len(inputs) < 2:
        sys.exit(f"{a.weights_dir}: fewer than two uniform {a.spp}-spp draws (run tools/outside_eval.py --spp {a.spp})")
    outputs = {"dasr (Uniform's denoiser)": [], "OIDN": []}
    for p in inputs:
        den = p.replace(".exr", ".denoised.exr")
        if not os.path.isfile(den):
            sys.exit(f"{den}: missing (run tools/outside_eval.py --spp {a.spp})")
        outputs["dasr (Uniform's denoiser)"].append(load(den))
        albedo = load(p, ("albedo.R", "albedo.G", "albedo.B"))
        normal = load(p, ("normal.X", "normal.Y", "normal.Z"))
        outputs["OIDN"].append(pyoidn.denoise(load(p), albedo=albedo, normal=normal, hdr=True, quality=a.quality))
    lum = ref.mean(axis=2)
    n = len(inputs)
    print(f"{scene_dir}: {n} draws at {a.spp} spp; rMSE x 1e-3")
    print(f"| denoiser | rMSE | error of the mean (bias + var/{n}) | variance | mean level / reference's "
          "| rMSE, each output scaled to the reference's mean |")
    print("|---|---:|---:|---:|---:|---:|")
    for name, xs in outputs.items():
        x = np.array(xs)
        mean = x.mean(0)
        total = np.mean([rmse(xi, ref) for xi in x])
        bias = rel(mean, ref).mean()
        var = ((((x - mean) ** 2).sum(0) / (n - 1)) / (ref.astype(np.float64) ** 2 + 0.01)).mean()
        scaled = np.mean([rmse(xi * (ref.mean() / xi.mean()), ref) for xi in x])
        print(f"| {name} | {total * 1e3:.2f} | {bias * 1e3:.2f} | {var * 1e3:.2f} | {mean.mean() / ref.mean():.3f} "
              f"| {scaled * 1e3:.2f} |")
    print()
    print("| reference luminance | pixels | " + " | ".join(outputs) + " |")
    print("|---|---:|" + "---:|" * len(outputs))
    for lo, hi in zip(BANDS[:-1], BANDS[1:]):
        m = (lum >= lo) & (lum < hi)
        if not m.any():
            continue
        cells = [np.mean([rel(xi, ref)[m].sum() / lum.size for xi in xs]) * 1e3 for xs in outputs.values()]
        print(f"| [{lo}, {hi}) | {m.sum()} | " + " | ".join(f"{c:.2f}" for c in cells) + " |")


if __name__ == "__main__":
    main()
