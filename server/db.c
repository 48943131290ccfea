/* server/db.c: SQLite connections, migrations and the statement cache.
 *
 * One connection per thread (never shared): db_thread() opens it on first
 * use and a pthread key closes it when the thread ends. Every connection
 * runs in WAL mode with synchronous=FULL, so a commit is on disk before the
 * HTTP answer that reports it (an upload answered 2xx survives kill -9),
 * with foreign keys on and a busy timeout so writers queue instead of
 * failing. Only prepared statements are used: db_stmt() caches them by the
 * address of their SQL literal.
 *
 * Migrations are schema/sql/NNN_name.sql, embedded at build time
 * (embed_sql.py). db_migrate() applies each file above PRAGMA user_version
 * in its own IMMEDIATE transaction, so an old database upgrades in place
 * and concurrent starts cannot apply one twice.
 */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "specl2d.h"

#define STMT_CACHE 96

/* ------------------------------------------------------- SQLite's log */

static struct {
    pthread_mutex_t mu;
    bool armed; /* serving: startup reports its own errors */
    bool damaged;
    char msg[256];
} g_damage = {.mu = PTHREAD_MUTEX_INITIALIZER};

/* SQLite's error log (SQLITE_CONFIG_LOG): called on the thread that hit
 * the error, and it must not call SQLite. Corruption is logged once with
 * the advice and kept for GET /v1/health; the other codes reach the
 * client and the log through the call that failed, so only warnings are
 * passed on, at debug level. */
static void
sqlite_log(void *arg, int code, const char *text)
{
    (void)arg;
    int prim = code & 0xff;
    if (prim == SQLITE_CORRUPT || prim == SQLITE_NOTADB) {
        pthread_mutex_lock(&g_damage.mu);
        bool first = g_damage.armed && !g_damage.damaged;
        if (first) {
            g_damage.damaged = true;
            /* sqlite3_errstr()'s words, spelled out: no SQLite call here */
            snprintf(g_damage.msg, sizeof g_damage.msg,
                     "the database file is damaged (SQLite: %s); answers that read the damaged part "
                     "fail with 500: stop specl2d, check the file with sqlite3 FILE 'PRAGMA "
                     "integrity_check' and restore it from a backup",
                     prim == SQLITE_CORRUPT ? "database disk image is malformed" : "file is not a database");
        }
        pthread_mutex_unlock(&g_damage.mu);
        if (first) {
            log_msg(LOG_ERROR, "%s: %s (%s)", g_cfg.db_path, g_damage.msg,
                    text ? text : "");
        }
    } else if (prim == SQLITE_WARNING) {
        log_msg(LOG_DEBUG, "sqlite: %s", text ? text : "");
    }
}

void
db_log_init(void)
{
    sqlite3_config(SQLITE_CONFIG_LOG, sqlite_log, NULL);
}

void
db_log_arm(void)
{
    pthread_mutex_lock(&g_damage.mu);
    g_damage.armed = true;
    pthread_mutex_unlock(&g_damage.mu);
}

bool
db_damaged(char *msg, size_t len)
{
    pthread_mutex_lock(&g_damage.mu);
    bool d = g_damage.damaged;
    if (d && msg && len) {
        snprintf(msg, len, "%s", g_damage.msg);
    }
    pthread_mutex_unlock(&g_damage.mu);
    return d;
}

struct db {
    sqlite3 *h;
    struct {
        const char *sql;
        sqlite3_stmt *st;
    } stmts[STMT_CACHE];
    int nstmts;
};

db *
db_open(const char *path, int busy_ms, char *msg, size_t msglen)
{
    db *d = calloc(1, sizeof *d);
    if (!d) {
        snprintf(msg, msglen, "out of memory opening %s", path);
        return NULL;
    }
    int rc = sqlite3_open_v2(path, &d->h,
                             SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX,
                             NULL);
    if (rc != SQLITE_OK) {
        snprintf(msg, msglen, "cannot open database %s: %s", path,
                 d->h ? sqlite3_errmsg(d->h) : sqlite3_errstr(rc));
        sqlite3_close(d->h);
        free(d);
        return NULL;
    }
    sqlite3_busy_timeout(d->h, busy_ms);
    /* before PRAGMA journal_mode=WAL: on a file this user cannot write it
     * creates DB-wal and DB-shm with the file's read-only mode, and those
     * keep the next start from writing after the file itself is fixed */
    if (sqlite3_db_readonly(d->h, "main") == 1) {
        snprintf(msg, msglen,
                 "%s: the database is read-only for this user; specl2d writes it (uploads, "
                 "eigen-systems, cached distances): check the permissions of the file, of %s-wal "
                 "and -shm if they exist, and of its directory",
                 path, path);
        sqlite3_close(d->h);
        free(d);
        return NULL;
    }
    static const char *const pragmas[] = {
        "PRAGMA journal_mode=WAL",
        "PRAGMA synchronous=FULL",
        "PRAGMA foreign_keys=ON",
    };
    for (size_t i = 0; i < sizeof pragmas / sizeof pragmas[0]; i++) {
        char *em = NULL;
        rc = sqlite3_exec(d->h, pragmas[i], NULL, NULL, &em);
        if (rc == SQLITE_NOTADB) {
            snprintf(msg, msglen,
                     "%s is not an SQLite database (or it is damaged); give specl2d a database "
                     "file of its own (--db or db =; a new file is created), or move this one away",
                     path);
        } else if (rc == SQLITE_BUSY) {
            snprintf(msg, msglen,
                     "database %s is locked by another process (waited busy_timeout_ms = %d ms); "
                     "end what holds it (an sqlite3 shell in a transaction?) and start again",
                     path, busy_ms);
        } else if (rc != SQLITE_OK) {
            snprintf(msg, msglen, "database %s: %s failed: %s", path, pragmas[i],
                     em ? em : sqlite3_errstr(rc));
        }
        if (rc != SQLITE_OK) {
            sqlite3_free(em);
            sqlite3_close(d->h);
            free(d);
            return NULL;
        }
    }
    return d;
}

void
db_close(db *d)
{
    if (!d) {
        return;
    }
    for (int i = 0; i < d->nstmts; i++) {
        sqlite3_finalize(d->stmts[i].st);
    }
    sqlite3_close(d->h);
    free(d);
}

sqlite3 *
db_sqlite(db *d)
{
    return d->h;
}

const char *
db_errmsg(db *d)
{
    return sqlite3_errmsg(d->h);
}

sqlite3_stmt *
db_stmt(db *d, const char *sql)
{
    for (int i = 0; i < d->nstmts; i++) {
        if (d->stmts[i].sql == sql) {
            sqlite3_stmt *st = d->stmts[i].st;
            sqlite3_reset(st);
            sqlite3_clear_bindings(st);
            return st;
        }
    }
    sqlite3_stmt *st = NULL;
    int rc = sqlite3_prepare_v3(d->h, sql, -1, SQLITE_PREPARE_PERSISTENT, &st, NULL);
    if (rc != SQLITE_OK) {
        log_msg(LOG_ERROR, "prepare failed: %s: %s", sqlite3_errmsg(d->h), sql);
        return NULL;
    }
    if (d->nstmts < STMT_CACHE) {
        d->stmts[d->nstmts].sql = sql;
        d->stmts[d->nstmts].st = st;
        d->nstmts++;
    } else {
        /* More distinct statements than the cache holds is a bug here; keep working. */
        log_msg(LOG_ERROR, "statement cache full; raise STMT_CACHE in server/db.c");
    }
    return st;
}

int
db_exec(db *d, const char *sql)
{
    char *em = NULL;
    int rc = sqlite3_exec(d->h, sql, NULL, NULL, &em);
    if (rc != SQLITE_OK) {
        log_msg(LOG_ERROR, "sql failed: %s: %.200s", em ? em : sqlite3_errstr(rc), sql);
        sqlite3_free(em);
    }
    return rc;
}

int
db_begin(db *d)
{
    return db_exec(d, "BEGIN IMMEDIATE");
}

int
db_commit(db *d)
{
    return db_exec(d, "COMMIT");
}

void
db_rollback(db *d)
{
    if (!sqlite3_get_autocommit(d->h)) {
        sqlite3_exec(d->h, "ROLLBACK", NULL, NULL, NULL);
    }
}

static int
user_version(db *d)
{
    sqlite3_stmt *st = NULL;
    int v = -1;
    if (sqlite3_prepare_v2(d->h, "PRAGMA user_version", -1, &st, NULL) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW) {
        v = sqlite3_column_int(st, 0);
    }
    sqlite3_finalize(st);
    return v;
}

int
db_migrate(db *d, char *msg, size_t msglen)
{
    for (int i = 0; i < schema_migration_count; i++) {
        int target = i + 1;
        int rc = sqlite3_exec(d->h, "BEGIN IMMEDIATE", NULL, NULL, NULL);
        if (rc == SQLITE_BUSY) {
            snprintf(msg, msglen,
                     "the database is locked by another process (waited busy_timeout_ms); end what "
                     "holds it (an sqlite3 shell in a transaction?) and start again");
            return -1;
        } else if (rc != SQLITE_OK) {
            snprintf(msg, msglen, "cannot start a migration transaction: %s", db_errmsg(d));
            return -1;
        }
        int v = user_version(d);
        if (v < 0) {
            snprintf(msg, msglen, "cannot read PRAGMA user_version: %s", db_errmsg(d));
            db_rollback(d);
            return -1;
        }
        if (v > schema_migration_count) {
            snprintf(msg, msglen,
                     "database schema version %d is newer than this specl2d (%d); "
                     "use a newer specl2d",
                     v, schema_migration_count);
            db_rollback(d);
            return -2;
        }
        if (v >= target) {
            db_rollback(d);
            continue;
        }
        if (v == 0) {
            /* a database without the schema: a new one, or someone else's */
            sqlite3_stmt *st = NULL;
            char tables[256] = "";
            if (sqlite3_prepare_v2(d->h,
                                   "SELECT name FROM sqlite_master WHERE type = 'table' AND "
                                   "name NOT LIKE 'sqlite_%' ORDER BY name",
                                   -1, &st, NULL) == SQLITE_OK) {
                while (sqlite3_step(st) == SQLITE_ROW) {
                    size_t l = strlen(tables);
                    snprintf(tables + l, sizeof tables - l, "%s%s", l ? ", " : "",
                             (const char *)sqlite3_column_text(st, 0));
                }
            }
            sqlite3_finalize(st);
            if (tables[0]) {
                snprintf(msg, msglen,
                         "it is an SQLite database with other tables (%s) and no specl2 schema, so "
                         "not specl2's; give specl2d a database of its own (a new file is created)",
                         tables);
                db_rollback(d);
                return -1;
            }
        }
        char *em = NULL;
        if (sqlite3_exec(d->h, schema_migrations[i], NULL, NULL, &em) != SQLITE_OK) {
            snprintf(msg, msglen, "migration %s failed: %s", schema_migration_names[i],
                     em ? em : db_errmsg(d));
            sqlite3_free(em);
            db_rollback(d);
            return -1;
        }
        char pragma[64];
        snprintf(pragma, sizeof pragma, "PRAGMA user_version=%d", target);
        if (sqlite3_exec(d->h, pragma, NULL, NULL, NULL) != SQLITE_OK ||
            db_commit(d) != SQLITE_OK) {
            snprintf(msg, msglen, "migration %s could not commit: %s",
                     schema_migration_names[i], db_errmsg(d));
            db_rollback(d);
            return -1;
        }
        log_msg(LOG_INFO, "database schema upgraded to version %d (%s)", target,
                schema_migration_names[i]);
    }
    return schema_migration_count;
}

/* ---- per-thread connections ---- */

static pthread_key_t g_key;
static pthread_once_t g_once = PTHREAD_ONCE_INIT;

static void
thread_db_free(void *p)
{
    db_close(p);
}

static void
make_key(void)
{
    pthread_key_create(&g_key, thread_db_free);
}

db *
db_thread(void)
{
    pthread_once(&g_once, make_key);
    db *d = pthread_getspecific(g_key);
    if (d) {
        return d;
    }
    char msg[512];
    d = db_open(g_cfg.db_path, g_cfg.busy_timeout_ms, msg, sizeof msg);
    if (!d) {
        log_msg(LOG_ERROR, "%s", msg);
        return NULL;
    }
    pthread_setspecific(g_key, d);
    return d;
}
