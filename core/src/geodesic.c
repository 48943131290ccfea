/* core/src/geodesic.c: geodesic distance by the heat method (Crane,
 * Weischedel, Wardetzky, "Geodesics in heat", ACM TOG 2013), on CHOLMOD.
 *
 * Matrices (surf_int.h): A cotangent stiffness, B lumped mass, file units.
 *   heat    (B + t A) u = delta_S                  Neumann (natural) condition
 *           the same with rows/columns of boundary vertices replaced by the
 *           identity and u = 0 there                Dirichlet; the two averaged
 *   Poisson A phi = b, b_i = sum_T a_T X_T . g_i,  X = -grad u / |grad u|
 *           A is singular (constants); vertex 0 is grounded (row and column
 *           replaced by the identity, phi_0 = 0). The system is consistent
 *           (sum_i b_i = 0 because sum_i g_i = 0 per triangle), so this gives
 *           the exact solution up to the constant, removed by the shift.
 * Each matrix is factored once (LL', supernodal when CHOLMOD chooses), and
 * a per-call cholmod_common is used for the solves, so a built object can be
 * used from several threads at once.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cholmod.h>

#include "sl2/surface.h"
#include "eigen_int.h"
#include "surf_int.h"

struct sl2_geodesic {
    sl2i_fem fem;
    double t;
    cholmod_common cc;      /* owns the factors' allocations (same malloc hooks) */
    cholmod_factor *heat_n; /* B + tA, Neumann */
    cholmod_factor *heat_d; /* B + tA, Dirichlet on the boundary; NULL when closed */
    cholmod_factor *poisson;
};

void
sl2_geodesic_opts_init(sl2_geodesic_opts *opts)
{
    opts->t_factor = 1.0;
    opts->boundary_average = true;
}

/* Upper triangle of alpha B + beta A, with the rows/columns of the vertices
 * with fixed[i] != 0 replaced by the identity. */
static cholmod_sparse *
assemble(const sl2i_fem *f, double alpha, double beta, const uint8_t *fixed, cholmod_common *cc)
{
    size_t nz = 6 * f->nf + f->nv;
    cholmod_triplet *T = cholmod_l_allocate_triplet(f->nv, f->nv, nz, 1, CHOLMOD_REAL, cc);
    if (!T) {
        return NULL;
    }
    int64_t *I = T->i, *J = T->j;
    double *X = T->x;
    size_t k = 0;
    for (size_t t = 0; t < f->nf; t++) {
        const int32_t *v = f->tri + 3 * t;
        const double *g = f->g + 9 * t;
        for (int a = 0; a < 3; a++) {
            for (int b = a; b < 3; b++) {
                int32_t i = v[a], j = v[b];
                if (fixed && (fixed[i] || fixed[j])) {
                    continue;
                }
                double val = beta * f->farea[t] *
                             (g[3 * a] * g[3 * b] + g[3 * a + 1] * g[3 * b + 1] +
                              g[3 * a + 2] * g[3 * b + 2]);
                I[k] = i < j ? i : j;
                J[k] = i < j ? j : i;
                X[k] = val;
                k++;
            }
        }
    }
    for (size_t i = 0; i < f->nv; i++) {
        I[k] = (int64_t)i;
        J[k] = (int64_t)i;
        X[k] = (fixed && fixed[i]) ? 1.0 : alpha * f->mass[i];
        k++;
    }
    T->nnz = k;
    cholmod_sparse *S = cholmod_l_triplet_to_sparse(T, k, cc);
    cholmod_l_free_triplet(&T, cc);
    return S;
}

static cholmod_factor *
factor(cholmod_sparse *S, cholmod_common *cc)
{
    if (!S) {
        return NULL;
    }
    cholmod_factor *L = sl2i_cholmod_analyze(S, cc); /* deterministic under concurrency */
    if (L && (!cholmod_l_factorize(S, L, cc) || cc->status != CHOLMOD_OK)) {
        cholmod_l_free_factor(&L, cc);
    }
    cholmod_l_free_sparse(&S, cc);
    return L;
}

sl2_status
sl2_geodesic_build(const sl2_mesh *m, const sl2_geodesic_opts *opts, sl2_geodesic **out,
                   sl2_error *err)
{
    *out = NULL;
    sl2_geodesic_opts o;
    sl2_geodesic_opts_init(&o);
    if (opts) {
        o = *opts;
    }
    if (!(o.t_factor > 0) || !isfinite(o.t_factor)) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "geodesic heat time factor is %g; it must be a positive number (1 is the "
                       "usual choice)",
                       o.t_factor);
    }
    sl2_geodesic *g = sl2i_calloc(1, sizeof(*g));
    if (!g) {
        return SL2_ENOMEM_ERR(err, "the geodesic solver");
    }
    sl2_status st = sl2i_fem_build(m, &g->fem, err);
    if (st != SL2_OK) {
        sl2i_free(g);
        return st;
    }
    cholmod_l_start(&g->cc);
    g->cc.print = 0;
    g->cc.error_handler = NULL;
    g->t = o.t_factor * g->fem.mean_edge * g->fem.mean_edge;
    const char *which = "heat";
    bool ok = (g->heat_n = factor(assemble(&g->fem, 1.0, g->t, NULL, &g->cc), &g->cc)) != NULL;
    if (ok && o.boundary_average && g->fem.nboundary > 0 && g->fem.nboundary < g->fem.nv) {
        which = "Dirichlet heat";
        ok = (g->heat_d = factor(assemble(&g->fem, 1.0, g->t, g->fem.boundary, &g->cc),
                                 &g->cc)) != NULL;
    }
    if (ok) {
        which = "Poisson";
        uint8_t *ground = sl2i_calloc(g->fem.nv, 1);
        if (!ground) {
            sl2_geodesic_destroy(g);
            return SL2_ENOMEM_ERR(err, "the geodesic solver");
        }
        ground[0] = 1;
        g->poisson = factor(assemble(&g->fem, 0.0, 1.0, ground, &g->cc), &g->cc);
        sl2i_free(ground);
    }
    if (!ok || !g->poisson) {
        int status = g->cc.status;
        sl2_geodesic_destroy(g);
        if (status == CHOLMOD_OUT_OF_MEMORY) {
            return SL2_ENOMEM_ERR(err, "the geodesic factorisation");
        }
        sl2_status code = SL2_ERR(err, SL2_ENUMERIC, NULL,
                                  "CHOLMOD could not factor the %s matrix of the geodesic solver "
                                  "(status %d); the mesh may have degenerate triangles",
                                  which, status);
        if (err) {
            err->detail = status;
        }
        return code;
    }
    *out = g;
    return SL2_OK;
}

void
sl2_geodesic_destroy(sl2_geodesic *g)
{
    if (!g) {
        return;
    }
    cholmod_l_free_factor(&g->heat_n, &g->cc);
    cholmod_l_free_factor(&g->heat_d, &g->cc);
    cholmod_l_free_factor(&g->poisson, &g->cc);
    cholmod_l_finish(&g->cc);
    sl2i_fem_finish(&g->fem);
    sl2i_free(g);
}

size_t
sl2_geodesic_size(const sl2_geodesic *g)
{
    return g->fem.nv;
}

const sl2i_fem *
sl2i_geodesic_fem(const sl2_geodesic *g)
{
    return &g->fem;
}

double
sl2_geodesic_time(const sl2_geodesic *g)
{
    return g->t;
}

/* Solve L x = b for a dense n x k right-hand side in place (col-major). */
static int
solve_dense(cholmod_factor *L, double *b, size_t n, size_t k, cholmod_common *cc)
{
    cholmod_dense B;
    memset(&B, 0, sizeof(B));
    B.nrow = n;
    B.ncol = k;
    B.nzmax = n * k;
    B.d = n;
    B.x = b;
    B.xtype = CHOLMOD_REAL;
    B.dtype = CHOLMOD_DOUBLE;
    cholmod_dense *X = cholmod_l_solve(CHOLMOD_A, L, &B, cc);
    if (!X) {
        return 0;
    }
    memcpy(b, X->x, n * k * sizeof(double));
    cholmod_l_free_dense(&X, cc);
    return 1;
}

/* Columns j of u (n x k): heat from the source set {src[j]} when each == true,
 * or from all of src[0..nsrc) in column 0. Then phi in place. */
static sl2_status
heat_columns(const sl2_geodesic *g, size_t k, const int32_t *src, size_t nsrc_one, double *u,
             double *work, sl2_error *err)
{
    const sl2i_fem *f = &g->fem;
    size_t n = f->nv;
    cholmod_common cc;
    cholmod_l_start(&cc);
    cc.print = 0;
    cc.error_handler = NULL;
    sl2_status st = SL2_OK;
    /* right-hand sides: delta at the sources */
    memset(u, 0, n * k * sizeof(double));
    if (nsrc_one) {
        for (size_t s = 0; s < nsrc_one; s++) {
            u[src[s]] = 1.0;
        }
    } else {
        for (size_t j = 0; j < k; j++) {
            u[j * n + (size_t)src[j]] = 1.0;
        }
    }
    if (g->heat_d) {
        memcpy(work, u, n * k * sizeof(double));
        for (size_t j = 0; j < k; j++) {
            for (size_t i = 0; i < n; i++) {
                if (f->boundary[i]) {
                    work[j * n + i] = 0;
                }
            }
        }
    }
    if (!solve_dense(g->heat_n, u, n, k, &cc) ||
        (g->heat_d && !solve_dense(g->heat_d, work, n, k, &cc))) {
        st = SL2_ERR(err, cc.status == CHOLMOD_OUT_OF_MEMORY ? SL2_ENOMEM : SL2_ENUMERIC, NULL,
                     "CHOLMOD heat solve failed (status %d)", cc.status);
        goto done;
    }
    if (g->heat_d) {
        for (size_t j = 0; j < k; j++) {
            double dsum = 0;
            for (size_t i = 0; i < n; i++) {
                dsum += fabs(work[j * n + i]);
            }
            if (dsum > 0) { /* a source on the boundary kills the Dirichlet flow: keep Neumann */
                for (size_t i = 0; i < n; i++) {
                    u[j * n + i] = 0.5 * (u[j * n + i] + work[j * n + i]);
                }
            }
        }
    }
    /* divergence of the normalised negative gradient, per column */
    for (size_t j = 0; j < k; j++) {
        double *uj = u + j * n, *bj = work + j * n;
        memset(bj, 0, n * sizeof(double));
        for (size_t t = 0; t < f->nf; t++) {
            double gu[3];
            sl2i_fem_grad(f, t, uj, gu);
            double len = sqrt(gu[0] * gu[0] + gu[1] * gu[1] + gu[2] * gu[2]);
            if (!(len > 0)) {
                continue;
            }
            double s = -f->farea[t] / len;
            const double *gg = f->g + 9 * t;
            const int32_t *v = f->tri + 3 * t;
            for (int a = 0; a < 3; a++) {
                bj[v[a]] += s * (gu[0] * gg[3 * a] + gu[1] * gg[3 * a + 1] + gu[2] * gg[3 * a + 2]);
            }
        }
        bj[0] = 0; /* grounded */
    }
    if (!solve_dense(g->poisson, work, n, k, &cc)) {
        st = SL2_ERR(err, cc.status == CHOLMOD_OUT_OF_MEMORY ? SL2_ENOMEM : SL2_ENUMERIC, NULL,
                     "CHOLMOD Poisson solve failed (status %d)", cc.status);
        goto done;
    }
    memcpy(u, work, n * k * sizeof(double));
done:
    cholmod_l_finish(&cc);
    return st;
}

static sl2_status
check_sources(const sl2_geodesic *g, size_t k, const int32_t *src, sl2_error *err)
{
    if (k == 0) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "geodesic distance needs at least one source vertex");
    }
    for (size_t j = 0; j < k; j++) {
        if (src[j] < 0 || (size_t)src[j] >= g->fem.nv) {
            char w[32];
            snprintf(w, sizeof(w), "vertex %ld", (long)src[j]);
            return SL2_ERR(err, SL2_EINVAL, w,
                           "geodesic source vertex %ld is out of range; the mesh has %zu vertices",
                           (long)src[j], g->fem.nv);
        }
    }
    return SL2_OK;
}

sl2_status
sl2_geodesic_distance(const sl2_geodesic *g, size_t nsrc, const int32_t *src, double *dist,
                      sl2_error *err)
{
    sl2_status st = check_sources(g, nsrc, src, err);
    if (st != SL2_OK) {
        return st;
    }
    double *work = sl2i_malloc_array(g->fem.nv, sizeof(double));
    if (!work) {
        return SL2_ENOMEM_ERR(err, "a geodesic distance field");
    }
    st = heat_columns(g, 1, src, nsrc, dist, work, err);
    sl2i_free(work);
    if (st != SL2_OK) {
        return st;
    }
    double lo = INFINITY;
    for (size_t s = 0; s < nsrc; s++) {
        lo = fmin(lo, dist[src[s]]);
    }
    for (size_t i = 0; i < g->fem.nv; i++) {
        dist[i] -= lo;
    }
    return SL2_OK;
}

/* Columns per blocked solve: enough for BLAS-3 in the supernodal solves. */
#define BLOCK 32

sl2_status
sl2_geodesic_distance_each(const sl2_geodesic *g, size_t k, const int32_t *src, double *dist,
                           sl2_error *err)
{
    sl2_status st = check_sources(g, k, src, err);
    if (st != SL2_OK) {
        return st;
    }
    size_t n = g->fem.nv;
    double *work = sl2i_malloc_array(n * (k < BLOCK ? k : BLOCK), sizeof(double));
    if (!work) {
        return SL2_ENOMEM_ERR(err, "geodesic distance fields");
    }
    for (size_t j0 = 0; j0 < k && st == SL2_OK; j0 += BLOCK) {
        size_t c = k - j0 < BLOCK ? k - j0 : BLOCK;
        double *d = dist + j0 * n;
        st = heat_columns(g, c, src + j0, 0, d, work, err);
        for (size_t j = 0; st == SL2_OK && j < c; j++) {
            double lo = d[j * n + (size_t)src[j0 + j]];
            for (size_t i = 0; i < n; i++) {
                d[j * n + i] -= lo;
            }
        }
    }
    sl2i_free(work);
    return st;
}
