/* server/routes_compute.c: POST /v1/distance, /v1/nearest, /v1/map.
 *
 * The HTTP thread parses and validates the request and answers from the
 * SQLite distance cache when it can (a cached distance never touches the
 * pool). A mesh body (nearest by mesh) is read by the worker. Anything that needs numerics is deferred to the worker pool with
 * the request's deadline; the sign search checks it through its progress
 * callback and gives up with 504.
 *
 * Numbers are the CLI's: the same core calls with the same options
 * (sl2_embed_build, sl2_distance with n, n0, method), on the stored
 * eigen-system of each shape (k = min(k_max, vertices - 2) pairs).
 */
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "sl2/retrieval.h"
#include "specl2d.h"

const char *
method_name(sl2_search m)
{
    return m == SL2_SEARCH_EXHAUSTIVE ? "exhaustive" : "fbs";
}

int
method_parse(const char *s, sl2_search *m)
{
    if (strcmp(s, "fbs") == 0) {
        *m = SL2_SEARCH_FBS;
        return 0;
    }
    if (strcmp(s, "exhaustive") == 0) {
        *m = SL2_SEARCH_EXHAUSTIVE;
        return 0;
    }
    return -1;
}

/* A band of n0 signs is searched exhaustively (2^n0 sign vectors); core
 * takes bands of at most 16 (sl2/match.h), and exhaustive search is one
 * band of n. */
#define MAX_BAND 16

static const char *const SQL_DIST_GET =
    "SELECT distance, ab, ba, signs, sign_vectors, search_s FROM distances "
    "WHERE a = ? AND b = ? AND n = ? AND n0 = ? AND method = ? AND version = ?";
static const char *const SQL_DIST_PUT =
    "INSERT OR REPLACE INTO distances (a, b, n, n0, method, version, distance, ab, ba, signs, "
    "sign_vectors, search_s, created) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)";

static bool
cache_lookup(db *d, const dist_req *q, dist_out *out)
{
    sqlite3_stmt *st = db_stmt(d, SQL_DIST_GET);
    if (!st) {
        return false;
    }
    sqlite3_bind_text(st, 1, q->a, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 2, q->b, -1, SQLITE_STATIC);
    sqlite3_bind_int(st, 3, q->n);
    sqlite3_bind_int(st, 4, q->n0);
    sqlite3_bind_text(st, 5, method_name(q->method), -1, SQLITE_STATIC);
    sqlite3_bind_int(st, 6, DISTANCE_VERSION);
    bool hit = false;
    if (sqlite3_step(st) == SQLITE_ROW) {
        memset(out, 0, sizeof *out);
        out->res.distance = sqlite3_column_double(st, 0);
        out->res.ab = sqlite3_column_double(st, 1);
        out->res.ba = sqlite3_column_double(st, 2);
        out->res.signs = (uint64_t)sqlite3_column_int64(st, 3);
        out->res.sign_vectors = (uint64_t)sqlite3_column_int64(st, 4);
        out->res.search_s = sqlite3_column_double(st, 5);
        out->res.n = q->n;
        out->res.n0 = q->n0;
        out->res.method = q->method;
        out->cached = true;
        hit = true;
    }
    sqlite3_reset(st);
    return hit;
}

static void
cache_store(db *d, const char *a, const char *b, const dist_req *q, const sl2_distance_result *res)
{
    sqlite3_stmt *st = db_stmt(d, SQL_DIST_PUT);
    if (!st) {
        return;
    }
    sqlite3_bind_text(st, 1, a, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 2, b, -1, SQLITE_STATIC);
    sqlite3_bind_int(st, 3, q->n);
    sqlite3_bind_int(st, 4, q->n0);
    sqlite3_bind_text(st, 5, method_name(q->method), -1, SQLITE_STATIC);
    sqlite3_bind_int(st, 6, DISTANCE_VERSION);
    sqlite3_bind_double(st, 7, res->distance);
    sqlite3_bind_double(st, 8, res->ab);
    sqlite3_bind_double(st, 9, res->ba);
    sqlite3_bind_int64(st, 10, (sqlite3_int64)res->signs);
    sqlite3_bind_int64(st, 11, (sqlite3_int64)res->sign_vectors);
    sqlite3_bind_double(st, 12, res->search_s);
    sqlite3_bind_double(st, 13, wall_s());
    int rc = sqlite3_step(st);
    if (rc != SQLITE_DONE && rc != SQLITE_CONSTRAINT) {
        /* CONSTRAINT: a shape was deleted meanwhile; nothing to cache */
        log_msg(LOG_WARN, "caching a distance failed: %s", db_errmsg(d));
    }
    sqlite3_reset(st);
}

/* compute_distance_bundles() with sl2_distance's certified cutoff
 * (INFINITY: none). A result above the cutoff is only a lower bound: it is
 * never cached. */
static int
compute_bundles_cut(db *d, bundle *ba, bundle *bb, const char *ida, const char *idb,
                    const dist_req *q, double cutoff, int threads, const sl2_index *ia,
                    const sl2_index *ib, sl2_progress_fn progress, void *user, dist_out *out,
                    apierr *e)
{
    double t0 = now_s();
    sl2_error err;
    sl2_error_clear(&err);
    const sl2_embed *ea = bundle_embed(ba, q->n, &err);
    const sl2_embed *eb = ea ? bundle_embed(bb, q->n, &err) : NULL;
    if (!ea || !eb) {
        if (err.code == SL2_EINVAL) {
            /* n beyond the eigenpairs a (small) shape holds */
            apierr_set(e, 400, "bad_parameter", "n", "%s", err.message);
        } else {
            apierr_from_sl2(e, &err);
        }
        return -1;
    }
    sl2_distance_opts o;
    sl2_distance_opts_init(&o);
    o.n = q->n;
    o.n0 = q->n0;
    o.method = q->method;
    o.threads = threads;
    o.progress = progress;
    o.progress_user = user;
    o.cutoff = cutoff;
    o.index_a = ia;
    o.index_b = ib;
    memset(out, 0, sizeof *out);
    if (sl2_distance(ea, eb, &o, &out->res, &err) != SL2_OK) {
        if (err.code == SL2_EINVAL) {
            apierr_set(e, 400, "bad_parameter", "n", "%s", err.message);
        } else {
            apierr_from_sl2(e, &err);
        }
        return -1;
    }
    out->cached = false;
    out->total_s = now_s() - t0;
    if (ida && idb && d && !out->res.above_cutoff) {
        cache_store(d, ida, idb, q, &out->res);
    }
    return 0;
}

int
compute_distance_bundles(db *d, bundle *ba, bundle *bb, const char *ida, const char *idb,
                         const dist_req *q, sl2_progress_fn progress, void *user, dist_out *out,
                         apierr *e)
{
    return compute_bundles_cut(d, ba, bb, ida, idb, q, INFINITY, g_cfg.distance_threads, NULL, NULL,
                               progress, user, out, e);
}

void
held_index_release(held_index *h)
{
    sl2_index_free(h->ix);
    bundle_unref(h->b);
    memset(h, 0, sizeof *h);
}

/* Shape id's bundle (cache_get: *failed and e when it is gone or not
 * ready) and its index at (n, n0): h's when h holds it for this very
 * bundle, else built and held (with the bundle) in h; NULL when it cannot
 * be built (the search then builds what it needs itself). The bundle is
 * looked up every time, so a shape deleted meanwhile fails as before, and
 * one evicted and reloaded gets an index of its new embedding. */
static const sl2_index *
held_index_get(held_index *h, db *d, const char *id, int n, int n0, bundle **ba, apierr *e,
               bool *failed)
{
    *failed = cache_get(d, id, ba, e) != 0;
    if (*failed) {
        return NULL;
    }
    if (h->ix && h->b == *ba && h->n == n && h->n0 == n0 && strcmp(h->id, id) == 0) {
        return h->ix;
    }
    held_index_release(h);
    sl2_error err;
    sl2_error_clear(&err);
    const sl2_embed *em = bundle_embed(*ba, n, &err);
    sl2_index *ix = NULL;
    if (!em || sl2_index_build(em, n, n0, &ix, &err) != SL2_OK) {
        return NULL; /* the search reports what is wrong, or does without */
    }
    bundle_ref(*ba);
    h->b = *ba;
    h->ix = ix;
    h->n = n;
    h->n0 = n0;
    snprintf(h->id, sizeof h->id, "%s", id);
    return ix;
}

/* compute_distance() with a certified cutoff (INFINITY: none): a cached
 * value is returned as it is (exact); a search proven above the cutoff
 * answers a lower bound, which is not cached. h: hold q->a's index there
 * (NULL: none). */
static int
compute_distance_cut(db *d, const dist_req *q, double cutoff, held_index *h,
                     sl2_progress_fn progress, void *user, dist_out *out, apierr *e)
{
    double t0 = now_s();
    bool hit = cache_lookup(d, q, out);
    metrics_distance_cache(hit);
    if (hit) {
        out->total_s = now_s() - t0;
        return 0;
    }
    bundle *ba = NULL, *bb = NULL;
    const sl2_index *ia = NULL;
    bool failed = false;
    if (h) {
        ia = held_index_get(h, d, q->a, q->n, q->n0, &ba, e, &failed);
    } else {
        failed = cache_get(d, q->a, &ba, e) != 0;
    }
    if (failed) {
        strncpy(e->where, "a", sizeof e->where);
        return -1;
    }
    if (cache_get(d, q->b, &bb, e) != 0) {
        bundle_unref(ba);
        strncpy(e->where, "b", sizeof e->where);
        return -1;
    }
    double load_s = now_s() - t0;
    /* a single request (no held index: /v1/distance, a map's or sulci's
     * signs) uses, and leaves, each shape's hierarchy in its cache entry */
    const sl2_index *ib = NULL;
    if (!h && g_cfg.cache_indexes) {
        /* the levels the search uses: exhaustive search's are of at most 4 signs */
        int n0 = q->method == SL2_SEARCH_EXHAUSTIVE && q->n0 > 4 ? 4 : q->n0;
        ia = bundle_index(ba, q->n, n0);
        ib = bundle_index(bb, q->n, n0);
    }
    int rc = compute_bundles_cut(d, ba, bb, q->a, q->b, q, cutoff, g_cfg.distance_threads, ia, ib,
                                 progress, user, out, e);
    bundle_unref(ba);
    bundle_unref(bb);
    out->load_s = load_s;
    out->total_s = now_s() - t0;
    return rc;
}

int
compute_distance(db *d, const dist_req *q, sl2_progress_fn progress, void *user, dist_out *out,
                 apierr *e)
{
    return compute_distance_cut(d, q, INFINITY, NULL, progress, user, out, e);
}

int
compute_distance_held(db *d, const dist_req *q, held_index *h, sl2_progress_fn progress,
                      void *user, dist_out *out, apierr *e)
{
    return compute_distance_cut(d, q, INFINITY, h, progress, user, out, e);
}

static json_t *
signs_json(uint64_t signs, int n)
{
    json_t *a = json_array();
    for (int i = 0; i < n; i++) {
        json_array_append_new(a, json_integer((signs >> i) & 1 ? -1 : 1));
    }
    return a;
}

/* ---- shared parameter parsing ---- */

typedef struct params {
    char a[65], b[65];
    char label[257];
    bool has_label;
    dist_req q;
    long k;
    bool prune; /* nearest: use lower bounds (default true) */
    double cutoff; /* distance: sl2_distance's certified cutoff (INFINITY: none) */
    /* nearest by mesh: the body is one (read by the worker) */
    bool mesh_body;
    bool largest_component; /* of the mesh body */
    bool drop_degenerate;   /* of the mesh body */
    sl2_mesh *mesh;
    char mesh_id[65];
    bool csv;
} params;

static void
params_free(void *p)
{
    params *pp = p;
    sl2_mesh_destroy(pp->mesh);
    free(pp);
}

/* n, n0, method from a JSON object (or query values), checked together. */
static int
parse_nm(json_t *o, long def_n, params *p, apierr *e)
{
    long n, n0;
    long nmax = g_cfg.max_n < g_cfg.k_max ? g_cfg.max_n : g_cfg.k_max;
    json_t *jn = json_object_get(o, "n");
    if (jn && json_is_integer(jn) && json_integer_value(jn) > nmax) {
        apierr_set(e, 400, "bad_parameter", "n",
                   "n = %lld exceeds the largest embedding dimension this server offers, %ld "
                   "(min of k_max = %d and max_n = %d)",
                   (long long)json_integer_value(jn), nmax, g_cfg.k_max, g_cfg.max_n);
        return -1;
    }
    if ((!jn || json_is_null(jn)) && def_n > nmax) {
        apierr_set(e, 400, "bad_parameter", "n",
                   "n defaults to %ld here, more than this server offers: %ld (min of k_max = %d "
                   "and max_n = %d); pass \"n\" <= %ld",
                   def_n, nmax, g_cfg.k_max, g_cfg.max_n, nmax);
        return -1;
    }
    if (codec_int(o, "n", def_n, 1, nmax, &n, e) != 0) {
        return -1;
    }
    const char *m = "fbs";
    if (codec_str(o, "method", "fbs", &m, e) != 0) {
        return -1;
    }
    if (method_parse(m, &p->q.method) != 0) {
        apierr_set(e, 400, "bad_parameter", "method", "method must be \"fbs\" or \"exhaustive\", not \"%.32s\"", m);
        return -1;
    }
    json_t *jn0 = json_object_get(o, "n0");
    if (jn0 && json_is_integer(jn0) && json_integer_value(jn0) > n) {
        apierr_set(e, 400, "bad_parameter", "n0", "n0 = %lld must not exceed n = %ld",
                   (long long)json_integer_value(jn0), n);
        return -1;
    }
    if (codec_int(o, "n0", n < 4 ? n : 4, 1, n < MAX_BAND ? n : MAX_BAND, &n0, e) != 0) {
        return -1;
    }
    if (p->q.method == SL2_SEARCH_EXHAUSTIVE) {
        if (n > MAX_BAND) {
            apierr_set(e, 400, "bad_parameter", "n",
                       "exhaustive search tries 2^n sign vectors; use n <= %d or method \"fbs\"",
                       MAX_BAND);
            return -1;
        }
        n0 = n; /* the band is everything; one cache key per (a, b, n) */
    }
    p->q.n = (int)n;
    p->q.n0 = (int)n0;
    return 0;
}

static int
parse_id(json_t *o, const char *key, char out[65], bool required, apierr *e)
{
    const char *s = NULL;
    if (codec_str(o, key, NULL, &s, e) != 0) {
        return -1;
    }
    if (!s) {
        if (required) {
            apierr_set(e, 400, "missing_field", key, "field \"%s\" (a shape id) is required", key);
            return -1;
        }
        out[0] = '\0';
        return 0;
    }
    if (!codec_is_hex_id(s)) {
        apierr_set(e, 404, "not_found", key, "no shape with id \"%.80s\" (ids are 64 lowercase hex digits)", s);
        return -1;
    }
    snprintf(out, 65, "%s", s);
    return 0;
}

/* 404/409 for a shape that cannot be used, checked by the HTTP thread. */
static int
check_ready(db *d, const char *id, const char *field, apierr *e)
{
    sqlite3_stmt *st = db_stmt(d, "SELECT status, error_message FROM shapes WHERE id = ?");
    if (!st) {
        apierr_set(e, 500, "internal_error", "", "internal error reading the database");
        return -1;
    }
    sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
    int rc = sqlite3_step(st);
    if (rc != SQLITE_ROW) {
        sqlite3_reset(st);
        apierr_set(e, 404, "not_found", field, "no shape with id %.64s", id);
        return -1;
    }
    const char *status = (const char *)sqlite3_column_text(st, 0);
    int ret = 0;
    if (strcmp(status, "failed") == 0) {
        const char *msg = (const char *)sqlite3_column_text(st, 1);
        apierr_set(e, 409, "shape_failed", field, "shape %.64s has no eigen-system: %.600s", id,
                   msg ? msg : "its computation failed");
        ret = -1;
    } else if (strcmp(status, "ready") != 0) {
        apierr_set(e, 409, "shape_not_ready", field,
                   "shape %.64s is still %s; retry when GET /v1/shapes/%.64s says ready", id,
                   status, id);
        e->retry_after = g_cfg.retry_after_s;
        ret = -1;
    }
    sqlite3_reset(st);
    return ret;
}

/* check_ready, then 400 when the shape holds fewer eigenfunctions than n
 * (a small mesh: the daemon keeps min(k_max, vertices - 2) beyond lambda_0) */
static int
check_ready_n(db *d, const char *id, const char *field, int n, apierr *e)
{
    return check_ready(d, id, field, e) != 0 || shape_check_n(d, id, field, n, "", e) != 0 ? -1 : 0;
}

/* ---- POST /v1/distance ---- */

static json_t *
distance_json(const params *p, const dist_out *o)
{
    /* above the cutoff only a lower bound is known: no signs, ab, ba */
    bool above = o->res.above_cutoff;
    json_t *j = json_pack("{s:s,s:s,s:i,s:i,s:s,s:f,s:o,s:o,s:o,s:b,s:I,s:{s:f,s:f,s:f,s:f}}", "a",
                          p->q.a, "b", p->q.b, "n", p->q.n, "n0", p->q.n0, "method",
                          method_name(p->q.method), "distance", o->res.distance, "signs",
                          above ? json_null() : signs_json(o->res.signs, p->q.n), "ab",
                          above ? json_null() : json_real(o->res.ab), "ba",
                          above ? json_null() : json_real(o->res.ba), "cached", o->cached,
                          "sign_vectors", (json_int_t)o->res.sign_vectors, "timings", "load_s",
                          o->load_s, "build_s", o->res.build_s, "search_s", o->res.search_s,
                          "total_s", o->total_s);
    if (j && o->cached) {
        /* this request's timings: a cache hit searched nothing; the
         * search time of the one that computed the value (the cache
         * keeps that one) is reported beside them */
        json_t *t = json_object_get(j, "timings");
        json_object_set_new(t, "computed_search_s", json_real(o->res.search_s));
        json_object_set_new(t, "load_s", json_real(0.0));
        json_object_set_new(t, "build_s", json_real(0.0));
        json_object_set_new(t, "search_s", json_real(0.0));
    }
    if (j && p->cutoff < INFINITY) {
        /* a cached value is exact: above the cutoff it says so too (with
         * its signs, ab and ba, which are known) */
        json_object_set_new(j, "cutoff", json_real(p->cutoff));
        json_object_set_new(j, "above_cutoff", json_boolean(above || o->res.distance > p->cutoff));
    }
    return j;
}

static void
distance_work(req *r, bool canceled)
{
    (void)canceled;
    params *p = http_state(r);
    db *d = db_thread();
    if (!d) {
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    dist_out o;
    apierr e;
    if (compute_distance_cut(d, &p->q, p->cutoff, NULL, http_progress, r, &o, &e) != 0) {
        http_reply_err(r, &e);
        return;
    }
    http_reply_json(r, 200, distance_json(p, &o));
}

bool
route_distance_headers(req *r)
{
    static const char *const qp[] = {NULL};
    return http_check_query(r, qp) != 0 || !http_json_body_ok(r);
}

void
route_distance(req *r)
{
    static const char *const fields[] = {"a", "b", "n", "n0", "method", "cutoff", NULL};
    size_t len;
    const char *body = http_body(r, &len);
    apierr e;
    json_t *o = codec_parse_object(body, len, fields, &e);
    params *p = calloc(1, sizeof *p);
    if (!o || !p || parse_id(o, "a", p->a, true, &e) != 0 || parse_id(o, "b", p->b, true, &e) != 0 ||
        parse_nm(o, 20, p, &e) != 0 ||
        /* "cutoff": none when absent (JSON has no NaN or infinity); a
         * distance, so not negative */
        codec_real(o, "cutoff", INFINITY, 0, false, INFINITY, &p->cutoff, &e) != 0) {
        if (o && !p) {
            apierr_set(&e, 503, "out_of_memory", "", "out of memory; retry later");
        }
        json_decref(o);
        free(p);
        http_reply_err(r, &e);
        return;
    }
    json_decref(o);
    p->q.a = p->a;
    p->q.b = p->b;
    http_set_state(r, p, params_free);
    db *d = db_thread();
    if (!d) {
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    dist_out out;
    double t0 = now_s();
    /* a hit is counted here; a miss by the worker, whose own look-up
     * (another request may have stored it meanwhile) decides */
    if (cache_lookup(d, &p->q, &out)) {
        metrics_distance_cache(true);
        out.total_s = now_s() - t0;
        http_reply_json(r, 200, distance_json(p, &out));
        return;
    }
    if (check_ready_n(d, p->a, "a", p->q.n, &e) != 0 || check_ready_n(d, p->b, "b", p->q.n, &e) != 0) {
        http_reply_err(r, &e);
        return;
    }
    http_defer(r, distance_work);
}

/* ---- POST /v1/nearest ----
 *
 * Exact k-nearest with lower bounds (sl2_knn_staged_cut). The ranked quantity
 * f(q, x) is the one /v1/distance returns for the request's (n, n0,
 * method): the exhaustive d_n, or the FBS value FBS_n >= d_n. Bounds that
 * are valid for both: first the sign-free (folded) bound at n
 * (sl2_fold_bound, three levels from coarse to fine, FOLD_LEVELS; not
 * cached in the database, the folds live in the shape cache; off with
 * nearest_fold_bounds = false), then the exhaustive d_m for m < n (projection onto fewer
 * coordinates shrinks every nearest-point distance, so d_m <= d_n <=
 * FBS_n), computed at dimensions m = 2, 4, 8, 16 up to nearest_bound_max_n
 * (cheapest first, only for candidates not yet ruled out), and any cached
 * exhaustive d_m with m < n (m <= n for FBS). A cached value of f itself is
 * used as is. Pivot (triangle-inequality) bounds are not used: the mean
 * nearest-point distance is not proven to satisfy the triangle inequality
 * (sl2/retrieval.h has a counterexample), and an unproven bound could drop
 * a true neighbour. Every call gets the current k-th best value as
 * sl2_distance's certified cutoff: a candidate proven above it (by its
 * bound d_m or by f itself) cannot enter the top k and is dropped without
 * finishing its search ("cut", "bounds_cut"); such a result is only a lower
 * bound and is never cached. Everything else computed for a stored query is
 * cached, in batches, also when the request fails, so a retry after 504
 * resumes. */

typedef struct cand {
    char id[65];
    char *name, *label;
    bool gone; /* deleted or changed while the query ran */
} cand;

typedef struct pending_dist {
    size_t x;
    dist_req q;
    sl2_distance_result res;
} pending_dist;

#define NN_MAX_LEVELS 8
#define NN_FLUSH 64

/* the folded bound's levels, cheapest first (sl2/match.h) */
static const struct {
    int depth, leaf;
} FOLD_LEVELS[] = SL2_FOLD_LEVELS;
#define NFOLD (int)(sizeof FOLD_LEVELS / sizeof FOLD_LEVELS[0])

/* The lower bounds of the last FOLD_MEMO queries (query id, n), by
 * candidate id: the folded ones and the exhaustive d_m (levels done and the
 * largest value: valid for every ranking at this n) and the certified bounds of searches stopped
 * at the cutoff (valid only for the ranking that computed them, FBS with
 * its n0 or exhaustive: an FBS bound does not bound d_n). A query over many
 * shapes that are not in the shape cache spends most of its time loading
 * and folding them and on searches stopped at the cutoff, which the
 * database does not keep (they are not distances); without this a retry
 * after 504 would start again from nothing and could time out forever.
 * Each request checks its deadline after every folded bound (each attempt
 * makes progress) and leaves what it computed here, also when it fails. */
#define FOLD_MEMO 8

typedef struct fold_memo {
    char qid[65];
    int n;
    size_t count;
    char (*ids)[65]; /* ascending, like the candidates */
    int *level;      /* fold levels done */
    double *value;   /* the largest of their bounds */
    int n0;          /* the ranking of cut[] */
    sl2_search method;
    size_t k;        /* and its k */
    double *cut;     /* bounds of searches stopped at the cutoff (0: none) */
    unsigned long used;
} fold_memo;

static struct {
    pthread_mutex_t mu;
    fold_memo m[FOLD_MEMO];
    unsigned long clock;
} g_memo = {.mu = PTHREAD_MUTEX_INITIALIZER};

typedef struct nn_ctx {
    req *r;
    db *d;
    bundle *qb;
    const char *qid;
    bool stored;
    bool prune;                  /* bounds and cutoffs; false: every f in full */
    cand *c;
    size_t nc;
    size_t k;                    /* results asked */
    dist_req q;                  /* the ranked quantity */
    int levels;                  /* bound levels before f */
    int folds;                   /* levels 0 .. folds-1: FOLD_LEVELS */
    int threads;                 /* nearest_threads resolved (>= 1, >= distance_threads) */
    int *fold_level;             /* per candidate: fold levels done (for g_memo) */
    double *fold_value;          /* and the largest of their bounds */
    double *cut_value;           /* bounds of searches of f stopped at the cutoff */
    int dims[NN_MAX_LEVELS];     /* levels folds ..: the exhaustive d_m */
    atomic_size_t stored_folds;  /* folded bounds from stored folds (folds.c) */
    struct nn_ahead *ah;         /* look-ahead of the first level that needs whole folds, or NULL */
    sl2_index *qix;              /* the query's index for its full searches (built at the second) */
    int full_runs;               /* full searches started */
    size_t ahead_used;           /* bounds of that level the look-ahead computed */
    pending_dist pend[NN_FLUSH]; /* computed, not yet cached */
    int npend;
    double bounds_s, exact_s;
    apierr e;
} nn_ctx;

static int
cand_cmp(const void *x, const void *y)
{
    return strcmp(((const cand *)x)->id, ((const cand *)y)->id);
}

static void
nn_flush(nn_ctx *c)
{
    if (c->npend == 0) {
        return;
    }
    bool txn = db_begin(c->d) == SQLITE_OK;
    for (int i = 0; i < c->npend; i++) {
        cache_store(c->d, c->qid, c->c[c->pend[i].x].id, &c->pend[i].q, &c->pend[i].res);
    }
    if (txn && db_commit(c->d) != SQLITE_OK) {
        db_rollback(c->d);
    }
    c->npend = 0;
}

/* a folded bound of candidate x at `level`, for the memo */
static void
nn_fold_record(nn_ctx *c, size_t x, int level, double value)
{
    if (c->fold_level && c->fold_level[x] == level) {
        c->fold_level[x] = level + 1;
        c->fold_value[x] = fmax(c->fold_value[x], value);
    }
}

/* The folded bound at fold level `level` against a candidate's bundle
 * ob (its fold built on first use); false when a fold cannot be built
 * (ferr says why). Records nothing: thread-safe. */
static bool
nn_bound_of(nn_ctx *c, bundle *ob, int level, double cutoff, double *value, sl2_error *ferr)
{
    const sl2_fold *fq = bundle_fold(c->qb, c->q.n, ferr);
    const sl2_fold *fx = fq ? bundle_fold(ob, c->q.n, ferr) : NULL;
    if (!fx) {
        return false;
    }
    *value = sl2_fold_bound(fq, fx, FOLD_LEVELS[level].depth, FOLD_LEVELS[level].leaf, cutoff);
    return true;
}

/* nn_bound_of for candidate x, recorded for the memo. Thread-safe for
 * distinct x. */
static bool
nn_fold_bound(nn_ctx *c, bundle *ob, size_t x, int level, double cutoff, double *value,
              sl2_error *ferr)
{
    if (!nn_bound_of(c, ob, level, cutoff, value, ferr)) {
        return false;
    }
    nn_fold_record(c, x, level, *value);
    return true;
}

/* Candidate x's folded bound at level `level` from its stored (packed)
 * fold, when the level is one the stored folds keep and x's fold is not
 * at hand in the shape cache: the same bits as nn_fold_bound, without
 * loading x (its spectrum read, unpacked, embedded and folded: 30-50 ms
 * for 5k vertices, against about 1 ms). false: no stored fold, the caller
 * loads x. Thread-safe for distinct x (d: this thread's connection). */
static bool
nn_stored_bound(nn_ctx *c, db *d, size_t x, int level, double cutoff, double *value)
{
    if (level >= FOLD_STORED_LEVELS || level >= c->folds) {
        return false;
    }
    bundle *cached = cache_peek_fold(c->c[x].id, c->q.n);
    if (cached) {
        bundle_unref(cached); /* its full fold is built: nn_fold_bound takes it */
        return false;
    }
    sl2_error ferr;
    sl2_error_clear(&ferr);
    const sl2_fold *fq = bundle_fold(c->qb, c->q.n, &ferr);
    sl2_fold *fx = NULL;
    if (!fq || folds_load(d, c->c[x].id, c->q.n, &fx) != 1) {
        return false;
    }
    *value = sl2_fold_bound(fq, fx, FOLD_LEVELS[level].depth, FOLD_LEVELS[level].leaf, cutoff);
    sl2_fold_destroy(fx);
    nn_fold_record(c, x, level, *value);
    atomic_fetch_add(&c->stored_folds, 1);
    return true;
}

/* Look-ahead of level AHEAD_LEVEL (the first folded level that needs a
 * candidate's whole fold: loading, unpacking and folding it is 25-50 ms of
 * each such bound on 5k vertices, and the staged search asks them one
 * after the other). While the staged search runs on this request's
 * thread, one more thread computes that level for the candidates that
 * passed the levels before it (the stored ones) in the order the staged
 * search will ask them (smallest bound first; the second in line, so that
 * the staged search computes the first meanwhile), with the cutoff of the
 * moment; the staged search then takes the value instead of computing it. A bound
 * computed with an earlier (larger) cutoff leads to the same decision as
 * with the current one: it either exceeds the earlier cutoff, so also the
 * current one, or it is the whole bound. So the calls, values used and
 * answer are those of the plain search; only the work is spread. The
 * look-ahead pauses while the query's full distance searches (already on
 * nearest_threads threads) run. Per candidate, state: 0 free, 1 taken by
 * the look-ahead, 2 its value is ready, 3 taken by the staged search, 4
 * the look-ahead failed (the staged search computes it and reports). */
#define AHEAD_LEVEL FOLD_STORED_LEVELS

typedef struct nn_ahead {
    nn_ctx *c;
    pthread_t th;
    pthread_mutex_t mu;
    pthread_cond_t cv;  /* work queued, pause lifted, a value ready, stop */
    size_t *hx;         /* min-heap of (key, candidate) by key, then index */
    double *hk;
    size_t nh;
    double cutoff;      /* the staged search's latest */
    bool paused, stop;
    atomic_int *state;
    double *val;
} nn_ahead;

static bool
ah_before(const nn_ahead *a, size_t i, size_t j)
{
    return a->hk[i] < a->hk[j] || (a->hk[i] == a->hk[j] && a->hx[i] < a->hx[j]);
}

static void
ah_swap(nn_ahead *a, size_t i, size_t j)
{
    size_t x = a->hx[i];
    double k = a->hk[i];
    a->hx[i] = a->hx[j];
    a->hk[i] = a->hk[j];
    a->hx[j] = x;
    a->hk[j] = k;
}

/* under a->mu; each candidate is pushed at most once (after its last stored level) */
static void
ah_push(nn_ahead *a, size_t x, double key)
{
    if (a->nh == a->c->nc) {
        return; /* cannot happen (once per candidate); the staged search would compute it */
    }
    size_t i = a->nh++;
    a->hx[i] = x;
    a->hk[i] = key;
    while (i > 0 && ah_before(a, i, (i - 1) / 2)) {
        ah_swap(a, i, (i - 1) / 2);
        i = (i - 1) / 2;
    }
}

static void
ah_pop(nn_ahead *a, size_t *x, double *key)
{
    *x = a->hx[0];
    *key = a->hk[0];
    a->nh--;
    if (a->nh > 0) {
        a->hx[0] = a->hx[a->nh];
        a->hk[0] = a->hk[a->nh];
        for (size_t i = 0;;) {
            size_t l = 2 * i + 1, m = i;
            if (l < a->nh && ah_before(a, l, m)) {
                m = l;
            }
            if (l + 1 < a->nh && ah_before(a, l + 1, m)) {
                m = l + 1;
            }
            if (m == i) {
                break;
            }
            ah_swap(a, i, m);
            i = m;
        }
    }
}

static void *
ah_run(void *arg)
{
    nn_ahead *a = arg;
    nn_ctx *c = a->c;
    db *d = db_thread();
    pthread_mutex_lock(&a->mu);
    while (d) {
        while (!a->stop && (a->paused || a->nh == 0)) {
            pthread_cond_wait(&a->cv, &a->mu);
        }
        if (a->stop) {
            break;
        }
        /* the second in line when there is one: the staged search takes
         * the first itself, so the two are computed side by side */
        size_t x, x1;
        double key, key1, cutoff = a->cutoff;
        ah_pop(a, &x1, &key1);
        if (a->nh > 0 && key1 <= cutoff && atomic_load(&a->state[x1]) == 0) {
            ah_pop(a, &x, &key);
            ah_push(a, x1, key1);
        } else {
            x = x1;
            key = key1;
        }
        int free_state = 0;
        if (key > cutoff || !atomic_compare_exchange_strong(&a->state[x], &free_state, 1)) {
            continue; /* out already, or the staged search has it */
        }
        pthread_mutex_unlock(&a->mu);
        bundle *ob = NULL;
        apierr e;
        memset(&e, 0, sizeof e);
        int done = 4;
        if (cache_get(d, c->c[x].id, &ob, &e) == 0) {
            sl2_error ferr;
            sl2_error_clear(&ferr);
            /* not recorded here: the staged search records what it takes */
            if (nn_bound_of(c, ob, AHEAD_LEVEL, cutoff, &a->val[x], &ferr)) {
                done = 2;
            }
            bundle_unref(ob);
        }
        pthread_mutex_lock(&a->mu);
        atomic_store(&a->state[x], done);
        pthread_cond_broadcast(&a->cv);
    }
    pthread_mutex_unlock(&a->mu);
    return NULL;
}

static void
ah_free(nn_ahead *a)
{
    free(a->hx);
    free(a->hk);
    free((void *)a->state);
    free(a->val);
    pthread_mutex_destroy(&a->mu);
    pthread_cond_destroy(&a->cv);
    free(a);
}

/* Start the look-ahead for c (none with one thread or without the level) */
static void
ah_start(nn_ctx *c)
{
    if (c->threads < 2 || AHEAD_LEVEL >= c->folds || !c->prune || c->nc < 2) {
        return;
    }
    nn_ahead *a = calloc(1, sizeof *a);
    if (!a) {
        return;
    }
    a->c = c;
    a->hx = malloc(c->nc * sizeof *a->hx);
    a->hk = malloc(c->nc * sizeof *a->hk);
    a->state = calloc(c->nc, sizeof *a->state);
    a->val = calloc(c->nc, sizeof *a->val);
    a->cutoff = INFINITY;
    pthread_mutex_init(&a->mu, NULL);
    pthread_cond_init(&a->cv, NULL);
    if (!a->hx || !a->hk || !a->state || !a->val || pthread_create(&a->th, NULL, ah_run, a) != 0) {
        ah_free(a);
        return; /* the staged search does it all */
    }
    c->ah = a;
}

static void
ah_stop(nn_ctx *c)
{
    nn_ahead *a = c->ah;
    if (!a) {
        return;
    }
    pthread_mutex_lock(&a->mu);
    a->stop = true;
    pthread_cond_broadcast(&a->cv);
    pthread_mutex_unlock(&a->mu);
    pthread_join(a->th, NULL);
    ah_free(a);
    c->ah = NULL;
}

/* The staged search's side. After candidate x's last level before
 * AHEAD_LEVEL (not ruled out, bound `key`): queue it. */
static void
ah_queue(nn_ctx *c, size_t x, double key, double cutoff)
{
    nn_ahead *a = c->ah;
    pthread_mutex_lock(&a->mu);
    a->cutoff = cutoff;
    ah_push(a, x, key);
    pthread_cond_broadcast(&a->cv);
    pthread_mutex_unlock(&a->mu);
}

/* At AHEAD_LEVEL: true with *value when the look-ahead computed it (after
 * waiting if it is computing it now); false when this thread is to compute
 * it (it is taken, so the look-ahead leaves it). */
static bool
ah_take(nn_ctx *c, size_t x, double cutoff, double *value)
{
    nn_ahead *a = c->ah;
    pthread_mutex_lock(&a->mu);
    a->cutoff = cutoff;
    int st = 0;
    if (atomic_compare_exchange_strong(&a->state[x], &st, 3)) {
        pthread_mutex_unlock(&a->mu);
        return false;
    }
    while ((st = atomic_load(&a->state[x])) == 1) {
        pthread_cond_wait(&a->cv, &a->mu);
    }
    pthread_mutex_unlock(&a->mu);
    if (st == 2) {
        *value = a->val[x];
        return true;
    }
    return false; /* it failed there: compute (and report) here */
}

static void
ah_pause(nn_ctx *c, bool paused)
{
    nn_ahead *a = c->ah;
    if (a) {
        pthread_mutex_lock(&a->mu);
        a->paused = paused;
        pthread_cond_broadcast(&a->cv);
        pthread_mutex_unlock(&a->mu);
    }
}

static sl2_status
nn_level(void *user, size_t x, int level, double cutoff, double *value, bool *above,
         sl2_error *err)
{
    nn_ctx *c = user;
    dist_req q = c->q;
    if (level < c->levels) {
        q.n = q.n0 = c->dims[level];
        q.method = SL2_SEARCH_EXHAUSTIVE;
    }
    q.a = c->qid;
    q.b = c->c[x].id;
    if (!c->prune) {
        cutoff = INFINITY; /* "prune": false computes (and caches) every distance */
    }
    double t0 = now_s();
    bundle *ob = NULL;
    dist_out o;
    bool stored = nn_stored_bound(c, c->d, x, level, cutoff, value);
    bool ahead = !stored && c->ah && level == AHEAD_LEVEL && ah_take(c, x, cutoff, value);
    if (ahead) {
        nn_fold_record(c, x, level, *value);
        c->ahead_used++;
    }
    int rc = stored || ahead ? 0 : cache_get(c->d, c->c[x].id, &ob, &c->e);
    if (rc == 0 && level < c->folds) {
        sl2_error ferr;
        sl2_error_clear(&ferr);
        if (stored || ahead) {
            *above = *value > cutoff;
        } else if (nn_fold_bound(c, ob, x, level, cutoff, value, &ferr)) {
            *above = *value > cutoff;
        } else {
            *value = 0; /* no bound (out of memory): the next level decides */
            log_msg(LOG_WARN, "nearest %s: no folded bound for %s: %s", c->qid, c->c[x].id,
                    ferr.message);
        }
        bundle_unref(ob);
        if (c->ah && level == AHEAD_LEVEL - 1 && !*above) {
            ah_queue(c, x, c->fold_value ? c->fold_value[x] : *value, cutoff);
        }
        c->bounds_s += now_s() - t0;
        if (http_progress(c->r, 0) != 0) { /* after the bound: every attempt progresses */
            sl2_error cerr;
            sl2_error_clear(&cerr);
            cerr.code = SL2_ECANCELED;
            apierr_from_sl2(&c->e, &cerr);
            err->code = SL2_ECANCELED;
            return SL2_ECANCELED;
        }
        return SL2_OK;
    }
    if (rc == 0) {
        ah_pause(c, true); /* the search takes every thread */
        if (level == c->levels && c->full_runs++ == 1) {
            /* the query's hierarchy, once for all its full searches from
             * the second on (an attempt with one search builds nothing
             * more than before it, which matters under a short deadline) */
            sl2_error ierr;
            sl2_error_clear(&ierr);
            const sl2_embed *qe = bundle_embed(c->qb, q.n, &ierr);
            if (qe) {
                sl2_index_build(qe, q.n, q.n0, &c->qix, &ierr);
            }
        }
        rc = compute_bundles_cut(c->d, c->qb, ob, NULL, NULL, &q, cutoff, c->threads,
                                 level == c->levels ? c->qix : NULL, NULL, http_progress, c->r, &o, &c->e);
        ah_pause(c, false);
        bundle_unref(ob);
    }
    (level < c->levels ? &c->bounds_s : &c->exact_s)[0] += now_s() - t0;
    if (rc != 0) {
        if (c->e.status == 404 || c->e.status == 409) {
            c->c[x].gone = true; /* deleted meanwhile: ranks last, left out */
            *value = INFINITY;
            return SL2_OK;
        }
        err->code = SL2_ECANCELED; /* c->e holds the answer */
        return SL2_ECANCELED;
    }
    *value = o.res.distance;
    if (c->fold_value && level < c->levels) {
        /* an exhaustive d_m (m < n), or a bound of it: valid for every ranking at n */
        c->fold_value[x] = fmax(c->fold_value[x], *value);
    }
    if (o.res.above_cutoff) {
        *above = true; /* a lower bound above the k-th best: not cached */
        if (c->cut_value && level == c->levels) {
            /* but kept in the memo: a retry after 504 need not recompute it */
            c->cut_value[x] = fmax(c->cut_value[x], *value);
        }
        return SL2_OK;
    }
    if (c->stored) {
        if (c->npend == NN_FLUSH) {
            nn_flush(c);
        }
        c->pend[c->npend].x = x;
        c->pend[c->npend].q = q;
        c->pend[c->npend].res = o.res;
        c->npend++;
    }
    return SL2_OK;
}

/* The first folded level of every candidate not yet past it, on
 * nearest_threads threads (this one included), before the staged search.
 * That search computes this level for every candidate anyway, one after
 * the other, and on a collection larger than the shape cache this is most
 * of a query's time: loading and folding each candidate (about 30 ms for 5k
 * vertices) for a bound that takes 0.7 ms. The results enter exactly as the
 * memo's do (start 1, lower the bound; an error leaves the candidate to the
 * staged search, which reports it), so the staged search and its answer
 * are unchanged; only the work is spread. Returns the bounds computed. */
typedef struct prefold {
    nn_ctx *c;
    double *lower;
    int *start;
    const size_t *todo;
    size_t ntodo;
    atomic_size_t next, done;
    atomic_int stop;
} prefold;

static void *
prefold_run(void *arg)
{
    prefold *p = arg;
    nn_ctx *c = p->c;
    db *d = db_thread();
    while (d && !atomic_load(&p->stop)) {
        size_t i = atomic_fetch_add(&p->next, 1);
        if (i >= p->ntodo) {
            break;
        }
        size_t x = p->todo[i];
        bundle *ob = NULL;
        apierr e;
        memset(&e, 0, sizeof e);
        double v;
        sl2_error ferr;
        sl2_error_clear(&ferr);
        /* x is this thread's alone until the join */
        bool got = nn_stored_bound(c, d, x, 0, INFINITY, &v) ||
                   (cache_get(d, c->c[x].id, &ob, &e) == 0 &&
                    nn_fold_bound(c, ob, x, 0, INFINITY, &v, &ferr));
        bundle_unref(ob);
        if (got) {
            p->lower[x] = fmax(p->lower[x], v);
            p->start[x] = 1;
            atomic_fetch_add(&p->done, 1);
        }
        if (http_progress(c->r, 0) != 0) {
            atomic_store(&p->stop, 1); /* the staged search answers 504; the memo keeps these */
        }
    }
    return NULL;
}

static size_t
nn_prefold(nn_ctx *c, double *lower, int *start)
{
    if (c->folds < 1 || !c->fold_level || c->levels < 1) {
        return 0;
    }
    int t = c->threads;
    sl2_error ferr;
    sl2_error_clear(&ferr);
    /* the query's fold first, once, before the threads share it */
    bool fq = t > 1 && bundle_fold(c->qb, c->q.n, &ferr) != NULL;
    size_t *todo = fq ? malloc((c->nc ? c->nc : 1) * sizeof *todo) : NULL;
    if (!todo) {
        return 0; /* one thread, or no memory: the staged search does it all */
    }
    size_t ntodo = 0;
    for (size_t x = 0; x < c->nc; x++) {
        if (start[x] == 0) {
            todo[ntodo++] = x;
        }
    }
    if ((size_t)t > ntodo) {
        t = ntodo > 0 ? (int)ntodo : 1;
    }
    prefold p = {.c = c, .lower = lower, .start = start, .todo = todo, .ntodo = ntodo};
    atomic_init(&p.next, 0);
    atomic_init(&p.done, 0);
    atomic_init(&p.stop, 0);
    double t0 = now_s();
    pthread_t th[63];
    int nth = 0;
    for (; nth < t - 1 && nth < 63; nth++) {
        if (pthread_create(&th[nth], NULL, prefold_run, &p) != 0) {
            break;
        }
    }
    prefold_run(&p);
    for (int i = 0; i < nth; i++) {
        pthread_join(th[i], NULL);
    }
    c->bounds_s += now_s() - t0;
    free(todo);
    return atomic_load(&p.done);
}

/* ?3: n; a shape holding fewer eigenfunctions has no d_n (SQL_TOO_SMALL
 * counts those left out) */
static const char *const SQL_CANDIDATES =
    "SELECT s.id, s.name, s.label FROM shapes s JOIN eigen e ON e.shape_id = s.id "
    "WHERE s.status = 'ready' AND s.id != ?1 AND (?2 IS NULL OR s.label = ?2) "
    "AND e.count - 1 >= ?3 ORDER BY s.rowid";
static const char *const SQL_TOO_SMALL =
    "SELECT count(*) FROM shapes s JOIN eigen e ON e.shape_id = s.id "
    "WHERE s.status = 'ready' AND s.id != ?1 AND (?2 IS NULL OR s.label = ?2) "
    "AND e.count - 1 < ?3";

/* Every cached distance of the query that is f itself or an exhaustive
 * bound; forward rows (a = query) first, so they win over reverse ones. */
static const char *const SQL_NN_CACHED =
    "SELECT b, n, n0, method, distance FROM distances WHERE a = ?1 AND version = ?2 "
    "AND (method = 'exhaustive' OR (n = ?3 AND n0 = ?4 AND method = ?5)) "
    "UNION ALL "
    "SELECT a, n, n0, method, distance FROM distances WHERE b = ?1 AND version = ?2 "
    "AND (method = 'exhaustive' OR (n = ?3 AND n0 = ?4 AND method = ?5))";

static void
nn_cached(nn_ctx *c, double *lower, int *start)
{
    sqlite3_stmt *st = db_stmt(c->d, SQL_NN_CACHED);
    if (!st) {
        return; /* no cache: everything is computed */
    }
    sqlite3_bind_text(st, 1, c->qid, -1, SQLITE_STATIC);
    sqlite3_bind_int(st, 2, DISTANCE_VERSION);
    sqlite3_bind_int(st, 3, c->q.n);
    sqlite3_bind_int(st, 4, c->q.n0);
    sqlite3_bind_text(st, 5, method_name(c->q.method), -1, SQLITE_STATIC);
    int known = c->levels + 1;
    while (sqlite3_step(st) == SQLITE_ROW) {
        cand key;
        snprintf(key.id, sizeof key.id, "%s", (const char *)sqlite3_column_text(st, 0));
        cand *hit = bsearch(&key, c->c, c->nc, sizeof *c->c, cand_cmp);
        if (!hit) {
            continue;
        }
        size_t x = (size_t)(hit - c->c);
        int n = sqlite3_column_int(st, 1), n0 = sqlite3_column_int(st, 2);
        const char *m = (const char *)sqlite3_column_text(st, 3);
        double v = sqlite3_column_double(st, 4);
        if (start[x] == known || !m || !isfinite(v)) {
            continue; /* f already known (forward rows come first) */
        }
        if (n == c->q.n && n0 == c->q.n0 && strcmp(m, method_name(c->q.method)) == 0) {
            lower[x] = v; /* f itself: d_n is symmetric up to rounding */
            start[x] = known;
            metrics_distance_cache(true);
            continue;
        }
        /* an exhaustive d_m: a bound of d_n^ex for m < n, of FBS_n for m <= n */
        bool valid = c->q.method == SL2_SEARCH_FBS ? n <= c->q.n : n < c->q.n;
        if (valid && c->levels > 0) {
            if (v > lower[x]) {
                lower[x] = v;
            }
            int lv = 0;
            while (c->folds == 0 && lv < c->levels && c->dims[lv] <= n) {
                lv++; /* a bound at least as good as these levels is known */
            }
            if (lv > start[x]) {
                start[x] = lv;
            }
        }
    }
    sqlite3_reset(st);
}

/* the memo's folded bounds of this query onto lower/start (merge by id) */
static void
memo_load(nn_ctx *c, double *lower, int *start)
{
    pthread_mutex_lock(&g_memo.mu);
    for (int i = 0; i < FOLD_MEMO; i++) {
        fold_memo *m = &g_memo.m[i];
        if (m->count == 0 || m->n != c->q.n || strcmp(m->qid, c->qid) != 0) {
            continue;
        }
        m->used = ++g_memo.clock;
        bool same = m->method == c->q.method && m->n0 == c->q.n0;
        /* A bound of a search stopped at the cutoff T proves f > T >= the
         * k-th best value F of that query. If this query has every candidate
         * of that one (more can only lower F) and k <= that k, then F_now <=
         * F and the candidate is out exactly as the search itself treats an
         * "above" result: as a known value that ranks after the top k
         * (sl2_knn_staged_cut; start = levels + 1). Otherwise the bound is
         * only a lower bound. */
        bool superset = c->k <= m->k;
        for (size_t a = 0, b = 0; superset && b < m->count; b++) {
            while (a < c->nc && strcmp(c->c[a].id, m->ids[b]) < 0) {
                a++;
            }
            superset = a < c->nc && strcmp(c->c[a].id, m->ids[b]) == 0;
        }
        size_t a = 0, b = 0;
        while (a < c->nc && b < m->count) {
            int cmp = strcmp(c->c[a].id, m->ids[b]);
            if (cmp == 0) {
                int lv = m->level[b] < c->folds ? m->level[b] : c->folds;
                if (lv > c->fold_level[a]) {
                    c->fold_level[a] = lv;
                    c->fold_value[a] = m->value[b];
                }
                if (lv > start[a] && start[a] <= c->folds) {
                    start[a] = lv;
                }
                lower[a] = fmax(lower[a], m->value[b]);
                if (same && m->cut[b] > 0 && start[a] <= c->levels) {
                    lower[a] = fmax(lower[a], m->cut[b]);
                    if (superset) {
                        /* kept for the next query only when valid for this k and set */
                        c->cut_value[a] = m->cut[b];
                        start[a] = c->levels + 1;
                        lower[a] = m->cut[b];
                    }
                }
            }
            a += cmp <= 0;
            b += cmp >= 0;
        }
        break;
    }
    pthread_mutex_unlock(&g_memo.mu);
}

/* this query's folded bounds into the memo (replacing its entry, or the
 * least recently used one); out of memory: nothing is kept */
static void
memo_save(nn_ctx *c)
{
    size_t cnt = c->nc ? c->nc : 1;
    char(*ids)[65] = malloc(cnt * sizeof *ids);
    int *level = malloc(cnt * sizeof *level);
    double *value = malloc(cnt * sizeof *value), *cut = malloc(cnt * sizeof *cut);
    if (!ids || !level || !value || !cut) {
        free(ids);
        free(level);
        free(value);
        free(cut);
        return;
    }
    for (size_t x = 0; x < c->nc; x++) {
        memcpy(ids[x], c->c[x].id, 65);
        level[x] = c->fold_level[x];
        value[x] = c->fold_value[x];
        cut[x] = c->cut_value[x];
    }
    pthread_mutex_lock(&g_memo.mu);
    int slot = 0;
    for (int i = 0; i < FOLD_MEMO; i++) {
        fold_memo *m = &g_memo.m[i];
        if (m->count > 0 && m->n == c->q.n && strcmp(m->qid, c->qid) == 0) {
            slot = i;
            break;
        }
        if (m->used < g_memo.m[slot].used) {
            slot = i;
        }
    }
    fold_memo *m = &g_memo.m[slot];
    free(m->ids);
    free(m->level);
    free(m->value);
    free(m->cut);
    snprintf(m->qid, sizeof m->qid, "%s", c->qid);
    m->n = c->q.n;
    m->count = c->nc;
    m->ids = ids;
    m->level = level;
    m->value = value;
    m->n0 = c->q.n0;
    m->method = c->q.method;
    m->k = c->k;
    m->cut = cut;
    m->used = ++g_memo.clock;
    pthread_mutex_unlock(&g_memo.mu);
}

static void
nearest_work(req *r, bool canceled)
{
    (void)canceled;
    params *p = http_state(r);
    db *d = db_thread();
    if (!d) {
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    double t0 = now_s();
    apierr e;
    if (p->mesh_body) {
        size_t len;
        const char *body = http_body(r, &len);
        sl2_mesh_opts mo;
        pipeline_mesh_opts(&mo);
        mo.largest_component = p->largest_component;
        mo.drop_degenerate = p->drop_degenerate;
        sl2_error err;
        sl2_error_clear(&err);
        if (sl2_mesh_read_buffer(body, len, "body", &mo, &p->mesh, &err) != SL2_OK) {
            pipeline_mesh_advice(&err);
            apierr_from_sl2(&e, &err);
            http_reply_err(r, &e);
            return;
        }
        if ((long)sl2_mesh_vertex_count(p->mesh) - 2 < p->q.n) {
            http_error(r, 400, "bad_parameter", "n",
                       "the query mesh has %zu vertices, too few for n = %d eigenfunctions; "
                       "use n <= %ld (vertices - 2)",
                       sl2_mesh_vertex_count(p->mesh), p->q.n,
                       (long)sl2_mesh_vertex_count(p->mesh) - 2);
            return;
        }
        pipeline_mesh_id(p->mesh, p->mesh_id);
    }
    bundle *qb = NULL;
    const char *qid = p->a;
    bool stored = true;
    double eigen_s = 0;
    if (p->mesh) {
        /* a mesh body: use the stored shape if it is one, else solve here */
        qid = p->mesh_id;
        if (check_ready(d, qid, "body", &e) != 0 || cache_get(d, qid, &qb, &e) != 0) {
            stored = false;
            sl2_error err;
            sl2_error_clear(&err);
            void *blob = NULL;
            size_t bs = 0;
            sl2_eigen *eg = NULL;
            if (pipeline_eigen(p->mesh, http_progress, r, &blob, &bs, &eg, &eigen_s, &err) != SL2_OK) {
                apierr_from_sl2(&e, &err);
                http_reply_err(r, &e);
                return;
            }
            free(blob);
            qb = bundle_new(qid, p->mesh, eg);
            p->mesh = NULL; /* owned by the bundle now */
            if (!qb) {
                http_error(r, 503, "out_of_memory", "", "out of memory; retry later");
                return;
            }
        }
    } else if (cache_get(d, qid, &qb, &e) != 0) {
        strncpy(e.where, "shape", sizeof e.where);
        http_reply_err(r, &e);
        return;
    }
    sqlite3_stmt *st = db_stmt(d, SQL_CANDIDATES);
    if (!st) {
        bundle_unref(qb);
        http_error(r, 500, "internal_error", "", "internal error reading the database");
        return;
    }
    sqlite3_bind_text(st, 1, qid, -1, SQLITE_STATIC);
    if (p->has_label) {
        sqlite3_bind_text(st, 2, p->label, -1, SQLITE_STATIC);
    }
    sqlite3_bind_int(st, 3, p->q.n);
    long too_small = 0;
    sqlite3_stmt *ts = db_stmt(d, SQL_TOO_SMALL);
    if (ts) {
        sqlite3_bind_text(ts, 1, qid, -1, SQLITE_STATIC);
        if (p->has_label) {
            sqlite3_bind_text(ts, 2, p->label, -1, SQLITE_STATIC);
        }
        sqlite3_bind_int(ts, 3, p->q.n);
        if (sqlite3_step(ts) == SQLITE_ROW) {
            too_small = (long)sqlite3_column_int64(ts, 0);
        }
        sqlite3_reset(ts);
    }
    nn_ctx *c = calloc(1, sizeof *c);
    size_t cap = 64, nc = 0;
    cand *cs = malloc(cap * sizeof *cs);
    bool oom = !c || !cs;
    int src = SQLITE_DONE;
    while (!oom && (src = sqlite3_step(st)) == SQLITE_ROW) {
        if (nc == cap) {
            cand *c2 = realloc(cs, 2 * cap * sizeof *cs);
            if (!c2) {
                oom = true;
                break;
            }
            cs = c2;
            cap *= 2;
        }
        snprintf(cs[nc].id, 65, "%s", (const char *)sqlite3_column_text(st, 0));
        cs[nc].name = strdup((const char *)sqlite3_column_text(st, 1));
        cs[nc].label = strdup((const char *)sqlite3_column_text(st, 2));
        cs[nc].gone = false;
        nc++;
    }
    /* an error ends the walk as the last row does: a candidate list cut
     * short would answer 200 with a wrong top k */
    bool read_failed = !oom && src != SQLITE_DONE;
    if (read_failed) {
        log_msg(LOG_ERROR, "listing nearest candidates: %s", db_errmsg(d));
    }
    sqlite3_reset(st);
    size_t k = (size_t)p->k;
    double *lower = oom ? NULL : calloc(nc ? nc : 1, sizeof *lower);
    int *start = oom ? NULL : calloc(nc ? nc : 1, sizeof *start);
    size_t *idx = oom ? NULL : malloc(k * sizeof *idx);
    double *val = oom ? NULL : malloc(k * sizeof *val);
    size_t calls[NN_MAX_LEVELS + 1] = {0};
    sl2_knn_result kres = {0};
    int rc = 0;
    if (read_failed) {
        if (!apierr_storage(&e, src, "the candidates could not be read")) {
            apierr_set(&e, 500, "internal_error", "", "internal error reading the database");
        }
        rc = -1;
    } else if (oom || !lower || !start || !idx || !val) {
        apierr_set(&e, 503, "out_of_memory", "", "out of memory; retry later");
        rc = -1;
    } else {
        /* candidates by id, so ties in distance go to the smaller id */
        qsort(cs, nc, sizeof *cs, cand_cmp);
        c->r = r;
        c->d = d;
        c->qb = qb;
        c->qid = qid;
        c->stored = stored;
        c->prune = p->prune;
        c->c = cs;
        c->nc = nc;
        c->k = k;
        c->q = p->q;
        c->levels = 0;
        long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
        int all = ncpu > 0 ? (int)ncpu : 1;
        int dt = g_cfg.distance_threads > 0 ? g_cfg.distance_threads : all;
        c->threads = g_cfg.nearest_threads > 0 ? g_cfg.nearest_threads : all;
        c->threads = c->threads > dt ? c->threads : dt;
        c->folds = p->prune && g_cfg.nearest_fold_bounds ? NFOLD : 0;
        for (; c->levels < c->folds; c->levels++) {
            c->dims[c->levels] = 0;
        }
        for (int m = 2; p->prune && m <= g_cfg.nearest_bound_max_n && m < p->q.n &&
                        c->levels < NN_MAX_LEVELS;
             m *= 2) {
            c->dims[c->levels++] = m;
        }
        if (stored) {
            nn_cached(c, lower, start);
        }
        if (c->folds > 0) {
            c->fold_level = calloc(nc ? nc : 1, sizeof *c->fold_level);
            c->fold_value = calloc(nc ? nc : 1, sizeof *c->fold_value);
            c->cut_value = calloc(nc ? nc : 1, sizeof *c->cut_value);
            if (!c->fold_level || !c->fold_value || !c->cut_value) {
                free(c->fold_level);
                free(c->fold_value);
                free(c->cut_value);
                c->fold_level = NULL; /* no memo: still exact */
                c->fold_value = NULL;
                c->cut_value = NULL;
            } else {
                memo_load(c, lower, start);
            }
        }
        size_t pre = nn_prefold(c, lower, start);
        sl2_error err;
        sl2_error_clear(&err);
        ah_start(c);
        sl2_status s = sl2_knn_staged_cut(nc, c->levels, lower, start, k, nn_level, c, idx, val,
                                          calls, &kres, &err);
        ah_stop(c);
        sl2_index_free(c->qix);
        c->qix = NULL;
        calls[0] += pre; /* the first level's calls, wherever they ran */
        if (c->fold_level) {
            memo_save(c);
        }
        if (s != SL2_OK) {
            if (s == SL2_ECANCELED) {
                e = c->e;
            } else if (s == SL2_ENOMEM) {
                apierr_set(&e, 503, "out_of_memory", "", "out of memory; retry later");
            } else {
                log_msg(LOG_ERROR, "nearest %s: %s", qid, err.message);
                apierr_set(&e, 500, "internal_error", "", "internal error in the nearest search");
            }
            rc = -1;
        }
        if (stored) {
            nn_flush(c);
        }
    }
    bundle_unref(qb);
    json_t *res = rc == 0 ? json_array() : NULL;
    size_t gone = 0;
    for (size_t i = 0; i < nc; i++) {
        gone += cs[i].gone;
    }
    for (size_t j = 0; res && j < kres.found; j++) {
        const cand *h = &cs[idx[j]];
        if (h->gone) {
            continue;
        }
        json_array_append_new(res, json_pack("{s:s,s:s,s:s,s:f}", "id", h->id, "name",
                                             h->name ? h->name : "", "label",
                                             h->label ? h->label : "", "distance", val[j]));
    }
    size_t bounds = 0;
    json_t *bn = json_array(), *bl = json_array();
    for (int l = 0; c && l < c->levels; l++) {
        bounds += calls[l];
        char name[32];
        if (l < c->folds) {
            snprintf(name, sizeof name, "fold %d/%d", FOLD_LEVELS[l].depth, FOLD_LEVELS[l].leaf);
        } else {
            json_array_append_new(bn, json_integer(c->dims[l]));
            snprintf(name, sizeof name, "d_%d", c->dims[l]);
        }
        json_array_append_new(bl, json_pack("{s:s,s:I}", "bound", name, "calls",
                                            (json_int_t)calls[l]));
    }
    for (size_t i = 0; i < nc; i++) {
        free(cs[i].name);
        free(cs[i].label);
    }
    double bounds_s = c ? c->bounds_s : 0, exact_s = c ? c->exact_s : 0;
    size_t stored_folds = c ? atomic_load(&c->stored_folds) : 0;
    size_t ahead_used = c ? c->ahead_used : 0;
    if (c) {
        free(c->fold_level);
        free(c->fold_value);
        free(c->cut_value);
    }
    free(cs);
    free(c);
    free(lower);
    free(start);
    free(idx);
    free(val);
    if (rc != 0) {
        json_decref(bn);
        json_decref(bl);
        http_reply_err(r, &e);
        return;
    }
    json_t *j = json_pack("{s:s,s:b,s:i,s:i,s:s,s:I,s:I,s:I,s:I,s:I,s:I,s:I,s:I,s:o,s:o,s:b,s:o,"
                          "s:{s:f,s:f,s:f,s:f}}",
                          "query", qid, "stored", stored, "n", p->q.n, "n0", p->q.n0, "method",
                          method_name(p->q.method), "candidates", (json_int_t)(nc - gone),
                          "computed", (json_int_t)kres.computed, "cut", (json_int_t)kres.cut,
                          "bounds_computed", (json_int_t)bounds, "bounds_cut",
                          (json_int_t)kres.bounds_cut, "stored_folds", (json_int_t)stored_folds,
                          "bounds_ahead", (json_int_t)ahead_used, "too_small", (json_int_t)too_small,
                          "bound_n", bn, "bound_levels", bl,
                          "pruned", p->prune,
                          "results", res,
                          "timings", "eigen_s", eigen_s, "bounds_s", bounds_s, "distances_s",
                          exact_s, "total_s", now_s() - t0);
    http_reply_json(r, 200, j);
}

bool
route_nearest_headers(req *r)
{
    static const char *const qp[] = {"k", "n", "n0", "method", "label", "prune", "largest_component", "drop_degenerate", NULL};
    if (http_check_query(r, qp) != 0) {
        return true;
    }
    char ct[128];
    http_content_type(r, ct, sizeof ct);
    if (strncmp(ct, "multipart/", 10) == 0) {
        http_error(r, 415, "unsupported_media_type", "Content-Type",
                   "send a JSON body or the mesh file itself (curl --data-binary @FILE), not a form");
        return true;
    }
    return false;
}

void
route_nearest(req *r)
{
    static const char *const fields[] = {"shape", "k", "n", "n0", "method", "label", "prune", NULL};
    size_t len;
    const char *body = http_body(r, &len);
    char ct[128];
    http_content_type(r, ct, sizeof ct);
    size_t skip = 0;
    while (skip < len && (body[skip] == ' ' || body[skip] == '\n' || body[skip] == '\r' || body[skip] == '\t')) {
        skip++;
    }
    bool is_json = strcmp(ct, "application/json") == 0 || (skip < len && body[skip] == '{');
    apierr e;
    params *p = calloc(1, sizeof *p);
    if (!p) {
        http_error(r, 503, "out_of_memory", "", "out of memory; retry later");
        return;
    }
    http_set_state(r, p, params_free);
    json_t *o = NULL;
    if (is_json) {
        static const char *const mesh_only[] = {"largest_component", "drop_degenerate"};
        for (int i = 0; i < 2; i++) {
            if (http_query(r, mesh_only[i])) {
                http_error(r, 400, "bad_parameter", mesh_only[i],
                           "%s applies to a mesh sent as the body, not to a stored shape", mesh_only[i]);
                return;
            }
        }
        if (http_query(r, "k") || http_query(r, "n") || http_query(r, "n0") ||
            http_query(r, "method") || http_query(r, "label") || http_query(r, "prune")) {
            http_error(r, 400, "bad_parameter", "query",
                       "with a JSON body give k, n, n0, method and label in the body, not the query");
            return;
        }
        o = codec_parse_object(body, len, fields, &e);
        if (!o || parse_id(o, "shape", p->a, true, &e) != 0) {
            json_decref(o);
            http_reply_err(r, &e);
            return;
        }
    } else {
        /* a mesh body: parameters come from the query string */
        if (len == 0) {
            http_error(r, 400, "empty_body", "body",
                       "send {\"shape\": ID, ...} or a mesh file as the body");
            return;
        }
        o = json_object();
        static const char *const ints[] = {"k", "n", "n0"};
        for (int i = 0; i < 3; i++) {
            const char *v = http_query(r, ints[i]);
            long x;
            if (v) {
                if (codec_param_int(ints[i], v, 0, -(1L << 40), 1L << 40, &x, &e) != 0) {
                    json_decref(o);
                    http_reply_err(r, &e);
                    return;
                }
                json_object_set_new(o, ints[i], json_integer(x));
            }
        }
        const char *v = http_query(r, "method");
        if (v) {
            json_object_set_new(o, "method", json_string(v));
        }
        bool prune;
        if (codec_param_bool("largest_component", http_query(r, "largest_component"), false,
                             &p->largest_component, &e) != 0 ||
            codec_param_bool("drop_degenerate", http_query(r, "drop_degenerate"), false, &p->drop_degenerate,
                             &e) != 0 ||
            codec_param_bool("prune", http_query(r, "prune"), true, &prune, &e) != 0) {
            json_decref(o);
            http_reply_err(r, &e);
            return;
        }
        if (http_query(r, "prune")) {
            json_object_set_new(o, "prune", json_boolean(prune));
        }
        v = http_query(r, "label");
        if (v) {
            json_t *s = json_string(v);
            if (!s) {
                json_decref(o);
                http_error(r, 400, "bad_parameter", "label", "label must be UTF-8 text");
                return;
            }
            json_object_set_new(o, "label", s);
        }
    }
    const char *label = NULL;
    if (parse_nm(o, 20, p, &e) != 0 ||
        codec_int(o, "k", 5, 1, g_cfg.max_results, &p->k, &e) != 0 ||
        codec_str(o, "label", NULL, &label, &e) != 0) {
        json_decref(o);
        http_reply_err(r, &e);
        return;
    }
    json_t *jp = json_object_get(o, "prune");
    if (jp && !json_is_boolean(jp)) {
        json_decref(o);
        http_error(r, 400, "bad_parameter", "prune", "prune must be true or false");
        return;
    }
    p->prune = !jp || json_is_true(jp);
    if (label) {
        if (strlen(label) > 256) {
            json_decref(o);
            http_error(r, 400, "bad_parameter", "label", "label is longer than 256 bytes");
            return;
        }
        snprintf(p->label, sizeof p->label, "%s", label);
        p->has_label = true;
    }
    json_decref(o);
    db *d = db_thread();
    if (!d) {
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    /* a mesh body is read by the worker (nearest_work): it is real work */
    p->mesh_body = !is_json;
    if (is_json && check_ready_n(d, p->a, "shape", p->q.n, &e) != 0) {
        http_reply_err(r, &e);
        return;
    }
    http_defer(r, nearest_work);
}

/* ---- POST /v1/map ---- */

static void
map_work(req *r, bool canceled)
{
    (void)canceled;
    params *p = http_state(r);
    db *d = db_thread();
    if (!d) {
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    apierr e;
    dist_out o;
    if (compute_distance(d, &p->q, http_progress, r, &o, &e) != 0) {
        /* its errors name the distance's fields: the map's are source, target */
        if (strcmp(e.where, "a") == 0 || strcmp(e.where, "b") == 0) {
            snprintf(e.where, sizeof e.where, "%s", e.where[0] == 'a' ? "source" : "target");
        }
        http_reply_err(r, &e);
        return;
    }
    bundle *bs = NULL, *bt = NULL;
    if (cache_get(d, p->a, &bs, &e) != 0 || cache_get(d, p->b, &bt, &e) != 0) {
        /* deleted since the search (cache_get's where is the id) */
        snprintf(e.where, sizeof e.where, "%s", bs ? "target" : "source");
        bundle_unref(bs);
        http_reply_err(r, &e);
        return;
    }
    sl2_error err;
    sl2_error_clear(&err);
    const sl2_embed *es = bundle_embed(bs, p->q.n, &err);
    const sl2_embed *et = es ? bundle_embed(bt, p->q.n, &err) : NULL;
    size_t nv = es ? sl2_embed_vertex_count(es) : 0;
    int32_t *tri = malloc((nv ? nv : 1) * sizeof *tri);
    int32_t *near = malloc((nv ? nv : 1) * sizeof *near);
    double *bary = malloc((nv ? nv : 1) * 3 * sizeof *bary);
    if (!es || !et || !tri || !near || !bary ||
        sl2_map(es, et, p->q.n, o.res.signs, g_cfg.distance_threads, tri, bary, near, NULL, &err) != SL2_OK) {
        if (!tri || !near || !bary) {
            apierr_set(&e, 503, "out_of_memory", "", "out of memory for a map of %zu vertices", nv);
        } else {
            apierr_from_sl2(&e, &err);
        }
        free(tri);
        free(near);
        free(bary);
        bundle_unref(bs);
        bundle_unref(bt);
        http_reply_err(r, &e);
        return;
    }
    const sl2_mesh *ms = bundle_mesh(bs), *mt = bundle_mesh(bt);
    size_t nin = sl2_mesh_input_vertex_count(ms);
    if (p->csv) {
        /* the CLI's `specl2 map -o` format: a row per input vertex of the
         * source; a vertex no face uses has an empty row */
        size_t cap = 64 + nin * 200, len = 0; /* a row is at most 6 + 3*20 + 3*24 bytes */
        char *buf = malloc(cap);
        if (buf) {
            len += (size_t)snprintf(buf, cap, "vertex,triangle,w0,w1,w2,nearest_vertex\n");
            for (size_t i = 0; i < nin; i++) {
                int64_t c = sl2_mesh_compact_index(ms, i);
                if (c < 0) {
                    len += (size_t)snprintf(buf + len, cap - len, "%zu,,,,,\n", i);
                    continue;
                }
                len += (size_t)snprintf(buf + len, cap - len, "%zu,%zu,%.17g,%.17g,%.17g,%zu\n", i,
                                        sl2_mesh_triangle_input_index(mt, (size_t)tri[c]),
                                        bary[3 * c], bary[3 * c + 1], bary[3 * c + 2],
                                        sl2_mesh_input_index(mt, (size_t)near[c]));
            }
        }
        free(tri);
        free(near);
        free(bary);
        bundle_unref(bs);
        bundle_unref(bt);
        if (!buf) {
            http_error(r, 503, "out_of_memory", "", "out of memory; retry later");
            return;
        }
        http_reply(r, 200, "text/csv", buf, len);
        return;
    }
    json_t *jv = json_array(), *jt = json_array(), *jw0 = json_array(), *jw1 = json_array(),
           *jw2 = json_array(), *jn = json_array();
    for (size_t i = 0; i < nin; i++) {
        int64_t c = sl2_mesh_compact_index(ms, i);
        if (c < 0) {
            continue;
        }
        json_array_append_new(jv, json_integer((json_int_t)i));
        json_array_append_new(
            jt, json_integer((json_int_t)sl2_mesh_triangle_input_index(mt, (size_t)tri[c])));
        json_array_append_new(jw0, json_real(bary[3 * c]));
        json_array_append_new(jw1, json_real(bary[3 * c + 1]));
        json_array_append_new(jw2, json_real(bary[3 * c + 2]));
        json_array_append_new(jn,
                              json_integer((json_int_t)sl2_mesh_input_index(mt, (size_t)near[c])));
    }
    free(tri);
    free(near);
    free(bary);
    bundle_unref(bs);
    bundle_unref(bt);
    json_t *j = json_pack("{s:s,s:s,s:i,s:i,s:s,s:f,s:o,s:{s:o,s:o,s:o,s:o,s:o,s:o}}", "source",
                          p->a, "target", p->b, "n", p->q.n, "n0", p->q.n0, "method",
                          method_name(p->q.method), "distance", o.res.distance, "signs",
                          signs_json(o.res.signs, p->q.n), "map", "vertex", jv, "triangle", jt,
                          "w0", jw0, "w1", jw1, "w2", jw2, "nearest_vertex", jn);
    http_reply_json(r, 200, j);
}

bool
route_map_headers(req *r)
{
    static const char *const qp[] = {NULL};
    return http_check_query(r, qp) != 0 || !http_json_body_ok(r);
}

void
route_map(req *r)
{
    static const char *const fields[] = {"source", "target", "n", "n0", "method", NULL};
    size_t len;
    const char *body = http_body(r, &len);
    apierr e;
    params *p = calloc(1, sizeof *p);
    if (!p) {
        http_error(r, 503, "out_of_memory", "", "out of memory; retry later");
        return;
    }
    http_set_state(r, p, params_free);
    json_t *o = codec_parse_object(body, len, fields, &e);
    if (!o || parse_id(o, "source", p->a, true, &e) != 0 ||
        parse_id(o, "target", p->b, true, &e) != 0 || parse_nm(o, 30, p, &e) != 0) {
        json_decref(o);
        http_reply_err(r, &e);
        return;
    }
    json_decref(o);
    p->q.a = p->a;
    p->q.b = p->b;
    p->csv = http_accepts(r, "text/csv");
    db *d = db_thread();
    if (!d) {
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    if (check_ready_n(d, p->a, "source", p->q.n, &e) != 0 || check_ready_n(d, p->b, "target", p->q.n, &e) != 0) {
        http_reply_err(r, &e);
        return;
    }
    http_defer(r, map_work);
}
