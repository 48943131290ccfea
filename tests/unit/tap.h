/* tests/unit/tap.h: a tiny TAP producer for meson's `protocol: 'tap'`.
 * Every check prints one "ok N - ..." or "not ok N - ..." line; tap_done()
 * prints the plan and returns the exit status (nonzero if anything failed
 * or if no check ran at all, so an empty test cannot pass). */
#ifndef SL2_TAP_H
#define SL2_TAP_H

#include <stdbool.h>
#include <stddef.h>

bool tap_ok(bool cond, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
/* |got - want| <= tol (absolute). */
bool tap_near(double got, double want, double tol, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
/* strings equal (NULL-safe); prints both on failure. */
bool tap_str(const char *got, const char *want, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
void tap_diag(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
int tap_done(void);

/* Path of a file in the shared data collection ($SL2_DATA_DIR/rel) or in
 * tests/data ($SL2_TEST_DATA/rel); static buffer, overwritten per call.
 * Aborts the test (not ok + exit 1) if the variable is unset: a missing
 * fixture is a failure, never a skip. */
const char *tap_data(const char *rel);
const char *tap_testdata(const char *rel);

/* Read a whole file into a new buffer (free()); aborts the test on failure. */
char *tap_slurp(const char *path, size_t *size);

#endif
