/* tests/unit/test_surface.c: geodesics (heat method), mean curvature and the
 * coloured PLY export, against analytic truth on surfaces built in code. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "sl2/sl2.h"
#include "sl2/surface.h"
#include "tap.h"
#include "surf_gen.h"
#include "meshgen.h"
#include "../../core/src/surf_int.h"

/* ---------------------------------------------------------------- geodesic */

static void
test_geodesic_sphere(void)
{
    /* unit icosphere, 2562 vertices (mean edge ~0.076) */
    sl2_mesh *m = gen_icosphere(4, 1.0);
    tap_ok(m != NULL, "icosphere level 4 builds");
    if (!m) {
        return;
    }
    size_t n = sl2_mesh_vertex_count(m);
    const double *x = sl2_mesh_positions(m);
    sl2_geodesic *g = NULL;
    sl2_error err;
    sl2_error_clear(&err);
    tap_ok(sl2_geodesic_build(m, NULL, &g, &err) == SL2_OK, "geodesic solver builds: %s",
           err.message);
    double *d = malloc(3 * n * sizeof(double));
    int32_t src[3] = {0, 7, (int32_t)(n - 1)};
    tap_ok(sl2_geodesic_distance_each(g, 3, src, d, &err) == SL2_OK, "three fields");
    for (int j = 0; j < 3; j++) {
        const double *s = x + 3 * (size_t)src[j];
        double sum = 0, mx = 0;
        for (size_t i = 0; i < n; i++) {
            const double *p = x + 3 * i;
            double c = s[0] * p[0] + s[1] * p[1] + s[2] * p[2];
            double truth = acos(c > 1 ? 1 : c < -1 ? -1 : c);
            double e = fabs(d[(size_t)j * n + i] - truth);
            sum += e;
            mx = fmax(mx, e);
        }
        /* Crane et al. report ~1% mean error with t = h^2 on good meshes; the
         * largest errors sit at the antipode (a cut locus) and next to the source */
        tap_ok(sum / n < 0.01 * M_PI, "sphere source %d: mean |error| %.4f < 1%% of pi", src[j],
               sum / n);
        tap_ok(mx < 0.05 * M_PI, "sphere source %d: max |error| %.4f < 5%% of pi", src[j], mx);
        tap_near(d[(size_t)j * n + (size_t)src[j]], 0.0, 1e-12, "distance 0 at the source");
    }
    /* single-source call equals the blocked one */
    double *d1 = malloc(n * sizeof(double));
    sl2_geodesic_distance(g, 1, &src[1], d1, &err);
    double diff = 0;
    for (size_t i = 0; i < n; i++) {
        diff = fmax(diff, fabs(d1[i] - d[n + i]));
    }
    tap_ok(diff < 1e-10, "single-source field equals blocked field (max diff %.2e)", diff);
    /* scale: distances scale with the mesh (heat time follows the edge length) */
    sl2_mesh *m3 = gen_icosphere(4, 3.0);
    sl2_geodesic *g3 = NULL;
    sl2_geodesic_build(m3, NULL, &g3, &err);
    double *d3 = malloc(n * sizeof(double));
    sl2_geodesic_distance(g3, 1, &src[1], d3, &err);
    diff = 0;
    for (size_t i = 0; i < n; i++) {
        diff = fmax(diff, fabs(d3[i] - 3 * d1[i]));
    }
    tap_ok(diff < 1e-8, "radius 3: distances scale by 3 (max diff %.2e)", diff);
    /* bad source */
    sl2_error_clear(&err);
    int32_t bad = (int32_t)n;
    tap_ok(sl2_geodesic_distance(g, 1, &bad, d1, &err) == SL2_EINVAL, "out-of-range source: EINVAL");
    tap_ok(strstr(err.message, "out of range") != NULL, "message says out of range: %s", err.message);
    free(d3);
    free(d1);
    free(d);
    sl2_geodesic_destroy(g3);
    sl2_mesh_destroy(m3);
    sl2_geodesic_destroy(g);
    sl2_mesh_destroy(m);
}

static void
test_geodesic_plane(void)
{
    /* 2 x 2 square, 61 x 61 vertices; source at the centre: distance = Euclidean */
    sl2_mesh *m = gen_grid(60, 60, 2.0, 2.0);
    size_t n = sl2_mesh_vertex_count(m);
    const double *x = sl2_mesh_positions(m);
    sl2_geodesic *g = NULL;
    sl2_error err = {0};
    tap_ok(sl2_geodesic_build(m, NULL, &g, &err) == SL2_OK, "plane: solver builds");
    int32_t src = 30 * 61 + 30;
    double *d = malloc(n * sizeof(double));
    tap_ok(sl2_geodesic_distance(g, 1, &src, d, &err) == SL2_OK, "plane: one field");
    double sum = 0, mx = 0, rsum = 0;
    size_t cnt = 0;
    for (size_t i = 0; i < n; i++) {
        double dx = x[3 * i] - 1, dy = x[3 * i + 1] - 1, truth = sqrt(dx * dx + dy * dy);
        double e = fabs(d[i] - truth);
        sum += e;
        mx = fmax(mx, e);
        if (truth > 0.2) {
            rsum += e / truth;
            cnt++;
        }
    }
    /* flat grid: errors come from the mesh anisotropy and the boundary; the
     * averaged Neumann/Dirichlet heat flow keeps them at ~1% */
    tap_ok(sum / n < 0.01, "plane: mean |error| %.4f < 0.01 (diameter 2.8)", sum / n);
    tap_ok(mx < 0.05, "plane: max |error| %.4f < 0.05", mx);
    tap_ok(rsum / cnt < 0.02, "plane: mean relative error %.4f < 2%% beyond r = 0.2", rsum / cnt);
    /* two sources: distance to the nearer one */
    int32_t two[2] = {0, (int32_t)(n - 1)};
    tap_ok(sl2_geodesic_distance(g, 2, two, d, &err) == SL2_OK, "plane: set of two sources");
    mx = 0;
    for (size_t i = 0; i < n; i++) {
        double a = hypot(x[3 * i], x[3 * i + 1]), b = hypot(x[3 * i] - 2, x[3 * i + 1] - 2);
        mx = fmax(mx, fabs(d[i] - fmin(a, b)));
    }
    tap_ok(mx < 0.08, "plane: two corner sources, max |error| %.4f < 0.08", mx);
    free(d);
    sl2_geodesic_destroy(g);
    sl2_mesh_destroy(m);
}

/* A 40 x 40 grid of the parallelogram spanned by (1, 0) and (shear, 1),
 * each cell split along its long diagonal, so that every triangle is
 * obtuse (the angle at the split's far corners near 180 degrees for a large
 * shear) and no interior edge is Delaunay. The domain is convex: the
 * geodesic distance is the Euclidean one. Without the intrinsic Delaunay
 * flips the cotangent matrices are not M-matrices and the heat field
 * oscillates in sign (on TOSCA meshes distances came out at a tenth of
 * their length); with them the error is the regular grid's. */
static void
test_geodesic_obtuse(void)
{
    const int N = 40;
    const double shear = 3.0;
    tmesh t;
    t.nv = (size_t)(N + 1) * (size_t)(N + 1);
    t.nf = 2 * (size_t)N * (size_t)N;
    t.xyz = calloc(3 * t.nv, sizeof(double));
    t.tri = malloc(3 * t.nf * sizeof(int64_t));
    for (int j = 0; j <= N; j++) {
        for (int i = 0; i <= N; i++) {
            size_t v = (size_t)j * (size_t)(N + 1) + (size_t)i;
            t.xyz[3 * v] = ((double)i + shear * j) / N;
            t.xyz[3 * v + 1] = (double)j / N;
        }
    }
    size_t f = 0;
    for (int j = 0; j < N; j++) {
        for (int i = 0; i < N; i++) {
            int64_t v00 = (int64_t)j * (N + 1) + i, v10 = v00 + 1, v01 = v00 + (N + 1), v11 = v01 + 1;
            int64_t q[6] = {v00, v10, v11, v00, v11, v01}; /* v00-v11: the long diagonal */
            memcpy(t.tri + 3 * f, q, sizeof(q));
            f += 2;
        }
    }
    sl2_mesh *m = tmesh_build(&t);
    tmesh_free(&t);
    size_t n = sl2_mesh_vertex_count(m);
    const double *x = sl2_mesh_positions(m);
    sl2_geodesic *g = NULL;
    sl2_error err = {0};
    tap_ok(sl2_geodesic_build(m, NULL, &g, &err) == SL2_OK, "obtuse grid: solver builds (%s)", err.message);
    int32_t src = 20 * (N + 1) + 20; /* the centre */
    double *d = malloc(n * sizeof(double));
    tap_ok(sl2_geodesic_distance(g, 1, &src, d, &err) == SL2_OK, "obtuse grid: one field");
    double rsum = 0, rmax = 0, dmin = INFINITY;
    size_t cnt = 0;
    for (size_t i = 0; i < n; i++) {
        double truth = hypot(x[3 * i] - x[3 * (size_t)src], x[3 * i + 1] - x[3 * (size_t)src + 1]);
        dmin = fmin(dmin, d[i]);
        if (truth > 0.25) { /* beyond a few edges, where the heat method's smoothing is small */
            double r = fabs(d[i] - truth) / truth;
            rsum += r;
            rmax = fmax(rmax, r);
            cnt++;
        }
    }
    tap_ok(dmin >= 0.0, "obtuse grid: no distance below 0 (smallest %.3g)", dmin);
    tap_ok(rsum / cnt < 0.03 && rmax < 0.10,
           "obtuse grid: mean relative error %.4f < 3%%, largest %.4f < 10%% beyond r = 0.25 (%zu vertices)",
           rsum / cnt, rmax, cnt);
    free(d);
    sl2_geodesic_destroy(g);
    sl2_mesh_destroy(m);
}

/* A real scan-like mesh (tosca_r5k cat1, 61% of its faces obtuse): a
 * geodesic is never shorter than the straight line between its ends
 * (before the intrinsic flips, 66% of the distances from vertex 0 were
 * below 0.95 x the chord, the smallest at 0.015 x). */
static void
test_geodesic_chord(void)
{
    sl2_mesh *m = mesh_from_off("tosca_r5k/cat1.off");
    size_t n = sl2_mesh_vertex_count(m);
    const double *x = sl2_mesh_positions(m);
    sl2_geodesic *g = NULL;
    sl2_error err = {0};
    tap_ok(sl2_geodesic_build(m, NULL, &g, &err) == SL2_OK, "cat1: solver builds (%s)", err.message);
    double h = sqrt(sl2_mesh_area(m) / (double)sl2_mesh_face_count(m)); /* about an edge */
    const int32_t sources[2] = {0, 2000};
    for (int k = 0; k < 2; k++) {
        double *d = malloc(n * sizeof(double));
        tap_ok(sl2_geodesic_distance(g, 1, &sources[k], d, &err) == SL2_OK, "cat1: field from %d", sources[k]);
        const double *s = x + 3 * (size_t)sources[k];
        size_t below = 0, far = 0;
        double worst = INFINITY, dmax = 0, cmax = 0;
        for (size_t i = 0; i < n; i++) {
            const double *p = x + 3 * i;
            double chord = sqrt((p[0] - s[0]) * (p[0] - s[0]) + (p[1] - s[1]) * (p[1] - s[1]) +
                                (p[2] - s[2]) * (p[2] - s[2]));
            dmax = fmax(dmax, d[i]);
            cmax = fmax(cmax, chord);
            if (chord > 4 * h) {
                far++;
                worst = fmin(worst, d[i] / chord);
                below += d[i] < 0.97 * chord;
            }
        }
        /* the heat method's smoothing leaves a few vertices some edges
         * from the source a little short (0.94-0.96 measured) */
        tap_ok(below * 100 < far && worst > 0.9 && dmax > cmax,
               "cat1 from vertex %d: beyond 4 edges, under 1%% of the distances below 0.97 x the chord "
               "(%zu of %zu) and none below 0.9 x (smallest ratio %.3f); the largest %.4g exceeds the "
               "largest chord %.4g",
               sources[k], below, far, worst, dmax, cmax);
        free(d);
    }
    sl2_geodesic_destroy(g);
    sl2_mesh_destroy(m);
}

/* The intrinsic triangulation itself, on a mesh with cone vertices
 * (horse0's ear and hoof tips, where flips glue a pair's outer edges and
 * fold faces around a vertex): every interior edge Delaunay, and the
 * assembled stiffness annihilates constants (A 1 = 0), which needs the
 * doubled entry of a face that repeats a vertex. */
static void
test_geodesic_intrinsic(void)
{
    sl2_mesh *m = mesh_from_off("tosca_r5k/horse0.off");
    sl2_geodesic *g = NULL;
    sl2_error err = {0};
    if (!tap_ok(sl2_geodesic_build(m, NULL, &g, &err) == SL2_OK, "horse0: solver builds (%s)", err.message)) {
        sl2_mesh_destroy(m);
        return;
    }
    sl2i_geodesic_facts f;
    sl2i_geodesic_check(g, &f);
    tap_ok(f.flips > 0 && f.undelaunay == 0, "horse0: %zu flips leave no interior edge non-Delaunay (%zu left)",
           f.flips, f.undelaunay);
    tap_ok(f.repeated > 0 && f.rowsum >= 0 && f.rowsum < 1e-12,
           "horse0: %zu faces repeat a vertex, and max |A 1| / max A_ii = %.2g < 1e-12", f.repeated, f.rowsum);
    sl2_geodesic_destroy(g);
    sl2_mesh_destroy(m);
}

/* Distances scale with the mesh, to rounding, far from unit size too
 * (the heat gradient scales as 1/size^3: its squared norm underflowed at
 * 1e52 and every distance came out 0) */
static void
test_geodesic_scale(void)
{
    tmesh t = tmesh_read_off(tap_data("analytic/icosphere_1280faces.off"));
    sl2_mesh *m = tmesh_build(&t);
    size_t n = sl2_mesh_vertex_count(m);
    double *d0 = malloc(n * sizeof(double)), *d = malloc(n * sizeof(double));
    sl2_geodesic *g = NULL;
    sl2_error err = {0};
    int32_t src = 5;
    bool ok = sl2_geodesic_build(m, NULL, &g, &err) == SL2_OK && sl2_geodesic_distance(g, 1, &src, d0, &err) == SL2_OK;
    sl2_geodesic_destroy(g);
    sl2_mesh_destroy(m);
    tap_ok(ok, "unit-size icosphere: one field (%s)", err.message);
    const int e2[4] = {-200, -170, 170, 200}; /* 2^200 = 1.6e60 */
    for (int k = 0; k < 4 && ok; k++) {
        tmesh ts = t;
        ts.xyz = malloc(3 * t.nv * sizeof(double));
        for (size_t i = 0; i < 3 * t.nv; i++) {
            ts.xyz[i] = ldexp(t.xyz[i], e2[k]);
        }
        m = tmesh_build(&ts);
        free(ts.xyz);
        g = NULL;
        bool okk = sl2_geodesic_build(m, NULL, &g, &err) == SL2_OK && sl2_geodesic_distance(g, 1, &src, d, &err) == SL2_OK;
        double worst = 0, dmax = 0;
        for (size_t i = 0; okk && i < n; i++) {
            worst = fmax(worst, fabs(ldexp(d[i], -e2[k]) - d0[i]));
            dmax = fmax(dmax, d0[i]);
        }
        tap_ok(okk && dmax > 1.0 && worst < 1e-9 * dmax,
               "icosphere scaled by 2^%d: distances / scale equal the unit-size ones (max difference %.2g)", e2[k],
               worst);
        sl2_geodesic_destroy(g);
        sl2_mesh_destroy(m);
    }
    free(d0);
    free(d);
    tmesh_free(&t);
}

/* --------------------------------------------------------------- curvature */

static void
test_curvature(void)
{
    sl2_error err = {0};
    for (int r10 = 5; r10 <= 20; r10 += 15) {
        double r = r10 / 10.0;
        sl2_mesh *m = gen_icosphere(4, r);
        size_t n = sl2_mesh_vertex_count(m);
        double *H = malloc(n * sizeof(double));
        tap_ok(sl2_mean_curvature(m, H, &err) == SL2_OK, "sphere r=%g: curvature", r);
        double mean = 0, mx = 0;
        for (size_t i = 0; i < n; i++) {
            mean += H[i] / n;
            mx = fmax(mx, fabs(H[i] + 1 / r));
        }
        /* convex: H = -1/r in FreeSurfer's sign. With the mixed Voronoi area the
         * cotangent formula is exact up to the chord/arc difference (~1e-5 here);
         * the barycentric third would miss by 15% at the 12 valence-5 vertices */
        tap_near(mean, -1 / r, 1e-4 / r, "sphere r=%g: mean H %.6f = -1/r", r, mean);
        tap_ok(mx < 1e-3 / r, "sphere r=%g: max |H + 1/r| %.2e < 0.1%%", r, mx);
        free(H);
        sl2_mesh_destroy(m);
    }
    /* the same sphere with every face reversed: still outward (by volume) */
    {
        sl2_mesh *m = gen_icosphere(3, 1.0);
        size_t n = sl2_mesh_vertex_count(m), nf = sl2_mesh_face_count(m);
        int64_t *f = malloc(3 * nf * sizeof(int64_t));
        const int32_t *t = sl2_mesh_faces(m);
        for (size_t i = 0; i < nf; i++) {
            f[3 * i] = t[3 * i];
            f[3 * i + 1] = t[3 * i + 2];
            f[3 * i + 2] = t[3 * i + 1];
        }
        sl2_mesh *mr = NULL;
        sl2_mesh_from_arrays(n, sl2_mesh_positions(m), nf, f, NULL, &mr, NULL);
        double *H = malloc(n * sizeof(double));
        sl2_mean_curvature(mr, H, &err);
        double mean = 0;
        for (size_t i = 0; i < n; i++) {
            mean += H[i] / n;
        }
        tap_near(mean, -1.0, 0.01, "reversed faces: mean H %.4f still -1", mean);
        free(H);
        free(f);
        sl2_mesh_destroy(mr);
        sl2_mesh_destroy(m);
    }
    /* open cylinder, r = 0.5: H = -1/(2r) = -1 away from the rims */
    {
        double r = 0.5;
        sl2_mesh *m = gen_cylinder(64, 40, r, 2.0);
        tap_ok(m != NULL, "cylinder builds");
        size_t n = sl2_mesh_vertex_count(m);
        const double *x = sl2_mesh_positions(m);
        double *H = malloc(n * sizeof(double));
        tap_ok(sl2_mean_curvature(m, H, &err) == SL2_OK, "cylinder: curvature");
        double mx = 0, mxall = 0;
        for (size_t i = 0; i < n; i++) {
            double e = fabs(H[i] + 1 / (2 * r));
            mxall = fmax(mxall, e);
            if (fabs(x[3 * i + 2]) < 0.9) {
                mx = fmax(mx, e);
            }
        }
        /* O(h^2) discretisation error: h = 0.05 here */
        tap_ok(mx < 1e-3, "cylinder r=0.5: max |H + 1/(2r)| %.2e < 1e-3 (interior)", mx);
        tap_ok(mxall < 1e-3, "cylinder: rims (averaged from the inner ring) within %.2e", mxall);
        free(H);
        sl2_mesh_destroy(m);
    }
    /* flat plane: H = 0 */
    {
        sl2_mesh *m = gen_grid(10, 10, 1, 1);
        size_t n = sl2_mesh_vertex_count(m);
        double *H = malloc(n * sizeof(double));
        sl2_mean_curvature(m, H, &err);
        double mx = 0;
        for (size_t i = 0; i < n; i++) {
            mx = fmax(mx, fabs(H[i]));
        }
        tap_ok(mx < 1e-12, "plane: H = 0 (max %.1e)", mx);
        free(H);
        sl2_mesh_destroy(m);
    }
}

/* FreeSurfer's own curvature of fsaverage5 lh.white (lh.curv, positive in
 * sulci) against ours: same sign convention, so strongly positively correlated
 * (FreeSurfer smooths differently, so not equal). */
static void
test_curvature_freesurfer(void)
{
    sl2_mesh *m = NULL;
    sl2_error err;
    sl2_error_clear(&err);
    tap_ok(sl2_mesh_read(tap_data("fsaverage5/lh.white.off"), NULL, &m, &err) == SL2_OK,
           "fsaverage5 lh.white reads: %s", err.message);
    if (!m) {
        return;
    }
    size_t n = sl2_mesh_vertex_count(m);
    double *H = malloc(n * sizeof(double)), *c = malloc(n * sizeof(double));
    sl2_mean_curvature(m, H, &err);
    FILE *fp = fopen(tap_data("fsaverage5/lh.curv.txt"), "r");
    size_t k = 0;
    while (fp && k < n && fscanf(fp, "%lf", &c[k]) == 1) {
        k++;
    }
    if (fp) {
        fclose(fp);
    }
    tap_ok(k == n, "lh.curv has a value per vertex (%zu)", k);
    double sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
    size_t agree = 0;
    for (size_t i = 0; i < k; i++) {
        sa += H[i];
        sb += c[i];
        saa += H[i] * H[i];
        sbb += c[i] * c[i];
        sab += H[i] * c[i];
        agree += (H[i] > 0) == (c[i] > 0);
    }
    double r = (sab - sa * sb / k) / sqrt((saa - sa * sa / k) * (sbb - sb * sb / k));
    tap_ok(r > 0.8, "correlation with FreeSurfer's curv: %.3f > 0.8", r);
    tap_ok(agree > 0.85 * k, "same sign at %.1f%% of the vertices (> 85%%)", 100.0 * agree / k);
    free(H);
    free(c);
    sl2_mesh_destroy(m);
}

/* ------------------------------------------------------------ segmentation */

/* deterministic pseudo-random numbers in [0,1) */
static double
rnd(unsigned *state)
{
    *state = *state * 1103515245u + 12345u;
    return (double)((*state >> 8) & 0xffffff) / 16777216.0;
}

static void
test_segment(void)
{
    sl2_mesh *m = gen_icosphere(4, 1.0); /* 2562 vertices */
    size_t n = sl2_mesh_vertex_count(m);
    const double *x = sl2_mesh_positions(m);
    double *I = malloc(n * sizeof(double)), *u = malloc(n * sizeof(double));
    uint8_t *mask = malloc(n), *truth = malloc(n);
    int32_t *lab = malloc(n * sizeof(int32_t)), *tl = malloc(n * sizeof(int32_t));
    double *area = malloc(n * sizeof(double));
    unsigned seed = 12345;
    /* two-region image: 3 on the cap z > 0.3 (35% of the area), 1 elsewhere,
     * plus uniform noise of amplitude +-1.5 and 3% salt (values swapped to
     * the other region's level): pixel-wise thresholding misclassifies ~20% */
    size_t wrong_thresh = 0;
    for (size_t i = 0; i < n; i++) {
        truth[i] = x[3 * i + 2] > 0.3;
        I[i] = (truth[i] ? 3.0 : 1.0) + 3.0 * (rnd(&seed) - 0.5);
        if (rnd(&seed) < 0.03) {
            I[i] = truth[i] ? 1.0 : 3.0;
        }
        wrong_thresh += (I[i] > 2.0) != truth[i];
    }
    sl2_segment_result res;
    sl2_error err;
    sl2_error_clear(&err);
    sl2_segment_opts so;
    sl2_segment_opts_init(&so);
    /* mu: the cap (area 0.35, boundary 1.7 on the unit-area sphere) needs
     * mu > ~3 to pay for its boundary; an isolated vertex (area ~4e-4,
     * boundary ~0.08) needs mu > ~100 to survive, so mu = 20 keeps the cap
     * and removes the salt */
    so.mu = 20;
    tap_ok(sl2_segment_chan_vese(m, I, &so, u, mask, &res, &err) == SL2_OK, "Chan-Vese runs: %s",
           err.message);
    size_t wrong = 0;
    double umin = 1, umax = 0;
    for (size_t i = 0; i < n; i++) {
        wrong += mask[i] != truth[i];
        umin = fmin(umin, u[i]);
        umax = fmax(umax, u[i]);
    }
    tap_diag("thresholding alone: %zu of %zu wrong; Chan-Vese: %zu wrong, c1 %.3f c2 %.3f, "
             "%d iterations, area %.3f", wrong_thresh, n, wrong, res.c1, res.c2, res.iterations,
             res.mask_area);
    tap_ok(wrong_thresh > n / 10, "the noise is strong: thresholding misses %zu > 10%%", wrong_thresh);
    /* the boundary ring of the cap is ~2.5% of the vertices; allow it */
    tap_ok(wrong < n / 40, "Chan-Vese recovers the cap: %zu of %zu vertices wrong (< 2.5%%)", wrong, n);
    tap_ok(umin >= 0 && umax <= 1, "u stays in [0,1]");
    tap_ok(res.c1 > res.c2, "mask is the region of the larger mean (c1 %.2f > c2 %.2f)", res.c1, res.c2);
    /* the cap's area fraction: (1 - 0.3)/2 = 0.35 */
    tap_near(res.mask_area, 0.35, 0.02, "mask area fraction %.3f ~ 0.35", res.mask_area);
    /* invariance: scaling the mesh and affinely rescaling the image change nothing */
    {
        size_t nf = sl2_mesh_face_count(m);
        double *x5 = malloc(3 * n * sizeof(double));
        int64_t *f = malloc(3 * nf * sizeof(int64_t));
        for (size_t i = 0; i < 3 * n; i++) {
            x5[i] = 5 * x[i] + 1;
        }
        for (size_t i = 0; i < 3 * nf; i++) {
            f[i] = sl2_mesh_faces(m)[i];
        }
        sl2_mesh *m5 = NULL;
        sl2_mesh_from_arrays(n, x5, nf, f, NULL, &m5, NULL);
        double *I5 = malloc(n * sizeof(double));
        for (size_t i = 0; i < n; i++) {
            I5[i] = 10 * I[i] - 7;
        }
        uint8_t *mask5 = malloc(n);
        sl2_segment_chan_vese(m5, I5, &so, NULL, mask5, NULL, &err);
        size_t diff = 0;
        for (size_t i = 0; i < n; i++) {
            diff += mask5[i] != mask[i];
        }
        tap_ok(diff <= n / 500, "scaled mesh + affine image: same mask (%zu differ)", diff);
        free(mask5);
        free(I5);
        free(x5);
        free(f);
        sl2_mesh_destroy(m5);
    }
    /* components: caps at both poles -> 2 regions of equal area */
    for (size_t i = 0; i < n; i++) {
        mask[i] = fabs(x[3 * i + 2]) > 0.5;
    }
    size_t nc = 0;
    tap_ok(sl2_mask_components(m, mask, 0, lab, &nc, &err) == SL2_OK && nc == 2,
           "two polar caps: 2 components (%zu)", nc);
    size_t top = 0, eq = 0;
    for (size_t i = 0; i < n; i++) {
        top = x[3 * i + 2] > x[3 * top + 2] ? i : top;
        eq = fabs(x[3 * i + 2]) < fabs(x[3 * eq + 2]) ? i : eq;
    }
    bool okc = lab[top] == 1 || lab[top] == 2;
    for (size_t i = 0; i < n; i++) {
        if (!mask[i]) {
            okc &= lab[i] == 0;
        } else {
            okc &= (x[3 * i + 2] > 0) ? lab[i] == lab[top] : (lab[i] == 3 - lab[top]);
        }
    }
    tap_ok(okc, "component labels follow the caps, 0 outside");
    /* a tiny extra region is dropped by min_area_fraction */
    mask[eq] = 1; /* an equator vertex: its own component */
    sl2_mask_components(m, mask, 0, lab, &nc, &err);
    tap_ok(nc == 3 && lab[eq] == 3, "one-vertex region counted last (%zu regions, label %d)", nc,
           lab[eq]);
    sl2_mask_components(m, mask, 0.01, lab, &nc, &err);
    tap_ok(nc == 2 && lab[eq] == 0, "min_area_fraction 0.01 drops it");
    mask[eq] = 0;
    sl2_mask_components(m, mask, 0, lab, &nc, &err);
    /* assignment: target regions (two caps) vote with template labels */
    sl2_vertex_areas(m, area, &err);
    double tot = 0;
    for (size_t i = 0; i < n; i++) {
        tot += area[i];
    }
    tap_near(tot, sl2_mesh_area(m), 1e-9 * tot, "vertex areas sum to the mesh area");
    int32_t *mapv = malloc(n * sizeof(int32_t)), *out = malloc(n * sizeof(int32_t));
    for (size_t i = 0; i < n; i++) {
        mapv[i] = (int32_t)i;
        /* template: label 7 on z > 0.6 (most of the north cap), 4 on x > 0 (a
         * sliver of each cap), 0 elsewhere */
        tl[i] = x[3 * i + 2] > 0.6 ? 7 : x[3 * i] > 0.0 ? 4 : 0;
    }
    tap_ok(sl2_sulci_assign(n, lab, area, mapv, n, tl, 0.1, out, &err) == SL2_OK, "assign runs");
    int32_t north = lab[0], south = 0;
    for (size_t i = 0; i < n; i++) {
        if (lab[i] && lab[i] != north) {
            south = lab[i];
        }
    }
    (void)south;
    bool oka = true;
    for (size_t i = 0; i < n; i++) {
        if (!lab[i]) {
            oka &= out[i] == 0;
        } else if (x[3 * i + 2] > 0) {
            oka &= out[i] == 7;
        } else {
            oka &= out[i] == 4; /* south cap: half of it has x > 0 */
        }
    }
    tap_ok(oka, "north cap gets 7 (best overlap), south cap 4, outside 0");
    /* the same with label values 2e9 and 1e8 and region ids 1e6 apart: the
     * overlap table is over the values present (it was (regions+1) x
     * (largest label+1) cells, refused as too large) */
    {
        int32_t *tl2 = malloc(n * sizeof(int32_t)), *lab2 = malloc(n * sizeof(int32_t));
        int32_t *out2 = malloc(n * sizeof(int32_t));
        for (size_t i = 0; i < n; i++) {
            tl2[i] = tl[i] == 7 ? 2000000000 : tl[i] == 4 ? 100000000 : 0;
            lab2[i] = lab[i] * 1000000;
        }
        tap_ok(sl2_sulci_assign(n, lab2, area, mapv, n, tl2, 0.1, out2, &err) == SL2_OK,
               "assign with labels 2e9 and 1e8 and sparse region ids runs: %s", err.message);
        bool same = true;
        for (size_t i = 0; i < n; i++) {
            same &= out2[i] == (out[i] == 7 ? 2000000000 : out[i] == 4 ? 100000000 : 0);
        }
        tap_ok(same, "... and gives the same assignment under those values");
        free(tl2);
        free(lab2);
        free(out2);
    }
    tap_ok(sl2_sulci_assign(n, lab, area, mapv, n, tl, 0.9, out, &err) == SL2_OK, "assign, min 0.9");
    bool okb = true;
    for (size_t i = 0; i < n; i++) {
        okb &= out[i] == 0 || x[3 * i + 2] > 0;
    }
    tap_ok(okb, "min_overlap 0.9: the half-covered south cap gets 0");
    /* Dice */
    int32_t a[6] = {1, 1, 2, 0, 2, 3}, b[6] = {1, 2, 2, 0, 0, 0};
    double dice[4];
    sl2_dice(6, a, b, NULL, 4, dice);
    tap_ok(fabs(dice[0] - 2.0 / 3) < 1e-12 && fabs(dice[1] - 0.5) < 1e-12 && dice[2] == 0 &&
           dice[3] == -1, "Dice per label: 2/3, 1/2, 0, absent (-1)");
    /* the same over the truth's labels, renumbered far apart: b = 1, 2 ->
     * 7, 2000000000; a's 3 (not in the truth) counts for no label */
    {
        int32_t a2[6] = {7, 7, 2000000000, 0, 2000000000, 3}, b2[6] = {7, 2000000000, 2000000000, 0, 0, 0};
        int32_t lab2[6];
        double d2[6];
        size_t k2 = 99;
        sl2_status ds = sl2_dice_present(6, a2, b2, NULL, lab2, d2, &k2, &err);
        tap_ok(ds == SL2_OK && k2 == 2 && lab2[0] == 7 &&
                   lab2[1] == 2000000000 && fabs(d2[0] - 2.0 / 3) < 1e-12 && fabs(d2[1] - 0.5) < 1e-12,
               "Dice over the labels present: 7 -> 2/3, 2000000000 -> 1/2 (%zu labels)", k2);
    }
    /* bad input */
    I[3] = NAN;
    sl2_error_clear(&err);
    tap_ok(sl2_segment_chan_vese(m, I, &so, u, mask, NULL, &err) == SL2_EINVAL,
           "non-finite image: EINVAL (%s)", err.message);
    free(mapv);
    free(out);
    free(I);
    free(u);
    free(mask);
    free(truth);
    free(lab);
    free(tl);
    free(area);
    sl2_mesh_destroy(m);
}

/* --------------------------------------------------------- map evaluation */

static double
arc(const double *p, const double *q)
{
    double c = (p[0] * q[0] + p[1] * q[1] + p[2] * q[2]) /
               sqrt((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]) * (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]));
    return acos(c > 1 ? 1 : c < -1 ? -1 : c);
}

static void
test_evaluate(void)
{
    sl2_mesh *m = gen_icosphere(3, 1.0); /* 642 vertices */
    size_t n = sl2_mesh_vertex_count(m);
    const double *x = sl2_mesh_positions(m);
    sl2_geodesic *g = NULL;
    sl2_error err = {0};
    sl2_geodesic_build(m, NULL, &g, &err);
    double area = sl2_mesh_area(m);
    int32_t *truth = malloc(n * sizeof(int32_t)), *map = malloc(n * sizeof(int32_t));
    int32_t *sym = malloc(n * sizeof(int32_t));
    double *e = malloc(n * sizeof(double)), *es = malloc(n * sizeof(double));
    for (size_t i = 0; i < n; i++) {
        truth[i] = (int32_t)i;
        map[i] = (int32_t)i;
    }
    sl2_map_eval r;
    tap_ok(sl2_map_evaluate(g, area, n, map, NULL, NULL, truth, NULL, 1, &r, e, NULL, &err) == SL2_OK,
           "identity map evaluates");
    tap_ok(r.pairs == n && r.mean == 0 && r.max == 0 && r.curve[0] == 1 && r.curve[25] == 1,
           "identity map: error 0, curve 1 at every threshold (mean %g)", r.mean);
    /* mapped = the vertex nearest to the mirror image (x -> -x): errors known
     * from great circles; the vertex's mirror is also its symmetric truth */
    double want = 0;
    for (size_t i = 0; i < n; i++) {
        double q[3] = {-x[3 * i], x[3 * i + 1], x[3 * i + 2]};
        double best = 1e9;
        for (size_t j = 0; j < n; j++) {
            double d = arc(q, x + 3 * j);
            if (d < best) {
                best = d;
                map[i] = (int32_t)j;
            }
        }
        sym[i] = map[i];
        want += arc(x + 3 * i, x + 3 * (size_t)map[i]) / sqrt(area);
    }
    want /= n;
    for (int thr = 1; thr <= 2; thr++) {
        tap_ok(sl2_map_evaluate(g, area, n, map, NULL, NULL, truth, sym, thr, &r, e, es, &err) == SL2_OK,
               "mirror map evaluates (%d threads)", thr);
        /* the heat method underestimates long distances on this coarse sphere
         * (h = 0.15) by ~1.6% (0.8% on the 2562-vertex one) */
        tap_near(r.mean, want, 0.03 * want, "mirror map: mean %.5f = great-circle mean %.5f", r.mean,
                 want);
        tap_ok(r.mean_sym == 0 && r.curve_sym[0] == 1, "counting the symmetric image: error 0");
    }
    double e1 = e[5];
    /* within-threshold fractions agree with the per-vertex errors */
    size_t c10 = 0;
    for (size_t i = 0; i < n; i++) {
        c10 += e[i] <= 0.10 + 1e-12;
    }
    tap_near(r.curve[10], (double)c10 / n, 1e-12, "curve at 0.10 = fraction of errors <= 0.10");
    /* barycentric form: weight 1 on the truth vertex in one of its faces -> 0 */
    size_t nf = sl2_mesh_face_count(m);
    const int32_t *tri = sl2_mesh_faces(m);
    int32_t *mt = malloc(n * sizeof(int32_t));
    double *bw = calloc(3 * n, sizeof(double));
    for (size_t t = 0; t < nf; t++) {
        for (int k = 0; k < 3; k++) {
            mt[tri[3 * t + k]] = (int32_t)t;
            bw[3 * (size_t)tri[3 * t + k]] = 0;
        }
    }
    for (size_t i = 0; i < n; i++) {
        const int32_t *v = tri + 3 * (size_t)mt[i];
        for (int k = 0; k < 3; k++) {
            bw[3 * i + k] = (v[k] == (int32_t)i);
        }
    }
    tap_ok(sl2_map_evaluate(g, area, n, NULL, mt, bw, truth, NULL, 1, &r, e, NULL, &err) == SL2_OK &&
           r.mean == 0, "barycentric points on the true vertex: error 0");
    /* unknown truth is skipped */
    for (size_t i = 0; i < n; i += 2) {
        truth[i] = -1;
    }
    sl2_map_evaluate(g, area, n, map, NULL, NULL, truth, NULL, 1, &r, e, NULL, &err);
    tap_ok(r.pairs == n / 2 && e[0] == -1 && e[5] == e1, "unknown truths skipped (%zu pairs)", r.pairs);
    truth[1] = (int32_t)n;
    sl2_error_clear(&err);
    tap_ok(sl2_map_evaluate(g, area, n, map, NULL, NULL, truth, NULL, 1, &r, e, NULL, &err) == SL2_EINVAL,
           "true vertex out of range: EINVAL (%s)", err.message);
    free(mt);
    free(bw);
    free(truth);
    free(map);
    free(sym);
    free(e);
    free(es);
    sl2_geodesic_destroy(g);
    sl2_mesh_destroy(m);
}

/* ------------------------------------------------------------------ export */

static void
test_export(void)
{
    sl2_mesh *m = gen_icosphere(2, 1.0);
    size_t n = sl2_mesh_vertex_count(m), nf = sl2_mesh_face_count(m);
    uint8_t *rgb = malloc(3 * n);
    int32_t *lab = malloc(n * sizeof(int32_t));
    for (size_t i = 0; i < n; i++) {
        lab[i] = (int32_t)(i % 7);
    }
    sl2_color_labels(n, lab, rgb);
    tap_ok(rgb[0] == 200 && rgb[1] == 200 && rgb[2] == 200, "label 0 is grey");
    bool distinct = true;
    for (int a = 1; a < 7; a++) {
        for (int b = a + 1; b < 7; b++) {
            if (!memcmp(rgb + 3 * a, rgb + 3 * b, 3)) {
                distinct = false;
            }
        }
    }
    tap_ok(distinct, "labels 1..6 get distinct colours");
    char path[] = "/tmp/sl2_test_export_XXXXXX.ply";
    int fd = mkstemps(path, 4);
    tap_ok(fd >= 0, "temp file");
    close(fd);
    sl2_error err = {0};
    tap_ok(sl2_ply_write_colored(path, m, rgb, &err) == SL2_OK, "PLY written");
    size_t size;
    char *buf = tap_slurp(path, &size);
    const char *end = strstr(buf, "end_header\n");
    tap_ok(end != NULL, "PLY header ends");
    size_t hdr = (size_t)(end - buf) + 11;
    char want[64];
    snprintf(want, sizeof(want), "element vertex %zu\n", n);
    tap_ok(strstr(buf, want) != NULL, "header declares %zu vertices", n);
    tap_ok(size == hdr + 15 * n + 13 * nf, "file size %zu = header + 15 B/vertex + 13 B/face", size);
    /* the colours read back */
    bool same = true;
    for (size_t i = 0; i < n; i++) {
        if (memcmp(buf + hdr + 15 * i + 12, rgb + 3 * i, 3)) {
            same = false;
        }
    }
    tap_ok(same, "every vertex colour reads back");
    free(buf);
    /* the mesh reads back through specl2's own reader */
    sl2_mesh *back = NULL;
    sl2_error_clear(&err);
    sl2_status st = sl2_mesh_read(path, NULL, &back, &err);
    tap_ok(st == SL2_OK, "PLY reads back through sl2_mesh_read: %s", err.message);
    if (back) {
        tap_ok(sl2_mesh_vertex_count(back) == n && sl2_mesh_face_count(back) == nf,
               "same vertex and face counts");
        double dmax = 0;
        for (size_t i = 0; i < 3 * n; i++) {
            dmax = fmax(dmax, fabs(sl2_mesh_positions(back)[i] - sl2_mesh_positions(m)[i]));
        }
        tap_ok(dmax < 1e-6, "positions agree to float precision (%.1e)", dmax);
    }
    sl2_mesh_destroy(back);
    remove(path);
    /* scalar colour map: diverging, symmetric, white at 0 */
    double v[5] = {-2, -1, 0, 1, 2};
    uint8_t c[15];
    sl2_color_scalar(5, v, c);
    tap_ok(c[6] == 255 && c[7] == 255 && c[8] == 255, "0 is white");
    tap_ok(c[12] == 255 && c[13] < 10 && c[0] < 10 && c[2] == 255, "+max red, -max blue");
    /* map colours: identity map reproduces the colours */
    uint8_t *pos = malloc(3 * n), *out = malloc(3 * n);
    sl2_color_positions(n, sl2_mesh_positions(m), pos);
    int32_t *id = malloc(n * sizeof(int32_t));
    for (size_t i = 0; i < n; i++) {
        id[i] = (int32_t)i;
    }
    tap_ok(sl2_color_map_target(m, n, id, pos, out, &err) == SL2_OK && !memcmp(pos, out, 3 * n),
           "identity map: target colours equal the source colours");
    /* a map reaching only vertex 0: every vertex filled with its colour */
    memset(id, 0, n * sizeof(int32_t));
    sl2_color_map_target(m, 1, id, pos, out, &err);
    bool all = true;
    for (size_t i = 0; i < n; i++) {
        all &= !memcmp(out + 3 * i, pos, 3);
    }
    tap_ok(all, "unreached target vertices are filled from reached ones");
    id[0] = (int32_t)n;
    sl2_error_clear(&err);
    tap_ok(sl2_color_map_target(m, 1, id, pos, out, &err) == SL2_EINVAL, "map out of range: EINVAL");
    free(id);
    free(pos);
    free(out);
    free(rgb);
    free(lab);
    sl2_mesh_destroy(m);
}

int
main(void)
{
    test_geodesic_sphere();
    test_geodesic_plane();
    test_geodesic_obtuse();
    test_geodesic_chord();
    test_geodesic_intrinsic();
    test_geodesic_scale();
    test_curvature();
    test_curvature_freesurfer();
    test_segment();
    test_evaluate();
    test_export();
    return tap_done();
}
