/* envmap.c — stage 6 (paper §6.1): the equirect RGB-D environment map and its update.
 *
 * Mapping (docs/ARCHITECTURE.md): direction d from the origin, θ = acos(y) from +Y,
 * φ = atan2(x, z) wrapped to [0, 2π); texel (u, v) = (⌊φ W / 2π⌋, ⌊θ H / π⌋), u wraps
 * at the seam (φ = 0 = +Z), v clamps at the poles. Depth = range from the origin.
 *
 * Which pixels are written: those linked to all four grid neighbours, i.e. inside one
 * surface: each neighbour has an EM location, the sensor depths agree (3 % + 1 cm) and
 * both or neither clip (a channel above exposure_high). A pixel on a depth edge or on
 * the border of a clipped region samples a colour that may belong to the other side
 * (the colour pixel is up to half a pixel off, and a clipped light is 4–5× brighter than
 * its surround), and its direction from the origin is the least certain; the pixels
 * around it still cover the texels near the edge in other frames.
 *
 * Gaps: a depth pixel spans ~1.6 texels on a wall 2 m away, so one frame's pixels leave
 * one-texel gaps between their texels; a farther surface seen from the device through
 * such a gap (the wall over a panel's top edge, hidden from the origin) would land there
 * and stay. When a written pixel's linked right (lower) neighbour lands exactly two
 * texels to the right (below), the texel between gets their mean, through the same rules.
 *
 * Triangles (DYNEM_EM_SPLAT_TRIANGLES): the RGB-D image as a surface. Each 2×2 block of
 * pixels is split along its a+1 — a+w diagonal into two triangles; a triangle whose three
 * corners are linked (and none on a clip border: clipped next to unclipped, where the
 * colour is half a colour pixel from either side) is drawn at its corners' EM (u, v),
 * and every texel centre inside takes the barycentric blend of their colour and range,
 * through the same rules. No gaps are left on a surface, and nothing is drawn across a
 * depth edge. A pixel on the near side of a depth step draws with the colour of its
 * neighbour across from the step (colour_from_inside). Blocks are tested and blended 8 at
 * a time with vector extensions, over a window the size of the group's largest box of
 * texel centres (up to WINDOW_MAX; the row's last 1–7 blocks on padded copies); what is
 * larger (next to the poles; at most SLOW_MAX_TEXELS, else the corners alone) and what
 * crosses the seam take a scalar path, triangle by triangle.
 *
 * Triangles against points (colour error, wrong surface, coverage, time): measured in
 * docs/ACQUISITION.md; the error left with points is geometric (gaps, edges).
 *
 * Rules for a corrected pixel of range r on the ray of unit direction û, device at D,
 * s = (D − o)·û its projection on the ray, stored depth p:
 *  - trusted sphere |D − o| ≤ trusted_radius: replace colour, average depth (no checks);
 *  - backface: s > r, or s > p, means the device sits beyond the surface along the ray
 *    and sees its back (the side the origin does not see): skipped;
 *  - unknown texel: written;
 *  - nearer surface r < p − 3σ(r): it hides the stored one: colour and depth replaced;
 *  - same surface |r − p| ≤ 3σ(r) (σ the depth noise model, so noisy re-observations
 *    still update): colour replaced, depth = (p + r)/2 (the paper's mean; averaging a
 *    nearer surface's depth with the one it hides would leave neither's);
 *  - farther surface: removal only when the device is within removal_distance of the ray
 *    o + t·û (t ≥ 0), i.e. the sensor's frustum really contains the old surface: colour
 *    and depth replaced (the old surface is gone, averaging would keep half of it);
 *  - otherwise skipped. */
#include "acquire_internal.h"
#include "vec8.h"

#include <math.h>
#include <string.h>

#define PI_F 3.14159265358979f

float dynem__atan2(float y, float x) { return dynem__fast_atan2(y, x); }

static inline int32_t texel_of(int width, int height, const float d[3])
{
    float phi = dynem__fast_atan2(d[0], d[2]);
    if (phi < 0) phi += 2 * PI_F;
    float theta = dynem__fast_atan2(sqrtf(d[0] * d[0] + d[2] * d[2]), d[1]);
    int u = (int)(phi * (width / (2 * PI_F)));
    int v = (int)(theta * (height / PI_F));
    if (u >= width) u -= width;
    if (u < 0) u = 0;
    if (v >= height) v = height - 1;
    if (v < 0) v = 0;
    return (int32_t)v * width + u;
}

int32_t dynem__em_texel(int width, int height, const float d[3]) { return texel_of(width, height, d); }

void dynem__em_texel_dir(int width, int height, int32_t texel, float d[3])
{
    int u = texel % width, v = texel / width;
    double phi = 2 * 3.14159265358979323846 * (u + 0.5) / width;
    double theta = 3.14159265358979323846 * (v + 0.5) / height;
    d[0] = (float)(sin(theta) * sin(phi));
    d[1] = (float)cos(theta);
    d[2] = (float)(sin(theta) * cos(phi));
}

void dynem__em_clear(dynem__em* em)
{
    size_t n = (size_t)em->width * em->height;
    memset(em->colour, 0, n * 3 * sizeof(float));
    memset(em->depth, 0, n * sizeof(float));
    memset(em->known, 0, n);
    memset(em->written, 0, (n + 63) / 64 * sizeof(uint64_t));
    em->changed_count = 0;
    em->known_count = 0;
}

/* Branch-free over every pixel (a select keeps the invalid ones harmless) so that the
 * compiler vectorises it: atan2, sqrt and the division for 4–8 pixels at once. In:
 * texel[i] = 1 where the pixel has depth and colour; out: its texel or −1. */
DYNEM__VECTOR_LOOP
static void locate(int n, const float* restrict xyz, const float* restrict depth, const float m[16], const float o[3],
                   int W, int H, float* restrict along, float* restrict range, int32_t* restrict texel,
                   float* restrict uv)
{
    const float Dx = m[12] - o[0], Dy = m[13] - o[1], Dz = m[14] - o[2]; /* the device, from the origin */
    const float m0 = m[0], m1 = m[1], m2 = m[2], m4 = m[4], m5 = m[5], m6 = m[6], m8 = m[8], m9 = m[9], m10 = m[10];
    const float tx = m[12] - o[0], ty = m[13] - o[1], tz = m[14] - o[2];
    const float su = W / (2 * PI_F), sv = H / PI_F;
    for (int i = 0; i < n; ++i) {
        int valid = texel[i];
        /* xyz of other pixels may hold anything (NaN included): select, then compute */
        float x = xyz[i], y = xyz[n + i], z = depth[i];
        x = valid ? x : 0, y = valid ? y : 0, z = valid ? z : 0;
        float dx = m0 * x + m4 * y + m8 * z + tx, dy = m1 * x + m5 * y + m9 * z + ty, dz = m2 * x + m6 * y + m10 * z + tz;
        float r = sqrtf(dx * dx + dy * dy + dz * dz);
        valid &= r >= 1e-3f; /* at the origin: no direction */
        float inv = 1 / (valid ? r : 1.f);
        float ux = dx * inv, uy = dy * inv, uz = dz * inv;
        along[i] = Dx * ux + Dy * uy + Dz * uz;
        range[i] = r;
        float phi = dynem__fast_atan2(ux, uz);
        phi = phi < 0 ? phi + 2 * PI_F : phi;
        float theta = dynem__fast_atan2(sqrtf(ux * ux + uz * uz), uy);
        const float uf = phi * su, vf = theta * sv;
        uv[i] = uf, uv[n + i] = vf;
        int u = (int)uf, v = (int)vf;
        u = u >= W ? u - W : u;
        u = u < 0 ? 0 : u;
        v = v >= H ? H - 1 : (v < 0 ? 0 : v);
        texel[i] = valid ? v * W + u : -1;
    }
}

/* 1 where the pixel has colour and depth (measured or filled), else 0 */
DYNEM__VECTOR_LOOP
static void locate_mask(int n, const uint8_t* restrict flags, int32_t* restrict mask)
{
    for (int i = 0; i < n; ++i) {
        int f = flags[i];
        mask[i] = ((f & DYNEM__PX_COLOUR) != 0) & ((f & (DYNEM__PX_DEPTH | DYNEM__PX_FILLED)) != 0);
    }
}

void dynem__em_locate(dynem__rgbd* im, const dynem__em* em, const dynem__frame_geom* g)
{
    const int n = im->width * im->height;
    locate_mask(n, im->flags, im->texel);
    locate(n, im->xyz, im->z, g->depth_to_world, em->origin, em->width, em->height, im->along, im->range, im->texel,
           im->uv);
}

/* M c, clamped at 0, for every pixel (planar out), and whether a channel clips (above
 * clip before correction), branch-free (vectorised). */
DYNEM__VECTOR_LOOP
static void correct_all(int n, const float* restrict rgb, const float M[16], float clip, float* restrict out,
                        uint8_t* restrict clipped)
{
    const float m0 = M[0], m1 = M[1], m2 = M[2], m4 = M[4], m5 = M[5], m6 = M[6], m8 = M[8], m9 = M[9], m10 = M[10],
                t0 = M[12], t1 = M[13], t2 = M[14];
    for (int i = 0; i < n; ++i) {
        float r = rgb[3 * i], g = rgb[3 * i + 1], b = rgb[3 * i + 2];
        float o0 = m0 * r + m4 * g + m8 * b + t0, o1 = m1 * r + m5 * g + m9 * b + t1, o2 = m2 * r + m6 * g + m10 * b + t2;
        out[i] = o0 > 0 ? o0 : 0, out[n + i] = o1 > 0 ? o1 : 0, out[2 * n + i] = o2 > 0 ? o2 : 0;
        clipped[i] = (uint8_t)((r > clip) | (g > clip) | (b > clip));
    }
}

/* Links (DYNEM__LINK_*) of one row of pixels, branch-free (vectorised): two neighbours
 * lie on one surface when both have EM locations, both or neither clip, and their sensor
 * depths differ by at most 3 % + 1 cm (a plane at 80° incidence changes depth by ~3 % per
 * pixel; the noise at 4 m is 3.4 cm, 0.85 %; a depth edge jumps by many times either). */
#define LINK_RELATIVE 0.03f
#define LINK_ABSOLUTE 0.01f
/* Depths within the link tolerance. */
static inline __attribute__((always_inline)) int within(float za, float zb)
{
    const float m = za < zb ? za : zb;
    return fabsf(za - zb) <= LINK_RELATIVE * m + LINK_ABSOLUTE;
}

/* Row y's links and depth steps; the row below is at +w (the last row passes last_row
 * and gets no down or diagonal links). The last pixel of the row is done apart, so that
 * the loop reads its neighbours contiguously (a select of the index made the compiler
 * gather). Diagonal links and depth steps only for the triangles. */
static inline __attribute__((always_inline)) void link_row_impl(int w, const int32_t* restrict texel,
                                                                const float* restrict z,
                                                                const uint8_t* restrict clipped, bool last_row,
                                                                bool triangles, uint8_t* restrict links)
{
    const int dn = last_row ? 0 : w, has_down = !last_row;
    for (int x = 0; x + 1 < w; ++x) {
        const int va = texel[x] >= 0, vb = texel[x + 1] >= 0, vd = texel[x + dn] >= 0;
        const float za = z[x], zb = z[x + 1], zd = z[x + dn];
        const int wr = within(za, zb), wd = within(za, zd);
        const int lr = va & vb & (clipped[x] == clipped[x + 1]) & wr;
        const int ld = has_down & va & vd & (clipped[x] == clipped[x + dn]) & wd;
        const int lx = has_down & triangles & vb & vd & (clipped[x + 1] == clipped[x + dn]) & within(zb, zd);
        const int sr = triangles & va & vb & !wr, sd = triangles & has_down & va & vd & !wd;
        links[x] = (uint8_t)(lr * DYNEM__LINK_RIGHT | ld * DYNEM__LINK_DOWN | lx * DYNEM__LINK_DIAG |
                             (sr & (za < zb)) * DYNEM__STEP_RIGHT_NEAR | (sr & (zb < za)) * DYNEM__STEP_RIGHT_FAR |
                             (sd & (za < zd)) * DYNEM__STEP_DOWN_NEAR | (sd & (zd < za)) * DYNEM__STEP_DOWN_FAR);
    }
    const int x = w - 1; /* no right or diagonal neighbour */
    const int va = texel[x] >= 0, vd = texel[x + dn] >= 0, wd = within(z[x], z[x + dn]);
    const int ld = has_down & va & vd & (clipped[x] == clipped[x + dn]) & wd;
    const int sd = triangles & has_down & va & vd & !wd;
    links[x] = (uint8_t)(ld * DYNEM__LINK_DOWN | (sd & (z[x] < z[x + dn])) * DYNEM__STEP_DOWN_NEAR |
                         (sd & (z[x + dn] < z[x])) * DYNEM__STEP_DOWN_FAR);
}

/* The EM's planes and counters for a run of writes, in locals: stores through the byte
 * planes may alias anything whose address escapes, so through em the compiler reloaded
 * every pointer and kept the counters in memory (a store-to-load chain per texel). */
typedef struct em_cursor {
    float *colour, *depth;
    uint8_t* known;
    uint64_t* written;
    uint32_t* changed;
    uint32_t changed_count, known_count;
} em_cursor;

static inline __attribute__((always_inline)) em_cursor cursor_begin(const dynem__em* em)
{
    return (em_cursor){em->colour, em->depth, em->known, em->written, em->changed, em->changed_count, em->known_count};
}

static inline __attribute__((always_inline)) void cursor_end(dynem__em* em, const em_cursor* c)
{
    em->changed_count = c->changed_count, em->known_count = c->known_count;
}

/* One pixel through the rules at the top of the file. Known ⇔ depth > 0 (ranges are
 * ≥ 1 mm, see locate), which spares the known array a cache line per pixel. */
/* (always inlined: the triangle path's calls would otherwise take it out of the point loop) */
static inline __attribute__((always_inline)) void apply_rules_at(em_cursor* em, float noise_a, float noise_b,
                                                                 bool trusted, float D2, float rem2, int32_t t,
                                                                 float c0, float c1, float c2, float r, float s)
{
    const float p = em->depth[t];
    float depth = r;
    if (trusted) {
        depth = p > 0 ? 0.5f * (p + r) : r;
    } else {
        if (s > r) return;     /* backface of the current observation */
        if (p > 0) {
            if (s > p) return; /* backface of the stored surface */
            const float tol = 3 * (noise_a + noise_b * r * r);
            if (r > p + tol) { /* farther: removal, or nothing */
                /* distance² of the device from the ray o + t·û, t ≥ 0: |D|² − s² (s > 0), else |D|² */
                const float sp = s > 0 ? s : 0;
                if (D2 - sp * sp > rem2) return;
            } else if (r >= p - tol) {
                depth = 0.5f * (p + r); /* the same surface (a nearer one replaces) */
            }
        }
    }
    float* dst = &em->colour[3 * (size_t)t];
    dst[0] = c0, dst[1] = c1, dst[2] = c2; /* scalars, not an array: a stack round trip stalled */
    em->depth[t] = depth;
    if (!(p > 0)) em->known[t] = 1, em->known_count++;
    uint64_t* word = &em->written[t >> 6];
    const uint64_t bit = (uint64_t)1 << (t & 63);
    if (!(*word & bit)) {
        *word |= bit;
        em->changed[em->changed_count++] = (uint32_t)t;
    }
}

static inline __attribute__((always_inline)) void apply_rules(dynem__em* em, const dynem__em_rules* rules,
                                                              bool trusted, float D2, float rem2,
                                                              int32_t t, float c0, float c1, float c2, float r,
                                                              float s)
{
    em_cursor c = cursor_begin(em);
    apply_rules_at(&c, rules->noise_a, rules->noise_b, trusted, D2, rem2, t, c0, c1, c2, r, s);
    cursor_end(em, &c);
}

/* ---------------------------------------------------------------- triangles */

typedef struct update_ctx {
    dynem__em* em;
    const dynem__em_rules* rules;
    bool trusted;
    float D2, rem2;
} update_ctx;

static inline float min3(float a, float b, float c) { float m = a < b ? a : b; return m < c ? m : c; }
static inline float max3(float a, float b, float c) { float m = a > b ? a : b; return m > c ? m : c; }

/* Two clones: the diagonal link (triangles only) costs the point path ~0.05 ms otherwise. */
DYNEM__VECTOR_LOOP
static void link_row(int w, const int32_t* restrict texel, const float* restrict z, const uint8_t* restrict clipped,
                     bool last_row, uint8_t* restrict links)
{
    link_row_impl(w, texel, z, clipped, last_row, false, links);
}

DYNEM__VECTOR_LOOP
static void link_row_diag(int w, const int32_t* restrict texel, const float* restrict z,
                          const uint8_t* restrict clipped, bool last_row, uint8_t* restrict links)
{
    link_row_impl(w, texel, z, clipped, last_row, true, links);
}

#define SLOW_MAX_TEXELS 4096 /* a pixel 1° from a pole spans ~100 texels across at 2000 × 1000 */

/* The slow path: one triangle (pa, pb, pc are pixel indices) of a block the window
 * refused: a box over WINDOW_MAX centres (next to the poles, where φ stretches; grazing
 * surfaces), over 4×4 in a group whose boxes together need more, across the seam, or on
 * the bottom row. Rows are tested 32 centres at a time. */
static void draw_triangle(const update_ctx* x, const dynem__rgbd* im, const float* corrected, int pa, int pb, int pc)
{
    const int W = x->em->width, H = x->em->height;
    const size_t n = (size_t)im->width * im->height;
    float au = im->uv[pa], bu = im->uv[pb], cu = im->uv[pc];
    const float av = im->uv[n + pa], bv = im->uv[n + pb], cv = im->uv[n + pc];
    float umin = min3(au, bu, cu), umax = max3(au, bu, cu);
    if (umax - umin > 0.5f * W) { /* across the seam: unwrap to u ∈ [W/2, 3W/2) */
        au += au < 0.5f * W ? W : 0, bu += bu < 0.5f * W ? W : 0, cu += cu < 0.5f * W ? W : 0;
        umin = min3(au, bu, cu), umax = max3(au, bu, cu);
    }
    const float vmin = min3(av, bv, cv), vmax = max3(av, bv, cv);
    const int x0 = (int)(umin + 0.5f), x1 = (int)(umax + 0.5f) - 1;
    const int y0 = (int)(vmin + 0.5f), y1 = (int)(vmax + 0.5f) - 1;
    if (x1 < x0 || y1 < y0) return;
    const int nx = x1 - x0 + 1, ny = y1 - y0 + 1;
    const float e1u = bu - au, e1v = bv - av, e2u = cu - au, e2v = cv - av;
    const float area = e1u * e2v - e2u * e1v;
    const int corners[3] = {pa, pb, pc};
    if (nx > W / 2 || nx * ny > SLOW_MAX_TEXELS || !(fabsf(area) > 1e-9f)) {
        for (int k = 0; k < 3; ++k) { /* around a pole or degenerate: the corners alone */
            const int i = corners[k];
            const float c[3] = {corrected[i], corrected[n + i], corrected[2 * n + i]};
            apply_rules(x->em, x->rules, x->trusted, x->D2, x->rem2, im->texel[i], c[0], c[1], c[2], im->range[i],
                        im->along[i]);
        }
        return;
    }
    const float inv = 1 / area, kbu = e2v * inv, kbv = -e2u * inv, kcu = -e1v * inv, kcv = e1u * inv;
    const float eps = -1e-5f, px0 = x0 + 0.5f - au, s = (im->along[pa] + im->along[pb] + im->along[pc]) * (1.f / 3);
    const float na = x->rules->noise_a, nb = x->rules->noise_b, D2 = x->D2, rem2 = x->rem2;
    const bool trusted = x->trusted;
    /* the corners' values, loaded once (the EM stores may alias them) */
    const float* C = corrected;
    const float ra = C[pa], rb = C[pb], rc = C[pc], ga = C[n + pa], gb = C[n + pb], gc = C[n + pc];
    const float ba = C[2 * n + pa], bb = C[2 * n + pb], bc = C[2 * n + pc];
    const float da = im->range[pa], db = im->range[pb], dc = im->range[pc];
    em_cursor cur = cursor_begin(x->em);
    for (int j = 0; j < ny; ++j) {
        const int y = y0 + j;
        if (y >= H) break;
        const float py = y + 0.5f - av, wb0 = kbu * px0 + kbv * py, wc0 = kcu * px0 + kcv * py;
        for (int i0 = 0; i0 < nx; i0 += 32) {
            uint32_t inside = 0;
            for (int q = 0; q < 32 && i0 + q < nx; ++q) {
                const float wb = wb0 + kbu * (i0 + q), wc = wc0 + kcu * (i0 + q);
                inside |= (uint32_t)((wb >= eps) & (wc >= eps) & (1 - wb - wc >= eps)) << q;
            }
            while (inside) {
                const int i = i0 + __builtin_ctz(inside), k = x0 + i;
                inside &= inside - 1;
                const float wb = wb0 + kbu * i, wc = wc0 + kcu * i, wa = 1 - wb - wc;
                const float c0 = wa * ra + wb * rb + wc * rc, c1 = wa * ga + wb * gb + wc * gc;
                const float c2 = wa * ba + wb * bb + wc * bc, r = wa * da + wb * db + wc * dc;
                apply_rules_at(&cur, na, nb, trusted, D2, rem2, y * W + (k < W ? k : k - W), c0, c1, c2, r, s);
            }
        }
    }
    cursor_end(x->em, &cur);
}

/* 2×2 blocks, 8 at once (corners a, b = a + 1, c = a + w, d = c + 1; their U/V in A..D):
 * each block's box of texel centres from (x0, y0), which of the window's centres from
 * there lie inside the upper triangle (a, b, c) or the lower one (d, b, c),
 * and their weights, affine in the offset p − b: upper w_a = K0·pu + K1·pv,
 * w_c = K2·pu + K3·pv; lower w_d = K4·pu + K5·pv, w_c = K6·pu + K7·pv (w_b = 1 − the
 * others). Refused ("slow"): a box over WINDOW_MAX centres, the seam, the bottom row.
 * Vector extensions (vec8.h), since the auto-vectoriser gives up on the candidates. */

/* bit j set where lane j is set (lanes all-ones or zero) */
static inline __attribute__((always_inline)) uint32_t lane_bits(const vi8* mask)
{
    const vi8 bit = {1, 2, 4, 8, 16, 32, 64, 128};
    vi8 v = *mask & bit;
#if defined(__clang__)
    v |= __builtin_shufflevector(v, v, 4, 5, 6, 7, 0, 1, 2, 3);
    v |= __builtin_shufflevector(v, v, 2, 3, 0, 1, 6, 7, 4, 5);
    v |= __builtin_shufflevector(v, v, 1, 0, 3, 2, 5, 4, 7, 6);
#else
    v |= __builtin_shuffle(v, (vi8){4, 5, 6, 7, 0, 1, 2, 3});
    v |= __builtin_shuffle(v, (vi8){2, 3, 0, 1, 6, 7, 4, 5});
    v |= __builtin_shuffle(v, (vi8){1, 0, 3, 2, 5, 4, 7, 6});
#endif
    return (uint32_t)v[0];
}

typedef struct block8_in {
    const float *ua, *ub, *uc, *ud, *va, *vb, *vc, *vd;
    const int32_t* tris; /* bit 0: the upper triangle is drawn, bit 1: the lower one */
} block8_in;

/* The geometry of 8 blocks: boxes, refusals, weight coefficients. */
typedef struct block8_geom {
    vi8 x0, y0, nx, ny, slow, up, lo, ok1, ok2;
    vf8 k[8], pu0, pv0;
} block8_geom;

static inline __attribute__((always_inline)) void block8_setup(const block8_in* in_, float W, float H, block8_geom* g)
{
    const vf8 half = {0.5f, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f};
    const vf8 one = half * 2;
    vi8 t;
    vf8 ua, ub, uc, ud, va, vb, vc, vd;
    VLOAD(t, in_->tris);
    VLOAD(ua, in_->ua), VLOAD(ub, in_->ub), VLOAD(uc, in_->uc), VLOAD(ud, in_->ud);
    VLOAD(va, in_->va), VLOAD(vb, in_->vb), VLOAD(vc, in_->vc), VLOAD(vd, in_->vd);
    g->up = -(t & 1), g->lo = -((t >> 1) & 1);
    const vf8 umin = VMIN(VMIN(ua, ub), VMIN(uc, ud)), umax = VMAX(VMAX(ua, ub), VMAX(uc, ud));
    const vf8 vmin = VMIN(VMIN(va, vb), VMIN(vc, vd)), vmax = VMAX(VMAX(va, vb), VMAX(vc, vd));
    g->x0 = __builtin_convertvector(umin + half, vi8), g->nx = __builtin_convertvector(umax + half, vi8) - g->x0;
    g->y0 = __builtin_convertvector(vmin + half, vi8), g->ny = __builtin_convertvector(vmax + half, vi8) - g->y0;
    /* boxes over WINDOW_MAX centres: refused (unsigned: a garbage lane's negative size is big too) */
    const vu8 nxu = (vu8)g->nx, nyu = (vu8)g->ny, cap = nxu * 0 + WINDOW_MAX;
    g->slow = ((umax - umin > half * W) | (vi8)(nxu > cap) | (vi8)(nyu > cap) | (vi8)(nxu * nyu > cap) |
               (__builtin_convertvector(g->y0 + g->ny, vf8) > half * 2 * H)) & (g->up | g->lo);
    const vf8 eu = ua - ub, ev = va - vb, fu = uc - ub, fv = vc - vb, gu = ud - ub, gv = vd - vb;
    const vf8 det1 = eu * fv - fu * ev, det2 = gu * fv - fu * gv;
    const vi8 absmask = {0x7fffffff, 0x7fffffff, 0x7fffffff, 0x7fffffff,
                         0x7fffffff, 0x7fffffff, 0x7fffffff, 0x7fffffff};
    g->ok1 = g->up & ((vf8)((vi8)det1 & absmask) > 1e-9f), g->ok2 = g->lo & ((vf8)((vi8)det2 & absmask) > 1e-9f);
    const vf8 inv1 = one / VSEL(g->ok1, det1, one), inv2 = one / VSEL(g->ok2, det2, one);
    g->k[0] = fv * inv1, g->k[1] = -fu * inv1, g->k[2] = -ev * inv1, g->k[3] = eu * inv1;
    g->k[4] = fv * inv2, g->k[5] = -fu * inv2, g->k[6] = -gv * inv2, g->k[7] = gu * inv2;
    g->pu0 = __builtin_convertvector(g->x0, vf8) + half - ub, g->pv0 = __builtin_convertvector(g->y0, vf8) + half - vb;
}

/* candidate (i, j) of the window: inside the upper (in1) or the lower (in2) triangle, and
 * the weights of the corner opposite the diagonal (wp) and of c (wc) */
static inline __attribute__((always_inline)) void block8_candidate(const block8_geom* g, int i, int j, vi8* in1,
                                                                   vi8* in2, vf8* wp, vf8* wc)
{
    const vf8 eps = g->pu0 * 0 - 1e-5f, one = g->pu0 * 0 + 1;
    const vf8 pu = g->pu0 + (float)i, pv = g->pv0 + (float)j;
    const vf8 a1 = g->k[0] * pu + g->k[1] * pv, g1 = g->k[2] * pu + g->k[3] * pv;
    const vf8 a2 = g->k[4] * pu + g->k[5] * pv, g2 = g->k[6] * pu + g->k[7] * pv;
    const vi8 box = (g->nx > i) & (g->ny > j);
    *in1 = box & g->ok1 & (a1 >= eps) & (g1 >= eps) & (one - a1 - g1 >= eps);
    *in2 = box & g->ok2 & ~*in1 & (a2 >= eps) & (g2 >= eps) & (one - a2 - g2 >= eps);
    *wp = VSEL(*in2, a2, a1), *wc = VSEL(*in2, g2, g1);
}

/* 8 blocks through one window of candidate texel centres, with the blended colour and
 * range of every candidate some box reaches (vectors: the blend was the scalar loop's
 * main cost). Corner a of block j is planes[ch][a0 + j], c is w further; planes 0..3: the
 * corrected r, g, b and the range. The window is the group's largest box, mx × my (a
 * pixel spans ~1.6 texels: most are 2×2 or 3×2), up to WINDOW_MAX centres: near the poles
 * φ stretches (at θ = 30° a pixel spans twice as many texels across as down) and boxes
 * grow to 6×2 or 8×3, which then cost only their groups instead of two scalar triangles
 * each. A group whose boxes together would need more (a 16×1 beside a 2×8) refuses those
 * over 4×4. Each lane gathers its block's candidates in a 32-bit mask (one AND and OR a
 * candidate; reducing the lanes to bits for every candidate cost more than the blend). */
_Static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "block8_blend.inside: lane j's mask in bytes 4j..4j+3");
typedef struct block8_blend {
    int32_t base[8];    /* block j's first candidate's texel: y0 W + x0 */
    int32_t offset[WINDOW_MAX]; /* candidate k's texel from there */
    uint64_t inside[4]; /* bit 32(j mod 2) + k of word j / 2: candidate k of block j */
    uint32_t slow;      /* bit j: block j refused (a box too big, the seam, the bottom row) */
    float value[WINDOW_MAX][4][8]; /* candidate, channel (r, g, b, range), block */
} block8_blend;

/* the window of the drawn blocks: their largest box */
static inline __attribute__((always_inline)) void window_of(const block8_geom* g, const vi8* drawn, int* mx, int* my)
{
    const vi8 nxd = g->nx & *drawn, nyd = g->ny & *drawn;
    int32_t nx[8], ny[8];
    memcpy(nx, &nxd, sizeof nx), memcpy(ny, &nyd, sizeof ny);
    *mx = 0, *my = 0;
    for (int j = 0; j < 8; ++j) *mx = nx[j] > *mx ? nx[j] : *mx, *my = ny[j] > *my ? ny[j] : *my;
}

DYNEM__VECTOR_LOOP
static void block8_blend_window(const block8_in* in_, const float* const planes[4], size_t a0, int w, int W, int H,
                                block8_blend* out)
{
    block8_geom g;
    block8_setup(in_, (float)W, (float)H, &g);
    vf8 A[4], B[4], C[4], D[4];
    for (int ch = 0; ch < 4; ++ch) {
        const float* P = planes[ch] + a0;
        VLOAD(A[ch], P), VLOAD(B[ch], P + 1), VLOAD(C[ch], P + w), VLOAD(D[ch], P + w + 1);
    }
    vi8 drawn = (g.up | g.lo) & ~g.slow;
    int mx, my;
    window_of(&g, &drawn, &mx, &my);
    if (mx * my > WINDOW_MAX) { /* rare: boxes of different shapes */
        g.slow |= ((g.nx > WINDOW_FALLBACK) | (g.ny > WINDOW_FALLBACK)) & drawn;
        drawn &= ~g.slow;
        window_of(&g, &drawn, &mx, &my);
    }
    vu8 cand = (vu8)drawn & 0;
    for (int jy = 0, k = 0; jy < my; ++jy)
        for (int ix = 0; ix < mx; ++ix, ++k) {
            vi8 in1, in2;
            vf8 wp, wc;
            block8_candidate(&g, ix, jy, &in1, &in2, &wp, &wc);
            cand |= (vu8)(in1 | in2) & (vu8)drawn & (1u << k);
            const vf8 wb = (wp * 0 + 1) - wp - wc;
            for (int ch = 0; ch < 4; ++ch) {
                const vf8 v = VSEL(in2, D[ch], A[ch]) * wp + B[ch] * wb + C[ch] * wc;
                memcpy(out->value[k][ch], &v, sizeof v);
            }
            out->offset[k] = jy * W + ix;
        }
    const vi8 base = g.y0 * W + g.x0;
    memcpy(out->inside, &cand, sizeof cand);
    memcpy(out->base, &base, sizeof base);
    out->slow = lane_bits(&g.slow);
}

/* which of each block's triangles are linked all round (bit 0 upper, bit 1 lower),
 * branch-free (vectorised) */
DYNEM__VECTOR_LOOP
static void block_triangles(int m, const uint8_t* restrict L0, const uint8_t* restrict L1, int32_t* restrict tris)
{
    for (int q = 0; q < m; ++q)
        tris[q] = ((L0[q] & 7) == 7) | (((L0[q] >> 2) & (L0[q + 1] >> 1) & L1[q] & 1) << 1); /* DIAG, DOWN, RIGHT */
}

/* The texels of `cnt` blocks (corner a of block j: pixel a0 + j; tris their triangles)
 * through the rules, in one loop over the group's texels, not one per block: its exit is
 * the only branch that depends on how many texels a block has. The refused take the
 * scalar path. */
static inline __attribute__((always_inline)) void apply_group(const update_ctx* x, const dynem__rgbd* im,
                                                              const float* corrected, const block8_blend* bl,
                                                              const int32_t* tris, int a0, int cnt)
{
    const int w = im->width;
    const float* s = im->along + a0 + 1;
    const float na = x->rules->noise_a, nb = x->rules->noise_b, D2 = x->D2, rem2 = x->rem2;
    const bool trusted = x->trusted;
    em_cursor c = cursor_begin(x->em);
    for (int word = 0; word < 4; ++word)
        for (uint64_t bits = bl->inside[word]; bits; bits &= bits - 1) {
            const int b = __builtin_ctzll(bits), j = 2 * word + (b >> 5), k = b & 31;
            const float* v = &bl->value[k][0][j];
            apply_rules_at(&c, na, nb, trusted, D2, rem2, bl->base[j] + bl->offset[k], v[0], v[8], v[16], v[24], s[j]);
        }
    cursor_end(x->em, &c);
    for (uint32_t bits = bl->slow & ((1u << cnt) - 1); bits; bits &= bits - 1) {
        const int j = __builtin_ctz(bits), a = a0 + j;
        if (tris[j] & 1) draw_triangle(x, im, corrected, a, a + 1, a + w);
        if (tris[j] & 2) draw_triangle(x, im, corrected, a + 1, a + w + 1, a + w);
    }
}

/* Scratch: 1 int per block of a row. */
__attribute__((noinline)) static void draw_blocks(const update_ctx* x, const dynem__rgbd* im, const float* corrected,
                                                  int32_t* scratch)
{
    const int w = im->width, h = im->height, m = w - 1, W = x->em->width, H = x->em->height;
    const size_t n = (size_t)w * h;
    int32_t* tris = scratch;
    const float* planes[4] = {corrected, corrected + n, corrected + 2 * n, im->range};
    block8_blend bl;
    for (int y = 0; y + 1 < h; ++y) {
        const size_t r0 = (size_t)y * w, r1 = r0 + w;
        block_triangles(m, im->links + r0, im->links + r1, tris);
        const float *U0 = im->uv + r0, *V0 = im->uv + n + r0, *U1 = im->uv + r1, *V1 = im->uv + n + r1;
        int q8 = 0;
        for (; q8 + 8 <= m; q8 += 8) {
            const block8_in in = {U0 + q8, U0 + q8 + 1, U1 + q8, U1 + q8 + 1,
                                  V0 + q8, V0 + q8 + 1, V1 + q8, V1 + q8 + 1, tris + q8};
            block8_blend_window(&in, planes, r0 + q8, w, W, H, &bl);
            apply_group(x, im, corrected, &bl, tris + q8, (int)r0 + q8, 8);
        }
        if (q8 == m) continue;
        /* the last 1–7 blocks: the same on copies padded past the row's end (2 rows of 9) */
        const int rest = m - q8;
        float pu[18], pv[18], pp[4][18];
        int32_t ptris[8] = {0};
        for (int row = 0; row < 2; ++row)
            for (int j = 0; j < 9; ++j) {
                const size_t i = (row ? r1 : r0) + (size_t)q8 + (size_t)(j <= rest ? j : rest); /* ≤ the row's end */
                pu[9 * row + j] = im->uv[i], pv[9 * row + j] = im->uv[n + i];
                for (int ch = 0; ch < 4; ++ch) pp[ch][9 * row + j] = planes[ch][i];
            }
        memcpy(ptris, tris + q8, (size_t)rest * sizeof *ptris);
        const block8_in in = {pu, pu + 1, pu + 9, pu + 10, pv, pv + 1, pv + 9, pv + 10, ptris};
        const float* const pplanes[4] = {pp[0], pp[1], pp[2], pp[3]};
        block8_blend_window(&in, pplanes, 0, 9, W, H, &bl);
        apply_group(x, im, corrected, &bl, ptris, (int)r0 + q8, rest);
    }
}

/* Whether any of the bytes i0..i0+7 (those below n) has a bit of mask (repeated in every
 * byte): rare flags are skipped 8 at a time. */
static inline bool any_of_8(const uint8_t* bytes, int i0, int n, uint64_t mask)
{
    uint64_t word = 0;
    if (n - i0 >= 8) memcpy(&word, bytes + i0, 8); /* (a copy of a variable length is a call) */
    else memcpy(&word, bytes + i0, (size_t)(n - i0));
    return (word & mask) != 0;
}

/* Drops every link of a pixel on a clip border (clipped next to unclipped, or the
 * reverse): the colour there is half a colour pixel from either side. Clipped pixels are
 * few (the light). */
static inline void drop_links(uint8_t* links, int w, int i)
{
    links[i] &= (uint8_t)~(DYNEM__LINK_RIGHT | DYNEM__LINK_DOWN | DYNEM__LINK_DIAG); /* the steps stay */
    if (i % w > 0) links[i - 1] &= (uint8_t)~(DYNEM__LINK_RIGHT | DYNEM__LINK_DIAG);
    if (i >= w) links[i - w] &= (uint8_t)~(DYNEM__LINK_DOWN | DYNEM__LINK_DIAG);
}

__attribute__((noinline)) static void erode_clip_borders(dynem__rgbd* im, const uint8_t* clipped)
{
    const int w = im->width, h = im->height;
    for (int y = 0; y < h; ++y) { /* by rows: x and y without a division per clipped pixel */
        const int r = y * w;
        for (int x0 = 0; x0 < w; x0 += 8) {
            if (!any_of_8(clipped, r + x0, r + w, ~(uint64_t)0)) continue;
            for (int x = x0; x < x0 + 8 && x < w; ++x) {
                const int i = r + x;
                if (!clipped[i]) continue;
                const int nb[4] = {x > 0 ? i - 1 : -1, x + 1 < w ? i + 1 : -1, y > 0 ? i - w : -1, y + 1 < h ? i + w : -1};
                for (int k = 0; k < 4; ++k)
                    if (nb[k] >= 0 && !clipped[nb[k]]) drop_links(im->links, w, i), drop_links(im->links, w, nb[k]);
            }
        }
    }
}

/* pixel j = (x, ·) on the near side of a depth step (recorded in its own byte, or in its
 * left / upper neighbour's) */
static inline bool near_side(const uint8_t* L, int w, int j, int x)
{
    return (L[j] & (DYNEM__STEP_RIGHT_NEAR | DYNEM__STEP_DOWN_NEAR)) || (x > 0 && (L[j - 1] & DYNEM__STEP_RIGHT_FAR)) ||
           (j >= w && (L[j - w] & DYNEM__STEP_DOWN_FAR));
}

/* pixel i on the near side of a step: the colour of the pixel `from` (column xf) across
 * from the step, when linked to i (`linked`: the link bit of the pair's left / upper
 * pixel) and on no near side itself */
static inline void take_inside_colour(const dynem__rgbd* im, float* corrected, int i, int from, int xf, bool linked)
{
    const size_t n = (size_t)im->width * im->height;
    if (!linked || near_side(im->links, im->width, from, xf)) return;
    corrected[i] = corrected[from], corrected[n + i] = corrected[n + from], corrected[2 * n + i] = corrected[2 * n + from];
}

/* Triangles: a pixel on the near side of a depth step takes the (corrected) colour of
 * its neighbour on the other side from the step, when that one lies on the same surface
 * and is on no step itself: its own sample may show the background (docs/ACQUISITION.md,
 * "EM splatting"). With steps on two sides, the last in scan order wins. */
__attribute__((noinline)) static void colour_from_inside(const dynem__rgbd* im, float* corrected)
{
    const int w = im->width, h = im->height;
    const uint8_t* L = im->links;
    const uint64_t steps = 0x0101010101010101ull * (DYNEM__STEP_RIGHT_NEAR | DYNEM__STEP_RIGHT_FAR |
                                                    DYNEM__STEP_DOWN_NEAR | DYNEM__STEP_DOWN_FAR);
    for (int y = 0; y < h; ++y) { /* by rows: x and y without a division per step */
        const int r = y * w;
        for (int x0 = 0; x0 < w; x0 += 8) {
            if (!any_of_8(L, r + x0, r + w, steps)) continue; /* steps are rare */
            for (int x = x0; x < x0 + 8 && x < w; ++x) {
                const int i = r + x, l = L[i];
                if (!l) continue;
                /* the near pixel of each step at i, and the one across from the step */
                if (l & DYNEM__STEP_RIGHT_NEAR)
                    take_inside_colour(im, corrected, i, i - 1, x - 1, x > 0 && (L[i - 1] & DYNEM__LINK_RIGHT));
                if (l & DYNEM__STEP_RIGHT_FAR)
                    take_inside_colour(im, corrected, i + 1, i + 2, x + 2, x + 2 < w && (L[i + 1] & DYNEM__LINK_RIGHT));
                if (l & DYNEM__STEP_DOWN_NEAR)
                    take_inside_colour(im, corrected, i, i - w, x, y > 0 && (L[i - w] & DYNEM__LINK_DOWN));
                if (l & DYNEM__STEP_DOWN_FAR)
                    take_inside_colour(im, corrected, i + w, i + 2 * w, x, y + 2 < h && (L[i + w] & DYNEM__LINK_DOWN));
            }
        }
    }
}

void dynem__em_forget_changes(dynem__em* em)
{
    const size_t words = ((size_t)em->width * em->height + 63) / 64;
    if (em->changed_count > words / 4) { /* many: one sweep is cheaper than scattered stores */
        memset(em->written, 0, words * sizeof(uint64_t));
    } else {
        for (uint32_t k = 0; k < em->changed_count; ++k) em->written[em->changed[k] >> 6] = 0;
    }
    em->changed_count = 0;
}

uint32_t dynem__em_update(dynem__em* em, dynem__rgbd* im, const float M[16], const dynem__frame_geom* g,
                          const dynem__em_rules* rules)
{
    dynem__em_forget_changes(em);
    const float D[3] = {g->device[0] - em->origin[0], g->device[1] - em->origin[1], g->device[2] - em->origin[2]};
    const float D2 = D[0] * D[0] + D[1] * D[1] + D[2] * D[2];
    const bool trusted = sqrtf(D2) <= rules->trusted_radius;
    const float rem2 = rules->removal_distance * rules->removal_distance;
    const int w = im->width, h = im->height;
    const size_t n = (size_t)w * h;
    /* scratch: frame.c's colour-camera planes and z-buffer, no longer needed */
    float* corrected = im->cam;
    uint8_t* clipped = (uint8_t*)im->occ;
    correct_all((int)n, im->rgb, M, rules->clip, corrected, clipped);
    for (int y = 0; y < h; ++y)
        (rules->triangles ? link_row_diag : link_row)(w, im->texel + (size_t)y * w, im->z + (size_t)y * w,
                                                       clipped + (size_t)y * w, y + 1 == h, im->links + (size_t)y * w);
    if (rules->triangles) {
        erode_clip_borders(im, clipped);
        colour_from_inside(im, corrected);
        const update_ctx x = {em, rules, trusted, D2, rem2};
        draw_blocks(&x, im, corrected, (int32_t*)im->pairs); /* scratch: the pairs are consumed */
        return em->changed_count;
    }
    const int all = DYNEM__LINK_RIGHT | DYNEM__LINK_DOWN;
    for (int y = 1; y + 1 < h; ++y) {
        const uint8_t* L = im->links + (size_t)y * w;
        for (int x = 1; x + 1 < w; ++x) {
            const int i = y * w + x;
            if (i + 16 < (int)n) { /* scattered texels, an EM far bigger than the caches: fetch ahead */
                int32_t ta = im->texel[i + 16];
                if (ta >= 0) __builtin_prefetch(&em->colour[3 * (size_t)ta], 1), __builtin_prefetch(&em->depth[ta], 1);
            }
            if ((L[x] & all) != all || !(L[x - 1] & DYNEM__LINK_RIGHT) || !(L[x - w] & DYNEM__LINK_DOWN)) continue;
            const float c[3] = {corrected[i], corrected[n + i], corrected[2 * n + i]};
            const int32_t t = im->texel[i];
            apply_rules(em, rules, trusted, D2, rem2, t, c[0], c[1], c[2], im->range[i], im->along[i]);
            /* a one-texel gap to the linked right / lower neighbour's texel: their mean */
            const int j[2] = {i + 1, i + w};
            const int32_t step[2] = {1, em->width};
            for (int k = 0; k < 2; ++k) {
                const int q = j[k];
                if (im->texel[q] - t != 2 * step[k]) continue;
                const float m[3] = {0.5f * (c[0] + corrected[q]), 0.5f * (c[1] + corrected[n + q]),
                                    0.5f * (c[2] + corrected[2 * n + q])};
                apply_rules(em, rules, trusted, D2, rem2, t + step[k], m[0], m[1], m[2], 0.5f * (im->range[i] + im->range[q]),
                            0.5f * (im->along[i] + im->along[q]));
            }
        }
    }
    return em->changed_count;
}
