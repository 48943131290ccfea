/* sl2/operator.h: stage 1, the finite-element Laplace-Beltrami operator.
 *
 * Linear (P1) finite elements on the triangle mesh, scaled to unit area
 * first (paper eq. 2.6 and the scale formula 2.8), so eigenvalues are
 * scale-invariant numbers:
 *   A (stiffness)  a_ij = sum_T int_T grad e_i . grad e_j   (cotangent weights)
 *   B (mass)       b_ij = sum_T int_T e_i e_j               (consistent: area/6 on
 *                  the diagonal, area/12 off it, per triangle; or lumped: area/3
 *                  on the diagonal)
 * Open surfaces get the natural (Neumann) boundary condition. A is
 * symmetric positive semi-definite with A*1 = 0; B is symmetric positive
 * definite with sum(B) = 1 (the scaled area).
 *
 * Storage: compressed sparse columns of the upper triangle (row <= col),
 * row indices sorted, int64 index arrays, indices are the mesh's compact
 * vertex indices.
 *
 * Ownership: immutable once built, readable from any thread; it does not
 * refer to the mesh after sl2_operator_build() returns.
 */
#ifndef SL2_OPERATOR_H
#define SL2_OPERATOR_H

#include <stddef.h>
#include <stdint.h>
#include <stdbool.h>

#include "sl2/error.h"
#include "sl2/mesh.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct sl2_operator sl2_operator;

typedef struct sl2_operator_opts {
    bool lumped_mass; /* diagonal mass area/3 per vertex instead of the consistent mass; default false */
} sl2_operator_opts;

void sl2_operator_opts_init(sl2_operator_opts *opts);

typedef enum sl2_matrix_which {
    SL2_STIFFNESS = 0, /* A */
    SL2_MASS = 1       /* B */
} sl2_matrix_which;

/* Assemble A and B for the unit-area copy of m. opts may be NULL.
 * Errors: SL2_ENOMEM, SL2_EMESH (a face whose cotangent is not finite). */
sl2_status sl2_operator_build(const sl2_mesh *m, const sl2_operator_opts *opts,
                              sl2_operator **out, sl2_error *err);
void sl2_operator_destroy(sl2_operator *op); /* NULL: no-op */

size_t sl2_operator_size(const sl2_operator *op); /* n = compact vertex count */
/* Factor by which lengths were multiplied to reach unit area (1/sqrt(area)). */
double sl2_operator_scale(const sl2_operator *op);
bool sl2_operator_lumped(const sl2_operator *op);

/* Borrowed upper-triangle CSC arrays (colptr: n+1, rowind/values: colptr[n]). */
void sl2_operator_matrix(const sl2_operator *op, sl2_matrix_which which, const int64_t **colptr,
                         const int64_t **rowind, const double **values);

/* y = M x for the full symmetric matrix M (A or B); x, y have n entries
 * and must not overlap. */
void sl2_operator_apply(const sl2_operator *op, sl2_matrix_which which, const double *x,
                        double *y);

/* Per-vertex area weights of the unit-area surface: one third of the area
 * of the incident triangles (paper's A_i in eq. 3.4); they sum to 1.
 * Borrowed, n entries. */
const double *sl2_operator_vertex_areas(const sl2_operator *op);

#ifdef __cplusplus
}
#endif

#endif
