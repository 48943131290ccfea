/* bench/bench_util.h: what every benchmark program needs (clocks, fatal
 * errors, sorting for medians), once. Header-only: static functions. */
#ifndef SL2_BENCH_UTIL_H
#define SL2_BENCH_UTIL_H

#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "sl2/error.h"

/* CPU seconds of the process (all threads) */
static inline double
bench_cpu_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* monotonic wall seconds */
static inline double
bench_wall_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* "PROG: what: the error's message" on stderr, exit status 2 */
static inline void
bench_die(const char *prog, const char *what, const sl2_error *err)
{
    fprintf(stderr, "%s: %s%s%s\n", prog, what, err ? ": " : "", err ? err->message : "");
    exit(2);
}

/* qsort comparator of doubles, ascending */
static inline int
bench_cmp_double(const void *x, const void *y)
{
    double a = *(const double *)x, b = *(const double *)y;
    return (a > b) - (a < b);
}

#endif
