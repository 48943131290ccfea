#!/usr/bin/env bash
# bench/classify.sh: the README's classification figures (issue 5), offline.
#
# usage: bench/classify.sh [--build DIR] [--out DIR] [--set tosca|tosca24|tosca8|tosca5|subcortical]
#                          [--methods "l2 shapedna shapedna-inv"] [-n 20] [--n0 4]
#
# 1. spectrum files (k = n) of every shape, once (`specl2 eigen -o`), in $SPEC_DIR/SET
#    (default BUILD/classify-spec);
# 2. the labelled distance matrix per method (`specl2 matrix`, pairs in parallel),
#    with the evaluation, the confusion matrix and the wall/cpu time;
# 3. classical MDS and the labelled scatter plot (`specl2 mds --svg`).
# Files go to --out (created if missing), by default bench/results: the committed
# figures are then replaced, so `git diff bench/results` shows what changed; give
# another --out to keep them.
# Sets: tosca = ../shared/data/tosca_r5k (76 shapes, label = name without digits);
#       tosca24 = the first three poses of each of its 8 classes (by pose number);
#       tosca8 = cat0 cat1 dog0 dog1 horse0 horse5 wolf0 wolf1 of it; tosca5 = cat0 cat1 dog0 dog1 horse0;
#       subcortical = bench/results/subcortical_labels.csv (15 ENIGMA/shanapy structures).
set -eu
HERE=$(cd "$(dirname "$0")/.." && pwd)
BUILD=$HERE/build
OUT=$HERE/bench/results
SET=tosca
METHODS="l2 shapedna shapedna-inv"
N=20
N0=4
case "${1:-}" in -h|--help) sed -n '2,/^[^#]/{/^#/s/^# \{0,1\}//p}' "$0"; exit 0 ;; esac
while [ $# -gt 0 ]; do
    case $1 in --build|--out|--set|--methods|-n|--n0)
        [ $# -ge 2 ] || { echo "bench/classify.sh: $1 needs a value" >&2; exit 2; } ;;
    esac
    case $1 in
        --build) BUILD=$2; shift 2 ;;
        --out) OUT=$2; shift 2 ;;
        --set) SET=$2; shift 2 ;;
        --methods) METHODS=$2; shift 2 ;;
        -n) N=$2; shift 2 ;;
        --n0) N0=$2; shift 2 ;;
        *) echo "bench/classify.sh: unknown argument '$1'" >&2; exit 2 ;;
    esac
done
SPECL2=$BUILD/clients/specl2
[ -x "$SPECL2" ] || { echo "bench/classify.sh: $SPECL2 not found; build first (meson setup build-rel -Dbuildtype=release && ninja -C build-rel, then --build build-rel)" >&2; exit 2; }
mkdir -p "$OUT"
DATA=${SL2_DATA_DIR:-$HERE/../shared/data}
export OPENBLAS_NUM_THREADS=1
SPEC=${SPEC_DIR:-$BUILD/classify-spec}/$SET
mkdir -p "$SPEC"
case $SET in
    tosca|tosca24|tosca8|tosca5)
        if [ "$SET" = tosca ]; then FILES=("$DATA"/tosca_r5k/*.off)
        elif [ "$SET" = tosca24 ]; then FILES=()
            for c in cat centaur david dog horse michael victoria wolf; do
                while read -r f; do FILES+=("$f"); done < <(ls "$DATA"/tosca_r5k/$c[0-9]*.off | sort -V | head -3)
            done
        elif [ "$SET" = tosca8 ]; then FILES=(); for s in cat0 cat1 dog0 dog1 horse0 horse5 wolf0 wolf1; do FILES+=("$DATA/tosca_r5k/$s.off"); done
        else FILES=(); for s in cat0 cat1 dog0 dog1 horse0; do FILES+=("$DATA/tosca_r5k/$s.off"); done; fi
        LABELS=(--labels-from prefix)
        EOPT=() ;;
    subcortical)
        FILES=()
        while IFS=, read -r f l; do [ "$f" = file ] || FILES+=("$DATA/subcortical/$f"); done <"$HERE/bench/results/subcortical_labels.csv"
        LABELS=(--labels "$HERE/bench/results/subcortical_labels.csv")
        EOPT=(--largest-component) ;;
    *) echo "bench/classify.sh: unknown set '$SET'" >&2; exit 2 ;;
esac
SPECS=()
t0=$(date +%s)
for f in "${FILES[@]}"; do
    b=$(basename "$f" .off)
    [ -f "$SPEC/$b.spec" ] || "$SPECL2" eigen "${EOPT[@]+"${EOPT[@]}"}" "$f" -k "$N" -o "$SPEC/$b.spec" >/dev/null
    SPECS+=("$SPEC/$b.spec")
done
echo "# $SET: ${#SPECS[@]} spectrum files (k = $N) in $(( $(date +%s) - t0 )) s"
for m in $METHODS; do
    base=$OUT/${SET}_$m
    what="n = $N"
    [ "$m" = l2 ] && what="d_$N, n0 = $N0"
    "$SPECL2" matrix "${SPECS[@]}" --method "$m" -n "$N" --n0 "$N0" "${LABELS[@]}" \
        -o "$base.csv" --confusion "${base}_confusion.csv" | tee "$base.txt"
    "$SPECL2" mds "$base.csv" --svg "${base}_mds.svg" -o "${base}_mds.csv" \
        --title "$SET (${#SPECS[@]} shapes): classical MDS of $m ($what)"
done
