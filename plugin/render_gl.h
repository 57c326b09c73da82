/* render_gl.h — the renderer's GL-level internals, shared by its sources (not installed):
 * renderer.c (GL loading, version check, state save/restore, lifetime), render_program.c
 * (shaders and program variants), render_mesh.c (meshes and shadow planes), render_frame.c
 * (camera and lighting maths, drawing a frame). Everything else (render_asset.c, the
 * tests) uses render_internal.h. */
#ifndef DYNEM_RENDER_GL_H
#define DYNEM_RENDER_GL_H

#define GL_GLES_PROTOTYPES 0
#include <GLES3/gl3.h>

#include "dynem/render.h"
#include "internal.h"

#include <math.h>
#include <stdbool.h>
#include <stddef.h>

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
    X(PFNGLCULLFACEPROC, CullFace)                                                    \
    X(PFNGLFRONTFACEPROC, FrontFace)                                                  \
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
    GLint mvp, sh, base_color, base_texture, inv_correction, inv_offset, shadow, image;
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
    program background;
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

static inline int nvec_for_bands(int bands) { return (bands * bands + 3) / 4; }

static inline bool all_finite(const float* v, size_t n)
{
    for (size_t i = 0; i < n; ++i)
        if (!isfinite(v[i])) return false;
    return true;
}

/* ---- GL state (renderer.c): everything any entry point touches, saved first and
 * restored last. The enables and unpack parameters saved: renderer.c's tables. */
enum { SAVED_ENABLE_COUNT = 10, SAVED_UNPACK_COUNT = 6 };

typedef struct gl_state {
    GLint program, vao, array_buffer, unpack_buffer, active_texture;
    GLint texture[2], sampler[2];
    GLint viewport[4], scissor[4], unpack[SAVED_UNPACK_COUNT], polygon_mode[2];
    GLboolean enabled[SAVED_ENABLE_COUNT], framebuffer_srgb, primitive_restart;
    GLint cull_face_mode, front_face; /* meaningless while culling is off, but the host's */
    GLint depth_func, blend_src_rgb, blend_dst_rgb, blend_src_alpha, blend_dst_alpha, blend_eq_rgb, blend_eq_alpha;
    GLboolean depth_mask, color_mask[4];
    GLfloat clear_color[4], clear_depth;
} gl_state;

void dynem__gl_state_save(dynem_renderer* r, gl_state* s);
void dynem__gl_state_restore(dynem_renderer* r, const gl_state* s);
/* Upload state: tightly packed client memory, no pixel-unpack buffer. */
void dynem__gl_set_unpack_state(const gl_api* gl);
/* Ends a call: restores state; GL errors raised by our own calls become DYNEM_ERROR_GL. */
dynem_status dynem__gl_finish_call(dynem_renderer* r, const gl_state* s, dynem_status status, const char* what);
bool dynem__gl_context_current(const dynem_renderer* r);
/* Every saved enable off (culling included; cull face and front face back to GL's
 * defaults, GL_BACK and GL_CCW, so a host's glCullFace / glFrontFace cannot matter), and
 * the desktop-only sRGB framebuffer, primitive restart, polygon mode back to fill: the
 * fixed state every frame draws in. */
void dynem__gl_disable_saved_state(dynem_renderer* r);

/* ---- programs (render_program.c) */
/* Compiles and links vs_name + fs_name with `defines` inserted after #version. */
dynem_status dynem__render_build_program(dynem_renderer* r, const char* vs_name, const char* fs_name,
                                         const char* defines, program* out);
/* The object (plane = false) or shadow-plane program for a band count and texturing,
 * compiled on first use. */
dynem_status dynem__render_variant(dynem_renderer* r, bool plane, int bands, bool textured, const program** out);

#endif
