#!/usr/bin/env bash
# POST /v1/sulci and GET|POST /v1/shapes/{id}/export against independent
# truth (sulci of a vertex-permuted copy of the template are the template's
# own regions, permuted; the PLY holds the mesh's positions and faces), the
# CLI (`specl2 sulci` labels and `specl2 export` bytes identical on the
# daemon's spectra), and every error status with its envelope.
. "$(dirname "$0")/lib.sh"
write_conf
start_daemon

BOB=$(data classic/bob_small.off) # 250 vertices
[ -n "${SPECL2:-}" ] || bail "these tests compare with the CLI; SPECL2 is not set"

# a vertex-permuted copy of bob (perm[i] = new index of vertex i), and a
# slightly moved copy (a different surface)
python3 - "$BOB" "$T/bobp.off" "$T/perm.txt" <<'PY'
import random, sys
L = open(sys.argv[1]).read().split()
nv, nf = int(L[1]), int(L[2])
V = [L[4 + 3 * i:7 + 3 * i] for i in range(nv)]
F = [L[4 + 3 * nv + 4 * t + 1:4 + 3 * nv + 4 * t + 4] for t in range(nf)]
random.seed(7)
perm = list(range(nv))
random.shuffle(perm)
W = [None] * nv
for i in range(nv):
    W[perm[i]] = V[i]
with open(sys.argv[2], 'w') as f:
    f.write('OFF\n%d %d 0\n' % (nv, nf))
    for w in W:
        f.write(' '.join(w) + '\n')
    for t in F:
        f.write('3 ' + ' '.join(str(perm[int(v)]) for v in t) + '\n')
open(sys.argv[3], 'w').write(''.join('%d\n' % p for p in perm))
PY
jitter "$BOB" "$T/bobj.off" 5

up() { upload "$1" "$2" >/dev/null; jbody .id; }
A=$(up "$BOB" "name=bob")
P=$(up "$T/bobp.off" "name=bobp")
J=$(up "$T/bobj.off" "name=bobj")
Q=$(up "$(data analytic/lapy_icosahedron.off)" "name=icosa") # 12 vertices: 10 eigenpairs
for id in $A $P $J $Q; do
    check "shape ${id:0:8} ready" wait_status "$id" ready 120
done
for id in $A $P $J; do
    curl -s -o "$T/$id.sl2" "$URL/v1/shapes/$id/spectrum"
done

# template labels: bob's own Chan-Vese sulcal regions (the CLI), and the
# truth on the permuted copy: the same labels, permuted
"$SPECL2" segment "$BOB" --mu 20 --regions "$T/reg.txt" 2>/dev/null
ok $? "specl2 segment: template labels"
python3 - "$T/perm.txt" "$T/reg.txt" "$T/reg_perm.txt" <<'PY'
import sys
perm = [int(x) for x in open(sys.argv[1])]
lab = [int(x) for x in open(sys.argv[2])]
t = [0] * len(perm)
for i, p in enumerate(perm):
    t[p] = lab[i]
open(sys.argv[3], 'w').write(''.join('%d\n' % x for x in t))
PY
check "the template has sulcal regions" test "$(sort -u "$T/reg.txt" | wc -l)" -ge 3
LABELS=$(jq -R -s -c 'split("\n") | map(select(length > 0) | tonumber)' "$T/reg.txt")

sulci() { # sulci TEMPLATE TARGET [extra json] [curl args]
    local extra="${3:-}"
    req POST /v1/sulci -H "Content-Type: application/json" "${@:4}" \
        -d "{\"template\":\"$1\",\"labels\":$LABELS,\"target\":\"$2\"${extra:+,$extra}}"
}

# ---- sulci: success
sulci "$A" "$P" '"n":12,"mu":20'
is "$STATUS" 200 "sulci 200"
is "$(jbody '.labels | length')" 250 "a label per target vertex"
check "labels on the permuted copy = the template's regions, permuted" \
    jq -e --slurpfile t <(jq -R -s 'split("\n") | map(select(length > 0) | tonumber)' "$T/reg_perm.txt") \
    '.labels == $t[0]' "$T/body"
check "regions counted, all labelled" jq -e '.regions >= 2 and .labelled == .regions' "$T/body"
is "$(jbody '.signs | length')" 12 "12 signs"
check "signs are +1/-1" jq -e '[.signs[] | select(. != 1 and . != -1)] | length == 0' "$T/body"
check "d_12 of a surface and its re-ordered copy is ~0" jq -e '.distance < 1e-6' "$T/body"
check "timings" jq -e '.timings | has("segment_s") and has("search_s") and has("map_s") and has("total_s")' "$T/body"
is "$(jbody '[.template, .target, .n, .n0] | join(",")')" "$A,$P,12,4" "echoes template, target, n, n0"

# the same as `specl2 sulci` on the daemon's spectra, as JSON and as text
for opts in '"n":12,"mu":20|-n 12 --mu 20' \
            '"n":10,"n0":2,"mu":20,"min_overlap":0.3,"min_region":0.01|-n 10 --n0 2 --mu 20 --min-overlap 0.3 --min-region 0.01' \
            '"n":12,"mu":20,"per_vertex":true|-n 12 --mu 20 --per-vertex'; do
    json=${opts%%|*}
    cli=${opts#*|}
    # shellcheck disable=SC2086
    "$SPECL2" sulci --template "$T/$A.sl2" --labels "$T/reg.txt" "$T/$J.sl2" $cli -o "$T/cli.txt" 2>/dev/null
    ok $? "specl2 sulci $cli on the daemon's spectra"
    sulci "$A" "$J" "$json" -H "Accept: text/plain"
    is "$STATUS" 200 "sulci {$json} as text"
    is "$(header Content-Type)" text/plain "  Content-Type text/plain"
    check "  byte-identical to specl2 sulci $cli -o LABELS.txt" cmp -s "$T/cli.txt" "$T/body"
    cp "$T/body" "$T/text.txt"
    sulci "$A" "$J" "$json"
    check "  JSON labels = the text lines" jq -e --slurpfile t <(jq -R -s 'split("\n") | map(select(length > 0) | tonumber)' "$T/text.txt") '.labels == $t[0]' "$T/body"
done
check "the jittered copy has labelled regions" jq -e '.labelled >= 1 and ([.labels[] | select(. > 0)] | length) > 0' "$T/body"

# ---- sulci: errors
req POST /v1/sulci -d "{\"template\":\"$A\",\"labels\":[1,2,3],\"target\":\"$P\"}"
expect_error 400 bad_parameter "labels of the wrong length"
is "$(jbody .error.where)" labels "  where = labels"
check "  the message names both counts" jq -e '.error.message | test("3 entries") and test("250 vertices")' "$T/body"
BADL=$(jq -c '.[3] = -2' <<<"$LABELS")
req POST /v1/sulci -d "{\"template\":\"$A\",\"labels\":$BADL,\"target\":\"$P\"}"
expect_error 400 bad_parameter "a negative label"
is "$(jbody .error.where)" "labels[3]" "  where = labels[3]"
BADL=$(jq -c '.[7] = 1.5' <<<"$LABELS")
req POST /v1/sulci -d "{\"template\":\"$A\",\"labels\":$BADL,\"target\":\"$P\"}"
expect_error 400 bad_parameter "a fractional label"
is "$(jbody .error.where)" "labels[7]" "  where = labels[7]"
BADL=$(jq -c '.[0] = 4294967296' <<<"$LABELS")
req POST /v1/sulci -d "{\"template\":\"$A\",\"labels\":$BADL,\"target\":\"$P\"}"
expect_error 400 bad_parameter "a label over int32"
ZERO=$(jq -c 'map(0)' <<<"$LABELS")
req POST /v1/sulci -d "{\"template\":\"$A\",\"labels\":$ZERO,\"target\":\"$P\"}"
expect_error 400 bad_parameter "labels all 0: no template region to transfer"
is "$(jbody .error.where)" labels "  where = labels"
check "  the message says so" jq -e '.error.message | test("every label is 0")' "$T/body"
req POST /v1/sulci -d "{\"template\":\"$A\",\"labels\":\"1 2 3\",\"target\":\"$P\"}"
expect_error 400 bad_parameter "labels not an array"
req POST /v1/sulci -d "{\"template\":\"$A\",\"target\":\"$P\"}"
expect_error 400 missing_field "labels missing"
req POST /v1/sulci -d "{\"labels\":$LABELS,\"target\":\"$P\"}"
expect_error 400 missing_field "template missing"
req POST /v1/sulci -d "{\"template\":\"$A\",\"labels\":$LABELS}"
expect_error 400 missing_field "target missing"
sulci "$A" "ffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffff"
expect_error 404 not_found "unknown target"
is "$(jbody .error.where)" target "  where = target"
sulci "nothex" "$P"
expect_error 404 not_found "malformed template id"
is "$(jbody .error.where)" template "  where = template"
sulci "$A" "$P" '"n":21'
expect_error 400 bad_parameter "n > k_max"
KQ=$(curl -s "$URL/v1/shapes/$Q/eigen" | jq -r .k) # eigenpairs it holds beyond lambda_0
sulci "$A" "$Q" "\"n\":$((KQ + 1))"
expect_error 400 bad_parameter "n beyond the target's eigenpairs"
check "  the message names the target and its $KQ eigenpairs" jq -e --arg k "target shape holds $KQ eigenpairs" '.error.message | contains($k)' "$T/body"
sulci "$A" "$P" '"n":0'
expect_error 400 bad_parameter "n = 0"
check "  it gives the range" jq -e '.error.message | test("from 1 to [0-9]+")' "$T/body"
sulci "$A" "$P" '"n":8,"n0":9'
expect_error 400 bad_parameter "n0 > n"
sulci "$A" "$P" '"mu":0'
expect_error 400 bad_parameter "mu = 0"
is "$(jbody .error.where)" mu "  where = mu"
sulci "$A" "$P" '"mu":"big"'
expect_error 400 bad_parameter "mu a string"
sulci "$A" "$P" '"min_region":2'
expect_error 400 bad_parameter "min_region > 1"
sulci "$A" "$P" '"min_overlap":-0.1'
expect_error 400 bad_parameter "min_overlap < 0"
sulci "$A" "$P" '"per_vertex":"yes"'
expect_error 400 bad_parameter "per_vertex not a boolean"
sulci "$A" "$P" '"method":"exhaustive"'
expect_error 400 unknown_field "an unknown field"
req POST /v1/sulci -d '{"template":'
expect_error 400 bad_json "malformed JSON"
req POST /v1/sulci -d '[1,2]'
expect_error 400 bad_json "a JSON array body"
req POST /v1/sulci -H "Content-Type: image/png" -d '{}'
expect_error 415 unsupported_media_type "a non-JSON Content-Type"
req POST "/v1/sulci?n=3" -d '{}'
expect_error 400 unknown_parameter "a query parameter"
req GET /v1/sulci
expect_error 405 method_not_allowed "GET /v1/sulci"
is "$(header Allow)" "POST, OPTIONS" "  Allow: POST, OPTIONS"

# shapes still computing or queued: 409 naming them (and the field). Each
# request follows the upload of a fresh 10,242-vertex surface at once (its
# eigen-system takes far longer than one request; with workers = 2 the
# uploads also queue behind each other).
BIG=$(data analytic/icosphere_20480faces.off)
for i in 1 2 3; do jitter "$BIG" "$T/big$i.off" "1$i"; done
upload "$T/big1.off" "name=big1"
E1=$(jbody .id)
sulci "$A" "$E1" '"n":8'
expect_error 409 shape_not_ready "sulci on a target still computing"
is "$(jbody .error.where)" target "  where = target"
check "  the message says the target is still computing" jq -e --arg e "$E1" '.error.message | startswith("target: ") and contains($e) and test("still (queued|computing)")' "$T/body"
check "  Retry-After" test -n "$(header Retry-After)"
upload "$T/big2.off" "name=big2"
E2=$(jbody .id)
req GET "/v1/shapes/$E2/export?color=positions"
expect_error 409 shape_not_ready "export of a shape still computing"
upload "$T/big3.off" "name=big3"
E3=$(jbody .id)
req POST "/v1/shapes/$P/export" -d "{\"color\":\"map\",\"source\":\"$E3\",\"n\":8}"
expect_error 409 shape_not_ready "export map from a source still computing"
is "$(jbody .error.where)" source "  where = source"
for id in $E3 $E2 $E1; do
    req DELETE "/v1/shapes/$id"
    is "$STATUS" 200 "delete a shape still computing"
done

# ---- export: success
export_get() { req GET "/v1/shapes/$1/export${2:+?color=$2}" "${@:3}"; }
export_post() { req POST "/v1/shapes/$1/export" -H "Content-Type: application/json" -d "$2"; }

export_get "$A"
is "$STATUS" 200 "export 200"
is "$(header Content-Type)" application/octet-stream "  Content-Type application/octet-stream"
check "  Content-Disposition names a .ply file" sh -c "grep -qi '^Content-Disposition: attachment; filename=\"${A:0:16}.ply\"' '$T/hdrs'"
cp "$T/body" "$T/pos.ply"
# independent check: the PLY holds bob's positions (as float) and faces
python3 - "$BOB" "$T/pos.ply" <<'PY'
import struct, sys
L = open(sys.argv[1]).read().split()
nv, nf = int(L[1]), int(L[2])
V = [float(x) for x in L[4:4 + 3 * nv]]
F = [[int(x) for x in L[4 + 3 * nv + 4 * t + 1:4 + 3 * nv + 4 * t + 4]] for t in range(nf)]
b = open(sys.argv[2], 'rb').read()
end = b.index(b'end_header\n') + len(b'end_header\n')
head = b[:end].decode()
assert 'format binary_little_endian 1.0' in head
assert 'element vertex %d\n' % nv in head and 'element face %d\n' % nf in head
assert 'property uchar red' in head and 'property uchar blue' in head
assert len(b) == end + 15 * nv + 13 * nf
lo = [min(V[d::3]) for d in range(3)]
hi = [max(V[d::3]) for d in range(3)]
for i in range(nv):
    x, y, z, r, g, bl = struct.unpack_from('<fffBBB', b, end + 15 * i)
    for d, (got, col) in enumerate(((x, r), (y, g), (z, bl))):
        want = V[3 * i + d]
        assert abs(got - want) <= 1e-6 * max(1, abs(want)), (i, got, want)
        # colour = position normalised to the bounding box
        assert abs(col - 255 * (want - lo[d]) / (hi[d] - lo[d])) <= 0.5 + 1e-9, (i, d, col)
o = end + 15 * nv
for t in range(nf):
    k, a, c, e = struct.unpack_from('<Biii', b, o + 13 * t)
    assert k == 3 and [a, c, e] == F[t], (t, k, a, c, e, F[t])
PY
ok $? "  the PLY holds the mesh's positions, faces and bounding-box colours"
"$SPECL2" info "$T/pos.ply" --json >"$T/info.json" 2>/dev/null
check "  specl2 info reads it back (250 vertices, 500 faces)" jq -e '.vertices == 250 and .faces == 500' "$T/info.json"

# the same bytes as `specl2 export` (on the mesh file and on the spectrum)
cli_export() { # cli_export MESH SPEC [extra args]: writes $T/cli.ply
    rm -f "$T/cli.ply"
    "$SPECL2" export "$1" --color "$2" -o "$T/cli.ply" "${@:3}" 2>/dev/null
}
cli_export "$BOB" positions
check "positions: byte-identical to specl2 export MESH --color positions" cmp -s "$T/cli.ply" "$T/pos.ply"
export_get "$A" positions
check "color=positions is the default" cmp -s "$T/body" "$T/pos.ply"
export_get "$A" curvature
is "$STATUS" 200 "export curvature 200"
cli_export "$BOB" curvature
check "curvature: byte-identical to specl2 export" cmp -s "$T/cli.ply" "$T/body"
export_get "$A" eigenfunction:3
is "$STATUS" 200 "export eigenfunction:3 200"
cli_export "$T/$A.sl2" eigenfunction:3
check "eigenfunction:3: byte-identical to specl2 export SPECTRUM" cmp -s "$T/cli.ply" "$T/body"
cli_export "$T/$A.sl2" eigenfunction:4
check "eigenfunction:3 and :4 differ" sh -c "test -s '$T/cli.ply' && ! cmp -s '$T/cli.ply' '$T/body'"
export_post "$A" '{"color":"eigenfunction:20"}'
is "$STATUS" 200 "POST eigenfunction:20 (the last stored) 200"
cli_export "$T/$A.sl2" eigenfunction:20
check "  byte-identical to specl2 export" cmp -s "$T/cli.ply" "$T/body"
export_post "$A" "{\"color\":\"labels\",\"labels\":$LABELS}"
is "$STATUS" 200 "POST labels 200"
cli_export "$BOB" "labels:$T/reg.txt"
check "labels: byte-identical to specl2 export --color labels:FILE" cmp -s "$T/cli.ply" "$T/body"
python3 -c "
import math
for i in range(250): print(repr(math.sin(0.37 * i) * (i % 7) - 1.25))" >"$T/values.txt"
VALUES=$(jq -R -s -c 'split("\n") | map(select(length > 0) | tonumber)' "$T/values.txt")
export_post "$A" "{\"color\":\"scalar\",\"values\":$VALUES}"
is "$STATUS" 200 "POST scalar 200"
cli_export "$BOB" "scalar:$T/values.txt"
check "scalar: byte-identical to specl2 export --color scalar:FILE" cmp -s "$T/cli.ply" "$T/body"
export_post "$P" "{\"color\":\"map\",\"source\":\"$A\",\"n\":8}"
is "$STATUS" 200 "POST map 200"
cp "$T/body" "$T/map.ply"
"$SPECL2" map "$T/$A.sl2" "$T/$P.sl2" -n 8 -o "$T/m.csv" 2>/dev/null
ok $? "specl2 map on the daemon's spectra"
cli_export "$T/$P.sl2" "map:$T/m.csv" --source "$BOB"
check "map: byte-identical to specl2 export TARGET --color map:MAP.csv --source SRC" cmp -s "$T/cli.ply" "$T/map.ply"
# independent check: the map of a surface onto its permuted copy is the
# permutation, so the copy shows the template's own position colours
python3 - "$T/pos.ply" "$T/map.ply" "$T/perm.txt" <<'PY'
import sys
a, b = open(sys.argv[1], 'rb').read(), open(sys.argv[2], 'rb').read()
perm = [int(x) for x in open(sys.argv[3])]
ea = a.index(b'end_header\n') + 11
eb = b.index(b'end_header\n') + 11
bad = sum(a[ea + 15 * i + 12:ea + 15 * i + 15] != b[eb + 15 * p + 12:eb + 15 * p + 15]
          for i, p in enumerate(perm))
sys.exit(0 if bad == 0 else 1)
PY
ok $? "  the permuted copy carries the template's colours at the permuted vertices"

# input numbering: a surface whose file has a vertex no face uses (inserted
# at index 0; a surface of its own: the id hashes the vertices faces use):
# 251 labels in and out, that vertex labelled 0, 250 in the PLY
jitter "$BOB" "$T/bobk.off" 6
python3 - "$T/bobk.off" "$T/bobu.off" <<'PY'
import sys
L = open(sys.argv[1]).read().split()
nv, nf = int(L[1]), int(L[2])
with open(sys.argv[2], 'w') as f:
    f.write('OFF\n%d %d 0\n9 9 9\n' % (nv + 1, nf))
    for i in range(nv):
        f.write(' '.join(L[4 + 3 * i:7 + 3 * i]) + '\n')
    for t in range(nf):
        v = L[4 + 3 * nv + 4 * t + 1:4 + 3 * nv + 4 * t + 4]
        f.write('3 ' + ' '.join(str(int(x) + 1) for x in v) + '\n')
PY
U=$(up "$T/bobu.off" "name=bobu")
is "$(curl -s "$URL/v1/shapes/$U" | jq -c '[.input_vertices, .vertices]')" "[251,250]" "  stored with 251 input vertices, 250 used"
check "shape with an unused vertex ready" wait_status "$U" ready 120
curl -s -o "$T/$U.sl2" "$URL/v1/shapes/$U/spectrum"
sulci "$A" "$U" '"n":12,"mu":20' -H "Accept: text/plain"
is "$STATUS" 200 "sulci onto a target with an unused vertex"
is "$(wc -l <"$T/body")" 251 "  a line per vertex of the file"
is "$(head -1 "$T/body")" 0 "  the unused vertex has label 0"
"$SPECL2" sulci --template "$T/$A.sl2" --labels "$T/reg.txt" "$T/$U.sl2" -n 12 --mu 20 -o "$T/cli.txt" 2>/dev/null
check "  byte-identical to specl2 sulci" cmp -s "$T/cli.txt" "$T/body"
cp "$T/body" "$T/ulabels.txt"
ULAB=$(jq -R -s -c 'split("\n") | map(select(length > 0) | tonumber)' "$T/ulabels.txt")
export_post "$U" "{\"color\":\"labels\",\"labels\":$ULAB}"
is "$STATUS" 200 "export labels of a shape with an unused vertex"
cli_export "$T/bobu.off" "labels:$T/ulabels.txt"
check "  byte-identical to specl2 export on its file" cmp -s "$T/cli.ply" "$T/body"
check "  250 vertices in the PLY" grep -aq "element vertex 250" "$T/body"
sulci "$U" "$A" '"n":12,"mu":20'
expect_error 400 bad_parameter "bob's 250 labels for the 251-vertex template"
check "  the message names 251" jq -e '.error.message | test("250 entries") and test("251 vertices")' "$T/body"

# ---- export: errors
export_get "$A" bogus
expect_error 400 bad_parameter "unknown color"
is "$(jbody .error.where)" color "  where = color"
export_get "$A" eigenfunction:21
expect_error 400 bad_parameter "eigenfunction beyond the stored ones"
export_get "$A" eigenfunction:x
expect_error 400 bad_parameter "eigenfunction:x"
export_get "$A" eigenfunction:-1
expect_error 400 bad_parameter "eigenfunction:-1"
export_get "$Q" "eigenfunction:$((KQ + 1))"
expect_error 400 bad_parameter "eigenfunction:$((KQ + 1)) of a shape with $KQ eigenpairs"
export_get "$Q" "eigenfunction:$KQ"
is "$STATUS" 200 "eigenfunction:$KQ of that shape 200"
export_get "$A" labels
expect_error 400 bad_parameter "GET color=labels (needs a POST body)"
check "  the message says to POST" jq -e '.error.message | test("POST")' "$T/body"
req GET "/v1/shapes/$A/export?colour=curvature"
expect_error 400 unknown_parameter "an unknown query parameter"
export_get "ffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffff"
expect_error 404 not_found "export of an unknown shape"
is "$(jbody .error.where)" ffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffff "  where is the id, as on GET /v1/shapes/{id}"
export_get "nothex"
expect_error 404 not_found "export of a malformed id"
is "$(jbody .error.where)" nothex "  where is the id"
export_post "$A" '{"labels":[]}'
expect_error 400 missing_field "POST without color"
export_post "$A" '{"color":"labels","labels":[1,2]}'
expect_error 400 bad_parameter "labels of the wrong length"
check "  the message names both counts" jq -e '.error.message | test("2 entries") and test("250 vertices")' "$T/body"
export_post "$A" '{"color":"labels"}'
expect_error 400 missing_field "labels missing"
export_post "$A" "{\"color\":\"curvature\",\"labels\":$LABELS}"
expect_error 400 unknown_field "labels with color curvature"
BADV=$(jq -c '.[5] = "x"' <<<"$VALUES")
export_post "$A" "{\"color\":\"scalar\",\"values\":$BADV}"
expect_error 400 bad_parameter "a string among the values"
is "$(jbody .error.where)" "values[5]" "  where = values[5]"
export_post "$P" '{"color":"map"}'
expect_error 400 missing_field "map without source"
export_post "$P" '{"color":"map","source":"ffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffff"}'
expect_error 404 not_found "map from an unknown source"
is "$(jbody .error.where)" source "  where = source"
export_post "$P" "{\"color\":\"map\",\"source\":\"$A\"}"
expect_error 400 bad_parameter "map default n = 30 > k_max = 20"
export_post "$P" "{\"color\":\"map\",\"source\":\"$A\",\"n\":8,\"method\":\"magic\"}"
expect_error 400 bad_parameter "map with an unknown method"
export_post "$A" '{"color":'
expect_error 400 bad_json "malformed JSON"
req POST "/v1/shapes/$A/export?color=curvature" -d '{"color":"curvature"}'
expect_error 400 unknown_parameter "POST with a query parameter"
req POST "/v1/shapes/$A/export" -H "Content-Type: multipart/form-data" -d 'x'
expect_error 415 unsupported_media_type "POST with a form"
req DELETE "/v1/shapes/$A/export"
expect_error 405 method_not_allowed "DELETE export"

# the daemon is still healthy and counts the new routes
req GET /metrics
check "metrics count POST /v1/sulci" grep -qF 'route="/v1/sulci",method="POST",status="200"' "$T/body"
check "metrics count GET export" grep -qF 'route="/v1/shapes/*/export",method="GET",status="200"' "$T/body"

# the request deadline stops a long sulci request (the segmentation of a
# 5,000-vertex target takes seconds; the deadline is 0.3 s): 504, and the
# daemon answers the next request
stop_daemon
write_conf request_timeout_s=0.3
start_daemon
C5=$(up "$(data conte69_5k/rh.midthickness.off)" "name=conte5k")
check "conte69_5k rh ready" wait_status "$C5" ready 120
sulci "$A" "$C5" '"n":8'
expect_error 504 deadline_exceeded "sulci past the request deadline"
check "  stopped while running (not while queued)" jq -e '.error.message | test("took longer than its deadline")' "$T/body"
req GET "/v1/shapes/$C5"
is "$STATUS" 200 "the daemon answers after the canceled request"

# auth: both are reads (scope read once a token exists and auth_reads = yes)
stop_daemon
RT=$("$SPECL2D" token create --db "$T/db" --scope read)
write_conf auth_reads=yes
start_daemon
export_get "$A" positions
expect_error 401 unauthorized "export without a token when reads need one"
sulci "$A" "$P" '"n":12,"mu":20'
expect_error 401 unauthorized "sulci without a token when reads need one"
export_get "$A" positions -H "Authorization: Bearer $RT"
is "$STATUS" 200 "export with a read token"
check "  the same bytes" cmp -s "$T/pos.ply" "$T/body"
sulci "$A" "$P" '"n":12,"mu":20' -H "Authorization: Bearer $RT"
is "$STATUS" 200 "sulci with a read token"
done_testing
