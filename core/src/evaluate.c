/* core/src/evaluate.c: map quality by the protocol of Kim, Lipman and
 * Funkhouser, "Blended intrinsic maps" (SIGGRAPH 2011): the geodesic
 * distance on the target between the mapped and the true point, divided by
 * sqrt(target area), summarised as the fraction of points within each
 * threshold 0, 0.01, ..., 0.25 and the mean.
 *
 * One heat-method factorisation of the target serves every distance field;
 * a field is computed per distinct true target vertex (truth and symmetric
 * truth together), in blocks of columns, optionally over threads (each
 * thread owns whole groups of sources, so no two threads write one entry
 * and the result does not depend on the thread count).
 */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/surface.h"
#include "surf_int.h"

static int
cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static void
summarise_one(size_t n, const double *e, double *curve, double *mean, double *median, double *mx,
              size_t *pairs)
{
    size_t m = 0;
    double sum = 0, big = 0;
    size_t cnt[SL2_EVAL_STEPS] = {0};
    double *s = sl2i_malloc_array(n ? n : 1, sizeof(double));
    for (size_t i = 0; i < n; i++) {
        if (e[i] < 0) {
            continue;
        }
        if (s) {
            s[m] = e[i];
        }
        m++;
        sum += e[i];
        big = fmax(big, e[i]);
        for (int k = 0; k < SL2_EVAL_STEPS; k++) {
            /* 1e-12: an error that is 0.01 k up to rounding counts as within it */
            if (e[i] <= 0.01 * k + 1e-12) {
                cnt[k]++;
            }
        }
    }
    *pairs = m;
    *mean = m ? sum / (double)m : -1;
    *mx = m ? big : -1;
    *median = -1;
    if (s && m) {
        qsort(s, m, sizeof(double), cmp_double);
        *median = (m % 2) ? s[m / 2] : 0.5 * (s[m / 2 - 1] + s[m / 2]);
    }
    sl2i_free(s);
    for (int k = 0; k < SL2_EVAL_STEPS; k++) {
        curve[k] = m ? (double)cnt[k] / (double)m : 0;
    }
}

void
sl2_map_eval_summarise(size_t n, const double *e, const double *e_sym, sl2_map_eval *res)
{
    size_t pairs = 0, ps = 0;
    summarise_one(n, e, res->curve, &res->mean, &res->median, &res->max, &pairs);
    res->pairs = pairs;
    if (e_sym) {
        summarise_one(n, e_sym, res->curve_sym, &res->mean_sym, &res->median_sym, &res->max_sym,
                      &ps);
    } else {
        res->mean_sym = res->median_sym = res->max_sym = -1;
        for (int k = 0; k < SL2_EVAL_STEPS; k++) {
            res->curve_sym[k] = 0;
        }
    }
}

typedef struct {
    const sl2_geodesic *g;
    const sl2i_fem *f;
    size_t nu;           /* distinct true vertices */
    const int32_t *uv;   /* nu vertices */
    const int64_t *gptr; /* nu+1: group of (source, which) pairs per vertex */
    const int64_t *gent; /* entries: 2*s + which (0 truth, 1 symmetric) */
    const int32_t *mapped, *mapped_tri;
    const double *mapped_bary;
    double norm;         /* 1/sqrt(area) */
    double *e[2];
    int tid, nthreads;
    sl2_status st;
    sl2_error err;
} job;

#define EVAL_BLOCK 32

static void *
run(void *arg)
{
    job *J = arg;
    size_t n = J->f->nv;
    double *d = sl2i_malloc_array(n * EVAL_BLOCK, sizeof(double));
    if (!d) {
        J->st = SL2_ENOMEM_ERR(&J->err, "geodesic distance fields");
        return NULL;
    }
    size_t nblocks = (J->nu + EVAL_BLOCK - 1) / EVAL_BLOCK;
    for (size_t b = (size_t)J->tid; b < nblocks; b += (size_t)J->nthreads) {
        size_t j0 = b * EVAL_BLOCK, c = J->nu - j0 < EVAL_BLOCK ? J->nu - j0 : EVAL_BLOCK;
        J->st = sl2_geodesic_distance_each(J->g, c, J->uv + j0, d, &J->err);
        if (J->st != SL2_OK) {
            break;
        }
        for (size_t j = 0; j < c; j++) {
            const double *dj = d + j * n;
            for (int64_t q = J->gptr[j0 + j]; q < J->gptr[j0 + j + 1]; q++) {
                size_t s = (size_t)(J->gent[q] >> 1);
                int which = (int)(J->gent[q] & 1);
                double v;
                if (J->mapped_tri) {
                    const int32_t *t = J->f->tri + 3 * (size_t)J->mapped_tri[s];
                    const double *w = J->mapped_bary + 3 * s;
                    v = w[0] * dj[t[0]] + w[1] * dj[t[1]] + w[2] * dj[t[2]];
                } else {
                    v = dj[J->mapped[s]];
                }
                J->e[which][s] = fmax(v, 0.0) * J->norm; /* heat-method fields dip ~1e-3 below 0 */
            }
        }
    }
    sl2i_free(d);
    return NULL;
}

static sl2_status
bad_index(sl2_error *err, const char *what, size_t s, long v, size_t lim, const char *unit)
{
    char w[48];
    snprintf(w, sizeof(w), "source vertex %zu", s);
    return SL2_ERR(err, SL2_EINVAL, w,
                   "source vertex %zu has %s %ld but the target has %zu %s; are the map, the "
                   "truth and the target from the same files?",
                   s, what, v, lim, unit);
}

sl2_status
sl2_map_evaluate(const sl2_geodesic *g, double area, size_t n_src, const int32_t *mapped,
                 const int32_t *mapped_tri, const double *mapped_bary, const int32_t *truth,
                 const int32_t *sym_truth, int threads, sl2_map_eval *res, double *errors,
                 double *errors_sym, sl2_error *err)
{
    const sl2i_fem *f = sl2i_geodesic_fem(g);
    size_t n = f->nv;
    memset(res, 0, sizeof(*res));
    if (!(area > 0) || !isfinite(area)) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "target area %g is not a positive number", area);
    }
    size_t npairs = 0;
    for (size_t s = 0; s < n_src; s++) {
        if (mapped_tri) {
            if (mapped_tri[s] < 0 || (size_t)mapped_tri[s] >= f->nf) {
                return bad_index(err, "mapped triangle", s, (long)mapped_tri[s], f->nf, "triangles");
            }
        } else if (mapped[s] < 0 || (size_t)mapped[s] >= n) {
            return bad_index(err, "mapped vertex", s, (long)mapped[s], n, "vertices");
        }
        if (truth[s] >= 0 && (size_t)truth[s] >= n) {
            return bad_index(err, "true vertex", s, (long)truth[s], n, "vertices");
        }
        if (sym_truth && sym_truth[s] >= 0 && (size_t)sym_truth[s] >= n) {
            return bad_index(err, "symmetric true vertex", s, (long)sym_truth[s], n, "vertices");
        }
        npairs += truth[s] >= 0;
    }
    if (npairs == 0) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "no source vertex has a known true target vertex; nothing to evaluate");
    }
    /* group (source, which) by true vertex: counting sort */
    int64_t *cnt = sl2i_calloc(n + 1, sizeof(int64_t));
    int64_t *gent = sl2i_malloc_array(2 * n_src + 1, sizeof(int64_t));
    int32_t *uv = sl2i_malloc_array(n, sizeof(int32_t));
    int64_t *gptr = sl2i_malloc_array(n + 1, sizeof(int64_t));
    double *own[2] = {NULL, NULL};
    double *e[2] = {errors, errors_sym};
    for (int w = 0; w < 2; w++) {
        if (!e[w]) {
            e[w] = own[w] = sl2i_malloc_array(n_src ? n_src : 1, sizeof(double));
        }
    }
    job *jobs = NULL;
    pthread_t *tids = NULL;
    sl2_status st = SL2_OK;
    if (!cnt || !gent || !uv || !gptr || !e[0] || !e[1]) {
        st = SL2_ENOMEM_ERR(err, "the map evaluation");
        goto done;
    }
    for (size_t s = 0; s < n_src; s++) {
        e[0][s] = e[1][s] = -1;
        if (truth[s] < 0) {
            continue;
        }
        cnt[truth[s] + 1]++;
        if (sym_truth && sym_truth[s] >= 0) {
            cnt[sym_truth[s] + 1]++;
        }
    }
    size_t nu = 0;
    gptr[0] = 0;
    for (size_t v = 0; v < n; v++) {
        if (cnt[v + 1] > 0) {
            uv[nu] = (int32_t)v;
            gptr[nu + 1] = gptr[nu] + cnt[v + 1];
            cnt[v + 1] = (int64_t)nu++; /* reuse: group index of v */
        } else {
            cnt[v + 1] = -1;
        }
    }
    {
        int64_t *fill = cnt; /* fill[0..nu) positions: reuse the start of gptr copy */
        int64_t *pos = sl2i_malloc_array(nu + 1, sizeof(int64_t));
        if (!pos) {
            st = SL2_ENOMEM_ERR(err, "the map evaluation");
            goto done;
        }
        memcpy(pos, gptr, (nu + 1) * sizeof(int64_t));
        for (size_t s = 0; s < n_src; s++) {
            if (truth[s] < 0) {
                continue;
            }
            gent[pos[fill[truth[s] + 1]]++] = (int64_t)(2 * s);
            if (sym_truth && sym_truth[s] >= 0) {
                gent[pos[fill[sym_truth[s] + 1]]++] = (int64_t)(2 * s + 1);
            }
        }
        sl2i_free(pos);
    }
    int nt = threads < 1 ? 1 : threads > 64 ? 64 : threads;
    jobs = sl2i_calloc((size_t)nt, sizeof(job));
    tids = sl2i_calloc((size_t)nt, sizeof(pthread_t));
    if (!jobs || !tids) {
        st = SL2_ENOMEM_ERR(err, "the map evaluation threads");
        goto done;
    }
    for (int t = 0; t < nt; t++) {
        job *J = jobs + t;
        J->g = g;
        J->f = f;
        J->nu = nu;
        J->uv = uv;
        J->gptr = gptr;
        J->gent = gent;
        J->mapped = mapped;
        J->mapped_tri = mapped_tri;
        J->mapped_bary = mapped_bary;
        J->norm = 1.0 / sqrt(area);
        J->e[0] = e[0];
        J->e[1] = e[1];
        J->tid = t;
        J->nthreads = nt;
        sl2_error_clear(&J->err);
    }
    int started = 0;
    for (int t = 1; t < nt; t++) {
        if (pthread_create(&tids[t], NULL, run, jobs + t) != 0) {
            break;
        }
        started = t;
    }
    run(jobs);
    for (int t = 1; t <= started; t++) {
        pthread_join(tids[t], NULL);
    }
    for (int t = started + 1; t < nt; t++) { /* a thread that did not start: run it here */
        run(jobs + t);
    }
    for (int t = 0; t < nt; t++) {
        if (jobs[t].st != SL2_OK) {
            st = jobs[t].st;
            if (err && err->code == SL2_OK) {
                *err = jobs[t].err;
            }
            goto done;
        }
    }
    if (sym_truth) {
        for (size_t s = 0; s < n_src; s++) {
            if (e[0][s] >= 0 && e[1][s] >= 0) {
                e[1][s] = fmin(e[0][s], e[1][s]);
            } else {
                e[1][s] = e[0][s];
            }
        }
    }
    sl2_map_eval_summarise(n_src, e[0], sym_truth ? e[1] : NULL, res);
    res->sqrt_area = sqrt(area);
done:
    sl2i_free(jobs);
    sl2i_free(tids);
    sl2i_free(own[0]);
    sl2i_free(own[1]);
    sl2i_free(cnt);
    sl2i_free(gent);
    sl2i_free(uv);
    sl2i_free(gptr);
    return st;
}
