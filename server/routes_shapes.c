/* server/routes_shapes.c: /v1/shapes -- upload, list, get, delete, eigen,
 * spectrum.
 *
 * Upload (POST /v1/shapes?name=&label=): the body is a mesh file in any
 * format the readers know, sniffed from its content whatever the
 * Content-Type (curl --data-binary sends application/x-www-form-urlencoded;
 * that is fine). The HTTP thread checks the parameters; the mesh is read and
 * validated by a worker of the pool when the body is large (an interactive
 * task with the request's deadline; by the HTTP thread itself when the
 * queue is full) and by the HTTP thread when it is small, so a bad mesh is
 * answered before anything is stored (400/413/422 with the reader's
 * message); a good one is committed (synchronous=FULL) before the 202 goes
 * out, and its eigen-system is computed by the pool in the background. The same surface uploaded
 * again (same canonical mesh, so the same id) answers 200 with the
 * existing record; its name and label are not changed.
 */
#include <stdlib.h>
#include <string.h>

#include "specl2d.h"

static const char *const SQL_SHAPE =
    "SELECT s.id, s.name, s.label, s.format, s.input_vertices, s.vertices, s.faces, s.area, "
    "s.status, s.error_code, s.error_message, s.created, s.updated, e.k, e.count, "
    "e.max_residual, e.solve_s, e.eigenvalues, s.rowid, s.warnings "
    "FROM shapes s LEFT JOIN eigen e ON e.shape_id = s.id WHERE s.id = ?";

static const char *const SQL_LIST =
    "SELECT s.id, s.name, s.label, s.format, s.input_vertices, s.vertices, s.faces, s.area, "
    "s.status, s.error_code, s.error_message, s.created, s.updated, e.k, e.count, "
    "e.max_residual, e.solve_s, NULL, s.rowid, s.warnings "
    "FROM shapes s LEFT JOIN eigen e ON e.shape_id = s.id "
    "WHERE (?1 IS NULL OR s.label = ?1) AND (?2 IS NULL OR s.status = ?2) AND s.rowid > ?3 "
    "ORDER BY s.rowid LIMIT ?4 OFFSET ?5";

static const char *
col_text(sqlite3_stmt *st, int i)
{
    const char *s = (const char *)sqlite3_column_text(st, i);
    return s ? s : "";
}

/* The JSON record of a shape from a SQL_SHAPE/SQL_LIST row. */
static json_t *
shape_json(sqlite3_stmt *st, bool with_eigenvalues)
{
    json_t *j = json_pack("{s:s,s:s,s:s,s:s,s:I,s:I,s:I,s:f,s:s,s:f,s:f}", "id", col_text(st, 0),
                          "name", col_text(st, 1), "label", col_text(st, 2), "format",
                          col_text(st, 3), "input_vertices",
                          (json_int_t)sqlite3_column_int64(st, 4), "vertices",
                          (json_int_t)sqlite3_column_int64(st, 5), "faces",
                          (json_int_t)sqlite3_column_int64(st, 6), "area",
                          sqlite3_column_double(st, 7), "status", col_text(st, 8), "created",
                          sqlite3_column_double(st, 11), "updated", sqlite3_column_double(st, 12));
    if (!j) {
        return NULL;
    }
    /* the reader's warnings when the mesh was accepted (NULL: stored by
     * an older specl2d, not known) */
    if (sqlite3_column_type(st, 19) == SQLITE_TEXT) {
        json_error_t je;
        json_t *w = json_loads(col_text(st, 19), 0, &je);
        if (json_is_array(w)) {
            json_object_set_new(j, "mesh_warnings", w);
        } else {
            json_decref(w);
        }
    }
    if (strcmp(col_text(st, 8), "failed") == 0) {
        json_object_set_new(j, "error", json_pack("{s:s,s:s}", "code", col_text(st, 9),
                                                  "message", col_text(st, 10)));
    }
    /* the list has these too (not the eigenvalues): a client can pick
     * the shapes that hold enough eigenpairs for its n from one page */
    if (sqlite3_column_type(st, 13) != SQLITE_NULL) {
        json_object_set_new(j, "k", json_integer(sqlite3_column_int64(st, 13)));
        json_object_set_new(j, "count", json_integer(sqlite3_column_int64(st, 14)));
        json_object_set_new(j, "max_residual", json_real(sqlite3_column_double(st, 15)));
        json_object_set_new(j, "solve_s", json_real(sqlite3_column_double(st, 16)));
    }
    if (with_eigenvalues && sqlite3_column_type(st, 17) == SQLITE_BLOB) {
        size_t nb = (size_t)sqlite3_column_bytes(st, 17);
        const double *v = sqlite3_column_blob(st, 17);
        /* the blob is not guaranteed aligned: copy */
        size_t n = nb / sizeof(double);
        double *tmp = malloc(nb ? nb : 1);
        if (tmp) {
            memcpy(tmp, v, nb);
            json_object_set_new(j, "eigenvalues", codec_doubles(tmp, n));
            free(tmp);
        }
    }
    return j;
}

/* a list row: the record without the eigenvalues */
static json_t *
shape_row(sqlite3_stmt *st)
{
    return shape_json(st, false);
}

/* name/label: up to 256 bytes of UTF-8 without control characters. */
static bool
valid_text(const char *s)
{
    if (strlen(s) > 256) {
        return false;
    }
    for (const unsigned char *p = (const unsigned char *)s; *p; p++) {
        if (*p < 0x20 || *p == 0x7f) {
            return false;
        }
    }
    json_t *t = json_string(s); /* NULL when not valid UTF-8 */
    json_decref(t);
    return t != NULL;
}

static int reply_shape_warn(req *r, db *d, const char *id, int status, json_t *warnings);

static int
reply_shape(req *r, db *d, const char *id, int status)
{
    return reply_shape_warn(r, d, id, status, NULL);
}

/* The record, with "warnings" (stolen; NULL or empty: none) */
static int
reply_shape_warn(req *r, db *d, const char *id, int status, json_t *warnings)
{
    if (warnings && json_array_size(warnings) == 0) {
        json_decref(warnings);
        warnings = NULL;
    }
    sqlite3_stmt *st = db_stmt(d, SQL_SHAPE);
    if (!st) {
        json_decref(warnings);
        http_error(r, 500, "internal_error", "", "internal error reading the database");
        return -1;
    }
    sqlite3_bind_text(st, 1, id, -1, SQLITE_TRANSIENT);
    int rc = sqlite3_step(st);
    if (rc == SQLITE_DONE) {
        sqlite3_reset(st);
        json_decref(warnings);
        http_error(r, 404, "not_found", id, "no shape with id %.64s", id);
        return -1;
    }
    if (rc != SQLITE_ROW) {
        log_msg(LOG_ERROR, "reading shape %s: %s", id, db_errmsg(d));
        sqlite3_reset(st);
        json_decref(warnings);
        http_error(r, 500, "internal_error", "", "internal error reading the database");
        return -1;
    }
    json_t *j = shape_json(st, true);
    sqlite3_reset(st);
    if (j && warnings) {
        json_object_set_new(j, "warnings", warnings);
    } else {
        json_decref(warnings);
    }
    http_reply_json(r, status, j);
    return 0;
}

static bool
reject_form(req *r)
{
    char ct[128];
    http_content_type(r, ct, sizeof ct);
    if (strncmp(ct, "multipart/", 10) == 0) {
        http_error(r, 415, "unsupported_media_type", "Content-Type",
                   "%s bodies are not read; send the mesh file itself as the body "
                   "(curl --data-binary @FILE), not a form (curl -F)",
                   ct);
        return true;
    }
    return false;
}

static void shapes_post_work(req *r, bool canceled);

/* Bodies from this size on, and gzip bodies, are read by a worker (about
 * 40k vertices of ASCII OFF; parsing and validating them takes tens of
 * milliseconds). */
#define UPLOAD_DEFER_BYTES ((size_t)2 << 20)

bool
route_shapes_post_headers(req *r)
{
    static const char *const params[] = {"name", "label", "largest_component", "drop_degenerate", NULL};
    return http_check_query(r, params) != 0 || reject_form(r);
}

void
route_shapes_post(req *r)
{
    bool lc, dd;
    apierr le;
    if (codec_param_bool("largest_component", http_query(r, "largest_component"), false, &lc, &le) != 0 ||
        codec_param_bool("drop_degenerate", http_query(r, "drop_degenerate"), false, &dd, &le) != 0) {
        http_reply_err(r, &le);
        return;
    }
    const char *name = http_query(r, "name");
    const char *label = http_query(r, "label");
    name = name ? name : "";
    label = label ? label : "";
    if (!valid_text(name) || !valid_text(label)) {
        http_error(r, 400, "bad_parameter", valid_text(name) ? "label" : "name",
                   "name and label must be UTF-8 text of at most 256 bytes without control characters");
        return;
    }
    size_t len;
    const unsigned char *body = (const unsigned char *)http_body(r, &len);
    if (len == 0) {
        http_error(r, 400, "empty_body", "body",
                   "the body is empty; send a mesh file (curl --data-binary @mesh.off)");
        return;
    }
    /* a gzip body's size says little of the mesh's (a 23 KB body can hold
     * 2M faces): it is read by a worker whatever its size */
    bool gz = len >= 2 && body[0] == 0x1f && body[1] == 0x8b;
    /* Reading and validating a large mesh (up to max_vertices) is real
     * work: it goes to the pool. A small one takes milliseconds and is read
     * here, so uploads do not queue behind long searches; so is a large one
     * when the queue is full (an upload is never answered 503 for that). */
    if (len < UPLOAD_DEFER_BYTES && !gz) {
        shapes_post_work(r, false);
    } else if (http_try_defer(r, shapes_post_work) != 0) {
        if (gz) {
            /* its size says nothing of the work: not read on this thread */
            http_error(r, 503, "overloaded", "",
                       "the work queue is full; a gzip upload is read by a worker: retry shortly");
            return;
        }
        shapes_post_work(r, false);
    }
}

/* The reader's warnings of m (at most 20), as stored with the shape and
 * answered to its upload */
static json_t *
mesh_warnings_json(const sl2_mesh *m)
{
    json_t *a = json_array();
    for (size_t i = 0; a && i < sl2_mesh_warning_count(m) && i < 20; i++) {
        json_t *w = json_string(sl2_mesh_warning(m, i));
        json_array_append_new(a, w ? w : json_string("(warning text is not UTF-8)"));
    }
    return a;
}

static void
shapes_post_work(req *r, bool canceled)
{
    (void)canceled;
    const char *name = http_query(r, "name");
    const char *label = http_query(r, "label");
    name = name ? name : "";
    label = label ? label : "";
    size_t len;
    const char *body = http_body(r, &len);
    sl2_mesh_opts mo;
    pipeline_mesh_opts(&mo);
    apierr le; /* checked by route_shapes_post */
    codec_param_bool("largest_component", http_query(r, "largest_component"), false, &mo.largest_component, &le);
    codec_param_bool("drop_degenerate", http_query(r, "drop_degenerate"), false, &mo.drop_degenerate, &le);
    sl2_mesh *m = NULL;
    sl2_error err;
    sl2_error_clear(&err);
    if (sl2_mesh_read_buffer(body, len, "body", &mo, &m, &err) != SL2_OK) {
        pipeline_mesh_advice(&err);
        apierr e;
        apierr_from_sl2(&e, &err);
        http_reply_err(r, &e);
        return;
    }
    if (sl2_mesh_vertex_count(m) < 4) {
        http_error(r, 422, "mesh_invalid", "",
                   "the mesh has %zu vertices; a spectrum needs at least 4",
                   sl2_mesh_vertex_count(m));
        sl2_mesh_destroy(m);
        return;
    }
    char id[65];
    pipeline_mesh_id(m, id);
    void *blob = NULL;
    size_t blob_size = 0;
    if (pipeline_mesh_pack(m, &blob, &blob_size) != 0) {
        sl2_mesh_destroy(m);
        http_error(r, 503, "out_of_memory", "", "out of memory storing the mesh; retry later");
        return;
    }
    db *d = db_thread();
    if (!d) {
        free(blob);
        sl2_mesh_destroy(m);
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    /* Already stored? Answer with the existing record, saying where this
     * upload differs from it (the record keeps its first upload's vertex
     * numbering, name and label). */
    sqlite3_stmt *st = db_stmt(d, "SELECT mesh, name, label, input_vertices FROM shapes WHERE id = ?");
    bool exists = false;
    json_t *dup_warn = NULL;
    if (st) {
        sqlite3_bind_text(st, 1, id, -1, SQLITE_TRANSIENT);
        exists = sqlite3_step(st) == SQLITE_ROW;
        if (exists) {
            /* this file's own warnings first (what the reader dropped or
             * tolerated in it), then how it differs from the record */
            dup_warn = mesh_warnings_json(m);
            const void *old = sqlite3_column_blob(st, 0);
            size_t old_size = (size_t)sqlite3_column_bytes(st, 0);
            const char *oname = (const char *)sqlite3_column_text(st, 1);
            const char *olabel = (const char *)sqlite3_column_text(st, 2);
            long long onv = (long long)sqlite3_column_int64(st, 3);
            char w[600];
            if (old_size != blob_size || (blob_size > 0 && memcmp(old, blob, blob_size) != 0)) {
                snprintf(w, sizeof w,
                         "this surface is already stored, from an upload with %lld input vertices "
                         "(this file has %zu) or in another vertex order; per-vertex inputs and "
                         "outputs (maps, labels, exports) follow that upload's numbering, not this file's",
                         onv, sl2_mesh_input_vertex_count(m));
                json_array_append_new(dup_warn, json_string(w));
            }
            if (oname && name[0] && strcmp(oname, name) != 0) {
                snprintf(w, sizeof w, "kept the stored name \"%.256s\"%s, not \"%.256s\" (PATCH /v1/shapes/%s changes it)",
                         oname, oname[0] ? "" : " (none)", name, id);
                json_array_append_new(dup_warn, json_string(w));
            }
            if (olabel && label[0] && strcmp(olabel, label) != 0) {
                snprintf(w, sizeof w, "kept the stored label \"%.256s\"%s, not \"%.256s\" (PATCH /v1/shapes/%s changes it)",
                         olabel, olabel[0] ? "" : " (none)", label, id);
                json_array_append_new(dup_warn, json_string(w));
            }
        }
        sqlite3_reset(st);
    }
    int rc = SQLITE_DONE;
    bool inserted = false;
    json_t *warnings = mesh_warnings_json(m);
    char *wtext = json_dumps(warnings, JSON_COMPACT);
    if (!exists) {
        /* max_queued_shapes is checked in the INSERT itself: a count
         * taken by a statement of its own let concurrent uploads all pass
         * it (a review saw 6 queued with the limit at 3). A SELECT needs
         * a WHERE before ON CONFLICT; this one is the limit. */
        st = db_stmt(d,
                     "INSERT INTO shapes (id, name, label, format, input_vertices, vertices, "
                     "faces, area, mesh, status, created, updated, warnings) "
                     "SELECT ?, ?, ?, ?, ?, ?, ?, ?, ?, 'queued', ?, ?, ? "
                     "WHERE (SELECT count(*) FROM shapes WHERE status IN ('queued', 'computing')) < ?13 "
                     "ON CONFLICT (id) DO NOTHING");
        if (!st) {
            rc = SQLITE_ERROR;
        } else {
            double now = wall_s();
            sqlite3_bind_text(st, 1, id, -1, SQLITE_TRANSIENT);
            sqlite3_bind_text(st, 2, name, -1, SQLITE_TRANSIENT);
            sqlite3_bind_text(st, 3, label, -1, SQLITE_TRANSIENT);
            sqlite3_bind_text(st, 4, sl2_mesh_format(m), -1, SQLITE_TRANSIENT);
            sqlite3_bind_int64(st, 5, (sqlite3_int64)sl2_mesh_input_vertex_count(m));
            sqlite3_bind_int64(st, 6, (sqlite3_int64)sl2_mesh_vertex_count(m));
            sqlite3_bind_int64(st, 7, (sqlite3_int64)sl2_mesh_face_count(m));
            sqlite3_bind_double(st, 8, sl2_mesh_area(m));
            sqlite3_bind_blob64(st, 9, blob, blob_size, SQLITE_STATIC);
            sqlite3_bind_double(st, 10, now);
            sqlite3_bind_double(st, 11, now);
            if (wtext) {
                sqlite3_bind_text(st, 12, wtext, -1, SQLITE_TRANSIENT);
            }
            sqlite3_bind_int64(st, 13, (sqlite3_int64)g_cfg.max_queued_shapes);
            rc = sqlite3_step(st); /* autocommit: durable (synchronous=FULL) when it returns */
            inserted = rc == SQLITE_DONE && sqlite3_changes(db_sqlite(d)) == 1;
            sqlite3_reset(st);
        }
    }
    free(blob);
    free(wtext);
    sl2_mesh_destroy(m);
    if (rc != SQLITE_DONE) {
        json_decref(warnings);
        json_decref(dup_warn);
        log_msg(LOG_ERROR, "storing shape %s: %s", id, db_errmsg(d));
        if ((rc & 0xff) != SQLITE_CONSTRAINT) {
            char w[96];
            snprintf(w, sizeof w, "storing the upload %s", id);
            work_store_failed(w, db_errmsg(d));
        }
        /* storage trouble is the server's state, not a bug: 503, saying which */
        apierr e;
        if (apierr_storage(&e, rc, "the shape was not stored")) {
            http_reply_err(r, &e);
        } else {
            http_error(r, 500, "internal_error", "", "internal error storing the shape");
        }
        return;
    }
    if (inserted) {
        pool_kick();
        json_t *j = json_pack("{s:s,s:s,s:s,s:s,s:o}", "id", id, "status", "queued", "name", name,
                              "label", label, "warnings", warnings);
        char loc[96];
        snprintf(loc, sizeof loc, "/v1/shapes/%s", id);
        http_add_header(r, "Location", loc);
        json_decref(dup_warn);
        http_reply_json(r, 202, j);
        return;
    }
    json_decref(warnings);
    bool there = exists;
    if (!there) {
        /* inserted meanwhile by a concurrent upload of the same mesh? */
        st = db_stmt(d, "SELECT 1 FROM shapes WHERE id = ?");
        if (st) {
            sqlite3_bind_text(st, 1, id, -1, SQLITE_TRANSIENT);
            there = sqlite3_step(st) == SQLITE_ROW;
            sqlite3_reset(st);
        }
    }
    if (!there) {
        /* not inserted and not there: the queue was full */
        json_decref(dup_warn);
        long queued = -1;
        st = db_stmt(d, "SELECT count(*) FROM shapes WHERE status IN ('queued', 'computing')");
        if (st && sqlite3_step(st) == SQLITE_ROW) {
            queued = (long)sqlite3_column_int64(st, 0);
        }
        if (st) {
            sqlite3_reset(st);
        }
        apierr e;
        apierr_set(&e, 503, "overloaded", "",
                   "%ld shapes are waiting for their eigen-system (max_queued_shapes = %ld); "
                   "retry later",
                   queued, (long)g_cfg.max_queued_shapes);
        http_reply_err(r, &e);
        return;
    }
    reply_shape_warn(r, d, id, 200, dup_warn);
}

void
route_shapes_list(req *r)
{
    static const char *const params[] = {"label", "status", "limit", "offset", "cursor", NULL};
    if (http_check_query(r, params) != 0) {
        return;
    }
    apierr e;
    long limit, offset;
    if (codec_param_int("limit", http_query(r, "limit"), 100, 1, 1000, &limit, &e) != 0 ||
        codec_param_int("offset", http_query(r, "offset"), 0, 0, 1L << 40, &offset, &e) != 0) {
        http_reply_err(r, &e);
        return;
    }
    const char *label = http_query(r, "label");
    const char *status = http_query(r, "status");
    if (status && strcmp(status, "queued") != 0 && strcmp(status, "computing") != 0 &&
        strcmp(status, "ready") != 0 && strcmp(status, "failed") != 0) {
        http_error(r, 400, "bad_parameter", "status",
                   "status must be queued, computing, ready or failed, not '%.32s'", status);
        return;
    }
    long after = 0;
    const char *cursor = http_query(r, "cursor");
    if (cursor && codec_param_int("cursor", cursor, 0, 0, 1L << 62, &after, &e) != 0) {
        http_reply_err(r, &e);
        return;
    }
    db *d = db_thread();
    sqlite3_stmt *st = d ? db_stmt(d, SQL_LIST) : NULL;
    if (!st) {
        http_error(r, 503, "unavailable", "database", "the database is not answering; retry later");
        return;
    }
    if (label) {
        sqlite3_bind_text(st, 1, label, -1, SQLITE_TRANSIENT);
    }
    if (status) {
        sqlite3_bind_text(st, 2, status, -1, SQLITE_TRANSIENT);
    }
    sqlite3_bind_int64(st, 3, after);
    sqlite3_bind_int64(st, 4, limit + 1); /* one more: is there a next page? */
    sqlite3_bind_int64(st, 5, offset);
    http_reply_page(r, d, st, limit, 18, shape_row, "shapes", "shapes");
}

static bool
check_id(req *r, const char *id)
{
    if (!codec_is_hex_id(id)) {
        http_error(r, 404, "not_found", id,
                   "no shape with id '%.80s' (ids are 64 lowercase hex digits)", id);
        return false;
    }
    return true;
}

void
route_shape_get(req *r)
{
    static const char *const params[] = {NULL};
    const char *id = http_path_arg(r, 0);
    if (http_check_query(r, params) != 0 || !check_id(r, id)) {
        return;
    }
    db *d = db_thread();
    if (!d) {
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    reply_shape(r, d, id, 200);
}

/* PATCH /v1/shapes/{id} {"name", "label"}: rename or relabel a shape
 * (the mesh and everything computed from it stay). */
bool
route_shape_patch_headers(req *r)
{
    static const char *const params[] = {NULL};
    return http_check_query(r, params) != 0 || !check_id(r, http_path_arg(r, 0)) || !http_json_body_ok(r);
}

void
route_shape_patch(req *r)
{
    static const char *const fields[] = {"name", "label", NULL};
    const char *id = http_path_arg(r, 0);
    size_t len;
    const char *body = http_body(r, &len);
    apierr e;
    json_t *o = codec_parse_object(body, len, fields, &e);
    const char *name = NULL, *label = NULL;
    if (!o || codec_str(o, "name", NULL, &name, &e) != 0 || codec_str(o, "label", NULL, &label, &e) != 0) {
        json_decref(o);
        http_reply_err(r, &e);
        return;
    }
    if (!name && !label) {
        json_decref(o);
        http_error(r, 400, "missing_field", "body", "give \"name\", \"label\" or both");
        return;
    }
    if ((name && !valid_text(name)) || (label && !valid_text(label))) {
        http_error(r, 400, "bad_parameter", name && !valid_text(name) ? "name" : "label",
                   "name and label must be UTF-8 text of at most 256 bytes without control characters");
        json_decref(o);
        return;
    }
    db *d = db_thread();
    sqlite3_stmt *st = d ? db_stmt(d, "UPDATE shapes SET name = coalesce(?2, name), label = coalesce(?3, label), "
                                      "updated = ?4 WHERE id = ?1")
                         : NULL;
    if (!st) {
        json_decref(o);
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    sqlite3_bind_text(st, 1, id, -1, SQLITE_TRANSIENT);
    if (name) {
        sqlite3_bind_text(st, 2, name, -1, SQLITE_TRANSIENT);
    }
    if (label) {
        sqlite3_bind_text(st, 3, label, -1, SQLITE_TRANSIENT);
    }
    sqlite3_bind_double(st, 4, wall_s());
    int rc = sqlite3_step(st);
    int changed = sqlite3_changes(db_sqlite(d));
    sqlite3_reset(st);
    json_decref(o);
    if (rc != SQLITE_DONE) {
        log_msg(LOG_ERROR, "updating shape %s: %s", id, db_errmsg(d));
        work_reply_write_failed(r, rc, "the shape was not updated", db_errmsg(d), "internal error updating the shape");
        return;
    }
    if (changed == 0) {
        http_error(r, 404, "not_found", id, "no shape with id %.64s", id);
        return;
    }
    reply_shape(r, d, id, 200);
}

void
route_shape_delete(req *r)
{
    static const char *const params[] = {NULL};
    const char *id = http_path_arg(r, 0);
    if (http_check_query(r, params) != 0 || !check_id(r, id)) {
        return;
    }
    db *d = db_thread();
    sqlite3_stmt *st = d ? db_stmt(d, "DELETE FROM shapes WHERE id = ?") : NULL;
    if (!st) {
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    sqlite3_bind_text(st, 1, id, -1, SQLITE_TRANSIENT);
    int rc = sqlite3_step(st);
    int changed = sqlite3_changes(db_sqlite(d));
    sqlite3_reset(st);
    if (rc != SQLITE_DONE) {
        log_msg(LOG_ERROR, "deleting shape %s: %s", id, db_errmsg(d));
        work_reply_write_failed(r, rc, "the shape was not deleted", db_errmsg(d), "internal error deleting the shape");
        return;
    }
    if (changed == 0) {
        http_error(r, 404, "not_found", id, "no shape with id %.64s", id);
        return;
    }
    cache_forget(id);
    http_reply_json(r, 200, json_pack("{s:s,s:b}", "id", id, "deleted", 1));
}

void
route_shape_eigen(req *r)
{
    static const char *const params[] = {"k", "vectors", NULL};
    const char *id = http_path_arg(r, 0);
    if (http_check_query(r, params) != 0 || !check_id(r, id)) {
        return;
    }
    db *d = db_thread();
    if (!d) {
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    bundle *b = NULL;
    apierr e;
    if (cache_get(d, id, &b, &e) != 0) {
        http_reply_err(r, &e);
        return;
    }
    const sl2_eigen *eg = bundle_eigen(b);
    const sl2_mesh *m = bundle_mesh(b);
    long maxk = (long)sl2_eigen_count(eg) - 1;
    long k, vectors;
    if (codec_param_int("k", http_query(r, "k"), maxk, 1, maxk, &k, &e) != 0 ||
        codec_param_int("vectors", http_query(r, "vectors"), 0, 0, 1, &vectors, &e) != 0) {
        bundle_unref(b);
        http_reply_err(r, &e);
        return;
    }
    size_t n = sl2_eigen_size(eg), cnt = (size_t)k + 1;
    if (http_accepts(r, "application/octet-stream")) {
        size_t bytes = 8 * cnt * (n + 1);
        char *buf = malloc(bytes ? bytes : 1);
        if (!buf) {
            bundle_unref(b);
            http_error(r, 503, "out_of_memory", "", "out of memory; retry later");
            return;
        }
        memcpy(buf, sl2_eigen_values(eg), 8 * cnt);
        memcpy(buf + 8 * cnt, sl2_eigen_vectors(eg), 8 * cnt * n); /* first cnt columns */
        char hv[32];
        snprintf(hv, sizeof hv, "%zu", n);
        http_add_header(r, "X-Vertices", hv);
        snprintf(hv, sizeof hv, "%zu", cnt);
        http_add_header(r, "X-Eigenpairs", hv);
        bundle_unref(b);
        http_reply(r, 200, "application/octet-stream", buf, bytes);
        return;
    }
    json_t *j = json_pack("{s:s,s:I,s:I,s:o}", "id", id, "k", (json_int_t)k, "vertices",
                          (json_int_t)n, "eigenvalues", codec_doubles(sl2_eigen_values(eg), cnt));
    if (vectors) {
        json_t *idx = json_array(), *vecs = json_array();
        for (size_t c = 0; c < n; c++) {
            json_array_append_new(idx, json_integer((json_int_t)sl2_mesh_input_index(m, c)));
        }
        for (size_t i = 0; i < cnt; i++) {
            json_array_append_new(vecs, codec_doubles(sl2_eigen_vectors(eg) + i * n, n));
        }
        json_object_set_new(j, "vertex_index", idx);
        json_object_set_new(j, "eigenvectors", vecs);
    }
    bundle_unref(b);
    http_reply_json(r, 200, j);
}

void
route_shape_spectrum(req *r)
{
    static const char *const params[] = {NULL};
    const char *id = http_path_arg(r, 0);
    if (http_check_query(r, params) != 0 || !check_id(r, id)) {
        return;
    }
    db *d = db_thread();
    sqlite3_stmt *st = d ? db_stmt(d, "SELECT s.status, e.spectrum FROM shapes s LEFT JOIN eigen e "
                                      "ON e.shape_id = s.id WHERE s.id = ?")
                         : NULL;
    if (!st) {
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    sqlite3_bind_text(st, 1, id, -1, SQLITE_TRANSIENT);
    int rc = sqlite3_step(st);
    if (rc != SQLITE_ROW) {
        sqlite3_reset(st);
        http_error(r, 404, "not_found", id, "no shape with id %.64s", id);
        return;
    }
    if (sqlite3_column_type(st, 1) != SQLITE_BLOB) {
        char status[16];
        snprintf(status, sizeof status, "%s", col_text(st, 0));
        sqlite3_reset(st);
        apierr e;
        if (strcmp(status, "failed") == 0) {
            /* as cache_get() answers for /eigen: retrying cannot help */
            apierr_set(&e, 409, "shape_failed", id,
                       "shape %.64s has no spectrum: its eigen-system failed (GET /v1/shapes/%.64s "
                       "gives the error)",
                       id, id);
        } else {
            apierr_set(&e, 409, "shape_not_ready", id, "shape %.64s is %s; it has no spectrum yet",
                       id, status);
            e.retry_after = g_cfg.retry_after_s;
        }
        http_reply_err(r, &e);
        return;
    }
    size_t n = (size_t)sqlite3_column_bytes(st, 1);
    char *buf = malloc(n ? n : 1);
    if (buf) {
        memcpy(buf, sqlite3_column_blob(st, 1), n);
    }
    sqlite3_reset(st);
    if (!buf) {
        http_error(r, 503, "out_of_memory", "", "out of memory; retry later");
        return;
    }
    http_reply(r, 200, "application/octet-stream", buf, n);
}
