"""Cross-checks dasr-render against Mitsuba 3, an independent physically based
renderer, on the Cornell box as Mitsuba defines it (`mi.cornell_box()`;
dasr's `showcase:cornell-box` reproduces it exactly, see showcase.rs).

Usage:
    pip install mitsuba openexr numpy
    cargo xtask render showcase:cornell-box --width 128 --height 128 --spp 1024 --max-depth 5 --out out/cb.exr
    python3 tools/crosscheck_mitsuba.py out/cb.exr --spp 1024 --max-depth 5

Mitsuba renders the same image size with a box pixel filter and the same
`max_depth` convention (path segments). The script prints both images' mean
radiance per channel, their relative difference, and the worst relative
difference of 16x16-pixel block means (block means average away most of the
Monte Carlo noise), and exits non-zero when the means differ by more than
--tolerance.
"""
import argparse
import sys
import time

import numpy as np
import OpenEXR
import mitsuba as mi


def read_ours(path):
    with OpenEXR.File(path, separate_channels=True) as f:
        ch = f.channels()
        return np.stack([np.asarray(ch[c].pixels, dtype=np.float64) for c in "RGB"], axis=-1)


def render_mitsuba(width, height, spp, max_depth, variant):
    mi.set_variant(variant)
    scene = mi.cornell_box()
    scene["sensor"]["film"]["width"] = width
    scene["sensor"]["film"]["height"] = height
    scene["sensor"]["film"]["rfilter"] = {"type": "box"}
    scene["sensor"]["sampler"] = {"type": "independent", "sample_count": spp}
    scene["integrator"] = {"type": "path", "max_depth": max_depth}
    start = time.time()
    img = mi.render(mi.load_dict(scene), spp=spp)
    secs = time.time() - start
    return np.asarray(img, dtype=np.float64)[..., :3], secs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("ours")
    ap.add_argument("--spp", type=int, default=1024)
    ap.add_argument("--max-depth", type=int, default=5)
    ap.add_argument("--variant", default="scalar_rgb", help="llvm_ad_rgb is faster but its JIT aborts on some AVX-512 CPUs")
    ap.add_argument("--tolerance", type=float, default=0.01, help="max relative difference of image means")
    ap.add_argument("--save", help="also save Mitsuba's image as .npy")
    args = ap.parse_args()

    ours = read_ours(args.ours)
    h, w, _ = ours.shape
    theirs, secs = render_mitsuba(w, h, args.spp, args.max_depth, args.variant)
    if args.save:
        np.save(args.save, theirs)
    m_ours, m_theirs = ours.mean(axis=(0, 1)), theirs.mean(axis=(0, 1))
    rel = np.abs(m_ours - m_theirs) / m_theirs
    b = 16
    bo = ours[: h // b * b, : w // b * b].reshape(h // b, b, w // b, b, 3).mean(axis=(1, 3))
    bt = theirs[: h // b * b, : w // b * b].reshape(h // b, b, w // b, b, 3).mean(axis=(1, 3))
    lum = lambda x: x @ np.array([0.2126, 0.7152, 0.0722])
    block_rel = np.abs(lum(bo) - lum(bt)) / np.maximum(lum(bt), 1e-3)
    rmse = np.mean((ours - theirs) ** 2 / (theirs ** 2 + 0.01))
    print(f"image {w}x{h}, {args.spp} spp, max_depth {args.max_depth}; Mitsuba {mi.variant()} took {secs:.1f}s")
    print(f"mean radiance  dasr    {m_ours.round(5)}")
    print(f"mean radiance  Mitsuba {m_theirs.round(5)}")
    print(f"relative difference of means per channel: {rel.round(5)}")
    print(f"16x16 block luminance: median rel. diff {np.median(block_rel):.4f}, max {block_rel.max():.4f}")
    print(f"rMSE between the two images (both noisy): {rmse:.5f}")
    ok = bool(np.all(rel < args.tolerance))
    print("AGREE" if ok else "DISAGREE")
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
