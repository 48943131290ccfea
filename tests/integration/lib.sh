# tests/integration/lib.sh: harness for the specl2d integration suite.
#
# Each test_*.sh sources this, starts the real daemon on a free loopback
# port (--listen 127.0.0.1:0 --port-file) with a temporary database and a
# small k_max, drives it with curl, checks answers with jq, and prints TAP.
# Environment (from tests/meson.build): SPECL2D (the binary), SPECL2 (the
# CLI, may be empty), SL2_DATA_DIR, SL2_TEST_DATA, SPECL2D_SRC (source root).
set -u
. "$(dirname "${BASH_SOURCE[0]}")/../jq_strict.sh"

T=$(mktemp -d /tmp/specl2d_it.XXXXXX)
PID=""
URL=""
NTEST=0
NFAIL=0

cleanup() {
    if [ -n "$PID" ] && kill -0 "$PID" 2>/dev/null; then
        kill -9 "$PID" 2>/dev/null
        wait "$PID" 2>/dev/null
    fi
    if [ "$NFAIL" -eq 0 ]; then
        rm -rf "$T"
    else
        echo "# kept $T for inspection" >&2
    fi
}
trap cleanup EXIT

ok() { # ok COND_EXIT_STATUS DESCRIPTION
    NTEST=$((NTEST + 1))
    if [ "$1" -eq 0 ]; then
        echo "ok $NTEST - $2"
    else
        echo "not ok $NTEST - $2"
        NFAIL=$((NFAIL + 1))
    fi
}
check() { # check DESCRIPTION COMMAND...
    local d="$1"
    shift
    if "$@" >/dev/null 2>&1; then ok 0 "$d"; else ok 1 "$d"; fi
}
is() { # is GOT WANT DESCRIPTION
    if [ "$1" = "$2" ]; then
        ok 0 "$3"
    else
        ok 1 "$3"
        echo "#   got:  '$1'"
        echo "#   want: '$2'"
    fi
}
diag() { echo "# $*"; }
done_testing() {
    # a sanitizer build's daemons report into their stderr and may go on
    # (UBSan, TSan) or be killed -9 by cleanup before their exit status is
    # seen: their reports fail the suite here
    local san=""
    [ -f "$T/stderr" ] && san=$(grep -m 3 -E 'ERROR: (Address|Leak)Sanitizer|WARNING: ThreadSanitizer|runtime error:' "$T/stderr")
    ok "$([ -z "$san" ] && echo 0 || echo 1)" "no sanitizer report in the daemons' stderr"
    [ -n "$san" ] && sed 's/^/#   /' <<<"$san"
    echo "1..$NTEST"
    if [ "$NTEST" -eq 0 ] || [ "$NFAIL" -ne 0 ]; then exit 1; fi
    exit 0
}
bail() {
    echo "Bail out! $*"
    [ -f "$T/stderr" ] && sed 's/^/# daemon: /' "$T/stderr" | tail -30
    exit 1
}

data() { echo "$SL2_DATA_DIR/$1"; }
testdata() { echo "$SL2_TEST_DATA/$1"; }

# write_conf KEY=VALUE...: the test configuration (small k_max so tests are
# fast); a KEY given replaces its default (specl2d refuses a key set twice)
write_conf() {
    local -A v=([k_max]=20 [workers]=2 [http_threads]=4 [log_level]=info)
    local order=(k_max workers http_threads log_level) kv k
    for kv in "$@"; do
        k=${kv%%=*}
        [ -n "${v[$k]+x}" ] || order+=("$k")
        v[$k]=${kv#*=}
    done
    for k in "${order[@]}"; do echo "$k = ${v[$k]}"; done >"$T/conf"
}

# start_daemon: start specl2d on a free port with $T/db (or $DB) and $T/conf
start_daemon() {
    [ -f "$T/conf" ] || write_conf
    rm -f "$T/port"
    "$SPECL2D" --db "${DB:-$T/db}" --listen 127.0.0.1:0 --port-file "$T/port" --config "$T/conf" \
        >"$T/stdout" 2>>"$T/stderr" &
    PID=$!
    local i
    for i in $(seq 1 200); do
        if [ -s "$T/port" ]; then break; fi
        if ! kill -0 "$PID" 2>/dev/null; then bail "specl2d exited at startup"; fi
        sleep 0.05
    done
    [ -s "$T/port" ] || bail "specl2d did not write its port file within 10 s"
    PORT=$(cat "$T/port")
    URL="http://127.0.0.1:$PORT"
}

stop_daemon() { # SIGTERM and wait (clean stop)
    kill -TERM "$PID" 2>/dev/null
    wait "$PID" 2>/dev/null
    local rc=$?
    PID=""
    return $rc
}

kill9_daemon() {
    kill -9 "$PID" 2>/dev/null
    wait "$PID" 2>/dev/null
    PID=""
}

# req METHOD PATH [curl args...]: sets STATUS, BODY (file $T/body), HDRS ($T/hdrs)
req() {
    local m="$1" p="$2"
    shift 2
    STATUS=$(curl -s -m 60 -X "$m" -o "$T/body" -D "$T/hdrs" -w '%{http_code}' "$@" "$URL$p")
    BODY=$(tr -d '\0' <"$T/body")
}
upload() { # upload FILE [QUERY]: POST /v1/shapes
    req POST "/v1/shapes${2:+?$2}" --data-binary "@$1" "${@:3}"
}
jbody() { jq -r "$1" <"$T/body"; }
header() { # header NAME: value of a response header (case-insensitive)
    grep -i "^$1:" "$T/hdrs" | head -1 | sed 's/^[^:]*: *//' | tr -d '\r'
}

# expect_error STATUS CODE DESCRIPTION: the last answer is the error envelope
expect_error() {
    is "$STATUS" "$1" "$3: status $1"
    local code msg rid where
    code=$(jq -r '.error.code' <"$T/body" 2>/dev/null)
    msg=$(jq -r '.error.message | length' <"$T/body" 2>/dev/null)
    where=$(jq -r '.error.where | type' <"$T/body" 2>/dev/null)
    rid=$(jq -r '.error.request_id' <"$T/body" 2>/dev/null)
    is "$code" "$2" "$3: code $2"
    if [ "${msg:-0}" -gt 0 ] && [ "$where" = "string" ] && [ -n "$rid" ] &&
        [ "$rid" = "$(header X-Request-Id)" ] && [ "$(jq -r '.error | keys | join(",")' <"$T/body")" = "code,message,request_id,where" ]; then
        ok 0 "$3: envelope {code,message,where,request_id}"
    else
        ok 1 "$3: envelope {code,message,where,request_id}"
        echo "#   body: $BODY"
    fi
}

# wait_status ID STATUS [SECONDS]: poll GET /v1/shapes/ID until it has STATUS
wait_status() {
    local id="$1" want="$2" n="${3:-60}" i s
    for i in $(seq 1 $((n * 10))); do
        s=$(curl -s -m 10 "$URL/v1/shapes/$id" | jq -r .status)
        if [ "$s" = "$want" ]; then return 0; fi
        if [ "$s" = "failed" ] && [ "$want" != "failed" ]; then return 1; fi
        sleep 0.1
    done
    return 1
}

# wait_job ID STATUS [SECONDS]
wait_job() {
    local id="$1" want="$2" n="${3:-60}" i s
    for i in $(seq 1 $((n * 10))); do
        s=$(curl -s -m 10 "$URL/v1/jobs/$id" | jq -r .status)
        if [ "$s" = "$want" ]; then return 0; fi
        sleep 0.1
    done
    return 1
}

# jitter IN OUT SEED: a copy of an OFF mesh with every coordinate moved by
# a deterministic tiny amount (a different surface, so a different id)
jitter() {
    python3 - "$1" "$2" "$3" <<'PY'
import random, sys
src, dst, seed = sys.argv[1], sys.argv[2], int(sys.argv[3])
rng = random.Random(seed)
toks = open(src).read().split()
assert toks[0] == 'OFF'
nv, nf = int(toks[1]), int(toks[2])
xyz = [float(t) for t in toks[4:4 + 3 * nv]]
rest = toks[4 + 3 * nv:]
with open(dst, 'w') as f:
    f.write('OFF\n%d %d 0\n' % (nv, nf))
    for i in range(nv):
        f.write(' '.join('%.17g' % (c + 1e-4 * rng.uniform(-1, 1)) for c in xyz[3 * i:3 * i + 3]) + '\n')
    i = 0
    for _ in range(nf):
        k = int(rest[i])
        f.write(' '.join(rest[i:i + k + 1]) + '\n')
        i += k + 1
PY
}
