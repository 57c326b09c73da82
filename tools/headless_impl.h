/* headless_impl.h — what the two headless backends share (tools only). */
#ifndef DYNEM_HEADLESS_IMPL_H
#define DYNEM_HEADLESS_IMPL_H

#define GL_GLES_PROTOTYPES 0
#include <GLES3/gl3.h>

#include "headless.h"

/* GL entry points the harness itself uses, resolved through the backend's loader. */
#define HEADLESS_GL_FUNCS(X)                                                         \
    X(PFNGLGENFRAMEBUFFERSPROC, GenFramebuffers)                                     \
    X(PFNGLBINDFRAMEBUFFERPROC, BindFramebuffer)                                     \
    X(PFNGLDELETEFRAMEBUFFERSPROC, DeleteFramebuffers)                               \
    X(PFNGLGENRENDERBUFFERSPROC, GenRenderbuffers)                                   \
    X(PFNGLBINDRENDERBUFFERPROC, BindRenderbuffer)                                   \
    X(PFNGLDELETERENDERBUFFERSPROC, DeleteRenderbuffers)                             \
    X(PFNGLRENDERBUFFERSTORAGEPROC, RenderbufferStorage)                             \
    X(PFNGLFRAMEBUFFERRENDERBUFFERPROC, FramebufferRenderbuffer)                     \
    X(PFNGLCHECKFRAMEBUFFERSTATUSPROC, CheckFramebufferStatus)                       \
    X(PFNGLVIEWPORTPROC, Viewport)                                                   \
    X(PFNGLFINISHPROC, Finish)                                                       \
    X(PFNGLPIXELSTOREIPROC, PixelStorei)                                             \
    X(PFNGLREADPIXELSPROC, ReadPixels)                                               \
    X(PFNGLGETSTRINGPROC, GetString)

typedef struct dynem_headless_gl {
#define HEADLESS_MEMBER(type, name) type name;
    HEADLESS_GL_FUNCS(HEADLESS_MEMBER)
#undef HEADLESS_MEMBER
    GLuint fbo, rbo[2];
    int width, height;
} dynem_headless_gl;

/* A zeroed backend struct of `size` bytes for a width × height context; NULL (the reason
 * in why) for a size that is not positive or out of memory. */
void* dynem_tool_headless_alloc(int width, int height, size_t size, char* why, size_t why_size);
/* Resolves the table above through loader; 0 on success. */
int dynem_tool_headless_load(dynem_headless_gl* gl, dynem_gl_loader_fn loader, void* user, char* why, size_t why_size);
int dynem_tool_headless_fbo_create(dynem_headless_gl* gl, int width, int height, char* why, size_t why_size);
void dynem_tool_headless_fbo_destroy(dynem_headless_gl* gl);
void dynem_tool_headless_read(dynem_headless_gl* gl, uint8_t* out);

#endif
