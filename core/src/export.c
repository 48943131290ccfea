/* core/src/export.c: PLY with per-vertex colours, and the colour maps used
 * to look at eigenfunctions, labels and maps in MeshLab or any viewer. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/surface.h"
#include "surf_int.h"

static void
put_f32(unsigned char *b, float v)
{
    uint32_t u;
    memcpy(&u, &v, 4);
    for (int i = 0; i < 4; i++) {
        b[i] = (unsigned char)(u >> (8 * i));
    }
}

static void
put_i32(unsigned char *b, int32_t v)
{
    uint32_t u = (uint32_t)v;
    for (int i = 0; i < 4; i++) {
        b[i] = (unsigned char)(u >> (8 * i));
    }
}

sl2_status
sl2_ply_pack_colored(const sl2_mesh *m, const uint8_t *rgb, void **data, size_t *size,
                     sl2_error *err)
{
    *data = NULL;
    *size = 0;
    size_t nv = sl2_mesh_vertex_count(m), nf = sl2_mesh_face_count(m);
    const double *x = sl2_mesh_positions(m);
    const int32_t *tri = sl2_mesh_faces(m);
    char header[512];
    int hl = snprintf(header, sizeof(header),
                      "ply\nformat binary_little_endian 1.0\ncomment written by specl2\n"
                      "element vertex %zu\nproperty float x\nproperty float y\nproperty float z\n"
                      "property uchar red\nproperty uchar green\nproperty uchar blue\n"
                      "element face %zu\nproperty list uchar int vertex_indices\nend_header\n",
                      nv, nf);
    size_t vbytes, fbytes;
    unsigned char *b = NULL;
    if (!sl2i_mul_overflow(nv, 15, &vbytes) && !sl2i_mul_overflow(nf, 13, &fbytes) &&
        vbytes <= SIZE_MAX - fbytes - (size_t)hl) {
        b = sl2i_malloc((size_t)hl + vbytes + fbytes);
    }
    size_t total = b ? (size_t)hl + vbytes + fbytes : 0;
    if (!b) {
        return SL2_ENOMEM_ERR(err, "the PLY file");
    }
    memcpy(b, header, (size_t)hl);
    unsigned char *rec = b + hl;
    for (size_t i = 0; i < nv; i++, rec += 15) {
        for (int d = 0; d < 3; d++) {
            put_f32(rec + 4 * d, (float)x[3 * i + d]);
        }
        memcpy(rec + 12, rgb + 3 * i, 3);
    }
    for (size_t t = 0; t < nf; t++, rec += 13) {
        rec[0] = 3;
        for (int k = 0; k < 3; k++) {
            put_i32(rec + 1 + 4 * k, tri[3 * t + k]);
        }
    }
    *data = b;
    *size = total;
    return SL2_OK;
}

sl2_status
sl2_ply_write_colored(const char *path, const sl2_mesh *m, const uint8_t *rgb, sl2_error *err)
{
    void *data;
    size_t size;
    sl2_status st = sl2_ply_pack_colored(m, rgb, &data, &size, err);
    if (st != SL2_OK) {
        return st;
    }
    FILE *fp = fopen(path, "wb");
    if (!fp) {
        int e = errno;
        sl2i_free(data);
        st = SL2_ERR(err, SL2_EIO, path, "cannot create %s: %s; check the directory", path,
                     strerror(e));
        if (err) {
            err->detail = e;
        }
        return st;
    }
    size_t put = fwrite(data, 1, size, fp);
    sl2i_free(data);
    int bad = ferror(fp) || put != size;
    if (fclose(fp) != 0 || bad) {
        int e = errno;
        st = SL2_ERR(err, SL2_EIO, path, "writing %s failed: %s; check the free space", path,
                     strerror(e));
        if (err) {
            err->detail = e;
        }
        return st;
    }
    return SL2_OK;
}

/* ------------------------------------------------------------ colour maps */

static int
cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static uint8_t
to_byte(double v)
{
    v = v < 0 ? 0 : v > 1 ? 1 : v;
    return (uint8_t)lrint(255.0 * v);
}

/* percentile of the finite values (sorted copy); 0 if none */
static double
percentile(const double *s, size_t n, double p)
{
    if (n == 0) {
        return 0;
    }
    double r = p * (double)(n - 1);
    size_t i = (size_t)r;
    if (i + 1 >= n) {
        return s[n - 1];
    }
    double f = r - (double)i;
    return s[i] * (1 - f) + s[i + 1] * f;
}

/* a few control points of matplotlib's viridis */
static const double viridis[9][3] = {
    {0.267, 0.005, 0.329}, {0.283, 0.141, 0.458}, {0.254, 0.265, 0.530},
    {0.207, 0.372, 0.553}, {0.164, 0.471, 0.558}, {0.128, 0.567, 0.551},
    {0.135, 0.659, 0.518}, {0.478, 0.821, 0.318}, {0.993, 0.906, 0.144},
};

void
sl2_color_scalar(size_t n, const double *v, uint8_t *rgb)
{
    double *s = sl2i_malloc_array(n ? n : 1, sizeof(double)); /* NULL: default range */
    size_t m = 0;
    bool neg = false, pos = false;
    if (s) {
        for (size_t i = 0; i < n; i++) {
            if (isfinite(v[i])) {
                s[m++] = v[i];
                neg |= v[i] < 0;
                pos |= v[i] > 0;
            }
        }
    }
    bool diverging = neg && pos;
    double lo = 0, hi = 1, amax = 1;
    if (s && m) {
        if (diverging) {
            for (size_t i = 0; i < m; i++) {
                s[i] = fabs(s[i]);
            }
            qsort(s, m, sizeof(double), cmp_double);
            amax = percentile(s, m, 0.98);
            if (!(amax > 0)) {
                amax = s[m - 1] > 0 ? s[m - 1] : 1;
            }
        } else {
            qsort(s, m, sizeof(double), cmp_double);
            lo = percentile(s, m, 0.02);
            hi = percentile(s, m, 0.98);
            if (!(hi > lo)) {
                lo = s[0];
                hi = s[m - 1] > s[0] ? s[m - 1] : s[0] + 1;
            }
        }
    }
    sl2i_free(s);
    for (size_t i = 0; i < n; i++) {
        uint8_t *c = rgb + 3 * i;
        if (!isfinite(v[i])) {
            c[0] = c[1] = c[2] = 128;
            continue;
        }
        if (diverging) { /* blue (-) white (0) red (+) */
            double t = v[i] / amax;
            t = t < -1 ? -1 : t > 1 ? 1 : t;
            if (t >= 0) {
                c[0] = 255;
                c[1] = to_byte(1 - t);
                c[2] = to_byte(1 - t);
            } else {
                c[0] = to_byte(1 + t);
                c[1] = to_byte(1 + t);
                c[2] = 255;
            }
        } else {
            double t = (v[i] - lo) / (hi - lo);
            t = t < 0 ? 0 : t > 1 ? 1 : t;
            double r = t * 8;
            int k = (int)r;
            if (k >= 8) {
                k = 7;
            }
            double fr = r - k;
            for (int d = 0; d < 3; d++) {
                c[d] = to_byte(viridis[k][d] * (1 - fr) + viridis[k + 1][d] * fr);
            }
        }
    }
}

void
sl2_color_labels(size_t n, const int32_t *label, uint8_t *rgb)
{
    for (size_t i = 0; i < n; i++) {
        uint8_t *c = rgb + 3 * i;
        if (label[i] <= 0) {
            c[0] = c[1] = c[2] = 200;
            continue;
        }
        /* golden-ratio hues, saturation/value cycling: neighbours differ */
        double h = fmod(0.1 + 0.618033988749895 * (double)label[i], 1.0);
        double s = 0.65 + 0.35 * (double)(label[i] % 2);
        double val = 0.75 + 0.25 * (double)((label[i] / 2) % 2);
        double r6 = h * 6;
        int k = (int)r6;
        double f = r6 - k, p = val * (1 - s), q = val * (1 - s * f), t = val * (1 - s * (1 - f));
        double rgbf[6][3] = {{val, t, p}, {q, val, p}, {p, val, t},
                             {p, q, val}, {t, p, val}, {val, p, q}};
        for (int d = 0; d < 3; d++) {
            c[d] = to_byte(rgbf[k % 6][d]);
        }
    }
}

void
sl2_color_positions(size_t n, const double *xyz, uint8_t *rgb)
{
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = 0; i < n; i++) {
        for (int d = 0; d < 3; d++) {
            lo[d] = fmin(lo[d], xyz[3 * i + d]);
            hi[d] = fmax(hi[d], xyz[3 * i + d]);
        }
    }
    for (size_t i = 0; i < n; i++) {
        for (int d = 0; d < 3; d++) {
            double span = hi[d] - lo[d];
            rgb[3 * i + d] = to_byte(span > 0 ? (xyz[3 * i + d] - lo[d]) / span : 0.5);
        }
    }
}

sl2_status
sl2_color_map_target(const sl2_mesh *target, size_t n_src, const int32_t *nearest,
                     const uint8_t *src_rgb, uint8_t *rgb, sl2_error *err)
{
    size_t nt = sl2_mesh_vertex_count(target);
    for (size_t s = 0; s < n_src; s++) {
        if (nearest[s] < 0 || (size_t)nearest[s] >= nt) {
            char w[48];
            snprintf(w, sizeof(w), "source vertex %zu", s);
            return SL2_ERR(err, SL2_EINVAL, w,
                           "source vertex %zu maps to target vertex %ld but the target has %zu "
                           "vertices; is the map for this target?",
                           s, (long)nearest[s], nt);
        }
    }
    sl2i_fem f;
    sl2_status st = sl2i_fem_build(target, &f, err);
    if (st != SL2_OK) {
        return st;
    }
    double *acc = sl2i_calloc(4 * nt, sizeof(double));
    int32_t *queue = sl2i_malloc_array(nt, sizeof(int32_t));
    if (!acc || !queue) {
        sl2i_free(acc);
        sl2i_free(queue);
        sl2i_fem_finish(&f);
        return SL2_ENOMEM_ERR(err, "the map colours");
    }
    for (size_t s = 0; s < n_src; s++) {
        double *a = acc + 4 * (size_t)nearest[s];
        for (int d = 0; d < 3; d++) {
            a[d] += src_rgb[3 * s + d];
        }
        a[3] += 1;
    }
    size_t head = 0, tail = 0;
    for (size_t i = 0; i < nt; i++) {
        if (acc[4 * i + 3] > 0) {
            for (int d = 0; d < 3; d++) {
                acc[4 * i + d] /= acc[4 * i + 3];
            }
            queue[tail++] = (int32_t)i;
        }
    }
    if (tail == 0) {
        sl2i_free(acc);
        sl2i_free(queue);
        sl2i_fem_finish(&f);
        return SL2_ERR(err, SL2_EINVAL, NULL, "the map reaches no target vertex");
    }
    while (head < tail) { /* breadth-first fill of unreached vertices */
        int32_t i = queue[head++];
        for (int64_t e = f.adj_ptr[i]; e < f.adj_ptr[i + 1]; e++) {
            int32_t j = f.adj[e];
            if (acc[4 * (size_t)j + 3] == 0) {
                memcpy(acc + 4 * (size_t)j, acc + 4 * (size_t)i, 3 * sizeof(double));
                acc[4 * (size_t)j + 3] = -1; /* reached by fill */
                queue[tail++] = j;
            }
        }
    }
    for (size_t i = 0; i < nt; i++) {
        for (int d = 0; d < 3; d++) {
            rgb[3 * i + d] = (uint8_t)lrint(acc[4 * i + d]);
        }
    }
    sl2i_free(acc);
    sl2i_free(queue);
    sl2i_fem_finish(&f);
    return SL2_OK;
}
