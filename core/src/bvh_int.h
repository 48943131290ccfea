/* core/src/bvh_int.h: bounding-volume hierarchy over embedded triangles in
 * R^m (m <= SL2_MAX_DIM), exact nearest-point queries. Private to core.
 *
 * The tree is an axis-aligned box hierarchy built top-down by median
 * splits of the triangle centroids along the widest centroid extent
 * (leaves of at most SL2I_BVH_LEAF triangles), boxes filled bottom-up;
 * a view (sl2i_bvh_view) adds, per query dimension m, flat slabs for the
 * small nodes, which bound far queries much more tightly than boxes.
 * Each leaf slot stores the triangle as p0, e0 = p1 - p0, e1 = p2 - p0,
 * in blocks of 4 coordinates (4 of p0, 4 of e0, 4 of e1, zero-padded) so
 * the queries run 4 lanes wide; Gram entries per query dimension m are
 * kept apart, so one tree in n dimensions answers queries in any m <= n
 * leading coordinates.
 *
 * Exactness. A query returns exactly what a brute-force scan over all
 * triangles with the same point-triangle routine returns: the minimum
 * computed squared distance, ties broken by the lowest face index. Boxes
 * are pruned only when their distance exceeds the best distance by more
 * than a rounding tolerance (tol, proportional to the coordinate scale),
 * so no triangle that could win or tie is ever skipped; the answer does
 * not depend on the hint or on the traversal order.
 *
 * Immutable after build; queries from any number of threads.
 */
#ifndef SL2_BVH_INT_H
#define SL2_BVH_INT_H

#include <stddef.h>
#include <stdint.h>
#include <stdbool.h>

#include "sl2/embed.h" /* SL2_MAX_DIM */
#include "sl2/error.h"

#define SL2I_BVH_LEAF 8
#define SL2I_GRAM 9 /* doubles per slot and dimension: a b c det e12 1/a 1/c 1/e12 1/det */

typedef struct sl2i_bvh {
    int dim;           /* n: coordinates stored; queries may use the first m <= n */
    size_t nt;         /* triangles */
    size_t gstride;    /* doubles per slot: 12 per block of 4 coordinates */
    size_t bstride;    /* doubles per node box: 8 per block of 4 coordinates */
    double *geo;       /* nt slots, per block: p0 (4), e0 (4), e1 (4) */
    double *gram;      /* SL2I_GRAM per slot for m = n */
    int32_t *face;     /* slot -> face index */
    int32_t *slot;     /* face index -> slot */
    int32_t *vid;      /* 3 per slot: vertex ids of the face */
    size_t nnodes;
    double *box;       /* bstride per node, per block: lo (4), hi (4) */
    int32_t *node;     /* 2 per node: (first, count); count > 0: leaf slots
                          [first, first+count); count == 0: children first, first+1 */
    int32_t *rng;      /* 2 per node: the slots [lo, hi) of its triangles */
    int32_t *svl;      /* 2 per node: (offset in sv, count) of a node that gets a slab
                          (at most SL2I_SLAB_MAX triangles); count 0 for the others */
    int32_t *sv;       /* those nodes' distinct vertex ids, ascending, node by node */
    size_t nsv;        /* ids in sv */
    double tol;        /* absolute distance tolerance for pruning */
    const double *pts; /* borrowed vertex coordinates (row stride `stride`) */
    int stride;
} sl2i_bvh;

typedef struct sl2i_hit {
    double d2;     /* squared distance to the nearest point */
    int32_t face;  /* its face; -1: nothing within the bound */
    double s, t;   /* nearest point = p0 + s (p1 - p0) + t (p2 - p0) */
} sl2i_hit;

/* Build over nf faces (3 indices each) of nv points given row-wise with
 * `stride` doubles per row, using the first m coordinates. The points stay
 * borrowed (nearest-vertex queries read them). scale: max |coordinate|
 * (for the rounding tolerance). */
sl2_status sl2i_bvh_build(const double *pts, size_t nv, int stride, int m, const int32_t *faces,
                          size_t nf, double scale, sl2i_bvh **out, sl2_error *err);
/* fn(ctx, i) for i in [0, n), each on one of pool's threads (match.c's pool_for) */
typedef void (*sl2i_pfor)(void *pool, size_t n, void (*fn)(void *ctx, size_t i), void *ctx);
/* sl2i_bvh_build on two threads of pool (pfor NULL: serial); the same tree */
sl2_status sl2i_bvh_build_par(const double *pts, size_t nv, int stride, int m, const int32_t *faces,
                              size_t nf, double scale, sl2i_pfor pfor, void *pool, sl2i_bvh **out,
                              sl2_error *err);
void sl2i_bvh_destroy(sl2i_bvh *b);

/* Nearest point of the triangles to q (m coordinates). hint: a face to try
 * first (-1: none), only a speed-up. bound2: only triangles with squared
 * distance <= bound2 count (INFINITY: no bound); when none does, hit->face
 * is -1 and hit->d2 = bound2. `visits`, if not NULL, is incremented by
 * the triangles tested. */
void sl2i_bvh_nearest(const sl2i_bvh *b, const double *q, int32_t hint, double bound2,
                      sl2i_hit *hit, uint64_t *visits);

/* What a query in the first m coordinates needs besides the tree: the
 * triangles' Gram entries (SL2I_GRAM per slot) in m dimensions, and flat
 * bounding slabs of the small nodes in m dimensions (see bvh.c: a node's
 * triangles lie within distance h of a box in a K-plane, a far
 * tighter bound than the box for the thin, nearly flat patches a small
 * node holds). A box hierarchy in n dimensions is one in its first m
 * coordinates as well (projection keeps containment), so a single tree
 * serves every m <= n. */
typedef struct sl2i_bvh_view {
    int m;
    double *gram;   /* SL2I_GRAM per slot */
    double *slab;   /* SL2I_SLAB(m) per node; h < 0: no slab (use the box) */
    size_t slab_cap; /* doubles per node allocated (>= SL2I_SLAB(m)) */
} sl2i_bvh_view;

#define SL2I_SLAB_AXES 4 /* axes of a slab (bvh.c) */
#define SL2I_SLAB_MAX 32 /* triangles in the largest node that gets a slab */
/* doubles per node and query dimension m: c, u_1 .. u_K (m each), lo/hi per axis, h */
#define SL2I_SLAB(m) ((SL2I_SLAB_AXES + 1) * (size_t)(m) + 2 * SL2I_SLAB_AXES + 1)

sl2_status sl2i_bvh_view_init(const sl2i_bvh *b, int m, sl2i_bvh_view *v, sl2_error *err);
/* As sl2i_bvh_view_init, for a v that is zeroed or holds an earlier view
 * of the same tree, whose buffers it reuses (the search's levels, one
 * after another). On failure v is freed. */
sl2_status sl2i_bvh_view_reuse(const sl2i_bvh *b, int m, sl2i_bvh_view *v, sl2_error *err);
/* sl2i_bvh_view_reuse in two steps, so that several threads can fill one
 * view: _alloc sizes v's buffers for m (on failure v is freed), then
 * _fill(part, nparts) for part = 0 .. nparts-1, in any order and on any
 * threads, fills its share of the slots and nodes. The same bits as
 * sl2i_bvh_view_reuse for any nparts. exact: new slab buffers sized for
 * m itself (a view kept for good), not for m = n (one to be reused). */
sl2_status sl2i_bvh_view_alloc(const sl2i_bvh *b, int m, bool exact, sl2i_bvh_view *v, sl2_error *err);
void sl2i_bvh_view_fill(const sl2i_bvh *b, sl2i_bvh_view *v, size_t part, size_t nparts);
void sl2i_bvh_view_free(sl2i_bvh_view *v);

/* As sl2i_bvh_nearest, in the first v->m coordinates (q has m entries). */
void sl2i_bvh_nearest_m(const sl2i_bvh *b, const sl2i_bvh_view *v, const double *q, int32_t hint,
                        double bound2, sl2i_hit *hit, uint64_t *visits);

/* As sl2i_bvh_nearest_m for K <= SL2I_GROUP_MAX queries at once (rows of
 * q, qs doubles apart) that are equal in their first st coordinates, with
 * st a multiple of 4 and m - st <= 4 (one FBS band's sign vectors); one
 * hint, a bound per query. hit[k] is exactly what sl2i_bvh_nearest_m
 * gives query k; the traversal and the shared coordinates' arithmetic are
 * done once. Other shapes of group are answered query by query. */
#define SL2I_GROUP_MAX 16
void sl2i_bvh_nearest_group(const sl2i_bvh *b, const sl2i_bvh_view *v, int st, int K, const double *q,
                            size_t qs, int32_t hint, const double *bound2, sl2i_hit *hit, uint64_t *visits);

/* A lower bound of the squared distance from q to the triangles (first m
 * coordinates) from a best-first descent that expands at most max_expand
 * nodes: the smallest of the best triangle found and the node bounds of
 * the unexpanded frontier. Every triangle's computed squared distance is
 * at least the result, up to the rounding the tolerance b->tol covers
 * (callers subtract b->tol from its square root). Far cheaper than the
 * exact query when q is far from the surface, which is what a losing sign
 * vector looks like. `visits` as above. */
double sl2i_bvh_lower_m(const sl2i_bvh *b, const sl2i_bvh_view *v, const double *q, int32_t hint,
                        int max_expand, uint64_t *visits);

/* The lower bound of the squared distance from q (m = v->m coordinates)
 * to node nd's triangles that queries prune with: its slab's or its box's
 * (exported for tests). */
double sl2i_bvh_node_bound(const sl2i_bvh *b, const sl2i_bvh_view *v, int32_t nd, const double *q);

/* The squared distance from q (v->m coordinates) to one face and its
 * nearest point's (s, t): the bits a query that returns this face gives. */
double sl2i_bvh_face_point(const sl2i_bvh *b, const sl2i_bvh_view *v, const double *q, int32_t face, double *s,
                           double *t);

/* Nearest vertex (of any face) to q (all n coordinates); ties: lowest vertex id. */
int32_t sl2i_bvh_nearest_vertex(const sl2i_bvh *b, const double *q, double *d2);

/* Exact squared distance from q to the triangle p0 p1 p2 in R^m; the
 * nearest point is p0 + s (p1 - p0) + t (p2 - p0), s, t >= 0, s + t <= 1.
 * Degenerate (collinear or point) triangles are handled. */
double sl2i_point_triangle(const double *q, const double *p0, const double *p1, const double *p2,
                           int m, double *s, double *t);

#endif
