/* test_camera_model.c — the camera model and the equirect mapping against values worked
 * out by hand from OpenCV's documented Brown formula and the conventions of
 * docs/ARCHITECTURE.md (literals below, arithmetic in the comments), for both the library
 * (dynem__project / dynem__unproject / dynem__em_texel / dynem__em_texel_dir) and the
 * tests' independent reference (oracle.h); then the two against each other on the
 * synthetic sequence's cameras. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>

#include "acquire_internal.h"
#include "oracle.h"

/* A hand case: a camera point, the intrinsics, and the distorted normalised and pixel
 * coordinates worked out from the formula. */
typedef struct brown_case {
    dynem_intrinsics k;
    float p[3];
    double x, y;   /* undistorted x' = X/Z, y' = Y/Z */
    double xd, yd; /* x'', y'' */
    double u, v;
} brown_case;

/* All cases: fx = 500, fy = 480, cx = 320, cy = 240, point (0.4, −0.3, 2):
 * x' = 0.2, y' = −0.15, r² = 0.04 + 0.0225 = 0.0625, r⁴ = 0.00390625, r⁶ = 0.000244140625,
 * 2x'y' = −0.06, r² + 2x'² = 0.1425, r² + 2y'² = 0.1075. */
static const brown_case cases[] = {
    /* 3 coefficients (k1, k2, k3) = (0.1, −0.05, 0.01):
     * radial = 1 + 0.1·0.0625 − 0.05·0.00390625 + 0.01·0.000244140625
     *        = 1 + 0.00625 − 0.0001953125 + 0.00000244140625 = 1.00605712890625
     * x'' = 0.2·radial = 0.20121142578125, y'' = −0.15·radial = −0.1509085693359375
     * u = 500·x'' + 320 = 420.605712890625, v = 480·y'' + 240 = 167.56388671875 */
    {{.fx = 500, .fy = 480, .cx = 320, .cy = 240, .distortion_count = 3, .distortion = {0.1f, -0.05f, 0.01f}},
     {0.4f, -0.3f, 2},
     0.2, -0.15, 0.20121142578125, -0.1509085693359375, 420.605712890625, 167.56388671875},
    /* 5 coefficients (k1, k2, p1, p2, k3) = (−0.2, 0.05, 0.001, −0.002, 0.003):
     * radial = 1 − 0.2·0.0625 + 0.05·0.00390625 + 0.003·0.000244140625
     *        = 1 − 0.0125 + 0.0001953125 + 0.000000732421875 = 0.987696044921875
     * x'' = 0.2·radial + 0.001·(−0.06) + (−0.002)·0.1425
     *     = 0.197539208984375 − 0.00006 − 0.000285 = 0.197194208984375
     * y'' = −0.15·radial + 0.001·0.1075 + (−0.002)·(−0.06)
     *     = −0.14815440673828125 + 0.0001075 + 0.00012 = −0.14792690673828125
     * u = 500·x'' + 320 = 418.5971044921875, v = 480·y'' + 240 = 168.995084765625 */
    {{.fx = 500, .fy = 480, .cx = 320, .cy = 240, .distortion_count = 5,
      .distortion = {-0.2f, 0.05f, 0.001f, -0.002f, 0.003f}},
     {0.4f, -0.3f, 2},
     0.2, -0.15, 0.197194208984375, -0.14792690673828125, 418.5971044921875, 168.995084765625},
    /* p1 alone (0, 0, 0.01, 0, 0): x'' = 0.2 + 0.01·(−0.06) = 0.1994,
     * y'' = −0.15 + 0.01·0.1075 = −0.148925; u = 419.7, v = 168.516 */
    {{.fx = 500, .fy = 480, .cx = 320, .cy = 240, .distortion_count = 5, .distortion = {0, 0, 0.01f, 0, 0}},
     {0.4f, -0.3f, 2},
     0.2, -0.15, 0.1994, -0.148925, 419.7, 168.516},
    /* p2 alone (0, 0, 0, 0.01, 0): x'' = 0.2 + 0.01·0.1425 = 0.201425,
     * y'' = −0.15 + 0.01·(−0.06) = −0.1506; u = 420.7125, v = 167.712 */
    {{.fx = 500, .fy = 480, .cx = 320, .cy = 240, .distortion_count = 5, .distortion = {0, 0, 0, 0.01f, 0}},
     {0.4f, -0.3f, 2},
     0.2, -0.15, 0.201425, -0.1506, 420.7125, 167.712},
    /* k3 alone in the 5-coefficient layout (0, 0, 0, 0, 100): radial = 1 + 100·0.000244140625
     * = 1.0244140625; x'' = 0.2048828125, y'' = −0.153662109375; u = 422.44140625,
     * v = 166.2421875 (k3 is the 5th value, not the 3rd) */
    {{.fx = 500, .fy = 480, .cx = 320, .cy = 240, .distortion_count = 5, .distortion = {0, 0, 0, 0, 100}},
     {0.4f, -0.3f, 2},
     0.2, -0.15, 0.2048828125, -0.153662109375, 422.44140625, 166.2421875},
    /* no distortion: u = 500·0.2 + 320 = 420, v = 480·(−0.15) + 240 = 168 */
    {{.fx = 500, .fy = 480, .cx = 320, .cy = 240}, {0.4f, -0.3f, 2}, 0.2, -0.15, 0.2, -0.15, 420, 168},
};
#define CASES (int)(sizeof cases / sizeof cases[0])

static void test_library_project_hand_cases(void** state)
{
    (void)state;
    for (int i = 0; i < CASES; ++i) {
        const brown_case* c = &cases[i];
        float u, v;
        assert_true(dynem__project(&c->k, c->p, &u, &v));
        /* float arithmetic and float coefficients (0.1f ≠ 0.1): ~1e-5 px at u ≈ 420 */
        assert_true(fabs(u - c->u) < 2e-4);
        assert_true(fabs(v - c->v) < 2e-4);
    }
    float u, v;
    const float behind[3] = {0.1f, 0.1f, -1};
    assert_false(dynem__project(&cases[0].k, behind, &u, &v));
}

static void test_library_unproject_hand_cases(void** state)
{
    (void)state;
    for (int i = 0; i < CASES; ++i) {
        const brown_case* c = &cases[i];
        float x, y;
        dynem__unproject(&c->k, (float)c->u, (float)c->v, &x, &y);
        assert_true(fabs(x - c->x) < 2e-6);
        assert_true(fabs(y - c->y) < 2e-6);
    }
}

/* The reference must reproduce the hand values too (it is the other tests' oracle). */
static void test_oracle_hand_cases(void** state)
{
    (void)state;
    for (int i = 0; i < CASES; ++i) {
        const brown_case* c = &cases[i];
        const oracle_brown b = oracle_brown_of(&c->k);
        double xd, yd, u = 0, v = 0, x = 0, y = 0;
        oracle_distort(&b, c->x, c->y, &xd, &yd);
        /* coefficients are floats: relative 3e-8 of a coefficient, × r² ≤ 0.06 */
        assert_true(fabs(xd - c->xd) < 1e-9 && fabs(yd - c->yd) < 1e-9);
        const double p[3] = {c->p[0], c->p[1], c->p[2]};
        assert_true(oracle_project(&c->k, p, &u, &v));
        /* the point is float (0.4f = 0.4 + 6e-9): 1.5e-6 px */
        assert_true(fabs(u - c->u) < 1e-5 && fabs(v - c->v) < 1e-5);
        assert_true(oracle_unproject(&c->k, c->u, c->v, &x, &y));
        assert_true(fabs(x - c->x) < 1e-9 && fabs(y - c->y) < 1e-9);
    }
    const double behind[3] = {0.1, 0.1, 0};
    double u, v;
    assert_false(oracle_project(&cases[0].k, behind, &u, &v));
}

/* The synthetic sequence's two cameras over their whole images: library vs reference. */
static void test_library_matches_oracle_on_synth_cameras(void** state)
{
    (void)state;
    const dynem_intrinsics ks[2] = {
        {.fx = 201.6f, .fy = 201.6f, .cx = 111.7f, .cy = 86.2f, .distortion_count = 3,
         .distortion = {0.04f, -0.02f, 0.003f}},
        {.fx = 256, .fy = 256, .cx = 160.7f, .cy = 119.6f, .distortion_count = 5,
         .distortion = {0.06f, -0.11f, 0.0006f, -0.0004f, 0.04f}},
    };
    const int size[2][2] = {{224, 172}, {320, 240}};
    for (int c = 0; c < 2; ++c)
        for (int y = 0; y < size[c][1]; y += 3)
            for (int x = 0; x < size[c][0]; x += 3) {
                double rx, ry, u, v;
                assert_true(oracle_unproject(&ks[c], x, y, &rx, &ry));
                const double p[3] = {rx, ry, 1};
                assert_true(oracle_project(&ks[c], p, &u, &v));
                assert_true(fabs(u - x) < 1e-9 && fabs(v - y) < 1e-9); /* the inverse is exact */
                float lx, ly, lu, lv;
                dynem__unproject(&ks[c], (float)x, (float)y, &lx, &ly);
                assert_true(fabs(lx - rx) < 1e-5 && fabs(ly - ry) < 1e-5);
                const float pf[3] = {(float)rx, (float)ry, 1};
                assert_true(dynem__project(&ks[c], pf, &lu, &lv));
                assert_true(fabs(lu - x) < 1e-3 && fabs(lv - y) < 1e-3);
            }
}

/* Equirect, 8×4 map: texel (0, 0) is at φ = 2π·½/8 = π/8, θ = π·½/4 = π/8:
 * d = (sin θ sin φ, cos θ, sin θ cos φ) = (sin²(π/8), cos(π/8), sin(π/8) cos(π/8))
 *   = ((1 − cos(π/4))/2, cos(π/8), sin(π/4)/2) = (0.1464466094, 0.9238795325, 0.3535533906);
 * texel (4, 2) at φ = 9π/8, θ = 5π/8: sin θ = cos(π/8), cos θ = −sin(π/8),
 * sin φ = −sin(π/8), cos φ = −cos(π/8): d = (−0.3535533906, −0.3826834324, −0.8535533906). */
static void test_equirect_hand_cases(void** state)
{
    (void)state;
    const struct { int u, v; double d[3]; } dirs[] = {
        {0, 0, {0.14644660940672624, 0.9238795325112867, 0.3535533905932738}},
        {4, 2, {-0.3535533905932738, -0.3826834323650898, -0.8535533905932737}},
    };
    for (int i = 0; i < 2; ++i) {
        float d[3];
        double od[3];
        dynem__em_texel_dir(8, 4, dirs[i].v * 8 + dirs[i].u, d);
        oracle_equirect_dir(8, 4, dirs[i].u, dirs[i].v, od);
        for (int k = 0; k < 3; ++k) {
            assert_true(fabs(d[k] - dirs[i].d[k]) < 1e-7);
            assert_true(fabs(od[k] - dirs[i].d[k]) < 1e-15);
        }
        assert_int_equal(dynem__em_texel(8, 4, d), dirs[i].v * 8 + dirs[i].u);
        assert_int_equal(oracle_equirect_texel(8, 4, od), dirs[i].v * 8 + dirs[i].u);
    }
    /* axes on a 100×50 map. +Z: φ = 0 → column 0 (the seam), θ = π/2 → row 25;
     * −Z: φ = π → column 50 (centre); +X: φ = π/2 → column 25; −X: φ = 3π/2 → column 75;
     * +Y: row 0; −Y: θ = π → last row 49 */
    const struct { float d[3]; int u, v; } axes[] = {
        {{0, 0, 1}, 0, 25}, {{0, 0, -1}, 50, 25}, {{1, 0, 0}, 25, 25}, {{-1, 0, 0}, 75, 25},
        {{0, 1, 0}, 0, 0}, {{0, -1, 0}, 0, 49},
        /* (1, 1, 1): φ = π/4 → 100·(1/8) = 12.5 → 12; θ = acos(1/√3) = 0.9553166 → 50·0.9553166/π
         * = 15.204 → 15 */
        {{1, 1, 1}, 12, 15},
        /* (−1, −2, 0.5): φ = atan2(−1, 0.5) + 2π = 5.1760366 → 100·5.1760366/(2π) = 82.379 → 82;
         * θ = acos(−2/√5.25) = 2.6318530 → 50·2.6318530/π = 41.887 → 41 */
        {{-1, -2, 0.5f}, 82, 41},
    };
    for (int i = 0; i < (int)(sizeof axes / sizeof axes[0]); ++i) {
        assert_int_equal(dynem__em_texel(100, 50, axes[i].d), axes[i].v * 100 + axes[i].u);
        assert_int_equal(oracle_equirect_texel_f(100, 50, axes[i].d), axes[i].v * 100 + axes[i].u);
    }
    const double zero[3] = {0, 0, 0};
    assert_int_equal(oracle_equirect_texel(100, 50, zero), -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_library_project_hand_cases),
        cmocka_unit_test(test_library_unproject_hand_cases),
        cmocka_unit_test(test_oracle_hand_cases),
        cmocka_unit_test(test_library_matches_oracle_on_synth_cameras),
        cmocka_unit_test(test_equirect_hand_cases),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
