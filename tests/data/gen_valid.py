#!/usr/bin/env python3
"""Write tests/data/valid/: the 80-face icosphere (analytic/icosphere_80faces.off)
and a quad cube in every format specl2 reads, with a writer independent of
the C readers. Run from tests/data: python3 gen_valid.py /path/to/shared/data"""
import base64, gzip, struct, sys, zlib

data = sys.argv[1] if len(sys.argv) > 1 else '../../../shared/data'
lines = [l.split() for l in open(data + '/analytic/icosphere_80faces.off') if l.strip() and not l.startswith('#')]
nv, nf = int(lines[1][0]), int(lines[1][1])
V = [tuple(float(x) for x in l[:3]) for l in lines[2:2 + nv]]
F = [tuple(int(x) for x in l[1:4]) for l in lines[2 + nv:2 + nv + nf]]
out = 'valid/'

def w(name, b, mode='wb'):
    with open(out + name, mode) as f:
        f.write(b)

# OBJ with normals, texture coordinates and relative indices in half the faces
s = ['# icosphere 80', 'o sphere']
for v in V:
    s.append('v %r %r %r' % v)
    s.append('vn %r %r %r' % v)
for i, f in enumerate(F):
    if i % 2:
        s.append('f ' + ' '.join('%d//%d' % (k + 1, k + 1) for k in f))
    else:
        s.append('f ' + ' '.join('%d' % (k - nv) for k in f))
w('icosphere_80.obj', ('\n'.join(s) + '\n').encode())

# PLY binary little endian (float, uchar/int lists) and ascii (double)
h = 'ply\nformat binary_little_endian 1.0\nelement vertex %d\nproperty float x\nproperty float y\nproperty float z\nelement face %d\nproperty list uchar int vertex_indices\nend_header\n' % (nv, nf)
b = h.encode() + b''.join(struct.pack('<3f', *v) for v in V) + b''.join(struct.pack('<B3i', 3, *f) for f in F)
w('icosphere_80_le.ply', b)
h = 'ply\nformat ascii 1.0\ncomment python\nelement vertex %d\nproperty double x\nproperty double y\nproperty double z\nelement face %d\nproperty list uchar uint vertex_indices\nend_header\n' % (nv, nf)
w('icosphere_80_ascii.ply', (h + ''.join('%r %r %r\n' % v for v in V) + ''.join('3 %d %d %d\n' % f for f in F)).encode())

# STL binary and ascii
b = b'python binary stl'.ljust(80, b' ') + struct.pack('<I', nf)
for f in F:
    b += struct.pack('<3f', 0, 0, 0) + b''.join(struct.pack('<3f', *V[k]) for k in f) + b'\0\0'
w('icosphere_80_bin.stl', b)
s = ['solid ico']
for f in F:
    s += ['facet normal 0 0 0', ' outer loop'] + ['  vertex %r %r %r' % V[k] for k in f] + [' endloop', 'endfacet']
s.append('endsolid ico')
w('icosphere_80_ascii.stl', ('\n'.join(s) + '\n').encode())

# FreeSurfer
b = b'\xff\xff\xfe' + b'created by python on today\n\n' + struct.pack('>2i', nv, nf)
b += b''.join(struct.pack('>3f', *v) for v in V) + b''.join(struct.pack('>3i', *f) for f in F)
w('lh.icosphere_80', b)

# VTK ascii (classic) and binary (5.1 layout)
s = ['# vtk DataFile Version 3.0', 'ico', 'ASCII', 'DATASET POLYDATA', 'POINTS %d double' % nv]
s += ['%r %r %r' % v for v in V]
s += ['POLYGONS %d %d' % (nf, 4 * nf)] + ['3 %d %d %d' % f for f in F]
w('icosphere_80_ascii.vtk', ('\n'.join(s) + '\n').encode())
b = ('# vtk DataFile Version 5.1\nico\nBINARY\nDATASET POLYDATA\nPOINTS %d float\n' % nv).encode()
b += b''.join(struct.pack('>3f', *v) for v in V) + b'\n'
b += ('POLYGONS %d %d\nOFFSETS vtktypeint64\n' % (nf + 1, 3 * nf)).encode()
b += b''.join(struct.pack('>q', 3 * i) for i in range(nf + 1)) + b'\nCONNECTIVITY vtktypeint64\n'
b += b''.join(struct.pack('>3q', *f) for f in F) + b'\n'
w('icosphere_80_bin51.vtk', b)

# GIfTI, base64 + zlib encoded, and the same gzipped as a whole
def da(intent, dtype, dims, raw):
    enc = base64.b64encode(zlib.compress(raw)).decode()
    return ('<DataArray Intent="%s" DataType="%s" ArrayIndexingOrder="RowMajorOrder" Dimensionality="2" '
            'Dim0="%d" Dim1="3" Encoding="GZipBase64Binary" Endian="LittleEndian" ExternalFileName="" '
            'ExternalFileOffset=""><Data>%s</Data></DataArray>\n' % (intent, dtype, dims, enc))
x = '<?xml version="1.0" encoding="UTF-8"?>\n<GIFTI Version="1.0" NumberOfDataArrays="2">\n'
x += da('NIFTI_INTENT_POINTSET', 'NIFTI_TYPE_FLOAT32', nv, b''.join(struct.pack('<3f', *v) for v in V))
x += da('NIFTI_INTENT_TRIANGLE', 'NIFTI_TYPE_INT32', nf, b''.join(struct.pack('<3i', *f) for f in F))
x += '</GIFTI>\n'
w('icosphere_80.gii', x.encode())
w('icosphere_80.gii.gz', gzip.compress(x.encode(), mtime=0))

# A cube of 6 quads (OFF with comments and OBJ): 8 vertices, 12 triangles
C = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
Q = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
s = ['OFF', '# a unit cube of quads', '8 6 12'] + ['%d %d %d' % c for c in C] + ['4 %d %d %d %d' % q for q in Q]
w('cube_quads.off', ('\n'.join(s) + '\n').encode())
s = ['v %d %d %d' % c for c in C] + ['f ' + ' '.join(str(k + 1) for k in q) for q in Q]
w('cube_quads.obj', ('\n'.join(s) + '\n').encode())

# GIfTI, plain Base64Binary, float64 big-endian coordinates in column-major order
def da2(intent, dtype, dims, raw, order, endian):
    return ('<DataArray Intent="%s" DataType="%s" ArrayIndexingOrder="%s" Dimensionality="2" '
            'Dim0="%d" Dim1="3" Encoding="Base64Binary" Endian="%s" ExternalFileName="" '
            'ExternalFileOffset=""><Data>%s</Data></DataArray>\n'
            % (intent, dtype, order, dims, endian, base64.b64encode(raw).decode()))
cols = [v[c] for c in range(3) for v in V]
x = '<?xml version="1.0" encoding="UTF-8"?>\n<GIFTI Version="1.0" NumberOfDataArrays="2">\n'
x += da2('NIFTI_INTENT_POINTSET', 'NIFTI_TYPE_FLOAT64', nv, struct.pack('>%dd' % len(cols), *cols), 'ColumnMajorOrder', 'BigEndian')
x += da2('NIFTI_INTENT_TRIANGLE', 'NIFTI_TYPE_INT32', nf, b''.join(struct.pack('<3i', *f) for f in F), 'RowMajorOrder', 'LittleEndian')
x += '</GIFTI>\n'
w('icosphere_80_b64_be_f64_col.gii', x.encode())
