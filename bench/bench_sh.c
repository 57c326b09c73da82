/* bench_sh.c — SH stage: full projection, incremental update, and the bands × EM-size
 * sweep of speed against irradiance error (table + SVG under bench/results/). */
#include "bench.h"
#include "bench_results.h"
#include "dynem/image.h"
#include "dynem/sh.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#define PI_D 3.14159265358979323846

static uint64_t rng(uint64_t* s)
{
    *s ^= *s << 13, *s ^= *s >> 7, *s ^= *s << 17;
    return *s;
}
/* Thread CPU time in ms: robust against other processes on a shared machine (the
 * harness's wall-clock medians are not). */
static double cpu_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static double uni(uint64_t* s) { return (double)(rng(s) >> 11) * (1.0 / 9007199254740992.0); }

/* The projector's input over the bench's arrays (W and H in scope). */
#define EM_VIEW(colour_, known_) (&(dynem_em_view){.width = W, .height = H, .colour = (colour_), .known = (known_)})

/* A probe resampled to W×H (bilinear, wrapping in φ), or a synthetic sky + sun. */
static float* make_em(int W, int H, const char** source)
{
    float* rgb = malloc(sizeof(float) * 3 * (size_t)W * H);
    if (!rgb) return NULL;
    char path[1024];
    snprintf(path, sizeof path, "%s/probes/uffizi.hdr", dynem_bench_data_dir());
    dynem_image img;
    if (dynem_image_load(path, &img) == DYNEM_OK) {
        *source = "probes/uffizi.hdr resampled";
        for (int v = 0; v < H; ++v) {
            double fy = (v + 0.5) * img.height / H - 0.5;
            int y0 = (int)floor(fy);
            double ty = fy - y0;
            int ya = y0 < 0 ? 0 : y0, yb = y0 + 1 >= img.height ? img.height - 1 : y0 + 1;
            for (int u = 0; u < W; ++u) {
                double fx = (u + 0.5) * img.width / W - 0.5;
                int x0 = (int)floor(fx);
                double tx = fx - x0;
                int xa = (x0 + img.width) % img.width, xb = (x0 + 1) % img.width;
                for (int c = 0; c < 3; ++c) {
                    const float* p = img.rgb;
                    double a = p[3 * ((size_t)ya * img.width + xa) + c] * (1 - tx) + p[3 * ((size_t)ya * img.width + xb) + c] * tx;
                    double b = p[3 * ((size_t)yb * img.width + xa) + c] * (1 - tx) + p[3 * ((size_t)yb * img.width + xb) + c] * tx;
                    rgb[3 * ((size_t)v * W + u) + c] = (float)(a * (1 - ty) + b * ty);
                }
            }
        }
        dynem_image_free(&img);
        return rgb;
    }
    *source = "synthetic sky + sun";
    for (int v = 0; v < H; ++v)
        for (int u = 0; u < W; ++u) {
            double t = PI_D * (v + 0.5) / H, p = 2 * PI_D * (u + 0.5) / W;
            double d[3] = {sin(t) * sin(p), cos(t), sin(t) * cos(p)};
            double sun = d[0] * 0.3 + d[1] * 0.8 + d[2] * 0.52 > 0.999 ? 500.0 : 0.0;
            for (int c = 0; c < 3; ++c) rgb[3 * ((size_t)v * W + u) + c] = (float)(0.3 + 0.5 * d[1] * d[1] + sun);
        }
    return rgb;
}

static double rel_dev(int n, const float (*a)[3], const double (*b)[3])
{
    double num = 0, den = 0;
    for (int i = 0; i < n; ++i)
        for (int c = 0; c < 3; ++c) num = fmax(num, fabs(a[i][c] - b[i][c])), den = fmax(den, fabs(b[i][c]));
    return den > 0 ? num / den : num;
}

DYNEM_BENCH(sh_project, "sh.project")
{
    enum { W = 2000, H = 1000, B = 5 };
    const char* source;
    float* rgb = make_em(W, H, &source);
    dynem_sh_projector* p = NULL;
    dynem_sh_projector_desc d = {.width = W, .height = H, .bands = B};
    if (!rgb || dynem_sh_projector_create(&d, &p)) {
        dynem_bench_skip(b, "out of memory");
        free(rgb);
        return;
    }
    dynem_bench_param(b, "width", W), dynem_bench_param(b, "height", H), dynem_bench_param(b, "bands", B);
    dynem_bench_param(b, "threads", 1), dynem_bench_param_str(b, "em", source);
    float c[B * B][3];
    int it = 0;
    while (dynem_bench_iterate(b)) {
        double t0 = cpu_ms();
        dynem_sh_projector_project(p, EM_VIEW(rgb, NULL), c);
        if (it++ >= 2) dynem_bench_sample(b, "sh.project.thread_cpu", cpu_ms() - t0); /* after warm-up */
    }
    static double ref[B * B][3];
    double r0 = cpu_ms();
    dynem_sh_project_reference(W, H, B, 0, rgb, NULL, ref, NULL);
    dynem_bench_sample(b, "sh.project.reference_direct_double_thread_cpu", cpu_ms() - r0);
    dynem_bench_error(b, "max_rel_dev", rel_dev(B * B, (const float (*)[3])c, (const double (*)[3])ref));
    /* the same with 10 % of the texels missing (fill path) */
    uint8_t* known = malloc((size_t)W * H);
    if (known) {
        uint64_t s = 3;
        memset(known, 1, (size_t)W * H);
        for (int k = 0; k < 40; ++k) {
            int cu = (int)(uni(&s) * W), cv = (int)(uni(&s) * H);
            for (int v = cv - 35; v < cv + 35; ++v)
                for (int u = cu - 35; u < cu + 35; ++u)
                    if (v >= 0 && v < H) known[(size_t)v * W + (u + W) % W] = 0;
        }
        for (int r = 0; r < 5; ++r) {
            double t0 = dynem_bench_now_ms(), c0 = cpu_ms();
            dynem_sh_projector_project(p, EM_VIEW(rgb, known), c);
            dynem_bench_sample(b, "sh.project.with_fill", dynem_bench_now_ms() - t0);
            dynem_bench_sample(b, "sh.project.with_fill_thread_cpu", cpu_ms() - c0);
        }
        dynem_sh_project_reference(W, H, B, 0, rgb, known, ref, NULL);
        dynem_bench_sample_error(b, "sh.project.with_fill", "max_rel_dev",
                                 rel_dev(B * B, (const float (*)[3])c, (const double (*)[3])ref));
        /* about half of the EM unknown in large patches (a device that has seen half of
         * the room): the fill dominates */
        memset(known, 1, (size_t)W * H);
        size_t unknown = 0;
        while (unknown < (size_t)W * H / 2) {
            int pw = 100 + (int)(uni(&s) * 300), ph = 50 + (int)(uni(&s) * 150);
            int cu = (int)(uni(&s) * W), cv = (int)(uni(&s) * H);
            for (int v = cv; v < cv + ph && v < H; ++v)
                for (int u = cu; u < cu + pw; ++u) {
                    uint8_t* k = &known[(size_t)v * W + u % W];
                    unknown += *k, *k = 0;
                }
        }
        for (int r = 0; r < 7; ++r) {
            double t0 = dynem_bench_now_ms(), c0 = cpu_ms();
            dynem_sh_projector_project(p, EM_VIEW(rgb, known), c);
            if (r < 2) continue; /* warm-up */
            dynem_bench_sample(b, "sh.project.half_missing", dynem_bench_now_ms() - t0);
            dynem_bench_sample(b, "sh.project.half_missing_thread_cpu", cpu_ms() - c0);
        }
        dynem_sh_stats hs;
        dynem_sh_projector_stats(p, &hs);
        dynem_sh_project_reference(W, H, B, 0, rgb, known, ref, NULL);
        dynem_bench_sample_error(b, "sh.project.half_missing", "max_rel_dev",
                                 rel_dev(B * B, (const float (*)[3])c, (const double (*)[3])ref));
        dynem_bench_sample_error(b, "sh.project.half_missing", "unknown_fraction", (double)unknown / ((double)W * H));
        dynem_bench_sample_error(b, "sh.project.half_missing", "skipped_fraction", (double)hs.skipped / ((double)W * H));
        free(known);
    }
    dynem_sh_projector_destroy(p);
    free(rgb);
}

/* A depth frame's footprint in the EM: a ragged blob of ~20k texels that follows a
 * camera sweep, with new colours, some texels learned and a few forgotten. */
typedef struct frame {
    uint32_t* idx;
    size_t n;
} frame;

static size_t footprint(int W, int H, int f, uint64_t* s, uint32_t* idx)
{
    int cu = (int)(W * 0.5 + 0.45 * W * sin(f * 0.05)) % W, cv = (int)(H * (0.5 + 0.2 * sin(f * 0.031)));
    size_t n = 0;
    for (int v = cv - 80; v < cv + 80; ++v) { /* an ellipse of 160 × 200 texels, 80 % hit */
        if (v < 0 || v >= H) continue;
        double rr = 1 - pow((v - cv) / 80.0, 2);
        int half = (int)(100 * sqrt(rr > 0 ? rr : 0));
        for (int du = -half; du < half; ++du)
            if (uni(s) < 0.8) idx[n++] = (uint32_t)((size_t)v * W + ((cu + du) % W + W) % W);
    }
    return n;
}

DYNEM_BENCH(sh_incremental, "sh.incremental")
{
    enum { W = 2000, H = 1000, B = 5, FRAMES = 64 };
    const char* source;
    float* rgb = make_em(W, H, &source);
    uint8_t* known = malloc((size_t)W * H);
    uint32_t* buf = malloc(sizeof(uint32_t) * 40000 * FRAMES);
    dynem_sh_projector *p = NULL, *full = NULL;
    dynem_sh_projector_desc d = {.width = W, .height = H, .bands = B, .incremental = 1, .level = 1};
    dynem_sh_projector_desc df = {.width = W, .height = H, .bands = B};
    if (!rgb || !known || !buf || dynem_sh_projector_create(&d, &p) || dynem_sh_projector_create(&df, &full)) {
        dynem_bench_skip(b, "out of memory");
        goto done;
    }
    uint64_t s = 11;
    for (size_t i = 0; i < (size_t)W * H; ++i) known[i] = (i / W) > (size_t)H / 3; /* top third unseen */
    frame frames[FRAMES];
    size_t total = 0;
    for (int f = 0; f < FRAMES; ++f) {
        frames[f].idx = buf + 40000 * f;
        frames[f].n = footprint(W, H, f, &s, frames[f].idx);
        total += frames[f].n;
    }
    float c[B * B][3];
    dynem_sh_projector_project(p, EM_VIEW(rgb, known), c);
    dynem_bench_set_reps(b, 60, 4);
    dynem_bench_param(b, "width", W), dynem_bench_param(b, "height", H), dynem_bench_param(b, "bands", B);
    dynem_bench_param(b, "fill_radius", 50);
    dynem_bench_param(b, "mean_changed_texels", (double)total / FRAMES);
    int f = 0;
    double update_ms = 0, changed = 0;
    while (dynem_bench_iterate(b)) {
        frame* fr = &frames[f++ % FRAMES];
        for (size_t k = 0; k < fr->n; ++k) { /* the acquisition writes the frame (cheap) */
            uint32_t g = fr->idx[k];
            known[g] = uni(&s) > 0.03;
            for (int ch = 0; ch < 3; ++ch) rgb[3 * (size_t)g + ch] = (float)(uni(&s) * 2.0);
        }
        double t0 = dynem_bench_now_ms(), c0 = cpu_ms();
        dynem_sh_projector_update(p, EM_VIEW(rgb, known), fr->idx, fr->n, c);
        double dt = dynem_bench_now_ms() - t0;
        dynem_bench_sample(b, "sh.incremental.update_only", dt);
        dynem_bench_sample(b, "sh.incremental.update_thread_cpu", cpu_ms() - c0);
        update_ms += dt, changed += (double)fr->n;
    }
    dynem_bench_sample_error(b, "sh.incremental.update_only", "ns_per_changed_texel", update_ms * 1e6 / changed);
    dynem_bench_error(b, "ns_per_changed_texel", update_ms * 1e6 / changed);
    float ref[B * B][3];
    dynem_sh_projector_project(full, EM_VIEW(rgb, known), ref);
    double num = 0, den = 0;
    for (int i = 0; i < B * B; ++i)
        for (int ch = 0; ch < 3; ++ch) num = fmax(num, fabs(c[i][ch] - ref[i][ch])), den = fmax(den, fabs(ref[i][ch]));
    dynem_bench_error(b, "drift_vs_full_rel", num / den);
    double t0 = dynem_bench_now_ms();
    dynem_sh_projector_project(full, EM_VIEW(rgb, known), ref);
    dynem_bench_sample(b, "sh.incremental.full_with_fill_for_comparison", dynem_bench_now_ms() - t0);
done:
    dynem_sh_projector_destroy(p);
    dynem_sh_projector_destroy(full);
    free(rgb), free(known), free(buf);
}

/* ---- sweep ------------------------------------------------------------------------------ */

enum { SWEEP_NORMALS = 48, SWEEP_SIZES = 4, SWEEP_BANDS = 8 };

static void sweep_normals(double (*n)[3])
{
    for (int k = 0; k < SWEEP_NORMALS; ++k) {
        double y = 1 - 2 * (k + 0.5) / SWEEP_NORMALS, r = sqrt(1 - y * y), ph = k * 2.399963229728653;
        n[k][0] = r * sin(ph), n[k][1] = y, n[k][2] = r * cos(ph);
    }
}

static void brute_irradiance(int W, int H, const float* rgb, double (*n)[3], double (*E)[3])
{
    memset(E, 0, sizeof(double) * 3 * SWEEP_NORMALS);
    for (int v = 0; v < H; ++v) {
        double t = PI_D * (v + 0.5) / H, dw = (2 * PI_D / W) * 2 * sin(t) * sin(PI_D / (2.0 * H));
        double rowE[SWEEP_NORMALS][3] = {{0}};
        for (int u = 0; u < W; ++u) {
            double p = 2 * PI_D * (u + 0.5) / W, d[3] = {sin(t) * sin(p), cos(t), sin(t) * cos(p)};
            const float* L = rgb + 3 * ((size_t)v * W + u);
            for (int k = 0; k < SWEEP_NORMALS; ++k) {
                double c = n[k][0] * d[0] + n[k][1] * d[1] + n[k][2] * d[2];
                if (c > 0) rowE[k][0] += L[0] * c, rowE[k][1] += L[1] * c, rowE[k][2] += L[2] * c;
            }
        }
        for (int k = 0; k < SWEEP_NORMALS; ++k)
            for (int ch = 0; ch < 3; ++ch) E[k][ch] += rowE[k][ch] * dw;
    }
}

static void write_svg(const char* path, const int* sizes_w, double ms[SWEEP_SIZES][SWEEP_BANDS],
                      double err[SWEEP_SIZES][SWEEP_BANDS])
{
    FILE* f = fopen(path, "w");
    if (!f) return;
    const double X0 = 70, Y0 = 30, PW = 560, PH = 360;
    double lo_ms = 1e9, hi_ms = 0, lo_e = 1e9, hi_e = 0;
    for (int s = 0; s < SWEEP_SIZES; ++s)
        for (int bi = 0; bi < SWEEP_BANDS; ++bi) {
            lo_ms = fmin(lo_ms, ms[s][bi]), hi_ms = fmax(hi_ms, ms[s][bi]);
            lo_e = fmin(lo_e, err[s][bi]), hi_e = fmax(hi_e, err[s][bi]);
        }
    double lx0 = floor(log10(lo_ms)), lx1 = ceil(log10(hi_ms)), ly0 = floor(log10(lo_e)), ly1 = ceil(log10(hi_e));
    if (lx1 <= lx0) lx1 = lx0 + 1;
    if (ly1 <= ly0) ly1 = ly0 + 1;
    const dynem_bench_plot plot = {X0, Y0, PW, PH, lx0, lx1, ly0, ly1};
#define SX(v) dynem_bench_plot_x(&plot, v)
#define SY(v) dynem_bench_plot_y(&plot, v)
    dynem_bench_plot_begin(f, &plot, "sh.sweep: projection time vs irradiance error (bands 1–8)",
                           "median projection time (one thread, CPU ms, log)",
                           "irradiance RMS error vs brute force (log)");
    static const char* colours[SWEEP_SIZES] = {"#1b9e77", "#d95f02", "#7570b3", "#e7298a"};
    for (int s = 0; s < SWEEP_SIZES; ++s) {
        fprintf(f, "<polyline fill=\"none\" stroke=\"%s\" stroke-width=\"1.5\" points=\"", colours[s]);
        for (int bi = 0; bi < SWEEP_BANDS; ++bi) fprintf(f, "%g,%g ", SX(ms[s][bi]), SY(err[s][bi]));
        fprintf(f, "\"/>\n");
        for (int bi = 0; bi < SWEEP_BANDS; ++bi)
            fprintf(f, "<circle cx=\"%g\" cy=\"%g\" r=\"3\" fill=\"%s\"/><text x=\"%g\" y=\"%g\" font-size=\"9\">%d</text>\n",
                    SX(ms[s][bi]), SY(err[s][bi]), colours[s], SX(ms[s][bi]) + 4, SY(err[s][bi]) - 4, bi + 1);
        fprintf(f, "<rect x=\"650\" y=\"%d\" width=\"12\" height=\"12\" fill=\"%s\"/><text x=\"668\" y=\"%d\">%dx%d</text>\n",
                40 + 20 * s, colours[s], 50 + 20 * s, sizes_w[s], sizes_w[s] / 2);
    }
    fprintf(f, "<text x=\"650\" y=\"%d\" font-size=\"10\">labels: bands</text>\n</svg>\n", 50 + 20 * SWEEP_SIZES);
    fclose(f);
#undef SX
#undef SY
}

DYNEM_BENCH(sh_sweep, "sh.sweep")
{
    static const int sizes_w[SWEEP_SIZES] = {500, 1000, 2000, 4000};
    static double ms[SWEEP_SIZES][SWEEP_BANDS], err[SWEEP_SIZES][SWEEP_BANDS];
    double n[SWEEP_NORMALS][3], E[SWEEP_NORMALS][3];
    sweep_normals(n);
    const char* source = "";
    dynem_bench_set_reps(b, 1, 0);
    while (dynem_bench_iterate(b)) {
        for (int s = 0; s < SWEEP_SIZES; ++s) {
            int W = sizes_w[s], H = W / 2;
            float* rgb = make_em(W, H, &source);
            if (!rgb) continue;
            brute_irradiance(W, H, rgb, n, E);
            double rms = 0;
            for (int k = 0; k < SWEEP_NORMALS; ++k)
                for (int ch = 0; ch < 3; ++ch) rms += E[k][ch] * E[k][ch];
            for (int B = 1; B <= SWEEP_BANDS; ++B) {
                dynem_sh_projector* p = NULL;
                dynem_sh_projector_desc d = {.width = W, .height = H, .bands = B};
                if (dynem_sh_projector_create(&d, &p)) continue;
                float c[SWEEP_BANDS * SWEEP_BANDS][3];
                char name[64];
                snprintf(name, sizeof name, "sh.sweep.%dx%d.b%d", W, H, B);
                double t[4];
                dynem_sh_projector_project(p, EM_VIEW(rgb, NULL), c); /* warm-up */
                for (int r = 0; r < 3; ++r) {
                    double t0 = cpu_ms(); /* thread CPU time: robust on a shared machine */
                    dynem_sh_projector_project(p, EM_VIEW(rgb, NULL), c);
                    t[r] = cpu_ms() - t0;
                    dynem_bench_sample(b, name, t[r]);
                }
                double med = t[0] < t[1] ? (t[1] < t[2] ? t[1] : (t[0] < t[2] ? t[2] : t[0]))
                                         : (t[0] < t[2] ? t[0] : (t[1] < t[2] ? t[2] : t[1]));
                double num = 0;
                for (int k = 0; k < SWEEP_NORMALS; ++k) {
                    float nf[3] = {(float)n[k][0], (float)n[k][1], (float)n[k][2]}, e[3];
                    dynem_sh_irradiance(B, (const float (*)[3])c, nf, e);
                    for (int ch = 0; ch < 3; ++ch) num += (e[ch] - E[k][ch]) * (e[ch] - E[k][ch]);
                }
                ms[s][B - 1] = med, err[s][B - 1] = sqrt(num / rms);
                dynem_bench_sample_error(b, name, "irradiance_rel_rms", err[s][B - 1]);
                dynem_sh_projector_destroy(p);
            }
            free(rgb);
        }
    }
    dynem_bench_param_str(b, "em", source);
    char dir[1024], path[1100];
    snprintf(dir, sizeof dir, "%s", dynem_bench_results_dir());
    mkdir(dir, 0755);
    snprintf(path, sizeof path, "%s/sh_sweep.md", dir);
    FILE* f = fopen(path, "w");
    if (f) {
        fprintf(f, "# sh.sweep — projection time (median of 3, one thread, thread CPU time) and irradiance error\n\n");
        fprintf(f, "EM: %s. Error: relative RMS of the B-band SH irradiance against brute-force cosine convolution of "
                   "the same EM in double, at %d normals (truncation + implementation).\n\n",
                source, SWEEP_NORMALS);
        char load[64];
        dynem_bench_load_average(load, sizeof load);
        fprintf(f, "Machine load average while writing this table: %s (timings on a shared machine vary "
                   "up to 2x with load).\n\n", load);
        fprintf(f, "| EM | bands | ms | irradiance rel. RMS error |\n|---|---|---|---|\n");
        for (int s = 0; s < SWEEP_SIZES; ++s)
            for (int B = 1; B <= SWEEP_BANDS; ++B)
                fprintf(f, "| %dx%d | %d | %.3f | %.4g %% |\n", sizes_w[s], sizes_w[s] / 2, B, ms[s][B - 1],
                        100 * err[s][B - 1]);
        fclose(f);
    }
    snprintf(path, sizeof path, "%s/sh_sweep.svg", dir);
    write_svg(path, sizes_w, ms, err);
    dynem_bench_param_str(b, "table", "bench/results/sh_sweep.md");
    dynem_bench_param_str(b, "plot", "bench/results/sh_sweep.svg");
}

/* ---- small per-frame operations ------------------------------------------------------- */

DYNEM_BENCH(sh_ops, "sh.ops")
{
    /* the per-frame extras a renderer may call: rotation (8 bands), irradiance at 35,947
     * normals (the bunny's vertex count), auto window (5 bands, a tiny-sun EM) */
    enum { B = 8, N = 35947, W = 256, H = 128 };
    float c[B * B][3], out[B * B][3], R[9] = {0.36f, 0.48f, -0.8f, -0.8f, 0.6f, 0.0f, 0.48f, 0.64f, 0.6f};
    uint64_t s = 1;
    for (int i = 0; i < B * B; ++i)
        for (int ch = 0; ch < 3; ++ch) c[i][ch] = (float)(uni(&s) - 0.5) * (i ? 0.3f : 2.0f);
    float* normals = malloc(sizeof(float) * 3 * N);
    float* E = malloc(sizeof(float) * 3 * N);
    float* rgb = malloc(sizeof(float) * 3 * W * H);
    if (!normals || !E || !rgb) {
        dynem_bench_skip(b, "out of memory");
        free(normals), free(E), free(rgb);
        return;
    }
    for (int k = 0; k < N; ++k) {
        double y = 1 - 2 * (k + 0.5) / N, r = sqrt(1 - y * y), ph = k * 2.399963229728653;
        normals[3 * k] = (float)(r * sin(ph)), normals[3 * k + 1] = (float)y, normals[3 * k + 2] = (float)(r * cos(ph));
    }
    for (int v = 0; v < H; ++v)
        for (int u = 0; u < W; ++u) {
            double t = PI_D * (v + 0.5) / H, p = 2 * PI_D * (u + 0.5) / W;
            double d[3] = {sin(t) * sin(p), cos(t), sin(t) * cos(p)};
            double L = 0.1 + (d[0] * 0.3 + d[1] * 0.8 - d[2] * 0.52 > cos(0.03) ? 1e4 : 0);
            for (int ch = 0; ch < 3; ++ch) rgb[3 * (v * W + u) + ch] = (float)L;
        }
    float sun[25][3];
    dynem_sh_projector* p = NULL;
    dynem_sh_projector_desc d = {.width = W, .height = H, .bands = 5};
    if (dynem_sh_projector_create(&d, &p) == DYNEM_OK) dynem_sh_projector_project(p, EM_VIEW(rgb, NULL), sun);
    dynem_sh_projector_destroy(p);
    dynem_bench_set_reps(b, 15, 1);
    dynem_bench_param(b, "rotate_bands", B), dynem_bench_param(b, "irradiance_normals", N);
    dynem_sh_window_result wr = {0};
    while (dynem_bench_iterate(b)) {
        double t0 = dynem_bench_now_ms();
        dynem_sh_rotate(B, R, (const float (*)[3])c, out);
        double t1 = dynem_bench_now_ms();
        dynem_sh_irradiance_batch(5, (const float (*)[3])c, N, normals, E);
        double t2 = dynem_bench_now_ms();
        float w[25][3];
        memcpy(w, sun, sizeof w);
        dynem_sh_window(5, w, DYNEM_SH_WINDOW_AUTO, 0, &wr);
        double t3 = dynem_bench_now_ms();
        dynem_bench_sample(b, "sh.ops.rotate_8_bands", t1 - t0);
        dynem_bench_sample(b, "sh.ops.irradiance_batch_5_bands", t2 - t1);
        dynem_bench_sample(b, "sh.ops.window_auto_5_bands", t3 - t2);
    }
    dynem_bench_sample_error(b, "sh.ops.window_auto_5_bands", "min_irradiance_after", wr.min_irradiance);
    dynem_bench_sample_error(b, "sh.ops.window_auto_5_bands", "min_irradiance_before", wr.min_irradiance_before);
    free(normals), free(E), free(rgb);
}
