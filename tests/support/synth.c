/* synth.c — the synthetic RGB-D sequence of synth.h: analytic ray casting against
 * axis-aligned rectangles (16 of them; Embree would be overkill for that scene). */
#include "synth.h"
/* The ground truth's camera model and equirect mapping: the tests' independent reference
 * (never the library's own camera model or equirect mapping, which the sequence is there
 * to test). Only public headers, cglm and the oracle: this file is test support, linked
 * against the shared library. */
#include "oracle.h"

#include <cglm/cglm.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846

/* ---- rigid transforms (cglm; its SSE loads need aligned copies of the float[16]) ---- */

static void mat4_mul(const float a[16], const float b[16], float out[16])
{
    CGLM_ALIGN_MAT mat4 ma, mb, mo;
    memcpy(ma, a, sizeof ma);
    memcpy(mb, b, sizeof mb);
    glm_mat4_mul(ma, mb, mo);
    memcpy(out, mo, sizeof mo);
}

/* [R | t]⁻¹ = [Rᵀ | −Rᵀt]. Scalar cglm (pick3t, mat3_mulv) rather than glm_inv_tr, whose
 * SSE sum runs in another order: the ground truth stays bit-identical to earlier runs. */
static void rigid_inverse(const float m[16], float out[16])
{
    CGLM_ALIGN_MAT mat4 mm, inv = GLM_MAT4_IDENTITY_INIT;
    mat3 rt;
    vec3 t;
    memcpy(mm, m, sizeof mm);
    glm_mat4_pick3t(mm, rt);
    glm_mat3_mulv(rt, mm[3], t);
    glm_vec3_negate(t);
    glm_mat4_ins3(rt, inv);
    glm_vec3_copy(t, inv[3]);
    memcpy(out, inv, sizeof inv);
}

/* R p + t (the sum in the order x, y, z, then t, as before). */
static void rigid_apply(const float m[16], const float p[3], float out[3])
{
    CGLM_ALIGN_MAT mat4 mm;
    mat3 r;
    vec3 q;
    memcpy(mm, m, sizeof mm);
    memcpy(q, p, sizeof q);
    glm_mat4_pick3(mm, r);
    glm_mat3_mulv(r, q, out);
    glm_vec3_add(out, mm[3], out);
}

/* sRGB encoding (IEC 61966-2-1), as a camera writes it. */
static float linear_to_srgb(float v)
{
    if (v <= 0.0031308f) return 12.92f * v;
    return 1.055f * powf(v, 1 / 2.4f) - 0.055f;
}

enum material { M_WALL_PX, M_WALL_NX, M_WALL_PZ, M_WALL_NZ, M_FLOOR, M_CEILING, M_TABLE, M_RED, M_GREEN, M_BLUE,
                M_LIGHT, M_SCREEN };

typedef struct rect {
    int axis;          /* normal axis */
    float c;           /* plane coordinate */
    float lo[2], hi[2];/* bounds on the two other axes (in increasing axis order) */
    int material;
} rect;

struct dynem__synth {
    dynem__synth_desc d;
    rect rects[24];
    int rect_count;
    float origin[3];
    dynem_intrinsics depth_k, colour_k;
    float depth_to_colour_rig[16]; /* colour camera pose in the depth sensor frame */
    float* exposure;
    float (*wb)[3];
    float* depth_rays;   /* undistorted (x/z, y/z) per depth pixel */
    float* colour_rays;  /* per colour pixel */
};

/* Undistorted (x/z, y/z) of every pixel of a w×h camera, from the reference model. */
static bool camera_rays(const dynem_intrinsics* k, int w, int h, float* rays)
{
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            double rx, ry;
            if (!oracle_unproject(k, x, y, &rx, &ry)) return false;
            rays[2 * ((size_t)y * w + x)] = (float)rx, rays[2 * ((size_t)y * w + x) + 1] = (float)ry;
        }
    return true;
}

static bool project(const dynem_intrinsics* k, const float p[3], float* u, float* v)
{
    const double pd[3] = {p[0], p[1], p[2]};
    double ud, vd;
    if (!oracle_project(k, pd, &ud, &vd)) return false;
    *u = (float)ud, *v = (float)vd;
    return true;
}

static void texel_dir(int W, int H, int32_t t, float d[3])
{
    double dd[3];
    oracle_equirect_dir(W, H, t % W, t / W, dd);
    d[0] = (float)dd[0], d[1] = (float)dd[1], d[2] = (float)dd[2];
}

static void add(dynem__synth* s, int axis, float c, float lo0, float hi0, float lo1, float hi1, int m)
{
    s->rects[s->rect_count++] = (rect){axis, c, {lo0, lo1}, {hi0, hi1}, m};
}

/* ---------------------------------------------------------------- random */

static uint64_t splitmix(uint64_t* x)
{
    uint64_t z = (*x += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}
static float uniform(uint64_t* x) { return (float)((splitmix(x) >> 40) * (1.0 / (1 << 24))); }
static float gauss(uint64_t* x)
{
    float u = uniform(x) * 0.999999f + 1e-7f, v = uniform(x);
    return sqrtf(-2 * logf(u)) * cosf((float)(2 * PI) * v);
}

/* ---------------------------------------------------------------- scene */

static void material_radiance(int m, const float p[3], float L[3])
{
    static const float base[][3] = {
        [M_WALL_PX] = {0.34f, 0.28f, 0.20f}, [M_WALL_NX] = {0.16f, 0.24f, 0.33f}, [M_WALL_PZ] = {0.28f, 0.30f, 0.26f},
        [M_WALL_NZ] = {0.36f, 0.30f, 0.30f}, [M_FLOOR] = {0.16f, 0.12f, 0.09f},   [M_CEILING] = {0.42f, 0.42f, 0.42f},
        [M_TABLE] = {0.30f, 0.17f, 0.07f},   [M_RED] = {0.50f, 0.06f, 0.05f},     [M_GREEN] = {0.07f, 0.42f, 0.08f},
        [M_BLUE] = {0.06f, 0.09f, 0.50f},    [M_LIGHT] = {6.0f, 6.0f, 5.4f},      [M_SCREEN] = {0.55f, 0.62f, 0.80f},
    };
    float k = 1;
    switch (m) {
    case M_WALL_PX: case M_WALL_NX: k = 1 + 0.25f * sinf(2.3f * p[2]) * sinf(3.1f * p[1]); break;
    case M_WALL_PZ: case M_WALL_NZ: k = 1 + 0.25f * sinf(2.7f * p[0] + 0.5f) * cosf(2.9f * p[1]); break;
    case M_FLOOR: k = 1 + 0.3f * sinf(3.3f * p[0]) * sinf(3.7f * p[2]); break;
    case M_TABLE: k = 1 + 0.2f * sinf(9.0f * p[0] + 2.0f * p[2]); break;
    default: break;
    }
    /* a slow hue shift on the walls so the pairs span more than a line in RGB */
    float hue = (m <= M_WALL_NZ) ? 0.08f * sinf(1.7f * (p[0] + p[2])) : 0;
    L[0] = base[m][0] * k * (1 + hue), L[1] = base[m][1] * k, L[2] = base[m][2] * k * (1 - hue);
}

static void build_scene(dynem__synth* s)
{
    /* room: x [-2,2], y [0,2.6], z [-2.5,2.5] */
    add(s, 0, 2.0f, 0, 2.6f, -2.5f, 2.5f, M_WALL_PX);
    add(s, 0, -2.0f, 0, 2.6f, -2.5f, 2.5f, M_WALL_NX);
    add(s, 2, 2.5f, -2, 2, 0, 2.6f, M_WALL_PZ);
    add(s, 2, -2.5f, -2, 2, 0, 2.6f, M_WALL_NZ);
    add(s, 1, 0.0f, -2, 2, -2.5f, 2.5f, M_FLOOR);
    add(s, 1, 2.6f, -2, 2, -2.5f, 2.5f, M_CEILING);
    /* emissive ceiling light, 1 cm below the ceiling */
    add(s, 1, 2.59f, -0.4f, 0.4f, -0.25f, 0.25f, M_LIGHT);
    /* screen on the +Z wall, 2 cm in front of it: behind the object site, across the
     * EM seam (φ = 0 is +Z) */
    add(s, 2, 2.48f, -0.55f, 0.55f, 0.9f, 1.55f, M_SCREEN);
    /* table: box x [-0.6,0.6], y [0,0.75], z [-0.45,0.45] */
    add(s, 1, 0.75f, -0.6f, 0.6f, -0.45f, 0.45f, M_TABLE);
    add(s, 0, 0.6f, 0, 0.75f, -0.45f, 0.45f, M_TABLE);
    add(s, 0, -0.6f, 0, 0.75f, -0.45f, 0.45f, M_TABLE);
    add(s, 2, 0.45f, -0.6f, 0.6f, 0, 0.75f, M_TABLE);
    add(s, 2, -0.45f, -0.6f, 0.6f, 0, 0.75f, M_TABLE);
    /* panels around the object site (origin at (0, 0.85, 0)) */
    add(s, 0, -0.45f, 0.75f, 1.12f, -0.17f, 0.17f, M_RED);
    add(s, 2, -0.38f, -0.2f, 0.2f, 0.75f, 1.12f, M_GREEN);
    add(s, 0, 0.45f, 0.75f, 1.12f, -0.17f, 0.17f, M_BLUE);
}

bool dynem__synth_cast(const dynem__synth* s, const float o[3], const float d[3], float L[3], float* t_out,
                       float* conf_scale)
{
    float best = INFINITY;
    int hit = -1;
    for (int i = 0; i < s->rect_count; ++i) {
        const rect* r = &s->rects[i];
        int a = r->axis;
        if (d[a] == 0) continue;
        float t = (r->c - o[a]) / d[a];
        if (!(t > 1e-5f) || t >= best) continue;
        int a0 = a == 0 ? 1 : 0, a1 = a == 2 ? 1 : 2;
        float p0 = o[a0] + t * d[a0], p1 = o[a1] + t * d[a1];
        if (p0 < r->lo[0] || p0 > r->hi[0] || p1 < r->lo[1] || p1 > r->hi[1]) continue;
        best = t, hit = i;
    }
    if (hit < 0) return false;
    float p[3] = {o[0] + best * d[0], o[1] + best * d[1], o[2] + best * d[2]};
    material_radiance(s->rects[hit].material, p, L);
    *t_out = best;
    if (conf_scale) {
        float len = sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        float cosang = fabsf(d[s->rects[hit].axis]) / len;
        *conf_scale = s->rects[hit].material == M_SCREEN ? -1 : cosang; /* -1: unmeasurable */
    }
    return true;
}

/* ---------------------------------------------------------------- path */

static void look_pose(const float pos[3], float yaw, float pitch, float out[16])
{
    /* forward = (sin yaw cos pitch, sin pitch, cos yaw cos pitch); OpenCV axes */
    float f[3] = {sinf(yaw) * cosf(pitch), sinf(pitch), cosf(yaw) * cosf(pitch)};
    float r[3] = {-f[2], 0, f[0]}; /* cross(f, +Y) */
    float rl = sqrtf(r[0] * r[0] + r[2] * r[2]);
    r[0] /= rl, r[2] /= rl;
    float dn[3] = {f[1] * r[2] - f[2] * r[1], f[2] * r[0] - f[0] * r[2], f[0] * r[1] - f[1] * r[0]}; /* f × r */
    float m[16] = {r[0], r[1], r[2], 0, dn[0], dn[1], dn[2], 0, f[0], f[1], f[2], 0, pos[0], pos[1], pos[2], 1};
    memcpy(out, m, sizeof m);
}

/* Viewing phase: an arc on the open (+Z) side of the panels, 0.3 m above the site. */
static void view_pose(const dynem__synth* s, int i, float pose[16])
{
    int n = s->d.view_frames;
    double u = n > 1 ? (double)i / (n - 1) : 0.5;
    float a = (float)((u - 0.5) * 100.0 * PI / 180);
    float pos[3] = {s->origin[0] + 0.65f * sinf(a), s->origin[1] + 0.3f, s->origin[2] + 0.65f * cosf(a)};
    float d[3] = {s->origin[0] - pos[0], s->origin[1] - pos[1], s->origin[2] - pos[2]};
    float len = sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    look_pose(pos, atan2f(d[0], d[2]), asinf(d[1] / len), pose);
}

static void path_pose(const dynem__synth* s, int i, float pose[16])
{
    int n = s->d.frames - s->d.view_frames;
    if (i >= n) {
        view_pose(s, i - n, pose);
        return;
    }
    double u = (double)i / n;
    float yaw = (float)(2 * PI * 2 * u + 0.3);
    float pitch = (float)(65.0 * PI / 180 * sin(2 * PI * 5.5 * u));
    float pos[3] = {s->origin[0] + 0.2f * sinf(yaw), s->origin[1] + 0.15f + 0.03f * sinf((float)(2 * PI * 3 * u)),
                    s->origin[2] + 0.2f * cosf(yaw)};
    look_pose(pos, yaw, pitch, pose);
}

/* mean radiance seen by the colour camera on a coarse grid: drives auto-exposure */
static float mean_luminance(const dynem__synth* s, const float pose[16])
{
    double sum = 0;
    int count = 0;
    for (int y = 0; y < 12; ++y)
        for (int x = 0; x < 16; ++x) {
            float ray[3] = {(x + 0.5f) / 16 * 1.1f - 0.55f, (y + 0.5f) / 12 * 0.8f - 0.4f, 1};
            float d[3] = {pose[0] * ray[0] + pose[4] * ray[1] + pose[8], pose[1] * ray[0] + pose[5] * ray[1] + pose[9],
                          pose[2] * ray[0] + pose[6] * ray[1] + pose[10]};
            float L[3], t;
            if (dynem__synth_cast(s, &pose[12], d, L, &t, NULL)) {
                sum += fminf(0.2126f * L[0] + 0.7152f * L[1] + 0.0722f * L[2], 1.5f);
                count++;
            }
        }
    return count ? (float)(sum / count) : 0.3f;
}

dynem__synth* dynem__synth_create(const dynem__synth_desc* desc)
{
    dynem__synth* s = calloc(1, sizeof *s);
    if (!s) return NULL;
    s->d = desc ? *desc : (dynem__synth_desc){0};
    if (s->d.frames <= 0) s->d.frames = 240;
    if (s->d.view_frames < 0 || s->d.view_frames >= s->d.frames) s->d.view_frames = 0;
    if (s->d.depth_width <= 0) s->d.depth_width = 224;
    if (s->d.depth_height <= 0) s->d.depth_height = 172;
    if (s->d.colour_width <= 0) s->d.colour_width = 320;
    if (s->d.colour_height <= 0) s->d.colour_height = 240;
    s->d.colour_width &= ~1, s->d.colour_height &= ~1;
    build_scene(s);
    s->origin[0] = 0, s->origin[1] = 0.85f, s->origin[2] = 0;
    float dw = (float)s->d.depth_width, dh = (float)s->d.depth_height;
    s->depth_k = (dynem_intrinsics){.fx = 0.9f * dw, .fy = 0.9f * dw, .cx = 0.5f * dw - 0.3f, .cy = 0.5f * dh + 0.2f,
                                    .distortion_count = 3, .distortion = {0.04f, -0.02f, 0.003f}};
    float cw = (float)s->d.colour_width, ch = (float)s->d.colour_height;
    s->colour_k = (dynem_intrinsics){.fx = 0.8f * cw, .fy = 0.8f * cw, .cx = 0.5f * cw + 0.7f, .cy = 0.5f * ch - 0.4f,
                                     .distortion_count = 5, .distortion = {0.06f, -0.11f, 0.0006f, -0.0004f, 0.04f}};
    /* colour camera 4 cm to the right of the depth sensor, yawed by 1° */
    float a = (float)(1.0 * PI / 180);
    float rig[16] = {cosf(a), 0, -sinf(a), 0, 0, 1, 0, 0, sinf(a), 0, cosf(a), 0, 0.04f, 0.004f, 0.0f, 1};
    memcpy(s->depth_to_colour_rig, rig, sizeof rig);
    s->exposure = malloc(sizeof(float) * s->d.frames);
    s->wb = malloc(sizeof(float[3]) * s->d.frames);
    s->depth_rays = malloc(sizeof(float) * 2 * s->d.depth_width * s->d.depth_height);
    s->colour_rays = malloc(sizeof(float) * 2 * s->d.colour_width * s->d.colour_height);
    if (!s->exposure || !s->wb || !s->depth_rays || !s->colour_rays) {
        dynem__synth_destroy(s);
        return NULL;
    }
    if (!camera_rays(&s->depth_k, s->d.depth_width, s->d.depth_height, s->depth_rays) ||
        !camera_rays(&s->colour_k, s->d.colour_width, s->d.colour_height, s->colour_rays)) {
        dynem__synth_destroy(s);
        return NULL;
    }
    float e = 1;
    uint64_t rng = 0x5EEDull ^ ((uint64_t)s->d.seed << 20);
    for (int i = 0; i < s->d.frames; ++i) {
        float pose[16], cp[16];
        path_pose(s, i, pose);
        mat4_mul(pose, s->depth_to_colour_rig, cp);
        float target = 0.22f / fmaxf(mean_luminance(s, cp), 0.05f);
        target = fminf(fmaxf(target, 0.55f), 1.7f);
        e = i == 0 ? target : 0.6f * e + 0.4f * target; /* the camera's AE loop lags */
        float jitter = 1 + 0.02f * (uniform(&rng) - 0.5f);
        s->exposure[i] = s->d.no_drift ? 1 : e * jitter;
        double u = (double)i / s->d.frames;
        s->wb[i][0] = s->d.no_drift ? 1 : (float)(1 + 0.10 * sin(2 * PI * 2.3 * u + 0.4));
        s->wb[i][1] = 1;
        s->wb[i][2] = s->d.no_drift ? 1 : (float)(1 + 0.10 * cos(2 * PI * 1.7 * u));
    }
    return s;
}

void dynem__synth_destroy(dynem__synth* s)
{
    if (!s) return;
    free(s->exposure);
    free(s->wb);
    free(s->depth_rays);
    free(s->colour_rays);
    free(s);
}

void dynem__synth_sizes(const dynem__synth* s, int* frames, int* dw, int* dh, int* cw, int* ch)
{
    if (frames) *frames = s->d.frames;
    if (dw) *dw = s->d.depth_width;
    if (dh) *dh = s->d.depth_height;
    if (cw) *cw = s->d.colour_width;
    if (ch) *ch = s->d.colour_height;
}

void dynem__synth_origin(const dynem__synth* s, float origin[3]) { memcpy(origin, s->origin, 3 * sizeof(float)); }

bool dynem__synth_frame_alloc(const dynem__synth* s, dynem__synth_frame* f)
{
    memset(f, 0, sizeof *f);
    f->points = malloc(sizeof(float) * 4 * s->d.depth_width * s->d.depth_height);
    f->nv21 = malloc((size_t)s->d.colour_width * s->d.colour_height * 3 / 2);
    if (!f->points || !f->nv21) {
        dynem__synth_frame_free(f);
        return false;
    }
    return true;
}

void dynem__synth_frame_free(dynem__synth_frame* f)
{
    free(f->points);
    free(f->nv21);
    f->points = NULL, f->nv21 = NULL;
}

static inline float rot_apply_dir(const float m[16], const float r[3], int row)
{
    return m[row] * r[0] + m[4 + row] * r[1] + m[8 + row] * r[2];
}

static void render_depth(const dynem__synth* s, int i, dynem__synth_frame* f)
{
    const int W = s->d.depth_width, H = s->d.depth_height;
    uint64_t rng = ((uint64_t)s->d.seed << 32) ^ (uint64_t)i;
    rng = splitmix(&rng); /* hash: frames get unrelated streams */
    uint32_t n = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const float* rr = &s->depth_rays[2 * ((size_t)y * W + x)];
            float rx = rr[0], ry = rr[1];
            float ray[3] = {rx, ry, 1};
            float d[3] = {rot_apply_dir(f->depth_pose, ray, 0), rot_apply_dir(f->depth_pose, ray, 1),
                          rot_apply_dir(f->depth_pose, ray, 2)};
            float L[3], t, cs;
            float drop = uniform(&rng), g1 = gauss(&rng), g2 = uniform(&rng);
            if (!dynem__synth_cast(s, &f->depth_pose[12], d, L, &t, &cs)) continue;
            float z = t; /* ray has z = 1 in the sensor frame: t is the depth z */
            float len = sqrtf(rx * rx + ry * ry + 1), range = t * len;
            if (range < 0.15f || range > 4.5f || drop < 0.02f) continue;
            float conf;
            if (cs < 0) { /* light-emitting screen: no reliable ToF return */
                conf = 0.1f + 0.2f * g2;
                z *= 1 + 0.15f * g1;
            } else {
                float sigma = 0.0015f + 0.002f * range * range;
                z *= 1 + sigma * g1 / range;
                conf = 0.78f + 0.2f * g2;
                if (cs < 0.2f) conf *= cs / 0.2f; /* grazing angle */
            }
            float* p = f->points + 4 * (size_t)n++;
            p[0] = rx * z, p[1] = ry * z, p[2] = z, p[3] = fminf(fmaxf(conf, 0), 1);
        }
    f->point_count = n;
}

static uint8_t q8(float v) { return (uint8_t)lrintf(fminf(fmaxf(v, 0), 255)); }

static void render_colour(const dynem__synth* s, int i, dynem__synth_frame* f)
{
    const int W = s->d.colour_width, H = s->d.colour_height;
    const float e = s->exposure[i], *g = s->wb[i];
    uint8_t* Y = f->nv21;
    uint8_t* VU = f->nv21 + (size_t)W * H;
    float* rgb_row = malloc(sizeof(float) * 3 * W * 2);
    for (int y = 0; y < H; y += 2) {
        for (int yy = 0; yy < 2; ++yy)
            for (int x = 0; x < W; ++x) {
                const float* rr = &s->colour_rays[2 * ((size_t)(y + yy) * W + x)];
                float ray[3] = {rr[0], rr[1], 1};
                float d[3] = {rot_apply_dir(f->colour_pose, ray, 0), rot_apply_dir(f->colour_pose, ray, 1),
                              rot_apply_dir(f->colour_pose, ray, 2)};
                float L[3] = {0, 0, 0}, t;
                dynem__synth_cast(s, &f->colour_pose[12], d, L, &t, NULL);
                float* o = rgb_row + 3 * ((size_t)yy * W + x);
                for (int c = 0; c < 3; ++c) {
                    float v = fminf(fmaxf(e * g[c] * L[c], 0), 1);          /* sensor clips */
                    o[c] = (float)q8(255 * linear_to_srgb(v));        /* 8-bit sRGB */
                }
                float yv = 0.299f * o[0] + 0.587f * o[1] + 0.114f * o[2];
                Y[(size_t)(y + yy) * W + x] = q8(yv);
            }
        for (int x = 0; x < W; x += 2) {
            float u = 0, v = 0;
            for (int k = 0; k < 4; ++k) {
                const float* o = rgb_row + 3 * ((size_t)(k / 2) * W + x + (k & 1));
                u += -0.168736f * o[0] - 0.331264f * o[1] + 0.5f * o[2] + 128;
                v += 0.5f * o[0] - 0.418688f * o[1] - 0.081312f * o[2] + 128;
            }
            VU[(size_t)(y / 2) * W + x] = q8(v / 4);
            VU[(size_t)(y / 2) * W + x + 1] = q8(u / 4);
        }
    }
    free(rgb_row);
}

void dynem__synth_render(const dynem__synth* s, int i, dynem__synth_frame* f)
{
    path_pose(s, i, f->depth_pose);
    mat4_mul(f->depth_pose, s->depth_to_colour_rig, f->colour_pose);
    f->depth_k = s->depth_k;
    f->colour_k = s->colour_k;
    f->depth_time = 0.2 * i;
    f->colour_time = 0.2 * i + 0.004;
    f->exposure = s->exposure[i];
    memcpy(f->wb, s->wb[i], sizeof f->wb);
    render_depth(s, i, f);
    render_colour(s, i, f);
}

void dynem__synth_ground_truth(const dynem__synth* s, const float origin[3], int W, int H, float* radiance,
                               float* depth)
{
    for (int32_t t = 0; t < (int32_t)W * H; ++t) {
        float d[3], L[3] = {0, 0, 0}, r = 0;
        texel_dir(W, H, t, d);
        dynem__synth_cast(s, origin, d, L, &r, NULL);
        if (radiance) memcpy(&radiance[3 * (size_t)t], L, sizeof L);
        if (depth) depth[t] = r;
    }
}

void dynem__synth_depth_desc(const dynem__synth_frame* f, dynem_depth_frame* d)
{
    *d = (dynem_depth_frame){.struct_size = sizeof *d, .points = f->points, .point_count = f->point_count,
                             .camera = {.intrinsics = f->depth_k}, .timestamp = f->depth_time}; /* size 0 × 0: the desc's */
    memcpy(d->camera.pose, f->depth_pose, sizeof d->camera.pose);
}

void dynem__synth_colour_desc(const dynem__synth* s, const dynem__synth_frame* f, dynem_colour_frame* c)
{
    const int W = s->d.colour_width, H = s->d.colour_height;
    *c = (dynem_colour_frame){.struct_size = sizeof *c, .format = DYNEM_PIXEL_NV21,
                              .camera = {.width = W, .height = H, .intrinsics = f->colour_k},
                              .planes = {f->nv21, f->nv21 + (size_t)W * H}, .strides = {W, W},
                              .timestamp = f->colour_time};
    memcpy(c->camera.pose, f->colour_pose, sizeof c->camera.pose);
}

void dynem__synth_pose(const dynem__synth* s, int i, float pose[16]) { path_pose(s, i, pose); }

void dynem__synth_evaluate(const dynem__synth* s, const dynem_em_view* em, int frames, int stride,
                           const float g[3], dynem__em_eval* out)
{
    memset(out, 0, sizeof *out);
    const int W = em->width, H = em->height;
    int sw = (W + stride - 1) / stride, sh = (H + stride - 1) / stride;
    size_t n = (size_t)sw * sh;
    float* gt = malloc(n * 4 * sizeof(float)); /* L (3) + range */
    uint8_t* seen = calloc(n, 1);
    float(*poses)[16] = malloc(sizeof(float[16]) * (frames > 0 ? frames : 1));
    if (!gt || !seen || !poses) goto done;
    float(*invs)[16] = malloc(sizeof(float[16]) * (frames > 0 ? frames : 1) * 3);
    if (!invs) goto done;
    float(*cposes)[16] = invs + (frames > 0 ? frames : 1), (*cinvs)[16] = cposes + (frames > 0 ? frames : 1);
    for (int i = 0; i < frames; ++i) {
        path_pose(s, i, poses[i]), rigid_inverse(poses[i], invs[i]);
        mat4_mul(poses[i], s->depth_to_colour_rig, cposes[i]), rigid_inverse(cposes[i], cinvs[i]);
    }
    for (size_t k = 0; k < n; ++k) {
        int u = (int)(k % sw) * stride, v = (int)(k / sw) * stride;
        float d[3], L[3] = {0, 0, 0}, r = 0;
        texel_dir(W, H, v * W + u, d);
        if (!dynem__synth_cast(s, em->origin, d, L, &r, NULL)) r = 0;
        memcpy(&gt[4 * k], L, sizeof L);
        gt[4 * k + 3] = r;
        if (r <= 0) continue;
        float X[3] = {em->origin[0] + r * d[0], em->origin[1] + r * d[1], em->origin[2] + r * d[2]};
        for (int i = 0; i < frames && !seen[k]; ++i) {
            float p[3], px, py;
            rigid_apply(invs[i], X, p);
            if (p[2] <= 0) continue;
            if (!project(&s->depth_k, p, &px, &py)) continue;
            if (px < -0.5f || py < -0.5f || px > s->d.depth_width - 0.5f || py > s->d.depth_height - 0.5f) continue;
            float dv[3] = {X[0] - poses[i][12], X[1] - poses[i][13], X[2] - poses[i][14]};
            float len = sqrtf(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]);
            if (len < 0.15f || len > 4.5f) continue;
            float Lh[3], t;
            if (!dynem__synth_cast(s, &poses[i][12], dv, Lh, &t, NULL)) continue;
            if (!(fabsf(t * len - len) <= 0.01f + 0.005f * len)) continue; /* occluded */
            /* and the colour camera: the EM cannot know the colour of a point it never saw */
            float cp[3], cx, cy;
            rigid_apply(cinvs[i], X, cp);
            if (cp[2] <= 0 || !project(&s->colour_k, cp, &cx, &cy)) continue;
            if (cx < -0.5f || cy < -0.5f || cx > s->d.colour_width - 0.5f || cy > s->d.colour_height - 0.5f) continue;
            float cv[3] = {X[0] - cposes[i][12], X[1] - cposes[i][13], X[2] - cposes[i][14]};
            float clen = sqrtf(cv[0] * cv[0] + cv[1] * cv[1] + cv[2] * cv[2]), tc;
            if (!dynem__synth_cast(s, &cposes[i][12], cv, Lh, &tc, NULL) || fabsf(tc * clen - clen) > 0.01f + 0.005f * clen)
                continue;
            seen[k] = 1;
            /* a device beyond the surface along the origin ray sees its back: not "seen" */
            float s_d = (poses[i][12] - em->origin[0]) * d[0] + (poses[i][13] - em->origin[1]) * d[1] +
                        (poses[i][14] - em->origin[2]) * d[2];
            if (s_d > r) seen[k] = 0;
        }
    }
    free(invs);
    double num = 0, den = 0, num_i = 0, den_i = 0, dd = 0, dd_i = 0;
    uint32_t nd = 0, nd_i = 0, nc = 0, nc_i = 0, wrong = 0, nd_r = 0;
    double dd_r = 0, num_r = 0, den_r = 0, num_s = 0, den_s = 0, num_m = 0, den_m = 0;
    for (size_t k = 0; k < n; ++k) {
        if (!seen[k]) continue;
        out->seen++;
        int u = (int)(k % sw) * stride, v = (int)(k / sw) * stride;
        size_t t = (size_t)v * W + u;
        if (!em->known[t]) continue;
        out->covered++;
        const float* L = &gt[4 * k];
        float r = gt[4 * k + 3];
        /* discontinuity: a neighbouring texel's true range differs by > 3 % */
        bool edge = false, colour_edge = false;
        for (int dv = -1; dv <= 1 && !edge; ++dv)
            for (int du = -1; du <= 1 && !edge; ++du) {
                int uu = (u + du + W) % W, vv = v + dv;
                if (vv < 0 || vv >= H) continue;
                float dn[3], Ln[3], rn = 0;
                texel_dir(W, H, vv * W + uu, dn);
                if (!dynem__synth_cast(s, em->origin, dn, Ln, &rn, NULL) || fabsf(rn - r) > 0.03f * r) edge = true;
                for (int ch = 0; ch < 3; ++ch)
                    if (fabsf(Ln[ch] - L[ch]) > 0.1f * L[ch]) colour_edge = true;
            }
        double e = em->depth[t] - r;
        dd += e * e, nd++;
        bool right = fabs(e) <= 0.05 + 0.02 * r;
        if (!right) wrong++;
        else dd_r += e * e, nd_r++;
        if (!edge) dd_i += e * e, nd_i++;
        float ref[3] = {g[0] * L[0], g[1] * L[1], g[2] * L[2]};
        if (ref[0] > 0.95f || ref[1] > 0.95f || ref[2] > 0.95f) continue;
        const float* c = &em->colour[3 * t];
        double ec = 0, rc = 0;
        for (int ch = 0; ch < 3; ++ch) ec += (c[ch] - ref[ch]) * (double)(c[ch] - ref[ch]), rc += (double)ref[ch] * ref[ch];
        num += ec, den += rc, nc++;
        if (right) num_r += ec, den_r += rc;
        if (!edge) num_i += ec, den_i += rc, nc_i++;
        if (right && !edge && !colour_edge) num_s += ec, den_s += rc;
        /* texel mean: 4×4 stratified rays, each clipped at 1 (the sensor clips) */
        double mean[3] = {0, 0, 0};
        enum { SS = 4 };
        for (int j = 0; j < SS * SS; ++j) {
            double phi = 2 * 3.14159265358979323846 * (u + (j % SS + 0.5) / SS) / W;
            double theta = 3.14159265358979323846 * (v + (j / SS + 0.5) / SS) / H;
            float dj[3] = {(float)(sin(theta) * sin(phi)), (float)cos(theta), (float)(sin(theta) * cos(phi))};
            float Lj[3] = {0, 0, 0}, rj = 0;
            if (!dynem__synth_cast(s, em->origin, dj, Lj, &rj, NULL)) continue;
            for (int ch = 0; ch < 3; ++ch) mean[ch] += fmin(g[ch] * Lj[ch], 1.0) / (SS * SS);
        }
        double em_m = 0, rm = 0;
        for (int ch = 0; ch < 3; ++ch) em_m += (c[ch] - mean[ch]) * (c[ch] - mean[ch]), rm += mean[ch] * mean[ch];
        num_m += em_m, den_m += rm;
    }
    out->coverage = out->seen ? (double)out->covered / out->seen : 0;
    out->colour_rel_rms = den > 0 ? sqrt(num / den) : 0;
    out->colour_rel_rms_interior = den_i > 0 ? sqrt(num_i / den_i) : 0;
    out->depth_rms = nd ? sqrt(dd / nd) : 0;
    out->depth_rms_interior = nd_i ? sqrt(dd_i / nd_i) : 0;
    out->wrong_surface = nd ? (double)wrong / nd : 0;
    out->depth_rms_right_surface = nd_r ? sqrt(dd_r / nd_r) : 0;
    out->colour_rel_rms_right_surface = den_r > 0 ? sqrt(num_r / den_r) : 0;
    out->colour_rel_rms_smooth = den_s > 0 ? sqrt(num_s / den_s) : 0;
    out->colour_rel_rms_texel_mean = den_m > 0 ? sqrt(num_m / den_m) : 0;
done:
    free(gt);
    free(seen);
    free(poses);
}

void dynem__synth_set_gain(dynem__synth* s, int i, float exposure, const float wb[3])
{
    if (i < 0 || i >= s->d.frames) return;
    s->exposure[i] = exposure;
    memcpy(s->wb[i], wb, sizeof s->wb[i]);
}
