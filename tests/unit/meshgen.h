/* tests/unit/meshgen.h: test-only mesh sources for the operator and eigen
 * tests: a minimal ASCII OFF parser (the shared data's "OFF / nv nf ne /
 * x y z / 3 i j k" files; the real readers live in core and are tested on
 * their own), a structured rectangle and a double-precision icosphere.
 * Static functions: include once per test program. */
#ifndef SL2_TEST_MESHGEN_H
#define SL2_TEST_MESHGEN_H

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/mesh.h"
#include "tap.h"

typedef struct tmesh {
    size_t nv, nf;
    double *xyz;  /* 3 nv */
    int64_t *tri; /* 3 nf */
} tmesh;

__attribute__((unused)) static void
tmesh_free(tmesh *t)
{
    free(t->xyz);
    free(t->tri);
    t->xyz = NULL;
    t->tri = NULL;
}

/* Parse a triangle-only ASCII OFF file; aborts the test on anything else. */
__attribute__((unused)) static tmesh
tmesh_read_off(const char *path)
{
    size_t size;
    char *buf = tap_slurp(path, &size);
    tmesh t = {0, 0, NULL, NULL};
    char *p = buf;
    if (strncmp(p, "OFF", 3) != 0) {
        tap_ok(0, "%s is an ASCII OFF file", path);
        exit(1);
    }
    p += 3;
    long nv = strtol(p, &p, 10), nf = strtol(p, &p, 10);
    (void)strtol(p, &p, 10);
    t.nv = (size_t)nv;
    t.nf = (size_t)nf;
    t.xyz = malloc(3 * t.nv * sizeof(double));
    t.tri = malloc(3 * t.nf * sizeof(int64_t));
    for (size_t i = 0; i < 3 * t.nv; i++) {
        t.xyz[i] = strtod(p, &p);
    }
    for (size_t f = 0; f < t.nf; f++) {
        long k = strtol(p, &p, 10);
        if (k != 3) {
            tap_ok(0, "%s face %zu is a triangle", path, f);
            exit(1);
        }
        for (int j = 0; j < 3; j++) {
            t.tri[3 * f + j] = strtol(p, &p, 10);
        }
    }
    free(buf);
    return t;
}

/* a x b rectangle in the z = 0 plane, nx x ny squares, each cut along
 * alternating diagonals (a criss-cross free "union jack"-less pattern). */
__attribute__((unused)) static tmesh
tmesh_rectangle(double a, double b, int nx, int ny)
{
    tmesh t;
    t.nv = (size_t)(nx + 1) * (size_t)(ny + 1);
    t.nf = 2 * (size_t)nx * (size_t)ny;
    t.xyz = malloc(3 * t.nv * sizeof(double));
    t.tri = malloc(3 * t.nf * sizeof(int64_t));
    for (int j = 0; j <= ny; j++) {
        for (int i = 0; i <= nx; i++) {
            size_t v = (size_t)j * (size_t)(nx + 1) + (size_t)i;
            t.xyz[3 * v] = a * i / nx;
            t.xyz[3 * v + 1] = b * j / ny;
            t.xyz[3 * v + 2] = 0.0;
        }
    }
    size_t f = 0;
    for (int j = 0; j < ny; j++) {
        for (int i = 0; i < nx; i++) {
            int64_t v00 = (int64_t)j * (nx + 1) + i, v10 = v00 + 1;
            int64_t v01 = v00 + (nx + 1), v11 = v01 + 1;
            if ((i + j) % 2 == 0) {
                int64_t q[6] = {v00, v10, v11, v00, v11, v01};
                memcpy(t.tri + 3 * f, q, sizeof(q));
            } else {
                int64_t q[6] = {v00, v10, v01, v10, v11, v01};
                memcpy(t.tri + 3 * f, q, sizeof(q));
            }
            f += 2;
        }
    }
    return t;
}

/* Icosahedron refined `levels` times by midpoint subdivision, projected
 * onto the unit sphere, all in double precision (so the icosahedral
 * symmetry, and with it the exact degeneracy of the l = 1, 2 clusters,
 * holds to rounding). 10 * 4^levels + 2 vertices. */
__attribute__((unused)) static tmesh
tmesh_icosphere(int levels)
{
    const double g = (1.0 + sqrt(5.0)) / 2.0;
    double v0[12][3] = {{-1, g, 0}, {1, g, 0}, {-1, -g, 0}, {1, -g, 0}, {0, -1, g}, {0, 1, g},
                        {0, -1, -g}, {0, 1, -g}, {g, 0, -1}, {g, 0, 1}, {-g, 0, -1}, {-g, 0, 1}};
    int f0[20][3] = {{0, 11, 5}, {0, 5, 1}, {0, 1, 7}, {0, 7, 10}, {0, 10, 11}, {1, 5, 9},
                     {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8}, {3, 9, 4}, {3, 4, 2},
                     {3, 2, 6}, {3, 6, 8}, {3, 8, 9}, {4, 9, 5}, {2, 4, 11}, {6, 2, 10},
                     {8, 6, 7}, {9, 8, 1}};
    size_t nv_final = 10 * ((size_t)1 << (2 * levels)) + 2;
    size_t nf_final = 20 * ((size_t)1 << (2 * levels));
    tmesh t;
    t.xyz = malloc(3 * nv_final * sizeof(double));
    t.tri = malloc(3 * nf_final * sizeof(int64_t));
    t.nv = 12;
    t.nf = 20;
    for (int i = 0; i < 12; i++) {
        double r = sqrt(v0[i][0] * v0[i][0] + v0[i][1] * v0[i][1] + v0[i][2] * v0[i][2]);
        for (int c = 0; c < 3; c++) {
            t.xyz[3 * i + c] = v0[i][c] / r;
        }
    }
    for (int f = 0; f < 20; f++) {
        for (int c = 0; c < 3; c++) {
            t.tri[3 * f + c] = f0[f][c];
        }
    }
    for (int l = 0; l < levels; l++) {
        /* edge -> midpoint vertex, via an open-addressing table on (min, max). */
        size_t cap = 8 * t.nf + 1;
        int64_t *key = malloc(cap * 2 * sizeof(int64_t));
        int64_t *val = malloc(cap * sizeof(int64_t));
        for (size_t i = 0; i < cap; i++) {
            key[2 * i] = -1;
        }
        int64_t *nt = malloc(3 * 4 * t.nf * sizeof(int64_t));
        for (size_t f = 0; f < t.nf; f++) {
            int64_t c[3], mid[3];
            for (int e = 0; e < 3; e++) {
                c[e] = t.tri[3 * f + e];
            }
            for (int e = 0; e < 3; e++) {
                int64_t a = c[e], b = c[(e + 1) % 3];
                int64_t lo = a < b ? a : b, hi = a < b ? b : a;
                size_t h = (size_t)((uint64_t)lo * 1000003u + (uint64_t)hi) % cap;
                while (key[2 * h] != -1 && !(key[2 * h] == lo && key[2 * h + 1] == hi)) {
                    h = (h + 1) % cap;
                }
                if (key[2 * h] == -1) {
                    key[2 * h] = lo;
                    key[2 * h + 1] = hi;
                    double *p = t.xyz + 3 * t.nv;
                    double r = 0.0;
                    for (int k = 0; k < 3; k++) {
                        p[k] = 0.5 * (t.xyz[3 * lo + k] + t.xyz[3 * hi + k]);
                        r += p[k] * p[k];
                    }
                    r = sqrt(r);
                    for (int k = 0; k < 3; k++) {
                        p[k] /= r;
                    }
                    val[h] = (int64_t)t.nv++;
                }
                mid[e] = val[h];
            }
            int64_t q[12] = {c[0], mid[0], mid[2], c[1], mid[1], mid[0],
                             c[2], mid[2], mid[1], mid[0], mid[1], mid[2]};
            memcpy(nt + 12 * f, q, sizeof(q));
        }
        free(t.tri);
        t.tri = nt;
        t.nf *= 4;
        free(key);
        free(val);
    }
    return t;
}

/* Build an sl2_mesh; aborts the test on failure. */
__attribute__((unused)) static sl2_mesh *
tmesh_build(const tmesh *t)
{
    sl2_mesh *m = NULL;
    sl2_error err;
    sl2_error_clear(&err);
    if (sl2_mesh_from_arrays(t->nv, t->xyz, t->nf, t->tri, NULL, &m, &err) != SL2_OK) {
        tap_ok(0, "sl2_mesh_from_arrays: %s", err.message);
        exit(tap_done());
    }
    return m;
}

__attribute__((unused)) static sl2_mesh *
mesh_from_off(const char *rel)
{
    tmesh t = tmesh_read_off(tap_data(rel));
    sl2_mesh *m = tmesh_build(&t);
    tmesh_free(&t);
    return m;
}

#endif
