/* core/src/eigen_int.h: the sl2_eigen object, private to core. */
#ifndef SL2_EIGEN_INT_H
#define SL2_EIGEN_INT_H

#include "sl2/eigen.h"

#include <stdbool.h>

struct sl2_eigen {
    size_t n;          /* vertices (rows) */
    size_t count;      /* eigenpairs */
    double *lambda;    /* count, ascending */
    double *phi;       /* n*count, column-major */
    double *residual;  /* count */
    sl2_eigen_timings timings;
    int iterations;
    int solves;
    double sigma;
    int64_t inertia_count; /* -1: not checked */
    double inertia_tau;
    bool lumped; /* of the lumped mass matrix (sl2_eigen_lumped) */
};

/* Allocate an eigen object with uninitialised arrays (residuals zeroed). */
sl2_status sl2i_eigen_alloc(size_t n, size_t count, sl2_eigen **out, sl2_error *err);

/* Eigenvalues of (A, B) below tau, by the inertia of an LDL' factor of
 * A - tau B: multifrontal (the solver's method) or CHOLMOD's simplicial
 * LDL' (the reference). For tests. */
sl2_status sl2i_eigen_inertia(const sl2_operator *op, double tau, bool multifrontal,
                              int64_t *count, sl2_error *err);

/* cholmod_l_analyze under the process-wide METIS lock (eigen.c): METIS
 * draws from one random state shared by the whole process, so two
 * concurrent orderings give different permutations and different bits.
 * Every analysis in core that may order with METIS goes through here. */
struct cholmod_sparse_struct;
struct cholmod_common_struct;
struct cholmod_factor_struct;
struct cholmod_factor_struct *sl2i_cholmod_analyze(struct cholmod_sparse_struct *A,
                                                   struct cholmod_common_struct *cc);

#endif
