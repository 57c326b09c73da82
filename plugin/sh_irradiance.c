/* sh_irradiance.c — SH evaluation, clamped-cosine convolution (irradiance), deringing
 * windows with an automatic mode for any band count, adaptive band count, and the
 * engine-facing L2 layout and dominant light. */
#include "dynem/sh.h"
#include "internal.h"
#include "sh_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define PI_D 3.14159265358979323846

static dynem_status check_bands(int bands, int min, const char* fn)
{
    if (bands < min || bands > DYNEM_SH_MAX_BANDS)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: bands %d outside [%d, %d]", fn, bands, min,
                           DYNEM_SH_MAX_BANDS);
    return DYNEM_OK;
}

static dynem_status check_coeffs(int bands, const float (*c)[3], const char* fn)
{
    if (!c) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: coefficients are NULL", fn);
    for (int i = 0; i < bands * bands; ++i)
        for (int ch = 0; ch < 3; ++ch)
            if (!isfinite(c[i][ch]))
                return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: coefficient %d channel %d is not finite",
                                   fn, i, ch);
    return DYNEM_OK;
}

double dynem_sh_cosine_lobe(int l)
{
    if (l < 0) return NAN;
    if (l == 0) return PI_D;
    if (l == 1) return 2.0 * PI_D / 3.0;
    if (l & 1) return 0.0;
    /* Â_l = 2π (−1)^(l/2−1) / ((l+2)(l−1)) · l! / (2^l ((l/2)!)²); the last factor is
     * Π_{k=1}^{l/2} (2k−1)/(2k), computed as a product (no factorials). */
    double r = 1.0;
    for (int k = 1; k <= l / 2; ++k) r *= (2.0 * k - 1.0) / (2.0 * k);
    double sign = ((l / 2 - 1) & 1) ? -1.0 : 1.0;
    return 2.0 * PI_D * sign / ((l + 2.0) * (l - 1.0)) * r;
}

static dynem_status unit_dir(const float d[3], double out[3], const char* fn)
{
    double x = d[0], y = d[1], z = d[2], n = sqrt(x * x + y * y + z * z);
    if (!isfinite(n) || n == 0.0)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: direction is zero or not finite", fn);
    out[0] = x / n, out[1] = y / n, out[2] = z / n;
    return DYNEM_OK;
}

/* Σ_i w_l(i) c_i Y_i(d) in double; w may be NULL (all 1). */
static void eval_weighted(int bands, const float (*c)[3], const double* wl, const double d[3], double out[3])
{
    double y[DYNEM_SH_MAX_COEFFS];
    dynem__sh_eval_unit(bands, d[0], d[1], d[2], y);
    double s[3] = {0, 0, 0};
    for (int l = 0; l < bands; ++l) {
        double w = wl ? wl[l] : 1.0;
        for (int i = l * l; i < (l + 1) * (l + 1); ++i)
            for (int ch = 0; ch < 3; ++ch) s[ch] += w * c[i][ch] * y[i];
    }
    out[0] = s[0], out[1] = s[1], out[2] = s[2];
}

dynem_status dynem_sh_eval(int bands, const float (*coeffs)[3], const float dir[3], float out_rgb[3])
{
    const char* fn = "dynem_sh_eval";
    dynem_status st = check_bands(bands, 1, fn);
    if (st) return st;
    if (!coeffs || !dir || !out_rgb) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    if ((st = check_coeffs(bands, coeffs, fn))) return st;
    double d[3], r[3];
    if ((st = unit_dir(dir, d, fn))) return st;
    eval_weighted(bands, coeffs, NULL, d, r);
    for (int ch = 0; ch < 3; ++ch) out_rgb[ch] = (float)r[ch];
    return DYNEM_OK;
}

static void lobe_table(int bands, double* a)
{
    for (int l = 0; l < bands; ++l) a[l] = dynem_sh_cosine_lobe(l);
}

dynem_status dynem_sh_to_irradiance(int bands, const float (*radiance)[3], float (*irradiance)[3])
{
    const char* fn = "dynem_sh_to_irradiance";
    dynem_status st = check_bands(bands, 1, fn);
    if (st) return st;
    if (!radiance || !irradiance) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    if ((st = check_coeffs(bands, radiance, fn))) return st;
    for (int l = 0; l < bands; ++l) {
        double a = dynem_sh_cosine_lobe(l);
        for (int i = l * l; i < (l + 1) * (l + 1); ++i)
            for (int ch = 0; ch < 3; ++ch) irradiance[i][ch] = (float)(a * radiance[i][ch]);
    }
    return DYNEM_OK;
}

dynem_status dynem_sh_irradiance(int bands, const float (*radiance)[3], const float normal[3], float out_rgb[3])
{
    return dynem_sh_irradiance_batch(bands, radiance, 1, normal, out_rgb);
}

dynem_status dynem_sh_irradiance_batch(int bands, const float (*radiance)[3], size_t n, const float* normals,
                                       float* out_rgb)
{
    const char* fn = "dynem_sh_irradiance";
    dynem_status st = check_bands(bands, 1, fn);
    if (st) return st;
    if (!radiance || (n && (!normals || !out_rgb)))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    if ((st = check_coeffs(bands, radiance, fn))) return st;
    for (size_t k = 0; k < n; ++k) {
        double d[3];
        if ((st = unit_dir(normals + 3 * k, d, fn))) return st;
    }
    double a[DYNEM_SH_MAX_BANDS];
    lobe_table(bands, a);
    for (size_t k = 0; k < n; ++k) {
        double d[3], r[3];
        unit_dir(normals + 3 * k, d, fn);
        eval_weighted(bands, radiance, a, d, r);
        for (int ch = 0; ch < 3; ++ch) out_rgb[3 * k + ch] = (float)r[ch];
    }
    return DYNEM_OK;
}

/* ---- minimum of the irradiance over the sphere -------------------------------------- */

static void dir_of(double theta, double phi, double d[3])
{
    d[0] = sin(theta) * sin(phi), d[1] = cos(theta), d[2] = sin(theta) * cos(phi);
}

/* The search grid: (θ, φ) spacing well below the shortest lobe of band B−1. With a
 * cache (for repeated searches on one band count, as the automatic window does), the
 * basis at every grid point is evaluated once. */
typedef struct sphere_grid {
    int bands, nt, np, n;
    double* y; /* n × bands², or NULL: evaluate on the fly */
} sphere_grid;

static void grid_point(const sphere_grid* g, int k, double* theta, double* phi)
{
    if (k == 0) *theta = 0.0, *phi = 0.0;
    else if (k == g->n - 1) *theta = PI_D, *phi = 0.0;
    else *theta = PI_D * (1 + (k - 1) / g->np) / g->nt, *phi = 2.0 * PI_D * ((k - 1) % g->np) / g->np;
}

static sphere_grid grid_make(int bands, int cache)
{
    sphere_grid g = {bands, 8 * bands + 8, 0, 0, NULL};
    g.np = 2 * g.nt;
    g.n = (g.nt - 1) * g.np + 2;
    if (cache && (g.y = malloc((size_t)g.n * bands * bands * sizeof(double)))) {
        for (int k = 0; k < g.n; ++k) {
            double t, ph, d[3];
            grid_point(&g, k, &t, &ph);
            dir_of(t, ph, d);
            dynem__sh_eval_unit(bands, d[0], d[1], d[2], g.y + (size_t)k * bands * bands);
        }
    }
    return g;
}

static double min_channel_cw(int bands, const double (*cw)[3], const double d[3])
{
    double y[DYNEM_SH_MAX_COEFFS], r0 = 0, r1 = 0, r2 = 0;
    dynem__sh_eval_unit(bands, d[0], d[1], d[2], y);
    for (int i = 0; i < bands * bands; ++i) r0 += cw[i][0] * y[i], r1 += cw[i][1] * y[i], r2 += cw[i][2] * y[i];
    return fmin(r0, fmin(r1, r2));
}

/* Pattern search in (θ, φ) from a start point, halving the step down to 1e-6 rad (the
 * value error is second order in the step: far below any tolerance). cw = weighted
 * coefficients. */
static double refine(int bands, const double (*cw)[3], double* t, double* ph, double v, double step)
{
    static const int off[8][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}, {1, 1}, {1, -1}, {-1, 1}, {-1, -1}};
    while (step > 1e-6) {
        int moved = 0;
        for (int o = 0; o < 8; ++o) {
            double t2 = *t + off[o][0] * step, p2 = *ph + off[o][1] * step / fmax(sin(*t), 0.05), d[3];
            dir_of(t2, p2, d);
            double v2 = min_channel_cw(bands, cw, d);
            if (v2 < v) v = v2, *t = t2, *ph = p2, moved = 1;
        }
        if (!moved) step *= 0.5;
    }
    return v;
}

/* Minimum over the sphere of the lowest channel of Σ wl_l c_lm Y_lm: the grid, then
 * pattern search from the lowest cells. */
static double sphere_min(const sphere_grid* g, const float (*c)[3], const double* wl, double best_dir[3])
{
    int bands = g->bands, nc = bands * bands;
    enum { KEEP = 4 };
    double best[KEEP], bt[KEEP], bp[KEEP], cw[DYNEM_SH_MAX_COEFFS][3];
    for (int k = 0; k < KEEP; ++k) best[k] = INFINITY, bt[k] = bp[k] = 0;
    for (int l = 0; l < bands; ++l)
        for (int i = l * l; i < (l + 1) * (l + 1); ++i)
            for (int ch = 0; ch < 3; ++ch) cw[i][ch] = wl[l] * c[i][ch];
    for (int k = 0; k < g->n; ++k) {
        double t, ph, v;
        grid_point(g, k, &t, &ph);
        if (g->y) {
            const double* y = g->y + (size_t)k * nc;
            double r0 = 0, r1 = 0, r2 = 0;
            for (int i = 0; i < nc; ++i) r0 += cw[i][0] * y[i], r1 += cw[i][1] * y[i], r2 += cw[i][2] * y[i];
            v = fmin(r0, fmin(r1, r2));
        } else {
            double d[3];
            dir_of(t, ph, d);
            v = min_channel_cw(bands, (const double (*)[3])cw, d);
        }
        int worst = 0;
        for (int q = 1; q < KEEP; ++q)
            if (best[q] > best[worst]) worst = q;
        if (v < best[worst]) best[worst] = v, bt[worst] = t, bp[worst] = ph;
    }
    double result = INFINITY;
    for (int k = 0; k < KEEP; ++k) {
        double t = bt[k], ph = bp[k];
        double v = refine(bands, (const double (*)[3])cw, &t, &ph, best[k], PI_D / g->nt);
        if (v < result) {
            result = v;
            if (best_dir) dir_of(t, ph, best_dir);
        }
    }
    return result;
}

dynem_status dynem_sh_min_irradiance(int bands, const float (*radiance)[3], double* out_min, float out_dir[3])
{
    const char* fn = "dynem_sh_min_irradiance";
    dynem_status st = check_bands(bands, 1, fn);
    if (st) return st;
    if ((st = check_coeffs(bands, radiance, fn))) return st;
    if (!out_min) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: out_min is NULL", fn);
    double a[DYNEM_SH_MAX_BANDS], d[3];
    lobe_table(bands, a);
    sphere_grid g = grid_make(bands, 0);
    *out_min = sphere_min(&g, radiance, a, d);
    if (out_dir)
        for (int k = 0; k < 3; ++k) out_dir[k] = (float)d[k];
    return DYNEM_OK;
}

/* ---- windows ------------------------------------------------------------------------ */

static double window_weight(dynem_sh_window_kind kind, int l, double width, double power)
{
    if (kind == DYNEM_SH_WINDOW_NONE || l == 0 || isinf(width)) return 1.0;
    if (l >= width) return 0.0;
    double x = PI_D * l / width;
    if (kind == DYNEM_SH_WINDOW_HANN) return 0.5 * (1.0 + cos(x));
    return pow(sin(x) / x, power); /* Lanczos σ factor (power 1 = plain σ) */
}

static double windowed_min(const sphere_grid* g, const float (*c)[3], dynem_sh_window_kind kind, double width,
                           double power)
{
    double wl[DYNEM_SH_MAX_BANDS] = {0}, d[3];
    for (int l = 0; l < g->bands; ++l) wl[l] = dynem_sh_cosine_lobe(l) * window_weight(kind, l, width, power);
    return sphere_min(g, c, wl, d);
}

/* The automatic family, by strength s: s ≤ 1 → Lanczos σ with width bands/s (s → 0 is
 * no window); s > 1 → σ^s at width = bands. Every band's weight falls monotonically
 * with s and no band is cut abruptly (an abrupt cut would ring again), and s → ∞ keeps
 * only l = 0, non-negative for non-negative mean radiance. */
static void strength_params(int bands, double s, double* width, double* power)
{
    if (s <= 0.0) *width = INFINITY, *power = 1.0;
    else if (s <= 1.0) *width = bands / s, *power = 1.0;
    else *width = bands, *power = s;
}

static int feasible(const sphere_grid* g, const float (*c)[3], double s)
{
    double w, p;
    strength_params(g->bands, s, &w, &p);
    return windowed_min(g, c, DYNEM_SH_WINDOW_LANCZOS, w, p) >= 0.0;
}

/* Smallest strength whose windowed irradiance is ≥ 0: grow until feasible, then bisect. */
static double auto_strength(const sphere_grid* g, const float (*c)[3])
{
    double lo = 0.0, hi = 1.0;
    while (!feasible(g, c, hi)) {
        lo = hi, hi *= 2.0;
        if (hi > 1e6) return hi; /* mean radiance ≤ 0: nothing works; strongest */
    }
    for (int it = 0; it < 40 && hi - lo > 1e-4 * hi; ++it) {
        double m = 0.5 * (lo + hi);
        if (feasible(g, c, m)) hi = m;
        else lo = m;
    }
    return hi;
}

static void apply_weights(int bands, float (*coeffs)[3], dynem_sh_window_kind kind, double width, double power)
{
    for (int l = 0; l < bands; ++l) {
        double w = window_weight(kind, l, width, power);
        for (int i = l * l; i < (l + 1) * (l + 1); ++i)
            for (int ch = 0; ch < 3; ++ch) coeffs[i][ch] = (float)(w * coeffs[i][ch]);
    }
}

dynem_status dynem_sh_window(int bands, float (*coeffs)[3], dynem_sh_window_kind kind, double width,
                             dynem_sh_window_result* result)
{
    const char* fn = "dynem_sh_window";
    dynem_status st = check_bands(bands, 1, fn);
    if (st) return st;
    if ((st = check_coeffs(bands, (const float (*)[3])coeffs, fn))) return st;
    if ((unsigned)kind > DYNEM_SH_WINDOW_AUTO)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: unknown window kind %d", fn, (int)kind);
    if (isnan(width)) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: width is NaN", fn);
    const float (*cc)[3] = (const float (*)[3])coeffs;
    double before = NAN, power = 1.0, strength = 0.0;
    sphere_grid g = grid_make(bands, kind == DYNEM_SH_WINDOW_AUTO);
    if (result || kind == DYNEM_SH_WINDOW_AUTO) before = windowed_min(&g, cc, DYNEM_SH_WINDOW_NONE, INFINITY, 1.0);
    dynem_sh_window_kind apply = kind;
    if (kind == DYNEM_SH_WINDOW_NONE) {
        width = INFINITY;
    } else if (kind == DYNEM_SH_WINDOW_AUTO) {
        strength = before >= 0.0 ? 0.0 : auto_strength(&g, cc);
        strength_params(bands, strength, &width, &power);
        apply = DYNEM_SH_WINDOW_LANCZOS;
    } else if (!(width > 0.0)) {
        width = bands;
    }
    apply_weights(bands, coeffs, apply, width, power);
    if (result) {
        result->width = width;
        result->power = power;
        result->strength = strength;
        result->min_irradiance_before = before;
        result->min_irradiance = windowed_min(&g, cc, DYNEM_SH_WINDOW_NONE, INFINITY, 1.0);
    }
    free(g.y);
    return DYNEM_OK;
}

dynem_status dynem_sh_window_lanczos(int bands, float (*coeffs)[3], double width, double power)
{
    const char* fn = "dynem_sh_window_lanczos";
    dynem_status st = check_bands(bands, 1, fn);
    if (st) return st;
    if ((st = check_coeffs(bands, (const float (*)[3])coeffs, fn))) return st;
    if (!(width > 0.0) || !(power > 0.0) || isinf(power))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: width %g and power %g must be > 0", fn, width, power);
    apply_weights(bands, coeffs, DYNEM_SH_WINDOW_LANCZOS, width, power);
    return DYNEM_OK;
}

/* ---- adaptive band count -------------------------------------------------------------- */

dynem_status dynem_sh_bands_for_tolerance(int bands, const float (*radiance)[3], double tolerance, int* out_bands,
                                          double* out_bound)
{
    const char* fn = "dynem_sh_bands_for_tolerance";
    dynem_status st = check_bands(bands, 1, fn);
    if (st) return st;
    if ((st = check_coeffs(bands, radiance, fn))) return st;
    if (!out_bands) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: out_bands is NULL", fn);
    if (!(tolerance >= 0.0) || isinf(tolerance))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: tolerance %g must be finite and >= 0", fn, tolerance);
    double e[DYNEM_SH_MAX_BANDS][3] = {{0}}, total[3] = {0, 0, 0};
    for (int l = 0; l < bands; ++l) {
        double a = dynem_sh_cosine_lobe(l);
        for (int i = l * l; i < (l + 1) * (l + 1); ++i)
            for (int ch = 0; ch < 3; ++ch) e[l][ch] += a * a * (double)radiance[i][ch] * radiance[i][ch];
        for (int ch = 0; ch < 3; ++ch) total[ch] += e[l][ch];
    }
    int chosen = bands;
    double bound = 0.0;
    for (int b = 1; b <= bands; ++b) {
        double worst = 0.0;
        for (int ch = 0; ch < 3; ++ch) {
            double tail = 0.0;
            for (int l = b; l < bands; ++l) tail += e[l][ch];
            double rel = total[ch] > 0.0 ? sqrt(tail / total[ch]) : 0.0;
            worst = fmax(worst, rel);
        }
        if (worst <= tolerance) {
            chosen = b, bound = worst;
            break;
        }
    }
    *out_bands = chosen;
    if (out_bound) *out_bound = bound;
    return DYNEM_OK;
}

/* ---- engine output --------------------------------------------------------------------- */

dynem_status dynem_sh_to_unity_l2(int bands, const float (*radiance)[3], float sh[3][9], float shader[7][4])
{
    const char* fn = "dynem_sh_to_unity_l2";
    dynem_status st = check_bands(bands, 1, fn);
    if (st) return st;
    if ((st = check_coeffs(bands, radiance, fn))) return st;
    if (!sh) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: sh is NULL", fn);
    const double k0 = 0.28209479177387814, k1 = 0.48860251190291992, k2 = 1.0925484305920790,
                 k20 = 0.31539156525252001, k22 = 0.54627421529603954;
    for (int ch = 0; ch < 3; ++ch) {
        double c[9] = {0};
        for (int i = 0; i < 9 && i < bands * bands; ++i) c[i] = radiance[i][ch];
        /* irradiance / π as a polynomial in the dynem world's (x, y, z) */
        double a0 = 1.0, a1 = 2.0 / 3.0, a2 = 0.25;
        double cst = a0 * k0 * c[0];
        double lx = a1 * k1 * c[1], ly = a1 * k1 * c[2], lz = a1 * k1 * c[3];
        /* band 2 (SH frame (X,Y,Z) = (z,x,y)): Y2-2 = k2 zx, Y2-1 = k2 xy, Y20 = k20 (3y²−1),
         * Y21 = k2 yz, Y22 = k22 (z² − x²) */
        double qzx = a2 * k2 * c[4], qxy = a2 * k2 * c[5], qyz = a2 * k2 * c[7];
        double qyy = a2 * k20 * 3.0 * c[6], qzz = a2 * k22 * c[8], qxx = -a2 * k22 * c[8];
        cst -= a2 * k20 * c[6];
        /* to Unity's frame: x_u = x, y_u = y, z_u = −z */
        double Lx = lx, Ly = ly, Lz = -lz, Qxy = qxy, Qyz = -qyz, Qxz = -qzx;
        /* Q_xx x² + Q_yy y² + Q_zz z² = α (x²−y²) + β (3z²−1) + γ on the unit sphere */
        double alpha = 0.5 * (qxx - qyy), beta = (2.0 * qzz - qxx - qyy) / 6.0, gamma = qzz - 2.0 * beta;
        double out[9] = {cst + gamma, Ly, Lz, Lx, Qxy, Qyz, beta, Qxz, alpha};
        for (int i = 0; i < 9; ++i) sh[ch][i] = (float)out[i];
    }
    if (shader) {
        for (int ch = 0; ch < 3; ++ch) {
            shader[ch][0] = sh[ch][3], shader[ch][1] = sh[ch][1], shader[ch][2] = sh[ch][2];
            shader[ch][3] = sh[ch][0] - sh[ch][6];
            shader[3 + ch][0] = sh[ch][4], shader[3 + ch][1] = sh[ch][5], shader[3 + ch][2] = 3.0f * sh[ch][6];
            shader[3 + ch][3] = sh[ch][7];
        }
        shader[6][0] = sh[0][8], shader[6][1] = sh[1][8], shader[6][2] = sh[2][8], shader[6][3] = 1.0f;
    }
    return DYNEM_OK;
}

dynem_status dynem_sh_dominant_light(int bands, const float (*radiance)[3], float dir[3], float rgb[3])
{
    const char* fn = "dynem_sh_dominant_light";
    dynem_status st = check_bands(bands, 2, fn);
    if (st) return st;
    if ((st = check_coeffs(bands, radiance, fn))) return st;
    if (!dir || !rgb) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    /* Rec. 709 luminance weights for the direction; (c_1,-1, c_1,0, c_1,1) ∝ (x, y, z). */
    const double lum[3] = {0.2126, 0.7152, 0.0722};
    double v[3] = {0, 0, 0};
    for (int k = 0; k < 3; ++k)
        for (int ch = 0; ch < 3; ++ch) v[k] += lum[ch] * radiance[1 + k][ch];
    double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (!(n > 0.0)) return dynem__fail(NULL, DYNEM_ERROR_NO_DATA, "%s: band 1 is zero: no dominant direction", fn);
    double d[3] = {v[0] / n, v[1] / n, v[2] / n};
    const double c1 = 0.48860251190291992;
    for (int ch = 0; ch < 3; ++ch) {
        double dot = radiance[1][ch] * d[0] + radiance[2][ch] * d[1] + radiance[3][ch] * d[2];
        rgb[ch] = (float)(dot / c1);
    }
    for (int k = 0; k < 3; ++k) dir[k] = (float)d[k];
    return DYNEM_OK;
}
