/* bench_acquire.c — environment acquisition on the synthetic sweep (tests/support/synth.c).
 *
 * acquire.frame: median ms per depth frame (colour copy + stages 1–6), one thread,
 *   224×172 into 2000×1000, 240 frames; acquire.<stage> per stage; acquire.frame.thread_cpu
 *   the same frames in thread CPU time, acquire.frame.best_of_3 the median over frames of
 *   each frame's least time in three passes (robust on a shared machine), all with the default
 *   splat (triangles); acquire.frame.points the same sweep with DYNEM_EM_SPLAT_POINTS.
 *   Errors against the ground truth with correction on (default model) and off
 *   (DYNEM_COLOUR_MODEL_NONE).
 *   The *_floor figures: the same sweep without exposure/WB drift and without correction,
 *   i.e. what the acquisition gets with a perfect correction: the error left there comes
 *   from edges (a texel next to a colour edge holds a blend of both sides or the other
 *   one; NV21 chroma is shared by 2×2 pixels) and from texels holding another surface,
 *   not from the colour correction. colour_rel_rms_smooth leaves those out (right surface, no depth or colour
 *   edge in the 3×3 neighbourhood, synth.h).
 * acquire.colour_matrix: correction alone. The EM is built from drift-free frames, then
 *   one frame is shown under known exposure/white-balance gains g; the recovered matrix
 *   should be diag(1/g): relative Frobenius error, for the 3×3 and the affine model.
 * acquire.mse_gate: MSE of good frames (drifting sequence, exact poses) against bad
 *   frames (same frames with a tracking error: 1.5° rotation + 3 cm); false-accept and
 *   false-reject rates per threshold; the default DYNEM_DEFAULT_MSE_THRESHOLD comes
 *   from this sweep. Each bad twin is measured on its own acquirer holding the EM of
 *   the good frames before it (untimed set-up), so no bad frame touches the EM the
 *   good frames are measured against. */
#include "bench.h"
#include "dynem/acquire.h"
#include "synth.h"

#include <cglm/cglm.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define SWEEP_FRAMES 240

static double thread_cpu_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

typedef struct sequence {
    dynem__synth* s;
    dynem__synth_frame* f;
    int n;
} sequence;

static bool sequence_make(sequence* q, int frames, bool drift)
{
    dynem__synth_desc sd = {.seed = 1, .frames = frames, .no_drift = !drift};
    q->s = dynem__synth_create(&sd);
    q->f = calloc(frames, sizeof *q->f);
    q->n = frames;
    if (!q->s || !q->f) return false;
    for (int i = 0; i < frames; ++i) {
        if (!dynem__synth_frame_alloc(q->s, &q->f[i])) return false;
        dynem__synth_render(q->s, i, &q->f[i]);
    }
    return true;
}

static void sequence_free(sequence* q)
{
    if (q->f)
        for (int i = 0; i < q->n; ++i) dynem__synth_frame_free(&q->f[i]);
    free(q->f);
    dynem__synth_destroy(q->s);
}

static dynem_acquirer* make_acquirer_splat(dynem_context* ctx, const sequence* q, dynem_colour_model model, float mse,
                                          dynem_em_splat splat)
{
    dynem_acquirer_desc d = {.struct_size = sizeof d, .colour_model = model, .mse_threshold = mse, .em_splat = splat};
    dynem__synth_origin(q->s, d.origin);
    dynem_acquirer* a = NULL;
    if (dynem_acquirer_create(ctx, &d, &a) != DYNEM_OK) return NULL;
    return a;
}

static dynem_acquirer* make_acquirer(dynem_context* ctx, const sequence* q, dynem_colour_model model, float mse)
{
    return make_acquirer_splat(ctx, q, model, mse, DYNEM_EM_SPLAT_DEFAULT);
}

static dynem_status feed(dynem_acquirer* a, const sequence* q, int i)
{
    dynem_colour_frame c;
    dynem_depth_frame d;
    dynem__synth_colour_desc(q->s, &q->f[i], &c);
    dynem__synth_depth_desc(&q->f[i], &d);
    dynem_status st = dynem_acquirer_submit_colour(a, &c);
    return st ? st : dynem_acquirer_submit_depth(a, &d);
}

/* Feeds the whole sequence; ms[k]: frame k's time (colour copy + stages 1–6). */
static void feed_timed(dynem_acquirer* a, const sequence* q, double* ms)
{
    for (int k = 0; k < q->n; ++k) {
        const double t0 = dynem_bench_now_ms();
        feed(a, q, k);
        ms[k] = dynem_bench_now_ms() - t0;
    }
}

static void evaluate(const sequence* q, dynem_acquirer* a, dynem__em_eval* ev)
{
    dynem_em_view em;
    dynem_acquirer_em(a, &em);
    float g[3] = {q->f[0].exposure * q->f[0].wb[0], q->f[0].exposure * q->f[0].wb[1], q->f[0].exposure * q->f[0].wb[2]};
    dynem__synth_evaluate(q->s, &em, q->n, 2, g, ev);
}

DYNEM_BENCH(acquire_frame, "acquire.frame")
{
    dynem_context* ctx = NULL;
    sequence q = {0};
    if (dynem_context_create(NULL, &ctx) || !sequence_make(&q, SWEEP_FRAMES, true)) {
        dynem_bench_skip(b, "setup failed (out of memory?)");
        goto done;
    }
    dynem_acquirer* a = make_acquirer(ctx, &q, DYNEM_COLOUR_MODEL_DEFAULT, 0);
    if (!a) {
        dynem_bench_skip(b, "acquirer creation failed");
        goto done;
    }
    dynem_bench_param(b, "frames", SWEEP_FRAMES);
    dynem_bench_param(b, "depth_width", 224);
    dynem_bench_param(b, "depth_height", 172);
    dynem_bench_param(b, "em_width", 2000);
    dynem_bench_param(b, "em_height", 1000);
    dynem_bench_param(b, "threads", 1);
    dynem_bench_set_reps(b, SWEEP_FRAMES, 0);
    int i = 0, failures = 0, accepted = 0;
    char name[64];
    double best[SWEEP_FRAMES], ms[SWEEP_FRAMES]; /* best: per frame, the least over the passes */
    while (dynem_bench_iterate(b)) {
        dynem_frame_stats last = {.struct_size = sizeof last};
        if (i > 0 && dynem_acquirer_last_stats(a, &last) == DYNEM_OK)
            for (int k = 0; k < DYNEM_ACQUIRE_STAGE_COUNT; ++k) {
                snprintf(name, sizeof name, "acquire.%s", dynem_acquire_stage_name(k));
                dynem_bench_sample(b, name, last.stage_ms[k]);
            }
        double c0 = thread_cpu_ms(), t0 = dynem_bench_now_ms();
        if (feed(a, &q, i) != DYNEM_OK) failures++;
        if (i < SWEEP_FRAMES) best[i] = dynem_bench_now_ms() - t0;
        if (i > 0) dynem_bench_sample(b, "acquire.frame.thread_cpu", thread_cpu_ms() - c0);
        dynem_frame_stats st = {0};
        if (!dynem_acquirer_last_stats(a, &st) && st.accepted) accepted++;
        i++;
    }
    dynem__em_eval on, off, floor_ev = {0};
    evaluate(&q, a, &on);
    dynem_acquirer_destroy(a);
    /* Two more passes over the same frames (fresh acquirers: the same work, frame by
     * frame): the median over frames of each frame's least time. On this shared 2-core
     * machine the plain median moved by up to 1.85× between runs of one binary (every
     * stage alike); the least of three passes filters most of that. */
    for (int pass = 1; pass < 3; ++pass) {
        a = make_acquirer(ctx, &q, DYNEM_COLOUR_MODEL_DEFAULT, 0);
        if (a) feed_timed(a, &q, ms);
        for (int k = 0; a && k < q.n; ++k) best[k] = fmin(best[k], ms[k]);
        dynem_acquirer_destroy(a);
    }
    for (int k = 1; k < q.n; ++k) dynem_bench_sample(b, "acquire.frame.best_of_3", best[k]);
    a = make_acquirer(ctx, &q, DYNEM_COLOUR_MODEL_NONE, 0);
    for (int k = 0; a && k < q.n; ++k) feed(a, &q, k);
    if (a) evaluate(&q, a, &off);
    dynem_acquirer_destroy(a);
    dynem_bench_error(b, "failures", failures);
    dynem_bench_error(b, "accepted_frames", accepted);
    dynem_bench_error(b, "coverage", on.coverage);
    dynem_bench_error(b, "colour_rel_rms", on.colour_rel_rms);
    dynem_bench_error(b, "colour_rel_rms_texel_mean", on.colour_rel_rms_texel_mean);
    dynem_bench_error(b, "colour_rel_rms_interior", on.colour_rel_rms_interior);
    dynem_bench_error(b, "colour_rel_rms_right_surface", on.colour_rel_rms_right_surface);
    dynem_bench_error(b, "colour_rel_rms_no_correction", off.colour_rel_rms);
    dynem_bench_error(b, "colour_rel_rms_texel_mean_no_correction", off.colour_rel_rms_texel_mean);
    dynem_bench_error(b, "colour_rel_rms_interior_no_correction", off.colour_rel_rms_interior);
    dynem_bench_error(b, "correction_gain", on.colour_rel_rms > 0 ? off.colour_rel_rms / on.colour_rel_rms : 0);
    dynem_bench_error(b, "colour_rel_rms_smooth", on.colour_rel_rms_smooth);
    dynem_bench_error(b, "colour_rel_rms_smooth_no_correction", off.colour_rel_rms_smooth);
    {
        sequence flat = {0};
        if (sequence_make(&flat, SWEEP_FRAMES, false)) {
            a = make_acquirer(ctx, &flat, DYNEM_COLOUR_MODEL_NONE, 0);
            for (int k = 0; a && k < flat.n; ++k) feed(a, &flat, k);
            if (a) evaluate(&flat, a, &floor_ev);
            dynem_acquirer_destroy(a);
        }
        sequence_free(&flat);
        dynem_bench_error(b, "colour_rel_rms_floor", floor_ev.colour_rel_rms);
        dynem_bench_error(b, "colour_rel_rms_texel_mean_floor", floor_ev.colour_rel_rms_texel_mean);
        dynem_bench_error(b, "colour_rel_rms_right_surface_floor", floor_ev.colour_rel_rms_right_surface);
        dynem_bench_error(b, "colour_rel_rms_smooth_floor", floor_ev.colour_rel_rms_smooth);
    }
    /* the other models, errors only (the measurement behind the default) */
    static const struct { dynem_colour_model m; const char* key; } others[] = {
        {DYNEM_COLOUR_MODEL_DIAGONAL, "colour_rel_rms_diagonal"},
        {DYNEM_COLOUR_MODEL_LINEAR3X3, "colour_rel_rms_3x3"},
        {DYNEM_COLOUR_MODEL_AFFINE, "colour_rel_rms_affine"}};
    for (size_t m = 0; m < sizeof others / sizeof others[0]; ++m) {
        dynem__em_eval ev;
        a = make_acquirer(ctx, &q, others[m].m, 0);
        for (int k = 0; a && k < q.n; ++k) feed(a, &q, k);
        if (a) evaluate(&q, a, &ev), dynem_bench_error(b, others[m].key, ev.colour_rel_rms);
        dynem_acquirer_destroy(a);
    }
    {
        /* DYNEM_EM_SPLAT_POINTS (the default is triangles) on the same sweep:
         * acquire.frame.points (ms per frame, timed like acquire.frame) and its errors */
        dynem__em_eval pts;
        a = make_acquirer_splat(ctx, &q, DYNEM_COLOUR_MODEL_DEFAULT, 0, DYNEM_EM_SPLAT_POINTS);
        if (a) {
            feed_timed(a, &q, ms);
            for (int k = 1; k < q.n; ++k) dynem_bench_sample(b, "acquire.frame.points", ms[k]);
            evaluate(&q, a, &pts);
            const char* e = "acquire.frame.points";
            dynem_bench_sample_error(b, e, "coverage", pts.coverage);
            dynem_bench_sample_error(b, e, "colour_rel_rms", pts.colour_rel_rms);
            dynem_bench_sample_error(b, e, "colour_rel_rms_texel_mean", pts.colour_rel_rms_texel_mean);
            dynem_bench_sample_error(b, e, "wrong_surface_share", pts.wrong_surface);
            dynem_bench_sample_error(b, e, "depth_rms_m", pts.depth_rms);
        }
        dynem_acquirer_destroy(a);
    }
    dynem_bench_error(b, "depth_rms_m", on.depth_rms);
    dynem_bench_error(b, "depth_rms_interior_m", on.depth_rms_interior);
    dynem_bench_error(b, "wrong_surface_share", on.wrong_surface);
    dynem_bench_error(b, "depth_rms_right_surface_m", on.depth_rms_right_surface);
done:
    sequence_free(&q);
    dynem_context_destroy(ctx);
}

/* Frobenius distance of the recovered 3×3 (+offset) from diag(1/g), relative. */
static double matrix_error(const dynem_colour_correction* cc, const float g[3])
{
    int identity = 1; /* all zero = identity (dynem/dynem.h) */
    for (int i = 0; i < 12; ++i) identity &= cc->matrix[i] == 0;
    double e = 0, n = 0;
    for (int c = 0; c < 4; ++c)
        for (int r = 0; r < 3; ++r) {
            double want = (c == r) ? 1.0 / g[r] : 0, got = identity ? (c == r) : cc->matrix[c * 3 + r];
            e += (got - want) * (got - want);
            n += want * want;
        }
    return sqrt(e / n);
}

DYNEM_BENCH(acquire_colour_matrix, "acquire.colour_matrix")
{
    static const float cases[][4] = {{0.6f, 1, 1, 1},       {0.8f, 1.08f, 1, 0.93f}, {1.25f, 0.92f, 1, 1.1f},
                                     {1.5f, 1, 1, 1},       {0.7f, 1.15f, 1, 0.9f},  {1.1f, 0.9f, 1, 1.12f}};
    const int ncases = (int)(sizeof cases / sizeof cases[0]), build = 60;
    dynem_context* ctx = NULL;
    sequence q = {0};
    if (dynem_context_create(NULL, &ctx) || !sequence_make(&q, build + 1, false)) {
        dynem_bench_skip(b, "setup failed");
        goto done;
    }
    const char* model_names[] = {"3x3", "affine", "diagonal"};
    dynem_colour_model models[] = {DYNEM_COLOUR_MODEL_LINEAR3X3, DYNEM_COLOUR_MODEL_AFFINE, DYNEM_COLOUR_MODEL_DIAGONAL};
    dynem_bench_set_reps(b, ncases, 0);
    dynem_bench_param(b, "cases", ncases);
    double worst[3] = {0}, mean[3] = {0};
    int pairs_min = 1 << 30;
    for (int m = 0; m < 3; ++m) {
        /* threshold 1: always accept, so every case sees the same drift-free EM */
        dynem_acquirer* a = make_acquirer(ctx, &q, models[m], 1.0f);
        for (int i = 0; i < build && a; ++i) feed(a, &q, i);
        for (int k = 0; k < ncases && a; ++k) {
            if (m == 0 && !dynem_bench_iterate(b)) break;
            dynem__synth_set_gain(q.s, build, cases[k][0], &cases[k][1]);
            dynem__synth_render(q.s, build, &q.f[build]);
            dynem_acquirer_reset(a); /* rebuild the same EM for every case */
            for (int i = 0; i < build; ++i) feed(a, &q, i);
            feed(a, &q, build);
            dynem_frame_stats st = {0};
            dynem_acquirer_last_stats(a, &st);
            float g[3] = {cases[k][0] * cases[k][1], cases[k][0] * cases[k][2], cases[k][0] * cases[k][3]};
            double e = matrix_error(&st.correction, g);
            if ((int)st.pairs < pairs_min) pairs_min = (int)st.pairs;
            worst[m] = fmax(worst[m], e);
            mean[m] += e / ncases;
        }
        if (m == 0) while (dynem_bench_iterate(b)) {}
        dynem_acquirer_destroy(a);
        char key[64];
        snprintf(key, sizeof key, "matrix_rel_err_mean_%s", model_names[m]);
        dynem_bench_error(b, key, mean[m]);
        snprintf(key, sizeof key, "matrix_rel_err_max_%s", model_names[m]);
        dynem_bench_error(b, key, worst[m]);
    }
    dynem_bench_error(b, "pairs_min", pairs_min);
done:
    sequence_free(&q);
    dynem_context_destroy(ctx);
}

static void perturb_pose(float pose[16], float angle, float shift, int k)
{
    float ax[3] = {sinf(1.3f * k), cosf(0.7f * k), sinf(2.1f * k + 1)};
    float l = sqrtf(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2]);
    for (int i = 0; i < 3; ++i) ax[i] /= l;
    float c = cosf(angle), s = sinf(angle), t = 1 - c;
    mat4 R = {{t * ax[0] * ax[0] + c,         t * ax[0] * ax[1] + s * ax[2], t * ax[0] * ax[2] - s * ax[1], 0},
              {t * ax[0] * ax[1] - s * ax[2], t * ax[1] * ax[1] + c,         t * ax[1] * ax[2] + s * ax[0], 0},
              {t * ax[0] * ax[2] + s * ax[1], t * ax[1] * ax[2] - s * ax[0], t * ax[2] * ax[2] + c,         0},
              {shift * ax[1],                 shift * ax[2],                 shift * ax[0],                 1}};
    mat4 P;
    memcpy(P, pose, sizeof P);
    glm_mat4_mul(P, R, P); /* pose · R: the error in the sensor frame */
    memcpy(pose, P, sizeof P);
}

static int cmp_float(const void* a, const void* b)
{
    float x = *(const float*)a, y = *(const float*)b;
    return (x > y) - (x < y);
}

/* The MSE of frame i under a tracking error against the EM of the good frames 0 … i−1,
 * on an acquirer of its own (threshold 1: always accepted, then discarded). */
static bool bad_twin_mse(dynem_context* ctx, sequence* q, int i, float* mse)
{
    dynem_acquirer* t = make_acquirer(ctx, q, DYNEM_COLOUR_MODEL_DEFAULT, 1.0f);
    for (int k = 0; t && k < i; ++k) feed(t, q, k);
    dynem__synth_frame* f = &q->f[i];
    float saved[16], csaved[16];
    memcpy(saved, f->depth_pose, sizeof saved);
    memcpy(csaved, f->colour_pose, sizeof csaved);
    perturb_pose(f->depth_pose, 1.5f * 3.14159f / 180, 0.03f, i);
    perturb_pose(f->colour_pose, 1.5f * 3.14159f / 180, 0.03f, i);
    dynem_frame_stats st = {.struct_size = sizeof st, .mse = -1};
    if (t) feed(t, q, i), dynem_acquirer_last_stats(t, &st);
    memcpy(f->depth_pose, saved, sizeof saved);
    memcpy(f->colour_pose, csaved, sizeof csaved);
    dynem_acquirer_destroy(t);
    *mse = st.mse;
    return st.mse >= 0;
}

DYNEM_BENCH(acquire_mse_gate, "acquire.mse_gate")
{
    dynem_context* ctx = NULL;
    sequence q = {0};
    const int n = 160;
    float* good = calloc(n, sizeof(float));
    float* bad = calloc(n, sizeof(float));
    int ng = 0, nb = 0;
    if (!good || !bad || dynem_context_create(NULL, &ctx) || !sequence_make(&q, n, true)) {
        dynem_bench_skip(b, "setup failed");
        goto done;
    }
    dynem_acquirer* a = make_acquirer(ctx, &q, DYNEM_COLOUR_MODEL_DEFAULT, 1.0f);
    dynem_bench_set_reps(b, n - 1, 0);
    int i = 0;
    while (a && dynem_bench_iterate(b)) {
        float mse;
        if (i > 0 && bad_twin_mse(ctx, &q, i, &mse)) bad[nb++] = mse;
        feed(a, &q, i);
        dynem_frame_stats st = {0};
        dynem_acquirer_last_stats(a, &st);
        if (i > 0 && st.mse >= 0) good[ng++] = st.mse;
        i++;
    }
    dynem_acquirer_destroy(a);
    qsort(good, ng, sizeof(float), cmp_float);
    qsort(bad, nb, sizeof(float), cmp_float);
    dynem_bench_error(b, "good_frames", ng);
    dynem_bench_error(b, "bad_frames", nb);
    if (ng) dynem_bench_error(b, "good_mse_median", good[ng / 2]), dynem_bench_error(b, "good_mse_max", good[ng - 1]);
    if (nb) dynem_bench_error(b, "bad_mse_median", bad[nb / 2]), dynem_bench_error(b, "bad_mse_min", bad[0]);
    static const float thresholds[] = {2.5e-4f, 5e-4f, 1e-3f, 2e-3f, 5e-3f, 1e-2f, 5e-2f};
    for (size_t k = 0; k < sizeof thresholds / sizeof thresholds[0]; ++k) {
        int fr = 0, fa = 0;
        for (int j = 0; j < ng; ++j) fr += good[j] > thresholds[k];
        for (int j = 0; j < nb; ++j) fa += bad[j] <= thresholds[k];
        char key[64];
        snprintf(key, sizeof key, "false_reject@%g", thresholds[k]);
        dynem_bench_error(b, key, ng ? (double)fr / ng : 0);
        snprintf(key, sizeof key, "false_accept@%g", thresholds[k]);
        dynem_bench_error(b, key, nb ? (double)fa / nb : 0);
    }
    dynem_bench_error(b, "default_threshold", DYNEM_DEFAULT_MSE_THRESHOLD);
done:
    free(good);
    free(bad);
    sequence_free(&q);
    dynem_context_destroy(ctx);
}
