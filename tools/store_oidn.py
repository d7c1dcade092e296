#!/usr/bin/env python3
"""OIDN beside `examples/generalisation_gap.rs`: OIDN 2.x (colour, albedo, normal, hdr=True, as in
tools/score_oidn.py) on each stored view's uniform render of SPP spp (alternative 0, the input
generalisation_gap gives dasr's denoiser), scored with dasr's rMSE against the store's 1024-spp
reference. The references' own noise is in every score alike
(tools/store_reference_noise.py estimates it).

    python3 tools/store_oidn.py data/lamp-lit-validation-0a61f4ab3c14/validation [N] [--spp 4]

N (default 32) caps the views, in name order, showcase views left out as generalisation_gap does.
"""
import argparse
import glob
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from score_scene import rmse  # noqa: E402
from store_reference_noise import plane  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("split_dir")
    ap.add_argument("n", nargs="?", type=int, default=32)
    ap.add_argument("--spp", type=int, default=4)
    ap.add_argument("--quality", default="high")
    a = ap.parse_args()
    import pyoidn

    level = a.spp.bit_length() - 1
    if 1 << level != a.spp:
        sys.exit(f"--spp {a.spp}: the stores hold powers of two")
    dirs = [d for d in sorted(glob.glob(os.path.join(a.split_dir, "*")))
            if not os.path.basename(d).startswith("showcase-") and os.path.isfile(os.path.join(d, "manifest.json"))][:a.n]
    if not dirs:
        sys.exit(f"{a.split_dir}: no complete views")
    scores = []
    for d in dirs:
        x = plane(os.path.join(d, f"level{level:02d}-alt0.plane"), channels=9)
        ref = plane(os.path.join(d, "reference.plane"))
        hwc = lambda c: np.ascontiguousarray(np.transpose(c, (1, 2, 0)), dtype=np.float32)  # noqa: E731
        out = pyoidn.denoise(hwc(x[0:3]), albedo=hwc(x[3:6]), normal=hwc(x[6:9]), hdr=True, quality=a.quality)
        scores.append(rmse(out, np.transpose(ref, (1, 2, 0))))
    s = np.array(scores)
    print(f"{a.split_dir}: OIDN at {a.spp} spp, {len(s)} views: mean rMSE {s.mean():.3e}, median {np.median(s):.3e}")


if __name__ == "__main__":
    main()
