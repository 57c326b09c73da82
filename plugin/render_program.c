/* render_program.c — the renderer's GLSL programs: embedded shader text (or the host's
 * override), `#define`s inserted after #version, compile and link, and the object and
 * shadow-plane variants per band count, compiled on first use. */
#include "render_gl.h"
#include "render_internal.h"

#include <stdio.h>
#include <string.h>

/* ---------------------------------------------------------------------------------
 * Shaders: embedded text (or the host's override), `#define`s inserted after #version. */

static const char* shader_text(dynem_renderer* r, const char* name)
{
    const char* text = r->shader_source ? r->shader_source(name, r->shader_user_data) : NULL;
    return text ? text : dynem__shader_source(name);
}

/* Whether a shader's (or, with the program functions, a program's) status is GL_TRUE;
 * otherwise its info log goes into log and the object is deleted. */
static bool status_ok(GLuint id, GLenum status, PFNGLGETSHADERIVPROC get_iv, PFNGLGETSHADERINFOLOGPROC get_log,
                      PFNGLDELETESHADERPROC destroy, char* log, GLsizei size)
{
    GLint ok = 0;
    get_iv(id, status, &ok);
    if (ok) return true;
    log[0] = '\0';
    get_log(id, size, NULL, log);
    destroy(id);
    return false;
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
    char log[2048];
    if (!status_ok(shader, GL_COMPILE_STATUS, gl->GetShaderiv, gl->GetShaderInfoLog, gl->DeleteShader, log, sizeof log)) {
        dynem__fail(r->ctx, DYNEM_ERROR_GL, "renderer: compiling %s (%s) failed:\n%s", name, defines, log);
        return 0;
    }
    return shader;
}

dynem_status dynem__render_build_program(dynem_renderer* r, const char* vs_name, const char* fs_name,
                                         const char* defines, program* out)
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
    char log[2048];
    if (!status_ok(id, GL_LINK_STATUS, gl->GetProgramiv, gl->GetProgramInfoLog, gl->DeleteProgram, log, sizeof log))
        return dynem__fail(r->ctx, DYNEM_ERROR_GL, "renderer: linking %s + %s (%s) failed:\n%s", vs_name, fs_name,
                           defines, log);
    *out = (program){.id = id};
    out->mvp = gl->GetUniformLocation(id, "u_mvp");
    out->sh = gl->GetUniformLocation(id, "u_sh");
    out->base_color = gl->GetUniformLocation(id, "u_base_color");
    out->base_texture = gl->GetUniformLocation(id, "u_base_texture");
    out->inv_correction = gl->GetUniformLocation(id, "u_inv_correction");
    out->inv_offset = gl->GetUniformLocation(id, "u_inv_offset");
    out->shadow = gl->GetUniformLocation(id, "u_shadow");
    out->image = gl->GetUniformLocation(id, "u_image");
    return DYNEM_OK;
}

dynem_status dynem__render_variant(dynem_renderer* r, bool plane, int bands, bool textured, const program** out)
{
    program* p = plane ? &r->plane[bands] : &r->object[bands][textured];
    if (!p->id) {
        char defines[96];
        snprintf(defines, sizeof defines, "#define DYNEM_NVEC %d\n#define DYNEM_TEXTURED %d\n", nvec_for_bands(bands),
                 textured ? 1 : 0);
        dynem_status s = plane ? dynem__render_build_program(r, "plane.vert.glsl", "plane.frag.glsl", defines, p)
                               : dynem__render_build_program(r, "object.vert.glsl", "object.frag.glsl", defines, p);
        if (s != DYNEM_OK) return s;
        dynem__logf(r->ctx, DYNEM_LOG_DEBUG, "renderer: compiled %s variant for %d bands%s", plane ? "plane" : "object",
                    bands, textured ? ", textured" : "");
    }
    *out = p;
    return DYNEM_OK;
}
