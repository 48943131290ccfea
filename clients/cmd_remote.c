/* clients/cmd_remote.c: `specl2 remote ...`, the command-line client of the
 * specl2d daemon (its HTTP/JSON API: schema/openapi.yaml), over libcurl, so
 * that everything clients/classify.sh does with curl + jq needs only specl2.
 *
 *   remote upload FILE... [--label L | --labels CSV | --labels-from dir|prefix] [--name N]
 *                 [--wait] [--json]
 *   remote distance A B [-n N] [--n0 N0 | --exhaustive] [--json] [--cutoff T]
 *   remote nearest (ID | --mesh FILE) [-k 5] [-n N] [--n0 N0 | --exhaustive] [--label L]
 *                  [--no-prune] [--json]
 *   remote job (--shapes ID,ID,...|@FILE | --label L) [-n N] [--n0 N0 | --exhaustive]
 *              [-o MATRIX.csv] [--mds mds.csv [--dims 2]] [--json] [--poll S] [--no-wait]
 *   remote job --status ID [-o MATRIX.csv] [--mds mds.csv] [--json] | --cancel ID
 *
 * Every subcommand takes --server URL (default: $SPECL2_SERVER, else
 * http://127.0.0.1:8080) and --token T (default: $SPECL2_TOKEN), sent as
 * `Authorization: Bearer T`. Parameters the user leaves out are left out of
 * the request, so the server's defaults apply and its answer reports them.
 *
 * Errors: the daemon's envelope {"error":{"code","message","where",
 * "request_id"}} becomes one line `specl2: remote: MESSAGE (HTTP S CODE,
 * request ID)`; exit status 2 for a 4xx (the request was refused: bad input), 1 for
 * a 5xx, an unreachable server or a failed job (as the rest of the CLI:
 * 2 bad input, 1 internal error).
 *
 * Progress (upload --wait, job) goes to stderr: a line rewritten in place
 * when stderr is a terminal, plain lines (one per 10% of a job) otherwise.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <float.h>
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <curl/curl.h>
#include <jansson.h>

#include "cli.h"

#define DEFAULT_SERVER "http://127.0.0.1:8080"

/* ------------------------------------------------------------ HTTP */

typedef struct client {
    char server[1024]; /* without a trailing slash */
    const char *token; /* NULL: no Authorization header */
    CURL *h;
    char errbuf[CURL_ERROR_SIZE];
} client;

typedef struct reply {
    long status;
    char *body; /* NUL-terminated */
    size_t len, cap;
} reply;

static void
reply_free(reply *r)
{
    free(r->body);
    memset(r, 0, sizeof(*r));
}

static size_t
on_body(char *data, size_t size, size_t nmemb, void *user)
{
    reply *r = user;
    size_t n = size * nmemb;
    if (r->len + n + 1 > r->cap) {
        size_t cap = r->cap ? r->cap : 4096;
        while (cap < r->len + n + 1) {
            cap *= 2;
        }
        char *b = realloc(r->body, cap);
        if (!b) {
            return 0; /* curl reports CURLE_WRITE_ERROR */
        }
        r->body = b;
        r->cap = cap;
    }
    memcpy(r->body + r->len, data, n);
    r->len += n;
    r->body[r->len] = '\0';
    return n;
}

/* --server / $SPECL2_SERVER / the default; --token / $SPECL2_TOKEN */
static int
client_init(client *c, const char *server, const char *token)
{
    memset(c, 0, sizeof(*c));
    if (!server || !*server) {
        server = getenv("SPECL2_SERVER");
    }
    if (!server || !*server) {
        server = DEFAULT_SERVER;
    }
    if (strncmp(server, "http://", 7) != 0 && strncmp(server, "https://", 8) != 0) {
        return usage_error("--server needs an http:// or https:// URL, not '%s'", server);
    }
    if (strlen(server) >= sizeof(c->server)) {
        return usage_error("--server URL is longer than %zu bytes", sizeof(c->server) - 1);
    }
    snprintf(c->server, sizeof(c->server), "%s", server);
    size_t len = strlen(c->server);
    while (len > 0 && c->server[len - 1] == '/') {
        c->server[--len] = '\0';
    }
    if (!token || !*token) {
        token = getenv("SPECL2_TOKEN");
    }
    c->token = token && *token ? token : NULL;
    if (curl_global_init(CURL_GLOBAL_DEFAULT) != CURLE_OK || !(c->h = curl_easy_init())) {
        fprintf(stderr, "specl2: remote: cannot initialise libcurl\n");
        return EXIT_INTERNAL;
    }
    return 0;
}

static void
client_finish(client *c)
{
    if (c->h) {
        curl_easy_cleanup(c->h);
        curl_global_cleanup();
    }
    c->h = NULL;
}

/* One request. body (len bytes) or upload (a file of upload_size bytes) is
 * the request body, of Content-Type ctype; both NULL: none. On a completed
 * exchange (any HTTP status) returns 0 with *r filled; when the server
 * cannot be reached, prints why and returns 1. */
static int
http(client *c, const char *method, const char *path, const char *ctype, const char *body,
     size_t len, FILE *upload, curl_off_t upload_size, reply *r)
{
    memset(r, 0, sizeof(*r));
    char url[4096];
    if ((size_t)snprintf(url, sizeof(url), "%s%s", c->server, path) >= sizeof(url)) {
        fprintf(stderr, "specl2: remote: the request URL is longer than %zu bytes\n", sizeof(url));
        return EXIT_BAD_INPUT;
    }
    CURL *h = c->h;
    curl_easy_reset(h); /* keeps the connection alive for the next request */
    struct curl_slist *hdr = NULL;
    char line[1200];
    if (c->token) {
        snprintf(line, sizeof(line), "Authorization: Bearer %s", c->token);
        hdr = curl_slist_append(hdr, line);
    }
    if (ctype) {
        snprintf(line, sizeof(line), "Content-Type: %s", ctype);
        hdr = curl_slist_append(hdr, line);
    }
    hdr = curl_slist_append(hdr, "Expect:"); /* no 100-continue round trip for big meshes */
    hdr = curl_slist_append(hdr, "Accept: application/json");
    c->errbuf[0] = '\0';
    curl_easy_setopt(h, CURLOPT_URL, url);
    curl_easy_setopt(h, CURLOPT_ERRORBUFFER, c->errbuf);
    curl_easy_setopt(h, CURLOPT_HTTPHEADER, hdr);
    curl_easy_setopt(h, CURLOPT_WRITEFUNCTION, on_body);
    curl_easy_setopt(h, CURLOPT_WRITEDATA, r);
    curl_easy_setopt(h, CURLOPT_CONNECTTIMEOUT, 10L);
    curl_easy_setopt(h, CURLOPT_NOSIGNAL, 1L);
    curl_easy_setopt(h, CURLOPT_USERAGENT, "specl2/" SL2_VERSION_STRING);
    if (upload) {
        curl_easy_setopt(h, CURLOPT_POST, 1L);
        curl_easy_setopt(h, CURLOPT_READDATA, upload); /* the default read function is fread */
        curl_easy_setopt(h, CURLOPT_POSTFIELDSIZE_LARGE, upload_size);
    } else if (body) {
        curl_easy_setopt(h, CURLOPT_POSTFIELDS, body);
        curl_easy_setopt(h, CURLOPT_POSTFIELDSIZE_LARGE, (curl_off_t)len);
    }
    if (strcmp(method, "GET") != 0 && strcmp(method, "POST") != 0) {
        curl_easy_setopt(h, CURLOPT_CUSTOMREQUEST, method);
    }
    CURLcode rc = curl_easy_perform(h);
    curl_slist_free_all(hdr);
    if (rc != CURLE_OK) {
        const char *why = c->errbuf[0] ? c->errbuf : curl_easy_strerror(rc);
        if (rc == CURLE_COULDNT_CONNECT || rc == CURLE_COULDNT_RESOLVE_HOST ||
            rc == CURLE_COULDNT_RESOLVE_PROXY || (rc == CURLE_OPERATION_TIMEDOUT && r->len == 0)) {
            fprintf(stderr,
                    "specl2: remote: cannot reach the specl2d server at %s: %s; start it with "
                    "build/server/specl2d or pass --server\n",
                    c->server, why);
        } else {
            fprintf(stderr, "specl2: remote: %s %s failed: %s\n", method, url, why);
        }
        reply_free(r);
        return EXIT_INTERNAL;
    }
    curl_easy_getinfo(h, CURLINFO_RESPONSE_CODE, &r->status);
    if (!r->body) {
        r->body = calloc(1, 1);
        if (!r->body) {
            return EXIT_INTERNAL;
        }
    }
    return 0;
}

/* An error answer: the server's message from its envelope, one line.
 * context (may be NULL) names what the request was about, e.g. a file. */
static int
api_error(const reply *r, const char *method, const char *path, const char *context)
{
    json_error_t je;
    json_t *j = json_loadb(r->body, r->len, 0, &je);
    const char *msg = NULL, *rid = NULL, *code = NULL;
    json_t *e = json_object_get(j, "error");
    if (json_is_object(e)) {
        msg = json_string_value(json_object_get(e, "message"));
        rid = json_string_value(json_object_get(e, "request_id"));
        code = json_string_value(json_object_get(e, "code"));
    }
    if (msg) {
        /* the code too: it is the stable part a script can test */
        fprintf(stderr, "specl2: remote: %s%s%s (HTTP %ld%s%s, request %s)\n",
                context ? context : "", context ? ": " : "", msg, r->status, code ? " " : "",
                code ? code : "", rid && *rid ? rid : "?");
    } else {
        fprintf(stderr,
                "specl2: remote: %s%s%s %s answered HTTP %ld without the specl2d error envelope "
                "(is --server a specl2d server?)\n",
                context ? context : "", context ? ": " : "", method, path, r->status);
    }
    json_decref(j);
    return r->status >= 400 && r->status < 500 ? EXIT_BAD_INPUT : EXIT_INTERNAL;
}

/* A request whose answer is JSON: *out is new on success (2xx). A JSON
 * request body is taken from jbody (borrowed) when not NULL. */
static int
call(client *c, const char *method, const char *path, json_t *jbody, const char *context,
     json_t **out)
{
    *out = NULL;
    char *text = NULL;
    if (jbody && !(text = json_dumps(jbody, JSON_COMPACT))) {
        fprintf(stderr, "specl2: remote: out of memory encoding the request\n");
        return EXIT_INTERNAL;
    }
    reply r;
    int rc = http(c, method, path, text ? "application/json" : NULL, text, text ? strlen(text) : 0,
                  NULL, 0, &r);
    free(text);
    if (rc != 0) {
        return rc;
    }
    if (r.status < 200 || r.status >= 300) {
        rc = api_error(&r, method, path, context);
        reply_free(&r);
        return rc;
    }
    json_error_t je;
    *out = json_loadb(r.body, r.len, 0, &je);
    if (!*out) {
        fprintf(stderr, "specl2: remote: the answer to %s %s is not JSON (%s at byte %d)\n", method,
                path, je.text, je.position);
        rc = EXIT_INTERNAL;
    }
    reply_free(&r);
    return rc;
}

/* "?k=v&k=v" pieces, values URL-escaped */
static void
query_add(client *c, char *q, size_t cap, const char *key, const char *value)
{
    char *e = curl_easy_escape(c->h, value, 0);
    size_t len = strlen(q);
    snprintf(q + len, cap - len, "%c%s=%s", len ? '&' : '?', key, e ? e : "");
    curl_free(e);
}

static void
sleep_s(double s)
{
    struct timespec ts = {(time_t)s, (long)((s - floor(s)) * 1e9)};
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
    }
}

/* "12 s", "1:23 min", "2:05 h" */
static const char *
fmt_s(double s, char *buf, size_t cap)
{
    if (!isfinite(s) || s < 0) {
        snprintf(buf, cap, "?");
    } else if (s >= 3600) {
        snprintf(buf, cap, "%d:%02d h", (int)(s / 3600), (int)fmod(s / 60, 60));
    } else if (s >= 60) {
        snprintf(buf, cap, "%d:%02d min", (int)(s / 60), (int)fmod(s, 60));
    } else {
        snprintf(buf, cap, "%.0f s", s);
    }
    return buf;
}

/* ids are lowercase hex: 64 digits for a shape (SHA-256), 32 for a job */
static bool
is_hex_id(const char *s, size_t digits)
{
    size_t i = 0;
    for (; s[i]; i++) {
        if (!((s[i] >= '0' && s[i] <= '9') || (s[i] >= 'a' && s[i] <= 'f'))) {
            return false;
        }
    }
    return i == digits;
}

/* A shape argument that is a file, not an id, gets a hint instead of a 404. */
static int
check_shape_arg(const char *cmd, const char *s)
{
    struct stat sb;
    if (!is_hex_id(s, 64) && stat(s, &sb) == 0) {
        return usage_error(
            "remote %s: '%s' is a file, but the server knows shapes by id; upload it "
            "with `specl2 remote upload %s` (which prints its id), or compare files "
            "offline with `specl2 distance`",
            cmd, s, s);
    }
    return 0;
}

/* ------------------------------------------------------------ options */

/* Options every subcommand takes; their getopt codes are above 0x100. */
enum {
    OPT_SERVER = 0x100,
    OPT_TOKEN,
    OPT_JSON,
    OPT_N0,
    OPT_EXHAUSTIVE,
    OPT_LABEL,
    OPT_LABELS,
    OPT_LABELS_FROM,
    OPT_NAME,
    OPT_WAIT,
    OPT_MESH,
    OPT_SHAPES,
    OPT_MDS,
    OPT_DIMS,
    OPT_POLL,
    OPT_STATUS,
    OPT_CANCEL,
    OPT_NO_WAIT,
    OPT_NO_PRUNE,
    OPT_CUTOFF,
    OPT_LARGEST,
    OPT_DROP,
};

typedef struct ropts {
    const char *server, *token;
    bool json;
    int n, n0, k; /* 0: not given (the server's default) */
    bool exhaustive;
    const char *label, *labels_csv, *labels_from, *name, *mesh, *shapes, *out, *mds, *status,
        *cancel;
    int dims;
    bool wait, no_wait, no_prune, largest, drop;
    double poll;
    bool has_cutoff;
    double cutoff;
} ropts;

/* Parse argv (argv[0] = the subcommand) into o; allowed lists the option
 * codes this subcommand takes (0-terminated). Returns -1 when parsing went
 * on fine, else an exit status. */
static int
parse_opts(int argc, char **argv, const int *allowed, const char *usage, ropts *o)
{
    static const struct option longopts[] = {
        {"server", required_argument, NULL, OPT_SERVER},
        {"token", required_argument, NULL, OPT_TOKEN},
        {"json", no_argument, NULL, OPT_JSON},
        {"n0", required_argument, NULL, OPT_N0},
        {"exhaustive", no_argument, NULL, OPT_EXHAUSTIVE},
        {"label", required_argument, NULL, OPT_LABEL},
        {"labels", required_argument, NULL, OPT_LABELS},
        {"labels-from", required_argument, NULL, OPT_LABELS_FROM},
        {"name", required_argument, NULL, OPT_NAME},
        {"wait", no_argument, NULL, OPT_WAIT},
        {"mesh", required_argument, NULL, OPT_MESH},
        {"shapes", required_argument, NULL, OPT_SHAPES},
        {"output", required_argument, NULL, 'o'},
        {"mds", required_argument, NULL, OPT_MDS},
        {"dims", required_argument, NULL, OPT_DIMS},
        {"poll", required_argument, NULL, OPT_POLL},
        {"status", required_argument, NULL, OPT_STATUS},
        {"cancel", required_argument, NULL, OPT_CANCEL},
        {"no-wait", no_argument, NULL, OPT_NO_WAIT},
        {"no-prune", no_argument, NULL, OPT_NO_PRUNE},
        {"cutoff", required_argument, NULL, OPT_CUTOFF},
        {"largest-component", no_argument, NULL, OPT_LARGEST},
        {"drop-degenerate", no_argument, NULL, OPT_DROP},
        {NULL, 0, NULL, 0},
    };
    memset(o, 0, sizeof(*o));
    o->dims = 2;
    o->poll = 0.5;
    const char *sub = argv[0];
    int c;
    opterr = 0;
    while ((c = getopt_long(argc, argv, ":n:k:o:", longopts, NULL)) != -1) {
        if (c == '?' || c == ':') {
            char shortopt[3] = {'-', (char)optopt, '\0'};
            const char *what =
                c == '?' && optopt > 0 && optopt < 0x100 ? shortopt : argv[optind - 1];
            return usage_error("remote %s: %s '%s'; usage: specl2 remote %s", sub,
                               c == ':' ? "missing value for" : "unknown option", what, usage);
        }
        bool ok = c == OPT_SERVER || c == OPT_TOKEN;
        for (const int *a = allowed; *a && !ok; a++) {
            ok = *a == c;
        }
        if (!ok) {
            return usage_error(
                "remote %s: option '%s' does not apply here; usage: specl2 remote %s", sub,
                argv[optind - 1], usage);
        }
        switch (c) {
        case OPT_SERVER:
            o->server = optarg;
            break;
        case OPT_TOKEN:
            o->token = optarg;
            break;
        case OPT_JSON:
            o->json = true;
            break;
        case 'n':
        case OPT_N0:
        case 'k':
        case OPT_DIMS: {
            /* the integer options: where they go, their range */
            int *dst = c == 'n' ? &o->n : c == OPT_N0 ? &o->n0 : c == 'k' ? &o->k : &o->dims;
            int hi = c == 'k' ? 1000000 : c == OPT_DIMS ? 100 : 64;
            const char *name = c == 'n' ? "-n" : c == OPT_N0 ? "--n0" : c == 'k' ? "-k" : "--dims";
            if (!parse_int(optarg, 1, hi, dst)) {
                return usage_error("remote %s: %s needs an integer between 1 and %d, not '%s'", sub,
                                   name, hi, optarg);
            }
            break;
        }
        case OPT_POLL:
            if (!parse_real(optarg, 0.05, 3600, &o->poll)) {
                return usage_error(
                    "remote %s: --poll needs seconds between 0.05 and 3600, not '%s'", sub, optarg);
            }
            break;
        case OPT_EXHAUSTIVE:
            o->exhaustive = true;
            break;
        case OPT_CUTOFF:
            /* finite: JSON has no infinity */
            if (!parse_real(optarg, -DBL_MAX, DBL_MAX, &o->cutoff)) {
                return usage_error("remote %s: --cutoff needs a finite number (the distance to decide against), not '%s'",
                                   sub, optarg);
            }
            o->has_cutoff = true;
            break;
        case OPT_LABEL:
            o->label = optarg;
            break;
        case OPT_LABELS:
            o->labels_csv = optarg;
            break;
        case OPT_LABELS_FROM:
            if (strcmp(optarg, "prefix") != 0 && strcmp(optarg, "dir") != 0) {
                return usage_error("remote %s: --labels-from is prefix or dir, not '%s'", sub,
                                   optarg);
            }
            o->labels_from = optarg;
            break;
        case OPT_NAME:
            o->name = optarg;
            break;
        case OPT_WAIT:
            o->wait = true;
            break;
        case OPT_NO_WAIT:
            o->no_wait = true;
            break;
        case OPT_NO_PRUNE:
            o->no_prune = true;
            break;
        case OPT_LARGEST:
            o->largest = true;
            break;
        case OPT_DROP:
            o->drop = true;
            break;
        case OPT_MESH:
            o->mesh = optarg;
            break;
        case OPT_SHAPES:
            o->shapes = optarg;
            break;
        case 'o':
            o->out = optarg;
            break;
        case OPT_MDS:
            o->mds = optarg;
            break;
        case OPT_STATUS:
            o->status = optarg;
            break;
        case OPT_CANCEL:
            o->cancel = optarg;
            break;
        default:
            break;
        }
    }
    if (o->exhaustive && o->n0) {
        return usage_error("remote %s: --n0 and --exhaustive exclude each other", sub);
    }
    return -1;
}

/* n, n0, method into a JSON request (only what was given) */
static void
search_params(json_t *req, const ropts *o)
{
    if (o->n) {
        json_object_set_new(req, "n", json_integer(o->n));
    }
    if (o->n0) {
        json_object_set_new(req, "n0", json_integer(o->n0));
    }
    if (o->exhaustive) {
        json_object_set_new(req, "method", json_string("exhaustive"));
    }
}

static const char *
jstr(const json_t *o, const char *key)
{
    const char *s = json_string_value(json_object_get(o, key));
    return s ? s : "";
}

static double
jnum(const json_t *o, const char *key)
{
    json_t *v = json_object_get(o, key);
    return json_is_number(v) ? json_number_value(v) : NAN;
}

/* free v[0..n) and v (NULL: nothing) */
static void
strings_free(char **v, size_t n)
{
    for (size_t i = 0; v && i < n; i++) {
        free(v[i]);
    }
    free(v);
}

/* ------------------------------------------------------------ upload */

static const char upload_usage[] = "upload FILE... [--label L | --labels CSV | --labels-from "
                                   "dir|prefix] [--name N] [--wait] [--json] [--largest-component] [--drop-degenerate]";

/* poll GET /v1/shapes/{id} until every shape is ready or failed; recs[i]
 * gets the final record */
static int
wait_shapes(client *c, size_t n, json_t **recs, double poll)
{
    bool tty = isatty(2) != 0;
    double t0 = now_s();
    for (;;) {
        size_t pending = 0, ready = 0;
        for (size_t i = 0; i < n; i++) {
            const char *st = jstr(recs[i], "status");
            if (strcmp(st, "ready") == 0) {
                ready++;
                continue;
            }
            if (strcmp(st, "failed") == 0) {
                continue;
            }
            char path[128];
            snprintf(path, sizeof(path), "/v1/shapes/%s", jstr(recs[i], "id"));
            json_t *j;
            int rc = call(c, "GET", path, NULL, NULL, &j);
            if (rc != 0) {
                if (tty) {
                    fputs("\r\033[K", stderr);
                }
                return rc;
            }
            json_decref(recs[i]);
            recs[i] = j;
            st = jstr(j, "status");
            ready += strcmp(st, "ready") == 0;
            pending += strcmp(st, "ready") != 0 && strcmp(st, "failed") != 0;
        }
        if (pending == 0) {
            break;
        }
        if (tty) {
            char b[32];
            fprintf(stderr, "\r\033[Kspecl2: remote: eigen-systems %zu/%zu ready, %s", ready, n,
                    fmt_s(now_s() - t0, b, sizeof(b)));
            fflush(stderr);
        }
        sleep_s(poll);
    }
    if (tty) {
        fputs("\r\033[K", stderr);
    }
    return 0;
}

static int
remote_upload(client *c, int argc, char **argv, const ropts *o)
{
    size_t n = (size_t)(argc - optind), nrec = n; /* recs[0..nrec) */
    char **paths = argv + optind;
    if (n == 0) {
        return usage_error("remote upload needs at least one mesh FILE; usage: specl2 remote %s",
                           upload_usage);
    }
    if ((o->label != NULL) + (o->labels_csv != NULL) + (o->labels_from != NULL) > 1) {
        return usage_error("remote upload: --label, --labels and --labels-from exclude each other");
    }
    if (o->name && n > 1) {
        return usage_error("remote upload: --name names one shape, but %zu files are given (names "
                           "default to the file names)",
                           n);
    }
    int rc = 0;
    char **names = calloc(n, sizeof(char *)), **labels = calloc(n, sizeof(char *));
    json_t **recs = calloc(n, sizeof(json_t *));
    FILE *f = NULL;
    if (!names || !labels || !recs) {
        rc = EXIT_INTERNAL;
        goto done;
    }
    for (size_t i = 0; i < n; i++) {
        names[i] = o->name ? strdup(o->name) : base_name(paths[i]);
        labels[i] = !o->labels_from                      ? strdup(o->label ? o->label : "")
                    : strcmp(o->labels_from, "dir") == 0 ? dir_label(paths[i])
                                                         : prefix_label(names[i]);
        if (!names[i] || !labels[i]) {
            rc = EXIT_INTERNAL;
            goto done;
        }
    }
    if (o->labels_csv) {
        if ((rc = labels_from_csv(o->labels_csv, paths, n, names, labels)) != 0) {
            goto done;
        }
        for (size_t i = 0; i < n; i++) {
            if (!labels[i] || !labels[i][0]) {
                fprintf(stderr, "specl2: remote upload: %s has an empty label in %s\n", paths[i],
                        o->labels_csv);
                rc = EXIT_BAD_INPUT;
                goto done;
            }
        }
    }
    int refused = 0; /* the exit status of the last refused file (4xx) */
    for (size_t i = 0; i < n; i++) {
        f = fopen(paths[i], "rb");
        struct stat sb;
        if (!f || fstat(fileno(f), &sb) != 0 || !S_ISREG(sb.st_mode)) {
            fprintf(stderr, "specl2: %s: cannot read: %s\n", paths[i],
                    f ? "not a regular file" : strerror(errno));
            if (f) {
                fclose(f);
                f = NULL;
            }
            refused = EXIT_BAD_INPUT;
            continue;
        }
        char q[2048] = "", path[2100];
        query_add(c, q, sizeof(q), "name", names[i]);
        if (labels[i][0]) {
            query_add(c, q, sizeof(q), "label", labels[i]);
        }
        if (o->largest) {
            query_add(c, q, sizeof(q), "largest_component", "true");
        }
        if (o->drop) {
            query_add(c, q, sizeof(q), "drop_degenerate", "true");
        }
        snprintf(path, sizeof(path), "/v1/shapes%s", q);
        reply r;
        rc = http(c, "POST", path, "application/octet-stream", NULL, 0, f, (curl_off_t)sb.st_size,
                  &r);
        fclose(f);
        f = NULL;
        if (rc != 0) {
            goto done;
        }
        if (r.status < 200 || r.status >= 300) {
            rc = api_error(&r, "POST", "/v1/shapes", paths[i]);
            reply_free(&r);
            if (rc != EXIT_BAD_INPUT) {
                goto done; /* the server failed: the next files would fail too */
            }
            refused = rc;
            rc = 0;
            continue;
        }
        json_error_t je;
        recs[i] = json_loadb(r.body, r.len, 0, &je);
        reply_free(&r);
        if (!json_is_object(recs[i]) || !is_hex_id(jstr(recs[i], "id"), 64)) {
            fprintf(stderr, "specl2: remote: %s: the upload's answer is not a shape record\n",
                    paths[i]);
            rc = EXIT_INTERNAL;
            goto done;
        }
        /* two files of one surface are one shape (its id is the canonical
         * mesh's hash): listed once, so that the list feeds `remote job
         * --shapes @FILE`, which takes each shape once */
        size_t same = i;
        for (size_t k = 0; k < i; k++) {
            if (recs[k] && strcmp(jstr(recs[k], "id"), jstr(recs[i], "id")) == 0) {
                same = k;
                break;
            }
        }
        if (same < i) {
            fprintf(stderr, "specl2: remote: warning: %s is the same surface as %s (shape %s); listed once\n",
                    paths[i], paths[same], jstr(recs[i], "id"));
            json_decref(recs[i]);
            recs[i] = NULL;
            continue;
        }
        const char *stored = jstr(recs[i], "label");
        if (labels[i][0] && strcmp(stored, labels[i]) != 0) {
            fprintf(stderr,
                    "specl2: remote: warning: %s is stored already as shape %s with label '%s' "
                    "(not '%s'); the stored label stays (PATCH /v1/shapes/ID changes it)\n",
                    paths[i], jstr(recs[i], "id"), stored, labels[i]);
        }
        /* the server's other warnings on a surface stored already (the
         * vertex numbering that per-vertex outputs follow) */
        json_t *ws = json_object_get(recs[i], "warnings");
        for (size_t w = 0; w < json_array_size(ws); w++) {
            const char *t = json_string_value(json_array_get(ws, w));
            if (t && !strstr(t, "kept the stored label")) {
                fprintf(stderr, "specl2: remote: warning: %s: %s\n", paths[i], t);
            }
        }
        if (!o->wait && !o->json) {
            printf("%s %s %s\n", jstr(recs[i], "id"), jstr(recs[i], "status"), paths[i]);
            fflush(stdout);
        }
    }
    if (o->wait) {
        /* only the uploaded ones */
        size_t m = 0;
        for (size_t i = 0; i < n; i++) {
            if (recs[i]) {
                recs[m] = recs[i];
                paths[m] = paths[i];
                m++;
            }
        }
        nrec = m;
        if ((rc = wait_shapes(c, nrec, recs, o->poll)) != 0) {
            goto done;
        }
        for (size_t i = 0; i < nrec; i++) {
            if (strcmp(jstr(recs[i], "status"), "failed") == 0) {
                json_t *e = json_object_get(recs[i], "error");
                fprintf(stderr, "specl2: remote: %s: no eigen-system: %s (%s)\n", paths[i],
                        jstr(e, "message"), jstr(e, "code"));
                refused = EXIT_BAD_INPUT;
            }
            if (!o->json) {
                printf("%s %s %s\n", jstr(recs[i], "id"), jstr(recs[i], "status"), paths[i]);
            }
        }
    }
    if (o->json) {
        json_t *a = json_array();
        for (size_t i = 0; i < nrec; i++) {
            if (recs[i]) {
                json_object_set_new(recs[i], "file", json_string(paths[i]));
                json_array_append(a, recs[i]);
            }
        }
        if ((rc = json_print(a)) != 0) {
            goto done;
        }
    }
    rc = refused;
done:
    if (f) {
        fclose(f);
    }
    for (size_t i = 0; recs && i < nrec; i++) {
        json_decref(recs[i]);
    }
    strings_free(names, n);
    strings_free(labels, n);
    free(recs);
    return rc;
}

/* ------------------------------------------------------------ distance */

static const char distance_usage[] = "distance A B [-n 20] [--n0 4 | --exhaustive] [--json] [--cutoff T]";

static int
remote_distance(client *c, int argc, char **argv, const ropts *o)
{
    if (argc - optind != 2) {
        return usage_error("remote distance needs two shape ids A and B; usage: specl2 remote %s",
                           distance_usage);
    }
    const char *a = argv[optind], *b = argv[optind + 1];
    int rc;
    if ((rc = check_shape_arg("distance", a)) != 0 || (rc = check_shape_arg("distance", b)) != 0) {
        return rc;
    }
    json_t *req = json_pack("{s:s, s:s}", "a", a, "b", b);
    if (!req) {
        return usage_error("remote distance: shape ids must be UTF-8 text");
    }
    search_params(req, o);
    if (o->has_cutoff) {
        json_object_set_new(req, "cutoff", json_real(o->cutoff));
    }
    json_t *j;
    rc = call(c, "POST", "/v1/distance", req, NULL, &j);
    json_decref(req);
    if (rc != 0) {
        return rc;
    }
    if (o->json) {
        return json_print(j);
    }
    json_t *signs = json_object_get(j, "signs");
    int n = (int)json_integer_value(json_object_get(j, "n"));
    /* the cutoff as the user wrote it (0.1, not 0.10000000000000001) */
    int prec = 1;
    char cbuf[32] = "";
    if (json_is_true(json_object_get(j, "above_cutoff"))) {
        do {
            snprintf(cbuf, sizeof cbuf, "%.*g", prec, o->cutoff);
        } while (strtod(cbuf, NULL) != o->cutoff && ++prec <= 17);
    }
    if (cbuf[0] && json_is_null(signs)) {
        printf("d_%d(%s, %s) > %s: certified lower bound %.17g (the search stopped at --cutoff)\n", n,
               a, b, cbuf, jnum(j, "distance"));
        printf("search: %.3f s on the server\n", jnum(json_object_get(j, "timings"), "total_s"));
        json_decref(j);
        return 0;
    }
    printf("d_%d(%s, %s) = %.17g\n", n, a, b, jnum(j, "distance"));
    if (cbuf[0]) {
        /* an exact value above the cutoff: cached, or just above it (within
         * the proof's margin, so computed in full) */
        printf("above --cutoff %s (%s)\n", cbuf,
               json_is_true(json_object_get(j, "cached")) ? "the server's cached exact value" : "an exact value");
    }
    printf("ab = %.17g  ba = %.17g\n", jnum(j, "ab"), jnum(j, "ba"));
    printf("signs of %s (eigenfunctions 1..%d): ", b, n);
    for (size_t i = 0; i < json_array_size(signs); i++) {
        putchar(json_integer_value(json_array_get(signs, i)) < 0 ? '-' : '+');
    }
    json_t *t = json_object_get(j, "timings");
    bool exh = strcmp(jstr(j, "method"), "exhaustive") == 0;
    char band[32] = "";
    if (!exh) {
        snprintf(band, sizeof(band), ", n0 = %d",
                 (int)json_integer_value(json_object_get(j, "n0")));
    }
    printf("\nsearch: %s%s, %s, %.3f s on the server\n", exh ? "exhaustive" : "band-wise (FBS)",
           band, json_is_true(json_object_get(j, "cached")) ? "cached" : "computed",
           jnum(t, "total_s"));
    json_decref(j);
    return 0;
}

/* ------------------------------------------------------------ nearest */

static const char nearest_usage[] =
    "nearest (ID | --mesh FILE [--largest-component] [--drop-degenerate]) [-k 5] [-n 20] [--n0 4 | --exhaustive] [--label L] "
    "[--no-prune] [--json]";

static int
remote_nearest(client *c, int argc, char **argv, const ropts *o)
{
    int nargs = argc - optind;
    if ((o->mesh != NULL) == (nargs == 1) || nargs > 1) {
        return usage_error(
            "remote nearest needs one shape ID or --mesh FILE; usage: specl2 remote %s",
            nearest_usage);
    }
    if ((o->largest || o->drop) && !o->mesh) {
        return usage_error(o->largest ? "remote nearest: --largest-component applies to --mesh FILE, not to a stored shape"
                                      : "remote nearest: --drop-degenerate applies to --mesh FILE, not to a stored shape");
    }
    int rc;
    json_t *j = NULL;
    if (!o->mesh) {
        const char *id = argv[optind];
        if ((rc = check_shape_arg("nearest", id)) != 0) {
            return rc;
        }
        json_t *req = json_pack("{s:s}", "shape", id);
        if (!req) {
            return usage_error("remote nearest: the shape id must be UTF-8 text");
        }
        search_params(req, o);
        if (o->k) {
            json_object_set_new(req, "k", json_integer(o->k));
        }
        if (o->no_prune) {
            json_object_set_new(req, "prune", json_false());
        }
        if (o->label) {
            json_t *l = json_string(o->label);
            if (!l) {
                json_decref(req);
                return usage_error("remote nearest: --label must be UTF-8 text");
            }
            json_object_set_new(req, "label", l);
        }
        rc = call(c, "POST", "/v1/nearest", req, NULL, &j);
        json_decref(req);
    } else {
        FILE *f = fopen(o->mesh, "rb");
        struct stat sb;
        if (!f || fstat(fileno(f), &sb) != 0 || !S_ISREG(sb.st_mode)) {
            fprintf(stderr, "specl2: %s: cannot read: %s\n", o->mesh,
                    f ? "not a regular file" : strerror(errno));
            if (f) {
                fclose(f);
            }
            return EXIT_BAD_INPUT;
        }
        char q[1024] = "", path[1100], num[16];
        if (o->k) {
            snprintf(num, sizeof(num), "%d", o->k);
            query_add(c, q, sizeof(q), "k", num);
        }
        if (o->n) {
            snprintf(num, sizeof(num), "%d", o->n);
            query_add(c, q, sizeof(q), "n", num);
        }
        if (o->n0) {
            snprintf(num, sizeof(num), "%d", o->n0);
            query_add(c, q, sizeof(q), "n0", num);
        }
        if (o->exhaustive) {
            query_add(c, q, sizeof(q), "method", "exhaustive");
        }
        if (o->label) {
            query_add(c, q, sizeof(q), "label", o->label);
        }
        if (o->no_prune) {
            query_add(c, q, sizeof(q), "prune", "false");
        }
        if (o->largest) {
            query_add(c, q, sizeof(q), "largest_component", "true");
        }
        if (o->drop) {
            query_add(c, q, sizeof(q), "drop_degenerate", "true");
        }
        snprintf(path, sizeof(path), "/v1/nearest%s", q);
        reply r;
        rc = http(c, "POST", path, "application/octet-stream", NULL, 0, f, (curl_off_t)sb.st_size,
                  &r);
        fclose(f);
        if (rc != 0) {
            return rc;
        }
        if (r.status < 200 || r.status >= 300) {
            rc = api_error(&r, "POST", "/v1/nearest", o->mesh);
        } else {
            json_error_t je;
            if (!(j = json_loadb(r.body, r.len, 0, &je))) {
                fprintf(stderr, "specl2: remote: the answer to POST /v1/nearest is not JSON\n");
                rc = EXIT_INTERNAL;
            }
        }
        reply_free(&r);
    }
    if (rc != 0) {
        return rc;
    }
    if (o->json) {
        return json_print(j);
    }
    json_t *t = json_object_get(j, "timings"), *res = json_object_get(j, "results");
    bool exh = strcmp(jstr(j, "method"), "exhaustive") == 0;
    char band[32] = "";
    if (!exh) {
        snprintf(band, sizeof(band), ", n0 = %d",
                 (int)json_integer_value(json_object_get(j, "n0")));
    }
    char query[1200];
    if (o->mesh) {
        snprintf(query, sizeof(query), "%s (shape %s, %s)", o->mesh, jstr(j, "query"),
                 json_is_true(json_object_get(j, "stored")) ? "stored" : "not stored");
    } else {
        snprintf(query, sizeof(query), "%s", jstr(j, "query"));
    }
    char bounds[256] = "";
    json_t *nb = json_object_get(j, "bounds_computed"), *bl = json_object_get(j, "bound_levels");
    if (json_is_integer(nb)) {
        int len = snprintf(bounds, sizeof(bounds), ", %lld lower bounds",
                           (long long)json_integer_value(nb));
        /* per level, as the server lists them: (fold 6/32 999, fold 8/8 307, ...) */
        for (size_t l = 0; json_is_array(bl) && l < json_array_size(bl) && len > 0 &&
                           (size_t)len < sizeof(bounds);
             l++) {
            json_t *e = json_array_get(bl, l);
            len += snprintf(bounds + len, sizeof(bounds) - (size_t)len, "%s%s %lld",
                            l ? ", " : " (", jstr(e, "bound"),
                            (long long)json_integer_value(json_object_get(e, "calls")));
        }
        if (json_is_array(bl) && json_array_size(bl) > 0 && len > 0 &&
            (size_t)len + 1 < sizeof(bounds)) {
            strcat(bounds, ")");
        }
    }
    printf("# nearest to %s: n = %d, %s%s; %d candidates, %d distances computed%s, %.3f s on "
           "the server\n",
           query, (int)json_integer_value(json_object_get(j, "n")),
           exh ? "exhaustive" : "band-wise (FBS)", band,
           (int)json_integer_value(json_object_get(j, "candidates")),
           (int)json_integer_value(json_object_get(j, "computed")), bounds, jnum(t, "total_s"));
    printf("# rank\tdistance\tid\tname\tlabel\n");
    for (size_t i = 0; i < json_array_size(res); i++) {
        json_t *h = json_array_get(res, i);
        printf("%zu\t%.17g\t%s\t%s\t%s\n", i + 1, jnum(h, "distance"), jstr(h, "id"),
               jstr(h, "name"), jstr(h, "label"));
    }
    json_decref(j);
    return 0;
}

/* ------------------------------------------------------------ job */

static const char job_usage[] =
    "job (--shapes ID,ID,...|@FILE | --label L) [-n 20] [--n0 4 | --exhaustive] [-o MATRIX.csv] "
    "[--mds mds.csv [--dims 2]] [--json] [--poll S] [--no-wait] | job --status ID | job --cancel "
    "ID";

/* names and labels of the job's shapes (GET /v1/shapes/{id}); an empty
 * name becomes the id's first 12 digits */
static int
shape_names(client *c, json_t *ids, char **names, char **labels)
{
    for (size_t i = 0; i < json_array_size(ids); i++) {
        const char *id = json_string_value(json_array_get(ids, i));
        char path[128];
        snprintf(path, sizeof(path), "/v1/shapes/%.64s", id ? id : "");
        json_t *s;
        int rc = call(c, "GET", path, NULL, "the job's shapes", &s);
        if (rc != 0) {
            return rc;
        }
        const char *nm = jstr(s, "name");
        char idp[13];
        snprintf(idp, sizeof(idp), "%s", id);
        names[i] = strdup(*nm ? nm : idp);
        labels[i] = strdup(jstr(s, "label"));
        json_decref(s);
        if (!names[i] || !labels[i]) {
            return EXIT_INTERNAL;
        }
    }
    return 0;
}

/* -o and --mds of a finished job j */
static int
job_outputs(client *c, json_t *j, const ropts *o)
{
    const char *id = jstr(j, "id");
    json_t *ids = json_object_get(j, "ids"), *mat = json_object_get(j, "matrix");
    size_t m = json_array_size(ids);
    bool good = m >= 2 && json_array_size(mat) == m;
    for (size_t i = 0; good && i < m; i++) {
        json_t *row = json_array_get(mat, i);
        good = json_is_string(json_array_get(ids, i)) && json_array_size(row) == m;
        for (size_t k = 0; good && k < m; k++) {
            good = json_is_number(json_array_get(row, k));
        }
    }
    if (!good) {
        fprintf(stderr, "specl2: remote: job %s is done but its answer has no m x m matrix\n", id);
        return EXIT_INTERNAL;
    }
    int rc = 0;
    char **names = calloc(m, sizeof(char *)), **labels = calloc(m, sizeof(char *));
    double *d = malloc(m * m * sizeof(double));
    json_t *mds = NULL;
    if (!names || !labels || !d) {
        rc = EXIT_INTERNAL;
        goto done;
    }
    if ((rc = shape_names(c, ids, names, labels)) != 0) {
        goto done;
    }
    for (size_t i = 0; i < m; i++) {
        for (size_t k = 0; k < m; k++) {
            d[i * m + k] = json_number_value(json_array_get(json_array_get(mat, i), k));
        }
    }
    if (o->mds) {
        char path[128];
        snprintf(path, sizeof(path), "/v1/jobs/%.32s/mds?dims=%d", id, o->dims);
        if ((rc = call(c, "GET", path, NULL, "MDS", &mds)) != 0) {
            goto done;
        }
        json_t *pts = json_object_get(mds, "points");
        outfile of;
        FILE *f = out_open(&of, o->mds);
        if (!f) {
            rc = EXIT_BAD_INPUT;
            goto done;
        }
        int dims = (int)json_integer_value(json_object_get(mds, "dims"));
        fputs("name,label", f);
        for (int a = 0; a < dims; a++) {
            fprintf(f, ",x%d", a + 1);
        }
        fputc('\n', f);
        for (size_t i = 0; i < json_array_size(pts); i++) {
            json_t *p = json_array_get(pts, i), *xy = json_object_get(p, "coords");
            /* the names of the matrix: the points come in the job's order */
            const char *pid = jstr(p, "id");
            size_t row =
                i < m && strcmp(pid, json_string_value(json_array_get(ids, i))) == 0 ? i : m;
            csv_field(f, row < m ? names[row] : jstr(p, "name"));
            fputc(',', f);
            csv_field(f, row < m ? labels[row] : jstr(p, "label"));
            for (size_t a = 0; a < json_array_size(xy); a++) {
                fprintf(f, ",%.17g", json_number_value(json_array_get(xy, a)));
            }
            fputc('\n', f);
        }
        if ((rc = out_close(&of)) != 0) {
            goto done;
        }
    }
    if (o->json) {
        json_t *jn = json_array(), *jl = json_array();
        for (size_t i = 0; i < m; i++) {
            json_array_append_new(jn, json_string(names[i]));
            json_array_append_new(jl, json_string(labels[i]));
        }
        json_object_set_new(j, "names", jn);
        json_object_set_new(j, "labels", jl);
        if (mds) {
            json_object_set(j, "mds", mds);
        }
        if (o->out && (rc = matrix_csv_output(o->out, m, names, labels, d, false)) != 0) {
            goto done;
        }
        rc = json_print(json_incref(j));
        goto done;
    }
    if (!o->out) {
        rc = matrix_csv_output("-", m, names, labels, d, false);
        goto done;
    }
    if ((rc = matrix_csv_output(o->out, m, names, labels, d, false)) != 0) {
        goto done;
    }
    json_t *params = json_object_get(j, "params"), *prog = json_object_get(j, "progress");
    bool exh = strcmp(jstr(params, "method"), "exhaustive") == 0;
    char band[32] = "", b[32];
    if (!exh) {
        snprintf(band, sizeof(band), ", n0 = %d",
                 (int)json_integer_value(json_object_get(params, "n0")));
    }
    printf("# %zu shapes, %zu pairs, %s, n = %d%s: job %s, %s on the server; wrote %s%s%s\n", m,
           m * (m - 1) / 2, exh ? "exhaustive" : "fbs",
           (int)json_integer_value(json_object_get(params, "n")), band, id,
           fmt_s(jnum(prog, "elapsed_s"), b, sizeof(b)), o->out, o->mds ? " and " : "",
           o->mds ? o->mds : "");
    fflush(stdout);
    rc = matrix_csv_output(NULL, m, names, labels, d, true); /* the evaluation */
done:
    strings_free(names, m);
    strings_free(labels, m);
    free(d);
    json_decref(mds);
    return rc;
}

/* One progress line of a job. bar: for a terminal of that many columns
 * (0: not a terminal): the job id shortened, a bar filling what is left,
 * never longer than a line so that \r rewrites it cleanly. */
static void
job_line(const json_t *j, char *buf, size_t cap, int bar)
{
    json_t *p = json_object_get(j, "progress");
    long done = (long)json_integer_value(json_object_get(p, "done"));
    long total = (long)json_integer_value(json_object_get(p, "total"));
    double frac = total > 0 ? (double)done / (double)total : 0;
    char e[32], l[32], tail[160];
    snprintf(tail, sizeof(tail), "%ld/%ld pairs (%.0f%%), %s elapsed, %s left", done, total,
             100 * frac, fmt_s(jnum(p, "elapsed_s"), e, sizeof(e)),
             fmt_s(jnum(p, "remaining_s"), l, sizeof(l)));
    if (!bar) {
        snprintf(buf, cap, "specl2: remote: job %s %s: %s", jstr(j, "id"), jstr(j, "status"), tail);
        return;
    }
    int len = snprintf(buf, cap, "specl2: job %.8s %s ", jstr(j, "id"), jstr(j, "status"));
    /* the bar keeps its width while the numbers grow */
    int widest =
        snprintf(NULL, 0, "%ld/%ld pairs (100%%), 00:00 min elapsed, 00:00 min left", total, total);
    int w = bar - 1 - len - widest - 3;
    w = w > 40 ? 40 : w;
    if (w >= 5 && (size_t)len + (size_t)w + 3 < cap) {
        int full = (int)(frac * w);
        buf[len++] = '[';
        for (int i = 0; i < w; i++) {
            buf[len++] = i < full ? '#' : '-';
        }
        buf[len++] = ']';
        buf[len++] = ' ';
        buf[len] = '\0';
    }
    snprintf(buf + len, cap - (size_t)len, "%s", tail);
    if (bar > 1 && strlen(buf) > (size_t)bar - 1) {
        buf[bar - 1] = '\0';
    }
}

/* columns of the terminal on stderr, 0 when stderr is not a terminal */
static int
term_columns(void)
{
    if (!isatty(2)) {
        return 0;
    }
    struct winsize ws;
    if (ioctl(2, TIOCGWINSZ, &ws) == 0 && ws.ws_col > 0) {
        return ws.ws_col;
    }
    return 80;
}

/* poll GET /v1/jobs/{id} until it has finished; *j is the last answer */
static int
job_wait(client *c, json_t **j, double poll)
{
    int cols = term_columns();
    bool tty = cols > 0;
    int last_step = -1;
    char line[512], path[64];
    snprintf(path, sizeof(path), "/v1/jobs/%.32s", jstr(*j, "id"));
    for (;;) {
        const char *st = jstr(*j, "status");
        if (strcmp(st, "queued") != 0 && strcmp(st, "running") != 0) {
            break;
        }
        job_line(*j, line, sizeof(line), cols);
        if (tty) {
            fprintf(stderr, "\r\033[K%s", line);
            fflush(stderr);
        } else {
            json_t *p = json_object_get(*j, "progress");
            json_int_t total = json_integer_value(json_object_get(p, "total"));
            int step =
                total > 0 ? (int)(10 * json_integer_value(json_object_get(p, "done")) / total) : 0;
            if (step != last_step) {
                fprintf(stderr, "%s\n", line);
                last_step = step;
            }
        }
        sleep_s(poll);
        json_t *next;
        int rc = call(c, "GET", path, NULL, NULL, &next);
        if (rc != 0) {
            if (tty) {
                fputs("\r\033[K", stderr);
            }
            return rc;
        }
        json_decref(*j);
        *j = next;
    }
    if (tty) {
        fputs("\r\033[K", stderr);
    }
    job_line(*j, line, sizeof(line), 0);
    fprintf(stderr, "%s\n", line);
    return 0;
}

static int
job_finished(client *c, json_t *j, const ropts *o)
{
    const char *st = jstr(j, "status");
    if (strcmp(st, "done") == 0) {
        return job_outputs(c, j, o);
    }
    json_t *e = json_object_get(j, "error");
    if (o->json) {
        json_print(json_incref(j));
    }
    fprintf(stderr, "specl2: remote: job %s %s%s%s\n", jstr(j, "id"), st, e ? ": " : "",
            e ? jstr(e, "message") : "");
    return EXIT_INTERNAL;
}

/* --shapes ID,ID,... or @FILE: the first word of every line of FILE (the
 * output of `remote upload`; "-": stdin; lines starting with # are skipped) */
static int
shapes_arg(const char *arg, json_t **out)
{
    json_t *ids = json_array();
    if (arg[0] == '@') {
        const char *path = arg + 1;
        FILE *f = strcmp(path, "-") == 0 ? stdin : fopen(path, "r");
        size_t cap = 0;
        ssize_t len;
        char *line = NULL;
        if (!f) {
            fprintf(stderr, "specl2: %s: cannot read: %s\n", path, strerror(errno));
            json_decref(ids);
            return EXIT_BAD_INPUT;
        }
        int lineno = 0;
        while ((len = getline(&line, &cap, f)) >= 0) {
            lineno++;
            size_t b = strspn(line, " \t"), e = b + strcspn(line + b, " \t\r\n");
            if (e == b || line[b] == '#') {
                continue;
            }
            line[e] = '\0';
            if (!is_hex_id(line + b, 64)) {
                fprintf(stderr,
                        "specl2: %s:%d: '%.80s' is not a shape id (64 hex digits, the first "
                        "word of a `specl2 remote upload` line)\n",
                        path, lineno, line + b);
                free(line);
                if (f != stdin) {
                    fclose(f);
                }
                json_decref(ids);
                return EXIT_BAD_INPUT;
            }
            json_array_append_new(ids, json_string(line + b));
        }
        free(line);
        if (f != stdin) {
            fclose(f);
        }
    } else {
        for (const char *s = arg; *s;) {
            const char *e = strchr(s, ',');
            size_t len = e ? (size_t)(e - s) : strlen(s);
            json_t *v = json_stringn(s, len);
            if (!v || len == 0) {
                json_decref(v);
                json_decref(ids);
                return usage_error("remote job: --shapes takes shape ids separated by commas, "
                                   "without empty entries, or @FILE");
            }
            json_array_append_new(ids, v);
            s += len + (e != NULL);
        }
    }
    *out = ids;
    return 0;
}

static int
remote_job(client *c, int argc, char **argv, const ropts *o)
{
    if (argc - optind != 0) {
        return usage_error("remote job: unexpected argument '%s'; usage: specl2 remote %s",
                           argv[optind], job_usage);
    }
    int modes = (o->shapes || o->label) + (o->status != NULL) + (o->cancel != NULL);
    if (modes != 1 || (o->shapes && o->label)) {
        return usage_error("remote job needs exactly one of --shapes, --label, --status and "
                           "--cancel; usage: specl2 remote %s",
                           job_usage);
    }
    const char *given = o->status ? o->status : o->cancel;
    if (given && !is_hex_id(given, 32)) {
        return usage_error("remote job: '%s' is not a job id (32 hex digits, printed when the job "
                           "starts)",
                           given);
    }
    if (given && (o->n || o->n0 || o->exhaustive || o->no_wait)) {
        return usage_error("remote job: -n, --n0, --exhaustive and --no-wait apply to a new job, "
                           "not to --status or --cancel");
    }
    json_t *j = NULL;
    int rc;
    char path[64];
    if (o->cancel) {
        snprintf(path, sizeof(path), "/v1/jobs/%s", o->cancel);
        if ((rc = call(c, "DELETE", path, NULL, NULL, &j)) != 0) {
            return rc;
        }
        if (o->json) {
            return json_print(j);
        }
        json_t *p = json_object_get(j, "progress");
        printf("job %s %s (%lld of %lld pairs were done)\n", o->cancel, jstr(j, "status"),
               (long long)json_integer_value(json_object_get(p, "done")),
               (long long)json_integer_value(json_object_get(p, "total")));
        json_decref(j);
        return 0;
    }
    if (o->status) {
        snprintf(path, sizeof(path), "/v1/jobs/%s", o->status);
        if ((rc = call(c, "GET", path, NULL, NULL, &j)) != 0) {
            return rc;
        }
        const char *st = jstr(j, "status");
        if (strcmp(st, "done") == 0 && (o->out || o->mds || o->json)) {
            rc = job_outputs(c, j, o);
        } else if (o->json) {
            rc = json_print(json_incref(j));
        } else {
            char line[512];
            job_line(j, line, sizeof(line), 0);
            printf("%s\n", line + strlen("specl2: remote: "));
            json_t *e = json_object_get(j, "error");
            if (e) {
                printf("error: %s (%s)\n", jstr(e, "message"), jstr(e, "code"));
            }
        }
        json_decref(j);
        return rc;
    }
    /* a new matrix job */
    json_t *req = json_pack("{s:s}", "type", "matrix");
    if (o->label) {
        json_t *l = json_string(o->label);
        if (!l) {
            json_decref(req);
            return usage_error("remote job: --label must be UTF-8 text");
        }
        json_object_set_new(req, "label", l);
    } else {
        json_t *ids = NULL;
        if ((rc = shapes_arg(o->shapes, &ids)) != 0) {
            json_decref(req);
            return rc;
        }
        json_object_set_new(req, "shapes", ids);
    }
    search_params(req, o);
    rc = call(c, "POST", "/v1/jobs", req, NULL, &j);
    json_decref(req);
    if (rc != 0) {
        return rc;
    }
    json_t *p = json_object_get(j, "progress");
    long long total = (long long)json_integer_value(json_object_get(p, "total"));
    fprintf(stderr, "specl2: remote: job %s started: %lld pair%s\n", jstr(j, "id"), total,
            total == 1 ? "" : "s");
    if (o->no_wait) {
        if (o->json) {
            return json_print(j);
        }
        printf("%s\n", jstr(j, "id"));
        json_decref(j);
        return 0;
    }
    if ((rc = job_wait(c, &j, o->poll)) == 0) {
        rc = job_finished(c, j, o);
    }
    json_decref(j);
    return rc;
}

/* ------------------------------------------------------------ dispatch */

static const char remote_usage[] =
    "usage: specl2 remote SUBCOMMAND [--server URL] [--token T] ...\n"
    "  upload FILE... [--label L | --labels CSV | --labels-from dir|prefix] [--name N] [--wait]\n"
    "      [--json]\n"
    "  distance A B [-n 20] [--n0 4 | --exhaustive] [--json] [--cutoff T]\n"
    "  nearest (ID | --mesh FILE) [-k 5] [-n 20] [--n0 4 | --exhaustive] [--label L] [--no-prune]\n"
    "      [--json]\n"
    "  job (--shapes ID,ID,...|@FILE | --label L) [-n 20] [--n0 4 | --exhaustive] [-o MATRIX.csv]\n"
    "      [--mds mds.csv [--dims 2]] [--json] [--poll S] [--no-wait]\n"
    "  job --status ID [-o MATRIX.csv] [--mds mds.csv] [--json] | job --cancel ID\n"
    "--server defaults to $SPECL2_SERVER, else " DEFAULT_SERVER "; --token to $SPECL2_TOKEN\n";

int
cmd_remote(int argc, char **argv)
{
    if (argc < 2 || strcmp(argv[1], "help") == 0 || strcmp(argv[1], "--help") == 0 ||
        strcmp(argv[1], "-h") == 0) {
        fputs(remote_usage, argc < 2 ? stderr : stdout);
        return argc < 2 ? EXIT_BAD_INPUT : 0;
    }
    static const int up_opts[] = {OPT_LABEL, OPT_LABELS, OPT_LABELS_FROM, OPT_NAME,
                                  OPT_WAIT,  OPT_JSON,   OPT_POLL,        OPT_LARGEST, OPT_DROP, 0};
    static const int dist_opts[] = {'n', OPT_N0, OPT_EXHAUSTIVE, OPT_JSON, OPT_CUTOFF, 0};
    static const int near_opts[] = {
        'n', 'k', OPT_N0, OPT_EXHAUSTIVE, OPT_LABEL, OPT_MESH, OPT_NO_PRUNE, OPT_JSON, OPT_LARGEST, OPT_DROP, 0};
    static const int job_opts[] = {'n',        OPT_N0,     OPT_EXHAUSTIVE, OPT_LABEL, OPT_SHAPES,
                                   'o',        OPT_MDS,    OPT_DIMS,       OPT_JSON,  OPT_POLL,
                                   OPT_STATUS, OPT_CANCEL, OPT_NO_WAIT,    0};
    static const struct {
        const char *name;
        const int *opts;
        const char *usage;
        int (*fn)(client *c, int argc, char **argv, const ropts *o);
    } subs[] = {
        {"upload", up_opts, upload_usage, remote_upload},
        {"distance", dist_opts, distance_usage, remote_distance},
        {"nearest", near_opts, nearest_usage, remote_nearest},
        {"job", job_opts, job_usage, remote_job},
    };
    argc--;
    argv++;
    for (size_t i = 0; i < sizeof(subs) / sizeof(subs[0]); i++) {
        if (strcmp(argv[0], subs[i].name) != 0) {
            continue;
        }
        ropts o;
        optind = 1;
        int rc = parse_opts(argc, argv, subs[i].opts, subs[i].usage, &o);
        if (rc >= 0) {
            return rc;
        }
        client c;
        if ((rc = client_init(&c, o.server, o.token)) != 0) {
            return rc;
        }
        rc = subs[i].fn(&c, argc, argv, &o);
        client_finish(&c);
        return rc;
    }
    return usage_error("unknown remote subcommand '%s' (upload, distance, nearest, job)", argv[0]);
}
