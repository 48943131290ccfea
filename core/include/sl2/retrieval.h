/* sl2/retrieval.h: what to do with a matrix of shape distances.
 *
 * Four independent tools, all on plain arrays (no mesh needed):
 *
 *  1. Classical (Torgerson) multidimensional scaling: the k-D point set
 *     whose Euclidean distances best match a distance matrix D. With
 *     S = D.^2 (entrywise) and J = I - 11'/N, B = -1/2 J S J; the
 *     coordinates are the top k eigenvectors of B scaled by the square roots
 *     of their eigenvalues (LAPACK dsyevr). When D is Euclidean in R^k the
 *     result reproduces D exactly, up to a rigid motion.
 *
 *  2. Retrieval evaluation of a labelled distance matrix, with the
 *     definitions of Shilane et al. (The Princeton Shape Benchmark, 2004).
 *     For a query q the ranking is every other shape by increasing distance
 *     (ties: lower index first); q itself is never in it. With C the size of
 *     q's class and R = C - 1 the relevant shapes:
 *       nearest neighbour  1 if the top-ranked shape is in q's class
 *       first tier         relevant shapes among the top R, divided by R
 *       second tier        relevant shapes among the top 2R, divided by R
 *       average precision  (1/R) * sum over ranks r holding a relevant
 *                          shape of (relevant shapes in the top r) / r
 *     Each is averaged over the queries with R >= 1 (a shape alone in its
 *     class has nothing to retrieve); mean_ap is the mean of the average
 *     precisions. The 1-nearest-neighbour leave-one-out classifier labels
 *     every shape with the label of its top-ranked shape; `accuracy` is the
 *     fraction of ALL shapes labelled correctly (singletons count as
 *     errors), and the confusion matrix counts (true class, predicted class).
 *
 *  3. The ShapeDNA baseline (Reuter et al. 2006): the Euclidean distance of
 *     the first m eigenvalues lambda_1..lambda_m of the unit-area surfaces
 *     (lambda_0 = 0 left out), plain or with term i weighted by 1/i.
 *
 *  4. Exact k-nearest retrieval with pruning by lower bounds. The caller
 *     names ONE quantity f(q, x) being ranked (for example the exhaustive
 *     d_n, or the FBS value) and supplies, per candidate x, a number
 *     lb(x) <= f(q, x). Candidates are visited in order of increasing
 *     lower bound and f is computed for them; the search stops as soon as
 *     the k-th best exact value (with its index as a tie-break) is below
 *     the next lower bound, because no later candidate can enter the top k.
 *     The answer is then exactly the top k of the exhaustive ranking of f
 *     (ties: lower index first).
 *     Which bounds are valid (d_n^ex is the exhaustive spectral l2-distance,
 *     which the paper's Theorem 2.5 calls a metric, though its proof does
 *     not carry over to the computed mean distances: no triangle
 *     inequality is used; FBS_n >= d_n^ex is the band-wise value):
 *       - d_m^ex <= d_n^ex for m < n (projection shrinks every distance),
 *         and so d_m^ex <= FBS_n too: valid for both rankings;
 *       - the folded bound sl2_fold_bound() at n (sl2/match.h: the mean
 *         distance between the surfaces with every coordinate replaced by
 *         its absolute value bounds every sign vector's value): valid for
 *         both rankings;
 *       - an FBS value FBS_m is an UPPER bound of d_m^ex and need not be
 *         below d_n^ex: never use it to prune a ranking of d_n^ex;
 *       - the triangle inequality |d(q,p) - d(x,p)| <= d(q,x) needs a
 *         metric. The proof of Theorem 2.5 (Lemma 2.6) does not carry over
 *         to the computed d_n: a mean of nearest-point distances is not
 *         subadditive. Counterexample with weighted point sets on a line
 *         (the limit of thin surfaces): M = {0}, N = {0, 1}, P = {1, 2},
 *         equal weights: d(M, N) = d(N, P) = 0.5 but d(M, P) = 1.5. So
 *         pivot bounds are NOT proven valid for d_n^ex or FBS_n: use them
 *         only where an approximate answer is acceptable (the daemon does
 *         not use them); sl2_knn_pivot_bounds() only does the arithmetic.
 *     A bound may exceed the exact value by rounding, up to 1e-9 times
 *     the larger of 1 and the value: the searches stop only once a bound
 *     exceeds the k-th best value by more than that, and a computed value
 *     below its bound by more proves the bound invalid: the search then
 *     fails with SL2_EINVAL instead of returning a possibly wrong answer.
 *
 * Thread safety: every function is reentrant and starts no threads.
 * Matrices are row-major N x N doubles.
 */
#ifndef SL2_RETRIEVAL_H
#define SL2_RETRIEVAL_H

#include <stddef.h>
#include <stdint.h>
#include <stdbool.h>

#include "sl2/error.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ------------------------------------------------------------ checks */

/* Check that d (count x count) is a distance matrix: finite entries >= 0,
 * zero diagonal, symmetric to 1e-9 relative. Errors: SL2_EINVAL naming the
 * first bad entry. */
sl2_status sl2_distance_matrix_check(size_t count, const double *d, sl2_error *err);

/* ------------------------------------------------------------ MDS */

/* Classical MDS of the distance matrix d (count x count, checked as above;
 * the symmetric part is used) into dims dimensions, 1 <= dims <= count.
 * coords: count x dims row-major (caller allocated). eigenvalues: the dims
 * largest eigenvalues of B, descending (may be NULL); a coordinate whose
 * eigenvalue is <= 0 (D not Euclidean in that many dimensions) or at
 * rounding level (<= count * DBL_EPSILON * ||B||_F: D of lower rank) is 0.
 * Each axis is oriented so its entry of largest magnitude is positive
 * (ties: lowest index), so the output is deterministic.
 * Errors: SL2_EINVAL, SL2_ENUMERIC (LAPACK failed), SL2_ENOMEM. */
sl2_status sl2_mds(size_t count, const double *d, int dims, double *coords, double *eigenvalues,
                   sl2_error *err);

/* ------------------------------------------------------------ evaluation */

typedef struct sl2_eval {
    size_t count;            /* shapes */
    size_t classes;          /* label values 0 .. classes-1 */
    size_t queries;          /* shapes whose class has another member */
    size_t correct;          /* shapes the 1-NN classifier labels correctly */
    double accuracy;         /* correct / count */
    double nearest_neighbor; /* means over the queries (see above) */
    double first_tier;
    double second_tier;
    double mean_ap;
} sl2_eval;

/* Evaluate the distance matrix d (count >= 2, checked as above) with
 * labels[i] in 0 .. classes-1. predicted (count entries) receives the 1-NN
 * label of every shape, confusion (classes x classes, row = true class,
 * column = predicted) the counts; either may be NULL.
 * Errors: SL2_EINVAL (a label out of range, a bad matrix), SL2_ENOMEM. */
sl2_status sl2_evaluate(size_t count, const double *d, const int32_t *labels, size_t classes,
                        sl2_eval *out, int32_t *predicted, size_t *confusion, sl2_error *err);

/* ------------------------------------------------------------ ShapeDNA */

typedef enum sl2_shapedna_weight {
    SL2_SHAPEDNA_PLAIN = 0,  /* sqrt(sum_i (a_i - b_i)^2) */
    SL2_SHAPEDNA_INVERSE = 1 /* sqrt(sum_i ((a_i - b_i) / i)^2) */
} sl2_shapedna_weight;

/* The ShapeDNA distance of two unit-area spectra. a and b point at
 * lambda_1 .. lambda_m (for an sl2_eigen: sl2_eigen_values(e) + 1, with
 * sl2_eigen_count(e) >= m + 1); term i (1-based) gets weight 1 or 1/i.
 * m >= 1; non-finite input gives NAN. */
double sl2_shapedna_distance(const double *a, const double *b, int m, sl2_shapedna_weight w);

/* ------------------------------------------------------------ k-nearest */

/* The ranked quantity f(q, x) of candidate x (0 <= x < count); store it in
 * *value and return SL2_OK, or return another status (and fill err) to
 * abort the search. A NaN value is an error (SL2_ENUMERIC). */
typedef sl2_status (*sl2_knn_exact_fn)(void *user, size_t x, double *value, sl2_error *err);

typedef struct sl2_knn_result {
    size_t found;      /* min(k, count) */
    size_t computed;   /* calls of the exact function */
    size_t cut;        /* of those, calls that ended above the cutoff (sl2_knn_staged_cut) */
    size_t bounds_cut; /* bound-level calls that ended above the cutoff (sl2_knn_staged_cut) */
} sl2_knn_result;

/* The k candidates with the smallest f (ties: lower index), ascending, in
 * index[0..found) and value[0..found) (caller allocated, k entries each).
 * lower: count valid lower bounds of f (see the header comment), or NULL
 * for none (then every candidate is computed). NaN or negative bounds are
 * treated as 0 (no information).
 * Errors: SL2_EINVAL (k < 1, a bound proved invalid), or whatever the
 * exact function returned, SL2_ENOMEM. */
sl2_status sl2_knn_pruned(size_t count, const double *lower, size_t k, sl2_knn_exact_fn exact,
                          void *user, size_t *index, double *value, sl2_knn_result *res,
                          sl2_error *err);

/* Staged k-nearest search: like sl2_knn_pruned(), but the lower bounds are
 * computed on demand, cheapest first, so a candidate that an early bound
 * rules out never pays for a later one. fn(user, x, level, value, err) with
 * level 0 .. levels-1 returns a lower bound of f(q, x) (the bound of a
 * later level need not be larger: the largest seen is kept), and with
 * level == levels returns f(q, x) itself. The search repeatedly takes the
 * candidate with the smallest current bound (ties: lower index) and
 * computes its next level; it stops when that bound exceeds the k-th best
 * exact value beyond rounding (see above), so no remaining candidate
 * can enter the top k. The answer is exactly the top k of f (ties: lower
 * index), the same as sl2_knn_pruned() with every bound precomputed.
 * lower: count initial bounds (NULL: none); start: count next levels
 * (NULL: all 0), where start[x] = levels + 1 says that lower[x] IS f(q, x)
 * (e.g. a cached value: it costs nothing). calls (levels + 1 entries, may
 * be NULL) receives the calls per level; res->computed the calls of level
 * `levels`. Errors as sl2_knn_pruned(), plus SL2_EINVAL for levels < 0 or
 * a start level out of range. */
typedef sl2_status (*sl2_knn_level_fn)(void *user, size_t x, int level, double *value,
                                       sl2_error *err);

sl2_status sl2_knn_staged(size_t count, int levels, const double *lower, const int *start,
                          size_t k, sl2_knn_level_fn fn, void *user, size_t *index, double *value,
                          size_t *calls, sl2_knn_result *res, sl2_error *err);

/* sl2_knn_staged() with a cutoff: every call also receives the current
 * k-th best exact value as `cutoff` (INFINITY while fewer than k are
 * known). The function may then, instead of the level's value, prove that
 * f(q, x) > cutoff (for example with sl2_distance_opts.cutoff; at a bound
 * level a bound above the cutoff proves it too): it sets *above and stores
 * a lower bound of f(q, x) that is > cutoff in *value. Such a candidate is
 * dropped as if f had been computed: it cannot enter the top k, because
 * the k-th best value only decreases (and a tie would need f == cutoff).
 * Otherwise *above stays false and *value is as for sl2_knn_level_fn. The
 * answer is the same exact top k. res->cut counts the calls of level
 * `levels` that ended above the cutoff (they are included in
 * res->computed), res->bounds_cut those of the bound levels. An `above`
 * whose bound is not above the cutoff is an error (SL2_EINVAL). */
typedef sl2_status (*sl2_knn_cut_fn)(void *user, size_t x, int level, double cutoff, double *value,
                                     bool *above, sl2_error *err);

sl2_status sl2_knn_staged_cut(size_t count, int levels, const double *lower, const int *start,
                              size_t k, sl2_knn_cut_fn fn, void *user, size_t *index,
                              double *value, size_t *calls, sl2_knn_result *res, sl2_error *err);

/* Triangle-inequality bounds against npivots pivots: for every candidate x,
 * lower[x] = max(lower[x], max_p |dq[p] - dx[x * npivots + p]|), where
 * dq[p] = d(q, p) and dx[x*npivots + p] = d(x, p) for a metric d. Entries
 * that are not finite are skipped. lower must be initialised (e.g. to 0). */
void sl2_knn_pivot_bounds(size_t count, size_t npivots, const double *dq, const double *dx,
                          double *lower);

#ifdef __cplusplus
}
#endif

#endif
