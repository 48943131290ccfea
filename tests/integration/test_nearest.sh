#!/usr/bin/env bash
# POST /v1/nearest with pruning (issue 5 item 4): on random small collections
# the pruned top k equals the full ranking of the individual /v1/distance
# values (ascending, ties by id, the query left out), for FBS and exhaustive
# rankings, with and without a label filter; the answer reports how many
# full distances and bounds it computed, and how many of those calls
# stopped at the cutoff (the k-th best value, "cut", "bounds_cut"); a
# cut-off call's lower bound is never cached as a distance; "prune": false
# computes every distance and gives the same answer; the bounds (exhaustive
# d_2, d_4) are below the ranked values. The folded (sign-free) bounds come
# first; at the end, daemons with only the folded bounds and with only d_m
# give the exact top k too.
. "$(dirname "$0")/lib.sh"
write_conf nearest_bound_max_n=4
start_daemon

# Random ellipsoids (icosphere with 162 vertices, axes in [1, 3], a smooth
# bump), a few near-copies of each, labelled by family.
python3 - "$(data analytic/icosphere_320faces.off)" "$T" <<'PY'
import math, random, sys
src, out = sys.argv[1], sys.argv[2]
toks = open(src).read().split()
nv, nf = int(toks[1]), int(toks[2])
xyz = [tuple(float(t) for t in toks[4 + 3 * i:7 + 3 * i]) for i in range(nv)]
faces = [toks[4 + 3 * nv + 4 * f:8 + 3 * nv + 4 * f] for f in range(nf)]
rng = random.Random(20261213)
for fam in range(5):
    ax = [1.0, 1.0 + 2.0 * rng.random(), 1.0 + 2.0 * rng.random()]
    bump = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1))
    for copy in range(3):
        s = 0.0 if copy == 0 else 0.04 * copy
        with open('%s/f%d_%d.off' % (out, fam, copy), 'w') as f:
            f.write('OFF\n%d %d 0\n' % (nv, nf))
            for (x, y, z) in xyz:
                g = 1.0 + 0.3 * math.exp(-4 * ((x - bump[0])**2 + (y - bump[1])**2 + (z - bump[2])**2))
                g += s * math.sin(3 * x + copy) * math.cos(2 * y)
                f.write('%.12f %.12f %.12f\n' % (ax[0] * g * x, ax[1] * g * y, ax[2] * g * z))
            for fc in faces:
                f.write(' '.join(fc) + '\n')
PY
IDS=()
for f in "$T"/f*_*.off; do
    b=$(basename "$f" .off)
    upload "$f" "name=$b&label=${b%%_*}"
    IDS+=("$(jbody .id)")
done
ready=0
for id in "${IDS[@]}"; do wait_status "$id" ready 120 && ready=$((ready + 1)); done
is "$ready" "${#IDS[@]}" "all ${#IDS[@]} shapes ready"

# truth QUERY N EXTRA [LABEL]: every other shape's /v1/distance value, sorted
# (distance, then id) as "id distance" lines
truth() {
    local q="$1" n="$2" extra="$3" label="${4:-}" id
    for id in "${IDS[@]}"; do
        [ "$id" = "$q" ] && continue
        if [ -n "$label" ]; then
            [ "$(curl -s "$URL/v1/shapes/$id" | jq -r .label)" = "$label" ] || continue
        fi
        req POST /v1/distance -d "{\"a\":\"$q\",\"b\":\"$id\",\"n\":$n$extra}"
        echo "$id $(jbody .distance)"
    done | sort -k2,2g -k1,1 >"$T/truth"
}

# check_query DESC QUERY K N EXTRA [LABEL]: pruned nearest first (nothing of
# this ranking cached yet), then the full ranking
TOTAL_CAND=0
TOTAL_COMP=0
TOTAL_CUT=0
check_query() {
    local desc="$1" q="$2" k="$3" n="$4" extra="$5" label="${6:-}"
    local lf=""
    [ -n "$label" ] && lf=",\"label\":\"$label\""
    req POST /v1/nearest -d "{\"shape\":\"$q\",\"k\":$k,\"n\":$n$extra$lf}"
    is "$STATUS" 200 "$desc: 200"
    cp "$T/body" "$T/nn.json"
    truth "$q" "$n" "$extra" "$label"
    local want got
    want=$(head -n "$k" "$T/truth" | awk '{print $1}' | tr '\n' ' ')
    got=$(jq -r '.results[].id' "$T/nn.json" | tr '\n' ' ')
    is "$got" "$want" "$desc: top $k ids = the full ranking"
    want=$(head -n "$k" "$T/truth" | awk '{print $2}' | tr '\n' ' ')
    got=$(jq -r '.results[].distance' "$T/nn.json" | tr '\n' ' ')
    is "$got" "$want" "$desc: distances identical to /v1/distance"
    local cand comp bnd cut bcut
    cand=$(jq -r .candidates "$T/nn.json")
    comp=$(jq -r .computed "$T/nn.json")
    bnd=$(jq -r .bounds_computed "$T/nn.json")
    cut=$(jq -r .cut "$T/nn.json")
    bcut=$(jq -r .bounds_cut "$T/nn.json")
    is "$cand" "$(wc -l <"$T/truth" | tr -d ' ')" "$desc: candidates = every other shape"
    check "$desc: k <= computed <= candidates, bounds reported" \
        test "$comp" -ge "$k" -a "$comp" -le "$cand" -a "$bnd" -ge 0
    check "$desc: 0 <= cut <= computed - k, 0 <= bounds_cut <= bounds_computed" \
        test "$cut" -ge 0 -a "$cut" -le $((comp - k)) -a "$bcut" -ge 0 -a "$bcut" -le "$bnd"
    diag "$desc: computed $comp of $cand ($cut stopped at the cutoff), bounds $bnd ($bcut at the cutoff)"
    TOTAL_CAND=$((TOTAL_CAND + cand))
    TOTAL_COMP=$((TOTAL_COMP + comp))
    TOTAL_CUT=$((TOTAL_CUT + cut))
}

check_query "fbs n=8 q0" "${IDS[0]}" 3 8 ""
check "fbs n=8 q0: a folded bound for every candidate" jq -e '.bound_levels[0].calls == .candidates' "$T/nn.json"
# another ranking of the same query at the same n: the folded bounds come
# from the daemon's memo of recent queries (what lets a retry after 504 resume)
check_query "fbs n=8 n0=2 q0, folded bounds from the memo" "${IDS[0]}" 3 8 ',"n0":2'
check "fbs n=8 n0=2 q0: no level-0 folded bound recomputed" jq -e '.bound_levels[0].calls == 0' "$T/nn.json"
check_query "fbs n=8 q7" "${IDS[7]}" 2 8 ""
check_query "fbs n=10 n0=2 q11" "${IDS[11]}" 4 10 ',"n0":2'
check_query "exhaustive n=6 q4" "${IDS[4]}" 3 6 ',"method":"exhaustive"'
check_query "exhaustive n=5 q13" "${IDS[13]}" 1 5 ',"method":"exhaustive"'
check_query "fbs n=8 label f2, q0" "${IDS[0]}" 2 9 "" f2
check "pruning computed fewer full distances than candidates ($TOTAL_COMP of $TOTAL_CAND)" \
    test "$TOTAL_COMP" -lt "$TOTAL_CAND"
check "some full distance calls stopped at the cutoff ($TOTAL_CUT of $TOTAL_COMP)" test "$TOTAL_CUT" -gt 0

# A mixed query (candidates of every family, a ranking nothing has cached):
# the answer shows "cut"; afterwards the cache holds only full values: every
# forward /v1/distance (cached by the nearest search, or computed now) equals
# the reverse one (not cached by it) to rounding, while a cut-off lower bound
# would be below the value.
req POST /v1/nearest -d "{\"shape\":\"${IDS[5]}\",\"k\":2,\"n\":9}"
is "$STATUS" 200 "mixed query fbs n=9 q5: 200"
cp "$T/body" "$T/mixed.json"
check "mixed query: the answer reports cut > 0 next to computed" \
    jq -e '(.cut | type) == "number" and .cut > 0 and .cut <= .computed and (.bounds_cut | type) == "number"' "$T/mixed.json"
diag "mixed query: computed $(jq -r .computed "$T/mixed.json"), cut $(jq -r .cut "$T/mixed.json")"
q="${IDS[5]}"
bad=0
ncached=0
for id in "${IDS[@]}"; do
    [ "$id" = "$q" ] && continue
    req POST /v1/distance -d "{\"a\":\"$q\",\"b\":\"$id\",\"n\":9}"
    fwd=$(jbody .distance)
    [ "$(jbody .cached)" = true ] && ncached=$((ncached + 1))
    req POST /v1/distance -d "{\"a\":\"$id\",\"b\":\"$q\",\"n\":9}"
    rev=$(jbody .distance)
    jq -en --argjson a "$fwd" --argjson b "$rev" '($a - $b) | fabs <= 1e-9 * $b' >/dev/null || bad=1
done
ok $bad "mixed query: every cached forward distance equals the reverse one (no lower bound cached)"
computed_full=$(jq -r '.computed - .cut' "$T/mixed.json")
is "$ncached" "$computed_full" "mixed query: exactly the full values it computed are cached ($ncached)"
# the same query again: the full values come from the database, the bounds
# (folded, d_m and those of the searches stopped at the cutoff) from the
# daemon's memo of recent queries, so nothing is computed
req POST /v1/nearest -d "{\"shape\":\"${IDS[5]}\",\"k\":2,\"n\":9}"
check "mixed query again: the same results, nothing computed (database and memo)" \
    jq -e --slurpfile m "$T/mixed.json" '.results == $m[0].results and .computed == 0 and .bounds_computed == 0' "$T/body"
check "the response reports the bound dimensions" jq -e '.bound_n == [2, 4] and .pruned == true' "$T/nn.json"
check "the response reports every bound level, the folded ones first, with its calls" \
    jq -e '[.bound_levels[].bound] == ["fold 6/32", "fold 8/8", "fold 10/1", "d_2", "d_4"] and
           .bound_levels[0].calls == .candidates and
           ([.bound_levels[].calls] | add) == .bounds_computed' "$T/nn.json"

# the bounds the searches cached are below the ranked values (d_4 <= d_8 <= FBS_8)
q="${IDS[0]}"
bad=0
for id in "${IDS[@]:1}"; do
    req POST /v1/distance -d "{\"a\":\"$q\",\"b\":\"$id\",\"n\":4,\"method\":\"exhaustive\"}"
    d4=$(jbody .distance)
    req POST /v1/distance -d "{\"a\":\"$q\",\"b\":\"$id\",\"n\":8}"
    d8=$(jbody .distance)
    jq -en --argjson a "$d4" --argjson b "$d8" '$a <= $b * (1 + 1e-12)' >/dev/null || bad=1
done
ok $bad "exhaustive d_4 <= FBS d_8 for every candidate of q0"

# prune false: every distance computed, the same answer
req POST /v1/nearest -d "{\"shape\":\"${IDS[2]}\",\"k\":3,\"n\":7,\"prune\":false}"
is "$STATUS" 200 "prune false: 200"
cp "$T/body" "$T/full.json"
check "prune false: computed = candidates, no bounds" \
    jq -e '.computed == .candidates and .bounds_computed == 0 and .pruned == false' "$T/full.json"
req POST /v1/nearest -d "{\"shape\":\"${IDS[2]}\",\"k\":3,\"n\":7}"
check "pruned answer (now all cached) = the unpruned one" \
    jq -e --slurpfile f "$T/full.json" '.results == $f[0].results and .computed == 0' "$T/body"
req POST "/v1/nearest?k=3&n=7&prune=false" --data-binary "@$T/f2_0.off"
is "$STATUS" 200 "mesh body with prune=false: 200"
req POST "/v1/nearest?k=3&n=7&prune=maybe" --data-binary "@$T/f2_0.off"
expect_error 400 bad_parameter "prune=maybe"
req POST /v1/nearest -d "{\"shape\":\"${IDS[2]}\",\"prune\":1}"
expect_error 400 bad_parameter "prune as a number"

# a mesh body that is not stored: pruned, same top k as the full ranking of
# its distances (computed through the unpruned request)
python3 - "$T/f1_1.off" "$T/new.off" <<'PY'
import sys
t = open(sys.argv[1]).read().split('\n')
nv = int(t[1].split()[0])
rows = t[:2]
for i, l in enumerate(t[2:], 2):
    if i < 2 + nv:
        x, y, z = (float(c) for c in l.split())
        rows.append('%.12f %.12f %.12f' % (x, 1.05 * y, z))
    else:
        rows.append(l)
open(sys.argv[2], 'w').write('\n'.join(rows))
PY
req POST "/v1/nearest?k=3&n=8" --data-binary "@$T/new.off"
is "$STATUS" 200 "new mesh body pruned: 200"
cp "$T/body" "$T/newp.json"
req POST "/v1/nearest?k=3&n=8&prune=false" --data-binary "@$T/new.off"
check "new mesh body: pruned top 3 = full ranking" \
    jq -e --slurpfile f "$T/newp.json" '.results == $f[0].results and .stored == false' "$T/body"
diag "new mesh body: pruned computed $(jq -r .computed "$T/newp.json") of $(jq -r .candidates "$T/newp.json")"

# Large bodies (>= 2 MiB) are read by a worker, small ones by the HTTP
# thread: the same mesh padded with comments gives the same answers.
pad() { # pad IN OUT: IN with 2.5 MB of comment lines appended
    { cat "$1"; python3 -c "print(('# ' + 'x' * 98 + chr(10)) * 25000, end='')"; } >"$2"
}
BAD=$(testdata invalid/mesh_two_components/input)
upload "$BAD"
cp "$T/body" "$T/small_err.json"
pad "$BAD" "$T/bad_big.off"
upload "$T/bad_big.off"
expect_error 422 mesh_invalid "a large unusable mesh (read by a worker)"
check "same message as the small body" \
    jq -e --slurpfile s "$T/small_err.json" '.error.message == $s[0].error.message and .error.where == $s[0].error.where' "$T/body"
pad "$T/f3_2.off" "$T/good_big.off"
upload "$T/good_big.off" "name=padded"
is "$STATUS" 200 "a large body of a stored surface: 200 with the existing record"
is "$(jbody .id)" "${IDS[11]}" "same id as the small upload"
printf 'OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n' >"$T/badref.off"
upload "$T/badref.off"
cp "$T/body" "$T/small_err.json"
st_small=$STATUS
pad "$T/badref.off" "$T/badref_big.off"
upload "$T/badref_big.off"
is "$STATUS" "$st_small" "a face with a bad vertex, large body: the small body's status ($st_small)"
check "same message" jq -e --slurpfile s "$T/small_err.json" '.error.message == $s[0].error.message' "$T/body"
req POST "/v1/nearest?k=2&n=8" --data-binary "@$T/bad_big.off"
expect_error 422 mesh_invalid "nearest with a large unusable mesh body"
check "its advice is the query parameter" jq -e '.error.message | contains("?largest_component=true")' "$T/body"
# a mesh body too small for n: the message gives the usable maximum
req POST "/v1/nearest?k=2&n=8" --data-binary "@$(testdata valid/cube_quads.off)"
expect_error 400 bad_parameter "nearest with a mesh body of 8 vertices and n = 8"
check "  it names the largest usable n" jq -e '.error.message | contains("has 8 vertices, too few for n = 8") and contains("use n <= 6")' "$T/body"
# new.off plus a stray triangle: largest_component=true queries with new.off
python3 - "$T/new.off" "$T/new_stray.off" <<'PY'
import sys
L = open(sys.argv[1]).read().split('\n')
nv, nf = (int(t) for t in L[1].split()[:2])
out = ['OFF', '%d %d 0' % (nv + 3, nf + 1)] + L[2:2 + nv] + ['9 9 9', '10 9 9', '9 10 9'] + \
      L[2 + nv:2 + nv + nf] + ['3 %d %d %d' % (nv, nv + 1, nv + 2)]
open(sys.argv[2], 'w').write('\n'.join(out) + '\n')
PY
req POST "/v1/nearest?k=3&n=8&largest_component=true" --data-binary "@$T/new_stray.off"
is "$STATUS" 200 "mesh body with a stray part and largest_component=true: 200"
check "... the answer of the mesh alone" jq -e --slurpfile f "$T/newp.json" '.results == $f[0].results' "$T/body"
req POST "/v1/nearest?k=3&n=8" --data-binary "@$T/new_stray.off"
expect_error 422 mesh_invalid "the same without it"
req POST "/v1/nearest?largest_component=true" -d "{\"shape\":\"${IDS[0]}\"}"
expect_error 400 bad_parameter "largest_component with a stored shape"

# Only the folded bounds (nearest_bound_max_n = 0), then only d_m
# (nearest_fold_bounds = false), each on a ranking nothing has cached yet.
stop_daemon
write_conf # the defaults: nearest_bound_max_n = 0
start_daemon
check_query "folded bounds only, fbs n=11 q3" "${IDS[3]}" 3 11 ""
# a search stopped at the cutoff leaves no distance in the database, only a
# bound in the memo: q8's nearest (k = 1, n = 7) stops some, and the same
# query again computes nothing (without the memo it stops the same ones again)
req POST /v1/nearest -d "{\"shape\":\"${IDS[8]}\",\"k\":1,\"n\":7}"
cp "$T/body" "$T/q8.json"
check "q8 k=1 n=7: some searches stopped at the cutoff" jq -e '.cut > 0' "$T/q8.json"
req POST /v1/nearest -d "{\"shape\":\"${IDS[8]}\",\"k\":1,\"n\":7}"
check "q8 k=1 n=7 again: the same answer, no search (their bounds from the memo)" \
    jq -e --slurpfile f "$T/q8.json" '.results == $f[0].results and .computed == 0 and .cut == 0' "$T/body"
check "folded bounds only: three fold levels, no d_m" \
    jq -e '[.bound_levels[].bound] == ["fold 6/32", "fold 8/8", "fold 10/1"] and .bound_n == [] and
           .bounds_computed >= .candidates' "$T/nn.json"
# The first folded level runs on nearest_threads threads before the staged
# search (the defaults above: one per CPU) for every candidate without a
# cached value (none at this n): more threads than CPUs give the exact
# answer and that level once per candidate. One thread leaves it to the
# staged search, which may skip a candidate whose cached exhaustive d_m
# already rules it out, so there at most once per candidate.
for t in 3 1; do
    stop_daemon
    write_conf nearest_threads=$t
    start_daemon
    qi=$((t == 3 ? 5 : 10)) n=$((t == 3 ? 13 : 14))
    check_query "nearest_threads=$t, fbs n=$n q$qi" "${IDS[$qi]}" 3 $n ""
    if [ "$t" = 3 ]; then
        check "nearest_threads=3: fold 6/32 once per candidate" \
            jq -e '.bound_levels[0] == {"bound": "fold 6/32", "calls": .candidates}' "$T/nn.json"
    else
        check "nearest_threads=1: fold 6/32 at most once per candidate" \
            jq -e '.bound_levels[0].bound == "fold 6/32" and .bound_levels[0].calls <= .candidates' "$T/nn.json"
    fi
done
stop_daemon
write_conf nearest_fold_bounds=false nearest_bound_max_n=4
start_daemon
check_query "d_m bounds only, fbs n=12 q9" "${IDS[9]}" 2 12 ""
check "d_m bounds only: d_2, d_4" \
    jq -e '[.bound_levels[].bound] == ["d_2", "d_4"] and .bound_n == [2, 4]' "$T/nn.json"

# Stored folds (schema/sql/005_folds.sql): each shape's coarse fold is
# stored with its eigen-system at fold_store_n (default 20, here k_max), and
# a background pass folds the shapes stored before (here at a new
# fold_store_n). A query at that n takes its first two folded levels from
# them ("stored_folds") instead of loading every candidate, with the same
# bounds, calls and answer as when it folds them itself; a damaged row is
# refused, logged, deleted and folded again. cache_mb = 0 keeps no shape
# in memory, so every candidate takes the stored path.
is "$(sqlite3 "$T/db" "SELECT count(*) FROM folds WHERE n = 20")" "${#IDS[@]}" \
    "a stored fold per shape at n = 20, written with its eigen-system"
wait_folds() { # wait_folds N COUNT: until COUNT shapes have a stored fold at n = N (60 s)
    local i
    for i in $(seq 1 300); do
        [ "$(sqlite3 "$T/db" "SELECT count(*) FROM folds WHERE n = $1")" = "$2" ] && return 0
        sleep 0.2
    done
    return 1
}
stop_daemon
write_conf fold_store_n=15 cache_mb=0
start_daemon
check "fold_store_n = 15: the background pass folds every stored shape at n = 15" wait_folds 15 "${#IDS[@]}"
req GET /v1/health
check "health reports the stored folds at n = 15" jq -e --argjson c "${#IDS[@]}" '.folds == {"n": 15, "stored": $c}' "$T/body"
req GET /metrics
check "and so does /metrics" grep -q "^specl2d_folds_stored{n=\"15\"} ${#IDS[@]}\$" "$T/body"
q="${IDS[12]}"
check_query "stored folds, fbs n=15 q12" "$q" 3 15 ""
cp "$T/nn.json" "$T/sf.json"
check "stored folds: the first two folded levels of every candidate come from them" \
    jq -e '.stored_folds > 0 and .stored_folds == .bound_levels[0].calls + .bound_levels[1].calls' "$T/sf.json"
forget_q() { sqlite3 "$T/db" "DELETE FROM distances WHERE (a = '$1' OR b = '$1') AND n = 15"; }
stop_daemon
sqlite3 "$T/db" "DELETE FROM folds"
forget_q "$q"
write_conf fold_store_n=0 cache_mb=0
start_daemon
req POST /v1/nearest -d "{\"shape\":\"$q\",\"k\":3,\"n\":15}"
check "no stored folds (fold_store_n = 0): the same answer, bound calls, computed and cut" \
    jq -e --slurpfile s "$T/sf.json" '.results == $s[0].results and .bound_levels == $s[0].bound_levels and
        .computed == $s[0].computed and .cut == $s[0].cut and .stored_folds == 0' "$T/body"
is "$(sqlite3 "$T/db" "SELECT count(*) FROM folds")" 0 "fold_store_n = 0: nothing folded in the background"
stop_daemon
write_conf fold_store_n=15 cache_mb=0
start_daemon
check "folded again at n = 15" wait_folds 15 "${#IDS[@]}"
victim="${IDS[3]}"
sqlite3 "$T/db" "UPDATE folds SET data = substr(data, 2) WHERE shape_id = '$victim' AND n = 15"
forget_q "$q"
req POST /v1/nearest -d "{\"shape\":\"$q\",\"k\":3,\"n\":15}"
check "a damaged stored fold: the same answer and bound calls" \
    jq -e --slurpfile s "$T/sf.json" '.results == $s[0].results and .bound_levels == $s[0].bound_levels' "$T/body"
check "the damaged fold is logged as unreadable and deleted" \
    grep -q "stored fold of $victim (n = 15) is unreadable, deleted (folded again in the background): not a packed fold" "$T/stderr"
check "and folded again in the background" wait_folds 15 "${#IDS[@]}"
forget_q "$q"
stop_daemon
start_daemon
req POST /v1/nearest -d "{\"shape\":\"$q\",\"k\":3,\"n\":15}"
check "after the refold: the same answer, every candidate's first two levels from stored folds" \
    jq -e --slurpfile s "$T/sf.json" '.results == $s[0].results and .stored_folds == $s[0].stored_folds' "$T/body"

# The look-ahead of fold 10/1 (with nearest_threads >= 2 a second thread
# computes that level for the candidates next in line while the staged
# search works) changes no call and no value: the same query on the same
# ranking (its cached distances deleted, a fresh daemon, so no memo) with 3
# threads and with 1 (no look-ahead) gives the same answer, the same calls
# of every level after the first (the first runs on all threads before the
# staged search with 3), the same computed and cut. cache_mb = 0 makes every
# fold 10/1 load its candidate.
q="${IDS[6]}"
for t in 3 1; do
    stop_daemon
    write_conf nearest_threads=$t cache_mb=0
    sqlite3 "$T/db" "DELETE FROM distances WHERE (a = '$q' OR b = '$q') AND n = 20"
    start_daemon
    req POST /v1/nearest -d "{\"shape\":\"$q\",\"k\":3,\"n\":20}"
    is "$STATUS" 200 "nearest_threads=$t, fbs n=20 q6: 200"
    cp "$T/body" "$T/ahead$t.json"
done
check "look-ahead (3 threads) or none (1): the same answer, calls after the first level, computed, cut" \
    jq -e --slurpfile s "$T/ahead1.json" '.results == $s[0].results and
        .bound_levels[1:] == $s[0].bound_levels[1:] and .computed == $s[0].computed and .cut == $s[0].cut' \
    "$T/ahead3.json"
check "one thread: no look-ahead" jq -e '.bounds_ahead == 0' "$T/ahead1.json"
check "the look-ahead computes at most the fold 10/1 calls" \
    jq -e '.bounds_ahead >= 0 and .bounds_ahead <= .bound_levels[2].calls' "$T/ahead3.json"
diag "look-ahead: $(jq .bounds_ahead "$T/ahead3.json") of $(jq '.bound_levels[2].calls' "$T/ahead3.json") fold 10/1 bounds"

# A deadline shorter than the query: each attempt answers 504 but leaves its
# bounds in the memo, so retrying reaches the exact answer (before, a search
# stopped at the cutoff came back only as a bound just above the k-th best,
# was run again on every attempt, and a query could answer 504 forever).
stop_daemon
write_conf request_timeout_s=0.15
start_daemon
retry() { # retry BODY: POST /v1/nearest until it is not 504 (at most 60 times)
    local i
    ATTEMPTS=0
    for i in $(seq 1 60); do
        ATTEMPTS=$i
        req POST /v1/nearest -d "$1"
        [ "$STATUS" = 504 ] || return 0
    done
}
for qi in 1 6 10; do
    body="{\"shape\":\"${IDS[$qi]}\",\"k\":3,\"n\":16"
    retry "$body}"
    is "$STATUS" 200 "deadline 0.15 s, q$qi n=16: answered after $ATTEMPTS attempt(s)"
    cp "$T/body" "$T/short.json"
    retry "$body,\"prune\":false}"
    check "deadline 0.15 s, q$qi: the same top 3 as every distance" \
        jq -e --slurpfile s "$T/short.json" '.results == $s[0].results' "$T/body"
done
# deleting a shape deletes its stored folds (with its eigen-system)
gone="${IDS[14]}"
check "q14 has stored folds" test "$(sqlite3 "$T/db" "SELECT count(*) FROM folds WHERE shape_id = '$gone'")" -gt 0
req DELETE "/v1/shapes/$gone"
is "$STATUS" 200 "DELETE q14: 200"
is "$(sqlite3 "$T/db" "SELECT count(*) FROM folds WHERE shape_id = '$gone'")" 0 "its stored folds are gone with it"
done_testing
