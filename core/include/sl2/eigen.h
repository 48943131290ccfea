/* sl2/eigen.h: stage 2, the Laplace-Beltrami eigen-system.
 *
 * Solves A x = lambda B x for the k+1 smallest eigenpairs (lambda_0 = 0
 * included) by ARPACK-NG in shift-invert mode (mode 3) on a CHOLMOD
 * factorisation of A - sigma B.
 *
 * Guarantees:
 *  - completeness: the returned pairs are exactly the k+1 smallest. ARPACK
 *    can skip members of a near-degenerate cluster, so the count is checked
 *    with Sylvester's law of inertia (the number of negative pivots of an
 *    LDL' factor of A - tau B is the number of eigenvalues below tau); when a
 *    cluster straddles the end of the window the window is widened rather
 *    than cut, so count() may exceed k+1 (never less);
 *  - eigenvectors are B-orthonormal (Phi' B Phi = I to ~1e-12);
 *  - determinism: a fixed start vector, so the same operator gives the same
 *    bits on every run (with the same number of OpenBLAS threads: blocked
 *    BLAS sums in a thread-count dependent order; and the same OpenBLAS
 *    kernels, which OpenBLAS picks by CPU: across CPU generations the
 *    last bits differ, about 1e-14 relative, unless OPENBLAS_CORETYPE pins
 *    them); each eigenvector's sign
 *    is normalised so that its entry of largest magnitude is positive
 *    (ties: the lowest index);
 *  - residuals ||A x - lambda B x|| / ||B x|| are reported per pair.
 *
 * Thread safety: ARPACK keeps Fortran SAVE state and is NOT reentrant.
 * sl2_eigen_solve() serialises all ARPACK calls behind one process-wide
 * mutex, held for a whole reverse-communication loop (including the
 * CHOLMOD solves it drives, and progress callbacks made from it); the
 * fill-reducing ordering (METIS, whose random state is process-wide) runs
 * behind a second mutex; the numeric factorisations and the inertia check
 * run outside both. Several threads
 * may call sl2_eigen_solve() at once, the ARPACK iterations then run one
 * at a time. The progress callback must not call sl2_eigen_solve().
 * Results are immutable and readable from any thread.
 */
#ifndef SL2_EIGEN_H
#define SL2_EIGEN_H

#include <stddef.h>
#include <stdint.h>
#include <stdbool.h>

#include "sl2/error.h"
#include "sl2/operator.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct sl2_eigen sl2_eigen;

/* Progress/cancel hook: called now and then with a fraction in [0,1];
 * return nonzero to cancel (the call then fails with SL2_ECANCELED). */
typedef int (*sl2_progress_fn)(void *user, double fraction);

typedef struct sl2_eigen_opts {
    int k;               /* eigenpairs beyond lambda_0; default 30; >= 1 */
    double sigma;        /* shift; default -0.01 (below lambda_0 = 0, so A - sigma B is SPD) */
    double tol;          /* ARPACK relative tolerance; default 1e-9: each eigenvalue is then
                          * within tol (lambda - sigma) of the pencil's, whatever the gaps */
    int max_restarts;    /* ARPACK maxiter; default 1000 */
    int ncv;             /* Lanczos vectors; 0 = automatic (max(2 nev+1, nev+20) with
                          * nev = k+1 + max(2, (k+1)/5), the pairs ARPACK is asked for);
                          * a value below nev + 2 is raised to it, as ARPACK requires, and
                          * one that reaches the matrix size n means a dense solve */
    bool complete;       /* verify completeness by inertia and never cut a cluster; default true */
    double cluster_rtol; /* eigenvalues within this relative gap form a cluster; default 1e-6 */
    sl2_progress_fn progress; /* may be NULL */
    void *progress_user;
} sl2_eigen_opts;

void sl2_eigen_opts_init(sl2_eigen_opts *opts);

typedef struct sl2_eigen_timings {
    double factor_s;  /* CHOLMOD analyse + factorise of A - sigma B */
    double arpack_s;  /* ARPACK iterations incl. solves */
    double verify_s;  /* inertia check, residuals */
    double total_s;
} sl2_eigen_timings;

/* Compute the eigen-system of op. opts may be NULL (defaults). On success
 * *out is new (caller destroys). When ARPACK misses members of a cluster
 * (the inertia count exceeds what was found) the missing pairs are found by
 * further ARPACK runs deflated against the pairs already found; problems
 * too small for ARPACK (ncv >= n) are solved densely (LAPACK dsygvd).
 * sigma should lie below the spectrum (the default); a sigma inside it
 * works (CHOLMOD LDL' instead of LL') only while the k+1 smallest
 * eigenvalues are also the ones nearest to sigma.
 * Errors: SL2_EINVAL (k < 1, k+1 >= n, options out of range), SL2_ELIMIT
 * (n beyond ARPACK's 32-bit indices), SL2_ENUMERIC (factorisation failed,
 * sigma is an eigenvalue, inconsistent inertia), SL2_ENOCONV (message says
 * what to try: a larger ncv, more restarts or a smaller k), SL2_ECANCELED,
 * SL2_ENOMEM (CHOLMOD's own allocations included). */
sl2_status sl2_eigen_solve(const sl2_operator *op, const sl2_eigen_opts *opts, sl2_eigen **out,
                           sl2_error *err);

/* Build from arrays (e.g. read back from storage): n vertices, count
 * eigenpairs, lambda[count] ascending, phi column-major n x count, residuals
 * may be NULL. Copies everything. */
sl2_status sl2_eigen_from_arrays(size_t n, size_t count, const double *lambda, const double *phi,
                                 const double *residuals, sl2_eigen **out, sl2_error *err);

void sl2_eigen_destroy(sl2_eigen *e); /* NULL: no-op */

size_t sl2_eigen_size(const sl2_eigen *e);  /* n, vertices */
size_t sl2_eigen_count(const sl2_eigen *e); /* eigenpairs held (>= k+1) */
const double *sl2_eigen_values(const sl2_eigen *e);    /* borrowed, count, ascending */
const double *sl2_eigen_vectors(const sl2_eigen *e);   /* borrowed, column-major n x count */
const double *sl2_eigen_residuals(const sl2_eigen *e); /* borrowed, count */
double sl2_eigen_max_residual(const sl2_eigen *e);
/* Solver facts, all zero for sl2_eigen_from_arrays(). */
void sl2_eigen_timings_get(const sl2_eigen *e, sl2_eigen_timings *t);
int sl2_eigen_iterations(const sl2_eigen *e);   /* ARPACK restarts used (total over windows) */
int sl2_eigen_solves(const sl2_eigen *e);       /* ARPACK OP applications */
double sl2_eigen_sigma(const sl2_eigen *e);
/* Whether the eigen-system is of the lumped mass matrix (sl2_operator_opts
 * lumped_mass; a spectrum file's flag when read back): false for the
 * consistent mass and for sl2_eigen_from_arrays(). */
bool sl2_eigen_lumped(const sl2_eigen *e);
/* Eigenvalues below tau counted by inertia at the end (the completeness
 * certificate), and tau itself; -1/0 when not checked. */
int64_t sl2_eigen_inertia_count(const sl2_eigen *e);
double sl2_eigen_inertia_tau(const sl2_eigen *e);

#ifdef __cplusplus
}
#endif

#endif
