/* core/src/fem.c: P1 finite-element pieces in file units, for the surface
 * analysis modules (see surf_int.h for the formulas). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "surf_int.h"

void
sl2i_fem_finish(sl2i_fem *f)
{
    if (!f) {
        return;
    }
    sl2i_free(f->tri);
    sl2i_free(f->g);
    sl2i_free(f->farea);
    sl2i_free(f->mass);
    sl2i_free(f->boundary);
    sl2i_free(f->adj_ptr);
    sl2i_free(f->adj);
    memset(f, 0, sizeof(*f));
}

typedef struct {
    int32_t a, b; /* a < b */
    int32_t face;
} half;

static int
cmp_half(const void *x, const void *y)
{
    const half *p = x, *q = y;
    if (p->a != q->a) {
        return p->a < q->a ? -1 : 1;
    }
    if (p->b != q->b) {
        return p->b < q->b ? -1 : 1;
    }
    return 0;
}

sl2_status
sl2i_fem_build(const sl2_mesh *m, sl2i_fem *f, sl2_error *err)
{
    memset(f, 0, sizeof(*f));
    size_t nv = sl2_mesh_vertex_count(m), nf = sl2_mesh_face_count(m);
    const double *x = sl2_mesh_positions(m);
    const int32_t *tri = sl2_mesh_faces(m);
    f->nv = nv;
    f->nf = nf;
    half *h = NULL;
    f->tri = sl2i_malloc_array(3 * nf, sizeof(int32_t));
    f->g = sl2i_malloc_array(9 * nf, sizeof(double));
    f->farea = sl2i_malloc_array(nf, sizeof(double));
    f->mass = sl2i_calloc(nv, sizeof(double));
    f->boundary = sl2i_calloc(nv, 1);
    f->adj_ptr = sl2i_calloc(nv + 1, sizeof(int64_t));
    h = sl2i_malloc_array(3 * nf, sizeof(half));
    if (!f->tri || !f->g || !f->farea || !f->mass || !f->boundary || !f->adj_ptr || !h) {
        sl2i_free(h);
        sl2i_fem_finish(f);
        return SL2_ENOMEM_ERR(err, "the finite-element tables of the mesh");
    }
    memcpy(f->tri, tri, 3 * nf * sizeof(int32_t));
    double area = 0;
    for (size_t t = 0; t < nf; t++) {
        const double *p[3] = {x + 3 * (size_t)tri[3 * t], x + 3 * (size_t)tri[3 * t + 1],
                              x + 3 * (size_t)tri[3 * t + 2]};
        double e[3][3];
        for (int d = 0; d < 3; d++) {
            e[0][d] = p[2][d] - p[1][d];
            e[1][d] = p[0][d] - p[2][d];
            e[2][d] = p[1][d] - p[0][d];
        }
        /* N = e2 x (-e1) = (p1 - p0) x (p2 - p0) */
        double N[3] = {-(e[2][1] * e[1][2] - e[2][2] * e[1][1]),
                       -(e[2][2] * e[1][0] - e[2][0] * e[1][2]),
                       -(e[2][0] * e[1][1] - e[2][1] * e[1][0])};
        double twoA = sqrt(N[0] * N[0] + N[1] * N[1] + N[2] * N[2]);
        double a = 0.5 * twoA;
        f->farea[t] = a;
        area += a;
        double *g = f->g + 9 * t;
        if (!(twoA > 0) || !isfinite(twoA)) {
            memset(g, 0, 9 * sizeof(double)); /* validation rejects these; stay safe */
            continue;
        }
        double n[3] = {N[0] / twoA, N[1] / twoA, N[2] / twoA};
        for (int k = 0; k < 3; k++) {
            g[3 * k + 0] = (n[1] * e[k][2] - n[2] * e[k][1]) / twoA;
            g[3 * k + 1] = (n[2] * e[k][0] - n[0] * e[k][2]) / twoA;
            g[3 * k + 2] = (n[0] * e[k][1] - n[1] * e[k][0]) / twoA;
        }
        for (int k = 0; k < 3; k++) {
            f->mass[tri[3 * t + k]] += a / 3.0;
        }
    }
    f->area = area;
    /* edges: sort the 3*nf half-edges by (min, max) */
    for (size_t t = 0; t < nf; t++) {
        for (int k = 0; k < 3; k++) {
            int32_t a = tri[3 * t + k], b = tri[3 * t + (k + 1) % 3];
            half *e = h + 3 * t + k;
            e->a = a < b ? a : b;
            e->b = a < b ? b : a;
            e->face = (int32_t)t;
        }
    }
    qsort(h, 3 * nf, sizeof(half), cmp_half);
    size_t nedge = 0;
    double elen = 0;
    for (size_t i = 0; i < 3 * nf;) {
        size_t j = i + 1;
        while (j < 3 * nf && h[j].a == h[i].a && h[j].b == h[i].b) {
            j++;
        }
        if (j - i == 1) { /* used by one face: boundary */
            f->boundary[h[i].a] = 1;
            f->boundary[h[i].b] = 1;
        }
        const double *p = x + 3 * (size_t)h[i].a, *q = x + 3 * (size_t)h[i].b;
        elen += sqrt((p[0] - q[0]) * (p[0] - q[0]) + (p[1] - q[1]) * (p[1] - q[1]) +
                     (p[2] - q[2]) * (p[2] - q[2]));
        f->adj_ptr[h[i].a + 1]++;
        f->adj_ptr[h[i].b + 1]++;
        h[nedge++] = h[i];
        i = j;
    }
    f->mean_edge = nedge ? elen / (double)nedge : 0;
    for (size_t i = 0; i < nv; i++) {
        f->nboundary += f->boundary[i];
        f->adj_ptr[i + 1] += f->adj_ptr[i];
    }
    f->adj = sl2i_malloc_array(f->adj_ptr[nv] ? (size_t)f->adj_ptr[nv] : 1, sizeof(int32_t));
    int64_t *fill = sl2i_malloc_array(nv ? nv : 1, sizeof(int64_t));
    if (!f->adj || !fill) {
        sl2i_free(fill);
        sl2i_free(h);
        sl2i_fem_finish(f);
        return SL2_ENOMEM_ERR(err, "the vertex adjacency of the mesh");
    }
    memcpy(fill, f->adj_ptr, nv * sizeof(int64_t));
    for (size_t e = 0; e < nedge; e++) {
        f->adj[fill[h[e].a]++] = h[e].b;
        f->adj[fill[h[e].b]++] = h[e].a;
    }
    sl2i_free(fill);
    sl2i_free(h);
    return SL2_OK;
}

void
sl2i_fem_stiffness_apply(const sl2i_fem *f, const double *x, double *y)
{
    memset(y, 0, f->nv * sizeof(double));
    for (size_t t = 0; t < f->nf; t++) {
        double gu[3];
        sl2i_fem_grad(f, t, x, gu);
        const double *g = f->g + 9 * t;
        const int32_t *v = f->tri + 3 * t;
        for (int k = 0; k < 3; k++) {
            y[v[k]] += f->farea[t] * (gu[0] * g[3 * k] + gu[1] * g[3 * k + 1] + gu[2] * g[3 * k + 2]);
        }
    }
}
