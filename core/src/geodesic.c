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
 * The matrices come from the intrinsic Delaunay triangulation of the mesh
 * (Bobenko and Springborn 2007; for the heat method, Sharp, Soliman and
 * Crane 2019): the same vertices and surface, edges flipped (by their
 * lengths alone) until every interior edge's opposite angles sum to at most
 * pi, so that no cotangent weight is negative. The mesh's own cotangent
 * matrices, with obtuse triangles (61% of a 5k-vertex TOSCA cat's faces),
 * are not M-matrices: the heat u went negative at half the vertices, its
 * gradient pointed nowhere, and distances 35 edges from the source came
 * out at a tenth of their length, or negative. Delaunay ones keep u > 0.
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
    sl2i_fem fem;  /* the mesh's own tables (callers interpolate on its faces) */
    sl2i_fem ifem; /* nv, nf, tri, g (z = 0), farea, mass of the intrinsic triangulation */
    size_t flips;  /* edges flipped to make it Delaunay */
    size_t undelaunay; /* interior edges left with opposite angles summing past pi */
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
                if (a != b && i == j) {
                    val *= 2.0; /* an intrinsic face may repeat a vertex: (a, b) and (b, a) both land here */
                }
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

/* ------------------------------------------- intrinsic Delaunay flips
 *
 * Half-edge h = 3 f + k of face f runs from corner k to corner k + 1;
 * hv[h] is its tail, len[h] its length, tw[h] its twin (-1: a boundary
 * edge, a non-manifold one, or one between faces of opposite orientation,
 * none of which is flipped). */
typedef struct idt {
    size_t nf;
    int32_t *hv, *tw;
    double *len;
} idt;

static inline size_t
hnext(size_t h)
{
    return h % 3 == 2 ? h - 2 : h + 1;
}

/* cot of the angle opposite side a in a triangle of sides a, b, c */
static double
cot_opp(double a, double b, double c)
{
    double s2 = (a + b + c) * (-a + b + c) * (a - b + c) * (a + b - c); /* 16 area^2 */
    double den = sqrt(s2 > 0 ? s2 : 0.0);
    return den > 0 ? (b * b + c * c - a * a) / den : INFINITY;
}

typedef struct hkey {
    int32_t a, b; /* min, max vertex */
    int32_t h;
} hkey;

static int
cmp_hkey(const void *x, const void *y)
{
    const hkey *p = x, *q = y;
    if (p->a != q->a) {
        return p->a < q->a ? -1 : 1;
    }
    if (p->b != q->b) {
        return p->b < q->b ? -1 : 1;
    }
    return (p->h > q->h) - (p->h < q->h);
}

/* Flip t's edges until the triangulation is Delaunay; returns the flips,
 * or -1 when out of memory. */
static long
idt_flip(idt *t)
{
    size_t nh = 3 * t->nf;
    size_t *stack = sl2i_malloc_array(nh ? nh : 1, sizeof(size_t));
    uint8_t *queued = sl2i_calloc(nh ? nh : 1, 1);
    if (!stack || !queued) {
        sl2i_free(stack);
        sl2i_free(queued);
        return -1;
    }
    size_t sp = 0;
    for (size_t h = 0; h < nh; h++) {
        if (t->tw[h] > (int32_t)h) {
            stack[sp++] = h;
            queued[h] = 1;
        }
    }
    long flips = 0, cap = 50 * (long)nh + 1000; /* Delaunay flipping ends; the cap guards rounding */
    while (sp > 0 && flips < cap) {
        size_t h = stack[--sp];
        queued[h] = 0;
        if (t->tw[h] < 0) {
            continue;
        }
        size_t o = (size_t)t->tw[h];
        queued[o] = 0;
        size_t f0 = h / 3, f1 = o / 3;
        size_t h1 = hnext(h), h2 = hnext(h1), o1 = hnext(o), o2 = hnext(o1);
        int32_t ext[4] = {t->tw[h1], t->tw[h2], t->tw[o1], t->tw[o2]};
        if (f0 == f1) {
            continue; /* the edge's two sides are one face (a fold around a vertex of degree 1) */
        }
        double lab = t->len[h], lbc = t->len[h1], lca = t->len[h2], lad = t->len[o1], ldb = t->len[o2];
        if (!(cot_opp(lab, lbc, lca) + cot_opp(lab, lad, ldb) < -1e-12)) {
            continue; /* locally Delaunay */
        }
        /* lay the two faces out: a = (0, 0), b = (lab, 0), c above, d below */
        double cx = (lab * lab + lca * lca - lbc * lbc) / (2.0 * lab);
        double cy = sqrt(fmax(0.0, lca * lca - cx * cx));
        double dx = (lab * lab + lad * lad - ldb * ldb) / (2.0 * lab);
        double dy = -sqrt(fmax(0.0, lad * lad - dx * dx));
        double lcd = sqrt((cx - dx) * (cx - dx) + (cy - dy) * (cy - dy));
        if (!(lcd > 0) || !isfinite(lcd)) {
            continue;
        }
        /* an outer edge glued to another outer edge of the pair (at a cone
         * vertex of degree 2 or 3: an ear's or a hoof's tip): its twin's new
         * slot */
        for (int i = 0; i < 4; i++) {
            size_t x = (size_t)ext[i];
            if (ext[i] < 0) {
                continue;
            }
            if (x == h1) {
                ext[i] = (int32_t)(3 * f1); /* b -> c becomes g0 */
            } else if (x == h2) {
                ext[i] = (int32_t)(3 * f0 + 2); /* c -> a becomes e2 */
            } else if (x == o1) {
                ext[i] = (int32_t)(3 * f0); /* a -> d becomes e0 */
            } else if (x == o2) {
                ext[i] = (int32_t)(3 * f1 + 2); /* d -> b becomes g2 */
            }
        }
        int32_t a = t->hv[h], b = t->hv[h1], c = t->hv[h2], d = t->hv[o2];
        /* f0 = (a, d, c), f1 = (b, c, d) */
        size_t e0 = 3 * f0, e1 = e0 + 1, e2 = e0 + 2, g0 = 3 * f1, g1 = g0 + 1, g2 = g0 + 2;
        int32_t tw_bc = ext[0], tw_ca = ext[1], tw_ad = ext[2], tw_db = ext[3];
        t->hv[e0] = a, t->len[e0] = lad, t->tw[e0] = tw_ad;
        t->hv[e1] = d, t->len[e1] = lcd, t->tw[e1] = (int32_t)g1;
        t->hv[e2] = c, t->len[e2] = lca, t->tw[e2] = tw_ca;
        t->hv[g0] = b, t->len[g0] = lbc, t->tw[g0] = tw_bc;
        t->hv[g1] = c, t->len[g1] = lcd, t->tw[g1] = (int32_t)e1;
        t->hv[g2] = d, t->len[g2] = ldb, t->tw[g2] = tw_db;
        const size_t outer[4] = {e0, e2, g0, g2};
        for (int i = 0; i < 4; i++) {
            size_t x = outer[i];
            if (t->tw[x] >= 0) {
                t->tw[t->tw[x]] = (int32_t)x;
                size_t rep = (size_t)t->tw[x] < x ? (size_t)t->tw[x] : x;
                size_t other = rep == x ? (size_t)t->tw[x] : x;
                if (!queued[rep] && !queued[other]) {
                    stack[sp++] = rep;
                    queued[rep] = 1;
                }
            }
        }
        flips++;
    }
    sl2i_free(stack);
    sl2i_free(queued);
    return flips;
}

/* Interior edges of t that are not Delaunay (what idt_flip leaves) */
static size_t
idt_undelaunay(const idt *t)
{
    size_t bad = 0;
    for (size_t h = 0; h < 3 * t->nf; h++) {
        if (t->tw[h] <= (int32_t)h || (size_t)t->tw[h] / 3 == h / 3) {
            continue;
        }
        size_t o = (size_t)t->tw[h], h1 = hnext(h), h2 = hnext(h1), o1 = hnext(o), o2 = hnext(o1);
        bad += cot_opp(t->len[h], t->len[h1], t->len[h2]) + cot_opp(t->len[h], t->len[o1], t->len[o2]) < -1e-12;
    }
    return bad;
}

/* The intrinsic Delaunay triangulation of f's mesh (x: positions) into
 * out: the heat method's tables, with each face's barycentric gradients
 * in a plane layout of it (z = 0). */
static sl2_status
intrinsic_fem(const sl2i_fem *f, const double *x, sl2i_fem *out, size_t *nflips, size_t *undelaunay,
              sl2_error *err)
{
    size_t nf = f->nf, nh = 3 * nf;
    memset(out, 0, sizeof(*out));
    if (nh > (size_t)INT32_MAX) {
        return SL2_ERR(err, SL2_ELIMIT, NULL,
                       "the geodesic solver takes at most %d faces; the mesh has %zu", INT32_MAX / 3, nf);
    }
    idt t = {nf, sl2i_malloc_array(nh ? nh : 1, sizeof(int32_t)), sl2i_malloc_array(nh ? nh : 1, sizeof(int32_t)),
             sl2i_malloc_array(nh ? nh : 1, sizeof(double))};
    hkey *key = sl2i_malloc_array(nh ? nh : 1, sizeof(hkey));
    out->tri = sl2i_malloc_array(nh ? nh : 1, sizeof(int32_t));
    out->g = sl2i_malloc_array(9 * (nf ? nf : 1), sizeof(double));
    out->farea = sl2i_malloc_array(nf ? nf : 1, sizeof(double));
    out->mass = sl2i_calloc(f->nv ? f->nv : 1, sizeof(double));
    sl2_status st = SL2_OK;
    if (!t.hv || !t.tw || !t.len || !key || !out->tri || !out->g || !out->farea || !out->mass) {
        st = SL2_ENOMEM_ERR(err, "the intrinsic triangulation of the geodesic solver");
        goto done;
    }
    for (size_t h = 0; h < nh; h++) {
        int32_t a = f->tri[h], b = f->tri[h % 3 == 2 ? h - 2 : h + 1];
        const double *p = x + 3 * (size_t)a, *q = x + 3 * (size_t)b;
        t.hv[h] = a;
        t.tw[h] = -1;
        t.len[h] = sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) + (p[2] - q[2]) * (p[2] - q[2]));
        key[h].a = a < b ? a : b;
        key[h].b = a < b ? b : a;
        key[h].h = (int32_t)h;
    }
    qsort(key, nh, sizeof(hkey), cmp_hkey);
    for (size_t i = 0; i < nh;) {
        size_t j = i + 1;
        while (j < nh && key[j].a == key[i].a && key[j].b == key[i].b) {
            j++;
        }
        /* two faces that run the edge in opposite directions */
        if (j - i == 2 && t.hv[key[i].h] != t.hv[key[i + 1].h]) {
            t.tw[key[i].h] = key[i + 1].h;
            t.tw[key[i + 1].h] = key[i].h;
        }
        i = j;
    }
    long flips = idt_flip(&t);
    if (flips < 0) {
        st = SL2_ENOMEM_ERR(err, "the intrinsic triangulation of the geodesic solver");
        goto done;
    }
    *nflips = (size_t)flips;
    *undelaunay = idt_undelaunay(&t);
    out->nv = f->nv;
    out->nf = nf;
    double area = 0.0;
    for (size_t fc = 0; fc < nf; fc++) {
        size_t h = 3 * fc;
        /* corner k's vertex is hv[h + k]; side k (opposite corner k) is
         * the half-edge from corner k + 1 */
        double l01 = t.len[h], l12 = t.len[h + 1], l20 = t.len[h + 2];
        double px = (l01 * l01 + l20 * l20 - l12 * l12) / (2.0 * l01);
        double py = sqrt(fmax(0.0, l20 * l20 - px * px));
        double P[3][2] = {{0.0, 0.0}, {l01, 0.0}, {px, py}};
        double twoA = l01 * py;
        double *g = out->g + 9 * fc;
        out->farea[fc] = 0.5 * twoA;
        area += 0.5 * twoA;
        for (int k = 0; k < 3; k++) {
            out->tri[h + (size_t)k] = t.hv[h + (size_t)k];
            const double *p = P[(k + 1) % 3], *q = P[(k + 2) % 3]; /* side k: q - p */
            if (twoA > 0 && isfinite(twoA)) {
                g[3 * k] = -(q[1] - p[1]) / twoA;
                g[3 * k + 1] = (q[0] - p[0]) / twoA;
            } else {
                g[3 * k] = g[3 * k + 1] = 0.0;
            }
            g[3 * k + 2] = 0.0;
            out->mass[t.hv[h + (size_t)k]] += out->farea[fc] / 3.0;
        }
    }
    out->area = area;
    out->mean_edge = f->mean_edge;
done:
    sl2i_free(t.hv);
    sl2i_free(t.tw);
    sl2i_free(t.len);
    sl2i_free(key);
    if (st != SL2_OK) {
        sl2i_fem_finish(out);
    }
    return st;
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
    st = intrinsic_fem(&g->fem, sl2_mesh_positions(m), &g->ifem, &g->flips, &g->undelaunay, err);
    if (st != SL2_OK) {
        sl2i_fem_finish(&g->fem);
        sl2i_free(g);
        return st;
    }
    cholmod_l_start(&g->cc);
    g->cc.print = 0;
    g->cc.error_handler = NULL;
    g->t = o.t_factor * g->fem.mean_edge * g->fem.mean_edge;
    const char *which = "heat";
    bool ok = (g->heat_n = factor(assemble(&g->ifem, 1.0, g->t, NULL, &g->cc), &g->cc)) != NULL;
    if (ok && o.boundary_average && g->fem.nboundary > 0 && g->fem.nboundary < g->fem.nv) {
        which = "Dirichlet heat";
        ok = (g->heat_d = factor(assemble(&g->ifem, 1.0, g->t, g->fem.boundary, &g->cc),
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
        g->poisson = factor(assemble(&g->ifem, 0.0, 1.0, ground, &g->cc), &g->cc);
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
    sl2i_fem_finish(&g->ifem);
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

void
sl2i_geodesic_check(const sl2_geodesic *g, sl2i_geodesic_facts *out)
{
    memset(out, 0, sizeof(*out));
    out->flips = g->flips;
    out->undelaunay = g->undelaunay;
    const sl2i_fem *f = &g->ifem;
    for (size_t t = 0; t < f->nf; t++) {
        const int32_t *v = f->tri + 3 * t;
        out->repeated += v[0] == v[1] || v[0] == v[2] || v[1] == v[2];
    }
    /* A 1 through the very matrix the solver factors (upper triangle) */
    cholmod_common cc;
    cholmod_l_start(&cc);
    cc.print = 0;
    cc.error_handler = NULL;
    cholmod_sparse *A = assemble(f, 0.0, 1.0, NULL, &cc);
    double *y = A ? sl2i_calloc(f->nv ? f->nv : 1, sizeof(double)) : NULL;
    out->rowsum = -1.0;
    if (y) {
        const int64_t *Ap = A->p, *Ai = A->i;
        const double *Ax = A->x;
        double diag = 0.0;
        for (size_t j = 0; j < f->nv; j++) {
            for (int64_t k = Ap[j]; k < Ap[j + 1]; k++) {
                size_t i = (size_t)Ai[k];
                y[i] += Ax[k];
                if (i != j) {
                    y[j] += Ax[k];
                } else {
                    diag = fmax(diag, fabs(Ax[k]));
                }
            }
        }
        double worst = 0.0;
        for (size_t i = 0; i < f->nv; i++) {
            worst = fmax(worst, fabs(y[i]));
        }
        out->rowsum = diag > 0 ? worst / diag : worst;
    }
    sl2i_free(y);
    cholmod_l_free_sparse(&A, &cc);
    cholmod_l_finish(&cc);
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
    const sl2i_fem *f = &g->ifem;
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
                if (g->fem.boundary[i]) {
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
            /* only the direction counts: scaled by its largest component
             * first, as |grad u| scales as 1/size^3 and its square would
             * underflow (or overflow) on meshes far from unit size */
            double big = fmax(fabs(gu[0]), fmax(fabs(gu[1]), fabs(gu[2])));
            if (!(big > 0) || !isfinite(big)) {
                continue;
            }
            for (int c = 0; c < 3; c++) {
                gu[c] /= big;
            }
            double len = sqrt(gu[0] * gu[0] + gu[1] * gu[1] + gu[2] * gu[2]);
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
