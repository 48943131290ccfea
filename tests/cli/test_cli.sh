#!/usr/bin/env bash
# CLI contract tests (TAP): exit codes, the one-line stderr error, JSON
# fields of info/eigen/distance, spectrum files read back, map CSV layout
# and the recovery of a vertex permutation.
# usage: test_cli.sh SPECL2_BINARY
set -u
. "$(dirname "$0")/../jq_strict.sh"
SPECL2=$1
DATA=${SL2_DATA_DIR:?}
TDATA=${SL2_TEST_DATA:?}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
n=0
failed=0
ok() { n=$((n+1)); if [ "$1" = 0 ]; then echo "ok $n - $2"; else echo "not ok $n - $2"; failed=$((failed+1)); fi; }
check() { local d=$1; shift; "$@" >/dev/null 2>&1; ok $? "$d"; }
# exit 2 and exactly the one line EXPECTED on stderr
want_err() { # EXPECTED DESCRIPTION COMMAND...
  local want=$1 what=$2; shift 2
  "$@" >/dev/null 2>"$T/err"; local rc=$?
  ok $([ $rc = 2 ] && [ "$(cat "$T/err")" = "$want" ] && echo 0 || echo 1) "$what: $(cat "$T/err")"
}

ICO=$TDATA/valid/icosphere_320.off
BOB=$DATA/classic/bob_small.off

# --- info
out=$("$SPECL2" info "$ICO" --json); rc=$?
ok $rc "info --json exits 0"
check "info: 162 vertices, 320 faces, genus 0, 1 component" \
  jq -e '.vertices == 162 and .faces == 320 and .genus == 0 and .components == 1 and .boundary_edges == 0 and (.warnings|length) == 0' <<<"$out"
# gzip: zeros after the data are padding (read), other bytes are refused with where they start
{ gzip -n -c "$ICO"; head -c 512 /dev/zero; } >"$T/pad.off.gz"
out=$("$SPECL2" info "$T/pad.off.gz" --json); rc=$?
ok $([ $rc = 0 ] && [ "$(jq -r .vertices <<<"$out")" = "$("$SPECL2" info "$ICO" --json | jq -r .vertices)" ] && echo 0 || echo 1) \
   "a gzip file padded with zeros reads as the mesh"
{ gzip -n -c "$ICO"; echo junk; } >"$T/junk.off.gz"
"$SPECL2" info "$T/junk.off.gz" >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q ': 5 bytes after the end of the gzip data are not gzip; the file is damaged, or something was appended to it$' "$T/err" && echo 0 || echo 1) \
   "a gzip file with bytes appended: exit 2, saying so ($(cat "$T/err"))"
out=$("$SPECL2" info "$DATA/classic/hemisphere.off" --json)
check "info: hemisphere has a boundary and a warning" jq -e '.boundary_edges == 32 and .boundary_loops == 1 and (.warnings|length) == 1' <<<"$out"

# --- bad input: exit 2, one line on stderr starting "specl2: "
printf 'OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n' > "$T/bad.off"
"$SPECL2" info "$T/bad.off" >"$T/out" 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && echo 0 || echo 1) "out-of-range index exits 2 (got $rc)"
ok $([ "$(wc -l <"$T/err")" = 1 ] && grep -q '^specl2: ' "$T/err" && echo 0 || echo 1) "one stderr line starting 'specl2: '"
ok $(grep -qF "face 0 uses vertex 7 but the mesh has 3 vertices" "$T/err" && echo 0 || echo 1) "message names face and vertex: $(cat "$T/err")"
printf 'OFF\n2000000000 1 0\n0 0 0\n' > "$T/liar.off"
"$SPECL2" info "$T/liar.off" >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && [ "$(cat "$T/err")" = "specl2: $T/liar.off: header claims 2000000000 vertices but the file holds only 6 bytes after the header" ] && echo 0 || echo 1) "lying header: exit 2, the place named once: $(cat "$T/err")"
"$SPECL2" info /nonexistent.off >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && echo 0 || echo 1) "missing file exits 2"
"$SPECL2" frobnicate >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q "^specl2: unknown command 'frobnicate'" "$T/err" && echo 0 || echo 1) "unknown command exits 2"
"$SPECL2" eigen "$ICO" >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q "needs -k K" "$T/err" && echo 0 || echo 1) "eigen without -k exits 2"
"$SPECL2" eigen "$ICO" -k 500 >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && [ "$(wc -l <"$T/err")" = 1 ] && echo 0 || echo 1) "k larger than the mesh allows exits 2 with one line: $(cat "$T/err")"
# a k whose ARPACK basis the process cannot hold (here under a 500 MB address-space limit: 10,242
# vertices x 7,203 Lanczos vectors = 0.6 GB) is bad input, one line, not an internal error
# (an AddressSanitizer build cannot start under that limit: it reserves terabytes of shadow)
if bash -c 'ulimit -v 500000 && exec "$0" --version' "$SPECL2" >/dev/null 2>&1; then
want_err "specl2: $DATA/analytic/icosphere_20480faces.off: k = 3000 on 10242 vertices needs 0.6 GB for ARPACK's 7203 Lanczos vectors, more than this machine can allocate; choose a smaller k" \
  "eigen with a k too large to allocate" bash -c 'ulimit -v 500000 && exec "$0" "$@"' "$SPECL2" eigen "$DATA/analytic/icosphere_20480faces.off" -k 3000
else
  n=$((n+1)); echo "ok $n # skip eigen with a k too large to allocate: this build of specl2 cannot start under ulimit -v 500000 (AddressSanitizer?)"
fi

# --- options: per-command help on stdout (exit 0); one line naming a bad option (exit 2)
"$SPECL2" distance --help >"$T/out" 2>"$T/err"; rc=$?
ok $([ $rc = 0 ] && head -1 "$T/out" | grep -q '^usage: specl2 distance A B' && [ ! -s "$T/err" ] && echo 0 || echo 1) "distance --help: usage on stdout, exit 0"
"$SPECL2" help --help >"$T/out" 2>"$T/err"; rc=$?
ok $([ $rc = 0 ] && head -1 "$T/out" | grep -q '^usage: specl2 COMMAND' && echo 0 || echo 1) "help --help: the usage, exit 0"
"$SPECL2" help map >"$T/out" 2>"$T/err"; rc=$?
ok $([ $rc = 0 ] && head -1 "$T/out" | grep -q '^usage: specl2 map A B' && ! grep -q '^usage: specl2 info' "$T/out" && grep -q -- '--largest-component' "$T/out" && echo 0 || echo 1) "help map: map's lines only, --largest-component among them"
"$SPECL2" distance --help | grep -q -- '--largest-component'
ok $? "distance --help names --largest-component"
want_err "specl2: map: --json belongs to \`specl2 distance\` (a map is a CSV; d_n is on stderr); see \`specl2 help\`" \
  "map --json refused" "$SPECL2" map "$ICO" "$ICO" -n 6 -o "$T/m.csv" --json
for bad in "--tol abc" "--tol -1" "--tol 0.5" "--sigma 1e300" "--sigma nan" "--sigma x"; do
  "$SPECL2" eigen "$ICO" -k 3 $bad >/dev/null 2>"$T/err"; rc=$?
  ok $([ $rc = 2 ] && [ "$(wc -l <"$T/err")" = 1 ] && grep -q "^specl2: eigen: ${bad%% *} needs" "$T/err" && echo 0 || echo 1) "eigen $bad: exit 2, one line: $(cat "$T/err")"
done
out=$("$SPECL2" eigen "$ICO" -k 3 --sigma -1 --tol 1e-12 --json); rc=$?
ok $([ $rc = 0 ] && jq -e '.max_residual < 1e-8' <<<"$out" >/dev/null && echo 0 || echo 1) "eigen --sigma -1 --tol 1e-12 solves"
"$SPECL2" remote nearest -h >"$T/out" 2>/dev/null; rc=$?
ok $([ $rc = 0 ] && grep -q '^usage: specl2 remote nearest' "$T/out" && ! grep -q '^usage: specl2 info' "$T/out" && echo 0 || echo 1) "remote -h: the remote lines only"
"$SPECL2" distance "$ICO" "$BOB" --frobnicate >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && [ "$(cat "$T/err")" = "specl2: distance: unknown option '--frobnicate'; see \`specl2 distance --help\`" ] && echo 0 || echo 1) "unknown long option: exit 2, one line: $(cat "$T/err")"
"$SPECL2" eigen "$ICO" -q -k 3 >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && [ "$(wc -l <"$T/err")" = 1 ] && grep -q "unknown option '-q'" "$T/err" && echo 0 || echo 1) "unknown short option named: $(cat "$T/err")"
"$SPECL2" eigen "$ICO" -k >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && [ "$(wc -l <"$T/err")" = 1 ] && grep -q "eigen: missing value for option '-k'" "$T/err" && echo 0 || echo 1) "missing value named: $(cat "$T/err")"
"$SPECL2" matrix "$ICO" "$BOB" --n0 >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q "matrix: missing value for option '--n0'" "$T/err" && echo 0 || echo 1) "missing value of a long option named: $(cat "$T/err")"
"$SPECL2" distance "$ICO" "$BOB" -n 6 --n0 7 >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q -- "--n0 7 is wider than the embedding, -n 6" "$T/err" && echo 0 || echo 1) "--n0 > -n refused (as the daemon does): $(cat "$T/err")"
"$SPECL2" matrix "$ICO" "$BOB" -n 6 --n0 7 >/dev/null 2>&1; rc=$?
ok $([ $rc = 2 ] && echo 0 || echo 1) "matrix: --n0 > -n refused"
"$SPECL2" distance "$ICO" "$TDATA/valid/cube_quads.off" >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q "cube_quads.off has 8 vertices, so at most 6 eigenfunctions beyond lambda_0 (vertices - 2), but -n 20 needs 20" "$T/err" && echo 0 || echo 1) "a mesh too small for -n: the message names -n: $(cat "$T/err")"
"$SPECL2" segment "$ICO" -o "$T/m.txt" --mu -1 >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q "segment: --mu needs a positive number" "$T/err" && echo 0 || echo 1) "segment --mu -1: the option named: $(cat "$T/err")"

# --- output that cannot be written is an error, and special files stay what they are
if [ -c /dev/full ]; then
    "$SPECL2" info "$ICO" --json >/dev/full 2>"$T/err"; rc=$?
    ok $([ $rc = 1 ] && grep -q "^specl2: writing the results to standard output failed: No space left on device" "$T/err" && echo 0 || echo 1) "results to a full stdout: exit 1 with a message: $(cat "$T/err")"
fi
# an output whose write fails (a file-size limit: any user may lower it;
# specl2 ignores SIGXFSZ, so the write fails instead of killing it) is
# not left half written, an older file of that name stays as it was, and
# the failure is one line, exit 1 (not bad input); each output is over 1 KB
echo "an older file" >"$T/keep.csv"
for cmd in "map $ICO $ICO -n 6 -o $T/keep.csv" "map $ICO $ICO -n 6 -o $T/new.csv" "export $ICO -o $T/new.ply"; do
  out=${cmd##* }
  bash -c "ulimit -f 1; \"$SPECL2\" $cmd" >/dev/null 2>"$T/err"; rc=$?
  ok $([ $rc = 1 ] && [ "$(cat "$T/err")" = "specl2: $out: cannot write: File too large" ] && echo 0 || echo 1) \
     "${cmd%% *} -o past a file-size limit: exit 1, one line: $(cat "$T/err")"
done
ok $([ "$(cat "$T/keep.csv")" = "an older file" ] && [ ! -e "$T/new.csv" ] && [ ! -e "$T/new.ply" ] &&
     [ -z "$(ls -A "$T" | grep specl2-)" ] && echo 0 || echo 1) "... the older file kept, no new or temporary file left"
# what may be replaced: a file of ours, writable, with one link; another
# user's file, or one read-only to us, is written in place or refused as
# fopen would (checked as nobody, when root can make this test run so)
ln "$T/keep.csv" "$T/keep_link.csv"
"$SPECL2" map "$ICO" "$ICO" -n 6 -o "$T/keep.csv" 2>/dev/null
ok $(cmp -s "$T/keep.csv" "$T/keep_link.csv" && head -1 "$T/keep.csv" | grep -q '^vertex,' && echo 0 || echo 1) \
   "a hard-linked output is written in place: both names see the new map"
P=$(mktemp -d)
chmod 777 "$P"
cp "$ICO" "$P/ico.off"
chmod 644 "$P/ico.off"
if [ "$(id -u)" = 0 ] && command -v setpriv >/dev/null &&
   setpriv --reuid=65534 --regid=65534 --clear-groups "$SPECL2" help >/dev/null 2>&1; then
  NB() { setpriv --reuid=65534 --regid=65534 --clear-groups "$@"; }
  echo root > "$P/ro.csv"; chmod 444 "$P/ro.csv"
  NB "$SPECL2" map "$P/ico.off" "$P/ico.off" -n 6 -o "$P/ro.csv" >/dev/null 2>"$T/err"; rc=$?
  ok $([ $rc = 2 ] && [ "$(cat "$P/ro.csv")" = root ] && [ "$(stat -c %U "$P/ro.csv")" = root ] && echo 0 || echo 1) \
     "as nobody, root's read-only file is refused and kept: $(cat "$T/err")"
  echo root > "$P/rw.csv"; chmod 666 "$P/rw.csv"
  NB "$SPECL2" map "$P/ico.off" "$P/ico.off" -n 6 -o "$P/rw.csv" >/dev/null 2>&1; rc=$?
  ok $([ $rc = 0 ] && head -1 "$P/rw.csv" | grep -q '^vertex,' && [ "$(stat -c '%U %a' "$P/rw.csv")" = "root 666" ] && echo 0 || echo 1) \
     "as nobody, root's writable file is written in place: owner and mode kept ($(stat -c '%U %a' "$P/rw.csv"))"
else
  ok 0 "# SKIP not root, no setpriv, or nobody cannot run $SPECL2 (a private folder): the other-owner cases"
  ok 0 "# SKIP (the same)"
fi
rm -rf "$P"
if [ -c /dev/full ]; then
    "$SPECL2" map "$ICO" "$ICO" -n 6 -o - >/dev/full 2>"$T/err"; rc=$?
    ok $([ $rc = 1 ] && [ "$(cat "$T/err")" = "specl2: standard output: cannot write: No space left on device" ] && echo 0 || echo 1) \
       "map -o - to a full stdout: exit 1, one line: $(cat "$T/err")"
fi
# an output that cannot be created is refused before the work, with the writer's own message
# (the second mesh does not exist: the output is checked first)
want_err "specl2: $T/no/m.csv: cannot create: No such file or directory" "map -o in a missing folder, before loading" \
  "$SPECL2" map "$ICO" "$T/missing.off" -n 6 -o "$T/no/m.csv"
mkdir "$T/m2.ba.csv"
want_err "specl2: $T/m2.ba.csv: cannot create: Is a directory" "map --both: the B -> A file too" \
  "$SPECL2" map "$ICO" "$T/missing.off" -n 6 -o "$T/m2.csv" --both
want_err "specl2: $T/no/e.sl2: cannot create $T/no/e.sl2: No such file or directory" "eigen -o in a missing folder, before the solve" \
  "$SPECL2" eigen "$T/missing.off" -k 3 -o "$T/no/e.sl2"
want_err "specl2: $T: cannot create $T: Is a directory" "eigen -o DIRECTORY" "$SPECL2" eigen "$ICO" -k 3 -o "$T"
# -o -: standard output, or refused where it cannot be (no file named '-' appears)
want_err "specl2: eigen: -o - would mix the binary spectrum file with the report on standard output; give a file name; see \`specl2 help\`" \
  "eigen -o - refused" "$SPECL2" eigen "$ICO" -k 3 -o -
want_err "specl2: map: --both writes B -> A to a second file beside MAP.csv; with -o - (standard output) there is none: give -o MAP.csv; see \`specl2 help\`" \
  "map -o - --both refused" "$SPECL2" map "$ICO" "$ICO" -n 6 -o - --both
(S=$(realpath "$SPECL2"); cd "$T" && "$S" map "$ICO" "$ICO" -n 6 -o - 2>/dev/null >"$T/stdout.csv"); rc=$?
ok $([ $rc = 0 ] && [ "$(head -1 "$T/stdout.csv")" = "vertex,triangle,w0,w1,w2,nearest_vertex" ] && [ "$(wc -l <"$T/stdout.csv")" = 163 ] && [ ! -e "$T/-" ] && echo 0 || echo 1) "map -o -: the CSV on stdout, no file '-'"
# -o onto a symlink or a FIFO writes through it (a rename used to replace
# the link itself; -o /dev/stdout replaced the /dev/stdout symlink of the
# machine with a file). Tried here inside $T, never on /dev.
: >"$T/target.sl2"
ln -s "$T/target.sl2" "$T/link.sl2"
"$SPECL2" eigen "$ICO" -k 3 -o "$T/link.sl2" >/dev/null 2>&1
ok $([ $? = 0 ] && [ -L "$T/link.sl2" ] && head -c 7 "$T/target.sl2" | grep -q SL2SPEC && echo 0 || echo 1) "eigen -o SYMLINK: written to its target, the link kept"
mkfifo "$T/fifo"
timeout 30 head -c 7 "$T/fifo" >"$T/fifo_head" &
"$SPECL2" eigen "$ICO" -k 3 -o "$T/fifo" >/dev/null 2>&1
wait
ok $([ -p "$T/fifo" ] && [ "$(cat "$T/fifo_head")" = SL2SPEC ] && echo 0 || echo 1) "eigen -o FIFO: the spectrum through the pipe, the FIFO kept"

# --- eigen
out=$("$SPECL2" eigen "$ICO" -k 8 --json -o "$T/ico.sl2"); rc=$?
ok $rc "eigen --json -o exits 0"
check "eigen: 9 eigenvalues, lambda_0 ~ 0, l=1 and l=2 clusters near 8 pi and 24 pi" \
  jq -e '(.eigenvalues|length) == 9 and (.eigenvalues[0]|fabs) < 1e-8 and ((.eigenvalues[1] - 25.13)|fabs) < 0.5 and ((.eigenvalues[8] - 75.4)|fabs) < 3 and (.timings.total_s >= 0) and .max_residual < 1e-8' <<<"$out"
check "spectrum file written" test -s "$T/ico.sl2"
"$SPECL2" info "$T/ico.sl2" --json >"$T/info_sl2.json"
ok $? "info reads a spectrum file"
check "info of a spectrum file: format spectrum, its mesh and its stored eigenvalues, bit for bit" \
  jq -e --argjson e "$out" '.format == "spectrum" and .vertices == 162 and .spectrum.eigenpairs == ($e.eigenvalues | length) + ($e.cluster_extra | length) and .spectrum.eigenvalues == ($e.eigenvalues + $e.cluster_extra)' "$T/info_sl2.json"
"$SPECL2" eigen "$T/ico.sl2" -k 8 --json >"$T/eig_sl2.json"
check "eigen of a spectrum file solves its mesh again: the same eigenvalues" \
  jq -e --argjson e "$out" '.eigenvalues == $e.eigenvalues' "$T/eig_sl2.json"

# a mesh too small for ARPACK: all eigenpairs by the dense solver, which certifies completeness
printf 'OFF\n4 4 0\n1 1 1\n1 -1 -1\n-1 1 -1\n-1 -1 1\n3 0 1 2\n3 0 3 1\n3 0 2 3\n3 1 3 2\n' > "$T/rtet.off"
out=$("$SPECL2" eigen "$T/rtet.off" -k 1 --json)
check "eigen of a tetrahedron (dense): inertia null, completeness dense, all 4 pairs" \
  jq -e '.inertia == null and .completeness == "dense" and (.eigenvalues + .cluster_extra | length) == 4' <<<"$out"
"$SPECL2" eigen "$T/rtet.off" -k 1 >"$T/out"
ok $(grep -qx '# complete: all 4 eigenpairs of the 4 x 4 pencil, computed by a dense solver (LAPACK dsygvd); no inertia check is needed' "$T/out" && ! grep -q -- '-1 eigenvalues' "$T/out" && echo 0 || echo 1) "eigen text: what certifies the dense result: $(grep '^# [cv]' "$T/out")"
check "eigen of a larger mesh: completeness by inertia" jq -e '.completeness == "inertia" and .inertia.below_tau >= 9' <<<"$("$SPECL2" eigen "$ICO" -k 8 --json)"

# --- distance: mesh vs its rotated, scaled, translated, permuted copy
python3 - "$BOB" "$T/bob_moved.off" "$T/perm.txt" <<'PY'
import sys, math, random
src, dst, permf = sys.argv[1:4]
L = [l for l in open(src) if l.strip() and not l.startswith('#')]
assert L[0].strip() == 'OFF'
nv, nf = map(int, L[1].split()[:2])
V = [list(map(float, l.split()[:3])) for l in L[2:2+nv]]
F = [list(map(int, l.split()[1:4])) for l in L[2+nv:2+nv+nf]]
random.seed(7)
perm = list(range(nv)); random.shuffle(perm)       # new index of old vertex i is perm[i]
a, b = 0.7, -1.3
Rz = [[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]]
Rx = [[1, 0, 0], [0, math.cos(b), -math.sin(b)], [0, math.sin(b), math.cos(b)]]
def mul(M, v): return [sum(M[i][j]*v[j] for j in range(3)) for i in range(3)]
W = [None]*nv
for i, v in enumerate(V):
    w = mul(Rx, mul(Rz, v))
    W[perm[i]] = [3.5*w[0] + 10, 3.5*w[1] - 4, 3.5*w[2] + 1]
with open(dst, 'w') as f:
    f.write('OFF\n%d %d 0\n' % (nv, nf))
    for w in W: f.write('%.17g %.17g %.17g\n' % tuple(w))
    for t in F: f.write('3 %d %d %d\n' % tuple(perm[x] for x in t))
with open(permf, 'w') as f:
    for i in range(nv): f.write('%d\n' % perm[i])
PY
out=$("$SPECL2" distance "$BOB" "$T/bob_moved.off" -n 12 --json); rc=$?
ok $rc "distance --json exits 0"
check "distance fields present" jq -e 'has("distance") and has("signs") and has("ab") and has("ba") and (.timings|has("search_s")) and (.signs|length) == 12' <<<"$out"
check "moved copy at distance < 1e-8 (FBS): $(jq -c .distance <<<"$out")" jq -e '.distance < 1e-8' <<<"$out"
out=$("$SPECL2" distance "$BOB" "$T/bob_moved.off" -n 8 --exhaustive --json)
check "moved copy at distance < 1e-8 (exhaustive): $(jq -c .distance <<<"$out")" jq -e '.distance < 1e-8 and .method == "exhaustive"' <<<"$out"

# spectrum files are read back by distance and give the same numbers as meshes
"$SPECL2" eigen "$BOB" -k 12 -o "$T/bob.sl2" >/dev/null
"$SPECL2" eigen "$DATA/classic/sphere_small.off" -k 12 -o "$T/sph.sl2" >/dev/null
d1=$("$SPECL2" distance "$T/bob.sl2" "$T/sph.sl2" -n 12 --json | jq .distance)
# the mass matrix a spectrum file was solved with: info says it, and a pair
# that mixes the two is warned about (a different number, not an error)
"$SPECL2" eigen "$BOB" -k 12 --lumped -o "$T/bobL.sl2" >/dev/null
check "info: a lumped spectrum file says lumped_mass true" jq -e '.spectrum.lumped_mass == true' <<<"$("$SPECL2" info "$T/bobL.sl2" --json)"
check "info: a consistent one false" jq -e '.spectrum.lumped_mass == false' <<<"$("$SPECL2" info "$T/bob.sl2" --json)"
"$SPECL2" distance "$T/bobL.sl2" "$T/sph.sl2" -n 12 >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 0 ] && [ "$(cat "$T/err")" = "specl2: warning: $T/bobL.sl2 holds the eigen-system of the lumped mass matrix and $T/sph.sl2 of the consistent one; their distance mixes two discretisations (make both with or both without \`eigen --lumped\`)" ] && echo 0 || echo 1) \
   "distance of a lumped and a consistent spectrum: exit 0 with a warning: $(cat "$T/err")"
"$SPECL2" distance "$T/bob.sl2" "$T/sph.sl2" -n 12 >/dev/null 2>"$T/err"
ok $([ ! -s "$T/err" ] && echo 0 || echo 1) "two consistent spectra: no warning"
"$SPECL2" matrix "$T/bobL.sl2" "$T/sph.sl2" "$T/bob.sl2" -n 4 >/dev/null 2>"$T/err"
ok $([ "$(grep -c 'mixes two discretisations' "$T/err")" = 1 ] && echo 0 || echo 1) "matrix over a mixed set: one warning"
d2=$("$SPECL2" distance "$BOB" "$DATA/classic/sphere_small.off" -n 12 --json | jq .distance)
ok $([ -n "$d1" ] && [ "$d1" = "$d2" ] && echo 0 || echo 1) "spectrum files and meshes give the same distance ($d1 vs $d2)"
d3=$("$SPECL2" distance "$T/sph.sl2" "$T/bob.sl2" -n 12 --json | jq .distance)
ok $(python3 -c "import sys; a,b=float('$d1'),float('$d3'); sys.exit(0 if abs(a-b) <= 1e-12*max(1,abs(a)) else 1)" && echo 0 || echo 1) "d(A,B) = d(B,A) ($d1, $d3)"
"$SPECL2" distance "$T/ico.sl2" "$T/bob.sl2" -n 12 >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q "holds 8 eigenpairs beyond lambda_0 but -n 12 needs 12" "$T/err" && echo 0 || echo 1) "too few stored eigenpairs is a clear error"

# --cutoff: at or above the value the same answer to the last digit; below it
# a certified lower bound in (cutoff, value] and no signs
full=$("$SPECL2" distance "$T/bob.sl2" "$T/sph.sl2" -n 12 --json)
above=$(jq '.distance * 1.5' <<<"$full"); below=$(jq '.distance * 0.5' <<<"$full")
hi=$("$SPECL2" distance "$T/bob.sl2" "$T/sph.sl2" -n 12 --json --cutoff "$above")
check "--cutoff above the value: same distance, signs, ab, ba" jq -e --argjson f "$full" '.distance == $f.distance and .signs == $f.signs and .ab == $f.ab and .ba == $f.ba and .above_cutoff == false' <<<"$hi"
lo=$("$SPECL2" distance "$T/bob.sl2" "$T/sph.sl2" -n 12 --json --cutoff "$below")
check "--cutoff below the value: above_cutoff, bound in (cutoff, value], no signs ($(jq -c '[.distance, .cutoff]' <<<"$lo"))" jq -e --argjson f "$full" '.above_cutoff == true and .distance > .cutoff and .distance <= $f.distance and .signs == null and .ab == null' <<<"$lo"
# a cutoff 1e-15 below the value (inside the proof's margin): whether proven or computed
# in full, the answer says it is above the cutoff
tight=$(jq -r '.distance * (1 - 1e-15)' <<<"$full")
ti=$("$SPECL2" distance "$T/bob.sl2" "$T/sph.sl2" -n 12 --json --cutoff "$tight")
check "--cutoff just below the value: above_cutoff true ($(jq -c '[.distance, .cutoff, .above_cutoff]' <<<"$ti"))" jq -e '.above_cutoff == true and .distance > .cutoff' <<<"$ti"
"$SPECL2" distance "$T/bob.sl2" "$T/sph.sl2" -n 12 --cutoff "$below" >"$T/out"
ok $(grep -q "^d_12(.*) > .*: certified lower bound" "$T/out" && echo 0 || echo 1) "--cutoff text answer says > cutoff"
"$SPECL2" distance "$T/bob.sl2" "$T/sph.sl2" --cutoff nan 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q "cutoff needs a number" "$T/err" && echo 0 || echo 1) "--cutoff nan is a usage error (exit 2)"
# a negative cutoff is below every distance: it answered 'distance 0, above_cutoff'
want_err "specl2: distance: --cutoff needs a number >= 0 (the distance to decide against; every distance is >= 0), not '-1'; see \`specl2 help\`" \
  "--cutoff -1 refused" "$SPECL2" distance "$T/bob.sl2" "$T/sph.sl2" --cutoff -1 --json
# --threads: one range (0 = the CPU count) and one message for every command,
# naming the option as typed
for cmd in distance map nearest matrix evaluate-map sulci; do
  "$SPECL2" $cmd --threads 2000 >/dev/null 2>"$T/err"; rc=$?
  ok $([ $rc = 2 ] && [ "$(cat "$T/err")" = "specl2: $cmd: --threads needs an integer between 0 (the CPU count) and 1024, not '2000'; see \`specl2 help\`" ] && echo 0 || echo 1) \
     "$cmd --threads 2000 refused: $(cat "$T/err")"
done
want_err "specl2: matrix: --jobs needs an integer between 0 (the CPU count) and 1024, not '-1'; see \`specl2 help\`" \
  "matrix --jobs -1 names --jobs" "$SPECL2" matrix "$T/bob.sl2" "$T/sph.sl2" --jobs -1
"$SPECL2" map "$T/bob.sl2" "$T/sph.sl2" -n 12 -o "$T/m.csv" --cutoff 1 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q "cutoff belongs to" "$T/err" && echo 0 || echo 1) "map refuses --cutoff (exit 2)"

# --- map recovers the permutation
"$SPECL2" map "$BOB" "$T/bob_moved.off" -n 12 -o "$T/map.csv" --both 2>/dev/null; rc=$?
ok $rc "map exits 0"
ok $([ "$(head -1 "$T/map.csv")" = "vertex,triangle,w0,w1,w2,nearest_vertex" ] && echo 0 || echo 1) "map CSV header"
ok $([ "$(($(wc -l <"$T/map.csv") - 1))" = "$(sed -n 2p "$BOB" | cut -d' ' -f1)" ] && echo 0 || echo 1) "one row per vertex of A"
wrong=$(tail -n +2 "$T/map.csv" | cut -d, -f6 | paste -d' ' - "$T/perm.txt" | awk '$1 != $2' | wc -l)
ok $([ "$wrong" = 0 ] && echo 0 || echo 1) "map recovers the vertex permutation ($wrong wrong)"
ok $([ -s "$T/map.ba.csv" ] && echo 0 || echo 1) "--both writes MAP.ba.csv"

# --- --drop-degenerate: the icosphere with a zero-area face (face 0: a
# vertex on an edge's line) and, as face 1, its first face again (so its
# own first face, now face 2, is the repeat that goes)
python3 - "$ICO" "$T/ico_degen.off" "$T/ab" <<'PY'
import sys
L = open(sys.argv[1]).read().split('\n')
nv, nf = map(int, L[1].split()[:2])
a, b, c = map(int, L[2 + nv].split()[1:4])
pa = list(map(float, L[2 + a].split())); pb = list(map(float, L[2 + b].split()))
far = ' '.join(repr(2 * x - y) for x, y in zip(pb, pa))
out = ['OFF', '%d %d 0' % (nv + 1, nf + 2)] + L[2:2 + nv] + [far] + \
      ['3 %d %d %d' % (a, b, nv), '3 %d %d %d' % (c, a, b)] + L[2 + nv:2 + nv + nf]
open(sys.argv[2], 'w').write('\n'.join(out) + '\n')
open(sys.argv[3], 'w').write('%d, %d, %d' % (a, b, nv))
PY
want_err "specl2: $T/ico_degen.off: face 0 has zero area (vertices $(cat "$T/ab") are collinear or coincide); remove it or fix the coordinates, or drop such faces (--drop-degenerate)" \
  "a zero-area face is an error naming the option" "$SPECL2" info "$T/ico_degen.off"
out=$("$SPECL2" info "$T/ico_degen.off" --drop-degenerate --json); rc=$?
ok $rc "info --drop-degenerate exits 0"
check "... the icosphere is left, with a warning naming what was dropped" \
  jq -e '.faces == 320 and .vertices == 162 and .genus == 0 and (.warnings[0] == "dropped 2 faces (first: face 0): 1 with a repeated vertex or zero area, 1 repeating an earlier face")' <<<"$out"
"$SPECL2" eigen "$T/ico_degen.off" --drop-degenerate -k 8 -o "$T/degen.sl2" >/dev/null 2>&1
ok $? "eigen --drop-degenerate writes a spectrum file"
# the surface mapped to itself: every vertex lands on itself, so the face
# a row names, read in the input file by its number, must hold the vertex
# (a spectrum file numbered the kept triangles 0, 1, 2, ..., 2 off here)
"$SPECL2" map "$T/degen.sl2" "$T/degen.sl2" -n 6 -o "$T/m_sl2.csv" 2>/dev/null
ok $? "map the spectrum file to itself"
bad=$(python3 - "$T/ico_degen.off" "$T/m_sl2.csv" <<'PY'
import csv, sys
L = open(sys.argv[1]).read().split('\n')
nv, nf = map(int, L[1].split()[:2])
faces = [set(map(int, L[2 + nv + f].split()[1:4])) for f in range(nf)]
rows = list(csv.DictReader(open(sys.argv[2])))
# every input vertex has its row, and the used ones a triangle (an empty or
# short map must not count as 0 wrong)
if len(rows) != nv or sum(1 for r in rows if r['triangle']) == 0:
    print('rows=%d of %d' % (len(rows), nv))
else:
    print(sum(1 for r in rows if r['triangle'] and (int(r['triangle']) in (0, 2) or int(r['vertex']) not in faces[int(r['triangle'])])))
PY
)
ok $([ "$bad" = 0 ] && echo 0 || echo 1) "every row names, by its input number, a kept face holding its vertex ($bad wrong)"

echo "1..$n"
[ $failed = 0 ]
