/* core/src/match.c: the spectral l2-distance d_n (eqs. 3.2-3.6), the sign
 * search (exhaustive and frequency band-wise) and direct surface maps.
 *
 * Notation: a = M (N vertices, weights A_i, embedding w_i), b = M~. For a
 * sign vector gamma (bit k set: coordinate k of b negated) and m <= n
 * leading coordinates,
 *   ab(gamma) = sum_i A_i  dist(S w_i,  b)     S = diag(gamma)
 *   ba(gamma) = sum_j A~_j dist(S w~_j, a)
 * (a reflection is an isometry, so |w_i - S y| = |S w_i - y|): the sign
 * flips are applied to the query points, and each surface needs one
 * unflipped hierarchy per dimension m, whatever gamma is.
 *
 * Exactness. Every distance is the brute-force minimum (bvh_int.h) and a
 * sign vector's value is the sum of its per-vertex terms in vertex order,
 * computed once all terms are stored; so a value never depends on threads,
 * hints or bounds. Bounds only decide whether a sign vector is finished:
 * it is abandoned only when a certified lower bound of one of its
 * directed means exceeds the best complete value by a safety margin far
 * above rounding, i.e. when it provably cannot win or tie. Ties go to the
 * lowest sign vector. Lower bounds per query vertex i (all >= 0):
 *  - floor_i: in band p of FBS every candidate shares the signs of the
 *    first m' coordinates with the previous band's winner, whose distance
 *    in m' dimensions is a lower bound (projection shrinks distances);
 *  - ref_i - 2 |w_i restricted to the coordinates where gamma and the
 *    reference (best complete) sign vector differ|: the distance function
 *    is 1-Lipschitz and the two flipped query points are that far apart;
 *  - while a sign vector is evaluated, the running value (computed terms
 *    plus lower bounds of the rest) is a lower bound, and each query is
 *    given the remaining budget as a distance bound, so a far query stops
 *    as soon as the hierarchy proves it exceeds the budget.
 * Statistics (pruned) may vary with the thread count; results do not.
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "sl2/match.h"
#include "bvh_int.h"
#include "embed_int.h"
#include "util.h"

#define CHUNK 64           /* query vertices per work item */
#define MAX_EXHAUSTIVE 32  /* 2^32 sign vectors is the practical end of exhaustive search */

void
sl2_distance_opts_init(sl2_distance_opts *opts)
{
    memset(opts, 0, sizeof(*opts));
    opts->n = 20;
    opts->n0 = 4;
    opts->method = SL2_SEARCH_FBS;
    opts->threads = 0;
}

/* ------------------------------------------------------------ thread pool */

typedef struct pool {
    int n; /* threads including the caller */
    pthread_t *th;
    pthread_mutex_t mu;
    pthread_cond_t go, done;
    unsigned long gen;
    int running;
    bool quit;
    void (*fn)(void *);
    void *arg;
} pool;

static void *
pool_main(void *p_)
{
    pool *p = p_;
    unsigned long seen = 0;
    pthread_mutex_lock(&p->mu);
    for (;;) {
        while (p->gen == seen && !p->quit) {
            pthread_cond_wait(&p->go, &p->mu);
        }
        if (p->quit) {
            break;
        }
        seen = p->gen;
        void (*fn)(void *) = p->fn;
        void *arg = p->arg;
        pthread_mutex_unlock(&p->mu);
        fn(arg);
        pthread_mutex_lock(&p->mu);
        if (--p->running == 0) {
            pthread_cond_signal(&p->done);
        }
    }
    pthread_mutex_unlock(&p->mu);
    return NULL;
}

static int
resolve_threads(int threads)
{
    if (threads <= 0) {
        long c = sysconf(_SC_NPROCESSORS_ONLN);
        threads = c > 0 ? (int)c : 1;
    }
    return threads > 256 ? 256 : threads;
}

/* Start up to n-1 workers; fewer if the system refuses (never an error). */
static void
pool_init(pool *p, int n)
{
    memset(p, 0, sizeof(*p));
    pthread_mutex_init(&p->mu, NULL);
    pthread_cond_init(&p->go, NULL);
    pthread_cond_init(&p->done, NULL);
    p->n = 1;
    if (n > 1) {
        p->th = sl2i_malloc_array((size_t)n - 1, sizeof(pthread_t));
        if (p->th) {
            for (int i = 0; i < n - 1; i++) {
                if (pthread_create(&p->th[i], NULL, pool_main, p) != 0) {
                    break;
                }
                p->n++;
            }
        }
    }
}

static void
pool_run(pool *p, void (*fn)(void *), void *arg)
{
    if (p->n > 1) {
        pthread_mutex_lock(&p->mu);
        p->fn = fn;
        p->arg = arg;
        p->running = p->n - 1;
        p->gen++;
        pthread_cond_broadcast(&p->go);
        pthread_mutex_unlock(&p->mu);
    }
    fn(arg);
    if (p->n > 1) {
        pthread_mutex_lock(&p->mu);
        while (p->running > 0) {
            pthread_cond_wait(&p->done, &p->mu);
        }
        pthread_mutex_unlock(&p->mu);
    }
}

static void
pool_finish(pool *p)
{
    pthread_mutex_lock(&p->mu);
    p->quit = true;
    pthread_cond_broadcast(&p->go);
    pthread_mutex_unlock(&p->mu);
    for (int i = 0; i < p->n - 1; i++) {
        pthread_join(p->th[i], NULL);
    }
    sl2i_free(p->th);
    pthread_mutex_destroy(&p->mu);
    pthread_cond_destroy(&p->go);
    pthread_cond_destroy(&p->done);
}

/* ------------------------------------------------------------ directions */

/* One direction: the vertices of `q` queried against the hierarchy of the
 * other surface. */
typedef struct dirwork {
    const sl2_embed *q;    /* query embedding */
    const sl2_embed *t;    /* target embedding (the tree's) */
    sl2i_bvh *tree;        /* over t, current m */
    size_t nq;
    /* output of the current evaluation */
    double *d;
    int32_t *tri;
    double *st;            /* 2 per vertex */
    /* reference: best complete sign vector at the current m */
    double *rd;
    int32_t *rtri;
    double *rst;
    /* previous band's winner (m' < m) */
    double *pd;
    int32_t *ptri;
    double *pst;
    double *lb;            /* lower bounds for the current sign vector */
    double value;          /* sum A_i d_i of the last complete evaluation */
} dirwork;

static void
dir_free(dirwork *w)
{
    sl2i_bvh_destroy(w->tree);
    sl2i_free(w->d);
    sl2i_free(w->tri);
    sl2i_free(w->st);
    sl2i_free(w->rd);
    sl2i_free(w->rtri);
    sl2i_free(w->rst);
    sl2i_free(w->pd);
    sl2i_free(w->ptri);
    sl2i_free(w->pst);
    sl2i_free(w->lb);
    memset(w, 0, sizeof(*w));
}

static bool
dir_alloc(dirwork *w, const sl2_embed *q, const sl2_embed *t, bool search)
{
    memset(w, 0, sizeof(*w));
    w->q = q;
    w->t = t;
    w->nq = q->nv;
    size_t n = w->nq;
    w->d = sl2i_malloc_array(n, sizeof(double));
    w->tri = sl2i_malloc_array(n, sizeof(int32_t));
    w->st = sl2i_malloc_array(n, 2 * sizeof(double));
    bool ok = w->d && w->tri && w->st;
    if (search) {
        w->rd = sl2i_malloc_array(n, sizeof(double));
        w->rtri = sl2i_malloc_array(n, sizeof(int32_t));
        w->rst = sl2i_malloc_array(n, 2 * sizeof(double));
        w->pd = sl2i_malloc_array(n, sizeof(double));
        w->ptri = sl2i_malloc_array(n, sizeof(int32_t));
        w->pst = sl2i_malloc_array(n, 2 * sizeof(double));
        w->lb = sl2i_malloc_array(n, sizeof(double));
        ok = ok && w->rd && w->rtri && w->rst && w->pd && w->ptri && w->pst && w->lb;
    }
    if (!ok) {
        dir_free(w);
    }
    return ok;
}

/* Flip and truncate a query point. */
static inline void
flip_query(const double *w, int m, uint64_t gamma, double *q)
{
    for (int k = 0; k < m; k++) {
        q[k] = ((gamma >> k) & 1u) ? -w[k] : w[k];
    }
}

/* ------------------------------------------------------------- evaluation */

typedef struct evaljob {
    dirwork *dir[2];
    int m;
    uint64_t gamma;
    double thr;              /* abandon once a running value exceeds it */
    const int32_t *hint[2];  /* per-vertex hint faces or NULL */
    bool have_lb;            /* dir->lb holds lower bounds */
    double tol;              /* absolute distance tolerance */
    size_t nch[2], nitems;
    atomic_size_t next;
    atomic_int abandoned;
    pthread_mutex_t mu;
    double V[2];             /* running lower bounds of the directed means */
    atomic_uint_fast64_t visits;
} evaljob;

static void
eval_item(evaljob *j, int dirn, size_t chunk)
{
    dirwork *w = j->dir[dirn];
    const int m = j->m;
    const int dim = w->q->dim;
    const double *wts = w->q->weights;
    size_t lo = chunk * CHUNK, hi = lo + CHUNK < w->nq ? lo + CHUNK : w->nq;
    double vsnap = 0.0;
    bool bounded = j->thr < INFINITY;
    if (bounded) {
        pthread_mutex_lock(&j->mu);
        vsnap = j->V[dirn];
        pthread_mutex_unlock(&j->mu);
    }
    double acc = 0.0;
    uint64_t vis = 0;
    double q[SL2_MAX_DIM];
    for (size_t i = lo; i < hi; i++) {
        flip_query(w->q->points + i * (size_t)dim, m, j->gamma, q);
        double lbi = j->have_lb ? w->lb[i] : 0.0;
        double bound2 = INFINITY;
        if (bounded && wts[i] > 0.0) {
            /* d_i > lb_i + (thr - V)/A_i would push this direction past thr */
            double budget = lbi + (j->thr - (vsnap + acc)) / wts[i];
            if (budget < 0.0) {
                budget = 0.0;
            }
            bound2 = budget * budget;
        }
        sl2i_hit h;
        int32_t hint = j->hint[dirn] ? j->hint[dirn][i] : -1;
        sl2i_bvh_nearest(w->tree, q, hint, bound2, &h, &vis);
        if (h.face < 0) {
            atomic_store(&j->abandoned, 1);
            break;
        }
        double d = sqrt(h.d2);
        w->d[i] = d;
        w->tri[i] = h.face;
        w->st[2 * i] = h.s;
        w->st[2 * i + 1] = h.t;
        acc += wts[i] * (d - lbi);
    }
    atomic_fetch_add(&j->visits, vis);
    if (bounded) {
        pthread_mutex_lock(&j->mu);
        j->V[dirn] += acc;
        if (j->V[dirn] > j->thr) {
            atomic_store(&j->abandoned, 1);
        }
        pthread_mutex_unlock(&j->mu);
    }
}

static void
eval_worker(void *arg)
{
    evaljob *j = arg;
    for (;;) {
        if (atomic_load(&j->abandoned)) {
            return;
        }
        size_t k = atomic_fetch_add(&j->next, 1);
        if (k >= j->nitems) {
            return;
        }
        /* interleave the two directions so either can trigger abandonment */
        size_t both = j->nch[0] < j->nch[1] ? j->nch[0] : j->nch[1];
        int dirn;
        size_t c;
        if (k < 2 * both) {
            dirn = (int)(k & 1);
            c = k >> 1;
        } else {
            dirn = j->nch[0] > j->nch[1] ? 0 : 1;
            c = k - both;
        }
        eval_item(j, dirn, c);
    }
}

typedef struct search {
    const sl2_embed *a, *b;
    int n;
    pool pool;
    dirwork dir[2];   /* 0: a -> tree(b) (ab), 1: b -> tree(a) (ba) */
    int m;            /* dimension of the current trees */
    double tol;       /* absolute distance tolerance (coordinate scale) */
    uint64_t sign_vectors, pruned, visits;
    double build_s;
    sl2_progress_fn progress;
    void *progress_user;
    /* best complete sign vector at the current m */
    bool have_ref;
    uint64_t ref_gamma;
    double best, best_ab, best_ba;
} search;

static sl2_status
set_dim(search *s, int m, sl2_error *err)
{
    if (s->m == m && s->dir[0].tree) {
        return SL2_OK;
    }
    double t0 = sl2i_now();
    for (int k = 0; k < 2; k++) {
        sl2i_bvh_destroy(s->dir[k].tree);
        s->dir[k].tree = NULL;
    }
    for (int k = 0; k < 2; k++) {
        const sl2_embed *t = s->dir[k].t;
        sl2_status st = sl2i_bvh_build(t->points, t->nv, t->dim, m, t->faces, t->nf, s->tol * 1e11,
                                       &s->dir[k].tree, err);
        if (st != SL2_OK) {
            return st;
        }
    }
    s->m = m;
    s->build_s += sl2i_now() - t0;
    return SL2_OK;
}

/* Margin added to the best value before anything is abandoned. */
static inline double
abandon_thr(const search *s)
{
    if (!s->have_ref) {
        return INFINITY;
    }
    return s->best + 1e-9 * s->best + s->tol;
}

/* Per-vertex lower bounds for gamma (reference and floor); returns false
 * when a directed bound already exceeds thr (gamma pruned). */
static bool
lower_bounds(search *s, uint64_t gamma, const double *const floor[2], double thr, double lbsum[2])
{
    const int m = s->m;
    uint64_t mask = m >= 64 ? ~(uint64_t)0 : (((uint64_t)1 << m) - 1);
    uint64_t D = (gamma ^ s->ref_gamma) & mask;
    int dims[SL2_MAX_DIM], nd = 0;
    for (int k = 0; k < m; k++) {
        if ((D >> k) & 1u) {
            dims[nd++] = k;
        }
    }
    for (int dn = 0; dn < 2; dn++) {
        dirwork *w = &s->dir[dn];
        const int dim = w->q->dim;
        const double *wts = w->q->weights;
        const double *fl = floor[dn];
        double sum = 0.0;
        for (size_t i = 0; i < w->nq; i++) {
            double lb = 0.0;
            if (s->have_ref) {
                const double *p = w->q->points + i * (size_t)dim;
                double r2 = 0.0;
                for (int k = 0; k < nd; k++) {
                    r2 += p[dims[k]] * p[dims[k]];
                }
                lb = w->rd[i] - 2.0 * sqrt(r2) * (1.0 + 1e-12) - s->tol;
            }
            if (fl && fl[i] - s->tol > lb) {
                lb = fl[i] - s->tol;
            }
            if (lb < 0.0) {
                lb = 0.0;
            }
            w->lb[i] = lb;
            sum += wts[i] * lb;
            if (sum > thr) {
                return false;
            }
        }
        lbsum[dn] = sum;
    }
    return true;
}

/* Evaluate gamma at the current m. Returns true when complete (values in
 * dir[k].value and dir[k].d etc.), false when abandoned. */
static bool
evaluate(search *s, uint64_t gamma, double thr, bool use_lb, const double lbsum[2],
         const int32_t *const hint[2])
{
    evaljob j;
    memset(&j, 0, sizeof(j));
    j.dir[0] = &s->dir[0];
    j.dir[1] = &s->dir[1];
    j.m = s->m;
    j.gamma = gamma;
    j.thr = thr;
    j.hint[0] = hint[0];
    j.hint[1] = hint[1];
    j.have_lb = use_lb;
    j.tol = s->tol;
    j.nch[0] = (s->dir[0].nq + CHUNK - 1) / CHUNK;
    j.nch[1] = (s->dir[1].nq + CHUNK - 1) / CHUNK;
    j.nitems = j.nch[0] + j.nch[1];
    atomic_init(&j.next, 0);
    atomic_init(&j.abandoned, 0);
    atomic_init(&j.visits, 0);
    j.V[0] = use_lb ? lbsum[0] : 0.0;
    j.V[1] = use_lb ? lbsum[1] : 0.0;
    pthread_mutex_init(&j.mu, NULL);
    pool_run(&s->pool, eval_worker, &j);
    pthread_mutex_destroy(&j.mu);
    s->visits += atomic_load(&j.visits);
    if (atomic_load(&j.abandoned)) {
        return false;
    }
    for (int k = 0; k < 2; k++) {
        dirwork *w = &s->dir[k];
        const double *wts = w->q->weights;
        double v = 0.0;
        for (size_t i = 0; i < w->nq; i++) {
            v += wts[i] * w->d[i];
        }
        w->value = v;
    }
    return true;
}

/* Make the last evaluation the reference (swap buffers). */
static void
take_ref(search *s, uint64_t gamma)
{
    for (int k = 0; k < 2; k++) {
        dirwork *w = &s->dir[k];
        double *td = w->rd;
        w->rd = w->d;
        w->d = td;
        int32_t *tt = w->rtri;
        w->rtri = w->tri;
        w->tri = tt;
        double *ts = w->rst;
        w->rst = w->st;
        w->st = ts;
    }
    s->have_ref = true;
    s->ref_gamma = gamma;
    s->best_ab = s->dir[0].value;
    s->best_ba = s->dir[1].value;
    s->best = s->best_ab > s->best_ba ? s->best_ab : s->best_ba;
}

/* Try one sign vector against the reference; updates the best. */
static void
consider(search *s, uint64_t gamma, const double *const floor[2], const int32_t *const phint[2])
{
    s->sign_vectors++;
    double thr = abandon_thr(s);
    double lbsum[2] = {0.0, 0.0};
    bool use_lb = s->have_ref || floor[0];
    if (use_lb && !lower_bounds(s, gamma, floor, thr, lbsum)) {
        s->pruned++;
        return;
    }
    const int32_t *hint[2] = {s->have_ref ? s->dir[0].rtri : phint[0],
                              s->have_ref ? s->dir[1].rtri : phint[1]};
    if (!evaluate(s, gamma, thr, use_lb, lbsum, hint)) {
        s->pruned++;
        return;
    }
    double v = s->dir[0].value > s->dir[1].value ? s->dir[0].value : s->dir[1].value;
    if (!s->have_ref || v < s->best || (v == s->best && gamma < s->ref_gamma)) {
        take_ref(s, gamma);
    }
}

/* Upper bound of gamma's value from the previous band's nearest points. */
static double
upper_bound(search *s, uint64_t gamma)
{
    const int m = s->m;
    double ub = 0.0;
    for (int dn = 0; dn < 2; dn++) {
        dirwork *w = &s->dir[dn];
        const int dq = w->q->dim, dt = w->t->dim;
        double sum = 0.0;
        for (size_t i = 0; i < w->nq; i++) {
            const int32_t *f = w->t->faces + 3 * (size_t)w->ptri[i];
            const double *p0 = w->t->points + (size_t)f[0] * (size_t)dt;
            const double *p1 = w->t->points + (size_t)f[1] * (size_t)dt;
            const double *p2 = w->t->points + (size_t)f[2] * (size_t)dt;
            double ss = w->pst[2 * i], tt = w->pst[2 * i + 1];
            const double *p = w->q->points + i * (size_t)dq;
            double r2 = 0.0;
            for (int k = 0; k < m; k++) {
                double qk = ((gamma >> k) & 1u) ? -p[k] : p[k];
                double y = p0[k] + ss * (p1[k] - p0[k]) + tt * (p2[k] - p0[k]);
                r2 += (qk - y) * (qk - y);
            }
            sum += w->q->weights[i] * sqrt(r2);
        }
        if (sum > ub) {
            ub = sum;
        }
    }
    return ub;
}

typedef struct cand {
    double key;
    uint64_t gamma;
} cand;

static int
cand_cmp(const void *x, const void *y)
{
    const cand *a = x, *b = y;
    if (a->key < b->key) {
        return -1;
    }
    if (a->key > b->key) {
        return 1;
    }
    return a->gamma < b->gamma ? -1 : (a->gamma > b->gamma ? 1 : 0);
}

static sl2_status
report(search *s, double done, double total, sl2_error *err)
{
    if (s->progress && s->progress(s->progress_user, total > 0 ? done / total : 1.0)) {
        return SL2_ERR(err, SL2_ECANCELED, NULL, "the sign search was canceled by the caller");
    }
    return SL2_OK;
}

/* Frequency band-wise search; leaves the trees at m = n and the winner as
 * the reference. */
static sl2_status
run_fbs(search *s, int n0, double work_total, double *work_done, sl2_error *err)
{
    const int n = s->n;
    uint64_t prefix = 0;
    bool have_prev = false;
    cand *cs = sl2i_malloc_array((size_t)1 << (n0 < 20 ? n0 : 20), sizeof(cand));
    if (!cs) {
        return SL2_ENOMEM_ERR(err, "the sign candidates");
    }
    sl2_status st = SL2_OK;
    for (int start = 0; start < n; start += n0) {
        int wdt = n - start < n0 ? n - start : n0;
        int m = start + wdt;
        if ((st = set_dim(s, m, err)) != SL2_OK) {
            break;
        }
        s->have_ref = false;
        size_t nc = (size_t)1 << wdt;
        for (size_t c = 0; c < nc; c++) {
            cs[c].gamma = prefix | ((uint64_t)c << start);
            cs[c].key = have_prev ? upper_bound(s, cs[c].gamma) : (double)c;
        }
        qsort(cs, nc, sizeof(cand), cand_cmp);
        const double *floor[2] = {have_prev ? s->dir[0].pd : NULL, have_prev ? s->dir[1].pd : NULL};
        const int32_t *phint[2] = {have_prev ? s->dir[0].ptri : NULL, have_prev ? s->dir[1].ptri : NULL};
        for (size_t c = 0; c < nc; c++) {
            consider(s, cs[c].gamma, floor, phint);
            *work_done += 1.0;
            if ((st = report(s, *work_done, work_total, err)) != SL2_OK) {
                break;
            }
        }
        if (st != SL2_OK) {
            break;
        }
        prefix = s->ref_gamma;
        for (int k = 0; k < 2; k++) {
            dirwork *w = &s->dir[k];
            memcpy(w->pd, w->rd, w->nq * sizeof(double));
            memcpy(w->ptri, w->rtri, w->nq * sizeof(int32_t));
            memcpy(w->pst, w->rst, w->nq * 2 * sizeof(double));
        }
        have_prev = true;
    }
    sl2i_free(cs);
    return st;
}

static uint64_t
bit_reverse(uint64_t x, int n)
{
    uint64_t r = 0;
    for (int k = 0; k < n; k++) {
        r = (r << 1) | ((x >> k) & 1u);
    }
    return r;
}

static sl2_status
check_pair(const sl2_embed *a, const sl2_embed *b, int n, sl2_error *err)
{
    if (!a || !b) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "NULL embedding");
    }
    if (n < 1 || n > a->dim || n > b->dim) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "n = %d is out of range; the embeddings have %d and %d dimensions (use 1 <= n <= %d)",
                       n, a->dim, b->dim, a->dim < b->dim ? a->dim : b->dim);
    }
    return SL2_OK;
}

static sl2_status
search_init(search *s, const sl2_embed *a, const sl2_embed *b, int n, int threads, bool full,
            sl2_error *err)
{
    memset(s, 0, sizeof(*s));
    s->a = a;
    s->b = b;
    s->n = n;
    double scale = a->scale > b->scale ? a->scale : b->scale;
    s->tol = 1e-11 * scale;
    if (!dir_alloc(&s->dir[0], a, b, full) || !dir_alloc(&s->dir[1], b, a, full)) {
        dir_free(&s->dir[0]);
        dir_free(&s->dir[1]);
        return SL2_ENOMEM_ERR(err, "per-vertex distances");
    }
    int t = resolve_threads(threads);
    size_t work = a->nv + b->nv;
    size_t useful = work / CHUNK + 1;
    if ((size_t)t > useful) {
        t = (int)useful;
    }
    pool_init(&s->pool, t);
    return SL2_OK;
}

static void
search_finish(search *s)
{
    pool_finish(&s->pool);
    dir_free(&s->dir[0]);
    dir_free(&s->dir[1]);
}

sl2_status
sl2_distance(const sl2_embed *a, const sl2_embed *b, const sl2_distance_opts *opts,
             sl2_distance_result *res, sl2_error *err)
{
    sl2_distance_opts def;
    if (!opts) {
        sl2_distance_opts_init(&def);
        opts = &def;
    }
    if (!res) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_distance: NULL result");
    }
    memset(res, 0, sizeof(*res));
    sl2_status st = check_pair(a, b, opts->n, err);
    if (st != SL2_OK) {
        return st;
    }
    const int n = opts->n;
    if (opts->n0 < 1 || opts->n0 > n) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "band width n0 = %d is out of range; use 1 <= n0 <= n = %d",
                       opts->n0, n);
    }
    if (opts->n0 > 20) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "band width n0 = %d means 2^%d sign vectors per band; use n0 <= 20", opts->n0, opts->n0);
    }
    if (opts->method != SL2_SEARCH_FBS && opts->method != SL2_SEARCH_EXHAUSTIVE) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "unknown search method %d", (int)opts->method);
    }
    if (opts->method == SL2_SEARCH_EXHAUSTIVE && n > MAX_EXHAUSTIVE) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "exhaustive search over 2^%d sign vectors is not feasible; use n <= %d or FBS", n,
                       MAX_EXHAUSTIVE);
    }
    double t0 = sl2i_now();
    search s;
    if ((st = search_init(&s, a, b, n, opts->threads, true, err)) != SL2_OK) {
        return st;
    }
    s.progress = opts->progress;
    s.progress_user = opts->progress_user;
    /* FBS first: for exhaustive search it provides the initial best. */
    int n0 = opts->n0;
    if (opts->method == SL2_SEARCH_EXHAUSTIVE && n0 > 4) {
        n0 = 4;
    }
    double fbs_work = 0.0;
    for (int start = 0; start < n; start += n0) {
        fbs_work += ldexp(1.0, n - start < n0 ? n - start : n0);
    }
    double total = fbs_work + (opts->method == SL2_SEARCH_EXHAUSTIVE ? ldexp(1.0, n) : 0.0);
    double done = 0.0;
    st = run_fbs(&s, n0, total, &done, err);
    if (st == SL2_OK && opts->method == SL2_SEARCH_EXHAUSTIVE) {
        const double *floor[2] = {NULL, NULL};
        const int32_t *phint[2] = {NULL, NULL};
        uint64_t base = s.ref_gamma;
        uint64_t count = (uint64_t)1 << n;
        for (uint64_t r = 1; r < count; r++) {
            /* Visit flips of the high (small) coordinates first: those are the
             * candidates that may beat the FBS winner. */
            uint64_t g = base ^ bit_reverse(r, n);
            consider(&s, g, floor, phint);
            done += 1.0;
            if ((r & 255) == 0 && (st = report(&s, done, total, err)) != SL2_OK) {
                break;
            }
        }
    }
    if (st == SL2_OK) {
        res->distance = s.best;
        res->ab = s.best_ab;
        res->ba = s.best_ba;
        res->signs = s.ref_gamma;
        res->n = n;
        res->n0 = opts->n0;
        res->method = opts->method;
        res->sign_vectors = s.sign_vectors;
        res->pruned = s.pruned;
        res->build_s = s.build_s;
        res->search_s = sl2i_now() - t0 - s.build_s;
    }
    search_finish(&s);
    return st;
}

sl2_status
sl2_distance_signed(const sl2_embed *a, const sl2_embed *b, int n, uint64_t signs, int threads,
                    double *ab, double *ba, sl2_error *err)
{
    sl2_status st = check_pair(a, b, n, err);
    if (st != SL2_OK) {
        return st;
    }
    search s;
    if ((st = search_init(&s, a, b, n, threads, false, err)) != SL2_OK) {
        return st;
    }
    if ((st = set_dim(&s, n, err)) == SL2_OK) {
        const int32_t *hint[2] = {NULL, NULL};
        double lbsum[2] = {0.0, 0.0};
        evaluate(&s, signs, INFINITY, false, lbsum, hint);
        if (ab) {
            *ab = s.dir[0].value;
        }
        if (ba) {
            *ba = s.dir[1].value;
        }
    }
    search_finish(&s);
    return st;
}

/* ------------------------------------------------------------------- map */

typedef struct mapjob {
    const sl2_embed *a, *b;
    const sl2i_bvh *tree;
    int n;
    uint64_t signs;
    int32_t *triangle, *nearest_vertex;
    double *bary, *dist;
    atomic_size_t next;
} mapjob;

static void
map_worker(void *arg)
{
    mapjob *j = arg;
    const int n = j->n;
    double q[SL2_MAX_DIM], y[SL2_MAX_DIM];
    for (;;) {
        size_t c = atomic_fetch_add(&j->next, 1);
        size_t lo = c * CHUNK;
        if (lo >= j->a->nv) {
            return;
        }
        size_t hi = lo + CHUNK < j->a->nv ? lo + CHUNK : j->a->nv;
        for (size_t i = lo; i < hi; i++) {
            flip_query(j->a->points + i * (size_t)j->a->dim, n, j->signs, q);
            sl2i_hit h;
            sl2i_bvh_nearest(j->tree, q, -1, INFINITY, &h, NULL);
            const int32_t *f = j->b->faces + 3 * (size_t)h.face;
            if (j->triangle) {
                j->triangle[i] = h.face;
            }
            if (j->bary) {
                j->bary[3 * i] = 1.0 - h.s - h.t;
                j->bary[3 * i + 1] = h.s;
                j->bary[3 * i + 2] = h.t;
            }
            if (j->dist) {
                j->dist[i] = sqrt(h.d2);
            }
            if (j->nearest_vertex) {
                const int db = j->b->dim;
                const double *p0 = j->b->points + (size_t)f[0] * (size_t)db;
                const double *p1 = j->b->points + (size_t)f[1] * (size_t)db;
                const double *p2 = j->b->points + (size_t)f[2] * (size_t)db;
                for (int k = 0; k < n; k++) {
                    y[k] = p0[k] + h.s * (p1[k] - p0[k]) + h.t * (p2[k] - p0[k]);
                }
                j->nearest_vertex[i] = sl2i_bvh_nearest_vertex(j->tree, y, NULL);
            }
        }
    }
}

sl2_status
sl2_map(const sl2_embed *a, const sl2_embed *b, int n, uint64_t signs, int threads,
        int32_t *triangle, double *bary, int32_t *nearest_vertex, double *dist, sl2_error *err)
{
    sl2_status st = check_pair(a, b, n, err);
    if (st != SL2_OK) {
        return st;
    }
    double scale = a->scale > b->scale ? a->scale : b->scale;
    sl2i_bvh *tree;
    if ((st = sl2i_bvh_build(b->points, b->nv, b->dim, n, b->faces, b->nf, scale, &tree, err)) != SL2_OK) {
        return st;
    }
    mapjob j;
    memset(&j, 0, sizeof(j));
    j.a = a;
    j.b = b;
    j.tree = tree;
    j.n = n;
    j.signs = signs;
    j.triangle = triangle;
    j.bary = bary;
    j.nearest_vertex = nearest_vertex;
    j.dist = dist;
    atomic_init(&j.next, 0);
    int t = resolve_threads(threads);
    size_t useful = a->nv / CHUNK + 1;
    if ((size_t)t > useful) {
        t = (int)useful;
    }
    pool p;
    pool_init(&p, t);
    pool_run(&p, map_worker, &j);
    pool_finish(&p);
    sl2i_bvh_destroy(tree);
    return SL2_OK;
}
