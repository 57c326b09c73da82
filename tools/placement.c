/* placement.c — object placement and default EM origins (see the header). Geometry in
 * double; the depth grids in float. */
#include "placement.h"

#include "dynem/asset.h"
#include "oracle.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum {
    FIT_RADIUS = 3,       /* the local plane: 7 × 7 pixels */
    FIT_MIN_POINTS = 12,  /* of the 49, on the pixel's surface */
    GRID_SAMPLES = 48     /* default surface: about this many samples along the longer axis */
};
#define SAME_SURFACE_REL 0.03 /* a neighbour within 3 % of the pixel's depth (+ 1 cm) is on its surface */
#define HEIGHT_TOLERANCE 0.02 /* samples within 2 cm along up are one horizontal surface */

static int fail(char* why, size_t n, const char* fmt, ...)
{
    if (why && n) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(why, n, fmt, ap);
        va_end(ap);
    }
    return -1;
}

static void unit_up(const float up[3], double out[3])
{
    double len = up ? sqrt((double)up[0] * up[0] + (double)up[1] * up[1] + (double)up[2] * up[2]) : 0;
    if (!(len > 0) || !isfinite(len)) {
        out[0] = 0, out[1] = 1, out[2] = 0;
        return;
    }
    for (int k = 0; k < 3; ++k) out[k] = up[k] / len;
}

static double dot3(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static void cross3(const double a[3], const double b[3], double out[3])
{
    out[0] = a[1] * b[2] - a[2] * b[1], out[1] = a[2] * b[0] - a[0] * b[2], out[2] = a[0] * b[1] - a[1] * b[0];
}

static void normalise3(double v[3])
{
    double len = sqrt(dot3(v, v));
    if (len > 0)
        for (int k = 0; k < 3; ++k) v[k] /= len;
}

/* camera → world of a camera-frame point or direction (w = 1 or 0) */
static void to_world(const float pose[16], const double p[3], double w, double out[3])
{
    for (int r = 0; r < 3; ++r) out[r] = pose[r] * p[0] + pose[4 + r] * p[1] + pose[8 + r] * p[2] + w * pose[12 + r];
}

/* ------------------------------------------------------------ depth grids */

static int grid_alloc(int width, int height, placement_depth* out, char* why, size_t n)
{
    memset(out, 0, sizeof *out);
    if (width < 1 || height < 1 || width > 16384 || height > 16384)
        return fail(why, n, "depth grid size %dx%d not in 1..16384", width, height);
    out->xyz = calloc((size_t)width * height * 3, sizeof *out->xyz);
    if (!out->xyz) return fail(why, n, "out of memory");
    out->width = width, out->height = height;
    return 0;
}

int placement_depth_from_points(const dynem_depth_frame* f, int width, int height, placement_depth* out, char* why,
                                size_t why_size)
{
    if (!f || !out || (!f->points && f->point_count)) return fail(why, why_size, "no depth frame");
    if (grid_alloc(width, height, out, why, why_size)) return -1;
    out->k = f->camera.intrinsics;
    memcpy(out->pose, f->camera.pose, sizeof out->pose);
    for (uint32_t i = 0; i < f->point_count; ++i) {
        const float* p = f->points + 4 * (size_t)i;
        const double pd[3] = {p[0], p[1], p[2]};
        double u, v;
        if (!(p[2] > 0) || !isfinite(p[0]) || !isfinite(p[1]) || !oracle_project(&out->k, pd, &u, &v) ||
            !(u > -1 && v > -1 && u < width + 1 && v < height + 1))
            continue;
        long iu = lround(u), iv = lround(v);
        if (iu < 0 || iv < 0 || iu >= width || iv >= height) continue;
        float* q = out->xyz + 3 * ((size_t)iv * width + iu);
        if (q[2] > 0 && q[2] <= p[2]) continue; /* the nearest point wins the pixel */
        q[0] = p[0], q[1] = p[1], q[2] = p[2];
    }
    return 0;
}

static double image_depth(const dynem_depth_image* img, int x, int y)
{
    size_t stride = (size_t)img->depth_stride;
    const uint8_t* row = (const uint8_t*)img->depth;
    if (img->format == DYNEM_DEPTH_FLOAT32) {
        if (!stride) stride = (size_t)img->camera.width * sizeof(float);
        float z;
        memcpy(&z, row + (size_t)y * stride + (size_t)x * sizeof z, sizeof z);
        return isfinite(z) && z > 0 ? z : 0;
    }
    if (!stride) stride = (size_t)img->camera.width * sizeof(uint16_t);
    uint16_t s;
    memcpy(&s, row + (size_t)y * stride + (size_t)x * sizeof s, sizeof s);
    if (img->format == DYNEM_DEPTH_ANDROID_DEPTH16) return (s & 0x1FFF) / 1000.0;
    double units = img->units_per_metre > 0 ? img->units_per_metre : 1000;
    return s / units;
}

int placement_depth_from_image(const dynem_depth_image* img, placement_depth* out, char* why, size_t why_size)
{
    if (!img || !out || !img->depth) return fail(why, why_size, "no depth image");
    if (img->format != DYNEM_DEPTH_UINT16 && img->format != DYNEM_DEPTH_FLOAT32 &&
        img->format != DYNEM_DEPTH_ANDROID_DEPTH16)
        return fail(why, why_size, "depth image format %d not supported", (int)img->format);
    if (grid_alloc(img->camera.width, img->camera.height, out, why, why_size)) return -1;
    out->k = img->camera.intrinsics;
    memcpy(out->pose, img->camera.pose, sizeof out->pose);
    for (int y = 0; y < out->height; ++y)
        for (int x = 0; x < out->width; ++x) {
            double z = image_depth(img, x, y), rx, ry;
            if (!(z > 0) || !oracle_unproject(&out->k, x, y, &rx, &ry)) continue;
            float* q = out->xyz + 3 * ((size_t)y * out->width + x);
            q[0] = (float)(rx * z), q[1] = (float)(ry * z), q[2] = (float)z;
        }
    return 0;
}

void placement_depth_free(placement_depth* d)
{
    if (!d) return;
    free(d->xyz);
    memset(d, 0, sizeof *d);
}

static const float* grid_point(const placement_depth* d, int x, int y)
{
    const float* q = d->xyz + 3 * ((size_t)y * d->width + x);
    return q[2] > 0 ? q : NULL;
}

/* ------------------------------------------------------------ local planes */

/* Eigenvector of the smallest eigenvalue of a symmetric 3×3 (cyclic Jacobi, double). */
static void smallest_eigenvector(double a[3][3], double out[3])
{
    double v[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    for (int sweep = 0; sweep < 32; ++sweep) {
        double off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        if (off < 1e-30) break;
        for (int p = 0; p < 2; ++p)
            for (int q = p + 1; q < 3; ++q) {
                if (fabs(a[p][q]) < 1e-300) continue;
                double theta = (a[q][q] - a[p][p]) / (2 * a[p][q]);
                double t = (theta >= 0 ? 1 : -1) / (fabs(theta) + sqrt(theta * theta + 1));
                double c = 1 / sqrt(t * t + 1), s = t * c;
                for (int k = 0; k < 3; ++k) { /* a ← Jᵀ a J */
                    double akp = a[k][p], akq = a[k][q];
                    a[k][p] = c * akp - s * akq, a[k][q] = s * akp + c * akq;
                }
                for (int k = 0; k < 3; ++k) {
                    double apk = a[p][k], aqk = a[q][k];
                    a[p][k] = c * apk - s * aqk, a[q][k] = s * apk + c * aqk;
                }
                for (int k = 0; k < 3; ++k) {
                    double vkp = v[k][p], vkq = v[k][q];
                    v[k][p] = c * vkp - s * vkq, v[k][q] = s * vkp + c * vkq;
                }
            }
    }
    int m = 0;
    for (int k = 1; k < 3; ++k)
        if (a[k][k] < a[m][m]) m = k;
    for (int k = 0; k < 3; ++k) out[k] = v[k][m];
}

/* The plane through the neighbours of pixel (x, y) on its surface, camera frame:
 * centroid c and unit normal n facing the camera. -1 when too few neighbours. */
static int fit_plane(const placement_depth* d, int x, int y, double c[3], double n[3])
{
    const float* p0 = grid_point(d, x, y);
    if (!p0) return -1;
    double tol = SAME_SURFACE_REL * p0[2] + 0.01, sum[3] = {0}, pts[(2 * FIT_RADIUS + 1) * (2 * FIT_RADIUS + 1)][3];
    int count = 0;
    for (int dy = -FIT_RADIUS; dy <= FIT_RADIUS; ++dy)
        for (int dx = -FIT_RADIUS; dx <= FIT_RADIUS; ++dx) {
            int xx = x + dx, yy = y + dy;
            if (xx < 0 || yy < 0 || xx >= d->width || yy >= d->height) continue;
            const float* q = grid_point(d, xx, yy);
            if (!q || fabs(q[2] - p0[2]) > tol) continue;
            for (int k = 0; k < 3; ++k) pts[count][k] = q[k], sum[k] += q[k];
            count++;
        }
    if (count < FIT_MIN_POINTS) return -1;
    for (int k = 0; k < 3; ++k) c[k] = sum[k] / count;
    double cov[3][3] = {{0}};
    for (int i = 0; i < count; ++i)
        for (int r = 0; r < 3; ++r)
            for (int s = 0; s < 3; ++s) cov[r][s] += (pts[i][r] - c[r]) * (pts[i][s] - c[s]);
    smallest_eigenvector(cov, n);
    normalise3(n);
    if (dot3(n, c) > 0)
        for (int k = 0; k < 3; ++k) n[k] = -n[k]; /* towards the camera (at the camera-frame origin) */
    return 0;
}

/* The surface at pixel (u, v): the pixel's ray on the local plane, in world coordinates. */
static int surface_at(const placement_depth* d, double u, double v, const double up[3], placement_surface* out)
{
    int x = (int)lround(u), y = (int)lround(v);
    double c[3], n[3], rx, ry;
    if (fit_plane(d, x, y, c, n) || !oracle_unproject(&d->k, u, v, &rx, &ry)) return -1;
    const double ray[3] = {rx, ry, 1};
    double denom = dot3(n, ray);
    if (!(fabs(denom) > 1e-9)) return -1;
    double t = dot3(n, c) / denom, p[3] = {t * ray[0], t * ray[1], t * ray[2]}, wp[3], wn[3];
    to_world(d->pose, p, 1, wp);
    to_world(d->pose, n, 0, wn);
    normalise3(wn);
    for (int k = 0; k < 3; ++k) out->point[k] = (float)wp[k], out->normal[k] = (float)wn[k];
    out->tilt_deg = (float)(acos(fmax(-1, fmin(1, dot3(wn, up)))) * 180 / M_PI);
    out->u = x, out->v = y;
    return 0;
}

int placement_hit_pixel(const placement_depth* d, double u, double v, const float up_in[3], placement_surface* out,
                        char* why, size_t why_size)
{
    if (!d || !d->xyz || !out) return fail(why, why_size, "no depth frame");
    if (!(u > -0.5 && v > -0.5 && u < d->width - 0.5 && v < d->height - 0.5)) /* lround stays inside */
        return fail(why, why_size, "pixel (%g, %g) is outside the first depth frame (%dx%d)", u, v, d->width,
                    d->height);
    int x = (int)lround(u), y = (int)lround(v);
    if (!grid_point(d, x, y)) return fail(why, why_size, "pixel (%d, %d) has no depth in the first depth frame", x, y);
    double up[3];
    unit_up(up_in, up);
    placement_surface s;
    if (surface_at(d, u, v, up, &s))
        return fail(why, why_size,
                    "pixel (%d, %d): fewer than %d of its 7x7 neighbours lie on its surface (an edge or noise); "
                    "pick a pixel inside a surface", x, y, FIT_MIN_POINTS);
    if (s.tilt_deg > PLACEMENT_MAX_TILT_DEG)
        return fail(why, why_size,
                    "pixel (%d, %d): the surface there is tilted %.0f deg from up (need at most %.0f deg: a table, "
                    "floor or shelf seen from above)", x, y, s.tilt_deg, PLACEMENT_MAX_TILT_DEG);
    *out = s;
    return 0;
}

typedef struct sample {
    placement_surface s;
    double height;  /* along up */
    double centre2; /* squared distance to the image centre, pixels */
} sample;

static int by_height(const void* a, const void* b)
{
    double ha = ((const sample*)a)->height, hb = ((const sample*)b)->height;
    return ha < hb ? -1 : ha > hb;
}

/* Horizontal samples on a grid over the image, at least FIT_RADIUS from the border. */
static int horizontal_samples(const placement_depth* d, const double up[3], sample** out)
{
    int step = (d->width > d->height ? d->width : d->height) / GRID_SAMPLES;
    if (step < 1) step = 1;
    int cap = (d->width / step + 1) * (d->height / step + 1), n = 0;
    sample* s = malloc(sizeof *s * (size_t)cap);
    if (!s) return -1;
    for (int y = FIT_RADIUS; y < d->height - FIT_RADIUS; y += step)
        for (int x = FIT_RADIUS; x < d->width - FIT_RADIUS; x += step) {
            placement_surface ps;
            if (n == cap || !grid_point(d, x, y) || surface_at(d, x, y, up, &ps) ||
                ps.tilt_deg > PLACEMENT_MAX_TILT_DEG)
                continue;
            double p[3] = {ps.point[0], ps.point[1], ps.point[2]};
            double du = x - 0.5 * (d->width - 1), dv = y - 0.5 * (d->height - 1);
            s[n++] = (sample){.s = ps, .height = dot3(p, up), .centre2 = du * du + dv * dv};
        }
    *out = s;
    return n;
}

int placement_default_surface(const placement_depth* d, const float up_in[3], placement_surface* out, char* why,
                              size_t why_size)
{
    if (!d || !d->xyz || !out) return fail(why, why_size, "no depth frame");
    double up[3];
    unit_up(up_in, up);
    sample* s = NULL;
    int n = horizontal_samples(d, up, &s);
    if (n < 0) return fail(why, why_size, "out of memory");
    if (n == 0) {
        free(s);
        return fail(why, why_size, "no surface within %.0f deg of horizontal in the first depth frame",
                    PLACEMENT_MAX_TILT_DEG);
    }
    /* the largest group of samples within ±HEIGHT_TOLERANCE of one height (two pointers
     * over the sorted heights), then its sample nearest the image centre */
    qsort(s, (size_t)n, sizeof *s, by_height);
    int best_lo = 0, best_hi = 0;
    for (int lo = 0, hi = 0; lo < n; ++lo) {
        if (hi < lo) hi = lo;
        while (hi + 1 < n && s[hi + 1].height - s[lo].height <= 2 * HEIGHT_TOLERANCE) ++hi;
        if (hi - lo > best_hi - best_lo) best_lo = lo, best_hi = hi;
    }
    int pick = best_lo;
    for (int i = best_lo; i <= best_hi; ++i)
        if (s[i].centre2 < s[pick].centre2) pick = i;
    *out = s[pick].s;
    free(s);
    return 0;
}

static int by_value(const void* a, const void* b)
{
    float x = *(const float*)a, y = *(const float*)b;
    return x < y ? -1 : x > y;
}

int placement_default_origin(const placement_depth* d, float origin[3], float* median_out, char* why, size_t why_size)
{
    if (!d || !d->xyz || !origin) return fail(why, why_size, "no depth frame");
    int x0 = 2 * d->width / 5, x1 = (3 * d->width + 4) / 5, y0 = 2 * d->height / 5, y1 = (3 * d->height + 4) / 5;
    float* z = malloc(sizeof *z * (size_t)(x1 - x0 + 1) * (size_t)(y1 - y0 + 1));
    if (!z) return fail(why, why_size, "out of memory");
    int n = 0;
    for (int y = y0; y < y1; ++y)
        for (int x = x0; x < x1; ++x) {
            const float* q = grid_point(d, x, y);
            if (q) z[n++] = q[2];
        }
    if (n < 16) {
        free(z);
        return fail(why, why_size, "only %d of the first depth frame's central pixels have depth", n);
    }
    qsort(z, (size_t)n, sizeof *z, by_value);
    double median = n % 2 ? z[n / 2] : 0.5 * (z[n / 2 - 1] + z[n / 2]);
    free(z);
    const double p[3] = {0, 0, PLACEMENT_ORIGIN_FRACTION * median};
    double w[3];
    to_world(d->pose, p, 1, w);
    for (int k = 0; k < 3; ++k) origin[k] = (float)w[k];
    if (median_out) *median_out = (float)median;
    return 0;
}

/* ------------------------------------------------------------ the object */

float placement_scale(const placement_object* o)
{
    if (o->size > 0) {
        float extent = 0;
        for (int k = 0; k < 3; ++k) extent = fmaxf(extent, o->bounds_max[k] - o->bounds_min[k]);
        return extent > 0 ? o->size / extent : 1;
    }
    return o->scale > 0 ? o->scale : 1;
}

void placement_rotation(const placement_object* o, double rot[9])
{
    double up[3];
    unit_up(o->up, up);
    /* forward at yaw 0: the world axis least aligned with up (ties: z, x, y), horizontal */
    static const double axes[3][3] = {{0, 0, 1}, {1, 0, 0}, {0, 1, 0}};
    int a = 0;
    for (int k = 1; k < 3; ++k)
        if (fabs(dot3(axes[k], up)) < fabs(dot3(axes[a], up)) - 1e-9) a = k;
    double fwd[3], right[3];
    for (int k = 0; k < 3; ++k) fwd[k] = axes[a][k] - dot3(axes[a], up) * up[k];
    normalise3(fwd);
    cross3(up, fwd, right); /* asset x = y × z */
    double yaw = o->yaw_deg * M_PI / 180, c = cos(yaw), s = sin(yaw);
    /* asset → world = [right up fwd] · Ry(yaw), Ry columns (c, 0, −s), (0, 1, 0), (s, 0, c) */
    for (int r = 0; r < 3; ++r) {
        rot[0 + r] = c * right[r] - s * fwd[r];
        rot[3 + r] = up[r];
        rot[6 + r] = s * right[r] + c * fwd[r];
    }
}

/* model = T(anchor) · R · S · T(−local), local an asset-space point */
static void model_about(const placement_object* o, const double local[3], const float anchor[3], float model[16])
{
    double rot[9], s = placement_scale(o);
    placement_rotation(o, rot);
    memset(model, 0, 16 * sizeof *model);
    for (int c = 0; c < 3; ++c)
        for (int r = 0; r < 3; ++r) model[4 * c + r] = (float)(s * rot[3 * c + r]);
    for (int r = 0; r < 3; ++r)
        model[12 + r] = (float)(anchor[r] - s * (rot[r] * local[0] + rot[3 + r] * local[1] + rot[6 + r] * local[2]));
    model[15] = 1;
}

void placement_model(const placement_object* o, const float base[3], float model[16])
{
    const double local[3] = {0.5 * ((double)o->bounds_min[0] + o->bounds_max[0]), o->bounds_min[1],
                             0.5 * ((double)o->bounds_min[2] + o->bounds_max[2])};
    model_about(o, local, base, model);
}

void placement_model_centred(const placement_object* o, const float centre[3], float model[16])
{
    double local[3];
    for (int k = 0; k < 3; ++k) local[k] = 0.5 * ((double)o->bounds_min[k] + o->bounds_max[k]);
    model_about(o, local, centre, model);
}

void placement_model_about_origin(const placement_object* o, float model[16])
{
    const double local[3] = {0, 0, 0};
    const float anchor[3] = {0, 0, 0};
    model_about(o, local, anchor, model);
}

void placement_world_bounds(const placement_object* o, const float model[16], float lo[3], float hi[3],
                            float centre[3])
{
    for (int k = 0; k < 3; ++k) lo[k] = INFINITY, hi[k] = -INFINITY;
    for (int i = 0; i < 8; ++i) {
        double p[3] = {i & 1 ? o->bounds_max[0] : o->bounds_min[0], i & 2 ? o->bounds_max[1] : o->bounds_min[1],
                       i & 4 ? o->bounds_max[2] : o->bounds_min[2]};
        for (int r = 0; r < 3; ++r) {
            float w = (float)(model[r] * p[0] + model[4 + r] * p[1] + model[8 + r] * p[2] + model[12 + r]);
            lo[r] = fminf(lo[r], w), hi[r] = fmaxf(hi[r], w);
        }
    }
    for (int k = 0; k < 3; ++k) centre[k] = 0.5f * (lo[k] + hi[k]);
}

/* ------------------------------------------------------------ options */

static int parse_number(const char* command, const char* opt, const char* text, double min, double max, double* out)
{
    char* end = NULL;
    double v = strtod(text, &end);
    if (end == text || *end || !(v >= min && v <= max)) { /* NaN and ±Inf fail too */
        fprintf(stderr, "dynem %s: %s expects a number in [%g, %g], got '%s'\n", command, opt, min, max, text);
        return -1;
    }
    *out = v;
    return 0;
}

int placement_cli_option(const char* command, int argc, char** argv, int* i, int allow_pixel, placement_cli* pc)
{
    const char* a = argv[*i];
    int is_scale = !strcmp(a, "--object-scale"), is_size = !strcmp(a, "--object-size");
    int is_yaw = !strcmp(a, "--object-rotation"), is_pixel = allow_pixel && !strcmp(a, "--place-at-pixel");
    if (!is_scale && !is_size && !is_yaw && !is_pixel) return 0;
    if (*i + 1 >= argc) {
        fprintf(stderr, "dynem %s: %s needs a value\n", command, a);
        return -1;
    }
    const char* v = argv[++*i];
    double x;
    if (is_scale || is_size) {
        if ((is_scale && pc->have_size) || (is_size && pc->have_scale)) {
            fprintf(stderr, "dynem %s: give --object-scale or --object-size, not both\n", command);
            return -1;
        }
        if (parse_number(command, a, v, is_scale ? 1e-4 : 1e-3, is_scale ? 1e4 : 1e3, &x)) return -1;
        if (is_scale) pc->scale = (float)x, pc->have_scale = 1;
        else pc->size = (float)x, pc->have_size = 1;
    } else if (is_yaw) {
        if (parse_number(command, a, v, -360, 360, &x)) return -1;
        pc->yaw_deg = (float)x, pc->have_yaw = 1;
    } else {
        char* end = NULL;
        double u = strtod(v, &end), w = 0;
        int ok = end != v && *end == ',';
        if (ok) {
            const char* p = end + 1;
            w = strtod(p, &end);
            ok = end != p && !*end && isfinite(u) && isfinite(w) && u >= 0 && w >= 0 && u <= 16384 && w <= 16384;
        }
        if (!ok) {
            fprintf(stderr, "dynem %s: --place-at-pixel expects U,V (a pixel of the first depth frame: column, row, "
                            "from 0), got '%s'\n", command, v);
            return -1;
        }
        pc->pixel[0] = u, pc->pixel[1] = w, pc->have_pixel = 1;
    }
    return 1;
}

/* ------------------------------------------------------------ the replay's plan */

static void print_object(const placement_plan* p, const placement_object* o, const float model[16], const char* on)
{
    float lo[3], hi[3], c[3];
    placement_world_bounds(o, model, lo, hi, c);
    double base[3], local[3] = {0.5 * ((double)o->bounds_min[0] + o->bounds_max[0]), o->bounds_min[1],
                                0.5 * ((double)o->bounds_min[2] + o->bounds_max[2])};
    for (int r = 0; r < 3; ++r)
        base[r] = model[r] * local[0] + model[4 + r] * local[1] + model[8 + r] * local[2] + model[12 + r];
    double up[3];
    unit_up(p->up, up);
    printf("dynem replay: object base (%.3f, %.3f, %.3f) %s; scale %.4g, yaw %.4g deg about up (%.3f, %.3f, %.3f); "
           "world bounds (%.3f, %.3f, %.3f) to (%.3f, %.3f, %.3f)\n",
           base[0], base[1], base[2], on, placement_scale(o), o->yaw_deg, up[0], up[1], up[2], lo[0], lo[1], lo[2],
           hi[0], hi[1], hi[2]);
}

/* The object's base: -1 refused (why), 0 placed on base (with `on` saying where), 1 no
 * surface (why says so: the caller centres the object on the origin). */
static int object_base(const placement_plan* p, const placement_depth* g, float base[3], char* on, size_t on_size,
                       char* why, size_t why_size)
{
    placement_surface s;
    if (p->object_at) {
        memcpy(base, p->object_at, 3 * sizeof *base);
        snprintf(on, on_size, "at --object-at");
        return 0;
    }
    if (p->cli && p->cli->have_pixel) {
        if (!g) return fail(why, why_size, "--place-at-pixel: no depth in the first frame");
        char reason[256];
        if (placement_hit_pixel(g, p->cli->pixel[0], p->cli->pixel[1], p->up, &s, reason, sizeof reason))
            return fail(why, why_size, "--place-at-pixel: %s", reason);
        snprintf(on, on_size, "on the surface at depth pixel (%d, %d) (tilt %.1f deg)", s.u, s.v, s.tilt_deg);
    } else {
        if (!g) {
            fail(why, why_size, "no depth in the first frame");
            return 1;
        }
        if (placement_default_surface(g, p->up, &s, why, why_size)) return 1;
        snprintf(on, on_size, "on the dominant horizontal surface of the first depth frame, at pixel (%d, %d) (tilt "
                 "%.1f deg)", s.u, s.v, s.tilt_deg);
    }
    memcpy(base, s.point, 3 * sizeof *base);
    return 0;
}

int placement_plan_run(const placement_plan* p, const dynem_depth_frame* points, int width, int height,
                       const dynem_depth_image* image, float model[16], float origin[3], char* why, size_t why_size)
{
    placement_depth grid, *g = NULL;
    char reason[256] = "";
    if ((points && !placement_depth_from_points(points, width, height, &grid, reason, sizeof reason)) ||
        (!points && image && !placement_depth_from_image(image, &grid, reason, sizeof reason)))
        g = &grid;
    /* the origin without an object (or for an object with no surface to stand on) */
    float fallback[3], median = 0;
    const char* from;
    char from_buf[160];
    if (p->origin) memcpy(fallback, p->origin, sizeof fallback), from = "--origin";
    else if (p->sequence_origin) memcpy(fallback, p->sequence_origin, sizeof fallback), from = "the sequence's";
    else if (g && !placement_default_origin(g, fallback, &median, reason, sizeof reason)) {
        snprintf(from_buf, sizeof from_buf, "%.2f of the first frame's median central depth (%.3f m) ahead of its "
                 "camera", PLACEMENT_ORIGIN_FRACTION, median);
        from = from_buf;
    } else if (points || image) {
        const float* P = points ? points->camera.pose : image->camera.pose;
        for (int k = 0; k < 3; ++k) fallback[k] = P[8 + k] + P[12 + k];
        snprintf(from_buf, sizeof from_buf, "1 m ahead of the first camera (%s)", reason[0] ? reason : "no depth");
        from = from_buf;
    } else {
        memset(fallback, 0, sizeof fallback), from = "the world origin (no first frame)";
    }
    int rc = 0;
    if (p->has_object) {
        placement_object o = {.scale = p->cli ? p->cli->scale : 0, .size = p->cli ? p->cli->size : 0,
                              .yaw_deg = p->cli ? p->cli->yaw_deg : 0};
        memcpy(o.bounds_min, p->bounds_min, sizeof o.bounds_min);
        memcpy(o.bounds_max, p->bounds_max, sizeof o.bounds_max);
        memcpy(o.up, p->up, sizeof o.up);
        float base[3], lo[3], hi[3], centre[3];
        char on[200];
        int placed = object_base(p, g, base, on, sizeof on, why, why_size);
        if (placed < 0) rc = -1;
        else if (placed == 0) placement_model(&o, base, model);
        else {
            printf("dynem replay: no surface to stand the object on (%s): its bounds centre goes to the EM origin\n",
                   why);
            placement_model_centred(&o, fallback, model);
            snprintf(on, sizeof on, "(centred on the EM origin)");
        }
        if (!rc) {
            print_object(p, &o, model, on);
            placement_world_bounds(&o, model, lo, hi, centre);
            if (p->origin) memcpy(origin, p->origin, 3 * sizeof *origin);
            else memcpy(origin, centre, 3 * sizeof *origin), from = "the object's bounds centre";
        }
    } else {
        memcpy(origin, fallback, 3 * sizeof *origin);
    }
    if (!rc) printf("dynem replay: EM origin (%.3f, %.3f, %.3f): %s\n", origin[0], origin[1], origin[2], from);
    if (g) placement_depth_free(g);
    return rc;
}

int placement_plan_prepare(placement_plan* p, const char* mesh)
{
    const placement_cli* c = p->cli;
    int any = p->object_at || (c && (c->have_scale || c->have_size || c->have_yaw || c->have_pixel));
    if (any && !p->has_object) {
        fprintf(stderr, "dynem replay: --object-at, --object-scale, --object-size, --object-rotation and "
                        "--place-at-pixel need --mesh\n");
        return 2;
    }
    if (p->object_at && c && c->have_pixel) {
        fprintf(stderr, "dynem replay: give --object-at or --place-at-pixel, not both\n");
        return 2;
    }
    if (!mesh) return 0;
    dynem_asset* a = NULL;
    if (dynem_asset_load(NULL, mesh, NULL, &a) != DYNEM_OK) {
        fprintf(stderr, "dynem replay: --mesh %s: %s\n", mesh, dynem_last_error());
        return 1;
    }
    int ok = 1;
    for (int k = 0; k < 3; ++k) {
        p->bounds_min[k] = a->bounds_min[k], p->bounds_max[k] = a->bounds_max[k];
        ok &= isfinite(a->bounds_min[k]) && isfinite(a->bounds_max[k]) && a->bounds_min[k] <= a->bounds_max[k];
    }
    dynem_asset_free(a);
    if (!ok) {
        fprintf(stderr, "dynem replay: --mesh %s: the asset has no finite bounds (no finite vertex)\n", mesh);
        return 1;
    }
    return 0;
}
