"""Reads an EXR with the reference OpenEXR library and prints its channels.

Used by dasr-render's tests to show that the files dasr writes are readable by
OpenEXR itself, not only by the Rust `exr` crate. Prints one line per channel:
`name mean min max`, sorted by name.
"""
import sys

import OpenEXR
import numpy as np

with OpenEXR.File(sys.argv[1], separate_channels=True) as f:
    header = f.header()
    channels = f.channels()
    for name in sorted(channels):
        px = np.asarray(channels[name].pixels, dtype=np.float64)
        print(f"{name} {px.mean():.9g} {px.min():.9g} {px.max():.9g} {px.shape[1]}x{px.shape[0]}")
