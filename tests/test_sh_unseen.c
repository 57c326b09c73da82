/* test_sh_unseen.c — the unseen-direction policies (dynem_sh_unseen) against independent
 * references: a brute-force fill (nearest source by scanning every source), the policy
 * colours computed here from their definitions in sh.h, every skipped texel painted with
 * its colour and the painted EM projected texel by texel in double; closed forms where the
 * policy reconstructs the EM exactly (constant, two-hemisphere and latitude-only
 * radiance); project() and update() (incremental = fresh to float rounding); unseen caps
 * (whole rows), nothing seen, everything seen; the coarse level near the exact one. */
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

static const dynem_sh_unseen policies[] = {DYNEM_SH_UNSEEN_ZERO, DYNEM_SH_UNSEEN_SCALE, DYNEM_SH_UNSEEN_HEMISPHERE,
                                           DYNEM_SH_UNSEEN_LATITUDE};
enum { NPOL = 4 };

static dynem_sh_projector* make(int W, int H, int B, int R, int incremental, dynem_sh_unseen unseen, int level)
{
    dynem_sh_projector* p = NULL;
    dynem_sh_projector_desc d = {.width = W, .height = H, .bands = B, .fill_radius = R, .incremental = incremental,
                                 .resync_interval = 1 << 30, .resync_drift = 1e300, .level = level,
                                 .unseen = unseen};
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_OK);
    return p;
}

static int is_src(const float* rgb, const uint8_t* known, int g)
{
    const float* c = rgb + 3 * g;
    return (!known || known[g]) && isfinite(c[0]) && isfinite(c[1]) && isfinite(c[2]) && c[0] >= 0 && c[1] >= 0 &&
           c[2] >= 0;
}

static double row_solid(int W, int H, int v) { return (2 * TPI / W) * (cos(TPI * v / H) - cos(TPI * (v + 1) / H)); }

/* The EM as the projection uses it: sources, filled texels (nearest source within R by
 * |Δv| + min(|Δu|, W − |Δu|), ties to the smallest index), and each skipped texel painted
 * with the policy's colour (sh.h, dynem_sh_unseen), all in double. Returns skipped. */
static int painted(int W, int H, int R, dynem_sh_unseen pol, const float* rgb, const uint8_t* known, double* out)
{
    int N = W * H, skipped = 0;
    uint8_t* skip = calloc((size_t)N, 1);
    for (int g = 0; g < N; ++g) {
        if (is_src(rgb, known, g)) {
            for (int c = 0; c < 3; ++c) out[3 * g + c] = rgb[3 * g + c];
            continue;
        }
        int best = -1, bd = 1 << 30;
        for (int s = 0; s < N && R >= 0; ++s) {
            if (!is_src(rgb, known, s)) continue;
            int du = abs(s % W - g % W), d = abs(s / W - g / W) + (du < W - du ? du : W - du);
            if (d < bd) bd = d, best = s;
        }
        if (best >= 0 && bd <= R) {
            for (int c = 0; c < 3; ++c) out[3 * g + c] = rgb[3 * best + c];
        } else {
            skip[g] = 1, skipped++;
            for (int c = 0; c < 3; ++c) out[3 * g + c] = 0.0;
        }
    }
    /* the seen means: per row, per hemisphere (2v + 1 ≤ H upper), everything */
    double* mean = calloc(3 * (size_t)H, sizeof(double));
    int* nseen = calloc((size_t)H, sizeof(int));
    double hs[3][3] = {{0}}, ha[3] = {0};
    for (int v = 0; v < H; ++v) {
        for (int u = 0; u < W; ++u)
            if (!skip[v * W + u]) {
                nseen[v]++;
                for (int c = 0; c < 3; ++c) mean[3 * v + c] += out[3 * (v * W + u) + c];
            }
        int h = 2 * v + 1 <= H ? 0 : 1;
        for (int c = 0; c < 3; ++c) hs[h][c] += mean[3 * v + c] * row_solid(W, H, v), hs[2][c] += mean[3 * v + c] * row_solid(W, H, v);
        ha[h] += nseen[v] * row_solid(W, H, v), ha[2] += nseen[v] * row_solid(W, H, v);
        if (nseen[v])
            for (int c = 0; c < 3; ++c) mean[3 * v + c] /= nseen[v];
    }
    for (int g = 0; g < N && ha[2] > 0; ++g) {
        if (!skip[g]) continue;
        int v = g / W;
        double col[3] = {0, 0, 0};
        if (pol == DYNEM_SH_UNSEEN_SCALE || pol == DYNEM_SH_UNSEEN_HEMISPHERE) {
            int h = pol == DYNEM_SH_UNSEEN_SCALE ? 2 : 2 * v + 1 <= H ? 0 : 1;
            if (ha[h] <= 0) h = 2;
            for (int c = 0; c < 3; ++c) col[c] = hs[h][c] / ha[h];
        } else if (pol == DYNEM_SH_UNSEEN_LATITUDE) {
            for (int k = 0; k < H; ++k) { /* the nearest rows with a seen texel */
                int a = v - k, b = v + k, ua = a >= 0 && nseen[a], ub = b < H && nseen[b];
                if (!ua && !ub) continue;
                for (int c = 0; c < 3; ++c)
                    col[c] = ua && ub && a != b ? 0.5 * (mean[3 * a + c] + mean[3 * b + c]) : ua ? mean[3 * a + c] : mean[3 * b + c];
                break;
            }
        }
        for (int c = 0; c < 3; ++c) out[3 * g + c] = col[c];
    }
    free(skip), free(mean), free(nseen);
    return skipped;
}

/* Direct double projection of a complete EM. */
static void project_direct(int W, int H, int B, const double* em, double (*out)[3])
{
    double y[DYNEM_SH_MAX_COEFFS];
    memset(out, 0, sizeof(double) * 3 * B * B);
    for (int v = 0; v < H; ++v)
        for (int u = 0; u < W; ++u) {
            double d[3];
            tu_texel_dir(W, H, u, v, d);
            dynem_sh_eval_basis_d(B, d, y);
            double w = row_solid(W, H, v);
            for (int i = 0; i < B * B; ++i)
                for (int c = 0; c < 3; ++c) out[i][c] += em[3 * (v * W + u) + c] * y[i] * w;
        }
}

static void brute(int W, int H, int B, int R, dynem_sh_unseen pol, const float* rgb, const uint8_t* known,
                  double (*out)[3], int* skipped)
{
    double* em = malloc(sizeof(double) * 3 * W * H);
    int s = painted(W, H, R, pol, rgb, known, em);
    if (skipped) *skipped = s;
    project_direct(W, H, B, em, out);
    free(em);
}

static double max_abs(int n, const double (*b)[3])
{
    double m = 0;
    for (int i = 0; i < n; ++i)
        for (int c = 0; c < 3; ++c) m = fmax(m, fabs(b[i][c]));
    return m;
}

/* |a − b| ≤ tol · (max |b| + floor) for float results */
static void expect_close(int n, const float (*a)[3], const double (*b)[3], double tol, double floor, const char* what)
{
    double m = max_abs(n, b) + floor, worst = 0;
    for (int i = 0; i < n; ++i)
        for (int c = 0; c < 3; ++c) worst = fmax(worst, fabs(a[i][c] - b[i][c]));
    if (worst > tol * m) fprintf(stderr, "%s: max dev %.3g > %.3g\n", what, worst, tol * m);
    assert_true(worst <= tol * m);
}

static float* random_em(int W, int H, uint64_t seed)
{
    float* rgb = malloc(sizeof(float) * 3 * W * H);
    uint64_t s = seed;
    for (int i = 0; i < 3 * W * H; ++i) rgb[i] = (float)(0.2 + tu_uniform(&s));
    return rgb;
}

/* Unknown: a cap of whole rows at the top (beyond any fill), a wide band of columns, and
 * random holes; a few known texels with NaN / negative colour (invalid: missing). */
static uint8_t* holey_mask(int W, int H, float* rgb, uint64_t seed)
{
    uint8_t* k = malloc((size_t)W * H);
    memset(k, 1, (size_t)W * H);
    uint64_t s = seed;
    for (int v = 0; v < H / 5; ++v) memset(k + v * W, 0, (size_t)W);
    for (int v = 0; v < H; ++v)
        for (int u = W / 3; u < 2 * W / 3; ++u) k[v * W + u] = 0;
    for (int i = 0; i < W * H / 20; ++i) k[(int)(tu_uniform(&s) * W * H)] = 0;
    rgb[3 * (H / 2 * W + 1)] = NAN;
    rgb[3 * (H / 2 * W + 2) + 1] = -1.0f;
    return k;
}

/* ---- the factorised term = the painted EM ------------------------------------------------ */

/* One EM (random colours, holey_mask) at radius R: the library's reference and project()
 * (both kinds) against the painted EM, for every policy. */
static void project_case(int W, int H, int B, int R, uint64_t seed)
{
    const int n = B * B;
    float* rgb = random_em(W, H, seed);
    uint8_t* known = holey_mask(W, H, rgb, seed + 2);
    for (int pi = 0; pi < NPOL; ++pi) {
        double ref[DYNEM_SH_MAX_COEFFS][3], lib[DYNEM_SH_MAX_COEFFS][3];
        int skipped;
        brute(W, H, B, R, policies[pi], rgb, known, ref, &skipped);
        assert_true(skipped > 0);
        /* the library's texel-by-texel reference with the policy */
        dynem_sh_stats rs;
        assert_int_equal(dynem__sh_project_reference_policy(W, H, B, R, policies[pi], rgb, known, lib, &rs), DYNEM_OK);
        assert_int_equal(rs.unseen, policies[pi]);
        for (int i = 0; i < n; ++i)
            for (int c = 0; c < 3; ++c) assert_true(fabs(lib[i][c] - ref[i][c]) <= 1e-6 * max_abs(n, ref));
        for (int inc = 0; inc < 2; ++inc) {
            dynem_sh_projector* p = make(W, H, B, R, inc, policies[pi], 1);
            float got[DYNEM_SH_MAX_COEFFS][3];
            assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), got), DYNEM_OK);
            char what[80];
            snprintf(what, sizeof what, "%dx%d R %d policy %d inc %d", W, H, R, (int)policies[pi], inc);
            expect_close(n, (const float(*)[3])got, (const double(*)[3])ref, 2e-6, 0, what);
            dynem_sh_stats st;
            dynem_sh_projector_stats(p, &st);
            assert_int_equal(st.skipped, (uint64_t)skipped);
            dynem_sh_projector_destroy(p);
        }
    }
    free(rgb), free(known);
}

static void test_project_matches_painted(void** state)
{
    (void)state;
    static const int Rs[] = {-1, 2, 5}; /* no fill, small radii */
    for (size_t ri = 0; ri < sizeof Rs / sizeof *Rs; ++ri) project_case(48, 24, 5, Rs[ri], 7 + ri);
}

/* Rows of several 128-texel segments (the last one partial), both 64-bit words of the
 * skip bitmaps, skipped runs that reach bit 63 and whole skipped words (holey_mask's
 * column band spans columns 106–213 at W = 320). */
static void test_project_wide_matches_painted(void** state)
{
    (void)state;
    project_case(320, 10, 4, -1, 61);
    project_case(320, 10, 4, 2, 63);
    project_case(256, 8, 3, 5, 65);
}

/* Random changes (sources appear, vanish, are recoloured) through update(), against the
 * painted EM and a fresh project() after each; wide: also column bands toggled across
 * the bitmap words' and segments' edges (runs that join and leave at bits 0 and 63). */
static void update_case(int W, int H, int B, int R, int steps, int wide)
{
    const int n2 = B * B;
    uint32_t* idx = malloc(sizeof(uint32_t) * 2 * (size_t)W * H);
    for (int pi = 0; pi < NPOL; ++pi) {
        float* rgb = random_em(W, H, 21);
        uint8_t* known = holey_mask(W, H, rgb, 23);
        dynem_sh_projector* p = make(W, H, B, R, 1, policies[pi], 1);
        float inc[DYNEM_SH_MAX_COEFFS][3], fresh[DYNEM_SH_MAX_COEFFS][3];
        assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), inc), DYNEM_OK);
        uint64_t s = 31 + pi;
        for (int step = 0; step < steps; ++step) {
            size_t n = 0;
            double share = step == steps - 2 ? 0.5 : 0.05; /* one wide change (the full refill) */
            for (int g = 0; g < W * H; ++g)
                if (tu_uniform(&s) < share) {
                    double r = tu_uniform(&s);
                    if (r < 0.4) known[g] = !known[g];
                    rgb[3 * g] = (float)(0.1 + tu_uniform(&s)), rgb[3 * g + 2] = (float)tu_uniform(&s);
                    idx[n++] = (uint32_t)g;
                }
            if (step == 3) /* clear two whole rows at the bottom pole */
                for (int g = (H - 2) * W; g < W * H; ++g) known[g] = 0, idx[n++] = (uint32_t)g;
            if (wide && step < steps - 2) { /* a band of columns ending at or crossing a word edge */
                static const int bands[][2] = {{56, 64}, {60, 70}, {120, 200}, {128, 192}, {186, 260}, {0, 64}};
                const int* b = bands[step % 6];
                for (int v = 1; v < H - 3; ++v)
                    for (int u = b[0]; u < b[1] && u < W; ++u) known[v * W + u] = (uint8_t)(step & 1), idx[n++] = (uint32_t)(v * W + u);
            }
            assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), idx, n, inc), DYNEM_OK);
            double ref[DYNEM_SH_MAX_COEFFS][3];
            brute(W, H, B, R, policies[pi], rgb, known, ref, NULL);
            char what[80];
            snprintf(what, sizeof what, "update %dx%d policy %d step %d vs painted", W, H, (int)policies[pi], step);
            expect_close(n2, (const float(*)[3])inc, (const double(*)[3])ref, 5e-6, 0, what);
            dynem_sh_projector* q = make(W, H, B, R, 1, policies[pi], 1);
            assert_int_equal(dynem_sh_projector_project(q, TU_EM(W, H, rgb, known), fresh), DYNEM_OK);
            for (int i = 0; i < n2; ++i)
                for (int c = 0; c < 3; ++c) assert_true(fabs(inc[i][c] - fresh[i][c]) <= 1e-5 * (1 + fabs(fresh[0][c])));
            dynem_sh_projector_destroy(q);
        }
        dynem_sh_projector_destroy(p);
        free(rgb), free(known);
    }
    free(idx);
}

static void test_update_matches_painted(void** state)
{
    (void)state;
    update_case(40, 20, 4, 2, 8, 0);
}

static void test_update_wide_matches_painted(void** state)
{
    (void)state;
    update_case(320, 10, 4, 2, 7, 1);
    update_case(256, 8, 3, -1, 6, 1);
}

/* ---- closed forms ------------------------------------------------------------------------ */

/* A radiance the policy reconstructs exactly from any seen part: the coefficients equal
 * those of the whole EM. */
static void expect_exact_reconstruction(int W, int H, int B, dynem_sh_unseen pol, const float* rgb,
                                        const uint8_t* known)
{
    double full[DYNEM_SH_MAX_COEFFS][3];
    double* em = malloc(sizeof(double) * 3 * W * H);
    for (int i = 0; i < 3 * W * H; ++i) em[i] = rgb[i];
    project_direct(W, H, B, em, full);
    for (int inc = 0; inc < 2; ++inc) {
        dynem_sh_projector* p = make(W, H, B, -1, inc, pol, 1);
        float got[DYNEM_SH_MAX_COEFFS][3];
        assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), got), DYNEM_OK);
        expect_close(B * B, (const float(*)[3])got, (const double(*)[3])full, 2e-6, 0, "exact reconstruction");
        dynem_sh_projector_destroy(p);
        if (pol == DYNEM_SH_UNSEEN_ZERO) break;
    }
    free(em);
}

static void test_closed_forms(void** state)
{
    (void)state;
    enum { W = 64, H = 32, B = 5 };
    float* rgb = malloc(sizeof(float) * 3 * W * H);
    uint8_t* known = malloc((size_t)W * H);
    uint64_t s = 3;
    for (int g = 0; g < W * H; ++g) known[g] = (g % W) < W / 3 && tu_uniform(&s) < 0.8; /* a third of each row */
    known[5 * W + 2] = 1;
    /* constant: SCALE (and the others) paint it back; c_00 = c·√(4π) */
    for (int g = 0; g < W * H; ++g) rgb[3 * g] = 0.7f, rgb[3 * g + 1] = 0.3f, rgb[3 * g + 2] = 1.1f;
    expect_exact_reconstruction(W, H, B, DYNEM_SH_UNSEEN_SCALE, rgb, known);
    dynem_sh_projector* p = make(W, H, B, -1, 1, DYNEM_SH_UNSEEN_SCALE, 1);
    float c[B * B][3];
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), c), DYNEM_OK);
    assert_true(fabs(c[0][2] - 1.1 * sqrt(4 * TPI)) < 1e-5);
    assert_true(fabs(c[0][0] - 0.7 * sqrt(4 * TPI)) < 1e-5); /* (l > 0: the grid's quadrature, checked above) */
    dynem_sh_projector_destroy(p);
    /* two constant hemispheres: HEMISPHERE */
    for (int g = 0; g < W * H; ++g) {
        float x = 2 * (g / W) + 1 <= H ? 2.0f : 0.25f;
        rgb[3 * g] = x, rgb[3 * g + 1] = 0.5f * x, rgb[3 * g + 2] = 1.0f;
    }
    expect_exact_reconstruction(W, H, B, DYNEM_SH_UNSEEN_HEMISPHERE, rgb, known);
    /* radiance by latitude only: LATITUDE, also over rows never seen in between two seen
     * ones at the same value, and a cap of unseen rows over constant rows */
    for (int g = 0; g < W * H; ++g) {
        int v = g / W;
        double t = TPI * (v + 0.5) / H;
        float x = v < 4 ? 3.0f : v >= 10 && v <= 12 ? 1.5f : (float)(1 + cos(t) * cos(t));
        rgb[3 * g] = x, rgb[3 * g + 1] = (float)(v < 4 ? 1.0 : v >= 10 && v <= 12 ? 0.5 : 0.5 + 0.1 * v), rgb[3 * g + 2] = 0.2f;
    }
    for (int v = 0; v < 3; ++v) memset(known + v * W, 0, W); /* rows 0–2 from row 3 */
    memset(known + 11 * W, 0, W);                            /* row 11 from rows 10 and 12 */
    expect_exact_reconstruction(W, H, B, DYNEM_SH_UNSEEN_LATITUDE, rgb, known);
    /* and ZERO on everything seen: nothing to add */
    memset(known, 1, (size_t)W * H);
    for (int pi = 0; pi < NPOL; ++pi) expect_exact_reconstruction(W, H, B, policies[pi], rgb, known);
    free(rgb), free(known);
}

/* Nothing seen: every policy gives zero (nothing to extend); the default is the choice. */
static void test_nothing_seen_and_default(void** state)
{
    (void)state;
    enum { W = 32, H = 16, B = 3 };
    float* rgb = random_em(W, H, 5);
    uint8_t* known = calloc((size_t)W * H, 1);
    for (int pi = 0; pi < NPOL; ++pi)
        for (int inc = 0; inc < 2; ++inc) {
            dynem_sh_projector* p = make(W, H, B, 0, inc, policies[pi], 1);
            float c[B * B][3];
            assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), c), DYNEM_OK);
            for (int i = 0; i < B * B; ++i) assert_true(c[i][0] == 0 && c[i][1] == 0 && c[i][2] == 0);
            dynem_sh_projector_destroy(p);
        }
    for (int g = 0; g < W * H; ++g) known[g] = g % W < 6;
    float a[B * B][3], b[B * B][3];
    dynem_sh_projector* p = make(W, H, B, 2, 1, DYNEM_SH_UNSEEN_DEFAULT, 1);
    dynem_sh_projector* q = make(W, H, B, 2, 1, DYNEM__SH_UNSEEN_CHOICE, 1);
    assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), a), DYNEM_OK);
    assert_int_equal(dynem_sh_projector_project(q, TU_EM(W, H, rgb, known), b), DYNEM_OK);
    assert_memory_equal(a, b, sizeof a);
    dynem_sh_projector_destroy(p), dynem_sh_projector_destroy(q);
    /* the reference reports the policy it resolved to, never DEFAULT */
    double r[B * B][3];
    dynem_sh_stats rs = {.unseen = DYNEM_SH_UNSEEN_DEFAULT};
    assert_int_equal(dynem_sh_project_reference(W, H, B, 2, rgb, known, r, &rs), DYNEM_OK);
    assert_int_equal(rs.unseen, DYNEM__SH_UNSEEN_CHOICE);
    free(rgb), free(known);
}

/* The coarse level applies the policy on its cells, a cell's uncovered fraction counting
 * as unseen: both kinds of projector agree (to float rounding: the same cell EM, weights
 * and fill), and c00 stays near the exact level's (2 %: the existing bound, above the
 * level-2 errors docs/SH.md measures, 0.1–0.7 %, and far below ZERO's deficit). */
static void coarse_case(int W, int H, int B, int R, const float* rgb, const uint8_t* known, const char* name)
{
    for (int pi = 1; pi < NPOL; ++pi) {
        float e[DYNEM_SH_MAX_COEFFS][3], c[2][DYNEM_SH_MAX_COEFFS][3], z[DYNEM_SH_MAX_COEFFS][3];
        dynem_sh_projector* pe = make(W, H, B, R, 1, policies[pi], 1);
        dynem_sh_projector* pz = make(W, H, B, R, 1, DYNEM_SH_UNSEEN_ZERO, 1);
        assert_int_equal(dynem_sh_projector_project(pe, TU_EM(W, H, rgb, known), e), DYNEM_OK);
        assert_int_equal(dynem_sh_projector_project(pz, TU_EM(W, H, rgb, known), z), DYNEM_OK);
        for (int inc = 0; inc < 2; ++inc) {
            dynem_sh_projector* pc = make(W, H, B, R, inc, policies[pi], 2);
            assert_int_equal(dynem_sh_projector_project(pc, TU_EM(W, H, rgb, known), c[inc]), DYNEM_OK);
            dynem_sh_stats st;
            dynem_sh_projector_stats(pc, &st);
            assert_int_equal(st.unseen, policies[pi]);
            double dc = 0, dz = 0;
            for (int ch = 0; ch < 3; ++ch)
                dc = fmax(dc, fabs(c[inc][0][ch] - e[0][ch])), dz = fmax(dz, fabs(z[0][ch] - e[0][ch]));
            printf("%s: coarse level 2 inc %d, policy %d: c00 %.4f exact %.4f |dc00| %.3g (ZERO's %.3g)\n", name, inc,
                   (int)policies[pi], c[inc][0][0], e[0][0], dc, dz);
            assert_true(dc <= 0.02 * fabs(e[0][0]) && dc < 0.1 * dz);
            dynem_sh_projector_destroy(pc);
        }
        for (int i = 0; i < B * B; ++i)
            for (int ch = 0; ch < 3; ++ch) assert_true(fabs(c[0][i][ch] - c[1][i][ch]) <= 1e-5 * (1 + fabs(c[1][0][ch])));
        dynem_sh_projector_destroy(pe), dynem_sh_projector_destroy(pz);
    }
}

static void test_coarse_near_exact(void** state)
{
    (void)state;
    enum { W = 128, H = 64, B = 4, R = 4 };
    float* rgb = random_em(W, H, 41);
    uint8_t* known = malloc((size_t)W * H);
    for (int g = 0; g < W * H; ++g) known[g] = (g % W) < W / 2 && g / W > H / 4; /* ~40 % seen */
    coarse_case(W, H, B, R, rgb, known, "half, cap");
    /* no cell skipped, some only partly covered: gaps of 10 columns from an odd column
     * (below row 16), whose middle two (beyond the fill) split two cells; and a cap, row 0,
     * beyond the fill (5 rows above the first source): its cell row half covered */
    for (int g = 0; g < W * H; ++g) {
        int u = g % W, v = g / W;
        known[g] = v >= 5 && !(v >= 16 && ((u >= 21 && u <= 30) || (u >= 81 && u <= 90)));
    }
    coarse_case(W, H, B, R, rgb, known, "partly covered cells");
    free(rgb), free(known);
}

/* The coarse level's incremental update with a policy equals its own fresh projection
 * (cells' weights change without their skipped set changing). */
static void test_coarse_update_matches_fresh(void** state)
{
    (void)state;
    enum { W = 128, H = 64, B = 4, R = 4 };
    float* rgb = random_em(W, H, 43);
    uint8_t* known = malloc((size_t)W * H);
    uint32_t* idx = malloc(sizeof(uint32_t) * W * H);
    for (int g = 0; g < W * H; ++g) known[g] = (g % W) < W / 3 && g / W > H / 4;
    for (int pi = 1; pi < NPOL; ++pi) {
        dynem_sh_projector* p = make(W, H, B, R, 1, policies[pi], 2);
        float inc[B * B][3], fresh[B * B][3];
        assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, known), inc), DYNEM_OK);
        uint64_t s = 51;
        for (int step = 0; step < 6; ++step) {
            size_t n = 0;
            int u0 = W / 3 + 4 * step; /* the seen part grows, with scattered recolours */
            for (int v = H / 4; v < H; ++v)
                for (int u = u0; u < u0 + 4; ++u) known[v * W + u] = 1, idx[n++] = (uint32_t)(v * W + u);
            for (int k = 0; k < 40; ++k) {
                uint32_t g = (uint32_t)(tu_uniform(&s) * W * H);
                rgb[3 * g + 1] = (float)tu_uniform(&s), idx[n++] = g;
            }
            assert_int_equal(dynem_sh_projector_update(p, TU_EM(W, H, rgb, known), idx, n, inc), DYNEM_OK);
            dynem_sh_projector* q = make(W, H, B, R, 1, policies[pi], 2);
            assert_int_equal(dynem_sh_projector_project(q, TU_EM(W, H, rgb, known), fresh), DYNEM_OK);
            for (int i = 0; i < B * B; ++i)
                for (int c = 0; c < 3; ++c) assert_true(fabs(inc[i][c] - fresh[i][c]) <= 1e-5 * (1 + fabs(fresh[0][c])));
            dynem_sh_projector_destroy(q);
        }
        dynem_sh_projector_destroy(p);
    }
    free(rgb), free(known), free(idx);
}

static void test_bad_policy(void** state)
{
    (void)state;
    dynem_sh_projector* p = (dynem_sh_projector*)1;
    dynem_sh_projector_desc d = {.width = 8, .height = 4, .unseen = (dynem_sh_unseen)5};
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(p);
    d.unseen = (dynem_sh_unseen)-1;
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_ERROR_INVALID_ARGUMENT);
    float rgb[8 * 4 * 3] = {0};
    double c[1][3];
    assert_int_equal(dynem__sh_project_reference_policy(8, 4, 1, 0, (dynem_sh_unseen)9, rgb, NULL, c, NULL),
                     DYNEM_ERROR_INVALID_ARGUMENT);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_project_matches_painted), cmocka_unit_test(test_update_matches_painted),
        cmocka_unit_test(test_project_wide_matches_painted), cmocka_unit_test(test_update_wide_matches_painted),
        cmocka_unit_test(test_closed_forms),            cmocka_unit_test(test_nothing_seen_and_default),
        cmocka_unit_test(test_coarse_near_exact),       cmocka_unit_test(test_coarse_update_matches_fresh),
        cmocka_unit_test(test_bad_policy),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
