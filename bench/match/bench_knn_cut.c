/* bench/match/bench_knn_cut.c: the staged exact k-nearest search as the
 * daemon runs it (bounds: exhaustive d_2, d_4; ranked: FBS d_n or
 * exhaustive d_n), without (sl2_knn_staged) and with the k-th best value
 * as sl2_distance's cutoff (sl2_knn_staged_cut), in the same process.
 *
 *   bench_knn_cut QUERY.spec CAND.spec... [--k K] [--n N] [--n0 N0]
 *                 [--exhaustive] [--threads T]
 *
 * Prints the CPU time (summed over the search's threads) and the calls of
 * both searches, and checks that their answers are identical (exit 1 if
 * not). This is a benchmark, not a test: nothing here asserts a time. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "sl2/sl2.h"
#include "../bench_util.h"
#include "sl2/retrieval.h"

#define MAX_CAND 256
#define NLEV 2

typedef struct ctx {
    sl2_embed *q, *c[MAX_CAND];
    int n, n0, threads;
    sl2_search method;
    double level_cpu[NLEV + 1];
} ctx;

static const int BOUND_N[NLEV] = {2, 4};

static sl2_status
call(ctx *c, size_t x, int level, double cutoff, double *v, bool *above, sl2_error *err)
{
    sl2_distance_opts o;
    sl2_distance_opts_init(&o);
    o.n = level < NLEV ? BOUND_N[level] : c->n;
    o.n0 = level < NLEV ? BOUND_N[level] : c->n0;
    o.method = level < NLEV ? SL2_SEARCH_EXHAUSTIVE : c->method;
    o.threads = c->threads;
    o.cutoff = cutoff;
    sl2_distance_result r;
    double t0 = bench_cpu_s();
    sl2_status st = sl2_distance(c->q, c->c[x], &o, &r, err);
    c->level_cpu[level] += bench_cpu_s() - t0;
    *v = r.distance;
    if (above) {
        *above = r.above_cutoff;
    }
    return st;
}

static sl2_status
plain_fn(void *user, size_t x, int level, double *v, sl2_error *err)
{
    return call(user, x, level, INFINITY, v, NULL, err);
}

static sl2_status
cut_fn(void *user, size_t x, int level, double cutoff, double *v, bool *above, sl2_error *err)
{
    return call(user, x, level, cutoff, v, above, err);
}

static sl2_embed *
load(const char *path, int n)
{
    sl2_error err;
    sl2_error_clear(&err);
    sl2_mesh *m;
    sl2_eigen *e;
    sl2_embed *em = NULL;
    if (sl2_spectrum_read(path, &m, &e, &err) != SL2_OK || sl2_embed_build(m, e, n, &em, &err) != SL2_OK) {
        fprintf(stderr, "bench_knn_cut: %s: %s\n", path, err.message);
        exit(2);
    }
    sl2_mesh_destroy(m);
    sl2_eigen_destroy(e);
    return em;
}

int
main(int argc, char **argv)
{
    ctx c;
    memset(&c, 0, sizeof(c));
    c.n = 20;
    c.n0 = 4;
    c.threads = 1;
    c.method = SL2_SEARCH_FBS;
    size_t k = 3, nc = 0;
    const char *files[MAX_CAND + 1];
    size_t nf = 0;
    for (int i = 1; i < argc; i++) {
        const char *s = argv[i];
        bool more = i + 1 < argc;
        if (strcmp(s, "--k") == 0 && more) {
            k = (size_t)atoi(argv[++i]);
        } else if (strcmp(s, "--n") == 0 && more) {
            c.n = atoi(argv[++i]);
        } else if (strcmp(s, "--n0") == 0 && more) {
            c.n0 = atoi(argv[++i]);
        } else if (strcmp(s, "--threads") == 0 && more) {
            c.threads = atoi(argv[++i]);
        } else if (strcmp(s, "--exhaustive") == 0) {
            c.method = SL2_SEARCH_EXHAUSTIVE;
        } else if (nf <= MAX_CAND) {
            files[nf++] = s;
        } else {
            fprintf(stderr, "bench_knn_cut: at most %d candidates\n", MAX_CAND);
            return 2;
        }
    }
    if (nf < 2 || k < 1 || k > MAX_CAND) {
        fprintf(stderr, "usage: bench_knn_cut QUERY.spec CAND.spec... [--k K] [--n N] [--n0 N0] [--exhaustive] "
                        "[--threads T]\n");
        return 2;
    }
    c.q = load(files[0], c.n);
    for (size_t i = 1; i < nf; i++) {
        c.c[nc++] = load(files[i], c.n);
    }
    size_t idx[2][MAX_CAND], calls[2][NLEV + 1];
    double val[2][MAX_CAND], cpu[2], lev[2][NLEV + 1];
    sl2_knn_result res[2];
    for (int mode = 0; mode < 2; mode++) {
        sl2_error err;
        sl2_error_clear(&err);
        memset(c.level_cpu, 0, sizeof(c.level_cpu));
        double t0 = bench_cpu_s();
        sl2_status st = mode == 0 ? sl2_knn_staged(nc, NLEV, NULL, NULL, k, plain_fn, &c, idx[0], val[0], calls[0],
                                                   &res[0], &err)
                                  : sl2_knn_staged_cut(nc, NLEV, NULL, NULL, k, cut_fn, &c, idx[1], val[1], calls[1],
                                                       &res[1], &err);
        cpu[mode] = bench_cpu_s() - t0;
        memcpy(lev[mode], c.level_cpu, sizeof(c.level_cpu));
        if (st != SL2_OK) {
            fprintf(stderr, "bench_knn_cut: %s\n", err.message);
            return 2;
        }
    }
    printf("query %s, %zu candidates, k = %zu, %s n=%d n0=%d, bounds exhaustive d_2, d_4, threads %d\n", files[0], nc,
           k, c.method == SL2_SEARCH_FBS ? "FBS" : "exhaustive", c.n, c.n0, c.threads);
    for (int mode = 0; mode < 2; mode++) {
        printf("%-10s cpu %8.3f s (bounds %.3f + %.3f, full %.3f)  calls d_2 %zu d_4 %zu full %zu  cut %zu bounds_cut %zu\n",
               mode ? "cutoff" : "no cutoff", cpu[mode], lev[mode][0], lev[mode][1], lev[mode][2], calls[mode][0],
               calls[mode][1], calls[mode][2], res[mode].cut, res[mode].bounds_cut);
    }
    printf("ratio cpu cutoff / no cutoff: %.2f\n", cpu[1] / cpu[0]);
    bool same = res[0].found == res[1].found;
    for (size_t j = 0; same && j < res[0].found; j++) {
        same = idx[0][j] == idx[1][j] && val[0][j] == val[1][j];
        printf("  %zu. %s %.17g\n", j + 1, files[1 + idx[1][j]], val[1][j]);
    }
    printf("same answer: %s\n", same ? "yes" : "NO");
    sl2_embed_destroy(c.q);
    for (size_t i = 0; i < nc; i++) {
        sl2_embed_destroy(c.c[i]);
    }
    return same ? 0 : 1;
}
