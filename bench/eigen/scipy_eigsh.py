#!/usr/bin/env python3
"""bench/eigen/scipy_eigsh.py: the reference point for bench_eigen.

  scipy_eigsh.py DIR [K [RUNS [superlu|cholmod]]]

Reads A.csc and B.csc (upper triangles, written by `bench_eigen --dump DIR`),
runs scipy.sparse.linalg.eigsh(A, k=K, M=B, sigma=-0.01) (shift-invert) R
times and prints one line:
  n=... k=... median_s=... min_s=... cpu_s=... peak_rss_mib=... lambda_last=...
The solver of A - sigma B is SuperLU (scipy's default) or, with `cholmod`,
Debian's libcholmod.so.3 through ctypes the way scikit-sparse uses it
(cholmod_l_analyze + cholmod_l_factorize with CHOLMOD's default settings,
one cholmod_l_solve per OPinv application; the factorisation is inside the
timed region). Peak RSS is this process's (Python + scipy included)."""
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


class CholmodSolver:
    """(A - sigma B)^-1 by CHOLMOD (int64 interface), for eigsh's OPinv."""

    def __init__(self, Cmat):
        import ctypes as C

        class Sparse(C.Structure):
            _fields_ = [("nrow", C.c_size_t), ("ncol", C.c_size_t), ("nzmax", C.c_size_t),
                        ("p", C.c_void_p), ("i", C.c_void_p), ("nz", C.c_void_p),
                        ("x", C.c_void_p), ("z", C.c_void_p), ("stype", C.c_int),
                        ("itype", C.c_int), ("xtype", C.c_int), ("dtype", C.c_int),
                        ("sorted", C.c_int), ("packed", C.c_int)]

        class Dense(C.Structure):
            _fields_ = [("nrow", C.c_size_t), ("ncol", C.c_size_t), ("nzmax", C.c_size_t),
                        ("d", C.c_size_t), ("x", C.c_void_p), ("z", C.c_void_p),
                        ("xtype", C.c_int), ("dtype", C.c_int)]

        self.C, self.Dense = C, Dense
        lib = C.CDLL("libcholmod.so.3")
        lib.cholmod_l_analyze.restype = C.c_void_p
        lib.cholmod_l_analyze.argtypes = [C.c_void_p, C.c_void_p]
        lib.cholmod_l_factorize.argtypes = [C.c_void_p, C.c_void_p, C.c_void_p]
        lib.cholmod_l_solve.restype = C.POINTER(Dense)
        lib.cholmod_l_solve.argtypes = [C.c_int, C.c_void_p, C.c_void_p, C.c_void_p]
        lib.cholmod_l_free_dense.argtypes = [C.c_void_p, C.c_void_p]
        lib.cholmod_l_free_factor.argtypes = [C.c_void_p, C.c_void_p]
        self.lib = lib
        self.cc = C.create_string_buffer(16384)  # cholmod_common is 2664 bytes here
        lib.cholmod_l_start(self.cc)
        U = sp.triu(Cmat).tocsc()
        self.p = U.indptr.astype(np.int64)
        self.i = U.indices.astype(np.int64)
        self.x = U.data.astype(np.float64)
        n = Cmat.shape[0]
        self.n = n
        S = Sparse(n, n, len(self.x), self.p.ctypes.data, self.i.ctypes.data, None,
                   self.x.ctypes.data, None, 1, 2, 1, 0, 1, 1)  # upper, LONG, REAL, DOUBLE
        self.L = C.c_void_p(lib.cholmod_l_analyze(C.byref(S), self.cc))
        if not self.L.value or not lib.cholmod_l_factorize(C.byref(S), self.L, self.cc):
            raise RuntimeError("CHOLMOD could not factor A - sigma B")

    def solve(self, b):
        C = self.C
        b = np.ascontiguousarray(b, dtype=np.float64).ravel()
        B = self.Dense(self.n, 1, self.n, self.n, b.ctypes.data, None, 1, 0)
        X = self.lib.cholmod_l_solve(0, self.L, C.byref(B), self.cc)
        x = np.ctypeslib.as_array(C.cast(X.contents.x, C.POINTER(C.c_double)), (self.n,)).copy()
        self.lib.cholmod_l_free_dense(C.byref(X), self.cc)
        return x

    def free(self):
        self.lib.cholmod_l_free_factor(self.C.byref(self.L), self.cc)
        self.lib.cholmod_l_finish(self.cc)


def main():
    d = sys.argv[1]
    k = int(sys.argv[2]) if len(sys.argv) > 2 else 31
    runs = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    backend = sys.argv[4] if len(sys.argv) > 4 else "superlu"
    A = load(d + "/A.csc")
    B = load(d + "/B.csc")
    times = []
    cpus = []
    lam = None
    for _ in range(runs):
        t0 = time.perf_counter()
        c0 = time.process_time()
        if backend == "cholmod":
            f = CholmodSolver((A + 0.01 * B).tocsc())
            op = sla.LinearOperator(A.shape, matvec=f.solve, dtype=np.float64)
            lam = sla.eigsh(A, k=k, M=B, sigma=-0.01, OPinv=op, return_eigenvectors=True)[0]
            f.free()
        else:
            lam = sla.eigsh(A, k=k, M=B, sigma=-0.01, return_eigenvectors=True)[0]
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print("n=%d k=%d median_s=%.3f min_s=%.3f cpu_s=%.3f peak_rss_mib=%.1f lambda_last=%.10g"
          % (A.shape[0], k, float(np.median(times)), min(times), float(np.median(cpus)), rss,
             float(np.sort(lam)[-1])))


if __name__ == "__main__":
    main()
