/* core/src/eigen.c: stage 2, the generalised eigenproblem A x = lambda B x.
 *
 * Glossary: A stiffness, B mass (sl2/operator.h), n vertices, m = k+1 the
 * number of pairs asked for, sigma the shift, C = A - sigma B, tau the
 * inertia shift, nev/ncv ARPACK's pair and Lanczos-vector counts.
 *
 * Algorithm:
 *  1. C = A - sigma B is factored once by CHOLMOD (supernodal LL'; if C is
 *     not positive definite because the caller chose sigma inside the
 *     spectrum, simplicial LDL' with the same ordering).
 *  2. ARPACK dsaupd/dseupd, mode 3 (shift-invert, bmat = 'G', which = "LM"):
 *     OP = C^-1 B in the B-inner product, nev = m + max(2, m/5) pairs (the
 *     margin beyond the window is dropped unless it continues a cluster).
 *  3. Window: c = m; while lambda_c is within cluster_rtol of lambda_{c-1},
 *     c++ (never cut a cluster).
 *  4. Completeness (opts.complete): the number of negative pivots of an LDL'
 *     factor of A - tau B is, by Sylvester's law of inertia, the number of
 *     eigenvalues below tau. With tau = lambda_{c-1} (1 + cluster_rtol) a
 *     count of c proves that nothing below lambda_{c-1} was missed and that
 *     the cluster ends there. A larger count means ARPACK skipped members
 *     of a cluster (it finds exactly degenerate eigenvalues only through
 *     rounding) or that the cluster goes on: the missing pairs are the
 *     smallest of the B-orthogonal complement of those found, so ARPACK
 *     runs again on OP deflated against them (P C^-1 B, P = I - Phi Phi' B)
 *     for exactly that many pairs, and the check repeats. The LDL' is
 *     multifrontal on the supernodal structure of the LL' factor (CHOLMOD's
 *     simplicial LDL' when there is none).
 *  5. The c accepted vectors are B-orthonormalised by Cholesky QR (one
 *     pass, two when they were not orthonormal to 1e-8 already; mixes
 *     vectors only by O(ARPACK error)), sign-normalised
 *     (largest |entry| positive, lowest index on ties), and residuals
 *     ||A x - lambda B x|| / ||B x|| are computed.
 * Tiny problems, where ARPACK would need ncv >= n, use dense LAPACK dsygvd.
 *
 * Determinism: the start vector is a fixed pseudo-random sequence (seeded
 * by the attempt number only), CHOLMOD's orderings are deterministic and
 * all reductions are in a fixed order, so the same operator gives the same
 * bits (for a fixed number of OpenBLAS threads).
 *
 * Thread safety: ARPACK keeps its state in Fortran SAVE variables between
 * reverse-communication calls, so one dsaupd/dseupd sequence must run
 * alone: the whole reverse-communication loop (including the CHOLMOD solves
 * it drives) holds arpack_lock. The CHOLMOD analysis holds metis_lock
 * (METIS's random state is process-wide). Numeric factorisations, the
 * inertia check and the post-processing run outside both locks. CHOLMOD allocates with its own
 * malloc (not sl2i_malloc): the wrapper's failure injection does not reach it.
 */
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <arpack.h>
#include <cblas.h>
#include <cholmod.h>
#include <lapacke.h>

#include "eigen_int.h"
#include "util.h"

/* Build with -DSL2_EIGEN_TRACE=1 to print the solver's steps to stderr. */
#ifndef SL2_EIGEN_TRACE
#define SL2_EIGEN_TRACE 0
#endif
#define TRACE SL2_EIGEN_TRACE
#if SL2_EIGEN_TRACE
/* Trace builds time the phases in thread CPU time (the machine is shared). */
#include <time.h>
static double
trace_cpu(void)
{
    struct timespec t;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}
#define sl2i_now trace_cpu
#endif

static pthread_mutex_t arpack_lock = PTHREAD_MUTEX_INITIALIZER;
/* METIS (GKlib) draws from one process-wide random state that each
 * METIS_NodeND call reseeds: two concurrent orderings interleave their draws
 * and give different permutations, so different bits. The CHOLMOD analysis
 * holds this lock. */
static pthread_mutex_t metis_lock = PTHREAD_MUTEX_INITIALIZER;

cholmod_factor *
sl2i_cholmod_analyze(cholmod_sparse *A, cholmod_common *cc)
{
    pthread_mutex_lock(&metis_lock);
    cholmod_factor *L = cholmod_l_analyze(A, cc);
    pthread_mutex_unlock(&metis_lock);
    return L;
}

/* Attempts at a complete window before giving up with SL2_ENOCONV. */
#define MAX_ATTEMPTS 8

void
sl2_eigen_opts_init(sl2_eigen_opts *opts)
{
    opts->k = 30;
    opts->sigma = -0.01;
    opts->tol = 1e-9;
    opts->max_restarts = 1000;
    opts->ncv = 0;
    opts->complete = true;
    opts->cluster_rtol = 1e-6;
    opts->progress = NULL;
    opts->progress_user = NULL;
}

typedef struct solver {
    const sl2_operator *op;
    const sl2_eigen_opts *o;
    size_t n;
    cholmod_common cc;
    bool cc_started;
    cholmod_sparse *C;  /* pattern of A U B, upper (stype 1); values set per shift */
    cholmod_factor *L;  /* factor of A - sigma B */
    cholmod_factor *Ls; /* simplicial LDL' for the inertia check */
    cholmod_dense *X, *Y, *E; /* cholmod_l_solve2 workspace */
    double *tmp, *tmp2; /* n scratch each */
    int iterations;
    int solves;
    double t_factor, t_arpack, t_verify;
    double t_solve;
    double t_bapply; /* trace only */
    int n_bapply;
    double last_fraction; /* progress reported so far */
    struct mfront *mf;  /* multifrontal inertia workspace */
    bool force_simplicial; /* tests: use CHOLMOD's simplicial LDL' for inertia */
    /* last window: got pairs, ascending; vectors n x got column-major */
    size_t got;
    double *lam;
    double *vec;
} solver;

/* ------------------------------------------------------------- utilities */

static uint64_t
splitmix64(uint64_t *state)
{
    uint64_t z = (*state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

/* Relative gap, with an absolute floor for the zero eigenvalues of several
 * components (rounding leaves them at ~1e-14; on a unit-area surface every
 * nonzero eigenvalue is far above 1e-9). */
static bool
same_cluster(double a, double b, double rtol)
{
    double s = fmax(fabs(a), fabs(b));
    return fabs(b - a) <= rtol * s || fabs(b - a) <= 1e-9;
}

static int
report(solver *S, double fraction)
{
    if (!S->o->progress) {
        return 0;
    }
    /* Monotone: a later ARPACK run restarts its own estimate. */
    if (fraction > 1.0) {
        fraction = 1.0;
    }
    if (fraction < S->last_fraction) {
        fraction = S->last_fraction;
    }
    S->last_fraction = fraction;
    return S->o->progress(S->o->progress_user, fraction);
}

/* Set C's values to A - shift B (C has the union pattern, built by build_c). */
static void
fill_c(solver *S, double shift)
{
    const int64_t *Ap, *Ai, *Bp, *Bi;
    const double *Ax, *Bx;
    sl2_operator_matrix(S->op, SL2_STIFFNESS, &Ap, &Ai, &Ax);
    sl2_operator_matrix(S->op, SL2_MASS, &Bp, &Bi, &Bx);
    const SuiteSparse_long *Cp = S->C->p, *Ci = S->C->i;
    double *Cx = S->C->x;
    for (size_t j = 0; j < S->n; j++) {
        int64_t a = Ap[j], b = Bp[j];
        for (SuiteSparse_long q = Cp[j]; q < Cp[j + 1]; q++) {
            double v = 0.0;
            if (a < Ap[j + 1] && Ai[a] == Ci[q]) {
                v += Ax[a++];
            }
            if (b < Bp[j + 1] && Bi[b] == Ci[q]) {
                v -= shift * Bx[b++];
            }
            Cx[q] = v;
        }
    }
}

static sl2_status
build_c(solver *S, sl2_error *err)
{
    const int64_t *Ap, *Ai, *Bp, *Bi;
    const double *Ax, *Bx;
    sl2_operator_matrix(S->op, SL2_STIFFNESS, &Ap, &Ai, &Ax);
    sl2_operator_matrix(S->op, SL2_MASS, &Bp, &Bi, &Bx);
    size_t n = S->n, nnz = 0;
    for (int pass = 0; pass < 2; pass++) {
        SuiteSparse_long *Cp = pass ? S->C->p : NULL, *Ci = pass ? S->C->i : NULL;
        nnz = 0;
        for (size_t j = 0; j < n; j++) {
            if (Cp) {
                Cp[j] = (SuiteSparse_long)nnz;
            }
            int64_t a = Ap[j], b = Bp[j];
            while (a < Ap[j + 1] || b < Bp[j + 1]) {
                int64_t r;
                if (b >= Bp[j + 1] || (a < Ap[j + 1] && Ai[a] < Bi[b])) {
                    r = Ai[a++];
                } else if (a >= Ap[j + 1] || Bi[b] < Ai[a]) {
                    r = Bi[b++];
                } else {
                    r = Ai[a];
                    a++;
                    b++;
                }
                if (Ci) {
                    Ci[nnz] = (SuiteSparse_long)r;
                }
                nnz++;
            }
        }
        if (Cp) {
            Cp[n] = (SuiteSparse_long)nnz;
        } else {
            S->C = cholmod_l_allocate_sparse(n, n, nnz, 1, 1, 1, CHOLMOD_REAL, &S->cc);
            if (!S->C) {
                return SL2_ENOMEM_ERR(err, "the shifted matrix A - sigma B");
            }
        }
    }
    return SL2_OK;
}

/* ------------------------------------------------------------ factoring */

/* Simplicial LDL' analysis reusing L's permutation (the ordering is the
 * expensive part of the analysis and inertia does not depend on it). */
static cholmod_factor *
analyze_simplicial(solver *S)
{
    cholmod_common *cc = &S->cc;
    int save_super = cc->supernodal, save_nm = cc->nmethods, save_ord = cc->method[0].ordering;
    int save_post = cc->postorder;
    cc->supernodal = CHOLMOD_SIMPLICIAL;
    cholmod_factor *F;
    if (S->L) {
        cc->nmethods = 1;
        cc->method[0].ordering = CHOLMOD_GIVEN;
        cc->postorder = 0;
        F = cholmod_l_analyze_p(S->C, S->L->Perm, NULL, 0, cc);
    } else {
        F = sl2i_cholmod_analyze(S->C, cc);
    }
    cc->supernodal = save_super;
    cc->nmethods = save_nm;
    cc->method[0].ordering = save_ord;
    cc->postorder = save_post;
    return F;
}

/* Factor C = A - sigma B for the shift-invert solves. */
static sl2_status
factor_shift(solver *S, double sigma, sl2_error *err)
{
    double t0 = sl2i_now();
    cholmod_common *cc = &S->cc;
    fill_c(S, sigma);
    cc->supernodal = CHOLMOD_SUPERNODAL;
    cc->final_ll = 1;
    /* METIS directly: on surface meshes nested dissection always wins
     * (163,842-vertex sphere: lnz 8.4M against AMD's 12.3M, so each solve
     * reads 31% less), and CHOLMOD's default (AMD first, METIS only when
     * AMD's fill is high) spends ~0.35 s on the AMD ordering it throws away.
     * Without METIS in the CHOLMOD build, CHOLMOD's default choice. */
    cc->nmethods = 1;
    cc->method[0].ordering = CHOLMOD_METIS;
    if (TRACE && getenv("SL2_ORD")) {
        cc->method[0].ordering = atoi(getenv("SL2_ORD"));
    }
    if (TRACE && getenv("SL2_RELAX")) {
        double z[3];
        sscanf(getenv("SL2_RELAX"), "%lf,%lf,%lf", &z[0], &z[1], &z[2]);
        for (int i = 0; i < 3; i++) {
            cc->zrelax[i] = z[i];
        }
    }
    S->L = sl2i_cholmod_analyze(S->C, cc);
    if (!S->L && cc->status == CHOLMOD_NOT_INSTALLED) {
        cc->nmethods = 0;
        S->L = sl2i_cholmod_analyze(S->C, cc);
    }
    double t_an = sl2i_now() - t0;
    if (TRACE) {
        for (int i = 0; i < CHOLMOD_MAXMETHODS && i < (cc->nmethods ? cc->nmethods : 3); i++) {
            fprintf(stderr, "analyze method %d: ordering %d lnz %.0f fl %.3g\n", i, cc->method[i].ordering, cc->method[i].lnz, cc->method[i].fl);
        }
        fprintf(stderr, "analyze: selected %d, %.3f s\n", cc->selected, t_an);
    }
    if (!S->L) {
        S->t_factor += sl2i_now() - t0;
        if (cc->status == CHOLMOD_OUT_OF_MEMORY) {
            return SL2_ENOMEM_ERR(err, "the CHOLMOD analysis of A - sigma B");
        }
        return SL2_ERR(err, SL2_ENUMERIC, NULL, "CHOLMOD could not analyse A - sigma B (status %d)", cc->status);
    }
    int ok = cholmod_l_factorize(S->C, S->L, cc);
    if (ok && cc->status == CHOLMOD_NOT_POSDEF) {
        /* sigma lies inside the spectrum: LDL' works for indefinite C. */
        cholmod_factor *F = analyze_simplicial(S);
        cholmod_l_free_factor(&S->L, cc);
        S->L = F;
        if (F) {
            cc->final_ll = 0;
            cc->final_asis = 1;
            ok = cholmod_l_factorize(S->C, S->L, cc);
            if (ok && S->L->minor < S->n) {
                S->t_factor += sl2i_now() - t0;
                if (err) {
                    err->detail = cc->status;
                }
                return SL2_ERR(err, SL2_ENUMERIC, NULL,
                               "A - sigma B is singular for sigma = %g (sigma is an eigenvalue); choose another shift, e.g. the default -0.01", sigma);
            }
        } else {
            ok = 0;
        }
    }
    S->t_factor += sl2i_now() - t0;
    if (TRACE) {
        fprintf(stderr, "factor: ordering %d lnz %.0f fl %.3g super %d nsuper %zu xsize %zu maxesize %zu  %.3f s (numeric %.3f s)\n", S->L->ordering, cc->lnz, cc->fl, S->L->is_super, (size_t)S->L->nsuper, (size_t)S->L->xsize, (size_t)S->L->maxesize, sl2i_now() - t0, sl2i_now() - t0 - t_an);
    }
    if (!ok || cc->status < CHOLMOD_OK) {
        if (err) {
            err->detail = cc->status;
        }
        if (cc->status == CHOLMOD_OUT_OF_MEMORY) {
            return SL2_ENOMEM_ERR(err, "the CHOLMOD factor of A - sigma B");
        }
        return SL2_ERR(err, SL2_ENUMERIC, NULL, "CHOLMOD could not factor A - sigma B for sigma = %g (status %d)", sigma, cc->status);
    }
    return SL2_OK;
}

/* Number of eigenvalues below tau, by the inertia of CHOLMOD's simplicial
 * LDL' factor of A - tau B. *zero_pivot is set when tau hit an eigenvalue
 * numerically. */
static sl2_status
inertia_simplicial(solver *S, double tau, int64_t *count, bool *zero_pivot, sl2_error *err)
{
    cholmod_common *cc = &S->cc;
    fill_c(S, tau);
    if (!S->Ls) {
        S->Ls = analyze_simplicial(S);
        if (!S->Ls) {
            if (cc->status == CHOLMOD_OUT_OF_MEMORY) {
                return SL2_ENOMEM_ERR(err, "the inertia factor of A - tau B");
            }
            return SL2_ERR(err, SL2_ENUMERIC, NULL, "CHOLMOD could not analyse A - tau B (status %d)", cc->status);
        }
    }
    double ti0 = sl2i_now();
    int save_ll = cc->final_ll, save_asis = cc->final_asis;
    cc->final_ll = 0;
    cc->final_asis = 1;
    int ok = cholmod_l_factorize(S->C, S->Ls, cc);
    cc->final_ll = save_ll;
    cc->final_asis = save_asis;
    if (!ok || cc->status < CHOLMOD_OK || S->Ls->is_super || S->Ls->is_ll) {
        if (err) {
            err->detail = cc->status;
        }
        if (cc->status == CHOLMOD_OUT_OF_MEMORY) {
            return SL2_ENOMEM_ERR(err, "the inertia factor of A - tau B");
        }
        return SL2_ERR(err, SL2_ENUMERIC, NULL, "CHOLMOD could not compute the LDL' factor of A - tau B for tau = %g (status %d)", tau, cc->status);
    }
    if (TRACE) {
        fprintf(stderr, "inertia: tau %g ordering %d lnz %.0f fl %.3g minor %ld %.3f s\n", tau, S->Ls->ordering, cc->lnz, cc->fl, (long)S->Ls->minor, sl2i_now() - ti0);
    }
    *zero_pivot = S->Ls->minor < S->n;
    const SuiteSparse_long *Lp = S->Ls->p;
    const double *Lx = S->Ls->x;
    int64_t neg = 0;
    for (size_t j = 0; j < S->n; j++) {
        double d = Lx[Lp[j]];
        if (d < 0.0) {
            neg++;
        } else if (!(d > 0.0)) {
            *zero_pivot = true;
        }
    }
    *count = neg;
    return SL2_OK;
}

/* ---------------------------------------------------- multifrontal LDL'
 *
 * The simplicial LDL' above is CHOLMOD's up-looking factorisation, one
 * column at a time: several seconds at 160k vertices. The inertia does not
 * need L kept, so this is a multifrontal LDL' on the supernodal symbolic
 * structure CHOLMOD already computed for the LL' factor of A - sigma B (the
 * pattern of A - tau B is the same): each supernode's frontal matrix is
 * assembled from the permuted matrix and its children's update matrices,
 * its nscol pivots are eliminated without pivoting (like CHOLMOD's
 * simplicial LDL') by blocked right-looking LDL' with dsyrk updates (the
 * indefinite D split into its positive and negative parts), and the
 * Schur complement goes to the parent. The count of negative pivots is the
 * inertia of P (A - tau B) P', equal to that of A - tau B. */

#define MF_NB 32 /* panel width of the dense front factorisation */

typedef struct mfront {
    size_t nsuper;
    const SuiteSparse_long *super, *pi, *ls;
    int64_t *child_head, *child_next; /* children of each supernode */
    int64_t *Lp, *Li; /* permuted lower triangle of C */
    double *Lx;
    int64_t *pos;     /* C entry q -> its place in Lx */
    int64_t *rowmap;  /* n: global row -> row of the current front */
    double *F;        /* max front, nsrow^2 */
    double *Y;        /* max nsrow x MF_NB */
    double **upd;     /* update matrix of each supernode until its parent takes it */
} mfront;

static void
mfront_free(mfront *M)
{
    if (!M) {
        return;
    }
    if (M->upd) {
        for (size_t s = 0; s < M->nsuper; s++) {
            sl2i_free(M->upd[s]);
        }
    }
    sl2i_free(M->upd);
    sl2i_free(M->child_head);
    sl2i_free(M->child_next);
    sl2i_free(M->Lp);
    sl2i_free(M->Li);
    sl2i_free(M->Lx);
    sl2i_free(M->pos);
    sl2i_free(M->rowmap);
    sl2i_free(M->F);
    sl2i_free(M->Y);
    sl2i_free(M);
}

static sl2_status
mfront_build(solver *S, sl2_error *err)
{
    const cholmod_factor *L = S->L;
    size_t n = S->n, nsuper = L->nsuper;
    mfront *M = sl2i_calloc(1, sizeof(*M));
    if (!M) {
        return SL2_ENOMEM_ERR(err, "the inertia workspace");
    }
    M->nsuper = nsuper;
    M->super = L->super;
    M->pi = L->pi;
    M->ls = L->s;
    const SuiteSparse_long *Cp = S->C->p, *Ci = S->C->i, *Perm = L->Perm;
    size_t nnz = (size_t)Cp[n];
    M->child_head = sl2i_malloc_array(nsuper, sizeof(int64_t));
    M->child_next = sl2i_malloc_array(nsuper, sizeof(int64_t));
    M->Lp = sl2i_calloc(n + 1, sizeof(int64_t));
    M->Li = sl2i_malloc_array(nnz, sizeof(int64_t));
    M->Lx = sl2i_malloc_array(nnz, sizeof(double));
    M->pos = sl2i_malloc_array(nnz, sizeof(int64_t));
    M->rowmap = sl2i_malloc_array(n, sizeof(int64_t));
    M->upd = sl2i_calloc(nsuper, sizeof(double *));
    int64_t *supermap = sl2i_malloc_array(n, sizeof(int64_t));
    int64_t *pinv = sl2i_malloc_array(n, sizeof(int64_t));
    sl2_status st = SL2_OK;
    if (!M->child_head || !M->child_next || !M->Lp || !M->Li || !M->Lx || !M->pos ||
        !M->rowmap || !M->upd || !supermap || !pinv) {
        st = SL2_ENOMEM_ERR(err, "the inertia workspace");
        goto done;
    }
    for (size_t k = 0; k < n; k++) {
        pinv[Perm[k]] = (int64_t)k;
    }
    /* P C P', lower triangle: entry (i, j) of C goes to column min, row max. */
    for (size_t j = 0; j < n; j++) {
        for (SuiteSparse_long q = Cp[j]; q < Cp[j + 1]; q++) {
            int64_t a = pinv[Ci[q]], b = pinv[j];
            M->Lp[(a < b ? a : b) + 1]++;
        }
    }
    for (size_t j = 0; j < n; j++) {
        M->Lp[j + 1] += M->Lp[j];
    }
    for (size_t j = 0; j < n; j++) {
        M->rowmap[j] = M->Lp[j]; /* fill pointer, reused */
    }
    for (size_t j = 0; j < n; j++) {
        for (SuiteSparse_long q = Cp[j]; q < Cp[j + 1]; q++) {
            int64_t a = pinv[Ci[q]], b = pinv[j];
            int64_t col = a < b ? a : b, row = a < b ? b : a;
            int64_t t = M->rowmap[col]++;
            M->Li[t] = row;
            M->pos[q] = t;
        }
    }
    /* Supernodal tree and the largest front. */
    size_t maxrow = 1;
    for (size_t s = 0; s < nsuper; s++) {
        for (SuiteSparse_long k = M->super[s]; k < M->super[s + 1]; k++) {
            supermap[k] = (int64_t)s;
        }
        M->child_head[s] = -1;
        size_t nsrow = (size_t)(M->pi[s + 1] - M->pi[s]);
        maxrow = nsrow > maxrow ? nsrow : maxrow;
    }
    for (size_t s = nsuper; s-- > 0;) {
        size_t nscol = (size_t)(M->super[s + 1] - M->super[s]);
        size_t nsrow = (size_t)(M->pi[s + 1] - M->pi[s]);
        if (nsrow > nscol) {
            int64_t parent = supermap[M->ls[M->pi[s] + (SuiteSparse_long)nscol]];
            M->child_next[s] = M->child_head[parent];
            M->child_head[parent] = (int64_t)s;
        } else {
            M->child_next[s] = -1;
        }
    }
    size_t fsz;
    if (sl2i_mul_overflow(maxrow, maxrow, &fsz)) {
        st = SL2_ERR(err, SL2_ELIMIT, NULL, "a frontal matrix of %zu rows is not representable", maxrow);
        goto done;
    }
    M->F = sl2i_malloc_array(fsz, sizeof(double));
    M->Y = sl2i_malloc_array(maxrow * MF_NB, sizeof(double));
    if (!M->F || !M->Y) {
        st = SL2_ENOMEM_ERR(err, "the frontal matrices of the inertia check");
        goto done;
    }
done:
    sl2i_free(supermap);
    sl2i_free(pinv);
    if (st != SL2_OK) {
        mfront_free(M);
        return st;
    }
    S->mf = M;
    return SL2_OK;
}

/* Eliminate the first nscol pivots of the ld x ld front F (lower triangle,
 * column-major) without pivoting; the trailing block becomes the Schur
 * complement. Counts negative pivots; false on a zero or non-finite one. */
static bool
front_ldl(double *F, size_t ld, size_t nscol, double *Y, int64_t *neg)
{
    for (size_t kb = 0; kb < nscol; kb += MF_NB) {
        size_t w = nscol - kb < MF_NB ? nscol - kb : MF_NB;
        double *P = F + kb + kb * ld;
        size_t nr = ld - kb;
        for (size_t j = 0; j < w; j++) {
            double *cj = P + j * ld;
            double d = cj[j];
            if (!(d != 0.0) || !isfinite(d)) {
                return false;
            }
            if (d < 0.0) {
                (*neg)++;
            }
            for (size_t t = j + 1; t < w; t++) {
                double f = cj[t] / d;
                double *ct = P + t * ld;
                for (size_t i = t; i < nr; i++) {
                    ct[i] -= f * cj[i];
                }
            }
            for (size_t i = j + 1; i < nr; i++) {
                cj[i] /= d;
            }
        }
        size_t m = nr - w;
        if (m == 0) {
            continue;
        }
        /* T -= L2 D L2' = Y+ Y+' - Y- Y-', Y = L2 sqrt|D|. */
        size_t npos = 0, nneg = 0;
        for (size_t j = 0; j < w; j++) {
            npos += P[j + j * ld] > 0.0;
        }
        size_t ip = 0;
        for (size_t j = 0; j < w; j++) {
            double d = P[j + j * ld];
            double sc = sqrt(fabs(d));
            size_t dst = d > 0.0 ? ip++ : npos + nneg++;
            const double *src = P + w + j * ld;
            double *y = Y + dst * m;
            for (size_t i = 0; i < m; i++) {
                y[i] = src[i] * sc;
            }
        }
        double *T = P + w + w * ld;
        if (npos) {
            cblas_dsyrk(CblasColMajor, CblasLower, CblasNoTrans, (int)m, (int)npos, -1.0, Y, (int)m,
                        1.0, T, (int)ld);
        }
        if (nneg) {
            cblas_dsyrk(CblasColMajor, CblasLower, CblasNoTrans, (int)m, (int)nneg, 1.0,
                        Y + npos * m, (int)m, 1.0, T, (int)ld);
        }
    }
    return true;
}

static sl2_status
inertia_multifrontal(solver *S, double tau, int64_t *count, bool *zero_pivot, sl2_error *err)
{
    if (!S->mf) {
        sl2_status st = mfront_build(S, err);
        if (st != SL2_OK) {
            return st;
        }
    }
    double ti0 = sl2i_now();
    mfront *M = S->mf;
    fill_c(S, tau);
    const double *Cx = S->C->x;
    size_t nnz = (size_t)((const SuiteSparse_long *)S->C->p)[S->n];
    for (size_t q = 0; q < nnz; q++) {
        M->Lx[M->pos[q]] = Cx[q];
    }
    int64_t neg = 0;
    bool ok = true;
    for (size_t s = 0; s < M->nsuper && ok; s++) {
        size_t k1 = (size_t)M->super[s], nscol = (size_t)M->super[s + 1] - k1;
        const SuiteSparse_long *rows = M->ls + M->pi[s];
        size_t nsrow = (size_t)(M->pi[s + 1] - M->pi[s]);
        double *F = M->F;
        for (size_t a = 0; a < nsrow; a++) {
            M->rowmap[rows[a]] = (int64_t)a;
        }
        memset(F, 0, nsrow * nsrow * sizeof(double));
        for (size_t j = 0; j < nscol; j++) {
            for (int64_t q = M->Lp[k1 + j]; q < M->Lp[k1 + j + 1]; q++) {
                F[(size_t)M->rowmap[M->Li[q]] + j * nsrow] += M->Lx[q];
            }
        }
        for (int64_t c = M->child_head[s]; c >= 0; c = M->child_next[c]) {
            size_t cn = (size_t)(M->super[c + 1] - M->super[c]);
            const SuiteSparse_long *crow = M->ls + M->pi[c] + cn;
            size_t m2 = (size_t)(M->pi[c + 1] - M->pi[c]) - cn;
            const double *U = M->upd[c];
            for (size_t b = 0; b < m2; b++) {
                size_t cb = (size_t)M->rowmap[crow[b]];
                for (size_t a = b; a < m2; a++) {
                    size_t ca = (size_t)M->rowmap[crow[a]];
                    if (ca >= cb) {
                        F[ca + cb * nsrow] += U[a + b * m2];
                    } else {
                        F[cb + ca * nsrow] += U[a + b * m2];
                    }
                }
            }
            sl2i_free(M->upd[c]);
            M->upd[c] = NULL;
        }
        ok = front_ldl(F, nsrow, nscol, M->Y, &neg);
        size_t m2 = nsrow - nscol;
        if (ok && m2 > 0) {
            double *U = sl2i_malloc_array(m2 * m2, sizeof(double));
            if (!U) {
                return SL2_ENOMEM_ERR(err, "an update matrix of the inertia check");
            }
            for (size_t b = 0; b < m2; b++) {
                memcpy(U + b * m2 + b, F + (nscol + b) * nsrow + nscol + b, (m2 - b) * sizeof(double));
            }
            M->upd[s] = U;
        }
    }
    for (size_t s = 0; s < M->nsuper; s++) {
        sl2i_free(M->upd[s]);
        M->upd[s] = NULL;
    }
    if (TRACE) {
        fprintf(stderr, "inertia (multifrontal): tau %g neg %lld ok %d %.3f s\n", tau, (long long)neg, ok, sl2i_now() - ti0);
    }
    *zero_pivot = !ok;
    *count = neg;
    return SL2_OK;
}

/* Eigenvalues below tau: multifrontal when the supernodal structure of the
 * shift factor is at hand, CHOLMOD's simplicial LDL' otherwise. */
static sl2_status
inertia_below(solver *S, double tau, int64_t *count, bool *zero_pivot, sl2_error *err)
{
    if (S->L && S->L->is_super && !S->force_simplicial) {
        return inertia_multifrontal(S, tau, count, zero_pivot, err);
    }
    return inertia_simplicial(S, tau, count, zero_pivot, err);
}

/* ---------------------------------------------------------------- ARPACK */

static void
window_free(solver *S)
{
    sl2i_free(S->lam);
    sl2i_free(S->vec);
    S->lam = NULL;
    S->vec = NULL;
    S->got = 0;
}

/* y = C^-1 x with the shift factor. */
static sl2_status
shift_solve(solver *S, const double *x, double *y, sl2_error *err)
{
    double ts0 = sl2i_now();
    cholmod_dense b = {S->n, 1, S->n, S->n, (void *)x, NULL, CHOLMOD_REAL, CHOLMOD_DOUBLE};
    if (!cholmod_l_solve2(CHOLMOD_A, S->L, &b, NULL, &S->X, NULL, &S->Y, &S->E, &S->cc)) {
        if (S->cc.status == CHOLMOD_OUT_OF_MEMORY) {
            return SL2_ENOMEM_ERR(err, "the CHOLMOD solve workspace");
        }
        return SL2_ERR(err, SL2_ENUMERIC, NULL, "CHOLMOD solve failed (status %d)", S->cc.status);
    }
    memcpy(y, S->X->x, S->n * sizeof(double));
    S->solves++;
    S->t_solve += sl2i_now() - ts0;
    return SL2_OK;
}

/* y <- P y with P = I - F F' B, the B-orthogonal projector onto the
 * complement of the f found vectors F = S->vec (deflation, "locking"). */
static void
deflate(solver *S, double *y, double *coef)
{
    size_t n = S->n, f = S->got;
    if (f == 0) {
        return;
    }
    sl2_operator_apply(S->op, SL2_MASS, y, S->tmp);
    cblas_dgemv(CblasColMajor, CblasTrans, (int)n, (int)f, 1.0, S->vec, (int)n, S->tmp, 1, 0.0,
                coef, 1);
    cblas_dgemv(CblasColMajor, CblasNoTrans, (int)n, (int)f, -1.0, S->vec, (int)n, coef, 1, 1.0,
                y, 1);
}

/* One ARPACK run for the nev smallest eigenpairs in the B-orthogonal
 * complement of the pairs found so far (S->lam, S->vec; none on the first
 * run), i.e. with OP = P C^-1 B. P commutes with C^-1 B on exact
 * eigenvectors, so the spectrum of OP is that of C^-1 B with the found
 * pairs sent to 0 (out of ARPACK's "LM" reach). New pairs are merged into
 * S->lam/S->vec in ascending order. */
static sl2_status
run_arpack(solver *S, int nev, int ncv, uint64_t seed, double sigma, sl2_error *err)
{
    size_t n = S->n, f = S->got;
    a_int an = (a_int)n;
    const sl2_eigen_opts *o = S->o;
    size_t nv;
    if (sl2i_mul_overflow(n, (size_t)ncv, &nv)) {
        return SL2_ERR(err, SL2_ELIMIT, NULL, "%zu vertices x %d Lanczos vectors is not representable", n, ncv);
    }
    if (nv > sl2i_memory_cap() / sizeof(double)) {
        /* the n x ncv basis alone is more than this process can hold: a k
         * too large for the mesh, not a passing shortage (SL2_ENOMEM) */
        return SL2_ERR(err, SL2_ELIMIT, NULL,
                       "k = %d on %zu vertices needs %.1f GB for ARPACK's %d Lanczos vectors, more "
                       "than this machine can allocate; choose a smaller k",
                       o->k, n, (double)nv * sizeof(double) / 1e9, ncv);
    }
    a_int lworkl = ncv * (ncv + 8);
    double *v = sl2i_malloc_array(nv, sizeof(double));
    double *workd = sl2i_malloc_array(3 * n, sizeof(double));
    double *workl = sl2i_malloc_array((size_t)lworkl, sizeof(double));
    double *resid = sl2i_malloc_array(n, sizeof(double));
    double *d = sl2i_malloc_array((size_t)nev + 1, sizeof(double));
    double *coef = sl2i_malloc_array(f + 1, sizeof(double));
    a_int *select = sl2i_calloc((size_t)ncv, sizeof(a_int));
    double *nlam = NULL, *nvec = NULL;
    size_t *idx = NULL;
    sl2_status s = SL2_OK;
    if (!v || !workd || !workl || !resid || !d || !coef || !select) {
        s = SL2_ENOMEM_ERR(err, "the ARPACK workspace");
        goto done;
    }
    uint64_t st = seed;
    for (size_t i = 0; i < n; i++) {
        resid[i] = (double)(splitmix64(&st) >> 11) * 0x1.0p-52 - 1.0; /* [-1, 1) */
    }
    deflate(S, resid, coef);
    a_int iparam[11] = {0};
    a_int ipntr[14] = {0};
    iparam[0] = 1; /* exact shifts */
    iparam[2] = o->max_restarts;
    iparam[6] = 3; /* shift-invert */
    a_int ido = 0, info = 1; /* info = 1: resid is the start vector */
    double expect = 3.0 * ncv;
    int solves0 = S->solves;

    double t0 = sl2i_now();
    double tsolve0 = S->t_solve, tb0 = S->t_bapply;
    pthread_mutex_lock(&arpack_lock);
    for (;;) {
        dsaupd_c(&ido, "G", an, "LM", nev, o->tol, resid, ncv, v, an, iparam, ipntr, workd,
                 workl, lworkl, &info);
        if (ido == -1 || ido == 1) {
            double *x = workd + ipntr[0] - 1, *y = workd + ipntr[1] - 1;
            double *bx = S->tmp2;
            if (ido == -1) {
                sl2_operator_apply(S->op, SL2_MASS, x, bx);
            } else {
                bx = workd + ipntr[2] - 1; /* ARPACK already has B x */
            }
            s = shift_solve(S, bx, y, err);
            if (s != SL2_OK) {
                break;
            }
            deflate(S, y, coef);
            if (report(S, 0.05 + 0.85 * fmin(1.0, (S->solves - solves0) / expect))) {
                s = SL2_ERR(err, SL2_ECANCELED, NULL, "the eigen-solve was canceled by the progress callback after %d solves", S->solves);
                break;
            }
        } else if (ido == 2) {
            double tb = TRACE ? sl2i_now() : 0.0;
            sl2_operator_apply(S->op, SL2_MASS, workd + ipntr[0] - 1, workd + ipntr[1] - 1);
            if (TRACE) {
                S->t_bapply += sl2i_now() - tb;
                S->n_bapply++;
            }
        } else {
            break;
        }
    }
    S->iterations += iparam[2];
    if (s == SL2_OK) {
        if (info == 1) {
            if (err) {
                err->detail = info;
            }
            s = SL2_ERR(err, SL2_ENOCONV, NULL,
                        "ARPACK did not converge for k=%d after %d restarts (%d of %d pairs converged); try a larger ncv (now %d), more restarts (max_restarts) or a smaller k",
                        o->k, (int)iparam[2], (int)iparam[4], nev, ncv);
        } else if (info == 3) {
            if (err) {
                err->detail = info;
            }
            s = SL2_ERR(err, SL2_ENOCONV, NULL,
                        "ARPACK could not apply shifts for k=%d with ncv=%d; try a larger ncv or a smaller k", o->k, ncv);
        } else if (info != 0) {
            if (err) {
                err->detail = info;
            }
            s = SL2_ERR(err, SL2_EINTERNAL, NULL, "ARPACK dsaupd failed with info = %d (n=%zu, nev=%d, ncv=%d)", (int)info, n, nev, ncv);
        }
    }
    if (s == SL2_OK) {
        a_int rinfo = 0;
        /* z = v is allowed: dseupd writes the Ritz vectors over V's first columns. */
        dseupd_c(1, "A", select, d, v, an, sigma, "G", an, "LM", nev, o->tol, resid, ncv, v, an,
                 iparam, ipntr, workd, workl, lworkl, &rinfo);
        if (rinfo != 0) {
            if (err) {
                err->detail = rinfo;
            }
            s = SL2_ERR(err, SL2_ENOCONV, NULL, "ARPACK dseupd failed with info = %d for k=%d; try a larger ncv (now %d) or a smaller k", (int)rinfo, o->k, ncv);
        }
    }
    pthread_mutex_unlock(&arpack_lock);
    S->t_arpack += sl2i_now() - t0;
    if (TRACE) {
        double tt = sl2i_now() - t0;
        fprintf(stderr, "arpack: deflated %zu nev %d ncv %d tol %g info %d iters %d nconv %d solves %d (solve %.3f s, %.2f ms each; B products %.3f s; rest %.3f s) %.3f s\n", f, nev, ncv, o->tol, (int)info, (int)iparam[2], (int)iparam[4], S->solves - solves0, S->t_solve - tsolve0, 1e3 * (S->t_solve - tsolve0) / (S->solves - solves0), S->t_bapply - tb0, tt - (S->t_solve - tsolve0) - (S->t_bapply - tb0), tt);
    }
    if (s != SL2_OK) {
        goto done;
    }
    int nconv = iparam[4] < nev ? (int)iparam[4] : nev;
    if (nconv < nev) {
        s = SL2_ERR(err, SL2_ENOCONV, NULL,
                    "ARPACK converged %d of %d pairs for k=%d; try a larger ncv (now %d), more restarts (max_restarts) or a smaller k", nconv, nev, o->k, ncv);
        goto done;
    }
    /* Merge the new pairs (sorted by an index; nev is small) with the found ones. */
    size_t tot = f + (size_t)nconv;
    idx = sl2i_malloc_array((size_t)nconv, sizeof(size_t));
    nlam = sl2i_malloc_array(tot, sizeof(double));
    nvec = f > 0 ? sl2i_malloc_array(n * tot, sizeof(double)) : NULL;
    if (!idx || !nlam || (f > 0 && !nvec)) {
        s = SL2_ENOMEM_ERR(err, "the eigenvectors");
        goto done;
    }
    for (int i = 0; i < nconv; i++) {
        size_t t = (size_t)i;
        while (t > 0 && d[idx[t - 1]] > d[i]) {
            idx[t] = idx[t - 1];
            t--;
        }
        idx[t] = (size_t)i;
    }
    if (f == 0) {
        /* First run: sort V's first nconv columns in place (cycles of the
         * permutation, one spare column) instead of copying them. */
        bool *done_col = sl2i_calloc((size_t)nconv, sizeof(bool));
        if (!done_col) {
            s = SL2_ENOMEM_ERR(err, "the eigenvectors");
            goto done;
        }
        for (size_t start = 0; start < (size_t)nconv; start++) {
            if (done_col[start] || idx[start] == start) {
                done_col[start] = true;
                continue;
            }
            memcpy(S->tmp, v + start * n, n * sizeof(double));
            size_t j = start;
            for (;;) {
                done_col[j] = true;
                size_t k = idx[j];
                if (k == start) {
                    memcpy(v + j * n, S->tmp, n * sizeof(double));
                    break;
                }
                memcpy(v + j * n, v + k * n, n * sizeof(double));
                j = k;
            }
        }
        sl2i_free(done_col);
        for (int t = 0; t < nconv; t++) {
            nlam[t] = d[idx[t]];
        }
        double *shrunk = sl2i_realloc(v, n * (size_t)nconv * sizeof(double));
        window_free(S);
        S->vec = shrunk ? shrunk : v;
        v = NULL;
        S->lam = nlam;
        S->got = tot;
        nlam = NULL;
        goto done;
    }
    size_t a = 0, b = 0;
    for (size_t t = 0; t < tot; t++) {
        const double *src;
        if (b >= (size_t)nconv || (a < f && S->lam[a] <= d[idx[b]])) {
            nlam[t] = S->lam[a];
            src = S->vec + a * n;
            a++;
        } else {
            nlam[t] = d[idx[b]];
            src = v + idx[b] * n;
            b++;
        }
        memcpy(nvec + t * n, src, n * sizeof(double));
    }
    window_free(S);
    S->lam = nlam;
    S->vec = nvec;
    S->got = tot;
    nlam = NULL;
    nvec = NULL;
done:
    sl2i_free(idx);
    sl2i_free(nlam);
    sl2i_free(nvec);
    sl2i_free(v);
    sl2i_free(workd);
    sl2i_free(workl);
    sl2i_free(resid);
    sl2i_free(d);
    sl2i_free(coef);
    sl2i_free(select);
    return s;
}

/* The most pairs a window of m = k + 1 may grow to so as not to cut a
 * cluster: room for a sphere's (multiplicity 2l + 1 <= 2 sqrt(m) + 1 at
 * the window's end), not for a cluster that is a fair part of the
 * spectrum (n sheets sharing one edge: multiplicity n - 1), which would
 * end in a dense solve of any size. */
#define CLUSTER_SLACK 64

static size_t
cluster_cap(size_t m)
{
    return m + (m > CLUSTER_SLACK ? m : CLUSTER_SLACK);
}

/* The largest problem solved densely (two n x n matrices: 400 MB) */
#define DENSE_MAX 5000

/* All n pairs by dense LAPACK (tiny problems only). */
static sl2_status
run_dense(solver *S, sl2_error *err)
{
    size_t n = S->n, nn;
    if (n > DENSE_MAX) {
        return SL2_ERR(err, SL2_ELIMIT, NULL,
                       "the eigen-solve would need all %zu eigenpairs of this surface by dense LAPACK, which "
                       "specl2 does only up to %d vertices; choose k below about %zu (half the vertex count, "
                       "where ARPACK solves it)",
                       n, DENSE_MAX, n > 8 ? (n - 6) / 2 : 1);
    }
    if (sl2i_mul_overflow(n, n, &nn)) {
        return SL2_ERR(err, SL2_ELIMIT, NULL, "a dense %zu x %zu eigenproblem is not representable", n, n);
    }
    double t0 = sl2i_now();
    double *Ad = sl2i_calloc(nn, sizeof(double));
    double *Bd = sl2i_calloc(nn, sizeof(double));
    double *w = sl2i_malloc_array(n, sizeof(double));
    sl2_status s = SL2_OK;
    if (!Ad || !Bd || !w) {
        s = SL2_ENOMEM_ERR(err, "a dense eigenproblem");
        goto done;
    }
    for (int which = 0; which < 2; which++) {
        const int64_t *p, *ri;
        const double *x;
        sl2_operator_matrix(S->op, which ? SL2_MASS : SL2_STIFFNESS, &p, &ri, &x);
        double *M = which ? Bd : Ad;
        for (size_t j = 0; j < n; j++) {
            for (int64_t q = p[j]; q < p[j + 1]; q++) {
                M[j * n + (size_t)ri[q]] = x[q]; /* upper triangle, column-major */
            }
        }
    }
    lapack_int info = LAPACKE_dsygvd(LAPACK_COL_MAJOR, 1, 'V', 'U', (lapack_int)n, Ad,
                                     (lapack_int)n, Bd, (lapack_int)n, w);
    if (info != 0) {
        if (err) {
            err->detail = info;
        }
        s = SL2_ERR(err, SL2_ENUMERIC, NULL, "LAPACK dsygvd failed with info = %d on the dense %zu-vertex problem", (int)info, n);
        goto done;
    }
    window_free(S);
    S->lam = w;
    S->vec = Ad;
    S->got = n;
    w = NULL;
    Ad = NULL;
done:
    S->t_arpack += sl2i_now() - t0;
    sl2i_free(Ad);
    sl2i_free(Bd);
    sl2i_free(w);
    return s;
}

/* --------------------------------------------------------- post-process */

/* B-orthonormalise the c columns of phi by Cholesky QR (G = Phi' B Phi = R'R,
 * Phi <- Phi R^-1; a second pass when the input was not orthonormal to 1e-8),
 * residuals, sign normalisation. G is one dgemm
 * on B Phi (n x c scratch) rather than c dgemv sweeps over Phi: Phi is read
 * once per pass instead of c/2 times. */
static sl2_status
finish_vectors(solver *S, sl2_eigen *e, sl2_error *err)
{
    size_t n = e->n, c = e->count, nc;
    if (sl2i_mul_overflow(n, c, &nc)) {
        return SL2_ERR(err, SL2_ELIMIT, NULL, "%zu vertices x %zu eigenvectors is not representable", n, c);
    }
    double *G = sl2i_malloc_array(c * c, sizeof(double));
    double *BP = sl2i_malloc_array(nc, sizeof(double));
    double *ax = sl2i_malloc_array(n, sizeof(double));
    sl2_status s = SL2_OK;
    if (!G || !BP || !ax) {
        s = SL2_ENOMEM_ERR(err, "the orthonormalisation workspace");
        goto done;
    }
    for (int pass = 0; pass < 2; pass++) {
        for (size_t j = 0; j < c; j++) {
            sl2_operator_apply(S->op, SL2_MASS, e->phi + j * n, BP + j * n);
        }
        cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, (int)c, (int)c, (int)n, 1.0, e->phi,
                    (int)n, BP, (int)n, 0.0, G, (int)c);
        /* CholQR leaves Phi' B Phi - I at ~eps cond(Phi)^2: when the input
         * is already orthonormal to 1e-8 (ARPACK's vectors are, to ~1e-13)
         * one pass reaches rounding level and the second is skipped. */
        double dev = 0.0;
        for (size_t j = 0; j < c; j++) {
            for (size_t i = 0; i <= j; i++) {
                dev = fmax(dev, fabs(G[i + j * c] - (i == j ? 1.0 : 0.0)));
            }
        }
        lapack_int info = LAPACKE_dpotrf(LAPACK_COL_MAJOR, 'U', (lapack_int)c, G, (lapack_int)c);
        if (info != 0) {
            s = SL2_ERR(err, SL2_ENUMERIC, NULL,
                        "the computed eigenvectors are linearly dependent (B-Gram matrix not positive definite at column %d); try a larger ncv", (int)info);
            goto done;
        }
        cblas_dtrsm(CblasColMajor, CblasRight, CblasUpper, CblasNoTrans, CblasNonUnit, (int)n,
                    (int)c, 1.0, G, (int)c, e->phi, (int)n);
        if (dev < 1e-8) {
            break;
        }
    }
    double *bx = BP;
    for (size_t j = 0; j < c; j++) {
        double *x = e->phi + j * n;
        size_t imax = 0;
        double amax = -1.0;
        for (size_t i = 0; i < n; i++) {
            if (fabs(x[i]) > amax) {
                amax = fabs(x[i]);
                imax = i;
            }
        }
        if (x[imax] < 0.0) {
            for (size_t i = 0; i < n; i++) {
                x[i] = -x[i];
            }
        }
        sl2_operator_apply(S->op, SL2_MASS, x, bx);
        sl2_operator_apply(S->op, SL2_STIFFNESS, x, ax);
        double r2 = 0.0, b2 = 0.0, lam = e->lambda[j];
        for (size_t i = 0; i < n; i++) {
            double r = ax[i] - lam * bx[i];
            r2 += r * r;
            b2 += bx[i] * bx[i];
        }
        e->residual[j] = b2 > 0.0 ? sqrt(r2 / b2) : sqrt(r2);
    }
done:
    sl2i_free(G);
    sl2i_free(BP);
    sl2i_free(ax);
    return s;
}

/* ---------------------------------------------------------------- driver */

static void
solver_finish(solver *S)
{
    window_free(S);
    mfront_free(S->mf);
    S->mf = NULL;
    sl2i_free(S->tmp);
    sl2i_free(S->tmp2);
    if (S->cc_started) {
        cholmod_l_free_dense(&S->X, &S->cc);
        cholmod_l_free_dense(&S->Y, &S->cc);
        cholmod_l_free_dense(&S->E, &S->cc);
        cholmod_l_free_factor(&S->L, &S->cc);
        cholmod_l_free_factor(&S->Ls, &S->cc);
        cholmod_l_free_sparse(&S->C, &S->cc);
        cholmod_l_finish(&S->cc);
    }
}

static int
auto_ncv(int nev)
{
    int a = 2 * nev + 1, b = nev + 20;
    return a > b ? a : b;
}

sl2_status
sl2_eigen_solve(const sl2_operator *op, const sl2_eigen_opts *opts, sl2_eigen **out,
                sl2_error *err)
{
    if (!out) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_eigen_solve: NULL output pointer");
    }
    *out = NULL;
    if (!op) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_eigen_solve: NULL operator");
    }
    sl2_eigen_opts defaults;
    if (!opts) {
        sl2_eigen_opts_init(&defaults);
        opts = &defaults;
    }
    size_t n = sl2_operator_size(op);
    if (opts->k < 1) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "k = %d eigenpairs were asked for; k must be at least 1", opts->k);
    }
    if ((size_t)opts->k + 1 >= n) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "k = %d needs k+1 = %d eigenpairs; a mesh of %zu vertices gives at most %zu (all but its "
                       "largest); choose k <= %zu",
                       opts->k, opts->k + 1, n, n >= 1 ? n - 1 : 0, n >= 2 ? n - 2 : 0);
    }
    if (n > (size_t)INT_MAX / 3) {
        return SL2_ERR(err, SL2_ELIMIT, NULL, "the mesh has %zu vertices; the eigen-solver handles at most %d", n, INT_MAX / 3);
    }
    if (!(opts->tol >= 0.0) || opts->max_restarts < 1 || opts->ncv < 0 || !isfinite(opts->sigma) ||
        !(opts->cluster_rtol >= 0.0)) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "eigen options out of range (tol %g >= 0, max_restarts %d >= 1, ncv %d >= 0, finite sigma %g, cluster_rtol %g >= 0 are required)",
                       opts->tol, opts->max_restarts, opts->ncv, opts->sigma, opts->cluster_rtol);
    }

    double t_start = sl2i_now();
    solver S;
    memset(&S, 0, sizeof(S));
    S.op = op;
    S.o = opts;
    S.n = n;
    sl2_eigen *e = NULL;
    sl2_status s = SL2_OK;
    S.tmp = sl2i_malloc_array(n, sizeof(double));
    S.tmp2 = sl2i_malloc_array(n, sizeof(double));
    if (!S.tmp || !S.tmp2) {
        s = SL2_ENOMEM_ERR(err, "eigen-solver scratch");
        goto fail;
    }
    cholmod_l_start(&S.cc);
    S.cc_started = true;
    S.cc.print = 0;
    s = build_c(&S, err);
    if (s != SL2_OK) {
        goto fail;
    }
    if (report(&S, 0.0)) {
        s = SL2_ERR(err, SL2_ECANCELED, NULL, "the eigen-solve was canceled by the progress callback before it started");
        goto fail;
    }

    size_t m = (size_t)opts->k + 1;
    /* The first run asks for m + extra pairs: ARPACK then converges the
     * window's last cluster against a gap instead of splitting it, and a
     * cluster that straddles the end of the window is found in the same
     * run rather than by a second, deflated one (163,842-vertex sphere,
     * k = 30: 152 solves in one run against 128 + 43 in two). */
    int extra = (int)m / 5 > 2 ? (int)m / 5 : 2;
    if (TRACE && getenv("SL2_NEV_EXTRA")) {
        extra = atoi(getenv("SL2_NEV_EXTRA"));
    }
    if (opts->ncv > 0 && extra > opts->ncv - (int)m - 2) {
        extra = opts->ncv - (int)m - 2 > 0 ? opts->ncv - (int)m - 2 : 0; /* the caller's ncv holds */
    }
    if ((size_t)auto_ncv((int)m + extra) + 2 >= n) {
        extra = 0; /* small problems: the margin would tip them into the dense path */
    }
    int need = (int)m + extra; /* pairs to ask for next */
    int64_t inertia = -1;
    double tau = 0.0;
    size_t c = m;
    bool accepted = false;
    for (int attempt = 0; attempt < MAX_ATTEMPTS && !accepted; attempt++) {
        /* First run: the caller's ncv. Later runs are deflated against the
         * pairs found so far and look only for the missing ones. */
        int ncv = (attempt == 0 && opts->ncv > 0) ? opts->ncv : auto_ncv(need);
        if (ncv <= need + 1) {
            ncv = need + 2;
        }
        bool dense = (size_t)ncv + S.got >= n || (size_t)need + S.got + 2 > n;
        if (dense) {
            s = run_dense(&S, err);
        } else {
            if (!S.L) {
                s = factor_shift(&S, opts->sigma, err);
                if (s == SL2_OK && report(&S, 0.05)) {
                    s = SL2_ERR(err, SL2_ECANCELED, NULL, "the eigen-solve was canceled by the progress callback after the factorisation");
                }
                if (s != SL2_OK) {
                    goto fail;
                }
            }
            s = run_arpack(&S, need, ncv, 0x5EC12ull + (uint64_t)attempt, opts->sigma, err);
        }
        if (s != SL2_OK) {
            goto fail;
        }
        double tv = sl2i_now();
        /* Never cut a cluster (of what was found so far). */
        c = m;
        while (opts->complete && c < S.got && same_cluster(S.lam[c - 1], S.lam[c], opts->cluster_rtol)) {
            c++;
        }
        if (!opts->complete || c == n) {
            accepted = true; /* unchecked, or (dense) every eigenpair is known */
            S.t_verify += sl2i_now() - tv;
            break;
        }
        /* Certificate: no eigenvalue is missing below lambda_{c-1}, and none
         * lies within cluster_rtol above it (so the cluster ends at c): the
         * count below tau = lambda_{c-1} (1 + cluster_rtol) must be c. The
         * absolute/relative floor keeps tau clear of lambda_{c-1} itself. */
        double lc = S.lam[c - 1];
        double delta = fmax(opts->cluster_rtol * fabs(lc), fmax(1e-9, 1e-9 * fabs(lc)));
        tau = lc + delta;
        bool zero = false;
        s = inertia_below(&S, tau, &inertia, &zero, err);
        if (s == SL2_OK && zero) {
            /* tau hit an eigenvalue numerically; move it. */
            tau = lc + 2.0 * delta;
            s = inertia_below(&S, tau, &inertia, &zero, err);
        }
        S.t_verify += sl2i_now() - tv;
        if (s != SL2_OK) {
            goto fail;
        }
        if (TRACE) {
            fprintf(stderr, "window: got %zu c %zu inertia %lld zero %d lam[c-1] %.17g tau %.17g\n", S.got, c, (long long)inertia, zero, lc, tau);
        }
        if (!zero && inertia == (int64_t)c) {
            accepted = true;
            break;
        }
        if (zero || inertia < (int64_t)c || S.got == n) {
            if (err) {
                err->detail = (long)inertia;
            }
            s = SL2_ERR(err, SL2_ENUMERIC, NULL,
                        "inertia counts %lld eigenvalues below tau = %.17g but %zu were computed; A and B are numerically unreliable (check the mesh for near-degenerate triangles)",
                        (long long)inertia, tau, c);
            goto fail;
        }
        /* inertia - c eigenvalues below tau are missing: members of a cluster
         * ARPACK returned only in part, or the rest of a cluster that goes on
         * past lambda_{c-1}. They are the smallest eigenvalues in the
         * complement of what was found, so a deflated run finds them. */
        need = (int)(inertia - (int64_t)c);
        if ((size_t)inertia > cluster_cap(m)) {
            s = SL2_ERR(err, SL2_ENUMERIC, NULL,
                        "eigenvalue %.6g repeats too often: %lld eigenvalues lie below %.6g, more than the %zu "
                        "pairs that k = %d may grow to so as not to cut a cluster; such a spectrum gives no "
                        "stable embedding (a surface of many sheets sharing one edge does this: check the "
                        "mesh's non-manifold edges)",
                        lc, (long long)inertia, tau, cluster_cap(m), opts->k);
            goto fail;
        }
        if (report(&S, 0.9)) {
            s = SL2_ERR(err, SL2_ECANCELED, NULL, "the eigen-solve was canceled by the progress callback");
            goto fail;
        }
    }
    if (!accepted) {
        s = SL2_ERR(err, SL2_ENOCONV, NULL,
                    "eigen-solver could not certify the %zu smallest eigenpairs after %d attempts (inertia counts %lld below tau = %g); try a larger ncv, more restarts or a smaller k",
                    m, MAX_ATTEMPTS, (long long)inertia, tau);
        goto fail;
    }

    /* The factors are no longer needed: free them before the result grows. */
    mfront_free(S.mf);
    S.mf = NULL;
    cholmod_l_free_factor(&S.L, &S.cc);
    cholmod_l_free_factor(&S.Ls, &S.cc);
    double tv = sl2i_now();
    s = sl2i_eigen_alloc(n, c, &e, err);
    if (s != SL2_OK) {
        goto fail;
    }
    memcpy(e->lambda, S.lam, c * sizeof(double));
    /* Hand the window's vectors over instead of copying n x c doubles. */
    sl2i_free(e->phi);
    e->phi = S.vec;
    if (S.got > c) {
        double *shrunk = sl2i_realloc(S.vec, n * c * sizeof(double));
        e->phi = shrunk ? shrunk : S.vec;
    }
    S.vec = NULL;
    window_free(&S);
    double tfin = sl2i_now();
    s = finish_vectors(&S, e, err);
    if (s != SL2_OK) {
        goto fail;
    }
    if (TRACE) {
        fprintf(stderr, "finish_vectors: %zu vectors %.3f s\n", c, sl2i_now() - tfin);
    }
    S.t_verify += sl2i_now() - tv;
    e->iterations = S.iterations;
    e->solves = S.solves;
    e->sigma = opts->sigma;
    e->lumped = sl2_operator_lumped(op);
    e->inertia_count = opts->complete ? inertia : -1;
    e->inertia_tau = opts->complete && inertia >= 0 ? tau : 0.0;
    e->timings.factor_s = S.t_factor;
    e->timings.arpack_s = S.t_arpack;
    e->timings.verify_s = S.t_verify;
    solver_finish(&S);
    e->timings.total_s = sl2i_now() - t_start;
    report(&S, 1.0);
    *out = e;
    return SL2_OK;
fail:
    sl2_eigen_destroy(e);
    solver_finish(&S);
    return s;
}

sl2_status
sl2i_eigen_inertia(const sl2_operator *op, double tau, bool multifrontal, int64_t *count,
                   sl2_error *err)
{
    solver S;
    memset(&S, 0, sizeof(S));
    sl2_eigen_opts o;
    sl2_eigen_opts_init(&o);
    S.op = op;
    S.o = &o;
    S.n = sl2_operator_size(op);
    S.force_simplicial = !multifrontal;
    cholmod_l_start(&S.cc);
    S.cc_started = true;
    S.cc.print = 0;
    sl2_status s = build_c(&S, err);
    if (s == SL2_OK) {
        s = factor_shift(&S, o.sigma, err);
    }
    bool zero = false;
    if (s == SL2_OK) {
        s = inertia_below(&S, tau, count, &zero, err);
    }
    if (s == SL2_OK && zero) {
        s = SL2_ERR(err, SL2_ENUMERIC, NULL, "A - tau B has a zero pivot at tau = %g", tau);
    }
    solver_finish(&S);
    return s;
}
