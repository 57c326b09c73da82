/* scene_up.c — the world's up direction (include/dynem/scene.h): the rotation that aligns a
 * world with +Y, and its estimate from depth frames (camera up, dominant plane, both).
 *
 * Every frame becomes a depth grid of about grid_columns columns (an image is sampled at
 * every s-th pixel; a point cloud is projected into its camera and splatted, nearest point
 * kept), each grid cell with its four neighbours measured and no depth jump gives a
 * normal (cross product of the central differences, turned to face the camera) weighted
 * by its patch area, rotated into the world. A dominant direction is the one with most
 * area within bin_deg over a fixed Fibonacci set of candidates, refined by mean shift
 * (the area-weighted mean of the normals within bin_deg, then within bin_deg / 2): the
 * noise of single normals averages out, the choice of plane does not depend on it.
 * COMBINED does this axially for the room's plane axes (combined_up). Measurements and
 * the defaults' reasons: docs/SCENE.md. */
#include "acquire_internal.h"
#include "dynem/scene.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Candidate directions (a Fibonacci sphere, about 3.2° apart), scored on at most
 * SEARCH_NORMALS normals (every k-th: the choice of plane needs no more; the refinement
 * uses all). */
enum { CANDIDATES = 4000, SEARCH_NORMALS = 8192 };

typedef struct normal_set {
    float (*n)[4]; /* x, y, z (world, unit), area weight */
    size_t count, cap;
} normal_set;

typedef struct up_params {
    dynem_up_method method;
    double cone, bin, min_support; /* radians for angles */
    int columns;
} up_params;

/* ---------------------------------------------------------------- rotation */

dynem_status dynem_up_rotation(const float up[3], float r[9])
{
    if (!up || !r) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_up_rotation: NULL argument");
    double u[3] = {up[0], up[1], up[2]};
    if (!(isfinite(u[0]) && isfinite(u[1]) && isfinite(u[2])))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_up_rotation: up (%g, %g, %g) is not finite", u[0],
                           u[1], u[2]);
    double len = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    static const float identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    if (len == 0 && u[0] == 0 && u[1] == 0 && u[2] == 0) return memcpy(r, identity, sizeof identity), DYNEM_OK;
    if (!(len >= 1e-30))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT,
                           "dynem_up_rotation: up (%g, %g, %g) is too short to give a direction", u[0], u[1], u[2]);
    for (int k = 0; k < 3; ++k) u[k] /= len;
    double c = u[1], s2 = u[0] * u[0] + u[2] * u[2]; /* sin² of the angle to +Y, without cancellation */
    if (s2 == 0 && c > 0) return memcpy(r, identity, sizeof identity), DYNEM_OK;
    if (c < 0 && s2 < 1e-12) { /* antiparallel (within 1e-6 rad): the axis is undefined, turn about X */
        static const float flip[9] = {1, 0, 0, 0, -1, 0, 0, 0, -1};
        return memcpy(r, flip, sizeof flip), DYNEM_OK;
    }
    /* Rodrigues with v = u × ŷ = (−u_z, 0, u_x): R = I + [v]× + [v]×² / (1 + c). Near −Y,
     * 1 + c computed directly loses its digits to cancellation (R off orthonormal by 4e-4
     * at 1e-6 rad, which dynem_sh_rotate refuses): there 1 + c = s² / (1 − c). */
    double vx = -u[2], vz = u[0], k = c >= 0 ? 1 / (1 + c) : (1 - c) / s2;
    double m[9] = {1 - k * vz * vz, -vz, k * vx * vz,
                   vz, 1 - k * (vx * vx + vz * vz), -vx,
                   k * vx * vz, vx, 1 - k * vx * vx};
    for (int i = 0; i < 9; ++i) r[i] = (float)m[i];
    return DYNEM_OK;
}

/* ---------------------------------------------------------------- normals */

static int push_normal(normal_set* s, const double n[3], double w)
{
    if (s->count == s->cap) {
        size_t cap = s->cap ? 2 * s->cap : 4096;
        float(*p)[4] = realloc(s->n, cap * sizeof *p);
        if (!p) return -1;
        s->n = p, s->cap = cap;
    }
    float* o = s->n[s->count++];
    for (int k = 0; k < 3; ++k) o[k] = (float)n[k];
    o[3] = (float)w;
    return 0;
}

/* The camera point of grid cell (x, y) (z = 0: none). */
typedef struct depth_grid {
    int w, h;
    float* z;
    double fx, fy, cx, cy; /* of the grid */
} depth_grid;

static void grid_point(const depth_grid* g, int x, int y, double p[3])
{
    double z = g->z[(size_t)y * g->w + x];
    p[0] = (x - g->cx) / g->fx * z, p[1] = (y - g->cy) / g->fy * z, p[2] = z;
}

/* Two depths of one surface: within 10 % (a patch at 80° incidence spans about that). */
static int same_surface(float a, float b) { return a > 0 && b > 0 && fabsf(a - b) <= 0.1f * fminf(a, b); }

/* Normals of the grid, rotated into the world by the pose (column-major camera → world). */
static int grid_normals(const depth_grid* g, const float pose[16], normal_set* out)
{
    for (int y = 1; y + 1 < g->h; ++y)
        for (int x = 1; x + 1 < g->w; ++x) {
            const float* zr = g->z + (size_t)y * g->w;
            float zc = zr[x];
            if (!same_surface(zc, zr[x - 1]) || !same_surface(zc, zr[x + 1]) || !same_surface(zc, zr[x - g->w]) ||
                !same_surface(zc, zr[x + g->w]))
                continue;
            double l[3], r[3], u[3], d[3], c[3], a[3], b[3], n[3];
            grid_point(g, x - 1, y, l), grid_point(g, x + 1, y, r), grid_point(g, x, y - 1, u);
            grid_point(g, x, y + 1, d), grid_point(g, x, y, c);
            for (int k = 0; k < 3; ++k) a[k] = r[k] - l[k], b[k] = d[k] - u[k];
            n[0] = a[1] * b[2] - a[2] * b[1], n[1] = a[2] * b[0] - a[0] * b[2], n[2] = a[0] * b[1] - a[1] * b[0];
            double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
            if (!(len > 0)) continue;
            double facing = n[0] * c[0] + n[1] * c[1] + n[2] * c[2];
            double sgn = facing > 0 ? -1 : 1; /* towards the camera */
            double wn[3];
            for (int k = 0; k < 3; ++k)
                wn[k] = sgn * (pose[k] * n[0] + pose[4 + k] * n[1] + pose[8 + k] * n[2]) / len;
            if (push_normal(out, wn, len / 4)) return -1; /* the patch's area */
        }
    return 0;
}

static double image_depth(const dynem_depth_image* im, int x, int y)
{
    const uint8_t* row = (const uint8_t*)im->depth + (size_t)y * im->depth_stride;
    switch (im->format) {
    case DYNEM_DEPTH_UINT16: {
        uint16_t v;
        memcpy(&v, row + 2 * (size_t)x, 2);
        return v / (double)(im->units_per_metre > 0 ? im->units_per_metre : 1000);
    }
    case DYNEM_DEPTH_ANDROID_DEPTH16: {
        uint16_t v;
        memcpy(&v, row + 2 * (size_t)x, 2);
        return (v & 0x1fff) / 1000.0;
    }
    case DYNEM_DEPTH_FLOAT32: {
        float v;
        memcpy(&v, row + 4 * (size_t)x, 4);
        return v > 0 && v <= 1e6f ? v : 0; /* NaN fails the test too */
    }
    }
    return 0;
}

/* Grid step for an image `width` wide: about `columns` columns. */
static int grid_step(int width, int columns)
{
    int s = (width + columns / 2) / columns;
    return s < 1 ? 1 : s;
}

static int image_normals(const dynem_depth_image* im, const up_params* p, normal_set* out)
{
    const dynem_intrinsics* K = &im->camera.intrinsics;
    int s = grid_step(im->camera.width, p->columns);
    depth_grid g = {.w = im->camera.width / s, .h = im->camera.height / s, .fx = K->fx / s, .fy = K->fy / s,
                    .cx = K->cx / s, .cy = K->cy / s};
    if (!(g.z = malloc(sizeof(float) * g.w * g.h))) return -1;
    for (int y = 0; y < g.h; ++y)
        for (int x = 0; x < g.w; ++x) g.z[(size_t)y * g.w + x] = (float)image_depth(im, x * s, y * s);
    int rc = grid_normals(&g, im->camera.pose, out);
    free(g.z);
    return rc;
}

static int points_normals(const dynem_depth_frame* f, const up_params* p, normal_set* out)
{
    const dynem_intrinsics* K = &f->camera.intrinsics;
    int s = grid_step(f->camera.width, p->columns);
    depth_grid g = {.w = f->camera.width / s, .h = f->camera.height / s, .fx = K->fx / s, .fy = K->fy / s,
                    .cx = K->cx / s, .cy = K->cy / s};
    if (!(g.z = calloc((size_t)g.w * g.h, sizeof(float)))) return -1;
    for (uint32_t i = 0; i < f->point_count; ++i) {
        const float* q = f->points + 4 * (size_t)i;
        if (!(q[2] > 0) || !(q[3] >= 0.5f)) continue;
        double u = g.fx * q[0] / q[2] + g.cx, v = g.fy * q[1] / q[2] + g.cy;
        long x = lround(u), y = lround(v);
        if (x < 0 || y < 0 || x >= g.w || y >= g.h) continue;
        float* z = g.z + (size_t)y * g.w + x;
        /* the grid cell's depth at its centre, along the point's ray through it */
        if (*z == 0 || q[2] < *z) *z = q[2];
    }
    int rc = grid_normals(&g, f->camera.pose, out);
    free(g.z);
    return rc;
}

/* ---------------------------------------------------------------- dominant direction */

static double dot3(const float a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static void normalise(double v[3])
{
    double l = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (l > 0)
        for (int k = 0; k < 3; ++k) v[k] /= l;
}

static size_t search_step(const normal_set* s) { return s->count / SEARCH_NORMALS + 1; }

/* Area of the normals (every step-th) within angle `bin` of c. */
static double support_every(const normal_set* s, const double c[3], double cos_bin, size_t step)
{
    double a = 0;
    for (size_t i = 0; i < s->count; i += step)
        if (dot3(s->n[i], c) >= cos_bin) a += s->n[i][3];
    return a;
}

static double support(const normal_set* s, const double c[3], double cos_bin) { return support_every(s, c, cos_bin, 1); }

/* c ← the area-weighted mean of the normals within `bin` of c. */
static void mean_shift(const normal_set* s, double c[3], double cos_bin)
{
    double m[3] = {0, 0, 0};
    for (size_t i = 0; i < s->count; ++i)
        if (dot3(s->n[i], c) >= cos_bin)
            for (int k = 0; k < 3; ++k) m[k] += s->n[i][3] * s->n[i][k];
    if (m[0] != 0 || m[1] != 0 || m[2] != 0) memcpy(c, m, sizeof m), normalise(c);
}

/* FLOOR: the dominant normal direction into c; its support (fraction of all area), 0
 * when none. */
static double dominant(const normal_set* s, double bin, double c[3])
{
    double total = 0, best = -1;
    for (size_t i = 0; i < s->count; ++i) total += s->n[i][3];
    if (!(total > 0)) return 0;
    const double golden = M_PI * (3 - sqrt(5.0)), cos_bin = cos(bin);
    const size_t step = search_step(s);
    for (int i = 0; i < CANDIDATES; ++i) { /* a Fibonacci sphere: about 3.2° apart */
        double y = 1 - (i + 0.5) * 2.0 / CANDIDATES, r = sqrt(1 - y * y), phi = golden * i;
        double d[3] = {r * cos(phi), y, r * sin(phi)};
        double a = support_every(s, d, cos_bin, step);
        if (a > best) best = a, memcpy(c, d, sizeof d);
    }
    if (best <= 0) return 0;
    for (int it = 0; it < 4; ++it) mean_shift(s, c, cos_bin);
    for (int it = 0; it < 4; ++it) mean_shift(s, c, cos(bin / 2));
    return support(s, c, cos_bin) / total;
}

/* Axial statistics (a plane's normal and its opposite count alike: a floor faces up, a
 * ceiling down, two walls of a corridor face each other). */
static double axial_support_every(const normal_set* s, const double c[3], double cos_bin, size_t step)
{
    double a = 0;
    for (size_t i = 0; i < s->count; i += step)
        if (fabs(dot3(s->n[i], c)) >= cos_bin) a += s->n[i][3];
    return a;
}

static double axial_support(const normal_set* s, const double c[3], double cos_bin)
{
    return axial_support_every(s, c, cos_bin, 1);
}

static void axial_mean_shift(const normal_set* s, double c[3], double cos_bin)
{
    double m[3] = {0, 0, 0};
    for (size_t i = 0; i < s->count; ++i) {
        double d = dot3(s->n[i], c);
        if (fabs(d) < cos_bin) continue;
        double w = d < 0 ? -s->n[i][3] : s->n[i][3];
        for (int k = 0; k < 3; ++k) m[k] += w * s->n[i][k];
    }
    if (m[0] != 0 || m[1] != 0 || m[2] != 0) memcpy(c, m, sizeof m), normalise(c);
}

/* The axis with most area among the candidates (orthogonal to `ortho` within 10° when
 * given), refined by axial mean shift; its area, 0 when none. */
static double dominant_axis(const normal_set* s, const double* ortho, double bin, double c[3])
{
    const double golden = M_PI * (3 - sqrt(5.0)), cos_bin = cos(bin), tol = sin(10 * M_PI / 180);
    const size_t step = search_step(s);
    double best = 0;
    for (int i = 0; i < CANDIDATES / 2; ++i) { /* the upper hemisphere: axes */
        double y = 1 - (i + 0.5) * 2.0 / CANDIDATES, r = sqrt(1 - y * y), phi = golden * i;
        double d[3] = {r * cos(phi), y, r * sin(phi)};
        if (ortho && fabs(d[0] * ortho[0] + d[1] * ortho[1] + d[2] * ortho[2]) > tol) continue;
        double a = axial_support_every(s, d, cos_bin, step);
        if (a > best) best = a, memcpy(c, d, sizeof d);
    }
    if (best <= 0) return 0;
    for (int it = 0; it < 4; ++it) axial_mean_shift(s, c, cos_bin);
    for (int it = 0; it < 4; ++it) axial_mean_shift(s, c, cos(bin / 2));
    return axial_support(s, c, cos_bin);
}

static double dot(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

/* COMBINED: the room's two dominant plane axes (the second orthogonal to the first) and
 * their cross product; of these three axes the one nearest the cameras' up, on its side,
 * refined on its own normals when it has any. −1 when there are no normals or the result
 * is farther than cone from the cameras' up; else its axial support (fraction). */
static double combined_up(const normal_set* s, const double cam[3], const up_params* p, double up[3])
{
    double total = 0, d1[3], d2[3], d3[3];
    for (size_t i = 0; i < s->count; ++i) total += s->n[i][3];
    if (!(total > 0) || dominant_axis(s, NULL, p->bin, d1) <= 0) return -1;
    double a2 = dominant_axis(s, d1, p->bin, d2);
    if (a2 / total >= p->min_support) {
        double k = dot(d2, d1);
        for (int i = 0; i < 3; ++i) d2[i] -= k * d1[i];
        normalise(d2);
    } else { /* one plane axis only: up is it, or the direction across it nearest the cameras' up */
        double k = dot(cam, d1);
        for (int i = 0; i < 3; ++i) d2[i] = cam[i] - k * d1[i];
        normalise(d2);
    }
    d3[0] = d1[1] * d2[2] - d1[2] * d2[1], d3[1] = d1[2] * d2[0] - d1[0] * d2[2], d3[2] = d1[0] * d2[1] - d1[1] * d2[0];
    const double* axes[3] = {d1, d2, d3};
    int best = 0;
    for (int i = 1; i < 3; ++i)
        if (fabs(dot(axes[i], cam)) > fabs(dot(axes[best], cam))) best = i;
    double sgn = dot(axes[best], cam) < 0 ? -1 : 1;
    for (int k = 0; k < 3; ++k) up[k] = sgn * axes[best][k];
    if (axial_support(s, up, cos(p->bin)) > 0) {
        for (int it = 0; it < 4; ++it) axial_mean_shift(s, up, cos(p->bin / 2));
        if (dot(up, cam) < 0)
            for (int k = 0; k < 3; ++k) up[k] = -up[k];
    }
    if (dot(up, cam) < cos(p->cone)) return -1;
    return axial_support(s, up, cos(p->bin)) / total;
}

/* Below this length the mean of the cameras' unit y axes has no direction (they cancel:
 * cameras held upside down as often as upright, or turned about their optical axis). */
#define CAMERA_UP_MIN_LENGTH 1e-6

/* −(mean image y axis) over the poses; RMS spread in degrees. 0 (up and spread zero) when
 * the y axes cancel (CAMERA_UP_MIN_LENGTH), else 1. */
static int camera_up(const float* const* poses, int n, double up[3], double* spread_deg)
{
    up[0] = up[1] = up[2] = 0;
    *spread_deg = 0;
    for (int i = 0; i < n; ++i)
        for (int k = 0; k < 3; ++k) up[k] -= poses[i][4 + k];
    if (!(sqrt(dot(up, up)) >= CAMERA_UP_MIN_LENGTH * n)) {
        up[0] = up[1] = up[2] = 0;
        return 0;
    }
    normalise(up);
    double s = 0;
    for (int i = 0; i < n; ++i) {
        double c = -(poses[i][4] * up[0] + poses[i][5] * up[1] + poses[i][6] * up[2]);
        double a = acos(c > 1 ? 1 : c < -1 ? -1 : c);
        s += a * a;
    }
    *spread_deg = sqrt(s / n) * 180 / M_PI;
    return 1;
}

static void store(float dst[3], const double v[3])
{
    for (int k = 0; k < 3; ++k) dst[k] = (float)v[k];
}

/* The three estimates from the normals and poses, the method's into e. Without a camera
 * up (the y axes cancel) CAMERA and COMBINED fall back to FLOOR; -1 when FLOOR has no
 * result either (no direction at all). */
static int estimate(const normal_set* s, const float* const* poses, int n, const up_params* p, dynem_up_estimate* e)
{
    double cam[3], spread, fl[3] = {0, 0, 0}, co[3] = {0, 0, 0};
    int cam_ok = camera_up(poses, n, cam, &spread);
    double fs = dominant(s, p->bin, fl);
    if (fs <= 0) fl[0] = fl[1] = fl[2] = 0;
    if (!cam_ok && fs <= 0) return -1;
    double cs = cam_ok ? combined_up(s, cam, p, co) : -1;
    int combined_ok = cs >= 0;
    if (!combined_ok) co[0] = co[1] = co[2] = 0;
    store(e->camera_up, cam), store(e->floor_up, fl), store(e->combined_up, co);
    e->camera_spread_deg = (float)spread;
    e->normals = (uint32_t)s->count;
    dynem_up_method m = p->method;
    if (m == DYNEM_UP_METHOD_FLOOR && fs <= 0) m = DYNEM_UP_METHOD_CAMERA;
    if (m == DYNEM_UP_METHOD_COMBINED && !combined_ok) m = DYNEM_UP_METHOD_CAMERA;
    if (m == DYNEM_UP_METHOD_CAMERA && !cam_ok) m = DYNEM_UP_METHOD_FLOOR;
    e->method = m;
    store(e->up, m == DYNEM_UP_METHOD_FLOOR ? fl : m == DYNEM_UP_METHOD_COMBINED ? co : cam);
    e->support = (float)(m == DYNEM_UP_METHOD_FLOOR ? fs : m == DYNEM_UP_METHOD_COMBINED ? cs : 0);
    return 0;
}

/* ---------------------------------------------------------------- checks */

static dynem_status resolve_params(dynem_context* ctx, const dynem_up_desc* in, const char* fn, up_params* p)
{
    dynem_up_desc d;
    dynem_status st = dynem__read_desc(ctx, &d, sizeof d, in, "dynem_up_desc");
    if (st != DYNEM_OK) return st;
    if ((unsigned)d.method > DYNEM_UP_METHOD_COMBINED)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: desc.method %d unknown", fn, (int)d.method);
    if (!(d.cone_deg >= 0 && d.cone_deg <= 90) || !(d.bin_deg >= 0 && d.bin_deg <= 45) ||
        !(d.min_support >= 0 && d.min_support <= 1) || (d.grid_columns != 0 && (d.grid_columns < 8 || d.grid_columns > 1024)))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT,
                           "%s: desc cone_deg %g (0..90), bin_deg %g (0..45), min_support %g (0..1) or grid_columns %d "
                           "(8..1024) out of range",
                           fn, (double)d.cone_deg, (double)d.bin_deg, (double)d.min_support, d.grid_columns);
    *p = (up_params){.method = d.method ? d.method : DYNEM_UP_METHOD_COMBINED,
                     .cone = (d.cone_deg > 0 ? d.cone_deg : 60) * M_PI / 180,
                     .bin = (d.bin_deg > 0 ? d.bin_deg : 15) * M_PI / 180,
                     .min_support = d.min_support > 0 ? d.min_support : 0.02,
                     .columns = d.grid_columns ? d.grid_columns : 40};
    return DYNEM_OK;
}

static dynem_status check_camera(dynem_context* ctx, const dynem_camera* c, const char* fn, int i)
{
    const dynem_intrinsics* K = &c->intrinsics;
    const char* pose = dynem__pose_problem(c->pose);
    if (pose) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: frame %d: %s", fn, i, pose);
    if (!(K->fx > 0 && K->fy > 0 && isfinite(K->fx) && isfinite(K->fy) && isfinite(K->cx) && isfinite(K->cy)))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: frame %d: intrinsics not finite or fx, fy <= 0", fn, i);
    if (c->width < 3 || c->height < 3 || c->width > 16384 || c->height > 16384)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: frame %d: size %dx%d outside 3..16384", fn, i, c->width,
                           c->height);
    return DYNEM_OK;
}

static dynem_status check_count(dynem_context* ctx, const void* frames, int count, const void* out, const char* fn)
{
    if (!out) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: out is NULL", fn);
    if (count < 1 || count > DYNEM_UP_MAX_FRAMES)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: count %d outside 1..%d", fn, count, DYNEM_UP_MAX_FRAMES);
    if (!frames) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: frames is NULL", fn);
    return DYNEM_OK;
}

/* An image as the estimator reads it (stride 0 and units 0 resolved), or a failure. */
static dynem_status read_image(dynem_context* ctx, const dynem_depth_image* in, int i, dynem_depth_image* im)
{
    const char* fn = "dynem_estimate_up";
    dynem_status st = dynem__read_desc(ctx, im, sizeof *im, in, "dynem_depth_image");
    if (st == DYNEM_OK) st = check_camera(ctx, &im->camera, fn, i);
    if (st != DYNEM_OK) return st;
    int bytes = im->format == DYNEM_DEPTH_FLOAT32 ? 4
                : im->format == DYNEM_DEPTH_UINT16 || im->format == DYNEM_DEPTH_ANDROID_DEPTH16 ? 2 : 0;
    if (!bytes) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: frame %d: depth format %d unknown", fn, i, (int)im->format);
    if (!im->depth) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: frame %d: depth is NULL", fn, i);
    if (im->depth_stride == 0) im->depth_stride = bytes * im->camera.width;
    if (im->depth_stride < bytes * im->camera.width)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: frame %d: depth_stride %d < a row (%d bytes)", fn, i,
                           im->depth_stride, bytes * im->camera.width);
    if (im->format == DYNEM_DEPTH_UINT16 && im->units_per_metre != 0 &&
        !(im->units_per_metre >= 1 && im->units_per_metre <= 1e6f))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: frame %d: units_per_metre %g outside 1..1e6", fn, i,
                           (double)im->units_per_metre);
    return DYNEM_OK;
}

static dynem_status read_points(dynem_context* ctx, const dynem_depth_frame* in, int i, dynem_depth_frame* f)
{
    const char* fn = "dynem_estimate_up_points";
    dynem_status st = dynem__read_desc(ctx, f, sizeof *f, in, "dynem_depth_frame");
    if (st == DYNEM_OK) st = check_camera(ctx, &f->camera, fn, i);
    if (st != DYNEM_OK) return st;
    if (f->point_count && !f->points)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: frame %d: points is NULL", fn, i);
    return DYNEM_OK;
}

static dynem_status finish(dynem_context* ctx, normal_set* s, const float* const* poses, int n, const up_params* p,
                           dynem_up_estimate* out)
{
    size_t size;
    dynem_status st = dynem__caller_struct_size(ctx, out, sizeof *out, "dynem_up_estimate", &size);
    if (st == DYNEM_OK) {
        dynem_up_estimate e = {.struct_size = (uint32_t)size};
        if (estimate(s, poses, n, p, &e))
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT,
                               "dynem_estimate_up: the cameras' y axes cancel out (no camera up) and the frames give "
                               "no plane normal: no up direction");
        memcpy(out, &e, size);
    }
    return st;
}

/* ---------------------------------------------------------------- entry points */

dynem_status dynem_estimate_up(dynem_context* ctx, const dynem_depth_image* images, int count,
                               const dynem_up_desc* desc, dynem_up_estimate* out)
{
    const char* fn = "dynem_estimate_up";
    up_params p;
    dynem_status st = check_count(ctx, images, count, out, fn);
    if (st == DYNEM_OK) st = resolve_params(ctx, desc, fn, &p);
    if (st != DYNEM_OK) return st;
    dynem_depth_image* ims = malloc(sizeof *ims * count);
    const float** poses = malloc(sizeof *poses * count);
    normal_set s = {0};
    if (!ims || !poses) st = dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    for (int i = 0; i < count && st == DYNEM_OK; ++i)
        if ((st = read_image(ctx, &images[i], i, &ims[i])) == DYNEM_OK) poses[i] = ims[i].camera.pose;
    for (int i = 0; i < count && st == DYNEM_OK; ++i)
        if (image_normals(&ims[i], &p, &s)) st = dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    if (st == DYNEM_OK) st = finish(ctx, &s, poses, count, &p, out);
    free(s.n), free(ims), free(poses);
    return st;
}

dynem_status dynem_estimate_up_points(dynem_context* ctx, const dynem_depth_frame* frames, int count,
                                      const dynem_up_desc* desc, dynem_up_estimate* out)
{
    const char* fn = "dynem_estimate_up_points";
    up_params p;
    dynem_status st = check_count(ctx, frames, count, out, fn);
    if (st == DYNEM_OK) st = resolve_params(ctx, desc, fn, &p);
    if (st != DYNEM_OK) return st;
    dynem_depth_frame* fs = malloc(sizeof *fs * count);
    const float** poses = malloc(sizeof *poses * count);
    normal_set s = {0};
    if (!fs || !poses) st = dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    for (int i = 0; i < count && st == DYNEM_OK; ++i)
        if ((st = read_points(ctx, &frames[i], i, &fs[i])) == DYNEM_OK) poses[i] = fs[i].camera.pose;
    for (int i = 0; i < count && st == DYNEM_OK; ++i) {
        /* per-point values: finite (the acquirer's rule), before any is used */
        for (uint32_t j = 0; j < fs[i].point_count && st == DYNEM_OK; ++j)
            for (int k = 0; k < 4; ++k)
                if (!isfinite(fs[i].points[4 * (size_t)j + k])) {
                    st = dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: frame %d: point %u is not finite", fn, i, j);
                    break;
                }
    }
    for (int i = 0; i < count && st == DYNEM_OK; ++i)
        if (points_normals(&fs[i], &p, &s)) st = dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    if (st == DYNEM_OK) st = finish(ctx, &s, poses, count, &p, out);
    free(s.n), free(fs), free(poses);
    return st;
}
