/* headless_common.c — shared by both headless backends: FBO set-up, read-back, and the
 * `--gl` switch that hands a command line to the sibling binary. */
#include "headless_impl.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

void* dynem_tool_headless_alloc(int width, int height, size_t size, char* why, size_t why_size)
{
    if (width <= 0 || height <= 0) {
        snprintf(why, why_size, "size %dx%d", width, height);
        return NULL;
    }
    void* h = calloc(1, size);
    if (!h) snprintf(why, why_size, "out of memory");
    return h;
}

int dynem_tool_headless_load(dynem_headless_gl* gl, dynem_gl_loader_fn loader, void* user, char* why, size_t why_size)
{
#define LOAD_ONE(type, name)                                                          \
    if (!(gl->name = (type)loader("gl" #name, user))) {                               \
        snprintf(why, why_size, "GL entry point gl%s not found", #name);              \
        return -1;                                                                    \
    }
    HEADLESS_GL_FUNCS(LOAD_ONE)
#undef LOAD_ONE
    return 0;
}

int dynem_tool_headless_fbo_create(dynem_headless_gl* gl, int width, int height, char* why, size_t why_size)
{
    gl->width = width;
    gl->height = height;
    gl->GenFramebuffers(1, &gl->fbo);
    gl->BindFramebuffer(GL_FRAMEBUFFER, gl->fbo);
    gl->GenRenderbuffers(2, gl->rbo);
    gl->BindRenderbuffer(GL_RENDERBUFFER, gl->rbo[0]);
    gl->RenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, width, height);
    gl->FramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, gl->rbo[0]);
    gl->BindRenderbuffer(GL_RENDERBUFFER, gl->rbo[1]);
    gl->RenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH_COMPONENT24, width, height);
    gl->FramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, gl->rbo[1]);
    gl->BindRenderbuffer(GL_RENDERBUFFER, 0);
    GLenum status = gl->CheckFramebufferStatus(GL_FRAMEBUFFER);
    if (status != GL_FRAMEBUFFER_COMPLETE) {
        snprintf(why, why_size, "framebuffer incomplete (0x%04x)", status);
        return -1;
    }
    gl->Viewport(0, 0, width, height);
    return 0;
}

void dynem_tool_headless_fbo_destroy(dynem_headless_gl* gl)
{
    if (!gl->fbo) return;
    gl->BindFramebuffer(GL_FRAMEBUFFER, 0);
    gl->DeleteFramebuffers(1, &gl->fbo);
    gl->DeleteRenderbuffers(2, gl->rbo);
    gl->fbo = 0;
}

void dynem_tool_headless_read(dynem_headless_gl* gl, uint8_t* out)
{
    size_t row = (size_t)gl->width * 4;
    gl->Finish();
    gl->BindFramebuffer(GL_READ_FRAMEBUFFER, gl->fbo);
    gl->PixelStorei(GL_PACK_ALIGNMENT, 1);
    gl->ReadPixels(0, 0, gl->width, gl->height, GL_RGBA, GL_UNSIGNED_BYTE, out);
    /* GL's row 0 is the bottom: flip to top-first. */
    uint8_t* tmp = malloc(row);
    if (!tmp) return;
    for (int y = 0; y < gl->height / 2; ++y) {
        uint8_t* a = out + (size_t)y * row;
        uint8_t* b = out + (size_t)(gl->height - 1 - y) * row;
        memcpy(tmp, a, row);
        memcpy(a, b, row);
        memcpy(b, tmp, row);
    }
    free(tmp);
}

int dynem_headless_select(int argc, char** argv)
{
    const char* want = NULL;
    for (int i = 1; i < argc; ++i)
        if (!strcmp(argv[i], "--gl")) {
            if (i + 1 >= argc) {
                fprintf(stderr, "dynem: --gl needs a value (egl or osmesa)\n");
                return -1;
            }
            want = argv[i + 1];
        }
    if (!want || !strcmp(want, dynem_headless_backend())) return 0;
    if (strcmp(want, "egl") && strcmp(want, "osmesa")) {
        fprintf(stderr, "dynem: --gl expects egl or osmesa, got '%s'\n", want);
        return -1;
    }
    char self[4096];
    ssize_t n = readlink("/proc/self/exe", self, sizeof self - 32);
    if (n <= 0) {
        fprintf(stderr, "dynem: cannot find this binary to locate the %s one\n", want);
        return -1;
    }
    self[n] = 0;
    char* slash = strrchr(self, '/');
    strcpy(slash ? slash + 1 : self, !strcmp(want, "osmesa") ? "dynem-osmesa" : "dynem");
    char** args = calloc((size_t)argc + 2, sizeof *args);
    if (!args) return -1;
    args[0] = self;
    for (int i = 0; i < argc; ++i) args[i + 1] = argv[i];
    execv(self, args);
    fprintf(stderr, "dynem: --gl %s: cannot run %s\n", want, self);
    free(args);
    return -1;
}
