/* headless_egl.c — EGL surfaceless platform (Mesa), GLES 3 context, render to an FBO.
 * Plain eglGetDisplay fails without a window system, hence eglGetPlatformDisplayEXT
 * with EGL_PLATFORM_SURFACELESS_MESA; on a machine without a GPU Mesa picks llvmpipe. */
#include "headless_impl.h"

#include <EGL/egl.h>
#include <dlfcn.h>
#include <EGL/eglext.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct dynem_headless {
    EGLDisplay display;
    EGLContext context;
    dynem_headless_gl gl;
};

const char* dynem_headless_backend(void) { return "egl"; }

dynem_gl_proc dynem_headless_get_proc(const char* name, void* user_data)
{
    (void)user_data;
    return (dynem_gl_proc)eglGetProcAddress(name);
}

/* Under LeakSanitizer: keep Mesa's EGL vendor library and DRI driver mapped after
 * eglTerminate (RTLD_NODELETE), so the driver's own small leaks stay attributable to
 * them and tests/lsan.supp can suppress them by library name (an unloaded module's
 * frames show as "<unknown module>"). Not needed, and not done, in normal builds. */
static void pin_mesa_modules(void)
{
#if defined(__SANITIZE_ADDRESS__)
    static const char* modules[] = {"libEGL_mesa.so.0", "/usr/lib/x86_64-linux-gnu/dri/swrast_dri.so",
                                    "/usr/lib/x86_64-linux-gnu/dri/kms_swrast_dri.so",
                                    "/usr/lib/aarch64-linux-gnu/dri/swrast_dri.so", "/usr/lib/dri/swrast_dri.so"};
    for (size_t i = 0; i < sizeof modules / sizeof modules[0]; ++i) dlopen(modules[i], RTLD_NOW | RTLD_NODELETE | RTLD_GLOBAL);
#endif
}

static int fail(dynem_headless* h, char* why, size_t why_size, const char* what)
{
    if (what) snprintf(why, why_size, "EGL: %s (error 0x%04x)", what, eglGetError());
    dynem_headless_destroy(h);
    return -1;
}

int dynem_headless_create(int width, int height, dynem_headless** out, char* why, size_t why_size)
{
    *out = NULL;
    dynem_headless* h = dynem_tool_headless_alloc(width, height, sizeof *h, why, why_size);
    if (!h) return -1;
    h->display = EGL_NO_DISPLAY;
    h->context = EGL_NO_CONTEXT;
    pin_mesa_modules();
    PFNEGLGETPLATFORMDISPLAYEXTPROC get_platform_display =
        (PFNEGLGETPLATFORMDISPLAYEXTPROC)eglGetProcAddress("eglGetPlatformDisplayEXT");
    if (!get_platform_display) return fail(h, why, why_size, "eglGetPlatformDisplayEXT missing");
    h->display = get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, NULL);
    if (h->display == EGL_NO_DISPLAY) return fail(h, why, why_size, "no surfaceless display");
    EGLint major = 0, minor = 0;
    if (!eglInitialize(h->display, &major, &minor)) {
        h->display = EGL_NO_DISPLAY;
        return fail(h, why, why_size, "eglInitialize failed");
    }
    if (!eglBindAPI(EGL_OPENGL_ES_API)) return fail(h, why, why_size, "eglBindAPI(GLES) failed");
    const EGLint config_attribs[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_ES3_BIT, EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_NONE};
    EGLConfig config = NULL;
    EGLint count = 0;
    if (!eglChooseConfig(h->display, config_attribs, &config, 1, &count) || count < 1) {
        const EGLint any_surface[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_ES3_BIT, EGL_NONE};
        if (!eglChooseConfig(h->display, any_surface, &config, 1, &count) || count < 1)
            return fail(h, why, why_size, "no GLES 3 config");
    }
    const EGLint context_attribs[] = {EGL_CONTEXT_MAJOR_VERSION, 3, EGL_CONTEXT_MINOR_VERSION, 0, EGL_NONE};
    h->context = eglCreateContext(h->display, config, EGL_NO_CONTEXT, context_attribs);
    if (h->context == EGL_NO_CONTEXT) return fail(h, why, why_size, "eglCreateContext(GLES 3.0) failed");
    if (!eglMakeCurrent(h->display, EGL_NO_SURFACE, EGL_NO_SURFACE, h->context))
        return fail(h, why, why_size, "eglMakeCurrent without surface failed");
    if (dynem_tool_headless_load(&h->gl, dynem_headless_get_proc, NULL, why, why_size)) return fail(h, why, why_size, NULL);
    if (dynem_tool_headless_fbo_create(&h->gl, width, height, why, why_size)) return fail(h, why, why_size, NULL);
    *out = h;
    return 0;
}

void dynem_headless_destroy(dynem_headless* h)
{
    if (!h) return;
    if (h->display != EGL_NO_DISPLAY) {
        if (h->context != EGL_NO_CONTEXT) {
            eglMakeCurrent(h->display, EGL_NO_SURFACE, EGL_NO_SURFACE, h->context);
            dynem_tool_headless_fbo_destroy(&h->gl);
            eglMakeCurrent(h->display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
            eglDestroyContext(h->display, h->context);
        }
        eglTerminate(h->display);
        eglReleaseThread();
    }
    free(h);
}

void dynem_headless_read_rgba(dynem_headless* h, uint8_t* out) { dynem_tool_headless_read(&h->gl, out); }
void dynem_headless_finish(dynem_headless* h) { h->gl.Finish(); }

int dynem_headless_release_current(dynem_headless* h)
{
    return eglMakeCurrent(h->display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT) ? 0 : -1;
}

int dynem_headless_make_current(dynem_headless* h)
{
    if (!eglMakeCurrent(h->display, EGL_NO_SURFACE, EGL_NO_SURFACE, h->context)) return -1;
    h->gl.BindFramebuffer(GL_FRAMEBUFFER, h->gl.fbo);
    return 0;
}

const char* dynem_headless_renderer(dynem_headless* h)
{
    const char* r = (const char*)h->gl.GetString(GL_RENDERER);
    return r ? r : "?";
}
