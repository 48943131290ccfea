#define _POSIX_C_SOURCE 200809L
#include "tap.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int tap_n;
static int tap_failed;

static void
vline(bool cond, const char *fmt, va_list ap)
{
    tap_n++;
    if (!cond) {
        tap_failed++;
    }
    printf("%s %d - ", cond ? "ok" : "not ok", tap_n);
    vprintf(fmt, ap);
    printf("\n");
    fflush(stdout);
}

bool
tap_ok(bool cond, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vline(cond, fmt, ap);
    va_end(ap);
    return cond;
}

bool
tap_near(double got, double want, double tol, const char *fmt, ...)
{
    bool cond = isfinite(got) && fabs(got - want) <= tol;
    va_list ap;
    va_start(ap, fmt);
    vline(cond, fmt, ap);
    va_end(ap);
    if (!cond) {
        printf("# got %.17g want %.17g (tol %.3g, diff %.3g)\n", got, want, tol, fabs(got - want));
    }
    return cond;
}

bool
tap_str(const char *got, const char *want, const char *fmt, ...)
{
    bool cond = got && want && strcmp(got, want) == 0;
    va_list ap;
    va_start(ap, fmt);
    vline(cond, fmt, ap);
    va_end(ap);
    if (!cond) {
        printf("# got  \"%s\"\n# want \"%s\"\n", got ? got : "(null)", want ? want : "(null)");
    }
    return cond;
}

void
tap_diag(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    printf("# ");
    vprintf(fmt, ap);
    printf("\n");
    va_end(ap);
    fflush(stdout);
}

int
tap_done(void)
{
    printf("1..%d\n", tap_n);
    if (tap_n == 0) {
        printf("# no checks ran\n");
        return 1;
    }
    return tap_failed ? 1 : 0;
}

static const char *
path_in(const char *var, const char *rel)
{
    static char buf[4096];
    const char *dir = getenv(var);
    if (!dir || !*dir) {
        tap_n++;
        printf("not ok %d - environment variable %s is not set (run through meson test)\n",
               tap_n, var);
        printf("1..%d\n", tap_n);
        exit(1);
    }
    snprintf(buf, sizeof(buf), "%s/%s", dir, rel);
    return buf;
}

const char *
tap_data(const char *rel)
{
    return path_in("SL2_DATA_DIR", rel);
}

const char *
tap_testdata(const char *rel)
{
    return path_in("SL2_TEST_DATA", rel);
}

char *
tap_slurp(const char *path, size_t *size)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        tap_n++;
        printf("not ok %d - cannot open %s\n1..%d\n", tap_n, path, tap_n);
        exit(1);
    }
    size_t cap = 1 << 16, len = 0;
    char *buf = malloc(cap + 1);
    size_t r;
    while (buf && (r = fread(buf + len, 1, cap - len, f)) > 0) {
        len += r;
        if (len == cap) {
            cap *= 2;
            buf = realloc(buf, cap + 1);
        }
    }
    fclose(f);
    if (!buf) {
        tap_n++;
        printf("not ok %d - out of memory reading %s\n1..%d\n", tap_n, path, tap_n);
        exit(1);
    }
    buf[len] = '\0';
    if (size) {
        *size = len;
    }
    return buf;
}
