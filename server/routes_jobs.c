/* server/routes_jobs.c: POST /v1/jobs, GET and DELETE /v1/jobs/{id}.
 *
 * A matrix job computes d_n for every pair of its shapes (m(m-1)/2 pairs,
 * each through the distance cache) in the background (work.c) and, when
 * done, returns the ids and the symmetric m x m matrix (zero diagonal).
 * Jobs are rows of the jobs table: they survive a restart and resume.
 */
#include <stdlib.h>
#include <string.h>

#include <openssl/rand.h>

#include "specl2d.h"

static const char *const SQL_JOB =
    "SELECT id, type, params, status, done, total, elapsed_s, started, error_code, "
    "error_message, result, created, finished, computed, compute_s, rate_s FROM jobs WHERE id = ?";

/* the same columns without the result (a summary), newest first */
static const char *const SQL_JOB_LIST =
    "SELECT id, type, params, status, done, total, elapsed_s, started, error_code, "
    "error_message, NULL, created, finished, computed, compute_s, rate_s, rowid FROM jobs "
    "WHERE (?1 IS NULL OR status = ?1) AND (?2 = 0 OR rowid < ?2) ORDER BY rowid DESC LIMIT ?3";

static bool
valid_job_id(const char *s)
{
    size_t i = 0;
    for (; s[i]; i++) {
        if (!((s[i] >= '0' && s[i] <= '9') || (s[i] >= 'a' && s[i] <= 'f'))) {
            return false;
        }
    }
    return i == 32;
}

static json_t *
job_json(sqlite3_stmt *st)
{
    const char *status = (const char *)sqlite3_column_text(st, 3);
    long done = (long)sqlite3_column_int64(st, 4), total = (long)sqlite3_column_int64(st, 5);
    double elapsed = sqlite3_column_double(st, 6);
    if (strcmp(status, "running") == 0 && sqlite3_column_type(st, 7) != SQLITE_NULL) {
        elapsed += wall_s() - sqlite3_column_double(st, 7);
    }
    long computed = (long)sqlite3_column_int64(st, 13);
    double compute_s = sqlite3_column_double(st, 14);
    /* the rest at the recent rate of the pairs this job computed (pairs
     * taken from the distance cache, a resumed job's first ones, cost
     * nothing and would make the estimate far too small; the whole
     * history would keep an old pace for hours); a row from before the
     * rate was kept: the average over every computed pair */
    bool has_rate = sqlite3_column_type(st, 15) != SQLITE_NULL;
    double rate = has_rate ? sqlite3_column_double(st, 15) : (computed > 0 ? compute_s / (double)computed : 0);
    json_t *remaining = json_null();
    if (strcmp(status, "done") == 0) {
        remaining = json_real(0);
    } else if ((has_rate || computed > 0) && (strcmp(status, "running") == 0 || strcmp(status, "queued") == 0)) {
        remaining = json_real(rate * (double)(total - done));
    }
    json_error_t je;
    json_t *params = json_loads((const char *)sqlite3_column_text(st, 2), 0, &je);
    json_t *j = json_pack("{s:s,s:s,s:s,s:{s:I,s:I,s:I,s:f,s:o},s:o,s:f}", "id",
                          (const char *)sqlite3_column_text(st, 0), "type",
                          (const char *)sqlite3_column_text(st, 1), "status", status, "progress",
                          "done", (json_int_t)done, "total", (json_int_t)total, "computed",
                          (json_int_t)computed, "elapsed_s", elapsed, "remaining_s", remaining, "params",
                          params ? params : json_null(), "created", sqlite3_column_double(st, 11));
    if (!j) {
        return NULL;
    }
    if (sqlite3_column_type(st, 12) != SQLITE_NULL) {
        json_object_set_new(j, "finished", json_real(sqlite3_column_double(st, 12)));
    }
    if (sqlite3_column_type(st, 8) != SQLITE_NULL) {
        json_object_set_new(j, "error",
                            json_pack("{s:s,s:s}", "code", (const char *)sqlite3_column_text(st, 8),
                                      "message", (const char *)sqlite3_column_text(st, 9)));
    }
    if (strcmp(status, "done") == 0 && sqlite3_column_type(st, 10) != SQLITE_NULL) {
        json_t *res = json_loads((const char *)sqlite3_column_text(st, 10), 0, &je);
        if (res) {
            json_object_set(j, "ids", json_object_get(res, "ids"));
            json_object_set(j, "matrix", json_object_get(res, "matrix"));
            json_decref(res);
        }
    }
    return j;
}

static void
reply_job(req *r, db *d, const char *id, int status)
{
    sqlite3_stmt *st = db_stmt(d, SQL_JOB);
    if (!st) {
        http_error(r, 500, "internal_error", "", "internal error reading the database");
        return;
    }
    sqlite3_bind_text(st, 1, id, -1, SQLITE_TRANSIENT);
    if (sqlite3_step(st) != SQLITE_ROW) {
        sqlite3_reset(st);
        http_error(r, 404, "not_found", id, "no job with id %.40s", id);
        return;
    }
    json_t *j = job_json(st);
    sqlite3_reset(st);
    http_reply_json(r, status, j);
}

/* GET /v1/jobs?status=&limit=&cursor=: job summaries (no matrices),
 * newest first */
void
route_jobs_list(req *r)
{
    static const char *const params[] = {"status", "limit", "cursor", NULL};
    if (http_check_query(r, params) != 0) {
        return;
    }
    apierr e;
    long limit, before = 0;
    const char *cursor = http_query(r, "cursor");
    if (codec_param_int("limit", http_query(r, "limit"), 100, 1, 1000, &limit, &e) != 0 ||
        (cursor && codec_param_int("cursor", cursor, 0, 1, 1L << 62, &before, &e) != 0)) {
        http_reply_err(r, &e);
        return;
    }
    const char *status = http_query(r, "status");
    static const char *const statuses[] = {"queued", "running", "done", "failed", "canceled", NULL};
    bool known = !status;
    for (const char *const *k = statuses; status && *k; k++) {
        known = known || strcmp(status, *k) == 0;
    }
    if (!known) {
        http_error(r, 400, "bad_parameter", "status",
                   "status must be queued, running, done, failed or canceled, not '%.32s'", status);
        return;
    }
    db *d = db_thread();
    sqlite3_stmt *st = d ? db_stmt(d, SQL_JOB_LIST) : NULL;
    if (!st) {
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    if (status) {
        sqlite3_bind_text(st, 1, status, -1, SQLITE_TRANSIENT);
    }
    sqlite3_bind_int64(st, 2, before);
    sqlite3_bind_int64(st, 3, limit + 1); /* one more: is there a next page? */
    http_reply_page(r, d, st, limit, 16, job_json, "jobs", "jobs");
}

bool
route_jobs_post_headers(req *r)
{
    static const char *const qp[] = {NULL};
    return http_check_query(r, qp) != 0 || !http_json_body_ok(r);
}

void
route_jobs_post(req *r)
{
    static const char *const fields[] = {"type", "shapes", "label", "n", "n0", "method", NULL};
    size_t len;
    const char *body = http_body(r, &len);
    apierr e;
    json_t *o = codec_parse_object(body, len, fields, &e);
    if (!o) {
        http_reply_err(r, &e);
        return;
    }
    const char *type = NULL, *label = NULL, *mname = NULL;
    long n, n0;
    json_t *shapes = json_object_get(o, "shapes");
    long nmax = g_cfg.max_n < g_cfg.k_max ? g_cfg.max_n : g_cfg.k_max;
    if (codec_str(o, "type", NULL, &type, &e) != 0 || codec_str(o, "label", NULL, &label, &e) != 0 ||
        codec_str(o, "method", "fbs", &mname, &e) != 0 ||
        codec_int(o, "n", 20 < nmax ? 20 : nmax, 1, nmax, &n, &e) != 0) {
        goto bad;
    }
    if (!type || strcmp(type, "matrix") != 0) {
        apierr_set(&e, 400, "bad_parameter", "type", "type must be \"matrix\" (the only job type)");
        goto bad;
    }
    sl2_search method;
    if (method_parse(mname, &method) != 0) {
        apierr_set(&e, 400, "bad_parameter", "method", "method must be \"fbs\" or \"exhaustive\"");
        goto bad;
    }
    json_t *jn0 = json_object_get(o, "n0");
    if (jn0 && json_is_integer(jn0) && json_integer_value(jn0) > n) {
        apierr_set(&e, 400, "bad_parameter", "n0", "n0 = %lld must not exceed n = %ld",
                   (long long)json_integer_value(jn0), n);
        goto bad;
    }
    if (codec_int(o, "n0", n < 4 ? n : 4, 1, n < 16 ? n : 16, &n0, &e) != 0) {
        goto bad;
    }
    if (method == SL2_SEARCH_EXHAUSTIVE) {
        if (n > 16) {
            apierr_set(&e, 400, "bad_parameter", "n", "exhaustive search needs n <= 16 (2^n sign vectors)");
            goto bad;
        }
        n0 = n;
    }
    if ((shapes != NULL) == (label != NULL)) {
        apierr_set(&e, 400, "bad_parameter", shapes ? "label" : "shapes",
                   "give exactly one of \"shapes\" (a list of ids) and \"label\"");
        goto bad;
    }
    db *d = db_thread();
    if (!d) {
        apierr_set(&e, 503, "unavailable", "database", "the database cannot be opened; retry later");
        goto bad;
    }
    json_t *ids = json_array();
    if (shapes) {
        if (!json_is_array(shapes)) {
            json_decref(ids);
            apierr_set(&e, 400, "bad_parameter", "shapes", "shapes must be an array of shape ids");
            goto bad;
        }
        size_t i;
        json_t *v;
        json_array_foreach(shapes, i, v) {
            const char *s = json_string_value(v);
            if (!s || !codec_is_hex_id(s)) {
                json_decref(ids);
                apierr_set(&e, 400, "bad_parameter", "shapes",
                           "shapes[%zu] is not a shape id (64 lowercase hex digits)", i);
                goto bad;
            }
            for (size_t k = 0; k < i; k++) {
                if (strcmp(json_string_value(json_array_get(shapes, k)), s) == 0) {
                    json_decref(ids);
                    apierr_set(&e, 400, "bad_parameter", "shapes",
                               "shapes[%zu] repeats shapes[%zu]; list each shape once", i, k);
                    goto bad;
                }
            }
            json_array_append_new(ids, json_string(s));
        }
    } else {
        sqlite3_stmt *st = db_stmt(d, "SELECT id FROM shapes WHERE label = ? ORDER BY rowid");
        int src = SQLITE_ERROR;
        if (st) {
            sqlite3_bind_text(st, 1, label, -1, SQLITE_TRANSIENT);
            while ((src = sqlite3_step(st)) == SQLITE_ROW &&
                   json_array_size(ids) <= (size_t)g_cfg.max_job_shapes) {
                json_array_append_new(ids, json_string((const char *)sqlite3_column_text(st, 0)));
            }
        }
        /* an error ends the walk as the last row does: a job over part of
         * its label would be answered 202 */
        if (src != SQLITE_DONE && src != SQLITE_ROW) {
            log_msg(LOG_ERROR, "listing the shapes of label %s: %s", label, db_errmsg(d));
            if (st) {
                sqlite3_reset(st);
            }
            json_decref(ids);
            if (!apierr_storage(&e, src, "the label's shapes could not be read")) {
                apierr_set(&e, 500, "internal_error", "", "internal error reading the database");
            }
            goto bad;
        }
        sqlite3_reset(st);
    }
    size_t m = json_array_size(ids);
    if (m > (size_t)g_cfg.max_job_shapes) {
        json_decref(ids);
        apierr_set(&e, 413, "job_too_large", shapes ? "shapes" : "label",
                   "a matrix job takes at most max_job_shapes = %d shapes", g_cfg.max_job_shapes);
        goto bad;
    }
    if (m < 2) {
        json_decref(ids);
        apierr_set(&e, 400, "bad_parameter", shapes ? "shapes" : "label",
                   "a matrix needs at least 2 shapes; %s has %zu",
                   shapes ? "the list" : "that label", m);
        goto bad;
    }
    /* every shape must exist (404) and not have failed (409) */
    sqlite3_stmt *st = db_stmt(d, "SELECT status FROM shapes WHERE id = ?");
    for (size_t i = 0; st && i < m; i++) {
        const char *sid = json_string_value(json_array_get(ids, i));
        sqlite3_bind_text(st, 1, sid, -1, SQLITE_TRANSIENT);
        int rc = sqlite3_step(st);
        bool failed = rc == SQLITE_ROW && strcmp((const char *)sqlite3_column_text(st, 0), "failed") == 0;
        sqlite3_reset(st);
        if (rc != SQLITE_ROW || failed) {
            char where[32];
            snprintf(where, sizeof where, "shapes[%zu]", i);
            if (failed) {
                apierr_set(&e, 409, "shape_failed", where,
                           "shape %.64s has no eigen-system (its computation failed)", sid);
            } else {
                apierr_set(&e, 404, "not_found", where, "no shape with id %.64s", sid);
            }
            json_decref(ids);
            goto bad;
        }
        char where[32];
        snprintf(where, sizeof where, "shapes[%zu]", i);
        /* a database error here is left to the job's run, as before */
        if (shape_check_n(d, sid, where, n, " or leave the shape out", &e) == -1) {
            json_decref(ids);
            goto bad;
        }
    }
    unsigned char rnd[16];
    char id[33];
    if (RAND_bytes(rnd, sizeof rnd) != 1) {
        json_decref(ids);
        apierr_set(&e, 500, "internal_error", "", "internal error: no random bytes");
        goto bad;
    }
    for (int i = 0; i < 16; i++) {
        snprintf(id + 2 * i, 3, "%02x", rnd[i]);
    }
    json_t *params = json_pack("{s:o,s:I,s:I,s:s}", "shapes", ids, "n", (json_int_t)n, "n0",
                               (json_int_t)n0, "method", method_name(method));
    char *ptext = params ? codec_dump(params, NULL) : NULL;
    json_decref(params);
    st = ptext ? db_stmt(d, "INSERT INTO jobs (id, type, params, status, total, created) "
                            "VALUES (?, 'matrix', ?, 'queued', ?, ?)")
               : NULL;
    int rc = SQLITE_ERROR;
    if (st) {
        sqlite3_bind_text(st, 1, id, -1, SQLITE_TRANSIENT);
        sqlite3_bind_text(st, 2, ptext, -1, SQLITE_TRANSIENT);
        sqlite3_bind_int64(st, 3, (sqlite3_int64)(m * (m - 1) / 2));
        sqlite3_bind_double(st, 4, wall_s());
        rc = sqlite3_step(st);
        sqlite3_reset(st);
    }
    free(ptext);
    json_decref(o);
    if (rc != SQLITE_DONE) {
        log_msg(LOG_ERROR, "storing a job: %s", db_errmsg(d));
        work_reply_write_failed(r, rc, "the job was not stored", db_errmsg(d), "internal error storing the job");
        return;
    }
    pool_kick();
    char loc[64];
    snprintf(loc, sizeof loc, "/v1/jobs/%s", id);
    http_add_header(r, "Location", loc);
    reply_job(r, d, id, 202);
    return;
bad:
    json_decref(o);
    http_reply_err(r, &e);
}

void
route_job_get(req *r)
{
    static const char *const qp[] = {NULL};
    const char *id = http_path_arg(r, 0);
    if (http_check_query(r, qp) != 0) {
        return;
    }
    if (!valid_job_id(id)) {
        http_error(r, 404, "not_found", id, "no job with id '%.40s' (ids are 32 hex digits)", id);
        return;
    }
    db *d = db_thread();
    if (!d) {
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    reply_job(r, d, id, 200);
}

void
route_job_delete(req *r)
{
    static const char *const qp[] = {NULL};
    const char *id = http_path_arg(r, 0);
    if (http_check_query(r, qp) != 0) {
        return;
    }
    if (!valid_job_id(id)) {
        http_error(r, 404, "not_found", id, "no job with id '%.40s' (ids are 32 hex digits)", id);
        return;
    }
    db *d = db_thread();
    /* a running job's current run counts into its elapsed time (the
     * worker's own update applies only while the job is running) */
    sqlite3_stmt *st = d ? db_stmt(d, "UPDATE jobs SET status = 'canceled', finished = ?2, "
                                      "elapsed_s = elapsed_s + CASE WHEN status = 'running' AND "
                                      "started IS NOT NULL THEN max(0, ?2 - started) ELSE 0 END "
                                      "WHERE id = ?1 AND status IN ('queued', 'running')")
                         : NULL;
    if (!st) {
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    sqlite3_bind_text(st, 1, id, -1, SQLITE_TRANSIENT);
    sqlite3_bind_double(st, 2, wall_s());
    int rc = sqlite3_step(st);
    int changed = sqlite3_changes(db_sqlite(d));
    sqlite3_reset(st);
    if (rc != SQLITE_DONE) {
        log_msg(LOG_ERROR, "canceling job %s: %s", id, db_errmsg(d));
        work_reply_write_failed(r, rc, "the job was not canceled", db_errmsg(d), "internal error canceling the job");
        return;
    }
    if (changed == 0) {
        st = db_stmt(d, "SELECT status FROM jobs WHERE id = ?");
        sqlite3_bind_text(st, 1, id, -1, SQLITE_TRANSIENT);
        if (sqlite3_step(st) == SQLITE_ROW) {
            char status[16];
            snprintf(status, sizeof status, "%s", (const char *)sqlite3_column_text(st, 0));
            sqlite3_reset(st);
            http_error(r, 409, "job_finished", id, "job %.40s is already %s; nothing to cancel",
                       id, status);
            return;
        }
        sqlite3_reset(st);
        http_error(r, 404, "not_found", id, "no job with id %.40s", id);
        return;
    }
    work_cancel_job(id);
    reply_job(r, d, id, 200);
}
