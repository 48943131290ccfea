#!/usr/bin/env bash
# bench/server/run.sh: specl2d throughput and latency with wrk.
#
#   bench/server/run.sh [BUILD_DIR] [DURATION_S] [NEAREST_DIR]
#
# 1. ingest: N distinct meshes (jittered copies of classic/bob_small.off,
#    250 vertices) uploaded by 8 parallel clients: uploads/s acknowledged
#    (each commit fsync'd), then eigen-systems/s until all are ready (k_max 20);
# 2. cached distance queries (POST /v1/distance, one pair, answered from the
#    SQLite cache) under 32 connections: requests/s, p50/p99, errors, and
#    the server-side mean time from /metrics;
# 3. shape reads (GET /v1/shapes/{id}) under 32 connections;
# 4. daemon RSS before and after the runs (memory flat?);
# 5. with NEAREST_DIR (e.g. /work/shared/data/tosca_r5k): upload every OFF
#    there, then time POST /v1/nearest (n = 20) cold and warm, and check the
#    top-k against sorting every /v1/distance.
set -u
. "$(dirname "$0")/../lib.sh"
bench_help "$0" "$@"
B=${1:-build}
bench_need "$B/server/specl2d"
DUR=${2:-10}
NEAR=${3:-}
DATA=${SL2_DATA_DIR:-$(cd "$(dirname "$0")/../.." && pwd)/../shared/data}
D=$(mktemp -d /tmp/specl2d_bench.XXXXXX)
printf 'k_max = 20\nworkers = 2\nhttp_threads = 4\nlog_level = warn\n' >"$D/conf"
"$B/server/specl2d" --db "$D/db" --listen 127.0.0.1:0 --port-file "$D/port" --config "$D/conf" >"$D/out" 2>"$D/err" &
PID=$!
trap 'kill $PID 2>/dev/null; wait $PID 2>/dev/null; rm -rf "$D"' EXIT
bench_wait_port "$PID" "$D/port" "$D/err"
S="http://127.0.0.1:$(cat "$D/port")"
rss() { awk '/VmRSS/ {print $2}' /proc/$PID/status; }
echo "# specl2d bench, $(date -u +%FT%TZ), $(nproc) CPUs, load $(cut -d' ' -f1-3 /proc/loadavg)"

# ---- 1. ingest
N=64
python3 - "$DATA/classic/bob_small.off" "$D" "$N" <<'PY'
import random, sys
src, d, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
t = open(src).read().split()
nv, nf = int(t[1]), int(t[2])
xyz = [float(x) for x in t[4:4 + 3 * nv]]
faces = ' '.join(t[4 + 3 * nv:])
for s in range(n):
    r = random.Random(s)
    with open('%s/m%d.off' % (d, s), 'w') as f:
        f.write('OFF\n%d %d 0\n' % (nv, nf))
        f.write('\n'.join(' '.join('%.17g' % (xyz[3*i+k] + 1e-4 * r.uniform(-1, 1)) for k in range(3)) for i in range(nv)))
        f.write('\n')
        it = iter(faces.split())
        for _ in range(nf):
            k = int(next(it)); f.write('%d %s\n' % (k, ' '.join(next(it) for _ in range(k))))
PY
t0=$(date +%s.%N)
seq 0 $((N - 1)) | xargs -P 8 -I{} curl -s -o /dev/null -w '%{http_code}\n' --data-binary "@$D/m{}.off" "$S/v1/shapes?label=bench" >"$D/codes"
t1=$(date +%s.%N)
while [ "$(curl -s "$S/v1/health" | jq '.shapes.queued + .shapes.computing')" != 0 ]; do sleep 0.1; done
t2=$(date +%s.%N)
echo "ingest: $N uploads, $(grep -c '^202$' "$D/codes") answered 202, $(echo "$N / ($t1 - $t0)" | bc -l | xargs printf '%.1f') uploads/s acknowledged (8 clients, fsync per commit);" \
    "all eigen-systems ready after $(echo "$t2 - $t0" | bc -l | xargs printf '%.2f') s ($(echo "$N / ($t2 - $t0)" | bc -l | xargs printf '%.1f') shapes/s, 250 vertices, k = 20, 1 background worker)"

# ---- 2. cached distance
ids=($(curl -s "$S/v1/shapes?limit=2" | jq -r '.shapes[].id'))
BODY="{\"a\":\"${ids[0]}\",\"b\":\"${ids[1]}\",\"n\":20}"
curl -s -d "$BODY" "$S/v1/distance" >/dev/null
curl -s -d "$BODY" "$S/v1/distance" | jq -e '.cached' >/dev/null || echo "warning: distance not cached"
cat >"$D/dist.lua" <<LUA
wrk.method = "POST"
wrk.body = '$BODY'
wrk.headers["Content-Type"] = "application/json"
LUA
m0=$(curl -s "$S/metrics" | awk '/^specl2d_request_duration_seconds_(sum|count)\{route="\/v1\/distance"/ {print $2}' | paste -sd' ')
r0=$(rss)
summarise() { # wrk output -> one line
    awk -v what="$1" '
        /Requests\/sec/ {rps = $2}
        /^ +50%/ {p50 = $2} /^ +99%/ {p99 = $2}
        /requests in/ {n = $1}
        /Non-2xx/ {bad = $NF}
        /Socket errors/ {err = $0}
        END {printf "%s: %s requests, %s req/s, p50 %s, p99 %s, non-2xx %s%s\n", what, n, rps, p50, p99, bad ? bad : 0, err ? ", " err : ", no socket errors"}'
}
wrk -t4 -c32 -d"${DUR}s" --latency -s "$D/dist.lua" "$S/v1/distance" >"$D/wrk1"
summarise "cached distance (POST /v1/distance, 32 connections, ${DUR} s)" <"$D/wrk1"
m1=$(curl -s "$S/metrics" | awk '/^specl2d_request_duration_seconds_(sum|count)\{route="\/v1\/distance"/ {print $2}' | paste -sd' ')
echo "$m0 $m1" | awk '{printf "cached distance server time (metrics, first byte to queued reply): mean %.3f ms over %d requests\n", 1e3 * ($3 - $1) / ($4 - $2), $4 - $2}'

# ---- 3. shape reads
wrk -t4 -c32 -d"${DUR}s" --latency "$S/v1/shapes/${ids[0]}" >"$D/wrk2"
summarise "shape read (GET /v1/shapes/{id}, 32 connections, ${DUR} s)" <"$D/wrk2"
r1=$(rss)
wrk -t4 -c32 -d"${DUR}s" --latency -s "$D/dist.lua" "$S/v1/distance" >"$D/wrk3"
summarise "cached distance again (memory check)" <"$D/wrk3"
r2=$(rss)
echo "daemon RSS: ${r0} kB before, ${r1} kB after the first two runs, ${r2} kB after a third"
curl -s "$S/metrics" | grep -E '^specl2d_requests_total\{[^}]*status="5' | sed 's/^/5xx: /' || true
echo "5xx answers in /metrics: $(curl -s "$S/metrics" | awk '/^specl2d_requests_total\{.*status="5/ {s += $2} END {print s + 0}')"

# ---- 4b. nearest over the ingest set (64 x 250 vertices, n = 8): cold, warm, exact
q=${ids[0]}
for run in cold warm; do
    a=$(date +%s.%N)
    curl -s -m 3600 -d "{\"shape\":\"$q\",\"k\":5,\"n\":8,\"label\":\"bench\"}" "$S/v1/nearest" >"$D/bn_$run.json"
    b=$(date +%s.%N)
    echo "nearest over the ingest set ($run): $(jq '.candidates' "$D/bn_$run.json") candidates, $(jq '.computed' "$D/bn_$run.json") computed, $(echo "$b - $a" | bc -l | xargs printf '%.3f') s"
done
for id in $(curl -s "$S/v1/shapes?label=bench&limit=1000" | jq -r '.shapes[].id'); do
    [ "$id" = "$q" ] && continue
    curl -s -d "{\"a\":\"$q\",\"b\":\"$id\",\"n\":8}" "$S/v1/distance" | jq -r '"\(.distance) \(.b)"'
done | sort -g -k1,1 -k2,2 | head -5 | awk '{print $2}' >"$D/bbrute"
if diff -q <(jq -r '.results[].id' "$D/bn_cold.json") "$D/bbrute" >/dev/null; then
    echo "nearest top-5 = sorting every /v1/distance: yes"
else
    echo "nearest top-5 = sorting every /v1/distance: NO"
fi

# ---- 5. nearest
if [ -n "$NEAR" ]; then
    files=("$NEAR"/*.off)
    t0=$(date +%s.%N)
    printf '%s\n' "${files[@]}" | xargs -P 4 -I{} sh -c 'curl -s -o /dev/null --data-binary "@{}" "'"$S"'/v1/shapes?label=near&name=$(basename {} .off)"'
    while [ "$(curl -s "$S/v1/health" | jq '.shapes.queued + .shapes.computing')" != 0 ]; do sleep 0.5; done
    t1=$(date +%s.%N)
    echo "nearest set: ${#files[@]} shapes from $NEAR ready after $(echo "$t1 - $t0" | bc -l | xargs printf '%.1f') s"
    q=$(curl -s "$S/v1/shapes?label=near&limit=1" | jq -r '.shapes[0].id')
    for run in cold warm; do
        a=$(date +%s.%N)
        curl -s -m 3600 -d "{\"shape\":\"$q\",\"k\":5,\"n\":20,\"label\":\"near\"}" "$S/v1/nearest" >"$D/near_$run.json"
        b=$(date +%s.%N)
        echo "nearest ($run): $(jq '.candidates' "$D/near_$run.json") candidates, $(jq '.computed' "$D/near_$run.json") computed, $(echo "$b - $a" | bc -l | xargs printf '%.3f') s"
    done
    # exact top-k: every distance, sorted
    for id in $(curl -s "$S/v1/shapes?label=near&limit=1000" | jq -r '.shapes[].id'); do
        [ "$id" = "$q" ] && continue
        curl -s -d "{\"a\":\"$q\",\"b\":\"$id\",\"n\":20}" "$S/v1/distance" | jq -r '"\(.distance) \(.b)"'
    done | sort -g | head -5 | awk '{print $2}' >"$D/brute"
    if diff -q <(jq -r '.results[].id' "$D/near_cold.json") "$D/brute" >/dev/null; then
        echo "nearest top-5 = sorting every distance: yes"
    else
        echo "nearest top-5 = sorting every distance: NO"
    fi
fi
