/* holes.c — stage 3 (paper §4.2): depth for the RGB-D pixels without confident depth
 * (no point, or confidence below the threshold: screens, windows, shiny surfaces).
 * Along each of the 8 directions the nearest *depth-reliable* pixel (confident depth
 * that passed the flatness test — discontinuity pixels would mix two surfaces) is found
 * at distance x_n pixels (diagonal steps count √2); d = Σ w_n d_n / Σ w_n with
 * w_n = 1 − x_n / w, w = image width (NOTES.md's reading of the garbled formula);
 * w_n = 0 where a direction reaches the border first. Pixels no direction reaches stay
 * unknown. With few holes (< 1/16 of the pixels) each hole walks the 8 directions;
 * otherwise each direction is one sweep over the image (the neighbour one step along the
 * direction is visited first), O(8 · pixels) whatever the hole sizes; the same result up
 * to rounding (the walks divide s·step by w, the sweeps add up steps and multiply by 1/w).
 * The sweeps run as two vectorised passes over the rows (below), in the bits of the 8
 * scalar sweeps they replaced (test_holes): a Kinect frame has holes in ~10 % of its
 * pixels, where the scalar sweeps cost several times what the rest of the stages cost a
 * pixel (docs/ACQUISITION.md, "Kinect-class frames"). */
#include "acquire_internal.h"

#include <math.h>
#include <string.h>

static inline bool is_source(uint8_t f) { return (f & (DYNEM__PX_DEPTH | DYNEM__PX_FLAT)) == (DYNEM__PX_DEPTH | DYNEM__PX_FLAT); }
/* the same as an int; the loops take it and the hole bit as floats, and test them with
 * float compares: a select on a byte's bit, or a bool, stops the vectoriser (the hole bit
 * is (f & DEPTH) ^ DEPTH, DEPTH being bit 0) */
_Static_assert(DYNEM__PX_DEPTH == 1, "the hole bit (f & DEPTH) ^ DEPTH is 0 or 1");
static inline __attribute__((always_inline)) int source_bit(int f)
{
    return (f & (DYNEM__PX_DEPTH | DYNEM__PX_FLAT)) == (DYNEM__PX_DEPTH | DYNEM__PX_FLAT);
}

/* The sweeps' loops: vectorised (DYNEM__VECTOR_LOOP's clones and conditions) but without
 * fused multiply-adds, so that a weight 1 − x_n/w and a sum Σ w_n d_n round as in the
 * scalar code on the baseline x86-64 (which has no FMA): the filled depths, hence the EM,
 * are the same bits in every clone and build. (GCC 12 drops -fno-trapping-math for a
 * function whose optimize attribute names fp-contract, and then will not if-convert the
 * selects: hence it is named again.) */
#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__) && \
    !defined(__SANITIZE_THREAD__) && !defined(__AVX2__)
#define SWEEP_LOOP                                                                                      \
    __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default"),                       \
                   optimize("O3", "fp-contract=off", "no-trapping-math")))
#elif defined(__GNUC__) && !defined(__clang__)
#define SWEEP_LOOP __attribute__((optimize("O3", "fp-contract=off", "no-trapping-math")))
#else
#define SWEEP_LOOP
#endif

#define DIAGONAL_STEP 1.41421356f

/* ---------------------------------------------------------------- sweeps
 * Direction d's run at pixel i (the nearest source beyond i's neighbour q = i + dirs[d], at
 * distance x_n, and its depth) follows from q's: x_n = step when q is a source, q's + step
 * when q has a run, none otherwise (or when q is off the image). So a direction is one
 * sweep with q visited first; the 8 runs of a pixel, in direction order, give its sums.
 * Done as two passes over the rows, each vectorised along the row:
 *  - bottom-up: the horizontal runs (d 0, 1: a scalar scan per row for the nearest source
 *    on either side; the distance, a sum of 1s, is exact) and the runs from below (d 2, 4,
 *    7); per pixel the sums over d 0–2 and d 4's and 7's terms go into planes;
 *  - top-down: the runs from above (d 3, 5, 6), the sums in direction order (each term as
 *    the scalar code added it, so the same bits), and the fill.
 * The runs from the row below or above are kept per line of the direction (a column, or a
 * diagonal x ∓ y): one slot each, holding the run the line's next pixel sees, updated in
 * place as the rows go by (no shift, so the row loop is elementwise). A line's slot starts
 * with no run (the border). */

typedef struct sweep_terms {
    float *num, *den;         /* Σ w_n d_n and Σ w_n over d 0–2 (bottom-up pass) */
    float *p4, *w4, *p7, *w7; /* d 4's and 7's w_n d_n and w_n */
} sweep_terms;

typedef struct line_runs {
    float* dist; /* x_n of the run the line's next pixel sees, −1 = none */
    float* depth;
} line_runs;

/* pixel x's run on its line's slot, then the slot moved on past it (src, z: x's own) */
static inline __attribute__((always_inline)) void run_step(float* restrict dist, float* restrict depth, float src,
                                                           float z, float step, float* d, float* dz)
{
    const float di = *dist, zi = *depth;
    *d = di, *dz = zi;
    *dist = src > 0 ? step : (di >= 0 ? di + step : -1.f);
    *depth = src > 0 ? z : (di >= 0 ? zi : 0.f);
}

/* a hole's term of a run: w = 1 − x_n/w (no term when there is no run or w ≤ 0) */
static inline __attribute__((always_inline)) void run_term(float hole, float dist, float depth, float inv_w,
                                                           float* p, float* w)
{
    const float wn = 1 - dist * inv_w;
    const int use = (hole > 0) & (dist >= 0) & (wn > 0);
    *w = use ? wn : 0.f;
    *p = use ? wn * depth : 0.f;
}

/* The column of the nearest source on the right (ri) and on the left (li) of every pixel
 * of one row, as a float (exact), and its depth (rz, lz); none: −1 on the right, INT_MAX on
 * the left, so that the distance ri − x or x − li is negative then. Scalar (each pixel
 * depends on the last), branch-free: where the sources are is noise to a branch predictor. */
static void row_sources(int W, const uint8_t* flags, const float* z, float* ri, float* rz, float* li, float* lz)
{
    int32_t r = -1, l = INT32_MAX;
    uint32_t zr = 0, zl = 0; /* the depths' bits, selected with masks */
    for (int x = W - 1; x >= 0; --x) {
        uint32_t zb;
        memcpy(&zb, &z[x], sizeof zb);
        ri[x] = (float)r, memcpy(&rz[x], &zr, sizeof zr);
        const int32_t m = -source_bit(flags[x]);
        r = (x & m) | (r & ~m), zr = (zb & (uint32_t)m) | (zr & ~(uint32_t)m);
    }
    for (int x = 0; x < W; ++x) {
        uint32_t zb;
        memcpy(&zb, &z[x], sizeof zb);
        li[x] = (float)l, memcpy(&lz[x], &zl, sizeof zl);
        const int32_t m = -source_bit(flags[x]);
        l = (x & m) | (l & ~m), zl = (zb & (uint32_t)m) | (zl & ~(uint32_t)m);
    }
}

/* One row's source and hole masks as floats (1 or 0), for the loops below: a select on a
 * byte's bits, or on a bool, stops the vectoriser there. */
SWEEP_LOOP
static void row_masks(int W, const uint8_t* restrict flags, float* restrict src, float* restrict hole)
{
    for (int x = 0; x < W; ++x) {
        const int f = flags[x];
        src[x] = (float)source_bit(f), hole[x] = (float)((f & DYNEM__PX_DEPTH) ^ DYNEM__PX_DEPTH);
    }
}

/* bottom-up pass, one row: the horizontal runs (the nearest sources' columns hri, hli and
 * depths hrz, hlz), the lines of d 2 (slot x), 4 (slot x − y + H − 1) and 7 (slot x + y),
 * already offset to the row; out: the sums over d 0–2 and d 4's and 7's terms */
SWEEP_LOOP
static void sweep_row_up(int W, float inv_w, const float* restrict srcm, const float* restrict holem,
                         const float* restrict z,
                         const float* restrict hri, const float* restrict hrz, const float* restrict hli,
                         const float* restrict hlz, float* restrict d2, float* restrict z2, float* restrict d4,
                         float* restrict z4, float* restrict d7, float* restrict z7, float* restrict num,
                         float* restrict den, float* restrict p4, float* restrict w4, float* restrict p7,
                         float* restrict w7)
{
    for (int x = 0; x < W; ++x) {
        const float hole = holem[x], src = srcm[x], zx = z[x];
        float r2, q2, r4, q4, r7, q7, p, w, n, dn;
        run_step(&d2[x], &z2[x], src, zx, 1.f, &r2, &q2);
        run_step(&d4[x], &z4[x], src, zx, DIAGONAL_STEP, &r4, &q4);
        run_step(&d7[x], &z7[x], src, zx, DIAGONAL_STEP, &r7, &q7);
        /* d 0 and 1: x_n, a sum of 1s, is exact (negative: none); 0 + the first term = the term */
        const float xf = (float)x, hrd = hri[x] - xf, hld = xf - hli[x];
        run_term(hole, hrd, hrz[x], inv_w, &n, &dn);
        run_term(hole, hld, hlz[x], inv_w, &p, &w);
        n += p, dn += w;
        run_term(hole, r2, q2, inv_w, &p, &w);
        num[x] = n + p, den[x] = dn + w;
        run_term(hole, r4, q4, inv_w, &p4[x], &w4[x]);
        run_term(hole, r7, q7, inv_w, &p7[x], &w7[x]);
    }
}

/* top-down pass, one row: the lines of d 3 (slot x), 5 (slot x − y + H − 1) and 6 (slot
 * x + y); the sums in direction order and the fill. Returns the pixels filled. */
SWEEP_LOOP
static int sweep_row_down(int W, float inv_w, const float* restrict srcm, const float* restrict holem,
                          uint8_t* restrict flags, float* restrict z, float* restrict d3,
                          float* restrict z3, float* restrict d5, float* restrict z5, float* restrict d6,
                          float* restrict z6, const float* restrict num, const float* restrict den,
                          const float* restrict p4, const float* restrict w4, const float* restrict p7,
                          const float* restrict w7)
{
    int filled = 0;
    for (int x = 0; x < W; ++x) {
        const float hole = holem[x], src = srcm[x], zx = z[x];
        float r3, q3, r5, q5, r6, q6, p, w;
        run_step(&d3[x], &z3[x], src, zx, 1.f, &r3, &q3);
        run_step(&d5[x], &z5[x], src, zx, DIAGONAL_STEP, &r5, &q5);
        run_step(&d6[x], &z6[x], src, zx, DIAGONAL_STEP, &r6, &q6);
        float n = num[x], dn = den[x];
        run_term(hole, r3, q3, inv_w, &p, &w);
        n += p, dn += w;
        n += p4[x], dn += w4[x];
        run_term(hole, r5, q5, inv_w, &p, &w);
        n += p, dn += w;
        run_term(hole, r6, q6, inv_w, &p, &w);
        n += p, dn += w;
        n += p7[x], dn += w7[x];
        const int take = (hole > 0) & (dn > 0);
        z[x] = take ? n / (take ? dn : 1.f) : zx;
        flags[x] = (uint8_t)(take ? DYNEM__PX_FILLED : flags[x]);
        filled += take;
    }
    return filled;
}

static void lines_clear(float* dist, float* depth, int slots)
{
    for (int k = 0; k < slots; ++k) dist[k] = -1.f, depth[k] = 0;
}

/* The 8 sweeps and the fill. Scratch: the terms in fill_num, fill_den, run_depth,
 * run_dist and uv (6 planes); the lines (6 (W + H) floats), one row's horizontal runs and
 * masks (6 W) in pairs (6 W H floats ≥ 12 W + 6 H for W, H ≥ 3). */
static uint32_t sweep_fill(dynem__rgbd* im)
{
    const int W = im->width, H = im->height, slots = W + H;
    const size_t n = (size_t)W * H;
    const float inv_w = 1.f / W;
    const sweep_terms t = {im->fill_num, im->fill_den, im->run_depth, im->run_dist, im->uv, im->uv + n};
    float* lines = im->pairs;
    line_runs a = {lines, lines + slots}, b = {lines + 2 * slots, lines + 3 * slots},
              c = {lines + 4 * slots, lines + 5 * slots};
    float *hri = lines + 6 * slots, *hrz = hri + W, *hli = hrz + W, *hlz = hli + W, *srcm = hlz + W, *holem = srcm + W;
    lines_clear(a.dist, a.depth, slots), lines_clear(b.dist, b.depth, slots), lines_clear(c.dist, c.depth, slots);
    for (int y = H - 1; y >= 0; --y) {
        const size_t r = (size_t)y * W;
        row_masks(W, im->flags + r, srcm, holem);
        row_sources(W, im->flags + r, im->z + r, hri, hrz, hli, hlz);
        const int o4 = H - 1 - y, o7 = y;
        sweep_row_up(W, inv_w, srcm, holem, im->z + r, hri, hrz, hli, hlz, a.dist, a.depth, b.dist + o4,
                     b.depth + o4, c.dist + o7, c.depth + o7, t.num + r, t.den + r, t.p4 + r, t.w4 + r, t.p7 + r,
                     t.w7 + r);
    }
    lines_clear(a.dist, a.depth, slots), lines_clear(b.dist, b.depth, slots), lines_clear(c.dist, c.depth, slots);
    uint32_t filled = 0;
    for (int y = 0; y < H; ++y) {
        const size_t r = (size_t)y * W;
        const int o5 = H - 1 - y, o6 = y;
        row_masks(W, im->flags + r, srcm, holem);
        filled += (uint32_t)sweep_row_down(W, inv_w, srcm, holem, im->flags + r, im->z + r, a.dist, a.depth,
                                           b.dist + o5, b.depth + o5, c.dist + o6, c.depth + o6, t.num + r,
                                           t.den + r, t.p4 + r, t.w4 + r, t.p7 + r, t.w7 + r);
    }
    return filled;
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
    return sweep_fill(im);
}
