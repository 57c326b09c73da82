/* test_sh_project.c — EM projection: fast separable path vs direct double reference,
 * missing-texel fill vs brute-force nearest search, constants, deltas, float accuracy,
 * incremental drift, bad input. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dynem/sh.h"
#include "sh_internal.h"
#include "sh_test_util.h"

/* These tests check the fill and the projection with skipped texels left black
 * (DYNEM_SH_UNSEEN_ZERO); the unseen policies are test_sh_unseen.c's. */
static dynem_sh_projector* make(int W, int H, int B, int radius, int incremental)
{
    dynem_sh_projector* p = NULL;
    dynem_sh_projector_desc d = {.width = W, .height = H, .bands = B, .fill_radius = radius, .incremental = incremental,
                                 .resync_interval = 1 << 30, .resync_drift = 1e300, .level = 1,
                                 .unseen = DYNEM_SH_UNSEEN_ZERO};
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_OK);
    return p;
}

static float* random_em(int W, int H, uint64_t seed)
{
    float* rgb = malloc(sizeof(float) * 3 * W * H);
    for (int i = 0; i < 3 * W * H; ++i) rgb[i] = (float)(tu_uniform(&seed) * 4.0);
    return rgb;
}

static void test_constant_radiance(void** state)
{
    (void)state;
    enum { W = 256, H = 128, B = 5 };
    float* rgb = malloc(sizeof(float) * 3 * W * H);
    for (int i = 0; i < 3 * W * H; ++i) rgb[i] = 1.0f;
    dynem_sh_projector* p = make(W, H, B, 0, 0);
    float c[B * B][3];
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, NULL), c), DYNEM_OK);
    assert_true(fabs(c[0][0] - 2 * sqrt(TPI)) < 1e-6); /* ∫ Y00 dΩ = 4π / (2√π) */
    uint64_t s = 3;
    double worst = 0;
    for (int k = 0; k < 200; ++k) {
        float n[3] = {(float)(tu_uniform(&s) - .5), (float)(tu_uniform(&s) - .5), (float)(tu_uniform(&s) - .5)}, e[3];
        if (k == 0) n[0] = 0, n[1] = 1, n[2] = 0;
        assert_int_equal(dynem_sh_irradiance(B, (const float (*)[3])c, n, e), DYNEM_OK);
        for (int ch = 0; ch < 3; ++ch) worst = fmax(worst, fabs(e[ch] - TPI) / TPI);
    }
    /* only the midpoint rule in θ keeps Σ P_l ≠ 0: O((π/H)²) */
    printf("constant radiance 1, %dx%d, %d bands: max |E − π|/π = %.2g\n", W, H, B, worst);
    assert_true(worst < 1e-4);
    dynem_sh_stats st;
    assert_int_equal(dynem_sh_projector_stats(p, &st), DYNEM_OK);
    assert_true(fabs(st.covered_solid_angle - 4 * TPI) < 1e-9);
    assert_int_equal(st.sources, W * H);
    dynem_sh_projector_destroy(p);
    free(rgb);
}

/* Brute-force fill: nearest source (|dv| + wrapped |du|) within R, ties to smallest index. */
static void brute_fill(int W, int H, int R, const float* rgb, const uint8_t* known, float* out, int* skipped)
{
    *skipped = 0;
    for (int v = 0; v < H; ++v)
        for (int u = 0; u < W; ++u) {
            int g = v * W + u;
            const float* c = rgb + 3 * g;
            int src = (!known || known[g]) && c[0] >= 0 && c[1] >= 0 && c[2] >= 0 && isfinite(c[0]) &&
                      isfinite(c[1]) && isfinite(c[2]);
            if (src) {
                memcpy(out + 3 * g, c, 12);
                continue;
            }
            int best = -1, bd = R + 1;
            for (int vv = 0; vv < H; ++vv)
                for (int uu = 0; uu < W; ++uu) {
                    int h = vv * W + uu;
                    const float* cc = rgb + 3 * h;
                    if ((known && !known[h]) || !(cc[0] >= 0 && cc[1] >= 0 && cc[2] >= 0 && isfinite(cc[0]) &&
                                                  isfinite(cc[1]) && isfinite(cc[2])))
                        continue;
                    int du = abs(uu - u);
                    if (W - du < du) du = W - du;
                    int dd = abs(vv - v) + du;
                    if (dd < bd) bd = dd, best = h; /* scan order = index order: first is smallest */
                }
            if (best >= 0) memcpy(out + 3 * g, rgb + 3 * best, 12);
            else memset(out + 3 * g, 0, 12), ++*skipped;
        }
}

static void holey(int W, int H, float* rgb, uint8_t* known, uint64_t seed)
{
    /* blobs of missing texels plus scattered NaN / Inf / negative texels */
    for (int i = 0; i < W * H; ++i) known[i] = 1;
    for (int b = 0; b < 6; ++b) {
        int cu = (int)(tu_uniform(&seed) * W), cv = (int)(tu_uniform(&seed) * H), r = 2 + (int)(tu_uniform(&seed) * 9);
        for (int v = cv - r; v <= cv + r; ++v)
            for (int du = -r; du <= r; ++du)
                if (v >= 0 && v < H) known[v * W + ((cu + du) % W + W) % W] = 0;
    }
    for (int v = 0; v < H / 4; ++v) /* a big unknown cap: some texels beyond any radius */
        for (int u = 0; u < W; ++u) known[v * W + u] = 0;
    known[H / 2 * W + 3] = known[H / 2 * W + 9] = known[H / 3 * W + 11] = 1;
    rgb[3 * (H / 2 * W + 3)] = NAN;
    rgb[3 * (H / 2 * W + 9) + 1] = INFINITY;
    rgb[3 * (H / 3 * W + 11) + 2] = -1.0f;
}

static void test_fast_matches_reference_with_fill(void** state)
{
    (void)state;
    enum { W = 61, H = 47, B = 6, R = 7 };
    float* rgb = random_em(W, H, 11);
    uint8_t known[W * H];
    holey(W, H, rgb, known, 5);
    float filled[W * H * 3];
    int skipped;
    brute_fill(W, H, R, rgb, known, filled, &skipped);
    assert_true(skipped > 0);
    double ref[B * B][3], ref2[B * B][3];
    dynem_sh_stats rs, fs;
    assert_int_equal(dynem__sh_project_reference_policy(W, H, B, R, DYNEM_SH_UNSEEN_ZERO, rgb, known, ref, &rs),
                     DYNEM_OK);
    assert_int_equal(dynem_sh_project_reference(W, H, B, -1, filled, NULL, ref2, NULL), DYNEM_OK);
    for (int i = 0; i < B * B; ++i)
        for (int c = 0; c < 3; ++c) assert_true(fabs(ref[i][c] - ref2[i][c]) < 1e-12);
    dynem_sh_projector* p = make(W, H, B, R, 0);
    float got[B * B][3];
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), got), DYNEM_OK);
    assert_true(tu_rel_dev_fd(B * B, (const float (*)[3])got, (const double (*)[3])ref) < 1e-6);
    assert_int_equal(dynem_sh_projector_stats(p, &fs), DYNEM_OK);
    assert_int_equal(fs.skipped, (uint64_t)skipped);
    assert_int_equal(fs.invalid, 3);
    assert_int_equal(fs.sources + fs.filled + fs.skipped, W * H);
    assert_int_equal(rs.filled, fs.filled);
    assert_true(fs.covered_solid_angle < 4 * TPI - 0.1);
    /* no NaN leaks */
    for (int i = 0; i < B * B; ++i)
        for (int c = 0; c < 3; ++c) assert_true(isfinite(got[i][c]));
    dynem_sh_projector_destroy(p);
    free(rgb);
}

static void test_texel_delta(void** state)
{
    (void)state;
    /* One bright texel: coefficients = V · dΩ · Y(centre), i.e. a directional light of
     * intensity V·dΩ; its irradiance is the analytic clamped-cosine series. */
    enum { W = 96, H = 48, B = 8 };
    float* rgb = calloc(3 * W * H, sizeof(float));
    int u = 37, v = 13;
    rgb[3 * (v * W + u)] = rgb[3 * (v * W + u) + 1] = rgb[3 * (v * W + u) + 2] = 1000.0f;
    dynem_sh_projector* p = make(W, H, B, -1, 0);
    float c[B * B][3];
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, NULL), c), DYNEM_OK);
    double d[3], y[B * B];
    tu_texel_dir(W, H, u, v, d);
    double dw = (2 * TPI / W) * (cos(TPI * v / H) - cos(TPI * (v + 1) / H)), C = 1000.0 * dw;
    dynem_sh_eval_basis_d(B, d, y);
    for (int i = 0; i < B * B; ++i) assert_true(fabs(c[i][0] - C * y[i]) < 1e-5 * C);
    /* irradiance vs Σ_l Â_l (2l+1)/(4π) P_l(n·d) C, Legendre by the 3-term recurrence */
    uint64_t s = 9;
    for (int k = 0; k < 50; ++k) {
        double n[3] = {tu_uniform(&s) - .5, tu_uniform(&s) - .5, tu_uniform(&s) - .5};
        double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        float nf[3] = {(float)(n[0] / len), (float)(n[1] / len), (float)(n[2] / len)}, e[3];
        double x = (nf[0] * d[0] + nf[1] * d[1] + nf[2] * d[2]);
        double p0 = 1, p1 = x, ref = C * (dynem_sh_cosine_lobe(0) / (4 * TPI) + dynem_sh_cosine_lobe(1) * 3 / (4 * TPI) * x);
        for (int l = 2; l < B; ++l) {
            double p2 = ((2 * l - 1) * x * p1 - (l - 1) * p0) / l;
            ref += C * dynem_sh_cosine_lobe(l) * (2 * l + 1) / (4 * TPI) * p2;
            p0 = p1, p1 = p2;
        }
        assert_int_equal(dynem_sh_irradiance(B, (const float (*)[3])c, nf, e), DYNEM_OK);
        assert_true(fabs(e[0] - ref) < 1e-5 * C);
    }
    dynem_sh_projector_destroy(p);
    free(rgb);
}

static void test_float_accumulation_4000x2000(void** state)
{
    (void)state;
    enum { W = 4000, H = 2000, B = 5 };
    float* rgb = malloc(sizeof(float) * 3 * W * H);
    /* smooth sky + a few bright spots: a realistic dynamic range (1e-2 … 1e3) */
    uint64_t s = 77;
    for (int v = 0; v < H; ++v)
        for (int u = 0; u < W; ++u) {
            double d[3];
            tu_texel_dir(W, H, u, v, d);
            float base = (float)(0.5 + 0.4 * d[1] + 0.1 * d[0]);
            for (int c = 0; c < 3; ++c) rgb[3 * (v * W + u) + c] = base * (float)(0.8 + 0.4 * tu_uniform(&s));
        }
    for (int k = 0; k < 20; ++k) rgb[3 * (int)(tu_uniform(&s) * W * H)] = 1000.0f;
    dynem_sh_projector* p = make(W, H, B, 0, 0);
    float got[B * B][3];
    double ref[B * B][3];
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, NULL), got), DYNEM_OK);
    assert_int_equal(dynem_sh_project_reference(W, H, B, 0, rgb, NULL, ref, NULL), DYNEM_OK);
    double dev = tu_rel_dev_fd(B * B, (const float (*)[3])got, (const double (*)[3])ref);
    printf("4000x2000 float vs double: max_rel_dev %.3g\n", dev);
    assert_true(dev <= 1e-6);
    dynem_sh_projector_destroy(p);
    free(rgb);
}

/* ---- incremental ------------------------------------------------------------------- */

/* A synthetic "depth frame footprint": a random rectangle-ish blob of texels whose colour
 * and known flag change. */
static size_t frame_changes(int W, int H, float* rgb, uint8_t* known, uint32_t* idx, uint64_t* s, int max_r)
{
    int cu = (int)(tu_uniform(s) * W), cv = (int)(tu_uniform(s) * H);
    int ru = 1 + (int)(tu_uniform(s) * max_r), rv = 1 + (int)(tu_uniform(s) * max_r);
    int mode = (int)(tu_uniform(s) * 4); /* 0: learn, 1: forget, 2,3: recolour */
    size_t n = 0;
    for (int v = cv - rv; v <= cv + rv; ++v) {
        if (v < 0 || v >= H) continue;
        for (int du = -ru; du <= ru; ++du) {
            uint32_t g = (uint32_t)(v * W + ((cu + du) % W + W) % W);
            if (tu_uniform(s) < 0.2) continue; /* ragged footprint */
            idx[n++] = g;
            if (mode == 1) known[g] = 0;
            else known[g] = 1;
            for (int c = 0; c < 3; ++c) rgb[3 * g + c] = (float)(tu_uniform(s) * 3.0);
            if (tu_uniform(s) < 0.001) rgb[3 * g] = NAN;
        }
    }
    if (n) idx[n++] = idx[0]; /* a duplicate */
    return n;
}

static void test_incremental_drift_10000_frames(void** state)
{
    (void)state;
    enum { W = 96, H = 48, B = 5, R = 6, FRAMES = 10000 };
    float* rgb = random_em(W, H, 21);
    uint8_t* known = malloc(W * H);
    memset(known, 0, W * H);
    for (int i = 0; i < W * H / 2; ++i) known[i] = 1;
    uint32_t* idx = malloc(sizeof(uint32_t) * W * H * 2);
    dynem_sh_projector* p = make(W, H, B, R, 1);
    dynem_sh_projector* full = make(W, H, B, R, 0);
    float inc[B * B][3], ref[B * B][3];
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), inc), DYNEM_OK);
    uint64_t s = 1234;
    double worst = 0;
    for (int f = 0; f < FRAMES; ++f) {
        size_t n = frame_changes(W, H, rgb, known, idx, &s, 8);
        assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), idx, n, inc), DYNEM_OK);
        if (f % 500 == 499 || f == FRAMES - 1) {
            assert_int_equal(dynem_sh_projector_project(full, TU_EM(W, H, rgb, known), ref), DYNEM_OK);
            double num = 0, den = 0;
            for (int i = 0; i < B * B; ++i)
                for (int c = 0; c < 3; ++c) num = fmax(num, fabs(inc[i][c] - ref[i][c])), den = fmax(den, fabs(ref[i][c]));
            worst = fmax(worst, num / den);
            dynem_sh_stats a, b;
            dynem_sh_projector_stats(p, &a), dynem_sh_projector_stats(full, &b);
            assert_int_equal(a.sources, b.sources);
            assert_int_equal(a.filled, b.filled);
            assert_int_equal(a.skipped, b.skipped);
            assert_int_equal(a.invalid, b.invalid);
            assert_true(fabs(a.covered_solid_angle - b.covered_solid_angle) < 1e-9);
        }
    }
    dynem_sh_stats st;
    dynem_sh_projector_stats(p, &st);
    assert_int_equal(st.resyncs, 0); /* no resync: this is the raw drift */
    printf("incremental drift after %d frames: %.3g\n", FRAMES, worst);
    assert_true(worst <= 1e-6);
    dynem_sh_projector_destroy(p);
    dynem_sh_projector_destroy(full);
    free(rgb), free(known), free(idx);
}

static void test_incremental_wide_changes_and_resync(void** state)
{
    (void)state;
    /* changes that straddle the seam and span the whole width, default radius 50 */
    enum { W = 160, H = 90, B = 4 };
    float* rgb = random_em(W, H, 5);
    uint8_t* known = calloc(W * H, 1);
    for (int i = 0; i < W * H; i += 7) known[i] = 1;
    dynem_sh_projector* p = NULL;
    dynem_sh_projector_desc d = {.width = W, .height = H, .bands = B, .incremental = 1, .resync_interval = 5,
                                 .level = 1, .unseen = DYNEM_SH_UNSEEN_ZERO};
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_OK);
    dynem_sh_projector* full = make(W, H, B, 0, 0);
    float inc[B * B][3], ref[B * B][3];
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), inc), DYNEM_OK);
    uint32_t idx[2 * W];
    uint64_t s = 8;
    for (int f = 0; f < 12; ++f) {
        size_t n = 0;
        int v = (int)(tu_uniform(&s) * H);
        for (int u = 0; u < W; ++u)
            if (f % 3 == 0 ? (u < 5 || u > W - 6) : (u % 2 == 0)) {
                uint32_t g = (uint32_t)(v * W + u);
                known[g] = !known[g];
                rgb[3 * g] = (float)tu_uniform(&s);
                idx[n++] = g;
            }
        assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), idx, n, inc), DYNEM_OK);
        assert_int_equal(dynem_sh_projector_project(full, TU_EM(W, H, rgb, known), ref), DYNEM_OK);
        for (int i = 0; i < B * B; ++i)
            for (int c = 0; c < 3; ++c) assert_true(fabs(inc[i][c] - ref[i][c]) < 1e-5 * fabs(ref[0][0]));
    }
    dynem_sh_stats st;
    dynem_sh_projector_stats(p, &st);
    assert_int_equal(st.resyncs, 2); /* updates 5 and 10 */
    dynem_sh_projector_destroy(p);
    dynem_sh_projector_destroy(full);
    free(rgb), free(known);
}

/* Changes scattered over the whole EM (a device outside the site sees every direction)
 * with about half of the EM unknown in large patches: every frame learns, forgets and
 * recolours texels everywhere, so fill cells are cleared, re-grown and recoloured all
 * over the map. incremental == full projection (coefficients and counts) every frame. */
static void test_incremental_spread_changes_large_unknown(void** state)
{
    (void)state;
    enum { W = 128, H = 64, B = 5, R = 9, FRAMES = 120 };
    float* rgb = random_em(W, H, 41);
    uint8_t* known = malloc(W * H);
    uint64_t s = 99;
    for (int v = 0; v < H; ++v) /* unknown patches of 16×16 in a checkerboard: ~50 % */
        for (int u = 0; u < W; ++u) known[v * W + u] = ((u / 16) + (v / 16)) % 2 == 0;
    for (int v = 0; v < 12; ++v) /* and an unknown polar cap (never learned) beyond the radius */
        for (int u = 0; u < W; ++u) known[v * W + u] = 0;
    uint32_t* idx = malloc(sizeof(uint32_t) * W * H * 2);
    dynem_sh_projector* p = make(W, H, B, R, 1);
    dynem_sh_projector* full = make(W, H, B, R, 0);
    float inc[B * B][3], ref[B * B][3];
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), inc), DYNEM_OK);
    double worst = 0;
    for (int f = 0; f < FRAMES; ++f) {
        size_t n = 0;
        int k = 50 + (int)(tu_uniform(&s) * 400);
        for (int i = 0; i < k; ++i) { /* scattered single texels and short runs */
            uint32_t g = (uint32_t)(12 * W + tu_uniform(&s) * W * (H - 12));
            int run = 1 + (int)(tu_uniform(&s) * 6), mode = (int)(tu_uniform(&s) * 3);
            for (int r = 0; r < run; ++r) {
                uint32_t h = (g / W) * W + (g % W + (uint32_t)r) % W; /* runs wrap across the seam */
                idx[n++] = h;
                if (mode == 0) known[h] = 1;
                else if (mode == 1) known[h] = 0;
                for (int c = 0; c < 3; ++c) rgb[3 * h + c] = (float)(tu_uniform(&s) * 3.0);
                if (tu_uniform(&s) < 0.002) rgb[3 * h + 1] = NAN;
            }
        }
        if (f % 10 == 9) /* now and then a whole patch is forgotten or learned */
            for (int v = 20; v < 36; ++v)
                for (int u = 48; u < 64; ++u) known[v * W + u] = (uint8_t)(f % 20 == 9), idx[n++] = (uint32_t)(v * W + u);
        if (f % 40 == 19) /* and a quarter of the EM (update()'s whole-map path for big changes) */
            for (int v = 30; v < 62; ++v)
                for (int u = 70; u < 134; ++u) {
                    uint32_t h = (uint32_t)(v * W + u % W);
                    known[h] = (uint8_t)(f % 80 == 19), idx[n++] = h;
                }
        assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), idx, n, inc), DYNEM_OK);
        assert_int_equal(dynem_sh_projector_project(full, TU_EM(W, H, rgb, known), ref), DYNEM_OK);
        double num = 0, den = 0;
        for (int i = 0; i < B * B; ++i)
            for (int c = 0; c < 3; ++c) num = fmax(num, fabs(inc[i][c] - ref[i][c])), den = fmax(den, fabs(ref[i][c]));
        worst = fmax(worst, num / den);
        dynem_sh_stats a, b;
        dynem_sh_projector_stats(p, &a), dynem_sh_projector_stats(full, &b);
        assert_int_equal(a.sources, b.sources);
        assert_int_equal(a.filled, b.filled);
        assert_int_equal(a.skipped, b.skipped);
        assert_int_equal(a.invalid, b.invalid);
        assert_true(a.filled > 0 && a.skipped > 0);
        assert_true(fabs(a.covered_solid_angle - b.covered_solid_angle) < 1e-9);
    }
    /* the full projection's fill itself against the brute-force nearest search */
    float* filled = malloc(sizeof(float) * 3 * W * H);
    int skipped;
    brute_fill(W, H, R, rgb, known, filled, &skipped);
    double bref[B * B][3];
    assert_int_equal(dynem_sh_project_reference(W, H, B, -1, filled, NULL, bref, NULL), DYNEM_OK);
    assert_true(tu_rel_dev_fd(B * B, (const float (*)[3])inc, (const double (*)[3])bref) < 1e-6);
    dynem_sh_stats a;
    dynem_sh_projector_stats(p, &a);
    assert_int_equal(a.skipped, (uint64_t)skipped);
    printf("spread changes, ~50 %% unknown: incremental vs full max rel dev %.3g\n", worst);
    assert_true(worst <= 1e-6);
    dynem_sh_projector_destroy(p);
    dynem_sh_projector_destroy(full);
    free(rgb), free(known), free(idx), free(filled);
}

/* Tiny and odd sizes (W = 1, 2: a texel is its own or its only neighbour's neighbour
 * across the seam): the separable fill and the incremental repair against brute force. */
static void test_fill_tiny_sizes(void** state)
{
    (void)state;
    static const int Ws[] = {1, 2, 3, 5, 8, 9, 17}, Hs[] = {1, 2, 3, 7};
    uint64_t s = 5;
    for (size_t wi = 0; wi < sizeof Ws / sizeof *Ws; ++wi)
        for (size_t hi = 0; hi < sizeof Hs / sizeof *Hs; ++hi)
            for (int R = 1; R <= 3; ++R) {
                int W = Ws[wi], H = Hs[hi], B = 3;
                float* rgb = random_em(W, H, s++);
                uint8_t* known = malloc((size_t)W * H);
                float* filled = malloc(sizeof(float) * 3 * W * H);
                uint32_t* idx = malloc(sizeof(uint32_t) * W * H);
                for (int i = 0; i < W * H; ++i) known[i] = tu_uniform(&s) < 0.4;
                dynem_sh_projector* p = make(W, H, B, R, 1);
                float inc[9][3];
                assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), inc), DYNEM_OK);
                for (int f = 0; f < 6; ++f) {
                    if (f > 0) { /* flip a few texels */
                        size_t n = 0;
                        for (int i = 0; i < W * H; ++i)
                            if (tu_uniform(&s) < 0.3) {
                                known[i] = !known[i];
                                rgb[3 * i] = (float)tu_uniform(&s);
                                idx[n++] = (uint32_t)i;
                            }
                        assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), idx, n, inc), DYNEM_OK);
                    }
                    int skipped;
                    brute_fill(W, H, R, rgb, known, filled, &skipped);
                    double ref[9][3], bref[9][3];
                    dynem_sh_stats rs, ps;
                    assert_int_equal(dynem__sh_project_reference_policy(W, H, B, R, DYNEM_SH_UNSEEN_ZERO, rgb, known, ref, &rs),
                     DYNEM_OK);
                    assert_int_equal(dynem_sh_project_reference(W, H, B, -1, filled, NULL, bref, NULL), DYNEM_OK);
                    for (int i = 0; i < B * B; ++i)
                        for (int c = 0; c < 3; ++c) {
                            assert_true(fabs(ref[i][c] - bref[i][c]) <= 1e-12);
                            assert_true(fabs(inc[i][c] - bref[i][c]) <= 1e-5 * (1 + fabs(bref[0][0])));
                        }
                    dynem_sh_projector_stats(p, &ps);
                    assert_int_equal(ps.skipped, (uint64_t)skipped);
                    assert_int_equal(rs.skipped, (uint64_t)skipped);
                }
                dynem_sh_projector_destroy(p);
                free(rgb), free(known), free(filled), free(idx);
            }
}

/* Radii on both sides of 127 (incremental projectors keep the fill labels as int8 offsets
 * up to 127, absolute indices above) with sparse sources, so fills reach the full radius,
 * across the seam and over many rows: incremental == fresh projection every frame. */
static void test_incremental_large_radii(void** state)
{
    (void)state;
    enum { W = 300, H = 150, B = 4 };
    static const int radii[] = {126, 127, 128, 200};
    for (size_t ri = 0; ri < sizeof radii / sizeof *radii; ++ri) {
        int R = radii[ri];
        float* rgb = random_em(W, H, 70 + ri);
        uint8_t* known = malloc(W * H);
        uint64_t s = 700 + ri;
        for (int i = 0; i < W * H; ++i) known[i] = tu_uniform(&s) < 0.002;
        uint32_t* idx = malloc(sizeof(uint32_t) * W * H);
        dynem_sh_projector* p = make(W, H, B, R, 1);
        dynem_sh_projector* full = make(W, H, B, R, 0);
        float inc[B * B][3], ref[B * B][3];
        assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), inc), DYNEM_OK);
        for (int f = 0; f < 12; ++f) {
            size_t n = 0;
            for (int k = 0; k < 40; ++k) { /* sources come, go and change colour, near the seam too */
                uint32_t g = (uint32_t)(tu_uniform(&s) * W * H);
                if (k % 4 == 0) g = (g / W) * W + (uint32_t)(k % 8 == 0 ? 0 : W - 1);
                known[g] = tu_uniform(&s) < 0.6;
                rgb[3 * g + 1] = (float)tu_uniform(&s);
                idx[n++] = g;
            }
            assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), idx, n, inc), DYNEM_OK);
            assert_int_equal(dynem_sh_projector_project(full, TU_EM(W, H, rgb, known), ref), DYNEM_OK);
            for (int i = 0; i < B * B; ++i)
                for (int c = 0; c < 3; ++c) assert_true(fabs(inc[i][c] - ref[i][c]) <= 1e-5 * fabs(ref[0][0]));
            dynem_sh_stats a, b;
            dynem_sh_projector_stats(p, &a), dynem_sh_projector_stats(full, &b);
            assert_int_equal(a.sources, b.sources);
            assert_int_equal(a.filled, b.filled);
            assert_int_equal(a.skipped, b.skipped);
            assert_true(b.filled > (uint64_t)W * H / 2); /* the fills do reach far */
        }
        dynem_sh_projector_destroy(p);
        dynem_sh_projector_destroy(full);
        free(rgb), free(known), free(idx);
    }
}

static void test_incremental_without_fill(void** state)
{
    (void)state;
    enum { W = 50, H = 30, B = 6 };
    float* rgb = random_em(W, H, 31);
    uint8_t* known = malloc(W * H);
    memset(known, 1, W * H);
    uint32_t* idx = malloc(sizeof(uint32_t) * W * H * 2);
    dynem_sh_projector* p = make(W, H, B, -1, 1);
    dynem_sh_projector* full = make(W, H, B, -1, 0);
    float inc[B * B][3], ref[B * B][3];
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), inc), DYNEM_OK);
    uint64_t s = 77;
    for (int f = 0; f < 2000; ++f) {
        size_t n = frame_changes(W, H, rgb, known, idx, &s, 5);
        assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), idx, n, inc), DYNEM_OK);
    }
    assert_int_equal(dynem_sh_projector_project(full, TU_EM(W, H, rgb, known), ref), DYNEM_OK);
    for (int i = 0; i < B * B; ++i)
        for (int c = 0; c < 3; ++c) assert_true(fabs(inc[i][c] - ref[i][c]) <= 1e-6 * fabs(ref[0][0]));
    dynem_sh_stats a, b;
    dynem_sh_projector_stats(p, &a), dynem_sh_projector_stats(full, &b);
    assert_int_equal(a.skipped, b.skipped);
    assert_int_equal(a.filled, 0);
    dynem_sh_projector_destroy(p);
    dynem_sh_projector_destroy(full);
    free(rgb), free(known), free(idx);
}

static void test_bad_input(void** state)
{
    (void)state;
    dynem_sh_projector* p = NULL;
    dynem_sh_projector_desc d = {.width = 0, .height = 10};
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(p);
    d = (dynem_sh_projector_desc){.width = 10, .height = 10, .bands = 17};
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_ERROR_INVALID_ARGUMENT);
    d = (dynem_sh_projector_desc){.width = 70000, .height = 10};
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_ERROR_INVALID_ARGUMENT);
    d = (dynem_sh_projector_desc){.struct_size = sizeof d + 8, .width = 10, .height = 10};
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_ERROR_UNSUPPORTED);
    assert_int_equal(dynem_sh_projector_create(NULL, &p), DYNEM_ERROR_INVALID_ARGUMENT);
    enum { W = 8, H = 4 };
    p = make(W, H, 3, 0, 0);
    float rgb[W * H * 3] = {0}, c[9][3];
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, NULL, NULL), c), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_true(strstr(dynem_last_error(), "colour") != NULL);
    assert_int_equal(dynem_sh_projector_project(p, NULL, c), DYNEM_ERROR_INVALID_ARGUMENT);
    /* a view of another size than the projector's: named, both ways round */
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H + 1, rgb, NULL), c), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_true(strstr(dynem_last_error(), "8x5") != NULL && strstr(dynem_last_error(), "8x4") != NULL);
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W - 1, H, rgb, NULL), c), DYNEM_ERROR_INVALID_ARGUMENT);
    uint32_t idx[1] = {0};
    assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, NULL), idx, 1, c), DYNEM_ERROR_STATE);
    dynem_sh_projector_destroy(p);
    p = make(W, H, 3, 0, 1);
    assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, NULL), idx, 1, c), DYNEM_ERROR_STATE); /* before project */
    /* all NaN: every texel invalid, zero coefficients, no poison */
    for (int i = 0; i < 96; ++i) rgb[i] = NAN;
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, NULL), c), DYNEM_OK);
    for (int i = 0; i < 9; ++i) assert_true(c[i][0] == 0.0f);
    dynem_sh_stats st;
    dynem_sh_projector_stats(p, &st);
    assert_int_equal(st.invalid, 32);
    assert_int_equal(st.skipped, 32);
    float before[9][3];
    memcpy(before, c, sizeof c);
    idx[0] = 32;
    assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, NULL), idx, 1, c), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_true(strstr(dynem_last_error(), "outside") != NULL);
    assert_memory_equal(before, c, sizeof c);
    assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, NULL), NULL, 1, c), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_projector_update(p, NULL, idx, 0, c), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, NULL, NULL), idx, 0, c), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_projector_update(p, TU_EM(2 * W, H, rgb, NULL), idx, 0, c), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_memory_equal(before, c, sizeof c); /* a refused call leaves the output alone */
    dynem_sh_projector_destroy(p);
    dynem_sh_projector_destroy(NULL);
}

/* Radiance near FLT_MAX: the float row sums (and c00 = 2√π·L itself) overflow. The
 * projector fails with DYNEM_ERROR_OVERFLOW and writes nothing (never Inf); up to
 * DYNEM_SH_MAX_RADIANCE the coefficients are finite and right (constant L: c00 = 2√π L). */
static void test_huge_radiance(void** state)
{
    (void)state;
    enum { W = 64, H = 32 };
    static float rgb[W * H * 3];
    float c[9][3];
    for (int incremental = 0; incremental < 2; ++incremental) {
        dynem_sh_projector* p = make(W, H, 3, 0, incremental);
        for (int i = 0; i < W * H * 3; ++i) rgb[i] = 3e38f;
        for (int i = 0; i < 9; ++i) c[i][0] = c[i][1] = c[i][2] = -7.0f;
        assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, NULL), c), DYNEM_ERROR_OVERFLOW);
        assert_true(strstr(dynem_last_error(), "too large") != NULL);
        for (int i = 0; i < 9; ++i) assert_true(c[i][0] == -7.0f && c[i][2] == -7.0f);
        for (int i = 0; i < W * H * 3; ++i) rgb[i] = (float)DYNEM_SH_MAX_RADIANCE;
        assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, NULL), c), DYNEM_OK);
        double want = 2.0 * sqrt(3.14159265358979323846) * DYNEM_SH_MAX_RADIANCE;
        for (int ch = 0; ch < 3; ++ch) assert_true(fabs(c[0][ch] / want - 1.0) < 1e-5);
        for (int i = 1; i < 9; ++i) assert_true(isfinite(c[i][0]) && fabs(c[i][0]) < 1e-2 * want);
        if (incremental) { /* an update that overflows drops the state: update needs a project() */
            uint32_t all[W * H];
            for (uint32_t i = 0; i < W * H; ++i) all[i] = i, rgb[3 * i] = 3e38f;
            assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, NULL), all, W * H, c), DYNEM_ERROR_OVERFLOW);
            for (int ch = 0; ch < 3; ++ch) assert_true(fabs(c[0][ch] / want - 1.0) < 1e-5); /* unchanged */
            assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, NULL), all, 1, c), DYNEM_ERROR_STATE);
        }
        dynem_sh_projector_destroy(p);
    }
    /* the fill radius limit the header documents */
    dynem_sh_projector* p = NULL;
    dynem_sh_projector_desc d = {.width = 8, .height = 4, .fill_radius = 255};
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_ERROR_INVALID_ARGUMENT);
    d.fill_radius = 254;
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_OK);
    dynem_sh_projector_destroy(p);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_constant_radiance),
        cmocka_unit_test(test_fast_matches_reference_with_fill),
        cmocka_unit_test(test_texel_delta),
        cmocka_unit_test(test_float_accumulation_4000x2000),
        cmocka_unit_test(test_incremental_drift_10000_frames),
        cmocka_unit_test(test_incremental_wide_changes_and_resync),
        cmocka_unit_test(test_incremental_spread_changes_large_unknown),
        cmocka_unit_test(test_fill_tiny_sizes),
        cmocka_unit_test(test_incremental_large_radii),
        cmocka_unit_test(test_incremental_without_fill),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_huge_radiance),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
