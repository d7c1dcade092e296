#!/usr/bin/env python3
"""How noisy a dataset's stored references are, from the store's own independent renders.

Each view's store holds power-of-two renders (1, 2, ..., 32 spp) in two alternatives with
independent seeds, and a 1024-spp reference of its own seed. Combining one alternative of every
level gives two independent 63-spp images A and B. In dasr's rMSE ((x - y)^2 / (y^2 + 0.01),
y the reference), E rMSE(A, ref) = n63 + n_ref and E rMSE(A, B) = 2 n63, so

    n_ref = (rMSE(A, ref) + rMSE(B, ref) - rMSE(A, B)) / 2

estimates the part of any score against that reference that is the reference's own noise (the
same for every method scored against it: it shifts every score alike and dilutes their ratios).
No scaling law is assumed (fireflies break 1/spp scaling); the last column prints what 1/spp
scaling would predict from n63, for comparison.

    python3 tools/store_reference_noise.py data/default-fb94bc726faa/train [N]

N (default 32) caps the views, in name order.
"""
import glob
import os
import struct
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from score_scene import rmse  # noqa: E402


def plane(path, channels=3):
    """The first `channels` planes of a store's `.plane` file (colour, then albedo, normal, ...)."""
    with open(path, "rb") as f:
        b = f.read()
    if b[:8] != b"DASRPLN1":
        sys.exit(f"{path}: not a dasr plane file")
    w, h, c, _spp = struct.unpack("<4I", b[8:24])
    if len(b) != 24 + 4 * w * h * c + 4 or c < channels:
        sys.exit(f"{path}: {len(b)} bytes, not a {w}x{h}x{c} plane file")
    return np.frombuffer(b[24:24 + 4 * w * h * c], "<f4").reshape(c, h, w)[:channels].astype(np.float64)


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    root, n = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 32
    noise, n63, names = [], [], []
    for d in sorted(glob.glob(os.path.join(root, "*")))[:n]:
        if not os.path.isfile(os.path.join(d, "manifest.json")):
            continue  # not complete: never read
        ref = plane(os.path.join(d, "reference.plane"))
        den = ref**2 + 0.01
        a, b = (sum(2**i * plane(os.path.join(d, f"level{i:02d}-alt{k}.plane")) for i in range(6)) / 63 for k in (0, 1))
        ab = float(np.mean((a - b) ** 2 / den))  # both against the reference's denominator, not rmse(a, b)
        noise.append((rmse(a, ref) + rmse(b, ref) - ab) / 2)
        n63.append(ab / 2)
        names.append(os.path.basename(d))
    if not noise:
        sys.exit(f"{root}: no complete views")
    r = np.array(noise)
    print(f"{root}: {len(r)} views; the reference's own rMSE mean {r.mean():.3e}, median {np.median(r):.3e}; "
          f"a 63-spp render's {np.mean(n63):.3e} (1/spp scaling would predict {np.mean(n63) * 63 / 1024:.3e})")


if __name__ == "__main__":
    main()
