/* fuzz_limits.h — what every fuzz target shares: the image-pixel cap (plugin/internal.h)
 * lowered so that a crafted header that promises the public limit's 3 GiB is refused
 * cheaply instead of making each execution allocate and fill gigabytes; the code path
 * and every check stay those of the real limit. And an abort that names a broken
 * contract, so that a wrong result is a finding like a crash. */
#ifndef DYNEM_FUZZ_LIMITS_H
#define DYNEM_FUZZ_LIMITS_H

#include "dynem/dynem.h"

#include <stdio.h>
#include <stdlib.h>

/* 4 Mi pixels: 48 MiB of decoded floats at most per input. */
#define FUZZ_MAX_IMAGE_PIXELS (1u << 22)

#define FUZZ_REQUIRE(cond)                                                                  \
    do {                                                                                    \
        if (!(cond)) {                                                                      \
            fprintf(stderr, "fuzz contract broken: %s (%s:%d)\n", #cond, __FILE__, __LINE__); \
            abort();                                                                        \
        }                                                                                   \
    } while (0)

/* FUZZ_VERBOSE=1 in the environment: each call's outcome on stderr, to see which seeds
 * load (a corpus whose seeds all fail explores only the error paths). */
#define FUZZ_NOTE(what, st)                                                                   \
    do {                                                                                      \
        if (getenv("FUZZ_VERBOSE"))                                                           \
            fprintf(stderr, "  %s: %s\n", what, (st) == DYNEM_OK ? "ok" : dynem_last_error()); \
    } while (0)

#endif
