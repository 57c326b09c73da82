/* test_unity_plugin.c — plays Unity against the built libdynem.so (dynem/unity.h): the
 * library is dlopen'ed and UnityPluginLoad / the render-event callbacks are taken with
 * dlsym, as Unity does; IUnityInterfaces / IUnityGraphics are fakes that record what the
 * plugin registers and reserves (tests/support/fake_unity.h). The draw data are built as
 * Unity builds them (left-handed world: a glTFast-imported sphere, a LookRotation camera).
 * With OpenGLES30 on an EGL surfaceless context: CREATE / DRAW / RELEASE draw exactly the
 * renderer's own dynem_session_draw of the same frame with the matrices converted to the
 * dynem world (view · S, S · model, S = diag(1, 1, −1, 1)), and the GL state set before the
 * event is the same after; the lit side of the sphere is where the light is in Unity's
 * world (unconverted matrices light the other side); an all-zero view draws as view = S;
 * a host cull state (GL_CULL_FACE on, GL_FRONT / GL_BACK / both, GL_CW / GL_CCW) changes no
 * pixel and is the same after; a CREATE before the asset path, or with a missing file, is
 * retried by the next. With Vulkan: nothing drawn, one log line naming the renderer.
 * Events before load and unknown ids are ignored, NULL or bad setter arguments refused,
 * and load/unload runs 100 times (ASan checks for leaks). */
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
#include "dynem/sh.h"
#include "dynem/unity.h"
#include "fake_unity.h"
#include "headless.h"
#include "meshgen.h"
#include "synth.h"

enum { W = 160, H = 120, FRAMES = 6, DW = 112, DH = 86, BANDS = 3, EVENT_BASE = 4000 };

/* ---------------------------------------------------------------- the plugin and fake Unity */
static dynem__unity_plugin plugin;
static dynem__fake_unity* fake;

static int open_plugin(void)
{
    char path[4096], why[512];
    const char* build = getenv("DYNEM_BUILD_DIR");
    if (build) snprintf(path, sizeof path, "%s/lib/libdynem.so", build);
    else snprintf(path, sizeof path, "%s/../lib/libdynem.so", DYNEM_BIN_DIR);
    fake = dynem__fake_unity_state();
    if (dynem__unity_plugin_open(path, &plugin, why, sizeof why)) {
        fprintf(stderr, "test_unity_plugin: %s\n", why);
        return 1;
    }
    return 0;
}

static void load_as(int renderer) { dynem__unity_plugin_load_as(&plugin, renderer, EVENT_BASE); }

/* ---------------------------------------------------------------- GL fixtures */
static struct {
    dynem_headless* headless;
    dynem_context* ctx;
    dynem_renderer* renderer;
    dynem_render_asset* asset;
    char asset_path[64];
    dynem__synth* synth;
    dynem_session* session;
    PFNGLCLEARCOLORPROC ClearColor;
    PFNGLCLEARPROC Clear;
    PFNGLDISABLEPROC Disable;
    PFNGLENABLEPROC Enable;
    PFNGLISENABLEDPROC IsEnabled;
    PFNGLCULLFACEPROC CullFace;
    PFNGLFRONTFACEPROC FrontFace;
    PFNGLGETINTEGERVPROC GetIntegerv;
    PFNGLBLENDFUNCPROC BlendFunc;
    PFNGLVIEWPORTPROC Viewport;
    PFNGLCREATESHADERPROC CreateShader;
    PFNGLSHADERSOURCEPROC ShaderSource;
    PFNGLCOMPILESHADERPROC CompileShader;
    PFNGLCREATEPROGRAMPROC CreateProgram;
    PFNGLATTACHSHADERPROC AttachShader;
    PFNGLLINKPROGRAMPROC LinkProgram;
    PFNGLUSEPROGRAMPROC UseProgram;
    PFNGLDELETESHADERPROC DeleteShader;
    PFNGLDELETEPROGRAMPROC DeleteProgram;
    PFNGLGENVERTEXARRAYSPROC GenVertexArrays;
    PFNGLBINDVERTEXARRAYPROC BindVertexArray;
    PFNGLDELETEVERTEXARRAYSPROC DeleteVertexArrays;
} g;

static uint8_t image_a[W * H * 4], image_b[W * H * 4];

static int load_gl(void)
{
#define GL(name) (*(void**)&g.name = (void*)dynem_headless_get_proc("gl" #name, NULL)) != NULL
    return GL(ClearColor) && GL(Clear) && GL(Disable) && GL(Enable) && GL(IsEnabled) && GL(CullFace) && GL(FrontFace) &&
           GL(GetIntegerv) &&
           GL(BlendFunc) && GL(Viewport) && GL(CreateShader) && GL(ShaderSource) && GL(CompileShader) &&
           GL(CreateProgram) && GL(AttachShader) && GL(LinkProgram) && GL(UseProgram) && GL(DeleteShader) &&
           GL(DeleteProgram) && GL(GenVertexArrays) && GL(BindVertexArray) && GL(DeleteVertexArrays);
#undef GL
}

/* The procedural sphere baked with a shadow plane into a .glb the plugin loads (and the
 * reference renderer too). 77 when this build cannot bake. */
static int bake_sphere(void)
{
    dynem_asset* a = NULL;
    dynem_bake_result* r = NULL;
    snprintf(g.asset_path, sizeof g.asset_path, "/tmp/dynem_test_unity_XXXXXX");
    int fd = mkstemp(g.asset_path);
    if (fd < 0) return -1;
    close(fd);
    dynem_bake_desc bd = {.bands = BANDS, .rays = 32, .plane_resolution = 8, .seed = 1};
    int ok = dynem__meshgen(g.ctx, "sphere", 1, &a) == DYNEM_OK;
    dynem_status baked = ok ? dynem_bake(g.ctx, a, &bd, &r) : DYNEM_ERROR_INTERNAL;
    ok = ok && baked == DYNEM_OK && dynem_bake_write_glb(g.ctx, a, r, g.asset_path) == DYNEM_OK;
    dynem_render_asset_desc ad = {.path = g.asset_path};
    ok = ok && dynem_render_asset_load(g.renderer, &ad, &g.asset) == DYNEM_OK;
    if (!ok) fprintf(stderr, "baked sphere: %s\n", dynem_last_error());
    dynem_bake_result_free(r);
    dynem_asset_free(a);
    return ok ? 0 : baked == DYNEM_ERROR_UNSUPPORTED ? 77 : -1;
}

/* A synchronous session over the synthetic sweep, a few frames pushed. */
static int make_session(void)
{
    dynem__synth_desc sd = {.seed = 3, .frames = 240, .depth_width = DW, .depth_height = DH,
                            .colour_width = 160, .colour_height = 120};
    if (!(g.synth = dynem__synth_create(&sd))) return -1;
    /* unseen directions black: the partial sweep's lighting then has a side to tell the
     * mirrored conventions apart by (the default fills them with their row's mean) */
    dynem_session_desc d = {.struct_size = sizeof d, .bands = BANDS, .synchronous = 1, .unseen = DYNEM_SH_UNSEEN_ZERO};
    d.acquirer = (dynem_acquirer_desc){.struct_size = sizeof d.acquirer, .depth_width = DW, .depth_height = DH,
                                       .em_width = 200, .em_height = 100};
    dynem__synth_origin(g.synth, d.acquirer.origin);
    if (dynem_session_create(g.ctx, &d, &g.session) != DYNEM_OK) return -1;
    dynem__synth_frame f;
    if (!dynem__synth_frame_alloc(g.synth, &f)) return -1;
    int ok = 1;
    for (int i = 0; i < FRAMES && ok; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame df;
        dynem__synth_render(g.synth, i, &f);
        dynem__synth_colour_desc(g.synth, &f, &c);
        dynem__synth_depth_desc(&f, &df);
        ok = dynem_session_push_colour(g.session, &c) == DYNEM_OK &&
             dynem_session_push_depth(g.session, &df) == DYNEM_OK;
    }
    dynem__synth_frame_free(&f);
    return ok ? 0 : -1;
}

static int gl_setup(void)
{
    setenv("LP_NUM_THREADS", "0", 0); /* see test_session_draw.c */
    char why[256];
    if (open_plugin()) return 1;
    if (dynem_headless_create(W, H, &g.headless, why, sizeof why)) {
        fprintf(stderr, "test_unity_plugin: skipped, no EGL surfaceless GLES 3 context: %s\n", why);
        return 77;
    }
    dynem_renderer_desc rd = {.get_proc_address = dynem_headless_get_proc, .loader_user_data = g.headless};
    if (dynem_context_create(NULL, &g.ctx) != DYNEM_OK || dynem_renderer_create(g.ctx, &rd, &g.renderer) != DYNEM_OK ||
        !load_gl()) {
        fprintf(stderr, "test_unity_plugin: renderer: %s\n", dynem_last_error());
        return 1;
    }
    int baked = bake_sphere();
    if (baked == 77) fprintf(stderr, "test_unity_plugin: skipped, this build cannot bake: %s\n", dynem_last_error());
    if (baked) return baked;
    if (make_session()) return 1;
    plugin.set_logger(dynem__fake_unity_log, NULL);
    return 0;
}

static void gl_teardown(void)
{
    dynem_session_destroy(g.session);
    dynem__synth_destroy(g.synth);
    dynem_render_asset_destroy(g.asset);
    dynem_renderer_destroy(g.renderer);
    dynem_context_destroy(g.ctx);
    dynem_headless_destroy(g.headless);
    if (g.asset_path[0]) unlink(g.asset_path);
    dynem__unity_plugin_close(&plugin);
}

/* ---------------------------------------------------------------- helpers */

/* A Unity scene with its matrices built as Unity builds them (left-handed world, +Y up):
 * the baked sphere (meshgen: radius 1, centre (0, 1, 0) in its glTF axes) imported by
 * glTFast, which negates x, placed at OBJECT_POS and turned OBJECT_YAW about +Y; a camera
 * at CAMERA_POS looking at the sphere's centre along Unity +x, so the screen's right is
 * Unity −z, the dynem world's +z. */
static const vec3 object_pos = {0.1f, 0.0f, 0.2f};
static const float object_yaw = 0.5f; /* radians */
static const vec3 camera_pos = {-3.4f, 1.9f, 0.2f};
static const mat4 mirror_z = {{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, -1, 0}, {0, 0, 0, 1}}; /* S */
static const mat4 gltfast_flip = {{-1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}};

static void sphere_centre(vec3 out) { glm_vec3_add((float*)object_pos, (vec3){0, 1, 0}, out); }

/* transform.localToWorldMatrix of the sphere's GameObject (Unity-local → Unity world). */
static void object_local_to_world(mat4 out)
{
    float c = cosf(object_yaw), s = sinf(object_yaw); /* Quaternion.Euler(0, yaw, 0) */
    mat4 m = {{c, 0, -s, 0}, {0, 1, 0, 0}, {s, 0, c, 0}, {object_pos[0], object_pos[1], object_pos[2], 1}};
    glm_mat4_copy(m, out);
}

/* Camera.worldToCameraMatrix: Scale(1, 1, −1) · the inverse of the camera's
 * localToWorldMatrix, whose columns are Quaternion.LookRotation's right = up × forward,
 * up, forward (Unity's Vector3.Cross), and the position. */
static void unity_world_to_camera(mat4 out)
{
    vec3 target, forward, right, up = {0, 1, 0};
    sphere_centre(target);
    glm_vec3_sub(target, (float*)camera_pos, forward);
    glm_vec3_normalize(forward);
    glm_vec3_cross(up, forward, right);
    glm_vec3_normalize(right);
    glm_vec3_cross(forward, right, up);
    mat4 camera = {{right[0], right[1], right[2], 0}, {up[0], up[1], up[2], 0},
                   {forward[0], forward[1], forward[2], 0}, {camera_pos[0], camera_pos[1], camera_pos[2], 1}};
    mat4 inverse;
    glm_mat4_inv(camera, inverse);
    glm_mat4_mul((vec4*)mirror_z, inverse, out);
}

/* What C# passes (dynem/unity.h): view = worldToCameraMatrix, model = localToWorldMatrix ·
 * Scale(−1, 1, 1) (the baked glTF's axes → Unity world), a GL projection. */
static dynem_unity_draw engine_draw(void)
{
    dynem_unity_draw d = {.struct_size = sizeof d, .viewport = {0, 0, W, H}, .shadow_opacity = 0.8f};
    mat4 projection, view, local_to_world, model;
    glm_perspective(glm_rad(50.0f), (float)W / H, 0.1f, 50.0f, projection);
    unity_world_to_camera(view);
    object_local_to_world(local_to_world);
    glm_mat4_mul(local_to_world, (vec4*)gltfast_flip, model);
    memcpy(d.projection, projection, sizeof d.projection);
    memcpy(d.view, view, sizeof d.view);
    memcpy(d.model, model, sizeof d.model);
    return d;
}

/* The renderer's own frame for the same draw data in the dynem world: view · S, S · model
 * (dynem/unity.h FRAMES). */
static dynem_render_frame_desc reference_frame(const dynem_unity_draw* d)
{
    dynem_render_frame_desc fd = {.struct_size = sizeof fd, .shadow_opacity = d->shadow_opacity};
    mat4 view, model, converted;
    memcpy(view, d->view, sizeof view);
    memcpy(model, d->model, sizeof model);
    glm_mat4_mul(view, (vec4*)mirror_z, converted);
    memcpy(fd.view, converted, sizeof fd.view);
    glm_mat4_mul((vec4*)mirror_z, model, converted);
    memcpy(fd.model, converted, sizeof fd.model);
    memcpy(fd.projection, d->projection, sizeof fd.projection);
    memcpy(fd.viewport, d->viewport, sizeof fd.viewport);
    fd.camera.width = W, fd.camera.height = H;
    return fd;
}

static void clear_to_magenta(void)
{
    g.Disable(GL_SCISSOR_TEST);
    g.ClearColor(1, 0, 1, 1);
    g.Clear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
}

static int all_magenta(const uint8_t* img)
{
    for (size_t i = 0; i < (size_t)W * H; ++i)
        if (img[4 * i] != 255 || img[4 * i + 1] != 0 || img[4 * i + 2] != 255) return 0;
    return 1;
}

static size_t object_pixels(const uint8_t* img)
{
    size_t n = 0;
    for (size_t i = 0; i < (size_t)W * H; ++i)
        n += !(img[4 * i] == 255 && img[4 * i + 1] == 0 && img[4 * i + 2] == 255);
    return n;
}

static void event(dynem_unity_event which) { dynem__unity_plugin_event(&plugin, which); }

/* GL state an engine leaves bound around a plugin event. */
typedef struct {
    GLint program, vao, viewport[4], blend_src, blend_dst, cull_face, front_face;
    GLboolean blend, depth_test, cull;
} gl_state;

static gl_state read_state(void)
{
    gl_state s;
    memset(&s, 0, sizeof s); /* compared with memcmp: padding too */
    g.GetIntegerv(GL_CURRENT_PROGRAM, &s.program);
    g.GetIntegerv(GL_VERTEX_ARRAY_BINDING, &s.vao);
    g.GetIntegerv(GL_VIEWPORT, s.viewport);
    g.GetIntegerv(GL_BLEND_SRC_RGB, &s.blend_src);
    g.GetIntegerv(GL_BLEND_DST_RGB, &s.blend_dst);
    g.GetIntegerv(GL_CULL_FACE_MODE, &s.cull_face);
    g.GetIntegerv(GL_FRONT_FACE, &s.front_face);
    s.blend = g.IsEnabled(GL_BLEND);
    s.depth_test = g.IsEnabled(GL_DEPTH_TEST);
    s.cull = g.IsEnabled(GL_CULL_FACE);
    return s;
}

static GLuint engine_program(void)
{
    static const char* vs = "#version 300 es\nvoid main() { gl_Position = vec4(0.0, 0.0, 0.0, 1.0); }\n";
    static const char* fs = "#version 300 es\nprecision mediump float;\nout vec4 c;\nvoid main() { c = vec4(1.0); }\n";
    GLuint v = g.CreateShader(GL_VERTEX_SHADER), f = g.CreateShader(GL_FRAGMENT_SHADER), p = g.CreateProgram();
    g.ShaderSource(v, 1, &vs, NULL), g.CompileShader(v);
    g.ShaderSource(f, 1, &fs, NULL), g.CompileShader(f);
    g.AttachShader(p, v), g.AttachShader(p, f), g.LinkProgram(p);
    g.DeleteShader(v), g.DeleteShader(f);
    return p;
}

/* ---------------------------------------------------------------- tests */

static void test_gles30_draws_the_renderers_pixels(void** state)
{
    (void)state;
    fake->log_count = 0;
    load_as(DYNEM_UNITY_RENDERER_OPENGLES30);
    assert_non_null(fake->callback);
    assert_int_equal(fake->reserved_count, 3);
    assert_int_equal(fake->log_count, 0);
    for (int k = 0; k < 3; ++k) assert_int_equal(plugin.event_id((dynem_unity_event)k), EVENT_BASE + k);
    dynem_unity_draw d = engine_draw();
    assert_int_equal(plugin.set_session(g.session), DYNEM_OK);
    assert_int_equal(plugin.set_asset_path(g.asset_path), DYNEM_OK);
    assert_int_equal(plugin.set_draw(&d), DYNEM_OK);

    /* the engine's state around the events */
    GLuint program = engine_program(), vao = 0;
    g.GenVertexArrays(1, &vao);
    clear_to_magenta();
    g.UseProgram(program);
    g.BindVertexArray(vao);
    g.Enable(GL_BLEND);
    g.BlendFunc(GL_ONE, GL_ONE_MINUS_SRC_COLOR);
    g.Enable(GL_CULL_FACE);
    g.CullFace(GL_FRONT);
    g.FrontFace(GL_CW);
    g.Viewport(3, 4, 50, 40);
    gl_state before = read_state();
    event(DYNEM_UNITY_EVENT_CREATE);
    event(DYNEM_UNITY_EVENT_DRAW);
    gl_state after = read_state();
    assert_memory_equal(&before, &after, sizeof before);
    assert_int_equal(after.program, (GLint)program);
    assert_int_equal(after.vao, (GLint)vao);
    if (fake->log_count) print_error("plugin logged: %s\n", fake->log_last);
    assert_int_equal(fake->log_count, 0);
    dynem_headless_read_rgba(g.headless, image_a);
    print_message("object covers %zu of %d pixels\n", object_pixels(image_a), W * H);
    assert_true(object_pixels(image_a) > (size_t)W * H / 20);

    /* the renderer's own draw of the same frame, same FBO, from GL's default cull state */
    g.UseProgram(program);
    g.BindVertexArray(vao);
    g.Disable(GL_CULL_FACE);
    g.CullFace(GL_BACK);
    g.FrontFace(GL_CCW);
    clear_to_magenta();
    dynem_render_frame_desc fd = reference_frame(&d);
    assert_int_equal(dynem_session_draw(g.session, g.renderer, g.asset, &fd), DYNEM_OK);
    dynem_headless_read_rgba(g.headless, image_b);
    assert_memory_equal(image_a, image_b, sizeof image_a);

    /* the event-and-data variant with the draw data passed by pointer */
    dynem_unity_draw by_pointer = d;
    assert_int_equal(plugin.set_draw(&(dynem_unity_draw){.projection = {1, 0, 0, 0, 0, 1}}), DYNEM_OK);
    clear_to_magenta();
    plugin.event_and_data_func()(plugin.event_id(DYNEM_UNITY_EVENT_DRAW), &by_pointer);
    dynem_headless_read_rgba(g.headless, image_a);
    assert_memory_equal(image_a, image_b, sizeof image_a);

    /* an all-zero model is S: the object's axes are the dynem world's (model identity there) */
    dynem_unity_draw zero_model = d;
    memset(zero_model.model, 0, sizeof zero_model.model);
    clear_to_magenta();
    plugin.event_and_data_func()(plugin.event_id(DYNEM_UNITY_EVENT_DRAW), &zero_model);
    dynem_headless_read_rgba(g.headless, image_a);
    dynem_render_frame_desc identity_model = reference_frame(&d);
    memset(identity_model.model, 0, sizeof identity_model.model);
    clear_to_magenta();
    assert_int_equal(dynem_session_draw(g.session, g.renderer, g.asset, &identity_model), DYNEM_OK);
    dynem_headless_read_rgba(g.headless, image_b);
    assert_true(object_pixels(image_b) > (size_t)W * H / 20);
    assert_memory_equal(image_a, image_b, sizeof image_a);

    /* after RELEASE, DRAW draws nothing and says so once */
    event(DYNEM_UNITY_EVENT_RELEASE);
    clear_to_magenta();
    event(DYNEM_UNITY_EVENT_DRAW);
    event(DYNEM_UNITY_EVENT_DRAW);
    dynem_headless_read_rgba(g.headless, image_a);
    assert_true(all_magenta(image_a));
    assert_int_equal(fake->log_count, 1);
    assert_non_null(strstr(fake->log_last, "no renderer"));
    plugin.unload();
    assert_null(fake->callback);
    assert_int_equal(plugin.event_id(DYNEM_UNITY_EVENT_DRAW), -1);
    g.UseProgram(0);
    g.DeleteProgram(program);
    g.DeleteVertexArrays(1, &vao);
}

static void expect_refused(dynem_status got, const char* message)
{
    assert_int_equal(got, DYNEM_ERROR_INVALID_ARGUMENT);
    if (!strstr(dynem_last_error(), message)) print_error("\"%s\" lacks \"%s\"\n", dynem_last_error(), message);
    assert_non_null(strstr(dynem_last_error(), message));
}

static double luminance(const float rgb[3]) { return 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]; }

/* Screen pixel (column, row from the top) of a Unity world point through the draw data. */
static void project(const dynem_unity_draw* d, const vec3 unity_point, float* col, float* row)
{
    mat4 projection, view, clip;
    memcpy(projection, d->projection, sizeof projection);
    memcpy(view, d->view, sizeof view);
    glm_mat4_mul(projection, view, clip);
    vec4 p = {unity_point[0], unity_point[1], unity_point[2], 1}, q;
    glm_mat4_mulv(clip, p, q);
    *col = (q[0] / q[3] + 1) * 0.5f * W - 0.5f;
    *row = (1 - q[1] / q[3]) * 0.5f * H - 0.5f;
}

/* Mean luminance of the sphere's right half on screen minus its left half: pixels 0.2–0.8
 * projected radii left and right of its centre, within 0.3 radii of the centre row (inside
 * the disc, above the shadow plane). */
static double right_minus_left(const uint8_t* img, const dynem_unity_draw* d)
{
    vec3 centre, top;
    float cx, cy, tx, ty;
    sphere_centre(centre);
    glm_vec3_add(centre, (vec3){0, 1, 0}, top);
    project(d, centre, &cx, &cy);
    project(d, top, &tx, &ty);
    float radius = cy - ty;
    double sum[2] = {0, 0};
    int count[2] = {0, 0};
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            float dx = (x - cx) / radius, dy = (y - cy) / radius;
            if (fabsf(dy) > 0.3f || fabsf(dx) < 0.2f || fabsf(dx) > 0.8f) continue;
            const uint8_t* p = img + 4 * ((size_t)y * W + x);
            float rgb[3] = {p[0], p[1], p[2]};
            sum[dx > 0] += luminance(rgb), ++count[dx > 0];
        }
    assert_true(count[0] > 20 && count[1] > 20);
    return sum[1] / count[1] - sum[0] / count[0];
}

/* The session's lighting is in the dynem world; Unity's world is its mirror in z. The
 * camera looks along Unity +x, so the screen's right is Unity −z = dynem +z: the brighter
 * half of the sphere must be the one whose normals point where the SH irradiance is the
 * larger of E(dynem +z) and E(dynem −z). The same draw data handed to the renderer as if
 * they were dynem-world matrices (the old plugin, with the object's axes taken as
 * Unity-local ones) light the other half: the check tells the two apart. */
static void test_lighting_comes_from_where_it_is_in_unity(void** state)
{
    (void)state;
    dynem_session_lighting l = {.struct_size = sizeof l};
    assert_int_equal(dynem_session_lighting_get(g.session, &l), DYNEM_OK);
    float plus[3], minus[3];
    assert_int_equal(dynem_sh_irradiance(l.bands, (const float(*)[3])l.sh, (float[3]){0, 0, 1}, plus), DYNEM_OK);
    assert_int_equal(dynem_sh_irradiance(l.bands, (const float(*)[3])l.sh, (float[3]){0, 0, -1}, minus), DYNEM_OK);
    double gradient = luminance(plus) - luminance(minus);
    print_message("E(+z) %.4f, E(-z) %.4f (luminance)\n", luminance(plus), luminance(minus));
    assert_true(fabs(gradient) > 0.1 * (luminance(plus) + luminance(minus))); /* a side to see */

    fake->log_count = 0;
    load_as(DYNEM_UNITY_RENDERER_OPENGLES30);
    dynem_unity_draw d = engine_draw();
    assert_int_equal(plugin.set_session(g.session), DYNEM_OK);
    assert_int_equal(plugin.set_asset_path(g.asset_path), DYNEM_OK);
    assert_int_equal(plugin.set_draw(&d), DYNEM_OK);
    event(DYNEM_UNITY_EVENT_CREATE);
    clear_to_magenta();
    event(DYNEM_UNITY_EVENT_DRAW);
    assert_int_equal(fake->log_count, 0);
    dynem_headless_read_rgba(g.headless, image_a);
    double seen = right_minus_left(image_a, &d);

    dynem_render_frame_desc unconverted = reference_frame(&d);
    mat4 local_to_world;
    object_local_to_world(local_to_world);
    memcpy(unconverted.view, d.view, sizeof unconverted.view);
    memcpy(unconverted.model, local_to_world, sizeof unconverted.model);
    clear_to_magenta();
    assert_int_equal(dynem_session_draw(g.session, g.renderer, g.asset, &unconverted), DYNEM_OK);
    dynem_headless_read_rgba(g.headless, image_b);
    double mirrored = right_minus_left(image_b, &d);
    print_message("right - left: %.2f converted, %.2f unconverted (sRGB luminance)\n", seen, mirrored);
    assert_true(seen * gradient > 0);
    assert_true(mirrored * gradient < 0);
    event(DYNEM_UNITY_EVENT_RELEASE);
    plugin.unload();
}

/* The Unity camera's worldToCameraMatrix times S is the right-handed look-at of the
 * mirrored scene (eye and target with z negated): the conversion the test's reference
 * applies is the change of world, not just a sign flip that happens to keep the pixels.
 * Through the plugin, an all-zero view is Unity's identity, S in the dynem world: the
 * pixels are the renderer's with view = S, a sphere placed 4 m in front of a camera at the
 * Unity origin (the dynem identity instead would put it behind the camera: nothing drawn).
 * A model whose determinant is positive (no importer flip) is refused with the reason. */
static void test_conversion_is_the_mirrored_scene(void** state)
{
    (void)state;
    dynem_unity_draw d = engine_draw();
    dynem_render_frame_desc fd = reference_frame(&d);
    vec3 eye = {camera_pos[0], camera_pos[1], -camera_pos[2]}, target, up = {0, 1, 0};
    sphere_centre(target);
    target[2] = -target[2];
    mat4 look;
    glm_lookat(eye, target, up, look);
    const float* expected = &look[0][0];
    for (int i = 0; i < 16; ++i) assert_float_equal(fd.view[i], expected[i], 1e-5);

    fake->log_count = 0;
    load_as(DYNEM_UNITY_RENDERER_OPENGLES30);
    assert_int_equal(plugin.set_session(g.session), DYNEM_OK);
    assert_int_equal(plugin.set_asset_path(g.asset_path), DYNEM_OK);
    event(DYNEM_UNITY_EVENT_CREATE);
    dynem_unity_draw zero_view = d;
    memset(zero_view.view, 0, sizeof zero_view.view);
    mat4 placed = GLM_MAT4_IDENTITY_INIT, model;
    glm_translate(placed, (vec3){0.3f, -1.0f, -4.0f}); /* the sphere's centre at (0.3, 0, −4) */
    glm_rotate_y(placed, object_yaw, placed);
    glm_mat4_mul(placed, (vec4*)gltfast_flip, model);
    memcpy(zero_view.model, model, sizeof zero_view.model);
    clear_to_magenta();
    plugin.event_and_data_func()(plugin.event_id(DYNEM_UNITY_EVENT_DRAW), &zero_view);
    assert_int_equal(fake->log_count, 0);
    dynem_headless_read_rgba(g.headless, image_a);
    dynem_render_frame_desc with_s = reference_frame(&zero_view);
    memcpy(with_s.view, mirror_z, sizeof with_s.view);
    clear_to_magenta();
    assert_int_equal(dynem_session_draw(g.session, g.renderer, g.asset, &with_s), DYNEM_OK);
    dynem_headless_read_rgba(g.headless, image_b);
    print_message("zero view: object covers %zu of %d pixels\n", object_pixels(image_b), W * H);
    assert_true(object_pixels(image_b) > (size_t)W * H / 20);
    assert_memory_equal(image_a, image_b, sizeof image_a);
    event(DYNEM_UNITY_EVENT_RELEASE);

    dynem_unity_draw proper = d;
    mat4 local_to_world;
    object_local_to_world(local_to_world);
    memcpy(proper.model, local_to_world, sizeof proper.model);
    expect_refused(plugin.set_draw(&proper), "model does not mirror");
    expect_refused(plugin.set_draw(&proper), "localToWorldMatrix * Matrix4x4.Scale(new Vector3(-1, 1, 1))");
    plugin.unload();
}

static void test_the_hosts_cull_state_changes_nothing(void** state)
{
    (void)state;
    fake->log_count = 0;
    load_as(DYNEM_UNITY_RENDERER_OPENGLES30);
    dynem_unity_draw d = engine_draw();
    assert_int_equal(plugin.set_session(g.session), DYNEM_OK);
    assert_int_equal(plugin.set_asset_path(g.asset_path), DYNEM_OK);
    assert_int_equal(plugin.set_draw(&d), DYNEM_OK);
    event(DYNEM_UNITY_EVENT_CREATE);
    clear_to_magenta();
    event(DYNEM_UNITY_EVENT_DRAW); /* GL's default cull state */
    dynem_headless_read_rgba(g.headless, image_b);
    assert_true(object_pixels(image_b) > (size_t)W * H / 20);
    static const GLenum host[][2] = {
        {GL_FRONT, GL_CW}, {GL_BACK, GL_CW}, {GL_BACK, GL_CCW}, {GL_FRONT_AND_BACK, GL_CCW}};
    for (size_t i = 0; i < sizeof host / sizeof *host; ++i) {
        clear_to_magenta();
        g.Enable(GL_CULL_FACE);
        g.CullFace(host[i][0]);
        g.FrontFace(host[i][1]);
        gl_state before = read_state();
        event(DYNEM_UNITY_EVENT_DRAW);
        gl_state after = read_state();
        assert_memory_equal(&before, &after, sizeof before);
        assert_int_equal(after.cull_face, (GLint)host[i][0]);
        assert_int_equal(after.front_face, (GLint)host[i][1]);
        assert_true(after.cull);
        dynem_headless_read_rgba(g.headless, image_a);
        assert_memory_equal(image_a, image_b, sizeof image_a);
    }
    assert_int_equal(fake->log_count, 0);
    event(DYNEM_UNITY_EVENT_RELEASE);
    plugin.unload();
}

/* A CREATE issued before the asset path was set, or one whose asset failed to load, is
 * retried by the next CREATE (the renderer kept): then DRAW draws the renderer's pixels. */
static void test_a_failed_or_early_create_is_retried(void** state)
{
    (void)state;
    dynem_unity_draw d = engine_draw();
    clear_to_magenta();
    dynem_render_frame_desc fd = reference_frame(&d);
    assert_int_equal(dynem_session_draw(g.session, g.renderer, g.asset, &fd), DYNEM_OK);
    dynem_headless_read_rgba(g.headless, image_b);
    assert_true(object_pixels(image_b) > (size_t)W * H / 20);

    fake->log_count = 0;
    load_as(DYNEM_UNITY_RENDERER_OPENGLES30);
    assert_int_equal(plugin.set_session(g.session), DYNEM_OK);
    assert_int_equal(plugin.set_draw(&d), DYNEM_OK);
    event(DYNEM_UNITY_EVENT_CREATE); /* no path yet */
    assert_int_equal(fake->log_count, 1);
    assert_non_null(strstr(fake->log_last, "no asset path set"));
    assert_int_equal(plugin.set_asset_path("/nonexistent/dynem.glb"), DYNEM_OK);
    event(DYNEM_UNITY_EVENT_CREATE); /* a missing file */
    assert_int_equal(fake->log_count, 2);
    assert_non_null(strstr(fake->log_last, "CREATE event: asset"));
    assert_non_null(strstr(fake->log_last, "/nonexistent/dynem.glb"));
    clear_to_magenta();
    event(DYNEM_UNITY_EVENT_DRAW);
    dynem_headless_read_rgba(g.headless, image_a);
    assert_true(all_magenta(image_a));
    assert_int_equal(fake->log_count, 3);
    assert_non_null(strstr(fake->log_last, "no renderer or asset"));

    assert_int_equal(plugin.set_asset_path(g.asset_path), DYNEM_OK);
    event(DYNEM_UNITY_EVENT_CREATE); /* the good path: loaded now */
    assert_int_equal(fake->log_count, 3);
    clear_to_magenta();
    event(DYNEM_UNITY_EVENT_DRAW);
    dynem_headless_read_rgba(g.headless, image_a);
    assert_memory_equal(image_a, image_b, sizeof image_a);

    /* a new path that fails keeps the asset drawn so far, and says so again */
    assert_int_equal(plugin.set_asset_path("/nonexistent/other.glb"), DYNEM_OK);
    event(DYNEM_UNITY_EVENT_CREATE);
    assert_int_equal(fake->log_count, 4);
    assert_non_null(strstr(fake->log_last, "other.glb"));
    clear_to_magenta();
    event(DYNEM_UNITY_EVENT_DRAW);
    dynem_headless_read_rgba(g.headless, image_a);
    assert_memory_equal(image_a, image_b, sizeof image_a);
    assert_int_equal(fake->log_count, 4);
    event(DYNEM_UNITY_EVENT_RELEASE);
    plugin.unload();
}

static void test_vulkan_draws_nothing_and_says_so_once(void** state)
{
    (void)state;
    fake->log_count = 0;
    load_as(DYNEM_UNITY_RENDERER_VULKAN);
    assert_int_equal(fake->log_count, 1);
    print_message("logged: %s\n", fake->log_last);
    assert_non_null(strstr(fake->log_last, "dynem: Unity renderer Vulkan (21) is not supported"));
    assert_non_null(strstr(fake->log_last, "nothing will be drawn"));
    dynem_unity_draw d = engine_draw();
    assert_int_equal(plugin.set_session(g.session), DYNEM_OK);
    assert_int_equal(plugin.set_asset_path(g.asset_path), DYNEM_OK);
    assert_int_equal(plugin.set_draw(&d), DYNEM_OK);
    clear_to_magenta();
    for (int i = 0; i < 3; ++i) {
        event(DYNEM_UNITY_EVENT_CREATE);
        event(DYNEM_UNITY_EVENT_DRAW);
        plugin.event_and_data_func()(plugin.event_id(DYNEM_UNITY_EVENT_DRAW), &d);
        event(DYNEM_UNITY_EVENT_RELEASE);
    }
    dynem_headless_read_rgba(g.headless, image_a);
    assert_true(all_magenta(image_a));
    assert_int_equal(fake->log_count, 1);
    plugin.unload();
    assert_null(fake->callback);
}

static void test_misuse_is_ignored_or_refused(void** state)
{
    (void)state;
    clear_to_magenta();
    /* events before any load, and with no interfaces */
    assert_int_equal(plugin.event_id(DYNEM_UNITY_EVENT_CREATE), -1);
    for (int id = -2; id < 4; ++id) plugin.event_func()(id);
    plugin.event_func()(EVENT_BASE);
    fake->log_count = 0;
    plugin.load(NULL);
    assert_int_equal(fake->log_count, 1);
    assert_non_null(strstr(fake->log_last, "IUnityInterfaces is NULL"));
    dynem_unity_interfaces wrong = *dynem__fake_unity_interfaces();
    wrong.GetInterfaceSplit = NULL;
    plugin.load(&wrong);
    assert_int_equal(fake->log_count, 2);
    assert_int_equal(plugin.event_id(DYNEM_UNITY_EVENT_CREATE), -1);
    plugin.unload(); /* not loaded: nothing */

    /* unknown ids after load */
    load_as(DYNEM_UNITY_RENDERER_OPENGLES30);
    assert_int_equal(plugin.event_id((dynem_unity_event)3), -1);
    assert_int_equal(plugin.event_id((dynem_unity_event)-1), -1);
    plugin.set_session(g.session);
    plugin.set_asset_path(g.asset_path);
    dynem_unity_draw d = engine_draw();
    plugin.set_draw(&d);
    const int unknown[] = {EVENT_BASE - 1, EVENT_BASE + 3, EVENT_BASE + 100, -1, 0};
    for (size_t i = 0; i < sizeof unknown / sizeof *unknown; ++i) plugin.event_func()(unknown[i]);
    dynem_headless_read_rgba(g.headless, image_a);
    assert_true(all_magenta(image_a));

    /* setters */
    expect_refused(plugin.set_asset_path(NULL), "dynem_unity_set_asset_path: path is NULL");
    expect_refused(plugin.set_asset_path(""), "empty");
    expect_refused(plugin.set_draw(NULL), "dynem_unity_set_draw: draw is NULL");
    dynem_unity_draw bad = d;
    bad.view[5] = NAN;
    expect_refused(plugin.set_draw(&bad), "not finite");
    bad = d;
    memset(bad.projection, 0, sizeof bad.projection);
    expect_refused(plugin.set_draw(&bad), "projection is all zero");
    bad = d;
    bad.viewport[3] = -1;
    expect_refused(plugin.set_draw(&bad), "negative viewport");
    bad = d;
    bad.struct_size = sizeof bad + 4;
    assert_int_equal(plugin.set_draw(&bad), DYNEM_ERROR_UNSUPPORTED);
    /* a CREATE with a missing asset file: one line, then DRAW draws nothing */
    fake->log_count = 0;
    assert_int_equal(plugin.set_asset_path("/nonexistent/dynem.glb"), DYNEM_OK);
    event(DYNEM_UNITY_EVENT_CREATE);
    assert_int_equal(fake->log_count, 1);
    assert_non_null(strstr(fake->log_last, "CREATE event: asset"));
    event(DYNEM_UNITY_EVENT_DRAW);
    event(DYNEM_UNITY_EVENT_DRAW);
    assert_int_equal(fake->log_count, 2);
    dynem_headless_read_rgba(g.headless, image_a);
    assert_true(all_magenta(image_a));
    event(DYNEM_UNITY_EVENT_RELEASE);
    plugin.unload();
    assert_int_equal(fake->unregistrations, fake->registrations);
}

static void test_load_unload_100_times(void** state)
{
    (void)state;
    int registrations = fake->registrations;
    for (int i = 0; i < 100; ++i) {
        load_as(i % 2 ? DYNEM_UNITY_RENDERER_OPENGLCORE : DYNEM_UNITY_RENDERER_OPENGLES30);
        assert_int_equal(plugin.event_id(DYNEM_UNITY_EVENT_RELEASE), EVENT_BASE + 2);
        plugin.set_asset_path(g.asset_path);
        if (i % 25 == 0) {
            event(DYNEM_UNITY_EVENT_CREATE);
            event(DYNEM_UNITY_EVENT_RELEASE);
        }
        plugin.unload();
        assert_null(fake->callback);
    }
    assert_int_equal(fake->registrations - registrations, 100);
    assert_int_equal(fake->unregistrations, fake->registrations);
}

/* A failed test leaves nothing loaded nor bound for the next one. */
static int unload_after(void** state)
{
    (void)state;
    plugin.event_func()(plugin.event_id(DYNEM_UNITY_EVENT_RELEASE));
    plugin.unload();
    g.UseProgram(0);
    g.BindVertexArray(0);
    g.Disable(GL_BLEND);
    g.Disable(GL_CULL_FACE);
    g.CullFace(GL_BACK);
    g.FrontFace(GL_CCW);
    g.Viewport(0, 0, W, H);
    return 0;
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_teardown(test_gles30_draws_the_renderers_pixels, unload_after),
        cmocka_unit_test_teardown(test_lighting_comes_from_where_it_is_in_unity, unload_after),
        cmocka_unit_test_teardown(test_conversion_is_the_mirrored_scene, unload_after),
        cmocka_unit_test_teardown(test_the_hosts_cull_state_changes_nothing, unload_after),
        cmocka_unit_test_teardown(test_a_failed_or_early_create_is_retried, unload_after),
        cmocka_unit_test_teardown(test_vulkan_draws_nothing_and_says_so_once, unload_after),
        cmocka_unit_test_teardown(test_misuse_is_ignored_or_refused, unload_after),
        cmocka_unit_test_teardown(test_load_unload_100_times, unload_after),
    };
    int st = gl_setup();
    if (st == 0) st = cmocka_run_group_tests(tests, NULL, NULL);
    gl_teardown();
    return st;
}
