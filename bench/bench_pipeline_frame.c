/* bench_pipeline_frame.c — pipeline.frame.<sequence>: the whole lighting pipeline per
 * depth frame as a host runs it, without rendering: a colour frame and a depth frame pushed
 * to a synchronous dynem_session (session.h: stages 1–6 in the acquirer, then the SH update
 * of an accepted frame — the full projection at the first one, then the incremental update
 * with its changed texels — at the session's default sh_level and 5 bands), timed around
 * the two pushes.
 *
 * pipeline.frame.<sequence>: wall ms per pushed depth frame (frame 0 left out: it
 *   allocates the EM and the projector), all pushed frames (a rejected one costs stages
 *   1–5 only); error fields p99_ms, the thread-CPU median and p99 (the pushes run on the
 *   caller's thread), minor page faults per frame (median; heap memory the frame gets
 *   from the kernel afresh), accepted_frames and the lighting error:
 *   irradiance_rel_rms_max / _median = the worst and the median accepted frame's relative
 *   RMS, over 2000 Fibonacci normals and three channels, of the irradiance of the
 *   session's published coefficients against the exact full-resolution projection with
 *   fill (level 1, default fill radius) of the session's own EM after that frame (untimed;
 *   one reference projector, reused, so the timed pushes see no extra heap churn).
 * pipeline.frame.<sequence>.thread_cpu: thread CPU ms per frame.
 * pipeline.frame.<sequence>.<stage>: the session's stage times (dynem_session_lighting
 *   stage_ms: rgbd … envmap, sh) of the frames that reached the stage, with p99_ms.
 *
 * Sequences: 7scenes (the 50 Kinect frames of ../shared/data/rgbd/7scenes from frame 150,
 * 640×480 points of every pixel + 640×480 RGBA8, origin 1 m in front of the first camera,
 * as acquire.frame.7scenes and `dynem replay`; skipped when absent; goal ≤ 5 ms median),
 * synthetic (acquire.frame's sweep: seed 1, 240 frames with exposure/WB drift, 224×172
 * depth, goal ≤ 2.5 ms median), 640x480 (the same sweep with a 640×480 depth sensor and
 * colour camera, as acquire.frame.640x480). Frames are decoded / rendered and turned into
 * points outside the timed region, one at a time. Results: bench/results/pipeline_frame.md. */
#include "bench.h"
#include "bench_results.h"
#include "dynem/session.h"
#include "bench_sources.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>

enum { BANDS = 5, SCENES_FIRST = 150, SCENES_FRAMES = 50, SWEEP_FRAMES = 240 };
enum { STAGES = DYNEM_SESSION_STAGE_COUNT };

static double thread_cpu_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static long thread_minor_faults(void)
{
    struct rusage ru;
    return getrusage(RUSAGE_THREAD, &ru) == 0 ? ru.ru_minflt : 0;
}

/* ---- one sequence through a session ------------------------------------------------ */

typedef struct frame_log {
    int n, accepted, failures;
    double *wall, *cpu, *faults, *err, *stage[STAGES];
    int nerr, nstage[STAGES];
} frame_log;

static int log_make(frame_log* l, int frames)
{
    *l = (frame_log){0};
    double* all = calloc((size_t)frames * (4 + STAGES), sizeof *all);
    if (!all) return 0;
    l->wall = all, l->cpu = all + frames, l->faults = all + 2 * frames, l->err = all + 3 * frames;
    for (int k = 0; k < STAGES; ++k) l->stage[k] = all + (size_t)frames * (4 + k);
    return 1;
}

/* Quantile q of n values, on a copy (dynem_bench_quantile sorts in place). */
static double quantile(const double* v, int n, double q)
{
    double* c = malloc(sizeof(double) * (n > 0 ? n : 1));
    if (!c) return NAN;
    memcpy(c, v, sizeof(double) * (n > 0 ? n : 0));
    double r = dynem_bench_quantile(c, n, q);
    free(c);
    return r;
}

/* The irradiance error of the session's lighting against the exact projection of its EM. */
static int lighting_error(const dynem_session* s, dynem_sh_projector* ref, const dynem_session_lighting* l,
                          const float* normals, float* E, float* Eref, double* err)
{
    dynem_em_view em;
    float c[BANDS * BANDS][3];
    if (dynem_acquirer_em(dynem_session_acquirer(s), &em) || dynem_sh_projector_project(ref, &em, c) ||
        dynem_sh_irradiance_batch(BANDS, (const float(*)[3])c, DYNEM_BENCH_NORMALS, normals, Eref) ||
        dynem_sh_irradiance_batch(BANDS, (const float(*)[3])l->sh, DYNEM_BENCH_NORMALS, normals, E))
        return 0;
    *err = dynem_bench_irradiance_rel_rms(E, Eref);
    return 1;
}

static int run_sequence(dynem_bench_source* q, frame_log* l)
{
    dynem_context* ctx = NULL;
    dynem_session* s = NULL;
    dynem_sh_projector* ref = NULL;
    float* buf = malloc(sizeof(float) * 3 * DYNEM_BENCH_NORMALS * 3);
    dynem_session_desc sd = {.struct_size = sizeof sd, .bands = BANDS, .synchronous = 1,
                             .acquirer = {.struct_size = sizeof sd.acquirer, .depth_width = q->depth_w,
                                          .depth_height = q->depth_h}};
    int ok = buf && log_make(l, q->frames) && dynem_bench_source_origin(q, sd.acquirer.origin) &&
             dynem_context_create(NULL, &ctx) == DYNEM_OK && dynem_session_create(ctx, &sd, &s) == DYNEM_OK;
    float *normals = buf, *E = buf + 3 * DYNEM_BENCH_NORMALS, *Eref = buf + 6 * DYNEM_BENCH_NORMALS;
    if (ok) dynem_bench_fibonacci_normals(normals);
    for (int i = 0; ok && i < q->frames; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame d;
        if (!dynem_bench_source_frame(q, i, &c, &d)) { /* untimed: decoding, rendering, points */
            l->failures++;
            continue;
        }
        const long f0 = thread_minor_faults();
        const double c0 = thread_cpu_ms(), t0 = dynem_bench_now_ms();
        dynem_status st = dynem_session_push_colour(s, &c);
        if (st == DYNEM_OK) st = dynem_session_push_depth(s, &d);
        const double wall = dynem_bench_now_ms() - t0, cpu = thread_cpu_ms() - c0;
        const long faults = thread_minor_faults() - f0;
        dynem_session_lighting lt = {.struct_size = sizeof lt};
        if (st != DYNEM_OK || dynem_session_lighting_get(s, &lt) != DYNEM_OK) {
            l->failures++;
            continue;
        }
        l->accepted += lt.stats.accepted != 0;
        if (i == 0) continue; /* allocates the EM and the projector */
        l->wall[l->n] = wall, l->cpu[l->n] = cpu, l->faults[l->n] = (double)faults, l->n++;
        for (int k = 0; k < STAGES; ++k)
            if (lt.stage_ms[k] > 0) l->stage[k][l->nstage[k]++] = lt.stage_ms[k];
        if (!lt.stats.accepted) continue;
        if (!ref) {
            dynem_em_view em;
            dynem_acquirer_em(dynem_session_acquirer(s), &em);
            dynem_sh_projector_desc pd = {.struct_size = sizeof pd, .width = em.width, .height = em.height,
                                          .bands = BANDS, .level = 1};
            if (dynem_sh_projector_create(&pd, &ref) != DYNEM_OK) ok = 0;
        }
        if (ok && lighting_error(s, ref, &lt, normals, E, Eref, &l->err[l->nerr])) l->nerr++;
    }
    dynem_sh_projector_destroy(ref);
    dynem_session_destroy(s);
    dynem_context_destroy(ctx);
    free(buf);
    return ok && l->n > 0;
}

static void report(dynem_bench* b, const char* entry, const frame_log* l, double goal_ms)
{
    char name[128];
    for (int i = 0; i < l->n; ++i) dynem_bench_sample(b, entry, l->wall[i]);
    dynem_bench_sample_error(b, entry, "p99_ms", quantile(l->wall, l->n, 0.99));
    dynem_bench_sample_error(b, entry, "thread_cpu_median_ms", quantile(l->cpu, l->n, 0.5));
    dynem_bench_sample_error(b, entry, "thread_cpu_p99_ms", quantile(l->cpu, l->n, 0.99));
    dynem_bench_sample_error(b, entry, "page_faults_median", quantile(l->faults, l->n, 0.5));
    dynem_bench_sample_error(b, entry, "accepted_frames", l->accepted);
    dynem_bench_sample_error(b, entry, "failures", l->failures);
    if (l->nerr) {
        dynem_bench_sample_error(b, entry, "irradiance_rel_rms_max", quantile(l->err, l->nerr, 1.0));
        dynem_bench_sample_error(b, entry, "irradiance_rel_rms_median", quantile(l->err, l->nerr, 0.5));
    }
    snprintf(name, sizeof name, "%s.thread_cpu", entry);
    for (int i = 0; i < l->n; ++i) dynem_bench_sample(b, name, l->cpu[i]);
    dynem_bench_sample_error(b, name, "p99_ms", quantile(l->cpu, l->n, 0.99));
    for (int k = 0; k < STAGES; ++k) {
        snprintf(name, sizeof name, "%s.%s", entry, dynem_session_stage_name(k));
        for (int i = 0; i < l->nstage[k]; ++i) dynem_bench_sample(b, name, l->stage[k][i]);
        dynem_bench_sample_error(b, name, "p99_ms", quantile(l->stage[k], l->nstage[k], 0.99));
    }
    dynem_bench_param(b, "goal_median_ms", goal_ms);
}

static void bench_sequence(dynem_bench* b, const char* entry, dynem_bench_source* q, int made, const char* absent, double goal)
{
    dynem_bench_set_reps(b, 1, 0);
    frame_log l = {0};
    if (!made) {
        dynem_bench_skip(b, absent);
    } else if (!run_sequence(q, &l)) {
        dynem_bench_skip(b, "setup failed (a frame did not load, or out of memory)");
    } else {
        dynem_bench_param(b, "frames", q->frames);
        dynem_bench_param(b, "depth_width", q->depth_w);
        dynem_bench_param(b, "depth_height", q->depth_h);
        dynem_bench_param(b, "bands", BANDS);
        dynem_bench_param(b, "sh_level", DYNEM_SH_LEVEL_DEFAULT);
        report(b, entry, &l, goal);
    }
    free(l.wall);
    dynem_bench_source_free(q);
}

DYNEM_BENCH(pipeline_frame_7scenes, "pipeline.frame.7scenes")
{
    dynem_bench_source q = {0};
    int made = dynem_bench_source_scenes(&q, SCENES_FIRST, SCENES_FRAMES);
    bench_sequence(b, "pipeline.frame.7scenes", &q, made,
                   "skipped: the 7-Scenes frames (../shared/data/rgbd/7scenes) are absent", 5.0);
}

DYNEM_BENCH(pipeline_frame_synthetic, "pipeline.frame.synthetic")
{
    dynem_bench_source q = {0};
    int made = dynem_bench_source_synth(&q, SWEEP_FRAMES, 0, 0, 0, 0, 0);
    bench_sequence(b, "pipeline.frame.synthetic", &q, made, "setup failed (out of memory?)", 2.5);
}

DYNEM_BENCH(pipeline_frame_640x480, "pipeline.frame.640x480")
{
    dynem_bench_source q = {0};
    int made = dynem_bench_source_synth(&q, SWEEP_FRAMES, 0, 640, 480, 640, 480);
    bench_sequence(b, "pipeline.frame.640x480", &q, made, "setup failed (out of memory?)", 5.0);
}
