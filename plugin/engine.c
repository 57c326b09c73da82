/* engine.c — lighting and poses in engine and AR SDK conventions (dynem/engine.h;
 * sources of each convention: docs/ENGINES.md, "Lighting for engine materials").
 *
 * Every SH output comes from one polynomial: the first 3 bands' irradiance over π,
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

static bool correction_is_zero(const dynem_colour_correction* c)
{
    for (int i = 0; i < 12; ++i)
        if (c->inverse[i] != 0.0f) return false;
    return true;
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

static void main_light(int bands, const float (*radiance)[3], dynem_engine_lighting* out)
{
    float dir[3], colour[3];
    out->has_main_light = bands >= 2 && dynem_sh_dominant_light(bands, radiance, dir, colour) == DYNEM_OK;
    if (!out->has_main_light) return; /* fields stay zero */
    for (int k = 0; k < 3; ++k) {
        out->main_light_direction[k] = dir[k];
        out->main_light_colour[k] = (float)(colour[k] / M_PI);
    }
    out->unity_light_forward[0] = -dir[0], out->unity_light_forward[1] = -dir[1];
    out->unity_light_forward[2] = dir[2];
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
    dynem_engine_lighting e;
    memset(&e, 0, sizeof e);
    dynem_status st = dynem_sh_to_unity_l2(bands, radiance, e.unity_sh, e.unity_shader);
    if (st != DYNEM_OK) return st;
    for (int i = 0; i < 9; ++i)
        for (int ch = 0; ch < 3; ++ch) {
            double p = unity_to_dynem_sign[i] * e.unity_sh[ch][i]; /* dynem-world polynomial */
            e.arcore_sh[3 * i + ch] = (float)(p / arcore_factor[i]);
            e.webxr_sh[3 * i + ch] = (float)(M_PI * p / three_factor[i]);
        }
    main_light(bands, radiance, &e);
    arcore_ambient(radiance[0], correction, e.arcore_colour_correction);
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
