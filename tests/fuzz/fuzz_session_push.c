/* fuzz_session_push.c — the session's producer API (dynem/session.h, dynem/acquire.h) driven
 * by a little script: the input's first bytes pick a small synchronous session (so every
 * push does its work at once, deterministically), the rest is a list of operations —
 * colour pushes (NV21, RGBA8, YUV_420_888 planar / semi-planar / interleaved views, any
 * size, stride and chroma pixel stride), point-cloud pushes (any count, NaN/Inf/1e30
 * coordinates and confidences), depth-image pushes (the three depth and two confidence
 * formats, strides, units), poses, intrinsics, distortion, timestamps (in any order),
 * wrong struct sizes, set_origin, reset, object moves, flush, save/load, snapshot reads.
 *
 * Buffers always hold what the declared size and strides promise (the API cannot check
 * pointer sizes), except for frames that must be refused before anything is read: a side
 * outside what the library accepts (0, 1, 16385, 65535, INT_MAX, negative, w·h overflow)
 * or more than 2^26 points come with a 64-byte buffer, so a missed check reads past it
 * and ASan reports it. Declared sizes up to 64 × 64 (and k × the RGB-D size) are real.
 *
 * Checked besides "no crash, no leak, no UB": a failed call leaves a message
 * (dynem_last_error) and does not publish (lighting version unchanged); a published
 * snapshot is finite (SH, correction) and internally consistent (bands, checksum via the
 * library's own reader); world_sh of a snapshot succeeds. */
#include "dynem/session.h"
#include "fuzz_limits.h"

#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define MAX_OPS 48
#define SMALL_SIDE 64 /* real buffers up to this side */
#define POINTS_MAX 1024
#define TRAP_BYTES 64 /* the buffer given with a size that must be refused */

typedef struct script {
    const uint8_t* p;
    size_t left;
} script;

static uint8_t next_byte(script* s)
{
    if (!s->left) return 0;
    --s->left;
    return *s->p++;
}

static uint32_t next_u32(script* s)
{
    uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v = v << 8 | next_byte(s);
    return v;
}

/* A float, mostly from a table of the values that break arithmetic. */
static float next_float(script* s, float typical_lo, float typical_hi)
{
    static const float special[] = {0.f, 1.f, -1.f, NAN, INFINITY, -INFINITY, 1e30f, -1e30f, 1e-30f, FLT_MAX,
                                    -FLT_MAX, FLT_MIN, 1e-7f, 0.5f, 1e6f, 1.000001e6f};
    uint8_t k = next_byte(s);
    if (k < 128) return typical_lo + (typical_hi - typical_lo) * (float)next_byte(s) / 255.f;
    if (k < 128 + 16 * 7) return special[(k - 128) % 16];
    uint32_t bits = next_u32(s);
    float f;
    memcpy(&f, &bits, sizeof f);
    return f;
}

static double next_time(script* s, double* clock)
{
    uint8_t k = next_byte(s);
    if (k < 160) return *clock += (double)next_byte(s) / 256.0; /* forward, 0 … 1 s */
    if (k < 200) return *clock -= (double)next_byte(s) / 64.0;  /* backwards */
    if (k < 220) return *clock;                                   /* repeated */
    return next_float(s, -1e9f, 1e9f);                            /* anything, NaN included */
}

/* A side: small and real (the buffer matches), or one the library must refuse. */
static int next_side(script* s, bool* real)
{
    static const int refused[] = {0, 1, -1, -2, 16385, 65535, 65536, INT_MAX, INT_MIN, 46341, 1 << 20};
    uint8_t k = next_byte(s);
    *real = k < 224;
    if (*real) return 2 + k % (SMALL_SIDE - 1); /* 2 … 64 */
    return refused[k % (sizeof refused / sizeof refused[0])];
}

/* A row stride for rows of `row` bytes: 0 (tight), a little longer, shorter, negative. */
static int next_stride(script* s, int row)
{
    uint8_t k = next_byte(s);
    if (k < 96) return 0;
    if (k < 192) return row + k % 17;
    if (k < 224) return row - 1 - k % 4;
    return -(int)(1 + k % 8);
}

static void fill(script* s, uint8_t* p, size_t n)
{
    uint8_t a = next_byte(s), b = next_byte(s) | 1;
    for (size_t i = 0; i < n; ++i) p[i] = (uint8_t)(a + b * i + (i >> 5) * 37);
}

/* Pose: a valid rigid one from a quaternion and a translation, or raw floats. */
static void next_pose(script* s, float m[16])
{
    uint8_t k = next_byte(s);
    if (k < 200) {
        float q[4], t[3], n = 0;
        for (int i = 0; i < 4; ++i) q[i] = (float)next_byte(s) - 127.5f, n += q[i] * q[i];
        n = sqrtf(n);
        for (int i = 0; i < 4; ++i) q[i] /= n;
        for (int i = 0; i < 3; ++i) t[i] = k < 180 ? ((float)next_byte(s) - 128) / 64 : next_float(s, -3, 3);
        const float x = q[0], y = q[1], z = q[2], w = q[3];
        const float r[16] = {1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w), 0,
                             2 * (x * y - z * w), 1 - 2 * (x * x + z * z), 2 * (y * z + x * w), 0,
                             2 * (x * z + y * w), 2 * (y * z - x * w), 1 - 2 * (x * x + y * y), 0,
                             t[0], t[1], t[2], 1};
        memcpy(m, r, sizeof r);
    } else {
        for (int i = 0; i < 16; ++i) m[i] = next_float(s, -1, 1);
    }
}

static void next_intrinsics(script* s, int w, int h, dynem_intrinsics* k)
{
    const float side = (float)(w > 0 && w < 100000 ? w : 64), hside = (float)(h > 0 && h < 100000 ? h : 48);
    *k = (dynem_intrinsics){.fx = next_float(s, 0.3f * side, 2 * side), .fy = next_float(s, 0.3f * side, 2 * side),
                            .cx = next_float(s, 0, side), .cy = next_float(s, 0, hside)};
    uint8_t d = next_byte(s);
    if (d >= 192) {
        k->distortion_count = d % 7; /* 0, 3 and 5 are valid */
        for (int i = 0; i < 5; ++i) k->distortion[i] = next_float(s, -0.3f, 0.3f);
    }
}

static void next_camera(script* s, int w, int h, dynem_camera* c)
{
    c->width = w, c->height = h;
    next_intrinsics(s, w, h, &c->intrinsics);
    next_pose(s, c->pose);
}

static uint32_t next_struct_size(script* s, uint32_t size)
{
    uint8_t k = next_byte(s);
    if (k < 232) return k & 1 ? size : 0;
    static const int delta[] = {-4, 4, -8, 8, 1 - (int)sizeof(uint32_t)};
    if (k < 237) return (uint32_t)((int)size + delta[k - 232]);
    return k & 1 ? 1 : 0xffffffffu;
}

/* ---- the state the checks compare against ----------------------------------------- */

typedef struct fuzz_state {
    dynem_context* ctx;
    dynem_session* session;
    double clock;
    int depth_w, depth_h;
    char state_path[256];
} fuzz_state;

static uint64_t published_version(const fuzz_state* f)
{
    dynem_session_lighting l = {.struct_size = sizeof l};
    return dynem_session_lighting_get(f->session, &l) == DYNEM_OK ? l.version : 0;
}

static void check_failure_leaves_message(dynem_status st)
{
    if (st == DYNEM_OK) return;
    const char* m = dynem_last_error();
    FUZZ_REQUIRE(m && *m); /* every failure says why */
}

/* The result of a producer call: a failure must not publish. */
static void check_call(const fuzz_state* f, uint64_t version_before, dynem_status st)
{
    check_failure_leaves_message(st);
    if (st != DYNEM_OK && published_version(f) != version_before)
        fprintf(stderr, "fuzz_session_push: status %d (%s) and lighting was published\n", (int)st, dynem_last_error());
    FUZZ_REQUIRE(st == DYNEM_OK || published_version(f) == version_before); /* a failure publishes nothing */
}

static bool all_finite(const float* v, int n)
{
    for (int i = 0; i < n; ++i)
        if (!isfinite(v[i])) return false;
    return true;
}

static void read_snapshot(const fuzz_state* f)
{
    dynem_session_lighting l = {.struct_size = sizeof l};
    dynem_status st = dynem_session_lighting_get(f->session, &l);
    if (st == DYNEM_ERROR_NO_DATA) return;
    FUZZ_REQUIRE(st == DYNEM_OK);
    FUZZ_REQUIRE(l.bands >= 1 && l.bands <= DYNEM_SH_MAX_BANDS && l.shade_bands >= 1 && l.shade_bands <= l.bands);
    FUZZ_REQUIRE(all_finite(&l.sh[0][0], 3 * l.bands * l.bands));
    FUZZ_REQUIRE(all_finite(l.correction.matrix, 12) && all_finite(l.correction.inverse, 12));
    FUZZ_REQUIRE(all_finite(l.em_origin, 3) && all_finite(l.lighting_origin, 3));
    float world[DYNEM_SH_MAX_COEFFS][3];
    FUZZ_REQUIRE(dynem_session_lighting_world_sh(&l, world) == DYNEM_OK);
}

/* ---- operations --------------------------------------------------------------------- */

static void op_colour(fuzz_state* f, script* s)
{
    static const dynem_pixel_format formats[] = {DYNEM_PIXEL_NV21, DYNEM_PIXEL_RGBA8, DYNEM_PIXEL_YUV420,
                                                 DYNEM_PIXEL_NV21, DYNEM_PIXEL_YUV420, 0, 4, -1};
    dynem_colour_frame c = {0};
    c.format = formats[next_byte(s) % 8];
    bool real_w, real_h;
    const int w = next_side(s, &real_w), h = next_side(s, &real_h);
    const bool real = real_w && real_h;
    next_camera(s, w, h, &c.camera);
    c.timestamp = next_time(s, &f->clock);
    c.struct_size = next_struct_size(s, sizeof c);
    uint8_t* buffers[3] = {0};
    if (!real) {
        for (int p = 0; p < 3; ++p) buffers[p] = calloc(1, TRAP_BYTES), c.planes[p] = buffers[p];
        c.chroma_pixel_stride = next_byte(s) % 3;
    } else {
        const bool rgba = c.format == DYNEM_PIXEL_RGBA8;
        const int row0 = rgba ? 4 * w : w;
        c.strides[0] = next_stride(s, row0);
        const int s0 = c.strides[0] > 0 ? c.strides[0] : row0;
        size_t n0 = (size_t)s0 * (size_t)(h - 1) + (size_t)row0;
        buffers[0] = malloc(n0);
        fill(s, buffers[0], n0);
        c.planes[0] = buffers[0];
        const int ch = h / 2 > 0 ? h / 2 : 1, half = w / 2 > 0 ? w / 2 : 1;
        if (c.format == DYNEM_PIXEL_YUV420) {
            uint8_t layout = next_byte(s);
            c.chroma_pixel_stride = layout % 4; /* 0 = 1, 3 is refused */
            const int ps = c.chroma_pixel_stride ? c.chroma_pixel_stride : 1, crow = (half - 1) * ps + 1;
            c.strides[1] = next_stride(s, crow), c.strides[2] = (layout & 4) ? c.strides[1] : next_stride(s, crow);
            const int s1 = c.strides[1] > 0 ? c.strides[1] : ps * half, s2 = c.strides[2] > 0 ? c.strides[2] : ps * half;
            if ((layout & 8) && ps == 2 && s1 == s2) {
                /* Android's semi-planar layout: U and V are views into one interleaved buffer */
                size_t n = (size_t)s1 * (size_t)(ch - 1) + (size_t)crow + 1;
                buffers[1] = malloc(n);
                fill(s, buffers[1], n);
                c.planes[1] = buffers[1], c.planes[2] = buffers[1] + 1;
            } else {
                for (int p = 1; p <= 2; ++p) {
                    const int sp = p == 1 ? s1 : s2;
                    size_t n = (size_t)sp * (size_t)(ch - 1) + (size_t)crow;
                    buffers[p] = malloc(n);
                    fill(s, buffers[p], n);
                    c.planes[p] = buffers[p];
                }
            }
        } else if (c.format != DYNEM_PIXEL_RGBA8) {
            c.strides[1] = next_stride(s, w);
            const int s1 = c.strides[1] > 0 ? c.strides[1] : w;
            size_t n = (size_t)s1 * (size_t)(ch - 1) + (size_t)w;
            buffers[1] = malloc(n);
            fill(s, buffers[1], n);
            c.planes[1] = buffers[1];
        }
        if (next_byte(s) >= 250) c.planes[next_byte(s) % 3] = NULL;
    }
    uint64_t v = published_version(f);
    check_call(f, v, dynem_session_push_colour(f->session, &c));
    if (real && next_byte(s) >= 224) { /* the library's own converter reads the same frame */
        uint8_t* rgba = malloc((size_t)w * (size_t)h * 4);
        check_failure_leaves_message(dynem_colour_frame_to_rgba8(&c, rgba));
        free(rgba);
    }
    for (int p = 0; p < 3; ++p) free(buffers[p]);
}

static void op_points(fuzz_state* f, script* s)
{
    dynem_depth_frame d = {0};
    uint8_t k = next_byte(s);
    float* pts = NULL;
    if (k < 240) {
        d.point_count = (uint32_t)(k < 200 ? next_byte(s) * 4 % POINTS_MAX : next_u32(s) % POINTS_MAX);
        pts = malloc(16 * (size_t)d.point_count + 16);
        const float zlo = 0.1f, zhi = 6;
        for (uint32_t i = 0; i < d.point_count; ++i) {
            /* one script byte per point for speed: the rest follow a grid through the image */
            uint8_t mode = next_byte(s);
            const float z = mode < 200 ? zlo + (zhi - zlo) * (float)(mode % 64) / 63.f : next_float(s, zlo, zhi);
            const float gx = (float)(i % 16) / 8.f - 1, gy = (float)(i / 16 % 16) / 8.f - 1;
            pts[4 * i + 0] = mode < 240 ? gx * z * 0.6f : next_float(s, -2, 2);
            pts[4 * i + 1] = mode < 240 ? gy * z * 0.45f : next_float(s, -2, 2);
            pts[4 * i + 2] = z;
            pts[4 * i + 3] = mode < 248 ? 1.f : next_float(s, 0, 1);
        }
    } else { /* more than the library takes, with a trap buffer (or NULL) */
        static const uint32_t counts[] = {(1u << 26) + 1, UINT32_MAX, 1u << 31, (1u << 26) + 4};
        d.point_count = counts[k % 4];
        pts = k & 4 ? NULL : calloc(1, TRAP_BYTES);
    }
    d.points = pts;
    uint8_t size_mode = next_byte(s);
    int w = size_mode < 128 ? 0 : f->depth_w, h = size_mode < 128 ? 0 : f->depth_h;
    if (size_mode >= 240) w = f->depth_w + 1, h = size_mode & 1 ? -1 : f->depth_h;
    next_camera(s, w ? w : f->depth_w, h ? h : f->depth_h, &d.camera);
    d.camera.width = w, d.camera.height = h;
    d.timestamp = next_time(s, &f->clock);
    d.struct_size = next_struct_size(s, sizeof d);
    uint64_t v = published_version(f);
    check_call(f, v, dynem_session_push_depth(f->session, &d));
    free(pts);
}

static void op_depth_image(fuzz_state* f, script* s)
{
    static const dynem_depth_format formats[] = {DYNEM_DEPTH_UINT16, DYNEM_DEPTH_FLOAT32, DYNEM_DEPTH_ANDROID_DEPTH16,
                                                 DYNEM_DEPTH_UINT16, 0, 7};
    static const float units[] = {0, 1000, 5000, 1, 1e6f, 0.5f, 2e6f, NAN, -1000, INFINITY};
    dynem_depth_image im = {0};
    im.format = formats[next_byte(s) % 6];
    im.units_per_metre = units[next_byte(s) % 10];
    uint8_t size_mode = next_byte(s);
    bool real = true;
    int w, h;
    if (size_mode < 160) { /* k × the RGB-D size, as the contract asks */
        const int kk = 1 + size_mode % 3;
        w = kk * f->depth_w, h = kk * f->depth_h;
    } else if (size_mode < 224) {
        bool rw, rh;
        w = next_side(s, &rw), h = next_side(s, &rh);
        real = rw && rh;
    } else {
        static const int huge[][2] = {{65535, 65535}, {46341, 46341}, {INT_MAX, 2}, {0, 0}, {-4, 4}, {16385, 3}};
        w = huge[size_mode % 6][0], h = huge[size_mode % 6][1];
        real = false;
    }
    next_camera(s, w, h, &im.camera);
    if (next_byte(s) < 224) im.camera.intrinsics.distortion_count = 0; /* pinhole, as required */
    im.timestamp = next_time(s, &f->clock);
    im.struct_size = next_struct_size(s, sizeof im);
    const int bpp = im.format == DYNEM_DEPTH_FLOAT32 ? 4 : 2;
    void* depth = NULL;
    uint8_t* conf = NULL;
    uint8_t cf = next_byte(s);
    im.confidence_format = cf < 128 ? DYNEM_CONFIDENCE_NONE : cf < 192 ? DYNEM_CONFIDENCE_UINT8 :
                           cf < 250 ? DYNEM_CONFIDENCE_LEVELS : (dynem_confidence_format)(cf % 5 + 3);
    if (!real) {
        depth = calloc(1, TRAP_BYTES);
        if (im.confidence_format != DYNEM_CONFIDENCE_NONE) conf = calloc(1, TRAP_BYTES);
    } else {
        im.depth_stride = next_stride(s, bpp * w);
        const int ds = im.depth_stride > 0 ? im.depth_stride : bpp * w;
        size_t n = (size_t)ds * (size_t)(h - 1) + (size_t)(bpp * w);
        depth = malloc(n);
        uint8_t pattern = next_byte(s);
        if (im.format == DYNEM_DEPTH_FLOAT32 && pattern < 200) {
            for (int y = 0; y < h; ++y)
                for (int x = 0; x < w; ++x) {
                    /* a smooth slanted plane (one surface the EM takes), or any value */
                    float z = pattern < 100 ? 1.0f + (float)pattern / 50.f + 0.01f * (float)(x + y)
                                            : next_float(s, 0.1f, 6);
                    memcpy((uint8_t*)depth + (size_t)y * ds + 4 * x, &z, 4);
                }
        } else if (bpp == 2 && pattern < 200) {
            const int scale = im.format == DYNEM_DEPTH_UINT16 ? 1000 : 1;
            for (int y = 0; y < h; ++y)
                for (int x = 0; x < w; ++x) {
                    uint16_t z = (uint16_t)((1000 + 20 * pattern + 10 * (x + y)) * scale / 1000);
                    if (im.format == DYNEM_DEPTH_ANDROID_DEPTH16) z = (uint16_t)((z & 0x1fff) | (pattern & 7) << 13);
                    memcpy((uint8_t*)depth + (size_t)y * ds + 2 * x, &z, 2);
                }
        } else {
            fill(s, depth, n);
        }
        if (im.confidence_format != DYNEM_CONFIDENCE_NONE || next_byte(s) >= 240) {
            im.confidence_stride = next_stride(s, w);
            const int cs = im.confidence_stride > 0 ? im.confidence_stride : w;
            size_t cn = (size_t)cs * (size_t)(h - 1) + (size_t)w;
            conf = malloc(cn);
            fill(s, conf, cn);
            if (im.confidence_format == DYNEM_CONFIDENCE_LEVELS && next_byte(s) < 200)
                for (size_t i = 0; i < cn; ++i) conf[i] %= 3;
        }
    }
    im.depth = next_byte(s) >= 252 ? NULL : depth;
    im.confidence = conf;
    uint64_t v = published_version(f);
    check_call(f, v, dynem_session_push_depth_image(f->session, &im));
    free(depth);
    free(conf);
}

static void next_position(script* s, float p[3])
{
    for (int i = 0; i < 3; ++i) p[i] = next_float(s, -2, 2);
}

static void op_origin(fuzz_state* f, script* s)
{
    float o[3];
    next_position(s, o);
    uint64_t v = published_version(f);
    check_call(f, v, dynem_session_set_origin(f->session, next_byte(s) < 250 ? o : NULL));
}

static void op_object(fuzz_state* f, script* s)
{
    float o[3];
    next_position(s, o);
    uint8_t k = next_byte(s);
    const dynem_object_move mode = k < 120 ? DYNEM_MOVE_TEMPORARY : k < 240 ? DYNEM_MOVE_PERMANENT
                                                                            : (dynem_object_move)(k % 4 + 2);
    uint64_t v = published_version(f);
    check_call(f, v, dynem_session_set_object_position(f->session, next_byte(s) < 224 ? o : NULL, mode));
}

static void op_save_load(fuzz_state* f, script* s)
{
    uint64_t v = published_version(f);
    dynem_status st = dynem_session_save(f->session, f->state_path);
    check_call(f, v, st);
    if (st == DYNEM_OK && next_byte(s) < 128) {
        v = published_version(f);
        check_call(f, v, dynem_session_load(f->session, f->state_path));
    }
    unlink(f->state_path);
}

static void op_stats(fuzz_state* f, script* s)
{
    dynem_session_stats st = {.struct_size = next_byte(s) < 250 ? sizeof st : 3};
    check_failure_leaves_message(dynem_session_stats_get(f->session, &st));
}

static void run_op(fuzz_state* f, script* s, uint8_t op)
{
    switch (op % 12) {
    case 0: case 1: case 2: op_colour(f, s); break;
    case 3: case 4: op_points(f, s); break;
    case 5: case 6: op_depth_image(f, s); break;
    case 7: op_origin(f, s); break;
    case 8: check_failure_leaves_message(next_byte(s) < 200 ? dynem_session_flush(f->session)
                                                             : dynem_session_reset(f->session)); break;
    case 9: op_object(f, s); break;
    case 10: read_snapshot(f), op_stats(f, s); break;
    case 11: if (next_byte(s) < 32) op_save_load(f, s); else read_snapshot(f); break;
    }
}

/* ---- the session -------------------------------------------------------------------- */

static dynem_status create_session(fuzz_state* f, script* s)
{
    dynem_session_desc d = {.struct_size = sizeof d, .synchronous = 1};
    static const int depth_sizes[][2] = {{8, 6}, {4, 3}, {16, 12}, {3, 3}, {12, 16}, {2, 2}};
    static const int em_sizes[][2] = {{64, 32}, {32, 16}, {128, 64}, {4, 2}, {48, 32}};
    uint8_t k = next_byte(s);
    f->depth_w = d.acquirer.depth_width = depth_sizes[k % 6][0];
    f->depth_h = d.acquirer.depth_height = depth_sizes[k % 6][1];
    k = next_byte(s);
    d.acquirer.em_width = em_sizes[k % 5][0], d.acquirer.em_height = em_sizes[k % 5][1];
    k = next_byte(s);
    d.acquirer.em_splat = (dynem_em_splat)(k % 3);
    d.acquirer.colour_model = (dynem_colour_model)(k / 3 % 5);
    d.acquirer.mse_gate = (dynem_mse_gate)(k / 15 % 3);
    d.acquirer.min_pairs = k >= 240 ? 1 : 0;
    d.acquirer.colour_buffer = next_byte(s) % 5; /* 0 = default */
    if (next_byte(s) >= 200) for (int i = 0; i < 3; ++i) d.acquirer.origin[i] = next_float(s, -1, 1);
    k = next_byte(s);
    d.bands = k % 7; /* 0 = 5; 6 bands at most here for speed */
    d.band_tolerance = k >= 224 ? 0.05 : 0;
    d.window = (dynem_sh_window_kind)(next_byte(s) % 4);
    k = next_byte(s);
    static const int levels[] = {0, 1, 2, 4, 8, 3};
    d.sh_level = levels[k % 6];
    d.translate_operator = (dynem_translate_operator)(k / 6 % 2);
    d.translate_period = k >= 250 ? -1 : 0;
    if (next_byte(s) >= 128) for (int i = 0; i < 3; ++i) d.up[i] = next_float(s, -1, 1);
    d.unseen = (dynem_sh_unseen)(next_byte(s) % 5);
    dynem_status st = dynem_session_create(f->ctx, &d, &f->session);
    check_failure_leaves_message(st);
    return st;
}

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size)
{
    static dynem_context* ctx;
    static char state_path[256];
    if (!ctx) FUZZ_REQUIRE(dynem_context_create(NULL, &ctx) == DYNEM_OK);
    if (!state_path[0]) {
        /* tmpfs where there is one: save is atomic (fsync + rename), on a disk that costs
         * milliseconds per save and makes the disk, not the code, the fuzzer's bottleneck */
        const char* tmp = getenv("TMPDIR");
        if (!tmp || !*tmp) tmp = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
        snprintf(state_path, sizeof state_path, "%s/dynem-fuzz-session-%ld.exr", tmp, (long)getpid());
    }
    script s = {data, size};
    fuzz_state f = {.ctx = ctx, .clock = 100};
    memcpy(f.state_path, state_path, sizeof state_path);
    if (create_session(&f, &s) != DYNEM_OK) return 0;
    for (int i = 0; i < MAX_OPS && s.left; ++i) run_op(&f, &s, next_byte(&s));
    read_snapshot(&f);
    dynem_session_destroy(f.session);
    return 0;
}
