/* server/http.c: libmicrohttpd glue and the route table.
 *
 * MHD runs with an internal polling thread pool (MHD_USE_AUTO_INTERNAL_THREAD:
 * epoll on Linux; config http_threads threads) and MHD_ALLOW_SUSPEND_RESUME.
 *
 * The access handler is entered several times per request (MHD's contract):
 *  1. first call (!req->started; on_uri made the req from the raw URI):
 *     match the route, authorise; a bad path (400), an unknown route
 *     (404/405), a missing token (401/403), a query parameter holding %00
 *     (400), the route's own header checks (unknown query parameters or
 *     ones without a value, Content-Type: route.headers) and a Content-Length
 *     over max_body_bytes (413) are answered at once, before any body byte
 *     is accepted (so no "100 Continue"); framing a proxy could read
 *     otherwise (framing_refused) is answered and the connection closed;
 *  2. upload calls: append the raw body (no post processor: a mesh sent by
 *     `curl --data-binary` arrives as application/x-www-form-urlencoded and
 *     is still just bytes); past the limit (a chunked body has no
 *     Content-Length) the rest is read and dropped, and the answer is 413;
 *  3. final call (*upload_data_size == 0): run the handler, queue
 *     the reply.
 * A handler that needs numerics calls http_defer(): the connection is
 * suspended while the pool lock is held, the task is queued, and the worker
 * that runs it replies and resumes the connection; MHD then enters the
 * handler once more and the reply is queued (step 3 again, req->resumed).
 * A suspended connection cannot see its client go away, which is why every
 * request carries a deadline (config request_timeout_s, from the end of its
 * body) that the worker's
 * progress callback enforces. The NOTIFY_COMPLETED callback frees the request
 * whatever the outcome.
 *
 * Ownership: a req belongs to the MHD thread, except between http_defer()
 * and MHD_resume_connection(), when it belongs to the worker.
 */
#include <arpa/inet.h>
#include <ctype.h>
#include <netinet/in.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <unistd.h>

#include <microhttpd.h>
#include <openssl/rand.h>

#include "specl2d.h"

const route g_routes[] = {
    {"GET", "/v1/health", route_health, SCOPE_NONE, NULL},
    {"GET", "/metrics", route_metrics, SCOPE_READ, NULL},
    {"POST", "/v1/shapes", route_shapes_post, SCOPE_WRITE, route_shapes_post_headers},
    {"GET", "/v1/shapes", route_shapes_list, SCOPE_READ, NULL},
    {"GET", "/v1/shapes/*", route_shape_get, SCOPE_READ, NULL},
    {"DELETE", "/v1/shapes/*", route_shape_delete, SCOPE_WRITE, NULL},
    {"PATCH", "/v1/shapes/*", route_shape_patch, SCOPE_WRITE, route_shape_patch_headers},
    {"GET", "/v1/shapes/*/eigen", route_shape_eigen, SCOPE_READ, NULL},
    {"GET", "/v1/shapes/*/spectrum", route_shape_spectrum, SCOPE_READ, NULL},
    {"POST", "/v1/distance", route_distance, SCOPE_READ, route_distance_headers},
    {"POST", "/v1/nearest", route_nearest, SCOPE_READ, route_nearest_headers},
    {"POST", "/v1/map", route_map, SCOPE_READ, route_map_headers},
    {"POST", "/v1/jobs", route_jobs_post, SCOPE_WRITE, route_jobs_post_headers},
    {"GET", "/v1/jobs", route_jobs_list, SCOPE_READ, NULL},
    {"GET", "/v1/jobs/*", route_job_get, SCOPE_READ, NULL},
    {"DELETE", "/v1/jobs/*", route_job_delete, SCOPE_WRITE, NULL},
    {"GET", "/v1/jobs/*/mds", route_job_mds, SCOPE_READ, NULL},               /* routes_retrieval.c */
    {"GET", "/v1/jobs/*/evaluation", route_job_evaluation, SCOPE_READ, NULL}, /* routes_retrieval.c */
    {"POST", "/v1/sulci", route_sulci, SCOPE_READ, route_sulci_headers},  /* routes_surface.c */
    {"GET", "/v1/shapes/*/export", route_shape_export, SCOPE_READ, route_shape_export_headers},       /* routes_surface.c */
    {"POST", "/v1/shapes/*/export", route_shape_export, SCOPE_READ, route_shape_export_headers},
};
const int g_route_count = (int)(sizeof g_routes / sizeof g_routes[0]);

#define MAX_ARGS 3
#define MAX_HEADERS 6

struct req {
    struct MHD_Connection *conn;
    int route; /* index in g_routes; -1 no such path, -2 known path but not method, -3 OPTIONS */
    char method[16];
    char path[1024];   /* decoded, except %2F (see path_decode) */
    bool nul_in_path;  /* the raw path held %00 */
    bool started;      /* the access handler's first call is done */
    char args[MAX_ARGS][160];
    char *body;
    size_t len, cap;
    size_t declared; /* Content-Length (0: none or chunked) */
    size_t dropped; /* bytes read and dropped past max_body_bytes */
    bool too_big;
    bool busy; /* its body would pass max_bodies_mb: 503 */
    bool early; /* answered at the first call, queued at the final one */
    bool close; /* answer with Connection: close (the framing was refused) */
    char request_id[72];
    double t0, deadline;
    /* reply */
    bool replied, queued;
    int status;
    char *rbody;
    size_t rlen;
    size_t held; /* bytes of this answer counted in g_answer_bytes */
    char rtype[64];
    char hname[MAX_HEADERS][32];
    char hval[MAX_HEADERS][160];
    int nheaders;
    /* deferred work */
    task t;
    void (*deferred)(req *, bool);
    bool pending;  /* handed to the pool, connection suspended */
    bool resumed;
    void *state;
    void (*state_free)(void *);
};

static struct MHD_Daemon *g_daemon;
static int g_port;
static atomic_uint_fast64_t g_req_counter;
static unsigned g_req_prefix;

/* ---- route matching ---- */

static bool
match(const char *pattern, const char *path, char args[MAX_ARGS][160])
{
    int na = 0;
    const char *p = pattern, *s = path;
    while (*p && *s) {
        if (*p == '*') {
            const char *e = strchr(s, '/');
            size_t n = e ? (size_t)(e - s) : strlen(s);
            if (n == 0 || n >= 160 || na >= MAX_ARGS) {
                return false;
            }
            if (args) {
                memcpy(args[na], s, n);
                args[na][n] = '\0';
            }
            na++;
            s += n;
            p++;
            continue;
        }
        if (*p != *s) {
            return false;
        }
        p++;
        s++;
    }
    return *p == '\0' && *s == '\0';
}

/* HEAD is routed as GET (libmicrohttpd sends the headers of the GET answer,
 * Content-Length included, without its body); OPTIONS of a known path is -3. */
static void
route_request(req *r)
{
    bool path_known = false;
    const char *m = strcmp(r->method, "HEAD") == 0 ? "GET" : r->method;
    if (strcmp(r->path, "*") == 0 && strcmp(r->method, "OPTIONS") == 0) {
        r->route = -3; /* OPTIONS *: the server as a whole (RFC 9110 9.3.7) */
        return;
    }
    for (int i = 0; i < g_route_count; i++) {
        if (match(g_routes[i].pattern, r->path, NULL)) {
            path_known = true;
            if (strcmp(g_routes[i].method, m) == 0) {
                match(g_routes[i].pattern, r->path, r->args);
                r->route = i;
                return;
            }
        }
    }
    r->route = !path_known ? -1 : strcmp(r->method, "OPTIONS") == 0 ? -3 : -2;
}

/* The Allow header of a known path: its routes' methods, HEAD beside GET,
 * and OPTIONS. */
static void
add_allow(req *r, char allow[128])
{
    allow[0] = '\0';
    if (strcmp(r->path, "*") == 0) {
        snprintf(allow, 128, "GET, HEAD, POST, PATCH, DELETE, OPTIONS");
        http_add_header(r, "Allow", allow);
        return;
    }
    for (int i = 0; i < g_route_count; i++) {
        if (match(g_routes[i].pattern, r->path, NULL)) {
            bool get = strcmp(g_routes[i].method, "GET") == 0;
            snprintf(allow + strlen(allow), 128 - strlen(allow), "%s%s",
                     g_routes[i].method, get ? ", HEAD, " : ", ");
        }
    }
    strncat(allow, "OPTIONS", 128 - strlen(allow) - 1);
    http_add_header(r, "Allow", allow);
}

/* ---- accessors ---- */

const char *
http_method(const req *r)
{
    return r->method;
}

const char *
http_path_arg(const req *r, int i)
{
    return (i >= 0 && i < MAX_ARGS) ? r->args[i] : "";
}

const char *
http_query(const req *r, const char *name)
{
    return MHD_lookup_connection_value(r->conn, MHD_GET_ARGUMENT_KIND, name);
}

const char *
http_header(const req *r, const char *name)
{
    return MHD_lookup_connection_value(r->conn, MHD_HEADER_KIND, name);
}

const char *
http_body(const req *r, size_t *len)
{
    *len = r->len;
    return r->body ? r->body : "";
}

const char *
http_request_id(const req *r)
{
    return r->request_id;
}

double
http_deadline(const req *r)
{
    return r->deadline;
}

#define MAX_QUERY 32 /* parameters compared for repeats (no endpoint takes 10) */

struct qcheck {
    const char *const *allowed;
    const char *bad;
    const char *repeated;
    const char *bare; /* a known parameter without '=' (?limit): not the same as absent */
    const char *seen[MAX_QUERY];
    int nseen;
};

static enum MHD_Result
query_iter(void *cls, enum MHD_ValueKind kind, const char *key, const char *value)
{
    (void)kind;
    struct qcheck *q = cls;
    for (int i = 0; i < q->nseen; i++) {
        if (strcmp(q->seen[i], key) == 0) {
            q->repeated = key; /* libmicrohttpd would give the first one */
            return MHD_NO;
        }
    }
    if (q->nseen < MAX_QUERY) {
        q->seen[q->nseen++] = key;
    }
    for (const char *const *a = q->allowed; *a; a++) {
        if (strcmp(*a, key) == 0) {
            if (!value && !q->bare) {
                q->bare = key;
            }
            return MHD_YES;
        }
    }
    q->bad = key;
    return MHD_NO;
}

int
http_check_query(req *r, const char *const *allowed)
{
    struct qcheck q = {allowed, NULL, NULL, NULL, {NULL}, 0};
    MHD_get_connection_values(r->conn, MHD_GET_ARGUMENT_KIND, query_iter, &q);
    if (q.repeated) {
        http_error(r, 400, "bad_parameter", q.repeated,
                   "query parameter '%.64s' is given more than once; give it once", q.repeated);
        return -1;
    }
    if (q.bad) {
        char list[256] = "";
        for (const char *const *a = allowed; *a; a++) {
            strncat(list, *a, sizeof list - strlen(list) - 3);
            if (a[1]) {
                strncat(list, ", ", sizeof list - strlen(list) - 1);
            }
        }
        http_error(r, 400, "unknown_parameter", q.bad,
                   "unknown query parameter '%.64s'; this endpoint takes: %s", q.bad,
                   allowed[0] ? list : "none");
        return -1;
    }
    if (q.bare) {
        http_error(r, 400, "bad_parameter", q.bare,
                   "query parameter '%.64s' has no value; write %.64s=VALUE (or leave it out for its default)",
                   q.bare, q.bare);
        return -1;
    }
    return 0;
}

bool
http_accepts(const req *r, const char *type)
{
    return codec_accept_prefers(http_header(r, "Accept"), type);
}

void
http_content_type(const req *r, char *out, size_t outlen)
{
    const char *ct = http_header(r, "Content-Type");
    size_t i = 0;
    if (ct) {
        while (*ct == ' ') {
            ct++;
        }
        for (; ct[i] && ct[i] != ';' && ct[i] != ' ' && i + 1 < outlen; i++) {
            out[i] = (char)tolower((unsigned char)ct[i]);
        }
    }
    out[i] = '\0';
}

/* application/json, or a JSON-based type such as application/merge-patch+json
 * (RFC 6839's +json suffix) */
static bool
json_media_type(const char *ct)
{
    size_t n = strlen(ct);
    return strcmp(ct, "application/json") == 0 ||
           (strncmp(ct, "application/", 12) == 0 && n > 17 && strcmp(ct + n - 5, "+json") == 0);
}

bool
http_json_body_ok(req *r)
{
    char ct[128];
    http_content_type(r, ct, sizeof ct);
    if (ct[0] && !json_media_type(ct) && strcmp(ct, "application/x-www-form-urlencoded") != 0 &&
        strcmp(ct, "text/plain") != 0) {
        http_error(r, 415, "unsupported_media_type", "Content-Type",
                   "this endpoint takes a JSON body (application/json), not %.64s", ct);
        return false;
    }
    return true;
}

void
http_set_state(req *r, void *state, void (*free_fn)(void *))
{
    r->state = state;
    r->state_free = free_fn;
}

void *
http_state(const req *r)
{
    return r->state;
}

/* ---- replies ---- */

void
http_add_header(req *r, const char *name, const char *value)
{
    if (r->nheaders < MAX_HEADERS) {
        snprintf(r->hname[r->nheaders], sizeof r->hname[0], "%s", name);
        snprintf(r->hval[r->nheaders], sizeof r->hval[0], "%s", value);
        r->nheaders++;
    }
}

/* Bytes of large answers (from ANSWER_COUNTED on) from their reply until
 * libmicrohttpd has sent them, over all requests, against
 * max_answers_bytes: readers that never read could otherwise hold any
 * number of 66 MB eigenvector answers. */
#define ANSWER_COUNTED ((size_t)1 << 20)
static atomic_size_t g_answer_bytes;

void
http_reply(req *r, int status, const char *type, char *body, size_t len)
{
    if (r->replied) {
        log_msg(LOG_ERROR, "request %s: second reply (%d) ignored", r->request_id, status);
        free(body);
        return;
    }
    if (len >= ANSWER_COUNTED) {
        size_t now = atomic_fetch_add(&g_answer_bytes, len) + len;
        if (now - len > 0 && now > g_cfg.max_answers_bytes) { /* one answer alone always goes */
            atomic_fetch_sub(&g_answer_bytes, len);
            free(body);
            log_msg(LOG_WARN, "request %s: a %zu-byte answer refused: answers being sent hold %zu MiB "
                              "(max_answers_mb = %zu)", r->request_id, len, (now - len) >> 20,
                    g_cfg.max_answers_bytes >> 20);
            http_error(r, 503, "overloaded", "",
                       "large answers being sent to other clients hold max_answers_mb = %zu MiB; retry "
                       "shortly",
                       g_cfg.max_answers_bytes >> 20);
            return;
        }
        r->held = len;
    }
    r->replied = true;
    r->status = status;
    r->rbody = body;
    r->rlen = len;
    snprintf(r->rtype, sizeof r->rtype, "%s", type ? type : "application/json");
}

void
http_reply_json(req *r, int status, json_t *j)
{
    size_t len = 0;
    char *s = j ? codec_dump(j, &len) : NULL;
    json_decref(j);
    if (!s) {
        log_msg(LOG_ERROR, "request %s: cannot encode the JSON reply", r->request_id);
        apierr e;
        apierr_set(&e, 500, "internal_error", "", "internal error: the reply could not be encoded");
        json_t *env = errors_envelope(&e, r->request_id);
        s = codec_dump(env, &len);
        json_decref(env);
        status = 500;
    }
    http_reply(r, status, "application/json", s, len);
}

void
http_reply_err(req *r, const apierr *e)
{
    if (e->retry_after > 0) {
        char v[16];
        snprintf(v, sizeof v, "%d", e->retry_after);
        http_add_header(r, "Retry-After", v);
    }
    if (e->status == 401) {
        http_add_header(r, "WWW-Authenticate", "Bearer realm=\"specl2d\"");
    }
    http_reply_json(r, e->status, errors_envelope(e, r->request_id));
}

void
http_error(req *r, int status, const char *code, const char *where, const char *fmt, ...)
{
    apierr e;
    apierr_set(&e, status, code, where, "%s", "");
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(e.message, sizeof e.message, fmt, ap);
    va_end(ap);
    http_reply_err(r, &e);
}

static enum MHD_Result
queue_reply(req *r)
{
    if (!r->replied) {
        log_msg(LOG_ERROR, "request %s %s %s: handler gave no reply", r->request_id, r->method,
                r->path);
        http_error(r, 500, "internal_error", "", "internal error: no reply was produced");
    }
    struct MHD_Response *resp =
        MHD_create_response_from_buffer(r->rlen, r->rbody, MHD_RESPMEM_MUST_FREE);
    if (!resp) {
        free(r->rbody);
        r->rbody = NULL;
        return MHD_NO;
    }
    r->rbody = NULL; /* MHD frees it */
    if (r->status != 204) {
        MHD_add_response_header(resp, "Content-Type", r->rtype);
    }
    MHD_add_response_header(resp, "X-Request-Id", r->request_id);
    /* answers depend on the Accept header (JSON, CSV, raw doubles) and on
     * the database, which changes: no cache may keep or mix them */
    MHD_add_response_header(resp, "Vary", "Accept");
    MHD_add_response_header(resp, "Cache-Control", "no-store");
    if (r->close) {
        MHD_add_response_header(resp, "Connection", "close");
    }
    for (int i = 0; i < r->nheaders; i++) {
        MHD_add_response_header(resp, r->hname[i], r->hval[i]);
    }
    enum MHD_Result ret = MHD_queue_response(r->conn, (unsigned)r->status, resp);
    MHD_destroy_response(resp);
    r->queued = true;
    double dt = now_s() - r->t0;
    metrics_request(r->route, r->status, dt);
    int level = r->status >= 500 ? LOG_ERROR : r->status >= 400 ? LOG_INFO : LOG_DEBUG;
    log_msg(level, "%s %s %s -> %d (%.3f ms)", r->request_id, r->method, r->path, r->status,
            1e3 * dt);
    return ret;
}

/* ---- deferred work ---- */

static void
suspend_cb(void *arg)
{
    req *r = arg;
    r->pending = true;
    MHD_suspend_connection(r->conn);
}

static void
run_deferred(task *t, bool canceled)
{
    req *r = t->arg;
    if (canceled) {
        if (pool_stopping()) {
            http_error(r, 503, "shutting_down", "", "the server is stopping; retry shortly");
        } else {
            http_error(r, 504, "deadline_exceeded", "",
                       "the request waited in the queue past its deadline of %g s; retry later",
                       g_cfg.request_timeout_s);
        }
    } else {
        r->deferred(r, false);
    }
    if (!r->replied) {
        http_error(r, 500, "internal_error", "", "internal error: no reply was produced");
    }
    r->resumed = true;
    MHD_resume_connection(r->conn); /* r belongs to MHD again from here */
}

int
http_try_defer(req *r, void (*fn)(req *, bool))
{
    r->deferred = fn;
    r->t.fn = run_deferred;
    r->t.arg = r;
    r->t.deadline = r->deadline;
    return pool_submit(&r->t, suspend_cb, r);
}

void
http_defer(req *r, void (*fn)(req *, bool))
{
    if (http_try_defer(r, fn) != 0) {
        apierr e;
        if (pool_stopping()) {
            apierr_set(&e, 503, "shutting_down", "", "the server is stopping; retry shortly");
        } else {
            apierr_set(&e, 503, "overloaded", "",
                       "the work queue is full (%d requests); retry after the Retry-After delay",
                       g_cfg.queue_size);
        }
        http_reply_err(r, &e);
    }
}

int
http_progress(void *user, double fraction)
{
    (void)fraction;
    req *r = user;
    return (now_s() > r->deadline || pool_stopping()) ? 1 : 0;
}

/* ---- MHD callbacks ---- */

static bool
authorise(req *r)
{
    int need = g_routes[r->route].scope;
    if (need == SCOPE_READ && !g_cfg.auth_reads) {
        need = SCOPE_NONE;
    }
    if (need == SCOPE_NONE) {
        return true;
    }
    db *d = db_thread();
    if (!d) {
        http_error(r, 503, "unavailable", "", "the database cannot be opened; retry later");
        return false;
    }
    if (!tokens_any(d)) {
        return true; /* no token yet: the daemon is open (see README, Security) */
    }
    const char *h = http_header(r, "Authorization");
    if (!h || strncasecmp(h, "Bearer ", 7) != 0) {
        http_error(r, 401, "unauthorized", "Authorization",
                   "this endpoint needs 'Authorization: Bearer TOKEN' with a %s token "
                   "(create one with: specl2d token create --db FILE --scope %s)",
                   scope_name(need), scope_name(need));
        return false;
    }
    const char *tok = h + 7;
    while (*tok == ' ') {
        tok++;
    }
    int have = tokens_check(d, tok);
    if (have == SCOPE_NONE) {
        http_error(r, 401, "unauthorized", "Authorization", "the bearer token is not recognised");
        return false;
    }
    if (have < need) {
        http_error(r, 403, "forbidden", "Authorization",
                   "this endpoint needs a %s token; the one given has scope %s",
                   scope_name(need), scope_name(have));
        return false;
    }
    return true;
}

/* Bytes of request bodies held in memory (buffer capacities, grown as the
 * bytes arrive: at most twice what a request has sent, or its
 * Content-Length + 1), over all requests, against max_bodies_bytes. */
static atomic_size_t g_body_bytes;

static void
body_release(req *r)
{
    if (r->cap) {
        atomic_fetch_sub(&g_body_bytes, r->cap);
    }
    free(r->body);
    r->body = NULL;
    r->len = r->cap = 0;
}

/* reserve `more` bytes of body buffer; false when past the budget */
static bool
body_reserve(size_t more)
{
    size_t now = atomic_fetch_add(&g_body_bytes, more) + more;
    if (now > g_cfg.max_bodies_bytes) {
        atomic_fetch_sub(&g_body_bytes, more);
        return false;
    }
    return true;
}

static int
hexval(char c)
{
    return c >= '0' && c <= '9' ? c - '0'
         : c >= 'a' && c <= 'f' ? c - 'a' + 10
         : c >= 'A' && c <= 'F' ? c - 'A' + 10
                                : -1;
}

/* The request path from the raw URI (up to '?'), percent-decoded except
 * that %2F stays as it is: an encoded slash is part of a segment, never a
 * separator (libmicrohttpd decodes it, so /v1/shapes%2FID would route as
 * /v1/shapes/ID). %00 sets nul_in_path (libmicrohttpd's decoded path is a
 * C string cut at the NUL: DELETE /v1/shapes/ID%00junk deleted ID). */
static void
path_decode(req *r, const char *raw)
{
    size_t o = 0;
    /* the absolute form (GET http://host/v1/health, RFC 9112 3.2.2, which
     * a server must accept): the path is what follows the authority */
    if (strncasecmp(raw, "http://", 7) == 0 || strncasecmp(raw, "https://", 8) == 0) {
        const char *a = strstr(raw, "//") + 2;
        const char *slash = strpbrk(a, "/?");
        raw = slash && *slash == '/' ? slash : "/";
    }
    for (size_t i = 0; raw[i] && raw[i] != '?' && o + 1 < sizeof r->path; i++) {
        int hi, lo;
        if (raw[i] == '%' && (hi = hexval(raw[i + 1])) >= 0 && (lo = hexval(raw[i + 2])) >= 0 &&
            hi * 16 + lo != '/') {
            if (hi == 0 && lo == 0) {
                r->nul_in_path = true;
            }
            r->path[o++] = (char)(hi * 16 + lo);
            i += 2;
        } else {
            r->path[o++] = raw[i];
        }
    }
    r->path[o] = '\0';
}

/* Called by libmicrohttpd with the raw URI, before it decodes it: the req
 * is made here so that the path is routed from the raw bytes. */
/* Requests between on_uri and on_completed (answers not yet sent), for
 * the drain at http_stop */
static atomic_int g_inflight;

static void *
on_uri(void *cls, const char *uri, struct MHD_Connection *conn)
{
    (void)cls;
    req *r = calloc(1, sizeof *r);
    if (r) {
        atomic_fetch_add(&g_inflight, 1);
        r->conn = conn;
        path_decode(r, uri);
    }
    return r;
}

typedef struct query_check {
    const char *nul; /* a parameter holding %00 */
} query_check;

static enum MHD_Result
nul_iter(void *cls, enum MHD_ValueKind kind, const char *key, size_t key_size, const char *value,
         size_t value_size)
{
    (void)kind;
    query_check *qc = cls;
    if (strlen(key) != key_size || (value && strlen(value) != value_size)) {
        qc->nul = key;
        return MHD_NO;
    }
    return MHD_YES;
}

/* A query parameter holding %00: libmicrohttpd's value is a C string cut at
 * it (?name=%00x stored an empty name). true when answered 400. */
static bool
query_nul(req *r)
{
    query_check qc = {NULL};
    MHD_get_connection_values_n(r->conn, MHD_GET_ARGUMENT_KIND, nul_iter, &qc);
    if (qc.nul) {
        http_error(r, 400, "bad_parameter", qc.nul,
                   "query parameter '%.64s' holds %%00 (a NUL byte); no parameter takes one", qc.nul);
        return true;
    }
    return false;
}

/* Content-Length headers: their count, and whether they differ */
typedef struct cl_check {
    int count;
    const char *first;
    bool differ;
} cl_check;

static enum MHD_Result
cl_iter(void *cls, enum MHD_ValueKind kind, const char *key, const char *value)
{
    (void)kind;
    cl_check *c = cls;
    if (strcasecmp(key, "Content-Length") == 0) {
        if (c->count++ == 0) {
            c->first = value;
        } else if (!value || !c->first || strcmp(value, c->first) != 0) {
            c->differ = true;
        }
    }
    return MHD_YES;
}

/* Framing that another reader of the same bytes (a proxy in front) could
 * split into requests differently, refused and the connection closed
 * (RFC 9112 6.1, 6.3): two Content-Lengths that differ, Content-Length
 * beside Transfer-Encoding, a Transfer-Encoding other than chunked; and an
 * HTTP/1.1 request without Host (RFC 9112 3.2). true when answered. */
static bool
framing_refused(req *r, const char *version)
{
    cl_check c = {0, NULL, false};
    MHD_get_connection_values(r->conn, MHD_HEADER_KIND, cl_iter, &c);
    const char *te = MHD_lookup_connection_value(r->conn, MHD_HEADER_KIND, "Transfer-Encoding");
    if (c.differ) {
        http_error(r, 400, "bad_request", "Content-Length",
                   "the request has %d Content-Length headers that differ; send one", c.count);
    } else if (te && c.count > 0) {
        http_error(r, 400, "bad_request", "Transfer-Encoding",
                   "the request has both Content-Length and Transfer-Encoding; send one of them");
    } else if (te && strcasecmp(te, "chunked") != 0) {
        http_error(r, 501, "not_implemented", "Transfer-Encoding",
                   "Transfer-Encoding '%.64s' is not supported; send the body with Content-Length or "
                   "Transfer-Encoding: chunked (a gzip-compressed mesh is taken as the body itself)",
                   te);
    } else if (version && strcmp(version, "HTTP/1.1") == 0 &&
               !MHD_lookup_connection_value(r->conn, MHD_HEADER_KIND, "Host")) {
        http_error(r, 400, "bad_request", "Host", "an HTTP/1.1 request needs a Host header");
    } else {
        return false;
    }
    r->close = true;
    return true;
}

static void
reply_too_big(req *r)
{
    http_error(r, 413, "payload_too_large", "body",
               "the request body is over max_body_bytes = %zu bytes", g_cfg.max_body_bytes);
}

/* The answers that need no body byte, given at the first call (headers in):
 * an unknown path (404) or method (405), a missing or insufficient token
 * (401/403), a declared body over max_body_bytes (413). Answering before
 * the body means no "100 Continue" and no upload: a client without a token
 * hears 401 before it sends 256 MB (a request that declares no body is
 * queued at the final call, see on_request, and may hear "100 Continue"
 * first when it asked for one). true when answered. */
static bool
answer_before_body(req *r)
{
    if (r->nul_in_path) {
        http_error(r, 400, "bad_request", "path",
                   "the path holds %%00 (a NUL byte), which no URL of this API has; "
                   "percent-encode ids and names correctly");
        return true;
    }
    if (r->route == -1) {
        http_error(r, 404, "not_found", r->path, "no such endpoint: %s %.200s (see schema/openapi.yaml)",
                   r->method, r->path);
        return true;
    }
    char allow[128];
    if (r->route == -3) {
        add_allow(r, allow); /* OPTIONS: open, like the 405 that says the same */
        http_reply(r, 204, NULL, NULL, 0);
        return true;
    }
    if (r->route == -2) {
        add_allow(r, allow);
        http_error(r, 405, "method_not_allowed", r->method, "%s is not allowed on %.200s; use %s",
                   r->method, r->path, allow);
        return true;
    }
    if (!authorise(r) || query_nul(r)) {
        return true;
    }
    if (g_routes[r->route].headers && g_routes[r->route].headers(r)) {
        return true; /* a query parameter or Content-Type the body would not change */
    }
    if (r->too_big) {
        reply_too_big(r);
        return true;
    }
    return false;
}

/* The final call (the body is in), or a body found past a limit while it
 * is read: 413, 503, or the route's handler. */
static void
dispatch(req *r)
{
    if (r->too_big) {
        reply_too_big(r);
        return;
    }
    if (r->busy) {
        apierr e;
        apierr_set(&e, 503, "overloaded", "body",
                   "the server is receiving other large bodies (max_bodies_mb = %zu in memory at once); "
                   "retry later",
                   g_cfg.max_bodies_bytes >> 20);
        http_reply_err(r, &e);
        return;
    }
    g_routes[r->route].fn(r);
}

/* A client's X-Request-Id is used as the request's id when it is 1-64
 * characters of [A-Za-z0-9._:-] (what tracing headers hold); else specl2d
 * makes one. */
static bool
client_request_id_ok(const char *id)
{
    if (!id || !*id) {
        return false;
    }
    size_t n = 0;
    for (; id[n]; n++) {
        unsigned char c = (unsigned char)id[n];
        if (n >= 64 || !(isalnum(c) || c == '.' || c == '_' || c == ':' || c == '-')) {
            return false;
        }
    }
    return true;
}

static enum MHD_Result
on_request(void *cls, struct MHD_Connection *conn, const char *url, const char *method,
           const char *version, const char *upload_data, size_t *upload_data_size,
           void **con_cls)
{
    (void)cls;
    (void)url; /* decoded by libmicrohttpd; r->path is ours (on_uri) */
    req *r = *con_cls;
    if (!r) {
        return MHD_NO; /* on_uri found no memory */
    }
    if (!r->started) {
        r->started = true;
        r->t0 = now_s();
        snprintf(r->method, sizeof r->method, "%s", method);
        uint64_t n = atomic_fetch_add(&g_req_counter, 1) + 1;
        const char *cid = MHD_lookup_connection_value(conn, MHD_HEADER_KIND, "X-Request-Id");
        if (client_request_id_ok(cid)) {
            snprintf(r->request_id, sizeof r->request_id, "%s", cid); /* a tracer's id, kept */
        } else {
            snprintf(r->request_id, sizeof r->request_id, "%08x%08llx", g_req_prefix,
                     (unsigned long long)n);
        }
        route_request(r);
        if (framing_refused(r, version)) {
            return queue_reply(r); /* at once, and closed: the body's end is not known */
        }
        const char *cl = MHD_lookup_connection_value(conn, MHD_HEADER_KIND, "Content-Length");
        unsigned long long clen = cl ? strtoull(cl, NULL, 10) : 0;
        r->too_big = clen > g_cfg.max_body_bytes;
        if (answer_before_body(r)) {
            /* Without a body, the answer waits for the final call: queued
             * at this one, libmicrohttpd closes the connection (it has not
             * seen the request end), and a pooled client reconnects after
             * each 404, 405, 401/403 or OPTIONS preflight. */
            if (clen == 0 && !MHD_lookup_connection_value(conn, MHD_HEADER_KIND, "Transfer-Encoding")) {
                r->early = true;
                return MHD_YES;
            }
            return queue_reply(r); /* without reading the body */
        }
        /* The budget is reserved as the bytes arrive, not for the declared
         * length: a connection that declares a body and sends nothing (or
         * stalls) holds only what it sent, until connection_timeout_s
         * closes it. (A declared body alone always fits: max_bodies_mb is
         * more than max_body_bytes, which answer_before_body checked.) */
        r->declared = (size_t)clen;
        return MHD_YES;
    }
    if (r->queued) {
        *upload_data_size = 0; /* already answered (413): drop the rest */
        return MHD_YES;
    }
    if (r->early) {
        *upload_data_size = 0; /* none was declared; MHD passes none */
        return queue_reply(r);
    }
    if (*upload_data_size > 0) {
        size_t n = *upload_data_size;
        *upload_data_size = 0;
        if (r->too_big) {
            /* Read and drop the rest, then answer 413 (answering in the
             * middle of an upload makes clients see a reset instead of the
             * answer); past 4x the limit, answer now and close. */
            r->dropped += n;
            if (r->dropped > 4 * g_cfg.max_body_bytes) {
                dispatch(r);
                return queue_reply(r);
            }
            return MHD_YES;
        }
        if (r->busy) {
            /* dropped, answered 503 at the end; a body that goes on past
             * max_body_bytes is answered now (and the connection closed) */
            r->dropped += n;
            if (r->dropped > g_cfg.max_body_bytes) {
                dispatch(r);
                return queue_reply(r);
            }
            return MHD_YES;
        }
        if (r->len + n > g_cfg.max_body_bytes) {
            r->too_big = true;
            r->dropped = r->len + n;
            body_release(r);
            return MHD_YES;
        }
        if (r->len + n + 1 > r->cap) {
            size_t cap = r->cap ? r->cap : 4096;
            while (cap < r->len + n + 1) {
                cap *= 2;
            }
            if (r->declared >= r->len + n && cap > r->declared + 1) {
                cap = r->declared + 1; /* all it can need (MHD stops at Content-Length) */
            }
            if (cap > g_cfg.max_body_bytes + 1) {
                /* a chunked body past max_body_bytes is refused above, so no
                 * more is needed: a body alone always fits max_bodies_mb */
                cap = g_cfg.max_body_bytes + 1;
            }
            if (!body_reserve(cap - r->cap)) {
                r->busy = true;
                r->dropped = r->len + n;
                body_release(r);
                return MHD_YES;
            }
            char *b = realloc(r->body, cap);
            if (!b) {
                atomic_fetch_sub(&g_body_bytes, cap - r->cap);
                r->busy = true; /* out of memory: the same answer */
                body_release(r);
                return MHD_YES;
            }
            r->body = b;
            r->cap = cap;
        }
        memcpy(r->body + r->len, upload_data, n);
        r->len += n;
        r->body[r->len] = '\0';
        return MHD_YES;
    }
    if (r->resumed) {
        return queue_reply(r);
    }
    /* the deadline starts when the request is in: a slow upload is bounded
     * by connection_timeout_s between its bytes, not by request_timeout_s */
    r->deadline = now_s() + g_cfg.request_timeout_s;
    dispatch(r);
    if (r->pending) {
        return MHD_YES; /* suspended; the worker replies and resumes */
    }
    return queue_reply(r);
}

static void
on_completed(void *cls, struct MHD_Connection *conn, void **con_cls,
             enum MHD_RequestTerminationCode toe)
{
    (void)cls;
    (void)conn;
    (void)toe;
    req *r = *con_cls;
    if (r) {
        if (r->state && r->state_free) {
            r->state_free(r->state);
        }
        body_release(r);
        if (r->held) {
            atomic_fetch_sub(&g_answer_bytes, r->held);
        }
        free(r->rbody);
        free(r);
        *con_cls = NULL;
        atomic_fetch_sub(&g_inflight, 1);
    }
}

static void
mhd_log(void *cls, const char *fmt, va_list ap)
{
    (void)cls;
    char text[512];
    vsnprintf(text, sizeof text, fmt, ap);
    size_t n = strlen(text);
    while (n > 0 && (text[n - 1] == '\n' || text[n - 1] == '\r')) {
        text[--n] = '\0';
    }
    /* at most one line a second: a flood of connections (each refused or
     * timed out with a message) must not flood the log */
    static pthread_mutex_t mu = PTHREAD_MUTEX_INITIALIZER;
    static double last;
    static unsigned long quiet;
    pthread_mutex_lock(&mu);
    double t = now_s();
    bool say = t - last >= 1.0;
    unsigned long q = quiet;
    if (say) {
        last = t;
        quiet = 0;
    } else {
        quiet++;
    }
    pthread_mutex_unlock(&mu);
    if (say && q > 0) {
        log_msg(LOG_WARN, "libmicrohttpd: %s (%lu earlier messages of the last second not logged)", text, q);
    } else if (say) {
        log_msg(LOG_WARN, "libmicrohttpd: %s", text);
    }
}

void
http_reply_page(req *r, db *d, sqlite3_stmt *st, long limit, int rowid_col,
                json_t *(*row)(sqlite3_stmt *st), const char *key, const char *what)
{
    json_t *arr = json_array();
    long n = 0;
    sqlite3_int64 last = 0;
    bool more = false;
    int rc;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
        if (n == limit) {
            more = true;
            break;
        }
        json_array_append_new(arr, row(st));
        last = sqlite3_column_int64(st, rowid_col);
        n++;
    }
    sqlite3_reset(st);
    if (rc != SQLITE_ROW && rc != SQLITE_DONE) {
        json_decref(arr);
        log_msg(LOG_ERROR, "listing %s: %s", what, db_errmsg(d));
        http_error(r, 500, "internal_error", "", "internal error reading the database");
        return;
    }
    json_t *j = json_pack("{s:o,s:I}", key, arr, "count", (json_int_t)n);
    if (more) {
        char c[32];
        snprintf(c, sizeof c, "%lld", (long long)last);
        json_object_set_new(j, "next_cursor", json_string(c));
    } else {
        json_object_set_new(j, "next_cursor", json_null());
    }
    http_reply_json(r, 200, j);
}

int
http_start(char *msg, size_t msglen)
{
    unsigned char rnd[4];
    if (RAND_bytes(rnd, sizeof rnd) == 1) {
        g_req_prefix = ((unsigned)rnd[0] << 24) | ((unsigned)rnd[1] << 16) |
                       ((unsigned)rnd[2] << 8) | rnd[3];
    }
    struct sockaddr_in sa;
    memset(&sa, 0, sizeof sa);
    sa.sin_family = AF_INET;
    sa.sin_port = htons((uint16_t)g_cfg.listen_port);
    if (inet_pton(AF_INET, g_cfg.listen_addr, &sa.sin_addr) != 1) {
        snprintf(msg, msglen, "listen address %s is not an IPv4 address", g_cfg.listen_addr);
        return -1;
    }
    unsigned flags = MHD_USE_AUTO_INTERNAL_THREAD | MHD_ALLOW_SUSPEND_RESUME | MHD_USE_ERROR_LOG;
    g_daemon = MHD_start_daemon(
        flags, (uint16_t)g_cfg.listen_port, NULL, NULL, on_request, NULL,
        MHD_OPTION_EXTERNAL_LOGGER, mhd_log, NULL,
        MHD_OPTION_SOCK_ADDR, (struct sockaddr *)&sa,
        MHD_OPTION_THREAD_POOL_SIZE, (unsigned)g_cfg.http_threads,
        MHD_OPTION_CONNECTION_TIMEOUT, (unsigned)g_cfg.connection_timeout_s,
        MHD_OPTION_CONNECTION_LIMIT, (unsigned)g_cfg.max_connections,
        MHD_OPTION_PER_IP_CONNECTION_LIMIT, (unsigned)g_cfg.max_connections_per_ip,
        MHD_OPTION_CONNECTION_MEMORY_LIMIT, (size_t)(128 * 1024),
        MHD_OPTION_NOTIFY_COMPLETED, on_completed, NULL,
        MHD_OPTION_URI_LOG_CALLBACK, on_uri, NULL,
        MHD_OPTION_END);
    if (!g_daemon) {
        snprintf(msg, msglen, "cannot listen on %s:%d (in use? permission?)", g_cfg.listen_addr,
                 g_cfg.listen_port);
        return -1;
    }
    const union MHD_DaemonInfo *info = MHD_get_daemon_info(g_daemon, MHD_DAEMON_INFO_BIND_PORT);
    g_port = info ? info->port : g_cfg.listen_port;
    return 0;
}

int
http_port(void)
{
    return g_port;
}

#define DRAIN_S 10

void
http_stop(void)
{
    if (!g_daemon) {
        return;
    }
    /* Stop accepting, let the pool answer or cancel what it holds (that
     * resumes every suspended connection), then stop MHD. */
    MHD_socket s = MHD_quiesce_daemon(g_daemon);
    if (s != MHD_INVALID_SOCKET) {
        close(s);
    }
    pool_stop();
    /* Then let the answers in flight be sent (a 66 MB eigen read was cut
     * with 'Empty reply'), for at most DRAIN_S; idle keep-alive
     * connections hold no request and do not wait. */
    int left = atomic_load(&g_inflight);
    if (left > 0) {
        log_msg(LOG_INFO, "stopping: waiting up to %d s for %d answer%s to be sent", DRAIN_S, left,
                left == 1 ? "" : "s");
    }
    for (int i = 0; i < DRAIN_S * 100 && atomic_load(&g_inflight) > 0; i++) {
        usleep(10000);
    }
    MHD_stop_daemon(g_daemon);
    g_daemon = NULL;
}
