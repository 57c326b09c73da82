/* bench_engine.c — the engine path as an AR app's main thread meets it.
 *
 * engine.push.arcore: ms per pushed camera image + depth image with the worker running,
 * in the formats ARCore gives them: a 640×480 YUV_420_888 CPU image (chroma pixel stride
 * 2, U and V views into one interleaved plane) and a 160×120 DEPTH16 image (millimetres)
 * with its 8-bit confidence image; the acquirer works at 160×120.
 * engine.push.arkit: the same with ARKit's sizes: a 1920×1440 bi-planar image (CbCr
 * interleaved) and 256×192 float32 metres with ARConfidenceLevel 0/1/2.
 * The pictures are the synthetic room's (tests/support/synth.h), its point clouds
 * rasterised into depth images, so the worker does real work while the main thread pushes. */
#include "bench.h"
#include "dynem/session.h"
#include "synth.h"
#include "fake_unity.h"
#include "headless.h"
#include "meshgen.h"
#include "dynem/asset.h"
#include "dynem/bake.h"
#include "dynem/unity.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

enum { ENGINE_FRAMES = 16 };

typedef struct engine_frames {
    dynem__synth* s;
    dynem__synth_frame f[ENGINE_FRAMES];
    int count;                        /* frames rendered (≤ ENGINE_FRAMES), replayed in laps */
    void* depth[ENGINE_FRAMES];       /* uint16 mm or float m, dw × dh */
    uint8_t* confidence[ENGINE_FRAMES];
    int dw, dh, cw, ch;
    int arkit;                        /* float32 + levels; else DEPTH16 + 0–255 */
} engine_frames;

/* The synthetic point cloud as the depth image a device would give: each point at its
 * nearest pixel (pinhole), the nearest point kept. */
static void rasterise(const dynem__synth_frame* f, int w, int h, int arkit, void* depth, uint8_t* conf)
{
    float* z = malloc(sizeof(float) * (size_t)w * h);
    if (!z) return;
    for (int i = 0; i < w * h; ++i) z[i] = INFINITY;
    memset(conf, 0, (size_t)w * h);
    const dynem_intrinsics* k = &f->depth_k;
    for (uint32_t i = 0; i < f->point_count; ++i) {
        const float* p = &f->points[4 * i];
        if (!(p[2] > 0)) continue;
        long u = lrintf(k->fx * p[0] / p[2] + k->cx), v = lrintf(k->fy * p[1] / p[2] + k->cy);
        if (u < 0 || v < 0 || u >= w || v >= h || p[2] >= z[v * w + u]) continue;
        z[v * w + u] = p[2];
        conf[v * w + u] = arkit ? (uint8_t)(p[3] >= 0.7f ? 2 : p[3] >= 0.4f ? 1 : 0) : (uint8_t)lrintf(255 * p[3]);
    }
    for (int i = 0; i < w * h; ++i) {
        bool measured = isfinite(z[i]);
        if (arkit) ((float*)depth)[i] = measured ? z[i] : 0.0f;
        else ((uint16_t*)depth)[i] = measured ? (uint16_t)fminf(65535.0f, lrintf(z[i] * 1000.0f)) : 0;
    }
    free(z);
}

static void frames_free(engine_frames* q)
{
    for (int i = 0; i < q->count; ++i) {
        if (q->s) dynem__synth_frame_free(&q->f[i]);
        free(q->depth[i]), free(q->confidence[i]);
    }
    dynem__synth_destroy(q->s);
}

/* count frames of the synthetic room (its colour frames are ray-cast: 1920×1440 ones cost
 * seconds each on this machine, so the large sizes render fewer and replay them). */
static int frames_make(engine_frames* q, int count, int dw, int dh, int cw, int ch, int arkit)
{
    *q = (engine_frames){.dw = dw, .dh = dh, .cw = cw, .ch = ch, .arkit = arkit, .count = count};
    dynem__synth_desc sd = {.seed = 1, .frames = ENGINE_FRAMES, .depth_width = dw, .depth_height = dh,
                            .colour_width = cw, .colour_height = ch};
    if (!(q->s = dynem__synth_create(&sd))) return 0;
    for (int i = 0; i < count; ++i) {
        q->depth[i] = malloc((size_t)dw * dh * (arkit ? 4 : 2));
        q->confidence[i] = malloc((size_t)dw * dh);
        if (!dynem__synth_frame_alloc(q->s, &q->f[i]) || !q->depth[i] || !q->confidence[i]) return 0;
        dynem__synth_render(q->s, i, &q->f[i]);
        rasterise(&q->f[i], dw, dh, arkit, q->depth[i], q->confidence[i]);
    }
    return 1;
}

/* Frame i as the SDK hands it over: YUV_420_888 views into the NV21 buffer (V first, U
 * one byte later, pixel stride 2) and the depth image; laps shifted in time. */
static void frame_descs(const engine_frames* q, int i, dynem_colour_frame* c, dynem_depth_image* d)
{
    const dynem__synth_frame* f = &q->f[i % q->count];
    double lap = (i / q->count) * q->count * 0.2;
    const uint8_t* vu = f->nv21 + (size_t)q->cw * q->ch;
    *c = (dynem_colour_frame){.struct_size = sizeof *c, .format = DYNEM_PIXEL_YUV420,
                              .camera = {.width = q->cw, .height = q->ch, .intrinsics = f->colour_k},
                              .planes = {f->nv21, vu + 1, vu}, .strides = {q->cw, q->cw, q->cw},
                              .chroma_pixel_stride = 2, .timestamp = f->colour_time + lap};
    memcpy(c->camera.pose, f->colour_pose, sizeof c->camera.pose);
    *d = (dynem_depth_image){.struct_size = sizeof *d,
                             .format = q->arkit ? DYNEM_DEPTH_FLOAT32 : DYNEM_DEPTH_UINT16,
                             .camera = {.width = q->dw, .height = q->dh, .intrinsics = f->depth_k},
                             .depth = q->depth[i % q->count],
                             .confidence_format = q->arkit ? DYNEM_CONFIDENCE_LEVELS : DYNEM_CONFIDENCE_UINT8,
                             .confidence = q->confidence[i % q->count], .timestamp = f->depth_time + lap};
    d->camera.intrinsics.distortion_count = 0; /* depth images are pinhole */
    memcpy(d->camera.pose, f->depth_pose, sizeof d->camera.pose);
}

static dynem_session* engine_session(const engine_frames* q)
{
    static dynem_context* ctx; /* one for the run */
    if (!ctx && dynem_context_create(NULL, &ctx) != DYNEM_OK) return NULL;
    dynem_session_desc d = {.struct_size = sizeof d,
                            .acquirer = {.struct_size = sizeof d.acquirer, .depth_width = q->dw, .depth_height = q->dh,
                                         .confidence_threshold = q->arkit ? 0.5f : 0.0f},
                            .bands = 3};
    dynem__synth_origin(q->s, d.acquirer.origin);
    dynem_session* s = NULL;
    if (dynem_session_create(ctx, &d, &s) != DYNEM_OK) fprintf(stderr, "bench engine: %s\n", dynem_last_error());
    return s;
}

enum { PUSH_FRAMES = 120, PUSH_WARMUP = 16 }; /* 4 s at the camera's 30 Hz, after 0.5 s */
#define PUSH_PERIOD_MS (1000.0 / 30.0)

/* One paced sequence: a camera image and a depth image every 33 ms, as an SDK's frame
 * callback gives them; only the two push calls are timed (sample `name`). */
static void paced_pushes(dynem_bench* b, const char* name, int count, int dw, int dh, int cw, int ch, int arkit)
{
    engine_frames q;
    dynem_session* s = NULL;
    if (!frames_make(&q, count, dw, dh, cw, ch, arkit) || !(s = engine_session(&q))) {
        fprintf(stderr, "bench %s: could not make the synthetic frames or the session\n", name);
        frames_free(&q);
        return;
    }
    static double ms[PUSH_FRAMES];
    int refused = 0;
    double next = dynem_bench_now_ms();
    for (int i = -PUSH_WARMUP; i < PUSH_FRAMES; ++i) { /* the warm-up fills the queue's buffers */
        dynem_colour_frame c;
        dynem_depth_image d;
        frame_descs(&q, i + PUSH_WARMUP, &c, &d);
        while (dynem_bench_now_ms() < next) usleep(200);
        next += PUSH_PERIOD_MS;
        double t0 = dynem_bench_now_ms();
        refused += dynem_session_push_colour(s, &c) != DYNEM_OK;
        refused += dynem_session_push_depth_image(s, &d) != DYNEM_OK;
        if (i < 0) continue;
        ms[i] = dynem_bench_now_ms() - t0;
        dynem_bench_sample(b, name, ms[i]);
    }
    dynem_session_stats st = {.struct_size = sizeof st};
    dynem_session_flush(s);
    dynem_session_stats_get(s, &st);
    dynem_bench_sample_error(b, name, "p99_ms", dynem_bench_quantile(ms, PUSH_FRAMES, 0.99));
    dynem_bench_sample_error(b, name, "refused_pushes", refused);
    dynem_bench_sample_error(b, name, "depth_dropped_fraction",
                             st.depth_pushed ? (double)st.depth_dropped / st.depth_pushed : 0);
    dynem_bench_sample_error(b, name, "accepted_fraction",
                             st.depth_processed ? (double)st.depth_accepted / st.depth_processed : 0);
    dynem_session_destroy(s);
    frames_free(&q);
}

/* The entry's own time is the whole paced run (both sequences); the figures are its
 * samples: engine.push.arcore and engine.push.arkit, ms per camera + depth push. */
DYNEM_BENCH(engine_push, "engine.push")
{
    dynem_bench_param_str(b, "arcore", "640x480 YUV420 (pixel stride 2) + 160x120 DEPTH16 mm + uint8 confidence");
    dynem_bench_param_str(b, "arkit", "1920x1440 YUV420 (pixel stride 2) + 256x192 float32 m + levels");
    dynem_bench_param(b, "rate_hz", 30);
    dynem_bench_set_reps(b, 1, 0);
    while (dynem_bench_iterate(b)) {
        paced_pushes(b, "engine.push.arcore", 16, 160, 120, 640, 480, 0);
        paced_pushes(b, "engine.push.arkit", 4, 256, 192, 1920, 1440, 1);
    }
}

/* ---- engine.render_event -------------------------------------------------------------- */
/* ms per Unity DRAW event (the plugin's render-event callback, as GL.IssuePluginEvent runs
 * it: the draw data copied under the lock, Unity → dynem frame conversion, the session's
 * snapshot copy, the draw, GL state saved and restored), each followed by glFinish, on
 * llvmpipe at 1280×720. What the plugin adds: the event against dynem_render_asset_draw
 * of the same frame with the same lighting (the renderer alone), in pairs on the same
 * context, the order alternating from pair to pair; error.beyond_draw_ms = the median of
 * the pairs' differences to glFinish, beyond_draw_cpu_ms = the same until each call
 * returned (llvmpipe does much of its work inside the draw calls, so neither side is
 * small; the difference is the plugin's share). engine.render_event.renderer has the
 * renderer's own figures. */

enum { EVENT_W = 1280, EVENT_H = 720, EVENT_REPS = 101 };

/* The bunny (data dir) or an icosphere, baked with a shadow plane into a temporary .glb. */
static int bake_event_asset(dynem_context* ctx, char* path, size_t n, const char** name)
{
    char src[1024];
    snprintf(src, sizeof src, "%s/meshes/bunny.glb", dynem_bench_data_dir());
    dynem_asset* a = NULL;
    dynem_bake_result* r = NULL;
    *name = "bunny.glb";
    if (dynem_asset_load(ctx, src, NULL, &a) != DYNEM_OK) {
        *name = "icosphere (no bunny.glb)";
        if (dynem__meshgen(ctx, "sphere", 4, &a) != DYNEM_OK) return -1;
    }
    snprintf(path, n, "/tmp/dynem_bench_event_XXXXXX");
    int fd = mkstemp(path);
    if (fd >= 0) close(fd);
    dynem_bake_desc bd = {.bands = 3, .rays = 64, .plane_resolution = 32, .seed = 1};
    int ok = fd >= 0 && dynem_bake(ctx, a, &bd, &r) == DYNEM_OK && dynem_bake_write_glb(ctx, a, r, path) == DYNEM_OK;
    dynem_bake_result_free(r);
    dynem_asset_free(a);
    return ok ? 0 : -1;
}

/* A camera 3 units in front of the asset's bounds centre, Unity conventions: the plugin
 * turns view · S, S · model into the dynem world (dynem/unity.h). */
static dynem_unity_draw event_draw(const float centre[3], float radius)
{
    dynem_unity_draw d = {.struct_size = sizeof d, .viewport = {0, 0, EVENT_W, EVENT_H}};
    float f = 1.0f / tanf(0.5f * 0.87f), aspect = (float)EVENT_W / EVENT_H, zn = 0.05f, zf = 50.0f;
    float proj[16] = {f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (zf + zn) / (zn - zf), -1, 0, 0, 2 * zf * zn / (zn - zf), 0};
    /* Unity eye looks down −z; the object's centre (Unity z = −centre z) 3 radii ahead */
    float view[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, -centre[0], -centre[1], centre[2] - 3.0f * radius, 1};
    /* the baked glTF's axes → Unity world mirror (dynem/unity.h FRAMES): S, the object's
     * axes being the dynem world's (S · S = identity after the plugin's conversion) */
    float model[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1};
    memcpy(d.projection, proj, sizeof proj), memcpy(d.view, view, sizeof view), memcpy(d.model, model, sizeof model);
    return d;
}

/* The renderer's frame the plugin makes from d: view · S, S · model. */
static dynem_render_frame_desc event_reference(const dynem_unity_draw* d)
{
    dynem_render_frame_desc fd = {.struct_size = sizeof fd, .camera = {.width = EVENT_W, .height = EVENT_H}};
    memcpy(fd.view, d->view, sizeof fd.view), memcpy(fd.model, d->model, sizeof fd.model);
    memcpy(fd.projection, d->projection, sizeof fd.projection), memcpy(fd.viewport, d->viewport, sizeof fd.viewport);
    for (int c = 0; c < 4; ++c) fd.model[4 * c + 2] = -fd.model[4 * c + 2]; /* S · model: row z negated */
    for (int r = 0; r < 4; ++r) fd.view[8 + r] = -fd.view[8 + r];           /* view · S: column z negated */
    return fd;
}

typedef struct event_rig {
    dynem_headless* h;
    dynem_context* ctx;
    dynem_renderer* renderer;
    dynem_render_asset* asset;
    engine_frames q;
    dynem_session* session;
    dynem__unity_plugin plugin;
    char path[64];
    const char* mesh;
} event_rig;

/* GL context, renderer, the baked asset, a synchronous session with a few frames in, and
 * the plugin loaded as Unity would (OpenGLES30), its GL resources made by CREATE. */
static const char* event_rig_make(event_rig* g)
{
    static char why[512];
    if (dynem_headless_create(EVENT_W, EVENT_H, &g->h, why, sizeof why)) return why;
    dynem_renderer_desc rd = {.get_proc_address = dynem_headless_get_proc, .loader_user_data = g->h};
    if (dynem_context_create(NULL, &g->ctx) != DYNEM_OK || dynem_renderer_create(g->ctx, &rd, &g->renderer) != DYNEM_OK)
        return snprintf(why, sizeof why, "renderer set-up failed: %s", dynem_last_error()), why;
    if (bake_event_asset(g->ctx, g->path, sizeof g->path, &g->mesh)) return "could not bake the asset";
    dynem_render_asset_desc ad = {.path = g->path};
    if (dynem_render_asset_load(g->renderer, &ad, &g->asset) != DYNEM_OK) return "could not load the baked asset";
    if (!frames_make(&g->q, ENGINE_FRAMES, 160, 120, 640, 480, 0)) return "could not make the synthetic frames";
    dynem_session_desc sd = {.struct_size = sizeof sd, .bands = 3, .synchronous = 1,
                             .acquirer = {.struct_size = sizeof sd.acquirer, .depth_width = 160, .depth_height = 120}};
    dynem__synth_origin(g->q.s, sd.acquirer.origin);
    if (dynem_session_create(g->ctx, &sd, &g->session) != DYNEM_OK) return "could not make the session";
    for (int i = 0; i < ENGINE_FRAMES; ++i) {
        dynem_colour_frame c;
        dynem_depth_image d;
        frame_descs(&g->q, i, &c, &d);
        dynem_session_push_colour(g->session, &c);
        dynem_session_push_depth_image(g->session, &d);
    }
    /* the library this process already links, by its soname, as Unity dlopens it */
    if (dynem__unity_plugin_open("libdynem.so.0", &g->plugin, why, sizeof why)) return why;
    dynem__unity_plugin_load_as(&g->plugin, DYNEM_UNITY_RENDERER_OPENGLES30, 100);
    g->plugin.set_logger(dynem__fake_unity_log, NULL);
    if (g->plugin.set_session(g->session) != DYNEM_OK || g->plugin.set_asset_path(g->path) != DYNEM_OK)
        return "plugin set-up failed";
    dynem__unity_plugin_event(&g->plugin, DYNEM_UNITY_EVENT_CREATE);
    return dynem__fake_unity_state()->log_count ? dynem__fake_unity_state()->log_last : NULL;
}

static void event_rig_free(event_rig* g)
{
    if (g->plugin.library) {
        dynem__unity_plugin_event(&g->plugin, DYNEM_UNITY_EVENT_RELEASE);
        g->plugin.set_session(NULL);
        g->plugin.unload();
        dynem__unity_plugin_close(&g->plugin);
    }
    dynem_session_destroy(g->session);
    frames_free(&g->q);
    dynem_render_asset_destroy(g->asset);
    dynem_renderer_destroy(g->renderer);
    dynem_context_destroy(g->ctx);
    dynem_headless_destroy(g->h);
    if (g->path[0]) unlink(g->path);
}

/* One DRAW event: ms until the callback returned (the CPU side: what the render thread
 * spends) and until glFinish returned (*total). */
static double time_event(event_rig* g, double* total)
{
    double t0 = dynem_bench_now_ms();
    dynem__unity_plugin_event(&g->plugin, DYNEM_UNITY_EVENT_DRAW);
    double submitted = dynem_bench_now_ms();
    dynem_headless_finish(g->h);
    *total = dynem_bench_now_ms() - t0;
    return submitted - t0;
}

/* The renderer alone: fd already carries the snapshot's lighting. */
static double time_draw(event_rig* g, const dynem_render_frame_desc* fd, double* total)
{
    double t0 = dynem_bench_now_ms();
    dynem_status st = dynem_render_asset_draw(g->renderer, g->asset, fd);
    double submitted = dynem_bench_now_ms();
    dynem_headless_finish(g->h);
    *total = dynem_bench_now_ms() - t0;
    return st == DYNEM_OK ? submitted - t0 : NAN;
}

/* glClear to black through the context's own loader (the bench has no GL table). */
static void clear_black(event_rig* g)
{
    void (*clear_color)(float, float, float, float) = (void (*)(float, float, float, float))dynem_headless_get_proc("glClearColor", g->h);
    void (*clear)(unsigned) = (void (*)(unsigned))dynem_headless_get_proc("glClear", g->h);
    if (!clear_color || !clear) return;
    clear_color(0, 0, 0, 1);
    clear(0x00004000u | 0x00000100u); /* GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT */
}

/* Pixels that differ between the event's frame and the direct draw's (same cleared target). */
static double pixels_differ(event_rig* g, const dynem_render_frame_desc* fd)
{
    size_t n = (size_t)EVENT_W * EVENT_H * 4, differ = 0;
    uint8_t *a = malloc(n), *b = malloc(n);
    if (!a || !b) return free(a), free(b), NAN;
    clear_black(g);
    dynem__unity_plugin_event(&g->plugin, DYNEM_UNITY_EVENT_DRAW);
    dynem_headless_read_rgba(g->h, a);
    clear_black(g);
    dynem_render_asset_draw(g->renderer, g->asset, fd);
    dynem_headless_read_rgba(g->h, b);
    for (size_t i = 0; i < n; i += 4) differ += memcmp(a + i, b + i, 4) != 0;
    free(a), free(b);
    return (double)differ;
}

DYNEM_BENCH(engine_render_event, "engine.render_event")
{
    event_rig g;
    memset(&g, 0, sizeof g);
    const char* problem = event_rig_make(&g);
    if (problem) {
        dynem_bench_skip(b, problem);
        event_rig_free(&g);
        return;
    }
    dynem_render_asset_info info;
    memset(&info, 0, sizeof info);
    dynem_render_asset_get_info(g.asset, &info);
    float centre[3], radius = 0;
    for (int k = 0; k < 3; ++k) {
        centre[k] = 0.5f * (info.bounds_min[k] + info.bounds_max[k]);
        radius = fmaxf(radius, 0.5f * (info.bounds_max[k] - info.bounds_min[k]));
    }
    dynem_unity_draw d = event_draw(centre, radius);
    dynem_render_frame_desc fd = event_reference(&d);
    dynem_session_lighting l = {.struct_size = sizeof l};
    dynem_session_lighting_get(g.session, &l); /* the lighting the event's draw uses */
    fd.sh_bands = l.bands, fd.sh = (const float(*)[3])l.sh, fd.shade_bands = l.shade_bands, fd.correction = l.correction;
    g.plugin.set_draw(&d);
    dynem_bench_param(b, "width", EVENT_W);
    dynem_bench_param(b, "height", EVENT_H);
    dynem_bench_param_str(b, "mesh", g.mesh);
    static double beyond[EVENT_REPS], beyond_cpu[EVENT_REPS], event_cpu[EVENT_REPS];
    double event_ms, draw_ms, draw_cpu;
    for (int i = 0; i < 5; ++i) time_event(&g, &event_ms), time_draw(&g, &fd, &draw_ms); /* JIT warm-up */
    dynem_bench_set_reps(b, EVENT_REPS, 0);
    while (dynem_bench_iterate(b)) { /* the entry: one DRAW event and its glFinish */
        dynem__unity_plugin_event(&g.plugin, DYNEM_UNITY_EVENT_DRAW);
        dynem_headless_finish(g.h);
    }
    for (int n = 0; n < EVENT_REPS; ++n) { /* then pairs, the order alternating */
        if (n % 2) draw_cpu = time_draw(&g, &fd, &draw_ms), event_cpu[n] = time_event(&g, &event_ms);
        else event_cpu[n] = time_event(&g, &event_ms), draw_cpu = time_draw(&g, &fd, &draw_ms);
        beyond[n] = event_ms - draw_ms, beyond_cpu[n] = event_cpu[n] - draw_cpu;
        dynem_bench_sample(b, "engine.render_event.renderer", draw_ms);
    }
    dynem_bench_error(b, "beyond_draw_ms", dynem_bench_median(beyond, EVENT_REPS));
    dynem_bench_error(b, "beyond_draw_cpu_ms", dynem_bench_median(beyond_cpu, EVENT_REPS));
    dynem_bench_error(b, "event_cpu_ms", dynem_bench_median(event_cpu, EVENT_REPS));
    dynem_bench_error(b, "pixels_differ", pixels_differ(&g, &fd));
    dynem_bench_error(b, "plugin_log_lines", dynem__fake_unity_state()->log_count);
    event_rig_free(&g);
}
