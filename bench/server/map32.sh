#!/usr/bin/env bash
# bench/server/map32.sh: POST /v1/map between two stored 30k surfaces (issue 6's
# "map between two 30k-vertex surfaces (n = 30) in under 10 s"), in the daemon.
#
#   bench/server/map32.sh [BUILD_DIR] [RUNS]
#
# Starts specl2d on a fresh database in a temporary folder (k_max = 30,
# distance_threads = 0: one map uses every core), uploads the Conte69 32k
# lh and rh midthickness surfaces, waits until both eigen-systems are ready,
# then times the first map (sign search + map) and RUNS - 1 repeats (the
# optimal signs are cached), as curl's total time.
set -eu
HERE=$(cd "$(dirname "$0")/../.." && pwd)
. "$HERE/bench/lib.sh"
bench_help "$0" "$@"
B=${1:-$HERE/build}
bench_need "$B/server/specl2d"
RUNS=${2:-3}
D=${SL2_DATA_DIR:-$HERE/../shared/data}/conte69_32k
T=$(mktemp -d)
PORT=$((20000 + RANDOM % 20000))
printf 'distance_threads = 0\nk_max = 30\nlisten = 127.0.0.1:%s\n' "$PORT" >"$T/conf"
"$B/server/specl2d" --db "$T/db.sqlite" --config "$T/conf" >"$T/log" 2>&1 &
pid=$!
trap 'kill $pid 2>/dev/null; wait $pid 2>/dev/null; rm -rf "$T"' EXIT
U=http://127.0.0.1:$PORT
up=0
for _ in $(seq 50); do
    curl -sf "$U/v1/health" >/dev/null && { up=1; break; }
    kill -0 "$pid" 2>/dev/null || break
    sleep 0.2
done
[ "$up" = 1 ] || { echo "map32.sh: specl2d did not start:" >&2; sed 's/^/  /' "$T/log" >&2; exit 1; }
A=$(curl -s --data-binary @"$D/lh.midthickness.off" "$U/v1/shapes?name=lh" | jq -r .id)
Bb=$(curl -s --data-binary @"$D/rh.midthickness.off" "$U/v1/shapes?name=rh" | jq -r .id)
for id in $A $Bb; do
    until [ "$(curl -s "$U/v1/shapes/$id" | jq -r .status)" = ready ]; do sleep 0.5; done
done
for i in $(seq "$RUNS"); do
    curl -s -o "$T/map.json" -w "map $i: HTTP %{http_code}, %{time_total} s\n" \
        -d "{\"source\":\"$A\",\"target\":\"$Bb\",\"n\":30}" "$U/v1/map"
done
