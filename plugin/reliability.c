/* reliability.c — stage 2 (paper §5.2): which RGB-D pixels may serve as colour-
 * correction samples and as hole-filling sources, labelled before hole filling.
 *  - Exposure: a pixel with all channels < lo (under) or all > hi (over) is unreliable.
 *  - Flatness (Mitsunaga & Nayar's χ² test, depth only): fit a plane z = a + b·du + c·dv
 *    to the 3×3 neighbourhood (all 9 must have depth) and compare the residuals with the
 *    sensor noise σ(z) = noise_a + noise_b·z²: χ² = Σ r²/σ² over 9 samples with 6
 *    degrees of freedom; χ² > threshold marks a depth discontinuity (or a crease). */
#include "acquire_internal.h"

#include <stddef.h>

/* Least squares on the fixed 3×3 grid du, dv ∈ {−1, 0, 1}: the design is orthogonal, so
 * a = mean, b = Σ du z / 6, c = Σ dv z / 6 and the residual sum of squares is
 * Σ z² − 9a² − 6b² − 6c². Depths are taken relative to the centre for precision.
 * Returns a negative value when a neighbour has no depth. (z > 0 ⇔ confident depth
 * before hole filling.) */
static inline float plane_rss(const float* z, int W)
{
    const float* r0 = z - W - 1;
    const float* r1 = z - 1;
    const float* r2 = z + W - 1;
    if (!(r0[0] > 0 && r0[1] > 0 && r0[2] > 0 && r1[0] > 0 && r1[2] > 0 && r2[0] > 0 && r2[1] > 0 && r2[2] > 0))
        return -1;
    float c = r1[1];
    float d0 = r0[0] - c, d1 = r0[1] - c, d2 = r0[2] - c, d3 = r1[0] - c, d5 = r1[2] - c, d6 = r2[0] - c,
          d7 = r2[1] - c, d8 = r2[2] - c;
    float sum = d0 + d1 + d2 + d3 + d5 + d6 + d7 + d8;
    float sq = d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3 + d5 * d5 + d6 * d6 + d7 * d7 + d8 * d8;
    float b = d2 + d5 + d8 - d0 - d3 - d6, v = d6 + d7 + d8 - d0 - d1 - d2;
    return sq - sum * sum * (1.f / 9) - (b * b + v * v) * (1.f / 6);
}

uint32_t dynem__label_reliable(dynem__rgbd* im, float lo, float hi, float chi2, float noise_a, float noise_b,
                               uint32_t* exposed_out, uint32_t* coloured_out)
{
    const int W = im->width, H = im->height;
    uint32_t reliable = 0, exposed = 0, coloured = 0;
    for (int y = 0; y < H; ++y) {
        bool inner_row = y > 0 && y < H - 1;
        for (int x = 0; x < W; ++x) {
            size_t i = (size_t)y * W + x;
            uint8_t f = im->flags[i];
            if (!(f & DYNEM__PX_DEPTH)) continue;
            if (f & DYNEM__PX_COLOUR) {
                coloured++;
                const float* c = &im->rgb[3 * i];
                bool under = c[0] < lo && c[1] < lo && c[2] < lo;
                bool over = c[0] > hi && c[1] > hi && c[2] > hi;
                if (!under && !over) f |= DYNEM__PX_EXPOSED, exposed++;
            }
            if (inner_row && x > 0 && x < W - 1) {
                float zc = im->z[i], sigma = noise_a + noise_b * zc * zc;
                float rss = plane_rss(&im->z[i], W);
                if (rss >= 0 && rss <= chi2 * sigma * sigma) f |= DYNEM__PX_FLAT;
            }
            if ((f & (DYNEM__PX_COLOUR | DYNEM__PX_EXPOSED | DYNEM__PX_FLAT)) ==
                (DYNEM__PX_COLOUR | DYNEM__PX_EXPOSED | DYNEM__PX_FLAT))
                f |= DYNEM__PX_RELIABLE, reliable++;
            im->flags[i] = f;
        }
    }
    *exposed_out = exposed;
    *coloured_out = coloured;
    return reliable;
}
