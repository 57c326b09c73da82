/* fail_alloc.h — allocation-failure injection for tests (tests/support/fail_alloc.cpp).
 *
 * A test executable linked with
 *   -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc,--wrap=free,--wrap=aligned_alloc,--wrap=posix_memalign
 * (see tests/test_api_misuse_alloc.cmake) routes every allocation of its own objects —
 * dynem_static's included — through these wrappers; fail_alloc.cpp also replaces the
 * global operator new / delete, so the C++ shim, tinygltf and Draco's allocations count
 * too. Shared libraries' C allocations (libc, OpenEXR, cmocka) are not wrapped.
 *
 *   fail_alloc_arm(n);   the n-th allocation from now (1 = the next) returns NULL
 *                        (operator new: throws std::bad_alloc); all others succeed
 *   ... call under test ...
 *   fail_alloc_disarm(); fail_alloc_injected() says whether the failure happened
 *
 * Tracking: between fail_alloc_track_begin() and fail_alloc_track_end() every block
 * allocated through the wrappers is remembered until freed; track_end returns how many are
 * still live (a leak when the calls in between should have freed everything). Thread-safe
 * (a session's worker thread allocates too). Works under ASan: __real_malloc is ASan's. */
#ifndef DYNEM_TESTS_FAIL_ALLOC_H
#define DYNEM_TESTS_FAIL_ALLOC_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

void fail_alloc_arm(long n);
void fail_alloc_disarm(void);
/* 1 when the armed failure was injected since the last arm. */
int fail_alloc_injected(void);
/* Allocations seen through the wrappers since the process started (any thread). */
long fail_alloc_count(void);
void fail_alloc_track_begin(void);
/* Live tracked blocks (0 = no leak); the first one's size in *first_size if not NULL. */
long fail_alloc_track_end(size_t* first_size);

#ifdef __cplusplus
}
#endif

#endif
