/* core/src/operator.c: stage 1, P1 finite-element Laplace-Beltrami operator.
 *
 * Glossary: n vertices, T a triangle with corners p0 p1 p2, |T| its area in
 * the unit-area copy of the mesh (|T| = area_file(T) / area_file(mesh)).
 *   A (stiffness): for the corner i of T opposite the edge (j,k),
 *       w = cot(angle_i) / 2;  A_jk -= w, A_jj += w, A_kk += w.
 *     Cotangents are invariant under scaling, so A needs no rescaling.
 *   B (mass), consistent: B_jj += |T|/6, B_jk += |T|/12; lumped: B_jj += |T|/3.
 *   vertex areas: |T|/3 to each corner (= the rows of the lumped B).
 * Boundary edges simply get one triangle's contribution: that is the natural
 * (Neumann) condition of the weak form, nothing to do.
 *
 * Storage is the upper triangle (row <= col) in CSC with sorted rows. The
 * pattern of A is {diagonal} U {edges}; the consistent B shares it, the
 * lumped B is diagonal-only (colptr[j] = j).
 *
 * Summation is in face order, so the same mesh always gives the same bits.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sl2/operator.h"
#include "util.h"

struct sl2_operator {
    size_t n;
    double scale; /* 1/sqrt(area) */
    bool lumped;
    int64_t *Ap, *Ai; /* pattern of A (and of the consistent B) */
    double *Ax;
    int64_t *Bp, *Bi; /* == Ap/Ai when consistent (not owned), own arrays when lumped */
    double *Bx;
    double *varea;
};

void
sl2_operator_opts_init(sl2_operator_opts *opts)
{
    opts->lumped_mass = false;
}

void
sl2_operator_destroy(sl2_operator *op)
{
    if (!op) {
        return;
    }
    if (op->Bp != op->Ap) {
        sl2i_free(op->Bp);
        sl2i_free(op->Bi);
    }
    sl2i_free(op->Ap);
    sl2i_free(op->Ai);
    sl2i_free(op->Ax);
    sl2i_free(op->Bx);
    sl2i_free(op->varea);
    sl2i_free(op);
}

size_t sl2_operator_size(const sl2_operator *op) { return op->n; }
double sl2_operator_scale(const sl2_operator *op) { return op->scale; }
bool sl2_operator_lumped(const sl2_operator *op) { return op->lumped; }
const double *sl2_operator_vertex_areas(const sl2_operator *op) { return op->varea; }

void
sl2_operator_matrix(const sl2_operator *op, sl2_matrix_which which, const int64_t **colptr,
                    const int64_t **rowind, const double **values)
{
    if (which == SL2_MASS) {
        *colptr = op->Bp;
        *rowind = op->Bi;
        *values = op->Bx;
    } else {
        *colptr = op->Ap;
        *rowind = op->Ai;
        *values = op->Ax;
    }
}

void
sl2_operator_apply(const sl2_operator *op, sl2_matrix_which which, const double *x, double *y)
{
    const int64_t *p, *ri;
    const double *v;
    sl2_operator_matrix(op, which, &p, &ri, &v);
    size_t n = op->n;
    /* Every column ends with its diagonal entry (build_pattern guarantees
     * it), so the off-diagonal loop needs no test. */
    for (size_t j = 0; j < n; j++) {
        double xj = x[j];
        int64_t d = p[j + 1] - 1;
        double yj = v[d] * xj;
        for (int64_t q = p[j]; q < d; q++) {
            size_t i = (size_t)ri[q];
            y[i] += v[q] * xj;
            yj += v[q] * x[i];
        }
        y[j] = yj; /* rows below j have not been written yet */
    }
}

/* Position of row r in column c (the pattern is known to contain it). */
static inline int64_t
find_entry(const int64_t *Ap, const int64_t *Ai, int64_t r, int64_t c)
{
    int64_t lo = Ap[c], hi = Ap[c + 1] - 1;
    while (lo < hi) {
        int64_t mid = lo + (hi - lo) / 2;
        if (Ai[mid] < r) {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    return lo;
}

/* Build the pattern {diag} U {edges}, upper triangle, sorted, deduplicated. */
static sl2_status
build_pattern(size_t n, size_t nf, const int32_t *tri, int64_t **Ap_out, int64_t **Ai_out,
              sl2_error *err)
{
    sl2_status s = SL2_OK;
    int64_t *cnt = sl2i_calloc(n + 1, sizeof(int64_t));
    int64_t *rows = NULL;
    int64_t *Ai = NULL;
    if (!cnt) {
        return SL2_ENOMEM_ERR(err, "the operator's column counts");
    }
    for (size_t j = 0; j < n; j++) {
        cnt[j + 1] = 1; /* diagonal */
    }
    for (size_t f = 0; f < nf; f++) {
        for (int e = 0; e < 3; e++) {
            int32_t a = tri[3 * f + e], b = tri[3 * f + (e + 1) % 3];
            cnt[(a > b ? a : b) + 1]++;
        }
    }
    for (size_t j = 0; j < n; j++) {
        cnt[j + 1] += cnt[j];
    }
    size_t total = (size_t)cnt[n];
    rows = sl2i_malloc_array(total, sizeof(int64_t));
    int64_t *fill = sl2i_malloc_array(n, sizeof(int64_t));
    if (!rows || !fill) {
        sl2i_free(fill);
        s = SL2_ENOMEM_ERR(err, "the operator's sparsity pattern");
        goto done;
    }
    for (size_t j = 0; j < n; j++) {
        rows[cnt[j]] = (int64_t)j;
        fill[j] = cnt[j] + 1;
    }
    for (size_t f = 0; f < nf; f++) {
        for (int e = 0; e < 3; e++) {
            int32_t a = tri[3 * f + e], b = tri[3 * f + (e + 1) % 3];
            int32_t c = a > b ? a : b, r = a > b ? b : a;
            rows[fill[c]++] = r;
        }
    }
    sl2i_free(fill);
    /* Sort each column (insertion sort: columns are short) and compact in place. */
    int64_t out = 0;
    int64_t start = 0;
    for (size_t j = 0; j < n; j++) {
        int64_t end = cnt[j + 1];
        for (int64_t q = start + 1; q < end; q++) {
            int64_t v = rows[q], t = q;
            while (t > start && rows[t - 1] > v) {
                rows[t] = rows[t - 1];
                t--;
            }
            rows[t] = v;
        }
        cnt[j] = out;
        for (int64_t q = start; q < end; q++) {
            if (q == start || rows[q] != rows[q - 1]) {
                rows[out++] = rows[q];
            }
        }
        start = end;
    }
    cnt[n] = out;
    Ai = sl2i_realloc(rows, (size_t)(out > 0 ? out : 1) * sizeof(int64_t));
    if (!Ai) {
        s = SL2_ENOMEM_ERR(err, "the operator's sparsity pattern");
        goto done;
    }
    rows = NULL;
    *Ap_out = cnt;
    *Ai_out = Ai;
    return SL2_OK;
done:
    sl2i_free(rows);
    sl2i_free(cnt);
    return s;
}

sl2_status
sl2_operator_build(const sl2_mesh *m, const sl2_operator_opts *opts, sl2_operator **out,
                   sl2_error *err)
{
    if (!out) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_operator_build: NULL output pointer");
    }
    *out = NULL;
    if (!m) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_operator_build: NULL mesh");
    }
    sl2_operator_opts defaults;
    if (!opts) {
        sl2_operator_opts_init(&defaults);
        opts = &defaults;
    }
    size_t n = sl2_mesh_vertex_count(m);
    size_t nf = sl2_mesh_face_count(m);
    const double *P = sl2_mesh_positions(m);
    const int32_t *tri = sl2_mesh_faces(m);
    if (n == 0 || nf == 0) {
        return SL2_ERR(err, SL2_EMESH, NULL, "the mesh has %zu vertices and %zu faces; the operator needs at least one triangle", n, nf);
    }
    for (size_t f = 0; f < 3 * nf; f++) {
        if (tri[f] < 0 || (size_t)tri[f] >= n) {
            char where[40];
            snprintf(where, sizeof(where), "triangle %zu", f / 3);
            return SL2_ERR(err, SL2_EINTERNAL, where, "triangle %zu uses vertex %d but the mesh has %zu vertices", f / 3, (int)tri[f], n);
        }
    }

    sl2_status s;
    sl2_operator *op = sl2i_calloc(1, sizeof(*op));
    if (!op) {
        return SL2_ENOMEM_ERR(err, "an operator");
    }
    op->n = n;
    op->lumped = opts->lumped_mass;
    s = build_pattern(n, nf, tri, &op->Ap, &op->Ai, err);
    if (s != SL2_OK) {
        goto fail;
    }
    size_t nnz = (size_t)op->Ap[n];
    op->Ax = sl2i_calloc(nnz, sizeof(double));
    op->varea = sl2i_calloc(n, sizeof(double));
    if (op->lumped) {
        op->Bp = sl2i_malloc_array(n + 1, sizeof(int64_t));
        op->Bi = sl2i_malloc_array(n, sizeof(int64_t));
        op->Bx = sl2i_calloc(n, sizeof(double));
        if (op->Bp && op->Bi) {
            for (size_t j = 0; j <= n; j++) {
                op->Bp[j] = (int64_t)j;
                if (j < n) {
                    op->Bi[j] = (int64_t)j;
                }
            }
        }
    } else {
        op->Bp = op->Ap;
        op->Bi = op->Ai;
        op->Bx = sl2i_calloc(nnz, sizeof(double));
    }
    if (!op->Ax || !op->varea || !op->Bp || !op->Bi || !op->Bx) {
        s = SL2_ENOMEM_ERR(err, "the stiffness and mass matrices");
        goto fail;
    }

    /* Total area first, so the mass is assembled directly for unit area. */
    double area = 0.0;
    for (size_t f = 0; f < nf; f++) {
        const double *p0 = P + 3 * (size_t)tri[3 * f];
        const double *p1 = P + 3 * (size_t)tri[3 * f + 1];
        const double *p2 = P + 3 * (size_t)tri[3 * f + 2];
        double u[3] = {p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]};
        double v[3] = {p2[0] - p0[0], p2[1] - p0[1], p2[2] - p0[2]};
        double c[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                       u[0] * v[1] - u[1] * v[0]};
        area += 0.5 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
    }
    if (!(area > 0.0) || !isfinite(area)) {
        s = SL2_ERR(err, SL2_EMESH, NULL, "the mesh's total area is %g; the operator needs a finite positive area", area);
        goto fail;
    }
    op->scale = 1.0 / sqrt(area);
    double inv_area = 1.0 / area;

    for (size_t f = 0; f < nf; f++) {
        int64_t v3[3] = {tri[3 * f], tri[3 * f + 1], tri[3 * f + 2]};
        const double *p[3] = {P + 3 * v3[0], P + 3 * v3[1], P + 3 * v3[2]};
        double cot[3];
        double twice_area = 0.0;
        for (int i = 0; i < 3; i++) {
            const double *pi = p[i], *pj = p[(i + 1) % 3], *pk = p[(i + 2) % 3];
            double u[3] = {pj[0] - pi[0], pj[1] - pi[1], pj[2] - pi[2]};
            double v[3] = {pk[0] - pi[0], pk[1] - pi[1], pk[2] - pi[2]};
            double c[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                           u[0] * v[1] - u[1] * v[0]};
            double cr = sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
            cot[i] = (u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) / cr;
            if (i == 0) {
                twice_area = cr;
            }
        }
        if (!isfinite(cot[0]) || !isfinite(cot[1]) || !isfinite(cot[2])) {
            char where[40];
            snprintf(where, sizeof(where), "triangle %zu", f);
            s = SL2_ERR(err, SL2_EMESH, where, "triangle %zu is degenerate: its cotangent weights are not finite (remove zero-area faces)", f);
            goto fail;
        }
        double tarea = 0.5 * twice_area * inv_area; /* unit-area triangle area */
        for (int i = 0; i < 3; i++) {
            int64_t a = v3[(i + 1) % 3], b = v3[(i + 2) % 3];
            int64_t r = a < b ? a : b, c = a < b ? b : a;
            double w = 0.5 * cot[i];
            int64_t q = find_entry(op->Ap, op->Ai, r, c);
            op->Ax[q] -= w;
            if (!op->lumped) {
                op->Bx[q] += tarea / 12.0;
            }
        }
        for (int i = 0; i < 3; i++) {
            int64_t a = v3[i];
            /* The diagonal is the last entry of its upper-triangle column. */
            int64_t d = op->Ap[a + 1] - 1;
            op->Ax[d] += 0.5 * (cot[(i + 1) % 3] + cot[(i + 2) % 3]);
            op->varea[a] += tarea / 3.0;
            if (op->lumped) {
                op->Bx[a] += tarea / 3.0;
            } else {
                op->Bx[d] += tarea / 6.0;
            }
        }
    }
    *out = op;
    return SL2_OK;
fail:
    sl2_operator_destroy(op);
    return s;
}
