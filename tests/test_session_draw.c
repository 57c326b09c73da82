/* test_session_draw.c — dynem_session_draw (dynem/session.h) on EGL surfaceless + GLES 3:
 * the same pixels as dynem_render_asset_draw called by hand with the snapshot of
 * dynem_session_lighting_get (and other pixels with other lighting); the engine's view and
 * projection matrices (a GL look-at and frustum built here with cglm, as an engine would)
 * give the pinhole camera's image; nothing is drawn before the first accepted frame or
 * after reset; bad arguments are refused. The asset is baked here (tests/support/meshgen.h,
 * dynem_bake, dynem_bake_write_glb) and loaded as a host would load it. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <cglm/cglm.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define GL_GLES_PROTOTYPES 0
#include <GLES3/gl3.h>

#include "dynem/bake.h"
#include "dynem/session.h"
#include "headless.h"
#include "meshgen.h"
#include "synth.h"

enum { W = 160, H = 120, FRAMES = 12, DW = 112, DH = 86, BANDS = 4 };
#define NEAR_PLANE 0.1f
#define FAR_PLANE 50.0f

static struct {
    dynem_headless* headless;
    dynem_context* ctx;
    dynem_renderer* renderer;
    dynem_render_asset* asset;
    dynem__synth* synth;
    dynem__synth_frame frames[FRAMES];
    PFNGLCLEARCOLORPROC ClearColor;
    PFNGLCLEARPROC Clear;
    PFNGLDISABLEPROC Disable;
} g;

static uint8_t image_a[W * H * 4], image_b[W * H * 4];

/* ---------------------------------------------------------------- fixtures */

/* The procedural sphere (radius 1 at (0, 1, 0)) baked with a shadow plane, written as a
 * .glb and loaded through the renderer's asset loader. 77 when this build cannot bake. */
static int load_baked_sphere(void)
{
    dynem_asset* a = NULL;
    dynem_bake_result* r = NULL;
    char path[] = "/tmp/dynem_test_session_draw_XXXXXX";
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

/* Context, renderer and asset (before cmocka: either may skip the whole test). */
static int gl_setup(void)
{
    /* llvmpipe's rasteriser threads synchronise through futexes ThreadSanitizer cannot
     * see (Mesa is not instrumented): rasterise on this thread, so a TSan tree reports
     * nothing from inside Mesa */
    setenv("LP_NUM_THREADS", "0", 0);
    char why[256];
    if (dynem_headless_create(W, H, &g.headless, why, sizeof why)) {
        fprintf(stderr, "test_session_draw: skipped, no EGL surfaceless GLES 3 context: %s\n", why);
        return 77;
    }
    dynem_renderer_desc rd = {.get_proc_address = dynem_headless_get_proc, .loader_user_data = g.headless};
    if (dynem_context_create(NULL, &g.ctx) != DYNEM_OK || dynem_renderer_create(g.ctx, &rd, &g.renderer) != DYNEM_OK) {
        fprintf(stderr, "test_session_draw: renderer: %s\n", dynem_last_error());
        return 1;
    }
    g.ClearColor = (PFNGLCLEARCOLORPROC)dynem_headless_get_proc("glClearColor", NULL);
    g.Clear = (PFNGLCLEARPROC)dynem_headless_get_proc("glClear", NULL);
    g.Disable = (PFNGLDISABLEPROC)dynem_headless_get_proc("glDisable", NULL);
    if (!g.ClearColor || !g.Clear || !g.Disable) return 1;
    int baked = load_baked_sphere();
    if (baked == 77) fprintf(stderr, "test_session_draw: skipped, this build cannot bake: %s\n", dynem_last_error());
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

/* A synchronous session over the synthetic sweep, with `frames` frames pushed. */
static dynem_session* session_with_frames(int frames)
{
    dynem_session_desc d = {.struct_size = sizeof d, .bands = BANDS, .synchronous = 1};
    d.acquirer = (dynem_acquirer_desc){.struct_size = sizeof d.acquirer, .depth_width = DW, .depth_height = DH,
                                       .em_width = 400, .em_height = 200};
    dynem__synth_origin(g.synth, d.acquirer.origin);
    dynem_session* s = NULL;
    assert_int_equal(dynem_session_create(g.ctx, &d, &s), DYNEM_OK);
    for (int i = 0; i < frames; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame df;
        dynem__synth_colour_desc(g.synth, &g.frames[i], &c);
        dynem__synth_depth_desc(&g.frames[i], &df);
        assert_int_equal(dynem_session_push_colour(s, &c), DYNEM_OK);
        assert_int_equal(dynem_session_push_depth(s, &df), DYNEM_OK);
    }
    return s;
}

/* OpenCV-axes camera → world pose of a camera at eye looking at target, world up +Y:
 * columns x = right, y = down, z = forward (built by hand, not through the renderer). */
static void opencv_look_at(const float eye[3], const float target[3], float pose[16])
{
    vec3 f, r, d, up = {0, 1, 0};
    glm_vec3_sub((float*)target, (float*)eye, f);
    glm_vec3_normalize(f);
    glm_vec3_crossn(f, up, r);
    glm_vec3_cross(f, r, d); /* down = forward × right */
    const float* cols[3] = {r, d, f};
    memset(pose, 0, 16 * sizeof *pose);
    for (int c = 0; c < 3; ++c)
        for (int k = 0; k < 3; ++k) pose[4 * c + k] = cols[c][k];
    for (int k = 0; k < 3; ++k) pose[12 + k] = eye[k];
    pose[15] = 1;
}

static const float eye[3] = {1.6f, 2.1f, -3.4f}, target[3] = {0, 0.8f, 0};

/* The base frame: pinhole camera (off-centre principal point), asset at the origin. */
static dynem_render_frame_desc pinhole_frame(void)
{
    dynem_render_frame_desc fd = {.struct_size = sizeof fd, .clear = 1, .near_plane = NEAR_PLANE,
                                  .far_plane = FAR_PLANE, .shadow_opacity = 0.8f};
    fd.camera = (dynem_camera){.width = W, .height = H, .intrinsics = {.fx = 150, .fy = 148, .cx = 83.2f, .cy = 56.7f}};
    opencv_look_at(eye, target, fd.camera.pose);
    for (int k = 0; k < 4; ++k) fd.model[5 * k] = 1;
    return fd;
}

/* The same camera as an engine gives it: GL look-at (eye space y up, looking down −z)
 * and a glFrustum whose planes put the principal point where the pinhole puts it
 * (pixel centres at integer coordinates: left = −(cx + ½)·n/fx, …). */
static dynem_render_frame_desc engine_frame(const float at_eye[3])
{
    dynem_render_frame_desc fd = pinhole_frame();
    const dynem_intrinsics* k = &fd.camera.intrinsics;
    float n = NEAR_PLANE;
    float left = -(k->cx + 0.5f) * n / k->fx, right = (W - k->cx - 0.5f) * n / k->fx;
    float top = (k->cy + 0.5f) * n / k->fy, bottom = -(H - k->cy - 0.5f) * n / k->fy;
    mat4 projection, view; /* cglm wants its matrices aligned: computed here, then copied */
    glm_frustum_rh_no(left, right, bottom, top, n, FAR_PLANE, projection);
    vec3 up = {0, 1, 0};
    glm_lookat_rh((float*)at_eye, (float*)target, up, view);
    memcpy(fd.projection, projection, sizeof fd.projection);
    memcpy(fd.view, view, sizeof fd.view);
    memset(fd.camera.pose, 0, sizeof fd.camera.pose); /* ignored with engine matrices */
    return fd;
}

static void clear_to_magenta(void)
{
    g.Disable(GL_SCISSOR_TEST);
    g.ClearColor(1, 0, 1, 1);
    g.Clear(GL_COLOR_BUFFER_BIT);
}

static int all_magenta(const uint8_t* img)
{
    for (size_t i = 0; i < (size_t)W * H; ++i)
        if (img[4 * i] != 255 || img[4 * i + 1] != 0 || img[4 * i + 2] != 255) return 0;
    return 1;
}

static size_t pixels_differing(const uint8_t* a, const uint8_t* b, int tolerance, double* mean_abs)
{
    size_t n = 0;
    double sum = 0;
    for (size_t i = 0; i < (size_t)W * H; ++i) {
        int worst = 0;
        for (int k = 0; k < 3; ++k) {
            int d = abs(a[4 * i + k] - b[4 * i + k]);
            worst = d > worst ? d : worst;
            sum += d;
        }
        n += worst > tolerance;
    }
    if (mean_abs) *mean_abs = sum / (3.0 * W * H);
    return n;
}

static size_t lit_pixels(const uint8_t* img)
{
    size_t n = 0;
    for (size_t i = 0; i < (size_t)W * H; ++i) n += img[4 * i] + img[4 * i + 1] + img[4 * i + 2] > 0;
    return n;
}

static void draw_by_session(dynem_session* s, const dynem_render_frame_desc* fd, uint8_t* out)
{
    dynem_status st = dynem_session_draw(s, g.renderer, g.asset, fd);
    if (st != DYNEM_OK) print_error("dynem_session_draw: %s\n", dynem_last_error());
    assert_int_equal(st, DYNEM_OK);
    dynem_headless_read_rgba(g.headless, out);
}

/* ---------------------------------------------------------------- tests */

static void test_same_pixels_as_manual_draw(void** state)
{
    (void)state;
    dynem_session* s = session_with_frames(FRAMES);
    dynem_session_lighting l = {.struct_size = sizeof l};
    assert_int_equal(dynem_session_lighting_get(s, &l), DYNEM_OK);
    /* the caller's lighting fields are replaced, whatever they hold */
    dynem_render_frame_desc fd = pinhole_frame();
    fd.sh_bands = 99, fd.sh = NULL, fd.shade_bands = -5;
    draw_by_session(s, &fd, image_a);
    assert_true(lit_pixels(image_a) > (size_t)W * H / 20);

    dynem_render_frame_desc manual = pinhole_frame();
    manual.sh_bands = l.bands, manual.sh = (const float(*)[3])l.sh, manual.shade_bands = l.shade_bands;
    manual.correction = l.correction;
    assert_int_equal(dynem_render_asset_draw(g.renderer, g.asset, &manual), DYNEM_OK);
    dynem_headless_read_rgba(g.headless, image_b);
    assert_memory_equal(image_a, image_b, sizeof image_a);

    /* the snapshot's correction is applied: without it (identity), other pixels */
    memset(&manual.correction, 0, sizeof manual.correction);
    assert_int_equal(dynem_render_asset_draw(g.renderer, g.asset, &manual), DYNEM_OK);
    dynem_headless_read_rgba(g.headless, image_b);
    assert_true(pixels_differing(image_a, image_b, 1, NULL) > (size_t)W * H / 40);
    manual.correction = l.correction;
    /* other lighting, other pixels: half the radiance */
    float dim[DYNEM_SH_MAX_COEFFS][3];
    for (int i = 0; i < BANDS * BANDS; ++i)
        for (int k = 0; k < 3; ++k) dim[i][k] = 0.5f * l.sh[i][k];
    manual.sh = (const float(*)[3])dim;
    assert_int_equal(dynem_render_asset_draw(g.renderer, g.asset, &manual), DYNEM_OK);
    dynem_headless_read_rgba(g.headless, image_b);
    assert_true(pixels_differing(image_a, image_b, 4, NULL) > (size_t)W * H / 40);
    dynem_session_destroy(s);
}

/* The engine's view and projection matrices of the pinhole camera draw the same image
 * (rasterisation of the same triangles through matrices that differ in the last bits:
 * a few edge pixels may differ); another eye draws another image. */
static void test_engine_matrices_match_pinhole(void** state)
{
    (void)state;
    dynem_session* s = session_with_frames(FRAMES);
    dynem_render_frame_desc pin = pinhole_frame();
    draw_by_session(s, &pin, image_a);
    dynem_render_frame_desc eng = engine_frame(eye);
    draw_by_session(s, &eng, image_b);
    double mean = 0;
    size_t differ = pixels_differing(image_a, image_b, 2, &mean);
    print_message("engine matrices vs pinhole: %zu of %d pixels differ by more than 2, mean |diff| %.4f\n", differ,
                  W * H, mean);
    assert_true(lit_pixels(image_a) > (size_t)W * H / 20);
    assert_true(differ <= (size_t)W * H / 200);
    assert_true(mean < 0.25);
    const float other_eye[3] = {eye[0] + 0.3f, eye[1], eye[2]};
    eng = engine_frame(other_eye);
    draw_by_session(s, &eng, image_b);
    assert_true(pixels_differing(image_a, image_b, 2, NULL) > (size_t)W * H / 100);
    dynem_session_destroy(s);
}

static void expect_nothing_drawn(dynem_session* s, const dynem_render_frame_desc* fd)
{
    clear_to_magenta();
    assert_int_equal(dynem_session_draw(s, g.renderer, g.asset, fd), DYNEM_ERROR_NO_DATA);
    assert_non_null(strstr(dynem_last_error(), "dynem_session_draw"));
    dynem_headless_read_rgba(g.headless, image_a);
    assert_true(all_magenta(image_a));
}

static void test_no_data_before_first_frame_and_after_reset(void** state)
{
    (void)state;
    dynem_session* s = session_with_frames(0);
    dynem_render_frame_desc fd = pinhole_frame();
    expect_nothing_drawn(s, &fd);
    dynem_session_destroy(s);
    s = session_with_frames(FRAMES);
    clear_to_magenta();
    draw_by_session(s, &fd, image_a);
    assert_false(all_magenta(image_a));
    assert_int_equal(dynem_session_reset(s), DYNEM_OK);
    expect_nothing_drawn(s, &fd);
    dynem_session_destroy(s);
}

static void expect_refused(dynem_status got, dynem_status want, const char* message)
{
    assert_int_equal(got, want);
    if (!strstr(dynem_last_error(), message)) print_error("\"%s\" lacks \"%s\"\n", dynem_last_error(), message);
    assert_non_null(strstr(dynem_last_error(), message));
}

static void test_bad_arguments(void** state)
{
    (void)state;
    dynem_session* s = session_with_frames(FRAMES);
    dynem_render_frame_desc fd = pinhole_frame();
    clear_to_magenta();
    expect_refused(dynem_session_draw(NULL, g.renderer, g.asset, &fd), DYNEM_ERROR_INVALID_ARGUMENT, "session is NULL");
    expect_refused(dynem_session_draw(s, NULL, g.asset, &fd), DYNEM_ERROR_INVALID_ARGUMENT, "renderer is NULL");
    expect_refused(dynem_session_draw(s, g.renderer, NULL, &fd), DYNEM_ERROR_INVALID_ARGUMENT, "asset is NULL");
    expect_refused(dynem_session_draw(s, g.renderer, g.asset, NULL), DYNEM_ERROR_INVALID_ARGUMENT, "frame is NULL");
    dynem_render_frame_desc big = fd;
    big.struct_size = sizeof big + 8;
    assert_int_equal(dynem_session_draw(s, g.renderer, g.asset, &big), DYNEM_ERROR_UNSUPPORTED);
    dynem_headless_read_rgba(g.headless, image_a);
    assert_true(all_magenta(image_a));
    /* the renderer's own checks apply to the caller's fields */
    dynem_render_frame_desc bad = fd;
    bad.shadow_opacity = NAN;
    expect_refused(dynem_session_draw(s, g.renderer, g.asset, &bad), DYNEM_ERROR_INVALID_ARGUMENT, "not finite");
    dynem_session_destroy(s);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_same_pixels_as_manual_draw),
        cmocka_unit_test(test_engine_matrices_match_pinhole),
        cmocka_unit_test(test_no_data_before_first_frame_and_after_reset),
        cmocka_unit_test(test_bad_arguments),
    };
    int st = gl_setup();
    if (st == 0) st = cmocka_run_group_tests(tests, group_setup, group_teardown);
    gl_teardown();
    return st;
}
