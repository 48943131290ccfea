/* server/config.c: settings, their defaults and the `key = value` file.
 *
 * Precedence: built-in defaults < --config FILE < command-line options.
 * Every key is listed once in `keys` below with its range; etc/specl2d.conf
 * documents each one at its default (tests/integration checks that the two
 * agree: starting with that file must change nothing).
 */
#include <arpa/inet.h>
#include <ctype.h>
#include <errno.h>
#include <limits.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "specl2d.h"

config g_cfg;

void
config_defaults(config *c)
{
    memset(c, 0, sizeof *c);
    snprintf(c->listen_addr, sizeof c->listen_addr, "127.0.0.1");
    c->listen_port = 8080;
    snprintf(c->db_path, sizeof c->db_path, "./specl2.db");
    c->port_file[0] = '\0';
    c->http_threads = 4;
    c->workers = 2;
    c->queue_size = 64;
    c->k_max = 100;
    c->lumped_mass = false;
    c->max_n = 64;
    c->max_results = 100;
    c->max_job_shapes = 500;
    c->max_body_bytes = (size_t)256 << 20;
    c->max_vertices = 1000000;
    c->max_faces = 2000000;
    c->max_queued_shapes = 10000;
    c->request_timeout_s = 60;
    c->connection_timeout_s = 60;
    c->max_connections = 4096;
    c->max_connections_per_ip = 256;
    c->max_bodies_bytes = (size_t)1024 << 20;
    c->max_answers_bytes = (size_t)1024 << 20;
    c->auth_reads = false;
    c->cache_bytes = (size_t)1024 << 20;
    c->cache_indexes = true;
    c->distance_threads = 1;
    c->job_threads = 0;
    c->nearest_bound_max_n = 0;
    c->nearest_fold_bounds = true;
    c->nearest_threads = 0;
    c->fold_store_n = 20;
    c->retry_after_s = 2;
    c->busy_timeout_ms = 10000;
    c->log_level = LOG_INFO;
}

enum ktype { K_INT, K_SIZE, K_LONG, K_BOOL, K_DOUBLE, K_STR, K_LISTEN, K_LEVEL, K_MB };

typedef struct key {
    const char *name;
    enum ktype type;
    size_t off;
    double lo, hi; /* numeric range */
    size_t strcap;
} key;

#define F(field) offsetof(config, field)
static const key keys[] = {
    {"listen", K_LISTEN, 0, 0, 0, 0},
    {"db", K_STR, F(db_path), 0, 0, sizeof(((config *)0)->db_path)},
    {"port_file", K_STR, F(port_file), 0, 0, sizeof(((config *)0)->port_file)},
    {"http_threads", K_INT, F(http_threads), 1, 256, 0},
    {"workers", K_INT, F(workers), 1, 256, 0},
    {"queue_size", K_INT, F(queue_size), 1, 1000000, 0},
    {"k_max", K_INT, F(k_max), 2, 1000, 0},
    {"lumped_mass", K_BOOL, F(lumped_mass), 0, 0, 0},
    {"max_n", K_INT, F(max_n), 1, SL2_MAX_DIM, 0},
    {"max_results", K_INT, F(max_results), 1, 1000000, 0},
    {"max_job_shapes", K_INT, F(max_job_shapes), 2, 100000, 0},
    {"max_body_bytes", K_SIZE, F(max_body_bytes), 1024, 1e12, 0},
    {"max_vertices", K_SIZE, F(max_vertices), 3, 1e9, 0},
    {"max_faces", K_SIZE, F(max_faces), 1, 2e9, 0},
    {"max_queued_shapes", K_LONG, F(max_queued_shapes), 1, 1e12, 0},
    {"request_timeout_s", K_DOUBLE, F(request_timeout_s), 0.001, 86400, 0},
    {"connection_timeout_s", K_INT, F(connection_timeout_s), 1, 86400, 0},
    {"max_connections", K_INT, F(max_connections), 16, 1000000, 0},
    {"max_connections_per_ip", K_INT, F(max_connections_per_ip), 1, 1000000, 0},
    {"max_bodies_mb", K_MB, F(max_bodies_bytes), 1, 1e7, 0},
    {"max_answers_mb", K_MB, F(max_answers_bytes), 1, 1e7, 0},
    {"auth_reads", K_BOOL, F(auth_reads), 0, 0, 0},
    {"cache_mb", K_MB, F(cache_bytes), 0, 1e7, 0},
    {"cache_indexes", K_BOOL, F(cache_indexes), 0, 0, 0},
    {"distance_threads", K_INT, F(distance_threads), 0, 256, 0},
    {"job_threads", K_INT, F(job_threads), 0, 256, 0},
    {"nearest_bound_max_n", K_INT, F(nearest_bound_max_n), 0, 16, 0},
    {"nearest_fold_bounds", K_BOOL, F(nearest_fold_bounds), 0, 0, 0},
    {"nearest_threads", K_INT, F(nearest_threads), 0, 256, 0},
    {"fold_store_n", K_INT, F(fold_store_n), 0, SL2_MAX_DIM, 0},
    {"retry_after_s", K_INT, F(retry_after_s), 1, 3600, 0},
    {"busy_timeout_ms", K_INT, F(busy_timeout_ms), 0, 600000, 0},
    {"log_level", K_LEVEL, F(log_level), 0, 0, 0},
};
#undef F

int
config_parse_listen(config *c, const char *text, char *msg, size_t msglen)
{
    const char *colon = strrchr(text, ':');
    if (!colon || colon == text || (size_t)(colon - text) >= sizeof c->listen_addr) {
        snprintf(msg, msglen, "listen address '%s' is not ADDR:PORT (e.g. 127.0.0.1:8080)", text);
        return -1;
    }
    char *end;
    errno = 0;
    long port = strtol(colon + 1, &end, 10);
    if (errno || end == colon + 1 || *end || port < 0 || port > 65535) {
        snprintf(msg, msglen, "listen port in '%s' must be 0..65535 (0 picks a free port)", text);
        return -1;
    }
    char addr[64];
    memcpy(addr, text, (size_t)(colon - text));
    addr[colon - text] = '\0';
    struct in_addr ia; /* inet_pton is strict: no sign, space or missing part (sscanf's %u took "+127") */
    if (inet_pton(AF_INET, addr, &ia) != 1) {
        snprintf(msg, msglen, "listen address '%s' is not a dotted IPv4 address", addr);
        return -1;
    }
    snprintf(c->listen_addr, sizeof c->listen_addr, "%s", addr);
    c->listen_port = (int)port;
    return 0;
}

int
config_set(config *c, const char *name, const char *value, char *msg, size_t msglen)
{
    const key *k = NULL;
    for (size_t i = 0; i < sizeof keys / sizeof keys[0]; i++) {
        if (strcmp(keys[i].name, name) == 0) {
            k = &keys[i];
            break;
        }
    }
    if (!k) {
        snprintf(msg, msglen, "unknown setting '%s' (see etc/specl2d.conf for the list)", name);
        return -1;
    }
    char *base = (char *)c;
    char *end;
    switch (k->type) {
    case K_LISTEN:
        return config_parse_listen(c, value, msg, msglen);
    case K_STR:
        if ((value[0] == '"' || value[0] == '\'') && strlen(value) >= 2 && value[strlen(value) - 1] == value[0]) {
            snprintf(msg, msglen, "%s: values are written without quotes (%s = %.*s)", name, name,
                     (int)(strlen(value) - 2 > 200 ? 200 : strlen(value) - 2), value + 1);
            return -1;
        }
        if (strcmp(name, "db") == 0 && value[0] == '\0') {
            snprintf(msg, msglen, "db must name the database file (default ./specl2.db), not be empty");
            return -1;
        }
        if (strlen(value) >= k->strcap) {
            snprintf(msg, msglen, "%s is longer than %zu characters", name, k->strcap - 1);
            return -1;
        }
        snprintf(base + k->off, k->strcap, "%s", value);
        return 0;
    case K_BOOL:
        if (strcmp(value, "yes") == 0 || strcmp(value, "true") == 0 || strcmp(value, "1") == 0) {
            *(bool *)(base + k->off) = true;
        } else if (strcmp(value, "no") == 0 || strcmp(value, "false") == 0 ||
                   strcmp(value, "0") == 0) {
            *(bool *)(base + k->off) = false;
        } else {
            snprintf(msg, msglen, "%s must be yes or no, not '%s'", name, value);
            return -1;
        }
        return 0;
    case K_LEVEL: {
        int l = log_level_parse(value);
        if (l < 0) {
            snprintf(msg, msglen, "log_level must be error, warn, info or debug, not '%s'", value);
            return -1;
        }
        *(int *)(base + k->off) = l;
        return 0;
    }
    default:
        break;
    }
    /* plain decimal only (strtod would take 0x10, 1e6, inf): a whole
     * number is digits with an optional sign, a real number also a point
     * and an exponent */
    bool whole = k->type != K_DOUBLE;
    const char *q = value + (value[0] == '-' || value[0] == '+');
    bool digits = isdigit((unsigned char)*q) || (!whole && q[0] == '.' && isdigit((unsigned char)q[1]));
    for (; *q && digits; q++) {
        digits = isdigit((unsigned char)*q) || (!whole && strchr(".eE+-", *q) != NULL);
    }
    errno = 0;
    double v = strtod(value, &end);
    if (!digits || errno || end == value || *end || !(v >= k->lo && v <= k->hi)) {
        snprintf(msg, msglen, "%s must be a %snumber in [%g, %g], not '%s'", name,
                 whole ? "whole " : "", k->lo, k->hi, value);
        return -1;
    }
    if (k->type != K_DOUBLE && v != (double)(long long)v) {
        snprintf(msg, msglen, "%s must be a whole number, not '%s'", name, value);
        return -1;
    }
    switch (k->type) {
    case K_INT: *(int *)(base + k->off) = (int)v; break;
    case K_LONG: *(long *)(base + k->off) = (long)v; break;
    case K_SIZE: *(size_t *)(base + k->off) = (size_t)v; break;
    case K_MB: *(size_t *)(base + k->off) = (size_t)v << 20; break;
    case K_DOUBLE: *(double *)(base + k->off) = v; break;
    default: break;
    }
    return 0;
}

static char *
trim(char *s)
{
    while (isspace((unsigned char)*s)) {
        s++;
    }
    size_t n = strlen(s);
    while (n > 0 && isspace((unsigned char)s[n - 1])) {
        s[--n] = '\0';
    }
    return s;
}

int
config_load_file(config *c, const char *path, char *msg, size_t msglen)
{
    FILE *f = fopen(path, "r");
    if (!f) {
        snprintf(msg, msglen, "cannot open config file %s: %s", path, strerror(errno));
        return -1;
    }
    char line[8192];
    int lineno = 0;
    int rc = 0;
    /* the line each key was set on: a second setting is a mistake (which
     * one was meant?), not a silent override */
    int seen[sizeof keys / sizeof keys[0]] = {0};
    while (fgets(line, sizeof line, f)) {
        lineno++;
        size_t len = strlen(line);
        if (len == sizeof line - 1 && line[len - 1] != '\n') {
            snprintf(msg, msglen, "%s:%d: line longer than %zu characters", path, lineno,
                     sizeof line - 2);
            rc = -1;
            break;
        }
        char *hash = strchr(line, '#');
        if (hash) {
            *hash = '\0';
        }
        char *s = trim(line);
        if (*s == '\0') {
            continue;
        }
        char *eq = strchr(s, '=');
        if (!eq) {
            snprintf(msg, msglen, "%s:%d: expected 'key = value', got '%s'", path, lineno, s);
            rc = -1;
            break;
        }
        *eq = '\0';
        char *k = trim(s);
        char *v = trim(eq + 1);
        for (size_t i = 0; i < sizeof keys / sizeof keys[0]; i++) {
            if (strcmp(keys[i].name, k) == 0) {
                if (seen[i]) {
                    snprintf(msg, msglen, "%s:%d: %s is set again (first on line %d); keep one", path,
                             lineno, k, seen[i]);
                    rc = -1;
                }
                seen[i] = lineno;
                break;
            }
        }
        if (rc != 0) {
            break;
        }
        char sub[512];
        if (config_set(c, k, v, sub, sizeof sub) != 0) {
            snprintf(msg, msglen, "%s:%d: %s", path, lineno, sub);
            rc = -1;
            break;
        }
    }
    if (rc == 0 && ferror(f)) {
        /* a directory opens, then fails to read (EISDIR): not an empty file */
        snprintf(msg, msglen, "cannot read config file %s: %s", path, strerror(errno));
        rc = -1;
    }
    fclose(f);
    return rc;
}
