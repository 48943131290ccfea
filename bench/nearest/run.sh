#!/usr/bin/env bash
# bench/nearest/run.sh: pruned exact k-nearest in specl2d (POST /v1/nearest).
#
#   bench/nearest/run.sh [BUILD_DIR] [N] [SRC] [QUERIES]
#
#   SRC      OFF meshes: folders and/or files separated by ':' (default: the
#            shared data's tosca_r5k, 76 shapes of ~5k vertices)
#   N        shapes stored (default 1000) in FAMILIES families (default: one
#            per mesh of SRC; more families reuse the meshes, each stretched
#            by random factors in [1, 2] along x, y, z), round-robin: copy 0
#            of a family is its mesh, copy j >= 1 has every vertex moved by
#            a smooth random field (plane waves) of amplitude AMP (default
#            0.01) x U(0.5, 1) x the bounding-box diagonal; each copy is a
#            distinct surface (own id), labelled by its family
#   QUERIES  nearest queries, on evenly spaced stored shapes (default 3)
#   env: K (5), NN (n, 20), N0 (4), METHOD (fbs), FULL=1 also runs every
#        query with "prune": false and checks the pruned top k against it
#        (costs N full distances per query), KEEP=DIR keeps the database
#        there, BOUND_MAX_N (nearest_bound_max_n, default 0 as the daemon),
#        FOLDS (nearest_fold_bounds, default true), CACHE_MB (cache_mb,
#        default 1024), TIMEOUT (request_timeout_s, default 86400: a query
#        answered 504 is retried, and the attempts are counted), WORKERS (2)
#
# Prints per query: candidates, full distances computed (and how many of them
# stopped early, certified above the k-th best: "cut"), bounds computed,
# the server's wall time and the daemon's CPU time for it, the daemon's
# resident memory (now and peak) beside the shape cache's; with FULL=1 the
# same for the unpruned query and whether the top k agree. Everything runs
# with OPENBLAS_NUM_THREADS=1; quote CPU times (the machine is shared).
set -u
. "$(dirname "$0")/../lib.sh"
bench_help "$0" "$@"
B=${1:-build}
bench_need "$B/server/specl2d"
N=${2:-1000}
DATA=${SL2_DATA_DIR:-$(cd "$(dirname "$0")/../.." && pwd)/../shared/data}
SRC=${3:-$DATA/tosca_r5k}
Q=${4:-3}
K=${K:-5}
NN=${NN:-20}
N0=${N0:-4}
METHOD=${METHOD:-fbs}
AMP=${AMP:-0.01}
FAMILIES=${FAMILIES:-0}
export OPENBLAS_NUM_THREADS=1
D=${KEEP:-$(mktemp -d /tmp/specl2d_nearest.XXXXXX)}
mkdir -p "$D/meshes"
cat >"$D/conf" <<EOF
k_max = 20
workers = ${WORKERS:-2}
http_threads = 4
log_level = warn
request_timeout_s = ${TIMEOUT:-86400}
max_queued_shapes = 100000
nearest_bound_max_n = ${BOUND_MAX_N:-0}
nearest_fold_bounds = ${FOLDS:-true}
cache_mb = ${CACHE_MB:-1024}
EOF
"$B/server/specl2d" --db "$D/db" --listen 127.0.0.1:0 --port-file "$D/port" --config "$D/conf" \
    >"$D/out" 2>"$D/err" &
PID=$!
trap 'kill $PID 2>/dev/null; wait $PID 2>/dev/null; [ -n "${KEEP:-}" ] || rm -rf "$D"' EXIT
bench_wait_port "$PID" "$D/port" "$D/err"
S="http://127.0.0.1:$(cat "$D/port")"
cpu() { awk '{print ($14 + $15) / 100}' /proc/$PID/stat; } # daemon user+system CPU seconds
echo "# bench/nearest, $(date -u +%FT%TZ), $(nproc) CPUs, load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "# N=$N FAMILIES=$FAMILIES SRC=$SRC K=$K n=$NN n0=$N0 method=$METHOD AMP=$AMP bound_max_n=${BOUND_MAX_N:-0} folds=${FOLDS:-true} cache_mb=${CACHE_MB:-1024}"

# ---- 1. the collection
python3 - "$SRC" "$D/meshes" "$N" "$AMP" "$FAMILIES" <<'PY'
import glob, math, os, random, sys
src, out, n, amp, fam = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
files = []
for part in src.split(':'):
    files += sorted(glob.glob(os.path.join(part, '*.off'))) if os.path.isdir(part) else [part]
def read(p):
    t = open(p).read().split()
    nv, nf = int(t[1]), int(t[2])
    xyz = [float(x) for x in t[4:4 + 3 * nv]]
    return nv, nf, xyz, t[4 + 3 * nv:]
meshes = [read(p) for p in files]
names = [os.path.splitext(os.path.basename(p))[0] for p in files]
fam = fam if fam > 0 else len(meshes)
for i in range(n):
    f, j = i % fam, i // fam
    b = f % len(meshes)
    nv, nf, xyz, faces = meshes[b]
    lo = [min(xyz[c::3]) for c in range(3)]
    hi = [max(xyz[c::3]) for c in range(3)]
    diag = math.sqrt(sum((h - l) ** 2 for h, l in zip(hi, lo)))
    rf = random.Random(7919 * f)
    # families beyond the source meshes: the mesh stretched along its axes
    axes = [1.0, 1.0, 1.0] if f < len(meshes) else [1.0 + rf.random() for _ in range(3)]
    r = random.Random(1000003 * f + j)
    # copy j >= 1: a smooth field of a few random plane waves per coordinate
    waves = [[(r.gauss(0, 1), r.gauss(0, 1), r.gauss(0, 1), r.uniform(0, 6.3)) for _ in range(3)]
             for _ in range(3)]
    a = 0.0 if j == 0 else amp * diag * r.uniform(0.5, 1.0)
    with open('%s/%s_f%d_%03d.off' % (out, names[b], f, j), 'w') as fo:
        fo.write('OFF\n%d %d 0\n' % (nv, nf))
        for v in range(nv):
            p = xyz[3 * v:3 * v + 3]
            q = [(p[c] - lo[c]) / diag * 2 * math.pi for c in range(3)]
            d = [sum(math.sin(w[0] * q[0] + w[1] * q[1] + w[2] * q[2] + w[3]) for w in waves[c]) / 3
                 for c in range(3)]
            fo.write('%.9g %.9g %.9g\n' % tuple(axes[c] * (p[c] + a * d[c]) for c in range(3)))
        it = iter(faces)
        for _ in range(nf):
            k = int(next(it))
            fo.write('%d %s\n' % (k, ' '.join(next(it) for _ in range(k))))
PY
[ $? -eq 0 ] || { echo "bench/nearest: could not write the collection" >&2; exit 1; }

# ---- 2. ingest
c0=$(cpu)
t0=$(date +%s.%N)
ls "$D/meshes" | xargs -P 4 -I{} sh -c 'f={}; curl -s -o /dev/null -w "%{http_code}\n" --data-binary "@$1/meshes/$f" "$2/v1/shapes?name=${f%.off}&label=$(echo ${f%.off} | sed "s/_[0-9]*$//")"' _ "$D" "$S" >"$D/codes"
while [ "$(curl -s "$S/v1/health" | jq '.shapes.queued + .shapes.computing')" != 0 ]; do sleep 1; done
t1=$(date +%s.%N)
echo "ingest: $N shapes ($(grep -c '^202$' "$D/codes") answered 202, $(curl -s "$S/v1/health" | jq .shapes.failed) failed)," \
    "$(echo "$t1 - $t0" | bc -l | xargs printf '%.0f') s wall, $(echo "$(cpu) - $c0" | bc -l | xargs printf '%.0f') s daemon CPU (k_max 20)"

# ---- 3. queries
ids=($(curl -s "$S/v1/shapes?limit=1000&status=ready" | jq -r '.shapes[].id'))
off=1000
while [ "${#ids[@]}" -lt "$N" ]; do
    more=($(curl -s "$S/v1/shapes?limit=1000&offset=$off&status=ready" | jq -r '.shapes[].id'))
    [ "${#more[@]}" -eq 0 ] && break
    ids+=("${more[@]}")
    off=$((off + 1000))
done
step=$(( ${#ids[@]} / Q ))
[ "$step" -lt 1 ] && step=1
for qi in $(seq 0 $((Q - 1))); do
    q=${ids[$((qi * step))]}
    name=$(curl -s "$S/v1/shapes/$q" | jq -r .name)
    body="{\"shape\":\"$q\",\"k\":$K,\"n\":$NN,\"n0\":$N0,\"method\":\"$METHOD\""
    c0=$(cpu)
    w0=$(date +%s.%N)
    attempts=0
    while :; do
        attempts=$((attempts + 1))
        code=$(curl -s -o "$D/q$qi.json" -w '%{http_code}' -d "$body}" "$S/v1/nearest")
        [ "$code" = 504 ] && [ "$attempts" -lt 50 ] || break
    done
    c1=$(cpu)
    [ "$attempts" -gt 1 ] && echo "  ($attempts attempts: $((attempts - 1)) answered 504; $(echo "$(date +%s.%N) - $w0" | bc -l | xargs printf '%.1f') s wall in all; the last one:)"
    jq -r --arg name "$name" --arg cpu "$(echo "$c1 - $c0" | bc -l)" \
        '"query \($name): computed \(.computed) of \(.candidates) full distances (\(100 * .computed / .candidates | floor)%; \(.cut // 0) of them stopped at the cutoff), \(.bounds_computed) bounds (\(.bounds_cut // 0) stopped at the cutoff; \([.bound_levels[]? | "\(.bound) \(.calls)"] | join(", "))); \(.timings.total_s | . * 100 | round / 100) s wall (bounds \(.timings.bounds_s | . * 10 | round / 10) s, distances \(.timings.distances_s | . * 10 | round / 10) s), \($cpu | tonumber | . * 10 | round / 10) s daemon CPU; top \(.results | length): \([.results[] | "\(.name) \(.distance * 1000 | round / 1000)"] | join(", "))"' \
        "$D/q$qi.json"
    cache=$(curl -s "$S/metrics" | awk '/^specl2d_shape_cache_bytes /{printf "%.0f", $2 / 1048576}')
    awk -v c="$cache" '/^VmRSS/{r=$2} /^VmHWM/{h=$2} END{printf "  memory: %.0f MiB resident (peak %.0f MiB), %s MiB in the shape cache\n", r/1024, h/1024, c}' \
        "/proc/$PID/status"
    if [ "${FULL:-0}" = 1 ]; then
        c0=$(cpu)
        curl -s -d "$body,\"prune\":false}" "$S/v1/nearest" >"$D/f$qi.json"
        c1=$(cpu)
        same=$(jq -n --slurpfile a "$D/q$qi.json" --slurpfile b "$D/f$qi.json" '$a[0].results == $b[0].results')
        jq -r --arg same "$same" --arg cpu "$(echo "$c1 - $c0" | bc -l)" \
            '"  unpruned: \(.computed) more full distances (the rest cached), \(.timings.total_s | . * 10 | round / 10) s wall, \($cpu | tonumber | . * 10 | round / 10) s daemon CPU; top k identical to the pruned answer: \($same)"' \
            "$D/f$qi.json"
    fi
done
