/* server/routes_surface.c: the surface applications of sl2/surface.h on
 * stored shapes (paper sections 5 and 6):
 *
 *   POST /v1/sulci                  template sulci transferred to a target
 *   GET  /v1/shapes/{id}/export     coloured PLY: ?color=positions | curvature
 *                                   | eigenfunction:K
 *   POST /v1/shapes/{id}/export     coloured PLY from a JSON body: the colours
 *                                   above, or labels / scalar values per
 *                                   vertex, or a map from another shape
 *
 * The numbers and bytes are the CLI's (`specl2 sulci`, `specl2 export`):
 * the same core calls (sl2_sulci_identify, sl2_color_*, sl2_ply_pack_colored)
 * on the stored eigen-systems, so `specl2 sulci` / `specl2 export` on the
 * spectrum files of GET /v1/shapes/{id}/spectrum give identical answers.
 * Per-vertex arrays in requests and answers are indexed like the uploaded
 * file's vertices (input numbering, 0-based), as the CLI's text files are;
 * a vertex no face uses is ignored on input and gets label 0 on output.
 *
 * Work placement: the HTTP thread parses and validates everything (ids,
 * shape status through cache_get, array lengths against the shapes' vertex
 * counts, option ranges) and holds references to the shapes' bundles; the
 * curvature, segmentation, sign search, map, colouring and PLY encoding run
 * in the worker pool (http_defer). The segmentation and the sign searches
 * check the request deadline through http_progress (504 when it passes).
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/surface.h"
#include "specl2d.h"

/* core takes bands of at most 16 signs (sl2/match.h) */
#define MAX_BAND 16

enum color_kind { C_POSITIONS, C_CURVATURE, C_EIGEN, C_LABELS, C_SCALAR, C_MAP };

/* per-request state (http_set_state), freed when the request ends */
typedef struct surf {
    bundle *a;          /* sulci: the template; export map: the map's source */
    bundle *b;          /* sulci: the target; export: the exported shape */
    char aid[65], bid[65];
    int32_t *labels;    /* compact, per vertex of the labelled shape */
    double *values;     /* export scalar: compact, per vertex of b */
    sl2_sulci_opts so;  /* sulci */
    dist_req q;         /* export map: n, n0, method (a = source, b = target) */
    enum color_kind kind;
    long eig;           /* eigenfunction index */
    bool text;          /* sulci: Accept: text/plain */
    double t0;
} surf;

static void
surf_free(void *p)
{
    surf *s = p;
    bundle_unref(s->a);
    bundle_unref(s->b);
    free(s->labels);
    free(s->values);
    free(s);
}

static void
reply_oom(req *r)
{
    http_error(r, 503, "out_of_memory", "", "out of memory; retry later");
}

/* The bundle of a ready shape; errors name `field` (404 unknown, 409 still
 * computing or failed: the message says which shape and its state). */
static int
load_shape(db *d, const char *id, const char *field, bundle **out, apierr *e)
{
    if (!codec_is_hex_id(id)) {
        apierr_set(e, 404, "not_found", field,
                   "%s: no shape with id \"%.80s\" (ids are 64 lowercase hex digits)", field, id);
        return -1;
    }
    if (cache_get(d, id, out, e) != 0) {
        char msg[sizeof e->message];
        snprintf(msg, sizeof msg, "%s", e->message);
        snprintf(e->message, sizeof e->message, "%s: %.360s", field, msg);
        snprintf(e->where, sizeof e->where, "%s", field);
        return -1;
    }
    return 0;
}

/* A shape id member of the body: required, then load_shape(). */
static int
body_shape(db *d, json_t *o, const char *field, char id[65], bundle **out, apierr *e)
{
    const char *s = NULL;
    if (codec_str(o, field, NULL, &s, e) != 0) {
        return -1;
    }
    if (!s) {
        apierr_set(e, 400, "missing_field", field, "field \"%s\" (a shape id) is required", field);
        return -1;
    }
    if (load_shape(d, s, field, out, e) != 0) {
        return -1;
    }
    snprintf(id, 65, "%s", s);
    return 0;
}

/* The JSON array member `key` with one entry per input vertex of m. */
static json_t *
vertex_array(json_t *o, const char *key, const sl2_mesh *m, const char *whose, apierr *e)
{
    json_t *a = json_object_get(o, key);
    size_t nin = sl2_mesh_input_vertex_count(m);
    if (!a) {
        apierr_set(e, 400, "missing_field", key,
                   "field \"%s\" is required: an array of %zu values, one per vertex of %s in "
                   "file order",
                   key, nin, whose);
        return NULL;
    }
    if (!json_is_array(a)) {
        apierr_set(e, 400, "bad_parameter", key, "%s must be an array (one value per vertex of %s)",
                   key, whose);
        return NULL;
    }
    if (json_array_size(a) != nin) {
        apierr_set(e, 400, "bad_parameter", key,
                   "%s has %zu entries but %s has %zu vertices (one value per vertex, in file "
                   "order)",
                   key, json_array_size(a), whose, nin);
        return NULL;
    }
    return a;
}

/* Labels (non-negative integers, 0 = none) per input vertex -> compact. */
static int32_t *
parse_labels(json_t *o, const char *key, const sl2_mesh *m, const char *whose, apierr *e)
{
    json_t *a = vertex_array(o, key, m, whose, e);
    if (!a) {
        return NULL;
    }
    size_t nin = json_array_size(a), nc = sl2_mesh_vertex_count(m);
    for (size_t i = 0; i < nin; i++) {
        json_t *v = json_array_get(a, i);
        char where[48];
        snprintf(where, sizeof where, "%s[%zu]", key, i);
        if (!json_is_integer(v)) {
            apierr_set(e, 400, "bad_parameter", where,
                       "%s must be an integer label (0 = none), not a %s", where,
                       json_is_real(v) ? "fraction" : json_is_string(v) ? "string" : "non-number");
            return NULL;
        }
        json_int_t x = json_integer_value(v);
        if (x < 0 || x > INT32_MAX) {
            apierr_set(e, 400, "bad_parameter", where,
                       "%s = %lld: labels are integers in [0, %d] (0 = none)", where,
                       (long long)x, INT32_MAX);
            return NULL;
        }
    }
    int32_t *c = malloc((nc ? nc : 1) * sizeof *c);
    if (!c) {
        apierr_set(e, 503, "out_of_memory", "", "out of memory for %zu labels; retry later", nc);
        return NULL;
    }
    for (size_t i = 0; i < nc; i++) {
        c[i] = (int32_t)json_integer_value(json_array_get(a, sl2_mesh_input_index(m, i)));
    }
    return c;
}

/* Scalars (numbers; null = unknown, shown grey) per input vertex -> compact. */
static double *
parse_values(json_t *o, const sl2_mesh *m, apierr *e)
{
    json_t *a = vertex_array(o, "values", m, "the shape", e);
    if (!a) {
        return NULL;
    }
    size_t nin = json_array_size(a), nc = sl2_mesh_vertex_count(m);
    for (size_t i = 0; i < nin; i++) {
        json_t *v = json_array_get(a, i);
        if (!json_is_number(v) && !json_is_null(v)) {
            char where[48];
            snprintf(where, sizeof where, "values[%zu]", i);
            apierr_set(e, 400, "bad_parameter", where, "%s must be a number or null", where);
            return NULL;
        }
    }
    double *c = malloc((nc ? nc : 1) * sizeof *c);
    if (!c) {
        apierr_set(e, 503, "out_of_memory", "", "out of memory for %zu values; retry later", nc);
        return NULL;
    }
    for (size_t i = 0; i < nc; i++) {
        json_t *v = json_array_get(a, sl2_mesh_input_index(m, i));
        c[i] = json_is_null(v) ? NAN : json_number_value(v);
    }
    return c;
}

/* n (default def_n), n0 and, when with_method, method; n is checked against
 * the server's limits and the eigenpairs both shapes hold. */
static int
body_dims(json_t *o, long def_n, bool with_method, const bundle *x, const char *xname,
          const bundle *y, const char *yname, dist_req *q, apierr *e)
{
    long nmax = g_cfg.max_n < g_cfg.k_max ? g_cfg.max_n : g_cfg.k_max;
    json_t *jn = json_object_get(o, "n");
    long n = def_n;
    if (jn && !json_is_null(jn)) {
        if (!json_is_integer(jn) || json_integer_value(jn) < 1) {
            apierr_set(e, 400, "bad_parameter", "n",
                       "n must be an integer from 1 to %ld (min of k_max = %d and max_n = %d)",
                       nmax, g_cfg.k_max, g_cfg.max_n);
            return -1;
        }
        n = json_integer_value(jn) > nmax + 1 ? nmax + 1 : (long)json_integer_value(jn);
    }
    if (n > nmax) {
        bool dflt = !jn || json_is_null(jn);
        apierr_set(e, 400, "bad_parameter", "n",
                   "n = %lld%s exceeds the largest embedding dimension this server offers, %ld "
                   "(min of k_max = %d and max_n = %d); pass \"n\" <= %ld",
                   dflt ? (long long)n : (long long)json_integer_value(jn), dflt ? " (the default)" : "",
                   nmax, g_cfg.k_max, g_cfg.max_n, nmax);
        return -1;
    }
    const bundle *bs[2] = {x, y};
    const char *names[2] = {xname, yname};
    for (int i = 0; i < 2; i++) {
        long have = (long)sl2_eigen_count(bundle_eigen(bs[i])) - 1;
        if (n > have) {
            apierr_set(e, 400, "bad_parameter", "n",
                       "n = %ld but the %s shape holds %ld eigenpairs beyond lambda_0 (it has %zu "
                       "vertices); use n <= %ld",
                       n, names[i], have, sl2_mesh_vertex_count(bundle_mesh(bs[i])), have);
            return -1;
        }
    }
    q->method = SL2_SEARCH_FBS;
    if (with_method) {
        const char *m = "fbs";
        if (codec_str(o, "method", "fbs", &m, e) != 0) {
            return -1;
        }
        if (method_parse(m, &q->method) != 0) {
            apierr_set(e, 400, "bad_parameter", "method",
                       "method must be \"fbs\" or \"exhaustive\", not \"%.32s\"", m);
            return -1;
        }
    }
    long n0;
    json_t *jn0 = json_object_get(o, "n0");
    if (jn0 && json_is_integer(jn0) && json_integer_value(jn0) > n) {
        apierr_set(e, 400, "bad_parameter", "n0", "n0 = %lld must not exceed n = %ld",
                   (long long)json_integer_value(jn0), n);
        return -1;
    }
    if (codec_int(o, "n0", n < 4 ? n : 4, 1, n < MAX_BAND ? n : MAX_BAND, &n0, e) != 0) {
        return -1;
    }
    if (q->method == SL2_SEARCH_EXHAUSTIVE) {
        if (n > MAX_BAND) {
            apierr_set(e, 400, "bad_parameter", "n",
                       "exhaustive search tries 2^n sign vectors; use n <= %d or method \"fbs\"",
                       MAX_BAND);
            return -1;
        }
        n0 = n; /* one band: the cache key of /v1/distance */
    }
    q->n = (int)n;
    q->n0 = (int)n0;
    return 0;
}

static json_t *
signs_array(uint64_t signs, int n)
{
    json_t *a = json_array();
    for (int i = 0; i < n; i++) {
        json_array_append_new(a, json_integer((signs >> i) & 1 ? -1 : 1));
    }
    return a;
}

/* ================================================================ sulci */

static void
sulci_work(req *r, bool canceled)
{
    (void)canceled;
    surf *s = http_state(r);
    double t0 = now_s();
    sl2_error err;
    sl2_error_clear(&err);
    apierr e;
    const sl2_embed *et = bundle_embed(s->a, s->so.n, &err);
    const sl2_embed *eg = et ? bundle_embed(s->b, s->so.n, &err) : NULL;
    double embed_s = now_s() - t0;
    const sl2_mesh *mt = bundle_mesh(s->a), *mg = bundle_mesh(s->b);
    size_t ng = sl2_mesh_vertex_count(mg), nin = sl2_mesh_input_vertex_count(mg);
    int32_t *lab = malloc((ng ? ng : 1) * sizeof *lab);
    sl2_sulci_result res;
    memset(&res, 0, sizeof res);
    if (!et || !eg || !lab ||
        sl2_sulci_identify(mt, et, s->labels, mg, eg, &s->so, lab, &res, &err) != SL2_OK) {
        free(lab);
        if (et && eg && !lab) {
            reply_oom(r);
            return;
        }
        apierr_from_sl2(&e, &err);
        http_reply_err(r, &e);
        return;
    }
    if (s->text) {
        /* the CLI's LABELS.txt: one integer per input vertex of the target */
        size_t cap = 12 * nin + 1, len = 0;
        char *buf = malloc(cap);
        if (!buf) {
            free(lab);
            reply_oom(r);
            return;
        }
        for (size_t i = 0; i < nin; i++) {
            int64_t c = sl2_mesh_compact_index(mg, i);
            len += (size_t)snprintf(buf + len, cap - len, "%ld\n", c < 0 ? 0L : (long)lab[c]);
        }
        free(lab);
        http_reply(r, 200, "text/plain", buf, len);
        return;
    }
    json_t *jl = json_array();
    for (size_t i = 0; jl && i < nin; i++) {
        int64_t c = sl2_mesh_compact_index(mg, i);
        json_array_append_new(jl, json_integer(c < 0 ? 0 : lab[c]));
    }
    free(lab);
    json_t *j = json_pack("{s:s,s:s,s:i,s:i,s:f,s:o,s:I,s:I,s:o,s:{s:f,s:f,s:f,s:f,s:f}}",
                          "template", s->aid, "target", s->bid, "n", s->so.n, "n0", s->so.n0,
                          "distance", res.distance, "signs", signs_array(res.signs, s->so.n),
                          "regions", (json_int_t)res.regions, "labelled",
                          (json_int_t)res.labelled, "labels", jl, "timings", "embed_s", embed_s,
                          "segment_s", res.segment_s, "search_s", res.search_s, "map_s",
                          res.map_s, "total_s", now_s() - s->t0);
    http_reply_json(r, 200, j);
}

bool
route_sulci_headers(req *r)
{
    static const char *const qp[] = {NULL};
    return http_check_query(r, qp) != 0 || !http_json_body_ok(r);
}

void
route_sulci(req *r)
{
    static const char *const fields[] = {"template", "labels", "target", "n", "n0", "mu",
                                         "min_region", "min_overlap", "per_vertex", NULL};
    surf *s = calloc(1, sizeof *s);
    if (!s) {
        reply_oom(r);
        return;
    }
    s->t0 = now_s();
    http_set_state(r, s, surf_free);
    size_t len;
    const char *body = http_body(r, &len);
    apierr e;
    json_t *o = codec_parse_object(body, len, fields, &e);
    db *d = db_thread();
    if (o && !d) {
        apierr_set(&e, 503, "unavailable", "database", "the database cannot be opened; retry later");
    }
    sl2_sulci_opts_init(&s->so);
    json_t *pv = o ? json_object_get(o, "per_vertex") : NULL;
    if (!o || !d || body_shape(d, o, "template", s->aid, &s->a, &e) != 0 ||
        body_shape(d, o, "target", s->bid, &s->b, &e) != 0 ||
        body_dims(o, 20, false, s->a, "template", s->b, "target", &s->q, &e) != 0 ||
        codec_real(o, "mu", s->so.segment.mu, 0, true, 1e12, &s->so.segment.mu, &e) != 0 ||
        codec_real(o, "min_region", s->so.min_region, 0, false, 1, &s->so.min_region, &e) != 0 ||
        codec_real(o, "min_overlap", s->so.min_overlap, 0, false, 1, &s->so.min_overlap, &e) != 0) {
        json_decref(o);
        http_reply_err(r, &e);
        return;
    }
    if (pv && !json_is_boolean(pv) && !json_is_null(pv)) {
        json_decref(o);
        http_error(r, 400, "bad_parameter", "per_vertex", "per_vertex must be true or false");
        return;
    }
    s->so.per_vertex = pv && json_is_true(pv);
    s->so.n = s->q.n;
    s->so.n0 = s->q.n0;
    s->so.threads = g_cfg.distance_threads;
    s->so.progress = http_progress;
    s->so.progress_user = r;
    s->labels = parse_labels(o, "labels", bundle_mesh(s->a), "the template", &e);
    json_decref(o);
    if (!s->labels) {
        http_reply_err(r, &e);
        return;
    }
    size_t nt = sl2_mesh_vertex_count(bundle_mesh(s->a)), i = 0;
    while (i < nt && s->labels[i] == 0) {
        i++;
    }
    if (i == nt) {
        http_error(r, 400, "bad_parameter", "labels",
                   "every label is 0, so the template has no region to transfer; label its "
                   "sulci 1, 2, ... (0 = none)");
        return;
    }
    s->text = http_accepts(r, "text/plain");
    http_defer(r, sulci_work);
}

/* =============================================================== export */

/* the colours of a map source -> b shown on b (the CLI's export
 * --color map:MAP.csv --source SRC, with the map of POST /v1/map) */
static int
map_colors(req *r, surf *s, uint8_t *rgb, apierr *e)
{
    db *d = db_thread();
    if (!d) {
        apierr_set(e, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return -1;
    }
    dist_out o;
    s->q.a = s->aid;
    s->q.b = s->bid;
    if (compute_distance(d, &s->q, http_progress, r, &o, e) != 0) {
        return -1;
    }
    sl2_error err;
    sl2_error_clear(&err);
    const sl2_embed *es = bundle_embed(s->a, s->q.n, &err);
    const sl2_embed *et = es ? bundle_embed(s->b, s->q.n, &err) : NULL;
    const sl2_mesh *ms = bundle_mesh(s->a);
    size_t ns = sl2_mesh_vertex_count(ms), nin = sl2_mesh_input_vertex_count(ms);
    size_t cnt = ns ? ns : 1;
    int32_t *tri = malloc(cnt * sizeof *tri), *near = malloc(cnt * sizeof *near);
    int32_t *reached = malloc(cnt * sizeof *reached);
    double *bary = malloc(3 * cnt * sizeof *bary);
    uint8_t *srgb = malloc(3 * cnt), *rrgb = malloc(3 * cnt);
    int rc = -1;
    if (!tri || !near || !reached || !bary || !srgb || !rrgb) {
        apierr_set(e, 503, "out_of_memory", "", "out of memory for a map of %zu vertices", ns);
    } else if (!es || !et ||
               sl2_map(es, et, s->q.n, o.res.signs, g_cfg.distance_threads, tri, bary, near, NULL,
                       &err) != SL2_OK) {
        apierr_from_sl2(e, &err);
    } else {
        /* source vertices in file order, as the CLI reads the map's rows */
        sl2_color_positions(ns, sl2_mesh_positions(ms), srgb);
        size_t k = 0;
        for (size_t i = 0; i < nin; i++) {
            int64_t c = sl2_mesh_compact_index(ms, i);
            if (c >= 0) {
                memcpy(rrgb + 3 * k, srgb + 3 * c, 3);
                reached[k++] = near[c];
            }
        }
        if (sl2_color_map_target(bundle_mesh(s->b), k, reached, rrgb, rgb, &err) != SL2_OK) {
            apierr_from_sl2(e, &err);
        } else {
            rc = 0;
        }
    }
    free(tri);
    free(near);
    free(reached);
    free(bary);
    free(srgb);
    free(rrgb);
    return rc;
}

static void
export_work(req *r, bool canceled)
{
    (void)canceled;
    surf *s = http_state(r);
    const sl2_mesh *m = bundle_mesh(s->b);
    size_t n = sl2_mesh_vertex_count(m);
    uint8_t *rgb = malloc(3 * (n ? n : 1));
    double *H = s->kind == C_CURVATURE ? malloc((n ? n : 1) * sizeof *H) : NULL;
    sl2_error err;
    sl2_error_clear(&err);
    apierr e;
    int rc = 0;
    if (!rgb || (s->kind == C_CURVATURE && !H)) {
        apierr_set(&e, 503, "out_of_memory", "", "out of memory for %zu vertex colours", n);
        rc = -1;
    } else {
        switch (s->kind) {
        case C_POSITIONS: sl2_color_positions(n, sl2_mesh_positions(m), rgb); break;
        case C_EIGEN:
            sl2_color_scalar(n, sl2_eigen_vectors(bundle_eigen(s->b)) + (size_t)s->eig * n, rgb);
            break;
        case C_LABELS: sl2_color_labels(n, s->labels, rgb); break;
        case C_SCALAR: sl2_color_scalar(n, s->values, rgb); break;
        case C_CURVATURE:
            if (sl2_mean_curvature(m, H, &err) != SL2_OK) {
                apierr_from_sl2(&e, &err);
                rc = -1;
            } else {
                sl2_color_scalar(n, H, rgb);
            }
            break;
        case C_MAP: rc = map_colors(r, s, rgb, &e); break;
        }
    }
    free(H);
    void *ply = NULL;
    size_t size = 0;
    if (rc == 0 && sl2_ply_pack_colored(m, rgb, &ply, &size, &err) != SL2_OK) {
        apierr_from_sl2(&e, &err);
        rc = -1;
    }
    free(rgb);
    if (rc != 0) {
        http_reply_err(r, &e);
        return;
    }
    char cd[128];
    snprintf(cd, sizeof cd, "attachment; filename=\"%.16s.ply\"", s->bid);
    http_add_header(r, "Content-Disposition", cd);
    http_reply(r, 200, "application/octet-stream", ply, size);
}

/* "positions", "curvature", "eigenfunction:K" (both methods); "labels",
 * "scalar", "map" (POST only: they need data). */
static int
parse_color(const char *spec, bool post, surf *s, apierr *e)
{
    static const char *const choices =
        "positions, curvature, eigenfunction:K; with POST also labels, scalar, map";
    if (strcmp(spec, "positions") == 0) {
        s->kind = C_POSITIONS;
    } else if (strcmp(spec, "curvature") == 0) {
        s->kind = C_CURVATURE;
    } else if (strncmp(spec, "eigenfunction:", 14) == 0) {
        long have = (long)sl2_eigen_count(bundle_eigen(s->b)) - 1;
        char *end;
        const char *k = spec + 14;
        long v = strtol(k, &end, 10);
        if (end == k || *end || v < 0 || v > have) {
            apierr_set(e, 400, "bad_parameter", "color",
                       "eigenfunction:K needs K in [0, %ld] (the eigenpairs this shape holds; 0 "
                       "is the constant), not '%.32s'",
                       have, k);
            return -1;
        }
        s->kind = C_EIGEN;
        s->eig = v;
    } else if (strcmp(spec, "labels") == 0 || strcmp(spec, "scalar") == 0 ||
               strcmp(spec, "map") == 0) {
        if (!post) {
            apierr_set(e, 400, "bad_parameter", "color",
                       "color=%s needs data: POST /v1/shapes/ID/export with a JSON body, e.g. "
                       "{\"color\": \"%s\", %s}",
                       spec, spec,
                       spec[0] == 'l'   ? "\"labels\": [...]"
                       : spec[0] == 's' ? "\"values\": [...]"
                                        : "\"source\": ID, \"n\": 30");
            return -1;
        }
        s->kind = spec[0] == 'l' ? C_LABELS : spec[0] == 's' ? C_SCALAR : C_MAP;
    } else {
        apierr_set(e, 400, "bad_parameter", "color", "unknown color '%.64s'; use %s", spec, choices);
        return -1;
    }
    return 0;
}

/* fields of the POST body that each colour takes beyond "color" */
static int
check_fields(json_t *o, enum color_kind kind, apierr *e)
{
    static const struct {
        const char *field;
        unsigned kinds;
    } use[] = {
        {"labels", 1u << C_LABELS}, {"values", 1u << C_SCALAR}, {"source", 1u << C_MAP},
        {"n", 1u << C_MAP},         {"n0", 1u << C_MAP},        {"method", 1u << C_MAP},
    };
    static const char *const names[] = {"positions", "curvature", "eigenfunction:K",
                                        "labels",    "scalar",    "map"};
    for (size_t i = 0; i < sizeof use / sizeof use[0]; i++) {
        if (json_object_get(o, use[i].field) && !(use[i].kinds & (1u << kind))) {
            apierr_set(e, 400, "unknown_field", use[i].field,
                       "field '%s' does not apply to color %s", use[i].field, names[kind]);
            return -1;
        }
    }
    return 0;
}

bool
route_shape_export_headers(req *r)
{
    static const char *const qp_get[] = {"color", NULL};
    static const char *const qp_post[] = {NULL};
    bool post = strcmp(http_method(r), "POST") == 0;
    return http_check_query(r, post ? qp_post : qp_get) != 0 || (post && !http_json_body_ok(r));
}

void
route_shape_export(req *r)
{
    static const char *const fields[] = {"color", "labels", "values", "source",
                                         "n",     "n0",     "method", NULL};
    bool post = strcmp(http_method(r), "POST") == 0;
    const char *id = http_path_arg(r, 0);
    surf *s = calloc(1, sizeof *s);
    if (!s) {
        reply_oom(r);
        return;
    }
    s->t0 = now_s();
    http_set_state(r, s, surf_free);
    db *d = db_thread();
    if (!d) {
        http_error(r, 503, "unavailable", "database", "the database cannot be opened; retry later");
        return;
    }
    apierr e;
    /* the path's id: where is the id, as on the other /v1/shapes/{id} routes */
    if (!codec_is_hex_id(id)) {
        http_error(r, 404, "not_found", id,
                   "no shape with id '%.80s' (ids are 64 lowercase hex digits)", id);
        return;
    }
    if (cache_get(d, id, &s->b, &e) != 0) {
        http_reply_err(r, &e);
        return;
    }
    snprintf(s->bid, sizeof s->bid, "%s", id);
    if (!post) {
        const char *spec = http_query(r, "color");
        if (parse_color(spec ? spec : "positions", false, s, &e) != 0) {
            http_reply_err(r, &e);
            return;
        }
        http_defer(r, export_work);
        return;
    }
    size_t len;
    const char *body = http_body(r, &len);
    json_t *o = codec_parse_object(body, len, fields, &e);
    const char *spec = NULL;
    if (!o || codec_str(o, "color", NULL, &spec, &e) != 0) {
        json_decref(o);
        http_reply_err(r, &e);
        return;
    }
    if (!spec) {
        json_decref(o);
        http_error(r, 400, "missing_field", "color",
                   "field \"color\" is required: positions, curvature, eigenfunction:K, labels, "
                   "scalar or map");
        return;
    }
    int rc = parse_color(spec, true, s, &e) != 0 || check_fields(o, s->kind, &e) != 0 ? -1 : 0;
    if (rc == 0 && s->kind == C_LABELS) {
        s->labels = parse_labels(o, "labels", bundle_mesh(s->b), "the shape", &e);
        rc = s->labels ? 0 : -1;
    } else if (rc == 0 && s->kind == C_SCALAR) {
        s->values = parse_values(o, bundle_mesh(s->b), &e);
        rc = s->values ? 0 : -1;
    } else if (rc == 0 && s->kind == C_MAP) {
        rc = body_shape(d, o, "source", s->aid, &s->a, &e) != 0 ||
                     body_dims(o, 30, true, s->a, "source", s->b, "exported", &s->q, &e) != 0
                 ? -1
                 : 0;
    }
    json_decref(o);
    if (rc != 0) {
        http_reply_err(r, &e);
        return;
    }
    http_defer(r, export_work);
}
