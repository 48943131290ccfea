/* sl2/embed.h: stage 3, the scale-invariant spectral embedding (eq. 2.10).
 *
 * Vertex v maps to w(v) = (phi_1(v)/sqrt(lambda_1), ..., phi_n(v)/sqrt(lambda_n))
 * in R^n, eigenfunctions of the unit-area surface. The embedded surface is
 * the triangle mesh with the same faces and the vertices w(v). Each
 * vertex also carries its area weight A_i (one third of the incident
 * triangle areas of the unit-area surface, summing to 1; eq. 3.4).
 *
 * Ownership: immutable, readable from any thread; copies what it needs
 * from the mesh and eigen-system.
 */
#ifndef SL2_EMBED_H
#define SL2_EMBED_H

#include <stddef.h>
#include <stdint.h>

#include "sl2/error.h"
#include "sl2/mesh.h"
#include "sl2/eigen.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct sl2_embed sl2_embed;

/* Largest embedding dimension (sign vectors are held in a uint64_t). */
#define SL2_MAX_DIM 64

/* Build the n-dimensional embedding, 1 <= n <= min(count-1, SL2_MAX_DIM).
 * Errors: SL2_EINVAL (n out of range, mesh/eigen sizes differ), SL2_ENUMERIC
 * (lambda_i <= 0 for some 1 <= i <= n), SL2_ENOMEM. */
sl2_status sl2_embed_build(const sl2_mesh *m, const sl2_eigen *e, int n, sl2_embed **out,
                           sl2_error *err);
void sl2_embed_destroy(sl2_embed *em); /* NULL: no-op */

int sl2_embed_dim(const sl2_embed *em);
size_t sl2_embed_vertex_count(const sl2_embed *em);
size_t sl2_embed_face_count(const sl2_embed *em);
const double *sl2_embed_points(const sl2_embed *em);  /* borrowed, row-major nv x dim */
const int32_t *sl2_embed_faces(const sl2_embed *em);  /* borrowed, 3*nf compact indices */
const double *sl2_embed_weights(const sl2_embed *em); /* borrowed, nv, sum 1 */

/* Build an embedding directly from arrays (tests, storage, synthetic data):
 * nv points in `dim` dimensions (row-major nv x dim), nf triangles (3*nf
 * indices into the points), weights[nv] >= 0 (normalised to sum 1; NULL:
 * uniform). Copies everything. Errors: SL2_EINVAL (dim out of range, an
 * index out of range, non-finite values, weights summing to 0), SL2_ELIMIT,
 * SL2_ENOMEM. */
sl2_status sl2_embed_from_arrays(size_t nv, int dim, const double *points, size_t nf,
                                 const int32_t *faces, const double *weights, sl2_embed **out,
                                 sl2_error *err);

#ifdef __cplusplus
}
#endif

#endif
