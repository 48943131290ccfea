#!/usr/bin/env bash
# CLI tests (TAP) of geodesic, evaluate-map, export, segment, sulci,
# refine-map: outputs have a value per input vertex, the PLY reads back,
# known answers (identity map error 0, distance 0 at the source, a map and
# its ZoomOut refinement recover a vertex permutation), bad input exits 2.
# usage: test_surface_cli.sh SPECL2_BINARY
set -u
. "$(dirname "$0")/../jq_strict.sh"
SPECL2=$1
DATA=${SL2_DATA_DIR:?}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
n=0
failed=0
ok() { n=$((n+1)); if [ "$1" = 0 ]; then echo "ok $n - $2"; else echo "not ok $n - $2"; failed=$((failed+1)); fi; }
yes_if() { if "$@" >/dev/null 2>&1; then echo 0; else echo 1; fi; }

ICO=$DATA/analytic/icosphere_1280faces.off   # 642 vertices
BOB=$DATA/classic/bob_small.off              # 250 vertices

# --- geodesic
"$SPECL2" geodesic "$ICO" --source 5 -o "$T/d.txt"; rc=$?
ok $rc "geodesic exits 0"
ok $(yes_if [ "$(wc -l <"$T/d.txt")" = 642 ]) "one distance per vertex"
ok $(yes_if [ "$(sed -n 6p "$T/d.txt")" = 0 ]) "distance 0 at the source (line 6: $(sed -n 6p "$T/d.txt"))"
"$SPECL2" geodesic "$ICO" --source 642 >/dev/null 2>"$T/err"; rc=$?
good=1; [ $rc = 2 ] && grep -q "out of range" "$T/err" && good=0
ok $good "source out of range exits 2: $(cat "$T/err")"
for f in abc 0 1e300; do
  "$SPECL2" geodesic "$ICO" --source 5 --t-factor $f >/dev/null 2>"$T/err"; rc=$?
  ok $([ $rc = 2 ] && [ "$(cat "$T/err")" = "specl2: geodesic: --t-factor needs a number between 1e-6 and 1e6 (the heat time in squared mean edge lengths; default 1), not '$f'; see \`specl2 help\`" ] && echo 0 || echo 1) \
     "geodesic --t-factor $f refused: $(cat "$T/err")"
done

# --- a map with known truth: bob onto a re-ordered copy of itself
/usr/bin/python3 - "$BOB" "$T/bob_perm.off" "$T/perm.txt" <<'PY'
import sys, random
L = open(sys.argv[1]).read().split()
nv, nf = int(L[1]), int(L[2])
V = [L[4 + 3 * i:7 + 3 * i] for i in range(nv)]
F = [L[4 + 3 * nv + 4 * t + 1:4 + 3 * nv + 4 * t + 4] for t in range(nf)]
random.seed(3)
perm = list(range(nv)); random.shuffle(perm)   # new index of old vertex i
W = [None] * nv
for i in range(nv):
    W[perm[i]] = V[i]
with open(sys.argv[2], "w") as f:
    f.write("OFF\n%d %d 0\n" % (nv, nf))
    for v in W: f.write(" ".join(v) + "\n")
    for t in F: f.write("3 %s\n" % " ".join(str(perm[int(x)]) for x in t))
open(sys.argv[3], "w").write("".join("%d\n" % p for p in perm))
PY
"$SPECL2" map "$BOB" "$T/bob_perm.off" -n 12 -o "$T/m.csv" 2>/dev/null; rc=$?
ok $rc "map bob -> re-ordered bob"
out=$("$SPECL2" evaluate-map "$T/m.csv" "$T/bob_perm.off" --truth "$T/perm.txt" --json); rc=$?
ok $rc "evaluate-map --json exits 0"
ok $(yes_if jq -e '.pairs == 250 and .mean < 1e-6 and .curve[0] == 1 and (.curve|length) == 26' <<<"$out") \
   "a map that recovers the permutation has error 0: $(jq -c '{pairs,mean}' <<<"$out")"
# wrong truth (row i names the image of vertex i+1): a non-zero error
/usr/bin/python3 -c "
perm=[int(x) for x in open('$T/perm.txt')]; n=len(perm)
open('$T/wrong.txt','w').write(''.join('%d\\n'%perm[(i+1)%n] for i in range(n)))"
out=$("$SPECL2" evaluate-map "$T/m.csv" "$T/bob_perm.off" --truth "$T/wrong.txt" --json)
ok $(yes_if jq -e '.mean > 0.01 and .curve[0] < 0.05' <<<"$out") "wrong truth: error > 0 ($(jq .mean <<<"$out"))"
# counting a symmetric image: the symmetry file maps the wrong truth back
/usr/bin/python3 - "$T/perm.txt" "$T/sym.txt" <<'PY'
import sys
perm = [int(x) for x in open(sys.argv[1])]
n = len(perm); inv = [0] * n
for i, p in enumerate(perm): inv[p] = i
# target vertex perm[(i+1)%n] -> perm[i]
S = [0] * n
for i in range(n): S[perm[(i + 1) % n]] = perm[i]
open(sys.argv[2], "w").write("".join("%d\n" % s for s in S))
PY
out=$("$SPECL2" evaluate-map "$T/m.csv" "$T/bob_perm.off" --truth "$T/wrong.txt" --symmetry "$T/sym.txt" --json)
ok $(yes_if jq -e '.mean > 0.01 and .mean_sym < 1e-6 and .curve_sym[0] == 1' <<<"$out") \
   "symmetric-aware error counts the mirror image: $(jq -c '{mean,mean_sym}' <<<"$out")"
# row-by-row pairs (TOSCA's A.vts:B.vts, 1-based) where a source vertex has
# two rows: each row is a pair (before, the last row replaced the others)
/usr/bin/python3 - "$T/perm.txt" "$T/a.vts" "$T/b.vts" "$T/bs.vts" <<'PY'
import sys
perm = [int(x) for x in open(sys.argv[1])]
n = len(perm)
A = list(range(n)) + [0]            # source vertex 0 twice
B = perm + [perm[1]]                # its second row names vertex 1's image
S = perm + [perm[0]]                # ... whose "mirror" is vertex 0's image,
S[0] = perm[2]                      # and its first row another mirror: only
                                    # row by row are the two told apart
for path, rows in ((sys.argv[2], A), (sys.argv[3], B), (sys.argv[4], S)):
    open(path, "w").write("".join("%d\n" % (r + 1) for r in rows))
PY
out=$("$SPECL2" evaluate-map "$T/m.csv" "$T/bob_perm.off" --truth "$T/a.vts:$T/b.vts" --errors "$T/pe.csv" --json)
ok $(yes_if jq -e '.pairs == 251 and .mean > 0 and .curve[0] == (250 / 251)' <<<"$out") \
   "A.vts:B.vts: every row is a pair, a source vertex's two rows included: $(jq -c '{pairs,mean,c0:.curve[0]}' <<<"$out")"
got=$(awk -F, '$1 == 0 {printf "%s%s", n++ ? " " : "", ($2 < 1e-9 ? "0" : "wrong")}' "$T/pe.csv")
ok $(yes_if [ "$got" = "0 wrong" ]) "--errors: a row per pair, vertex 0 twice: its true image (error 0), then the wrong one ($got)"
out=$("$SPECL2" evaluate-map "$T/m.csv" "$T/bob_perm.off" --truth "$T/a.vts:$T/b.vts" --symmetry "$T/a.vts:$T/bs.vts" --json)
ok $(yes_if jq -e '.pairs == 251 and .mean_sym < 1e-9 and .curve_sym[0] == 1' <<<"$out") \
   "A.vts:B.sym.vts pairs its rows with --truth's: the mirror of row 251 is counted ($(jq -c '{mean,mean_sym}' <<<"$out"))"
printf '1\n1\n' > "$T/a2.vts"
printf '1\n2\n' > "$T/s2.vts"
"$SPECL2" evaluate-map "$T/m.csv" "$T/bob_perm.off" --truth "$T/a.vts:$T/b.vts" --symmetry "$T/a2.vts:$T/s2.vts" >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q "source vertex 0 (0-based, as in the map; row 2) has two mirror vertices" "$T/err" && echo 0 || echo 1) \
   "a symmetry file out of step with --truth that gives a vertex two mirrors is refused: $(cat "$T/err")"
"$SPECL2" evaluate-map "$T/m.csv" "$T/bob_perm.off" --truth "$T/nonexistent" >/dev/null 2>"$T/err"; rc=$?
ok $(yes_if [ $rc = 2 ]) "missing truth file exits 2"
printf 'a,b\n' > "$T/bad.csv"
"$SPECL2" evaluate-map "$T/bad.csv" "$T/bob_perm.off" --truth identity >/dev/null 2>"$T/err"; rc=$?
good=1; [ $rc = 2 ] && grep -q "not a map" "$T/err" && good=0
ok $good "not a map CSV exits 2: $(cat "$T/err")"

# map CSVs are checked row by row, then against the meshes (exit 2, one line naming MAP.csv:LINE)
with_unused_vertex() { # IN.off OUT.off: IN (an OFF of triangles) plus a vertex no face uses
  /usr/bin/python3 - "$1" "$2" <<'PY'
import sys
L = open(sys.argv[1]).read().split("\n")
nv, nf = int(L[1].split()[0]), int(L[1].split()[1])
open(sys.argv[2], "w").write("\n".join(["OFF", "%d %d 0" % (nv + 1, nf)] + L[2:2 + nv] + ["9 9 9"] + L[2 + nv:2 + nv + nf]) + "\n")
PY
}
map_err() { # EXPECTED-MESSAGE DESCRIPTION COMMAND...
  local want=$1 what=$2; shift 2
  "$@" >/dev/null 2>"$T/err"; local rc=$?
  ok $([ $rc = 2 ] && [ "$(cat "$T/err")" = "$want" ] && echo 0 || echo 1) "$what: $(cat "$T/err")"
}
row2() { { head -1 "$T/m.csv"; echo "$1"; tail -n +3 "$T/m.csv"; } > "$T/bad.csv"; }
for v in 9223372036854775807 4611686018427387904 99999999999; do
  row2 "$v,1,0.5,0.25,0.25,1"
  map_err "specl2: $T/bad.csv:2: source vertex $v is out of range: the map has 250 rows, one per source vertex, numbered 0..249" \
    "evaluate-map: source vertex $v refused" "$SPECL2" evaluate-map "$T/bad.csv" "$T/bob_perm.off" --truth identity
done
# row 2 replaced | the message after "specl2: bad.csv:" | what
while IFS='|' read -r row want what; do
  row2 "$row"
  map_err "specl2: $T/bad.csv:$want" "$what refused" \
    "$SPECL2" evaluate-map "$T/bad.csv" "$T/bob_perm.off" --truth identity
done <<EOF2
0,1,5,-4,0,1|2: weights 5, -4, 0 are not barycentric (each in [0, 1], summing to 1)|weights 5,-4,0
0,1,0.5,nan,0.5,1|2: w1 'nan' is not a finite number|a NaN weight
0,-3,0.5,0.25,0.25,1|2: triangle '-3' is not a triangle number (an integer >= 0)|a negative triangle
0,500,0.5,0.25,0.25,1|2: triangle 500 is not a triangle of $T/bob_perm.off (out of range)|a triangle beyond the target
1,1,0.5,0.25,0.25,1|3: a second row for source vertex 1 (the first is line 2)|a duplicate row
0,1,0.5,0.25|2: 4 fields; a map row has 6: vertex,triangle,w0,w1,w2,nearest_vertex|a short row
EOF2
head -201 "$T/m.csv" > "$T/short.csv"   # 200 rows: a map of another mesh
map_err "specl2: $T/short.csv has 200 rows but $BOB has 250 vertices (a map has a row per source vertex: is $T/short.csv a map from another mesh?)" \
  "export: a map with too few rows for --source refused" \
  "$SPECL2" export "$T/bob_perm.off" --color "map:$T/short.csv" --source "$BOB" -o "$T/o.ply"
row2 "0,1,0.5,0.25,0.25,1"; echo "250,1,0.5,0.25,0.25,1" >> "$T/bad.csv"
map_err "specl2: $T/bad.csv:252: source vertex 250 is out of range: $BOB has 250 vertices" \
  "refine-map: a vertex beyond the source refused (before any eigen-system)" \
  "$SPECL2" refine-map "$T/bad.csv" "$BOB" "$T/bob_perm.off" -o "$T/z.csv"

# --- refine-map keeps a correct map correct
"$SPECL2" refine-map "$T/m.csv" "$BOB" "$T/bob_perm.off" --k0 8 --k1 20 --step 4 -o "$T/z.csv" 2>/dev/null; rc=$?
ok $rc "refine-map exits 0"
out=$("$SPECL2" evaluate-map "$T/z.csv" "$T/bob_perm.off" --truth "$T/perm.txt" --json)
ok $(yes_if jq -e '.mean < 1e-6' <<<"$out") "ZoomOut of the exact map is exact ($(jq .mean <<<"$out"))"

# --- export
for spec in curvature positions eigenfunction:3 "scalar:$T/d.txt"; do
  "$SPECL2" export "$ICO" --color "$spec" -o "$T/o.ply"; rc=$?
  out=$("$SPECL2" info "$T/o.ply" --json)
  good=1; [ $rc = 0 ] && jq -e '.vertices == 642 and .faces == 1280' <<<"$out" >/dev/null && good=0
  ok $good "export --color $spec: PLY reads back with 642 vertices and 1280 faces"
  ok $(yes_if grep -aq "property uchar red" "$T/o.ply") "  and has red/green/blue"
done
"$SPECL2" export "$T/bob_perm.off" --color "map:$T/m.csv" --source "$BOB" -o "$T/o.ply"; rc=$?
ok $rc "export --color map:MAP.csv --source SRC"
cp "$T/o.ply" "$T/o_mesh.ply"
"$SPECL2" eigen "$BOB" -k 3 -o "$T/bob_src.sl2" >/dev/null
"$SPECL2" export "$T/bob_perm.off" --color "map:$T/m.csv" --source "$T/bob_src.sl2" -o "$T/o.ply"; rc=$?
ok $([ $rc = 0 ] && cmp -s "$T/o.ply" "$T/o_mesh.ply" && echo 0 || echo 1) \
    "export --source a spectrum file: the same PLY as with its mesh file"
(S=$(realpath "$SPECL2"); cd "$T" && "$S" export "$ICO" --color curvature -o - >"$T/stdout.ply"); rc=$?
"$SPECL2" export "$ICO" --color curvature -o "$T/o.ply"
ok $([ $rc = 0 ] && cmp -s "$T/stdout.ply" "$T/o.ply" && [ ! -e "$T/-" ] && echo 0 || echo 1) "export -o -: the same PLY on stdout, no file '-'"
"$SPECL2" export "$ICO" --color "labels:$T/nonexistent" -o "$T/o.ply" 2>/dev/null; rc=$?
ok $(yes_if [ $rc = 2 ]) "missing labels file exits 2"
"$SPECL2" export "$ICO" --color bogus -o "$T/o.ply" 2>/dev/null; rc=$?
ok $(yes_if [ $rc = 2 ]) "unknown colour spec exits 2"

map_err "specl2: $T/no/o.ply: cannot create $T/no/o.ply: No such file or directory; check the directory" \
  "export -o in a missing folder: refused before the colours" "$SPECL2" export "$ICO" --color "labels:$T/nonexistent" -o "$T/no/o.ply"

# --- per-vertex text files: any line length; what a file that is not text seems to be
/usr/bin/python3 -c "
import math
open('$T/one.txt','w').write(' '.join('%.17g' % math.sin(0.1 * i + 1e-9) for i in range(642)) + '\n')"
"$SPECL2" export "$ICO" --color "scalar:$T/one.txt" -o "$T/o.ply" 2>"$T/err"; rc=$?
ok $([ $rc = 0 ] && [ "$(wc -c <"$T/one.txt")" -gt 8192 ] && echo 0 || echo 1) \
   "a one-line file of 642 values ($(wc -c <"$T/one.txt") bytes) reads as 642 values: $(cat "$T/err")"
printf '0.5\nabc\n' > "$T/abc.txt"
map_err "specl2: $T/abc.txt:2: 'abc' is not a number" "a word in a per-vertex file: the token alone, one line" \
  "$SPECL2" segment "$ICO" --image "$T/abc.txt" -o "$T/mask.txt"
{ seq 7 | sed 's/.*/0.5/'; echo nan; seq 634 | sed 's/.*/0.5/'; } > "$T/nan.txt"
map_err "specl2: $T/nan.txt: the value of vertex 7 is nan; the image needs a finite value at every vertex of $ICO" \
  "a NaN in --image: the image file named, not the mesh" "$SPECL2" segment "$ICO" --image "$T/nan.txt" -o "$T/mask.txt"
mkdir -p "$T/adir"
map_err "specl2: $T/adir: cannot read: Is a directory" "a directory as --image" \
  "$SPECL2" segment "$ICO" --image "$T/adir" -o "$T/mask.txt"
gzip -c "$T/d.txt" > "$T/d.txt.gz"
map_err "specl2: $T/d.txt.gz: gzip-compressed data that is not GIfTI (a compressed text file? decompress it first)" \
  "a gzip text file as --image" "$SPECL2" segment "$ICO" --image "$T/d.txt.gz" -o "$T/mask.txt"
printf '<?xml version="1.0" encoding="UTF-8"?>\n<!DOCTYPE GIFTI SYSTEM "gifti.dtd">\n<GIFTI Version="1.0">\n' > "$T/x.gii"
map_err "specl2: $T/x.gii:4: the GIfTI XML is not well-formed (no element found)" \
  "a truncated GIfTI file as labels:" "$SPECL2" export "$ICO" --color "labels:$T/x.gii" -o "$T/o.ply"
map_err "specl2: $SL2_TEST_DATA/valid/icosphere_80.gii: this GIfTI file is a surface (NIFTI_INTENT_POINTSET), not per-vertex data; give the matching .shape.gii, .func.gii or .label.gii" \
  "a GIfTI surface as scalar:" "$SPECL2" export "$ICO" --color "scalar:$SL2_TEST_DATA/valid/icosphere_80.gii" -o "$T/o.ply"

# --- per-vertex GIfTI files (.shape.gii, .func.gii, .label.gii; gzip or not)
# read as the same numbers as the text files: the PLYs are byte for byte equal
/usr/bin/python3 - "$T" <<'PY'
import base64, gzip, math, struct, sys, zlib
T = sys.argv[1]
n = 642
def gii(arrays):
    x = '<?xml version="1.0" encoding="UTF-8"?>\n<!DOCTYPE GIFTI SYSTEM "http://www.nitrc.org/frs/download.php/115/gifti.dtd">\n'
    x += '<GIFTI Version="1.0" NumberOfDataArrays="%d">\n' % len(arrays)
    for intent, dtype, dims, enc, data in arrays:
        d = ' '.join('Dim%d="%d"' % (i, k) for i, k in enumerate(dims))
        x += ('<DataArray Intent="%s" DataType="%s" ArrayIndexingOrder="RowMajorOrder" Dimensionality="%d" %s '
              'Encoding="%s" Endian="LittleEndian" ExternalFileName="" ExternalFileOffset="">\n<Data>%s</Data>\n</DataArray>\n'
              % (intent, dtype, len(dims), d, enc, data))
    return x + '</GIFTI>\n'
vals = [math.sin(0.1 * i + 1e-9) for i in range(n)]
open(T + '/one.shape.gii', 'w').write(gii([('NIFTI_INTENT_SHAPE', 'NIFTI_TYPE_FLOAT64', [n], 'Base64Binary',
                                           base64.b64encode(struct.pack('<%dd' % n, *vals)).decode())]))
f32 = [struct.unpack('<f', struct.pack('<f', v))[0] for v in vals]
open(T + '/f32.txt', 'w').write('\n'.join('%.17g' % v for v in f32) + '\n')
# a float32 ASCII array after a 2-D one that is not per-vertex, the whole file gzipped
other = ('NIFTI_INTENT_VECTOR', 'NIFTI_TYPE_FLOAT32', [n, 3], 'ASCII', ' '.join('0' for _ in range(3 * n)))
open(T + '/f32.func.gii.gz', 'wb').write(gzip.compress(gii([other, ('NIFTI_INTENT_NONE', 'NIFTI_TYPE_FLOAT32', [n], 'ASCII',
                                                                    ' '.join('%.9g' % v for v in f32))]).encode(), mtime=0))
lab = [(i * 7) % 5 for i in range(n)]
open(T + '/lab.txt', 'w').write('\n'.join(str(k) for k in lab) + '\n')
open(T + '/lab.label.gii', 'w').write(gii([('NIFTI_INTENT_LABEL', 'NIFTI_TYPE_INT32', [n], 'GZipBase64Binary',
                                           base64.b64encode(zlib.compress(struct.pack('<%di' % n, *lab))).decode())]))
open(T + '/short.shape.gii', 'w').write(gii([('NIFTI_INTENT_SHAPE', 'NIFTI_TYPE_FLOAT32', [10], 'ASCII', ' '.join('1' for _ in range(10)))]))
open(T + '/mat.func.gii', 'w').write(gii([other]))
PY
same_ply() { # DESCRIPTION SPEC-A SPEC-B
  "$SPECL2" export "$ICO" --color "$2" -o "$T/pa.ply" 2>"$T/err" &&
    "$SPECL2" export "$ICO" --color "$3" -o "$T/pb.ply" 2>>"$T/err"
  ok $([ $? = 0 ] && cmp -s "$T/pa.ply" "$T/pb.ply" && echo 0 || echo 1) "$1: $(cat "$T/err")"
}
same_ply "a float64 .shape.gii reads as its text values" "scalar:$T/one.txt" "scalar:$T/one.shape.gii"
same_ply "a gzipped float32 ASCII .func.gii, its vector after an n x 3 array, reads as its values" "scalar:$T/f32.txt" "scalar:$T/f32.func.gii.gz"
same_ply "an int32 .label.gii (GZipBase64Binary) reads as its text labels" "labels:$T/lab.txt" "labels:$T/lab.label.gii"
"$SPECL2" export "$ICO" --color "scalar:$T/one.txt" -o "$T/pc.ply" 2>/dev/null
ok $([ -s "$T/pc.ply" ] && ! cmp -s "$T/pa.ply" "$T/pc.ply" && echo 0 || echo 1) "  (the label and scalar PLYs differ, so the comparison can fail)"
"$SPECL2" export "$ICO" --color "scalar:$T/short.shape.gii" -o "$T/o.ply" 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q "10 values" "$T/err" && grep -q "642" "$T/err" && echo 0 || echo 1) \
  "a .shape.gii of 10 values for 642 vertices: exit 2, both counts named: $(cat "$T/err")"
# a real FreeSurfer map (nilearn's fsaverage5 lh.sulc, GZipBase64Binary float32, the whole
# file gzipped) against an independent decode of it with Python's standard library
G=$DATA/originals/gifti
/usr/bin/python3 - "$G/sulc_left.gii.gz" "$T/sulc.txt" <<'PY'
import base64, gzip, struct, sys, zlib
import xml.etree.ElementTree as ET
da = ET.fromstring(gzip.decompress(open(sys.argv[1], 'rb').read())).find('DataArray')
assert da.get('Encoding') == 'GZipBase64Binary' and da.get('DataType') == 'NIFTI_TYPE_FLOAT32'
n = int(da.get('Dim0'))
v = struct.unpack('<%df' % n, zlib.decompress(base64.b64decode(da.find('Data').text)))
open(sys.argv[2], 'w').write('\n'.join('%.17g' % x for x in v) + '\n')
PY
"$SPECL2" export "$G/pial_left.gii.gz" --color "scalar:$T/sulc.txt" -o "$T/pa.ply" 2>"$T/err" &&
  "$SPECL2" export "$G/pial_left.gii.gz" --color "scalar:$G/sulc_left.gii.gz" -o "$T/pb.ply" 2>>"$T/err"
ok $([ $? = 0 ] && [ "$(wc -l <"$T/sulc.txt")" = 10242 ] && cmp -s "$T/pa.ply" "$T/pb.ply" && echo 0 || echo 1) \
  "fsaverage5 sulc_left.gii.gz on pial_left.gii.gz: the PLY of its 10,242 values as decoded by Python: $(cat "$T/err")"
map_err "specl2: $T/mat.func.gii: the GIfTI file has no data array of one value per vertex (a 1-D array or n x 1)" \
  "a GIfTI file with only an n x 3 array" "$SPECL2" export "$ICO" --color "scalar:$T/mat.func.gii" -o "$T/o.ply"
# outputs named *.gii are GIfTI: geodesic -> float32 .shape.gii, segment -> int32 .label.gii
# with a label table; a vertex no face uses is nan / 0 as in the text outputs
with_unused_vertex "$ICO" "$T/ico_extra.off"
"$SPECL2" geodesic "$T/ico_extra.off" --source 5 -o "$T/gd.txt" 2>/dev/null &&
  "$SPECL2" geodesic "$T/ico_extra.off" --source 5 -o "$T/gd.shape.gii" 2>/dev/null &&
  "$SPECL2" segment "$T/ico_extra.off" -o "$T/sg.txt" 2>/dev/null &&
  "$SPECL2" segment "$T/ico_extra.off" -o "$T/sg.LABEL.GII" 2>/dev/null; rc=$?
ok $rc "geodesic -o X.shape.gii and segment -o X.LABEL.GII exit 0"
/usr/bin/python3 - "$T" <<'PY'; ok $? "the GIfTI outputs, decoded by Python, hold the text outputs' values"
import base64, math, struct, sys, zlib
import xml.etree.ElementTree as ET
T = sys.argv[1]
def arr(path, fmt):
    g = ET.parse(path).getroot()
    da = g.find('DataArray')
    assert da.get('Encoding') == 'GZipBase64Binary' and da.get('Dimensionality') == '1', da.attrib
    n = int(da.get('Dim0'))
    return g, da, struct.unpack('<%d%s' % (n, fmt), zlib.decompress(base64.b64decode(da.find('Data').text)))
g, da, v = arr(T + '/gd.shape.gii', 'f')
t = [float(x) for x in open(T + '/gd.txt')]
assert da.get('Intent') == 'NIFTI_INTENT_SHAPE' and da.get('DataType') == 'NIFTI_TYPE_FLOAT32'
assert len(v) == len(t) == 643 and math.isnan(v[642]) and math.isnan(t[642])
bad = [i for i in range(642) if not abs(v[i] - t[i]) <= 1e-6 * abs(t[i]) + 1e-30]
assert not bad, bad[:5]
g, da, v = arr(T + '/sg.LABEL.GII', 'i')
t = [int(x) for x in open(T + '/sg.txt')]
assert da.get('Intent') == 'NIFTI_INTENT_LABEL' and da.get('DataType') == 'NIFTI_TYPE_INT32'
assert list(v) == t and len(t) == 643 and t[642] == 0 and 0 < sum(t) < 642, (sum(t), t[642])
keys = sorted(int(l.get('Key')) for l in g.find('LabelTable'))
assert keys == sorted(set(t)), (keys, sorted(set(t)))
PY
"$SPECL2" export "$T/ico_extra.off" --color "labels:$T/sg.txt" -o "$T/pa.ply" 2>/dev/null &&
  "$SPECL2" export "$T/ico_extra.off" --color "labels:$T/sg.LABEL.GII" -o "$T/pb.ply" 2>/dev/null
ok $([ $? = 0 ] && cmp -s "$T/pa.ply" "$T/pb.ply" && echo 0 || echo 1) "a written .label.gii reads back as its labels"
ln -s /dev/full "$T/full.shape.gii"
map_err "specl2: cannot write $T/full.shape.gii: No space left on device" \
  "geodesic -o X.shape.gii on a full disk (/dev/full): exit 2, said" "$SPECL2" geodesic "$ICO" --source 5 -o "$T/full.shape.gii"
map_err "specl2: $T/g.shape.gii.gz: GIfTI outputs are written uncompressed (their data arrays are compressed inside); name it $T/g.shape.gii" \
  "geodesic -o X.gii.gz: refused before the work, with the name to use" "$SPECL2" geodesic "$ICO" --source 5 -o "$T/g.shape.gii.gz"
printf 'OFF\0\1\2' > "$T/x.bin"
map_err "specl2: $T/x.bin: this is an OFF mesh; per-vertex values are read from text (one number per vertex), GIfTI data files (.shape.gii, .func.gii, .label.gii) or FreeSurfer curvature-format files (lh.sulc)" \
  "a mesh as scalar:" "$SPECL2" export "$ICO" --color "scalar:$T/x.bin" -o "$T/o.ply"
# FreeSurfer binaries: a curvature-format file (lh.sulc) where a surface goes, and as
# per-vertex input (read as its float32 values, gzipped or not), against its text values
/usr/bin/python3 - "$T/lh.sulc" "$T/sulc_fs.txt" <<'PY'
import math, struct, sys
n = 642
v = [struct.unpack('>f', struct.pack('>f', math.cos(0.05 * i)))[0] for i in range(n)]
open(sys.argv[1], 'wb').write(b'\xff\xff\xff' + struct.pack('>iii', n, 1280, 1) + struct.pack('>%df' % n, *v))
open(sys.argv[2], 'w').write('\n'.join('%.17g' % x for x in v) + '\n')
PY
map_err "specl2: $T/lh.sulc: this is a FreeSurfer curvature-format file (a value per vertex for 642 vertices, like lh.curv or lh.sulc), not a surface; give the surface (lh.white, lh.pial, ...) here" \
  "a FreeSurfer curv file as the mesh" "$SPECL2" segment "$T/lh.sulc" -o "$T/mask.txt"
gzip -c "$T/lh.sulc" > "$T/lh.sulc.gz"
same_ply "a FreeSurfer curvature-format file (lh.sulc) reads as its values" "scalar:$T/sulc_fs.txt" "scalar:$T/lh.sulc"
same_ply "  and gzipped" "scalar:$T/sulc_fs.txt" "scalar:$T/lh.sulc.gz"
"$SPECL2" segment "$ICO" --image "$T/lh.sulc" -o "$T/m1.txt" 2>/dev/null && "$SPECL2" segment "$ICO" --image "$T/sulc_fs.txt" -o "$T/m2.txt" 2>/dev/null
ok $([ $? = 0 ] && cmp -s "$T/m1.txt" "$T/m2.txt" && echo 0 || echo 1) "segment --image lh.sulc: the mask of its text values"
head -c 100 "$T/lh.sulc" > "$T/lh.sulc.cut"
map_err "specl2: $T/lh.sulc.cut: header claims 642 vertices but the file holds only 21 values" \
  "a cut FreeSurfer curvature file" "$SPECL2" export "$ICO" --color "scalar:$T/lh.sulc.cut" -o "$T/o.ply"
/usr/bin/python3 -c "
import struct; open('$T/lh.multi', 'wb').write(b'\xff\xff\xff' + struct.pack('>iii', 642, 1280, 3) + bytes(4 * 3 * 642))"
map_err "specl2: $T/lh.multi: a FreeSurfer curvature-format file with 3 values per vertex; specl2 reads files of one value per vertex (lh.curv, lh.sulc, lh.thickness)" \
  "a FreeSurfer curvature file of 3 values per vertex" "$SPECL2" export "$ICO" --color "scalar:$T/lh.multi" -o "$T/o.ply"
map_err "specl2: $SL2_TEST_DATA/valid/lh.icosphere_80: this is a FreeSurfer surface; per-vertex values are read from text (one number per vertex), GIfTI data files (.shape.gii, .func.gii, .label.gii) or FreeSurfer curvature-format files (lh.sulc)" \
  "a FreeSurfer surface as labels:" "$SPECL2" export "$ICO" --color "labels:$SL2_TEST_DATA/valid/lh.icosphere_80" -o "$T/o.ply"
map_err "specl2: export: --color labels: needs a file name (labels:FILE); see \`specl2 help\`" \
  "--color labels: with no file" "$SPECL2" export "$ICO" --color "labels:" -o "$T/o.ply"
# a true vertex that no face uses: bob plus one unused vertex as the target
with_unused_vertex "$BOB" "$T/bob_extra.off"
"$SPECL2" map "$BOB" "$T/bob_extra.off" -n 12 -o "$T/me.csv" 2>/dev/null
{ echo 250; seq 1 249; } > "$T/tr.txt"
map_err "specl2: --truth $T/tr.txt: source vertex 0 corresponds to target vertex 250, which is not on the surface of $T/bob_extra.off (no face uses it, or it was in a dropped component)" \
  "evaluate-map: a true vertex off the surface" "$SPECL2" evaluate-map "$T/me.csv" "$T/bob_extra.off" --truth "$T/tr.txt"
"$SPECL2" evaluate-map "$T/me.csv" "$T/bob_extra.off" --truth identity --samples 50 --errors "$T/err.csv" >/dev/null; rc=$?
ok $([ $rc = 0 ] && [ "$(head -1 "$T/err.csv")" = "vertex,error" ] && [ "$(tail -n +2 "$T/err.csv" | wc -l)" = 50 ] && echo 0 || echo 1) \
   "--errors: header vertex,error and a row per sampled vertex ($(($(wc -l <"$T/err.csv") - 1)) rows)"
"$SPECL2" segment "$T/bob_extra.off" --mu 20 --u "$T/u.txt" -o "$T/mask.txt" 2>/dev/null
ok $([ "$(sed -n 251p "$T/u.txt")" = nan ] && [ "$(sed -n 251p "$T/mask.txt")" = 0 ] && [ "$(wc -l <"$T/u.txt")" = 251 ] && echo 0 || echo 1) \
   "segment --u: nan (and mask 0) for the vertex no face uses"

# --- segment + sulci (bob onto its re-ordered copy: identical labels)
"$SPECL2" segment "$BOB" --mu 20 -o "$T/mask.txt" --regions "$T/reg.txt" 2>/dev/null; rc=$?
ok $rc "segment exits 0"
good=1; [ "$(wc -l <"$T/mask.txt")" = 250 ] && [ "$(sort -u "$T/mask.txt" | tr '\n' ' ')" = "0 1 " ] && good=0
ok $good "mask: 250 lines of 0/1"
/usr/bin/python3 -c "
perm=[int(x) for x in open('$T/perm.txt')]; lab=[int(x) for x in open('$T/reg.txt')]
t=[0]*len(perm)
for i,p in enumerate(perm): t[p]=lab[i]
open('$T/reg_perm.txt','w').write(''.join('%d\n'%x for x in t))"
out=$("$SPECL2" sulci --template "$BOB" --labels "$T/reg.txt" "$T/bob_perm.off" -n 12 --mu 20 \
      -o "$T/sul.txt" --truth "$T/reg_perm.txt" --json 2>/dev/null); rc=$?
ok $rc "sulci exits 0"
ok $(yes_if jq -e '.mean_dice == 1' <<<"$out") "sulci on a re-ordered copy: Dice 1 ($(jq -c '{mean_dice,regions}' <<<"$out"))"
# label values of 10^8 and more: one overlap column and one Dice entry per label present
# (the overlap table was sized by the largest value and refused, the Dice loop ran over 10^8 labels)
awk '{ print $1 ? $1 + 100000000 : 0 }' "$T/reg.txt" >"$T/reg_big.txt"
awk '{ print $1 ? $1 + 100000000 : 0 }' "$T/reg_perm.txt" >"$T/reg_perm_big.txt"
out2=$("$SPECL2" sulci --template "$BOB" --labels "$T/reg_big.txt" "$T/bob_perm.off" -n 12 --mu 20 \
      -o "$T/sul_big.txt" --truth "$T/reg_perm_big.txt" --json 2>"$T/err"); rc=$?
ok $rc "sulci with labels above 10^8 exits 0 ($(head -c 300 "$T/err"))"
ok $(yes_if jq -e --argjson a "$out" '.mean_dice == 1 and ((.dice | keys) == ($a.dice | keys | map(tonumber + 100000000 | tostring)))' <<<"$out2") \
   "... Dice 1, keyed by the large labels ($(jq -c '.dice | keys' <<<"$out2"))"
ok $(yes_if jq -e '(.signs | length) == 12 and all(.signs[]; . == 1 or . == -1)' <<<"$out") \
   "sulci --json signs: +1/-1 per eigenfunction, as distance --json: $(jq -c .signs <<<"$out")"
map_err "specl2: sulci: --n0 4 is wider than the embedding, -n 3; use --n0 <= 3; see \`specl2 help\`" \
  "sulci --n0 > -n refused, as by distance" \
  "$SPECL2" sulci --template "$BOB" --labels "$T/reg.txt" "$T/bob_perm.off" -n 3 --n0 4 -o "$T/sul.txt"
# a label file of another mesh: both files named (sulci has two meshes)
map_err "specl2: $T/reg.txt has 250 labels but $ICO has 642 vertices (one per vertex in file order: is $T/reg.txt for another mesh?)" \
  "sulci: --labels of another mesh names the template" \
  "$SPECL2" sulci --template "$ICO" --labels "$T/reg.txt" "$T/bob_perm.off" -n 12 --mu 20 -o "$T/sul.txt"
# ... checked before any eigen-solve: on the 12-vertex icosahedron -n 20 would be refused by the solve
map_err "specl2: $T/reg.txt has 250 labels but $DATA/analytic/lapy_icosahedron.off has 12 vertices (one per vertex in file order: is $T/reg.txt for another mesh?)" \
  "sulci: the label file is checked before the eigen-solves" \
  "$SPECL2" sulci --template "$DATA/analytic/lapy_icosahedron.off" --labels "$T/reg.txt" "$T/bob_perm.off" -n 20 -o "$T/sul.txt"
seq 251 | sed 's/.*/1/' > "$T/ones251.txt"
map_err "specl2: $T/ones251.txt has 251 labels but $T/bob_perm.off has 250 vertices (one per vertex in file order: is $T/ones251.txt for another mesh?)" \
  "sulci: a --truth of another mesh names the target" \
  "$SPECL2" sulci --template "$BOB" --labels "$T/reg.txt" "$T/bob_perm.off" -n 12 --mu 20 -o "$T/sul.txt" --truth "$T/ones251.txt"
# a template without any labelled region, a truth without any label: refused, not all-0 output
sed 's/.*/0/' "$T/reg.txt" > "$T/zeros.txt"
map_err "specl2: $T/zeros.txt: every label is 0, so the template has no region to transfer; label its sulci 1, 2, ... (0 = none)" \
  "sulci: a template without any labelled region refused" \
  "$SPECL2" sulci --template "$BOB" --labels "$T/zeros.txt" "$T/bob_perm.off" -n 12 --mu 20 -o "$T/sul.txt"
map_err "specl2: --truth $T/zeros.txt: every label is 0, so there is no region to compare; the truth labels the target's sulci 1, 2, ... (0 = none)" \
  "sulci: a --truth without any label refused" \
  "$SPECL2" sulci --template "$BOB" --labels "$T/reg.txt" "$T/bob_perm.off" -n 12 --mu 20 -o "$T/sul.txt" --truth "$T/zeros.txt"
sed 's/.*/-1/' "$T/reg.txt" > "$T/minus.txt"
map_err "specl2: $T/minus.txt: label -1 of vertex 0 is negative or too large" \
  "sulci: a template of negative labels: the negative label named, not 'every label is 0'" \
  "$SPECL2" sulci --template "$BOB" --labels "$T/minus.txt" "$T/bob_perm.off" -n 12 --mu 20 -o "$T/sul.txt"
# per-vertex inputs from a pipe (read once: sniffed, then parsed from memory)
"$SPECL2" export "$ICO" --color "scalar:$T/one.txt" -o "$T/pa.ply" 2>/dev/null &&
  "$SPECL2" export "$ICO" --color "scalar:/dev/stdin" -o "$T/pb.ply" <"$T/one.txt" 2>/dev/null &&
  "$SPECL2" export "$ICO" --color "scalar:/dev/stdin" -o "$T/pc.ply" < <(cat "$T/one.shape.gii") 2>/dev/null
ok $([ $? = 0 ] && cmp -s "$T/pa.ply" "$T/pb.ply" && cmp -s "$T/pa.ply" "$T/pc.ply" && echo 0 || echo 1) \
  "a text file and a .shape.gii through a pipe read as from the file"
echo "1..$n"
[ $failed = 0 ]
