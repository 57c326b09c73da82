/* test_acquire.c — environment acquisition: stages against closed forms and brute force,
 * the EM update rules, and every hard case of issue 3 through the public ABI. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "acquire_internal.h"
#include "oracle.h"
#include "synth.h"

#include <cglm/cglm.h>

#define DW 32
#define DH 24
#define CW 64
#define CH 48
#define EMW 360
#define EMH 180

static const float I4[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};

typedef struct rig {
    dynem_context* ctx;
    dynem_acquirer* acq;
    float points[DW * DH * 4];
    uint8_t rgba[CW * CH * 4];
    dynem_depth_frame depth;
    dynem_colour_frame colour;
} rig;

static dynem_intrinsics depth_k(void) { return (dynem_intrinsics){.fx = 30, .fy = 30, .cx = 15.5f, .cy = 11.5f}; }
static dynem_intrinsics colour_k(void) { return (dynem_intrinsics){.fx = 60, .fy = 60, .cx = 31.5f, .cy = 23.5f}; }

/* A pose applied to a point (cglm; aligned copy for its SSE loads). */
static void pose_apply(const float pose[16], const float p[3], float out[3])
{
    CGLM_ALIGN_MAT mat4 m;
    vec3 q;
    memcpy(m, pose, sizeof m), memcpy(q, p, sizeof q);
    glm_mat4_mulv3(m, q, 1.0f, out);
}

static void pose_at(float pose[16], float x, float y, float z)
{
    memcpy(pose, I4, sizeof I4);
    pose[12] = x, pose[13] = y, pose[14] = z;
}

/* A fronto-parallel wall `dist` in front of the sensor (pose), uniform sRGB colour. */
static void make_wall(rig* r, const float pose[16], float dist, const uint8_t srgb[3], double t)
{
    dynem_intrinsics k = depth_k();
    int n = 0;
    for (int y = 0; y < DH; ++y)
        for (int x = 0; x < DW; ++x) {
            float* p = &r->points[4 * n++];
            p[0] = (x - k.cx) / k.fx * dist, p[1] = (y - k.cy) / k.fy * dist, p[2] = dist, p[3] = 1;
        }
    for (int i = 0; i < CW * CH; ++i) memcpy(&r->rgba[4 * i], srgb, 3), r->rgba[4 * i + 3] = 255;
    r->depth = (dynem_depth_frame){.points = r->points, .point_count = (uint32_t)n, .camera = {.intrinsics = k},
                                   .timestamp = t};
    memcpy(r->depth.camera.pose, pose, 64);
    r->colour = (dynem_colour_frame){.format = DYNEM_PIXEL_RGBA8, .camera = {.width = CW, .height = CH, .intrinsics = colour_k()},
                                     .planes = {r->rgba}, .timestamp = t};
    memcpy(r->colour.camera.pose, pose, 64);
}

/* The splat the rig-based tests run with, set by main's groups: points for the stage
 * tests (test_surface_interior_gaps_and_nearer_depth predicts the points' texels;
 * test_triangles_against_brute_force sets its own), and each of points and the default,
 * triangles, for the tests through the acquirer. */
static dynem_em_splat splat = DYNEM_EM_SPLAT_POINTS;

static rig* rig_new(const float origin[3])
{
    rig* r = calloc(1, sizeof *r);
    assert_int_equal(dynem_context_create(NULL, &r->ctx), DYNEM_OK);
    dynem_acquirer_desc d = {.struct_size = sizeof d, .depth_width = DW, .depth_height = DH, .em_width = EMW,
                             .em_height = EMH, .em_splat = splat};
    if (origin) memcpy(d.origin, origin, sizeof d.origin);
    assert_int_equal(dynem_acquirer_create(r->ctx, &d, &r->acq), DYNEM_OK);
    return r;
}

static void rig_free(rig* r)
{
    dynem_acquirer_destroy(r->acq);
    dynem_context_destroy(r->ctx);
    free(r);
}

static dynem_frame_stats submit(rig* r)
{
    assert_int_equal(dynem_acquirer_submit_colour(r->acq, &r->colour), DYNEM_OK);
    assert_int_equal(dynem_acquirer_submit_depth(r->acq, &r->depth), DYNEM_OK);
    dynem_frame_stats st = {0};
    assert_int_equal(dynem_acquirer_last_stats(r->acq, &st), DYNEM_OK);
    return st;
}

/* FNV-1a over the EM, to prove "untouched". */
static uint64_t em_hash(const rig* r)
{
    dynem_em_view v;
    assert_int_equal(dynem_acquirer_em(r->acq, &v), DYNEM_OK);
    uint64_t h = 1469598103934665603ull;
    size_t n = (size_t)v.width * v.height;
    const uint8_t* parts[3] = {(const uint8_t*)v.colour, (const uint8_t*)v.depth, v.known};
    size_t sizes[3] = {n * 12, n * 4, n};
    for (int p = 0; p < 3; ++p)
        for (size_t i = 0; i < sizes[p]; ++i) h = (h ^ parts[p][i]) * 1099511628211ull;
    return h;
}

/* ------------------------------------------------------------------ equirect */

static void test_equirect_seam_and_poles(void** state)
{
    (void)state;
    const int W = 200, H = 100;
    float d[3] = {0, 0, 1};
    assert_int_equal(dynem__em_texel(W, H, d), (H / 2) * W + 0);       /* +Z: φ = 0, column 0 */
    float d2[3] = {-1e-4f, 0, 1};
    assert_int_equal(dynem__em_texel(W, H, d2) % W, W - 1);            /* just below 2π: last column */
    float d3[3] = {0, 0, -1};
    assert_int_equal(dynem__em_texel(W, H, d3) % W, W / 2);            /* −Z: image centre */
    float up[3] = {0, 1, 0}, down[3] = {0, -1, 0};
    assert_int_equal(dynem__em_texel(W, H, up) / W, 0);
    assert_int_equal(dynem__em_texel(W, H, down) / W, H - 1);
    assert_int_equal(dynem__em_texel(W, H, up) % W, 0);                /* pole: no NaN azimuth */
    float px[3] = {1, 0, 0};                                           /* +X: φ = π/2 */
    assert_int_equal(dynem__em_texel(W, H, px) % W, W / 4);
    /* every texel centre (from the reference) back to its texel, and brute force in
     * double off the boundaries */
    for (int32_t t = 0; t < W * H; ++t) {
        double o[3];
        oracle_equirect_dir(W, H, t % W, t / W, o);
        float c[3] = {(float)o[0], (float)o[1], (float)o[2]}, l[3];
        assert_int_equal(dynem__em_texel(W, H, c), t);
        dynem__em_texel_dir(W, H, t, l);
        for (int k = 0; k < 3; ++k) assert_true(fabs(l[k] - o[k]) < 1e-7);
    }
    uint64_t seed = 7;
    int checked = 0;
    for (int i = 0; i < 20000; ++i) {
        double v[3];
        for (int k = 0; k < 3; ++k) {
            seed = seed * 6364136223846793005ull + 1442695040888963407ull;
            v[k] = ((seed >> 11) * (1.0 / 9007199254740992.0)) * 2 - 1;
        }
        double len = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        double phi = atan2(v[0], v[2]);
        if (phi < 0) phi += 2 * M_PI;
        double theta = acos(v[1] / len);
        double fu = phi * W / (2 * M_PI), fv = theta * H / M_PI;
        if (fabs(fu - round(fu)) < 1e-3 || fabs(fv - round(fv)) < 1e-3) continue;
        float f[3] = {(float)v[0], (float)v[1], (float)v[2]};
        int32_t t = dynem__em_texel(W, H, f);
        assert_int_equal(t % W, (int)floor(fu) % W);
        assert_int_equal(t / W, (int)floor(fv) < H ? (int)floor(fv) : H - 1);
        checked++;
    }
    assert_true(checked > 19000);
    assert_true(fabsf(dynem__atan2(1, -1) - 2.3561945f) < 1e-6f);
    assert_true(fabsf(dynem__atan2(-1e-3f, -1) + 3.1405927f) < 1e-6f);
}

/* ------------------------------------------------------------------ stages */

static dynem__rgbd* small_rgbd(int W, int H)
{
    dynem__rgbd* im = calloc(1, sizeof *im);
    size_t n = (size_t)W * H;
    im->width = W, im->height = H;
    im->z = calloc(n, 4), im->flags = calloc(n, 1), im->rgb = calloc(n * 3, 4), im->xyz = calloc(2 * n, 4);
    im->fill_num = calloc(n, 4), im->fill_den = calloc(n, 4), im->run_depth = calloc(n, 4), im->run_dist = calloc(n, 4);
    im->uv = calloc(2 * n, 4), im->pairs = calloc(6 * n, 4); /* the hole sweeps' scratch too */
    return im;
}

static void free_rgbd(dynem__rgbd* im)
{
    free(im->z), free(im->flags), free(im->rgb), free(im->xyz), free(im->fill_num), free(im->fill_den), free(im->run_depth),
        free(im->run_dist), free(im->uv), free(im->pairs), free(im);
}

static void test_flatness_and_exposure(void** state)
{
    (void)state;
    const int W = 12, H = 10;
    dynem__rgbd* im = small_rgbd(W, H);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            size_t i = (size_t)y * W + x;
            im->z[i] = x < 6 ? 1.0f + 0.01f * x + 0.02f * y : 2.0f; /* slanted plane | step */
            im->flags[i] = DYNEM__PX_DEPTH | DYNEM__PX_COLOUR;
            float c = y == 4 ? 0.01f : (y == 5 ? 0.99f : 0.4f);      /* row 4 black, row 5 white */
            im->rgb[3 * i] = im->rgb[3 * i + 1] = im->rgb[3 * i + 2] = c;
        }
    im->rgb[3 * (4 * W + 2) + 1] = 0.2f; /* one channel above: not under-exposed */
    const float z5 = im->z[2 * W + 5];
    uint32_t exposed, coloured;
    dynem__label_reliable(im, 0.05f, 0.95f, 16.8f, 0.0015f, 0.002f, &exposed, &coloured);
    assert_int_equal(coloured, W * H);
    assert_int_equal(exposed, W * H - 2 * W + 1);
    for (int y = 1; y < H - 1; ++y) /* interior of the plane: exact, every pixel flat */
        for (int x = 1; x <= 4; ++x) assert_true(im->flags[y * W + x] & DYNEM__PX_FLAT);
    assert_false(im->flags[2 * W + 5] & DYNEM__PX_FLAT);  /* next to the step */
    assert_false(im->flags[2 * W + 6] & DYNEM__PX_FLAT);
    assert_true(im->flags[2 * W + 8] & DYNEM__PX_FLAT);   /* flat far side */
    assert_false(im->flags[0] & DYNEM__PX_FLAT);          /* border: no full neighbourhood */
    assert_true(im->flags[4 * W + 2] & DYNEM__PX_EXPOSED);
    assert_false(im->flags[4 * W + 3] & DYNEM__PX_EXPOSED);
    assert_false(im->flags[5 * W + 3] & DYNEM__PX_RELIABLE);
    assert_true(im->flags[2 * W + 2] & DYNEM__PX_RELIABLE);
    assert_float_equal(im->z[2 * W + 2], 1.0f + 0.02f + 0.04f, 1e-6); /* a plane's own depth */
    assert_true(im->z[2 * W + 5] == z5);                               /* not flat: as measured */
    free_rgbd(im);
}

/* Flat pixels take the depth of their 3×3 plane fit (the mean of the 9 measured depths,
 * in double here), their x, y scaled along the same ray; the rest keep theirs. On a
 * noisy slanted plane the error against the true plane falls by about 3. */
static void test_flat_pixels_take_plane_depth(void** state)
{
    (void)state;
    const int W = 40, H = 30;
    const size_t n = (size_t)W * H;
    dynem__rgbd* im = small_rgbd(W, H);
    float *z0 = malloc(n * sizeof(float)), *truth = malloc(n * sizeof(float));
    uint32_t rng = 12345;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const size_t i = (size_t)y * W + x;
            rng = rng * 1664525u + 1013904223u;
            truth[i] = 1.5f + 0.01f * x + 0.005f * y;
            const float noise = 0.004f * ((float)(rng >> 8) / (1 << 24) - 0.5f); /* ±2 mm */
            im->z[i] = z0[i] = x == 25 && y == 12 ? truth[i] + 0.3f : truth[i] + noise; /* one outlier */
            im->xyz[i] = 0.1f * im->z[i], im->xyz[n + i] = -0.2f * im->z[i];
            im->flags[i] = DYNEM__PX_DEPTH | DYNEM__PX_COLOUR;
            im->rgb[3 * i] = im->rgb[3 * i + 1] = im->rgb[3 * i + 2] = 0.4f;
        }
    uint32_t exposed, coloured;
    dynem__label_reliable(im, 0.05f, 0.95f, 16.8f, 0.0015f, 0.002f, &exposed, &coloured);
    double raw = 0, fitted = 0;
    int flat = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const size_t i = (size_t)y * W + x;
            double want = z0[i];
            if (im->flags[i] & DYNEM__PX_FLAT) {
                want = 0;
                for (int dy = -1; dy <= 1; ++dy)
                    for (int dx = -1; dx <= 1; ++dx) want += z0[i + dy * W + dx] / 9.0;
                raw += (z0[i] - truth[i]) * (double)(z0[i] - truth[i]);
                fitted += (im->z[i] - truth[i]) * (double)(im->z[i] - truth[i]);
                flat++;
            }
            assert_float_equal(im->z[i], want, 1e-5);
            assert_float_equal(im->xyz[i], 0.1 * want, 1e-5);
            assert_float_equal(im->xyz[n + i], -0.2 * want, 1e-5);
        }
    for (int dy = -1; dy <= 1; ++dy) /* around the outlier: no plane */
        for (int dx = -1; dx <= 1; ++dx) assert_false(im->flags[(12 + dy) * W + 25 + dx] & DYNEM__PX_FLAT);
    printf("plane depth: %d flat pixels, rms %.2f mm measured, %.2f mm fitted\n", flat, 1e3 * sqrt(raw / flat),
           1e3 * sqrt(fitted / flat));
    assert_true(flat > (W - 2) * (H - 2) - 9 - 50);
    assert_true(fitted < 0.45 * raw); /* variance; 1/9 for independent noise, minus neighbours' overlap at the borders */
    free(z0), free(truth);
    free_rgbd(im);
}

static void check_hole_filling(int W, int H)
{
    dynem__rgbd* im = small_rgbd(W, H);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            size_t i = (size_t)y * W + x;
            bool hole = (x >= 7 && x <= 11 && y >= 4 && y <= 8) || (x == 0 && y == 0);
            if (hole) continue;
            im->z[i] = 1 + 0.1f * x + 0.05f * y + 0.3f * ((x * 7 + y * 3) % 5 == 0);
            im->flags[i] = DYNEM__PX_DEPTH | ((x + y) % 4 ? DYNEM__PX_FLAT : 0); /* some non-sources */
        }
    float* z0 = malloc(sizeof(float) * W * H);
    uint8_t* f0 = malloc((size_t)W * H);
    memcpy(z0, im->z, sizeof(float) * W * H);
    memcpy(f0, im->flags, (size_t)W * H);
    uint32_t filled = dynem__fill_holes(im);
    static const int dirs[8][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1}, {1, 1}, {-1, -1}, {1, -1}, {-1, 1}};
    uint32_t expect_filled = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            size_t i = (size_t)y * W + x;
            if (f0[i] & DYNEM__PX_DEPTH) {
                assert_true(im->z[i] == z0[i]);
                continue;
            }
            double num = 0, den = 0;
            for (int d = 0; d < 8; ++d) {
                for (int s = 1;; ++s) {
                    int qx = x + s * dirs[d][0], qy = y + s * dirs[d][1];
                    if (qx < 0 || qy < 0 || qx >= W || qy >= H) break;
                    size_t q = (size_t)qy * W + qx;
                    if ((f0[q] & (DYNEM__PX_DEPTH | DYNEM__PX_FLAT)) == (DYNEM__PX_DEPTH | DYNEM__PX_FLAT)) {
                        double dist = s * ((dirs[d][0] && dirs[d][1]) ? sqrt(2.0) : 1.0);
                        double w = 1 - dist / W;
                        num += w * z0[q], den += w;
                        break;
                    }
                }
            }
            assert_true(den > 0);
            expect_filled++;
            assert_true(im->flags[i] & DYNEM__PX_FILLED);
            assert_true(fabs(im->z[i] - num / den) < 1e-4);
        }
    assert_int_equal(filled, expect_filled);
    free(z0), free(f0);
    free_rgbd(im);
}

static void test_hole_filling_brute_force(void** state)
{
    (void)state;
    check_hole_filling(20, 14); /* many holes: the 8 sweeps */
    check_hole_filling(64, 40); /* few holes: the walks */
}

static void test_nv21_and_rgba_sampling(void** state)
{
    (void)state;
    uint8_t y[16 * 8], vu[16 * 4];
    /* a colour: sRGB (200, 100, 50) → full-range BT.601 */
    float R = 200, G = 100, B = 50;
    float Y = 0.299f * R + 0.587f * G + 0.114f * B;
    float U = -0.168736f * R - 0.331264f * G + 0.5f * B + 128, V = 0.5f * R - 0.418688f * G - 0.081312f * B + 128;
    memset(y, (int)lrintf(Y), sizeof y);
    for (int i = 0; i < 16 * 4; i += 2) vu[i] = (uint8_t)lrintf(V), vu[i + 1] = (uint8_t)lrintf(U);
    dynem__image img = {.format = DYNEM_PIXEL_NV21, .width = 16, .height = 8, .planes = {y, vu}, .strides = {16, 16}};
    dynem_intrinsics k = {.fx = 10, .fy = 10, .cx = 7.5f, .cy = 3.5f};
    float p[3] = {0.1f, 0.05f, 1}, rgb[3];
    assert_true(dynem__sample_colour(&img, &k, p, rgb));
    assert_true(fabsf(rgb[0] - dynem__srgb_to_linear(200 / 255.f)) < 6e-3f);
    assert_true(fabsf(rgb[1] - dynem__srgb_to_linear(100 / 255.f)) < 4e-3f);
    assert_true(fabsf(rgb[2] - dynem__srgb_to_linear(50 / 255.f)) < 4e-3f);
    float far[3] = {5, 0, 1}, behind[3] = {0, 0, -1};
    assert_false(dynem__sample_colour(&img, &k, far, rgb));
    assert_false(dynem__sample_colour(&img, &k, behind, rgb));
    uint8_t rgba[4 * 4 * 4];
    for (int i = 0; i < 16; ++i) rgba[4 * i] = 255, rgba[4 * i + 1] = 128, rgba[4 * i + 2] = 0, rgba[4 * i + 3] = 7;
    dynem__image im2 = {.format = DYNEM_PIXEL_RGBA8, .width = 4, .height = 4, .planes = {rgba}, .strides = {16}};
    dynem_intrinsics k2 = {.fx = 4, .fy = 4, .cx = 1.5f, .cy = 1.5f};
    float q[3] = {0, 0, 2};
    assert_true(dynem__sample_colour(&im2, &k2, q, rgb));
    assert_true(fabsf(rgb[0] - 1) < 1e-6f && fabsf(rgb[1] - 0.2158605f) < 1e-5f && rgb[2] == 0);
    /* distortion round trip (5 coefficients) */
    dynem_intrinsics kd = {.fx = 300, .fy = 300, .cx = 160, .cy = 120, .distortion_count = 5,
                           .distortion = {0.06f, -0.11f, 0.0006f, -0.0004f, 0.04f}};
    float pt[3] = {0.31f, -0.22f, 1}, u, v, xr, yr;
    const double ptd[3] = {pt[0], pt[1], pt[2]};
    double ue, ve;
    assert_true(oracle_project(&kd, ptd, &ue, &ve));
    assert_true(dynem__project(&kd, pt, &u, &v));
    assert_true(fabs(u - ue) < 1e-3 && fabs(v - ve) < 1e-3);
    dynem__unproject(&kd, (float)ue, (float)ve, &xr, &yr);
    assert_true(fabsf(xr - 0.31f) < 1e-5f && fabsf(yr + 0.22f) < 1e-5f);
}

/* RGBA8 frames in bulk (frame.c's vectorised offsets and table): every depth pixel's
 * colour, and every filled pixel's, is the colour image's nearest sample at the pixel's
 * colour-image position as rgbd_build and rgbd_colour_filled leave it in im->cam (sampled
 * here one at a time: bounds, rounding, row stride, 4 bytes a pixel, sRGB → linear), or
 * none where that falls outside; pixels without a sample keep their old rgb. A tilted,
 * shifted colour camera whose view ends inside the depth camera's (positions past every
 * edge), an odd colour size with padded rows, a colour per pixel. */
/* The colour a nearest sample at camera position (u, v) reads from an RGBA8 image (sRGB
 * bytes to linear), written out one pixel at a time; false outside the image. */
static bool nearest_sample(const uint8_t* rgba, int iw, int ih, int stride, float u, float v, float want[3])
{
    if (!(u >= -0.5f && v >= -0.5f && u < iw - 0.5f && v < ih - 0.5f)) return false;
    const int x = (int)(u + 0.5f), y = (int)(v + 0.5f);
    if (!(x < iw && y < ih)) return false;
    for (int c = 0; c < 3; ++c) want[c] = dynem__srgb_to_linear(rgba[y * stride + 4 * x + c] / 255.f);
    return true;
}

static void test_rgba_bulk_sampling(void** state)
{
    (void)state;
    enum { W = 40, H = 30, IW = 53, IH = 37, STRIDE = 4 * IW + 12 };
    const size_t n = (size_t)W * H;
    static uint8_t rgba[STRIDE * IH];
    for (int y = 0; y < IH; ++y)
        for (int x = 0; x < STRIDE; ++x) rgba[y * STRIDE + x] = (uint8_t)(x * 7 + y * 13 + (x % 4) * 61);
    const dynem__image img = {.format = DYNEM_PIXEL_RGBA8, .width = IW, .height = IH, .planes = {rgba},
                              .strides = {STRIDE}};
    const dynem_intrinsics dk = {.fx = 33, .fy = 33, .cx = 19.5f, .cy = 14.5f};
    const dynem_intrinsics ck = {.fx = 41, .fy = 43, .cx = 25.3f, .cy = 18.1f};
    float dpose[16], cpose[16];
    memcpy(dpose, I4, sizeof dpose);
    CGLM_ALIGN_MAT mat4 r;
    glm_rotate_make(r, 0.12f, (vec3){0.3f, 1, 0.2f});
    memcpy(cpose, r, sizeof cpose);
    cpose[12] = 0.04f, cpose[13] = -0.02f, cpose[14] = 0.01f;
    dynem__frame_geom g;
    dynem__frame_geom_make(dpose, cpose, &g);
    dynem__rgbd im = {.width = W, .height = H};
    im.xyz = calloc(2 * n, sizeof(float)), im.cam = calloc(3 * n, sizeof(float)), im.occ = calloc(n, sizeof(float));
    im.z = calloc(n, sizeof(float)), im.rgb = calloc(3 * n, sizeof(float)), im.flags = calloc(n, 1);
    im.rays = calloc(2 * n, sizeof(float)), im.fill_num = calloc(n, sizeof(float)), im.fill_den = calloc(n, sizeof(float));
    im.run_depth = calloc(n, sizeof(float)), im.run_dist = calloc(n, sizeof(float)), im.texel = calloc(n, sizeof(int32_t));
    im.pairs = calloc(6 * n, sizeof(float));
    assert_true(im.xyz && im.cam && im.occ && im.z && im.rgb && im.flags && im.rays && im.fill_num && im.fill_den &&
                im.run_depth && im.run_dist && im.texel && im.pairs);
    static float points[W * H * 4];
    uint32_t count = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            if ((x * 5 + y * 3) % 17 == 0) continue; /* holes, filled below */
            float* p = &points[4 * count++];
            const float z = 1.5f + 0.01f * x;
            p[0] = (x - dk.cx) / dk.fx * z, p[1] = (y - dk.cy) / dk.fy * z, p[2] = z, p[3] = 1;
        }
    for (size_t i = 0; i < 3 * n; ++i) im.rgb[i] = -7; /* the old values */
    dynem__rgbd_prepare_rays(&im, &dk);
    dynem__rgbd_build(&im, points, count, 0.5f, &dk, &g, &img, &ck);
    int sampled = 0, outside = 0;
    for (size_t px = 0; px < n; ++px) {
        assert_int_equal(im.flags[px] & DYNEM__PX_DEPTH, im.z[px] > 0 ? DYNEM__PX_DEPTH : 0);
        float want[3] = {-7, -7, -7};
        bool has = im.z[px] > 0 && nearest_sample(rgba, IW, IH, STRIDE, im.cam[px], im.cam[n + px], want);
        assert_int_equal(im.flags[px] & DYNEM__PX_COLOUR, has ? DYNEM__PX_COLOUR : 0);
        for (int c = 0; c < 3; ++c) assert_true(im.rgb[3 * px + c] == want[c]);
        sampled += has, outside += im.z[px] > 0 && !has;
    }
    assert_true(sampled > (int)n / 2 && outside > (int)n / 20); /* both cases, many times */
    /* the holes, filled at a depth, sampled at their reconstructed points */
    int filled = 0;
    for (size_t px = 0; px < n; ++px)
        if (!(im.flags[px] & DYNEM__PX_DEPTH)) im.flags[px] = DYNEM__PX_FILLED, im.z[px] = 1.6f, filled++;
    float* before = malloc(3 * n * sizeof(float));
    assert_non_null(before);
    memcpy(before, im.rgb, 3 * n * sizeof(float));
    dynem__rgbd_colour_filled(&im, &g, &img, &ck);
    int k = 0, filled_sampled = 0;
    for (size_t px = 0; px < n; ++px) {
        if (!(im.flags[px] & DYNEM__PX_FILLED)) {
            for (int c = 0; c < 3; ++c) assert_true(im.rgb[3 * px + c] == before[3 * px + c]);
            continue;
        }
        const float u = im.cam[k], v = im.cam[n + k]; /* the k-th filled pixel's position */
        k++;
        float want[3] = {-7, -7, -7};
        bool has = nearest_sample(rgba, IW, IH, STRIDE, u, v, want);
        assert_int_equal(im.flags[px] & DYNEM__PX_COLOUR, has ? DYNEM__PX_COLOUR : 0);
        for (int c = 0; c < 3; ++c) assert_true(im.rgb[3 * px + c] == want[c]);
        filled_sampled += has;
    }
    assert_int_equal(k, filled);
    assert_true(filled > 50 && filled_sampled > filled / 2 && filled_sampled < filled);
    free(before);
    void* bufs[] = {im.xyz, im.cam, im.occ, im.z, im.rgb, im.flags, im.rays, im.fill_num, im.fill_den, im.run_depth,
                    im.run_dist, im.texel, im.pairs};
    for (size_t i = 0; i < sizeof bufs / sizeof bufs[0]; ++i) free(bufs[i]);
}

/* ------------------------------------------------------------------ colour correction */

static void sums_from(dynem__pair_sums* s, const float (*c)[3], const float (*r)[3], int n)
{
    memset(s, 0, sizeof *s);
    for (int i = 0; i < n; ++i) {
        double ct[4] = {c[i][0], c[i][1], c[i][2], 1};
        for (int a = 0; a < 4; ++a) {
            for (int b = 0; b < 4; ++b) s->cc[a][b] += ct[a] * ct[b];
            for (int o = 0; o < 3; ++o) s->cr[a][o] += ct[a] * r[i][o];
        }
        s->rr += r[i][0] * r[i][0] + r[i][1] * r[i][1] + r[i][2] * r[i][2];
    }
    s->n = n;
}

static void test_correction_closed_form(void** state)
{
    (void)state;
    enum { N = 500 };
    static float c[N][3], r[N][3];
    const float G[3] = {1.3f, 0.9f, 0.7f};
    const float M3[3][3] = {{1.1f, 0.1f, 0.0f}, {0.05f, 0.9f, 0.05f}, {0.0f, 0.2f, 1.2f}}; /* M3[out][in] */
    uint64_t seed = 3;
    for (int i = 0; i < N; ++i)
        for (int k = 0; k < 3; ++k) {
            seed = seed * 6364136223846793005ull + 1442695040888963407ull;
            c[i][k] = (float)((seed >> 40) * (1.0 / 16777216.0)) * 0.8f + 0.05f;
        }
    dynem__pair_sums s;
    float M[16];
    double mse;
    /* diagonal gains */
    for (int i = 0; i < N; ++i)
        for (int k = 0; k < 3; ++k) r[i][k] = G[k] * c[i][k];
    sums_from(&s, c, r, N);
    dynem__solve_correction(&s, DYNEM_COLOUR_MODEL_DIAGONAL, I4, M, &mse);
    for (int k = 0; k < 3; ++k) assert_true(fabsf(M[k * 5] - G[k]) < 2e-3f);
    assert_true(M[1] == 0 && M[4] == 0 && M[12] == 0);
    assert_true(mse < 1e-6);
    /* full 3×3 (cross terms pulled toward the previous matrix: a small bias only) */
    for (int i = 0; i < N; ++i)
        for (int o = 0; o < 3; ++o) r[i][o] = M3[o][0] * c[i][0] + M3[o][1] * c[i][1] + M3[o][2] * c[i][2];
    sums_from(&s, c, r, N);
    dynem__solve_correction(&s, DYNEM_COLOUR_MODEL_LINEAR3X3, I4, M, &mse);
    for (int o = 0; o < 3; ++o)
        for (int a = 0; a < 3; ++a) assert_true(fabsf(M[a * 4 + o] - M3[o][a]) < 0.03f);
    assert_true(mse < 1e-4);
    /* affine: offset recovered */
    for (int i = 0; i < N; ++i)
        for (int o = 0; o < 3; ++o) r[i][o] = G[o] * c[i][o] + 0.02f;
    sums_from(&s, c, r, N);
    dynem__solve_correction(&s, DYNEM_COLOUR_MODEL_AFFINE, I4, M, &mse);
    for (int o = 0; o < 3; ++o) assert_true(fabsf(M[12 + o] - 0.02f) < 0.01f && fabsf(M[o * 5] - G[o]) < 0.03f);
    /* inverse */
    float inv[16], P[16];
    assert_true(dynem__colour_inverse(M, inv));
    CGLM_ALIGN_MAT mat4 gm, ginv, gp;
    memcpy(gm, M, sizeof gm), memcpy(ginv, inv, sizeof ginv);
    glm_mat4_mul(gm, ginv, gp);
    memcpy(P, gp, sizeof P);
    for (int i = 0; i < 16; ++i) assert_true(fabsf(P[i] - I4[i]) < 1e-5f);
    float zero[16] = {0};
    zero[15] = 1;
    assert_false(dynem__colour_inverse(zero, inv));
}

static void test_one_colour_and_degenerate_pairs(void** state)
{
    (void)state;
    enum { N = 300 };
    static float c[N][3], r[N][3];
    for (int i = 0; i < N; ++i) c[i][0] = 0.4f, c[i][1] = 0.2f, c[i][2] = 0.1f, r[i][0] = 0.5f, r[i][1] = 0.25f, r[i][2] = 0.125f;
    dynem__pair_sums s;
    float M[16];
    double mse;
    const int models[] = {DYNEM_COLOUR_MODEL_LINEAR3X3, DYNEM_COLOUR_MODEL_AFFINE, DYNEM_COLOUR_MODEL_DIAGONAL};
    for (int m = 0; m < 3; ++m) {
        sums_from(&s, c, r, N); /* rank 1: singular normal equations */
        dynem__solve_correction(&s, models[m], I4, M, &mse);
        for (int i = 0; i < 16; ++i) assert_true(isfinite(M[i]) && fabsf(M[i]) <= 16);
        for (int o = 0; o < 3; ++o) {
            float out = M[o] * c[0][0] + M[4 + o] * c[0][1] + M[8 + o] * c[0][2] + M[12 + o];
            assert_true(fabsf(out - r[0][o]) < 0.01f); /* the one colour is mapped right */
        }
        float inv[16];
        assert_true(dynem__colour_inverse(M, inv));
        /* all black and saturated pair sets */
        static float black[N][3], white[N][3];
        for (int i = 0; i < N; ++i) white[i][0] = white[i][1] = white[i][2] = 1;
        sums_from(&s, black, white, N);
        dynem__solve_correction(&s, models[m], I4, M, &mse);
        for (int i = 0; i < 16; ++i) assert_true(isfinite(M[i]) && fabsf(M[i]) <= 16);
        sums_from(&s, white, white, N);
        dynem__solve_correction(&s, models[m], I4, M, &mse);
        for (int i = 0; i < 16; ++i) assert_true(isfinite(M[i]) && fabsf(M[i]) <= 16);
        sums_from(&s, c, r, 0); /* no pairs at all */
        dynem__solve_correction(&s, models[m], I4, M, &mse);
        for (int i = 0; i < 16; ++i) assert_true(fabsf(M[i] - I4[i]) < 1e-6f);
    }
}


/* The diagonal model's robust gains: exact on clean pairs; 20 % mismatched pairs and
 * noise in c (errors in variables, which bias least squares Σcr/Σc² toward 0) leave
 * them within 0.5 %; a large group sharing one rounding error is down-weighted; no
 * pairs, black pairs: the previous gains; always bounded. */
static void test_robust_gains(void** state)
{
    (void)state;
    enum { N = 4000 };
    static float pairs[N][6];
    const float G[3] = {1.3f, 0.9f, 0.7f}, prev[16] = {2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 1};
    uint64_t seed = 11;
#define RND() (seed = seed * 6364136223846793005ull + 1442695040888963407ull, (float)((seed >> 40) * (1.0 / 16777216.0)))
    for (int i = 0; i < N; ++i)
        for (int k = 0; k < 3; ++k) pairs[i][k] = 0.02f + 0.6f * RND(), pairs[i][3 + k] = G[k] * pairs[i][k];
    float M[16];
    assert_int_equal(dynem__robust_gains(&pairs[0][0], N, prev, M), N);
    for (int k = 0; k < 3; ++k) assert_true(fabsf(M[k * 5] - G[k]) < 2e-3f * G[k]);
    for (int i = 0; i < 16; ++i)
        if (i % 5 && i != 15) assert_true(M[i] == 0);
    /* mismatched pairs (another surface's colour) and noise in both c and r */
    double lsn[3] = {0}, lsd[3] = {0};
    for (int i = 0; i < N; ++i) {
        for (int k = 0; k < 3; ++k) {
            float truth = 0.01f + 0.1f * RND();
            float noise_c = 0.004f * (RND() - 0.5f) * 3.46f, noise_r = 0.004f * (RND() - 0.5f) * 3.46f;
            pairs[i][k] = truth + noise_c;
            pairs[i][3 + k] = G[k] * truth + noise_r;
        }
        if (i % 5 == 0)
            for (int k = 0; k < 3; ++k) pairs[i][3 + k] = 0.05f + 0.5f * RND();
        else
            for (int k = 0; k < 3; ++k) lsn[k] += pairs[i][k] * pairs[i][3 + k], lsd[k] += pairs[i][k] * pairs[i][k];
    }
    uint32_t in = dynem__robust_gains(&pairs[0][0], N, prev, M);
    assert_true(in > N / 4 && in <= N * 4 / 5 + N / 50); /* the mismatched fifth is out */
    for (int k = 0; k < 3; ++k) {
        assert_true(fabsf(M[k * 5] - G[k]) < 5e-3f * G[k]);
        /* least squares even on the clean pairs only is biased low by the noise in c */
        print_message("gain %d: robust %.4f least squares %.4f true %.4f\n", k, M[k * 5], lsn[k] / lsd[k], G[k]);
        assert_true(lsn[k] / lsd[k] < G[k] * 0.998);
    }
    /* a flat region: 1500 pairs of one quantised colour, all rounded 1 % off the same
     * way, beside 1000 distinct clean colours. Unweighted, the ratio of sums inherits
     * ~0.6 % of the shared error; the group's n^(-1/3) weight leaves ~0.1 %. */
    enum { FLAT = 1500 };
    double plain_c[3] = {0}, plain_r[3] = {0};
    for (int i = 0; i < FLAT + 1000; ++i)
        for (int k = 0; k < 3; ++k) {
            const float c = i < FLAT ? 0.3f : 0.02f + 0.6f * RND();
            pairs[i][k] = c, pairs[i][3 + k] = G[k] * c * (i < FLAT ? 1.01f : 1.0f);
            plain_c[k] += pairs[i][k], plain_r[k] += pairs[i][3 + k];
        }
    const float identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}; /* a small ridge pull */
    dynem__robust_gains(&pairs[0][0], FLAT + 1000, identity, M);
    for (int k = 0; k < 3; ++k) {
        print_message("gain %d with a flat region: %.5f, unweighted %.5f, true %.5f\n", k, M[k * 5],
                      plain_r[k] / plain_c[k], G[k]);
        assert_true(plain_r[k] / plain_c[k] > G[k] * 1.005);  /* the case tells the two apart */
        assert_true(fabsf(M[k * 5] - G[k]) < 2.5e-3f * G[k]);
    }
    /* no pairs, black pairs: previous gains; huge ratios: clamped */
    assert_int_equal(dynem__robust_gains(NULL, 0, prev, M), 0);
    for (int k = 0; k < 3; ++k) assert_true(fabsf(M[k * 5] - 2) < 1e-6f);
    memset(pairs, 0, sizeof pairs);
    dynem__robust_gains(&pairs[0][0], N, prev, M);
    for (int k = 0; k < 3; ++k) assert_true(fabsf(M[k * 5] - 2) < 1e-6f);
    for (int i = 0; i < N; ++i)
        for (int k = 0; k < 3; ++k) pairs[i][k] = 1e-3f, pairs[i][3 + k] = 0.9f;
    dynem__robust_gains(&pairs[0][0], N, prev, M);
    for (int i = 0; i < 16; ++i) assert_true(isfinite(M[i]) && fabsf(M[i]) <= 16);
#undef RND
}

/* ------------------------------------------------------------------ ABI hard cases */

static void test_create_defaults_and_bad_desc(void** state)
{
    (void)state;
    dynem_context* ctx;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    dynem_acquirer* a = NULL;
    dynem_acquirer_desc small = {.em_width = 64, .em_height = 32};
    assert_int_equal(dynem_acquirer_create(ctx, &small, &a), DYNEM_OK);
    dynem_em_view v;
    assert_int_equal(dynem_acquirer_em(a, &v), DYNEM_OK);
    assert_int_equal(v.width, 64);
    assert_int_equal(v.known_count, 0);
    dynem_frame_stats st = {0};
    assert_int_equal(dynem_acquirer_last_stats(a, &st), DYNEM_ERROR_NO_DATA);
    /* identity before the first estimate, spelt out (not the all-zero shorthand) */
    dynem_colour_correction corr;
    const float I34[12] = {1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0};
    assert_int_equal(dynem_acquirer_correction(a, &corr), DYNEM_OK);
    assert_memory_equal(corr.matrix, I34, sizeof I34);
    assert_memory_equal(corr.inverse, I34, sizeof I34);
    assert_int_equal(dynem_acquirer_correction(a, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_acquirer_correction(NULL, &corr), DYNEM_ERROR_INVALID_ARGUMENT);
    dynem_acquirer_destroy(a);
    dynem_acquirer_desc bad[] = {{.confidence_threshold = 1.5f}, {.exposure_low = 0.9f, .exposure_high = 0.5f},
                                 {.em_width = 100000}, {.trusted_radius = NAN}, {.colour_model = 99},
                                 {.origin = {INFINITY, 0, 0}}, {.struct_size = sizeof(dynem_acquirer_desc) + 4}};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
        a = (dynem_acquirer*)0x1;
        assert_int_not_equal(dynem_acquirer_create(ctx, &bad[i], &a), DYNEM_OK);
        assert_null(a);
        assert_true(strlen(dynem_last_error()) > 0);
    }
    assert_int_equal(dynem_acquirer_create(NULL, NULL, &a), DYNEM_ERROR_INVALID_ARGUMENT);
    dynem_acquirer_destroy(NULL);
    dynem_context_destroy(ctx);
}

static void test_wall_and_trusted_sphere(void** state)
{
    (void)state;
    rig* r = rig_new(NULL);
    float pose[16];
    pose_at(pose, 0, 0, 0.05f); /* inside the trusted sphere */
    const uint8_t grey[3] = {128, 128, 128};
    make_wall(r, pose, 1.0f, grey, 0);
    dynem_frame_stats st = submit(r);
    assert_int_equal(st.outcome, DYNEM_FRAME_ACCEPTED);
    assert_int_equal(st.points, DW * DH);
    assert_true(st.reliable > (DW - 2) * (DH - 2) * 9 / 10);
    dynem_em_view v;
    dynem_acquirer_em(r->acq, &v);
    float d[3] = {0, 0, 1};
    int32_t t = oracle_equirect_texel_f(EMW, EMH, d);
    assert_true(v.known[t]);
    assert_true(fabsf(v.depth[t] - 1.05f) < 0.01f);
    assert_true(fabsf(v.colour[3 * t] - dynem__srgb_to_linear(128 / 255.f)) < 1e-3f);
    uint32_t count;
    const uint32_t* changed = NULL;
    assert_int_equal(dynem_acquirer_changed_texels(r->acq, &changed, &count), DYNEM_OK); /* the public view */
    assert_ptr_equal(changed, dynem__acquirer_changed_texels(r->acq, &count));
    assert_int_equal(count, st.em_pixels_changed);
    assert_int_equal(count, v.known_count);
    for (uint32_t i = 0; i < count; ++i) assert_true(v.known[changed[i]]);
    assert_int_equal(dynem_acquirer_changed_texels(r->acq, NULL, &count), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_acquirer_changed_texels(NULL, &changed, &count), DYNEM_ERROR_INVALID_ARGUMENT);
    /* trusted: a nearer wall replaces the colour, depth averaged */
    const uint8_t dark[3] = {90, 90, 90};
    make_wall(r, pose, 0.5f, dark, 0.2);
    st = submit(r);
    assert_true(st.accepted);
    assert_true(fabsf(v.depth[t] - (1.05f + 0.55f) / 2) < 0.01f);
    rig_free(r);
}

/* The changed-texel list (for the SH update) lists each written texel once per frame,
 * frame after frame (the written-texel bits are cleared between frames): on a coarse EM
 * (~20 pixels per texel: each texel written many times a frame; the bits cleared by one
 * sweep) and on a fine one (a few hundred of 2M texels: cleared through the list). */
static void check_changed_list(int emw, int emh, int frames)
{
    rig* r = rig_new(NULL);
    dynem_acquirer_destroy(r->acq);
    dynem_acquirer_desc d = {.depth_width = DW, .depth_height = DH, .em_width = emw, .em_height = emh, .em_splat = splat};
    assert_int_equal(dynem_acquirer_create(r->ctx, &d, &r->acq), DYNEM_OK);
    float pose[16];
    pose_at(pose, 0, 0, 0.05f); /* trusted sphere: every frame rewrites the wall */
    const uint8_t grey[3] = {128, 128, 128};
    uint8_t* seen = calloc((size_t)emw * emh, 1);
    uint32_t first = 0;
    for (int k = 0; k < frames; ++k) {
        make_wall(r, pose, 1.0f, grey, 0.2 * k);
        dynem_frame_stats st = submit(r);
        assert_true(st.accepted);
        uint32_t count;
        const uint32_t* changed = dynem__acquirer_changed_texels(r->acq, &count);
        assert_int_equal(count, st.em_pixels_changed);
        if (k == 0) first = count;
        assert_true(count > 10);
        if (emw * emh < 10000) assert_true(count * 5 < st.reliable); /* coarse: many writes per texel */
        assert_int_equal(count, first);
        for (uint32_t i = 0; i < count; ++i) {
            assert_true(changed[i] < (uint32_t)(emw * emh));
            assert_int_equal(seen[changed[i]], 0);
            seen[changed[i]] = 1;
        }
        for (uint32_t i = 0; i < count; ++i) seen[changed[i]] = 0;
    }
    free(seen);
    rig_free(r);
}

static void test_changed_list_each_texel_once(void** state)
{
    (void)state;
    check_changed_list(40, 20, 600);
    check_changed_list(2000, 1000, 20);
}

/* Which pixels reach the EM: those inside one surface (all four neighbours linked: depth
 * within 3 % + 1 cm, both or neither clipped), plus the texel between a written pixel's
 * texel and its linked right (lower) neighbour's when they lie exactly two texels apart
 * (their mean). The pose is outside the trusted sphere. EMW = 360: one texel per degree,
 * a depth pixel spans ~1.9°, so neighbours' texels are often two apart. */
typedef struct expected_em {
    int32_t texel[DW * DH];
    float range[DW * DH];
    bool interior[DW * DH];
    float depth[EMW * EMH]; /* expected depth, 0 = unknown */
    float colour[EMW * EMH];  /* expected red channel */
} expected_em;

static void expect_em(const rig* r, const bool* split, const float* red, expected_em* e)
{
    const float* P = r->points;
    memset(e->depth, 0, sizeof e->depth);
    for (int i = 0; i < DW * DH; ++i) {
        float w[3];
        pose_apply(r->depth.camera.pose, &P[4 * i], w);
        e->texel[i] = oracle_equirect_texel_f(EMW, EMH, w);
        e->range[i] = sqrtf(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    }
    for (int y = 0; y < DH; ++y)
        for (int x = 0; x < DW; ++x) {
            int i = y * DW + x;
            bool in = x > 0 && y > 0 && x + 1 < DW && y + 1 < DH;
            for (int k = 0; in && k < 4; ++k) {
                int j = k == 0 ? i - 1 : k == 1 ? i + 1 : k == 2 ? i - DW : i + DW;
                in = split[j] == split[i];
            }
            e->interior[i] = in;
        }
    /* in pixel order, as the update: the pixel, then its gaps (one wall: no overlaps) */
    for (int i = 0; i < DW * DH; ++i) {
        if (!e->interior[i]) continue;
        int32_t t = e->texel[i];
        e->depth[t] = e->range[i], e->colour[t] = red[i];
        const int nb[2] = {i + 1, i + DW}, step[2] = {1, EMW};
        for (int k = 0; k < 2; ++k)
            if (split[nb[k]] == split[i] && e->texel[nb[k]] - t == 2 * step[k] && !e->depth[t + step[k]])
                e->depth[t + step[k]] = 0.5f * (e->range[i] + e->range[nb[k]]),
                e->colour[t + step[k]] = 0.5f * (red[i] + red[nb[k]]);
    }
}

static void check_em(const rig* r, const expected_em* e, uint32_t* gaps)
{
    dynem_em_view v;
    assert_int_equal(dynem_acquirer_em(r->acq, &v), DYNEM_OK);
    uint32_t known = 0, n_gaps = 0;
    for (int t = 0; t < EMW * EMH; ++t) {
        assert_int_equal(v.known[t] != 0, e->depth[t] > 0);
        if (!v.known[t]) continue;
        known++;
        assert_float_equal(v.depth[t], e->depth[t], 1e-4f);
        assert_float_equal(v.colour[3 * t], e->colour[t], 1e-3f);
    }
    assert_int_equal(v.known_count, known);
    for (int t = 0; t < EMW * EMH; ++t) {
        bool pixel = false;
        for (int i = 0; i < DW * DH && !pixel; ++i) pixel = e->interior[i] && e->texel[i] == t;
        n_gaps += e->depth[t] > 0 && !pixel;
    }
    *gaps = n_gaps;
}

static void test_surface_interior_gaps_and_nearer_depth(void** state)
{
    (void)state;
    float pose[16];
    pose_at(pose, 0, 0, 0.2f);
    const uint8_t grey[3] = {128, 128, 128};
    static expected_em e;
    bool split[DW * DH];
    float red[DW * DH];
    /* one wall, its colour a horizontal ramp (gaps take the neighbours' mean), the right
     * part of the colour image white: depth column x samples colour column 2x + 1 (same
     * pose, fx 30 → 60), so columns ≥ 20 clip. The clip border (columns 19, 20) is left
     * out, the clipped interior written (clipped lights belong in the EM). */
    rig* r = rig_new(NULL);
    make_wall(r, pose, 1.0f, grey, 0);
    for (int y = 0; y < CH; ++y)
        for (int x = 0; x < CW; ++x) memset(&r->rgba[4 * (y * CW + x)], x >= 41 ? 255 : 40 + 3 * x, 3);
    for (int i = 0; i < DW * DH; ++i) {
        int x = i % DW, cx = 2 * x + 1;
        split[i] = x >= 20;
        red[i] = dynem__srgb_to_linear((cx >= 41 ? 255 : 40 + 3 * cx) / 255.f);
    }
    expect_em(r, split, red, &e);
    assert_true(submit(r).accepted);
    uint32_t gaps;
    check_em(r, &e, &gaps);
    assert_true(gaps > 50); /* the gap rule did something here */
    rig_free(r);

    /* a depth step: the right half of the wall 1 m farther. No texel takes a depth
     * between the two surfaces, and the near side's edge column (15) stays out. (The far
     * side next to the edge is also hidden from the colour camera's 3×3 occlusion cells,
     * frame.c, so it is not checked pixel by pixel.) */
    r = rig_new(NULL);
    make_wall(r, pose, 1.0f, grey, 0);
    for (int i = 0; i < DW * DH; ++i) {
        split[i] = i % DW >= DW / 2;
        if (split[i]) for (int k = 0; k < 3; ++k) r->points[4 * i + k] *= 2;
    }
    expect_em(r, split, red, &e);
    assert_true(submit(r).accepted);
    dynem_em_view v;
    dynem_acquirer_em(r->acq, &v);
    for (int t = 0; t < EMW * EMH; ++t) {
        if (!v.known[t]) continue;
        double d[3];
        oracle_equirect_dir(EMW, EMH, t % EMW, t / EMW, d);
        const float near = 1.2f / d[2], far = 2.2f / d[2]; /* the planes z = 1.2, 2.2 */
        assert_true(fabsf(v.depth[t] - near) < 0.03f * near || fabsf(v.depth[t] - far) < 0.03f * far);
    }
    for (int y = 1; y + 1 < DH; ++y) {
        const int i = y * DW + DW / 2 - 1; /* near side, next to the edge */
        if (!(e.depth[e.texel[i]] > 0)) assert_false(v.known[e.texel[i]]); /* unless an interior pixel or gap */
        const int j = y * DW + 8; /* well inside the near side */
        assert_true(v.known[e.texel[j]]);
        assert_float_equal(v.depth[e.texel[j]], e.range[j], 1e-4f);
    }
    /* a nearer surface replaces the depth (it hides the stored one: a mean with the
     * stored range would be neither's); the same surface again is averaged */
    const int left = 11 * DW + 8, right = 11 * DW + 24; /* interior pixels of both halves */
    assert_float_equal(v.depth[e.texel[right]], e.range[right], 1e-4f); /* the far half, ~2.2 m */
    make_wall(r, pose, 0.6f, grey, 0.2);
    float wl[3], wr[3];
    pose_apply(pose, &r->points[4 * left], wl);
    pose_apply(pose, &r->points[4 * right], wr);
    const float rl = sqrtf(wl[0] * wl[0] + wl[1] * wl[1] + wl[2] * wl[2]);
    const float rr = sqrtf(wr[0] * wr[0] + wr[1] * wr[1] + wr[2] * wr[2]);
    const int32_t nl = oracle_equirect_texel_f(EMW, EMH, wl), nr = oracle_equirect_texel_f(EMW, EMH, wr);
    assert_true(v.known[nl] && v.depth[nl] > 1.1f && v.known[nr] && v.depth[nr] > 2.1f); /* hidden from now on */
    assert_true(submit(r).accepted);
    assert_float_equal(v.depth[nr], rr, 1e-4f);
    assert_float_equal(v.depth[nl], rl, 1e-4f);
    /* the same surface again, 2 mm farther (within 3σ): the mean */
    make_wall(r, pose, 0.602f, grey, 0.4);
    assert_true(submit(r).accepted);
    float wl2[3];
    pose_apply(pose, &r->points[4 * left], wl2);
    assert_int_equal(oracle_equirect_texel_f(EMW, EMH, wl2), nl);
    const float rl2 = sqrtf(wl2[0] * wl2[0] + wl2[1] * wl2[1] + wl2[2] * wl2[2]);
    assert_float_equal(v.depth[nl], (rl + rl2) / 2, 1e-4f);
    rig_free(r);
}

/* DYNEM_EM_SPLAT_TRIANGLES against a brute force in double precision: every EM texel
 * centre is looked up in every triangle of the pixel grid (in EM coordinates), and takes
 * the barycentric blend of its corners' colour and range. A triangle counts when its three
 * corners are linked (depth within 3 % + 1 cm, none on a clip border). The frame looks
 * along +Z, so its triangles straddle the seam (φ = 0); at 360×180 a pixel spans ~2 texels,
 * at 720×360 ~4. Pitched 1.2 rad toward a pole (its top row passes within 1° of it), φ
 * stretches: boxes grow to 11 (360) and 20 (720) texels across, which takes the windows
 * over 16 centres (23 / 68 of the 92 groups), groups whose boxes together need over 32
 * (2 at 360: those over 4×4 refused) and the scalar path (76 / 630 triangles). */
/* step: the right half of the wall 1 m farther (2 m) and the colour camera 11 cm to the
 * right, so that it sees the far wall next to the step: the near side's last pixels
 * then take the colour of their inward neighbours (colour_from_inside). */
static bool depth_within(double za, double zb) { return fabs(za - zb) <= 0.03 * fmin(za, zb) + 0.01; }

static void check_triangles(int emw, bool clip_region, bool step, double pitch)
{
    const int emh = emw / 2;
    rig* r = calloc(1, sizeof *r);
    assert_int_equal(dynem_context_create(NULL, &r->ctx), DYNEM_OK);
    dynem_acquirer_desc d = {.struct_size = sizeof d, .depth_width = DW, .depth_height = DH, .em_width = emw,
                             .em_height = emh, .em_splat = DYNEM_EM_SPLAT_TRIANGLES};
    assert_int_equal(dynem_acquirer_create(r->ctx, &d, &r->acq), DYNEM_OK);
    float pose[16];
    pose_at(pose, 0, 0, 0.2f);
    const double cp = cos(pitch), sp = sin(pitch); /* about x: forward (0, 0, 1) → (0, −sin, cos) */
    pose[5] = (float)cp, pose[6] = (float)sp, pose[9] = (float)-sp, pose[10] = (float)cp;
    const uint8_t grey[3] = {128, 128, 128};
    make_wall(r, pose, 1.0f, grey, 0);
    const double colour_dx = step ? 0.11 : 0; /* 6.6 / 3.3 colour pixels: no ties in the rounding */
    if (step) {
        for (int i = 0; i < DW * DH; ++i)
            if (i % DW >= DW / 2)
                for (int k = 0; k < 3; ++k) r->points[4 * i + k] *= 2;
        r->colour.camera.pose[12] += (float)colour_dx;
    }
    for (int y = 0; y < CH; ++y)
        for (int x = 0; x < CW; ++x) memset(&r->rgba[4 * (y * CW + x)], clip_region && x >= 41 ? 255 : 40 + 3 * x, 3);
    double U[DW * DH], V[DW * DH], R[DW * DH], C[DW * DH], Z[DW * DH];
    bool clipped[DW * DH], border[DW * DH], located[DW * DH], near_step[DW * DH];
    for (int i = 0; i < DW * DH; ++i) {
        const double sx = r->points[4 * i], sy = r->points[4 * i + 1];
        Z[i] = r->points[4 * i + 2];
        const double px = sx, py = cp * sy - sp * Z[i], pz = sp * sy + cp * Z[i] + 0.2; /* world = EM frame */
        R[i] = sqrt(px * px + py * py + pz * pz);
        U[i] = atan2(px, pz) * emw / (2 * M_PI); /* in (−W/2, W/2]: the frame is around +Z */
        V[i] = acos(py / R[i]) * emh / M_PI;
        /* the colour column the pixel samples (fx 30 → 60; nearest) */
        const double cu = 60 * (sx - colour_dx) / Z[i] + 31.5;
        located[i] = cu >= -0.5 && cu < CW - 0.5;
        /* without the step, centres fall on ties (2x + 0.5): the implementation's float
         * rounding gives 2x + 1 */
        const int cx = !step ? 2 * (i % DW) + 1 : located[i] ? (int)floor(cu + 0.5) : 0;
        const int code = clip_region && cx >= 41 ? 255 : 40 + 3 * cx;
        C[i] = dynem__srgb_to_linear(code / 255.f);
        clipped[i] = code == 255;
    }
    /* near side of a depth step: a located 4-neighbour beyond the tolerance and farther */
    for (int i = 0; i < DW * DH; ++i) {
        const int x = i % DW, y = i / DW, nb[4] = {x > 0 ? i - 1 : -1, x + 1 < DW ? i + 1 : -1,
                                                   y > 0 ? i - DW : -1, y + 1 < DH ? i + DW : -1};
        near_step[i] = false;
        for (int k = 0; k < 4; ++k)
            near_step[i] |= located[i] && nb[k] >= 0 && located[nb[k]] && !depth_within(Z[i], Z[nb[k]]) &&
                            Z[nb[k]] > Z[i];
    }
    double C0[DW * DH]; /* the colours before, to show that the test tells them apart */
    memcpy(C0, C, sizeof C0);
    for (int i = 0; i < DW * DH; ++i) {
        if (!near_step[i]) continue;
        const int x = i % DW, y = i / DW;
        /* the neighbour across from the step (left of a step to the right, etc.) */
        const int nb[4] = {x > 0 ? i - 1 : -1, x + 1 < DW ? i + 1 : -1, y > 0 ? i - DW : -1, y + 1 < DH ? i + DW : -1};
        const int across[4] = {nb[1], nb[0], nb[3], nb[2]};
        for (int k = 0; k < 4; ++k) {
            const int j = across[k], o = nb[k];
            if (j < 0 || !located[j] || depth_within(Z[i], Z[j]) || Z[j] < Z[i]) continue; /* no step there */
            if (o < 0 || !located[o] || near_step[o] || !depth_within(Z[i], Z[o]) || clipped[o] != clipped[i])
                continue;
            C[i] = C0[o];
            break;
        }
    }
    for (int i = 0; i < DW * DH; ++i) {
        const int x = i % DW, y = i / DW;
        border[i] = (x > 0 && clipped[i - 1] != clipped[i]) || (x + 1 < DW && clipped[i + 1] != clipped[i]) ||
                    (y > 0 && clipped[i - DW] != clipped[i]) || (y + 1 < DH && clipped[i + DW] != clipped[i]);
    }
    assert_true(submit(r).accepted);
    dynem_em_view v;
    assert_int_equal(dynem_acquirer_em(r->acq, &v), DYNEM_OK);
    int tested = 0, known = 0, moved = 0;
    double umin = 1e9, umax = -1e9, vmin = 1e9, vmax = -1e9;
    for (int i = 0; i < DW * DH; ++i)
        umin = fmin(umin, U[i]), umax = fmax(umax, U[i]), vmin = fmin(vmin, V[i]), vmax = fmax(vmax, V[i]);
    for (int t = 0; t < emw * emh; ++t) { /* nothing outside the frame's box */
        const int tu = t % emw, tv = t / emw, su = tu >= emw / 2 ? tu - emw : tu;
        if (su + 1 < umin - 1 || su > umax + 1 || tv + 1 < vmin - 1 || tv > vmax + 1) assert_false(v.known[t]);
    }
    for (int tv = (int)vmin - 1; tv <= (int)vmax + 1; ++tv)
        for (int tu = (int)floor(umin) - 1; tu <= (int)umax + 1; ++tu) {
            const double cu = tu + 0.5, cv = tv + 0.5;
            int hits = 0;
            double col = 0, col_before = 0, rng = 0, wmin = 1;
            for (int y = 0; y + 1 < DH; ++y)
                for (int x = 0; x + 1 < DW; ++x)
                    for (int tri = 0; tri < 2; ++tri) {
                        const int a = y * DW + x, p[3] = {tri ? a + 1 : a, tri ? a + DW + 1 : a + 1, a + DW};
                        bool ok = true;
                        for (int k = 0; k < 3; ++k)
                            ok &= located[p[k]] && !border[p[k]] && clipped[p[k]] == clipped[p[0]] &&
                                  depth_within(Z[p[k]], Z[p[(k + 1) % 3]]);
                        if (!ok) continue;
                        const double e1u = U[p[1]] - U[p[0]], e1v = V[p[1]] - V[p[0]], e2u = U[p[2]] - U[p[0]],
                                     e2v = V[p[2]] - V[p[0]], det = e1u * e2v - e2u * e1v;
                        const double w1 = ((cu - U[p[0]]) * e2v - e2u * (cv - V[p[0]])) / det;
                        const double w2 = (e1u * (cv - V[p[0]]) - (cu - U[p[0]]) * e1v) / det, w0 = 1 - w1 - w2;
                        const double m = fmin(w0, fmin(w1, w2));
                        if (m < -1e-9) continue;
                        hits++;
                        wmin = fmin(wmin, m);
                        col = w0 * C[p[0]] + w1 * C[p[1]] + w2 * C[p[2]];
                        col_before = w0 * C0[p[0]] + w1 * C0[p[1]] + w2 * C0[p[2]];
                        rng = w0 * R[p[0]] + w1 * R[p[1]] + w2 * R[p[2]];
                    }
            const int t = tv * emw + (tu < 0 ? tu + emw : tu);
            if (hits == 0) {
                assert_false(v.known[t]);
                continue;
            }
            if (hits > 1 || wmin < 1e-4) continue; /* on a shared edge: either triangle */
            tested++;
            known += v.known[t] != 0;
            assert_true(v.known[t]);
            assert_float_equal(v.colour[3 * t], col, 1e-4);
            assert_float_equal(v.depth[t], rng, 1e-4);
            moved += fabs(col - col_before) > 1e-3;
        }
    printf("triangles %dx%d%s: %d texels checked, %d with an inward colour\n", emw, emh,
           clip_region ? " (clipped region)" : step ? " (depth step)" : pitch != 0 ? " (pitched)" : "", tested, moved);
    assert_true(tested > (step ? 1000 : pitch != 0 ? 3000 : emw == 360 ? 1300 : 6000));
    if (step) assert_true(moved > 20);
    assert_int_equal(known, tested);
    rig_free(r);
}

static void test_triangles_against_brute_force(void** state)
{
    (void)state;
    check_triangles(360, false, false, 0);
    check_triangles(720, false, false, 0);
    check_triangles(360, true, false, 0);
    check_triangles(360, false, true, 0);
    check_triangles(360, false, false, 1.2);
    check_triangles(720, false, false, 1.2);
    /* a bad em_splat value is refused */
    dynem_context* ctx = NULL;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    dynem_acquirer_desc d = {.struct_size = sizeof d, .em_splat = (dynem_em_splat)7};
    dynem_acquirer* a = NULL;
    assert_int_equal(dynem_acquirer_create(ctx, &d, &a), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(a);
    dynem_context_destroy(ctx);
}

static void test_removal_and_backface(void** state)
{
    (void)state;
    rig* r = rig_new(NULL);
    float pose[16];
    pose_at(pose, 0, 0, 0.2f); /* outside the trusted sphere, on the +Z ray */
    const uint8_t grey[3] = {128, 128, 128};
    make_wall(r, pose, 1.0f, grey, 0);
    assert_true(submit(r).accepted);
    dynem_em_view v;
    dynem_acquirer_em(r->acq, &v);
    /* the object is removed: a wall 1 m farther. Only texels whose ray passes within 3 cm
     * of the device (≈ 8.5° around +Z) may take the farther surface. */
    make_wall(r, pose, 2.0f, grey, 0.2);
    dynem_frame_stats st = submit(r);
    assert_true(st.accepted);
    float c[3] = {0, 0, 1}, side[3] = {sinf(0.3f), 0, cosf(0.3f)};
    int32_t tc = oracle_equirect_texel_f(EMW, EMH, c), ts = oracle_equirect_texel_f(EMW, EMH, side);
    assert_true(fabsf(v.depth[tc] - 2.2f) < 0.02f);                /* removed */
    assert_true(fabsf(v.depth[ts] - 1.2f / cosf(0.3f)) < 0.02f);   /* kept: device not on that ray */
    /* backface: a device beyond the surface on the origin ray, looking back at it */
    rig* b = rig_new(NULL);
    float back[16] = {-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -1, 0, 0, 0, 2.0f, 1}; /* at z = 2, looking −Z (yaw 180°) */
    make_wall(b, back, 1.0f, grey, 0);
    st = submit(b);
    assert_int_equal(st.em_pixels_changed, 0);
    dynem_acquirer_em(b->acq, &v);
    assert_int_equal(v.known_count, 0);
    rig_free(b);
    rig_free(r);
}

static void test_points_at_and_behind_origin_and_zero(void** state)
{
    (void)state;
    float origin[3] = {0, 0, 1}; /* exactly on the wall's centre */
    rig* r = rig_new(origin);
    float pose[16];
    pose_at(pose, 0, 0, 0.95f);
    const uint8_t grey[3] = {128, 128, 128};
    make_wall(r, pose, 0.05f, grey, 0); /* wall through the origin */
    r->points[4 * (12 * DW + 16) + 0] = 0, r->points[4 * (12 * DW + 16) + 1] = 0; /* one point at the origin */
    dynem_frame_stats st = submit(r);
    dynem_em_view v;
    dynem_acquirer_em(r->acq, &v);
    for (size_t i = 0; i < (size_t)EMW * EMH; ++i) assert_true(isfinite(v.depth[i]) && isfinite(v.colour[3 * i]));
    (void)st;
    /* points beyond the origin, seen by a device on the other side of it: the texels
     * they land on get the range from the origin, the seam texels included (+Z) */
    rig* far = rig_new(NULL);
    pose_at(pose, 0, 0, -0.5f);
    make_wall(far, pose, 1.5f, grey, 0);
    st = submit(far);
    assert_true(st.accepted);
    dynem_acquirer_em(far->acq, &v);
    /* pixels (16, 12) and (14, 12) land at world (0.025, 0.025, 1) and (-0.075, 0.025, 1) */
    float fwd[3] = {0.025f, 0.025f, 1}, left[3] = {-0.075f, 0.025f, 1};
    int32_t t0 = oracle_equirect_texel_f(EMW, EMH, fwd), t1 = oracle_equirect_texel_f(EMW, EMH, left);
    assert_int_equal(t0 % EMW, 1);
    assert_int_equal(t1 % EMW, EMW - 5); /* across the seam */
    assert_true(v.known[t0] && v.known[t1]);
    assert_true(fabsf(v.depth[t0] - sqrtf(1 + 2 * 0.025f * 0.025f)) < 1e-3f);
    rig_free(far);
    /* only zero / negative-z points: nothing usable, not an error */
    rig* z = rig_new(NULL);
    pose_at(pose, 0, 0, 0);
    make_wall(z, pose, 1.0f, grey, 0);
    for (int i = 0; i < DW * DH; ++i) {
        float* p = &z->points[4 * i];
        if (i % 2) p[0] = p[1] = p[2] = 0;
        else p[2] = -p[2];
    }
    st = submit(z);
    assert_int_equal(st.outcome, DYNEM_FRAME_EMPTY);
    dynem_acquirer_em(z->acq, &v);
    assert_int_equal(v.known_count, 0);
    rig_free(z);
    rig_free(r);
}

static void expect_invalid_and_untouched(rig* r, const char* needle)
{
    uint64_t h = em_hash(r);
    dynem_frame_stats before = {0}, after = {0};
    dynem_status had = dynem_acquirer_last_stats(r->acq, &before);
    assert_int_equal(dynem_acquirer_submit_depth(r->acq, &r->depth), DYNEM_ERROR_INVALID_ARGUMENT);
    if (needle) assert_non_null(strstr(dynem_last_error(), needle));
    assert_true(em_hash(r) == h);
    assert_int_equal(dynem_acquirer_last_stats(r->acq, &after), had);
    if (had == DYNEM_OK) assert_int_equal(after.index, before.index);
}

static void test_bad_input_leaves_em_untouched(void** state)
{
    (void)state;
    rig* r = rig_new(NULL);
    float pose[16];
    pose_at(pose, 0, 0, 0);
    const uint8_t grey[3] = {128, 128, 128};
    make_wall(r, pose, 1.0f, grey, 0);
    assert_true(submit(r).accepted);
    float save;
    /* NaN / Inf coordinates */
    save = r->points[4 * 7];
    r->points[4 * 7] = NAN;
    expect_invalid_and_untouched(r, "NaN or Inf");
    r->points[4 * 7] = INFINITY;
    expect_invalid_and_untouched(r, "NaN or Inf");
    r->points[4 * 7] = save;
    /* confidences outside [0, 1] */
    r->points[4 * 9 + 3] = 1.5f;
    expect_invalid_and_untouched(r, "confidence");
    r->points[4 * 9 + 3] = -0.1f;
    expect_invalid_and_untouched(r, "confidence");
    r->points[4 * 9 + 3] = NAN;
    expect_invalid_and_untouched(r, "confidence");
    r->points[4 * 9 + 3] = 1;
    /* non-orthonormal rotation: rejected, not normalised */
    r->depth.camera.pose[0] = 1.01f;
    expect_invalid_and_untouched(r, "orthonormal");
    r->depth.camera.pose[0] = -1; /* reflection */
    expect_invalid_and_untouched(r, NULL);
    r->depth.camera.pose[0] = 1;
    r->depth.camera.pose[3] = 0.5f; /* bottom row */
    expect_invalid_and_untouched(r, "bottom row");
    r->depth.camera.pose[3] = 0;
    r->depth.camera.pose[13] = NAN;
    expect_invalid_and_untouched(r, NULL);
    r->depth.camera.pose[13] = 0;
    /* intrinsics, distortion, timestamp, NULL points */
    r->depth.camera.intrinsics.fx = 0;
    expect_invalid_and_untouched(r, "fx");
    r->depth.camera.intrinsics.fx = 30;
    r->depth.camera.intrinsics.distortion_count = 4;
    expect_invalid_and_untouched(r, "distortion_count");
    r->depth.camera.intrinsics.distortion_count = 3;
    r->depth.camera.intrinsics.distortion[1] = NAN;
    expect_invalid_and_untouched(r, "distortion");
    r->depth.camera.intrinsics.distortion_count = 0;
    r->depth.timestamp = NAN;
    expect_invalid_and_untouched(r, "timestamp");
    r->depth.timestamp = 0;
    r->depth.points = NULL;
    expect_invalid_and_untouched(r, "NULL");
    r->depth.points = r->points;
    /* the camera size: 0 × 0 or the desc's depth size, anything else refused by name */
    r->depth.camera.width = DW + 1, r->depth.camera.height = DH;
    expect_invalid_and_untouched(r, "depth size");
    r->depth.camera.width = DW, r->depth.camera.height = 0;
    expect_invalid_and_untouched(r, "depth size");
    r->depth.camera.height = DH;
    assert_int_equal(dynem_acquirer_submit_depth(r->acq, &r->depth), DYNEM_OK);
    r->depth.camera.width = r->depth.camera.height = 0;
    assert_int_equal(dynem_acquirer_submit_depth(NULL, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_acquirer_submit_depth(r->acq, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_acquirer_submit_depth(NULL, &r->depth), DYNEM_ERROR_INVALID_ARGUMENT);
    /* bad colour frames: refused, ring unchanged */
    dynem_colour_frame c = r->colour;
    c.format = DYNEM_PIXEL_NV21, c.camera.width = 63, c.planes[1] = r->rgba;
    assert_int_equal(dynem_acquirer_submit_colour(r->acq, &c), DYNEM_ERROR_INVALID_ARGUMENT);
    c = r->colour;
    c.planes[0] = NULL;
    assert_int_equal(dynem_acquirer_submit_colour(r->acq, &c), DYNEM_ERROR_INVALID_ARGUMENT);
    c = r->colour;
    c.strides[0] = 10;
    assert_int_equal(dynem_acquirer_submit_colour(r->acq, &c), DYNEM_ERROR_INVALID_ARGUMENT);
    c = r->colour;
    c.camera.pose[5] = 2;
    assert_int_equal(dynem_acquirer_submit_colour(r->acq, &c), DYNEM_ERROR_INVALID_ARGUMENT);
    float o[3] = {NAN, 0, 0};
    assert_int_equal(dynem_acquirer_set_origin(r->acq, o), DYNEM_ERROR_INVALID_ARGUMENT);
    /* the valid frame still works afterwards */
    assert_int_equal(dynem_acquirer_submit_depth(r->acq, &r->depth), DYNEM_OK);
    rig_free(r);
}

static void test_empty_black_white_frames(void** state)
{
    (void)state;
    rig* r = rig_new(NULL);
    float pose[16];
    pose_at(pose, 0, 0, 0);
    const uint8_t grey[3] = {128, 128, 128}, black[3] = {0, 0, 0}, white[3] = {255, 255, 255};
    make_wall(r, pose, 1.0f, grey, 0);
    assert_true(submit(r).accepted);
    uint64_t h = em_hash(r);
    r->depth.point_count = 0;
    dynem_frame_stats st = submit(r);
    assert_int_equal(st.outcome, DYNEM_FRAME_EMPTY);
    assert_true(em_hash(r) == h);
    for (int k = 0; k < DYNEM_ACQUIRE_STAGE_COUNT; ++k) assert_true(st.stage_ms[k] == 0); /* no stage ran */
    make_wall(r, pose, 1.0f, black, 0.2);
    st = submit(r);
    assert_int_equal(st.outcome, DYNEM_FRAME_BADLY_EXPOSED);
    /* stages 1–2 ran (their times are this frame's, not the last accepted one's), 3–6 not */
    for (int k = DYNEM_ACQUIRE_STAGE_HOLES; k < DYNEM_ACQUIRE_STAGE_COUNT; ++k) assert_true(st.stage_ms[k] == 0);
    assert_true(em_hash(r) == h);
    make_wall(r, pose, 1.0f, white, 0.4);
    st = submit(r);
    assert_int_equal(st.outcome, DYNEM_FRAME_BADLY_EXPOSED);
    assert_true(em_hash(r) == h);
    rig_free(r);
}

/* matrix and inverse of a correction undo each other: M (Mi c + bi) + b = c, in double. */
static void expect_inverse_pair(const dynem_colour_correction* k)
{
    const float *M = k->matrix, *Mi = k->inverse;
    for (int col = 0; col < 4; ++col) /* the 3×4 product [M | b] · [Mi | bi] with (0 0 0 1) rows */
        for (int row = 0; row < 3; ++row) {
            double v = col == 3 ? M[9 + row] : 0;
            for (int j = 0; j < 3; ++j) v += (double)M[j * 3 + row] * Mi[col * 3 + j];
            assert_true(fabs(v - (col == row)) < 1e-5);
        }
}

static void test_one_colour_scene_through_abi(void** state)
{
    (void)state;
    rig* r = rig_new(NULL);
    float pose[16];
    pose_at(pose, 0, 0, 0);
    const uint8_t a[3] = {150, 110, 90}, b[3] = {180, 135, 112}; /* same wall, brighter exposure */
    make_wall(r, pose, 1.0f, a, 0);
    assert_true(submit(r).accepted);
    make_wall(r, pose, 1.0f, b, 0.2);
    dynem_frame_stats st = submit(r);
    assert_true(st.pairs > 64);
    assert_true(st.accepted);
    for (int k = 0; k < DYNEM_ACQUIRE_STAGE_COUNT; ++k) assert_true(st.stage_ms[k] >= 0 && isfinite(st.stage_ms[k]));
    dynem_colour_correction corr;
    assert_int_equal(dynem_acquirer_correction(r->acq, &corr), DYNEM_OK);
    assert_memory_equal(&corr, &st.correction, sizeof corr); /* the stats carry the same value */
    const float* m = corr.matrix;
    for (int i = 0; i < 12; ++i) assert_true(isfinite(m[i]) && isfinite(corr.inverse[i]) && fabsf(m[i]) <= 16);
    for (int o = 0; o < 3; ++o) {
        float cb = dynem__srgb_to_linear(b[o] / 255.f), ca = dynem__srgb_to_linear(a[o] / 255.f);
        assert_true(fabsf(m[o * 4] * cb - ca) < 2e-3f); /* M maps the frame colour to the reference */
    }
    expect_inverse_pair(&corr);
    /* the public helper inverts a forward matrix by the acquirer's own rule: bit-identical */
    dynem_colour_correction again;
    assert_int_equal(dynem_colour_correction_from_matrix(corr.matrix, &again), DYNEM_OK);
    assert_memory_equal(&again, &corr, sizeof corr);
    rig_free(r);
}

static void test_correction_from_matrix(void** state)
{
    (void)state;
    const float affine[12] = {2, 0.5f, 0, 0, 1, 0, 0.25f, 0, 4, 0.1f, -0.2f, 0.3f}; /* [M | b] */
    dynem_colour_correction c;
    assert_int_equal(dynem_colour_correction_from_matrix(affine, &c), DYNEM_OK);
    assert_memory_equal(c.matrix, affine, sizeof affine);
    expect_inverse_pair(&c);
    dynem_colour_correction untouched;
    memset(&untouched, 0x5a, sizeof untouched);
    c = untouched;
    const float singular[12] = {1, 2, 3, 2, 4, 6, 0, 0, 1, 0, 0, 0}; /* columns 1 and 2 parallel */
    assert_int_equal(dynem_colour_correction_from_matrix(singular, &c), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "singular"));
    float nan_m[12];
    memcpy(nan_m, affine, sizeof nan_m);
    nan_m[10] = NAN;
    assert_int_equal(dynem_colour_correction_from_matrix(nan_m, &c), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "matrix[10]"));
    assert_memory_equal(&c, &untouched, sizeof c);
    assert_int_equal(dynem_colour_correction_from_matrix(NULL, &c), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_colour_correction_from_matrix(affine, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
}

static void test_missing_and_late_colour(void** state)
{
    (void)state;
    rig* r = rig_new(NULL);
    float pose[16];
    pose_at(pose, 0, 0, 0);
    const uint8_t grey[3] = {128, 128, 128};
    make_wall(r, pose, 1.0f, grey, 10.0);
    /* no colour at all */
    assert_int_equal(dynem_acquirer_submit_depth(r->acq, &r->depth), DYNEM_OK);
    dynem_frame_stats st = {0};
    dynem_acquirer_last_stats(r->acq, &st);
    assert_int_equal(st.outcome, DYNEM_FRAME_NO_COLOUR);
    assert_true(st.colour_timestamp == -1);
    /* a colour frame 0.5 s away: too far */
    r->colour.timestamp = 10.5;
    assert_int_equal(dynem_acquirer_submit_colour(r->acq, &r->colour), DYNEM_OK);
    assert_int_equal(dynem_acquirer_submit_depth(r->acq, &r->depth), DYNEM_OK);
    dynem_acquirer_last_stats(r->acq, &st);
    assert_int_equal(st.outcome, DYNEM_FRAME_NO_COLOUR);
    dynem_em_view v;
    dynem_acquirer_em(r->acq, &v);
    assert_int_equal(v.known_count, 0);
    /* nearest of several buffered frames is used */
    r->colour.timestamp = 9.97;
    assert_int_equal(dynem_acquirer_submit_colour(r->acq, &r->colour), DYNEM_OK);
    r->colour.timestamp = 10.2;
    assert_int_equal(dynem_acquirer_submit_colour(r->acq, &r->colour), DYNEM_OK);
    assert_int_equal(dynem_acquirer_submit_depth(r->acq, &r->depth), DYNEM_OK);
    dynem_acquirer_last_stats(r->acq, &st);
    assert_true(st.accepted);
    assert_true(fabs(st.colour_timestamp - 9.97) < 1e-9);
    rig_free(r);
}

static void test_pose_jump(void** state)
{
    (void)state;
    rig* r = rig_new(NULL);
    float pose[16];
    pose_at(pose, 0, 0, 0);
    const uint8_t grey[3] = {128, 128, 128};
    make_wall(r, pose, 1.0f, grey, 0);
    assert_true(submit(r).accepted);
    uint64_t h = em_hash(r);
    pose_at(pose, 5, 0, 0);
    make_wall(r, pose, 1.0f, grey, 0.2);
    dynem_frame_stats st = submit(r);
    assert_int_equal(st.outcome, DYNEM_FRAME_POSE_JUMP);
    assert_false(st.accepted);
    assert_true(em_hash(r) == h);
    make_wall(r, pose, 1.0f, grey, 0.4); /* tracking continues from the new place */
    st = submit(r);
    assert_int_not_equal(st.outcome, DYNEM_FRAME_POSE_JUMP);
    rig_free(r);
}

static void test_set_origin_and_reset(void** state)
{
    (void)state;
    rig* r = rig_new(NULL);
    float pose[16];
    pose_at(pose, 0, 0, 0);
    const uint8_t grey[3] = {128, 128, 128};
    make_wall(r, pose, 1.0f, grey, 0);
    assert_true(submit(r).accepted);
    float o[3] = {0.1f, 0, 0};
    assert_int_equal(dynem_acquirer_set_origin(r->acq, o), DYNEM_OK);
    dynem_em_view v;
    dynem_acquirer_em(r->acq, &v);
    assert_int_equal(v.known_count, 0);
    assert_true(v.origin[0] == 0.1f);
    dynem_acquirer_reset(r->acq);
    dynem_frame_stats st = {0};
    assert_int_equal(dynem_acquirer_last_stats(r->acq, &st), DYNEM_ERROR_NO_DATA);
    rig_free(r);
}

/* ------------------------------------------------------------------ files */

static void test_em_exr_round_trip(void** state)
{
    (void)state;
    rig* r = rig_new(NULL);
    float pose[16];
    pose_at(pose, 0.02f, 0, 0);
    const uint8_t c[3] = {200, 90, 40};
    make_wall(r, pose, 1.0f, c, 0);
    assert_true(submit(r).accepted);
    dynem_em_view v;
    dynem_acquirer_em(r->acq, &v);
    char path[] = "/tmp/dynem-test-em-XXXXXX";
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    close(fd);
    assert_int_equal(dynem_em_write_exr(r->ctx, path, &v), DYNEM_OK);
    int w, h;
    float *col, *dep, org[3];
    uint8_t* known;
    assert_int_equal(dynem_em_read_exr(r->ctx, path, &w, &h, &col, &dep, &known, org), DYNEM_OK);
    assert_int_equal(w, EMW);
    assert_int_equal(h, EMH);
    assert_memory_equal(col, v.colour, (size_t)w * h * 12);
    assert_memory_equal(dep, v.depth, (size_t)w * h * 4);
    assert_memory_equal(known, v.known, (size_t)w * h);
    dynem_em_free(col), dynem_em_free(dep), dynem_em_free(known);
    /* truncated file */
    FILE* f = fopen(path, "r+b");
    assert_non_null(f);
    assert_int_equal(ftruncate(fileno(f), 400), 0);
    fclose(f);
    assert_int_not_equal(dynem_em_read_exr(r->ctx, path, &w, &h, &col, NULL, NULL, NULL), DYNEM_OK);
    unlink(path);
    assert_int_not_equal(dynem_em_read_exr(r->ctx, "/nonexistent/em.exr", &w, &h, NULL, NULL, NULL, NULL), DYNEM_OK);
    assert_int_equal(dynem_em_write_exr(r->ctx, "/nonexistent/dir/em.exr", &v), DYNEM_ERROR_IO);
    rig_free(r);
}

/* ------------------------------------------------------------------ synthetic sequence */

static void run_synth(dynem_colour_model model, dynem__em_eval* ev, int* accepted)
{
    dynem__synth_desc sd = {.seed = 3, .frames = 240}; /* the bench's path, first 48 frames */
    const int frames = 48;
    dynem__synth* s = dynem__synth_create(&sd);
    assert_non_null(s);
    dynem_context* ctx;
    dynem_context_create(NULL, &ctx);
    dynem_acquirer_desc d = {.em_width = 1000, .em_height = 500, .colour_model = model, .em_splat = splat};
    dynem__synth_origin(s, d.origin);
    dynem_acquirer* a;
    assert_int_equal(dynem_acquirer_create(ctx, &d, &a), DYNEM_OK);
    dynem__synth_frame f;
    assert_true(dynem__synth_frame_alloc(s, &f));
    float g0[3] = {0};
    *accepted = 0;
    for (int i = 0; i < frames; ++i) {
        dynem__synth_render(s, i, &f);
        if (i == 0) for (int k = 0; k < 3; ++k) g0[k] = f.exposure * f.wb[k];
        dynem_colour_frame c;
        dynem_depth_frame df;
        dynem__synth_colour_desc(s, &f, &c);
        dynem__synth_depth_desc(&f, &df);
        assert_int_equal(dynem_acquirer_submit_colour(a, &c), DYNEM_OK);
        assert_int_equal(dynem_acquirer_submit_depth(a, &df), DYNEM_OK);
        dynem_frame_stats st = {0};
        dynem_acquirer_last_stats(a, &st);
        *accepted += st.accepted;
        for (int k = 0; k < 12; ++k) assert_true(isfinite(st.correction.matrix[k]) && isfinite(st.correction.inverse[k]));
    }
    dynem_em_view em;
    dynem_acquirer_em(a, &em);
    dynem__synth_evaluate(s, &em, frames, 2, g0, ev);
    dynem__synth_frame_free(&f);
    dynem_acquirer_destroy(a);
    dynem_context_destroy(ctx);
    dynem__synth_destroy(s);
}

static void test_synthetic_sweep(void** state)
{
    (void)state;
    dynem__em_eval on, off;
    int acc_on, acc_off;
    run_synth(DYNEM_COLOUR_MODEL_DEFAULT, &on, &acc_on);
    run_synth(DYNEM_COLOUR_MODEL_NONE, &off, &acc_off);
    print_message("synthetic 48 frames: coverage %.3f colour %.4f (no correction %.4f) depth rms %.4f, accepted %d\n",
                  on.coverage, on.colour_rel_rms, off.colour_rel_rms, on.depth_rms_interior, acc_on);
    assert_true(acc_on >= 40);
    assert_int_equal(acc_off, 48);
    assert_true(on.seen > 1000);
    assert_true(on.coverage > 0.9);
    /* exposure drift: the correction must cut the error at least in half (the full
     * 240-frame comparison is `dynem bench --only acquire.frame`) */
    assert_true(on.colour_rel_rms < 0.5 * off.colour_rel_rms);
    assert_true(on.colour_rel_rms < 0.15);
    assert_true(off.colour_rel_rms > 0.15); /* the drift is really there */
    assert_true(on.depth_rms_interior < 0.3);
}

/* The default splat is the triangles: the same EM as DYNEM_EM_SPLAT_TRIANGLES, another
 * than DYNEM_EM_SPLAT_POINTS (a tilted wall, outside the trusted sphere). */
static void test_default_splat_is_triangles(void** state)
{
    (void)state;
    const dynem_em_splat kinds[3] = {DYNEM_EM_SPLAT_DEFAULT, DYNEM_EM_SPLAT_TRIANGLES, DYNEM_EM_SPLAT_POINTS};
    uint64_t hash[3];
    const dynem_em_splat saved = splat;
    for (int k = 0; k < 3; ++k) {
        splat = kinds[k];
        rig* r = rig_new(NULL);
        float pose[16];
        pose_at(pose, 0.05f, 0.02f, 0.2f);
        pose[0] = pose[10] = 0.8f, pose[2] = -0.6f, pose[8] = 0.6f; /* 37° about y */
        const uint8_t c[3] = {180, 120, 60};
        make_wall(r, pose, 1.2f, c, 0);
        assert_true(submit(r).accepted);
        hash[k] = em_hash(r);
        rig_free(r);
    }
    splat = saved;
    assert_true(hash[0] == hash[1]);
    assert_true(hash[0] != hash[2]);
}

static int with_points(void** state)
{
    (void)state;
    splat = DYNEM_EM_SPLAT_POINTS;
    return 0;
}

static int with_triangles(void** state)
{
    (void)state;
    splat = DYNEM_EM_SPLAT_DEFAULT; /* = TRIANGLES */
    return 0;
}

int main(void)
{
    /* the stages one by one, and the splats' own texels (points, then triangles) */
    const struct CMUnitTest stages[] = {
        cmocka_unit_test(test_equirect_seam_and_poles),
        cmocka_unit_test(test_flatness_and_exposure),
        cmocka_unit_test(test_flat_pixels_take_plane_depth),
        cmocka_unit_test(test_hole_filling_brute_force),
        cmocka_unit_test(test_nv21_and_rgba_sampling),
        cmocka_unit_test(test_rgba_bulk_sampling),
        cmocka_unit_test(test_correction_closed_form),
        cmocka_unit_test(test_one_colour_and_degenerate_pairs),
        cmocka_unit_test(test_robust_gains),
        cmocka_unit_test(test_create_defaults_and_bad_desc),
        cmocka_unit_test(test_default_splat_is_triangles),
        cmocka_unit_test(test_surface_interior_gaps_and_nearer_depth),
        cmocka_unit_test(test_triangles_against_brute_force),
    };
    /* through the acquirer: run with each splat */
    const struct CMUnitTest acquirer[] = {
        cmocka_unit_test(test_wall_and_trusted_sphere),
        cmocka_unit_test(test_changed_list_each_texel_once),
        cmocka_unit_test(test_removal_and_backface),
        cmocka_unit_test(test_points_at_and_behind_origin_and_zero),
        cmocka_unit_test(test_bad_input_leaves_em_untouched),
        cmocka_unit_test(test_empty_black_white_frames),
        cmocka_unit_test(test_one_colour_scene_through_abi),
        cmocka_unit_test(test_correction_from_matrix),
        cmocka_unit_test(test_missing_and_late_colour),
        cmocka_unit_test(test_pose_jump),
        cmocka_unit_test(test_set_origin_and_reset),
        cmocka_unit_test(test_em_exr_round_trip),
        cmocka_unit_test(test_synthetic_sweep),
    };
    int failed = cmocka_run_group_tests_name("stages", stages, with_points, NULL);
    failed += cmocka_run_group_tests_name("acquirer, points", acquirer, with_points, NULL);
    return failed + cmocka_run_group_tests_name("acquirer, triangles (default)", acquirer, with_triangles, NULL);
}
