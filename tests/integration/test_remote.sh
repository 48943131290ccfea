#!/usr/bin/env bash
# tests/integration/test_remote.sh: `specl2 remote` (clients/cmd_remote.c)
# against a live specl2d, every subcommand. Truth comes from elsewhere:
# the daemon's own answers read with curl + jq, the offline CLI on the
# daemon's spectrum files (the same digits: the same eigen-systems) and on
# the mesh files themselves (1e-9: there the CLI solves for k = n pairs,
# the daemon for k_max), the server's error messages for the same requests
# made with curl, and a stub server for the 5xx and non-specl2d answers.
. "$(dirname "$0")/lib.sh"
[ -n "${SPECL2:-}" ] || bail "SPECL2 (the CLI) is not set; build clients/"
write_conf
start_daemon
S=$URL
R() { "$SPECL2" remote "$@"; } # R SUBCOMMAND ARGS...: stdout, stderr to $T/err, rc in $RC
run() {
    "$SPECL2" remote "$@" >"$T/out" 2>"$T/err"
    RC=$?
}
FBOB=$(data classic/bob_small.off)
FKNIGHT=$(data classic/decimated-knight.off)
FHEMI=$(data classic/hemisphere.off)
FSPH=$(data classic/sphere_small.off)

# ---------------------------------------------------------------- upload
run upload "$FBOB" "$FKNIGHT" --label toy --wait --server "$S"
is "$RC" 0 "upload two files --label toy --wait: exit 0"
is "$(wc -l <"$T/out")" 2 "one line per file"
BOB=$(awk 'NR == 1 { print $1 }' "$T/out")
KNIGHT=$(awk 'NR == 2 { print $1 }' "$T/out")
is "$(sed -E 's/^[0-9a-f]{64} /ID /' "$T/out" | tr '\n' '|')" "ID ready $FBOB|ID ready $FKNIGHT|" \
    "lines are 'ID ready FILE'"
req GET "/v1/shapes/$BOB"
check "the daemon holds bob: ready, label toy, name bob_small" \
    jq -e '.status == "ready" and .label == "toy" and .name == "bob_small"' "$T/body"
req GET "/v1/shapes/$KNIGHT"
check "the daemon holds the knight: ready, label toy, name decimated-knight" \
    jq -e '.status == "ready" and .label == "toy" and .name == "decimated-knight"' "$T/body"

# --labels CSV (by base name), --json; SPECL2_SERVER instead of --server
printf 'file,label\nhemisphere.off,cap\nsub/sphere_small.off,sphere\n' >"$T/labels.csv"
SPECL2_SERVER=$S "$SPECL2" remote upload "$FHEMI" "$FSPH" --labels "$T/labels.csv" --wait --json \
    >"$T/up.json" 2>"$T/err"
is "$?" 0 "upload --labels CSV --wait --json, server from SPECL2_SERVER: exit 0"
check "--json: two ready records with labels cap and sphere and the files" \
    jq -e --arg a "$FHEMI" --arg b "$FSPH" 'length == 2 and
        (.[0] | .status == "ready" and .label == "cap" and .file == $a and (.eigenvalues | length) > 0) and
        (.[1] | .status == "ready" and .label == "sphere" and .file == $b)' "$T/up.json"
HEMI=$(jq -r '.[0].id' "$T/up.json")
SPH=$(jq -r '.[1].id' "$T/up.json")
req GET "/v1/shapes/$HEMI"
is "$(jbody .label)" cap "the daemon stored label cap"

# --name; the same surface again: same id, the stored label stays, a warning
cp "$FBOB" "$T/bob_copy.off"
run upload "$T/bob_copy.off" --name other --label elsewhere --server "$S"
is "$RC" 0 "re-upload of the same surface: exit 0"
is "$(cut -d' ' -f1,2 "$T/out")" "$BOB ready" "same id, already ready"
check "warning names the stored label" grep -q "stored already as shape $BOB with label 'toy' (not 'elsewhere')" "$T/err"
check "the server's warning on the kept name is shown too" grep -q "^specl2: remote: warning: $T/bob_copy.off: kept the stored name" "$T/err"
check "and the label warning once" test "$(grep -c label "$T/err")" = 1
run upload "$FBOB" "$FKNIGHT" --name x --server "$S"
is "$RC" 2 "--name with two files: exit 2"
printf 'file,label\nbob_small.off,toy\n' >"$T/part.csv"
run upload "$FBOB" "$FKNIGHT" --labels "$T/part.csv" --server "$S"
is "$RC" 2 "--labels CSV without a row for a file: exit 2"
check "names the file without a label" grep -q "part.csv has no row \`file,label\` for .*decimated-knight.off" "$T/err"

# two files of one surface in one upload: one shape, listed once with a
# warning naming both, so the list feeds `remote job --shapes @FILE`; a
# FreeSurfer surface keeps its whole file name (lh.pial has no extension)
mkdir -p "$T/same"
cp "$SL2_TEST_DATA/valid/cube_quads.off" "$SL2_TEST_DATA/valid/cube_quads.obj" "$T/same/"
cp "$SL2_TEST_DATA/valid/lh.icosphere_80" "$T/same/lh.pial"
run upload "$T/same/cube_quads.off" "$T/same/cube_quads.obj" "$T/same/lh.pial" --wait --server "$S"
is "$RC" 0 "upload of two files of one surface: exit 0"
is "$(cut -d' ' -f3 "$T/out" | tr '\n' '|')" "$T/same/cube_quads.off|$T/same/lh.pial|" "... the surface listed once"
check "... with a warning naming both files" grep -q "^specl2: remote: warning: $T/same/cube_quads.obj is the same surface as $T/same/cube_quads.off (shape [0-9a-f]*); listed once" "$T/err"
cp "$T/out" "$T/same.txt"
run job --shapes @"$T/same.txt" -n 3 --server "$S" -o "$T/same.csv"
is "$RC" 0 "... and the list makes a job: exit 0 ($(cat "$T/err" | tail -1))"
is "$(head -1 "$T/same.csv")" "name,label,cube_quads,lh.pial" "... whose matrix names lh.pial by its whole file name"

# --labels-from dir: DATA/<label>/<files> in one command, as clients/classify.sh
mkdir -p "$T/d/blob" "$T/d/round"
jitter "$FBOB" "$T/d/blob/b1.off" 1
jitter "$FSPH" "$T/d/round/r1.off" 2
run upload "$T"/d/*/* --labels-from dir --wait --server "$S"
is "$RC" 0 "upload DATA/*/* --labels-from dir --wait: exit 0"
cp "$T/out" "$T/shapes.txt"
B1=$(awk 'NR == 1 { print $1 }' "$T/shapes.txt")
R1=$(awk 'NR == 2 { print $1 }' "$T/shapes.txt")
req GET "/v1/shapes/$B1"
check "labels from the folders: b1 is blob" jq -e '.label == "blob" and .name == "b1"' "$T/body"
req GET "/v1/shapes/$R1"
check "labels from the folders: r1 is round" jq -e '.label == "round" and .name == "r1"' "$T/body"
run upload "$FBOB" --labels-from folder --server "$S"
is "$RC" 2 "--labels-from neither dir nor prefix: exit 2"
run upload "$FBOB" --label x --labels-from dir --server "$S"
is "$RC" 2 "--label with --labels-from: exit 2"

# a file the server refuses: the server's message (as curl gets it), exit 2
BAD=$(testdata invalid/binary_garbage/input)
upload "$BAD"
WANT=$(jbody .error.message)
run upload "$BAD" --server "$S"
is "$RC" 2 "upload of a non-mesh: exit 2"
RID=$(sed -n 's/.*(HTTP 400 bad_format, request \([0-9a-f]*\))$/\1/p' "$T/err")
is "$(cat "$T/err")" "specl2: remote: $BAD: $WANT (HTTP 400 bad_format, request $RID)" \
    "stderr: one line 'specl2: remote: FILE: <the server's message> (HTTP 400 CODE, request ID)'"
check "the request id is the server's (hex)" test "${#RID}" -ge 8
# a refused file does not stop the others
run upload "$BAD" "$FSPH" --server "$S"
is "$RC" 2 "a refused file among good ones: exit 2"
is "$(cut -d' ' -f1 "$T/out")" "$SPH" "the good file was still uploaded"
run upload /nonexistent/x.off --server "$S"
is "$RC" 2 "missing file: exit 2"

# ---------------------------------------------------------------- distance
run distance "$BOB" "$KNIGHT" -n 8 --server "$S"
is "$RC" 0 "distance -n 8: exit 0"
DREM=$(sed -n 's/^d_8(.*) = //p' "$T/out")
req POST /v1/distance -d "{\"a\":\"$BOB\",\"b\":\"$KNIGHT\",\"n\":8}"
check "the distance printed is the daemon's (curl + jq)" \
    jq -e --argjson d "$DREM" '.distance == $d' "$T/body"
spectrum() { curl -s -m 60 -o "$2" "$URL/v1/shapes/$1/spectrum"; } # spectrum ID FILE
spectrum "$BOB" "$T/bob.sl2"
spectrum "$KNIGHT" "$T/knight.sl2"
"$SPECL2" distance "$T/bob.sl2" "$T/knight.sl2" -n 8 >"$T/off.txt" 2>/dev/null
ok $? "offline specl2 distance on the daemon's spectra"
is "$DREM" "$(sed -n 's/^d_8(.*) = //p' "$T/off.txt")" "the same 17 digits as offline specl2 distance on the same spectra"
is "$(sed -n 's/^signs of [^:]*: //p' "$T/out")" "$(sed -n 's/^signs of [^:]*: //p' "$T/off.txt")" "the same signs"
is "$(sed -n 's/^ab = //p' "$T/out")" "$(sed -n 's/^ab = //p' "$T/off.txt")" "the same ab and ba"
"$SPECL2" distance "$FBOB" "$FKNIGHT" -n 8 --json >"$T/off.json" 2>/dev/null
check "offline specl2 distance on the mesh files agrees to 1e-9 (k = n there, k_max here)" \
    jq -e --argjson d "$DREM" '((.distance - $d) / $d | fabs) < 1e-9' "$T/off.json"
run distance "$BOB" "$KNIGHT" -n 6 --exhaustive --json --server "$S"
is "$RC" 0 "distance --exhaustive --json: exit 0"
"$SPECL2" distance "$T/bob.sl2" "$T/knight.sl2" -n 6 --exhaustive --json >"$T/off6.json" 2>/dev/null
check "--json: the daemon's record, equal to offline --exhaustive on the spectra" \
    jq -e --slurpfile o "$T/off6.json" '.method == "exhaustive" and .n == 6 and .n0 == 6 and
        .a and .b and (.cached | type) == "boolean" and .distance == $o[0].distance and .signs == $o[0].signs' "$T/out"
run distance "$BOB" "$KNIGHT" -n 8 --n0 2 --server "$S"
check "--n0 2 goes to the server" grep -q 'band-wise (FBS), n0 = 2' "$T/out"
# --cutoff: far below the value (n = 5, not cached): a lower bound, said so
run distance "$BOB" "$KNIGHT" -n 5 --cutoff 0.000001 --server "$S"
is "$RC" 0 "--cutoff: exit 0"
check "--cutoff below the value: prints > cutoff and a certified lower bound" grep -q '^d_5(.*) > 1e-06: certified lower bound' "$T/out"
run distance "$BOB" "$KNIGHT" -n 5 --cutoff 0.000001 --json --server "$S"
check "--cutoff --json: the server's above_cutoff record" jq -e '.above_cutoff == true and .signs == null and .distance > .cutoff' "$T/out"
# a cached value (n = 6 above) under a cutoff below it: exact, and said to be above it
run distance "$BOB" "$KNIGHT" -n 6 --exhaustive --cutoff 0.000001 --server "$S"
check "--cutoff below a cached value: the exact value, then 'above --cutoff'" \
    bash -c "grep -q '^d_6(.*) = ' '$T/out' && grep -q '^above --cutoff 1e-06 (the server.s cached exact value)' '$T/out' && grep -q '^signs of ' '$T/out'"
run distance "$BOB" "$KNIGHT" -n 5 --cutoff nan --server "$S"
is "$RC" 2 "--cutoff nan: exit 2"

# errors: exactly the server's message, exit 2
req POST /v1/distance -d "{\"a\":\"$BOB\",\"b\":\"$KNIGHT\",\"n\":30}"
WANT=$(jbody .error.message)
run distance "$BOB" "$KNIGHT" -n 30 --server "$S"
is "$RC" 2 "n > k_max: exit 2"
check "n > k_max: the server's message, HTTP 400" grep -qF "specl2: remote: $WANT (HTTP 400 bad_parameter, request " "$T/err"
NOID=ffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffffff
run distance "$BOB" "$NOID" --server "$S"
is "$RC" 2 "unknown shape: exit 2"
check "unknown shape: the server's 404 message" grep -qF "specl2: remote: no shape with id $NOID (HTTP 404 not_found, request " "$T/err"
run distance "$BOB" "$FKNIGHT" --server "$S"
is "$RC" 2 "a file instead of an id: exit 2"
check "a file instead of an id: says to upload it" grep -q "is a file, but the server knows shapes by id" "$T/err"
run distance "$BOB" --server "$S"
is "$RC" 2 "one id only: exit 2"
run distance "$BOB" "$KNIGHT" --n0 2 --exhaustive --server "$S"
is "$RC" 2 "--n0 with --exhaustive: exit 2"
run distance "$BOB" "$KNIGHT" --bogus --server "$S"
is "$RC" 2 "unknown option: exit 2"
run distance "$BOB" "$KNIGHT" --server "localhost:$PORT"
is "$RC" 2 "--server without http://: exit 2"

# ---------------------------------------------------------------- nearest
run nearest "$BOB" -k 3 -n 8 --json --server "$S"
is "$RC" 0 "nearest ID -k 3 -n 8 --json: exit 0"
cp "$T/out" "$T/near.json"
check "3 results, the query left out" jq -e --arg q "$BOB" '(.results | length) == 3 and
    ([.results[].id] | index($q)) == null and .query == $q' "$T/near.json"
# truth: each of the other shapes' distance, sorted
for id in "$KNIGHT" "$HEMI" "$SPH" "$B1" "$R1"; do
    R distance "$BOB" "$id" -n 8 --json --server "$S" 2>/dev/null | jq -r --arg id "$id" '"\(.distance) \($id)"'
done | sort -g | head -3 >"$T/truth.txt"
check "results = the 3 smallest of the individual distances (remote distance)" \
    bash -c "diff <(jq -r '.results[] | \"\(.distance) \(.id)\"' '$T/near.json') '$T/truth.txt'"
run nearest "$BOB" -k 3 -n 8 --server "$S"
is "$RC" 0 "nearest text: exit 0"
check "text: header, then rank, distance, id, name, label (tab-separated)" \
    awk -F'\t' -v id="$(awk 'NR == 1 { print $2 }' "$T/truth.txt")" \
    'NR == 1 && !/^# nearest to / { exit 1 } NR == 3 && !($1 == 1 && $3 == id && NF == 5) { exit 1 } END { exit NR != 5 }' "$T/out"
check "text header: the lower bounds per level (fold 6/32 first)" grep -q '^# nearest to .* lower bounds (fold 6/32 [0-9]' "$T/out"
run nearest "$BOB" -k 3 -n 8 --no-prune --json --server "$S"
check "--no-prune: pruned false, the same results" \
    jq -e --slurpfile a "$T/near.json" '.pruned == false and
        [.results[] | [.id, .distance]] == [$a[0].results[] | [.id, .distance]]' "$T/out"
run nearest "$BOB" -n 8 --label toy --json --server "$S"
check "--label toy: only the knight (bob's jittered copy is blob)" jq -e --arg k "$KNIGHT" '[.results[].id] == [$k]' "$T/out"
run nearest --mesh "$T/bob_copy.off" -k 3 -n 8 --json --server "$S"
is "$RC" 0 "nearest --mesh FILE: exit 0"
check "--mesh of a stored surface: the same answer as by id" \
    jq -e --slurpfile a "$T/near.json" '.stored == true and .query == $a[0].query and
        [.results[] | [.id, .distance]] == [$a[0].results[] | [.id, .distance]]' "$T/out"
run nearest --mesh "$BAD" --server "$S"
is "$RC" 2 "nearest --mesh of a non-mesh: exit 2"
check "nearest --mesh: names the file and the server's message" grep -q "^specl2: remote: $BAD: .*(HTTP 400 bad_format, request " "$T/err"
run nearest "$BOB" --mesh "$FBOB" --server "$S"
is "$RC" 2 "both an ID and --mesh: exit 2"

# ---------------------------------------------------------------- job
ALL=$BOB,$KNIGHT,$HEMI,$SPH
run job --shapes "$ALL" -n 8 -o "$T/m.csv" --mds "$T/mds.csv" --poll 0.2 --server "$S"
is "$RC" 0 "job --shapes (4) -n 8 -o --mds: exit 0"
JOB=$(sed -n 's/^specl2: remote: job \([0-9a-f]*\) started.*/\1/p' "$T/err")
is "${#JOB}" 32 "stderr: 'job ID started'"
check "stderr: the last progress line 'job ID done: 6/6 pairs (100%), ... 0 s left'" \
    grep -q "^specl2: remote: job $JOB done: 6/6 pairs (100%), .* elapsed, 0 s left$" "$T/err"
is "$(tr -cd '\r\033' <"$T/err" | wc -c)" 0 "not a terminal: plain lines (no carriage return, no escapes)"
# truth: the offline matrix of the daemon's spectra, named and labelled as on the server
mkdir -p "$T/spec"
printf 'file,label\n' >"$T/spec/labels.csv"
for id in $BOB $KNIGHT $HEMI $SPH; do
    req GET "/v1/shapes/$id"
    nm=$(jbody .name)
    echo "$nm.sl2,$(jbody .label)" >>"$T/spec/labels.csv"
    spectrum "$id" "$T/spec/$nm.sl2"
    SPECS+=("$T/spec/$nm.sl2")
done
"$SPECL2" matrix "${SPECS[@]}" -n 8 --n0 4 --labels "$T/spec/labels.csv" -o "$T/offline.csv" >"$T/offline.out" 2>/dev/null
ok $? "offline specl2 matrix of the daemon's spectra"
check "MATRIX.csv is byte-identical to offline specl2 matrix -o" cmp "$T/m.csv" "$T/offline.csv"
check "the evaluation printed is offline's" \
    bash -c "diff <(grep -v '^#' '$T/out') <(grep -v '^#' '$T/offline.out')"
req GET "/v1/jobs/$JOB/evaluation"
check "accuracy is the daemon's /evaluation" \
    jq -e --argjson a "$(sed -n 's/^accuracy: \([0-9.]*\).*/\1/p' "$T/out")" '((.accuracy - $a) | fabs) < 1e-4' "$T/body"
"$SPECL2" mds "$T/m.csv" -o "$T/mds_off.csv" >/dev/null 2>&1
check "mds.csv: header name,label,x1,x2; = offline specl2 mds of the matrix (1e-9)" \
    awk -F, 'FNR == 1 { if ($0 != "name,label,x1,x2") bad = 1; next }
             FILENAME == ARGV[1] { x[$1] = $3; y[$1] = $4; l[$1] = $2; next }
             { dx = x[$1] - $3; dy = y[$1] - $4; if (dx * dx + dy * dy > 1e-18 || l[$1] != $2) bad = 1; c++ }
             END { exit bad || c != 4 }' "$T/mds.csv" "$T/mds_off.csv"

# by label, to stdout, --json
run job --label toy -n 8 --poll 0.2 --server "$S"
is "$RC" 0 "job --label toy: exit 0"
check "no -o: the matrix CSV on stdout (the toy rows of the 4-shape matrix)" \
    bash -c "diff <(cat '$T/out') <(awk -F, 'NR == 1 { print \"name,label,bob_small,decimated-knight\" } \$2 == \"toy\" { print \$1 \",\" \$2 \",\" \$3 \",\" \$4 }' '$T/m.csv')"
run job --shapes "$BOB,$KNIGHT" -n 8 --json --poll 0.2 --server "$S"
check "--json: the job record with ids, matrix, names and labels" \
    jq -e --arg a "$BOB" '.status == "done" and .ids[0] == $a and (.matrix | length) == 2 and
        .names == ["bob_small", "decimated-knight"] and .labels == ["toy", "toy"]' "$T/out"
check "  a job of 2 shapes says 1 pair" grep -q 'started: 1 pair$' "$T/err"

# on a terminal (script(1) gives it one, 100 columns): a bar rewritten in place
script -qc "stty cols 100; '$SPECL2' remote job --shapes '$ALL' -n 7 --poll 0.1 --server '$S' -o '$T/mt.csv'" \
    /dev/null >"$T/tty.txt" 2>&1
check "terminal: '\\r ESC[K specl2: job <8 digits> STATE [#---] d/t pairs (p%), ... left'" \
    grep -aqE $'\r\033\\[Kspecl2: job [0-9a-f]{8} (queued|running) \\[[#-]{5,40}\\] [0-9]+/6 pairs \\([0-9]+%\\), .* elapsed, .* left' "$T/tty.txt"
check "terminal: every rewritten line fits in 99 columns" \
    awk '{ n = split($0, part, "\r"); for (i = 1; i <= n; i++) if (sub(/^\033\[K/, "", part[i]) && length(part[i]) > 99) exit 1 }' "$T/tty.txt"
check "terminal: the bar is cleared, then the plain 'done: 6/6' line" \
    grep -aq $'\r\033\\[Kspecl2: remote: job [0-9a-f]* done: 6/6 pairs (100%)' "$T/tty.txt"
check "terminal: the matrix was written" test -s "$T/mt.csv"

# --shapes @FILE (the output of remote upload) and @- (stdin)
run job --shapes "@$T/shapes.txt" -n 8 --poll 0.2 --server "$S"
is "$RC" 0 "job --shapes @FILE: exit 0"
check "the matrix of the uploaded files, in their order" \
    awk -F, 'NR == 1 && $0 != "name,label,b1,r1" { exit 1 } NR == 2 && !($1 == "b1" && $2 == "blob" && $3 == 0 && $4 > 0) { exit 1 }
             NR == 3 && !($1 == "r1" && $2 == "round" && $4 == 0) { exit 1 } END { exit NR != 3 }' "$T/out"
cp "$T/out" "$T/br.csv"
"$SPECL2" remote job --shapes @- -n 8 --poll 0.2 --server "$S" <"$T/shapes.txt" >"$T/out" 2>"$T/err"
is "$?" 0 "job --shapes @-: exit 0"
check "@- gives the same matrix" cmp "$T/out" "$T/br.csv"
printf '%s\nnot-an-id x\n' "$B1" >"$T/badids.txt"
run job --shapes "@$T/badids.txt" --server "$S"
is "$RC" 2 "@FILE with a line that is no id: exit 2"
check "names the file and line" grep -q "^specl2: $T/badids.txt:2: 'not-an-id' is not a shape id" "$T/err"

# upload --wait on a terminal: a mesh of 10k vertices cannot be solved before the first poll
jitter "$(data analytic/icosphere_20480faces.off)" "$T/bigj.off" 3
script -qc "stty cols 100; '$SPECL2' remote upload '$T/bigj.off' --wait --poll 0.1 --server '$S'" \
    /dev/null >"$T/tty_up.txt" 2>&1
check "upload --wait on a terminal: 'eigen-systems 0/1 ready' rewritten in place, then 'ID ready FILE'" \
    bash -c "grep -aq \$'\\r\\033\\[Kspecl2: remote: eigen-systems 0/1 ready, ' '$T/tty_up.txt' &&
             grep -aqE '^[0-9a-f]{64} ready $T/bigj.off' <(tr '\\r' '\\n' <'$T/tty_up.txt' | sed 's/^\\x1b\\[K//')"

# --status (and its -o), --cancel
run job --status "$JOB" --server "$S"
is "$RC" 0 "job --status: exit 0"
check "--status: one line, done 6/6" grep -qx "job $JOB done: 6/6 pairs (100%), .* elapsed, 0 s left" "$T/out"
run job --status "$JOB" -o "$T/m2.csv" --server "$S"
check "--status -o of a finished job writes the same matrix" cmp "$T/m.csv" "$T/m2.csv"
req DELETE "/v1/jobs/$JOB"
WANT=$(jbody .error.message)
run job --cancel "$JOB" --server "$S"
is "$RC" 2 "--cancel of a finished job: exit 2"
check "--cancel of a finished job: the server's 409 message" grep -qF "specl2: remote: $WANT (HTTP 409 job_finished, request " "$T/err"
# a job that cannot have finished: it waits for a large shape still computing
upload "$(data analytic/icosphere_20480faces.off)" "name=big"
BIG=$(jbody .id)
run job --shapes "$BOB,$BIG" -n 8 --no-wait --server "$S"
is "$RC" 0 "job --no-wait: exit 0"
J2=$(cat "$T/out")
check "--no-wait prints the job id" grep -qxE '[0-9a-f]{32}' "$T/out"
run job --cancel "$J2" --server "$S"
is "$RC" 0 "--cancel of a queued job: exit 0"
check "--cancel: 'job ID canceled'" grep -q "^job $J2 canceled" "$T/out"
req GET "/v1/jobs/$J2"
is "$(jbody .status)" canceled "the daemon has it canceled"
run job --status "$J2" --server "$S"
check "--status of a canceled job" grep -q "^job $J2 canceled:" "$T/out"
run job --status 0123456789abcdef0123456789abcdef --server "$S"
is "$RC" 2 "--status of an unknown job: exit 2"
check "unknown job: the server's 404 message" grep -qF "specl2: remote: no job with id 0123456789abcdef0123456789abcdef (HTTP 404 not_found, request " "$T/err"
run job --shapes "$BOB,$NOID" --server "$S"
is "$RC" 2 "job with an unknown shape: exit 2"
check "the server's message names the shape" grep -qF "no shape with id $NOID (HTTP 404 not_found" "$T/err"
run job --label nothing --server "$S"
is "$RC" 2 "job of an empty label: exit 2"
run job --status nothex --server "$S"
is "$RC" 2 "--status of a malformed id: exit 2"
run job --shapes "$BOB,$KNIGHT" --label toy --server "$S"
is "$RC" 2 "--shapes and --label together: exit 2"

# ---------------------------------------------------------------- --largest-component
python3 - "$FBOB" "$T/bob_stray.off" <<'PY'
import sys
L = [l for l in open(sys.argv[1]).read().split('\n') if l.strip() and not l.startswith('#')]
nv, nf = (int(t) for t in L[1].split()[:2])
out = ['OFF', '%d %d 0' % (nv + 3, nf + 1)] + L[2:2 + nv] + ['9 9 9', '10 9 9', '9 10 9'] + \
      L[2 + nv:2 + nv + nf] + ['3 %d %d %d' % (nv, nv + 1, nv + 2)]
open(sys.argv[2], 'w').write('\n'.join(out) + '\n')
PY
# mesh_option FILE OPTION PARAMETER WHAT: refused without the option (the
# advice its parameter), accepted with it as bob, for uploads and nearest
mesh_option() {
    run upload "$1" --server "$S"
    is "$RC" 2 "upload of a mesh with $4: refused (exit 2)"
    check "the advice names the parameter it can send" grep -q "$3=true" "$T/err"
    run upload "$1" "$2" --server "$S"
    is "$RC" 0 "with $2: accepted"
    is "$(cut -d' ' -f1 "$T/out")" "$BOB" "... as bob itself"
    run nearest --mesh "$1" "$2" -k 1 -n 6 --server "$S"
    is "$RC" 0 "remote nearest --mesh with $2"
    run nearest "$BOB" "$2" --server "$S"
    is "$RC" 2 "$2 with a stored shape: usage error"
}
mesh_option "$T/bob_stray.off" --largest-component largest_component "a stray part"
# bob with a repeat of its first face in front: --drop-degenerate
python3 - "$FBOB" "$T/bob_rep.off" <<'PY'
import sys
L = [l for l in open(sys.argv[1]).read().split('\n') if l.strip() and not l.startswith('#')]
nv, nf = (int(t) for t in L[1].split()[:2])
out = ['OFF', '%d %d 0' % (nv, nf + 1)] + L[2:2 + nv] + [L[2 + nv]] + L[2 + nv:2 + nv + nf]
open(sys.argv[2], 'w').write('\n'.join(out) + '\n')
PY
mesh_option "$T/bob_rep.off" --drop-degenerate drop_degenerate "a repeated face"

# ---------------------------------------------------------------- auth
TOK=$("$SPECL2D" token create --db "$T/db" --scope write)
upload "$FSPH" "" # curl, no token
WANT=$(jbody .error.message)
is "$STATUS" 401 "with a token stored, an upload without one is 401"
run upload "$FSPH" --server "$S"
is "$RC" 2 "remote upload without a token: exit 2"
check "the server's 401 message" grep -qF "specl2: remote: $FSPH: $WANT (HTTP 401 unauthorized, request " "$T/err"
run upload "$FSPH" --token "$TOK" --server "$S"
is "$RC" 0 "--token T: accepted"
SPECL2_TOKEN=$TOK "$SPECL2" remote job --shapes "$BOB,$KNIGHT" -n 8 --server "$S" >/dev/null 2>"$T/err"
is "$?" 0 "SPECL2_TOKEN: accepted for a job"
run job --shapes "$BOB,$KNIGHT" -n 8 --token "${TOK%?}x" --server "$S"
is "$RC" 2 "a wrong token: exit 2"

# ---------------------------------------------------------------- no server, 5xx
kill9_daemon
run distance "$BOB" "$KNIGHT" --server "$S"
is "$RC" 1 "server gone: exit 1"
check "says it cannot reach the server and how to start it" \
    grep -q "^specl2: remote: cannot reach the specl2d server at $S: .*; start it with build/server/specl2d or pass --server$" "$T/err"
# a stub server: 503 with the envelope, or a non-specl2d 502 page under /html
python3 - "$T/stub_port" >"$T/stub.log" 2>&1 <<'PY' &
import http.server, json, sys
class H(http.server.BaseHTTPRequestHandler):
    def answer(self):
        n = int(self.headers.get('Content-Length') or 0)
        if n:
            self.rfile.read(n)
        if self.path.startswith('/html'):
            body, ctype, code = b'<html>bad gateway</html>', 'text/html', 502
        else:
            body = json.dumps({'error': {'code': 'overloaded', 'message': 'the queue is full; retry later',
                                         'where': '', 'request_id': 'stub0001'}}).encode()
            ctype, code = 'application/json', 503
        self.send_response(code)
        self.send_header('Content-Type', ctype)
        self.send_header('Content-Length', str(len(body)))
        self.end_headers()
        self.wfile.write(body)
    do_GET = do_POST = do_DELETE = answer
    def log_message(self, *a):
        pass
s = http.server.HTTPServer(('127.0.0.1', 0), H)
open(sys.argv[1], 'w').write(str(s.server_address[1]))
s.serve_forever()
PY
STUB=$!
for _ in $(seq 100); do [ -s "$T/stub_port" ] && break; sleep 0.05; done
SS=http://127.0.0.1:$(cat "$T/stub_port")
run distance "$BOB" "$KNIGHT" --server "$SS"
is "$RC" 1 "a 503 answer: exit 1"
is "$(cat "$T/err")" "specl2: remote: the queue is full; retry later (HTTP 503 overloaded, request stub0001)" "the 503 envelope, one line"
run job --status 0123456789abcdef0123456789abcdef --server "$SS/html"
is "$RC" 1 "a 502 without the envelope: exit 1"
check "says the answer has no specl2d envelope" grep -q "answered HTTP 502 without the specl2d error envelope" "$T/err"
kill "$STUB" 2>/dev/null
wait "$STUB" 2>/dev/null

# ---------------------------------------------------------------- help
"$SPECL2" help >"$T/help"
check "specl2 help lists the remote commands" \
    bash -c "grep -q 'remote upload FILE' '$T/help' && grep -q 'remote distance A B' '$T/help' && grep -q 'remote nearest (ID | --mesh FILE' '$T/help' && grep -q 'remote job (--shapes' '$T/help'"
"$SPECL2" remote >/dev/null 2>&1
is "$?" 2 "specl2 remote without a subcommand: exit 2"
run frobnicate
is "$RC" 2 "unknown remote subcommand: exit 2"

done_testing
