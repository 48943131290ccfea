/* tests/unit/test_retrieval.c: classical MDS, retrieval metrics, ShapeDNA
 * and pruned k-nearest search (sl2/retrieval.h).
 *
 * Truth used here: pairwise distances of the generating point sets (MDS is
 * exact up to a rigid motion for Euclidean input), the eigenvalues of the
 * centred Gram matrix computed in closed form (2x2), metrics worked out by
 * hand for a small ranking (the numbers in the comments), and brute-force
 * sorting of every candidate for k-nearest. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/sl2.h"
#include "sl2/retrieval.h"
#include "sl2/alloc_test.h"
#include "tap.h"
#include "meshgen.h"

/* deterministic pseudo-random numbers in [0,1) */
static uint64_t rng_state = 0x9e3779b97f4a7c15ull;
static double
rnd(void)
{
    rng_state = rng_state * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(rng_state >> 11) / 9007199254740992.0;
}

static double
edist(const double *a, const double *b, int dim)
{
    double s = 0;
    for (int c = 0; c < dim; c++) {
        s += (a[c] - b[c]) * (a[c] - b[c]);
    }
    return sqrt(s);
}

static double *
dist_matrix(const double *pts, size_t n, int dim)
{
    double *d = malloc(n * n * sizeof(double));
    for (size_t i = 0; i < n; i++) {
        for (size_t j = 0; j < n; j++) {
            d[i * n + j] = edist(pts + i * dim, pts + j * dim, dim);
        }
    }
    return d;
}

/* largest |pairwise distance of coords - d| */
static double
max_dist_error(const double *coords, size_t n, int dim, const double *d)
{
    double e = 0;
    for (size_t i = 0; i < n; i++) {
        for (size_t j = 0; j < n; j++) {
            e = fmax(e, fabs(edist(coords + i * dim, coords + j * dim, dim) - d[i * n + j]));
        }
    }
    return e;
}

/* ------------------------------------------------------------ MDS */

static void
test_mds_planar(void)
{
    const size_t n = 40;
    double pts[2 * 40];
    for (size_t i = 0; i < 2 * n; i++) {
        pts[i] = 10.0 * rnd() - 3.0;
    }
    double *d = dist_matrix(pts, n, 2);
    double coords[2 * 40], ev[2];
    sl2_error err;
    sl2_error_clear(&err);
    tap_ok(sl2_mds(n, d, 2, coords, ev, &err) == SL2_OK, "mds of 40 planar points: %s",
           err.message);
    tap_near(max_dist_error(coords, n, 2, d), 0, 1e-9,
             "mds 2-D reproduces every pairwise distance of a planar set");
    /* truth for the eigenvalues: B = Xc Xc' for the centred points, so its
     * non-zero eigenvalues are those of the 2x2 scatter matrix Xc' Xc */
    double mx = 0, my = 0;
    for (size_t i = 0; i < n; i++) {
        mx += pts[2 * i] / (double)n;
        my += pts[2 * i + 1] / (double)n;
    }
    double sxx = 0, syy = 0, sxy = 0;
    for (size_t i = 0; i < n; i++) {
        double x = pts[2 * i] - mx, y = pts[2 * i + 1] - my;
        sxx += x * x;
        syy += y * y;
        sxy += x * y;
    }
    double tr = sxx + syy, det = sxx * syy - sxy * sxy;
    double l1 = 0.5 * tr + sqrt(0.25 * tr * tr - det), l2 = 0.5 * tr - sqrt(0.25 * tr * tr - det);
    tap_near(ev[0], l1, 1e-9 * l1, "first MDS eigenvalue = largest scatter eigenvalue %.6g", l1);
    tap_near(ev[1], l2, 1e-9 * l1, "second MDS eigenvalue = smallest scatter eigenvalue %.6g", l2);
    /* the MDS configuration is centred */
    double cx = 0, cy = 0;
    for (size_t i = 0; i < n; i++) {
        cx += coords[2 * i];
        cy += coords[2 * i + 1];
    }
    tap_near(cx, 0, 1e-9, "MDS x coordinates sum to 0");
    tap_near(cy, 0, 1e-9, "MDS y coordinates sum to 0");

    /* a planar set asked for 3 dimensions: third eigenvalue ~0, distances exact */
    double c3[3 * 40], ev3[3];
    tap_ok(sl2_mds(n, d, 3, c3, ev3, &err) == SL2_OK, "mds of planar points into 3-D");
    tap_ok(fabs(ev3[2]) < 1e-9 * l1, "third eigenvalue of a planar set is ~0 (%.3g)", ev3[2]);
    tap_near(max_dist_error(c3, n, 3, d), 0, 1e-6,
             "mds 3-D of a planar set reproduces the distances");

    /* 1-D: collinear points are recovered up to reflection and shift */
    double line[12], dl[144], cl[12];
    for (int i = 0; i < 12; i++) {
        line[i] = (double)(i * i) * 0.5;
    }
    for (int i = 0; i < 12; i++) {
        for (int j = 0; j < 12; j++) {
            dl[i * 12 + j] = fabs(line[i] - line[j]);
        }
    }
    tap_ok(sl2_mds(12, dl, 1, cl, NULL, &err) == SL2_OK, "mds of 12 collinear points into 1-D");
    tap_near(max_dist_error(cl, 12, 1, dl), 0, 1e-9, "1-D MDS reproduces a line");
    /* orientation: the entry of largest magnitude is positive */
    size_t best = 0;
    for (size_t i = 1; i < 12; i++) {
        if (fabs(cl[i]) > fabs(cl[best])) {
            best = i;
        }
    }
    tap_ok(cl[best] > 0, "MDS axis oriented with its largest entry positive");
    free(d);
}

static void
test_mds_space(void)
{
    /* points in R^3 embedded by a rotation into R^5: MDS into 3-D exact */
    const size_t n = 30;
    double p3[3 * 30], p5[5 * 30];
    for (size_t i = 0; i < 3 * n; i++) {
        p3[i] = rnd() * 4.0;
    }
    for (size_t i = 0; i < n; i++) {
        double x = p3[3 * i], y = p3[3 * i + 1], z = p3[3 * i + 2];
        double c = cos(0.7), s = sin(0.7);
        p5[5 * i + 0] = c * x - s * y + 100;
        p5[5 * i + 1] = s * x + c * y;
        p5[5 * i + 2] = 0.6 * z;
        p5[5 * i + 3] = 0.8 * z;
        p5[5 * i + 4] = -7;
    }
    double *d = dist_matrix(p5, n, 5);
    double c[3 * 30], ev[3];
    sl2_error err;
    sl2_error_clear(&err);
    tap_ok(sl2_mds(n, d, 3, c, ev, &err) == SL2_OK, "mds of a 3-D set rotated into R^5");
    tap_near(max_dist_error(c, n, 3, d), 0, 1e-9, "3-D MDS reproduces the distances");
    tap_ok(ev[0] >= ev[1] && ev[1] >= ev[2] && ev[2] > 0, "eigenvalues descending and positive");
    free(d);

    /* 7 points in R^3 asked for all 7 axes: axes 4..7 have eigenvalue 0
     * up to rounding (one of them a tiny positive one on this set, whose
     * axis came out as noise up to 2.5e-8): exactly 0, never -0 */
    const double q3[7 * 3] = {0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 3, 1, 1, 1, -1, 2, 0.5, 0.3, -0.7, 2};
    double *d7 = dist_matrix(q3, 7, 3);
    double c7[7 * 7], ev7[7];
    tap_ok(sl2_mds(7, d7, 7, c7, ev7, &err) == SL2_OK, "mds of 7 points in R^3 into 7-D");
    int nonzero = 0, negzero = 0;
    for (size_t i = 0; i < 7; i++) {
        for (size_t a = 3; a < 7; a++) {
            nonzero += c7[7 * i + a] != 0.0;
            negzero += c7[7 * i + a] == 0.0 && signbit(c7[7 * i + a]);
        }
    }
    tap_ok(nonzero == 0 && negzero == 0, "... axes 4-7 exactly 0 (%d non-zero, %d -0; eigenvalue 4 %.3g)", nonzero,
           negzero, ev7[3]);
    tap_near(max_dist_error(c7, 7, 7, d7), 0, 1e-12, "... and the distances reproduced");
    free(d7);

    /* the rounding cut at any scale: distances 3e80, 4e80, 5e80 (B ~ 1e160,
     * whose squares overflow an unscaled norm, which cut every axis to 0) */
    double dbig[9] = {0, 3e80, 4e80, 3e80, 0, 5e80, 4e80, 5e80, 0}, cbig[6];
    tap_ok(sl2_mds(3, dbig, 2, cbig, NULL, &err) == SL2_OK, "mds of a 3-4-5 triangle at 1e80");
    tap_near(max_dist_error(cbig, 3, 2, dbig) / 5e80, 0, 1e-12, "... reproduces its distances (relative)");
}

static void
test_mds_errors(void)
{
    double d[9] = {0, 1, 2, 1, 0, 1, 2, 1, 0};
    double c[9];
    sl2_error err;
    sl2_error_clear(&err);
    tap_ok(sl2_mds(3, d, 4, c, NULL, &err) == SL2_EINVAL, "dims > count is rejected");
    sl2_error_clear(&err);
    tap_ok(sl2_mds(3, d, 0, c, NULL, &err) == SL2_EINVAL, "dims 0 is rejected");
    double bad[9];
    memcpy(bad, d, sizeof(d));
    bad[5] = NAN;
    sl2_error_clear(&err);
    tap_ok(sl2_mds(3, bad, 2, c, NULL, &err) == SL2_EINVAL, "a NaN distance is rejected");
    tap_str(err.where, "entry (1,2)", "the error names the NaN entry");
    memcpy(bad, d, sizeof(d));
    bad[1] = 1.5;
    sl2_error_clear(&err);
    tap_ok(sl2_mds(3, bad, 2, c, NULL, &err) == SL2_EINVAL, "an asymmetric matrix is rejected");
    tap_ok(strstr(err.message, "not symmetric") != NULL, "message says not symmetric: %s",
           err.message);
    memcpy(bad, d, sizeof(d));
    bad[4] = 0.1;
    sl2_error_clear(&err);
    tap_ok(sl2_mds(3, bad, 2, c, NULL, &err) == SL2_EINVAL, "a non-zero diagonal is rejected");
    memcpy(bad, d, sizeof(d));
    bad[2] = bad[6] = -2;
    sl2_error_clear(&err);
    tap_ok(sl2_mds(3, bad, 2, c, NULL, &err) == SL2_EINVAL, "a negative distance is rejected");
    sl2_error_clear(&err);
    tap_ok(sl2_mds(0, d, 1, c, NULL, &err) == SL2_EINVAL, "an empty matrix is rejected");
    /* a single shape: coordinate 0 */
    double one = 0, c1 = 42;
    sl2_error_clear(&err);
    tap_ok(sl2_mds(1, &one, 1, &c1, NULL, &err) == SL2_OK && c1 == 0, "one shape sits at 0");
    /* allocation failure is reported, not a crash */
    for (int64_t k = 0; k < 5; k++) {
        sl2_test_fail_alloc_after(k);
        sl2_error_clear(&err);
        sl2_status st = sl2_mds(3, d, 2, c, NULL, &err);
        sl2_test_fail_alloc_after(-1);
        tap_ok(st == SL2_ENOMEM, "allocation %d failing gives ENOMEM", (int)k);
    }
}

/* ------------------------------------------------------------ evaluation */

/* Points on a line, x = 0, 1, 5, 2, 6, 100 with labels A A A B B C:
 * rankings (ties by lower index) and the hand-computed metrics:
 *   q0: 1A 3B 2A 4B 5C   NN 1  FT 1/2  ST 1  AP (1 + 2/3)/2 = 5/6
 *   q1: 0A 3B 2A 4B 5C   (0 and 3 tie at 1: index 0 first) same as q0
 *   q2: 4B 3B 1A 0A 5C   NN 0  FT 0    ST 1  AP (1/3 + 2/4)/2 = 5/12
 *   q3: 1A 0A 2A 4B 5C   NN 0  FT 0    ST 0  AP 1/4
 *   q4: 2A 3B 1A 0A 5C   NN 0  FT 0    ST 1  AP 1/2
 *   q5: singleton C: not a query; the 1-NN label is B (shape 4): wrong.
 * means over 5 queries: NN 2/5, FT 1/5, ST 4/5, mAP 34/60; accuracy 2/6. */
static void
test_evaluate_hand(void)
{
    const double x[6] = {0, 1, 5, 2, 6, 100};
    const int32_t lab[6] = {0, 0, 0, 1, 1, 2};
    double d[36];
    for (int i = 0; i < 6; i++) {
        for (int j = 0; j < 6; j++) {
            d[i * 6 + j] = fabs(x[i] - x[j]);
        }
    }
    sl2_eval ev;
    int32_t pred[6];
    size_t conf[9];
    sl2_error err;
    sl2_error_clear(&err);
    tap_ok(sl2_evaluate(6, d, lab, 3, &ev, pred, conf, &err) == SL2_OK, "evaluate hand ranking: %s",
           err.message);
    tap_ok(ev.count == 6 && ev.classes == 3 && ev.queries == 5 && ev.correct == 2,
           "count 6, 3 classes, 5 queries, 2 correct");
    tap_near(ev.accuracy, 2.0 / 6.0, 1e-15, "1-NN accuracy 2/6 (singleton counted wrong)");
    tap_near(ev.nearest_neighbor, 0.4, 1e-15, "nearest neighbour 2/5");
    tap_near(ev.first_tier, 0.2, 1e-15, "first tier 1/5");
    tap_near(ev.second_tier, 0.8, 1e-15, "second tier 4/5");
    tap_near(ev.mean_ap, 34.0 / 60.0, 1e-15, "mean average precision 34/60");
    const int32_t want_pred[6] = {0, 0, 1, 0, 0, 1};
    tap_ok(memcmp(pred, want_pred, sizeof(pred)) == 0, "1-NN predictions A A B A A B");
    const size_t want_conf[9] = {2, 1, 0, 2, 0, 0, 0, 1, 0};
    tap_ok(memcmp(conf, want_conf, sizeof(conf)) == 0,
           "confusion rows A:[2 1 0] B:[2 0 0] C:[0 1 0]");

    /* perfectly separated classes: every metric is 1 */
    const double y[6] = {0, 0.1, 0.2, 10, 10.1, 10.3};
    const int32_t lab2[6] = {1, 1, 1, 0, 0, 0};
    for (int i = 0; i < 6; i++) {
        for (int j = 0; j < 6; j++) {
            d[i * 6 + j] = fabs(y[i] - y[j]);
        }
    }
    tap_ok(sl2_evaluate(6, d, lab2, 2, &ev, NULL, NULL, &err) == SL2_OK, "evaluate separated set");
    tap_ok(ev.accuracy == 1 && ev.nearest_neighbor == 1 && ev.first_tier == 1 &&
               ev.second_tier == 1 && ev.mean_ap == 1,
           "separated classes: accuracy, NN, FT, ST and mAP all 1");
}

static void
test_evaluate_errors(void)
{
    double d[4] = {0, 1, 1, 0};
    int32_t lab[2] = {0, 3};
    sl2_eval ev;
    sl2_error err;
    sl2_error_clear(&err);
    tap_ok(sl2_evaluate(2, d, lab, 2, &ev, NULL, NULL, &err) == SL2_EINVAL,
           "a label out of range is rejected");
    tap_str(err.where, "shape 1", "the error names the shape");
    lab[1] = -1;
    sl2_error_clear(&err);
    tap_ok(sl2_evaluate(2, d, lab, 2, &ev, NULL, NULL, &err) == SL2_EINVAL,
           "a negative label is rejected");
    lab[1] = 1;
    sl2_error_clear(&err);
    tap_ok(sl2_evaluate(1, d, lab, 2, &ev, NULL, NULL, &err) == SL2_EINVAL,
           "one shape cannot be evaluated");
    /* two singletons: accuracy 0, no queries, retrieval metrics NaN */
    sl2_error_clear(&err);
    tap_ok(sl2_evaluate(2, d, lab, 2, &ev, NULL, NULL, &err) == SL2_OK && ev.queries == 0 &&
               ev.accuracy == 0 && isnan(ev.mean_ap),
           "only singletons: accuracy 0, no queries, mAP NaN");
}

/* ------------------------------------------------------------ ShapeDNA */

static void
test_shapedna(void)
{
    const double a[3] = {1, 2, 3}, b[3] = {2, 4, 6};
    /* plain: sqrt(1 + 4 + 9); 1/i: sqrt(1 + 1 + 1) */
    tap_near(sl2_shapedna_distance(a, b, 3, SL2_SHAPEDNA_PLAIN), sqrt(14.0), 1e-15,
             "ShapeDNA plain = sqrt(14)");
    tap_near(sl2_shapedna_distance(a, b, 3, SL2_SHAPEDNA_INVERSE), sqrt(3.0), 1e-15,
             "ShapeDNA 1/i = sqrt(3)");
    tap_near(sl2_shapedna_distance(a, a, 3, SL2_SHAPEDNA_PLAIN), 0, 0, "ShapeDNA of itself is 0");
    tap_ok(isnan(sl2_shapedna_distance(a, b, 0, SL2_SHAPEDNA_PLAIN)), "m = 0 gives NaN");
}

/* ------------------------------------------------------------ k-nearest */

typedef struct knn_ctx {
    const double *pts;
    const double *q;
    int dim;
    size_t calls;
} knn_ctx;

static sl2_status
exact_euclid(void *user, size_t x, double *v, sl2_error *err)
{
    (void)err;
    knn_ctx *c = user;
    c->calls++;
    *v = edist(c->q, c->pts + x * (size_t)c->dim, c->dim);
    return SL2_OK;
}

static int
cmp_pair(const void *pa, const void *pb)
{
    const double *a = pa, *b = pb;
    if (a[0] != b[0]) {
        return a[0] < b[0] ? -1 : 1;
    }
    return a[1] < b[1] ? -1 : (a[1] > b[1]);
}

/* Random clustered points in R^dim. Bounds as for shapes: the distance in
 * the first m coordinates (projection, the analogue of d_m <= d_n) and the
 * triangle inequality against pivots (distances stored). */
static void
test_knn_random(void)
{
    const int dim = 8;
    const size_t n = 1000, npiv = 6, nq = 25;
    double *pts = malloc(n * dim * sizeof(double));
    for (size_t i = 0; i < n; i++) {
        double centre = (double)(i % 17);
        for (int c = 0; c < dim; c++) {
            pts[i * dim + c] = centre * (c == 0 ? 1.0 : 0.3) + rnd();
        }
    }
    double *dx = malloc(n * npiv * sizeof(double));
    for (size_t i = 0; i < n; i++) {
        for (size_t p = 0; p < npiv; p++) {
            dx[i * npiv + p] = edist(pts + i * dim, pts + (p * 97) * dim, dim);
        }
    }
    double *lower = malloc(n * sizeof(double));
    double (*truth)[2] = malloc(n * sizeof(*truth));
    int all_equal = 1, counts_ok = 1;
    size_t total_calls = 0, total_calls_proj = 0;
    for (size_t t = 0; t < nq; t++) {
        double q[8];
        for (int c = 0; c < dim; c++) {
            q[c] = rnd() * 17.0 * (c == 0 ? 1.0 : 0.3);
        }
        /* exhaustive ranking */
        for (size_t i = 0; i < n; i++) {
            truth[i][0] = edist(q, pts + i * dim, dim);
            truth[i][1] = (double)i;
        }
        qsort(truth, n, sizeof(*truth), cmp_pair);
        size_t k = 1 + t % 7;
        /* pivot bounds */
        double dq[6];
        for (size_t p = 0; p < npiv; p++) {
            dq[p] = edist(q, pts + (p * 97) * dim, dim);
        }
        for (int mode = 0; mode < 3; mode++) {
            for (size_t i = 0; i < n; i++) {
                lower[i] = mode == 1 ? edist(q, pts + i * dim, 3) : 0.0;
            }
            if (mode != 1) {
                sl2_knn_pivot_bounds(n, npiv, dq, dx, lower);
            }
            if (mode == 2) { /* both: max of projection and pivots */
                for (size_t i = 0; i < n; i++) {
                    lower[i] = fmax(lower[i], edist(q, pts + i * dim, 3));
                }
            }
            knn_ctx c = {pts, q, dim, 0};
            size_t idx[8];
            double val[8];
            sl2_knn_result res;
            sl2_error err;
            sl2_error_clear(&err);
            sl2_status st = sl2_knn_pruned(n, lower, k, exact_euclid, &c, idx, val, &res, &err);
            if (st != SL2_OK || res.found != k || res.computed != c.calls) {
                counts_ok = 0;
            }
            for (size_t j = 0; j < k; j++) {
                if (idx[j] != (size_t)truth[j][1] || val[j] != truth[j][0]) {
                    all_equal = 0;
                }
            }
            if (mode == 0) {
                total_calls += res.computed;
            } else if (mode == 2) {
                total_calls_proj += res.computed;
            }
        }
    }
    tap_ok(counts_ok, "pruned search succeeded with found = k and computed = calls");
    tap_ok(all_equal,
           "pruned k-nearest (pivot, projection and both bounds) equals the exhaustive top k for %zu queries",
           nq);
    tap_diag("pivot bounds: %.1f%% of distances computed; pivots + projection: %.1f%%",
             100.0 * (double)total_calls / (double)(n * nq),
             100.0 * (double)total_calls_proj / (double)(n * nq));
    tap_ok(total_calls < n * nq, "pivot bounds spared some full distances");

    /* no bounds: every candidate computed, same answer */
    knn_ctx c = {pts, pts, dim, 0};
    size_t idx[3];
    double val[3];
    sl2_knn_result res;
    sl2_error err;
    sl2_error_clear(&err);
    tap_ok(sl2_knn_pruned(n, NULL, 3, exact_euclid, &c, idx, val, &res, &err) == SL2_OK &&
               res.computed == n && idx[0] == 0 && val[0] == 0,
           "no bounds: all %zu computed, the point itself first", n);
    free(pts);
    free(dx);
    free(lower);
    free(truth);
}

static sl2_status
exact_table(void *user, size_t x, double *v, sl2_error *err)
{
    (void)err;
    *v = ((const double *)user)[x];
    return SL2_OK;
}

static sl2_status
exact_fails(void *user, size_t x, double *v, sl2_error *err)
{
    (void)user;
    (void)v;
    if (x == 2) {
        err->code = SL2_ECANCELED;
        snprintf(err->message, sizeof(err->message), "cancelled at 2");
        return SL2_ECANCELED;
    }
    *v = (double)x;
    return SL2_OK;
}

static void
test_knn_edges(void)
{
    /* ties: equal values, the lower index wins, also across bound order */
    const double vals[6] = {3, 1, 2, 1, 1, 5};
    const double lb[6] = {0, 0.5, 0, 1, 0.2, 4};
    size_t idx[6];
    double val[6];
    sl2_knn_result res;
    sl2_error err;
    sl2_error_clear(&err);
    tap_ok(sl2_knn_pruned(6, lb, 2, exact_table, (void *)vals, idx, val, &res, &err) == SL2_OK &&
               idx[0] == 1 && idx[1] == 3 && val[0] == 1 && val[1] == 1,
           "ties broken by index: top 2 are 1 and 3 (got %zu, %zu)", idx[0], idx[1]);
    /* k > count: all of them */
    sl2_error_clear(&err);
    tap_ok(sl2_knn_pruned(6, lb, 9, exact_table, (void *)vals, idx, val, &res, &err) == SL2_OK &&
               res.found == 6 && res.computed == 6 && idx[5] == 5,
           "k > count returns every candidate in order");
    /* a bound above its value by less than the rounding allowance (1e-9)
     * is valid, and must not stop the search: candidate 1 (0.1, bound
     * 0.1 + 5e-10) beats candidate 0 (0.1 + 3e-10) */
    {
        const double v2[2] = {0.1 + 3e-10, 0.1}, lb2[2] = {0, 0.1 + 5e-10};
        sl2_error_clear(&err);
        sl2_status st2 = sl2_knn_pruned(2, lb2, 1, exact_table, (void *)v2, idx, val, &res, &err);
        tap_ok(st2 == SL2_OK && idx[0] == 1 && res.computed == 2,
               "a bound within the rounding allowance above the k-th value does not stop the search (top %zu, %zu computed)",
               idx[0], res.computed);
    }
    /* an invalid bound (above the exact value) is detected */
    const double badlb[6] = {0, 0, 9, 0, 0, 0};
    sl2_error_clear(&err);
    tap_ok(sl2_knn_pruned(6, badlb, 6, exact_table, (void *)vals, idx, val, &res, &err) ==
               SL2_EINVAL,
           "a lower bound above the exact value is reported");
    tap_ok(strstr(err.message, "below its lower bound") != NULL, "message: %s", err.message);
    /* NaN / negative bounds mean no information */
    const double nanlb[6] = {NAN, -1, NAN, -5, 0, 0};
    sl2_error_clear(&err);
    tap_ok(sl2_knn_pruned(6, nanlb, 1, exact_table, (void *)vals, idx, val, &res, &err) ==
               SL2_OK && idx[0] == 1,
           "NaN and negative bounds are treated as 0");
    /* the exact function's error propagates */
    sl2_error_clear(&err);
    tap_ok(sl2_knn_pruned(6, NULL, 6, exact_fails, NULL, idx, val, &res, &err) == SL2_ECANCELED &&
               res.found == 0,
           "an error from the distance function stops the search");
    sl2_error_clear(&err);
    tap_ok(sl2_knn_pruned(6, NULL, 0, exact_table, (void *)vals, idx, val, &res, &err) ==
               SL2_EINVAL,
           "k = 0 is rejected");
    /* pivot bounds arithmetic */
    double lw[2] = {0.5, 0};
    const double dq[2] = {1, 4}, dxx[4] = {3, 4, 1, NAN};
    sl2_knn_pivot_bounds(2, 2, dq, dxx, lw);
    tap_ok(lw[0] == 2 && lw[1] == 0, "pivot bounds: max(0.5, |1-3|, |4-4|) = 2; NaN skipped");
}

/* ------------------------------------------------------------ k-nearest on shapes */

/* Real surfaces: ellipsoids with random distinct axes (icosphere, 162
 * vertices), eigen-systems by the solver, d_n by sl2_distance. Two ranked
 * quantities, each with bounds that are valid for it (sl2/retrieval.h):
 *   exhaustive d_6: lower bounds d_2 (exhaustive) and the triangle
 *                   inequality against 3 pivots with stored exhaustive d_6;
 *   FBS d_6 (n0 2): the same bounds, valid because d_2 <= d_6 <= FBS_6.
 * Truth: the ranking of every candidate by the same distance function. */
#define NSH 14
#define DN 6

typedef struct shape_ctx {
    sl2_embed *em[NSH];
    size_t q;
    sl2_search method;
    int n0;
} shape_ctx;

static double
shape_dist(sl2_embed *a, sl2_embed *b, int n, int n0, sl2_search method)
{
    sl2_distance_opts o;
    sl2_distance_opts_init(&o);
    o.n = n;
    o.n0 = n0;
    o.method = method;
    o.threads = 1;
    sl2_distance_result r;
    sl2_error err;
    sl2_error_clear(&err);
    if (sl2_distance(a, b, &o, &r, &err) != SL2_OK) {
        tap_diag("sl2_distance: %s", err.message);
        return NAN;
    }
    return r.distance;
}

static sl2_status
exact_shape(void *user, size_t x, double *v, sl2_error *err)
{
    (void)err;
    shape_ctx *c = user;
    size_t cand = x < c->q ? x : x + 1; /* the query is not a candidate */
    *v = shape_dist(c->em[c->q], c->em[cand], DN, c->n0, c->method);
    return SL2_OK;
}

/* Staged search with cutoffs on the shapes: level 0 the exhaustive d_2
 * (a bound of both rankings), level 1 the ranked quantity; every call gets
 * the k-th best value as sl2_distance's cutoff. */
typedef struct shape_cut_ctx {
    shape_ctx *c;
    size_t calls_above; /* calls whose sl2_distance reported above_cutoff */
    int bad;            /* an above_cutoff bound outside (cutoff, value] */
    double (*truth)[NSH];
} shape_cut_ctx;

static sl2_status
cut_shape(void *user, size_t x, int level, double cutoff, double *v, bool *above, sl2_error *err)
{
    shape_cut_ctx *sc = user;
    shape_ctx *c = sc->c;
    size_t cand = x < c->q ? x : x + 1;
    sl2_distance_opts o;
    sl2_distance_opts_init(&o);
    o.n = level == 0 ? 2 : DN;
    o.n0 = level == 0 ? 2 : c->n0;
    o.method = level == 0 ? SL2_SEARCH_EXHAUSTIVE : c->method;
    o.threads = 1;
    o.cutoff = cutoff;
    sl2_distance_result r;
    sl2_status st = sl2_distance(c->em[c->q], c->em[cand], &o, &r, err);
    if (st != SL2_OK) {
        return st;
    }
    *v = r.distance;
    *above = r.above_cutoff;
    if (r.above_cutoff) {
        sc->calls_above++;
        if (level == 1 && !(r.distance > cutoff && r.distance <= sc->truth[c->q][cand])) {
            sc->bad++;
        }
    }
    return SL2_OK;
}

static void
knn_shapes_cut(shape_ctx *c, double (*ex)[NSH], double (*fbs)[NSH])
{
    int same[2] = {1, 1};
    size_t cut[2] = {0, 0}, bcut[2] = {0, 0}, comp[2] = {0, 0}, total = 0;
    int bad = 0;
    for (size_t q = 0; q < NSH; q++) {
        for (int mode = 0; mode < 2; mode++) {
            size_t k = 1 + (q + (size_t)mode) % 4;
            c->q = q;
            c->method = mode == 0 ? SL2_SEARCH_EXHAUSTIVE : SL2_SEARCH_FBS;
            c->n0 = mode == 0 ? DN : 2;
            shape_cut_ctx sc = {c, 0, 0, mode == 0 ? ex : fbs};
            size_t idx[4];
            double val[4];
            sl2_knn_result res;
            sl2_error err;
            sl2_error_clear(&err);
            sl2_status st = sl2_knn_staged_cut(NSH - 1, 1, NULL, NULL, k, cut_shape, &sc, idx, val, NULL,
                                               &res, &err);
            if (st != SL2_OK) {
                tap_diag("staged cut search, query %zu: %s", q, err.message);
            }
            double tr[NSH - 1][2];
            for (size_t x = 0; x < NSH - 1; x++) {
                size_t cand = x < q ? x : x + 1;
                tr[x][0] = mode == 0 ? ex[q][cand] : fbs[q][cand];
                tr[x][1] = (double)x;
            }
            qsort(tr, NSH - 1, sizeof(tr[0]), cmp_pair);
            int ok = st == SL2_OK && res.found == k && res.cut + res.bounds_cut == sc.calls_above;
            for (size_t j = 0; ok && j < k; j++) {
                ok = idx[j] == (size_t)tr[j][1] && val[j] == tr[j][0]; /* bit-identical */
            }
            same[mode] &= ok;
            cut[mode] += res.cut;
            bcut[mode] += res.bounds_cut;
            comp[mode] += res.computed;
            bad += sc.bad;
        }
        total += NSH - 1;
    }
    tap_ok(same[0], "staged search with cutoffs: top k of exhaustive d_6 = the full ranking, bit for bit (k = 1..4)");
    tap_ok(same[1], "staged search with cutoffs: top k of FBS d_6 = the full ranking, bit for bit (k = 1..4)");
    tap_ok(bad == 0, "every cut-off bound lies in (cutoff, value]");
    tap_ok(cut[0] > 0 && cut[1] > 0, "final-level calls ended at the cutoff: exhaustive %zu of %zu, FBS %zu of %zu",
           cut[0], comp[0], cut[1], comp[1]);
    tap_diag("bound calls ended at the cutoff: exhaustive %zu, FBS %zu (of %zu candidates each)", bcut[0], bcut[1],
             total);
}

static void
test_knn_shapes(void)
{
    shape_ctx c;
    memset(&c, 0, sizeof(c));
    tmesh base = tmesh_icosphere(2);
    int built = 0;
    for (int s = 0; s < NSH; s++) {
        double ax = 1.0, ay = 1.2 + 1.5 * rnd(), az = ay + 0.2 + 2.0 * rnd();
        double *xyz = malloc(3 * base.nv * sizeof(double));
        for (size_t i = 0; i < base.nv; i++) {
            xyz[3 * i] = ax * base.xyz[3 * i];
            xyz[3 * i + 1] = ay * base.xyz[3 * i + 1];
            xyz[3 * i + 2] = az * base.xyz[3 * i + 2];
        }
        sl2_error err;
        sl2_error_clear(&err);
        sl2_mesh *m = NULL;
        sl2_operator *op = NULL;
        sl2_eigen *e = NULL;
        sl2_eigen_opts eo;
        sl2_eigen_opts_init(&eo);
        eo.k = DN + 2;
        if (sl2_mesh_from_arrays(base.nv, xyz, base.nf, base.tri, NULL, &m, &err) == SL2_OK &&
            sl2_operator_build(m, NULL, &op, &err) == SL2_OK &&
            sl2_eigen_solve(op, &eo, &e, &err) == SL2_OK &&
            sl2_embed_build(m, e, DN, &c.em[s], &err) == SL2_OK) {
            built++;
        } else {
            tap_diag("shape %d: %s", s, err.message);
        }
        sl2_operator_destroy(op);
        sl2_eigen_destroy(e);
        sl2_mesh_destroy(m);
        free(xyz);
    }
    tmesh_free(&base);
    if (!tap_ok(built == NSH, "%d ellipsoid embeddings built", built)) {
        return;
    }
    /* all pairs: exhaustive d_6, d_2 and FBS d_6 */
    static double ex[NSH][NSH], lo[NSH][NSH], fbs[NSH][NSH];
    int order_ok = 1;
    for (int a = 0; a < NSH; a++) {
        for (int b = 0; b < NSH; b++) {
            if (a == b) {
                ex[a][b] = lo[a][b] = fbs[a][b] = 0;
                continue;
            }
            ex[a][b] = shape_dist(c.em[a], c.em[b], DN, DN, SL2_SEARCH_EXHAUSTIVE);
            lo[a][b] = shape_dist(c.em[a], c.em[b], 2, 2, SL2_SEARCH_EXHAUSTIVE);
            fbs[a][b] = shape_dist(c.em[a], c.em[b], DN, 2, SL2_SEARCH_FBS);
            if (!(lo[a][b] <= ex[a][b] * (1 + 1e-12) && ex[a][b] <= fbs[a][b] * (1 + 1e-12))) {
                order_ok = 0;
            }
        }
    }
    tap_ok(order_ok, "d_2 <= d_6 (exhaustive) <= FBS d_6 on all %d ordered pairs", NSH * (NSH - 1));
    const int piv[3] = {0, 5, 9};
    int same_ex = 1, same_fbs = 1;
    size_t comp_ex = 0, comp_fbs = 0, total = 0;
    for (size_t q = 0; q < NSH; q++) {
        /* candidates: every shape but q, indexed 0..NSH-2 */
        double lower[NSH - 1], dq[3], dx[(NSH - 1) * 3];
        for (int p = 0; p < 3; p++) {
            dq[p] = ex[q][piv[p]];
        }
        for (size_t x = 0; x < NSH - 1; x++) {
            size_t cand = x < q ? x : x + 1;
            lower[x] = lo[q][cand];
            for (int p = 0; p < 3; p++) {
                dx[x * 3 + p] = ex[cand][piv[p]];
            }
        }
        sl2_knn_pivot_bounds(NSH - 1, 3, dq, dx, lower);
        for (int mode = 0; mode < 2; mode++) {
            const size_t k = 3;
            c.q = q;
            c.method = mode == 0 ? SL2_SEARCH_EXHAUSTIVE : SL2_SEARCH_FBS;
            c.n0 = mode == 0 ? DN : 2;
            size_t idx[3];
            double val[3];
            sl2_knn_result res;
            sl2_error err;
            sl2_error_clear(&err);
            sl2_status st = sl2_knn_pruned(NSH - 1, lower, k, exact_shape, &c, idx, val, &res, &err);
            /* truth: sort every candidate by the ranked quantity */
            double tr[NSH - 1][2];
            for (size_t x = 0; x < NSH - 1; x++) {
                size_t cand = x < q ? x : x + 1;
                tr[x][0] = mode == 0 ? ex[q][cand] : fbs[q][cand];
                tr[x][1] = (double)x;
            }
            qsort(tr, NSH - 1, sizeof(tr[0]), cmp_pair);
            int same = st == SL2_OK && res.found == k;
            for (size_t j = 0; same && j < k; j++) {
                same = idx[j] == (size_t)tr[j][1] && fabs(val[j] - tr[j][0]) <= 1e-12 * tr[j][0];
            }
            if (mode == 0) {
                same_ex &= same;
                comp_ex += res.computed;
            } else {
                same_fbs &= same;
                comp_fbs += res.computed;
            }
        }
        total += NSH - 1;
    }
    tap_ok(same_ex, "pruned top 3 of exhaustive d_6 = the full ranking, every query");
    tap_ok(same_fbs, "pruned top 3 of FBS d_6 = the full ranking, every query");
    tap_diag("full distances computed: exhaustive %zu of %zu, FBS %zu of %zu", comp_ex, total,
             comp_fbs, total);
    knn_shapes_cut(&c, ex, fbs);
    for (int s = 0; s < NSH; s++) {
        sl2_embed_destroy(c.em[s]);
    }
}

/* Staged search: levels 0 and 1 are the distances in the first 2 and 4
 * coordinates (projection bounds), level 2 the full distance in R^8; some
 * candidates start with their exact value known (as cached distances). */
typedef struct staged_ctx {
    const double *pts;
    const double *q;
    int dim;
} staged_ctx;

static sl2_status
staged_fn(void *user, size_t x, int level, double *v, sl2_error *err)
{
    (void)err;
    staged_ctx *c = user;
    static const int dims[3] = {2, 4, 8};
    *v = edist(c->q, c->pts + x * (size_t)c->dim, dims[level]);
    return SL2_OK;
}

/* n points in dim dimensions around `clusters` centres on a diagonal
 * (coordinates 2.. scaled by tail), plus uniform noise */
static double *
clustered(size_t n, int dim, int clusters, double tail)
{
    double *pts = malloc(n * (size_t)dim * sizeof(double));
    for (size_t i = 0; i < n; i++) {
        double centre = (double)(i % (size_t)clusters);
        for (int c = 0; c < dim; c++) {
            pts[i * (size_t)dim + (size_t)c] = centre * (c < 2 ? 1.0 : tail) + rnd();
        }
    }
    return pts;
}

/* A query in the region of clustered(n, dim, clusters, tail): uniform in
 * [0, clusters) on coordinates 0, 1 and in [0, clusters * tail) on the
 * others. */
static void
clustered_query(double *q, int dim, int clusters, double tail)
{
    for (int c = 0; c < dim; c++) {
        q[c] = rnd() * (double)clusters * (c < 2 ? 1.0 : tail);
    }
}

/* The full ranking of q over pts as (distance, index) pairs, ascending, in
 * truth; with known > 0 the exact values of every known-th candidate are
 * given up front (lower = the value, start = 3 = levels + 1 of the
 * two-level staged searches), else lower = 0, start = 0. */
static void
staged_truth(const double *q, const double *pts, size_t n, int dim, size_t known, double (*truth)[2],
             double *lower, int *start)
{
    for (size_t i = 0; i < n; i++) {
        truth[i][0] = edist(q, pts + i * dim, dim);
        truth[i][1] = (double)i;
        bool k = known > 0 && i % known == 0;
        lower[i] = k ? truth[i][0] : 0.0;
        start[i] = k ? 3 : 0;
    }
    qsort(truth, n, sizeof(*truth), cmp_pair);
}

static void
test_knn_staged(void)
{
    const int dim = 8;
    const size_t n = 1000, nq = 30;
    double *pts = clustered(n, dim, 23, 0.2);
    double *lower = malloc(n * sizeof(double));
    int *start = malloc(n * sizeof(int));
    double (*truth)[2] = malloc(n * sizeof(*truth));
    int all_equal = 1, same_as_pruned = 1, counts_ok = 1;
    size_t exact_calls = 0, bound_calls[2] = {0, 0};
    for (size_t t = 0; t < nq; t++) {
        double q[8];
        clustered_query(q, dim, 23, 0.2);
        /* every 7th query: a few exact values known up front */
        staged_truth(q, pts, n, dim, t % 7 == 3 ? 50 : 0, truth, lower, start);
        size_t k = 1 + t % 9;
        staged_ctx c = {pts, q, dim};
        size_t idx[9], calls[3];
        double val[9];
        sl2_knn_result res;
        sl2_error err;
        sl2_error_clear(&err);
        sl2_status st = sl2_knn_staged(n, 2, lower, start, k, staged_fn, &c, idx, val, calls,
                                       &res, &err);
        if (st != SL2_OK || res.found != k || res.computed != calls[2]) {
            counts_ok = 0;
        }
        for (size_t j = 0; j < k; j++) {
            if (idx[j] != (size_t)truth[j][1] || val[j] != truth[j][0]) {
                all_equal = 0;
            }
        }
        exact_calls += calls[2];
        bound_calls[0] += calls[0];
        bound_calls[1] += calls[1];
        /* the same bounds precomputed, through sl2_knn_pruned */
        for (size_t i = 0; i < n; i++) {
            lower[i] = edist(q, pts + i * dim, 4);
        }
        knn_ctx kc = {pts, q, dim, 0};
        size_t idx2[9];
        double val2[9];
        sl2_knn_result res2;
        if (sl2_knn_pruned(n, lower, k, exact_euclid, &kc, idx2, val2, &res2, &err) != SL2_OK) {
            same_as_pruned = 0;
        }
        for (size_t j = 0; j < k; j++) {
            if (idx2[j] != idx[j] || val2[j] != val[j]) {
                same_as_pruned = 0;
            }
        }
    }
    tap_ok(counts_ok, "staged search succeeded with found = k and computed = level-2 calls");
    tap_ok(all_equal, "staged k-nearest equals the exhaustive top k for %zu queries (k = 1..9)", nq);
    tap_ok(same_as_pruned, "staged k-nearest equals sl2_knn_pruned with the same bounds");
    tap_diag("staged: %.1f%% exact, %.1f%% 4-D bounds, %.1f%% 2-D bounds",
             100.0 * (double)exact_calls / (double)(n * nq),
             100.0 * (double)bound_calls[1] / (double)(n * nq),
             100.0 * (double)bound_calls[0] / (double)(n * nq));
    tap_ok(exact_calls < n * nq / 5 && bound_calls[1] < bound_calls[0],
           "each stage rules candidates out (exact < 20%%, 4-D bounds < 2-D bounds)");

    size_t idx[6];
    double val[6];
    sl2_knn_result res;
    sl2_error err;
    sl2_error_clear(&err);
    tap_ok(sl2_knn_staged(6, 1, NULL, NULL, 2, NULL, NULL, idx, val, NULL, &res, &err) ==
               SL2_EINVAL,
           "no level function: SL2_EINVAL");
    free(pts);
    free(lower);
    free(start);
    free(truth);
}

/* The same with a cutoff: the squared distance is summed coordinate by
 * coordinate; the partial sums of non-negative terms never decrease in
 * floating point, so once sqrt(partial) > cutoff the full value (the same
 * sum, completed) is above the cutoff too: a certified stop. */
static sl2_status
staged_cut_fn(void *user, size_t x, int level, double cutoff, double *v, bool *above, sl2_error *err)
{
    (void)err;
    staged_ctx *c = user;
    static const int dims[3] = {2, 4, 8};
    const double *p = c->pts + x * (size_t)c->dim;
    double s = 0;
    for (int d = 0; d < dims[level]; d++) {
        s += (c->q[d] - p[d]) * (c->q[d] - p[d]);
        if (sqrt(s) > cutoff) {
            *above = true;
            *v = sqrt(s);
            return SL2_OK;
        }
    }
    *v = sqrt(s);
    return SL2_OK;
}

static void
test_knn_staged_cut(void)
{
    const int dim = 8;
    const size_t n = 800, nq = 24;
    double *pts = clustered(n, dim, 17, 0.3);
    double *lower = malloc(n * sizeof(double));
    int *start = malloc(n * sizeof(int));
    double (*truth)[2] = malloc(n * sizeof(*truth));
    int all_equal = 1, counts_ok = 1;
    size_t cut = 0, bcut = 0, computed = 0, plain_computed = 0;
    for (size_t t = 0; t < nq; t++) {
        double q[8];
        clustered_query(q, dim, 17, 0.3);
        staged_truth(q, pts, n, dim, t % 5 == 2 ? 40 : 0, truth, lower, start);
        size_t k = 1 + (t * 5) % 12;
        staged_ctx c = {pts, q, dim};
        size_t idx[12], calls[3];
        double val[12];
        sl2_knn_result res, plain;
        sl2_error err;
        sl2_error_clear(&err);
        sl2_status st = sl2_knn_staged_cut(n, 2, lower, start, k, staged_cut_fn, &c, idx, val, calls, &res, &err);
        if (st != SL2_OK || res.found != k || res.computed != calls[2] || res.cut > res.computed) {
            counts_ok = 0;
        }
        for (size_t j = 0; j < k; j++) {
            if (idx[j] != (size_t)truth[j][1] || val[j] != truth[j][0]) {
                all_equal = 0;
            }
        }
        size_t idx2[12];
        double val2[12];
        if (sl2_knn_staged(n, 2, lower, start, k, staged_fn, &c, idx2, val2, NULL, &plain, &err) != SL2_OK) {
            counts_ok = 0;
        }
        cut += res.cut;
        bcut += res.bounds_cut;
        computed += res.computed;
        plain_computed += plain.computed;
    }
    tap_ok(counts_ok, "staged search with cutoffs succeeded (found = k, computed = level-2 calls >= cut)");
    tap_ok(all_equal, "staged k-nearest with cutoffs equals the exhaustive top k for %zu random queries (k = 1..12)", nq);
    tap_ok(cut > 0 && bcut > 0, "calls ended at the cutoff: %zu of %zu final, %zu bound calls", cut, computed, bcut);
    tap_diag("final-level calls: %zu with cutoffs (%zu of them cut), %zu without", computed, cut, plain_computed);
    free(pts);
    free(lower);
    free(start);
    free(truth);
}

static sl2_status
cut_liar(void *user, size_t x, int level, double cutoff, double *v, bool *above, sl2_error *err)
{
    (void)err;
    (void)cutoff;
    const double *vals = user;
    *v = vals[x];
    *above = level == 1; /* claims "above" at the first exact call, whose cutoff is INFINITY */
    return SL2_OK;
}

static sl2_status
staged_table(void *user, size_t x, int level, double *v, sl2_error *err)
{
    (void)err;
    const double *vals = user;
    *v = level == 0 ? 0.5 * vals[x] : vals[x];
    return SL2_OK;
}

static sl2_status
staged_bad(void *user, size_t x, int level, double *v, sl2_error *err)
{
    (void)err;
    const double *vals = user;
    *v = level == 0 ? 2.0 * vals[x] + 1.0 : vals[x];
    return SL2_OK;
}

static void
test_knn_staged_edges(void)
{
    const double vals[6] = {3, 1, 2, 1, 1, 5};
    size_t idx[6], calls[2];
    double val[6];
    sl2_knn_result res;
    sl2_error err;
    sl2_error_clear(&err);
    /* candidate 3 is known (start 2 = levels + 1) with its exact value */
    double lb[6] = {0, 0, 0, 1, 0, 0};
    int st[6] = {0, 0, 0, 2, 0, 0};
    tap_ok(sl2_knn_staged(6, 1, lb, st, 3, staged_table, (void *)vals, idx, val, calls, &res,
                          &err) == SL2_OK &&
               res.found == 3 && idx[0] == 1 && idx[1] == 3 && idx[2] == 4 && val[2] == 1,
           "ties at the k-th value: lower index first, a known value used as is");
    tap_ok(calls[1] == res.computed && res.computed < 6, "known value and bounds spared %zu calls",
           6 - res.computed);
    tap_ok(sl2_knn_staged(6, 1, NULL, NULL, 9, staged_table, (void *)vals, idx, val, calls, &res,
                          &err) == SL2_OK &&
               res.found == 6 && res.computed == 6 && idx[5] == 5,
           "k > count: all candidates, sorted");
    sl2_error_clear(&err);
    tap_ok(sl2_knn_staged(6, 1, NULL, NULL, 2, staged_bad, (void *)vals, idx, val, NULL, &res,
                          &err) == SL2_EINVAL &&
               strstr(err.message, "below its lower bound") != NULL,
           "a bound above the value is reported (SL2_EINVAL), not returned");
    sl2_error_clear(&err);
    int badst[6] = {0, 0, 7, 0, 0, 0};
    tap_ok(sl2_knn_staged(6, 1, NULL, badst, 2, staged_table, (void *)vals, idx, val, NULL, &res,
                          &err) == SL2_EINVAL,
           "a start level out of range: SL2_EINVAL");
    sl2_error_clear(&err);
    tap_ok(sl2_knn_staged(6, 0, NULL, NULL, 1, staged_table, (void *)vals, idx, val, NULL, &res,
                          &err) == SL2_OK &&
               res.computed == 6 && idx[0] == 1,
           "levels = 0: every value computed");
    sl2_error_clear(&err);
    tap_ok(sl2_knn_staged(6, 1, NULL, NULL, 0, staged_table, (void *)vals, idx, val, NULL, &res,
                          &err) == SL2_EINVAL,
           "k = 0: SL2_EINVAL");
    sl2_error_clear(&err);
    tap_ok(sl2_knn_staged_cut(6, 1, NULL, NULL, 2, cut_liar, (void *)vals, idx, val, NULL, &res, &err) ==
                   SL2_EINVAL &&
               strstr(err.message, "not above it") != NULL,
           "an above-cutoff answer whose bound is not above the cutoff: SL2_EINVAL (%s)", err.message);
    sl2_error_clear(&err);
    tap_ok(sl2_knn_staged_cut(6, 1, NULL, NULL, 2, NULL, NULL, idx, val, NULL, &res, &err) == SL2_EINVAL,
           "staged cut search without a level function: SL2_EINVAL");
}

int
main(void)
{
    test_mds_planar();
    test_mds_space();
    test_mds_errors();
    test_evaluate_hand();
    test_evaluate_errors();
    test_shapedna();
    test_knn_random();
    test_knn_edges();
    test_knn_shapes();
    test_knn_staged();
    test_knn_staged_cut();
    test_knn_staged_edges();
    return tap_done();
}
