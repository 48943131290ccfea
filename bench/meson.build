# benchmarks
# eigen-solver: bench/eigen/run.sh (C vs scipy eigsh)
bench_eigen = executable('bench_eigen', 'eigen/bench_eigen.c', dependencies: [sl2core_dep, m_dep, openblas_dep])
# sign search: bench/match/bench_match (FBS d_20, exhaustive d_15 vs a plain scan)
bench_match = executable('bench_match', 'match/bench_match.c', dependencies: [sl2core_dep, m_dep])
# certified cutoff: bench/match/bench_cutoff A.spec B.spec (cutoff = 0.9 / 1.1 x the value vs none)
bench_cutoff = executable('bench_cutoff', 'match/bench_cutoff.c', dependencies: [sl2core_dep, m_dep])
# the staged k-nearest search with and without cutoffs: bench/match/bench_knn_cut Q.spec C.spec...
bench_knn_cut = executable('bench_knn_cut', 'match/bench_knn_cut.c', dependencies: [sl2core_dep, m_dep])
