#!/bin/sh
# bench/eigen/run.sh [BUILD_DIR]: k = 30 eigen-systems of spheres of 10,242,
# 40,962 and 163,842 vertices with libspecl2 and with scipy eigsh shift-invert,
# once with SuperLU (scipy's default) and once with CHOLMOD (Debian's
# libcholmod through ctypes, as scikit-sparse would), median of RUNS runs
# each, peak RSS, and the ratios (scipy time / specl2 time, in wall and CPU
# seconds).
# Environment: RUNS (default 3), LEVELS (default "0 1 2"), K (default 30),
# PYTHON (default /usr/bin/python3), BACKENDS (default "superlu cholmod").
set -eu
here=$(cd "$(dirname "$0")" && pwd)
. "$here/../lib.sh"
bench_help "$0" "$@"
build=${1:-$here/../../build}
[ -d "$build" ] || { echo "eigen/run.sh: $build is not a build directory; e.g. meson setup build-rel -Dbuildtype=release" >&2; exit 2; }
for b in ${BACKENDS:-superlu cholmod}; do
    case $b in superlu|cholmod) ;; *) echo "eigen/run.sh: BACKENDS may name superlu and cholmod, not '$b'" >&2; exit 2 ;; esac
done
runs=${RUNS:-3}
# Debian's python3-scipy (a pyenv python on PATH may lack numpy)
python=${PYTHON:-/usr/bin/python3}
k=${K:-30}
export SL2_DATA_DIR=${SL2_DATA_DIR:-$here/../../../shared/data}
meson compile -C "$build" bench_eigen >"$build/bench_eigen.compile.log" 2>&1 ||
    { echo "eigen/run.sh: building bench_eigen in $build failed:" >&2; tail -20 "$build/bench_eigen.compile.log" >&2; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
get() { echo "$1" | tr ' ' '\n' | sed -n "s/^$2=//p"; }
printf '%-8s %-8s %9s %9s %7s %9s %9s %7s %8s %8s\n' n vs sl2_s other_s ratio sl2_cpu other_cpu ratio sl2_MiB other_MiB
for level in ${LEVELS:-0 1 2}; do
    c=$("$build/bench/bench_eigen" --level "$level" --k "$k" --runs "$runs" --dump "$tmp")
    echo "# sl2:   $c" >&2
    n=$(get "$c" n); ts=$(get "$c" median_s); cs=$(get "$c" cpu_s); ms=$(get "$c" peak_rss_mib)
    for b in ${BACKENDS:-superlu cholmod}; do
        p=$("$python" "$here/scipy_eigsh.py" "$tmp" $((k + 1)) "$runs" "$b")
        echo "# scipy+$b: $p" >&2
        tp=$(get "$p" median_s); cp=$(get "$p" cpu_s); mp=$(get "$p" peak_rss_mib)
        printf '%-8s %-8s %9s %9s %7.2f %9s %9s %7.2f %8s %8s\n' "$n" "$b" "$ts" "$tp" \
            "$(echo "$tp / $ts" | bc -l)" "$cs" "$cp" "$(echo "$cp / $cs" | bc -l)" "$ms" "$mp"
    done
done
