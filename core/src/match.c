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
 *  - screening: before a sign vector that has a best sibling to beat is
 *    evaluated exactly, each vertex's bound is raised by a best-first
 *    descent of at most SCREEN_EXPAND nodes (sl2i_bvh_lower_m: the nearest
 *    node bound of the frontier), vertices with the most to gain first;
 *    a losing sign vector's flipped points lie far from the surface,
 *    where such a bound is close to the distance, so most losers are
 *    abandoned here at a fraction of the cost of exact queries;
 *  - while a sign vector is evaluated, the running value (computed terms
 *    plus lower bounds of the rest) is a lower bound, and each query is
 *    given the remaining budget as a distance bound, so a far query stops
 *    as soon as the hierarchy proves it exceeds the budget.
 * Candidates that screening cannot end (FBS, n0 = 4; in the first band
 * only once one has lost to the reference) are deferred and evaluated
 * together: one pass,
 * one group query per vertex (sl2i_bvh_nearest_group: they agree before
 * the band), each with its own bounds and running value; the same values
 * and winner as one by one (see evaluate_group).
 * Statistics (pruned) may vary with the thread count; results do not.
 */
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <stdio.h>

#include "sl2/match.h"
#include "bvh_int.h"
#include "embed_int.h"
#include "util.h"

#define CHUNK 64           /* query vertices per work item */
#define MAX_EXHAUSTIVE 32  /* 2^32 sign vectors is the practical end of exhaustive search */
#define SCREEN_EXPAND 16   /* node expansions per vertex in the screening pass (0: none) */
#define SCREEN_PROBE 4     /* screening passes a sibling group tries before it needs a kill */
#define NEAR_CUT 1.25      /* FBS under a cutoff: a first candidate this close is evaluated (consider) */

void
sl2_distance_opts_init(sl2_distance_opts *opts)
{
    memset(opts, 0, sizeof(*opts));
    opts->n = 20;
    opts->n0 = 4;
    opts->method = SL2_SEARCH_FBS;
    opts->threads = 0;
    opts->cutoff = INFINITY;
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

/* fn(ctx, i) for i in [0, n) on the pool's threads; each i runs on one
 * thread, in its own order, so results never depend on the thread count. */
typedef struct pfor {
    void (*fn)(void *ctx, size_t i);
    void *ctx;
    size_t n;
    atomic_size_t next;
} pfor;

static void
pfor_worker(void *arg)
{
    pfor *p = arg;
    for (;;) {
        size_t i = atomic_fetch_add(&p->next, 1);
        if (i >= p->n) {
            return;
        }
        p->fn(p->ctx, i);
    }
}

static void
pool_for(pool *pl, size_t n, void (*fn)(void *ctx, size_t i), void *ctx)
{
    pfor p;
    p.fn = fn;
    p.ctx = ctx;
    p.n = n;
    atomic_init(&p.next, 0);
    pool_run(pl, pfor_worker, &p);
}

/* ----------------------------------------------------------------- levels */

/* Per-vertex results of one evaluation in one direction. */
typedef struct vbuf {
    double *d;
    int32_t *tri;
    double *st; /* 2 per vertex */
} vbuf;

/* The search runs over levels m_1 < m_2 < ... < m_K = n (multiples of n0):
 * at level k a sign vector fixes the signs of coordinates [0, m_k) and is
 * evaluated in m_k dimensions. Direction 0 queries the vertices of a
 * against tree[0] (over b), direction 1 those of b against tree[1]; the
 * trees hold n coordinates and each level keeps the Gram entries for its m. */
typedef struct level {
    int m, start;
    sl2i_bvh_view view[2]; /* the trees' Gram entries and slabs in m dimensions */
    bool view_ready;       /* view[] built (or borrowed) */
    bool view_borrowed[2]; /* view[d] belongs to an sl2_index */
    vbuf cur[2];        /* the last evaluation */
    vbuf ref[2];        /* the best complete sibling so far */
    bool have_ref;
    uint64_t ref_gamma;
    double ref_val[2];
    double cur_val[2];
    /* The distance from a child's query point to a known surface point y
     * (the parent's or the best sibling's nearest point) splits into the
     * coordinates every child shares, [0, start), and the band [start, m):
     * per vertex, base = the shared part's squared distance and band = y's
     * band coordinates, so each child's upper bound and processing order
     * need only the band. par: y from the parent (children()), sib: from
     * the best sibling (filled when first needed after it changes). */
    double *par_base[2], *par_band[2];
    double *sib_base[2], *sib_band[2];
    bool sib_ok;
    unsigned sib_gen; /* counts the refills of sib_base/sib_band */
    /* screening passes tried and that abandoned their candidate, in the
     * current sibling group (reset by children()): in a band whose flips
     * move the query points less than their distances, screening proves
     * nothing (measured: per level it ends all 15 losers or none) */
    int scr_tries, scr_kills;
    /* a candidate considered after the reference last changed lost to
     * it: the reference is likely the group's winner, and candidates may
     * be deferred (reset by children()). Needed in the first band only:
     * later bands consider their children in the order of their upper
     * bounds, and the first is the usual winner. */
    bool settled;
} level;

typedef struct search {
    const sl2_embed *emb[2]; /* a, b */
    size_t nq[2];
    int n, nlev;
    level *lev;
    sl2i_bvh *tree[2];       /* tree[0] over b (queried by a), tree[1] over a; n dims */
    const sl2_index *index[2]; /* index[d]: tree[d] and its views borrowed from it (or NULL) */
    pool pool;
    double *lb[2];           /* per-vertex lower bounds, current candidate */
    int32_t *order[2];       /* processing order, current candidate */
    double *key[2];          /* order_vertices: vertex i's key, the most its term can rise */
    uint8_t *bucket[2];      /* order_vertices: vertex i's bucket */
    double keysum[2];        /* order_vertices: the sum of the keys */
    /* Deferred candidates of the current FBS level (see evaluate_group):
     * per slot a gamma, its lower bounds and its results per direction;
     * gkey: the keys of the deferred candidates summed (their common
     * processing order). nslots = 0: bands that are no group's shape. */
    int nslots, ndefer;
    uint64_t dgamma[SL2I_GROUP_MAX];
    double *dlb[SL2I_GROUP_MAX][2];
    vbuf dres[SL2I_GROUP_MAX][2];
    double *gkey[2];
    /* sdist[d]: split_dist of every child (nsplit of them, rows of nq[d])
     * to the best sibling's nearest points, for the level sd_lv[d] at its
     * sib_gen sd_gen[d] (NULL when a band has more than SPLIT_MAX
     * children: then split_dist is called per child) */
    int nsplit;
    double *sdist[2];
    const level *sd_lv[2];
    unsigned sd_gen[2];
    /* local_order's counts: the buckets of slots (LOCAL_SHIFT) of the
     * faces in the tree a direction queries */
    int32_t *lcount[2];
    void *arena;             /* the block the per-vertex arrays above and the levels' are carved from */
    double tol;              /* absolute distance tolerance */
    double scale;
    uint64_t sign_vectors, pruned, visits, queries, deferred, deferred_won;
    double build_s;
    sl2_progress_fn progress;
    void *progress_user;
    /* global best complete sign vector in n dimensions */
    bool have_best;
    uint64_t best_gamma;
    double best, best_ab, best_ba;
    double covered, total; /* progress */
    /* certified cutoff (INFINITY: none): cut_proof = margin_thr(cutoff) is
     * what a computed value must exceed to prove the result > cutoff, and
     * cut_thr = margin_thr(cut_proof) the abandonment threshold, so that an
     * abandoned candidate's value provably exceeds cut_proof as well */
    double cutoff, cut_proof, cut_thr;
    bool cut_any;          /* a candidate was abandoned against cut_thr */
    bool above;            /* proven: the result exceeds the cutoff */
    double above_bound;    /* then: a certified lower bound of it, > cutoff */
} search;

/* The search's per-vertex arrays are carved from one block (s->arena):
 * one allocation, and on Linux huge pages (sl2i_malloc_big), instead of
 * a few dozen arrays each faulted in page by page. */
typedef struct carver {
    char *base; /* NULL: only count */
    size_t used;
} carver;

static void *
carve(carver *c, size_t n, size_t size)
{
    size_t off = (c->used + 63) & ~(size_t)63;
    c->used = off + n * size;
    return c->base ? c->base + off : NULL;
}

static void
vbuf_carve(carver *c, vbuf *v, size_t n)
{
    v->d = carve(c, n, sizeof(double));
    v->tri = carve(c, n, sizeof(int32_t));
    v->st = carve(c, n, 2 * sizeof(double));
}

static void
search_free(search *s)
{
    if (s->lev) {
        for (int k = 0; k < s->nlev; k++) {
            level *lv = &s->lev[k];
            for (int d = 0; d < 2; d++) {
                if (!lv->view_borrowed[d]) {
                    sl2i_bvh_view_free(&lv->view[d]);
                }
            }
        }
        sl2i_free(s->lev);
    }
    for (int d = 0; d < 2; d++) {
        if (!s->index[d]) {
            sl2i_bvh_destroy(s->tree[d]);
        }
    }
    sl2i_free(s->arena);
}

/* Flip and truncate a query point. */
static inline void
flip_query(const double *w, int m, uint64_t gamma, double *q)
{
    for (int k = 0; k < m; k++) {
        q[k] = ((gamma >> k) & 1u) ? -w[k] : w[k];
    }
}

/* The point of `t`'s face `f` at (s, t) in its first m coordinates. */
static inline void
surface_point(const sl2_embed *t, int32_t f, double ss, double tt, int m, double *y)
{
    const int32_t *v = t->faces + 3 * (size_t)f;
    const double *p0 = t->points + (size_t)v[0] * (size_t)t->dim;
    const double *p1 = t->points + (size_t)v[1] * (size_t)t->dim;
    const double *p2 = t->points + (size_t)v[2] * (size_t)t->dim;
    for (int k = 0; k < m; k++) {
        y[k] = p0[k] + ss * (p1[k] - p0[k]) + tt * (p2[k] - p0[k]);
    }
}

/* ------------------------------------------------------------- indexes */

struct sl2_index {
    const sl2_embed *e;
    int n, n0;
    sl2i_bvh *tree;
    size_t tree_bytes;
    int nview;
    /* The levels' views (m ascending), each built by the first search that
     * needs it, under mu; ready[k] (release/acquire) publishes view[k]
     * to searches that read it without the lock. */
    sl2i_bvh_view *view;
    atomic_int *ready;
    pthread_mutex_t mu;
};

/* The index's level of m dimensions, or -1. From n and n0, not from
 * view[].m: another search may be building a view under the lock. */
static int
index_level(const sl2_index *ix, int m)
{
    if (!ix || m < 1 || m > ix->n) {
        return -1;
    }
    if (m == ix->n) {
        return ix->nview - 1;
    }
    return m % ix->n0 == 0 ? m / ix->n0 - 1 : -1;
}

static sl2_status index_view_ready(sl2_index *ix, int k, pool *pl, sl2_error *err);

/* Views are filled in VIEW_PARTS shares per thread, so that one view
 * spreads over every thread (the shares are uneven: slab nodes cluster). */
#define VIEW_PARTS 4

typedef struct viewjob {
    const sl2i_bvh *tree[2];
    sl2i_bvh_view *view[2];
    size_t parts;
} viewjob;

static void
view_item(void *ctx, size_t i)
{
    viewjob *j = ctx;
    size_t v = i / j->parts;
    sl2i_bvh_view_fill(j->tree[v], j->view[v], i % j->parts, j->parts);
}

/* Fill views v[0 .. nv-1] (allocated) of trees t[] on the pool. */
static void
fill_views(pool *pl, const sl2i_bvh *const *t, sl2i_bvh_view *const *v, int nv)
{
    viewjob j = {{NULL, NULL}, {NULL, NULL}, (size_t)VIEW_PARTS * (size_t)pl->n};
    for (int i = 0; i < nv; i++) {
        j.tree[i] = t[i];
        j.view[i] = v[i];
    }
    pool_for(pl, (size_t)nv * j.parts, view_item, &j);
}

/* ----------------------------------------------------------------- levels */

static void
pool_pfor(void *pl, size_t n, void (*fn)(void *ctx, size_t i), void *ctx)
{
    pool_for(pl, n, fn, ctx);
}

/* The trees a search builds itself (a side without an index): one per
 * thread. Each tree's pruning tolerance comes from its own surface, as in
 * an sl2_index, so that a search gives the same bits either way. */
typedef struct treejob {
    search *s;
    int which[2];
    int ntrees;
    sl2_status st[2];
    sl2_error err[2];
} treejob;

static void
tree_item(void *ctx, size_t i)
{
    treejob *j = ctx;
    search *s = j->s;
    int d = j->which[i];
    const sl2_embed *t = s->emb[1 - d];
    j->st[i] = sl2i_bvh_build(t->points, t->nv, t->dim, s->n, t->faces, t->nf, t->scale, &s->tree[d], &j->err[i]);
}

/* Build lv's views (and the trees, the first time); prev: a level that
 * is done with, whose view buffers are reused (NULL: none). A side with an
 * index borrows its tree and, where the index has one for lv->m, its view. */
static sl2_status
level_trees(search *s, level *lv, level *prev, sl2_error *err)
{
    if (lv->view_ready) {
        return SL2_OK;
    }
    double t0 = sl2i_now();
    treejob j;
    memset(&j, 0, sizeof(j));
    j.s = s;
    for (int d = 0; d < 2; d++) {
        if (!s->tree[d]) {
            if (s->index[d]) {
                s->tree[d] = s->index[d]->tree;
            } else {
                j.which[j.ntrees++] = d;
            }
        }
    }
    if (j.ntrees == 1 && s->pool.n > 1) {
        /* the other side is an index's: this tree gets both threads */
        int d = j.which[0];
        const sl2_embed *t = s->emb[1 - d];
        j.st[0] = sl2i_bvh_build_par(t->points, t->nv, t->dim, s->n, t->faces, t->nf, t->scale, pool_pfor,
                                     &s->pool, &s->tree[d], &j.err[0]);
    } else if (j.ntrees > 0) {
        pool_for(&s->pool, (size_t)j.ntrees, tree_item, &j);
    }
    if (j.ntrees > 0) {
        for (int i = 0; i < j.ntrees; i++) {
            if (j.st[i] != SL2_OK) {
                if (err) {
                    *err = j.err[i];
                }
                return j.st[i];
            }
        }
    }
    const sl2i_bvh *ft[2];
    sl2i_bvh_view *fv[2];
    int nfill = 0;
    for (int d = 0; d < 2; d++) {
        sl2i_bvh_view *v = &lv->view[d];
        memset(v, 0, sizeof(*v));
        int il = index_level(s->index[d], lv->m);
        if (il >= 0) {
            /* an index is read-only to its users; building a view it
             * lacks is its own business (under its lock) */
            sl2_status st = index_view_ready((sl2_index *)s->index[d], il, &s->pool, err);
            if (st != SL2_OK) {
                return st;
            }
            *v = s->index[d]->view[il];
            lv->view_borrowed[d] = true;
            continue;
        }
        if (prev && !prev->view_borrowed[d]) {
            *v = prev->view[d];
            memset(&prev->view[d], 0, sizeof(*v));
        }
        sl2_status st = sl2i_bvh_view_alloc(s->tree[d], lv->m, false, v, err);
        if (st != SL2_OK) {
            return st;
        }
        ft[nfill] = s->tree[d];
        fv[nfill++] = v;
    }
    if (nfill > 0) {
        fill_views(&s->pool, ft, fv, nfill);
    }
    lv->view_ready = true;
    s->build_s += sl2i_now() - t0;
    return SL2_OK;
}

void
sl2_index_free(sl2_index *ix)
{
    if (!ix) {
        return;
    }
    for (int i = 0; i < ix->nview; i++) {
        sl2i_bvh_view_free(&ix->view[i]);
    }
    sl2i_free(ix->view);
    sl2i_free(ix->ready);
    sl2i_bvh_destroy(ix->tree);
    pthread_mutex_destroy(&ix->mu);
    sl2i_free(ix);
}

/* The index's bytes: the tree's and its levels' (all: built or not). Its
 * views' slabs are sized for their own m (sl2i_bvh_view_alloc exact). */
static size_t
index_bytes(const sl2_index *ix, bool all)
{
    if (!ix) {
        return 0;
    }
    size_t bytes = ix->tree_bytes;
    for (int k = 0; k < ix->nview; k++) {
        if (all || atomic_load_explicit(&ix->ready[k], memory_order_acquire)) {
            bytes += ix->tree->nt * SL2I_GRAM * sizeof(double) + ix->tree->nnodes * SL2I_SLAB(ix->view[k].m) * sizeof(double);
        }
    }
    return bytes;
}

size_t
sl2_index_bytes(const sl2_index *ix)
{
    return index_bytes(ix, false);
}

size_t
sl2_index_bytes_full(const sl2_index *ix)
{
    return index_bytes(ix, true);
}

sl2_status
sl2_index_build(const sl2_embed *e, int n, int n0, sl2_index **out, sl2_error *err)
{
    if (!out) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_index_build: NULL output");
    }
    *out = NULL;
    if (!e) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "NULL embedding");
    }
    if (n < 1 || n > e->dim) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "n = %d is out of range; the embedding has %d dimensions (use 1 <= n <= %d)",
                       n, e->dim, e->dim);
    }
    if (n0 < 1 || n0 > n) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "band width n0 = %d is out of range; use 1 <= n0 <= n = %d", n0, n);
    }
    sl2_index *ix = sl2i_calloc(1, sizeof(*ix));
    if (!ix) {
        return SL2_ENOMEM_ERR(err, "a surface index");
    }
    pthread_mutex_init(&ix->mu, NULL);
    ix->e = e;
    ix->n = n;
    ix->n0 = n0;
    int nl = (n + n0 - 1) / n0;
    ix->view = sl2i_calloc((size_t)nl, sizeof(sl2i_bvh_view));
    ix->ready = sl2i_calloc((size_t)nl, sizeof(atomic_int));
    if (!ix->view || !ix->ready) {
        sl2_index_free(ix);
        return SL2_ENOMEM_ERR(err, "a surface index");
    }
    ix->nview = nl;
    for (int k = 0; k < nl; k++) {
        ix->view[k].m = (k + 1) * n0 < n ? (k + 1) * n0 : n;
        atomic_init(&ix->ready[k], 0);
    }
    sl2_status st = sl2i_bvh_build(e->points, e->nv, e->dim, n, e->faces, e->nf, e->scale, &ix->tree, err);
    if (st != SL2_OK) {
        sl2_index_free(ix);
        return st;
    }
    const sl2i_bvh *b = ix->tree;
    ix->tree_bytes = sizeof(*ix) + (size_t)nl * (sizeof(sl2i_bvh_view) + sizeof(atomic_int)) + sizeof(*b) +
                     b->nt * (b->gstride + SL2I_GRAM) * sizeof(double) + b->nt * 5 * sizeof(int32_t) +
                     b->nnodes * (b->bstride * sizeof(double) + 6 * sizeof(int32_t)) + b->nsv * sizeof(int32_t);
    *out = ix;
    return SL2_OK;
}

/* Level k's view of ix, built on pl's threads by the first caller (the
 * others wait for it, then read it without the lock). */
static sl2_status
index_view_ready(sl2_index *ixc, int k, pool *pl, sl2_error *err)
{
    if (atomic_load_explicit(&ixc->ready[k], memory_order_acquire)) {
        return SL2_OK;
    }
    pthread_mutex_lock(&ixc->mu);
    sl2_status st = SL2_OK;
    if (!atomic_load_explicit(&ixc->ready[k], memory_order_relaxed)) {
        sl2i_bvh_view *v = &ixc->view[k];
        int m = v->m;
        memset(v, 0, sizeof(*v));
        if ((st = sl2i_bvh_view_alloc(ixc->tree, m, true, v, err)) == SL2_OK) {
            const sl2i_bvh *ft[2] = {ixc->tree, ixc->tree};
            sl2i_bvh_view *fv[2] = {v, v};
            fill_views(pl, ft, fv, 1);
            atomic_store_explicit(&ixc->ready[k], 1, memory_order_release);
        } else {
            v->m = m; /* failed (and freed): a later search tries again */
        }
    }
    pthread_mutex_unlock(&ixc->mu);
    return st;
}

/* ------------------------------------------------------------- evaluation */

typedef struct evaljob {
    search *s;
    level *lv;
    uint64_t gamma;
    double thr;              /* abandon once a running value exceeds it */
    const int32_t *hint[2];  /* per-vertex hint faces or NULL */
    bool have_lb, use_order;
    int lower_expand;        /* > 0: only raise the lower bounds (screening pass) */
    size_t nch[2], nitems;
    int first;               /* item_chunk's order */
    atomic_size_t next;
    atomic_int abandoned;
    atomic_int futile;       /* screening: the pass cannot end its candidate */
    pthread_mutex_t mu;
    double V[2];             /* running lower bounds of the directed means */
    double gain[2], kdone[2]; /* screening: gains and keys of the vertices done */
    size_t ndone[2];
    atomic_uint_fast64_t visits;
    atomic_uint_fast64_t queries;
} evaljob;

/* A screening pass stops as futile (and the exact pass takes over) once,
 * in both directions, the gains so far, extrapolated over the keys left at
 * the rate gain / key of the vertices done, cannot lift the running value
 * past thr: a key bounds its vertex's gain, and the vertices come in
 * decreasing key order. Measured on the bench pairs, every pass that ended
 * its candidate kept a rate above 0.19 and a failing one fell to 0.01-0.3:
 * such a pass cost a full sweep over both surfaces for nothing. Only the
 * order of work changes, never a value. SCREEN_SAMPLE vertices per
 * direction come first; a pass that sweeps the lead direction first
 * (lead_dir) judges the other one, before it starts, at the lead's rate. */
#define SCREEN_SAMPLE (2 * CHUNK)

static bool
screen_futile(const evaljob *j)
{
    const search *s = j->s;
    const int f = j->first;
    for (int d = 0; d < 2; d++) {
        int e = f >= 0 && j->ndone[d] == 0 ? f : d;
        if (j->ndone[e] < SCREEN_SAMPLE && j->ndone[e] < s->nq[e]) {
            return false;
        }
        double rest = s->keysum[d] - j->kdone[d];
        double rate = j->kdone[e] > 0.0 ? j->gain[e] / j->kdone[e] : 1.0;
        if (j->V[d] + rate * (rest > 0.0 ? rest : 0.0) > j->thr) {
            return false;
        }
    }
    return true;
}

/* Screening pass over one chunk: raise each vertex's lower bound with a
 * bounded best-first descent (sl2i_bvh_lower_m) and add the gain to the
 * running value; abandon once it exceeds thr. Nothing exact is stored. */
static void
lower_item(evaljob *j, int dn, size_t chunk)
{
    search *s = j->s;
    level *lv = j->lv;
    const sl2_embed *qe = s->emb[dn];
    const int m = lv->m;
    const double *wts = qe->weights;
    double *lb = s->lb[dn];
    const int32_t *order = s->order[dn];
    size_t nq = s->nq[dn];
    size_t lo = chunk * CHUNK, hi = lo + CHUNK < nq ? lo + CHUNK : nq;
    const double *key = s->key[dn];
    double acc = 0.0, kacc = 0.0;
    uint64_t vis = 0;
    double q[SL2_MAX_DIM];
    for (size_t pos = lo; pos < hi; pos++) {
        size_t i = (size_t)order[pos];
        kacc += key[i];
        if (!(wts[i] > 0.0)) {
            continue;
        }
        flip_query(qe->points + i * (size_t)qe->dim, m, j->gamma, q);
        int32_t hint = j->hint[dn] ? j->hint[dn][i] : -1;
        double l2 = sl2i_bvh_lower_m(s->tree[dn], &lv->view[dn], q, hint, j->lower_expand, &vis);
        double l = sqrt(l2) - s->tol;
        if (l > lb[i]) {
            acc += wts[i] * (l - lb[i]);
            lb[i] = l;
        }
    }
    atomic_fetch_add(&j->visits, vis);
    pthread_mutex_lock(&j->mu);
    j->V[dn] += acc;
    j->gain[dn] += acc;
    j->kdone[dn] += kacc;
    j->ndone[dn] += hi - lo;
    if (j->V[dn] > j->thr) {
        atomic_store(&j->abandoned, 1);
    } else if (screen_futile(j)) {
        atomic_store(&j->futile, 1);
    }
    pthread_mutex_unlock(&j->mu);
}

static void
eval_item(evaljob *j, int dn, size_t chunk)
{
    search *s = j->s;
    level *lv = j->lv;
    const sl2_embed *qe = s->emb[dn];
    const int m = lv->m;
    const int dim = qe->dim;
    const double *wts = qe->weights;
    const double *lb = s->lb[dn];
    const int32_t *order = s->order[dn];
    vbuf *out = &lv->cur[dn];
    size_t nq = s->nq[dn];
    size_t lo = chunk * CHUNK, hi = lo + CHUNK < nq ? lo + CHUNK : nq;
    double vsnap = 0.0;
    bool bounded = j->thr < INFINITY;
    if (bounded) {
        pthread_mutex_lock(&j->mu);
        vsnap = j->V[dn];
        pthread_mutex_unlock(&j->mu);
    }
    double acc = 0.0;
    uint64_t vis = 0, nqd = 0;
    double q[SL2_MAX_DIM];
    for (size_t pos = lo; pos < hi; pos++) {
        size_t i = j->use_order ? (size_t)order[pos] : pos;
        flip_query(qe->points + i * (size_t)dim, m, j->gamma, q);
        double lbi = j->have_lb ? lb[i] : 0.0;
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
        int32_t hint = j->hint[dn] ? j->hint[dn][i] : -1;
        sl2i_bvh_nearest_m(s->tree[dn], &lv->view[dn], q, hint, bound2, &h, &vis);
        nqd++;
        if (h.face < 0) {
            atomic_store(&j->abandoned, 1);
            break;
        }
        double d = sqrt(h.d2);
        out->d[i] = d;
        out->tri[i] = h.face;
        out->st[2 * i] = h.s;
        out->st[2 * i + 1] = h.t;
        acc += wts[i] * (d - lbi);
    }
    atomic_fetch_add(&j->visits, vis);
    atomic_fetch_add(&j->queries, nqd);
    if (bounded) {
        pthread_mutex_lock(&j->mu);
        j->V[dn] += acc;
        if (j->V[dn] > j->thr) {
            atomic_store(&j->abandoned, 1);
        }
        pthread_mutex_unlock(&j->mu);
    }
}

/* A loser usually exceeds the reference in the direction of the
 * reference's larger mean (the value is the max): that direction first.
 * The sweep over the other one is only needed by a candidate that
 * survives it, and measured on cross-class TOSCA pairs the losers of a
 * band come within 0.05% of the reference there, so that an interleaved
 * pass had all but completed the other direction for each of them. */
static int
lead_dir(const level *lv)
{
    return !lv->have_ref ? -1 : (lv->ref_val[1] > lv->ref_val[0] ? 1 : 0);
}

/* Work item k of a pass over both directions' chunks (nch[d] each).
 * first < 0: the directions interleaved, so that either can trigger
 * abandonment early; else all of direction `first`, then the other.
 * Returns the chunk, *dn its direction. */
static size_t
item_chunk(const size_t nch[2], int first, size_t k, int *dn)
{
    if (first >= 0) {
        *dn = k < nch[first] ? first : 1 - first;
        return k < nch[first] ? k : k - nch[first];
    }
    size_t both = nch[0] < nch[1] ? nch[0] : nch[1];
    if (k < 2 * both) {
        *dn = (int)(k & 1);
        return k >> 1;
    }
    *dn = nch[0] > nch[1] ? 0 : 1;
    return k - both;
}

static void
eval_worker(void *arg)
{
    evaljob *j = arg;
    for (;;) {
        if (atomic_load(&j->abandoned) || atomic_load(&j->futile)) {
            return;
        }
        size_t k = atomic_fetch_add(&j->next, 1);
        if (k >= j->nitems) {
            return;
        }
        int dn;
        size_t c = item_chunk(j->nch, j->first, k, &dn);
        if (j->lower_expand > 0) {
            lower_item(j, dn, c);
        } else {
            eval_item(j, dn, c);
        }
    }
}

/* One pass over both directions' query vertices: screening (raise the
 * lower bounds, lower_expand > 0) or exact evaluation into lv->cur. V0:
 * the lower bounds' sums the running values start from. False when the
 * pass was abandoned. */
static bool
run_pass(search *s, level *lv, uint64_t gamma, double thr, const int32_t *const hint[2], int lower_expand,
         bool have_lb, bool use_order, const double V0[2])
{
    evaljob j;
    memset(&j, 0, sizeof(j));
    j.s = s;
    j.lv = lv;
    j.gamma = gamma;
    j.thr = thr;
    j.hint[0] = hint[0];
    j.hint[1] = hint[1];
    j.lower_expand = lower_expand;
    j.first = lead_dir(lv);
    j.have_lb = have_lb;
    j.use_order = use_order;
    j.nch[0] = (s->nq[0] + CHUNK - 1) / CHUNK;
    j.nch[1] = (s->nq[1] + CHUNK - 1) / CHUNK;
    j.nitems = j.nch[0] + j.nch[1];
    atomic_init(&j.next, 0);
    atomic_init(&j.abandoned, 0);
    atomic_init(&j.futile, 0);
    atomic_init(&j.visits, 0);
    atomic_init(&j.queries, 0);
    j.V[0] = V0[0];
    j.V[1] = V0[1];
    pthread_mutex_init(&j.mu, NULL);
    pool_run(&s->pool, eval_worker, &j);
    pthread_mutex_destroy(&j.mu);
    s->visits += atomic_load(&j.visits);
    s->queries += atomic_load(&j.queries);
    return !atomic_load(&j.abandoned);
}

/* sum_i w_i x_i in vertex order (so that it never depends on threads) */
static double
weighted_sum(const double *w, const double *x, size_t n)
{
    double v = 0.0;
    for (size_t i = 0; i < n; i++) {
        v += w[i] * x[i];
    }
    return v;
}

/* Evaluate gamma at level lv into lv->cur: EV_COMPLETE (values in
 * lv->cur_val, summed in vertex order), EV_ABANDONED, or with screen_only
 * EV_SCREENED once screening has not ended it (nothing exact computed). */
enum { EV_ABANDONED = 0, EV_COMPLETE = 1, EV_SCREENED = 2 };

static int
evaluate(search *s, level *lv, uint64_t gamma, double thr, bool have_lb, double lbsum[2],
         const int32_t *const hint[2], bool use_order, bool screen_only)
{
    if (have_lb && use_order && thr < INFINITY && SCREEN_EXPAND > 0 &&
        (lv->scr_kills > 0 || lv->scr_tries < SCREEN_PROBE)) {
        /* screening: cheap lower bounds in the same order first; where
         * it works, most losing sign vectors end here, and where its
         * first SCREEN_PROBE passes end none, the group goes without */
        lv->scr_tries++;
        if (!run_pass(s, lv, gamma, thr, hint, SCREEN_EXPAND, true, true, lbsum)) {
            lv->scr_kills++;
            return EV_ABANDONED;
        }
        for (int d = 0; d < 2; d++) {
            lbsum[d] = weighted_sum(s->emb[d]->weights, s->lb[d], s->nq[d]);
        }
    }
    if (screen_only) {
        return EV_SCREENED;
    }
    const double zero[2] = {0.0, 0.0};
    if (!run_pass(s, lv, gamma, thr, hint, 0, have_lb, use_order, have_lb ? lbsum : zero)) {
        return EV_ABANDONED;
    }
    for (int d = 0; d < 2; d++) {
        lv->cur_val[d] = weighted_sum(s->emb[d]->weights, lv->cur[d].d, s->nq[d]);
    }
    return EV_COMPLETE;
}

/* Margin added to a best value before anything is abandoned: far above
 * the rounding of the sums, far below any meaningful difference. */
static inline double
margin_thr(const search *s, double best)
{
    return best + 1e-9 * best + s->tol;
}

/* A certified lower bound of a result from a computed value v >
 * cut_proof of it or of one of its sign prefixes (or from cut_thr, which
 * every abandoned candidate's bound exceeded): (v - tol) / (1 + 1e-9)
 * undoes the margin, so rounding cannot lift it above the result; never
 * below the smallest double above the cutoff (v > cut_proof proved that). */
static double
cut_bound(const search *s, double v)
{
    double lo = (v - s->tol) / (1.0 + 1e-9);
    double above = nextafter(s->cutoff, INFINITY);
    return lo > above ? lo : above;
}

/* The abandonment threshold of a candidate against best-so-far threshold
 * thr: the cutoff's when it is smaller (then *by_cut). */
static inline double
cut_min(const search *s, double thr, bool *by_cut)
{
    *by_cut = s->cut_thr < thr;
    return *by_cut ? s->cut_thr : thr;
}

/* Per-vertex lower bounds for gamma at level lv from the parent's
 * distances (floor) and the best sibling (Lipschitz); false when a
 * directed bound already exceeds thr. The two directions run in
 * parallel; each stops once its own sum exceeds thr. */
typedef struct lbjob {
    search *s;
    level *lv;
    const vbuf *parent;
    double thr;
    int dims[SL2_MAX_DIM], nd;
    double sum[2];
    bool over[2];
} lbjob;

static void
lb_dir(void *ctx, size_t dn)
{
    lbjob *j = ctx;
    search *s = j->s;
    const level *lv = j->lv;
    const sl2_embed *qe = s->emb[dn];
    const int dim = qe->dim;
    const double *wts = qe->weights;
    const double *fl = j->parent ? j->parent[dn].d : NULL;
    const double *rd = lv->ref[dn].d;
    double *lb = s->lb[dn];
    double sum = 0.0;
    j->over[dn] = false;
    for (size_t i = 0; i < s->nq[dn]; i++) {
        double b = 0.0;
        if (lv->have_ref) {
            const double *p = qe->points + i * (size_t)dim;
            double r2 = 0.0;
            for (int k = 0; k < j->nd; k++) {
                r2 += p[j->dims[k]] * p[j->dims[k]];
            }
            b = rd[i] - 2.0 * sqrt(r2) * (1.0 + 1e-12) - s->tol;
        }
        if (fl && fl[i] - s->tol > b) {
            b = fl[i] - s->tol;
        }
        if (b < 0.0) {
            b = 0.0;
        }
        lb[i] = b;
        sum += wts[i] * b;
        if (sum > j->thr) {
            j->over[dn] = true;
            return;
        }
    }
    j->sum[dn] = sum;
}

static bool
lower_bounds(search *s, level *lv, uint64_t gamma, const vbuf *parent, double thr, double lbsum[2])
{
    const int m = lv->m;
    uint64_t mask = m >= 64 ? ~(uint64_t)0 : (((uint64_t)1 << m) - 1);
    uint64_t D = (gamma ^ lv->ref_gamma) & mask;
    lbjob j;
    j.s = s;
    j.lv = lv;
    j.parent = parent;
    j.thr = thr;
    j.nd = 0;
    for (int k = 0; k < m; k++) {
        if ((D >> k) & 1u) {
            j.dims[j.nd++] = k;
        }
    }
    pool_for(&s->pool, 2, lb_dir, &j);
    if (j.over[0] || j.over[1]) {
        return false;
    }
    lbsum[0] = j.sum[0];
    lbsum[1] = j.sum[1];
    return true;
}

/* Fill base/band (see level) in direction dn from the nearest points in
 * src of the query points flipped by gamma (any sign vector with the
 * children's shared signs: the parent's or a sibling's). */
static void
split_fill(const search *s, const level *lv, int dn, const vbuf *src, uint64_t gamma, double *base,
           double *band)
{
    const int m = lv->m, w = lv->m - lv->start;
    const sl2_embed *qe = s->emb[dn], *te = s->emb[1 - dn];
    double q[SL2_MAX_DIM], y[SL2_MAX_DIM];
    for (size_t i = 0; i < s->nq[dn]; i++) {
        flip_query(qe->points + i * (size_t)qe->dim, m, gamma, q);
        surface_point(te, src[dn].tri[i], src[dn].st[2 * i], src[dn].st[2 * i + 1], m, y);
        double r2 = 0.0;
        for (int k = 0; k < lv->start; k++) {
            r2 += (q[k] - y[k]) * (q[k] - y[k]);
        }
        base[i] = r2;
        memcpy(band + i * (size_t)w, y + lv->start, (size_t)w * sizeof(double));
    }
}

/* sqrt(base + |q_band - y_band|^2): vertex i's distance to its y, for the
 * child gamma */
static inline double
split_dist(const sl2_embed *qe, const level *lv, uint64_t gamma, const double *base, const double *band,
           size_t i)
{
    const int w = lv->m - lv->start;
    const double *y = band + i * (size_t)w;
    double x[SL2_MAX_DIM];
    flip_query(qe->points + i * (size_t)qe->dim + lv->start, w, gamma >> lv->start, x);
    double r2 = base[i];
    for (int k = 0; k < w; k++) {
        r2 += (x[k] - y[k]) * (x[k] - y[k]);
    }
    return sqrt(r2);
}

/* split_dist for every child c < nc (<= SPLIT_MAX) of the band at once:
 * d[c] is split_dist of the child whose band signs are c, to the bit (the
 * same squares, added to base in the same order), with the band's squares
 * formed once per sign instead of once per child. */
#define SPLIT_MAX 16

static inline void
split_all(const sl2_embed *qe, const level *lv, const double *base, const double *band, size_t i,
          int nc, double *d)
{
    const int w = lv->m - lv->start;
    const double *y = band + i * (size_t)w;
    const double *p = qe->points + i * (size_t)qe->dim + lv->start;
    double t[SL2_MAX_DIM][2];
    for (int k = 0; k < w; k++) {
        double x0 = p[k], x1 = -p[k];
        t[k][0] = (x0 - y[k]) * (x0 - y[k]);
        t[k][1] = (x1 - y[k]) * (x1 - y[k]);
    }
    for (int c = 0; c < nc; c++) {
        double r2 = base[i];
        for (int k = 0; k < w; k++) {
            r2 += t[k][(c >> k) & 1];
        }
        d[c] = sqrt(r2);
    }
}

/* The children of lv's band (2^(m - start)), or 0 when there are more
 * than SPLIT_MAX */
static inline int
split_children(const level *lv)
{
    int w = lv->m - lv->start;
    return w <= 4 && (1 << w) <= SPLIT_MAX ? 1 << w : 0;
}

/* Fill s->sdist[dn] for lv's current best sibling (its sib arrays filled)
 * unless it holds them already. */
static void
sib_dists(search *s, const level *lv, int dn)
{
    if (s->sd_lv[dn] == lv && s->sd_gen[dn] == lv->sib_gen) {
        return;
    }
    const int nc = split_children(lv);
    const sl2_embed *qe = s->emb[dn];
    const size_t nq = s->nq[dn];
    double *sd = s->sdist[dn], d[SPLIT_MAX];
    for (size_t i = 0; i < nq; i++) {
        split_all(qe, lv, lv->sib_base[dn], lv->sib_band[dn], i, nc, d);
        for (int c = 0; c < nc; c++) {
            sd[(size_t)c * nq + i] = d[c];
        }
    }
    s->sd_lv[dn] = lv;
    s->sd_gen[dn] = lv->sib_gen;
}

/* gamma's row of s->sdist[dn] (a child of lv's band) */
static inline const double *
sdist_row(const search *s, const level *lv, int dn, uint64_t gamma)
{
    uint64_t c = (gamma >> lv->start) & (uint64_t)(split_children(lv) - 1);
    return s->sdist[dn] + (size_t)c * s->nq[dn];
}

/* That row when s->sdist holds lv's current best sibling's distances
 * (else NULL: call split_dist) */
static inline const double *
sib_row(const search *s, const level *lv, int dn, uint64_t gamma)
{
    bool held = s->sdist[dn] && split_children(lv) && lv->sib_ok && s->sd_lv[dn] == lv &&
                s->sd_gen[dn] == lv->sib_gen;
    return held ? sdist_row(s, lv, dn, gamma) : NULL;
}

/* An exact pass without a threshold (a level's first candidate) ends
 * nowhere, so its vertices may come in any order: in the order of their
 * hints' positions in the tree (the leaves'), queries that follow one
 * another walk the same nodes, which then stay in cache. The values are
 * stored per vertex and summed in vertex order as before. */
#define LOCAL_SHIFT 2

typedef struct locjob {
    search *s;
    const int32_t *hint[2];
} locjob;

/* face h's bucket: its slot's, counted from 1 (0: no hint) */
static inline size_t
hint_bucket(const sl2i_bvh *t, int32_t h)
{
    return h >= 0 && (size_t)h < t->nt ? ((size_t)t->slot[h] >> LOCAL_SHIFT) + 1 : 0;
}

static void
local_dir(void *ctx, size_t dn)
{
    locjob *j = ctx;
    search *s = j->s;
    const sl2i_bvh *t = s->tree[dn];
    const size_t nq = s->nq[dn], nb = (t->nt >> LOCAL_SHIFT) + 3; /* bucket 0: no hint */
    int32_t *cnt = s->lcount[dn], *order = s->order[dn];
    const int32_t *h = j->hint[dn];
    memset(cnt, 0, nb * sizeof(int32_t));
    for (size_t i = 0; i < nq; i++) {
        cnt[hint_bucket(t, h[i]) + 1]++;
    }
    for (size_t b = 1; b < nb; b++) {
        cnt[b] += cnt[b - 1];
    }
    for (size_t i = 0; i < nq; i++) {
        order[cnt[hint_bucket(t, h[i])]++] = (int32_t)i;
    }
}

static void
local_order(search *s, const int32_t *const hint[2])
{
    locjob j = {s, {hint[0], hint[1]}};
    pool_for(&s->pool, 2, local_dir, &j);
}

/* Process first the query vertices whose term can rise most above its
 * lower bound (A_i (ub_i - lb_i), ub_i the distance to a known nearby
 * surface point: the best sibling's or the parent's nearest point), so
 * that a losing sign vector is abandoned early. Only the order of work
 * changes; sums are still formed in vertex order. The order is a bucket
 * sort by half-octaves of the key (O(N), stable, deterministic): only the
 * first few hundred vertices matter, and only roughly. */
#define ORDER_BUCKETS 64

typedef struct ordjob {
    search *s;
    level *lv;
    uint64_t gamma;
    bool sib; /* the known points are the best sibling's (else the parent's) */
} ordjob;

/* order: the n vertices by decreasing key (>= 0, largest kmax), bucket
 * b = floor(-2 log2(key / kmax)) clamped, 0 holding the largest; bk:
 * scratch */
static void
bucket_order(const double *key, double kmax, size_t n, uint8_t *bk, int32_t *order)
{
    size_t cnt[ORDER_BUCKETS + 1] = {0};
    for (size_t i = 0; i < n; i++) {
        int b = ORDER_BUCKETS - 1;
        if (key[i] > 0.0 && kmax > 0.0) {
            double l = -2.0 * log2(key[i] / kmax);
            b = l < (double)(ORDER_BUCKETS - 1) ? (int)l : ORDER_BUCKETS - 1;
        }
        bk[i] = (uint8_t)b;
        cnt[b + 1]++;
    }
    for (int b = 0; b < ORDER_BUCKETS; b++) {
        cnt[b + 1] += cnt[b];
    }
    for (size_t i = 0; i < n; i++) {
        order[cnt[bk[i]]++] = (int32_t)i;
    }
}

static void
order_dir(void *ctx, size_t dn)
{
    ordjob *j = ctx;
    search *s = j->s;
    level *lv = j->lv;
    const sl2_embed *qe = s->emb[dn];
    if (j->sib && !lv->sib_ok) {
        split_fill(s, lv, (int)dn, lv->ref, lv->ref_gamma, lv->sib_base[dn], lv->sib_band[dn]);
    }
    const double *base = j->sib ? lv->sib_base[dn] : lv->par_base[dn];
    const double *band = j->sib ? lv->sib_band[dn] : lv->par_band[dn];
    const double *row = NULL;
    if (j->sib && s->sdist[dn] && split_children(lv)) {
        sib_dists(s, lv, (int)dn);
        row = sdist_row(s, lv, (int)dn, j->gamma);
    }
    double *key = s->key[dn];
    uint8_t *bk = s->bucket[dn];
    double kmax = 0.0, ksum = 0.0;
    for (size_t i = 0; i < s->nq[dn]; i++) {
        double dist = row ? row[i] : split_dist(qe, lv, j->gamma, base, band, i);
        double k = qe->weights[i] * (dist - s->lb[dn][i]);
        k = k > 0.0 ? k : 0.0;
        key[i] = k;
        ksum += k;
        kmax = k > kmax ? k : kmax;
    }
    s->keysum[dn] = ksum;
    bucket_order(key, kmax, s->nq[dn], bk, s->order[dn]);
}

/* both directions in parallel; sib: order by the distances to the best
 * sibling's nearest points (else the parent's, split by children()) */
static void
order_vertices(search *s, level *lv, uint64_t gamma, bool sib)
{
    ordjob j = {s, lv, gamma, sib};
    if (sib && !lv->sib_ok) {
        lv->sib_gen++; /* order_dir refills the sib arrays */
    }
    pool_for(&s->pool, 2, order_dir, &j);
    if (sib) {
        lv->sib_ok = true;
    }
}

/* Upper bound of gamma's value from the parent's nearest points (split
 * by children()). */
static double
upper_bound(search *s, const level *lv, uint64_t gamma)
{
    double ub = 0.0;
    for (int dn = 0; dn < 2; dn++) {
        const sl2_embed *qe = s->emb[dn];
        double sum = 0.0;
        for (size_t i = 0; i < s->nq[dn]; i++) {
            sum += qe->weights[i] * split_dist(qe, lv, gamma, lv->par_base[dn], lv->par_band[dn], i);
        }
        if (sum > ub) {
            ub = sum;
        }
    }
    return ub;
}

static void
swap_vbuf(vbuf *x, vbuf *y)
{
    vbuf t = *x;
    *x = *y;
    *y = t;
}

enum { ABANDONED = 0, COMPLETE_REF = 1, COMPLETE = 2, DEFERRED = 3 };

/* Whether lv's candidates can be deferred to a group evaluation: slots,
 * a reference to beat, and a band the group query takes. */
static bool
can_defer(const search *s, const level *lv)
{
    return s->nslots > 0 && lv->have_ref && (lv->settled || lv->start > 0) && (lv->start & 3) == 0 &&
           lv->m - lv->start <= 4 && s->ndefer < s->nslots;
}

/* A completed evaluation (values in vals, results in res) against the
 * level's reference; the better one (ties: the lower gamma) becomes it,
 * res then holding the old reference's buffers. */
static bool
beats_ref(const level *lv, uint64_t gamma, const double vals[2])
{
    double v = fmax(vals[0], vals[1]);
    double r = fmax(lv->ref_val[0], lv->ref_val[1]);
    return !lv->have_ref || v < r || (v == r && gamma < lv->ref_gamma);
}

static bool
take_if_better(level *lv, uint64_t gamma, const double vals[2], vbuf res[2])
{
    if (beats_ref(lv, gamma, vals)) {
        swap_vbuf(&res[0], &lv->ref[0]);
        swap_vbuf(&res[1], &lv->ref[1]);
        lv->ref_val[0] = vals[0];
        lv->ref_val[1] = vals[1];
        lv->have_ref = true;
        lv->sib_ok = false;
        lv->ref_gamma = gamma;
        return true;
    }
    return false;
}

/* Evaluate one sign vector at level lv (children of `parent`, NULL at the
 * first level) unless bounds prove it exceeds thr. A complete evaluation
 * that beats the best sibling becomes the level's reference. defer: a
 * candidate that screening does not end is left for evaluate_group
 * (DEFERRED) when the level allows it. ub: an upper bound of its value
 * (children()'s key; INFINITY: none). */
static int
consider(search *s, level *lv, uint64_t gamma, const vbuf *parent, double thr, bool defer, double ub)
{
    s->sign_vectors++;
    double lbsum[2] = {0.0, 0.0};
    bool have_lb = lv->have_ref || parent;
    if (have_lb && !lower_bounds(s, lv, gamma, parent, thr, lbsum)) {
        s->pruned++;
        lv->settled = lv->have_ref;
        return ABANDONED;
    }
    /* Passes without a threshold (no screening, in cache order), where
     * one would gain little: (1) a candidate whose upper bound is below
     * thr (with a margin far above the bound's rounding) cannot be
     * abandoned; (2) under a cutoff, FBS's (defer's) first candidate of a
     * level whose upper bound is within NEAR_CUT of the threshold: were it
     * abandoned, it would be late, and its siblings would then have no
     * reference to be bounded by, only the parent; evaluated, it is that
     * reference. Neither once candidates are deferred: they were all given
     * the reference of the moment, which this one could replace. Only the
     * work changes: a result <= the cutoff is the same, one above it is
     * proven as before. */
    if (thr < INFINITY && s->ndefer == 0 &&
        (ub + 1e-9 * ub + s->tol < thr || (defer && !lv->have_ref && ub < NEAR_CUT * thr))) {
        thr = INFINITY;
    }
    const vbuf *src = lv->have_ref ? lv->ref : parent;
    const int32_t *hint[2] = {src ? src[0].tri : NULL, src ? src[1].tri : NULL};
    bool use_order = have_lb && src && thr < INFINITY;
    if (use_order) {
        order_vertices(s, lv, gamma, lv->have_ref);
    }
    defer = defer && use_order && can_defer(s, lv);
    /* with hints (src) but no order, there is no threshold (nor
     * screening): the cache's order */
    bool local = !use_order && src;
    if (local) {
        local_order(s, hint);
    }
    int ev = evaluate(s, lv, gamma, thr, have_lb, lbsum, hint, use_order || local, defer);
    if (ev == EV_ABANDONED) {
        s->pruned++;
        lv->settled = lv->have_ref;
        return ABANDONED;
    }
    if (ev == EV_SCREENED) {
        int g = s->ndefer++;
        s->deferred++;
        s->dgamma[g] = gamma;
        for (int d = 0; d < 2; d++) {
            memcpy(s->dlb[g][d], s->lb[d], s->nq[d] * sizeof(double));
            /* the group's order: the vertices' keys (what a term can add
             * to a candidate's value) summed over the candidates
             * (measured: dividing each key by what its candidate still
             * needs was no better) */
            double *gk = s->gkey[d];
            const double *k = s->key[d];
            for (size_t i = 0; i < s->nq[d]; i++) {
                gk[i] = g == 0 ? k[i] : gk[i] + k[i];
            }
        }
        return DEFERRED;
    }
    bool better = take_if_better(lv, gamma, lv->cur_val, lv->cur);
    lv->settled = !better;
    return better ? COMPLETE_REF : COMPLETE;
}

/* ------------------------------------------------- deferred candidates
 *
 * Where screening cannot end a level's losing candidates (their flipped
 * points are about as far from the other surface as the winner's: every
 * cross-class pair), each would need a long exact pass of its own. They
 * are deferred and evaluated together: one pass over the vertices in the
 * order of their summed keys, one group query per vertex for all
 * candidates still alive (sl2i_bvh_nearest_group: the coordinates before
 * the band are shared), each candidate with its own lower bounds, budget
 * and running value, abandoned as it would be alone. A candidate that
 * completes has exactly the values it would have alone; the winner is the
 * same (the smallest value, ties to the lower gamma). Without the
 * reference changing in between, all were given the same threshold. */
typedef struct grpjob {
    search *s;
    level *lv;
    double thr;
    const int32_t *hint[2];
    size_t nch[2], nitems;
    int first;               /* item_chunk's order */
    atomic_size_t next;
    atomic_uint gone; /* bit g: slot g abandoned */
    pthread_mutex_t mu;
    double V[SL2I_GROUP_MAX][2];
    /* U: upper bounds of the directed means (computed terms plus the
     * known points' distances of the rest); a candidate whose value is
     * proven above the margin of another's U cannot win, so thr drops to
     * the smallest U's margin as candidates progress, as it would drop in
     * turn for candidates evaluated one by one */
    double U[SL2I_GROUP_MAX][2];
    atomic_uint_fast64_t visits, queries;
} grpjob;

/* min(thr, the margin of the smallest upper bound of a candidate alive);
 * under j->mu */
static double
group_thr(const grpjob *j, uint32_t gone)
{
    double t = j->thr;
    for (int g = 0; g < j->s->ndefer; g++) {
        if (!((gone >> g) & 1u)) {
            double u = margin_thr(j->s, fmax(j->U[g][0], j->U[g][1]));
            t = u < t ? u : t;
        }
    }
    return t;
}

static void
group_item(grpjob *j, int dn, size_t chunk)
{
    search *s = j->s;
    level *lv = j->lv;
    const sl2_embed *qe = s->emb[dn];
    const int m = lv->m, dim = qe->dim, K = s->ndefer;
    const uint32_t allk = (1u << K) - 1u;
    const double *wts = qe->weights;
    const int32_t *order = s->order[dn];
    size_t nq = s->nq[dn];
    size_t lo = chunk * CHUNK, hi = lo + CHUNK < nq ? lo + CHUNK : nq;
    uint32_t alive = ~atomic_load(&j->gone) & allk;
    if (!alive) {
        return;
    }
    double vsnap[SL2I_GROUP_MAX], acc[SL2I_GROUP_MAX] = {0}, uacc[SL2I_GROUP_MAX] = {0};
    pthread_mutex_lock(&j->mu);
    for (int g = 0; g < K; g++) {
        vsnap[g] = j->V[g][dn];
    }
    const double thr = group_thr(j, atomic_load(&j->gone));
    pthread_mutex_unlock(&j->mu);
    uint32_t lost = 0;
    uint64_t vis = 0, nqd = 0;
    double rows[SL2I_GROUP_MAX * SL2_MAX_DIM], b2[SL2I_GROUP_MAX];
    int slot[SL2I_GROUP_MAX];
    sl2i_hit hits[SL2I_GROUP_MAX];
    const double *srow[SL2I_GROUP_MAX];
    for (int g = 0; g < K; g++) {
        srow[g] = sib_row(s, lv, dn, s->dgamma[g]);
    }
    for (size_t pos = lo; pos < hi && alive; pos++) {
        size_t i = (size_t)order[pos];
        int nk = 0;
        for (uint32_t mm = alive; mm; mm &= mm - 1) {
            int g = __builtin_ctz(mm);
            flip_query(qe->points + i * (size_t)dim, m, s->dgamma[g], rows + (size_t)nk * (size_t)m);
            double bound2 = INFINITY;
            if (wts[i] > 0.0) {
                double budget = s->dlb[g][dn][i] + (thr - (vsnap[g] + acc[g])) / wts[i];
                budget = budget > 0.0 ? budget : 0.0;
                bound2 = budget * budget;
            }
            b2[nk] = bound2;
            slot[nk++] = g;
        }
        int32_t hint = j->hint[dn] ? j->hint[dn][i] : -1;
        sl2i_bvh_nearest_group(s->tree[dn], &lv->view[dn], lv->start, nk, rows, (size_t)m, hint, b2, hits, &vis);
        nqd += (uint64_t)nk;
        for (int t = 0; t < nk; t++) {
            int g = slot[t];
            if (hits[t].face < 0) {
                alive &= ~(1u << g);
                lost |= 1u << g;
                continue;
            }
            vbuf *out = &s->dres[g][dn];
            double d = sqrt(hits[t].d2);
            out->d[i] = d;
            out->tri[i] = hits[t].face;
            acc[g] += wts[i] * (d - s->dlb[g][dn][i]);
            double sd = srow[g] ? srow[g][i]
                                : split_dist(qe, lv, s->dgamma[g], lv->sib_base[dn], lv->sib_band[dn], i);
            uacc[g] += wts[i] * (d - sd);
        }
    }
    atomic_fetch_add(&j->visits, vis);
    atomic_fetch_add(&j->queries, nqd);
    pthread_mutex_lock(&j->mu);
    uint32_t over = lost | atomic_load(&j->gone);
    for (int g = 0; g < K; g++) {
        if (!((over >> g) & 1u)) {
            j->V[g][dn] += acc[g];
            j->U[g][dn] += uacc[g];
        }
    }
    const double t2 = group_thr(j, over);
    for (int g = 0; g < K; g++) {
        if (!((over >> g) & 1u) && (j->V[g][0] > t2 || j->V[g][1] > t2)) {
            over |= 1u << g;
        }
    }
    atomic_fetch_or(&j->gone, over);
    pthread_mutex_unlock(&j->mu);
}

static void
group_worker(void *arg)
{
    grpjob *j = arg;
    const uint32_t allk = (1u << j->s->ndefer) - 1u;
    for (;;) {
        if ((atomic_load(&j->gone) & allk) == allk) {
            return;
        }
        size_t k = atomic_fetch_add(&j->next, 1);
        if (k >= j->nitems) {
            return;
        }
        int dn;
        size_t c = item_chunk(j->nch, j->first, k, &dn);
        group_item(j, dn, c);
    }
}

typedef struct gordjob {
    search *s;
} gordjob;

static void
group_order_dir(void *ctx, size_t dn)
{
    search *s = ((gordjob *)ctx)->s;
    double kmax = 0.0;
    for (size_t i = 0; i < s->nq[dn]; i++) {
        kmax = s->gkey[dn][i] > kmax ? s->gkey[dn][i] : kmax;
    }
    bucket_order(s->gkey[dn], kmax, s->nq[dn], s->bucket[dn], s->order[dn]);
}

typedef struct wpjob {
    search *s;
    level *lv;
    int g;
} wpjob;

static void
winner_points(void *ctx, size_t dn)
{
    wpjob *j = ctx;
    const search *s = j->s;
    const sl2_embed *qe = s->emb[dn];
    const vbuf *r = &s->dres[j->g][dn];
    double *st = j->lv->cur[dn].st;
    double q[SL2_MAX_DIM];
    for (size_t i = 0; i < s->nq[dn]; i++) {
        flip_query(qe->points + i * (size_t)qe->dim, j->lv->m, s->dgamma[j->g], q);
        sl2i_bvh_face_point(s->tree[dn], &j->lv->view[dn], q, r->tri[i], &st[2 * i], &st[2 * i + 1]);
    }
}

/* Evaluate the s->ndefer deferred candidates of lv against thr; the ones
 * that complete compete for the reference in deferral order. Returns
 * the number abandoned. */
static int
evaluate_group(search *s, level *lv, double thr)
{
    const int K = s->ndefer;
    gordjob oj = {s};
    pool_for(&s->pool, 2, group_order_dir, &oj);
    grpjob j;
    memset(&j, 0, sizeof(j));
    j.s = s;
    j.lv = lv;
    j.thr = thr;
    j.first = lead_dir(lv);
    j.hint[0] = lv->ref[0].tri;
    j.hint[1] = lv->ref[1].tri;
    j.nch[0] = (s->nq[0] + CHUNK - 1) / CHUNK;
    j.nch[1] = (s->nq[1] + CHUNK - 1) / CHUNK;
    j.nitems = j.nch[0] + j.nch[1];
    atomic_init(&j.next, 0);
    atomic_init(&j.gone, 0);
    atomic_init(&j.visits, 0);
    atomic_init(&j.queries, 0);
    for (int g = 0; g < K; g++) {
        for (int d = 0; d < 2; d++) {
            j.V[g][d] = weighted_sum(s->emb[d]->weights, s->dlb[g][d], s->nq[d]);
            j.U[g][d] = 0.0;
            const double *row = sib_row(s, lv, d, s->dgamma[g]);
            for (size_t i = 0; i < s->nq[d]; i++) {
                const sl2_embed *qe = s->emb[d];
                double sd = row ? row[i] : split_dist(qe, lv, s->dgamma[g], lv->sib_base[d], lv->sib_band[d], i);
                j.U[g][d] += s->emb[d]->weights[i] * sd;
            }
            if (j.V[g][d] > thr) {
                atomic_fetch_or(&j.gone, 1u << g);
            }
        }
    }
    pthread_mutex_init(&j.mu, NULL);
    pool_run(&s->pool, group_worker, &j);
    pthread_mutex_destroy(&j.mu);
    s->visits += atomic_load(&j.visits);
    s->queries += atomic_load(&j.queries);
    uint32_t gone = atomic_load(&j.gone);
    int abandoned = 0;
    bool won = false;
    for (int g = 0; g < K; g++) {
        if ((gone >> g) & 1u) {
            s->pruned++;
            abandoned++;
            continue;
        }
        double vals[2];
        for (int d = 0; d < 2; d++) {
            vals[d] = weighted_sum(s->emb[d]->weights, s->dres[g][d].d, s->nq[d]);
        }
        if (!beats_ref(lv, s->dgamma[g], vals)) {
            continue;
        }
        /* the new reference: its nearest points from its faces, into the
         * level's scratch evaluation (lv->cur is not needed any more) */
        pool_for(&s->pool, 2, winner_points, &(wpjob){s, lv, g});
        vbuf res[2];
        for (int d = 0; d < 2; d++) {
            res[d] = (vbuf){s->dres[g][d].d, s->dres[g][d].tri, lv->cur[d].st};
        }
        take_if_better(lv, s->dgamma[g], vals, res);
        won = true;
        for (int d = 0; d < 2; d++) {
            s->dres[g][d].d = res[d].d;
            s->dres[g][d].tri = res[d].tri;
            lv->cur[d].st = res[d].st;
        }
    }
    s->deferred_won += won;
    return abandoned;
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

typedef struct ubjob {
    search *s;
    level *lv;
    const vbuf *parent;
    uint64_t pgamma;
    cand *cs;
} ubjob;

static void
ub_item(void *ctx, size_t c)
{
    ubjob *j = ctx;
    j->cs[c].key = upper_bound(j->s, j->lv, j->cs[c].gamma);
}

static void
par_item(void *ctx, size_t dn)
{
    ubjob *j = ctx;
    split_fill(j->s, j->lv, (int)dn, j->parent, j->pgamma, j->lv->par_base[dn], j->lv->par_band[dn]);
}

/* Direction dn's sums of upper_bound for every child at once (sum[dn][c],
 * each formed in vertex order as upper_bound forms it), after its split. */
typedef struct ubsumjob {
    search *s;
    level *lv;
    const vbuf *parent;
    uint64_t pgamma;
    int nc;
    double sum[2][SPLIT_MAX];
} ubsumjob;

static void
ubsum_dir(void *ctx, size_t dn)
{
    ubsumjob *j = ctx;
    search *s = j->s;
    const level *lv = j->lv;
    split_fill(s, lv, (int)dn, j->parent, j->pgamma, lv->par_base[dn], lv->par_band[dn]);
    const sl2_embed *qe = s->emb[dn];
    double sum[SPLIT_MAX] = {0}, d[SPLIT_MAX];
    for (size_t i = 0; i < s->nq[dn]; i++) {
        split_all(qe, lv, lv->par_base[dn], lv->par_band[dn], i, j->nc, d);
        for (int c = 0; c < j->nc; c++) {
            sum[c] += qe->weights[i] * d[c];
        }
    }
    memcpy(j->sum[dn], sum, sizeof(sum));
}

/* The children of pgamma at level lv, most promising first (the upper
 * bounds computed in parallel, one child per thread at a time). */
static size_t
children(search *s, level *lv, uint64_t pgamma, const vbuf *parent, cand *cs)
{
    size_t nc = (size_t)1 << (lv->m - lv->start);
    for (size_t c = 0; c < nc; c++) {
        cs[c].gamma = pgamma | ((uint64_t)c << lv->start);
        cs[c].key = (double)c;
    }
    lv->sib_ok = false;
    lv->scr_tries = lv->scr_kills = 0;
    lv->settled = false;
    if (parent && split_children(lv) == (int)nc) {
        /* cs[c] is still child c here */
        ubsumjob j = {s, lv, parent, pgamma, (int)nc, {{0}}};
        pool_for(&s->pool, 2, ubsum_dir, &j);
        for (size_t c = 0; c < nc; c++) {
            double ub = 0.0;
            for (int dn = 0; dn < 2; dn++) {
                ub = j.sum[dn][c] > ub ? j.sum[dn][c] : ub;
            }
            cs[c].key = ub;
        }
    } else if (parent) {
        ubjob j = {s, lv, parent, pgamma, cs};
        pool_for(&s->pool, 2, par_item, &j);
        pool_for(&s->pool, nc, ub_item, &j);
    }
    qsort(cs, nc, sizeof(cand), cand_cmp);
    return nc;
}

static sl2_status
report(search *s, sl2_error *err)
{
    if (s->progress && s->progress(s->progress_user, s->total > 0 ? s->covered / s->total : 1.0)) {
        return SL2_ERR(err, SL2_ECANCELED, NULL, "the sign search was canceled by the caller");
    }
    return SL2_OK;
}

/* After FBS level lv under a cutoff: true (s->above, s->above_bound set)
 * when the final FBS value is proven to exceed the cutoff. Every value
 * computed at a level bounds the final value of its completions from
 * below. A candidate abandoned against cut_thr (cut_any) has a value above
 * cut_proof by the margin, so a winner <= cut_proof is the winner of the
 * run without cutoff; a level with no winner, or a winner > cut_proof,
 * proves the final value > cutoff. At the last level a winner with no
 * candidate abandoned against the cutoff is the exact result itself. */
static bool
fbs_above(search *s, const level *lv, bool cut_any, bool last)
{
    if (!(s->cut_thr < INFINITY)) {
        return false;
    }
    if (!lv->have_ref) {
        s->above = true;
        s->above_bound = cut_bound(s, s->cut_thr);
        return true;
    }
    double v = fmax(lv->ref_val[0], lv->ref_val[1]);
    if (!(v > s->cut_proof) || (last && !cut_any)) {
        return false;
    }
    s->above = true;
    s->above_bound = cut_bound(s, cut_any ? fmin(v, s->cut_thr) : v);
    return true;
}

/* Frequency band-wise search (greedy over the levels). Sets the global
 * best, or s->above when it stopped at the cutoff. keep_trees: leave every
 * level's trees for a later exhaustive pass. */
static sl2_status
run_fbs(search *s, bool keep_trees, sl2_error *err)
{
    cand *cs = sl2i_malloc_array((size_t)1 << (s->lev[0].m - s->lev[0].start), sizeof(cand));
    if (!cs) {
        return SL2_ENOMEM_ERR(err, "the sign candidates");
    }
    sl2_status st = SL2_OK;
    const vbuf *parent = NULL;
    uint64_t pgamma = 0;
    for (int k = 0; k < s->nlev && st == SL2_OK; k++) {
        level *lv = &s->lev[k];
        /* without keep_trees the previous level's views are done with */
        level *prev = !keep_trees && k > 0 ? &s->lev[k - 1] : NULL;
        if ((st = level_trees(s, lv, prev, err)) != SL2_OK) {
            break;
        }
        lv->have_ref = false;
        bool cut_any = false;
        size_t nc = children(s, lv, pgamma, parent, cs);
        for (size_t c = 0; c < nc; c++) {
            double thr = lv->have_ref ? margin_thr(s, fmax(lv->ref_val[0], lv->ref_val[1])) : INFINITY;
            bool by_cut;
            thr = cut_min(s, thr, &by_cut);
            double ub = parent ? cs[c].key : INFINITY;
            if (consider(s, lv, cs[c].gamma, parent, thr, true, ub) == ABANDONED && by_cut) {
                cut_any = true;
            }
            s->covered += 1.0;
            if ((st = report(s, err)) != SL2_OK) {
                break;
            }
        }
        if (st == SL2_OK && s->ndefer > 0) {
            /* the reference has not changed since the first deferral, so
             * every deferred candidate was given this threshold */
            bool by_cut;
            double thr = cut_min(s, margin_thr(s, fmax(lv->ref_val[0], lv->ref_val[1])), &by_cut);
            if (evaluate_group(s, lv, thr) > 0 && by_cut) {
                cut_any = true;
            }
            if ((st = report(s, err)) != SL2_OK) {
                break;
            }
        }
        s->ndefer = 0;
        parent = lv->ref;
        pgamma = lv->ref_gamma;
        if (st == SL2_OK && fbs_above(s, lv, cut_any, k == s->nlev - 1)) {
            break;
        }
    }
    if (st == SL2_OK && !s->above) {
        level *last = &s->lev[s->nlev - 1];
        s->have_best = true;
        s->best_gamma = last->ref_gamma;
        s->best_ab = last->ref_val[0];
        s->best_ba = last->ref_val[1];
        s->best = fmax(s->best_ab, s->best_ba);
    }
    sl2i_free(cs);
    return st;
}

/* Exhaustive search as depth-first branch-and-bound over the levels: a
 * prefix whose value in m_k dimensions exceeds the best complete value is
 * a lower bound for all its completions, so its subtree is skipped. */
static sl2_status
expand(search *s, int k, uint64_t pgamma, const vbuf *parent, cand *cbuf, sl2_error *err)
{
    level *lv = &s->lev[k];
    /* an FBS pass stopped at the cutoff has not built the later levels */
    sl2_status st = level_trees(s, lv, NULL, err);
    if (st != SL2_OK) {
        return st;
    }
    cand *cs = cbuf + ((size_t)k << (s->lev[0].m - s->lev[0].start));
    size_t nc = children(s, lv, pgamma, parent, cs);
    lv->have_ref = false;
    double leaves = ldexp(1.0, s->n - lv->m);
    for (size_t c = 0; c < nc && st == SL2_OK; c++) {
        uint64_t g = cs[c].gamma;
        bool by_cut;
        double ub = parent ? cs[c].key : INFINITY;
        int r = consider(s, lv, g, parent, cut_min(s, margin_thr(s, s->best), &by_cut), false, ub);
        if (r == ABANDONED) {
            s->cut_any |= by_cut;
            s->covered += leaves;
        } else if (k == s->nlev - 1) {
            s->covered += 1.0;
            const double *vals = r == COMPLETE_REF ? lv->ref_val : lv->cur_val;
            double v = fmax(vals[0], vals[1]);
            if (v < s->best || (v == s->best && g < s->best_gamma)) {
                s->best = v;
                s->best_gamma = g;
                s->best_ab = vals[0];
                s->best_ba = vals[1];
            }
        } else {
            const vbuf *child = r == COMPLETE_REF ? lv->ref : lv->cur;
            st = expand(s, k + 1, g, child, cbuf, err);
            /* the recursion does not touch this level, but a sibling
             * evaluated next overwrites lv->cur: nothing else refers to it */
        }
        if (st == SL2_OK) {
            st = report(s, err);
        }
    }
    return st;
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
search_init(search *s, const sl2_embed *a, const sl2_embed *b, int n, int n0, int threads,
            sl2_error *err)
{
    memset(s, 0, sizeof(*s));
    s->emb[0] = a;
    s->emb[1] = b;
    s->nq[0] = a->nv;
    s->nq[1] = b->nv;
    s->n = n;
    s->scale = a->scale > b->scale ? a->scale : b->scale;
    s->tol = 1e-11 * s->scale;
    s->cutoff = s->cut_proof = s->cut_thr = INFINITY;
    s->nlev = (n + n0 - 1) / n0;
    s->lev = sl2i_calloc((size_t)s->nlev, sizeof(level));
    bool ok = s->lev != NULL;
    for (int k = 0; ok && k < s->nlev; k++) {
        s->lev[k].start = k * n0;
        s->lev[k].m = s->lev[k].start + n0 < n ? s->lev[k].start + n0 : n;
    }
    /* FBS levels whose band is a group's shape (a whole block of 4 or the
     * last, shorter one: n0 = 4) defer the candidates that screening
     * cannot end and evaluate them together */
    s->nslots = 0;
    if (ok && n0 == 4) {
        s->nslots = (1 << n0) - 1;
    }
    /* every child's distance to the best sibling's points (sdist) where
     * a band has at most SPLIT_MAX children */
    s->nsplit = ok && n0 <= 4 && (1 << n0) <= SPLIT_MAX ? 1 << n0 : 0;
    /* count, allocate, carve (mesh sizes are bounded by the readers'
     * limits, far below an overflow of the total) */
    carver c = {NULL, 0};
    for (int pass = 0; ok && pass < 2; pass++) {
        for (int k = 0; k < s->nlev; k++) {
            level *lv = &s->lev[k];
            size_t w = (size_t)(lv->m - lv->start);
            for (int d = 0; d < 2; d++) {
                vbuf_carve(&c, &lv->cur[d], s->nq[d]);
                vbuf_carve(&c, &lv->ref[d], s->nq[d]);
                lv->par_base[d] = carve(&c, s->nq[d], sizeof(double));
                lv->par_band[d] = carve(&c, s->nq[d], w * sizeof(double));
                lv->sib_base[d] = carve(&c, s->nq[d], sizeof(double));
                lv->sib_band[d] = carve(&c, s->nq[d], w * sizeof(double));
            }
        }
        for (int g = 0; g < s->nslots; g++) {
            for (int d = 0; d < 2; d++) {
                s->dlb[g][d] = carve(&c, s->nq[d], sizeof(double));
                /* distances and faces only: the winner's points are
                 * recomputed from its faces (evaluate_group) */
                s->dres[g][d].d = carve(&c, s->nq[d], sizeof(double));
                s->dres[g][d].tri = carve(&c, s->nq[d], sizeof(int32_t));
                s->dres[g][d].st = NULL;
            }
        }
        for (int d = 0; d < 2; d++) {
            if (s->nsplit > 0) {
                s->sdist[d] = carve(&c, s->nq[d], (size_t)s->nsplit * sizeof(double));
            }
            if (s->nslots > 0) {
                s->gkey[d] = carve(&c, s->nq[d], sizeof(double));
            }
            s->lb[d] = carve(&c, s->nq[d], sizeof(double));
            s->lcount[d] = carve(&c, (s->emb[1 - d]->nf >> LOCAL_SHIFT) + 3, sizeof(int32_t));
            s->order[d] = carve(&c, s->nq[d], sizeof(int32_t));
            s->key[d] = carve(&c, s->nq[d], sizeof(double));
            s->bucket[d] = carve(&c, s->nq[d], sizeof(uint8_t));
        }
        if (pass == 0) {
            s->arena = sl2i_malloc_big(c.used, 1);
            ok = s->arena != NULL;
            c.base = s->arena;
            c.used = 0;
        }
    }
    if (!ok) {
        search_free(s);
        return SL2_ENOMEM_ERR(err, "per-vertex distances");
    }
    int t = resolve_threads(threads);
    size_t useful = (a->nv + b->nv) / CHUNK + 1;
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
    search_free(s);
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
    if (opts->n0 > 16) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "band width n0 = %d means 2^%d sign vectors per band; use n0 <= 16", opts->n0, opts->n0);
    }
    if (opts->method != SL2_SEARCH_FBS && opts->method != SL2_SEARCH_EXHAUSTIVE) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "unknown search method %d", (int)opts->method);
    }
    if (opts->method == SL2_SEARCH_EXHAUSTIVE && n > MAX_EXHAUSTIVE) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "exhaustive search over 2^%d sign vectors is not feasible; use n <= %d or FBS", n,
                       MAX_EXHAUSTIVE);
    }
    if (isnan(opts->cutoff)) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "the distance cutoff is NaN; use INFINITY for no cutoff");
    }
    bool exhaustive = opts->method == SL2_SEARCH_EXHAUSTIVE;
    if (opts->cutoff < 0.0) {
        /* every value is a mean of distances, >= 0 > cutoff */
        res->above_cutoff = true;
        res->n = n;
        res->n0 = opts->n0;
        res->method = opts->method;
        return SL2_OK;
    }
    const sl2_index *ix[2] = {opts->index_a, opts->index_b};
    for (int i = 0; i < 2; i++) {
        const char *which = i == 0 ? "index_a" : "index_b";
        if (ix[i] && ix[i]->e != (i == 0 ? a : b)) {
            return SL2_ERR(err, SL2_EINVAL, NULL,
                           "opts.%s was built from another embedding than the %s surface's; build it from that one",
                           which, i == 0 ? "first" : "second");
        }
        if (ix[i] && ix[i]->n != n) {
            return SL2_ERR(err, SL2_EINVAL, NULL, "opts.%s was built for n = %d, but this search has n = %d; build it with n = %d",
                           which, ix[i]->n, n, n);
        }
    }
    double t0 = sl2i_now();
    search s;
    /* Exhaustive search uses levels of at most 4 new signs: finer levels
     * prune earlier; the result does not depend on the levels. */
    int n0 = exhaustive && opts->n0 > 4 ? 4 : opts->n0;
    if ((st = search_init(&s, a, b, n, n0, opts->threads, err)) != SL2_OK) {
        return st;
    }
    s.progress = opts->progress;
    s.progress_user = opts->progress_user;
    s.index[0] = ix[1]; /* tree[0] is over b */
    s.index[1] = ix[0];
    if (opts->cutoff < INFINITY) {
        s.cutoff = opts->cutoff;
        s.cut_proof = margin_thr(&s, s.cutoff);
        s.cut_thr = margin_thr(&s, s.cut_proof);
    }
    for (int k = 0; k < s.nlev; k++) {
        s.total += ldexp(1.0, s.lev[k].m - s.lev[k].start);
    }
    /* With a single level (n <= 4) FBS evaluates every sign vector, so
     * its result is d_n (and its cutoff verdict holds for d_n): the
     * branch-and-bound would only evaluate them all again. */
    bool bnb = exhaustive && s.nlev > 1;
    if (bnb) {
        s.total += ldexp(1.0, n);
    }
    /* FBS first: for exhaustive search it provides the initial best. */
    st = run_fbs(&s, bnb, err);
    if (st == SL2_OK && bnb) {
        if (s.above) {
            /* the FBS value exceeds the cutoff; d_n may not: no initial best */
            s.above = false;
            s.have_best = false;
            s.best = INFINITY;
            s.best_gamma = UINT64_MAX;
        }
        cand *cbuf = sl2i_malloc_array((size_t)s.nlev << n0, sizeof(cand));
        if (!cbuf) {
            st = SL2_ENOMEM_ERR(err, "the sign candidates");
        } else {
            st = expand(&s, 0, 0, NULL, cbuf, err);
            sl2i_free(cbuf);
        }
        /* a prefix abandoned against cut_thr has all its completions above
         * cut_proof, so a best <= cut_proof is d_n; without such a prefix
         * the best is d_n anyway; else d_n > cutoff */
        bool have = s.best < INFINITY;
        if (st == SL2_OK && s.cut_thr < INFINITY && (!have || (s.best > s.cut_proof && s.cut_any))) {
            s.above = true;
            s.above_bound = cut_bound(&s, have ? fmin(s.best, s.cut_thr) : s.cut_thr);
        }
    }
    if (st == SL2_OK) {
        if (s.above) {
            res->above_cutoff = true;
            res->distance = s.above_bound;
        } else {
            res->distance = s.best;
            res->ab = s.best_ab;
            res->ba = s.best_ba;
            res->signs = s.best_gamma;
        }
        res->n = n;
        res->n0 = opts->n0;
        res->method = opts->method;
        res->sign_vectors = s.sign_vectors;
        res->pruned = s.pruned;
        res->build_s = s.build_s;
        res->queries = s.queries;
        res->triangle_tests = s.visits;
        res->deferred = s.deferred;
        res->deferred_won = s.deferred_won;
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
    if ((st = search_init(&s, a, b, n, n, threads, err)) != SL2_OK) {
        return st;
    }
    level *lv = &s.lev[0];
    if ((st = level_trees(&s, lv, NULL, err)) == SL2_OK) {
        const int32_t *hint[2] = {NULL, NULL};
        double lbsum[2] = {0.0, 0.0};
        evaluate(&s, lv, signs, INFINITY, false, lbsum, hint, false, false);
        if (ab) {
            *ab = lv->cur_val[0];
        }
        if (ba) {
            *ba = lv->cur_val[1];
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
