/* test_sh_coarse.c — the coarse level of the SH projector (desc.level = 2^k, sh.h):
 * projection against a brute-force double reference of the coarse definition (fine
 * coverage by exhaustive nearest-source search, cells, nearest-cell fill), incremental
 * update (and update budget) against a projection from scratch of the final EM, the
 * error against the exact path on a real HDR probe with holes, level resolution, bad input. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dynem/image.h"
#include "dynem/session.h"
#include "dynem/sh.h"
#include "sh_test_util.h"
#include "synth.h"

/* ---- the reference: the coarse definition of sh.h, by brute force in double ---------- */

static int ref_source(const float* rgb, const uint8_t* known, int g)
{
    const float* c = rgb + 3 * g;
    return (!known || known[g]) && isfinite(c[0]) && isfinite(c[1]) && isfinite(c[2]) && c[0] >= 0 && c[1] >= 0 &&
           c[2] >= 0;
}

static int wrap_dist(int du, int n)
{
    du = abs(du);
    return du < n - du ? du : n - du;
}

/* Coefficients (bands² RGB, double) of the coarse definition: fine texel covered = a
 * source, or within L1 distance R of one (exhaustive search); cell with a source: below;
 * cell without: the covered fraction times the fill colour of the nearest cell with a
 * source (cell L1 distance, ties to the smallest index).
 * R < 0: no fill, a cell's value is the sum of its sources' w·c over its solid angle. */
static void coarse_reference(int W, int H, int f, int R, int B, const float* rgb, const uint8_t* known,
                             double (*out)[3])
{
    int cw = W / f, chh = H / f, nc = cw * chh;
    double* w = malloc(sizeof(double) * H);
    for (int v = 0; v < H; ++v) w[v] = (2 * TPI / W) * (cos(TPI * v / H) - cos(TPI * (v + 1) / H));
    uint8_t* src = malloc((size_t)W * H);
    uint8_t* cov = calloc((size_t)W * H, 1);
    for (int g = 0; g < W * H; ++g) src[g] = (uint8_t)ref_source(rgb, known, g);
    for (int g = 0; g < W * H; ++g) {
        if (src[g] || R < 0) {
            cov[g] = src[g];
            continue;
        }
        for (int s = 0; s < W * H && !cov[g]; ++s)
            if (src[s] && abs(s / W - g / W) + wrap_dist(s % W - g % W, W) <= R) cov[g] = 1;
    }
    /* fill colour of a cell with sources: the mean of its edge sources (a 4-neighbour is
     * not a source), of all its sources if none is; its own value: sources at their
     * colour, its other texels at the fill colour */
    double (*fillc)[3] = calloc((size_t)nc, sizeof *fillc), (*val)[3] = calloc((size_t)nc, sizeof *val);
    double* phi = calloc((size_t)nc, sizeof *phi);
    uint8_t* has = calloc((size_t)nc, 1);
    for (int c = 0; c < nc; ++c) {
        int cu = c % cw, cv = c / cw;
        double s[3] = {0, 0, 0}, e[3] = {0, 0, 0}, ws = 0, we = 0, wc = 0, om = 0;
        for (int j = 0; j < f; ++j)
            for (int i = 0; i < f; ++i) {
                int v = cv * f + j, u = cu * f + i, g = v * W + u;
                om += w[v];
                if (src[g]) {
                    int edge = (v > 0 && !src[g - W]) || (v + 1 < H && !src[g + W]) ||
                               !src[v * W + (u + W - 1) % W] || !src[v * W + (u + 1) % W];
                    for (int k = 0; k < 3; ++k) s[k] += w[v] * rgb[3 * g + k], e[k] += edge * w[v] * rgb[3 * g + k];
                    ws += w[v], we += edge * w[v];
                } else if (cov[g]) {
                    wc += w[v];
                }
            }
        has[c] = ws > 0;
        phi[c] = wc / om;
        if (!has[c]) continue;
        for (int k = 0; k < 3; ++k) {
            fillc[c][k] = we > 0 ? e[k] / we : s[k] / ws;
            val[c][k] = R < 0 ? s[k] / om : (s[k] + (om - ws) * fillc[c][k]) / om;
        }
    }
    int cr = (R + 2 * f - 2) / f;
    for (int c = 0; c < nc; ++c) {
        if (has[c]) continue;
        if (R < 0 || phi[c] == 0) continue;
        int best = -1, bd = 1 << 30;
        for (int s = 0; s < nc; ++s) {
            if (!has[s]) continue;
            int d = abs(s / cw - c / cw) + wrap_dist(s % cw - c % cw, cw);
            if (d < bd) bd = d, best = s;
        }
        assert_true(best >= 0 && bd <= cr); /* the definition's radius reaches every covered cell */
        for (int k = 0; k < 3; ++k) val[c][k] = phi[c] * fillc[best][k];
    }
    memset(out, 0, sizeof(double) * 3 * B * B);
    double y[DYNEM_SH_MAX_COEFFS];
    for (int c = 0; c < nc; ++c) {
        int cu = c % cw, cv = c / cw;
        double om = (2 * TPI / cw) * (cos(TPI * cv / chh) - cos(TPI * (cv + 1) / chh)), d[3];
        tu_texel_dir(cw, chh, cu, cv, d);
        dynem_sh_eval_basis_d(B, d, y);
        for (int i = 0; i < B * B; ++i)
            for (int k = 0; k < 3; ++k) out[i][k] += om * y[i] * val[c][k];
    }
    free(w), free(src), free(cov), free(fillc), free(val), free(phi), free(has);
}

/* ---- fixtures --------------------------------------------------------------------------- */

static float* random_em(int W, int H, uint64_t seed)
{
    float* rgb = malloc(sizeof(float) * 3 * W * H);
    for (int i = 0; i < 3 * W * H; ++i) rgb[i] = (float)(tu_uniform(&seed) * 4.0);
    return rgb;
}

/* Known in discs of random centres and radii (what an acquirer's EM looks like), plus
 * a few NaN and negative texels that are known but invalid. */
static uint8_t* blob_mask(int W, int H, int blobs, float* rgb, uint64_t seed)
{
    uint8_t* k = calloc((size_t)W * H, 1);
    for (int b = 0; b < blobs; ++b) {
        int cu = (int)(tu_uniform(&seed) * W), cv = (int)(tu_uniform(&seed) * H), r = 2 + (int)(tu_uniform(&seed) * 6);
        for (int v = cv - r; v <= cv + r; ++v)
            for (int du = -r; du <= r; ++du)
                if (v >= 0 && v < H && (v - cv) * (v - cv) + du * du <= r * r) k[v * W + ((cu + du) % W + W) % W] = 1;
    }
    for (int i = 0; i < 6; ++i) {
        int g = (int)(tu_uniform(&seed) * W * H);
        k[g] = 1, rgb[3 * g + (i % 3)] = i % 2 ? NAN : -1.0f;
    }
    return k;
}

static dynem_sh_projector* make(int W, int H, int B, int R, int level, int incremental, int budget)
{
    dynem_sh_projector* p = NULL;
    dynem_sh_projector_desc d = {.width = W, .height = H, .bands = B, .fill_radius = R, .incremental = incremental,
                                 .level = level, .update_budget = budget, .resync_interval = 1 << 30,
                                 .resync_drift = 1e300, .unseen = DYNEM_SH_UNSEEN_ZERO}; /* the definitions above */
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_OK);
    return p;
}

static double max_rel_ff(int n, const float (*a)[3], const float (*b)[3])
{
    double num = 0, den = 0;
    for (int i = 0; i < n; ++i)
        for (int c = 0; c < 3; ++c) num = fmax(num, fabs(a[i][c] - b[i][c])), den = fmax(den, fabs(b[i][c]));
    return den > 0 ? num / den : num;
}

/* ---- projection against the reference --------------------------------------------------- */

static void check_against_reference(int W, int H, int f, int R, int blobs, uint64_t seed)
{
    enum { B = 5 };
    float* rgb = random_em(W, H, seed);
    uint8_t* known = blob_mask(W, H, blobs, rgb, seed + 1);
    double ref[B * B][3];
    coarse_reference(W, H, f, R, B, rgb, known, ref);
    for (int inc = 0; inc < 2; ++inc) {
        dynem_sh_projector* p = make(W, H, B, R, f, inc, 0);
        float c[B * B][3];
        assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), c), DYNEM_OK);
        double dev = tu_rel_dev_fd(B * B, (const float(*)[3])c, (const double(*)[3])ref);
        if (dev > 2e-6) fprintf(stderr, "W %d H %d f %d R %d inc %d: dev %.3g\n", W, H, f, R, inc, dev);
        assert_true(dev <= 2e-6);
        dynem_sh_stats s;
        assert_int_equal(dynem_sh_projector_stats(p, &s), DYNEM_OK);
        assert_true(s.sources + s.filled + s.skipped == (uint64_t)(W / f) * (H / f)); /* cells: the level is in use */
        assert_true(s.sources > 0 && (R > 30 || s.skipped > 0));
        dynem_sh_projector_destroy(p);
    }
    free(rgb), free(known);
}

static void test_projection_matches_reference(void** state)
{
    (void)state;
    check_against_reference(64, 32, 4, 10, 6, 11);  /* holes wider than the radius: partial cells */
    check_against_reference(96, 48, 2, 7, 10, 12);
    check_against_reference(64, 32, 8, 14, 4, 13);  /* the largest factor radius 14 allows */
    check_against_reference(64, 32, 4, -1, 8, 14);  /* no fill */
    check_against_reference(40, 20, 4, 254, 2, 15); /* a radius larger than the EM */
}

/* ---- incremental update ----------------------------------------------------------------- */

/* One frame of changes: new sources in a new disc, recoloured sources, a few removed
 * sources (every third frame) and one invalid colour; the changed indices into idx. */
static size_t change_frame(int W, int H, float* rgb, uint8_t* known, int frame, uint64_t* s, uint32_t* idx)
{
    size_t n = 0;
    int cu = (int)(tu_uniform(s) * W), cv = (int)(tu_uniform(s) * H), r = 2 + (int)(tu_uniform(s) * 5);
    for (int v = cv - r; v <= cv + r; ++v)
        for (int du = -r; du <= r; ++du) {
            if (v < 0 || v >= H || (v - cv) * (v - cv) + du * du > r * r) continue;
            int g = v * W + ((cu + du) % W + W) % W;
            known[g] = 1, idx[n++] = (uint32_t)g;
            for (int k = 0; k < 3; ++k) rgb[3 * g + k] = (float)(tu_uniform(s) * 4);
        }
    for (int i = 0; i < 40; ++i) { /* recolour (duplicates allowed) */
        int g = (int)(tu_uniform(s) * W * H);
        if (!known[g]) continue;
        rgb[3 * g] = (float)(tu_uniform(s) * 4), idx[n++] = (uint32_t)g;
    }
    if (frame % 3 == 2)
        for (int i = 0; i < 5; ++i) { /* removals */
            int g = (int)(tu_uniform(s) * W * H);
            known[g] = 0, idx[n++] = (uint32_t)g;
        }
    int g = (int)(tu_uniform(s) * W * H);
    known[g] = 1, rgb[3 * g + 1] = NAN, idx[n++] = (uint32_t)g;
    return n;
}

static void run_incremental(int level, int budget, int R)
{
    enum { W = 128, H = 64, B = 5, FRAMES = 12 };
    float* rgb = random_em(W, H, 21);
    uint8_t* known = blob_mask(W, H, 5, rgb, 22);
    uint32_t* idx = malloc(sizeof(uint32_t) * W * H);
    dynem_sh_projector* p = make(W, H, B, R, level, 1, budget);
    float inc[B * B][3], fresh[B * B][3];
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), inc), DYNEM_OK);
    uint64_t s = 23;
    for (int f = 0; f < FRAMES; ++f) {
        size_t n = change_frame(W, H, rgb, known, f, &s, idx);
        assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), idx, n, inc), DYNEM_OK);
        if (budget) continue;
        dynem_sh_projector* q = make(W, H, B, R, level, 0, 0);
        assert_int_equal(dynem_sh_projector_project(q, TU_EM(W, H, rgb, known), fresh), DYNEM_OK);
        dynem_sh_projector_destroy(q);
        assert_true(max_rel_ff(B * B, (const float(*)[3])inc, (const float(*)[3])fresh) <= 1e-6);
    }
    if (budget) { /* the pending cells drain through empty updates, oldest first */
        for (int i = 0; i < (W / level) * (H / level) / budget + 1; ++i)
            assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), NULL, 0, inc), DYNEM_OK);
        dynem_sh_projector* q = make(W, H, B, R, level, 0, 0);
        assert_int_equal(dynem_sh_projector_project(q, TU_EM(W, H, rgb, known), fresh), DYNEM_OK);
        dynem_sh_projector_destroy(q);
        assert_true(max_rel_ff(B * B, (const float(*)[3])inc, (const float(*)[3])fresh) <= 1e-6);
    }
    /* and the whole thing against the brute-force definition */
    double ref[B * B][3];
    coarse_reference(W, H, level, R, B, rgb, known, ref);
    assert_true(tu_rel_dev_fd(B * B, (const float(*)[3])inc, (const double(*)[3])ref) <= 2e-6);
    dynem_sh_projector_destroy(p);
    free(rgb), free(known), free(idx);
}

static void test_incremental_matches_fresh(void** state)
{
    (void)state;
    run_incremental(4, 0, 20);
    run_incremental(2, 0, 20);
    run_incremental(8, 0, -1); /* no fill */
    run_incremental(4, 3, 20); /* a budget of 3 cells: drained by empty updates at the end */
}

static void test_budget_lags_then_catches_up(void** state)
{
    (void)state;
    enum { W = 64, H = 32, B = 3 };
    /* a budget of one cell: an update that changes two far-apart cells applies one */
    float* rgb = random_em(W, H, 31);
    uint8_t* known = calloc(W * H, 1);
    for (int i = 0; i < W * H / 2; ++i) known[i] = 1; /* the top half */
    dynem_sh_projector* p = make(W, H, B, 12, 4, 1, 1);
    float c0[B * B][3], c1[B * B][3], c2[B * B][3], fresh[B * B][3];
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), c0), DYNEM_OK);
    uint32_t idx[2] = {0, (uint32_t)(W * H / 2 - 1)};
    rgb[0] += 50.0f, rgb[3 * idx[1]] += 50.0f;
    assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), idx, 2, c1), DYNEM_OK);
    assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), NULL, 0, c2), DYNEM_OK);
    dynem_sh_projector* q = make(W, H, B, 12, 4, 0, 0);
    assert_int_equal(dynem_sh_projector_project(q, TU_EM(W, H, rgb, known), fresh), DYNEM_OK);
    dynem_sh_projector_destroy(q);
    assert_true(max_rel_ff(B * B, (const float(*)[3])c1, (const float(*)[3])c0) > 1e-4);    /* one applied */
    assert_true(max_rel_ff(B * B, (const float(*)[3])c1, (const float(*)[3])fresh) > 1e-4); /* one pending */
    assert_true(max_rel_ff(B * B, (const float(*)[3])c2, (const float(*)[3])fresh) <= 1e-6);
    dynem_sh_projector_destroy(p);
    free(rgb), free(known);
}

/* ---- a real probe with holes: coarse against exact ---------------------------------------- */

enum { PROBE_NORMALS = 2000 };
/* the bounds docs/SH.md states for this probe test (measured 0.31 % and 1.0 %) */
#define PROBE_BOUND_LEVEL2 5e-3
#define PROBE_BOUND_LEVEL4 1.5e-2

static double irradiance_rel_rms(int B, const float (*a)[3], const float (*b)[3])
{
    static float n[3 * PROBE_NORMALS], ea[3 * PROBE_NORMALS], eb[3 * PROBE_NORMALS];
    for (int k = 0; k < PROBE_NORMALS; ++k) {
        double y = 1 - 2 * (k + 0.5) / PROBE_NORMALS, r = sqrt(1 - y * y), ph = k * 2.399963229728653;
        n[3 * k] = (float)(r * sin(ph)), n[3 * k + 1] = (float)y, n[3 * k + 2] = (float)(r * cos(ph));
    }
    assert_int_equal(dynem_sh_irradiance_batch(B, a, PROBE_NORMALS, n, ea), DYNEM_OK);
    assert_int_equal(dynem_sh_irradiance_batch(B, b, PROBE_NORMALS, n, eb), DYNEM_OK);
    double num = 0, den = 0;
    for (int i = 0; i < 3 * PROBE_NORMALS; ++i) num += (ea[i] - eb[i]) * (double)(ea[i] - eb[i]), den += eb[i] * (double)eb[i];
    return sqrt(num / den);
}

/* Subtests skipped because ../shared/data is absent: main then exits 77 (skipped). */
static int data_absent;

static void test_probe_with_holes_near_exact(void** state)
{
    (void)state;
    enum { B = 5 };
    char path[512];
    snprintf(path, sizeof path, "%s/probes/ennis.hdr", DYNEM_DATA_DIR);
    FILE* fp = fopen(path, "rb");
    if (!fp) {
        printf("skipped: %s absent\n", path);
        data_absent++;
        skip();
    }
    fclose(fp);
    dynem_image img;
    assert_int_equal(dynem_image_load(path, &img), DYNEM_OK);
    int W = img.width, H = img.height;
    /* holes: rectangles of 5–40 texels over about half the sphere (an acquirer's EM
     * early on), the fill radius a fifth of the EM's height (50 px of 1000) */
    uint8_t* known = malloc((size_t)W * H);
    memset(known, 1, (size_t)W * H);
    uint64_t s = 41;
    for (int h = 0; h < 40; ++h) {
        int u0 = (int)(tu_uniform(&s) * W), v0 = (int)(tu_uniform(&s) * H);
        int hw = 5 + (int)(tu_uniform(&s) * 35), hh = 5 + (int)(tu_uniform(&s) * 20);
        for (int v = v0; v < v0 + hh && v < H; ++v)
            for (int u = u0; u < u0 + hw; ++u) known[v * W + u % W] = 0;
    }
    int R = 12;
    float exact[B * B][3], coarse[B * B][3];
    dynem_sh_projector* pe = make(W, H, B, R, 1, 0, 0);
    assert_int_equal(dynem_sh_projector_project(pe, TU_EM(W, H, img.rgb, known), exact), DYNEM_OK);
    dynem_sh_stats se, sc;
    dynem_sh_projector_stats(pe, &se);
    assert_true(se.skipped > 0); /* holes beyond the fill */
    static const int levels[2] = {2, 4};
    static const double bound[2] = {PROBE_BOUND_LEVEL2, PROBE_BOUND_LEVEL4};
    for (int li = 0; li < 2; ++li) {
        int f = levels[li];
        dynem_sh_projector* pc = make(W, H, B, R, f, 0, 0);
        assert_int_equal(dynem_sh_projector_project(pc, TU_EM(W, H, img.rgb, known), coarse), DYNEM_OK);
        dynem_sh_projector_stats(pc, &sc);
        assert_true(sc.sources + sc.filled + sc.skipped == (uint64_t)(W / f) * (H / f)); /* the level is in use */
        /* the fine coverage is exact: the same covered solid angle */
        assert_true(fabs(sc.covered_solid_angle - se.covered_solid_angle) <= 1e-5 * se.covered_solid_angle);
        double err = irradiance_rel_rms(B, (const float(*)[3])coarse, (const float(*)[3])exact);
        fprintf(stderr, "ennis %dx%d with holes, fill %d px: level %d vs exact: irradiance rel. RMS %.3g\n", W, H, R,
                f, err);
        assert_true(err <= bound[li]);
        assert_true(err > 0); /* an approximation: zero would mean the exact path ran */
        dynem_sh_projector_destroy(pc);
    }
    dynem_sh_projector_destroy(pe);
    free(known);
    dynem_image_free(&img);
}

/* ---- level resolution and bad input ------------------------------------------------------ */

static uint64_t cells_of(int W, int H, int R, int level)
{
    float* rgb = random_em(W, H, 51);
    dynem_sh_projector* p = make(W, H, 2, R, level, 0, 0);
    float c[4][3];
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, NULL), c), DYNEM_OK);
    dynem_sh_stats s;
    dynem_sh_projector_stats(p, &s);
    dynem_sh_projector_destroy(p);
    free(rgb);
    return s.sources + s.filled + s.skipped;
}

static void test_level_resolution(void** state)
{
    (void)state;
    assert_int_equal(cells_of(64, 32, 50, 1), 64 * 32);
    assert_int_equal(cells_of(64, 32, 50, 3), 32 * 16);    /* the largest power of two ≤ 3 */
    assert_int_equal(cells_of(64, 32, 50, 16), 4 * 2);
    assert_int_equal(cells_of(48, 24, 50, 16), 6 * 3);     /* 16 does not divide 24: 8 */
    assert_int_equal(cells_of(50, 25, 50, 8), 50 * 25);    /* odd height: exact */
    assert_int_equal(cells_of(64, 32, 5, 8), 32 * 16);     /* radius 5: 2(f − 1) ≤ 5 allows 2 only */
    assert_int_equal(cells_of(64, 32, -1, 8), 8 * 4);      /* no fill: no limit */
    assert_int_equal(cells_of(64, 32, 50, 0), 64 * 32);    /* 0, not incremental: exact */
    /* 0, incremental: the default level */
    float* rgb = random_em(64, 32, 52);
    dynem_sh_projector* p = make(64, 32, 2, 0, 0, 1, 0);
    float c[4][3];
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(64, 32, rgb, NULL), c), DYNEM_OK);
    dynem_sh_stats s;
    dynem_sh_projector_stats(p, &s);
    assert_int_equal(s.sources, (64 / DYNEM_SH_LEVEL_DEFAULT) * (32 / DYNEM_SH_LEVEL_DEFAULT));
    dynem_sh_projector_destroy(p);
    free(rgb);
}

static void test_bad_input(void** state)
{
    (void)state;
    enum { W = 64, H = 32, B = 3 };
    dynem_sh_projector* p = NULL;
    dynem_sh_projector_desc d = {.width = W, .height = H, .bands = B, .incremental = 1, .level = -1};
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(p);
    d.level = 4097;
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_ERROR_INVALID_ARGUMENT);
    d.level = 4, d.update_budget = -1;
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_ERROR_INVALID_ARGUMENT);
    d.update_budget = 0;
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_OK);
    float* rgb = random_em(W, H, 61);
    uint8_t* known = blob_mask(W, H, 4, rgb, 62);
    float c[B * B][3], c2[B * B][3], fresh[B * B][3];
    uint32_t idx[2] = {5, 6};
    /* update before any projection */
    assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), idx, 2, c), DYNEM_ERROR_STATE);
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), c), DYNEM_OK);
    /* an index outside the EM, a view of the wrong size: refused, nothing changed */
    known[5] = known[6] = 1;
    rgb[15] = rgb[18] = 7.0f;
    uint32_t bad[2] = {5, W * H};
    memcpy(c2, c, sizeof c);
    assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), bad, 2, c2), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_memory_equal(c2, c, sizeof c);
    assert_int_equal(dynem_sh_projector_update(p, TU_EM(W / 2, H, rgb, known), idx, 2, c2),
                     DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), idx, 2, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), NULL, 2, c2), DYNEM_ERROR_INVALID_ARGUMENT);
    /* after the refusals, the real update still gives the fresh projection */
    assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), idx, 2, c2), DYNEM_OK);
    dynem_sh_projector* q = make(W, H, B, 0, 4, 0, 0);
    assert_int_equal(dynem_sh_projector_project(q, TU_EM(W, H, rgb, known), fresh), DYNEM_OK);
    assert_true(max_rel_ff(B * B, (const float(*)[3])c2, (const float(*)[3])fresh) <= 1e-6);
    /* not incremental: no update */
    assert_int_equal(dynem_sh_projector_update(q, TU_EM(W, H, rgb, known), idx, 2, c2), DYNEM_ERROR_STATE);
    dynem_sh_projector_destroy(q);
    dynem_sh_projector_destroy(p);
    free(rgb), free(known);
}

/* ---- the session's sh_level ------------------------------------------------------------- */

static void session_lighting(dynem_context* ctx, dynem__synth* sy, dynem__synth_frame* fr, int nfr, int level,
                             dynem_session_lighting* l, float (*fresh)[3], int bands)
{
    dynem_session_desc d = {.struct_size = sizeof d, .bands = bands, .synchronous = 1, .sh_level = level,
                            .unseen = DYNEM_SH_UNSEEN_ZERO}; /* as make() */
    d.acquirer = (dynem_acquirer_desc){.struct_size = sizeof d.acquirer, .em_width = 512, .em_height = 256};
    dynem__synth_origin(sy, d.acquirer.origin);
    dynem_session* s = NULL;
    assert_int_equal(dynem_session_create(ctx, &d, &s), DYNEM_OK);
    for (int i = 0; i < nfr; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame dd;
        dynem__synth_colour_desc(sy, &fr[i], &c);
        dynem__synth_depth_desc(&fr[i], &dd);
        assert_int_equal(dynem_session_push_colour(s, &c), DYNEM_OK);
        assert_int_equal(dynem_session_push_depth(s, &dd), DYNEM_OK);
    }
    assert_int_equal(dynem_session_flush(s), DYNEM_OK);
    *l = (dynem_session_lighting){.struct_size = sizeof *l};
    assert_int_equal(dynem_session_lighting_get(s, l), DYNEM_OK);
    dynem_em_view em;
    assert_int_equal(dynem_acquirer_em(dynem_session_acquirer(s), &em), DYNEM_OK);
    dynem_sh_projector* p = make(em.width, em.height, bands, 0, level ? level : DYNEM_SH_LEVEL_DEFAULT, 0, 0);
    assert_int_equal(dynem_sh_projector_project(p, &em, fresh), DYNEM_OK);
    dynem_sh_projector_destroy(p);
    dynem_session_destroy(s);
}

static void test_session_level(void** state)
{
    (void)state;
    enum { B = 4, FR = 6 };
    dynem_context* ctx = NULL;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    dynem__synth_desc sd = {.seed = 3, .frames = 40};
    dynem__synth* sy = dynem__synth_create(&sd);
    assert_non_null(sy);
    static dynem__synth_frame fr[FR];
    for (int i = 0; i < FR; ++i) {
        assert_true(dynem__synth_frame_alloc(sy, &fr[i]));
        dynem__synth_render(sy, i, &fr[i]);
    }
    /* each level's published lighting is its own definition's projection of the final EM */
    static const int levels[3] = {0, 1, DYNEM_SH_LEVEL_FAST};
    dynem_session_lighting l[3];
    float fresh[3][B * B][3];
    for (int k = 0; k < 3; ++k) {
        session_lighting(ctx, sy, fr, FR, levels[k], &l[k], fresh[k], B);
        assert_true(max_rel_ff(B * B, (const float(*)[3])l[k].sh, (const float(*)[3])fresh[k]) <= 1e-5);
    }
    /* 0 is the exact level; the coarse one differs (the option is honoured), the covered
     * solid angle does not */
    assert_memory_equal(l[0].sh, l[1].sh, sizeof l[0].sh);
    assert_true(max_rel_ff(B * B, (const float(*)[3])l[2].sh, (const float(*)[3])l[0].sh) > 1e-6);
    assert_true(fabs(l[2].covered_solid_angle - l[0].covered_solid_angle) <= 1e-5 * l[1].covered_solid_angle);
    /* bad levels are refused at create */
    for (int bad = 0; bad < 2; ++bad) {
        dynem_session_desc d = {.struct_size = sizeof d, .synchronous = 1, .sh_level = bad ? 4097 : -1};
        dynem_session* s = NULL;
        assert_int_equal(dynem_session_create(ctx, &d, &s), DYNEM_ERROR_INVALID_ARGUMENT);
        assert_null(s);
    }
    for (int i = 0; i < FR; ++i) dynem__synth_frame_free(&fr[i]);
    dynem__synth_destroy(sy);
    dynem_context_destroy(ctx);
}

/* ---- random small cases (the review's stress test) -------------------------------------- */

static uint64_t fuzz_state;
static double fuzz_u(void)
{
    fuzz_state = fuzz_state * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(fuzz_state >> 11) * (1.0 / 9007199254740992.0);
}

/* One change of texel g (or of a seam texel, returned): a new source, a recolour, a
 * removal, an invalid colour. */
static int fuzz_change(int W, int H, float* rgb, uint8_t* known, int allow_remove)
{
    int g = (int)(fuzz_u() * W * H);
    double r = fuzz_u();
    if (r < 0.5) {
        known[g] = 1, rgb[3 * g] = (float)(fuzz_u() * 4);
    } else if (r < 0.7) {
        rgb[3 * g + 1] = (float)(fuzz_u() * 4);
    } else if (r < 0.85 && allow_remove) {
        known[g] = 0;
    } else if (allow_remove) {
        known[g] = 1, rgb[3 * g + 2] = fuzz_u() < 0.5 ? NAN : -1.0f;
    } else { /* the seam: column 0 or W − 1 */
        g = (int)(fuzz_u() * H) * W + (fuzz_u() < 0.5 ? 0 : W - 1);
        known[g] = 1, rgb[3 * g] = (float)(fuzz_u() * 4), rgb[3 * g + 1] = rgb[3 * g + 2] = 1;
    }
    return g;
}

/* Tiny EMs (cell grids down to 1×1, a factor that does not divide H), every level and
 * fill radius, 8 frames of random changes with duplicates: the incremental result equals a
 * fresh projection after every frame (or after the budget drained), and the brute-force
 * definition at the end. Planted bugs in the seam, border and fill-change paths of
 * sh_coarse.c fail here while the structured cases above pass. */
static void test_random_changes_match_fresh_and_reference(void** state)
{
    (void)state;
    static const int sizes[][2] = {{2, 2}, {4, 2}, {2, 4}, {8, 2}, {4, 4}, {16, 8}, {32, 16},
                                   {8, 8}, {16, 16}, {64, 32}, {48, 24}, {32, 2}, {2, 32}};
    static const int radii[] = {-1, 2, 3, 5, 7, 14, 30, 254};
    fuzz_state = 1;
    for (int it = 0; it < 400; ++it) {
        int si = (int)(fuzz_u() * 13), W = sizes[si][0], H = sizes[si][1], n = W * H;
        int level = 1 << (1 + (int)(fuzz_u() * 4)), R = radii[(int)(fuzz_u() * 8)], B = 1 + (int)(fuzz_u() * 4);
        int budget = fuzz_u() < 0.3 ? 1 + (int)(fuzz_u() * 3) : 0, allow_remove = 0;
        float* rgb = malloc(sizeof(float) * 3 * (size_t)n);
        uint8_t* known = calloc((size_t)n, 1);
        uint32_t* idx = malloc(sizeof(uint32_t) * 96);
        assert_non_null(rgb), assert_non_null(known), assert_non_null(idx);
        double pk = fuzz_u();
        for (int i = 0; i < 3 * n; ++i) rgb[i] = (float)(fuzz_u() * 4);
        for (int i = 0; i < n; ++i) known[i] = fuzz_u() < pk * 0.5;
        dynem_sh_projector* p = make(W, H, B, R, level, 1, budget);
        float inc[16][3], fresh[16][3];
        double ref[16][3];
        assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), inc), DYNEM_OK);
        allow_remove = fuzz_u() < 0.5;
        for (int f = 0; f < 8; ++f) {
            size_t k = 0;
            int changes = 1 + (int)(fuzz_u() * (n < 40 ? n : 40));
            for (int j = 0; j < changes; ++j) {
                int g = fuzz_change(W, H, rgb, known, allow_remove);
                idx[k++] = (uint32_t)g;
                if (fuzz_u() < 0.2) idx[k++] = (uint32_t)g; /* a duplicate */
            }
            assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), idx, k, inc), DYNEM_OK);
            if (budget) continue;
            dynem_sh_projector* q = make(W, H, B, R, level, 0, 0);
            assert_int_equal(dynem_sh_projector_project(q, TU_EM(W, H, rgb, known), fresh), DYNEM_OK);
            dynem_sh_projector_destroy(q);
            if (max_rel_ff(B * B, (const float(*)[3])inc, (const float(*)[3])fresh) > 1e-5)
                fail_msg("case %d (%dx%d level %d radius %d bands %d) frame %d: update != fresh", it, W, H, level, R,
                         B, f);
        }
        for (int i = 0; budget && i < n + 2; ++i) /* drain the pending cells */
            assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), NULL, 0, inc), DYNEM_OK);
        dynem_sh_projector* q = make(W, H, B, R, level, 0, 0);
        assert_int_equal(dynem_sh_projector_project(q, TU_EM(W, H, rgb, known), fresh), DYNEM_OK);
        dynem_sh_projector_destroy(q);
        if (max_rel_ff(B * B, (const float(*)[3])inc, (const float(*)[3])fresh) > 1e-5)
            fail_msg("case %d (%dx%d level %d radius %d budget %d): drained != fresh", it, W, H, level, R, budget);
        /* the definition, at the factor the projector resolved (its stats count cells) */
        dynem_sh_stats st;
        assert_int_equal(dynem_sh_projector_stats(p, &st), DYNEM_OK);
        uint64_t cells = st.sources + st.filled + st.skipped;
        int factor = 1, any = 0;
        while ((uint64_t)(W / factor) * (uint64_t)(H / factor) > cells) factor *= 2;
        for (int i = 0; i < n; ++i) any |= ref_source(rgb, known, i);
        if (factor > 1 && any) {
            coarse_reference(W, H, factor, R, B, rgb, known, ref);
            if (tu_rel_dev_fd(B * B, (const float(*)[3])inc, (const double(*)[3])ref) > 1e-5)
                fail_msg("case %d (%dx%d factor %d radius %d bands %d): != the definition", it, W, H, factor, R, B);
        }
        dynem_sh_projector_destroy(p);
        free(rgb), free(known), free(idx);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_projection_matches_reference), cmocka_unit_test(test_incremental_matches_fresh),
        cmocka_unit_test(test_budget_lags_then_catches_up), cmocka_unit_test(test_probe_with_holes_near_exact),
        cmocka_unit_test(test_level_resolution),           cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_session_level),
        cmocka_unit_test(test_random_changes_match_fresh_and_reference),
    };
    int failed = cmocka_run_group_tests(tests, NULL, NULL);
    if (failed || !data_absent) return failed;
    /* cmocka's skip() passes: report the test skipped (ctest SKIP_RETURN_CODE 77) */
    printf("SKIPPED: %d subtest(s) need %s, absent (set DYNEM_DATA_DIR); the other subtests passed\n", data_absent,
           "the probes of ../shared/data/probes");
    return 77;
}
