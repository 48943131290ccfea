/* server/routes_misc.c: GET /v1/health and GET /metrics. Both ignore query
 * parameters: probes and scrapers add cache-busting ones (?_=123). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "specl2d.h"

void
route_health(req *r)
{
    db *d = db_thread();
    long counts[4];
    if (!d || work_shape_counts(d, counts) != 0) {
        http_error(r, 503, "unavailable", "database", "the database is not answering; retry later");
        return;
    }
    long folds = folds_stored(d);
    char serr[256], derr[256];
    double sat = 0;
    bool trouble = work_storage_state(serr, sizeof serr, &sat);
    bool damaged = db_damaged(derr, sizeof derr);
    json_t *storage = trouble ? json_pack("{s:b,s:s,s:f}", "writes_ok", 0, "error", serr,
                                          "seconds_ago", fmax(0.0, wall_s() - sat))
                              : json_pack("{s:b}", "writes_ok", 1);
    if (damaged) {
        /* sticky: a damaged file does not mend itself; the write error, if
         * any, stays in "error" */
        json_object_set_new(storage, "damaged", json_true());
        json_object_set_new(storage, "damage", json_string(derr));
    }
    json_t *j = json_pack("{s:s,s:s,s:i,s:{s:I,s:I,s:I,s:I},s:I,s:i,s:i,s:i,s:i,s:{s:i,s:I},s:o}",
                          "status", trouble || damaged ? "degraded" : "ok",
                          "version", SPECL2D_VERSION, "schema_version", schema_migration_count,
                          "shapes", "queued", (json_int_t)counts[0], "computing",
                          (json_int_t)counts[1], "ready", (json_int_t)counts[2], "failed",
                          (json_int_t)counts[3], "queue_depth", (json_int_t)pool_queue_depth(),
                          "workers", g_cfg.workers, "workers_busy", pool_active(), "k_max",
                          g_cfg.k_max, "max_n", g_cfg.max_n, "folds", "n", g_cfg.fold_store_n,
                          "stored", (json_int_t)(folds > 0 ? folds : 0), "storage", storage);
    http_reply_json(r, 200, j);
}

void
route_metrics(req *r)
{
    size_t len = 0;
    char *text = metrics_render(db_thread(), &len);
    if (!text) {
        http_error(r, 503, "out_of_memory", "", "out of memory rendering metrics; retry later");
        return;
    }
    http_reply(r, 200, "text/plain; version=0.0.4; charset=utf-8", text, len);
}
