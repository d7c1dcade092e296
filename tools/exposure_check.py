#!/usr/bin/env python3
"""Does dasr's denoiser do the same thing at another exposure? Writes copies of a scene file
with every `emission` and the environment's radiance (`radiance`, or the sky's `zenith`,
`horizon`, `ground`) multiplied by k, renders each at uniform 4 spp with `xtask render --denoise`
(the same seeds: the renders are exactly k times the original's), divides the denoised output
by k and scores it (dasr's rMSE) against the original scene's two references, beside OIDN on the
same inputs. A denoiser that is invariant to exposure scores the same at every k.

    python3 tools/outside_eval.py scenes/outside/glass_table.toml --out results/outside   # the references
    python3 tools/exposure_check.py scenes/outside/glass_table.toml --refs results/outside/glass_table

Prints one line per k (mean over `--seeds` draws).
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from score_scene import load, rmse  # noqa: E402

KEYS = ("emission", "radiance", "zenith", "horizon", "ground")


def scaled(text, k):
    def one(m):
        nums = [float(x) * k for x in m.group(2).split(",")]
        return f"{m.group(1)}[{', '.join(repr(v) for v in nums)}]"

    return re.sub(r"^(\s*(?:%s)\s*=\s*)\[([^\]]*)\]" % "|".join(KEYS), one, text, flags=re.M)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scene")
    ap.add_argument("--refs", required=True, help="directory with ref-a.exr and ref-b.exr of the scene")
    ap.add_argument("--xtask", default="target/release/xtask")
    ap.add_argument("--weights", default="models/default")
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--scales", default="0.1,1,10")
    a = ap.parse_args()
    import pyoidn

    ref = 0.5 * (load(os.path.join(a.refs, "ref-a.exr")) + load(os.path.join(a.refs, "ref-b.exr")))
    text = open(a.scene).read()
    with tempfile.TemporaryDirectory() as tmp:
        for k in [float(s) for s in a.scales.split(",")]:
            path = os.path.join(os.path.dirname(os.path.abspath(a.scene)), f".exposure-{k}.toml")
            with open(path, "w") as f:  # beside the original: relative asset paths still resolve
                f.write(scaled(text, k))
            ours, oidn = [], []
            try:
                for s in range(a.seeds):
                    out = os.path.join(tmp, f"k{k}-s{s}.exr")
                    cmd = [a.xtask, "render", path, "--spp", "4", "--width", str(a.size), "--height", str(a.size),
                           "--seed", str(7 + s), "--denoise", "--weights", a.weights, "--out", out]
                    r = subprocess.run(cmd, capture_output=True, text=True)
                    if r.returncode != 0:
                        sys.exit(f"{' '.join(cmd)} failed:\n{r.stderr}")
                    ours.append(rmse(load(out.replace(".exr", ".denoised.exr")) / k, ref))
                    c = load(out)
                    alb = load(out, ("albedo.R", "albedo.G", "albedo.B"))
                    nrm = load(out, ("normal.X", "normal.Y", "normal.Z"))
                    oidn.append(rmse(pyoidn.denoise(c, albedo=alb, normal=nrm, hdr=True, quality="high") / k, ref))
            finally:
                os.remove(path)
            print(f"exposure x{k:g}: dasr {np.mean(ours) * 1e3:.2f}  OIDN {np.mean(oidn) * 1e3:.2f}  (rMSE x 1e-3 at the "
                  f"original exposure, {a.weights})", flush=True)


if __name__ == "__main__":
    main()
