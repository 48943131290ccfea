# benchmarks
# eigen-solver: bench/eigen/run.sh (C vs scipy eigsh)
bench_eigen = executable('bench_eigen', 'eigen/bench_eigen.c', dependencies: [sl2core_dep, m_dep])
