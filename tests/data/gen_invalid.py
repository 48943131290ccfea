#!/usr/bin/env python3
"""Write the `input` (and `opts`) files of tests/data/invalid/<case>/.
The expected `error` files are written by hand, checked against the
messages; new cases can also be added as folders without this script."""
import gzip, os, struct

cases = {}
def case(name, data, opts=None):
    cases[name] = (data if isinstance(data, bytes) else data.encode(), opts)

TET_V = '0 0 0\n1 0 0\n0 1 0\n0 0 1\n'
TET_F = '3 0 2 1\n3 0 1 3\n3 1 2 3\n3 0 3 2\n'
TET = 'OFF\n4 4 6\n' + TET_V + TET_F

# ---- generic
case('empty', b'')
case('unknown_format', 'hello world\nthis is not a mesh\n')
case('binary_garbage', bytes(range(256))[::3] + b'\x00' * 10)
case('gzip_truncated', gzip.compress(TET.encode(), mtime=0)[:30])
case('gzip_corrupt', b'\x1f\x8b\x08\x00' + b'\x00' * 6 + b'\xff' * 40)
# a whole gzip member, then bytes that are not gzip (zeros would be padding)
case('gzip_trailing_garbage', gzip.compress(TET.encode(), mtime=0) + b'\x00\x00appended junk\n')
# ---- OFF
case('off_truncated_vertices', 'OFF\n5 5 0\n0 0 0\n1 0 0\n')
case('off_lying_header', 'OFF\n2000000000 1 0\n0 0 0\n')
case('off_lying_faces', 'OFF\n4 100000 0\n' + TET_V + '3 0 1 2\n')
case('off_bad_coordinate', 'OFF\n4 4 6\n0 0 0\n1 0 0\n0 abc 0\n0 0 1\n' + TET_F)
case('off_missing_coordinate', 'OFF\n4 4 6\n0 0 0\n1 0\n0 1 0\n0 0 1\n' + TET_F)
case('off_bad_counts', 'OFF\nfour 4 6\n' + TET_V + TET_F)
case('off_face_two_vertices', 'OFF\n4 4 6\n' + TET_V + '3 0 2 1\n2 0 1\n3 1 2 3\n3 0 3 2\n')
case('off_face_claims_many', 'OFF\n4 4 6\n' + TET_V + '1000000 0 2 1\n3 0 1 3\n3 1 2 3\n3 0 3 2\n')
case('off_bad_index', 'OFF\n4 4 6\n' + TET_V + '3 0 2 1\n3 0 x 3\n3 1 2 3\n3 0 3 2\n')
case('off_missing_faces', 'OFF\n4 4 6\n' + TET_V + '3 0 2 1\n')
case('off_4d', '4OFF\n4 4 6\n' + TET_V + TET_F)
case('off_vertex_limit', TET, 'max_vertices 3\n')
case('off_face_limit', TET, 'max_faces 3\n')
case('off_huge_index', 'OFF\n4 4 6\n' + TET_V + '3 0 2 99999999999999999999\n3 0 1 3\n3 1 2 3\n3 0 3 2\n')
# ---- OBJ
OBJ_V = 'v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n'
case('obj_bad_vertex', 'v 0 0 0\nv 1 0\nv 0 1 0\n')
case('obj_zero_index', OBJ_V + 'f 0 1 2\n')
case('obj_relative_before_first', OBJ_V + 'f -1 -2 -5\n')
case('obj_face_two_corners', OBJ_V + 'f 1 3 2\nf 1 2\n')
case('obj_garbage_index', OBJ_V + 'f 1/1/1 a/2/2 3/3/3\n')
# ---- PLY
PLY_H = 'ply\nformat %s 1.0\nelement vertex %d\nproperty float x\nproperty float y\nproperty float z\nelement face %d\nproperty list uchar int vertex_indices\nend_header\n'
tet_v = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
tet_f = [(0, 2, 1), (0, 1, 3), (1, 2, 3), (0, 3, 2)]
def ply_bin(nv, nf, vs, fs):
    b = (PLY_H % ('binary_little_endian', nv, nf)).encode()
    b += b''.join(struct.pack('<3f', *v) for v in vs)
    b += b''.join(struct.pack('<B%di' % len(f), len(f), *f) for f in fs)
    return b
case('ply_unknown_format', (PLY_H % ('binary_middle_endian', 4, 4)) + '0 0 0\n')
case('ply_no_end_header', 'ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n')
case('ply_lying_count', ply_bin(2000000000, 4, tet_v, tet_f))
case('ply_truncated_list', ply_bin(4, 4, tet_v, tet_f[:3]) + struct.pack('<B', 200) + struct.pack('<3i', 0, 3, 2))
case('ply_unknown_type', 'ply\nformat ascii 1.0\nelement vertex 4\nproperty float128 x\nend_header\n')
case('ply_no_z', 'ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nend_header\n')
case('ply_no_vertex_indices', 'ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int corners\nend_header\n0 0 0\n3 0 0 0\n')
b = (PLY_H.replace('uchar int', 'char int') % ('binary_little_endian', 4, 1)).encode()
b += b''.join(struct.pack('<3f', *v) for v in tet_v) + struct.pack('<b', -1) + b'\0' * 12
case('ply_negative_list', b)
case('ply_ascii_bad_number', (PLY_H % ('ascii', 4, 4)) + '0 0 0\n1 0 0\n0 1 zero\n0 0 1\n' + TET_F)
case('ply_float_index_list', 'ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nelement face 4\nproperty list uchar float vertex_indices\nend_header\n')
case('ply_no_format', 'ply\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nend_header\n')
# ---- STL
def stl_bin(n_claim, tris):
    b = b'binary stl'.ljust(80, b' ') + struct.pack('<I', n_claim)
    for t in tris:
        b += struct.pack('<12fH', 0, 0, 1, *[c for v in t for c in v], 0)
    return b
tris = [[tet_v[i] for i in f] for f in tet_f]
case('stl_binary_wrong_count', stl_bin(5, tris))
case('stl_binary_truncated', stl_bin(4, tris)[:-20])
case('stl_ascii_missing_endloop', 'solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendfacet\nendsolid t\n')
case('stl_ascii_bad_vertex', 'solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 x\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n')
case('stl_ascii_two_vertices', 'solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\nendfacet\nendsolid t\n')
# ---- FreeSurfer
def fs(nv, nf, vs, fs_, text=b'created by test on today\n\n', magic=b'\xff\xff\xfe'):
    return magic + text + struct.pack('>2i', nv, nf) + b''.join(struct.pack('>3f', *v) for v in vs) + b''.join(struct.pack('>3i', *f) for f in fs_)
case('fs_lying_header', fs(2000000000, 4, tet_v, tet_f))
case('fs_truncated_faces', fs(4, 4, tet_v, tet_f)[:-6])
case('fs_no_header_end', b'\xff\xff\xfecreated by test on today\n')
case('fs_quad', fs(4, 4, tet_v, tet_f, magic=b'\xff\xff\xfd'))
case('fs_negative_counts', fs(-4, 4, [], []))
# ---- VTK
VTK_H = '# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\n'
VTK_P = 'POINTS 4 float\n0 0 0 1 0 0 0 1 0 0 0 1\n'
case('vtk_not_polydata', '# vtk DataFile Version 3.0\nt\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 2 2 2\n')
UG_H = '# vtk DataFile Version 4.2\nt\nASCII\nDATASET UNSTRUCTURED_GRID\n' + VTK_P
# (found by fuzzing: an empty cell once passed NULL to memcpy)
case('vtk_ug_empty_cell', UG_H + 'CELLS 1 1\n0\nCELL_TYPES 1\n1\n')
case('vtk_ug_tetra', UG_H + 'CELLS 2 9\n3 0 2 1\n4 0 1 2 3\nCELL_TYPES 2\n5\n10\n')
case('vtk_ug_no_types', UG_H + 'CELLS 4 16\n' + TET_F + 'POINT_DATA 4\n')
case('vtk_ug_type_count', UG_H + 'CELLS 4 16\n' + TET_F + 'CELL_TYPES 3\n5 5 5\n')
case('vtk_ug_bad_triangle', UG_H + 'CELLS 4 17\n' + TET_F.replace('3 0 3 2', '4 0 3 2 1') + 'CELL_TYPES 4\n5 5 5 5\n')
case('vtk_lying_points', VTK_H + 'POINTS 2000000000 float\n0 0 0\n')
case('vtk_bad_cell_size', VTK_H + VTK_P + 'POLYGONS 4 17\n3 0 2 1\n3 0 1 3\n3 1 2 3\n3 0 3 2\n')
case('vtk_cell_overflow', VTK_H + VTK_P + 'POLYGONS 1 4\n7 0 1 2\n')
case('vtk_bad_offsets', '# vtk DataFile Version 5.1\nt\nASCII\nDATASET POLYDATA\n' + VTK_P + 'POLYGONS 3 6\nOFFSETS vtktypeint64\n0 4 3\nCONNECTIVITY vtktypeint64\n0 2 1 0 1 3\n')
case('vtk_no_points', VTK_H + 'POLYGONS 1 4\n3 0 1 2\n')
case('vtk_bad_type', VTK_H + 'POINTS 4 float16\n0 0 0\n')
case('vtk_binary_truncated', b'# vtk DataFile Version 3.0\nt\nBINARY\nDATASET POLYDATA\nPOINTS 4 float\n' + struct.pack('>5f', 0, 0, 0, 1, 0))
case('vtk_bad_mode', '# vtk DataFile Version 3.0\nt\nTEXT\nDATASET POLYDATA\n')
case('vtk_unknown_section', VTK_H + VTK_P + 'CELLS 1 4\n3 0 1 2\n')
# ---- GIfTI
def gii(*arrays):
    x = '<?xml version="1.0" encoding="UTF-8"?>\n<GIFTI Version="1.0" NumberOfDataArrays="%d">\n' % len(arrays)
    for intent, dtype, d0, d1, text in arrays:
        x += ('<DataArray Intent="%s" DataType="%s" ArrayIndexingOrder="RowMajorOrder" Dimensionality="2" '
              'Dim0="%d" Dim1="%d" Encoding="ASCII" Endian="LittleEndian" ExternalFileName="" '
              'ExternalFileOffset="">\n<Data>%s</Data>\n</DataArray>\n' % (intent, dtype, d0, d1, text))
    return x + '</GIFTI>\n'
P = ('NIFTI_INTENT_POINTSET', 'NIFTI_TYPE_FLOAT32', 4, 3, '0 0 0 1 0 0 0 1 0 0 0 1')
T = ('NIFTI_INTENT_TRIANGLE', 'NIFTI_TYPE_INT32', 4, 3, '0 2 1 0 1 3 1 2 3 0 3 2')
good = gii(P, T)
case('gifti_not_wellformed', good[:len(good) // 2])
case('gifti_external', good.replace('Encoding="ASCII"', 'Encoding="ExternalFileBinary"').replace('ExternalFileName=""', 'ExternalFileName="/etc/passwd"'))
# (found by fuzzing: libgiftiio reads a named external file while it parses,
# whatever the Encoding, before any check; from /dev/zero that was 600 MB)
case('gifti_external_ascii', good.replace('Dim0="4" Dim1="3" Encoding="ASCII" Endian="LittleEndian" ExternalFileName=""',
                                          'Dim0="50000000" Dim1="3" Encoding="ASCII" Endian="LittleEndian" ExternalFileName="/dev/zero"', 1))
# (found by fuzzing: on such attributes libgiftiio prints to stderr, then half reads the file)
case('gifti_bad_encoding', good.replace('Encoding="ASCII"', 'Encoding="Hex"', 1))
case('gifti_missing_dim', good.replace(' Dim1="3"', '', 1))
case('gifti_no_count', good.replace(' NumberOfDataArrays="2"', ''))
# (found by review: libgiftiio reads a short array's missing values as 0, without a word)
case('gifti_short_ascii', good.replace('Dim0="4" Dim1="3" Encoding="ASCII"', 'Dim0="5" Dim1="3" Encoding="ASCII"', 1))
case('gifti_bad_token', good.replace('0 0 0 1 0 0', '0 0 0 1 x 0', 1))
import base64 as _b64, zlib as _zlib
_pts = struct.pack('<12f', 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1)
def _enc(kind, raw):
    return good.replace('Encoding="ASCII" Endian="LittleEndian" ExternalFileName="" ExternalFileOffset="">\n<Data>0 0 0 1 0 0 0 1 0 0 0 1</Data>',
                        'Encoding="%s" Endian="LittleEndian" ExternalFileName="" ExternalFileOffset="">\n<Data>%s</Data>' % (kind, _b64.b64encode(raw).decode()), 1)
case('gifti_short_base64', _enc('Base64Binary', _pts[:40]))
case('gifti_short_gzip', _enc('GZipBase64Binary', _zlib.compress(_pts[:40])))
case('gifti_dims_overflow', good.replace('Dimensionality="2" Dim0="4" Dim1="3"', 'Dimensionality="4" Dim0="65536" Dim1="65536" Dim2="65536" Dim3="65536"', 1))
case('gifti_no_pointset', gii(('NIFTI_INTENT_SHAPE', 'NIFTI_TYPE_FLOAT32', 4, 1, '1 2 3 4')))
case('gifti_lying_dims', gii(('NIFTI_INTENT_POINTSET', 'NIFTI_TYPE_FLOAT32', 2000000000, 3, '0 0 0'), T))
case('gifti_no_triangles', gii(P))
# (found by fuzzing: libgiftiio leaks memory on a second Data element)
case('gifti_two_data', good.replace('</Data>\n</DataArray>\n<DataArray Intent="NIFTI_INTENT_TRIANGLE"', '</Data>\n<Data>', 1).replace(' DataType="NIFTI_TYPE_INT32"', '', 1).split('ArrayIndexingOrder="RowMajorOrder" Dimensionality="2" Dim0="4" Dim1="3" Encoding="ASCII" Endian="LittleEndian" ExternalFileName="" ExternalFileOffset="">\n<Data>0 2')[0] + '0 2 1 0 1 3 1 2 3 0 3 2</Data>\n</DataArray>\n</GIFTI>\n')
case('gifti_count_mismatch', good.replace('NumberOfDataArrays="2"', 'NumberOfDataArrays="3"'))
case('gifti_wrong_root', good.replace('<GIFTI Version', '<!DOCTYPE GIFTI>\n<SURFACE Version').replace('</GIFTI>', '</SURFACE>'))
case('gifti_bad_shape', gii(('NIFTI_INTENT_POINTSET', 'NIFTI_TYPE_FLOAT32', 6, 2, '0 0 0 1 0 0 0 1 0 0 0 1'), T))
# ---- limits (limit_exceeded) on honest files
case('ply_face_limit', ply_bin(4, 4, tet_v, tet_f), 'max_faces 2\n')
case('stl_face_limit', stl_bin(4, tris), 'max_faces 3\n')
case('fs_vertex_limit', fs(4, 4, tet_v, tet_f), 'max_vertices 3\n')
case('vtk_vertex_limit', VTK_H + VTK_P + 'POLYGONS 4 16\n' + TET_F, 'max_vertices 3\n')
case('gifti_vertex_limit', good, 'max_vertices 3\n')
case('obj_vertex_limit', OBJ_V + 'f 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n', 'max_vertices 3\n')
# ---- validation (mesh.c)
case('mesh_index_out_of_range', 'OFF\n4 4 6\n' + TET_V + '3 0 2 1\n3 0 1 7\n3 1 2 3\n3 0 3 2\n')
case('mesh_negative_index', 'OFF\n4 4 6\n' + TET_V + '3 0 2 1\n3 0 1 -1\n3 1 2 3\n3 0 3 2\n')
case('mesh_repeated_vertex', 'OFF\n4 4 6\n' + TET_V + '3 0 2 1\n3 0 1 3\n3 1 1 3\n3 0 3 2\n')
case('mesh_zero_area', 'OFF\n4 2 0\n0 0 0\n1 0 0\n2 0 0\n0 1 0\n3 0 1 2\n3 0 1 3\n')
case('mesh_duplicate_face', 'OFF\n4 5 6\n' + TET_V + TET_F + '3 1 2 3\n')
case('mesh_no_faces', 'OFF\n4 0 0\n' + TET_V)
case('mesh_two_components', 'OFF\n6 2 0\n0 0 0\n1 0 0\n0 1 0\n5 5 5\n6 5 5\n5 6 5\n3 0 1 2\n3 3 4 5\n')
case('mesh_nan_coordinate', 'OFF\n4 4 6\n0 0 0\n1 0 0\nnan 1 0\n0 0 1\n' + TET_F)
case('mesh_inf_coordinate', 'v 0 0 0\nv 1 0 0\nv 0 1e999 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n')

os.makedirs('invalid', exist_ok=True)
for name, (data, opts) in cases.items():
    d = os.path.join('invalid', name)
    os.makedirs(d, exist_ok=True)
    open(os.path.join(d, 'input'), 'wb').write(data)
    if opts:
        open(os.path.join(d, 'opts'), 'w').write(opts)
print(len(cases), 'cases')
