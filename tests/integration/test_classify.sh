#!/usr/bin/env bash
# tests/integration/test_classify.sh: clients/classify.sh against a live
# specl2d on a small labelled set, and the job endpoints it uses
# (GET /v1/jobs/{id}/mds, /evaluation). TAP.
#
# usage: test_classify.sh SPECL2D SPECL2 CLASSIFY_SH
# The set: three classes of ellipsoids with distinct axes (so no eigenvalue
# is degenerate and the eigenbases are well defined), each class a rotated,
# uniformly scaled and slightly stretched copy of the same ellipsoid.
# Truth: the daemon's matrix must equal the offline `specl2 matrix` of the
# same files, its evaluation and MDS must equal `specl2 evaluate` / `mds` of
# that matrix, and such separated classes must be classified without error.
set -u
. "$(dirname "$0")/../jq_strict.sh"
SPECL2D=$1
SPECL2=$2
CLASSIFY=$3
TDATA=${SL2_TEST_DATA:?}
T=$(mktemp -d /tmp/specl2_classify.XXXXXX)
PID=""
n=0
failed=0
cleanup() {
    if [ -n "$PID" ] && kill -0 "$PID" 2>/dev/null; then
        kill "$PID" 2>/dev/null
        wait "$PID" 2>/dev/null
    fi
    if [ "$failed" -eq 0 ]; then rm -rf "$T"; else echo "# kept $T" >&2; fi
}
trap cleanup EXIT
ok() { n=$((n + 1)); if [ "$1" = 0 ]; then echo "ok $n - $2"; else echo "not ok $n - $2"; failed=$((failed + 1)); fi; }
check() { local d=$1; shift; if "$@" >/dev/null 2>&1; then ok 0 "$d"; else ok 1 "$d"; fi; }
bail() { echo "Bail out! $*"; [ -f "$T/log" ] && sed 's/^/# daemon: /' "$T/log" | tail -20; exit 1; }

# ---- the labelled set: DATA/<label>/<name>.off (one without an extension,
# as FreeSurfer names its surfaces: its name is the whole file name)
ICO=$TDATA/valid/icosphere_320.off
[ -f "$ICO" ] || bail "missing $ICO"
ellipsoid() { # label name ax ay az angle scale
    mkdir -p "$T/data/$1"
    awk -v ax="$3" -v ay="$4" -v az="$5" -v t="$6" -v s="$7" '
        NR == 1 { print; next }
        NR == 2 { print; nv = $1; next }
        NR - 2 <= nv { x = $1 * ax; y = $2 * ay; z = $3 * az
                       printf "%.12g %.12g %.12g\n", s * (cos(t) * x - sin(t) * y), s * (sin(t) * x + cos(t) * y), s * z; next }
        { print }' "$ICO" >"$T/data/$1/$2"
}
ellipsoid egg e1.off 1 1.4 2.0 0 1
ellipsoid egg e2.off 1 1.42 2.0 0.7 3
ellipsoid egg lh.e3 1.02 1.4 2.03 2.1 0.5
ellipsoid cigar c1.off 1 1.3 4.0 0 1
ellipsoid cigar c2.off 1 1.32 4.1 1.3 2
ellipsoid cigar c3.off 1.01 1.3 3.95 -0.4 7
ellipsoid lens l1.off 1 2.5 3.5 0 1
ellipsoid lens l2.off 1 2.55 3.5 0.9 0.3
ellipsoid lens l3.off 1.02 2.5 3.55 2.6 4
FILES=$(find "$T/data" -type f | sort)

# ---- the daemon: free loopback port, temporary database, small k_max
printf 'k_max = 12\nworkers = 2\nlog_level = warn\n' >"$T/conf"
"$SPECL2D" --db "$T/db" --listen 127.0.0.1:0 --port-file "$T/port" --config "$T/conf" >"$T/log" 2>&1 &
PID=$!
for _ in $(seq 100); do [ -s "$T/port" ] && break; sleep 0.1; done
[ -s "$T/port" ] || bail "specl2d did not start"
URL="http://127.0.0.1:$(cat "$T/port")"

# ---- --help: the whole comment block, to its exit statuses
bash "$CLASSIFY" --help >"$T/help" 2>&1
ok $? "classify.sh --help exits 0"
check "... its last line gives the exit statuses (the text is not cut)" \
    test "$(tail -1 "$T/help")" = "Needs bash, curl and jq. Exit status: 0 ok, 2 bad input, 1 server or job failure."

# ---- classify.sh against the daemon
bash "$CLASSIFY" --server "$URL" -n 8 --n0 4 --poll 0.2 --out "$T/out" "$T/data" >"$T/stdout" 2>"$T/stderr"
rc=$?
ok $rc "classify.sh exits 0 (stderr: $(tail -1 "$T/stderr"))"
for f in matrix.csv mds.csv mds.svg confusion.csv evaluation.json; do
    check "wrote $f" test -s "$T/out/$f"
done
check "prints accuracy, nearest-neighbor, first-tier, second-tier and mAP" \
    bash -c "grep -q '^accuracy: ' '$T/stdout' && grep -q '^nearest-neighbor: ' '$T/stdout' && grep -q '^first-tier: ' '$T/stdout' && grep -q '^second-tier: ' '$T/stdout' && grep -q '^mAP: ' '$T/stdout'"
check "progress was shown (done/total and time left)" grep -q 'pairs (.*left' "$T/stderr"
ok $([ "$(grep '^accuracy: ' "$T/stdout")" = "accuracy: 1" ] && echo 0 || echo 1) \
    "separated classes: $(grep '^accuracy: ' "$T/stdout") (want 1)"

# matrix.csv: 9 shapes, labelled, symmetric, zero diagonal
M=$T/out/matrix.csv
check "matrix.csv header is name,label + 9 names" \
    bash -c "head -1 '$M' | awk -F, '\$1 == \"name\" && \$2 == \"label\" && NF == 11 { f = 1 } END { exit !f }'"
check "... the names: the files' without .off, lh.e3 whole (no format extension)" \
    test "$(head -1 "$M")" = "name,label,c1,c2,c3,e1,e2,lh.e3,l1,l2,l3"
check "matrix.csv has 9 rows with labels egg/cigar/lens" \
    bash -c "[ \$(tail -n +2 '$M' | wc -l) = 9 ] && tail -n +2 '$M' | cut -d, -f2 | sort -u | tr '\n' ' ' | grep -qx 'cigar egg lens '"
check "matrix.csv is symmetric with a zero diagonal and positive off-diagonal" \
    awk -F, 'NR > 1 { for (j = 3; j <= NF; j++) d[NR - 1, j - 2] = $j; m = NR - 1 }
             END { for (i = 1; i <= m; i++) for (j = 1; j <= m; j++) {
                       if (i == j && d[i, j] != 0) exit 1
                       if (i != j && (d[i, j] != d[j, i] || d[i, j] <= 0)) exit 1 }
                   exit m != 9 }' "$M"

# the daemon's numbers are the CLI's: offline matrix of the same files
# (the daemon's eigen-systems have k = 12 pairs, the CLI's k = n = 8, so the
# last digits differ: compare to 1e-7)
# shellcheck disable=SC2086
"$SPECL2" matrix $FILES -n 8 --n0 4 -o "$T/offline.csv" >/dev/null 2>"$T/offline.err"
ok $? "offline specl2 matrix of the same files"
check "daemon matrix = offline specl2 matrix (max |diff| < 1e-7)" \
    awk -F, 'FNR == 1 { next } FILENAME == ARGV[1] { for (j = 3; j <= NF; j++) a[$1, j] = $j; next }
             { for (j = 3; j <= NF; j++) { x = a[$1, j] - $j; if (x < 0) x = -x; if (x > 1e-7) bad = 1; seen++ } }
             END { exit bad || seen != 81 }' "$M" "$T/offline.csv"

# evaluation and MDS equal the CLI's on the daemon's matrix
"$SPECL2" evaluate "$M" --json >"$T/eval_cli.json"
check "daemon evaluation = specl2 evaluate of matrix.csv (accuracy, NN, tiers, mAP, confusion)" \
    jq -e -n --slurpfile a "$T/out/evaluation.json" --slurpfile b "$T/eval_cli.json" '
        def near(x; y): ((x - y) | fabs) < 1e-12;
        $a[0] as $s | $b[0] as $c
        | near($s.accuracy; $c.accuracy) and near($s.nearest_neighbor; $c.nearest_neighbor)
          and near($s.first_tier; $c.first_tier) and near($s.second_tier; $c.second_tier)
          and near($s.mean_ap; $c.mean_ap) and $s.queries == $c.queries'
check "confusion.csv is diagonal with 3 per class" \
    awk -F, 'NR > 1 { for (j = 2; j <= NF; j++) if ((j - 1 == NR - 1) != ($j == 3) ) bad = 1; rows++ } END { exit bad || rows != 3 }' \
    "$T/out/confusion.csv"
"$SPECL2" mds "$M" -o "$T/mds_cli.csv" >/dev/null
check "daemon MDS = specl2 mds of matrix.csv (1e-9)" \
    awk -F, 'FNR == 1 { next } FILENAME == ARGV[1] { x[$1] = $3; y[$1] = $4; next }
             { dx = x[$1] - $3; dy = y[$1] - $4; if (dx * dx + dy * dy > 1e-18) bad = 1; c++ } END { exit bad || c != 9 }' \
    "$T/out/mds.csv" "$T/mds_cli.csv"
check "mds.svg: one point per shape plus a legend entry per class, names as tooltips" \
    bash -c "[ \$(grep -o '<circle' '$T/out/mds.svg' | wc -l) = 12 ] && grep -q '<title>e1 (egg)</title>' '$T/out/mds.svg' && tail -1 '$T/out/mds.svg' | grep -q '</svg>'"

# ---- the endpoints directly
JOB=$(jq -r '.id' "$T/out/job.json")
code=$(curl -s -o "$T/r" -w '%{http_code}' "$URL/v1/jobs/$JOB/mds?dims=3")
check "GET /v1/jobs/{id}/mds?dims=3: 200, 9 points of 3 coordinates, eigenvalues descending" \
    jq -e --arg code "$code" '$code == "200" and (.points | length) == 9 and all(.points[]; (.coords | length) == 3)
        and .eigenvalues[0] >= .eigenvalues[1] and .eigenvalues[1] >= .eigenvalues[2]' "$T/r"
code=$(curl -s -o "$T/r" -w '%{http_code}' "$URL/v1/jobs/$JOB/mds?dims=10")
check "mds dims > shapes: 400 bad_parameter" jq -e --arg code "$code" '$code == "400" and .error.code == "bad_parameter" and .error.where == "dims"' "$T/r"
code=$(curl -s -o "$T/r" -w '%{http_code}' "$URL/v1/jobs/$JOB/mds?dims=x")
check "mds dims=x: 400" jq -e --arg code "$code" '$code == "400" and .error.code == "bad_parameter"' "$T/r"
code=$(curl -s -o "$T/r" -w '%{http_code}' "$URL/v1/jobs/$JOB/mds?frob=1")
check "mds with an unknown query parameter: 400" test "$code" = 400
code=$(curl -s -o "$T/r" -w '%{http_code}' "$URL/v1/jobs/0123456789abcdef0123456789abcdef/evaluation")
check "evaluation of an unknown job: 404 not_found" jq -e --arg code "$code" '$code == "404" and .error.code == "not_found"' "$T/r"
code=$(curl -s -o "$T/r" -w '%{http_code}' "$URL/v1/jobs/nonsense/mds")
check "mds of a malformed job id: 404" test "$code" = 404
code=$(curl -s -o "$T/r" -w '%{http_code}' -X POST "$URL/v1/jobs/$JOB/evaluation")
check "POST on evaluation: 405" test "$code" = 405
code=$(curl -s -o "$T/r" -w '%{http_code}' "$URL/v1/jobs/$JOB/evaluation")
check "evaluation lists every shape with its prediction" \
    jq -e --arg code "$code" '$code == "200" and (.shapes | length) == 9 and all(.shapes[]; .predicted == .label) and .classes == ["cigar", "egg", "lens"]' "$T/r"

# an unlabelled shape: evaluation answers 409 unlabelled, MDS still works
id_u=$(curl -s --data-binary "@$TDATA/valid/icosphere_80.obj" "$URL/v1/shapes?name=nolabel" | jq -r .id)
id_e=$(jq -r '.ids[0]' "$T/out/job.json")
for _ in $(seq 100); do
    [ "$(curl -s "$URL/v1/shapes/$id_u" | jq -r .status)" = ready ] && break
    sleep 0.1
done
job2=$(curl -s -X POST -H 'Content-Type: application/json' \
    --data-binary "{\"type\":\"matrix\",\"shapes\":[\"$id_u\",\"$id_e\"],\"n\":6,\"n0\":3}" "$URL/v1/jobs" | jq -r .id)
# a job that is not done yet (exhaustive n = 12 over 3 pairs, asked at once): 409, then cancelled
ids3=$(jq -c '.ids[0:3]' "$T/out/job.json")
job3=$(curl -s -X POST -H 'Content-Type: application/json' \
    --data-binary "{\"type\":\"matrix\",\"shapes\":$ids3,\"n\":12,\"method\":\"exhaustive\"}" "$URL/v1/jobs" | jq -r .id)
code=$(curl -s -o "$T/r" -w '%{http_code}' "$URL/v1/jobs/$job3/evaluation")
check "evaluation of a job that is not done: 409 job_not_done" \
    jq -e --arg code "$code" '$code == "409" and .error.code == "job_not_done"' "$T/r"
curl -s -o /dev/null -X DELETE "$URL/v1/jobs/$job3"
st=""
for _ in $(seq 300); do
    st=$(curl -s "$URL/v1/jobs/$job2" | jq -r .status)
    [ "$st" = done ] || [ "$st" = failed ] && break
    sleep 0.1
done
ok $([ "$st" = done ] && echo 0 || echo 1) "a job with an unlabelled shape finishes ($st)"
code=$(curl -s -o "$T/r" -w '%{http_code}' "$URL/v1/jobs/$job2/evaluation")
check "evaluation with an unlabelled shape: 409 unlabelled naming it" \
    jq -e --arg code "$code" --arg id "$id_u" '$code == "409" and .error.code == "unlabelled" and (.error.message | contains($id)) and .error.where == "shapes[0]"' "$T/r"
code=$(curl -s -o "$T/r" -w '%{http_code}' "$URL/v1/jobs/$job2/mds?dims=1")
check "MDS of that job into 1-D: 200, two points at distance d" \
    jq -e --arg code "$code" --slurpfile j <(curl -s "$URL/v1/jobs/$job2") '$code == "200" and
        (((.points[0].coords[0] - .points[1].coords[0]) | fabs) - $j[0].matrix[0][1] | fabs) < 1e-12' "$T/r"

# ---- the same run offline
bash "$CLASSIFY" --offline --specl2 "$SPECL2" -n 8 --n0 4 --out "$T/off" "$T/data" >"$T/off.stdout" 2>"$T/off.stderr"
ok $? "classify.sh --offline exits 0"
check "offline run: same accuracy line and the same five files" \
    bash -c "grep -qx 'accuracy: 1' '$T/off.stdout' && for f in matrix.csv mds.csv mds.svg confusion.csv evaluation.json; do test -s '$T/off/'\$f || exit 1; done"

# ---- bad input
bash "$CLASSIFY" --server "$URL" "$T/nonexistent" >/dev/null 2>"$T/err"
ok $([ $? = 2 ] && grep -q "neither a folder nor a CSV" "$T/err" && echo 0 || echo 1) "a missing DATA_DIR exits 2 with a message"
printf 'file,label\nnot-there.off,x\n' >"$T/bad.csv"
bash "$CLASSIFY" --server "$URL" "$T/bad.csv" >/dev/null 2>"$T/err"
ok $([ $? = 2 ] && grep -q "bad.csv:2: no such file" "$T/err" && echo 0 || echo 1) "a CSV naming a missing file exits 2 naming the line"
bash "$CLASSIFY" --server "http://127.0.0.1:1" --out "$T/x" "$T/data" >/dev/null 2>"$T/err"
ok $([ $? = 1 ] && grep -q "cannot reach" "$T/err" && echo 0 || echo 1) "an unreachable server exits 1: $(head -1 "$T/err")"
bash "$CLASSIFY" --server "$URL" -n zero "$T/data" >/dev/null 2>"$T/err"
ok $([ $? = 2 ] && echo 0 || echo 1) "-n zero exits 2"
for opt in -n --n0 --dims; do
    bash "$CLASSIFY" --server "http://127.0.0.1:1" $opt 0 --out "$T/x" "$T/data" >/dev/null 2>"$T/err"
    ok $([ $? = 2 ] && grep -qx "classify.sh: $opt must be a positive integer, not '0'" "$T/err" && echo 0 || echo 1) \
        "$opt 0 exits 2 before any request: $(head -1 "$T/err")"
done
# a request the server refuses (4xx) is bad input: exit 2, its code and message
bash "$CLASSIFY" --server "$URL" -n 500 --out "$T/x" "$T/data" >/dev/null 2>"$T/err"
ok $([ $? = 2 ] && grep -q "starting the matrix job: HTTP 400 bad_parameter: n = 500 is out of range" "$T/err" &&
     echo 0 || echo 1) "n above k_max: the server's 400 exits 2 naming its code: $(tail -1 "$T/err")"
mkdir -p "$T/baddata/x" && cp "$ICO" "$T/baddata/x/" && echo "not a mesh" >"$T/baddata/x/junk.off"
bash "$CLASSIFY" --server "$URL" --out "$T/x" "$T/baddata" >/dev/null 2>"$T/err"
ok $([ $? = 2 ] && grep -q "upload of .*junk.off: HTTP 400 bad_format: " "$T/err" && echo 0 || echo 1) \
    "a file that is not a mesh: the upload's 400 exits 2: $(tail -1 "$T/err")"
# a CSV list works like the folder (labels from the list)
{ echo "file,label"; for f in $FILES; do echo "$f,$(basename "$(dirname "$f")")"; done; } >"$T/list.csv"
bash "$CLASSIFY" --server "$URL" -n 8 --n0 4 --poll 0.2 --out "$T/out_csv" "$T/list.csv" >"$T/csv.stdout" 2>/dev/null
ok $? "classify.sh with a CSV list exits 0 (the shapes are reused: same mesh, same id)"
check "CSV list: same matrix as the folder run" cmp "$T/out/matrix.csv" "$T/out_csv/matrix.csv"
# a shape stored under another label (an older upload): the run relabels it,
# so the daemon's evaluation and the files agree
E1=$(jq -r '.ids[0]' "$T/out/job.json")
curl -s -o /dev/null -X PATCH -d '{"label":"wrong"}' "$URL/v1/shapes/$E1"
bash "$CLASSIFY" --server "$URL" -n 8 --n0 4 --poll 0.2 --out "$T/out_re" "$T/data" >"$T/re.stdout" 2>"$T/re.stderr"
ok $? "classify.sh over a shape stored with another label exits 0"
check "it says it relabelled the shape" grep -q "with label 'wrong'; relabelled" "$T/re.stderr"
check "the stored label is the folder's again" \
    bash -c "curl -s '$URL/v1/shapes/$E1' | jq -e '.label != \"wrong\"'"
check "the evaluation is the first run's (accuracy 1)" grep -qx 'accuracy: 1' "$T/re.stdout"

# in a batch log (stderr not a terminal), a progress line per 10% step and at least
# one every CLASSIFY_PROGRESS_S seconds: under a clock that moves 100 s per reading,
# every poll that finds the job running prints one (a new n: the pairs are computed)
mkdir -p "$T/clock"
cat >"$T/clock/date" <<'EOS'
#!/bin/sh
if [ "$1" = +%s ]; then
    n=$(cat "$CLOCK_FILE" 2>/dev/null || echo 0); n=$((n + 1)); echo "$n" >"$CLOCK_FILE"
    echo $((1700000000 + 100 * n))
else
    exec /bin/date "$@"
fi
EOS
chmod +x "$T/clock/date"
# a job long enough for many polls: the 9 shapes from a sphere of 642 vertices
# (the 320-face one split once)
python3 - "$ICO" "$T/big" <<'EOP' || bail "cannot make the 642-vertex shapes"
import math, os, sys
w = open(sys.argv[1]).read().split()
nv, nf = int(w[1]), int(w[2])
V = [[float(x) for x in w[4 + 3 * i:7 + 3 * i]] for i in range(nv)]
o = 4 + 3 * nv
F = [[int(x) for x in w[o + 4 * i + 1:o + 4 * i + 4]] for i in range(nf)]
for _ in range(1):
    mid, G = {}, []
    def m(a, b):
        k = (min(a, b), max(a, b))
        if k not in mid:
            p = [(V[a][j] + V[b][j]) / 2 for j in range(3)]
            r = math.sqrt(sum(x * x for x in p))
            V.append([x / r for x in p])
            mid[k] = len(V) - 1
        return mid[k]
    for a, b, c in F:
        ab, bc, ca = m(a, b), m(b, c), m(c, a)
        G += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
    F = G
for label, name, ax, ay, az, t in [("egg", "e1", 1, 1.4, 2.0, 0), ("egg", "e2", 1, 1.42, 2.0, 0.7),
                                   ("egg", "e3", 1.02, 1.4, 2.03, 2.1), ("cigar", "c1", 1, 1.3, 4.0, 0),
                                   ("cigar", "c2", 1, 1.32, 4.1, 1.3), ("cigar", "c3", 1.01, 1.3, 3.95, -0.4),
                                   ("lens", "l1", 1, 2.5, 3.5, 0), ("lens", "l2", 1, 2.55, 3.5, 0.9),
                                   ("lens", "l3", 1.02, 2.5, 3.55, 2.6)]:
    d = os.path.join(sys.argv[2], label)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name + ".off"), "w") as f:
        f.write("OFF\n%d %d 0\n" % (len(V), len(F)))
        for x, y, z in V:
            x, y, z = x * ax, y * ay, z * az
            f.write("%.12g %.12g %.12g\n" % (math.cos(t) * x - math.sin(t) * y, math.sin(t) * x + math.cos(t) * y, z))
        for a, b, c in F:
            f.write("3 %d %d %d\n" % (a, b, c))
EOP
jobs_get() { curl -s "$URL/metrics" | awk '/^specl2d_requests_total\{route="\/v1\/jobs\/\*",method="GET",status="200"\}/ { s += $2 } END { print s + 0 }'; }
before=$(jobs_get)
CLOCK_FILE=$T/clock/n PATH="$T/clock:$PATH" bash "$CLASSIFY" --server "$URL" -n 12 --n0 3 --poll 0 \
    --out "$T/out_clock" "$T/big" >/dev/null 2>"$T/clock.stderr"
ok $? "classify.sh under the fast clock exits 0"
polls=$(( $(jobs_get) - before ))
lines=$(grep -c ' running: ' "$T/clock.stderr")
ok $([ "$lines" -eq $((polls - 1)) ] && echo 0 || echo 1) \
    "a progress line for every poll of the running job ($lines lines, $polls polls, the last one done)"
# more lines than 10% steps, so the minute rule (not the step rule) printed them
steps=$(grep ' running: ' "$T/clock.stderr" | sed 's/.*pairs (\([0-9]*\)%).*/\1/' | awk '{ print int($1 / 10) }' | sort -u | wc -l)
ok $([ "$lines" -gt "$steps" ] && echo 0 || echo 1) "... more of them ($lines) than the 10% steps they fall in ($steps)"

echo "1..$n"
[ "$failed" -eq 0 ]
