"""Reference render of the Cornell box with Mitsuba 3 (an independent renderer),
for crates/dasr-render/tests/scene_reference.rs. Mitsuba's own `mi.cornell_box()`
scene, with max_depth 5 and a box pixel filter to match dasr's settings.

    python3 -m venv mi && mi/bin/pip install mitsuba numpy
    mi/bin/python mitsuba3_cornell_box.py scalar_rgb 64 1024

printed (Mitsuba 3.9.1, scalar_rgb): mean [0.22718173 0.13871387 0.05955231];
the 4 x 4 block means of the saved image are the constants in the test.
"""
import mitsuba as mi, numpy as np, sys, time
mi.set_variant(sys.argv[1] if len(sys.argv) > 1 else 'scalar_rgb')
d = mi.cornell_box()
size, spp = int(sys.argv[2]), int(sys.argv[3])
d['integrator']['max_depth'] = 5
d['sensor']['film']['width'] = size
d['sensor']['film']['height'] = size
d['sensor']['film']['rfilter'] = {'type': 'box'}
d['sensor']['sampler'] = {'type': 'independent', 'sample_count': spp}
scene = mi.load_dict(d)
t = time.time()
img = np.array(mi.render(scene, spp=spp))
print('mitsuba time', time.time() - t, 'mean', img.reshape(-1, 3).mean(0))
np.save('mi_cornell_%d.npy' % size, img)
