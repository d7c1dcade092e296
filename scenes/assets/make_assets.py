"""Writes the small example assets of scenes/textured_room.toml: room.obj,
room.mtl, floor.png and crate.png. Run from this directory with
`python3 make_assets.py` (needs only the standard library); the outputs are
committed, so this is only needed to change them."""
import math
import struct
import zlib


def png(path, w, h, pixel):
    """An 8-bit RGB PNG from pixel(x, y) -> (r, g, b), rows from the top."""
    raw = b"".join(b"\x00" + bytes(c for x in range(w) for c in pixel(x, y)) for y in range(h))
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))


def planks(x, y):
    board = y // 16
    grain = 0.5 + 0.5 * math.sin((x + 37 * board) * 0.35 + 3.0 * math.sin(y * 0.2 + board))
    edge = 0.6 if y % 16 == 0 or (x + 23 * board) % 64 == 0 else 1.0
    base = (150, 100, 60) if board % 2 else (170, 118, 72)
    return tuple(int(c * (0.8 + 0.2 * grain) * edge) for c in base)


def crate(x, y):
    border = x < 3 or y < 3 or x > 28 or y > 28 or abs(x - y) < 2
    return (120, 80, 40) if border else (200, 160, 100)


png("floor.png", 64, 64, planks)
png("crate.png", 32, 32, crate)

# The room: 4 x 2.5 x 4, floor at y = 0, open at the front (+z) so a camera
# outside the box sees in; a crate, a lamp panel under the ceiling.
v, vt, vn, faces = [], [], [], []


def quad(corners, normal, uvs, material):
    base_v, base_t = len(v), len(vt)
    v.extend(corners)
    vt.extend(uvs)
    vn.append(normal)
    n = len(vn)
    faces.append((material, [(base_v + i + 1, base_t + i + 1, n) for i in range(4)]))


def box(lo, hi, material):
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    uv = [(0, 0), (1, 0), (1, 1), (0, 1)]
    quad([(x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)], (0, 0, 1), uv, material)
    quad([(x1, y0, z0), (x0, y0, z0), (x0, y1, z0), (x1, y1, z0)], (0, 0, -1), uv, material)
    quad([(x1, y0, z1), (x1, y0, z0), (x1, y1, z0), (x1, y1, z1)], (1, 0, 0), uv, material)
    quad([(x0, y0, z0), (x0, y0, z1), (x0, y1, z1), (x0, y1, z0)], (-1, 0, 0), uv, material)
    quad([(x0, y1, z1), (x1, y1, z1), (x1, y1, z0), (x0, y1, z0)], (0, 1, 0), uv, material)
    quad([(x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)], (0, -1, 0), uv, material)


quad([(-2, 0, 2), (2, 0, 2), (2, 0, -2), (-2, 0, -2)], (0, 1, 0), [(0, 0), (4, 0), (4, 4), (0, 4)], "floor")
quad([(-2, 2.5, -2), (2, 2.5, -2), (2, 2.5, 2), (-2, 2.5, 2)], (0, -1, 0), [(0, 0), (1, 0), (1, 1), (0, 1)], "walls")
quad([(-2, 0, -2), (2, 0, -2), (2, 2.5, -2), (-2, 2.5, -2)], (0, 0, 1), [(0, 0), (1, 0), (1, 1), (0, 1)], "walls")
quad([(-2, 0, 2), (-2, 0, -2), (-2, 2.5, -2), (-2, 2.5, 2)], (1, 0, 0), [(0, 0), (1, 0), (1, 1), (0, 1)], "red")
quad([(2, 0, -2), (2, 0, 2), (2, 2.5, 2), (2, 2.5, -2)], (-1, 0, 0), [(0, 0), (1, 0), (1, 1), (0, 1)], "walls")
quad([(-0.5, 2.49, -0.5), (0.5, 2.49, -0.5), (0.5, 2.49, 0.5), (-0.5, 2.49, 0.5)], (0, -1, 0), [(0, 0), (1, 0), (1, 1), (0, 1)], "lamp")
box((-1.4, 0, -1.4), (-0.6, 0.8, -0.6), "crate")
box((0.7, 0, -1.2), (1.3, 0.05, -0.6), "metal")

with open("room.obj", "w") as f:
    f.write("# A small textured room for scenes/textured_room.toml (written by make_assets.py)\n")
    f.write("mtllib room.mtl\n")
    for p in v:
        f.write("v %g %g %g\n" % p)
    for t in vt:
        f.write("vt %g %g\n" % t)
    for n in vn:
        f.write("vn %g %g %g\n" % n)
    current = None
    for material, corners in faces:
        if material != current:
            f.write("o %s\nusemtl %s\n" % (material, material))
            current = material
        f.write("f " + " ".join("%d/%d/%d" % c for c in corners) + "\n")

with open("room.mtl", "w") as f:
    f.write("""# Materials of room.obj (written by make_assets.py)
newmtl floor
Kd 0.8 0.8 0.8
map_Kd floor.png

newmtl walls
Kd 0.75 0.72 0.68

newmtl red
Kd 0.6 0.12 0.1

newmtl crate
Kd 0.8 0.8 0.8
map_Kd crate.png

newmtl metal
Kd 0 0 0
Ks 0.9 0.85 0.8
Ns 300
illum 3

newmtl lamp
Kd 0 0 0
Ke 12 11 9
""")
