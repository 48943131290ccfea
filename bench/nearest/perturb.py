#!/usr/bin/env python3
"""bench/nearest/perturb.py SRC_DIR OUT_DIR [COPIES] [SEED]

Writes COPIES (default 12) smooth perturbations of every OFF mesh in SRC_DIR
to OUT_DIR/<name>_pNN.off: copy j moves every coordinate c by one plane wave,
amp * sin(w . p + phase), with amp = 1%, 2%, 3% or 4% (j mod 4) of the mesh's
largest bounding-box side and random wave vectors of 1-4 periods across it.
Same faces, same vertex order. The session 7 collection of 988 tosca_r5k
shapes: the 76 originals and perturb.py ../shared/data/tosca_r5k OUT 12
20261214, each turned into a spectrum file by `specl2 eigen F -k 30 -o`.
"""
import math
import os
import random
import sys

src, out = sys.argv[1], sys.argv[2]
copies = int(sys.argv[3]) if len(sys.argv) > 3 else 12
rng = random.Random(int(sys.argv[4]) if len(sys.argv) > 4 else 20261214)
os.makedirs(out, exist_ok=True)
names = sorted(f[:-4] for f in os.listdir(src) if f.endswith('.off'))
for name in names:
    toks = open(os.path.join(src, name + '.off')).read().split()
    nv, nf = int(toks[1]), int(toks[2])
    xyz = [[float(t) for t in toks[4 + 3 * i:7 + 3 * i]] for i in range(nv)]
    ft = toks[4 + 3 * nv:]
    lo = [min(p[c] for p in xyz) for c in range(3)]
    hi = [max(p[c] for p in xyz) for c in range(3)]
    size = max(hi[c] - lo[c] for c in range(3))
    for copy in range(copies):
        amp = 0.01 * size * (1 + copy % 4)
        w = [[rng.uniform(1, 4) * 2 * math.pi / size for _ in range(3)] for _ in range(3)]
        ph = [rng.uniform(0, 2 * math.pi) for _ in range(3)]
        with open('%s/%s_p%02d.off' % (out, name, copy), 'w') as f:
            f.write('OFF\n%d %d 0\n' % (nv, nf))
            for p in xyz:
                q = [p[c] + amp * math.sin(w[c][0] * p[0] + w[c][1] * p[1] + w[c][2] * p[2] + ph[c])
                     for c in range(3)]
                f.write('%.9f %.9f %.9f\n' % tuple(q))
            i = 0
            while i < len(ft):
                k = int(ft[i])
                f.write(' '.join(ft[i:i + k + 1]) + '\n')
                i += k + 1
