/* bench_pipeline.c — the SH stage as the live pipeline drives it (plugin/session.c): the
 * acquirer's EM (2000×1000) after every accepted depth frame, a full projection at the
 * first one, then dynem_sh_projector_update with the acquirer's changed texels.
 *
 * pipeline.sh_update.<sequence>: the update's time per accepted frame (thread CPU time,
 * the first frame's full projection left out) of the projector's default level, with
 * p99 and the irradiance error against the exact full-resolution projection with fill of
 * the same EM (a fresh level-1 projector each frame): relative RMS over 2000 normals of a
 * Fibonacci sphere, all three channels, the worst frame and the median frame. Every
 * design (levels 1, 2, 4, 8, and levels 2, 4, 8 with an update budget) runs in the same
 * process on the same EMs, as sibling entries pipeline.sh_update.<sequence>.<design>;
 * the speed-against-error table and plot are bench/results/sh_designs.md and .svg
 * (rewritten after each sequence with the sequences run so far).
 * DYNEM_BENCH_PIPELINE_TRACE=1 prints every frame's changed texels, times and errors.
 *
 * Sequences: demo (`make demo`'s `dynem synth --frames 90 --view-frames 30 --seed 1`:
 * 224×172 depth, 320×240 colour), room640 (the synthetic room seen from inside at
 * 640×480, 60 frames), 7scenes (the 7-Scenes frames of ../shared/data/rgbd at 640×480;
 * skipped when absent). */
#include "bench.h"
#include "bench_results.h"
#include "dynem/acquire.h"
#include "dynem/dynem.h"
#include "dynem/sh.h"
#include "bench_sources.h"

#include <malloc.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

/* The session's choice (plugin/session.c): the default level with this budget. */
#define DEFAULT_BUDGET 0

enum { BANDS = 5, NORMALS = DYNEM_BENCH_NORMALS, DESIGNS = 7, MAX_FRAMES = 128, SEQUENCES = 3 };
/* level, update_budget (cells: about 2^17 fine texels' worth) */
static const int design_level[DESIGNS] = {1, 2, 4, 8, 2, 4, 8};
static const int design_budget[DESIGNS] = {0, 0, 0, 0, 32768, 8192, 2048};

static void design_name(int k, char* out, size_t n)
{
    if (design_budget[k]) snprintf(out, n, "level%d.budget%d", design_level[k], design_budget[k]);
    else snprintf(out, n, "level%d", design_level[k]);
}
static const char* sequence_names[SEQUENCES] = {"demo", "room640", "7scenes"};

static double cpu_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}


enum { SCENES_FIRST = 150, SCENES_FRAMES = 50 };

/* ---- the designs on one sequence ------------------------------------------------------ */

typedef struct result {
    int ran, frames;
    double median_ms[DESIGNS], p99_ms[DESIGNS], err_max[DESIGNS], err_median[DESIGNS];
    double exact_full_ms; /* median time of the reference: a full exact projection with fill */
    double changed_median;
} result;

static result results[SEQUENCES];

static size_t heap_bytes(void)
{
    struct mallinfo2 mi = mallinfo2();
    return mi.uordblks + mi.hblkhd;
}

typedef struct run_state {
    dynem_sh_projector* p[DESIGNS];
    int started[DESIGNS];
    double* ms[DESIGNS];
    double* err[DESIGNS];
    double* full_ms;
    double* changed;
    int n;
} run_state;

/* One accepted frame: every design's project (first) or update, and their errors. */
static void run_frame(run_state* r, const dynem_em_view* em, const uint32_t* changed, uint32_t nchanged,
                      const float* normals)
{
    float ref[BANDS * BANDS][3], c[BANDS * BANDS][3], Eref[3 * NORMALS], E[3 * NORMALS];
    dynem_sh_projector* full = NULL;
    dynem_sh_projector_desc fd = {.struct_size = sizeof fd, .width = em->width, .height = em->height, .bands = BANDS,
                                  .level = 1};
    double t0 = cpu_ms();
    if (dynem_sh_projector_create(&fd, &full) || dynem_sh_projector_project(full, em, ref)) {
        dynem_sh_projector_destroy(full);
        return;
    }
    double full_ms = cpu_ms() - t0;
    dynem_sh_projector_destroy(full);
    dynem_sh_irradiance_batch(BANDS, (const float(*)[3])ref, NORMALS, normals, Eref);
    int timed = 0;
    for (int k = 0; k < DESIGNS; ++k) {
        double t = cpu_ms();
        dynem_status st = r->started[k] ? dynem_sh_projector_update(r->p[k], em, changed, nchanged, c)
                                        : dynem_sh_projector_project(r->p[k], em, c);
        t = cpu_ms() - t;
        if (st != DYNEM_OK) continue;
        if (r->started[k]) r->ms[k][r->n] = t, timed = 1;
        r->started[k] = 1;
        dynem_sh_irradiance_batch(BANDS, (const float(*)[3])c, NORMALS, normals, E);
        r->err[k][r->n] = dynem_bench_irradiance_rel_rms(E, Eref);
    }
    if (getenv("DYNEM_BENCH_PIPELINE_TRACE")) {
        fprintf(stderr, "frame %d changed %u known %u full %.2f ms:", r->n, nchanged, em->known_count, full_ms);
        for (int k = 0; k < DESIGNS; ++k) {
            dynem_sh_stats ss;
            dynem_sh_projector_stats(r->p[k], &ss);
            fprintf(stderr, "  L%d/%d %.3f ms %.2e (rs %llu)", design_level[k], design_budget[k],
                    r->started[k] ? r->ms[k][r->n] : 0, r->err[k][r->n], (unsigned long long)ss.resyncs);
        }
        fprintf(stderr, "\n");
    }
    if (timed) r->full_ms[r->n] = full_ms, r->changed[r->n] = nchanged, r->n++;
}

static int run_sequence(dynem_bench* b, int seq, dynem_bench_source* q)
{
    dynem_context* ctx = NULL;
    dynem_acquirer* acq = NULL;
    dynem_acquirer_desc ad = {.struct_size = sizeof ad, .depth_width = q->depth_w, .depth_height = q->depth_h};
    dynem_bench_source_origin(q, ad.origin);
    run_state r = {0};
    float* normals = malloc(sizeof(float) * 3 * NORMALS);
    int ok = normals && dynem_context_create(NULL, &ctx) == DYNEM_OK &&
             dynem_acquirer_create(ctx, &ad, &acq) == DYNEM_OK;
    dynem_em_view em = {0};
    if (ok) dynem_acquirer_em(acq, &em);
    r.full_ms = calloc(MAX_FRAMES, sizeof(double)), r.changed = calloc(MAX_FRAMES, sizeof(double));
    ok = ok && r.full_ms && r.changed;
    for (int k = 0; ok && k < DESIGNS; ++k) {
        r.ms[k] = calloc(MAX_FRAMES, sizeof(double)), r.err[k] = calloc(MAX_FRAMES, sizeof(double));
        dynem_sh_projector_desc d = {.struct_size = sizeof d, .width = em.width, .height = em.height, .bands = BANDS,
                                     .incremental = 1, .level = design_level[k], .update_budget = design_budget[k]};
        ok = r.ms[k] && r.err[k] && dynem_sh_projector_create(&d, &r.p[k]) == DYNEM_OK;
    }
    if (ok) {
        dynem_bench_fibonacci_normals(normals);
        for (int i = 0; i < q->frames && r.n < MAX_FRAMES; ++i) {
            dynem_colour_frame c;
            dynem_depth_frame d;
            if (!dynem_bench_source_frame(q, i, &c, &d)) continue;
            if (dynem_acquirer_submit_colour(acq, &c) || dynem_acquirer_submit_depth(acq, &d)) continue;
            dynem_frame_stats fs = {.struct_size = sizeof fs};
            dynem_acquirer_last_stats(acq, &fs);
            const uint32_t* changed = NULL;
            uint32_t n = 0;
            if (!fs.accepted || dynem_acquirer_em(acq, &em) || em.known_count == 0 ||
                dynem_acquirer_changed_texels(acq, &changed, &n))
                continue;
            run_frame(&r, &em, changed, n, normals);
        }
    }
    result* res = &results[seq];
    memset(res, 0, sizeof *res);
    if (ok && r.n > 0) {
        res->ran = 1, res->frames = r.n;
        int def = -1;
        for (int k = 0; k < DESIGNS; ++k) {
            res->median_ms[k] = dynem_bench_quantile(r.ms[k], r.n, 0.5), res->p99_ms[k] = dynem_bench_quantile(r.ms[k], r.n, 0.99);
            res->err_median[k] = dynem_bench_quantile(r.err[k], r.n, 0.5), res->err_max[k] = dynem_bench_quantile(r.err[k], r.n, 1.0);
            if (design_level[k] == DYNEM_SH_LEVEL_DEFAULT && design_budget[k] == DEFAULT_BUDGET) def = k;
        }
        res->exact_full_ms = dynem_bench_quantile(r.full_ms, r.n, 0.5);
        res->changed_median = dynem_bench_quantile(r.changed, r.n, 0.5);
        char name[96];
        for (int k = 0; k < DESIGNS; ++k) {
            char dn[48];
            design_name(k, dn, sizeof dn);
            snprintf(name, sizeof name, "pipeline.sh_update.%s.%s", sequence_names[seq], dn);
            for (int i = 0; i < r.n; ++i) dynem_bench_sample(b, name, r.ms[k][i]);
            dynem_bench_sample_error(b, name, "p99_ms", res->p99_ms[k]);
            dynem_bench_sample_error(b, name, "irradiance_rel_rms_max", res->err_max[k]);
            dynem_bench_sample_error(b, name, "irradiance_rel_rms_median", res->err_median[k]);
            if (def == k) {
                snprintf(name, sizeof name, "pipeline.sh_update.%s", sequence_names[seq]);
                for (int i = 0; i < r.n; ++i) dynem_bench_sample(b, name, r.ms[k][i]);
                dynem_bench_sample_error(b, name, "p99_ms", res->p99_ms[k]);
                dynem_bench_sample_error(b, name, "irradiance_rel_rms_max", res->err_max[k]);
                dynem_bench_sample_error(b, name, "irradiance_rel_rms_median", res->err_median[k]);
            }
        }
        dynem_bench_param(b, "accepted_frames", r.n);
        dynem_bench_param(b, "default_level", DYNEM_SH_LEVEL_DEFAULT);
        dynem_bench_param(b, "changed_texels_median", res->changed_median);
        dynem_bench_param(b, "exact_full_projection_ms", res->exact_full_ms);
    }
    for (int k = 0; k < DESIGNS; ++k) dynem_sh_projector_destroy(r.p[k]), free(r.ms[k]), free(r.err[k]);
    free(r.full_ms), free(r.changed), free(normals);
    dynem_acquirer_destroy(acq);
    dynem_context_destroy(ctx);
    return ok && r.n > 0;
}

/* State bytes of an incremental projector of each design at the pipeline's EM size after
 * a projection of a half-known EM (the fill scratch is allocated by then). */
static void measure_state(int W, int H, double* mb)
{
    float* rgb = malloc(sizeof(float) * 3 * (size_t)W * H);
    uint8_t* known = malloc((size_t)W * H);
    if (!rgb || !known) {
        free(rgb), free(known);
        return;
    }
    for (size_t i = 0; i < (size_t)W * H; ++i) rgb[3 * i] = rgb[3 * i + 1] = rgb[3 * i + 2] = 1.0f, known[i] = (i / W) % 2;
    dynem_em_view em = {.width = W, .height = H, .colour = rgb, .known = known};
    for (int k = 0; k < DESIGNS; ++k) {
        size_t before = heap_bytes();
        dynem_sh_projector* p = NULL;
        float c[BANDS * BANDS][3];
        dynem_sh_projector_desc d = {.struct_size = sizeof d, .width = W, .height = H, .bands = BANDS,
                                     .incremental = 1, .level = design_level[k], .update_budget = design_budget[k]};
        if (dynem_sh_projector_create(&d, &p) == DYNEM_OK && dynem_sh_projector_project(p, &em, c) == DYNEM_OK)
            mb[k] = (double)(heap_bytes() - before) / 1e6;
        dynem_sh_projector_destroy(p);
    }
    free(rgb), free(known);
}

/* ---- table and plot ------------------------------------------------------------------ */

static void write_svg(const char* path)
{
    FILE* f = fopen(path, "w");
    if (!f) return;
    const double X0 = 80, Y0 = 30, PW = 540, PH = 360;
    double lx0 = -2, lx1 = 1.5, ly0 = -7, ly1 = -2; /* 0.01–30 ms, 1e-7–1e-2 */
    const dynem_bench_plot plot = {X0, Y0, PW, PH, lx0, lx1, ly0, ly1};
#define SX(v) dynem_bench_plot_x(&plot, v)
#define SY(v) dynem_bench_plot_y(&plot, v)
    dynem_bench_plot_begin(f, &plot, "pipeline.sh_update: median update time vs irradiance error (levels 1, 2, 4, 8)",
                           "median update time per accepted frame (thread CPU ms, log)",
                           "worst-frame irradiance error vs exact (log)");
    /* the goal: ≤ 1 ms median, ≤ 0.1 % */
    fprintf(f, "<rect x=\"%g\" y=\"%g\" width=\"%g\" height=\"%g\" fill=\"#2a2\" fill-opacity=\"0.08\"/>\n", X0,
            SY(1e-3), SX(1.0) - X0, Y0 + PH - SY(1e-3));
    static const char* colours[SEQUENCES] = {"#1b9e77", "#d95f02", "#7570b3"};
    for (int s = 0; s < SEQUENCES; ++s) {
        const result* r = &results[s];
        if (!r->ran) continue;
        fprintf(f, "<polyline fill=\"none\" stroke=\"%s\" stroke-width=\"1.5\" points=\"", colours[s]);
        for (int k = 1; k < DESIGNS; ++k)
            if (!design_budget[k]) fprintf(f, "%g,%g ", SX(r->median_ms[k]), SY(r->err_max[k]));
        fprintf(f, "\"/>\n");
        for (int k = 0; k < DESIGNS; ++k) {
            double e = k == 0 ? pow(10, ly0) : r->err_max[k]; /* exact: on the axis */
            fprintf(f, "<circle cx=\"%g\" cy=\"%g\" r=\"3\" fill=\"%s\"/><text x=\"%g\" y=\"%g\" font-size=\"9\">%d%s</text>\n",
                    SX(r->median_ms[k]), SY(e), colours[s], SX(r->median_ms[k]) + 4, SY(e) - 4, design_level[k],
                    design_budget[k] ? "b" : "");
        }
        fprintf(f, "<rect x=\"640\" y=\"%d\" width=\"12\" height=\"12\" fill=\"%s\"/><text x=\"658\" y=\"%d\">%s</text>\n",
                40 + 20 * s, colours[s], 50 + 20 * s, sequence_names[s]);
    }
    fprintf(f, "<text x=\"640\" y=\"%d\" font-size=\"10\">labels: level</text>\n<text x=\"640\" y=\"%d\" "
               "font-size=\"10\">level 1 (exact) drawn</text>\n<text x=\"640\" y=\"%d\" font-size=\"10\">on the "
               "bottom axis</text>\n</svg>\n", 50 + 20 * SEQUENCES, 64 + 20 * SEQUENCES, 76 + 20 * SEQUENCES);
    fclose(f);
#undef SX
#undef SY
}

static void write_table(void)
{
    char dir[1024], path[1100];
    snprintf(dir, sizeof dir, "%s", dynem_bench_results_dir());
    mkdir(dir, 0755);
    double mb[DESIGNS] = {0};
    measure_state(2000, 1000, mb);
    snprintf(path, sizeof path, "%s/sh_designs.md", dir);
    FILE* f = fopen(path, "w");
    if (!f) return;
    fprintf(f, "# pipeline.sh_update — SH designs: update time against irradiance error\n\n"
               "Written by `dynem bench --only pipeline.sh_update` (bench/bench_pipeline.c). Per accepted depth frame "
               "of each sequence, the acquirer's 2000×1000 EM goes to one incremental projector per design (5 bands, "
               "fill radius 50 px), all in the same process on the same EMs: a full projection at the first accepted "
               "frame, then dynem_sh_projector_update with the acquirer's changed texels. Time: thread CPU time of "
               "the update (the first frame's projection left out). Error: relative RMS over %d normals (Fibonacci "
               "sphere, 3 channels) of the irradiance against the exact full-resolution projection with fill of the "
               "same EM, worst and median accepted frame. Level 1 is the exact path (its error is float rounding); "
               "level 2^k projects cells of 2^k × 2^k texels with the exact coverage and cell-level fill colours "
               "(include/dynem/sh.h, \"Coarse level\"); .budgetN rebuilds at most N cells per update. Default "
               "level (what a session uses; the pipeline.sh_update.SEQUENCE entries): %d; DYNEM_SH_LEVEL_FAST: %d. State: heap bytes of one incremental projector at 2000×1000 after a "
               "projection of a half-known EM. Analysis: docs/SH.md.\n\n",
            NORMALS, DYNEM_SH_LEVEL_DEFAULT, DYNEM_SH_LEVEL_FAST);
    char load[64];
    dynem_bench_load_average(load, sizeof load);
    fprintf(f, "Machine load average while writing this table: %s (a shared 2-core machine: compare rows of one "
               "sequence, measured in the same run).\n\n", load);
    fprintf(f, "| sequence | accepted frames | changed texels (median) | level | median ms | p99 ms | error worst "
               "frame | error median frame | state MB |\n|---|---|---|---|---|---|---|---|---|\n");
    for (int s = 0; s < SEQUENCES; ++s) {
        const result* r = &results[s];
        if (!r->ran) {
            fprintf(f, "| %s | not run | | | | | | | |\n", sequence_names[s]);
            continue;
        }
        for (int k = 0; k < DESIGNS; ++k) {
            char dn[48];
            design_name(k, dn, sizeof dn);
            fprintf(f, "| %s | %d | %.0f | %s%s | %.3f | %.3f | %.2e | %.2e | %.1f |\n", sequence_names[s], r->frames,
                    r->changed_median, dn, design_level[k] == 1 ? " (exact)" : "", r->median_ms[k], r->p99_ms[k],
                    r->err_max[k], r->err_median[k], mb[k]);
        }
        fprintf(f, "| %s | | | exact full projection with fill (the reference) | %.3f | | | | |\n", sequence_names[s],
                r->exact_full_ms);
    }
    fclose(f);
    snprintf(path, sizeof path, "%s/sh_designs.svg", dir);
    write_svg(path);
}

static void bench_sequence(dynem_bench* b, int seq, dynem_bench_source* q, int made)
{
    dynem_bench_set_reps(b, 1, 0);
    if (!made || !run_sequence(b, seq, q)) {
        dynem_bench_skip(b, seq == 2 ? "7-Scenes frames absent (../shared/data/rgbd/7scenes)"
                                     : "could not make the sequence, the acquirer or the projectors");
        return;
    }
    dynem_bench_param_str(b, "table", "bench/results/sh_designs.md");
    write_table();
}

DYNEM_BENCH(pipeline_sh_update_demo, "pipeline.sh_update.demo")
{
    dynem_bench_source q = {0};
    int made = dynem_bench_source_synth(&q, 90, 30, 0, 0, 0, 0);
    bench_sequence(b, 0, &q, made);
    dynem_bench_source_free(&q);
}

DYNEM_BENCH(pipeline_sh_update_room640, "pipeline.sh_update.room640")
{
    dynem_bench_source q = {0};
    int made = dynem_bench_source_synth(&q, 60, 0, 640, 480, 640, 480);
    bench_sequence(b, 1, &q, made);
    dynem_bench_source_free(&q);
}

DYNEM_BENCH(pipeline_sh_update_7scenes, "pipeline.sh_update.7scenes")
{
    dynem_bench_source q = {0};
    int made = dynem_bench_source_scenes(&q, SCENES_FIRST, SCENES_FRAMES);
    bench_sequence(b, 2, &q, made);
    dynem_bench_source_free(&q);
}
