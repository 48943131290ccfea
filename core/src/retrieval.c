/* core/src/retrieval.c: classical MDS, retrieval metrics, ShapeDNA and
 * exact k-nearest search with lower-bound pruning (see sl2/retrieval.h). */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <lapacke.h>

#include "sl2/retrieval.h"
#include "util.h"

/* ------------------------------------------------------------ checks */

/* Relative tolerance for symmetry: both triangles come from the same
 * computation, so anything beyond rounding is a real asymmetry. */
#define SYM_RTOL 1e-9

sl2_status
sl2_distance_matrix_check(size_t count, const double *d, sl2_error *err)
{
    if (count == 0 || !d) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "the distance matrix is empty; give at least one shape");
    }
    for (size_t i = 0; i < count; i++) {
        for (size_t j = 0; j < count; j++) {
            double v = d[i * count + j];
            char where[64];
            snprintf(where, sizeof(where), "entry (%zu,%zu)", i, j);
            if (!isfinite(v) || v < 0) {
                return SL2_ERR(err, SL2_EINVAL, where,
                               "distance matrix entry (%zu,%zu) is %g but distances must be finite and >= 0",
                               i, j, v);
            }
            if (i == j && v != 0) {
                return SL2_ERR(err, SL2_EINVAL, where,
                               "distance matrix diagonal entry (%zu,%zu) is %g but must be 0", i, j,
                               v);
            }
            if (j > i) {
                double w = d[j * count + i];
                if (isfinite(w) && fabs(v - w) > SYM_RTOL * fmax(1.0, fmax(v, w))) {
                    return SL2_ERR(err, SL2_EINVAL, where,
                                   "distance matrix is not symmetric: entry (%zu,%zu) is %.17g but (%zu,%zu) is %.17g",
                                   i, j, v, j, i, w);
                }
            }
        }
    }
    return SL2_OK;
}

/* ------------------------------------------------------------ MDS */

sl2_status
sl2_mds(size_t count, const double *d, int dims, double *coords, double *eigenvalues,
        sl2_error *err)
{
    sl2_status st = sl2_distance_matrix_check(count, d, err);
    if (st != SL2_OK) {
        return st;
    }
    if (dims < 1 || (size_t)dims > count || !coords) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "MDS into %d dimensions of %zu shapes is impossible; use 1 <= dims <= %zu",
                       dims, count, count);
    }
    if (count > (size_t)INT32_MAX) {
        return SL2_ERR(err, SL2_ELIMIT, NULL, "MDS of %zu shapes exceeds LAPACK's index range",
                       count);
    }
    size_t nn;
    if (sl2i_mul_overflow(count, count, &nn)) {
        return SL2_ERR(err, SL2_ELIMIT, NULL, "MDS of %zu shapes is too large", count);
    }
    size_t k = (size_t)dims;
    double *b = sl2i_malloc_array(nn, sizeof(double));
    double *mean = sl2i_malloc_array(count, sizeof(double));
    double *w = sl2i_malloc_array(count, sizeof(double));
    double *z = sl2i_malloc_array(count * k, sizeof(double));
    lapack_int *isuppz = sl2i_malloc_array(2 * k, sizeof(lapack_int));
    if (!b || !mean || !w || !z || !isuppz) {
        st = SL2_ENOMEM_ERR(err, "the MDS work arrays");
        goto done;
    }
    /* S = symmetric part of D, squared; double centring subtracts row and
     * column means and adds the grand mean. */
    double grand = 0;
    for (size_t i = 0; i < count; i++) {
        double s = 0;
        for (size_t j = 0; j < count; j++) {
            double v = 0.5 * (d[i * count + j] + d[j * count + i]);
            b[i * count + j] = v * v;
            s += v * v;
        }
        mean[i] = s / (double)count;
        grand += s;
    }
    grand /= (double)nn;
    for (size_t i = 0; i < count; i++) {
        for (size_t j = 0; j < count; j++) {
            b[i * count + j] = -0.5 * (b[i * count + j] - mean[i] - mean[j] + grand);
        }
    }
    /* ||B||_F bounds |lambda| for every eigenvalue, so count eps ||B||_F
     * bounds dsyevr's rounding: an eigenvalue below it is 0 (a Euclidean
     * matrix of lower rank), whose axis would be noise of size
     * sqrt(rounding) (2.5e-8 on 7 points in R^3 asked for 7 axes). */
    double amax = 0.0, fro = 0.0;
    for (size_t i = 0; i < nn; i++) {
        amax = fabs(b[i]) > amax ? fabs(b[i]) : amax;
    }
    for (size_t i = 0; amax > 0.0 && i < nn; i++) {
        double x = b[i] / amax; /* scaled: distances of 1e80 square to 1e160 */
        fro += x * x;
    }
    const double lam_tol = (double)count * DBL_EPSILON * amax * sqrt(fro);
    /* The dims largest eigenpairs: indices count-dims+1 .. count (1-based,
     * ascending order). */
    lapack_int n = (lapack_int)count, m = 0;
    lapack_int il = n - (lapack_int)k + 1, iu = n;
    lapack_int info = LAPACKE_dsyevr(LAPACK_ROW_MAJOR, 'V', 'I', 'U', n, b, n, 0.0, 0.0, il, iu,
                                     0.0, &m, w, z, (lapack_int)k, isuppz);
    if (info != 0 || m != (lapack_int)k) {
        st = SL2_ERR(err, SL2_ENUMERIC, NULL,
                     "LAPACK dsyevr failed on the %zu x %zu MDS matrix (info %d, %d of %zu eigenpairs); check the distances for huge or inconsistent values",
                     count, count, (int)info, (int)m, k);
        goto done;
    }
    /* z is count x k row-major, column c holds eigenvalue w[c] (ascending):
     * axis a (descending) is column k-1-a. */
    for (size_t a = 0; a < k; a++) {
        size_t c = k - 1 - a;
        double lam = w[c];
        double s = lam > lam_tol ? sqrt(lam) : 0.0;
        size_t best = 0;
        for (size_t i = 1; i < count; i++) {
            if (fabs(z[i * k + c]) > fabs(z[best * k + c])) {
                best = i;
            }
        }
        double sign = z[best * k + c] < 0 ? -1.0 : 1.0;
        for (size_t i = 0; i < count; i++) {
            double x = sign * s * z[i * k + c];
            coords[i * k + a] = x != 0.0 ? x : 0.0; /* no -0 in the output */
        }
        if (eigenvalues) {
            eigenvalues[a] = lam;
        }
    }
done:
    sl2i_free(b);
    sl2i_free(mean);
    sl2i_free(w);
    sl2i_free(z);
    sl2i_free(isuppz);
    return st;
}

/* ------------------------------------------------------------ evaluation */

typedef struct ranked {
    double d;
    size_t i;
} ranked;

static int
ranked_cmp(const void *pa, const void *pb)
{
    const ranked *a = pa, *b = pb;
    if (a->d < b->d) {
        return -1;
    }
    if (a->d > b->d) {
        return 1;
    }
    return (a->i > b->i) - (a->i < b->i);
}

sl2_status
sl2_evaluate(size_t count, const double *d, const int32_t *labels, size_t classes, sl2_eval *out,
             int32_t *predicted, size_t *confusion, sl2_error *err)
{
    if (count < 2) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "retrieval evaluation needs at least 2 shapes but got %zu", count);
    }
    sl2_status st = sl2_distance_matrix_check(count, d, err);
    if (st != SL2_OK) {
        return st;
    }
    if (!labels || !out || classes == 0) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "retrieval evaluation needs a label per shape and at least one class");
    }
    for (size_t i = 0; i < count; i++) {
        if (labels[i] < 0 || (size_t)labels[i] >= classes) {
            char where[48];
            snprintf(where, sizeof(where), "shape %zu", i);
            return SL2_ERR(err, SL2_EINVAL, where,
                           "shape %zu has label %d but labels must be in 0..%zu", i,
                           (int)labels[i], classes - 1);
        }
    }
    size_t *size = sl2i_calloc(classes, sizeof(size_t));
    ranked *r = sl2i_malloc_array(count - 1, sizeof(ranked));
    if (!size || !r) {
        sl2i_free(size);
        sl2i_free(r);
        return SL2_ENOMEM_ERR(err, "the evaluation work arrays");
    }
    if (confusion) {
        memset(confusion, 0, classes * classes * sizeof(size_t));
    }
    for (size_t i = 0; i < count; i++) {
        size[labels[i]]++;
    }
    memset(out, 0, sizeof(*out));
    out->count = count;
    out->classes = classes;
    double nn = 0, ft = 0, stier = 0, ap_sum = 0;
    for (size_t q = 0; q < count; q++) {
        size_t m = 0;
        for (size_t j = 0; j < count; j++) {
            if (j != q) {
                r[m].d = 0.5 * (d[q * count + j] + d[j * count + q]);
                r[m].i = j;
                m++;
            }
        }
        qsort(r, m, sizeof(ranked), ranked_cmp);
        int32_t lq = labels[q];
        int32_t pred = labels[r[0].i];
        if (predicted) {
            predicted[q] = pred;
        }
        if (confusion) {
            confusion[(size_t)lq * classes + (size_t)pred]++;
        }
        if (pred == lq) {
            out->correct++;
        }
        size_t rel = size[lq] - 1;
        if (rel == 0) {
            continue;
        }
        out->queries++;
        nn += pred == lq ? 1.0 : 0.0;
        size_t hits = 0, hits1 = 0, hits2 = 0;
        double ap = 0;
        for (size_t t = 0; t < m; t++) {
            if (labels[r[t].i] == lq) {
                hits++;
                ap += (double)hits / (double)(t + 1);
                if (t < rel) {
                    hits1++;
                }
                if (t < 2 * rel) {
                    hits2++;
                }
            }
        }
        ft += (double)hits1 / (double)rel;
        stier += (double)hits2 / (double)rel;
        ap_sum += ap / (double)rel;
    }
    out->accuracy = (double)out->correct / (double)count;
    if (out->queries > 0) {
        double nq = (double)out->queries;
        out->nearest_neighbor = nn / nq;
        out->first_tier = ft / nq;
        out->second_tier = stier / nq;
        out->mean_ap = ap_sum / nq;
    } else {
        out->nearest_neighbor = out->first_tier = out->second_tier = out->mean_ap = NAN;
    }
    sl2i_free(size);
    sl2i_free(r);
    return SL2_OK;
}

/* ------------------------------------------------------------ ShapeDNA */

double
sl2_shapedna_distance(const double *a, const double *b, int m, sl2_shapedna_weight w)
{
    if (!a || !b || m < 1) {
        return NAN;
    }
    double s = 0;
    for (int i = 0; i < m; i++) {
        double t = a[i] - b[i];
        if (w == SL2_SHAPEDNA_INVERSE) {
            t /= (double)(i + 1);
        }
        s += t * t;
    }
    return sqrt(s);
}

/* ------------------------------------------------------------ k-nearest */

/* Tolerance for "a computed value is below its bound": bounds computed by a
 * different code path (d_m, pivots) may differ from the truth by rounding,
 * up to BOUND_RTOL times the larger of 1 and the value. */
#define BOUND_RTOL 1e-9

/* (d, i) < (e, j) lexicographically */
static bool
before(double d, size_t i, double e, size_t j)
{
    return d < e || (d == e && i < j);
}

sl2_status
sl2_knn_pruned(size_t count, const double *lower, size_t k, sl2_knn_exact_fn exact, void *user,
               size_t *index, double *value, sl2_knn_result *res, sl2_error *err)
{
    if (res) {
        memset(res, 0, sizeof(*res));
    }
    if (k < 1 || !exact || !index || !value) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "k-nearest search needs k >= 1 (got %zu), an exact function and output arrays",
                       k);
    }
    if (count == 0) {
        return SL2_OK;
    }
    ranked *order = sl2i_malloc_array(count, sizeof(ranked));
    if (!order) {
        return SL2_ENOMEM_ERR(err, "the k-nearest candidate order");
    }
    for (size_t x = 0; x < count; x++) {
        double lb = lower ? lower[x] : 0.0;
        order[x].d = (isnan(lb) || lb < 0) ? 0.0 : lb;
        order[x].i = x;
    }
    qsort(order, count, sizeof(ranked), ranked_cmp);
    size_t found = 0, computed = 0;
    sl2_status st = SL2_OK;
    for (size_t t = 0; t < count; t++) {
        double lb = order[t].d;
        size_t x = order[t].i;
        /* Every later candidate y has lb_y >= lb and f(y) >= lb_y less the
         * rounding a valid bound may carry (the allowance the check below
         * enforces), so once lb exceeds the k-th best by more than that,
         * none can enter. (Stopping at lb > the k-th best, without the
         * allowance, returned a wrong top k for bounds the check accepts:
         * values 0.1 + 3e-10 and 0.1, bounds 0 and 0.1 + 5e-10.) */
        if (found == k && lb > value[k - 1] + BOUND_RTOL * fmax(1.0, fabs(value[k - 1]))) {
            break;
        }
        double v = NAN;
        st = exact(user, x, &v, err);
        computed++;
        if (st != SL2_OK) {
            break;
        }
        if (isnan(v)) {
            st = SL2_ERR(err, SL2_ENUMERIC, NULL,
                         "the distance to candidate %zu is not a number", x);
            break;
        }
        if (v < lb - BOUND_RTOL * fmax(1.0, fabs(lb))) {
            st = SL2_ERR(err, SL2_EINVAL, NULL,
                         "candidate %zu has distance %.17g below its lower bound %.17g, so the bounds are not valid for this distance (see sl2/retrieval.h)",
                         x, v, lb);
            break;
        }
        /* insert (v, x) into the sorted top list */
        if (found < k || before(v, x, value[found - 1], index[found - 1])) {
            size_t p = found < k ? found++ : k - 1;
            while (p > 0 && before(v, x, value[p - 1], index[p - 1])) {
                value[p] = value[p - 1];
                index[p] = index[p - 1];
                p--;
            }
            value[p] = v;
            index[p] = x;
        }
    }
    sl2i_free(order);
    if (res) {
        res->found = st == SL2_OK ? found : 0;
        res->computed = computed;
    }
    return st;
}

void
sl2_knn_pivot_bounds(size_t count, size_t npivots, const double *dq, const double *dx,
                     double *lower)
{
    for (size_t x = 0; x < count; x++) {
        double lb = lower[x];
        for (size_t p = 0; p < npivots; p++) {
            double a = dq[p], b = dx[x * npivots + p];
            if (isfinite(a) && isfinite(b)) {
                double t = fabs(a - b);
                if (t > lb || isnan(lb)) {
                    lb = t;
                }
            }
        }
        lower[x] = lb;
    }
}

/* ------------------------------------------------------------ staged k-nearest */

/* binary min-heap of (bound, index) */
static void
heap_push(ranked *h, size_t *n, ranked e)
{
    size_t c = (*n)++;
    while (c > 0) {
        size_t p = (c - 1) / 2;
        if (!before(e.d, e.i, h[p].d, h[p].i)) {
            break;
        }
        h[c] = h[p];
        c = p;
    }
    h[c] = e;
}

static ranked
heap_pop(ranked *h, size_t *n)
{
    ranked top = h[0], last = h[--(*n)];
    size_t c = 0;
    for (;;) {
        size_t l = 2 * c + 1, m = c;
        ranked best = last;
        if (l < *n && before(h[l].d, h[l].i, best.d, best.i)) {
            m = l;
            best = h[l];
        }
        if (l + 1 < *n && before(h[l + 1].d, h[l + 1].i, best.d, best.i)) {
            m = l + 1;
        }
        if (m == c) {
            break;
        }
        h[c] = h[m];
        c = m;
    }
    if (*n > 0) {
        h[c] = last;
    }
    return top;
}

/* insert (v, x) into the ascending top list index/value of found <= k */
static void
top_insert(size_t k, size_t *found, size_t *index, double *value, double v, size_t x)
{
    if (*found == k && !before(v, x, value[k - 1], index[k - 1])) {
        return;
    }
    size_t p = *found < k ? (*found)++ : k - 1;
    while (p > 0 && before(v, x, value[p - 1], index[p - 1])) {
        value[p] = value[p - 1];
        index[p] = index[p - 1];
        p--;
    }
    value[p] = v;
    index[p] = x;
}

/* The staged search with either kind of level function (exactly one set). */
static sl2_status
staged(size_t count, int levels, const double *lower, const int *start, size_t k, sl2_knn_level_fn fn,
       sl2_knn_cut_fn cfn, void *user, size_t *index, double *value, size_t *calls, sl2_knn_result *res,
       sl2_error *err)
{
    if (res) {
        memset(res, 0, sizeof(*res));
    }
    if (k < 1 || levels < 0 || (!fn && !cfn) || !index || !value) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "staged k-nearest search needs k >= 1 (got %zu), levels >= 0 (got %d), a level function and output arrays",
                       k, levels);
    }
    if (calls) {
        memset(calls, 0, ((size_t)levels + 1) * sizeof(size_t));
    }
    if (count == 0) {
        return SL2_OK;
    }
    ranked *heap = sl2i_malloc_array(count, sizeof(ranked));
    int *level = sl2i_malloc_array(count, sizeof(int));
    if (!heap || !level) {
        sl2i_free(heap);
        sl2i_free(level);
        return SL2_ENOMEM_ERR(err, "the staged k-nearest candidate heap");
    }
    size_t found = 0, nh = 0, computed = 0, cut = 0, bounds_cut = 0;
    sl2_status st = SL2_OK;
    for (size_t x = 0; x < count && st == SL2_OK; x++) {
        double lb = lower ? lower[x] : 0.0;
        lb = (isnan(lb) || lb < 0) ? 0.0 : lb;
        level[x] = start ? start[x] : 0;
        if (level[x] < 0 || level[x] > levels + 1) {
            st = SL2_ERR(err, SL2_EINVAL, NULL,
                         "candidate %zu starts at level %d but levels run from 0 to %d (%d: value known)",
                         x, level[x], levels, levels + 1);
        } else if (level[x] == levels + 1) {
            top_insert(k, &found, index, value, lb, x);
        } else {
            heap_push(heap, &nh, (ranked){lb, x});
        }
    }
    while (st == SL2_OK && nh > 0) {
        ranked c = heap_pop(heap, &nh);
        /* every candidate left has a bound >= c.d; once that exceeds the
         * k-th best beyond rounding, none can enter the top k */
        if (found == k && c.d > value[k - 1] + BOUND_RTOL * fmax(1.0, fabs(value[k - 1]))) {
            break;
        }
        int lv = level[c.i];
        double v = NAN;
        bool above = false;
        /* f(x) > the k-th best value rules x out for good: that value only
         * decreases (ties need f(x) == it, which `above` excludes) */
        double cutoff = found == k ? value[k - 1] : INFINITY;
        st = cfn ? cfn(user, c.i, lv, cutoff, &v, &above, err) : fn(user, c.i, lv, &v, err);
        if (calls) {
            calls[lv]++;
        }
        if (lv == levels) {
            computed++;
        }
        if (st != SL2_OK) {
            break;
        }
        if (above) {
            if (!(v > cutoff)) {
                st = SL2_ERR(err, SL2_EINVAL, NULL,
                             "candidate %zu at level %d was reported above the cutoff %.17g with the bound %.17g, which is not above it; a level function must return a bound > cutoff",
                             c.i, lv, cutoff, v);
                break;
            }
            if (lv == levels) {
                cut++;
            } else {
                bounds_cut++;
            }
            continue; /* dropped, as if f had been computed */
        }
        if (lv < levels) {
            level[c.i] = lv + 1;
            if (v > c.d) { /* NaN: no information */
                c.d = v;
            }
            heap_push(heap, &nh, c);
            continue;
        }
        if (isnan(v)) {
            st = SL2_ERR(err, SL2_ENUMERIC, NULL, "the distance to candidate %zu is not a number",
                         c.i);
            break;
        }
        if (v < c.d - BOUND_RTOL * fmax(1.0, fabs(c.d))) {
            st = SL2_ERR(err, SL2_EINVAL, NULL,
                         "candidate %zu has distance %.17g below its lower bound %.17g, so the bounds are not valid for this distance (see sl2/retrieval.h)",
                         c.i, v, c.d);
            break;
        }
        top_insert(k, &found, index, value, v, c.i);
    }
    sl2i_free(heap);
    sl2i_free(level);
    if (res) {
        res->found = st == SL2_OK ? found : 0;
        res->computed = computed;
        res->cut = cut;
        res->bounds_cut = bounds_cut;
    }
    return st;
}

sl2_status
sl2_knn_staged(size_t count, int levels, const double *lower, const int *start, size_t k,
               sl2_knn_level_fn fn, void *user, size_t *index, double *value, size_t *calls,
               sl2_knn_result *res, sl2_error *err)
{
    return staged(count, levels, lower, start, k, fn, NULL, user, index, value, calls, res, err);
}

sl2_status
sl2_knn_staged_cut(size_t count, int levels, const double *lower, const int *start, size_t k,
                   sl2_knn_cut_fn fn, void *user, size_t *index, double *value, size_t *calls,
                   sl2_knn_result *res, sl2_error *err)
{
    return staged(count, levels, lower, start, k, NULL, fn, user, index, value, calls, res, err);
}
