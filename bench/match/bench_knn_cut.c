/* bench/match/bench_knn_cut.c: the staged exact k-nearest search as the
 * daemon runs it (ranked: FBS d_n or exhaustive d_n), without
 * (sl2_knn_staged) and with the k-th best value as sl2_distance's cutoff
 * (sl2_knn_staged_cut), in the same process.
 *
 *   bench_knn_cut QUERY.spec CAND.spec... [--k K] [--n N] [--n0 N0]
 *                 [--exhaustive] [--threads T] [--levels SPEC]
 *                 [--compare SPEC] [--no-plain]
 *
 * SPEC: the bound levels, cheapest first, comma-separated: dM is the
 * exhaustive d_M, fD/L the folded bound (sl2_fold_bound) with vertex
 * clusters of depth D (-1: every vertex) and triangle groups of L. Default
 * d2,d4 (the daemon before folded bounds). --compare runs the cutoff search
 * again with another SPEC. The folds are built once per shape before the
 * searches (like the daemon's shape cache); their build time is printed.
 *
 * Prints the CPU time (summed over the search's threads) and the calls of
 * every search, and checks that their answers are identical (exit 1 if
 * not). This is a benchmark, not a test: nothing here asserts a time. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "sl2/sl2.h"
#include "../bench_util.h"
#include "sl2/retrieval.h"

#define MAX_CAND 1024
#define MAX_LEV 8

typedef struct bound_level {
    int m;           /* > 0: exhaustive d_m */
    int depth, leaf; /* m == 0: folded bound */
} bound_level;

typedef struct ctx {
    sl2_embed *q, *c[MAX_CAND];
    sl2_fold *fq, *fc[MAX_CAND];
    int n, n0, threads;
    sl2_search method;
    int nlev;
    bound_level lev[MAX_LEV];
    double level_cpu[MAX_LEV + 1];
} ctx;

static int
parse_levels(const char *spec, bound_level *lev)
{
    int count = 0;
    const char *p = spec;
    while (*p && count < MAX_LEV) {
        bound_level l = {0, 0, 1};
        char *end;
        if (*p == 'd') {
            l.m = (int)strtol(p + 1, &end, 10);
        } else if (*p == 'f') {
            l.depth = (int)strtol(p + 1, &end, 10);
            if (*end != '/') {
                return -1;
            }
            l.leaf = (int)strtol(end + 1, &end, 10);
        } else {
            return -1;
        }
        if (*end != ',' && *end != 0) {
            return -1;
        }
        lev[count++] = l;
        p = *end ? end + 1 : end;
    }
    return *p ? -1 : count;
}

static sl2_status
call(ctx *c, size_t x, int level, double cutoff, double *v, bool *above, sl2_error *err)
{
    if (level < c->nlev && c->lev[level].m == 0) {
        double t0 = bench_cpu_s();
        *v = sl2_fold_bound(c->fq, c->fc[x], c->lev[level].depth, c->lev[level].leaf, cutoff);
        c->level_cpu[level] += bench_cpu_s() - t0;
        if (above) {
            *above = *v > cutoff;
        }
        return SL2_OK;
    }
    sl2_distance_opts o;
    sl2_distance_opts_init(&o);
    o.n = level < c->nlev ? c->lev[level].m : c->n;
    o.n0 = level < c->nlev ? c->lev[level].m : c->n0;
    o.method = level < c->nlev ? SL2_SEARCH_EXHAUSTIVE : c->method;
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

static void
print_levels(const ctx *c)
{
    for (int l = 0; l < c->nlev; l++) {
        if (c->lev[l].m) {
            printf("%sd%d", l ? "," : "", c->lev[l].m);
        } else {
            printf("%sf%d/%d", l ? "," : "", c->lev[l].depth, c->lev[l].leaf);
        }
    }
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
    const char *spec[2] = {"d2,d4", NULL};
    bool plain = true;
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
        } else if (strcmp(s, "--levels") == 0 && more) {
            spec[0] = argv[++i];
        } else if (strcmp(s, "--compare") == 0 && more) {
            spec[1] = argv[++i];
        } else if (strcmp(s, "--no-plain") == 0) {
            plain = false;
        } else if (strcmp(s, "--exhaustive") == 0) {
            c.method = SL2_SEARCH_EXHAUSTIVE;
        } else if (nf <= MAX_CAND) {
            files[nf++] = s;
        } else {
            fprintf(stderr, "bench_knn_cut: at most %d candidates\n", MAX_CAND);
            return 2;
        }
    }
    bound_level levs[2][MAX_LEV];
    int nlevs[2] = {0, 0};
    for (int i = 0; i < 2; i++) {
        if (spec[i] && (nlevs[i] = parse_levels(spec[i], levs[i])) < 0) {
            fprintf(stderr, "bench_knn_cut: bad level list '%s' (e.g. f6/32,f10/1,d4)\n", spec[i]);
            return 2;
        }
    }
    if (nf < 2 || k < 1 || k > MAX_CAND) {
        fprintf(stderr, "usage: bench_knn_cut QUERY.spec CAND.spec... [--k K] [--n N] [--n0 N0] [--exhaustive] "
                        "[--threads T] [--levels SPEC] [--compare SPEC] [--no-plain]\n");
        return 2;
    }
    c.q = load(files[0], c.n);
    for (size_t i = 1; i < nf; i++) {
        c.c[nc++] = load(files[i], c.n);
    }
    bool folds = false; /* a fold level in either list: build the folds */
    for (int i = 0; i < 2; i++) {
        for (int l = 0; l < nlevs[i]; l++) {
            folds = folds || levs[i][l].m == 0;
        }
    }
    double fold_cpu = bench_cpu_s();
    if (folds) {
        sl2_error err;
        sl2_error_clear(&err);
        if (sl2_fold_build(c.q, c.n, &c.fq, &err) != SL2_OK) {
            fprintf(stderr, "bench_knn_cut: %s\n", err.message);
            return 2;
        }
        for (size_t i = 0; i < nc; i++) {
            if (sl2_fold_build(c.c[i], c.n, &c.fc[i], &err) != SL2_OK) {
                fprintf(stderr, "bench_knn_cut: %s: %s\n", files[i + 1], err.message);
                return 2;
            }
        }
    }
    fold_cpu = bench_cpu_s() - fold_cpu;
    printf("query %s, %zu candidates, k = %zu, %s n=%d n0=%d, threads %d; folds built in %.3f s CPU (%.1f ms each)\n",
           files[0], nc, k, c.method == SL2_SEARCH_FBS ? "FBS" : "exhaustive", c.n, c.n0, c.threads, fold_cpu,
           1e3 * fold_cpu / (double)(nc + 1));
    /* runs: plain (no cutoff) with spec 0, cutoff with spec 0, cutoff with spec 1 */
    size_t idx[3][MAX_CAND], calls[3][MAX_LEV + 1];
    double val[3][MAX_CAND], cpu[3];
    sl2_knn_result res[3];
    bool ran[3] = {plain, true, spec[1] != NULL};
    int first = -1;
    bool same = true;
    for (int mode = 0; mode < 3; mode++) {
        if (!ran[mode]) {
            continue;
        }
        int sp = mode == 2 ? 1 : 0;
        c.nlev = nlevs[sp];
        memcpy(c.lev, levs[sp], sizeof c.lev);
        sl2_error err;
        sl2_error_clear(&err);
        memset(c.level_cpu, 0, sizeof(c.level_cpu));
        double t0 = bench_cpu_s();
        sl2_status st = mode == 0 ? sl2_knn_staged(nc, c.nlev, NULL, NULL, k, plain_fn, &c, idx[mode], val[mode],
                                                   calls[mode], &res[mode], &err)
                                  : sl2_knn_staged_cut(nc, c.nlev, NULL, NULL, k, cut_fn, &c, idx[mode], val[mode],
                                                       calls[mode], &res[mode], &err);
        cpu[mode] = bench_cpu_s() - t0;
        if (st != SL2_OK) {
            fprintf(stderr, "bench_knn_cut: %s\n", err.message);
            return 2;
        }
        printf("%-10s levels ", mode == 0 ? "no cutoff" : "cutoff");
        print_levels(&c);
        printf(": cpu %8.3f s (", cpu[mode]);
        for (int l = 0; l <= c.nlev; l++) {
            printf("%s%.3f", l ? " + " : "", c.level_cpu[l]);
        }
        printf(")  calls");
        for (int l = 0; l <= c.nlev; l++) {
            printf(" %zu", calls[mode][l]);
        }
        printf("  cut %zu bounds_cut %zu\n", res[mode].cut, res[mode].bounds_cut);
        if (first < 0) {
            first = mode;
        } else {
            same = same && res[mode].found == res[first].found;
            for (size_t j = 0; same && j < res[first].found; j++) {
                same = idx[mode][j] == idx[first][j] && val[mode][j] == val[first][j];
            }
        }
    }
    if (ran[0]) {
        printf("ratio cpu cutoff / no cutoff: %.2f\n", cpu[1] / cpu[0]);
    }
    if (ran[2]) {
        printf("ratio cpu --compare / --levels (both with cutoffs): %.3f\n", cpu[2] / cpu[1]);
    }
    for (size_t j = 0; j < res[first].found; j++) {
        printf("  %zu. %s %.17g\n", j + 1, files[1 + idx[first][j]], val[first][j]);
    }
    printf("same answer: %s\n", same ? "yes" : "NO");
    sl2_embed_destroy(c.q);
    sl2_fold_destroy(c.fq);
    for (size_t i = 0; i < nc; i++) {
        sl2_embed_destroy(c.c[i]);
        sl2_fold_destroy(c.fc[i]);
    }
    return same ? 0 : 1;
}
