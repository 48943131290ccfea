#!/usr/bin/env bash
# Durability: a clean restart keeps shapes, eigen-systems and the distance
# cache; kill -9 in the middle of an ingest loses no upload that was
# answered 2xx, queued eigen work resumes, PRAGMA integrity_check stays ok;
# a write that fails (the database locked, the disk full) pauses the
# background work instead of looping on it, and it resumes without a restart.
. "$(dirname "$0")/lib.sh"
# hold_db DB SECONDS: another process holds DB's write lock (BEGIN
# EXCLUSIVE) for SECONDS, in the background (its pid in HOLDER); returns
# once the lock is held
hold_db() {
    rm -f "$T/held"
    python3 - "$1" "$T/held" "$2" <<'PY' &
import sqlite3, sys, time
c = sqlite3.connect(sys.argv[1], isolation_level=None)
c.execute('BEGIN EXCLUSIVE')
open(sys.argv[2], 'w').write('held\n')
time.sleep(float(sys.argv[3]))
PY
    HOLDER=$!
    for _ in $(seq 1 100); do [ -s "$T/held" ] && break; sleep 0.05; done
}
write_conf
start_daemon

upload "$(data analytic/icosphere_320faces.off)" "name=ico"
A=$(jbody .id)
upload "$(data classic/bob_small.off)" "name=bob"
B=$(jbody .id)
check "a ready" wait_status "$A" ready 60
check "b ready" wait_status "$B" ready 60
req POST /v1/distance -d "{\"a\":\"$A\",\"b\":\"$B\",\"n\":6}"
D=$(jbody .distance)
# a search that a stop cuts short (exhaustive d_16: seconds) is answered 503 shutting_down,
# not 504 as if its deadline had passed
curl -s -o "$T/cut.json" -w '%{http_code}' -X POST -d "{\"a\":\"$A\",\"b\":\"$B\",\"n\":16,\"method\":\"exhaustive\"}" \
    "$URL/v1/distance" >"$T/cut.code" &
CUT=$!
sleep 1
check "clean stop" stop_daemon
wait "$CUT"
is "$(cat "$T/cut.code")" 503 "a search cut by the stop: 503"
is "$(jq -r .error.code "$T/cut.json")" shutting_down "... shutting_down"
start_daemon
req GET "/v1/shapes/$A"
is "$(jbody .status)" ready "after restart: shape still ready"
is "$(jbody .name)" ico "after restart: name kept"
req POST /v1/distance -d "{\"a\":\"$A\",\"b\":\"$B\",\"n\":6}"
is "$(jbody .cached)" true "after restart: distance served from the cache"
is "$(jbody .distance)" "$D" "after restart: same distance"

# one daemon per database: a second one refuses before it touches anything
"$SPECL2D" --db "$T/db" --listen 127.0.0.1:0 --config "$T/conf" >"$T/second.out" 2>"$T/second.err"
is "$?" 1 "a second specl2d on the same database exits 1"
check "it names the running one's pid" grep -q "the database $T/db is in use by another specl2d (pid $PID)" "$T/second.err"
req GET /v1/health
is "$STATUS" 200 "the first one goes on serving"
# the lock goes by the database's real path: a symlink to it is the same database
ln -s "$T/db" "$T/alias.db"
"$SPECL2D" --db "$T/alias.db" --listen 127.0.0.1:0 --config "$T/conf" >/dev/null 2>"$T/second.err"
is "$?" 1 "a second specl2d through a symlink to the database exits 1"
check "... naming the running one's pid" grep -q "is in use by another specl2d (pid $PID)" "$T/second.err"
# SIGHUP (a log rotation's, a closed terminal's) neither stops nor kills it
kill -HUP "$PID"
sleep 0.5
req GET /v1/health
is "$STATUS" 200 "SIGHUP: still serving"
check "... and the log says it was ignored" grep -q "SIGHUP ignored: specl2d does not reload its configuration; restart it to apply changes" "$T/stderr"
# --help first, whatever else is wrong on the line
"$SPECL2D" --help --config "$T/no/such.conf" >"$T/out" 2>"$T/err"
is "$?" 0 "--help with a missing --config: exit 0"
check "... printing the usage" grep -q "usage" "$T/out"
(cd "$T" && "$SPECL2D" --db --version >"$T/out" 2>"$T/err")
is "$?:$(cat "$T/out")" "0:$(
    "$SPECL2D" --version
)" "--version as the value of --db: the version, exit 0"
ok $([ ! -e "$T/--version" ] && [ ! -e "$T/--version.lock" ] && echo 0 || echo 1) "... and no database named --version"
# max_bodies_mb not above max_body_bytes: a body that large would get 503 "retry later" forever
printf 'max_bodies_mb = 1\n' >"$T/mb.conf"
"$SPECL2D" --config "$T/mb.conf" --db "$T/mb.db" --listen 127.0.0.1:0 >/dev/null 2>"$T/err"
is "$?" 2 "max_bodies_mb = 1 with max_body_bytes at its default: exit 2"
is "$(cat "$T/err")" "specl2d: max_bodies_mb = 1 must be more than max_body_bytes = 268435456 (256.0 MiB): a body that large could never be received; raise max_bodies_mb to at least 257 or lower max_body_bytes" "... saying what to change"
ok $([ ! -e "$T/mb.db" ] && echo 0 || echo 1) "... before the database is made"
# a directory as --db: exit 2, naming what it wants
mkdir -p "$T/dbdir"
"$SPECL2D" --db "$T/dbdir" --listen 127.0.0.1:0 >/dev/null 2>"$T/err"
is "$?" 2 "--db DIRECTORY: exit 2"
is "$(cat "$T/err")" "specl2d: $T/dbdir is a directory; --db (or db =) names the database file, e.g. $T/dbdir/specl2.db" "... saying what to give"
ok $([ ! -e "$T/dbdir.lock" ] && echo 0 || echo 1) "... and no lock file beside it"
# a database of a newer schema: exit 2 (systemd does not retry it)
sqlite3 "$T/future.db" 'PRAGMA user_version = 999'
"$SPECL2D" --db "$T/future.db" --listen 127.0.0.1:0 >/dev/null 2>"$T/err"
is "$?" 2 "a database of a newer schema: exit 2"
check "... saying so" grep -q "database schema version 999 is newer than this specl2d" "$T/err"
# a directory as --config is an error, not a file of defaults
"$SPECL2D" --config "$T" --db "$T/cfgdir.db" --listen 127.0.0.1:0 >/dev/null 2>"$T/err"
is "$?" 2 "--config DIRECTORY: exit 2"
check "... saying it cannot be read" grep -q "cannot read config file $T: Is a directory" "$T/err"
# startup refuses what it cannot run on
sqlite3 "$T/other.db" 'CREATE TABLE foo (x)'
"$SPECL2D" --db "$T/other.db" --listen 127.0.0.1:0 >/dev/null 2>"$T/err"
is "$?" 1 "someone else's SQLite database: exit 1"
check "... and it is left alone" test "$(sqlite3 "$T/other.db" "SELECT count(*) FROM sqlite_master")" = 1
# a file that is not SQLite, and a database another process holds locked
printf 'not a database, but text that someone gave as --db by mistake\n' >"$T/text.db"
"$SPECL2D" --db "$T/text.db" --listen 127.0.0.1:0 >/dev/null 2>"$T/err"
is "$?" 1 "a file that is not SQLite: exit 1"
is "$(cat "$T/err")" "specl2d: $T/text.db is not an SQLite database (or it is damaged); give specl2d a database file of its own (--db or db =; a new file is created), or move this one away" \
    "... one line naming it and what to do"
"$SPECL2D" token create --db "$T/held.db" --scope read >/dev/null 2>&1
printf 'busy_timeout_ms = 200\n' >"$T/busy.conf"
hold_db "$T/held.db" 3
"$SPECL2D" --db "$T/held.db" --config "$T/busy.conf" --listen 127.0.0.1:0 >/dev/null 2>"$T/err"
is "$?" 1 "a database another process holds locked: exit 1"
is "$(cat "$T/err")" "specl2d: $T/held.db: the database is locked by another process (waited busy_timeout_ms); end what holds it (an sqlite3 shell in a transaction?) and start again" \
    "... one line saying so and what to do"
kill "$HOLDER" 2>/dev/null
wait "$HOLDER" 2>/dev/null
printf 'db =\n' >"$T/empty.conf"
"$SPECL2D" --config "$T/empty.conf" --listen 127.0.0.1:0 >/dev/null 2>"$T/err"
is "$?" 2 "db = (empty) in the config: exit 2"
check "... naming the file and line" grep -q "empty.conf:1: db must name the database file" "$T/err"
"$SPECL2D" --db "$T/pf.db" --listen 127.0.0.1:0 --port-file "$T/no/such/dir/port" >"$T/out" 2>"$T/err"
is "$?" 1 "an unwritable --port-file: exit 1, not a daemon nobody can find"
check "... saying so" grep -q "cannot write the port file $T/no/such/dir/port" "$T/err"
is "$(cat "$T/out")" "" "... and not 'listening on' first"
# a database this user cannot write; root may write anything, so as root
# the check runs as nobody (setpriv, util-linux)
as_user=()
if [ "$(id -u)" = 0 ]; then
    as_user=(setpriv --reuid=65534 --regid=65534 --clear-groups)
fi
mkdir -p "$T/ro" && cp "$T/db" "$T/ro/s.db" && chmod 755 "$T" && chmod 444 "$T/ro/s.db"
[ "$(id -u)" = 0 ] && chown 65534 "$T/ro"
"${as_user[@]}" "$SPECL2D" --db "$T/ro/s.db" --listen 127.0.0.1:0 >/dev/null 2>"$T/err"
is "$?" 1 "a database this user cannot write: exit 1 at startup (not a healthy-looking daemon)"
check "... saying it is read-only" grep -q "the database is read-only for this user" "$T/err"
ok $([ ! -e "$T/ro/s.db-wal" ] && [ ! -e "$T/ro/s.db-shm" ] && echo 0 || echo 1) \
    "... before it made -wal and -shm files (read-only ones would block the next start)"
# the directory read-only too: the lock file cannot be made
rm -f "$T/ro/s.db.lock" && chmod 555 "$T/ro"
"${as_user[@]}" "$SPECL2D" --db "$T/ro/s.db" --listen 127.0.0.1:0 >/dev/null 2>"$T/err"
is "$?" 1 "a read-only directory: exit 1"
check "... naming the lock file it needs" grep -q "cannot open the lock file $T/ro/s.db.lock: Permission denied" "$T/err"
"$SPECL2D" --db "$T/no/such/dir/s.db" --listen 127.0.0.1:0 >/dev/null 2>"$T/err"
is "$?" 1 "a database in a directory that does not exist: exit 1"
check "... saying so, not asking whether it is writable" grep -q "cannot open the lock file $T/no/such/dir/s.db.lock: No such file or directory (the database's directory does not exist: create it, or give another --db)" "$T/err"
chmod 755 "$T/ro" && chmod 700 "$T"

# kill -9 while an eigen-system is being computed: it is redone after restart
upload "$(data analytic/icosphere_5120faces.off)" "name=big"
BIG=$(jbody .id)
is "$STATUS" 202 "big upload accepted"
kill9_daemon
start_daemon
check "interrupted eigen-system resumes and finishes" wait_status "$BIG" ready 180

# kill -9 during an ingest, three times at different moments
for i in $(seq 1 18); do jitter "$(data classic/bob_small.off)" "$T/m$i.off" "$i"; done
lost=0
total_acked=0
for round in 1 2 3; do
    : >"$T/acked"
    (
        for i in $(seq 1 18); do
            out=$(curl -s -m 20 -o - -w ' %{http_code}' -X POST --data-binary "@$T/m$i.off" "$URL/v1/shapes?name=m$i" 2>/dev/null)
            code=${out##* }
            case "$code" in 200 | 202) echo "$out" | jq -r .id 2>/dev/null >>"$T/acked" ;; esac
        done
    ) &
    loader=$!
    sleep "0.$((round * 2))"
    kill9_daemon
    wait "$loader"
    start_daemon
    n=$(wc -l <"$T/acked")
    total_acked=$((total_acked + n))
    while read -r id; do
        [ -n "$id" ] || continue
        s=$(curl -s "$URL/v1/shapes/$id" | jq -r .status)
        case "$s" in queued | computing | ready) ;; *) lost=$((lost + 1)); diag "round $round: acknowledged $id is $s" ;; esac
    done <"$T/acked"
    diag "round $round: $n uploads acknowledged before kill -9"
done
is "$lost" 0 "no acknowledged upload lost across 3 kill -9 ($total_acked acknowledged)"
check "some uploads were acknowledged" test "$total_acked" -gt 0
# queued work finishes; every mesh can be uploaded (200 if it was stored already)
bad=0
for i in $(seq 1 18); do
    upload "$T/m$i.off" "name=m$i"
    case "$STATUS" in 200 | 202) ;; *) bad=1 ;; esac
done
ok $bad "after the kills every upload succeeds"
req GET "/v1/shapes?limit=100"
ids=$(jbody '.shapes[].id')
notready=0
for id in $ids; do wait_status "$id" ready 120 || notready=$((notready + 1)); done
is "$notready" 0 "every stored shape ends ready (queued eigen work resumed)"
is "$(jbody '.shapes | length')" 21 "21 shapes stored (3 + 18)"
check "stop" stop_daemon
is "$(sqlite3 "$T/db" 'PRAGMA integrity_check')" ok "PRAGMA integrity_check ok"
is "$(sqlite3 "$T/db" 'PRAGMA journal_mode')" wal "still WAL"

# storage trouble: a write that fails (the database locked by another
# process past busy_timeout_ms; the disk full) does not leave the shape
# 'computing' until a restart, nor make the workers solve it again in a loop
write_conf "k_max=60" "busy_timeout_ms=200"
start_daemon
upload "$(data conte69_32k/lh.midthickness.off)" "name=locked"
L=$(jbody .id)
check "a shape computing" wait_status "$L" computing 30
# hold the write lock until the daemon has failed to store (and to put back)
python3 - "$T/db" "$T/stderr" <<'PY'
import sqlite3, sys, time
c = sqlite3.connect(sys.argv[1], isolation_level=None)
c.execute('BEGIN EXCLUSIVE')
n0 = open(sys.argv[2]).read().count('database is locked')
for _ in range(600):
    if open(sys.argv[2]).read().count('database is locked') > n0:
        break
    time.sleep(0.1)
time.sleep(0.5)
c.execute('ROLLBACK')
PY
req GET /v1/health
check "GET /v1/health right after: degraded, writes_ok false, the error named" \
    jq -e '.status == "degraded" and .storage.writes_ok == false and (.storage.error | contains("database is locked")) and .storage.seconds_ago >= 0' "$T/body"
check "a shape whose eigen-system could not be stored (database locked) ends ready without a restart" wait_status "$L" ready 60
sleep 5
req GET /v1/health
check "... and the health is ok again" jq -e '.status == "ok" and .storage == {"writes_ok": true}' "$T/body"
check "... the log names the database and says what happens" grep -q "cannot write the database $T/db: database is locked; eigen-systems and jobs pause for 5 s, then retry" "$T/stderr"
# a PATCH that cannot be stored for the same reason is 503, not a 500 "bug"
hold_db "$T/db" 2
req PATCH "/v1/shapes/$L" -d '{"name":"renamed"}'
expect_error 503 unavailable "PATCH while another process holds the database locked"
check "... saying what was not done and why" jq -e '.error.message == "the shape was not updated: the database is locked by another process or too busy; retry later"' "$T/body"
check "... with Retry-After" test -n "$(header Retry-After)"
wait "$HOLDER"
req PATCH "/v1/shapes/$L" -d '{"name":"renamed"}'
is "$STATUS" 200 "... and the same PATCH once it is released: 200"
# SIGTERM while a large answer is being sent (61 eigenvectors of 32k values,
# ~40 MB, read at 8 MB/s): it is sent whole before the daemon exits
curl -s --limit-rate 8M -o "$T/big.json" "$URL/v1/shapes/$L/eigen?vectors=1" &
CURLPID=$!
for i in $(seq 1 200); do [ -s "$T/big.json" ] && break; sleep 0.05; done # its answer is being sent
check "stop while a large answer is being sent" stop_daemon
wait "$CURLPID"
ok $? "... the client got the whole answer (curl exit 0)"
check "... a complete JSON body" jq -e '.eigenvectors | length == 61' "$T/big.json"
check "... and the log said it waited" grep -q "stopping: waiting up to 10 s for 1 answer to be sent" "$T/stderr"
rm -f "$T/big.json"

# a file-size limit (ulimit -f; any user may lower the soft limit and raise it again): the
# write fails with EFBIG, the daemon answers 503 and goes on, instead of dying of SIGXFSZ
DB=$T/fsize.db
write_conf
ulimit -S -f 1024 # 1 MB: the schema and small shapes fit, a 2.3 MB row does not
start_daemon
ulimit -S -f unlimited
upload "$(data classic/bob_small.off)" "name=small"
is "$STATUS" 202 "under a 1 MB file-size limit a small upload is stored"
upload "$(data conte69_32k/lh.midthickness.off)" "name=big"
expect_error 503 unavailable "an upload past the file-size limit"
check "... the message says the database could not be written" jq -e '.error.message | contains("the shape was not stored")' "$T/body"
ok $(kill -0 "$PID" 2>/dev/null && echo 0 || echo 1) "... and the daemon is still running (SIGXFSZ ignored)"
req GET /v1/health
check "... GET /v1/health: degraded" jq -e '.status == "degraded" and .storage.writes_ok == false' "$T/body"
check "stop" stop_daemon
unset DB

# the disk full (a 4 MB tmpfs; needs root to mount it)
mkdir -p "$T/small"
if [ "$(id -u)" = 0 ] && mount -t tmpfs -o size=4m specl2d_test "$T/small" 2>/dev/null; then
    trap '[ -n "$PID" ] && kill -9 "$PID" 2>/dev/null && wait "$PID"; umount "$T/small" 2>/dev/null; cleanup' EXIT
    DB=$T/small/db
    write_conf retry_after_s=3
    start_daemon
    upload "$(data classic/bob_small.off)"
    check "a first shape on the small disk" wait_status "$(jbody .id)" ready 30
    # leave about 300 kB: room for the next upload, not for what comes after
    avail=$(df -k --output=avail "$T/small" | tail -1)
    head -c $(((avail - 300) * 1024)) /dev/zero >"$T/small/filler" 2>/dev/null
    upload "$(data analytic/icosphere_5120faces.off)" "name=full"
    is "$STATUS" 202 "an upload that fits is accepted"
    F=$(jbody .id)
    sleep 1
    read -r u0 s0 < <(awk '{print $14, $15}' "/proc/$PID/stat")
    sleep 4
    read -r u1 s1 < <(awk '{print $14, $15}' "/proc/$PID/stat")
    cpu=$((u1 + s1 - u0 - s0))
    ok $([ "$cpu" -lt 100 ] && echo 0 || echo 1) "disk full: the workers wait, not solve again in a loop ($cpu ticks of CPU in 4 s)"
    check "... the log says the database cannot be written and what to do" grep -q "cannot write the database $DB: database or disk is full; .* (free space on its file system" "$T/stderr"
    started=$(grep -c "eigen-system of $F: started" "$T/stderr")
    ok $([ "$started" -le 3 ] && echo 0 || echo 1) "... solved $started times in 5 s"
    req GET "/v1/shapes/$F"
    check "... the shape waits, queued (or computing, if putting it back failed too)" grep -qx "queued\|computing" <<<"$(jbody .status)"
    # no space at all: an upload is refused with 503, saying why
    head -c $(((avail + 1024) * 1024)) /dev/zero >"$T/small/filler2" 2>/dev/null
    upload "$(data conte69_32k/lh.midthickness.off)" "name=nospace" # a 2.3 MB row: more than the WAL's free pages
    expect_error 503 unavailable "an upload to a full disk"
    check "... the message says the disk is full" jq -e '.error.message | contains("the disk that holds the database is full")' "$T/body"
    is "$(header Retry-After)" 3 "... with Retry-After (retry_after_s)"
    req GET /v1/health
    check "... GET /v1/health: degraded, the full disk named" jq -e '.status == "degraded" and .storage.writes_ok == false and (.storage.error | contains("full"))' "$T/body"
    rm -f "$T/small/filler" "$T/small/filler2"
    check "space freed: its eigen-system is stored without a restart" wait_status "$F" ready 30
    check "stop" stop_daemon
    is "$(sqlite3 "$DB" 'PRAGMA integrity_check')" ok "PRAGMA integrity_check ok after the full disk"
    umount "$T/small"
    unset DB
else
    echo "ok $((NTEST += 1)) # skip the disk-full case needs root to mount a small tmpfs"
fi

# folds stored at an earlier fold_store_n are removed once every shape has
# its fold at the new one
DB=$T/folds.db
write_conf fold_store_n=6
start_daemon
upload "$(data classic/bob_small.off)" "name=fold"
FO=$(jbody .id)
check "a shape ready (fold_store_n = 6)" wait_status "$FO" ready 60
check "stop" stop_daemon
is "$(sqlite3 "$DB" 'SELECT group_concat(n) FROM folds')" 6 "its fold is stored at n = 6"
write_conf fold_store_n=8
start_daemon
for i in $(seq 1 100); do
    [ "$(sqlite3 "$DB" 'SELECT group_concat(n) FROM folds')" = 8 ] && break
    sleep 0.1
done
is "$(sqlite3 "$DB" 'SELECT group_concat(n) FROM folds')" 8 "after a restart at fold_store_n = 8: the fold at 8 only"
check "... the log says what was removed" grep -q "removed 1 fold stored at another n or in an older format (fold_store_n = 8)" "$T/stderr"
check "stop" stop_daemon
unset DB
# a damaged page under the shapes table: what cannot be read is answered
# 500 with the envelope (not 200 with the candidates that could be read),
# and the daemon goes on serving
DB=$T/damaged.db
write_conf
start_daemon
upload "$(data analytic/icosphere_320faces.off)" "name=d1&label=L"
D1=$(jbody .id)
upload "$(data classic/bob_small.off)" "name=d2&label=L"
D2=$(jbody .id)
check "two shapes ready" wait_status "$D1" ready 60
check "... and the second" wait_status "$D2" ready 60
req GET /metrics
check "an intact database: specl2d_database_damaged 0" grep -qx 'specl2d_database_damaged 0' "$T/body"
req GET /v1/health
check "... and GET /v1/health has no storage.damaged" jq -e '.status == "ok" and (.storage | has("damaged") | not)' "$T/body"
check "stop" stop_daemon
PAGE=$(python3 - "$DB" <<'PY'
import sqlite3, sys
c = sqlite3.connect(sys.argv[1])
leaves = [p for (p,) in c.execute("SELECT pageno FROM dbstat WHERE name = 'shapes' AND pagetype = 'leaf' ORDER BY pageno")]
size = c.execute('PRAGMA page_size').fetchone()[0]
print(leaves[-1], size)
PY
)
read -r PNO PSIZE <<<"$PAGE"
printf '\000' | dd of="$DB" bs=1 seek=$(((PNO - 1) * PSIZE)) conv=notrunc 2>/dev/null # page type 0: invalid
check "the page is damaged (integrity_check says so)" test "$(sqlite3 "$DB" 'PRAGMA integrity_check' 2>&1)" != ok
start_daemon
req POST "/v1/nearest?k=1&n=4" --data-binary "@$(data analytic/icosphere_320faces.off)"
expect_error 500 internal_error "nearest with a mesh body over a damaged shapes table"
check "... the log names the read that failed" grep -q "listing nearest candidates: database disk image is malformed" "$T/stderr"
req POST /v1/jobs -d '{"type":"matrix","label":"L","n":4}'
expect_error 500 internal_error "a label job over a damaged shapes table"
check "... the log names the read that failed" grep -q "listing the shapes of label L: database disk image is malformed" "$T/stderr"
req GET /v1/health
is "$STATUS" 200 "... and the daemon goes on serving"
check "... GET /v1/health: degraded, the damage named with what to do" jq -e '.status == "degraded" and .storage.writes_ok == true and .storage.damaged == true and (.storage.damage | startswith("the database file is damaged (SQLite: database disk image is malformed)")) and (.storage.damage | contains("PRAGMA integrity_check"))' "$T/body"
is "$(grep -c 'the database file is damaged' "$T/stderr")" 1 "... logged once, though two reads failed"
req GET /metrics
check "... /metrics: specl2d_database_damaged 1" grep -qx 'specl2d_database_damaged 1' "$T/body"
check "stop" stop_daemon
unset DB
done_testing
