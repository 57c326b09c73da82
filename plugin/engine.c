/* engine.c — lighting and poses in engine and AR SDK conventions (dynem/engine.h;
 * sources of each convention: docs/ENGINES.md, "Lighting for engine materials").
 *
 * Every SH output comes from one polynomial: the irradiance over π of the ambient (the
 * first 3 bands with the main light's removable part taken out, dynem/engine.h),
 * E(n)/π = Σ p_i P_i(n), P = (1, y, z, x, xy, yz, 3z²−1, xz, x²−y²), which
 * dynem_sh_to_unity_l2 computes in Unity's frame (z negated). Each convention is that
 * polynomial divided by the factor its own evaluator multiplies coefficient i by. */
#include <math.h>
#include <stdbool.h>
#include <string.h>

#include "dynem/engine.h"
#include "dynem/sh.h"
#include "internal.h"

/* ARCore hello_ar's sphericalHarmonicFactors (HelloArActivity.java): its shader
 * (environmental_hdr.frag) gives Σ f_i a_i P_i = E/π, normal in world space. */
static const double arcore_factor[9] = {0.282095, -0.325735, 0.325735, -0.325735, 0.273137,
                                        -0.273137, 0.078848, -0.273137, 0.136569};
/* three.js SphericalHarmonics3.getIrradianceAt (and the shader's shGetIrradianceAt):
 * Σ g_i w_i P_i = E. */
static const double three_factor[9] = {0.886227, 2.0 * 0.511664, 2.0 * 0.511664, 2.0 * 0.511664, 2.0 * 0.429043,
                                       2.0 * 0.429043, 0.247708, 2.0 * 0.429043, 0.429043};
/* Unity's z = −z of the dynem world: the terms odd in z change sign (z, yz, xz). */
static const double unity_to_dynem_sign[9] = {1, 1, -1, 1, 1, -1, 1, -1, 1};

static double srgb_encode(double v)
{
    return v <= 0.0031308 ? 12.92 * v : 1.055 * pow(v, 1.0 / 2.4) - 0.055;
}

/* ARCore reports its RGB scales in gamma space and says to raise them to the power 2.2
 * for linear rendering (LightEstimate.getColorCorrection): a linear ratio r gives r^(1/2.2). */
static double arcore_gamma_scale(double linear_ratio)
{
    return linear_ratio > 0.0 ? pow(linear_ratio, 1.0 / 2.2) : 0.0;
}

/* dynem.h: a correction that is all zero in both members means identity. */
static bool correction_is_zero(const dynem_colour_correction* c)
{
    for (int i = 0; i < 12; ++i)
        if (c->matrix[i] != 0.0f || c->inverse[i] != 0.0f) return false;
    return true;
}

static dynem_status check_correction(const dynem_colour_correction* c, const char* fn)
{
    if (!c) return DYNEM_OK;
    bool inverse_zero = true, matrix_zero = true;
    for (int i = 0; i < 12; ++i) {
        if (!isfinite(c->matrix[i]) || !isfinite(c->inverse[i]))
            return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: correction element %d (%s) is not finite", fn,
                               i, isfinite(c->matrix[i]) ? "inverse" : "matrix");
        inverse_zero &= c->inverse[i] == 0.0f, matrix_zero &= c->matrix[i] == 0.0f;
    }
    if (inverse_zero && !matrix_zero)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT,
                           "%s: correction.matrix is set but correction.inverse is all zero: pass the acquirer's (or "
                           "the session's) correction as is, or dynem_colour_correction_from_matrix()",
                           fn);
    return DYNEM_OK;
}

/* Mean radiance over the sphere (band 0: c0 · Y00) as the camera sees it (the correction's
 * inverse), G-normalised and gamma-encoded, and its luminance sRGB-encoded. */
static void arcore_ambient(const float* c0, const dynem_colour_correction* corr, float out[4])
{
    const double y00 = 0.28209479177387814;
    double mean[3] = {c0[0] * y00, c0[1] * y00, c0[2] * y00}, seen[3];
    if (corr && !correction_is_zero(corr)) {
        const float* m = corr->inverse; /* column-major 3×3, then b */
        for (int r = 0; r < 3; ++r) seen[r] = m[r] * mean[0] + m[3 + r] * mean[1] + m[6 + r] * mean[2] + m[9 + r];
    } else {
        memcpy(seen, mean, sizeof seen);
    }
    memset(out, 0, 4 * sizeof *out);
    if (!(seen[1] > 0.0)) return;
    double lum = 0.2126 * seen[0] + 0.7152 * seen[1] + 0.0722 * seen[2];
    out[0] = (float)arcore_gamma_scale(seen[0] / seen[1]), out[1] = 1.0f;
    out[2] = (float)arcore_gamma_scale(seen[2] / seen[1]);
    out[3] = (float)fmin(fmax(srgb_encode(fmax(lum, 0.0)), 0.0), 1.0);
}

/* ---- main light and the ambient without it ---------------------------------------------- */

typedef struct band1_light {
    bool present;
    double dir[3];    /* unit, towards the light */
    double colour[3]; /* C: irradiance at normal incidence */
    double y[9];      /* Y_i(dir), i < 9: the light's radiance coefficients are C·Y_i */
} band1_light;

/* dynem_sh_dominant_light's light (the same formula), computed here because that
 * function reports a zero band 1 through dynem__fail, which would overwrite
 * dynem_last_error() (and log) during a successful call. */
static band1_light dominant_light(int bands, const float (*radiance)[3])
{
    band1_light m = {0};
    if (bands < 2) return m;
    const double lum[3] = {0.2126, 0.7152, 0.0722}, c1 = 0.48860251190291992;
    double v[3] = {0, 0, 0};
    for (int k = 0; k < 3; ++k)
        for (int ch = 0; ch < 3; ++ch) v[k] += lum[ch] * radiance[1 + k][ch];
    double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (!(n > 0.0)) return m;
    for (int k = 0; k < 3; ++k) m.dir[k] = v[k] / n;
    for (int ch = 0; ch < 3; ++ch)
        m.colour[ch] = (radiance[1][ch] * m.dir[0] + radiance[2][ch] * m.dir[1] + radiance[3][ch] * m.dir[2]) / c1;
    m.present = dynem_sh_eval_basis_d(3, m.dir, m.y) == DYNEM_OK; /* a unit direction: always OK */
    return m;
}

/* scale · (c_i − s·C·Y_i(d)), i < 9, as floats (scale: a power of two, so the float
 * rounding is the same at every scale). */
static void residual(const double (*c)[3], const band1_light* m, double s, double scale, float (*out)[3])
{
    for (int i = 0; i < 9; ++i)
        for (int ch = 0; ch < 3; ++ch) out[i][ch] = (float)(scale * (c[i][ch] - s * m->colour[ch] * m->y[i]));
}

/* ---- the exact minimum of a 3-band irradiance over the sphere ---------------------------- */

/* Eigen-decomposition of a symmetric 3×3 matrix by cyclic Jacobi rotations: a = V diag(w) Vᵀ,
 * the columns of v the eigenvectors. */
static void symmetric_eigen3(const double a_in[3][3], double w[3], double v[3][3])
{
    double a[3][3];
    memcpy(a, a_in, sizeof a);
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) v[i][j] = i == j;
    for (int sweep = 0; sweep < 32; ++sweep) {
        double off = fabs(a[0][1]) + fabs(a[0][2]) + fabs(a[1][2]);
        if (off == 0.0) break;
        for (int p = 0; p < 2; ++p)
            for (int q = p + 1; q < 3; ++q) {
                if (a[p][q] == 0.0) continue;
                double theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                double t = (theta >= 0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
                double c = 1.0 / sqrt(t * t + 1.0), sn = t * c;
                for (int k = 0; k < 3; ++k) { /* a ← Jᵀ a J */
                    double akp = a[k][p], akq = a[k][q];
                    a[k][p] = c * akp - sn * akq, a[k][q] = sn * akp + c * akq;
                }
                for (int k = 0; k < 3; ++k) {
                    double apk = a[p][k], aqk = a[q][k];
                    a[p][k] = c * apk - sn * aqk, a[q][k] = sn * apk + c * aqk;
                }
                for (int k = 0; k < 3; ++k) {
                    double vkp = v[k][p], vkq = v[k][q];
                    v[k][p] = c * vkp - sn * vkq, v[k][q] = sn * vkp + c * vkq;
                }
            }
    }
    for (int i = 0; i < 3; ++i) w[i] = a[i][i];
}

/* min over unit n of nᵀQn + bᵀn (the trust-region subproblem on the sphere's boundary):
 * in Q's eigenbasis the minimiser is y_i = −β_i / (2(q_i − λ)) with λ ≤ q_min the root of
 * Σ y_i² = 1 (found by bisection: Σ y_i² grows with λ); when β has (almost) nothing along
 * q_min's eigenvector (the "hard case") the root is q_min itself and the missing length
 * goes along that eigenvector. */
static double sphere_quadratic_min(const double Q[3][3], const double b[3], double n[3])
{
    double q[3], V[3][3], beta[3], y[3];
    symmetric_eigen3(Q, q, V);
    int lowest = q[0] <= q[1] && q[0] <= q[2] ? 0 : q[1] <= q[2] ? 1 : 2;
    for (int i = 0; i < 3; ++i) beta[i] = V[0][i] * b[0] + V[1][i] * b[1] + V[2][i] * b[2];
    double bnorm = sqrt(beta[0] * beta[0] + beta[1] * beta[1] + beta[2] * beta[2]);
    double lo = q[lowest] - 0.5 * bnorm - 1e-300, hi = q[lowest]; /* length(lo) ≤ 1 */
    for (int it = 0; it < 200 && lo < hi; ++it) {
        double mid = 0.5 * (lo + hi), len2 = 0.0;
        if (mid <= lo || mid >= hi) break;
        for (int i = 0; i < 3; ++i) {
            double yi = beta[i] / (2.0 * (q[i] - mid));
            len2 += yi * yi;
        }
        if (len2 <= 1.0) lo = mid;
        else hi = mid;
    }
    double len2 = 0.0;
    for (int i = 0; i < 3; ++i) {
        double gap = q[i] - lo;
        y[i] = gap > 0.0 ? -beta[i] / (2.0 * gap) : 0.0;
        len2 += y[i] * y[i];
    }
    /* unit length: y_lowest takes what the others leave (the hard case: all of it, on the
     * side that lowers bᵀn; else the bisection's last rounding) */
    double others = len2 - y[lowest] * y[lowest];
    y[lowest] = (beta[lowest] > 0.0 ? -1.0 : 1.0) * sqrt(fmax(0.0, 1.0 - others));
    double value = 0.0;
    for (int i = 0; i < 3; ++i) value += q[i] * y[i] * y[i] + beta[i] * y[i];
    for (int k = 0; k < 3; ++k) n[k] = V[k][0] * y[0] + V[k][1] * y[1] + V[k][2] * y[2];
    return value;
}

/* The irradiance of 3 bands of one channel's coefficients (dynem/sh.h basis: Y_1 ∝ (x, y,
 * z); band 2 ∝ (zx, xy, 3y²−1, yz, z²−x²)) as e0 + bᵀn + nᵀQn. */
static void irradiance_quadratic(const double c[9], double* e0, double b[3], double Q[3][3])
{
    const double k0 = 0.28209479177387814, k1 = 0.48860251190291992, k2 = 1.0925484305920790,
                 k20 = 0.31539156525252001, k22 = 0.54627421529603954;
    const double a0 = M_PI, a1 = 2.0 * M_PI / 3.0, a2 = M_PI / 4.0; /* Â_l */
    *e0 = a0 * k0 * c[0] - a2 * k20 * c[6];
    for (int k = 0; k < 3; ++k) b[k] = a1 * k1 * c[1 + k];
    Q[0][0] = -a2 * k22 * c[8], Q[1][1] = 3.0 * a2 * k20 * c[6], Q[2][2] = a2 * k22 * c[8];
    Q[0][1] = Q[1][0] = 0.5 * a2 * k2 * c[5]; /* xy */
    Q[1][2] = Q[2][1] = 0.5 * a2 * k2 * c[7]; /* yz */
    Q[0][2] = Q[2][0] = 0.5 * a2 * k2 * c[4]; /* zx */
}

/* Minimum over the sphere and channels of the residual's irradiance, exactly (the
 * irradiance of 3 bands is a quadratic form in n), and where it lies. */
static double residual_min(const double (*c)[3], const band1_light* m, double s, double scale, double at[3])
{
    double min = INFINITY;
    for (int ch = 0; ch < 3; ++ch) {
        double r[9], e0, b[3], Q[3][3], n[3];
        for (int i = 0; i < 9; ++i) r[i] = scale * (c[i][ch] - s * m->colour[ch] * m->y[i]);
        irradiance_quadratic(r, &e0, b, Q);
        double e = e0 + sphere_quadratic_min((const double(*)[3])Q, b, n);
        if (e < min) min = e, memcpy(at, n, sizeof n);
    }
    return min;
}

/* At the direction n where the residual was lowest, each channel's E_res(n; s') =
 * E_c(n) − s'·C·E_L(n) is linear in s' and bounds the minimum over the sphere from above
 * (E_L(n) = ¼ + t/2 + (5/16)·P2(t), t = n·d: a unit light's 3-band irradiance). So the
 * largest admissible s is at most where the first of these lines reaches `lowest`
 * (Kelley's cutting plane for a concave function). 2 = no line falls. */
static double cutting_plane(const double (*c)[3], const band1_light* m, double scale, const double n[3], double lowest)
{
    double y[9], t = n[0] * m->dir[0] + n[1] * m->dir[1] + n[2] * m->dir[2], root = 2.0;
    if (dynem_sh_eval_basis_d(3, n, y) != DYNEM_OK) return root;
    double light = 0.25 + 0.5 * t + 5.0 / 16.0 * 0.5 * (3.0 * t * t - 1.0);
    for (int ch = 0; ch < 3; ++ch) {
        double e = 0.0, slope = scale * m->colour[ch] * light;
        for (int i = 0; i < 9; ++i) e += dynem_sh_cosine_lobe(i == 0 ? 0 : i < 4 ? 1 : 2) * scale * c[i][ch] * y[i];
        if (slope > 0.0) root = fmin(root, (e - lowest) / slope);
    }
    return root;
}

/* max over channels of Σ_l Â_l √((2l+1)/4π) ‖c_l‖: a bound on |E(n)| of the first 3 bands
 * (Cauchy–Schwarz within each band), the scale the tolerance is relative to. */
static double irradiance_bound(const double (*c)[3], double scale)
{
    double bound = 0.0;
    for (int ch = 0; ch < 3; ++ch) {
        double b = 0.0;
        for (int l = 0; l < 3; ++l) {
            double norm2 = 0.0;
            for (int i = l * l; i < (l + 1) * (l + 1); ++i) norm2 += c[i][ch] * c[i][ch];
            b += dynem_sh_cosine_lobe(l) * sqrt((2 * l + 1) / (4.0 * M_PI)) * scale * sqrt(norm2);
        }
        bound = fmax(bound, b);
    }
    return bound;
}

/* The largest s in [0, 1] whose residual's irradiance stays ≥ min(0, the environment's own
 * minimum) − LIGHT_TOLERANCE · bound in every channel (dynem/engine.h). The residual's
 * minimum is concave in s (a minimum of functions linear in s), so the admissible s form
 * an interval [0, s_max]: a bracket [lo, hi] shrunk to LIGHT_S_STEP, each trial at the
 * cutting plane's bound (just below it), or the middle when that bound does not shrink
 * the bracket; typically 2–5 minimum searches. The searches run on the coefficients
 * scaled by a power of two to magnitude ~1 (no float overflow). */
#define LIGHT_TOLERANCE 5e-7
#define LIGHT_S_STEP 1e-5
static double removable_fraction(const double (*c)[3], const band1_light* m)
{
    double largest = 0.0, at[3];
    for (int i = 0; i < 9; ++i)
        for (int ch = 0; ch < 3; ++ch) largest = fmax(largest, fabs(c[i][ch]));
    int e;
    frexp(largest, &e);
    double scale = ldexp(1.0, -e);
    double lowest = fmin(residual_min(c, m, 0.0, scale, at), 0.0) - LIGHT_TOLERANCE * irradiance_bound(c, scale);
    if (residual_min(c, m, 1.0, scale, at) >= lowest) return 1.0;
    double lo = 0.0, hi = 1.0;
    for (int it = 0; it < 64 && hi - lo > LIGHT_S_STEP; ++it) {
        double bound = cutting_plane(c, m, scale, at, lowest), trial = bound - 0.5 * LIGHT_S_STEP;
        if (bound < hi) hi = fmax(bound, lo + 0.5 * LIGHT_S_STEP); /* s_max ≤ bound */
        if (!(trial > lo && trial < hi)) trial = 0.5 * (lo + hi);
        if (hi - lo <= LIGHT_S_STEP) break;
        double here[3];
        if (residual_min(c, m, trial, scale, here) >= lowest) lo = trial;
        else hi = trial, memcpy(at, here, sizeof here);
    }
    return lo;
}

/* Fills the main-light fields and the ambient coefficients (the first 3 bands, the
 * removable part of the light taken out). */
static void split_light(int bands, const float (*radiance)[3], dynem_engine_lighting* out, float (*ambient)[3])
{
    double c[9][3];
    for (int i = 0; i < 9; ++i)
        for (int ch = 0; ch < 3; ++ch) c[i][ch] = i < bands * bands ? radiance[i][ch] : 0.0;
    band1_light m = dominant_light(bands, radiance);
    out->has_main_light = m.present;
    double s = m.present ? removable_fraction((const double(*)[3])c, &m) : 0.0;
    residual((const double(*)[3])c, &m, s, 1.0, ambient); /* s = 0: the full coefficients */
    if (!m.present) return; /* the light's fields stay zero */
    for (int k = 0; k < 3; ++k) {
        out->main_light_direction[k] = (float)m.dir[k];
        out->main_light_colour[k] = (float)(s * m.colour[k] / M_PI);
    }
    const float* d = out->main_light_direction;
    out->unity_light_forward[0] = -d[0], out->unity_light_forward[1] = -d[1], out->unity_light_forward[2] = d[2];
}

dynem_status dynem_engine_lighting_from_sh(int bands, const float (*radiance)[3],
                                           const dynem_colour_correction* correction, dynem_engine_lighting* out)
{
    const char* fn = "dynem_engine_lighting_from_sh";
    if (!radiance || !out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    if (bands < 1 || bands > DYNEM_SH_MAX_BANDS)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: bands %d outside 1 … %d", fn, bands,
                           DYNEM_SH_MAX_BANDS);
    for (int i = 0; i < bands * bands; ++i)
        for (int ch = 0; ch < 3; ++ch)
            if (!isfinite(radiance[i][ch]))
                return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: coefficient %d is not finite", fn, i);
    dynem_status st = check_correction(correction, fn);
    if (st != DYNEM_OK) return st;
    dynem_engine_lighting e;
    memset(&e, 0, sizeof e);
    float ambient[9][3];
    split_light(bands, radiance, &e, ambient);
    if ((st = dynem_sh_to_unity_l2(3, (const float(*)[3])ambient, e.unity_sh, e.unity_shader)) != DYNEM_OK) return st;
    for (int i = 0; i < 9; ++i)
        for (int ch = 0; ch < 3; ++ch) {
            double p = unity_to_dynem_sign[i] * e.unity_sh[ch][i]; /* dynem-world polynomial */
            e.arcore_sh[3 * i + ch] = (float)(p / arcore_factor[i]);
            e.webxr_sh[3 * i + ch] = (float)(M_PI * p / three_factor[i]);
        }
    arcore_ambient(radiance[0], correction, e.arcore_colour_correction); /* the whole scene */
    *out = e;
    return DYNEM_OK;
}

/* ---- poses ----------------------------------------------------------------------------- */

static dynem_status check_pose(const float* m, const float* out, const char* fn)
{
    if (!m || !out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    for (int i = 0; i < 16; ++i)
        if (!isfinite(m[i])) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: element %d is not finite", fn, i);
    if (m[3] != 0.0f || m[7] != 0.0f || m[11] != 0.0f || m[15] != 1.0f)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: bottom row (%g %g %g %g) is not (0 0 0 1)", fn,
                           m[3], m[7], m[11], m[15]);
    return DYNEM_OK;
}

/* out = diag(row) · m · diag(col) (column-major): element (r, c) scaled by row[r]·col[c]. */
static void scale_rows_cols(const float m[16], const float row[4], const float col[4], float out[16])
{
    float t[16];
    for (int c = 0; c < 4; ++c)
        for (int r = 0; r < 4; ++r) t[4 * c + r] = row[r] * m[4 * c + r] * col[c];
    memcpy(out, t, sizeof t);
}

dynem_status dynem_pose_from_opengl_camera(const float pose[16], float out[16])
{
    dynem_status st = check_pose(pose, out, "dynem_pose_from_opengl_camera");
    if (st != DYNEM_OK) return st;
    scale_rows_cols(pose, (const float[4]){1, 1, 1, 1}, (const float[4]){1, -1, -1, 1}, out);
    return DYNEM_OK;
}

dynem_status dynem_pose_from_unity_camera(const float local_to_world[16], float out[16])
{
    dynem_status st = check_pose(local_to_world, out, "dynem_pose_from_unity_camera");
    if (st != DYNEM_OK) return st;
    scale_rows_cols(local_to_world, (const float[4]){1, 1, -1, 1}, (const float[4]){1, -1, 1, 1}, out);
    return DYNEM_OK;
}
