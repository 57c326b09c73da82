/* bench_mse_gate.c — the colour gate (dynem_mse_gate, dynem/acquire.h) on real and
 * synthetic sequences: how many good frames it accepts and how many injected bad ones it
 * rejects, for the old gate (ABSOLUTE, mse_threshold 1e-2) and the new default (RELATIVE).
 *
 * acquire.mse_gate.real: the 50 7-Scenes frames of ../shared/data/rgbd/7scenes (Kinect,
 *   320×240 as `dynem replay` takes them; skipped when absent) for EM origins inside the
 *   scanned volume: points of free space that the first frame sees in front of its
 *   surfaces — on its optical axis 0.3, 0.6, 1.0 (the replay's default) and 1.5 m ahead
 *   (the surface there is 1.56 m away), 5 and 15 cm in front of the counter top (the
 *   first frame's pixel (300, 200): the surface point pulled back toward the camera), 5 cm
 *   in front of the counter's left end (100, 260) and 15 cm in front of a cabinet door
 *   (500, 420).
 * acquire.mse_gate.synth: the synthetic room (tests/support/synth.h, drift on), 120
 *   frames, at the object site and 1.5 m away from it (−1, +0.5, +1 m).
 *
 * Good frames: the sequence fed in order through an acquirer with the gate (a rejected
 * frame leaves the next ones an older EM, as in use). Bad frames (tests/support/
 * bad_frames.h: wrong poses 5 cm + 5°, 10 cm + 10°, 20 cm + 15°; another frame's colour;
 * the lower half of the image at twice the light; the whole frame at four times the light,
 * clipped): each frame i ≥ 1 in each bad form, fed to a twin acquirer holding the good
 * run's EM before frame i (dynem_acquirer_set_em), so no bad frame touches the EM the
 * next ones meet. "rejected" counts outcome != accepted over all such frames, including
 * the bad ones with too few pairs to fit (accepted by the old gate unexamined). The table
 * is printed as markdown (bench/results/mse_gate.md). */
#include "bad_frames.h"
#include "bench.h"
#include "dynem/acquire.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define SCENES_FIRST 150
#define SCENES_FRAMES 50
#define SYNTH_FRAMES 120

static const dynem_mse_gate gates[2] = {DYNEM_MSE_GATE_ABSOLUTE, DYNEM_MSE_GATE_RELATIVE};
static const char* const gate_names[2] = {"absolute", "relative"};

typedef struct gate_counts {
    int good, good_accepted;
    int bad[DYNEM__BAD_COUNT], bad_rejected[DYNEM__BAD_COUNT];
} gate_counts;

/* One origin, one gate: the good run and every bad twin. -1 on failure. */
static int run_origin(dynem_context* ctx, dynem__gate_seq* q, const float origin[3], dynem_mse_gate gate,
                      gate_counts* n)
{
    dynem_acquirer_desc d = {.struct_size = sizeof d, .depth_width = q->depth_width, .depth_height = q->depth_height,
                             .mse_gate = gate};
    memcpy(d.origin, origin, sizeof d.origin);
    dynem_acquirer *a = NULL, *twin = NULL;
    int rc = dynem_acquirer_create(ctx, &d, &a) || dynem_acquirer_create(ctx, &d, &twin) ? -1 : 0;
    for (int i = 0; !rc && i < q->frames; ++i) {
        dynem_frame_stats st;
        dynem_em_view em;
        for (int k = 1; i > 0 && !rc && k < DYNEM__BAD_COUNT; ++k) {
            dynem_acquirer_reset(twin); /* an empty colour ring: the bad frame pairs with its own colour */
            if (dynem_acquirer_em(a, &em) || dynem_acquirer_set_em(twin, &em) ||
                dynem__gate_seq_feed(twin, q, i, k, &st))
                rc = -1;
            n->bad[k]++, n->bad_rejected[k] += !st.accepted;
        }
        if (!rc && dynem__gate_seq_feed(a, q, i, DYNEM__BAD_NONE, &st)) rc = -1;
        n->good++, n->good_accepted += st.accepted;
    }
    dynem_acquirer_destroy(a);
    dynem_acquirer_destroy(twin);
    return rc;
}

/* Runs every origin with both gates; figures into the entry, a markdown table to stdout. */
static void run_all(dynem_bench* b, dynem__gate_seq* q, const char* seq, const float (*origins)[3],
                    const char* const* origin_names, int count)
{
    dynem_context* ctx = NULL;
    if (dynem_context_create(NULL, &ctx)) {
        dynem_bench_skip(b, "out of memory");
        return;
    }
    gate_counts total[2] = {{0}};
    char key[160];
    printf("\n%s: good frames accepted (all frames, in order) per EM origin, old → new gate\n\n", seq);
    printf("| EM origin | position (world m) | absolute (1e-2) | relative |\n|---|---|---:|---:|\n");
    for (int o = 0; o < count; ++o) {
        dynem_bench_iterate(b); /* timed: one origin's runs, both gates with their twins */
        gate_counts n[2] = {{0}};
        for (int g = 0; g < 2; ++g) {
            if (run_origin(ctx, q, origins[o], gates[g], &n[g])) {
                dynem_bench_skip(b, "a frame failed to load or submit");
                goto done;
            }
            snprintf(key, sizeof key, "%s.good_accepted.%s", gate_names[g], origin_names[o]);
            dynem_bench_error(b, key, (double)n[g].good_accepted / n[g].good);
            for (int k = 1; k < DYNEM__BAD_COUNT; ++k) {
                snprintf(key, sizeof key, "%s.rejected.%s.%s", gate_names[g], dynem__bad_kind_name(k), origin_names[o]);
                dynem_bench_error(b, key, (double)n[g].bad_rejected[k] / n[g].bad[k]);
            }
            total[g].good += n[g].good, total[g].good_accepted += n[g].good_accepted;
            for (int k = 1; k < DYNEM__BAD_COUNT; ++k)
                total[g].bad[k] += n[g].bad[k], total[g].bad_rejected[k] += n[g].bad_rejected[k];
        }
        printf("| %s | (%.3f, %.3f, %.3f) | %d/%d | %d/%d |\n", origin_names[o], origins[o][0], origins[o][1],
               origins[o][2], n[0].good_accepted, n[0].good, n[1].good_accepted, n[1].good);
    }
    dynem_bench_iterate(b);
    printf("\n%s: bad frames rejected (frames 1…n−1 of every origin above)\n\n| bad frame | absolute | relative |\n"
           "|---|---:|---:|\n", seq);
    for (int k = 1; k < DYNEM__BAD_COUNT; ++k) {
        printf("| %s | %.1f %% | %.1f %% |\n", dynem__bad_kind_name(k), 100.0 * total[0].bad_rejected[k] / total[0].bad[k],
               100.0 * total[1].bad_rejected[k] / total[1].bad[k]);
        for (int g = 0; g < 2; ++g) {
            snprintf(key, sizeof key, "%s.rejected.%s", gate_names[g], dynem__bad_kind_name(k));
            dynem_bench_error(b, key, (double)total[g].bad_rejected[k] / total[g].bad[k]);
        }
    }
    printf("| good frames accepted | %.1f %% | %.1f %% |\n", 100.0 * total[0].good_accepted / total[0].good,
           100.0 * total[1].good_accepted / total[1].good);
    for (int g = 0; g < 2; ++g) {
        snprintf(key, sizeof key, "%s.good_accepted", gate_names[g]);
        dynem_bench_error(b, key, (double)total[g].good_accepted / total[g].good);
    }
    dynem_bench_param(b, "origins", count);
    dynem_bench_param(b, "frames", q->frames);
done:
    dynem_context_destroy(ctx);
}

/* The surface point of the first frame's full-resolution pixel (u, v), pulled back `back`
 * metres along its ray toward the camera; -1 when that pixel has no depth. */
static int in_front_of_surface(const dynem__gate_seq* q, int u, int v, float back, float o[3])
{
    const dynem__scenes_frame* f = &q->scenes[0];
    const float z = f->depth[v * f->width + u] / 1000.0f;
    float p[3] = {(u - q->K[2]) / q->K[0] * z, (v - q->K[3]) / q->K[1] * z, z};
    const float len = sqrtf(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
    if (!(len > back)) return -1;
    for (int k = 0; k < 3; ++k) p[k] *= (len - back) / len;
    for (int r = 0; r < 3; ++r) o[r] = f->pose[12 + r] + f->pose[r] * p[0] + f->pose[4 + r] * p[1] + f->pose[8 + r] * p[2];
    return 0;
}

DYNEM_BENCH(acquire_mse_gate_real, "acquire.mse_gate.real")
{
    char dir[4096];
    dynem__gate_seq q;
    if (dynem__scenes_dir(dynem_bench_data_dir(), dir, sizeof dir)) {
        dynem_bench_skip(b, "skipped: the 7-Scenes frames (../shared/data/rgbd/7scenes) are absent");
        return;
    }
    if (dynem__gate_seq_scenes(&q, dir, SCENES_FIRST, SCENES_FRAMES)) {
        dynem_bench_skip(b, "a 7-Scenes frame did not load");
        return;
    }
    static const float axis[4] = {0.3f, 0.6f, 1.0f, 1.5f};
    static const int surface[4][3] = {{300, 200, 5}, {300, 200, 15}, {100, 260, 5}, {500, 420, 15}}; /* u, v, cm */
    static const char* const names[8] = {"axis_0.3m", "axis_0.6m", "axis_1.0m", "axis_1.5m",
                                         "counter_5cm", "counter_15cm", "counter_left_5cm", "cabinet_15cm"};
    float origins[8][3];
    int count = 0;
    for (int j = 0; j < 4; ++j, ++count)
        for (int r = 0; r < 3; ++r) origins[count][r] = q.scenes[0].pose[12 + r] + axis[j] * q.scenes[0].pose[8 + r];
    for (int j = 0; j < 4; ++j, ++count)
        if (in_front_of_surface(&q, surface[j][0], surface[j][1], surface[j][2] / 100.0f, origins[count])) {
            dynem_bench_skip(b, "the first 7-Scenes frame lacks depth at a chosen pixel");
            dynem__gate_seq_free(&q);
            return;
        }
    dynem_bench_set_reps(b, count, 0);
    run_all(b, &q, "7-Scenes", (const float(*)[3])origins, names, count);
    dynem__gate_seq_free(&q);
}

DYNEM_BENCH(acquire_mse_gate_synth, "acquire.mse_gate.synth")
{
    dynem__gate_seq q;
    if (dynem__gate_seq_synth(&q, SYNTH_FRAMES)) {
        dynem_bench_skip(b, "setup failed (out of memory)");
        return;
    }
    static const char* const names[2] = {"object_site", "site_-1_+0.5_+1m"};
    float origins[2][3];
    for (int r = 0; r < 3; ++r) origins[0][r] = origins[1][r] = q.origin[r];
    origins[1][0] -= 1.0f, origins[1][1] += 0.5f, origins[1][2] += 1.0f;
    dynem_bench_set_reps(b, 2, 0);
    run_all(b, &q, "synthetic room", (const float(*)[3])origins, names, 2);
    dynem__gate_seq_free(&q);
}
