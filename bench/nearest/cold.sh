#!/usr/bin/env bash
# bench/nearest/cold.sh: nearest queries from a cold start, on an existing
# database (e.g. one kept by `KEEP=DIR bench/nearest/run.sh`), each on a
# freshly started daemon (empty shape cache, no memo), with the distances
# the queries cache deleted again before each run, so that runs of two
# builds, alternated, compare like for like.
#
#   bench/nearest/cold.sh SPECL2D DB CONF NAME...
#
#   SPECL2D  the daemon binary     DB, CONF  its --db and --config
#   NAME     stored shape names to query (k = K, n = NN: 5, 20 by default)
#
# Prints per query: total and bounds seconds (the answer's timings), the
# bound calls per level, computed / cut, stored_folds, bounds_ahead and the
# top k names, then the daemon's resident memory (now and peak). The first
# run records the time; later runs delete every distance cached after it.
# Distances cached before that first run (run.sh's own queries, for one)
# stay: query shapes run.sh did not query, or the answer is warm (a query
# that computes 0 distances in a second says so). Exit status 2 when a
# NAME is not stored, 1 when the daemon does not start.
# A database of an older schema is upgraded by the first start of a newer
# daemon (and the older one then refuses it): copy it first to compare.
set -u
. "$(dirname "$0")/../lib.sh"
bench_help "$0" "$@"
if [ $# -lt 4 ]; then
    echo "usage: bench/nearest/cold.sh SPECL2D DB CONF NAME... (see --help)" >&2
    exit 2
fi
BIN=$1
DB=$2
CONF=$3
shift 3
bench_need "$BIN"
[ -f "$DB" ] || { echo "cold.sh: $DB: no such database" >&2; exit 2; }
K=${K:-5}
NN=${NN:-20}
PORT=${PORT:-18181}
S=http://127.0.0.1:$PORT
stamp="$DB.cold-since"
[ -f "$stamp" ] || date +%s >"$stamp"
since=$(cat "$stamp")
sqlite3 "$DB" "DELETE FROM distances WHERE created > $since" || exit 1
OPENBLAS_NUM_THREADS=1 "$BIN" --db "$DB" --listen "127.0.0.1:$PORT" --config "$CONF" >/dev/null 2>"$DB.cold-log" &
PID=$!
trap 'kill $PID 2>/dev/null; wait $PID 2>/dev/null' EXIT
up=0
for i in $(seq 1 100); do
    curl -sf "$S/v1/health" >/dev/null && { up=1; break; }
    kill -0 "$PID" 2>/dev/null || break
    sleep 0.1
done
if [ "$up" = 0 ]; then
    echo "cold.sh: specl2d did not start:" >&2
    sed 's/^/  /' "$DB.cold-log" >&2
    exit 1
fi
missing=0
find_id() { # find_id NAME: the id of the stored shape named NAME (pages of 1000)
    local page cursor=""
    while :; do
        page=$(curl -s "$S/v1/shapes?limit=1000${cursor:+&cursor=$cursor}")
        jq -r --arg n "$1" '.shapes[] | select(.name == $n) | .id' <<<"$page" | head -1 | grep . && return
        cursor=$(jq -r '.next_cursor // empty' <<<"$page")
        [ -n "$cursor" ] || return
    done
}
for name in "$@"; do
    id=$(find_id "$name")
    [ -n "$id" ] || { echo "$name: no such shape" >&2; missing=1; continue; }
    curl -s -d "{\"shape\":\"$id\",\"k\":$K,\"n\":$NN}" "$S/v1/nearest" |
        jq -r --arg n "$name" '"\($n): \(.timings.total_s * 10 | round / 10) s (bounds \(.timings.bounds_s * 10 | round / 10)); calls \([.bound_levels[].calls] | join(", ")); computed \(.computed), cut \(.cut); stored_folds \(.stored_folds // "-"), bounds_ahead \(.bounds_ahead // "-"); top \([.results[].name] | join(" "))"'
done
echo "daemon RSS $(awk '/VmRSS/{print $2}' /proc/$PID/status) kB, peak $(awk '/VmHWM/{print $2}' /proc/$PID/status) kB"
exit $missing
