/* tests/unit/surf_gen.h: analytic test surfaces built in code (no files),
 * for the surface suite. Each returns a validated sl2_mesh or NULL. */
#ifndef SL2_SURF_GEN_H
#define SL2_SURF_GEN_H

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "sl2/mesh.h"

/* icosphere of radius r, `level` midpoint subdivisions (10*4^level + 2 vertices) */
static inline sl2_mesh *
gen_icosphere(int level, double r)
{
    size_t nvmax = 10u * (1u << (2 * level)) + 2, nfmax = 20u * (1u << (2 * level));
    double *x = malloc(3 * nvmax * sizeof(double));
    int64_t *f = malloc(3 * nfmax * sizeof(int64_t)), *g = malloc(3 * nfmax * sizeof(int64_t));
    const double p = (1 + sqrt(5.0)) / 2;
    const double v0[12][3] = {{-1, p, 0}, {1, p, 0}, {-1, -p, 0}, {1, -p, 0},
                              {0, -1, p}, {0, 1, p}, {0, -1, -p}, {0, 1, -p},
                              {p, 0, -1}, {p, 0, 1}, {-p, 0, -1}, {-p, 0, 1}};
    const int f0[20][3] = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                           {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                           {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                           {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
    size_t nv = 12, nf = 20;
    memcpy(x, v0, sizeof(v0));
    for (size_t i = 0; i < 60; i++) {
        f[i] = f0[i / 3][i % 3];
    }
    for (int l = 0; l < level; l++) {
        /* midpoint per edge via a simple linear-probe hash */
        size_t cap = 8 * nf + 1;
        int64_t *key = malloc(cap * sizeof(int64_t)), *val = malloc(cap * sizeof(int64_t));
        for (size_t i = 0; i < cap; i++) {
            key[i] = -1;
        }
        size_t ng = 0;
        for (size_t t = 0; t < nf; t++) {
            int64_t m[3];
            for (int k = 0; k < 3; k++) {
                int64_t a = f[3 * t + k], b = f[3 * t + (k + 1) % 3];
                int64_t lo = a < b ? a : b, hi = a < b ? b : a, kk = lo * 1000003 + hi;
                size_t h = (size_t)(kk % (int64_t)cap);
                while (key[h] != -1 && key[h] != kk) {
                    h = (h + 1) % cap;
                }
                if (key[h] == -1) {
                    key[h] = kk;
                    val[h] = (int64_t)nv;
                    for (int d = 0; d < 3; d++) {
                        x[3 * nv + d] = 0.5 * (x[3 * lo + d] + x[3 * hi + d]);
                    }
                    nv++;
                }
                m[k] = val[h];
            }
            int64_t a = f[3 * t], b = f[3 * t + 1], c = f[3 * t + 2];
            int64_t nt[4][3] = {{a, m[0], m[2]}, {b, m[1], m[0]}, {c, m[2], m[1]}, {m[0], m[1], m[2]}};
            for (int q = 0; q < 4; q++) {
                for (int k = 0; k < 3; k++) {
                    g[3 * ng + k] = nt[q][k];
                }
                ng++;
            }
        }
        free(key);
        free(val);
        memcpy(f, g, 3 * ng * sizeof(int64_t));
        nf = ng;
    }
    for (size_t i = 0; i < nv; i++) {
        double *q = x + 3 * i, len = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
        for (int d = 0; d < 3; d++) {
            q[d] *= r / len;
        }
    }
    sl2_mesh *m = NULL;
    sl2_mesh_from_arrays(nv, x, nf, f, NULL, &m, NULL);
    free(x);
    free(f);
    free(g);
    return m;
}

/* (nx+1) x (ny+1) grid on [0,w] x [0,h] in the plane z = 0, each cell split
 * along alternating diagonals (no preferred direction) */
static inline sl2_mesh *
gen_grid(int nx, int ny, double w, double h)
{
    size_t nv = (size_t)(nx + 1) * (ny + 1), nf = 2 * (size_t)nx * ny;
    double *x = malloc(3 * nv * sizeof(double));
    int64_t *f = malloc(3 * nf * sizeof(int64_t));
    for (int j = 0; j <= ny; j++) {
        for (int i = 0; i <= nx; i++) {
            size_t v = (size_t)j * (nx + 1) + i;
            x[3 * v] = w * i / nx;
            x[3 * v + 1] = h * j / ny;
            x[3 * v + 2] = 0;
        }
    }
    size_t t = 0;
    for (int j = 0; j < ny; j++) {
        for (int i = 0; i < nx; i++) {
            int64_t a = (int64_t)j * (nx + 1) + i, b = a + 1, c = a + nx + 1, d = c + 1;
            if ((i + j) % 2) {
                int64_t q[6] = {a, b, d, a, d, c};
                memcpy(f + 3 * t, q, sizeof(q));
            } else {
                int64_t q[6] = {a, b, c, b, d, c};
                memcpy(f + 3 * t, q, sizeof(q));
            }
            t += 2;
        }
    }
    sl2_mesh *m = NULL;
    sl2_mesh_from_arrays(nv, x, nf, f, NULL, &m, NULL);
    free(x);
    free(f);
    return m;
}

/* open cylinder of radius r, height h around the z axis: na points around,
 * nz+1 rings, outward-facing triangles */
static inline sl2_mesh *
gen_cylinder(int na, int nz, double r, double h)
{
    size_t nv = (size_t)na * (nz + 1), nf = 2 * (size_t)na * nz;
    double *x = malloc(3 * nv * sizeof(double));
    int64_t *f = malloc(3 * nf * sizeof(int64_t));
    for (int j = 0; j <= nz; j++) {
        for (int i = 0; i < na; i++) {
            /* offset alternate rings by half a step: near-equilateral triangles */
            double a = 2 * M_PI * (i + 0.5 * (j % 2)) / na;
            size_t v = (size_t)j * na + i;
            x[3 * v] = r * cos(a);
            x[3 * v + 1] = r * sin(a);
            x[3 * v + 2] = h * j / nz - h / 2;
        }
    }
    size_t t = 0;
    for (int j = 0; j < nz; j++) {
        for (int i = 0; i < na; i++) {
            int64_t a = (int64_t)j * na + i, b = (int64_t)j * na + (i + 1) % na;
            int64_t c = (int64_t)(j + 1) * na + i, d = (int64_t)(j + 1) * na + (i + 1) % na;
            if (j % 2 == 0) {
                int64_t q[6] = {a, b, c, b, d, c};
                memcpy(f + 3 * t, q, sizeof(q));
            } else {
                int64_t q[6] = {a, b, d, a, d, c};
                memcpy(f + 3 * t, q, sizeof(q));
            }
            t += 2;
        }
    }
    sl2_mesh *m = NULL;
    sl2_mesh_from_arrays(nv, x, nf, f, NULL, &m, NULL);
    free(x);
    free(f);
    return m;
}

#endif
