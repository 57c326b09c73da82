/* translate.c — EM translation (paper §6.2): the RGB-D EM seen from a new origin, by depth
 * reprojection or by Gardner et al. 2017's operator, and the EM comparison of paper §8.
 *
 * Mapping: envmap.c's (docs/ARCHITECTURE.md): texel (u, v) has its centre at
 * φ = 2π(u + ½)/W, θ = π(v + ½)/H, direction (sin θ sin φ, cos θ, sin θ cos φ); a direction
 * lands on (⌊φW/2π⌋, ⌊θH/π⌋) with the same atan2 as the acquirer, u wrapping at the seam,
 * v clamped at the poles.
 *
 * Reprojection, in two passes over row bands (one band per thread):
 *  1. project: each known texel's world point o + depth·d seen from the new origin:
 *     continuous target coordinates (u', v') = (φ'W/2π, θ'H/π) and range r', and per
 *     source row the range of v' (which target rows it reaches) and which of its spans of
 *     SPAN texels hold a known texel (pass 2 skips the others); the bad-input checks of
 *     the depth ride along (nothing is written to the output before they pass).
 *  2. draw, source row by source row, what lands in the band's target rows:
 *   - triangles: the EM's texel centres are a mesh as the acquisition's RGB-D image is
 *     (envmap.c, DYNEM_EM_SPLAT_TRIANGLES): each 2×2 block of texels (u wrapping) is split
 *     along its (u+1, v)–(u, v+1) diagonal; a triangle whose three corners are known and
 *     pairwise linked — source ranges within the link tolerance (LINK_SLOPE below, envmap.c's
 *     rule in angular terms), so no triangle bridges a depth edge and the background a
 *     translation uncovers stays unknown (data loss, not a smear) — is drawn at its corners'
 *     (u', v'): every target texel centre inside takes the barycentric blend of colour and
 *     range, nearest wins. Blocks go 8 at a time through a vector kernel (envmap.c's
 *     draw_blocks: one window of candidate centres for the group, tests and blends in
 *     vectors, the writes scalar); the row's last blocks, the one across the seam and the
 *     boxes over WINDOW_MAX centres go one by one. A triangle over the seam is unwrapped;
 *     one that still spans half the map (around a target pole) or more than
 *     MAX_TRIANGLE_TEXELS centres is left to the points.
 *   - points: each moved texel lands on the texel of its new direction and writes it when
 *     that texel is still empty or the point is nearer than the stored range by more than
 *     the link tolerance (a nearer surface; on the same surface the triangle's value,
 *     sampled at the texel centre, is the better one). The points keep what no triangle
 *     reaches: lone texels, surface borders, the caps around the poles. A source row's
 *     points come right after the last triangles that reach the rows they land on, and
 *     each target row is cleared just before its first write and finished after its last
 *     (the schedule, build_schedule): the rows are written while they are in cache.
 * Each thread writes only its band of target rows and visits the source rows whose target
 * rows meet it in the same order as one thread does, so every texel sees the same
 * sequence of candidates (its triangles, then its points) whatever the thread count: the
 * output is bit-identical.
 *
 * Gardner et al. 2017 (docs/TRANSLATE.md): the scene is a sphere of radius R around the
 * original origin; each target direction from the new origin meets it at one point, whose
 * direction from the original origin is looked up in the input EM (known where the
 * nearest texel is; colour bilinear over the known texels among the four around it;
 * range = the distance to the sphere). */
#include "dynem/translate.h"

#include "acquire_internal.h"
#include "vec8.h"

#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#if defined(__SSE__)
#include <xmmintrin.h>
#endif

#define PI_F 3.14159265358979f
#define PI_D 3.14159265358979323846
#define MAX_THREADS 64
#define MAX_ORIGIN 1e6f
/* Neighbouring texels lie on one surface when their ranges differ by at most
 * LINK_SLOPE·δ·r + LINK_ABSOLUTE, δ the texel spacing in radians: a plane seen at angle α
 * from its normal changes range by tan α·δ·r per texel, so the rule links planes up to 85°
 * (tan 85° = 11.4) from any distance, and a depth edge (a panel 1 m before a wall: ≥ 50 %)
 * stays cut. At 2000 × 1000 (δ = π/1000) it is 3.6 % + 1 cm, envmap.c's 3 % + 1 cm for
 * neighbouring depth pixels; a fixed 3 % would cut the floor and the table seen near the
 * horizon into pieces in a coarser EM (at 512 × 256 it links planes up to 67° only). */
#define LINK_SLOPE 11.43f
#define LINK_ABSOLUTE 0.01f
/* A point nearer than the range at the new origin (metres) has no direction. */
#define MIN_RANGE 1e-3f
/* The slow triangles' box limit: envmap.c's SLOW_MAX_TEXELS. */
#define MAX_TRIANGLE_TEXELS 4096


static inline int linked(float rel, float za, float zb)
{
    const float m = za < zb ? za : zb;
    return fabsf(za - zb) <= rel * m + LINK_ABSOLUTE;
}

/* ---------------------------------------------------------------- shared job */

typedef struct job {
    const dynem_translate_desc* d;
    const dynem_em_view* em;
    dynem_em_buffers* out;
    int W, H;
    float link_rel;      /* LINK_SLOPE × the texel spacing */
    float new_origin[3];
    float t[3];          /* REPROJECT: old origin − new; GARDNER: new origin − old */
    const float *sphi, *cphi, *sth, *cth; /* texel-centre direction tables */
    float *U, *V, *R;    /* pass 1: target coordinates and range (R = 0: not moved) */
    float *vmin, *vmax;  /* pass 1: per source row, the moved texels' v' range */
    uint32_t* bad;       /* pass 1: per source row, known texels with a bad depth */
    uint32_t* known_in;  /* per source row: known texels */
    uint32_t* known_out; /* per target row: known texels of the result */
    uint32_t* triangle_only; /* per target row: known texels no point landed on */
    uint8_t* live;       /* pass 1: per source row, per span of SPAN texels: any known */
    int spans;           /* spans per row */
    unsigned char* band_mem; /* pass 2: per band, band_scratch_bytes(W) */
    int32_t* sched;      /* pass 2: the schedule (build_schedule) */
} job;

typedef struct band {
    job* j;
    int y0, y1;          /* rows [y0, y1) */
    int pass;
    int index;           /* which of the bands: its scratch */
} band;

/* ---------------------------------------------------------------- pass 1: project */

/* √x of n values. The tree builds translate.c with errno-setting maths, under which GCC
 * will not vectorise a loop that calls sqrtf, so the square roots go apart, four at a
 * time through SSE (baseline x86-64), and the loops around them vectorise. */
static inline void sqrt_all(float* x, int n)
{
    int i = 0;
#if defined(__SSE__)
    for (; i + 4 <= n; i += 4) _mm_storeu_ps(x + i, _mm_sqrt_ps(_mm_loadu_ps(x + i)));
#endif
    for (; i < n; ++i) x[i] = sqrtf(x[i]);
}

enum { CHUNK = 256 }; /* texels per chunk of a row: the chunk's arrays stay in L1 */

/* Whether any of known[0 .. n) is set, 8 bytes at a time. */
static inline int any_known(const uint8_t* known, int n)
{
    int i = 0;
    for (; i + 8 <= n; i += 8) {
        uint64_t w;
        memcpy(&w, known + i, 8);
        if (w) return 1;
    }
    for (; i < n; ++i)
        if (known[i]) return 1;
    return 0;
}

/* A row in spans of SPAN texels, each flagged live when it has a known texel: pass 2
 * skips the others (no moved texel, so no point and no triangle corner), which are 43 %
 * of a typical EM's texels at 64 (39 % in empty 256-texel chunks). */
enum { SPAN = 64 };

static void flag_spans(const uint8_t* known, int W, uint8_t* live)
{
    for (int u0 = 0, k = 0; u0 < W; u0 += SPAN, ++k) live[k] = (uint8_t)any_known(known + u0, W - u0 < SPAN ? W - u0 : SPAN);
}

/* The next run of live spans of a row from texel *u on, clipped to [0, n): [*a, *b);
 * false when none is left. */
static int next_live_run(const uint8_t* live, int n, int* u, int* a, int* b)
{
    if (*u >= n) return 0;
    int k = *u / SPAN;
    const int spans = (n + SPAN - 1) / SPAN;
    while (k < spans && !live[k]) ++k;
    if (k >= spans) return 0;
    *a = k * SPAN > *u ? k * SPAN : *u;
    while (k < spans && live[k]) ++k;
    *b = k * SPAN < n ? k * SPAN : n;
    *u = *b;
    return 1;
}

/* The moved texels' v' range of a chunk as the bits of non-negative floats, which order
 * as the floats do (integer min / max reductions vectorise; float ones need
 * -ffinite-math-only). Unmoved texels: lo_bits INT32_MAX, hi_bits −1. */
typedef struct v_range { int32_t lo_bits, hi_bits; } v_range;

/* Branch-free (a select keeps unknown texels harmless) so that the loops vectorise;
 * restrict pointers, since the planes could alias. Chunks without a known texel only
 * clear their outputs (U = V = 0, R = 0: not moved). */
DYNEM__VECTOR_LOOP
static void project_texels(int W, int H, float st, float ct, const float t[3], const float* restrict sphi,
                           const float* restrict cphi, const float* restrict depth, const uint8_t* restrict known,
                           float* restrict U, float* restrict V, float* restrict R, uint32_t* bad_out,
                           uint32_t* count_out, v_range* range_out)
{
    const float su = W / (2 * PI_F), sv = H / PI_F, tx = t[0], ty = t[1], tz = t[2];
    uint32_t bad = 0, count = 0;
    int32_t lo = INT32_MAX, hi = -1;
    float qx[CHUNK], qy[CHUNK], qz[CHUNK], h[CHUNK], rr[CHUNK];
    for (int u0 = 0; u0 < W; u0 += CHUNK) {
        const int n = W - u0 < CHUNK ? W - u0 : CHUNK;
        if (!any_known(known + u0, n)) {
            memset(U + u0, 0, n * sizeof *U), memset(V + u0, 0, n * sizeof *V), memset(R + u0, 0, n * sizeof *R);
            continue;
        }
        for (int i = 0; i < n; ++i) {
            const int u = u0 + i, k = known[u] != 0;
            const float z = depth[u];
            const int ok = (z > 0) & (z <= 1e30f); /* false for NaN */
            bad += (uint32_t)(k & !ok);
            count += (uint32_t)k;
            const float r = (k & ok) ? z : 0; /* 0: the point is the old origin, harmless */
            qx[i] = tx + r * st * sphi[u], qy[i] = ty + r * ct, qz[i] = tz + r * st * cphi[u];
            h[i] = qx[i] * qx[i] + qz[i] * qz[i], rr[i] = h[i] + qy[i] * qy[i];
        }
        sqrt_all(h, n), sqrt_all(rr, n);
        for (int i = 0; i < n; ++i) {
            const int u = u0 + i, k = known[u] != 0;
            const float z = depth[u];
            const int moved = k & (z > 0) & (z <= 1e30f) & (rr[i] >= MIN_RANGE);
            float phi = dynem__fast_atan2(qx[i], qz[i]); /* atan2 needs no normalised direction */
            phi = phi < 0 ? phi + 2 * PI_F : phi;
            const float vv = dynem__fast_atan2(h[i], qy[i]) * sv; /* +0 .. H, never −0 (h ≥ +0) */
            U[u] = phi * su, V[u] = vv, R[u] = moved ? rr[i] : 0;
        }
        /* (the bits of V and R, both +0 or more: R > 0 iff its bits are; may_alias: read
         * through another type than they were written with) */
        typedef int32_t __attribute__((may_alias)) float_bits;
        const float_bits* vb = (const float_bits*)(V + u0);
        const float_bits* rb = (const float_bits*)(R + u0);
        for (int i = 0; i < n; ++i) {
            const int32_t m = -(int32_t)(rb[i] > 0), bl = (vb[i] & m) | (INT32_MAX & ~m), bh = vb[i] | ~m;
            lo = bl < lo ? bl : lo, hi = bh > hi ? bh : hi;
        }
    }
    *bad_out = bad, *count_out = count, range_out->lo_bits = lo, range_out->hi_bits = hi;
}

static void project_row(const job* j, int v)
{
    const size_t o = (size_t)v * j->W;
    v_range r;
    project_texels(j->W, j->H, j->sth[v], j->cth[v], j->t, j->sphi, j->cphi, j->em->depth + o, j->em->known + o,
                   j->U + o, j->V + o, j->R + o, &j->bad[v], &j->known_in[v], &r);
    flag_spans(j->em->known + o, j->W, j->live + (size_t)v * j->spans);
    if (r.hi_bits < 0) { /* nothing moved */
        j->vmin[v] = INFINITY, j->vmax[v] = -INFINITY;
        return;
    }
    memcpy(&j->vmin[v], &r.lo_bits, sizeof(float)), memcpy(&j->vmax[v], &r.hi_bits, sizeof(float));
}

/* ---------------------------------------------------------------- pass 2: triangles (scalar) */

/* ⌊x⌋ and ⌈x⌉ for −64 < x < 2^23 without libm (floorf is a call on baseline x86-64):
 * the conversion truncates, which is ⌊⌋ for the non-negative x + 64 */
static inline int floor_i(float x) { return (int)(x + 64.f) - 64; }
static inline int ceil_i(float x)
{
    const int f = floor_i(x);
    return f + ((float)f < x);
}

/* (fminf / fmaxf are libm calls on baseline x86-64; the operands here are never NaN) */
static inline float min2f(float a, float b) { return a < b ? a : b; }
static inline float max2f(float a, float b) { return a > b ? a : b; }
static inline float min3f(float a, float b, float c) { float m = a < b ? a : b; return m < c ? m : c; }
static inline float max3f(float a, float b, float c) { float m = a > b ? a : b; return m > c ? m : c; }

/* Target texel t takes (colour, r) when nearer than what it holds (strict: the first of
 * equals stays, in the fixed visiting order). */
static inline void write_nearest(const job* j, size_t t, const float c[3], float r)
{
    float* depth = j->out->depth;
    if (!(r < depth[t])) return;
    depth[t] = r;
    float* dst = j->out->colour + 3 * t;
    dst[0] = c[0], dst[1] = c[1], dst[2] = c[2];
}

/* Triangle of source texels a, b, c (indices), clipped to target rows [y0, y1). */
static void draw_triangle(const job* j, int y0, int y1, size_t a, size_t b, size_t c)
{
    const int W = j->W;
    float au = j->U[a], bu = j->U[b], cu = j->U[c];
    const float av = j->V[a], bv = j->V[b], cv = j->V[c];
    float umin = min3f(au, bu, cu), umax = max3f(au, bu, cu);
    if (umax - umin > 0.5f * W) { /* across the seam: unwrap to u ∈ [W/2, 3W/2) */
        au += au < 0.5f * W ? W : 0, bu += bu < 0.5f * W ? W : 0, cu += cu < 0.5f * W ? W : 0;
        umin = min3f(au, bu, cu), umax = max3f(au, bu, cu);
        if (umax - umin > 0.5f * W) return; /* around a pole: the points only */
    }
    /* texel centres k + ½ within [min, max] */
    int x0 = ceil_i(umin - 0.5f), x1 = floor_i(umax - 0.5f);
    int ya = ceil_i(min3f(av, bv, cv) - 0.5f), yb = floor_i(max3f(av, bv, cv) - 0.5f);
    ya = ya < y0 ? y0 : ya, yb = yb >= y1 ? y1 - 1 : yb;
    if (x1 < x0 || yb < ya) return;
    if ((int64_t)(x1 - x0 + 1) * (yb - ya + 1) > MAX_TRIANGLE_TEXELS) return;
    const float e1u = bu - au, e1v = bv - av, e2u = cu - au, e2v = cv - av;
    const float area = e1u * e2v - e2u * e1v;
    if (!(fabsf(area) > 1e-12f)) return;
    const float inv = 1 / area, eps = -1e-5f;
    const float* C = j->em->colour;
    for (int y = ya; y <= yb; ++y) {
        const float py = y + 0.5f - av;
        for (int x = x0; x <= x1; ++x) {
            const float px = x + 0.5f - au;
            const float wb = (px * e2v - e2u * py) * inv, wc = (e1u * py - px * e1v) * inv, wa = 1 - wb - wc;
            if (!(wa >= eps && wb >= eps && wc >= eps)) continue;
            const float col[3] = {wa * C[3 * a] + wb * C[3 * b] + wc * C[3 * c],
                                  wa * C[3 * a + 1] + wb * C[3 * b + 1] + wc * C[3 * c + 1],
                                  wa * C[3 * a + 2] + wb * C[3 * b + 2] + wc * C[3 * c + 2]};
            const float r = wa * j->R[a] + wb * j->R[b] + wc * j->R[c];
            const int xx = x >= W ? x - W : (x < 0 ? x + W : x);
            write_nearest(j, (size_t)y * W + xx, col, r);
        }
    }
}

/* Texel t takes the barycentric blend of source texels a, b, c when nearer. */
static inline void blend_write(const job* j, size_t t, size_t a, size_t b, size_t c, float wb, float wc)
{
    const float wa = 1 - wb - wc, *C = j->em->colour;
    const float col[3] = {wa * C[3 * a] + wb * C[3 * b] + wc * C[3 * c],
                          wa * C[3 * a + 1] + wb * C[3 * b + 1] + wc * C[3 * c + 1],
                          wa * C[3 * a + 2] + wb * C[3 * b + 2] + wc * C[3 * c + 2]};
    write_nearest(j, t, col, wa * j->R[a] + wb * j->R[b] + wc * j->R[c]);
}

/* Barycentric set-up of triangle (p, b, c) in target coordinates: the weights of b and c
 * at offset (x, y) from p are (x·k0 + y·k1, x·k2 + y·k3); false when degenerate. */
static inline int tri_setup(float pu, float pv, float bu, float bv, float cu, float cv, float k[4])
{
    const float e1u = bu - pu, e1v = bv - pv, e2u = cu - pu, e2v = cv - pv, area = e1u * e2v - e2u * e1v;
    if (!(fabsf(area) > 1e-12f)) return 0;
    const float inv = 1 / area;
    k[0] = e2v * inv, k[1] = -e2u * inv, k[2] = -e1v * inv, k[3] = e1u * inv;
    return 1;
}

/* The common case, both triangles of a block whose box of centres is at most 2 × 2 and
 * off the seam: one box, and each candidate centre tested against the upper triangle,
 * then the lower (a centre on the shared diagonal goes to the upper one). Returns false
 * for the other blocks, which take draw_triangle. */
static int draw_block(const job* j, int y0, int y1, size_t a, size_t b, size_t c, size_t d)
{
    const float au = j->U[a], bu = j->U[b], cu = j->U[c], du = j->U[d];
    const float av = j->V[a], bv = j->V[b], cv = j->V[c], dv = j->V[d];
    const float umin = min2f(min2f(au, bu), min2f(cu, du)), umax = max2f(max2f(au, bu), max2f(cu, du));
    const float vmin = min2f(min2f(av, bv), min2f(cv, dv)), vmax = max2f(max2f(av, bv), max2f(cv, dv));
    if (umax - umin > 2.f || vmax - vmin > 2.f) return 0;
    const int x0 = ceil_i(umin - 0.5f), x1 = floor_i(umax - 0.5f);
    int ya = ceil_i(vmin - 0.5f), yb = floor_i(vmax - 0.5f);
    ya = ya < y0 ? y0 : ya, yb = yb >= y1 ? y1 - 1 : yb;
    if (x1 < x0 || yb < ya) return 1; /* no centre inside */
    float ku[4] = {0}, kl[4] = {0};
    const int up = tri_setup(au, av, bu, bv, cu, cv, ku), lo = tri_setup(du, dv, bu, bv, cu, cv, kl);
    const float eps = -1e-5f;
    for (int y = ya; y <= yb; ++y)
        for (int x = x0; x <= x1; ++x) {
            const size_t t = (size_t)y * j->W + (x >= j->W ? x - j->W : (x < 0 ? x + j->W : x));
            float px = x + 0.5f - au, py = y + 0.5f - av;
            float wb = px * ku[0] + py * ku[1], wc = px * ku[2] + py * ku[3];
            if (up && wb >= eps && wc >= eps && 1 - wb - wc >= eps) {
                blend_write(j, t, a, b, c, wb, wc);
                continue;
            }
            px = x + 0.5f - du, py = y + 0.5f - dv;
            wb = px * kl[0] + py * kl[1], wc = px * kl[2] + py * kl[3];
            if (lo && wb >= eps && wc >= eps && 1 - wb - wc >= eps) blend_write(j, t, d, b, c, wb, wc);
        }
    return 1;
}

/* ---- the 8-wide block kernel (envmap.c's draw_blocks, for the EM's own mesh) */


/* The candidates of 8 blocks: candidate k of block j is texel base[j] + offset[k] when bit
 * 32(j mod 2) + k of inside[j / 2] is set, with colour and range value[k][0..3][j]. */
_Static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "tri_group.inside: lane j's mask in bytes 4j..4j+3");
typedef struct tri_group {
    int32_t base[8];
    int32_t offset[WINDOW_MAX];
    uint64_t inside[4];
    int32_t slow[8];    /* block j's triangles go to draw_triangle (the seam, a big box) */
    float value[WINDOW_MAX][4][8];
} tri_group;

/* Per band: the two source rows' colour as planes (r, g, b), the row pair's triangles, a
 * group. */
typedef struct band_scratch {
    float* planes[2][3]; /* slot v & 1: row v */
    int planar_row[2];   /* which row a slot holds (−1: none) */
    int32_t* tris;       /* per block of the pair: bit 0 upper, bit 1 lower */
    tri_group* group;
} band_scratch;

/* bit 0: upper triangle (a, b, c) moved and linked all round, bit 1: lower (d, b, c);
 * blocks u = 0 .. n − 1 with b = a + 1 (no wrap). Branch-free: vectorised. */
DYNEM__VECTOR_LOOP
static void mesh_block_triangles(int n, float k, const float* restrict R0, const float* restrict R1,
                            const float* restrict z0, const float* restrict z1, int32_t* restrict tris)
{
    for (int u = 0; u < n; ++u) {
        const float za = z0[u], zb = z0[u + 1], zc = z1[u], zd = z1[u + 1];
        const int bc = (R0[u + 1] > 0) & (R1[u] > 0) & linked(k, zb, zc);
        const int up = bc & (R0[u] > 0) & linked(k, za, zb) & linked(k, za, zc);
        const int lo = bc & (R1[u + 1] > 0) & linked(k, zd, zb) & linked(k, zd, zc);
        tris[u] = up | (lo << 1);
    }
}

/* Row v's colour as three planes. */
DYNEM__VECTOR_LOOP
static void deinterleave_rgb(int n, const float* restrict rgb, float* restrict r, float* restrict g, float* restrict b)
{
    for (int i = 0; i < n; ++i) r[i] = rgb[3 * i], g[i] = rgb[3 * i + 1], b[i] = rgb[3 * i + 2];
}

static const float* const* planar_row(const job* j, band_scratch* s, int v)
{
    const int slot = v & 1;
    if (s->planar_row[slot] != v) { /* live spans converted, the others zero (never a drawn corner) */
        const uint8_t* live = j->live + (size_t)v * j->spans;
        const float* rgb = j->em->colour + (size_t)3 * v * j->W;
        float *const *p = s->planes[slot];
        int u = 0, a, b, done = 0;
        while (next_live_run(live, j->W, &u, &a, &b)) {
            for (int ch = 0; ch < 3; ++ch) memset(p[ch] + done, 0, sizeof(float) * (size_t)(a - done));
            deinterleave_rgb(b - a, rgb + 3 * (size_t)a, p[0] + a, p[1] + a, p[2] + a);
            done = b;
        }
        for (int ch = 0; ch < 3; ++ch) memset(p[ch] + done, 0, sizeof(float) * (size_t)(j->W - done));
        s->planar_row[slot] = v;
    }
    return (const float* const*)s->planes[slot];
}

/* the window of the drawn blocks: their largest box */
static inline __attribute__((always_inline)) void window_of(const vi8* nx_, const vi8* ny_, const vi8* drawn_, int* mx, int* my)
{
    const vi8 nxd = *nx_ & *drawn_, nyd = *ny_ & *drawn_;
    int32_t x[8], y[8];
    memcpy(x, &nxd, sizeof x), memcpy(y, &nyd, sizeof y);
    *mx = 0, *my = 0;
    for (int i = 0; i < 8; ++i) *mx = x[i] > *mx ? x[i] : *mx, *my = y[i] > *my ? y[i] : *my;
}

/* 8 blocks (corner a of block i: column u0 + i of row v; b = a + 1, c below a, d below b)
 * through one window of candidate centres: the boxes, the weights about corner b, the
 * blend of colour and range at every candidate inside a drawn triangle of target rows
 * [y0, y1). What a scalar draw_block tests and blends one block at a time. */
DYNEM__VECTOR_LOOP
static void group_candidates(const job* j, int v, int u0, int y0, int y1, const float* const P0[3],
                             const float* const P1[3], const int32_t* tris_, tri_group* out)
{
    const int W = j->W;
    const size_t o0 = (size_t)v * W + u0, o1 = o0 + W;
    const vf8 half = {0.5f, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f, 0.5f}, one = half * 2, eps = half * 0 - 1e-5f;
    vi8 t;
    vf8 ua, ub, uc, ud, va, vb, vc, vd;
    VLOAD(t, tris_);
    VLOAD(ua, j->U + o0), VLOAD(ub, j->U + o0 + 1), VLOAD(uc, j->U + o1), VLOAD(ud, j->U + o1 + 1);
    VLOAD(va, j->V + o0), VLOAD(vb, j->V + o0 + 1), VLOAD(vc, j->V + o1), VLOAD(vd, j->V + o1 + 1);
    const vi8 up = -(t & 1), lo = -((t >> 1) & 1);
    const vf8 umin = VMIN(VMIN(ua, ub), VMIN(uc, ud)), umax = VMAX(VMAX(ua, ub), VMAX(uc, ud));
    const vf8 vmin = VMIN(VMIN(va, vb), VMIN(vc, vd)), vmax = VMAX(VMAX(va, vb), VMAX(vc, vd));
    /* centres k + ½ in [min, max]: k from ⌊min + ½⌋ (u, v ≥ 0), nx of them */
    const vi8 x0 = __builtin_convertvector(umin + half, vi8), nx = __builtin_convertvector(umax + half, vi8) - x0;
    const vi8 ya = __builtin_convertvector(vmin + half, vi8), ny = __builtin_convertvector(vmax + half, vi8) - ya;
    const vu8 nxu = (vu8)nx, nyu = (vu8)ny, cap = nxu * 0 + WINDOW_MAX;
    vi8 slow = ((umax - umin > half * (float)W) | (vi8)(nxu > cap) | (vi8)(nyu > cap) | (vi8)(nxu * nyu > cap)) &
               (up | lo);
    const vf8 eu = ua - ub, ev = va - vb, fu = uc - ub, fv = vc - vb, gu = ud - ub, gv = vd - vb;
    const vf8 det1 = eu * fv - fu * ev, det2 = gu * fv - fu * gv;
    const vi8 absmask = (vi8)(half * 0) + 0x7fffffff;
    const vi8 ok1 = up & ((vf8)((vi8)det1 & absmask) > 1e-12f), ok2 = lo & ((vf8)((vi8)det2 & absmask) > 1e-12f);
    const vf8 inv1 = one / VSEL(ok1, det1, one), inv2 = one / VSEL(ok2, det2, one);
    const vf8 k0 = fv * inv1, k1 = -fu * inv1, k2 = -ev * inv1, k3 = eu * inv1;
    const vf8 k4 = fv * inv2, k5 = -fu * inv2, k6 = -gv * inv2, k7 = gu * inv2;
    const vf8 pu0 = __builtin_convertvector(x0, vf8) + half - ub, pv0 = __builtin_convertvector(ya, vf8) + half - vb;
    vf8 A[4], B[4], C[4], D[4];
    for (int ch = 0; ch < 3; ++ch)
        VLOAD(A[ch], P0[ch] + u0), VLOAD(B[ch], P0[ch] + u0 + 1), VLOAD(C[ch], P1[ch] + u0), VLOAD(D[ch], P1[ch] + u0 + 1);
    VLOAD(A[3], j->R + o0), VLOAD(B[3], j->R + o0 + 1), VLOAD(C[3], j->R + o1), VLOAD(D[3], j->R + o1 + 1);
    vi8 drawn = (up | lo) & ~slow;
    int mx, my;
    window_of(&nx, &ny, &drawn, &mx, &my);
    if (mx * my > WINDOW_MAX) { /* rare: boxes of different shapes */
        slow |= ((nx > WINDOW_FALLBACK) | (ny > WINDOW_FALLBACK)) & drawn;
        drawn &= ~slow;
        window_of(&nx, &ny, &drawn, &mx, &my);
    }
    vu8 cand = (vu8)drawn & 0;
    for (int jy = 0, k = 0; jy < my; ++jy) {
        const vi8 row = ya + jy, rows_ok = drawn & (ny > jy) & (row >= y0) & (row < y1);
        const vf8 pv = pv0 + (float)jy;
        for (int ix = 0; ix < mx; ++ix, ++k) {
            const vf8 pu = pu0 + (float)ix;
            const vf8 a1 = k0 * pu + k1 * pv, g1 = k2 * pu + k3 * pv, a2 = k4 * pu + k5 * pv, g2 = k6 * pu + k7 * pv;
            const vi8 box = rows_ok & (nx > ix);
            const vi8 in1 = box & ok1 & (a1 >= eps) & (g1 >= eps) & (one - a1 - g1 >= eps);
            const vi8 in2 = box & ok2 & ~in1 & (a2 >= eps) & (g2 >= eps) & (one - a2 - g2 >= eps);
            const vf8 wp = VSEL(in2, a2, a1), wc = VSEL(in2, g2, g1), wb = one - wp - wc;
            cand |= (vu8)(in1 | in2) & (1u << k);
            for (int ch = 0; ch < 4; ++ch) {
                const vf8 val = VSEL(in2, D[ch], A[ch]) * wp + B[ch] * wb + C[ch] * wc;
                memcpy(out->value[k][ch], &val, sizeof val);
            }
            out->offset[k] = jy * W + ix;
        }
    }
    const vi8 base = ya * W + x0;
    memcpy(out->inside, &cand, sizeof cand);
    memcpy(out->base, &base, sizeof base);
    memcpy(out->slow, &slow, sizeof slow);
}

/* A group's candidates, nearest wins (block by block, window order), then its refused
 * blocks through draw_triangle. */
static void group_write(const job* j, int v, int u0, int y0, int y1, const int32_t* tris, const tri_group* g)
{
    float* restrict depth = j->out->depth;
    float* restrict colour = j->out->colour;
    for (int word = 0; word < 4; ++word)
        for (uint64_t bits = g->inside[word]; bits; bits &= bits - 1) {
            const int b = __builtin_ctzll(bits), i = 2 * word + (b >> 5), k = b & 31;
            const float* val = &g->value[k][0][i];
            const size_t t = (size_t)(g->base[i] + g->offset[k]);
            if (!(val[24] < depth[t])) continue;
            depth[t] = val[24];
            colour[3 * t] = val[0], colour[3 * t + 1] = val[8], colour[3 * t + 2] = val[16];
        }
    for (int i = 0; i < 8; ++i) {
        if (!g->slow[i]) continue;
        const size_t a = (size_t)v * j->W + u0 + i, b = a + 1, c = a + j->W, d = c + 1;
        if (tris[i] & 1) draw_triangle(j, y0, y1, a, b, c);
        if (tris[i] & 2) draw_triangle(j, y0, y1, d, b, c);
    }
}

/* One block through the scalar path (the row's last blocks, the one across the seam). */
static void draw_one_block(const job* j, int v, int u, int y0, int y1)
{
    const int W = j->W;
    const float* z = j->em->depth;
    const float* R = j->R;
    const float k = j->link_rel;
    const size_t a = (size_t)v * W + u, b = (size_t)v * W + (u + 1 < W ? u + 1 : 0);
    const size_t c = a + W, d = b + W;
    if (!(R[b] > 0 && R[c] > 0 && linked(k, z[b], z[c]))) return; /* both triangles share b–c */
    const int upper = R[a] > 0 && linked(k, z[a], z[b]) && linked(k, z[a], z[c]);
    const int lower = R[d] > 0 && linked(k, z[d], z[b]) && linked(k, z[d], z[c]);
    if (upper && lower && draw_block(j, y0, y1, a, b, c, d)) return;
    if (upper) draw_triangle(j, y0, y1, a, b, c);
    if (lower) draw_triangle(j, y0, y1, d, b, c);
}

/* The triangles of source rows v and v + 1 (three corners moved and linked): blocks 8 at
 * a time where any of them has a triangle, the rest one by one. */
static void draw_row_pair(const job* j, band_scratch* s, int v, int y0, int y1)
{
    const int W = j->W, n = W - 1;
    const size_t o0 = (size_t)v * W, o1 = o0 + W;
    /* a block needs its corner c (row v + 1, column u) moved: where row v + 1's span is
     * not live, no block of the span has a triangle */
    int u = 0, a, b, done = 0;
    while (next_live_run(j->live + (size_t)(v + 1) * j->spans, n, &u, &a, &b)) {
        memset(s->tris + done, 0, sizeof(int32_t) * (size_t)(a - done));
        mesh_block_triangles(b - a, j->link_rel, j->R + o0 + a, j->R + o1 + a, j->em->depth + o0 + a, j->em->depth + o1 + a,
                        s->tris + a);
        done = b;
    }
    memset(s->tris + done, 0, sizeof(int32_t) * (size_t)(n - done));
    const float* const* P0 = NULL;
    const float* const* P1 = NULL;
    int u0 = 0;
    for (; u0 + 8 <= n; u0 += 8) {
        uint64_t any[4];
        memcpy(any, s->tris + u0, sizeof any);
        if (!(any[0] | any[1] | any[2] | any[3])) continue;
        if (!P0) P0 = planar_row(j, s, v), P1 = planar_row(j, s, v + 1);
        group_candidates(j, v, u0, y0, y1, P0, P1, s->tris + u0, s->group);
        group_write(j, v, u0, y0, y1, s->tris + u0, s->group);
    }
    for (; u0 < W; ++u0) draw_one_block(j, v, u0, y0, y1);
}

/* ---------------------------------------------------------------- pass 2: points */

static inline int landing_row(const job* j, float v)
{
    const int y = (int)v;
    return y >= j->H ? j->H - 1 : (y < 0 ? 0 : y);
}

static inline size_t landing(const job* j, size_t s)
{
    int u = (int)j->U[s], v = (int)j->V[s];
    u = u >= j->W ? u - j->W : (u < 0 ? 0 : u);
    v = v >= j->H ? j->H - 1 : (v < 0 ? 0 : v);
    return (size_t)v * j->W + u;
}

/* The texel each texel of a row lands on (landing(), vectorised). */
DYNEM__VECTOR_LOOP
static void landing_texels(int n, int W, int H, const float* restrict U, const float* restrict V, int32_t* restrict t)
{
    for (int i = 0; i < n; ++i) {
        int u = (int)U[i], v = (int)V[i];
        u = u >= W ? u - W : (u < 0 ? 0 : u);
        v = v >= H ? H - 1 : (v < 0 ? 0 : v);
        t[i] = v * W + u;
    }
}

/* Texels [a, b) of a source row (moved range R, colour C, landing texels t) that land in
 * target texels [lo, hi). */
static void points_of(const job* j, const float* R, const float* C, const int32_t* landing_scratch, int a, int b,
                      int64_t lo, int64_t hi)
{
    float* depth = j->out->depth;
    for (int u = a; u < b; ++u) {
        const float r = R[u];
        const int32_t t = landing_scratch[u];
        if (!(r > 0) || t < lo || t >= hi) continue;
        j->out->known[t] = 2; /* a point landed here (gap_filled counts the others) */
        const float p = depth[t];
        if (p == INFINITY || r < p - (j->link_rel * r + LINK_ABSOLUTE)) {
            float* dst = j->out->colour + 3 * (size_t)t;
            depth[t] = r, dst[0] = C[3 * u], dst[1] = C[3 * u + 1], dst[2] = C[3 * u + 2];
        }
    }
}

/* Source row v's moved texels that land in target rows [y0, y1) (landing in scratch). */
static void draw_points(const job* j, int32_t* landing_scratch, int v, int y0, int y1)
{
    const size_t o = (size_t)v * j->W;
    const int64_t lo = (int64_t)y0 * j->W, hi = (int64_t)y1 * j->W;
    const float* R = j->R + o;
    const float* C = j->em->colour + 3 * o;
    const uint8_t* live = j->live + (size_t)v * j->spans;
    int u0 = 0, a, b;
    while (next_live_run(live, j->W, &u0, &a, &b)) {
        landing_texels(b - a, j->W, j->H, j->U + o + a, j->V + o + a, landing_scratch + a);
        points_of(j, R, C, landing_scratch, a, b, lo, hi);
    }
}

/* ---------------------------------------------------------------- bands */

static void clear_row(const job* j, int y)
{
    const size_t a = (size_t)y * j->W;
    float* restrict depth = j->out->depth + a;
    for (int i = 0; i < j->W; ++i) depth[i] = INFINITY;
    memset(j->out->known + a, 0, (size_t)j->W);
    memset(j->out->colour + 3 * a, 0, sizeof(float) * 3 * (size_t)j->W);
}

/* Row texels with depth ∞ to unknown (depth 0, flag 0), the others to flag 1; counts
 * the known ones and those no point landed on (flag ≠ 2). Branch-free: vectorised. */
DYNEM__VECTOR_LOOP
static void finish_row(int n, float* restrict depth, uint8_t* restrict flag, uint32_t* known_out, uint32_t* gap_out)
{
    uint32_t known = 0, gap = 0;
    for (int i = 0; i < n; ++i) {
        const int k = depth[i] != INFINITY;
        known += (uint32_t)k, gap += (uint32_t)(k & (flag[i] != 2));
        depth[i] = k ? depth[i] : 0, flag[i] = (uint8_t)k;
    }
    *known_out = known, *gap_out = gap;
}

/* Unknown texels to (0, 0, 0), the known flag to 1, the row's counts. */
static void finish_target_row(const job* j, int y)
{
    const size_t o = (size_t)y * j->W;
    finish_row(j->W, j->out->depth + o, j->out->known + o, &j->known_out[y], &j->triangle_only[y]);
}

/* Source rows whose triangles may reach target rows [y0, y1): centres y + ½ ∈ [vmin, vmax]. */
static int pair_reaches(const job* j, int v, int y0, int y1)
{
    const float lo = min2f(j->vmin[v], j->vmin[v + 1]), hi = max2f(j->vmax[v], j->vmax[v + 1]);
    return hi >= y0 + 0.5f && lo <= y1 - 0.5f;
}

/* ---- the schedule: when each target row is cleared and finished, when each source
 * row's points are drawn
 *
 * Step s draws the triangles of source rows s − 1 and s (none at step 0). A target row is
 * cleared at the step before its first candidate and finished after its last, so that it
 * is written while in cache, and a source row's points come at the first step after
 * every triangle that reaches the rows they land on: each texel still sees its triangles
 * first (pair order), then its points; the sequence is the same for every band. */
enum { LIST_CLEAR, LIST_POINTS, LIST_FINISH, LISTS };

/* Target rows whose centres pair p's corners span: [*lo, *hi] (empty: lo > hi). */
static void pair_rows(const job* j, int p, int* lo, int* hi)
{
    const float a = min2f(j->vmin[p], j->vmin[p + 1]), b = max2f(j->vmax[p], j->vmax[p + 1]);
    *lo = 1, *hi = 0;
    if (!(a <= b)) return;
    *lo = ceil_i(a - 0.5f), *hi = floor_i(b - 0.5f); /* 0 ≤ a ≤ b ≤ H */
    *lo = *lo < 0 ? 0 : *lo, *hi = *hi >= j->H ? j->H - 1 : *hi;
}

/* Each list as a counting sort of its keys (−1: not listed) by step: list k's entries of
 * step s are entry[k][start[k][s] .. start[k][s + 1]), in index order. */
static void sort_by_step(int H, const int32_t* key, int32_t* start, int32_t* entry)
{
    memset(start, 0, sizeof(int32_t) * ((size_t)H + 1));
    for (int i = 0; i < H; ++i)
        if (key[i] >= 0) start[key[i] + 1]++;
    for (int s = 0; s < H; ++s) start[s + 1] += start[s];
    for (int i = 0; i < H; ++i) /* start[s] walks from the beginning of step s to its end, */
        if (key[i] >= 0) entry[start[key[i]]++] = i;
    for (int s = H; s > 0; --s) start[s] = start[s - 1]; /* back to the beginnings */
    start[0] = 0;
}

/* sched: 3 (H + 1) starts, 3 H entries, then 5 H of keys and working space. */
static void build_schedule(job* j)
{
    const int H = j->H;
    int32_t* start = j->sched;
    int32_t* entry = start + LISTS * ((size_t)H + 1);
    int32_t* key = entry + LISTS * (size_t)H; /* clear, points, finish */
    int32_t *first = key + LISTS * (size_t)H, *last = first + H;
    for (int y = 0; y < H; ++y) first[y] = INT32_MAX, last[y] = -1;
    for (int p = 0; p + 1 < H; ++p) {
        int lo, hi;
        pair_rows(j, p, &lo, &hi);
        for (int y = lo; y <= hi; ++y) first[y] = first[y] < p + 1 ? first[y] : p + 1, last[y] = p + 1;
    }
    int32_t *clear = key, *points = key + H, *finish = key + 2 * H;
    for (int y = 0; y < H; ++y) clear[y] = first[y] == INT32_MAX ? -1 : first[y], finish[y] = last[y];
    for (int v = 0; v < H; ++v) {
        points[v] = -1;
        if (!(j->vmin[v] <= j->vmax[v])) continue; /* nothing moved */
        const int la = landing_row(j, j->vmin[v]), lb = landing_row(j, j->vmax[v]);
        int s = 0;
        for (int y = la; y <= lb; ++y) s = last[y] > s ? last[y] : s;
        points[v] = s;
        for (int y = la; y <= lb; ++y) {
            clear[y] = clear[y] < 0 || s < clear[y] ? s : clear[y];
            finish[y] = s > finish[y] ? s : finish[y];
        }
    }
    for (int y = 0; y < H; ++y) clear[y] = clear[y] < 0 ? 0 : clear[y], finish[y] = finish[y] < 0 ? 0 : finish[y];
    for (int k = 0; k < LISTS; ++k) sort_by_step(H, key + k * (size_t)H, start + k * ((size_t)H + 1), entry + k * (size_t)H);
}

static size_t schedule_ints(int H) { return LISTS * ((size_t)H + 1) + 5 * (size_t)H + LISTS * (size_t)H; }

/* list k's entries of step s */
static inline const int32_t* listed(const job* j, int k, int s, int* n)
{
    const int32_t* start = j->sched + k * ((size_t)j->H + 1);
    const int32_t* entry = j->sched + LISTS * ((size_t)j->H + 1) + k * (size_t)j->H;
    *n = start[s + 1] - start[s];
    return entry + start[s];
}

/* Source row v's projection, depth and colour towards the cache, a step before the
 * row pair that reads them: one new row per step comes from memory, and the kernel's
 * loads otherwise wait for it. */
static void prefetch_row(const job* j, int v)
{
    if (v >= j->H) return;
    const size_t o = (size_t)v * j->W;
    const char* p[5] = {(const char*)(j->U + o), (const char*)(j->V + o), (const char*)(j->R + o),
                        (const char*)(j->em->depth + o), (const char*)(j->em->colour + 3 * o)};
    const size_t n[5] = {4 * (size_t)j->W, 4 * (size_t)j->W, 4 * (size_t)j->W, 4 * (size_t)j->W, 12 * (size_t)j->W};
    for (int k = 0; k < 5; ++k)
        for (size_t b = 0; b < n[k]; b += 64) __builtin_prefetch(p[k] + b, 0, 2);
}

static void reproject_band(const job* j, band_scratch* sc, int y0, int y1)
{
    for (int s = 0; s < j->H; ++s) {
        if (pair_reaches(j, s < j->H - 1 ? s : s - 1, y0, y1)) prefetch_row(j, s + 1);
        int n;
        const int32_t* e = listed(j, LIST_CLEAR, s, &n);
        for (int i = 0; i < n; ++i)
            if (e[i] >= y0 && e[i] < y1) clear_row(j, e[i]);
        if (s > 0 && pair_reaches(j, s - 1, y0, y1)) draw_row_pair(j, sc, s - 1, y0, y1);
        e = listed(j, LIST_POINTS, s, &n);
        for (int i = 0; i < n; ++i) { /* the rows the points land on: ⌊v'⌋, clamped as landing() */
            const int v = e[i];
            if (landing_row(j, j->vmax[v]) >= y0 && landing_row(j, j->vmin[v]) < y1) draw_points(j, sc->tris, v, y0, y1);
        }
        e = listed(j, LIST_FINISH, s, &n);
        for (int i = 0; i < n; ++i)
            if (e[i] >= y0 && e[i] < y1) finish_target_row(j, e[i]);
    }
}

/* ---------------------------------------------------------------- Gardner */

/* Bilinear colour over the known texels among the four centres around (u, v) (continuous
 * texel coordinates), u wrapping, v clamped. */
static void sample_known(const dynem_em_view* em, float u, float v, float c[3])
{
    const int W = em->width, H = em->height;
    const float fu = u - 0.5f, fv = v - 0.5f;
    const int u0 = floor_i(fu), v0 = floor_i(fv);
    const float au = fu - u0, av = fv - v0;
    float acc[3] = {0, 0, 0}, wsum = 0;
    for (int k = 0; k < 4; ++k) {
        int uu = u0 + (k & 1), vv = v0 + (k >> 1);
        uu = uu < 0 ? uu + W : (uu >= W ? uu - W : uu);
        vv = vv < 0 ? 0 : (vv >= H ? H - 1 : vv);
        const float w = ((k & 1) ? au : 1 - au) * ((k >> 1) ? av : 1 - av);
        const size_t i = (size_t)vv * W + uu;
        if (!em->known[i] || !(w > 0)) continue;
        for (int ch = 0; ch < 3; ++ch) acc[ch] += w * em->colour[3 * i + ch];
        wsum += w;
    }
    for (int ch = 0; ch < 3; ++ch) c[ch] = wsum > 0 ? acc[ch] / wsum : 0;
}

static void gardner_row(const job* j, int y)
{
    const int W = j->W, H = j->H;
    const float R = j->d->gardner_radius > 0 ? j->d->gardner_radius : 1.f;
    const float tx = j->t[0], ty = j->t[1], tz = j->t[2], t2 = tx * tx + ty * ty + tz * tz;
    const float st = j->sth[y], ct = j->cth[y];
    dynem_em_buffers* out = j->out;
    uint32_t known = 0;
    for (int x = 0; x < W; ++x) {
        const size_t i = (size_t)y * W + x;
        const float dx = st * j->sphi[x], dy = ct, dz = st * j->cphi[x];
        /* |t + s d| = R, s > 0: the far root (the only positive one inside the sphere) */
        const float td = tx * dx + ty * dy + tz * dz, disc = td * td - t2 + R * R;
        const float s = disc >= 0 ? -td + sqrtf(disc) : -1;
        out->depth[i] = 0, out->known[i] = 0;
        out->colour[3 * i] = out->colour[3 * i + 1] = out->colour[3 * i + 2] = 0;
        if (!(s > 0)) continue;
        const float qx = tx + s * dx, qy = ty + s * dy, qz = tz + s * dz;
        float phi = dynem__fast_atan2(qx, qz);
        phi = phi < 0 ? phi + 2 * PI_F : phi;
        const float theta = dynem__fast_atan2(sqrtf(qx * qx + qz * qz), qy);
        const float u = phi * (W / (2 * PI_F)), v = theta * (H / PI_F);
        int nu = (int)u, nv = (int)v;
        nu = nu >= W ? nu - W : (nu < 0 ? 0 : nu);
        nv = nv >= H ? H - 1 : (nv < 0 ? 0 : nv);
        if (!j->em->known[(size_t)nv * W + nu]) continue;
        sample_known(j->em, u, v, out->colour + 3 * i);
        out->depth[i] = s, out->known[i] = 1, known++;
    }
    j->known_out[y] = known, j->triangle_only[y] = 0;
}

/* ---------------------------------------------------------------- threads */

/* A band's scratch: six rows of floats (two rows' colour planes), W triangle flags, a group. */
static size_t band_scratch_bytes(int W)
{
    const size_t row = ((size_t)W * sizeof(float) + 63) & ~(size_t)63;
    return 6 * row + row + ((sizeof(tri_group) + 63) & ~(size_t)63);
}

static band_scratch band_scratch_of(const job* j, int index)
{
    const size_t row = ((size_t)j->W * sizeof(float) + 63) & ~(size_t)63;
    unsigned char* m = j->band_mem + band_scratch_bytes(j->W) * (size_t)index;
    band_scratch s = {.planar_row = {-1, -1}, .tris = (int32_t*)(m + 6 * row), .group = (tri_group*)(m + 7 * row)};
    for (int k = 0; k < 6; ++k) s.planes[k / 3][k % 3] = (float*)(m + row * k);
    return s;
}

static void* run_band(void* arg)
{
    const band* b = arg;
    const job* j = b->j;
    if (b->pass == 1) {
        for (int v = b->y0; v < b->y1; ++v) project_row(j, v);
    } else if (j->d->op == DYNEM_TRANSLATE_GARDNER) {
        for (int y = b->y0; y < b->y1; ++y) gardner_row(j, y);
    } else {
        band_scratch s = band_scratch_of(j, b->index);
        reproject_band(j, &s, b->y0, b->y1);
    }
    return NULL;
}

/* Runs a pass over n bands (band 0 on the calling thread; a thread that cannot start runs
 * its band here after the others: the result does not depend on who runs a band). */
static void run_pass(job* j, int n, int pass)
{
    band b[MAX_THREADS];
    pthread_t th[MAX_THREADS];
    int started[MAX_THREADS] = {0};
    for (int k = 0; k < n; ++k)
        b[k] = (band){j, (int)((int64_t)j->H * k / n), (int)((int64_t)j->H * (k + 1) / n), pass, k};
    for (int k = 1; k < n; ++k) started[k] = pthread_create(&th[k], NULL, run_band, &b[k]) == 0;
    run_band(&b[0]);
    for (int k = 1; k < n; ++k) {
        if (started[k]) pthread_join(th[k], NULL);
        else run_band(&b[k]);
    }
}

/* ---------------------------------------------------------------- checks */

static int overlaps(const void* a, size_t an, const void* b, size_t bn)
{
    const uintptr_t x = (uintptr_t)a, y = (uintptr_t)b;
    return a && b && x < y + bn && y < x + an;
}

static int origin_ok(const float o[3])
{
    for (int k = 0; k < 3; ++k)
        if (!(fabsf(o[k]) <= MAX_ORIGIN)) return 0; /* false for NaN and Inf */
    return 1;
}

static dynem_status check_view(const dynem_em_view* em, const char* fn, const char* what, int need_depth)
{
    if (!em) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: %s is NULL", fn, what);
    if (!em->colour || !em->known || (need_depth && !em->depth))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: %s has a NULL array", fn, what);
    if (em->width < 2 || em->height < 2 || (uint64_t)em->width * (uint64_t)em->height > (1u << 28))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: %s size %d x %d (2..2^28 texels)", fn, what,
                           em->width, em->height);
    return DYNEM_OK;
}

static dynem_status check_translate(const dynem_translate_desc* d, const dynem_em_view* em, const float o[3],
                                    const dynem_em_buffers* out)
{
    const char* fn = "dynem_em_translate";
    dynem_status st = check_view(em, fn, "em", 1);
    if (st != DYNEM_OK) return st;
    if (!o || !out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: new_origin or out is NULL", fn);
    if (!out->colour || !out->depth || !out->known)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: out has a NULL array", fn);
    if (out->width != em->width || out->height != em->height)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: out is %d x %d, em %d x %d", fn, out->width,
                           out->height, em->width, em->height);
    if (!origin_ok(o) || !origin_ok(em->origin))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: origin not finite or beyond 1e6 m", fn);
    if (d->op != DYNEM_TRANSLATE_REPROJECT && d->op != DYNEM_TRANSLATE_GARDNER)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: unknown operator %d", fn, (int)d->op);
    if (!(d->gardner_radius >= 0 && d->gardner_radius <= MAX_ORIGIN))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: gardner_radius %g", fn, d->gardner_radius);
    if (d->threads < 0 || d->threads > MAX_THREADS)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: threads %d (0..%d)", fn, d->threads, MAX_THREADS);
    const size_t n = (size_t)em->width * em->height;
    const void* in[3] = {em->colour, em->depth, em->known};
    const size_t in_n[3] = {n * 3 * sizeof(float), n * sizeof(float), n};
    const void* o_[3] = {out->colour, out->depth, out->known};
    for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b)
            if (overlaps(in[a], in_n[a], o_[b], in_n[b]) || (a < b && overlaps(o_[a], in_n[a], o_[b], in_n[b])))
                return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: output arrays overlap the input or each other", fn);
    return DYNEM_OK;
}

/* Known texels with a negative, zero, NaN or infinite depth (Gardner ignores depth, but
 * the contract is one for both operators). */
static dynem_status check_depths(const dynem_em_view* em)
{
    const size_t n = (size_t)em->width * em->height;
    for (size_t i = 0; i < n; ++i)
        if (em->known[i] && !(em->depth[i] > 0 && em->depth[i] <= 1e30f))
            return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT,
                               "dynem_em_translate: known texel (%zu, %zu) has depth %g (must be > 0 and finite)",
                               i % (size_t)em->width, i / (size_t)em->width, em->depth[i]);
    return DYNEM_OK;
}

/* ---------------------------------------------------------------- entry points */

static double row_solid_angle(int W, int H, int v)
{
    /* (2π/W)(cos θ0 − cos θ1) = (2π/W)·2 sin θc sin(Δθ/2): no cancellation near the poles */
    return (2.0 * PI_D / W) * 2.0 * sin(PI_D * (v + 0.5) / H) * sin(PI_D / (2.0 * H));
}

static double known_solid_angle(const dynem_em_view* em)
{
    double sum = 0;
    for (int v = 0; v < em->height; ++v) {
        uint32_t k = 0;
        for (int u = 0; u < em->width; ++u) k += em->known[(size_t)v * em->width + u] != 0;
        sum += row_solid_angle(em->width, em->height, v) * k;
    }
    return sum;
}

static void copy_input(const dynem_em_view* em, dynem_em_buffers* out, uint32_t* known_count)
{
    const size_t n = (size_t)em->width * em->height;
    memcpy(out->colour, em->colour, n * 3 * sizeof(float));
    memcpy(out->depth, em->depth, n * sizeof(float));
    memcpy(out->known, em->known, n);
    uint32_t k = 0;
    for (size_t i = 0; i < n; ++i) k += em->known[i] != 0;
    *known_count = k;
}

static void fill_stats(const job* j, dynem_translate_stats* s)
{
    const int W = j->W, H = j->H;
    double in = 0, out = 0;
    uint32_t moved = 0, occluded = 0, gap = 0;
    for (int v = 0; v < H; ++v) { /* in row order: the sums do not depend on the bands */
        const double w = row_solid_angle(W, H, v);
        in += w * j->known_in[v], out += w * j->known_out[v], gap += j->triangle_only[v];
    }
    for (size_t i = 0; j->R && i < (size_t)W * H; ++i) {
        const float r = j->R[i];
        if (!(r > 0)) continue;
        moved++;
        occluded += j->out->depth[landing(j, i)] < r - (j->link_rel * r + LINK_ABSOLUTE);
    }
    s->moved = moved, s->occluded = occluded, s->gap_filled = gap, s->covered_in_sr = in, s->covered_out_sr = out;
}

static float* direction_tables(int W, int H)
{
    float* t = malloc(sizeof(float) * 2 * ((size_t)W + H));
    if (!t) return NULL;
    for (int u = 0; u < W; ++u) {
        const double phi = 2 * PI_D * (u + 0.5) / W;
        t[u] = (float)sin(phi), t[W + u] = (float)cos(phi);
    }
    for (int v = 0; v < H; ++v) {
        const double th = PI_D * (v + 0.5) / H;
        t[2 * W + v] = (float)sin(th), t[2 * W + H + v] = (float)cos(th);
    }
    return t;
}

static void count_known_rows(const dynem_em_view* em, uint32_t* rows)
{
    for (int v = 0; v < em->height; ++v) {
        uint32_t k = 0;
        for (int u = 0; u < em->width; ++u) k += em->known[(size_t)v * em->width + u] != 0;
        rows[v] = k;
    }
}

/* The checks of the depths (pass 1 for reprojection), then the output. */
static dynem_status translate_run(job* j, int threads, dynem_translate_stats* stats)
{
    const int W = j->W, H = j->H;
    const size_t n = (size_t)W * H;
    const int reproject = j->d->op == DYNEM_TRANSLATE_REPROJECT;
    float* dirs = direction_tables(W, H);
    float* scratch = reproject ? malloc(sizeof(float) * (3 * n + 2 * (size_t)H)) : NULL;
    j->band_mem = reproject ? aligned_alloc(64, band_scratch_bytes(W) * (size_t)threads) : NULL;
    uint32_t* rows = calloc(4 * (size_t)H, sizeof(uint32_t));
    j->sched = reproject ? malloc(sizeof(int32_t) * schedule_ints(H)) : NULL;
    j->spans = (W + SPAN - 1) / SPAN;
    j->live = reproject ? malloc((size_t)j->spans * H) : NULL;
    dynem_status st = DYNEM_OK;
    if (!dirs || !rows || (reproject && (!scratch || !j->band_mem || !j->sched || !j->live))) {
        st = dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_em_translate: out of memory");
        goto done;
    }
    j->sphi = dirs, j->cphi = dirs + W, j->sth = dirs + 2 * W, j->cth = dirs + 2 * W + H;
    j->bad = rows, j->known_in = rows + H, j->known_out = rows + 2 * H, j->triangle_only = rows + 3 * H;
    if (reproject) {
        j->U = scratch, j->V = scratch + n, j->R = scratch + 2 * n, j->vmin = scratch + 3 * n, j->vmax = j->vmin + H;
        run_pass(j, threads, 1);
        for (int v = 0; v < H && st == DYNEM_OK; ++v)
            if (j->bad[v]) st = check_depths(j->em);
    } else {
        st = check_depths(j->em);
        count_known_rows(j->em, j->known_in);
    }
    if (st != DYNEM_OK) goto done;
    if (reproject) build_schedule(j);
    run_pass(j, threads, 2);
    uint32_t known = 0;
    for (int v = 0; v < H; ++v) known += j->known_out[v];
    j->out->known_count = known;
    memcpy(j->out->origin, j->new_origin, sizeof j->out->origin);
    if (stats) fill_stats(j, stats);
done:
    free(dirs), free(scratch), free(rows), free(j->band_mem), free(j->sched), free(j->live);
    return st;
}

/* Writes the caller's stats struct (its own size). */
static void give_stats(const dynem_translate_stats* s, dynem_translate_stats* out, size_t n)
{
    dynem_translate_stats t = *s;
    t.struct_size = (uint32_t)n;
    memcpy(out, &t, n);
}

dynem_status dynem_em_translate(const dynem_translate_desc* desc, const dynem_em_view* em, const float new_origin[3],
                                dynem_em_buffers* out, dynem_translate_stats* stats)
{
    dynem_translate_desc d;
    dynem_status st = dynem__read_desc(NULL, &d, sizeof d, desc, "dynem_translate_desc");
    if (st != DYNEM_OK) return st;
    size_t stats_n = 0;
    if (stats && (st = dynem__caller_struct_size(NULL, stats, sizeof *stats, "dynem_translate_stats", &stats_n)) != DYNEM_OK)
        return st;
    if ((st = check_translate(&d, em, new_origin, out)) != DYNEM_OK) return st;
    job j = {.d = &d, .em = em, .out = out, .W = em->width, .H = em->height};
    const double spacing = fmax(PI_D / em->height, 2 * PI_D / em->width);
    j.link_rel = (float)(LINK_SLOPE * spacing);
    memcpy(j.new_origin, new_origin, sizeof j.new_origin);
    const float sign = d.op == DYNEM_TRANSLATE_REPROJECT ? 1.f : -1.f;
    int zero = 1;
    for (int k = 0; k < 3; ++k) {
        j.t[k] = sign * (em->origin[k] - new_origin[k]);
        zero &= em->origin[k] == new_origin[k];
    }
    dynem_translate_stats s = {0};
    if (zero) { /* the identity, bit-exact (a splat would resample the texels it keeps) */
        if ((st = check_depths(em)) != DYNEM_OK) return st;
        copy_input(em, out, &out->known_count);
        memcpy(out->origin, new_origin, sizeof out->origin);
        s.moved = out->known_count, s.covered_in_sr = s.covered_out_sr = known_solid_angle(em);
    } else {
        const int threads = d.threads > 1 ? (d.threads < em->height / 2 ? d.threads : em->height / 2) : 1;
        if ((st = translate_run(&j, threads, stats ? &s : NULL)) != DYNEM_OK) return st;
    }
    if (stats) give_stats(&s, stats, stats_n);
    return DYNEM_OK;
}

/* ---------------------------------------------------------------- metrics */

/* Solid-angle-weighted sums over the texels known in both, in double, row by row. */
typedef struct moments {
    double w, wt, wboth;       /* solid angle: both, truth */
    double mx[3], my[3];       /* weighted means */
    double sxx[3], syy[3], sxy[3];
    uint64_t n;
} moments;

static void weighted_means(const dynem_em_view* a, const dynem_em_view* b, moments* m)
{
    const int W = a->width, H = a->height;
    double sx[3] = {0}, sy[3] = {0};
    for (int v = 0; v < H; ++v) {
        const double w = row_solid_angle(W, H, v);
        double rx[3] = {0}, ry[3] = {0};
        uint32_t both = 0, truth = 0;
        for (int u = 0; u < W; ++u) {
            const size_t i = (size_t)v * W + u;
            truth += b->known[i] != 0;
            if (!a->known[i] || !b->known[i]) continue;
            both++;
            for (int c = 0; c < 3; ++c) rx[c] += a->colour[3 * i + c], ry[c] += b->colour[3 * i + c];
        }
        m->wboth += w * both, m->wt += w * truth, m->n += both;
        for (int c = 0; c < 3; ++c) sx[c] += w * rx[c], sy[c] += w * ry[c];
    }
    for (int c = 0; c < 3; ++c) m->mx[c] = sx[c] / m->wboth, m->my[c] = sy[c] / m->wboth;
}

/* Second pass about the means (no cancellation of large sums). */
static void weighted_products(const dynem_em_view* a, const dynem_em_view* b, moments* m)
{
    const int W = a->width, H = a->height;
    for (int v = 0; v < H; ++v) {
        const double w = row_solid_angle(W, H, v);
        double xx[3] = {0}, yy[3] = {0}, xy[3] = {0};
        for (int u = 0; u < W; ++u) {
            const size_t i = (size_t)v * W + u;
            if (!a->known[i] || !b->known[i]) continue;
            for (int c = 0; c < 3; ++c) {
                const double x = a->colour[3 * i + c] - m->mx[c], y = b->colour[3 * i + c] - m->my[c];
                xx[c] += x * x, yy[c] += y * y, xy[c] += x * y;
            }
        }
        for (int c = 0; c < 3; ++c) m->sxx[c] += w * xx[c], m->syy[c] += w * yy[c], m->sxy[c] += w * xy[c];
    }
}

dynem_status dynem_em_compare(const dynem_em_view* em, const dynem_em_view* truth, dynem_em_metrics* out)
{
    const char* fn = "dynem_em_compare";
    dynem_status st;
    if ((st = check_view(em, fn, "em", 0)) != DYNEM_OK || (st = check_view(truth, fn, "truth", 0)) != DYNEM_OK)
        return st;
    if (!out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: out is NULL", fn);
    if (em->width != truth->width || em->height != truth->height)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: em is %d x %d, truth %d x %d", fn, em->width,
                           em->height, truth->width, truth->height);
    size_t n;
    if ((st = dynem__caller_struct_size(NULL, out, sizeof *out, "dynem_em_metrics", &n)) != DYNEM_OK) return st;
    moments m = {0};
    weighted_means(em, truth, &m);
    dynem_em_metrics r = {.struct_size = (uint32_t)n, .overlap_sr = m.wboth};
    r.data_loss = m.wt > 0 ? 1 - m.wboth / m.wt : NAN;
    r.correlation = NAN;
    for (int c = 0; c < 3; ++c) r.correlation_rgb[c] = NAN;
    if (m.n >= 2) {
        weighted_products(em, truth, &m);
        double sum = 0;
        for (int c = 0; c < 3; ++c) {
            const double den = sqrt(m.sxx[c] * m.syy[c]);
            r.correlation_rgb[c] = den > 0 ? m.sxy[c] / den : NAN;
            sum += r.correlation_rgb[c];
        }
        r.correlation = sum / 3;
    }
    memcpy(out, &r, n);
    return DYNEM_OK;
}
