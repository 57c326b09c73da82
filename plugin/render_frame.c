/* render_frame.c — one frame of the renderer: the camera (pinhole or the engine's view
 * and projection), the model's rotation and the SH lighting rotated into the object's
 * frame, the inverse-correction tint, then the background, shadow plane and object. */
#include "acquire_internal.h"
#include "render_gl.h"
#include "render_internal.h"
#include "dynem/sh.h"

#include <cglm/cglm.h>

#include <math.h>
#include <stdio.h>
#include <string.h>

/* ---------------------------------------------------------------------------------
 * Camera and lighting maths (cglm in float for the matrices; the SH rotation in double). */

dynem_status dynem_render_projection(const dynem_camera* c, float near_plane, float far_plane, float out[16])
{
    if (!c || !out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "render_projection: NULL argument");
    const dynem_intrinsics* k = &c->intrinsics;
    double n = near_plane ? near_plane : 0.05, f = far_plane ? far_plane : 100.0;
    double w = c->width, h = c->height;
    if (!(k->fx > 0) || !(k->fy > 0) || !isfinite(k->fx) || !isfinite(k->fy) || !isfinite(k->cx) || !isfinite(k->cy))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "camera: fx, fy must be positive and finite, cx, cy finite");
    if (c->width <= 0 || c->height <= 0)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "camera: zero-size or negative image %dx%d", c->width,
                           c->height);
    if (!(n > 0) || !(f > n) || !isfinite(f))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "camera: need 0 < near < far, got %g, %g", n, f);
    memset(out, 0, 16 * sizeof *out);
    out[0] = (float)(2.0 * k->fx / w);
    out[8] = (float)(2.0 * (k->cx + 0.5) / w - 1.0);
    out[5] = (float)(-2.0 * k->fy / h);
    out[9] = (float)(1.0 - 2.0 * (k->cy + 0.5) / h);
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

/* A caller's column-major matrix as a cglm one (aligned for its SSE loads); all zero =
 * identity. */
static void load_mat4(const float src[16], mat4 out)
{
    if (is_zero(src, 16)) glm_mat4_identity(out);
    else memcpy(out, src, sizeof(mat4));
}

/* An affine 4×4 (column-major) ends in the row (0 0 0 1); all zero stands for identity. */
static bool affine_bottom_row(const float m[16])
{
    return is_zero(m, 16) || (m[3] == 0 && m[7] == 0 && m[11] == 0 && m[15] == 1);
}

/* World → camera of a rigid pose (all zero = identity): the inverse of [R | t] with R
 * re-orthonormalised first, so a pose with rounding in its rotation stays rigid. */
static dynem_status pose_inverse(const float pose[16], mat4 out)
{
    double rot[9];
    if (dynem__model_rotation(pose, rot) != DYNEM_OK) return DYNEM_ERROR_INVALID_ARGUMENT;
    load_mat4(pose, out);
    for (int c = 0; c < 3; ++c)
        for (int r = 0; r < 3; ++r) out[c][r] = (float)rot[c * 3 + r];
    dynem__rigid_invert(out);
    return DYNEM_OK;
}

dynem_status dynem__model_rotation(const float model[16], double rot[9])
{
    CGLM_ALIGN_MAT mat4 m;
    load_mat4(model, m);
    for (int j = 0; j < 4; ++j)
        for (int i = 0; i < 4; ++i)
            if (!isfinite(m[j][i])) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "matrix contains NaN or Inf");
    double c[3][3];
    for (int j = 0; j < 3; ++j)
        for (int i = 0; i < 3; ++i) c[j][i] = m[j][i];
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
dynem_status dynem__sh_rotate_lighting(int bands, const float (*in)[3], const double rot[9], float (*out)[3])
{
    if (!in || !rot || !out)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "sh_rotate_lighting: NULL argument");
    float world_to_object[9];
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) world_to_object[c * 3 + r] = (float)rot[r * 3 + c];
    return dynem_sh_rotate(bands, world_to_object, in, out);
}

/* The tint: correction.inverse as the acquirer computed it (reference → live camera:
 * live = Minv · ref + offset), all zero = identity. */
static dynem_status correction_tint(dynem_context* ctx, const dynem_colour_correction* c, float minv[9],
                                    float offset[3])
{
    if (is_zero(c->inverse, 12)) {
        if (!is_zero(c->matrix, 12))
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT,
                               "render_frame: correction.matrix is set but correction.inverse is all zero: pass "
                               "the acquirer's (or the session's) correction as is, or "
                               "dynem_colour_correction_from_matrix()");
        for (int i = 0; i < 9; ++i) minv[i] = (float)(i % 4 == 0);
        offset[0] = offset[1] = offset[2] = 0;
        return DYNEM_OK;
    }
    if (!all_finite(c->inverse, 12))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: correction.inverse not finite");
    memcpy(minv, c->inverse, 9 * sizeof *minv);
    memcpy(offset, c->inverse + 9, 3 * sizeof *offset);
    return DYNEM_OK;
}

static float srgb_encode1(float c) { return dynem__linear_to_srgb(c < 0 ? 0 : c > 1 ? 1 : c); }

/* ---------------------------------------------------------------------------------
 * Frames. */

typedef struct frame_setup {
    float mvp[16];
    float sh_object[DYNEM_SH_MAX_COEFFS][3];
    float inv_correction[9], inv_offset[3];
    int32_t viewport[4];
    int object_bands, plane_bands;
} frame_setup;

/* clip from world: the engine's projection · view, or the pinhole camera's. */
static dynem_status clip_from_world(dynem_context* ctx, const dynem_render_frame_desc* d, mat4 out)
{
    char why[256];
    CGLM_ALIGN_MAT mat4 proj, view;
    if (!is_zero(d->projection, 16)) {
        if (!all_finite(d->projection, 16) || !all_finite(d->view, 16))
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: view or projection not finite");
        load_mat4(d->projection, proj);
        load_mat4(d->view, view);
    } else {
        float pinhole[16];
        if (dynem_render_projection(&d->camera, d->near_plane, d->far_plane, pinhole) != DYNEM_OK) {
            snprintf(why, sizeof why, "%s", dynem_last_error()); /* the message buffer is reused */
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: %s", why);
        }
        memcpy(proj, pinhole, sizeof proj);
        if (!all_finite(d->camera.pose, 16))
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: camera pose not finite");
        if (!affine_bottom_row(d->camera.pose))
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: camera pose: bottom row is not (0 0 0 1)");
        if (pose_inverse(d->camera.pose, view) != DYNEM_OK) {
            snprintf(why, sizeof why, "%s", dynem_last_error());
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: camera pose: %s", why);
        }
    }
    glm_mat4_mul(proj, view, out);
    return DYNEM_OK;
}

static dynem_status prepare_frame(dynem_renderer* r, const dynem_render_frame_desc* d, frame_setup* f)
{
    dynem_context* ctx = r->ctx;
    dynem_status s;
    char why[256];
    CGLM_ALIGN_MAT mat4 clip = GLM_MAT4_ZERO_INIT, model, mvp;
    if ((s = clip_from_world(ctx, d, clip)) != DYNEM_OK) return s;
    memcpy(f->viewport, d->viewport, sizeof f->viewport);
    if (!f->viewport[0] && !f->viewport[1] && !f->viewport[2] && !f->viewport[3]) {
        f->viewport[2] = d->camera.width;
        f->viewport[3] = d->camera.height;
    }
    if (f->viewport[2] <= 0 || f->viewport[3] <= 0)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: zero-size viewport %dx%d", f->viewport[2],
                           f->viewport[3]);
    if (d->background_rgba8 && (!d->background_width || !d->background_height || d->background_width > 16384 ||
                                d->background_height > 16384))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: background size %ux%u",
                           d->background_width, d->background_height);
    if (!all_finite(d->model, 16)) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: model not finite");
    if (!affine_bottom_row(d->model))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: model matrix: bottom row is not (0 0 0 1)");
    double rot[9];
    if (dynem__model_rotation(d->model, rot) != DYNEM_OK) {
        snprintf(why, sizeof why, "%s", dynem_last_error());
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: model matrix: %s", why);
    }
    load_mat4(d->model, model);
    glm_mat4_mul(clip, model, mvp);
    memcpy(f->mvp, mvp, sizeof f->mvp);
    f->object_bands = f->plane_bands = 0;
    if ((d->mesh && d->mesh->renderer != r) || (d->plane && d->plane->renderer != r))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: mesh or plane made by another renderer");
    if (!d->mesh && !d->plane) return DYNEM_OK;
    if (d->sh_bands < 1 || d->sh_bands > DYNEM_SH_MAX_BANDS || !d->sh)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: sh_bands %d not in 1..%d or sh NULL",
                           d->sh_bands, DYNEM_SH_MAX_BANDS);
    if (d->shade_bands < 0) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: shade_bands < 0");
    if (!all_finite(d->sh[0], (size_t)d->sh_bands * d->sh_bands * 3))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_frame: sh contains NaN or Inf");
    if ((s = correction_tint(ctx, &d->correction, f->inv_correction, f->inv_offset)) != DYNEM_OK) return s;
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
    dynem__gl_set_unpack_state(gl);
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
    gl->Uniform3fv(p->sh, nvec * 4, f->sh_object[0]);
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
    gl->Uniform3fv(p->sh, nvec * 4, f->sh_object[0]);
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
    dynem__gl_disable_saved_state(r);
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
    if ((s = prepare_frame(r, d, &f)) != DYNEM_OK) return s;
    if (!dynem__gl_context_current(r)) return dynem__fail(r->ctx, DYNEM_ERROR_GL, "render_frame: no current GL context");
    const program *object = NULL, *plane = NULL;
    gl_state saved;
    dynem__gl_state_save(r, &saved);
    if (f.object_bands) s = dynem__render_variant(r, false, f.object_bands, d->mesh->texture != 0, &object);
    if (s == DYNEM_OK && f.plane_bands) s = dynem__render_variant(r, true, f.plane_bands, false, &plane);
    if (s == DYNEM_OK) {
        frame_state(r, &f, d);
        if (d->background_rgba8) draw_background(r, d);
        if (plane) draw_plane(r, d, &f, plane);
        if (object) draw_object(r, d, &f, object);
    }
    return dynem__gl_finish_call(r, &saved, s, "render_frame");
}
