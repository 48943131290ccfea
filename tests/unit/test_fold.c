/* tests/unit/test_fold.c: the sign-free (folded) lower bound of d_n
 * (sl2_fold_build, sl2_fold_bound in sl2/match.h).
 *
 * Independent truth: a brute-force folded box bound written here (every
 * vertex against every triangle's box, double precision), the exhaustive
 * d_n from sl2_distance (the bound must never exceed it), and exact
 * invariances (sign flips of eigenfunctions change nothing). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/sl2.h"
#include "synth.h"
#include "tap.h"

/* mean over a's vertices of the distance from |a_v| to the nearest box of
 * |T|, T a triangle of b (first n coordinates) */
static double
brute_directed(const sl2_embed *a, const sl2_embed *b, int n)
{
    int da = sl2_embed_dim(a), db = sl2_embed_dim(b);
    const double *pa = sl2_embed_points(a), *pb = sl2_embed_points(b), *wa = sl2_embed_weights(a);
    const int32_t *fb = sl2_embed_faces(b);
    size_t na = sl2_embed_vertex_count(a), nfb = sl2_embed_face_count(b);
    double sum = 0;
    for (size_t v = 0; v < na; v++) {
        double best = INFINITY;
        for (size_t t = 0; t < nfb; t++) {
            double d2 = 0;
            for (int i = 0; i < n; i++) {
                double x = fabs(pa[v * (size_t)da + (size_t)i]);
                double c[3], lo, hi;
                for (int j = 0; j < 3; j++) {
                    c[j] = pb[(size_t)fb[3 * t + (size_t)j] * (size_t)db + (size_t)i];
                }
                double mn = fmin(c[0], fmin(c[1], c[2])), mx = fmax(c[0], fmax(c[1], c[2]));
                if (mn <= 0 && mx >= 0) {
                    lo = 0;
                    hi = fmax(-mn, mx);
                } else {
                    lo = fmin(fabs(mn), fabs(mx));
                    hi = fmax(fabs(mn), fabs(mx));
                }
                double g = x < lo ? lo - x : x > hi ? x - hi : 0;
                d2 += g * g;
            }
            best = fmin(best, d2);
        }
        sum += wa[v] * sqrt(best);
    }
    return sum;
}

static sl2_fold *
fold(const sl2_embed *em, int n)
{
    sl2_error err;
    sl2_error_clear(&err);
    sl2_fold *f = NULL;
    if (sl2_fold_build(em, n, &f, &err) != SL2_OK) {
        tap_diag("sl2_fold_build: %s", err.message);
    }
    return f;
}

static double
exhaustive(const sl2_embed *a, const sl2_embed *b, int n)
{
    sl2_error err;
    sl2_error_clear(&err);
    double d = synth_distance(a, b, n, n < 4 ? n : 4, SL2_SEARCH_EXHAUSTIVE, 2, &err);
    if (isnan(d)) {
        tap_diag("sl2_distance: %s", err.message);
    }
    return d;
}

static const int DEPTHS[] = {0, 2, 4, 6, 8, 10, -1};
static const int LEAVES[] = {1, 4, 32};
#define NDEPTHS (int)(sizeof DEPTHS / sizeof DEPTHS[0])
#define NLEAVES (int)(sizeof LEAVES / sizeof LEAVES[0])

/* every vertex, single triangles: the brute-force bound, up to the
 * outward rounding of the single-precision boxes (which only lowers it) */
static void
test_brute(const synth_shape *A, const synth_shape *B, const char *what)
{
    const int ns[] = {3, 8, 12};
    for (int t = 0; t < 3; t++) {
        int n = ns[t];
        sl2_fold *fa = fold(A->emb, n), *fb = fold(B->emb, n);
        double want = fmax(brute_directed(A->emb, B->emb, n), brute_directed(B->emb, A->emb, n));
        double got = sl2_fold_bound(fa, fb, -1, 1, INFINITY);
        tap_ok(got <= want && got >= want * (1 - 1e-6) && want > 0,
               "%s, n=%d: every-vertex bound %.12g equals the brute-force folded box bound %.12g "
               "(to the "
               "float boxes' outward rounding)",
               what, n, got, want);
        double sym = sl2_fold_bound(fb, fa, -1, 1, INFINITY);
        tap_ok(sym == got, "%s, n=%d: symmetric (%.17g, %.17g)", what, n, got, sym);
        sl2_fold_destroy(fa);
        sl2_fold_destroy(fb);
    }
}

/* no level of the bound exceeds the exhaustive d_n; group boxes only lower it */
static void
test_valid(const synth_shape *A, const synth_shape *B, const char *what)
{
    const int ns[] = {2, 4, 8, 10};
    for (int t = 0; t < 4; t++) {
        int n = ns[t];
        double d = exhaustive(A->emb, B->emb, n);
        sl2_fold *fa = fold(A->emb, n), *fb = fold(B->emb, n);
        int bad = 0, nonmono = 0, zero = 0;
        double worst = 0, best = 0;
        for (int i = 0; i < NDEPTHS; i++) {
            double prev = INFINITY;
            for (int j = 0; j < NLEAVES; j++) {
                double lb = sl2_fold_bound(fa, fb, DEPTHS[i], LEAVES[j], INFINITY);
                bad += !(lb <= d);
                nonmono += !(lb <= prev);
                prev = lb;
                worst = fmax(worst, lb / d);
                if (DEPTHS[i] < 0 && LEAVES[j] == 1) {
                    best = lb;
                    zero += !(lb > 0);
                }
            }
        }
        tap_ok(bad == 0 && nonmono == 0 && zero == 0,
               "%s, n=%d: %d bounds (depths x leaves) all <= exhaustive d_n = %.6g (largest ratio "
               "%.3f; "
               "every-vertex bound %.6g), larger groups never raise it",
               what, n, NDEPTHS * NLEAVES, d, worst, best);
        sl2_fold_destroy(fa);
        sl2_fold_destroy(fb);
    }
}

/* flipping eigenfunctions of either surface changes no bit; a surface is
 * at bound 0 from itself; the cutoff stops early only above it */
static void
test_invariance(const synth_shape *A, const synth_shape *B)
{
    int n = 10;
    size_t count = sl2_eigen_count(B->eig), nv = B->nv;
    double *phi = malloc(count * nv * sizeof *phi);
    memcpy(phi, B->phi, count * nv * sizeof *phi);
    for (size_t k = 1; k < count; k += 3) {
        for (size_t v = 0; v < nv; v++) {
            phi[k * nv + v] = -phi[k * nv + v];
        }
    }
    synth_shape F;
    synth_mesh raw = B->raw; /* the same mesh as B (a copy: F owns it) */
    raw.xyz = malloc(3 * raw.nv * sizeof *raw.xyz);
    raw.tri = malloc(3 * raw.nf * sizeof *raw.tri);
    memcpy(raw.xyz, B->raw.xyz, 3 * raw.nv * sizeof *raw.xyz);
    memcpy(raw.tri, B->raw.tri, 3 * raw.nf * sizeof *raw.tri);
    tap_ok(synth_shape_make(&F, raw, count, 12, B->lambda, phi) == 0,
           "B with eigenfunctions 1, 4, 7, 10 negated");
    sl2_fold *fa = fold(A->emb, n), *fb = fold(B->emb, n), *ff = fold(F.emb, n);
    int diff = 0;
    for (int i = 0; i < NDEPTHS; i++) {
        for (int j = 0; j < NLEAVES; j++) {
            diff += sl2_fold_bound(fa, fb, DEPTHS[i], LEAVES[j], INFINITY) !=
                    sl2_fold_bound(fa, ff, DEPTHS[i], LEAVES[j], INFINITY);
        }
    }
    tap_ok(diff == 0, "sign flips of eigenfunctions change no bit of any level (%d differ)", diff);
    /* d_n(A, A) = 0: a cluster's centre is off the folded surface, so this
     * needs each cluster's spread E subtracted */
    int self = 0;
    for (int i = 0; i < NDEPTHS; i++) {
        for (int j = 0; j < NLEAVES; j++) {
            self += sl2_fold_bound(fa, fa, DEPTHS[i], LEAVES[j], INFINITY) != 0;
            self += sl2_fold_bound(fb, ff, DEPTHS[i], LEAVES[j], INFINITY) != 0;
        }
    }
    tap_ok(self == 0,
           "at every level a surface is at bound 0 from itself and from its sign-flipped copy (%d "
           "not)",
           self);

    double full = sl2_fold_bound(fa, fb, -1, 1, INFINITY);
    double low = sl2_fold_bound(fa, fb, -1, 1, 0.5 * full);
    double high = sl2_fold_bound(fa, fb, -1, 1, 2 * full);
    double at = sl2_fold_bound(fa, fb, -1, 1, full * (1 - 1e-9));
    tap_ok(low > 0.5 * full && low <= full,
           "cutoff below the bound: stops with a value above it (%.9g > %.9g)", low, 0.5 * full);
    tap_ok(high == full && at > full * (1 - 1e-9),
           "cutoff above the bound: the bound itself (%.17g, %.17g)", high, full);
    sl2_fold_destroy(fa);
    sl2_fold_destroy(fb);
    sl2_fold_destroy(ff);
    synth_shape_free(&F);
    free(phi);
}

static void
test_errors(const synth_shape *A, const synth_shape *B)
{
    sl2_error err;
    sl2_error_clear(&err);
    sl2_fold *f = (sl2_fold *)1;
    sl2_status s = sl2_fold_build(A->emb, 13, &f, &err);
    tap_ok(s == SL2_EINVAL && f == NULL,
           "a fold of 13 dimensions from a 12-dimensional embedding is refused");
    tap_str(err.message, "fold dimension 13 is outside 1..12 (the embedding's dimension)",
            "its message");
    sl2_fold *a = fold(A->emb, 6), *b = fold(B->emb, 7);
    tap_ok(sl2_fold_bound(a, b, -1, 1, INFINITY) == 0 &&
               sl2_fold_bound(a, NULL, 3, 1, INFINITY) == 0,
           "folds of different dimensions (or none) bound nothing: 0");
    tap_ok(sl2_fold_dim(a) == 6 && sl2_fold_bytes(a) > 0 && sl2_fold_bytes(NULL) == 0,
           "dim and bytes");
    sl2_fold_destroy(a);
    sl2_fold_destroy(b);
    sl2_fold_destroy(NULL);
}

/* the smallest surfaces: one triangle, two triangles; every level of the
 * tree and the clusters degenerates to a leaf or a single vertex */
static void
test_tiny(void)
{
    const double p1[] = {0.5, -0.2, 0.3, 0.4, -0.6, 0.1}; /* 3 vertices, dim 2 */
    const int32_t f1[] = {0, 1, 2};
    const double p2[] = {1.0, 0.5, 1.2, 0.7, 0.9, 1.1, 1.4, 0.8}; /* 4 vertices, dim 2 */
    const int32_t f2[] = {0, 1, 2, 1, 3, 2};
    sl2_error err;
    sl2_error_clear(&err);
    sl2_embed *a = NULL, *b = NULL;
    bool made = sl2_embed_from_arrays(3, 2, p1, 1, f1, NULL, &a, &err) == SL2_OK &&
                sl2_embed_from_arrays(4, 2, p2, 2, f2, NULL, &b, &err) == SL2_OK;
    tap_ok(made, "tiny embeddings (%s)", made ? "ok" : err.message);
    if (!made) {
        sl2_embed_destroy(a);
        return;
    }
    sl2_fold *fa = fold(a, 2), *fb = fold(b, 2);
    double want = fmax(brute_directed(a, b, 2), brute_directed(b, a, 2));
    int bad = 0;
    for (int i = 0; i < NDEPTHS; i++) {
        for (int j = 0; j < NLEAVES; j++) {
            double lb = sl2_fold_bound(fa, fb, DEPTHS[i], LEAVES[j], INFINITY);
            bad += !(lb >= 0 && lb <= want) ||
                   sl2_fold_bound(fa, fa, DEPTHS[i], LEAVES[j], INFINITY) != 0;
        }
    }
    double every = sl2_fold_bound(fa, fb, -1, 1, INFINITY);
    tap_ok(bad == 0 && every <= want && every >= want * (1 - 1e-6) && want > 0,
           "one and two triangles: every level in [0, brute force %.9g], every vertex %.9g, 0 from "
           "itself",
           want, every);
    sl2_fold_destroy(fa);
    sl2_fold_destroy(fb);
    sl2_embed_destroy(a);
    sl2_embed_destroy(b);
}

int
main(void)
{
    synth_shape A, B, C;
    synth_seed(5);
    tap_ok(synth_shape_make(&A, synth_torus(18, 12, 0.15), 13, 12, NULL, NULL) == 0, "shape A");
    tap_ok(synth_shape_make(&B, synth_torus(17, 13, 0.2), 13, 12, NULL, NULL) == 0, "shape B");
    tap_ok(synth_shape_make(&C, synth_torus(24, 6, 0.5), 13, 12, NULL, NULL) == 0, "shape C");
    test_brute(&A, &B, "A/B");
    test_brute(&A, &C, "A/C");
    test_valid(&A, &B, "A/B");
    test_valid(&A, &C, "A/C");
    test_valid(&C, &B, "C/B");
    test_invariance(&A, &B);
    test_errors(&A, &B);
    test_tiny();
    synth_shape_free(&A);
    synth_shape_free(&B);
    synth_shape_free(&C);
    return tap_done();
}
