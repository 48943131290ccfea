/* bench/eigen/bench_eigen.c: time sl2_eigen_solve at k = 30 on spheres of
 * about 10k, 40k and 160k vertices (or on a mesh file), and optionally dump
 * A and B for bench/eigen/scipy_eigsh.py.
 *
 *   bench_eigen [--level L] [--mesh file.off] [--k K] [--ncv NCV] [--tol TOL] [--sigma S] [--runs R] [--dump DIR]
 *               [--blas-threads T]
 *
 * --blas-threads T: OpenBLAS threads (default 1, as specl2 and specl2d run
 * BLAS: results then do not depend on the machine's core count).
 *
 * --level L: icosphere_20480faces.off (10,242 vertices) from the shared
 * data, refined L times by midpoint subdivision projected onto its sphere
 * (L = 0, 1, 2: 10,242, 40,962, 163,842 vertices). Prints one line:
 *   n=... k=... count=... median_s=... min_s=... cpu_s=... factor_s arpack_s verify_s
 *   solves=... peak_rss_mib=... max_residual=...
 * With --mesh, --level L subdivides the file's mesh L times (midpoints on
 * its flat triangles; closed surfaces only).
 * The peak RSS is the process's (getrusage), so run one size per process. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>

#include "sl2/sl2.h"
#include "../bench_util.h"

typedef struct {
    size_t nv, nf;
    double *xyz;
    int64_t *tri;
} soup;

static void
die(const char *msg)
{
    bench_die("bench_eigen", msg, NULL);
}

static soup
read_off(const char *path)
{
    FILE *f = fopen(path, "r");
    if (!f) {
        die("cannot open the mesh file");
    }
    char magic[8];
    long nv, nf, ne;
    if (fscanf(f, "%7s %ld %ld %ld", magic, &nv, &nf, &ne) != 4 || strcmp(magic, "OFF") != 0) {
        die("not an ASCII OFF file with a 'nv nf ne' header");
    }
    soup s = {(size_t)nv, (size_t)nf, malloc(3 * (size_t)nv * sizeof(double)),
              malloc(3 * (size_t)nf * sizeof(int64_t))};
    for (size_t i = 0; i < 3 * s.nv; i++) {
        if (fscanf(f, "%lf", &s.xyz[i]) != 1) {
            die("short vertex list");
        }
    }
    for (size_t i = 0; i < s.nf; i++) {
        long k, a, b, c;
        if (fscanf(f, "%ld %ld %ld %ld", &k, &a, &b, &c) != 4 || k != 3) {
            die("only triangles are supported");
        }
        s.tri[3 * i] = a;
        s.tri[3 * i + 1] = b;
        s.tri[3 * i + 2] = c;
    }
    fclose(f);
    return s;
}

/* One midpoint subdivision, new vertices projected to radius r. */
static soup
subdivide(const soup *s, double r)
{
    size_t ne = 3 * s->nf / 2; /* closed surface */
    soup o = {s->nv, 4 * s->nf, malloc(3 * (s->nv + ne + 8) * sizeof(double)),
              malloc(12 * s->nf * sizeof(int64_t))};
    memcpy(o.xyz, s->xyz, 3 * s->nv * sizeof(double));
    size_t cap = 4 * ne + 1;
    int64_t *key = malloc(2 * cap * sizeof(int64_t)), *val = malloc(cap * sizeof(int64_t));
    for (size_t i = 0; i < cap; i++) {
        key[2 * i] = -1;
    }
    for (size_t f = 0; f < s->nf; f++) {
        int64_t c[3] = {s->tri[3 * f], s->tri[3 * f + 1], s->tri[3 * f + 2]}, mid[3];
        for (int e = 0; e < 3; e++) {
            int64_t a = c[e], b = c[(e + 1) % 3], lo = a < b ? a : b, hi = a < b ? b : a;
            size_t h = (size_t)(((uint64_t)lo * 2654435761u) ^ (uint64_t)hi) % cap;
            while (key[2 * h] != -1 && !(key[2 * h] == lo && key[2 * h + 1] == hi)) {
                h = (h + 1) % cap;
            }
            if (key[2 * h] == -1) {
                if (o.nv >= s->nv + ne + 8) {
                    die("subdivision needs a closed surface");
                }
                key[2 * h] = lo;
                key[2 * h + 1] = hi;
                double *p = o.xyz + 3 * o.nv, len = 0.0;
                for (int k = 0; k < 3; k++) {
                    p[k] = 0.5 * (s->xyz[3 * lo + k] + s->xyz[3 * hi + k]);
                    len += p[k] * p[k];
                }
                len = sqrt(len);
                for (int k = 0; k < 3 && r > 0.0; k++) {
                    p[k] *= r / len;
                }
                val[h] = (int64_t)o.nv++;
            }
            mid[e] = val[h];
        }
        int64_t q[12] = {c[0], mid[0], mid[2], c[1], mid[1], mid[0],
                         c[2], mid[2], mid[1], mid[0], mid[1], mid[2]};
        memcpy(o.tri + 12 * f, q, sizeof(q));
    }
    free(key);
    free(val);
    return o;
}

static void
dump(const sl2_operator *op, const char *dir)
{
    size_t n = sl2_operator_size(op);
    for (int w = 0; w < 2; w++) {
        const int64_t *p, *ri;
        const double *x;
        sl2_operator_matrix(op, w ? SL2_MASS : SL2_STIFFNESS, &p, &ri, &x);
        const char *name = w ? "B" : "A";
        char path[4096];
        snprintf(path, sizeof(path), "%s/%s.csc", dir, name);
        FILE *f = fopen(path, "wb");
        if (!f) {
            die("cannot write to the dump directory");
        }
        /* header: n, nnz (int64); then colptr (n+1 int64), rowind (nnz int64),
         * values (nnz double): the upper triangle. */
        int64_t hdr[2] = {(int64_t)n, p[n]};
        fwrite(hdr, sizeof(hdr), 1, f);
        fwrite(p, sizeof(int64_t), n + 1, f);
        fwrite(ri, sizeof(int64_t), (size_t)p[n], f);
        fwrite(x, sizeof(double), (size_t)p[n], f);
        fclose(f);
    }
}

/* OpenBLAS's global thread count */
void openblas_set_num_threads(int num_threads);

int
main(int argc, char **argv)
{
    int level = 0, k = 30, runs = 3, ncv = 0;
    double tol = 0.0, sigma = 0.0;
    int have_sigma = 0;
    const char *mesh = NULL, *dir = NULL;
    int blas_threads = 1; /* as specl2 and specl2d run */
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--blas-threads") && i + 1 < argc) {
            blas_threads = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--level") && i + 1 < argc) {
            level = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--mesh") && i + 1 < argc) {
            mesh = argv[++i];
        } else if (!strcmp(argv[i], "--k") && i + 1 < argc) {
            k = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--ncv") && i + 1 < argc) {
            ncv = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--tol") && i + 1 < argc) {
            tol = atof(argv[++i]);
        } else if (!strcmp(argv[i], "--sigma") && i + 1 < argc) {
            sigma = atof(argv[++i]);
            have_sigma = 1;
        } else if (!strcmp(argv[i], "--runs") && i + 1 < argc) {
            runs = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--dump") && i + 1 < argc) {
            dir = argv[++i];
        } else {
            die("usage: bench_eigen [--level L] [--mesh file.off] [--k K] [--ncv NCV] [--tol TOL] [--sigma S] [--runs R] [--dump DIR] [--blas-threads T]");
        }
    }
    openblas_set_num_threads(blas_threads > 0 ? blas_threads : 1);
    char path[4096];
    if (!mesh) {
        const char *data = getenv("SL2_DATA_DIR");
        snprintf(path, sizeof(path), "%s/analytic/icosphere_20480faces.off", data ? data : "../shared/data");
        mesh = path;
    }
    soup s = read_off(mesh);
    {
        /* the sphere's new vertices go onto the sphere; a mesh file's stay on
         * its flat triangles (r = 0) */
        double r = mesh == path ? sqrt(s.xyz[0] * s.xyz[0] + s.xyz[1] * s.xyz[1] + s.xyz[2] * s.xyz[2]) : 0.0;
        for (int l = 0; l < level; l++) {
            soup t = subdivide(&s, r);
            free(s.xyz);
            free(s.tri);
            s = t;
        }
    }
    sl2_error err;
    sl2_error_clear(&err);
    sl2_mesh *m = NULL;
    if (sl2_mesh_from_arrays(s.nv, s.xyz, s.nf, s.tri, NULL, &m, &err) != SL2_OK) {
        die(err.message);
    }
    free(s.xyz);
    free(s.tri);
    sl2_operator *op = NULL;
    if (sl2_operator_build(m, NULL, &op, &err) != SL2_OK) {
        die(err.message);
    }
    sl2_mesh_destroy(m);
    if (dir) {
        dump(op, dir);
    }
    sl2_eigen_opts o;
    sl2_eigen_opts_init(&o);
    o.k = k;
    o.ncv = ncv;
    if (tol > 0.0) {
        o.tol = tol;
    }
    if (have_sigma) {
        o.sigma = sigma;
    }
    double *t = malloc((size_t)runs * sizeof(double));
    double *cpu = malloc((size_t)runs * sizeof(double));
    sl2_eigen_timings last = {0};
    size_t count = 0;
    int solves = 0;
    double maxres = 0.0, lam_k = 0.0;
    for (int r = 0; r < runs; r++) {
        sl2_eigen *e = NULL;
        sl2_error_clear(&err);
        double c0 = bench_cpu_s();
        if (sl2_eigen_solve(op, &o, &e, &err) != SL2_OK) {
            die(err.message);
        }
        cpu[r] = bench_cpu_s() - c0;
        sl2_eigen_timings_get(e, &last);
        t[r] = last.total_s;
        count = sl2_eigen_count(e);
        solves = sl2_eigen_solves(e);
        maxres = sl2_eigen_max_residual(e);
        lam_k = sl2_eigen_values(e)[k];
        sl2_eigen_destroy(e);
    }
    double tmin = t[0];
    for (int r = 1; r < runs; r++) {
        tmin = fmin(tmin, t[r]);
    }
    qsort(t, (size_t)runs, sizeof(double), bench_cmp_double);
    qsort(cpu, (size_t)runs, sizeof(double), bench_cmp_double);
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    printf("n=%zu k=%d count=%zu median_s=%.3f min_s=%.3f cpu_s=%.3f factor_s=%.3f arpack_s=%.3f verify_s=%.3f "
           "solves=%d peak_rss_mib=%.1f max_residual=%.3g lambda_k=%.10g\n",
           sl2_operator_size(op), k, count, t[runs / 2], tmin, cpu[runs / 2], last.factor_s, last.arpack_s,
           last.verify_s, solves, ru.ru_maxrss / 1024.0, maxres, lam_k);
    free(t);
    free(cpu);
    sl2_operator_destroy(op);
    return 0;
}
