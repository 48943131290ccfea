/* bench/match/bench_match.c: the sign search on real pairs, beside a plain
 * O(N*L) scan measured in the same run.
 *
 *   bench_match [--pairs LIST] [--runs R] [--threads T] [--exhaustive-max N]
 *               [--scan-sample S] [--n N] [--n0 N0] [--nex NEX]
 *
 * For every pair (default: all of 5k, 10k, 20k, 32k, 50k, 5k-far below; LIST is a
 * comma-separated subset of those names) both eigen-systems are solved
 * (sl2_operator_build + sl2_eigen_solve, k = 30), then
 *  - d_20 by FBS (n0 = 4): median wall time of R runs (default 3);
 *  - exhaustive d_15 (2^15 sign vectors): one run, only for pairs of at
 *    most N vertices per surface (default 11000; 0 = never);
 *  - the plain scan: every query vertex against every triangle for one
 *    sign vector (the FBS winner, in 20 dimensions), on S query vertices
 *    of each surface (default 200), single-threaded, extrapolated to all
 *    vertices and to the number of sign vectors each search considers
 *    (FBS: sum over bands of 2^width = 80; exhaustive: 2^15). The sampled
 *    distances are compared with sl2_map's, which must agree exactly.
 * Then FBS again with the first surface's sl2_index built beforehand (as a
 * nearest query or a matrix job's row reuses it), which must give the same
 * bits.
 * Prints one line per measurement and a summary table with the ratios
 * (scan time / search time; the scan runs on one thread, so its wall and
 * CPU times agree; the search uses T threads: "wall" compares elapsed
 * times, "cpu" compares CPU time summed over threads, the fair figure on a
 * machine shared with other jobs).
 *
 * This is a benchmark, not a test: nothing here asserts a time. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "sl2/sl2.h"
#include "../bench_util.h"
#include "../../core/src/bvh_int.h"

static void
die(const char *what, const sl2_error *err)
{
    bench_die("bench_match", what, err);
}

typedef struct pair_def {
    const char *name, *a, *b;
} pair_def;

static const pair_def PAIRS[] = {
    {"5k", "tosca_r5k/cat0.off", "tosca_r5k/cat1.off"},
    {"10k", "fsaverage5/lh.white.off", "fsaverage5/lh.pial.off"},
    {"20k", "tosca/horse0.off", "tosca/horse5.off"},
    {"32k", "conte69_32k/lh.midthickness.off", "conte69_32k/rh.midthickness.off"},
    {"50k", "tosca/david0.off", "tosca/david1.off"},
    {"5k-far", "tosca_r5k/cat0.off", "tosca_r5k/horse0.off"}, /* different classes: every query is far */
};

/* Is name one of the comma-separated entries of list? */
static int
in_list(const char *list, const char *name)
{
    size_t n = strlen(name);
    for (const char *p = list; *p;) {
        const char *e = strchr(p, ',');
        size_t len = e ? (size_t)(e - p) : strlen(p);
        if (len == n && strncmp(p, name, n) == 0) {
            return 1;
        }
        if (!e) {
            break;
        }
        p = e + 1;
    }
    return 0;
}

typedef struct shape {
    sl2_mesh *mesh;
    sl2_eigen *eig;
    sl2_embed *emb;
    double eig_s;
} shape;

static void
load(const char *dir, const char *rel, shape *s)
{
    char path[4096];
    snprintf(path, sizeof(path), "%s/%s", dir, rel);
    sl2_error err = {0};
    if (sl2_mesh_read(path, NULL, &s->mesh, &err) != SL2_OK) {
        die(path, &err);
    }
    double t0 = bench_wall_s();
    sl2_operator *op;
    if (sl2_operator_build(s->mesh, NULL, &op, &err) != SL2_OK) {
        die("operator", &err);
    }
    sl2_eigen_opts o;
    sl2_eigen_opts_init(&o);
    o.k = 30;
    if (sl2_eigen_solve(op, &o, &s->eig, &err) != SL2_OK) {
        die("eigen", &err);
    }
    sl2_operator_destroy(op);
    s->eig_s = bench_wall_s() - t0;
    if (sl2_embed_build(s->mesh, s->eig, 20, &s->emb, &err) != SL2_OK) {
        die("embed", &err);
    }
}

static void
unload(shape *s)
{
    sl2_embed_destroy(s->emb);
    sl2_eigen_destroy(s->eig);
    sl2_mesh_destroy(s->mesh);
}

/* Plain scan of `count` query vertices of q (evenly spread) against all
 * triangles of t, signs applied to the query. Returns seconds; checks the
 * distances against map_dist (sl2_map of q onto t). */
/* Medians of `runs` searches of (a, b) with o's indexes: wall time and
 * build_s; false (with a message) when a result differs from r's bits. */
static bool
time_indexed(const sl2_embed *a, const sl2_embed *b, const sl2_distance_opts *o, int runs,
             const sl2_distance_result *r, double *wall, double *build)
{
    double ti[100], tb[100];
    sl2_error err;
    sl2_error_clear(&err);
    for (int k = 0; k < runs; k++) {
        sl2_distance_result ri;
        double t0 = bench_wall_s();
        if (sl2_distance(a, b, o, &ri, &err) != SL2_OK) {
            die("distance with an index", &err);
        }
        ti[k] = bench_wall_s() - t0;
        tb[k] = ri.build_s;
        if (ri.distance != r->distance || ri.signs != r->signs || ri.ab != r->ab || ri.ba != r->ba) {
            fprintf(stderr, "bench_match: an index changed the result (%.17g against %.17g)\n", ri.distance,
                    r->distance);
            return false;
        }
    }
    qsort(ti, (size_t)runs, sizeof(double), bench_cmp_double);
    qsort(tb, (size_t)runs, sizeof(double), bench_cmp_double);
    *wall = ti[runs / 2];
    *build = tb[runs / 2];
    return true;
}

static double
scan(const sl2_embed *q, const sl2_embed *t, int n, uint64_t signs, size_t count, const double *map_dist,
     double *maxdiff)
{
    size_t nq = sl2_embed_vertex_count(q), nf = sl2_embed_face_count(t);
    const double *w = sl2_embed_points(q), *x = sl2_embed_points(t);
    int dq = sl2_embed_dim(q), dt = sl2_embed_dim(t);
    const int32_t *f = sl2_embed_faces(t);
    if (count > nq) {
        count = nq;
    }
    double t0 = bench_cpu_s(); /* one thread: CPU time, robust to other load */
    double md = 0.0;
    for (size_t c = 0; c < count; c++) {
        size_t i = c * nq / count;
        double qq[64];
        for (int k = 0; k < n; k++) {
            double v = w[i * (size_t)dq + (size_t)k];
            qq[k] = ((signs >> k) & 1u) ? -v : v;
        }
        double best = INFINITY;
        for (size_t l = 0; l < nf; l++) {
            double s, tt;
            double d = sl2i_point_triangle(qq, x + (size_t)f[3 * l] * (size_t)dt, x + (size_t)f[3 * l + 1] * (size_t)dt,
                                           x + (size_t)f[3 * l + 2] * (size_t)dt, n, &s, &tt);
            if (d < best) {
                best = d;
            }
        }
        double diff = fabs(sqrt(best) - map_dist[i]);
        if (diff > md) {
            md = diff;
        }
    }
    *maxdiff = md;
    return (bench_cpu_s() - t0) * (double)nq / (double)count;
}

int
main(int argc, char **argv)
{
    const char *list = NULL;
    int runs = 3, threads = 2, n = 20, n0 = 4, nex = 15;
    size_t exmax = 11000, sample = 200;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--pairs") && i + 1 < argc) {
            list = argv[++i];
        } else if (!strcmp(argv[i], "--runs") && i + 1 < argc) {
            runs = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--threads") && i + 1 < argc) {
            threads = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--exhaustive-max") && i + 1 < argc) {
            exmax = (size_t)atol(argv[++i]);
        } else if (!strcmp(argv[i], "--scan-sample") && i + 1 < argc) {
            sample = (size_t)atol(argv[++i]);
        } else if (!strcmp(argv[i], "--n") && i + 1 < argc) {
            n = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--n0") && i + 1 < argc) {
            n0 = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--nex") && i + 1 < argc) {
            nex = atoi(argv[++i]);
        } else {
            fprintf(stderr, "usage: bench_match [--pairs 5k,10k,20k,32k,50k,5k-far] [--runs R] [--threads T] "
                            "[--exhaustive-max N] [--scan-sample S] [--n N] [--n0 N0] [--nex NEX]\n");
            return 2;
        }
    }
    if (runs < 1 || runs > 99 || n < 1 || n > 20 || n0 < 1 || n0 > n || nex < 1 || nex > 20) {
        fprintf(stderr, "bench_match: --runs 1..99, --n 1..20, 1 <= --n0 <= n, --nex 1..20\n");
        return 2;
    }
    if (list) {
        /* every name must be a pair: a typo would silently measure nothing */
        char copy[256];
        snprintf(copy, sizeof copy, "%s", list);
        for (char *tok = strtok(copy, ","); tok; tok = strtok(NULL, ",")) {
            bool known = false;
            for (size_t p = 0; p < sizeof(PAIRS) / sizeof(PAIRS[0]); p++) {
                known = known || strcmp(tok, PAIRS[p].name) == 0;
            }
            if (!known) {
                fprintf(stderr, "bench_match: no pair named '%s'; the pairs are 5k, 10k, 20k, 32k, 50k, 5k-far\n", tok);
                return 2;
            }
        }
    }
    const char *dir = getenv("SL2_DATA_DIR");
    if (!dir) {
        dir = "../shared/data";
    }
    double fbs_vectors = 0;
    for (int s = 0; s < n; s += n0) {
        fbs_vectors += ldexp(1.0, n - s < n0 ? n - s : n0);
    }
    printf("# d_%d FBS n0=%d (%.0f sign vectors), exhaustive d_%d (%.0f), threads=%d, runs=%d, scan sample %zu\n", n,
           n0, fbs_vectors, nex, ldexp(1.0, nex), threads, runs, sample);
    char summary[16][256];
    int ns = 0;
    for (size_t p = 0; p < sizeof(PAIRS) / sizeof(PAIRS[0]); p++) {
        if (list && !in_list(list, PAIRS[p].name)) {
            continue;
        }
        shape A, B;
        load(dir, PAIRS[p].a, &A);
        load(dir, PAIRS[p].b, &B);
        size_t na = sl2_embed_vertex_count(A.emb), nb = sl2_embed_vertex_count(B.emb);
        printf("pair %s: %s (%zu v) vs %s (%zu v); eigen k=30 %.2f s + %.2f s\n", PAIRS[p].name, PAIRS[p].a, na,
               PAIRS[p].b, nb, A.eig_s, B.eig_s);
        fflush(stdout);
        sl2_distance_opts o;
        sl2_distance_opts_init(&o);
        o.n = n;
        o.n0 = n0;
        o.threads = threads;
        sl2_distance_result r;
        sl2_error err = {0};
        double t[100], tc[100];
        for (int k = 0; k < runs; k++) {
            double c0 = bench_cpu_s();
            double t0 = bench_wall_s();
            if (sl2_distance(A.emb, B.emb, &o, &r, &err) != SL2_OK) {
                die("distance", &err);
            }
            t[k] = bench_wall_s() - t0;
            tc[k] = bench_cpu_s() - c0;
            printf("  FBS d_%d run %d: %.4f s wall, %.4f s cpu (build %.4f, search %.4f) d=%.10g signs=%llx vectors=%llu pruned=%llu "
                   "deferred=%llu queries=%llu tri_tests/query=%.1f\n",
                   n, k, t[k], tc[k], r.build_s, r.search_s, r.distance, (unsigned long long)r.signs,
                   (unsigned long long)r.sign_vectors, (unsigned long long)r.pruned, (unsigned long long)r.deferred,
                   (unsigned long long)r.queries, r.queries ? (double)r.triangle_tests / (double)r.queries : 0.0);
            fflush(stdout);
        }
        qsort(t, (size_t)runs, sizeof(double), bench_cmp_double);
        qsort(tc, (size_t)runs, sizeof(double), bench_cmp_double);
        double fbs_med = t[runs / 2], fbs_cpu = tc[runs / 2];

        /* the same with A's index built beforehand (what a nearest query
         * or a matrix row reuses over its distances): the same bits */
        {
            double i0 = bench_wall_s();
            sl2_index *ia = NULL;
            if (sl2_index_build(A.emb, n, n0, &ia, &err) != SL2_OK) {
                die("index", &err);
            }
            double ib = bench_wall_s() - i0;
            sl2_distance_opts oi = o;
            oi.index_a = ia;
            double tw, tbuild;
            if (!time_indexed(A.emb, B.emb, &oi, runs, &r, &tw, &tbuild)) {
                return 1;
            }
            printf("  with A's index (built once in %.4f s, %.1f MB): FBS d_%d median %.4f s wall (build %.4f) against "
                   "%.4f s (%.2fx), the same bits\n",
                   ib, (double)sl2_index_bytes(ia) / 1e6, n, tw, tbuild, fbs_med, fbs_med / tw);
            /* and with both surfaces' indexes (what a store that kept every
             * shape's hierarchies would reuse): the search alone, once the
             * first run has built the levels' slabs */
            sl2_index *ibx = NULL;
            if (sl2_index_build(B.emb, n, n0, &ibx, &err) != SL2_OK) {
                die("index", &err);
            }
            oi.index_b = ibx;
            if (!time_indexed(A.emb, B.emb, &oi, runs, &r, &tw, &tbuild)) {
                return 1;
            }
            printf("  with both indexes (the search alone): FBS d_%d median %.4f s wall (build %.4f) against %.4f s "
                   "(%.2fx), the same bits\n",
                   n, tw, tbuild, fbs_med, fbs_med / tw);
            sl2_index_free(ibx);
            sl2_index_free(ia);
        }

        /* plain scan at the FBS signs, checked against sl2_map */
        double *da = malloc(na * sizeof(double)), *db = malloc(nb * sizeof(double));
        if (sl2_map(A.emb, B.emb, n, r.signs, threads, NULL, NULL, NULL, da, &err) != SL2_OK ||
            sl2_map(B.emb, A.emb, n, r.signs, threads, NULL, NULL, NULL, db, &err) != SL2_OK) {
            die("map", &err);
        }
        double md1, md2;
        double scan_one = scan(A.emb, B.emb, n, r.signs, sample, da, &md1) + scan(B.emb, A.emb, n, r.signs, sample, db, &md2);
        printf("  plain scan, one sign vector, both directions (extrapolated from %zu+%zu queries): %.3f s; "
               "max |scan - map| = %.3g\n",
               sample, sample, scan_one, fmax(md1, md2));
        double fbs_plain = scan_one * fbs_vectors;
        snprintf(summary[ns++], sizeof(summary[0]),
                 "%-4s %7zu %7zu  FBS d_%d %8.3f s wall %8.3f s cpu  scan %9.1f s  ratio wall %6.0f cpu %6.0f",
                 PAIRS[p].name, na, nb, n, fbs_med, fbs_cpu, fbs_plain, fbs_plain / fbs_med, fbs_plain / fbs_cpu);
        if (exmax > 0 && na <= exmax && nb <= exmax) {
            sl2_distance_opts e = o;
            e.n = nex;
            e.method = SL2_SEARCH_EXHAUSTIVE;
            double c0 = bench_cpu_s();
            double t0 = bench_wall_s();
            sl2_distance_result x;
            if (sl2_distance(A.emb, B.emb, &e, &x, &err) != SL2_OK) {
                die("exhaustive", &err);
            }
            double ex_s = bench_wall_s() - t0, ex_cpu = bench_cpu_s() - c0;
            /* FBS at the same n for comparison */
            sl2_distance_opts f = o;
            f.n = nex;
            sl2_distance_result fr;
            sl2_distance(A.emb, B.emb, &f, &fr, &err);
            printf("  exhaustive d_%d: %.3f s wall %.3f s cpu d=%.10g signs=%llx vectors=%llu pruned=%llu queries=%llu; FBS d_%d=%.10g "
                   "(rel. excess %.3g)\n",
                   nex, ex_s, ex_cpu, x.distance, (unsigned long long)x.signs, (unsigned long long)x.sign_vectors,
                   (unsigned long long)x.pruned, (unsigned long long)x.queries, nex, fr.distance,
                   (fr.distance - x.distance) / x.distance);
            double ex_plain = scan_one * ldexp(1.0, nex) * (double)nex / (double)n;
            snprintf(summary[ns++], sizeof(summary[0]),
                     "%-4s %7zu %7zu  exh d_%d %8.3f s wall %8.3f s cpu  scan %9.0f s  ratio wall %6.0f cpu %6.0f",
                     PAIRS[p].name, na, nb, nex, ex_s, ex_cpu, ex_plain, ex_plain / ex_s, ex_plain / ex_cpu);
        }
        fflush(stdout);
        free(da);
        free(db);
        unload(&A);
        unload(&B);
    }
    printf("# summary (median wall times; scan = plain O(N*L) per sign vector x sign vectors, 1 thread;\n"
           "# the exhaustive scan is scaled by %d/%d dimensions)\n", nex, n);
    for (int i = 0; i < ns; i++) {
        printf("%s\n", summary[i]);
    }
    return 0;
}
