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
    sl2_error err;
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

/* --------------------------------------------------------------- curvature */

static void
test_curvature(void)
{
    sl2_error err;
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
    sl2_error err;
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
    test_curvature();
    test_curvature_freesurfer();
    test_export();
    return tap_done();
}
