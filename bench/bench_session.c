/* bench_session.c — the session (include/dynem/session.h) as a host meets it.
 *
 * session.push.WxH: ms the caller's thread spends per pushed colour + depth frame (the
 * copy into the queue; the worker runs meanwhile), on synthetic frames of two sizes:
 * the ToF-like 224×172 point cloud with 320×240 NV21, and 640×480 for both.
 * session.latency: push of a depth frame to the published lighting, with the worker, over
 * the synthetic sweep (each frame pushed after the previous one was published, so the
 * figure is the work, not the queue); p99 beside the median. */
#include "bench.h"
#include "dynem/session.h"
#include "synth.h"

#include <sched.h>
#include <stdio.h>
#include <stdlib.h>

typedef struct sweep {
    dynem__synth* s;
    dynem__synth_frame* f;
    int n;
} sweep;

static int sweep_make(sweep* q, int frames, int depth_w, int depth_h, int colour_w, int colour_h)
{
    dynem__synth_desc sd = {.seed = 1, .frames = frames, .depth_width = depth_w, .depth_height = depth_h,
                            .colour_width = colour_w, .colour_height = colour_h};
    q->s = dynem__synth_create(&sd);
    q->f = calloc((size_t)frames, sizeof *q->f);
    q->n = frames;
    if (!q->s || !q->f) return 0;
    for (int i = 0; i < frames; ++i) {
        if (!dynem__synth_frame_alloc(q->s, &q->f[i])) return 0;
        dynem__synth_render(q->s, i, &q->f[i]);
    }
    return 1;
}

static void sweep_free(sweep* q)
{
    if (q->f)
        for (int i = 0; i < q->n; ++i) dynem__synth_frame_free(&q->f[i]);
    free(q->f);
    dynem__synth_destroy(q->s);
}

static dynem_context* context(void)
{
    static dynem_context* ctx; /* one for the run: the session needs one */
    if (!ctx) dynem_context_create(NULL, &ctx);
    return ctx;
}

static dynem_session* session_for(const sweep* q, int depth_w, int depth_h)
{
    dynem_session_desc d = {.struct_size = sizeof d,
                            .acquirer = {.struct_size = sizeof d.acquirer, .depth_width = depth_w, .depth_height = depth_h}};
    dynem__synth_origin(q->s, d.acquirer.origin);
    dynem_session* s = NULL;
    if (dynem_session_create(context(), &d, &s) != DYNEM_OK) fprintf(stderr, "bench session: %s\n", dynem_last_error());
    return s;
}

/* Frame i of the sweep, laps shifted in time so that the sequence runs on. */
static void frame_descs(const sweep* q, int i, dynem_colour_frame* c, dynem_depth_frame* d)
{
    const dynem__synth_frame* f = &q->f[i % q->n];
    dynem__synth_colour_desc(q->s, f, c);
    dynem__synth_depth_desc(f, d);
    double lap = (i / q->n) * q->n * 0.2;
    c->timestamp += lap, d->timestamp += lap;
}

static void bench_push(dynem_bench* b, int depth_w, int depth_h, int colour_w, int colour_h)
{
    sweep q = {0};
    dynem_session* s = NULL;
    if (!sweep_make(&q, 16, depth_w, depth_h, colour_w, colour_h) || !(s = session_for(&q, depth_w, depth_h))) {
        dynem_bench_skip(b, "could not make the synthetic frames or the session");
        sweep_free(&q);
        return;
    }
    dynem_bench_param(b, "depth_points", (double)depth_w * depth_h);
    dynem_bench_param(b, "colour_pixels", (double)colour_w * colour_h);
    dynem_bench_set_reps(b, 200, 8);
    int i = 0;
    while (dynem_bench_iterate(b)) {
        dynem_colour_frame c;
        dynem_depth_frame d;
        frame_descs(&q, i++, &c, &d);
        dynem_session_push_colour(s, &c);
        dynem_session_push_depth(s, &d);
    }
    dynem_session_stats st = {.struct_size = sizeof st};
    dynem_session_flush(s);
    dynem_session_stats_get(s, &st);
    dynem_bench_error(b, "depth_dropped_fraction", st.depth_pushed ? (double)st.depth_dropped / st.depth_pushed : 0);
    dynem_session_destroy(s);
    sweep_free(&q);
}

DYNEM_BENCH(session_push_tof, "session.push.224x172")
{
    bench_push(b, 224, 172, 320, 240);
}

DYNEM_BENCH(session_push_vga, "session.push.640x480")
{
    bench_push(b, 640, 480, 640, 480);
}

static int compare_doubles(const void* a, const void* b)
{
    double x = *(const double*)a, y = *(const double*)b;
    return (x > y) - (x < y);
}

static uint64_t published_version(dynem_session* s)
{
    dynem_session_lighting l = {.struct_size = sizeof l};
    return dynem_session_lighting_get(s, &l) == DYNEM_OK ? l.version : 0;
}

DYNEM_BENCH(session_latency, "session.latency")
{
    enum { FRAMES = 120 };
    sweep q = {0};
    dynem_session* s = NULL;
    if (!sweep_make(&q, FRAMES, 0, 0, 0, 0) || !(s = session_for(&q, 0, 0))) {
        dynem_bench_skip(b, "could not make the synthetic sweep or the session");
        sweep_free(&q);
        return;
    }
    dynem_bench_param(b, "frames", FRAMES);
    enum { PASSES = 3 };
    static double ms[PASSES * FRAMES];
    int n = 0;
    dynem_bench_set_reps(b, PASSES, 0);
    while (dynem_bench_iterate(b)) { /* each pass: the sweep through one session */
        for (int i = 0; i < FRAMES; ++i) {
            dynem_colour_frame c;
            dynem_depth_frame d;
            frame_descs(&q, i, &c, &d);
            dynem_session_push_colour(s, &c);
            dynem_session_flush(s); /* the colour frame is applied before the timing starts */
            uint64_t before = published_version(s);
            double t0 = dynem_bench_now_ms();
            dynem_session_push_depth(s, &d);
            while (published_version(s) == before) sched_yield(); /* a rejected frame publishes too */
            double t = dynem_bench_now_ms() - t0;
            dynem_bench_sample(b, "session.latency.frame", t);
            if (n < PASSES * FRAMES) ms[n++] = t;
        }
        dynem_session_reset(s);
        dynem_session_flush(s);
    }
    qsort(ms, (size_t)n, sizeof *ms, compare_doubles);
    dynem_bench_sample_error(b, "session.latency.frame", "p99_ms", ms[n ? (n * 99) / 100 : 0]);
    dynem_session_destroy(s);
    sweep_free(&q);
}
