/* renderer.c — GLES 3.0 renderer (paper §7): SH transfer shading, inverse-correction tint,
 * soft shadow plane, camera background. GL entry points come from the host's loader, so
 * libdynem links no GL library (see dynem/render.h for the contract). */
#define GL_GLES_PROTOTYPES 0
#include <GLES3/gl3.h>

#include "dynem/render.h"
#include "dynem/sh.h"
#include "internal.h"
#include "render_internal.h"

#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Desktop-GL-only enum (not in the ES headers): must be off or the shader's sRGB encoding
 * would be applied twice. */
#define DYNEM_GL_FRAMEBUFFER_SRGB 0x8DB9
/* Desktop-only state that would change what we draw: restart index and polygon mode. */
#define DYNEM_GL_PRIMITIVE_RESTART 0x8F9D
#define DYNEM_GL_POLYGON_MODE 0x0B40
#define DYNEM_GL_FILL 0x1B02
typedef void (*dynem_pfn_polygon_mode)(GLenum face, GLenum mode);

#define GL_FUNCS(X)                                                                   \
    X(PFNGLGETSTRINGPROC, GetString)                                                  \
    X(PFNGLGETERRORPROC, GetError)                                                    \
    X(PFNGLGETINTEGERVPROC, GetIntegerv)                                              \
    X(PFNGLGETFLOATVPROC, GetFloatv)                                                  \
    X(PFNGLGETBOOLEANVPROC, GetBooleanv)                                              \
    X(PFNGLISENABLEDPROC, IsEnabled)                                                  \
    X(PFNGLENABLEPROC, Enable)                                                        \
    X(PFNGLDISABLEPROC, Disable)                                                      \
    X(PFNGLVIEWPORTPROC, Viewport)                                                    \
    X(PFNGLSCISSORPROC, Scissor)                                                      \
    X(PFNGLCLEARPROC, Clear)                                                          \
    X(PFNGLCLEARCOLORPROC, ClearColor)                                                \
    X(PFNGLCLEARDEPTHFPROC, ClearDepthf)                                              \
    X(PFNGLDEPTHFUNCPROC, DepthFunc)                                                  \
    X(PFNGLDEPTHMASKPROC, DepthMask)                                                  \
    X(PFNGLCOLORMASKPROC, ColorMask)                                                  \
    X(PFNGLBLENDFUNCSEPARATEPROC, BlendFuncSeparate)                                  \
    X(PFNGLBLENDEQUATIONSEPARATEPROC, BlendEquationSeparate)                          \
    X(PFNGLCREATESHADERPROC, CreateShader)                                            \
    X(PFNGLSHADERSOURCEPROC, ShaderSource)                                            \
    X(PFNGLCOMPILESHADERPROC, CompileShader)                                          \
    X(PFNGLGETSHADERIVPROC, GetShaderiv)                                              \
    X(PFNGLGETSHADERINFOLOGPROC, GetShaderInfoLog)                                    \
    X(PFNGLDELETESHADERPROC, DeleteShader)                                            \
    X(PFNGLCREATEPROGRAMPROC, CreateProgram)                                          \
    X(PFNGLATTACHSHADERPROC, AttachShader)                                            \
    X(PFNGLLINKPROGRAMPROC, LinkProgram)                                              \
    X(PFNGLGETPROGRAMIVPROC, GetProgramiv)                                            \
    X(PFNGLGETPROGRAMINFOLOGPROC, GetProgramInfoLog)                                  \
    X(PFNGLDELETEPROGRAMPROC, DeleteProgram)                                          \
    X(PFNGLUSEPROGRAMPROC, UseProgram)                                                \
    X(PFNGLGETUNIFORMLOCATIONPROC, GetUniformLocation)                                \
    X(PFNGLUNIFORM1IPROC, Uniform1i)                                                  \
    X(PFNGLUNIFORM3FVPROC, Uniform3fv)                                                \
    X(PFNGLUNIFORM4FVPROC, Uniform4fv)                                                \
    X(PFNGLUNIFORMMATRIX3FVPROC, UniformMatrix3fv)                                    \
    X(PFNGLUNIFORMMATRIX4FVPROC, UniformMatrix4fv)                                    \
    X(PFNGLGENBUFFERSPROC, GenBuffers)                                                \
    X(PFNGLBINDBUFFERPROC, BindBuffer)                                                \
    X(PFNGLBUFFERDATAPROC, BufferData)                                                \
    X(PFNGLBUFFERSUBDATAPROC, BufferSubData)                                          \
    X(PFNGLDELETEBUFFERSPROC, DeleteBuffers)                                          \
    X(PFNGLGENVERTEXARRAYSPROC, GenVertexArrays)                                      \
    X(PFNGLBINDVERTEXARRAYPROC, BindVertexArray)                                      \
    X(PFNGLDELETEVERTEXARRAYSPROC, DeleteVertexArrays)                                \
    X(PFNGLENABLEVERTEXATTRIBARRAYPROC, EnableVertexAttribArray)                      \
    X(PFNGLDISABLEVERTEXATTRIBARRAYPROC, DisableVertexAttribArray)                    \
    X(PFNGLVERTEXATTRIBPOINTERPROC, VertexAttribPointer)                              \
    X(PFNGLGENTEXTURESPROC, GenTextures)                                              \
    X(PFNGLBINDTEXTUREPROC, BindTexture)                                              \
    X(PFNGLDELETETEXTURESPROC, DeleteTextures)                                        \
    X(PFNGLTEXIMAGE2DPROC, TexImage2D)                                                \
    X(PFNGLTEXSUBIMAGE2DPROC, TexSubImage2D)                                          \
    X(PFNGLTEXPARAMETERIPROC, TexParameteri)                                          \
    X(PFNGLGENERATEMIPMAPPROC, GenerateMipmap)                                        \
    X(PFNGLACTIVETEXTUREPROC, ActiveTexture)                                          \
    X(PFNGLBINDSAMPLERPROC, BindSampler)                                              \
    X(PFNGLPIXELSTOREIPROC, PixelStorei)                                              \
    X(PFNGLDRAWELEMENTSPROC, DrawElements)                                            \
    X(PFNGLDRAWARRAYSPROC, DrawArrays)

typedef struct gl_api {
#define GL_MEMBER(type, name) type name;
    GL_FUNCS(GL_MEMBER)
#undef GL_MEMBER
} gl_api;

enum { MAX_OBJECT_NVEC = 13, MAX_PLANE_NVEC = 7, PLANE_WITHOUT_LOCATION = 8, PLANE_FADE_LOCATION = 15, TRANSFER_LOCATION = 2 };

typedef struct program {
    GLuint id;
    GLint mvp, sh, base_color, base_texture, inv_correction, inv_offset, shadow, image, color;
} program;

struct dynem_renderer {
    dynem_context* ctx;
    gl_api gl;
    bool desktop;
    dynem_pfn_polygon_mode polygon_mode; /* desktop GL only */
    char info[256];
    dynem_shader_source_fn shader_source;
    void* shader_user_data;
    program object[DYNEM_RENDER_MAX_MESH_BANDS + 1][2]; /* by band count and texturing, compiled on first use */
    program plane[DYNEM_RENDER_MAX_PLANE_BANDS + 1];
    program background, flat;
    GLuint background_texture, empty_vao;
    uint32_t background_width, background_height;
};

struct dynem_render_mesh {
    dynem_renderer* renderer;
    GLuint vao, vbo, ibo, texture;
    uint32_t vertex_count, index_count;
    float bounds_min[3], bounds_max[3];
    int bands, nvec;
    bool has_texcoords;
    float base_color[4];
};

struct dynem_render_plane {
    dynem_renderer* renderer;
    GLuint vao, vbo, ibo;
    uint32_t vertex_count, index_count;
    int bands, nvec;
};

static int nvec_for_bands(int bands) { return (bands * bands + 3) / 4; }

/* ---------------------------------------------------------------------------------
 * GL state: everything any entry point touches, saved first and restored last. */

static const GLenum saved_enables[] = {GL_DEPTH_TEST, GL_BLEND, GL_CULL_FACE, GL_SCISSOR_TEST, GL_STENCIL_TEST,
                                       GL_POLYGON_OFFSET_FILL, GL_SAMPLE_ALPHA_TO_COVERAGE, GL_SAMPLE_COVERAGE,
                                       GL_RASTERIZER_DISCARD, GL_DITHER};
enum { SAVED_ENABLE_COUNT = sizeof saved_enables / sizeof saved_enables[0] };
static const GLenum saved_unpack[] = {GL_UNPACK_ALIGNMENT, GL_UNPACK_ROW_LENGTH, GL_UNPACK_SKIP_ROWS,
                                      GL_UNPACK_SKIP_PIXELS, GL_UNPACK_IMAGE_HEIGHT, GL_UNPACK_SKIP_IMAGES};
enum { SAVED_UNPACK_COUNT = sizeof saved_unpack / sizeof saved_unpack[0] };

typedef struct gl_state {
    GLint program, vao, array_buffer, unpack_buffer, active_texture;
    GLint texture[2], sampler[2];
    GLint viewport[4], scissor[4], unpack[SAVED_UNPACK_COUNT], polygon_mode[2];
    GLboolean enabled[SAVED_ENABLE_COUNT], framebuffer_srgb, primitive_restart;
    GLint depth_func, blend_src_rgb, blend_dst_rgb, blend_src_alpha, blend_dst_alpha, blend_eq_rgb, blend_eq_alpha;
    GLboolean depth_mask, color_mask[4];
    GLfloat clear_color[4], clear_depth;
} gl_state;

static void drain_errors(dynem_renderer* r)
{
    for (int i = 0; i < 16; ++i) {
        GLenum e = r->gl.GetError();
        if (e == GL_NO_ERROR) return;
        dynem__logf(r->ctx, DYNEM_LOG_DEBUG, "renderer: host GL error 0x%04x pending on entry (consumed)", e);
    }
}

static void state_save(dynem_renderer* r, gl_state* s)
{
    const gl_api* gl = &r->gl;
    drain_errors(r);
    gl->GetIntegerv(GL_CURRENT_PROGRAM, &s->program);
    gl->GetIntegerv(GL_VERTEX_ARRAY_BINDING, &s->vao);
    gl->GetIntegerv(GL_ARRAY_BUFFER_BINDING, &s->array_buffer);
    gl->GetIntegerv(GL_PIXEL_UNPACK_BUFFER_BINDING, &s->unpack_buffer);
    gl->GetIntegerv(GL_ACTIVE_TEXTURE, &s->active_texture);
    for (int u = 0; u < 2; ++u) {
        gl->ActiveTexture(GL_TEXTURE0 + u);
        gl->GetIntegerv(GL_TEXTURE_BINDING_2D, &s->texture[u]);
        gl->GetIntegerv(GL_SAMPLER_BINDING, &s->sampler[u]);
    }
    gl->ActiveTexture((GLenum)s->active_texture);
    gl->GetIntegerv(GL_VIEWPORT, s->viewport);
    gl->GetIntegerv(GL_SCISSOR_BOX, s->scissor);
    for (int i = 0; i < SAVED_UNPACK_COUNT; ++i) gl->GetIntegerv(saved_unpack[i], &s->unpack[i]);
    for (int i = 0; i < SAVED_ENABLE_COUNT; ++i) s->enabled[i] = gl->IsEnabled(saved_enables[i]);
    s->framebuffer_srgb = r->desktop ? gl->IsEnabled(DYNEM_GL_FRAMEBUFFER_SRGB) : GL_FALSE;
    s->primitive_restart = r->desktop ? gl->IsEnabled(DYNEM_GL_PRIMITIVE_RESTART) : GL_FALSE;
    s->polygon_mode[0] = s->polygon_mode[1] = DYNEM_GL_FILL;
    if (r->polygon_mode) gl->GetIntegerv(DYNEM_GL_POLYGON_MODE, s->polygon_mode);
    gl->GetIntegerv(GL_DEPTH_FUNC, &s->depth_func);
    gl->GetIntegerv(GL_BLEND_SRC_RGB, &s->blend_src_rgb);
    gl->GetIntegerv(GL_BLEND_DST_RGB, &s->blend_dst_rgb);
    gl->GetIntegerv(GL_BLEND_SRC_ALPHA, &s->blend_src_alpha);
    gl->GetIntegerv(GL_BLEND_DST_ALPHA, &s->blend_dst_alpha);
    gl->GetIntegerv(GL_BLEND_EQUATION_RGB, &s->blend_eq_rgb);
    gl->GetIntegerv(GL_BLEND_EQUATION_ALPHA, &s->blend_eq_alpha);
    gl->GetBooleanv(GL_DEPTH_WRITEMASK, &s->depth_mask);
    gl->GetBooleanv(GL_COLOR_WRITEMASK, s->color_mask);
    gl->GetFloatv(GL_COLOR_CLEAR_VALUE, s->clear_color);
    gl->GetFloatv(GL_DEPTH_CLEAR_VALUE, &s->clear_depth);
}

static void state_restore(dynem_renderer* r, const gl_state* s)
{
    const gl_api* gl = &r->gl;
    gl->UseProgram((GLuint)s->program);
    gl->BindVertexArray((GLuint)s->vao);
    gl->BindBuffer(GL_ARRAY_BUFFER, (GLuint)s->array_buffer);
    gl->BindBuffer(GL_PIXEL_UNPACK_BUFFER, (GLuint)s->unpack_buffer);
    for (int u = 0; u < 2; ++u) {
        gl->ActiveTexture(GL_TEXTURE0 + u);
        gl->BindTexture(GL_TEXTURE_2D, (GLuint)s->texture[u]);
        gl->BindSampler((GLuint)u, (GLuint)s->sampler[u]);
    }
    gl->ActiveTexture((GLenum)s->active_texture);
    gl->Viewport(s->viewport[0], s->viewport[1], s->viewport[2], s->viewport[3]);
    gl->Scissor(s->scissor[0], s->scissor[1], s->scissor[2], s->scissor[3]);
    for (int i = 0; i < SAVED_UNPACK_COUNT; ++i) gl->PixelStorei(saved_unpack[i], s->unpack[i]);
    for (int i = 0; i < SAVED_ENABLE_COUNT; ++i)
        (s->enabled[i] ? gl->Enable : gl->Disable)(saved_enables[i]);
    if (r->desktop) {
        (s->framebuffer_srgb ? gl->Enable : gl->Disable)(DYNEM_GL_FRAMEBUFFER_SRGB);
        (s->primitive_restart ? gl->Enable : gl->Disable)(DYNEM_GL_PRIMITIVE_RESTART);
    }
    if (r->polygon_mode) r->polygon_mode(GL_FRONT_AND_BACK, (GLenum)s->polygon_mode[0]);
    gl->DepthFunc((GLenum)s->depth_func);
    gl->BlendFuncSeparate((GLenum)s->blend_src_rgb, (GLenum)s->blend_dst_rgb, (GLenum)s->blend_src_alpha,
                          (GLenum)s->blend_dst_alpha);
    gl->BlendEquationSeparate((GLenum)s->blend_eq_rgb, (GLenum)s->blend_eq_alpha);
    gl->DepthMask(s->depth_mask);
    gl->ColorMask(s->color_mask[0], s->color_mask[1], s->color_mask[2], s->color_mask[3]);
    gl->ClearColor(s->clear_color[0], s->clear_color[1], s->clear_color[2], s->clear_color[3]);
    gl->ClearDepthf(s->clear_depth);
}

/* Upload state: tightly packed client memory, no pixel-unpack buffer. */
static void set_unpack_state(const gl_api* gl)
{
    gl->BindBuffer(GL_PIXEL_UNPACK_BUFFER, 0);
    gl->PixelStorei(GL_UNPACK_ALIGNMENT, 1);
    for (int i = 1; i < SAVED_UNPACK_COUNT; ++i) gl->PixelStorei(saved_unpack[i], 0);
}

/* Ends a call: restores state; GL errors raised by our own calls become DYNEM_ERROR_GL. */
static dynem_status finish_call(dynem_renderer* r, const gl_state* s, dynem_status status, const char* what)
{
    GLenum error = r->gl.GetError();
    state_restore(r, s);
    if (status == DYNEM_OK && error != GL_NO_ERROR)
        return dynem__fail(r->ctx, DYNEM_ERROR_GL, "renderer: %s raised GL error 0x%04x", what, error);
    return status;
}

static bool context_current(const dynem_renderer* r) { return r->gl.GetString(GL_VERSION) != NULL; }

/* ---------------------------------------------------------------------------------
 * Shaders: embedded text (or the host's override), `#define`s inserted after #version. */

static const char* shader_text(dynem_renderer* r, const char* name)
{
    const char* text = r->shader_source ? r->shader_source(name, r->shader_user_data) : NULL;
    return text ? text : dynem__shader_source(name);
}

static GLuint compile_shader(dynem_renderer* r, GLenum type, const char* name, const char* defines)
{
    const gl_api* gl = &r->gl;
    const char* text = shader_text(r, name);
    if (!text) {
        dynem__fail(r->ctx, DYNEM_ERROR_INTERNAL, "renderer: shader %s is not embedded", name);
        return 0;
    }
    /* #version must stay first: split after its line. */
    const char* body = text;
    int head_len = 0;
    if (!strncmp(text, "#version", 8)) {
        const char* nl = strchr(text, '\n');
        body = nl ? nl + 1 : text + strlen(text);
        head_len = (int)(body - text);
    }
    const char* parts[3] = {text, defines, body};
    GLint lengths[3] = {head_len, (GLint)strlen(defines), -1};
    GLuint shader = gl->CreateShader(type);
    gl->ShaderSource(shader, 3, parts, lengths);
    gl->CompileShader(shader);
    GLint ok = 0;
    gl->GetShaderiv(shader, GL_COMPILE_STATUS, &ok);
    if (!ok) {
        char log[2048] = "";
        gl->GetShaderInfoLog(shader, sizeof log, NULL, log);
        gl->DeleteShader(shader);
        dynem__fail(r->ctx, DYNEM_ERROR_GL, "renderer: compiling %s (%s) failed:\n%s", name, defines, log);
        return 0;
    }
    return shader;
}

static dynem_status build_program(dynem_renderer* r, const char* vs_name, const char* fs_name, const char* defines,
                                  program* out)
{
    const gl_api* gl = &r->gl;
    GLuint vs = compile_shader(r, GL_VERTEX_SHADER, vs_name, defines);
    if (!vs) return DYNEM_ERROR_GL;
    GLuint fs = compile_shader(r, GL_FRAGMENT_SHADER, fs_name, defines);
    if (!fs) {
        gl->DeleteShader(vs);
        return DYNEM_ERROR_GL;
    }
    GLuint id = gl->CreateProgram();
    gl->AttachShader(id, vs);
    gl->AttachShader(id, fs);
    gl->LinkProgram(id);
    gl->DeleteShader(vs);
    gl->DeleteShader(fs);
    GLint ok = 0;
    gl->GetProgramiv(id, GL_LINK_STATUS, &ok);
    if (!ok) {
        char log[2048] = "";
        gl->GetProgramInfoLog(id, sizeof log, NULL, log);
        gl->DeleteProgram(id);
        return dynem__fail(r->ctx, DYNEM_ERROR_GL, "renderer: linking %s + %s (%s) failed:\n%s", vs_name, fs_name,
                           defines, log);
    }
    *out = (program){.id = id};
    out->mvp = gl->GetUniformLocation(id, "u_mvp");
    out->sh = gl->GetUniformLocation(id, "u_sh");
    out->base_color = gl->GetUniformLocation(id, "u_base_color");
    out->base_texture = gl->GetUniformLocation(id, "u_base_texture");
    out->inv_correction = gl->GetUniformLocation(id, "u_inv_correction");
    out->inv_offset = gl->GetUniformLocation(id, "u_inv_offset");
    out->shadow = gl->GetUniformLocation(id, "u_shadow");
    out->image = gl->GetUniformLocation(id, "u_image");
    out->color = gl->GetUniformLocation(id, "u_color");
    return DYNEM_OK;
}

static dynem_status variant(dynem_renderer* r, bool plane, int bands, bool textured, const program** out)
{
    program* p = plane ? &r->plane[bands] : &r->object[bands][textured];
    if (!p->id) {
        char defines[96];
        snprintf(defines, sizeof defines, "#define DYNEM_NVEC %d\n#define DYNEM_TEXTURED %d\n", nvec_for_bands(bands),
                 textured ? 1 : 0);
        dynem_status s = plane ? build_program(r, "plane.vert.glsl", "plane.frag.glsl", defines, p)
                               : build_program(r, "object.vert.glsl", "object.frag.glsl", defines, p);
        if (s != DYNEM_OK) return s;
        dynem__logf(r->ctx, DYNEM_LOG_DEBUG, "renderer: compiled %s variant for %d bands%s", plane ? "plane" : "object",
                    bands, textured ? ", textured" : "");
    }
    *out = p;
    return DYNEM_OK;
}

/* ---------------------------------------------------------------------------------
 * Renderer lifetime. */

static dynem_status load_gl(dynem_context* ctx, const dynem_renderer_desc* desc, gl_api* gl)
{
#define GL_LOAD(type, name)                                                               \
    gl->name = (type)desc->get_proc_address("gl" #name, desc->loader_user_data);          \
    if (!gl->name) return dynem__fail(ctx, DYNEM_ERROR_GL, "renderer: GL entry point gl%s not found", #name);
    GL_FUNCS(GL_LOAD)
#undef GL_LOAD
    return DYNEM_OK;
}

static dynem_status check_version(dynem_renderer* r)
{
    const char* version = (const char*)r->gl.GetString(GL_VERSION);
    if (!version)
        return dynem__fail(r->ctx, DYNEM_ERROR_GL, "renderer: no current GL context (glGetString(GL_VERSION) is NULL)");
    const char* renderer = (const char*)r->gl.GetString(GL_RENDERER);
    snprintf(r->info, sizeof r->info, "%s | %s", renderer ? renderer : "?", version);
    int major = 0, minor = 0;
    if (!strncmp(version, "OpenGL ES", 9)) {
        const char* p = version + 9;
        while (*p && (*p < '0' || *p > '9')) ++p;
        sscanf(p, "%d.%d", &major, &minor);
        if (major < 3) return dynem__fail(r->ctx, DYNEM_ERROR_UNSUPPORTED, "renderer: needs OpenGL ES 3.0, got %s", version);
    } else {
        r->desktop = true;
        sscanf(version, "%d.%d", &major, &minor);
        if (major * 10 + minor < 43)
            return dynem__fail(r->ctx, DYNEM_ERROR_UNSUPPORTED,
                               "renderer: desktop GL needs 4.3 (ES 3.0 shaders), got %s", version);
    }
    GLint attribs = 0;
    r->gl.GetIntegerv(GL_MAX_VERTEX_ATTRIBS, &attribs);
    if (attribs < 16)
        return dynem__fail(r->ctx, DYNEM_ERROR_UNSUPPORTED, "renderer: GL_MAX_VERTEX_ATTRIBS %d < 16", attribs);
    return DYNEM_OK;
}

static void release_programs(dynem_renderer* r)
{
    for (int b = 0; b <= DYNEM_RENDER_MAX_MESH_BANDS; ++b)
        for (int t = 0; t < 2; ++t)
            if (r->object[b][t].id) r->gl.DeleteProgram(r->object[b][t].id);
    for (int b = 0; b <= DYNEM_RENDER_MAX_PLANE_BANDS; ++b)
        if (r->plane[b].id) r->gl.DeleteProgram(r->plane[b].id);
    if (r->background.id) r->gl.DeleteProgram(r->background.id);
    if (r->flat.id) r->gl.DeleteProgram(r->flat.id);
    if (r->background_texture) r->gl.DeleteTextures(1, &r->background_texture);
    if (r->empty_vao) r->gl.DeleteVertexArrays(1, &r->empty_vao);
}

dynem_status dynem_renderer_create(dynem_context* ctx, const dynem_renderer_desc* desc, dynem_renderer** out_renderer)
{
    if (!out_renderer) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "renderer_create: out_renderer is NULL");
    *out_renderer = NULL;
    if (!desc) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "renderer_create: desc is NULL");
    dynem_renderer_desc d;
    dynem_status s = dynem__read_desc(ctx, &d, sizeof d, desc, "dynem_renderer_desc");
    if (s != DYNEM_OK) return s;
    desc = &d; /* only the caller's struct_size bytes were read */
    if (!desc->get_proc_address)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "renderer_create: desc->get_proc_address is required");
    dynem_renderer* r = calloc(1, sizeof *r);
    if (!r) return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "renderer_create: out of memory");
    r->ctx = ctx;
    r->shader_source = desc->shader_source;
    r->shader_user_data = desc->shader_user_data;
    if ((s = load_gl(ctx, desc, &r->gl)) != DYNEM_OK || (s = check_version(r)) != DYNEM_OK) {
        free(r);
        return s;
    }
    if (r->desktop) r->polygon_mode = (dynem_pfn_polygon_mode)desc->get_proc_address("glPolygonMode", desc->loader_user_data);
    gl_state saved;
    state_save(r, &saved);
    s = build_program(r, "background.vert.glsl", "background.frag.glsl", "", &r->background);
    if (s == DYNEM_OK) s = build_program(r, "flat.vert.glsl", "flat.frag.glsl", "", &r->flat);
    if (s == DYNEM_OK) {
        r->gl.GenTextures(1, &r->background_texture);
        r->gl.GenVertexArrays(1, &r->empty_vao);
    }
    s = finish_call(r, &saved, s, "renderer_create");
    if (s != DYNEM_OK) {
        release_programs(r);
        free(r);
        return s;
    }
    dynem__logf(ctx, DYNEM_LOG_INFO, "renderer: %s%s", r->info, r->desktop ? " (desktop GL, ES 3.0 shaders)" : "");
    *out_renderer = r;
    return DYNEM_OK;
}

void dynem_renderer_destroy(dynem_renderer* r)
{
    if (!r) return;
    if (context_current(r)) release_programs(r);
    else dynem__logf(r->ctx, DYNEM_LOG_WARN, "renderer_destroy: no current GL context, GL objects leaked");
    free(r);
}

const char* dynem_renderer_gl_info(const dynem_renderer* r) { return r ? r->info : ""; }

/* ---------------------------------------------------------------------------------
 * Meshes. */

static bool all_finite(const float* v, size_t n)
{
    for (size_t i = 0; i < n; ++i)
        if (!isfinite(v[i])) return false;
    return true;
}

static dynem_status check_geometry(dynem_context* ctx, const char* what, uint32_t vertex_count, const float* positions,
                                   uint32_t index_count, const uint32_t* indices)
{
    if (!vertex_count || !positions)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: vertex_count and positions are required", what);
    if (vertex_count > (1u << 26))
        return dynem__fail(ctx, DYNEM_ERROR_OVERFLOW, "%s: %u vertices is too many", what, vertex_count);
    if (!all_finite(positions, (size_t)vertex_count * 3))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: positions contain NaN or Inf", what);
    if (index_count) {
        if (!indices || index_count % 3)
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: index_count %u needs indices, multiple of 3",
                               what, index_count);
        if (index_count > (1u << 28))
            return dynem__fail(ctx, DYNEM_ERROR_OVERFLOW, "%s: %u indices is too many", what, index_count);
        for (uint32_t i = 0; i < index_count; ++i)
            if (indices[i] >= vertex_count)
                return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: index %u = %u out of range (%u vertices)",
                                   what, i, indices[i], vertex_count);
    } else if (vertex_count % 3) {
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: non-indexed vertex_count %u not a multiple of 3",
                           what, vertex_count);
    }
    return DYNEM_OK;
}

/* Packs transfer into nvec vec4s per vertex (zero-padded); NULL src = unshadowed cosine
 * transfer (Â_l/π) Y_lm(n) from the normals. */
static float* pack_transfer(uint32_t n, int bands, int nvec, const float* src, uint32_t stride, const float* normals)
{
    int coeffs = bands * bands;
    float* out = calloc((size_t)n * nvec * 4, sizeof *out);
    if (!out) return NULL;
    static const double a_hat_over_pi[3] = {1.0, 2.0 / 3.0, 0.25};
    for (uint32_t v = 0; v < n; ++v) {
        float* dst = out + (size_t)v * nvec * 4;
        if (src) {
            memcpy(dst, src + (size_t)v * stride, (size_t)coeffs * sizeof *dst);
        } else {
            double dir[3] = {normals[3 * v], normals[3 * v + 1], normals[3 * v + 2]}, y[9];
            if (dynem_sh_eval_basis_d(3, dir, y) != DYNEM_OK) continue; /* zero normal: black */
            for (int l = 0; l < 3; ++l)
                for (int m = -l; m <= l; ++m) dst[l * (l + 1) + m] = (float)(a_hat_over_pi[l] * y[l * (l + 1) + m]);
        }
    }
    return out;
}

/* Triangle order for vertex reuse: sorted along a Morton curve of the centroids, so
 * neighbouring triangles (sharing vertices) are drawn together. Scanned meshes often
 * come in an order that makes software vertex pipelines (llvmpipe's draw module caches
 * shaded vertices per chunk) shade each vertex several times. Returns a malloc'd copy or
 * NULL (allocation failure). */
typedef struct keyed_triangle {
    uint32_t key, triangle;
} keyed_triangle;

static int by_key(const void* a, const void* b)
{
    const keyed_triangle *x = a, *y = b;
    return x->key != y->key ? (x->key > y->key) - (x->key < y->key) : (x->triangle > y->triangle) - (x->triangle < y->triangle);
}

static uint32_t spread_bits(uint32_t v) /* 10 bits -> every third bit */
{
    v &= 0x3ff;
    v = (v | v << 16) & 0x030000ff;
    v = (v | v << 8) & 0x0300f00f;
    v = (v | v << 4) & 0x030c30c3;
    v = (v | v << 2) & 0x09249249;
    return v;
}

/* Vertex-cache misses of an index order: a direct-mapped cache of 256 entries keyed by
 * the index, like the fetch/shade cache of Mesa's draw module (llvmpipe). */
static size_t cache_misses(const uint32_t* indices, uint32_t count)
{
    uint32_t cache[256];
    memset(cache, 0xff, sizeof cache);
    size_t misses = 0;
    for (uint32_t i = 0; i < count; ++i) {
        uint32_t slot = indices[i] & 255;
        if (cache[slot] != indices[i]) cache[slot] = indices[i], misses++;
    }
    return misses;
}

static uint32_t* locality_order(const float* pos, uint32_t vertex_count, const uint32_t* indices, uint32_t count)
{
    uint32_t tris = count / 3;
    keyed_triangle* keys = malloc(sizeof *keys * (tris ? tris : 1));
    uint32_t* out = malloc(sizeof *out * (count ? count : 1));
    if (!keys || !out) {
        free(keys), free(out);
        return NULL;
    }
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (uint32_t v = 0; v < vertex_count; ++v)
        for (int k = 0; k < 3; ++k) lo[k] = fminf(lo[k], pos[3 * v + k]), hi[k] = fmaxf(hi[k], pos[3 * v + k]);
    for (uint32_t t = 0; t < tris; ++t) {
        uint32_t code = 0;
        for (int k = 0; k < 3; ++k) {
            float c = (pos[3 * indices[3 * t] + k] + pos[3 * indices[3 * t + 1] + k] + pos[3 * indices[3 * t + 2] + k]) / 3;
            float u = hi[k] > lo[k] ? (c - lo[k]) / (hi[k] - lo[k]) : 0;
            code |= spread_bits((uint32_t)fminf(1023, fmaxf(0, u * 1023))) << k;
        }
        keys[t] = (keyed_triangle){code, t};
    }
    qsort(keys, tris, sizeof *keys, by_key);
    for (uint32_t t = 0; t < tris; ++t) memcpy(out + 3 * t, indices + 3 * keys[t].triangle, 3 * sizeof *out);
    free(keys);
    return out;
}

/* Renumbers vertices in first-use order of `indices` (unreferenced ones last): out_idx
 * gets the new indices, perm[new] = old. */
static void renumber(const uint32_t* indices, uint32_t count, uint32_t n, uint32_t* remap, uint32_t* out_idx,
                     uint32_t* perm)
{
    memset(remap, 0xff, sizeof *remap * n);
    uint32_t next = 0;
    for (uint32_t i = 0; i < count; ++i) {
        uint32_t v = indices[i];
        if (remap[v] == UINT32_MAX) remap[v] = next, perm[next++] = v;
        out_idx[i] = remap[v];
    }
    for (uint32_t v = 0; v < n; ++v)
        if (remap[v] == UINT32_MAX) perm[next++] = v;
}

typedef struct upload_arrays {
    uint32_t* indices;
    float *positions, *texcoords, *transfer;
} upload_arrays;

static void upload_arrays_free(upload_arrays* a)
{
    free(a->indices), free(a->positions), free(a->texcoords), free(a->transfer);
    memset(a, 0, sizeof *a);
}

/* The upload order: triangles as given or along the Morton curve, whichever misses the
 * vertex cache less after vertices are renumbered by first use (meshes generated in strips
 * are often best as they are). false (nothing allocated) on allocation failure: the caller
 * uploads the arrays unchanged. */
static bool reorder_for_cache(const dynem_render_mesh_desc* d, const float* packed, int nvec, upload_arrays* out)
{
    uint32_t n = d->vertex_count, count = d->index_count;
    memset(out, 0, sizeof *out);
    uint32_t* morton = locality_order(d->positions, n, d->indices, count);
    uint32_t *remap = malloc(sizeof *remap * n), *perm = malloc(sizeof *perm * n), *perm2 = malloc(sizeof *perm2 * n);
    uint32_t* idx2 = malloc(sizeof *idx2 * count);
    out->indices = malloc(sizeof *out->indices * count);
    out->positions = malloc(sizeof(float) * 3 * n);
    out->texcoords = d->texcoords ? malloc(sizeof(float) * 2 * n) : NULL;
    out->transfer = malloc(sizeof(float) * 4 * nvec * (size_t)n);
    bool ok = morton && remap && perm && perm2 && idx2 && out->indices && out->positions && out->transfer &&
              (!d->texcoords || out->texcoords);
    if (ok) {
        renumber(d->indices, count, n, remap, out->indices, perm);
        renumber(morton, count, n, remap, idx2, perm2);
        if (cache_misses(idx2, count) < cache_misses(out->indices, count)) {
            memcpy(out->indices, idx2, sizeof *idx2 * count);
            memcpy(perm, perm2, sizeof *perm * n);
        }
        for (uint32_t v = 0; v < n; ++v) {
            uint32_t o = perm[v];
            memcpy(out->positions + 3 * (size_t)v, d->positions + 3 * (size_t)o, 3 * sizeof(float));
            if (d->texcoords) memcpy(out->texcoords + 2 * (size_t)v, d->texcoords + 2 * (size_t)o, 2 * sizeof(float));
            memcpy(out->transfer + (size_t)v * 4 * nvec, packed + (size_t)o * 4 * nvec, sizeof(float) * 4 * nvec);
        }
    } else {
        upload_arrays_free(out);
    }
    free(morton), free(remap), free(perm), free(perm2), free(idx2);
    return ok;
}

static GLuint upload_indices(const gl_api* gl, uint32_t count, const uint32_t* indices)
{
    if (!count) return 0;
    GLuint ibo = 0;
    gl->GenBuffers(1, &ibo);
    gl->BindBuffer(GL_ELEMENT_ARRAY_BUFFER, ibo); /* recorded in the bound (own) VAO */
    gl->BufferData(GL_ELEMENT_ARRAY_BUFFER, (GLsizeiptr)count * 4, indices, GL_STATIC_DRAW);
    return ibo;
}

static void upload_base_texture(const gl_api* gl, dynem_render_mesh* m, const dynem_render_mesh_desc* d)
{
    gl->ActiveTexture(GL_TEXTURE0);
    gl->GenTextures(1, &m->texture);
    gl->BindTexture(GL_TEXTURE_2D, m->texture);
    set_unpack_state(gl);
    gl->TexImage2D(GL_TEXTURE_2D, 0, GL_SRGB8_ALPHA8, (GLsizei)d->base_color_width, (GLsizei)d->base_color_height, 0,
                   GL_RGBA, GL_UNSIGNED_BYTE, d->base_color_rgba8);
    gl->GenerateMipmap(GL_TEXTURE_2D);
    gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_LINEAR);
    gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_REPEAT);
    gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_REPEAT);
}

static dynem_status check_mesh_desc(dynem_renderer* r, const dynem_render_mesh_desc* d, int* bands, uint32_t* stride)
{
    dynem_context* ctx = r->ctx;
    dynem_status s;
    if ((s = check_geometry(ctx, "render_mesh_create", d->vertex_count, d->positions, d->index_count, d->indices)))
        return s;
    size_t n = d->vertex_count;
    if (d->transfer) {
        if (d->transfer_bands < 1 || d->transfer_bands > DYNEM_RENDER_MAX_MESH_BANDS)
            return dynem__fail(ctx, DYNEM_ERROR_UNSUPPORTED, "render_mesh_create: transfer_bands %d not in 1..%d",
                               d->transfer_bands, DYNEM_RENDER_MAX_MESH_BANDS);
        *bands = d->transfer_bands;
        *stride = d->transfer_stride ? d->transfer_stride : (uint32_t)(*bands * *bands);
        if (*stride < (uint32_t)(*bands * *bands))
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: transfer_stride %u < bands² %d",
                               *stride, *bands * *bands);
        if (!all_finite(d->transfer, n * *stride))
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: transfer contains NaN or Inf");
    } else if (d->cosine_fallback) {
        if (!d->normals)
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT,
                               "render_mesh_create: cosine_fallback needs normals (the mesh has no transfer)");
        if (!all_finite(d->normals, n * 3))
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: normals contain NaN or Inf");
        *bands = 3;
        *stride = 0;
    } else {
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT,
                           "render_mesh_create: the mesh has no SH transfer (bake it with `dynem bake`, or set "
                           "cosine_fallback for plain unshadowed shading)");
    }
    if (d->texcoords && !all_finite(d->texcoords, n * 2))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: texcoords contain NaN or Inf");
    if (d->base_color_rgba8) {
        if (!d->texcoords)
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: base colour texture needs texcoords");
        if (!d->base_color_width || !d->base_color_height || d->base_color_width > 16384 || d->base_color_height > 16384)
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: base colour texture size %ux%u",
                               d->base_color_width, d->base_color_height);
    }
    if (!all_finite(d->base_color_factor, 4))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: base_color_factor not finite");
    return DYNEM_OK;
}

dynem_status dynem_render_mesh_create(dynem_renderer* r, const dynem_render_mesh_desc* desc, dynem_render_mesh** out_mesh)
{
    if (!out_mesh) return dynem__fail(r ? r->ctx : NULL, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: out_mesh is NULL");
    *out_mesh = NULL;
    if (!r || !desc) return dynem__fail(r ? r->ctx : NULL, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: NULL renderer or desc");
    dynem_render_mesh_desc local;
    dynem_status s = dynem__read_desc(r->ctx, &local, sizeof local, desc, "dynem_render_mesh_desc");
    if (s != DYNEM_OK) return s;
    const dynem_render_mesh_desc* d = &local; /* only the caller's struct_size bytes were read */
    int bands = 0;
    uint32_t stride = 0;
    if ((s = check_mesh_desc(r, d, &bands, &stride)) != DYNEM_OK) return s;
    if (!context_current(r)) return dynem__fail(r->ctx, DYNEM_ERROR_GL, "render_mesh_create: no current GL context");

    uint32_t n = d->vertex_count;
    int nvec = nvec_for_bands(bands);
    dynem_render_mesh* m = calloc(1, sizeof *m);
    float* packed = pack_transfer(n, bands, nvec, d->transfer, stride, d->normals);
    if (!m || !packed) {
        free(m);
        free(packed);
        return dynem__fail(r->ctx, DYNEM_ERROR_OUT_OF_MEMORY, "render_mesh_create: out of memory (%u vertices)", n);
    }
    *m = (dynem_render_mesh){.renderer = r, .vertex_count = n, .index_count = d->index_count, .bands = bands,
                             .nvec = nvec, .has_texcoords = d->texcoords != NULL};
    for (int k = 0; k < 3; ++k) m->bounds_min[k] = INFINITY, m->bounds_max[k] = -INFINITY;
    for (uint32_t v = 0; v < n; ++v)
        for (int k = 0; k < 3; ++k) {
            m->bounds_min[k] = fminf(m->bounds_min[k], d->positions[3 * v + k]);
            m->bounds_max[k] = fmaxf(m->bounds_max[k], d->positions[3 * v + k]);
        }
    bool factor_zero = !d->base_color_factor[0] && !d->base_color_factor[1] && !d->base_color_factor[2] &&
                       !d->base_color_factor[3];
    for (int i = 0; i < 4; ++i) m->base_color[i] = factor_zero ? 1.0f : d->base_color_factor[i];

    upload_arrays reordered = {0};
    bool use_reordered = d->index_count && reorder_for_cache(d, packed, nvec, &reordered);
    const float* positions = use_reordered ? reordered.positions : d->positions;
    const float* texcoords = use_reordered ? reordered.texcoords : d->texcoords;
    const float* transfer = use_reordered ? reordered.transfer : packed;
    const uint32_t* indices = use_reordered ? reordered.indices : d->indices;

    const gl_api* gl = &r->gl;
    gl_state saved;
    state_save(r, &saved);
    size_t pos_bytes = (size_t)n * 12, uv_bytes = d->texcoords ? (size_t)n * 8 : 0, t_bytes = (size_t)n * nvec * 16;
    gl->GenVertexArrays(1, &m->vao);
    gl->BindVertexArray(m->vao);
    gl->GenBuffers(1, &m->vbo);
    gl->BindBuffer(GL_ARRAY_BUFFER, m->vbo);
    gl->BufferData(GL_ARRAY_BUFFER, (GLsizeiptr)(pos_bytes + uv_bytes + t_bytes), NULL, GL_STATIC_DRAW);
    gl->BufferSubData(GL_ARRAY_BUFFER, 0, (GLsizeiptr)pos_bytes, positions);
    if (uv_bytes) gl->BufferSubData(GL_ARRAY_BUFFER, (GLintptr)pos_bytes, (GLsizeiptr)uv_bytes, texcoords);
    gl->BufferSubData(GL_ARRAY_BUFFER, (GLintptr)(pos_bytes + uv_bytes), (GLsizeiptr)t_bytes, transfer);
    gl->VertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 12, (const void*)0);
    gl->EnableVertexAttribArray(0);
    if (uv_bytes) {
        gl->VertexAttribPointer(1, 2, GL_FLOAT, GL_FALSE, 8, (const void*)pos_bytes);
        gl->EnableVertexAttribArray(1);
    }
    for (int k = 0; k < nvec; ++k)
        gl->VertexAttribPointer((GLuint)(TRANSFER_LOCATION + k), 4, GL_FLOAT, GL_FALSE, nvec * 16,
                                (const void*)(pos_bytes + uv_bytes + (size_t)k * 16));
    m->ibo = upload_indices(gl, d->index_count, indices);
    gl->BindVertexArray(0);
    if (d->base_color_rgba8) upload_base_texture(gl, m, d);
    upload_arrays_free(&reordered);
    free(packed);
    s = finish_call(r, &saved, DYNEM_OK, "render_mesh_create");
    if (s != DYNEM_OK) {
        dynem_render_mesh_destroy(m);
        return s;
    }
    *out_mesh = m;
    return DYNEM_OK;
}

void dynem_render_mesh_destroy(dynem_render_mesh* m)
{
    if (!m) return;
    const gl_api* gl = &m->renderer->gl;
    if (context_current(m->renderer)) {
        gl->DeleteVertexArrays(1, &m->vao);
        gl->DeleteBuffers(1, &m->vbo);
        if (m->ibo) gl->DeleteBuffers(1, &m->ibo);
        if (m->texture) gl->DeleteTextures(1, &m->texture);
    }
    free(m);
}

int dynem_render_mesh_bands(const dynem_render_mesh* m) { return m ? m->bands : 0; }

void dynem__render_mesh_extent(const dynem_render_mesh* m, float lo[3], float hi[3], uint32_t* vertex_count)
{
    memcpy(lo, m->bounds_min, sizeof m->bounds_min);
    memcpy(hi, m->bounds_max, sizeof m->bounds_max);
    *vertex_count = m->vertex_count;
}

dynem_renderer* dynem__render_mesh_renderer(const dynem_render_mesh* m) { return m->renderer; }
dynem_renderer* dynem__render_plane_renderer(const dynem_render_plane* p) { return p->renderer; }
dynem_context* dynem__renderer_context(const dynem_renderer* r) { return r->ctx; }

/* Border fade per vertex: smoothstep of the distance to the footprint's bounding
 * rectangle (the two widest axes of the bounds), over `fraction` of its half-size. */
static void plane_fade(const float* pos, uint32_t n, float fraction, float* out)
{
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (uint32_t v = 0; v < n; ++v)
        for (int k = 0; k < 3; ++k) lo[k] = fminf(lo[k], pos[3 * v + k]), hi[k] = fmaxf(hi[k], pos[3 * v + k]);
    int thin = 0;
    for (int k = 1; k < 3; ++k)
        if (hi[k] - lo[k] < hi[thin] - lo[thin]) thin = k;
    int a = (thin + 1) % 3, b = (thin + 2) % 3;
    float half = 0.5f * fminf(hi[a] - lo[a], hi[b] - lo[b]), width = fraction * half;
    for (uint32_t v = 0; v < n; ++v) {
        if (!(fraction > 0) || !(width > 0)) {
            out[v] = 1;
            continue;
        }
        const float* p = pos + 3 * v;
        float d = fminf(fminf(p[a] - lo[a], hi[a] - p[a]), fminf(p[b] - lo[b], hi[b] - p[b]));
        float t = fminf(1, fmaxf(0, d / width));
        out[v] = t * t * (3 - 2 * t);
    }
}

dynem_status dynem_render_plane_create(dynem_renderer* r, const dynem_render_plane_desc* desc,
                                       dynem_render_plane** out_plane)
{
    dynem_context* ctx = r ? r->ctx : NULL;
    if (!out_plane) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_plane_create: out_plane is NULL");
    *out_plane = NULL;
    if (!r || !desc) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_plane_create: NULL renderer or desc");
    dynem_render_plane_desc local;
    dynem_status s = dynem__read_desc(ctx, &local, sizeof local, desc, "dynem_render_plane_desc");
    if (s != DYNEM_OK) return s;
    const dynem_render_plane_desc* d = &local; /* only the caller's struct_size bytes were read */
    if ((s = check_geometry(ctx, "render_plane_create", d->vertex_count, d->positions, d->index_count, d->indices)))
        return s;
    int bands = d->transfer_bands;
    if (bands < 1 || bands > DYNEM_RENDER_MAX_PLANE_BANDS)
        return dynem__fail(ctx, DYNEM_ERROR_UNSUPPORTED, "render_plane_create: transfer_bands %d not in 1..%d", bands,
                           DYNEM_RENDER_MAX_PLANE_BANDS);
    uint32_t stride = d->transfer_stride ? d->transfer_stride : (uint32_t)(bands * bands);
    size_t n = d->vertex_count;
    if (!d->transfer_with || !d->transfer_without)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT,
                           "render_plane_create: transfer_with and transfer_without are required");
    if (stride < (uint32_t)(bands * bands))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_plane_create: transfer_stride %u < bands²", stride);
    if (!all_finite(d->transfer_with, n * stride) || !all_finite(d->transfer_without, n * stride))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_plane_create: transfer contains NaN or Inf");
    if (!isfinite(d->edge_fade) || d->edge_fade > 1)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_plane_create: edge_fade %g not <= 1", d->edge_fade);
    if (!context_current(r)) return dynem__fail(ctx, DYNEM_ERROR_GL, "render_plane_create: no current GL context");

    int nvec = nvec_for_bands(bands);
    dynem_render_plane* p = calloc(1, sizeof *p);
    float* with = pack_transfer((uint32_t)n, bands, nvec, d->transfer_with, stride, NULL);
    float* without = pack_transfer((uint32_t)n, bands, nvec, d->transfer_without, stride, NULL);
    float* fade = malloc(n * sizeof *fade);
    if (!p || !with || !without || !fade) {
        free(p), free(with), free(without), free(fade);
        return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "render_plane_create: out of memory");
    }
    *p = (dynem_render_plane){.renderer = r, .vertex_count = (uint32_t)n, .index_count = d->index_count,
                              .bands = bands, .nvec = nvec};
    const gl_api* gl = &r->gl;
    gl_state saved;
    state_save(r, &saved);
    plane_fade(d->positions, (uint32_t)n, d->edge_fade ? d->edge_fade : 0.25f, fade);
    size_t pos_bytes = n * 12, t_bytes = n * nvec * 16, fade_bytes = n * 4;
    gl->GenVertexArrays(1, &p->vao);
    gl->BindVertexArray(p->vao);
    gl->GenBuffers(1, &p->vbo);
    gl->BindBuffer(GL_ARRAY_BUFFER, p->vbo);
    gl->BufferData(GL_ARRAY_BUFFER, (GLsizeiptr)(pos_bytes + 2 * t_bytes + fade_bytes), NULL, GL_STATIC_DRAW);
    gl->BufferSubData(GL_ARRAY_BUFFER, 0, (GLsizeiptr)pos_bytes, d->positions);
    gl->BufferSubData(GL_ARRAY_BUFFER, (GLintptr)pos_bytes, (GLsizeiptr)t_bytes, with);
    gl->BufferSubData(GL_ARRAY_BUFFER, (GLintptr)(pos_bytes + t_bytes), (GLsizeiptr)t_bytes, without);
    gl->BufferSubData(GL_ARRAY_BUFFER, (GLintptr)(pos_bytes + 2 * t_bytes), (GLsizeiptr)fade_bytes, fade);
    gl->VertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 12, (const void*)0);
    gl->EnableVertexAttribArray(0);
    gl->VertexAttribPointer(PLANE_FADE_LOCATION, 1, GL_FLOAT, GL_FALSE, 4, (const void*)(pos_bytes + 2 * t_bytes));
    gl->EnableVertexAttribArray(PLANE_FADE_LOCATION);
    for (int k = 0; k < nvec; ++k) {
        gl->VertexAttribPointer((GLuint)(1 + k), 4, GL_FLOAT, GL_FALSE, nvec * 16,
                                (const void*)(pos_bytes + (size_t)k * 16));
        gl->VertexAttribPointer((GLuint)(PLANE_WITHOUT_LOCATION + k), 4, GL_FLOAT, GL_FALSE, nvec * 16,
                                (const void*)(pos_bytes + t_bytes + (size_t)k * 16));
    }
    p->ibo = upload_indices(gl, d->index_count, d->indices);
    gl->BindVertexArray(0);
    free(with);
    free(without);
    free(fade);
    s = finish_call(r, &saved, DYNEM_OK, "render_plane_create");
    if (s != DYNEM_OK) {
        dynem_render_plane_destroy(p);
        return s;
    }
    *out_plane = p;
    return DYNEM_OK;
}

void dynem_render_plane_destroy(dynem_render_plane* p)
{
    if (!p) return;
    if (context_current(p->renderer)) {
        p->renderer->gl.DeleteVertexArrays(1, &p->vao);
        p->renderer->gl.DeleteBuffers(1, &p->vbo);
        if (p->ibo) p->renderer->gl.DeleteBuffers(1, &p->ibo);
    }
    free(p);
}

/* ---------------------------------------------------------------------------------
 * Camera and lighting maths (double, then float for the GPU). */

dynem_status dynem_render_projection(const dynem_render_camera* c, float out[16])
{
    if (!c || !out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "render_projection: NULL argument");
    double n = c->near_plane ? c->near_plane : 0.05, f = c->far_plane ? c->far_plane : 100.0;
    double w = c->width, h = c->height;
    if (!(c->fx > 0) || !(c->fy > 0) || !isfinite(c->fx) || !isfinite(c->fy) || !isfinite(c->cx) || !isfinite(c->cy))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "camera: fx, fy must be positive and finite, cx, cy finite");
    if (!c->width || !c->height)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "camera: zero-size image %ux%u", c->width, c->height);
    if (!(n > 0) || !(f > n) || !isfinite(f))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "camera: need 0 < near < far, got %g, %g", n, f);
    memset(out, 0, 16 * sizeof *out);
    out[0] = (float)(2.0 * c->fx / w);
    out[8] = (float)(2.0 * (c->cx + 0.5) / w - 1.0);
    out[5] = (float)(-2.0 * c->fy / h);
    out[9] = (float)(1.0 - 2.0 * (c->cy + 0.5) / h);
    out[10] = (float)((f + n) / (f - n));
    out[14] = (float)(-2.0 * f * n / (f - n));
    out[11] = 1.0f;
    return DYNEM_OK;
}

static bool is_zero(const float* v, int n)
{
    for (int i = 0; i < n; ++i)
        if (v[i] != 0.0f) return false;
    return true;
}

static void identity4(double m[16])
{
    memset(m, 0, 16 * sizeof *m);
    m[0] = m[5] = m[10] = m[15] = 1.0;
}

static void load4(const float* src, double m[16])
{
    if (is_zero(src, 16)) identity4(m);
    else
        for (int i = 0; i < 16; ++i) m[i] = src[i];
}

static void mul4(const double a[16], const double b[16], double out[16])
{
    double t[16];
    for (int c = 0; c < 4; ++c)
        for (int r = 0; r < 4; ++r) {
            double s = 0;
            for (int k = 0; k < 4; ++k) s += a[k * 4 + r] * b[c * 4 + k];
            t[c * 4 + r] = s;
        }
    memcpy(out, t, sizeof t);
}

/* Inverse of a rigid pose [R | t]: [Rᵀ | −Rᵀt] (the rotation is re-orthonormalised). */
static dynem_status invert_pose(const float pose[16], double out[16])
{
    double p[16], rot[9];
    load4(pose, p);
    float pf[16];
    for (int i = 0; i < 16; ++i) pf[i] = (float)p[i];
    if (dynem__model_rotation(pf, rot) != DYNEM_OK) return DYNEM_ERROR_INVALID_ARGUMENT;
    identity4(out);
    for (int c = 0; c < 3; ++c)
        for (int r = 0; r < 3; ++r) out[c * 4 + r] = rot[r * 3 + c];
    for (int r = 0; r < 3; ++r) out[12 + r] = -(rot[r * 3 + 0] * p[12] + rot[r * 3 + 1] * p[13] + rot[r * 3 + 2] * p[14]);
    return DYNEM_OK;
}

dynem_status dynem__model_rotation(const float model[16], double rot[9])
{
    double m[16];
    load4(model, m);
    for (int i = 0; i < 16; ++i)
        if (!isfinite(m[i])) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "matrix contains NaN or Inf");
    double c[3][3];
    for (int j = 0; j < 3; ++j)
        for (int i = 0; i < 3; ++i) c[j][i] = m[j * 4 + i];
    for (int j = 0; j < 3; ++j) {
        for (int k = 0; k < j; ++k) {
            double d = c[j][0] * c[k][0] + c[j][1] * c[k][1] + c[j][2] * c[k][2];
            for (int i = 0; i < 3; ++i) c[j][i] -= d * c[k][i];
        }
        double len = sqrt(c[j][0] * c[j][0] + c[j][1] * c[j][1] + c[j][2] * c[j][2]);
        if (!(len > 1e-12)) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "matrix has a degenerate rotation");
        for (int i = 0; i < 3; ++i) c[j][i] /= len;
    }
    double det = c[0][0] * (c[1][1] * c[2][2] - c[1][2] * c[2][1]) - c[1][0] * (c[0][1] * c[2][2] - c[0][2] * c[2][1]) +
                 c[2][0] * (c[0][1] * c[1][2] - c[0][2] * c[1][1]);
    if (det < 0) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "matrix is a mirror (det < 0)");
    for (int j = 0; j < 3; ++j)
        for (int i = 0; i < 3; ++i) rot[j * 3 + i] = c[j][i];
    return DYNEM_OK;
}

/* Lighting in the object's frame, L_obj(d) = L_world(rot · d) with rot the model's
 * rotation (column-major double): the world SH rotated by rotᵀ (dynem_sh_rotate). */
dynem_status dynem__sh_rotate_lighting(int bands, const float* in, const double rot[9], float* out)
{
    if (!in || !rot || !out)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "sh_rotate_lighting: NULL argument");
    float world_to_object[9];
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) world_to_object[c * 3 + r] = (float)rot[r * 3 + c];
    return dynem_sh_rotate(bands, world_to_object, (const float(*)[3])in, (float(*)[3])out);
}

/* Inverse of the affine correction: live = Minv · ref + offset, offset = −Minv b. */
static dynem_status inverse_correction(dynem_context* ctx, const float corr[12], float minv[9], float offset[3])
{
    double m[9], b[3] = {0, 0, 0};
    if (is_zero(corr, 12)) {
        for (int i = 0; i < 9; ++i) m[i] = (i % 4 == 0);
    } else {
        if (!all_finite(corr, 12)) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: correction not finite");
        for (int i = 0; i < 9; ++i) m[i] = corr[i];
        for (int i = 0; i < 3; ++i) b[i] = corr[9 + i];
    }
#define M(r, c) m[(c) * 3 + (r)]
    double cof[9] = {
        M(1, 1) * M(2, 2) - M(1, 2) * M(2, 1), M(1, 2) * M(2, 0) - M(1, 0) * M(2, 2), M(1, 0) * M(2, 1) - M(1, 1) * M(2, 0),
        M(0, 2) * M(2, 1) - M(0, 1) * M(2, 2), M(0, 0) * M(2, 2) - M(0, 2) * M(2, 0), M(0, 1) * M(2, 0) - M(0, 0) * M(2, 1),
        M(0, 1) * M(1, 2) - M(0, 2) * M(1, 1), M(0, 2) * M(1, 0) - M(0, 0) * M(1, 2), M(0, 0) * M(1, 1) - M(0, 1) * M(1, 0)};
    double det = M(0, 0) * cof[0] + M(0, 1) * cof[1] + M(0, 2) * cof[2];
#undef M
    double scale = 0;
    for (int i = 0; i < 9; ++i) scale = fmax(scale, fabs(m[i]));
    if (!(fabs(det) > 1e-9 * scale * scale * scale))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: correction matrix is singular (det %g)", det);
    /* cof[r*3+c] is the cofactor C_rc; inverse(r, c) = C_cr / det. Column-major out. */
    double inv[9];
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) inv[c * 3 + r] = cof[c * 3 + r] / det;
    for (int i = 0; i < 9; ++i) minv[i] = (float)inv[i];
    for (int r = 0; r < 3; ++r) offset[r] = (float)-(inv[r] * b[0] + inv[3 + r] * b[1] + inv[6 + r] * b[2]);
    return DYNEM_OK;
}

dynem_status dynem_render_correction_from_affine(const float m[16], float out[12])
{
    if (!m || !out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "render_correction_from_affine: NULL argument");
    if (!all_finite(m, 16)) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "render_correction_from_affine: not finite");
    if (fabsf(m[3]) > 1e-6f || fabsf(m[7]) > 1e-6f || fabsf(m[11]) > 1e-6f || fabsf(m[15] - 1) > 1e-6f)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT,
                           "render_correction_from_affine: bottom row (%g, %g, %g, %g) is not (0, 0, 0, 1)", m[3], m[7],
                           m[11], m[15]);
    for (int c = 0; c < 4; ++c)
        for (int r = 0; r < 3; ++r) out[c * 3 + r] = m[c * 4 + r];
    return DYNEM_OK;
}

static float srgb_encode1(float c)
{
    c = c < 0 ? 0 : c > 1 ? 1 : c;
    return c <= 0.0031308f ? 12.92f * c : 1.055f * powf(c, 1.0f / 2.4f) - 0.055f;
}

/* ---------------------------------------------------------------------------------
 * Frames. */

typedef struct frame_setup {
    float mvp[16];
    float sh_object[DYNEM_SH_MAX_COEFFS * 3];
    float inv_correction[9], inv_offset[3];
    int32_t viewport[4];
    int object_bands, plane_bands;
} frame_setup;

static dynem_status prepare_frame(dynem_renderer* r, const dynem_render_frame_desc* d, bool need_lighting,
                                  frame_setup* f)
{
    dynem_context* ctx = r->ctx;
    dynem_status s;
    float proj[16];
    char why[256];
    if (dynem_render_projection(&d->camera, proj) != DYNEM_OK) {
        snprintf(why, sizeof why, "%s", dynem_last_error()); /* the message buffer is reused */
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: %s", why);
    }
    memcpy(f->viewport, d->viewport, sizeof f->viewport);
    if (!f->viewport[0] && !f->viewport[1] && !f->viewport[2] && !f->viewport[3]) {
        f->viewport[2] = (int32_t)d->camera.width;
        f->viewport[3] = (int32_t)d->camera.height;
    }
    if (f->viewport[2] <= 0 || f->viewport[3] <= 0)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: zero-size viewport %dx%d", f->viewport[2],
                           f->viewport[3]);
    if (d->background_rgba8 && (!d->background_width || !d->background_height || d->background_width > 16384 ||
                                d->background_height > 16384))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: background size %ux%u",
                           d->background_width, d->background_height);
    if (!all_finite(d->model, 16) || !all_finite(d->camera.pose, 16))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: model or pose not finite");
    double view[16], model[16], rot[9], mvp[16], pd[16];
    if (invert_pose(d->camera.pose, view) != DYNEM_OK) {
        snprintf(why, sizeof why, "%s", dynem_last_error());
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: camera pose: %s", why);
    }
    load4(d->model, model);
    if (dynem__model_rotation(d->model, rot) != DYNEM_OK) {
        snprintf(why, sizeof why, "%s", dynem_last_error());
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: model matrix: %s", why);
    }
    for (int i = 0; i < 16; ++i) pd[i] = proj[i];
    mul4(view, model, mvp);
    mul4(pd, mvp, mvp);
    for (int i = 0; i < 16; ++i) f->mvp[i] = (float)mvp[i];
    f->object_bands = f->plane_bands = 0;
    if (!need_lighting) return DYNEM_OK;
    if ((d->mesh && d->mesh->renderer != r) || (d->plane && d->plane->renderer != r))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: mesh or plane made by another renderer");
    if (!d->mesh && !d->plane) return DYNEM_OK;
    if (d->sh_bands < 1 || d->sh_bands > DYNEM_SH_MAX_BANDS || !d->sh)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: sh_bands %d not in 1..%d or sh NULL",
                           d->sh_bands, DYNEM_SH_MAX_BANDS);
    if (d->shade_bands < 0) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: shade_bands < 0");
    if (!all_finite(d->sh, (size_t)d->sh_bands * d->sh_bands * 3))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: sh contains NaN or Inf");
    if ((s = inverse_correction(ctx, d->correction, f->inv_correction, f->inv_offset)) != DYNEM_OK) return s;
    if (!all_finite(d->shadow_color, 3) || !isfinite(d->shadow_opacity))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: shadow colour or opacity not finite");
    int limit = d->shade_bands ? d->shade_bands : DYNEM_SH_MAX_BANDS;
    if (limit > d->sh_bands) limit = d->sh_bands;
    if (d->mesh) f->object_bands = d->mesh->bands < limit ? d->mesh->bands : limit;
    if (d->plane) f->plane_bands = d->plane->bands < limit ? d->plane->bands : limit;
    int bands = f->object_bands > f->plane_bands ? f->object_bands : f->plane_bands;
    memset(f->sh_object, 0, sizeof f->sh_object);
    return dynem__sh_rotate_lighting(bands, d->sh, rot, f->sh_object);
}

static void draw_background(dynem_renderer* r, const dynem_render_frame_desc* d)
{
    const gl_api* gl = &r->gl;
    gl->ActiveTexture(GL_TEXTURE0);
    gl->BindTexture(GL_TEXTURE_2D, r->background_texture);
    gl->BindSampler(0, 0);
    set_unpack_state(gl);
    if (d->background_width != r->background_width || d->background_height != r->background_height) {
        gl->TexImage2D(GL_TEXTURE_2D, 0, GL_RGBA8, (GLsizei)d->background_width, (GLsizei)d->background_height, 0,
                       GL_RGBA, GL_UNSIGNED_BYTE, d->background_rgba8);
        r->background_width = d->background_width;
        r->background_height = d->background_height;
        gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
        gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
        gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
        gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
    } else {
        gl->TexSubImage2D(GL_TEXTURE_2D, 0, 0, 0, (GLsizei)d->background_width, (GLsizei)d->background_height, GL_RGBA,
                          GL_UNSIGNED_BYTE, d->background_rgba8);
    }
    gl->Disable(GL_DEPTH_TEST);
    gl->Disable(GL_BLEND);
    gl->DepthMask(GL_FALSE);
    gl->UseProgram(r->background.id);
    gl->Uniform1i(r->background.image, 0);
    gl->BindVertexArray(r->empty_vao);
    gl->DrawArrays(GL_TRIANGLES, 0, 3);
}

static void draw_indexed_or_not(const gl_api* gl, uint32_t index_count, uint32_t vertex_count)
{
    if (index_count) gl->DrawElements(GL_TRIANGLES, (GLsizei)index_count, GL_UNSIGNED_INT, (const void*)0);
    else gl->DrawArrays(GL_TRIANGLES, 0, (GLsizei)vertex_count);
}

static void draw_plane(dynem_renderer* r, const dynem_render_frame_desc* d, const frame_setup* f, const program* p)
{
    const gl_api* gl = &r->gl;
    const dynem_render_plane* plane = d->plane;
    int nvec = nvec_for_bands(f->plane_bands);
    float color[4] = {0.05f, 0.05f, 0.05f, d->shadow_opacity ? d->shadow_opacity : 1.0f};
    if (!is_zero(d->shadow_color, 3))
        for (int i = 0; i < 3; ++i) color[i] = d->shadow_color[i];
    for (int i = 0; i < 3; ++i) color[i] = srgb_encode1(color[i]);
    gl->Enable(GL_DEPTH_TEST);
    gl->DepthFunc(GL_LEQUAL);
    gl->DepthMask(GL_FALSE);
    gl->Enable(GL_BLEND);
    gl->BlendEquationSeparate(GL_FUNC_ADD, GL_FUNC_ADD);
    gl->BlendFuncSeparate(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA, GL_ZERO, GL_ONE);
    gl->UseProgram(p->id);
    gl->UniformMatrix4fv(p->mvp, 1, GL_FALSE, f->mvp);
    gl->Uniform3fv(p->sh, nvec * 4, f->sh_object);
    gl->Uniform4fv(p->shadow, 1, color);
    gl->BindVertexArray(plane->vao);
    for (int k = 0; k < MAX_PLANE_NVEC; ++k) {
        bool on = k < nvec;
        (on ? gl->EnableVertexAttribArray : gl->DisableVertexAttribArray)((GLuint)(1 + k));
        (on ? gl->EnableVertexAttribArray : gl->DisableVertexAttribArray)((GLuint)(PLANE_WITHOUT_LOCATION + k));
    }
    draw_indexed_or_not(gl, plane->index_count, plane->vertex_count);
}

static void draw_object(dynem_renderer* r, const dynem_render_frame_desc* d, const frame_setup* f, const program* p)
{
    const gl_api* gl = &r->gl;
    const dynem_render_mesh* m = d->mesh;
    int nvec = nvec_for_bands(f->object_bands);
    gl->Enable(GL_DEPTH_TEST);
    gl->DepthFunc(GL_LESS);
    gl->DepthMask(GL_TRUE);
    gl->Disable(GL_BLEND);
    gl->UseProgram(p->id);
    gl->UniformMatrix4fv(p->mvp, 1, GL_FALSE, f->mvp);
    gl->Uniform3fv(p->sh, nvec * 4, f->sh_object);
    gl->Uniform4fv(p->base_color, 1, m->base_color);
    gl->UniformMatrix3fv(p->inv_correction, 1, GL_FALSE, f->inv_correction);
    gl->Uniform3fv(p->inv_offset, 1, f->inv_offset);
    if (m->texture) {
        gl->Uniform1i(p->base_texture, 1);
        gl->ActiveTexture(GL_TEXTURE1);
        gl->BindTexture(GL_TEXTURE_2D, m->texture);
        gl->BindSampler(1, 0);
    }
    gl->BindVertexArray(m->vao);
    for (int k = 0; k < m->nvec; ++k)
        (k < nvec ? gl->EnableVertexAttribArray : gl->DisableVertexAttribArray)((GLuint)(TRANSFER_LOCATION + k));
    draw_indexed_or_not(gl, m->index_count, m->vertex_count);
}

/* Fixed state of every frame: no culling, scissor, stencil, offsets or coverage tricks. */
static void frame_state(dynem_renderer* r, const frame_setup* f, const dynem_render_frame_desc* d)
{
    const gl_api* gl = &r->gl;
    for (int i = 0; i < SAVED_ENABLE_COUNT; ++i) gl->Disable(saved_enables[i]);
    if (r->desktop) {
        gl->Disable(DYNEM_GL_FRAMEBUFFER_SRGB);
        gl->Disable(DYNEM_GL_PRIMITIVE_RESTART);
    }
    if (r->polygon_mode) r->polygon_mode(GL_FRONT_AND_BACK, DYNEM_GL_FILL);
    gl->ColorMask(GL_TRUE, GL_TRUE, GL_TRUE, GL_TRUE);
    gl->Viewport(f->viewport[0], f->viewport[1], f->viewport[2], f->viewport[3]);
    if (d->clear) {
        gl->Enable(GL_SCISSOR_TEST); /* clear only the viewport */
        gl->Scissor(f->viewport[0], f->viewport[1], f->viewport[2], f->viewport[3]);
        gl->DepthMask(GL_TRUE);
        gl->ClearColor(0, 0, 0, 1);
        gl->ClearDepthf(1.0f);
        gl->Clear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
        gl->Disable(GL_SCISSOR_TEST);
    }
}

dynem_status dynem_render_frame(dynem_renderer* r, const dynem_render_frame_desc* desc)
{
    if (!r || !desc) return dynem__fail(r ? r->ctx : NULL, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: NULL argument");
    dynem_render_frame_desc local;
    dynem_status s = dynem__read_desc(r->ctx, &local, sizeof local, desc, "dynem_render_frame_desc");
    if (s != DYNEM_OK) return s;
    const dynem_render_frame_desc* d = &local; /* only the caller's struct_size bytes were read */
    frame_setup f;
    if ((s = prepare_frame(r, d, true, &f)) != DYNEM_OK) return s;
    if (!context_current(r)) return dynem__fail(r->ctx, DYNEM_ERROR_GL, "render_frame: no current GL context");
    const program *object = NULL, *plane = NULL;
    gl_state saved;
    state_save(r, &saved);
    if (f.object_bands) s = variant(r, false, f.object_bands, d->mesh->texture != 0, &object);
    if (s == DYNEM_OK && f.plane_bands) s = variant(r, true, f.plane_bands, false, &plane);
    if (s == DYNEM_OK) {
        frame_state(r, &f, d);
        if (d->background_rgba8) draw_background(r, d);
        if (plane) draw_plane(r, d, &f, plane);
        if (object) draw_object(r, d, &f, object);
    }
    return finish_call(r, &saved, s, "render_frame");
}

dynem_status dynem__render_flat(dynem_renderer* r, const dynem_render_frame_desc* desc)
{
    if (!r || !desc) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "render_flat: NULL argument");
    dynem_render_frame_desc local;
    dynem_status s = dynem__read_desc(r->ctx, &local, sizeof local, desc, "dynem_render_frame_desc");
    if (s != DYNEM_OK) return s;
    const dynem_render_frame_desc* d = &local;
    if (!d->mesh) return dynem__fail(r->ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_flat: desc has no mesh");
    frame_setup f;
    if ((s = prepare_frame(r, d, false, &f)) != DYNEM_OK) return s;
    if (!context_current(r)) return dynem__fail(r->ctx, DYNEM_ERROR_GL, "render_flat: no current GL context");
    const gl_api* gl = &r->gl;
    gl_state saved;
    state_save(r, &saved);
    frame_state(r, &f, d);
    gl->Enable(GL_DEPTH_TEST);
    gl->DepthFunc(GL_LESS);
    gl->DepthMask(GL_TRUE);
    gl->UseProgram(r->flat.id);
    gl->UniformMatrix4fv(r->flat.mvp, 1, GL_FALSE, f.mvp);
    const float color[4] = {0.8f, 0.8f, 0.8f, 1.0f};
    gl->Uniform4fv(r->flat.color, 1, color);
    gl->BindVertexArray(d->mesh->vao);
    for (int k = 0; k < d->mesh->nvec; ++k) gl->DisableVertexAttribArray((GLuint)(TRANSFER_LOCATION + k));
    draw_indexed_or_not(gl, d->mesh->index_count, d->mesh->vertex_count);
    return finish_call(r, &saved, DYNEM_OK, "render_flat");
}
