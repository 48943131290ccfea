/* server/metrics.c: counters for GET /metrics (Prometheus text format 0.0.4).
 *
 * specl2d_requests_total{route,method,status}   requests answered
 * specl2d_request_duration_seconds{route}       latency histogram
 * specl2d_queue_depth                           interactive tasks waiting
 * specl2d_background_queued{kind}               shapes / jobs waiting
 * specl2d_distance_cache_{hits,misses}_total    SQLite distance cache
 * specl2d_shape_cache_{hits,misses}_total       in-memory shape cache
 * specl2d_index_cache_{hits,misses}_total       sign-search hierarchies kept by it
 * specl2d_shapes{status}                        shapes stored
 * specl2d_folds_stored{n}                       shapes with a stored fold at fold_store_n
 * specl2d_eigen_{computed,failed}_total, specl2d_eigen_seconds_total
 * All counters are relaxed atomics: exact totals, no ordering promises.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "specl2d.h"

static const int statuses[] = {200, 201, 202, 204, 400, 401, 403, 404, 405,
                               409, 413, 415, 422, 500, 503, 504};
#define NSTATUS ((int)(sizeof statuses / sizeof statuses[0]))
#define NROUTES 32 /* >= g_route_count + 3 ("options", "method_not_allowed", "unmatched") */
static const double buckets[] = {0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05,
                                 0.1,    0.25,  0.5,    1,     2.5,  5,    10, 30};
#define NBUCKET ((int)(sizeof buckets / sizeof buckets[0]))

static atomic_ulong req_count[NROUTES][NSTATUS + 1]; /* last: other statuses */
static atomic_ulong lat_bucket[NROUTES][NBUCKET + 1];
static atomic_ulong lat_sum_ns[NROUTES];
static atomic_ulong dist_hits, dist_misses, shape_hits, shape_misses, index_hits, index_misses;
static atomic_ulong eigen_ok, eigen_failed, eigen_ms;

/* a route's slot; -3 (OPTIONS of a known path: 204), -2 (a known path,
 * another method: 405) and -1 (no such path: 404) have the last three */
static int
route_slot(int ri)
{
    if (ri == -3) {
        return NROUTES - 3;
    }
    if (ri == -2) {
        return NROUTES - 2;
    }
    if (ri < 0 || ri >= g_route_count || ri >= NROUTES - 3) {
        return NROUTES - 1;
    }
    return ri;
}

void
metrics_request(int ri, int status, double seconds)
{
    int r = route_slot(ri);
    int s = NSTATUS;
    for (int i = 0; i < NSTATUS; i++) {
        if (statuses[i] == status) {
            s = i;
            break;
        }
    }
    atomic_fetch_add_explicit(&req_count[r][s], 1, memory_order_relaxed);
    int b = NBUCKET;
    for (int i = 0; i < NBUCKET; i++) {
        if (seconds <= buckets[i]) {
            b = i;
            break;
        }
    }
    atomic_fetch_add_explicit(&lat_bucket[r][b], 1, memory_order_relaxed);
    atomic_fetch_add_explicit(&lat_sum_ns[r], (unsigned long)(seconds * 1e9),
                              memory_order_relaxed);
}

void
metrics_distance_cache(bool hit)
{
    atomic_fetch_add_explicit(hit ? &dist_hits : &dist_misses, 1, memory_order_relaxed);
}

void
metrics_index_cache(bool hit)
{
    atomic_fetch_add_explicit(hit ? &index_hits : &index_misses, 1, memory_order_relaxed);
}

void
metrics_shape_cache(bool hit)
{
    atomic_fetch_add_explicit(hit ? &shape_hits : &shape_misses, 1, memory_order_relaxed);
}

void
metrics_eigen_done(bool ok, double seconds)
{
    atomic_fetch_add_explicit(ok ? &eigen_ok : &eigen_failed, 1, memory_order_relaxed);
    atomic_fetch_add_explicit(&eigen_ms, (unsigned long)(seconds * 1e3), memory_order_relaxed);
}

typedef struct sbuf {
    char *s;
    size_t len, cap;
    bool oom;
} sbuf;

static void __attribute__((format(printf, 2, 3)))
put(sbuf *b, const char *fmt, ...)
{
    if (b->oom) {
        return;
    }
    for (;;) {
        va_list ap;
        va_start(ap, fmt);
        int n = vsnprintf(b->s + b->len, b->cap - b->len, fmt, ap);
        va_end(ap);
        if (n < 0) {
            b->oom = true;
            return;
        }
        if ((size_t)n < b->cap - b->len) {
            b->len += (size_t)n;
            return;
        }
        size_t cap = 2 * b->cap + (size_t)n;
        char *s = realloc(b->s, cap);
        if (!s) {
            b->oom = true;
            return;
        }
        b->s = s;
        b->cap = cap;
    }
}

static void
route_labels(int r, const char **pattern, const char **method)
{
    if (r < g_route_count && r < NROUTES - 3) {
        *pattern = g_routes[r].pattern;
        *method = g_routes[r].method;
    } else if (r == NROUTES - 3) {
        *pattern = "options"; /* OPTIONS of any known path */
        *method = "OPTIONS";
    } else if (r == NROUTES - 2) {
        *pattern = "method_not_allowed"; /* a known path asked with another method */
        *method = "any";
    } else {
        *pattern = "unmatched";
        *method = "any";
    }
}

char *
metrics_render(db *d, size_t *len)
{
    sbuf b = {malloc(16384), 0, 16384, false};
    if (!b.s) {
        return NULL;
    }
    b.s[0] = '\0';
    put(&b, "# HELP specl2d_requests_total Requests answered, by route, method and status.\n");
    put(&b, "# TYPE specl2d_requests_total counter\n");
    for (int r = 0; r < NROUTES; r++) {
        if (r >= g_route_count && r < NROUTES - 3) {
            continue;
        }
        const char *pat, *meth;
        route_labels(r, &pat, &meth);
        for (int s = 0; s <= NSTATUS; s++) {
            unsigned long c = atomic_load_explicit(&req_count[r][s], memory_order_relaxed);
            if (c) {
                if (s < NSTATUS) {
                    put(&b, "specl2d_requests_total{route=\"%s\",method=\"%s\",status=\"%d\"} %lu\n",
                        pat, meth, statuses[s], c);
                } else {
                    put(&b, "specl2d_requests_total{route=\"%s\",method=\"%s\",status=\"other\"} %lu\n",
                        pat, meth, c);
                }
            }
        }
    }
    put(&b, "# HELP specl2d_request_duration_seconds Time from the first byte to the queued reply.\n");
    put(&b, "# TYPE specl2d_request_duration_seconds histogram\n");
    for (int r = 0; r < NROUTES; r++) {
        if (r >= g_route_count && r < NROUTES - 3) {
            continue;
        }
        unsigned long tot = 0;
        for (int i = 0; i <= NBUCKET; i++) {
            tot += atomic_load_explicit(&lat_bucket[r][i], memory_order_relaxed);
        }
        if (!tot) {
            continue;
        }
        const char *pat, *meth;
        route_labels(r, &pat, &meth);
        unsigned long cum = 0;
        for (int i = 0; i < NBUCKET; i++) {
            cum += atomic_load_explicit(&lat_bucket[r][i], memory_order_relaxed);
            put(&b, "specl2d_request_duration_seconds_bucket{route=\"%s\",method=\"%s\",le=\"%g\"} %lu\n",
                pat, meth, buckets[i], cum);
        }
        put(&b, "specl2d_request_duration_seconds_bucket{route=\"%s\",method=\"%s\",le=\"+Inf\"} %lu\n",
            pat, meth, tot);
        put(&b, "specl2d_request_duration_seconds_sum{route=\"%s\",method=\"%s\"} %.9f\n", pat, meth,
            1e-9 * (double)atomic_load_explicit(&lat_sum_ns[r], memory_order_relaxed));
        put(&b, "specl2d_request_duration_seconds_count{route=\"%s\",method=\"%s\"} %lu\n", pat,
            meth, tot);
    }
    put(&b, "# HELP specl2d_queue_depth Interactive tasks waiting for a worker.\n");
    put(&b, "# TYPE specl2d_queue_depth gauge\nspecl2d_queue_depth %zu\n", pool_queue_depth());
    put(&b, "# HELP specl2d_workers_busy Workers running a task or background work.\n");
    put(&b, "# TYPE specl2d_workers_busy gauge\nspecl2d_workers_busy %d\n", pool_active());
    long counts[4] = {0, 0, 0, 0};
    long jobs_queued = 0;
    if (d && work_shape_counts(d, counts) == 0) {
        static const char *const names[] = {"queued", "computing", "ready", "failed"};
        put(&b, "# HELP specl2d_shapes Shapes stored, by status.\n# TYPE specl2d_shapes gauge\n");
        for (int i = 0; i < 4; i++) {
            put(&b, "specl2d_shapes{status=\"%s\"} %ld\n", names[i], counts[i]);
        }
        sqlite3_stmt *st = db_stmt(d, "SELECT count(*) FROM jobs WHERE status IN ('queued', 'running')");
        if (st && sqlite3_step(st) == SQLITE_ROW) {
            jobs_queued = sqlite3_column_int64(st, 0);
        }
        if (st) {
            sqlite3_reset(st);
        }
    }
    long folds = d ? folds_stored(d) : -1;
    if (folds >= 0) {
        put(&b, "# HELP specl2d_folds_stored Shapes with a stored fold for the nearest bounds (at n = fold_store_n).\n");
        put(&b, "# TYPE specl2d_folds_stored gauge\nspecl2d_folds_stored{n=\"%d\"} %ld\n", g_cfg.fold_store_n,
            folds);
    }
    put(&b, "# HELP specl2d_database_damaged 1 once SQLite found the database file damaged (see GET /v1/health).\n");
    put(&b, "# TYPE specl2d_database_damaged gauge\nspecl2d_database_damaged %d\n", db_damaged(NULL, 0) ? 1 : 0);
    put(&b, "# HELP specl2d_background_queued Background work waiting or running.\n");
    put(&b, "# TYPE specl2d_background_queued gauge\n");
    put(&b, "specl2d_background_queued{kind=\"eigen\"} %ld\n", counts[0] + counts[1]);
    put(&b, "specl2d_background_queued{kind=\"job\"} %ld\n", jobs_queued);
    /* the cache counters: name, help, value */
    const struct {
        const char *name, *help;
        unsigned long v;
    } counters[] = {
        {"specl2d_distance_cache_hits_total", "Distances answered from the SQLite cache.", atomic_load(&dist_hits)},
        {"specl2d_distance_cache_misses_total", "Distances computed.", atomic_load(&dist_misses)},
        {"specl2d_shape_cache_hits_total", "Shapes found loaded in memory.", atomic_load(&shape_hits)},
        {"specl2d_shape_cache_misses_total", "Shapes unpacked from SQLite.", atomic_load(&shape_misses)},
        {"specl2d_index_cache_hits_total", "Sign-search hierarchies found in the shape cache (cache_indexes).",
         atomic_load(&index_hits)},
        {"specl2d_index_cache_misses_total", "Sign-search hierarchies built into the shape cache.",
         atomic_load(&index_misses)},
    };
    for (size_t i = 0; i < sizeof counters / sizeof counters[0]; i++) {
        put(&b, "# HELP %s %s\n# TYPE %s counter\n%s %lu\n", counters[i].name, counters[i].help,
            counters[i].name, counters[i].name, counters[i].v);
    }
    size_t ce, cb;
    cache_stats(&ce, &cb);
    put(&b, "# HELP specl2d_shape_cache_bytes Memory held by loaded shapes.\n");
    put(&b, "# TYPE specl2d_shape_cache_bytes gauge\nspecl2d_shape_cache_bytes %zu\n", cb);
    put(&b, "# HELP specl2d_shape_cache_entries Loaded shapes.\n");
    put(&b, "# TYPE specl2d_shape_cache_entries gauge\nspecl2d_shape_cache_entries %zu\n", ce);
    put(&b, "# HELP specl2d_eigen_computed_total Eigen-systems computed.\n");
    put(&b, "# TYPE specl2d_eigen_computed_total counter\nspecl2d_eigen_computed_total %lu\n",
        atomic_load(&eigen_ok));
    put(&b, "# HELP specl2d_eigen_failed_total Eigen-system computations that failed.\n");
    put(&b, "# TYPE specl2d_eigen_failed_total counter\nspecl2d_eigen_failed_total %lu\n",
        atomic_load(&eigen_failed));
    put(&b, "# HELP specl2d_eigen_seconds_total Time spent computing eigen-systems.\n");
    put(&b, "# TYPE specl2d_eigen_seconds_total counter\nspecl2d_eigen_seconds_total %.3f\n",
        1e-3 * (double)atomic_load(&eigen_ms));
    if (b.oom) {
        free(b.s);
        return NULL;
    }
    *len = b.len;
    return b.s;
}
