/* clients/cmd_retrieval.c: specl2 matrix, nearest, mds, evaluate (offline
 * classification and retrieval, sl2/retrieval.h).
 *
 * The matrix CSV (written by `specl2 matrix`, by clients/classify.sh, read
 * by `specl2 mds` and `specl2 evaluate`) is labelled and square:
 *
 *   name,label,<name 1>,<name 2>,...,<name N>
 *   <name 1>,<label 1>,0,d12,...,d1N
 *   ...
 *
 * symmetric with a zero diagonal; labels may be empty (then nothing can be
 * evaluated). Fields holding a comma, a quote or a line break are quoted
 * as in RFC 4180.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

#include <jansson.h>

#include "sl2/sl2.h"
#include "sl2/retrieval.h"
#include "cli.h"

/* ------------------------------------------------------------ CSV */

static json_t *
json_row(const double *v, size_t n)
{
    json_t *a = json_array();
    for (size_t i = 0; i < n; i++) {
        json_array_append_new(a, json_real(v[i]));
    }
    return a;
}

void
csv_field(FILE *f, const char *s)
{
    if (strpbrk(s, ",\"\r\n") == NULL) {
        fputs(s, f);
        return;
    }
    fputc('"', f);
    for (; *s; s++) {
        if (*s == '"') {
            fputc('"', f);
        }
        fputc(*s, f);
    }
    fputc('"', f);
}

/* One CSV record of at most max fields from *p (advanced past it); the
 * fields are new strings. Returns the field count, -1 on a quoting error. */
static int
csv_record(const char **p, char ***fields, int *cap)
{
    const char *s = *p;
    int n = 0;
    for (;;) {
        size_t len = 0, size = 64;
        char *buf = malloc(size);
        if (!buf) {
            return -1;
        }
        bool quoted = *s == '"';
        if (quoted) {
            s++;
        }
        for (;;) {
            char ch = *s;
            if (quoted) {
                if (ch == '\0') {
                    free(buf);
                    return -1;
                }
                if (ch == '"') {
                    if (s[1] == '"') {
                        s += 2;
                        ch = '"';
                    } else {
                        s++;
                        quoted = false;
                        continue;
                    }
                } else {
                    s++;
                }
            } else {
                if (ch == ',' || ch == '\n' || ch == '\r' || ch == '\0') {
                    break;
                }
                s++;
            }
            if (len + 2 > size) {
                size *= 2;
                char *nb = realloc(buf, size);
                if (!nb) {
                    free(buf);
                    return -1;
                }
                buf = nb;
            }
            buf[len++] = ch;
        }
        buf[len] = '\0';
        if (n == *cap) {
            int nc = *cap ? 2 * *cap : 16;
            char **nf = realloc(*fields, (size_t)nc * sizeof(char *));
            if (!nf) {
                free(buf);
                return -1;
            }
            *fields = nf;
            *cap = nc;
        }
        (*fields)[n++] = buf;
        if (*s == ',') {
            s++;
            continue;
        }
        if (*s == '\r') {
            s++;
        }
        if (*s == '\n') {
            s++;
        }
        break;
    }
    *p = s;
    return n;
}

/* ------------------------------------------------------------ labelled matrices */

typedef struct lmatrix {
    size_t count;
    char **names;
    char **labels;  /* "" when unknown */
    double *d;      /* count x count */
    /* label ids for evaluation */
    size_t classes;
    char **class_names; /* borrowed from labels */
    int32_t *label_id;
} lmatrix;

static void
lmatrix_free(lmatrix *m)
{
    for (size_t i = 0; i < m->count; i++) {
        if (m->names) {
            free(m->names[i]);
        }
        if (m->labels) {
            free(m->labels[i]);
        }
    }
    free(m->names);
    free(m->labels);
    free(m->d);
    free(m->class_names);
    free(m->label_id);
    memset(m, 0, sizeof(*m));
}

/* classes in order of first appearance; false when a label is empty */
static bool
lmatrix_classes(lmatrix *m)
{
    free(m->class_names);
    free(m->label_id);
    m->class_names = calloc(m->count ? m->count : 1, sizeof(char *));
    m->label_id = calloc(m->count ? m->count : 1, sizeof(int32_t));
    m->classes = 0;
    if (!m->class_names || !m->label_id) {
        return false;
    }
    for (size_t i = 0; i < m->count; i++) {
        if (!m->labels[i][0]) {
            return false;
        }
        size_t c = 0;
        while (c < m->classes && strcmp(m->class_names[c], m->labels[i]) != 0) {
            c++;
        }
        if (c == m->classes) {
            m->class_names[m->classes++] = m->labels[i];
        }
        m->label_id[i] = (int32_t)c;
    }
    return true;
}

static int
lmatrix_read(const char *path, lmatrix *m)
{
    memset(m, 0, sizeof(*m));
    size_t size;
    char *text = slurp(path, &size);
    if (!text) {
        fprintf(stderr, "specl2: %s: cannot read: %s\n", path, strerror(errno));
        return EXIT_BAD_INPUT;
    }
    if (strlen(text) != size) {
        fprintf(stderr, "specl2: %s: contains a NUL byte; a matrix CSV is text\n", path);
        free(text);
        return EXIT_BAD_INPUT;
    }
    const char *p = text;
    char **f = NULL;
    int cap = 0, rc = EXIT_BAD_INPUT;
    int nf = csv_record(&p, &f, &cap);
    if (nf < 3 || strcmp(f[0], "name") != 0 || strcmp(f[1], "label") != 0) {
        fprintf(stderr,
                "specl2: %s:1: the header must be `name,label,<name 1>,...` (a matrix from `specl2 matrix`)\n",
                path);
        goto out;
    }
    size_t n = (size_t)nf - 2;
    m->count = n;
    m->names = calloc(n, sizeof(char *));
    m->labels = calloc(n, sizeof(char *));
    m->d = malloc(n * n * sizeof(double));
    if (!m->names || !m->labels || !m->d) {
        fprintf(stderr, "specl2: out of memory for a %zu x %zu matrix\n", n, n);
        rc = EXIT_INTERNAL;
        goto out;
    }
    for (int i = 0; i < nf; i++) {
        free(f[i]);
    }
    for (size_t i = 0; i < n; i++) {
        while (*p == '\n' || *p == '\r') {
            p++;
        }
        if (!*p) {
            fprintf(stderr, "specl2: %s: the header names %zu shapes but only %zu rows follow\n",
                    path, n, i);
            nf = 0;
            goto out;
        }
        nf = csv_record(&p, &f, &cap);
        if (nf != (int)n + 2) {
            fprintf(stderr, "specl2: %s:%zu: the row has %d fields but the header has %zu\n", path,
                    i + 2, nf, n + 2);
            goto out;
        }
        m->names[i] = f[0];
        m->labels[i] = f[1];
        f[0] = f[1] = NULL;
        for (size_t j = 0; j < n; j++) {
            char *end;
            errno = 0;
            double v = strtod(f[j + 2], &end);
            if (errno || end == f[j + 2] || *end) {
                fprintf(stderr, "specl2: %s:%zu: field %zu ('%s') is not a number\n", path, i + 2,
                        j + 3, f[j + 2]);
                goto out;
            }
            m->d[i * n + j] = v;
            free(f[j + 2]);
            f[j + 2] = NULL;
        }
    }
    while (*p == '\n' || *p == '\r') {
        p++;
    }
    if (*p) {
        fprintf(stderr, "specl2: %s: more rows than the %zu names in the header\n", path, n);
        nf = 0;
        goto out;
    }
    sl2_error err;
    sl2_error_clear(&err);
    if (sl2_distance_matrix_check(n, m->d, &err) != SL2_OK) {
        nf = 0;
        rc = fail(path, &err);
        goto out;
    }
    nf = 0;
    rc = 0;
out:
    for (int i = 0; i < nf; i++) {
        free(f[i]);
    }
    free(f);
    free(text);
    if (rc != 0) {
        lmatrix_free(m);
    }
    return rc;
}

static int
lmatrix_write(const char *path, const lmatrix *m)
{
    outfile o;
    FILE *f = out_open(&o, path);
    if (!f) {
        return EXIT_BAD_INPUT;
    }
    fputs("name,label", f);
    for (size_t j = 0; j < m->count; j++) {
        fputc(',', f);
        csv_field(f, m->names[j]);
    }
    fputc('\n', f);
    for (size_t i = 0; i < m->count; i++) {
        csv_field(f, m->names[i]);
        fputc(',', f);
        csv_field(f, m->labels[i]);
        for (size_t j = 0; j < m->count; j++) {
            fprintf(f, ",%.17g", m->d[i * m->count + j]);
        }
        fputc('\n', f);
    }
    return out_close(&o);
}

/* ------------------------------------------------------------ evaluation output */

static json_t *
eval_json(const lmatrix *m, const sl2_eval *ev, const size_t *conf)
{
    json_t *classes = json_array(), *rows = json_array();
    for (size_t c = 0; c < m->classes; c++) {
        json_array_append_new(classes, json_string(m->class_names[c]));
        json_t *row = json_array();
        for (size_t k = 0; k < m->classes; k++) {
            json_array_append_new(row, json_integer((json_int_t)conf[c * m->classes + k]));
        }
        json_array_append_new(rows, row);
    }
    /* NaN (no queries) is not JSON: null */
#define NUM(x) (isnan(x) ? json_null() : json_real(x))
    return json_pack("{s:I, s:I, s:I, s:I, s:o, s:o, s:o, s:o, s:o, s:o, s:o}", "count",
                     (json_int_t)ev->count, "classes_count", (json_int_t)ev->classes, "queries",
                     (json_int_t)ev->queries, "correct", (json_int_t)ev->correct, "accuracy",
                     json_real(ev->accuracy), "nearest_neighbor", NUM(ev->nearest_neighbor),
                     "first_tier", NUM(ev->first_tier), "second_tier", NUM(ev->second_tier),
                     "mean_ap", NUM(ev->mean_ap), "classes", classes, "confusion", rows);
#undef NUM
}

/* a metric to 4 decimals, or n/a when no shape has another of its class
 * (as classify.sh prints it) */
static void
metric_line(FILE *f, const char *name, double v)
{
    if (isnan(v)) {
        fprintf(f, "%s: n/a\n", name);
    } else {
        fprintf(f, "%s: %.4f\n", name, v);
    }
}

static void
eval_print(FILE *f, const sl2_eval *ev)
{
    fprintf(f, "accuracy: %.4f (%zu of %zu shapes, 1-nearest-neighbour leave-one-out)\n",
            ev->accuracy, ev->correct, ev->count);
    metric_line(f, "nearest-neighbor", ev->nearest_neighbor);
    metric_line(f, "first-tier", ev->first_tier);
    metric_line(f, "second-tier", ev->second_tier);
    metric_line(f, "mAP", ev->mean_ap);
    fprintf(f, "(%zu queries over %zu classes; a shape alone in its class is no query)\n",
            ev->queries, ev->classes);
}

static int
write_confusion(const char *path, const lmatrix *m, const size_t *conf)
{
    outfile o;
    FILE *f = out_open(&o, path);
    if (!f) {
        return EXIT_BAD_INPUT;
    }
    fputs("true\\predicted", f);
    for (size_t c = 0; c < m->classes; c++) {
        fputc(',', f);
        csv_field(f, m->class_names[c]);
    }
    fputc('\n', f);
    for (size_t c = 0; c < m->classes; c++) {
        csv_field(f, m->class_names[c]);
        for (size_t k = 0; k < m->classes; k++) {
            fprintf(f, ",%zu", conf[c * m->classes + k]);
        }
        fputc('\n', f);
    }
    return out_close(&o);
}

/* Evaluate m (labels must all be set); prints or returns JSON. */
static int
evaluate_matrix(lmatrix *m, bool json, const char *confusion_path, json_t **json_out)
{
    if (m->count < 2 || !lmatrix_classes(m)) {
        fprintf(stderr,
                "specl2: evaluation needs at least 2 shapes, each with a label (use --labels CSV or --labels-from)\n");
        return EXIT_BAD_INPUT;
    }
    size_t *conf = calloc(m->classes * m->classes, sizeof(size_t));
    if (!conf) {
        return EXIT_INTERNAL;
    }
    sl2_eval ev;
    sl2_error err;
    sl2_error_clear(&err);
    if (sl2_evaluate(m->count, m->d, m->label_id, m->classes, &ev, NULL, conf, &err) != SL2_OK) {
        free(conf);
        return fail(NULL, &err);
    }
    int rc = 0;
    if (confusion_path) {
        rc = write_confusion(confusion_path, m, conf);
    }
    if (json_out) {
        *json_out = eval_json(m, &ev, conf);
    } else if (json) {
        rc |= json_print(eval_json(m, &ev, conf));
    } else {
        eval_print(stdout, &ev);
    }
    free(conf);
    return rc;
}

/* The labelled matrix CSV of `specl2 matrix -o`, for `specl2 remote job`
 * (cli.h): the arrays are borrowed; path "-" is stdout, NULL writes nothing.
 * With evaluate and every label set, the retrieval evaluation follows on
 * stdout as after `specl2 matrix -o`. */
int
matrix_csv_output(const char *path, size_t n, char **names, char **labels, double *d,
                  bool evaluate)
{
    lmatrix m = {.count = n, .names = names, .labels = labels, .d = d};
    int rc = path ? lmatrix_write(path, &m) : 0;
    bool all_labelled = n >= 2;
    for (size_t i = 0; i < n; i++) {
        all_labelled &= labels[i][0] != '\0';
    }
    if (rc == 0 && evaluate && all_labelled) {
        rc = evaluate_matrix(&m, false, NULL, NULL);
    }
    free(m.class_names);
    free(m.label_id);
    return rc;
}

/* ------------------------------------------------------------ labels */

char *
base_name(const char *path)
{
    const char *b = strrchr(path, '/');
    b = b ? b + 1 : path;
    char *s = strdup(b);
    if (!s) {
        return NULL;
    }
    /* only a format's extension goes: a FreeSurfer surface (lh.pial,
     * lh.white) has none, and its name is all of it */
    static const char *const exts[] = {".off", ".obj", ".ply", ".stl", ".vtk", ".surf.gii", ".gii", ".sl2", ".spec"};
    size_t len = strlen(s);
    if (len > 3 && strcasecmp(s + len - 3, ".gz") == 0) {
        s[len -= 3] = '\0';
    }
    for (size_t i = 0; i < sizeof exts / sizeof exts[0]; i++) {
        size_t el = strlen(exts[i]);
        if (len > el && strcasecmp(s + len - el, exts[i]) == 0) {
            s[len - el] = '\0';
            break;
        }
    }
    return s;
}

/* the name without trailing digits, '_' and '-' ("cat10" -> "cat") */
char *
prefix_label(const char *name)
{
    char *s = strdup(name);
    if (!s) {
        return NULL;
    }
    size_t len = strlen(s);
    while (len > 1 && (strchr("0123456789_-", s[len - 1]) != NULL)) {
        s[--len] = '\0';
    }
    return s;
}

char *
dir_label(const char *path)
{
    char *s = strdup(path);
    if (!s) {
        return NULL;
    }
    char *slash = strrchr(s, '/');
    if (!slash) {
        free(s);
        return strdup(".");
    }
    *slash = '\0';
    char *b = strrchr(s, '/');
    char *r = strdup(b ? b + 1 : s);
    free(s);
    return r;
}

/* --labels CSV: rows file,label; a row matches a FILE argument by the path
 * as given, by its base name with extension or without. Every shape needs
 * a row (exit 2 naming the first without); rows for other files are
 * ignored, so one file can label a whole collection. */
int
labels_from_csv(const char *csv, char **paths, size_t n, char **names, char **labels)
{
    size_t size;
    char *text = slurp(csv, &size);
    if (!text) {
        fprintf(stderr, "specl2: %s: cannot read: %s\n", csv, strerror(errno));
        return EXIT_BAD_INPUT;
    }
    const char *p = text;
    char **f = NULL;
    int cap = 0, line = 0, rc = 0;
    bool *got = calloc(n ? n : 1, sizeof(bool));
    if (!got) {
        free(text);
        fprintf(stderr, "specl2: out of memory\n");
        return EXIT_INTERNAL;
    }
    while (*p) {
        line++;
        int nf = csv_record(&p, &f, &cap);
        if (nf < 0) {
            fprintf(stderr, "specl2: %s:%d: unbalanced quotes\n", csv, line);
            rc = EXIT_BAD_INPUT;
            break;
        }
        if (nf == 1 && f[0][0] == '\0') {
            free(f[0]);
            continue;
        }
        if (nf != 2) {
            fprintf(stderr, "specl2: %s:%d: expected `file,label` but found %d fields\n", csv,
                    line, nf);
            for (int i = 0; i < nf; i++) {
                free(f[i]);
            }
            rc = EXIT_BAD_INPUT;
            break;
        }
        if (!(line == 1 && strcmp(f[0], "file") == 0 && strcmp(f[1], "label") == 0)) {
            const char *fb = strrchr(f[0], '/');
            fb = fb ? fb + 1 : f[0];
            char *fstem = base_name(f[0]);
            for (size_t i = 0; i < n; i++) {
                const char *path = paths ? paths[i] : names[i];
                const char *pb = strrchr(path, '/');
                pb = pb ? pb + 1 : path;
                if (strcmp(path, f[0]) == 0 || strcmp(pb, fb) == 0 ||
                    strcmp(names[i], f[0]) == 0 || (fstem && strcmp(names[i], fstem) == 0)) {
                    free(labels[i]);
                    labels[i] = strdup(f[1]);
                    got[i] = true;
                }
            }
            free(fstem);
        }
        free(f[0]);
        free(f[1]);
    }
    /* the file replaces the labels: a shape it leaves out would keep one
     * from elsewhere (its name, its folder, the matrix) and be evaluated
     * under it without a word */
    size_t missing = 0, first = 0;
    for (size_t i = 0; rc == 0 && i < n; i++) {
        if (!got[i] && missing++ == 0) {
            first = i;
        }
    }
    if (missing > 0) {
        char more[64] = "";
        if (missing > 1) {
            snprintf(more, sizeof more, " (and %zu more of the %zu shapes)", missing - 1, n);
        }
        fprintf(stderr,
                "specl2: %s has no row `file,label` for %s%s; a row names the file's path, its file "
                "name, or the shape's name (%s)\n",
                csv, paths ? paths[first] : names[first], more, names[first]);
        rc = EXIT_BAD_INPUT;
    }
    free(got);
    free(f);
    free(text);
    return rc;
}

/* ------------------------------------------------------------ matrix */

typedef enum method {
    METHOD_L2 = 0,
    METHOD_SHAPEDNA,
    METHOD_SHAPEDNA_INV,
} method;

typedef struct mshape {
    const char *path;
    sl2_mesh *mesh;
    sl2_eigen *eigen;
    sl2_embed *embed;
    sl2_fold *fold; /* nearest: the folded bound's data */
    sl2_index *ix;  /* its hierarchy for every distance it takes part in, or NULL */
    sl2_error err;
    sl2_status st;
} mshape;

typedef struct matrix_job {
    mshape *shapes;
    size_t count;
    int n, n0;
    method how;
    bool exhaustive;
    bool fold; /* nearest: fold every shape once it is loaded */
    /* matrix: shapes get an sl2_index while the indexes' full sizes stay
     * within index_budget bytes (0: none) */
    size_t index_budget;
    atomic_size_t index_bytes;
    sl2_mesh_opts mo;
    /* work items: shapes (loading) then pairs */
    size_t npairs;
    size_t *pi, *pj; /* pair list */
    double *d;
    atomic_size_t next_load, loaded;
    atomic_size_t next_pair, done_pairs;
    atomic_bool stop;
    pthread_mutex_t lock;
    sl2_error err;      /* first error */
    const char *err_file;
    sl2_status st;
} matrix_job;

static void
job_fail(matrix_job *j, const char *file, const sl2_error *err)
{
    pthread_mutex_lock(&j->lock);
    if (j->st == SL2_OK) {
        j->st = err->code != SL2_OK ? err->code : SL2_EINTERNAL;
        j->err = *err;
        j->err_file = file;
    }
    pthread_mutex_unlock(&j->lock);
    atomic_store(&j->stop, true);
}

static void
load_one(matrix_job *j, mshape *s)
{
    sl2_error err;
    sl2_error_clear(&err);
    int need = j->n;
    char why[32];
    snprintf(why, sizeof(why), "-n %d", need);
    sl2_status st;
    if (file_is_spectrum(s->path)) {
        st = sl2_spectrum_read(s->path, &s->mesh, &s->eigen, &err);
        if (st == SL2_OK && !eigen_capacity_ok(s->path, 0, s->eigen, need, why, NULL, &err)) {
            st = SL2_EINVAL;
        }
    } else {
        st = sl2_mesh_read(s->path, &j->mo, &s->mesh, &err);
        sl2_operator *op = NULL;
        /* the solver would say "k = ...": name the option */
        if (st == SL2_OK && !eigen_capacity_ok(s->path, sl2_mesh_vertex_count(s->mesh), NULL, need, why,
                                               "use a smaller -n, or leave the file out", &err)) {
            st = SL2_EINVAL;
        }
        if (st == SL2_OK) {
            st = sl2_operator_build(s->mesh, NULL, &op, &err);
        }
        if (st == SL2_OK) {
            sl2_eigen_opts eo;
            sl2_eigen_opts_init(&eo);
            eo.k = need;
            st = sl2_eigen_solve(op, &eo, &s->eigen, &err);
        }
        sl2_operator_destroy(op);
    }
    if (st == SL2_OK && j->how == METHOD_L2) {
        st = sl2_embed_build(s->mesh, s->eigen, j->n, &s->embed, &err);
    }
    if (st == SL2_OK && j->fold) {
        st = sl2_fold_build(s->embed, j->n, &s->fold, &err);
    }
    if (st == SL2_OK && j->how == METHOD_L2 && j->index_budget > 0 &&
        atomic_load(&j->index_bytes) < j->index_budget) {
        /* the hierarchy of a shape that meets every other: built once
         * instead of once per pair (the same bits; without memory for it,
         * the pairs build their own) */
        sl2_error ierr;
        sl2_error_clear(&ierr);
        int n0 = j->exhaustive ? (j->n < 4 ? j->n : 4) : j->n0;
        if (sl2_index_build(s->embed, j->n, n0, &s->ix, &ierr) == SL2_OK) {
            size_t full = sl2_index_bytes_full(s->ix);
            if (atomic_fetch_add(&j->index_bytes, full) + full > j->index_budget) {
                atomic_fetch_sub(&j->index_bytes, full);
                sl2_index_free(s->ix);
                s->ix = NULL;
            }
        }
    }
    if (st != SL2_OK) {
        job_fail(j, s->path, &err);
    }
}

static double
pair_value(matrix_job *j, size_t a, size_t b, sl2_error *err, sl2_status *st)
{
    *st = SL2_OK;
    if (j->how != METHOD_L2) {
        const double *la = sl2_eigen_values(j->shapes[a].eigen) + 1;
        const double *lb = sl2_eigen_values(j->shapes[b].eigen) + 1;
        return sl2_shapedna_distance(la, lb, j->n, j->how == METHOD_SHAPEDNA
                                                       ? SL2_SHAPEDNA_PLAIN
                                                       : SL2_SHAPEDNA_INVERSE);
    }
    sl2_distance_opts o;
    sl2_distance_opts_init(&o);
    o.n = j->n;
    o.n0 = j->n0;
    o.method = j->exhaustive ? SL2_SEARCH_EXHAUSTIVE : SL2_SEARCH_FBS;
    o.threads = 1; /* parallel over pairs instead */
    o.index_a = j->shapes[a].ix;
    o.index_b = j->shapes[b].ix;
    sl2_distance_result r;
    *st = sl2_distance(j->shapes[a].embed, j->shapes[b].embed, &o, &r, err);
    return r.distance;
}

static void *
matrix_worker(void *arg)
{
    matrix_job *j = arg;
    for (;;) {
        if (atomic_load(&j->stop)) {
            return NULL;
        }
        size_t s = atomic_fetch_add(&j->next_load, 1);
        if (s >= j->count) {
            break;
        }
        load_one(j, &j->shapes[s]);
        atomic_fetch_add(&j->loaded, 1);
    }
    /* wait for every shape (another worker may still be loading one) */
    while (atomic_load(&j->loaded) < j->count) {
        if (atomic_load(&j->stop)) {
            return NULL;
        }
        struct timespec ts = {0, 2000000};
        nanosleep(&ts, NULL);
    }
    for (;;) {
        if (atomic_load(&j->stop)) {
            return NULL;
        }
        size_t p = atomic_fetch_add(&j->next_pair, 1);
        if (p >= j->npairs) {
            return NULL;
        }
        sl2_error err;
        sl2_error_clear(&err);
        sl2_status st;
        double v = pair_value(j, j->pi[p], j->pj[p], &err, &st);
        if (st != SL2_OK) {
            job_fail(j, NULL, &err);
            return NULL;
        }
        j->d[j->pi[p] * j->count + j->pj[p]] = v;
        j->d[j->pj[p] * j->count + j->pi[p]] = v;
        atomic_fetch_add(&j->done_pairs, 1);
    }
}

static double
cpu_s(void)
{
    struct rusage ru;
    if (getrusage(RUSAGE_SELF, &ru) != 0) {
        return NAN;
    }
    return (double)ru.ru_utime.tv_sec + 1e-6 * (double)ru.ru_utime.tv_usec +
           (double)ru.ru_stime.tv_sec + 1e-6 * (double)ru.ru_stime.tv_usec;
}

static void
fmt_time(char *buf, size_t len, double s)
{
    if (!isfinite(s) || s < 0) {
        snprintf(buf, len, "?");
    } else if (s < 60) {
        snprintf(buf, len, "%.0f s", s);
    } else if (s < 3600) {
        snprintf(buf, len, "%d:%02d min", (int)(s / 60), (int)s % 60);
    } else {
        snprintf(buf, len, "%d:%02d h", (int)(s / 3600), ((int)s % 3600) / 60);
    }
}

/* defaults of `matrix` and `nearest`: FBS d_20, n0 = 4, the spectral l2-distance */
static void
job_init(matrix_job *j)
{
    memset(j, 0, sizeof(*j));
    j->n = 20;
    j->n0 = 4;
    j->how = METHOD_L2;
    sl2_mesh_opts_init(&j->mo);
}

/* -n, --n0 or --exhaustive (c = 'n', 'b', 'x') of `matrix` and `nearest`:
 * 0, or EXIT_BAD_INPUT after printing the usage error */
static int
search_option(int c, matrix_job *j, bool *n0_set)
{
    if (c == 'x') {
        j->exhaustive = true;
    } else if (c == 'n' && !parse_int(optarg, 1, SL2_MAX_DIM, &j->n)) {
        return usage_error("-n needs an integer between 1 and 64, not '%s'", optarg);
    } else if (c == 'b') {
        if (!parse_int(optarg, 1, 16, &j->n0)) {
            return usage_error("--n0 needs an integer between 1 and 16, not '%s'", optarg);
        }
        *n0_set = true;
    }
    return 0;
}

/* the checks of those options once all are read; 0 or 2 (printed) */
static int
search_check(const char *cmd, matrix_job *j, bool n0_set)
{
    if (n0_set && j->exhaustive) {
        return usage_error("%s: --n0 and --exhaustive exclude each other", cmd);
    }
    if (j->exhaustive && j->n > 30) {
        return usage_error("%s: --exhaustive tries 2^n sign vectors; use n <= 30", cmd);
    }
    return n0_check(cmd, &j->n0, n0_set, j->n);
}


/* warn_mass_mix for a set: once, naming one shape of each mass type */
static void
mshapes_mass_check(const mshape *shapes, size_t n)
{
    const mshape *l = NULL, *c = NULL;
    for (size_t i = 0; i < n; i++) {
        if (shapes[i].eigen) {
            *(sl2_eigen_lumped(shapes[i].eigen) ? &l : &c) = &shapes[i];
        }
    }
    if (l && c) {
        warn_mass_mix(l->path, l->eigen, c->path, c->eigen);
    }
}

static void
mshapes_free(mshape *shapes, size_t n)
{
    for (size_t i = 0; shapes && i < n; i++) {
        sl2_index_free(shapes[i].ix);
        sl2_fold_destroy(shapes[i].fold);
        sl2_embed_destroy(shapes[i].embed);
        sl2_eigen_destroy(shapes[i].eigen);
        sl2_mesh_destroy(shapes[i].mesh);
    }
    free(shapes);
}

static const char matrix_usage[] =
    "matrix FILES... [-n 20] [--n0 4 | --exhaustive] [--method l2|shapedna|shapedna-inv] [--labels CSV | --labels-from prefix|dir] [-o MATRIX.csv] [--json] [--jobs J] [--index-mb M]";

int
cmd_matrix(int argc, char **argv)
{
    static const struct option opts[] = {
        {"n0", required_argument, NULL, 'b'},
        {"exhaustive", no_argument, NULL, 'x'},
        {"method", required_argument, NULL, 'm'},
        {"labels", required_argument, NULL, 'l'},
        {"labels-from", required_argument, NULL, 'f'},
        {"output", required_argument, NULL, 'o'},
        {"json", no_argument, NULL, 'j'},
        {"jobs", required_argument, NULL, 'J'},
        {"threads", required_argument, NULL, 'J'},
        {"largest-component", no_argument, NULL, 'L'},
        {"drop-degenerate", no_argument, NULL, 'G'},
        {"confusion", required_argument, NULL, 'c'},
        {"index-mb", required_argument, NULL, 'I'},
        {NULL, 0, NULL, 0},
    };
    matrix_job j;
    job_init(&j);
    int index_mb = 1024;
    bool n0_set = false, json = false;
    const char *labels_csv = NULL, *labels_from = NULL, *out = NULL, *confusion = NULL;
    int jobs = 0, c;
    int li = -1;
    while ((c = getopt_long(argc, argv, ":n:o:", opts, &li)) != -1) {
        switch (c) {
        case 'n':
        case 'b':
        case 'x':
            if (search_option(c, &j, &n0_set) != 0) {
                return EXIT_BAD_INPUT;
            }
            break;
        case 'm':
            if (strcmp(optarg, "l2") == 0) {
                j.how = METHOD_L2;
            } else if (strcmp(optarg, "shapedna") == 0) {
                j.how = METHOD_SHAPEDNA;
            } else if (strcmp(optarg, "shapedna-inv") == 0) {
                j.how = METHOD_SHAPEDNA_INV;
            } else {
                return usage_error("--method is l2, shapedna or shapedna-inv, not '%s'", optarg);
            }
            break;
        case 'l': labels_csv = optarg; break;
        case 'f':
            if (strcmp(optarg, "prefix") != 0 && strcmp(optarg, "dir") != 0) {
                return usage_error("--labels-from is prefix or dir, not '%s'", optarg);
            }
            labels_from = optarg;
            break;
        case 'o': out = optarg; break;
        case 'j': json = true; break;
        case 'J': {
            char on[16]; /* the option as typed: --jobs or --threads */
            snprintf(on, sizeof on, "--%s", li >= 0 ? opts[li].name : "jobs");
            if (parse_threads("matrix", on, optarg, &jobs) != 0) {
                return EXIT_BAD_INPUT;
            }
            break;
        }
        case 'L': j.mo.largest_component = true; break;
        case 'G': j.mo.drop_degenerate = true; break;
        case 'c': confusion = optarg; break;
        case 'I':
            if (!parse_int(optarg, 0, 1 << 20, &index_mb)) {
                return usage_error("--index-mb needs an integer between 0 and %d (MB), not '%s'", 1 << 20, optarg);
            }
            break;
        default: return option_error("matrix", c, argv);
        }
    }
    if (optind + 2 > argc) {
        return usage_error("matrix needs at least two FILES (meshes or spectrum files); usage: specl2 %s",
                           matrix_usage);
    }
    if (search_check("matrix", &j, n0_set) != 0) {
        return EXIT_BAD_INPUT;
    }
    if (labels_csv && labels_from) {
        return usage_error("%s: --labels and --labels-from exclude each other", "matrix");
    }
    /* the confusion matrix comes from the evaluation, which needs labels and -o or --json */
    if (confusion && !labels_csv && !labels_from) {
        return usage_error("matrix: --confusion needs labels to evaluate against (--labels CSV or "
                           "--labels-from prefix|dir)%s", "");
    }
    if (confusion && !out && !json) {
        return usage_error("matrix: --confusion comes with the evaluation, which needs -o MATRIX.csv or "
                           "--json%s", "");
    }
    if (!output_ok(out) || !output_ok(confusion)) {
        return EXIT_BAD_INPUT; /* before the pairs, not after */
    }
    jobs = cpu_threads(jobs);
    j.index_budget = (size_t)index_mb << 20;
    size_t n = (size_t)(argc - optind);
    char **paths = argv + optind;
    lmatrix m;
    memset(&m, 0, sizeof(m));
    m.count = n;
    m.names = calloc(n, sizeof(char *));
    m.labels = calloc(n, sizeof(char *));
    m.d = calloc(n * n, sizeof(double));
    j.shapes = calloc(n, sizeof(mshape));
    j.npairs = n * (n - 1) / 2;
    j.pi = malloc(j.npairs * sizeof(size_t));
    j.pj = malloc(j.npairs * sizeof(size_t));
    int rc = 0;
    if (!m.names || !m.labels || !m.d || !j.shapes || !j.pi || !j.pj) {
        fprintf(stderr, "specl2: out of memory for %zu shapes\n", n);
        rc = EXIT_INTERNAL;
        goto done;
    }
    /* names: base names, or the paths when two base names collide */
    for (size_t i = 0; i < n; i++) {
        m.names[i] = base_name(paths[i]);
        j.shapes[i].path = paths[i];
    }
    bool unique = true;
    for (size_t i = 0; i < n && unique; i++) {
        for (size_t k = i + 1; k < n; k++) {
            if (strcmp(m.names[i], m.names[k]) == 0) {
                unique = false;
                break;
            }
        }
    }
    for (size_t i = 0; i < n; i++) {
        if (!unique) {
            free(m.names[i]);
            m.names[i] = strdup(paths[i]);
        }
        m.labels[i] = labels_from && strcmp(labels_from, "prefix") == 0
                          ? prefix_label(m.names[i] ? m.names[i] : "")
                      : labels_from ? dir_label(paths[i])
                                    : strdup("");
    }
    if (labels_csv && (rc = labels_from_csv(labels_csv, paths, n, m.names, m.labels)) != 0) {
        goto done;
    }
    for (size_t i = 0; confusion && i < n; i++) {
        if (!m.labels[i][0]) {
            /* asked for, it could not be written: say so before the work */
            fprintf(stderr, "specl2: matrix: --confusion needs a label for every shape, and %s has none%s\n",
                    paths[i], labels_csv ? " (an empty label in the CSV)" : " (its name or folder gives none)");
            rc = EXIT_BAD_INPUT;
            goto done;
        }
    }
    size_t p = 0;
    for (size_t a = 0; a < n; a++) {
        for (size_t b = a + 1; b < n; b++) {
            j.pi[p] = a;
            j.pj[p] = b;
            p++;
        }
    }
    j.d = m.d;
    j.count = n;
    pthread_mutex_init(&j.lock, NULL);
    int nthreads = jobs;
    pthread_t *th = calloc((size_t)nthreads, sizeof(pthread_t));
    if (!th) {
        rc = EXIT_INTERNAL;
        goto done;
    }
    double t0 = now_s(), t_loaded = 0;
    int started = 0;
    for (int t = 0; t < nthreads; t++) {
        if (pthread_create(&th[t], NULL, matrix_worker, &j) == 0) {
            started++;
        }
    }
    if (started == 0) {
        j.stop = true;
        fprintf(stderr, "specl2: cannot start a worker thread\n");
        rc = EXIT_INTERNAL;
    }
    bool tty = isatty(2) != 0;
    size_t last_step = 0;
    /* progress: the main thread only watches */
    while (started > 0 && !atomic_load(&j.stop) && atomic_load(&j.done_pairs) < j.npairs) {
        struct timespec ts = {0, 200000000};
        nanosleep(&ts, NULL);
        size_t ld = atomic_load(&j.loaded), dp = atomic_load(&j.done_pairs);
        if (ld == n && t_loaded == 0) {
            t_loaded = now_s();
        }
        if (!tty && ld == n && dp > 0 && j.npairs >= 10 && dp * 10 / j.npairs != last_step) {
            /* not a terminal (a log file): one line per 10% */
            last_step = dp * 10 / j.npairs;
            char left[32];
            fmt_time(left, sizeof(left), (now_s() - t_loaded) / (double)dp * (double)(j.npairs - dp));
            fprintf(stderr, "specl2: matrix: %zu/%zu pairs, %.0f s elapsed, %s left\n", dp, j.npairs,
                    now_s() - t0, left);
        }
        if (tty) {
            char left[32] = "?";
            if (dp > 0 && t_loaded > 0) {
                fmt_time(left, sizeof(left),
                         (now_s() - t_loaded) / (double)dp * (double)(j.npairs - dp));
            }
            if (ld < n) {
                fprintf(stderr, "\r\033[Kspecl2: matrix: loaded %zu/%zu shapes", ld, n);
            } else {
                fprintf(stderr, "\r\033[Kspecl2: matrix: %zu/%zu pairs (%.0f%%), %s left", dp,
                        j.npairs, 100.0 * (double)dp / (double)(j.npairs ? j.npairs : 1), left);
            }
            fflush(stderr);
        }
    }
    for (int t = 0; t < started; t++) {
        pthread_join(th[t], NULL);
    }
    free(th);
    if (t_loaded == 0) {
        t_loaded = now_s();
    }
    mshapes_mass_check(j.shapes, n);
    double total_s = now_s() - t0, total_cpu = cpu_s();
    if (tty) {
        fprintf(stderr, "\r\033[K");
    }
    if (j.st != SL2_OK) {
        rc = fail(j.err_file, &j.err);
        goto done;
    }
    if (rc != 0) {
        goto done;
    }
    const char *mname = j.how == METHOD_L2 ? (j.exhaustive ? "exhaustive" : "fbs")
                        : j.how == METHOD_SHAPEDNA ? "shapedna"
                                                   : "shapedna-inv";
    bool all_labelled = true;
    for (size_t i = 0; i < n; i++) {
        all_labelled &= m.labels[i][0] != '\0';
    }
    if (json) {
        json_t *names = json_array(), *labels = json_array(), *rows = json_array();
        for (size_t i = 0; i < n; i++) {
            json_array_append_new(names, json_string(m.names[i]));
            json_array_append_new(labels, json_string(m.labels[i]));
            json_array_append_new(rows, json_row(m.d + i * n, n));
        }
        json_t *o = json_pack("{s:s, s:i, s:i, s:I, s:o, s:o, s:o, s:{s:f, s:f, s:f, s:f, s:i}}",
                              "method", mname, "n", j.n, "n0", j.exhaustive ? j.n : j.n0, "count",
                              (json_int_t)n, "names", names, "labels", labels, "matrix", rows,
                              "timings", "total_s", total_s, "load_s", t_loaded - t0, "pairs_s",
                              total_s - (t_loaded - t0), "cpu_s", total_cpu, "threads", started);
        if (all_labelled && n >= 2) {
            json_t *ev = NULL;
            if ((rc = evaluate_matrix(&m, true, confusion, &ev)) != 0) {
                json_decref(o);
                goto done;
            }
            json_object_set_new(o, "evaluation", ev);
        }
        if (out && (rc = lmatrix_write(out, &m)) != 0) {
            json_decref(o);
            goto done;
        }
        rc = json_print(o);
        goto done;
    }
    if ((rc = lmatrix_write(out ? out : "-", &m)) != 0) {
        goto done;
    }
    if (out) {
        char band[32] = "";
        if (j.how == METHOD_L2 && !j.exhaustive) {
            snprintf(band, sizeof(band), ", n0 = %d", j.n0);
        }
        printf("# %zu shapes, %zu pairs, %s, n = %d%s: %.2f s (loading %.2f s, %d threads, %.1f cpu s); wrote %s\n",
               n, j.npairs, mname, j.n, band, total_s, t_loaded - t0, started, total_cpu, out);
        if (all_labelled) {
            rc = evaluate_matrix(&m, false, confusion, NULL);
        } else if (labels_csv || labels_from) {
            for (size_t i = 0; i < n; i++) {
                if (!m.labels[i][0]) {
                    fprintf(stderr, "specl2: no evaluation: %s has no label in %s\n", paths[i],
                            labels_csv ? labels_csv : "its name");
                }
            }
        }
    } else {
        fprintf(stderr, "specl2: %zu pairs in %.2f s\n", j.npairs, total_s);
    }
done:
    mshapes_free(j.shapes, n);
    free(j.pi);
    free(j.pj);
    lmatrix_free(&m);
    return rc;
}

/* ------------------------------------------------------------ nearest */

/* the folded bound's levels, cheapest first: the daemon's too (sl2/match.h) */
static const struct {
    int depth, leaf;
} NN_FOLDS[] = SL2_FOLD_LEVELS;
#define NN_NFOLD (int)(sizeof NN_FOLDS / sizeof NN_FOLDS[0])

typedef struct nn_cli {
    matrix_job *j;
    int threads;
    bool prune;
    double bounds_s, exact_s;
    int full_runs;   /* full searches started */
    sl2_index *qix;  /* the query's index, from its second full search */
} nn_cli;

/* candidate x is shape x + 1 (shape 0 is the query) */
static sl2_status
nn_cli_level(void *user, size_t x, int level, double cutoff, double *value, bool *above,
             sl2_error *err)
{
    nn_cli *c = user;
    const mshape *q = &c->j->shapes[0], *s = &c->j->shapes[x + 1];
    double t0 = now_s();
    if (c->prune && level < NN_NFOLD) {
        *value = sl2_fold_bound(q->fold, s->fold, NN_FOLDS[level].depth, NN_FOLDS[level].leaf,
                                cutoff);
        *above = *value > cutoff;
        c->bounds_s += now_s() - t0;
        return SL2_OK;
    }
    sl2_distance_opts o;
    sl2_distance_opts_init(&o);
    o.n = c->j->n;
    o.n0 = c->j->exhaustive ? (c->j->n < 4 ? c->j->n : 4) : c->j->n0;
    o.method = c->j->exhaustive ? SL2_SEARCH_EXHAUSTIVE : SL2_SEARCH_FBS;
    o.threads = c->threads;
    o.cutoff = c->prune ? cutoff : INFINITY;
    if (c->full_runs++ == 1) {
        /* the query meets every candidate that gets this far: its
         * hierarchy once (without one, each search builds its own) */
        sl2_error ierr;
        sl2_error_clear(&ierr);
        sl2_index_build(q->embed, o.n, o.n0, &c->qix, &ierr);
    }
    o.index_a = c->qix;
    sl2_distance_result r;
    sl2_status st = sl2_distance(q->embed, s->embed, &o, &r, err);
    c->exact_s += now_s() - t0;
    *value = r.distance;
    *above = st == SL2_OK && r.above_cutoff;
    return st;
}

static const char nearest_usage[] =
    "nearest QUERY FILES... [-k 5] [-n 20] [--n0 4 | --exhaustive] [--no-prune] [--json] [--threads T]";

int
cmd_nearest(int argc, char **argv)
{
    static const struct option opts[] = {
        {"n0", required_argument, NULL, 'b'},
        {"exhaustive", no_argument, NULL, 'x'},
        {"no-prune", no_argument, NULL, 'P'},
        {"json", no_argument, NULL, 'j'},
        {"threads", required_argument, NULL, 'T'},
        {"largest-component", no_argument, NULL, 'L'},
        {"drop-degenerate", no_argument, NULL, 'G'},
        {NULL, 0, NULL, 0},
    };
    matrix_job j;
    job_init(&j);
    bool n0_set = false, json = false, prune = true;
    int k = 5, threads = 0, c;
    while ((c = getopt_long(argc, argv, ":k:n:", opts, NULL)) != -1) {
        switch (c) {
        case 'n':
        case 'b':
        case 'x':
            if (search_option(c, &j, &n0_set) != 0) {
                return EXIT_BAD_INPUT;
            }
            break;
        case 'k':
            if (!parse_int(optarg, 1, 1000000, &k)) {
                return usage_error("-k needs an integer between 1 and 1000000, not '%s'", optarg);
            }
            break;
        case 'P': prune = false; break;
        case 'j': json = true; break;
        case 'T':
            if (parse_threads("nearest", "--threads", optarg, &threads) != 0) {
                return EXIT_BAD_INPUT;
            }
            break;
        case 'L': j.mo.largest_component = true; break;
        case 'G': j.mo.drop_degenerate = true; break;
        default: return option_error("nearest", c, argv);
        }
    }
    if (optind + 2 > argc) {
        return usage_error("nearest needs a QUERY and at least one candidate FILE (meshes or spectrum files); "
                           "usage: specl2 %s",
                           nearest_usage);
    }
    if (search_check("nearest", &j, n0_set) != 0) {
        return EXIT_BAD_INPUT;
    }
    threads = cpu_threads(threads);
    /* QUERY itself among the FILES (the same file, e.g. a glob that covers
     * it) is left out, as the daemon leaves a stored query out */
    char **paths = malloc((size_t)(argc - optind) * sizeof *paths);
    if (!paths) {
        fprintf(stderr, "specl2: out of memory\n");
        return EXIT_INTERNAL;
    }
    size_t n = 1, self = 0;
    paths[0] = argv[optind];
    struct stat qst, fst;
    bool qok = stat(paths[0], &qst) == 0;
    for (int a = optind + 1; a < argc; a++) {
        if (qok && stat(argv[a], &fst) == 0 && fst.st_dev == qst.st_dev && fst.st_ino == qst.st_ino) {
            self++;
            continue;
        }
        paths[n++] = argv[a];
    }
    size_t nc = n - 1;
    if (nc == 0) {
        free(paths);
        return usage_error("nearest: every candidate FILE is QUERY itself; give other files to rank");
    }
    size_t kk = (size_t)k < nc ? (size_t)k : nc;
    j.shapes = calloc(n, sizeof(mshape));
    size_t *idx = malloc(kk * sizeof *idx);
    double *val = malloc(kk * sizeof *val);
    int rc = 0;
    if (!j.shapes || !idx || !val) {
        fprintf(stderr, "specl2: out of memory for %zu shapes\n", n);
        rc = EXIT_INTERNAL;
        goto done;
    }
    for (size_t i = 0; i < n; i++) {
        j.shapes[i].path = paths[i];
    }
    /* load (and fold) every shape in parallel: the matrix workers with no pairs */
    j.count = n;
    j.fold = prune;
    pthread_mutex_init(&j.lock, NULL);
    double t0 = now_s();
    pthread_t *th = calloc((size_t)threads, sizeof(pthread_t));
    int started = 0;
    for (int t = 0; th && t < threads; t++) {
        started += pthread_create(&th[t], NULL, matrix_worker, &j) == 0;
    }
    if (started == 0) {
        free(th);
        fprintf(stderr, "specl2: cannot start a worker thread\n");
        rc = EXIT_INTERNAL;
        goto done;
    }
    bool tty = isatty(2) != 0;
    while (!atomic_load(&j.stop) && atomic_load(&j.loaded) < n) {
        struct timespec ts = {0, 100000000};
        nanosleep(&ts, NULL);
        if (tty) {
            fprintf(stderr, "\r\033[Kspecl2: nearest: loaded %zu/%zu shapes", atomic_load(&j.loaded), n);
            fflush(stderr);
        }
    }
    for (int t = 0; t < started; t++) {
        pthread_join(th[t], NULL);
    }
    free(th);
    if (tty) {
        fprintf(stderr, "\r\033[K");
    }
    if (j.st != SL2_OK) {
        rc = fail(j.err_file, &j.err);
        goto done;
    }
    mshapes_mass_check(j.shapes, n);
    double load_s = now_s() - t0;
    nn_cli ctx = {&j, threads, prune, 0, 0, 0, NULL};
    int levels = prune ? NN_NFOLD : 0;
    size_t calls[NN_NFOLD + 1] = {0};
    sl2_knn_result kres;
    memset(&kres, 0, sizeof kres);
    sl2_error err;
    sl2_error_clear(&err);
    sl2_status st = sl2_knn_staged_cut(nc, levels, NULL, NULL, kk, nn_cli_level, &ctx, idx, val,
                                       calls, &kres, &err);
    sl2_index_free(ctx.qix);
    if (st != SL2_OK) {
        rc = fail(NULL, &err);
        goto done;
    }
    double total_s = now_s() - t0;
    size_t bounds = 0;
    for (int l = 0; l < levels; l++) {
        bounds += calls[l];
    }
    const char *mname = j.exhaustive ? "exhaustive" : "fbs";
    if (json) {
        json_t *res = json_array(), *bl = json_array();
        for (size_t r = 0; r < kres.found; r++) {
            char *name = base_name(paths[idx[r] + 1]);
            json_array_append_new(res, json_pack("{s:I, s:s, s:s, s:f}", "rank", (json_int_t)(r + 1),
                                                 "file", paths[idx[r] + 1], "name", name ? name : "",
                                                 "distance", val[r]));
            free(name);
        }
        for (int l = 0; l < levels; l++) {
            char b[32];
            snprintf(b, sizeof b, "fold %d/%d", NN_FOLDS[l].depth, NN_FOLDS[l].leaf);
            json_array_append_new(bl, json_pack("{s:s, s:I}", "bound", b, "calls", (json_int_t)calls[l]));
        }
        json_t *o = json_pack("{s:s, s:s, s:i, s:i, s:I, s:I, s:I, s:I, s:I, s:I, s:o, s:b, s:o, "
                              "s:{s:f, s:f, s:f, s:f, s:i}}",
                              "query", paths[0], "method", mname, "n", j.n, "n0",
                              j.exhaustive ? j.n : j.n0, "k", (json_int_t)kk, "candidates",
                              (json_int_t)nc, "left_out", (json_int_t)self, "computed", (json_int_t)kres.computed, "cut",
                              (json_int_t)kres.cut, "bounds_computed", (json_int_t)bounds,
                              "bound_levels", bl, "pruned", prune, "results", res, "timings",
                              "load_s", load_s, "bounds_s", ctx.bounds_s, "distances_s", ctx.exact_s,
                              "total_s", total_s, "threads", threads);
        rc = json_print(o);
        goto done;
    }
    char band[32] = "";
    if (!j.exhaustive) {
        snprintf(band, sizeof band, ", n0 = %d", j.n0);
    }
    printf("# %s: %zu nearest of %zu candidates (%s, n = %d%s): %zu full distances computed (%zu stopped "
           "at the cutoff), %zu bounds",
           paths[0], kres.found, nc, mname, j.n, band, kres.computed, kres.cut, bounds);
    for (int l = 0; l < levels; l++) {
        printf("%sfold %d/%d %zu", l ? ", " : " (", NN_FOLDS[l].depth, NN_FOLDS[l].leaf, calls[l]);
    }
    printf("%s; %.2f s (loading %.2f s, bounds %.2f s, distances %.2f s)", levels ? ")" : "",
           total_s, load_s, ctx.bounds_s, ctx.exact_s);
    if (self > 0) {
        printf("; QUERY itself left out of the FILES");
    }
    printf("\n");
    for (size_t r = 0; r < kres.found; r++) {
        printf("%zu\t%.17g\t%s\n", r + 1, val[r], paths[idx[r] + 1]);
    }
done:
    mshapes_free(j.shapes, n);
    free(paths);
    free(idx);
    free(val);
    return rc;
}

/* ------------------------------------------------------------ mds */

/* A labelled scatter plot: a colour per class, a legend, the names as
 * tooltips (<title>), readable in any browser. */
static int
write_svg(const char *path, const lmatrix *m, const double *xy, int dims, const char *title)
{
    static const char *const palette[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728",
                                          "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                                          "#bcbd22", "#17becf", "#393b79", "#637939",
                                          "#8c6d31", "#843c39", "#7b4173", "#3182bd"};
    const int np = (int)(sizeof(palette) / sizeof(palette[0]));
    outfile o;
    FILE *f = out_open(&o, path);
    if (!f) {
        return EXIT_BAD_INPUT;
    }
    double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
    for (size_t i = 0; i < m->count; i++) {
        double x = xy[i * (size_t)dims], y = dims > 1 ? xy[i * (size_t)dims + 1] : 0;
        x0 = fmin(x0, x);
        x1 = fmax(x1, x);
        y0 = fmin(y0, y);
        y1 = fmax(y1, y);
    }
    double span = fmax(x1 - x0, y1 - y0);
    if (!(span > 0)) {
        span = 1;
    }
    const double W = 640, H = 640, pad = 40, legend_w = 180;
    double sc = (W - 2 * pad) / span;
    double cx = 0.5 * (x0 + x1), cy = 0.5 * (y0 + y1);
    fprintf(f, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    fprintf(f,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%.0f\" height=\"%.0f\" viewBox=\"0 0 %.0f %.0f\" font-family=\"sans-serif\" font-size=\"12\">\n",
            W + legend_w, H + 30, W + legend_w, H + 30);
    fprintf(f, "<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n");
    fprintf(f, "<text x=\"%.0f\" y=\"20\" font-size=\"14\">", pad);
    for (const char *s = title; *s; s++) {
        if (*s == '<') {
            fputs("&lt;", f);
        } else if (*s == '&') {
            fputs("&amp;", f);
        } else {
            fputc(*s, f);
        }
    }
    fprintf(f, "</text>\n");
    fprintf(f, "<rect x=\"%.0f\" y=\"30\" width=\"%.0f\" height=\"%.0f\" fill=\"none\" stroke=\"#ccc\"/>\n",
            pad / 2, W - pad, H - pad);
    for (size_t i = 0; i < m->count; i++) {
        double x = xy[i * (size_t)dims], y = dims > 1 ? xy[i * (size_t)dims + 1] : 0;
        double px = W / 2 + (x - cx) * sc, py = 30 + (H - pad) / 2 - (y - cy) * sc;
        int cl = m->classes ? m->label_id[i] : 0;
        fprintf(f, "<circle cx=\"%.2f\" cy=\"%.2f\" r=\"5\" fill=\"%s\" fill-opacity=\"0.85\" stroke=\"black\" stroke-width=\"0.5\"><title>",
                px, py, palette[cl % np]);
        for (const char *s = m->names[i]; *s; s++) {
            if (*s == '<') {
                fputs("&lt;", f);
            } else if (*s == '&') {
                fputs("&amp;", f);
            } else {
                fputc(*s, f);
            }
        }
        fprintf(f, "</title></circle>\n");
    }
    for (size_t c = 0; c < m->classes; c++) {
        double ly = 50 + 20 * (double)c;
        fprintf(f, "<circle cx=\"%.0f\" cy=\"%.0f\" r=\"5\" fill=\"%s\" stroke=\"black\" stroke-width=\"0.5\"/>\n",
                W + 10, ly, palette[c % (size_t)np]);
        fprintf(f, "<text x=\"%.0f\" y=\"%.0f\">", W + 22, ly + 4);
        for (const char *s = m->class_names[c]; *s; s++) {
            if (*s == '<') {
                fputs("&lt;", f);
            } else if (*s == '&') {
                fputs("&amp;", f);
            } else {
                fputc(*s, f);
            }
        }
        fprintf(f, "</text>\n");
    }
    fprintf(f, "</svg>\n");
    return out_close(&o);
}

int
cmd_mds(int argc, char **argv)
{
    static const struct option opts[] = {
        {"dims", required_argument, NULL, 'd'},
        {"output", required_argument, NULL, 'o'},
        {"svg", required_argument, NULL, 's'},
        {"title", required_argument, NULL, 't'},
        {"json", no_argument, NULL, 'j'},
        {"labels", required_argument, NULL, 'l'},
        {NULL, 0, NULL, 0},
    };
    int dims = 2, c;
    const char *out = NULL, *svg = NULL, *title = NULL, *labels = NULL;
    bool json = false;
    while ((c = getopt_long(argc, argv, ":o:", opts, NULL)) != -1) {
        switch (c) {
        case 'd':
            if (!parse_int(optarg, 1, 100, &dims)) {
                return usage_error("--dims needs an integer between 1 and 100, not '%s'", optarg);
            }
            break;
        case 'o': out = optarg; break;
        case 's': svg = optarg; break;
        case 't': title = optarg; break;
        case 'l': labels = optarg; break;
        case 'j': json = true; break;
        default:
            return option_error("mds", c, argv);
        }
    }
    if (optind + 1 != argc) {
        return usage_error("%s needs exactly one MATRIX.csv argument (from `specl2 matrix -o`)",
                           "mds");
    }
    if (svg && strcmp(svg, "-") == 0 && (json || !out || strcmp(out, "-") == 0)) {
        return usage_error("mds: --svg - would share standard output with the %s; give -o FILE (or an "
                           "SVG file name)",
                           json ? "JSON" : "coordinates' CSV");
    }
    const char *path = argv[optind];
    lmatrix m;
    int rc = lmatrix_read(path, &m);
    if (rc != 0) {
        return rc;
    }
    if (labels && (rc = labels_from_csv(labels, NULL, m.count, m.names, m.labels)) != 0) {
        lmatrix_free(&m);
        return rc;
    }
    if ((size_t)dims > m.count) {
        fprintf(stderr, "specl2: %s: %zu shapes cannot be placed in %d dimensions; use --dims <= %zu\n",
                path, m.count, dims, m.count);
        lmatrix_free(&m);
        return EXIT_BAD_INPUT;
    }
    if (!lmatrix_classes(&m)) {
        m.classes = 0;
    }
    double *xy = malloc(m.count * (size_t)dims * sizeof(double));
    double *ev = malloc((size_t)dims * sizeof(double));
    sl2_error err;
    sl2_error_clear(&err);
    if (!xy || !ev) {
        rc = EXIT_INTERNAL;
        goto done;
    }
    if (sl2_mds(m.count, m.d, dims, xy, ev, &err) != SL2_OK) {
        rc = fail(path, &err);
        goto done;
    }
    if (svg) {
        char t[512];
        snprintf(t, sizeof(t), "classical MDS of %s (%zu shapes)", path, m.count);
        if ((rc = write_svg(svg, &m, xy, dims, title ? title : t)) != 0) {
            goto done;
        }
    }
    if (json) {
        json_t *pts = json_array(), *eva = json_array();
        for (int a = 0; a < dims; a++) {
            json_array_append_new(eva, json_real(ev[a]));
        }
        for (size_t i = 0; i < m.count; i++) {
            json_array_append_new(pts, json_pack("{s:s, s:s, s:o}", "name", m.names[i], "label",
                                                 m.labels[i], "coords",
                                                 json_row(xy + i * (size_t)dims, (size_t)dims)));
        }
        rc = json_print(json_pack("{s:i, s:o, s:o}", "dims", dims, "eigenvalues", eva, "points", pts));
        if (!out) {
            goto done;
        }
    }
    outfile o;
    FILE *f = out_open(&o, out);
    if (!f) {
        rc = EXIT_BAD_INPUT;
        goto done;
    }
    fputs("name,label", f);
    for (int a = 0; a < dims; a++) {
        fprintf(f, ",%c%d", 'x', a + 1);
    }
    fputc('\n', f);
    for (size_t i = 0; i < m.count; i++) {
        csv_field(f, m.names[i]);
        fputc(',', f);
        csv_field(f, m.labels[i]);
        for (int a = 0; a < dims; a++) {
            fprintf(f, ",%.17g", xy[i * (size_t)dims + a]);
        }
        fputc('\n', f);
    }
    rc = out_close(&o);
done:
    free(xy);
    free(ev);
    lmatrix_free(&m);
    return rc;
}

/* ------------------------------------------------------------ evaluate */

int
cmd_evaluate(int argc, char **argv)
{
    static const struct option opts[] = {
        {"json", no_argument, NULL, 'j'},
        {"confusion", required_argument, NULL, 'c'},
        {"labels", required_argument, NULL, 'l'},
        {NULL, 0, NULL, 0},
    };
    bool json = false;
    const char *confusion = NULL, *labels = NULL;
    int c;
    while ((c = getopt_long(argc, argv, ":", opts, NULL)) != -1) {
        switch (c) {
        case 'j': json = true; break;
        case 'c': confusion = optarg; break;
        case 'l': labels = optarg; break;
        default:
            return option_error("evaluate", c, argv);
        }
    }
    if (optind + 1 != argc) {
        return usage_error("%s needs exactly one MATRIX.csv argument", "evaluate");
    }
    if (!output_ok(confusion)) {
        return EXIT_BAD_INPUT; /* before the metrics are printed */
    }
    lmatrix m;
    int rc = lmatrix_read(argv[optind], &m);
    if (rc != 0) {
        return rc;
    }
    if (labels && (rc = labels_from_csv(labels, NULL, m.count, m.names, m.labels)) != 0) {
        lmatrix_free(&m);
        return rc;
    }
    rc = evaluate_matrix(&m, json, confusion, NULL);
    lmatrix_free(&m);
    return rc;
}
