/* server/cache.c: the in-memory cache of loaded shapes ("bundles").
 *
 * A bundle holds a ready shape's mesh and eigen-system, unpacked from its
 * spectrum BLOB once, and the embeddings and folds (the sign-free bounds'
 * data, sl2_fold) built from them, one per dimension n, built on first use.
 * Bundles are shared by reference count (atomic):
 * cache_get() returns a new reference, bundle_unref() drops it, and the
 * cache itself holds one reference per entry. Entries are evicted least
 * recently used first when the total size passes cache_mb; an evicted
 * bundle lives on until its last user drops it.
 *
 * Locking: g.mu guards the hash table, the LRU list and g.bytes; b->mu
 * guards b->emb[] and b->fold[] (so one thread builds an embedding while
 * others wait for it). Mesh and eigen-system are immutable and read without
 * locks. Lock order: b->mu, then g.mu (bundle_grew under b->mu), never the
 * other way round (ThreadSanitizer found cache_peek_fold's first version
 * taking b->mu under g.mu).
 */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "specl2d.h"

#define BUCKETS 4096
#define BUNDLE_INDEXES 4 /* (n, n0) hierarchies kept per shape */

struct bundle {
    char id[65];
    atomic_int refs;
    sl2_mesh *m;
    sl2_eigen *e;
    pthread_mutex_t mu;
    sl2_embed *emb[SL2_MAX_DIM + 1];
    sl2_fold *fold[SL2_MAX_DIM + 1];
    /* sign-search hierarchies (bundle_index), keyed by (n, n0) */
    struct {
        int n, n0;
        sl2_index *ix;
    } ix[BUNDLE_INDEXES];
    int nix;
    size_t bytes;
    bool cached;
    bundle *hnext;        /* hash chain */
    bundle *prev, *next;  /* LRU, most recent at head */
};

static struct {
    pthread_mutex_t mu;
    bundle *table[BUCKETS];
    bundle *head, *tail;
    size_t bytes, entries;
    /* cache_forget() calls so far: a load that saw another value before
     * its database read does not enter the cache, since the shape it read
     * may have been deleted (and forgotten) before its insert */
    atomic_ulong forgets; /* changed under mu; read without it by cache_forget_count */
} g = {.mu = PTHREAD_MUTEX_INITIALIZER};

static unsigned
bucket(const char *id)
{
    unsigned h = 2166136261u;
    for (; *id; id++) {
        h = (h ^ (unsigned char)*id) * 16777619u;
    }
    return h % BUCKETS;
}

static void
bundle_free(bundle *b)
{
    for (int i = 0; i < b->nix; i++) {
        sl2_index_free(b->ix[i].ix); /* before the embeddings it points to */
    }
    for (int i = 0; i <= SL2_MAX_DIM; i++) {
        sl2_embed_destroy(b->emb[i]);
        sl2_fold_destroy(b->fold[i]);
    }
    sl2_mesh_destroy(b->m);
    sl2_eigen_destroy(b->e);
    pthread_mutex_destroy(&b->mu);
    free(b);
}

void
bundle_ref(bundle *b)
{
    atomic_fetch_add(&b->refs, 1);
}

void
bundle_unref(bundle *b)
{
    if (b && atomic_fetch_sub(&b->refs, 1) == 1) {
        bundle_free(b);
    }
}

const sl2_mesh *
bundle_mesh(const bundle *b)
{
    return b->m;
}

const sl2_eigen *
bundle_eigen(const bundle *b)
{
    return b->e;
}

/* under g.mu */
static void
lru_unlink(bundle *b)
{
    if (b->prev) {
        b->prev->next = b->next;
    } else {
        g.head = b->next;
    }
    if (b->next) {
        b->next->prev = b->prev;
    } else {
        g.tail = b->prev;
    }
    b->prev = b->next = NULL;
}

static void
lru_push(bundle *b)
{
    b->next = g.head;
    b->prev = NULL;
    if (g.head) {
        g.head->prev = b;
    }
    g.head = b;
    if (!g.tail) {
        g.tail = b;
    }
}

/* Remove b from the table and list; returns the cache's reference to drop. */
static bundle *
detach(bundle *b)
{
    bundle **pp = &g.table[bucket(b->id)];
    while (*pp && *pp != b) {
        pp = &(*pp)->hnext;
    }
    if (*pp) {
        *pp = b->hnext;
    }
    lru_unlink(b);
    b->cached = false;
    g.bytes -= b->bytes;
    g.entries--;
    return b;
}

static void
evict_locked(bundle **drop, int *ndrop, int maxdrop)
{
    while (g.bytes > g_cfg.cache_bytes && g.tail && *ndrop < maxdrop) {
        drop[(*ndrop)++] = detach(g.tail);
    }
}

static bundle *
lookup_locked(const char *id)
{
    for (bundle *b = g.table[bucket(id)]; b; b = b->hnext) {
        if (strcmp(b->id, id) == 0) {
            return b;
        }
    }
    return NULL;
}

static const char *const SQL_LOAD =
    "SELECT s.status, s.error_message, e.spectrum FROM shapes s "
    "LEFT JOIN eigen e ON e.shape_id = s.id WHERE s.id = ?";

int
cache_get(db *d, const char *id, bundle **out, apierr *e)
{
    *out = NULL;
    pthread_mutex_lock(&g.mu);
    bundle *b = lookup_locked(id);
    if (b) {
        atomic_fetch_add(&b->refs, 1);
        lru_unlink(b);
        lru_push(b);
        pthread_mutex_unlock(&g.mu);
        metrics_shape_cache(true);
        *out = b;
        return 0;
    }
    unsigned long forgets = atomic_load(&g.forgets);
    pthread_mutex_unlock(&g.mu);
    metrics_shape_cache(false);

    sqlite3_stmt *st = db_stmt(d, SQL_LOAD);
    if (!st) {
        apierr_set(e, 500, "internal_error", "", "internal error reading the database");
        return -1;
    }
    sqlite3_bind_text(st, 1, id, -1, SQLITE_TRANSIENT);
    int rc = sqlite3_step(st);
    if (rc != SQLITE_ROW) {
        sqlite3_reset(st);
        if (rc == SQLITE_DONE) {
            apierr_set(e, 404, "not_found", id, "no shape with id %.64s", id);
        } else {
            log_msg(LOG_ERROR, "loading shape %s: %s", id, db_errmsg(d));
            apierr_set(e, 500, "internal_error", "", "internal error reading the database");
        }
        return -1;
    }
    const char *status = (const char *)sqlite3_column_text(st, 0);
    if (!status || strcmp(status, "ready") != 0 || sqlite3_column_type(st, 2) != SQLITE_BLOB) {
        if (status && strcmp(status, "failed") == 0) {
            const char *msg = (const char *)sqlite3_column_text(st, 1);
            apierr_set(e, 409, "shape_failed", id,
                       "shape %.64s has no eigen-system: its computation failed (%.600s)", id,
                       msg ? msg : "unknown error");
        } else {
            apierr_set(e, 409, "shape_not_ready", id,
                       "shape %.64s is still %s; retry when GET /v1/shapes/%.64s says ready", id,
                       status ? status : "queued", id);
            e->retry_after = g_cfg.retry_after_s;
        }
        sqlite3_reset(st);
        return -1;
    }
    sl2_error err;
    sl2_error_clear(&err);
    sl2_mesh *m = NULL;
    sl2_eigen *eg = NULL;
    sl2_status s = sl2_spectrum_unpack(sqlite3_column_blob(st, 2),
                                       (size_t)sqlite3_column_bytes(st, 2), id, &m, &eg, &err);
    sqlite3_reset(st);
    if (s != SL2_OK) {
        if (s == SL2_ENOMEM) {
            apierr_set(e, 503, "out_of_memory", "", "out of memory loading shape %.64s; retry later", id);
        } else {
            log_msg(LOG_ERROR, "stored spectrum of %s does not unpack: %s", id, err.message);
            apierr_set(e, 500, "internal_error", "", "internal error: a stored spectrum is unreadable");
        }
        return -1;
    }
    b = calloc(1, sizeof *b);
    if (!b) {
        sl2_mesh_destroy(m);
        sl2_eigen_destroy(eg);
        apierr_set(e, 503, "out_of_memory", "", "out of memory loading shape %.64s; retry later", id);
        return -1;
    }
    snprintf(b->id, sizeof b->id, "%s", id);
    b->m = m;
    b->e = eg;
    pthread_mutex_init(&b->mu, NULL);
    b->bytes = sizeof *b + 24 * sl2_mesh_input_vertex_count(m) + 12 * sl2_mesh_face_count(m) +
               8 * sl2_eigen_size(eg) * (sl2_eigen_count(eg) + 2);
    atomic_store(&b->refs, 2); /* the caller's and the cache's */

    bundle *drop[16];
    int ndrop = 0;
    pthread_mutex_lock(&g.mu);
    bundle *other = lookup_locked(id);
    if (other) { /* another thread loaded it meanwhile: use that one */
        atomic_fetch_add(&other->refs, 1);
        pthread_mutex_unlock(&g.mu);
        bundle_free(b);
        *out = other;
        return 0;
    }
    if (atomic_load(&g.forgets) != forgets) {
        /* a shape was deleted since the read, perhaps this one: the
         * caller's alone (a DELETE between the read and this insert left
         * a deleted shape's bundle cached until evicted) */
        pthread_mutex_unlock(&g.mu);
        atomic_store(&b->refs, 1);
        *out = b;
        return 0;
    }
    unsigned h = bucket(id);
    b->hnext = g.table[h];
    g.table[h] = b;
    b->cached = true;
    lru_push(b);
    g.bytes += b->bytes;
    g.entries++;
    evict_locked(drop, &ndrop, 16);
    /* never evict the one just loaded from under its caller: it has 2 refs */
    pthread_mutex_unlock(&g.mu);
    for (int i = 0; i < ndrop; i++) {
        bundle_unref(drop[i]);
    }
    *out = b;
    return 0;
}

bundle *
bundle_new(const char *id, sl2_mesh *m, sl2_eigen *e)
{
    bundle *b = calloc(1, sizeof *b);
    if (!b) {
        sl2_mesh_destroy(m);
        sl2_eigen_destroy(e);
        return NULL;
    }
    snprintf(b->id, sizeof b->id, "%s", id);
    b->m = m;
    b->e = e;
    pthread_mutex_init(&b->mu, NULL);
    atomic_store(&b->refs, 1);
    return b;
}

/* a bundle grew by add bytes (under b->mu) */
static void
bundle_grew(bundle *b, size_t add)
{
    pthread_mutex_lock(&g.mu);
    b->bytes += add;
    if (b->cached) {
        g.bytes += add;
    }
    pthread_mutex_unlock(&g.mu);
}

static bool
dim_ok(int n, sl2_error *err)
{
    if (n >= 1 && n <= SL2_MAX_DIM) {
        return true;
    }
    sl2_error_clear(err);
    err->code = SL2_EINVAL;
    snprintf(err->message, sizeof err->message, "embedding dimension %d is not in [1, %d]", n,
             SL2_MAX_DIM);
    return false;
}

/* under b->mu */
static sl2_embed *
embed_locked(bundle *b, int n, sl2_error *err)
{
    sl2_embed *em = b->emb[n];
    if (!em) {
        if (sl2_embed_build(b->m, b->e, n, &em, err) == SL2_OK) {
            b->emb[n] = em;
            bundle_grew(b, 8 * sl2_embed_vertex_count(em) * ((size_t)n + 1) +
                               12 * sl2_embed_face_count(em));
        } else {
            em = NULL;
        }
    }
    return em;
}

const sl2_embed *
bundle_embed(bundle *b, int n, sl2_error *err)
{
    if (!dim_ok(n, err)) {
        return NULL;
    }
    pthread_mutex_lock(&b->mu);
    sl2_embed *em = embed_locked(b, n, err);
    pthread_mutex_unlock(&b->mu);
    return em;
}

const sl2_index *
bundle_index(bundle *b, int n, int n0)
{
    sl2_error err;
    sl2_error_clear(&err);
    if (!dim_ok(n, &err)) {
        return NULL;
    }
    pthread_mutex_lock(&b->mu);
    sl2_index *ix = NULL;
    for (int i = 0; i < b->nix && !ix; i++) {
        if (b->ix[i].n == n && b->ix[i].n0 == n0) {
            ix = b->ix[i].ix;
        }
    }
    if (ix) {
        metrics_index_cache(true);
    } else if (b->nix < BUNDLE_INDEXES) {
        sl2_embed *em = embed_locked(b, n, &err);
        if (em && sl2_index_build(em, n, n0, &ix, &err) == SL2_OK) {
            metrics_index_cache(false);
            b->ix[b->nix].n = n;
            b->ix[b->nix].n0 = n0;
            b->ix[b->nix].ix = ix;
            b->nix++;
            /* counted at its full size: searches build its levels later */
            bundle_grew(b, sl2_index_bytes_full(ix));
        } else {
            ix = NULL;
        }
    }
    pthread_mutex_unlock(&b->mu);
    return ix;
}

const sl2_fold *
bundle_fold(bundle *b, int n, sl2_error *err)
{
    if (!dim_ok(n, err)) {
        return NULL;
    }
    pthread_mutex_lock(&b->mu);
    sl2_fold *f = b->fold[n];
    sl2_embed *em = f ? NULL : embed_locked(b, n, err);
    if (em) {
        if (sl2_fold_build(em, n, &f, err) == SL2_OK) {
            b->fold[n] = f;
            bundle_grew(b, sl2_fold_bytes(f));
        } else {
            f = NULL;
        }
    }
    pthread_mutex_unlock(&b->mu);
    return f;
}

bundle *
cache_peek_fold(const char *id, int n)
{
    if (n < 1 || n > SL2_MAX_DIM) {
        return NULL;
    }
    /* b->mu is never taken under g.mu: bundle_fold holds b->mu and then
     * takes g.mu (bundle_grew), so the other order could deadlock */
    pthread_mutex_lock(&g.mu);
    bundle *b = lookup_locked(id);
    if (b) {
        atomic_fetch_add(&b->refs, 1);
    }
    pthread_mutex_unlock(&g.mu);
    if (!b) {
        return NULL;
    }
    pthread_mutex_lock(&b->mu);
    bool has = b->fold[n] != NULL;
    pthread_mutex_unlock(&b->mu);
    if (!has) {
        bundle_unref(b);
        return NULL;
    }
    pthread_mutex_lock(&g.mu);
    if (b->cached) { /* not evicted meanwhile */
        lru_unlink(b);
        lru_push(b);
    }
    pthread_mutex_unlock(&g.mu);
    return b;
}

void
cache_forget(const char *id)
{
    pthread_mutex_lock(&g.mu);
    atomic_fetch_add(&g.forgets, 1);
    bundle *b = lookup_locked(id);
    if (b) {
        detach(b);
    }
    pthread_mutex_unlock(&g.mu);
    bundle_unref(b);
}

unsigned long
cache_forget_count(void)
{
    return atomic_load(&g.forgets);
}

void
cache_stats(size_t *entries, size_t *bytes)
{
    pthread_mutex_lock(&g.mu);
    *entries = g.entries;
    *bytes = g.bytes;
    pthread_mutex_unlock(&g.mu);
}

void
cache_clear(void)
{
    for (;;) {
        pthread_mutex_lock(&g.mu);
        bundle *b = g.head ? detach(g.head) : NULL;
        pthread_mutex_unlock(&g.mu);
        if (!b) {
            break;
        }
        bundle_unref(b);
    }
}
