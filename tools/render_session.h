/* render_session.h — everything a tool needs to render frames of one asset off-screen:
 * headless context + renderer + uploaded asset, then one call per frame. For
 * `dynem render` and `dynem replay --mesh` (the integrator's wiring):
 *
 *   dynem_render_session* s;  char err[512];
 *   if (dynem_render_session_open(&(dynem_render_session_desc){.asset = "bunny-baked.glb",
 *                                  .width = 640, .height = 480}, &s, err, sizeof err)) ...;
 *   for each frame:
 *       dynem_render_frame_desc d = {.camera = cam, .sh_bands = 5, .sh = coeffs,
 *                                    .background_rgba8 = rgba, ...};   // correction, model
 *       dynem_render_session_frame(s, &d, pixels, err, sizeof err);   // RGBA8, top row first
 *   dynem_render_session_close(s);
 *
 * The session owns the GL context: use it from the thread that opened it. */
#ifndef DYNEM_RENDER_SESSION_H
#define DYNEM_RENDER_SESSION_H

#include "render_tool.h"

typedef struct dynem_render_session_desc {
    const char* asset;        /* baked .glb/.gltf path, or NULL with `procedural` */
    const char* procedural;   /* "sphere" | "blob" */
    int cosine_fallback;      /* asset without transfer: unshadowed cosine shading */
    uint32_t width, height;   /* framebuffer size (= the camera image size) */
    dynem_context* ctx;       /* NULL: the session makes one that logs warnings to stderr */
} dynem_render_session_desc;

typedef struct dynem_render_session dynem_render_session;

int dynem_render_session_open(const dynem_render_session_desc* desc, dynem_render_session** out, char* err,
                              size_t err_size);
/* Renders d (its mesh/plane are the session's asset; clear is forced on) and reads the
 * frame back into out_rgba (width*height*4, may be NULL to skip the read-back). */
int dynem_render_session_frame(dynem_render_session* s, const dynem_render_frame_desc* d, uint8_t* out_rgba,
                               char* err, size_t err_size);
const dynem_render_asset* dynem_render_session_asset(const dynem_render_session* s);
/* Bounds, bands, vertex count of the session's asset. */
dynem_render_asset_info dynem_render_session_info(const dynem_render_session* s);
dynem_renderer* dynem_render_session_renderer(dynem_render_session* s);
/* "egl" or "osmesa" and the GL_RENDERER | GL_VERSION strings. */
const char* dynem_render_session_gl_info(const dynem_render_session* s);
void dynem_render_session_close(dynem_render_session* s);

#endif
