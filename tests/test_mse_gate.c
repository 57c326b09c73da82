/* test_mse_gate.c — the colour gate (dynem_mse_gate, dynem/acquire.h): its two figures
 * against brute force and their definitions, the desc rules, ABSOLUTE unchanged, and the
 * RELATIVE default on sequences: good frames accepted, injected bad ones
 * (tests/support/bad_frames.h) rejected, on the synthetic room and on the real 7-Scenes
 * frames (skipped with a message when ../shared/data is absent).
 *
 * The bounds on sequences come from bench entries acquire.mse_gate.synth / .real
 * (bench/results/mse_gate.md): the new gate accepted every good frame there (2 × 120
 * synthetic, 8 × 50 real) and rejected, at the synthetic object site, 64–78 % of each bad
 * kind (the old gate 1–26 %), and with the origin 15 cm in front of the 7-Scenes counter
 * 100 % of each. The tests judge fewer bad frames (29 synthetic, 9 real a kind): at least
 * half (the measured 64 % less 1.6 standard deviations of a 29-frame sample), and on the
 * real frames all but one (two thirds for the exposure splits: 86–100 % over the bench's
 * origins). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "acquire_internal.h"
#include "bad_frames.h"

static int data_absent;

/* ---------------------------------------------------------------- the figures */

static uint32_t lcg(uint32_t* s) { return *s = *s * 1664525u + 1013904223u; }
static float uniform(uint32_t* s) { return (lcg(s) >> 8) * (1.0f / 16777216.0f); }

static int by_value(const void* a, const void* b)
{
    const double x = *(const double*)a, y = *(const double*)b;
    return (x > y) - (x < y);
}

/* The mean of |Mc − r|² / (|r|² + 3·0.006²) over the 90 % of pairs where it is smallest,
 * sorted in double (the last pair kept in part, as a fraction of 0.9 n) */
static double brute_trimmed(const float* pairs, uint32_t n, const float M[16])
{
    double* v = malloc(sizeof(double) * n);
    for (uint32_t k = 0; k < n; ++k) {
        const float *c = pairs + 6 * k, *r = c + 3;
        double e2 = 0, r2 = 0;
        for (int o = 0; o < 3; ++o) {
            double e = (double)M[o] * c[0] + (double)M[4 + o] * c[1] + (double)M[8 + o] * c[2] + M[12 + o] - r[o];
            e2 += e * e, r2 += (double)r[o] * r[o];
        }
        v[k] = e2 / (r2 + 3 * 0.006 * 0.006);
    }
    qsort(v, n, sizeof(double), by_value);
    double keep = 0.9 * n, sum = 0;
    for (uint32_t k = 0; k < n && keep > 0; ++k, keep -= 1) sum += (keep < 1 ? keep : 1) * v[k];
    free(v);
    return sum / (0.9 * n);
}

/* n pairs r = g ⊙ c (1 + noise), c in scale·[lo, lo + 0.8], a share `bad` of them with r
 * from another colour */
static float* make_pairs(uint32_t n, float noise, float bad, float scale, float lo, uint32_t seed)
{
    float* p = malloc(sizeof(float) * 6 * n);
    const float g[3] = {1.2f, 0.9f, 1.05f};
    for (uint32_t k = 0; k < n; ++k) {
        float* c = p + 6 * k;
        const bool outlier = uniform(&seed) < bad;
        for (int o = 0; o < 3; ++o) {
            c[o] = scale * (lo + 0.8f * uniform(&seed));
            c[3 + o] = outlier ? scale * (lo + 0.8f * uniform(&seed))
                               : g[o] * c[o] * (1 + noise * (2 * uniform(&seed) - 1));
        }
    }
    return p;
}

static void test_trimmed_residual_against_brute_force(void **state)
{
    (void)state;
    const float M[16] = {1.2f, 0, 0, 0, 0, 0.9f, 0, 0, 0, 0, 1.05f, 0, 0, 0, 0, 1};
    const float noise[] = {0.01f, 0.05f, 0.2f}, bad[] = {0, 0.05f, 0.3f};
    for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) {
            const uint32_t n = 5000;
            float* p = make_pairs(n, noise[a], bad[b], 1, 0.02f, 7 + 3 * a + b);
            const double got = dynem__trimmed_relative_residual(p, n, M), want = brute_trimmed(p, n, M);
            /* the histogram takes the last bin kept (values within 9 %) in proportion */
            assert_true(fabs(got - want) <= 0.02 * want);
            free(p);
        }
}

static void test_trimmed_residual_definition(void **state)
{
    (void)state;
    const float I[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    const float M[16] = {1.2f, 0, 0, 0, 0, 0.9f, 0, 0, 0, 0, 1.05f, 0, 0, 0, 0, 1};
    float* p = make_pairs(2000, 0, 0, 1, 0.02f, 3);
    assert_true(dynem__trimmed_relative_residual(p, 2000, M) < 1e-12); /* exact fit */
    /* the worst tenth is left out: 8 % of pairs from other colours leave no trace */
    free(p);
    p = make_pairs(4000, 0, 0.08f, 1, 0.02f, 4);
    assert_true(dynem__trimmed_relative_residual(p, 4000, M) < 1e-6);
    assert_true(dynem__trimmed_relative_residual(p, 4000, I) > 1e-3); /* the wrong matrix shows */
    free(p);
    /* scale-free above the quantisation floor: the same pairs 4 times darker give the same
     * figure to within the floor's weight (3·0.006² against |r|² ≥ 3·0.025²: 6 %) */
    float *bright = make_pairs(4000, 0.1f, 0.2f, 1, 0.1f, 5), *dark = make_pairs(4000, 0.1f, 0.2f, 0.25f, 0.1f, 5);
    const double fb = dynem__trimmed_relative_residual(bright, 4000, M), fd = dynem__trimmed_relative_residual(dark, 4000, M);
    assert_true(fb > 1e-3 && fd <= fb && fd >= 0.94 * fb);
    free(bright), free(dark);
    assert_true(dynem__trimmed_relative_residual(NULL, 0, M) == 0);
}

static void test_depth_contradiction_rule(void **state)
{
    (void)state;
    dynem__rgbd im = {0};
    struct { uint32_t candidates, agree, nearer; bool rejects; } cases[] = {
        {1000, 99, 0, true},     /* under 10 % agree, both sides: a wrong pose */
        {1000, 100, 0, false},   /* 10 % agree */
        {1000, 0, 899, true},    /* under 90 % in front */
        {1000, 0, 900, false},   /* a new surface in front of the EM */
        {255, 0, 0, false},      /* too few candidates to judge (4 · min_pairs 64) */
        {256, 0, 0, true},
        {0, 0, 0, false},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; ++k) {
        im.pair_candidates = cases[k].candidates, im.pair_count = cases[k].agree, im.pair_nearer = cases[k].nearer;
        assert_int_equal(dynem__depths_contradict_em(&im, 64), cases[k].rejects);
    }
}

/* ---------------------------------------------------------------- the desc */

static void test_desc_rules(void **state)
{
    (void)state;
    dynem_context* ctx = NULL;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    dynem_acquirer* a = NULL;
    const float bad_factor[] = {-1, NAN, INFINITY};
    for (int k = 0; k < 3; ++k) {
        dynem_acquirer_desc d = {.struct_size = sizeof d, .mse_gate_factor = bad_factor[k]};
        assert_int_equal(dynem_acquirer_create(ctx, &d, &a), DYNEM_ERROR_INVALID_ARGUMENT);
        assert_null(a);
    }
    dynem_acquirer_desc d = {.struct_size = sizeof d, .mse_gate = (dynem_mse_gate)3};
    assert_int_equal(dynem_acquirer_create(ctx, &d, &a), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(a);
    d.mse_gate = DYNEM_MSE_GATE_RELATIVE, d.mse_gate_factor = 0.05f;
    assert_int_equal(dynem_acquirer_create(ctx, &d, &a), DYNEM_OK);
    dynem_acquirer_destroy(a);
    dynem_context_destroy(ctx);
}

/* ---------------------------------------------------------------- sequences */

static dynem_acquirer* make(dynem_context* ctx, const dynem__gate_seq* q, const float origin[3], dynem_mse_gate gate,
                            float threshold)
{
    dynem_acquirer_desc d = {.struct_size = sizeof d, .depth_width = q->depth_width, .depth_height = q->depth_height,
                             .mse_gate = gate, .mse_threshold = threshold};
    memcpy(d.origin, origin, sizeof d.origin);
    dynem_acquirer* a = NULL;
    assert_int_equal(dynem_acquirer_create(ctx, &d, &a), DYNEM_OK);
    return a;
}

typedef struct run_result {
    int good, good_accepted;
    int bad[DYNEM__BAD_COUNT], rejected[DYNEM__BAD_COUNT];
} run_result;

/* The good frames in order through `a`; every `every`-th frame from `from` on also in each
 * bad form through a twin holding a's EM before it. */
static void run(dynem_acquirer* a, dynem_acquirer* twin, dynem__gate_seq* q, int frames, int from, int every,
                run_result* r)
{
    memset(r, 0, sizeof *r);
    for (int i = 0; i < frames; ++i) {
        dynem_frame_stats st;
        for (int k = 1; i >= from && (i - from) % every == 0 && k < DYNEM__BAD_COUNT; ++k) {
            dynem_em_view em;
            dynem_acquirer_reset(twin);
            assert_int_equal(dynem_acquirer_em(a, &em), DYNEM_OK);
            assert_int_equal(dynem_acquirer_set_em(twin, &em), DYNEM_OK);
            assert_int_equal(dynem__gate_seq_feed(twin, q, i, k, &st), DYNEM_OK);
            r->bad[k]++, r->rejected[k] += !st.accepted;
        }
        assert_int_equal(dynem__gate_seq_feed(a, q, i, DYNEM__BAD_NONE, &st), DYNEM_OK);
        r->good++, r->good_accepted += st.accepted;
    }
}

static void test_synthetic_good_accepted_bad_rejected(void **state)
{
    (void)state;
    dynem_context* ctx = NULL;
    dynem__gate_seq q;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    assert_int_equal(dynem__gate_seq_synth(&q, 120), 0); /* the bench's sequence */
    dynem_acquirer *a = make(ctx, &q, q.origin, DYNEM_MSE_GATE_DEFAULT, 0), *twin = make(ctx, &q, q.origin, 0, 0);
    run_result r;
    run(a, twin, &q, 120, 4, 4, &r); /* 29 frames in each bad form */
    assert_int_equal(r.good_accepted, r.good);
    for (int k = DYNEM__BAD_POSE_5; k <= DYNEM__BAD_EXPOSURE; ++k) {
        print_message("synthetic %s: %d/%d rejected\n", dynem__bad_kind_name(k), r.rejected[k], r.bad[k]);
        assert_true(2 * r.rejected[k] >= r.bad[k]);
    }
    dynem_acquirer_destroy(a);
    dynem_acquirer_destroy(twin);
    dynem__gate_seq_free(&q);
    dynem_context_destroy(ctx);
}

/* ABSOLUTE is the gate as it was: accepted ⇔ MSE ≤ mse_threshold wherever a matrix was
 * fitted, every other frame accepted (no geometric test), and DEFAULT with mse_threshold
 * set is ABSOLUTE. */
static void test_absolute_unchanged(void **state)
{
    (void)state;
    dynem_context* ctx = NULL;
    dynem__gate_seq q;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    assert_int_equal(dynem__gate_seq_synth(&q, 24), 0);
    const float threshold = 3e-4f; /* inside the good frames' MSE range: some rejected */
    dynem_acquirer *a = make(ctx, &q, q.origin, DYNEM_MSE_GATE_ABSOLUTE, threshold),
                   *b = make(ctx, &q, q.origin, DYNEM_MSE_GATE_DEFAULT, threshold);
    int rejected = 0, unfitted_bad = 0;
    for (int i = 0; i < q.frames; ++i) {
        dynem_frame_stats sa, sb;
        const dynem__bad_kind kind = i % 3 == 2 ? DYNEM__BAD_POSE_20 : DYNEM__BAD_NONE;
        assert_int_equal(dynem__gate_seq_feed(a, &q, i, kind, &sa), DYNEM_OK);
        assert_int_equal(dynem__gate_seq_feed(b, &q, i, kind, &sb), DYNEM_OK);
        assert_int_equal(sa.accepted, sb.accepted);
        assert_true(sa.mse == sb.mse && sa.pairs == sb.pairs);
        if (sa.mse >= 0) assert_int_equal(sa.accepted, sa.mse <= threshold);
        else assert_true(sa.accepted);
        rejected += !sa.accepted, unfitted_bad += kind != DYNEM__BAD_NONE && sa.mse < 0;
    }
    assert_true(rejected > 0 && rejected < q.frames);
    assert_true(unfitted_bad > 0); /* bad poses that ABSOLUTE lets through unexamined */
    dynem_acquirer_destroy(a);
    dynem_acquirer_destroy(b);
    dynem__gate_seq_free(&q);
    dynem_context_destroy(ctx);
}

/* The case: the EM origin 15 cm in front of the counter top (the first frame's
 * pixel (300, 200)), where the old gate accepted 29 of 50. */
static void test_scenes_counter_origin(void **state)
{
    (void)state;
    char dir[4096];
    if (dynem__scenes_dir(DYNEM_DATA_DIR, dir, sizeof dir)) {
        data_absent++;
        skip();
    }
    dynem_context* ctx = NULL;
    dynem__gate_seq q;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    assert_int_equal(dynem__gate_seq_scenes(&q, dir, 150, 50), 0);
    const dynem__scenes_frame* f = &q.scenes[0];
    const int u = 300, v = 200;
    const float z = f->depth[v * f->width + u] / 1000.0f;
    float p[3] = {(u - q.K[2]) / q.K[0] * z, (v - q.K[3]) / q.K[1] * z, z}, origin[3];
    const float len = sqrtf(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    assert_true(len > 0.5f);
    for (int k = 0; k < 3; ++k) p[k] *= (len - 0.15f) / len;
    for (int r = 0; r < 3; ++r) origin[r] = f->pose[12 + r] + f->pose[r] * p[0] + f->pose[4 + r] * p[1] + f->pose[8 + r] * p[2];
    dynem_acquirer *a = make(ctx, &q, origin, DYNEM_MSE_GATE_DEFAULT, 0), *twin = make(ctx, &q, origin, 0, 0);
    run_result r;
    run(a, twin, &q, q.frames, 5, 5, &r); /* 9 frames in each bad form */
    print_message("7-Scenes: %d/%d good frames accepted\n", r.good_accepted, r.good);
    assert_true(r.good_accepted >= 45); /* the goal: 90 % */
    for (int k = DYNEM__BAD_POSE_5; k <= DYNEM__BAD_EXPOSURE; ++k) {
        print_message("7-Scenes %s: %d/%d rejected\n", dynem__bad_kind_name(k), r.rejected[k], r.bad[k]);
        assert_true(k == DYNEM__BAD_EXPOSURE ? 3 * r.rejected[k] >= 2 * r.bad[k] : r.rejected[k] >= r.bad[k] - 1);
    }
    dynem_acquirer_destroy(a);
    dynem_acquirer_destroy(twin);
    dynem__gate_seq_free(&q);
    dynem_context_destroy(ctx);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_trimmed_residual_against_brute_force),
        cmocka_unit_test(test_trimmed_residual_definition),
        cmocka_unit_test(test_depth_contradiction_rule),
        cmocka_unit_test(test_desc_rules),
        cmocka_unit_test(test_synthetic_good_accepted_bad_rejected),
        cmocka_unit_test(test_absolute_unchanged),
        cmocka_unit_test(test_scenes_counter_origin),
    };
    int failed = cmocka_run_group_tests(tests, NULL, NULL);
    if (failed || !data_absent) return failed;
    /* cmocka's skip() passes: report the test skipped (ctest SKIP_RETURN_CODE 77) */
    printf("SKIPPED: the 7-Scenes subtest needs ../shared/data/rgbd/7scenes, absent (set DYNEM_DATA_DIR); the other "
           "subtests passed\n");
    return 77;
}
