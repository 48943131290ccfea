/* clients/cmd_surface.c: specl2 geodesic, evaluate-map, export, segment,
 * sulci (sl2/surface.h). Every per-vertex file here (input and output) is
 * indexed like the mesh file's vertices, 0-based, one value per line;
 * vertices the mesh dropped (unused or in dropped components) read as
 * unknown and are written as "nan" (scalars) or 0 (labels). */
#define _GNU_SOURCE
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <unistd.h>

#include <jansson.h>

#include "sl2/sl2.h"
#include "sl2/surface.h"
#include "cli.h"

/* ------------------------------------------------------------ small files */

/* What the first bytes of a file that should hold text numbers say it is
 * instead ("an OFF mesh", ...), or NULL for text. */
static const char *
not_text(const unsigned char *b, size_t n)
{
    if (sl2_spectrum_sniff(b, n)) {
        return "a specl2 spectrum file";
    }
    if (n >= 4 && (memcmp(b, "ply\n", 4) == 0 || memcmp(b, "ply\r", 4) == 0)) {
        return "a PLY mesh";
    }
    if (n >= 3 && memcmp(b, "OFF", 3) == 0) {
        return "an OFF mesh";
    }
    if (n >= 3 && memcmp(b, "\xff\xff\xfe", 3) == 0) {
        return "a FreeSurfer surface";
    }
    for (size_t i = 0; i < n; i++) {
        if (b[i] == 0 || (b[i] < 0x20 && !strchr("\t\n\v\f\r", b[i])) || b[i] == 0x7f) {
            return "binary data";
        }
    }
    return NULL;
}

/* Whitespace-separated numbers ('#' starts a comment to the end of line),
 * lines of any length. *vals new (free()). Prints the error and returns
 * false on failure. */
static bool
read_numbers(const char *path, double **vals, size_t *count)
{
    /* the whole file at once, so that a pipe (<(zcat ...), /dev/stdin) is
     * read once: sniffed, then parsed from memory */
    FILE *in = fopen(path, "rb");
    if (!in) {
        fprintf(stderr, "specl2: %s: cannot open: %s\n", path, strerror(errno));
        return false;
    }
    size_t nh = 0;
    unsigned char *data = (unsigned char *)slurp_stream(in, &nh);
    if (!data) {
        if (errno == ENOMEM) {
            fprintf(stderr, "specl2: out of memory reading %s (at most 4 GB)\n", path);
        } else {
            fprintf(stderr, "specl2: %s: cannot read: %s\n", path, strerror(errno));
        }
        fclose(in);
        return false;
    }
    fclose(in);
    if (sl2_vertex_data_sniff(data, nh)) { /* GIfTI, FreeSurfer, gzip: the core reads them */
        sl2_error err;
        sl2_error_clear(&err);
        sl2_status st = sl2_vertex_data_read_buffer(data, nh, path, 0, vals, count, &err);
        free(data);
        if (st != SL2_OK) {
            fprintf(stderr, "specl2: %s\n", err.message);
            return false;
        }
        return true;
    }
    const char *what = not_text(data, nh < 4096 ? nh : 4096);
    if (what) {
        fprintf(stderr, "specl2: %s: this is %s; per-vertex values are read from text (one number "
                        "per vertex), GIfTI data files (.shape.gii, .func.gii, .label.gii) or "
                        "FreeSurfer curvature-format files (lh.sulc)\n",
                path, what);
        free(data);
        return false;
    }
    /* fmemopen of an empty buffer fails on older glibc: a one-byte newline */
    FILE *f = nh > 0 ? fmemopen(data, nh, "r") : fmemopen((char[]){"\n"}, 1, "r");
    if (!f) {
        fprintf(stderr, "specl2: %s: cannot read: %s\n", path, strerror(errno));
        free(data);
        return false;
    }
    size_t n = 0, cap = 1024;
    double *v = malloc(cap * sizeof(double));
    char *line = NULL;
    size_t lcap = 0, lineno = 0;
    bool ok = v != NULL;
    while (ok && getline(&line, &lcap, f) >= 0) {
        lineno++;
        char *hash = strchr(line, '#');
        if (hash) {
            *hash = 0;
        }
        char *p = line;
        for (;;) {
            p += strspn(p, " \t\r\n,");
            if (!*p) {
                break;
            }
            char *end;
            double x = strtod(p, &end);
            if (end == p || (*end && !strchr(" \t\r\n,", *end))) {
                int tl = (int)strcspn(p, " \t\r\n,");
                fprintf(stderr, "specl2: %s:%zu: '%.*s%s' is not a number\n", path, lineno,
                        tl > 40 ? 40 : tl, p, tl > 40 ? "..." : "");
                ok = false;
                break;
            }
            if (n == cap) {
                cap *= 2;
                double *nv = realloc(v, cap * sizeof(double));
                if (!nv) {
                    ok = false;
                    break;
                }
                v = nv;
            }
            v[n++] = x;
            p = end;
        }
    }
    free(line);
    fclose(f);
    free(data);
    if (!ok || !v) {
        if (!v || n == cap) {
            fprintf(stderr, "specl2: out of memory reading %s\n", path);
        }
        free(v);
        return false;
    }
    *vals = v;
    *count = n;
    return true;
}

/* integers (1-based when one_based), as read_numbers */
static bool
read_ints(const char *path, int64_t **out, size_t *count, bool one_based)
{
    double *v;
    size_t n;
    if (!read_numbers(path, &v, &n)) {
        return false;
    }
    int64_t *r = malloc((n ? n : 1) * sizeof(int64_t));
    if (!r) {
        free(v);
        fprintf(stderr, "specl2: out of memory reading %s\n", path);
        return false;
    }
    for (size_t i = 0; i < n; i++) {
        if (v[i] != floor(v[i]) || fabs(v[i]) > 1e15) {
            fprintf(stderr, "specl2: %s: value %zu (%g) is not an integer\n", path, i + 1, v[i]);
            free(v);
            free(r);
            return false;
        }
        r[i] = (int64_t)v[i] - (one_based ? 1 : 0);
    }
    free(v);
    *out = r;
    *count = n;
    return true;
}

/* A per-input-vertex file of scalars for the mesh read from mesh_path ->
 * compact array (new). */
static double *
read_vertex_scalars(const char *path, const sl2_mesh *m, const char *mesh_path)
{
    double *v;
    size_t n;
    if (!read_numbers(path, &v, &n)) {
        return NULL;
    }
    size_t nin = sl2_mesh_input_vertex_count(m), nc = sl2_mesh_vertex_count(m);
    if (n != nin) {
        fprintf(stderr, "specl2: %s has %zu values but %s has %zu vertices (one per vertex in file "
                        "order: is %s for another mesh?)\n",
                path, n, mesh_path, nin, path);
        free(v);
        return NULL;
    }
    double *c = malloc(nc * sizeof(double));
    if (!c) {
        free(v);
        return NULL;
    }
    for (size_t i = 0; i < nc; i++) {
        c[i] = v[sl2_mesh_input_index(m, i)];
    }
    free(v);
    return c;
}

static int32_t *
read_vertex_labels(const char *path, const sl2_mesh *m, const char *mesh_path)
{
    int64_t *v;
    size_t n;
    if (!read_ints(path, &v, &n, false)) {
        return NULL;
    }
    size_t nin = sl2_mesh_input_vertex_count(m), nc = sl2_mesh_vertex_count(m);
    if (n != nin) {
        fprintf(stderr, "specl2: %s has %zu labels but %s has %zu vertices (one per vertex in file "
                        "order: is %s for another mesh?)\n",
                path, n, mesh_path, nin, path);
        free(v);
        return NULL;
    }
    int32_t *c = malloc(nc * sizeof(int32_t));
    for (size_t i = 0; c && i < nc; i++) {
        int64_t x = v[sl2_mesh_input_index(m, i)];
        if (x < 0 || x > INT32_MAX) {
            fprintf(stderr, "specl2: %s: label %lld of vertex %zu is negative or too large\n", path,
                    (long long)x, sl2_mesh_input_index(m, i));
            free(c);
            c = NULL;
        } else {
            c[i] = (int32_t)x;
        }
    }
    free(v);
    return c;
}

/* whether some label is positive (0 = none; read_vertex_labels refuses
 * negative ones) */
static bool
any_label(const int32_t *lab, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        if (lab[i] > 0) {
            return true;
        }
    }
    return false;
}

/* An output named *.gii (any case) is written as GIfTI, anything else
 * (and "-") as text. */
static bool
gifti_name(const char *path)
{
    size_t n = path ? strlen(path) : 0;
    return n > 4 && strcasecmp(path + n - 4, ".gii") == 0;
}

/* output_ok() for a per-vertex output; *.gii.gz is refused (a GIfTI file
 * keeps its arrays compressed inside and is not gzipped as a whole: the
 * viewers would not read it, and text under that name would mislead) */
static bool
vertex_output_ok(const char *path)
{
    size_t n = path ? strlen(path) : 0;
    if (n > 7 && strcasecmp(path + n - 7, ".gii.gz") == 0) {
        fprintf(stderr, "specl2: %s: GIfTI outputs are written uncompressed (their data arrays are "
                        "compressed inside); name it %.*s\n", path, (int)(n - 3), path);
        return false;
    }
    return output_ok(path);
}

/* per compact vertex -> one value per input vertex (dropped: nan or 0) in
 * a GIfTI file */
static int
write_vertex_gifti(const char *path, const sl2_mesh *m, const double *sv, const int32_t *lv)
{
    size_t nin = sl2_mesh_input_vertex_count(m);
    double *v = malloc((nin > 0 ? nin : 1) * sizeof *v);
    if (!v) {
        fprintf(stderr, "specl2: out of memory writing %s\n", path);
        return EXIT_INTERNAL;
    }
    for (size_t i = 0; i < nin; i++) {
        int64_t c = sl2_mesh_compact_index(m, i);
        v[i] = lv ? (c < 0 ? 0.0 : (double)lv[c]) : (c < 0 ? NAN : sv[c]);
    }
    sl2_error err;
    sl2_error_clear(&err);
    sl2_status st = sl2_vertex_data_write(path, v, nin, lv != NULL, &err);
    free(v);
    if (st != SL2_OK) {
        fprintf(stderr, "specl2: %s\n", err.message);
        return st == SL2_ENOMEM ? EXIT_INTERNAL : EXIT_BAD_INPUT;
    }
    return 0;
}

/* scalars per compact vertex -> one line per input vertex */
static int
write_vertex_scalars(const char *path, const sl2_mesh *m, const double *v)
{
    if (gifti_name(path)) {
        return write_vertex_gifti(path, m, v, NULL);
    }
    outfile o;
    FILE *f = out_open(&o, path);
    if (!f) {
        return EXIT_BAD_INPUT;
    }
    size_t nin = sl2_mesh_input_vertex_count(m);
    for (size_t i = 0; i < nin; i++) {
        int64_t c = sl2_mesh_compact_index(m, i);
        if (c < 0) {
            fputs("nan\n", f);
        } else {
            fprintf(f, "%.10g\n", v[c]);
        }
    }
    return out_close(&o);
}

static int
write_vertex_labels(const char *path, const sl2_mesh *m, const int32_t *v)
{
    if (gifti_name(path)) {
        return write_vertex_gifti(path, m, NULL, v);
    }
    outfile o;
    FILE *f = out_open(&o, path);
    if (!f) {
        return EXIT_BAD_INPUT;
    }
    size_t nin = sl2_mesh_input_vertex_count(m);
    for (size_t i = 0; i < nin; i++) {
        int64_t c = sl2_mesh_compact_index(m, i);
        fprintf(f, "%ld\n", c < 0 ? 0L : (long)v[c]);
    }
    return out_close(&o);
}

/* input vertex -> compact, with a message when dropped or out of range:
 * "specl2: PRE IN POST is out of range: MESH has N vertices" or "... is
 * not on the surface of MESH (...)"; mesh: its file */
static bool
to_compact(const sl2_mesh *m, const char *mesh, int64_t in, int32_t *out, const char *pre, const char *post)
{
    if (in < 0 || (size_t)in >= sl2_mesh_input_vertex_count(m)) {
        fprintf(stderr, "specl2: %s %lld%s is out of range: %s has %zu vertices\n", pre, (long long)in, post,
                mesh, sl2_mesh_input_vertex_count(m));
        return false;
    }
    int64_t c = sl2_mesh_compact_index(m, (size_t)in);
    if (c < 0) {
        fprintf(stderr,
                "specl2: %s %lld%s is not on the surface of %s (no face uses it, or it was in a dropped "
                "component)\n",
                pre, (long long)in, post, mesh);
        return false;
    }
    *out = (int32_t)c;
    return true;
}

/* ------------------------------------------------------------ geodesic */

int
cmd_geodesic(int argc, char **argv)
{
    static const struct option opts[] = {
        {"source", required_argument, NULL, 's'},
        {"output", required_argument, NULL, 'o'},
        {"t-factor", required_argument, NULL, 't'},
        {"largest-component", no_argument, NULL, 'L'},
        {"drop-degenerate", no_argument, NULL, 'G'},
        {NULL, 0, NULL, 0},
    };
    const char *src_arg = NULL, *out = NULL;
    sl2_geodesic_opts go;
    sl2_geodesic_opts_init(&go);
    sl2_mesh_opts mo;
    sl2_mesh_opts_init(&mo);
    int c;
    while ((c = getopt_long(argc, argv, ":s:o:", opts, NULL)) != -1) {
        switch (c) {
        case 's': src_arg = optarg; break;
        case 'o': out = optarg; break;
        case 't':
            /* 1e-6..1e6 give the same distances to 1% on a 642-vertex sphere; 1e300 gave 0 everywhere */
            if (!parse_real(optarg, 1e-6, 1e6, &go.t_factor)) {
                return usage_error("geodesic: --t-factor needs a number between 1e-6 and 1e6 (the heat time "
                                   "in squared mean edge lengths; default 1), not '%s'",
                                   optarg);
            }
            break;
        case 'L': mo.largest_component = true; break;
        case 'G': mo.drop_degenerate = true; break;
        default: return option_error("geodesic", c, argv);
        }
    }
    if (optind + 1 != argc || !src_arg) {
        return usage_error("%s needs MESH and --source V[,V...]", "geodesic");
    }
    if (!vertex_output_ok(out)) {
        return EXIT_BAD_INPUT;
    }
    const char *path = argv[optind];
    sl2_error err;
    sl2_error_clear(&err);
    sl2_mesh *m = NULL;
    if (read_surface_eig(path, &mo, &m, NULL, &err) != SL2_OK) {
        return fail(path, &err);
    }
    size_t ns = 0;
    int32_t src[256];
    for (const char *p = src_arg; *p;) {
        char *end;
        long long v = strtoll(p, &end, 10);
        if (end == p || ns == 256 || (*end && *end != ',')) {
            sl2_mesh_destroy(m);
            return usage_error("geodesic: --source '%s' must be up to 256 comma-separated vertex numbers",
                               src_arg);
        }
        if (!to_compact(m, path, v, &src[ns], "--source vertex", "")) {
            sl2_mesh_destroy(m);
            return EXIT_BAD_INPUT;
        }
        ns++;
        p = *end ? end + 1 : end;
    }
    sl2_geodesic *g = NULL;
    double *d = malloc(sl2_mesh_vertex_count(m) * sizeof(double));
    int rc;
    if (!d) {
        fprintf(stderr, "specl2: out of memory\n");
        rc = EXIT_INTERNAL;
    } else if (sl2_geodesic_build(m, &go, &g, &err) != SL2_OK ||
               sl2_geodesic_distance(g, ns, src, d, &err) != SL2_OK) {
        rc = fail(path, &err);
    } else {
        rc = write_vertex_scalars(out, m, d);
    }
    free(d);
    sl2_geodesic_destroy(g);
    sl2_mesh_destroy(m);
    return rc;
}

/* ------------------------------------------------------------ map CSV */

/* A map CSV as `specl2 map` writes it: a header, then a row per input
 * vertex of the source, `vertex,triangle,w0,w1,w2,nearest_vertex`, or
 * `vertex,,,,,` for a vertex the map could not place (no face of the
 * source uses it). Vertices and triangles are numbered as in the files. */
typedef struct {
    size_t rows;
    int64_t *vertex;  /* per row: source input vertex */
    int64_t *tri;     /* target input triangle, -1 if none */
    double *w;        /* 3 per row */
    int64_t *nearest; /* target input vertex, -1 if none */
    size_t *line;     /* the row's line in the file */
    /* filled by map_csv_check(): compact vertices and triangles, -1 none */
    int32_t *csrc;    /* source vertex (when the source mesh is known) */
    int32_t *ctri;    /* target triangle */
    int32_t *cnear;   /* target vertex */
} map_csv;

static void
map_csv_free(map_csv *mc)
{
    free(mc->vertex);
    free(mc->tri);
    free(mc->w);
    free(mc->nearest);
    free(mc->line);
    free(mc->csrc);
    free(mc->ctri);
    free(mc->cnear);
    memset(mc, 0, sizeof(*mc));
}

/* the whole of s as a number >= 0 (a vertex or triangle number) */
static bool
parse_index(const char *s, int64_t *out)
{
    char *end;
    errno = 0;
    long long v = strtoll(s, &end, 10);
    if (errno || end == s || *end || v < 0 || !(*s >= '0' && *s <= '9')) {
        return false;
    }
    *out = v;
    return true;
}

/* Tolerances of a barycentric weight: sl2_map writes each in [0, 1] and
 * their sum 1 to a few ulps (-5.6e-17 and a sum off by 2.2e-16 seen on
 * fsaverage5 white -> pial). */
#define MAP_W_TOL 1e-9
#define MAP_SUM_TOL 1e-6

/* One data row (NUL-terminated, no newline) into row r; prints the error. */
static bool
map_csv_row(const char *path, size_t lineno, char *line, map_csv *mc, size_t r)
{
    static const char *names[6] = {"vertex", "triangle", "w0", "w1", "w2", "nearest_vertex"};
    char *f[6];
    int nf = 0;
    for (char *p = line;; p++) {
        if (nf < 6) {
            f[nf] = p;
        }
        nf++;
        p += strcspn(p, ",");
        if (!*p) {
            break;
        }
        *p = 0;
    }
    if (nf != 6) {
        fprintf(stderr, "specl2: %s:%zu: %d fields; a map row has 6: vertex,triangle,w0,w1,w2,nearest_vertex\n",
                path, lineno, nf);
        return false;
    }
    if (!parse_index(f[0], &mc->vertex[r])) {
        fprintf(stderr, "specl2: %s:%zu: source vertex '%.40s' is not a vertex number (an integer >= 0)\n",
                path, lineno, f[0]);
        return false;
    }
    mc->line[r] = lineno;
    if (!*f[1] && !*f[2] && !*f[3] && !*f[4] && !*f[5]) {
        mc->tri[r] = mc->nearest[r] = -1; /* a source vertex the map could not place */
        mc->w[3 * r] = mc->w[3 * r + 1] = mc->w[3 * r + 2] = 0;
        return true;
    }
    bool tri_ok = parse_index(f[1], &mc->tri[r]);
    if (!tri_ok || !parse_index(f[5], &mc->nearest[r])) {
        int bad = tri_ok ? 5 : 1;
        fprintf(stderr, "specl2: %s:%zu: %s '%.40s' is not a %s number (an integer >= 0)\n", path, lineno,
                names[bad], f[bad], bad == 1 ? "triangle" : "vertex");
        return false;
    }
    double *w = mc->w + 3 * r;
    for (int k = 0; k < 3; k++) {
        char *end;
        w[k] = strtod(f[2 + k], &end);
        if (end == f[2 + k] || *end || !isfinite(w[k])) {
            fprintf(stderr, "specl2: %s:%zu: %s '%.40s' is not a finite number\n", path, lineno,
                    names[2 + k], f[2 + k]);
            return false;
        }
    }
    double sum = w[0] + w[1] + w[2];
    if (!(w[0] >= -MAP_W_TOL && w[0] <= 1 + MAP_W_TOL && w[1] >= -MAP_W_TOL && w[1] <= 1 + MAP_W_TOL &&
          w[2] >= -MAP_W_TOL && w[2] <= 1 + MAP_W_TOL) ||
        fabs(sum - 1) > MAP_SUM_TOL) {
        fprintf(stderr,
                "specl2: %s:%zu: weights %.17g, %.17g, %.17g are not barycentric (each in [0, 1], "
                "summing to 1)\n",
                path, lineno, w[0], w[1], w[2]);
        return false;
    }
    return true;
}

/* Read a map CSV, checking each row on its own (six fields, numbers >= 0,
 * barycentric weights); map_csv_check() then checks it against the meshes.
 * Prints the error ("specl2: MAP.csv:LINE: ...") and returns false. */
static bool
read_map_csv(const char *path, map_csv *mc)
{
    memset(mc, 0, sizeof(*mc));
    FILE *f = fopen(path, "r");
    if (!f) {
        fprintf(stderr, "specl2: %s: cannot open: %s\n", path, strerror(errno));
        return false;
    }
    char *line = NULL;
    size_t lcap = 0;
    ssize_t len = getline(&line, &lcap, f);
    if (len < 0 || strncmp(line, "vertex,triangle,w0,w1,w2,nearest_vertex", 39) != 0) {
        fprintf(stderr,
                "specl2: %s:1: not a map (expected the header vertex,triangle,w0,w1,w2,nearest_vertex "
                "written by `specl2 map`)\n",
                path);
        free(line);
        fclose(f);
        return false;
    }
    size_t cap = 0, lineno = 1;
    bool ok = true;
    while (ok && (len = getline(&line, &lcap, f)) >= 0) {
        lineno++;
        while (len > 0 && (line[len - 1] == '\n' || line[len - 1] == '\r')) {
            line[--len] = 0;
        }
        if (len == 0) {
            continue;
        }
        if (mc->rows == cap) {
            cap = cap ? 2 * cap : 4096;
            int64_t *v = realloc(mc->vertex, cap * sizeof(int64_t));
            mc->vertex = v ? v : mc->vertex;
            int64_t *t = realloc(mc->tri, cap * sizeof(int64_t));
            mc->tri = t ? t : mc->tri;
            double *w = realloc(mc->w, 3 * cap * sizeof(double));
            mc->w = w ? w : mc->w;
            int64_t *nv = realloc(mc->nearest, cap * sizeof(int64_t));
            mc->nearest = nv ? nv : mc->nearest;
            size_t *l = realloc(mc->line, cap * sizeof(size_t));
            mc->line = l ? l : mc->line;
            if (!v || !t || !w || !nv || !l) {
                fprintf(stderr, "specl2: out of memory reading %s\n", path);
                ok = false;
                break;
            }
        }
        ok = map_csv_row(path, lineno, line, mc, mc->rows);
        mc->rows += ok;
    }
    free(line);
    fclose(f);
    if (ok && mc->rows == 0) {
        fprintf(stderr, "specl2: %s: a map header but no rows\n", path);
        ok = false;
    }
    if (!ok) {
        map_csv_free(mc);
    }
    return ok;
}

/* input triangle numbering of a mesh -> compact triangles (new; -1 none) */
static int64_t *
triangle_inverse(const sl2_mesh *m, size_t *n_in)
{
    size_t nf = sl2_mesh_face_count(m), mx = 0;
    for (size_t t = 0; t < nf; t++) {
        size_t i = sl2_mesh_triangle_input_index(m, t);
        mx = i + 1 > mx ? i + 1 : mx;
    }
    int64_t *inv = malloc((mx ? mx : 1) * sizeof(int64_t));
    if (!inv) {
        return NULL;
    }
    for (size_t i = 0; i < mx; i++) {
        inv[i] = -1;
    }
    for (size_t t = 0; t < nf; t++) {
        inv[sl2_mesh_triangle_input_index(m, t)] = (int64_t)t;
    }
    *n_in = mx;
    return inv;
}

/* Check a map read by read_map_csv() against its target dst (dst_path)
 * and, when src is not NULL, its source: every source vertex has one row
 * (numbered below the source's vertex count, or below the row count when
 * the source is not known), a row places exactly the vertices on the
 * source's surface, and triangles and nearest vertices are on the target's
 * surface. Fills mc->ctri, mc->cnear (and mc->csrc with src). Prints the
 * error and returns false. */
static bool
map_csv_check(const char *path, map_csv *mc, const sl2_mesh *src, const char *src_path,
              const sl2_mesh *dst, const char *dst_path)
{
    size_t rows = mc->rows, nsrc = src ? sl2_mesh_input_vertex_count(src) : rows;
    size_t ndst = sl2_mesh_input_vertex_count(dst), ntri = 0;
    size_t *first = calloc(nsrc ? nsrc : 1, sizeof(size_t)); /* line of the vertex's row */
    int64_t *tinv = triangle_inverse(dst, &ntri);
    mc->csrc = malloc(rows * sizeof(int32_t));
    mc->ctri = malloc(rows * sizeof(int32_t));
    mc->cnear = malloc(rows * sizeof(int32_t));
    bool ok = first && tinv && mc->csrc && mc->ctri && mc->cnear;
    if (!ok) {
        fprintf(stderr, "specl2: out of memory checking %s\n", path);
    }
    for (size_t r = 0; ok && r < rows; r++) {
        int64_t v = mc->vertex[r], t = mc->tri[r], nv = mc->nearest[r];
        size_t ln = mc->line[r];
        ok = false;
        if ((uint64_t)v >= nsrc) {
            if (src) {
                fprintf(stderr, "specl2: %s:%zu: source vertex %lld is out of range: %s has %zu vertices\n",
                        path, ln, (long long)v, src_path, nsrc);
            } else {
                fprintf(stderr,
                        "specl2: %s:%zu: source vertex %lld is out of range: the map has %zu rows, one "
                        "per source vertex, numbered 0..%zu\n",
                        path, ln, (long long)v, rows, rows - 1);
            }
        } else if (first[v]) {
            fprintf(stderr, "specl2: %s:%zu: a second row for source vertex %lld (the first is line %zu)\n",
                    path, ln, (long long)v, first[v]);
        } else if (src && (sl2_mesh_compact_index(src, (size_t)v) < 0) != (t < 0)) {
            fprintf(stderr,
                    t < 0 ? "specl2: %s:%zu: source vertex %lld has no image, but it is on the surface of %s\n"
                          : "specl2: %s:%zu: source vertex %lld has an image, but it is not on the surface "
                            "of %s (no face uses it, or it was in a dropped component)\n",
                    path, ln, (long long)v, src_path);
        } else if (t >= 0 && ((uint64_t)t >= ntri || tinv[t] < 0)) {
            fprintf(stderr, "specl2: %s:%zu: triangle %lld is not a triangle of %s (%s)\n", path, ln,
                    (long long)t, dst_path,
                    (uint64_t)t >= ntri ? "out of range" : "it was dropped with its component");
        } else if (t >= 0 && ((uint64_t)nv >= ndst || sl2_mesh_compact_index(dst, (size_t)nv) < 0)) {
            fprintf(stderr, "specl2: %s:%zu: nearest vertex %lld is not on the surface of %s (%s)\n", path,
                    ln, (long long)nv, dst_path,
                    (uint64_t)nv >= ndst ? "out of range" : "no face uses it, or it was in a dropped component");
        } else {
            ok = true;
            first[v] = ln;
            mc->csrc[r] = src ? (int32_t)sl2_mesh_compact_index(src, (size_t)v) : -1;
            mc->ctri[r] = t >= 0 ? (int32_t)tinv[t] : -1;
            mc->cnear[r] = t >= 0 ? (int32_t)sl2_mesh_compact_index(dst, (size_t)nv) : -1;
        }
    }
    if (ok && src && rows != nsrc) {
        fprintf(stderr,
                "specl2: %s has %zu rows but %s has %zu vertices (a map has a row per source vertex: "
                "is %s a map from another mesh?)\n",
                path, rows, src_path, nsrc, path);
        ok = false;
    }
    free(first);
    free(tinv);
    return ok;
}

/* Correspondence pairs (source input vertex, target input vertex; target
 * < 0: unknown), in the file's order. spec: "identity" (i <-> i),
 * "A.vts:B.vts" (row k of A <-> row k of B, 1-based; a source vertex may
 * have several rows: TOSCA's files pair 888 of cat0's 5000 vertices with
 * 2-6 cat1 vertices, and each row is a pair to evaluate) or a text file
 * (row i = the target vertex of source vertex i, 0-based). */
typedef struct truth_pairs {
    int64_t *src, *dst;
    size_t n;
} truth_pairs;

static void
truth_free(truth_pairs *tp)
{
    free(tp->src);
    free(tp->dst);
    tp->src = tp->dst = NULL;
    tp->n = 0;
}

static bool
read_truth(const char *spec, size_t n_src, truth_pairs *tp)
{
    tp->src = tp->dst = NULL;
    tp->n = 0;
    const char *colon = strchr(spec, ':');
    if (strcmp(spec, "identity") == 0 || !colon) {
        int64_t *v = NULL;
        size_t n = n_src;
        if (strcmp(spec, "identity") != 0) {
            if (!read_ints(spec, &v, &n, false)) {
                return false;
            }
            if (n != n_src) {
                fprintf(stderr, "specl2: warning: %s has %zu rows for %zu source vertices\n", spec, n, n_src);
            }
            n = n < n_src ? n : n_src;
        }
        tp->src = malloc((n ? n : 1) * sizeof(int64_t));
        tp->dst = malloc((n ? n : 1) * sizeof(int64_t));
        if (!tp->src || !tp->dst) {
            free(v);
            truth_free(tp);
            fprintf(stderr, "specl2: out of memory\n");
            return false;
        }
        for (size_t i = 0; i < n; i++) {
            tp->src[i] = (int64_t)i;
            tp->dst[i] = v ? v[i] : (int64_t)i;
        }
        tp->n = n;
        free(v);
        return true;
    }
    char a[4096];
    snprintf(a, sizeof(a), "%.*s", (int)(colon - spec), spec);
    int64_t *va = NULL, *vb = NULL;
    size_t na, nb;
    if (!read_ints(a, &va, &na, true) || !read_ints(colon + 1, &vb, &nb, true)) {
        free(va);
        return false;
    }
    if (na != nb) {
        fprintf(stderr, "specl2: %s has %zu rows but %s has %zu; they must pair row by row\n", a, na,
                colon + 1, nb);
        free(va);
        free(vb);
        return false;
    }
    for (size_t k = 0; k < na; k++) {
        if (va[k] < 0 || (size_t)va[k] >= n_src) {
            fprintf(stderr, "specl2: %s:%zu: source vertex %lld (1-based) is out of range 1..%zu\n", a,
                    k + 1, (long long)va[k] + 1, n_src);
            free(va);
            free(vb);
            return false;
        }
    }
    tp->src = va;
    tp->dst = vb;
    tp->n = na;
    return true;
}

static json_t *
curve_json(const double *c)
{
    json_t *a = json_array();
    for (int k = 0; k < SL2_EVAL_STEPS; k++) {
        json_array_append_new(a, json_real(c[k]));
    }
    return a;
}

int
cmd_evaluate_map(int argc, char **argv)
{
    static const struct option opts[] = {
        {"truth", required_argument, NULL, 'T'},
        {"symmetry", required_argument, NULL, 'S'},
        {"json", no_argument, NULL, 'j'},
        {"nearest-vertex", no_argument, NULL, 'n'},
        {"samples", required_argument, NULL, 'N'},
        {"threads", required_argument, NULL, 'p'},
        {"errors", required_argument, NULL, 'e'},
        {"largest-component", no_argument, NULL, 'L'},
        {"drop-degenerate", no_argument, NULL, 'G'},
        {NULL, 0, NULL, 0},
    };
    const char *truth_spec = NULL, *sym_spec = NULL, *errors_out = NULL;
    bool json = false, nearest = false;
    int samples = 0, threads = 2;
    sl2_mesh_opts mo;
    sl2_mesh_opts_init(&mo);
    int c;
    while ((c = getopt_long(argc, argv, ":", opts, NULL)) != -1) {
        switch (c) {
        case 'T': truth_spec = optarg; break;
        case 'S': sym_spec = optarg; break;
        case 'j': json = true; break;
        case 'n': nearest = true; break;
        case 'e': errors_out = optarg; break;
        case 'L': mo.largest_component = true; break;
        case 'G': mo.drop_degenerate = true; break;
        case 'N':
            if (!parse_int(optarg, 1, 100000000, &samples)) {
                return usage_error("evaluate-map: --samples '%s' must be a positive integer", optarg);
            }
            break;
        case 'p':
            if (parse_threads("evaluate-map", "--threads", optarg, &threads) != 0) {
                return EXIT_BAD_INPUT;
            }
            break;
        default: return option_error("evaluate-map", c, argv);
        }
    }
    if (optind + 2 != argc || !truth_spec) {
        return usage_error("%s needs MAP.csv TARGET --truth TRUTH", "evaluate-map");
    }
    if (!output_ok(errors_out)) {
        return EXIT_BAD_INPUT;
    }
    const char *map_path = argv[optind], *tpath = argv[optind + 1];
    sl2_error err;
    sl2_error_clear(&err);
    sl2_mesh *m = NULL;
    if (read_surface_eig(tpath, &mo, &m, NULL, &err) != SL2_OK) {
        return fail(tpath, &err);
    }
    map_csv mc;
    if (!read_map_csv(map_path, &mc)) {
        sl2_mesh_destroy(m);
        return EXIT_BAD_INPUT;
    }
    int rc = 0;
    /* complete (map_csv_check): the rows are the source's vertices */
    size_t ns = mc.rows, rows = mc.rows;
    truth_pairs tp = {NULL, NULL, 0}, sp = {NULL, NULL, 0};
    int64_t *selfsym = NULL, *sym_dense = NULL, *row_of = NULL;
    int32_t *mapped = NULL, *mtri = NULL, *tr = NULL, *st = NULL;
    double *bary = NULL, *e = NULL, *es = NULL;
    size_t nself = 0;
    bool sym_rows = false;
    if (!map_csv_check(map_path, &mc, NULL, NULL, m, tpath)) {
        rc = EXIT_BAD_INPUT;
        goto out1;
    }
    if (!read_truth(truth_spec, ns, &tp)) {
        rc = EXIT_BAD_INPUT;
        goto out1;
    }
    if (sym_spec) {
        if (strchr(sym_spec, ':')) {
            if (!read_truth(sym_spec, ns, &sp)) {
                rc = EXIT_BAD_INPUT;
                goto out1;
            }
            /* A.vts:B.sym.vts beside A.vts:B.vts: row k mirrors row k */
            sym_rows = sp.n == tp.n && memcmp(sp.src, tp.src, tp.n * sizeof(int64_t)) == 0;
            if (!sym_rows) {
                /* else by source vertex, which must then have one mirror */
                sym_dense = malloc((ns ? ns : 1) * sizeof(int64_t));
                if (!sym_dense) {
                    fprintf(stderr, "specl2: out of memory\n");
                    rc = EXIT_INTERNAL;
                    goto out1;
                }
                for (size_t i = 0; i < ns; i++) {
                    sym_dense[i] = -1;
                }
                for (size_t k = 0; k < sp.n; k++) {
                    int64_t *d = &sym_dense[sp.src[k]];
                    if (*d >= 0 && *d != sp.dst[k]) {
                        fprintf(stderr,
                                "specl2: --symmetry %s: source vertex %lld (0-based, as in the map; row %zu) "
                                "has two mirror vertices, and its rows do not follow --truth's; give both "
                                "as row-by-row pairs over the same source file (A.vts:B.vts and "
                                "A.vts:B.sym.vts)\n",
                                sym_spec, (long long)sp.src[k], k + 1);
                        rc = EXIT_BAD_INPUT;
                        goto out1;
                    }
                    *d = sp.dst[k];
                }
            }
        } else if (!read_ints(sym_spec, &selfsym, &nself, false)) {
            rc = EXIT_BAD_INPUT;
            goto out1;
        } else if (nself != sl2_mesh_input_vertex_count(m)) {
            fprintf(stderr, "specl2: %s has %zu rows but the target has %zu vertices (a symmetry "
                            "file maps each target vertex to its mirror image)\n",
                    sym_spec, nself, sl2_mesh_input_vertex_count(m));
            rc = EXIT_BAD_INPUT;
            goto out1;
        }
    }
    /* one entry per truth pair: its source vertex's row of the map */
    size_t np = tp.n;
    row_of = malloc((ns ? ns : 1) * sizeof(int64_t));
    mapped = malloc((np ? np : 1) * sizeof(int32_t));
    mtri = malloc((np ? np : 1) * sizeof(int32_t));
    bary = malloc(3 * (np ? np : 1) * sizeof(double));
    tr = malloc((np ? np : 1) * sizeof(int32_t));
    st = malloc((np ? np : 1) * sizeof(int32_t));
    e = malloc((np ? np : 1) * sizeof(double));
    es = malloc((np ? np : 1) * sizeof(double));
    if (!row_of || !mapped || !mtri || !bary || !tr || !st || !e || !es) {
        fprintf(stderr, "specl2: out of memory\n");
        rc = EXIT_INTERNAL;
        goto out1;
    }
    for (size_t i = 0; i < ns; i++) {
        row_of[i] = -1;
    }
    for (size_t r = 0; r < rows; r++) {
        if (mc.vertex[r] >= 0 && (size_t)mc.vertex[r] < ns) {
            row_of[mc.vertex[r]] = (int64_t)r;
        }
    }
    /* pairs with truth and a mapped row; deterministic even subsample
     * when --samples */
    size_t with = 0;
    for (size_t k = 0; k < np; k++) {
        int64_t r = row_of[tp.src[k]];
        with += tp.dst[k] >= 0 && r >= 0 && mc.nearest[r] >= 0;
    }
    size_t stride = (samples > 0 && (size_t)samples < with) ? with / (size_t)samples : 1;
    size_t seen = 0, used = 0;
    for (size_t k = 0; k < np; k++) {
        int64_t s = tp.src[k], tv = tp.dst[k], r = row_of[s];
        tr[k] = -1;
        st[k] = -1;
        mapped[k] = 0;
        mtri[k] = 0;
        bary[3 * k] = 1;
        bary[3 * k + 1] = bary[3 * k + 2] = 0;
        if (tv < 0 || r < 0 || mc.nearest[r] < 0) {
            continue;
        }
        if (seen++ % stride != 0 || (samples > 0 && used == (size_t)samples)) {
            continue;
        }
        used++;
        char w2[600];
        snprintf(w2, sizeof(w2), "--truth %s: source vertex %lld corresponds to target vertex", truth_spec,
                 (long long)s);
        if (!to_compact(m, tpath, tv, &tr[k], w2, ", which")) {
            rc = EXIT_BAD_INPUT;
            goto out1;
        }
        mapped[k] = mc.cnear[r];
        mtri[k] = mc.ctri[r];
        memcpy(bary + 3 * k, mc.w + 3 * r, 3 * sizeof(double));
        int64_t sv = -1;
        if (sym_rows) {
            sv = sp.dst[k];
        } else if (sym_dense) {
            sv = sym_dense[s];
        } else if (selfsym) {
            sv = (tv < (int64_t)nself) ? selfsym[tv] : -1;
        }
        char w3[600];
        snprintf(w3, sizeof(w3), "--symmetry %s: the mirror image of source vertex %lld's true vertex is",
                 sym_spec, (long long)s);
        if (sv >= 0 && !to_compact(m, tpath, sv, &st[k], w3, ", which")) {
            rc = EXIT_BAD_INPUT;
            goto out1;
        }
    }
    sl2_geodesic *g = NULL;
    sl2_map_eval ev;
    double t0 = now_s();
    if (sl2_geodesic_build(m, NULL, &g, &err) != SL2_OK ||
        sl2_map_evaluate(g, sl2_mesh_area(m), np, mapped, nearest ? NULL : mtri,
                         nearest ? NULL : bary, tr, (sp.n || selfsym) ? st : NULL, cpu_threads(threads), &ev,
                         e, es, &err) != SL2_OK) {
        sl2_geodesic_destroy(g);
        rc = fail(tpath, &err);
        goto out1;
    }
    double secs = now_s() - t0;
    sl2_geodesic_destroy(g);
    bool sym = sp.n || selfsym;
    if (errors_out) {
        outfile o;
        FILE *f = out_open(&o, errors_out);
        if (!f) {
            rc = EXIT_BAD_INPUT;
            goto out1;
        }
        fprintf(f, "vertex,error%s\n", sym ? ",error_sym" : "");
        for (size_t k = 0; k < np; k++) {
            if (e[k] < 0) {
                continue;
            }
            fprintf(f, "%lld,%.6g", (long long)tp.src[k], e[k]);
            if (sym) {
                fprintf(f, ",%.6g", es[k]);
            }
            fputc('\n', f);
        }
        rc = out_close(&o);
        if (rc) {
            goto out1;
        }
    }
    const char *point = nearest ? "nearest_vertex" : "barycentric";
    if (json) {
        json_t *th = json_array();
        for (int k = 0; k < SL2_EVAL_STEPS; k++) {
            json_array_append_new(th, json_real(0.01 * k));
        }
        json_t *j = json_pack("{s:s, s:s, s:s, s:I, s:f, s:f, s:f, s:f, s:o, s:o, s:f}",
                              "map", map_path, "target", tpath, "point", point,
                              "pairs", (json_int_t)ev.pairs, "mean", ev.mean, "median", ev.median,
                              "max", ev.max, "sqrt_area", ev.sqrt_area, "thresholds", th,
                              "curve", curve_json(ev.curve), "seconds", secs);
        if (sym) {
            json_object_set_new(j, "mean_sym", json_real(ev.mean_sym));
            json_object_set_new(j, "median_sym", json_real(ev.median_sym));
            json_object_set_new(j, "max_sym", json_real(ev.max_sym));
            json_object_set_new(j, "curve_sym", curve_json(ev.curve_sym));
        }
        rc = json_print(j);
    } else {
        printf("map %s -> %s: %zu pairs with truth (point: %s); errors are geodesic distances "
               "divided by sqrt(target area) = %.6g\n",
               map_path, tpath, ev.pairs, point, ev.sqrt_area);
        printf("mean %.4f  median %.4f  max %.4f", ev.mean, ev.median, ev.max);
        if (sym) {
            printf("   symmetric-aware: mean %.4f  median %.4f  max %.4f", ev.mean_sym,
                   ev.median_sym, ev.max_sym);
        }
        printf("\nthreshold  within%s\n", sym ? "   within_sym" : "");
        for (int k = 0; k < SL2_EVAL_STEPS; k++) {
            printf("%9.2f  %6.4f", 0.01 * k, ev.curve[k]);
            if (sym) {
                printf("   %6.4f", ev.curve_sym[k]);
            }
            putchar('\n');
        }
    }
out1:
    free(row_of);
    free(mapped);
    free(mtri);
    free(bary);
    free(tr);
    free(st);
    free(e);
    free(es);
    truth_free(&tp);
    truth_free(&sp);
    free(sym_dense);
    free(selfsym);
    sl2_mesh_destroy(m);
    map_csv_free(&mc);
    return rc;
}

/* ------------------------------------------------------------ export */

int
cmd_export(int argc, char **argv)
{
    static const struct option opts[] = {
        {"color", required_argument, NULL, 'c'},
        {"output", required_argument, NULL, 'o'},
        {"source", required_argument, NULL, 's'},
        {"largest-component", no_argument, NULL, 'L'},
        {"drop-degenerate", no_argument, NULL, 'G'},
        {NULL, 0, NULL, 0},
    };
    const char *spec = "positions", *out = NULL, *src_path = NULL;
    sl2_mesh_opts mo;
    sl2_mesh_opts_init(&mo);
    int c;
    while ((c = getopt_long(argc, argv, ":c:o:", opts, NULL)) != -1) {
        switch (c) {
        case 'c': spec = optarg; break;
        case 'o': out = optarg; break;
        case 's': src_path = optarg; break;
        case 'L': mo.largest_component = true; break;
        case 'G': mo.drop_degenerate = true; break;
        default: return option_error("export", c, argv);
        }
    }
    if (optind + 1 != argc || !out) {
        return usage_error("%s needs MESH -o OUT.ply", "export");
    }
    int oe = output_errno(out);
    if (oe) {
        /* sl2_ply_write_colored's message, before the colours rather than after */
        fprintf(stderr, "specl2: %s: cannot create %s: %s; check the directory\n", out, out, strerror(oe));
        return EXIT_BAD_INPUT;
    }
    const char *path = argv[optind];
    const char *arg = strchr(spec, ':');
    size_t kind_len = arg ? (size_t)(arg - spec) : strlen(spec);
    arg = arg ? arg + 1 : "";
    int K = 0;
    bool is_eig = strncmp(spec, "eigenfunction", kind_len) == 0 && kind_len == 13;
    bool is_file = (kind_len == 6 && (strncmp(spec, "labels", 6) == 0 || strncmp(spec, "scalar", 6) == 0)) ||
                   (kind_len == 3 && strncmp(spec, "map", 3) == 0);
    if (is_file && !*arg) {
        return usage_error("export: --color %.*s: needs a file name (%.*s:FILE)", (int)kind_len, spec,
                           (int)kind_len, spec);
    }
    if (is_eig && !parse_int(arg, 0, 10000, &K)) {
        return usage_error("export: eigenfunction:K needs a number K, not '%s'", arg);
    }
    sl2_error err;
    sl2_error_clear(&err);
    shape s;
    char why[48];
    snprintf(why, sizeof(why), "--color eigenfunction:%d", K);
    if (shape_load(&s, path, &mo, is_eig ? (K > 1 ? K : 1) : 0, why, false, &err) != SL2_OK) {
        shape_finish(&s);
        return fail(path, &err);
    }
    size_t n = sl2_mesh_vertex_count(s.mesh);
    uint8_t *rgb = malloc(3 * (n ? n : 1));
    int rc = 0;
    if (!rgb) {
        fprintf(stderr, "specl2: out of memory\n");
        shape_finish(&s);
        return EXIT_INTERNAL;
    }
    if (is_eig) {
        sl2_color_scalar(n, sl2_eigen_vectors(s.eigen) + (size_t)K * n, rgb);
    } else if (strncmp(spec, "labels", kind_len) == 0 && kind_len == 6) {
        int32_t *lab = read_vertex_labels(arg, s.mesh, path);
        if (!lab) {
            rc = EXIT_BAD_INPUT;
        } else {
            sl2_color_labels(n, lab, rgb);
        }
        free(lab);
    } else if (strncmp(spec, "scalar", kind_len) == 0 && kind_len == 6) {
        double *v = read_vertex_scalars(arg, s.mesh, path);
        if (!v) {
            rc = EXIT_BAD_INPUT;
        } else {
            sl2_color_scalar(n, v, rgb);
        }
        free(v);
    } else if (strcmp(spec, "curvature") == 0) {
        double *H = malloc(n * sizeof(double));
        if (!H || sl2_mean_curvature(s.mesh, H, &err) != SL2_OK) {
            rc = H ? fail(path, &err) : EXIT_INTERNAL;
        } else {
            sl2_color_scalar(n, H, rgb);
        }
        free(H);
    } else if (strcmp(spec, "positions") == 0) {
        sl2_color_positions(n, sl2_mesh_positions(s.mesh), rgb);
    } else if (strncmp(spec, "map", kind_len) == 0 && kind_len == 3) {
        /* MESH is the map's target; colour it by the source's coordinates */
        map_csv mc;
        sl2_mesh *src = NULL;
        if (!src_path) {
            rc = usage_error("export: --color map:MAP.csv needs --source SOURCE (the map's first mesh)%s", "");
        } else if (!read_map_csv(arg, &mc)) {
            rc = EXIT_BAD_INPUT;
        } else {
            /* a mesh file or a spectrum file (its mesh), as MESH may be */
            if (read_surface_eig(src_path, &mo, &src, NULL, &err) != SL2_OK) {
                rc = fail(src_path, &err);
            } else {
                size_t ns = sl2_mesh_vertex_count(src);
                uint8_t *srgb = malloc(3 * ns), *rrgb = malloc(3 * mc.rows);
                int32_t *near = malloc(mc.rows * sizeof(int32_t));
                if (!srgb || !rrgb || !near) {
                    fprintf(stderr, "specl2: out of memory\n");
                    rc = EXIT_INTERNAL;
                } else if (!map_csv_check(arg, &mc, src, src_path, s.mesh, path)) {
                    rc = EXIT_BAD_INPUT;
                } else {
                    sl2_color_positions(ns, sl2_mesh_positions(src), srgb);
                }
                size_t k = 0;
                for (size_t r = 0; rc == 0 && r < mc.rows; r++) {
                    if (mc.cnear[r] >= 0) {
                        memcpy(rrgb + 3 * k, srgb + 3 * (size_t)mc.csrc[r], 3);
                        near[k++] = mc.cnear[r];
                    }
                }
                if (rc == 0 && sl2_color_map_target(s.mesh, k, near, rrgb, rgb, &err) != SL2_OK) {
                    rc = fail(arg, &err);
                }
                free(srgb);
                free(rrgb);
                free(near);
            }
            sl2_mesh_destroy(src);
            map_csv_free(&mc);
        }
    } else {
        rc = usage_error("export: unknown --color '%s' (eigenfunction:K, labels:FILE, scalar:FILE, "
                         "curvature, positions, map:MAP.csv)",
                         spec);
    }
    if (rc == 0) {
        /* packed, then written whole or not at all (out_open), to a file
         * or standard output: the same bytes as sl2_ply_write_colored */
        void *ply = NULL;
        size_t size = 0;
        outfile o;
        FILE *f;
        if (sl2_ply_pack_colored(s.mesh, rgb, &ply, &size, &err) != SL2_OK) {
            rc = fail(NULL, &err);
        } else if (!(f = out_open(&o, out))) {
            rc = EXIT_BAD_INPUT;
        } else {
            out_write(&o, ply, size);
            rc = out_close(&o);
        }
        free(ply);
    }
    free(rgb);
    shape_finish(&s);
    return rc;
}

/* ------------------------------------------------------------ segment */

/* the image of `segment`/`sulci`: "curvature" or a per-vertex file */
static double *
load_image(const char *spec, const sl2_mesh *m, const char *path)
{
    size_t n = sl2_mesh_vertex_count(m);
    if (strcmp(spec, "curvature") == 0) {
        double *H = malloc((n ? n : 1) * sizeof(double));
        sl2_error err;
        sl2_error_clear(&err);
        if (!H) {
            fprintf(stderr, "specl2: out of memory\n");
            return NULL;
        }
        if (sl2_mean_curvature(m, H, &err) != SL2_OK) {
            fail(path, &err);
            free(H);
            return NULL;
        }
        return H;
    }
    double *I = read_vertex_scalars(spec, m, path);
    for (size_t i = 0; I && i < n; i++) {
        if (!isfinite(I[i])) {
            /* the core would say so too, but name the mesh rather than this file */
            fprintf(stderr, "specl2: %s: the value of vertex %zu is %g; the image needs a finite "
                            "value at every vertex of %s\n",
                    spec, sl2_mesh_input_index(m, i), I[i], path);
            free(I);
            I = NULL;
        }
    }
    return I;
}

int
cmd_segment(int argc, char **argv)
{
    static const struct option opts[] = {
        {"output", required_argument, NULL, 'o'},
        {"image", required_argument, NULL, 'i'},
        {"mu", required_argument, NULL, 'm'},
        {"regions", required_argument, NULL, 'r'},
        {"min-region", required_argument, NULL, 'a'},
        {"u", required_argument, NULL, 'u'},
        {"json", no_argument, NULL, 'j'},
        {"largest-component", no_argument, NULL, 'L'},
        {"drop-degenerate", no_argument, NULL, 'G'},
        {NULL, 0, NULL, 0},
    };
    const char *out = NULL, *image = "curvature", *regions = NULL, *uout = NULL;
    double min_region = 1e-3;
    bool json = false;
    sl2_segment_opts so;
    sl2_segment_opts_init(&so);
    sl2_mesh_opts mo;
    sl2_mesh_opts_init(&mo);
    int c;
    while ((c = getopt_long(argc, argv, ":o:", opts, NULL)) != -1) {
        switch (c) {
        case 'o': out = optarg; break;
        case 'i':
            if (!*optarg) {
                return usage_error("segment: --image needs curvature or a file name, not an empty string%s", "");
            }
            image = optarg;
            break;
        case 'm':
            if (!parse_real(optarg, 0.0, INFINITY, &so.mu) || !(so.mu > 0.0) || !isfinite(so.mu)) {
                return usage_error("segment: --mu needs a positive number (the smallest feature kept "
                                   "grows with it; default 100), not '%s'",
                                   optarg);
            }
            break;
        case 'r': regions = optarg; break;
        case 'a':
            if (!parse_real(optarg, 0.0, 1.0, &min_region)) {
                return usage_error("segment: --min-region needs a fraction of the area in [0, 1], not '%s'", optarg);
            }
            break;
        case 'u': uout = optarg; break;
        case 'j': json = true; break;
        case 'L': mo.largest_component = true; break;
        case 'G': mo.drop_degenerate = true; break;
        default: return option_error("segment", c, argv);
        }
    }
    if (optind + 1 != argc || (!out && !regions && !uout)) {
        return usage_error("%s needs MESH and at least one output: -o MASK.txt, --regions R.txt or --u U.txt",
                           "segment");
    }
    if (!vertex_output_ok(out) || !vertex_output_ok(regions) || !vertex_output_ok(uout)) {
        return EXIT_BAD_INPUT;
    }
    const char *path = argv[optind];
    sl2_error err;
    sl2_error_clear(&err);
    sl2_mesh *m = NULL;
    if (read_surface_eig(path, &mo, &m, NULL, &err) != SL2_OK) {
        return fail(path, &err);
    }
    size_t n = sl2_mesh_vertex_count(m);
    double *I = load_image(image, m, path);
    double *u = malloc(n * sizeof(double));
    uint8_t *mask = malloc(n);
    int32_t *lab = malloc(n * sizeof(int32_t));
    int rc = 0;
    sl2_segment_result res;
    size_t nreg = 0;
    double t0 = now_s();
    if (!I) {
        rc = EXIT_BAD_INPUT;
    } else if (!u || !mask || !lab) {
        fprintf(stderr, "specl2: out of memory\n");
        rc = EXIT_INTERNAL;
    } else if (sl2_segment_chan_vese(m, I, &so, u, mask, &res, &err) != SL2_OK ||
               sl2_mask_components(m, mask, min_region, lab, &nreg, &err) != SL2_OK) {
        rc = fail(path, &err);
    }
    double secs = now_s() - t0;
    if (rc == 0 && out) {
        for (size_t i = 0; i < n; i++) {
            lab[i] = mask[i];
        }
        rc = write_vertex_labels(out, m, lab);
        sl2_mask_components(m, mask, min_region, lab, &nreg, &err);
    }
    if (rc == 0 && regions) {
        rc = write_vertex_labels(regions, m, lab);
    }
    if (rc == 0 && uout) {
        rc = write_vertex_scalars(uout, m, u);
    }
    if (rc == 0) {
        if (json) {
            rc = json_print(json_pack("{s:s, s:s, s:f, s:f, s:f, s:f, s:i, s:f, s:I, s:f}", "mesh",
                                      path, "image", image, "mu", so.mu, "c1", res.c1, "c2",
                                      res.c2, "energy", res.energy, "iterations", res.iterations,
                                      "mask_area", res.mask_area, "regions", (json_int_t)nreg,
                                      "seconds", secs));
        } else {
            fprintf(stderr,
                    "specl2: segment %s: mask %.1f%% of the area, %zu regions (>= %g of the area), "
                    "c1 %.3f c2 %.3f, %d iterations, %.2f s\n",
                    path, 100 * res.mask_area, nreg, min_region, res.c1, res.c2, res.iterations,
                    secs);
        }
    }
    free(I);
    free(u);
    free(mask);
    free(lab);
    sl2_mesh_destroy(m);
    return rc;
}

/* ------------------------------------------------------------ sulci */

int
cmd_sulci(int argc, char **argv)
{
    static const struct option opts[] = {
        {"template", required_argument, NULL, 'T'},
        {"labels", required_argument, NULL, 'l'},
        {"output", required_argument, NULL, 'o'},
        {"n0", required_argument, NULL, '0'},
        {"mu", required_argument, NULL, 'm'},
        {"min-region", required_argument, NULL, 'a'},
        {"min-overlap", required_argument, NULL, 'v'},
        {"per-vertex", no_argument, NULL, 'P'},
        {"truth", required_argument, NULL, 't'},
        {"threads", required_argument, NULL, 'p'},
        {"json", no_argument, NULL, 'j'},
        {NULL, 0, NULL, 0},
    };
    const char *tpath = NULL, *lpath = NULL, *out = NULL, *truth = NULL;
    bool json = false, n0_set = false;
    sl2_sulci_opts so;
    sl2_sulci_opts_init(&so);
    int c;
    while ((c = getopt_long(argc, argv, ":n:o:", opts, NULL)) != -1) {
        switch (c) {
        case 'T': tpath = optarg; break;
        case 'l': lpath = optarg; break;
        case 'o': out = optarg; break;
        case 'n':
            if (!parse_int(optarg, 1, SL2_MAX_DIM, &so.n)) {
                return usage_error("sulci: -n '%s' must be 1..64", optarg);
            }
            break;
        case '0':
            if (!parse_int(optarg, 1, 16, &so.n0)) {
                return usage_error("sulci: --n0 '%s' must be 1..16", optarg);
            }
            n0_set = true;
            break;
        case 'm':
            if (!parse_real(optarg, 0.0, INFINITY, &so.segment.mu) || !(so.segment.mu > 0.0) ||
                !isfinite(so.segment.mu)) {
                return usage_error("sulci: --mu needs a positive number (default 100), not '%s'", optarg);
            }
            break;
        case 'a':
            if (!parse_real(optarg, 0.0, 1.0, &so.min_region)) {
                return usage_error("sulci: --min-region needs a fraction of the area in [0, 1], not '%s'", optarg);
            }
            break;
        case 'v':
            if (!parse_real(optarg, 0.0, 1.0, &so.min_overlap)) {
                return usage_error("sulci: --min-overlap needs a fraction in [0, 1], not '%s'", optarg);
            }
            break;
        case 'P': so.per_vertex = true; break;
        case 't': truth = optarg; break;
        case 'p':
            if (parse_threads("sulci", "--threads", optarg, &so.threads) != 0) {
                return EXIT_BAD_INPUT;
            }
            break;
        case 'j': json = true; break;
        default: return option_error("sulci", c, argv);
        }
    }
    if (optind + 1 != argc || !tpath || !lpath || !out) {
        return usage_error("%s needs --template T --labels T_LABELS.txt TARGET -o LABELS.txt", "sulci");
    }
    if (n0_check("sulci", &so.n0, n0_set, so.n) != 0) {
        return EXIT_BAD_INPUT;
    }
    if (!vertex_output_ok(out)) {
        return EXIT_BAD_INPUT;
    }
    const char *gpath = argv[optind];
    sl2_error err;
    sl2_error_clear(&err);
    shape st, sg;
    memset(&sg, 0, sizeof(sg));
    int rc = 0;
    sl2_embed *et = NULL, *eg = NULL;
    int32_t *tl = NULL, *lab = NULL, *tru = NULL;
    double t0 = now_s();
    char why[32];
    snprintf(why, sizeof(why), "-n %d", so.n);
    /* the meshes, then their label files, then the eigen-solves: a file
     * for another mesh is told at once, not after minutes of solving */
    if (shape_load(&st, tpath, NULL, 0, why, false, &err) != SL2_OK) {
        rc = fail(tpath, &err);
        goto done;
    }
    if (shape_load(&sg, gpath, NULL, 0, why, false, &err) != SL2_OK) {
        rc = fail(gpath, &err);
        goto done;
    }
    tl = read_vertex_labels(lpath, st.mesh, tpath);
    if (!tl) {
        rc = EXIT_BAD_INPUT;
        goto done;
    }
    if (truth && !(tru = read_vertex_labels(truth, sg.mesh, gpath))) {
        rc = EXIT_BAD_INPUT;
        goto done;
    }
    if (!any_label(tl, sl2_mesh_vertex_count(st.mesh))) {
        fprintf(stderr, "specl2: %s: every label is 0, so the template has no region to transfer; "
                        "label its sulci 1, 2, ... (0 = none)\n", lpath);
        rc = EXIT_BAD_INPUT;
        goto done;
    }
    if (tru && !any_label(tru, sl2_mesh_vertex_count(sg.mesh))) {
        fprintf(stderr, "specl2: --truth %s: every label is 0, so there is no region to compare; "
                        "the truth labels the target's sulci 1, 2, ... (0 = none)\n", truth);
        rc = EXIT_BAD_INPUT;
        goto done;
    }
    if (shape_solve(&st, so.n, why, false, &err) != SL2_OK) {
        rc = fail(tpath, &err);
        goto done;
    }
    if (shape_solve(&sg, so.n, why, false, &err) != SL2_OK) {
        rc = fail(gpath, &err);
        goto done;
    }
    double eig_s = now_s() - t0;
    size_t n = sl2_mesh_vertex_count(sg.mesh);
    lab = malloc(n * sizeof(int32_t));
    sl2_sulci_result res;
    if (!lab) {
        fprintf(stderr, "specl2: out of memory\n");
        rc = EXIT_INTERNAL;
        goto done;
    }
    if (sl2_embed_build(st.mesh, st.eigen, so.n, &et, &err) != SL2_OK ||
        sl2_embed_build(sg.mesh, sg.eigen, so.n, &eg, &err) != SL2_OK ||
        sl2_sulci_identify(st.mesh, et, tl, sg.mesh, eg, &so, lab, &res, &err) != SL2_OK) {
        rc = fail(gpath, &err);
        goto done;
    }
    rc = write_vertex_labels(out, sg.mesh, lab);
    if (rc) {
        goto done;
    }
    double mean_dice = -1;
    json_t *dj = NULL;
    if (tru) {
        /* Dice per label of the truth, over its distinct labels (a label
         * 100000000 is one entry, not 10^8) */
        int32_t *labels = malloc((n ? n : 1) * sizeof(int32_t));
        double *area = malloc((n ? n : 1) * sizeof(double));
        double *dice = malloc((n ? n : 1) * sizeof(double));
        size_t K = 0;
        if (labels && area && dice && sl2_vertex_areas(sg.mesh, area, &err) == SL2_OK &&
            sl2_dice_present(n, lab, tru, area, labels, dice, &K, &err) == SL2_OK) {
            double sum = 0;
            dj = json_object();
            for (size_t l = 0; l < K; l++) {
                char key[16];
                snprintf(key, sizeof(key), "%d", (int)labels[l]);
                json_object_set_new(dj, key, json_real(dice[l]));
                sum += dice[l];
            }
            mean_dice = K ? sum / (double)K : -1;
        }
        free(labels);
        free(dice);
        free(area);
    }
    if (json) {
        json_t *j = json_pack("{s:s, s:s, s:i, s:f, s:o, s:I, s:I, s:f, s:f, s:f, s:f}", "template",
                              tpath, "target", gpath, "n", so.n, "distance", res.distance,
                              "signs", signs_json(res.signs, so.n), "regions", (json_int_t)res.regions,
                              "labelled", (json_int_t)res.labelled, "eigen_s", eig_s,
                              "search_s", res.search_s, "map_s", res.map_s, "segment_s",
                              res.segment_s);
        if (dj) {
            json_object_set_new(j, "dice", dj);
            json_object_set_new(j, "mean_dice", json_real(mean_dice));
        }
        rc = json_print(j);
    } else {
        fprintf(stderr,
                "specl2: sulci %s -> %s: d_%d = %.6g, %zu target regions, %zu labelled (eigen %.1f s, "
                "search %.2f s, map %.2f s, segment %.2f s)\n",
                tpath, gpath, so.n, res.distance, res.regions, res.labelled, eig_s, res.search_s,
                res.map_s, res.segment_s);
        if (dj) {
            const char *key;
            json_t *v;
            printf("label  dice\n");
            json_object_foreach(dj, key, v) {
                printf("%5s  %.4f\n", key, json_real_value(v));
            }
            printf("mean   %.4f\n", mean_dice);
            json_decref(dj);
        }
    }
done:
    free(tl);
    free(lab);
    free(tru);
    sl2_embed_destroy(et);
    sl2_embed_destroy(eg);
    shape_finish(&st);
    shape_finish(&sg);
    return rc;
}

/* ------------------------------------------------------------ refine-map */

int
cmd_refine_map(int argc, char **argv)
{
    static const struct option opts[] = {
        {"output", required_argument, NULL, 'o'},
        {"k0", required_argument, NULL, 'a'},
        {"k1", required_argument, NULL, 'b'},
        {"step", required_argument, NULL, 's'},
        {NULL, 0, NULL, 0},
    };
    const char *out = NULL;
    int k0 = 20, k1 = 80, step = 5;
    int c;
    while ((c = getopt_long(argc, argv, ":o:", opts, NULL)) != -1) {
        switch (c) {
        case 'o': out = optarg; break;
        case 'a':
            if (!parse_int(optarg, 1, 1000, &k0)) {
                return usage_error("refine-map: --k0 '%s' must be 1..1000", optarg);
            }
            break;
        case 'b':
            if (!parse_int(optarg, 1, 1000, &k1)) {
                return usage_error("refine-map: --k1 '%s' must be 1..1000", optarg);
            }
            break;
        case 's':
            if (!parse_int(optarg, 1, 1000, &step)) {
                return usage_error("refine-map: --step '%s' must be 1..1000", optarg);
            }
            break;
        default: return option_error("refine-map", c, argv);
        }
    }
    if (optind + 3 != argc || !out) {
        return usage_error("%s needs MAP.csv A B -o OUT.csv", "refine-map");
    }
    if (k0 > k1) {
        return usage_error("refine-map: --k0 must not exceed --k1%s", "");
    }
    if (!output_ok(out)) {
        return EXIT_BAD_INPUT;
    }
    const char *mpath = argv[optind], *apath = argv[optind + 1], *bpath = argv[optind + 2];
    map_csv mc;
    if (!read_map_csv(mpath, &mc)) {
        return EXIT_BAD_INPUT;
    }
    sl2_error err;
    sl2_error_clear(&err);
    shape sa, sb;
    memset(&sb, 0, sizeof(sb));
    int rc = 0;
    int32_t *T = NULL, *corner_face = NULL;
    int8_t *corner = NULL;
    double *wa = NULL;
    double t0 = now_s();
    char why[32];
    snprintf(why, sizeof(why), "--k1 %d", k1);
    /* the map is checked against the meshes before their eigen-systems are computed */
    if (shape_load(&sa, apath, NULL, 0, why, false, &err) != SL2_OK) {
        rc = fail(apath, &err);
        goto done;
    }
    if (shape_load(&sb, bpath, NULL, 0, why, false, &err) != SL2_OK) {
        rc = fail(bpath, &err);
        goto done;
    }
    if (!map_csv_check(mpath, &mc, sa.mesh, apath, sb.mesh, bpath)) {
        rc = EXIT_BAD_INPUT;
        goto done;
    }
    if (shape_solve(&sa, k1 - 1, why, false, &err) != SL2_OK) {
        rc = fail(apath, &err);
        goto done;
    }
    if (shape_solve(&sb, k1 - 1, why, false, &err) != SL2_OK) {
        rc = fail(bpath, &err);
        goto done;
    }
    size_t na = sl2_mesh_vertex_count(sa.mesh), nb = sl2_mesh_vertex_count(sb.mesh);
    T = malloc(na * sizeof(int32_t));
    wa = malloc(na * sizeof(double));
    corner_face = malloc(nb * sizeof(int32_t));
    corner = malloc(nb);
    if (!T || !wa || !corner_face || !corner) {
        fprintf(stderr, "specl2: out of memory\n");
        rc = EXIT_INTERNAL;
        goto done;
    }
    for (size_t a = 0; a < na; a++) {
        T[a] = -1;
    }
    for (size_t r = 0; r < mc.rows; r++) {
        if (mc.csrc[r] >= 0) {
            T[mc.csrc[r]] = mc.cnear[r];
        }
    }
    sl2_vertex_areas(sa.mesh, wa, &err);
    double tot = 0;
    for (size_t a = 0; a < na; a++) {
        tot += wa[a];
    }
    for (size_t a = 0; a < na; a++) {
        wa[a] /= tot;
    }
    double t1 = now_s();
    if (sl2_map_refine_zoomout(sa.eigen, wa, sb.eigen, T, k0, k1, step, T, &err) != SL2_OK) {
        rc = fail(mpath, &err);
        goto done;
    }
    double refine_s = now_s() - t1;
    /* each target vertex as a corner of some face, weight 1 there */
    const int32_t *F = sl2_mesh_faces(sb.mesh);
    for (size_t t = sl2_mesh_face_count(sb.mesh); t-- > 0;) {
        for (int k = 0; k < 3; k++) {
            corner_face[F[3 * t + k]] = (int32_t)t;
            corner[F[3 * t + k]] = (int8_t)k;
        }
    }
    outfile o;
    FILE *f = out_open(&o, out);
    if (!f) {
        rc = EXIT_BAD_INPUT;
        goto done;
    }
    fprintf(f, "vertex,triangle,w0,w1,w2,nearest_vertex\n");
    size_t nin = sl2_mesh_input_vertex_count(sa.mesh);
    for (size_t i = 0; i < nin; i++) {
        int64_t ca = sl2_mesh_compact_index(sa.mesh, i);
        if (ca < 0) {
            fprintf(f, "%zu,,,,,\n", i);
            continue;
        }
        int32_t b = T[ca];
        int k = corner[b];
        fprintf(f, "%zu,%zu,%d,%d,%d,%zu\n", i,
                sl2_mesh_triangle_input_index(sb.mesh, (size_t)corner_face[b]), k == 0, k == 1,
                k == 2, sl2_mesh_input_index(sb.mesh, (size_t)b));
    }
    rc = out_close(&o);
    if (rc == 0) {
        fprintf(stderr, "specl2: wrote %s (ZoomOut k %d..%d step %d: %.2f s, total %.2f s)\n", out,
                k0, k1, step, refine_s, now_s() - t0);
    }
done:
    free(T);
    free(wa);
    free(corner_face);
    free(corner);
    shape_finish(&sa);
    shape_finish(&sb);
    map_csv_free(&mc);
    return rc;
}
