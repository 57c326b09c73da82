/* reliability.c — stage 2 (paper §5.2): which RGB-D pixels may serve as colour-
 * correction samples and as hole-filling sources, labelled before hole filling.
 *  - Exposure: a pixel with all channels < lo (under) or all > hi (over) is unreliable.
 *  - Flatness (Mitsunaga & Nayar's χ² test, depth only): fit a plane z = a + b·du + c·dv
 *    to the 3×3 neighbourhood (all 9 must have depth) and compare the residuals with the
 *    sensor noise σ(z) = noise_a + noise_b·z²: χ² = Σ r²/σ² over 9 samples with 6
 *    degrees of freedom; χ² > threshold marks a depth discontinuity (or a crease).
 *  - Depth of a flat pixel: the fitted plane's value at its centre (the mean of the 9),
 *    which has 1/3 of the sensor noise; the point moves along its own ray. Beyond the
 *    paper. Why: a surface seen at a grazing angle from the EM origin (the table the
 *    object stands on) turns depth noise along the device's ray into a shift of
 *    direction from the origin, several texels for 1 cm at 1 m, and the 1 cm pair
 *    test then drops good pairs and keeps bad ones (what it gains on the bench:
 *    docs/ACQUISITION.md). Pixels that fail the test keep their depth. */
#include "acquire_internal.h"

#include <stddef.h>
#include <string.h>

/* Least squares on the fixed 3×3 grid du, dv ∈ {−1, 0, 1}: the design is orthogonal, so
 * a = mean, b = Σ du z / 6, c = Σ dv z / 6 and the residual sum of squares is
 * Σ z² − 9a² − 6b² − 6c². Depths are taken relative to the centre for precision.
 * (z > 0 ⇔ confident depth before hole filling.) */
/* χ² flatness of the pixels 1..W−2 of one inner row, branch-free (vectorised): out[x] =
 * 1 when all 9 have depth and RSS ≤ chi2 σ², else 0; plane[x] the fit's depth there. */
DYNEM__VECTOR_LOOP
static void flat_row(const float* restrict z, int W, float chi2, float noise_a, float noise_b, float* restrict out,
                     float* restrict plane)
{
    const float* r0 = z - W;
    const float* r2 = z + W;
    for (int x = 1; x < W - 1; ++x) {
        float c = z[x];
        float a0 = r0[x - 1], a1 = r0[x], a2 = r0[x + 1], a3 = z[x - 1], a5 = z[x + 1], a6 = r2[x - 1], a7 = r2[x],
              a8 = r2[x + 1];
        int all = (a0 > 0) & (a1 > 0) & (a2 > 0) & (a3 > 0) & (a5 > 0) & (a6 > 0) & (a7 > 0) & (a8 > 0) & (c > 0);
        float d0 = a0 - c, d1 = a1 - c, d2 = a2 - c, d3 = a3 - c, d5 = a5 - c, d6 = a6 - c, d7 = a7 - c, d8 = a8 - c;
        float sum = d0 + d1 + d2 + d3 + d5 + d6 + d7 + d8;
        float sq = d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3 + d5 * d5 + d6 * d6 + d7 * d7 + d8 * d8;
        float b = d2 + d5 + d8 - d0 - d3 - d6, v = d6 + d7 + d8 - d0 - d1 - d2;
        float rss = sq - sum * sum * (1.f / 9) - (b * b + v * v) * (1.f / 6);
        rss = rss < 0 ? 0 : rss; /* an exact plane rounds to ±ε (more so with fused multiply-adds) */
        float sigma = noise_a + noise_b * c * c;
        out[x] = (all & (rss <= chi2 * sigma * sigma)) ? 1.f : 0.f; /* NaN fails */
        plane[x] = c + sum * (1.f / 9);
    }
}

/* flat pixels take their plane's depth (x, y scaled with it: the same ray), branch-free
 * (vectorised) */
DYNEM__VECTOR_LOOP
static void take_plane_depth(int n, const uint8_t* restrict flags, const float* restrict plane, float* restrict z,
                             float* restrict x, float* restrict y)
{
    for (int i = 0; i < n; ++i) {
        const int flat = (flags[i] & DYNEM__PX_FLAT) != 0;
        const float zi = z[i], k = flat ? plane[i] / (flat ? zi : 1.f) : 1.f;
        z[i] = flat ? plane[i] : zi, x[i] *= k, y[i] *= k;
    }
}

/* One row's exposure and flatness tests as DYNEM__PX_EXPOSED | DYNEM__PX_FLAT bits
 * (flat: read on inner rows only), then its labels and counts (reliable, exposed,
 * coloured); two loops of one element type each, which vectorise (one loop over the
 * bytes and the floats together did not). */
DYNEM__VECTOR_LOOP
static void test_row(int W, const float* restrict rgb, const float* restrict flat, int inner, float lo, float hi,
                     int32_t* restrict tests)
{
    for (int x = 0; x < W; ++x) {
        const float r = rgb[3 * x], g = rgb[3 * x + 1], b = rgb[3 * x + 2];
        const int under = (r < lo) & (g < lo) & (b < lo), over = (r > hi) & (g > hi) & (b > hi); /* NaN: neither */
        const int fl = inner & (x > 0) & (x < W - 1) & (flat[x] > 0);
        tests[x] = (!under & !over) * DYNEM__PX_EXPOSED | fl * DYNEM__PX_FLAT;
    }
}

_Static_assert(DYNEM__PX_DEPTH == 1 && DYNEM__PX_COLOUR == 2 && DYNEM__PX_EXPOSED == 4 && DYNEM__PX_FLAT == 8,
               "label_row shifts the flag bits to bit 0");
DYNEM__VECTOR_LOOP
static void label_row(int W, uint8_t* restrict flags, const int32_t* restrict tests, uint32_t* restrict counts)
{
    uint32_t reliable = 0, exposed = 0, coloured = 0;
    for (int x = 0; x < W; ++x) {
        const int f0 = flags[x], t = tests[x];
        const int depth = f0 & 1, colour = depth & (f0 >> 1); /* labels only where there is depth */
        const int exp = colour & (t >> 2), fl = depth & (t >> 3), rel = exp & fl;
        flags[x] = (uint8_t)(f0 | exp * DYNEM__PX_EXPOSED | fl * DYNEM__PX_FLAT | rel * DYNEM__PX_RELIABLE);
        coloured += (uint32_t)colour, exposed += (uint32_t)exp, reliable += (uint32_t)rel;
    }
    counts[0] += reliable, counts[1] += exposed, counts[2] += coloured;
}

uint32_t dynem__label_reliable(dynem__rgbd* im, float lo, float hi, float chi2, float noise_a, float noise_b,
                               uint32_t* exposed_out, uint32_t* coloured_out)
{
    const int W = im->width, H = im->height;
    uint32_t counts[3] = {0, 0, 0}; /* reliable, exposed, coloured */
    float* flat = im->run_dist; /* scratch: one row of flatness (hole filling reuses it later) */
    float* plane = im->fill_num; /* scratch: the planes' depths (hole filling's sums, later) */
    int32_t* tests = (int32_t*)im->run_depth; /* scratch: one row of tests (hole filling's, later) */
    memset(flat, 0, (size_t)W * sizeof *flat); /* read (masked) on every row, written at 1..W−2 of the inner ones */
    for (int y = 0; y < H; ++y) {
        const int inner_row = y > 0 && y < H - 1;
        if (inner_row) flat_row(&im->z[(size_t)y * W], W, chi2, noise_a, noise_b, flat, plane + (size_t)y * W);
        test_row(W, im->rgb + 3 * (size_t)y * W, flat, inner_row, lo, hi, tests);
        label_row(W, im->flags + (size_t)y * W, tests, counts);
    }
    const uint32_t reliable = counts[0], exposed = counts[1], coloured = counts[2];
    /* after all the tests, which read the measured depths */
    take_plane_depth(W * H, im->flags, plane, im->z, im->xyz, im->xyz + (size_t)W * H);
    *exposed_out = exposed;
    *coloured_out = coloured;
    return reliable;
}
