/* render_session.c — headless context + renderer + asset, one call per frame. */
#include "render_session.h"
#include "frame_io.h"

#include "headless.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

struct dynem_render_session {
    dynem_context* ctx;
    int own_ctx;
    dynem_headless* headless;
    dynem_renderer* renderer;
    dynem_render_asset* asset;
    uint32_t width, height;
    char info[320];
};

/* Warnings only: an error is also the failing call's dynem_last_error(), which the
 * caller prints once, with its command's name. */
static void log_to_stderr(dynem_log_level level, const char* message, void* user)
{
    (void)user;
    if (level == DYNEM_LOG_WARN) fprintf(stderr, "dynem: %s\n", message);
}

int dynem_render_session_open(const dynem_render_session_desc* d, dynem_render_session** out, char* err,
                              size_t err_size)
{
    *out = NULL;
    if (!d || (!d->asset == !d->procedural)) return dynem_tool_fail(err, err_size, "render session: give an asset or a procedural mesh");
    if (!d->width || !d->height || d->width > 8192 || d->height > 8192)
        return dynem_tool_fail(err, err_size, "render session: size %ux%u not in 1..8192", d->width, d->height);
    dynem_render_session* s = calloc(1, sizeof *s);
    if (!s) return dynem_tool_fail(err, err_size, "out of memory");
    s->width = d->width, s->height = d->height;
    s->ctx = d->ctx;
    if (!s->ctx) {
        dynem_context_desc cd = {.logger = {.func = log_to_stderr}};
        if (dynem_context_create(&cd, &s->ctx) != DYNEM_OK) {
            free(s);
            return dynem_tool_fail(err, err_size, "%s", dynem_last_error());
        }
        s->own_ctx = 1;
    }
    int rc = dynem_headless_create((int)d->width, (int)d->height, &s->headless, err, err_size);
    if (!rc) {
        dynem_renderer_desc rd = {.get_proc_address = dynem_headless_get_proc, .loader_user_data = s->headless};
        if (dynem_renderer_create(s->ctx, &rd, &s->renderer) != DYNEM_OK) rc = dynem_tool_fail(err, err_size, "%s", dynem_last_error());
    }
    if (!rc && d->procedural) {
        rc = dynem_tool_procedural_asset(s->renderer, d->procedural, &s->asset, err, err_size);
    } else if (!rc) {
        dynem_render_asset_desc ad = {.path = d->asset, .cosine_fallback = d->cosine_fallback};
        if (dynem_render_asset_load(s->renderer, &ad, &s->asset) != DYNEM_OK)
            rc = dynem_tool_fail(err, err_size, "%s", dynem_last_error());
    }
    if (rc) {
        dynem_render_session_close(s);
        return -1;
    }
    snprintf(s->info, sizeof s->info, "%s, %s", dynem_headless_backend(), dynem_renderer_gl_info(s->renderer));
    *out = s;
    return 0;
}

int dynem_render_session_frame(dynem_render_session* s, const dynem_render_frame_desc* d, uint8_t* out_rgba, char* err,
                               size_t err_size)
{
    if (!s || !d) return dynem_tool_fail(err, err_size, "render session: NULL argument");
    dynem_render_frame_desc f = *d;
    f.clear = 1;
    if (!f.camera.width) f.camera.width = s->width, f.camera.height = s->height;
    if (dynem_render_asset_draw(s->renderer, s->asset, &f) != DYNEM_OK) return dynem_tool_fail(err, err_size, "%s", dynem_last_error());
    if (out_rgba) dynem_headless_read_rgba(s->headless, out_rgba);
    return 0;
}

const dynem_render_asset* dynem_render_session_asset(const dynem_render_session* s) { return s ? s->asset : NULL; }

dynem_render_asset_info dynem_render_session_info(const dynem_render_session* s)
{
    dynem_render_asset_info info = {0};
    if (s && s->asset) dynem_render_asset_get_info(s->asset, &info);
    return info;
}
dynem_renderer* dynem_render_session_renderer(dynem_render_session* s) { return s ? s->renderer : NULL; }
const char* dynem_render_session_gl_info(const dynem_render_session* s) { return s ? s->info : ""; }

void dynem_render_session_close(dynem_render_session* s)
{
    if (!s) return;
    dynem_render_asset_destroy(s->asset);
    dynem_renderer_destroy(s->renderer);
    dynem_headless_destroy(s->headless);
    if (s->own_ctx) dynem_context_destroy(s->ctx);
    free(s);
}
