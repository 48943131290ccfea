/* Embedding (eq. 2.10) and vertex weights (eq. 3.4): coordinates are
 * phi_i/sqrt(lambda_i) of columns 1..n, weights are a third of the incident
 * triangle areas (computed here by Heron's formula, independently of the
 * cross products in embed.c) over the total area; errors for bad n,
 * non-positive eigenvalues and mismatched sizes. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/sl2.h"
#include "tap.h"
#include "synth.h"

static double
heron(const double *p, const double *q, const double *r)
{
    double a = sqrt(pow(p[0] - q[0], 2) + pow(p[1] - q[1], 2) + pow(p[2] - q[2], 2));
    double b = sqrt(pow(q[0] - r[0], 2) + pow(q[1] - r[1], 2) + pow(q[2] - r[2], 2));
    double c = sqrt(pow(r[0] - p[0], 2) + pow(r[1] - p[1], 2) + pow(r[2] - p[2], 2));
    double s = 0.5 * (a + b + c);
    return sqrt(fmax(0.0, s * (s - a) * (s - b) * (s - c)));
}

int
main(void)
{
    sl2_error err = {0};
    synth_seed(7);
    synth_mesh raw = synth_torus(12, 9, 0.1);
    size_t nv = raw.nv, count = 8;
    double *lambda = malloc(count * sizeof(double)), *phi = malloc(count * nv * sizeof(double));
    synth_eigen(raw.xyz, nv, count, lambda, phi);
    sl2_mesh *m = NULL;
    sl2_eigen *e = NULL;
    tap_ok(sl2_mesh_from_arrays(nv, raw.xyz, raw.nf, raw.tri, NULL, &m, &err) == SL2_OK, "mesh builds");
    tap_ok(sl2_eigen_from_arrays(nv, count, lambda, phi, NULL, &e, &err) == SL2_OK, "eigen builds");

    sl2_embed *em = NULL;
    tap_ok(sl2_embed_build(m, e, 7, &em, &err) == SL2_OK, "n = count-1 = 7 builds");
    tap_ok(sl2_embed_dim(em) == 7 && sl2_embed_vertex_count(em) == nv && sl2_embed_face_count(em) == raw.nf,
           "dimensions and counts");
    const double *w = sl2_embed_points(em);
    double maxerr = 0.0;
    for (size_t v = 0; v < nv; v++) {
        for (int i = 1; i <= 7; i++) {
            double want = phi[(size_t)i * nv + v] / sqrt(lambda[i]);
            maxerr = fmax(maxerr, fabs(w[v * 7 + (size_t)(i - 1)] - want));
        }
    }
    tap_ok(maxerr <= 1e-15, "coordinates are phi_i/sqrt(lambda_i), i = 1..n (max err %.3g)", maxerr);
    const int32_t *f = sl2_embed_faces(em);
    bool same = true;
    for (size_t k = 0; k < 3 * raw.nf; k++) {
        same = same && f[k] == (int32_t)raw.tri[k];
    }
    tap_ok(same, "faces copied from the mesh");

    double *A = calloc(nv, sizeof(double)), total = 0.0;
    for (size_t t = 0; t < raw.nf; t++) {
        const int64_t *tr = raw.tri + 3 * t;
        double ar = heron(raw.xyz + 3 * tr[0], raw.xyz + 3 * tr[1], raw.xyz + 3 * tr[2]);
        total += ar;
        for (int k = 0; k < 3; k++) {
            A[tr[k]] += ar / 3.0;
        }
    }
    const double *W = sl2_embed_weights(em);
    double werr = 0.0, wsum = 0.0;
    for (size_t v = 0; v < nv; v++) {
        werr = fmax(werr, fabs(W[v] - A[v] / total));
        wsum += W[v];
    }
    tap_ok(werr < 1e-12, "weights = one third of incident areas / total area (max err %.3g)", werr);
    tap_near(wsum, 1.0, 1e-13, "weights sum to 1");
    sl2_embed_destroy(em);

    /* scaling the mesh changes neither weights (unit area) nor embedding */
    double *big = malloc(3 * nv * sizeof(double));
    for (size_t k = 0; k < 3 * nv; k++) {
        big[k] = 37.0 * raw.xyz[k] + 5.0;
    }
    sl2_mesh *mb = NULL;
    sl2_embed *eb = NULL, *e3 = NULL;
    tap_ok(sl2_mesh_from_arrays(nv, big, raw.nf, raw.tri, NULL, &mb, &err) == SL2_OK, "scaled mesh builds");
    tap_ok(sl2_embed_build(mb, e, 3, &eb, &err) == SL2_OK && sl2_embed_build(m, e, 3, &e3, &err) == SL2_OK,
           "n = 3 builds");
    double serr = 0.0;
    for (size_t v = 0; v < nv; v++) {
        serr = fmax(serr, fabs(sl2_embed_weights(eb)[v] - sl2_embed_weights(e3)[v]));
    }
    tap_ok(serr < 1e-13, "weights invariant under scaling and translation (%.3g)", serr);
    sl2_embed_destroy(eb);
    sl2_embed_destroy(e3);
    sl2_mesh_destroy(mb);

    /* errors */
    sl2_error_clear(&err);
    tap_ok(sl2_embed_build(m, e, 8, &em, &err) == SL2_EINVAL && em == NULL, "n = count rejected");
    tap_ok(strstr(err.message, "1 <= n <= 7") != NULL, "message names the range: %s", err.message);
    sl2_error_clear(&err);
    tap_ok(sl2_embed_build(m, e, 0, &em, &err) == SL2_EINVAL, "n = 0 rejected");
    double *lz = malloc(count * sizeof(double));
    memcpy(lz, lambda, count * sizeof(double));
    lz[1] = 0.0;
    sl2_eigen *ez = NULL;
    tap_ok(sl2_eigen_from_arrays(nv, count, lz, phi, NULL, &ez, &err) == SL2_OK, "eigen with lambda_1 = 0");
    sl2_error_clear(&err);
    tap_ok(sl2_embed_build(m, ez, 3, &em, &err) == SL2_ENUMERIC, "lambda_1 = 0 is ENUMERIC");
    tap_ok(strstr(err.message, "eigenvalue 1 is 0") != NULL, "message: %s", err.message);
    sl2_eigen *es = NULL;
    tap_ok(sl2_eigen_from_arrays(nv - 1, count, lambda, phi, NULL, &es, &err) == SL2_OK, "short eigen");
    sl2_error_clear(&err);
    tap_ok(sl2_embed_build(m, es, 3, &em, &err) == SL2_EINVAL, "size mismatch rejected");
    tap_ok(strstr(err.message, "has 107 rows but the mesh has 108 vertices") != NULL, "message: %s", err.message);

    /* from arrays */
    double pts[] = {0, 0, 1, 0, 0, 1, 1, 1};
    int32_t tri[] = {0, 1, 2, 1, 3, 2};
    double wts[] = {1, 2, 3, 4};
    sl2_embed *ea = NULL;
    tap_ok(sl2_embed_from_arrays(4, 2, pts, 2, tri, wts, &ea, &err) == SL2_OK, "from_arrays");
    tap_near(sl2_embed_weights(ea)[3], 0.4, 1e-15, "from_arrays normalises weights");
    sl2_embed_destroy(ea);
    int32_t badtri[] = {0, 1, 2, 1, 4, 2};
    sl2_error_clear(&err);
    tap_ok(sl2_embed_from_arrays(4, 2, pts, 2, badtri, NULL, &ea, &err) == SL2_EINVAL, "bad index rejected");
    tap_str(err.message, "face 1 uses vertex 4 but the embedding has 4 vertices", "bad index message");
    tap_str(err.where, "face 1", "bad index where");
    sl2_error_clear(&err);
    tap_ok(sl2_embed_from_arrays(4, 65, pts, 2, tri, NULL, &ea, &err) == SL2_EINVAL, "dim 65 rejected");

    sl2_eigen_destroy(es);
    sl2_eigen_destroy(ez);
    free(lz);
    free(big);
    free(A);
    sl2_eigen_destroy(e);
    sl2_mesh_destroy(m);
    free(lambda);
    free(phi);
    synth_free(&raw);
    return tap_done();
}
