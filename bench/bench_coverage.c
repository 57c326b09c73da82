/* bench_coverage.c — lighting.coverage_sweep: the SH lighting of a partly scanned room
 * against the whole room's, for each unseen-direction policy (dynem_sh_unseen).
 *
 * Scene: the synthetic room (tests/support/synth.h) seen from its EM origin; its
 * analytic EM (true radiance, the ceiling light unclipped at 6) is the ground truth, and
 * its SH (5 bands, every texel known) the reference. A partial scan is that EM masked by
 * what a limited sweep's frusta see from the origin (the cheaper stand-in for running the
 * acquirer: it isolates the unseen directions from the acquisition's own errors). The
 * sweep is a user turning round while tilting: frames of 60° × 50° at yaw steps of 5°,
 * four pitches (±22.5°, ±67.5°) per yaw, stopped at the first frame whose union reaches
 * the target coverage (20, 40, 60, 80, 100 % of the sphere). Variants:
 *   light seen   — each yaw's frames from the top down: the light is in view early;
 *   light missed — the three lower pitches all round first, the top row last: below
 *                  100 % the light (and most of the ceiling) is never seen;
 *   light off    — the light seen variant with the light painted over by its row's
 *                  other texels (a room without a bright source).
 * Error: relative RMS irradiance over 2000 Fibonacci normals, RGB (bench_results.h),
 * against the whole room's SH; also the upward (+Y) irradiance's relative error. The
 * EM is 1000 × 500 with a fill radius of 25 px: the session's 2000 × 1000 and 50 px in
 * angle (9°), at a quarter of the cost. Table and plot: bench/results/coverage_sweep.md
 * and .svg. Timed: the default policy's full projection of the 40 % "light seen" EM. */
#include "bench.h"
#include "bench_results.h"
#include "bench_sources.h"
#include "dynem/sh.h"

#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PI_D 3.14159265358979323846

enum { EM_W = 1000, EM_H = 500, FILL = 25, BANDS = 5, NCOV = 5, NPOL = 4, NVAR = 3, YAWS = 72, PITCHES = 4 };
static const double coverage_target[NCOV] = {0.2, 0.4, 0.6, 0.8, 1.0};
static const dynem_sh_unseen policy[NPOL] = {DYNEM_SH_UNSEEN_ZERO, DYNEM_SH_UNSEEN_SCALE,
                                             DYNEM_SH_UNSEEN_HEMISPHERE, DYNEM_SH_UNSEEN_LATITUDE};
static const char* policy_name[NPOL] = {"zero", "scale", "hemisphere", "latitude"};
static const char* variant_name[NVAR] = {"light seen", "light missed", "light off"};
static const double pitch_deg[PITCHES] = {67.5, 22.5, -22.5, -67.5}; /* top first */

typedef struct result {
    double coverage[NCOV];           /* reached */
    double err[NCOV][NPOL], up_err[NCOV][NPOL];
    double light_seen[NCOV];         /* share of the light's texels seen */
} result;

/* The sweep's frame k: yaw-major, pitches top first; "missed": the three lower pitches
 * all round, then the top row. */
static void frame_angles(int missed, int k, double* yaw, double* pitch)
{
    int row_frames = YAWS * (PITCHES - 1);
    if (!missed) {
        *yaw = 5.0 * (k / PITCHES), *pitch = pitch_deg[k % PITCHES];
    } else if (k < row_frames) {
        *yaw = 5.0 * (k / (PITCHES - 1)), *pitch = pitch_deg[1 + k % (PITCHES - 1)];
    } else {
        *yaw = 5.0 * (k - row_frames), *pitch = pitch_deg[0];
    }
    *yaw *= PI_D / 180, *pitch *= PI_D / 180;
}

/* first[g]: the first frame whose frustum holds texel g's direction (INT_MAX: none). */
static void first_seen(int missed, int* first)
{
    const int frames = YAWS * PITCHES;
    const double th = tan(30 * PI_D / 180), tv = tan(25 * PI_D / 180);
    double F[YAWS * PITCHES][9];
    for (int k = 0; k < frames; ++k) {
        double y, p;
        frame_angles(missed, k, &y, &p);
        double f[3] = {cos(p) * sin(y), sin(p), cos(p) * cos(y)}, r[3] = {cos(y), 0, -sin(y)},
               u[3] = {-sin(p) * sin(y), cos(p), -sin(p) * cos(y)};
        memcpy(F[k], f, sizeof f), memcpy(F[k] + 3, r, sizeof r), memcpy(F[k] + 6, u, sizeof u);
    }
    for (int v = 0; v < EM_H; ++v)
        for (int u = 0; u < EM_W; ++u) {
            double t = PI_D * (v + 0.5) / EM_H, ph = 2 * PI_D * (u + 0.5) / EM_W;
            double d[3] = {sin(t) * sin(ph), cos(t), sin(t) * cos(ph)};
            int got = INT_MAX;
            for (int k = 0; k < frames && got == INT_MAX; ++k) {
                const double* c = F[k];
                double z = d[0] * c[0] + d[1] * c[1] + d[2] * c[2];
                if (z <= 0) continue;
                double x = d[0] * c[3] + d[1] * c[4] + d[2] * c[5], yy = d[0] * c[6] + d[1] * c[7] + d[2] * c[8];
                if (fabs(x) <= th * z && fabs(yy) <= tv * z) got = k;
            }
            first[v * EM_W + u] = got;
        }
}

static double texel_solid(int v)
{
    return (2 * PI_D / EM_W) * (cos(PI_D * v / EM_H) - cos(PI_D * (v + 1) / EM_H));
}

/* The light's texels (over-bright: any channel > 2) painted with their row's mean of the
 * others. */
static void light_off(float* rgb, const uint8_t* light)
{
    for (int v = 0; v < EM_H; ++v) {
        double s[3] = {0, 0, 0};
        int n = 0;
        for (int u = 0; u < EM_W; ++u)
            if (!light[v * EM_W + u]) {
                for (int c = 0; c < 3; ++c) s[c] += rgb[3 * (v * EM_W + u) + c];
                n++;
            }
        for (int u = 0; u < EM_W && n; ++u)
            if (light[v * EM_W + u])
                for (int c = 0; c < 3; ++c) rgb[3 * (v * EM_W + u) + c] = (float)(s[c] / n);
    }
}

static int project(const float* rgb, const uint8_t* known, dynem_sh_unseen unseen, float (*c)[3])
{
    dynem_sh_projector* p = NULL;
    dynem_sh_projector_desc d = {.struct_size = sizeof d, .width = EM_W, .height = EM_H, .bands = BANDS,
                                 .fill_radius = FILL, .unseen = unseen};
    int ok = dynem_sh_projector_create(&d, &p) == DYNEM_OK && dynem_sh_projector_project(p, &(dynem_em_view){.width = EM_W, .height = EM_H, .colour = rgb, .known = known}, c) == DYNEM_OK;
    dynem_sh_projector_destroy(p);
    return ok;
}

static void irradiance(const float (*c)[3], const float* normals, float* E)
{
    dynem_sh_irradiance_batch(BANDS, c, DYNEM_BENCH_NORMALS, normals, E);
}

static int run_variant(int var, const float* truth, const uint8_t* light, const float* normals, result* r,
                       uint8_t* known_out40)
{
    size_t n = (size_t)EM_W * EM_H;
    float* rgb = malloc(sizeof(float) * 3 * n);
    int* first = malloc(sizeof(int) * n);
    uint8_t* known = malloc(n);
    float *E = malloc(sizeof(float) * 3 * DYNEM_BENCH_NORMALS), *Eref = malloc(sizeof(float) * 3 * DYNEM_BENCH_NORMALS);
    int ok = rgb && first && known && E && Eref;
    if (ok) {
        memcpy(rgb, truth, sizeof(float) * 3 * n);
        if (var == 2) light_off(rgb, light);
        first_seen(var == 1, first);
    }
    float ref[BANDS * BANDS][3], c[BANDS * BANDS][3];
    ok = ok && project(rgb, NULL, DYNEM_SH_UNSEEN_ZERO, ref);
    if (ok) irradiance((const float(*)[3])ref, normals, Eref);
    const float up[3] = {0, 1, 0};
    float up_ref[3] = {0}, up_got[3];
    if (ok) dynem_sh_irradiance(BANDS, (const float(*)[3])ref, up, up_ref);
    for (int ci = 0; ok && ci < NCOV; ++ci) {
        /* the first frame count whose union reaches the target */
        int frames = YAWS * PITCHES;
        double cov = 0;
        for (int k = 1; k <= YAWS * PITCHES; ++k) {
            cov = 0;
            for (int v = 0; v < EM_H; ++v) {
                int m = 0;
                for (int u = 0; u < EM_W; ++u) m += first[v * EM_W + u] < k;
                cov += m * texel_solid(v);
            }
            cov /= 4 * PI_D;
            if (cov >= coverage_target[ci] - 1e-9 || k == YAWS * PITCHES) {
                frames = k;
                break;
            }
        }
        size_t lit = 0, lit_seen = 0;
        for (size_t g = 0; g < n; ++g) {
            known[g] = first[g] < frames;
            lit += light[g], lit_seen += light[g] && known[g];
        }
        r->coverage[ci] = cov, r->light_seen[ci] = lit ? (double)lit_seen / lit : 0;
        if (ci == 1 && known_out40) memcpy(known_out40, known, n);
        for (int pi = 0; ok && pi < NPOL; ++pi) {
            ok = project(rgb, known, policy[pi], c);
            irradiance((const float(*)[3])c, normals, E);
            r->err[ci][pi] = dynem_bench_irradiance_rel_rms(E, Eref);
            dynem_sh_irradiance(BANDS, (const float(*)[3])c, up, up_got);
            double num = 0, den = 0;
            for (int ch = 0; ch < 3; ++ch) num += pow(up_got[ch] - up_ref[ch], 2), den += pow(up_ref[ch], 2);
            r->up_err[ci][pi] = sqrt(num / den);
        }
    }
    free(rgb), free(first), free(known), free(E), free(Eref);
    return ok;
}

static void write_svg(const char* path, const result* res)
{
    FILE* f = fopen(path, "w");
    if (!f) return;
    static const char* colours[NPOL] = {"#222222", "#d95f02", "#7570b3", "#1b9e77"};
    const double PW = 220, PH = 300, Y0 = 50, X0s[NVAR] = {60, 305, 550};
    double top = 0;
    for (int v = 0; v < NVAR; ++v)
        for (int ci = 0; ci < NCOV; ++ci)
            for (int pi = 0; pi < NPOL; ++pi) top = fmax(top, res[v].err[ci][pi]);
    top = ceil(top * 10) / 10;
    fprintf(f, "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"800\" height=\"420\" font-family=\"sans-serif\" "
               "font-size=\"12\">\n<rect width=\"800\" height=\"420\" fill=\"white\"/>\n"
               "<text x=\"60\" y=\"20\" font-size=\"14\">lighting.coverage_sweep: irradiance error vs coverage, per "
               "unseen policy</text>\n");
    for (int v = 0; v < NVAR; ++v) {
        double X0 = X0s[v];
        fprintf(f, "<rect x=\"%g\" y=\"%g\" width=\"%g\" height=\"%g\" fill=\"none\" stroke=\"black\"/>\n", X0, Y0, PW,
                PH);
        fprintf(f, "<text x=\"%g\" y=\"%g\" text-anchor=\"middle\">%s</text>\n", X0 + PW / 2, Y0 - 6, variant_name[v]);
        for (int t = 0; t <= 5; ++t) {
            double x = X0 + PW * t / 5.0, y = Y0 + PH - PH * t / 5.0;
            fprintf(f, "<line x1=\"%g\" y1=\"%g\" x2=\"%g\" y2=\"%g\" stroke=\"#ddd\"/>", x, Y0, x, Y0 + PH);
            fprintf(f, "<text x=\"%g\" y=\"%g\" text-anchor=\"middle\">%d%%</text>\n", x, Y0 + PH + 14, 20 * t);
            fprintf(f, "<line x1=\"%g\" y1=\"%g\" x2=\"%g\" y2=\"%g\" stroke=\"#ddd\"/>", X0, y, X0 + PW, y);
            if (v == 0)
                fprintf(f, "<text x=\"%g\" y=\"%g\" text-anchor=\"end\">%.0f%%</text>\n", X0 - 4, y + 4,
                        100 * top * t / 5.0);
        }
        for (int pi = 0; pi < NPOL; ++pi) {
            fprintf(f, "<polyline fill=\"none\" stroke=\"%s\" stroke-width=\"2\" points=\"", colours[pi]);
            for (int ci = 0; ci < NCOV; ++ci)
                fprintf(f, "%.1f,%.1f ", X0 + PW * res[v].coverage[ci], Y0 + PH - PH * res[v].err[ci][pi] / top);
            fprintf(f, "\"/>\n");
        }
    }
    for (int pi = 0; pi < NPOL; ++pi)
        fprintf(f, "<rect x=\"%d\" y=\"392\" width=\"14\" height=\"4\" fill=\"%s\"/><text x=\"%d\" y=\"398\">%s</text>\n",
                60 + 150 * pi, colours[pi], 78 + 150 * pi, policy_name[pi]);
    fprintf(f, "<text x=\"430\" y=\"398\">x: coverage of the sphere; y: irradiance rel. RMS vs the whole room</text>\n");
    fprintf(f, "</svg>\n");
    fclose(f);
}

static void write_md(const char* path, const result* res, int def, double ms, const char* load)
{
    FILE* f = fopen(path, "w");
    if (!f) return;
    fprintf(f, "# lighting.coverage_sweep — the unseen directions of a partly scanned room\n\n"
               "Written by `dynem bench --only lighting.coverage_sweep` (bench/bench_coverage.c, which says how the "
               "partial scans are made). Irradiance error: relative RMS over 2000 normals (RGB) of each policy's SH "
               "against the whole room's; in brackets the upward (+Y) irradiance's relative error. Coverage: as "
               "reached (the sweep stops at the first frame whose union reaches the target; frames are 60° × 50°, so "
               "the light-seen sweep's first strip of four frames jumps past 20 %%). Default policy: **%s**. Load average: %s. The default's full projection of the 40 %% EM (%d×%d): %.2f ms.\n\n",
            def >= 0 ? policy_name[def] : "?", load, EM_W, EM_H, ms);
    for (int v = 0; v < NVAR; ++v) {
        fprintf(f, "## %s\n\n| coverage | light seen |", variant_name[v]);
        for (int pi = 0; pi < NPOL; ++pi) fprintf(f, " %s |", policy_name[pi]);
        fprintf(f, "\n|---|---|");
        for (int pi = 0; pi < NPOL; ++pi) fprintf(f, "---|");
        fprintf(f, "\n");
        for (int ci = 0; ci < NCOV; ++ci) {
            fprintf(f, "| %.1f %% | %.0f %% |", 100 * res[v].coverage[ci], 100 * res[v].light_seen[ci]);
            for (int pi = 0; pi < NPOL; ++pi)
                fprintf(f, " %.1f %% (%.0f %%) |", 100 * res[v].err[ci][pi], 100 * res[v].up_err[ci][pi]);
            fprintf(f, "\n");
        }
        fprintf(f, "\n");
    }
    fclose(f);
}

DYNEM_BENCH(lighting_coverage_sweep, "lighting.coverage_sweep")
{
    dynem__synth_desc sd = {.seed = 1};
    dynem__synth* s = dynem__synth_create(&sd);
    size_t n = (size_t)EM_W * EM_H;
    float* truth = malloc(sizeof(float) * 3 * n);
    uint8_t* light = malloc(n);
    uint8_t* known40 = malloc(n);
    float* normals = malloc(sizeof(float) * 3 * DYNEM_BENCH_NORMALS);
    result res[NVAR];
    memset(res, 0, sizeof res);
    int ok = s && truth && light && known40 && normals;
    if (ok) {
        float origin[3];
        dynem__synth_origin(s, origin);
        dynem__synth_ground_truth(s, origin, EM_W, EM_H, truth, NULL);
        for (size_t g = 0; g < n; ++g) light[g] = truth[3 * g] > 2 || truth[3 * g + 1] > 2 || truth[3 * g + 2] > 2;
        dynem_bench_fibonacci_normals(normals);
    }
    for (int v = 0; ok && v < NVAR; ++v) ok = run_variant(v, truth, light, normals, &res[v], v == 0 ? known40 : NULL);
    if (!ok) {
        dynem_bench_skip(b, "setup failed");
    } else {
        /* which policy the default is: the one whose coefficients it reproduces (the
         * bench sees the public API only) */
        float cd[BANDS * BANDS][3], cp[BANDS * BANDS][3];
        int def = -1;
        project(truth, known40, DYNEM_SH_UNSEEN_DEFAULT, cd);
        for (int pi = 0; pi < NPOL && def < 0; ++pi)
            if (project(truth, known40, policy[pi], cp) && !memcmp(cd, cp, sizeof cd)) def = pi;
        dynem_bench_param(b, "width", EM_W);
        dynem_bench_param(b, "height", EM_H);
        dynem_bench_param_str(b, "default_policy", def >= 0 ? policy_name[def] : "?");
        for (int v = 0; v < NVAR; ++v)
            for (int ci = 0; ci < NCOV; ++ci)
                for (int pi = 0; pi < NPOL; ++pi) {
                    char key[96];
                    snprintf(key, sizeof key, "%s_%d_%s", v == 0 ? "seen" : v == 1 ? "missed" : "off",
                             (int)lround(100 * coverage_target[ci]), policy_name[pi]);
                    dynem_bench_error(b, key, res[v].err[ci][pi]);
                }
        double t[64];
        int nt = 0;
        dynem_bench_set_reps(b, 5, 1);
        while (dynem_bench_iterate(b)) {
            double t0 = dynem_bench_now_ms();
            project(truth, known40, DYNEM_SH_UNSEEN_DEFAULT, cd);
            if (nt < 64) t[nt++] = dynem_bench_now_ms() - t0;
        }
        char load[128], path[1024];
        dynem_bench_load_average(load, sizeof load);
        snprintf(path, sizeof path, "%s/coverage_sweep.md", dynem_bench_results_dir());
        write_md(path, res, def, dynem_bench_median(t, nt), load);
        snprintf(path, sizeof path, "%s/coverage_sweep.svg", dynem_bench_results_dir());
        write_svg(path, res);
    }
    dynem__synth_destroy(s);
    free(truth), free(light), free(known40), free(normals);
}
