#!/usr/bin/env python3
# bench/partial_eval.py MATRIX.csv [Q1,Q2,...]: per-query retrieval metrics (the
# definitions of sl2/retrieval.h) for the queries whose matrix rows are complete; nan marks
# an entry that was not computed. On a complete matrix it agrees with `specl2 evaluate`.
# per-query retrieval metrics (Shilane) for the queries whose rows are complete
import sys, csv, math
def die(msg):  # bad input: one line, exit 2
    sys.stderr.write(msg + '\n')
    sys.exit(2)
def load(path):
    r = list(csv.reader(open(path)))
    names = r[0][2:]
    rows = {row[0]: (row[1], [float(x) if x not in ('', 'nan') else math.nan for x in row[2:]]) for row in r[1:]}
    return names, rows
def metrics(names, rows, queries):
    lab = {n: rows[n][0] for n in names}
    out = []
    for q in queries:
        d = rows[q][1]
        cand = [(d[j], j, names[j]) for j in range(len(names)) if names[j] != q]
        if any(math.isnan(x[0]) for x in cand):
            continue
        cand.sort()
        R = sum(1 for n in names if lab[n] == lab[q]) - 1
        if R == 0: continue
        rel = [lab[c[2]] == lab[q] for c in cand]
        nn = 1.0 if rel[0] else 0.0
        ft = sum(rel[:R]) / R; st = sum(rel[:2 * R]) / R
        h = 0; ap = 0
        for t, x in enumerate(rel):
            if x: h += 1; ap += h / (t + 1)
        out.append((q, nn, ft, st, ap / R, cand[0][2]))
    return out
if len(sys.argv) not in (2, 3) or sys.argv[1] in ('-h', '--help'):
    sys.stderr.write('usage: bench/partial_eval.py MATRIX.csv [Q1,Q2,...]\n')
    sys.exit(0 if len(sys.argv) > 1 and sys.argv[1] in ('-h', '--help') else 2)
try:
    names, rows = load(sys.argv[1])
except (OSError, ValueError, IndexError) as e:
    die('partial_eval.py: %s: not a matrix CSV (name,label,<names>): %s' % (sys.argv[1], e))
qs = sys.argv[2].split(',') if len(sys.argv) > 2 else names
unknown = [q for q in qs if q not in rows]
if unknown:
    die('partial_eval.py: no row named %s in %s' % (', '.join(unknown), sys.argv[1]))
res = metrics(names, rows, qs)
if not res:
    die('partial_eval.py: none of the queries has a complete row and a class of two or more')
for r in res: print('%-28s NN %.0f FT %.3f ST %.3f AP %.3f  nearest %s' % r)
n = len(res)
print('mean over %d queries: NN %.4f FT %.4f ST %.4f mAP %.4f' % (n, sum(r[1] for r in res)/n, sum(r[2] for r in res)/n, sum(r[3] for r in res)/n, sum(r[4] for r in res)/n))
