/* bench_translate.c — EM translation (plugin/translate.c, paper §6.2 and Figs. 7–9).
 *
 * The EM: the synthetic room's sweep (tests/support/synth.c, seed 1, the first FRAMES
 * frames: one yaw turn at ±65° pitch) through an acquirer into 2000×1000. Ground truth
 * at a displaced origin (the paper's definition): an acquirer with that origin fed the
 * same frames. The frames are rendered once (set-up, not timed).
 *
 * translate.em: median ms of one translation by 10 cm along x, one thread (goal ≤ 10 ms;
 *   the paper's phone GPU: 28.02 ms); siblings translate.em.threads2 (threads = 2) and
 *   translate.em.gardner (Gardner et al.'s operator, one thread), translate.em.thread_cpu
 *   (the one-thread call in thread CPU time: robust on a shared machine); data loss and
 *   correlation of both operators against the ground truth (the Fig. 7 case).
 * translate.fig9: 50 cm along +z (FIG9_AXIS: why not x) in steps of 1, 2, 5 and 10 cm; after each step the data
 *   loss and correlation against the ground truth at that position, both operators,
 *   permanent (the previous result translated again by one step) and temporary (the
 *   original EM translated by the whole displacement: one series, whatever the step).
 *   Table bench/results/translate_fig9.md, plot translate_fig9.svg. */
#include "bench.h"
#include "bench_results.h"
#include "dynem/acquire.h"
#include "dynem/translate.h"
#include "synth.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

enum { EM_W = 2000, EM_H = 1000, FRAMES = 120, STEPS = 4, MAX_CM = 50 };
static const int step_cm[STEPS] = {1, 2, 5, 10};

typedef struct frames {
    dynem__synth* s;
    dynem__synth_frame f[FRAMES];
    int n;
    float origin[3];
} frames;

static int frames_make(frames* q)
{
    dynem__synth_desc sd = {.seed = 1, .frames = 240};
    memset(q, 0, sizeof *q);
    q->s = dynem__synth_create(&sd);
    if (!q->s) return 0;
    dynem__synth_origin(q->s, q->origin);
    while (q->n < FRAMES && dynem__synth_frame_alloc(q->s, &q->f[q->n])) dynem__synth_render(q->s, q->n, &q->f[q->n]), q->n++;
    return q->n == FRAMES;
}

static void frames_free(frames* q)
{
    for (int i = 0; i < q->n; ++i) dynem__synth_frame_free(&q->f[i]);
    if (q->s) dynem__synth_destroy(q->s);
}

/* An acquirer at origin o fed every frame (NULL on failure). */
static dynem_acquirer* acquire_at(dynem_context* ctx, const frames* q, const float o[3])
{
    dynem_acquirer_desc d = {.struct_size = sizeof d, .em_width = EM_W, .em_height = EM_H};
    memcpy(d.origin, o, sizeof d.origin);
    dynem_acquirer* a = NULL;
    if (dynem_acquirer_create(ctx, &d, &a) != DYNEM_OK) return NULL;
    for (int i = 0; i < q->n; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame df;
        dynem__synth_colour_desc(q->s, &q->f[i], &c);
        dynem__synth_depth_desc(&q->f[i], &df);
        dynem_acquirer_submit_colour(a, &c);
        dynem_acquirer_submit_depth(a, &df);
    }
    return a;
}

/* A caller-owned EM (the translation's output, or a copy). */
typedef struct em_store {
    float* colour;
    float* depth;
    uint8_t* known;
    dynem_em_buffers b;
} em_store;

static int store_alloc(em_store* e)
{
    const size_t n = (size_t)EM_W * EM_H;
    e->colour = malloc(n * 3 * sizeof(float)), e->depth = malloc(n * sizeof(float)), e->known = malloc(n);
    e->b = (dynem_em_buffers){.width = EM_W, .height = EM_H, .colour = e->colour, .depth = e->depth, .known = e->known};
    return e->colour && e->depth && e->known;
}

static void store_free(em_store* e) { free(e->colour), free(e->depth), free(e->known); }

static dynem_em_view store_view(const em_store* e)
{
    dynem_em_view v = {.width = EM_W, .height = EM_H, .colour = e->colour, .depth = e->depth, .known = e->known,
                       .known_count = e->b.known_count};
    memcpy(v.origin, e->b.origin, sizeof v.origin);
    return v;
}

static void store_copy(em_store* dst, const dynem_em_view* src)
{
    const size_t n = (size_t)EM_W * EM_H;
    memcpy(dst->colour, src->colour, n * 3 * sizeof(float));
    memcpy(dst->depth, src->depth, n * sizeof(float));
    memcpy(dst->known, src->known, n);
    memcpy(dst->b.origin, src->origin, sizeof dst->b.origin);
    dst->b.known_count = src->known_count;
}

/* o moved by dx metres along axis (0 = x, 2 = z) */
static void displaced(const float o[3], int axis, float dx, float out[3])
{
    memcpy(out, o, 3 * sizeof(float));
    out[axis] += dx;
}

/* Fig. 9's axis: +z, the room's open side. Along ±x the blue (red) panel stands 45 cm
 * from the object site: past it the origin sits behind the panel, where neither the
 * translation nor the ground truth's acquirer (its origin 25 cm behind a surface it
 * sees the back of) means anything. */
#define FIG9_AXIS 2

static dynem_em_metrics compare(const dynem_em_view* em, const dynem_em_view* truth)
{
    dynem_em_metrics m = {.struct_size = sizeof m, .data_loss = NAN, .correlation = NAN};
    dynem_em_compare(em, truth, &m);
    return m;
}

/* ---------------------------------------------------------------- translate.em */

/* The calling thread's CPU time: what one thread's call costs when the machine is shared
 * (wall time then counts the other processes' turns too). */
static double thread_cpu_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static double median_translate(const dynem_translate_desc* d, const dynem_em_view* em, const float o[3],
                               em_store* out, int reps)
{
    double ms[32];
    for (int r = 0; r < reps + 2; ++r) {
        const double t0 = dynem_bench_now_ms();
        dynem_em_translate(d, em, o, &out->b, NULL);
        if (r >= 2) ms[r - 2] = dynem_bench_now_ms() - t0; /* two warm-up runs: first-touch faults */
    }
    return dynem_bench_median(ms, reps);
}

DYNEM_BENCH(translate_em, "translate.em")
{
    frames q;
    dynem_context* ctx = NULL;
    dynem_acquirer *a = NULL, *t = NULL;
    em_store out = {0};
    if (!frames_make(&q) || dynem_context_create(NULL, &ctx) || !store_alloc(&out) ||
        !(a = acquire_at(ctx, &q, q.origin))) {
        dynem_bench_skip(b, "setup failed (out of memory?)");
        goto done;
    }
    float o2[3];
    displaced(q.origin, 0, 0.1f, o2);
    dynem_em_view em;
    dynem_acquirer_em(a, &em);
    dynem_bench_param(b, "width", EM_W), dynem_bench_param(b, "height", EM_H), dynem_bench_param(b, "frames", FRAMES);
    dynem_bench_param(b, "translation_m", 0.1), dynem_bench_param(b, "known_texels", em.known_count);
    dynem_bench_param(b, "threads", 1);
    dynem_translate_desc one = {.struct_size = sizeof one, .threads = 1};
    while (dynem_bench_iterate(b)) dynem_em_translate(&one, &em, o2, &out.b, NULL);
    /* the other designs: medians of 15, alternating with the single-thread run so that the
     * machine's load hits all alike */
    dynem_translate_desc two = {.struct_size = sizeof two, .threads = 2};
    dynem_translate_desc gardner = {.struct_size = sizeof gardner, .op = DYNEM_TRANSLATE_GARDNER, .threads = 1};
    for (int r = 0; r < 15; ++r) {
        const double c0 = thread_cpu_ms();
        dynem_em_translate(&one, &em, o2, &out.b, NULL);
        dynem_bench_sample(b, "translate.em.thread_cpu", thread_cpu_ms() - c0);
        dynem_bench_sample(b, "translate.em.threads2", median_translate(&two, &em, o2, &out, 1));
        dynem_bench_sample(b, "translate.em.gardner", median_translate(&gardner, &em, o2, &out, 1));
        dynem_bench_sample(b, "translate.em.threads1_alternating", median_translate(&one, &em, o2, &out, 1));
    }
    if (!(t = acquire_at(ctx, &q, o2))) goto done;
    dynem_em_view truth;
    dynem_acquirer_em(t, &truth);
    dynem_translate_stats st = {.struct_size = sizeof st};
    dynem_em_translate(&one, &em, o2, &out.b, &st);
    dynem_em_view rv = store_view(&out);
    const dynem_em_metrics mr = compare(&rv, &truth);
    dynem_bench_error(b, "correlation", mr.correlation), dynem_bench_error(b, "data_loss", mr.data_loss);
    dynem_bench_error(b, "gap_filled_share", (double)st.gap_filled / out.b.known_count);
    dynem_em_translate(&gardner, &em, o2, &out.b, NULL);
    rv = store_view(&out);
    const dynem_em_metrics mg = compare(&rv, &truth);
    dynem_bench_sample_error(b, "translate.em.gardner", "correlation", mg.correlation);
    dynem_bench_sample_error(b, "translate.em.gardner", "data_loss", mg.data_loss);
    const dynem_em_metrics m0 = compare(&em, &truth);
    dynem_bench_error(b, "untranslated_correlation", m0.correlation);
done:
    dynem_acquirer_destroy(a), dynem_acquirer_destroy(t);
    store_free(&out);
    dynem_context_destroy(ctx);
    frames_free(&q);
}

/* ---------------------------------------------------------------- translate.fig9 */

/* series: 0..3 reprojection permanent per step, 4..7 Gardner permanent per step,
 * 8 reprojection temporary, 9 Gardner temporary; value at x = k cm (NAN: no step there) */
enum { SERIES = 2 * STEPS + 2 };
typedef struct fig9 {
    double loss[SERIES][MAX_CM + 1], corr[SERIES][MAX_CM + 1];
} fig9;

static const char* series_name(int s, char* buf, size_t n)
{
    if (s < 2 * STEPS) snprintf(buf, n, "%s permanent, %d cm steps", s < STEPS ? "reprojection" : "Gardner",
                                step_cm[s % STEPS]);
    else snprintf(buf, n, "%s temporary", s == 2 * STEPS ? "reprojection" : "Gardner");
    return buf;
}

static void fig9_init(fig9* r)
{
    for (int s = 0; s < SERIES; ++s)
        for (int k = 0; k <= MAX_CM; ++k) r->loss[s][k] = r->corr[s][k] = NAN;
}

static void record(fig9* r, int s, int k, const em_store* e, const dynem_em_view* truth)
{
    const dynem_em_view v = store_view(e);
    const dynem_em_metrics m = compare(&v, truth);
    r->loss[s][k] = m.data_loss, r->corr[s][k] = m.correlation;
}

/* One position: the truth there, the permanent series whose step lands there, the
 * temporary ones. perm[s] holds each permanent series' last EM; tmp is scratch. */
static int fig9_position(dynem_context* ctx, const frames* q, const dynem_em_view* em, int k, em_store* perm,
                         em_store* tmp, fig9* r)
{
    float o[3];
    displaced(q->origin, FIG9_AXIS, 0.01f * k, o);
    dynem_acquirer* a = acquire_at(ctx, q, o);
    if (!a) return 0;
    dynem_em_view truth;
    dynem_acquirer_em(a, &truth);
    for (int op = 0; op < 2; ++op) {
        const dynem_translate_desc d = {.struct_size = sizeof d, .op = op ? DYNEM_TRANSLATE_GARDNER : DYNEM_TRANSLATE_REPROJECT,
                                        .threads = 2};
        for (int i = 0; i < STEPS; ++i) {
            if (k % step_cm[i]) continue;
            em_store* p = &perm[op * STEPS + i];
            const dynem_em_view prev = store_view(p);
            dynem_em_translate(&d, &prev, o, &tmp->b, NULL);
            store_copy(p, &(dynem_em_view){EM_W, EM_H, tmp->colour, tmp->depth, tmp->known,
                                           {tmp->b.origin[0], tmp->b.origin[1], tmp->b.origin[2]}, tmp->b.known_count});
            record(r, op * STEPS + i, k, p, &truth);
        }
        dynem_em_translate(&d, em, o, &tmp->b, NULL);
        record(r, 2 * STEPS + op, k, tmp, &truth);
    }
    dynem_acquirer_destroy(a);
    return 1;
}

/* ---- the table and the plot */

static void write_fig9_table(const fig9* r, FILE* f)
{
    char load[64];
    dynem_bench_load_average(load, sizeof load);
    fprintf(f, "# translate.fig9 — the paper's Fig. 9 on the synthetic room\n\n"
               "Written by `dynem bench --only translate.fig9` (bench/bench_translate.c). EM: 2000×1000 from the "
               "synthetic sweep (tests/support/synth.c, seed 1, the first %d frames) through an acquirer at the room's "
               "object site. 50 cm of translation along +z (the paper translates along x; in this room a panel stands "
               "45 cm from the site along ±x, and beyond it the origin would sit behind the panel) in steps of 1, 2, "
               "5 and 10 cm; after each step, data loss "
               "(the share of the ground truth's known solid angle unknown in the translated EM) and the "
               "solid-angle-weighted Pearson correlation of colour over the texels known in both (per channel, "
               "averaged), against the ground truth: an acquirer with its origin at the displaced position fed the "
               "same frames (the paper's definition). Permanent: the previous step's result translated again; "
               "temporary: the original EM translated by the whole displacement (the same for every step size). "
               "Gardner et al.'s operator with its default radius (1 m). Operators: docs/TRANSLATE.md.\n\n"
               "Machine load average when this table was written: %s.\n\n", FRAMES, load);
    fprintf(f, "## Temporary (the original EM translated by x)\n\n| x cm | reprojection loss | reprojection corr | "
               "Gardner loss | Gardner corr |\n|---|---|---|---|---|\n");
    for (int k = 1; k <= MAX_CM; ++k)
        if (k <= 5 || k % 5 == 0)
            fprintf(f, "| %d | %.4f | %.4f | %.4f | %.4f |\n", k, r->loss[2 * STEPS][k], r->corr[2 * STEPS][k],
                    r->loss[2 * STEPS + 1][k], r->corr[2 * STEPS + 1][k]);
    for (int op = 0; op < 2; ++op) {
        fprintf(f, "\n## Permanent, %s (loss / corr after the step that reaches x)\n\n| x cm |",
                op ? "Gardner" : "reprojection");
        for (int i = 0; i < STEPS; ++i) fprintf(f, " %d cm steps |", step_cm[i]);
        fprintf(f, "\n|---|---|---|---|---|\n");
        for (int k = 10; k <= MAX_CM; k += 10) {
            fprintf(f, "| %d |", k);
            for (int i = 0; i < STEPS; ++i)
                fprintf(f, " %.4f / %.4f |", r->loss[op * STEPS + i][k], r->corr[op * STEPS + i][k]);
            fprintf(f, "\n");
        }
    }
    int above = 0, steps = 0;
    for (int i = 0; i < STEPS; ++i)
        for (int k = 1; k <= MAX_CM; ++k)
            if (!isnan(r->corr[i][k])) steps++, above += r->corr[i][k] > r->corr[STEPS + i][k];
    int above_t = 0;
    for (int k = 1; k <= MAX_CM; ++k) above_t += r->corr[2 * STEPS][k] > r->corr[2 * STEPS + 1][k];
    fprintf(f, "\nReprojection above Gardner in correlation: %d of %d permanent steps, %d of %d temporary positions.\n\n",
            above, steps, above_t, MAX_CM);
    fprintf(f, "Data loss at %d cm, reprojection: temporary %.4f; permanent in 1, 2, 5, 10 cm steps %.4f, %.4f, %.4f, "
               "%.4f. The temporary mode keeps the original EM, so nothing is lost for good: its loss is one "
               "translation's (what the site cannot see of the displaced view, plus one-texel seams at depth edges), "
               "while each permanent step drops its own and the losses add up. Plot: translate_fig9.svg.\n",
            MAX_CM, r->loss[2 * STEPS][MAX_CM], r->loss[0][MAX_CM], r->loss[1][MAX_CM], r->loss[2][MAX_CM],
            r->loss[3][MAX_CM]);
}

/* Two panels (loss, correlation) against x, linear axes; one polyline per series. */
static void write_fig9_svg(const fig9* r, FILE* f)
{
    static const char* colours[SERIES] = {"#08306b", "#2171b5", "#6baed6", "#9ecae1", "#67000d",
                                          "#cb181d", "#fb6a4a", "#fcbba1", "#000000", "#b15928"};
    double cmin = 1, lmax = 0;
    for (int s = 0; s < SERIES; ++s)
        for (int k = 1; k <= MAX_CM; ++k)
            if (!isnan(r->corr[s][k])) cmin = fmin(cmin, r->corr[s][k]), lmax = fmax(lmax, r->loss[s][k]);
    cmin = floor(cmin * 10) / 10, lmax = ceil(lmax * 20 + 1e-9) / 20;
    const double px0 = 70, pw = 560, ph = 220, py[2] = {40, 320};
    fprintf(f, "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"900\" height=\"600\" font-family=\"sans-serif\" "
               "font-size=\"12\">\n<rect width=\"900\" height=\"600\" fill=\"white\"/>\n");
    for (int panel = 0; panel < 2; ++panel) {
        const double lo = panel ? cmin : 0, hi = panel ? 1 : lmax;
        fprintf(f, "<text x=\"%g\" y=\"%g\" font-size=\"14\">%s against translation along +z (cm)</text>\n", px0,
                py[panel] - 12, panel ? "Correlation with ground truth" : "Data loss");
        fprintf(f, "<rect x=\"%g\" y=\"%g\" width=\"%g\" height=\"%g\" fill=\"none\" stroke=\"#444\"/>\n", px0,
                py[panel], pw, ph);
        for (int g = 0; g <= 5; ++g) {
            const double y = py[panel] + ph - ph * g / 5.0, xg = px0 + pw * g / 5.0;
            fprintf(f, "<line x1=\"%g\" y1=\"%g\" x2=\"%g\" y2=\"%g\" stroke=\"#ddd\"/><text x=\"%g\" y=\"%g\" "
                       "text-anchor=\"end\">%.3g</text>\n", px0, y, px0 + pw, y, px0 - 6, y + 4, lo + (hi - lo) * g / 5);
            fprintf(f, "<text x=\"%g\" y=\"%g\" text-anchor=\"middle\">%d</text>\n", xg, py[panel] + ph + 16, 10 * g);
        }
        for (int s = 0; s < SERIES; ++s) {
            fprintf(f, "<polyline fill=\"none\" stroke=\"%s\" stroke-width=\"1.6\"%s points=\"", colours[s],
                    s >= 2 * STEPS ? " stroke-dasharray=\"6 3\"" : "");
            for (int k = 1; k <= MAX_CM; ++k) {
                const double v = panel ? r->corr[s][k] : r->loss[s][k];
                if (isnan(v)) continue;
                fprintf(f, "%.1f,%.1f ", px0 + pw * k / MAX_CM, py[panel] + ph - ph * (v - lo) / (hi - lo));
            }
            fprintf(f, "\"/>\n");
        }
    }
    for (int s = 0; s < SERIES; ++s) {
        char name[64];
        fprintf(f, "<line x1=\"650\" y1=\"%d\" x2=\"680\" y2=\"%d\" stroke=\"%s\" stroke-width=\"2\"%s/><text x=\"686\" "
                   "y=\"%d\" font-size=\"11\">%s</text>\n", 60 + 20 * s, 60 + 20 * s, colours[s],
                s >= 2 * STEPS ? " stroke-dasharray=\"6 3\"" : "", 64 + 20 * s, series_name(s, name, sizeof name));
    }
    fprintf(f, "</svg>\n");
}

static void write_fig9(const fig9* r)
{
    char dir[1024], path[1100];
    snprintf(dir, sizeof dir, "%s", dynem_bench_results_dir());
    mkdir(dir, 0755);
    snprintf(path, sizeof path, "%s/translate_fig9.md", dir);
    FILE* f = fopen(path, "w");
    if (f) write_fig9_table(r, f), fclose(f);
    snprintf(path, sizeof path, "%s/translate_fig9.svg", dir);
    f = fopen(path, "w");
    if (f) write_fig9_svg(r, f), fclose(f);
}

DYNEM_BENCH(translate_fig9, "translate.fig9")
{
    frames q;
    dynem_context* ctx = NULL;
    dynem_acquirer* a = NULL;
    em_store perm[2 * STEPS] = {{0}}, tmp = {0};
    fig9* r = malloc(sizeof *r);
    int ok = r && frames_make(&q) && dynem_context_create(NULL, &ctx) == DYNEM_OK && store_alloc(&tmp) &&
             (a = acquire_at(ctx, &q, q.origin));
    for (int s = 0; ok && s < 2 * STEPS; ++s) ok = store_alloc(&perm[s]);
    if (!ok) {
        dynem_bench_skip(b, "setup failed (out of memory?)");
        goto done;
    }
    dynem_em_view em;
    dynem_acquirer_em(a, &em);
    for (int s = 0; s < 2 * STEPS; ++s) store_copy(&perm[s], &em);
    fig9_init(r);
    dynem_bench_set_reps(b, 1, 0);
    dynem_bench_param(b, "width", EM_W), dynem_bench_param(b, "height", EM_H), dynem_bench_param(b, "frames", FRAMES);
    dynem_bench_param_str(b, "table", "bench/results/translate_fig9.md");
    while (dynem_bench_iterate(b)) /* one pass: the figure's whole computation, truths included */
        for (int k = 1; k <= MAX_CM && ok; ++k) ok = fig9_position(ctx, &q, &em, k, perm, &tmp, r);
    char key[64];
    for (int i = 0; i < STEPS; ++i) {
        snprintf(key, sizeof key, "reprojection_permanent_%dcm_corr_at_50", step_cm[i]);
        dynem_bench_error(b, key, r->corr[i][MAX_CM]);
        snprintf(key, sizeof key, "reprojection_permanent_%dcm_loss_at_50", step_cm[i]);
        dynem_bench_error(b, key, r->loss[i][MAX_CM]);
        snprintf(key, sizeof key, "gardner_permanent_%dcm_corr_at_50", step_cm[i]);
        dynem_bench_error(b, key, r->corr[STEPS + i][MAX_CM]);
    }
    dynem_bench_error(b, "reprojection_temporary_corr_at_50", r->corr[2 * STEPS][MAX_CM]);
    dynem_bench_error(b, "reprojection_temporary_loss_at_50", r->loss[2 * STEPS][MAX_CM]);
    dynem_bench_error(b, "gardner_temporary_corr_at_50", r->corr[2 * STEPS + 1][MAX_CM]);
    if (ok) write_fig9(r);
done:
    for (int s = 0; s < 2 * STEPS; ++s) store_free(&perm[s]);
    store_free(&tmp);
    dynem_acquirer_destroy(a);
    dynem_context_destroy(ctx);
    if (r) frames_free(&q);
    free(r);
}
