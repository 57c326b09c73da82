/* bench_acquire.c — environment acquisition on the synthetic sweep (tests/support/synth.c).
 *
 * acquire.frame: median ms per depth frame (colour copy + stages 1–6), one thread,
 *   224×172 into 2000×1000, 240 frames; acquire.<stage> per stage; acquire.frame.thread_cpu
 *   the same frames in thread CPU time, acquire.frame.best_of_3 the median over frames of
 *   each frame's least time in three passes (robust on a shared machine; its stages too,
 *   acquire.frame.best_of_3.<stage>, with ns per pixel), all with the default splat
 *   (triangles); acquire.frame.points the same sweep with DYNEM_EM_SPLAT_POINTS.
 *   Errors against the ground truth with correction on (default model) and off
 *   (DYNEM_COLOUR_MODEL_NONE).
 *   The *_floor figures: the same sweep without exposure/WB drift and without correction,
 *   i.e. what the acquisition gets with a perfect correction: the error left there comes
 *   from edges (a texel next to a colour edge holds a blend of both sides or the other
 *   one; NV21 chroma is shared by 2×2 pixels) and from texels holding another surface,
 *   not from the colour correction. colour_rel_rms_smooth leaves those out (right surface, no depth or colour
 *   edge in the 3×3 neighbourhood, synth.h).
 * acquire.frame.640x480, acquire.frame.7scenes(.320x240): Kinect-class frames, per stage
 *   and per pixel (the section of that name below).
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
#include "scenes.h"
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

/* median of the finite values > 0 (the frames that reached a stage); 0 when none */
static double median_positive(const double* v, int n)
{
    double* s = malloc(sizeof(double) * (n > 0 ? n : 1));
    int m = 0;
    for (int i = 0; s && i < n; ++i)
        if (v[i] > 0 && isfinite(v[i])) s[m++] = v[i];
    double med = 0;
    if (m) med = dynem_bench_median(s, m);
    free(s);
    return med;
}

#define PASSES 3

typedef struct stage_log {
    int n;
    double* frame;                           /* ms per frame, least over the passes */
    double* stage[DYNEM_ACQUIRE_STAGE_COUNT]; /* ms per frame and stage, the same; 0 when not reached */
    double points;                           /* submitted points, summed over the frames fed */
    int fed;
} stage_log;

static bool stage_log_make(stage_log* l, int frames)
{
    *l = (stage_log){.n = frames};
    l->frame = malloc(sizeof(double) * (size_t)frames * (DYNEM_ACQUIRE_STAGE_COUNT + 1));
    for (size_t k = 0; l->frame && k < (size_t)frames * (DYNEM_ACQUIRE_STAGE_COUNT + 1); ++k) l->frame[k] = INFINITY;
    for (int k = 0; l->frame && k < DYNEM_ACQUIRE_STAGE_COUNT; ++k) l->stage[k] = l->frame + (size_t)frames * (k + 1);
    return l->frame != NULL;
}

static void stage_log_free(stage_log* l) { free(l->frame); }

/* Frame i's stage times of one pass (the least over passes is kept). */
static void stage_log_add(stage_log* l, int i, const dynem_frame_stats* fs, double frame_ms)
{
    l->frame[i] = fmin(l->frame[i], frame_ms);
    for (int k = 0; k < DYNEM_ACQUIRE_STAGE_COUNT; ++k) l->stage[k][i] = fmin(l->stage[k][i], fs->stage_ms[k]);
}

/* Submits one colour + depth pair, timed; logs frame i (accepted: whether it was). */
static dynem_status stage_log_feed(stage_log* l, int i, dynem_acquirer* a, const dynem_colour_frame* c,
                                   const dynem_depth_frame* d, bool* accepted)
{
    const double t0 = dynem_bench_now_ms();
    dynem_status st = dynem_acquirer_submit_colour(a, c);
    if (st == DYNEM_OK) st = dynem_acquirer_submit_depth(a, d);
    const double ms = dynem_bench_now_ms() - t0;
    dynem_frame_stats fs = {.struct_size = sizeof fs};
    if (st != DYNEM_OK || dynem_acquirer_last_stats(a, &fs) != DYNEM_OK) return st ? st : DYNEM_ERROR_NO_DATA;
    stage_log_add(l, i, &fs, ms);
    *accepted = fs.accepted;
    l->points += fs.points, l->fed++;
    return DYNEM_OK;
}

/* Frame times into `entry` (frames `skip` on), stage times into entry.<stage>, each with
 * ns_per_pixel; the frame's ns_per_point too. */
static void stage_log_report(dynem_bench* b, const stage_log* l, const char* entry, int pixels, int skip)
{
    char name[96];
    for (int i = skip; i < l->n; ++i)
        if (isfinite(l->frame[i])) dynem_bench_sample(b, entry, l->frame[i]);
    const double frame_med = median_positive(l->frame + skip, l->n - skip);
    dynem_bench_sample_error(b, entry, "ns_per_pixel", frame_med * 1e6 / pixels);
    if (l->points > 0) dynem_bench_sample_error(b, entry, "ns_per_point", frame_med * 1e6 / (l->points / l->fed));
    for (int k = 0; k < DYNEM_ACQUIRE_STAGE_COUNT; ++k) {
        snprintf(name, sizeof name, "%s.%s", entry, dynem_acquire_stage_name(k));
        int reached = 0;
        for (int i = skip; i < l->n; ++i)
            if (l->stage[k][i] > 0 && isfinite(l->stage[k][i])) dynem_bench_sample(b, name, l->stage[k][i]), reached++;
        const double med = median_positive(l->stage[k] + skip, l->n - skip);
        dynem_bench_sample_error(b, name, "ns_per_pixel", med * 1e6 / pixels);
        dynem_bench_sample_error(b, name, "frames", reached);
    }
}

/* Feeds the whole sequence; frame k's time (colour copy + stages 1–6) and stage times
 * into the log (the least over passes kept), or ms[k] when log is NULL. */
static void feed_timed(dynem_acquirer* a, const sequence* q, stage_log* log, double* ms)
{
    for (int k = 0; k < q->n; ++k) {
        const double t0 = dynem_bench_now_ms();
        feed(a, q, k);
        const double t = dynem_bench_now_ms() - t0;
        dynem_frame_stats st = {.struct_size = sizeof st};
        if (log && dynem_acquirer_last_stats(a, &st) == DYNEM_OK) stage_log_add(log, k, &st, t);
        if (ms) ms[k] = t;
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
    stage_log best; /* per frame, the least over the passes */
    if (!stage_log_make(&best, SWEEP_FRAMES)) {
        dynem_bench_skip(b, "out of memory");
        dynem_acquirer_destroy(a);
        goto done;
    }
    while (dynem_bench_iterate(b)) {
        dynem_frame_stats last = {.struct_size = sizeof last};
        if (i > 0 && dynem_acquirer_last_stats(a, &last) == DYNEM_OK)
            for (int k = 0; k < DYNEM_ACQUIRE_STAGE_COUNT; ++k) {
                snprintf(name, sizeof name, "acquire.%s", dynem_acquire_stage_name(k));
                dynem_bench_sample(b, name, last.stage_ms[k]);
            }
        double c0 = thread_cpu_ms(), t0 = dynem_bench_now_ms();
        if (feed(a, &q, i) != DYNEM_OK) failures++;
        const double frame_ms = dynem_bench_now_ms() - t0;
        if (i > 0) dynem_bench_sample(b, "acquire.frame.thread_cpu", thread_cpu_ms() - c0);
        dynem_frame_stats st = {.struct_size = sizeof st};
        if (!dynem_acquirer_last_stats(a, &st) && st.accepted) accepted++;
        if (i < SWEEP_FRAMES) stage_log_add(&best, i, &st, frame_ms);
        i++;
    }
    dynem__em_eval on, off, floor_ev = {0};
    evaluate(&q, a, &on);
    dynem_acquirer_destroy(a);
    /* Two more passes over the same frames (fresh acquirers: the same work, frame by
     * frame): the median over frames of each frame's least time. On this shared 2-core
     * machine the plain median moved by up to 1.85× between runs of one binary (every
     * stage alike); the least of three passes filters most of that. The same for each
     * stage (acquire.frame.best_of_3.<stage>), with ns_per_pixel as the Kinect-class
     * entries below report it. */
    for (int pass = 1; pass < 3; ++pass) {
        a = make_acquirer(ctx, &q, DYNEM_COLOUR_MODEL_DEFAULT, 0);
        if (a) feed_timed(a, &q, &best, NULL);
        dynem_acquirer_destroy(a);
    }
    stage_log_report(b, &best, "acquire.frame.best_of_3", 224 * 172, 1);
    stage_log_free(&best);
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
            double ms[SWEEP_FRAMES];
            feed_timed(a, &q, NULL, ms);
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

/* ---------------------------------------------------------------- Kinect-class frames
 *
 * acquire.frame.640x480: the synthetic sweep of acquire.frame (seed 1, 240 frames, drift)
 *   with a 640×480 depth sensor and a 640×480 colour camera, rendered (untimed) 40 frames
 *   at a time (240 would take 1.3 GB).
 * acquire.frame.7scenes: the 50 real Kinect frames of ../shared/data/rgbd/7scenes as
 *   640×480 point clouds (every pixel) with their 640×480 RGBA8 colour;
 *   acquire.frame.7scenes.320x240 the same frames at every second pixel, as `dynem replay`
 *   gives them to the acquirer. Origin 1 m in front of the first camera and the default
 *   MSE gate, as the replay. Skipped when the frames are absent.
 * Each runs PASSES passes over its frames on acquirers of their own (the same work, frame
 * by frame; the synthetic one pass after the other over each 40 frames), and each figure
 * is per frame the least of the passes (on this shared 2-core machine a single pass moves
 * by up to 2×, see acquire.frame.best_of_3): the frame time (colour copy + stages 1–6) and
 * per-stage medians of dynem_frame_stats.stage_ms, over the frames that reached the stage
 * (a frame rejected by the MSE gate has no EM update; the first frame is left out: it
 * allocates), each with ns_per_pixel = median / (depth width × height), the per-point
 * cost, comparable across sizes (acquire.frame's stages carry the same figure at 224×172,
 * acquire.best_of_3.<stage> the same least-of-three). */

static void acquirers_destroy(dynem_acquirer** a, int n)
{
    for (int p = 0; p < n; ++p) dynem_acquirer_destroy(a[p]), a[p] = NULL;
}

static bool acquirers_create(dynem_context* ctx, const dynem_acquirer_desc* d, dynem_acquirer** a, int n)
{
    for (int p = 0; p < n; ++p)
        if (dynem_acquirer_create(ctx, d, &a[p]) != DYNEM_OK) return acquirers_destroy(a, p), false;
    return true;
}

#define KINECT_W 640
#define KINECT_H 480
#define CHUNK_FRAMES 40 /* synthetic 640×480 frames rendered at a time (5.4 MB each) */

DYNEM_BENCH(acquire_frame_640x480, "acquire.frame.640x480")
{
    dynem__synth_desc sd = {.seed = 1, .frames = SWEEP_FRAMES, .depth_width = KINECT_W, .depth_height = KINECT_H,
                            .colour_width = KINECT_W, .colour_height = KINECT_H};
    sequence q = {.s = dynem__synth_create(&sd), .f = calloc(CHUNK_FRAMES, sizeof(dynem__synth_frame)),
                  .n = CHUNK_FRAMES};
    dynem_context* ctx = NULL;
    dynem_acquirer* a[PASSES] = {0};
    stage_log log = {0};
    bool ok = q.s && q.f && !dynem_context_create(NULL, &ctx) && stage_log_make(&log, SWEEP_FRAMES);
    for (int k = 0; ok && k < CHUNK_FRAMES; ++k) ok = dynem__synth_frame_alloc(q.s, &q.f[k]);
    if (!ok) {
        dynem_bench_skip(b, "setup failed (out of memory?)");
        goto done;
    }
    dynem_acquirer_desc d = {.struct_size = sizeof d, .depth_width = KINECT_W, .depth_height = KINECT_H};
    dynem__synth_origin(q.s, d.origin);
    if (!acquirers_create(ctx, &d, a, PASSES)) {
        dynem_bench_skip(b, "acquirer creation failed");
        goto done;
    }
    dynem_bench_param(b, "frames", SWEEP_FRAMES);
    dynem_bench_param(b, "passes", PASSES);
    dynem_bench_param(b, "depth_width", KINECT_W);
    dynem_bench_param(b, "depth_height", KINECT_H);
    dynem_bench_param(b, "colour_width", KINECT_W);
    dynem_bench_param(b, "colour_height", KINECT_H);
    dynem_bench_param(b, "em_width", 2000);
    dynem_bench_param(b, "em_height", 1000);
    int failures = 0, accepted = 0;
    for (int i0 = 0; i0 < SWEEP_FRAMES; i0 += CHUNK_FRAMES) {
        const int m = SWEEP_FRAMES - i0 < CHUNK_FRAMES ? SWEEP_FRAMES - i0 : CHUNK_FRAMES;
        for (int k = 0; k < m; ++k) dynem__synth_render(q.s, i0 + k, &q.f[k]); /* untimed */
        for (int p = 0; p < PASSES; ++p)
            for (int k = 0; k < m; ++k) {
                dynem_colour_frame c;
                dynem_depth_frame df;
                dynem__synth_colour_desc(q.s, &q.f[k], &c);
                dynem__synth_depth_desc(&q.f[k], &df);
                bool acc = false;
                if (stage_log_feed(&log, i0 + k, a[p], &c, &df, &acc) != DYNEM_OK) failures++;
                accepted += p == 0 && acc;
            }
    }
    stage_log_report(b, &log, "acquire.frame.640x480", KINECT_W * KINECT_H, 1);
    dynem__em_eval ev;
    dynem_em_view em;
    dynem_acquirer_em(a[0], &em);
    dynem__synth_render(q.s, 0, q.f); /* the reference frame's gains */
    const float g[3] = {q.f->exposure * q.f->wb[0], q.f->exposure * q.f->wb[1], q.f->exposure * q.f->wb[2]};
    dynem__synth_evaluate(q.s, &em, SWEEP_FRAMES, 2, g, &ev);
    dynem_bench_error(b, "failures", failures);
    dynem_bench_error(b, "accepted_frames", accepted);
    dynem_bench_error(b, "coverage", ev.coverage);
    dynem_bench_error(b, "colour_rel_rms", ev.colour_rel_rms);
    dynem_bench_error(b, "wrong_surface_share", ev.wrong_surface);
    dynem_bench_error(b, "depth_rms_m", ev.depth_rms);
done:
    acquirers_destroy(a, PASSES);
    stage_log_free(&log);
    sequence_free(&q);
    dynem_context_destroy(ctx);
}

#define SCENES_FIRST 150
#define SCENES_FRAMES 50

/* The 7-Scenes frames at every step-th pixel (1: 640×480, 2: 320×240), PASSES passes. */
static void scenes_run(dynem_bench* b, dynem_context* ctx, const dynem__scenes_frame* frames, int count,
                       const float K[4], int step, const char* entry)
{
    const int dw = KINECT_W / step, dh = KINECT_H / step;
    float* points = malloc(sizeof(float) * 4 * (size_t)dw * dh);
    stage_log log = {0};
    dynem_acquirer* a[PASSES] = {0};
    dynem_acquirer_desc d = {.struct_size = sizeof d, .depth_width = dw, .depth_height = dh};
    for (int r = 0; r < 3; ++r) d.origin[r] = frames[0].pose[12 + r] + frames[0].pose[8 + r]; /* as `dynem replay` */
    int failures = 0, accepted = 0;
    if (!points || !stage_log_make(&log, count) || !acquirers_create(ctx, &d, a, PASSES)) goto done;
    for (int p = 0; p < PASSES; ++p)
        for (int i = 0; i < count; ++i) {
            const dynem__scenes_frame* f = &frames[i];
            uint32_t n = 0;
            dynem__scenes_points(f, K, step, points, &n); /* untimed: the host's conversion */
            dynem_colour_frame c = {.struct_size = sizeof c, .format = DYNEM_PIXEL_RGBA8, .planes = {f->rgba},
                                    .timestamp = f->timestamp};
            c.camera = (dynem_camera){.width = f->colour_width, .height = f->colour_height,
                                      .intrinsics = {.fx = K[0], .fy = K[1], .cx = K[2], .cy = K[3]}};
            memcpy(c.camera.pose, f->pose, sizeof f->pose);
            dynem_depth_frame df = {.struct_size = sizeof df, .points = points, .point_count = n,
                                    .timestamp = f->timestamp};
            df.camera = (dynem_camera){.width = dw, .height = dh,
                                       .intrinsics = {.fx = K[0] / step, .fy = K[1] / step, .cx = K[2] / step,
                                                      .cy = K[3] / step}};
            memcpy(df.camera.pose, f->pose, sizeof f->pose);
            bool acc = false;
            if (stage_log_feed(&log, i, a[p], &c, &df, &acc) != DYNEM_OK) failures++;
            accepted += p == 0 && acc;
        }
    stage_log_report(b, &log, entry, dw * dh, 1);
    dynem_bench_sample_error(b, entry, "failures", failures);
    dynem_bench_sample_error(b, entry, "accepted_frames", accepted);
done:
    acquirers_destroy(a, PASSES);
    stage_log_free(&log);
    free(points);
}

DYNEM_BENCH(acquire_frame_7scenes, "acquire.frame.7scenes")
{
    char dir[4096];
    float K[4];
    dynem_context* ctx = NULL;
    dynem__scenes_frame* frames = calloc(SCENES_FRAMES, sizeof *frames);
    int loaded = 0;
    if (dynem__scenes_dir(dynem_bench_data_dir(), dir, sizeof dir) || dynem__scenes_intrinsics(dir, K)) {
        dynem_bench_skip(b, "skipped: the 7-Scenes frames (../shared/data/rgbd/7scenes) are absent");
        goto done;
    }
    while (frames && loaded < SCENES_FRAMES && !dynem__scenes_load(dir, SCENES_FIRST + loaded, &frames[loaded]) &&
           frames[loaded].width == KINECT_W && frames[loaded].height == KINECT_H)
        loaded++;
    if (loaded < SCENES_FRAMES || dynem_context_create(NULL, &ctx)) {
        dynem_bench_skip(b, "setup failed (a 7-Scenes frame did not load as 640x480, or out of memory)");
        goto done;
    }
    dynem_bench_param(b, "frames", SCENES_FRAMES);
    dynem_bench_param(b, "passes", PASSES);
    dynem_bench_param(b, "depth_width", KINECT_W);
    dynem_bench_param(b, "depth_height", KINECT_H);
    dynem_bench_param(b, "em_width", 2000);
    dynem_bench_param(b, "em_height", 1000);
    scenes_run(b, ctx, frames, loaded, K, 1, "acquire.frame.7scenes");
    scenes_run(b, ctx, frames, loaded, K, 2, "acquire.frame.7scenes.320x240");
done:
    for (int i = 0; frames && i < SCENES_FRAMES; ++i) dynem__scenes_free(&frames[i]);
    free(frames);
    dynem_context_destroy(ctx);
}
