/* server/specl2d.h: the daemon's internal types and prototypes (one header,
 * like beanstalkd's dat.h; each .c file is a namespace: config_, log_, db_,
 * http_, pool_, cache_, pipeline_, metrics_, errors_, codec_, tokens_).
 *
 * Thread model (details in http.c and pool.c):
 *  - MHD runs an internal polling thread pool (config http_threads). Those
 *    threads read the request, parse and validate it, look things up in
 *    SQLite and answer. They never run numerics.
 *  - Eigen-systems, distance searches, nearest-shape scans, maps and matrix
 *    jobs run in the worker pool (config workers). An HTTP request that
 *    needs numerics is suspended (MHD_ALLOW_SUSPEND_RESUME), queued, and
 *    resumed by the worker that answers it. A full queue answers 503.
 *  - Every thread has its own SQLite connection (db_thread()).
 */
#ifndef SPECL2D_H
#define SPECL2D_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include <jansson.h>
#include <sqlite3.h>

#include "sl2/sl2.h"

#define SPECL2D_VERSION SL2_VERSION_STRING

/* Version of the distance computation recorded in the distances table.
 * Bump it when a change in core or in pipeline.c changes the numbers, so
 * old cached values are no longer served. */
#define DISTANCE_VERSION 1

/* Version of the canonical mesh blob (pipeline_mesh_pack). */
#define MESH_BLOB_VERSION 1

/* ------------------------------------------------------------ config.c */

typedef struct config {
    char listen_addr[64];     /* dotted IPv4 address */
    int listen_port;          /* 0 = any free port */
    char db_path[4096];
    char port_file[4096];     /* "" = none */
    int http_threads;         /* MHD thread pool size */
    int workers;              /* numeric worker threads */
    int queue_size;           /* queued interactive tasks before 503 */
    int k_max;                /* eigenpairs computed per shape (beyond lambda_0) */
    bool lumped_mass;         /* FEM mass matrix */
    int max_n;                /* largest embedding dimension a request may ask */
    int max_results;          /* largest k of /v1/nearest */
    int max_job_shapes;       /* shapes in one matrix job */
    size_t max_body_bytes;    /* request body */
    size_t max_bodies_bytes;    /* request bodies held in memory at once */
    size_t max_answers_bytes;   /* large answers held in memory at once */
    size_t max_vertices;      /* vertices of an uploaded mesh */
    size_t max_faces;         /* triangles of an uploaded mesh */
    long max_queued_shapes;   /* shapes waiting for their eigen-system before 503 */
    double request_timeout_s; /* deadline of every request */
    int connection_timeout_s; /* idle connection timeout (MHD) */
    int max_connections;        /* accepted at once (libmicrohttpd) */
    int max_connections_per_ip; /* of them from one address */
    bool auth_reads;          /* reads need a token once one exists */
    size_t cache_bytes;       /* in-memory shape cache budget */
    bool cache_indexes;       /* POST /v1/distance keeps each shape's sign-search hierarchy */
    int distance_threads;     /* threads of one sl2_distance call */
    int job_threads;          /* pairs of one matrix job computed at once (0: one per CPU) */
    int nearest_bound_max_n;  /* nearest: exhaustive d_m bounds, m = 2, 4, .. up to this (0: none) */
    bool nearest_fold_bounds; /* nearest: the folded (sign-free) bounds first */
    int nearest_threads;      /* nearest: threads of the first folded level (0: one per CPU) */
    int fold_store_n;         /* n of the packed folds stored per shape (0: none) */
    int retry_after_s;        /* Retry-After of a 503 */
    int busy_timeout_ms;      /* SQLite busy timeout */
    int log_level;            /* LOG_ERROR .. LOG_DEBUG */
} config;

void config_defaults(config *c);
/* Set one key from its text value. 0 on success, -1 with msg filled. */
int config_set(config *c, const char *key, const char *value, char *msg, size_t msglen);
/* Read a `key = value` file (# comments). 0 on success, -1 with msg. */
int config_load_file(config *c, const char *path, char *msg, size_t msglen);
/* "127.0.0.1:8080" -> addr/port. 0 ok, -1 with msg. */
int config_parse_listen(config *c, const char *text, char *msg, size_t msglen);

extern config g_cfg; /* read-only after startup */

/* --------------------------------------------------------------- log.c */

enum { LOG_ERROR = 0, LOG_WARN = 1, LOG_INFO = 2, LOG_DEBUG = 3 };
void log_set_level(int level);
void log_msg(int level, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
int log_level_parse(const char *s); /* -1 if unknown */
double now_s(void);                 /* monotonic seconds */
double wall_s(void);                /* unix time, seconds */

/* ------------------------------------------------------------ errors.c */

/* An error on its way to the client. `code` is a static string. */
typedef struct apierr {
    int status;          /* HTTP status */
    const char *code;    /* stable snake_case identifier */
    char where[128];
    char message[768];
    int retry_after;     /* seconds, 0 = no header */
} apierr;

void apierr_set(apierr *e, int status, const char *code, const char *where, const char *fmt, ...)
    __attribute__((format(printf, 5, 6)));
/* A write that failed for the storage's state (locked, full, read-only,
 * I/O): 503 "unavailable" saying which, what = "the shape was not stored";
 * the caller records it (work_store_failed) for GET /v1/health. False for other errors (bugs: 500). */
bool apierr_storage(apierr *e, int rc, const char *what);
/* From a core error, through the one mapping table; SL2_ECANCELED is 504
 * deadline_exceeded, or 503 shutting_down after errors_server_stopping(). */
void apierr_from_sl2(apierr *e, const sl2_error *err);
void errors_server_stopping(void);
int errors_http_status(sl2_status s);
const char *errors_default_code(int http_status);
/* The envelope {"error":{"code","message","where","request_id"}} (new reference). */
json_t *errors_envelope(const apierr *e, const char *request_id);

/* ---------------------------------------------------------------- db.c */

typedef struct db db;

/* Before any connection: route SQLite's error log through log_msg, so
 * that a damaged database file (SQLITE_CORRUPT, SQLITE_NOTADB), which
 * SQLite reports there wherever it finds it, is logged once with what to
 * do and shown by db_damaged(). */
void db_log_init(void);
/* From now on (serving) a damaged database is reported; before, startup
 * reports what it cannot open itself. */
void db_log_arm(void);
/* True once SQLite found the database damaged; msg (len bytes) says so. */
bool db_damaged(char *msg, size_t len);
/* Open a connection: WAL, synchronous=FULL, foreign keys, busy timeout. */
db *db_open(const char *path, int busy_ms, char *msg, size_t msglen);
void db_close(db *d);
/* Apply schema/sql migrations above PRAGMA user_version. Returns the new
 * version, -1 with msg on failure, -2 when the database is of a newer
 * schema than this build knows (retrying cannot help). */
int db_migrate(db *d, char *msg, size_t msglen);
/* This thread's connection (opened on first use with g_cfg.db_path). NULL
 * if it cannot be opened (logged). Closed when the thread exits. */
db *db_thread(void);
sqlite3 *db_sqlite(db *d);
/* A cached prepared statement for `sql` (a string literal: cached by
 * address), reset and with bindings cleared. NULL on error (logged). */
sqlite3_stmt *db_stmt(db *d, const char *sql);
int db_exec(db *d, const char *sql); /* SQLITE_OK or the error (logged) */
int db_begin(db *d);                 /* BEGIN IMMEDIATE */
int db_commit(db *d);
void db_rollback(db *d);
const char *db_errmsg(db *d);

extern const char *const schema_migrations[];
extern const char *const schema_migration_names[];
extern const int schema_migration_count;

/* ------------------------------------------------------------ tokens.c */

enum { SCOPE_NONE = 0, SCOPE_READ = 1, SCOPE_WRITE = 2, SCOPE_ADMIN = 3 };
int scope_parse(const char *s); /* -1 if unknown */
const char *scope_name(int scope);
/* Create a token; writes it (NUL-terminated) to out (>= 80 bytes). 0 ok. */
int tokens_create(db *d, int scope, char *out, size_t outlen, char *msg, size_t msglen);
/* true when at least one token exists. */
bool tokens_any(db *d);
/* `specl2d token list`: "ID<TAB>SCOPE<TAB>CREATED" per token on out; the
 * count, or -1 (msg) */
int tokens_list(db *d, FILE *out, char *msg, size_t msglen);
/* `specl2d token revoke`: which is a token's id or the token itself; 0
 * revoked, 1 no such token or not an id (msg), -1 database error (msg).
 * Requests check the table each time: a revoked token stops working at
 * once, and with none left the daemon is open again. */
int tokens_revoke(db *d, const char *which, char *msg, size_t msglen);
/* Scope of the bearer token `token` (the text after "Bearer "), SCOPE_NONE
 * if unknown. Compared by hash in constant time. */
int tokens_check(db *d, const char *token);

/* -------------------------------------------------------------- pool.c */

typedef struct task task;
/* Run a task. `canceled` is true when the pool is stopping or the task's
 * deadline passed before it started: answer quickly without numerics. */
typedef void (*task_fn)(task *t, bool canceled);
struct task {
    task_fn fn;
    void *arg;
    double deadline; /* now_s() seconds; 0 = none */
    task *next;      /* pool-private */
};
/* Background work an idle worker may claim (queued eigen-systems, jobs).
 * Returns true if it did something. */
typedef bool (*background_fn)(void);

int pool_start(int workers, int queue_size, background_fn bg);
/* Queue t. `before` (may be NULL) runs under the pool lock once the task is
 * accepted and before any worker can see it (used to suspend the
 * connection). 0 queued, -1 queue full or stopping. */
int pool_submit(task *t, void (*before)(void *), void *before_arg);
void pool_kick(void);            /* background work is available */
size_t pool_queue_depth(void);   /* interactive tasks waiting */
int pool_active(void);           /* tasks running */
bool pool_stopping(void);
void pool_stop(void);            /* cancel what waits, join the workers */
/* Max background tasks at once (keeps a worker free for requests). */
int pool_background_limit(void);

/* -------------------------------------------------------------- codec.c */

/* Parse a JSON object body (JSON_REJECT_DUPLICATES); every key must be in
 * `allowed` (NULL-terminated). NULL with a 400 in e on failure. */
json_t *codec_parse_object(const char *body, size_t len, const char *const *allowed, apierr *e);
/* Integer member in [lo, hi], or def when absent. 0 ok, -1 with a 400. */
int codec_int(json_t *o, const char *key, long def, long lo, long hi, long *out, apierr *e);
/* Number member in [lo, hi] (lo_open: lo excluded), def when absent or
 * null; 0 ok, -1 with a 400. */
int codec_real(json_t *o, const char *key, double def, double lo, bool lo_open, double hi,
               double *out, apierr *e);
/* String member (borrowed), def when absent; -1 with a 400 if not a string. */
int codec_str(json_t *o, const char *key, const char *def, const char **out, apierr *e);
/* Parse a decimal query parameter in [lo, hi]; def when s is NULL. */
int codec_param_int(const char *name, const char *s, long def, long lo, long hi, long *out,
                    apierr *e);
/* query parameter s ("true" or "false"; NULL: def) into *out; 0, or -1 with e set */
int codec_param_bool(const char *name, const char *s, bool def, bool *out, apierr *e);
char *codec_dump(json_t *j, size_t *len); /* compact, 17 digits; malloc'd */
json_t *codec_doubles(const double *v, size_t n);
bool codec_is_hex_id(const char *s); /* 64 lowercase hex digits */
/* Content negotiation between an endpoint's JSON default and one other
 * media type (RFC 9110, 12.5.1): each takes the q of its most specific
 * matching range (its own, its major type's wildcard, the any-type
 * wildcard; none: not acceptable), and `type` is chosen when its q is
 * above 0 and above JSON's; a tie is JSON's. So "text/csv" and the text
 * wildcard alone are CSV, as is "any-type wildcard, application/json;
 * q=0.5"; "text/csv;q=0, application/json", "text/csv, application/json"
 * (axios sends "application/json, text/plain" and the any-type
 * wildcard), the application wildcard alone and the any-type one alone
 * (a browser's, curl's) are JSON. Quoted parameter values are skipped; a
 * q that is not a qvalue counts as 1. NULL accept: false. */
bool codec_accept_prefers(const char *accept, const char *type);

/* ----------------------------------------------------------- pipeline.c */

/* The only place the core stages are chained. */

/* Hex SHA-256 (65 bytes with NUL) of the canonical mesh: vertex count,
 * face count, compact positions (LE doubles), faces (LE int32). */
void pipeline_mesh_id(const sl2_mesh *m, char out[65]);
/* Canonical mesh blob: input vertices and triangles (input numbering), so
 * that sl2_mesh_from_arrays rebuilds the same compact numbering. */
int pipeline_mesh_pack(const sl2_mesh *m, void **data, size_t *size);
sl2_status pipeline_mesh_unpack(const void *data, size_t size, sl2_mesh **out, sl2_error *err);
/* Mesh reader options from the configuration. */
void pipeline_mesh_opts(sl2_mesh_opts *o);
/* A reader's error for a mesh sent over HTTP: the advice names the query
 * parameter largest_component=true, not the CLI's --largest-component. */
void pipeline_mesh_advice(sl2_error *err);
/* Eigen-system k actually used for a mesh of nv vertices: min(k_max, nv-2). */
int pipeline_k_for(size_t nv);
/* 0 when the shape id supports n; -1 with a 400 in e (at where, naming the
 * shape, what it holds and "use n <= N" followed by advice) when it holds
 * fewer eigenfunctions; -2 with a 500 on a database error. */
int shape_check_n(db *d, const char *id, const char *where, long n, const char *advice, apierr *e);
/* Compute the eigen-system and pack the spectrum blob (free()).
 * progress may be NULL. */
sl2_status pipeline_eigen(const sl2_mesh *m, sl2_progress_fn progress, void *user, void **blob,
                          size_t *blob_size, sl2_eigen **eigen_out, double *solve_s,
                          sl2_error *err);

/* ------------------------------------------------------------- cache.c */

/* A loaded shape: mesh + eigen-system + embeddings by dimension, shared
 * by reference count among threads (the only refcounted object). */
typedef struct bundle bundle;

/* Get the bundle of a ready shape (from memory or SQLite). 0 ok; -1 with
 * 404 (unknown), 409 (not ready / failed) or 500 in e. */
int cache_get(db *d, const char *id, bundle **out, apierr *e);
void bundle_unref(bundle *b);
void bundle_ref(bundle *b); /* another reference to a bundle already held */
const sl2_mesh *bundle_mesh(const bundle *b);
const sl2_eigen *bundle_eigen(const bundle *b);
/* Embedding of dimension n (built once, then shared). NULL with err. */
const sl2_embed *bundle_embed(bundle *b, int n, sl2_error *err);
/* The fold of dimension n (sign-free bounds; built once, then shared). */
const sl2_fold *bundle_fold(bundle *b, int n, sl2_error *err);
/* The sign-search hierarchy of the embedding of dimension n for bands of
 * n0 (sl2_index; built once, then shared by any number of searches,
 * counted in the cache at its full size). NULL when it cannot be built or
 * the bundle holds its 4 already: the search then builds its own. */
const sl2_index *bundle_index(bundle *b, int n, int n0);
/* A new reference to a cached bundle whose fold of dimension n is built,
 * else NULL (never loads). */
bundle *cache_peek_fold(const char *id, int n);
void cache_forget(const char *id); /* after DELETE */
/* cache_forget() calls so far (one per DELETE): a cheap "was anything
 * deleted since" without the database */
unsigned long cache_forget_count(void);
/* A bundle that is not in the cache (a query mesh): takes m and e; refs = 1. */
bundle *bundle_new(const char *id, sl2_mesh *m, sl2_eigen *e);
void cache_stats(size_t *entries, size_t *bytes);
void cache_clear(void);

/* ------------------------------------------------------------- folds.c */

/* Packed folds beside the eigen-systems (schema/sql/005_folds.sql): what
 * the first FOLD_STORED_LEVELS levels of SL2_FOLD_LEVELS read, so that
 * /v1/nearest bounds a candidate that is not in the shape cache without
 * loading it (the same bound bits as its full fold). */
#define FOLD_STORED_LEVELS 2
/* Fold the eigen-system at min(n, its k) dimensions and pack it (blob:
 * free()); *n_out the dimensions used. */
sl2_status folds_pack(const sl2_mesh *m, const sl2_eigen *e, int n, void **blob, size_t *size,
                      int *n_out, sl2_error *err);
/* Store a packed fold of shape id (replacing any at n). SQLite's code. */
int folds_insert(db *d, const char *id, int n, const void *blob, size_t size);
/* The stored fold of shape id at n: 1 found (*out new), 0 none usable (a
 * damaged row is logged and deleted; the background pass folds it again). */
int folds_load(db *d, const char *id, int n, sl2_fold **out);
/* Background: fold one ready shape that has no stored fold at
 * fold_store_n; false when there is none left. */
bool folds_backfill_one(db *d);
/* Shapes with a usable stored fold at fold_store_n (-1: the database failed). */
long folds_stored(db *d);
/* A shape may need folding again (its fold was damaged or not stored). */
void folds_backfill_kick(void);

/* ----------------------------------------------------------- metrics.c */

void metrics_request(int route, int status, double seconds);
void metrics_distance_cache(bool hit);
void metrics_index_cache(bool hit);
void metrics_shape_cache(bool hit);
void metrics_eigen_done(bool ok, double seconds);
/* Prometheus text exposition (malloc'd). */
char *metrics_render(db *d, size_t *len);

/* -------------------------------------------------------------- http.c */

typedef struct req req;
typedef void (*handler_fn)(req *r);

/* route table entry (routes are listed in http.c) */
typedef struct route {
    const char *method;
    const char *pattern;  /* segments, "*" matches one id segment */
    handler_fn fn;
    int scope;            /* needed once a token exists (SCOPE_READ: only with auth_reads) */
    /* a route with a body: its checks that need only the headers (query
     * parameters, Content-Type), run at the first call, before the body is
     * read (and before "100 Continue"); true when it answered. The handler
     * relies on them (it runs only when they passed). NULL: the handler
     * checks its query itself. */
    bool (*headers)(req *r);
} route;

extern const route g_routes[];
extern const int g_route_count;

int http_start(char *msg, size_t msglen); /* binds; writes the port file */
int http_port(void);
void http_stop(void);

/* request accessors (HTTP thread or the worker that owns the request) */
const char *http_method(const req *r);
const char *http_path_arg(const req *r, int i); /* i-th "*" of the pattern */
const char *http_query(const req *r, const char *name);
const char *http_header(const req *r, const char *name);
const char *http_body(const req *r, size_t *len);
const char *http_request_id(const req *r);
double http_deadline(const req *r);
/* Reject query parameters not listed (NULL-terminated). 0 ok, -1 replied. */
int http_check_query(req *r, const char *const *allowed);
/* codec_accept_prefers on the request's Accept header */
bool http_accepts(const req *r, const char *type);
/* Content-Type of the body, without parameters, lowercase ("" if none). */
void http_content_type(const req *r, char *out, size_t outlen);
/* True for a JSON body (application/json or a +json type such as
 * application/merge-patch+json), an untyped one, or one typed as a form or
 * text/plain (curl -d sends a form type; its bytes are parsed as JSON);
 * otherwise answers 415 and returns false. */
bool http_json_body_ok(req *r);

/* per-request state of a handler (freed with free_fn when the request ends) */
void http_set_state(req *r, void *state, void (*free_fn)(void *));
void *http_state(const req *r);

/* replies (exactly one per request) */
void http_reply(req *r, int status, const char *type, char *body, size_t len); /* takes body */
void http_reply_json(req *r, int status, json_t *j);                          /* steals j */
/* A list endpoint's page: step st (bound to fetch limit + 1 rows) into
 * {key: [row(st)...], "count", "next_cursor"}, the cursor being column
 * rowid_col of the last row answered when there are more; what names the
 * list in the log on a database error (500). */
void http_reply_page(req *r, db *d, sqlite3_stmt *st, long limit, int rowid_col,
                     json_t *(*row)(sqlite3_stmt *st), const char *key, const char *what);
void http_reply_err(req *r, const apierr *e);
void http_error(req *r, int status, const char *code, const char *where, const char *fmt, ...)
    __attribute__((format(printf, 5, 6)));
void http_add_header(req *r, const char *name, const char *value);

/* Run fn(r) in the worker pool; the connection is suspended meanwhile and
 * resumed when fn has replied. Replies 503 itself when the queue is full. */
void http_defer(req *r, void (*fn)(req *r, bool canceled));
/* The same, but when the queue is full (or the pool stopping) it returns -1
 * without replying, so the caller can do the work itself; 0 when queued. */
int http_try_defer(req *r, void (*fn)(req *r, bool canceled));
/* progress callback for core calls made on behalf of r: cancels when the
 * request deadline passes or the server stops. user = req*. */
int http_progress(void *user, double fraction);

/* ------------------------------------------------------------ routes_*.c */

void route_health(req *r);
void route_metrics(req *r);
void route_shapes_post(req *r);
bool route_shapes_post_headers(req *r);
void route_shapes_list(req *r);
void route_shape_get(req *r);
void route_shape_patch(req *r);
bool route_shape_patch_headers(req *r);
void route_shape_delete(req *r);
void route_shape_eigen(req *r);
void route_shape_spectrum(req *r);
void route_distance(req *r);
bool route_distance_headers(req *r);
void route_nearest(req *r);
bool route_nearest_headers(req *r);
void route_map(req *r);
bool route_map_headers(req *r);
void route_jobs_list(req *r);
void route_jobs_post(req *r);
bool route_jobs_post_headers(req *r);
void route_job_get(req *r);
void route_job_delete(req *r);
void route_job_mds(req *r);        /* routes_retrieval.c */
void route_job_evaluation(req *r); /* routes_retrieval.c */
void route_sulci(req *r);          /* routes_surface.c */
bool route_sulci_headers(req *r);
void route_shape_export(req *r);   /* routes_surface.c: GET and POST */
bool route_shape_export_headers(req *r);

/* A matrix job's rate (estimate.c): seconds per computed pair as an
 * exponentially weighted mean with a memory of about JOB_RATE_PAIRS
 * pairs, so that the pairs of the current run (a faster build, a quieter
 * machine) take over from the history. rate < 0: none yet; n pairs took
 * secs in all. Returns the new rate (rate itself when n is 0). */
#define JOB_RATE_PAIRS 50
double job_rate_update(double rate, size_t n, double secs);

/* background work (work.c): claim one queued eigen-system or job */
bool work_background(void);
/* at startup: shapes left 'computing' and jobs left 'running' by a crash
 * go back to 'queued'. */
void work_recover(db *d);
/* ask a running job to stop (after DELETE /v1/jobs/{id} marked it canceled) */
void work_cancel_job(const char *id);
/* count shapes per status (for health/metrics); -1 on error */
int work_shape_counts(db *d, long counts[4]);
/* A write to the database failed (what: "storing shape ID", error: SQLite's
 * message): background work pauses a few seconds, and GET /v1/health says
 * so. */
void work_store_failed(const char *what, const char *error);
/* Answer a request whose write failed with SQLite code rc: 503 unavailable
 * "WHAT: why" (apierr_storage), recorded by work_store_failed, when the
 * storage's state caused it; else 500 with the internal message. */
void work_reply_write_failed(req *r, int rc, const char *what, const char *error, const char *internal);
/* True while writes are in trouble (paused after a failure, or a shape or
 * job waits to be put back to the queue): *error the last failure, *at its
 * wall time. */
bool work_storage_state(char *error, size_t len, double *at);

/* distance with the SQLite cache (routes_compute.c, used by jobs too).
 * On success fills res and *cached. */
typedef struct dist_req {
    const char *a, *b;
    int n, n0;
    sl2_search method;
} dist_req;
typedef struct dist_out {
    sl2_distance_result res;
    bool cached;
    double load_s, total_s;
} dist_out;
int compute_distance(db *d, const dist_req *q, sl2_progress_fn progress, void *user,
                     dist_out *out, apierr *e);
/* A run of distances that share their first shape (a matrix job's row)
 * holds that shape's sl2_index (and bundle) between calls: */
typedef struct held_index {
    char id[65];
    int n, n0;
    bundle *b;
    sl2_index *ix;
} held_index; /* zero-initialised: holds nothing */
/* compute_distance() with q->a's index kept in h (built when h holds
 * another); the same result bits */
int compute_distance_held(db *d, const dist_req *q, held_index *h, sl2_progress_fn progress,
                          void *user, dist_out *out, apierr *e);
void held_index_release(held_index *h);
/* the same between two bundles already loaded (no cache read); stores the
 * result in the cache when ids are given */
int compute_distance_bundles(db *d, bundle *ba, bundle *bb, const char *ida, const char *idb,
                             const dist_req *q, sl2_progress_fn progress, void *user,
                             dist_out *out, apierr *e);
const char *method_name(sl2_search m);
int method_parse(const char *s, sl2_search *m); /* -1 unknown */

#endif
