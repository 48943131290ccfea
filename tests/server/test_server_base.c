/* specl2d's pieces that need no HTTP: configuration (and that
 * etc/specl2d.conf states exactly the built-in defaults), migrations
 * (fresh database and in-place upgrade from schema version 1), tokens
 * (stored hashed, checked by hash), the status -> HTTP table, the error
 * envelope, the JSON request codec, and the shape cache against a DELETE
 * that overtakes a load. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "specl2d.h"
#include "tap.h"

static char tmpdir[256];

static int
count_rows(db *d, const char *sql)
{
    sqlite3_stmt *st = NULL;
    int n = -1;
    if (sqlite3_prepare_v2(db_sqlite(d), sql, -1, &st, NULL) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW) {
        n = sqlite3_column_int(st, 0);
    }
    sqlite3_finalize(st);
    return n;
}

static void
test_config(void)
{
    config a, b;
    char msg[512];
    config_defaults(&a);
    config_defaults(&b);
    const char *conf = getenv("SPECL2D_CONF");
    tap_ok(conf != NULL, "SPECL2D_CONF is set");
    if (conf) {
        int rc = config_load_file(&b, conf, msg, sizeof msg);
        tap_ok(rc == 0, "etc/specl2d.conf loads (%s)", rc ? msg : "ok");
        tap_ok(memcmp(&a, &b, sizeof a) == 0, "etc/specl2d.conf states exactly the defaults");
    }
    tap_ok(a.listen_port == 8080 && strcmp(a.listen_addr, "127.0.0.1") == 0, "default listen 127.0.0.1:8080");
    tap_str(a.db_path, "./specl2.db", "default database");
    tap_ok(a.k_max == 100, "default k_max 100");
    tap_ok(config_set(&a, "k_max", "20", msg, sizeof msg) == 0 && a.k_max == 20, "k_max = 20");
    tap_ok(config_set(&a, "k_max", "1", msg, sizeof msg) != 0, "k_max = 1 rejected");
    tap_str(msg, "k_max must be a whole number in [2, 1000], not '1'", "range message");
    tap_ok(config_set(&a, "workers", "2.5", msg, sizeof msg) != 0, "fractional workers rejected");
    tap_str(msg, "workers must be a whole number in [1, 256], not '2.5'", "  it says a whole number");
    tap_ok(config_set(&a, "request_timeout_s", ".5", msg, sizeof msg) == 0 && a.request_timeout_s == 0.5,
           "request_timeout_s = .5 (a real number may start with its point)");
    tap_ok(config_set(&a, "workers", ".5", msg, sizeof msg) != 0, "workers = .5 rejected");
    tap_ok(config_set(&a, "listen", "+127.0.0.1:8080", msg, sizeof msg) != 0 &&
               config_set(&a, "listen", "127.0.0.01:8080", msg, sizeof msg) != 0 &&
               config_set(&a, "listen", "127.0.0.1:8080", msg, sizeof msg) == 0,
           "listen takes a dotted IPv4 address only as inet_pton reads it (no sign, no leading zeros)");
    tap_ok(config_set(&a, "db", "\"/srv/x.db\"", msg, sizeof msg) != 0, "a quoted db rejected");
    tap_str(msg, "db: values are written without quotes (db = /srv/x.db)", "... saying how to write it");
    tap_ok(config_set(&a, "no_such", "1", msg, sizeof msg) != 0, "unknown key rejected");
    tap_str(msg, "unknown setting 'no_such' (see etc/specl2d.conf for the list)", "unknown key message");
    tap_ok(config_set(&a, "auth_reads", "yes", msg, sizeof msg) == 0 && a.auth_reads, "bool yes");
    tap_ok(config_set(&a, "auth_reads", "maybe", msg, sizeof msg) != 0, "bool maybe rejected");
    tap_ok(config_set(&a, "cache_mb", "3", msg, sizeof msg) == 0 && a.cache_bytes == 3u << 20, "cache_mb in MiB");
    tap_ok(config_parse_listen(&a, "0.0.0.0:0", msg, sizeof msg) == 0 && a.listen_port == 0 &&
               strcmp(a.listen_addr, "0.0.0.0") == 0, "listen 0.0.0.0:0");
    tap_ok(config_parse_listen(&a, "localhost:80", msg, sizeof msg) != 0, "host names rejected");
    tap_ok(config_parse_listen(&a, "1.2.3.4:65536", msg, sizeof msg) != 0, "port 65536 rejected");
    tap_ok(config_parse_listen(&a, "1.2.3.4", msg, sizeof msg) != 0, "missing port rejected");

    char path[512];
    snprintf(path, sizeof path, "%s/bad.conf", tmpdir);
    FILE *f = fopen(path, "w");
    fprintf(f, "# comment\n\nworkers = 3   # trailing comment\nqueue_size 7\n");
    fclose(f);
    config_defaults(&a);
    tap_ok(config_load_file(&a, path, msg, sizeof msg) != 0, "line without '=' rejected");
    char want[700];
    snprintf(want, sizeof want, "%s:4: expected 'key = value', got 'queue_size 7'", path);
    tap_str(msg, want, "message names file and line");
    tap_ok(a.workers == 3, "lines before the error applied");

    /* a key set twice is refused, naming both lines */
    f = fopen(path, "w");
    fprintf(f, "workers = 2\n# more\nworkers = 3\n");
    fclose(f);
    config_defaults(&a);
    tap_ok(config_load_file(&a, path, msg, sizeof msg) != 0, "a key set twice rejected");
    snprintf(want, sizeof want, "%s:3: workers is set again (first on line 1); keep one", path);
    tap_str(msg, want, "duplicate message names both lines");
    /* numbers are plain decimal */
    tap_ok(config_set(&a, "http_threads", "0x10", msg, sizeof msg) != 0, "hex rejected");
    tap_str(msg, "http_threads must be a whole number in [1, 256], not '0x10'", "hex message");
    tap_ok(config_set(&a, "queue_size", "1e6", msg, sizeof msg) != 0, "an exponent in a whole number rejected");
    tap_ok(config_set(&a, "request_timeout_s", "1.5e1", msg, sizeof msg) == 0 && a.request_timeout_s == 15.0,
           "a real number may have an exponent");
    tap_ok(config_set(&a, "request_timeout_s", "inf", msg, sizeof msg) != 0, "inf rejected");
    tap_ok(config_set(&a, "workers", "+3", msg, sizeof msg) == 0 && a.workers == 3, "a sign is fine");
    tap_ok(config_set(&a, "db", "", msg, sizeof msg) != 0, "empty db rejected");
    tap_str(msg, "db must name the database file (default ./specl2.db), not be empty", "empty db message");
    tap_ok(config_set(&a, "port_file", "", msg, sizeof msg) == 0, "empty port_file means none");
}

static void
test_db(void)
{
    char msg[512], path[512];
    config_defaults(&g_cfg);
    snprintf(path, sizeof path, "%s/fresh.db", tmpdir);
    db *d = db_open(path, 1000, msg, sizeof msg);
    tap_ok(d != NULL, "open a new database");
    if (!d) {
        return;
    }
    tap_ok(db_migrate(d, msg, sizeof msg) == schema_migration_count, "migrations applied");
    tap_ok(count_rows(d, "PRAGMA user_version") == schema_migration_count, "user_version = %d", schema_migration_count);
    tap_ok(db_migrate(d, msg, sizeof msg) == schema_migration_count, "migrating again is a no-op");
    tap_ok(count_rows(d, "SELECT count(*) FROM sqlite_master WHERE name IN ('shapes','eigen','distances','tokens','jobs')") == 5,
           "all five tables exist");
    sqlite3_stmt *st = NULL;
    sqlite3_prepare_v2(db_sqlite(d), "PRAGMA journal_mode", -1, &st, NULL);
    sqlite3_step(st);
    tap_str((const char *)sqlite3_column_text(st, 0), "wal", "WAL mode");
    sqlite3_finalize(st);
    tap_ok(count_rows(d, "PRAGMA synchronous") == 2, "synchronous = FULL");
    tap_ok(count_rows(d, "PRAGMA foreign_keys") == 1, "foreign keys on");
    db_close(d);

    /* someone else's SQLite database is refused, not given our tables */
    snprintf(path, sizeof path, "%s/other.db", tmpdir);
    d = db_open(path, 1000, msg, sizeof msg);
    tap_ok(d != NULL, "open a foreign database");
    sqlite3_exec(db_sqlite(d), "CREATE TABLE foo (x); CREATE TABLE bar (y)", NULL, NULL, NULL);
    tap_ok(db_migrate(d, msg, sizeof msg) < 0, "a database with other tables and no schema is refused");
    tap_str(msg,
            "it is an SQLite database with other tables (bar, foo) and no specl2 schema, so not specl2's; "
            "give specl2d a database of its own (a new file is created)",
            "the message names its tables");
    tap_ok(count_rows(d, "SELECT count(*) FROM sqlite_master WHERE name = 'shapes'") == 0, "no table was added");
    db_close(d);

    /* an old database (schema 1, with a shape) upgrades in place */
    snprintf(path, sizeof path, "%s/old.db", tmpdir);
    d = db_open(path, 1000, msg, sizeof msg);
    tap_ok(d != NULL, "open the old database");
    sqlite3_exec(db_sqlite(d), schema_migrations[0], NULL, NULL, NULL);
    sqlite3_exec(db_sqlite(d), "PRAGMA user_version=1", NULL, NULL, NULL);
    sqlite3_exec(db_sqlite(d),
                 "INSERT INTO shapes (id, format, input_vertices, vertices, faces, area, mesh, created, updated) "
                 "VALUES ('abc', 'off', 3, 3, 1, 0.5, x'00', 1, 1)",
                 NULL, NULL, NULL);
    tap_ok(count_rows(d, "SELECT count(*) FROM sqlite_master WHERE name = 'jobs'") == 0, "version 1 has no jobs table");
    tap_ok(db_migrate(d, msg, sizeof msg) == schema_migration_count, "old database upgraded");
    tap_ok(count_rows(d, "SELECT count(*) FROM sqlite_master WHERE name = 'jobs'") == 1, "jobs table added");
    tap_ok(count_rows(d, "SELECT count(*) FROM shapes WHERE id = 'abc'") == 1, "existing shape kept");
    st = NULL;
    sqlite3_prepare_v2(db_sqlite(d), "PRAGMA integrity_check", -1, &st, NULL);
    sqlite3_step(st);
    tap_str((const char *)sqlite3_column_text(st, 0), "ok", "integrity_check ok");
    sqlite3_finalize(st);
    /* a database from the future is refused */
    sqlite3_exec(db_sqlite(d), "PRAGMA user_version=99", NULL, NULL, NULL);
    tap_ok(db_migrate(d, msg, sizeof msg) < 0, "newer schema refused");
    char want[200];
    snprintf(want, sizeof want, "database schema version 99 is newer than this specl2d (%d); use a newer specl2d",
             schema_migration_count);
    tap_str(msg, want, "newer schema message");
    db_close(d);
}

static void
test_tokens(void)
{
    char msg[512], path[512], tok[128], tok2[128];
    snprintf(path, sizeof path, "%s/tokens.db", tmpdir);
    db *d = db_open(path, 1000, msg, sizeof msg);
    db_migrate(d, msg, sizeof msg);
    tap_ok(!tokens_any(d), "no tokens at first");
    tap_ok(tokens_create(d, SCOPE_WRITE, tok, sizeof tok, msg, sizeof msg) == 0, "create a write token");
    tap_ok(tokens_create(d, SCOPE_READ, tok2, sizeof tok2, msg, sizeof msg) == 0, "create a read token");
    tap_ok(strlen(tok) == 85 && strncmp(tok, "sl2_", 4) == 0, "token shape sl2_<16>_<64>");
    tap_ok(strcmp(tok, tok2) != 0, "tokens differ");
    tap_ok(tokens_any(d), "a token exists");
    tap_ok(tokens_check(d, tok) == SCOPE_WRITE, "write token has write scope");
    tap_ok(tokens_check(d, tok2) == SCOPE_READ, "read token has read scope");
    char bad[128];
    snprintf(bad, sizeof bad, "%s", tok);
    bad[84] = bad[84] == 'a' ? 'b' : 'a';
    tap_ok(tokens_check(d, bad) == SCOPE_NONE, "one changed secret digit: rejected");
    tap_ok(tokens_check(d, "sl2_x") == SCOPE_NONE, "short token rejected");
    tap_ok(tokens_check(d, "") == SCOPE_NONE, "empty token rejected");
    /* never stored in clear */
    sqlite3_stmt *st = NULL;
    sqlite3_prepare_v2(db_sqlite(d), "SELECT count(*) FROM tokens WHERE instr(hex(hash), upper(?)) > 0 OR id = ?", -1, &st, NULL);
    sqlite3_bind_text(st, 1, tok + 21, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 2, tok, -1, SQLITE_STATIC);
    sqlite3_step(st);
    tap_ok(sqlite3_column_int(st, 0) == 0, "the secret is not in the database");
    sqlite3_finalize(st);
    tap_ok(count_rows(d, "SELECT count(*) FROM tokens WHERE length(hash) = 32") == 2, "32-byte hashes stored");
    tap_ok(scope_parse("admin") == SCOPE_ADMIN && scope_parse("root") < 0, "scope names");
    db_close(d);
}

static void
test_errors_codec(void)
{
    tap_ok(errors_http_status(SL2_EMESH) == 422, "EMESH -> 422");
    tap_ok(errors_http_status(SL2_ELIMIT) == 413, "ELIMIT -> 413");
    tap_ok(errors_http_status(SL2_EFORMAT) == 400, "EFORMAT -> 400");
    tap_ok(errors_http_status(SL2_ENOMEM) == 503, "ENOMEM -> 503");
    tap_ok(errors_http_status(SL2_ECANCELED) == 504, "ECANCELED -> 504");
    tap_ok(errors_http_status(SL2_EINTERNAL) == 500, "EINTERNAL -> 500");
    sl2_error err;
    sl2_error_clear(&err);
    err.code = SL2_EMESH;
    snprintf(err.where, sizeof err.where, "face 7");
    snprintf(err.message, sizeof err.message, "mesh has 3 connected components");
    apierr e;
    apierr_from_sl2(&e, &err);
    tap_ok(e.status == 422, "mesh error status");
    tap_str(e.code, "mesh_invalid", "mesh error code");
    json_t *env = errors_envelope(&e, "rid1");
    char *s = codec_dump(env, NULL);
    tap_str(s, "{\"error\":{\"code\":\"mesh_invalid\",\"message\":\"mesh has 3 connected components\",\"where\":\"face 7\",\"request_id\":\"rid1\"}}",
            "envelope");
    free(s);
    json_decref(env);
    err.code = SL2_EINTERNAL;
    snprintf(err.message, sizeof err.message, "secret detail");
    apierr_from_sl2(&e, &err);
    tap_ok(e.status == 500 && strstr(e.message, "secret") == NULL, "500 hides the detail");
    apierr_set(&e, 400, NULL, "x", "bad byte \xff here");
    env = errors_envelope(&e, "r");
    tap_ok(env != NULL, "envelope survives non-UTF-8 bytes");
    json_decref(env);

    static const char *const allowed[] = {"a", "n", NULL};
    json_t *o = codec_parse_object("{\"a\":1,\"a\":2}", 13, allowed, &e);
    tap_ok(!o && e.status == 400 && strcmp(e.code, "bad_json") == 0, "duplicate key rejected");
    o = codec_parse_object("{\"a\":1,\"m\":2}", 13, allowed, &e);
    tap_ok(!o && strcmp(e.code, "unknown_field") == 0 && strcmp(e.where, "m") == 0, "unknown field rejected");
    o = codec_parse_object("[1]", 3, allowed, &e);
    tap_ok(!o && strcmp(e.code, "bad_json") == 0, "non-object rejected");
    o = codec_parse_object(" \r\n", 3, allowed, &e);
    tap_ok(!o && e.status == 400 && strcmp(e.code, "empty_body") == 0, "blank body: empty_body");
    o = codec_parse_object(NULL, 0, allowed, &e);
    tap_ok(!o && strcmp(e.code, "empty_body") == 0, "no body: empty_body");
    o = codec_parse_object("{\"n\": 7}", 8, allowed, &e);
    long v;
    tap_ok(o && codec_int(o, "n", 20, 1, 64, &v, &e) == 0 && v == 7, "integer read");
    tap_ok(codec_int(o, "n", 20, 1, 5, &v, &e) != 0 && strcmp(e.where, "n") == 0, "out of range");
    tap_ok(codec_int(o, "a", 20, 1, 64, &v, &e) == 0 && v == 20, "default when absent");
    json_decref(o);
    /* integers written as reals, at any depth; fractions stay reals */
    static const char *const some[] = {"n", "k", "x", "labels", "c", NULL};
    const char *body = "{\"n\": 10.0, \"k\": 1e1, \"x\": 2.5, \"labels\": [2.0, -0.0, 3, 1.5], "
                       "\"c\": {\"d\": [4e0]}}";
    o = codec_parse_object(body, strlen(body), some, &e);
    tap_ok(o && codec_int(o, "n", 20, 1, 64, &v, &e) == 0 && v == 10, "n 10.0 is the integer 10");
    tap_ok(o && codec_int(o, "k", 20, 1, 64, &v, &e) == 0 && v == 10, "k 1e1 is the integer 10");
    tap_ok(o && codec_int(o, "x", 20, 1, 64, &v, &e) != 0 && strcmp(e.message, "x must be an integer in [1, 64]") == 0,
           "x 2.5 is no integer: %s", o ? e.message : "");
    json_t *lab = o ? json_object_get(o, "labels") : NULL;
    tap_ok(lab && json_is_integer(json_array_get(lab, 0)) && json_integer_value(json_array_get(lab, 0)) == 2 &&
               json_is_integer(json_array_get(lab, 1)) && json_integer_value(json_array_get(lab, 1)) == 0 &&
               json_is_integer(json_array_get(lab, 2)) && json_is_real(json_array_get(lab, 3)),
           "array members: 2.0 and -0.0 integers, 1.5 a real");
    json_t *cd = o ? json_array_get(json_object_get(json_object_get(o, "c"), "d"), 0) : NULL;
    tap_ok(cd && json_is_integer(cd) && json_integer_value(cd) == 4, "nested 4e0 is the integer 4");
    json_decref(o);
    /* past 2^53 a double no longer holds every integer: not taken as one,
     * and quoted as about its value (past 2^53, past 64 bits) */
    static const struct {
        const char *body, *message;
    } big[] = {
        {"{\"n\": 9007199254740993.0}", "n = about 9.01e+15 is out of range [1, 64]"},
        {"{\"n\": 1e19}", "n = about 1e+19 is out of range [1, 64]"},
    };
    for (size_t i = 0; i < sizeof big / sizeof big[0]; i++) {
        o = codec_parse_object(big[i].body, strlen(big[i].body), some, &e);
        tap_ok(o && codec_int(o, "n", 20, 1, 64, &v, &e) != 0 && strcmp(e.message, big[i].message) == 0,
               "%s: about its value: %s", big[i].body, o ? e.message : "");
        json_decref(o);
    }
    json_t *arr = codec_doubles((double[]){0.1, 1.0 / 3.0}, 2);
    s = codec_dump(arr, NULL);
    tap_str(s, "[0.10000000000000001,0.33333333333333331]", "17 significant digits");
    free(s);
    json_decref(arr);
    tap_ok(codec_is_hex_id("0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef"), "hex id");
    tap_ok(!codec_is_hex_id("0123456789ABCDEF0123456789abcdef0123456789abcdef0123456789abcdef"), "uppercase refused");
}

/* Accept negotiation against JSON, one case per rule of
 * codec_accept_prefers; the old substring test failed the q = 0, tie and
 * ordering cases (CSV for "text/csv;q=0", text for axios's default) and
 * the wildcard one. */
static void
test_accept(void)
{
    static const struct {
        const char *accept, *type;
        bool want;
    } cases[] = {
        {NULL, "text/csv", false},
        {"", "text/csv", false},
        {"text/csv", "text/csv", true},
        {"TEXT/CSV", "text/csv", true},
        {"  text/csv ; charset=utf-8", "text/csv", true},
        {"text/csv;q=0", "text/csv", false},
        {"text/csv; q=0.0, application/json", "text/csv", false},
        {"text/csv;q=0, application/json", "text/csv", false},
        {"application/json, text/csv;q=0.5", "text/csv", false},
        {"application/json;q=0.4, text/csv;q=0.5", "text/csv", true},
        {"text/csv, application/json", "text/csv", false},
        {"application/json, text/csv", "text/csv", false},
        {"application/json, text/plain, */*", "text/plain", false},
        {"text/plain, application/json;q=0.9", "text/plain", true},
        {"text/*", "text/csv", true},
        {"text/*;q=0.2, application/json", "text/csv", false},
        {"text/*, text/csv;q=0", "text/csv", false},
        {"*/*", "text/csv", false},
        {"*/*;q=0.1, text/csv", "text/csv", true},
        {"text/csv, */*", "text/csv", false},
        {"text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8", "text/csv", false},
        {"text/csvx", "text/csv", false},
        {"xtext/csv", "text/csv", false},
        {"text/plain", "text/csv", false},
        {"text/plain", "text/plain", true},
        {"application/octet-stream", "application/octet-stream", true},
        {"application/*", "application/octet-stream", false},
        {"application/*, application/json;q=0.5", "application/octet-stream", true},
        {"application/octet-stream, application/json;q=0.5", "application/octet-stream", true},
        {"application/octet-stream;q=0.9, application/*", "application/octet-stream", false},
        {"text/csv;q=abc", "text/csv", true},
        {"text/csv;q=5, application/json;q=0.9", "text/csv", true},
        {",,text/csv,,", "text/csv", true},
        {"*/*, application/json;q=0.5", "text/csv", true},
        {"text/csv;foo=\"a;q=0\"", "text/csv", true},
        {"text/csv;foo=\"a,b\";q=0.2, application/json;q=0.5", "text/csv", false},
        {"text/csv;foo=\"a,b\", application/json;q=0.5", "text/csv", true},
        {"text/csv;q=0.0001, application/json;q=0.5", "text/csv", false},
        {"text/csv;q=0x1, application/json;q=0.5", "text/csv", true},
        {"text/csv;q=0.5x, application/json;q=0.9", "text/csv", true},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        bool got = codec_accept_prefers(cases[i].accept, cases[i].type);
        tap_ok(got == cases[i].want, "Accept: %s -> %s %s", cases[i].accept ? cases[i].accept : "(none)",
               cases[i].type, cases[i].want ? "chosen" : "not chosen (JSON)");
    }
}

/* The job estimate's rate: the batch mean at first, then an exponentially
 * weighted mean that forgets a slow history within a few times
 * JOB_RATE_PAIRS pairs, whatever the batch sizes. */
static void
test_job_rate(void)
{
    tap_near(job_rate_update(-1.0, 4, 10.0), 2.5, 0, "first batch: its mean");
    tap_near(job_rate_update(3.0, 0, 0.0), 3.0, 0, "an empty batch changes nothing");
    /* one pair at 1 s after 8 s: moves 1/JOB_RATE_PAIRS of the way */
    tap_near(job_rate_update(8.0, 1, 1.0), 8.0 - 7.0 / JOB_RATE_PAIRS, 1e-12, "one pair weighs 1/JOB_RATE_PAIRS");
    /* 250 pairs at 1 s after a history of 8 s per pair, one at a time and
     * in batches of 10: both within 1% of the new pace, and equal */
    double r1 = 8.0, r10 = 8.0;
    for (int i = 0; i < 250; i++) {
        r1 = job_rate_update(r1, 1, 1.0);
    }
    for (int i = 0; i < 25; i++) {
        r10 = job_rate_update(r10, 10, 10.0);
    }
    /* 1 + 7 (1 - 1/50)^250 = 1.045; the plain average after, say, 500
     * pairs at 8 s and these 250 would still say 5.67 s */
    tap_ok(r1 > 1.0 && r1 < 1.05, "5 x JOB_RATE_PAIRS pairs at a new pace: within 5%% of it (%.4f s)", r1);
    tap_near(r10, r1, 1e-9, "batches of 10 weigh as 10 single pairs");
}

/* ---- the shape cache: a DELETE between a load's read and its insert */

/* server/cache.c is linked in alone: its metrics counters are not tested here */
void
metrics_index_cache(bool hit)
{
    (void)hit;
}

void
metrics_shape_cache(bool hit)
{
    (void)hit;
}

static int g_forgets_left;
static const char *g_forget_id;

/* SQLite's progress handler, during cache_get's read: the DELETE's
 * cache_forget() lands there, as it can on another thread */
static int
forget_during_read(void *arg)
{
    (void)arg;
    if (g_forgets_left > 0) {
        g_forgets_left--;
        cache_forget(g_forget_id);
    }
    return 0;
}

static void
test_cache_forget_race(void)
{
    char path[300], msg[512];
    snprintf(path, sizeof path, "%s/cache.db", tmpdir);
    db *d = db_open(path, 1000, msg, sizeof msg);
    tap_ok(d && db_migrate(d, msg, sizeof msg) == schema_migration_count, "cache: a fresh database");
    /* a tetrahedron's spectrum, stored as a ready shape */
    const double xyz[12] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
    const int64_t tri[12] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};
    sl2_error err;
    sl2_error_clear(&err);
    sl2_mesh *m = NULL;
    sl2_operator *op = NULL;
    sl2_eigen *e = NULL;
    sl2_eigen_opts eo;
    sl2_eigen_opts_init(&eo);
    eo.k = 2;
    void *blob = NULL;
    size_t bsize = 0;
    bool built = sl2_mesh_from_arrays(4, xyz, 4, tri, NULL, &m, &err) == SL2_OK &&
                 sl2_operator_build(m, NULL, &op, &err) == SL2_OK && sl2_eigen_solve(op, &eo, &e, &err) == SL2_OK &&
                 sl2_spectrum_pack(m, e, false, &blob, &bsize, &err) == SL2_OK;
    tap_ok(built, "cache: a tetrahedron's spectrum (%s)", built ? "ok" : err.message);
    const char *id = "00000000000000000000000000000000000000000000000000000000000000aa";
    sqlite3_stmt *st = NULL;
    sqlite3_prepare_v2(db_sqlite(d),
                       "INSERT INTO shapes (id, format, input_vertices, vertices, faces, area, mesh, status, "
                       "created, updated) VALUES (?1, 'off', 4, 4, 4, 1, x'00', 'ready', 0, 0)",
                       -1, &st, NULL);
    sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
    bool ins = sqlite3_step(st) == SQLITE_DONE;
    sqlite3_finalize(st);
    sqlite3_prepare_v2(db_sqlite(d),
                       "INSERT INTO eigen (shape_id, format_version, k, count, sigma, tol, lumped, max_residual, "
                       "solve_s, eigenvalues, spectrum, created) VALUES (?1, 2, 2, 3, 0, 0, 0, 0, 0, x'00', ?2, 0)",
                       -1, &st, NULL);
    sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC);
    sqlite3_bind_blob(st, 2, blob, (int)bsize, SQLITE_STATIC);
    ins = ins && sqlite3_step(st) == SQLITE_DONE;
    sqlite3_finalize(st);
    tap_ok(ins, "cache: the shape stored (%s)", ins ? "ok" : sqlite3_errmsg(db_sqlite(d)));
    size_t entries = 9, bytes = 0;
    bundle *b = NULL;
    apierr ae;
    tap_ok(cache_get(d, id, &b, &ae) == 0, "cache: the shape loads");
    bundle_unref(b);
    cache_stats(&entries, &bytes);
    tap_ok(entries == 1, "cache: ... and stays cached (%zu entries)", entries);
    cache_forget(id);
    cache_stats(&entries, &bytes);
    tap_ok(entries == 0, "cache: cache_forget removes it (%zu entries)", entries);
    /* again, with the forget of a DELETE landing during the read: the
     * bundle is the caller's and does not enter the cache (it did, and
     * stayed until evicted though its shape was gone) */
    g_forget_id = id;
    g_forgets_left = 1;
    sqlite3_progress_handler(db_sqlite(d), 1, forget_during_read, NULL);
    b = NULL;
    tap_ok(cache_get(d, id, &b, &ae) == 0 && b, "cache: a load that a DELETE's forget overtakes still answers");
    sqlite3_progress_handler(db_sqlite(d), 0, NULL, NULL);
    tap_ok(g_forgets_left == 0, "cache: ... the forget ran during its read");
    bundle_unref(b);
    cache_stats(&entries, &bytes);
    tap_ok(entries == 0 && bytes == 0, "cache: ... and nothing is left cached (%zu entries, %zu bytes)", entries,
           bytes);
    free(blob);
    sl2_eigen_destroy(e);
    sl2_operator_destroy(op);
    sl2_mesh_destroy(m);
    db_close(d);
}

int
main(void)
{
    snprintf(tmpdir, sizeof tmpdir, "/tmp/specl2d_test_XXXXXX");
    if (!mkdtemp(tmpdir)) {
        tap_ok(false, "mkdtemp");
        return tap_done();
    }
    log_set_level(LOG_ERROR);
    test_config();
    test_db();
    test_tokens();
    test_errors_codec();
    test_accept();
    test_job_rate();
    test_cache_forget_race();
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
    if (system(cmd) != 0) {
        tap_diag("could not remove %s", tmpdir);
    }
    return tap_done();
}
