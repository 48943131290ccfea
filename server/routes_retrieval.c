/* server/routes_retrieval.c: what a finished matrix job is good for.
 *
 *   GET /v1/jobs/{id}/mds?dims=2   classical MDS coordinates (sl2_mds: LAPACK
 *                                  eigen-decomposition of the double-centred
 *                                  squared distances)
 *   GET /v1/jobs/{id}/evaluation   retrieval evaluation with the shapes'
 *                                  stored labels (sl2_evaluate: 1-NN
 *                                  leave-one-out accuracy, confusion matrix,
 *                                  nearest neighbour, first and second tier,
 *                                  mean average precision; Shilane et al.)
 *
 * Both read the job's stored result ({"ids", "matrix"}) and run in the
 * worker pool (MDS is O(m^3) in the job's shape count). A job that is not
 * done answers 409 job_not_done; a shape without a label 409 unlabelled.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "specl2d.h"
#include "sl2/retrieval.h"

typedef struct job_matrix {
    size_t m;
    double *d;      /* m x m */
    json_t *ids;    /* array of shape ids */
    char **names;   /* m, "" for a deleted shape */
    char **labels;  /* m, "" when unlabelled or deleted */
} job_matrix;

static void
job_matrix_free(job_matrix *jm)
{
    for (size_t i = 0; i < jm->m; i++) {
        if (jm->names) {
            free(jm->names[i]);
        }
        if (jm->labels) {
            free(jm->labels[i]);
        }
    }
    free(jm->names);
    free(jm->labels);
    free(jm->d);
    json_decref(jm->ids);
    memset(jm, 0, sizeof *jm);
}

static bool
is_job_id(const char *s)
{
    size_t i = 0;
    for (; s[i]; i++) {
        if (!((s[i] >= '0' && s[i] <= '9') || (s[i] >= 'a' && s[i] <= 'f'))) {
            return false;
        }
    }
    return i == 32;
}

/* Load the finished job's matrix; on failure reply and return -1. */
static int
load_job_matrix(req *r, const char *id, job_matrix *jm)
{
    memset(jm, 0, sizeof *jm);
    if (!is_job_id(id)) {
        http_error(r, 404, "not_found", id, "no job with id '%.40s' (ids are 32 hex digits)", id);
        return -1;
    }
    db *d = db_thread();
    sqlite3_stmt *st = d ? db_stmt(d, "SELECT status, done, total, result FROM jobs WHERE id = ?")
                         : NULL;
    if (!st) {
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return -1;
    }
    sqlite3_bind_text(st, 1, id, -1, SQLITE_TRANSIENT);
    if (sqlite3_step(st) != SQLITE_ROW) {
        sqlite3_reset(st);
        http_error(r, 404, "not_found", id, "no job with id %.40s", id);
        return -1;
    }
    char status[16];
    snprintf(status, sizeof status, "%s", (const char *)sqlite3_column_text(st, 0));
    long done = (long)sqlite3_column_int64(st, 1), total = (long)sqlite3_column_int64(st, 2);
    json_t *res = NULL;
    if (strcmp(status, "done") == 0 && sqlite3_column_type(st, 3) != SQLITE_NULL) {
        json_error_t je;
        res = json_loads((const char *)sqlite3_column_text(st, 3), 0, &je);
    }
    sqlite3_reset(st);
    if (strcmp(status, "failed") == 0 || strcmp(status, "canceled") == 0) {
        http_error(r, 409, "job_not_done", id,
                   "job %.40s is %s (%ld of %ld pairs) and will not finish, so it has no matrix; "
                   "GET /v1/jobs/%.40s says why, and a new POST /v1/jobs computes it again",
                   id, status, done, total, id);
        return -1;
    }
    if (strcmp(status, "done") != 0) {
        http_error(r, 409, "job_not_done", id,
                   "job %.40s is %s (%ld of %ld pairs); ask again when GET /v1/jobs/%.40s says done",
                   id, status, done, total, id);
        return -1;
    }
    json_t *ids = res ? json_object_get(res, "ids") : NULL;
    json_t *mat = res ? json_object_get(res, "matrix") : NULL;
    size_t m = json_array_size(ids);
    if (!json_is_array(ids) || !json_is_array(mat) || m < 1 || json_array_size(mat) != m) {
        json_decref(res);
        log_msg(LOG_ERROR, "job %s: stored result is not {ids, matrix}", id);
        http_error(r, 500, "internal_error", "", "internal error reading the job's result");
        return -1;
    }
    jm->m = m;
    jm->ids = json_incref(ids);
    jm->d = malloc(m * m * sizeof(double));
    jm->names = calloc(m, sizeof(char *));
    jm->labels = calloc(m, sizeof(char *));
    if (!jm->d || !jm->names || !jm->labels) {
        json_decref(res);
        job_matrix_free(jm);
        http_error(r, 503, "out_of_memory", "", "out of memory; retry later");
        return -1;
    }
    for (size_t i = 0; i < m; i++) {
        json_t *row = json_array_get(mat, i);
        if (json_array_size(row) != m) {
            json_decref(res);
            job_matrix_free(jm);
            log_msg(LOG_ERROR, "job %s: stored matrix row %zu has the wrong length", id, i);
            http_error(r, 500, "internal_error", "", "internal error reading the job's result");
            return -1;
        }
        for (size_t k = 0; k < m; k++) {
            json_t *v = json_array_get(row, k);
            jm->d[i * m + k] = json_is_number(v) ? json_number_value(v) : NAN;
        }
    }
    json_decref(res);
    st = db_stmt(d, "SELECT name, label FROM shapes WHERE id = ?");
    for (size_t i = 0; i < m; i++) {
        const char *sid = json_string_value(json_array_get(jm->ids, i));
        const char *name = "", *label = "";
        bool row = false;
        if (st && sid) {
            sqlite3_bind_text(st, 1, sid, -1, SQLITE_TRANSIENT);
            row = sqlite3_step(st) == SQLITE_ROW;
            if (row) {
                name = (const char *)sqlite3_column_text(st, 0);
                label = (const char *)sqlite3_column_text(st, 1);
            }
        }
        jm->names[i] = strdup(name ? name : "");
        jm->labels[i] = strdup(label ? label : "");
        if (st) {
            sqlite3_reset(st);
        }
        if (!jm->names[i] || !jm->labels[i]) {
            job_matrix_free(jm);
            http_error(r, 503, "out_of_memory", "", "out of memory; retry later");
            return -1;
        }
        (void)row;
    }
    return 0;
}

static json_t *
num_or_null(double x)
{
    return isfinite(x) ? json_real(x) : json_null();
}

/* ---- GET /v1/jobs/{id}/mds ---- */

static void
mds_work(req *r, bool canceled)
{
    if (canceled) {
        http_error(r, 503, "unavailable", "", "the server is stopping; retry later");
        return;
    }
    const char *id = http_path_arg(r, 0);
    apierr e;
    long dims;
    if (codec_param_int("dims", http_query(r, "dims"), 2, 1, 100, &dims, &e) != 0) {
        http_reply_err(r, &e);
        return;
    }
    job_matrix jm;
    if (load_job_matrix(r, id, &jm) != 0) {
        return;
    }
    if ((size_t)dims > jm.m) {
        http_error(r, 400, "bad_parameter", "dims",
                   "dims = %ld exceeds the job's %zu shapes; use 1 <= dims <= %zu", dims, jm.m,
                   jm.m);
        job_matrix_free(&jm);
        return;
    }
    double *xy = malloc(jm.m * (size_t)dims * sizeof(double));
    double *ev = malloc((size_t)dims * sizeof(double));
    if (!xy || !ev) {
        free(xy);
        free(ev);
        job_matrix_free(&jm);
        http_error(r, 503, "out_of_memory", "", "out of memory; retry later");
        return;
    }
    sl2_error err;
    sl2_error_clear(&err);
    if (sl2_mds(jm.m, jm.d, (int)dims, xy, ev, &err) != SL2_OK) {
        apierr_from_sl2(&e, &err);
        http_reply_err(r, &e);
    } else {
        json_t *pts = json_array(), *eva = json_array();
        for (long a = 0; a < dims; a++) {
            json_array_append_new(eva, json_real(ev[a]));
        }
        for (size_t i = 0; i < jm.m; i++) {
            json_t *c = json_array();
            for (long a = 0; a < dims; a++) {
                json_array_append_new(c, json_real(xy[i * (size_t)dims + (size_t)a]));
            }
            json_array_append_new(pts, json_pack("{s:O,s:s,s:s,s:o}", "id",
                                                 json_array_get(jm.ids, i), "name", jm.names[i],
                                                 "label", jm.labels[i], "coords", c));
        }
        http_reply_json(r, 200, json_pack("{s:s,s:I,s:I,s:o,s:o}", "job", id, "dims",
                                          (json_int_t)dims, "count", (json_int_t)jm.m,
                                          "eigenvalues", eva, "points", pts));
    }
    free(xy);
    free(ev);
    job_matrix_free(&jm);
}

void
route_job_mds(req *r)
{
    static const char *const qp[] = {"dims", NULL};
    if (http_check_query(r, qp) != 0) {
        return;
    }
    apierr e;
    long dims;
    if (codec_param_int("dims", http_query(r, "dims"), 2, 1, 100, &dims, &e) != 0) {
        http_reply_err(r, &e);
        return;
    }
    http_defer(r, mds_work);
}

/* ---- GET /v1/jobs/{id}/evaluation ---- */

static void
evaluation_work(req *r, bool canceled)
{
    if (canceled) {
        http_error(r, 503, "unavailable", "", "the server is stopping; retry later");
        return;
    }
    const char *id = http_path_arg(r, 0);
    job_matrix jm;
    if (load_job_matrix(r, id, &jm) != 0) {
        return;
    }
    if (jm.m < 2) {
        http_error(r, 409, "too_few_shapes", id, "job %.40s has %zu shape; evaluation needs 2", id,
                   jm.m);
        job_matrix_free(&jm);
        return;
    }
    /* classes in order of first appearance */
    int32_t *lab = malloc(jm.m * sizeof(int32_t));
    size_t *cls = malloc(jm.m * sizeof(size_t)); /* class c -> first shape with it */
    int32_t *pred = malloc(jm.m * sizeof(int32_t));
    size_t *conf = NULL;
    size_t nc = 0;
    if (!lab || !cls || !pred) {
        http_error(r, 503, "out_of_memory", "", "out of memory; retry later");
        goto out;
    }
    for (size_t i = 0; i < jm.m; i++) {
        if (!jm.labels[i][0]) {
            char where[32];
            snprintf(where, sizeof where, "shapes[%zu]", i);
            http_error(r, 409, "unlabelled", where,
                       "shape %.64s%s%.100s%s has no label; upload it with ?label= (or delete it) to evaluate the job",
                       json_string_value(json_array_get(jm.ids, i)), jm.names[i][0] ? " (" : "",
                       jm.names[i], jm.names[i][0] ? ")" : "");
            goto out;
        }
        size_t c = 0;
        while (c < nc && strcmp(jm.labels[cls[c]], jm.labels[i]) != 0) {
            c++;
        }
        if (c == nc) {
            cls[nc++] = i;
        }
        lab[i] = (int32_t)c;
    }
    conf = malloc(nc * nc * sizeof(size_t));
    if (!conf) {
        http_error(r, 503, "out_of_memory", "", "out of memory; retry later");
        goto out;
    }
    sl2_eval ev;
    sl2_error err;
    sl2_error_clear(&err);
    if (sl2_evaluate(jm.m, jm.d, lab, nc, &ev, pred, conf, &err) != SL2_OK) {
        apierr e;
        apierr_from_sl2(&e, &err);
        http_reply_err(r, &e);
        goto out;
    }
    json_t *classes = json_array(), *cm = json_array(), *per = json_array();
    for (size_t c = 0; c < nc; c++) {
        json_array_append_new(classes, json_string(jm.labels[cls[c]]));
        json_t *row = json_array();
        for (size_t k = 0; k < nc; k++) {
            json_array_append_new(row, json_integer((json_int_t)conf[c * nc + k]));
        }
        json_array_append_new(cm, row);
    }
    for (size_t i = 0; i < jm.m; i++) {
        json_array_append_new(per, json_pack("{s:O,s:s,s:s,s:s}", "id", json_array_get(jm.ids, i),
                                             "name", jm.names[i], "label", jm.labels[i],
                                             "predicted", jm.labels[cls[pred[i]]]));
    }
    http_reply_json(
        r, 200,
        json_pack("{s:s,s:I,s:I,s:I,s:f,s:o,s:o,s:o,s:o,s:o,s:o,s:o}", "job", id, "count",
                  (json_int_t)ev.count, "queries", (json_int_t)ev.queries, "correct",
                  (json_int_t)ev.correct, "accuracy", ev.accuracy, "nearest_neighbor",
                  num_or_null(ev.nearest_neighbor), "first_tier", num_or_null(ev.first_tier),
                  "second_tier", num_or_null(ev.second_tier), "mean_ap", num_or_null(ev.mean_ap),
                  "classes", classes, "confusion", cm, "shapes", per));
out:
    free(lab);
    free(cls);
    free(pred);
    free(conf);
    job_matrix_free(&jm);
}

void
route_job_evaluation(req *r)
{
    static const char *const qp[] = {NULL};
    if (http_check_query(r, qp) != 0) {
        return;
    }
    http_defer(r, evaluation_work);
}
