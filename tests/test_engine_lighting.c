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
 * for others (negative lobes). */
static case_t random_case(uint64_t* rng, int bands, double ambient, double scale)
{
    case_t k = {.bands = bands};
    for (int i = 0; i < bands * bands; ++i)
        for (int ch = 0; ch < 3; ++ch) k.c[i][ch] = (float)(scale * (2 * tu_uniform(rng) - 1) / (1 + i));
    for (int ch = 0; ch < 3; ++ch) k.c[0][ch] = (float)(ambient * (0.8 + 0.4 * tu_uniform(rng)));
    return k;
}

/* A narrow light: Φ δ(ω − l) projected (c_i = Φ Y_i(l)) to `bands`, plus a constant radiance. */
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

/* Sky S above the horizon (y > 0), ground G below, 3 bands in closed form: c00 = √π (S + G),
 * c_1,0 = √(3/4π) π (S − G), band 2 zero (∫ P2 over a hemisphere is 0). */
static const double sky[3] = {0.6, 0.8, 1.0}, grounds[2][3] = {{0.02, 0.02, 0.015}, {0.05, 0.04, 0.06}};
static case_t sky_case(const double ground[3])
{
    case_t k = {.bands = 3};
    for (int ch = 0; ch < 3; ++ch) {
        k.c[0][ch] = (float)(sqrt(TPI) * (sky[ch] + ground[ch]));
        k.c[2][ch] = (float)(sqrt(3 / (4 * TPI)) * TPI * (sky[ch] - ground[ch]));
    }
    return k;
}

static void first9(const case_t* k, double (*c)[3])
{
    for (int i = 0; i < 9; ++i)
        for (int ch = 0; ch < 3; ++ch) c[i][ch] = i < k->bands * k->bands ? k->c[i][ch] : 0;
}

static const double delta_dir[3] = {0.3 / 1.0001999800039992, 0.8 / 1.0001999800039992, -0.52 / 1.0001999800039992},
                    delta_phi[3] = {9, 7, 4};
#define SKY_CASE 6 /* and 7 */

static int make_cases(case_t* out)
{
    uint64_t rng = 0x9e3779b97f4a7c15ULL;
    int n = 0;
    out[n++] = random_case(&rng, 3, 1.5, 0.8);  /* mostly positive */
    out[n++] = random_case(&rng, 4, 0.2, 1.2);  /* negative lobes */
    out[n++] = random_case(&rng, 5, 0.6, 1.0);
    out[n++] = random_case(&rng, 5, -0.3, 0.5); /* negative mean */
    out[n++] = random_case(&rng, 2, 0.9, 0.7);  /* band 2 missing: counts as zero */
    out[n++] = delta_case(5, delta_dir, delta_phi, 0.05); /* strongly directional */
    out[n++] = sky_case(grounds[0]);                      /* SKY_CASE: s < 1 in closed form */
    out[n++] = sky_case(grounds[1]);
    return n;
}

/* ---- the light and the ambient, from the header's words ------------------------------ */

typedef struct light_ref {
    int present;
    double d[3], C[3]; /* luminance-weighted band-1 direction; C = (c_1 · d) / √(3/4π) */
} light_ref;

/* dynem/sh.h: (c_1,-1, c_1,0, c_1,1) ∝ (x, y, z); Rec. 709 luminance weights. */
static light_ref light_of(const double (*c)[3])
{
    const double lum[3] = {0.2126, 0.7152, 0.0722};
    light_ref r = {0};
    double v[3] = {0, 0, 0};
    for (int m = 0; m < 3; ++m)
        for (int ch = 0; ch < 3; ++ch) v[m] += lum[ch] * c[1 + m][ch];
    double n = hypot(hypot(v[0], v[1]), v[2]);
    if (n == 0) return r;
    r.present = 1;
    for (int m = 0; m < 3; ++m) r.d[m] = v[m] / n;
    for (int ch = 0; ch < 3; ++ch)
        r.C[ch] = (c[1][ch] * r.d[0] + c[2][ch] * r.d[1] + c[3][ch] * r.d[2]) / sqrt(3 / (4 * TPI));
    return r;
}

/* s from the output: main_light_colour = s·C/π, in the channel with the largest |C|. */
static double s_of(const dynem_engine_lighting* e, const light_ref* L)
{
    int b = 0;
    for (int ch = 1; ch < 3; ++ch)
        if (fabs(L->C[ch]) > fabs(L->C[b])) b = ch;
    return TPI * e->main_light_colour[b] / L->C[b];
}

/* a_i = c_i − s·C·Y_i(d), i < 9 */
static void residual_ref(const double (*c)[3], const light_ref* L, double s, double (*a)[3])
{
    double y[9];
    basis(3, L->d, y);
    for (int i = 0; i < 9; ++i)
        for (int ch = 0; ch < 3; ++ch) a[i][ch] = c[i][ch] - (L->present ? s * L->C[ch] * y[i] : 0);
}

static const double lobe[3] = {TPI, 2 * TPI / 3, TPI / 4}; /* Â_0, Â_1, Â_2 */
static int band_of(int i) { return i == 0 ? 0 : i < 4 ? 1 : 2; }

/* E(n) = Σ Â_l a_i Y_i(n) (Funk–Hecke; checked against the quadrature below), lowest
 * channel, with the 3-band basis written in x, y, z from the trigonometric one (sin θ sin φ
 * = x, cos θ = y, sin θ cos φ = z; checked against basis() below) for speed. */
static void basis3_xyz(const double n[3], double y[9])
{
    const double k0 = 0.5 / sqrt(TPI), k1 = sqrt(3 / (4 * TPI)), k2 = sqrt(15 / (4 * TPI)), k20 = sqrt(5 / (16 * TPI));
    double x = n[0], yy = n[1], z = n[2];
    y[0] = k0, y[1] = k1 * x, y[2] = k1 * yy, y[3] = k1 * z;
    y[4] = k2 * x * z, y[5] = k2 * x * yy, y[6] = k20 * (3 * yy * yy - 1), y[7] = k2 * z * yy;
    y[8] = 0.5 * k2 * (z * z - x * x);
}

static double min_channel_closed(const double (*a)[3], const double n[3])
{
    double y[9], r[3] = {0, 0, 0};
    basis3_xyz(n, y);
    for (int i = 0; i < 9; ++i)
        for (int ch = 0; ch < 3; ++ch) r[ch] += lobe[band_of(i)] * a[i][ch] * y[i];
    return fmin(r[0], fmin(r[1], r[2]));
}

/* Minimum over the sphere and channels of E: a 48 × 96 grid, then a compass search on the
 * sphere (tangent steps, renormalised) from the 6 lowest grid points down to 1e-10 rad
 * (moves that gain less than rounding noise do not count). */
static double sphere_min_ref(const double (*a)[3])
{
    enum { GT = 48, GP = 96, KEEP = 6 };
    double best[KEEP], bn[KEEP][3];
    for (int k = 0; k < KEEP; ++k) best[k] = INFINITY, bn[k][0] = bn[k][2] = 0, bn[k][1] = 1;
    for (int i = 0; i < GT; ++i)
        for (int j = 0; j < GP; ++j) {
            double t = TPI * (i + 0.5) / GT, p = 2 * TPI * (j + 0.5) / GP;
            double n[3] = {sin(t) * sin(p), cos(t), sin(t) * cos(p)}, v = min_channel_closed(a, n);
            int worst = 0;
            for (int k = 1; k < KEEP; ++k)
                if (best[k] > best[worst]) worst = k;
            if (v < best[worst]) best[worst] = v, memcpy(bn[worst], n, sizeof n);
        }
    double result = INFINITY;
    for (int k = 0; k < KEEP; ++k) {
        double n[3], v = best[k], h = 0.05;
        memcpy(n, bn[k], sizeof n);
        for (int steps = 0; h > 1e-10 && steps < 4000; ++steps) {
            double u[3], w[3];
            frame_of(n, u, w);
            int moved = 0;
            for (int o = 0; o < 8 && !moved; ++o) {
                static const int off[8][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}, {1, 1}, {1, -1}, {-1, 1}, {-1, -1}};
                double m[3], r = 0;
                for (int q = 0; q < 3; ++q) m[q] = n[q] + h * (off[o][0] * u[q] + off[o][1] * w[q]), r += m[q] * m[q];
                for (int q = 0; q < 3; ++q) m[q] /= sqrt(r);
                double v2 = min_channel_closed(a, m);
                if (v2 < v - 1e-15 * (1 + fabs(v))) v = v2, memcpy(n, m, sizeof m), moved = 1; /* not ulp noise */
            }
            if (!moved) h *= 0.5;
        }
        result = fmin(result, v);
    }
    return result;
}

/* The header's scale: max over channels of Σ_l Â_l √((2l+1)/4π) ‖c_l‖. */
static double bound_ref(const double (*c)[3])
{
    double B = 0;
    for (int ch = 0; ch < 3; ++ch) {
        double b = 0;
        for (int l = 0; l < 3; ++l) {
            double s2 = 0;
            for (int i = l * l; i < (l + 1) * (l + 1); ++i) s2 += c[i][ch] * c[i][ch];
            b += lobe[l] * sqrt((2 * l + 1) / (4 * TPI)) * sqrt(s2);
        }
        B = fmax(B, b);
    }
    return B;
}

/* The 3-band truncation of max(t, 0) (Legendre: 1/4, 1/2, 5/16). */
static double clamped_cosine_3(double t) { return 0.25 + 0.5 * t + 5.0 / 16 * 0.5 * (3 * t * t - 1); }

/* ---- tests --------------------------------------------------------------------------- */

static void test_reference_basis_is_the_stated_convention(void** state)
{
    (void)state;
    uint64_t rng = 7;
    quad q = make_quad();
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
        double xyz[9];
        basis3_xyz(d, xyz);
        for (int i = 0; i < 9; ++i) assert_true(fabs(mine[i] - xyz[i]) < 1e-12);
        /* the closed-form irradiance the minimum search uses is the quadrature's, per channel */
        double a[9][3], E[3];
        for (int i = 0; i < 9; ++i)
            for (int ch = 0; ch < 3; ++ch) a[i][ch] = (ch == s % 3) ? 2 * tu_uniform(&rng) - 1 : (i == 0) * 1e3;
        irradiance_ref(&q, (const double(*)[3])a, d, E);
        assert_true(fabs(min_channel_closed((const double(*)[3])a, d) - E[s % 3]) < 1e-12 * (1 + fabs(E[s % 3])));
    }
}

/* ∫ f(ω) Y_i(ω) dω, i < 9, over both hemispheres about `pole` (f polynomial on each). */
typedef double (*sphere_fn)(const double w[3], const void* ctx, int ch);

static void project9(const quad* q, const double pole[3], sphere_fn f, const void* ctx, double (*out)[3])
{
    double u[3], v[3], y[9];
    frame_of(pole, u, v);
    memset(out, 0, 27 * sizeof **out);
    for (int hemi = 0; hemi < 2; ++hemi)
        for (int i = 0; i < NT; ++i)
            for (int j = 0; j < NP; ++j) {
                double t = hemi ? -q->t[i] : q->t[i], s = sqrt(1 - t * t), p = 2 * TPI * (j + 0.5) / NP, w[3];
                for (int k = 0; k < 3; ++k) w[k] = t * pole[k] + s * (cos(p) * u[k] + sin(p) * v[k]);
                basis(3, w, y);
                for (int ch = 0; ch < 3; ++ch) {
                    double g = f(w, ctx, ch) * q->wt[i] * (2 * TPI / NP);
                    for (int b = 0; b < 9; ++b) out[b][ch] += g * y[b];
                }
            }
}

typedef struct shaded {
    const dynem_engine_lighting* e;
    int engine;   /* 0 Unity, 1 ARCore, 2 three.js */
    int with_light;
} shaded;

/* What the engine shades, over albedo, as E/π: its ambient evaluator, plus (with_light)
 * the main light as it draws it, main_light_colour · max(n·l, 0) (Unity's convention;
 * ARCore and three.js: π·K·max/π, the same). */
static double engine_e_over_pi(const double n[3], const void* p, int ch)
{
    const shaded* s = p;
    const dynem_engine_lighting* e = s->e;
    double nu[3] = {n[0], n[1], -n[2]}, r;
    if (s->engine == 0) r = shade_sh9(e->unity_shader, ch, nu);
    else if (s->engine == 1) r = arcore_shader(e->arcore_sh, ch, n);
    else r = three_irradiance(e->webxr_sh, ch, n) / TPI;
    if (s->with_light && e->has_main_light) {
        const float* l = e->main_light_direction;
        r += e->main_light_colour[ch] * fmax(0, n[0] * l[0] + n[1] * l[1] + n[2] * l[2]);
    }
    return r;
}

/* (a): each engine's ambient is the environment without s·C·Y(d), coefficient by
 * coefficient; the ambient plus the main light differs from the environment's 3-band E/π
 * by exactly K·(max(t, 0) − its 3-band truncation), t = n·l; and the sum's own 3 bands
 * are the environment's. */
static void test_ambient_is_the_environment_without_the_light(void** state)
{
    (void)state;
    quad q = make_quad();
    case_t cases[10];
    int n = make_cases(cases);
    double coef_err = 0, point_err = 0, split_err = 0, sum_err = 0, dir_err = 0, sum_dev = 0;
    for (int k = 0; k < n; ++k) {
        dynem_engine_lighting e;
        assert_int_equal(dynem_engine_lighting_from_sh(cases[k].bands, (const float(*)[3])cases[k].c, NULL, &e),
                         DYNEM_OK);
        double c[9][3], a[9][3], cmax = 0, den = 0;
        first9(&cases[k], c);
        for (int i = 0; i < 9; ++i)
            for (int ch = 0; ch < 3; ++ch) cmax = fmax(cmax, fabs(c[i][ch]));
        light_ref L = light_of((const double(*)[3])c);
        assert_true(L.present && e.has_main_light);
        const float* d = e.main_light_direction;
        for (int m = 0; m < 3; ++m) dir_err = fmax(dir_err, fabs(d[m] - L.d[m]));
        assert_true(e.unity_light_forward[0] == -d[0] && e.unity_light_forward[1] == -d[1] &&
                    e.unity_light_forward[2] == d[2]);
        /* the light is dynem_sh_dominant_light's */
        float ld[3], lc[3];
        assert_int_equal(dynem_sh_dominant_light(cases[k].bands, (const float(*)[3])cases[k].c, ld, lc), DYNEM_OK);
        double s = s_of(&e, &L);
        assert_true(s >= 0 && s <= 1 + 1e-6);
        for (int m = 0; m < 3; ++m) {
            assert_true(fabs(ld[m] - d[m]) <= 1e-7);
            assert_true(fabs(e.main_light_colour[m] - s * lc[m] / TPI) <= 1e-6 * fabs(lc[0]) + 1e-6 * fabs(lc[1]) + 1e-6 * fabs(lc[2]));
        }
        residual_ref((const double(*)[3])c, &L, s, a);
        /* coefficients of each engine's ambient: its E/π projected onto Y_i, over Â_l/π */
        for (int engine = 0; engine < 3; ++engine) {
            shaded sh = {&e, engine, 0};
            double pa[9][3];
            project9(&q, (const double[3]){0, 1, 0}, engine_e_over_pi, &sh, pa);
            for (int i = 0; i < 9; ++i)
                for (int ch = 0; ch < 3; ++ch)
                    coef_err = fmax(coef_err, fabs(pa[i][ch] * TPI / lobe[band_of(i)] - a[i][ch]) / cmax);
        }
        /* pointwise, against the quadrature of the residual and of the environment */
        static double Ec_at[NORMALS][3];
        for (int i = 0; i < NORMALS; ++i) {
            double nn[3];
            normal_at(i, nn);
            irradiance_ref(&q, (const double(*)[3])c, nn, Ec_at[i]);
            for (int ch = 0; ch < 3; ++ch) den = fmax(den, fabs(Ec_at[i][ch]));
        }
        for (int i = 0; i < NORMALS; ++i) {
            double nn[3], Ea[3];
            const double* Ec = Ec_at[i];
            normal_at(i, nn);
            irradiance_ref(&q, (const double(*)[3])a, nn, Ea);
            double t = nn[0] * d[0] + nn[1] * d[1] + nn[2] * d[2];
            for (int engine = 0; engine < 3; ++engine)
                for (int ch = 0; ch < 3; ++ch) {
                    shaded amb = {&e, engine, 0}, all = {&e, engine, 1};
                    point_err = fmax(point_err, fabs(engine_e_over_pi(nn, &amb, ch) - Ea[ch] / TPI) * TPI / den);
                    double gap = engine_e_over_pi(nn, &all, ch) - Ec[ch] / TPI;
                    double expect = e.main_light_colour[ch] * (fmax(t, 0) - clamped_cosine_3(t));
                    split_err = fmax(split_err, fabs(gap - expect) * TPI / den);
                    sum_dev = fmax(sum_dev, fabs(gap) * TPI / den);
                }
        }
        /* the 3 bands of ambient + light are the environment's (hemispheres about l: the
         * light's kink lies on their rim) */
        double pe[9][3], pc[9][3];
        shaded all = {&e, 0, 1};
        project9(&q, L.d, engine_e_over_pi, &all, pe);
        for (int i = 0; i < 9; ++i)
            for (int ch = 0; ch < 3; ++ch) pc[i][ch] = lobe[band_of(i)] / TPI * c[i][ch];
        for (int i = 0; i < 9; ++i)
            for (int ch = 0; ch < 3; ++ch) sum_err = fmax(sum_err, fabs(pe[i][ch] - pc[i][ch]) * TPI / lobe[band_of(i)] / cmax);
    }
    printf("ambient coefficients vs c - s*C*Y(d): %.2e (of max |c|); engines' ambient vs quadrature %.2e; "
           "ambient + light - E/pi vs K*(max(t,0) - 3-band truncation) %.2e (the gap itself up to %.2e); 3 bands of "
           "ambient + light vs the environment's %.2e; direction %.2e\n",
           coef_err, point_err, split_err, sum_dev, sum_err, dir_err);
    assert_true(coef_err < 2e-6);
    assert_true(point_err < 2e-6);
    assert_true(split_err < 2e-6);
    assert_true(sum_err < 1e-5);
    assert_true(dir_err < 1e-6);
}

/* (b): s is the largest fraction in [0, 1] whose ambient irradiance stays ≥ min(0, the
 * environment's own minimum) in every channel, within the header's 1e-6 of the bound. */
static void test_light_fraction_is_the_largest_admissible(void** state)
{
    (void)state;
    case_t cases[10];
    int n = make_cases(cases), partial = 0, whole = 0;
    double worst_margin = INFINITY;
    for (int k = 0; k < n; ++k) {
        dynem_engine_lighting e;
        assert_int_equal(dynem_engine_lighting_from_sh(cases[k].bands, (const float(*)[3])cases[k].c, NULL, &e),
                         DYNEM_OK);
        double c[9][3], a[9][3];
        first9(&cases[k], c);
        light_ref L = light_of((const double(*)[3])c);
        double s = s_of(&e, &L), B = bound_ref((const double(*)[3])c);
        double f0 = sphere_min_ref((const double(*)[3])c), lowest = fmin(0, f0);
        residual_ref((const double(*)[3])c, &L, s, a);
        double fs = sphere_min_ref((const double(*)[3])a), fmore = NAN;
        worst_margin = fmin(worst_margin, (fs - lowest) / B);
        assert_true(fs >= lowest - 1e-6 * B);
        if (s < 1 - 1e-6) { /* (s comes back through a float: ~1e-7) */
            ++partial;
            residual_ref((const double(*)[3])c, &L, s + 1e-3, a);
            fmore = sphere_min_ref((const double(*)[3])a);
            if (!(fmore < lowest)) printf("case %d: s %.9f f0 %.9e fs %.9e fmore %.9e\n", k, s, f0, fs, fmore);
            assert_true(fmore < lowest);
        } else {
            ++whole;
        }
        printf("case %d: s = %.6f, min E before %.3e, after %.3e, with s + 1e-3 %.3e (of the bound B = %.3f)\n", k, s,
               f0 / B, fs / B, fmore / B, B);
        if (k >= SKY_CASE) {
            /* closed form: the residual's E/π is (S+G)/2 − s(S−G)/4 + (1−s)(S−G)t/2 −
             * (5/16)s(S−G)P2(t), t = n·y, concave in t: ≥ 0 at t = −1 (the ground) and t = 1 */
            double want = 1;
            for (int ch = 0; ch < 3; ++ch) {
                double S = sky[ch], G = grounds[k - SKY_CASE][ch];
                want = fmin(want, fmin(16 * G / (S - G), 16 * S / (17 * (S - G))));
            }
            printf("sky %d: s = %.6f, closed form %.6f\n", k - SKY_CASE, s, want);
            assert_true(fabs(s - want) < 1e-4);
        }
    }
    printf("smallest (min E after - allowed minimum) / B: %.2e\n", worst_margin);
    assert_true(partial >= 2 && whole >= 2); /* both outcomes exercised */
}

/* (c): a single narrow light goes to the main light; the ambient keeps only the constant. */
static void test_single_light_goes_to_the_main_light(void** state)
{
    (void)state;
    for (int with_ambient = 0; with_ambient < 2; ++with_ambient) {
        double amb = with_ambient ? 0.05 : 0;
        case_t k = delta_case(3, delta_dir, delta_phi, amb);
        dynem_engine_lighting e;
        assert_int_equal(dynem_engine_lighting_from_sh(3, (const float(*)[3])k.c, NULL, &e), DYNEM_OK);
        double worst = 0, light_err = 0;
        for (int ch = 0; ch < 3; ++ch) /* a light of power Φ: K = Φ/π */
            light_err = fmax(light_err, fabs(e.main_light_colour[ch] - delta_phi[ch] / TPI) / (delta_phi[ch] / TPI));
        for (int i = 0; i < NORMALS; ++i) {
            double nn[3], nu[3];
            normal_at(i, nn);
            nu[0] = nn[0], nu[1] = nn[1], nu[2] = -nn[2];
            for (int ch = 0; ch < 3; ++ch) {
                worst = fmax(worst, fabs(shade_sh9(e.unity_shader, ch, nu) - amb) / (delta_phi[ch] / TPI));
                worst = fmax(worst, fabs(arcore_shader(e.arcore_sh, ch, nn) - amb) / (delta_phi[ch] / TPI));
                worst = fmax(worst, fabs(three_irradiance(e.webxr_sh, ch, nn) / TPI - amb) / (delta_phi[ch] / TPI));
            }
        }
        printf("single light%s: ambient - constant up to %.2e of the light's K, K error %.2e\n",
               with_ambient ? " + constant" : "", worst, light_err);
        assert_true(worst < 1e-5);
        assert_true(light_err < 1e-5);
    }
}

/* (d): no band 1 (or one band): no main light, zero light fields, the ambient is the full SH. */
static void test_without_band1_the_ambient_is_the_full_sh(void** state)
{
    (void)state;
    uint64_t rng = 23;
    case_t k = random_case(&rng, 3, 1.0, 0.6);
    for (int i = 1; i < 4; ++i) k.c[i][0] = k.c[i][1] = k.c[i][2] = 0;
    const int bands[3] = {3, 2, 1};
    for (int b = 0; b < 3; ++b) {
        dynem_engine_lighting e;
        memset(&e, 0x5a, sizeof e);
        assert_int_equal(dynem_engine_lighting_from_sh(bands[b], (const float(*)[3])k.c, NULL, &e), DYNEM_OK);
        assert_false(e.has_main_light);
        for (int m = 0; m < 3; ++m)
            assert_true(e.main_light_direction[m] == 0 && e.unity_light_forward[m] == 0 && e.main_light_colour[m] == 0);
        float sh[3][9], shader[7][4];
        assert_int_equal(dynem_sh_to_unity_l2(bands[b], (const float(*)[3])k.c, sh, shader), DYNEM_OK);
        assert_memory_equal(e.unity_sh, sh, sizeof sh);
        assert_memory_equal(e.unity_shader, shader, sizeof shader);
    }
    /* and the full SH is the right function (not only the same call) */
    quad q = make_quad();
    dynem_engine_lighting e;
    assert_int_equal(dynem_engine_lighting_from_sh(3, (const float(*)[3])k.c, NULL, &e), DYNEM_OK);
    double c[9][3], worst = 0, den = 0;
    first9(&k, c);
    for (int i = 0; i < NORMALS; ++i) {
        double nn[3], E[3], nu[3];
        normal_at(i, nn);
        nu[0] = nn[0], nu[1] = nn[1], nu[2] = -nn[2];
        irradiance_ref(&q, (const double(*)[3])c, nn, E);
        for (int ch = 0; ch < 3; ++ch) {
            den = fmax(den, fabs(E[ch]));
            worst = fmax(worst, fabs(shade_sh9(e.unity_shader, ch, nu) * TPI - E[ch]));
            worst = fmax(worst, fabs(arcore_shader(e.arcore_sh, ch, nn) * TPI - E[ch]));
            worst = fmax(worst, fabs(three_irradiance(e.webxr_sh, ch, nn) - E[ch]));
        }
    }
    printf("no band 1: ambient vs the full 3-band quadrature %.2e\n", worst / den);
    assert_true(worst / den < 1e-6);
}

/* A successful call leaves dynem_last_error() as it was (a zero band 1 included). */
static void test_success_keeps_the_last_error(void** state)
{
    (void)state;
    dynem_engine_lighting e;
    assert_int_equal(dynem_engine_lighting_from_sh(0, NULL, NULL, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    char before[1024];
    snprintf(before, sizeof before, "%s", dynem_last_error());
    assert_true(strlen(before) > 0);
    float flat[9][3] = {{1, 1, 1}, {0}, {0}, {0}, {0.1f, 0, 0}};
    case_t lit = delta_case(3, delta_dir, delta_phi, 0.05);
    for (int bands = 1; bands <= 3; ++bands) {
        assert_int_equal(dynem_engine_lighting_from_sh(bands, flat, NULL, &e), DYNEM_OK);
        assert_false(e.has_main_light);
        assert_string_equal(dynem_last_error(), before);
    }
    assert_int_equal(dynem_engine_lighting_from_sh(3, (const float(*)[3])lit.c, NULL, &e), DYNEM_OK);
    assert_true(e.has_main_light);
    assert_string_equal(dynem_last_error(), before);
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
    case_t cases[10];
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
    /* a correction with a non-finite element in either member, or a matrix without its
     * inverse (dynem.h: only both members zero mean identity) */
    float fwd[12] = {1.1f, 0.02f, 0, 0.05f, 0.9f, 0.04f, 0, 0.03f, 1.25f, 0.01f, -0.02f, 0.015f};
    dynem_colour_correction good, bad;
    assert_int_equal(dynem_colour_correction_from_matrix(fwd, &good), DYNEM_OK);
    for (int member = 0; member < 2; ++member)
        for (int i = 0; i < 12; ++i)
            for (int v = 0; v < 3; ++v) {
                bad = good;
                float* m = member ? bad.inverse : bad.matrix;
                m[i] = v == 0 ? NAN : v == 1 ? INFINITY : -INFINITY;
                assert_int_equal(dynem_engine_lighting_from_sh(3, (const float(*)[3])c, &bad, &e),
                                 DYNEM_ERROR_INVALID_ARGUMENT);
                assert_non_null(strstr(dynem_last_error(), "correction"));
            }
    bad = good;
    memset(bad.inverse, 0, sizeof bad.inverse);
    assert_int_equal(dynem_engine_lighting_from_sh(3, (const float(*)[3])c, &bad, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_memory_equal(&e, &before, sizeof e);
    assert_true(strlen(dynem_last_error()) > 0);
    /* only the inverse is used: a zero matrix with the inverse set is that inverse, not identity */
    dynem_engine_lighting with_good, inverse_only, none;
    bad = good;
    memset(bad.matrix, 0, sizeof bad.matrix);
    assert_int_equal(dynem_engine_lighting_from_sh(3, (const float(*)[3])c, &good, &with_good), DYNEM_OK);
    assert_int_equal(dynem_engine_lighting_from_sh(3, (const float(*)[3])c, &bad, &inverse_only), DYNEM_OK);
    assert_int_equal(dynem_engine_lighting_from_sh(3, (const float(*)[3])c, NULL, &none), DYNEM_OK);
    assert_memory_equal(&with_good, &inverse_only, sizeof with_good);
    assert_true(memcmp(with_good.arcore_colour_correction, none.arcore_colour_correction,
                       sizeof none.arcore_colour_correction) != 0);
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
        cmocka_unit_test(test_ambient_is_the_environment_without_the_light),
        cmocka_unit_test(test_light_fraction_is_the_largest_admissible),
        cmocka_unit_test(test_single_light_goes_to_the_main_light),
        cmocka_unit_test(test_without_band1_the_ambient_is_the_full_sh),
        cmocka_unit_test(test_success_keeps_the_last_error),
        cmocka_unit_test(test_arcore_colour_correction),
        cmocka_unit_test(test_pose_from_opengl_camera),
        cmocka_unit_test(test_pose_from_unity_camera),
        cmocka_unit_test(test_bad_input),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
