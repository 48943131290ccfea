/* tests/unit/synth.h: synthetic surfaces and eigen-systems for the embed
 * and match tests (header-only, static functions).
 *
 * A "bumpy torus" grid mesh (closed, genus 1, no symmetry thanks to random
 * bumps) and a fake eigen-system: column 0 constant, columns 1..k smooth
 * random functions of the position with decreasing amplitude, eigenvalues
 * ascending. Not a Laplacian spectrum, but the matching code only needs an
 * embedding; it is exactly what sl2_embed_build consumes. */
#ifndef SL2_TEST_SYNTH_H
#define SL2_TEST_SYNTH_H

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/sl2.h"

/* xorshift64*: deterministic across platforms */
static uint64_t synth_rng = 88172645463325252ull;
static inline void synth_seed(uint64_t s) { synth_rng = s ? s : 1; }
static inline double
synth_unif(void)
{
    synth_rng ^= synth_rng >> 12;
    synth_rng ^= synth_rng << 25;
    synth_rng ^= synth_rng >> 27;
    return (double)((synth_rng * 2685821657736338717ull) >> 11) * (1.0 / 9007199254740992.0);
}
static inline double synth_sym(void) { return 2.0 * synth_unif() - 1.0; }

typedef struct synth_mesh {
    size_t nv, nf;
    double *xyz;
    int64_t *tri;
} synth_mesh;

/* nu x nv torus grid with random radial bumps of relative size `bump`. */
static inline synth_mesh
synth_torus(int nu, int nvv, double bump)
{
    synth_mesh s;
    s.nv = (size_t)nu * (size_t)nvv;
    s.nf = 2 * s.nv;
    s.xyz = malloc(3 * s.nv * sizeof(double));
    s.tri = malloc(3 * s.nf * sizeof(int64_t));
    double c1 = synth_sym(), c2 = synth_sym(), c3 = synth_sym();
    for (int i = 0; i < nu; i++) {
        for (int j = 0; j < nvv; j++) {
            double u = 2 * M_PI * i / nu, v = 2 * M_PI * j / nvv;
            double r = 0.45 * (1.0 + bump * (c1 * sin(u + 0.3) + c2 * cos(2 * v + u) + c3 * sin(3 * u - v)));
            double R = 1.0 + 0.25 * cos(u) * bump * 4;
            double *p = s.xyz + 3 * ((size_t)i * nvv + j);
            p[0] = (R + r * cos(v)) * cos(u);
            p[1] = (R + r * cos(v)) * sin(u) * 0.8;
            p[2] = r * sin(v) + 0.1 * bump * cos(u);
        }
    }
    size_t f = 0;
    for (int i = 0; i < nu; i++) {
        for (int j = 0; j < nvv; j++) {
            int64_t a = (int64_t)i * nvv + j, b = (int64_t)((i + 1) % nu) * nvv + j;
            int64_t c = (int64_t)((i + 1) % nu) * nvv + (j + 1) % nvv, d = (int64_t)i * nvv + (j + 1) % nvv;
            int64_t *t = s.tri + 3 * f;
            t[0] = a; t[1] = b; t[2] = c;
            t[3] = a; t[4] = c; t[5] = d;
            f += 2;
        }
    }
    return s;
}

static inline void
synth_free(synth_mesh *s)
{
    free(s->xyz);
    free(s->tri);
}

/* count eigenpairs for positions xyz (nv): phi column-major nv x count. */
static inline void
synth_eigen(const double *xyz, size_t nv, size_t count, double *lambda, double *phi)
{
    for (size_t i = 0; i < count; i++) {
        lambda[i] = i == 0 ? 0.0 : 1.0 + 0.7 * (double)i + 0.01 * synth_unif();
    }
    for (size_t v = 0; v < nv; v++) {
        phi[v] = 1.0;
    }
    for (size_t k = 1; k < count; k++) {
        double a[3], b[3], ph[3];
        for (int c = 0; c < 3; c++) {
            a[c] = synth_sym() * (1.0 + 0.3 * (double)k);
            b[c] = synth_sym();
            ph[c] = synth_sym() * 3.0;
        }
        for (size_t v = 0; v < nv; v++) {
            const double *p = xyz + 3 * v;
            double f = 0.0;
            for (int c = 0; c < 3; c++) {
                f += b[c] * sin(a[c] * p[c] + ph[c] + 0.5 * p[(c + 1) % 3]);
            }
            phi[k * nv + v] = f;
        }
    }
}

/* Mesh + eigen-system + embedding of dimension n in one go. */
typedef struct synth_shape {
    sl2_mesh *mesh;
    sl2_eigen *eig;
    sl2_embed *emb;
    size_t nv;
    double *lambda, *phi; /* kept for permuted copies */
    synth_mesh raw;
} synth_shape;

static inline int
synth_shape_make(synth_shape *sh, synth_mesh raw, size_t count, int n, const double *lambda_in,
                 const double *phi_in)
{
    sl2_error err = {0};
    memset(sh, 0, sizeof(*sh));
    sh->raw = raw;
    sh->nv = raw.nv;
    if (sl2_mesh_from_arrays(raw.nv, raw.xyz, raw.nf, raw.tri, NULL, &sh->mesh, &err) != SL2_OK) {
        return -1;
    }
    sh->lambda = malloc(count * sizeof(double));
    sh->phi = malloc(count * raw.nv * sizeof(double));
    if (lambda_in) {
        memcpy(sh->lambda, lambda_in, count * sizeof(double));
        memcpy(sh->phi, phi_in, count * raw.nv * sizeof(double));
    } else {
        synth_eigen(raw.xyz, raw.nv, count, sh->lambda, sh->phi);
    }
    if (sl2_eigen_from_arrays(raw.nv, count, sh->lambda, sh->phi, NULL, &sh->eig, &err) != SL2_OK) {
        return -2;
    }
    if (sl2_embed_build(sh->mesh, sh->eig, n, &sh->emb, &err) != SL2_OK) {
        return -3;
    }
    return 0;
}

/* One search (sl2_distance) of two embeddings; NAN on error (the message in
 * *err when err is not NULL), so a comparison with it fails. */
static inline double
synth_distance(const sl2_embed *a, const sl2_embed *b, int n, int n0, sl2_search method,
               int threads, sl2_error *err)
{
    sl2_distance_opts o;
    sl2_distance_opts_init(&o);
    o.n = n;
    o.n0 = n0;
    o.method = method;
    o.threads = threads;
    sl2_distance_result r;
    sl2_error e;
    sl2_error_clear(&e);
    if (sl2_distance(a, b, &o, &r, &e) != SL2_OK) {
        if (err) {
            *err = e;
        }
        return NAN;
    }
    return r.distance;
}

static inline void
synth_shape_free(synth_shape *sh)
{
    sl2_embed_destroy(sh->emb);
    sl2_eigen_destroy(sh->eig);
    sl2_mesh_destroy(sh->mesh);
    free(sh->lambda);
    free(sh->phi);
    synth_free(&sh->raw);
}

#endif
