/* Stage 4: point-triangle distance, BVH nearest queries, d_n, sign search
 * and maps, each checked against an independent truth coded here:
 *  - point-triangle in R^m against an accelerated projected-gradient QP and
 *    dense barycentric sampling (interior, edge, vertex, degenerate cases);
 *  - hierarchy queries against a brute-force scan over all triangles;
 *  - ab, ba, d_n against a direct implementation of eqs. 3.2-3.6 (all
 *    triangles, all 2^n sign vectors, its own point-triangle routine);
 *  - structural facts: symmetry, FBS >= exhaustive, planted sign flips,
 *    vertex-permuted copies, thread-count independence, triangle
 *    inequality. */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/sl2.h"
#include "sl2/alloc_test.h"
#include "tap.h"
#include "synth.h"
#include "../../core/src/bvh_int.h"

/* ------------------------------------------------ reference point-triangle */

/* Euclidean projection of (s, t) onto the triangle s, t >= 0, s + t <= 1. */
static void
proj_simplex(double *s, double *t)
{
    if (*s >= 0 && *t >= 0 && *s + *t <= 1) {
        return;
    }
    double best = INFINITY, bs = 0, bt = 0;
    /* three edges as segments in the (s,t) plane */
    const double P[3][2] = {{0, 0}, {1, 0}, {0, 1}};
    for (int e = 0; e < 3; e++) {
        const double *a = P[e], *b = P[(e + 1) % 3];
        double dx = b[0] - a[0], dy = b[1] - a[1];
        double u = ((*s - a[0]) * dx + (*t - a[1]) * dy) / (dx * dx + dy * dy);
        u = u < 0 ? 0 : (u > 1 ? 1 : u);
        double x = a[0] + u * dx, y = a[1] + u * dy;
        double d = (x - *s) * (x - *s) + (y - *t) * (y - *t);
        if (d < best) {
            best = d;
            bs = x;
            bt = y;
        }
    }
    *s = bs;
    *t = bt;
}

static double
tri_f(const double *q, const double *p0, const double *p1, const double *p2, int m, double s, double t)
{
    double f = 0;
    for (int k = 0; k < m; k++) {
        double y = (1 - s - t) * p0[k] + s * p1[k] + t * p2[k];
        f += (q[k] - y) * (q[k] - y);
    }
    return f;
}

/* FISTA on the 2-variable QP. */
static double
qp_reference(const double *q, const double *p0, const double *p1, const double *p2, int m)
{
    double a = 0, b = 0, c = 0;
    for (int k = 0; k < m; k++) {
        double e0 = p1[k] - p0[k], e1 = p2[k] - p0[k];
        a += e0 * e0;
        b += e0 * e1;
        c += e1 * e1;
    }
    double L = 2 * (a + c) + 1e-300;
    double s = 1.0 / 3, t = 1.0 / 3, ys = s, yt = t, tk = 1;
    for (int it = 0; it < 20000; it++) {
        double gs = 0, gt = 0;
        for (int k = 0; k < m; k++) {
            double e0 = p1[k] - p0[k], e1 = p2[k] - p0[k];
            double r = q[k] - p0[k] - ys * e0 - yt * e1;
            gs -= 2 * r * e0;
            gt -= 2 * r * e1;
        }
        double ns = ys - gs / L, nt = yt - gt / L;
        proj_simplex(&ns, &nt);
        double tn = 0.5 * (1 + sqrt(1 + 4 * tk * tk));
        ys = ns + (tk - 1) / tn * (ns - s);
        yt = nt + (tk - 1) / tn * (nt - t);
        s = ns;
        t = nt;
        tk = tn;
    }
    double f = tri_f(q, p0, p1, p2, m, s, t);
    /* the vertices too, in case the iteration stalls on a degenerate case */
    f = fmin(f, fmin(tri_f(q, p0, p1, p2, m, 0, 0), fmin(tri_f(q, p0, p1, p2, m, 1, 0), tri_f(q, p0, p1, p2, m, 0, 1))));
    return f;
}

static double
sampled_reference(const double *q, const double *p0, const double *p1, const double *p2, int m)
{
    const int R = 300;
    double best = INFINITY;
    for (int i = 0; i <= R; i++) {
        for (int j = 0; i + j <= R; j++) {
            best = fmin(best, tri_f(q, p0, p1, p2, m, (double)i / R, (double)j / R));
        }
    }
    return best;
}

static void
rand_vec(double *v, int m, double scale)
{
    for (int k = 0; k < m; k++) {
        v[k] = scale * synth_sym();
    }
}

/* A vector orthogonal to e0, e1 (Gram-Schmidt of a random vector). */
static void
normal_vec(double *nrm, const double *e0, const double *e1, int m)
{
    double u[64], w[64];
    memcpy(u, e0, (size_t)m * sizeof(double));
    double uu = 0;
    for (int k = 0; k < m; k++) {
        uu += u[k] * u[k];
    }
    double uw = 0, ww;
    for (int k = 0; k < m; k++) {
        w[k] = e1[k];
        uw += u[k] * e1[k];
    }
    for (int k = 0; k < m; k++) {
        w[k] -= uw / uu * u[k];
    }
    ww = 0;
    for (int k = 0; k < m; k++) {
        ww += w[k] * w[k];
    }
    rand_vec(nrm, m, 1.0);
    double pu = 0, pw = 0;
    for (int k = 0; k < m; k++) {
        pu += nrm[k] * u[k];
        pw += nrm[k] * w[k];
    }
    for (int k = 0; k < m; k++) {
        nrm[k] -= pu / uu * u[k] + pw / ww * w[k];
    }
}

static void
test_point_triangle(void)
{
    const int dims[] = {1, 2, 3, 5, 10, 20};
    int bad_qp = 0, bad_sample = 0, bad_bary = 0, total = 0;
    double worst = 0;
    for (size_t di = 0; di < sizeof(dims) / sizeof(dims[0]); di++) {
        int m = dims[di];
        for (int trial = 0; trial < 60; trial++) {
            double p0[64], p1[64], p2[64], q[64];
            rand_vec(p0, m, 1.0);
            rand_vec(p1, m, 1.0);
            rand_vec(p2, m, 1.0);
            int kind = trial % 6;
            if (kind == 3) { /* exactly collinear, p2 beyond p1 */
                for (int k = 0; k < m; k++) {
                    p2[k] = p0[k] + 1.7 * (p1[k] - p0[k]);
                }
            } else if (kind == 4) { /* a point */
                memcpy(p1, p0, sizeof(double) * (size_t)m);
                memcpy(p2, p0, sizeof(double) * (size_t)m);
            } else if (kind == 5) { /* nearly collinear */
                for (int k = 0; k < m; k++) {
                    p2[k] = p0[k] + 0.4 * (p1[k] - p0[k]) + 1e-9 * synth_sym();
                }
            }
            rand_vec(q, m, 1.5 * (trial % 3 + 1) / 2.0);
            double s, t;
            double f = sl2i_point_triangle(q, p0, p1, p2, m, &s, &t);
            double fq = qp_reference(q, p0, p1, p2, m);
            double fs = sampled_reference(q, p0, p1, p2, m);
            double fb = tri_f(q, p0, p1, p2, m, s, t);
            total++;
            /* exact minimum: never above a feasible point, and the QP
             * converges to it (squared distances, O(1) scale) */
            if (!(f <= fq + 1e-13 && fq - f <= 1e-9 * fmax(1.0, f))) { /* FISTA stalls ~1e-10 relative on nearly collinear cases */
                bad_qp++;
                tap_diag("m=%d kind=%d f=%.17g qp=%.17g", m, kind, f, fq);
            }
            if (!(f <= fs + 1e-13)) {
                bad_sample++;
            }
            if (!(s >= 0 && t >= 0 && s + t <= 1 + 1e-15 && fabs(fb - f) <= 1e-12)) {
                bad_bary++;
            }
            worst = fmax(worst, fq - f);
        }
    }
    tap_ok(bad_qp == 0, "point-triangle equals the projected-gradient QP on %d random cases incl. degenerate (worst gap %.3g)", total, worst);
    tap_ok(bad_sample == 0, "point-triangle never above dense sampling");
    tap_ok(bad_bary == 0, "returned (s, t) feasible and reproduce the distance");

    /* constructed cases with known answers */
    int bad = 0;
    for (int m = 3; m <= 20; m += 17) {
        for (int trial = 0; trial < 20; trial++) {
            double p0[64], p1[64], p2[64], e0[64], e1[64], nrm[64], q[64];
            rand_vec(p0, m, 1);
            rand_vec(p1, m, 1);
            rand_vec(p2, m, 1);
            for (int k = 0; k < m; k++) {
                e0[k] = p1[k] - p0[k];
                e1[k] = p2[k] - p0[k];
            }
            normal_vec(nrm, e0, e1, m);
            double nn = 0;
            for (int k = 0; k < m; k++) {
                nn += nrm[k] * nrm[k];
            }
            /* interior: q = p0 + 0.2 e0 + 0.3 e1 + h n */
            double h = 0.5 / sqrt(nn);
            for (int k = 0; k < m; k++) {
                q[k] = p0[k] + 0.2 * e0[k] + 0.3 * e1[k] + h * nrm[k];
            }
            double s, t;
            double f = sl2i_point_triangle(q, p0, p1, p2, m, &s, &t);
            if (fabs(f - 0.25) > 1e-12 || fabs(s - 0.2) > 1e-10 || fabs(t - 0.3) > 1e-10) {
                bad++;
                tap_diag("interior m=%d f=%.17g s=%g t=%g", m, f, s, t);
            }
            /* on the surface: distance 0 */
            for (int k = 0; k < m; k++) {
                q[k] = p0[k] + 0.5 * e0[k] + 0.25 * e1[k];
            }
            f = sl2i_point_triangle(q, p0, p1, p2, m, &s, &t);
            if (f > 1e-28) {
                bad++;
                tap_diag("on-surface m=%d f=%.3g", m, f);
            }
            /* at a vertex: q = p1 exactly */
            f = sl2i_point_triangle(p1, p0, p1, p2, m, &s, &t);
            if (f > 1e-28) {
                bad++;
            }
            /* vertex region: q = p2 + normal offset + outward (away from both edges) */
            for (int k = 0; k < m; k++) {
                q[k] = p2[k] + 0.3 * (e1[k] - 0.0 * e0[k]) / 1.0 + h * nrm[k];
            }
            f = sl2i_point_triangle(q, p0, p1, p2, m, &s, &t);
            double fq = qp_reference(q, p0, p1, p2, m);
            if (!(f <= fq + 1e-13 && fq - f < 1e-9)) {
                bad++;
            }
        }
    }
    tap_ok(bad == 0, "interior, on-surface, vertex and vertex-region cases exact");
}

/* ------------------------------------------------------- thin triangles
 *
 * An embedded triangle is often thin in its first m coordinates (tosca
 * cat0 at m = 4: 17% have a c - b^2 < 1e-4 a c, 0.4% below 1e-8), and the
 * searches assume every computed distance is within their tolerance
 * (1e-11 of the scale) of the true one: otherwise a prefix's value in m
 * dimensions can exceed its completion's in n, and the branch-and-bound
 * prunes the winner. The reference: the same candidates (the interior
 * stationary point, each edge's clamped projection) in extended
 * precision, each evaluated from its explicit residual. */
#if defined(__SIZEOF_FLOAT128__)
typedef __float128 xreal;
#else
typedef long double xreal;
#endif

static xreal
xtri_f(const double *q, const double *p0, const double *p1, const double *p2, int m, xreal s, xreal t)
{
    xreal f = 0;
    for (int k = 0; k < m; k++) {
        xreal r = (xreal)q[k] - p0[k] - s * ((xreal)p1[k] - p0[k]) - t * ((xreal)p2[k] - p0[k]);
        f += r * r;
    }
    return f;
}

static xreal
xclamp01(xreal x)
{
    return x < 0 ? 0 : (x > 1 ? 1 : x);
}

static double
xpoint_triangle(const double *q, const double *p0, const double *p1, const double *p2, int m)
{
    xreal a = 0, b = 0, c = 0, d0 = 0, d1 = 0, d12 = 0, e12 = 0;
    for (int k = 0; k < m; k++) {
        xreal e0 = (xreal)p1[k] - p0[k], e1 = (xreal)p2[k] - p0[k], r = (xreal)q[k] - p0[k];
        xreal e = (xreal)p2[k] - p1[k], r1 = (xreal)q[k] - p1[k];
        a += e0 * e0;
        b += e0 * e1;
        c += e1 * e1;
        d0 += r * e0;
        d1 += r * e1;
        d12 += r1 * e;
        e12 += e * e;
    }
    xreal best = xtri_f(q, p0, p1, p2, m, 0, 0);
    xreal det = a * c - b * b;
    if (det > 0) {
        xreal s = (c * d0 - b * d1) / det, t = (a * d1 - b * d0) / det;
        if (s >= 0 && t >= 0 && s + t <= 1) {
            xreal f = xtri_f(q, p0, p1, p2, m, s, t);
            best = f < best ? f : best;
        }
    }
    xreal cand[3][2] = {{a > 0 ? xclamp01(d0 / a) : 0, 0}, {0, c > 0 ? xclamp01(d1 / c) : 0}, {0, 0}};
    xreal u = e12 > 0 ? xclamp01(d12 / e12) : 0;
    cand[2][0] = 1 - u;
    cand[2][1] = u;
    for (int i = 0; i < 3; i++) {
        xreal f = xtri_f(q, p0, p1, p2, m, cand[i][0], cand[i][1]);
        best = f < best ? f : best;
    }
    return (double)best;
}

static void
test_thin_triangles(void)
{
    const double widths[] = {1e-2, 1e-3, 1e-5, 1e-7, 1e-9};
    int bad = 0, total = 0;
    double worst = 0.0;
    for (int m = 4; m <= 20; m += 16) {
        for (size_t wi = 0; wi < sizeof(widths) / sizeof(widths[0]); wi++) {
            for (int trial = 0; trial < 150; trial++) {
                /* a needle of length ~2 along u, its apex w off the long
                 * edge along v (u, v orthonormal); the apex takes each
                 * of the three slots in turn */
                double c0[64], u[64], v[64], tri[3][64], q[64];
                rand_vec(c0, m, 1.0);
                rand_vec(u, m, 1.0);
                rand_vec(v, m, 1.0);
                double uu = 0.0, uv = 0.0, vv = 0.0;
                for (int k = 0; k < m; k++) {
                    uu += u[k] * u[k];
                }
                for (int k = 0; k < m; k++) {
                    u[k] /= sqrt(uu);
                    uv += u[k] * v[k];
                }
                for (int k = 0; k < m; k++) {
                    v[k] -= uv * u[k];
                    vv += v[k] * v[k];
                }
                for (int k = 0; k < m; k++) {
                    v[k] /= sqrt(vv);
                }
                double apex = 0.2 + 0.6 * synth_unif();
                int ai = trial % 3;
                for (int k = 0; k < m; k++) {
                    tri[ai][k] = c0[k] + 2.0 * apex * u[k] + widths[wi] * v[k];
                    tri[(ai + 1) % 3][k] = c0[k];
                    tri[(ai + 2) % 3][k] = c0[k] + 2.0 * u[k];
                }
                /* a point of the triangle, then an offset: none (on the
                 * triangle), 1e-9, 1e-4, 0.01 or 0.5 of the length */
                double bs = synth_unif(), bt = synth_unif();
                if (bs + bt > 1.0) {
                    bs = 1.0 - bs;
                    bt = 1.0 - bt;
                }
                double off = trial % 5 == 0 ? 0.0 : (trial % 5 == 1 ? 1e-9 : (trial % 5 == 2 ? 1e-4 : (trial % 5 == 3 ? 0.01 : 0.5)));
                double dir[64];
                rand_vec(dir, m, off);
                for (int k = 0; k < m; k++) {
                    q[k] = tri[0][k] + bs * (tri[1][k] - tri[0][k]) + bt * (tri[2][k] - tri[0][k]) + dir[k];
                }
                double s, t;
                double f = sl2i_point_triangle(q, tri[0], tri[1], tri[2], m, &s, &t);
                double fx = xpoint_triangle(q, tri[0], tri[1], tri[2], m);
                double err = fabs(sqrt(f) - sqrt(fx));
                double fb = tri_f(q, tri[0], tri[1], tri[2], m, s, t);
                total++;
                worst = err > worst ? err : worst;
                if (!(err <= 1e-13) || !(s >= 0 && t >= 0 && s + t <= 1 + 1e-15) || fabs(fb - f) > 1e-13 * (1 + f)) {
                    if (bad++ < 5) {
                        tap_diag("m=%d w=%g apex slot %d offset %g: distance %.17g, extended precision %.17g", m,
                                 widths[wi], ai, off, sqrt(f), sqrt(fx));
                    }
                }
            }
        }
    }
    tap_ok(bad == 0, "thin triangles (width 1e-2 .. 1e-9 of the length): point-triangle within 1e-13 of an "
                     "extended-precision reference on %d queries on, near and far from them (worst %.3g)",
           total, worst);
}

/* A sliver in the first 4 coordinates that is fat in the 5th, and a
 * query surface that lies on it: d_5 is ~1e-16 at signs 0, and the
 * branch-and-bound must not prune signs 0 by its 4-dimensional value
 * (inflated to ~1e-7 by an inaccurate interior point before the thin
 * path). Exhaustive search must equal the brute force over all 32 sign
 * vectors, and a cutoff above the true value must not be reported as
 * exceeded (a certified bound). */
static void
test_sliver_search(void)
{
    int bad = 0, badcut = 0;
    const int n = 5, trials = 200;
    for (int tr = 0; tr < trials; tr++) {
        double R[3][3];
        for (int i = 0; i < 3; i++) {
            rand_vec(R[i], 3, 1.0);
            for (int j = 0; j < i; j++) {
                double d = R[i][0] * R[j][0] + R[i][1] * R[j][1] + R[i][2] * R[j][2];
                for (int k = 0; k < 3; k++) {
                    R[i][k] -= d * R[j][k];
                }
            }
            double nn = sqrt(R[i][0] * R[i][0] + R[i][1] * R[i][1] + R[i][2] * R[i][2]);
            for (int k = 0; k < 3; k++) {
                R[i][k] /= nn;
            }
        }
        const double w = tr % 2 ? 1e-5 : 1e-7;
        const double loc[3][3] = {{0, 0, 0}, {1, 0, 0}, {0.5, w, 0}};
        double B[3 * 5], A[4 * 5];
        for (int v = 0; v < 3; v++) {
            for (int k = 0; k < 3; k++) {
                B[v * 5 + k] = loc[v][0] * R[0][k] + loc[v][1] * R[1][k] + loc[v][2] * R[2][k];
            }
            B[v * 5 + 3] = 1e-8 * synth_sym();
            B[v * 5 + 4] = v == 2 ? 0.5 : 0.0;
        }
        memcpy(A, B, sizeof(B));
        double s = 0.2 + 0.25 * synth_unif(), t = 0.2 + 0.25 * synth_unif();
        for (int k = 0; k < 5; k++) {
            A[15 + k] = B[k] + s * (B[5 + k] - B[k]) + t * (B[10 + k] - B[k]);
        }
        const int32_t fb[3] = {0, 1, 2}, fa[9] = {0, 1, 3, 1, 2, 3, 2, 0, 3};
        const double wa[4] = {0.01, 0.01, 0.01, 0.97}, wb[3] = {1, 1, 1};
        sl2_embed *ea = NULL, *eb = NULL;
        sl2_error err;
        sl2_error_clear(&err);
        if (sl2_embed_from_arrays(4, 5, A, 3, fa, wa, &ea, &err) != SL2_OK ||
            sl2_embed_from_arrays(3, 5, B, 1, fb, wb, &eb, &err) != SL2_OK) {
            tap_ok(false, "sliver embeddings: %s", err.message);
            sl2_embed_destroy(ea);
            return;
        }
        double best = INFINITY;
        uint64_t bg = 0;
        for (uint64_t g = 0; g < 32; g++) {
            double ab, ba;
            sl2_distance_signed(ea, eb, n, g, 1, &ab, &ba, &err);
            if (fmax(ab, ba) < best) {
                best = fmax(ab, ba);
                bg = g;
            }
        }
        sl2_distance_opts o;
        sl2_distance_opts_init(&o);
        o.n = n;
        o.n0 = 4;
        o.method = SL2_SEARCH_EXHAUSTIVE;
        o.threads = 1;
        sl2_distance_result r;
        sl2_status st = sl2_distance(ea, eb, &o, &r, &err);
        if (st != SL2_OK || r.signs != bg || r.distance != best) {
            if (bad++ < 3) {
                tap_diag("trial %d: brute force d_5 = %.3g at signs %llx, exhaustive %.3g at %llx", tr, best,
                         (unsigned long long)bg, r.distance, (unsigned long long)r.signs);
            }
        }
        o.cutoff = 1e-9;
        st = sl2_distance(ea, eb, &o, &r, &err);
        if (st != SL2_OK || (best <= 1e-9 && r.above_cutoff)) {
            badcut++;
        }
        sl2_embed_destroy(ea);
        sl2_embed_destroy(eb);
    }
    tap_ok(bad == 0, "a sliver whose distance 0 shows only in the last coordinate: exhaustive d_5 equals the "
                     "brute force over all 32 sign vectors in %d of %d trials",
           trials - bad, trials);
    tap_ok(badcut == 0, "and a cutoff of 1e-9 above the true ~1e-16 is never reported as exceeded (%d of %d)",
           badcut, trials);
}

/* ------------------------------------------------------ BVH vs brute force */

static void
brute_nearest(const double *pts, int stride, int m, const int32_t *faces, size_t nf, const double *q,
              double *d2, int32_t *face)
{
    *d2 = INFINITY;
    *face = -1;
    for (size_t f = 0; f < nf; f++) {
        double s, t;
        double d = sl2i_point_triangle(q, pts + (size_t)faces[3 * f] * stride, pts + (size_t)faces[3 * f + 1] * stride,
                                       pts + (size_t)faces[3 * f + 2] * stride, m, &s, &t);
        if (d < *d2) {
            *d2 = d;
            *face = (int32_t)f;
        }
    }
}

/* A pfor for sl2i_bvh_build_par: item 1 on a thread of its own, item 0 here. */
typedef struct pfor_arg {
    void (*fn)(void *ctx, size_t i);
    void *ctx;
} pfor_arg;

static void *
pfor_one(void *p)
{
    pfor_arg *a = p;
    a->fn(a->ctx, 1);
    return NULL;
}

static void
test_pfor(void *pool, size_t n, void (*fn)(void *ctx, size_t i), void *ctx)
{
    (void)pool;
    pfor_arg a = {fn, ctx};
    pthread_t th;
    bool two = n == 2 && pthread_create(&th, NULL, pfor_one, &a) == 0;
    fn(ctx, 0);
    if (two) {
        pthread_join(th, NULL);
    }
    for (size_t i = two ? 2 : 1; i < n; i++) {
        fn(ctx, i);
    }
}

/* The two-thread build gives the serial build's tree, byte for byte. */
static bool
same_tree(const sl2i_bvh *x, const sl2i_bvh *y)
{
    return x->nnodes == y->nnodes && x->nt == y->nt &&
           !memcmp(x->node, y->node, x->nnodes * 2 * sizeof(int32_t)) &&
           !memcmp(x->rng, y->rng, x->nnodes * 2 * sizeof(int32_t)) &&
           !memcmp(x->box, y->box, x->nnodes * x->bstride * sizeof(double)) &&
           !memcmp(x->face, y->face, x->nt * sizeof(int32_t)) && !memcmp(x->slot, y->slot, x->nt * sizeof(int32_t)) &&
           !memcmp(x->vid, y->vid, x->nt * 3 * sizeof(int32_t)) &&
           !memcmp(x->geo, y->geo, x->nt * x->gstride * sizeof(double)) &&
           !memcmp(x->gram, y->gram, x->nt * SL2I_GRAM * sizeof(double));
}

static int
cmp_i32(const void *x, const void *y)
{
    int32_t a = *(const int32_t *)x, b = *(const int32_t *)y;
    return (a > b) - (a < b);
}

/* The vertex lists the slab fits read (collected once per tree: leaves
 * sorted, larger nodes merged from their children) are each small node's
 * distinct vertex ids in ascending order, sorted here directly. */
static void
check_slab_vertices(const char *what, const sl2i_bvh *b)
{
    size_t bad = 0, nodes = 0, ids = 0;
    for (size_t nd = 0; nd < b->nnodes; nd++) {
        int32_t lo = b->rng[2 * nd], hi = b->rng[2 * nd + 1];
        size_t got = (size_t)b->svl[2 * nd + 1];
        if (hi - lo > SL2I_SLAB_MAX) {
            bad += got != 0;
            continue;
        }
        int32_t v[3 * SL2I_SLAB_MAX];
        size_t n = 0;
        for (int32_t i = lo; i < hi; i++) {
            for (int j = 0; j < 3; j++) {
                v[n++] = b->vid[3 * (size_t)i + (size_t)j];
            }
        }
        qsort(v, n, sizeof(int32_t), cmp_i32);
        size_t u = 0;
        for (size_t i = 0; i < n; i++) {
            if (u == 0 || v[i] != v[u - 1]) {
                v[u++] = v[i];
            }
        }
        nodes++;
        ids += u;
        bad += got != u || (size_t)b->svl[2 * nd] + got > b->nsv ||
               memcmp(b->sv + b->svl[2 * nd], v, u * sizeof(int32_t)) != 0;
    }
    tap_ok(bad == 0 && nodes > 0 && ids == b->nsv,
           "%s: the slab vertex lists of %zu small nodes (%zu ids) are their distinct vertices, ascending (%zu bad)",
           what, nodes, ids, bad);
}

static void
check_bvh(const char *what, const double *pts, size_t nv, int stride, int m, const int32_t *faces, size_t nf,
          const double *queries, size_t nq, int qstride)
{
    double scale = 0;
    for (size_t i = 0; i < nv * (size_t)stride; i++) {
        scale = fmax(scale, fabs(pts[i]));
    }
    sl2i_bvh *b = NULL;
    sl2_error err = {0};
    if (!tap_ok(sl2i_bvh_build(pts, nv, stride, m, faces, nf, scale, &b, &err) == SL2_OK, "%s: build", what)) {
        return;
    }
    sl2i_bvh *bp = NULL;
    tap_ok(sl2i_bvh_build_par(pts, nv, stride, m, faces, nf, scale, test_pfor, NULL, &bp, &err) == SL2_OK &&
               same_tree(b, bp),
           "%s: the two-thread build is the serial build's tree (%zu nodes)", what, b->nnodes);
    sl2i_bvh_destroy(bp);
    check_slab_vertices(what, b);
    int bad_d = 0, bad_f = 0, bad_hint = 0, bad_bound = 0, bad_v = 0;
    uint64_t visits = 0;
    for (size_t i = 0; i < nq; i++) {
        const double *q = queries + i * (size_t)qstride;
        double bd;
        int32_t bf;
        brute_nearest(pts, stride, m, faces, nf, q, &bd, &bf);
        sl2i_hit h;
        sl2i_bvh_nearest(b, q, -1, INFINITY, &h, &visits);
        if (h.d2 != bd) {
            bad_d++;
        }
        if (h.face != bf) {
            bad_f++;
        }
        sl2i_hit h2;
        sl2i_bvh_nearest(b, q, (int32_t)(i % nf), INFINITY, &h2, NULL);
        if (h2.d2 != bd || h2.face != bf) {
            bad_hint++;
        }
        /* bound just below / at the minimum */
        sl2i_hit h3, h4;
        sl2i_bvh_nearest(b, q, -1, bd * 0.999 - 1e-300, &h3, NULL);
        sl2i_bvh_nearest(b, q, -1, bd, &h4, NULL);
        if ((bd > 0 && h3.face != -1) || h4.face != bf) {
            bad_bound++;
        }
        double vd2 = INFINITY;
        int32_t bv = -1;
        for (size_t v = 0; v < nv; v++) {
            bool used = false;
            for (size_t f = 0; f < 3 * nf && !used; f++) {
                used = faces[f] == (int32_t)v;
            }
            if (!used) {
                continue; /* only vertices of faces count */
            }
            double d = 0;
            for (int k = 0; k < m; k++) {
                d += (q[k] - pts[v * (size_t)stride + (size_t)k]) * (q[k] - pts[v * (size_t)stride + (size_t)k]);
            }
            if (d < vd2) {
                vd2 = d;
                bv = (int32_t)v;
            }
        }
        double gd2;
        if (sl2i_bvh_nearest_vertex(b, q, &gd2) != bv || gd2 != vd2) {
            bad_v++;
        }
    }
    tap_ok(bad_d == 0 && bad_f == 0, "%s: nearest equals brute force (distance bit-equal, same face) on %zu queries "
           "(%d/%d bad; %.1f triangle tests per query vs %zu)", what, nq, bad_d, bad_f, (double)visits / (double)nq, nf);
    tap_ok(bad_hint == 0, "%s: result independent of the hint", what);
    tap_ok(bad_bound == 0, "%s: distance bound honoured", what);
    tap_ok(bad_v == 0, "%s: nearest vertex equals brute force", what);
    sl2i_bvh_destroy(b);
}

/* Queries through a view (Gram entries and slabs in the first m of the
 * tree's nb coordinates, the way the sign search uses them): the exact
 * query equals brute force in m dimensions, bit for bit, whatever the hint
 * and bound; the screening bound never exceeds the true distance. */
static void
check_view(const char *what, const double *pts, size_t nv, int stride, int nb, int m, const int32_t *faces,
           size_t nf, const double *queries, size_t nq, int qstride)
{
    double scale = 0;
    for (size_t i = 0; i < nv * (size_t)stride; i++) {
        scale = fmax(scale, fabs(pts[i]));
    }
    sl2i_bvh *b = NULL;
    sl2i_bvh_view v;
    sl2_error err = {0};
    if (!tap_ok(sl2i_bvh_build(pts, nv, stride, nb, faces, nf, scale, &b, &err) == SL2_OK, "%s: build", what)) {
        return;
    }
    if (!tap_ok(sl2i_bvh_view_init(b, m, &v, &err) == SL2_OK, "%s: view", what)) {
        sl2i_bvh_destroy(b);
        return;
    }
    size_t slabs = 0;
    for (size_t nd = 0; nd < b->nnodes; nd++) {
        slabs += v.slab[nd * SL2I_SLAB(m) + SL2I_SLAB(m) - 1] >= 0.0;
    }
    int bad = 0, bad_hint = 0, bad_bound = 0, bad_lower = 0;
    double lsum = 0.0, dsum = 0.0; /* the 16-expansion bound and the truth, summed */
    uint64_t visits = 0;
    for (size_t i = 0; i < nq; i++) {
        const double *q = queries + i * (size_t)qstride;
        double bd;
        int32_t bf;
        brute_nearest(pts, stride, m, faces, nf, q, &bd, &bf);
        sl2i_hit h, h2, h3;
        sl2i_bvh_nearest_m(b, &v, q, -1, INFINITY, &h, &visits);
        bad += h.d2 != bd || h.face != bf;
        sl2i_bvh_nearest_m(b, &v, q, (int32_t)(i * 13 % nf), INFINITY, &h2, NULL);
        bad_hint += h2.d2 != bd || h2.face != bf;
        sl2i_bvh_nearest_m(b, &v, q, -1, bd * 0.999 - 1e-300, &h3, NULL);
        bad_bound += bd > 0 && h3.face != -1;
        const int expand[] = {1, 4, 16, 1000};
        for (int e = 0; e < 4; e++) {
            double l2 = sl2i_bvh_lower_m(b, &v, q, e % 2 ? bf : -1, expand[e], NULL);
            double l = sqrt(l2) - b->tol;
            bad_lower += l > sqrt(bd);
            if (expand[e] == 16) {
                lsum += fmax(l, 0.0);
                dsum += sqrt(bd);
            }
        }
    }
    /* every node's bound (slab or box) against the brute-force minimum
     * over its own triangles, with the queries' rounding tolerance */
    int32_t *lo = malloc(b->nnodes * sizeof(int32_t)), *hi = malloc(b->nnodes * sizeof(int32_t));
    int bad_node = 0;
    double tight = 0.0, tsum = 0.0;
    for (size_t nd = b->nnodes; nd-- > 0;) {
        int32_t first = b->node[2 * nd], count = b->node[2 * nd + 1];
        lo[nd] = count > 0 ? first : lo[first];
        hi[nd] = count > 0 ? first + count : hi[first + 1];
    }
    for (size_t i = 0; i < nq; i += 3) {
        const double *q = queries + i * (size_t)qstride;
        for (size_t nd = 0; nd < b->nnodes; nd++) {
            if (hi[nd] - lo[nd] > SL2I_SLAB_MAX) {
                continue; /* the slab nodes and a few boxes above them */
            }
            double best = INFINITY;
            for (int32_t sl = lo[nd]; sl < hi[nd]; sl++) {
                const int32_t *f = faces + 3 * (size_t)b->face[sl];
                double s, t;
                best = fmin(best, sl2i_point_triangle(q, pts + (size_t)f[0] * (size_t)stride,
                                                      pts + (size_t)f[1] * (size_t)stride,
                                                      pts + (size_t)f[2] * (size_t)stride, m, &s, &t));
            }
            double l2 = sl2i_bvh_node_bound(b, &v, (int32_t)nd, q);
            bad_node += sqrt(l2) > sqrt(best) + b->tol;
            tight += sqrt(l2);
            tsum += sqrt(best);
        }
    }
    free(lo);
    free(hi);
    tap_ok(bad_node == 0, "%s: every small node's bound is below the distance to its triangles "
           "(%d bad; bounds are %.0f%% of the distances)", what, bad_node, tsum > 0 ? 100.0 * tight / tsum : 100.0);
    tap_ok(bad == 0, "%s: view query equals brute force in %d of %d dimensions on %zu queries (%d bad; "
           "%zu slabs of %zu nodes; %.1f triangle tests per query vs %zu)", what, m, nb, nq, bad, slabs, b->nnodes,
           (double)visits / (double)nq, nf);
    tap_ok(bad_hint == 0, "%s: view query independent of the hint", what);
    tap_ok(bad_bound == 0, "%s: view query honours the bound", what);
    /* group queries: the sign vectors of the last band of at most 4
     * coordinates, each with its own bound (none, its distance, just
     * below it), against the single query bit for bit */
    {
        const int st = ((m - 1) / 4) * 4, K = 1 << (m - st);
        double *rows = malloc((size_t)K * (size_t)m * sizeof(double));
        int bad_group = 0, groups = 0;
        uint64_t gvis = 0, svis = 0;
        for (size_t i = 0; i < nq; i++) {
            const double *q = queries + i * (size_t)qstride;
            double bound[16];
            sl2i_hit one[16], grp[16];
            int32_t hint = i % 2 ? (int32_t)(i * 7 % nf) : -1;
            for (int k = 0; k < K; k++) {
                double *r = rows + (size_t)k * (size_t)m;
                for (int c = 0; c < m; c++) {
                    r[c] = c >= st && ((k >> (c - st)) & 1) ? -q[c] : q[c];
                }
                sl2i_hit h;
                sl2i_bvh_nearest_m(b, &v, r, -1, INFINITY, &h, NULL);
                bound[k] = (k + (int)i) % 3 == 0 ? INFINITY : ((k + (int)i) % 3 == 1 ? h.d2 : h.d2 * 0.999 - 1e-300);
                sl2i_bvh_nearest_m(b, &v, r, hint, bound[k], &one[k], &svis);
            }
            sl2i_bvh_nearest_group(b, &v, st, K, rows, (size_t)m, hint, bound, grp, &gvis);
            for (int k = 0; k < K; k++) {
                bad_group += memcmp(&one[k].d2, &grp[k].d2, sizeof(double)) != 0 || one[k].face != grp[k].face ||
                             memcmp(&one[k].s, &grp[k].s, sizeof(double)) != 0 ||
                             memcmp(&one[k].t, &grp[k].t, sizeof(double)) != 0;
            }
            groups++;
        }
        tap_ok(bad_group == 0, "%s: %d groups of %d sign vectors (band %d..%d) equal the single queries bit for bit "
               "(%d bad; %.1f vs %.1f triangle tests per query)", what, groups, K, st, m - 1, bad_group,
               (double)gvis / ((double)groups * K), (double)svis / ((double)groups * K));
        free(rows);
    }
    tap_ok(bad_lower == 0, "%s: screening bound below the true distance for 1..1000 expansions "
           "(16 expansions: %.0f%% of the summed distances)", what, dsum > 0 ? 100.0 * lsum / dsum : 100.0);
    sl2i_bvh_view_free(&v);
    sl2i_bvh_destroy(b);
}

static void
test_bvh(void)
{
    /* random point clouds joined by random triangles (overlapping boxes) */
    const int dims[] = {1, 2, 3, 7, 20};
    for (size_t di = 0; di < 5; di++) {
        int m = dims[di];
        size_t nv = 300, nf = 500, nq = 200;
        double *pts = malloc(nv * (size_t)m * sizeof(double));
        int32_t *faces = malloc(3 * nf * sizeof(int32_t));
        double *qs = malloc(nq * (size_t)m * sizeof(double));
        rand_vec(pts, (int)(nv * (size_t)m), 1.0);
        for (size_t f = 0; f < nf; f++) {
            for (int j = 0; j < 3; j++) {
                faces[3 * f + (size_t)j] = (int32_t)(synth_unif() * (double)nv);
            }
        }
        rand_vec(qs, (int)(nq * (size_t)m), 1.3);
        char what[64];
        snprintf(what, sizeof(what), "random soup m=%d", m);
        check_bvh(what, pts, nv, m, m, faces, nf, qs, nq, m);
        check_view(what, pts, nv, m, m, m, faces, nf, qs, nq, m);
        free(pts);
        free(faces);
        free(qs);
    }
    /* embedded surfaces, queried with another surface's flipped vertices
     * (the real use) and with their own vertices (distance 0, ties) */
    synth_shape A, B;
    synth_seed(11);
    tap_ok(synth_shape_make(&A, synth_torus(30, 20, 0.15), 21, 20, NULL, NULL) == 0, "shape A");
    tap_ok(synth_shape_make(&B, synth_torus(25, 18, 0.2), 21, 20, NULL, NULL) == 0, "shape B");
    const int mdims[] = {2, 4, 11, 20};
    for (size_t di = 0; di < 4; di++) {
        int m = mdims[di];
        size_t nq = 150;
        double *qs = malloc(nq * 20 * sizeof(double));
        for (size_t i = 0; i < nq; i++) {
            const double *w = sl2_embed_points(B.emb) + (i * 7 % B.nv) * 20;
            for (int k = 0; k < 20; k++) {
                qs[i * 20 + (size_t)k] = ((i >> (k % 5)) & 1) ? -w[k] : w[k];
            }
        }
        char what[64];
        snprintf(what, sizeof(what), "embedded torus m=%d, other surface", m);
        check_bvh(what, sl2_embed_points(A.emb), A.nv, 20, m, sl2_embed_faces(A.emb), sl2_embed_face_count(A.emb), qs,
                  nq, 20);
        check_view(what, sl2_embed_points(A.emb), A.nv, 20, 20, m, sl2_embed_faces(A.emb),
                   sl2_embed_face_count(A.emb), qs, nq, 20);
        snprintf(what, sizeof(what), "embedded torus m=%d, own vertices", m);
        check_bvh(what, sl2_embed_points(A.emb), A.nv, 20, m, sl2_embed_faces(A.emb), sl2_embed_face_count(A.emb),
                  sl2_embed_points(A.emb), 120, 20);
        check_view(what, sl2_embed_points(A.emb), A.nv, 20, 20, m, sl2_embed_faces(A.emb),
                   sl2_embed_face_count(A.emb), sl2_embed_points(A.emb), 120, 20);
        free(qs);
    }
    synth_shape_free(&A);
    synth_shape_free(&B);
}

/* ------------------------------------------- reference d_n (eqs. 3.2-3.6) */

/* Independent point-triangle: minimum over the interior stationary point
 * (Cramer), the three clamped edge projections and the three vertices. */
static double
ref_pt_tri(const double *q, const double *A, const double *B, const double *C, int m)
{
    double best = INFINITY;
    const double *V[3] = {A, B, C};
    for (int i = 0; i < 3; i++) {
        double d = 0;
        for (int k = 0; k < m; k++) {
            d += (q[k] - V[i][k]) * (q[k] - V[i][k]);
        }
        best = fmin(best, d);
    }
    for (int i = 0; i < 3; i++) {
        const double *P = V[i], *Q = V[(i + 1) % 3];
        double num = 0, den = 0;
        for (int k = 0; k < m; k++) {
            num += (q[k] - P[k]) * (Q[k] - P[k]);
            den += (Q[k] - P[k]) * (Q[k] - P[k]);
        }
        if (den > 0) {
            double u = num / den;
            if (u > 0 && u < 1) {
                double d = 0;
                for (int k = 0; k < m; k++) {
                    double y = P[k] + u * (Q[k] - P[k]);
                    d += (q[k] - y) * (q[k] - y);
                }
                best = fmin(best, d);
            }
        }
    }
    double a = 0, b = 0, c = 0, d0 = 0, d1 = 0;
    for (int k = 0; k < m; k++) {
        double e0 = B[k] - A[k], e1 = C[k] - A[k], r = q[k] - A[k];
        a += e0 * e0;
        b += e0 * e1;
        c += e1 * e1;
        d0 += e0 * r;
        d1 += e1 * r;
    }
    double det = a * c - b * b;
    if (det > 1e-14 * a * c) {
        double s = (c * d0 - b * d1) / det, t = (a * d1 - b * d0) / det;
        if (s > 0 && t > 0 && s + t < 1) {
            double d = 0;
            for (int k = 0; k < m; k++) {
                double y = A[k] + s * (B[k] - A[k]) + t * (C[k] - A[k]);
                d += (q[k] - y) * (q[k] - y);
            }
            best = fmin(best, d);
        }
    }
    return sqrt(best);
}

/* sum_i A_i min_T |S w_i - T| : queries from `from`, flipped, against `to`. */
static double
ref_directed(const sl2_embed *from, const sl2_embed *to, int n, uint64_t signs)
{
    const double *w = sl2_embed_points(from), *x = sl2_embed_points(to);
    int df = sl2_embed_dim(from), dt = sl2_embed_dim(to);
    const int32_t *f = sl2_embed_faces(to);
    double sum = 0;
    for (size_t i = 0; i < sl2_embed_vertex_count(from); i++) {
        double q[64];
        for (int k = 0; k < n; k++) {
            q[k] = ((signs >> k) & 1) ? -w[i * (size_t)df + (size_t)k] : w[i * (size_t)df + (size_t)k];
        }
        double best = INFINITY;
        for (size_t t = 0; t < sl2_embed_face_count(to); t++) {
            best = fmin(best, ref_pt_tri(q, x + (size_t)f[3 * t] * dt, x + (size_t)f[3 * t + 1] * dt,
                                         x + (size_t)f[3 * t + 2] * dt, n));
        }
        sum += sl2_embed_weights(from)[i] * best;
    }
    return sum;
}

static double
ref_distance(const sl2_embed *a, const sl2_embed *b, int n, uint64_t *signs, double *vals)
{
    double best = INFINITY;
    for (uint64_t g = 0; g < ((uint64_t)1 << n); g++) {
        double v = fmax(ref_directed(a, b, n, g), ref_directed(b, a, n, g));
        if (vals) {
            vals[g] = v;
        }
        if (v < best) {
            best = v;
            *signs = g;
        }
    }
    return best;
}

static sl2_distance_result
dist_ix(const sl2_embed *a, const sl2_embed *b, int n, int n0, sl2_search method, int threads, double cutoff,
        const sl2_index *ia, const sl2_index *ib)
{
    sl2_distance_opts o;
    sl2_distance_opts_init(&o);
    o.n = n;
    o.n0 = n0;
    o.method = method;
    o.threads = threads;
    o.cutoff = cutoff;
    o.index_a = ia;
    o.index_b = ib;
    sl2_distance_result r;
    sl2_error err = {0};
    if (sl2_distance(a, b, &o, &r, &err) != SL2_OK) {
        tap_diag("sl2_distance (cutoff %.17g) failed: %s", cutoff, err.message);
        memset(&r, 0, sizeof(r));
        r.distance = NAN;
    }
    return r;
}

static sl2_distance_result
dist_cut(const sl2_embed *a, const sl2_embed *b, int n, int n0, sl2_search method, int threads,
         double cutoff)
{
    return dist_ix(a, b, n, n0, method, threads, cutoff, NULL, NULL);
}

static sl2_distance_result
dist(const sl2_embed *a, const sl2_embed *b, int n, int n0, sl2_search method, int threads)
{
    return dist_cut(a, b, n, n0, method, threads, INFINITY);
}

static void
test_reference(void)
{
    synth_shape A, B;
    synth_seed(21);
    synth_shape_make(&A, synth_torus(10, 7, 0.15), 9, 8, NULL, NULL);
    synth_shape_make(&B, synth_torus(9, 8, 0.25), 9, 8, NULL, NULL);
    const int n = 5;
    uint64_t rs = 0;
    double vals[32];
    double rd = ref_distance(A.emb, B.emb, n, &rs, vals);
    sl2_distance_result ex = dist(A.emb, B.emb, n, 2, SL2_SEARCH_EXHAUSTIVE, 2);
    tap_near(ex.distance, rd, 1e-12 * rd, "exhaustive d_5 equals the reference (%.12g)", rd);
    tap_ok(ex.signs == rs, "exhaustive signs equal the reference (%llx vs %llx)", (unsigned long long)ex.signs,
           (unsigned long long)rs);
    tap_near(fmax(ex.ab, ex.ba), ex.distance, 0, "distance = max(ab, ba)");
    tap_near(ex.ab, ref_directed(A.emb, B.emb, n, ex.signs), 1e-12, "ab equals eq. 3.4 reference");
    tap_near(ex.ba, ref_directed(B.emb, A.emb, n, ex.signs), 1e-12, "ba equals eq. 3.6 reference");
    tap_ok(ex.pruned < ex.sign_vectors && ex.sign_vectors > 0, "counts: %llu considered, %llu pruned",
           (unsigned long long)ex.sign_vectors, (unsigned long long)ex.pruned);
    int bad = 0;
    for (uint64_t g = 0; g < 32; g++) {
        double ab, ba;
        sl2_error err = {0};
        sl2_distance_signed(A.emb, B.emb, n, g, 1, &ab, &ba, &err);
        if (fabs(fmax(ab, ba) - vals[g]) > 1e-12) {
            bad++;
        }
    }
    tap_ok(bad == 0, "sl2_distance_signed equals the reference for all 32 sign vectors");
    /* n <= 4: one level, where FBS is the exhaustive search (the
     * branch-and-bound is skipped): the reference minimum, and with a
     * cutoff below it a certified bound in (cutoff, d_n] */
    for (int m = 1; m <= 4; m++) {
        uint64_t ms = 0;
        double md = ref_distance(A.emb, B.emb, m, &ms, NULL);
        sl2_distance_result e = dist(A.emb, B.emb, m, m, SL2_SEARCH_EXHAUSTIVE, 2);
        tap_ok(e.signs == ms && fabs(e.distance - md) <= 1e-12 * md && e.sign_vectors == ((uint64_t)1 << m),
               "exhaustive d_%d (one level) equals the reference (%.12g, signs %llx, %llu sign vectors)", m, md,
               (unsigned long long)ms, (unsigned long long)e.sign_vectors);
        sl2_distance_result lo = dist_cut(A.emb, B.emb, m, m, SL2_SEARCH_EXHAUSTIVE, 2, 0.9 * md);
        sl2_distance_result hi = dist_cut(A.emb, B.emb, m, m, SL2_SEARCH_EXHAUSTIVE, 2, 1.1 * md);
        tap_ok(lo.above_cutoff && lo.distance > 0.9 * md && lo.distance <= md * (1 + 1e-12) && !hi.above_cutoff &&
               hi.distance == e.distance && hi.signs == e.signs,
               "exhaustive d_%d (one level) with cutoffs 0.9 and 1.1 x d: bound %.12g, value %.12g", m, lo.distance,
               hi.distance);
    }
    for (int n0 = 1; n0 <= 5; n0++) {
        sl2_distance_result fb = dist(A.emb, B.emb, n, n0, SL2_SEARCH_FBS, 1);
        tap_ok(fb.distance >= ex.distance, "FBS n0=%d (%.10g) never below exhaustive (%.10g)", n0, fb.distance,
               ex.distance);
        tap_near(fb.distance, vals[fb.signs], 1e-12, "FBS n0=%d value is the reference value of its signs", n0);
    }
    /* symmetry: the same sign vector, directions swapped, bit-equal */
    sl2_distance_result ba = dist(B.emb, A.emb, n, 2, SL2_SEARCH_EXHAUSTIVE, 1);
    tap_ok(ba.distance == ex.distance && ba.signs == ex.signs && ba.ab == ex.ba && ba.ba == ex.ab,
           "d(A,B) = d(B,A) exactly, same signs, directions swapped");
    sl2_distance_result fab = dist(A.emb, B.emb, 7, 3, SL2_SEARCH_FBS, 1);
    sl2_distance_result fba = dist(B.emb, A.emb, 7, 3, SL2_SEARCH_FBS, 1);
    tap_ok(fab.distance == fba.distance && fab.signs == fba.signs, "FBS symmetric too");
    synth_shape_free(&A);
    synth_shape_free(&B);
}

/* FBS by its definition: band by band, every child of the previous band's
 * winner evaluated by the reference (eqs. 3.4-3.6 in the band's m
 * dimensions), the smallest value winning, ties to the lowest gamma. */
static uint64_t
ref_fbs(const sl2_embed *a, const sl2_embed *b, int n, int n0, double *val)
{
    uint64_t pg = 0;
    double best = INFINITY;
    for (int st = 0; st < n; st += n0) {
        int m = st + n0 < n ? st + n0 : n;
        uint64_t bg = 0;
        best = INFINITY;
        for (uint64_t c = 0; c < ((uint64_t)1 << (m - st)); c++) {
            uint64_t g = pg | (c << st);
            double v = fmax(ref_directed(a, b, m, g), ref_directed(b, a, m, g));
            if (v < best) {
                best = v;
                bg = g;
            }
        }
        pg = bg;
    }
    *val = best;
    return pg;
}

/* The band-wise search (with its screening, deferred groups and bounds)
 * picks exactly the reference FBS winner at every band: near and far
 * pairs, whole bands and a last short one (n = 10), 1 and 2 threads. The
 * candidates that screening cannot end are evaluated together
 * (sl2i_bvh_nearest_group); at least one pair must exercise that. */
static void
test_fbs_reference(void)
{
    synth_shape A, B, C;
    synth_seed(77);
    synth_shape_make(&A, synth_torus(18, 12, 0.15), 13, 12, NULL, NULL);
    synth_shape_make(&B, synth_torus(17, 13, 0.2), 13, 12, NULL, NULL);
    synth_shape_make(&C, synth_torus(24, 6, 0.5), 13, 12, NULL, NULL);
    const synth_shape *pairs[][2] = {{&A, &B}, {&A, &C}, {&C, &B}};
    uint64_t deferred = 0, won = 0;
    for (int p = 0; p < 3; p++) {
        const sl2_embed *x = pairs[p][0]->emb, *y = pairs[p][1]->emb;
        const int ns[] = {12, 10};
        for (int t = 0; t < 2; t++) {
            int n = ns[t];
            double rv;
            uint64_t rs = ref_fbs(x, y, n, 4, &rv);
            for (int th = 1; th <= 2; th++) {
                sl2_distance_result r = dist(x, y, n, 4, SL2_SEARCH_FBS, th);
                deferred += r.deferred;
                won += r.deferred_won;
                tap_ok(r.signs == rs && fabs(r.distance - rv) <= 1e-12 * rv,
                       "pair %d, FBS d_%d n0=4, %d thread(s): the reference FBS winner (%llx, %.12g; got %llx, "
                       "%.12g; %llu of %llu candidates deferred, %llu bands won by one)",
                       p, n, th, (unsigned long long)rs, rv, (unsigned long long)r.signs, r.distance,
                       (unsigned long long)r.deferred, (unsigned long long)r.sign_vectors,
                       (unsigned long long)r.deferred_won);
            }
        }
    }
    tap_ok(deferred > 0 && won > 0, "the group evaluation ran (%llu candidates deferred in all, %llu bands won by one)",
           (unsigned long long)deferred, (unsigned long long)won);
    synth_shape_free(&A);
    synth_shape_free(&B);
    synth_shape_free(&C);
}

/* --------------------------------------------- planted flips, permutations */

static void
test_planted(void)
{
    synth_shape A, B;
    synth_seed(31);
    synth_shape_make(&A, synth_torus(24, 16, 0.2), 21, 20, NULL, NULL);
    double *phi = malloc(21 * A.nv * sizeof(double));
    memcpy(phi, A.phi, 21 * A.nv * sizeof(double));
    uint64_t planted = 0x5a3c9ull & ((1u << 20) - 1);
    for (int k = 0; k < 20; k++) {
        if ((planted >> k) & 1) {
            for (size_t v = 0; v < A.nv; v++) {
                phi[(size_t)(k + 1) * A.nv + v] *= -1;
            }
        }
    }
    synth_mesh raw = {A.raw.nv, A.raw.nf, malloc(3 * A.nv * sizeof(double)), malloc(3 * A.raw.nf * sizeof(int64_t))};
    memcpy(raw.xyz, A.raw.xyz, 3 * A.nv * sizeof(double));
    memcpy(raw.tri, A.raw.tri, 3 * A.raw.nf * sizeof(int64_t));
    synth_shape_make(&B, raw, 21, 20, A.lambda, phi);
    sl2_distance_result r = dist(A.emb, B.emb, 20, 4, SL2_SEARCH_FBS, 2);
    tap_ok(r.distance < 1e-12, "planted flips: FBS d_20 = %.3g", r.distance);
    tap_ok(r.signs == planted, "planted flips recovered by FBS (%llx)", (unsigned long long)r.signs);
    sl2_distance_result r3 = dist(A.emb, B.emb, 11, 3, SL2_SEARCH_FBS, 1);
    tap_ok(r3.distance < 1e-12 && r3.signs == (planted & 0x7ff), "FBS n0=3, n=11 (partial last band) recovers them");
    sl2_distance_result e = dist(A.emb, B.emb, 10, 4, SL2_SEARCH_EXHAUSTIVE, 2);
    tap_ok(e.distance < 1e-12 && e.signs == (planted & 0x3ff), "exhaustive d_10 recovers them (%.3g, %llx)",
           e.distance, (unsigned long long)e.signs);
    free(phi);
    synth_shape_free(&A);
    synth_shape_free(&B);
}

static void
test_permuted(void)
{
    synth_shape A, B;
    synth_seed(41);
    synth_shape_make(&A, synth_torus(22, 15, 0.2), 16, 15, NULL, NULL);
    size_t nv = A.nv, nf = A.raw.nf;
    size_t *perm = malloc(nv * sizeof(size_t)), *pinv = malloc(nv * sizeof(size_t)); /* B vertex j = A vertex perm[j] */
    for (size_t i = 0; i < nv; i++) {
        perm[i] = i;
    }
    for (size_t i = nv - 1; i > 0; i--) {
        size_t j = (size_t)(synth_unif() * (double)(i + 1));
        size_t t = perm[i];
        perm[i] = perm[j];
        perm[j] = t;
    }
    for (size_t j = 0; j < nv; j++) {
        pinv[perm[j]] = j;
    }
    synth_mesh raw = {nv, nf, malloc(3 * nv * sizeof(double)), malloc(3 * nf * sizeof(int64_t))};
    for (size_t j = 0; j < nv; j++) {
        memcpy(raw.xyz + 3 * j, A.raw.xyz + 3 * perm[j], 3 * sizeof(double));
    }
    for (size_t f = 0; f < nf; f++) { /* faces in reverse order, rotated corners */
        const int64_t *t = A.raw.tri + 3 * (nf - 1 - f);
        raw.tri[3 * f] = (int64_t)pinv[t[1]];
        raw.tri[3 * f + 1] = (int64_t)pinv[t[2]];
        raw.tri[3 * f + 2] = (int64_t)pinv[t[0]];
    }
    double *phi = malloc(16 * nv * sizeof(double));
    for (size_t k = 0; k < 16; k++) {
        for (size_t j = 0; j < nv; j++) {
            phi[k * nv + j] = A.phi[k * nv + perm[j]] * (k == 3 || k == 7 ? -1 : 1);
        }
    }
    synth_shape_make(&B, raw, 16, 15, A.lambda, phi);
    uint64_t planted = (1u << 2) | (1u << 6);
    sl2_distance_result r = dist(A.emb, B.emb, 15, 4, SL2_SEARCH_FBS, 2);
    tap_ok(r.distance < 1e-8 && r.signs == planted, "re-ordered copy: FBS d_15 = %.3g, signs %llx", r.distance,
           (unsigned long long)r.signs);
    sl2_distance_result e = dist(A.emb, B.emb, 8, 4, SL2_SEARCH_EXHAUSTIVE, 2);
    tap_ok(e.distance < 1e-8 && e.signs == (planted & 0xff), "re-ordered copy: exhaustive d_8 = %.3g", e.distance);
    int32_t *tri = malloc(nv * sizeof(int32_t)), *nvtx = malloc(nv * sizeof(int32_t));
    double *bary = malloc(3 * nv * sizeof(double)), *dd = malloc(nv * sizeof(double));
    sl2_error err = {0};
    tap_ok(sl2_map(A.emb, B.emb, 15, r.signs, 2, tri, bary, nvtx, dd, &err) == SL2_OK, "map runs");
    int badv = 0, badb = 0;
    double maxd = 0;
    const int32_t *bf = sl2_embed_faces(B.emb);
    for (size_t i = 0; i < nv; i++) {
        if ((size_t)nvtx[i] != pinv[i]) {
            badv++;
        }
        /* the barycentric weight of the corresponding vertex is 1 */
        double wv = 0;
        for (int k = 0; k < 3; k++) {
            if ((size_t)bf[3 * (size_t)tri[i] + (size_t)k] == pinv[i]) {
                wv = bary[3 * i + (size_t)k];
            }
        }
        if (fabs(wv - 1) > 1e-9) {
            badb++;
        }
        maxd = fmax(maxd, dd[i]);
    }
    tap_ok(badv == 0, "map recovers the permutation (%d of %zu wrong)", badv, nv);
    tap_ok(badb == 0, "map lands on the corresponding vertex (barycentric weight 1)");
    tap_ok(maxd < 1e-8, "map distances ~0 (max %.3g)", maxd);
    free(tri);
    free(nvtx);
    free(bary);
    free(dd);
    free(phi);
    free(perm);
    free(pinv);
    synth_shape_free(&A);
    synth_shape_free(&B);
}

/* ------------------------------------------------------- threads, metric */

static void
test_threads(void)
{
    synth_shape A, B;
    synth_seed(51);
    synth_shape_make(&A, synth_torus(26, 17, 0.15), 13, 12, NULL, NULL);
    synth_shape_make(&B, synth_torus(23, 19, 0.25), 13, 12, NULL, NULL);
    sl2_distance_result r[3], e[3];
    for (int t = 1; t <= 3; t++) {
        r[t - 1] = dist(A.emb, B.emb, 12, 3, SL2_SEARCH_FBS, t);
        e[t - 1] = dist(A.emb, B.emb, 8, 3, SL2_SEARCH_EXHAUSTIVE, t);
    }
    for (int t = 1; t < 3; t++) {
        tap_ok(memcmp(&r[t].distance, &r[0].distance, sizeof(double)) == 0 && r[t].ab == r[0].ab &&
                   r[t].ba == r[0].ba && r[t].signs == r[0].signs,
               "FBS with %d threads bit-equal to 1 thread", t + 1);
        tap_ok(memcmp(&e[t].distance, &e[0].distance, sizeof(double)) == 0 && e[t].ab == e[0].ab &&
                   e[t].ba == e[0].ba && e[t].signs == e[0].signs,
               "exhaustive with %d threads bit-equal to 1 thread", t + 1);
    }
    size_t nv = A.nv;
    double *d1 = malloc(nv * sizeof(double)), *d3 = malloc(nv * sizeof(double));
    int32_t *t1 = malloc(nv * sizeof(int32_t)), *t3 = malloc(nv * sizeof(int32_t));
    sl2_error err = {0};
    sl2_map(A.emb, B.emb, 12, r[0].signs, 1, t1, NULL, NULL, d1, &err);
    sl2_map(A.emb, B.emb, 12, r[0].signs, 3, t3, NULL, NULL, d3, &err);
    tap_ok(memcmp(d1, d3, nv * sizeof(double)) == 0 && memcmp(t1, t3, nv * sizeof(int32_t)) == 0,
           "map with 3 threads bit-equal to 1 thread");
    double ab1, ba1, ab3, ba3;
    sl2_distance_signed(A.emb, B.emb, 12, 0x5a5, 1, &ab1, &ba1, &err);
    sl2_distance_signed(A.emb, B.emb, 12, 0x5a5, 3, &ab3, &ba3, &err);
    tap_ok(ab1 == ab3 && ba1 == ba3, "signed distance thread-independent");
    free(d1);
    free(d3);
    free(t1);
    free(t3);
    synth_shape_free(&A);
    synth_shape_free(&B);
}

/* An embedding in R^1 of weighted points, each a degenerate triangle (the
 * limit of a thin surface): pts[i] with weight 1. */
static sl2_embed *
points_1d(const double *pts, int np)
{
    double x[3 * 8];
    int32_t f[3 * 8];
    for (int i = 0; i < np; i++) {
        for (int j = 0; j < 3; j++) {
            x[3 * i + j] = pts[i];
            f[3 * i + j] = 3 * i + j;
        }
    }
    sl2_embed *e = NULL;
    sl2_error err = {0};
    if (sl2_embed_from_arrays((size_t)(3 * np), 1, x, (size_t)np, f, NULL, &e, &err) != SL2_OK) {
        tap_diag("embed: %s", err.message);
    }
    return e;
}

/* The counterexample to the paper's Lemma 2.6 (see below and sl2/retrieval.h),
 * with values worked out by hand: M = {0}, N = {0, 1}, P = {1, 2}.
 * d(M,N) = max(0, (0 + 1)/2) = 0.5; d(N,P) = max((1 + 0)/2, (0 + 1)/2) = 0.5;
 * d(M,P) = max(1, (1 + 2)/2) = 1.5 (flipping the one coordinate gives the
 * same values): 1.5 > 0.5 + 0.5. */
static void
test_not_subadditive(void)
{
    const double m[] = {0}, nn[] = {0, 1}, p[] = {1, 2};
    sl2_embed *M = points_1d(m, 1), *N = points_1d(nn, 2), *P = points_1d(p, 2);
    if (!tap_ok(M && N && P, "1-D point sets")) {
        sl2_embed_destroy(M);
        sl2_embed_destroy(N);
        sl2_embed_destroy(P);
        return;
    }
    double mn = dist(M, N, 1, 1, SL2_SEARCH_EXHAUSTIVE, 1).distance;
    double np_ = dist(N, P, 1, 1, SL2_SEARCH_EXHAUSTIVE, 1).distance;
    double mp = dist(M, P, 1, 1, SL2_SEARCH_EXHAUSTIVE, 1).distance;
    tap_near(mn, 0.5, 1e-15, "d(M,N) = 0.5");
    tap_near(np_, 0.5, 1e-15, "d(N,P) = 0.5");
    tap_near(mp, 1.5, 1e-15, "d(M,P) = 1.5");
    tap_ok(mp > mn + np_, "the triangle inequality fails: d(M,P) %.3g > d(M,N) + d(N,P) = %.3g", mp, mn + np_);
    sl2_embed_destroy(M);
    sl2_embed_destroy(N);
    sl2_embed_destroy(P);
}

/* Issue 3 asks for the triangle inequality on triples of small meshes.
 * It is NOT a theorem for the computed d_n: the proof of the paper's
 * Lemma 2.6 takes an infimum of a sum for a sum of infima, and a mean of
 * nearest-point distances is not subadditive (weighted point sets on a
 * line: M = {0}, N = {0, 1}, P = {1, 2} give d(M,N) = d(N,P) = 0.5,
 * d(M,P) = 1.5; see sl2/retrieval.h). So this is an empirical check on
 * one triple of similar tori, where it holds, pinned so that a change of
 * the search that breaks it on this triple is noticed; nothing in specl2
 * relies on it (the nearest search prunes only with d_m <= d_n). */
static void
test_triangle_inequality(void)
{
    synth_shape S[3];
    synth_seed(61);
    synth_mesh raw0 = synth_torus(20, 14, 0.1);
    synth_shape_make(&S[0], raw0, 8, 7, NULL, NULL);
    /* the others: perturbed versions of the same eigen-functions, so the
     * distances are of comparable size */
    for (int s = 1; s < 3; s++) {
        synth_mesh raw = synth_torus(18 + 2 * s, 13 + s, 0.1 + 0.1 * s);
        synth_shape_make(&S[s], raw, 8, 7, NULL, NULL);
    }
    double d[3][3];
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) {
            d[i][j] = i == j ? 0 : dist(S[i].emb, S[j].emb, 7, 3, SL2_SEARCH_EXHAUSTIVE, 2).distance;
        }
    }
    int bad = 0;
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) {
            for (int k = 0; k < 3; k++) {
                if (d[i][k] > d[i][j] + d[j][k] + 1e-12) {
                    bad++;
                    tap_diag("d(%d,%d)=%.6g > d(%d,%d)+d(%d,%d)=%.6g", i, k, d[i][k], i, j, j, k, d[i][j] + d[j][k]);
                }
            }
        }
    }
    tap_ok(bad == 0, "triangle inequality on this triple of similar tori (empirical, not a theorem: "
           "d01 %.4g d12 %.4g d02 %.4g)", d[0][1], d[1][2], d[0][2]);
    for (int s = 0; s < 3; s++) {
        synth_shape_free(&S[s]);
    }
}


/* ------------------------------------------------- real eigen-systems */

static sl2_eigen *
solve(const sl2_mesh *m, int k)
{
    sl2_error err = {0};
    sl2_operator *op = NULL;
    sl2_eigen *e = NULL;
    if (sl2_operator_build(m, NULL, &op, &err) != SL2_OK) {
        tap_diag("operator: %s", err.message);
        return NULL;
    }
    sl2_eigen_opts o;
    sl2_eigen_opts_init(&o);
    o.k = k;
    if (sl2_eigen_solve(op, &o, &e, &err) != SL2_OK) {
        tap_diag("eigen: %s", err.message);
    }
    sl2_operator_destroy(op);
    return e;
}

/* A rotated, scaled, translated, vertex-re-ordered copy of a real mesh,
 * each with its own eigen-system from the solver: distance ~0, and the
 * map recovers the permutation. */
static void
test_real_copy(void)
{
    sl2_error err = {0};
    sl2_mesh *m = NULL;
    if (!tap_ok(sl2_mesh_read(tap_data("classic/bob_small.off"), NULL, &m, &err) == SL2_OK, "read bob_small")) {
        return;
    }
    size_t nv = sl2_mesh_vertex_count(m), nf = sl2_mesh_face_count(m);
    const double *x = sl2_mesh_positions(m);
    const int32_t *f = sl2_mesh_faces(m);
    size_t *perm = malloc(nv * sizeof(size_t)), *pinv = malloc(nv * sizeof(size_t));
    for (size_t i = 0; i < nv; i++) {
        perm[i] = i;
    }
    synth_seed(99);
    for (size_t i = nv - 1; i > 0; i--) {
        size_t j = (size_t)(synth_unif() * (double)(i + 1));
        size_t t = perm[i];
        perm[i] = perm[j];
        perm[j] = t;
    }
    for (size_t j = 0; j < nv; j++) {
        pinv[perm[j]] = j;
    }
    /* rotation about (1,2,3)/|.| by 1.1 rad, scale 3.7, translation */
    double ax[3] = {1 / sqrt(14.0), 2 / sqrt(14.0), 3 / sqrt(14.0)}, th = 1.1, c = cos(th), sn = sin(th);
    double R[3][3];
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) {
            R[i][j] = (i == j ? c : 0) + (1 - c) * ax[i] * ax[j];
        }
    }
    R[0][1] -= sn * ax[2]; R[0][2] += sn * ax[1];
    R[1][0] += sn * ax[2]; R[1][2] -= sn * ax[0];
    R[2][0] -= sn * ax[1]; R[2][1] += sn * ax[0];
    double *y = malloc(3 * nv * sizeof(double));
    int64_t *g = malloc(3 * nf * sizeof(int64_t));
    for (size_t j = 0; j < nv; j++) {
        const double *p = x + 3 * perm[j];
        for (int i = 0; i < 3; i++) {
            y[3 * j + (size_t)i] = 3.7 * (R[i][0] * p[0] + R[i][1] * p[1] + R[i][2] * p[2]) + (double)(i + 1) * 10.0;
        }
    }
    for (size_t t = 0; t < nf; t++) {
        const int32_t *tr = f + 3 * (nf - 1 - t);
        g[3 * t] = (int64_t)pinv[tr[2]];
        g[3 * t + 1] = (int64_t)pinv[tr[0]];
        g[3 * t + 2] = (int64_t)pinv[tr[1]];
    }
    sl2_mesh *m2 = NULL;
    tap_ok(sl2_mesh_from_arrays(nv, y, nf, g, NULL, &m2, &err) == SL2_OK, "transformed copy builds");
    sl2_eigen *e1 = solve(m, 16), *e2 = solve(m2, 16);
    sl2_embed *a = NULL, *b = NULL;
    if (!tap_ok(e1 && e2 && sl2_embed_build(m, e1, 15, &a, &err) == SL2_OK &&
                    sl2_embed_build(m2, e2, 15, &b, &err) == SL2_OK,
                "real eigen-systems and embeddings (n = 15)")) {
        goto out;
    }
    sl2_distance_result r = dist(a, b, 15, 4, SL2_SEARCH_FBS, 2);
    tap_ok(r.distance < 1e-8, "bob copy: FBS d_15 = %.3g (signs %llx)", r.distance, (unsigned long long)r.signs);
    sl2_distance_result e = dist(a, b, 10, 4, SL2_SEARCH_EXHAUSTIVE, 2);
    tap_ok(e.distance < 1e-8 && e.signs == (r.signs & 0x3ff), "bob copy: exhaustive d_10 = %.3g, same signs", e.distance);
    int32_t *nvx = malloc(nv * sizeof(int32_t));
    tap_ok(sl2_map(a, b, 15, r.signs, 2, NULL, NULL, nvx, NULL, &err) == SL2_OK, "map runs");
    int bad = 0;
    for (size_t i = 0; i < nv; i++) {
        bad += (size_t)nvx[i] != pinv[i];
    }
    tap_ok(bad == 0, "bob copy: map recovers the permutation (%d of %zu wrong)", bad, nv);
    free(nvx);

    /* a different real shape: search results against the reference */
    sl2_mesh *mk = NULL;
    sl2_eigen *ek = NULL;
    sl2_embed *k = NULL;
    if (tap_ok(sl2_mesh_read(tap_data("classic/decimated-knight.off"), NULL, &mk, &err) == SL2_OK, "read knight") &&
        (ek = solve(mk, 12)) != NULL && sl2_embed_build(mk, ek, 10, &k, &err) == SL2_OK) {
        uint64_t rs = 0;
        double rd = ref_distance(a, k, 6, &rs, NULL);
        sl2_distance_result ex = dist(a, k, 6, 2, SL2_SEARCH_EXHAUSTIVE, 3);
        tap_near(ex.distance, rd, 1e-12 * rd, "bob vs knight: exhaustive d_6 equals the reference (%.10g)", rd);
        tap_ok(ex.signs == rs, "bob vs knight: same signs");
        sl2_distance_result f1 = dist(a, k, 10, 3, SL2_SEARCH_FBS, 1), f2 = dist(a, k, 10, 3, SL2_SEARCH_FBS, 2);
        sl2_distance_result x10 = dist(a, k, 10, 3, SL2_SEARCH_EXHAUSTIVE, 2);
        tap_ok(f1.distance >= x10.distance, "bob vs knight: FBS d_10 %.8g >= exhaustive %.8g", f1.distance, x10.distance);
        tap_ok(f1.distance == f2.distance && f1.signs == f2.signs && f1.ab == f2.ab, "bob vs knight: FBS thread-independent");
        tap_near(x10.distance, fmax(ref_directed(a, k, 10, x10.signs), ref_directed(k, a, 10, x10.signs)), 1e-12,
                 "bob vs knight: exhaustive d_10 value matches the reference at its signs");
    }
    sl2_embed_destroy(k);
    sl2_eigen_destroy(ek);
    sl2_mesh_destroy(mk);
out:
    sl2_embed_destroy(a);
    sl2_embed_destroy(b);
    sl2_eigen_destroy(e1);
    sl2_eigen_destroy(e2);
    sl2_mesh_destroy(m);
    sl2_mesh_destroy(m2);
    free(y);
    free(g);
    free(perm);
    free(pinv);
}

/* ------------------------------------------------- certified cutoff */


static bool
same_result(const sl2_distance_result *x, const sl2_distance_result *y)
{
    return !x->above_cutoff && !y->above_cutoff && x->distance == y->distance && x->ab == y->ab &&
           x->ba == y->ba && x->signs == y->signs;
}

/* On real small meshes, both methods: a cutoff at or above the value
 * changes nothing (bit for bit); one below it ends above the cutoff with a
 * bound in (cutoff, value]. Exhaustive search with a cutoff between d_n
 * and the FBS value (its FBS pass then stops at the cutoff) still finds
 * d_n exactly. */
static void
test_cutoff(void)
{
    static const char *const files[] = {"classic/bob_small.off", "classic/decimated-knight.off",
                                        "classic/sphere_small.off"};
    enum { NS = 3 };
    sl2_error err = {0};
    sl2_mesh *m[NS] = {NULL};
    sl2_eigen *e[NS] = {NULL};
    sl2_embed *em[NS] = {NULL};
    for (int i = 0; i < NS; i++) {
        if (!tap_ok(sl2_mesh_read(tap_data(files[i]), NULL, &m[i], &err) == SL2_OK && (e[i] = solve(m[i], 12)) &&
                        sl2_embed_build(m[i], e[i], 10, &em[i], &err) == SL2_OK,
                    "cutoff: %s embeds (n = 10)", files[i])) {
            goto out;
        }
    }
    static const double above_f[] = {INFINITY, 1.0 + 1e-6, 1.0};
    static const double below_f[] = {0.999, 0.9, 0.0};
    struct { int n, n0; sl2_search method; } cfg[] = {
        {10, 3, SL2_SEARCH_FBS}, {9, 2, SL2_SEARCH_FBS}, {6, 2, SL2_SEARCH_EXHAUSTIVE}, {6, 3, SL2_SEARCH_EXHAUSTIVE}};
    int same = 0, nsame = 0, cut = 0, ncut = 0, between = 0, nbetween = 0;
    for (int i = 0; i < NS; i++) {
        for (int j = i + 1; j < NS; j++) {
            for (size_t c = 0; c < sizeof cfg / sizeof cfg[0]; c++) {
                int threads = 1 + (int)((i + j + (int)c) % 2);
                sl2_distance_result base = dist(em[i], em[j], cfg[c].n, cfg[c].n0, cfg[c].method, threads);
                double v = base.distance;
                for (size_t f = 0; f < sizeof above_f / sizeof above_f[0]; f++) {
                    sl2_distance_result r = dist_cut(em[i], em[j], cfg[c].n, cfg[c].n0, cfg[c].method, threads,
                                                     above_f[f] * v);
                    nsame++;
                    if (same_result(&r, &base)) {
                        same++;
                    } else {
                        tap_diag("%s vs %s %s n=%d n0=%d cutoff %.17g: got %.17g (above %d) signs %llx, want %.17g signs %llx",
                                 files[i], files[j], cfg[c].method ? "exhaustive" : "FBS", cfg[c].n, cfg[c].n0,
                                 above_f[f] * v, r.distance, (int)r.above_cutoff, (unsigned long long)r.signs, v,
                                 (unsigned long long)base.signs);
                    }
                }
                for (size_t f = 0; f < sizeof below_f / sizeof below_f[0]; f++) {
                    double co = below_f[f] * v;
                    sl2_distance_result r = dist_cut(em[i], em[j], cfg[c].n, cfg[c].n0, cfg[c].method, threads, co);
                    ncut++;
                    if (r.above_cutoff && r.distance > co && r.distance <= v) {
                        cut++;
                    } else {
                        tap_diag("%s vs %s %s n=%d n0=%d cutoff %.17g < value %.17g: got %.17g (above %d)", files[i],
                                 files[j], cfg[c].method ? "exhaustive" : "FBS", cfg[c].n, cfg[c].n0, co, v,
                                 r.distance, (int)r.above_cutoff);
                    }
                }
                if (cfg[c].method == SL2_SEARCH_EXHAUSTIVE) {
                    sl2_distance_result fb = dist(em[i], em[j], cfg[c].n, cfg[c].n0, SL2_SEARCH_FBS, threads);
                    if (fb.distance > v * (1 + 1e-6)) {
                        double co = 0.5 * (v + fb.distance);
                        sl2_distance_result fc = dist_cut(em[i], em[j], cfg[c].n, cfg[c].n0, SL2_SEARCH_FBS, threads, co);
                        sl2_distance_result r = dist_cut(em[i], em[j], cfg[c].n, cfg[c].n0, cfg[c].method, threads, co);
                        nbetween++;
                        between += fc.above_cutoff && same_result(&r, &base);
                    }
                }
            }
        }
    }
    tap_ok(nsame > 0 && same == nsame, "cutoff >= value: bit-identical results (%d of %d)", same, nsame);
    tap_ok(ncut > 0 && cut == ncut, "cutoff < value: above_cutoff with a bound in (cutoff, value] (%d of %d)", cut, ncut);
    tap_ok(nbetween > 0 && between == nbetween,
           "cutoff between exhaustive d_n and FBS: FBS stops above it, exhaustive d_n unchanged (%d of %d)", between,
           nbetween);

    /* a cutoff below 0 is proven at once; NaN is an error */
    sl2_distance_result r = dist_cut(em[0], em[1], 6, 2, SL2_SEARCH_FBS, 1, -1.0);
    tap_ok(r.above_cutoff && r.distance == 0.0 && r.distance > -1.0, "cutoff -1: above at once, bound 0");
    sl2_distance_opts o;
    sl2_distance_opts_init(&o);
    tap_ok(isinf(o.cutoff) && o.cutoff > 0, "cutoff defaults to INFINITY");
    o.n = 6;
    o.cutoff = NAN;
    sl2_error_clear(&err);
    tap_ok(sl2_distance(em[0], em[1], &o, &r, &err) == SL2_EINVAL, "cutoff NaN rejected");
    tap_str(err.message, "the distance cutoff is NaN; use INFINITY for no cutoff", "message");
out:
    for (int i = 0; i < NS; i++) {
        sl2_embed_destroy(em[i]);
        sl2_eigen_destroy(e[i]);
        sl2_mesh_destroy(m[i]);
    }
}

static int
cancel_cb(void *user, double f)
{
    (void)f;
    return ++*(int *)user > 3;
}

static void
test_errors(void)
{
    synth_shape A;
    synth_seed(71);
    synth_shape_make(&A, synth_torus(8, 6, 0.1), 7, 6, NULL, NULL);
    sl2_distance_opts o;
    sl2_distance_opts_init(&o);
    tap_ok(o.n == 20 && o.n0 == 4 && o.method == SL2_SEARCH_FBS && o.threads == 0, "option defaults");
    sl2_distance_result r;
    sl2_error err;
    sl2_error_clear(&err);
    tap_ok(sl2_distance(A.emb, A.emb, &o, &r, &err) == SL2_EINVAL, "n = 20 > 6 dims rejected");
    tap_str(err.message, "n = 20 is out of range; the embeddings have 6 and 6 dimensions (use 1 <= n <= 6)", "message");
    o.n = 6;
    o.n0 = 7;
    sl2_error_clear(&err);
    tap_ok(sl2_distance(A.emb, A.emb, &o, &r, &err) == SL2_EINVAL, "n0 > n rejected");
    o.n0 = 0;
    sl2_error_clear(&err);
    tap_ok(sl2_distance(A.emb, A.emb, &o, &r, &err) == SL2_EINVAL, "n0 = 0 rejected");
    o.n0 = 2;
    int calls = 0;
    o.progress = cancel_cb;
    o.progress_user = &calls;
    sl2_error_clear(&err);
    tap_ok(sl2_distance(A.emb, A.emb, &o, &r, &err) == SL2_ECANCELED, "progress callback cancels");
    double ab;
    sl2_error_clear(&err);
    tap_ok(sl2_distance_signed(A.emb, A.emb, 0, 0, 1, &ab, NULL, &err) == SL2_EINVAL, "signed: n = 0 rejected");
    sl2_error_clear(&err);
    tap_ok(sl2_map(A.emb, A.emb, 7, 0, 1, NULL, NULL, NULL, NULL, &err) == SL2_EINVAL, "map: n = 7 rejected");
    /* exhaustive beyond 32 dimensions */
    size_t nv = 5;
    double *pts = calloc(nv * 40, sizeof(double));
    for (size_t i = 0; i < nv * 40; i++) {
        pts[i] = synth_sym();
    }
    int32_t faces[] = {0, 1, 2, 2, 3, 4};
    sl2_embed *big = NULL;
    tap_ok(sl2_embed_from_arrays(nv, 40, pts, 2, faces, NULL, &big, &err) == SL2_OK, "40-dim embedding");
    sl2_distance_opts_init(&o);
    o.n = 33;
    o.method = SL2_SEARCH_EXHAUSTIVE;
    sl2_error_clear(&err);
    tap_ok(sl2_distance(big, big, &o, &r, &err) == SL2_EINVAL, "exhaustive n = 33 rejected: %s", err.message);
    o.n = 40;
    o.method = SL2_SEARCH_FBS;
    tap_ok(sl2_distance(big, big, &o, &r, &err) == SL2_OK && r.distance == 0, "FBS n = 40 on a tiny self pair is 0");
    sl2_embed_destroy(big);
    free(pts);

    /* every allocation failure is reported as ENOMEM, never a crash */
    synth_shape B;
    synth_shape_make(&B, synth_torus(9, 7, 0.2), 7, 6, NULL, NULL);
    int bad = 0, nomem = 0, okc = 0;
    for (int64_t k = 0; k < 400; k++) {
        sl2_distance_opts_init(&o);
        o.n = 6;
        o.n0 = 2;
        o.threads = 2;
        o.method = (k & 1) ? SL2_SEARCH_EXHAUSTIVE : SL2_SEARCH_FBS;
        sl2_error_clear(&err);
        sl2_test_fail_alloc_after(k / 2);
        sl2_status st = sl2_distance(A.emb, B.emb, &o, &r, &err);
        sl2_test_fail_alloc_after(-1);
        if (st == SL2_ENOMEM) {
            nomem++;
        } else if (st == SL2_OK) {
            okc++;
        } else {
            bad++;
        }
    }
    int32_t tri[6 * 8];
    for (int64_t k = 0; k < 20; k++) {
        sl2_error_clear(&err);
        sl2_test_fail_alloc_after(k);
        sl2_status st = sl2_map(A.emb, B.emb, 6, 0, 2, tri, NULL, NULL, NULL, &err);
        sl2_test_fail_alloc_after(-1);
        bad += st != SL2_OK && st != SL2_ENOMEM;
    }
    tap_ok(bad == 0 && nomem > 0 && okc > 0, "allocation failures give ENOMEM (%d ENOMEM, %d OK, %d other)", nomem, okc, bad);
    synth_shape_free(&B);
    synth_shape_free(&A);
}

/* sl2_index: a prebuilt hierarchy gives the bits of the search that
 * builds its own, on either side or both, for FBS, exhaustive search
 * (whose levels the index may lack) and a cutoff; with one thread the
 * statistics too (they follow the bounds, which a wrong view changes);
 * two searches at once on one new index, which build its levels. */
static bool
same_bits(const sl2_distance_result *x, const sl2_distance_result *y, bool stats)
{
    bool v = x->distance == y->distance && x->ab == y->ab && x->ba == y->ba && x->signs == y->signs &&
             x->above_cutoff == y->above_cutoff;
    return v && (!stats || (x->sign_vectors == y->sign_vectors && x->pruned == y->pruned &&
                            x->queries == y->queries && x->triangle_tests == y->triangle_tests &&
                            x->deferred == y->deferred));
}

typedef struct ixjob {
    const sl2_embed *a, *b;
    const sl2_index *ib;
    sl2_distance_result r;
} ixjob;

static void *
ixjob_run(void *p)
{
    ixjob *j = p;
    j->r = dist_ix(j->a, j->b, 12, 4, SL2_SEARCH_FBS, 2, INFINITY, NULL, j->ib);
    return NULL;
}

static void
test_index(void)
{
    synth_shape A, B;
    synth_seed(71);
    synth_shape_make(&A, synth_torus(30, 20, 0.2), 13, 12, NULL, NULL);
    synth_shape_make(&B, synth_torus(28, 22, 0.3), 13, 12, NULL, NULL);
    sl2_error err;
    sl2_error_clear(&err);
    sl2_index *ia = NULL, *ib = NULL, *ia3 = NULL, *ia8 = NULL, *ib8 = NULL;
    bool built = sl2_index_build(A.emb, 12, 4, &ia, &err) == SL2_OK &&
                 sl2_index_build(B.emb, 12, 4, &ib, &err) == SL2_OK &&
                 sl2_index_build(A.emb, 12, 3, &ia3, &err) == SL2_OK &&
                 sl2_index_build(A.emb, 8, 4, &ia8, &err) == SL2_OK &&
                 sl2_index_build(B.emb, 8, 4, &ib8, &err) == SL2_OK;
    if (!tap_ok(built, "sl2_index_build (n = 12 and 8, n0 = 4 and 3)%s%s", built ? "" : ": ",
                built ? "" : err.message)) {
        goto out;
    }
    size_t nf = 2 * 30 * 20, bytes0 = sl2_index_bytes(ia);
    tap_ok(bytes0 > nf * 12 * 3 * sizeof(double) && bytes0 < nf * 1000,
           "sl2_index_bytes: %zu for %zu triangles at n = 12, before any level", bytes0, nf);
    /* two searches at once on a new index: both build its levels (one
     * does, the other waits), both get the bits of the plain search */
    {
        sl2_distance_result plain = dist_ix(A.emb, B.emb, 12, 4, SL2_SEARCH_FBS, 1, INFINITY, NULL, NULL);
        ixjob jobs[2] = {{.a = A.emb, .b = B.emb, .ib = ib}, {.a = A.emb, .b = B.emb, .ib = ib}};
        pthread_t th[2];
        int started = 0;
        for (int t = 0; t < 2; t++) {
            started += pthread_create(&th[t], NULL, ixjob_run, &jobs[t]) == 0;
        }
        for (int t = 0; t < started; t++) {
            pthread_join(th[t], NULL);
        }
        tap_ok(started == 2 && same_bits(&plain, &jobs[0].r, false) && same_bits(&plain, &jobs[1].r, false),
               "two searches at once on one new index: the plain search's bits (%.12g)", plain.distance);
    }
    tap_ok(sl2_index_bytes(ib) > bytes0 + nf * 9 * sizeof(double), "sl2_index_bytes grows with its levels: %zu",
           sl2_index_bytes(ib));
    tap_ok(sl2_index_bytes_full(ia) > sl2_index_bytes(ia) && sl2_index_bytes_full(ib) == sl2_index_bytes(ib),
           "sl2_index_bytes_full: %zu before the levels are built, and what a search that reached all holds",
           sl2_index_bytes_full(ia));
    for (int threads = 1; threads <= 2; threads++) {
        bool stats = threads == 1;
        sl2_distance_result r0 = dist_ix(A.emb, B.emb, 12, 4, SL2_SEARCH_FBS, threads, INFINITY, NULL, NULL);
        sl2_distance_result ra = dist_ix(A.emb, B.emb, 12, 4, SL2_SEARCH_FBS, threads, INFINITY, ia, NULL);
        sl2_distance_result rb = dist_ix(A.emb, B.emb, 12, 4, SL2_SEARCH_FBS, threads, INFINITY, NULL, ib);
        sl2_distance_result rab = dist_ix(A.emb, B.emb, 12, 4, SL2_SEARCH_FBS, threads, INFINITY, ia, ib);
        tap_ok(r0.distance > 0 && same_bits(&r0, &ra, stats) && same_bits(&r0, &rb, stats) &&
                   same_bits(&r0, &rab, stats),
               "FBS d_12, %d thread(s): index of a, of b, of both give the same bits%s (%.12g)", threads,
               stats ? " and statistics" : "", r0.distance);
        sl2_distance_result ba0 = dist_ix(B.emb, A.emb, 12, 4, SL2_SEARCH_FBS, threads, INFINITY, NULL, NULL);
        sl2_distance_result bai = dist_ix(B.emb, A.emb, 12, 4, SL2_SEARCH_FBS, threads, INFINITY, ib, ia);
        tap_ok(same_bits(&ba0, &bai, stats) && ba0.distance == r0.distance, "the same, directions swapped");
        sl2_distance_result f30 = dist_ix(A.emb, B.emb, 12, 3, SL2_SEARCH_FBS, threads, INFINITY, NULL, NULL);
        sl2_distance_result f3i = dist_ix(A.emb, B.emb, 12, 3, SL2_SEARCH_FBS, threads, INFINITY, ia3, NULL);
        sl2_distance_result f3x = dist_ix(A.emb, B.emb, 12, 3, SL2_SEARCH_FBS, threads, INFINITY, ia, ib);
        tap_ok(same_bits(&f30, &f3i, stats) && same_bits(&f30, &f3x, stats),
               "FBS n0 = 3: an index for n0 = 3, and one for n0 = 4 (of whose levels only 12 fits), give the same bits");
        double cut = 0.9 * r0.distance;
        sl2_distance_result c0 = dist_ix(A.emb, B.emb, 12, 4, SL2_SEARCH_FBS, threads, cut, NULL, NULL);
        sl2_distance_result ci = dist_ix(A.emb, B.emb, 12, 4, SL2_SEARCH_FBS, threads, cut, ia, ib);
        tap_ok(c0.above_cutoff && same_bits(&c0, &ci, stats), "with a cutoff of 0.9 d: the same bound %.12g",
               ci.distance);
        sl2_distance_result e0 = dist_ix(A.emb, B.emb, 8, 4, SL2_SEARCH_EXHAUSTIVE, threads, INFINITY, NULL, NULL);
        sl2_distance_result ei = dist_ix(A.emb, B.emb, 8, 4, SL2_SEARCH_EXHAUSTIVE, threads, INFINITY, ia8, ib8);
        sl2_distance_result e6 = dist_ix(A.emb, B.emb, 8, 8, SL2_SEARCH_EXHAUSTIVE, threads, INFINITY, ia8, NULL);
        tap_ok(e0.distance > 0 && same_bits(&e0, &ei, stats) && same_bits(&e0, &e6, stats),
               "exhaustive d_8 with indexes (levels of 4; n0 = 8 too) the same bits (%.12g)", e0.distance);
        sl2_distance_result s0 = dist_ix(A.emb, A.emb, 12, 4, SL2_SEARCH_FBS, threads, INFINITY, NULL, NULL);
        sl2_distance_result si = dist_ix(A.emb, A.emb, 12, 4, SL2_SEARCH_FBS, threads, INFINITY, ia, ia);
        tap_ok(same_bits(&s0, &si, stats) && s0.distance < 1e-12,
               "a surface against itself, one index on both sides: %.3g", si.distance);
    }
    /* misuse is an error that says what to do */
    sl2_distance_opts o;
    sl2_distance_opts_init(&o);
    o.n = 12;
    o.index_b = ia;
    sl2_distance_result r;
    sl2_error_clear(&err);
    tap_ok(sl2_distance(A.emb, B.emb, &o, &r, &err) == SL2_EINVAL &&
               strstr(err.message, "opts.index_b was built from another embedding") &&
               strstr(err.message, "build it from that one"),
           "an index of the other surface: %s", err.message);
    o.index_b = NULL;
    o.index_a = ia8;
    sl2_error_clear(&err);
    tap_ok(sl2_distance(A.emb, B.emb, &o, &r, &err) == SL2_EINVAL &&
               strstr(err.message, "opts.index_a was built for n = 8, but this search has n = 12; build it with n = 12"),
           "an index of another n: %s", err.message);
    sl2_index *bad = NULL;
    sl2_error_clear(&err);
    tap_ok(sl2_index_build(A.emb, 13, 4, &bad, &err) == SL2_EINVAL && !bad && strstr(err.message, "n = 13"),
           "index with n beyond the embedding: %s", err.message);
    sl2_error_clear(&err);
    tap_ok(sl2_index_build(A.emb, 12, 13, &bad, &err) == SL2_EINVAL && !bad && strstr(err.message, "n0 = 13"),
           "index with n0 > n: %s", err.message);
out:
    sl2_index_free(ia);
    sl2_index_free(ib);
    sl2_index_free(ia3);
    sl2_index_free(ia8);
    sl2_index_free(ib8);
    sl2_index_free(NULL);
    synth_shape_free(&A);
    synth_shape_free(&B);
}

int
main(void)
{
    synth_seed(1);
    test_point_triangle();
    test_thin_triangles();
    test_sliver_search();
    test_bvh();
    test_reference();
    test_fbs_reference();
    test_planted();
    test_permuted();
    test_threads();
    test_triangle_inequality();
    test_not_subadditive();
    test_errors();
    test_real_copy();
    test_cutoff();
    test_index();
    return tap_done();
}
