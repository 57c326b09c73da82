/* test_engine_lighting.c — dynem/engine.h against independent evaluations in double.
 *
 * Reference: the irradiance E(n) = ∫ L(ω) max(0, n·ω) dω of the radiance L = Σ c_i Y_i
 * truncated to 3 bands, by quadrature over the hemisphere around n (Gauss–Legendre in
 * t = n·ω, uniform in azimuth: exact for this polynomial integrand), with the basis
 * written out here from dynem/sh.h's stated convention (polar axis +Y, φ = atan2(x, z),
 * no Condon–Shortley phase) by the trigonometric formula. Each output is then evaluated
 * the way its engine does (Unity ShadeSH9, ARCore hello_ar's shader and factors,
 * three.js getIrradianceAt) and compared with E or E/π. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "dynem/acquire.h"
#include "dynem/engine.h"
#include "dynem/sh.h"
#include "sh_test_util.h"

#define NT 12 /* hemisphere nodes in t */
#define NP 24 /* and in azimuth */
#define NORMALS 200

/* ---- reference basis and quadrature ----------------------------------------------- */

static double factorial(int n)
{
    double f = 1;
    for (int k = 2; k <= n; ++k) f *= k;
    return f;
}

/* Associated Legendre P_l^m(x), m ≥ 0, WITHOUT the (−1)^m phase. */
static double legendre(int l, int m, double x)
{
    double pmm = 1, s = sqrt(fmax(0, 1 - x * x));
    for (int k = 1; k <= m; ++k) pmm *= (2 * k - 1) * s;
    if (l == m) return pmm;
    double p1 = x * (2 * m + 1) * pmm;
    if (l == m + 1) return p1;
    double p0 = pmm, p = 0;
    for (int ll = m + 2; ll <= l; ++ll) p = ((2 * ll - 1) * x * p1 - (ll + m - 1) * p0) / (ll - m), p0 = p1, p1 = p;
    return p;
}

/* Y_lm at unit d, index l(l+1)+m, for l < bands: θ from +Y, φ = atan2(x, z). */
static void basis(int bands, const double d[3], double* y)
{
    double ct = fmax(-1, fmin(1, d[1])), phi = atan2(d[0], d[2]);
    for (int l = 0; l < bands; ++l)
        for (int m = -l; m <= l; ++m) {
            int am = abs(m);
            double k = sqrt((2 * l + 1) / (4 * TPI) * factorial(l - am) / factorial(l + am));
            double a = m == 0 ? 1 : sqrt(2.0) * (m > 0 ? cos(m * phi) : sin(am * phi));
            y[l * (l + 1) + m] = k * legendre(l, am, ct) * a;
        }
}

typedef struct quad {
    double t[NT], wt[NT];
} quad;

static quad make_quad(void)
{
    quad q;
    double x[NT], w[NT];
    tu_gauss_legendre(NT, x, w);
    for (int i = 0; i < NT; ++i) q.t[i] = 0.5 * (x[i] + 1), q.wt[i] = 0.5 * w[i];
    return q;
}

/* Any two unit vectors completing n to an orthonormal frame. */
static void frame_of(const double n[3], double u[3], double v[3])
{
    double a[3] = {fabs(n[0]) < 0.9 ? 1 : 0, fabs(n[0]) < 0.9 ? 0 : 1, 0};
    u[0] = n[1] * a[2] - n[2] * a[1], u[1] = n[2] * a[0] - n[0] * a[2], u[2] = n[0] * a[1] - n[1] * a[0];
    double s = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    for (int k = 0; k < 3; ++k) u[k] /= s;
    v[0] = n[1] * u[2] - n[2] * u[1], v[1] = n[2] * u[0] - n[0] * u[2], v[2] = n[0] * u[1] - n[1] * u[0];
}

/* ∫_{n·ω>0} f(ω) (n·ω) dω where f = Σ_{i<9} c_i Y_i (per channel) — E(n) of 3 bands. */
static void irradiance_ref(const quad* q, const double (*c)[3], const double n[3], double out[3])
{
    double u[3], v[3], y[9];
    frame_of(n, u, v);
    out[0] = out[1] = out[2] = 0;
    for (int i = 0; i < NT; ++i)
        for (int j = 0; j < NP; ++j) {
            double t = q->t[i], s = sqrt(1 - t * t), p = 2 * TPI * (j + 0.5) / NP, w[3];
            for (int k = 0; k < 3; ++k) w[k] = t * n[k] + s * (cos(p) * u[k] + sin(p) * v[k]);
            basis(3, w, y);
            double wq = q->wt[i] * (2 * TPI / NP) * t;
            for (int ch = 0; ch < 3; ++ch) {
                double L = 0;
                for (int b = 0; b < 9; ++b) L += c[b][ch] * y[b];
                out[ch] += wq * L;
            }
        }
}

/* Unit normals: a Fibonacci sphere plus the six axes. */
static void normal_at(int i, double n[3])
{
    static const double axes[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
    if (i < 6) {
        memcpy(n, axes[i], sizeof axes[i]);
        return;
    }
    double y = 1 - 2 * (i + 0.5) / NORMALS, r = sqrt(1 - y * y), p = i * TPI * (3 - sqrt(5.0));
    n[0] = r * cos(p), n[1] = y, n[2] = r * sin(p);
}

/* ---- the engines' own evaluators ---------------------------------------------------- */

/* UnityCG.cginc ShadeSH9 (SHEvalLinearL0L1 + SHEvalLinearL2) for channel ch, n in Unity's world. */
static double shade_sh9(const float s[7][4], int ch, const double n[3])
{
    const float* a = s[ch];
    const float* b = s[3 + ch];
    double vb[4] = {n[0] * n[1], n[1] * n[2], n[2] * n[2], n[2] * n[0]};
    return a[0] * n[0] + a[1] * n[1] + a[2] * n[2] + a[3] + b[0] * vb[0] + b[1] * vb[1] + b[2] * vb[2] +
           b[3] * vb[3] + s[6][ch] * (n[0] * n[0] - n[1] * n[1]);
}

/* ARCore hello_ar: HelloArActivity.sphericalHarmonicFactors premultiplied, then
 * environmental_hdr.frag's Pbr_CalculateDiffuseEnvironmentalRadiance (before its max(·, 0)). */
static double arcore_shader(const float sh27[27], int ch, const double n[3])
{
    static const double f[9] = {0.282095, -0.325735, 0.325735, -0.325735, 0.273137,
                                -0.273137, 0.078848, -0.273137, 0.136569};
    double x = n[0], y = n[1], z = n[2];
    double P[9] = {1, y, z, x, y * x, y * z, 3 * z * z - 1, z * x, x * x - y * y};
    double r = 0;
    for (int i = 0; i < 9; ++i) r += sh27[3 * i + ch] * f[i] * P[i];
    return r;
}

/* three.js SphericalHarmonics3.getIrradianceAt after sh.fromArray(webxr_sh). */
static double three_irradiance(const float sh27[27], int ch, const double n[3])
{
    double x = n[0], y = n[1], z = n[2];
    const float* c = sh27;
#define C(i) ((double)c[3 * (i) + ch])
    double r = C(0) * 0.886227;
    r += C(1) * 2.0 * 0.511664 * y + C(2) * 2.0 * 0.511664 * z + C(3) * 2.0 * 0.511664 * x;
    r += C(4) * 2.0 * 0.429043 * x * y + C(5) * 2.0 * 0.429043 * y * z;
    r += C(6) * (0.743125 * z * z - 0.247708) + C(7) * 2.0 * 0.429043 * x * z;
    r += C(8) * 0.429043 * (x * x - y * y);
#undef C
    return r;
}

/* ---- coefficient sets --------------------------------------------------------------- */

typedef struct case_t {
    int bands;
    float c[25][3];
} case_t;

/* Random coefficients (both signs), a constant offset large enough for some sets and not
 * for others (negative lobes), and one strongly directional set. */
static case_t random_case(uint64_t* rng, int bands, double ambient, double scale)
{
    case_t k = {.bands = bands};
    for (int i = 0; i < bands * bands; ++i)
        for (int ch = 0; ch < 3; ++ch) k.c[i][ch] = (float)(scale * (2 * tu_uniform(rng) - 1) / (1 + i));
    for (int ch = 0; ch < 3; ++ch) k.c[0][ch] = (float)(ambient * (0.8 + 0.4 * tu_uniform(rng)));
    return k;
}

/* A narrow light: Φ δ(ω − l) projected (c_i = Φ Y_i(l)) to `bands`, plus a small ambient. */
static case_t delta_case(int bands, const double l[3], const double phi[3], double ambient)
{
    case_t k = {.bands = bands};
    double y[25];
    basis(bands, l, y);
    for (int i = 0; i < bands * bands; ++i)
        for (int ch = 0; ch < 3; ++ch) k.c[i][ch] = (float)(phi[ch] * y[i]);
    for (int ch = 0; ch < 3; ++ch) k.c[0][ch] += (float)(ambient * sqrt(4 * TPI));
    return k;
}

static void first9(const case_t* k, double (*c)[3])
{
    for (int i = 0; i < 9; ++i)
        for (int ch = 0; ch < 3; ++ch) c[i][ch] = i < k->bands * k->bands ? k->c[i][ch] : 0;
}

static int make_cases(case_t* out)
{
    uint64_t rng = 0x9e3779b97f4a7c15ULL;
    int n = 0;
    out[n++] = random_case(&rng, 3, 1.5, 0.8);  /* mostly positive */
    out[n++] = random_case(&rng, 4, 0.2, 1.2);  /* negative lobes */
    out[n++] = random_case(&rng, 5, 0.6, 1.0);
    out[n++] = random_case(&rng, 5, -0.3, 0.5); /* negative mean */
    out[n++] = random_case(&rng, 2, 0.9, 0.7);  /* band 2 missing: counts as zero */
    double l[3] = {0.3, 0.8, -0.52}, s = sqrt(0.09 + 0.64 + 0.2704), phi[3] = {9, 7, 4};
    for (int q = 0; q < 3; ++q) l[q] /= s;
    out[n++] = delta_case(5, l, phi, 0.05); /* strongly directional */
    return n;
}

/* ---- tests --------------------------------------------------------------------------- */

static void test_reference_basis_is_the_stated_convention(void** state)
{
    (void)state;
    uint64_t rng = 7;
    for (int s = 0; s < 50; ++s) {
        double d[3] = {2 * tu_uniform(&rng) - 1, 2 * tu_uniform(&rng) - 1, 2 * tu_uniform(&rng) - 1};
        double r = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), mine[25], lib[25];
        for (int k = 0; k < 3; ++k) d[k] /= r;
        basis(5, d, mine);
        /* the header's words: Y_1,-1 = c·x, Y_1,0 = c·y, Y_1,1 = c·z */
        double c = sqrt(3 / (4 * TPI));
        assert_true(fabs(mine[1] - c * d[0]) < 1e-14 && fabs(mine[2] - c * d[1]) < 1e-14 &&
                    fabs(mine[3] - c * d[2]) < 1e-14);
        assert_int_equal(dynem_sh_eval_basis_d(5, d, lib), DYNEM_OK);
        for (int i = 0; i < 25; ++i) assert_true(fabs(mine[i] - lib[i]) < 1e-12);
    }
}

/* Largest |engine − reference| over normals and channels, relative to the largest |reference|. */
typedef struct errs {
    double unity, arcore, three;
} errs;

static errs check_case(const quad* q, const case_t* k)
{
    dynem_engine_lighting e;
    assert_int_equal(dynem_engine_lighting_from_sh(k->bands, (const float(*)[3])k->c, NULL, &e), DYNEM_OK);
    double c[9][3], num[3] = {0}, den = 0;
    first9(k, c);
    for (int i = 0; i < NORMALS; ++i) {
        double n[3], E[3];
        normal_at(i, n);
        irradiance_ref(q, (const double(*)[3])c, n, E);
        double nu[3] = {n[0], n[1], -n[2]}; /* Unity's world */
        for (int ch = 0; ch < 3; ++ch) {
            den = fmax(den, fabs(E[ch]));
            num[0] = fmax(num[0], fabs(shade_sh9(e.unity_shader, ch, nu) - E[ch] / TPI) * TPI);
            num[1] = fmax(num[1], fabs(arcore_shader(e.arcore_sh, ch, n) - E[ch] / TPI) * TPI);
            num[2] = fmax(num[2], fabs(three_irradiance(e.webxr_sh, ch, n) - E[ch]));
        }
    }
    /* unity_shader is unity_sh packed as Unity packs it (Hybrid Renderer SHProperties). */
    for (int ch = 0; ch < 3; ++ch) {
        const float* s = e.unity_sh[ch];
        const float a[4] = {s[3], s[1], s[2], s[0] - s[6]}, b[4] = {s[4], s[5], 3 * s[6], s[7]};
        for (int j = 0; j < 4; ++j) {
            assert_true(fabs(e.unity_shader[ch][j] - a[j]) <= 1e-6 * (1 + fabs(a[j])));
            assert_true(fabs(e.unity_shader[3 + ch][j] - b[j]) <= 1e-6 * (1 + fabs(b[j])));
        }
        assert_true(e.unity_shader[6][ch] == s[8]);
    }
    assert_true(e.unity_shader[6][3] == 1.0f);
    return (errs){num[0] / den, num[1] / den, num[2] / den};
}

static void test_sh_outputs_match_quadrature(void** state)
{
    (void)state;
    quad q = make_quad();
    case_t cases[8];
    int n = make_cases(cases);
    errs worst = {0, 0, 0};
    for (int i = 0; i < n; ++i) {
        errs r = check_case(&q, &cases[i]);
        worst.unity = fmax(worst.unity, r.unity);
        worst.arcore = fmax(worst.arcore, r.arcore);
        worst.three = fmax(worst.three, r.three);
    }
    printf("largest relative error vs quadrature: Unity ShadeSH9 %.2e, ARCore hello_ar %.2e, "
           "three.js getIrradianceAt %.2e\n",
           worst.unity, worst.arcore, worst.three);
    /* float outputs; the engines' constants have 6 digits */
    assert_true(worst.unity < 1e-6);
    assert_true(worst.arcore < 1e-6);
    assert_true(worst.three < 1e-6);
}

/* Band-1 projections ∫ g_ch(ω) Y_1m(ω) dω, out[ch][m], by a Gauss–Legendre × uniform rule
 * on each hemisphere about `pole` (g smooth on each: the light's kink lies on their rim). */
typedef void (*sphere_fn)(const double w[3], const void* ctx, double out[3]);

static void band1_projection(const quad* q, const double pole[3], sphere_fn g, const void* ctx, double out[3][3])
{
    double u[3], v[3], y[4];
    frame_of(pole, u, v);
    memset(out, 0, 9 * sizeof **out);
    for (int hemi = 0; hemi < 2; ++hemi)
        for (int i = 0; i < NT; ++i)
            for (int j = 0; j < NP; ++j) {
                double t = hemi ? -q->t[i] : q->t[i], s = sqrt(1 - t * t), p = 2 * TPI * (j + 0.5) / NP, w[3], f[3];
                for (int k = 0; k < 3; ++k) w[k] = t * pole[k] + s * (cos(p) * u[k] + sin(p) * v[k]);
                basis(2, w, y);
                g(w, ctx, f);
                for (int ch = 0; ch < 3; ++ch)
                    for (int m = 0; m < 3; ++m) out[ch][m] += f[ch] * q->wt[i] * (2 * TPI / NP) * y[1 + m];
            }
}

typedef struct light_ctx {
    const quad* q;
    double c[9][3];
    double K[3], l[3];
} light_ctx;

/* what Unity shades: K · max(n·l, 0) */
static void lambert_light(const double w[3], const void* p, double out[3])
{
    const light_ctx* c = p;
    double cosine = fmax(0, w[0] * c->l[0] + w[1] * c->l[1] + w[2] * c->l[2]);
    for (int ch = 0; ch < 3; ++ch) out[ch] = c->K[ch] * cosine;
}

static void irradiance_over_pi(const double w[3], const void* p, double out[3])
{
    const light_ctx* c = p;
    irradiance_ref(c->q, (const double(*)[3])c->c, w, out);
    for (int ch = 0; ch < 3; ++ch) out[ch] /= TPI;
}

static void test_main_light(void** state)
{
    (void)state;
    quad q = make_quad();
    case_t cases[8];
    int n = make_cases(cases);
    double dir_err = 0, proj_err = 0, along_err = 0;
    for (int i = 0; i < n; ++i) {
        const case_t* k = &cases[i];
        dynem_engine_lighting e;
        assert_int_equal(dynem_engine_lighting_from_sh(k->bands, (const float(*)[3])k->c, NULL, &e), DYNEM_OK);
        assert_true(e.has_main_light);
        const float* d = e.main_light_direction;
        assert_true(fabs(hypot(hypot(d[0], d[1]), d[2]) - 1) < 1e-6);
        /* Unity forward: the way the light travels (−d), in Unity's world (z negated). */
        assert_true(e.unity_light_forward[0] == -d[0] && e.unity_light_forward[1] == -d[1] &&
                    e.unity_light_forward[2] == d[2]);
        light_ctx ctx = {.q = &q, .l = {d[0], d[1], d[2]}};
        for (int ch = 0; ch < 3; ++ch) ctx.K[ch] = e.main_light_colour[ch];
        first9(k, ctx.c);
        int directional = i == n - 1;
        if (directional) {
            const double l[3] = {0.3 / sqrt(1.0004), 0.8 / sqrt(1.0004), -0.52 / sqrt(1.0004)};
            for (int m = 0; m < 3; ++m) dir_err = fmax(dir_err, fabs(d[m] - l[m]));
            const double phi[3] = {9, 7, 4};
            for (int ch = 0; ch < 3; ++ch) /* a light of power Φ: K = Φ/π */
                assert_true(fabs(e.main_light_colour[ch] - phi[ch] / TPI) < 1e-5 * phi[ch]);
        }
        double pk[3][3], pe[3][3];
        band1_projection(&q, ctx.l, lambert_light, &ctx, pk);
        band1_projection(&q, ctx.l, irradiance_over_pi, &ctx, pe);
        for (int ch = 0; ch < 3; ++ch) {
            double scale = fmax(1e-9, hypot(hypot(pe[ch][0], pe[ch][1]), pe[ch][2]));
            /* along the light, the light's band 1 is the coefficients' */
            double ak = 0, ae = 0;
            for (int m = 0; m < 3; ++m) ak += pk[ch][m] * ctx.l[m], ae += pe[ch][m] * ctx.l[m];
            along_err = fmax(along_err, fabs(ak - ae) / scale);
            if (directional) /* a single light: all of band 1 */
                for (int m = 0; m < 3; ++m) proj_err = fmax(proj_err, fabs(pk[ch][m] - pe[ch][m]) / scale);
        }
    }
    printf("main light: direction error %.2e; band-1 projection error along the light %.2e, "
           "whole band 1 for the narrow light %.2e\n",
           dir_err, along_err, proj_err);
    assert_true(dir_err < 1e-6);
    assert_true(along_err < 1e-5);
    assert_true(proj_err < 1e-5);
    /* no band 1 (or one band): no main light, zero fields */
    float flat[4][3] = {{1, 1, 1}};
    dynem_engine_lighting e;
    for (int bands = 1; bands <= 2; ++bands) {
        memset(&e, 0x5a, sizeof e);
        assert_int_equal(dynem_engine_lighting_from_sh(bands, flat, NULL, &e), DYNEM_OK);
        assert_false(e.has_main_light);
        for (int m = 0; m < 3; ++m)
            assert_true(e.main_light_direction[m] == 0 && e.unity_light_forward[m] == 0 && e.main_light_colour[m] == 0);
    }
}

static double srgb_encode_ref(double v)
{
    /* IEC 61966-2-1 */
    if (v <= 0.0031308) return 12.92 * v;
    return 1.055 * exp(log(v) / 2.4) - 0.055;
}

static double det3d(const double m[3][3])
{
    return m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
           m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
}

/* ARCore colour correction from the quadrature mean of the radiance, seen by the camera. */
static void arcore_ref(const quad* q, const case_t* k, const double M[3][3], const double b[3], double out[4])
{
    double c[9][3], sum[3] = {0};
    first9(k, c);
    for (int hemi = 0; hemi < 2; ++hemi) { /* (1/4π) ∫ L dω over both hemispheres of +Y */
        double pole[3] = {0, hemi ? -1 : 1, 0}, u[3], v[3], y[9];
        frame_of(pole, u, v);
        for (int i = 0; i < NT; ++i)
            for (int j = 0; j < NP; ++j) {
                double t = q->t[i], s = sqrt(1 - t * t), p = 2 * TPI * (j + 0.5) / NP, w[3];
                for (int m = 0; m < 3; ++m) w[m] = t * pole[m] + s * (cos(p) * u[m] + sin(p) * v[m]);
                basis(3, w, y);
                for (int ch = 0; ch < 3; ++ch)
                    for (int i2 = 0; i2 < 9; ++i2) sum[ch] += q->wt[i] * (2 * TPI / NP) * c[i2][ch] * y[i2];
            }
    }
    double mean[3], rhs[3], seen[3];
    for (int ch = 0; ch < 3; ++ch) mean[ch] = sum[ch] / (4 * TPI), rhs[ch] = mean[ch] - b[ch];
    /* c_ref = M c_cur + b  ⇒  c_cur = M⁻¹ (c_ref − b), by Cramer's rule */
    for (int col = 0; col < 3; ++col) {
        double A[3][3];
        memcpy(A, M, sizeof A);
        for (int r = 0; r < 3; ++r) A[r][col] = rhs[r];
        seen[col] = det3d(A) / det3d(M);
    }
    if (!(seen[1] > 0)) {
        out[0] = out[1] = out[2] = out[3] = 0;
        return;
    }
    /* gamma-space scales (ARCore: linear = value^2.2) and sRGB-encoded luminance */
    out[0] = seen[0] > 0 ? pow(seen[0] / seen[1], 1 / 2.2) : 0, out[1] = 1;
    out[2] = seen[2] > 0 ? pow(seen[2] / seen[1], 1 / 2.2) : 0;
    double lum = 0.2126 * seen[0] + 0.7152 * seen[1] + 0.0722 * seen[2];
    out[3] = fmin(1, srgb_encode_ref(fmax(0, lum)));
}

static void test_arcore_colour_correction(void** state)
{
    (void)state;
    quad q = make_quad();
    case_t cases[8];
    int n = make_cases(cases);
    /* current → reference: c_ref = M c_cur + b, with a cast and an offset */
    const double M[3][3] = {{1.10, 0.05, 0.00}, {0.02, 0.90, 0.03}, {0.00, 0.04, 1.25}}, b[3] = {0.01, -0.02, 0.015};
    float fwd[12];
    for (int col = 0; col < 3; ++col)
        for (int r = 0; r < 3; ++r) fwd[3 * col + r] = (float)M[r][col];
    for (int r = 0; r < 3; ++r) fwd[9 + r] = (float)b[r];
    dynem_colour_correction corr;
    assert_int_equal(dynem_colour_correction_from_matrix(fwd, &corr), DYNEM_OK);
    const double I[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}, zero[3] = {0, 0, 0};
    double worst = 0;
    int positive = 0;
    for (int i = 0; i < n; ++i)
        for (int with = 0; with < 2; ++with) {
            dynem_engine_lighting e;
            assert_int_equal(
                dynem_engine_lighting_from_sh(cases[i].bands, (const float(*)[3])cases[i].c, with ? &corr : NULL, &e),
                DYNEM_OK);
            double ref[4];
            arcore_ref(&q, &cases[i], with ? M : I, with ? b : zero, ref);
            positive += ref[1] > 0;
            for (int m = 0; m < 4; ++m) worst = fmax(worst, fabs(e.arcore_colour_correction[m] - ref[m]));
        }
    printf("ARCore colour correction: largest error %.2e (%d of %d cases with a positive mean)\n", worst, positive,
           2 * n);
    assert_true(worst < 2e-6);
    assert_true(positive >= 8 && positive < 2 * n); /* both branches exercised */
    /* identity correction (all zero) = no correction */
    dynem_colour_correction id = {0};
    dynem_engine_lighting a, z;
    dynem_engine_lighting_from_sh(cases[0].bands, (const float(*)[3])cases[0].c, &id, &a);
    dynem_engine_lighting_from_sh(cases[0].bands, (const float(*)[3])cases[0].c, NULL, &z);
    assert_memory_equal(&a, &z, sizeof a);
    /* zero and negative ambient: all zero */
    float dark[9][3] = {{0}};
    dynem_engine_lighting_from_sh(3, dark, NULL, &a);
    for (int m = 0; m < 4; ++m) assert_true(a.arcore_colour_correction[m] == 0);
    dark[0][0] = dark[0][1] = dark[0][2] = -1;
    dynem_engine_lighting_from_sh(3, dark, NULL, &a);
    for (int m = 0; m < 4; ++m) assert_true(a.arcore_colour_correction[m] == 0);
}

/* ---- poses ----------------------------------------------------------------------------- */

/* column-major 4×4 · (p, 1) */
static void apply(const float m[16], const double p[3], double out[3])
{
    for (int r = 0; r < 3; ++r) out[r] = m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] + m[12 + r];
}

/* world → camera of a rigid column-major pose: Rᵀ (p − t) */
static void to_camera(const float m[16], const double p[3], double out[3])
{
    double d[3] = {p[0] - m[12], p[1] - m[13], p[2] - m[14]};
    for (int c = 0; c < 3; ++c) out[c] = m[4 * c] * d[0] + m[4 * c + 1] * d[1] + m[4 * c + 2] * d[2];
}

static void random_rigid(uint64_t* rng, float m[16])
{
    double q[4], s = 0;
    for (int k = 0; k < 4; ++k) q[k] = 2 * tu_uniform(rng) - 1, s += q[k] * q[k];
    for (int k = 0; k < 4; ++k) q[k] /= sqrt(s);
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double R[3][3] = {{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)},
                      {2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)},
                      {2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}};
    memset(m, 0, 16 * sizeof *m);
    for (int c = 0; c < 3; ++c)
        for (int r = 0; r < 3; ++r) m[4 * c + r] = (float)R[r][c];
    for (int r = 0; r < 3; ++r) m[12 + r] = (float)(4 * tu_uniform(rng) - 2);
    m[15] = 1;
}

static double det3(const float m[16])
{
    return m[0] * (m[5] * m[10] - m[9] * m[6]) - m[4] * (m[1] * m[10] - m[9] * m[2]) +
           m[8] * (m[1] * m[6] - m[5] * m[2]);
}

static void expect_close(const double a[3], const double b[3], double tol)
{
    for (int k = 0; k < 3; ++k) assert_true(fabs(a[k] - b[k]) < tol);
}

static void test_pose_from_opengl_camera(void** state)
{
    (void)state;
    uint64_t rng = 11;
    for (int s = 0; s < 20; ++s) {
        float gl[16], cv[16];
        random_rigid(&rng, gl);
        assert_int_equal(dynem_pose_from_opengl_camera(gl, cv), DYNEM_OK);
        /* 1 m in front of the GL camera (0, 0, −1 in its frame) ... */
        double front_gl[3] = {0, 0, -1}, world[3], cam[3];
        apply(gl, front_gl, world);
        /* ... is (0, 0, 1) in the converted (OpenCV) camera frame, at the same world point */
        to_camera(cv, world, cam);
        expect_close(cam, (double[3]){0, 0, 1}, 1e-5);
        double back[3];
        apply(cv, (double[3]){0, 0, 1}, back);
        expect_close(back, world, 1e-5);
        /* GL up (+y) is OpenCV −y: pixel-down is +y */
        double up_gl[3] = {0, 1, -1}, up_world[3];
        apply(gl, up_gl, up_world);
        to_camera(cv, up_world, cam);
        expect_close(cam, (double[3]){0, -1, 1}, 1e-5);
        assert_true(fabs(det3(cv) - 1) < 1e-5);
        /* out may alias the input */
        float alias[16];
        memcpy(alias, gl, sizeof alias);
        assert_int_equal(dynem_pose_from_opengl_camera(alias, alias), DYNEM_OK);
        assert_memory_equal(alias, cv, sizeof cv);
    }
}

static void test_pose_from_unity_camera(void** state)
{
    (void)state;
    uint64_t rng = 13;
    for (int s = 0; s < 20; ++s) {
        float u[16], cv[16];
        random_rigid(&rng, u); /* Unity localToWorldMatrix: camera x right, y up, z forward */
        assert_int_equal(dynem_pose_from_unity_camera(u, cv), DYNEM_OK);
        const double local[3][3] = {{0, 0, 2}, {1, 0, 2}, {0, 1, 2}}; /* in front; right; up */
        const double expect[3][3] = {{0, 0, 2}, {1, 0, 2}, {0, -1, 2}};
        for (int p = 0; p < 3; ++p) {
            double uw[3], dw[3], cam[3];
            apply(u, local[p], uw);                  /* Unity world */
            dw[0] = uw[0], dw[1] = uw[1], dw[2] = -uw[2]; /* dynem world */
            to_camera(cv, dw, cam);
            expect_close(cam, expect[p], 1e-5);
        }
        assert_true(fabs(det3(cv) - 1) < 1e-5); /* proper rotation */
        for (int c = 0; c < 3; ++c) {         /* orthonormal columns */
            double n = cv[4 * c] * cv[4 * c] + cv[4 * c + 1] * cv[4 * c + 1] + cv[4 * c + 2] * cv[4 * c + 2];
            assert_true(fabs(n - 1) < 1e-5);
        }
        assert_true(cv[3] == 0 && cv[7] == 0 && cv[11] == 0 && cv[15] == 1);
    }
}

static void test_bad_input(void** state)
{
    (void)state;
    float c[36][3];
    uint64_t rng = 17;
    for (int i = 0; i < 36; ++i)
        for (int ch = 0; ch < 3; ++ch) c[i][ch] = (float)(2 * tu_uniform(&rng) - 1) + (i == 0);
    dynem_engine_lighting e, before;
    memset(&e, 0x33, sizeof e);
    before = e;
    assert_int_equal(dynem_engine_lighting_from_sh(3, NULL, NULL, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_engine_lighting_from_sh(3, (const float(*)[3])c, NULL, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_engine_lighting_from_sh(0, (const float(*)[3])c, NULL, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_engine_lighting_from_sh(-1, (const float(*)[3])c, NULL, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_engine_lighting_from_sh(DYNEM_SH_MAX_BANDS + 1, (const float(*)[3])c, NULL, &e),
                     DYNEM_ERROR_INVALID_ARGUMENT);
    float saved = c[3][1];
    c[3][1] = NAN;
    assert_int_equal(dynem_engine_lighting_from_sh(3, (const float(*)[3])c, NULL, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    c[3][1] = INFINITY;
    assert_int_equal(dynem_engine_lighting_from_sh(2, (const float(*)[3])c, NULL, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    c[3][1] = saved;
    c[30][2] = NAN; /* inside bands 6 */
    assert_int_equal(dynem_engine_lighting_from_sh(6, (const float(*)[3])c, NULL, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_memory_equal(&e, &before, sizeof e);
    assert_true(strlen(dynem_last_error()) > 0);
    /* ... and never read beyond `bands`; bands 3 … 5 give the same outputs (only 3 are used) */
    dynem_engine_lighting e3, e5;
    assert_int_equal(dynem_engine_lighting_from_sh(3, (const float(*)[3])c, NULL, &e3), DYNEM_OK);
    assert_int_equal(dynem_engine_lighting_from_sh(5, (const float(*)[3])c, NULL, &e5), DYNEM_OK);
    assert_memory_equal(&e3, &e5, sizeof e3);
    c[30][2] = 0.5f;
    assert_int_equal(dynem_engine_lighting_from_sh(6, (const float(*)[3])c, NULL, &e), DYNEM_OK);
    assert_memory_equal(&e3, &e, sizeof e3);

    float pose[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0.5f, 0.25f, 2, 1}, out[16], keep[16];
    for (int f = 0; f < 2; ++f) {
        dynem_status (*fn)(const float*, float*) = f ? dynem_pose_from_unity_camera : dynem_pose_from_opengl_camera;
        memset(out, 0x44, sizeof out);
        memcpy(keep, out, sizeof keep);
        assert_int_equal(fn(NULL, out), DYNEM_ERROR_INVALID_ARGUMENT);
        assert_int_equal(fn(pose, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
        float bad[16];
        memcpy(bad, pose, sizeof bad);
        bad[6] = NAN;
        assert_int_equal(fn(bad, out), DYNEM_ERROR_INVALID_ARGUMENT);
        memcpy(bad, pose, sizeof bad);
        bad[13] = INFINITY;
        assert_int_equal(fn(bad, out), DYNEM_ERROR_INVALID_ARGUMENT);
        for (int k = 0; k < 4; ++k) { /* bottom row other than (0 0 0 1) */
            memcpy(bad, pose, sizeof bad);
            bad[3 + 4 * k] += 0.5f;
            assert_int_equal(fn(bad, out), DYNEM_ERROR_INVALID_ARGUMENT);
        }
        assert_memory_equal(out, keep, sizeof out);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_reference_basis_is_the_stated_convention),
        cmocka_unit_test(test_sh_outputs_match_quadrature),
        cmocka_unit_test(test_main_light),
        cmocka_unit_test(test_arcore_colour_correction),
        cmocka_unit_test(test_pose_from_opengl_camera),
        cmocka_unit_test(test_pose_from_unity_camera),
        cmocka_unit_test(test_bad_input),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
