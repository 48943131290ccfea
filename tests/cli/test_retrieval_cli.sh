#!/usr/bin/env bash
# CLI tests (TAP) for specl2 matrix, nearest, mds and evaluate.
# Truth: `specl2 distance` for matrix entries and nearest rankings, eigenvalues from `specl2 eigen
# --json` for ShapeDNA, a hand-computed ranking for evaluate, and pairwise
# distances of a planar point set for mds.
# usage: test_retrieval_cli.sh SPECL2_BINARY
set -u
. "$(dirname "$0")/../jq_strict.sh"
SPECL2=$1
TDATA=${SL2_TEST_DATA:?}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
n=0
failed=0
ok() { n=$((n+1)); if [ "$1" = 0 ]; then echo "ok $n - $2"; else echo "not ok $n - $2"; failed=$((failed+1)); fi; }
check() { local d=$1; shift; if "$@" >/dev/null 2>&1; then ok 0 "$d"; else ok 1 "$d"; fi; }

# four ellipsoids (distinct axes), two classes, in class folders
ICO=$TDATA/valid/icosphere_320.off
ell() { mkdir -p "$T/$1"; awk -v a="$3" -v b="$4" -v c="$5" 'NR==1{print;next} NR==2{print;nv=$1;next}
        NR-2<=nv{printf "%.12g %.12g %.12g\n",$1*a,$2*b,$3*c;next}{print}' "$ICO" >"$T/$1/$2.off"; }
ell egg e1 1 1.4 2.0
ell egg e2 1 1.45 2.05
ell cigar c1 1 1.3 4.0
ell cigar c2 1 1.35 4.1

# ---- matrix
"$SPECL2" matrix "$ICO" "$T/missing.off" -n 6 -o "$T/no/m.csv" >/dev/null 2>"$T/err"; rc=$?
check "matrix -o in a missing folder: refused before any shape is loaded: $(cat "$T/err")" \
    test $rc = 2 -a "$(cat "$T/err")" = "specl2: $T/no/m.csv: cannot create: No such file or directory"
"$SPECL2" matrix "$ICO" "$ICO" -n 6 -o "$T/m0.csv" --confusion "$T/c0.csv" >/dev/null 2>"$T/err"; rc=$?
check "matrix --confusion without labels refused (no evaluation would write it): $(cat "$T/err")" \
    test $rc = 2 -a "$(cat "$T/err")" = "specl2: matrix: --confusion needs labels to evaluate against (--labels CSV or --labels-from prefix|dir); see \`specl2 help\`"
"$SPECL2" matrix "$ICO" "$ICO" -n 6 --labels-from dir --confusion "$T/c0.csv" >/dev/null 2>"$T/err"; rc=$?
check "matrix --confusion without -o or --json refused: $(cat "$T/err")" \
    test $rc = 2 -a "$(cat "$T/err")" = "specl2: matrix: --confusion comes with the evaluation, which needs -o MATRIX.csv or --json; see \`specl2 help\`"
printf 'e1.off,egg\n' >"$T/lab1.csv"
"$SPECL2" matrix "$T"/egg/e1.off "$T"/egg/e2.off -n 6 --labels "$T/lab1.csv" -o "$T/m1.csv" --confusion "$T/c1.csv" >/dev/null 2>"$T/err"; rc=$?
check "matrix --labels leaving a shape out: exit 2 before the work, no files: $(cat "$T/err")" \
    test $rc = 2 -a ! -e "$T/m1.csv" -a ! -e "$T/c1.csv"
printf 'e1.off,egg\ne2.off,\n' >"$T/lab2.csv"
"$SPECL2" matrix "$T"/egg/e1.off "$T"/egg/e2.off -n 6 --labels "$T/lab2.csv" -o "$T/m2.csv" --confusion "$T/c2.csv" >/dev/null 2>"$T/err"; rc=$?
check "matrix --confusion with an empty label: exit 2 before the work: $(cat "$T/err")" \
    test $rc = 2 -a ! -e "$T/m2.csv" -a "$(cat "$T/err")" = "specl2: matrix: --confusion needs a label for every shape, and $T/egg/e2.off has none (an empty label in the CSV)"
# ---- matrix
"$SPECL2" matrix "$T"/egg/e1.off "$T"/egg/e2.off "$T"/cigar/c1.off "$T"/cigar/c2.off -n 6 --n0 3 \
    --labels-from dir -o "$T/m.csv" >"$T/out" 2>"$T/err"
ok $? "matrix -o exits 0"
check "matrix.csv header: name,label,e1,e2,c1,c2" bash -c "head -1 '$T/m.csv' | grep -qx 'name,label,e1,e2,c1,c2'"
check "labels from the folders" bash -c "cut -d, -f2 '$T/m.csv' | tail -n +2 | tr '\n' ' ' | grep -qx 'egg egg cigar cigar '"
check "symmetric, zero diagonal" awk -F, 'NR>1{for(j=3;j<=NF;j++)d[NR-1,j-2]=$j;m=NR-1}
    END{for(i=1;i<=m;i++)for(j=1;j<=m;j++){if(i==j&&d[i,j]!=0)exit 1;if(d[i,j]!=d[j,i])exit 1}exit m!=4}' "$T/m.csv"
want=$("$SPECL2" distance "$T/egg/e1.off" "$T/cigar/c1.off" -n 6 --n0 3 --json | jq -r '.distance')
got=$(awk -F, 'NR==2{print $5}' "$T/m.csv")
check "matrix entry (e1,c1) = specl2 distance e1 c1 ($got vs $want)" \
    awk -v a="$got" -v b="$want" 'BEGIN{d=a-b;if(d<0)d=-d;exit !(d<=1e-12*b)}'
check "with -o and labels, prints the evaluation" grep -q '^accuracy: ' "$T/out"
# every shape's hierarchy built once (the default --index-mb) or by every
# pair (--index-mb 0): the same matrix, digit for digit
"$SPECL2" matrix "$T"/egg/e1.off "$T"/egg/e2.off "$T"/cigar/c1.off "$T"/cigar/c2.off -n 6 --n0 3 \
    --index-mb 0 -o "$T/m0.csv" >/dev/null 2>&1
"$SPECL2" matrix "$T"/egg/e1.off "$T"/egg/e2.off "$T"/cigar/c1.off "$T"/cigar/c2.off -n 6 \
    --exhaustive --index-mb 0 -o "$T/x0.csv" >/dev/null 2>&1
"$SPECL2" matrix "$T"/egg/e1.off "$T"/egg/e2.off "$T"/cigar/c1.off "$T"/cigar/c2.off -n 6 \
    --exhaustive -o "$T/x1.csv" >/dev/null 2>&1
check "matrix --index-mb 0 (no indexes) equals the default" cmp <(cut -d, -f1,3- "$T/m.csv") <(cut -d, -f1,3- "$T/m0.csv")
check "the same for --exhaustive" bash -c "test -s '$T/x0.csv' && cmp '$T/x0.csv' '$T/x1.csv'"
"$SPECL2" matrix "$T"/egg/e1.off "$T"/cigar/c1.off --index-mb -1 >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q 'index-mb needs an integer' "$T/err" && echo 0 || echo 1) "--index-mb -1: exit 2"
"$SPECL2" matrix "$T"/egg/e1.off "$T"/cigar/c1.off -n 6 --n0 3 --json >"$T/j" 2>/dev/null
check "matrix --json: names, matrix, timings" jq -e '.names == ["e1","c1"] and (.matrix|length) == 2 and .matrix[0][0] == 0 and .timings.total_s >= 0 and .method == "fbs"' "$T/j"

# ---- ShapeDNA against the eigenvalues
"$SPECL2" matrix "$T/egg/e1.off" "$T/cigar/c1.off" -n 5 --method shapedna --json >"$T/sd" 2>/dev/null
"$SPECL2" matrix "$T/egg/e1.off" "$T/cigar/c1.off" -n 5 --method shapedna-inv --json >"$T/sdi" 2>/dev/null
"$SPECL2" eigen "$T/egg/e1.off" -k 5 --json >"$T/ea"
"$SPECL2" eigen "$T/cigar/c1.off" -k 5 --json >"$T/eb"
check "ShapeDNA = sqrt(sum (la_i - lb_i)^2), i = 1..5" jq -e -n --slurpfile a "$T/ea" --slurpfile b "$T/eb" --slurpfile m "$T/sd" '
    ([range(1;6)] | map(($a[0].eigenvalues[.] - $b[0].eigenvalues[.]) | . * .) | add | sqrt) as $w
    | (($m[0].matrix[0][1] - $w) | fabs) <= 1e-9 * $w'
check "ShapeDNA 1/i = sqrt(sum ((la_i - lb_i)/i)^2)" jq -e -n --slurpfile a "$T/ea" --slurpfile b "$T/eb" --slurpfile m "$T/sdi" '
    ([range(1;6)] | map((($a[0].eigenvalues[.] - $b[0].eigenvalues[.]) / .) | . * .) | add | sqrt) as $w
    | (($m[0].matrix[0][1] - $w) | fabs) <= 1e-9 * $w'

# ---- evaluate on a hand-made matrix: points 0 1 5 2 6 100 on a line, labels A A A B B C
# (the worked example of tests/unit/test_retrieval.c: accuracy 2/6, NN 2/5, FT 1/5, ST 4/5, mAP 34/60)
{
    echo "name,label,p0,p1,p2,p3,p4,p5"
    x=(0 1 5 2 6 100); l=(A A A B B C)
    for i in 0 1 2 3 4 5; do
        row="p$i,${l[$i]}"
        for j in 0 1 2 3 4 5; do d=$((x[i] - x[j])); row="$row,${d#-}"; done
        echo "$row"
    done
} >"$T/line.csv"
"$SPECL2" evaluate "$T/line.csv" --json --confusion "$T/conf.csv" >"$T/ev" 2>"$T/err"
ok $? "evaluate exits 0"
check "evaluate: accuracy 2/6, NN 2/5, first tier 1/5, second tier 4/5, mAP 34/60" jq -e '
    def near(x; y): ((x - y) | fabs) < 1e-12;
    near(.accuracy; 2/6) and near(.nearest_neighbor; 0.4) and near(.first_tier; 0.2)
    and near(.second_tier; 0.8) and near(.mean_ap; 34/60) and .queries == 5 and .classes == ["A","B","C"]' "$T/ev"
check "confusion.csv rows A:2,1,0 B:2,0,0 C:0,1,0" bash -c "diff <(printf 'true\\\\predicted,A,B,C\nA,2,1,0\nB,2,0,0\nC,0,1,0\n') '$T/conf.csv'"
"$SPECL2" evaluate "$T/line.csv" >"$T/txt"
check "evaluate prints 'accuracy: 0.3333'" grep -q '^accuracy: 0.3333' "$T/txt"
printf 'file,label\np0,X\np1,X\np2,X\np3,X\np4,Y\np5,Y\n' >"$T/relabel.csv"
"$SPECL2" evaluate "$T/line.csv" --labels "$T/relabel.csv" --json >"$T/ev2"
# x = 0 1 5 2 6 100, labels X X X X Y Y: nearest p1 p0 p4 p1 p2 p4, so p2 (-> Y) and p4
# (-> X) are wrong, 4 of 6 right
check "evaluate --labels overrides the labels (4 of 6 correct)" jq -e '.correct == 4 and .classes == ["X","Y"]' "$T/ev2"
# a labels file must label every shape: one that leaves some out (or names
# none of them: P0 is not p0) would evaluate under the matrix's own labels
printf 'p0,X\np1,X\nother,Z\n' >"$T/part.csv"
"$SPECL2" evaluate "$T/line.csv" --labels "$T/part.csv" >"$T/out" 2>"$T/err"; rc=$?
check "evaluate --labels without a row for every shape: exit 2, nothing printed: $(cat "$T/err")" \
    test $rc = 2 -a ! -s "$T/out" -a "$(cat "$T/err")" = "specl2: $T/part.csv has no row \`file,label\` for p2 (and 3 more of the 6 shapes); a row names the file's path, its file name, or the shape's name (p2)"
printf 'P0,X\nP1,X\nP2,X\nP3,X\nP4,Y\nP5,Y\n' >"$T/case.csv"
"$SPECL2" mds "$T/line.csv" --labels "$T/case.csv" >/dev/null 2>"$T/err"; rc=$?
check "mds --labels naming no shape: exit 2" test $rc = 2 -a -n "$(grep 'has no row' "$T/err")"
printf 'p0,X\np1,X\np2,X\np3,X\np4,Y\np5,Y\nextra,Z\n' >"$T/super.csv"
"$SPECL2" evaluate "$T/line.csv" --labels "$T/super.csv" --json >"$T/ev3"
check "rows for other files are ignored (one file labels a collection)" jq -e '.correct == 4' "$T/ev3"
# every shape alone in its class: no queries, so the ranking metrics are n/a (null in JSON)
printf 'p0,A\np1,B\np2,C\np3,D\np4,E\np5,F\n' >"$T/alone.csv"
"$SPECL2" evaluate "$T/line.csv" --labels "$T/alone.csv" >"$T/txt"
check "no shape with another of its class: the metrics print n/a, not nan" \
    test "$(sed -n 2,5p "$T/txt" | tr '\n' ' ')" = "nearest-neighbor: n/a first-tier: n/a second-tier: n/a mAP: n/a "
"$SPECL2" evaluate "$T/line.csv" --labels "$T/alone.csv" --json >"$T/ev4"
check "... and null in JSON" jq -e '.queries == 0 and .mean_ap == null and .first_tier == null' "$T/ev4"
"$SPECL2" evaluate "$T/line.csv" --confusion /nonexistent/c.csv >"$T/out" 2>"$T/err"; rc=$?
check "evaluate --confusion into a missing folder: exit 2 before the metrics" test $rc = 2 -a ! -s "$T/out"

# ---- mds: a planar point set is recovered up to a rigid motion
{
    echo "name,label,q0,q1,q2,q3,q4"
    px=(0 3 0 3 1); py=(0 0 4 4 2)
    for i in 0 1 2 3 4; do
        row="q$i,L$((i % 2))"
        for j in 0 1 2 3 4; do
            row="$row,$(awk -v a="${px[$i]}" -v b="${py[$i]}" -v c="${px[$j]}" -v d="${py[$j]}" 'BEGIN{printf "%.17g", sqrt((a-c)^2+(b-d)^2)}')"
        done
        echo "$row"
    done
} >"$T/plane.csv"
"$SPECL2" mds "$T/plane.csv" --dims 2 -o "$T/mds.csv" --svg "$T/mds.svg" 2>"$T/err"
ok $? "mds exits 0"
check "mds.csv: name,label,x1,x2 and 5 rows" bash -c "head -1 '$T/mds.csv' | grep -qx 'name,label,x1,x2' && [ \$(wc -l <'$T/mds.csv') = 6 ]"
check "mds reproduces every pairwise distance (1e-9)" awk -F, '
    FILENAME == ARGV[1] { if (FNR > 1) for (j = 3; j <= NF; j++) d[FNR - 1, j - 2] = $j; next }
    FNR > 1 { x[FNR - 1] = $3; y[FNR - 1] = $4; m = FNR - 1 }
    END { for (i = 1; i <= m; i++) for (j = 1; j <= m; j++) { e = sqrt((x[i]-x[j])^2 + (y[i]-y[j])^2) - d[i, j]; if (e < 0) e = -e; if (e > 1e-9) exit 1 } exit m != 5 }' \
    "$T/plane.csv" "$T/mds.csv"
check "mds.svg: 5 points and 2 legend entries, closed" bash -c "[ \$(grep -c '<circle' '$T/mds.svg') = 7 ] && tail -1 '$T/mds.svg' | grep -qx '</svg>'"
"$SPECL2" mds "$T/plane.csv" --json >"$T/mj"
check "mds --json: eigenvalues descending, 5 points" jq -e '(.points|length) == 5 and .eigenvalues[0] >= .eigenvalues[1]' "$T/mj"

# ---- bad input: exit 2 and one message
awk -F, -v OFS=, 'NR == 3 { $3 = 3.5 } { print }' "$T/plane.csv" >"$T/asym.csv"
"$SPECL2" mds "$T/asym.csv" >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q 'not symmetric' "$T/err" && echo 0 || echo 1) "asymmetric matrix: exit 2, 'not symmetric' ($(cat "$T/err"))"
printf 'a,b\n1,2\n' >"$T/bad.csv"
"$SPECL2" evaluate "$T/bad.csv" >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q 'header must be' "$T/err" && echo 0 || echo 1) "not a matrix CSV: exit 2"
sed 's/^p3,B,/p3,,/' "$T/line.csv" >"$T/nolabel.csv"
"$SPECL2" evaluate "$T/nolabel.csv" >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && echo 0 || echo 1) "a shape without a label: evaluate exits 2"
sed 's/^p2,A,5,4,0/p2,A,5,x,0/' "$T/line.csv" >"$T/nan.csv"
"$SPECL2" evaluate "$T/nan.csv" >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q 'is not a number' "$T/err" && echo 0 || echo 1) "a non-numeric entry: exit 2 naming it"
"$SPECL2" mds "$T/plane.csv" --dims 9 >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q 'use --dims <= 5' "$T/err" && echo 0 || echo 1) "--dims beyond the shape count: exit 2"
"$SPECL2" matrix "$T/egg/e1.off" >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && echo 0 || echo 1) "matrix of one file: exit 2"
"$SPECL2" matrix "$T/egg/e1.off" "$T/nonexistent.off" -n 4 >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q 'nonexistent.off' "$T/err" && echo 0 || echo 1) "matrix with a missing file: exit 2 naming it"

# ---- nearest: the exact top k of `specl2 distance` values
ell ball b1 1 1.1 1.25
ell ball b2 1 1.15 1.2
C=("$T/egg/e2.off" "$T/cigar/c1.off" "$T/cigar/c2.off" "$T/ball/b1.off" "$T/ball/b2.off")
truth() { # truth EXTRA...: "file distance" of every candidate, ascending (ties: argument order)
    local i=0 f
    for f in "${C[@]}"; do
        echo "$i $f $("$SPECL2" distance "$T/egg/e1.off" "$f" "$@" --json | jq -r .distance)"
        i=$((i + 1))
    done | sort -k3,3g -k1,1n | awk '{print $2, $3}'
}
truth -n 6 --n0 3 >"$T/truth"
"$SPECL2" nearest "$T/egg/e1.off" "${C[@]}" -k 3 -n 6 --n0 3 --json >"$T/nn" 2>"$T/err"
ok $? "nearest --json exits 0"
check "nearest: the top 3 files of the full ranking of specl2 distance" \
    bash -c "[ \"\$(jq -r '.results[].file' '$T/nn' | tr '\n' ' ')\" = \"\$(head -3 '$T/truth' | cut -d' ' -f1 | tr '\n' ' ')\" ]"
check "nearest: their distances identical to specl2 distance" \
    jq -e --rawfile t "$T/truth" '[$t | split("\n")[:3][] | split(" ")[1] | tonumber] == [.results[].distance]' "$T/nn"
check "nearest: three folded bound levels, every candidate bounded, the cigars ruled out by them" \
    jq -e '[.bound_levels[].bound] == ["fold 6/32", "fold 8/8", "fold 10/1"] and .candidates == 5 and
           .bound_levels[0].calls == 5 and ([.bound_levels[].calls] | add) == .bounds_computed and
           .computed >= 3 and .computed < 5 and .cut <= .computed - 3 and .pruned == true' "$T/nn"
"$SPECL2" nearest "$T/egg/e1.off" "${C[@]}" -k 3 -n 6 --n0 3 --no-prune --json >"$T/nnf" 2>/dev/null
check "nearest --no-prune: every distance, no bounds, the same answer" \
    jq -e --slurpfile p "$T/nn" '.computed == 5 and .bounds_computed == 0 and .cut == 0 and .results == $p[0].results' "$T/nnf"
truth -n 4 --exhaustive >"$T/truthx"
"$SPECL2" nearest "$T/egg/e1.off" "${C[@]}" -k 1 -n 4 --exhaustive --json >"$T/nnx" 2>/dev/null
check "nearest --exhaustive -k 1: the exhaustive d_4 minimum" \
    jq -e --rawfile t "$T/truthx" '($t | split("\n")[0] | split(" ")) as $w | .results[0].file == $w[0] and .results[0].distance == ($w[1] | tonumber) and .method == "exhaustive"' "$T/nnx"
"$SPECL2" nearest "$T/egg/e1.off" "${C[@]}" -k 2 -n 6 >"$T/nnt" 2>/dev/null
check "nearest (text): a header line, then rank, distance, file" \
    bash -c "head -1 '$T/nnt' | grep -q '^# .*e1.off: 2 nearest of 5 candidates' && [ \$(wc -l <'$T/nnt') = 3 ] && sed -n 2p '$T/nnt' | grep -qP '^1\t[0-9.e-]+\t'"
"$SPECL2" nearest "$T/egg/e1.off" "$T/egg/e1.off" "${C[@]}" -k 3 -n 6 --n0 3 --json >"$T/nns" 2>/dev/null
check "nearest with QUERY among the FILES: left out (counted), the same answer" \
    jq -e --slurpfile a "$T/nn" '.left_out == 1 and .candidates == $a[0].candidates and .results == $a[0].results' "$T/nns"
"$SPECL2" nearest "$T/egg/e1.off" "$T/egg/../egg/e1.off" -k 1 >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q 'every candidate FILE is QUERY itself' "$T/err" && echo 0 || echo 1) "nearest whose only candidate is QUERY (another path to it): exit 2"
"$SPECL2" matrix "$T/egg/e1.off" "$TDATA/valid/cube_quads.off" -n 8 >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q "cube_quads.off has 8 vertices, so at most 6 eigenfunctions beyond lambda_0 (vertices - 2), but -n 8 needs 8; use a smaller -n, or leave the file out" "$T/err" && echo 0 || echo 1) "matrix with a mesh too small for -n: one message naming it: $(cat "$T/err")"
"$SPECL2" nearest "$T/egg/e1.off" -k 2 >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q '^specl2: nearest needs a QUERY and at least one candidate' "$T/err" && echo 0 || echo 1) "nearest without candidates: exit 2"
"$SPECL2" nearest "$T/egg/e1.off" "$T/egg/e2.off" -k 0 >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q '^specl2: -k needs an integer' "$T/err" && echo 0 || echo 1) "nearest -k 0: exit 2"
"$SPECL2" nearest "$T/egg/e1.off" "$T/missing.off" >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && grep -q 'missing.off' "$T/err" && echo 0 || echo 1) "nearest with a missing file: exit 2 naming it"
"$SPECL2" nearest "$T/egg/e1.off" "$T/egg/e2.off" --n0 2 --exhaustive >/dev/null 2>"$T/err"; rc=$?
ok $([ $rc = 2 ] && echo 0 || echo 1) "nearest --n0 with --exhaustive: exit 2"

echo "1..$n"
[ "$failed" -eq 0 ]
