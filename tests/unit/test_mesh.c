/* Validation of triangle soups (sl2_mesh_from_arrays): every error pins its
 * exact message and place; tolerated conditions produce counted warnings;
 * topology (edges, boundary loops, genus, orientability) on known surfaces. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/sl2.h"
#include "sl2/alloc_test.h"
#include "tap.h"

static const double tet_v[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
static const int64_t tet_f[] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};

static void
expect_error(size_t nv, const double *v, size_t nf, const int64_t *f, sl2_status code,
             const char *where, const char *msg, const char *what)
{
    sl2_error err;
    sl2_error_clear(&err);
    sl2_mesh *m = NULL;
    sl2_status s = sl2_mesh_from_arrays(nv, v, nf, f, NULL, &m, &err);
    tap_ok(s == code && m == NULL, "%s: status %s", what, sl2_status_name(s));
    tap_str(err.where, where, "%s: where", what);
    tap_str(err.message, msg, "%s: message", what);
    sl2_mesh_destroy(m);
}

/* Torus grid nu x nv (genus 1) or Moebius strip (nu x 2 quads with a twist). */
static void
torus(int nu, int nv, double **v, int64_t **f, size_t *nvert, size_t *nface)
{
    *nvert = (size_t)(nu * nv);
    *nface = (size_t)(2 * nu * nv);
    *v = malloc(3 * *nvert * sizeof(double));
    *f = malloc(3 * *nface * sizeof(int64_t));
    for (int i = 0; i < nu; i++) {
        for (int j = 0; j < nv; j++) {
            double a = 2 * M_PI * i / nu, b = 2 * M_PI * j / nv;
            double *p = *v + 3 * (i * nv + j);
            p[0] = (2 + cos(b)) * cos(a);
            p[1] = (2 + cos(b)) * sin(a);
            p[2] = sin(b);
            int64_t q00 = i * nv + j, q10 = ((i + 1) % nu) * nv + j, q01 = i * nv + (j + 1) % nv,
                    q11 = ((i + 1) % nu) * nv + (j + 1) % nv;
            int64_t *t = *f + 6 * (i * nv + j);
            t[0] = q00; t[1] = q10; t[2] = q11;
            t[3] = q00; t[4] = q11; t[5] = q01;
        }
    }
}

int
main(void)
{
    sl2_error err;
    sl2_mesh *m = NULL;

    /* a valid closed tetrahedron */
    sl2_error_clear(&err);
    tap_ok(sl2_mesh_from_arrays(4, tet_v, 4, tet_f, NULL, &m, &err) == SL2_OK, "tetrahedron builds");
    tap_ok(sl2_mesh_vertex_count(m) == 4 && sl2_mesh_face_count(m) == 4, "tetrahedron counts");
    tap_ok(sl2_mesh_edge_count(m) == 6 && sl2_mesh_boundary_edges(m) == 0, "tetrahedron edges");
    tap_ok(sl2_mesh_genus(m) == 0 && sl2_mesh_orientable(m), "tetrahedron genus 0, orientable");
    tap_near(sl2_mesh_area(m), 1.5 + sqrt(3) / 2, 1e-14, "tetrahedron area");
    tap_ok(sl2_mesh_warning_count(m) == 0, "tetrahedron has no warnings");
    sl2_mesh_destroy(m);

    /* errors, each with its exact message */
    int64_t bad[] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 1043};
    expect_error(4, tet_v, 4, bad, SL2_EMESH, "face 3", "face 3 uses vertex 1043 but the mesh has 4 vertices", "index out of range");
    int64_t neg[] = {0, 2, 1, 0, -3, 3, 0, 3, 2, 1, 2, 3};
    expect_error(4, tet_v, 4, neg, SL2_EMESH, "face 1", "face 1 uses vertex -3; vertex indices start at 0", "negative index");
    int64_t rep[] = {0, 2, 1, 0, 1, 3, 0, 3, 3, 1, 2, 3};
    expect_error(4, tet_v, 4, rep, SL2_EMESH, "face 2", "face 2 uses vertex 3 twice; a face needs 3 distinct vertices: remove it, or drop such faces (--drop-degenerate)", "repeated vertex");
    double flat[] = {0, 0, 0, 1, 0, 0, 2, 0, 0, 0, 0, 1};
    int64_t ff[] = {0, 3, 1, 0, 1, 2, 1, 3, 2};
    expect_error(4, flat, 3, ff, SL2_EMESH, "face 1", "face 1 has zero area (vertices 0, 1, 2 are collinear or coincide); remove it or fix the coordinates, or drop such faces (--drop-degenerate)", "zero area");
    int64_t dup[] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3, 3, 1, 0};
    expect_error(4, tet_v, 5, dup, SL2_EMESH, "face 4", "face 4 repeats face 1 (vertices 3, 1, 0); remove the duplicate, or drop repeats (--drop-degenerate)", "duplicate face");
    expect_error(4, tet_v, 0, tet_f, SL2_EMESH, "", "the mesh has no faces (4 vertices); specl2 needs a triangulated surface, not a point cloud", "no faces");
    double nanv[] = {0, 0, 0, 1, 0, 0, 0, NAN, 0, 0, 0, 1};
    expect_error(4, nanv, 4, tet_f, SL2_EMESH, "vertex 2", "vertex 2 has a non-finite coordinate (0, nan, 0); fix or remove it", "non-finite");

    /* drop_degenerate: the tetrahedron's four faces with, before and
     * between them, a face with a repeated vertex (input face 0), a
     * zero-area face (face 2: vertices 0, 1 and a fifth vertex on their
     * line) and a repeat of face 1 in another order (face 5) */
    {
        const double dv[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 2, 0, 0};
        const int64_t df[] = {1, 1, 2, 0, 2, 1, 0, 1, 4, 0, 1, 3, 0, 3, 2, 2, 0, 1, 1, 2, 3};
        sl2_mesh_opts o;
        sl2_mesh_opts_init(&o);
        tap_ok(!o.drop_degenerate, "drop_degenerate is off by default");
        sl2_error_clear(&err);
        tap_ok(sl2_mesh_from_arrays(5, dv, 7, df, &o, &m, &err) == SL2_EMESH && !m, "without it: an error");
        tap_str(err.message, "face 0 uses vertex 1 twice; a face needs 3 distinct vertices: remove it, or drop such faces (--drop-degenerate)",
                "... naming the first bad face and the option");
        o.drop_degenerate = true;
        sl2_error_clear(&err);
        tap_ok(sl2_mesh_from_arrays(5, dv, 7, df, &o, &m, &err) == SL2_OK, "with it: the mesh builds");
        tap_ok(m && sl2_mesh_face_count(m) == 4 && sl2_mesh_vertex_count(m) == 4 && sl2_mesh_genus(m) == 0,
               "the closed tetrahedron is left (4 faces, 4 vertices, genus 0)");
        bool nums = m && sl2_mesh_triangle_input_index(m, 0) == 1 && sl2_mesh_triangle_input_index(m, 1) == 3 &&
                    sl2_mesh_triangle_input_index(m, 2) == 4 && sl2_mesh_triangle_input_index(m, 3) == 6;
        tap_ok(nums, "its triangles keep their input numbers 1, 3, 4, 6");
        tap_ok(m && sl2_mesh_input_face_count(m) == 7, "the input's 7 faces are known");
        tap_str(m && sl2_mesh_warning_count(m) > 0 ? sl2_mesh_warning(m, 0) : "",
                "dropped 3 faces (first: face 0): 2 with a repeated vertex or zero area, 1 repeating an earlier face",
                "the first warning counts what was dropped");
        sl2_mesh_destroy(m);
        m = NULL;
        /* out-of-range indices stay errors */
        const int64_t oor[] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 1043};
        sl2_error_clear(&err);
        tap_ok(sl2_mesh_from_arrays(4, tet_v, 4, oor, &o, &m, &err) == SL2_EMESH && !m, "an index out of range is still an error");
        tap_str(err.message, "face 3 uses vertex 1043 but the mesh has 4 vertices", "... with its message");
        /* nothing left */
        const int64_t all[] = {0, 0, 1, 1, 2, 2};
        sl2_error_clear(&err);
        tap_ok(sl2_mesh_from_arrays(4, tet_v, 2, all, &o, &m, &err) == SL2_EMESH && !m, "every face degenerate: an error");
    }

    /* two components: error, or keep the largest */
    double two_v[3 * 12];
    int64_t two_f[4 * 3 + 4 * 3];
    for (int i = 0; i < 12; i++) {
        two_v[i] = tet_v[i];
        two_v[12 + i] = tet_v[i] + 5;
        two_v[24 + i] = tet_v[i] * 3 - 9;
    }
    for (int i = 0; i < 12; i++) {
        two_f[i] = tet_f[i] + 4;
        two_f[12 + i] = tet_f[i] + 8;
    }
    /* second copy of 4 faces uses vertices 8..11; add one more triangle so sizes differ */
    expect_error(12, two_v, 8, two_f, SL2_EMESH, "",
                 "the mesh has 2 connected components (sizes 4, 4 vertices); the spectrum needs one: keep the largest (--largest-component) or send each part separately",
                 "two components");
    sl2_mesh_opts o;
    sl2_mesh_opts_init(&o);
    o.largest_component = true;
    sl2_error_clear(&err);
    tap_ok(sl2_mesh_from_arrays(12, two_v, 8, two_f, &o, &m, &err) == SL2_OK, "largest_component keeps one");
    tap_ok(sl2_mesh_vertex_count(m) == 4 && sl2_mesh_input_vertex_count(m) == 12, "kept 4 of 12 input vertices");
    tap_ok(sl2_mesh_input_index(m, 0) == 4 && sl2_mesh_compact_index(m, 4) == 0 && sl2_mesh_compact_index(m, 0) == -1 && sl2_mesh_compact_index(m, 9) == -1,
           "index maps: ties keep the component with the lowest vertex");
    tap_ok(sl2_mesh_face_count(m) == 4 && sl2_mesh_triangle_input_index(m, 3) == 3, "kept triangles keep their input numbers");
    tap_ok(sl2_mesh_warning_count(m) == 2, "two warnings (unused vertices, dropped component)");
    tap_str(sl2_mesh_warning(m, 0), "4 vertices are not used by any face and were dropped; per-vertex outputs stay indexed like the input", "unused warning");
    tap_str(sl2_mesh_warning(m, 1), "kept the largest of 2 connected components (4 of 8 vertices); 4 vertices of the other components were dropped", "component warning");
    sl2_mesh_destroy(m);

    /* boundary: a square of two triangles */
    double sq[] = {0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0};
    int64_t sqf[] = {0, 1, 2, 0, 2, 3};
    sl2_error_clear(&err);
    tap_ok(sl2_mesh_from_arrays(4, sq, 2, sqf, NULL, &m, &err) == SL2_OK, "square builds");
    tap_ok(sl2_mesh_boundary_edges(m) == 4 && sl2_mesh_boundary_loops(m) == 1 && sl2_mesh_genus(m) == 0, "square: 4 boundary edges, 1 loop, genus 0");
    tap_str(sl2_mesh_warning(m, 0), "the surface has 4 boundary edges in 1 loop; Neumann boundary conditions are used", "boundary warning");
    sl2_mesh_destroy(m);

    /* inconsistent orientation: flip one face of the tetrahedron */
    int64_t flip[] = {0, 1, 2, 0, 1, 3, 0, 3, 2, 1, 2, 3};
    sl2_error_clear(&err);
    tap_ok(sl2_mesh_from_arrays(4, tet_v, 4, flip, NULL, &m, &err) == SL2_OK, "flipped face tolerated");
    tap_str(sl2_mesh_warning(m, 0), "1 face has inconsistent orientation with its neighbours (3 edges); the spectrum does not depend on it", "orientation warning");
    tap_ok(sl2_mesh_orientable(m) && sl2_mesh_genus(m) == 0, "still orientable");
    sl2_mesh_destroy(m);

    /* torus: genus 1 */
    double *tv;
    int64_t *tf;
    size_t tnv, tnf;
    torus(12, 8, &tv, &tf, &tnv, &tnf);
    sl2_error_clear(&err);
    tap_ok(sl2_mesh_from_arrays(tnv, tv, tnf, tf, NULL, &m, &err) == SL2_OK, "torus builds");
    tap_ok(sl2_mesh_genus(m) == 1 && sl2_mesh_boundary_edges(m) == 0, "torus genus 1");
    sl2_mesh_destroy(m);
    free(tv);
    free(tf);

    /* Moebius strip: non-orientable, one boundary loop */
    {
        int nu = 12;
        double mv[3 * 24];
        int64_t mf[6 * 12];
        for (int i = 0; i < nu; i++) {
            double a = 2 * M_PI * i / nu;
            for (int s = 0; s < 2; s++) {
                double w = s ? 0.3 : -0.3;
                double *p = mv + 3 * (2 * i + s);
                p[0] = (1 + w * cos(a / 2)) * cos(a);
                p[1] = (1 + w * cos(a / 2)) * sin(a);
                p[2] = w * sin(a / 2);
            }
        }
        for (int i = 0; i < nu; i++) {
            int64_t a0 = 2 * i, a1 = 2 * i + 1, b0, b1;
            if (i + 1 < nu) {
                b0 = 2 * (i + 1);
                b1 = 2 * (i + 1) + 1;
            } else { /* the twist */
                b0 = 1;
                b1 = 0;
            }
            int64_t *t = mf + 6 * i;
            t[0] = a0; t[1] = b0; t[2] = b1;
            t[3] = a0; t[4] = b1; t[5] = a1;
        }
        sl2_error_clear(&err);
        tap_ok(sl2_mesh_from_arrays(24, mv, 24, mf, NULL, &m, &err) == SL2_OK, "moebius builds");
        tap_ok(!sl2_mesh_orientable(m) && sl2_mesh_genus(m) == -1, "moebius non-orientable");
        tap_ok(sl2_mesh_boundary_loops(m) == 1 && sl2_mesh_boundary_edges(m) == 24, "moebius: one boundary loop of 24 edges");
        sl2_mesh_destroy(m);
    }

    /* limits */
    sl2_mesh_opts_init(&o);
    o.max_vertices = 3;
    sl2_error_clear(&err);
    tap_ok(sl2_mesh_from_arrays(4, tet_v, 4, tet_f, &o, &m, &err) == SL2_ELIMIT, "vertex limit");
    tap_str(err.message, "the mesh has 4 vertices and 4 faces but the limits are 3 and 10000000; decimate it or raise the limits", "limit message");

    /* allocation failures: every one reported as ENOMEM, none crashes */
    int ok = 1;
    for (int64_t k = 0; k < 60; k++) {
        sl2_error_clear(&err);
        sl2_test_fail_alloc_after(k);
        sl2_status s = sl2_mesh_from_arrays(tnv ? 4 : 4, tet_v, 4, flip, NULL, &m, &err);
        sl2_test_fail_alloc_after(-1);
        if (s == SL2_OK) {
            sl2_mesh_destroy(m);
            break;
        }
        if (s != SL2_ENOMEM || m != NULL) {
            ok = 0;
        }
    }
    tap_ok(ok, "each failed allocation gives SL2_ENOMEM and no mesh");
    return tap_done();
}
