/* core/src/util.h: internal helpers shared by core's .c files (prefix sl2i_).
 * Not installed, not API. Knows nothing of geometry. */
#ifndef SL2_UTIL_H
#define SL2_UTIL_H

#include <stddef.h>
#include <stdint.h>
#include <stdbool.h>
#include <string.h>

#include "sl2/error.h"

/* Record an error (first error wins). `where` may be NULL. Returns code so
 * that callers can write `return SL2_ERR(err, SL2_EMESH, "face 7", "...")`. */
sl2_status sl2i_error_set(sl2_error *err, sl2_status code, const char *file, int line,
                          const char *where, const char *fmt, ...)
    __attribute__((format(printf, 6, 7)));

#define SL2_ERR(err, code, where, ...) \
    sl2i_error_set((err), (code), __FILE__, __LINE__, (where), __VA_ARGS__)

/* Record an out-of-memory error for an allocation of `what`. */
#define SL2_ENOMEM_ERR(err, what) \
    SL2_ERR((err), SL2_ENOMEM, NULL, "out of memory while allocating %s", (what))

/* All allocation in core goes through these so tests can inject failures.
 * sl2i_malloc_array returns NULL on overflow of n*size as well. */
void *sl2i_malloc(size_t size);
void *sl2i_calloc(size_t n, size_t size);
void *sl2i_realloc(void *p, size_t size);
void *sl2i_malloc_array(size_t n, size_t size);
/* As sl2i_malloc_array, for a large array filled once and then read at
 * random: on Linux asks for transparent huge pages (a hint). */
void *sl2i_malloc_big(size_t n, size_t size);
void sl2i_free(void *p);

/* true when a*b overflows size_t. */
static inline bool sl2i_mul_overflow(size_t a, size_t b, size_t *out)
{
    return __builtin_mul_overflow(a, b, out);
}

/* Little-endian fields of the binary formats (spectrum files, packed
 * folds), whatever the host's byte order. */
static inline void sl2i_put_le32(unsigned char *p, uint32_t v)
{
    for (int i = 0; i < 4; i++) {
        p[i] = (unsigned char)(v >> (8 * i));
    }
}

static inline void sl2i_put_le64(unsigned char *p, uint64_t v)
{
    for (int i = 0; i < 8; i++) {
        p[i] = (unsigned char)(v >> (8 * i));
    }
}

static inline uint32_t sl2i_get_le32(const unsigned char *p)
{
    uint32_t v = 0;
    for (int i = 0; i < 4; i++) {
        v |= (uint32_t)p[i] << (8 * i);
    }
    return v;
}

static inline uint64_t sl2i_get_le64(const unsigned char *p)
{
    uint64_t v = 0;
    for (int i = 0; i < 8; i++) {
        v |= (uint64_t)p[i] << (8 * i);
    }
    return v;
}

static inline void sl2i_put_lef64(unsigned char *p, double d)
{
    uint64_t v;
    memcpy(&v, &d, 8);
    sl2i_put_le64(p, v);
}

static inline double sl2i_get_lef64(const unsigned char *p)
{
    uint64_t v = sl2i_get_le64(p);
    double d;
    memcpy(&d, &v, 8);
    return d;
}

/* Monotonic wall clock in seconds. */
double sl2i_now(void);

/* The most memory this process can hold, in bytes: the physical memory,
 * or the address-space limit (RLIMIT_AS) when that is lower; SIZE_MAX when
 * unknown. A single allocation above it cannot succeed (or would thrash),
 * so a request that needs one is refused up front as too large. */
size_t sl2i_memory_cap(void);

#endif
