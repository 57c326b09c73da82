/* headless.h — an off-screen GL context for tools, benchmarks and tests, two backends in
 * separate binaries (never both in one): EGL surfaceless + GLES 3 (headless_egl.c, in
 * `dynem`) and OSMesa desktop GL 4.5 core (osmesa_headless.c, in `dynem-osmesa`).
 *
 *   dynem_headless* h;  char why[256];
 *   if (dynem_headless_create(640, 480, &h, why, sizeof why)) { skip: why }
 *   dynem_renderer_desc rd = {.get_proc_address = dynem_headless_get_proc, .loader_user_data = h};
 *   ... dynem_render_frame(...) ...;  dynem_headless_read_rgba(h, pixels);  // top row first
 *   dynem_headless_destroy(h);
 *
 * The context is current on the creating thread with an RGBA8 + DEPTH24 framebuffer object
 * of the given size bound (GL_FRAMEBUFFER). */
#ifndef DYNEM_HEADLESS_H
#define DYNEM_HEADLESS_H

#include "dynem/render.h"
#include <stddef.h>
#include <stdint.h>

typedef struct dynem_headless dynem_headless;

/* "egl" or "osmesa": the backend this binary was built with. */
const char* dynem_headless_backend(void);
/* 0 on success; otherwise non-zero and a reason in why (context creation impossible). */
int dynem_headless_create(int width, int height, dynem_headless** out, char* why, size_t why_size);
void dynem_headless_destroy(dynem_headless* h);
/* A dynem_gl_loader_fn; user_data = the dynem_headless. */
dynem_gl_proc dynem_headless_get_proc(const char* name, void* user_data);
/* Finishes rendering and reads the FBO: width*height*4 bytes, top row first. */
void dynem_headless_read_rgba(dynem_headless* h, uint8_t* out);
void dynem_headless_finish(dynem_headless* h);
/* Releases / re-binds the context on this thread (tests of the no-context path). */
int dynem_headless_release_current(dynem_headless* h);
int dynem_headless_make_current(dynem_headless* h);
/* GL_RENDERER of the context. */
const char* dynem_headless_renderer(dynem_headless* h);

/* `--gl egl|osmesa` in a command's argv: if it names the other backend, execs the sibling
 * binary (dynem <-> dynem-osmesa, same directory) with the same command line and does not
 * return; returns 0 if this binary is the right one, -1 (message printed) on a bad value
 * or a failed exec. argv[0] is the command name (as DYNEM_COMMAND bodies receive it). */
int dynem_headless_select(int argc, char** argv);

#endif
