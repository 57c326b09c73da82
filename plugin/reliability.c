/* reliability.c — stage 2 (paper §5.2): which RGB-D pixels may serve as colour-
 * correction samples and as hole-filling sources, labelled before hole filling.
 *  - Exposure: a pixel with all channels < lo (under) or all > hi (over) is unreliable.
 *  - Flatness (Mitsunaga & Nayar's χ² test, depth only): fit a plane z = a + b·du + c·dv
 *    to the 3×3 neighbourhood (all 9 must have depth) and compare the residuals with the
 *    sensor noise σ(z) = noise_a + noise_b·z²: χ² = Σ r²/σ² over 9 samples with 6
 *    degrees of freedom; χ² > threshold marks a depth discontinuity (or a crease). */
#include "acquire_internal.h"

#include <stddef.h>

/* Least squares on the fixed 3×3 grid du, dv ∈ {−1, 0, 1}: a = mean, b = Σ du z / 6,
 * c = Σ dv z / 6 (the design is orthogonal). Returns Σ residual². */
static inline float plane_residual(const float z[9])
{
    float a = 0, b = 0, c = 0;
    for (int k = 0; k < 9; ++k) a += z[k];
    a *= 1.f / 9;
    b = (z[2] + z[5] + z[8] - z[0] - z[3] - z[6]) * (1.f / 6);
    c = (z[6] + z[7] + z[8] - z[0] - z[1] - z[2]) * (1.f / 6);
    float s = 0;
    for (int k = 0; k < 9; ++k) {
        float du = (float)(k % 3 - 1), dv = (float)(k / 3 - 1);
        float r = z[k] - (a + b * du + c * dv);
        s += r * r;
    }
    return s;
}

uint32_t dynem__label_reliable(dynem__rgbd* im, float lo, float hi, float chi2, float noise_a, float noise_b,
                               uint32_t* exposed_out, uint32_t* coloured_out)
{
    const int W = im->width, H = im->height;
    uint32_t reliable = 0, exposed = 0, coloured = 0;
    for (int y = 0; y < H; ++y)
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
            if (x > 0 && y > 0 && x < W - 1 && y < H - 1) {
                float z[9];
                bool all = true;
                for (int k = 0; k < 9 && all; ++k) {
                    ptrdiff_t j = (ptrdiff_t)i + (k / 3 - 1) * W + (k % 3 - 1);
                    z[k] = im->z[j];
                    all = (im->flags[j] & DYNEM__PX_DEPTH) != 0;
                }
                if (all) {
                    float zc = z[4];
                    float sigma = noise_a + noise_b * zc * zc;
                    if (plane_residual(z) <= chi2 * sigma * sigma) f |= DYNEM__PX_FLAT;
                }
            }
            if ((f & (DYNEM__PX_COLOUR | DYNEM__PX_EXPOSED | DYNEM__PX_FLAT)) ==
                (DYNEM__PX_COLOUR | DYNEM__PX_EXPOSED | DYNEM__PX_FLAT))
                f |= DYNEM__PX_RELIABLE, reliable++;
            im->flags[i] = f;
        }
    *exposed_out = exposed;
    *coloured_out = coloured;
    return reliable;
}
