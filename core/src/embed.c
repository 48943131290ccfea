/* core/src/embed.c: the scale-invariant spectral embedding (eq. 2.10).
 *
 * w(v) = (phi_i(v)/sqrt(lambda_i))_{i=1..n}. The quotient is scale
 * invariant: scaling a surface by c scales lambda by 1/c^2 and, with the
 * eigenvectors normalised against the surface's own mass matrix, phi by
 * 1/c, so it does not matter whether the eigen-system was solved on the
 * unit-area surface or on the surface in file units.
 *
 * Weights A_i (eq. 3.4): one third of the area of the incident triangles,
 * divided by the total area, so they sum to one (the unit-area surface).
 * They are computed from the mesh positions, not from the operator.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sl2/embed.h"
#include "embed_int.h"
#include "util.h"

static sl2_status
embed_alloc(size_t nv, size_t nf, int dim, sl2_embed **out, sl2_error *err)
{
    size_t np, nt;
    if (sl2i_mul_overflow(nv, (size_t)dim, &np) || sl2i_mul_overflow(nf, 3, &nt)) {
        return SL2_ERR(err, SL2_ELIMIT, NULL,
                       "an embedding of %zu vertices in %d dimensions is not representable", nv, dim);
    }
    sl2_embed *em = sl2i_calloc(1, sizeof(*em));
    if (!em) {
        return SL2_ENOMEM_ERR(err, "an embedding");
    }
    em->dim = dim;
    em->nv = nv;
    em->nf = nf;
    em->points = sl2i_malloc_array(np, sizeof(double));
    em->faces = sl2i_malloc_array(nt, sizeof(int32_t));
    em->weights = sl2i_malloc_array(nv, sizeof(double));
    if (!em->points || !em->faces || !em->weights) {
        sl2_embed_destroy(em);
        return SL2_ENOMEM_ERR(err, "the embedded vertices");
    }
    *out = em;
    return SL2_OK;
}

static void
embed_scale(sl2_embed *em)
{
    double s = 0.0;
    size_t np = em->nv * (size_t)em->dim;
    for (size_t i = 0; i < np; i++) {
        double a = fabs(em->points[i]);
        if (a > s) {
            s = a;
        }
    }
    em->scale = s > 0.0 ? s : 1.0;
}

sl2_status
sl2_embed_build(const sl2_mesh *m, const sl2_eigen *e, int n, sl2_embed **out, sl2_error *err)
{
    if (!out) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_embed_build: NULL output pointer");
    }
    *out = NULL;
    if (!m || !e) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_embed_build: NULL mesh or eigen-system");
    }
    size_t nv = sl2_mesh_vertex_count(m);
    size_t nf = sl2_mesh_face_count(m);
    size_t count = sl2_eigen_count(e);
    if (sl2_eigen_size(e) != nv) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "the eigen-system has %zu rows but the mesh has %zu vertices; "
                       "embed a mesh with the eigen-system computed from it",
                       sl2_eigen_size(e), nv);
    }
    if (n < 1 || n > SL2_MAX_DIM || count < 2 || (size_t)n > count - 1) {
        return SL2_ERR(err, SL2_EINVAL, NULL,
                       "embedding dimension %d is out of range; use 1 <= n <= %zu "
                       "(eigenpairs held minus one, at most %d)",
                       n, count > 1 ? (count - 1 < SL2_MAX_DIM ? count - 1 : (size_t)SL2_MAX_DIM) : 0,
                       SL2_MAX_DIM);
    }
    const double *lambda = sl2_eigen_values(e);
    for (int i = 1; i <= n; i++) {
        if (!(lambda[i] > 0.0) || !isfinite(lambda[i])) {
            return SL2_ERR(err, SL2_ENUMERIC, NULL,
                           "eigenvalue %d is %.17g; the embedding divides by sqrt(lambda_i) and needs "
                           "lambda_i > 0 for 1 <= i <= %d (is the mesh connected?)",
                           i, lambda[i], n);
        }
    }
    sl2_embed *em;
    sl2_status s = embed_alloc(nv, nf, n, &em, err);
    if (s != SL2_OK) {
        return s;
    }
    const double *phi = sl2_eigen_vectors(e);
    for (int i = 1; i <= n; i++) {
        double inv = 1.0 / sqrt(lambda[i]);
        const double *col = phi + (size_t)i * nv;
        for (size_t v = 0; v < nv; v++) {
            em->points[v * (size_t)n + (size_t)(i - 1)] = col[v] * inv;
        }
    }
    memcpy(em->faces, sl2_mesh_faces(m), nf * 3 * sizeof(int32_t));

    /* A_i: a third of the incident triangle areas, normalised to sum 1. */
    const double *x = sl2_mesh_positions(m);
    memset(em->weights, 0, nv * sizeof(double));
    double total = 0.0;
    for (size_t f = 0; f < nf; f++) {
        const int32_t *t = em->faces + 3 * f;
        const double *p = x + 3 * (size_t)t[0], *q = x + 3 * (size_t)t[1], *r = x + 3 * (size_t)t[2];
        double u[3] = {q[0] - p[0], q[1] - p[1], q[2] - p[2]};
        double w[3] = {r[0] - p[0], r[1] - p[1], r[2] - p[2]};
        double c[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]};
        double area = 0.5 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
        total += area;
        for (int k = 0; k < 3; k++) {
            em->weights[t[k]] += area / 3.0;
        }
    }
    if (!(total > 0.0) || !isfinite(total)) {
        sl2_embed_destroy(em);
        return SL2_ERR(err, SL2_EMESH, NULL, "the mesh has total area %g; vertex weights need a positive area", total);
    }
    for (size_t v = 0; v < nv; v++) {
        em->weights[v] /= total;
    }
    embed_scale(em);
    *out = em;
    return SL2_OK;
}

sl2_status
sl2_embed_from_arrays(size_t nv, int dim, const double *points, size_t nf, const int32_t *faces,
                      const double *weights, sl2_embed **out, sl2_error *err)
{
    if (!out) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_embed_from_arrays: NULL output pointer");
    }
    *out = NULL;
    if (!points || !faces) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "sl2_embed_from_arrays: NULL points or faces");
    }
    if (dim < 1 || dim > SL2_MAX_DIM) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "embedding dimension %d is out of range; use 1 <= dim <= %d",
                       dim, SL2_MAX_DIM);
    }
    if (nv == 0 || nf == 0) {
        return SL2_ERR(err, SL2_EINVAL, NULL, "an embedding needs at least one vertex and one face (got %zu, %zu)",
                       nv, nf);
    }
    if (nv > (size_t)INT32_MAX || nf > (size_t)INT32_MAX) {
        return SL2_ERR(err, SL2_ELIMIT, NULL, "%zu vertices / %zu faces exceed the 32-bit index range", nv, nf);
    }
    for (size_t f = 0; f < 3 * nf; f++) {
        if (faces[f] < 0 || (size_t)faces[f] >= nv) {
            char where[64];
            snprintf(where, sizeof(where), "face %zu", f / 3);
            return SL2_ERR(err, SL2_EINVAL, where, "face %zu uses vertex %ld but the embedding has %zu vertices",
                           f / 3, (long)faces[f], nv);
        }
    }
    for (size_t i = 0; i < nv * (size_t)dim; i++) {
        if (!isfinite(points[i])) {
            return SL2_ERR(err, SL2_EINVAL, NULL, "coordinate %zu of vertex %zu is not finite", i % (size_t)dim,
                           i / (size_t)dim);
        }
    }
    double wsum = 0.0;
    if (weights) {
        for (size_t v = 0; v < nv; v++) {
            if (!(weights[v] >= 0.0) || !isfinite(weights[v])) {
                return SL2_ERR(err, SL2_EINVAL, NULL, "weight of vertex %zu is %g; weights must be finite and >= 0",
                               v, weights[v]);
            }
            wsum += weights[v];
        }
        if (!(wsum > 0.0)) {
            return SL2_ERR(err, SL2_EINVAL, NULL, "the vertex weights sum to 0; at least one must be positive");
        }
    }
    sl2_embed *em;
    sl2_status s = embed_alloc(nv, nf, dim, &em, err);
    if (s != SL2_OK) {
        return s;
    }
    memcpy(em->points, points, nv * (size_t)dim * sizeof(double));
    memcpy(em->faces, faces, nf * 3 * sizeof(int32_t));
    for (size_t v = 0; v < nv; v++) {
        em->weights[v] = weights ? weights[v] / wsum : 1.0 / (double)nv;
    }
    embed_scale(em);
    *out = em;
    return SL2_OK;
}

void
sl2_embed_destroy(sl2_embed *em)
{
    if (!em) {
        return;
    }
    sl2i_free(em->points);
    sl2i_free(em->faces);
    sl2i_free(em->weights);
    sl2i_free(em);
}

int sl2_embed_dim(const sl2_embed *em) { return em->dim; }
size_t sl2_embed_vertex_count(const sl2_embed *em) { return em->nv; }
size_t sl2_embed_face_count(const sl2_embed *em) { return em->nf; }
const double *sl2_embed_points(const sl2_embed *em) { return em->points; }
const int32_t *sl2_embed_faces(const sl2_embed *em) { return em->faces; }
const double *sl2_embed_weights(const sl2_embed *em) { return em->weights; }
