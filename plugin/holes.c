/* holes.c — stage 3 (paper §4.2): depth for the RGB-D pixels without confident depth
 * (no point, or confidence below the threshold: screens, windows, shiny surfaces).
 * Along each of the 8 directions the nearest *depth-reliable* pixel (confident depth
 * that passed the flatness test — discontinuity pixels would mix two surfaces) is found
 * at distance x_n pixels (diagonal steps count √2); d = Σ w_n d_n / Σ w_n with
 * w_n = 1 − x_n / w, w = image width (NOTES.md's reading of the garbled formula);
 * w_n = 0 where a direction reaches the border first. Pixels no direction reaches stay
 * unknown. With few holes (< 1/16 of the pixels) each hole walks the 8 directions (in
 * O(1) a direction through a wide hole, see "walks");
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

/* The sweeps' loops: vectorised (DYNEM__VECTOR_LOOP's clones, fastpath.h) but without
 * fused multiply-adds, so that a weight 1 − x_n/w and a sum Σ w_n d_n round as in the
 * scalar code on the baseline x86-64 (which has no FMA): the filled depths, hence the EM,
 * are the same bits in every clone and build. (clang: cmake/library/fastpath.cmake
 * compiles this file -ffp-contract=off, since a function cannot undo a command line's
 * -ffp-contract=fast there.) */
#define SWEEP_LOOP DYNEM__CLONES_V4 DYNEM__O3_CONTRACT_OFF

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
 * of one row, and its depth (rz, lz); none: −1 on the right, INT32_MAX on the left, so that
 * the distance ri − x or x − li is negative then (as floats: exact). Scalar (each pixel
 * depends on the last), with selects: where the sources are is noise to a branch
 * predictor. Integers out: a conversion to float here put its register's last value on
 * the chain from pixel to pixel; the loops that read them convert 8–16 at once. */
static void row_sources(int W, const uint8_t* flags, const float* z, int32_t* ri, float* rz, int32_t* li, float* lz)
{
    int32_t r = -1, l = INT32_MAX;
    float zr = 0, zl = 0;
    for (int x = W - 1; x >= 0; --x) {
        ri[x] = r, rz[x] = zr;
        const bool src = source_bit(flags[x]);
        r = src ? x : r, zr = src ? z[x] : zr;
    }
    for (int x = 0; x < W; ++x) {
        li[x] = l, lz[x] = zl;
        const bool src = source_bit(flags[x]);
        l = src ? x : l, zl = src ? z[x] : zl;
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
                         const int32_t* restrict hri, const float* restrict hrz, const int32_t* restrict hli,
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
        const float xf = (float)x, hrd = (float)hri[x] - xf, hld = xf - (float)hli[x];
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
        /* a byte select as masks: clang 14's cost model refuses the loop with the select */
        const uint8_t keep = (uint8_t)(take - 1); /* 0 where filled, all ones elsewhere */
        flags[x] = (uint8_t)((flags[x] & keep) | (DYNEM__PX_FILLED & ~keep));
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
    int32_t *hri = (int32_t*)(lines + 6 * slots), *hli = hri + 2 * W; /* (scratch floats, int32 of the same size) */
    float *hrz = lines + 6 * slots + W, *hlz = hrz + 2 * W, *srcm = hlz + W, *holem = srcm + W;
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

/* ---------------------------------------------------------------- walks
 * With few holes each hole walks the 8 directions to its nearest source: s steps, x_n =
 * s · step, w_n = 1 − s·step/w, the sums in direction order. A walk through a wide hole is
 * as long as the hole is wide (a hole costs the cube of the scale), so walks are plain only
 * up to WALK_BUDGET steps, which dropouts and small holes stay within: those holes are
 * filled at once. The holes with a longer walk are left over (marked LEFT_OVER in their
 * flags) and get their step count per direction (memo) in two passes over them: in reverse
 * row order for the directions whose next pixel comes later (0, 2, 4, 7), in row order for
 * the others; a walk that meets a hole left over (counted already in that pass) adds its
 * count and stops, and walks through the other pixels (within a budget's steps of them, for
 * the holes filled already). The same nearest source, the same s, hence the same bits as
 * the plain walks; then they are filled (the weights from a table per step length, the same
 * division). Memo: int16 per hole and direction (0: no source, the border first; s ≤ 4096). */
#define NO_SOURCE 0
#define WALK_BUDGET 16
#define LEFT_OVER 128 /* a flag bit of no DYNEM__PX_*, during walk_fill only */
_Static_assert(!(LEFT_OVER & (DYNEM__PX_DEPTH | DYNEM__PX_COLOUR | DYNEM__PX_EXPOSED | DYNEM__PX_FLAT |
                              DYNEM__PX_RELIABLE | DYNEM__PX_FILLED)),
               "LEFT_OVER is a free flag bit");

typedef struct walk_ctx {
    const uint8_t* flags;
    const float* z;
    int W, H;
    const float *w_straight, *w_diagonal; /* [s]: 1 − s·step/W */
    int16_t* memo;                        /* 8 per pixel, at holes */
} walk_ctx;

/* Steps from hole (x, y) to its nearest source along direction d, through pixels that are
 * not sources; the first hole left over met ends the walk with its count (memo). */
static inline __attribute__((always_inline)) int walk_steps(const walk_ctx* c, int x, int y, int d)
{
    const int W = c->W, H = c->H, dx = dirs[d][0], dy = dirs[d][1];
    int qx = x + dx, qy = y + dy;
    for (int s = 1; qx >= 0 && qy >= 0 && qx < W && qy < H; ++s, qx += dx, qy += dy) {
        const size_t q = (size_t)qy * W + qx;
        const uint8_t f = c->flags[q];
        if (is_source(f)) return s;
        if (f & LEFT_OVER) {
            const int m = c->memo[8 * q + d];
            return m == NO_SOURCE ? NO_SOURCE : s + m;
        }
    }
    return NO_SOURCE;
}

/* hole i = (x, y)'s sums from its 8 step counts, in direction order (as the scalar walks
 * added them), and the fill */
static inline __attribute__((always_inline)) bool walk_take(const walk_ctx* c, const int s[8], size_t i, float* z,
                                                            uint8_t* flags, float* fill_num, float* fill_den)
{
    const int W = c->W;
    float num = 0, den = 0;
#pragma GCC unroll 8
    for (int d = 0; d < 8; ++d) {
        if (s[d] == NO_SOURCE) continue;
        const float w = ((dirs[d][0] && dirs[d][1]) ? c->w_diagonal : c->w_straight)[s[d]];
        if (w > 0) num += w * c->z[i + (ptrdiff_t)s[d] * (dirs[d][1] * W + dirs[d][0])], den += w;
    }
    fill_num[i] = num, fill_den[i] = den;
    if (!(den > 0)) return false;
    z[i] = num / den; /* walks see only sources (never a filled pixel): the depth at once */
    flags[i] = DYNEM__PX_FILLED;
    return true;
}

/* the step counts of the holes left over (left[0..count), in row order) in directions
 * dir[0..3] into the memo, visited so that the pixel one step along each comes first: in
 * row order, or (reverse) in reverse row order */
static void walk_memo(const walk_ctx* c, const int32_t* left, uint32_t count, const int dir[4], bool reverse)
{
    for (uint32_t k = 0; k < count; ++k) {
        const int i = left[reverse ? count - 1 - k : k], x = i % c->W, y = i / c->W;
        int16_t* m = c->memo + 8 * (size_t)i;
#pragma GCC unroll 4
        for (int e = 0; e < 4; ++e) m[dir[e]] = (int16_t)walk_steps(c, x, y, dir[e]);
    }
}

/* The plain walks of hole i, as they were before the memo: false when one would go past
 * WALK_BUDGET steps. */
static inline bool walk_plain(dynem__rgbd* im, size_t i)
{
    const int W = im->width, H = im->height, x = (int)(i % W), y = (int)(i / W);
    float num = 0, den = 0;
    for (int d = 0; d < 8; ++d) {
        int dx = dirs[d][0], dy = dirs[d][1];
        float step = (dx && dy) ? DIAGONAL_STEP : 1.f;
        int qx = x + dx, qy = y + dy;
        for (int s = 1; qx >= 0 && qy >= 0 && qx < W && qy < H; ++s, qx += dx, qy += dy) {
            if (s > WALK_BUDGET) return false;
            size_t q = (size_t)qy * W + qx;
            if (is_source(im->flags[q])) {
                float w = 1 - s * step / W;
                if (w > 0) num += w * im->z[q], den += w;
                break;
            }
        }
    }
    im->fill_num[i] = num, im->fill_den[i] = den;
    return true;
}

static inline bool take_fill(dynem__rgbd* im, size_t i)
{
    if (!(im->fill_den[i] > 0)) return false;
    im->z[i] = im->fill_num[i] / im->fill_den[i];
    im->flags[i] = DYNEM__PX_FILLED;
    return true;
}

/* Scratch: the memo in pairs (16 of its 24 bytes a pixel), the weight tables in run_dist,
 * the list of the holes left over in run_depth (fewer than the holes, < n / 16). */
static uint32_t walk_fill(dynem__rgbd* im)
{
    const int W = im->width, H = im->height;
    const size_t n = (size_t)W * H;
    int32_t* left = (int32_t*)im->run_depth;
    uint32_t filled = 0, left_count = 0;
    for (size_t i = 0; i < n; ++i)
        if (!(im->flags[i] & DYNEM__PX_DEPTH)) {
            if (walk_plain(im, i)) filled += take_fill(im, i);
            else left[left_count++] = (int32_t)i, im->flags[i] |= LEFT_OVER;
        }
    if (!left_count) return filled;
    const int len = (W > H ? W : H) + 1;
    float* w_straight = im->run_dist; /* 2 len ≤ W H floats for W, H ≥ 3 */
    for (int s = 0; s < len; ++s) w_straight[s] = 1 - s * 1.f / W, w_straight[len + s] = 1 - s * DIAGONAL_STEP / W;
    const walk_ctx c = {im->flags, im->z, W, H, w_straight, w_straight + len, (int16_t*)im->pairs};
    static const int later[4] = {0, 2, 4, 7}, earlier[4] = {1, 3, 5, 6};
    walk_memo(&c, left, left_count, later, true);
    walk_memo(&c, left, left_count, earlier, false);
    for (uint32_t k = 0; k < left_count; ++k) {
        const int16_t* m = c.memo + 8 * (size_t)left[k];
        const int s[8] = {m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7]};
        if (!walk_take(&c, s, (size_t)left[k], im->z, im->flags, im->fill_num, im->fill_den))
            im->flags[left[k]] &= (uint8_t)~LEFT_OVER; /* no source: as it was */
        else filled++;
    }
    return filled;
}

DYNEM__VECTOR_LOOP
static size_t count_holes(const uint8_t* restrict flags, size_t n)
{
    size_t holes = 0;
    for (size_t i = 0; i < n; ++i) holes += !(flags[i] & DYNEM__PX_DEPTH);
    return holes;
}

uint32_t dynem__fill_holes(dynem__rgbd* im)
{
    size_t n = (size_t)im->width * im->height, holes = count_holes(im->flags, n);
    if (holes == 0) return 0;
    if (holes * 16 < n) return walk_fill(im);
    return sweep_fill(im);
}
