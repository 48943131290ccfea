#!/usr/bin/env bash
# POST/GET/DELETE /v1/shapes, eigen and spectrum: upload in several formats
# (same surface -> same id, 200), the background eigen-system, listing with
# filters and pagination, every invalid input of tests/data/invalid with the
# reader's exact message, the vertex limit, deletes.
. "$(dirname "$0")/lib.sh"
write_conf "max_vertices=2000"
start_daemon

ICO=$(data analytic/icosphere_320faces.off)
upload "$ICO" "name=ico&label=sphere"
is "$STATUS" 202 "upload OFF: 202"
A=$(jbody .id)
is "$(jbody .status)" queued "upload: status queued"
is "${#A}" 64 "id is 64 hex digits"
is "$(header Location)" "/v1/shapes/$A" "Location header"
# the id is SHA-256 of the canonical mesh; an independent computation from the file
WANT=$(python3 - "$ICO" <<'PY'
import hashlib, struct, sys
t = open(sys.argv[1]).read().split()
nv, nf = int(t[1]), int(t[2])
xyz = [float(x) for x in t[4:4 + 3 * nv]]
faces = []
i = 4 + 3 * nv
for _ in range(nf):
    k = int(t[i]); faces += [int(x) for x in t[i + 1:i + 1 + k]]; i += k + 1
h = hashlib.sha256(struct.pack('<QQ', nv, nf) + struct.pack('<%dd' % len(xyz), *xyz) + struct.pack('<%di' % len(faces), *faces))
print(h.hexdigest())
PY
)
is "$A" "$WANT" "id = SHA-256(counts, positions, faces) computed independently"

upload "$ICO" "name=again"
is "$STATUS" 200 "same mesh again: 200"
is "$(jbody .id)" "$A" "same id"
is "$(jbody .name)" ico "existing record kept (name)"
check "the 200 warns that the name was kept and how to change it" \
    jq -e '[.warnings[] | select(contains("kept the stored name \"ico\", not \"again\"") and contains("PATCH"))] | length == 1' "$T/body"
upload "$ICO"
check "the same file again, no name: no warnings" jq -e 'has("warnings") | not' "$T/body"
# the same surface with an unused vertex: same id, but another input numbering
python3 - "$ICO" "$T/ico_extra.off" <<'PY'
import sys
L = open(sys.argv[1]).read().split('\n')
toks = L[1].split()
nv, nf = int(toks[0]), int(toks[1])
out = ['OFF', '%d %d 0' % (nv + 1, nf)] + L[2:2 + nv] + ['5 5 5'] + L[2 + nv:2 + nv + nf]
open(sys.argv[2], 'w').write('\n'.join(out) + '\n')
PY
upload "$T/ico_extra.off"
is "$STATUS" 200 "the same surface plus an unused vertex: 200, same shape"
is "$(jbody .id)" "$A" "same id (unused vertices are not part of the surface)"
check "a warning says per-vertex data follow the first upload's numbering" \
    jq -e '[.warnings[] | select(contains("162 input vertices") and contains("163") and contains("numbering"))] | length == 1' "$T/body"

upload "$(testdata valid/icosphere_80.obj)" "name=obj&label=small"
is "$STATUS" 202 "upload OBJ: 202"
B=$(jbody .id)
upload "$(testdata valid/icosphere_80_ascii.ply)" "name=ply"
is "$STATUS" 200 "same surface as PLY: 200"
is "$(jbody .id)" "$B" "PLY and OBJ of the same surface share an id"
is "$(jbody .format)" obj "record from the first upload"
upload "$(testdata valid/icosphere_80_ascii.vtk)"
is "$(jbody .id)" "$B" "VTK of the same surface: same id"
# curl --data-binary sends application/x-www-form-urlencoded; a JSON type is fine too
upload "$(data classic/bob_small.off)" "name=bob&label=toy" -H "Content-Type: application/json"
is "$STATUS" 202 "upload whatever the Content-Type"
C=$(jbody .id)

# a gzip body gets the answers of a plain one (it is read by a worker
# whatever its size, which these answers do not show)
gzip -c "$ICO" >"$T/ico.off.gz"
upload "$T/ico.off.gz"
is "$STATUS" 200 "gzip body of a stored surface: 200"
is "$(jbody .id)" "$A" "gzip body: the same id"
printf 'OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 2 1 0\n' | gzip -c >"$T/dup.off.gz"
upload "$T/dup.off.gz"
expect_error 422 mesh_invalid "gzip body of a repeated face"
check "gzip body: the reader's message" jq -e '.error.message | startswith("face 1 repeats face 0")' "$T/body"

check "ico becomes ready" wait_status "$A" ready 60
check "obj becomes ready" wait_status "$B" ready 60
check "bob becomes ready" wait_status "$C" ready 60

req GET "/v1/shapes/$A"
is "$STATUS" 200 "get shape"
is "$(jbody .status)" ready "status ready"
is "$(jbody .vertices)" 162 "vertices"
is "$(jbody .faces)" 320 "faces"
is "$(jbody .input_vertices)" 162 "input vertices"
is "$(jbody .k)" 20 "k = k_max"
is "$(jbody '.eigenvalues | length')" "$(jbody .count)" "eigenvalues listed"
check "at least k+1 eigenvalues" test "$(jbody .count)" -ge 21
# unit sphere (area scaled to 1): lambda = l(l+1) * 4 pi / area ... on the
# unit-area sphere lambda_l = 4 pi l(l+1); l = 1 has multiplicity 3
check "lambda_0 = 0" jq -e '(.eigenvalues[0] | fabs) < 1e-8' "$T/body"
check "lambda_1..3 equal (l = 1 triplet)" jq -e '((.eigenvalues[3] - .eigenvalues[1]) / .eigenvalues[1] | fabs) < 1e-8' "$T/body"
check "lambda_1 near 8 pi (unit-area sphere, 5% mesh error)" jq -e '((.eigenvalues[1] / (8 * 3.141592653589793)) - 1 | fabs) < 0.05' "$T/body"
R2=$(awk 'NR == 3 {print $1 * $1 + $2 * $2 + $3 * $3; exit}' "$ICO")
check "area near 4 pi r^2 (r from the first vertex)" jq -e --argjson r2 "$R2" '((.area / (4 * 3.141592653589793 * $r2)) - 1 | fabs) < 0.05' "$T/body"

req GET "/v1/shapes/$A/eigen?k=3"
is "$STATUS" 200 "eigen k=3"
is "$(jbody '.eigenvalues | length')" 4 "k+1 eigenvalues"
req GET "/v1/shapes/$A/eigen?k=2&vectors=1"
is "$(jbody '.eigenvectors | length')" 3 "3 eigenvectors"
is "$(jbody '.eigenvectors[1] | length')" 162 "one value per vertex"
check "vector 0 is constant (1 / sqrt(area) of the unit-area surface = 1)" jq -e '[.eigenvectors[0][] | . - 1 | fabs] | max < 1e-6' "$T/body"
check "vertex_index maps rows to input vertices" jq -e '.vertex_index | length == 162' "$T/body"
req GET "/v1/shapes/$A/eigen?k=2" -H "Accept: application/octet-stream"
is "$STATUS" 200 "eigen as octet-stream"
is "$(header Content-Type)" application/octet-stream "octet-stream type"
is "$(stat -c %s "$T/body")" $((8 * 3 * (162 + 1))) "3 eigenvalues + 3 x 162 doubles"
is "$(header X-Vertices)" 162 "X-Vertices"
req GET "/v1/shapes/$A/eigen?k=99"
expect_error 400 bad_parameter "k beyond the eigenpairs held"
req GET "/v1/shapes/$A/spectrum"
is "$STATUS" 200 "spectrum file"
is "$(head -c 7 "$T/body")" SL2SPEC "spectrum magic"

req GET "/v1/shapes/$A"
ONE=$(jq -c '{k, count, max_residual, solve_s}' "$T/body")
req GET "/v1/shapes?label=sphere"
is "$(jbody '.shapes | length')" 1 "filter by label"
is "$(jbody '.shapes[0].id')" "$A" "the sphere"
is "$(jq -c '.shapes[0] | {k, count, max_residual, solve_s}' "$T/body")" "$ONE" \
    "a ready shape's list item has its k, count, max_residual and solve_s"
is "$(jbody '.shapes[0] | has("eigenvalues")')" false "... but not the eigenvalues"
req GET "/v1/shapes?status=ready&limit=2"
is "$(jbody '.shapes | length')" 2 "limit 2"
CUR=$(jbody .next_cursor)
check "a next cursor" test "$CUR" != null
req GET "/v1/shapes?status=ready&limit=2&cursor=$CUR"
is "$(jbody '.shapes | length')" 1 "the last page"
is "$(jbody .next_cursor)" null "no cursor after the last page"
req GET "/v1/shapes?offset=1&limit=1"
is "$(jbody '.shapes[0].id')" "$B" "offset 1"
req GET "/v1/shapes?offset=99999999999999999999"
expect_error 400 bad_parameter "an offset past 64 bits"
check "  said to be out of range" jq -e '.error.message | test("offset = 99999999999999999999 is out of range \\[0, ")' "$T/body"
req GET "/v1/shapes?limit=%201"
expect_error 400 bad_parameter "a limit with a leading space"
req GET "/v1/shapes?status=failed"
is "$STATUS $(jbody '.shapes | length')" "200 0" "no failed shapes"

# every invalid input (without special reader options): the reader's status
# and message, with the upload named "body"
n=0
bad=0
for dir in "$SL2_TEST_DATA"/invalid/*/; do
    [ -f "$dir/opts" ] && continue
    want_code=$(sed -n 1p "$dir/error")
    want_where=$(sed -n 2p "$dir/error" | sed 's/\binput\b/body/g')
    # the reader's message, with the daemon's names: the body for the file,
    # its upload parameters for the CLI's --largest-component and
    # --drop-degenerate
    want_msg=$(sed -n 3p "$dir/error" | sed 's/\binput\b/body/g; s/(--largest-component)/(send it with ?largest_component=true)/;
        s/(--drop-degenerate)/(send it with ?drop_degenerate=true)/')
    case "$want_code" in
    bad_format) want_status=400 ;;
    mesh_invalid) want_status=422 ;;
    limit_exceeded) want_status=413 ;;
    *) want_status=500 ;;
    esac
    if [ ! -s "$dir/input" ]; then want_status=400; want_code=empty_body; fi
    upload "$dir/input"
    n=$((n + 1))
    got=$(jq -r '[.error.code, .error.where, .error.message] | join("\u0001")' <"$T/body")
    want="$want_code"$'\x01'"$want_where"$'\x01'"$want_msg"
    if [ "$STATUS" != "$want_status" ] || { [ "$want_code" = empty_body ] && [ "${got%%$'\x01'*}" != empty_body ]; } ||
        { [ "$want_code" != empty_body ] && [ "$got" != "$want" ]; }; then
        bad=$((bad + 1))
        diag "$(basename "$dir"): got $STATUS $BODY"
        diag "  want $want_status $want_code '$want_where' '$want_msg'"
    fi
done
check "at least 30 invalid cases tried ($n)" test "$n" -ge 30
is "$bad" 0 "every invalid input answered with the reader's status, where and message"

upload "$(testdata invalid/mesh_two_components/input)"
expect_error 422 mesh_invalid "two components"
check "the daemon's advice is its own parameter, not the CLI flag" \
    jq -e '.error.message | contains("?largest_component=true") and (contains("--largest-component") | not)' "$T/body"
# an icosphere and a stray triangle: largest_component=true keeps the sphere
python3 - "$ICO" "$T/ico_stray.off" <<'PY'
import sys
L = open(sys.argv[1]).read().split('\n')
toks = L[1].split()
nv, nf = int(toks[0]), int(toks[1])
out = ['OFF', '%d %d 0' % (nv + 3, nf + 1)] + L[2:2 + nv] + ['5 5 5', '6 5 5', '5 6 5'] + \
      L[2 + nv:2 + nv + nf] + ['3 %d %d %d' % (nv, nv + 1, nv + 2)]
open(sys.argv[2], 'w').write('\n'.join(out) + '\n')
PY
upload "$T/ico_stray.off"
expect_error 422 mesh_invalid "sphere + stray triangle: two components"
upload "$T/ico_stray.off" "largest_component=true"
is "$STATUS" 200 "largest_component=true: the sphere, already stored"
is "$(jbody .id)" "$A" "the largest component is the icosphere (same id)"
upload "$T/ico_stray.off" "largest_component=yes"
expect_error 400 bad_parameter "largest_component must be true or false"
# the icosphere with a zero-area face (a fourth vertex on an edge's line)
# and a repeat of its first face: drop_degenerate=true keeps the sphere
python3 - "$ICO" "$T/ico_degen.off" <<'PY'
import sys
L = open(sys.argv[1]).read().split('\n')
nv, nf = map(int, L[1].split()[:2])
a, b, c = map(int, L[2 + nv].split()[1:4])
pa = list(map(float, L[2 + a].split())); pb = list(map(float, L[2 + b].split()))
mid = ' '.join(repr(2 * x - y) for x, y in zip(pb, pa))  # on the line a-b, beyond b
out = ['OFF', '%d %d 0' % (nv + 1, nf + 2)] + L[2:2 + nv] + [mid] + L[2 + nv:2 + nv + nf] + \
      ['3 %d %d %d' % (a, b, nv), '3 %d %d %d' % (c, a, b)]
open(sys.argv[2], 'w').write('\n'.join(out) + '\n')
PY
upload "$T/ico_degen.off"
expect_error 422 mesh_invalid "a zero-area face"
check "the advice is the upload parameter" \
    jq -e '.error.message | contains("(send it with ?drop_degenerate=true)") and (contains("--drop-degenerate") | not)' "$T/body"
upload "$T/ico_degen.off" "drop_degenerate=true"
is "$STATUS" 200 "drop_degenerate=true: the sphere, already stored"
is "$(jbody .id)" "$A" "what is left is the icosphere (same id)"
check "the answer warns what was dropped" \
    jq -e '.warnings | any(contains("dropped 2 faces") and contains("1 with a repeated vertex or zero area, 1 repeating an earlier face"))' "$T/body"
upload "$T/ico_degen.off" "drop_degenerate=1"
expect_error 400 bad_parameter "drop_degenerate must be true or false"
req POST "/v1/nearest?drop_degenerate=true" -d '{"shape":"'"$A"'"}'
expect_error 400 bad_parameter "drop_degenerate with a stored shape"
upload "$(data classic/decimated-knight.off)"
is "$STATUS" 202 "502 vertices under max_vertices = 2000"
upload "$(data classic/spot.off)"
expect_error 413 limit_exceeded "2930 vertices over max_vertices = 2000"
req POST "/v1/shapes?name=%01bad" --data-binary "@$ICO"
expect_error 400 bad_parameter "control character in name"
req POST "/v1/shapes?colour=1" --data-binary "@$ICO"
expect_error 400 unknown_parameter "unknown upload parameter"

# the reader's warnings are kept with the shape
upload "$(data classic/hemisphere.off)" "name=hemi"
HEMI=$(jbody .id)
W202=$(jbody '.warnings | join("|")')
check "the upload answer warns about the boundary" grep -q "boundary" <<<"$W202"
req GET "/v1/shapes/$HEMI"
is "$(jbody '.mesh_warnings | join("|")')" "$W202" "GET keeps the upload's warnings (mesh_warnings)"
req GET "/v1/shapes?label="
check "... and the list has them too" jq -e --arg id "$HEMI" '[.shapes[] | select(.id == $id) | .mesh_warnings | length] == [1]' "$T/body"

# rename / relabel
req PATCH "/v1/shapes/$C" -d '{"label":"figure"}'
is "$STATUS" 200 "PATCH label: 200"
is "$(jbody .label),$(jbody .name)" "figure,bob" "the label changed, the name kept"
req GET "/v1/shapes?label=figure"
is "$(jbody '[.shapes[].id] | join(",")')" "$C" "the list filters by the new label"
req PATCH "/v1/shapes/$C" -d '{"name":"bobby","label":"toy"}'
is "$(jbody .label),$(jbody .name),$(jbody .status)" "toy,bobby,ready" "both changed; the eigen-system stays"
req PATCH "/v1/shapes/$C" -d '{}'
expect_error 400 missing_field "PATCH with nothing to change"
req PATCH "/v1/shapes/$C" -d '{"colour":"red"}'
expect_error 400 unknown_field "PATCH with an unknown field"
req PATCH "/v1/shapes/$C" -d '{"label":"a\u0001b"}'
expect_error 400 bad_parameter "PATCH with a control character"
req PATCH "/v1/shapes/ffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffff" -d '{"label":"x"}'
expect_error 404 not_found "PATCH an unknown shape"

# %00 and %2F in the URL: libmicrohttpd's decoded path is a C string cut at
# the NUL and turns %2F into a separator; the daemon routes the raw path
req DELETE "/v1/shapes/$C%00junk"
expect_error 400 bad_request "DELETE with %00 in the path"
is "$(jbody .error.where)" path "... where: path"
req GET "/v1/shapes/$C"
is "$STATUS" 200 "... and the shape is still there"
req GET "/v1/shapes/$C%00/x"
expect_error 400 bad_request "GET with %00 then more path"
req GET "/v1/shapes%2F$C"
expect_error 404 not_found "%2F is not a path separator (/v1/shapes%2FID)"
req GET "/v1/shapes/$C%2Feigen"
expect_error 404 not_found "%2F is not a path separator (/v1/shapes/ID%2Feigen)"
req GET "/v1/%73hapes/$C"
is "$STATUS" 200 "other escapes in the path are decoded (%73 = s)"
upload "$(data analytic/icosphere_80faces.off)" "name=%00x"
expect_error 400 bad_parameter "upload with name=%00x"
is "$(jbody .error.where)" name "... where: name"
req GET "/v1/shapes?label=%00"
expect_error 400 bad_parameter "list with label=%00"
req GET "/v1/shapes?label=sph%65re"
is "$(jbody '[.shapes[].id] | index("'$A'") != null')" true "escapes in query values are decoded (label=sph%65re)"
req DELETE "/v1/shapes/$C"
is "$STATUS" 200 "delete"
is "$(jbody .deleted)" true "deleted: true"
req GET "/v1/shapes/$C"
expect_error 404 not_found "deleted shape is gone"
req DELETE "/v1/shapes/$C"
expect_error 404 not_found "delete twice"
req GET "/v1/shapes/$C/eigen"
expect_error 404 not_found "eigen of a deleted shape"
upload "$(data classic/bob_small.off)"
is "$STATUS" 202 "upload again after delete: 202"
is "$(jbody .id)" "$C" "same id again"

# a shape whose eigen-system failed: every route that needs it answers 409
# shape_failed without Retry-After (retrying cannot help). No mesh of the
# test data fails to solve, so the record is set failed in the database
# while the daemon is stopped (its cache starts empty).
wait_status "$A" ready || bail "shape $A is not ready"
stop_daemon
python3 - "$T/db" "$A" <<'PY'
import sqlite3, sys
c = sqlite3.connect(sys.argv[1])
c.execute('PRAGMA foreign_keys=ON')
c.execute('DELETE FROM eigen WHERE shape_id = ?', (sys.argv[2],))
c.execute("UPDATE shapes SET status = 'failed', error_code = 'no_convergence', "
          "error_message = 'eigensolver did not converge' WHERE id = ?", (sys.argv[2],))
c.commit()
PY
start_daemon
req GET "/v1/shapes/$A"
is "$(jbody '.status + " " + .error.code')" "failed no_convergence" "a failed shape: status failed, its error"
for p in eigen spectrum; do
    req GET "/v1/shapes/$A/$p"
    expect_error 409 shape_failed "$p of a failed shape"
    is "$(header Retry-After)" "" "... without Retry-After"
done
# a DELETE while the shape's eigen-system is computing stops the solve (it
# ran on for nothing, holding the background worker), also when the same
# mesh is uploaded again at once: the new row is computed, the old solve
# stops and stores nothing
stop_daemon
DB=$T/solve.db
write_conf "k_max=100"
start_daemon
BIG=$(data conte69_32k/lh.midthickness.off) # 32k vertices: about 6 s at k_max = 100 here
upload "$BIG" "name=big"
GID=$(jbody .id)
for _ in $(seq 1 200); do
    [ "$(curl -s "$URL/v1/shapes/$GID" | jq -r .status)" = computing ] && break
    sleep 0.05
done
req GET "/v1/shapes/$GID"
is "$(jbody .status)" computing "a 32k-vertex shape computing"
req DELETE "/v1/shapes/$GID"
is "$STATUS" 200 "... deleted while it computes"
upload "$BIG" "name=big2"
is "$STATUS:$(jbody .id)" "202:$GID" "... and uploaded again at once: 202, the same id"
check "the new row's eigen-system is computed" wait_status "$GID" ready 120
is "$(grep -c "eigen-system of $GID: stopped, the shape was deleted" "$T/stderr")" 1 "the first solve stopped (the log says so)"
is "$(grep -c "eigen-system of $GID: started" "$T/stderr")" 2 "... and the second ran: two starts"
is "$(sqlite3 "$DB" "SELECT count(*) || ' ' || max(count) FROM eigen WHERE shape_id = '$GID'")" "1 101" "one eigen-system stored, of the new row"
check "stop" stop_daemon
unset DB
done_testing
