/* render_cases.h — the renderer's tests, compiled once per headless backend
 * (test_render_egl.c, test_render_osmesa.c). References: a CPU rasteriser in double
 * (tools/render_scene.c) with analytic transfer shaded at the world-space normal, so the
 * renderer's SH rotation, projection, correction inverse and compositing are all checked
 * against independent code. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define GL_GLES_PROTOTYPES 0
#include <GLES3/gl3.h>

#include "dynem/render.h"
#include "dynem/sh.h"
#include "headless.h"
#include "render_internal.h"
#include "render_scene.h"

enum { W = 160, H = 120, BANDS = 5 };

static dynem_headless* g_headless;
static char g_log[8192];
static int g_log_errors;

static void capture_log(dynem_log_level level, const char* message, void* user)
{
    (void)user;
    if (level == DYNEM_LOG_ERROR) {
        g_log_errors++;
        snprintf(g_log, sizeof g_log, "%s", message);
    }
}

typedef struct fixture {
    dynem_context* ctx;
    dynem_renderer* r;
    dynem_scene_mesh sphere, plane;
    dynem_render_mesh* mesh;
    dynem_render_plane* gl_plane;
    float sh[BANDS * BANDS][3];
    uint8_t* background;
} fixture;

enum { NEAR_PLANE_CM = 5, FAR_PLANE_M = 20 };

static void base_camera(dynem_camera* cam)
{
    *cam = (dynem_camera){.width = W, .height = H, .intrinsics = {.fx = 230, .fy = 225, .cx = 80.5f, .cy = 57.0f}};
    const double eye[3] = {0.22, 0.32, -0.52}, target[3] = {0.0, 0.07, 0.0};
    dynem_scene_look_at(eye, target, cam->pose);
}

/* A correction value as the acquirer hands it over: [M | b] and its inverse, the inverse
 * worked out here in double (cofactors), independently of the library. */
static dynem_colour_correction correction_of(const float mb[12])
{
    dynem_colour_correction c = {0};
    memcpy(c.matrix, mb, sizeof c.matrix);
    double m[9];
    for (int i = 0; i < 9; ++i) m[i] = mb[i];
#define M_(r, col) m[(col) * 3 + (r)]
    double inv[9] = {M_(1, 1) * M_(2, 2) - M_(1, 2) * M_(2, 1), M_(1, 2) * M_(2, 0) - M_(1, 0) * M_(2, 2),
                     M_(1, 0) * M_(2, 1) - M_(1, 1) * M_(2, 0), M_(0, 2) * M_(2, 1) - M_(0, 1) * M_(2, 2),
                     M_(0, 0) * M_(2, 2) - M_(0, 2) * M_(2, 0), M_(0, 1) * M_(2, 0) - M_(0, 0) * M_(2, 1),
                     M_(0, 1) * M_(1, 2) - M_(0, 2) * M_(1, 1), M_(0, 2) * M_(1, 0) - M_(0, 0) * M_(1, 2),
                     M_(0, 0) * M_(1, 1) - M_(0, 1) * M_(1, 0)}; /* column-major adjugate */
    double det = M_(0, 0) * inv[0] + M_(0, 1) * inv[1] + M_(0, 2) * inv[2];
#undef M_
    for (int i = 0; i < 9; ++i) c.inverse[i] = (float)(inv[i] / det);
    for (int r = 0; r < 3; ++r) /* offset −M⁻¹ b */
        c.inverse[9 + r] = (float)-((inv[r] * mb[9] + inv[3 + r] * mb[10] + inv[6 + r] * mb[11]) / det);
    return c;
}

/* Rotation about y by 40°, then about x by 15°, translated by (0.01, 0, 0.02). */
static void base_model(float model[16], double rot[9])
{
    double a = 40 * M_PI / 180, b = 15 * M_PI / 180;
    double ry[9] = {cos(a), 0, -sin(a), 0, 1, 0, sin(a), 0, cos(a)};
    double rx[9] = {1, 0, 0, 0, cos(b), sin(b), 0, -sin(b), cos(b)};
    for (int c = 0; c < 3; ++c)
        for (int r = 0; r < 3; ++r) {
            double s = 0;
            for (int k = 0; k < 3; ++k) s += rx[k * 3 + r] * ry[c * 3 + k];
            rot[c * 3 + r] = s;
        }
    memset(model, 0, 16 * sizeof *model);
    for (int c = 0; c < 3; ++c)
        for (int r = 0; r < 3; ++r) model[c * 4 + r] = (float)rot[c * 3 + r];
    model[12] = 0.01f, model[14] = 0.02f, model[15] = 1;
}

static int setup(void** state)
{
    fixture* f = calloc(1, sizeof *f);
    dynem_context_desc cd = {.logger = {.func = capture_log}};
    assert_int_equal(dynem_context_create(&cd, &f->ctx), DYNEM_OK);
    dynem_renderer_desc rd = {.get_proc_address = dynem_headless_get_proc, .loader_user_data = g_headless};
    assert_int_equal(dynem_renderer_create(f->ctx, &rd, &f->r), DYNEM_OK);
    const float centre[3] = {0, 0.1f, 0};
    assert_int_equal(dynem_scene_sphere(48, 24, 0.1f, centre, BANDS, &f->sphere), 0);
    assert_int_equal(dynem_scene_plane(24, 0.3f, 0.0f, 0, 0, 0.2f, BANDS, &f->plane), 0);
    dynem_render_mesh_desc md = {.vertex_count = f->sphere.vertex_count, .positions = f->sphere.positions,
                                 .index_count = f->sphere.index_count, .indices = f->sphere.indices,
                                 .transfer_bands = BANDS, .transfer = f->sphere.transfer,
                                 .base_color_factor = {0.8f, 0.7f, 0.6f, 1}};
    assert_int_equal(dynem_render_mesh_create(f->r, &md, &f->mesh), DYNEM_OK);
    dynem_render_plane_desc pd = {.vertex_count = f->plane.vertex_count, .positions = f->plane.positions,
                                  .index_count = f->plane.index_count, .indices = f->plane.indices,
                                  .transfer_bands = BANDS, .transfer_with = f->plane.transfer,
                                  .transfer_without = f->plane.transfer_without};
    assert_int_equal(dynem_render_plane_create(f->r, &pd, &f->gl_plane), DYNEM_OK);
    dynem_scene_lighting(BANDS, f->sh[0]);
    f->background = malloc((size_t)W * H * 4);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            uint8_t* p = f->background + ((size_t)y * W + x) * 4;
            p[0] = (uint8_t)(150 + x % 50), p[1] = (uint8_t)(140 + y % 60), p[2] = (uint8_t)(120 + (x + y) % 40), p[3] = 255;
        }
    g_log_errors = 0;
    *state = f;
    return 0;
}

static int teardown(void** state)
{
    fixture* f = *state;
    dynem_render_mesh_destroy(f->mesh);
    dynem_render_plane_destroy(f->gl_plane);
    dynem_renderer_destroy(f->r);
    dynem_scene_mesh_free(&f->sphere);
    dynem_scene_mesh_free(&f->plane);
    dynem_context_destroy(f->ctx);
    free(f->background);
    free(f);
    return 0;
}

static dynem_render_frame_desc base_frame(fixture* f)
{
    dynem_render_frame_desc d = {.clear = 1, .sh_bands = BANDS, .sh = f->sh, .mesh = f->mesh, .plane = f->gl_plane,
                                 .background_rgba8 = f->background, .background_width = W, .background_height = H,
                                 .shadow_color = {0.04f, 0.04f, 0.05f}, .shadow_opacity = 0.9f};
    base_camera(&d.camera);
    d.near_plane = NEAR_PLANE_CM / 100.0f, d.far_plane = FAR_PLANE_M;
    double rot[9];
    base_model(d.model, rot);
    return d;
}

/* The CPU reference of base_frame(f) (same model, correction, lighting truncated to bands). */
typedef struct reference {
    uint8_t image[W * H * 4];
    uint8_t mask[W * H];
    double alpha[W * H];
} reference;

static void render_reference(fixture* f, const dynem_render_frame_desc* d, int bands, const dynem_scene_mesh* mesh,
                             const double albedo[3], reference* out)
{
    double rot[9];
    base_model((float[16]){0}, rot);
    double* radiance = malloc(sizeof(double) * 3 * mesh->vertex_count);
    dynem_scene_vertex_radiance(mesh, rot, bands, f->sh[0], NULL, radiance);
    uint32_t np = f->plane.vertex_count;
    double *ew = malloc(sizeof(double) * 3 * np), *eo = malloc(sizeof(double) * 3 * np);
    double *lw = malloc(sizeof(double) * np), *lo = malloc(sizeof(double) * np);
    dynem_scene_vertex_radiance(&f->plane, rot, bands, f->sh[0], f->plane.occlusion, ew);
    dynem_scene_mesh up = f->plane;
    float* ups = malloc(sizeof(float) * 3 * np);
    for (uint32_t v = 0; v < np; ++v) ups[3 * v] = 0, ups[3 * v + 1] = 1, ups[3 * v + 2] = 0;
    up.normals = ups;
    dynem_scene_vertex_radiance(&up, rot, bands, f->sh[0], NULL, eo);
    for (uint32_t v = 0; v < np; ++v) {
        lw[v] = 0.2126 * ew[3 * v] + 0.7152 * ew[3 * v + 1] + 0.0722 * ew[3 * v + 2];
        lo[v] = 0.2126 * eo[3 * v] + 0.7152 * eo[3 * v + 1] + 0.0722 * eo[3 * v + 2];
    }
    /* the border fade, written out independently: plane spans x, z in [−0.3, 0.3] */
    double* fade = malloc(sizeof(double) * np);
    for (uint32_t v = 0; v < np; ++v) {
        const float* p = f->plane.positions + 3 * v;
        double dist = fmin(fmin(p[0] + 0.3, 0.3 - p[0]), fmin(p[2] + 0.3, 0.3 - p[2]));
        double t = fmin(1, fmax(0, dist / (0.25 * 0.3)));
        fade[v] = t * t * (3 - 2 * t);
    }
    dynem_ref_frame rf = {.camera = d->camera, .near_plane = d->near_plane, .far_plane = d->far_plane, .background = d->background_rgba8, .mesh = d->mesh ? mesh : NULL,
                          .radiance = radiance, .plane = d->plane ? &f->plane : NULL, .e_with = lw, .e_without = lo,
                          .fade = fade, .shadow_opacity = d->shadow_opacity};
    memcpy(rf.model, d->model, sizeof rf.model);
    for (int c = 0; c < 3; ++c) rf.albedo[c] = albedo[c], rf.shadow_color[c] = d->shadow_color[c];
    for (int i = 0; i < 12; ++i) rf.correction[i] = d->correction.matrix[i]; /* the reference inverts it itself */
    dynem_ref_render(&rf, out->image, out->mask, out->alpha);
    free(radiance), free(ew), free(eo), free(lw), free(lo), free(ups), free(fade);
}

static void render_gl(fixture* f, const dynem_render_frame_desc* d, uint8_t* out)
{
    assert_int_equal(dynem_render_frame(f->r, d), DYNEM_OK);
    dynem_headless_read_rgba(g_headless, out);
}

/* Pixels whose 3×3 neighbourhood has the same reference mask value `want` (no silhouettes). */
static int interior(const reference* ref, int x, int y, int want)
{
    if (x < 1 || y < 1 || x >= W - 1 || y >= H - 1) return 0;
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx)
            if (ref->mask[(y + dy) * W + x + dx] != want) return 0;
    return 1;
}

static double psnr_over(const uint8_t* a, const reference* ref, int want, int* count)
{
    double se = 0;
    int n = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            if (!interior(ref, x, y, want)) continue;
            for (int c = 0; c < 3; ++c) {
                double e = (double)a[(y * W + x) * 4 + c] - ref->image[(y * W + x) * 4 + c];
                se += e * e;
            }
            n++;
        }
    *count = n;
    double mse = n ? se / (3.0 * n) : 0;
    return mse > 0 ? 10 * log10(255.0 * 255.0 / mse) : 99;
}

static void test_object_psnr_and_shadow_alpha(void** state)
{
    fixture* f = *state;
    dynem_render_frame_desc d = base_frame(f);
    /* a non-trivial affine correction: mixing matrix + offset */
    const float corr[12] = {1.10f, 0.03f, -0.02f, 0.05f, 0.95f, 0.01f, -0.03f, 0.02f, 1.20f, 0.01f, -0.005f, 0.02f};
    d.correction = correction_of(corr);
    static uint8_t img[W * H * 4];
    static reference ref;
    render_gl(f, &d, img);
    const double albedo[3] = {0.8, 0.7, 0.6};
    render_reference(f, &d, BANDS, &f->sphere, albedo, &ref);
    int n = 0;
    double psnr = psnr_over(img, &ref, 2, &n);
    printf("# %s: object PSNR %.2f dB over %d interior pixels\n", dynem_headless_backend(), psnr, n);
    assert_true(n > 2000);
    assert_true(psnr >= 40.0);

    /* background pixels are the camera image, exactly */
    int bg = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
            if (interior(&ref, x, y, 0)) {
                bg++;
                assert_memory_equal(img + (y * W + x) * 4, f->background + (y * W + x) * 4, 3);
            }
    assert_true(bg > 1000);

    /* shadow alpha recovered from the blend: out = S a + B (1 − a), per channel 1 (green) */
    double max_err = 0, sum_err = 0, max_alpha = 0;
    int np = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            if (!interior(&ref, x, y, 1)) continue;
            double s = dynem_srgb_encode(d.shadow_color[1]) * 255, b = f->background[(y * W + x) * 4 + 1];
            double a = (b - img[(y * W + x) * 4 + 1]) / (b - s);
            double e = fabs(a - ref.alpha[y * W + x]);
            max_err = fmax(max_err, e), sum_err += e, np++;
            max_alpha = fmax(max_alpha, ref.alpha[y * W + x]);
        }
    printf("# %s: shadow alpha over %d pixels: max |err| %.4f, mean %.5f (max alpha %.3f)\n",
           dynem_headless_backend(), np, max_err, sum_err / np, max_alpha);
    assert_true(np > 1000);
    assert_true(max_alpha > 0.5); /* the blob is really there */
    assert_true(max_err < 0.02);
    assert_true(sum_err / np < 0.004);
}

/* A known exposure/WB change of the camera (live = k · ref): the correction is diag(1/k);
 * the rendered object's linear colour moves by k. */
static void test_inverse_correction_tint(void** state)
{
    fixture* f = *state;
    dynem_render_frame_desc d = base_frame(f);
    d.plane = NULL;
    d.background_rgba8 = NULL;
    static uint8_t a[W * H * 4], b[W * H * 4];
    static reference ref;
    render_gl(f, &d, a);
    const double k[3] = {1.25, 0.92, 0.7};
    float corr[12] = {0};
    corr[0] = (float)(1 / k[0]), corr[4] = (float)(1 / k[1]), corr[8] = (float)(1 / k[2]);
    d.correction = correction_of(corr);
    render_gl(f, &d, b);
    const double albedo[3] = {0.8, 0.7, 0.6};
    render_reference(f, &d, BANDS, &f->sphere, albedo, &ref);
    double sa[3] = {0}, sb[3] = {0};
    int n = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            if (!interior(&ref, x, y, 2)) continue;
            int clipped = 0;
            for (int c = 0; c < 3; ++c) clipped |= b[(y * W + x) * 4 + c] == 255 || a[(y * W + x) * 4 + c] < 8;
            if (clipped) continue;
            for (int c = 0; c < 3; ++c) {
                sa[c] += dynem_srgb_decode(a[(y * W + x) * 4 + c] / 255.0);
                sb[c] += dynem_srgb_decode(b[(y * W + x) * 4 + c] / 255.0);
            }
            n++;
        }
    assert_true(n > 1000);
    for (int c = 0; c < 3; ++c) {
        double ratio = sb[c] / sa[c];
        printf("# %s: channel %d: colour ratio %.4f, applied %.4f (%d px)\n", dynem_headless_backend(), c, ratio, k[c], n);
        assert_true(fabs(ratio / k[c] - 1) < 0.01);
    }
}

/* Shading with fewer bands than the asset carries uses the variant: equal to the CPU
 * reference with the lighting truncated to those bands. */
static void test_band_variant(void** state)
{
    fixture* f = *state;
    static uint8_t img[W * H * 4];
    static reference ref;
    const double albedo[3] = {0.8, 0.7, 0.6};
    for (int bands = 1; bands <= 3; bands += 2) {
        dynem_render_frame_desc d = base_frame(f);
        d.shade_bands = bands;
        render_gl(f, &d, img);
        render_reference(f, &d, bands, &f->sphere, albedo, &ref);
        int n = 0;
        double psnr = psnr_over(img, &ref, 2, &n);
        /* against the full 5-band shading it is further off: the variant really truncates */
        render_reference(f, &d, BANDS, &f->sphere, albedo, &ref);
        double psnr_full = psnr_over(img, &ref, 2, &n);
        printf("# %s: %d-band variant PSNR %.2f dB (vs the 5-band reference %.2f dB)\n", dynem_headless_backend(),
               bands, psnr, psnr_full);
        assert_true(psnr >= 40.0);
        assert_true(psnr > psnr_full + 3);
    }
}

static void test_texture_and_cosine_fallback(void** state)
{
    fixture* f = *state;
    const uint8_t texels[16] = {200, 120, 60, 255, 200, 120, 60, 255, 200, 120, 60, 255, 200, 120, 60, 255};
    dynem_render_mesh_desc md = {.vertex_count = f->sphere.vertex_count, .positions = f->sphere.positions,
                                 .normals = f->sphere.normals, .texcoords = f->sphere.texcoords,
                                 .index_count = f->sphere.index_count, .indices = f->sphere.indices,
                                 .base_color_factor = {1.0f, 0.9f, 0.8f, 1},
                                 .base_color_rgba8 = texels, .base_color_width = 2, .base_color_height = 2};
    dynem_render_mesh* m = (dynem_render_mesh*)0x1;
    g_log_errors = 0;
    assert_int_equal(dynem_render_mesh_create(f->r, &md, &m), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(m);
    assert_non_null(strstr(dynem_last_error(), "no SH transfer"));
    assert_int_equal(g_log_errors, 1);
    md.cosine_fallback = 1;
    assert_int_equal(dynem_render_mesh_create(f->r, &md, &m), DYNEM_OK);
    assert_int_equal(dynem_render_mesh_bands(m), 3);
    dynem_render_frame_desc d = base_frame(f);
    d.mesh = m;
    static uint8_t img[W * H * 4];
    static reference ref;
    render_gl(f, &d, img);
    double albedo[3];
    for (int c = 0; c < 3; ++c) albedo[c] = md.base_color_factor[c] * dynem_srgb_decode(texels[c] / 255.0);
    render_reference(f, &d, 3, &f->sphere, albedo, &ref);
    int n = 0;
    double psnr = psnr_over(img, &ref, 2, &n);
    printf("# %s: textured cosine-fallback PSNR %.2f dB\n", dynem_headless_backend(), psnr);
    assert_true(psnr >= 40.0);
    dynem_render_mesh_destroy(m);
}

/* ---- GL state: set odd host state, render, read every piece back. */

typedef struct host_gl {
    PFNGLGETINTEGERVPROC GetIntegerv;
    PFNGLGETFLOATVPROC GetFloatv;
    PFNGLGETBOOLEANVPROC GetBooleanv;
    PFNGLISENABLEDPROC IsEnabled;
    PFNGLENABLEPROC Enable;
    PFNGLDISABLEPROC Disable;
    PFNGLVIEWPORTPROC Viewport;
    PFNGLSCISSORPROC Scissor;
    PFNGLBLENDFUNCSEPARATEPROC BlendFuncSeparate;
    PFNGLBLENDEQUATIONSEPARATEPROC BlendEquationSeparate;
    PFNGLDEPTHFUNCPROC DepthFunc;
    PFNGLDEPTHMASKPROC DepthMask;
    PFNGLCOLORMASKPROC ColorMask;
    PFNGLCLEARCOLORPROC ClearColor;
    PFNGLCLEARDEPTHFPROC ClearDepthf;
    PFNGLPIXELSTOREIPROC PixelStorei;
    PFNGLGENTEXTURESPROC GenTextures;
    PFNGLDELETETEXTURESPROC DeleteTextures;
    PFNGLBINDTEXTUREPROC BindTexture;
    PFNGLACTIVETEXTUREPROC ActiveTexture;
    PFNGLGENSAMPLERSPROC GenSamplers;
    PFNGLDELETESAMPLERSPROC DeleteSamplers;
    PFNGLBINDSAMPLERPROC BindSampler;
    PFNGLGENVERTEXARRAYSPROC GenVertexArrays;
    PFNGLDELETEVERTEXARRAYSPROC DeleteVertexArrays;
    PFNGLBINDVERTEXARRAYPROC BindVertexArray;
    PFNGLGENBUFFERSPROC GenBuffers;
    PFNGLDELETEBUFFERSPROC DeleteBuffers;
    PFNGLBINDBUFFERPROC BindBuffer;
    PFNGLCREATEPROGRAMPROC CreateProgram;
    PFNGLDELETEPROGRAMPROC DeleteProgram;
    PFNGLCREATESHADERPROC CreateShader;
    PFNGLSHADERSOURCEPROC ShaderSource;
    PFNGLCOMPILESHADERPROC CompileShader;
    PFNGLATTACHSHADERPROC AttachShader;
    PFNGLLINKPROGRAMPROC LinkProgram;
    PFNGLDELETESHADERPROC DeleteShader;
    PFNGLUSEPROGRAMPROC UseProgram;
    PFNGLFRONTFACEPROC FrontFace;
    PFNGLGETERRORPROC GetError;
} host_gl;

static void load_host_gl(host_gl* g)
{
#define L(name) g->name = (void*)dynem_headless_get_proc("gl" #name, NULL), assert_non_null(g->name)
    L(GetIntegerv); L(GetFloatv); L(GetBooleanv); L(IsEnabled); L(Enable); L(Disable); L(Viewport); L(Scissor);
    L(BlendFuncSeparate); L(BlendEquationSeparate); L(DepthFunc); L(DepthMask); L(ColorMask); L(ClearColor);
    L(ClearDepthf); L(PixelStorei); L(GenTextures); L(DeleteTextures); L(BindTexture); L(ActiveTexture);
    L(GenSamplers); L(DeleteSamplers); L(BindSampler); L(GenVertexArrays); L(DeleteVertexArrays);
    L(BindVertexArray); L(GenBuffers); L(DeleteBuffers); L(BindBuffer); L(CreateProgram); L(DeleteProgram);
    L(CreateShader); L(ShaderSource); L(CompileShader); L(AttachShader); L(LinkProgram); L(DeleteShader);
    L(UseProgram); L(FrontFace); L(GetError);
#undef L
}

#define STATE_INTS 40
static const GLenum state_ints[] = {GL_CURRENT_PROGRAM, GL_VERTEX_ARRAY_BINDING, GL_ARRAY_BUFFER_BINDING,
    GL_ELEMENT_ARRAY_BUFFER_BINDING, GL_PIXEL_UNPACK_BUFFER_BINDING, GL_ACTIVE_TEXTURE, GL_DEPTH_FUNC,
    GL_BLEND_SRC_RGB, GL_BLEND_DST_RGB, GL_BLEND_SRC_ALPHA, GL_BLEND_DST_ALPHA, GL_BLEND_EQUATION_RGB,
    GL_BLEND_EQUATION_ALPHA, GL_UNPACK_ALIGNMENT, GL_UNPACK_ROW_LENGTH, GL_UNPACK_SKIP_ROWS, GL_UNPACK_SKIP_PIXELS,
    GL_UNPACK_IMAGE_HEIGHT, GL_UNPACK_SKIP_IMAGES, GL_FRONT_FACE, GL_FRAMEBUFFER_BINDING};
static const GLenum state_enables[] = {GL_DEPTH_TEST, GL_BLEND, GL_CULL_FACE, GL_SCISSOR_TEST, GL_STENCIL_TEST,
    GL_POLYGON_OFFSET_FILL, GL_SAMPLE_ALPHA_TO_COVERAGE, GL_SAMPLE_COVERAGE, GL_RASTERIZER_DISCARD, GL_DITHER};

typedef struct state_snapshot {
    GLint ints[STATE_INTS];
    GLint viewport[4], scissor[4], texture[3], sampler[3];
    GLboolean enables[16], depth_mask, color_mask[4], desktop_restart;
    GLint desktop_polygon_mode[2];
    GLfloat clear_color[4], clear_depth;
} state_snapshot;

static void snapshot(const host_gl* g, state_snapshot* s)
{
    memset(s, 0, sizeof *s);
    int n = (int)(sizeof state_ints / sizeof state_ints[0]);
    for (int i = 0; i < n; ++i) g->GetIntegerv(state_ints[i], &s->ints[i]);
    g->GetIntegerv(GL_VIEWPORT, s->viewport);
    g->GetIntegerv(GL_SCISSOR_BOX, s->scissor);
    GLint active = 0;
    g->GetIntegerv(GL_ACTIVE_TEXTURE, &active);
    for (int u = 0; u < 3; ++u) {
        g->ActiveTexture(GL_TEXTURE0 + u);
        g->GetIntegerv(GL_TEXTURE_BINDING_2D, &s->texture[u]);
        g->GetIntegerv(GL_SAMPLER_BINDING, &s->sampler[u]);
    }
    g->ActiveTexture((GLenum)active);
    for (int i = 0; i < (int)(sizeof state_enables / sizeof state_enables[0]); ++i)
        s->enables[i] = g->IsEnabled(state_enables[i]);
    g->GetBooleanv(GL_DEPTH_WRITEMASK, &s->depth_mask);
    g->GetBooleanv(GL_COLOR_WRITEMASK, s->color_mask);
    g->GetFloatv(GL_COLOR_CLEAR_VALUE, s->clear_color);
    g->GetFloatv(GL_DEPTH_CLEAR_VALUE, &s->clear_depth);
    if (!strcmp(dynem_headless_backend(), "osmesa")) { /* desktop GL: restart and polygon mode too */
        s->desktop_restart = g->IsEnabled(0x8F9D);
        g->GetIntegerv(0x0B40, s->desktop_polygon_mode);
    }
}

static void test_gl_state_restored(void** state)
{
    fixture* f = *state;
    host_gl g;
    load_host_gl(&g);
    static uint8_t plain[W * H * 4], odd[W * H * 4];
    dynem_render_frame_desc d = base_frame(f);
    render_gl(f, &d, plain); /* reference output under default state */

    /* host objects and odd state */
    GLuint tex[2], sampler, vao, vbo, ibo;
    g.GenTextures(2, tex);
    g.GenSamplers(1, &sampler);
    g.GenVertexArrays(1, &vao);
    g.GenBuffers(1, &vbo);
    g.GenBuffers(1, &ibo);
    const char* vs_src = "#version 300 es\nvoid main() { gl_Position = vec4(0.0); }\n";
    const char* fs_src = "#version 300 es\nprecision mediump float; out vec4 c; void main() { c = vec4(1.0); }\n";
    GLuint vs = g.CreateShader(GL_VERTEX_SHADER), fs = g.CreateShader(GL_FRAGMENT_SHADER), prog = g.CreateProgram();
    g.ShaderSource(vs, 1, &vs_src, NULL), g.CompileShader(vs);
    g.ShaderSource(fs, 1, &fs_src, NULL), g.CompileShader(fs);
    g.AttachShader(prog, vs), g.AttachShader(prog, fs), g.LinkProgram(prog);
    g.UseProgram(prog);
    g.BindVertexArray(vao);
    g.BindBuffer(GL_ELEMENT_ARRAY_BUFFER, ibo);
    g.BindBuffer(GL_ARRAY_BUFFER, vbo);
    g.ActiveTexture(GL_TEXTURE0);
    g.BindTexture(GL_TEXTURE_2D, tex[0]);
    g.ActiveTexture(GL_TEXTURE1);
    g.BindTexture(GL_TEXTURE_2D, tex[1]);
    g.BindSampler(1, sampler);
    g.ActiveTexture(GL_TEXTURE2);
    g.Viewport(3, 4, 50, 60);
    g.Scissor(5, 6, 7, 8);
    g.Enable(GL_SCISSOR_TEST), g.Enable(GL_CULL_FACE), g.Enable(GL_BLEND), g.Enable(GL_POLYGON_OFFSET_FILL);
    g.Disable(GL_DEPTH_TEST), g.Disable(GL_DITHER);
    g.FrontFace(GL_CW);
    g.BlendFuncSeparate(GL_ONE, GL_ONE, GL_DST_ALPHA, GL_ZERO);
    g.BlendEquationSeparate(GL_FUNC_SUBTRACT, GL_MAX);
    g.DepthFunc(GL_GREATER);
    g.DepthMask(GL_FALSE);
    g.ColorMask(GL_TRUE, GL_FALSE, GL_TRUE, GL_FALSE);
    g.ClearColor(0.1f, 0.2f, 0.3f, 0.4f);
    g.ClearDepthf(0.25f);
    g.PixelStorei(GL_UNPACK_ALIGNMENT, 2);
    g.PixelStorei(GL_UNPACK_ROW_LENGTH, 7);
    g.PixelStorei(GL_UNPACK_SKIP_PIXELS, 1);
    typedef void (*polygon_mode_fn)(GLenum, GLenum);
    polygon_mode_fn polygon_mode = NULL;
    if (!strcmp(dynem_headless_backend(), "osmesa")) {
        polygon_mode = (polygon_mode_fn)dynem_headless_get_proc("glPolygonMode", NULL);
        assert_non_null(polygon_mode);
        polygon_mode(GL_FRONT_AND_BACK, 0x1B01 /* GL_LINE */);
        g.Enable(0x8F9D /* GL_PRIMITIVE_RESTART */);
    }
    assert_int_equal(g.GetError(), GL_NO_ERROR);

    state_snapshot before, after;
    snapshot(&g, &before);
    /* every entry point: create (compiles), mesh upload, frame (background upload), destroy */
    dynem_renderer* r2 = NULL;
    dynem_renderer_desc rd = {.get_proc_address = dynem_headless_get_proc};
    assert_int_equal(dynem_renderer_create(f->ctx, &rd, &r2), DYNEM_OK);
    snapshot(&g, &after);
    assert_memory_equal(&before, &after, sizeof before);
    dynem_render_mesh_desc md = {.vertex_count = f->sphere.vertex_count, .positions = f->sphere.positions,
                                 .normals = f->sphere.normals, .texcoords = f->sphere.texcoords,
                                 .index_count = f->sphere.index_count, .indices = f->sphere.indices,
                                 .cosine_fallback = 1, .base_color_rgba8 = f->background,
                                 .base_color_width = W, .base_color_height = H};
    dynem_render_mesh* m2 = NULL;
    assert_int_equal(dynem_render_mesh_create(r2, &md, &m2), DYNEM_OK);
    snapshot(&g, &after);
    assert_memory_equal(&before, &after, sizeof before);
    render_gl(f, &d, odd);
    snapshot(&g, &after);
    for (int i = 0; i < STATE_INTS; ++i)
        if (before.ints[i] != after.ints[i]) fail_msg("state int %d (0x%04x): %d -> %d", i, i < 21 ? state_ints[i] : 0,
                                                      before.ints[i], after.ints[i]);
    assert_memory_equal(&before, &after, sizeof before);
    dynem_render_mesh_destroy(m2);
    dynem_renderer_destroy(r2);
    snapshot(&g, &after);
    assert_memory_equal(&before, &after, sizeof before);
    /* the odd host state did not change what was drawn */
    assert_memory_equal(plain, odd, sizeof plain);

    if (polygon_mode) polygon_mode(GL_FRONT_AND_BACK, 0x1B02 /* GL_FILL */), g.Disable(0x8F9D);
    g.UseProgram(0);
    g.BindVertexArray(0);
    g.DeleteProgram(prog), g.DeleteShader(vs), g.DeleteShader(fs);
    g.DeleteTextures(2, tex), g.DeleteSamplers(1, &sampler), g.DeleteVertexArrays(1, &vao);
    g.DeleteBuffers(1, &vbo), g.DeleteBuffers(1, &ibo);
    g.BindSampler(1, 0);
    g.ActiveTexture(GL_TEXTURE0);
    g.Viewport(0, 0, W, H);
    g.Disable(GL_SCISSOR_TEST), g.Disable(GL_CULL_FACE), g.Disable(GL_BLEND), g.Disable(GL_POLYGON_OFFSET_FILL);
    g.FrontFace(GL_CCW);
    g.BlendFuncSeparate(GL_ONE, GL_ZERO, GL_ONE, GL_ZERO);
    g.BlendEquationSeparate(GL_FUNC_ADD, GL_FUNC_ADD);
    g.DepthFunc(GL_LESS), g.DepthMask(GL_TRUE), g.ColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
    g.PixelStorei(GL_UNPACK_ALIGNMENT, 4), g.PixelStorei(GL_UNPACK_ROW_LENGTH, 0), g.PixelStorei(GL_UNPACK_SKIP_PIXELS, 0);
}

/* ---- failure paths */

static const char* broken_object_shader(const char* name, void* user)
{
    (void)user;
    return !strcmp(name, "object.vert.glsl") ? "#version 300 es\nvoid main() { this is not glsl; }\n" : NULL;
}

static const char* broken_background_shader(const char* name, void* user)
{
    (void)user;
    return !strcmp(name, "background.frag.glsl") ? "#version 300 es\nout vec4 c; void main() { c = undefined_x; }\n"
                                                  : NULL;
}

static void test_shader_compile_failure_logs_glsl(void** state)
{
    fixture* f = *state;
    dynem_renderer* r = NULL;
    dynem_renderer_desc rd = {.get_proc_address = dynem_headless_get_proc, .shader_source = broken_background_shader};
    g_log_errors = 0;
    assert_int_equal(dynem_renderer_create(f->ctx, &rd, &r), DYNEM_ERROR_GL);
    assert_null(r);
    assert_int_equal(g_log_errors, 1);
    assert_non_null(strstr(g_log, "background.frag.glsl"));
    assert_non_null(strstr(g_log, "undefined_x")); /* the GLSL compiler's own log */
    printf("# %s: log: %.160s\n", dynem_headless_backend(), g_log);

    rd.shader_source = broken_object_shader;
    assert_int_equal(dynem_renderer_create(f->ctx, &rd, &r), DYNEM_OK);
    dynem_render_mesh* m = NULL;
    dynem_render_mesh_desc md = {.vertex_count = f->sphere.vertex_count, .positions = f->sphere.positions,
                                 .index_count = f->sphere.index_count, .indices = f->sphere.indices,
                                 .transfer_bands = BANDS, .transfer = f->sphere.transfer};
    assert_int_equal(dynem_render_mesh_create(r, &md, &m), DYNEM_OK);
    dynem_render_frame_desc d = base_frame(f);
    d.mesh = m;
    d.plane = NULL;
    g_log_errors = 0;
    assert_int_equal(dynem_render_frame(r, &d), DYNEM_ERROR_GL);
    assert_int_equal(g_log_errors, 1);
    assert_non_null(strstr(g_log, "object.vert.glsl"));
    assert_non_null(strstr(g_log, "DYNEM_NVEC 7"));
    assert_non_null(strstr(g_log, "error")); /* the compiler's log, not only ours */
    assert_true(strlen(g_log) > 60);
    dynem_render_mesh_destroy(m);
    dynem_renderer_destroy(r);
}

static void test_bad_input(void** state)
{
    fixture* f = *state;
    dynem_render_frame_desc d = base_frame(f);
    d.viewport[0] = 4, d.viewport[1] = 4, d.viewport[2] = 0, d.viewport[3] = 20;
    assert_int_equal(dynem_render_frame(f->r, &d), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "zero-size viewport"));
    d = base_frame(f);
    d.camera.width = 0;
    assert_int_equal(dynem_render_frame(f->r, &d), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "zero-size"));
    d = base_frame(f);
    d.viewport[2] = W, d.viewport[3] = H, d.camera.width = -W;
    assert_int_equal(dynem_render_frame(f->r, &d), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "negative image"));
    d = base_frame(f);
    d.camera.intrinsics.fx = NAN;
    assert_int_equal(dynem_render_frame(f->r, &d), DYNEM_ERROR_INVALID_ARGUMENT);
    d = base_frame(f);
    d.projection[0] = NAN, d.projection[5] = 1;
    assert_int_equal(dynem_render_frame(f->r, &d), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "projection"));
    d = base_frame(f);
    d.projection[0] = 1, d.view[3] = INFINITY;
    assert_int_equal(dynem_render_frame(f->r, &d), DYNEM_ERROR_INVALID_ARGUMENT);
    d = base_frame(f);
    float bad_sh[BANDS * BANDS][3];
    memcpy(bad_sh, f->sh, sizeof bad_sh);
    bad_sh[2][1] = INFINITY;
    d.sh = (const float(*)[3])bad_sh;
    assert_int_equal(dynem_render_frame(f->r, &d), DYNEM_ERROR_INVALID_ARGUMENT);
    d = base_frame(f);
    d.sh_bands = 17;
    assert_int_equal(dynem_render_frame(f->r, &d), DYNEM_ERROR_INVALID_ARGUMENT);
    d = base_frame(f);
    d.correction.inverse[4] = NAN; /* the inverse is used as given: checked, not recomputed */
    assert_int_equal(dynem_render_frame(f->r, &d), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "correction"));
    d = base_frame(f);
    memset(&d.correction, 0, sizeof d.correction);
    d.correction.matrix[0] = d.correction.matrix[4] = d.correction.matrix[8] = 2; /* no inverse given */
    assert_int_equal(dynem_render_frame(f->r, &d), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "inverse is all zero"));
    static const float identity4[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    d = base_frame(f);
    memcpy(d.camera.pose, identity4, sizeof identity4);
    d.camera.pose[3] = 0.5f; /* a row-major pose passed by mistake looks like this */
    assert_int_equal(dynem_render_frame(f->r, &d), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "camera pose: bottom row"));
    d = base_frame(f);
    memcpy(d.model, identity4, sizeof identity4);
    d.model[7] = 0.25f;
    assert_int_equal(dynem_render_frame(f->r, &d), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "model matrix: bottom row"));
    d = base_frame(f);
    d.model[0] = -d.model[0], d.model[1] = -d.model[1], d.model[2] = -d.model[2];
    assert_int_equal(dynem_render_frame(f->r, &d), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "mirror"));
    assert_int_equal(dynem_render_frame(NULL, &d), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_render_frame(f->r, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    d = base_frame(f);
    d.struct_size = sizeof d + 8;
    assert_int_equal(dynem_render_frame(f->r, &d), DYNEM_ERROR_UNSUPPORTED);

    dynem_render_mesh* m = (dynem_render_mesh*)0x1;
    dynem_render_mesh_desc md = {.vertex_count = f->sphere.vertex_count, .positions = f->sphere.positions,
                                 .index_count = f->sphere.index_count, .indices = f->sphere.indices,
                                 .transfer_bands = 8, .transfer = f->sphere.transfer};
    assert_int_equal(dynem_render_mesh_create(f->r, &md, &m), DYNEM_ERROR_UNSUPPORTED);
    assert_null(m);
    md.transfer_bands = BANDS;
    md.index_count = 7;
    assert_int_equal(dynem_render_mesh_create(f->r, &md, &m), DYNEM_ERROR_INVALID_ARGUMENT);
    uint32_t bad_idx[3] = {0, 1, f->sphere.vertex_count};
    md.index_count = 3, md.indices = bad_idx;
    assert_int_equal(dynem_render_mesh_create(f->r, &md, &m), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "out of range"));
    md.indices = f->sphere.indices, md.index_count = f->sphere.index_count;
    md.transfer_stride = 3;
    assert_int_equal(dynem_render_mesh_create(f->r, &md, &m), DYNEM_ERROR_INVALID_ARGUMENT);
    md.transfer_stride = 0;
    md.positions = NULL;
    assert_int_equal(dynem_render_mesh_create(f->r, &md, &m), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_render_mesh_create(f->r, NULL, &m), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_render_mesh_create(f->r, &md, NULL), DYNEM_ERROR_INVALID_ARGUMENT);

    dynem_render_plane* p = (dynem_render_plane*)0x1;
    dynem_render_plane_desc pd = {.vertex_count = f->plane.vertex_count, .positions = f->plane.positions,
                                  .index_count = f->plane.index_count, .indices = f->plane.indices,
                                  .transfer_bands = 6, .transfer_with = f->plane.transfer,
                                  .transfer_without = f->plane.transfer_without};
    assert_int_equal(dynem_render_plane_create(f->r, &pd, &p), DYNEM_ERROR_UNSUPPORTED);
    assert_null(p);
    pd.transfer_bands = BANDS, pd.transfer_without = NULL;
    assert_int_equal(dynem_render_plane_create(f->r, &pd, &p), DYNEM_ERROR_INVALID_ARGUMENT);

    dynem_renderer* r = (dynem_renderer*)0x1;
    assert_int_equal(dynem_renderer_create(f->ctx, &(dynem_renderer_desc){0}, &r), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(r);
    assert_int_equal(dynem_renderer_create(f->ctx, NULL, &r), DYNEM_ERROR_INVALID_ARGUMENT);

    /* the renderer still works after all that */
    static uint8_t img[W * H * 4];
    d = base_frame(f);
    render_gl(f, &d, img);
}

/* A desc from an older, smaller header: only its struct_size bytes are read and the rest
 * takes the defaults. A 4-byte allocation holding only struct_size (ASan catches any read
 * past it), and descs cut before their last fields with garbage (NaN bytes) after. */
static void* struct_size_only(void)
{
    uint32_t* p = malloc(sizeof *p);
    *p = sizeof *p;
    return p;
}

/* A copy of desc (size bytes) whose struct_size ends at `keep`, the rest 0xFF. */
static void* truncated_copy(const void* desc, size_t size, size_t keep)
{
    unsigned char* p = malloc(size);
    memcpy(p, desc, size);
    memset(p + keep, 0xFF, size - keep);
    uint32_t n = (uint32_t)keep;
    memcpy(p, &n, sizeof n);
    return p;
}

static void test_short_struct_size(void** state)
{
    fixture* f = *state;
    void* tiny = struct_size_only();
    dynem_renderer* r = (dynem_renderer*)0x1;
    assert_int_equal(dynem_renderer_create(f->ctx, tiny, &r), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(r);
    assert_non_null(strstr(dynem_last_error(), "get_proc_address is required"));
    dynem_render_mesh* m = (dynem_render_mesh*)0x1;
    assert_int_equal(dynem_render_mesh_create(f->r, tiny, &m), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(m);
    assert_non_null(strstr(dynem_last_error(), "vertex_count and positions are required"));
    dynem_render_plane* p = (dynem_render_plane*)0x1;
    assert_int_equal(dynem_render_plane_create(f->r, tiny, &p), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(p);
    assert_int_equal(dynem_render_frame(f->r, tiny), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "fx, fy must be positive"));
    dynem_render_asset* a = (dynem_render_asset*)0x1;
    assert_int_equal(dynem_render_asset_load(f->r, tiny, &a), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(a);
    assert_non_null(strstr(dynem_last_error(), "no path"));
    assert_int_equal(dynem_render_asset_from_meshes(f->r, &f->mesh, 1, f->gl_plane, &a), DYNEM_OK);
    f->mesh = NULL, f->gl_plane = NULL; /* the asset owns them now */
    assert_int_equal(dynem_render_asset_draw(f->r, a, tiny), DYNEM_ERROR_INVALID_ARGUMENT);
    free(tiny);

    /* the frame cut before shadow_color draws exactly like one with the defaults */
    dynem_render_frame_desc d = base_frame(f);
    d.mesh = NULL, d.plane = NULL; /* the asset's */
    d.shadow_color[0] = d.shadow_color[1] = d.shadow_color[2] = 0, d.shadow_opacity = 0;
    static uint8_t want[W * H * 4], got[W * H * 4];
    assert_int_equal(dynem_render_asset_draw(f->r, a, &d), DYNEM_OK);
    dynem_headless_read_rgba(g_headless, want);
    dynem_render_frame_desc* cut = truncated_copy(&d, sizeof d, offsetof(dynem_render_frame_desc, shadow_color));
    memset(got, 0, sizeof got);
    assert_int_equal(dynem_render_asset_draw(f->r, a, cut), DYNEM_OK);
    dynem_headless_read_rgba(g_headless, got);
    assert_memory_equal(want, got, sizeof want);
    free(cut);
    dynem_render_asset_destroy(a);

    /* a mesh cut before base_color_factor, a plane before edge_fade: the defaults */
    dynem_render_mesh_desc md = {.vertex_count = f->sphere.vertex_count, .positions = f->sphere.positions,
                                 .index_count = f->sphere.index_count, .indices = f->sphere.indices,
                                 .transfer_bands = BANDS, .transfer = f->sphere.transfer};
    dynem_render_mesh_desc* mcut = truncated_copy(&md, sizeof md, offsetof(dynem_render_mesh_desc, base_color_factor));
    assert_int_equal(dynem_render_mesh_create(f->r, mcut, &f->mesh), DYNEM_OK);
    free(mcut);
    dynem_render_plane_desc pd = {.vertex_count = f->plane.vertex_count, .positions = f->plane.positions,
                                  .index_count = f->plane.index_count, .indices = f->plane.indices,
                                  .transfer_bands = BANDS, .transfer_with = f->plane.transfer,
                                  .transfer_without = f->plane.transfer_without};
    dynem_render_plane_desc* pcut = truncated_copy(&pd, sizeof pd, offsetof(dynem_render_plane_desc, edge_fade));
    assert_int_equal(dynem_render_plane_create(f->r, pcut, &f->gl_plane), DYNEM_OK);
    free(pcut);
    dynem_render_frame_desc fd = base_frame(f);
    render_gl(f, &fd, got);
}

static void test_missing_context(void** state)
{
    fixture* f = *state;
    assert_int_equal(dynem_headless_release_current(g_headless), 0);
    dynem_renderer* r = (dynem_renderer*)0x1;
    dynem_renderer_desc rd = {.get_proc_address = dynem_headless_get_proc};
    assert_int_equal(dynem_renderer_create(f->ctx, &rd, &r), DYNEM_ERROR_GL);
    assert_null(r);
    assert_non_null(strstr(dynem_last_error(), "no current GL context"));
    dynem_render_frame_desc d = base_frame(f);
    assert_int_equal(dynem_render_frame(f->r, &d), DYNEM_ERROR_GL);
    assert_non_null(strstr(dynem_last_error(), "no current GL context"));
    dynem_render_mesh* m = NULL;
    dynem_render_mesh_desc md = {.vertex_count = 3, .positions = (float[9]){0, 0, 0, 1, 0, 0, 0, 1, 0},
                                 .normals = (float[9]){0, 0, 1, 0, 0, 1, 0, 0, 1}, .cosine_fallback = 1};
    assert_int_equal(dynem_render_mesh_create(f->r, &md, &m), DYNEM_ERROR_GL);
    assert_null(m);
    assert_int_equal(dynem_headless_make_current(g_headless), 0);
    static uint8_t img[W * H * 4];
    render_gl(f, &d, img);
}

/* Pure maths: the SH rotation against evaluating the rotated function directly. */
static void test_sh_rotation_exact(void** state)
{
    (void)state;
    for (int bands = 1; bands <= 8; ++bands) {
        int n = bands * bands;
        float in[64][3], out[64][3];
        for (int k = 0; k < 3 * n; ++k) in[k / 3][k % 3] = (float)sin(1.7 * k + 0.3);
        float model[16];
        double rot[9];
        base_model(model, rot);
        assert_int_equal(dynem__sh_rotate_lighting(bands, (const float(*)[3])in, rot, out), DYNEM_OK);
        double max_err = 0, scale = 0;
        for (int t = 0; t < 50; ++t) {
            double d[3] = {sin(0.37 * t + 1), cos(0.91 * t), sin(1.3 * t + 0.2)}, rd[3];
            for (int i = 0; i < 3; ++i) rd[i] = rot[i] * d[0] + rot[3 + i] * d[1] + rot[6 + i] * d[2];
            double yo[64], yw[64];
            dynem_sh_eval_basis_d(bands, d, yo);
            dynem_sh_eval_basis_d(bands, rd, yw);
            for (int c = 0; c < 3; ++c) {
                double a = 0, b = 0;
                for (int k = 0; k < n; ++k) a += out[k][c] * yo[k], b += in[k][c] * yw[k];
                max_err = fmax(max_err, fabs(a - b));
                scale = fmax(scale, fabs(b));
            }
        }
        assert_true(max_err <= 2e-5 * fmax(1, scale));
    }
    assert_int_equal(dynem__sh_rotate_lighting(0, (const float[1][3]){{0}}, (double[9]){0}, (float[1][3]){{0}}),
                     DYNEM_ERROR_INVALID_ARGUMENT);
}

static void test_asset_api(void** state)
{
    fixture* f = *state;
    dynem_render_frame_desc d = base_frame(f);
    static uint8_t direct[W * H * 4], via_asset[W * H * 4];
    render_gl(f, &d, direct);
    dynem_render_asset* a = (dynem_render_asset*)0x1;
    assert_int_equal(dynem_render_asset_from_meshes(f->r, NULL, 1, NULL, &a), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(a);
    dynem_render_mesh* none[1] = {NULL};
    assert_int_equal(dynem_render_asset_from_meshes(f->r, none, 1, NULL, &a), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_render_asset_from_meshes(f->r, &f->mesh, 1, f->gl_plane, &a), DYNEM_OK);
    dynem_render_asset_info info;
    assert_int_equal(dynem_render_asset_get_info(a, &info), DYNEM_OK);
    assert_int_equal(info.mesh_count, 1);
    assert_int_equal(info.bands, BANDS);
    assert_int_equal(info.has_plane, 1);
    assert_int_equal(info.vertex_count, f->sphere.vertex_count);
    assert_float_equal(info.bounds_min[1], 0.0, 1e-5);
    assert_float_equal(info.bounds_max[1], 0.2, 1e-5);
    d.mesh = NULL, d.plane = NULL; /* replaced by the asset's */
    assert_int_equal(dynem_render_asset_draw(f->r, a, &d), DYNEM_OK);
    dynem_headless_read_rgba(g_headless, via_asset);
    assert_memory_equal(direct, via_asset, sizeof direct);
    /* the asset owns the mesh and plane now */
    dynem_render_asset_destroy(a);
    f->mesh = NULL, f->gl_plane = NULL;
    dynem_render_asset_desc ad = {.path = "/nonexistent/baked.glb"};
    a = (dynem_render_asset*)0x1;
    assert_int_not_equal(dynem_render_asset_load(f->r, &ad, &a), DYNEM_OK);
    assert_null(a);
    assert_non_null(strstr(dynem_last_error(), "baked.glb"));
    assert_int_equal(dynem_render_asset_load(f->r, NULL, &a), DYNEM_ERROR_INVALID_ARGUMENT);
}

/* Pixels whose colour differs from b's by more than `tol` levels in some channel. */
static int pixels_differing(const uint8_t* a, const uint8_t* b, int tol)
{
    int n = 0;
    for (int i = 0; i < W * H; ++i) {
        int off = 0;
        for (int c = 0; c < 3; ++c) off |= abs((int)a[4 * i + c] - (int)b[4 * i + c]) > tol;
        n += off;
    }
    return n;
}

/* An engine's matrices for the base camera, written out as Unity builds them (GL eye
 * space: x right, y up, looking down −z): view = flip(y, z) · pose⁻¹ (a rigid inverse in
 * double), projection = the GL frustum of the pinhole (fx, fy, cx, cy, W, H, n, f). */
static void engine_matrices(const dynem_camera* cam, float n, float far, float view[16], float proj[16])
{
    const float* P = cam->pose;
    memset(view, 0, 16 * sizeof *view);
    for (int r = 0; r < 3; ++r) {
        const double flip = r == 0 ? 1 : -1;
        double t = 0;
        for (int c = 0; c < 3; ++c) {
            view[c * 4 + r] = (float)(flip * P[r * 4 + c]); /* row r of Rᵀ = column r of R */
            t += (double)P[r * 4 + c] * P[12 + c];
        }
        view[12 + r] = (float)(-flip * t);
    }
    view[15] = 1;
    const dynem_intrinsics* k = &cam->intrinsics;
    const double w = cam->width, h = cam->height;
    memset(proj, 0, 16 * sizeof *proj);
    proj[0] = (float)(2 * k->fx / w);
    proj[5] = (float)(2 * k->fy / h);
    proj[8] = (float)(1 - 2 * (k->cx + 0.5) / w);  /* x_ndc = 2(u + ½)/W − 1 with u = fx·x/(−z) + cx */
    proj[9] = (float)(2 * (k->cy + 0.5) / h - 1);  /* y_ndc = 1 − 2(v + ½)/H with v = fy·y/z + cy */
    proj[10] = (float)(-(far + n) / ((double)far - n));
    proj[14] = (float)(-2.0 * far * n / ((double)far - n));
    proj[11] = -1;
}

/* The engine path: the same scene through the engine's GL view and projection matrices
 * draws the same image as through the pinhole camera (up to rasterisation rounding at
 * silhouettes), and a view in the wrong handedness (OpenCV axes passed as GL eye space)
 * does not. */
static void test_engine_matrices_match_pinhole(void** state)
{
    fixture* f = *state;
    dynem_render_frame_desc pin = base_frame(f);
    static uint8_t a[W * H * 4], b[W * H * 4], wrong[W * H * 4];
    render_gl(f, &pin, a);

    dynem_render_frame_desc eng = pin;
    engine_matrices(&pin.camera, pin.near_plane, pin.far_plane, eng.view, eng.projection);
    /* the projection is dynem_render_projection's matrix with the eye axes flipped back */
    float P[16];
    assert_int_equal(dynem_render_projection(&pin.camera, pin.near_plane, pin.far_plane, P), DYNEM_OK);
    for (int c = 0; c < 4; ++c)
        for (int r = 0; r < 4; ++r)
            assert_float_equal(eng.projection[c * 4 + r], (c == 1 || c == 2 ? -1 : 1) * P[c * 4 + r], 1e-6);
    /* the pinhole camera is not used: only its size (the default viewport) */
    eng.camera = (dynem_camera){.width = W, .height = H};
    eng.near_plane = eng.far_plane = 0;
    render_gl(f, &eng, b);
    int object = 0;
    for (int i = 0; i < W * H; ++i) object += memcmp(a + 4 * i, f->background + 4 * i, 3) != 0;
    const int differ = pixels_differing(b, a, 1);
    printf("# %s: engine matrices vs pinhole: %d of %d pixels differ by > 1 level (%d not background)\n",
           dynem_headless_backend(), differ, W * H, object);
    assert_true(object > 3000);      /* the object and its shadow are in view */
    assert_true(differ <= 20);       /* a few silhouette pixels at most */

    /* wrong handedness: world → OpenCV camera as the GL view (no y, z flip) */
    float pose_inv[16];
    memcpy(pose_inv, eng.view, sizeof pose_inv);
    for (int c = 0; c < 4; ++c) pose_inv[c * 4 + 1] = -pose_inv[c * 4 + 1], pose_inv[c * 4 + 2] = -pose_inv[c * 4 + 2];
    memcpy(eng.view, pose_inv, sizeof pose_inv);
    render_gl(f, &eng, wrong);
    const int wrong_differ = pixels_differing(wrong, a, 1);
    printf("# %s: wrong-handed view: %d pixels differ\n", dynem_headless_backend(), wrong_differ);
    assert_true(wrong_differ > object / 2);

    /* engine matrices with no camera size and no viewport: nothing to size the viewport */
    eng.camera.width = eng.camera.height = 0;
    assert_int_equal(dynem_render_frame(f->r, &eng), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "viewport"));
}

static void test_projection_matches_opencv(void** state)
{
    (void)state;
    dynem_camera cam;
    base_camera(&cam);
    const dynem_intrinsics* k = &cam.intrinsics;
    const float near_plane = NEAR_PLANE_CM / 100.0f, far_plane = FAR_PLANE_M;
    float P[16];
    assert_int_equal(dynem_render_projection(&cam, near_plane, far_plane, P), DYNEM_OK);
    const double pts[3][3] = {{0.1, -0.05, 1.0}, {-0.3, 0.2, 2.5}, {0, 0, 0.5}};
    for (int i = 0; i < 3; ++i) {
        double c[4];
        for (int r = 0; r < 4; ++r) c[r] = P[r] * pts[i][0] + P[4 + r] * pts[i][1] + P[8 + r] * pts[i][2] + P[12 + r];
        double u = (c[0] / c[3] + 1) * 0.5 * cam.width - 0.5, v = (1 - c[1] / c[3]) * 0.5 * cam.height - 0.5;
        assert_float_equal(u, k->fx * pts[i][0] / pts[i][2] + k->cx, 1e-3);
        assert_float_equal(v, k->fy * pts[i][1] / pts[i][2] + k->cy, 1e-3);
    }
    double zn = (P[10] * near_plane + P[14]) / near_plane, zf = (P[10] * far_plane + P[14]) / far_plane;
    assert_float_equal(zn, -1, 1e-5);
    assert_float_equal(zf, 1, 1e-4);
    assert_int_equal(dynem_render_projection(&cam, 2, 1, P), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_render_projection(NULL, near_plane, far_plane, P), DYNEM_ERROR_INVALID_ARGUMENT);
    float D[16]; /* 0 = the defaults 0.05 and 100 */
    assert_int_equal(dynem_render_projection(&cam, 0, 0, D), DYNEM_OK);
    assert_float_equal((D[10] * 100 + D[14]) / 100, 1, 1e-4);
}

int main(void)
{
    char why[256] = "";
    if (dynem_headless_create(W, H, &g_headless, why, sizeof why)) {
        printf("SKIP: cannot create a %s GL context: %s\n", dynem_headless_backend(), why);
        return 77;
    }
    printf("# %s: GL_RENDERER %s\n", dynem_headless_backend(), dynem_headless_renderer(g_headless));
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sh_rotation_exact),
        cmocka_unit_test(test_projection_matches_opencv),
        cmocka_unit_test_setup_teardown(test_object_psnr_and_shadow_alpha, setup, teardown),
        cmocka_unit_test_setup_teardown(test_inverse_correction_tint, setup, teardown),
        cmocka_unit_test_setup_teardown(test_engine_matrices_match_pinhole, setup, teardown),
        cmocka_unit_test_setup_teardown(test_band_variant, setup, teardown),
        cmocka_unit_test_setup_teardown(test_texture_and_cosine_fallback, setup, teardown),
        cmocka_unit_test_setup_teardown(test_gl_state_restored, setup, teardown),
        cmocka_unit_test_setup_teardown(test_shader_compile_failure_logs_glsl, setup, teardown),
        cmocka_unit_test_setup_teardown(test_bad_input, setup, teardown),
        cmocka_unit_test_setup_teardown(test_short_struct_size, setup, teardown),
        cmocka_unit_test_setup_teardown(test_missing_context, setup, teardown),
        cmocka_unit_test_setup_teardown(test_asset_api, setup, teardown),
    };
    int failed = cmocka_run_group_tests(tests, NULL, NULL);
    dynem_headless_destroy(g_headless);
    return failed;
}
