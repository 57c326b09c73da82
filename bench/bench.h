/* bench.h — the benchmark harness behind `dynem bench`.
 *
 * One file per area (bench/bench_*.c). An entry registers itself and times its loop:
 *
 *   DYNEM_BENCH(sh_project, "sh.project")
 *   {
 *       ... setup (not timed) ...
 *       dynem_bench_param(b, "width", 2000);
 *       while (dynem_bench_iterate(b)) {  // warm-up, then >= 15 timed repetitions
 *           ... the work ...
 *       }
 *       dynem_bench_error(b, "max_rel_dev", dev);  // accuracy in the same run
 *       ... teardown ...
 *   }
 *
 * dynem_bench_iterate() times the span between consecutive calls. For per-stage
 * timings taken inside one loop, dynem_bench_sample(b, "acquire.holes", ms) adds
 * samples to a sibling entry (it gets its own median/min/max). Timings are never
 * asserted by tests. */
#ifndef DYNEM_BENCH_H
#define DYNEM_BENCH_H

#include <stdbool.h>

typedef struct dynem_bench dynem_bench;
typedef void (*dynem_bench_fn)(dynem_bench* b);

void dynem_bench_register(const char* name, dynem_bench_fn fn);

/* Repetitions after warm-up (default 15, at least 3 for heavy entries) and warm-up
 * runs (default 2). Call before the first dynem_bench_iterate(). */
void dynem_bench_set_reps(dynem_bench* b, int reps, int warmup);
bool dynem_bench_iterate(dynem_bench* b);
void dynem_bench_param(dynem_bench* b, const char* key, double value);
void dynem_bench_param_str(dynem_bench* b, const char* key, const char* value);
void dynem_bench_error(dynem_bench* b, const char* key, double value);
/* Adds one timing sample (ms) to the entry `name` (created on first use). */
void dynem_bench_sample(dynem_bench* b, const char* name, double ms);
/* Error figure for a sibling entry created by dynem_bench_sample(). */
void dynem_bench_sample_error(dynem_bench* b, const char* name, const char* key, double value);
/* Median of n values (sorted in place; the mean of the middle two for even n); NAN for
 * n ≤ 0. */
double dynem_bench_median(double* v, int n);
/* Nearest-rank quantile q ∈ [0, 1] of n values (sorted in place); 0 for n ≤ 0. */
double dynem_bench_quantile(double* v, int n, double q);
/* Monotonic clock in milliseconds, for the samples above. */
double dynem_bench_now_ms(void);
/* The data directory (../shared/data or $DYNEM_DATA_DIR); entries that need it and
 * find it absent call dynem_bench_skip(). */
const char* dynem_bench_data_dir(void);
void dynem_bench_skip(dynem_bench* b, const char* why);

#define DYNEM_BENCH(ident, name)                                                      \
    static void dynem_bench_##ident(dynem_bench* b);                                  \
    __attribute__((constructor)) static void dynem_bench_register_##ident(void)       \
    {                                                                                 \
        dynem_bench_register(name, dynem_bench_##ident);                              \
    }                                                                                 \
    static void dynem_bench_##ident(dynem_bench* b)

#endif
