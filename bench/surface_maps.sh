#!/bin/sh
# Map-quality experiments of issue 6 (README "Surface maps, sulci and
# viewable outputs"): the paper's direct map (d_n optimal signs, nearest
# point in the embedding) and its ZoomOut refinement, evaluated by the
# Kim-Lipman-Funkhouser protocol. Usage:
#   bench/surface_maps.sh BUILD_DIR DATA_DIR OUT_DIR [SET...]
# SETs: r5k tosca fsavg conte5k conte32k (default: all). One JSON line per
# (pair, method) goes to OUT_DIR/results.jsonl.
set -eu
. "$(dirname "$0")/lib.sh"
bench_help "$0" "$@"
if [ $# -lt 3 ]; then
    echo "usage: bench/surface_maps.sh BUILD_DIR DATA_DIR OUT_DIR [SET...] (see --help)" >&2
    exit 2
fi
B=$1/clients/specl2
bench_need "$B"
D=$2
O=$3
shift 3
SETS=${*:-r5k tosca fsavg conte5k conte32k}
mkdir -p "$O"
export OPENBLAS_NUM_THREADS=1
N=30      # embedding dimension of the direct map (the paper's d_30)
K1=80     # ZoomOut: k = 20, 25, ..., 80

spec() { # mesh -> spectrum file with K1 eigenpairs
    s="$O/$(echo "$1" | tr '/' '_').spec"
    [ -f "$s" ] || "$B" eigen "$D/$1" -k $K1 -o "$s" >/dev/null
    echo "$s"
}

# pair NAME SRC TGT TRUTH SYM(or -) SAMPLES K1
pair() {
    name=$1; src=$2; tgt=$3; truth=$4; sym=$5; samples=$6; k1=$7
    # already measured (a re-run continues where it stopped)
    if [ -f "$O/results.jsonl" ] && grep -q "\"pair\":\"$name\",\"method\":\"zoomout\"" "$O/results.jsonl"; then
        return 0
    fi
    sa=$(spec "$src"); sb=$(spec "$tgt")
    m="$O/$name.map.csv"; z="$O/$name.zoomout.csv"
    t0=$(date +%s.%N)
    "$B" map "$sa" "$sb" -n $N -o "$m" 2>>"$O/log.txt"
    t1=$(date +%s.%N)
    "$B" refine-map "$m" "$sa" "$sb" --k0 20 --k1 $k1 --step 5 -o "$z" 2>>"$O/log.txt"
    t2=$(date +%s.%N)
    symopt=""
    [ "$sym" = - ] || symopt="--symmetry $sym"
    for meth in direct zoomout; do
        f=$m; [ $meth = zoomout ] && f=$z
        "$B" evaluate-map "$f" "$D/$tgt" --truth "$truth" $symopt --samples "$samples" --json |
            jq -c --arg p "$name" --arg m $meth --arg tm "$(echo "$t1 - $t0" | bc)" \
               --arg tz "$(echo "$t2 - $t1" | bc)" \
               '{pair:$p, method:$m, pairs, mean, mean_sym, within025:.curve[25],
                 within025_sym:(.curve_sym[25] // null), map_s:($tm|tonumber),
                 refine_s:($tz|tonumber), curve, curve_sym}' | tee -a "$O/results.jsonl"
    done
}

for set in $SETS; do
case $set in
r5k)
    C=$D/tosca_r5k/corres
    for p in cat0:cat1 centaur0:centaur1 david0:david1 dog0:dog1 horse0:horse5 \
             michael0:michael1 victoria0:victoria1 wolf0:wolf1; do
        a=${p%:*}; b=${p#*:}
        pair "r5k_${a}_$b" "tosca_r5k/$a.off" "tosca_r5k/$b.off" "$C/$a.vts:$C/$b.vts" \
             "$C/$a.vts:$C/$b.sym.vts" 100000 $K1
    done ;;
tosca)
    for p in wolf0:wolf1 centaur0:centaur1 horse0:horse5; do
        a=${p%:*}; b=${p#*:}; cls=$(echo "$a" | tr -d 0-9)
        pair "tosca_${a}_$b" "tosca/$a.off" "tosca/$b.off" identity \
             "$D/tosca/symmetry/$cls.sym0.txt" 2000 $K1
    done ;;
fsavg)
    pair fsavg5_lh_white_pial fsaverage5/lh.white.off fsaverage5/lh.pial.off identity - 2000 $K1 ;;
conte5k)
    pair conte69_5k_lh_rh conte69_5k/lh.midthickness.off conte69_5k/rh.midthickness.off \
         identity - 100000 $K1 ;;
conte32k)
    pair conte69_32k_lh_rh conte69_32k/lh.midthickness.off conte69_32k/rh.midthickness.off \
         identity - 2000 40 ;;
*)
    echo "surface_maps.sh: unknown set '$set'; the sets are r5k tosca fsavg conte5k conte32k" >&2
    exit 2 ;;
esac
done
