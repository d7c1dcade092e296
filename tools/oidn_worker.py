#!/usr/bin/env python3
"""Intel Open Image Denoise 2 (`pyoidn.denoise(colour, albedo=, normal=, hdr=True,
quality='high')`, `pip install pyoidn`) as a sidecar of `cargo xtask bench --equal-time`.

Two ways to run it:

    python3 tools/oidn_worker.py serve
        One long-lived process (the warm numbers: pyoidn keeps its device and filter across
        calls). It first writes one JSON line, the greeting:
            {"ok": true, "oidn": "<version>"}   or, without pyoidn,
            {"ok": false, "missing": "pyoidn", "error": "... pip install pyoidn"}
        then answers requests read from stdin, one JSON line each, until end of input:
            {"op": "denoise", "width": W, "height": H, "warmup": N, "repeats": R, "quality": "high"}
                followed by 3 * H * W * 3 little-endian float32 values: colour, albedo and
                normal, each row-major (H, W, 3). It runs N untimed calls, then R timed ones,
                and answers {"ok": true, "seconds": [...], "median": s} followed by the
                H * W * 3 float32 values of the denoised colour.
            {"op": "denoise_exr", "input": IN.exr, "output": OUT.exr, "warmup": N, "repeats": R}
                the same on an EXR written by `xtask render` (channels R G B, albedo.R/G/B,
                normal.X/Y/Z); writes OUT.exr (R G B) and answers {"ok": true, "seconds": ...}.
            {"op": "quit"}
        A request it cannot serve is answered {"ok": false, "error": "..."} (after reading
        its payload, so the stream stays in step) and the worker goes on.

    python3 tools/oidn_worker.py denoise IN.exr OUT.exr [--quality high]
        One fresh process (the cold numbers: what a user runs on the command line): reads
        IN.exr, denoises once, writes OUT.exr atomically (temporary file beside it, rename).
"""

import json
import os
import statistics
import sys
import time

import numpy as np


def load_exr(path):
    """colour, albedo, normal of an EXR written by `xtask render`, each (H, W, 3) float32."""
    import Imath
    import OpenEXR

    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such file")
    f = OpenEXR.InputFile(path)
    dw = f.header()["dataWindow"]
    w, h = dw.max.x - dw.min.x + 1, dw.max.y - dw.min.y + 1
    have = f.header()["channels"].keys()
    out = []
    for names in (("R", "G", "B"), ("albedo.R", "albedo.G", "albedo.B"), ("normal.X", "normal.Y", "normal.Z")):
        for c in names:
            if c not in have:
                raise ValueError(f"{path}: no channel {c} (has {sorted(have)})")
        planes = [np.frombuffer(f.channel(c, Imath.PixelType(Imath.PixelType.FLOAT)), dtype=np.float32).reshape(h, w)
                  for c in names]
        img = np.ascontiguousarray(np.stack(planes, -1))
        if not np.isfinite(img).all():
            raise ValueError(f"{path}: non-finite values in {'/'.join(names)}")
        out.append(img)
    return out


def write_exr(path, rgb):
    """Writes (H, W, 3) float32 as channels R G B, atomically."""
    import Imath
    import OpenEXR

    h, w, _ = rgb.shape
    header = OpenEXR.Header(w, h)
    header["channels"] = {c: Imath.Channel(Imath.PixelType(Imath.PixelType.FLOAT)) for c in "RGB"}
    d, base = os.path.split(os.path.abspath(path))
    tmp = os.path.join(d, f".{os.getpid()}.tmp.{base}")
    f = OpenEXR.OutputFile(tmp, header)
    f.writePixels({c: np.ascontiguousarray(rgb[:, :, i]).astype(np.float32).tobytes() for i, c in enumerate("RGB")})
    f.close()
    os.replace(tmp, path)


def timed(pyoidn, colour, albedo, normal, warmup, repeats, quality):
    for _ in range(max(0, warmup)):
        pyoidn.denoise(colour, albedo=albedo, normal=normal, hdr=True, quality=quality)
    seconds, out = [], None
    for _ in range(max(1, repeats)):
        t = time.perf_counter()
        out = pyoidn.denoise(colour, albedo=albedo, normal=normal, hdr=True, quality=quality)
        seconds.append(time.perf_counter() - t)
    return out, seconds


def read_exact(stream, n):
    data = bytearray()
    while len(data) < n:
        chunk = stream.read(n - len(data))
        if not chunk:
            raise EOFError(f"end of input after {len(data)} of {n} payload bytes")
        data += chunk
    return bytes(data)


def serve():
    out = sys.stdout.buffer
    inp = sys.stdin.buffer

    def answer(obj, payload=b""):
        out.write((json.dumps(obj) + "\n").encode())
        out.write(payload)
        out.flush()

    try:
        import pyoidn
    except ImportError as e:
        answer({"ok": False, "missing": "pyoidn", "error": f"cannot import pyoidn ({e}); install it: pip install pyoidn"})
        return 0
    try:
        from pyoidn.version import oidn_version as version
    except ImportError:
        version = "2"
    answer({"ok": True, "oidn": version})
    while True:
        line = inp.readline()
        if not line:
            return 0
        try:
            req = json.loads(line)
        except json.JSONDecodeError as e:
            answer({"ok": False, "error": f"request is not JSON ({e}): {line[:80]!r}"})
            continue
        op = req.get("op")
        try:
            if op == "quit":
                return 0
            if op == "denoise":
                w, h = int(req["width"]), int(req["height"])
                if w <= 0 or h <= 0:
                    raise ValueError(f"a {w}x{h} image")
                n = h * w * 3
                raw = read_exact(inp, 3 * n * 4)
                a = np.frombuffer(raw, dtype="<f4").reshape(3, h, w, 3)
                if not np.isfinite(a).all():
                    which = ["colour", "albedo", "normal"][int(np.argmin(np.isfinite(a).reshape(3, -1).all(1)))]
                    raise ValueError(f"non-finite values in the {which} buffer")
                res, secs = timed(pyoidn, a[0], a[1], a[2], int(req.get("warmup", 1)), int(req.get("repeats", 1)),
                                  req.get("quality", "high"))
                answer({"ok": True, "seconds": secs, "median": statistics.median(secs)},
                       np.ascontiguousarray(res, dtype="<f4").tobytes())
            elif op == "denoise_exr":
                c, al, nr = load_exr(req["input"])
                res, secs = timed(pyoidn, c, al, nr, int(req.get("warmup", 0)), int(req.get("repeats", 1)),
                                  req.get("quality", "high"))
                write_exr(req["output"], res)
                answer({"ok": True, "seconds": secs, "median": statistics.median(secs)})
            else:
                answer({"ok": False, "error": f"unknown op {op!r} (known: denoise, denoise_exr, quit)"})
        except EOFError as e:
            answer({"ok": False, "error": str(e)})
            return 1
        except (KeyError, ValueError, TypeError, RuntimeError) as e:
            answer({"ok": False, "error": f"{op}: {type(e).__name__}: {e}"})


def denoise_files(argv):
    import argparse

    ap = argparse.ArgumentParser(prog="oidn_worker.py denoise")
    ap.add_argument("input")
    ap.add_argument("output")
    ap.add_argument("--quality", default="high")
    a = ap.parse_args(argv)
    try:
        import pyoidn
    except ImportError as e:
        sys.exit(f"cannot import pyoidn ({e}); install it: pip install pyoidn")
    try:
        c, al, nr = load_exr(a.input)
    except ValueError as e:
        sys.exit(str(e))
    res = pyoidn.denoise(c, albedo=al, normal=nr, hdr=True, quality=a.quality)
    write_exr(a.output, res)
    return 0


if __name__ == "__main__":
    if len(sys.argv) >= 2 and sys.argv[1] == "serve":
        sys.exit(serve())
    if len(sys.argv) >= 2 and sys.argv[1] == "denoise":
        sys.exit(denoise_files(sys.argv[2:]))
    sys.exit(__doc__)
