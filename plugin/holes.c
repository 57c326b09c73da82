/* holes.c — stage 3 (paper §4.2): depth for the RGB-D pixels without confident depth
 * (no point, or confidence below the threshold: screens, windows, shiny surfaces).
 * Along each of the 8 directions the nearest *depth-reliable* pixel (confident depth
 * that passed the flatness test — discontinuity pixels would mix two surfaces) is found
 * at distance x_n pixels (diagonal steps count √2); d = Σ w_n d_n / Σ w_n with
 * w_n = 1 − x_n / w, w = image width (NOTES.md's reading of the garbled formula);
 * w_n = 0 where a direction reaches the border first. Pixels no direction reaches stay
 * unknown. With few holes (< 1/16 of the pixels) each hole walks the 8 directions;
 * otherwise each direction is one sweep over the image (the neighbour one step along the
 * direction is visited first), O(8 · pixels) whatever the hole sizes. Same result. */
#include "acquire_internal.h"

#include <math.h>
#include <string.h>

static inline bool is_source(uint8_t f) { return (f & (DYNEM__PX_DEPTH | DYNEM__PX_FLAT)) == (DYNEM__PX_DEPTH | DYNEM__PX_FLAT); }

static void sweep(dynem__rgbd* im, int dx, int dy)
{
    const int W = im->width, H = im->height;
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
                if (is_source(im->flags[q])) dist = step, depth = im->z[q];
                else if (im->run_dist[q] >= 0) dist = im->run_dist[q] + step, depth = im->run_depth[q];
            }
            im->run_dist[i] = dist;
            im->run_depth[i] = depth;
            if (dist >= 0 && !(im->flags[i] & DYNEM__PX_DEPTH)) {
                float w = 1 - dist * inv_w;
                if (w > 0) im->fill_num[i] += w * depth, im->fill_den[i] += w;
            }
        }
}

static const int dirs[8][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}, {1, 1}, {-1, -1}, {1, -1}, {-1, 1}};

/* The same sums by walking from each hole: cheaper when holes are few and small (sensor
 * dropouts, a screen), but O(holes · w) in the worst case, hence only below a hole share. */
static void walk(dynem__rgbd* im, size_t i)
{
    const int W = im->width, H = im->height, x = (int)(i % W), y = (int)(i / W);
    float num = 0, den = 0;
    for (int d = 0; d < 8; ++d) {
        int dx = dirs[d][0], dy = dirs[d][1];
        float step = (dx && dy) ? 1.41421356f : 1.f;
        int qx = x + dx, qy = y + dy;
        for (int s = 1; qx >= 0 && qy >= 0 && qx < W && qy < H; ++s, qx += dx, qy += dy) {
            size_t q = (size_t)qy * W + qx;
            if (is_source(im->flags[q])) {
                float w = 1 - s * step / W;
                if (w > 0) num += w * im->z[q], den += w;
                break;
            }
        }
    }
    im->fill_num[i] = num, im->fill_den[i] = den;
}

DYNEM__VECTOR_LOOP
static size_t count_holes(const uint8_t* restrict flags, size_t n)
{
    size_t holes = 0;
    for (size_t i = 0; i < n; ++i) holes += !(flags[i] & DYNEM__PX_DEPTH);
    return holes;
}

static inline bool take_fill(dynem__rgbd* im, size_t i)
{
    if (!(im->fill_den[i] > 0)) return false;
    im->z[i] = im->fill_num[i] / im->fill_den[i];
    im->flags[i] = DYNEM__PX_FILLED;
    return true;
}

uint32_t dynem__fill_holes(dynem__rgbd* im)
{
    size_t n = (size_t)im->width * im->height, holes = count_holes(im->flags, n);
    uint32_t filled = 0;
    if (holes == 0) return 0;
    if (holes * 16 < n) {
        /* walks see only depth-reliable sources (never a filled pixel), so each hole can
         * take its depth at once */
        for (size_t i = 0; i < n; ++i)
            if (!(im->flags[i] & DYNEM__PX_DEPTH)) walk(im, i), filled += take_fill(im, i);
        return filled;
    }
    memset(im->fill_num, 0, n * sizeof(float));
    memset(im->fill_den, 0, n * sizeof(float));
    for (int d = 0; d < 8; ++d) sweep(im, dirs[d][0], dirs[d][1]);
    for (size_t i = 0; i < n; ++i)
        if (!(im->flags[i] & DYNEM__PX_DEPTH)) filled += take_fill(im, i);
    return filled;
}
