/* core/src/mesh.c: validation of triangle soups into sl2_mesh, and the
 * sl2_mesh queries.
 *
 * Order of checks (the first failure is reported):
 *   limits -> no faces -> non-finite coordinates -> index range -> repeated
 *   vertex in a face -> zero-area faces -> duplicate faces -> components.
 * Then the tolerated conditions are measured and turned into warnings:
 *   unreferenced vertices, non-manifold edges, inconsistent orientation,
 *   boundaries.
 * "face N" in messages is the face (polygon) number in the input, 0-based,
 * and "vertex N" the input vertex number, so users can find it in the file.
 */
#include <float.h>
#include <inttypes.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mesh_int.h"

struct sl2_mesh {
    size_t nv, nf;        /* compact vertices, triangles */
    size_t nv_in, nf_in;  /* as in the input */
    double *pos;          /* 3*nv */
    int32_t *faces;       /* 3*nf, compact */
    size_t *input_index;  /* nv: compact -> input */
    int64_t *compact;     /* nv_in: input -> compact or -1 */
    size_t *tri_input;    /* nf: triangle number in the (fan-triangulated) input */
    size_t nt_in;         /* triangles in the fan-triangulated input (>= nf) */
    double area;
    size_t components, edges, boundary_edges, boundary_loops, nonmanifold_edges;
    int genus;
    bool orientable;
    const char *format;
    char **warnings;
    size_t nwarnings;
};

/* ------------------------------------------------------------------ soup */

void
sl2i_soup_init(sl2i_soup *s, const sl2_mesh_opts *opts, const char *format)
{
    memset(s, 0, sizeof(*s));
    s->opts = opts;
    s->format = format;
}

void
sl2i_soup_finish(sl2i_soup *s)
{
    if (!s) {
        return;
    }
    sl2i_free(s->xyz);
    sl2i_free(s->tri);
    sl2i_free(s->tri_face);
    s->xyz = NULL;
    s->tri = NULL;
    s->tri_face = NULL;
    s->nv = s->nt = s->cap_v = s->cap_t = s->nfaces = 0;
}

static size_t
max_vertices(const sl2i_soup *s)
{
    return s->opts ? s->opts->max_vertices : SL2_DEFAULT_MAX_VERTICES;
}

static size_t
max_faces(const sl2i_soup *s)
{
    return s->opts ? s->opts->max_faces : SL2_DEFAULT_MAX_FACES;
}

sl2_status
sl2i_soup_reserve(sl2i_soup *s, size_t more_v, size_t more_t, const char *name, sl2_error *err)
{
    if (more_v > max_vertices(s) || s->nv + more_v > max_vertices(s)) {
        return SL2_ERR(err, SL2_ELIMIT, name,
                       "%s has more than %zu vertices, the configured limit; decimate the mesh or raise max_vertices",
                       name ? name : "the mesh", max_vertices(s));
    }
    if (more_t > max_faces(s) || s->nt + more_t > max_faces(s)) {
        return SL2_ERR(err, SL2_ELIMIT, name,
                       "%s has more than %zu triangles, the configured limit; decimate the mesh or raise max_faces",
                       name ? name : "the mesh", max_faces(s));
    }
    if (s->nv + more_v > s->cap_v) {
        size_t cap = s->nv + more_v;
        double *p = sl2i_realloc(s->xyz, cap * 3 * sizeof(double));
        if (!p) {
            return SL2_ENOMEM_ERR(err, "vertices");
        }
        s->xyz = p;
        s->cap_v = cap;
    }
    if (s->nt + more_t > s->cap_t) {
        size_t cap = s->nt + more_t;
        int64_t *t = sl2i_realloc(s->tri, cap * 3 * sizeof(int64_t));
        if (!t) {
            return SL2_ENOMEM_ERR(err, "faces");
        }
        s->tri = t;
        size_t *f = sl2i_realloc(s->tri_face, cap * sizeof(size_t));
        if (!f) {
            return SL2_ENOMEM_ERR(err, "faces");
        }
        s->tri_face = f;
        s->cap_t = cap;
    }
    return SL2_OK;
}

/* Amortised growth: double the capacity, but never past the limits (so a
 * reader adding one item at a time meets SL2_ELIMIT exactly at the limit). */
static sl2_status
grow(sl2i_soup *s, size_t need_v, size_t need_t, const char *name, sl2_error *err)
{
    size_t add_v = 0, add_t = 0;
    if (s->nv + need_v > s->cap_v) {
        size_t cap = s->cap_v ? 2 * s->cap_v : 1024;
        if (cap < s->nv + need_v) {
            cap = s->nv + need_v;
        }
        if (cap > max_vertices(s) && s->nv + need_v <= max_vertices(s)) {
            cap = max_vertices(s);
        }
        add_v = cap - s->nv;
    }
    if (s->nt + need_t > s->cap_t) {
        size_t cap = s->cap_t ? 2 * s->cap_t : 2048;
        if (cap < s->nt + need_t) {
            cap = s->nt + need_t;
        }
        if (cap > max_faces(s) && s->nt + need_t <= max_faces(s)) {
            cap = max_faces(s);
        }
        add_t = cap - s->nt;
    }
    if (add_v == 0 && add_t == 0) {
        return SL2_OK;
    }
    return sl2i_soup_reserve(s, add_v, add_t, name, err);
}

sl2_status
sl2i_soup_add_vertex(sl2i_soup *s, double x, double y, double z, const char *name, sl2_error *err)
{
    sl2_status st = grow(s, 1, 0, name, err);
    if (st != SL2_OK) {
        return st;
    }
    double *p = s->xyz + 3 * s->nv++;
    p[0] = x;
    p[1] = y;
    p[2] = z;
    return SL2_OK;
}

sl2_status
sl2i_soup_add_polygon(sl2i_soup *s, const int64_t *idx, size_t n, const char *name,
                      const char *where, sl2_error *err)
{
    if (n < 3) {
        return SL2_ERR(err, SL2_EFORMAT, where,
                       "face %zu has %zu vertices; a face needs at least 3", s->nfaces, n);
    }
    sl2_status st = grow(s, 0, n - 2, name, err);
    if (st != SL2_OK) {
        return st;
    }
    for (size_t i = 1; i + 1 < n; i++) {
        int64_t *t = s->tri + 3 * s->nt;
        t[0] = idx[0];
        t[1] = idx[i];
        t[2] = idx[i + 1];
        s->tri_face[s->nt] = s->nfaces;
        s->nt++;
    }
    s->nfaces++;
    return SL2_OK;
}

/* ------------------------------------------------------------ validation */

typedef struct {
    int64_t v[3]; /* sorted */
    size_t t;
} tri_key;

static int
cmp_tri_key(const void *pa, const void *pb)
{
    const tri_key *a = pa, *b = pb;
    for (int i = 0; i < 3; i++) {
        if (a->v[i] != b->v[i]) {
            return a->v[i] < b->v[i] ? -1 : 1;
        }
    }
    return a->t < b->t ? -1 : (a->t > b->t);
}

typedef struct {
    uint64_t key; /* min << 32 | max */
    uint32_t t;   /* triangle (kept numbering) */
    uint8_t fwd;  /* 1 when the triangle traverses min -> max */
} half_edge;

static int
cmp_half_edge(const void *pa, const void *pb)
{
    const half_edge *a = pa, *b = pb;
    if (a->key != b->key) {
        return a->key < b->key ? -1 : 1;
    }
    return a->t < b->t ? -1 : (a->t > b->t);
}

/* The two sorts below as stable counting sorts (least significant key
 * first, nb buckets: the vertex count), O(n + nb) per key instead of a
 * comparison sort's O(n log n) calls of the comparator. Both arrays are
 * built in triangle order, so stability gives exactly the comparators'
 * order, ties included. False when the scratch cannot be allocated (the
 * caller then uses qsort). */
static bool
sort_tri_keys(tri_key *k, size_t n, size_t nb)
{
    tri_key *tmp = sl2i_malloc_array(n, sizeof(*tmp));
    size_t *cnt = sl2i_malloc_array(nb + 1, sizeof(*cnt));
    if (!tmp || !cnt) {
        sl2i_free(tmp);
        sl2i_free(cnt);
        return false;
    }
    tri_key *src = k, *dst = tmp;
    for (int d = 2; d >= 0; d--) {
        memset(cnt, 0, (nb + 1) * sizeof(*cnt));
        for (size_t i = 0; i < n; i++) {
            cnt[src[i].v[d] + 1]++;
        }
        for (size_t b = 1; b <= nb; b++) {
            cnt[b] += cnt[b - 1];
        }
        for (size_t i = 0; i < n; i++) {
            dst[cnt[src[i].v[d]]++] = src[i];
        }
        tri_key *t = src;
        src = dst;
        dst = t;
    }
    if (src != k) {
        memcpy(k, src, n * sizeof(*k));
    }
    sl2i_free(tmp);
    sl2i_free(cnt);
    return true;
}

static bool
sort_half_edges(half_edge *h, size_t n, size_t nb)
{
    half_edge *tmp = sl2i_malloc_array(n, sizeof(*tmp));
    size_t *cnt = sl2i_malloc_array(nb + 1, sizeof(*cnt));
    if (!tmp || !cnt) {
        sl2i_free(tmp);
        sl2i_free(cnt);
        return false;
    }
    half_edge *src = h, *dst = tmp;
    for (int shift = 0; shift <= 32; shift += 32) { /* max, then min */
        memset(cnt, 0, (nb + 1) * sizeof(*cnt));
        for (size_t i = 0; i < n; i++) {
            cnt[(uint32_t)(src[i].key >> shift) + 1]++;
        }
        for (size_t b = 1; b <= nb; b++) {
            cnt[b] += cnt[b - 1];
        }
        for (size_t i = 0; i < n; i++) {
            dst[cnt[(uint32_t)(src[i].key >> shift)]++] = src[i];
        }
        half_edge *t = src;
        src = dst;
        dst = t;
    }
    /* two passes: the result is back in h */
    sl2i_free(tmp);
    sl2i_free(cnt);
    return src == h;
}

static size_t
uf_find(size_t *parent, size_t x)
{
    while (parent[x] != x) {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    return x;
}

static void
uf_union(size_t *parent, size_t a, size_t b)
{
    a = uf_find(parent, a);
    b = uf_find(parent, b);
    if (a != b) {
        if (a < b) {
            parent[b] = a;
        } else {
            parent[a] = b;
        }
    }
}

static sl2_status
add_warning(sl2_mesh *m, sl2_error *err, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

static sl2_status
add_warning(sl2_mesh *m, sl2_error *err, const char *fmt, ...)
{
    char buf[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof(buf), fmt, ap);
    va_end(ap);
    char **w = sl2i_realloc(m->warnings, (m->nwarnings + 1) * sizeof(char *));
    if (!w) {
        return SL2_ENOMEM_ERR(err, "a warning");
    }
    m->warnings = w;
    size_t len = strlen(buf) + 1;
    char *copy = sl2i_malloc(len);
    if (!copy) {
        return SL2_ENOMEM_ERR(err, "a warning");
    }
    memcpy(copy, buf, len);
    m->warnings[m->nwarnings++] = copy;
    return SL2_OK;
}

#define AREA_MIN 1e-140
#define AREA_MAX 1e140

/* Twice the area of triangle (a, b, c), |u x v| with u = b - a, v = c - a,
 * in file units; with scale2, instead |u x v| and *scale2 = |u|^2 |v|^2
 * both in units scaled by one power of two, for the scale-free test
 * |u x v| / (|u| |v|) of a degenerate face at any coordinate scale. */
static double
tri_area2(const double *a, const double *b, const double *c, double *scale2)
{
    double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    double v[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    /* scaled by a power of two near the largest difference (exact), so
     * that the squares neither overflow nor underflow at any coordinate
     * scale; the results are scaled back (then inf or 0 only where the
     * true value is out of range) */
    double big = 0.0;
    for (int k = 0; k < 3; k++) {
        big = fmax(big, fmax(fabs(u[k]), fabs(v[k])));
    }
    int e = 0;
    if (big > 0.0 && isfinite(big)) {
        (void)frexp(big, &e);
        for (int k = 0; k < 3; k++) {
            u[k] = ldexp(u[k], -e);
            v[k] = ldexp(v[k], -e);
        }
    }
    double w[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]};
    if (scale2) {
        /* |u|^2 |v|^2 in the scaled units of the value returned with it */
        *scale2 = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        return sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    }
    return ldexp(sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]), 2 * e);
}

static const char *
plural(size_t n, const char *one, const char *many)
{
    return n == 1 ? one : many;
}

static sl2_status mesh_build(const sl2i_soup *s, const sl2_mesh_opts *opts, sl2_mesh **out, sl2_error *err);

/* keys[t]: triangle t's vertices in increasing order, then all sorted, so
 * that repeated triangles (the same three vertices in any order) are
 * adjacent. */
static void
sorted_tri_keys(const sl2i_soup *s, tri_key *keys)
{
    for (size_t t = 0; t < s->nt; t++) {
        int64_t a = s->tri[3 * t], b = s->tri[3 * t + 1], c = s->tri[3 * t + 2], x;
        if (a > b) { x = a; a = b; b = x; }
        if (b > c) { x = b; b = c; c = x; }
        if (a > b) { x = a; a = b; b = x; }
        keys[t].v[0] = a;
        keys[t].v[1] = b;
        keys[t].v[2] = c;
        keys[t].t = t;
    }
    if (!sort_tri_keys(keys, s->nt, s->nv)) {
        qsort(keys, s->nt, sizeof(*keys), cmp_tri_key);
    }
}

/* Whether triangle t of s (indices already checked) has a repeated vertex
 * or zero area, by the tests mesh_build() fails on. */
static bool
tri_degenerate(const sl2i_soup *s, size_t t)
{
    const int64_t *v = s->tri + 3 * t;
    if (v[0] == v[1] || v[0] == v[2] || v[1] == v[2]) {
        return true;
    }
    double scale2;
    double a2 = tri_area2(s->xyz + 3 * v[0], s->xyz + 3 * v[1], s->xyz + 3 * v[2], &scale2);
    return !(a2 > 1e-14 * sqrt(scale2));
}

/* opts->drop_degenerate: the soup without its degenerate triangles and
 * without repeats of an earlier triangle (same three vertices in any
 * order), built as usual; the kept triangles keep their input numbers,
 * and a warning counts what was dropped. Indices out of range stay
 * errors (mesh_build reports them, on the whole soup). */
sl2_status
sl2i_mesh_build(const sl2i_soup *s, const sl2_mesh_opts *opts, sl2_mesh **out, sl2_error *err)
{
    if (!opts || !opts->drop_degenerate) {
        return mesh_build(s, opts, out, err);
    }
    *out = NULL;
    sl2_mesh_opts o = *opts;
    o.drop_degenerate = false;
    for (size_t t = 0; t < 3 * s->nt; t++) {
        if (s->tri[t] < 0 || (uint64_t)s->tri[t] >= s->nv) {
            return mesh_build(s, &o, out, err); /* its message names the face */
        }
    }
    size_t nt = s->nt;
    tri_key *keys = sl2i_malloc_array(nt ? nt : 1, sizeof(*keys));
    bool *drop = sl2i_calloc(nt ? nt : 1, sizeof(bool));
    size_t *orig = sl2i_malloc_array(nt ? nt : 1, sizeof(size_t));
    int64_t *tri = sl2i_malloc_array(3 * (nt ? nt : 1), sizeof(int64_t));
    size_t *face = sl2i_malloc_array(nt ? nt : 1, sizeof(size_t));
    sl2_status st = SL2_OK;
    if (!keys || !drop || !orig || !tri || !face) {
        st = SL2_ENOMEM_ERR(err, "the faces to keep");
        goto done;
    }
    size_t ndeg = 0, ndup = 0, first = SIZE_MAX;
    for (size_t t = 0; t < nt; t++) {
        if (tri_degenerate(s, t)) {
            drop[t] = true;
            ndeg++;
            first = first < s->tri_face[t] ? first : s->tri_face[t];
        }
    }
    sorted_tri_keys(s, keys);
    /* within a run of equal keys, the lowest triangle number stays */
    for (size_t i = 0, j; i < nt; i = j) {
        size_t low = keys[i].t;
        for (j = i + 1; j < nt && memcmp(keys[j].v, keys[i].v, sizeof(keys[i].v)) == 0; j++) {
            low = keys[j].t < low ? keys[j].t : low;
        }
        for (size_t q = i; q < j; q++) {
            size_t t = keys[q].t;
            if (t != low && !drop[t]) {
                drop[t] = true;
                ndup++;
                first = first < s->tri_face[t] ? first : s->tri_face[t];
            }
        }
    }
    sl2i_soup f = *s;
    size_t kept = 0;
    for (size_t t = 0; t < nt; t++) {
        if (!drop[t]) {
            memcpy(tri + 3 * kept, s->tri + 3 * t, 3 * sizeof(int64_t));
            face[kept] = s->tri_face[t];
            orig[kept++] = t;
        }
    }
    f.tri = tri;
    f.tri_face = face;
    f.nt = kept;
    if ((st = mesh_build(&f, &o, out, err)) != SL2_OK) {
        goto done;
    }
    sl2_mesh *m = *out;
    for (size_t t = 0; t < m->nf; t++) {
        m->tri_input[t] = orig[m->tri_input[t]];
    }
    m->nt_in = s->nt;
    if (ndeg + ndup > 0) {
        /* first among the warnings: it explains the others (components,
         * boundaries a dropped face leaves) */
        size_t nw = m->nwarnings;
        st = add_warning(m, err, "dropped %zu %s (first: face %zu): %zu with a repeated vertex or zero area, %zu repeating an earlier face",
                         ndeg + ndup, plural(ndeg + ndup, "face", "faces"), first, ndeg, ndup);
        if (st == SL2_OK && nw > 0) {
            char *w = m->warnings[nw];
            memmove(m->warnings + 1, m->warnings, nw * sizeof(char *));
            m->warnings[0] = w;
        }
        if (st != SL2_OK) {
            sl2_mesh_destroy(m);
            *out = NULL;
        }
    }
done:
    sl2i_free(keys);
    sl2i_free(drop);
    sl2i_free(orig);
    sl2i_free(tri);
    sl2i_free(face);
    return st;
}

static sl2_status
mesh_build(const sl2i_soup *s, const sl2_mesh_opts *opts, sl2_mesh **out, sl2_error *err)
{
    sl2_mesh_opts defaults;
    if (!opts) {
        sl2_mesh_opts_init(&defaults);
        opts = &defaults;
    }
    *out = NULL;
    sl2_status st = SL2_OK;
    char where[64];
    const size_t nv = s->nv, nt = s->nt;
    sl2_mesh *m = NULL;
    tri_key *keys = NULL;
    size_t *parent = NULL, *comp_size = NULL;
    size_t *kept = NULL;
    half_edge *he = NULL;
    int8_t *orient = NULL;
    size_t *queue = NULL;

    if (nv > opts->max_vertices) {
        return SL2_ERR(err, SL2_ELIMIT, NULL,
                       "the mesh has %zu vertices but the limit is %zu; decimate it or raise max_vertices",
                       nv, opts->max_vertices);
    }
    if (nt > opts->max_faces) {
        return SL2_ERR(err, SL2_ELIMIT, NULL,
                       "the mesh has %zu triangles but the limit is %zu; decimate it or raise max_faces",
                       nt, opts->max_faces);
    }
    if (nv > INT32_MAX || nt > UINT32_MAX / 3) {
        return SL2_ERR(err, SL2_ELIMIT, NULL, "the mesh has %zu vertices and %zu triangles, more than specl2 can index", nv, nt);
    }
    if (nt == 0) {
        return SL2_ERR(err, SL2_EMESH, NULL,
                       "the mesh has no faces (%zu vertices); specl2 needs a triangulated surface, not a point cloud",
                       nv);
    }
    for (size_t i = 0; i < nv; i++) {
        const double *p = s->xyz + 3 * i;
        if (!isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2])) {
            snprintf(where, sizeof(where), "vertex %zu", i);
            return SL2_ERR(err, SL2_EMESH, where,
                           "vertex %zu has a non-finite coordinate (%g, %g, %g); fix or remove it", i,
                           p[0], p[1], p[2]);
        }
    }
    for (size_t t = 0; t < nt; t++) {
        const int64_t *v = s->tri + 3 * t;
        size_t f = s->tri_face[t];
        for (int j = 0; j < 3; j++) {
            if (v[j] < 0) {
                snprintf(where, sizeof(where), "face %zu", f);
                return SL2_ERR(err, SL2_EMESH, where,
                               "face %zu uses vertex %" PRId64 "; vertex indices start at 0", f, v[j]);
            }
            if ((uint64_t)v[j] >= nv) {
                snprintf(where, sizeof(where), "face %zu", f);
                return SL2_ERR(err, SL2_EMESH, where,
                               "face %zu uses vertex %" PRId64 " but the mesh has %zu vertices", f,
                               v[j], nv);
            }
        }
        if (v[0] == v[1] || v[0] == v[2] || v[1] == v[2]) {
            int64_t r = (v[0] == v[1] || v[0] == v[2]) ? v[0] : v[1];
            snprintf(where, sizeof(where), "face %zu", f);
            return SL2_ERR(err, SL2_EMESH, where,
                           "face %zu uses vertex %" PRId64 " twice; a face needs 3 distinct vertices: remove it, or drop such faces (--drop-degenerate)", f, r);
        }
    }
    for (size_t t = 0; t < nt; t++) {
        const int64_t *v = s->tri + 3 * t;
        double scale2;
        double a2 = tri_area2(s->xyz + 3 * v[0], s->xyz + 3 * v[1], s->xyz + 3 * v[2], &scale2);
        /* Relative test: |u x v| against |u||v|. Catches exactly collinear or
         * coincident vertices (and slivers at rounding level), not small faces. */
        if (!(a2 > 1e-14 * sqrt(scale2))) {
            size_t f = s->tri_face[t];
            snprintf(where, sizeof(where), "face %zu", f);
            return SL2_ERR(err, SL2_EMESH, where,
                           "face %zu has zero area (vertices %" PRId64 ", %" PRId64 ", %" PRId64
                           " are collinear or coincide); remove it or fix the coordinates, or drop such faces (--drop-degenerate)",
                           f, v[0], v[1], v[2]);
        }
    }

    /* duplicate faces */
    keys = sl2i_malloc_array(nt, sizeof(*keys));
    if (!keys) {
        st = SL2_ENOMEM_ERR(err, "face keys");
        goto fail;
    }
    sorted_tri_keys(s, keys);
    {
        /* report the duplicate with the smallest later face number */
        size_t best = SIZE_MAX, first = 0, j = 0; /* j: start of the current run */
        for (size_t i = 1; i < nt; i++) {
            if (memcmp(keys[i].v, keys[i - 1].v, sizeof(keys[i].v)) != 0) {
                j = i;
            } else {
                if (keys[i].t < best) {
                    best = keys[i].t;
                    first = keys[j].t;
                }
            }
        }
        if (best != SIZE_MAX) {
            const int64_t *v = s->tri + 3 * best;
            snprintf(where, sizeof(where), "face %zu", s->tri_face[best]);
            st = SL2_ERR(err, SL2_EMESH, where,
                         "face %zu repeats face %zu (vertices %" PRId64 ", %" PRId64 ", %" PRId64
                         "); remove the duplicate, or drop repeats (--drop-degenerate)",
                         s->tri_face[best], s->tri_face[first], v[0], v[1], v[2]);
            goto fail;
        }
    }
    sl2i_free(keys);
    keys = NULL;

    /* connected components over vertices, joined by faces */
    parent = sl2i_malloc_array(nv, sizeof(size_t));
    comp_size = sl2i_calloc(nv, sizeof(size_t));
    if (!parent || !comp_size) {
        st = SL2_ENOMEM_ERR(err, "component labels");
        goto fail;
    }
    for (size_t i = 0; i < nv; i++) {
        parent[i] = i;
    }
    for (size_t t = 0; t < nt; t++) {
        const int64_t *v = s->tri + 3 * t;
        uf_union(parent, (size_t)v[0], (size_t)v[1]);
        uf_union(parent, (size_t)v[0], (size_t)v[2]);
    }
    bool *used = (bool *)sl2i_calloc(nv, sizeof(bool));
    if (!used) {
        st = SL2_ENOMEM_ERR(err, "vertex flags");
        goto fail;
    }
    for (size_t t = 0; t < 3 * nt; t++) {
        used[s->tri[t]] = true;
    }
    size_t ncomp = 0, unused = 0, largest_root = SIZE_MAX;
    for (size_t i = 0; i < nv; i++) {
        if (!used[i]) {
            unused++;
            continue;
        }
        size_t r = uf_find(parent, i);
        if (comp_size[r]++ == 0) {
            ncomp++;
        }
    }
    for (size_t i = 0; i < nv; i++) {
        if (comp_size[i] && (largest_root == SIZE_MAX || comp_size[i] > comp_size[largest_root])) {
            largest_root = i;
        }
    }
    if (ncomp > 1 && !opts->largest_component) {
        /* list up to 5 sizes, largest first */
        size_t top[5] = {0};
        for (size_t i = 0; i < nv; i++) {
            size_t c = comp_size[i];
            for (int k = 0; k < 5; k++) {
                if (c > top[k]) {
                    memmove(top + k + 1, top + k, (4 - k) * sizeof(size_t));
                    top[k] = c;
                    break;
                }
            }
        }
        char sizes[128] = "";
        size_t off = 0;
        for (int k = 0; k < 5 && k < (int)ncomp; k++) {
            off += (size_t)snprintf(sizes + off, sizeof(sizes) - off, "%s%zu", k ? ", " : "", top[k]);
        }
        if (ncomp > 5 && off < sizeof(sizes)) {
            snprintf(sizes + off, sizeof(sizes) - off, ", ...");
        }
        sl2i_free(used);
        st = SL2_ERR(err, SL2_EMESH, NULL,
                     "the mesh has %zu connected components (sizes %s vertices); the spectrum needs one: keep the largest (--largest-component) or send each part separately",
                     ncomp, sizes);
        goto fail;
    }

    /* keep: all triangles, or those of the largest component */
    m = sl2i_calloc(1, sizeof(*m));
    if (!m) {
        sl2i_free(used);
        st = SL2_ENOMEM_ERR(err, "a mesh");
        goto fail;
    }
    m->nv_in = nv;
    m->nf_in = s->nfaces;
    m->nt_in = s->nt;
    m->components = ncomp;
    m->format = s->format ? s->format : "arrays";
    m->compact = sl2i_malloc_array(nv ? nv : 1, sizeof(int64_t));
    if (!m->compact) {
        sl2i_free(used);
        st = SL2_ENOMEM_ERR(err, "the vertex map");
        goto fail;
    }
    size_t dropped_comp_vertices = 0;
    for (size_t i = 0; i < nv; i++) {
        bool keep = used[i] && (ncomp <= 1 || uf_find(parent, i) == largest_root);
        if (used[i] && !keep) {
            dropped_comp_vertices++;
        }
        m->compact[i] = keep ? 0 : -1;
    }
    sl2i_free(used);
    size_t cnv = 0;
    for (size_t i = 0; i < nv; i++) {
        if (m->compact[i] >= 0) {
            m->compact[i] = (int64_t)cnv++;
        }
    }
    size_t cnf = 0;
    for (size_t t = 0; t < nt; t++) {
        if (m->compact[s->tri[3 * t]] >= 0) {
            cnf++;
        }
    }
    m->nv = cnv;
    m->nf = cnf;
    m->pos = sl2i_malloc_array(3 * cnv, sizeof(double));
    m->input_index = sl2i_malloc_array(cnv, sizeof(size_t));
    m->faces = sl2i_malloc_array(3 * cnf, sizeof(int32_t));
    kept = sl2i_malloc_array(cnf, sizeof(size_t));
    if (!m->pos || !m->input_index || !m->faces || !kept) {
        st = SL2_ENOMEM_ERR(err, "the mesh arrays");
        goto fail;
    }
    for (size_t i = 0; i < nv; i++) {
        if (m->compact[i] >= 0) {
            size_t c = (size_t)m->compact[i];
            memcpy(m->pos + 3 * c, s->xyz + 3 * i, 3 * sizeof(double));
            m->input_index[c] = i;
        }
    }
    cnf = 0;
    for (size_t t = 0; t < nt; t++) {
        if (m->compact[s->tri[3 * t]] >= 0) {
            for (int j = 0; j < 3; j++) {
                m->faces[3 * cnf + j] = (int32_t)m->compact[s->tri[3 * t + j]];
            }
            kept[cnf++] = t;
        }
    }
    for (size_t t = 0; t < cnf; t++) {
        const int32_t *v = m->faces + 3 * t;
        m->area += 0.5 * tri_area2(m->pos + 3 * v[0], m->pos + 3 * v[1], m->pos + 3 * v[2], NULL);
    }
    /* Every result is scale-free (the surface is scaled to unit area), but
     * the operator's sums are formed in file units: squares of coordinates
     * past ~1e150 overflow, below ~1e-150 they lose precision. */
    if (!(m->area >= AREA_MIN && m->area <= AREA_MAX)) {
        st = SL2_ERR(err, SL2_EMESH, NULL,
                     "the mesh's area is %.3g square units, outside the %.0e to %.0e that specl2 computes "
                     "in (sizes between about 1e-70 and 1e70); rescale the coordinates: spectra, distances "
                     "and maps do not depend on the scale (the surface is scaled to unit area)",
                     m->area, AREA_MIN, AREA_MAX);
        goto fail;
    }

    /* edges: boundary, non-manifold, orientation */
    he = sl2i_malloc_array(3 * cnf, sizeof(*he));
    if (!he) {
        st = SL2_ENOMEM_ERR(err, "edges");
        goto fail;
    }
    for (size_t t = 0; t < cnf; t++) {
        for (int j = 0; j < 3; j++) {
            uint32_t a = (uint32_t)m->faces[3 * t + j], b = (uint32_t)m->faces[3 * t + (j + 1) % 3];
            half_edge *h = he + 3 * t + j;
            h->fwd = a < b;
            h->key = a < b ? ((uint64_t)a << 32 | b) : ((uint64_t)b << 32 | a);
            h->t = (uint32_t)t;
        }
    }
    if (!sort_half_edges(he, 3 * cnf, m->nv)) {
        qsort(he, 3 * cnf, sizeof(*he), cmp_half_edge);
    }
    /* Orientation: BFS over manifold edges; neighbour across a consistent edge
     * keeps the orientation, across an inconsistent one it flips. */
    orient = sl2i_calloc(cnf, 1);
    queue = sl2i_malloc_array(cnf, sizeof(size_t));
    size_t *adj_start = sl2i_calloc(cnf + 1, sizeof(size_t));
    if (!orient || !queue || !adj_start) {
        sl2i_free(adj_start);
        st = SL2_ENOMEM_ERR(err, "orientation state");
        goto fail;
    }
    size_t inconsistent_edges = 0;
    bool orientable = true;
    {
        for (size_t i = 0; i < 3 * cnf;) {
            size_t j = i;
            while (j < 3 * cnf && he[j].key == he[i].key) {
                j++;
            }
            size_t c = j - i;
            m->edges++;
            if (c == 1) {
                m->boundary_edges++;
            } else if (c > 2) {
                m->nonmanifold_edges++;
            } else if (he[i].fwd == he[i + 1].fwd) {
                inconsistent_edges++;
            }
            if (c == 2) {
                adj_start[he[i].t]++;
                adj_start[he[i + 1].t]++;
            }
            i = j;
        }
        /* CSR adjacency over manifold edges; entry = neighbour*2 + same_dir */
        size_t total = 0;
        for (size_t t = 0; t < cnf; t++) {
            size_t c = adj_start[t];
            adj_start[t] = total;
            total += c;
        }
        adj_start[cnf] = total;
        size_t *adj = sl2i_malloc_array(total ? total : 1, sizeof(size_t));
        size_t *fill = sl2i_calloc(cnf, sizeof(size_t));
        if (!adj || !fill) {
            sl2i_free(adj);
            sl2i_free(fill);
            sl2i_free(adj_start);
            st = SL2_ENOMEM_ERR(err, "face adjacency");
            goto fail;
        }
        for (size_t i = 0; i < 3 * cnf;) {
            size_t j = i;
            while (j < 3 * cnf && he[j].key == he[i].key) {
                j++;
            }
            if (j - i == 2) {
                size_t a = he[i].t, b = he[i + 1].t, same = he[i].fwd == he[i + 1].fwd;
                adj[adj_start[a] + fill[a]++] = b * 2 + same;
                adj[adj_start[b] + fill[b]++] = a * 2 + same;
            }
            i = j;
        }
        size_t flipped = 0;
        for (size_t seed = 0; seed < cnf; seed++) {
            if (orient[seed]) {
                continue;
            }
            size_t qh = 0, qt = 0, plus = 0, minus = 0;
            orient[seed] = 1;
            queue[qt++] = seed;
            while (qh < qt) {
                size_t f = queue[qh++];
                if (orient[f] > 0) {
                    plus++;
                } else {
                    minus++;
                }
                for (size_t e = adj_start[f]; e < adj_start[f + 1]; e++) {
                    size_t g = adj[e] / 2;
                    int8_t want = (adj[e] & 1) ? (int8_t)-orient[f] : orient[f];
                    if (!orient[g]) {
                        orient[g] = want;
                        queue[qt++] = g;
                    } else if (orient[g] != want) {
                        orientable = false;
                    }
                }
            }
            flipped += plus < minus ? plus : minus;
        }
        sl2i_free(adj);
        sl2i_free(fill);
        sl2i_free(adj_start);
        m->orientable = orientable;

        /* boundary loops: components of the boundary-edge graph */
        size_t *bp = parent; /* reuse: nv >= cnv */
        for (size_t i = 0; i < cnv; i++) {
            bp[i] = i;
        }
        bool *onb = sl2i_calloc(cnv ? cnv : 1, sizeof(bool));
        if (!onb) {
            st = SL2_ENOMEM_ERR(err, "boundary flags");
            goto fail;
        }
        for (size_t i = 0; i < 3 * cnf;) {
            size_t j = i;
            while (j < 3 * cnf && he[j].key == he[i].key) {
                j++;
            }
            if (j - i == 1) {
                size_t a = (size_t)(he[i].key >> 32), b = (size_t)(he[i].key & 0xffffffffu);
                onb[a] = onb[b] = true;
                uf_union(bp, a, b);
            }
            i = j;
        }
        for (size_t i = 0; i < cnv; i++) {
            if (onb[i] && uf_find(bp, i) == i) {
                m->boundary_loops++;
            }
        }
        sl2i_free(onb);

        if (m->nonmanifold_edges == 0 && orientable) {
            long chi = (long)cnv - (long)m->edges + (long)cnf;
            m->genus = (int)((2 - chi - (long)m->boundary_loops) / 2);
        } else {
            m->genus = -1;
        }

        /* warnings, in a fixed order */
        if (unused) {
            st = add_warning(m, err, "%zu %s not used by any face and %s dropped; per-vertex outputs stay indexed like the input",
                             unused, plural(unused, "vertex is", "vertices are"), plural(unused, "was", "were"));
        }
        if (st == SL2_OK && ncomp > 1) {
            st = add_warning(m, err, "kept the largest of %zu connected components (%zu of %zu vertices); %zu vertices of the other components were dropped",
                             ncomp, cnv, cnv + dropped_comp_vertices, dropped_comp_vertices);
        }
        if (st == SL2_OK && m->nonmanifold_edges) {
            st = add_warning(m, err, "%zu non-manifold %s (shared by more than two faces); the operator is still defined there",
                             m->nonmanifold_edges, plural(m->nonmanifold_edges, "edge", "edges"));
        }
        if (st == SL2_OK && !orientable) {
            st = add_warning(m, err, "the surface is not orientable; the operator does not need an orientation");
        } else if (st == SL2_OK && inconsistent_edges) {
            st = add_warning(m, err, "%zu %s inconsistent orientation with %s neighbours (%zu %s); the spectrum does not depend on it",
                             flipped, plural(flipped, "face has", "faces have"), plural(flipped, "its", "their"),
                             inconsistent_edges, plural(inconsistent_edges, "edge", "edges"));
        }
        if (st == SL2_OK && m->boundary_edges) {
            st = add_warning(m, err, "the surface has %zu boundary %s in %zu %s; Neumann boundary conditions are used",
                             m->boundary_edges, plural(m->boundary_edges, "edge", "edges"), m->boundary_loops,
                             plural(m->boundary_loops, "loop", "loops"));
        }
        if (st != SL2_OK) {
            goto fail;
        }
    }

    sl2i_free(he);
    sl2i_free(orient);
    sl2i_free(queue);
    m->tri_input = kept;
    sl2i_free(parent);
    sl2i_free(comp_size);
    *out = m;
    return SL2_OK;

fail:
    sl2i_free(keys);
    sl2i_free(he);
    sl2i_free(orient);
    sl2i_free(queue);
    sl2i_free(kept);
    sl2i_free(parent);
    sl2i_free(comp_size);
    sl2_mesh_destroy(m);
    return st;
}

/* -------------------------------------------------------------- public */

void
sl2_mesh_opts_init(sl2_mesh_opts *opts)
{
    opts->max_vertices = SL2_DEFAULT_MAX_VERTICES;
    opts->max_faces = SL2_DEFAULT_MAX_FACES;
    opts->largest_component = false;
    opts->drop_degenerate = false;
}

sl2_status
sl2_mesh_from_arrays(size_t nv, const double *xyz, size_t nf, const int64_t *tri,
                     const sl2_mesh_opts *opts, sl2_mesh **out, sl2_error *err)
{
    if (!out || (nv && !xyz) || (nf && !tri)) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_mesh_from_arrays: NULL argument");
    }
    sl2_mesh_opts defaults;
    if (!opts) {
        sl2_mesh_opts_init(&defaults);
        opts = &defaults;
    }
    *out = NULL;
    if (nv > opts->max_vertices || nf > opts->max_faces) {
        return SL2_ERR(err, SL2_ELIMIT, NULL,
                       "the mesh has %zu vertices and %zu faces but the limits are %zu and %zu; decimate it or raise the limits",
                       nv, nf, opts->max_vertices, opts->max_faces);
    }
    sl2i_soup s;
    sl2i_soup_init(&s, opts, "arrays");
    s.xyz = (double *)xyz; /* borrowed: build only reads */
    s.nv = s.cap_v = nv;
    s.tri = (int64_t *)tri;
    s.nt = s.cap_t = nf;
    s.nfaces = nf;
    s.tri_face = sl2i_malloc_array(nf ? nf : 1, sizeof(size_t));
    if (!s.tri_face) {
        return SL2_ENOMEM_ERR(err, "face numbers");
    }
    for (size_t t = 0; t < nf; t++) {
        s.tri_face[t] = t;
    }
    sl2_status st = sl2i_mesh_build(&s, opts, out, err);
    sl2i_free(s.tri_face);
    return st;
}

void
sl2_mesh_destroy(sl2_mesh *m)
{
    if (!m) {
        return;
    }
    sl2i_free(m->pos);
    sl2i_free(m->faces);
    sl2i_free(m->input_index);
    sl2i_free(m->compact);
    sl2i_free(m->tri_input);
    for (size_t i = 0; i < m->nwarnings; i++) {
        sl2i_free(m->warnings[i]);
    }
    sl2i_free(m->warnings);
    sl2i_free(m);
}

size_t sl2_mesh_vertex_count(const sl2_mesh *m) { return m->nv; }
size_t sl2_mesh_face_count(const sl2_mesh *m) { return m->nf; }
size_t sl2_mesh_input_vertex_count(const sl2_mesh *m) { return m->nv_in; }
size_t sl2_mesh_input_face_count(const sl2_mesh *m) { return m->nf_in; }
const double *sl2_mesh_positions(const sl2_mesh *m) { return m->pos; }
const int32_t *sl2_mesh_faces(const sl2_mesh *m) { return m->faces; }
size_t sl2_mesh_input_index(const sl2_mesh *m, size_t c) { return m->input_index[c]; }

int64_t
sl2_mesh_compact_index(const sl2_mesh *m, size_t i)
{
    return i < m->nv_in ? m->compact[i] : -1;
}

size_t sl2_mesh_triangle_input_index(const sl2_mesh *m, size_t t) { return m->tri_input[t]; }
size_t sl2i_mesh_input_triangle_count(const sl2_mesh *m) { return m->nt_in; }

sl2_status
sl2i_mesh_set_input_numbering(sl2_mesh *m, size_t nf_in, size_t nt_in, const uint64_t *tri_input,
                              const char *format, const char *name, sl2_error *err)
{
    /* the kept triangles in input order: strictly increasing, below nt_in */
    if (nt_in < m->nf || nf_in > nt_in || (nt_in > 0 && nf_in == 0)) {
        return SL2_ERR(err, SL2_EFORMAT, name,
                       "%s is corrupt: it keeps %zu triangles of an input of %zu triangles in %zu faces", name,
                       m->nf, nt_in, nf_in);
    }
    for (size_t t = 0; t < m->nf; t++) {
        if (tri_input[t] >= nt_in || (t > 0 && tri_input[t] <= tri_input[t - 1])) {
            return SL2_ERR(err, SL2_EFORMAT, name,
                           "%s is corrupt: triangle %zu has input number %llu (the input numbers must increase "
                           "and stay below %zu)",
                           name, t, (unsigned long long)tri_input[t], nt_in);
        }
    }
    for (size_t t = 0; t < m->nf; t++) {
        m->tri_input[t] = (size_t)tri_input[t];
    }
    m->nf_in = nf_in;
    m->nt_in = nt_in;
    if (format) {
        m->format = format;
    }
    return SL2_OK;
}
double sl2_mesh_area(const sl2_mesh *m) { return m->area; }
size_t sl2_mesh_components(const sl2_mesh *m) { return m->components; }
size_t sl2_mesh_boundary_edges(const sl2_mesh *m) { return m->boundary_edges; }
size_t sl2_mesh_boundary_loops(const sl2_mesh *m) { return m->boundary_loops; }
size_t sl2_mesh_nonmanifold_edges(const sl2_mesh *m) { return m->nonmanifold_edges; }
size_t sl2_mesh_edge_count(const sl2_mesh *m) { return m->edges; }
int sl2_mesh_genus(const sl2_mesh *m) { return m->genus; }
bool sl2_mesh_orientable(const sl2_mesh *m) { return m->orientable; }
const char *sl2_mesh_format(const sl2_mesh *m) { return m->format; }
size_t sl2_mesh_warning_count(const sl2_mesh *m) { return m->nwarnings; }

const char *
sl2_mesh_warning(const sl2_mesh *m, size_t i)
{
    return i < m->nwarnings ? m->warnings[i] : NULL;
}
