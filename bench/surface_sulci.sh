#!/bin/sh
# Sulci identification experiment of issue 6 (README): Conte69 lh is the
# template, its Chan-Vese sulcal regions (>= MINREG of the area) numbered by
# size are the template sulci; they are transferred to rh in the optimal
# embedding (d_20) and compared with the truth by fs_LR vertex index (lh
# vertex i <-> rh vertex i). Invariance: rh rotated, scaled, translated and
# vertex-re-ordered gives the same labels. Usage:
#   bench/surface_sulci.sh BUILD_DIR DATA_DIR OUT_DIR [conte69_32k|conte69_5k]
set -eu
. "$(dirname "$0")/lib.sh"
bench_help "$0" "$@"
if [ $# -lt 3 ]; then
    echo "usage: bench/surface_sulci.sh BUILD_DIR DATA_DIR OUT_DIR [conte69_32k|conte69_5k] (see --help)" >&2
    exit 2
fi
B=$1/clients/specl2
bench_need "$B"
D=$2
O=$3
S=${4:-conte69_32k}
MU=100
MINREG=0.002
mkdir -p "$O"
export OPENBLAS_NUM_THREADS=1
PY=/usr/bin/python3
"$B" segment "$D/$S/lh.midthickness.off" --mu $MU --min-region $MINREG \
    -o "$O/lh.mask.txt" --regions "$O/lh.sulci.txt"
for h in lh rh; do
    [ -f "$O/$h.spec" ] || "$B" eigen "$D/$S/$h.midthickness.off" -k 20 -o "$O/$h.spec" >/dev/null
done
"$B" sulci --template "$O/lh.spec" --labels "$O/lh.sulci.txt" "$O/rh.spec" -n 20 \
    --mu $MU --min-region $MINREG -o "$O/rh.sulci.txt" --truth "$O/lh.sulci.txt" --json \
    > "$O/lh_to_rh.json"
jq -c '{experiment:"lh->rh", mean_dice, regions, labelled, distance, search_s}' "$O/lh_to_rh.json"
# the moved copy of rh and the labels it should get (rh's, re-ordered)
$PY - "$D/$S/rh.midthickness.off" "$O/rh.sulci.txt" "$O/rh_moved.off" "$O/rh_moved.truth.txt" <<'PYEOF'
import sys, numpy as np
src, lab, out, tru = sys.argv[1:5]
L = open(src).read().split()
nv, nf = int(L[1]), int(L[2])
V = np.array(L[4:4 + 3 * nv], float).reshape(nv, 3)
F = np.array(L[4 + 3 * nv:4 + 3 * nv + 4 * nf], int).reshape(nf, 4)[:, 1:]
rng = np.random.default_rng(6)
Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
if np.linalg.det(Q) < 0:
    Q[:, 0] = -Q[:, 0]
perm = rng.permutation(nv)            # new index of old vertex i
W = np.empty_like(V)
W[perm] = 2.5 * V @ Q.T + np.array([10.0, -3.0, 7.0])
G = perm[F]
with open(out, "w") as f:
    f.write("OFF\n%d %d 0\n" % (nv, nf))
    np.savetxt(f, W, fmt="%.9g")
    np.savetxt(f, np.hstack([3 * np.ones((nf, 1), int), G]), fmt="%d")
l = np.loadtxt(lab, dtype=int)
t = np.empty_like(l)
t[perm] = l
np.savetxt(tru, t, fmt="%d")
PYEOF
"$B" sulci --template "$O/lh.spec" --labels "$O/lh.sulci.txt" "$O/rh_moved.off" -n 20 \
    --mu $MU --min-region $MINREG -o "$O/rh_moved.sulci.txt" --truth "$O/rh_moved.truth.txt" \
    --json > "$O/invariance.json"
jq -c '{experiment:"invariance (rh moved vs rh)", mean_dice, regions, labelled, distance}' \
    "$O/invariance.json"
