"""Reference render of scenes/assets/room.obj with Mitsuba 3 (an independent
renderer), for crates/dasr-render/tests/scene_reference.rs: the OBJ's groups
(without the metal plate, whose Schlick conductor Mitsuba has no exact match
for) with the MTL's materials written out by hand, the PNGs as sRGB bitmaps
with bilinear filtering and wrapping, the lamp as an area light; the camera of
scenes/textured_room.toml, square, max_depth 5, box filter.

    mi/bin/python mitsuba3_textured_room.py 64 1024

printed (Mitsuba 3.9.1, scalar_rgb): mean [0.15893844 0.08249474 0.04906972]
and the 4 x 4 block means that are the constants in the test. It writes one
OBJ per group into the current directory.
"""
import mitsuba as mi, numpy as np, sys, time, os
mi.set_variant('scalar_rgb')
src = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'assets') + os.sep
lines = open(src + 'room.obj').read().splitlines()
head = [l for l in lines if l.startswith(('v ', 'vt ', 'vn '))]
groups, cur = {}, None
for l in lines:
    if l.startswith('o '):
        cur = l[2:].strip()
    elif l.startswith('f ') and cur:
        groups.setdefault(cur, []).append(l)
for g, faces in groups.items():
    open(g + '.obj', 'w').write('\n'.join(head + faces) + '\n')
size, spp = int(sys.argv[1]), int(sys.argv[2])
bitmap = lambda f: {'type': 'bitmap', 'filename': src + f, 'filter_type': 'bilinear', 'wrap_mode': 'repeat'}
bsdfs = {
    'floor': {'type': 'diffuse', 'reflectance': bitmap('floor.png')},
    'walls': {'type': 'diffuse', 'reflectance': {'type': 'rgb', 'value': [0.75, 0.72, 0.68]}},
    'red': {'type': 'diffuse', 'reflectance': {'type': 'rgb', 'value': [0.6, 0.12, 0.1]}},
    'crate': {'type': 'diffuse', 'reflectance': bitmap('crate.png')},
    'lamp': {'type': 'diffuse', 'reflectance': {'type': 'rgb', 'value': [0, 0, 0]}},
}
d = {'type': 'scene', 'integrator': {'type': 'path', 'max_depth': 5},
     'sensor': {'type': 'perspective', 'fov_axis': 'smaller', 'fov': 50,
                'to_world': mi.ScalarTransform4f().look_at(origin=[0.6, 1.4, 3.6], target=[0, 0.6, 0], up=[0, 1, 0]),
                'sampler': {'type': 'independent', 'sample_count': spp},
                'film': {'type': 'hdrfilm', 'width': size, 'height': size, 'rfilter': {'type': 'box'}, 'pixel_format': 'rgb'}}}
for g, b in bsdfs.items():
    d[g] = {'type': 'obj', 'filename': g + '.obj', 'face_normals': False, 'bsdf': b}
d['lamp']['emitter'] = {'type': 'area', 'radiance': {'type': 'rgb', 'value': [12, 11, 9]}}
scene = mi.load_dict(d)
t = time.time()
img = np.array(mi.render(scene, spp=spp))
print('time', time.time() - t, 'mean', img.reshape(-1, 3).mean(0))
np.save('mi_room_%d.npy' % size, img)
blocks = img.reshape(4, size // 4, 4, size // 4, 3).mean((1, 3))
for r in range(4):
    print('    [' + ', '.join('[%.5f, %.5f, %.5f]' % tuple(blocks[r, c]) for c in range(4)) + '],')
