/* tests/unit/test_surface_sulci.c: sulci identification (paper section 5) on
 * a synthetic template/target pair with known sulci.
 *
 * The surface: an ellipsoid (semi-axes 1, 0.75, 0.55: no repeated low
 * eigenvalues) with four Gaussian dimples (concave "sulci") at asymmetric
 * places. Truth: sulcus k is the concave region around dimple centre k.
 *  - invariance: the target is the template rotated, scaled, translated and
 *    vertex-re-ordered; the transferred labels must equal the template's on
 *    corresponding vertices (Dice 1);
 *  - transfer across meshes: the target is the same shape on a coarser
 *    icosphere (different vertices and faces, also rotated); every target
 *    sulcal region must receive the label of the dimple it contains. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/sl2.h"
#include "sl2/surface.h"
#include "tap.h"
#include "surf_gen.h"

static const double centre[4][3] = {
    {0.80, 0.50, 0.33}, {-0.30, 0.90, -0.30}, {0.10, -0.60, 0.79}, {-0.70, -0.40, -0.59}};

/* unit-sphere point p -> dimpled ellipsoid point */
static void
shape_map(const double *p, double *out)
{
    double r = 1;
    for (int k = 0; k < 4; k++) {
        double c[3], cl = 0;
        for (int d = 0; d < 3; d++) {
            cl += centre[k][d] * centre[k][d];
        }
        cl = sqrt(cl);
        double d2 = 0;
        for (int d = 0; d < 3; d++) {
            c[d] = centre[k][d] / cl;
            d2 += (p[d] - c[d]) * (p[d] - c[d]);
        }
        r -= 0.12 * exp(-d2 / (0.28 * 0.28));
    }
    out[0] = 1.0 * r * p[0];
    out[1] = 0.75 * r * p[1];
    out[2] = 0.55 * r * p[2];
}

/* the dimpled ellipsoid on a level-`level` icosphere, optionally rotated
 * (about a fixed axis), scaled, translated and with vertices permuted by
 * perm (new index of old vertex i is perm[i]); sphere_pos: unit-sphere
 * position of each output vertex (for the truth) */
static sl2_mesh *
make_shape(int level, bool move, int32_t **perm_out, double **sphere_pos)
{
    sl2_mesh *s = gen_icosphere(level, 1.0);
    size_t n = sl2_mesh_vertex_count(s), nf = sl2_mesh_face_count(s);
    const double *x = sl2_mesh_positions(s);
    int32_t *perm = malloc(n * sizeof(int32_t));
    for (size_t i = 0; i < n; i++) {
        perm[i] = (int32_t)i;
    }
    if (move) { /* deterministic shuffle */
        unsigned st = 777;
        for (size_t i = n - 1; i > 0; i--) {
            st = st * 1103515245u + 12345u;
            size_t j = (st >> 8) % (i + 1);
            int32_t t = perm[i];
            perm[i] = perm[j];
            perm[j] = t;
        }
    }
    double *y = malloc(3 * n * sizeof(double)), *sp = malloc(3 * n * sizeof(double));
    /* rotation by 0.7 rad about (1,2,3)/|.| (Rodrigues), scale 3, shift */
    double ax[3] = {1 / sqrt(14.0), 2 / sqrt(14.0), 3 / sqrt(14.0)}, th = move ? 0.7 : 0;
    double c = cos(th), sn = sin(th), R[3][3];
    for (int a = 0; a < 3; a++) {
        for (int b = 0; b < 3; b++) {
            R[a][b] = (a == b ? c : 0) + (1 - c) * ax[a] * ax[b];
        }
    }
    R[0][1] -= sn * ax[2];
    R[0][2] += sn * ax[1];
    R[1][0] += sn * ax[2];
    R[1][2] -= sn * ax[0];
    R[2][0] -= sn * ax[1];
    R[2][1] += sn * ax[0];
    double scale = move ? 3.0 : 1.0;
    for (size_t i = 0; i < n; i++) {
        double q[3];
        shape_map(x + 3 * i, q);
        double *o = y + 3 * (size_t)perm[i];
        for (int a = 0; a < 3; a++) {
            o[a] = scale * (R[a][0] * q[0] + R[a][1] * q[1] + R[a][2] * q[2]) + (move ? 5.0 : 0);
            sp[3 * (size_t)perm[i] + a] = x[3 * i + a];
        }
    }
    int64_t *f = malloc(3 * nf * sizeof(int64_t));
    for (size_t t = 0; t < 3 * nf; t++) {
        f[t] = perm[sl2_mesh_faces(s)[t]];
    }
    sl2_mesh *m = NULL;
    sl2_mesh_from_arrays(n, y, nf, f, NULL, &m, NULL);
    free(y);
    free(f);
    sl2_mesh_destroy(s);
    *perm_out = perm;
    *sphere_pos = sp;
    return m;
}

static sl2_embed *
embed_of(const sl2_mesh *m, int n)
{
    sl2_operator *op = NULL;
    sl2_eigen *e = NULL;
    sl2_embed *em = NULL;
    sl2_error err;
    sl2_error_clear(&err);
    sl2_eigen_opts eo;
    sl2_eigen_opts_init(&eo);
    eo.k = n + 2;
    if (sl2_operator_build(m, NULL, &op, &err) == SL2_OK &&
        sl2_eigen_solve(op, &eo, &e, &err) == SL2_OK) {
        sl2_embed_build(m, e, n, &em, &err);
    }
    if (!em) {
        tap_diag("embedding failed: %s", err.message);
    }
    sl2_operator_destroy(op);
    sl2_eigen_destroy(e);
    return em;
}

/* label of each vertex: the dimple whose region contains it, by the
 * template's own segmentation: region r gets k+1 if it contains the vertex
 * nearest to centre k (on the unit sphere) */
static int
truth_labels(const sl2_mesh *m, const double *sp, const sl2_sulci_opts *so, int32_t *lab)
{
    size_t n = sl2_mesh_vertex_count(m);
    double *H = malloc(n * sizeof(double));
    uint8_t *mask = malloc(n);
    int32_t *reg = malloc(n * sizeof(int32_t));
    sl2_error err = {0};
    size_t nreg = 0;
    sl2_mean_curvature(m, H, &err);
    sl2_segment_chan_vese(m, H, &so->segment, NULL, mask, NULL, &err);
    sl2_mask_components(m, mask, so->min_region, reg, &nreg, &err);
    int32_t map[64] = {0};
    int found = 0;
    for (int k = 0; k < 4; k++) {
        double cl = sqrt(centre[k][0] * centre[k][0] + centre[k][1] * centre[k][1] +
                         centre[k][2] * centre[k][2]);
        size_t best = 0;
        double bd = 1e9;
        for (size_t i = 0; i < n; i++) {
            double d = 0;
            for (int a = 0; a < 3; a++) {
                d += (sp[3 * i + a] - centre[k][a] / cl) * (sp[3 * i + a] - centre[k][a] / cl);
            }
            if (d < bd) {
                bd = d;
                best = i;
            }
        }
        if (reg[best] > 0 && reg[best] < 64 && map[reg[best]] == 0) {
            map[reg[best]] = k + 1;
            found++;
        }
    }
    for (size_t i = 0; i < n; i++) {
        lab[i] = (reg[i] > 0 && reg[i] < 64) ? map[reg[i]] : 0;
    }
    tap_diag("%zu vertices: %zu sulcal regions, %d hold a dimple centre", n, nreg, found);
    free(H);
    free(mask);
    free(reg);
    return found;
}

/* ZoomOut from a map that is off by one edge everywhere recovers the
 * vertex permutation of a moved copy */
static void
test_refine(void)
{
    int32_t *pa, *pb;
    double *sa, *sb;
    sl2_mesh *a = make_shape(3, false, &pa, &sa), *b = make_shape(3, true, &pb, &sb);
    size_t n = sl2_mesh_vertex_count(a);
    sl2_operator *oa = NULL, *ob = NULL;
    sl2_eigen *ea = NULL, *eb = NULL;
    sl2_error err;
    sl2_error_clear(&err);
    sl2_eigen_opts eo;
    sl2_eigen_opts_init(&eo);
    eo.k = 40;
    tap_ok(sl2_operator_build(a, NULL, &oa, &err) == SL2_OK && sl2_eigen_solve(oa, &eo, &ea, &err) == SL2_OK &&
           sl2_operator_build(b, NULL, &ob, &err) == SL2_OK && sl2_eigen_solve(ob, &eo, &eb, &err) == SL2_OK,
           "refine: eigen-systems (k = 40)");
    int32_t *init = malloc(n * sizeof(int32_t)), *out = malloc(n * sizeof(int32_t));
    const int32_t *F = sl2_mesh_faces(a);
    for (size_t t = 0; t < sl2_mesh_face_count(a); t++) {
        for (int k = 0; k < 3; k++) {
            init[F[3 * t + k]] = pb[F[3 * t + (k + 1) % 3]]; /* the image of a neighbour */
        }
    }
    double *w = malloc(n * sizeof(double));
    sl2_vertex_areas(a, w, &err);
    double tot = 0;
    for (size_t i = 0; i < n; i++) {
        tot += w[i];
    }
    for (size_t i = 0; i < n; i++) {
        w[i] /= tot;
    }
    size_t right0 = 0, right = 0;
    for (size_t i = 0; i < n; i++) {
        right0 += init[i] == pb[i];
    }
    tap_ok(sl2_map_refine_zoomout(ea, w, eb, init, 6, 36, 2, out, &err) == SL2_OK, "ZoomOut runs: %s",
           err.message);
    for (size_t i = 0; i < n; i++) {
        right += out[i] == pb[i];
    }
    tap_ok(right0 == 0 && right > 0.95 * n,
           "ZoomOut: exact vertex for %zu of %zu (from %zu): the permutation is recovered", right, n,
           right0);
    sl2_error_clear(&err);
    tap_ok(sl2_map_refine_zoomout(ea, w, eb, init, 6, 80, 2, out, &err) == SL2_EINVAL,
           "k1 beyond the eigenpairs: EINVAL (%s)", err.message);
    free(init);
    free(out);
    free(w);
    free(pa);
    free(pb);
    free(sa);
    free(sb);
    sl2_operator_destroy(oa);
    sl2_operator_destroy(ob);
    sl2_eigen_destroy(ea);
    sl2_eigen_destroy(eb);
    sl2_mesh_destroy(a);
    sl2_mesh_destroy(b);
}

/* a progress hook that counts its calls and cancels at call cancel_at (0: never) */
typedef struct prog {
    int calls, cancel_at;
    bool out_of_range;
} prog;

static int
prog_cb(void *user, double fraction)
{
    prog *p = user;
    p->calls++;
    p->out_of_range |= !(fraction >= 0 && fraction <= 1);
    return p->cancel_at > 0 && p->calls >= p->cancel_at;
}

int
main(void)
{
    const int n = 12;
    sl2_sulci_opts so;
    sl2_sulci_opts_init(&so);
    so.n = n;
    so.threads = 2;
    so.segment.mu = 20; /* dimples are ~0.1 of the unit-area length: see test_surface.c */
    so.min_region = 0.005;
    int32_t *p0, *p1, *p2;
    double *s0, *s1, *s2;
    sl2_mesh *tm = make_shape(4, false, &p0, &s0);
    sl2_mesh *cp = make_shape(4, true, &p1, &s1);
    sl2_mesh *co = make_shape(3, true, &p2, &s2);
    size_t nt = sl2_mesh_vertex_count(tm), nc = sl2_mesh_vertex_count(co);
    int32_t *tl = malloc(nt * sizeof(int32_t));
    tap_ok(truth_labels(tm, s0, &so, tl) == 4, "template: the four dimples are four sulcal regions");
    sl2_embed *et = embed_of(tm, n), *ec = embed_of(cp, n), *eo = embed_of(co, n);
    tap_ok(et && ec && eo, "embeddings built");
    if (!et || !ec || !eo) {
        return tap_done();
    }
    /* invariance: rotated, scaled, translated, re-ordered copy */
    int32_t *out = malloc(nt * sizeof(int32_t)), *want = malloc(nt * sizeof(int32_t));
    sl2_sulci_result r;
    sl2_error err;
    sl2_error_clear(&err);
    tap_ok(sl2_sulci_identify(tm, et, tl, cp, ec, &so, out, &r, &err) == SL2_OK,
           "sulci on the moved copy: %s", err.message);
    tap_ok(r.distance < 1e-6, "d_%d(template, moved copy) = %.2e ~ 0", n, r.distance);
    for (size_t i = 0; i < nt; i++) {
        want[p1[i]] = tl[i];
    }
    double dice[4];
    sl2_dice(nt, out, want, NULL, 4, dice);
    tap_ok(dice[0] == 1 && dice[1] == 1 && dice[2] == 1 && dice[3] == 1,
           "moved copy: labels identical to the template's (Dice %.3f %.3f %.3f %.3f)", dice[0],
           dice[1], dice[2], dice[3]);
    /* transfer to the coarse remeshed target */
    int32_t *oc = malloc(nc * sizeof(int32_t)), *wc = malloc(nc * sizeof(int32_t));
    tap_ok(truth_labels(co, s2, &so, wc) == 4, "coarse target: four dimple regions");
    sl2_error_clear(&err);
    tap_ok(sl2_sulci_identify(tm, et, tl, co, eo, &so, oc, &r, &err) == SL2_OK,
           "sulci on the coarse target: %s", err.message);
    sl2_dice(nc, oc, wc, NULL, 4, dice);
    tap_diag("coarse target: d_%d = %.4f, %zu regions, %zu labelled", n, r.distance, r.regions,
             r.labelled);
    tap_ok(dice[0] == 1 && dice[1] == 1 && dice[2] == 1 && dice[3] == 1,
           "coarse target: every dimple region gets its dimple's label (Dice %.3f %.3f %.3f %.3f)",
           dice[0], dice[1], dice[2], dice[3]);
    /* per-vertex mode on the moved copy: the same labels wherever the region has one */
    so.per_vertex = true;
    sl2_sulci_identify(tm, et, tl, cp, ec, &so, out, &r, &err);
    sl2_dice(nt, out, want, NULL, 4, dice);
    tap_ok(dice[0] == 1 && dice[1] == 1 && dice[2] == 1 && dice[3] == 1,
           "per-vertex mode on the moved copy: identical labels");
    /* the progress hook: consulted (fractions in [0, 1]) without changing the labels, and
     * a nonzero answer cancels (the segmentation calls it every 64 iterations) */
    so.per_vertex = false;
    prog pg = {0, 0, false};
    so.progress = prog_cb;
    so.progress_user = &pg;
    sl2_error_clear(&err);
    tap_ok(sl2_sulci_identify(tm, et, tl, cp, ec, &so, out, &r, &err) == SL2_OK,
           "with a progress hook: %s", err.message);
    sl2_dice(nt, out, want, NULL, 4, dice);
    tap_ok(pg.calls > 0 && !pg.out_of_range && dice[0] == 1 && dice[1] == 1 && dice[2] == 1 &&
               dice[3] == 1,
           "progress hook called %d times, fractions in [0, 1], labels unchanged", pg.calls);
    prog cancel = {0, 2, false};
    so.progress_user = &cancel;
    sl2_error_clear(&err);
    sl2_status cst = sl2_sulci_identify(tm, et, tl, cp, ec, &so, out, &r, &err);
    tap_ok(cst == SL2_ECANCELED && cancel.calls == 2,
           "a progress hook that answers nonzero cancels: ECANCELED after %d calls (%s)",
           cancel.calls, err.message);
    so.progress = NULL;
    so.progress_user = NULL;
    /* bad input: a negative template label */
    tl[0] = -3;
    so.per_vertex = false;
    sl2_error_clear(&err);
    tap_ok(sl2_sulci_identify(tm, et, tl, cp, ec, &so, out, &r, &err) == SL2_EINVAL,
           "negative template label: EINVAL (%s)", err.message);
    /* a template without any labelled region: nothing to transfer */
    memset(tl, 0, nt * sizeof(int32_t));
    sl2_error_clear(&err);
    tap_ok(sl2_sulci_identify(tm, et, tl, cp, ec, &so, out, &r, &err) == SL2_EINVAL &&
               strcmp(err.where, "labels") == 0 && strstr(err.message, "every template label is 0"),
           "template labels all 0: EINVAL at labels (%s)", err.message);
    free(out);
    free(want);
    free(oc);
    free(wc);
    free(tl);
    free(p0);
    free(p1);
    free(p2);
    free(s0);
    free(s1);
    free(s2);
    sl2_embed_destroy(et);
    sl2_embed_destroy(ec);
    sl2_embed_destroy(eo);
    sl2_mesh_destroy(tm);
    sl2_mesh_destroy(cp);
    sl2_mesh_destroy(co);
    test_refine();
    return tap_done();
}
