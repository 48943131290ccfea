/* core/src/surf_int.h: private to the surface analysis files (curvature.c,
 * geodesic.c, segment.c, sulci.c, evaluate.c, export.c).
 *
 * P1 finite elements in the mesh's own units. For triangle T with vertices
 * (p0, p1, p2), unit normal n and area a_T, the gradient of the hat function
 * of its k-th vertex is g_k = n x e_k / (2 a_T), e_k the edge opposite
 * vertex k (e0 = p2 - p1, e1 = p0 - p2, e2 = p1 - p0). Then
 *   stiffness  A_ij = sum_T a_T g_i . g_j   (the cotangent formula)
 *   gradient   grad u|_T = sum_k u_k g_k
 *   divergence (FEM, weak) b_i = sum_T a_T X_T . g_i
 *   lumped mass B_ii = sum_{T ni i} a_T / 3.
 */
#ifndef SL2_SURF_INT_H
#define SL2_SURF_INT_H

#include <stddef.h>
#include <stdint.h>

#include "sl2/mesh.h"
#include "util.h"

typedef struct sl2i_fem {
    size_t nv, nf;
    int32_t *tri;      /* 3*nf, copy of the faces */
    double *g;         /* 9*nf: g_0, g_1, g_2 (xyz each) per face */
    double *farea;     /* nf */
    double *mass;      /* nv, lumped */
    double area;       /* total */
    double mean_edge;  /* mean edge length */
    uint8_t *boundary; /* nv: 1 on boundary vertices */
    size_t nboundary;
    int64_t *adj_ptr;  /* nv+1: vertex adjacency (CSR, through edges) */
    int32_t *adj;      /* adj_ptr[nv] neighbours */
} sl2i_fem;

sl2_status sl2i_fem_build(const sl2_mesh *m, sl2i_fem *f, sl2_error *err);
void sl2i_fem_finish(sl2i_fem *f);

/* y = A x (stiffness), x, y: nv */
void sl2i_fem_stiffness_apply(const sl2i_fem *f, const double *x, double *y);

struct sl2_geodesic;
/* the finite-element tables inside a geodesic solver (borrowed) */
const sl2i_fem *sl2i_geodesic_fem(const struct sl2_geodesic *g);

/* For tests: facts of a geodesic solver's intrinsic Delaunay triangulation */
typedef struct sl2i_geodesic_facts {
    size_t flips;      /* edges flipped */
    size_t undelaunay; /* interior edges left non-Delaunay (0 expected) */
    size_t repeated;   /* faces that repeat a vertex (folds around cone vertices) */
    double rowsum;     /* max |A 1| / max |A_ii| of the assembled stiffness (0 up to rounding) */
} sl2i_geodesic_facts;
void sl2i_geodesic_check(const struct sl2_geodesic *g, sl2i_geodesic_facts *out);

/* the gradient of P1 field u on face t, out[3] */
static inline void
sl2i_fem_grad(const sl2i_fem *f, size_t t, const double *u, double *out)
{
    const double *g = f->g + 9 * t;
    const int32_t *v = f->tri + 3 * t;
    for (int d = 0; d < 3; d++) {
        out[d] = u[v[0]] * g[d] + u[v[1]] * g[3 + d] + u[v[2]] * g[6 + d];
    }
}

#endif
