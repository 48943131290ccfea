/* clients/common.c: helpers shared by the specl2 commands (see cli.h). */
#define _GNU_SOURCE
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <jansson.h>

#include "sl2/sl2.h"
#include "cli.h"

/* ------------------------------------------------------------ reporting */

int
status_exit(sl2_status s)
{
    switch (s) {
    case SL2_OK:
        return 0;
    case SL2_ENOMEM:
    case SL2_EINTERNAL:
        return EXIT_INTERNAL;
    default:
        return EXIT_BAD_INPUT;
    }
}

/* One line: "specl2: PLACE: message". PLACE is err->where when it already
 * names the file, else the file followed by where. */
int
fail(const char *file, const sl2_error *err)
{
    const char *w = err->where, *msg = err->message;
    if (file && strncmp(msg, file, strlen(file)) == 0) {
        /* the message already starts with the place ("bunny.off:12: ...") */
        fprintf(stderr, "specl2: %s\n", msg);
    } else if (file && *w && strncmp(w, file, strlen(file)) == 0) {
        fprintf(stderr, "specl2: %s: %s\n", w, msg);
    } else if (file) {
        fprintf(stderr, "specl2: %s: %s\n", file, msg);
    } else {
        fprintf(stderr, "specl2: %s\n", msg);
    }
    if (err->code == SL2_EINTERNAL || err->code == SL2_ENOMEM) {
        fprintf(stderr, "specl2: (%s, raised at %s:%d)\n", sl2_status_name(err->code),
                err->src_file ? err->src_file : "?", err->src_line);
    }
    return status_exit(err->code);
}

int
usage_error(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "specl2: ");
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "; see `specl2 help`\n");
    va_end(ap);
    return EXIT_BAD_INPUT;
}

int
option_error(const char *cmd, int c, char **argv)
{
    /* the option as typed: a long one up to its '=', a short one from optopt
     * (inside a cluster such as -xk, argv[optind - 1] is not the option) */
    char opt[72];
    const char *a = optind > 0 ? argv[optind - 1] : "";
    if (strncmp(a, "--", 2) == 0) {
        size_t l = strcspn(a, "=");
        snprintf(opt, sizeof(opt), "%.*s", (int)(l < 64 ? l : 64), a);
    } else if (optopt > ' ' && optopt < 127) {
        snprintf(opt, sizeof(opt), "-%c", optopt);
    } else {
        snprintf(opt, sizeof(opt), "%.64s", a);
    }
    fprintf(stderr, "specl2: %s: %s '%s'; see `specl2 %s --help`\n", cmd,
            c == ':' ? "missing value for option" : "unknown option", opt, cmd);
    return EXIT_BAD_INPUT;
}

bool
parse_int(const char *s, int lo, int hi, int *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (errno || end == s || *end || v < lo || v > hi) {
        return false;
    }
    *out = (int)v;
    return true;
}

int
parse_threads(const char *cmd, const char *opt, const char *s, int *out)
{
    if (!parse_int(s, 0, 1024, out)) {
        return usage_error("%s: %s needs an integer between 0 (the CPU count) and 1024, not '%s'", cmd, opt, s);
    }
    return 0;
}

int
cpu_threads(int threads)
{
    if (threads > 0) {
        return threads;
    }
    long cpus = sysconf(_SC_NPROCESSORS_ONLN);
    return cpus > 0 ? (int)cpus : 1;
}

bool
parse_real(const char *s, double lo, double hi, double *out)
{
    char *end;
    errno = 0;
    double v = strtod(s, &end);
    if (errno == ERANGE || end == s || *end || !(v >= lo && v <= hi)) {
        return false;
    }
    *out = v;
    return true;
}

int
output_errno(const char *path)
{
    if (strcmp(path, "-") == 0) {
        return 0;
    }
    struct stat sb;
    if (stat(path, &sb) == 0) {
        if (S_ISDIR(sb.st_mode)) {
            return EISDIR;
        }
        return access(path, W_OK) == 0 ? 0 : errno;
    }
    if (errno != ENOENT) {
        return errno;
    }
    /* a new file: make one beside it (a directory that is missing, read-only
     * or not ours fails here as it would later) */
    const char *slash = strrchr(path, '/');
    char probe[4200];
    int len = snprintf(probe, sizeof(probe), "%.*s.specl2-XXXXXX", slash ? (int)(slash - path + 1) : 0, path);
    if (len < 0 || (size_t)len >= sizeof(probe)) {
        return ENAMETOOLONG;
    }
    int fd = mkstemp(probe);
    if (fd < 0) {
        return errno;
    }
    close(fd);
    unlink(probe);
    return 0;
}

void
warn_mass_mix(const char *pa, const sl2_eigen *a, const char *pb, const sl2_eigen *b)
{
    if (a && b && sl2_eigen_lumped(a) != sl2_eigen_lumped(b)) {
        fprintf(stderr,
                "specl2: warning: %s holds the eigen-system of the %s mass matrix and %s of the %s one; "
                "their distance mixes two discretisations (make both with or both without `eigen --lumped`)\n",
                pa, sl2_eigen_lumped(a) ? "lumped" : "consistent", pb, sl2_eigen_lumped(b) ? "lumped" : "consistent");
    }
}

FILE *
out_open(outfile *o, const char *path)
{
    o->f = NULL;
    o->path = path ? path : "-";
    o->tmp = NULL;
    o->err = 0;
    if (strcmp(o->path, "-") == 0) {
        return o->f = stdout;
    }
    /* A temporary and a rename only where the result is what writing in
     * place would give: a new file, or a plain one of ours that we may
     * write, with one link and no set-id bits. Anything else (a file of
     * another owner or read-only to us, a hard link, a symlink, /dev/null,
     * a FIFO) is written in place, so its permissions, owner and links
     * stay what they are and fopen decides; so is one where no temporary
     * can be made (a read-only folder, a name at the length limit). */
    struct stat sb;
    bool exists = lstat(path, &sb) == 0;
    bool plain = exists && S_ISREG(sb.st_mode) && sb.st_uid == geteuid() && sb.st_nlink == 1 &&
                 !(sb.st_mode & (S_ISUID | S_ISGID)) && access(path, W_OK) == 0;
    if (!exists || plain) {
        size_t n = strlen(path) + sizeof(".specl2-XXXXXX");
        o->tmp = malloc(n);
        int fd = -1;
        if (o->tmp) {
            snprintf(o->tmp, n, "%s.specl2-XXXXXX", path);
            fd = mkstemp(o->tmp);
        }
        if (fd >= 0) {
            /* mkstemp makes 0600: give it the file's mode, or a new
             * file's (0666 less the umask), as fopen would */
            mode_t um = umask(0);
            umask(um);
            fchmod(fd, exists ? sb.st_mode & 0777 : 0666 & ~um);
            o->f = fdopen(fd, "w");
            if (o->f) {
                return o->f;
            }
            close(fd);
            unlink(o->tmp);
        }
        free(o->tmp);
        o->tmp = NULL;
    }
    o->f = fopen(path, "w");
    if (!o->f) {
        fprintf(stderr, "specl2: %s: cannot create: %s\n", path, strerror(errno));
    }
    return o->f;
}

void
out_write(outfile *o, const void *p, size_t n)
{
    if (fwrite(p, 1, n, o->f) != n && !o->err) {
        o->err = errno ? errno : EIO;
    }
}

int
out_close(outfile *o)
{
    if (!o->f) {
        return EXIT_INTERNAL;
    }
    /* the flush at the end fails again where a write failed (the
     * stream's buffer still holds what did not go out), with its errno */
    bool had = ferror(o->f);
    errno = 0;
    int r = o->f == stdout ? fflush(stdout) : fclose(o->f);
    int e = r != 0 ? (errno ? errno : EIO) : had ? (o->err ? o->err : EIO) : 0;
    o->f = NULL;
    if (!e && o->tmp && rename(o->tmp, o->path) != 0) {
        e = errno;
    }
    if (e) {
        if (e != EPIPE || strcmp(o->path, "-") != 0) {
            fprintf(stderr, "specl2: %s: cannot write: %s\n",
                    strcmp(o->path, "-") == 0 ? "standard output" : o->path, strerror(e));
        }
        if (o->tmp) {
            unlink(o->tmp);
        }
    }
    free(o->tmp);
    o->tmp = NULL;
    return e ? EXIT_INTERNAL : 0;
}

char *
slurp_stream(FILE *f, size_t *size)
{
    size_t cap = 1 << 16, len = 0;
    char *buf = malloc(cap + 1);
    while (buf) {
        len += fread(buf + len, 1, cap - len, f);
        if (len < cap || ferror(f)) {
            break;
        }
        char *nb = cap > ((size_t)1 << 32) ? NULL : realloc(buf, 2 * cap + 1);
        if (!nb) {
            free(buf);
            buf = NULL;
            break;
        }
        buf = nb;
        cap *= 2;
    }
    if (!buf || ferror(f)) {
        int e = buf ? (errno ? errno : EIO) : ENOMEM;
        free(buf);
        errno = e;
        return NULL;
    }
    buf[len] = '\0';
    *size = len;
    return buf;
}

char *
slurp(const char *path, size_t *size)
{
    FILE *f = strcmp(path, "-") == 0 ? stdin : fopen(path, "rb");
    if (!f) {
        return NULL;
    }
    char *buf = slurp_stream(f, size);
    if (f != stdin) {
        int e = errno;
        fclose(f);
        errno = e;
    }
    return buf;
}

bool
output_ok(const char *path)
{
    int e = path ? output_errno(path) : 0;
    if (e) {
        fprintf(stderr, "specl2: %s: cannot create: %s\n", path, strerror(e));
    }
    return e == 0;
}

int
n0_check(const char *cmd, int *n0, bool n0_set, int n)
{
    if (n0_set && *n0 > n) {
        return usage_error("%s: --n0 %d is wider than the embedding, -n %d; use --n0 <= %d", cmd, *n0, n, n);
    }
    if (*n0 > n) {
        *n0 = n; /* the default 4, for n < 4 */
    }
    return 0;
}

json_t *
signs_json(uint64_t signs, int n)
{
    json_t *a = json_array();
    for (int i = 0; a && i < n; i++) {
        json_array_append_new(a, json_integer((signs >> i) & 1 ? -1 : 1));
    }
    return a;
}

int
json_print(json_t *j)
{
    char *s = json_dumps(j, JSON_INDENT(2) | JSON_REAL_PRECISION(17) | JSON_PRESERVE_ORDER);
    json_decref(j);
    if (!s) {
        fprintf(stderr, "specl2: out of memory formatting JSON\n");
        return EXIT_INTERNAL;
    }
    puts(s);
    free(s);
    return 0;
}

/* Progress on a terminal: "specl2: eigen A.off  42%" rewritten in place. */
int
progress_cb(void *user, double frac)
{
    progress_state *p = user;
    if (!p->tty) {
        return 0;
    }
    int pct = (int)(100.0 * frac);
    if (pct != p->last) {
        p->last = pct;
        fprintf(stderr, "\rspecl2: %s %3d%%", p->what, pct);
        if (pct >= 100) {
            fprintf(stderr, "\r\033[K");
        }
        fflush(stderr);
    }
    return 0;
}

void
progress_done(progress_state *p)
{
    if (p->tty && p->last >= 0) {
        fprintf(stderr, "\r\033[K");
        fflush(stderr);
    }
}

double
now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ------------------------------------------------------------ loading */

void
shape_finish(shape *s)
{
    sl2_mesh_destroy(s->mesh);
    sl2_eigen_destroy(s->eigen);
    memset(s, 0, sizeof(*s));
}

bool
file_is_spectrum(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        return false;
    }
    unsigned char head[8];
    size_t r = fread(head, 1, 8, f);
    fclose(f);
    return sl2_spectrum_sniff(head, r);
}

bool
eigen_capacity_ok(const char *path, size_t nv, const sl2_eigen *held, int need, const char *why,
                  const char *advice, sl2_error *err)
{
    size_t have = held ? sl2_eigen_count(held) - 1 : (nv >= 2 ? nv - 2 : 0);
    if ((size_t)need <= have) {
        return true;
    }
    char dflt[64];
    snprintf(dflt, sizeof(dflt), "use a value of at most %zu", have);
    sl2_error_clear(err);
    err->code = SL2_EINVAL;
    snprintf(err->where, sizeof(err->where), "%s", path);
    if (held) {
        snprintf(err->message, sizeof(err->message),
                 "%s holds %zu eigenpairs beyond lambda_0 but %s needs %d; recompute it with `specl2 eigen MESH -k %d -o FILE`",
                 path, have, why, need, need);
    } else {
        snprintf(err->message, sizeof(err->message),
                 "%s has %zu vertices, so at most %zu eigenfunctions beyond lambda_0 (vertices - 2), "
                 "but %s needs %d; %s",
                 path, nv, have, why, need, advice ? advice : dflt);
    }
    return false;
}

sl2_status
read_surface_eig(const char *path, const sl2_mesh_opts *mo, sl2_mesh **m, sl2_eigen **e, sl2_error *err)
{
    if (e) {
        *e = NULL;
    }
    if (file_is_spectrum(path)) {
        sl2_eigen *ee = NULL;
        sl2_status st = sl2_spectrum_read(path, m, &ee, err);
        if (e && st == SL2_OK) {
            *e = ee;
        } else {
            sl2_eigen_destroy(ee);
        }
        return st;
    }
    return sl2_mesh_read(path, mo, m, err);
}

/* Load a mesh file or a spectrum file; compute an eigen-system with at
 * least k pairs beyond lambda_0 when need_k > 0. */
sl2_status
shape_load(shape *s, const char *path, const sl2_mesh_opts *mo, int need_k, const char *why, bool lumped,
           sl2_error *err)
{
    memset(s, 0, sizeof(*s));
    s->path = path;
    double t0 = now_s();
    sl2_status st;
    if (file_is_spectrum(path)) {
        s->from_spectrum = true;
        st = sl2_spectrum_read(path, &s->mesh, &s->eigen, err);
    } else {
        st = sl2_mesh_read(path, mo, &s->mesh, err);
    }
    s->load_s = now_s() - t0;
    if (st != SL2_OK) {
        return st;
    }
    return shape_solve(s, need_k, why, lumped, err);
}

sl2_status
shape_solve(shape *s, int need_k, const char *why, bool lumped, sl2_error *err)
{
    if (!why) {
        why = "this command";
    }
    if (s->eigen) {
        /* a spectrum file's, or solved before */
        return eigen_capacity_ok(s->path, 0, s->eigen, need_k, why, NULL, err) ? SL2_OK : SL2_EINVAL;
    }
    if (need_k <= 0) {
        return SL2_OK;
    }
    /* the solver would say "k = ...": name the option that asked */
    if (!eigen_capacity_ok(s->path, sl2_mesh_vertex_count(s->mesh), NULL, need_k, why, NULL, err)) {
        return SL2_EINVAL;
    }
    double t1 = now_s();
    sl2_operator_opts oo;
    sl2_operator_opts_init(&oo);
    oo.lumped_mass = lumped;
    sl2_operator *op = NULL;
    sl2_status st = sl2_operator_build(s->mesh, &oo, &op, err);
    if (st != SL2_OK) {
        return st;
    }
    sl2_eigen_opts eo;
    sl2_eigen_opts_init(&eo);
    eo.k = need_k;
    char what[512];
    snprintf(what, sizeof(what), "eigen-system of %s", s->path);
    progress_state ps = {what, -1, isatty(2) != 0};
    eo.progress = progress_cb;
    eo.progress_user = &ps;
    st = sl2_eigen_solve(op, &eo, &s->eigen, err);
    progress_done(&ps);
    sl2_operator_destroy(op);
    s->eigen_s = now_s() - t1;
    return st;
}
