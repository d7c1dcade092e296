#!/usr/bin/env python3
"""Ours against Uniform (and OIDN) at 4 spp on scene files outside the dataset: the check that
the learned sampling map helps on scenes it has never seen. For each scene it renders, with
`xtask render` (cached: a file that exists is not rendered again, and every file is written
atomically by xtask):

- two independent references (`ref-a.exr`, `ref-b.exr`, `--ref-spp` each);
- for each of `--seeds` noise draws: uniform 4 spp denoised by the Uniform method's denoiser
  (`--denoise`) and by Ours' denoiser (`--denoise --denoiser ours`: the control that holds the
  denoiser fixed), deep adaptive sampling (`--adaptive`: 1 spp, the map, 3 adaptive spp on
  average, Ours' denoiser), and the two baselines' maps from the same 1 spp, each with its own
  method's denoiser (`--adaptive --sampler variance`, `--sampler sure`);

then scores dasr's rMSE ((x - y)^2 / (y^2 + 0.01), the paper's) against the mean of the two
references, with OIDN 2.x (`pip install pyoidn openexr numpy`; colour, albedo and normal,
hdr=True, as in tools/score_oidn.py) on the same uniform 4-spp renders. A reference whose own
error (rMSE(ref-a, ref-b) / 4) is above a tenth of the smallest score it is used for is
refused, naming the files.

    cargo build --release -p xtask
    python3 tools/outside_eval.py scenes/outside/*.toml scenes/textured_room.toml --out results/outside

Writes `DIR/outside-<weights>.md` (`<weights>` = the last component of `--weights`, with `-WxH` after
it at a `--size` other than 128; per scene: means over the draws,
Ours / Uniform, Ours / OIDN; then the mean over scenes, the geometric mean of the per-scene ratios and Ours against
the baselines) and `DIR/outside-<weights>.csv`;
the renders that depend on the networks are kept in `DIR/<scene>/weights-<hash>/`, the hash of
the weight files' bytes (and of the directory's `inference.json`, if it has one).
"""

import argparse
import csv
import math
import os
import subprocess
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from score_scene import ENERGY_FACTOR, FOOTPRINT_RADIUS, footprint_excess, load, rmse  # noqa: E402


def render(xtask, scene, out, spp, a, seed, *extra):
    if os.path.isfile(out):
        return
    cmd = [xtask, "render", scene, "--spp", str(spp), "--width", str(a.width), "--height", str(a.height),
           "--seed", str(seed), "--weights", a.weights, "--out", out, *extra]
    if a.max_depth:
        cmd += ["--max-depth", str(a.max_depth)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{r.stderr}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenes", nargs="+")
    ap.add_argument("--out", required=True)
    ap.add_argument("--xtask", default="target/release/xtask")
    ap.add_argument("--weights", default="models/default")
    ap.add_argument("--size", default="128", help="N (square) or WxH: the film; each size keeps its own renders")
    ap.add_argument("--max-depth", type=int, default=0, help="0: each scene file's own")
    ap.add_argument("--ref-spp", type=int, default=8192)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--spp", type=int, default=4)
    ap.add_argument("--quality", default="high")
    a = ap.parse_args()
    try:
        a.width, a.height = (int(v) for v in (a.size.split("x") if "x" in a.size else (a.size, a.size)))
        assert a.width >= 8 and a.height >= 8
    except (ValueError, AssertionError):
        sys.exit(f"--size {a.size}: expected N or WxH, each at least 8")
    import pyoidn

    label = os.path.basename(os.path.normpath(a.weights))
    if (a.width, a.height) != (128, 128):
        label += f"-{a.width}x{a.height}"
    # renders that depend on the networks are cached under a hash of the weight files' bytes,
    # so a directory whose networks changed never reuses another's renders
    import hashlib

    h = hashlib.sha1()
    for stem in ("sampling-map", "denoiser-ours", "denoiser-uniform", "denoiser-variance", "denoiser-sure"):
        path = os.path.join(a.weights, f"{stem}.safetensors")
        if not os.path.isfile(path):
            sys.exit(f"{path}: missing")
        with open(path, "rb") as f:
            h.update(f.read())
    # and how the denoisers are run (dasr_eval::self_ensemble), when the directory says
    inference = os.path.join(a.weights, "inference.json")
    if os.path.isfile(inference):
        with open(inference, "rb") as f:
            h.update(b"inference.json" + f.read())
    tag = "weights-" + h.hexdigest()[:12]
    rows = []
    for scene in a.scenes:
        name = os.path.splitext(os.path.basename(scene))[0]
        # every size has its renders apart (the 128x128 ones where they always were), and the
        # references are named by their spp, so no render of another film or count is reused
        size = "" if (a.width, a.height) == (128, 128) else f"{a.width}x{a.height}"
        d = os.path.join(a.out, name, size)
        os.makedirs(d, exist_ok=True)
        refs = ("ref-a", "ref-b") if a.ref_spp == 8192 else (f"ref-a-{a.ref_spp}", f"ref-b-{a.ref_spp}")
        ra_path, rb_path = (os.path.join(d, f"{r}.exr") for r in refs)
        render(a.xtask, scene, ra_path, a.ref_spp, a, 1001)
        render(a.xtask, scene, rb_path, a.ref_spp, a, 1002)
        ra, rb = load(ra_path), load(rb_path)
        ref = 0.5 * (ra + rb)
        ref_error = rmse(ra, rb) / 4
        scores = {"Uniform": [], "Variance": [], "SURE": [], "Ours": [], "OIDN": [], "OursDenUniform": []}
        excess = {k: 0 for k in scores}  # pixels above the footprint bound, over the draws
        wd = os.path.join(d, tag)  # what depends on the networks
        os.makedirs(wd, exist_ok=True)
        for s in range(a.seeds):
            seed = 7 + s
            uni = os.path.join(wd, f"uniform{a.spp}-seed{seed}.exr")
            ours = os.path.join(wd, f"ours{a.spp}-seed{seed}.exr")
            render(a.xtask, scene, uni, a.spp, a, seed, "--denoise")
            render(a.xtask, scene, ours, a.spp, a, seed, "--adaptive")
            for method, sampler in (("Variance", "variance"), ("SURE", "sure")):
                path = os.path.join(wd, f"{sampler}{a.spp}-seed{seed}.exr")
                render(a.xtask, scene, path, a.spp, a, seed, "--adaptive", "--sampler", sampler)
                out = load(path)
                scores[method].append(rmse(out, ref))
                excess[method] += footprint_excess(out, load(path.replace(".exr", ".noisy.exr")))
            # The same uniform render (same seed) denoised by Ours' denoiser: the map's own effect.
            uni_od = os.path.join(wd, f"uniform{a.spp}-oursdenoiser-seed{seed}.exr")
            render(a.xtask, scene, uni_od, a.spp, a, seed, "--denoise", "--denoiser", "ours")
            c = load(uni)
            alb = load(uni, ("albedo.R", "albedo.G", "albedo.B"))
            nrm = load(uni, ("normal.X", "normal.Y", "normal.Z"))
            outs = {
                "OIDN": (pyoidn.denoise(c, albedo=alb, normal=nrm, hdr=True, quality=a.quality), c),
                "Uniform": (load(uni.replace(".exr", ".denoised.exr")), c),
                "Ours": (load(ours), load(ours.replace(".exr", ".noisy.exr"))),
                "OursDenUniform": (load(uni_od.replace(".exr", ".denoised.exr")), load(uni_od)),
            }
            for method, (out, noisy) in outs.items():
                scores[method].append(rmse(out, ref))
                excess[method] += footprint_excess(out, noisy)
        smallest = min(min(v) for v in scores.values())
        if ref_error > 0.1 * smallest:
            sys.exit(f"{ra_path}, {rb_path}: reference error {ref_error:.3e} is above a tenth of {smallest:.3e}; "
                     "raise --ref-spp (delete the two files first)")
        m = {k: float(np.mean(v)) for k, v in scores.items()}
        rows.append({"scene": name, "ref_error": ref_error, **m, "per_draw": scores, "excess": excess, "pixels": c.shape[0] * c.shape[1]})
        print(f"{name}: Uniform {m['Uniform'] * 1e3:.2f}  Ours {m['Ours'] * 1e3:.2f}  OIDN {m['OIDN'] * 1e3:.2f}  "
              f"Ours/Uniform {m['Ours'] / m['Uniform']:.3f}", flush=True)

    tmp = os.path.join(a.out, f"outside-{label}.csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scene", "draw", "uniform", "ours", "oidn", "uniform_ours_denoiser", "reference_error", "variance",
                    "sure"])
        for r in rows:
            for i in range(a.seeds):
                p = r["per_draw"]
                w.writerow([r["scene"], i, p["Uniform"][i], p["Ours"][i], p["OIDN"][i], p["OursDenUniform"][i], r["ref_error"],
                            p["Variance"][i], p["SURE"][i]])
    os.replace(tmp, os.path.join(a.out, f"outside-{label}.csv"))
    lines = [
        f"Outside scenes: rMSE x 1e-3 at {a.spp} spp, {a.width}x{a.height}, mean of {a.seeds} noise draws, against two "
        f"independent {a.ref_spp}-spp references (`python3 tools/outside_eval.py`, weights `{a.weights}`, {tag}).\n",
        "| scene | Variance | SURE | Uniform | Ours | OIDN (uniform) | uniform, Ours' denoiser | Ours / Uniform | map alone | "
        "Ours / OIDN | reference error |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(f"| {r['scene']} | {r['Variance'] * 1e3:.2f} | {r['SURE'] * 1e3:.2f} | {r['Uniform'] * 1e3:.2f} | "
                     f"{r['Ours'] * 1e3:.2f} | {r['OIDN'] * 1e3:.2f} | "
                     f"{r['OursDenUniform'] * 1e3:.2f} | {r['Ours'] / r['Uniform']:.3f} | {r['Ours'] / r['OursDenUniform']:.3f} | "
                     f"{r['Ours'] / r['OIDN']:.3f} | {r['ref_error'] * 1e3:.3f} |")
    mean = {k: float(np.mean([r[k] for r in rows])) for k in ("Variance", "SURE", "Uniform", "Ours", "OIDN", "OursDenUniform")}
    geo = math.exp(float(np.mean([math.log(r["Ours"] / r["Uniform"]) for r in rows])))
    wins = sum(r["Ours"] < r["Uniform"] for r in rows)
    lines.append(f"| **mean** | {mean['Variance'] * 1e3:.2f} | {mean['SURE'] * 1e3:.2f} | {mean['Uniform'] * 1e3:.2f} | "
                 f"{mean['Ours'] * 1e3:.2f} | {mean['OIDN'] * 1e3:.2f} | "
                 f"{mean['OursDenUniform'] * 1e3:.2f} | {mean['Ours'] / mean['Uniform']:.3f} | "
                 f"{mean['Ours'] / mean['OursDenUniform']:.3f} | {mean['Ours'] / mean['OIDN']:.3f} | |")
    lines.append(f"\nGeometric mean of the per-scene Ours / Uniform: {geo:.3f}; Ours better on {wins} of {len(rows)} scenes. "
                 "\"Map alone\" is Ours against the same uniform renders denoised by Ours' denoiser: what the sampling map "
                 "gains with the denoiser held fixed.")
    lines += [
        f"\nEnergy: pixels whose denoised value exceeds {ENERGY_FACTOR:g}x the brightest input of its channel within "
        f"{FOOTPRINT_RADIUS} px (the kernel denoisers' footprint), summed over the {a.seeds} draws "
        "(dasr's kernel denoisers clamp to this bound; OIDN is counted on the same rule).\n",
        "| scene | pixels per draw | Variance | SURE | Uniform | Ours | OIDN (uniform) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        e = r["excess"]
        lines.append(f"| {r['scene']} | {r['pixels']} | {e['Variance']} | {e['SURE']} | {e['Uniform']} | {e['Ours']} | {e['OIDN']} |")
    against = [f"{b} {mean['Ours'] / mean[b]:.3f} in the mean, better on {sum(r['Ours'] < r[b] for r in rows)} of {len(rows)}"
               for b in ("Variance", "SURE")]
    lines.append(f"\nOurs against the baselines (each its own map from the same 1 spp and its own method's denoiser): "
                 f"{'; '.join(against)}.")
    text = "\n".join(lines) + "\n"
    tmp = os.path.join(a.out, f"outside-{label}.md.tmp")
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, os.path.join(a.out, f"outside-{label}.md"))
    print(text)


if __name__ == "__main__":
    main()
