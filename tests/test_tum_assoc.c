/* test_tum_assoc.c — the sorted TUM timestamp association equals the linear scan that
 * `dynem replay` used before (first minimum of |t − q|) on generated lists: unsorted,
 * with repeated times, exact ties between a time below and one above, queries outside
 * the range, at TUM's Unix-epoch magnitudes and near zero. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdlib.h>

#include "tum_assoc.h"

static int brute_force_nearest(const double* t, int n, double q)
{
    int best = 0;
    for (int k = 1; k < n; ++k)
        if (fabs(t[k] - q) < fabs(t[best] - q)) best = k;
    return best;
}

static uint32_t lcg(uint32_t* s) { return *s = *s * 1664525u + 1013904223u; }

/* Times on a 1 ms grid (so repeats and exact ties are frequent) around `base`. */
static void generate(double* t, int n, double base, uint32_t* seed)
{
    for (int i = 0; i < n; ++i) t[i] = base + (double)(lcg(seed) % 20000) * 1e-3;
}

static void check_against_brute_force(double base, int n, int nq, uint32_t seed)
{
    double* t = malloc(sizeof(double) * n);
    double* q = malloc(sizeof(double) * nq);
    int* got = malloc(sizeof(int) * nq);
    generate(t, n, base, &seed);
    generate(q, nq, base - 1, &seed); /* some queries fall before the first time... */
    for (int i = 0; i < nq; i += 7) q[i] += 2 + 20; /* ...and some after the last */
    for (int i = 1; i < nq; i += 5) q[i] = (t[i % n] + t[(i * 31) % n]) / 2; /* midpoints: exact ties */
    assert_int_equal(dynem_nearest_times(t, n, q, nq, got), 0);
    int ties = 0;
    for (int i = 0; i < nq; ++i) {
        int want = brute_force_nearest(t, n, q[i]);
        if (got[i] != want) fail_msg("query %d (%.6f): got index %d (%.6f), brute force %d (%.6f)", i, q[i], got[i],
                                     t[got[i]], want, t[want]);
        for (int k = 0; k < n; ++k) ties += k != want && fabs(t[k] - q[i]) == fabs(t[want] - q[i]);
    }
    assert_true(ties > 100); /* the lists exercise the tie rule */
    free(t), free(q), free(got);
}

static void test_matches_brute_force_unix_times(void** state)
{
    (void)state;
    check_against_brute_force(1305031102.0, 3000, 4000, 1);
}

static void test_matches_brute_force_near_zero(void** state)
{
    (void)state;
    check_against_brute_force(1.0, 2500, 3000, 7);
}

static void test_single_and_empty_lists(void** state)
{
    (void)state;
    double t = 5, q[3] = {-1e9, 5, 1e9};
    int out[3] = {9, 9, 9};
    assert_int_equal(dynem_nearest_times(&t, 1, q, 3, out), 0);
    assert_int_equal(out[0], 0), assert_int_equal(out[1], 0), assert_int_equal(out[2], 0);
    assert_int_equal(dynem_nearest_times(NULL, 0, q, 3, out), 0);
    assert_int_equal(out[0], -1), assert_int_equal(out[2], -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_matches_brute_force_unix_times),
        cmocka_unit_test(test_matches_brute_force_near_zero),
        cmocka_unit_test(test_single_and_empty_lists),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
