/* test_sh_ops.c — clamped-cosine constants, deringing windows (tiny sun), rotation,
 * adaptive band count, Unity L2 output and dominant light, against independent
 * references (quadrature, closed forms, dense sphere sampling). */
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
#include "sh_test_util.h"

static void test_cosine_lobe(void** state)
{
    (void)state;
    const double listed[] = {TPI, 2 * TPI / 3, TPI / 4, 0, -TPI / 24, 0, TPI / 64};
    for (int l = 0; l < 7; ++l) assert_true(fabs(dynem_sh_cosine_lobe(l) - listed[l]) < 1e-15);
    /* Â_l = 2π ∫_0^1 P_l(t) t dt by Gauss–Legendre on [0, 1] */
    double x[40], w[40];
    tu_gauss_legendre(40, x, w);
    for (int l = 0; l <= 30; ++l) {
        double s = 0;
        for (int i = 0; i < 40; ++i) {
            double t = 0.5 * (x[i] + 1), p0 = 1, p1 = t, p = l == 0 ? 1 : t;
            for (int k = 2; k <= l; ++k) p = ((2 * k - 1) * t * p1 - (k - 1) * p0) / k, p0 = p1, p1 = p;
            s += 0.5 * w[i] * p * t;
        }
        assert_true(fabs(dynem_sh_cosine_lobe(l) - 2 * TPI * s) < 1e-13);
    }
    assert_true(isnan(dynem_sh_cosine_lobe(-1)));
}

/* ---- windows ------------------------------------------------------------------------ */

static float* sun_em(int W, int H, double ambient, double sun, double radius_rad, const double sdir[3])
{
    float* rgb = malloc(sizeof(float) * 3 * W * H);
    for (int v = 0; v < H; ++v)
        for (int u = 0; u < W; ++u) {
            double d[3];
            tu_texel_dir(W, H, u, v, d);
            double c = d[0] * sdir[0] + d[1] * sdir[1] + d[2] * sdir[2];
            double L = ambient * (1 + 0.3 * d[1]) + (c > cos(radius_rad) ? sun : 0);
            for (int ch = 0; ch < 3; ++ch) rgb[3 * (v * W + u) + ch] = (float)(L * (1 - 0.1 * ch));
        }
    return rgb;
}

/* Independent minimum: 40k-point Fibonacci sphere through the public irradiance call. */
static double dense_min(int B, const float (*c)[3])
{
    enum { N = 40000 };
    double m = INFINITY;
    for (int i = 0; i < N; ++i) {
        double y = 1 - 2 * (i + 0.5) / N, r = sqrt(1 - y * y), ph = i * 2.399963229728653;
        float n[3] = {(float)(r * sin(ph)), (float)y, (float)(r * cos(ph))}, e[3];
        dynem_sh_irradiance(B, c, n, e);
        m = fmin(m, fmin(e[0], fmin(e[1], e[2])));
    }
    return m;
}

static double irr_rms_error(int B, const float (*c)[3], const float* rgb, int W, int H)
{
    /* vs brute-force cosine convolution of the image, at 300 normals */
    double num = 0, den = 0;
    for (int k = 0; k < 300; ++k) {
        double y = 1 - 2 * (k + 0.5) / 300, r = sqrt(1 - y * y), ph = k * 2.399963229728653;
        double n[3] = {r * sin(ph), y, r * cos(ph)}, E[3] = {0, 0, 0};
        for (int v = 0; v < H; ++v) {
            double dw = (2 * TPI / W) * (cos(TPI * v / H) - cos(TPI * (v + 1) / H));
            for (int u = 0; u < W; ++u) {
                double d[3];
                tu_texel_dir(W, H, u, v, d);
                double cs = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
                if (cs > 0)
                    for (int ch = 0; ch < 3; ++ch) E[ch] += rgb[3 * (v * W + u) + ch] * cs * dw;
            }
        }
        float nf[3] = {(float)n[0], (float)n[1], (float)n[2]}, e[3];
        dynem_sh_irradiance(B, c, nf, e);
        for (int ch = 0; ch < 3; ++ch) num += (e[ch] - E[ch]) * (e[ch] - E[ch]), den += E[ch] * E[ch];
    }
    return sqrt(num / den);
}

static void test_tiny_sun_auto_window(void** state)
{
    (void)state;
    enum { W = 128, H = 64 };
    double sdir[3] = {0.3, 0.8, -0.52};
    double len = sqrt(sdir[0] * sdir[0] + sdir[1] * sdir[1] + sdir[2] * sdir[2]);
    for (int k = 0; k < 3; ++k) sdir[k] /= len;
    float* rgb = sun_em(W, H, 0.1, 1e4, 0.03, sdir); /* sun irradiance ≈ 90× the sky's */
    int bands_list[] = {5, 6, 8, 12};
    for (int bi = 0; bi < 4; ++bi) {
        int B = bands_list[bi];
        dynem_sh_projector* p = NULL;
        dynem_sh_projector_desc d = {.width = W, .height = H, .bands = B};
        assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_OK);
        float c[DYNEM_SH_MAX_COEFFS][3], w[DYNEM_SH_MAX_COEFFS][3];
        assert_int_equal(dynem_sh_projector_project(p, TU_EM(W, H, rgb, NULL), c), DYNEM_OK);
        dynem_sh_projector_destroy(p);
        double before = dense_min(B, (const float (*)[3])c);
        if (B == 5) assert_true(before < 0); /* plain 5-band irradiance rings negative */
        memcpy(w, c, sizeof c);
        dynem_sh_window_result r;
        assert_int_equal(dynem_sh_window(B, w, DYNEM_SH_WINDOW_AUTO, 0, &r), DYNEM_OK);
        if (before >= 0) { /* already non-negative: auto is the identity */
            assert_memory_equal(w, c, sizeof(float) * 3 * B * B);
            printf("tiny sun, %2d bands: min E %.4g >= 0, no window\n", B, before);
            continue;
        }
        double after = dense_min(B, (const float (*)[3])w);
        double scale = fabs(c[0][0]) * TPI;
        assert_true(after >= -1e-6 * scale);
        assert_true(r.min_irradiance >= -1e-6 * scale);
        assert_true(fabs(r.min_irradiance_before - before) < 1e-3 * scale);
        assert_true(r.width >= 1 && isfinite(r.width));
        /* mildest: a 2 % milder window of the family is negative again */
        memcpy(w, c, sizeof c);
        if (r.power > 1)
            assert_int_equal(dynem_sh_window_lanczos(B, w, r.width, r.power * 0.98), DYNEM_OK);
        else
            assert_int_equal(dynem_sh_window_lanczos(B, w, r.width / 0.98, 1.0), DYNEM_OK);
        assert_true(dense_min(B, (const float (*)[3])w) < 0);
        memcpy(w, c, sizeof c);
        dynem_sh_window(B, w, DYNEM_SH_WINDOW_AUTO, 0, NULL);
        double e0 = irr_rms_error(B, (const float (*)[3])c, rgb, W, H);
        double e1 = irr_rms_error(B, (const float (*)[3])w, rgb, W, H);
        printf("tiny sun, %2d bands: min E %.4g -> %.3g (auto: width %.3f power %.3f); irradiance RMS error vs brute "
               "force %.2f %% -> %.2f %%\n", B, before, after, r.width, r.power, 100 * e0, 100 * e1);
    }
    free(rgb);
}

static void test_window_weights(void** state)
{
    (void)state;
    enum { B = 5 };
    float c[B * B][3];
    for (int i = 0; i < B * B; ++i) c[i][0] = c[i][1] = c[i][2] = 1.0f;
    float h[B * B][3];
    memcpy(h, c, sizeof c);
    assert_int_equal(dynem_sh_window(B, c, DYNEM_SH_WINDOW_LANCZOS, 0, NULL), DYNEM_OK);
    assert_int_equal(dynem_sh_window(B, h, DYNEM_SH_WINDOW_HANN, 6, NULL), DYNEM_OK);
    for (int l = 0; l < B; ++l) {
        double x = TPI * l / B, lz = l ? sin(x) / x : 1, hn = 0.5 * (1 + cos(TPI * l / 6));
        for (int i = l * l; i < (l + 1) * (l + 1); ++i) {
            assert_true(fabs(c[i][1] - lz) < 1e-6);
            assert_true(fabs(h[i][2] - hn) < 1e-6);
        }
    }
    /* non-negative already: auto keeps the coefficients */
    float k[4][3] = {{1, 1, 1}, {0.1f, 0, 0}, {0, 0.1f, 0}, {0, 0, 0.1f}}, k0[4][3];
    memcpy(k0, k, sizeof k);
    dynem_sh_window_result r;
    assert_int_equal(dynem_sh_window(2, k, DYNEM_SH_WINDOW_AUTO, 0, &r), DYNEM_OK);
    assert_memory_equal(k, k0, sizeof k);
    assert_true(isinf(r.width));
    assert_int_equal(dynem_sh_window(2, k, (dynem_sh_window_kind)9, 0, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    k[1][1] = NAN;
    assert_int_equal(dynem_sh_window(2, k, DYNEM_SH_WINDOW_HANN, 0, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_true(isnan(k[1][1]) && k[0][0] == 1.0f); /* unchanged */
}

/* ---- rotation ------------------------------------------------------------------------ */

static void random_rotation(uint64_t* s, float R[9])
{
    /* from a random unit quaternion */
    double q[4], n = 0;
    for (int k = 0; k < 4; ++k) q[k] = tu_uniform(s) - 0.5, n += q[k] * q[k];
    n = sqrt(n);
    double w = q[0] / n, x = q[1] / n, y = q[2] / n, z = q[3] / n;
    double m[3][3] = {{1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)},
                      {2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)},
                      {2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)}};
    for (int c = 0; c < 3; ++c)
        for (int r = 0; r < 3; ++r) R[c * 3 + r] = (float)m[r][c]; /* column-major */
}

static void env(const double d[3], double out[3])
{
    /* smooth coloured lobes: not band-limited, so truncation must commute with rotation */
    static const double a[3][3] = {{0.6, 0.8, 0}, {-0.48, 0, 0.877496}, {0, -1, 0}};
    static const double k[3] = {6, 3, 1.5}, col[3][3] = {{3, 2, 1}, {0.5, 1, 2}, {0.2, 0.3, 0.1}};
    for (int ch = 0; ch < 3; ++ch) out[ch] = 0;
    for (int i = 0; i < 3; ++i) {
        double c = d[0] * a[i][0] + d[1] * a[i][1] + d[2] * a[i][2], e = exp(k[i] * (c - 1));
        for (int ch = 0; ch < 3; ++ch) out[ch] += col[i][ch] * e;
    }
}

/* Projection of env(Rᵀ d) by Gauss–Legendre × uniform φ in double (R NULL = identity). */
static void project_env(int B, const float* R, double (*c)[3])
{
    enum { NT = 64, NP = 128 };
    double x[NT], w[NT], y[DYNEM_SH_MAX_COEFFS];
    tu_gauss_legendre(NT, x, w);
    memset(c, 0, sizeof(double) * 3 * B * B);
    for (int i = 0; i < NT; ++i)
        for (int j = 0; j < NP; ++j) {
            double st = sqrt(1 - x[i] * x[i]), ph = 2 * TPI * j / NP;
            double d[3] = {st * sin(ph), x[i], st * cos(ph)}, q[3], L[3];
            for (int r = 0; r < 3; ++r) /* q = Rᵀ d */
                q[r] = R ? R[r * 3 + 0] * d[0] + R[r * 3 + 1] * d[1] + R[r * 3 + 2] * d[2] : d[r];
            env(q, L);
            dynem_sh_eval_basis_d(B, d, y);
            for (int k = 0; k < B * B; ++k)
                for (int ch = 0; ch < 3; ++ch) c[k][ch] += w[i] * (2 * TPI / NP) * L[ch] * y[k];
        }
}

static void test_rotation(void** state)
{
    (void)state;
    enum { B = 8 };
    static double blocks[B * (2 * B - 1) * (2 * B + 1) / 3];
    uint64_t s = 5;
    double c0[B * B][3], cr[B * B][3];
    project_env(B, NULL, c0);
    float in[B * B][3], out[B * B][3];
    for (int i = 0; i < B * B; ++i)
        for (int ch = 0; ch < 3; ++ch) in[i][ch] = (float)c0[i][ch];
    for (int t = 0; t < 6; ++t) {
        float R[9];
        random_rotation(&s, R);
        if (t == 0) memcpy(R, (float[9]){1, 0, 0, 0, 1, 0, 0, 0, 1}, sizeof R);
        assert_int_equal(dynem_sh_rotation_blocks(B, R, blocks), DYNEM_OK);
        double worst = 0;
        size_t off = 0;
        for (int l = 0; l < B; ++l) {
            int n = 2 * l + 1;
            for (int a = 0; a < n; ++a)
                for (int b = 0; b < n; ++b) {
                    double dot = 0;
                    for (int k = 0; k < n; ++k) dot += blocks[off + k * n + a] * blocks[off + k * n + b];
                    worst = fmax(worst, fabs(dot - (a == b)));
                }
            off += (size_t)n * n;
        }
        assert_true(worst <= 1e-5);
        assert_int_equal(dynem_sh_rotate(B, R, (const float (*)[3])in, out), DYNEM_OK);
        project_env(B, R, cr);
        double num = 0, den = 0;
        for (int i = 0; i < B * B; ++i)
            for (int ch = 0; ch < 3; ++ch) num = fmax(num, fabs(out[i][ch] - cr[i][ch])), den = fmax(den, fabs(cr[i][ch]));
        printf("rotation %d: |RtR - I| %.2g, vs projecting the rotated env %.2g rel\n", t, worst, num / den);
        assert_true(num / den <= 1e-5);
        for (int l = 0; l < B; ++l) { /* band energies preserved */
            double e0 = 0, e1 = 0;
            for (int i = l * l; i < (l + 1) * (l + 1); ++i)
                for (int ch = 0; ch < 3; ++ch) e0 += (double)in[i][ch] * in[i][ch], e1 += (double)out[i][ch] * out[i][ch];
            assert_true(fabs(e0 - e1) <= 1e-5 * fmax(e0, 1e-3));
        }
    }
    /* 16 bands: still orthogonal */
    static double big[16 * 31 * 33 / 3];
    float R[9];
    random_rotation(&s, R);
    assert_int_equal(dynem_sh_rotation_blocks(16, R, big), DYNEM_OK);
    size_t off = 15 * 29 * 31 / 3;
    for (int a = 0; a < 31; ++a) {
        double dot = 0;
        for (int k = 0; k < 31; ++k) dot += big[off + k * 31 + a] * big[off + k * 31 + a];
        assert_true(fabs(dot - 1) < 1e-5);
    }
    /* bad rotations: scaled, reflected, NaN */
    float bad[9] = {2, 0, 0, 0, 1, 0, 0, 0, 1}, refl[9] = {-1, 0, 0, 0, 1, 0, 0, 0, 1}, nanr[9] = {NAN, 0, 0, 0, 1, 0, 0, 0, 1};
    assert_int_equal(dynem_sh_rotate(B, bad, (const float (*)[3])in, out), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_rotate(B, refl, (const float (*)[3])in, out), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_rotate(B, nanr, (const float (*)[3])in, out), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_rotate(17, R, (const float (*)[3])in, out), DYNEM_ERROR_INVALID_ARGUMENT);
}

/* ---- adaptive bands ------------------------------------------------------------------ */

static void test_adaptive_bands(void** state)
{
    (void)state;
    enum { B = 16 };
    double c0[B * B][3];
    project_env(B, NULL, c0);
    float c[B * B][3];
    for (int i = 0; i < B * B; ++i)
        for (int ch = 0; ch < 3; ++ch) c[i][ch] = (float)c0[i][ch];
    double tols[] = {0.1, 0.01, 1e-3, 1e-4};
    int last = 0;
    for (int t = 0; t < 4; ++t) {
        int nb;
        double bound;
        assert_int_equal(dynem_sh_bands_for_tolerance(B, (const float (*)[3])c, tols[t], &nb, &bound), DYNEM_OK);
        assert_true(bound <= tols[t]);
        assert_true(nb >= last);
        last = nb;
        /* independent: actual relative RMS irradiance truncation error by quadrature */
        double x[40], w[40];
        tu_gauss_legendre(40, x, w);
        double worst_prev = 0, worst = 0;
        for (int ch = 0; ch < 3; ++ch) {
            double num = 0, num_prev = 0, den = 0;
            for (int i = 0; i < 40; ++i)
                for (int j = 0; j < 80; ++j) {
                    double st = sqrt(1 - x[i] * x[i]), ph = 2 * TPI * j / 80, d[3] = {st * sin(ph), x[i], st * cos(ph)};
                    double y[B * B], full = 0, part = 0, prev = 0;
                    dynem_sh_eval_basis_d(B, d, y);
                    for (int l = 0; l < B; ++l)
                        for (int k = l * l; k < (l + 1) * (l + 1); ++k) {
                            double e = dynem_sh_cosine_lobe(l) * c[k][ch] * y[k];
                            full += e;
                            if (l < nb) part += e;
                            if (l < nb - 1) prev += e;
                        }
                    num += w[i] * (full - part) * (full - part), den += w[i] * full * full;
                    num_prev += w[i] * (full - prev) * (full - prev);
                }
            worst = fmax(worst, sqrt(num / den)), worst_prev = fmax(worst_prev, sqrt(num_prev / den));
        }
        printf("tolerance %.0e -> %d bands (bound %.3g, measured %.3g; %d bands: %.3g)\n", tols[t], nb, bound, worst,
               nb - 1, worst_prev);
        assert_true(fabs(worst - bound) < 1e-3 * fmax(bound, 1e-4) + 1e-7);
        if (nb > 1) assert_true(worst_prev > tols[t]);
    }
    int nb;
    assert_int_equal(dynem_sh_bands_for_tolerance(B, (const float (*)[3])c, -1, &nb, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_bands_for_tolerance(B, (const float (*)[3])c, NAN, &nb, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
}

/* ---- engine output ---------------------------------------------------------------------- */

static void test_unity_l2_and_dominant_light(void** state)
{
    (void)state;
    uint64_t s = 17;
    float c[16][3];
    for (int i = 0; i < 16; ++i)
        for (int ch = 0; ch < 3; ++ch) c[i][ch] = (float)(tu_uniform(&s) - 0.5) * (i ? 0.5f : 4.0f);
    float sh[3][9], sc[7][4];
    assert_int_equal(dynem_sh_to_unity_l2(4, (const float (*)[3])c, sh, sc), DYNEM_OK);
    for (int k = 0; k < 100; ++k) {
        float n[3] = {(float)(tu_uniform(&s) - .5), (float)(tu_uniform(&s) - .5), (float)(tu_uniform(&s) - .5)}, e[3];
        float len = sqrtf(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        for (int j = 0; j < 3; ++j) n[j] /= len;
        assert_int_equal(dynem_sh_irradiance(3, (const float (*)[3])c, n, e), DYNEM_OK);
        double x = n[0], y = n[1], z = -n[2]; /* Unity frame */
        for (int ch = 0; ch < 3; ++ch) {
            /* ShadeSH9: SHEvalLinearL0L1 + SHEvalLinearL2 */
            double l01 = sc[ch][0] * x + sc[ch][1] * y + sc[ch][2] * z + sc[ch][3];
            double l2 = sc[3 + ch][0] * x * y + sc[3 + ch][1] * y * z + sc[3 + ch][2] * z * z + sc[3 + ch][3] * z * x +
                        sc[6][ch] * (x * x - y * y);
            double poly = sh[ch][0] + sh[ch][1] * y + sh[ch][2] * z + sh[ch][3] * x + sh[ch][4] * x * y +
                          sh[ch][5] * y * z + sh[ch][6] * (3 * z * z - 1) + sh[ch][7] * x * z + sh[ch][8] * (x * x - y * y);
            assert_true(fabs(l01 + l2 - e[ch] / TPI) < 1e-5);
            assert_true(fabs(poly - e[ch] / TPI) < 1e-5);
        }
    }
    /* dominant light: a directional light C from d plus ambient */
    double d[3] = {-0.36, 0.48, 0.8}, y[9];
    float C[3] = {5, 3, 1}, L[9][3], dir[3], col[3];
    dynem_sh_eval_basis_d(3, d, y);
    for (int i = 0; i < 9; ++i)
        for (int ch = 0; ch < 3; ++ch) L[i][ch] = (float)(C[ch] * y[i] + (i == 0 ? 0.7 : 0));
    assert_int_equal(dynem_sh_dominant_light(3, (const float (*)[3])L, dir, col), DYNEM_OK);
    for (int k = 0; k < 3; ++k) assert_true(fabs(dir[k] - d[k]) < 1e-6);
    for (int ch = 0; ch < 3; ++ch) assert_true(fabs(col[ch] - C[ch]) < 1e-5);
    float zero[4][3] = {{1, 1, 1}};
    assert_int_equal(dynem_sh_dominant_light(2, (const float (*)[3])zero, dir, col), DYNEM_ERROR_NO_DATA);
    assert_int_equal(dynem_sh_dominant_light(1, (const float (*)[3])zero, dir, col), DYNEM_ERROR_INVALID_ARGUMENT);
}

static void test_bad_input(void** state)
{
    (void)state;
    float c[4][3] = {{1, 1, 1}}, e[3], z[3] = {0, 0, 0}, n[6] = {0, 1, 0, NAN, 0, 0};
    assert_int_equal(dynem_sh_irradiance(2, (const float (*)[3])c, z, e), DYNEM_ERROR_INVALID_ARGUMENT);
    float out[6] = {7, 7, 7, 7, 7, 7};
    assert_int_equal(dynem_sh_irradiance_batch(2, (const float (*)[3])c, 2, n, out), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_true(out[0] == 7); /* nothing written */
    assert_int_equal(dynem_sh_irradiance_batch(2, (const float (*)[3])c, 1, n, out), DYNEM_OK);
    assert_true(fabs(out[0] - TPI * 0.28209479177387814) < 1e-6);
    assert_int_equal(dynem_sh_eval(0, (const float (*)[3])c, n, e), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_to_irradiance(2, NULL, c), DYNEM_ERROR_INVALID_ARGUMENT);
    double m;
    assert_int_equal(dynem_sh_min_irradiance(2, (const float (*)[3])c, NULL, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_min_irradiance(2, (const float (*)[3])c, &m, NULL), DYNEM_OK);
    assert_true(fabs(m - TPI * 0.28209479177387814) < 1e-9);
    /* NaN or Inf coefficients are rejected before anything is written */
    float bad[4][3] = {{1, 1, 1}, {0, NAN, 0}}, inf[4][3] = {{INFINITY, 0, 0}}, o4[4][3] = {{7, 7, 7}};
    float up[3] = {0, 1, 0}, rot[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    e[0] = 7;
    assert_int_equal(dynem_sh_eval(2, (const float (*)[3])bad, up, e), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_irradiance(2, (const float (*)[3])inf, up, e), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_true(e[0] == 7);
    assert_int_equal(dynem_sh_to_irradiance(2, (const float (*)[3])bad, o4), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_rotate(2, rot, (const float (*)[3])bad, o4), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_true(o4[0][0] == 7);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_cosine_lobe),         cmocka_unit_test(test_tiny_sun_auto_window),
        cmocka_unit_test(test_window_weights),      cmocka_unit_test(test_rotation),
        cmocka_unit_test(test_adaptive_bands),      cmocka_unit_test(test_unity_l2_and_dominant_light),
        cmocka_unit_test(test_bad_input),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
