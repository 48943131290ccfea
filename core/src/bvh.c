/* core/src/bvh.c: box hierarchy over embedded triangles in R^m and the
 * exact point-triangle distance (the inner minimum of eqs. 3.3 and 3.5).
 *
 * Point-triangle: minimise |q - p0 - s e0 - t e1|^2 over s, t >= 0,
 * s + t <= 1, a convex quadratic in (s, t) with Gram matrix [a b; b c].
 * Its minimum is the interior stationary point when that lies inside the
 * triangle, else the minimum over the three edges (each a clamped 1-D
 * projection). Distances are always evaluated from the explicit residual
 * q - p0 - s e0 - t e1, never from the expanded quadratic form, so that a
 * query lying on the surface gets distance ~1e-16 and not ~1e-8. The
 * determinant uses Lagrange's identity (a sum of squares of 2x2 minors),
 * exact in sign and accurate for thin triangles; when it is small relative
 * to a*c (a nearly collinear triangle) the interior solution is only one
 * candidate among the edges, and for det == 0 (collinear or point
 * triangles, and every triangle when m == 1) only the edges are used,
 * which then cover the whole triangle.
 */
#include <math.h>
#include <string.h>

#include "bvh_int.h"
#include "util.h"

/* --------------------------------------------------------- point-triangle */

static inline double
resid2(const double *q, const double *p0, const double *e0, const double *e1, int m, double s,
       double t)
{
    double f = 0.0;
    for (int k = 0; k < m; k++) {
        double r = q[k] - p0[k] - s * e0[k] - t * e1[k];
        f += r * r;
    }
    return f;
}

static inline double
clamp01(double x)
{
    return x > 0.0 ? (x < 1.0 ? x : 1.0) : 0.0;
}

/* Core routine on a prepared slot: p0, e0, e1, then a b c det e12. */
static inline double
pt_slot(const double *q, const double *g, int m, double *os, double *ot)
{
    const double *p0 = g, *e0 = g + m, *e1 = g + 2 * m;
    const double a = g[3 * m], b = g[3 * m + 1], c = g[3 * m + 2], det = g[3 * m + 3];
    const double e12 = g[3 * m + 4];
    double d0 = 0.0, d1 = 0.0;
    for (int k = 0; k < m; k++) {
        double r = q[k] - p0[k];
        d0 += e0[k] * r;
        d1 += e1[k] * r;
    }
    double best = INFINITY, bs = 0.0, bt = 0.0;
    if (det > 0.0) {
        double s = (c * d0 - b * d1) / det;
        double t = (a * d1 - b * d0) / det;
        if (s >= 0.0 && t >= 0.0 && s + t <= 1.0) {
            double f = resid2(q, p0, e0, e1, m, s, t);
            if (det > 1e-10 * a * c) {
                *os = s;
                *ot = t;
                return f;
            }
            best = f;
            bs = s;
            bt = t;
        }
    }
    /* edge p0 p1 (t = 0) */
    double s = a > 0.0 ? clamp01(d0 / a) : 0.0;
    double f = resid2(q, p0, e0, e1, m, s, 0.0);
    if (f < best) {
        best = f;
        bs = s;
        bt = 0.0;
    }
    /* edge p0 p2 (s = 0) */
    double t = c > 0.0 ? clamp01(d1 / c) : 0.0;
    f = resid2(q, p0, e0, e1, m, 0.0, t);
    if (f < best) {
        best = f;
        bs = 0.0;
        bt = t;
    }
    /* edge p1 p2: p1 + u (p2 - p1), (q - p1).(p2 - p1) = d1 - d0 - b + a */
    double u = e12 > 0.0 ? clamp01((d1 - d0 - b + a) / e12) : 0.0;
    f = resid2(q, p0, e0, e1, m, 1.0 - u, u);
    if (f < best) {
        best = f;
        bs = 1.0 - u;
        bt = u;
    }
    *os = bs;
    *ot = bt;
    return best;
}

/* Fill a slot from three vertex rows. */
static void
slot_fill(double *g, const double *p0, const double *p1, const double *p2, int m)
{
    double *e0 = g + m, *e1 = g + 2 * m;
    double a = 0.0, b = 0.0, c = 0.0, e12 = 0.0;
    for (int k = 0; k < m; k++) {
        g[k] = p0[k];
        e0[k] = p1[k] - p0[k];
        e1[k] = p2[k] - p0[k];
        double d = p2[k] - p1[k];
        a += e0[k] * e0[k];
        b += e0[k] * e1[k];
        c += e1[k] * e1[k];
        e12 += d * d;
    }
    /* Lagrange: a c - b^2 = sum_{i<j} (e0_i e1_j - e0_j e1_i)^2 */
    double det = 0.0;
    for (int i = 0; i < m; i++) {
        for (int j = i + 1; j < m; j++) {
            double x = e0[i] * e1[j] - e0[j] * e1[i];
            det += x * x;
        }
    }
    g[3 * m] = a;
    g[3 * m + 1] = b;
    g[3 * m + 2] = c;
    g[3 * m + 3] = det;
    g[3 * m + 4] = e12;
}

double
sl2i_point_triangle(const double *q, const double *p0, const double *p1, const double *p2, int m,
                    double *s, double *t)
{
    double g[3 * 64 + 5];
    if (m < 1 || m > 64) {
        *s = *t = 0.0;
        return NAN;
    }
    slot_fill(g, p0, p1, p2, m);
    return pt_slot(q, g, m, s, t);
}

/* ------------------------------------------------------------------ build */

typedef struct build_ctx {
    int m;
    const double *cent; /* nf x m centroids */
    const double *fbox; /* nf x 2m face boxes */
    int32_t *idx;       /* permutation of faces */
    sl2i_bvh *b;
    size_t next;        /* next free node */
} build_ctx;

/* Partial sort idx[lo..hi) so that position k holds the k-th smallest key
 * (ties by face index, so the build is deterministic). */
static inline bool
key_less(const build_ctx *bc, int axis, int32_t x, int32_t y)
{
    double kx = bc->cent[(size_t)x * (size_t)bc->m + (size_t)axis];
    double ky = bc->cent[(size_t)y * (size_t)bc->m + (size_t)axis];
    return kx < ky || (kx == ky && x < y);
}

static void
select_kth(build_ctx *bc, int axis, size_t lo, size_t hi, size_t k)
{
    int32_t *v = bc->idx;
    while (hi - lo > 1) {
        size_t mid = lo + (hi - lo) / 2;
        /* median of three as pivot */
        int32_t x = v[lo], y = v[mid], z = v[hi - 1], piv;
        if (key_less(bc, axis, x, y)) {
            piv = key_less(bc, axis, y, z) ? y : (key_less(bc, axis, x, z) ? z : x);
        } else {
            piv = key_less(bc, axis, x, z) ? x : (key_less(bc, axis, y, z) ? z : y);
        }
        /* three-way partition: < piv, == piv, > piv */
        size_t lt = lo, i = lo, gt = hi;
        while (i < gt) {
            if (key_less(bc, axis, v[i], piv)) {
                int32_t tmp = v[lt];
                v[lt++] = v[i];
                v[i++] = tmp;
            } else if (key_less(bc, axis, piv, v[i])) {
                int32_t tmp = v[--gt];
                v[gt] = v[i];
                v[i] = tmp;
            } else {
                i++;
            }
        }
        if (k < lt) {
            hi = lt;
        } else if (k >= gt) {
            lo = gt;
        } else {
            return;
        }
    }
}

static void
build_node(build_ctx *bc, size_t node, size_t lo, size_t hi)
{
    const int m = bc->m;
    sl2i_bvh *b = bc->b;
    double *box = b->box + node * 2 * (size_t)m;
    for (int k = 0; k < m; k++) {
        box[k] = INFINITY;
        box[m + k] = -INFINITY;
    }
    double clo[64], chi[64];
    for (int k = 0; k < m; k++) {
        clo[k] = INFINITY;
        chi[k] = -INFINITY;
    }
    for (size_t i = lo; i < hi; i++) {
        size_t f = (size_t)bc->idx[i];
        const double *fb = bc->fbox + f * 2 * (size_t)m;
        const double *c = bc->cent + f * (size_t)m;
        for (int k = 0; k < m; k++) {
            if (fb[k] < box[k]) {
                box[k] = fb[k];
            }
            if (fb[m + k] > box[m + k]) {
                box[m + k] = fb[m + k];
            }
            if (c[k] < clo[k]) {
                clo[k] = c[k];
            }
            if (c[k] > chi[k]) {
                chi[k] = c[k];
            }
        }
    }
    if (hi - lo <= SL2I_BVH_LEAF) {
        b->node[2 * node] = (int32_t)lo;
        b->node[2 * node + 1] = (int32_t)(hi - lo);
        return;
    }
    int axis = 0;
    double ext = -1.0;
    for (int k = 0; k < m; k++) {
        if (chi[k] - clo[k] > ext) {
            ext = chi[k] - clo[k];
            axis = k;
        }
    }
    size_t mid = lo + (hi - lo) / 2;
    select_kth(bc, axis, lo, hi, mid);
    size_t child = bc->next;
    bc->next += 2;
    b->node[2 * node] = (int32_t)child;
    b->node[2 * node + 1] = 0;
    build_node(bc, child, lo, mid);
    build_node(bc, child + 1, mid, hi);
}

sl2_status
sl2i_bvh_build(const double *pts, size_t nv, int stride, int m, const int32_t *faces, size_t nf,
               double scale, sl2i_bvh **out, sl2_error *err)
{
    *out = NULL;
    if (m < 1 || m > 64 || stride < m || nf == 0 || nf > (size_t)INT32_MAX / 2) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "cannot build a hierarchy of %zu triangles in %d dimensions", nf, m);
    }
    (void)nv;
    sl2i_bvh *b = sl2i_calloc(1, sizeof(*b));
    double *cent = NULL, *fbox = NULL;
    int32_t *idx = NULL;
    if (!b) {
        return SL2_ENOMEM_ERR(err, "a triangle hierarchy");
    }
    b->dim = m;
    b->nt = nf;
    b->gstride = 3 * (size_t)m + 5;
    b->pts = pts;
    b->stride = stride;
    b->tol = 1e-11 * (scale > 0.0 ? scale : 1.0);
    b->nnodes = 2 * nf; /* a binary tree with nf leaves at most has 2 nf - 1 nodes */
    b->geo = sl2i_malloc_array(nf, b->gstride * sizeof(double));
    b->face = sl2i_malloc_array(nf, sizeof(int32_t));
    b->slot = sl2i_malloc_array(nf, sizeof(int32_t));
    b->vid = sl2i_malloc_array(nf, 3 * sizeof(int32_t));
    b->box = sl2i_malloc_array(b->nnodes, 2 * (size_t)m * sizeof(double));
    b->node = sl2i_malloc_array(b->nnodes, 2 * sizeof(int32_t));
    cent = sl2i_malloc_array(nf, (size_t)m * sizeof(double));
    fbox = sl2i_malloc_array(nf, 2 * (size_t)m * sizeof(double));
    idx = sl2i_malloc_array(nf, sizeof(int32_t));
    if (!b->geo || !b->face || !b->slot || !b->vid || !b->box || !b->node || !cent || !fbox || !idx) {
        sl2i_free(cent);
        sl2i_free(fbox);
        sl2i_free(idx);
        sl2i_bvh_destroy(b);
        return SL2_ENOMEM_ERR(err, "a triangle hierarchy");
    }
    for (size_t f = 0; f < nf; f++) {
        double *c = cent + f * (size_t)m;
        double *fb = fbox + f * 2 * (size_t)m;
        const double *p[3];
        for (int j = 0; j < 3; j++) {
            p[j] = pts + (size_t)faces[3 * f + (size_t)j] * (size_t)stride;
        }
        for (int k = 0; k < m; k++) {
            double x = p[0][k], y = p[1][k], z = p[2][k];
            c[k] = (x + y + z) / 3.0;
            fb[k] = fmin(x, fmin(y, z));
            fb[m + k] = fmax(x, fmax(y, z));
        }
        idx[f] = (int32_t)f;
    }
    build_ctx bc = {m, cent, fbox, idx, b, 1};
    build_node(&bc, 0, 0, nf);
    b->nnodes = bc.next;
    for (size_t i = 0; i < nf; i++) {
        size_t f = (size_t)idx[i];
        b->face[i] = (int32_t)f;
        b->slot[f] = (int32_t)i;
        for (int j = 0; j < 3; j++) {
            b->vid[3 * i + (size_t)j] = faces[3 * f + (size_t)j];
        }
        slot_fill(b->geo + i * b->gstride, pts + (size_t)faces[3 * f] * (size_t)stride,
                  pts + (size_t)faces[3 * f + 1] * (size_t)stride,
                  pts + (size_t)faces[3 * f + 2] * (size_t)stride, m);
    }
    sl2i_free(cent);
    sl2i_free(fbox);
    sl2i_free(idx);
    *out = b;
    return SL2_OK;
}

void
sl2i_bvh_destroy(sl2i_bvh *b)
{
    if (!b) {
        return;
    }
    sl2i_free(b->geo);
    sl2i_free(b->face);
    sl2i_free(b->slot);
    sl2i_free(b->vid);
    sl2i_free(b->box);
    sl2i_free(b->node);
    sl2i_free(b);
}

/* ------------------------------------------------------------------ query */

/* Squared distance from q to a box; stops early (checked every 4
 * coordinates, branch-free inside) once above limit. */
static inline double
box_d2(const double *box, const double *q, int m, double limit)
{
    const double *lo = box, *hi = box + m;
    double d = 0.0;
    int k = 0;
    for (; k + 4 <= m; k += 4) {
        for (int u = k; u < k + 4; u++) {
            double a = lo[u] - q[u], b = q[u] - hi[u];
            double e = a > b ? a : b;
            e = e > 0.0 ? e : 0.0;
            d += e * e;
        }
        if (d > limit) {
            return d;
        }
    }
    for (; k < m; k++) {
        double a = lo[k] - q[k], b = q[k] - hi[k];
        double e = a > b ? a : b;
        e = e > 0.0 ? e : 0.0;
        d += e * e;
    }
    return d;
}

/* Pruning threshold for a best squared distance: boxes farther than
 * sqrt(best2) + tol cannot hold a triangle whose computed distance is at
 * or below best (rounding in either computation is far below tol). */
static inline double
prune_thr(double best2, double tol)
{
    if (!(best2 < INFINITY)) {
        return INFINITY;
    }
    double r = sqrt(best2) + tol;
    return r * r;
}

#define STACK_MAX 128

void
sl2i_bvh_nearest(const sl2i_bvh *b, const double *q, int32_t hint, double bound2, sl2i_hit *hit,
                 uint64_t *visits)
{
    const int m = b->dim;
    const size_t gs = b->gstride;
    double best2 = bound2;
    int32_t bestf = -1;
    double bs = 0.0, bt = 0.0;
    uint64_t nvis = 0;
    if (hint >= 0 && (size_t)hint < b->nt) {
        double s, t;
        double f = pt_slot(q, b->geo + (size_t)b->slot[hint] * gs, m, &s, &t);
        nvis++;
        if (f <= best2) {
            best2 = f;
            bestf = hint;
            bs = s;
            bt = t;
        }
    }
    double thr = prune_thr(best2, b->tol);
    int32_t stack[STACK_MAX];
    double sd[STACK_MAX]; /* box distance when pushed; re-tested on pop as thr shrinks */
    int sp = 0;
    double d0 = box_d2(b->box, q, m, thr);
    if (d0 <= thr) {
        stack[sp] = 0;
        sd[sp++] = d0;
    }
    while (sp > 0) {
        sp--;
        if (sd[sp] > thr) {
            continue;
        }
        int32_t nd = stack[sp];
        int32_t first = b->node[2 * nd], count = b->node[2 * nd + 1];
        if (count > 0) {
            for (int32_t i = first; i < first + count; i++) {
                int32_t f = b->face[i];
                if (f == hint) {
                    continue;
                }
                double s, t;
                double d = pt_slot(q, b->geo + (size_t)i * gs, m, &s, &t);
                nvis++;
                if (d < best2 || (d == best2 && (bestf < 0 || f < bestf))) {
                    best2 = d;
                    bestf = f;
                    bs = s;
                    bt = t;
                    thr = prune_thr(best2, b->tol);
                }
            }
            continue;
        }
        /* Children first, first+1: push the farther one first. The depth
         * of a median-split tree is below 32, so the stack cannot overflow. */
        double dl = box_d2(b->box + (size_t)first * 2 * (size_t)m, q, m, thr);
        double dr = box_d2(b->box + (size_t)(first + 1) * 2 * (size_t)m, q, m, thr);
        int32_t near = first, far = first + 1;
        double dn = dl, df = dr;
        if (dr < dl) {
            near = first + 1;
            far = first;
            dn = dr;
            df = dl;
        }
        if (df <= thr) {
            stack[sp] = far;
            sd[sp++] = df;
        }
        if (dn <= thr) {
            stack[sp] = near;
            sd[sp++] = dn;
        }
    }
    hit->d2 = best2;
    hit->face = bestf;
    hit->s = bs;
    hit->t = bt;
    if (visits) {
        *visits += nvis;
    }
}

int32_t
sl2i_bvh_nearest_vertex(const sl2i_bvh *b, const double *q, double *d2out)
{
    const int m = b->dim;
    double best2 = INFINITY;
    int32_t bestv = -1;
    double thr = INFINITY;
    int32_t stack[STACK_MAX];
    int sp = 0;
    stack[sp++] = 0;
    while (sp > 0) {
        int32_t nd = stack[--sp];
        if (box_d2(b->box + (size_t)nd * 2 * (size_t)m, q, m, thr) > thr) {
            continue;
        }
        int32_t first = b->node[2 * nd], count = b->node[2 * nd + 1];
        if (count > 0) {
            for (int32_t i = first; i < first + count; i++) {
                for (int j = 0; j < 3; j++) {
                    int32_t v = b->vid[3 * (size_t)i + (size_t)j];
                    const double *p = b->pts + (size_t)v * (size_t)b->stride;
                    double d = 0.0;
                    for (int k = 0; k < m; k++) {
                        double r = q[k] - p[k];
                        d += r * r;
                    }
                    if (d < best2 || (d == best2 && v < bestv)) {
                        best2 = d;
                        bestv = v;
                        thr = prune_thr(best2, b->tol);
                    }
                }
            }
            continue;
        }
        double dl = box_d2(b->box + (size_t)first * 2 * (size_t)m, q, m, thr);
        double dr = box_d2(b->box + (size_t)(first + 1) * 2 * (size_t)m, q, m, thr);
        if (dl <= dr) {
            if (dr <= thr) {
                stack[sp++] = first + 1;
            }
            if (dl <= thr) {
                stack[sp++] = first;
            }
        } else {
            if (dl <= thr) {
                stack[sp++] = first;
            }
            if (dr <= thr) {
                stack[sp++] = first + 1;
            }
        }
    }
    if (d2out) {
        *d2out = best2;
    }
    return bestv;
}
