/* cmd_soak.c — `dynem soak`: a long run of one session as an app runs it (issue 19, item 3).
 *
 * A cycle of synthetic frames (tests/support/synth.h, the room `dynem synth` writes; 224×172
 * ToF points + 320×240 NV21) is rendered once and pushed in laps, shifted in time, through a
 * session with its worker thread, paced as a sensor would be (a push waits while the queue
 * is nearly full, so every frame is processed and none is dropped). Between frames the
 * producer moves the origin, translates the lighting (temporary, ended later, and
 * permanent), saves and loads the state (a round trip through a file in a temporary
 * directory: the lighting must come back), reloads a glTF asset (and with --render also
 * a render asset drawn by dynem_session_draw in a headless EGL context). A second thread
 * reads the snapshot all along, as a render thread does, and checks it.
 *
 * Resident memory (/proc/self/statm) is sampled every --sample-every frames; after
 * --warmup frames a least-squares line gives the growth per 10k frames (reported, not
 * judged: it is noisy). Judged: every call's status, the session's failed / dropped
 * counters, torn snapshots, and the lighting: finite, and within the range the room's
 * radiance allows (room_range below). Exit 1 on any of these, 2 on a usage error. */
#include "cli.h"
#include "dynem/asset.h"
#include "dynem/bake.h"
#include "dynem/session.h"
#include "headless.h"
#include "meshgen.h"
#include "synth.h"

#include <cjson/cJSON.h>
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

DYNEM_COMMAND_OPTIONS(soak,
    {"--frames", "N", "100000", "depth frames (each with its colour frame) pushed"},
    {"--cycle", "N", "120", "synthetic frames rendered once and pushed in laps"},
    {"--seed", "S", "1", "seed of the synthetic room and camera path"},
    {"--sample-every", "K", "1000", "frames between resident-memory samples and lighting checks"},
    {"--warmup", "N", "10000", "frames before the memory slope is fitted"},
    {"--move-every", "N", "5000", "frames between origin moves (dynem_session_set_origin); 0 = none"},
    {"--translate-every", "N", "2500", "frames between object translations (two temporary, then one permanent); 0 = none"},
    {"--translate-for", "N", "200", "frames a temporary translation lasts (ended with a NULL position)"},
    {"--save-every", "N", "2000", "frames between state save + load round trips; 0 = none"},
    {"--reload-every", "N", "5000", "frames between glTF asset reloads; 0 = none"},
    {"--render", NULL, NULL, "also reload a render asset and draw it (headless EGL) at each asset reload"},
    {"--margin", "F", "0.15", "relative margin on the room's lighting range"},
    {"--json", "FILE", NULL, "write the results as JSON"})

enum { SOAK_POSITIONS = 4, GT_W = 256, GT_H = 128 };

typedef struct soak_options {
    long frames, cycle, seed, sample_every, warmup, move_every, translate_every, translate_for, save_every, reload_every;
    int render;
    double margin;
    const char* json;
} soak_options;

/* What lighting the room allows, per channel, in the EM's (reference) colour space. */
typedef struct room_range {
    float lo[3], hi[3]; /* EM texel colours */
} room_range;

typedef struct soak_counts {
    uint64_t frames, origin_moves, translations_temporary, translations_permanent, translation_ends;
    uint64_t saves, loads, loads_compared, asset_reloads, render_reloads, draws, lighting_checks;
    double load_max_rel_diff;
} soak_counts;

/* Errors: a count and the first message (the rest are counted only). */
typedef struct soak_errors {
    atomic_uint_fast64_t count;
    atomic_flag first_taken;
    char first[320];
} soak_errors;

typedef struct lighting_extremes {
    float dc_min[3], dc_max[3]; /* observed DC over all checks */
    double low_ratio;           /* smallest DC / its lower bound (≥ 1 passes) */
    double high_ratio;          /* largest coefficient norm / the upper bound (≤ 1 passes) */
} lighting_extremes;

typedef struct soak_run {
    soak_options o;
    dynem_context* ctx;
    dynem__synth* synth;
    dynem__synth_frame* f;
    dynem_session* session;
    float positions[SOAK_POSITIONS][3];
    room_range range;
    char dir[64], state_path[96], asset_path[96];
    soak_counts n;
    soak_errors err;
    lighting_extremes seen;
    pthread_mutex_t seen_lock;
    /* the reader thread */
    pthread_t reader;
    atomic_int stop;
    atomic_uint_fast64_t reads, torn;
    /* memory */
    double* rss_kib;
    long* rss_frame;
    int rss_count, rss_cap;
    /* optional renderer */
    dynem_headless* gl;
    dynem_renderer* renderer;
} soak_run;

static void soak_error(soak_run* r, const char* fmt, ...) __attribute__((format(printf, 2, 3)));

static void soak_error(soak_run* r, const char* fmt, ...)
{
    atomic_fetch_add(&r->err.count, 1);
    if (atomic_flag_test_and_set(&r->err.first_taken)) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(r->err.first, sizeof r->err.first, fmt, ap);
    va_end(ap);
}

/* A library call's status: anything but OK is an error with the library's message. */
static int soak_check(soak_run* r, dynem_status st, const char* what, long frame)
{
    if (st == DYNEM_OK) return 0;
    soak_error(r, "frame %ld: %s: %s (%s)", frame, what, dynem_status_string(st), dynem_last_error());
    return -1;
}

/* ------------------------------------------------------------------ options */

typedef struct long_option {
    const char* name;
    long* value;
    long min, max;
} long_option;

static int parse_options(int argc, char** argv, soak_options* o)
{
    *o = (soak_options){.frames = 100000, .cycle = 120, .seed = 1, .sample_every = 1000, .warmup = 10000,
                        .move_every = 5000, .translate_every = 2500, .translate_for = 200, .save_every = 2000, .reload_every = 5000,
                        .margin = 0.15};
    const long_option longs[] = {
        {"--frames", &o->frames, 1, 100000000},        {"--cycle", &o->cycle, 2, 4096},
        {"--seed", &o->seed, 0, 0xffffffffL},           {"--sample-every", &o->sample_every, 1, 100000000},
        {"--warmup", &o->warmup, 0, 100000000},         {"--move-every", &o->move_every, 0, 100000000},
        {"--translate-every", &o->translate_every, 0, 100000000}, {"--translate-for", &o->translate_for, 1, 100000000},
        {"--save-every", &o->save_every, 0, 100000000}, {"--reload-every", &o->reload_every, 0, 100000000},
    };
    for (int i = 1; i < argc; ++i) {
        const char* a = argv[i];
        size_t k = 0;
        while (k < sizeof longs / sizeof *longs && strcmp(a, longs[k].name)) ++k;
        if (k < sizeof longs / sizeof *longs) {
            if (dynem_cli_parse_int(a, dynem_cli_value(argc, argv, &i), longs[k].min, longs[k].max, longs[k].value))
                return 2;
        } else if (!strcmp(a, "--render")) {
            o->render = 1;
        } else if (!strcmp(a, "--margin")) {
            if (dynem_cli_parse_double_range(a, dynem_cli_value(argc, argv, &i), 0, 10, &o->margin)) return 2;
        } else if (!strcmp(a, "--json")) {
            if (!(o->json = dynem_cli_value(argc, argv, &i))) return 2;
        } else if (a[0] == '-') {
            return dynem_cli_unknown_option("soak", a);
        } else {
            fprintf(stderr, "dynem soak: unexpected argument '%s'\n", a);
            return 2;
        }
    }
    if (o->translate_every > 0 && o->translate_for >= o->translate_every) {
        fprintf(stderr, "dynem soak: --translate-for (%ld) must be below --translate-every (%ld)\n", o->translate_for,
                o->translate_every);
        return 2;
    }
    if (o->warmup >= o->frames) {
        fprintf(stderr, "dynem soak: --warmup (%ld) must be below --frames (%ld)\n", o->warmup, o->frames);
        return 2;
    }
    return 0;
}

/* ------------------------------------------------------------- the room's range */

/* Per channel min / max of the camera gain (exposure · white balance) over the cycle. */
static void gain_range(const soak_run* r, float gmin[3], float gmax[3])
{
    for (int c = 0; c < 3; ++c) gmin[c] = INFINITY, gmax[c] = 0;
    for (long i = 0; i < r->o.cycle; ++i)
        for (int c = 0; c < 3; ++c) {
            float g = r->f[i].exposure * r->f[i].wb[c];
            gmin[c] = fminf(gmin[c], g), gmax[c] = fmaxf(gmax[c], g);
        }
}

/* The EM holds camera values mapped to the reference frame's colour space: a texel of
 * radiance L seen in frame k holds ≈ g_ref ⊙ min(g_k ⊙ L, 1) / g_k, g = exposure · white
 * balance (synth.h), g_ref one of the frames' gains. So a texel lies in
 * [gmin·Lmin, min(gmax·Lmax, gmax/gmin)] per channel, L over every direction from every
 * position the lighting is made for (ground truth, GT_W × GT_H rays each). */
static void room_range_make(soak_run* r)
{
    float lmin[3] = {INFINITY, INFINITY, INFINITY}, lmax[3] = {0, 0, 0}, gmin[3], gmax[3];
    float* rad = malloc((size_t)GT_W * GT_H * 3 * sizeof *rad);
    for (int p = 0; rad && p < SOAK_POSITIONS; ++p) {
        dynem__synth_ground_truth(r->synth, r->positions[p], GT_W, GT_H, rad, NULL);
        for (size_t t = 0; t < (size_t)GT_W * GT_H; ++t)
            for (int c = 0; c < 3; ++c) lmin[c] = fminf(lmin[c], rad[3 * t + c]), lmax[c] = fmaxf(lmax[c], rad[3 * t + c]);
    }
    free(rad);
    gain_range(r, gmin, gmax);
    for (int c = 0; c < 3; ++c) {
        r->range.lo[c] = gmin[c] * lmin[c];
        r->range.hi[c] = fminf(gmax[c] * lmax[c], gmax[c] / gmin[c]);
    }
}

/* ------------------------------------------------------------- lighting checks */

#define SQRT_4PI 3.5449077018110318 /* 4π · Y00: the DC of a constant radiance 1 */

/* A snapshot within the room's range: finite; per channel the DC (SQRT_4PI times the mean
 * radiance) within SQRT_4PI·[lo, hi], and the coefficients' norm at most SQRT_4PI·hi
 * (Parseval: Σ c² = ∫ L² ≤ 4π hi², and the window, when any, only shrinks them), each
 * bound widened by the margin. Returns a message, or NULL when it passes; ratios[0]: the
 * smallest DC over its lower bound, ratios[1]: the largest norm over the upper bound. */
static const char* lighting_problem(const soak_run* r, const dynem_session_lighting* l, double ratios[2])
{
    int n = l->bands * l->bands;
    if (l->bands < 1 || l->bands > DYNEM_SH_MAX_BANDS) return "bands out of range";
    for (int k = 0; k < n; ++k)
        for (int c = 0; c < 3; ++c)
            if (!isfinite(l->sh[k][c])) return "non-finite SH coefficient";
    for (int k = 0; k < 12; ++k)
        if (!isfinite(l->correction.matrix[k]) || !isfinite(l->correction.inverse[k])) return "non-finite correction";
    double m = r->o.margin;
    ratios[0] = INFINITY, ratios[1] = 0;
    for (int c = 0; c < 3; ++c) {
        double lo = SQRT_4PI * r->range.lo[c] * (1 - m), hi = SQRT_4PI * r->range.hi[c] * (1 + m), norm2 = 0;
        for (int k = 0; k < n; ++k) norm2 += (double)l->sh[k][c] * l->sh[k][c];
        double dc = l->sh[0][c];
        if (dc < lo) return "DC below the room's range";
        if (dc > hi) return "DC above the room's range";
        if (sqrt(norm2) > hi) return "SH norm above the room's range";
        ratios[0] = fmin(ratios[0], dc / lo), ratios[1] = fmax(ratios[1], sqrt(norm2) / hi);
    }
    return NULL;
}

static void note_lighting(soak_run* r, const dynem_session_lighting* l, const double ratios[2])
{
    pthread_mutex_lock(&r->seen_lock);
    for (int c = 0; c < 3; ++c) {
        r->seen.dc_min[c] = fminf(r->seen.dc_min[c], l->sh[0][c]);
        r->seen.dc_max[c] = fmaxf(r->seen.dc_max[c], l->sh[0][c]);
    }
    r->seen.low_ratio = fmin(r->seen.low_ratio, ratios[0]);
    r->seen.high_ratio = fmax(r->seen.high_ratio, ratios[1]);
    pthread_mutex_unlock(&r->seen_lock);
}

/* Checks the published snapshot (NO_DATA before the first accepted frame is no error). */
static void check_lighting(soak_run* r, const dynem_session_lighting* l, long frame)
{
    double ratios[2];
    const char* why = lighting_problem(r, l, ratios);
    if (why) {
        soak_error(r, "frame %ld: lighting version %llu: %s (DC %g %g %g)", frame, (unsigned long long)l->version, why,
                   l->sh[0][0], l->sh[0][1], l->sh[0][2]);
        return;
    }
    note_lighting(r, l, ratios);
}

/* The EM's known texels within [0, hi] (hi widened by the margin). Not [lo, hi]: a single
 * texel's colour carries the sensor's 8-bit quantisation and noise, which at the darkest
 * surfaces (~0.03) is larger than any margin on lo; the lighting's DC, a mean over the
 * sphere, is judged against both bounds. */
static void check_em(soak_run* r, long frame)
{
    dynem_em_view em;
    if (soak_check(r, dynem_acquirer_em(dynem_session_acquirer(r->session), &em), "acquirer_em", frame)) return;
    double m = r->o.margin;
    for (size_t t = 0; t < (size_t)em.width * em.height; ++t) {
        if (!em.known[t]) continue;
        for (int c = 0; c < 3; ++c) {
            float v = em.colour[3 * t + c];
            if (!(v >= 0 && v <= r->range.hi[c] * (1 + m))) {
                soak_error(r, "frame %ld: EM texel %zu channel %d = %g outside the room's range [0, %g]", frame, t, c,
                           v, r->range.hi[c] * (1 + m));
                return;
            }
        }
    }
}

static uint64_t fnv1a(const void* data, size_t n)
{
    const unsigned char* p = data;
    uint64_t h = 14695981039346656037ull; /* FNV-1a 64 offset basis, as plugin/session.c */
    for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
    return h;
}

/* The render thread's view: reads the snapshot every 2 ms and checks it whole. */
static void* reader_main(void* arg)
{
    soak_run* r = arg;
    const struct timespec pause = {0, 2000000};
    while (!atomic_load(&r->stop)) {
        dynem_session_lighting l = {.struct_size = sizeof l};
        if (dynem_session_lighting_get(r->session, &l) == DYNEM_OK) {
            atomic_fetch_add(&r->reads, 1);
            if (fnv1a(&l, offsetof(dynem_session_lighting, checksum)) != l.checksum) {
                atomic_fetch_add(&r->torn, 1);
                soak_error(r, "reader: torn snapshot, version %llu", (unsigned long long)l.version);
            } else {
                check_lighting(r, &l, -1);
            }
        }
        nanosleep(&pause, NULL);
    }
    return NULL;
}

/* ------------------------------------------------------------------- memory */

static double rss_kib_now(void)
{
    long size = 0, resident = 0;
    FILE* f = fopen("/proc/self/statm", "r");
    if (!f) return NAN;
    int got = fscanf(f, "%ld %ld", &size, &resident);
    fclose(f);
    return got == 2 ? resident * (sysconf(_SC_PAGESIZE) / 1024.0) : NAN;
}

static void sample_rss(soak_run* r, long frame)
{
    if (r->rss_count == r->rss_cap) {
        int cap = r->rss_cap ? 2 * r->rss_cap : 256;
        double* kib = realloc(r->rss_kib, cap * sizeof *kib);
        if (kib) r->rss_kib = kib;
        long* at = realloc(r->rss_frame, cap * sizeof *at);
        if (at) r->rss_frame = at;
        if (!kib || !at) return;
        r->rss_cap = cap;
    }
    r->rss_kib[r->rss_count] = rss_kib_now();
    r->rss_frame[r->rss_count++] = frame;
}

/* Least-squares slope of RSS against frame over the samples after the warm-up, in KiB per
 * 10,000 frames (in double, centred); NAN with fewer than 3 samples. */
static double rss_slope(const soak_run* r, double* max_kib, int* used)
{
    double sx = 0, sy = 0, sxx = 0, sxy = 0;
    int n = 0;
    *max_kib = 0;
    for (int i = 0; i < r->rss_count; ++i) {
        *max_kib = fmax(*max_kib, r->rss_kib[i]);
        if (r->rss_frame[i] < r->o.warmup) continue;
        ++n, sx += r->rss_frame[i], sy += r->rss_kib[i];
    }
    *used = n;
    if (n < 3) return NAN;
    double mx = sx / n, my = sy / n;
    for (int i = 0; i < r->rss_count; ++i) {
        if (r->rss_frame[i] < r->o.warmup) continue;
        double dx = r->rss_frame[i] - mx;
        sxx += dx * dx, sxy += dx * (r->rss_kib[i] - my);
    }
    return sxx > 0 ? 1e4 * sxy / sxx : NAN;
}

/* ------------------------------------------------------------------- set-up */

static int make_frames(soak_run* r)
{
    dynem__synth_desc sd = {.seed = (uint32_t)r->o.seed, .frames = (int)r->o.cycle};
    if (!(r->synth = dynem__synth_create(&sd)) || !(r->f = calloc((size_t)r->o.cycle, sizeof *r->f))) return -1;
    for (long i = 0; i < r->o.cycle; ++i) {
        if (!dynem__synth_frame_alloc(r->synth, &r->f[i])) return -1;
        dynem__synth_render(r->synth, (int)i, &r->f[i]);
    }
    /* where the lighting is made: the room's object site and three points around it, each
     * one used in turn as the origin and as the translated object's position */
    static const float offset[SOAK_POSITIONS][3] = {{0, 0, 0}, {0.25f, 0, 0}, {0, 0.1f, -0.25f}, {-0.2f, 0.05f, 0.15f}};
    float o[3];
    dynem__synth_origin(r->synth, o);
    for (int p = 0; p < SOAK_POSITIONS; ++p)
        for (int k = 0; k < 3; ++k) r->positions[p][k] = o[k] + offset[p][k];
    return 0;
}

static int make_session(soak_run* r)
{
    dynem_session_desc d = {.struct_size = sizeof d, .acquirer = {.struct_size = sizeof d.acquirer}};
    memcpy(d.acquirer.origin, r->positions[0], sizeof d.acquirer.origin);
    return soak_check(r, dynem_context_create(NULL, &r->ctx), "context_create", 0) ||
                   soak_check(r, dynem_session_create(r->ctx, &d, &r->session), "session_create", 0)
               ? -1
               : 0;
}

/* The temporary directory: the state file and a generated glTF asset (a sphere). */
static int make_files(soak_run* r)
{
    snprintf(r->dir, sizeof r->dir, "/tmp/dynem-soak-XXXXXX");
    if (!mkdtemp(r->dir)) {
        soak_error(r, "cannot make a temporary directory: %s", strerror(errno));
        r->dir[0] = 0;
        return -1;
    }
    snprintf(r->state_path, sizeof r->state_path, "%s/state.exr", r->dir);
    snprintf(r->asset_path, sizeof r->asset_path, "%s/sphere.glb", r->dir);
    dynem_asset* a = NULL;
    if (dynem__meshgen(r->ctx, "sphere", 3, &a) != DYNEM_OK) {
        soak_error(r, "meshgen: %s", dynem__meshgen_last_error());
        return -1;
    }
    dynem_status st = dynem_bake_write_glb(r->ctx, a, NULL, r->asset_path);
    dynem_asset_free(a);
    return soak_check(r, st, "bake_write_glb", 0);
}

static int make_renderer(soak_run* r)
{
    char why[256];
    if (dynem_headless_create(320, 240, &r->gl, why, sizeof why)) {
        soak_error(r, "--render: no headless GL context: %s", why);
        return -1;
    }
    dynem_renderer_desc rd = {.get_proc_address = dynem_headless_get_proc, .loader_user_data = r->gl};
    return soak_check(r, dynem_renderer_create(r->ctx, &rd, &r->renderer), "renderer_create", 0);
}

static void remove_files(soak_run* r)
{
    if (!r->dir[0]) return;
    unlink(r->state_path);
    unlink(r->asset_path);
    rmdir(r->dir);
}

/* ------------------------------------------------------------------- actions */

/* Frame i of the run: cycle frame i mod cycle, laps shifted in time so the sequence runs on. */
static void push_frame(soak_run* r, long i)
{
    const dynem__synth_frame* f = &r->f[i % r->o.cycle];
    dynem_colour_frame c;
    dynem_depth_frame d;
    dynem__synth_colour_desc(r->synth, f, &c);
    dynem__synth_depth_desc(f, &d);
    double lap = (double)(i / r->o.cycle) * r->o.cycle * 0.2;
    c.timestamp += lap, d.timestamp += lap;
    soak_check(r, dynem_session_push_colour(r->session, &c), "push_colour", i);
    soak_check(r, dynem_session_push_depth(r->session, &d), "push_depth", i);
}

/* Paces the producer as a sensor would: waits while the queue holds more than one depth
 * frame, so none is dropped (a drop is counted in depth_dropped and judged). */
static void pace(soak_run* r)
{
    const struct timespec pause = {0, 200000};
    for (;;) {
        dynem_session_stats st = {.struct_size = sizeof st};
        if (dynem_session_stats_get(r->session, &st) != DYNEM_OK || st.queued_depth <= 1) return;
        nanosleep(&pause, NULL);
    }
}

static void move_origin(soak_run* r, long i)
{
    const float* p = r->positions[(r->n.origin_moves + 1) % SOAK_POSITIONS];
    if (!soak_check(r, dynem_session_set_origin(r->session, p), "set_origin", i)) ++r->n.origin_moves;
}

/* Two temporary translations (each ended --translate-for frames later: while one lasts, the
 * session re-translates the EM every translate_period, the costliest action), then a
 * permanent one. */
static void translate(soak_run* r, long i)
{
    uint64_t k = r->n.translations_temporary + r->n.translations_permanent;
    const float* p = r->positions[(k + 2) % SOAK_POSITIONS];
    dynem_object_move mode = k % 3 == 2 ? DYNEM_MOVE_PERMANENT : DYNEM_MOVE_TEMPORARY;
    if (soak_check(r, dynem_session_set_object_position(r->session, p, mode), "set_object_position", i)) return;
    if (mode == DYNEM_MOVE_PERMANENT) ++r->n.translations_permanent;
    else ++r->n.translations_temporary;
}

static void end_translation(soak_run* r, long i)
{
    if (!soak_check(r, dynem_session_set_object_position(r->session, NULL, DYNEM_MOVE_TEMPORARY), "end translation", i))
        ++r->n.translation_ends;
}

static double sh_max_rel_diff(const dynem_session_lighting* a, const dynem_session_lighting* b)
{
    double worst = 0, norm2 = 0;
    for (int k = 0; k < a->bands * a->bands; ++k)
        for (int c = 0; c < 3; ++c) {
            norm2 += (double)a->sh[k][c] * a->sh[k][c];
            worst = fmax(worst, fabs((double)a->sh[k][c] - b->sh[k][c]));
        }
    return norm2 > 0 ? worst / sqrt(norm2) : worst;
}

/* Save, then load the file back and remove it (so a save that writes nothing fails the
 * next load). Without a temporary translation the loaded lighting must equal the saved
 * one to float rounding (a full projection against the incremental one: dynem/sh.h). */
static void save_and_load(soak_run* r, long i)
{
    dynem_session_lighting before = {.struct_size = sizeof before}, after = {.struct_size = sizeof after};
    if (soak_check(r, dynem_session_save(r->session, r->state_path), "save", i)) return;
    ++r->n.saves;
    int have = dynem_session_lighting_get(r->session, &before) == DYNEM_OK;
    if (soak_check(r, dynem_session_load(r->session, r->state_path), "load", i)) return;
    ++r->n.loads;
    unlink(r->state_path);
    if (!have || before.translated) return;
    if (soak_check(r, dynem_session_lighting_get(r->session, &after), "lighting_get after load", i)) return;
    double d = sh_max_rel_diff(&before, &after);
    r->n.load_max_rel_diff = fmax(r->n.load_max_rel_diff, d);
    ++r->n.loads_compared;
    if (!(d <= 1e-5)) soak_error(r, "frame %ld: the loaded lighting differs from the saved one by %.3g (relative)", i, d);
}

static void draw_once(soak_run* r, const dynem_render_asset* asset, long i)
{
    dynem_render_frame_desc fd = {.struct_size = sizeof fd, .clear = 1};
    const dynem__synth_frame* f = &r->f[i % r->o.cycle];
    fd.camera.intrinsics = f->colour_k;
    fd.camera.intrinsics.distortion_count = 0;
    dynem__synth_sizes(r->synth, NULL, NULL, NULL, &fd.camera.width, &fd.camera.height);
    memcpy(fd.camera.pose, f->colour_pose, sizeof fd.camera.pose);
    dynem_status st = dynem_session_draw(r->session, r->renderer, asset, &fd);
    if (st == DYNEM_ERROR_NO_DATA) return;
    if (!soak_check(r, st, "session_draw", i)) ++r->n.draws;
    dynem_headless_finish(r->gl);
}

/* The glTF asset loaded and freed (checked against the generated sphere); with --render
 * also a render asset, drawn once with the session's lighting. */
static void reload_asset(soak_run* r, long i)
{
    dynem_asset* a = NULL;
    if (soak_check(r, dynem_asset_load(r->ctx, r->asset_path, NULL, &a), "asset_load", i)) return;
    if (a->vertex_count == 0 || a->index_count == 0) soak_error(r, "frame %ld: the reloaded asset is empty", i);
    dynem_asset_free(a);
    ++r->n.asset_reloads;
    if (!r->renderer) return;
    dynem_render_asset* ra = NULL;
    dynem_render_asset_desc rd = {.struct_size = sizeof rd, .path = r->asset_path, .cosine_fallback = 1};
    if (soak_check(r, dynem_render_asset_load(r->renderer, &rd, &ra), "render_asset_load", i)) return;
    ++r->n.render_reloads;
    draw_once(r, ra, i);
    dynem_render_asset_destroy(ra);
}

/* Every --sample-every frames: the queue drained, the session's counters, the snapshot and
 * the EM checked, resident memory sampled. */
static void sample(soak_run* r, long i)
{
    soak_check(r, dynem_session_flush(r->session), "flush", i);
    dynem_session_lighting l = {.struct_size = sizeof l};
    if (dynem_session_lighting_get(r->session, &l) == DYNEM_OK) {
        check_lighting(r, &l, i);
        ++r->n.lighting_checks;
    }
    check_em(r, i);
    dynem_session_stats st = {.struct_size = sizeof st};
    soak_check(r, dynem_session_stats_get(r->session, &st), "stats_get", i);
    if (st.failed || st.depth_dropped)
        soak_error(r, "frame %ld: session counters: %llu failed (%s), %llu dropped", i, (unsigned long long)st.failed,
                   st.last_failure_message, (unsigned long long)st.depth_dropped);
    sample_rss(r, i);
}

/* SIGINT / SIGTERM end the run early: the report is still printed (and written), marked
 * interrupted, and the exit status is 1. */
static volatile sig_atomic_t soak_interrupted;

static void on_signal(int sig)
{
    (void)sig;
    soak_interrupted = 1;
}

static void progress(const soak_run* r, long i, double t0)
{
    if (r->rss_count == 0 || i % (10 * r->o.sample_every) != 0) return;
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    printf("soak: frame %ld, RSS %.1f MiB, %.0f s\n", i, r->rss_kib[r->rss_count - 1] / 1024,
           t.tv_sec + 1e-9 * t.tv_nsec - t0);
    fflush(stdout);
}

static int due(long i, long every)
{
    return every > 0 && i > 0 && i % every == 0;
}

static void run_frames(soak_run* r, double t0)
{
    for (long i = 0; i < r->o.frames && atomic_load(&r->err.count) == 0 && !soak_interrupted; ++i) {
        /* save first: a state saved right after set_origin holds an empty EM, whose load
         * withdraws the lighting (nothing to compare) */
        if (due(i, r->o.save_every)) save_and_load(r, i);
        if (due(i, r->o.reload_every)) reload_asset(r, i);
        if (due(i, r->o.move_every)) move_origin(r, i);
        if (due(i, r->o.translate_every)) translate(r, i);
        if (i > r->o.translate_every && due(i - r->o.translate_for, r->o.translate_every) &&
            (r->n.translations_temporary + r->n.translations_permanent) % 3 != 0)
            end_translation(r, i);
        push_frame(r, i);
        ++r->n.frames;
        pace(r);
        if (i % r->o.sample_every == 0 || i + 1 == r->o.frames) {
            sample(r, i);
            progress(r, i, t0);
        }
    }
    soak_check(r, dynem_session_flush(r->session), "flush", r->o.frames);
}

/* ------------------------------------------------------------------- report */

static cJSON* floats3(const float v[3], double scale)
{
    cJSON* a = cJSON_CreateArray();
    for (int c = 0; c < 3; ++c) cJSON_AddItemToArray(a, cJSON_CreateNumber(scale * v[c]));
    return a;
}

typedef struct soak_result {
    double wall_s, cpu_s, slope, max_kib;
    int fitted;
    dynem_session_stats st;
} soak_result;

static cJSON* counts_json(const soak_run* r)
{
    cJSON* o = cJSON_CreateObject();
    const soak_counts* n = &r->n;
    cJSON_AddNumberToObject(o, "frames", (double)n->frames);
    cJSON_AddNumberToObject(o, "origin_moves", (double)n->origin_moves);
    cJSON_AddNumberToObject(o, "translations_temporary", (double)n->translations_temporary);
    cJSON_AddNumberToObject(o, "translations_permanent", (double)n->translations_permanent);
    cJSON_AddNumberToObject(o, "translation_ends", (double)n->translation_ends);
    cJSON_AddNumberToObject(o, "saves", (double)n->saves);
    cJSON_AddNumberToObject(o, "loads", (double)n->loads);
    cJSON_AddNumberToObject(o, "loads_compared", (double)n->loads_compared);
    cJSON_AddNumberToObject(o, "asset_reloads", (double)n->asset_reloads);
    cJSON_AddNumberToObject(o, "render_reloads", (double)n->render_reloads);
    cJSON_AddNumberToObject(o, "draws", (double)n->draws);
    cJSON_AddNumberToObject(o, "lighting_checks", (double)n->lighting_checks);
    cJSON_AddNumberToObject(o, "reader_reads", (double)atomic_load(&r->reads));
    return o;
}

static cJSON* session_json(const dynem_session_stats* st)
{
    cJSON* o = cJSON_CreateObject();
    cJSON_AddNumberToObject(o, "depth_pushed", (double)st->depth_pushed);
    cJSON_AddNumberToObject(o, "depth_processed", (double)st->depth_processed);
    cJSON_AddNumberToObject(o, "depth_accepted", (double)st->depth_accepted);
    cJSON_AddNumberToObject(o, "depth_dropped", (double)st->depth_dropped);
    cJSON_AddNumberToObject(o, "colour_dropped", (double)st->colour_dropped);
    cJSON_AddNumberToObject(o, "failed", (double)st->failed);
    return o;
}

static cJSON* memory_json(const soak_run* r, const soak_result* res)
{
    cJSON* o = cJSON_CreateObject();
    cJSON_AddNumberToObject(o, "warmup_frames", (double)r->o.warmup);
    cJSON_AddNumberToObject(o, "sample_every", (double)r->o.sample_every);
    cJSON_AddNumberToObject(o, "samples_fitted", res->fitted);
    if (isfinite(res->slope)) cJSON_AddNumberToObject(o, "rss_slope_kib_per_10k_frames", res->slope);
    else cJSON_AddNullToObject(o, "rss_slope_kib_per_10k_frames");
    cJSON_AddNumberToObject(o, "max_rss_kib", res->max_kib);
    cJSON* s = cJSON_AddArrayToObject(o, "rss_kib");
    for (int i = 0; i < r->rss_count; ++i) {
        cJSON* p = cJSON_CreateArray();
        cJSON_AddItemToArray(p, cJSON_CreateNumber((double)r->rss_frame[i]));
        cJSON_AddItemToArray(p, cJSON_CreateNumber(r->rss_kib[i]));
        cJSON_AddItemToArray(s, p);
    }
    return o;
}

static cJSON* lighting_json(const soak_run* r)
{
    cJSON* o = cJSON_CreateObject();
    int any = r->seen.dc_max[0] >= r->seen.dc_min[0];
    cJSON_AddBoolToObject(o, "finite", any && atomic_load(&r->err.count) == 0);
    cJSON_AddNumberToObject(o, "margin", r->o.margin);
    cJSON_AddItemToObject(o, "dc_bound_low", floats3(r->range.lo, SQRT_4PI * (1 - r->o.margin)));
    cJSON_AddItemToObject(o, "dc_bound_high", floats3(r->range.hi, SQRT_4PI * (1 + r->o.margin)));
    cJSON_AddItemToObject(o, "dc_min", any ? floats3(r->seen.dc_min, 1) : cJSON_CreateNull());
    cJSON_AddItemToObject(o, "dc_max", any ? floats3(r->seen.dc_max, 1) : cJSON_CreateNull());
    cJSON_AddNumberToObject(o, "min_dc_over_low_bound", any ? r->seen.low_ratio : 0);
    cJSON_AddNumberToObject(o, "max_norm_over_high_bound", any ? r->seen.high_ratio : 0);
    cJSON_AddNumberToObject(o, "load_max_rel_diff", r->n.load_max_rel_diff);
    return o;
}

static int write_json(const soak_run* r, const soak_result* res)
{
    cJSON* o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "command", "soak");
    cJSON_AddNumberToObject(o, "frames", (double)r->o.frames);
    cJSON_AddNumberToObject(o, "cycle", (double)r->o.cycle);
    cJSON_AddNumberToObject(o, "seed", (double)r->o.seed);
    cJSON_AddBoolToObject(o, "render", r->o.render);
    cJSON_AddNumberToObject(o, "wall_s", res->wall_s);
    cJSON_AddNumberToObject(o, "cpu_s", res->cpu_s);
    cJSON_AddItemToObject(o, "counts", counts_json(r));
    cJSON_AddItemToObject(o, "session", session_json(&res->st));
    cJSON_AddItemToObject(o, "memory", memory_json(r, res));
    cJSON_AddItemToObject(o, "lighting", lighting_json(r));
    cJSON_AddNumberToObject(o, "torn_snapshots", (double)atomic_load(&r->torn));
    cJSON_AddNumberToObject(o, "errors", (double)atomic_load(&r->err.count));
    cJSON_AddStringToObject(o, "first_error", r->err.first);
    char* text = cJSON_Print(o);
    cJSON_Delete(o);
    FILE* f = text ? fopen(r->o.json, "w") : NULL;
    int ok = f && fputs(text, f) >= 0 && fputc('\n', f) != EOF;
    if (f && fclose(f)) ok = 0;
    free(text);
    if (!ok) fprintf(stderr, "dynem soak: cannot write %s: %s\n", r->o.json, strerror(errno));
    return ok ? 0 : -1;
}

static void print_result(const soak_run* r, const soak_result* res)
{
    const soak_counts* n = &r->n;
    printf("soak: %llu frames in %.1f s (%.0f frames/s, %.1f s CPU), %llu accepted, %llu dropped, %llu failed\n",
           (unsigned long long)n->frames, res->wall_s, n->frames / fmax(res->wall_s, 1e-9), res->cpu_s,
           (unsigned long long)res->st.depth_accepted, (unsigned long long)res->st.depth_dropped,
           (unsigned long long)res->st.failed);
    printf("actions: %llu origin moves, %llu+%llu translations (temporary+permanent, %llu ended), %llu saves, %llu "
           "loads (%llu compared, max rel diff %.2e), %llu asset reloads, %llu render reloads, %llu draws\n",
           (unsigned long long)n->origin_moves, (unsigned long long)n->translations_temporary,
           (unsigned long long)n->translations_permanent, (unsigned long long)n->translation_ends,
           (unsigned long long)n->saves, (unsigned long long)n->loads, (unsigned long long)n->loads_compared,
           n->load_max_rel_diff, (unsigned long long)n->asset_reloads, (unsigned long long)n->render_reloads,
           (unsigned long long)n->draws);
    printf("memory: max RSS %.1f MiB; slope after %ld frames: %.1f KiB per 10k frames (%d samples)\n",
           res->max_kib / 1024, r->o.warmup, res->slope, res->fitted);
    printf("lighting: %llu checks here, %llu reads by the reader thread, %llu torn; DC min %.4f %.4f %.4f max %.4f "
           "%.4f %.4f within [%.4f %.4f %.4f, %.4f %.4f %.4f] (margin %.2f; DC / low bound ≥ %.2f, norm / high bound ≤ %.2f)\n",
           (unsigned long long)n->lighting_checks, (unsigned long long)atomic_load(&r->reads),
           (unsigned long long)atomic_load(&r->torn), r->seen.dc_min[0], r->seen.dc_min[1], r->seen.dc_min[2],
           r->seen.dc_max[0], r->seen.dc_max[1], r->seen.dc_max[2], SQRT_4PI * r->range.lo[0] * (1 - r->o.margin),
           SQRT_4PI * r->range.lo[1] * (1 - r->o.margin), SQRT_4PI * r->range.lo[2] * (1 - r->o.margin),
           SQRT_4PI * r->range.hi[0] * (1 + r->o.margin), SQRT_4PI * r->range.hi[1] * (1 + r->o.margin),
           SQRT_4PI * r->range.hi[2] * (1 + r->o.margin), r->o.margin, r->seen.low_ratio, r->seen.high_ratio);
    uint64_t e = atomic_load(&r->err.count);
    if (e) printf("errors: %llu; first: %s\n", (unsigned long long)e, r->err.first);
    else printf("errors: 0\n");
}

/* ------------------------------------------------------------------- command */

static double now_s(clockid_t clock)
{
    struct timespec t;
    clock_gettime(clock, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static void soak_free(soak_run* r)
{
    dynem_session_destroy(r->session);
    if (r->renderer) dynem_renderer_destroy(r->renderer);
    if (r->gl) dynem_headless_destroy(r->gl);
    remove_files(r);
    if (r->f)
        for (long i = 0; i < r->o.cycle; ++i) dynem__synth_frame_free(&r->f[i]);
    free(r->f);
    dynem__synth_destroy(r->synth);
    dynem_context_destroy(r->ctx);
    free(r->rss_kib);
    free(r->rss_frame);
    pthread_mutex_destroy(&r->seen_lock);
}

static int soak_setup(soak_run* r)
{
    if (make_frames(r)) {
        soak_error(r, "cannot render the synthetic frames (out of memory)");
        return -1;
    }
    room_range_make(r);
    if (make_session(r) || make_files(r) || (r->o.render && make_renderer(r))) return -1;
    return 0;
}

DYNEM_COMMAND(soak,
              "soak [--frames N] [--cycle N] [--sample-every K] [--warmup N] [--move-every N] [--translate-every N] "
              "[--translate-for N] [--save-every N] [--reload-every N] [--render] [--margin F] [--json FILE]",
              "long run of a session on synthetic frames: memory slope, errors, lighting range")
{
    soak_run* r = calloc(1, sizeof *r);
    if (!r) return 1;
    int rc = parse_options(argc, argv, &r->o);
    if (rc) {
        free(r);
        return rc;
    }
    pthread_mutex_init(&r->seen_lock, NULL);
    for (int c = 0; c < 3; ++c) r->seen.dc_min[c] = INFINITY, r->seen.dc_max[c] = -INFINITY;
    r->seen.low_ratio = INFINITY;
    soak_result res = {.st = {.struct_size = sizeof res.st}};
    double t0 = now_s(CLOCK_MONOTONIC), c0 = now_s(CLOCK_PROCESS_CPUTIME_ID);
    if (!soak_setup(r)) {
        int reader = !pthread_create(&r->reader, NULL, reader_main, r);
        if (!reader) soak_error(r, "cannot start the reader thread");
        signal(SIGINT, on_signal);
        signal(SIGTERM, on_signal);
        run_frames(r, t0);
        if (soak_interrupted) soak_error(r, "interrupted after %llu frames", (unsigned long long)r->n.frames);
        atomic_store(&r->stop, 1);
        if (reader) pthread_join(r->reader, NULL);
        soak_check(r, dynem_session_stats_get(r->session, &res.st), "stats_get", r->o.frames);
        if (res.st.depth_accepted == 0) soak_error(r, "no frame was accepted");
    }
    res.wall_s = now_s(CLOCK_MONOTONIC) - t0, res.cpu_s = now_s(CLOCK_PROCESS_CPUTIME_ID) - c0;
    res.slope = rss_slope(r, &res.max_kib, &res.fitted);
    print_result(r, &res);
    if (r->o.json && write_json(r, &res)) soak_error(r, "cannot write the JSON");
    rc = atomic_load(&r->err.count) ? 1 : 0;
    soak_free(r);
    free(r);
    return rc;
}
