/* test_depth_image.c — depth as AR SDKs deliver it (dynem_depth_image) and YUV_420_888
 * colour (DYNEM_PIXEL_YUV420), through the acquirer and the session:
 *  - 7-Scenes frames (../shared/data; skipped when absent) pushed as DEPTH16 images give
 *    the EM and SH of the same frames pushed as point clouds made here (every 2nd pixel);
 *  - ARKit-style float32 depth of an analytic box room with a 0/1/2 confidence map and
 *    invalid pixels (0, NaN, negative, Inf), at k = 1 and k = 2: the point and placed
 *    counts against an independent count, and the EM against a point cloud built here;
 *  - YUV_420_888 (semi-planar views into one interleaved buffer with padded rows, and
 *    planar) against NV21 of the same picture: the same stats, EM and RGBA;
 *  - Android DEPTH16 confidence bits against an independent decoding;
 *  - bad input: INVALID_ARGUMENT with the EM and last stats unchanged; the session's
 *    push-time refusals in both modes. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dynem/session.h"
#include "scenes.h"
#include "synth.h"

enum { EMW = 512, EMH = 256 };

/* ---------------------------------------------------------------- helpers */

static dynem_context* context(void)
{
    dynem_context* ctx = NULL;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    return ctx;
}

static dynem_acquirer* acquirer_new(dynem_context* ctx, int dw, int dh, float threshold, const float origin[3])
{
    dynem_acquirer_desc d = {.struct_size = sizeof d, .depth_width = dw, .depth_height = dh, .em_width = EMW,
                             .em_height = EMH, .confidence_threshold = threshold};
    memcpy(d.origin, origin, sizeof d.origin);
    dynem_acquirer* a = NULL;
    assert_int_equal(dynem_acquirer_create(ctx, &d, &a), DYNEM_OK);
    return a;
}

static void expect_same_em(const dynem_acquirer* a, const dynem_acquirer* b)
{
    dynem_em_view x, y;
    assert_int_equal(dynem_acquirer_em(a, &x), DYNEM_OK);
    assert_int_equal(dynem_acquirer_em(b, &y), DYNEM_OK);
    const size_t n = (size_t)x.width * x.height;
    assert_int_equal(x.width, y.width);
    assert_int_equal(x.known_count, y.known_count);
    assert_memory_equal(x.colour, y.colour, n * 3 * sizeof(float));
    assert_memory_equal(x.depth, y.depth, n * sizeof(float));
    assert_memory_equal(x.known, y.known, n);
}

/* Everything in the stats but the timings. */
static void expect_same_stats(const dynem_acquirer* a, const dynem_acquirer* b)
{
    dynem_frame_stats x = {.struct_size = sizeof x}, y = {.struct_size = sizeof y};
    assert_int_equal(dynem_acquirer_last_stats(a, &x), DYNEM_OK);
    assert_int_equal(dynem_acquirer_last_stats(b, &y), DYNEM_OK);
    assert_int_equal(x.index, y.index);
    assert_int_equal(x.points, y.points);
    assert_int_equal(x.placed, y.placed);
    assert_int_equal(x.reliable, y.reliable);
    assert_int_equal(x.filled, y.filled);
    assert_int_equal(x.pairs, y.pairs);
    assert_memory_equal(&x.mse, &y.mse, sizeof x.mse);
    assert_int_equal(x.accepted, y.accepted);
    assert_int_equal(x.outcome, y.outcome);
    assert_int_equal(x.em_pixels_changed, y.em_pixels_changed);
    assert_memory_equal(&x.correction, &y.correction, sizeof x.correction);
}

static dynem_frame_stats last_stats(const dynem_acquirer* a)
{
    dynem_frame_stats st = {.struct_size = sizeof st};
    assert_int_equal(dynem_acquirer_last_stats(a, &st), DYNEM_OK);
    return st;
}

/* A yaw rotation about +Y by `deg` at t (column-major camera → world). */
static void yaw_pose(float pose[16], double deg, float tx, float ty, float tz)
{
    const double r = deg * 3.14159265358979323846 / 180;
    const float c = (float)cos(r), s = (float)sin(r);
    const float m[16] = {c, 0, -s, 0, 0, 1, 0, 0, s, 0, c, 0, tx, ty, tz, 1};
    memcpy(pose, m, sizeof m);
}

/* ---------------------------------------------------------------- an analytic room */

/* A box room (world metres): x ∈ [−2, 2], y ∈ [−1.4, 1.6], z ∈ [−2.5, 3]. For a ray
 * o + t·d from inside, the t of the wall it hits; d = R·(x', y', 1) makes t the depth
 * along the camera's optical axis. */
static double room_hit(const double o[3], const double d[3], double p[3])
{
    static const double lo[3] = {-2, -1.4, -2.5}, hi[3] = {2, 1.6, 3};
    double t = INFINITY;
    for (int a = 0; a < 3; ++a) {
        if (d[a] > 0) t = fmin(t, (hi[a] - o[a]) / d[a]);
        if (d[a] < 0) t = fmin(t, (lo[a] - o[a]) / d[a]);
    }
    for (int a = 0; a < 3; ++a) p[a] = o[a] + t * d[a];
    return t;
}

static void camera_ray(const dynem_camera* cam, double u, double v, double d[3])
{
    const dynem_intrinsics* k = &cam->intrinsics;
    const double x = (u - k->cx) / k->fx, y = (v - k->cy) / k->fy;
    const float* R = cam->pose;
    for (int a = 0; a < 3; ++a) d[a] = R[a] * x + R[4 + a] * y + R[8 + a];
}

/* Smooth wall colours, linear 0.1 … 0.6, stored sRGB-encoded (γ 2.2 is close enough:
 * the acquirer only has to see the same picture twice). */
static void room_rgba(const dynem_camera* cam, uint8_t* rgba)
{
    const double o[3] = {cam->pose[12], cam->pose[13], cam->pose[14]};
    for (int v = 0; v < cam->height; ++v)
        for (int u = 0; u < cam->width; ++u) {
            double d[3], p[3];
            camera_ray(cam, u, v, d);
            room_hit(o, d, p);
            uint8_t* q = rgba + 4 * ((size_t)v * cam->width + u);
            for (int c = 0; c < 3; ++c) {
                double lin = 0.35 + 0.25 * sin(1.7 * p[0] + 1.1 * p[1] + 0.8 * p[2] + 2.1 * c);
                q[c] = (uint8_t)lrint(255 * pow(lin, 1 / 2.2));
            }
            q[3] = 255;
        }
}

/* Confidence level of a pixel (8 × 8 patches: surfaces the EM can take at any threshold)
 * and which pixels carry no measurement (scattered), as patterns. */
static int level_at(int u, int v) { return (u / 8 + 2 * (v / 8) + u / 40) % 3; }
static float invalid_at(int u, int v)
{
    switch ((u * 7 + v * 13) % 23) {
    case 0: return 0;
    case 1: return NAN;
    case 2: return -1.5f;
    case 3: return INFINITY;
    default: return 1; /* valid */
    }
}

typedef struct room_image {
    dynem_camera cam;
    float* depth;     /* width × height, stride `stride` floats */
    uint8_t* levels;  /* width × height, stride `conf_stride` */
    int stride, conf_stride;
} room_image;

/* The room's float32 depth (with invalid pixels) and confidence levels as `cam` sees it;
 * rows padded by `pad` samples. */
static room_image room_depth(const dynem_camera* cam, int pad)
{
    room_image r = {.cam = *cam, .stride = cam->width + pad, .conf_stride = cam->width + 3 * pad};
    r.depth = calloc((size_t)r.stride * cam->height, sizeof(float));
    r.levels = calloc((size_t)r.conf_stride * cam->height, 1);
    const double o[3] = {cam->pose[12], cam->pose[13], cam->pose[14]};
    for (int v = 0; v < cam->height; ++v)
        for (int u = 0; u < cam->width; ++u) {
            double d[3], p[3];
            camera_ray(cam, u, v, d);
            float bad = invalid_at(u, v);
            r.depth[(size_t)v * r.stride + u] = bad == 1 ? (float)room_hit(o, d, p) : bad;
            r.levels[(size_t)v * r.conf_stride + u] = (uint8_t)level_at(u, v);
        }
    return r;
}

static void room_free(room_image* r) { free(r->depth), free(r->levels); }

static dynem_depth_image room_desc(const room_image* r, double t)
{
    return (dynem_depth_image){.struct_size = sizeof(dynem_depth_image), .format = DYNEM_DEPTH_FLOAT32,
                               .camera = r->cam, .depth = r->depth, .depth_stride = r->stride * (int)sizeof(float),
                               .confidence_format = DYNEM_CONFIDENCE_LEVELS, .confidence = r->levels,
                               .confidence_stride = r->conf_stride, .timestamp = t};
}

/* The test's own conversion of the pixels (k·x, k·y) of the room image into a point
 * cloud of the w × h RGB-D image, and the counts it implies. */
static uint32_t room_points(const room_image* r, int k, int w, int h, float threshold, float* pts, uint32_t* confident)
{
    const dynem_intrinsics* K = &r->cam.intrinsics;
    uint32_t n = 0;
    *confident = 0;
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            float z = r->depth[(size_t)(k * y) * r->stride + k * x];
            if (!(z > 0 && isfinite(z))) continue;
            float c = 0.5f * r->levels[(size_t)(k * y) * r->conf_stride + k * x];
            float* p = pts + 4 * n++;
            p[0] = ((float)(k * x) - K->cx) / K->fx * z, p[1] = ((float)(k * y) - K->cy) / K->fy * z, p[2] = z;
            p[3] = c;
            *confident += c >= threshold;
        }
    return n;
}

static dynem_camera room_camera(int w, int h, double scale, int frame)
{
    dynem_camera c = {.width = w, .height = h,
                      .intrinsics = {.fx = (float)(200 * scale), .fy = (float)(200 * scale),
                                     .cx = (float)(127.5 * scale + 0.5 * (scale - 1)),
                                     .cy = (float)(95.5 * scale + 0.5 * (scale - 1))}};
    yaw_pose(c.pose, 12.0 * frame - 20, 0.05f * frame, 0.1f, -0.2f);
    return c;
}

static dynem_colour_frame rgba_frame(const dynem_camera* cam, const uint8_t* rgba, double t)
{
    return (dynem_colour_frame){.struct_size = sizeof(dynem_colour_frame), .format = DYNEM_PIXEL_RGBA8,
                                .camera = *cam, .planes = {rgba}, .timestamp = t};
}

/* ARKit-style: k · (256 × 192) float32 depth with levels; three frames. */
static void room_sequence(int k, float threshold)
{
    enum { W = 256, H = 192, FRAMES = 3 };
    dynem_context* ctx = context();
    const float origin[3] = {0, 0.1f, 0.6f};
    dynem_acquirer* img_acq = acquirer_new(ctx, W, H, threshold, origin);
    dynem_acquirer* pts_acq = acquirer_new(ctx, W, H, threshold, origin);
    float* pts = malloc(sizeof(float) * 4 * W * H);
    uint8_t* rgba = malloc((size_t)4 * 2 * W * 2 * H);
    int accepted = 0;
    for (int i = 0; i < FRAMES; ++i) {
        const double t = 0.2 * i;
        dynem_camera colour_cam = room_camera(2 * W, 2 * H, 2, i);
        room_rgba(&colour_cam, rgba);
        dynem_colour_frame colour = rgba_frame(&colour_cam, rgba, t);
        dynem_camera depth_cam = room_camera(k * W, k * H, k, i);
        room_image r = room_depth(&depth_cam, 5);
        uint32_t confident, n = room_points(&r, k, W, H, threshold, pts, &confident);
        dynem_depth_image img = room_desc(&r, t);
        dynem_depth_frame cloud = {.struct_size = sizeof cloud, .points = pts, .point_count = n, .timestamp = t};
        const dynem_intrinsics* dk = &depth_cam.intrinsics;
        cloud.camera = (dynem_camera){.width = W, .height = H,
                                      .intrinsics = {.fx = dk->fx / k, .fy = dk->fy / k, .cx = dk->cx / k,
                                                     .cy = dk->cy / k}};
        memcpy(cloud.camera.pose, depth_cam.pose, sizeof cloud.camera.pose);
        assert_int_equal(dynem_acquirer_submit_colour(img_acq, &colour), DYNEM_OK);
        assert_int_equal(dynem_acquirer_submit_colour(pts_acq, &colour), DYNEM_OK);
        assert_int_equal(dynem_acquirer_submit_depth_image(img_acq, &img), DYNEM_OK);
        assert_int_equal(dynem_acquirer_submit_depth(pts_acq, &cloud), DYNEM_OK);
        dynem_frame_stats st = last_stats(img_acq);
        assert_int_equal(st.points, n);
        assert_int_equal(st.placed, confident); /* each point in its own pixel */
        assert_true(confident > 0 && confident < n);
        accepted += st.accepted;
        expect_same_stats(img_acq, pts_acq);
        room_free(&r);
    }
    expect_same_em(img_acq, pts_acq);
    dynem_em_view em;
    dynem_acquirer_em(img_acq, &em);
    print_message("k = %d, threshold %.1f: %d of %d frames accepted, %u EM texels\n", k, threshold, accepted, FRAMES,
                  em.known_count);
    assert_true(accepted >= 1 && em.known_count > 1000);
    free(pts), free(rgba);
    dynem_acquirer_destroy(img_acq);
    dynem_acquirer_destroy(pts_acq);
    dynem_context_destroy(ctx);
}

/* The independent counts behind the thresholds: level 2 alone at 0.7, 1 and 2 at 0.5. */
static void test_room_counts_follow_levels(void** state)
{
    (void)state;
    dynem_camera cam = room_camera(256, 192, 1, 0);
    room_image r = room_depth(&cam, 0);
    uint32_t measured = 0, level[3] = {0};
    for (int v = 0; v < 192; ++v)
        for (int u = 0; u < 256; ++u)
            if (invalid_at(u, v) == 1) measured++, level[level_at(u, v)]++;
    float* pts = malloc(sizeof(float) * 4 * 256 * 192);
    uint32_t c7, c5;
    assert_int_equal(room_points(&r, 1, 256, 192, 0.7f, pts, &c7), measured);
    room_points(&r, 1, 256, 192, 0.5f, pts, &c5);
    assert_int_equal(c7, level[2]);
    assert_int_equal(c5, level[1] + level[2]);
    free(pts);
    room_free(&r);
}

static void test_room_float32_k1_high_only(void** state) { (void)state, room_sequence(1, 0.7f); }
static void test_room_float32_k1_medium_too(void** state) { (void)state, room_sequence(1, 0.5f); }
static void test_room_float32_k2(void** state) { (void)state, room_sequence(2, 0.7f); }

/* ---------------------------------------------------------------- 7-Scenes */

enum { SCENE_FRAMES = 8, SCENE_FIRST = 150, SW = 320, SH = 240, BANDS = 4 };

static dynem_session* scene_session(dynem_context* ctx, int synchronous, const float pose0[16])
{
    dynem_session_desc d = {.struct_size = sizeof d, .bands = BANDS, .synchronous = synchronous,
                            .queue_depth = SCENE_FRAMES};
    d.acquirer = (dynem_acquirer_desc){.struct_size = sizeof d.acquirer, .depth_width = SW, .depth_height = SH,
                                       .em_width = EMW, .em_height = EMH};
    for (int r = 0; r < 3; ++r) d.acquirer.origin[r] = pose0[12 + r] + pose0[8 + r]; /* 1 m ahead */
    dynem_session* s = NULL;
    assert_int_equal(dynem_session_create(ctx, &d, &s), DYNEM_OK);
    return s;
}

static void expect_same_lighting(const dynem_session* a, const dynem_session* b)
{
    dynem_session_lighting x = {.struct_size = sizeof x}, y = {.struct_size = sizeof y};
    assert_int_equal(dynem_session_lighting_get(a, &x), DYNEM_OK);
    assert_int_equal(dynem_session_lighting_get(b, &y), DYNEM_OK);
    assert_memory_equal(x.sh, y.sh, sizeof(float) * 3 * BANDS * BANDS);
    assert_int_equal(x.frame_index, y.frame_index);
}

/* 7-Scenes depth PNGs are millimetres: as ANDROID_DEPTH16 (confidence bits 0 = 1) the
 * same when every sample is below 2^13 mm; the copy has the bits set to 0 explicitly. */
static int as_android_depth16(const dynem__scenes_frame* f, uint16_t* out)
{
    for (size_t i = 0; i < (size_t)f->width * f->height; ++i) {
        if (f->depth[i] >> 13) return -1;
        out[i] = f->depth[i];
    }
    return 0;
}

/* Subtests skipped because ../shared/data is absent: main then exits 77 (skipped). */
static int data_absent;

static void test_scenes_depth_image_matches_points(void** state)
{
    (void)state;
    char dir[4096];
    if (dynem__scenes_dir(DYNEM_DATA_DIR, dir, sizeof dir)) data_absent++, skip();
    float K[4];
    assert_int_equal(dynem__scenes_intrinsics(dir, K), 0);
    dynem_context* ctx = context();
    dynem__scenes_frame f;
    assert_int_equal(dynem__scenes_load(dir, SCENE_FIRST, &f), 0);
    dynem_session* points = scene_session(ctx, 1, f.pose);
    dynem_session* image = scene_session(ctx, 1, f.pose);
    dynem_session* worker = scene_session(ctx, 0, f.pose);
    dynem_session* android = scene_session(ctx, 1, f.pose);
    dynem__scenes_free(&f);
    float* pts = malloc(sizeof(float) * 4 * SW * SH);
    uint16_t* d16 = malloc(sizeof(uint16_t) * 4 * SW * SH);
    int accepted = 0, android_ok = 1;
    for (int i = 0; i < SCENE_FRAMES; ++i) {
        assert_int_equal(dynem__scenes_load(dir, SCENE_FIRST + i, &f), 0);
        assert_true(f.width == 2 * SW && f.height == 2 * SH);
        dynem_colour_frame c = {.struct_size = sizeof c, .format = DYNEM_PIXEL_RGBA8, .planes = {f.rgba},
                                .timestamp = f.timestamp};
        c.camera = (dynem_camera){.width = f.colour_width, .height = f.colour_height,
                                  .intrinsics = {.fx = K[0], .fy = K[1], .cx = K[2], .cy = K[3]}};
        memcpy(c.camera.pose, f.pose, sizeof f.pose);
        uint32_t n;
        dynem__scenes_points(&f, K, 2, pts, &n);
        dynem_depth_frame cloud = {.struct_size = sizeof cloud, .points = pts, .point_count = n,
                                   .timestamp = f.timestamp};
        cloud.camera = (dynem_camera){.width = SW, .height = SH,
                                      .intrinsics = {.fx = K[0] / 2, .fy = K[1] / 2, .cx = K[2] / 2, .cy = K[3] / 2}};
        memcpy(cloud.camera.pose, f.pose, sizeof f.pose);
        dynem_depth_image img = {.struct_size = sizeof img, .format = DYNEM_DEPTH_UINT16, .depth = f.depth,
                                 .timestamp = f.timestamp}; /* units_per_metre 0 = 1000: millimetres */
        img.camera = (dynem_camera){.width = f.width, .height = f.height,
                                    .intrinsics = {.fx = K[0], .fy = K[1], .cx = K[2], .cy = K[3]}};
        memcpy(img.camera.pose, f.pose, sizeof f.pose);
        dynem_session* all[] = {points, image, worker, android};
        for (int s = 0; s < 4; ++s) assert_int_equal(dynem_session_push_colour(all[s], &c), DYNEM_OK);
        assert_int_equal(dynem_session_push_depth(points, &cloud), DYNEM_OK);
        assert_int_equal(dynem_session_push_depth_image(image, &img), DYNEM_OK);
        assert_int_equal(dynem_session_push_depth_image(worker, &img), DYNEM_OK);
        android_ok &= as_android_depth16(&f, d16) == 0;
        if (android_ok) {
            dynem_depth_image a = img;
            a.format = DYNEM_DEPTH_ANDROID_DEPTH16, a.depth = d16;
            assert_int_equal(dynem_session_push_depth_image(android, &a), DYNEM_OK);
        }
        assert_int_equal(dynem_session_flush(worker), DYNEM_OK);
        const dynem_acquirer* want = dynem_session_acquirer(points);
        expect_same_stats(want, dynem_session_acquirer(image));
        expect_same_stats(want, dynem_session_acquirer(worker));
        if (android_ok) expect_same_stats(want, dynem_session_acquirer(android));
        assert_int_equal(last_stats(want).points, n);
        accepted += last_stats(want).accepted;
        dynem__scenes_free(&f);
    }
    print_message("7-Scenes: %d of %d frames accepted%s\n", accepted, SCENE_FRAMES,
                  android_ok ? "; ANDROID_DEPTH16 too" : "; depths beyond 8191 mm: ANDROID_DEPTH16 not compared");
    assert_true(accepted >= SCENE_FRAMES / 2);
    expect_same_em(dynem_session_acquirer(points), dynem_session_acquirer(image));
    expect_same_em(dynem_session_acquirer(points), dynem_session_acquirer(worker));
    expect_same_lighting(points, image);
    expect_same_lighting(points, worker);
    if (android_ok) expect_same_em(dynem_session_acquirer(points), dynem_session_acquirer(android));
    free(pts), free(d16);
    dynem_session_destroy(points), dynem_session_destroy(image), dynem_session_destroy(worker);
    dynem_session_destroy(android);
    dynem_context_destroy(ctx);
}

/* ---------------------------------------------------------------- YUV_420_888 */

/* The NV21 picture as YUV_420_888: Y with padded rows; semi-planar (pixel stride 2) has U
 * and V as views into one interleaved U,V buffer (U first, as Android's NV12-ordered
 * planes) whose last row ends at V's last sample; planar has separate padded planes. */
typedef struct yuv420 {
    uint8_t *y, *chroma, *u, *v;
    dynem_colour_frame frame;
} yuv420;

static yuv420 to_yuv420(const dynem_colour_frame* nv21, int pixel_stride)
{
    const int w = nv21->camera.width, h = nv21->camera.height, half = w / 2;
    yuv420 r = {0};
    const int ys = w + 24, cs = pixel_stride == 2 ? w + 40 : half + 8;
    r.y = malloc((size_t)ys * h);
    for (int y = 0; y < h; ++y) memcpy(r.y + (size_t)ys * y, nv21->planes[0] + (size_t)nv21->strides[0] * y, w);
    const uint8_t* vu = nv21->planes[1];
    if (pixel_stride == 2) {
        r.chroma = malloc((size_t)cs * (h / 2 - 1) + w); /* no bytes after V's last sample */
        r.u = r.chroma, r.v = r.chroma + 1;
    } else {
        r.u = malloc((size_t)cs * (h / 2 - 1) + half);
        r.v = malloc((size_t)cs * (h / 2 - 1) + half);
    }
    for (int y = 0; y < h / 2; ++y)
        for (int i = 0; i < half; ++i) {
            const uint8_t* s = vu + (size_t)nv21->strides[1] * y + 2 * i;
            r.v[(size_t)cs * y + (size_t)i * pixel_stride] = s[0];
            r.u[(size_t)cs * y + (size_t)i * pixel_stride] = s[1];
        }
    r.frame = *nv21;
    r.frame.format = DYNEM_PIXEL_YUV420;
    r.frame.planes[0] = r.y, r.frame.planes[1] = r.u, r.frame.planes[2] = r.v;
    r.frame.strides[0] = ys, r.frame.strides[1] = r.frame.strides[2] = cs;
    r.frame.chroma_pixel_stride = pixel_stride;
    return r;
}

static void yuv420_free(yuv420* r)
{
    free(r->y);
    if (r->chroma) free(r->chroma);
    else free(r->u), free(r->v);
}

static void expect_same_rgba(const dynem_colour_frame* a, const dynem_colour_frame* b)
{
    const size_t n = (size_t)a->camera.width * a->camera.height * 4;
    uint8_t *x = malloc(n), *y = malloc(n);
    memset(y, 1, n);
    assert_int_equal(dynem_colour_frame_to_rgba8(a, x), DYNEM_OK);
    assert_int_equal(dynem_colour_frame_to_rgba8(b, y), DYNEM_OK);
    assert_memory_equal(x, y, n);
    free(x), free(y);
}

static void test_yuv420_same_as_nv21(void** state)
{
    (void)state;
    enum { FRAMES = 5 };
    dynem__synth* syn = dynem__synth_create(&(dynem__synth_desc){.seed = 3, .frames = FRAMES, .depth_width = 112,
                                                                 .depth_height = 86, .colour_width = 160,
                                                                 .colour_height = 120});
    dynem__synth_frame f;
    assert_true(dynem__synth_frame_alloc(syn, &f));
    float origin[3];
    dynem__synth_origin(syn, origin);
    dynem_context* ctx = context();
    dynem_acquirer* acq[3];
    for (int i = 0; i < 3; ++i) acq[i] = acquirer_new(ctx, 112, 86, 0, origin);
    dynem_session_desc sd = {.struct_size = sizeof sd, .bands = 3};
    sd.acquirer = (dynem_acquirer_desc){.struct_size = sizeof sd.acquirer, .depth_width = 112, .depth_height = 86,
                                        .em_width = EMW, .em_height = EMH};
    memcpy(sd.acquirer.origin, origin, sizeof origin);
    dynem_session *sync = NULL, *worker = NULL;
    sd.synchronous = 1;
    assert_int_equal(dynem_session_create(ctx, &sd, &sync), DYNEM_OK);
    sd.synchronous = 0;
    assert_int_equal(dynem_session_create(ctx, &sd, &worker), DYNEM_OK);
    int accepted = 0;
    for (int i = 0; i < FRAMES; ++i) {
        dynem__synth_render(syn, i, &f);
        dynem_colour_frame nv21;
        dynem_depth_frame d;
        dynem__synth_colour_desc(syn, &f, &nv21);
        dynem__synth_depth_desc(&f, &d);
        yuv420 semi = to_yuv420(&nv21, 2), planar = to_yuv420(&nv21, 1);
        const dynem_colour_frame* colour[3] = {&nv21, &semi.frame, &planar.frame};
        for (int k = 0; k < 3; ++k) {
            assert_int_equal(dynem_acquirer_submit_colour(acq[k], colour[k]), DYNEM_OK);
            assert_int_equal(dynem_acquirer_submit_depth(acq[k], &d), DYNEM_OK);
        }
        expect_same_stats(acq[0], acq[1]);
        expect_same_stats(acq[0], acq[2]);
        accepted += last_stats(acq[0]).accepted;
        expect_same_rgba(&nv21, &semi.frame);
        expect_same_rgba(&nv21, &planar.frame);
        assert_int_equal(dynem_session_push_colour(sync, &nv21), DYNEM_OK);
        assert_int_equal(dynem_session_push_depth(sync, &d), DYNEM_OK);
        assert_int_equal(dynem_session_push_colour(worker, &semi.frame), DYNEM_OK); /* copied as NV21 */
        yuv420_free(&semi), yuv420_free(&planar); /* the worker has its own copy */
        assert_int_equal(dynem_session_push_depth(worker, &d), DYNEM_OK);
        assert_int_equal(dynem_session_flush(worker), DYNEM_OK);
        expect_same_stats(dynem_session_acquirer(sync), dynem_session_acquirer(worker));
    }
    print_message("YUV420 against NV21: %d of %d synthetic frames accepted\n", accepted, FRAMES);
    assert_true(accepted >= 2);
    expect_same_em(acq[0], acq[1]);
    expect_same_em(acq[0], acq[2]);
    expect_same_em(dynem_session_acquirer(sync), dynem_session_acquirer(worker));
    for (int i = 0; i < 3; ++i) dynem_acquirer_destroy(acq[i]);
    dynem_session_destroy(sync), dynem_session_destroy(worker);
    dynem_context_destroy(ctx);
    dynem__synth_frame_free(&f);
    dynem__synth_destroy(syn);
}

/* ---------------------------------------------------------------- Android DEPTH16 */

/* Android's documented decoding, written out: bits 13–15 = 0 → 1, 1 → 0, n → (n − 1)/7. */
static double android_confidence(unsigned bits) { return bits == 0 ? 1.0 : (bits - 1) / 7.0; }

static void test_android_depth16_confidence_bits(void** state)
{
    (void)state;
    enum { W = 64, H = 48 };
    static uint16_t raw[W * H];
    static uint8_t conf8[W * H];
    static uint8_t rgba[4 * 2 * W * 2 * H];
    uint32_t measured = 0, rng = 12345;
    for (int i = 0; i < W * H; ++i) {
        rng = rng * 1664525u + 1013904223u;
        unsigned mm = (rng >> 8) % 9 == 0 ? 0 : 1500 + (rng >> 12) % 2000, bits = (rng >> 24) & 7;
        raw[i] = (uint16_t)(bits << 13 | mm);
        conf8[i] = (uint8_t)(rng >> 3);
        measured += mm != 0;
    }
    dynem_context* ctx = context();
    const float origin[3] = {0, 0, 0};
    dynem_camera cam = {.width = W, .height = H, .intrinsics = {.fx = 50, .fy = 50, .cx = 31.5f, .cy = 23.5f}};
    yaw_pose(cam.pose, 0, 0, 0, 0);
    dynem_camera ccam = {.width = 2 * W, .height = 2 * H,
                         .intrinsics = {.fx = 100, .fy = 100, .cx = 63.5f, .cy = 47.5f}};
    memcpy(ccam.pose, cam.pose, sizeof cam.pose);
    for (int i = 0; i < 2 * W * 2 * H; ++i)
        rgba[4 * i] = 120, rgba[4 * i + 1] = 130, rgba[4 * i + 2] = 110, rgba[4 * i + 3] = 255;
    dynem_colour_frame colour = rgba_frame(&ccam, rgba, 0);
    dynem_depth_image img = {.struct_size = sizeof img, .format = DYNEM_DEPTH_ANDROID_DEPTH16, .camera = cam,
                             .depth = raw};
    /* thresholds between the possible values 0, 1/7, …, 6/7, 1 */
    for (int step = 0; step <= 7; ++step) {
        float threshold = step == 0 ? 1.0f : (float)((step - 0.5) / 7.0);
        for (int with_image = 0; with_image < 2; ++with_image) {
            uint32_t want = 0;
            for (int i = 0; i < W * H; ++i) {
                if (!(raw[i] & 0x1FFF)) continue;
                double c = with_image ? conf8[i] / 255.0 : android_confidence(raw[i] >> 13);
                want += c >= threshold;
            }
            dynem_acquirer* a = acquirer_new(ctx, W, H, threshold, origin);
            img.confidence_format = with_image ? DYNEM_CONFIDENCE_UINT8 : DYNEM_CONFIDENCE_NONE;
            img.confidence = with_image ? conf8 : NULL;
            assert_int_equal(dynem_acquirer_submit_colour(a, &colour), DYNEM_OK);
            assert_int_equal(dynem_acquirer_submit_depth_image(a, &img), DYNEM_OK);
            dynem_frame_stats st = last_stats(a);
            assert_int_equal(st.points, measured);
            if (st.placed != want)
                print_error("threshold %g (%s): placed %u, expected %u\n", threshold,
                            with_image ? "confidence image" : "DEPTH16 bits", st.placed, want);
            assert_int_equal(st.placed, want);
            dynem_acquirer_destroy(a);
        }
    }
    dynem_context_destroy(ctx);
}

/* ---------------------------------------------------------------- bad input */

typedef struct bad_fixture {
    dynem_context* ctx;
    dynem_acquirer* acq;
    room_image r;
    uint8_t* rgba;
    dynem_colour_frame colour;
    float* em_colour;
    dynem_frame_stats stats;
} bad_fixture;

/* An acquirer with one accepted ARKit-style frame. */
static void bad_setup(bad_fixture* b)
{
    memset(b, 0, sizeof *b);
    b->ctx = context();
    const float origin[3] = {0, 0.1f, 0.6f};
    b->acq = acquirer_new(b->ctx, 256, 192, 0.5f, origin);
    dynem_camera ccam = room_camera(512, 384, 2, 0), dcam = room_camera(256, 192, 1, 0);
    b->rgba = malloc((size_t)4 * 512 * 384);
    room_rgba(&ccam, b->rgba);
    b->colour = rgba_frame(&ccam, b->rgba, 0);
    b->r = room_depth(&dcam, 0);
    dynem_depth_image img = room_desc(&b->r, 0);
    assert_int_equal(dynem_acquirer_submit_colour(b->acq, &b->colour), DYNEM_OK);
    assert_int_equal(dynem_acquirer_submit_depth_image(b->acq, &img), DYNEM_OK);
    b->stats = last_stats(b->acq);
    assert_true(b->stats.accepted);
    dynem_em_view em;
    dynem_acquirer_em(b->acq, &em);
    b->em_colour = malloc(sizeof(float) * 3 * EMW * EMH);
    memcpy(b->em_colour, em.colour, sizeof(float) * 3 * EMW * EMH);
}

static void bad_teardown(bad_fixture* b)
{
    dynem_acquirer_destroy(b->acq);
    room_free(&b->r);
    free(b->rgba), free(b->em_colour);
    dynem_context_destroy(b->ctx);
}

static void expect_refused(bad_fixture* b, const dynem_depth_image* img, const char* what, dynem_status want)
{
    dynem_status st = dynem_acquirer_submit_depth_image(b->acq, img);
    if (st != want) print_error("%s: status %d\n", what, (int)st);
    assert_int_equal(st, want);
    dynem_frame_stats now = last_stats(b->acq);
    assert_memory_equal(&now, &b->stats, sizeof now);
    dynem_em_view em;
    dynem_acquirer_em(b->acq, &em);
    assert_memory_equal(em.colour, b->em_colour, sizeof(float) * 3 * EMW * EMH);
}

static void test_bad_depth_images(void** state)
{
    (void)state;
    bad_fixture b;
    bad_setup(&b);
    const dynem_depth_image good = room_desc(&b.r, 0.01);
    dynem_depth_image img;
    assert_int_equal(dynem_acquirer_submit_depth_image(b.acq, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
#define BAD(what, change) (img = good, change, expect_refused(&b, &img, what, DYNEM_ERROR_INVALID_ARGUMENT))
    BAD("NULL depth", img.depth = NULL);
    BAD("non-integer k", img.camera.width = 300);
    BAD("different k per axis", img.camera.width = 512);
    BAD("k = 17", (img.camera.width = 17 * 256, img.camera.height = 17 * 192));
    BAD("0x0 camera", img.camera.width = img.camera.height = 0);
    BAD("distortion", (img.camera.intrinsics.distortion_count = 3, img.camera.intrinsics.distortion[0] = 0.01f));
    BAD("depth stride too small", img.depth_stride = 4 * 256 - 1);
    BAD("confidence stride too small", img.confidence_stride = 255);
    BAD("unknown depth format", img.format = 0);
    BAD("unknown depth format 99", img.format = 99);
    BAD("unknown confidence format", img.confidence_format = 7);
    BAD("confidence with NONE", img.confidence_format = DYNEM_CONFIDENCE_NONE);
    BAD("NULL confidence", img.confidence = NULL);
    BAD("NaN pose", img.camera.pose[13] = NAN);
    BAD("non-rigid pose", img.camera.pose[0] = 2);
    BAD("NaN fx", img.camera.intrinsics.fx = NAN);
    BAD("NaN timestamp", img.timestamp = NAN);
    img = good, img.struct_size = sizeof img + 4; /* a newer caller's struct */
    expect_refused(&b, &img, "struct_size too large", DYNEM_ERROR_UNSUPPORTED);
    static uint16_t mm[256 * 192];
    const dynem_depth_image u16 = {.struct_size = sizeof u16, .format = DYNEM_DEPTH_UINT16, .camera = good.camera,
                                   .depth = mm};
    BAD("units_per_metre 0.5", (img = u16, img.units_per_metre = 0.5f));
    BAD("units_per_metre NaN", (img = u16, img.units_per_metre = NAN));
    BAD("units_per_metre Inf", (img = u16, img.units_per_metre = INFINITY));
    BAD("units_per_metre 2e6", (img = u16, img.units_per_metre = 2e6f));
    /* a level 3 at one pixel the RGB-D image reads: the frame is refused as a whole */
    uint8_t saved = b.r.levels[17 * b.r.conf_stride + 33];
    b.r.levels[17 * b.r.conf_stride + 33] = 3;
    BAD("confidence level 3", (void)0);
    assert_non_null(strstr(dynem_last_error(), "(33, 17)"));
    b.r.levels[17 * b.r.conf_stride + 33] = saved;
    BAD("k rule message", img.camera.height = 100);
    assert_non_null(strstr(dynem_last_error(), "depth_width"));
#undef BAD
    /* the good image is still accepted after all that */
    img = good;
    assert_int_equal(dynem_acquirer_submit_depth_image(b.acq, &img), DYNEM_OK);
    assert_int_equal(last_stats(b.acq).index, b.stats.index + 1);
    bad_teardown(&b);
}

static void test_bad_yuv420(void** state)
{
    (void)state;
    bad_fixture b;
    bad_setup(&b);
    static uint8_t y[64 * 48], uv[64 * 24];
    dynem_colour_frame good = {.struct_size = sizeof good, .format = DYNEM_PIXEL_YUV420, .camera = b.colour.camera,
                               .planes = {y, uv, uv + 1}, .chroma_pixel_stride = 2, .timestamp = 0.05};
    good.camera.width = 64, good.camera.height = 48;
    dynem_colour_frame c = good;
    assert_int_equal(dynem_acquirer_submit_colour(b.acq, &c), DYNEM_OK); /* strides 0 = tight */
    const dynem_colour_frame bad[] = {
        {.format = DYNEM_PIXEL_YUV420, .camera = {.width = 63, .height = 48}, .planes = {y, uv, uv + 1}},
        {.format = DYNEM_PIXEL_YUV420, .camera = {.width = 64, .height = 47}, .planes = {y, uv, uv + 1}},
        {.format = DYNEM_PIXEL_YUV420, .planes = {y, uv, uv + 1}, .chroma_pixel_stride = 3},
        {.format = DYNEM_PIXEL_YUV420, .planes = {y, uv, NULL}, .chroma_pixel_stride = 2},
        {.format = DYNEM_PIXEL_YUV420, .planes = {y, NULL, uv}, .chroma_pixel_stride = 1},
        {.format = DYNEM_PIXEL_YUV420, .planes = {y, uv, uv + 1}, .chroma_pixel_stride = 2, .strides = {0, 62}},
        {.format = DYNEM_PIXEL_YUV420, .planes = {y, uv, uv + 32}, .chroma_pixel_stride = 1, .strides = {0, 0, 31}},
        {.format = DYNEM_PIXEL_YUV420, .planes = {y, uv, uv + 1}, .strides = {63}},
    };
    uint8_t out[64 * 48 * 4];
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
        c = bad[i];
        c.struct_size = sizeof c, c.timestamp = 0.05;
        memcpy(&c.camera.intrinsics, &good.camera.intrinsics, sizeof c.camera.intrinsics);
        memcpy(c.camera.pose, good.camera.pose, sizeof c.camera.pose);
        if (!c.camera.width) c.camera.width = 64, c.camera.height = 48;
        assert_int_equal(dynem_acquirer_submit_colour(b.acq, &c), DYNEM_ERROR_INVALID_ARGUMENT);
        assert_int_equal(dynem_colour_frame_to_rgba8(&c, out), DYNEM_ERROR_INVALID_ARGUMENT);
    }
    /* (w/2 − 1)·2 + 1 = 63 bytes is a whole semi-planar chroma row (Android's last row) */
    c = good, c.strides[1] = c.strides[2] = 63;
    assert_int_equal(dynem_colour_frame_to_rgba8(&c, out), DYNEM_OK);
    bad_teardown(&b);
}

/* The session refuses at push time what the acquirer would (both modes, nothing counted);
 * a bad confidence level is only found when the pixels are read: at once in synchronous
 * mode, by the worker (stats.failed) otherwise. */
static void test_session_refusals(void** state)
{
    (void)state;
    bad_fixture b;
    bad_setup(&b);
    for (int synchronous = 0; synchronous < 2; ++synchronous) {
        dynem_session_desc sd = {.struct_size = sizeof sd, .bands = 3, .synchronous = synchronous};
        sd.acquirer = (dynem_acquirer_desc){.struct_size = sizeof sd.acquirer, .depth_width = 256, .depth_height = 192,
                                            .em_width = EMW, .em_height = EMH, .confidence_threshold = 0.5f,
                                            .origin = {0, 0.1f, 0.6f}}; /* as bad_setup's acquirer */
        dynem_session* s = NULL;
        assert_int_equal(dynem_session_create(b.ctx, &sd, &s), DYNEM_OK);
        dynem_depth_image img = room_desc(&b.r, 0);
        assert_int_equal(dynem_session_push_depth_image(s, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
        assert_int_equal(dynem_session_push_depth_image(NULL, &img), DYNEM_ERROR_INVALID_ARGUMENT);
        img.camera.width = 300;
        assert_int_equal(dynem_session_push_depth_image(s, &img), DYNEM_ERROR_INVALID_ARGUMENT);
        assert_non_null(strstr(dynem_last_error(), "dynem_session_push_depth_image"));
        img = room_desc(&b.r, 0), img.depth = NULL;
        assert_int_equal(dynem_session_push_depth_image(s, &img), DYNEM_ERROR_INVALID_ARGUMENT);
        img = room_desc(&b.r, 0), img.confidence_format = 9;
        assert_int_equal(dynem_session_push_depth_image(s, &img), DYNEM_ERROR_INVALID_ARGUMENT);
        img = room_desc(&b.r, 0), img.camera.intrinsics.distortion_count = 5;
        assert_int_equal(dynem_session_push_depth_image(s, &img), DYNEM_ERROR_INVALID_ARGUMENT);
        dynem_colour_frame yuv = b.colour;
        yuv.format = DYNEM_PIXEL_YUV420, yuv.chroma_pixel_stride = 3;
        yuv.planes[1] = yuv.planes[2] = b.rgba;
        assert_int_equal(dynem_session_push_colour(s, &yuv), DYNEM_ERROR_INVALID_ARGUMENT);
        dynem_session_stats st = {.struct_size = sizeof st};
        assert_int_equal(dynem_session_stats_get(s, &st), DYNEM_OK);
        assert_int_equal(st.depth_pushed, 0);
        assert_int_equal(st.colour_pushed, 0);
        assert_int_equal(st.failed, 0);
        /* level 3 */
        b.r.levels[5 * b.r.conf_stride + 8] = 3;
        img = room_desc(&b.r, 0);
        assert_int_equal(dynem_session_push_colour(s, &b.colour), DYNEM_OK);
        assert_int_equal(dynem_session_push_depth_image(s, &img),
                         synchronous ? DYNEM_ERROR_INVALID_ARGUMENT : DYNEM_OK);
        b.r.levels[5 * b.r.conf_stride + 8] = 0; /* the worker reads its own copy */
        assert_int_equal(dynem_session_flush(s), DYNEM_OK);
        assert_int_equal(dynem_session_stats_get(s, &st), DYNEM_OK);
        assert_int_equal(st.failed, 1);
        assert_int_equal(st.last_failure, DYNEM_ERROR_INVALID_ARGUMENT);
        assert_non_null(strstr(st.last_failure_message, "confidence level 3"));
        assert_int_equal(st.depth_processed, 0);
        dynem_session_lighting l = {.struct_size = sizeof l};
        assert_int_equal(dynem_session_lighting_get(s, &l), DYNEM_ERROR_NO_DATA);
        /* and the good image (padded rows, copied tightly in worker mode) is then processed */
        assert_int_equal(dynem_session_push_depth_image(s, &img), DYNEM_OK);
        assert_int_equal(dynem_session_flush(s), DYNEM_OK);
        assert_int_equal(dynem_session_stats_get(s, &st), DYNEM_OK);
        assert_int_equal(st.depth_processed, 1);
        assert_int_equal(st.depth_accepted, 1);
        expect_same_em(dynem_session_acquirer(s), b.acq);
        dynem_session_destroy(s);
    }
    bad_teardown(&b);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_room_counts_follow_levels),
        cmocka_unit_test(test_room_float32_k1_high_only),
        cmocka_unit_test(test_room_float32_k1_medium_too),
        cmocka_unit_test(test_room_float32_k2),
        cmocka_unit_test(test_scenes_depth_image_matches_points),
        cmocka_unit_test(test_yuv420_same_as_nv21),
        cmocka_unit_test(test_android_depth16_confidence_bits),
        cmocka_unit_test(test_bad_depth_images),
        cmocka_unit_test(test_bad_yuv420),
        cmocka_unit_test(test_session_refusals),
    };
    int failed = cmocka_run_group_tests(tests, NULL, NULL);
    if (failed || !data_absent) return failed;
    /* cmocka's skip() passes: report the test skipped (ctest SKIP_RETURN_CODE 77) */
    printf("SKIPPED: %d subtest(s) need %s, absent (set DYNEM_DATA_DIR); the other subtests passed\n", data_absent,
           "the 7-Scenes frames of ../shared/data/rgbd");
    return 77;
}
