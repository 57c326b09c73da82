/* acquire.c — the acquirer object: validates frames, pairs depth with colour by time,
 * runs the stages (frame, reliability, holes, colour, envmap) and keeps the state (EM,
 * correction matrix, colour ring, stats). Every buffer is allocated at creation (a depth
 * image's point scratch at the first image, before anything changes) so a frame never
 * fails half-way: validation first, then the stages, which cannot fail. */
#include "acquire_internal.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define MAX_COLOUR_SLOTS 16
#define ROBUST_K 3.0 /* inlier residual bound, in RMS of the previous fit */

const char* dynem_acquire_stage_name(int stage)
{
    static const char* const names[DYNEM_ACQUIRE_STAGE_COUNT] = {"rgbd", "reliability", "holes", "pairs", "colour",
                                                                  "envmap"};
    return stage >= 0 && stage < DYNEM_ACQUIRE_STAGE_COUNT ? names[stage] : NULL;
}

typedef struct colour_slot {
    bool used;
    uint64_t arrival;
    double timestamp;
    dynem__image img;
    float pose[16];
    dynem_intrinsics k;
    uint8_t* data;
    size_t capacity;
} colour_slot;

struct dynem_acquirer {
    dynem_context* ctx;
    dynem_acquirer_desc d;
    dynem__rgbd im;
    dynem__em em;
    colour_slot slots[MAX_COLOUR_SLOTS];
    uint64_t arrivals;
    float M[16], Minv[16];           /* the correction as the stages apply it (4×4 on (r, g, b, 1)) */
    dynem_colour_correction correction; /* the same, as callers get it (set with M and Minv) */
    bool have_stats;
    dynem_frame_stats stats;
    uint32_t frames;
    bool have_prev_device;
    float prev_device[3];
    float* image_points;             /* a depth image's points (depth_image.c), allocated at the first image */
};

static const float identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};

/* The 3×4 [M | b] of a column-major 4×4 affine colour matrix on (r, g, b, 1). */
static void affine_3x4(const float m[16], float out[12])
{
    for (int c = 0; c < 4; ++c)
        for (int r = 0; r < 3; ++r) out[c * 3 + r] = m[c * 4 + r];
}

/* Sets the correction (current → reference) and its inverse, both forms at once. */
static void set_correction(dynem_acquirer* a, const float M[16], const float Minv[16])
{
    memcpy(a->M, M, sizeof a->M);
    memcpy(a->Minv, Minv, sizeof a->Minv);
    affine_3x4(M, a->correction.matrix);
    affine_3x4(Minv, a->correction.inverse);
}

/* The column-major 4×4 affine on (r, g, b, 1) of a 3×4 [M | b]. */
static void affine_4x4(const float m[12], float out[16])
{
    memcpy(out, identity, sizeof identity);
    for (int c = 0; c < 4; ++c)
        for (int r = 0; r < 3; ++r) out[c * 4 + r] = m[c * 3 + r];
}

dynem_status dynem_colour_correction_from_matrix(const float matrix[12], dynem_colour_correction* out)
{
    const char* fn = "dynem_colour_correction_from_matrix";
    if (!matrix || !out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    for (int i = 0; i < 12; ++i)
        if (!isfinite(matrix[i]))
            return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: matrix[%d] is not finite", fn, i);
    float M[16], Minv[16];
    affine_4x4(matrix, M);
    if (!dynem__colour_inverse(M, Minv))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: the matrix is singular (|det M| < 1e-6)", fn);
    affine_3x4(M, out->matrix);
    affine_3x4(Minv, out->inverse);
    return DYNEM_OK;
}

const char* dynem_frame_outcome_string(dynem_frame_outcome o)
{
    static const char* const names[DYNEM_FRAME_OUTCOME_COUNT] = {
        [DYNEM_FRAME_ACCEPTED] = "accepted",
        [DYNEM_FRAME_MSE_REJECTED] = "mse above threshold",
        [DYNEM_FRAME_NO_COLOUR] = "no colour frame",
        [DYNEM_FRAME_EMPTY] = "no usable point",
        [DYNEM_FRAME_POSE_JUMP] = "pose jump",
        [DYNEM_FRAME_BADLY_EXPOSED] = "badly exposed",
        [DYNEM_FRAME_SINGULAR] = "singular correction",
    };
    if ((unsigned)o >= DYNEM_FRAME_OUTCOME_COUNT) return "unknown outcome";
    return names[o];
}

/* ---------------------------------------------------------------- creation */

static dynem_status resolve_desc(dynem_context* ctx, const dynem_acquirer_desc* in, dynem_acquirer_desc* d)
{
    dynem_status st = dynem__read_desc(ctx, d, sizeof *d, in, "dynem_acquirer_desc");
    if (st != DYNEM_OK) return st;
#define DEF(field, value) if (d->field == 0) d->field = (value)
    DEF(depth_width, 224);
    DEF(depth_height, 172);
    DEF(em_width, 2000);
    DEF(em_height, 1000);
    DEF(confidence_threshold, 0.7f);
    DEF(exposure_low, 0.05f);
    DEF(exposure_high, 0.95f);
    DEF(flatness_chi2, 16.8f);
    DEF(depth_noise_a, 0.0015f);
    DEF(depth_noise_b, 0.002f);
    DEF(pair_depth_diff, 0.01f);
    DEF(removal_distance, 0.03f);
    DEF(trusted_radius, 0.10f);
    /* a caller who sets mse_threshold asks for the gate it bounds */
    if (d->mse_gate == DYNEM_MSE_GATE_DEFAULT)
        d->mse_gate = d->mse_threshold != 0 ? DYNEM_MSE_GATE_ABSOLUTE : DYNEM_MSE_GATE_RELATIVE;
    DEF(mse_threshold, DYNEM_DEFAULT_MSE_THRESHOLD);
    DEF(mse_gate_factor, DYNEM_DEFAULT_MSE_GATE_FACTOR);
    DEF(min_pairs, 64);
    DEF(min_exposed_fraction, 0.05f);
    DEF(max_colour_dt, 0.1f);
    DEF(max_pose_jump, 1.0f);
    DEF(colour_buffer, DYNEM_DEFAULT_COLOUR_BUFFER);
    if (d->colour_model == DYNEM_COLOUR_MODEL_DEFAULT) d->colour_model = DYNEM_COLOUR_MODEL_DIAGONAL;
    if (d->em_splat == DYNEM_EM_SPLAT_DEFAULT) d->em_splat = DYNEM_EM_SPLAT_TRIANGLES;
#undef DEF
    const char* bad = NULL;
    if (d->depth_width < 3 || d->depth_height < 3 || d->depth_width > 4096 || d->depth_height > 4096)
        bad = "depth_width/depth_height must be in [3, 4096]";
    else if (d->em_width < 4 || d->em_height < 2 || d->em_width > 32768 || d->em_height > 16384 ||
             (double)d->em_width * d->em_height > (double)(1u << 28))
        bad = "em_width/em_height out of range (4..32768 × 2..16384, at most 2^28 texels)";
    else if (!(d->confidence_threshold >= 0 && d->confidence_threshold <= 1))
        bad = "confidence_threshold must be in [0, 1]";
    else if (!(d->exposure_low > 0 && d->exposure_high < 1.5f && d->exposure_low < d->exposure_high))
        bad = "exposure_low/exposure_high must satisfy 0 < low < high";
    else if (!(d->flatness_chi2 > 0 && isfinite(d->flatness_chi2)) || !(d->depth_noise_a > 0 && isfinite(d->depth_noise_a)) ||
             !(d->depth_noise_b >= 0 && isfinite(d->depth_noise_b)))
        bad = "flatness_chi2, depth_noise_a must be > 0 and depth_noise_b >= 0, finite";
    else if (!(d->pair_depth_diff > 0 && isfinite(d->pair_depth_diff)) ||
             !(d->removal_distance > 0 && isfinite(d->removal_distance)) ||
             !(d->trusted_radius > 0 && isfinite(d->trusted_radius)) || !(d->mse_threshold > 0 && isfinite(d->mse_threshold)))
        bad = "pair_depth_diff, removal_distance, trusted_radius, mse_threshold must be finite and > 0";
    else if ((unsigned)d->colour_model > DYNEM_COLOUR_MODEL_DIAGONAL)
        bad = "colour_model out of range";
    else if ((unsigned)d->em_splat > DYNEM_EM_SPLAT_TRIANGLES)
        bad = "em_splat out of range";
    else if ((unsigned)d->mse_gate > DYNEM_MSE_GATE_RELATIVE)
        bad = "mse_gate out of range";
    else if (!(d->mse_gate_factor > 0 && isfinite(d->mse_gate_factor)))
        bad = "mse_gate_factor must be finite and > 0";
    else if (d->min_pairs < 1 || !(d->min_exposed_fraction > 0 && d->min_exposed_fraction <= 1))
        bad = "min_pairs must be >= 1 and min_exposed_fraction in (0, 1]";
    else if (!(d->max_colour_dt > 0 && isfinite(d->max_colour_dt)) || !(d->max_pose_jump > 0 && isfinite(d->max_pose_jump)))
        bad = "max_colour_dt and max_pose_jump must be finite and > 0";
    else if (d->colour_buffer < 1 || d->colour_buffer > MAX_COLOUR_SLOTS)
        bad = "colour_buffer must be in [1, 16]";
    else if (!(fabsf(d->origin[0]) <= DYNEM_MAX_ORIGIN && fabsf(d->origin[1]) <= DYNEM_MAX_ORIGIN &&
               fabsf(d->origin[2]) <= DYNEM_MAX_ORIGIN))
        bad = "origin must be finite, each |component| <= DYNEM_MAX_ORIGIN (1e6 m)";
    if (bad) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_acquirer_create: %s", bad);
    return DYNEM_OK;
}

void dynem_acquirer_destroy(dynem_acquirer* a)
{
    if (!a) return;
    dynem__rgbd* im = &a->im;
    void* bufs[] = {im->cam, im->occ, im->xyz, im->z, im->rgb, im->flags, im->rays, im->fill_num, im->fill_den,
                    im->run_depth, im->run_dist, im->texel, im->range, im->links, im->uv, im->along, im->pairs,
                    a->em.colour, a->em.depth, a->em.known, a->em.written, a->em.changed};
    for (size_t i = 0; i < sizeof bufs / sizeof bufs[0]; ++i) free(bufs[i]);
    for (int i = 0; i < MAX_COLOUR_SLOTS; ++i) free(a->slots[i].data);
    free(a->image_points);
    free(a);
}

dynem_status dynem_acquirer_create(dynem_context* ctx, const dynem_acquirer_desc* desc, dynem_acquirer** out)
{
    if (!out) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_acquirer_create: out is NULL");
    *out = NULL;
    if (!ctx) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_acquirer_create: ctx is NULL");
    dynem_acquirer_desc d;
    dynem_status st = resolve_desc(ctx, desc, &d);
    if (st != DYNEM_OK) return st;
    dynem_acquirer* a = calloc(1, sizeof *a);
    if (!a) return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_acquirer_create: out of memory");
    a->ctx = ctx;
    a->d = d;
    size_t n = (size_t)d.depth_width * d.depth_height, t = (size_t)d.em_width * d.em_height;
    dynem__rgbd* im = &a->im;
    im->width = d.depth_width, im->height = d.depth_height;
    im->xyz = malloc(n * 2 * sizeof(float));
    im->cam = malloc(n * 3 * sizeof(float));
    im->occ = malloc(n * sizeof(float));
    im->z = calloc(n, sizeof(float));
    im->rgb = calloc(n * 3, sizeof(float));
    im->flags = calloc(n, 1);
    im->rays = malloc(n * 2 * sizeof(float));
    im->fill_num = malloc(n * sizeof(float));
    im->fill_den = malloc(n * sizeof(float));
    im->run_depth = malloc(n * sizeof(float));
    im->run_dist = malloc(n * sizeof(float));
    im->texel = malloc(n * sizeof(int32_t));
    im->range = malloc(n * sizeof(float));
    im->along = malloc(n * sizeof(float));
    im->links = malloc(n);
    im->uv = malloc(n * 2 * sizeof(float));
    im->pairs = malloc(n * 6 * sizeof(float));
    dynem__em* em = &a->em;
    em->width = d.em_width, em->height = d.em_height;
    em->colour = malloc(t * 3 * sizeof(float));
    em->depth = malloc(t * sizeof(float));
    em->known = malloc(t);
    em->written = malloc((t + 63) / 64 * sizeof(uint64_t));
    em->changed = malloc(t * sizeof(uint32_t));
    if (!im->cam || !im->occ || !im->xyz || !im->z || !im->rgb || !im->flags || !im->rays || !im->fill_num || !im->fill_den ||
        !im->run_depth || !im->run_dist || !im->texel || !im->range || !im->links || !im->uv || !im->along || !im->pairs ||
        !em->colour || !em->depth || !em->known || !em->written || !em->changed) {
        dynem_acquirer_destroy(a);
        return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_acquirer_create: out of memory (EM %dx%d)",
                           d.em_width, d.em_height);
    }
    memcpy(em->origin, d.origin, sizeof em->origin);
    dynem__em_clear(em);
    set_correction(a, identity, identity);
    *out = a;
    return DYNEM_OK;
}

/* ---------------------------------------------------------------- colour frames */

static const char* pose_time_problem(const float pose[16], const dynem_intrinsics* k, double timestamp)
{
    const char* p = dynem__pose_problem(pose);
    if (!p) p = dynem__intrinsics_problem(k);
    if (!p && !isfinite(timestamp)) p = "timestamp is not finite";
    return p;
}

/* YUV420's U and V planes: w/2 samples chroma_pixel_stride apart per row, h/2 rows. */
static const char* yuv420_chroma_problem(dynem_colour_frame* c, char* buf, size_t n)
{
    if (c->chroma_pixel_stride == 0) c->chroma_pixel_stride = 1;
    const int ps = c->chroma_pixel_stride, half = c->camera.width / 2;
    if (ps != 1 && ps != 2)
        return snprintf(buf, n, "YUV420 chroma_pixel_stride %d is not 1 (planar) or 2 (semi-planar)", ps), buf;
    const int min_row = (half - 1) * ps + 1;
    for (int p = 1; p <= 2; ++p) {
        if (c->strides[p] == 0) c->strides[p] = ps * half;
        if (!c->planes[p]) return snprintf(buf, n, "YUV420 %c plane (planes[%d]) is NULL", p == 1 ? 'U' : 'V', p), buf;
        if (c->strides[p] < min_row)
            return snprintf(buf, n, "YUV420 %c row stride %d is smaller than its row ((w/2 - 1) * %d + 1 = %d bytes)",
                            p == 1 ? 'U' : 'V', c->strides[p], ps, min_row),
                   buf;
    }
    return NULL;
}

const char* dynem__colour_frame_problem(dynem_colour_frame* c, char* buf, size_t n)
{
    const dynem_pixel_format f = c->format;
    if (f != DYNEM_PIXEL_NV21 && f != DYNEM_PIXEL_RGBA8 && f != DYNEM_PIXEL_YUV420)
        return snprintf(buf, n, "unknown pixel format %d", (int)f), buf;
    const int w = c->camera.width, h = c->camera.height;
    if (w < 2 || h < 2 || w > 16384 || h > 16384)
        return snprintf(buf, n, "camera size %dx%d out of [2, 16384]", w, h), buf;
    bool nv21 = f == DYNEM_PIXEL_NV21, yuv = f != DYNEM_PIXEL_RGBA8;
    if (yuv && ((w | h) & 1))
        return snprintf(buf, n, "%s needs an even width and height (%dx%d)", nv21 ? "NV21" : "YUV420", w, h), buf;
    int min0 = yuv ? w : 4 * w;
    if (c->strides[0] == 0) c->strides[0] = min0;
    if (nv21 && c->strides[1] == 0) c->strides[1] = w;
    if (!c->planes[0] || (nv21 && !c->planes[1])) return "image plane pointer is NULL";
    if (c->strides[0] < min0 || (nv21 && c->strides[1] < w))
        return snprintf(buf, n, "row stride smaller than the row (%d, %d)", c->strides[0], c->strides[1]), buf;
    const char* p = f == DYNEM_PIXEL_YUV420 ? yuv420_chroma_problem(c, buf, n) : NULL;
    return p ? p : pose_time_problem(c->camera.pose, &c->camera.intrinsics, c->timestamp);
}

const char* dynem__depth_frame_problem(const dynem_depth_frame* c, char* buf, size_t n)
{
    if (c->point_count && !c->points) return snprintf(buf, n, "points is NULL with point_count %u", c->point_count), buf;
    if (c->point_count > (1u << 26)) return snprintf(buf, n, "point_count %u exceeds 2^26", c->point_count), buf;
    return pose_time_problem(c->camera.pose, &c->camera.intrinsics, c->timestamp);
}

const char* dynem__depth_size_problem(const dynem_camera* camera, int depth_width, int depth_height, char* buf,
                                      size_t n)
{
    if ((camera->width == 0 && camera->height == 0) ||
        (camera->width == depth_width && camera->height == depth_height))
        return NULL;
    return snprintf(buf, n, "camera size %dx%d is not the desc's depth size %dx%d (0x0 = that size)", camera->width,
                    camera->height, depth_width, depth_height),
           buf;
}

const char* dynem__acquirer_depth_frame_problem(const dynem_acquirer* a, const dynem_depth_frame* d, char* buf,
                                                size_t n)
{
    const char* p = dynem__depth_frame_problem(d, buf, n);
    return p ? p : dynem__depth_size_problem(&d->camera, a->d.depth_width, a->d.depth_height, buf, n);
}

static dynem_status check_colour(dynem_acquirer* a, const dynem_colour_frame* f, dynem_colour_frame* c)
{
    const char* fn = "dynem_acquirer_submit_colour";
    if (!a) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: acquirer is NULL", fn);
    if (!f) return dynem__fail(a->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: frame is NULL", fn);
    dynem_status st = dynem__read_desc(a->ctx, c, sizeof *c, f, "dynem_colour_frame");
    if (st != DYNEM_OK) return st;
    char buf[128];
    const char* p = dynem__colour_frame_problem(c, buf, sizeof buf);
    return p ? dynem__fail(a->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: %s", fn, p) : DYNEM_OK;
}

dynem_status dynem_acquirer_submit_colour(dynem_acquirer* a, const dynem_colour_frame* frame)
{
    dynem_colour_frame c;
    dynem_status st = check_colour(a, frame, &c);
    if (st != DYNEM_OK) return st;
    colour_slot* slot = NULL;
    for (int i = 0; i < a->d.colour_buffer; ++i) {
        colour_slot* s = &a->slots[i];
        if (!s->used) { slot = s; break; }
        if (!slot || s->arrival < slot->arrival) slot = s;
    }
    size_t need = dynem__colour_copy_bytes(&c);
    if (need > slot->capacity) {
        uint8_t* p = malloc(need);
        if (!p) return dynem__fail(a->ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_acquirer_submit_colour: out of memory");
        free(slot->data);
        slot->data = p;
        slot->capacity = need;
    }
    dynem_colour_frame copy; /* YUV420 becomes NV21 here: the stages see one 4:2:0 layout */
    dynem__colour_copy(&c, slot->data, &copy);
    slot->used = true;
    slot->arrival = ++a->arrivals;
    slot->timestamp = c.timestamp;
    slot->img = (dynem__image){.format = copy.format, .width = c.camera.width, .height = c.camera.height,
                               .planes = {copy.planes[0], copy.planes[1]},
                               .strides = {copy.strides[0], copy.strides[1]}};
    memcpy(slot->pose, c.camera.pose, sizeof slot->pose);
    slot->k = c.camera.intrinsics;
    return DYNEM_OK;
}

/* ---------------------------------------------------------------- depth frames */

/* All coordinates finite and every confidence in [0, 1], branch-free: the test runs
 * over every point of every frame. |x| ≤ FLT_MAX is false for NaN and ±Inf. */
DYNEM__VECTOR_LOOP
static bool points_all_valid(const float* restrict p, uint32_t count)
{
    int ok = 1;
    for (uint32_t i = 0; i < count; ++i) {
        float x = p[4 * (size_t)i], y = p[4 * (size_t)i + 1], z = p[4 * (size_t)i + 2], c = p[4 * (size_t)i + 3];
        ok &= (fabsf(x) <= FLT_MAX) & (fabsf(y) <= FLT_MAX) & (fabsf(z) <= FLT_MAX) & (c >= 0) & (c <= 1);
    }
    return ok != 0;
}

static dynem_status check_depth(dynem_acquirer* a, const dynem_depth_frame* f, dynem_depth_frame* c)
{
    const char* fn = "dynem_acquirer_submit_depth";
    if (!a) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: acquirer is NULL", fn);
    if (!f) return dynem__fail(a->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: frame is NULL", fn);
    dynem_status st = dynem__read_desc(a->ctx, c, sizeof *c, f, "dynem_depth_frame");
    if (st != DYNEM_OK) return st;
    char buf[128];
    const char* p = dynem__acquirer_depth_frame_problem(a, c, buf, sizeof buf);
    if (p) return dynem__fail(a->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: %s", fn, p);
    if (points_all_valid(c->points, c->point_count)) return DYNEM_OK; /* the usual case, vectorised */
    for (uint32_t i = 0; i < c->point_count; ++i) { /* which point is bad, for the message */
        const float* q = c->points + 4 * (size_t)i;
        if (!isfinite(q[0]) || !isfinite(q[1]) || !isfinite(q[2]))
            return dynem__fail(a->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: point %u has a NaN or Inf coordinate", fn, i);
        if (!(q[3] >= 0 && q[3] <= 1))
            return dynem__fail(a->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: point %u confidence %g outside [0, 1]", fn, i,
                               (double)q[3]);
    }
    return DYNEM_OK;
}

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static const colour_slot* nearest_colour(const dynem_acquirer* a, double t)
{
    const colour_slot* best = NULL;
    double best_dt = 0;
    for (int i = 0; i < a->d.colour_buffer; ++i) {
        const colour_slot* s = &a->slots[i];
        if (!s->used) continue;
        double dt = fabs(s->timestamp - t);
        if (!best || dt < best_dt) best = s, best_dt = dt;
    }
    return best && best_dt <= a->d.max_colour_dt ? best : NULL;
}

/* Runs the stages on a validated frame; fills st. Returns whether it was accepted. */
static void run_stages(dynem_acquirer* a, const dynem_depth_frame* f, const colour_slot* col, dynem_frame_stats* st)
{
    const dynem_acquirer_desc* d = &a->d;
    const dynem_intrinsics* dk = &f->camera.intrinsics;
    double* ms = st->stage_ms;
    dynem__frame_geom g;
    dynem__frame_geom_make(f->camera.pose, col->pose, &g);

    double t0 = now_ms();
    dynem__rgbd_prepare_rays(&a->im, dk);
    st->placed = dynem__rgbd_build(&a->im, f->points, f->point_count, d->confidence_threshold, dk, &g, &col->img,
                                   &col->k);
    double t1 = now_ms();
    uint32_t exposed = 0, coloured = 0;
    st->reliable = dynem__label_reliable(&a->im, d->exposure_low, d->exposure_high, d->flatness_chi2,
                                         d->depth_noise_a, d->depth_noise_b, &exposed, &coloured);
    double t2 = now_ms();
    ms[DYNEM_ACQUIRE_STAGE_RGBD] = t1 - t0;
    ms[DYNEM_ACQUIRE_STAGE_RELIABILITY] = t2 - t1;
    if (st->placed == 0 || coloured == 0) {
        st->outcome = DYNEM_FRAME_EMPTY;
        return;
    }
    if (exposed < d->min_exposed_fraction * coloured) {
        st->outcome = DYNEM_FRAME_BADLY_EXPOSED;
        return;
    }
    st->filled = dynem__fill_holes(&a->im);
    dynem__rgbd_colour_filled(&a->im, &g, &col->img, &col->k);
    double t3 = now_ms();
    dynem__em_locate(&a->im, &a->em, &g);
    st->pairs = dynem__collect_pairs(&a->im, &a->em, d->pair_depth_diff, d->exposure_high);
    double t4 = now_ms();
    ms[DYNEM_ACQUIRE_STAGE_HOLES] = t3 - t2;
    ms[DYNEM_ACQUIRE_STAGE_PAIRS] = t4 - t3;

    float M[16], Minv[16];
    memcpy(M, a->M, sizeof M);
    memcpy(Minv, a->Minv, sizeof Minv);
    st->mse = -1;
    bool accept = true;
    if (d->colour_model == DYNEM_COLOUR_MODEL_NONE) {
        memcpy(M, identity, sizeof M);
        memcpy(Minv, identity, sizeof Minv);
    } else if (st->pairs >= (uint32_t)d->min_pairs) {
        double mse;
        if (d->colour_model == DYNEM_COLOUR_MODEL_DIAGONAL) {
            dynem__robust_gains(a->im.pairs, a->im.pair_count, a->M, M);
        } else {
            /* fit, then refit on the pairs within 3 RMS of the first fit: a few mismatched
             * pairs (colour edges, chroma subsampling, parallax) otherwise bias the matrix,
             * and the bias compounds through the EM frame after frame */
            dynem__pair_sums sums, inliers;
            dynem__pair_sums_inliers(a->im.pairs, a->im.pair_count, NULL, 0, &sums);
            dynem__solve_correction(&sums, d->colour_model, a->M, M, &mse);
            uint32_t n_in = dynem__pair_sums_inliers(a->im.pairs, a->im.pair_count, M,
                                                     (float)(ROBUST_K * ROBUST_K * 3 * mse) + 1e-7f, &inliers);
            if (n_in >= (uint32_t)d->min_pairs) dynem__solve_correction(&inliers, d->colour_model, a->M, M, &mse);
        }
        mse = dynem__pairs_mse(a->im.pairs, a->im.pair_count, M);
        st->mse = (float)mse;
        bool rejected = d->mse_gate == DYNEM_MSE_GATE_ABSOLUTE
                            ? mse > d->mse_threshold
                            : dynem__trimmed_relative_residual(a->im.pairs, a->im.pair_count, M) > d->mse_gate_factor;
        if (rejected) {
            st->outcome = DYNEM_FRAME_MSE_REJECTED, accept = false;
        } else if (!dynem__colour_inverse(M, Minv)) {
            st->outcome = DYNEM_FRAME_SINGULAR, accept = false;
        }
    }
    /* the RELATIVE gate's geometric test, also where too few pairs agree to fit at all */
    if (accept && d->colour_model != DYNEM_COLOUR_MODEL_NONE && d->mse_gate == DYNEM_MSE_GATE_RELATIVE &&
        dynem__depths_contradict_em(&a->im, d->min_pairs))
        st->outcome = DYNEM_FRAME_MSE_REJECTED, accept = false;
    double t5 = now_ms();
    ms[DYNEM_ACQUIRE_STAGE_COLOUR] = t5 - t4;
    if (!accept) return;
    set_correction(a, M, Minv);
    dynem__em_rules rules = {d->trusted_radius, d->removal_distance, d->depth_noise_a, d->depth_noise_b,
                             d->exposure_high, d->em_splat == DYNEM_EM_SPLAT_TRIANGLES};
    st->em_pixels_changed = dynem__em_update(&a->em, &a->im, M, &g, &rules);
    ms[DYNEM_ACQUIRE_STAGE_ENVMAP] = now_ms() - t5;
    st->accepted = 1;
    st->outcome = DYNEM_FRAME_ACCEPTED;
}

dynem_status dynem_acquirer_submit_depth(dynem_acquirer* a, const dynem_depth_frame* frame)
{
    dynem_depth_frame f;
    dynem_status status = check_depth(a, frame, &f);
    if (status != DYNEM_OK) return status;
    /* validated: from here on nothing fails */
    dynem_frame_stats st = {.struct_size = sizeof st, .index = a->frames, .timestamp = f.timestamp,
                            .colour_timestamp = -1, .points = f.point_count, .mse = -1};
    dynem__em_forget_changes(&a->em);
    const float* dev = &f.camera.pose[12];
    bool jump = false;
    if (a->have_prev_device) {
        float dx = dev[0] - a->prev_device[0], dy = dev[1] - a->prev_device[1], dz = dev[2] - a->prev_device[2];
        jump = sqrtf(dx * dx + dy * dy + dz * dz) > a->d.max_pose_jump;
    }
    memcpy(a->prev_device, dev, sizeof a->prev_device);
    a->have_prev_device = true;
    const colour_slot* col = nearest_colour(a, f.timestamp);
    if (col) st.colour_timestamp = col->timestamp;
    if (jump) st.outcome = DYNEM_FRAME_POSE_JUMP;
    else if (f.point_count == 0) st.outcome = DYNEM_FRAME_EMPTY;
    else if (!col) st.outcome = DYNEM_FRAME_NO_COLOUR;
    else run_stages(a, &f, col, &st);
    st.correction = a->correction;
    a->stats = st;
    a->have_stats = true;
    a->frames++;
    if (!st.accepted) dynem__logf(a->ctx, DYNEM_LOG_DEBUG, "depth frame %u not projected: %s", st.index,
                                  dynem_frame_outcome_string(st.outcome));
    return DYNEM_OK;
}

/* ---------------------------------------------------------------- state */

/* An EM origin: finite, each |component| ≤ 1e6 m. */
static bool origin_ok(const float o[3])
{
    return isfinite(o[0]) && isfinite(o[1]) && isfinite(o[2]) && fabsf(o[0]) <= 1e6f && fabsf(o[1]) <= 1e6f &&
           fabsf(o[2]) <= 1e6f;
}

dynem_status dynem_acquirer_set_origin(dynem_acquirer* a, const float origin[3])
{
    if (!a) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_acquirer_set_origin: acquirer is NULL");
    if (!origin) return dynem__fail(a->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_acquirer_set_origin: origin is NULL");
    if (!origin_ok(origin))
        return dynem__fail(a->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_acquirer_set_origin: origin is not finite");
    dynem__em_clear(&a->em);
    memcpy(a->em.origin, origin, sizeof a->em.origin);
    return DYNEM_OK;
}

/* The first texel of em that set_em refuses (−1: none); *why: the reason. */
static long em_problem(const dynem_em_view* em, const char** why)
{
    size_t n = (size_t)em->width * em->height;
    for (size_t i = 0; i < n; ++i) {
        if (!em->known[i]) continue;
        const float* c = em->colour + 3 * i;
        float d = em->depth[i];
        if (!(c[0] >= 0.0f && c[0] <= FLT_MAX && c[1] >= 0.0f && c[1] <= FLT_MAX && c[2] >= 0.0f && c[2] <= FLT_MAX))
            return *why = "colour is negative or not finite", (long)i;
        if (!(d > 0.0f && d <= FLT_MAX)) return *why = "depth is not finite and > 0", (long)i;
    }
    return -1;
}

dynem_status dynem_acquirer_set_em(dynem_acquirer* a, const dynem_em_view* em)
{
    const char* fn = "dynem_acquirer_set_em";
    if (!a || !em || !em->colour || !em->depth || !em->known)
        return dynem__fail(a ? a->ctx : NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    if (em->width != a->em.width || em->height != a->em.height)
        return dynem__fail(a->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: the EM is %dx%d, the acquirer's %dx%d", fn,
                           em->width, em->height, a->em.width, a->em.height);
    if (!origin_ok(em->origin))
        return dynem__fail(a->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: origin is not finite (or beyond 1e6 m)", fn);
    const char* why = NULL;
    long bad = em_problem(em, &why);
    if (bad >= 0)
        return dynem__fail(a->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: known texel %ld (u %ld, v %ld): %s", fn, bad,
                           bad % em->width, bad / em->width, why);
    if (em->colour == a->em.colour) return DYNEM_OK; /* its own view, unchanged (contract) */
    dynem__em* e = &a->em;
    size_t n = (size_t)e->width * e->height;
    uint32_t known = 0;
    for (size_t i = 0; i < n; ++i) {
        int k = em->known[i] != 0;
        e->known[i] = (uint8_t)k, known += (uint32_t)k;
        e->depth[i] = k ? em->depth[i] : 0.0f;
        for (int c = 0; c < 3; ++c) e->colour[3 * i + c] = k ? em->colour[3 * i + c] : 0.0f;
    }
    memset(e->written, 0, (n + 63) / 64 * sizeof(uint64_t));
    e->changed_count = 0;
    e->known_count = known;
    memcpy(e->origin, em->origin, sizeof e->origin);
    return DYNEM_OK;
}

void dynem__acquirer_get_state(const dynem_acquirer* a, dynem__acquirer_state* out)
{
    memcpy(out->M, a->M, sizeof out->M);
    memcpy(out->Minv, a->Minv, sizeof out->Minv);
    out->frames = a->frames;
    out->have_prev_device = a->have_prev_device;
    memcpy(out->prev_device, a->prev_device, sizeof out->prev_device);
}

void dynem__acquirer_set_state(dynem_acquirer* a, const dynem__acquirer_state* st)
{
    set_correction(a, st->M, st->Minv);
    a->frames = st->frames;
    for (int i = 0; i < MAX_COLOUR_SLOTS; ++i) a->slots[i].used = false; /* frames of another time */
    a->have_prev_device = st->have_prev_device != 0;
    memcpy(a->prev_device, st->prev_device, sizeof a->prev_device);
}

void dynem_acquirer_reset(dynem_acquirer* a)
{
    if (!a) return;
    dynem__em_clear(&a->em);
    for (int i = 0; i < MAX_COLOUR_SLOTS; ++i) a->slots[i].used = false;
    set_correction(a, identity, identity);
    a->have_stats = false;
    a->have_prev_device = false;
    a->frames = 0;
}

dynem_status dynem_acquirer_em(const dynem_acquirer* a, dynem_em_view* out)
{
    if (!a || !out) return dynem__fail(a ? a->ctx : NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_acquirer_em: NULL argument");
    *out = (dynem_em_view){.width = a->em.width, .height = a->em.height, .colour = a->em.colour,
                           .depth = a->em.depth, .known = a->em.known, .known_count = a->em.known_count};
    memcpy(out->origin, a->em.origin, sizeof out->origin);
    return DYNEM_OK;
}

dynem_status dynem_acquirer_correction(const dynem_acquirer* a, dynem_colour_correction* out)
{
    if (!a) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_acquirer_correction: acquirer is NULL");
    if (!out) return dynem__fail(a->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_acquirer_correction: out is NULL");
    *out = a->correction;
    return DYNEM_OK;
}

dynem_status dynem_acquirer_last_stats(const dynem_acquirer* a, dynem_frame_stats* out)
{
    if (!a || !out) return dynem__fail(a ? a->ctx : NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_acquirer_last_stats: NULL argument");
    size_t n;
    dynem_status st = dynem__caller_struct_size(a->ctx, out, sizeof *out, "dynem_frame_stats", &n);
    if (st != DYNEM_OK) return st;
    if (!a->have_stats) return dynem__fail(a->ctx, DYNEM_ERROR_NO_DATA, "dynem_acquirer_last_stats: no depth frame yet");
    memcpy(out, &a->stats, n);
    out->struct_size = (uint32_t)n;
    return DYNEM_OK;
}

void dynem__acquirer_depth_size(const dynem_acquirer* a, int* width, int* height)
{
    *width = a->d.depth_width, *height = a->d.depth_height;
}

dynem_context* dynem__acquirer_context(const dynem_acquirer* a) { return a->ctx; }

float* dynem__acquirer_point_scratch(dynem_acquirer* a)
{
    const size_t w = (size_t)a->d.depth_width, h = (size_t)a->d.depth_height;
    if (!a->image_points) a->image_points = malloc((4 * w * h + w + h) * sizeof(float));
    return a->image_points;
}

const uint32_t* dynem__acquirer_changed_texels(const dynem_acquirer* a, uint32_t* count)
{
    *count = a->em.changed_count;
    return a->em.changed;
}

dynem_status dynem_acquirer_changed_texels(const dynem_acquirer* a, const uint32_t** texels, uint32_t* count)
{
    if (!a || !texels || !count)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_acquirer_changed_texels: NULL argument");
    *texels = dynem__acquirer_changed_texels(a, count);
    return DYNEM_OK;
}

