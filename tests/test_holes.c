/* test_holes.c — stage 3, hole filling (plugin/holes.c) at Kinect-class sizes:
 *  - the vectorised sweeps (many holes) give the very bits of the 8 scalar sweeps they
 *    replaced (transcribed below), which the EM's bit-identity rests on;
 *  - both paths (sweeps, and walks for few holes) against the formula in double
 *    (brute force: the nearest source along each direction, w = 1 − x_n / width);
 *  - the weights follow the image size: a scene at 224×172 and at 3× that (672×516, a
 *    Kinect-class size whose pixel centres line up with the small one's) fills a hole
 *    wider than 224 px the same, where a radius fixed at 224 px would not;
 *  - the smallest images (3 × n, n × 3), whose scratch is tightest;
 *  - the walks (few holes), whose step counts go through the holes met (memo) once a walk
 *    is longer than its budget, give the very bits of the plain walks they replaced
 *    (transcribed below) on wide holes, holes at the borders, non-flat pixels inside and
 *    around them and walks of just the budget and one step more. */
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

#define SOURCE (DYNEM__PX_DEPTH | DYNEM__PX_FLAT)

static const int dirs[8][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}, {1, 1}, {-1, -1}, {1, -1}, {-1, 1}};

/* An RGB-D image with the buffers the hole filler uses (as the acquirer allocates them). */
static dynem__rgbd* image_new(int W, int H)
{
    dynem__rgbd* im = calloc(1, sizeof *im);
    const size_t n = (size_t)W * H;
    assert_non_null(im);
    im->width = W, im->height = H;
    im->z = calloc(n, sizeof(float)), im->flags = calloc(n, 1);
    im->fill_num = calloc(n, sizeof(float)), im->fill_den = calloc(n, sizeof(float));
    im->run_depth = calloc(n, sizeof(float)), im->run_dist = calloc(n, sizeof(float));
    im->uv = calloc(2 * n, sizeof(float)), im->pairs = calloc(6 * n, sizeof(float));
    assert_true(im->z && im->flags && im->fill_num && im->fill_den && im->run_depth && im->run_dist && im->uv &&
                im->pairs);
    return im;
}

static void image_free(dynem__rgbd* im)
{
    free(im->z), free(im->flags), free(im->fill_num), free(im->fill_den), free(im->run_depth), free(im->run_dist);
    free(im->uv), free(im->pairs), free(im);
}

static uint32_t rng_next(uint32_t* s)
{
    *s = *s * 1664525u + 1013904223u;
    return *s >> 8;
}

/* A Kinect-like depth image: a slanted plane with a step, ~12 % dropouts, two large
 * holes (a window, a screen), non-flat pixels along the step and at random (~10 %). */
static void kinect_like(dynem__rgbd* im, uint32_t seed, double dropout)
{
    const int W = im->width, H = im->height;
    uint32_t rng = seed;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const size_t i = (size_t)y * W + x;
            const double u = (x + 0.5) / W, v = (y + 0.5) / H;
            const bool window = u > 0.1 && u < 0.35 && v > 0.2 && v < 0.5, screen = u > 0.6 && u < 0.8 && v > 0.55;
            const bool dropped = rng_next(&rng) < dropout * (1 << 24);
            im->flags[i] = 0, im->z[i] = 0;
            if (window || screen || dropped) continue;
            im->z[i] = (float)(1.2 + 0.8 * u + 0.3 * v + (u > 0.5 ? 0.6 : 0) + 1e-3 * (rng_next(&rng) % 7));
            const bool edge = fabs(u - 0.5) < 1.5 / W, rough = rng_next(&rng) < 0.1 * (1 << 24);
            im->flags[i] = (uint8_t)(DYNEM__PX_DEPTH | (edge || rough ? 0 : DYNEM__PX_FLAT));
        }
}

static size_t holes_of(const dynem__rgbd* im)
{
    size_t holes = 0;
    for (size_t i = 0; i < (size_t)im->width * im->height; ++i) holes += !(im->flags[i] & DYNEM__PX_DEPTH);
    return holes;
}

/* ---------------------------------------------------------------- the scalar sweeps
 * holes.c's many-holes path before it was vectorised, as it was: one sweep per
 * direction, the neighbour one step along it visited first, sums in direction order. */

static void scalar_sweep(const uint8_t* flags, const float* z, int W, int H, int dx, int dy, float* run_dist,
                         float* run_depth, float* num, float* den)
{
    const float step = (dx && dy) ? 1.41421356f : 1.f, inv_w = 1.f / W;
    int y0 = dy > 0 ? H - 1 : 0, y1 = dy > 0 ? -1 : H, sy = dy > 0 ? -1 : 1;
    int x0 = dx > 0 ? W - 1 : 0, x1 = dx > 0 ? -1 : W, sx = dx > 0 ? -1 : 1;
    for (int y = y0; y != y1; y += sy)
        for (int x = x0; x != x1; x += sx) {
            size_t i = (size_t)y * W + x;
            int qx = x + dx, qy = y + dy;
            float dist = -1, depth = 0;
            if (qx >= 0 && qy >= 0 && qx < W && qy < H) {
                size_t q = (size_t)qy * W + qx;
                if ((flags[q] & SOURCE) == SOURCE) dist = step, depth = z[q];
                else if (run_dist[q] >= 0) dist = run_dist[q] + step, depth = run_depth[q];
            }
            run_dist[i] = dist;
            run_depth[i] = depth;
            if (dist >= 0 && !(flags[i] & DYNEM__PX_DEPTH)) {
                float w = 1 - dist * inv_w;
                if (w > 0) num[i] += w * depth, den[i] += w;
            }
        }
}

/* The filled depths (0 where no direction reaches) and the count, as the scalar sweeps
 * gave them. */
static uint32_t scalar_fill(const dynem__rgbd* im, float* z_out)
{
    const int W = im->width, H = im->height;
    const size_t n = (size_t)W * H;
    float *run_dist = malloc(n * sizeof(float)), *run_depth = malloc(n * sizeof(float));
    float *num = calloc(n, sizeof(float)), *den = calloc(n, sizeof(float));
    assert_true(run_dist && run_depth && num && den);
    for (int d = 0; d < 8; ++d)
        scalar_sweep(im->flags, im->z, W, H, dirs[d][0], dirs[d][1], run_dist, run_depth, num, den);
    uint32_t filled = 0;
    for (size_t i = 0; i < n; ++i) {
        z_out[i] = im->z[i];
        if (!(im->flags[i] & DYNEM__PX_DEPTH) && den[i] > 0) z_out[i] = num[i] / den[i], filled++;
    }
    free(run_dist), free(run_depth), free(num), free(den);
    return filled;
}

/* ---------------------------------------------------------------- the plain walks
 * holes.c's few-holes path before the memo, as it was: each hole walks the 8 directions
 * to its nearest source, w = 1 − s·step/W, sums in direction order, filled at once. */

static uint32_t plain_walks(const dynem__rgbd* im, float* z_out)
{
    const int W = im->width, H = im->height;
    const size_t n = (size_t)W * H;
    uint32_t filled = 0;
    memcpy(z_out, im->z, n * sizeof(float));
    for (size_t i = 0; i < n; ++i) {
        if (im->flags[i] & DYNEM__PX_DEPTH) continue;
        const int x = (int)(i % W), y = (int)(i / W);
        float num = 0, den = 0;
        for (int d = 0; d < 8; ++d) {
            int dx = dirs[d][0], dy = dirs[d][1];
            float step = (dx && dy) ? 1.41421356f : 1.f;
            int qx = x + dx, qy = y + dy;
            for (int s = 1; qx >= 0 && qy >= 0 && qx < W && qy < H; ++s, qx += dx, qy += dy) {
                size_t q = (size_t)qy * W + qx;
                if ((im->flags[q] & SOURCE) == SOURCE) {
                    float w = 1 - s * step / W;
                    if (w > 0) num += w * im->z[q], den += w;
                    break;
                }
            }
        }
        if (den > 0) z_out[i] = num / den, filled++;
    }
    return filled;
}

/* ---------------------------------------------------------------- the formula in double */

/* Hole (x, y)'s depth by brute force in double with the weights w = 1 − x_n / radius
 * (radius = the width: the formula; another: what a fixed search radius would give);
 * false when no direction reaches a source. */
static bool formula_fill(const uint8_t* flags, const float* z, int W, int H, int x, int y, double radius, double* out)
{
    double num = 0, den = 0;
    for (int d = 0; d < 8; ++d)
        for (int s = 1;; ++s) {
            const int qx = x + s * dirs[d][0], qy = y + s * dirs[d][1];
            if (qx < 0 || qy < 0 || qx >= W || qy >= H) break;
            const size_t q = (size_t)qy * W + qx;
            if ((flags[q] & SOURCE) != SOURCE) continue;
            const double w = 1 - s * ((dirs[d][0] && dirs[d][1]) ? sqrt(2.0) : 1.0) / radius;
            if (w > 0) num += w * z[q], den += w;
            break;
        }
    if (!(den > 0)) return false;
    *out = num / den;
    return true;
}

/* dynem__fill_holes on im against the formula: every hole a direction reaches is filled
 * (flag FILLED, the formula's depth to rel_tol), the rest and every measured pixel keep
 * their flags and depth. */
static void check_against_formula(dynem__rgbd* im, double rel_tol)
{
    const int W = im->width, H = im->height;
    const size_t n = (size_t)W * H;
    uint8_t* f0 = malloc(n);
    float* z0 = malloc(n * sizeof(float));
    assert_true(f0 && z0);
    memcpy(f0, im->flags, n), memcpy(z0, im->z, n * sizeof(float));
    const uint32_t filled = dynem__fill_holes(im);
    uint32_t expect = 0;
    double worst = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const size_t i = (size_t)y * W + x;
            double want;
            if ((f0[i] & DYNEM__PX_DEPTH) || !formula_fill(f0, z0, W, H, x, y, W, &want)) {
                assert_int_equal(im->flags[i], f0[i]);
                assert_true(im->z[i] == z0[i]);
                continue;
            }
            expect++;
            assert_int_equal(im->flags[i], DYNEM__PX_FILLED);
            worst = fmax(worst, fabs(im->z[i] - want) / want);
        }
    assert_int_equal(filled, expect);
    assert_true(worst <= rel_tol);
    free(f0), free(z0);
}

/* ---------------------------------------------------------------- tests */

/* Many holes (the sweeps) at 640×480 and at sizes whose rows end inside a vector: the
 * same bits as the scalar sweeps. */
static void test_sweeps_bit_identical_to_scalar(void** state)
{
    (void)state;
    static const int sizes[][2] = {{640, 480}, {320, 240}, {224, 172}, {37, 23}, {3, 3}, {3, 41}, {41, 3}};
    for (size_t k = 0; k < sizeof sizes / sizeof sizes[0]; ++k) {
        const int W = sizes[k][0], H = sizes[k][1];
        dynem__rgbd* im = image_new(W, H);
        kinect_like(im, 7u + (uint32_t)k, 0.12);
        if (W == 3 && H == 3) memset(im->flags, 0, 9), im->flags[4] = SOURCE, im->z[4] = 2; /* one source */
        const size_t n = (size_t)W * H;
        assert_true(holes_of(im) * 16 >= n); /* the sweeps' path */
        float* want = malloc(n * sizeof(float));
        assert_non_null(want);
        const uint32_t want_filled = scalar_fill(im, want);
        const uint32_t filled = dynem__fill_holes(im);
        assert_int_equal(filled, want_filled);
        assert_memory_equal(im->z, want, n * sizeof(float));
        if (W == 3 && H == 3) assert_int_equal(filled, 8);
        free(want);
        image_free(im);
    }
}

static void test_many_holes_formula(void** state)
{
    (void)state;
    dynem__rgbd* im = image_new(640, 480);
    kinect_like(im, 3, 0.12);
    check_against_formula(im, 2e-6);
    image_free(im);
}

/* Few holes (< 1/16 of the pixels): each hole walks the 8 directions. */
static void test_few_holes_formula(void** state)
{
    (void)state;
    dynem__rgbd* im = image_new(640, 480);
    kinect_like(im, 5, 0.0);
    /* keep only the screen (5 % of the pixels) and a few dropouts */
    for (int y = 0; y < 480; ++y)
        for (int x = 0; x < 640; ++x) {
            const size_t i = (size_t)y * 640 + x;
            const double u = (x + 0.5) / 640, v = (y + 0.5) / 480;
            if (!(im->flags[i] & DYNEM__PX_DEPTH) && !(u > 0.6 && u < 0.8 && v > 0.75) && (x * 31 + y * 17) % 97)
                im->flags[i] = DYNEM__PX_DEPTH | DYNEM__PX_FLAT, im->z[i] = (float)(1.5 + 0.4 * u);
        }
    assert_true(holes_of(im) * 16 < 640 * 480);
    check_against_formula(im, 2e-6);
    image_free(im);
}

/* The scene at 224×172 and at 672×516: a plane with a step and one hole 45 % of the
 * width across (100 px at 224, 302 px at 672), every other pixel a source. The fill at a
 * small pixel's centre and at the large pixel with the same centre (3x + 1, 3y + 1) agree
 * to 0.1 % of the depth (their distances to the sources differ by a pixel or two of the
 * large image), and the formula's radius is the width: with a radius fixed at 224 px the
 * large image's fill moves by several times that (its sources across the hole drop out). */
static void scene_at(dynem__rgbd* im)
{
    const int W = im->width, H = im->height;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const size_t i = (size_t)y * W + x;
            const double u = (x + 0.5) / W, v = (y + 0.5) / H;
            const bool hole = u > 0.2 && u < 0.65 && v > 0.3 && v < 0.6;
            im->flags[i] = hole ? 0 : SOURCE;
            im->z[i] = hole ? 0 : (float)(1 + 0.5 * u + 0.3 * v + (u > 0.55 ? 0.4 : 0));
        }
}

static void test_radius_follows_image_size(void** state)
{
    (void)state;
    dynem__rgbd *small = image_new(224, 172), *large = image_new(672, 516);
    scene_at(small), scene_at(large);
    uint8_t* f0 = malloc(672 * 516);
    float* z0 = malloc(672 * 516 * sizeof(float));
    assert_true(f0 && z0);
    memcpy(f0, large->flags, 672 * 516), memcpy(z0, large->z, 672 * 516 * sizeof(float));
    dynem__fill_holes(small), dynem__fill_holes(large);
    double worst = 0, fixed_worst = 0;
    int compared = 0;
    for (int y = 0; y < 172; ++y)
        for (int x = 0; x < 224; ++x) {
            const size_t i = (size_t)y * 224 + x, j = (size_t)(3 * y + 1) * 672 + (3 * x + 1);
            if (!(small->flags[i] & DYNEM__PX_FILLED)) continue;
            assert_int_equal(large->flags[j], DYNEM__PX_FILLED);
            worst = fmax(worst, fabs(large->z[j] - small->z[i]) / small->z[i]);
            double fixed;
            assert_true(formula_fill(f0, z0, 672, 516, 3 * x + 1, 3 * y + 1, 224, &fixed));
            fixed_worst = fmax(fixed_worst, fabs(fixed - small->z[i]) / small->z[i]);
            compared++;
        }
    printf("hole 100 px / 302 px wide: %d pixels, fill differs by %.3f %% (radius 224 px at 672: %.2f %%)\n", compared,
           100 * worst, 100 * fixed_worst);
    assert_true(compared > 5000);
    assert_true(worst < 1e-3);
    assert_true(fixed_worst > 4 * worst && fixed_worst > 1e-2);
    free(f0), free(z0);
    image_free(small), image_free(large);
}

/* Few holes: rect holes (x, y, w, h) on a plane of sources with non-flat pixels at random
 * (rough, also inside the holes' rims), dropouts; dynem__fill_holes against the plain
 * walks, bit for bit, and the count. */
static void check_walks(int W, int H, const int (*rects)[4], int nrects, double dropout, double rough, uint32_t seed)
{
    dynem__rgbd* im = image_new(W, H);
    const size_t n = (size_t)W * H;
    uint32_t rng = seed;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const size_t i = (size_t)y * W + x;
            bool hole = rng_next(&rng) < dropout * (1 << 24);
            for (int k = 0; k < nrects; ++k)
                hole |= x >= rects[k][0] && x < rects[k][0] + rects[k][2] && y >= rects[k][1] &&
                        y < rects[k][1] + rects[k][3];
            const bool r = rng_next(&rng) < rough * (1 << 24);
            im->flags[i] = hole ? 0 : (uint8_t)(DYNEM__PX_DEPTH | (r ? 0 : DYNEM__PX_FLAT));
            im->z[i] = hole ? 0 : (float)(1 + 0.7 * x / W + 0.4 * y / H + 1e-3 * (rng_next(&rng) % 11));
        }
    assert_true(holes_of(im) * 16 < n); /* the walks' path */
    float* want = malloc(n * sizeof(float));
    assert_non_null(want);
    const uint32_t want_filled = plain_walks(im, want);
    uint8_t* f0 = malloc(n);
    assert_non_null(f0);
    memcpy(f0, im->flags, n);
    const uint32_t filled = dynem__fill_holes(im);
    assert_int_equal(filled, want_filled);
    assert_memory_equal(im->z, want, n * sizeof(float));
    for (size_t i = 0; i < n; ++i) /* filled where the walks filled, the rest untouched */
        assert_int_equal(im->flags[i], (f0[i] & DYNEM__PX_DEPTH) || want[i] == 0 ? f0[i] : DYNEM__PX_FILLED);
    free(f0), free(want);
    image_free(im);
}

static void test_walks_bit_identical_to_plain_walks(void** state)
{
    (void)state;
    /* one wide hole (175 × 109 px at 640 × 480, 6.2 % of the pixels: the walks' path),
     * whose plain walks cost the cube of the scale */
    static const int wide[][4] = {{200, 150, 175, 109}};
    check_walks(640, 480, wide, 1, 0, 0.05, 1);
    /* holes at the borders and corners (walks that reach the border: no source there), a
     * thin hole across most of a row, dropouts */
    static const int borders[][4] = {{0, 0, 60, 40}, {590, 440, 50, 40}, {0, 300, 30, 100}, {20, 200, 600, 2}};
    check_walks(640, 480, borders, 4, 0.005, 0.1, 2);
    /* walks of exactly the budget (16 steps) and one more: holes 15 and 16 px wide and
     * high, every pixel beside them a source */
    static const int budget[][4] = {{10, 10, 15, 15}, {40, 10, 16, 16}, {70, 10, 17, 3}, {10, 40, 3, 17}};
    check_walks(120, 100, budget, 4, 0, 0, 3);
    /* dropouts only (no walk over the budget), many non-flat pixels (walks through them) */
    check_walks(224, 172, NULL, 0, 0.03, 0.3, 4);
    /* small and odd sizes, a hole across the whole width with sources above only */
    static const int across[][4] = {{0, 0, 41, 1}};
    check_walks(41, 23, across, 1, 0.01, 0.1, 5);
    static const int tall[][4] = {{1, 3, 1, 30}};
    check_walks(3, 200, tall, 1, 0, 0, 6);
    /* no source at all (every pixel with depth fails the flatness test): walks past the
     * budget that find none, and holes that stay as they were */
    static const int none[][4] = {{20, 20, 10, 10}};
    check_walks(64, 64, none, 1, 0.01, 1.0, 7);
}

/* A wide hole against the formula in double as well (the memo path; the plain walks
 * above are its bit-level reference). */
static void test_wide_hole_formula(void** state)
{
    (void)state;
    dynem__rgbd* im = image_new(640, 480);
    kinect_like(im, 9, 0.0);
    for (size_t i = 0; i < 640 * 480; ++i) /* only a 175 × 109 hole, the rest sources */
        if (!(im->flags[i] & DYNEM__PX_DEPTH)) im->flags[i] = SOURCE, im->z[i] = 1.7f;
    for (int y = 150; y < 259; ++y)
        for (int x = 200; x < 375; ++x) im->flags[(size_t)y * 640 + x] = 0, im->z[(size_t)y * 640 + x] = 0;
    assert_true(holes_of(im) * 16 < 640 * 480);
    check_against_formula(im, 2e-6);
    image_free(im);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sweeps_bit_identical_to_scalar),
        cmocka_unit_test(test_many_holes_formula),
        cmocka_unit_test(test_few_holes_formula),
        cmocka_unit_test(test_radius_follows_image_size),
        cmocka_unit_test(test_walks_bit_identical_to_plain_walks),
        cmocka_unit_test(test_wide_hole_formula),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
