"""Reference renders of the Cornell box with Mitsuba 3 (an independent renderer),
for crates/dasr-render/tests/scene_reference.rs.

`box`: Mitsuba's own `mi.cornell_box()` scene. `spheres`: the same box with its
two boxes replaced by a mirror sphere and a glass sphere, the UV spheres
tessellated exactly as dasr's `shapes::uv_sphere(centre, 0.3, 64, 32)` does
(`showcase::cornell_spheres()`). `rough`: those spheres made a GGX conductor
of alpha 0.2 (F = 1) and a GGX dielectric of alpha 0.1. All with max_depth 5 and a box pixel filter, to
match dasr's settings.

    python3 -m venv mi && mi/bin/pip install mitsuba numpy
    mi/bin/python mitsuba3_cornell_box.py box 64 1024
    mi/bin/python mitsuba3_cornell_box.py spheres 64 4096
    mi/bin/python mitsuba3_cornell_box.py rough 64 1024

printed (Mitsuba 3.9.1, scalar_rgb):
    box:     mean [0.22718173 0.13871387 0.05955231]
    spheres: mean [0.24949157 0.15208037 0.06567875]
    rough:   mean [0.24688493 0.15076557 0.06515373]
and the 4 x 4 block means that are the constants in the test.
"""
import math
import sys
import time

import mitsuba as mi
import numpy as np

mi.set_variant('scalar_rgb')


def uv_sphere_obj(path, centre, radius, segments=64, rings=32):
    """dasr's shapes::uv_sphere: a (segments+1) x (rings+1) grid, triangles
    (a, b, c), (a, c, d) per cell, flipped to agree with the vertex normals,
    zero-area ones skipped."""
    pos, nor = [], []
    for j in range(rings + 1):
        for i in range(segments + 1):
            phi, theta = i / segments * 2 * math.pi, j / rings * math.pi
            n = (math.sin(theta) * math.cos(phi), -math.cos(theta), -math.sin(theta) * math.sin(phi))
            nor.append(n)
            pos.append(tuple(c + radius * x for c, x in zip(centre, n)))
    sub = lambda a, b: [x - y for x, y in zip(a, b)]
    cross = lambda a, b: [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    dot = lambda a, b: sum(x * y for x, y in zip(a, b))
    tris = []
    def tri(a, b, c):
        e1, e2, e3 = sub(pos[b], pos[a]), sub(pos[c], pos[a]), sub(pos[c], pos[b])
        ng = cross(e1, e2)
        scale = max(dot(e1, e1), dot(e2, e2), dot(e3, e3))
        if math.sqrt(dot(ng, ng)) <= 1e-6 * scale:
            return
        ns = [nor[a][k] + nor[b][k] + nor[c][k] for k in range(3)]
        tris.append((a, c, b) if dot(ng, ns) < 0 else (a, b, c))
    row = segments + 1
    for j in range(rings):
        for i in range(segments):
            a = j * row + i
            tri(a, a + 1, a + row + 1)
            tri(a, a + row + 1, a + row)
    with open(path, 'w') as f:
        f.writelines('v %.9g %.9g %.9g\n' % p for p in pos)
        f.writelines('vn %.9g %.9g %.9g\n' % n for n in nor)
        f.writelines('f %d//%d %d//%d %d//%d\n' % (a + 1, a + 1, b + 1, b + 1, c + 1, c + 1) for a, b, c in tris)


which, size, spp = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
d = mi.cornell_box()
d['integrator']['max_depth'] = 5
d['sensor']['film']['width'] = size
d['sensor']['film']['height'] = size
d['sensor']['film']['rfilter'] = {'type': 'box'}
d['sensor']['sampler'] = {'type': 'independent', 'sample_count': spp}
if which in ('spheres', 'rough'):
    del d['small-box'], d['large-box']
    uv_sphere_obj('mirror_sphere.obj', (-0.42, -0.7, -0.3), 0.3)
    uv_sphere_obj('glass_sphere.obj', (0.42, -0.7, 0.3), 0.3)
    d['mirror'] = {'type': 'obj', 'filename': 'mirror_sphere.obj', 'face_normals': False,
                   'bsdf': {'type': 'conductor', 'material': 'none',
                            'specular_reflectance': {'type': 'rgb', 'value': [1, 1, 1]}}}
    d['glass'] = {'type': 'obj', 'filename': 'glass_sphere.obj', 'face_normals': False,
                  'bsdf': {'type': 'dielectric', 'int_ior': 1.5, 'ext_ior': 1.0}}
if which == 'rough':
    d['mirror']['bsdf'] = {'type': 'roughconductor', 'material': 'none', 'distribution': 'ggx', 'alpha': 0.2,
                           'specular_reflectance': {'type': 'rgb', 'value': [1, 1, 1]}}
    d['glass']['bsdf'] = {'type': 'roughdielectric', 'distribution': 'ggx', 'alpha': 0.1, 'int_ior': 1.5, 'ext_ior': 1.0}
scene = mi.load_dict(d)
t = time.time()
img = np.array(mi.render(scene, spp=spp))
print(which, 'time', time.time() - t, 'mean', img.reshape(-1, 3).mean(0))
blocks = img.reshape(4, size // 4, 4, size // 4, 3).mean((1, 3))
for r in range(4):
    print('    [' + ', '.join('[%.5f, %.5f, %.5f]' % tuple(blocks[r, c]) for c in range(4)) + '],')
