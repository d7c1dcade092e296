#!/usr/bin/env python3
"""Write the denoiser a training checkpoint holds *now* (not its selected copy) as a weights
file: the iterate of a phase that selection would not keep, for diagnostics such as scoring
a run's last iterate when its selection kept the start.

    python3 tools/checkpoint_denoiser.py runs/NAME/checkpoint.safetensors TEMPLATE.safetensors OUT.safetensors

The checkpoint stores each network as one flat vector (`denoiser.params`) and its selected
copy (`best-denoiser.params`); TEMPLATE is a weights file of the same architecture whose
tensors are exactly the selected copy (the run's `stage1-denoiser.safetensors`, or its warm
start when selection kept the start). Each tensor's place in the flat vector is found by
matching TEMPLATE's tensors against the selected copy, so nothing about dfdx's parameter order
is assumed; any tensor not found exactly once is an error. OUT takes TEMPLATE's metadata
(architecture, normalisation, training record) with the checksum recomputed as dasr-nn does
(CRC-32 of the tensors' little-endian bytes in name order) and the checkpoint's iteration
added as `iterate`.
"""
import json
import os
import sys
import zlib

import numpy as np
from safetensors import safe_open
from safetensors.numpy import save_file


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    ck, template, out = sys.argv[1:4]
    f = safe_open(ck, "np")
    state = json.loads(f.metadata()["state"])
    best, cur = f.get_tensor("best-denoiser.params"), f.get_tensor("denoiser.params")
    g = safe_open(template, "np")
    tensors = {k: g.get_tensor(k) for k in g.keys()}
    if sum(t.size for t in tensors.values()) != best.size:
        sys.exit(f"{template}: {sum(t.size for t in tensors.values())} parameters, {ck} holds {best.size}")
    offsets = {}
    for k, t in tensors.items():
        v = t.ravel()
        hits = [o for o in np.flatnonzero(best == v[0]) if o + v.size <= best.size and np.array_equal(best[o:o + v.size], v)]
        if len(hits) != 1:
            sys.exit(f"{template}: tensor {k} found {len(hits)} times in {ck}'s selected copy (not its selection?)")
        offsets[k] = hits[0]
    new = {k: np.ascontiguousarray(cur[offsets[k]:offsets[k] + t.size].reshape(t.shape), dtype="<f4") for k, t in tensors.items()}
    crc = 0
    for k in sorted(new):
        crc = zlib.crc32(new[k].tobytes(), crc)
    meta = dict(g.metadata())
    meta["checksum"] = f"crc32:{crc:08x}"
    meta["iterate"] = json.dumps({"checkpoint": ck, "phase": state.get("phase"), "iteration": state.get("iteration")})
    tmp = f"{out}.{os.getpid()}.tmp"
    save_file(new, tmp, metadata=meta)
    os.replace(tmp, out)
    print(f"{out}: {state.get('phase')} iteration {state.get('iteration')} of {ck}")


if __name__ == "__main__":
    main()
