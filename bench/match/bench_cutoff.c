/* bench/match/bench_cutoff.c: what a certified cutoff (sl2_distance_opts
 * .cutoff) saves on one pair, beside the run without cutoff in the same
 * process.
 *
 *   bench_cutoff A.spec B.spec [--n N] [--n0 N0] [--exhaustive] [--threads T]
 *                [--runs R] [--factor F ...]
 *
 * A, B are spectrum files (specl2 eigen -o). The pair's value v is computed
 * without cutoff; then for every factor F (default 0.9 and 1.1) the search
 * runs with cutoff = F * v. Each configuration runs R times (default 3)
 * and the median CPU time (summed over the search's threads) and wall time
 * are printed, with the ratio to the run without cutoff. The results are
 * checked as the header promises (above the cutoff: bound in (cutoff, v];
 * else bit-identical), and a failed check is an error (exit 1).
 *
 * This is a benchmark, not a test: nothing here asserts a time. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "sl2/sl2.h"
#include "../bench_util.h"

static void
die(const char *what, const sl2_error *err)
{
    bench_die("bench_cutoff", what, err);
}

#define MAX_RUNS 15
#define MAX_FACTORS 8

/* Median CPU and wall times of `runs` searches; the last result in *res. */
static void
timed(const sl2_embed *a, const sl2_embed *b, const sl2_distance_opts *o, int runs,
      sl2_distance_result *res, double *cpu, double *wall)
{
    double c[MAX_RUNS], w[MAX_RUNS];
    for (int r = 0; r < runs; r++) {
        sl2_error err;
        sl2_error_clear(&err);
        double c0 = bench_cpu_s(), w0 = bench_wall_s();
        if (sl2_distance(a, b, o, res, &err) != SL2_OK) {
            die("sl2_distance", &err);
        }
        c[r] = bench_cpu_s() - c0;
        w[r] = bench_wall_s() - w0;
    }
    qsort(c, (size_t)runs, sizeof(double), bench_cmp_double);
    qsort(w, (size_t)runs, sizeof(double), bench_cmp_double);
    *cpu = c[runs / 2];
    *wall = w[runs / 2];
}

int
main(int argc, char **argv)
{
    const char *pa = NULL, *pb = NULL;
    int n = 20, n0 = 4, threads = 1, runs = 3, nf = 0;
    bool exhaustive = false;
    double factors[MAX_FACTORS];
    for (int i = 1; i < argc; i++) {
        const char *s = argv[i];
        bool more = i + 1 < argc;
        if (strcmp(s, "--n") == 0 && more) {
            n = atoi(argv[++i]);
        } else if (strcmp(s, "--n0") == 0 && more) {
            n0 = atoi(argv[++i]);
        } else if (strcmp(s, "--threads") == 0 && more) {
            threads = atoi(argv[++i]);
        } else if (strcmp(s, "--runs") == 0 && more) {
            runs = atoi(argv[++i]);
        } else if (strcmp(s, "--factor") == 0 && more && nf < MAX_FACTORS) {
            factors[nf++] = atof(argv[++i]);
        } else if (strcmp(s, "--exhaustive") == 0) {
            exhaustive = true;
        } else if (!pa) {
            pa = s;
        } else if (!pb) {
            pb = s;
        } else {
            fprintf(stderr, "bench_cutoff: unexpected argument '%s'\n", s);
            return 2;
        }
    }
    if (!pa || !pb || runs < 1 || runs > MAX_RUNS) {
        fprintf(stderr, "usage: bench_cutoff A.spec B.spec [--n N] [--n0 N0] [--exhaustive] "
                        "[--threads T] [--runs 1..%d] [--factor F ...]\n", MAX_RUNS);
        return 2;
    }
    if (nf == 0) {
        factors[nf++] = 0.9;
        factors[nf++] = 1.1;
    }
    sl2_error err;
    sl2_error_clear(&err);
    sl2_mesh *ma, *mb;
    sl2_eigen *ga, *gb;
    if (sl2_spectrum_read(pa, &ma, &ga, &err) != SL2_OK) {
        die(pa, &err);
    }
    if (sl2_spectrum_read(pb, &mb, &gb, &err) != SL2_OK) {
        die(pb, &err);
    }
    sl2_embed *ea, *eb;
    if (sl2_embed_build(ma, ga, n, &ea, &err) != SL2_OK || sl2_embed_build(mb, gb, n, &eb, &err) != SL2_OK) {
        die("sl2_embed_build", &err);
    }
    sl2_distance_opts o;
    sl2_distance_opts_init(&o);
    o.n = n;
    o.n0 = n0;
    o.method = exhaustive ? SL2_SEARCH_EXHAUSTIVE : SL2_SEARCH_FBS;
    o.threads = threads;
    sl2_distance_result base;
    double bc, bw;
    timed(ea, eb, &o, runs, &base, &bc, &bw);
    printf("%s vs %s: %s n=%d n0=%d threads=%d runs=%d\n", pa, pb, exhaustive ? "exhaustive" : "FBS",
           n, n0, threads, runs);
    printf("no cutoff        value %.17g  cpu %.3f s  wall %.3f s  sign vectors %llu\n", base.distance,
           bc, bw, (unsigned long long)base.sign_vectors);
    int bad = 0;
    for (int f = 0; f < nf; f++) {
        sl2_distance_result r;
        double c, w;
        o.cutoff = factors[f] * base.distance;
        timed(ea, eb, &o, runs, &r, &c, &w);
        bool ok = r.above_cutoff
                      ? (r.distance > o.cutoff && r.distance <= base.distance)
                      : (r.distance == base.distance && r.ab == base.ab && r.ba == base.ba &&
                         r.signs == base.signs);
        bad += !ok;
        printf("cutoff %.2f x v   %s %.17g  cpu %.3f s (%.2f x)  wall %.3f s  sign vectors %llu%s\n",
               factors[f], r.above_cutoff ? "bound" : "value", r.distance, c, c / bc, w,
               (unsigned long long)r.sign_vectors, ok ? "" : "  CHECK FAILED");
    }
    sl2_embed_destroy(ea);
    sl2_embed_destroy(eb);
    sl2_mesh_destroy(ma);
    sl2_mesh_destroy(mb);
    sl2_eigen_destroy(ga);
    sl2_eigen_destroy(gb);
    return bad ? 1 : 0;
}
