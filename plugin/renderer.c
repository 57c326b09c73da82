/* renderer.c — GLES 3.0 renderer (paper §7): SH transfer shading, inverse-correction tint,
 * soft shadow plane, camera background. GL entry points come from the host's loader, so
 * libdynem links no GL library (see dynem/render.h for the contract).
 * This file: GL loading, the version check, GL state save/restore and the renderer's
 * lifetime; programs: render_program.c, meshes: render_mesh.c, frames: render_frame.c. */
#include "render_gl.h"
#include "render_internal.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---------------------------------------------------------------------------------
 * GL state: everything any entry point touches, saved first and restored last. */

static const GLenum saved_enables[] = {GL_DEPTH_TEST, GL_BLEND, GL_CULL_FACE, GL_SCISSOR_TEST, GL_STENCIL_TEST,
                                       GL_POLYGON_OFFSET_FILL, GL_SAMPLE_ALPHA_TO_COVERAGE, GL_SAMPLE_COVERAGE,
                                       GL_RASTERIZER_DISCARD, GL_DITHER};
_Static_assert(sizeof saved_enables / sizeof saved_enables[0] == SAVED_ENABLE_COUNT, "render_gl.h");
static const GLenum saved_unpack[] = {GL_UNPACK_ALIGNMENT, GL_UNPACK_ROW_LENGTH, GL_UNPACK_SKIP_ROWS,
                                      GL_UNPACK_SKIP_PIXELS, GL_UNPACK_IMAGE_HEIGHT, GL_UNPACK_SKIP_IMAGES};
_Static_assert(sizeof saved_unpack / sizeof saved_unpack[0] == SAVED_UNPACK_COUNT, "render_gl.h");

static void drain_errors(dynem_renderer* r)
{
    for (int i = 0; i < 16; ++i) {
        GLenum e = r->gl.GetError();
        if (e == GL_NO_ERROR) return;
        dynem__logf(r->ctx, DYNEM_LOG_DEBUG, "renderer: host GL error 0x%04x pending on entry (consumed)", e);
    }
}

void dynem__gl_state_save(dynem_renderer* r, gl_state* s)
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
    gl->GetIntegerv(GL_CULL_FACE_MODE, &s->cull_face_mode);
    gl->GetIntegerv(GL_FRONT_FACE, &s->front_face);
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

void dynem__gl_state_restore(dynem_renderer* r, const gl_state* s)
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
    gl->CullFace((GLenum)s->cull_face_mode);
    gl->FrontFace((GLenum)s->front_face);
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
void dynem__gl_set_unpack_state(const gl_api* gl)
{
    gl->BindBuffer(GL_PIXEL_UNPACK_BUFFER, 0);
    gl->PixelStorei(GL_UNPACK_ALIGNMENT, 1);
    for (int i = 1; i < SAVED_UNPACK_COUNT; ++i) gl->PixelStorei(saved_unpack[i], 0);
}

/* Ends a call: restores state; GL errors raised by our own calls become DYNEM_ERROR_GL. */
dynem_status dynem__gl_finish_call(dynem_renderer* r, const gl_state* s, dynem_status status, const char* what)
{
    GLenum error = r->gl.GetError();
    dynem__gl_state_restore(r, s);
    if (status == DYNEM_OK && error != GL_NO_ERROR)
        return dynem__fail(r->ctx, DYNEM_ERROR_GL, "renderer: %s raised GL error 0x%04x", what, error);
    return status;
}

bool dynem__gl_context_current(const dynem_renderer* r) { return r->gl.GetString(GL_VERSION) != NULL; }

void dynem__gl_disable_saved_state(dynem_renderer* r)
{
    const gl_api* gl = &r->gl;
    for (int i = 0; i < SAVED_ENABLE_COUNT; ++i) gl->Disable(saved_enables[i]);
    gl->CullFace(GL_BACK);
    gl->FrontFace(GL_CCW);
    if (r->desktop) {
        gl->Disable(DYNEM_GL_FRAMEBUFFER_SRGB);
        gl->Disable(DYNEM_GL_PRIMITIVE_RESTART);
    }
    if (r->polygon_mode) r->polygon_mode(GL_FRONT_AND_BACK, DYNEM_GL_FILL);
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
    dynem__gl_state_save(r, &saved);
    s = dynem__render_build_program(r, "background.vert.glsl", "background.frag.glsl", "", &r->background);
    if (s == DYNEM_OK) {
        r->gl.GenTextures(1, &r->background_texture);
        r->gl.GenVertexArrays(1, &r->empty_vao);
    }
    s = dynem__gl_finish_call(r, &saved, s, "renderer_create");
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
    if (dynem__gl_context_current(r)) release_programs(r);
    else dynem__logf(r->ctx, DYNEM_LOG_WARN, "renderer_destroy: no current GL context, GL objects leaked");
    free(r);
}

const char* dynem_renderer_gl_info(const dynem_renderer* r) { return r ? r->info : ""; }

dynem_context* dynem__renderer_context(const dynem_renderer* r) { return r->ctx; }
