/* sl2/alloc_test.h: allocation-failure injection, for tests only.
 * sl2_test_fail_alloc_after(n): the (n+1)-th allocation from now fails
 * (n = 0: the next one); -1 disables. Not thread-safe; call it from a
 * single-threaded test. sl2_test_alloc_count(): allocations since start. */
#ifndef SL2_ALLOC_TEST_H
#define SL2_ALLOC_TEST_H
#include <stdint.h>
#ifdef __cplusplus
extern "C" {
#endif
void sl2_test_fail_alloc_after(int64_t n);
int64_t sl2_test_alloc_count(void);
#ifdef __cplusplus
}
#endif
#endif
