/* server/work.c: background work claimed by idle workers (see pool.c).
 *
 * The queues are tables, so they survive restarts:
 *  - shapes with status 'queued' need their eigen-system. A worker claims
 *    the oldest one by flipping it to 'computing' in one UPDATE ... RETURNING
 *    (atomic in SQLite, so two workers never take the same shape), solves,
 *    and stores eigen row + status 'ready' in one transaction. A crash
 *    leaves it 'computing'; work_recover() puts it back to 'queued'.
 *  - jobs with status 'queued' (and not_before passed). A worker runs a
 *    whole matrix job, pair by pair, through the distance cache, so a job
 *    resumed after a restart skips the pairs it already did. A job whose
 *    shapes are still computing goes back to 'queued' for a few seconds.
 * Eigen-systems go first: jobs wait for them anyway.
 *
 * A write that does not go through (the disk full, the database locked by
 * another process past busy_timeout_ms) pauses all of it for STORE_PAUSE_S
 * (store_trouble): a claim whose commit failed took nothing, and retrying
 * at once would solve the same shape again and again; a shape or job left
 * 'computing' or 'running' because even putting it back failed goes back
 * to the queue before anything else is claimed, not at the next start.
 */
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "specl2d.h"

/* ---- storage trouble ---- */

#define STORE_PAUSE_S 5.0
#define MAX_REQUEUE 64

static const char *const SQL_REQUEUE_SHAPE =
    "UPDATE shapes SET status = 'queued' WHERE id = ?1 AND status = 'computing'";
static const char *const SQL_REQUEUE_JOB =
    "UPDATE jobs SET status = 'queued', started = NULL WHERE id = ?1 AND status = 'running'";

static struct {
    pthread_mutex_t mu;
    double pause_until; /* now_s(); no background work before it */
    struct {
        const char *sql; /* SQL_REQUEUE_SHAPE or SQL_REQUEUE_JOB */
        char id[65];
    } requeue[MAX_REQUEUE];
    int nrequeue;
    bool requeuing;       /* a worker is putting requeue[] back (without mu held) */
    char last_error[256]; /* the last failed write, for GET /v1/health */
    double last_at;       /* wall_s() of it */
} g_trouble = {.mu = PTHREAD_MUTEX_INITIALIZER};

void
work_store_failed(const char *what, const char *error)
{
    pthread_mutex_lock(&g_trouble.mu);
    g_trouble.pause_until = now_s() + STORE_PAUSE_S;
    snprintf(g_trouble.last_error, sizeof g_trouble.last_error, "%s: %s", what, error);
    g_trouble.last_at = wall_s();
    pthread_mutex_unlock(&g_trouble.mu);
}

void
work_reply_write_failed(req *r, int rc, const char *what, const char *error, const char *internal)
{
    apierr e;
    if (apierr_storage(&e, rc, what)) {
        work_store_failed(what, error);
        http_reply_err(r, &e);
    } else {
        http_error(r, 500, "internal_error", "", "%s", internal);
    }
}

bool
work_storage_state(char *error, size_t len, double *at)
{
    pthread_mutex_lock(&g_trouble.mu);
    bool trouble = now_s() < g_trouble.pause_until || g_trouble.nrequeue > 0;
    if (trouble) {
        snprintf(error, len, "%s", g_trouble.last_error);
        *at = g_trouble.last_at;
    }
    pthread_mutex_unlock(&g_trouble.mu);
    return trouble;
}

/* A write failed (what, of shape or job id; NULL: none) with the
 * connection's error: pause the background work, and with requeue_sql
 * remember that id is still marked as being worked on, to put it back to
 * the queue once writes go through. */
static void
store_trouble(db *d, const char *what, const char *id, const char *requeue_sql, const char *error)
{
    if (!error) {
        error = db_errmsg(d); /* the failed call was the connection's last */
    }
    log_msg(LOG_ERROR,
            "%s%s%s: cannot write the database %s: %s; eigen-systems and jobs pause for %.0f s, "
            "then retry (free space on its file system, or end what holds it locked)",
            what, id ? " " : "", id ? id : "", g_cfg.db_path, error, STORE_PAUSE_S);
    char w[160];
    snprintf(w, sizeof w, "%s%s%s", what, id ? " " : "", id ? id : "");
    work_store_failed(w, error);
    pthread_mutex_lock(&g_trouble.mu);
    if (requeue_sql && g_trouble.nrequeue < MAX_REQUEUE) {
        g_trouble.requeue[g_trouble.nrequeue].sql = requeue_sql;
        snprintf(g_trouble.requeue[g_trouble.nrequeue].id, sizeof g_trouble.requeue[0].id, "%s", id);
        g_trouble.nrequeue++;
    } else if (requeue_sql) {
        log_msg(LOG_WARN, "%s stays marked as being worked on until the next start", id);
    }
    pthread_mutex_unlock(&g_trouble.mu);
}

/* False while paused, or while what store_trouble() remembered cannot be
 * put back to the queue yet (or another worker is putting it back). The
 * SQLite calls run without g_trouble.mu held: one may wait busy_timeout_ms
 * for a lock, and GET /v1/health and uploads take the mutex. */
static bool
store_ok(db *d)
{
    struct {
        const char *sql;
        char id[65];
    } todo[MAX_REQUEUE];
    pthread_mutex_lock(&g_trouble.mu);
    bool ok = now_s() >= g_trouble.pause_until && !g_trouble.requeuing;
    int n = ok ? g_trouble.nrequeue : 0;
    for (int i = 0; i < n; i++) {
        todo[i].sql = g_trouble.requeue[i].sql;
        memcpy(todo[i].id, g_trouble.requeue[i].id, sizeof todo[i].id);
    }
    g_trouble.requeuing = n > 0;
    pthread_mutex_unlock(&g_trouble.mu);
    if (n == 0) {
        return ok;
    }
    int done = 0; /* todo[0 .. done) are back in the queue */
    while (done < n) {
        sqlite3_stmt *st = db_stmt(d, todo[done].sql);
        bool put = false;
        if (st) {
            sqlite3_bind_text(st, 1, todo[done].id, -1, SQLITE_STATIC);
            put = sqlite3_step(st) == SQLITE_DONE;
            sqlite3_reset(st);
        }
        if (!put) {
            break;
        }
        log_msg(LOG_INFO, "%s: back in the queue", todo[done].id);
        done++;
    }
    pthread_mutex_lock(&g_trouble.mu);
    /* entries added meanwhile follow the n copied; drop the first done */
    memmove(g_trouble.requeue, g_trouble.requeue + done,
            (size_t)(g_trouble.nrequeue - done) * sizeof g_trouble.requeue[0]);
    g_trouble.nrequeue -= done;
    g_trouble.requeuing = false;
    ok = done == n;
    if (!ok) {
        g_trouble.pause_until = now_s() + STORE_PAUSE_S;
    }
    pthread_mutex_unlock(&g_trouble.mu);
    return ok;
}

/* ---- eigen-systems ---- */

static const char *const SQL_CLAIM_SHAPE =
    "UPDATE shapes SET status = 'computing', updated = ?1 WHERE id = "
    "(SELECT id FROM shapes WHERE status = 'queued' ORDER BY created, rowid LIMIT 1) "
    "RETURNING id, mesh, created";

/* A running eigen-system's watch: the server's stop, and its shape's row
 * (checked twice a second), so that a DELETE, or a DELETE and the same
 * mesh uploaded again (a new row that another worker computes), ends the
 * solve instead of leaving it to run for nothing. */
typedef struct eigen_watch {
    db *d;
    const char *id;
    double created; /* the row claimed (a rowid can come back after a delete) */
    double next;         /* now_s() of the next look at the row */
    unsigned long forgets; /* cache_forget_count() at the last look */
    bool gone;
} eigen_watch;

static int
stop_progress(void *user, double fraction)
{
    (void)fraction;
    eigen_watch *w = user;
    if (pool_stopping()) {
        return 1;
    }
    double now = now_s();
    if (!w || now < w->next) {
        return 0;
    }
    w->next = now + 0.5;
    /* the solver calls this holding its ARPACK lock: the database is read
     * only after some DELETE, never on every look */
    unsigned long f = cache_forget_count();
    if (f == w->forgets) {
        return 0;
    }
    w->forgets = f;
    sqlite3_stmt *st = db_stmt(w->d, "SELECT created FROM shapes WHERE id = ?");
    if (!st) {
        return 0;
    }
    sqlite3_bind_text(st, 1, w->id, -1, SQLITE_STATIC);
    int rc = sqlite3_step(st);
    /* a read error is no reason to stop: only a row that is gone or new */
    w->gone = rc == SQLITE_DONE || (rc == SQLITE_ROW && sqlite3_column_double(st, 0) != w->created);
    sqlite3_reset(st);
    return w->gone ? 1 : 0;
}

static bool
shape_set_status(db *d, const char *id, const char *status, const char *code, const char *msg)
{
    sqlite3_stmt *st = db_stmt(d, "UPDATE shapes SET status = ?2, error_code = ?3, "
                                  "error_message = ?4, updated = ?5 WHERE id = ?1 "
                                  "AND status = 'computing'");
    if (!st) {
        return false;
    }
    sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 2, status, -1, SQLITE_STATIC);
    if (code) {
        sqlite3_bind_text(st, 3, code, -1, SQLITE_STATIC);
        sqlite3_bind_text(st, 4, msg, -1, SQLITE_STATIC);
    }
    sqlite3_bind_double(st, 5, wall_s());
    bool ok = sqlite3_step(st) == SQLITE_DONE;
    if (!ok) {
        log_msg(LOG_ERROR, "shape %s: cannot set status %s: %s", id, status, db_errmsg(d));
    }
    sqlite3_reset(st);
    return ok;
}

static bool
run_one_eigen(db *d)
{
    sqlite3_stmt *st = db_stmt(d, SQL_CLAIM_SHAPE);
    if (!st) {
        return false;
    }
    sqlite3_bind_double(st, 1, wall_s());
    int rc = sqlite3_step(st);
    if (rc != SQLITE_ROW) {
        if (rc != SQLITE_DONE) {
            log_msg(LOG_WARN, "claiming a shape: %s", db_errmsg(d));
        }
        sqlite3_reset(st);
        return false;
    }
    char id[65];
    snprintf(id, sizeof id, "%s", (const char *)sqlite3_column_text(st, 0));
    double created = sqlite3_column_double(st, 2);
    size_t mlen = (size_t)sqlite3_column_bytes(st, 1);
    void *mblob = malloc(mlen ? mlen : 1);
    if (mblob) {
        memcpy(mblob, sqlite3_column_blob(st, 1), mlen);
    }
    /* finish the UPDATE statement so the write transaction ends; when its
     * commit fails (a full disk), the shape was not claimed */
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
    }
    if (rc != SQLITE_DONE) {
        store_trouble(d, "claiming a shape", NULL, NULL, NULL);
        sqlite3_reset(st);
        free(mblob);
        return false;
    }
    sqlite3_reset(st);
    if (!mblob) {
        shape_set_status(d, id, "queued", NULL, NULL);
        return false;
    }
    log_msg(LOG_INFO, "eigen-system of %s: started", id);
    sl2_error err;
    sl2_error_clear(&err);
    sl2_mesh *m = NULL;
    sl2_status s = pipeline_mesh_unpack(mblob, mlen, &m, &err);
    free(mblob);
    void *blob = NULL;
    size_t blob_size = 0;
    sl2_eigen *e = NULL;
    double solve_s = 0;
    double t0 = now_s();
    eigen_watch watch = {d, id, created, now_s() + 0.5, cache_forget_count(), false};
    if (s == SL2_OK) {
        s = pipeline_eigen(m, stop_progress, &watch, &blob, &blob_size, &e, &solve_s, &err);
    }
    if (s == SL2_ECANCELED && watch.gone) {
        /* nothing to store or to put back: the row is gone, or another's */
        log_msg(LOG_INFO, "eigen-system of %s: stopped, the shape was deleted", id);
        sl2_mesh_destroy(m);
        return true;
    }
    /* the packed fold for the nearest bounds (folds.c), stored with it; if
     * that fails, the background pass tries again once this commits */
    void *fblob = NULL;
    bool refold = g_cfg.fold_store_n > 0;
    size_t fsize = 0;
    int fn = 0;
    if (s == SL2_OK && g_cfg.fold_store_n > 0) {
        sl2_error ferr;
        sl2_error_clear(&ferr);
        if (folds_pack(m, e, g_cfg.fold_store_n, &fblob, &fsize, &fn, &ferr) != SL2_OK) {
            log_msg(LOG_WARN, "folding %s for the nearest bounds failed (its queries load it instead): %s",
                    id, ferr.message);
            fblob = NULL;
        }
    }
    sl2_mesh_destroy(m);
    if (s == SL2_ECANCELED || (s == SL2_ENOMEM && pool_stopping())) {
        shape_set_status(d, id, "queued", NULL, NULL); /* resumes at the next start */
        return true;
    }
    if (s != SL2_OK) {
        log_msg(LOG_WARN, "eigen-system of %s failed: %s: %s", id, sl2_status_name(s), err.message);
        metrics_eigen_done(false, now_s() - t0);
        if (!shape_set_status(d, id, "failed", sl2_status_name(s), err.message)) {
            store_trouble(d, "recording the failed eigen-system of", id, SQL_REQUEUE_SHAPE, NULL);
            return false;
        }
        return true;
    }
    size_t count = sl2_eigen_count(e);
    sl2_eigen_opts eo;
    sl2_eigen_opts_init(&eo);
    bool ok = db_begin(d) == SQLITE_OK;
    st = ok ? db_stmt(d, "INSERT OR REPLACE INTO eigen (shape_id, format_version, k, count, sigma, "
                         "tol, lumped, max_residual, solve_s, eigenvalues, spectrum, created) "
                         "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)")
            : NULL;
    if (st) {
        sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
        sqlite3_bind_int(st, 2, (int)SL2_SPECTRUM_VERSION);
        sqlite3_bind_int(st, 3, pipeline_k_for(sl2_eigen_size(e)));
        sqlite3_bind_int64(st, 4, (sqlite3_int64)count);
        sqlite3_bind_double(st, 5, sl2_eigen_sigma(e));
        sqlite3_bind_double(st, 6, eo.tol);
        sqlite3_bind_int(st, 7, g_cfg.lumped_mass ? 1 : 0);
        sqlite3_bind_double(st, 8, sl2_eigen_max_residual(e));
        sqlite3_bind_double(st, 9, solve_s);
        sqlite3_bind_blob64(st, 10, sl2_eigen_values(e), 8 * count, SQLITE_STATIC);
        sqlite3_bind_blob64(st, 11, blob, blob_size, SQLITE_STATIC);
        sqlite3_bind_double(st, 12, wall_s());
        rc = sqlite3_step(st);
        sqlite3_reset(st);
        ok = rc == SQLITE_DONE;
        if (!ok && rc != SQLITE_CONSTRAINT) {
            log_msg(LOG_ERROR, "storing the eigen-system of %s: %s", id, db_errmsg(d));
        }
    } else {
        ok = false;
    }
    if (ok) {
        /* folds of a replaced eigen-system are not this one's */
        st = db_stmt(d, "DELETE FROM folds WHERE shape_id = ?");
        ok = st != NULL;
        if (st) {
            sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
            ok = sqlite3_step(st) == SQLITE_DONE;
            sqlite3_reset(st);
        }
        if (ok && fblob) {
            /* a failure is not worth losing the eigen-system for */
            refold = folds_insert(d, id, fn, fblob, fsize) != SQLITE_OK;
            if (refold) {
                log_msg(LOG_WARN, "storing the fold of %s: %s (folded again in the background)", id,
                        db_errmsg(d));
            }
        }
    }
    int changed = 0;
    if (ok) {
        st = db_stmt(d, "UPDATE shapes SET status = 'ready', error_code = NULL, "
                        "error_message = NULL, updated = ?2 WHERE id = ?1 AND status = 'computing'");
        ok = st != NULL;
        if (st) {
            sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
            sqlite3_bind_double(st, 2, wall_s());
            ok = sqlite3_step(st) == SQLITE_DONE;
            changed = sqlite3_changes(db_sqlite(d));
            sqlite3_reset(st);
        }
    }
    if (ok && changed == 1) {
        ok = db_commit(d) == SQLITE_OK;
    }
    /* not stored for want of a write (not because the shape is gone: the
     * foreign key, or no row to set ready) */
    bool trouble = !ok && sqlite3_errcode(db_sqlite(d)) != SQLITE_CONSTRAINT;
    char why[256] = ""; /* before the rollback and the requeue overwrite it */
    if (trouble) {
        snprintf(why, sizeof why, "%s", db_errmsg(d));
    }
    if (!(ok && changed == 1)) {
        db_rollback(d); /* deleted meanwhile, or an error */
    }
    free(blob);
    free(fblob);
    sl2_eigen_destroy(e);
    /* a solve whose result was not stored (the storage's trouble: retried;
     * or the shape deleted meanwhile) is neither computed nor failed */
    if (ok && changed == 1) {
        metrics_eigen_done(true, now_s() - t0);
    }
    if (ok && changed == 1) {
        log_msg(LOG_INFO, "eigen-system of %s: %zu pairs in %.3f s", id, count, solve_s);
        if (refold) {
            folds_backfill_kick();
        }
        pool_kick(); /* jobs may be waiting for it */
    } else if (trouble) {
        bool queued = shape_set_status(d, id, "queued", NULL, NULL);
        store_trouble(d, "storing the eigen-system of", id, queued ? NULL : SQL_REQUEUE_SHAPE, why);
        return false;
    }
    return true;
}

/* ---- jobs ---- */

#define MAX_RUNNING 64
static struct {
    pthread_mutex_t mu;
    struct {
        char id[40];
        atomic_bool cancel;
        bool used;
    } slot[MAX_RUNNING];
} g_run = {.mu = PTHREAD_MUTEX_INITIALIZER};

void
work_cancel_job(const char *id)
{
    pthread_mutex_lock(&g_run.mu);
    for (int i = 0; i < MAX_RUNNING; i++) {
        if (g_run.slot[i].used && strcmp(g_run.slot[i].id, id) == 0) {
            atomic_store(&g_run.slot[i].cancel, true);
        }
    }
    pthread_mutex_unlock(&g_run.mu);
}

static int
slot_take(const char *id)
{
    pthread_mutex_lock(&g_run.mu);
    int s = -1;
    for (int i = 0; i < MAX_RUNNING && s < 0; i++) {
        if (!g_run.slot[i].used) {
            g_run.slot[i].used = true;
            snprintf(g_run.slot[i].id, sizeof g_run.slot[i].id, "%s", id);
            atomic_store(&g_run.slot[i].cancel, false);
            s = i;
        }
    }
    pthread_mutex_unlock(&g_run.mu);
    return s;
}

static void
slot_drop(int s)
{
    pthread_mutex_lock(&g_run.mu);
    g_run.slot[s].used = false;
    pthread_mutex_unlock(&g_run.mu);
}

static int
job_progress(void *user, double fraction)
{
    (void)fraction;
    atomic_bool *cancel = user;
    return (atomic_load(cancel) || pool_stopping()) ? 1 : 0;
}

/* The job's progress row: pairs done in this run, and the pairs computed
 * (not from the cache) since the last call with their seconds, added to
 * its totals and folded into its recent rate *rate (the estimate's).
 * done never goes down: a resumed run walks the pairs from the start again,
 * taking the earlier runs' from the distance cache, so until it passes
 * them its own count is below the pairs already known.
 * False once the row is no longer 'running' (canceled or deleted). */
static bool
job_counts(db *d, const char *id, size_t done, size_t *computed, double *compute_s, double *rate)
{
    sqlite3_stmt *u = db_stmt(d, "UPDATE jobs SET done = max(done, ?2), computed = computed + ?3, "
                                 "compute_s = compute_s + ?4, rate_s = ?5 WHERE id = ?1 AND status = 'running'");
    if (!u) {
        return true;
    }
    *rate = job_rate_update(*rate, *computed, *compute_s);
    sqlite3_bind_text(u, 1, id, -1, SQLITE_STATIC);
    sqlite3_bind_int64(u, 2, (sqlite3_int64)done);
    sqlite3_bind_int64(u, 3, (sqlite3_int64)*computed);
    sqlite3_bind_double(u, 4, *compute_s);
    if (*rate >= 0) {
        sqlite3_bind_double(u, 5, *rate);
    } else {
        sqlite3_bind_null(u, 5);
    }
    sqlite3_step(u);
    bool running = sqlite3_changes(db_sqlite(d)) > 0;
    sqlite3_reset(u);
    *computed = 0;
    *compute_s = 0;
    return running;
}

static void
job_finish(db *d, const char *id, const char *status, const char *code, const char *msg,
           const char *result, double run_s, double not_before)
{
    sqlite3_stmt *st =
        db_stmt(d, "UPDATE jobs SET status = ?2, error_code = ?3, error_message = ?4, result = ?5, "
                   "elapsed_s = elapsed_s + ?6, finished = ?7, not_before = ?8, started = "
                   "CASE WHEN ?2 = 'queued' THEN NULL ELSE started END "
                   "WHERE id = ?1 AND status = 'running'");
    if (!st) {
        return;
    }
    sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 2, status, -1, SQLITE_STATIC);
    if (code) {
        sqlite3_bind_text(st, 3, code, -1, SQLITE_STATIC);
        sqlite3_bind_text(st, 4, msg, -1, SQLITE_STATIC);
    }
    if (result) {
        sqlite3_bind_text(st, 5, result, -1, SQLITE_STATIC);
    }
    sqlite3_bind_double(st, 6, run_s);
    if (strcmp(status, "queued") != 0) {
        sqlite3_bind_double(st, 7, wall_s());
    }
    sqlite3_bind_double(st, 8, not_before);
    if (sqlite3_step(st) != SQLITE_DONE) {
        /* else it would stay 'running' until the next start */
        store_trouble(d, "recording the status of job", id, SQL_REQUEUE_JOB, NULL);
    }
    sqlite3_reset(st);
}

/* One matrix job's pairs, on job_threads threads (the worker that runs
 * it included): each thread takes the next pair (i < j, row by row) and
 * computes it on one thread of its own (distance_threads), through its own
 * database connection, so the pairs of one job run side by side with no
 * synchronisation inside a search. The first error or stop ends the
 * handing out; the worker's thread also writes the progress row. Values
 * do not depend on the thread count (each pair is computed as alone). */
typedef struct jobrun {
    const char *id;
    json_t *ids;
    size_t m;
    dist_req q;
    int slot, nthreads;
    double *D;
    pthread_mutex_t mu;  /* guards everything below */
    size_t next_i, next_j;
    size_t done, computed; /* computed: since the last progress row */
    double compute_s;      /* their seconds, shared out over the threads */
    double rate;           /* job_counts' */
    const char *fail_code;
    char fail_msg[800];
    bool requeue, stop;
} jobrun;

static bool
job_take(jobrun *r, size_t *i, size_t *j)
{
    if (r->fail_code || r->requeue || r->stop || r->next_i + 1 >= r->m) {
        return false;
    }
    if (atomic_load(&g_run.slot[r->slot].cancel) || pool_stopping()) {
        r->stop = true;
        return false;
    }
    *i = r->next_i;
    *j = r->next_j;
    if (++r->next_j >= r->m) {
        r->next_i++;
        r->next_j = r->next_i + 1;
    }
    return true;
}

/* True when one of the job's shapes was deleted (msg says which); *rc
 * SQLITE_DONE when every lookup ran, else the error. */
static bool
job_shapes_gone(db *d, json_t *ids, char *msg, size_t len, int *rc)
{
    sqlite3_stmt *st = db_stmt(d, "SELECT 1 FROM shapes WHERE id = ?");
    *rc = st ? SQLITE_DONE : SQLITE_ERROR;
    for (size_t i = 0; st && i < json_array_size(ids); i++) {
        const char *sid = json_string_value(json_array_get(ids, i));
        sqlite3_bind_text(st, 1, sid, -1, SQLITE_STATIC);
        int src = sqlite3_step(st);
        sqlite3_reset(st);
        if (src == SQLITE_DONE) {
            snprintf(msg, len, "shape %.64s (shapes[%zu]) was deleted while the job ran", sid, i);
            return true;
        }
        if (src != SQLITE_ROW) {
            *rc = src;
            return false;
        }
    }
    return false;
}

static void
job_pairs(jobrun *r, db *d, bool progress)
{
    double last_update = 0;
    held_index row = {0}; /* the row's shape: its hierarchy once per row, not per pair */
    pthread_mutex_lock(&r->mu);
    size_t i, j;
    while (d && r->D && job_take(r, &i, &j)) {
        pthread_mutex_unlock(&r->mu);
        dist_req q = r->q;
        q.a = json_string_value(json_array_get(r->ids, i));
        q.b = json_string_value(json_array_get(r->ids, j));
        dist_out o;
        apierr e;
        double tp = now_s();
        int rc = compute_distance_held(d, &q, &row, job_progress, &g_run.slot[r->slot].cancel, &o, &e);
        double t = now_s();
        pthread_mutex_lock(&r->mu);
        if (rc != 0) {
            if (e.status == 409 && strcmp(e.code, "shape_not_ready") == 0) {
                r->requeue = true;
            } else if (e.status == 504 || strcmp(e.code, "shutting_down") == 0) {
                r->stop = true; /* canceled (the job, or the server's stop): not a failure */
            } else if (!r->fail_code) {
                r->fail_code = e.code;
                snprintf(r->fail_msg, sizeof r->fail_msg, "pair (%zu, %zu): %.700s", i, j,
                         e.message);
            }
            break;
        }
        r->D[i * r->m + j] = r->D[j * r->m + i] = o.res.distance;
        r->done++;
        if (!o.cached) {
            r->computed++;
            r->compute_s += (t - tp) / r->nthreads; /* the rate is of the job, not of a thread */
        }
        if (progress && t - last_update > 0.25) {
            last_update = t;
            if (!job_counts(d, r->id, r->done, &r->computed, &r->compute_s, &r->rate)) {
                r->stop = true; /* canceled or deleted */
            }
        }
    }
    pthread_mutex_unlock(&r->mu);
    held_index_release(&row);
}

static void *
job_thread(void *arg)
{
    job_pairs(arg, db_thread(), false);
    return NULL;
}

static bool
run_one_job(db *d)
{
    double now = wall_s();
    sqlite3_stmt *st = db_stmt(d, "UPDATE jobs SET status = 'running', started = ?1 WHERE id = "
                                  "(SELECT id FROM jobs WHERE status = 'queued' AND not_before <= ?1 "
                                  "ORDER BY created LIMIT 1) RETURNING id, params, rate_s");
    if (!st) {
        return false;
    }
    sqlite3_bind_double(st, 1, now);
    int rc = sqlite3_step(st);
    if (rc != SQLITE_ROW) {
        if (rc != SQLITE_DONE) {
            store_trouble(d, "claiming a job", NULL, NULL, NULL);
        }
        sqlite3_reset(st);
        return false;
    }
    char id[40];
    snprintf(id, sizeof id, "%s", (const char *)sqlite3_column_text(st, 0));
    json_error_t je;
    json_t *params = json_loads((const char *)sqlite3_column_text(st, 1), 0, &je);
    double rate = sqlite3_column_type(st, 2) == SQLITE_NULL ? -1.0 : sqlite3_column_double(st, 2);
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
    }
    sqlite3_reset(st);
    if (rc != SQLITE_DONE) { /* the claim's commit failed: not claimed */
        store_trouble(d, "claiming a job", NULL, NULL, NULL);
        json_decref(params);
        return false;
    }
    double t0 = now_s();
    json_t *ids = json_object_get(params, "shapes");
    dist_req q = {0};
    q.n = (int)json_integer_value(json_object_get(params, "n"));
    q.n0 = (int)json_integer_value(json_object_get(params, "n0"));
    const char *mname = json_string_value(json_object_get(params, "method"));
    size_t m = json_array_size(ids);
    if (!params || !json_is_array(ids) || m < 2 || !mname || method_parse(mname, &q.method) != 0) {
        job_finish(d, id, "failed", "internal_error", "the stored job parameters are unreadable",
                   NULL, 0, 0);
        json_decref(params);
        return true;
    }
    int slot = slot_take(id);
    if (slot < 0) {
        job_finish(d, id, "queued", NULL, NULL, NULL, 0, wall_s() + 1);
        json_decref(params);
        return false;
    }
    log_msg(LOG_INFO, "job %s: started (%zu shapes)", id, m);
    jobrun r = {.id = id, .ids = ids, .m = m, .q = q, .slot = slot, .next_j = 1, .rate = rate};
    r.D = calloc(m * m, sizeof *r.D);
    pthread_mutex_init(&r.mu, NULL);
    int t = g_cfg.job_threads;
    if (t <= 0) {
        long ncpu = sysconf(_SC_NPROCESSORS_ONLN);
        t = ncpu > 0 ? (int)ncpu : 1;
    }
    size_t pairs = m * (m - 1) / 2;
    if ((size_t)t > pairs) {
        t = (int)pairs;
    }
    pthread_t th[255];
    int nth = 0;
    pthread_mutex_lock(&r.mu); /* the helpers wait for the count of threads started */
    for (; r.D && nth < t - 1 && nth < 255; nth++) {
        if (pthread_create(&th[nth], NULL, job_thread, &r) != 0) {
            break;
        }
    }
    r.nthreads = nth + 1;
    pthread_mutex_unlock(&r.mu);
    job_pairs(&r, d, true);
    for (int i = 0; i < nth; i++) {
        pthread_join(th[i], NULL);
    }
    pthread_mutex_destroy(&r.mu);
    double *D = r.D;
    size_t done = r.done, computed = r.computed;
    double compute_s = r.compute_s;
    const char *fail_code = r.fail_code;
    const char *fail_msg = r.fail_msg;
    bool requeue = r.requeue, stop = r.stop;
    rate = r.rate;
    char fail_buf[200];
    int gone_rc = SQLITE_DONE;
    double run_s = now_s() - t0;
    if (D && (computed > 0 || fail_code || requeue || stop)) {
        job_counts(d, id, done, &computed, &compute_s, &rate);
    }
    if (!D) {
        job_finish(d, id, "queued", NULL, NULL, NULL, run_s, wall_s() + 5);
    } else if (fail_code) {
        job_finish(d, id, "failed", fail_code, fail_msg, NULL, run_s, 0);
        log_msg(LOG_WARN, "job %s failed: %s", id, fail_msg);
    } else if (requeue) {
        job_finish(d, id, "queued", NULL, NULL, NULL, run_s, wall_s() + 2);
    } else if (stop) {
        /* canceled (the row already says so) or the server is stopping:
         * back to queued, so it resumes at the next start */
        job_finish(d, id, "queued", NULL, NULL, NULL, run_s, 0);
    } else if (job_shapes_gone(d, ids, fail_buf, sizeof fail_buf, &gone_rc) || gone_rc != SQLITE_DONE) {
        if (gone_rc != SQLITE_DONE) { /* could not check: try again later */
            log_msg(LOG_ERROR, "job %s: cannot check that its shapes still exist: %s; it goes back to "
                               "the queue (its pairs are cached)", id, db_errmsg(d));
            job_finish(d, id, "queued", NULL, NULL, NULL, run_s, wall_s() + 5);
        } else {
            /* the row's shape is held for the whole row, and pairs done
             * before the delete have their values: the job would end done
             * with a deleted shape's row */
            job_finish(d, id, "failed", "not_found", fail_buf, NULL, run_s, 0);
            log_msg(LOG_WARN, "job %s failed: %s", id, fail_buf);
        }
    } else {
        json_t *mat = json_array();
        for (size_t i = 0; i < m; i++) {
            json_array_append_new(mat, codec_doubles(D + i * m, m));
        }
        json_t *res = json_pack("{s:O,s:o}", "ids", ids, "matrix", mat);
        char *text = res ? codec_dump(res, NULL) : NULL;
        json_decref(res);
        job_counts(d, id, done, &computed, &compute_s, &rate);
        if (text) {
            job_finish(d, id, "done", NULL, NULL, text, run_s, 0);
            log_msg(LOG_INFO, "job %s: done, %zu pairs in %.3f s", id, done, run_s);
        } else {
            job_finish(d, id, "failed", "out_of_memory", "out of memory encoding the result", NULL,
                       run_s, 0);
        }
        free(text);
    }
    free(D);
    slot_drop(slot);
    json_decref(params);
    return true;
}

bool
work_background(void)
{
    db *d = db_thread();
    if (!d || pool_stopping() || !store_ok(d)) {
        return false;
    }
    if (run_one_eigen(d)) {
        return true;
    }
    if (run_one_job(d)) {
        return true;
    }
    return folds_backfill_one(d); /* last: it only makes queries faster */
}

void
work_recover(db *d)
{
    db_exec(d, "UPDATE shapes SET status = 'queued' WHERE status = 'computing'");
    db_exec(d, "UPDATE jobs SET status = 'queued', started = NULL WHERE status = 'running'");
}

int
work_shape_counts(db *d, long counts[4])
{
    static const char *const names[] = {"queued", "computing", "ready", "failed"};
    for (int i = 0; i < 4; i++) {
        counts[i] = 0;
    }
    sqlite3_stmt *st = db_stmt(d, "SELECT status, count(*) FROM shapes GROUP BY status");
    if (!st) {
        return -1;
    }
    int rc;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
        const char *s = (const char *)sqlite3_column_text(st, 0);
        for (int i = 0; i < 4; i++) {
            if (s && strcmp(s, names[i]) == 0) {
                counts[i] = sqlite3_column_int64(st, 1);
            }
        }
    }
    sqlite3_reset(st);
    return rc == SQLITE_DONE ? 0 : -1;
}
