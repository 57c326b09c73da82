/* bench_replay.c — replay.synthetic: the whole pipeline per depth frame as `dynem replay
 * --mesh` runs it (colour + depth pushed to a synchronous dynem_session → stages 1–6 →
 * incremental SH → render over the camera image, read back; tools/replay_stages.c), on
 * the synthetic room with a viewing phase; the object is
 * the procedural ~35k-vertex "blob" with analytic transfer (no bake in the bench).
 * replay.synthetic: wall ms per frame (the first WARMUP frames left out: they allocate and
 * JIT-compile the first shaders); .acquire: the acquirer's stages 1–6 (the session's stage
 * times); .sh: the SH update per accepted frame; .render: ms per rendered frame
 * (background upload, plane, object, read-back), also split into .render.sweep (the
 * room sweep: the object mostly out of view) and .render.view (the last VIEW_FRAMES: the
 * device looks at the object), whose costs differ by ~3× (a median over both is the
 * edge of one group). Error: irradiance_rel_rms_max / _median, the lighting error of the
 * session's published coefficients against the exact full-resolution projection with fill
 * of its EM (as pipeline.frame.*; untimed), and page_faults_median per frame.
 *
 * Heap policy: glibc's default trims the top of the heap whenever more than 128 KiB is
 * free there, and raises that threshold only after the process frees a large mmapped
 * block. llvmpipe's per-frame binning memory (several MB while the object is in view) is
 * freed at the end of each frame, so a process with a fresh heap (this entry alone, or
 * `dynem replay`) gives it back to the kernel and faults it in again every frame: ~1900–
 * 3800 page faults, +20–35 ms a view frame (bench/results/pipeline_frame.md), while
 * inside the whole bench the earlier entries' large frees had already raised the
 * thresholds. The entry therefore pins the policy that glibc's own rule reaches after a
 * large free (mmap threshold 32 MiB, trim threshold 2× that) before it starts, so alone
 * and in the whole bench it measures the same thing: the render's work, not the kernel's
 * zeroing of pages (the policy then stays for the entries after it in the process, as
 * the raised thresholds did before). DYNEM_BENCH_REPLAY_GLIBC_DEFAULT=1 keeps glibc's policy as the process
 * has it (to see the other figure); DYNEM_BENCH_REPLAY_TRACE=1 prints every frame. */
#include "bench.h"
#include "bench_results.h"
#include "headless.h"
#include "replay_stages.h"
#include "synth.h"

#include <malloc.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>

#define FRAMES 60
#define VIEW_FRAMES 30
#define WARMUP 4
#define BANDS 5

static long minor_faults(void)
{
    struct rusage ru;
    return getrusage(RUSAGE_SELF, &ru) == 0 ? ru.ru_minflt : 0;
}

/* The session's lighting error after an accepted frame (untimed), into *err. */
static int lighting_error(replay_stages* rs, dynem_sh_projector** ref, const float* normals, float* E, float* Eref,
                          double* err)
{
    dynem_session_lighting l = {.struct_size = sizeof l};
    dynem_em_view em;
    float c[BANDS * BANDS][3];
    if (dynem_session_lighting_get(replay_stages_session(rs), &l) || l.bands != BANDS ||
        dynem_acquirer_em(replay_stages_acquirer(rs), &em))
        return 0;
    if (!*ref) { /* one reference projector, reused: no heap churn between the timed frames */
        dynem_sh_projector_desc pd = {.struct_size = sizeof pd, .width = em.width, .height = em.height,
                                      .bands = BANDS, .level = 1};
        if (dynem_sh_projector_create(&pd, ref) != DYNEM_OK) return 0;
    }
    if (dynem_sh_projector_project(*ref, &em, c) ||
        dynem_sh_irradiance_batch(BANDS, (const float(*)[3])c, DYNEM_BENCH_NORMALS, normals, Eref) ||
        dynem_sh_irradiance_batch(BANDS, (const float(*)[3])l.sh, DYNEM_BENCH_NORMALS, normals, E))
        return 0;
    *err = dynem_bench_irradiance_rel_rms(E, Eref);
    return 1;
}

DYNEM_BENCH(replay_synthetic, "replay.synthetic")
{
    dynem__synth_desc sd = {.seed = 1, .frames = FRAMES, .view_frames = VIEW_FRAMES};
    dynem__synth* s = dynem__synth_create(&sd);
    dynem__synth_frame* f = calloc(FRAMES, sizeof *f);
    float* buf = malloc(sizeof(float) * 9 * DYNEM_BENCH_NORMALS);
    dynem_context* ctx = NULL;
    replay_stages* rs = NULL;
    dynem_sh_projector* ref = NULL;
    replay_options ro = {.procedural = "blob", .bands = BANDS};
    const int pinned = !getenv("DYNEM_BENCH_REPLAY_GLIBC_DEFAULT");
    if (pinned) mallopt(M_MMAP_THRESHOLD, 32 << 20), mallopt(M_TRIM_THRESHOLD, 64 << 20);
    int rendered = 0; /* the sensor simulation is set-up, not pipeline: render all frames first */
    while (s && f && rendered < FRAMES && dynem__synth_frame_alloc(s, &f[rendered]))
        dynem__synth_render(s, rendered, &f[rendered]), rendered++;
    if (rendered < FRAMES || !buf || dynem_context_create(NULL, &ctx) || replay_stages_open(&ro, &rs)) {
        dynem_bench_skip(b, "setup failed (out of memory?)");
        goto done;
    }
    dynem_acquirer_desc ad = {.struct_size = sizeof ad};
    dynem__synth_origin(s, ad.origin);
    if (replay_stages_start(rs, ctx, &ad)) {
        dynem_bench_skip(b, "session creation failed");
        goto done;
    }
    dynem_bench_param(b, "frames", FRAMES);
    dynem_bench_param(b, "view_frames", VIEW_FRAMES);
    dynem_bench_param(b, "warmup_frames", WARMUP);
    dynem_bench_param(b, "heap_policy_pinned", pinned);
    dynem_bench_param_str(b, "mesh", "procedural blob, 35k vertices, 5 bands");
    dynem_bench_param_str(b, "gl", dynem_headless_backend());
    dynem_bench_set_reps(b, 1, 0); /* frames are timed here, one sample each */
    float *normals = buf, *E = buf + 3 * DYNEM_BENCH_NORMALS, *Eref = buf + 6 * DYNEM_BENCH_NORMALS;
    dynem_bench_fibonacci_normals(normals);
    double err[FRAMES], faults[FRAMES];
    int failures = 0, nerr = 0, nfaults = 0;
    for (int i = 0; i < FRAMES; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame d;
        dynem__synth_colour_desc(s, &f[i], &c);
        dynem__synth_depth_desc(&f[i], &d);
        dynem_frame_stats st = {.struct_size = sizeof st};
        const long f0 = minor_faults();
        const double t0 = dynem_bench_now_ms();
        if (replay_stages_frame(rs, &c, &d, &st)) failures++;
        const double ms = dynem_bench_now_ms() - t0;
        const long nf = minor_faults() - f0;
        double sh_ms, render_ms, acquire_ms = 0;
        replay_stages_last_ms(rs, &sh_ms, &render_ms);
        for (int k = 0; k < DYNEM_ACQUIRE_STAGE_COUNT; ++k) acquire_ms += st.stage_ms[k];
        if (getenv("DYNEM_BENCH_REPLAY_TRACE")) {
            fprintf(stderr, "frame %d accepted %d frame %.2f acquire %.2f (", i, st.accepted, ms, acquire_ms);
            for (int k = 0; k < DYNEM_ACQUIRE_STAGE_COUNT; ++k) fprintf(stderr, " %.2f", st.stage_ms[k]);
            fprintf(stderr, ") sh %.2f render %.2f ms faults %ld\n", sh_ms, render_ms, nf);
        }
        if (i >= WARMUP) {
            dynem_bench_sample(b, "replay.synthetic", ms);
            dynem_bench_sample(b, "replay.synthetic.acquire", acquire_ms);
            if (render_ms > 0) {
                dynem_bench_sample(b, "replay.synthetic.render", render_ms);
                dynem_bench_sample(b, i < FRAMES - VIEW_FRAMES ? "replay.synthetic.render.sweep"
                                                               : "replay.synthetic.render.view", render_ms);
            }
            if (st.accepted) dynem_bench_sample(b, "replay.synthetic.sh", sh_ms);
            faults[nfaults++] = (double)nf;
        }
        if (st.accepted && lighting_error(rs, &ref, normals, E, Eref, &err[nerr])) nerr++;
    }
    dynem_bench_error(b, "failures", failures);
    dynem_bench_error(b, "page_faults_median", dynem_bench_quantile(faults, nfaults, 0.5));
    if (nerr) {
        dynem_bench_error(b, "irradiance_rel_rms_max", dynem_bench_quantile(err, nerr, 1.0));
        dynem_bench_error(b, "irradiance_rel_rms_median", dynem_bench_quantile(err, nerr, 0.5));
    }
done:
    dynem_sh_projector_destroy(ref);
    replay_stages_close(rs, 0);
    dynem_context_destroy(ctx);
    for (int k = 0; f && k < rendered; ++k) dynem__synth_frame_free(&f[k]);
    free(f);
    free(buf);
    dynem__synth_destroy(s);
}
