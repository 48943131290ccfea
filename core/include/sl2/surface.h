/* sl2/surface.h: local surface analysis on top of the pipeline (paper
 * sections 5 and 6): geodesic distances, mean curvature, the convexified
 * Chan-Vese segmentation, sulci identification by template matching, map
 * quality (Kim-Lipman-Funkhouser 2011) and coloured PLY output.
 *
 * Notation. M is a triangle mesh in file units. Linear (P1) finite elements:
 * A is the cotangent stiffness matrix, a_ij = -(cot alpha_ij + cot beta_ij)/2
 * (positive semi-definite, A*1 = 0), B the lumped mass (one third of the
 * incident triangle areas per vertex). Every function here works in the
 * mesh's own units (not the unit-area copy of sl2_operator), so distances are
 * in file units and curvature in 1/(file units). Vertex indices are compact
 * (sl2_mesh_vertex_count()); the CLI translates to input numbering.
 *
 * Thread safety: every object is immutable once built; every function is
 * reentrant and may be called from several threads on the same objects.
 */
#ifndef SL2_SURFACE_H
#define SL2_SURFACE_H

#include <stddef.h>
#include <stdint.h>
#include <stdbool.h>

#include "sl2/error.h"
#include "sl2/mesh.h"
#include "sl2/embed.h"
#include "sl2/eigen.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ================================================================ geodesics
 * The heat method (Crane, Weischedel, Wardetzky 2013):
 *   1. solve (B + t A) u = delta_S (heat flow for time t from the sources S),
 *   2. X = -grad u / |grad u| per triangle,
 *   3. solve A phi = -div X (the Poisson problem; A grounded at one vertex),
 *   4. shift phi so that its minimum over S is 0.
 * t = (mean edge length)^2 * t_factor. On a surface with boundary the heat
 * flow is solved with both Neumann and Dirichlet (u = 0 on the boundary)
 * conditions and the two u averaged (Crane et al., section 3.2.2).
 * Both matrices are factored once by CHOLMOD when the object is built; each
 * distance field costs two pairs of triangular solves. */
typedef struct sl2_geodesic sl2_geodesic;

typedef struct sl2_geodesic_opts {
    double t_factor; /* heat time in units of the squared mean edge length; default 1 */
    bool boundary_average; /* average Neumann and Dirichlet heat flow on open surfaces; default true */
} sl2_geodesic_opts;

void sl2_geodesic_opts_init(sl2_geodesic_opts *opts);

/* Factor the heat and Poisson matrices of m. opts may be NULL. On success
 * *out is new (caller destroys); it does not refer to m afterwards.
 * Errors: SL2_EINVAL (t_factor not > 0), SL2_ENUMERIC (a factorisation
 * failed), SL2_ENOMEM. */
sl2_status sl2_geodesic_build(const sl2_mesh *m, const sl2_geodesic_opts *opts,
                              sl2_geodesic **out, sl2_error *err);
void sl2_geodesic_destroy(sl2_geodesic *g); /* NULL: no-op */
size_t sl2_geodesic_size(const sl2_geodesic *g); /* vertices */
double sl2_geodesic_time(const sl2_geodesic *g); /* t actually used */

/* Distance from the set of nsrc compact vertices src[] to every vertex
 * (dist: n entries). Errors: SL2_EINVAL (nsrc == 0, a source out of range),
 * SL2_ENUMERIC, SL2_ENOMEM. */
sl2_status sl2_geodesic_distance(const sl2_geodesic *g, size_t nsrc, const int32_t *src,
                                 double *dist, sl2_error *err);

/* k single-source distance fields at once (blocked solves, faster than k
 * calls): column j of dist (column-major n x k) is the distance from
 * src[j]. */
sl2_status sl2_geodesic_distance_each(const sl2_geodesic *g, size_t k, const int32_t *src,
                                      double *dist, sl2_error *err);

/* ================================================================ curvature
 * Mean curvature from the cotangent Laplacian of the coordinates: the mean
 * curvature normal is H n = -(1/2) Laplace(x) ~ (1/2) M^-1 A x, and
 *   H_i = -(1/2) (M^-1 A x)_i . n_i
 * with M Meyer et al.'s mixed Voronoi area of vertex i (not the one-third
 * lumped mass B of the Notation above, which is off by about 15% at
 * vertices of obtuse triangles), n_i the area-weighted vertex normal, oriented outward for a closed
 * surface (the orientation of positive enclosed volume; on an open surface
 * the faces' own orientation, so reversing them flips H). Sign convention as
 * FreeSurfer's `curv`: H > 0 where the surface is concave (sulci), H < 0
 * where it is convex (gyri); a sphere of radius r has H = -1/r, a cylinder
 * of radius r has H = -1/(2r). Boundary vertices (where the Laplacian of x
 * has a boundary term) get the average of their interior neighbours
 * (0 if they have none). H: n entries. */
sl2_status sl2_mean_curvature(const sl2_mesh *m, double *H, sl2_error *err);

/* ============================================================= segmentation
 * Convexified Chan-Vese model (paper eq. 5.1) on the surface:
 *   min_{0<=u<=1, c1, c2} int |grad u| + mu int u ((c1 - I)^2 - (c2 - I)^2)
 * for an image I given per vertex (P1). The surface is first scaled to unit
 * area and I standardised (I - median) / (1.4826 MAD), so mu is a
 * dimensionless weight that does not depend on the mesh's units or the
 * image's. For fixed c1, c2 the convex problem in u is solved by the
 * primal-dual algorithm of Chambolle and Pock (2011) with diagonal
 * preconditioning (Pock and Chambolle 2011): P1 u, the FEM gradient per
 * triangle, TV = sum_T area_T |grad u|_T, lumped mass in the data term; then
 * c1 and c2 are updated as the means of I over {u >= 1/2} and {u < 1/2},
 * and the two steps alternate. Region u = 1 is the one with the larger mean
 * (c1 > c2): for I = mean curvature in FreeSurfer's sign, the sulci. */
typedef struct sl2_segment_opts {
    double mu;          /* data weight; default 100 (cortical sulci at unit area, see README) */
    int max_iter;       /* primal-dual iterations per c-update; default 3000 */
    int outer_iter;     /* c1/c2 updates; default 8 */
    double tol;         /* stop when max |u_k - u_{k-1}| < tol; default 1e-4 */
    double threshold;   /* mask = u >= threshold; default 0.5 */
    sl2_progress_fn progress; /* may be NULL; called every 64 iterations, nonzero cancels
                               * (SL2_ECANCELED); default NULL */
    void *progress_user;
} sl2_segment_opts;

void sl2_segment_opts_init(sl2_segment_opts *opts);

typedef struct sl2_segment_result {
    double c1, c2;   /* region means of the standardised image (c1: mask) */
    double energy;   /* eq. 5.1 at the returned u (unit-area surface) */
    int iterations;  /* primal-dual iterations, total */
    double mask_area; /* fraction of the area with mask = 1 */
} sl2_segment_result;

/* u: n entries in [0,1] (may be NULL), mask: n entries 0/1 (may be NULL);
 * res may be NULL. Errors: SL2_EINVAL (bad options, non-finite image),
 * SL2_ENOMEM, SL2_ECANCELED (opts->progress). */
sl2_status sl2_segment_chan_vese(const sl2_mesh *m, const double *image,
                                 const sl2_segment_opts *opts, double *u, uint8_t *mask,
                                 sl2_segment_result *res, sl2_error *err);

/* Connected components of the vertices with mask != 0 (through mesh
 * edges). label[i] = 0 outside the mask, else 1..count numbered by
 * decreasing area (ties: lowest vertex). Components whose area fraction is
 * below min_area_fraction are set to 0 and not counted. */
sl2_status sl2_mask_components(const sl2_mesh *m, const uint8_t *mask, double min_area_fraction,
                               int32_t *label, size_t *count, sl2_error *err);

/* =================================================================== sulci
 * Template matching in the optimal embedding (paper section 5): every
 * region of the target (region[] labels 1..K, 0 = none) receives the
 * template label (tlabel[] per template vertex, 0 = none) that it overlaps
 * best, where a target vertex v overlaps the template label found at
 * map_vertex[v], the template vertex nearest to v's image in the optimal
 * embedding (sl2_map from the target to the template). Overlap is measured
 * in target vertex area (area[]); a region whose best label covers less
 * than min_overlap of its area gets 0. out[] per target vertex. */
sl2_status sl2_sulci_assign(size_t n_target, const int32_t *region, const double *area,
                            const int32_t *map_vertex, size_t n_template, const int32_t *tlabel,
                            double min_overlap, int32_t *out, sl2_error *err);

/* The whole pipeline of section 5 for one target: d_n between the template
 * and target embeddings (optimal signs), the direct map target -> template
 * in the optimal embedding, the Chan-Vese sulcal regions of the target
 * (image: its mean curvature) and sl2_sulci_assign(). */
typedef struct sl2_sulci_opts {
    int n;                  /* embedding dimension; default 20 */
    int n0;                 /* FBS band width; default 4 */
    int threads;            /* 0: all CPUs; default 0 */
    sl2_segment_opts segment;
    double min_region;      /* drop target regions below this area fraction; default 1e-3 */
    double min_overlap;     /* see sl2_sulci_assign; default 0.1 */
    bool per_vertex;        /* label each sulcal vertex by its own mapped label instead of
                             * the region vote; default false */
    sl2_progress_fn progress; /* may be NULL; passed to the segmentation (unless
                               * segment.progress is set) and to the sign search; nonzero
                               * cancels (SL2_ECANCELED); default NULL */
    void *progress_user;
} sl2_sulci_opts;

void sl2_sulci_opts_init(sl2_sulci_opts *opts);

typedef struct sl2_sulci_result {
    double distance;   /* d_n(template, target) */
    uint64_t signs;    /* optimal signs (applied to the target, see match.h) */
    size_t regions;    /* sulcal regions of the target */
    size_t labelled;   /* regions that received a template label */
    double search_s, map_s, segment_s;
} sl2_sulci_result;

/* tmpl/tmpl_embed: template mesh and its embedding (dimension >= n),
 * tlabel per template vertex (0 = none); target likewise. out: per target
 * vertex. res may be NULL. Errors: those of sl2_distance, sl2_map and
 * sl2_segment_chan_vese; SL2_EINVAL when sizes disagree, a template label
 * is negative or none is positive (no region to transfer). */
sl2_status sl2_sulci_identify(const sl2_mesh *tmpl, const sl2_embed *tmpl_embed,
                              const int32_t *tlabel, const sl2_mesh *target,
                              const sl2_embed *target_embed, const sl2_sulci_opts *opts,
                              int32_t *out, sl2_sulci_result *res, sl2_error *err);

/* Dice coefficient per label (1..max_label) of two labelings of the same
 * vertices, weighted by area[] (NULL: counts). dice[l-1] for l = 1..max_label;
 * -1 when a label occurs in neither. */
void sl2_dice(size_t n, const int32_t *a, const int32_t *b, const double *area, int max_label,
              double *dice);
/* As sl2_dice over the labels the truth holds, whatever their values (a
 * label 100000000 is one entry): labels[j] its distinct positive labels,
 * ascending, and dice[j] their Dice with a, for j < *count (labels and
 * dice: room for n). Errors: SL2_ENOMEM. */
sl2_status sl2_dice_present(size_t n, const int32_t *a, const int32_t *truth, const double *area,
                            int32_t *labels, double *dice, size_t *count, sl2_error *err);

/* Lumped vertex areas (one third of incident triangle areas) in file units. */
sl2_status sl2_vertex_areas(const sl2_mesh *m, double *area, sl2_error *err);

/* ========================================================== map evaluation
 * Kim, Lipman, Funkhouser 2011: for source vertices s with a known true
 * target vertex truth[s] >= 0 (negative: unknown, skipped), the error is the
 * geodesic distance on the target between mapped[s] and truth[s], divided
 * by sqrt(target area). With sym_truth (may be NULL), the error counting the
 * symmetric image as correct is min(err(truth), err(sym_truth)). Distances
 * are computed by the heat method, one field per distinct true vertex
 * (blocked solves on one factorisation). */
#define SL2_EVAL_STEPS 26 /* thresholds 0, 0.01, ..., 0.25 */

typedef struct sl2_map_eval {
    size_t pairs;                   /* source entries evaluated (one per truth pair) */
    double mean, mean_sym;          /* mean normalised error (sym: -1 without symmetry) */
    double median, median_sym;
    double max, max_sym;
    double curve[SL2_EVAL_STEPS];   /* fraction of pairs with error <= 0.01 k */
    double curve_sym[SL2_EVAL_STEPS];
    double sqrt_area;               /* normaliser, file units */
} sl2_map_eval;

/* g: geodesics of the target (area: its total area). Arrays have n_src
 * entries, compact target vertices/faces. The mapped point of source s is
 * vertex mapped[s], or, when mapped_tri is not NULL, the point with
 * barycentric weights mapped_bary[3s..3s+2] in face mapped_tri[s] (its error
 * is the barycentric interpolation of the distance field at the face's
 * corners). truth / sym_truth: true target vertex per source, < 0 unknown;
 * sym_truth may be NULL. errors / errors_sym (may be NULL): per source the
 * normalised error, -1 when skipped. threads: worker threads (0: 1).
 * Errors: SL2_EINVAL (index out of range, nothing to evaluate), SL2_ENOMEM,
 * SL2_ENUMERIC. */
sl2_status sl2_map_evaluate(const sl2_geodesic *g, double area, size_t n_src,
                            const int32_t *mapped, const int32_t *mapped_tri,
                            const double *mapped_bary, const int32_t *truth,
                            const int32_t *sym_truth, int threads, sl2_map_eval *res,
                            double *errors, double *errors_sym, sl2_error *err);

/* The curve and statistics of precomputed per-source errors (e < 0:
 * skipped) into res->curve, mean, median, max (and their _sym with e_sym,
 * which may be NULL). */
void sl2_map_eval_summarise(size_t n, const double *e, const double *e_sym, sl2_map_eval *res);

/* ============================================================== refinement
 * ZoomOut (Melzi et al. 2019) spectral refinement of a vertex map A -> B:
 * with C = Phi_A' W_A Phi_B[T,:] on the first k eigenfunctions (constant
 * included), T(a) = argmin_b |Phi_B(b) - Phi_A(a) C|, for k = k0, k0+step, ...,
 * k1. ea/eb: eigen-systems of the unit-area surfaces (count >= k1), wa:
 * unit-area vertex weights of A (sum 1), init/out: a compact B vertex per
 * compact A vertex (may be the same array). Cost O(nA nB k) per step
 * (brute-force nearest neighbours with BLAS-3). Errors: SL2_EINVAL,
 * SL2_ENOMEM. */
sl2_status sl2_map_refine_zoomout(const sl2_eigen *ea, const double *wa, const sl2_eigen *eb,
                                  const int32_t *init, int k0, int k1, int step, int32_t *out,
                                  sl2_error *err);

/* ================================================================== export
 * Binary little-endian PLY: vertices (float x, y, z, uchar red, green, blue),
 * faces (uchar count, int indices); compact vertices. rgb: 3 per vertex. */
sl2_status sl2_ply_write_colored(const char *path, const sl2_mesh *m, const uint8_t *rgb,
                                 sl2_error *err);
/* The same bytes in a new buffer (*data, caller frees with free()), e.g. to
 * send them over HTTP. Errors: SL2_ENOMEM. */
sl2_status sl2_ply_pack_colored(const sl2_mesh *m, const uint8_t *rgb, void **data, size_t *size,
                                sl2_error *err);

/* Colour a scalar field with a diverging blue-white-red map symmetric about
 * 0 when the values have both signs (scaled by the 98th percentile of |v|),
 * else a sequential map between the 2nd and 98th percentiles. */
void sl2_color_scalar(size_t n, const double *v, uint8_t *rgb);
/* Distinct colours per integer label (0: light grey). */
void sl2_color_labels(size_t n, const int32_t *label, uint8_t *rgb);
/* Colour by 3D position normalised to the bounding box (x->red, y->green,
 * z->blue): n points xyz (3 per point). */
void sl2_color_positions(size_t n, const double *xyz, uint8_t *rgb);
/* Show a map source -> target on the target: target vertex t gets the mean
 * colour of the source vertices s with nearest[s] == t (src_rgb: 3 per
 * source vertex); target vertices that no source vertex reaches take the
 * colour of the nearest reached vertex (breadth-first through edges).
 * Errors: SL2_EINVAL (nearest[] out of range or no vertex reached). */
sl2_status sl2_color_map_target(const sl2_mesh *target, size_t n_src, const int32_t *nearest,
                                const uint8_t *src_rgb, uint8_t *rgb, sl2_error *err);

#ifdef __cplusplus
}
#endif

#endif
