#!/usr/bin/env python3
"""bench/eigen/scipy_eigsh.py: the reference point for bench_eigen.

Reads A.csc and B.csc (upper triangles, written by `bench_eigen --dump DIR`),
runs scipy.sparse.linalg.eigsh(A, k=K, M=B, sigma=-0.01) (shift-invert with
SuperLU, scipy's default) R times and prints one line:
  n=... k=... median_s=... min_s=... cpu_s=... peak_rss_mib=... lambda_last=...
Peak RSS is this process's (Python + scipy included)."""
import resource
import sys
import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla


def load(path):
    with open(path, "rb") as f:
        n, nnz = np.fromfile(f, dtype=np.int64, count=2)
        p = np.fromfile(f, dtype=np.int64, count=n + 1)
        i = np.fromfile(f, dtype=np.int64, count=nnz)
        x = np.fromfile(f, dtype=np.float64, count=nnz)
    U = sp.csc_matrix((x, i, p), shape=(n, n))
    return (U + U.T - sp.diags(U.diagonal())).tocsc()


def main():
    d = sys.argv[1]
    k = int(sys.argv[2]) if len(sys.argv) > 2 else 31
    runs = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    A = load(d + "/A.csc")
    B = load(d + "/B.csc")
    times = []
    cpus = []
    lam = None
    for _ in range(runs):
        t0 = time.perf_counter()
        c0 = time.process_time()
        lam = sla.eigsh(A, k=k, M=B, sigma=-0.01, return_eigenvectors=True)[0]
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print("n=%d k=%d median_s=%.3f min_s=%.3f cpu_s=%.3f peak_rss_mib=%.1f lambda_last=%.10g"
          % (A.shape[0], k, float(np.median(times)), min(times), float(np.median(cpus)), rss,
             float(np.sort(lam)[-1])))


if __name__ == "__main__":
    main()
