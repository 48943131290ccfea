/* sl2/match.h: stage 4, the spectral l2-distance d_n and direct surface maps.
 *
 * For embeddings w (of M, N vertices) and w~ (of M~) and a sign vector
 * gamma in {+1,-1}^n applied to M~'s coordinates:
 *   ab(gamma) = sum_i A_i  min_{y in w~_gamma(M~)} |w_i - y|    (eq. 3.3/3.4)
 *   ba(gamma) = sum_j A~_j min_{x in w(M)}        |x - w~_gamma,j| (eq. 3.5/3.6)
 *   d_n(M, M~) = min_gamma max(ab, ba)                           (eq. 3.2)
 * where the inner minimum is the exact point-to-triangle distance in R^n
 * over all triangles of the other embedded mesh (the nearest point may lie
 * inside a triangle, on an edge or at a vertex), and A_i are the unit-area
 * vertex weights. Exhaustive search tries all 2^n sign vectors; the
 * frequency band-wise search (FBS) fixes n0 signs at a time (the last band
 * may be shorter). Both are computed exactly: acceleration (a BVH, sign
 * flips applied to the query side, branch-and-bound on partial sums,
 * threads) never changes a result, and results do not depend on the thread
 * count.
 *
 * Search. Both methods work on levels m_k = min(k n0, n) (exhaustive:
 * min(n0, 4) per level): FBS fixes the signs of level k greedily given the
 * winner of level k-1; exhaustive search is a depth-first branch-and-bound
 * over the same levels, started from the FBS winner, in which a sign
 * prefix whose pre-distance in m_k dimensions already exceeds the best
 * complete value is dropped with all its completions (projection onto
 * fewer coordinates only shrinks distances). A candidate is evaluated with
 * hierarchies built once per surface, its queries warm-started from a
 * related candidate's nearest triangles, and abandoned as soon as certified
 * lower bounds (computed terms plus per-vertex bounds of the rest) exceed
 * the best value by a margin of 1e-9 relative; ties go to the lowest sign
 * vector. Exhaustive search needs n <= 32; n0 <= 16.
 *
 * Signs: bit i of `signs` (i = 0 .. n-1) set means eigenfunction i+1 of the
 * second surface is negated. The first surface is never flipped (flipping
 * both is the same isometry).
 *
 * Thread safety: all functions are reentrant; they start and join their
 * own threads (opts.threads) and leave none running.
 */
#ifndef SL2_MATCH_H
#define SL2_MATCH_H

#include <stddef.h>
#include <stdint.h>
#include <stdbool.h>

#include "sl2/error.h"
#include "sl2/embed.h"
#include "sl2/eigen.h" /* sl2_progress_fn */

#ifdef __cplusplus
extern "C" {
#endif

typedef enum sl2_search {
    SL2_SEARCH_FBS = 0,       /* frequency band-wise search, band width n0 */
    SL2_SEARCH_EXHAUSTIVE = 1 /* all 2^n sign vectors */
} sl2_search;

typedef struct sl2_distance_opts {
    int n;             /* embedding dimension used; default 20; <= dims of both embeddings */
    int n0;            /* FBS band width; default 4; 1 <= n0 <= n */
    sl2_search method; /* default SL2_SEARCH_FBS */
    int threads;       /* worker threads; 0 (or below) = number of online CPUs; default 0 */
    sl2_progress_fn progress; /* may be NULL; return nonzero to cancel */
    void *progress_user;
    /* Certified cutoff; default INFINITY (none); NaN is an error. When
     * finite, the search may stop as soon as it has proven that its result
     * (the FBS value for FBS, d_n for exhaustive search) exceeds `cutoff`:
     * a sign prefix whose value in m <= n dimensions exceeds the cutoff by
     * the abandonment margin bounds all its completions from below, so it
     * is abandoned like a prefix that exceeds the best value. Then
     * res->above_cutoff is set and res->distance is a certified lower bound
     * of the result, > cutoff. Otherwise (result <= cutoff, or not proven
     * above it) the result is bit-identical to the run without cutoff
     * (distance, ab, ba, signs); only the statistics differ. A result above
     * the cutoff by a few margins (1e-9 relative) or less may come back
     * either way, depending on the thread count; a value, when returned,
     * never depends on it. The bound is close to the cutoff, not to the
     * value: the search stops as soon as it passes the cutoff. */
    double cutoff;
    /* Prebuilt indexes of the first and second surface (sl2_index_build,
     * below), or NULL (the default): the search builds what it needs. */
    const struct sl2_index *index_a, *index_b;
} sl2_distance_opts;

void sl2_distance_opts_init(sl2_distance_opts *opts);

/* An index of one embedded surface: its triangle hierarchy in n dimensions
 * and the bounds of each level m = n0, 2 n0, ..., n of it, which is what
 * sl2_distance otherwise builds for that surface on every call (on a
 * 5k-vertex surface about 0.02 s for the hierarchy and 0.01-0.03 s per
 * level). Build it once for a surface that takes part in many distances
 * (the query of a nearest search, a row of a matrix) and pass it as
 * opts.index_a or opts.index_b: every result is bit-identical to the call
 * without it, and so are the statistics (which, with or without it, may
 * vary with the thread count). sl2_index_build builds the
 * hierarchy; each level's bounds are built by the first search that
 * reaches that level (a search stopped at a cutoff builds no more), on
 * its threads. It must be built from that very embedding (which it
 * borrows: keep it alive and unchanged) with the search's n; a search
 * whose levels it lacks (exhaustive search uses levels of at most 4 signs)
 * builds those itself. One index may serve many calls at once, on any
 * threads. Errors: SL2_EINVAL (n, n0 out of range), SL2_ENOMEM. */
typedef struct sl2_index sl2_index;
sl2_status sl2_index_build(const sl2_embed *e, int n, int n0, sl2_index **out, sl2_error *err);
/* Heap bytes the index holds now (its levels add to it as they are built:
 * at n = 20, n0 = 4 about 22 MB for 10k triangles with every level). */
size_t sl2_index_bytes(const sl2_index *ix);
/* What it will hold with every level built (for a memory budget). */
size_t sl2_index_bytes_full(const sl2_index *ix);
void sl2_index_free(sl2_index *ix);

typedef struct sl2_distance_result {
    double distance;   /* d_n = max(ab, ba) at the minimising signs; with
                          above_cutoff a certified lower bound (> opts.cutoff) */
    double ab;         /* directed mean from the first surface to the second */
    double ba;         /* directed mean from the second to the first */
    uint64_t signs;    /* minimising sign vector (see above); with above_cutoff
                          signs, ab and ba are 0 and not meaningful */
    bool above_cutoff; /* the search stopped at opts.cutoff (see there) */
    int n, n0;
    sl2_search method;
    uint64_t sign_vectors;  /* sign vectors (FBS) or sign prefixes and vectors (exhaustive
                               branch-and-bound, incl. its initial FBS pass) considered */
    uint64_t pruned;        /* of which abandoned early by a certified bound; this and
                               the two counters below may vary with the thread count
                               (where a losing candidate is abandoned), results do not */
    double search_s;        /* wall time of the sign search */
    double build_s;         /* wall time building the hierarchies */
    uint64_t queries;       /* point-to-surface queries answered (both directions) */
    uint64_t triangle_tests;/* point-triangle distances computed in those queries */
    uint64_t deferred;      /* FBS candidates that screening could not end, evaluated
                               together in one pass per band (n0 = 4; may vary with threads) */
    uint64_t deferred_won;  /* bands whose winner was such a deferred candidate */
} sl2_distance_result;

/* d_n between two embeddings (which may have more dimensions than n).
 * Errors: SL2_EINVAL (n, n0 out of range), SL2_ECANCELED, SL2_ENOMEM. */
sl2_status sl2_distance(const sl2_embed *a, const sl2_embed *b, const sl2_distance_opts *opts,
                        sl2_distance_result *res, sl2_error *err);

/* The pre-distance (max of the directed means) for one given sign vector,
 * no search. ab/ba may be NULL. */
sl2_status sl2_distance_signed(const sl2_embed *a, const sl2_embed *b, int n, uint64_t signs,
                               int threads, double *ab, double *ba, sl2_error *err);

/* Direct surface map (section 6): for every vertex of `a`, the nearest
 * point of `b`'s embedded surface with `signs` applied to b, in the first n
 * dimensions. Arrays have sl2_embed_vertex_count(a) entries (compact
 * vertices of a): triangle[] compact face index of b, bary[3*i..] its
 * barycentric weights (w0,w1,w2 for the face's vertices in order),
 * nearest_vertex[] the compact vertex of b closest to the mapped point in
 * the embedding, dist[] the embedding distance. Any of the four arrays may
 * be NULL (that output is not written). */
sl2_status sl2_map(const sl2_embed *a, const sl2_embed *b, int n, uint64_t signs, int threads,
                   int32_t *triangle, double *bary, int32_t *nearest_vertex, double *dist,
                   sl2_error *err);

/* ------------------------------------------------------------ sign-free lower bound
 *
 * Folding a point x to |x| (coordinate-wise) forgets every sign: for all
 * sign vectors s, |x - s.y| >= ||x| - |y||. So the mean distance from the
 * folded vertices of one surface to the folded surface of the other bounds
 * ab(s) (and likewise ba(s)) from below for every s at once, and hence
 * d_n (exhaustive) and the FBS value, with no sign search at all. The
 * bound is computed against boxes that contain the folded triangles, from
 * either every vertex or clusters of vertices (a cluster with centre c
 * contributes max(0, W dist(c, boxes) - sum_v w_v ||v| - c|), valid by the
 * triangle inequality), so it is cheap: clusters of depth d are 2^d
 * segments of a balanced median split of the folded vertices.
 *
 * sl2_fold_build() folds the first n coordinates of an embedding (n <= its
 * dim). The fold is immutable and may be shared by threads.
 * sl2_fold_bound() returns a lower bound of d_n(a, b) for n = the common
 * dimension (0 if the dimensions differ); depth < 0 or deep enough uses
 * every vertex. It may stop and return a smaller bound that is still above
 * `cutoff` once the sum passes it (INFINITY: never stop). */
typedef struct sl2_fold sl2_fold;

#define SL2_FOLD_MAX_DEPTH 10 /* deepest cluster level kept (1024 clusters); deeper: every vertex */

/* The levels (vertex cluster depth, triangles per leaf) that the nearest
 * searches of `specl2 nearest` and specl2d try, cheapest first, as an
 * initializer of struct { int depth, leaf; }[]. Measured on tosca_r5k (5k
 * vertices, n = 20): about 0.7, 3.6 and 35 ms per candidate, 26%, 40% and
 * 60% of FBS d_20 on cross-class pairs (README, "Exact k-nearest retrieval
 * with pruning"). */
#define SL2_FOLD_LEVELS {{6, 32}, {8, 8}, {10, 1}}

/* A fold's coarse part, to keep beside an eigen-system (specl2d stores one
 * per shape): sl2_fold_pack() writes what the bounds of cluster depth <=
 * `depth` and leaves >= `leaf` read (the cluster levels and the top of the
 * box tree; little-endian, SL2_FOLD_MAGIC, SL2_FOLD_VERSION) to a new
 * buffer (*data, free() it); for 5k vertices and n = 20 about 0.8 MB at
 * depth 8, leaf 8, a sixth of the fold. sl2_fold_unpack() reads it back
 * (checking every count, offset, value and the tree's shape: a damaged
 * blob is SL2_EFORMAT, never a crash). The unpacked fold gives exactly the
 * same bound bits as the full one at those levels, and at deeper or finer
 * ones the bound of its own deepest level (smaller, still valid: it keeps
 * no vertices). */
#define SL2_FOLD_MAGIC "SL2FOLD"
#define SL2_FOLD_VERSION 1u
sl2_status sl2_fold_pack(const sl2_fold *f, int depth, int leaf, void **data, size_t *size,
                         sl2_error *err);
sl2_status sl2_fold_unpack(const void *data, size_t size, sl2_fold **out, sl2_error *err);

sl2_status sl2_fold_build(const sl2_embed *em, int n, sl2_fold **out, sl2_error *err);
void sl2_fold_destroy(sl2_fold *f); /* NULL: no-op */
int sl2_fold_dim(const sl2_fold *f);
size_t sl2_fold_bytes(const sl2_fold *f); /* memory held */
double sl2_fold_bound(const sl2_fold *a, const sl2_fold *b, int depth, int leaf, double cutoff);

#ifdef __cplusplus
}
#endif

#endif
