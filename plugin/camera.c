/* camera.c — the camera geometry and checks every acquisition stage shares: the frame
 * geometry (depth → world → colour camera), pose and intrinsics validation, the sRGB
 * curve, and the Brown camera model (distort, project, unproject). Stage 1 (frame.c) has
 * its own batched, branch-free form of the same projection. */
#include "acquire_internal.h"

#include <cglm/cglm.h>
#include <math.h>
#include <string.h>

/* ---------------------------------------------------------------- geometry */

/* [R | t]⁻¹ = [Rᵀ | −Rᵀt] in place. The scalar cglm calls rather than glm_inv_tr, whose
 * SSE version sums Rᵀt in another order: the EM stays bit-identical to earlier builds. */
void dynem__rigid_invert(mat4 m)
{
    mat3 rt;
    vec3 t;
    glm_mat4_pick3t(m, rt);
    glm_mat3_mulv(rt, m[3], t);
    glm_vec3_negate(t);
    glm_mat4_ins3(rt, m);
    glm_vec3_copy(t, m[3]);
    m[0][3] = m[1][3] = m[2][3] = 0, m[3][3] = 1;
}

void dynem__frame_geom_make(const float depth_pose[16], const float colour_pose[16], dynem__frame_geom* g)
{
    CGLM_ALIGN_MAT mat4 depth_to_world, world_to_colour, depth_to_colour; /* cglm's SSE loads need alignment */
    memcpy(depth_to_world, depth_pose, sizeof depth_to_world);
    memcpy(world_to_colour, colour_pose, sizeof world_to_colour);
    dynem__rigid_invert(world_to_colour);
    glm_mat4_mul(world_to_colour, depth_to_world, depth_to_colour);
    memcpy(g->depth_to_world, depth_to_world, sizeof g->depth_to_world);
    memcpy(g->depth_to_colour, depth_to_colour, sizeof g->depth_to_colour);
    memcpy(g->device, depth_to_world[3], sizeof g->device);
}

const char* dynem__pose_problem(const float p[16])
{
    for (int i = 0; i < 16; ++i)
        if (!isfinite(p[i])) return "pose has a NaN or Inf entry";
    if (fabsf(p[3]) > 1e-5f || fabsf(p[7]) > 1e-5f || fabsf(p[11]) > 1e-5f || fabsf(p[15] - 1) > 1e-5f)
        return "pose bottom row is not (0 0 0 1) (column-major float[16] expected)";
    double det;
    if (dynem__rotation_error(p, 4, &det) > 1e-3)
        return "pose rotation is not orthonormal (max |RtR - I| > 1e-3); poses are rejected, not normalised";
    if (det <= 0) return "pose rotation is a reflection (det <= 0)";
    for (int i = 12; i < 15; ++i)
        if (fabsf(p[i]) > 1e6f) return "pose translation is out of range (> 1e6 m)";
    return NULL;
}

const char* dynem__intrinsics_problem(const dynem_intrinsics* k)
{
    if (!isfinite(k->fx) || !isfinite(k->fy) || !isfinite(k->cx) || !isfinite(k->cy))
        return "intrinsics have a NaN or Inf entry";
    if (k->fx <= 0 || k->fy <= 0) return "intrinsics fx, fy must be > 0";
    if (k->fx > 1e6f || k->fy > 1e6f || fabsf(k->cx) > 1e6f || fabsf(k->cy) > 1e6f) return "intrinsics out of range";
    if (k->distortion_count != 0 && k->distortion_count != 3 && k->distortion_count != 5)
        return "distortion_count must be 0, 3 or 5";
    for (int i = 0; i < k->distortion_count; ++i)
        if (!isfinite(k->distortion[i]) || fabsf(k->distortion[i]) > 1e3f)
            return "distortion coefficient is NaN, Inf or out of range";
    return NULL;
}

/* ---------------------------------------------------------------- sRGB */

float dynem__srgb_to_linear(float v)
{
    if (v <= 0.04045f) return v / 12.92f;
    return powf((v + 0.055f) / 1.055f, 2.4f);
}

float dynem__linear_to_srgb(float v)
{
    if (v <= 0.0031308f) return 12.92f * v;
    return 1.055f * powf(v, 1 / 2.4f) - 0.055f;
}

/* ---------------------------------------------------------------- cameras */

static inline void distort(const dynem_intrinsics* k, float x, float y, float* xd, float* yd)
{
    if (k->distortion_count == 0) {
        *xd = x, *yd = y;
        return;
    }
    float r2 = x * x + y * y;
    const float* c = k->distortion;
    if (k->distortion_count == 3) {
        float radial = 1 + r2 * (c[0] + r2 * (c[1] + r2 * c[2]));
        *xd = x * radial, *yd = y * radial;
        return;
    }
    float radial = 1 + r2 * (c[0] + r2 * (c[1] + r2 * c[4]));
    *xd = x * radial + 2 * c[2] * x * y + c[3] * (r2 + 2 * x * x);
    *yd = y * radial + c[2] * (r2 + 2 * y * y) + 2 * c[3] * x * y;
}

static inline bool project(const dynem_intrinsics* k, const float p[3], float* u, float* v)
{
    if (!(p[2] > 1e-6f)) return false;
    float inv = 1 / p[2], xd, yd;
    distort(k, p[0] * inv, p[1] * inv, &xd, &yd);
    *u = k->fx * xd + k->cx;
    *v = k->fy * yd + k->cy;
    return *u > -1e30f && *u < 1e30f && *v > -1e30f && *v < 1e30f; /* finite (NaN fails) */
}

bool dynem__project(const dynem_intrinsics* k, const float p[3], float* u, float* v) { return project(k, p, u, v); }

void dynem__unproject(const dynem_intrinsics* k, float u, float v, float* x, float* y)
{
    float xd = (u - k->cx) / k->fx, yd = (v - k->cy) / k->fy;
    float xu = xd, yu = yd;
    if (k->distortion_count) {
        /* Fixed-point iteration (as OpenCV's undistortPoints): converges for the
         * moderate distortion of phone cameras. */
        for (int it = 0; it < 20; ++it) {
            float xx, yy;
            distort(k, xu, yu, &xx, &yy);
            xu += xd - xx, yu += yd - yy;
        }
    }
    *x = xu, *y = yu;
}
