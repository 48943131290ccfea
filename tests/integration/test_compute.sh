#!/usr/bin/env bash
# POST /v1/distance, /v1/nearest, /v1/map: numbers against independent
# truth (d(a, a) = 0, the identity map, nearest = the sorted individual
# distances, the exhaustive search never worse than FBS), the cache, the
# parameter errors, and -- when the CLI is built -- bit-identical numbers
# to `specl2 distance` / `specl2 map` on the same spectra.
. "$(dirname "$0")/lib.sh"
write_conf
start_daemon

up() { upload "$1" "$2"; echo "$(jbody .id)"; }
A=$(up "$(data analytic/icosphere_320faces.off)" "name=ico&label=sphere")
B=$(up "$(data classic/bob_small.off)" "name=bob&label=toy")
C=$(up "$(data classic/sphere_small.off)" "name=sphs&label=sphere")
D=$(up "$(data classic/decimated-knight.off)" "name=knight&label=toy")
for id in $A $B $C $D; do
    check "shape ${id:0:8} ready" wait_status "$id" ready 120
done

dist() { # dist A B N [extra json]
    req POST /v1/distance -H "Content-Type: application/json" -d "{\"a\":\"$1\",\"b\":\"$2\",\"n\":$3${4:+,$4}}"
}

dist "$A" "$B" 8
is "$STATUS" 200 "distance 200"
is "$(jbody .cached)" false "first time computed"
DAB=$(jbody .distance)
check "distance is positive" jq -e '.distance > 0' "$T/body"
check "distance = max(ab, ba)" jq -e '.distance == ([.ab, .ba] | max)' "$T/body"
is "$(jbody '.signs | length')" 8 "8 signs"
check "signs are +1/-1" jq -e '[.signs[] | select(. != 1 and . != -1)] | length == 0' "$T/body"
is "$(jbody .n0)" 4 "n0 default 4"
is "$(jbody .method)" fbs "method default fbs"
check "timings" jq -e '.timings | has("search_s") and has("total_s")' "$T/body"
cp "$T/body" "$T/first.json"
dist "$A" "$B" 8
is "$(jbody .cached)" true "second time cached"
check "cached answer identical" jq -e --slurpfile f "$T/first.json" '.distance == $f[0].distance and .ab == $f[0].ab and .ba == $f[0].ba and .signs == $f[0].signs' "$T/body"
check "cached timings are this request's (search_s 0), the computing search's beside them" \
    jq -e --slurpfile f "$T/first.json" '.timings.search_s == 0 and .timings.build_s == 0 and .timings.computed_search_s == $f[0].timings.search_s and .timings.total_s < $f[0].timings.total_s' "$T/body"
dist "$A" "$B" 8 '"n0":4,"method":"fbs"'
is "$(jbody .cached)" true "explicit defaults hit the same cache entry"

dist "$A" "$A" 8
check "d(a, a) = 0" jq -e '.distance == 0 and .ab == 0 and .ba == 0' "$T/body"
check "d(a, a) signs all +1" jq -e '[.signs[] | select(. != 1)] | length == 0' "$T/body"
dist "$B" "$A" 8
check "d(b, a) = d(a, b) to 1e-9 relative" jq -e --argjson d "$DAB" '((.distance - $d) / $d | fabs) < 1e-9' "$T/body"
dist "$A" "$B" 6 '"method":"fbs","n0":2'
FBS=$(jbody .distance)
dist "$A" "$B" 6 '"method":"exhaustive"'
is "$STATUS" 200 "exhaustive 200"
check "exhaustive counts its sign vectors" jq -e '.sign_vectors >= 1' "$T/body"
is "$(jbody .n0)" 6 "exhaustive reports n0 = n"
check "exhaustive <= fbs" jq -e --argjson f "$FBS" '.distance <= $f' "$T/body"

dist "$A" "$B" 21
expect_error 400 bad_parameter "n > k_max"
is "$(jbody .error.where)" n "where = n"
dist "$A" "$B" 4 '"n0":5'
expect_error 400 bad_parameter "n0 > n"
dist "$A" "$B" 4 '"method":"magic"'
expect_error 400 bad_parameter "unknown method"
dist "$A" "$B" 17 '"method":"exhaustive"'
expect_error 400 bad_parameter "exhaustive n > 16"
dist "$A" "$B" 20 '"n0":17'
expect_error 400 bad_parameter "n0 > 16"
dist "$A" "$B" '"8"'
expect_error 400 bad_parameter "n as a string"
dist "$A" "$B" 0
expect_error 400 bad_parameter "n = 0"
dist "$A" "ffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffff" 4
expect_error 404 not_found "unknown b"
is "$(jbody .error.where)" b "where = b"
dist "$A" "nothex" 4
expect_error 404 not_found "malformed b"

# "cutoff": decide against T. Below the value: a certified lower bound in
# (T, value], no signs/ab/ba, and nothing cached; at or above it: the value.
dist "$C" "$D" 8 '"method":"fbs","n0":4,"cutoff":0'
is "$STATUS" 200 "cutoff 0: 200"
check "cutoff 0: above_cutoff, a bound > 0, signs/ab/ba null ($(jq -c '[.distance,.above_cutoff]' "$T/body"))" jq -e '.above_cutoff == true and .distance > 0 and .cutoff == 0 and .signs == null and .ab == null and .ba == null and .cached == false' "$T/body"
dist "$C" "$D" 8
is "$(jbody .cached)" false "a cut-off bound was not cached"
cp "$T/body" "$T/cd.json"
DCD=$(jbody .distance)
check "no cutoff: no above_cutoff field" jq -e 'has("above_cutoff") | not' "$T/body"
HALF=$(jq -n "$DCD / 2")
# a fresh pair (n = 7: nothing cached yet) below and above its value
dist "$C" "$D" 7 "\"cutoff\":0.000001"
check "cutoff far below: above_cutoff with a bound in (cutoff, value]" jq -e '.above_cutoff == true and .distance > .cutoff' "$T/body"
LB=$(jbody .distance)
dist "$C" "$D" 7
check "the bound ($LB) is at most the value ($(jbody .distance))" jq -e --argjson lb "$LB" '.distance >= $lb and .cached == false' "$T/body"
dist "$C" "$D" 8 "\"cutoff\":$DCD"
check "cutoff = the value: the cached value itself, above_cutoff false" jq -e --slurpfile f "$T/cd.json" '.above_cutoff == false and .distance == $f[0].distance and .signs == $f[0].signs and .cached == true' "$T/body"
dist "$C" "$D" 8 "\"cutoff\":\"high\""
expect_error 400 bad_parameter "cutoff as a string"
dist "$C" "$D" 8 '"cutoff":-1'
expect_error 400 bad_parameter "a negative cutoff"
is "$(jbody .error.message)" "cutoff must be a number >= 0, not less" "... says what it must be"
dist "$C" "$D" 8 '"cutoff":18446744073709551616'
is "$STATUS" 200 "cutoff past 64-bit integers: a number like any other (200)"
check "... and the exact value, below it" jq -e --slurpfile f "$T/cd.json" '.above_cutoff == false and .distance == $f[0].distance' "$T/body"
# integers past 64 bits: the field and its range, not jansson's bad_json
dist "$A" "$B" 9223372036854775808
expect_error 400 bad_parameter "n = 2^63"
is "$(jbody .error.where)" n "... where: n"
is "$(jbody .error.message)" "n = about 9.22e+18 is out of range [1, 20]" "... with its range"
dist "$A" "$B" 4 '"n0":-99999999999999999999'
expect_error 400 bad_parameter "n0 = -1e20"
is "$(jbody .error.message)" "n0 = about -1e+20 is out of range [1, 4]" "... names n0 and its range"
dist "$A" "$B" 99999999999999999999 '"n0":'
expect_error 400 bad_json "a big integer in a body that is not JSON: bad_json"
check "... at the place of the first error" grep -q "too big integer" <<<"$(jbody .error.message)"
dist "$C" "$D" 8 "\"cutoff\":$HALF"
check "cutoff below a cached value: the exact cached value, above_cutoff true, with its signs" jq -e --slurpfile f "$T/cd.json" '.distance == $f[0].distance and .above_cutoff == true and .cached == true and .signs == $f[0].signs and .ab == $f[0].ab' "$T/body"

# a shape still computing: 409 with Retry-After
BIG=$(data analytic/icosphere_20480faces.off)
upload "$BIG" "name=big"
E=$(jbody .id)
dist "$A" "$E" 4
expect_error 409 shape_not_ready "distance to a shape still computing"
check "409 has Retry-After" test -n "$(header Retry-After)"
req DELETE "/v1/shapes/$E"
is "$STATUS" 200 "delete the shape while it computes"

# nearest = the individual distances, sorted, without the query itself
req POST /v1/nearest -d "{\"shape\":\"$A\",\"k\":5,\"n\":8}"
is "$STATUS" 200 "nearest 200"
is "$(jbody '.results | length')" 3 "3 other ready shapes"
check "query left out" jq -e --arg a "$A" '[.results[].id] | index($a) == null' "$T/body"
check "ascending" jq -e '[.results[].distance] as $d | $d == ($d | sort)' "$T/body"
cp "$T/body" "$T/nearest.json"
all_ok=0
for id in $B $C $D; do
    dist "$A" "$id" 8
    want=$(jbody .distance)
    got=$(jq -r --arg id "$id" '.results[] | select(.id == $id) | .distance' "$T/nearest.json")
    [ "$want" = "$got" ] || { all_ok=1; diag "nearest $id: $got, distance: $want"; }
done
ok $all_ok "nearest distances identical to /v1/distance"
req POST /v1/nearest -d "{\"shape\":\"$A\",\"k\":1,\"n\":8}"
is "$(jbody '.results | length')" 1 "k = 1"
is "$(jbody '.results[0].id')" "$(jq -r '.results[0].id' "$T/nearest.json")" "k = 1 is the first of k = 5"
req POST /v1/nearest -d "{\"shape\":\"$A\",\"n\":8,\"label\":\"sphere\"}"
is "$(jbody '[.results[].id] | join(",")')" "$C" "label filter: only the other sphere"
check "result carries name and label" jq -e '.results[0].name == "sphs" and .results[0].label == "sphere"' "$T/body"
# a mesh as the body: the stored icosphere again -> the same answer
req POST "/v1/nearest?k=5&n=8" --data-binary "@$(data analytic/icosphere_320faces.off)"
is "$STATUS" 200 "nearest by mesh body"
is "$(jbody .query)" "$A" "the body is recognised as the stored shape"
check "same results as by id" jq -e --slurpfile f "$T/nearest.json" '.results == $f[0].results' "$T/body"
# a mesh that is not stored: solved on the fly, compared with all 4 ready shapes
req POST "/v1/nearest?k=5&n=8" --data-binary "@$(data analytic/icosphere_80faces.off)"
is "$STATUS" 200 "nearest by a new mesh"
is "$(jbody .stored)" false "not stored"
is "$(jbody '.results | length')" 4 "compared with every ready shape"
check "the spheres come first" jq -e --arg a "$A" --arg c "$C" '[.results[0].id, .results[1].id] | sort == ([$a, $c] | sort)' "$T/body"
req GET "/v1/shapes/$(jbody .query)"
expect_error 404 not_found "a nearest query does not store its mesh"
req POST /v1/nearest -d "{\"shape\":\"$A\",\"k\":0}"
expect_error 400 bad_parameter "k = 0"
req POST "/v1/nearest?k=2" -d "{\"shape\":\"$A\"}"
expect_error 400 bad_parameter "query parameters with a JSON body"
req POST "/v1/nearest?k=2" --data-binary "@$(testdata invalid/mesh_two_components/input)"
expect_error 422 mesh_invalid "nearest with an unusable mesh"

# maps
req POST /v1/map -d "{\"source\":\"$A\",\"target\":\"$A\",\"n\":8}"
is "$STATUS" 200 "map 200"
check "identity map: every vertex maps to itself" jq -e '(.map.vertex | length) == 162 and .map.vertex == .map.nearest_vertex' "$T/body"
check "barycentric weights sum to 1" jq -e '(.map.w0 | length) == 162 and ([range(0; .map.w0 | length) as $i | (.map.w0[$i] + .map.w1[$i] + .map.w2[$i] - 1) | fabs] | max < 1e-9)' "$T/body"
req POST /v1/map -d "{\"source\":\"$B\",\"target\":\"$A\",\"n\":8}"
is "$(jbody '.map.vertex | length')" 250 "a row per source vertex"
check "targets are triangles of the target" jq -e '[.map.triangle[] | select(. < 0 or . >= 320)] | length == 0' "$T/body"
cp "$T/body" "$T/map.json"
req POST /v1/map -H "Accept: text/csv" -d "{\"source\":\"$B\",\"target\":\"$A\",\"n\":8}"
is "$STATUS" 200 "map as CSV"
is "$(header Content-Type)" text/csv "CSV type"
is "$(head -1 "$T/body")" "vertex,triangle,w0,w1,w2,nearest_vertex" "CSV header"
is "$(($(wc -l <"$T/body") - 1))" 250 "250 CSV rows"
python3 - "$T/map.json" "$T/body" <<'PY'
import csv, json, sys
j = json.load(open(sys.argv[1]))['map']
rows = list(csv.DictReader(open(sys.argv[2])))
ok = len(rows) == len(j['vertex']) and all(
    int(r['vertex']) == j['vertex'][i] and int(r['triangle']) == j['triangle'][i]
    and float(r['w0']) == j['w0'][i] and float(r['w1']) == j['w1'][i] and float(r['w2']) == j['w2'][i]
    and int(r['nearest_vertex']) == j['nearest_vertex'][i] for i, r in enumerate(rows))
sys.exit(0 if ok else 1)
PY
ok $? "CSV and JSON maps agree to the last bit"
# content negotiation with q-values (codec_accept_prefers has the full table)
req POST /v1/map -H "Accept: text/csv;q=0, application/json" -d "{\"source\":\"$B\",\"target\":\"$A\",\"n\":8}"
is "$(header Content-Type)" application/json "Accept text/csv;q=0: JSON"
cmp -s "$T/body" "$T/map.json"
ok $? "the same JSON map"
req POST /v1/map -H "Accept: text/*" -d "{\"source\":\"$B\",\"target\":\"$A\",\"n\":8}"
is "$(header Content-Type)" text/csv "Accept text/*: CSV"
req POST /v1/map -H "Accept: */*" -d "{\"source\":\"$B\",\"target\":\"$A\",\"n\":8}"
is "$(header Content-Type)" application/json "Accept */*: JSON"
req POST /v1/map -d "{\"source\":\"$B\",\"target\":\"$A\"}"
expect_error 400 bad_parameter "map default n = 30 > k_max = 20"
check "the message says n was the default and what to pass" jq -e '.error.message | contains("n defaults to 30") and contains("pass \"n\" <= 20")' "$T/body"
req POST /v1/map -d "{\"source\":\"$B\"}"
expect_error 400 missing_field "map without target"
# integers written as reals (Python's json.dumps of a float): the same request
req POST /v1/distance -d "{\"a\":\"$A\",\"b\":\"$B\",\"n\":8,\"n0\":4}"
D_INT=$(jbody .distance)
req POST /v1/distance -d "{\"a\":\"$A\",\"b\":\"$B\",\"n\":8.0,\"n0\":4e0}"
is "$STATUS $(jbody .distance) $(jbody .n)" "200 $D_INT 8" "n 8.0 and n0 4e0 are 8 and 4"
req POST /v1/distance -d "{\"a\":\"$A\",\"b\":\"$B\",\"n\":8.5}"
expect_error 400 bad_parameter "n 8.5 is no integer"
req POST /v1/distance -d "{\"a\":\"$A\",\"b\":\"$B\",\"n\":null,\"n0\":null}"
is "$(jbody .n)" 20 "distance: n null is the default, 20 (= k_max here)"

# the distance cache counters: one computed distance is one miss, its repeat one hit
metric() { curl -s "$URL/metrics" | awk -v m="$1" '$1 == m { print $2 }'; }
M0=$(metric specl2d_distance_cache_misses_total)
H0=$(metric specl2d_distance_cache_hits_total)
dist "$A" "$C" 5
is "$(jbody .cached)" false "a new pair: computed"
dist "$A" "$C" 5
is "$(jbody .cached)" true "again: cached"
is "$(( $(metric specl2d_distance_cache_misses_total) - M0 )),$(( $(metric specl2d_distance_cache_hits_total) - H0 ))" "1,1" \
    "metrics: one miss for the computed distance (it counted two), one hit for the repeat"
# cache_indexes (default yes): a shape's hierarchy at (n, n0) is built once
# and reused by its next distance; the values are the ones without it (the
# CLI's, checked further down, and the cached ones above). Three new shapes,
# so that none holds its 4 hierarchies already.
for i in 1 2 3; do jitter "$(data classic/bob_small.off)" "$T/ij$i.off" "$((300 + i))"; done
E1=$(up "$T/ij1.off" "name=ij1")
E2=$(up "$T/ij2.off" "name=ij2")
E3=$(up "$T/ij3.off" "name=ij3")
for e in "$E1" "$E2" "$E3"; do wait_status "$e" ready 60 || diag "$e not ready"; done
I0=$(metric specl2d_index_cache_misses_total)
J0=$(metric specl2d_index_cache_hits_total)
dist "$E1" "$E2" 8
D_12=$(jbody .distance)
dist "$E1" "$E3" 8
is "$(( $(metric specl2d_index_cache_misses_total) - I0 )),$(( $(metric specl2d_index_cache_hits_total) - J0 ))" "3,1" \
    "metrics: (e1, e2) and (e1, e3) build 3 hierarchies and reuse e1's once"

# a shape too small for n: 8 vertices keep k = 6 eigenfunctions beyond lambda_0
Q=$(up "$(testdata valid/cube_quads.off)" "name=cube&label=sphere")
check "cube ready" wait_status "$Q" ready 60
dist "$A" "$Q" 8
expect_error 400 bad_parameter "distance with n beyond a small shape's eigenpairs"
check "the message names the shape and what it holds" jq -e --arg q "$Q" '(.error.message | contains($q) and contains("(cube)") and contains("6 eigenfunctions") and contains("use n <= 6")) and .error.where == "b"' "$T/body"
dist "$A" "$Q" 6
is "$STATUS" 200 "distance with n = 6 on the cube"
req POST /v1/map -d "{\"source\":\"$Q\",\"target\":\"$A\",\"n\":8}"
expect_error 400 bad_parameter "map from a shape with too few eigenpairs"
req POST /v1/nearest -d "{\"shape\":\"$Q\",\"k\":2,\"n\":8}"
expect_error 400 bad_parameter "nearest from a shape with too few eigenpairs"
req POST /v1/nearest -d "{\"shape\":\"$A\",\"k\":3,\"n\":8,\"label\":\"sphere\"}"
is "$STATUS" 200 "nearest with a small candidate: 200"
is "$(jbody '[.results[].id] | join(",")')" "$C" "the small candidate is left out of the results"
is "$(jbody .too_small)" 1 "too_small counts it"
is "$(jbody .candidates)" 1 "candidates: the one that has d_8"
req POST /v1/nearest -d "{\"shape\":\"$A\",\"k\":3,\"n\":6,\"label\":\"sphere\"}"
is "$(jbody '.results | length'),$(jbody .too_small)" "2,0" "with n = 6 the cube is a candidate"

# identical to the CLI on the same eigen-systems
if [ -n "${SPECL2:-}" ]; then
    curl -s -o "$T/a.sl2" "$URL/v1/shapes/$A/spectrum"
    curl -s -o "$T/b.sl2" "$URL/v1/shapes/$B/spectrum"
    curl -s -o "$T/e1.sl2" "$URL/v1/shapes/$E1/spectrum"
    curl -s -o "$T/e2.sl2" "$URL/v1/shapes/$E2/spectrum"
    "$SPECL2" distance "$T/e1.sl2" "$T/e2.sl2" -n 8 --json >"$T/e12_cli.json" 2>/dev/null
    check "a distance with kept hierarchies (cache_indexes) is the CLI's to the bit" \
        jq -e --arg d "$D_12" '.distance == ($d | tonumber)' "$T/e12_cli.json"
    # exhaustive search (levels of 4 signs) through kept hierarchies, twice: built, then reused
    req POST /v1/distance -d "{\"a\":\"$E2\",\"b\":\"$E3\",\"n\":8,\"method\":\"exhaustive\"}"
    cp "$T/body" "$T/e23_ex.json"
    req POST /v1/distance -d "{\"a\":\"$E3\",\"b\":\"$E1\",\"n\":8,\"method\":\"exhaustive\"}"
    curl -s -o "$T/e3.sl2" "$URL/v1/shapes/$E3/spectrum"
    "$SPECL2" distance "$T/e2.sl2" "$T/e3.sl2" -n 8 --exhaustive --json >"$T/e23_cli.json" 2>/dev/null
    "$SPECL2" distance "$T/e3.sl2" "$T/e1.sl2" -n 8 --exhaustive --json >"$T/e31_cli.json" 2>/dev/null
    check "exhaustive distances with kept hierarchies are the CLI's to the bit" \
        jq -e --slurpfile a "$T/e23_ex.json" --slurpfile c "$T/e23_cli.json" --slurpfile d "$T/e31_cli.json" \
        '$a[0].distance == $c[0].distance and $a[0].signs == $c[0].signs and .distance == $d[0].distance and .signs == $d[0].signs' "$T/body"
    "$SPECL2" distance "$T/a.sl2" "$T/b.sl2" -n 8 --json >"$T/cli.json" 2>/dev/null
    ok $? "specl2 distance on the daemon's spectra"
    check "distance, ab, ba, signs bit-identical to the CLI" jq -e --slurpfile c "$T/cli.json" '.distance == $c[0].distance and .ab == $c[0].ab and .ba == $c[0].ba and .signs == $c[0].signs' "$T/first.json"
    "$SPECL2" map "$T/b.sl2" "$T/a.sl2" -n 8 -o "$T/cli_map.csv" 2>/dev/null
    ok $? "specl2 map on the daemon's spectra"
    cmp -s "$T/cli_map.csv" "$T/body" || true
    req POST /v1/map -H "Accept: text/csv" -d "{\"source\":\"$B\",\"target\":\"$A\",\"n\":8}"
    check "CSV map byte-identical to specl2 map -o" cmp -s "$T/cli_map.csv" "$T/body"
    # the same eigen-system from the mesh file, to the last bit (k_max = 20)
    "$SPECL2" eigen "$(data classic/bob_small.off)" -k 20 -o "$T/cli_b.sl2" >/dev/null 2>&1
    ok $? "specl2 eigen on bob_small"
    check "specl2 eigen -o is byte-identical to the daemon's spectrum file" cmp "$T/cli_b.sl2" "$T/b.sl2"
    # BLAS threads never change the bits (threaded OpenBLAS splits ARPACK's
    # reductions: the 32k cortex differed in the last bits before specl2 ran
    # BLAS single-threaded)
    M32=$(data conte69_32k/lh.midthickness.off)
    OPENBLAS_NUM_THREADS=1 "$SPECL2" eigen "$M32" -k 8 -o "$T/t1.sl2" >/dev/null 2>&1
    OPENBLAS_NUM_THREADS=4 "$SPECL2" eigen "$M32" -k 8 -o "$T/t4.sl2" >/dev/null 2>&1
    ok $? "specl2 eigen on the 32k cortex"
    check "32k eigen-system identical with OPENBLAS_NUM_THREADS=1 and 4" cmp "$T/t1.sl2" "$T/t4.sl2"
fi
done_testing
