/* Data-driven error cases: every folder tests/data/invalid/<case>/ holds
 *   input   the bytes to read (any format; read with sl2_mesh_read_buffer
 *           under the name "input", so messages do not depend on paths)
 *   error   line 1: the status name (sl2_status_name), line 2: err->where,
 *           line 3: err->message, all exact
 *   opts    optional: lines "max_vertices N", "max_faces N",
 *           "largest_component 0|1"
 * The test fails if a case fails, if a folder lacks input or error, or if
 * there are fewer than 30 cases. See tests/data/invalid/README.md.
 * SL2_INVALID_SHOW=1 prints what each case produces (for writing new cases).
 */
#define _GNU_SOURCE
#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "sl2/sl2.h"
#include "tap.h"

#define MIN_CASES 30

static bool
read_line(FILE *f, char *buf, size_t n)
{
    if (!fgets(buf, (int)n, f)) {
        buf[0] = '\0';
        return false;
    }
    buf[strcspn(buf, "\r\n")] = '\0';
    return true;
}

static bool
read_opts(const char *dir, sl2_mesh_opts *o)
{
    char path[1024], line[256];
    if (snprintf(path, sizeof path, "%s/opts", dir) >= (int)sizeof path) {
        return false;
    }
    FILE *f = fopen(path, "r");
    if (!f) {
        return true;
    }
    bool ok = true;
    while (read_line(f, line, sizeof line)) {
        unsigned long long v;
        if (line[0] == '\0' || line[0] == '#') {
            continue;
        }
        if (sscanf(line, "max_vertices %llu", &v) == 1) {
            o->max_vertices = (size_t)v;
        } else if (sscanf(line, "max_faces %llu", &v) == 1) {
            o->max_faces = (size_t)v;
        } else if (sscanf(line, "largest_component %llu", &v) == 1) {
            o->largest_component = v != 0;
        } else {
            ok = false;
        }
    }
    fclose(f);
    return ok;
}

static int
cmp_str(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

static void
run_case(const char *root, const char *name, bool show)
{
    char dir[1024], path[1100], want_code[64], want_where[256], want_msg[1024];
    if (snprintf(dir, sizeof dir, "%s/%s", root, name) >= (int)sizeof dir ||
        snprintf(path, sizeof path, "%s/input", dir) >= (int)sizeof path) {
        tap_ok(false, "%s: path too long", name);
        return;
    }
    sl2_mesh_opts o;
    sl2_mesh_opts_init(&o);
    if (!tap_ok(read_opts(dir, &o), "%s: opts file understood", name)) {
        return;
    }
    struct stat sb;
    if (!tap_ok(stat(path, &sb) == 0, "%s: has an input file", name)) {
        return;
    }
    size_t size = 0;
    char *data = sb.st_size > 0 ? tap_slurp(path, &size) : NULL;
    /* An exact-size copy, so reads past the end are caught by ASan/valgrind. */
    char *copy = malloc(size ? size : 1);
    if (size) {
        memcpy(copy, data, size);
    }
    free(data);

    sl2_mesh *m = NULL;
    sl2_error err;
    sl2_error_clear(&err);
    sl2_status st = sl2_mesh_read_buffer(copy, size, "input", &o, &m, &err);
    free(copy);
    snprintf(path, sizeof path, "%s/error", dir);
    if (show) {
        tap_diag("case %s", name);
        tap_diag("%s", sl2_status_name(st));
        tap_diag("%s", err.where);
        tap_diag("%s", err.message);
    }
    FILE *f = fopen(path, "r");
    if (!tap_ok(f != NULL, "%s: has an error file", name)) {
        sl2_mesh_destroy(m);
        return;
    }
    read_line(f, want_code, sizeof want_code);
    read_line(f, want_where, sizeof want_where);
    read_line(f, want_msg, sizeof want_msg);
    fclose(f);

    tap_ok(st != SL2_OK && m == NULL, "%s: rejected", name);
    tap_str(sl2_status_name(st), want_code, "%s: status", name);
    tap_str(err.where, want_where, "%s: where", name);
    tap_str(err.message, want_msg, "%s: message", name);
    sl2_mesh_destroy(m);
}

int
main(void)
{
    char root[1024];
    snprintf(root, sizeof root, "%s", tap_testdata("invalid"));
    bool show = getenv("SL2_INVALID_SHOW") != NULL;
    DIR *d = opendir(root);
    if (!tap_ok(d != NULL, "opendir %s", root)) {
        return tap_done();
    }
    char **names = NULL;
    size_t n = 0, cap = 0;
    struct dirent *e;
    while ((e = readdir(d))) {
        char p[1300];
        struct stat sb;
        snprintf(p, sizeof p, "%s/%s", root, e->d_name);
        if (e->d_name[0] == '.' || stat(p, &sb) != 0 || !S_ISDIR(sb.st_mode)) {
            continue;
        }
        if (n == cap) {
            cap = cap ? 2 * cap : 64;
            names = realloc(names, cap * sizeof(*names));
        }
        names[n++] = strdup(e->d_name);
    }
    closedir(d);
    qsort(names, n, sizeof(*names), cmp_str);
    tap_ok(n >= MIN_CASES, "%zu cases in tests/data/invalid (at least %d)", n, MIN_CASES);
    for (size_t i = 0; i < n; i++) {
        run_case(root, names[i], show);
        free(names[i]);
    }
    free(names);
    return tap_done();
}
