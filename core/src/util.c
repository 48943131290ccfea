/* core/src/util.c: error recording, the allocation wrapper, clocks. */
#define _POSIX_C_SOURCE 200809L
#include "util.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <stdatomic.h>
#include <stdint.h>
#include <sys/resource.h>
#include <unistd.h>
#if defined(__linux__)
#include <sys/mman.h>
#endif

#include "sl2/alloc_test.h"

void
sl2_error_clear(sl2_error *err)
{
    if (!err) {
        return;
    }
    memset(err, 0, sizeof(*err));
}

const char *
sl2_status_name(sl2_status s)
{
    switch (s) {
    case SL2_OK: return "ok";
    case SL2_EINVAL: return "invalid_argument";
    case SL2_ENOMEM: return "out_of_memory";
    case SL2_EIO: return "io_error";
    case SL2_EFORMAT: return "bad_format";
    case SL2_EMESH: return "mesh_invalid";
    case SL2_ELIMIT: return "limit_exceeded";
    case SL2_ENUMERIC: return "numerical_failure";
    case SL2_ENOCONV: return "no_convergence";
    case SL2_ECANCELED: return "canceled";
    case SL2_EINTERNAL: return "internal_error";
    }
    return "unknown";
}

const char *
sl2_status_str(sl2_status s)
{
    switch (s) {
    case SL2_OK: return "no error";
    case SL2_EINVAL: return "invalid argument";
    case SL2_ENOMEM: return "out of memory";
    case SL2_EIO: return "input/output error";
    case SL2_EFORMAT: return "malformed input";
    case SL2_EMESH: return "unusable mesh";
    case SL2_ELIMIT: return "limit exceeded";
    case SL2_ENUMERIC: return "numerical failure";
    case SL2_ENOCONV: return "eigensolver did not converge";
    case SL2_ECANCELED: return "canceled";
    case SL2_EINTERNAL: return "internal error";
    }
    return "unknown status";
}

sl2_status
sl2i_error_set(sl2_error *err, sl2_status code, const char *file, int line, const char *where,
               const char *fmt, ...)
{
    if (!err || err->code != SL2_OK) {
        return code;
    }
    err->code = code;
    err->src_file = file;
    err->src_line = line;
    snprintf(err->where, sizeof(err->where), "%s", where ? where : "");
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err->message, sizeof(err->message), fmt, ap);
    va_end(ap);
    return code;
}

/* ---- allocation with failure injection ---- */

/* Atomic because core functions may allocate from worker threads; the
 * injection itself is meant for single-threaded tests. */
static _Atomic int64_t fail_after = -1;
static _Atomic int64_t alloc_count;

void
sl2_test_fail_alloc_after(int64_t n)
{
    fail_after = n;
}

int64_t
sl2_test_alloc_count(void)
{
    return alloc_count;
}

static bool
should_fail(void)
{
    atomic_fetch_add(&alloc_count, 1);
    if (atomic_load(&fail_after) < 0) {
        return false;
    }
    if (atomic_fetch_sub(&fail_after, 1) == 0) {
        atomic_store(&fail_after, -1);
        return true;
    }
    return false;
}

void *
sl2i_malloc(size_t size)
{
    if (should_fail()) {
        return NULL;
    }
    return malloc(size ? size : 1);
}

void *
sl2i_calloc(size_t n, size_t size)
{
    if (should_fail()) {
        return NULL;
    }
    return calloc(n ? n : 1, size ? size : 1);
}

void *
sl2i_realloc(void *p, size_t size)
{
    if (should_fail()) {
        return NULL;
    }
    return realloc(p, size ? size : 1);
}

void *
sl2i_malloc_array(size_t n, size_t size)
{
    size_t total;
    if (sl2i_mul_overflow(n, size, &total)) {
        return NULL;
    }
    return sl2i_malloc(total);
}

void *
sl2i_malloc_big(size_t n, size_t size)
{
    void *p = sl2i_malloc_array(n, size);
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    /* A large array that is filled once and then read at random (a
     * hierarchy's triangles, its slabs): ask for transparent huge pages
     * over its 2 MiB-aligned interior, so that filling it takes a few
     * page faults instead of thousands. Only a hint: no error either way. */
    const uintptr_t huge = (uintptr_t)2 << 20;
    if (p && n * size >= 2 * huge) {
        uintptr_t lo = ((uintptr_t)p + huge - 1) & ~(huge - 1);
        uintptr_t hi = ((uintptr_t)p + n * size) & ~(huge - 1);
        if (hi > lo) {
            (void)madvise((void *)lo, hi - lo, MADV_HUGEPAGE);
        }
    }
#endif
    return p;
}

void
sl2i_free(void *p)
{
    free(p);
}

double
sl2i_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

size_t
sl2i_memory_cap(void)
{
    size_t cap = SIZE_MAX;
#if defined(_SC_PHYS_PAGES) && defined(_SC_PAGESIZE)
    long pages = sysconf(_SC_PHYS_PAGES), psize = sysconf(_SC_PAGESIZE);
    if (pages > 0 && psize > 0 && (uint64_t)pages <= SIZE_MAX / (uint64_t)psize) {
        cap = (size_t)pages * (size_t)psize;
    }
#endif
    struct rlimit rl;
    if (getrlimit(RLIMIT_AS, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY &&
        (uint64_t)rl.rlim_cur < (uint64_t)cap) {
        cap = (size_t)rl.rlim_cur;
    }
    return cap;
}
