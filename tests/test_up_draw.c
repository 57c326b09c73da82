/* test_up_draw.c — dynem_session_draw lights the asset in the caller's world whatever
 * desc.up says (dynem/session.h, docs/SCENE.md), on EGL surfaceless + GLES 3.
 *
 * The synthetic sweep is pushed twice: as it is (+Y up), and with its world turned by
 * Q = Sᵀ, S = dynem_up_rotation(u), with desc.up = u = Q·(0,1,0). The second session's
 * gravity-aligned frame (S·Q = I) is then the first one's, so both hold the same EM and
 * SH to float rounding, and the same scene drawn in Q's world — camera pose Q·P, model
 * matrix Q — must give the first session's pixels with P and the identity. Drawing the
 * turned scene with the aligned-frame coefficients as they are (no turn into the world,
 * what a draw ignoring up would do) gives other pixels: the check can fail. */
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

#include "dynem/bake.h"
#include "dynem/scene.h"
#include "dynem/session.h"
#include "headless.h"
#include "meshgen.h"
#include "synth.h"

enum { W = 160, H = 120, FRAMES = 12, DW = 112, DH = 86, BANDS = 4 };

static struct {
    dynem_headless* headless;
    dynem_context* ctx;
    dynem_renderer* renderer;
    dynem_render_asset* asset;
    dynem__synth* synth;
    dynem__synth_frame frames[FRAMES];
} g;

static uint8_t image_a[W * H * 4], image_b[W * H * 4], image_c[W * H * 4];

/* The procedural sphere (radius 1 at (0, 1, 0)) baked with a shadow plane. 77 when this
 * build cannot bake. */
static int load_baked_sphere(void)
{
    dynem_asset* a = NULL;
    dynem_bake_result* r = NULL;
    char path[] = "/tmp/dynem_test_up_draw_XXXXXX";
    int fd = mkstemp(path);
    if (fd < 0) return -1;
    close(fd);
    dynem_bake_desc bd = {.bands = BANDS, .rays = 64, .plane_resolution = 8, .seed = 1};
    int ok = dynem__meshgen(g.ctx, "sphere", 1, &a) == DYNEM_OK;
    dynem_status baked = ok ? dynem_bake(g.ctx, a, &bd, &r) : DYNEM_ERROR_INTERNAL;
    ok = ok && baked == DYNEM_OK && dynem_bake_write_glb(g.ctx, a, r, path) == DYNEM_OK;
    dynem_render_asset_desc ad = {.path = path};
    ok = ok && dynem_render_asset_load(g.renderer, &ad, &g.asset) == DYNEM_OK;
    if (!ok) fprintf(stderr, "baked sphere: %s\n", dynem_last_error());
    dynem_bake_result_free(r);
    dynem_asset_free(a);
    unlink(path);
    return ok ? 0 : baked == DYNEM_ERROR_UNSUPPORTED ? 77 : -1;
}

static int gl_setup(void)
{
    setenv("LP_NUM_THREADS", "0", 0); /* as test_session_draw.c: TSan cannot see Mesa's threads */
    char why[256];
    if (dynem_headless_create(W, H, &g.headless, why, sizeof why)) {
        fprintf(stderr, "test_up_draw: skipped, no EGL surfaceless GLES 3 context: %s\n", why);
        return 77;
    }
    dynem_renderer_desc rd = {.get_proc_address = dynem_headless_get_proc, .loader_user_data = g.headless};
    if (dynem_context_create(NULL, &g.ctx) != DYNEM_OK || dynem_renderer_create(g.ctx, &rd, &g.renderer) != DYNEM_OK) {
        fprintf(stderr, "test_up_draw: renderer: %s\n", dynem_last_error());
        return 1;
    }
    int baked = load_baked_sphere();
    if (baked == 77) fprintf(stderr, "test_up_draw: skipped, this build cannot bake: %s\n", dynem_last_error());
    return baked ? baked : 0;
}

static void gl_teardown(void)
{
    dynem_render_asset_destroy(g.asset);
    dynem_renderer_destroy(g.renderer);
    dynem_context_destroy(g.ctx);
    dynem_headless_destroy(g.headless);
}

static int group_setup(void** state)
{
    (void)state;
    dynem__synth_desc sd = {.seed = 3, .frames = 240, .depth_width = DW, .depth_height = DH,
                            .colour_width = 160, .colour_height = 120};
    if (!(g.synth = dynem__synth_create(&sd))) return -1;
    for (int i = 0; i < FRAMES; ++i) {
        if (!dynem__synth_frame_alloc(g.synth, &g.frames[i])) return -1;
        dynem__synth_render(g.synth, i, &g.frames[i]);
    }
    return 0;
}

static int group_teardown(void** state)
{
    (void)state;
    for (int i = 0; i < FRAMES; ++i) dynem__synth_frame_free(&g.frames[i]);
    dynem__synth_destroy(g.synth);
    return 0;
}

/* p ← Q p (Q row-major) for the 3-vectors of a column-major 4×4's first k columns. */
static void turn_columns(const float q[9], float m[16], int k)
{
    for (int c = 0; c < k; ++c) {
        float v[3] = {m[4 * c], m[4 * c + 1], m[4 * c + 2]};
        for (int i = 0; i < 3; ++i) m[4 * c + i] = q[3 * i] * v[0] + q[3 * i + 1] * v[1] + q[3 * i + 2] * v[2];
    }
}

/* A synchronous session over the sweep, the world turned by q (NULL: not) and up given. */
static dynem_session* session(const float* q, const float up[3])
{
    dynem_session_desc d = {.struct_size = sizeof d, .bands = BANDS, .synchronous = 1, .up = {up[0], up[1], up[2]}};
    d.acquirer = (dynem_acquirer_desc){.struct_size = sizeof d.acquirer, .depth_width = DW, .depth_height = DH,
                                       .em_width = 400, .em_height = 200};
    float o[16] = {0};
    dynem__synth_origin(g.synth, o + 12);
    if (q) turn_columns(q, o, 4);
    memcpy(d.acquirer.origin, o + 12, sizeof d.acquirer.origin);
    dynem_session* s = NULL;
    assert_int_equal(dynem_session_create(g.ctx, &d, &s), DYNEM_OK);
    for (int i = 0; i < FRAMES; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame df;
        dynem__synth_colour_desc(g.synth, &g.frames[i], &c);
        dynem__synth_depth_desc(&g.frames[i], &df);
        if (q) turn_columns(q, c.camera.pose, 4), turn_columns(q, df.camera.pose, 4);
        assert_int_equal(dynem_session_push_colour(s, &c), DYNEM_OK);
        assert_int_equal(dynem_session_push_depth(s, &df), DYNEM_OK);
    }
    return s;
}

/* The pinhole camera at (1.6, 2.1, −3.4) looking at (0, 0.8, 0) (OpenCV axes, +Y up), the
 * asset at the origin; both turned by q when given. */
static dynem_render_frame_desc frame(const float* q)
{
    dynem_render_frame_desc fd = {.struct_size = sizeof fd, .clear = 1, .near_plane = 0.1f, .far_plane = 50,
                                  .shadow_opacity = 0.8f};
    fd.camera = (dynem_camera){.width = W, .height = H, .intrinsics = {.fx = 150, .fy = 148, .cx = 83.2f, .cy = 56.7f}};
    const double eye[3] = {1.6, 2.1, -3.4}, target[3] = {0, 0.8, 0};
    double f[3], r[3], d[3], l = 0;
    for (int k = 0; k < 3; ++k) f[k] = target[k] - eye[k], l += f[k] * f[k];
    for (int k = 0; k < 3; ++k) f[k] /= sqrt(l);
    r[0] = -f[2], r[1] = 0, r[2] = f[0]; /* f × (0, 1, 0) */
    l = sqrt(r[0] * r[0] + r[2] * r[2]);
    r[0] /= l, r[2] /= l;
    d[0] = f[1] * r[2] - f[2] * r[1], d[1] = f[2] * r[0] - f[0] * r[2], d[2] = f[0] * r[1] - f[1] * r[0];
    for (int k = 0; k < 3; ++k) {
        fd.camera.pose[k] = (float)r[k], fd.camera.pose[4 + k] = (float)d[k], fd.camera.pose[8 + k] = (float)f[k];
        fd.camera.pose[12 + k] = (float)eye[k];
    }
    fd.camera.pose[15] = 1;
    for (int k = 0; k < 4; ++k) fd.model[5 * k] = 1;
    if (q) turn_columns(q, fd.camera.pose, 4), turn_columns(q, fd.model, 3);
    return fd;
}

static size_t pixels_differing(const uint8_t* a, const uint8_t* b, int tolerance)
{
    size_t n = 0;
    for (size_t i = 0; i < (size_t)W * H; ++i)
        for (int k = 0; k < 3; ++k)
            if (abs(a[4 * i + k] - b[4 * i + k]) > tolerance) {
                n++;
                break;
            }
    return n;
}

static void draw(dynem_session* s, const dynem_render_frame_desc* fd, uint8_t* out)
{
    assert_int_equal(dynem_session_draw(s, g.renderer, g.asset, fd), DYNEM_OK);
    dynem_headless_read_rgba(g.headless, out);
}

static void test_draw_in_the_callers_world(void** state)
{
    (void)state;
    const float plus_y[3] = {0, 1, 0}, u[3] = {0.5f, 0.3f, -0.8f};
    float S[9], Q[9];
    assert_int_equal(dynem_up_rotation(u, S), DYNEM_OK);
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) Q[3 * i + j] = S[3 * j + i];
    dynem_session *a = session(NULL, plus_y), *b = session(Q, u);
    dynem_render_frame_desc fa = frame(NULL), fb = frame(Q);
    draw(a, &fa, image_a);
    draw(b, &fb, image_b);
    /* the aligned-frame coefficients drawn in Q's world without the turn */
    dynem_session_lighting l = {.struct_size = sizeof l};
    assert_int_equal(dynem_session_lighting_get(b, &l), DYNEM_OK);
    dynem_render_frame_desc fc = fb;
    fc.sh_bands = l.bands, fc.sh = (const float(*)[3])l.sh, fc.shade_bands = l.shade_bands, fc.correction = l.correction;
    assert_int_equal(dynem_render_asset_draw(g.renderer, g.asset, &fc), DYNEM_OK);
    dynem_headless_read_rgba(g.headless, image_c);
    size_t lit = 0;
    for (size_t i = 0; i < (size_t)W * H; ++i) lit += image_a[4 * i] + image_a[4 * i + 1] + image_a[4 * i + 2] > 30;
    size_t same = pixels_differing(image_a, image_b, 2), unturned = pixels_differing(image_a, image_c, 2);
    printf("lit pixels %zu; turned world: %zu pixels differ by > 2 levels; without the turn into the world: %zu\n", lit,
           same, unturned);
    assert_true(lit > (size_t)W * H / 10);
    assert_true(same <= (size_t)W * H / 500); /* edge pixels whose coverage rounds differently */
    assert_true(unturned > 20 * (same + 10));
    dynem_session_destroy(a);
    dynem_session_destroy(b);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_draw_in_the_callers_world),
    };
    int st = gl_setup();
    if (st == 0) st = cmocka_run_group_tests(tests, group_setup, group_teardown);
    gl_teardown();
    return st;
}
