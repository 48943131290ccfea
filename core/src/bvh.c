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
#include <float.h>
#include <math.h>
#include <string.h>

#include "bvh_int.h"
#include "util.h"

/* ------------------------------------------------------- 4-wide kernels
 *
 * Storage is blocked by 4 coordinates so that the dot products over m
 * coordinates run 4 lanes at a time with independent partial sums (the
 * serial chain of one scalar accumulator, not the arithmetic, bounded the
 * scalar loops). GCC's generic vectors: two SSE2 halves on baseline
 * x86-64, one AVX2 register in the clones below; the lanes and their
 * order of summation are the same in both, so every clone computes the
 * same bits (C11 mode: no contraction into FMA). */
/* the kernels must be inlined into each clone to run in its instruction set */
#if defined(__GNUC__)
#define SL2_INLINE static inline __attribute__((always_inline))
#else
#define SL2_INLINE static inline
#endif
#if defined(__GNUC__) && !defined(__clang__)
/* only static inline functions pass these vectors by value */
#pragma GCC diagnostic ignored "-Wpsabi"
#endif
typedef double v4d __attribute__((vector_size(32)));
typedef long long v4l __attribute__((vector_size(32)));

SL2_INLINE v4d
ld4(const double *p)
{
    v4d x;
    memcpy(&x, p, sizeof(x));
    return x;
}

SL2_INLINE double
hsum4(v4d x)
{
    return (x[0] + x[1]) + (x[2] + x[3]);
}

/* max(a, c, 0) per lane, branch-free (the per-lane branches mispredict) */
SL2_INLINE v4d
max3z(v4d a, v4d c)
{
    const v4d zero = {0.0, 0.0, 0.0, 0.0};
    v4l ac = a > c;
    v4d e = (v4d)(((v4l)a & ac) | ((v4l)c & ~ac));
    return (v4d)((v4l)e & (e > zero));
}

/* x.y over m contiguous coordinates, in the lanes and order of the
 * kernels below. */
SL2_INLINE double
bdot(const double *x, const double *y, int m)
{
    v4d v = {0.0, 0.0, 0.0, 0.0};
    int k = 0;
    for (; k + 4 <= m; k += 4) {
        v += ld4(x + k) * ld4(y + k);
    }
    double f = hsum4(v);
    for (; k < m; k++) {
        f += x[k] * y[k];
    }
    return f;
}

/* Slot geometry of coordinate k: p0 at g[GP(k)], e0 at +4, e1 at +8
 * (blocks of 12 doubles per 4 coordinates). Box of coordinate k: lo at
 * box[BX(k)], hi at +4 (blocks of 8). */
#define GP(k) (12 * (size_t)((k) >> 2) + (size_t)((k) & 3))
#define BX(k) (8 * (size_t)((k) >> 2) + (size_t)((k) & 3))

/* Hot queries are compiled twice on x86-64 with GCC, for baseline and for
 * AVX2, and picked at load time (ifunc); same results either way. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__) && \
    !defined(SL2_NO_CLONES)
#define SL2_HOT __attribute__((target_clones("avx2", "default")))
#else
#define SL2_HOT
#endif

/* --------------------------------------------------------- point-triangle */

/* |q - p0 - s e0 - t e1|^2 over the first m coordinates. */
SL2_INLINE double
resid2(const double *q, const double *g, int m, double s, double t)
{
    v4d vf = {0.0, 0.0, 0.0, 0.0};
    int k = 0;
    for (; k + 4 <= m; k += 4) {
        const double *x = g + 3 * k;
        v4d r = ld4(q + k) - ld4(x) - s * ld4(x + 4) - t * ld4(x + 8);
        vf += r * r;
    }
    double f = hsum4(vf);
    for (; k < m; k++) {
        const double *x = g + GP(k);
        double r = q[k] - x[0] - s * x[4] - t * x[8];
        f += r * r;
    }
    return f;
}

static inline double
clamp01(double x)
{
    return x > 0.0 ? (x < 1.0 ? x : 1.0) : 0.0;
}

/* The lane sums of pt_slot's three dot products, (q - p0).e0, (q - p0).e1
 * and |q - p0|^2, over whole blocks of 4 coordinates [k0, k1): a group
 * query (sl2i_bvh_nearest_group) forms the blocks its queries share once
 * and adds each query's own blocks in the same order, which gives the
 * same bits as one pass. */
typedef struct dots3 {
    v4d v0, v1, vr;
} dots3;

SL2_INLINE void
dots_blocks(const double *q, const double *g, int k0, int k1, dots3 *a)
{
    for (int k = k0; k + 4 <= k1; k += 4) {
        const double *x = g + 3 * k;
        v4d r = ld4(q + k) - ld4(x);
        a->v0 += ld4(x + 4) * r;
        a->v1 += ld4(x + 8) * r;
        a->vr += r * r;
    }
}

SL2_INLINE double pt_finish(const double *q, const double *g, const double *gm, int m, double thr2, double d0,
                            double d1, double rr, double *os, double *ot);

/* pt_finish's rounding bound and first reject, written once for its scalar
 * use and for the group query's four lanes (sl2i_bvh_nearest_group), which
 * must reject exactly where pt_finish does. |f_computed - f| <= err for
 * every candidate: the terms of f are bounded by (|r| + |e0| + |e1|)^2 <=
 * 3 (rr + a + c), and the dot products carry at most m roundings each.
 * Every candidate has f = rr - 2 (s d0 + t d1) + |s e0 + t e1|^2 with
 * s, t >= 0, s + t <= 1, so f >= rr - 2 max(d0, d1, 0): most far triangles
 * end there (dmax = max(d0, d1, 0)), before any candidate. */
#define PT_ERR(m, rr, a, c) (6.0 * (double)((m) + 8) * DBL_EPSILON * ((rr) + (a) + (c)) + DBL_MIN)
#define PT_FAR(rr, dmax, err, thr2) ((rr) - 2.0 * (dmax) - 2.0 * (err) > (thr2))

/* A triangle is thin when det <= THIN * a c (det = a c - b^2 = a c sin^2
 * of the angle at p0). Cramer's rule on the normal equations then loses
 * about ac / det of the digits of the interior point: the numerators
 * c d0 - b d1 and a d1 - b d0 cancel, and the point moves by that relative
 * error times the triangle's size, which is also the error of the
 * distance of a query on or near the triangle. Real embeddings have many
 * such triangles (tosca_r5k cat0 at m = 4: 17% below det/ac = 1e-4, 0.4%
 * below 1e-8, so 1e-8 of the size is lost there, where the searches
 * assume the tolerance 1e-11). Below THIN (at most 2e-13 of the size
 * lost above it), the interior point comes from thin_interior(), unless
 * the query is far enough from the plane that Cramer's error cannot show
 * (pt_finish). */
#define THIN 1e-3

/* The interior stationary point of a thin triangle, stably: h = the part
 * of e1 orthogonal to e0, by two Gram-Schmidt passes with fma (so that
 * h = e1 - beta e0 holds to one rounding per coordinate, in the plane,
 * however small h is), then t = (r.h)/(h.h) and s = (d0 - t b)/a from
 * the first normal equation. An error of t moves the point along h only
 * (s compensates), by about m eps |r|: the distance of a query on the
 * triangle comes out at rounding level. False when h vanishes. */
#define THIN_INTERIOR(name, attr)                                                                          \
    attr static bool name(const double *q, const double *g, int m, double a, double b, double d0, double *os, \
                          double *ot)                                                                          \
    {                                                                                                          \
        const double beta = b / a;                                                                             \
        double he = 0.0;                                                                                       \
        for (int k = 0; k < m; k++) {                                                                          \
            const double *x = g + GP(k);                                                                       \
            he += fma(-beta, x[4], x[8]) * x[4];                                                               \
        }                                                                                                      \
        const double gamma = he / a;                                                                           \
        double hh = 0.0, rh = 0.0;                                                                             \
        for (int k = 0; k < m; k++) {                                                                          \
            const double *x = g + GP(k);                                                                       \
            double h = fma(-gamma, x[4], fma(-beta, x[4], x[8]));                                              \
            hh += h * h;                                                                                       \
            rh += (q[k] - x[0]) * h;                                                                           \
        }                                                                                                      \
        if (!(hh > 0.0)) {                                                                                     \
            return false;                                                                                      \
        }                                                                                                      \
        double t = rh / hh;                                                                                    \
        *ot = t;                                                                                               \
        *os = (d0 - t * b) / a;                                                                                \
        return true;                                                                                           \
    }

/* fma is correctly rounded however it is computed, so both give the same
 * bits; the second is the instruction where the CPU has it (libm's fma
 * is a call per coordinate). C11 mode contracts nothing else into an FMA. */
THIN_INTERIOR(thin_interior_lib, )
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
THIN_INTERIOR(thin_interior_fma, __attribute__((target("fma"))))
#endif

SL2_INLINE bool
thin_interior(const double *q, const double *g, int m, double a, double b, double d0, double *os, double *ot)
{
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
    if (__builtin_cpu_supports("fma")) {
        return thin_interior_fma(q, g, m, a, b, d0, os, ot);
    }
#endif
    return thin_interior_lib(q, g, m, a, b, d0, os, ot);
}

/* pt_slot from block sums over [0, m & ~3): the remaining coordinates. */
SL2_INLINE double
pt_from(const double *q, const double *g, const double *gm, int m, double thr2, const dots3 *a, double *os,
        double *ot)
{
    double d0 = hsum4(a->v0), d1 = hsum4(a->v1), rr = hsum4(a->vr);
    for (int k = m & ~3; k < m; k++) {
        const double *x = g + GP(k);
        double r = q[k] - x[0];
        d0 += x[4] * r;
        d1 += x[8] * r;
        rr += r * r;
    }
    return pt_finish(q, g, gm, m, thr2, d0, d1, rr, os, ot);
}

/* Core routine on a prepared slot: p0, e0, e1, then a b c det e12.
 *
 * Candidates (the interior stationary point, one clamped point per edge)
 * are compared with the expanded quadratic form, which is cheap, and only
 * those within its rounding bound `err` of the smallest are evaluated from
 * the explicit residual; the returned value is the smallest explicit one.
 * When even the smallest quadratic form exceeds thr2 by more than err the
 * triangle is certainly farther than thr2 and INFINITY is returned
 * without any residual. The value returned otherwise does not depend on
 * thr2, so a query that rejects triangles returns exactly what a scan
 * that evaluates all of them returns. */
SL2_INLINE double
pt_slot(const double *q, const double *g, int n, const double *gm, int m, double thr2, double *os,
        double *ot)
{
    (void)n;
    dots3 a = {{0.0, 0.0, 0.0, 0.0}, {0.0, 0.0, 0.0, 0.0}, {0.0, 0.0, 0.0, 0.0}};
    dots_blocks(q, g, 0, m & ~3, &a);
    return pt_from(q, g, gm, m, thr2, &a, os, ot);
}

/* The rest of pt_slot from the three dot products. */
SL2_INLINE double
pt_finish(const double *q, const double *g, const double *gm, int m, double thr2, double d0, double d1,
          double rr, double *os, double *ot)
{
    const double a = gm[0], b = gm[1], c = gm[2], det = gm[3];
    const double ia = gm[5], ic = gm[6], ie12 = gm[7], idet = gm[8];
    const double err = PT_ERR(m, rr, a, c);
    double dmax = d0 > d1 ? d0 : d1;
    dmax = dmax > 0.0 ? dmax : 0.0;
    if (PT_FAR(rr, dmax, err, thr2)) {
        return INFINITY;
    }
    double cs[4], ct[4], cf[4];
    int nc = 0;
    if (det > THIN * a * c) {
        double s = (c * d0 - b * d1) * idet;
        double t = (a * d1 - b * d0) * idet;
        if (s >= 0.0 && t >= 0.0 && s + t <= 1.0) {
            /* the global minimum of the quadratic lies in the triangle */
            double f = rr - 2.0 * s * d0 - 2.0 * t * d1 + s * s * a + 2.0 * s * t * b + t * t * c;
            if (f - err > thr2) {
                return INFINITY;
            }
            *os = s;
            *ot = t;
            return resid2(q, g, m, s, t);
        }
    } else if (a > 0.0 && c > 0.0) {
        /* thin: the interior point, if inside, is one candidate among
         * the edges' (which are accurate: each a 1-D projection). Cramer's
         * point moves off the true one by at most mv ~ 4 (m + 3) eps |r|
         * max(a, c)^2 / det (the numerators' rounding over det), which
         * lifts the distance d by at most mv^2 / (2 d): where that stays
         * at rounding level of the problem's size (a query far from the
         * plane, the common case), Cramer's point is kept; else (a query
         * near a thin triangle) thin_interior() computes it */
        double s = 0.0, t = 0.0;
        bool have = false;
        if (det > 0.0) {
            s = (c * d0 - b * d1) * idet;
            t = (a * d1 - b * d0) * idet;
            double amax = a > c ? a : c;
            double mv = 4.0 * (double)(m + 3) * DBL_EPSILON * sqrt(rr) * amax * amax * idet;
            double f = rr - 2.0 * s * d0 - 2.0 * t * d1 + s * s * a + 2.0 * s * t * b + t * t * c - err;
            have = fabs(s) <= 2.0 && fabs(t) <= 2.0 && f > 4.0 * mv * mv &&
                   mv * mv <= 16.0 * DBL_EPSILON * sqrt(f * (rr + a + c));
        }
        if ((have || thin_interior(q, g, m, a, b, d0, &s, &t)) && s >= 0.0 && t >= 0.0 && s + t <= 1.0) {
            cs[nc] = s;
            ct[nc] = t;
            cf[nc++] = rr - 2.0 * s * d0 - 2.0 * t * d1 + s * s * a + 2.0 * s * t * b + t * t * c;
        }
    }
    /* edge p0 p1 (t = 0) */
    double s = clamp01(d0 * ia); /* ia = 0 for a point edge */
    cs[nc] = s;
    ct[nc] = 0.0;
    cf[nc++] = rr - 2.0 * s * d0 + s * s * a;
    /* edge p0 p2 (s = 0) */
    double t = clamp01(d1 * ic);
    cs[nc] = 0.0;
    ct[nc] = t;
    cf[nc++] = rr - 2.0 * t * d1 + t * t * c;
    /* edge p1 p2: p1 + u (p2 - p1), (q - p1).(p2 - p1) = d1 - d0 - b + a */
    double u = clamp01((d1 - d0 - b + a) * ie12);
    s = 1.0 - u;
    cs[nc] = s;
    ct[nc] = u;
    cf[nc++] = rr - 2.0 * s * d0 - 2.0 * u * d1 + s * s * a + 2.0 * s * u * b + u * u * c;
    double fmin = cf[0];
    for (int i = 1; i < nc; i++) {
        fmin = cf[i] < fmin ? cf[i] : fmin;
    }
    if (fmin - err > thr2) {
        return INFINITY;
    }
    double best = INFINITY, bs = 0.0, bt = 0.0;
    for (int i = 0; i < nc; i++) {
        if (cf[i] <= fmin + 2.0 * err) {
            double f = resid2(q, g, m, cs[i], ct[i]);
            if (f < best) {
                best = f;
                bs = cs[i];
                bt = ct[i];
            }
        }
    }
    *os = bs;
    *ot = bt;
    return best;
}

/* Fill a slot's geometry (n coordinates, zero-padded to a whole block)
 * from three vertex rows. */
SL2_INLINE void
geo_fill(double *g, const double *p0, const double *p1, const double *p2, int n)
{
    memset(g, 0, 12 * (size_t)((n + 3) / 4) * sizeof(double));
    for (int k = 0; k < n; k++) {
        g[GP(k)] = p0[k];
        g[GP(k) + 4] = p1[k] - p0[k];
        g[GP(k) + 8] = p2[k] - p0[k];
    }
}

/* Gram entries of a slot in its first m coordinates: a b c det e12 and
 * the reciprocals of a, c, e12, det (0 where the value is 0). */
SL2_INLINE void
gram_fill(double *gm, const double *g, int n, int m)
{
    (void)n;
    double e0[64], e1[64], d[64];
    for (int k = 0; k < m; k++) {
        e0[k] = g[GP(k) + 4];
        e1[k] = g[GP(k) + 8];
        d[k] = e1[k] - e0[k];
    }
    /* summed in the lanes pt_slot uses, so that a query at p1 (or p2)
     * has (q - p0).e0 == a exactly and lands on the vertex exactly */
    double a = bdot(e0, e0, m), b = bdot(e0, e1, m), c = bdot(e1, e1, m), e12 = bdot(d, d, m);
    double det = a * c - b * b;
    if (!(det > 1e-4 * a * c)) {
        /* thin or degenerate: Lagrange's identity, a c - b^2 =
         * sum_{i<j} (e0_i e1_j - e0_j e1_i)^2, exact in sign */
        det = 0.0;
        for (int i = 0; i < m; i++) {
            for (int j = i + 1; j < m; j++) {
                double x = e0[i] * e1[j] - e0[j] * e1[i];
                det += x * x;
            }
        }
    }
    gm[0] = a;
    gm[1] = b;
    gm[2] = c;
    gm[3] = det;
    gm[4] = e12;
    /* reciprocals: multiplications instead of five divisions per test */
    gm[5] = a > 0.0 ? 1.0 / a : 0.0;
    gm[6] = c > 0.0 ? 1.0 / c : 0.0;
    gm[7] = e12 > 0.0 ? 1.0 / e12 : 0.0;
    gm[8] = det > 0.0 ? 1.0 / det : 0.0;
    if (!(gm[8] < INFINITY)) { /* det subnormal: treat the triangle as degenerate */
        gm[3] = 0.0;
        gm[8] = 0.0;
    }
}

SL2_HOT double
sl2i_point_triangle(const double *q, const double *p0, const double *p1, const double *p2, int m,
                    double *s, double *t)
{
    double g[3 * 64], gm[SL2I_GRAM];
    if (m < 1 || m > 64) {
        *s = *t = 0.0;
        return NAN;
    }
    geo_fill(g, p0, p1, p2, m);
    gram_fill(gm, g, m, m);
    return pt_slot(q, g, m, gm, m, INFINITY, s, t);
}

/* ------------------------------------------------------------------ build */

typedef struct build_ctx {
    int n;
    const double *cent; /* nf x n centroids */
    int32_t *idx;       /* permutation of faces */
    double *kv;         /* scratch: split keys aligned with idx */
    sl2i_bvh *b;
    size_t next;        /* next free node */
} build_ctx;

/* Partial sort of (key, idx)[lo..hi) so that position k holds the k-th
 * smallest (ties by face index, so the build is deterministic). */
static inline bool
kless(double ka, int32_t a, double kb, int32_t b)
{
    return ka < kb || (ka == kb && a < b);
}

static void
select_kth(double *kv, int32_t *v, size_t lo, size_t hi, size_t k)
{
    while (hi - lo > 1) {
        size_t mid = lo + (hi - lo) / 2;
        /* median of three as pivot */
        size_t ix = lo, iy = mid, iz = hi - 1, ip;
        if (kless(kv[ix], v[ix], kv[iy], v[iy])) {
            ip = kless(kv[iy], v[iy], kv[iz], v[iz]) ? iy : (kless(kv[ix], v[ix], kv[iz], v[iz]) ? iz : ix);
        } else {
            ip = kless(kv[ix], v[ix], kv[iz], v[iz]) ? ix : (kless(kv[iy], v[iy], kv[iz], v[iz]) ? iz : iy);
        }
        double pk = kv[ip];
        int32_t pv = v[ip];
        /* three-way partition: < pivot, == pivot, > pivot */
        size_t lt = lo, i = lo, gt = hi;
        while (i < gt) {
            if (kless(kv[i], v[i], pk, pv)) {
                double tk = kv[lt];
                int32_t tv = v[lt];
                kv[lt] = kv[i];
                v[lt++] = v[i];
                kv[i] = tk;
                v[i++] = tv;
            } else if (kless(pk, pv, kv[i], v[i])) {
                --gt;
                double tk = kv[gt];
                int32_t tv = v[gt];
                kv[gt] = kv[i];
                v[gt] = v[i];
                kv[i] = tk;
                v[i] = tv;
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

/* Internal nodes of the subtree over c triangles: the median split makes
 * the node numbering a function of the counts alone, so two subtrees can
 * be built at once with the numbers the serial build gives them. */
static size_t
internal_nodes(size_t c)
{
    return c <= SL2I_BVH_LEAF ? 0 : 1 + internal_nodes(c / 2) + internal_nodes(c - c / 2);
}

static void build_node(build_ctx *bc, size_t node, size_t lo, size_t hi);

/* Split node (over [lo, hi), more than a leaf) at the median of its
 * widest centroid extent; returns its first child's index (the next two
 * free ones) and the split in *mid. */
static size_t
split_node(build_ctx *bc, size_t node, size_t lo, size_t hi, size_t *midp)
{
    const int n = bc->n;
    sl2i_bvh *b = bc->b;
    double clo[64], chi[64];
    for (int k = 0; k < n; k++) {
        clo[k] = INFINITY;
        chi[k] = -INFINITY;
    }
    for (size_t i = lo; i < hi; i++) {
        const double *c = bc->cent + (size_t)bc->idx[i] * (size_t)n;
        for (int k = 0; k < n; k++) {
            clo[k] = c[k] < clo[k] ? c[k] : clo[k];
            chi[k] = c[k] > chi[k] ? c[k] : chi[k];
        }
    }
    int axis = 0;
    double ext = -1.0;
    for (int k = 0; k < n; k++) {
        if (chi[k] - clo[k] > ext) {
            ext = chi[k] - clo[k];
            axis = k;
        }
    }
    size_t mid = lo + (hi - lo) / 2;
    for (size_t i = lo; i < hi; i++) {
        bc->kv[i] = bc->cent[(size_t)bc->idx[i] * (size_t)n + (size_t)axis];
    }
    select_kth(bc->kv, bc->idx, lo, hi, mid);
    size_t child = bc->next;
    bc->next += 2;
    b->node[2 * node] = (int32_t)child;
    b->node[2 * node + 1] = 0;
    *midp = mid;
    return child;
}

/* Topology only; boxes are filled bottom-up afterwards. */
static void
build_node(build_ctx *bc, size_t node, size_t lo, size_t hi)
{
    sl2i_bvh *b = bc->b;
    if (hi - lo <= SL2I_BVH_LEAF) {
        b->node[2 * node] = (int32_t)lo;
        b->node[2 * node + 1] = (int32_t)(hi - lo);
        return;
    }
    size_t mid;
    size_t child = split_node(bc, node, lo, hi, &mid);
    build_node(bc, child, lo, mid);
    build_node(bc, child + 1, mid, hi);
}

/* Node boxes from the leaves up (children always have larger indices):
 * the nodes [lo, hi), last first. */
static void
fill_boxes(sl2i_bvh *b, size_t nlo, size_t nhi)
{
    const int n = b->dim;
    for (size_t nd = nhi; nd-- > nlo;) {
        double *box = b->box + nd * b->bstride;
        int32_t first = b->node[2 * nd], count = b->node[2 * nd + 1];
        /* blocked: box[BX(k)] = lo_k, box[BX(k) + 4] = hi_k; padding 0 */
        memset(box, 0, b->bstride * sizeof(double));
        for (int k = 0; k < n; k++) {
            box[BX(k)] = INFINITY;
            box[BX(k) + 4] = -INFINITY;
        }
        if (count > 0) {
            for (int32_t i = first; i < first + count; i++) {
                const double *g = b->geo + (size_t)i * b->gstride;
                const double *v1 = b->pts + (size_t)b->vid[3 * (size_t)i + 1] * (size_t)b->stride;
                const double *v2 = b->pts + (size_t)b->vid[3 * (size_t)i + 2] * (size_t)b->stride;
                for (int k = 0; k < n; k++) {
                    /* exact vertex coordinates and the rounded p0 + e the
                     * distance routine evaluates */
                    double x = g[GP(k)], y = v1[k], z = v2[k];
                    double y2 = x + g[GP(k) + 4], z2 = x + g[GP(k) + 8];
                    double lo = x, hi = x;
                    lo = y < lo ? y : lo;
                    lo = z < lo ? z : lo;
                    lo = y2 < lo ? y2 : lo;
                    lo = z2 < lo ? z2 : lo;
                    hi = y > hi ? y : hi;
                    hi = z > hi ? z : hi;
                    hi = y2 > hi ? y2 : hi;
                    hi = z2 > hi ? z2 : hi;
                    box[BX(k)] = lo < box[BX(k)] ? lo : box[BX(k)];
                    box[BX(k) + 4] = hi > box[BX(k) + 4] ? hi : box[BX(k) + 4];
                }
            }
        } else {
            for (int c = 0; c < 2; c++) {
                const double *cb = b->box + (size_t)(first + c) * b->bstride;
                for (int k = 0; k < n; k++) {
                    size_t l = BX(k), h = BX(k) + 4;
                    box[l] = cb[l] < box[l] ? cb[l] : box[l];
                    box[h] = cb[h] > box[h] ? cb[h] : box[h];
                }
            }
        }
    }
}

/* The two halves of a parallel build (sl2i_bvh_build_par): part i of 2
 * builds the subtree of the root's child i, fills its triangles' slots
 * and its boxes. */
typedef struct halfjob {
    build_ctx bc[2];
    size_t child, mid, nf;
    size_t first[2], last[2]; /* node ranges of the two subtrees (beside the child itself) */
    const double *pts;
    int stride;
    const int32_t *faces;
} halfjob;

static void fill_slots(sl2i_bvh *b, const double *pts, int stride, const int32_t *faces, const int32_t *idx,
                       size_t lo, size_t hi);

static void
half_topology(void *ctx, size_t i)
{
    halfjob *h = ctx;
    size_t lo = i == 0 ? 0 : h->mid, hi = i == 0 ? h->mid : h->nf;
    build_node(&h->bc[i], h->child + i, lo, hi);
}

static void
half_fill(void *ctx, size_t i)
{
    halfjob *h = ctx;
    sl2i_bvh *b = h->bc[0].b;
    size_t lo = i == 0 ? 0 : h->mid, hi = i == 0 ? h->mid : h->nf;
    fill_slots(b, h->pts, h->stride, h->faces, h->bc[0].idx, lo, hi);
    fill_boxes(b, h->first[i], h->last[i]);
    fill_boxes(b, h->child + i, h->child + i + 1);
}

/* The slots [lo, hi) in tree order: face ids, geometry, Gram entries. */
static void
fill_slots(sl2i_bvh *b, const double *pts, int stride, const int32_t *faces, const int32_t *idx, size_t lo,
           size_t hi)
{
    const int n = b->dim;
    for (size_t i = lo; i < hi; i++) {
        size_t f = (size_t)idx[i];
        b->face[i] = (int32_t)f;
        b->slot[f] = (int32_t)i;
        for (int j = 0; j < 3; j++) {
            b->vid[3 * i + (size_t)j] = faces[3 * f + (size_t)j];
        }
        double *g = b->geo + i * b->gstride;
        geo_fill(g, pts + (size_t)faces[3 * f] * (size_t)stride, pts + (size_t)faces[3 * f + 1] * (size_t)stride,
                 pts + (size_t)faces[3 * f + 2] * (size_t)stride, n);
        gram_fill(b->gram + SL2I_GRAM * i, g, n, n);
    }
}

/* The distinct vertices of every node that gets a slab, ascending (what
 * slab_fill reads at every query dimension m, so they are collected once
 * per tree): a leaf sorts its triangles' ids, a larger node merges its two
 * children's lists (children have larger indices: done first). False when
 * out of memory. */
static bool
slab_vertices(sl2i_bvh *b)
{
    size_t cap = 0;
    for (size_t nd = 0; nd < b->nnodes; nd++) {
        size_t c = (size_t)(b->rng[2 * nd + 1] - b->rng[2 * nd]);
        cap += c <= SL2I_SLAB_MAX ? 3 * c : 0;
    }
    if (cap > (size_t)INT32_MAX) {
        return false; /* offsets are int32: past ~2.4e8 triangles (reported as out of memory) */
    }
    b->svl = sl2i_malloc_array(b->nnodes, 2 * sizeof(int32_t));
    b->sv = sl2i_malloc_array(cap > 0 ? cap : 1, sizeof(int32_t));
    if (!b->svl || !b->sv) {
        return false;
    }
    size_t pos = 0;
    for (size_t nd = b->nnodes; nd-- > 0;) {
        const int32_t lo = b->rng[2 * nd], hi = b->rng[2 * nd + 1];
        int32_t *out = b->sv + pos;
        size_t nv = 0;
        b->svl[2 * nd] = (int32_t)pos;
        b->svl[2 * nd + 1] = 0;
        if (hi - lo > SL2I_SLAB_MAX) {
            continue;
        }
        int32_t first = b->node[2 * nd], count = b->node[2 * nd + 1];
        if (count > 0) {
            /* insertion of each id into the sorted distinct ones */
            for (int32_t i = lo; i < hi; i++) {
                for (int j = 0; j < 3; j++) {
                    int32_t x = b->vid[3 * (size_t)i + (size_t)j];
                    size_t p = nv;
                    while (p > 0 && out[p - 1] > x) {
                        p--;
                    }
                    if (p > 0 && out[p - 1] == x) {
                        continue;
                    }
                    memmove(out + p + 1, out + p, (nv - p) * sizeof(int32_t));
                    out[p] = x;
                    nv++;
                }
            }
        } else {
            const int32_t *l = b->sv + b->svl[2 * (size_t)first], *r = b->sv + b->svl[2 * (size_t)first + 2];
            size_t nl = (size_t)b->svl[2 * (size_t)first + 1], nr = (size_t)b->svl[2 * (size_t)first + 3];
            size_t i = 0, k = 0;
            while (i < nl || k < nr) {
                int32_t x = k >= nr || (i < nl && l[i] <= r[k]) ? l[i] : r[k];
                i += i < nl && l[i] == x;
                k += k < nr && r[k] == x;
                out[nv++] = x;
            }
        }
        b->svl[2 * nd + 1] = (int32_t)nv;
        pos += nv;
    }
    b->nsv = pos;
    return true;
}

sl2_status
sl2i_bvh_build(const double *pts, size_t nv, int stride, int n, const int32_t *faces, size_t nf,
               double scale, sl2i_bvh **out, sl2_error *err)
{
    return sl2i_bvh_build_par(pts, nv, stride, n, faces, nf, scale, NULL, NULL, out, err);
}

sl2_status
sl2i_bvh_build_par(const double *pts, size_t nv, int stride, int n, const int32_t *faces, size_t nf,
                   double scale, sl2i_pfor pfor, void *pool, sl2i_bvh **out, sl2_error *err)
{
    *out = NULL;
    if (n < 1 || n > 64 || stride < n || nf == 0 || nf > (size_t)INT32_MAX / 2) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "cannot build a hierarchy of %zu triangles in %d dimensions", nf, n);
    }
    (void)nv;
    sl2i_bvh *b = sl2i_calloc(1, sizeof(*b));
    double *cent = NULL;
    int32_t *idx = NULL;
    if (!b) {
        return SL2_ENOMEM_ERR(err, "a triangle hierarchy");
    }
    b->dim = n;
    b->nt = nf;
    b->gstride = 12 * (size_t)((n + 3) / 4);
    b->bstride = 8 * (size_t)((n + 3) / 4);
    b->pts = pts;
    b->stride = stride;
    b->tol = 1e-11 * (scale > 0.0 ? scale : 1.0);
    b->nnodes = 2 * nf; /* a binary tree with nf leaves at most has 2 nf - 1 nodes */
    b->geo = sl2i_malloc_big(nf, b->gstride * sizeof(double));
    b->gram = sl2i_malloc_array(nf, SL2I_GRAM * sizeof(double));
    b->face = sl2i_malloc_array(nf, sizeof(int32_t));
    b->slot = sl2i_malloc_array(nf, sizeof(int32_t));
    b->vid = sl2i_malloc_array(nf, 3 * sizeof(int32_t));
    b->box = sl2i_malloc_array(b->nnodes, b->bstride * sizeof(double));
    b->node = sl2i_malloc_array(b->nnodes, 2 * sizeof(int32_t));
    b->rng = sl2i_malloc_array(b->nnodes, 2 * sizeof(int32_t));
    cent = sl2i_malloc_array(nf, (size_t)n * sizeof(double));
    idx = sl2i_malloc_array(nf, sizeof(int32_t));
    double *kv = sl2i_malloc_array(nf, sizeof(double));
    if (!b->geo || !b->gram || !b->face || !b->slot || !b->vid || !b->box || !b->node || !b->rng || !cent || !idx ||
        !kv) {
        sl2i_free(cent);
        sl2i_free(idx);
        sl2i_free(kv);
        sl2i_bvh_destroy(b);
        return SL2_ENOMEM_ERR(err, "a triangle hierarchy");
    }
    for (size_t f = 0; f < nf; f++) {
        double *c = cent + f * (size_t)n;
        const double *p0 = pts + (size_t)faces[3 * f] * (size_t)stride;
        const double *p1 = pts + (size_t)faces[3 * f + 1] * (size_t)stride;
        const double *p2 = pts + (size_t)faces[3 * f + 2] * (size_t)stride;
        for (int k = 0; k < n; k++) {
            c[k] = (p0[k] + p1[k] + p2[k]) / 3.0;
        }
        idx[f] = (int32_t)f;
    }
    build_ctx bc = {n, cent, idx, kv, b, 1};
    if (pfor && nf > SL2I_BVH_LEAF) {
        /* the root's split here, its two subtrees on two threads with the
         * node numbers the serial build gives them (the same tree) */
        halfjob h;
        memset(&h, 0, sizeof(h));
        h.nf = nf;
        h.pts = pts;
        h.stride = stride;
        h.faces = faces;
        h.child = split_node(&bc, 0, 0, nf, &h.mid);
        h.bc[0] = bc;
        h.bc[1] = bc;
        h.first[0] = bc.next;
        h.last[0] = h.first[1] = bc.next + 2 * internal_nodes(h.mid);
        h.last[1] = h.first[1] + 2 * internal_nodes(nf - h.mid);
        h.bc[1].next = h.first[1];
        pfor(pool, 2, half_topology, &h);
        b->nnodes = h.last[1];
        pfor(pool, 2, half_fill, &h);
        fill_boxes(b, 0, 1);
    } else {
        build_node(&bc, 0, 0, nf);
        b->nnodes = bc.next;
        fill_slots(b, pts, stride, faces, idx, 0, nf);
        fill_boxes(b, 0, b->nnodes);
    }
    /* slot range of every node, children (larger indices) before parents */
    for (size_t nd = b->nnodes; nd-- > 0;) {
        int32_t first = b->node[2 * nd], count = b->node[2 * nd + 1];
        if (count > 0) {
            b->rng[2 * nd] = first;
            b->rng[2 * nd + 1] = first + count;
        } else {
            b->rng[2 * nd] = b->rng[2 * (size_t)first];
            b->rng[2 * nd + 1] = b->rng[2 * (size_t)first + 3];
        }
    }
    sl2i_free(cent);
    sl2i_free(idx);
    sl2i_free(kv);
    if (!slab_vertices(b)) {
        sl2i_bvh_destroy(b);
        return SL2_ENOMEM_ERR(err, "a triangle hierarchy");
    }
    *out = b;
    return SL2_OK;
}

/* ------------------------------------------------------------------ slabs
 *
 * A node of at most SLAB_MAX triangles is a small patch of the embedded
 * surface, nearly flat at its own scale, but tilted against every axis:
 * its box is loose (slack about its diameter), which is what makes a
 * query far from the surface visit many nodes. Its slab is tight: with
 * orthonormal u_1 .. u_K (K = SL2I_SLAB_AXES) and a centre c, every vertex is
 * p = c + sum_j s_j u_j + r with r orthogonal to all u_j, s_j in
 * [lo_j, hi_j], |r| <= h; the set of such points is convex, so it holds
 * the triangles too, and for a query q = c + sum_j al_j u_j + r_q,
 *   |q - p|^2 = sum_j (al_j - s_j)^2 + |r_q - r|^2
 *            >= sum_j dist(al_j, [lo_j, hi_j])^2 + max(0, |r_q| - h)^2.
 * u_1, u_2 span the plane of the middle triangle; each further axis is the
 * direction of the largest remaining residual. A curved patch leaves the
 * tangent plane by its second fundamental form, which in R^m points into
 * up to three normal directions: with them among the axes, h is the
 * patch's third-order deviation, not its second-order bulge, so the bound
 * of a query far from the surface (where the loose ones visit the most
 * nodes) is much closer to the distance. K = 4 against K = 2: FBS d_20 on
 * a cross-class TOSCA pair 20% faster, exhaustive d_15 25%; K = 5 measured
 * within the noise of K = 4, and node_d2 projects onto exactly 4 axes in
 * one vector, so K is 4. The extents are measured
 * with the computed axes and padded, and |r_q|^2 = |q - c|^2 - sum al_j^2
 * is reduced by its rounding bound, so the bound stays below the true
 * distance; the remaining error (from the axes being orthonormal only to
 * rounding; each is orthogonalised twice) is far below the pruning
 * tolerance. */

#define SLAB_MAX SL2I_SLAB_MAX

/* v -= (v . u) u over m coordinates; returns v . u (the dot products 4
 * lanes wide, as everywhere in the fit: the slab's pad covers their
 * rounding) */
SL2_INLINE double
deflate(double *v, const double *u, int m)
{
    double d = bdot(v, u, m);
    for (int k = 0; k < m; k++) {
        v[k] -= d * u[k];
    }
    return d;
}

SL2_INLINE double
norm2(const double *v, int m)
{
    return bdot(v, v, m);
}

/* A slab in memory (SL2I_SLAB(m) doubles): the centre c (m), the axes
 * coordinate by coordinate (u_0[k] .. u_3[k] for k = 0 .. m-1, so a query
 * projects onto all four with one vector per coordinate), lo (4), hi (4),
 * then the thickness h (< 0: no slab). */
_Static_assert(SL2I_SLAB_AXES == 4, "node_d2 projects onto the slab axes 4 lanes at once");

SL2_HOT static void
slab_fill(const sl2i_bvh *b, int m, size_t nd, size_t lo, size_t hi, double *sl)
{
    double *c = sl, *ext = sl + (SL2I_SLAB_AXES + 1) * (size_t)m;
    double u[SL2I_SLAB_AXES][SL2_MAX_DIM];
    for (int j = 0; j < SL2I_SLAB_AXES; j++) {
        memset(u[j], 0, (size_t)m * sizeof(double));
    }
    ext[2 * SL2I_SLAB_AXES] = -1.0;
    /* the node's distinct vertices, ascending (a patch shares most of them) */
    const int32_t *vs = b->sv + b->svl[2 * nd];
    const size_t nv = (size_t)b->svl[2 * nd + 1];
    const double *g = b->geo + ((lo + hi) / 2) * b->gstride;
    for (int k = 0; k < m; k++) {
        c[k] = g[GP(k)] + (g[GP(k) + 4] + g[GP(k) + 8]) / 3.0;
        u[0][k] = g[GP(k) + 4];
        u[1][k] = g[GP(k) + 8];
    }
    double n1 = norm2(u[0], m), e1 = norm2(u[1], m);
    if (!(n1 > 0.0)) {
        return;
    }
    n1 = 1.0 / sqrt(n1);
    for (int k = 0; k < m; k++) {
        u[0][k] *= n1;
    }
    deflate(u[1], u[0], m);
    double n2 = norm2(u[1], m);
    /* a thin middle triangle gives a poor plane: keep the box */
    if (!(n2 > 1e-6 * e1)) {
        memset(u[1], 0, (size_t)m * sizeof(double));
        return;
    }
    n2 = 1.0 / sqrt(n2);
    for (int k = 0; k < m; k++) {
        u[1][k] *= n2;
    }
    /* further axes: the largest residual of the vertices, orthogonalised */
    int na = 2;
    double res[3 * SLAB_MAX * SL2_MAX_DIM];
    double rmax = 0.0;
    /* Each vertex's residual is deflated axis by axis (modified
     * Gram-Schmidt); the dot products are its coordinates along the axes,
     * and what is left at the end is its distance off them. Both differ
     * from the direct projections by a few ulps of |p - c|, which the pad
     * below covers. rn: the residuals' squared norms, kept up to date, to
     * choose the next axis. */
    double pr[3 * SLAB_MAX][SL2I_SLAB_AXES], rn[3 * SLAB_MAX];
    for (size_t v = 0; v < nv; v++) {
        const double *p = b->pts + (size_t)vs[v] * (size_t)b->stride;
        double *x = res + v * (size_t)m;
        for (int k = 0; k < m; k++) {
            x[k] = p[k] - c[k];
        }
        double rr = norm2(x, m);
        rmax = rr > rmax ? rr : rmax;
        pr[v][0] = deflate(x, u[0], m);
        pr[v][1] = deflate(x, u[1], m);
        rn[v] = rr - pr[v][0] * pr[v][0] - pr[v][1] * pr[v][1];
        for (int a = 2; a < SL2I_SLAB_AXES; a++) {
            pr[v][a] = 0.0;
        }
    }
    for (; na < SL2I_SLAB_AXES && na < m; na++) {
        double best = 0.0;
        size_t bv = 0;
        for (size_t v = 0; v < nv; v++) {
            if (rn[v] > best) {
                best = rn[v];
                bv = v;
            }
        }
        if (!(best > 1e-12 * rmax)) {
            break; /* flat to rounding: the remaining axes stay 0 */
        }
        memcpy(u[na], res + bv * (size_t)m, (size_t)m * sizeof(double));
        for (int pass = 0; pass < 2; pass++) {
            for (int a = 0; a < na; a++) {
                deflate(u[na], u[a], m);
            }
        }
        double nn = 1.0 / sqrt(norm2(u[na], m));
        for (int k = 0; k < m; k++) {
            u[na][k] *= nn;
        }
        for (size_t v = 0; v < nv; v++) {
            double d = deflate(res + v * (size_t)m, u[na], m);
            pr[v][na] = d;
            rn[v] -= d * d;
        }
    }
    /* extents and thickness */
    double elo[SL2I_SLAB_AXES], ehi[SL2I_SLAB_AXES], h2 = 0.0;
    for (int a = 0; a < SL2I_SLAB_AXES; a++) {
        elo[a] = a < na ? INFINITY : 0.0;
        ehi[a] = a < na ? -INFINITY : 0.0;
    }
    for (size_t v = 0; v < nv; v++) {
        for (int a = 0; a < na; a++) {
            elo[a] = pr[v][a] < elo[a] ? pr[v][a] : elo[a];
            ehi[a] = pr[v][a] > ehi[a] ? pr[v][a] : ehi[a];
        }
        double rr = norm2(res + v * (size_t)m, m);
        h2 = rr > h2 ? rr : h2;
    }
    double cn = 0.0;
    for (int k = 0; k < m; k++) {
        cn = fabs(c[k]) > cn ? fabs(c[k]) : cn;
    }
    /* rounding of the projections and of the vertex rows p0 + e the
     * distance routine evaluates: a few ulps of the coordinates */
    double pad = 64.0 * (double)(m + 4 + SL2I_SLAB_AXES) * DBL_EPSILON * (sqrt(rmax) + cn) + DBL_MIN;
    for (int k = 0; k < m; k++) {
        for (int a = 0; a < SL2I_SLAB_AXES; a++) {
            sl[(size_t)m + SL2I_SLAB_AXES * (size_t)k + (size_t)a] = u[a][k];
        }
    }
    for (int a = 0; a < SL2I_SLAB_AXES; a++) {
        ext[a] = elo[a] - pad;
        ext[SL2I_SLAB_AXES + a] = ehi[a] + pad;
    }
    ext[2 * SL2I_SLAB_AXES] = sqrt(h2) + pad;
}

sl2_status
sl2i_bvh_view_init(const sl2i_bvh *b, int m, sl2i_bvh_view *v, sl2_error *err)
{
    memset(v, 0, sizeof(*v));
    return sl2i_bvh_view_reuse(b, m, v, err);
}

sl2_status
sl2i_bvh_view_reuse(const sl2i_bvh *b, int m, sl2i_bvh_view *v, sl2_error *err)
{
    sl2_status st = sl2i_bvh_view_alloc(b, m, false, v, err);
    if (st == SL2_OK) {
        sl2i_bvh_view_fill(b, v, 0, 1);
    }
    return st;
}

sl2_status
sl2i_bvh_view_alloc(const sl2i_bvh *b, int m, bool exact, sl2i_bvh_view *v, sl2_error *err)
{
    if (m < 1 || m > b->dim) {
        return SL2_ERR(err, SL2_EINTERNAL, NULL, "hierarchy of %d dimensions queried in %d", b->dim, m);
    }
    v->m = m;
    /* a reused view keeps its buffers; new ones are sized for m = n, so
     * that the next (larger) m reuses them instead of touching new pages */
    if (!v->gram) {
        v->gram = sl2i_malloc_array(b->nt, SL2I_GRAM * sizeof(double));
    }
    if (v->slab && v->slab_cap < SL2I_SLAB(m)) {
        sl2i_free(v->slab);
        v->slab = NULL;
    }
    if (!v->slab) {
        v->slab_cap = SL2I_SLAB(exact ? m : b->dim);
        v->slab = sl2i_malloc_big(b->nnodes, v->slab_cap * sizeof(double));
    }
    if (!v->gram || !v->slab) {
        sl2i_bvh_view_free(v);
        return SL2_ENOMEM_ERR(err, "triangle Gram entries and slabs");
    }
    return SL2_OK;
}

void
sl2i_bvh_view_fill(const sl2i_bvh *b, sl2i_bvh_view *v, size_t part, size_t nparts)
{
    const int m = v->m;
    for (size_t i = b->nt * part / nparts, e = b->nt * (part + 1) / nparts; i < e; i++) {
        gram_fill(v->gram + SL2I_GRAM * i, b->geo + i * b->gstride, b->dim, m);
    }
    for (size_t nd = b->nnodes * part / nparts, e = b->nnodes * (part + 1) / nparts; nd < e; nd++) {
        const int32_t lo = b->rng[2 * nd], hi = b->rng[2 * nd + 1];
        double *sl = v->slab + nd * SL2I_SLAB(m);
        sl[SL2I_SLAB(m) - 1] = -1.0;
        if (m >= 3 && hi - lo <= SLAB_MAX) {
            slab_fill(b, m, nd, (size_t)lo, (size_t)hi, sl);
        }
    }
}

void
sl2i_bvh_view_free(sl2i_bvh_view *v)
{
    sl2i_free(v->gram);
    sl2i_free(v->slab);
    v->gram = NULL;
    v->slab = NULL;
    v->slab_cap = 0;
}

void
sl2i_bvh_destroy(sl2i_bvh *b)
{
    if (!b) {
        return;
    }
    sl2i_free(b->geo);
    sl2i_free(b->gram);
    sl2i_free(b->face);
    sl2i_free(b->slot);
    sl2i_free(b->vid);
    sl2i_free(b->box);
    sl2i_free(b->node);
    sl2i_free(b->rng);
    sl2i_free(b->svl);
    sl2i_free(b->sv);
    sl2i_free(b);
}

/* ------------------------------------------------------------------ query */

/* box_d2's coordinates [k0, m) one by one (the tail after its blocks),
 * added to d */
SL2_INLINE double
box_tail(const double *box, const double *q, int k0, int m, double d)
{
    for (int k = k0; k < m; k++) {
        double a = box[BX(k)] - q[k], c = q[k] - box[BX(k) + 4];
        double e = a > c ? a : c;
        e = e > 0.0 ? e : 0.0;
        d += e * e;
    }
    return d;
}

/* Squared distance from q to a box (first m of n coordinates); stops
 * early (checked every 4 coordinates, branch-free inside) once above limit. */
SL2_INLINE double
box_d2(const double *box, const double *q, int m, double limit)
{
    double d = 0.0;
    int k = 0;
    for (; k + 4 <= m; k += 4) {
        const double *bx = box + 2 * k;
        v4d qq = ld4(q + k);
        v4d e = max3z(ld4(bx) - qq, qq - ld4(bx + 4));
        d += hsum4(e * e);
        if (d > limit) {
            return d;
        }
    }
    return box_tail(box, q, k, m, d);
}

/* box_d2's sum over whole blocks [k0, k1), added to *d block by block as
 * box_d2 adds them (no early exit) */
SL2_INLINE void
box_blocks(const double *box, const double *q, int k0, int k1, double *d)
{
    for (int k = k0; k + 4 <= k1; k += 4) {
        const double *bx = box + 2 * k;
        v4d qq = ld4(q + k);
        v4d e = max3z(ld4(bx) - qq, qq - ld4(bx + 4));
        *d += hsum4(e * e);
    }
}

/* A slab's sums over whole blocks [k0, k1) of r = q - c: |r|^2 in lanes
 * (vc) and the projections onto the 4 axes (x, one vector per coordinate
 * of r, see slab_fill); split like dots_blocks. */
SL2_INLINE void
slab_blocks(const double *q, const double *c, const double *u, int k0, int k1, v4d *vc, v4d *x)
{
    for (int k = k0; k + 4 <= k1; k += 4) {
        v4d r = ld4(q + k) - ld4(c + k);
        *vc += r * r;
        const double *w = u + SL2I_SLAB_AXES * (size_t)k;
        *x += (r[0] * ld4(w) + r[1] * ld4(w + 4)) + (r[2] * ld4(w + 8) + r[3] * ld4(w + 12));
    }
}

/* The slab bound from the block sums over [0, m & ~3). */
SL2_INLINE double
slab_from(const double *q, const double *sl, int m, v4d vc, v4d x)
{
    const double *c = sl, *u = sl + m;
    const double *ext = sl + (SL2I_SLAB_AXES + 1) * (size_t)m;
    double dc2 = hsum4(vc);
    for (int k = m & ~3; k < m; k++) {
        double r = q[k] - c[k];
        dc2 += r * r;
        x += r * ld4(u + SL2I_SLAB_AXES * (size_t)k);
    }
    /* outside the extents along the axes (max(lo - x, x - hi, 0),
     * branch-free as in box_d2), and the part of r off the axes
     * beyond the thickness */
    v4d e = max3z(ld4(ext) - x, x - ld4(ext + SL2I_SLAB_AXES));
    double d2 = hsum4(e * e);
    double rp2 = dc2 - 8.0 * (double)(m + 4 + SL2I_SLAB_AXES) * DBL_EPSILON * dc2 - hsum4(x * x);
    double dn = rp2 > 0.0 ? sqrt(rp2) - ext[2 * SL2I_SLAB_AXES] : 0.0;
    dn = dn > 0.0 ? dn : 0.0;
    return d2 + dn * dn;
}

/* node nd's slab in view v, or NULL when it has none (use the box) */
SL2_INLINE const double *
node_slab(const sl2i_bvh_view *v, int32_t nd)
{
    if (!v->slab) {
        return NULL;
    }
    const double *sl = v->slab + (size_t)nd * SL2I_SLAB(v->m);
    return sl[(SL2I_SLAB_AXES + 1) * (size_t)v->m + 2 * SL2I_SLAB_AXES] >= 0.0 ? sl : NULL;
}

/* Lower bound of the squared distance from q to node nd's triangles: the
 * slab's when the node has one, else the box's (early exit above limit). */
SL2_INLINE double
node_d2(const sl2i_bvh *b, const sl2i_bvh_view *v, int32_t nd, const double *q, double limit)
{
    const int m = v->m;
    const double *sl = node_slab(v, nd);
    if (sl) {
        const v4d zero = {0.0, 0.0, 0.0, 0.0};
        v4d vc = zero, x = zero;
        slab_blocks(q, sl, sl + m, 0, m & ~3, &vc, &x);
        return slab_from(q, sl, m, vc, x);
    }
    return box_d2(b->box + (size_t)nd * b->bstride, q, m, limit);
}

double
sl2i_bvh_face_point(const sl2i_bvh *b, const sl2i_bvh_view *v, const double *q, int32_t face, double *s, double *t)
{
    size_t sl = (size_t)b->slot[face];
    return pt_slot(q, b->geo + sl * b->gstride, b->dim, v->gram + SL2I_GRAM * sl, v->m, INFINITY, s, t);
}

double
sl2i_bvh_node_bound(const sl2i_bvh *b, const sl2i_bvh_view *v, int32_t nd, const double *q)
{
    return node_d2(b, v, nd, q, INFINITY);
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

SL2_HOT void
sl2i_bvh_nearest_m(const sl2i_bvh *b, const sl2i_bvh_view *v, const double *q, int32_t hint,
                   double bound2, sl2i_hit *hit, uint64_t *visits)
{
    const int n = b->dim, m = v->m;
    const double *gram = v->gram;
    const size_t gs = b->gstride;
    double best2 = bound2;
    int32_t bestf = -1;
    double bs = 0.0, bt = 0.0;
    uint64_t nvis = 0;
    if (hint >= 0 && (size_t)hint < b->nt) {
        double s = 0.0, t = 0.0;
        size_t sl = (size_t)b->slot[hint];
        double f = pt_slot(q, b->geo + sl * gs, n, gram + SL2I_GRAM * sl, m, best2, &s, &t);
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
    double d0 = node_d2(b, v, 0, q, thr);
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
                double s = 0.0, t = 0.0;
                double d = pt_slot(q, b->geo + (size_t)i * gs, n, gram + SL2I_GRAM * (size_t)i, m, best2, &s, &t);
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
        double dl = node_d2(b, v, first, q, thr);
        double dr = node_d2(b, v, first + 1, q, thr);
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

/* Binary min-heap of (box distance, node) for the best-first descent. */
typedef struct heap_ent {
    double d;
    int32_t nd;
} heap_ent;

static inline void
heap_push(heap_ent *h, int *n, double d, int32_t nd)
{
    int i = (*n)++;
    while (i > 0) {
        int p = (i - 1) / 2;
        if (h[p].d <= d) {
            break;
        }
        h[i] = h[p];
        i = p;
    }
    h[i].d = d;
    h[i].nd = nd;
}

static inline void
heap_pop(heap_ent *h, int *n)
{
    heap_ent last = h[--(*n)];
    int i = 0, sz = *n;
    for (;;) {
        int c = 2 * i + 1;
        if (c >= sz) {
            break;
        }
        if (c + 1 < sz && h[c + 1].d < h[c].d) {
            c++;
        }
        if (h[c].d >= last.d) {
            break;
        }
        h[i] = h[c];
        i = c;
    }
    if (sz > 0) {
        h[i] = last;
    }
}

#define LOWER_MAX_EXPAND 256

SL2_HOT double
sl2i_bvh_lower_m(const sl2i_bvh *b, const sl2i_bvh_view *v, const double *q, int32_t hint,
                 int max_expand, uint64_t *visits)
{
    const int n = b->dim, m = v->m;
    const double *gram = v->gram;
    const size_t gs = b->gstride;
    double best2 = INFINITY;
    uint64_t nvis = 0;
    if (max_expand > LOWER_MAX_EXPAND) {
        max_expand = LOWER_MAX_EXPAND;
    }
    if (hint >= 0 && (size_t)hint < b->nt) {
        double s = 0.0, t = 0.0;
        size_t sl = (size_t)b->slot[hint];
        best2 = pt_slot(q, b->geo + sl * gs, n, gram + SL2I_GRAM * sl, m, INFINITY, &s, &t);
        nvis++;
    }
    /* each expansion pops one entry and pushes at most two */
    heap_ent h[2 * LOWER_MAX_EXPAND + 2];
    int hn = 0;
    heap_push(h, &hn, node_d2(b, v, 0, q, INFINITY), 0);
    for (int e = 0; hn > 0 && e < max_expand; e++) {
        if (h[0].d >= best2) {
            break; /* the frontier cannot hold anything nearer than best2 */
        }
        int32_t nd = h[0].nd;
        heap_pop(h, &hn);
        int32_t first = b->node[2 * nd], count = b->node[2 * nd + 1];
        if (count > 0) {
            for (int32_t i = first; i < first + count; i++) {
                double s = 0.0, t = 0.0;
                double d = pt_slot(q, b->geo + (size_t)i * gs, n, gram + SL2I_GRAM * (size_t)i, m, best2, &s, &t);
                nvis++;
                best2 = d < best2 ? d : best2;
            }
            continue;
        }
        for (int c = 0; c < 2; c++) {
            double d = node_d2(b, v, first + c, q, best2);
            if (d < best2) {
                heap_push(h, &hn, d, first + c);
            }
        }
    }
    if (visits) {
        *visits += nvis;
    }
    return hn > 0 && h[0].d < best2 ? h[0].d : best2;
}

/* ---------------------------------------------------------- group query
 *
 * K queries that agree in their first st coordinates (the sign vectors of
 * one FBS band: they differ only in the band's signs) walk the tree
 * together. Every bound and every point-triangle value is formed as the
 * single query forms it, with the shared blocks summed once and each
 * query's own blocks added after them in the same order, so each query
 * gets exactly the value, triangle and point that sl2i_bvh_nearest_m
 * gives it; only the work is shared. A node is entered while any query
 * can still improve in it, and each query is tested only where its own
 * bound allows. */

/* ------------------------------------------- group query, 4 queries wide
 *
 * When the band is one whole block (m a multiple of 4, st = m - 4, as in
 * FBS with n0 = 4), the band's arithmetic of up to four of the group's
 * queries runs in the lanes of one vector, coordinate by coordinate: lane
 * l of every step below performs, on query l's numbers, exactly the
 * operations of the single query's kernels (dots_blocks + hsum4, box_blocks,
 * slab_blocks + slab_from) in their order, so each query still gets its own
 * bits; only the horizontal sums become vertical ones. The alive queries
 * of a node are packed four at a time (the padding lanes repeat the pack's
 * first query and are ignored). Point-triangle tests that survive the
 * triangle's first reject finish query by query in pt_finish. */
typedef struct qpack {
    int n;      /* queries in the pack, 1..4 */
    int k[4];   /* their indices; padding repeats k[0] */
    v4d Q[4];   /* Q[i]: band coordinate st + i of the pack's queries */
} qpack;

SL2_INLINE v4d
bc4(double x)
{
    v4d r = {x, x, x, x};
    return r;
}

SL2_INLINE int
make_packs(uint32_t mask, const double *q, size_t qs, int st, qpack *p)
{
    int np = 0;
    while (mask) {
        qpack *pk = &p[np++];
        pk->n = 0;
        while (mask && pk->n < 4) {
            pk->k[pk->n++] = __builtin_ctz(mask);
            mask &= mask - 1;
        }
        for (int j = pk->n; j < 4; j++) {
            pk->k[j] = pk->k[0];
        }
        const double *r0 = q + (size_t)pk->k[0] * qs + st, *r1 = q + (size_t)pk->k[1] * qs + st;
        const double *r2 = q + (size_t)pk->k[2] * qs + st, *r3 = q + (size_t)pk->k[3] * qs + st;
        for (int i = 0; i < 4; i++) {
            v4d x = {r0[i], r1[i], r2[i], r3[i]};
            pk->Q[i] = x;
        }
    }
    return np;
}

/* pt_from's d0, d1, rr for the pack's queries at slot geometry g: a0 the
 * shared block sums over [0, st), then the band block as dots_blocks adds
 * it, then hsum4's order */
SL2_INLINE void
pack_dots(const qpack *pk, const double *g, int st, const dots3 *a0, v4d *d0, v4d *d1, v4d *rr)
{
    const double *x = g + 3 * (size_t)st;
    v4d v0[4], v1[4], vr[4];
    for (int i = 0; i < 4; i++) {
        v4d r = pk->Q[i] - bc4(x[i]);
        v0[i] = bc4(a0->v0[i]) + bc4(x[4 + i]) * r;
        v1[i] = bc4(a0->v1[i]) + bc4(x[8 + i]) * r;
        vr[i] = bc4(a0->vr[i]) + r * r;
    }
    *d0 = (v0[0] + v0[1]) + (v0[2] + v0[3]);
    *d1 = (v1[0] + v1[1]) + (v1[2] + v1[3]);
    *rr = (vr[0] + vr[1]) + (vr[2] + vr[3]);
}

/* box_d2 of the pack's queries from the shared part d0 (over [0, st)) */
SL2_INLINE v4d
pack_box(const qpack *pk, const double *box, int st, double d0)
{
    const double *bx = box + 2 * (size_t)st;
    v4d e2[4];
    for (int i = 0; i < 4; i++) {
        v4d e = max3z(bc4(bx[i]) - pk->Q[i], pk->Q[i] - bc4(bx[4 + i]));
        e2[i] = e * e;
    }
    return bc4(d0) + ((e2[0] + e2[1]) + (e2[2] + e2[3]));
}

/* slab_from of the pack's queries from the shared block sums vc0, x0 */
SL2_INLINE void
pack_slab(const qpack *pk, const double *sl, int m, int st, v4d vc0, v4d x0, double *out)
{
    const double *c = sl + st, *w = sl + m + SL2I_SLAB_AXES * (size_t)st;
    const double *ext = sl + (SL2I_SLAB_AXES + 1) * (size_t)m;
    v4d r[4], vc[4], x[4], e2[4], xx[4];
    for (int i = 0; i < 4; i++) {
        r[i] = pk->Q[i] - bc4(c[i]);
        vc[i] = bc4(vc0[i]) + r[i] * r[i];
    }
    for (int a = 0; a < 4; a++) {
        x[a] = bc4(x0[a]) +
               ((r[0] * bc4(w[a]) + r[1] * bc4(w[4 + a])) + (r[2] * bc4(w[8 + a]) + r[3] * bc4(w[12 + a])));
        v4d e = max3z(bc4(ext[a]) - x[a], x[a] - bc4(ext[SL2I_SLAB_AXES + a]));
        e2[a] = e * e;
        xx[a] = x[a] * x[a];
    }
    v4d dc2 = (vc[0] + vc[1]) + (vc[2] + vc[3]);
    v4d d2 = (e2[0] + e2[1]) + (e2[2] + e2[3]);
    v4d rp2 = dc2 - 8.0 * (double)(m + 4 + SL2I_SLAB_AXES) * DBL_EPSILON * dc2 - ((xx[0] + xx[1]) + (xx[2] + xx[3]));
    const double th = ext[2 * SL2I_SLAB_AXES];
    for (int l = 0; l < 4; l++) {
        double dn = rp2[l] > 0.0 ? sqrt(rp2[l]) - th : 0.0;
        dn = dn > 0.0 ? dn : 0.0;
        out[l] = d2[l] + dn * dn;
    }
}

/* The bounds of node nd for the queries in mask; shared: row 0 of q. With
 * np > 0 the queries come packed in pk[0..np) (the same queries as mask)
 * and their band is one whole block. */
SL2_INLINE void
group_bound(const sl2i_bvh *b, const sl2i_bvh_view *v, int32_t nd, int st, const double *q, size_t qs,
            uint32_t mask, const qpack *pk, int np, double maxthr, double *d)
{
    const int m = v->m, m4 = m & ~3;
    const double *sl = node_slab(v, nd);
    const v4d zero = {0.0, 0.0, 0.0, 0.0};
    if (sl) {
        v4d vc0 = zero, x0 = zero;
        slab_blocks(q, sl, sl + m, 0, st, &vc0, &x0);
        for (int p = 0; p < np; p++) {
            double out[4];
            pack_slab(&pk[p], sl, m, st, vc0, x0, out);
            for (int l = 0; l < pk[p].n; l++) {
                d[pk[p].k[l]] = out[l];
            }
        }
        for (uint32_t mm = np ? 0 : mask; mm; mm &= mm - 1) {
            int k = __builtin_ctz(mm);
            const double *qk = q + (size_t)k * qs;
            v4d vc = vc0, x = x0;
            slab_blocks(qk, sl, sl + m, st, m4, &vc, &x);
            d[k] = slab_from(qk, sl, m, vc, x);
        }
        return;
    }
    /* box_d2 checks its limit after every block: a shared part already
     * above every query's limit ends them all (as box_d2 would) */
    const double *box = b->box + (size_t)nd * b->bstride;
    double d0 = 0.0;
    for (int k = 0; k + 4 <= st; k += 4) {
        box_blocks(box, q, k, k + 4, &d0);
        if (d0 > maxthr) {
            for (uint32_t mm = mask; mm; mm &= mm - 1) {
                d[__builtin_ctz(mm)] = d0;
            }
            return;
        }
    }
    for (int p = 0; p < np; p++) {
        v4d r = pack_box(&pk[p], box, st, d0);
        for (int l = 0; l < pk[p].n; l++) {
            d[pk[p].k[l]] = r[l];
        }
    }
    for (uint32_t mm = np ? 0 : mask; mm; mm &= mm - 1) {
        int k = __builtin_ctz(mm);
        const double *qk = q + (size_t)k * qs;
        double dk = d0;
        box_blocks(box, qk, st, m4, &dk);
        d[k] = box_tail(box, qk, m4, m, dk);
    }
}

/* pt_slot of query k (row k of q) at slot geometry g from the shared
 * blocks a0 over [0, st) */
SL2_INLINE double
group_pt(const double *q, size_t qs, int k, const double *g, const double *gm, int st, int m, const dots3 *a0,
         double thr2, double *s, double *t)
{
    const double *qk = q + (size_t)k * qs;
    dots3 a = *a0;
    dots_blocks(qk, g, st, m & ~3, &a);
    return pt_from(qk, g, gm, m, thr2, &a, s, t);
}

/* query k's value d at face f (s, t): kept when better, as in sl2i_bvh_nearest_m */
SL2_INLINE void
group_take(const sl2i_bvh *b, int k, int32_t f, double d, double s, double t, double *best2, int32_t *bestf,
           double *bs, double *bt, double *thr)
{
    if (d < best2[k] || (d == best2[k] && (bestf[k] < 0 || f < bestf[k]))) {
        best2[k] = d;
        bestf[k] = f;
        bs[k] = s;
        bt[k] = t;
        thr[k] = prune_thr(d, b->tol);
    }
}

SL2_HOT void
sl2i_bvh_nearest_group(const sl2i_bvh *b, const sl2i_bvh_view *v, int st, int K, const double *q, size_t qs,
                       int32_t hint, const double *bound2, sl2i_hit *hit, uint64_t *visits)
{
    const int m = v->m, m4 = m & ~3;
    if (K < 1 || K > SL2I_GROUP_MAX || st < 0 || (st & 3) || m - st > 4) {
        for (int k = 0; k < K; k++) {
            sl2i_bvh_nearest_m(b, v, q + (size_t)k * qs, hint, bound2[k], &hit[k], visits);
        }
        return;
    }
    const double *gram = v->gram;
    const size_t gs = b->gstride;
    const v4d zero = {0.0, 0.0, 0.0, 0.0};
    /* the band is one whole block: its arithmetic four queries wide */
    const bool wide = m4 == m && st == m - 4;
    qpack pk[SL2I_GROUP_MAX / 4];
    double best2[SL2I_GROUP_MAX], thr[SL2I_GROUP_MAX], bs[SL2I_GROUP_MAX], bt[SL2I_GROUP_MAX];
    int32_t bestf[SL2I_GROUP_MAX];
    uint64_t nvis = 0;
    const uint32_t all = (1u << K) - 1u;
    for (int k = 0; k < K; k++) {
        best2[k] = bound2[k];
        bestf[k] = -1;
        bs[k] = bt[k] = 0.0;
    }
    if (hint >= 0 && (size_t)hint < b->nt) {
        size_t sl = (size_t)b->slot[hint];
        const double *g = b->geo + sl * gs, *gm = gram + SL2I_GRAM * sl;
        dots3 a0 = {zero, zero, zero};
        dots_blocks(q, g, 0, st, &a0);
        for (int k = 0; k < K; k++) {
            double s = 0.0, t = 0.0;
            double f = group_pt(q, qs, k, g, gm, st, m, &a0, best2[k], &s, &t);
            nvis++;
            if (f <= best2[k]) {
                best2[k] = f;
                bestf[k] = hint;
                bs[k] = s;
                bt[k] = t;
            }
        }
    }
    double maxthr = 0.0;
    for (int k = 0; k < K; k++) {
        thr[k] = prune_thr(best2[k], b->tol);
        maxthr = thr[k] > maxthr ? thr[k] : maxthr;
    }
    int32_t stack[STACK_MAX];
    uint32_t smask[STACK_MAX];
    double sd[STACK_MAX][SL2I_GROUP_MAX]; /* bounds when pushed; re-tested on pop */
    int sp = 0;
    double dc[2][SL2I_GROUP_MAX];
    group_bound(b, v, 0, st, q, qs, all, pk, wide ? make_packs(all, q, qs, st, pk) : 0, maxthr, dc[0]);
    uint32_t m0 = 0;
    for (int k = 0; k < K; k++) {
        m0 |= dc[0][k] <= thr[k] ? 1u << k : 0u;
    }
    if (m0) {
        stack[sp] = 0;
        smask[sp] = m0;
        memcpy(sd[sp++], dc[0], (size_t)K * sizeof(double));
    }
    while (sp > 0) {
        sp--;
        uint32_t mask = 0;
        for (uint32_t mm = smask[sp]; mm; mm &= mm - 1) {
            int k = __builtin_ctz(mm);
            mask |= sd[sp][k] <= thr[k] ? 1u << k : 0u;
        }
        if (!mask) {
            continue;
        }
        int32_t nd = stack[sp];
        int32_t first = b->node[2 * nd], count = b->node[2 * nd + 1];
        if (count > 0) {
            int np = wide ? make_packs(mask, q, qs, st, pk) : 0;
            for (int32_t i = first; i < first + count; i++) {
                int32_t f = b->face[i];
                if (f == hint) {
                    continue;
                }
                const double *g = b->geo + (size_t)i * gs, *gm = gram + SL2I_GRAM * (size_t)i;
                dots3 a0 = {zero, zero, zero};
                dots_blocks(q, g, 0, st, &a0);
                if (!wide) {
                    for (uint32_t mm = mask; mm; mm &= mm - 1) {
                        int k = __builtin_ctz(mm);
                        double s = 0.0, t = 0.0;
                        double d = group_pt(q, qs, k, g, gm, st, m, &a0, best2[k], &s, &t);
                        nvis++;
                        group_take(b, k, f, d, s, t, best2, bestf, bs, bt, thr);
                    }
                    continue;
                }
                /* pt_finish's first reject, four queries at once (the same
                 * arithmetic, so it rejects exactly where pt_finish would);
                 * the rest finish one by one */
                for (int p = 0; p < np; p++) {
                    v4d d0, d1, rr;
                    pack_dots(&pk[p], g, st, &a0, &d0, &d1, &rr);
                    const int *kk = pk[p].k;
                    v4d t2 = {best2[kk[0]], best2[kk[1]], best2[kk[2]], best2[kk[3]]};
                    v4d err = PT_ERR(m, rr, gm[0], gm[2]);
                    v4l rej = PT_FAR(rr, max3z(d0, d1), err, t2);
                    nvis += (uint64_t)pk[p].n;
                    for (int l = 0; l < pk[p].n; l++) {
                        if (!rej[l]) {
                            int k = kk[l];
                            double s = 0.0, t = 0.0;
                            double d = pt_finish(q + (size_t)k * qs, g, gm, m, best2[k], d0[l], d1[l], rr[l], &s, &t);
                            group_take(b, k, f, d, s, t, best2, bestf, bs, bt, thr);
                        }
                    }
                }
            }
            continue;
        }
        maxthr = 0.0;
        for (uint32_t mm = mask; mm; mm &= mm - 1) {
            int k = __builtin_ctz(mm);
            maxthr = thr[k] > maxthr ? thr[k] : maxthr;
        }
        uint32_t cm[2] = {0, 0};
        double cmin[2] = {INFINITY, INFINITY};
        int np = wide ? make_packs(mask, q, qs, st, pk) : 0;
        for (int c = 0; c < 2; c++) {
            group_bound(b, v, first + c, st, q, qs, mask, pk, np, maxthr, dc[c]);
            for (uint32_t mm = mask; mm; mm &= mm - 1) {
                int k = __builtin_ctz(mm);
                if (dc[c][k] <= thr[k]) {
                    cm[c] |= 1u << k;
                    cmin[c] = dc[c][k] < cmin[c] ? dc[c][k] : cmin[c];
                }
            }
        }
        /* the nearer child (smallest bound of a query it holds) on top */
        int near = cmin[1] < cmin[0] ? 1 : 0, far = 1 - near;
        if (cm[far]) {
            stack[sp] = first + far;
            smask[sp] = cm[far];
            memcpy(sd[sp++], dc[far], (size_t)K * sizeof(double));
        }
        if (cm[near]) {
            stack[sp] = first + near;
            smask[sp] = cm[near];
            memcpy(sd[sp++], dc[near], (size_t)K * sizeof(double));
        }
    }
    for (int k = 0; k < K; k++) {
        hit[k].d2 = best2[k];
        hit[k].face = bestf[k];
        hit[k].s = bs[k];
        hit[k].t = bt[k];
    }
    if (visits) {
        *visits += nvis;
    }
}

void
sl2i_bvh_nearest(const sl2i_bvh *b, const double *q, int32_t hint, double bound2, sl2i_hit *hit,
                 uint64_t *visits)
{
    sl2i_bvh_view v = {b->dim, b->gram, NULL, 0};
    sl2i_bvh_nearest_m(b, &v, q, hint, bound2, hit, visits);
}

SL2_HOT int32_t
sl2i_bvh_nearest_vertex(const sl2i_bvh *b, const double *q, double *d2out)
{
    const int m = b->dim;
    const size_t bs2 = b->bstride;
    double best2 = INFINITY;
    int32_t bestv = -1;
    double thr = INFINITY;
    int32_t stack[STACK_MAX];
    int sp = 0;
    stack[sp++] = 0;
    while (sp > 0) {
        int32_t nd = stack[--sp];
        if (box_d2(b->box + (size_t)nd * bs2, q, m, thr) > thr) {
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
        double dl = box_d2(b->box + (size_t)first * bs2, q, m, thr);
        double dr = box_d2(b->box + (size_t)(first + 1) * bs2, q, m, thr);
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
