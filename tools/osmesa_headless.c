/* osmesa_headless.c — OSMesa desktop GL 4.5 core context (the renderer's `#version 300 es`
 * shaders run through ARB_ES3_compatibility), render to an FBO. Built only into
 * dynem-osmesa and the OSMesa tests: never linked together with libGLESv2/libEGL. */
#include "headless_impl.h"

#include <GL/osmesa.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct dynem_headless {
    OSMesaContext context;
    uint8_t* buffer; /* the default framebuffer OSMesa needs; we draw into our FBO */
    int width, height;
    dynem_headless_gl gl;
};

const char* dynem_headless_backend(void) { return "osmesa"; }

dynem_gl_proc dynem_headless_get_proc(const char* name, void* user_data)
{
    (void)user_data;
    return (dynem_gl_proc)OSMesaGetProcAddress(name);
}

int dynem_headless_create(int width, int height, dynem_headless** out, char* why, size_t why_size)
{
    *out = NULL;
    dynem_headless* h = dynem_tool_headless_alloc(width, height, sizeof *h, why, why_size);
    if (!h) return -1;
    const int attribs[] = {OSMESA_FORMAT, OSMESA_RGBA, OSMESA_DEPTH_BITS, 24, OSMESA_PROFILE, OSMESA_CORE_PROFILE,
                           OSMESA_CONTEXT_MAJOR_VERSION, 4, OSMESA_CONTEXT_MINOR_VERSION, 5, 0};
    h->context = OSMesaCreateContextAttribs(attribs, NULL);
    if (!h->context) {
        snprintf(why, why_size, "OSMesaCreateContextAttribs(GL 4.5 core) failed");
        free(h);
        return -1;
    }
    h->width = width;
    h->height = height;
    h->buffer = calloc((size_t)width * height, 4);
    if (!h->buffer || !OSMesaMakeCurrent(h->context, h->buffer, GL_UNSIGNED_BYTE, width, height)) {
        snprintf(why, why_size, "OSMesaMakeCurrent failed");
        dynem_headless_destroy(h);
        return -1;
    }
    if (dynem_tool_headless_load(&h->gl, dynem_headless_get_proc, NULL, why, why_size) ||
        dynem_tool_headless_fbo_create(&h->gl, width, height, why, why_size)) {
        dynem_headless_destroy(h);
        return -1;
    }
    *out = h;
    return 0;
}

void dynem_headless_destroy(dynem_headless* h)
{
    if (!h) return;
    if (h->context) {
        if (h->buffer && OSMesaMakeCurrent(h->context, h->buffer, GL_UNSIGNED_BYTE, h->width, h->height))
            dynem_tool_headless_fbo_destroy(&h->gl);
        OSMesaDestroyContext(h->context);
    }
    free(h->buffer);
    free(h);
}

void dynem_headless_read_rgba(dynem_headless* h, uint8_t* out) { dynem_tool_headless_read(&h->gl, out); }
void dynem_headless_finish(dynem_headless* h) { h->gl.Finish(); }

int dynem_headless_release_current(dynem_headless* h)
{
    (void)h;
    return OSMesaMakeCurrent(NULL, NULL, GL_UNSIGNED_BYTE, 0, 0) ? 0 : -1;
}

int dynem_headless_make_current(dynem_headless* h)
{
    if (!OSMesaMakeCurrent(h->context, h->buffer, GL_UNSIGNED_BYTE, h->width, h->height)) return -1;
    h->gl.BindFramebuffer(GL_FRAMEBUFFER, h->gl.fbo);
    return 0;
}

const char* dynem_headless_renderer(dynem_headless* h)
{
    const char* r = (const char*)h->gl.GetString(GL_RENDERER);
    return r ? r : "?";
}
