/* Stage 2, the eigen-solver, against independent truth: the unit sphere's
 * l(l+1) spectrum (x 4 pi for unit area) with multiplicity 2l+1, the Neumann
 * rectangle pi^2 (m^2/a^2 + n^2/b^2) (x area), dense LAPACK dsygv on small
 * meshes; invariance under rigid motion, scaling and vertex re-ordering;
 * B-orthonormality, determinism, completeness of clusters, error paths. */
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <lapacke.h>

#include "sl2/sl2.h"
#include "sl2/alloc_test.h"
#include "../../core/src/eigen_int.h"
#include "meshgen.h"
#include "tap.h"

/* ---------------------------------------------------------------- helpers */

static sl2_operator *
build_op(const tmesh *t, bool lumped)
{
    sl2_mesh *m = tmesh_build(t);
    sl2_operator_opts oo;
    sl2_operator_opts_init(&oo);
    oo.lumped_mass = lumped;
    sl2_operator *op = NULL;
    sl2_error err;
    sl2_error_clear(&err);
    if (sl2_operator_build(m, &oo, &op, &err) != SL2_OK) {
        tap_ok(0, "operator: %s", err.message);
        exit(tap_done());
    }
    sl2_mesh_destroy(m);
    return op;
}

static sl2_eigen *
solve_k(const sl2_operator *op, int k, const char *what)
{
    sl2_eigen_opts o;
    sl2_eigen_opts_init(&o);
    o.k = k;
    sl2_eigen *e = NULL;
    sl2_error err;
    sl2_error_clear(&err);
    sl2_status s = sl2_eigen_solve(op, &o, &e, &err);
    if (!tap_ok(s == SL2_OK, "%s: solve k=%d (%s)", what, k, err.message)) {
        exit(tap_done());
    }
    return e;
}

/* All eigenvalues of the pencil (A, B) by dense LAPACK dsygv. */
static double *
dense_eigenvalues(const sl2_operator *op)
{
    size_t n = sl2_operator_size(op);
    double *M[2];
    for (int w = 0; w < 2; w++) {
        M[w] = calloc(n * n, sizeof(double));
        const int64_t *p, *ri;
        const double *x;
        sl2_operator_matrix(op, w ? SL2_MASS : SL2_STIFFNESS, &p, &ri, &x);
        for (size_t j = 0; j < n; j++) {
            for (int64_t q = p[j]; q < p[j + 1]; q++) {
                M[w][j * n + (size_t)ri[q]] = x[q];
            }
        }
    }
    double *lam = malloc(n * sizeof(double));
    lapack_int info = LAPACKE_dsygv(LAPACK_COL_MAJOR, 1, 'N', 'U', (lapack_int)n, M[0],
                                    (lapack_int)n, M[1], (lapack_int)n, lam);
    tap_ok(info == 0, "dense dsygv (n=%zu) info %d", n, (int)info);
    free(M[0]);
    free(M[1]);
    return lam;
}

static double
dotp(size_t n, const double *a, const double *b)
{
    double s = 0.0;
    for (size_t i = 0; i < n; i++) {
        s += a[i] * b[i];
    }
    return s;
}

/* Generic contract checks on any result. */
static void
check_contract(const sl2_operator *op, const sl2_eigen *e, int k, const char *what)
{
    size_t n = sl2_eigen_size(e), c = sl2_eigen_count(e);
    const double *lam = sl2_eigen_values(e), *phi = sl2_eigen_vectors(e);
    tap_ok(n == sl2_operator_size(op), "%s: size", what);
    tap_ok(c >= (size_t)k + 1, "%s: count %zu >= k+1 = %d", what, c, k + 1);
    bool asc = true;
    for (size_t i = 1; i < c; i++) {
        asc = asc && lam[i] >= lam[i - 1];
    }
    tap_ok(asc, "%s: eigenvalues ascending", what);
    /* lambda_0 = 0 (constant eigenvector), relative to lambda_1. */
    tap_ok(fabs(lam[0]) <= 1e-10 * lam[1], "%s: lambda_0 = %.3g ~ 0", what, lam[0]);
    /* Phi' B Phi = I. */
    double *bx = malloc(n * sizeof(double));
    double dev = 0.0;
    for (size_t j = 0; j < c; j++) {
        sl2_operator_apply(op, SL2_MASS, phi + j * n, bx);
        for (size_t i = 0; i < c; i++) {
            double g = dotp(n, phi + i * n, bx);
            dev = fmax(dev, fabs(g - (i == j ? 1.0 : 0.0)));
        }
    }
    tap_ok(dev <= 1e-10, "%s: Phi' B Phi = I (max deviation %.3g)", what, dev);
    /* Residuals: reported ones match a recomputation and are small. */
    double *ax = malloc(n * sizeof(double));
    double worst = 0.0, rdiff = 0.0;
    for (size_t j = 0; j < c; j++) {
        sl2_operator_apply(op, SL2_MASS, phi + j * n, bx);
        sl2_operator_apply(op, SL2_STIFFNESS, phi + j * n, ax);
        double r2 = 0.0, b2 = 0.0;
        for (size_t i = 0; i < n; i++) {
            double r = ax[i] - lam[j] * bx[i];
            r2 += r * r;
            b2 += bx[i] * bx[i];
        }
        double r = sqrt(r2 / b2);
        worst = fmax(worst, r);
        rdiff = fmax(rdiff, fabs(r - sl2_eigen_residuals(e)[j]));
    }
    /* ||A x - lambda B x|| / ||B x|| is in units of lambda; ARPACK's tol 1e-12
     * on the inverted spectrum gives ~1e-9 for lambda ~ 1e3. */
    tap_ok(worst <= 1e-7 * fmax(1.0, lam[c - 1]) && rdiff <= 1e-9 * fmax(1.0, worst),
           "%s: residuals %.3g (max reported %.3g)", what, worst, sl2_eigen_max_residual(e));
    /* Sign convention: the entry of largest magnitude is positive. */
    bool sign = true;
    for (size_t j = 0; j < c; j++) {
        const double *x = phi + j * n;
        size_t im = 0;
        for (size_t i = 1; i < n; i++) {
            if (fabs(x[i]) > fabs(x[im])) {
                im = i;
            }
        }
        sign = sign && x[im] > 0.0;
    }
    tap_ok(sign, "%s: each eigenvector's largest entry is positive", what);
    /* Completeness certificate. */
    int64_t ic = sl2_eigen_inertia_count(e);
    double tau = sl2_eigen_inertia_tau(e);
    tap_ok(ic == (int64_t)c && tau > lam[c - 1], "%s: inertia certifies %lld eigenvalues below tau %.6g (count %zu)",
           what, (long long)ic, tau, c);
    sl2_eigen_timings tm;
    sl2_eigen_timings_get(e, &tm);
    tap_ok(tm.factor_s >= 0 && tm.arpack_s > 0 && tm.verify_s >= 0 &&
           tm.total_s >= tm.arpack_s && sl2_eigen_solves(e) > 0 && sl2_eigen_sigma(e) == -0.01,
           "%s: timings and counters filled (total %.3f s, %d solves)", what, tm.total_s, sl2_eigen_solves(e));
    free(bx);
    free(ax);
}

/* --------------------------------------------------------- analytic tests */

static void
test_sphere_convergence(void)
{
    const char *files[] = {"analytic/icosphere_1280faces.off", "analytic/icosphere_5120faces.off",
                           "analytic/icosphere_20480faces.off"};
    double err_prev[4] = {0, 0, 0, 0};
    for (int lev = 0; lev < 3; lev++) {
        tmesh t = tmesh_read_off(tap_data(files[lev]));
        sl2_operator *op = build_op(&t, false);
        sl2_eigen *e = solve_k(op, 15, files[lev]);
        if (lev == 0) {
            check_contract(op, e, 15, files[lev]);
        }
        const double *lam = sl2_eigen_values(e);
        size_t c = sl2_eigen_count(e);
        tap_ok(c >= 16, "%s: 16 pairs (l = 0..3)", files[lev]);
        for (int l = 1; l <= 3; l++) {
            double want = l * (l + 1) * 4.0 * M_PI;
            double err = 0.0;
            for (int i = l * l; i < (l + 1) * (l + 1); i++) {
                err = fmax(err, fabs(lam[i] - want) / want);
            }
            /* multiplicity: exactly 2l+1 computed eigenvalues near l(l+1) 4 pi */
            int mult = 0;
            for (size_t i = 0; i < c; i++) {
                mult += fabs(lam[i] - want) <= 0.1 * want;
            }
            tap_ok(mult == 2 * l + 1, "%s: l=%d has multiplicity %d (want %d)", files[lev], l, mult, 2 * l + 1);
            if (lev == 2) {
                tap_ok(err < 2e-3, "%s: l=%d relative error %.3g < 2e-3", files[lev], l, err);
            }
            if (lev > 0) {
                /* P1 FEM: O(h^2), so each halving of h divides the error by ~4. */
                tap_ok(err < err_prev[l] / 3.0, "%s: l=%d error %.3g < previous %.3g / 3", files[lev], l, err, err_prev[l]);
            }
            err_prev[l] = err;
        }
        sl2_eigen_destroy(e);
        sl2_operator_destroy(op);
        tmesh_free(&t);
    }
}

static int
cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static void
test_rectangle(void)
{
    const double a = 2.0, b = 1.0;
    double ref[21 * 11];
    size_t nr = 0;
    for (int p = 0; p <= 20; p++) {
        for (int q = 0; q <= 10; q++) {
            ref[nr++] = M_PI * M_PI * (p * p / (a * a) + q * q / (b * b)) * (a * b);
        }
    }
    qsort(ref, nr, sizeof(double), cmp_double);
    double prev = 0.0;
    for (int lev = 0; lev < 3; lev++) {
        int nx = 16 << lev, ny = 8 << lev;
        tmesh t = tmesh_rectangle(a, b, nx, ny);
        sl2_operator *op = build_op(&t, false);
        char name[64];
        snprintf(name, sizeof(name), "rectangle %dx%d", nx, ny);
        sl2_eigen *e = solve_k(op, 8, name);
        if (lev == 1) {
            check_contract(op, e, 8, name);
        }
        const double *lam = sl2_eigen_values(e);
        double err = 0.0;
        for (int i = 1; i <= 8; i++) {
            err = fmax(err, fabs(lam[i] - ref[i]) / ref[i]);
        }
        tap_diag("%s: lambda_1..8 max relative error %.3g", name, err);
        if (lev > 0) {
            tap_ok(err < prev / 3.0, "%s: Neumann error %.3g < previous %.3g / 3", name, err, prev);
        }
        if (lev == 2) {
            tap_ok(err < 5e-3, "%s: Neumann eigenvalues within %.3g of pi^2 (m^2/a^2 + n^2/b^2) area", name, err);
        }
        prev = err;
        sl2_eigen_destroy(e);
        sl2_operator_destroy(op);
        tmesh_free(&t);
    }
}

/* ------------------------------------------------------------ dense truth */

static void
test_dense(void)
{
    const char *files[] = {"analytic/icosphere_320faces.off", "analytic/lapy_torus.off",
                           "classic/hemisphere.off"};
    for (size_t f = 0; f < 3; f++) {
        for (int lumped = 0; lumped < 2; lumped++) {
            tmesh t = tmesh_read_off(tap_data(files[f]));
            sl2_operator *op = build_op(&t, lumped);
            char name[96];
            snprintf(name, sizeof(name), "%s%s", files[f], lumped ? " (lumped)" : "");
            sl2_eigen *e = solve_k(op, 30, name);
            check_contract(op, e, 30, name);
            tap_ok(sl2_eigen_lumped(e) == (lumped != 0), "%s: sl2_eigen_lumped says the mass matrix", name);
            double *ref = dense_eigenvalues(op);
            const double *lam = sl2_eigen_values(e);
            size_t c = sl2_eigen_count(e), n = t.nv;
            double worst = 0.0;
            for (size_t i = 0; i < c; i++) {
                worst = fmax(worst, fabs(lam[i] - ref[i]) / fmax(ref[i], ref[1]));
            }
            tap_ok(worst <= 1e-9, "%s: %zu eigenvalues agree with dense dsygv (max rel %.3g)", name, c, worst);
            /* exactly the ones below tau, and no cluster was cut */
            size_t below = 0;
            for (size_t i = 0; i < n; i++) {
                below += ref[i] < sl2_eigen_inertia_tau(e);
            }
            tap_ok(below == c, "%s: dense count below tau %zu = count %zu", name, below, c);
            tap_ok(c < n && (ref[c] - ref[c - 1]) > 1e-6 * ref[c], "%s: next eigenvalue %.10g is outside the last cluster (%.10g)", name, ref[c], ref[c - 1]);
            free(ref);
            sl2_eigen_destroy(e);
            sl2_operator_destroy(op);
            tmesh_free(&t);
        }
    }
}

/* ------------------------------------------------------------- invariance */

static void
test_invariance(void)
{
    tmesh t = tmesh_read_off(tap_data("conte69_5k/lh.midthickness.off"));
    sl2_operator *op = build_op(&t, false);
    sl2_eigen *e0 = solve_k(op, 20, "conte69 5k");
    check_contract(op, e0, 20, "conte69 5k");
    const double *l0 = sl2_eigen_values(e0);
    size_t c0 = sl2_eigen_count(e0);

    double ca = cos(0.7), sa = sin(0.7), cb = cos(-1.3), sb = sin(-1.3);
    /* R = Rz(0.7) Rx(-1.3) */
    double R[9] = {ca, -sa * cb, sa * sb, sa, ca * cb, -ca * sb, 0.0, sb, cb};
    const char *names[4] = {"rotated", "translated", "scaled x3.7", "vertices permuted"};
    for (int kind = 0; kind < 4; kind++) {
        tmesh u;
        u.nv = t.nv;
        u.nf = t.nf;
        u.xyz = malloc(3 * t.nv * sizeof(double));
        u.tri = malloc(3 * t.nf * sizeof(int64_t));
        memcpy(u.xyz, t.xyz, 3 * t.nv * sizeof(double));
        memcpy(u.tri, t.tri, 3 * t.nf * sizeof(int64_t));
        if (kind == 0) {
            for (size_t i = 0; i < t.nv; i++) {
                for (int r = 0; r < 3; r++) {
                    u.xyz[3 * i + r] = R[3 * r] * t.xyz[3 * i] + R[3 * r + 1] * t.xyz[3 * i + 1] +
                                       R[3 * r + 2] * t.xyz[3 * i + 2];
                }
            }
        } else if (kind == 1) {
            for (size_t i = 0; i < t.nv; i++) {
                u.xyz[3 * i] += 120.0;
                u.xyz[3 * i + 1] -= 45.5;
                u.xyz[3 * i + 2] += 7.25;
            }
        } else if (kind == 2) {
            for (size_t i = 0; i < 3 * t.nv; i++) {
                u.xyz[i] *= 3.7;
            }
        } else {
            /* random permutation (Fisher-Yates with a fixed LCG) */
            size_t *perm = malloc(t.nv * sizeof(size_t));
            for (size_t i = 0; i < t.nv; i++) {
                perm[i] = i;
            }
            uint64_t st = 12345;
            for (size_t i = t.nv - 1; i > 0; i--) {
                st = st * 6364136223846793005ull + 1442695040888963407ull;
                size_t j = (size_t)((st >> 33) % (i + 1));
                size_t tmp = perm[i];
                perm[i] = perm[j];
                perm[j] = tmp;
            }
            for (size_t i = 0; i < t.nv; i++) {
                memcpy(u.xyz + 3 * perm[i], t.xyz + 3 * i, 3 * sizeof(double));
            }
            for (size_t i = 0; i < 3 * t.nf; i++) {
                u.tri[i] = (int64_t)perm[t.tri[i]];
            }
            free(perm);
        }
        sl2_operator *op2 = build_op(&u, false);
        sl2_eigen *e = solve_k(op2, 20, names[kind]);
        const double *l = sl2_eigen_values(e);
        double worst = 0.0;
        bool same_count = sl2_eigen_count(e) == c0;
        for (size_t i = 1; i < c0 && same_count; i++) {
            worst = fmax(worst, fabs(l[i] - l0[i]) / l0[i]);
        }
        tap_ok(same_count && worst <= 1e-9 && fabs(l[0]) <= 1e-10 * l[1],
               "%s: eigenvalues unchanged (max relative change %.3g)", names[kind], worst);
        if (kind == 2) {
            tap_near(sl2_operator_scale(op2), sl2_operator_scale(op) / 3.7, 1e-12 * sl2_operator_scale(op),
                     "scaled: operator scale divides by 3.7");
        }
        sl2_eigen_destroy(e);
        sl2_operator_destroy(op2);
        tmesh_free(&u);
    }
    sl2_eigen_destroy(e0);
    sl2_operator_destroy(op);
    tmesh_free(&t);
}

/* -------------------------------------------- determinism, completeness */

static void
test_determinism(void)
{
    tmesh t = tmesh_read_off(tap_data("analytic/icosphere_5120faces.off"));
    sl2_operator *op = build_op(&t, false);
    sl2_operator *op2 = build_op(&t, false);
    sl2_eigen *a = solve_k(op, 12, "determinism 1");
    sl2_eigen *b = solve_k(op, 12, "determinism 2");
    sl2_eigen *c = solve_k(op2, 12, "determinism 3 (rebuilt operator)");
    size_t n = sl2_eigen_size(a), ca = sl2_eigen_count(a);
    bool same = sl2_eigen_count(b) == ca && sl2_eigen_count(c) == ca &&
                memcmp(sl2_eigen_values(a), sl2_eigen_values(b), ca * sizeof(double)) == 0 &&
                memcmp(sl2_eigen_vectors(a), sl2_eigen_vectors(b), n * ca * sizeof(double)) == 0 &&
                memcmp(sl2_eigen_values(a), sl2_eigen_values(c), ca * sizeof(double)) == 0 &&
                memcmp(sl2_eigen_vectors(a), sl2_eigen_vectors(c), n * ca * sizeof(double)) == 0;
    tap_ok(same, "three solves give identical bits (%zu pairs)", ca);
    sl2_eigen_destroy(a);
    sl2_eigen_destroy(b);
    sl2_eigen_destroy(c);
    sl2_operator_destroy(op);
    sl2_operator_destroy(op2);
    tmesh_free(&t);
}

static void
test_completeness(void)
{
    /* Double-precision icosphere: the l = 1 (3) and l = 2 (5) clusters are
     * exactly degenerate by icosahedral symmetry. */
    tmesh t = tmesh_icosphere(3);
    sl2_operator *op = build_op(&t, false);
    sl2_eigen *big = solve_k(op, 24, "icosphere(3) k=24");
    check_contract(op, big, 24, "icosphere(3) k=24");
    const double *L = sl2_eigen_values(big);
    size_t cb = sl2_eigen_count(big);
    double spread = (L[8] - L[4]) / L[8];
    tap_ok(spread < 1e-10, "icosphere(3): the l=2 cluster is degenerate (spread %.3g)", spread);
    int ks[] = {1, 3, 4, 5, 9, 12};
    size_t want_fixed[] = {4, 4, 9, 9, 0, 0};
    for (size_t q = 0; q < sizeof(ks) / sizeof(ks[0]); q++) {
        char name[48];
        snprintf(name, sizeof(name), "icosphere(3) k=%d", ks[q]);
        sl2_eigen *e = solve_k(op, ks[q], name);
        size_t c = sl2_eigen_count(e);
        const double *l = sl2_eigen_values(e);
        /* truth from the larger solve: c is the end of the cluster holding
         * lambda_k, and the values agree. */
        bool ok = c < cb && c >= (size_t)ks[q] + 1 && (L[c] - L[c - 1]) > 1e-6 * L[c];
        for (size_t i = (size_t)ks[q]; i + 1 < c && ok; i++) {
            ok = (L[i + 1] - L[i]) <= 1e-6 * L[i + 1];
        }
        double worst = 0.0;
        for (size_t i = 1; i < c && ok; i++) {
            worst = fmax(worst, fabs(l[i] - L[i]) / L[i]);
        }
        tap_ok(ok && worst < 1e-10, "%s: returns the whole cluster, %zu pairs (rel diff %.3g)", name, c, worst);
        if (want_fixed[q]) {
            tap_ok(c == want_fixed[q], "%s: count %zu = %zu", name, c, want_fixed[q]);
        }
        tap_ok(sl2_eigen_inertia_count(e) == (int64_t)c, "%s: inertia count %lld", name, (long long)sl2_eigen_inertia_count(e));
        sl2_eigen_destroy(e);
    }

    /* complete = false: exactly k+1 pairs, no certificate. */
    sl2_eigen_opts o;
    sl2_eigen_opts_init(&o);
    o.k = 5;
    o.complete = false;
    sl2_eigen *e = NULL;
    sl2_error err;
    sl2_error_clear(&err);
    tap_ok(sl2_eigen_solve(op, &o, &e, &err) == SL2_OK && sl2_eigen_count(e) == 6 &&
               sl2_eigen_inertia_count(e) == -1,
           "complete=false: k+1 = 6 pairs, inertia not checked");
    sl2_eigen_destroy(e);

    /* sigma between lambda_0 and lambda_1: A - sigma B is indefinite, the
     * LDL' fallback must give the same spectrum. */
    o.complete = true;
    o.k = 8;
    o.sigma = 1.0;
    e = NULL;
    sl2_error_clear(&err);
    sl2_status s = sl2_eigen_solve(op, &o, &e, &err);
    if (tap_ok(s == SL2_OK, "sigma = 1 (indefinite shift) solves (%s)", err.message)) {
        double worst = 0.0;
        for (size_t i = 1; i < sl2_eigen_count(e); i++) {
            worst = fmax(worst, fabs(sl2_eigen_values(e)[i] - L[i]) / L[i]);
        }
        tap_ok(sl2_eigen_count(e) == 9 && worst < 1e-10, "sigma = 1: same 9 eigenvalues (rel %.3g)", worst);
    }
    sl2_eigen_destroy(e);
    sl2_eigen_destroy(big);
    sl2_operator_destroy(op);
    tmesh_free(&t);
}

/* The multifrontal inertia count against CHOLMOD's simplicial LDL' and the
 * dense spectrum, at shifts inside gaps, on either side of clusters. */
static void
test_inertia(void)
{
    const char *files[] = {"analytic/icosphere_320faces.off", "classic/hemisphere.off",
                           "conte69_5k/lh.midthickness.off"};
    for (size_t f = 0; f < 3; f++) {
        tmesh t = tmesh_read_off(tap_data(files[f]));
        sl2_operator *op = build_op(&t, false);
        size_t n = t.nv;
        double *ref = n <= 1000 ? dense_eigenvalues(op) : NULL;
        sl2_eigen *e = ref ? NULL : solve_k(op, 40, files[f]);
        const double *lam = ref ? ref : sl2_eigen_values(e);
        size_t avail = ref ? n : sl2_eigen_count(e);
        size_t cuts[] = {1, 2, 4, 9, 17, 30, 40, 100, 140};
        bool all = true;
        int checked = 0;
        for (size_t q = 0; q < sizeof(cuts) / sizeof(cuts[0]); q++) {
            size_t c = cuts[q];
            if (c >= avail || !(lam[c] - lam[c - 1] > 1e-8 * lam[c])) {
                continue;
            }
            double tau = 0.5 * (lam[c - 1] + lam[c]);
            int64_t a = -1, b = -1;
            sl2_error err;
            sl2_error_clear(&err);
            sl2_status s1 = sl2i_eigen_inertia(op, tau, true, &a, &err);
            sl2_status s2 = sl2i_eigen_inertia(op, tau, false, &b, &err);
            bool ok = s1 == SL2_OK && s2 == SL2_OK && a == (int64_t)c && b == (int64_t)c;
            if (!ok) {
                tap_diag("%s: tau %.10g: multifrontal %lld simplicial %lld want %zu (%s)", files[f], tau, (long long)a, (long long)b, c, err.message);
            }
            all = all && ok;
            checked++;
        }
        tap_ok(all && checked >= 4, "%s: multifrontal and simplicial inertia agree with the %s spectrum at %d shifts",
               files[f], ref ? "dense" : "computed", checked);
        free(ref);
        sl2_eigen_destroy(e);
        sl2_operator_destroy(op);
        tmesh_free(&t);
    }
}

/* ------------------------------------------------------------ error paths */

static int calls;
static double last_fraction;
static bool monotone;

static int
progress_count(void *user, double f)
{
    (void)user;
    monotone = monotone && f >= last_fraction && f >= 0.0 && f <= 1.0;
    last_fraction = f;
    calls++;
    return 0;
}

static int
progress_cancel(void *user, double f)
{
    (void)f;
    int *n = user;
    return ++*n >= 3;
}

/* A "book": `pages` triangles (0, 1, 2 + p) sharing the edge 0-1. Its
 * pages are alike, so one eigenvalue repeats pages - 1 times. */
static sl2_operator *
book_op(int pages)
{
    tmesh t;
    t.nv = (size_t)pages + 2;
    t.nf = (size_t)pages;
    t.xyz = calloc(3 * t.nv, sizeof(double));
    t.tri = calloc(3 * t.nf, sizeof(int64_t));
    t.xyz[3] = 1.0;
    for (int p = 0; p < pages; p++) {
        double a = 2.0 * M_PI * p / pages;
        t.xyz[3 * (2 + p)] = 0.5;
        t.xyz[3 * (2 + p) + 1] = cos(a);
        t.xyz[3 * (2 + p) + 2] = sin(a);
        t.tri[3 * p] = 0;
        t.tri[3 * p + 1] = 1;
        t.tri[3 * p + 2] = 2 + p;
    }
    sl2_mesh_opts mo;
    sl2_mesh_opts_init(&mo);
    sl2_mesh *m = NULL;
    sl2_error err;
    sl2_error_clear(&err);
    if (!tap_ok(sl2_mesh_from_arrays(t.nv, t.xyz, t.nf, t.tri, &mo, &m, &err) == SL2_OK, "book of %d pages: %s",
                pages, err.message)) {
        exit(tap_done());
    }
    tmesh_free(&t);
    sl2_operator_opts oo;
    sl2_operator_opts_init(&oo);
    sl2_operator *op = NULL;
    if (sl2_operator_build(m, &oo, &op, &err) != SL2_OK) {
        tap_ok(0, "book operator: %s", err.message);
        exit(tap_done());
    }
    sl2_mesh_destroy(m);
    return op;
}

/* A cluster is never cut, but one that is a fair part of the spectrum is
 * refused instead of growing the window to it (it would end in a dense
 * solve of the whole mesh, 80 GB for 100,000 pages); a small one is
 * still taken whole. */
static void
test_cluster_cap(void)
{
    sl2_eigen_opts o;
    sl2_eigen_opts_init(&o);
    o.k = 3;
    sl2_error err;
    sl2_error_clear(&err);
    sl2_eigen *e = NULL;
    sl2_operator *op = book_op(40);
    sl2_status s = sl2_eigen_solve(op, &o, &e, &err);
    size_t cnt = s == SL2_OK ? sl2_eigen_count(e) : 0;
    const double *lam = s == SL2_OK ? sl2_eigen_values(e) : NULL;
    tap_ok(s == SL2_OK && cnt == 40 && fabs(lam[1] - lam[39]) <= 1e-9 * lam[1] && lam[1] > 1.0,
           "a book of 40 pages, k = 3: its 39-fold eigenvalue %g is taken whole (%zu pairs; %s)",
           lam ? lam[1] : 0.0, cnt, err.message);
    sl2_eigen_destroy(e);
    sl2_operator_destroy(op);

    op = book_op(300);
    e = (sl2_eigen *)1;
    sl2_error_clear(&err);
    s = sl2_eigen_solve(op, &o, &e, &err);
    tap_ok(s == SL2_ENUMERIC && e == NULL, "a book of 300 pages, k = 3: ENUMERIC (%s)", sl2_status_name(s));
    tap_ok(strstr(err.message, " repeats too often: 300 eigenvalues lie below ") != NULL &&
               strstr(err.message, "more than the 68 pairs that k = 3 may grow to so as not to cut a cluster; "
                                   "such a spectrum gives no stable embedding (a surface of many sheets sharing "
                                   "one edge does this: check the mesh's non-manifold edges)") != NULL,
           "its message: %s", err.message);
    sl2_operator_destroy(op);

    /* k near n on a mesh past the dense solver's 5,000 vertices: refused at once */
    tmesh t = tmesh_read_off(tap_data("analytic/icosphere_20480faces.off"));
    op = build_op(&t, false);
    tmesh_free(&t);
    o.k = 9000;
    e = (sl2_eigen *)1;
    sl2_error_clear(&err);
    s = sl2_eigen_solve(op, &o, &e, &err);
    tap_ok(s == SL2_ELIMIT && e == NULL, "10,242 vertices, k = 9000: ELIMIT (%s)", sl2_status_name(s));
    tap_str(err.message,
            "the eigen-solve would need all 10242 eigenpairs of this surface by dense LAPACK, which specl2 does "
            "only up to 5000 vertices; choose k below about 5118 (half the vertex count, where ARPACK solves it)",
            "... its message");
    sl2_operator_destroy(op);
}

static void
test_errors(void)
{
    tmesh t = tmesh_read_off(tap_data("analytic/icosphere_320faces.off"));
    sl2_operator *op = build_op(&t, false);
    sl2_eigen_opts o;
    sl2_eigen_opts_init(&o);
    tap_ok(o.k == 30 && o.sigma == -0.01 && o.tol == 1e-9 && o.max_restarts == 1000 && o.ncv == 0 &&
               o.complete && o.cluster_rtol == 1e-6 && !o.progress,
           "sl2_eigen_opts_init defaults");
    sl2_eigen *e = (sl2_eigen *)1;
    sl2_error err;

    sl2_error_clear(&err);
    o.k = 161;
    tap_ok(sl2_eigen_solve(op, &o, &e, &err) == SL2_EINVAL && e == NULL, "k+1 = n is EINVAL");
    tap_str(err.message,
            "k = 161 needs k+1 = 162 eigenpairs; a mesh of 162 vertices gives at most 161 (all but its largest); "
            "choose k <= 160",
            "k too large: message");
    sl2_error_clear(&err);
    o.k = 0;
    tap_ok(sl2_eigen_solve(op, &o, &e, &err) == SL2_EINVAL, "k = 0 is EINVAL");
    tap_str(err.message, "k = 0 eigenpairs were asked for; k must be at least 1", "k = 0: message");
    sl2_error_clear(&err);
    tap_ok(sl2_eigen_solve(NULL, NULL, &e, &err) == SL2_EINVAL, "NULL operator is EINVAL");

    /* k = n - 2 works (dense path): all but the top eigenvalue. */
    sl2_error_clear(&err);
    o.k = 160;
    sl2_status s = sl2_eigen_solve(op, &o, &e, &err);
    if (tap_ok(s == SL2_OK, "k = n-2 solves (%s)", err.message)) {
        double *ref = dense_eigenvalues(op);
        double worst = 0.0;
        for (size_t i = 1; i < sl2_eigen_count(e); i++) {
            worst = fmax(worst, fabs(sl2_eigen_values(e)[i] - ref[i]) / ref[i]);
        }
        tap_ok(sl2_eigen_count(e) >= 161 && worst < 1e-9, "k = n-2: %zu pairs agree with dsygv (%.3g)", sl2_eigen_count(e), worst);
        free(ref);
        sl2_eigen_destroy(e);
    }

    /* Non-convergence: one restart with a tight Krylov space. */
    tmesh t2 = tmesh_read_off(tap_data("analytic/icosphere_5120faces.off"));
    sl2_operator *op2 = build_op(&t2, false);
    sl2_eigen_opts_init(&o);
    o.k = 20;
    o.ncv = 24;
    o.max_restarts = 1;
    sl2_error_clear(&err);
    s = sl2_eigen_solve(op2, &o, &e, &err);
    tap_ok(s == SL2_ENOCONV && e == NULL, "max_restarts = 1, ncv = 24 is ENOCONV (%s)", sl2_status_name(s));
    tap_ok(strstr(err.message, "try a larger ncv") && strstr(err.message, "max_restarts") &&
               strstr(err.message, "smaller k"),
           "ENOCONV message says what to try: %s", err.message);

    /* Progress: called, monotone in [0, 1], ends at 1; cancel works. */
    sl2_eigen_opts_init(&o);
    o.k = 10;
    o.progress = progress_count;
    calls = 0;
    last_fraction = 0.0;
    monotone = true;
    sl2_error_clear(&err);
    s = sl2_eigen_solve(op2, &o, &e, &err);
    tap_ok(s == SL2_OK && calls > 2 && monotone && last_fraction == 1.0,
           "progress: %d calls, monotone, last %.3g", calls, last_fraction);
    sl2_eigen_destroy(e);
    int n_calls = 0;
    o.progress = progress_cancel;
    o.progress_user = &n_calls;
    sl2_error_clear(&err);
    s = sl2_eigen_solve(op2, &o, &e, &err);
    tap_ok(s == SL2_ECANCELED && e == NULL, "progress returning nonzero cancels (%s)", err.message);

    sl2_operator_destroy(op2);
    tmesh_free(&t2);
    sl2_operator_destroy(op);
    tmesh_free(&t);
}

/* Fail each allocation of operator build + solve in turn: ENOMEM every
 * time (ASan builds check that nothing leaks), then success with the same
 * numbers. CHOLMOD's own allocations are outside the wrapper. */
static void
test_alloc_failures(void)
{
    tmesh t = tmesh_read_off(tap_data("analytic/icosphere_320faces.off"));
    sl2_mesh *m = tmesh_build(&t);
    sl2_operator *op0 = build_op(&t, false);
    sl2_eigen *ref = solve_k(op0, 5, "alloc reference");
    /* allocations of one successful build + solve */
    int64_t a0 = sl2_test_alloc_count();
    {
        sl2_operator *op = NULL;
        sl2_eigen *x = NULL;
        sl2_eigen_opts o;
        sl2_eigen_opts_init(&o);
        o.k = 5;
        sl2_operator_build(m, NULL, &op, NULL);
        sl2_eigen_solve(op, &o, &x, NULL);
        sl2_eigen_destroy(x);
        sl2_operator_destroy(op);
    }
    int64_t total = sl2_test_alloc_count() - a0;
    bool all_ok = true;
    int64_t fails = 0;
    sl2_status s = SL2_OK;
    sl2_eigen *e = NULL;
    for (int64_t k = 0; k < total; k++) {
        sl2_error err;
        sl2_error_clear(&err);
        sl2_operator *op = NULL;
        sl2_eigen_opts o;
        sl2_eigen_opts_init(&o);
        o.k = 5;
        e = NULL;
        sl2_test_fail_alloc_after(k);
        s = sl2_operator_build(m, NULL, &op, &err);
        if (s == SL2_OK) {
            s = sl2_eigen_solve(op, &o, &e, &err);
        }
        sl2_test_fail_alloc_after(-1);
        if (s != SL2_OK) {
            all_ok = all_ok && s == SL2_ENOMEM && e == NULL && err.code == SL2_ENOMEM;
            fails++;
        } else {
            /* a failed shrinking realloc is harmless: same numbers */
            all_ok = all_ok && sl2_eigen_count(e) == sl2_eigen_count(ref) &&
                     memcmp(sl2_eigen_values(e), sl2_eigen_values(ref), sl2_eigen_count(ref) * sizeof(double)) == 0;
            sl2_eigen_destroy(e);
            e = NULL;
        }
        sl2_operator_destroy(op);
    }
    tap_ok(all_ok && fails > 10, "failing each of %lld allocations in turn: %lld ENOMEM, the rest the same result", (long long)total, (long long)fails);
    e = solve_k(op0, 5, "alloc after the failures");
    s = SL2_OK;
    tap_ok(s == SL2_OK && sl2_eigen_count(e) == sl2_eigen_count(ref) &&
               memcmp(sl2_eigen_values(e), sl2_eigen_values(ref), sl2_eigen_count(ref) * sizeof(double)) == 0,
           "after the failures the result is bit-identical");
    sl2_eigen_destroy(e);
    sl2_eigen_destroy(ref);
    sl2_operator_destroy(op0);
    sl2_mesh_destroy(m);
    tmesh_free(&t);
}

/* Concurrent solves (ARPACK serialised inside) give the serial bits. */
typedef struct job {
    const sl2_operator *op;
    sl2_eigen *e;
    sl2_status s;
} job;

static void *
run_job(void *arg)
{
    job *j = arg;
    sl2_eigen_opts o;
    sl2_eigen_opts_init(&o);
    o.k = 12;
    j->s = sl2_eigen_solve(j->op, &o, &j->e, NULL);
    return NULL;
}

static void
test_threads(void)
{
    const char *files[] = {"analytic/icosphere_1280faces.off", "analytic/lapy_torus.off",
                           "classic/hemisphere.off", "conte69_5k/lh.midthickness.off"};
    enum { NJ = 4 };
    tmesh t[NJ];
    sl2_operator *op[NJ];
    sl2_eigen *serial[NJ];
    for (int i = 0; i < NJ; i++) {
        t[i] = tmesh_read_off(tap_data(files[i]));
        op[i] = build_op(&t[i], false);
        serial[i] = solve_k(op[i], 12, files[i]);
    }
    job jobs[2 * NJ];
    pthread_t th[2 * NJ];
    for (int i = 0; i < 2 * NJ; i++) {
        jobs[i].op = op[i % NJ];
        jobs[i].e = NULL;
        pthread_create(&th[i], NULL, run_job, &jobs[i]);
    }
    bool same = true;
    for (int i = 0; i < 2 * NJ; i++) {
        pthread_join(th[i], NULL);
        const sl2_eigen *a = serial[i % NJ], *b = jobs[i].e;
        size_t n = sl2_eigen_size(a), c = sl2_eigen_count(a);
        same = same && jobs[i].s == SL2_OK && sl2_eigen_count(b) == c &&
               memcmp(sl2_eigen_values(a), sl2_eigen_values(b), c * sizeof(double)) == 0 &&
               memcmp(sl2_eigen_vectors(a), sl2_eigen_vectors(b), n * c * sizeof(double)) == 0;
        sl2_eigen_destroy(jobs[i].e);
    }
    tap_ok(same, "%d concurrent solves give the serial results bit for bit", 2 * NJ);
    for (int i = 0; i < NJ; i++) {
        sl2_eigen_destroy(serial[i]);
        sl2_operator_destroy(op[i]);
        tmesh_free(&t[i]);
    }
}

int
main(void)
{
    test_sphere_convergence();
    test_rectangle();
    test_dense();
    test_invariance();
    test_determinism();
    test_completeness();
    test_inertia();
    test_errors();
    test_cluster_cap();
    test_alloc_failures();
    test_threads();
    return tap_done();
}
