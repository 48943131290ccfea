/* server/pipeline.c: the only place in the daemon where core's stages are
 * chained (mesh -> operator -> eigen -> spectrum blob), plus the canonical
 * mesh: its identity (SHA-256) and its storage blob.
 *
 * Canonical mesh blob, version 1, little-endian:
 *   0   8          magic "SL2MESH\0"
 *   8   4  u32     version (MESH_BLOB_VERSION)
 *   12  4  u32     reserved (0)
 *   16  8  u64     nv_in   input vertices
 *   24  8  u64     nf      triangles
 *   32  24*nv_in   f64 input positions (vertices no face uses: 0, 0, 0)
 *   ..  24*nf      i64 triangles, input vertex indices
 * sl2_mesh_from_arrays() on it rebuilds the same compact numbering and the
 * same input numbering, which is what maps report.
 */
#include <limits.h>
#include <stdlib.h>
#include <string.h>

#include <openssl/evp.h>

#include "specl2d.h"

#if !defined(__BYTE_ORDER__) || __BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__
#error "specl2d stores little-endian blobs with memcpy; port pipeline.c to this byte order"
#endif

#define MESH_MAGIC "SL2MESH"
#define MESH_HEADER 32

void
pipeline_mesh_opts(sl2_mesh_opts *o)
{
    sl2_mesh_opts_init(o);
    o->max_vertices = g_cfg.max_vertices;
    o->max_faces = g_cfg.max_faces;
    o->largest_component = false;
    o->drop_degenerate = false;
}

void
pipeline_mesh_id(const sl2_mesh *m, char out[65])
{
    uint64_t counts[2] = {sl2_mesh_vertex_count(m), sl2_mesh_face_count(m)};
    unsigned char h[32];
    unsigned int hl = 0;
    EVP_MD_CTX *c = EVP_MD_CTX_new();
    bool ok = c && EVP_DigestInit_ex(c, EVP_sha256(), NULL) == 1 &&
              EVP_DigestUpdate(c, counts, sizeof counts) == 1 &&
              EVP_DigestUpdate(c, sl2_mesh_positions(m), 3 * counts[0] * sizeof(double)) == 1 &&
              EVP_DigestUpdate(c, sl2_mesh_faces(m), 3 * counts[1] * sizeof(int32_t)) == 1 &&
              EVP_DigestFinal_ex(c, h, &hl) == 1;
    EVP_MD_CTX_free(c);
    static const char digits[] = "0123456789abcdef";
    for (int i = 0; i < 32; i++) {
        out[2 * i] = ok ? digits[h[i] >> 4] : '0';
        out[2 * i + 1] = ok ? digits[h[i] & 15] : '0';
    }
    out[64] = '\0';
    if (!ok) {
        log_msg(LOG_ERROR, "SHA-256 (OpenSSL EVP) failed; shape id is zero");
    }
}

int
pipeline_mesh_pack(const sl2_mesh *m, void **data, size_t *size)
{
    size_t nv_in = sl2_mesh_input_vertex_count(m), nf = sl2_mesh_face_count(m);
    size_t n = sl2_mesh_vertex_count(m);
    size_t total = MESH_HEADER + 24 * nv_in + 24 * nf;
    unsigned char *b = calloc(1, total);
    if (!b) {
        return -1;
    }
    memcpy(b, MESH_MAGIC, 8);
    uint32_t v = MESH_BLOB_VERSION;
    memcpy(b + 8, &v, 4);
    uint64_t x = nv_in;
    memcpy(b + 16, &x, 8);
    x = nf;
    memcpy(b + 24, &x, 8);
    double *pos = (double *)(void *)(b + MESH_HEADER); /* calloc: aligned, zeroed */
    const double *p = sl2_mesh_positions(m);
    for (size_t c = 0; c < n; c++) {
        size_t i = sl2_mesh_input_index(m, c);
        memcpy(pos + 3 * i, p + 3 * c, 3 * sizeof(double));
    }
    unsigned char *tp = b + MESH_HEADER + 24 * nv_in;
    const int32_t *f = sl2_mesh_faces(m);
    for (size_t t = 0; t < 3 * nf; t++) {
        int64_t i = (int64_t)sl2_mesh_input_index(m, (size_t)f[t]);
        memcpy(tp + 8 * t, &i, 8);
    }
    *data = b;
    *size = total;
    return 0;
}

sl2_status
pipeline_mesh_unpack(const void *data, size_t size, sl2_mesh **out, sl2_error *err)
{
    *out = NULL;
    const unsigned char *b = data;
    uint64_t nv_in = 0, nf = 0;
    uint32_t v = 0;
    if (size >= MESH_HEADER) {
        memcpy(&v, b + 8, 4);
        memcpy(&nv_in, b + 16, 8);
        memcpy(&nf, b + 24, 8);
    }
    if (size < MESH_HEADER || memcmp(b, MESH_MAGIC, 8) != 0 || v != MESH_BLOB_VERSION ||
        nv_in > size / 24 || nf > size / 24 || MESH_HEADER + 24 * (nv_in + nf) != size) {
        if (err) {
            sl2_error_clear(err);
            err->code = SL2_EINTERNAL;
            snprintf(err->message, sizeof err->message,
                     "stored canonical mesh is corrupt (%zu bytes)", size);
        }
        return SL2_EINTERNAL;
    }
    double *xyz = malloc(nv_in ? 24 * nv_in : 1);
    int64_t *tri = malloc(nf ? 24 * nf : 1);
    if (!xyz || !tri) {
        free(xyz);
        free(tri);
        if (err) {
            sl2_error_clear(err);
            err->code = SL2_ENOMEM;
            snprintf(err->message, sizeof err->message, "out of memory rebuilding a mesh");
        }
        return SL2_ENOMEM;
    }
    memcpy(xyz, b + MESH_HEADER, 24 * nv_in);
    memcpy(tri, b + MESH_HEADER + 24 * nv_in, 24 * nf);
    sl2_mesh_opts o;
    pipeline_mesh_opts(&o);
    o.max_vertices = (size_t)nv_in; /* accepted once; limits may have changed since */
    o.max_faces = (size_t)nf;
    sl2_status s = sl2_mesh_from_arrays(nv_in, xyz, nf, tri, &o, out, err);
    free(xyz);
    free(tri);
    return s;
}

int
pipeline_k_for(size_t nv)
{
    long k = g_cfg.k_max;
    if ((long)nv - 2 < k) {
        k = (long)nv - 2;
    }
    return k < 1 ? 1 : (int)k;
}

void
pipeline_mesh_advice(sl2_error *err)
{
    /* the reader's advice names the CLI's flag; here it is a parameter */
    static const char *const flags[][2] = {{"(--largest-component)", "(send it with ?largest_component=true)"},
                                           {"(--drop-degenerate)", "(send it with ?drop_degenerate=true)"}};
    for (size_t i = 0; i < sizeof flags / sizeof flags[0]; i++) {
        char *at = strstr(err->message, flags[i][0]);
        if (at) {
            char tail[sizeof err->message];
            snprintf(tail, sizeof tail, "%s", at + strlen(flags[i][0]));
            snprintf(at, sizeof err->message - (size_t)(at - err->message), "%s%s", flags[i][1], tail);
        }
    }
}

/* The largest n a shape supports: its eigenpairs held minus lambda_0 (at
 * most SL2_MAX_DIM), or pipeline_k_for(vertices) while it has none yet;
 * also its vertices and name. An unknown id gives LONG_MAX (others 404).
 * -1 on a database error. */
static int
shape_max_n(db *d, const char *id, long *max_n, long *vertices, char *name, size_t namelen)
{
    *max_n = LONG_MAX;
    *vertices = 0;
    if (namelen > 0) {
        name[0] = '\0';
    }
    sqlite3_stmt *st = db_stmt(d, "SELECT s.vertices, s.name, e.count FROM shapes s "
                                  "LEFT JOIN eigen e ON e.shape_id = s.id WHERE s.id = ?");
    if (!st) {
        return -1;
    }
    sqlite3_bind_text(st, 1, id, -1, SQLITE_TRANSIENT);
    int rc = sqlite3_step(st);
    if (rc == SQLITE_ROW) {
        *vertices = (long)sqlite3_column_int64(st, 0);
        const char *nm = (const char *)sqlite3_column_text(st, 1);
        if (namelen > 0) {
            snprintf(name, namelen, "%s", nm ? nm : "");
        }
        /* held: eigenpairs minus lambda_0; not computed yet: what will be */
        long held = sqlite3_column_type(st, 2) == SQLITE_NULL ? pipeline_k_for((size_t)*vertices)
                                                               : (long)sqlite3_column_int64(st, 2) - 1;
        *max_n = held < SL2_MAX_DIM ? held : SL2_MAX_DIM;
    }
    sqlite3_reset(st);
    return rc == SQLITE_ROW || rc == SQLITE_DONE ? 0 : -1;
}

int
shape_check_n(db *d, const char *id, const char *where, long n, const char *advice, apierr *e)
{
    long max_n, nv;
    char name[128];
    if (shape_max_n(d, id, &max_n, &nv, name, sizeof name) != 0) {
        apierr_set(e, 500, "internal_error", "", "internal error reading the database");
        return -2;
    }
    if (max_n < n) {
        apierr_set(e, 400, "bad_parameter", where,
                   "n = %ld is more than shape %.64s%s%.100s%s holds: %ld eigenfunctions beyond lambda_0 "
                   "(a mesh of %ld vertices keeps min(k_max, vertices - 2)); use n <= %ld%s",
                   n, id, name[0] ? " (" : "", name, name[0] ? ")" : "", max_n, nv, max_n, advice);
        return -1;
    }
    return 0;
}

sl2_status
pipeline_eigen(const sl2_mesh *m, sl2_progress_fn progress, void *user, void **blob,
               size_t *blob_size, sl2_eigen **eigen_out, double *solve_s, sl2_error *err)
{
    *blob = NULL;
    *eigen_out = NULL;
    double t0 = now_s();
    sl2_operator_opts oo;
    sl2_operator_opts_init(&oo);
    oo.lumped_mass = g_cfg.lumped_mass;
    sl2_operator *op = NULL;
    sl2_status s = sl2_operator_build(m, &oo, &op, err);
    if (s != SL2_OK) {
        return s;
    }
    sl2_eigen_opts eo;
    sl2_eigen_opts_init(&eo);
    eo.k = pipeline_k_for(sl2_mesh_vertex_count(m));
    eo.progress = progress;
    eo.progress_user = user;
    sl2_eigen *e = NULL;
    s = sl2_eigen_solve(op, &eo, &e, err);
    sl2_operator_destroy(op);
    if (s != SL2_OK) {
        return s;
    }
    s = sl2_spectrum_pack(m, e, g_cfg.lumped_mass, blob, blob_size, err);
    if (s != SL2_OK) {
        sl2_eigen_destroy(e);
        return s;
    }
    *eigen_out = e;
    *solve_s = now_s() - t0;
    return SL2_OK;
}
