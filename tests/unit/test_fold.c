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

#include <zlib.h>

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
    sl2_error_clear(&err);
    tap_ok(sl2_fold_build(A->emb, 6, NULL, &err) == SL2_EINVAL, "a NULL output pointer is EINVAL, not a crash");
    sl2_error_clear(&err);
    f = (sl2_fold *)1;
    tap_ok(sl2_fold_build(NULL, 6, &f, &err) == SL2_EINVAL && f == NULL, "so is a NULL embedding");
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

static sl2_fold *
unpacked(const void *data, size_t size)
{
    sl2_error err;
    sl2_error_clear(&err);
    sl2_fold *f = NULL;
    if (sl2_fold_unpack(data, size, &f, &err) != SL2_OK) {
        tap_diag("sl2_fold_unpack: %s", err.message);
    }
    return f;
}

/* A packed fold answers the levels it keeps with the full fold's bits, on
 * either side of the bound; deeper and finer levels stay valid; packing it
 * again gives the same bytes. */
static void
test_pack(const synth_shape *A, const synth_shape *B, const char *what)
{
    static const struct {
        int depth, leaf;
    } packs[] = {{6, 32}, {8, 8}, {2, 4}, {0, 1}};
    int n = 8;
    double d = exhaustive(A->emb, B->emb, n);
    sl2_fold *fa = fold(A->emb, n), *fb = fold(B->emb, n);
    for (size_t p = 0; p < sizeof packs / sizeof packs[0]; p++) {
        int pd = packs[p].depth, pl = packs[p].leaf;
        void *blob = NULL, *again = NULL;
        size_t size = 0, size2 = 0;
        sl2_error err;
        sl2_error_clear(&err);
        bool ok = sl2_fold_pack(fb, pd, pl, &blob, &size, &err) == SL2_OK;
        sl2_fold *pb = ok ? unpacked(blob, size) : NULL;
        tap_ok(pb != NULL, "%s: fold packed at depth %d, leaf %d (%zu of %zu bytes) and unpacked", what,
               pd, pl, size, sl2_fold_bytes(fb));
        if (!pb) {
            free(blob);
            continue;
        }
        int same = 0, kept = 0, bad = 0;
        for (int i = 0; i < NDEPTHS; i++) {
            for (int j = 0; j < NLEAVES; j++) {
                double full = sl2_fold_bound(fa, fb, DEPTHS[i], LEAVES[j], INFINITY);
                double x = sl2_fold_bound(fa, pb, DEPTHS[i], LEAVES[j], INFINITY);
                double y = sl2_fold_bound(pb, fa, DEPTHS[i], LEAVES[j], INFINITY);
                double z = sl2_fold_bound(pb, pb, DEPTHS[i], LEAVES[j], INFINITY);
                if (DEPTHS[i] >= 0 && DEPTHS[i] <= pd && LEAVES[j] >= pl) {
                    kept++;
                    same += x == full && y == full;
                } else {
                    bad += !(x >= 0 && x <= d && y >= 0 && y <= d);
                }
                bad += z != 0;
            }
        }
        tap_ok(kept > 0 && same == kept && bad == 0,
               "%s, packed at %d/%d: the %d levels it keeps give the full fold's bits on either side "
               "(%d do), the others stay in [0, exhaustive d_n = %.6g] (%d not), 0 from itself",
               what, pd, pl, kept, same, d, bad);
        sl2_error_clear(&err);
        tap_ok(sl2_fold_pack(pb, pd, pl, &again, &size2, &err) == SL2_OK && size2 == size &&
                   memcmp(again, blob, size) == 0,
               "%s, packed at %d/%d: packing the unpacked fold again gives the same %zu bytes", what, pd,
               pl, size);
        sl2_fold_destroy(pb);
        free(blob);
        free(again);
    }
    sl2_fold_destroy(fa);
    sl2_fold_destroy(fb);
}

/* the blob's CRC-32 field, recomputed (as sl2_fold_pack writes it), so
 * that the checks behind it are reached */
static void
reseal(unsigned char *c, size_t size)
{
    uLong crc = crc32(0L, Z_NULL, 0);
    crc = crc32(crc, c, 56);
    crc = crc32(crc, c + 60, (uInt)(size - 60));
    for (int i = 0; i < 4; i++) {
        c[56 + i] = (unsigned char)(crc >> (8 * i));
    }
}

/* a damaged blob is an error that names the defect, never a crash or a
 * fold with out-of-range data: every byte of a small blob flipped in turn */
static void
test_pack_errors(const synth_shape *A)
{
    sl2_fold *fa = fold(A->emb, 4);
    void *blob = NULL;
    size_t size = 0;
    sl2_error err;
    sl2_error_clear(&err);
    sl2_fold_pack(fa, 3, 8, &blob, &size, &err);
    unsigned char *b = blob, *c = malloc(size);
    sl2_fold *f = (sl2_fold *)1;

    void *x = (void *)1, *y = NULL, *z = NULL;
    size_t xs = 1, ys = 0, zs = 0;
    sl2_error_clear(&err);
    tap_ok(sl2_fold_pack(fa, -1, 8, &x, &xs, &err) == SL2_EINVAL && x == NULL && xs == 0,
           "packing at depth -1 is refused");
    tap_str(err.message, "sl2_fold_pack: no fold, or depth -1 < 0 or leaf 8 < 1", "its message");
    sl2_error_clear(&err);
    tap_ok(sl2_fold_pack(fa, 2147483647, 8, &y, &ys, &err) == SL2_OK &&
               sl2_fold_pack(fa, SL2_FOLD_MAX_DEPTH, 8, &z, &zs, &err) == SL2_OK && ys == zs &&
               memcmp(y, z, ys) == 0,
           "a depth past the deepest kept level packs every cluster level, as the deepest does");
    free(y);
    free(z);

    sl2_error_clear(&err);
    tap_ok(sl2_fold_unpack(b, size - 1, &f, &err) == SL2_EFORMAT && f == NULL, "a truncated blob is refused");
    char want[160];
    snprintf(want, sizeof want, "packed fold of %zu bytes; its header describes %zu", size - 1, size);
    tap_str(err.message, want, "its message");

    memcpy(c, b, size);
    c[0] = 'X';
    sl2_error_clear(&err);
    tap_ok(sl2_fold_unpack(c, size, &f, &err) == SL2_EFORMAT, "a foreign blob is refused");
    snprintf(want, sizeof want, "not a packed fold (%zu bytes, no SL2FOLD header)", size);
    tap_str(err.message, want, "its message");

    memcpy(c, b, size);
    c[8] = 9;
    sl2_error_clear(&err);
    tap_ok(sl2_fold_unpack(c, size, &f, &err) == SL2_EFORMAT, "another version is refused");
    tap_str(err.message, "packed fold of version 9; this build reads version 1 (fold the embedding again)",
            "its message");

    /* the first node's right child (after the header, offsets, clusters and boxes) */
    size_t depths = 4, clusters = 15, dim = 4, nodes = (size - 64 - 8 * (depths + 1) - 8 * clusters * (dim + 2)) /
                                                       (4 * (2 * dim + 2));
    size_t right0 = 64 + 8 * (depths + 1) + 8 * clusters * (dim + 2) + 4 * nodes * 2 * dim;
    memcpy(c, b, size);
    c[right0] ^= 1;
    reseal(c, size);
    sl2_error_clear(&err);
    tap_ok(sl2_fold_unpack(c, size, &f, &err) == SL2_EFORMAT, "a tree with a wrong child index is refused");
    tap_str(err.message, "packed fold damaged: tree node 0 is inconsistent", "its message");

    memcpy(c, b, size);
    memset(c + 64 + 8 * (depths + 1) + 8 * dim, 0xff, 8); /* cluster 1's first coordinate: NaN */
    reseal(c, size);
    sl2_error_clear(&err);
    tap_ok(sl2_fold_unpack(c, size, &f, &err) == SL2_EFORMAT, "a NaN cluster centre is refused");
    tap_str(err.message, "packed fold damaged: cluster 1 is inconsistent", "its message");

    memcpy(c, b, size);
    c[size / 2] ^= 0x10;
    sl2_error_clear(&err);
    tap_ok(sl2_fold_unpack(c, size, &f, &err) == SL2_EFORMAT, "a flipped bit is refused");
    tap_ok(strncmp(err.message, "packed fold damaged: checksum ", 30) == 0 &&
               strstr(err.message, "(fold the embedding again)") != NULL,
           "its message names the checksum (%s)", err.message);

    int crashed = 0, accepted = 0;
    for (size_t i = 0; i < size; i++) {
        memcpy(c, b, size);
        c[i] ^= 0xa5;
        sl2_fold *g = NULL;
        sl2_error_clear(&err);
        if (sl2_fold_unpack(c, size, &g, &err) == SL2_OK) {
            accepted++;
            double lb = sl2_fold_bound(fa, g, 6, 1, INFINITY) + sl2_fold_bound(g, fa, -1, 1, INFINITY);
            crashed += !(lb >= 0) || isnan(lb);
            sl2_fold_destroy(g);
        } else {
            crashed += err.code != SL2_EFORMAT || g != NULL;
        }
    }
    tap_ok(crashed == 0 && accepted == 0, "each of the %zu bytes flipped: refused with SL2_EFORMAT (%d "
           "accepted)", size, accepted);
    /* behind the checksum: every byte flipped and resealed; what passes the
     * structure checks differs in values only */
    crashed = 0;
    accepted = 0;
    for (size_t i = 0; i < size; i++) {
        if (i >= 56 && i < 60) {
            continue;
        }
        memcpy(c, b, size);
        c[i] ^= 0xa5;
        reseal(c, size);
        sl2_fold *g = NULL;
        sl2_error_clear(&err);
        if (sl2_fold_unpack(c, size, &g, &err) == SL2_OK) {
            accepted++;
            double lb = sl2_fold_bound(fa, g, 6, 1, INFINITY) + sl2_fold_bound(g, fa, -1, 1, INFINITY);
            crashed += !(lb >= 0);
            sl2_fold_destroy(g);
        } else {
            crashed += err.code != SL2_EFORMAT || g != NULL;
        }
    }
    tap_ok(crashed == 0, "each byte flipped behind a valid checksum: refused with SL2_EFORMAT, or (%d, "
           "values only) a fold whose bounds are numbers >= 0", accepted);
    (void)clusters;
    free(c);
    free(blob);
    sl2_fold_destroy(fa);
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
    test_pack(&A, &B, "A/B");
    test_pack(&C, &A, "C/A");
    test_pack_errors(&A);
    test_tiny();
    synth_shape_free(&A);
    synth_shape_free(&B);
    synth_shape_free(&C);
    return tap_done();
}
