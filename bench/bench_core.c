/* bench_core.c — the library's fixed costs: creating and destroying a context. */
#include "bench.h"
#include "dynem/dynem.h"

DYNEM_BENCH(core_context, "core.context")
{
    dynem_bench_param(b, "contexts_per_rep", 1000);
    int failures = 0;
    while (dynem_bench_iterate(b)) {
        for (int i = 0; i < 1000; ++i) {
            dynem_context* ctx = NULL;
            if (dynem_context_create(NULL, &ctx) != DYNEM_OK) failures++;
            dynem_context_destroy(ctx);
        }
    }
    dynem_bench_error(b, "failures", failures);
}
