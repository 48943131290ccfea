#!/bin/sh
# bench/eigen/run.sh [BUILD_DIR]: k = 30 eigen-systems of spheres of 10,242,
# 40,962 and 163,842 vertices with libspecl2 and with scipy eigsh (SuperLU),
# median of 3 runs each, peak RSS, and the ratios.
# Environment: RUNS (default 3), LEVELS (default "0 1 2"), K (default 30),
# PYTHON (default /usr/bin/python3).
set -eu
here=$(cd "$(dirname "$0")" && pwd)
build=${1:-$here/../../build}
runs=${RUNS:-3}
# Debian's python3-scipy (a pyenv python on PATH may lack numpy)
python=${PYTHON:-/usr/bin/python3}
k=${K:-30}
export SL2_DATA_DIR=${SL2_DATA_DIR:-$here/../../../shared/data}
meson compile -C "$build" bench_eigen >/dev/null
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf '%-8s %10s %10s %8s %10s %10s %8s\n' n sl2_s scipy_s speedup sl2_MiB scipy_MiB mem_ratio
for level in ${LEVELS:-0 1 2}; do
    c=$("$build/bench/bench_eigen" --level "$level" --k "$k" --runs "$runs" --dump "$tmp")
    p=$("$python" "$here/scipy_eigsh.py" "$tmp" $((k + 1)) "$runs")
    echo "# sl2:   $c" >&2
    echo "# scipy: $p" >&2
    get() { echo "$1" | tr ' ' '\n' | sed -n "s/^$2=//p"; }
    n=$(get "$c" n); ts=$(get "$c" median_s); ms=$(get "$c" peak_rss_mib)
    tp=$(get "$p" median_s); mp=$(get "$p" peak_rss_mib)
    printf '%-8s %10s %10s %8.2f %10s %10s %8.2f\n' "$n" "$ts" "$tp" \
        "$(echo "$tp / $ts" | bc -l)" "$ms" "$mp" "$(echo "$mp / $ms" | bc -l)"
done
