/* Stage 1, the FEM operator: structure, invariants (A 1 = 0, symmetry, B SPD,
 * sum B = 1, vertex areas), and agreement with an independent computation
 * of the Dirichlet energy int |grad f|^2 and of int f^2 by exact quadrature. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <lapacke.h>

#include "sl2/sl2.h"
#include "meshgen.h"
#include "tap.h"

static double
frand(uint64_t *s)
{
    *s = *s * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(*s >> 11) * 0x1.0p-53 * 2.0 - 1.0;
}

static double
dot(size_t n, const double *a, const double *b)
{
    double s = 0.0;
    for (size_t i = 0; i < n; i++) {
        s += a[i] * b[i];
    }
    return s;
}

/* Independent reference on the unit-area copy of t: per triangle, the
 * gradient of the linear interpolant via the 2x2 metric (not cotangents),
 * energy = sum |T| |grad f|^2; and int f^2 by the edge-midpoint rule, exact
 * for quadratics. */
static void
reference_energies(const tmesh *t, const double *f, double *energy, double *l2, double *area_out)
{
    double area = 0.0;
    for (size_t k = 0; k < t->nf; k++) {
        const double *p0 = t->xyz + 3 * t->tri[3 * k], *p1 = t->xyz + 3 * t->tri[3 * k + 1],
                     *p2 = t->xyz + 3 * t->tri[3 * k + 2];
        double e1[3], e2[3];
        for (int c = 0; c < 3; c++) {
            e1[c] = p1[c] - p0[c];
            e2[c] = p2[c] - p0[c];
        }
        double g11 = e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2];
        double g22 = e2[0] * e2[0] + e2[1] * e2[1] + e2[2] * e2[2];
        double g12 = e1[0] * e2[0] + e1[1] * e2[1] + e1[2] * e2[2];
        area += 0.5 * sqrt(g11 * g22 - g12 * g12);
    }
    double E = 0.0, L = 0.0;
    for (size_t k = 0; k < t->nf; k++) {
        int64_t i0 = t->tri[3 * k], i1 = t->tri[3 * k + 1], i2 = t->tri[3 * k + 2];
        const double *p0 = t->xyz + 3 * i0, *p1 = t->xyz + 3 * i1, *p2 = t->xyz + 3 * i2;
        double e1[3], e2[3];
        for (int c = 0; c < 3; c++) {
            e1[c] = p1[c] - p0[c];
            e2[c] = p2[c] - p0[c];
        }
        double g11 = e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2];
        double g22 = e2[0] * e2[0] + e2[1] * e2[1] + e2[2] * e2[2];
        double g12 = e1[0] * e2[0] + e1[1] * e2[1] + e1[2] * e2[2];
        double det = g11 * g22 - g12 * g12;
        double tarea = 0.5 * sqrt(det);
        double d1 = f[i1] - f[i0], d2 = f[i2] - f[i0];
        /* |grad f|^2 = d' G^-1 d with G the metric of (e1, e2): scale-free. */
        double grad2 = (g22 * d1 * d1 - 2.0 * g12 * d1 * d2 + g11 * d2 * d2) / det;
        E += tarea * grad2;
        double m01 = 0.5 * (f[i0] + f[i1]), m12 = 0.5 * (f[i1] + f[i2]), m20 = 0.5 * (f[i2] + f[i0]);
        L += tarea / area * (m01 * m01 + m12 * m12 + m20 * m20) / 3.0;
    }
    /* The energy of P1 functions in 2D is scale invariant; only B scales. */
    *energy = E;
    *l2 = L;
    *area_out = area;
}

static void
check_mesh(const char *name, const tmesh *t)
{
    sl2_mesh *m = tmesh_build(t);
    sl2_error err;
    sl2_error_clear(&err);
    sl2_operator *op = NULL;
    sl2_status s = sl2_operator_build(m, NULL, &op, &err);
    if (!tap_ok(s == SL2_OK, "%s: operator builds (%s)", name, err.message)) {
        sl2_mesh_destroy(m);
        return;
    }
    size_t n = sl2_operator_size(op);
    tap_ok(n == t->nv, "%s: operator size %zu = vertices %zu", name, n, t->nv);
    tap_ok(!sl2_operator_lumped(op), "%s: consistent mass by default", name);

    /* Structure: upper triangle, sorted rows, diagonal present (last). */
    for (int which = 0; which < 2; which++) {
        const int64_t *p, *ri;
        const double *x;
        sl2_operator_matrix(op, which ? SL2_MASS : SL2_STIFFNESS, &p, &ri, &x);
        bool ok = p[0] == 0;
        for (size_t j = 0; j < n && ok; j++) {
            ok = p[j + 1] > p[j] && ri[p[j + 1] - 1] == (int64_t)j;
            for (int64_t q = p[j]; q + 1 < p[j + 1] && ok; q++) {
                ok = ri[q] < ri[q + 1] && ri[q] >= 0;
            }
        }
        tap_ok(ok, "%s: %s is upper-triangle CSC, sorted, with its diagonal", name, which ? "B" : "A");
    }

    double *one = malloc(n * sizeof(double)), *y = malloc(n * sizeof(double));
    double *x1 = malloc(n * sizeof(double)), *x2 = malloc(n * sizeof(double));
    double *y2 = malloc(n * sizeof(double));
    for (size_t i = 0; i < n; i++) {
        one[i] = 1.0;
    }
    /* A 1 = 0, relative to the size of A's diagonal (cotangents, O(1)). */
    sl2_operator_apply(op, SL2_STIFFNESS, one, y);
    const int64_t *Ap, *Ai;
    const double *Ax;
    sl2_operator_matrix(op, SL2_STIFFNESS, &Ap, &Ai, &Ax);
    double amax = 0.0, r = 0.0;
    for (size_t j = 0; j < n; j++) {
        amax = fmax(amax, fabs(Ax[Ap[j + 1] - 1]));
        r = fmax(r, fabs(y[j]));
    }
    tap_ok(r <= 1e-13 * amax, "%s: |A 1|_inf = %.3g <= 1e-13 max diag %.3g", name, r, amax);

    /* sum(B) = 1' B 1 = 1 (unit area); B 1 = vertex areas (consistent mass
     * row sums are |T|/6 + 2 |T|/12 = |T|/3). */
    sl2_operator_apply(op, SL2_MASS, one, y);
    double sumb = 0.0, dv = 0.0, sumv = 0.0;
    const double *va = sl2_operator_vertex_areas(op);
    for (size_t i = 0; i < n; i++) {
        sumb += y[i];
        sumv += va[i];
        dv = fmax(dv, fabs(y[i] - va[i]));
    }
    tap_near(sumb, 1.0, 1e-12, "%s: sum(B) = 1 (unit area)", name);
    tap_near(sumv, 1.0, 1e-12, "%s: vertex areas sum to 1", name);
    tap_ok(dv <= 1e-15, "%s: B 1 = vertex areas (max diff %.3g)", name, dv);

    /* Symmetry of the applied operator: x2' (M x1) = x1' (M x2). */
    uint64_t seed = 42;
    for (size_t i = 0; i < n; i++) {
        x1[i] = frand(&seed);
        x2[i] = frand(&seed);
    }
    for (int which = 0; which < 2; which++) {
        sl2_matrix_which w = which ? SL2_MASS : SL2_STIFFNESS;
        sl2_operator_apply(op, w, x1, y);
        sl2_operator_apply(op, w, x2, y2);
        double a = dot(n, x2, y), b = dot(n, x1, y2);
        tap_ok(fabs(a - b) <= 1e-12 * (fabs(a) + fabs(b)), "%s: %s symmetric (%.17g vs %.17g)", name, which ? "B" : "A", a, b);
    }

    /* Energies against the independent reference, for a random function and
     * for a smooth one (the x coordinate). */
    for (int kind = 0; kind < 2; kind++) {
        double *f = kind ? x1 : x2;
        if (kind) {
            for (size_t i = 0; i < n; i++) {
                f[i] = t->xyz[3 * i] + 0.3 * t->xyz[3 * i + 1] * t->xyz[3 * i + 2];
            }
        }
        double E, L, area;
        reference_energies(t, f, &E, &L, &area);
        sl2_operator_apply(op, SL2_STIFFNESS, f, y);
        double fa = dot(n, f, y);
        sl2_operator_apply(op, SL2_MASS, f, y);
        double fb = dot(n, f, y);
        tap_ok(fabs(fa - E) <= 1e-10 * fabs(E), "%s: f'Af = int |grad f|^2 (%s): %.15g vs %.15g", name, kind ? "smooth" : "random", fa, E);
        tap_ok(fabs(fb - L) <= 1e-10 * fabs(L), "%s: f'Bf = int f^2 on unit area (%s): %.15g vs %.15g", name, kind ? "smooth" : "random", fb, L);
        if (kind) {
            tap_near(sl2_operator_scale(op), 1.0 / sqrt(area), 1e-12 / sqrt(area), "%s: scale = 1/sqrt(area)", name);
        }
    }

    /* A positive semi-definite and B positive definite, densely (small meshes). */
    if (n <= 800) {
        double *D = calloc(n * n, sizeof(double));
        double *w = malloc(n * sizeof(double));
        for (int which = 0; which < 2; which++) {
            const int64_t *p, *ri;
            const double *x;
            sl2_operator_matrix(op, which ? SL2_MASS : SL2_STIFFNESS, &p, &ri, &x);
            memset(D, 0, n * n * sizeof(double));
            for (size_t j = 0; j < n; j++) {
                for (int64_t q = p[j]; q < p[j + 1]; q++) {
                    D[j * n + (size_t)ri[q]] = x[q];
                }
            }
            lapack_int info = LAPACKE_dsyev(LAPACK_COL_MAJOR, 'N', 'U', (lapack_int)n, D, (lapack_int)n, w);
            tap_ok(info == 0, "%s: dense dsyev of %s", name, which ? "B" : "A");
            if (which) {
                tap_ok(w[0] > 0.0, "%s: B is positive definite (smallest eigenvalue %.3g)", name, w[0]);
            } else {
                /* one zero eigenvalue (connected), all others positive */
                tap_ok(fabs(w[0]) <= 1e-12 * w[n - 1] && w[1] > 1e-9 * w[n - 1],
                       "%s: A is PSD with a simple zero eigenvalue (%.3g, %.3g, max %.3g)", name, w[0], w[1], w[n - 1]);
            }
        }
        free(D);
        free(w);
    }

    /* Lumped option: B diagonal = vertex areas. */
    sl2_operator_opts lo;
    sl2_operator_opts_init(&lo);
    lo.lumped_mass = true;
    sl2_operator *opl = NULL;
    s = sl2_operator_build(m, &lo, &opl, &err);
    if (tap_ok(s == SL2_OK, "%s: lumped operator builds", name)) {
        const int64_t *p, *ri;
        const double *x;
        sl2_operator_matrix(opl, SL2_MASS, &p, &ri, &x);
        bool diag = true;
        double d = 0.0;
        for (size_t j = 0; j < n; j++) {
            diag = diag && p[j + 1] - p[j] == 1 && ri[p[j]] == (int64_t)j;
            d = fmax(d, fabs(x[p[j]] - va[j]));
        }
        tap_ok(sl2_operator_lumped(opl) && diag, "%s: lumped B is diagonal", name);
        tap_ok(d <= 1e-15, "%s: lumped B = vertex areas (max diff %.3g)", name, d);
        const double *Ax2;
        const int64_t *Ap2, *Ai2;
        sl2_operator_matrix(opl, SL2_STIFFNESS, &Ap2, &Ai2, &Ax2);
        tap_ok(Ap2[n] == Ap[n] && memcmp(Ax2, Ax, (size_t)Ap[n] * sizeof(double)) == 0,
               "%s: lumping leaves A unchanged", name);
        sl2_operator_destroy(opl);
    }

    free(one);
    free(y);
    free(y2);
    free(x1);
    free(x2);
    sl2_operator_destroy(op);
    sl2_mesh_destroy(m);
}

/* Linear precision: on a flat mesh, (A f)_i = 0 at interior vertices for a
 * linear f, and f'Af = area * |grad f|^2 exactly (Neumann: no boundary terms
 * in the energy). */
static void
check_flat(void)
{
    tmesh t = tmesh_rectangle(2.0, 1.0, 12, 7);
    /* jiggle interior vertices so the test is not about a regular grid */
    uint64_t seed = 7;
    for (int j = 1; j < 7; j++) {
        for (int i = 1; i < 12; i++) {
            size_t v = (size_t)j * 13 + (size_t)i;
            t.xyz[3 * v] += 0.03 * frand(&seed);
            t.xyz[3 * v + 1] += 0.02 * frand(&seed);
        }
    }
    sl2_mesh *m = tmesh_build(&t);
    sl2_operator *op = NULL;
    sl2_error err;
    sl2_error_clear(&err);
    if (!tap_ok(sl2_operator_build(m, NULL, &op, &err) == SL2_OK, "flat: builds")) {
        return;
    }
    size_t n = t.nv;
    double *f = malloc(n * sizeof(double)), *y = malloc(n * sizeof(double));
    for (size_t i = 0; i < n; i++) {
        f[i] = 3.0 * t.xyz[3 * i] - 2.0 * t.xyz[3 * i + 1] + 1.0;
    }
    sl2_operator_apply(op, SL2_STIFFNESS, f, y);
    double r = 0.0;
    for (int j = 1; j < 7; j++) {
        for (int i = 1; i < 12; i++) {
            r = fmax(r, fabs(y[(size_t)j * 13 + (size_t)i]));
        }
    }
    tap_ok(r <= 1e-12, "flat: A f = 0 at interior vertices for linear f (max %.3g)", r);
    double e = dot(n, f, y);
    tap_ok(fabs(e - 2.0 * 13.0) <= 1e-11, "flat: f'Af = area |grad f|^2 = 26 (got %.15g)", e);
    free(f);
    free(y);
    sl2_operator_destroy(op);
    sl2_mesh_destroy(m);
    tmesh_free(&t);
}

int
main(void)
{
    const char *files[] = {"analytic/icosphere_320faces.off", "analytic/lapy_torus.off",
                           "classic/hemisphere.off", "conte69_5k/lh.midthickness.off"};
    for (size_t i = 0; i < sizeof(files) / sizeof(files[0]); i++) {
        tmesh t = tmesh_read_off(tap_data(files[i]));
        check_mesh(files[i], &t);
        tmesh_free(&t);
    }
    tmesh r = tmesh_rectangle(2.0, 1.0, 9, 5);
    check_mesh("rectangle 2x1", &r);
    tmesh_free(&r);
    check_flat();

    /* Argument errors. */
    sl2_error err;
    sl2_error_clear(&err);
    sl2_operator *op = (sl2_operator *)1;
    tap_ok(sl2_operator_build(NULL, NULL, &op, &err) == SL2_EINVAL && op == NULL, "NULL mesh is EINVAL");
    sl2_operator_destroy(NULL);
    tap_ok(1, "sl2_operator_destroy(NULL) is a no-op");
    return tap_done();
}
