/* server/folds.c: packed folds beside the eigen-systems (see specl2d.h and
 * schema/sql/005_folds.sql).
 *
 * Written two ways: with the eigen-system, in the same transaction
 * (work.c), and by the background pass for shapes stored before (or whose
 * fold could not be stored), the lowest priority of the background work;
 * never by a query, which only reads them. A row is only used when its
 * version and levels are this build's; a row that does not unpack is
 * deleted and folded again, so a damaged blob costs one slow bound, never
 * a wrong one (the blob's CRC-32 is checked by sl2_fold_unpack). */
#include <stdatomic.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "specl2d.h"

static const struct {
    int depth, leaf;
} LEVELS[] = SL2_FOLD_LEVELS;
_Static_assert(FOLD_STORED_LEVELS <= (int)(sizeof LEVELS / sizeof LEVELS[0]),
               "more stored levels than fold levels");

/* what the stored levels read: the deepest clusters, the smallest leaves */
static void
pack_levels(int *depth, int *leaf)
{
    *depth = 0;
    *leaf = 1 << 30;
    for (int i = 0; i < FOLD_STORED_LEVELS; i++) {
        *depth = LEVELS[i].depth > *depth ? LEVELS[i].depth : *depth;
        *leaf = LEVELS[i].leaf < *leaf ? LEVELS[i].leaf : *leaf;
    }
}

sl2_status
folds_pack(const sl2_mesh *m, const sl2_eigen *e, int n, void **blob, size_t *size, int *n_out,
           sl2_error *err)
{
    *blob = NULL;
    *size = 0;
    int k = (int)sl2_eigen_count(e) - 1;
    n = n < k ? n : k;
    *n_out = n;
    if (n < 1) {
        sl2_error_clear(err);
        err->code = SL2_EINVAL;
        snprintf(err->message, sizeof err->message, "an eigen-system of %d pairs has nothing to fold",
                 k + 1);
        return SL2_EINVAL;
    }
    sl2_embed *em = NULL;
    sl2_fold *f = NULL;
    sl2_status s = sl2_embed_build(m, e, n, &em, err);
    if (s == SL2_OK) {
        s = sl2_fold_build(em, n, &f, err);
    }
    if (s == SL2_OK) {
        int depth, leaf;
        pack_levels(&depth, &leaf);
        s = sl2_fold_pack(f, depth, leaf, blob, size, err);
    }
    sl2_fold_destroy(f);
    sl2_embed_destroy(em);
    return s;
}

int
folds_insert(db *d, const char *id, int n, const void *blob, size_t size)
{
    int depth, leaf;
    pack_levels(&depth, &leaf);
    sqlite3_stmt *st = db_stmt(d, "INSERT OR REPLACE INTO folds (shape_id, n, version, depth, leaf, "
                                  "data, created) VALUES (?, ?, ?, ?, ?, ?, ?)");
    if (!st) {
        return SQLITE_ERROR;
    }
    sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
    sqlite3_bind_int(st, 2, n);
    sqlite3_bind_int(st, 3, (int)SL2_FOLD_VERSION);
    sqlite3_bind_int(st, 4, depth);
    sqlite3_bind_int(st, 5, leaf);
    sqlite3_bind_blob64(st, 6, blob, size, SQLITE_STATIC);
    sqlite3_bind_double(st, 7, wall_s());
    int rc = sqlite3_step(st);
    sqlite3_reset(st);
    return rc == SQLITE_DONE ? SQLITE_OK : rc;
}

long
folds_stored(db *d)
{
    int depth, leaf;
    pack_levels(&depth, &leaf);
    sqlite3_stmt *st = db_stmt(d, "SELECT count(*) FROM folds WHERE n = ? AND version = ? AND depth = ? "
                                  "AND leaf = ?");
    if (!st) {
        return -1;
    }
    sqlite3_bind_int(st, 1, g_cfg.fold_store_n);
    sqlite3_bind_int(st, 2, (int)SL2_FOLD_VERSION);
    sqlite3_bind_int(st, 3, depth);
    sqlite3_bind_int(st, 4, leaf);
    long count = sqlite3_step(st) == SQLITE_ROW ? (long)sqlite3_column_int64(st, 0) : -1;
    sqlite3_reset(st);
    return count;
}

/* The background pass walks the eigen rows once in rowid order (so a
 * database of many shapes costs one scan, not one per shape), folding
 * those without a current fold; a kick starts it again from the first. */
static struct {
    pthread_mutex_t mu;
    bool idle;            /* the last pass found nothing more to fold */
    long long from;       /* rowid of the last row it took */
    unsigned long kicks;  /* a pass's result stands only if no kick came meanwhile */
} g_backfill = {.mu = PTHREAD_MUTEX_INITIALIZER};

void
folds_backfill_kick(void)
{
    pthread_mutex_lock(&g_backfill.mu);
    g_backfill.from = 0;
    g_backfill.idle = false;
    g_backfill.kicks++;
    pthread_mutex_unlock(&g_backfill.mu);
    pool_kick();
}

int
folds_load(db *d, const char *id, int n, sl2_fold **out)
{
    *out = NULL;
    int depth, leaf;
    pack_levels(&depth, &leaf);
    sqlite3_stmt *st = db_stmt(d, "SELECT data FROM folds WHERE shape_id = ? AND n = ? AND version = ? "
                                  "AND depth = ? AND leaf = ?");
    if (!st) {
        return 0;
    }
    sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
    sqlite3_bind_int(st, 2, n);
    sqlite3_bind_int(st, 3, (int)SL2_FOLD_VERSION);
    sqlite3_bind_int(st, 4, depth);
    sqlite3_bind_int(st, 5, leaf);
    if (sqlite3_step(st) != SQLITE_ROW) {
        sqlite3_reset(st);
        return 0;
    }
    sl2_error err;
    sl2_error_clear(&err);
    sl2_status s = sl2_fold_unpack(sqlite3_column_blob(st, 0), (size_t)sqlite3_column_bytes(st, 0), out, &err);
    sqlite3_reset(st);
    if (s == SL2_OK) {
        return 1;
    }
    if (s == SL2_EFORMAT) {
        log_msg(LOG_ERROR, "stored fold of %s (n = %d) is unreadable, deleted (folded again in the "
                           "background): %s", id, n, err.message);
        st = db_stmt(d, "DELETE FROM folds WHERE shape_id = ? AND n = ?");
        if (st) {
            sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
            sqlite3_bind_int(st, 2, n);
            sqlite3_step(st);
            sqlite3_reset(st);
        }
        folds_backfill_kick();
    }
    return 0;
}

/* Once every shape has its fold at fold_store_n: drop the folds stored
 * at another n (an earlier fold_store_n) or in another format, which no
 * shape would be folded at again (0.78 MB each at n = 20 on 5k vertices) */
static void
prune_stale(db *d, int depth, int leaf)
{
    sqlite3_stmt *st = db_stmt(d, "DELETE FROM folds WHERE rowid IN (SELECT f.rowid FROM folds f "
                                  "JOIN eigen e ON e.shape_id = f.shape_id WHERE NOT (f.n = min(?1, "
                                  "e.count - 1) AND f.version = ?2 AND f.depth = ?3 AND f.leaf = ?4))");
    if (!st) {
        return;
    }
    sqlite3_bind_int(st, 1, g_cfg.fold_store_n);
    sqlite3_bind_int(st, 2, (int)SL2_FOLD_VERSION);
    sqlite3_bind_int(st, 3, depth);
    sqlite3_bind_int(st, 4, leaf);
    int rc = sqlite3_step(st);
    int gone = rc == SQLITE_DONE ? sqlite3_changes(db_sqlite(d)) : 0;
    sqlite3_reset(st);
    if (rc != SQLITE_DONE) {
        log_msg(LOG_WARN, "removing folds stored at another n: %s (tried again at the next start)", db_errmsg(d));
    } else if (gone > 0) {
        log_msg(LOG_INFO, "removed %d fold%s stored at another n or in an older format (fold_store_n = %d)", gone,
                gone == 1 ? "" : "s", g_cfg.fold_store_n);
    }
}

bool
folds_backfill_one(db *d)
{
    pthread_mutex_lock(&g_backfill.mu);
    bool idle = g_backfill.idle;
    long long from = g_backfill.from;
    unsigned long kicks = g_backfill.kicks;
    pthread_mutex_unlock(&g_backfill.mu);
    if (g_cfg.fold_store_n < 1 || idle) {
        return false;
    }
    int depth, leaf;
    pack_levels(&depth, &leaf);
    /* the n a shape's fold is stored at: fold_store_n, or its k when fewer.
     * Ids only: e.created lies after the spectrum BLOB, so reading or
     * sorting by it would walk every spectrum's overflow pages. */
    sqlite3_stmt *st = db_stmt(d, "SELECT e.rowid, e.shape_id FROM eigen e WHERE e.rowid > ?5 "
                                  "AND NOT EXISTS (SELECT 1 FROM folds f WHERE f.shape_id = e.shape_id "
                                  "AND f.n = min(?1, e.count - 1) AND f.version = ?2 AND f.depth = ?3 "
                                  "AND f.leaf = ?4) ORDER BY e.rowid LIMIT 1");
    if (!st) {
        return false;
    }
    sqlite3_bind_int(st, 1, g_cfg.fold_store_n);
    sqlite3_bind_int(st, 2, (int)SL2_FOLD_VERSION);
    sqlite3_bind_int(st, 3, depth);
    sqlite3_bind_int(st, 4, leaf);
    sqlite3_bind_int64(st, 5, (sqlite3_int64)from);
    char id[65] = "";
    void *spec = NULL;
    size_t spec_size = 0;
    double created = 0;
    int rc = sqlite3_step(st);
    if (rc == SQLITE_ROW) {
        /* a kick since the pass began (a damaged fold deleted, a failed
         * insert) restarts it from the first row: its from = 0 stays */
        pthread_mutex_lock(&g_backfill.mu);
        if (g_backfill.kicks == kicks) {
            g_backfill.from = (long long)sqlite3_column_int64(st, 0);
        }
        pthread_mutex_unlock(&g_backfill.mu);
        snprintf(id, sizeof id, "%s", (const char *)sqlite3_column_text(st, 1));
    }
    sqlite3_reset(st);
    if (!id[0]) {
        if (rc == SQLITE_DONE) {
            prune_stale(d, depth, leaf);
            pthread_mutex_lock(&g_backfill.mu);
            if (g_backfill.kicks == kicks) {
                g_backfill.idle = true; /* else the kick's rows are still to be seen */
            }
            pthread_mutex_unlock(&g_backfill.mu);
        }
        return false;
    }
    st = db_stmt(d, "SELECT spectrum, created FROM eigen WHERE shape_id = ?");
    if (!st) {
        return false;
    }
    sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
    if (sqlite3_step(st) == SQLITE_ROW) {
        spec_size = (size_t)sqlite3_column_bytes(st, 0);
        spec = malloc(spec_size ? spec_size : 1);
        if (spec) {
            memcpy(spec, sqlite3_column_blob(st, 0), spec_size);
        }
        created = sqlite3_column_double(st, 1);
    }
    sqlite3_reset(st);
    if (!spec) {
        return true; /* deleted meanwhile (or out of memory): the next call looks again */
    }
    double t0 = now_s();
    sl2_error err;
    sl2_error_clear(&err);
    sl2_mesh *m = NULL;
    sl2_eigen *e = NULL;
    void *blob = NULL;
    size_t size = 0;
    int n = 0;
    sl2_status s = sl2_spectrum_unpack(spec, spec_size, id, &m, &e, &err);
    free(spec);
    if (s == SL2_OK) {
        s = folds_pack(m, e, g_cfg.fold_store_n, &blob, &size, &n, &err);
    }
    sl2_mesh_destroy(m);
    sl2_eigen_destroy(e);
    if (s != SL2_OK) {
        log_msg(LOG_WARN, "folding %s for the nearest bounds failed (its queries load it instead): %s",
                id, err.message);
        return true; /* the pass goes on past it */
    }
    /* only for the eigen-system it was folded from */
    bool ok = db_begin(d) == SQLITE_OK;
    st = ok ? db_stmt(d, "SELECT 1 FROM eigen WHERE shape_id = ? AND created = ?") : NULL;
    if (st) {
        sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
        sqlite3_bind_double(st, 2, created);
        ok = sqlite3_step(st) == SQLITE_ROW;
        sqlite3_reset(st);
        ok = ok && folds_insert(d, id, n, blob, size) == SQLITE_OK;
    } else {
        ok = false;
    }
    if (ok) {
        ok = db_commit(d) == SQLITE_OK;
    }
    if (!ok) {
        db_rollback(d);
    }
    free(blob);
    log_msg(ok ? LOG_DEBUG : LOG_WARN, "fold of %s (n = %d, %zu bytes) %s in %.3f s", id, n, size,
            ok ? "stored" : "not stored", now_s() - t0);
    return true;
}
