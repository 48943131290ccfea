#!/usr/bin/python3
# Usage: bench/render_ply.py OUT.png PLY,AZIMUTH,ELEVATION [PLY,AZ,EL ...]
# (for checking `specl2 export` output without a mesh viewer; needs numpy)
# minimal PLY (specl2 export, binary) -> PNG renderer: orthographic, z-buffer, flat shading
import sys, struct, zlib, numpy as np
def die(msg):  # bad input: one line, exit 2
    sys.stderr.write(msg + '\n')
    sys.exit(2)
def read_ply(p):
    b = open(p, 'rb').read()
    h = b.index(b'end_header\n') + 11
    head = b[:h].decode().split('\n')
    nv = int([l for l in head if l.startswith('element vertex')][0].split()[2])
    nf = int([l for l in head if l.startswith('element face')][0].split()[2])
    v = np.frombuffer(b, dtype=np.dtype([('x','<f4'),('y','<f4'),('z','<f4'),('r','u1'),('g','u1'),('b','u1')]), count=nv, offset=h)
    f = np.frombuffer(b, dtype=np.dtype([('n','u1'),('i','<i4',3)]), count=nf, offset=h+15*nv)
    return np.stack([v['x'],v['y'],v['z']],1).astype(float), np.stack([v['r'],v['g'],v['b']],1).astype(float), f['i']
def render(P, C, F, view, W=420, H=420):
    # view: (azimuth, elevation) degrees
    az, el = np.radians(view)
    Rz = np.array([[np.cos(az), -np.sin(az), 0], [np.sin(az), np.cos(az), 0], [0, 0, 1]])
    Rx = np.array([[1, 0, 0], [0, np.cos(el), -np.sin(el)], [0, np.sin(el), np.cos(el)]])
    Q = (P - P.mean(0)) @ (Rx @ Rz).T
    s = 0.9 * min(W, H) / 2 / np.abs(Q[:, [0, 2]]).max()
    X = W / 2 + s * Q[:, 0]; Y = H / 2 - s * Q[:, 2]; Z = Q[:, 1]
    img = np.full((H, W, 3), 255.0); zb = np.full((H, W), np.inf)
    n = np.cross(Q[F[:, 1]] - Q[F[:, 0]], Q[F[:, 2]] - Q[F[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-30
    shade = 0.35 + 0.65 * np.abs(n[:, 1])
    for t in range(len(F)):
        i = F[t]; xs = X[i]; ys = Y[i]
        x0, x1 = int(max(0, np.floor(xs.min()))), int(min(W - 1, np.ceil(xs.max())))
        y0, y1 = int(max(0, np.floor(ys.min()))), int(min(H - 1, np.ceil(ys.max())))
        if x1 < x0 or y1 < y0: continue
        gx, gy = np.meshgrid(np.arange(x0, x1 + 1) + 0.5, np.arange(y0, y1 + 1) + 0.5)
        d = (ys[1] - ys[2]) * (xs[0] - xs[2]) + (xs[2] - xs[1]) * (ys[0] - ys[2])
        if abs(d) < 1e-12: continue
        a = ((ys[1] - ys[2]) * (gx - xs[2]) + (xs[2] - xs[1]) * (gy - ys[2])) / d
        b = ((ys[2] - ys[0]) * (gx - xs[2]) + (xs[0] - xs[2]) * (gy - ys[2])) / d
        c = 1 - a - b
        m = (a >= 0) & (b >= 0) & (c >= 0)
        if not m.any(): continue
        z = a * Z[i[0]] + b * Z[i[1]] + c * Z[i[2]]
        sub = zb[y0:y1 + 1, x0:x1 + 1]
        m &= z < sub
        col = (a[..., None] * C[i[0]] + b[..., None] * C[i[1]] + c[..., None] * C[i[2]]) * shade[t]
        sub[m] = z[m]
        img[y0:y1 + 1, x0:x1 + 1][m] = col[m]
    return img
def png(path, img):
    img = np.clip(img, 0, 255).astype(np.uint8); H, W, _ = img.shape
    raw = b''.join(b'\x00' + img[y].tobytes() for y in range(H))
    def chunk(t, d): return struct.pack('>I', len(d)) + t + d + struct.pack('>I', zlib.crc32(t + d) & 0xffffffff)
    open(path, 'wb').write(b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', W, H, 8, 2, 0, 0, 0)) + chunk(b'IDAT', zlib.compress(raw, 6)) + chunk(b'IEND', b''))
if len(sys.argv) < 3 or sys.argv[1] in ('-h', '--help'):
    sys.stderr.write('usage: bench/render_ply.py OUT.png PLY,AZIMUTH,ELEVATION [PLY,AZ,EL ...]\n')
    sys.exit(0 if len(sys.argv) > 1 and sys.argv[1] in ('-h', '--help') else 2)
out = sys.argv[1]; views = []
for arg in sys.argv[2:]:
    try:
        p, az, el = arg.split(',')
        az, el = float(az), float(el)
    except ValueError:
        die("render_ply.py: '%s' is not PLY,AZIMUTH,ELEVATION (degrees)" % arg)
    try:
        P, C, F = read_ply(p)
    except (OSError, ValueError, IndexError) as e:
        die('render_ply.py: %s: not a binary PLY of specl2 export (%s)' % (p, e))
    views.append(render(P, C, F, (az, el)))
png(out, np.concatenate(views, 1))
