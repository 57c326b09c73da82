/* test_session.c — the pipeline object (dynem/session.h): worker and synchronous modes
 * agree bit for bit, the SH equal a full projection of the same EM after every kind of
 * change, rejected frames keep the lighting, the bounded queue drops the oldest depth
 * frame, snapshots are never torn while four threads run (pusher, worker, reader and a
 * render thread drawing with dynem_session_draw), bad input is refused. Drawing itself:
 * test_session_draw.c; the 7-Scenes frames: test_session_scenes.c. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "dynem/session.h"
#include "headless.h"
#include "synth.h"

#define FRAMES 40
#define DW 112
#define DH 86
#define EMW 400
#define EMH 200
#define BANDS 4

/* The synthetic sweep, rendered once. */
static dynem__synth* synth;
static dynem__synth_frame frames[FRAMES];
static dynem_context* context; /* for the sessions made with ctx NULL below */

static int group_setup(void** state)
{
    (void)state;
    dynem__synth_desc sd = {.seed = 3, .frames = 240, .depth_width = DW, .depth_height = DH,
                            .colour_width = 160, .colour_height = 120};
    if (dynem_context_create(NULL, &context) != DYNEM_OK || !(synth = dynem__synth_create(&sd))) return -1;
    for (int i = 0; i < FRAMES; ++i) {
        if (!dynem__synth_frame_alloc(synth, &frames[i])) return -1;
        dynem__synth_render(synth, i, &frames[i]);
    }
    return 0;
}

static int group_teardown(void** state)
{
    (void)state;
    for (int i = 0; i < FRAMES; ++i) dynem__synth_frame_free(&frames[i]);
    dynem__synth_destroy(synth);
    dynem_context_destroy(context);
    return 0;
}

static dynem_session_desc session_desc(int synchronous, int queue_depth)
{
    dynem_session_desc d = {.struct_size = sizeof d, .bands = BANDS, .synchronous = synchronous,
                            .queue_depth = queue_depth};
    d.acquirer = (dynem_acquirer_desc){.struct_size = sizeof d.acquirer, .depth_width = DW, .depth_height = DH,
                                       .em_width = EMW, .em_height = EMH};
    dynem__synth_origin(synth, d.acquirer.origin);
    return d;
}

static dynem_session* session_new(dynem_context* ctx, int synchronous, int queue_depth)
{
    dynem_session_desc d = session_desc(synchronous, queue_depth);
    dynem_session* s = NULL;
    dynem_status st = dynem_session_create(ctx ? ctx : context, &d, &s);
    if (st != DYNEM_OK) print_error("dynem_session_create: %s\n", dynem_last_error());
    assert_int_equal(st, DYNEM_OK);
    return s;
}

/* Frame i of the sweep, cycling, with times shifted so that a second lap runs on. */
static void frame_descs(int i, dynem_colour_frame* c, dynem_depth_frame* d)
{
    const dynem__synth_frame* f = &frames[i % FRAMES];
    dynem__synth_colour_desc(synth, f, c);
    dynem__synth_depth_desc(f, d);
    double lap = (i / FRAMES) * FRAMES * 0.2;
    c->timestamp += lap, d->timestamp += lap;
}

static void push_frame(dynem_session* s, int i)
{
    dynem_colour_frame c;
    dynem_depth_frame d;
    frame_descs(i, &c, &d);
    assert_int_equal(dynem_session_push_colour(s, &c), DYNEM_OK);
    assert_int_equal(dynem_session_push_depth(s, &d), DYNEM_OK);
}

static dynem_session_stats stats_of(dynem_session* s)
{
    dynem_session_stats st = {.struct_size = sizeof st};
    assert_int_equal(dynem_session_stats_get(s, &st), DYNEM_OK);
    return st;
}

static dynem_session_lighting lighting_of(dynem_session* s)
{
    dynem_session_lighting l = {.struct_size = sizeof l};
    assert_int_equal(dynem_session_lighting_get(s, &l), DYNEM_OK);
    return l;
}

/* The test's own FNV-1a 64, as the header documents it. */
static uint64_t fnv1a(const void* p, size_t n)
{
    uint64_t h = 14695981039346656037ull;
    for (size_t i = 0; i < n; ++i) h = (h ^ ((const uint8_t*)p)[i]) * 1099511628211ull;
    return h;
}

static int checksum_ok(const dynem_session_lighting* l)
{
    return fnv1a(l, offsetof(dynem_session_lighting, checksum)) == l->checksum;
}

/* Full projection of an acquirer's EM by a fresh, non-incremental projector at the
 * session's level (the incremental projectors' default, sh.h). */
static void full_projection(dynem_acquirer* a, float (*coeffs)[3])
{
    dynem_em_view em;
    assert_int_equal(dynem_acquirer_em(a, &em), DYNEM_OK);
    dynem_sh_projector_desc pd = {.width = em.width, .height = em.height, .bands = BANDS,
                                  .level = DYNEM_SH_LEVEL_DEFAULT};
    dynem_sh_projector* p;
    assert_int_equal(dynem_sh_projector_create(&pd, &p), DYNEM_OK);
    assert_int_equal(dynem_sh_projector_project(p, &em, coeffs), DYNEM_OK);
    dynem_sh_projector_destroy(p);
}

static double max_rel_diff(const float (*a)[3], const float (*b)[3], int n)
{
    double scale = 0, diff = 0;
    for (int i = 0; i < n; ++i)
        for (int k = 0; k < 3; ++k) {
            scale = fmax(scale, fabs(b[i][k]));
            diff = fmax(diff, fabs((double)a[i][k] - b[i][k]));
        }
    return diff / scale;
}

/* ---------------------------------------------------------------- tests */

static void test_sync_and_worker_identical(void** state)
{
    (void)state;
    dynem_session_lighting l[2];
    dynem_session_stats st[2];
    for (int mode = 0; mode < 2; ++mode) {
        dynem_session* s = session_new(NULL, mode == 0, FRAMES + 4);
        for (int i = 0; i < FRAMES; ++i) push_frame(s, i);
        assert_int_equal(dynem_session_flush(s), DYNEM_OK);
        l[mode] = lighting_of(s);
        st[mode] = stats_of(s);
        dynem_session_destroy(s);
    }
    for (int mode = 0; mode < 2; ++mode) {
        assert_int_equal(st[mode].depth_pushed, FRAMES);
        assert_int_equal(st[mode].depth_processed, FRAMES);
        assert_int_equal(st[mode].depth_dropped, 0);
        assert_int_equal(st[mode].failed, 0);
        assert_true(st[mode].depth_accepted >= FRAMES - 8);
        assert_true(checksum_ok(&l[mode]));
        assert_int_equal(l[mode].version, FRAMES);
    }
    assert_int_equal(st[0].depth_accepted, st[1].depth_accepted);
    assert_int_equal(l[0].frame_index, l[1].frame_index);
    assert_memory_equal(l[0].sh, l[1].sh, sizeof(float) * 3 * BANDS * BANDS);
    assert_memory_equal(&l[0].correction, &l[1].correction, sizeof l[0].correction);
    assert_memory_equal(&l[0].engine, &l[1].engine, sizeof l[0].engine);
    assert_true(l[0].covered_solid_angle == l[1].covered_solid_angle);
    assert_true(l[0].covered_solid_angle > 0.5 && l[0].covered_solid_angle <= 12.567);
    assert_true(l[0].sh[0][0] > 0);
    assert_int_equal(l[0].shade_bands, BANDS);
    assert_true(l[0].engine.has_main_light);
    /* the snapshot's engine values are dynem/engine.h's of its own coefficients */
    dynem_engine_lighting e;
    assert_int_equal(dynem_engine_lighting_from_sh(l[0].bands, (const float(*)[3])l[0].sh, &l[0].correction, &e),
                     DYNEM_OK);
    assert_memory_equal(&e, &l[0].engine, sizeof e);
}

/* A copy of depth frame d with point 0's x NaN: passes the push checks, refused by the
 * acquirer when processed (free the points). */
static dynem_depth_frame nan_point_frame(const dynem_depth_frame* d)
{
    float* pts = malloc((size_t)d->point_count * 16);
    assert_non_null(pts);
    memcpy(pts, d->points, (size_t)d->point_count * 16);
    pts[0] = NAN;
    dynem_depth_frame bad = *d;
    bad.points = pts;
    return bad;
}

/* After flushing: the session's last frame is the reference acquirer's, its SH equal a
 * full projection of the reference's EM (to 1e-6) and its correction is the reference's. */
static dynem_session_lighting expect_matches_reference(dynem_session* s, dynem_acquirer* ref)
{
    assert_int_equal(dynem_session_flush(s), DYNEM_OK);
    dynem_frame_stats rst = {.struct_size = sizeof rst};
    assert_int_equal(dynem_acquirer_last_stats(ref, &rst), DYNEM_OK);
    dynem_session_lighting l = lighting_of(s);
    assert_int_equal(l.stats.index, rst.index);
    assert_int_equal(l.stats.accepted, rst.accepted);
    float want[BANDS * BANDS][3];
    full_projection(ref, want);
    assert_true(max_rel_diff((const float(*)[3])l.sh, (const float(*)[3])want, BANDS * BANDS) < 1e-6);
    dynem_colour_correction cc;
    assert_int_equal(dynem_acquirer_correction(ref, &cc), DYNEM_OK);
    assert_memory_equal(&l.correction, &cc, sizeof cc);
    return l;
}

/* The session's lighting against a full projection of a plain acquirer's EM, the
 * acquirer fed the same frames and commands: checked after every kind of change (accepted
 * frames, a rejected frame, a frame refused while processed, set_origin, reset), in both
 * modes (worker: flushed before each look). */
static void matches_full_projection(int synchronous)
{
    dynem_session* s = session_new(NULL, synchronous, FRAMES);
    dynem_session_desc d = session_desc(1, 0);
    dynem_acquirer* ref;
    assert_int_equal(dynem_acquirer_create(context, &d.acquirer, &ref), DYNEM_OK);
    float origin2[3];
    memcpy(origin2, d.acquirer.origin, sizeof origin2);
    origin2[0] += 0.05f;
    int fresh = 0, compared = 0;
    for (int i = 0; i < FRAMES; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame df;
        frame_descs(i, &c, &df);
        if (i == 15) {
            uint64_t version = lighting_of(s).version;
            assert_int_equal(dynem_session_set_origin(s, origin2), DYNEM_OK);
            assert_int_equal(dynem_acquirer_set_origin(ref, origin2), DYNEM_OK);
            assert_int_equal(dynem_session_flush(s), DYNEM_OK);
            assert_int_equal(lighting_of(s).version, version); /* kept until the next frame */
            fresh = 0;
        }
        if (i == 20) { /* refused while processed: nothing changes, not even the version */
            dynem_depth_frame bad = nan_point_frame(&df);
            dynem_session_lighting before = lighting_of(s);
            assert_int_equal(dynem_session_push_depth(s, &bad), synchronous ? DYNEM_ERROR_INVALID_ARGUMENT : DYNEM_OK);
            dynem_session_lighting after = expect_matches_reference(s, ref);
            assert_int_equal(after.version, before.version);
            assert_int_equal(stats_of(s).failed, 1);
            free((void*)bad.points);
        }
        if (i == 23) { /* its depth frame alone first: no colour near it, rejected */
            dynem_session_lighting before = lighting_of(s);
            assert_int_equal(dynem_session_push_depth(s, &df), DYNEM_OK);
            assert_int_equal(dynem_acquirer_submit_depth(ref, &df), DYNEM_OK);
            dynem_session_lighting after = expect_matches_reference(s, ref);
            assert_int_equal(after.stats.outcome, DYNEM_FRAME_NO_COLOUR);
            assert_int_equal(after.version, before.version + 1);
            assert_int_equal(after.frame_index, before.frame_index);
            compared++;
        }
        if (i == 28) {
            assert_int_equal(dynem_session_reset(s), DYNEM_OK);
            dynem_acquirer_reset(ref);
            assert_int_equal(dynem_session_flush(s), DYNEM_OK);
            dynem_session_lighting l = {.struct_size = sizeof l};
            assert_int_equal(dynem_session_lighting_get(s, &l), DYNEM_ERROR_NO_DATA);
            fresh = 0;
        }
        push_frame(s, i);
        assert_int_equal(dynem_acquirer_submit_colour(ref, &c), DYNEM_OK);
        assert_int_equal(dynem_acquirer_submit_depth(ref, &df), DYNEM_OK);
        dynem_frame_stats rst = {.struct_size = sizeof rst};
        dynem_acquirer_last_stats(ref, &rst);
        fresh |= rst.accepted;
        if (!fresh) continue;
        expect_matches_reference(s, ref);
        compared++;
    }
    assert_true(compared >= FRAMES - 10);
    assert_int_equal(stats_of(s).failed, 1);
    dynem_acquirer_destroy(ref);
    dynem_session_destroy(s);
}

static void test_matches_full_projection_sync(void** state)
{
    (void)state;
    matches_full_projection(1);
}

static void test_matches_full_projection_worker(void** state)
{
    (void)state;
    matches_full_projection(0);
}

static void test_rejected_frame_keeps_lighting(void** state)
{
    (void)state;
    dynem_session* s = session_new(NULL, 1, 0);
    for (int i = 0; i < 10; ++i) push_frame(s, i);
    dynem_session_lighting before = lighting_of(s);
    /* frame 10 paired with an all-black colour frame: badly exposed, not projected */
    dynem_colour_frame c;
    dynem_depth_frame d;
    frame_descs(10, &c, &d);
    size_t ybytes = (size_t)c.camera.width * c.camera.height;
    uint8_t* black = malloc(ybytes * 3 / 2);
    memset(black, 0, ybytes);
    memset(black + ybytes, 128, ybytes / 2);
    c.planes[0] = black, c.planes[1] = black + ybytes;
    c.strides[0] = c.strides[1] = 0;
    assert_int_equal(dynem_session_push_colour(s, &c), DYNEM_OK);
    assert_int_equal(dynem_session_push_depth(s, &d), DYNEM_OK);
    dynem_session_lighting after = lighting_of(s);
    assert_int_equal(after.version, before.version + 1);
    assert_int_equal(after.stats.accepted, 0);
    assert_int_equal(after.stats.outcome, DYNEM_FRAME_BADLY_EXPOSED);
    assert_int_equal(after.stats.index, 10);
    assert_int_equal(after.frame_index, before.frame_index);
    assert_true(after.stage_ms[DYNEM_SESSION_STAGE_SH] == 0);
    assert_memory_equal(after.sh, before.sh, sizeof after.sh);
    assert_memory_equal(&after.correction, &before.correction, sizeof after.correction);
    assert_true(checksum_ok(&after));
    push_frame(s, 11);
    dynem_session_lighting next = lighting_of(s);
    assert_int_equal(next.frame_index, 11);
    assert_true(memcmp(next.sh, before.sh, sizeof next.sh) != 0);
    free(black);
    dynem_session_destroy(s);
}

/* ---- a logger that can hold the worker: deterministic queue states ---- */

typedef struct gate {
    pthread_mutex_t m;
    pthread_cond_t c;
    int armed, held, logged;
} gate;

static void gate_log(dynem_log_level level, const char* message, void* user)
{
    gate* g = user;
    if (level != DYNEM_LOG_DEBUG || !strstr(message, "not projected")) return;
    pthread_mutex_lock(&g->m);
    g->logged++;
    g->held = 1;
    pthread_cond_broadcast(&g->c);
    while (g->armed) pthread_cond_wait(&g->c, &g->m);
    g->held = 0;
    pthread_mutex_unlock(&g->m);
}

static void gate_wait_held(gate* g)
{
    pthread_mutex_lock(&g->m);
    while (!g->held) pthread_cond_wait(&g->c, &g->m);
    pthread_mutex_unlock(&g->m);
}

static void gate_open(gate* g)
{
    pthread_mutex_lock(&g->m);
    g->armed = 0;
    pthread_cond_broadcast(&g->c);
    pthread_mutex_unlock(&g->m);
}

/* A depth frame with no colour frame near it: rejected (NO_COLOUR), which logs. */
static void push_lonely_depth(dynem_session* s, int i)
{
    dynem_colour_frame c;
    dynem_depth_frame d;
    frame_descs(i, &c, &d);
    d.timestamp += 1000;
    assert_int_equal(dynem_session_push_depth(s, &d), DYNEM_OK);
}

static void test_full_queue_drops_oldest_depth(void** state)
{
    (void)state;
    gate g = {.armed = 1};
    pthread_mutex_init(&g.m, NULL);
    pthread_cond_init(&g.c, NULL);
    dynem_context* ctx;
    dynem_context_desc cd = {.logger = {.func = gate_log, .user_data = &g}};
    assert_int_equal(dynem_context_create(&cd, &ctx), DYNEM_OK);
    dynem_session* s = session_new(ctx, 0, 3);
    push_lonely_depth(s, 0);
    gate_wait_held(&g); /* the worker is inside frame 0 */
    for (int i = 1; i <= 10; ++i) push_frame(s, i);
    /* colour frames between depth frames are kept for pairing */
    for (int i = 0; i < 5; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame d;
        frame_descs(11, &c, &d);
        assert_int_equal(dynem_session_push_colour(s, &c), DYNEM_OK);
    }
    dynem_session_stats st = stats_of(s);
    assert_int_equal(st.depth_pushed, 11);
    assert_int_equal(st.queued_depth, 3);
    assert_int_equal(st.depth_dropped, 7);        /* frames 1–7 */
    /* colour frames that the ring of 3 would evict unused: 5 of the runs merged by the
     * depth drops (before frames 6–10), 2 of the 5 trailing ones */
    assert_int_equal(st.colour_dropped, 7);
    assert_int_equal(st.depth_processed, 0);
    gate_open(&g);
    assert_int_equal(dynem_session_flush(s), DYNEM_OK);
    st = stats_of(s);
    assert_int_equal(st.depth_processed, 4);
    assert_int_equal(st.queued_depth, 0);
    dynem_session_lighting l = lighting_of(s);
    dynem_colour_frame c;
    dynem_depth_frame d;
    frame_descs(10, &c, &d);
    assert_true(l.stats.timestamp == d.timestamp); /* the newest frames were kept */
    assert_int_equal(l.version, 4);

    /* destroy while the worker is held and the queue is full: joins, drops the rest */
    pthread_mutex_lock(&g.m);
    g.armed = 1;
    pthread_mutex_unlock(&g.m);
    pthread_mutex_lock(&g.m);
    int logged = g.logged;
    pthread_mutex_unlock(&g.m);
    push_lonely_depth(s, 12);
    gate_wait_held(&g);
    for (int i = 13; i < 20; ++i) push_lonely_depth(s, i);
    assert_int_equal(stats_of(s).queued_depth, 3);
    gate_open(&g);
    dynem_session_destroy(s);
    assert_true(g.logged >= logged + 1 && g.logged <= logged + 4);
    dynem_context_destroy(ctx);
    pthread_cond_destroy(&g.c);
    pthread_mutex_destroy(&g.m);
}

/* ---- four threads: pusher (this one), worker, reader, render thread ---- */

typedef struct reader {
    dynem_session* s;
    atomic_int done;
    long reads, torn, backwards;
} reader;

static void* reader_main(void* arg)
{
    reader* r = arg;
    uint64_t last = 0;
    while (!atomic_load(&r->done)) {
        dynem_session_lighting l = {.struct_size = sizeof l};
        if (dynem_session_lighting_get(r->s, &l) == DYNEM_OK) {
            r->reads++;
            r->torn += !checksum_ok(&l);
            r->backwards += l.version < last;
            last = l.version;
        }
        sched_yield();
    }
    return NULL;
}

enum { RW = 64, RH = 48 };

/* The render thread: its own EGL surfaceless context and renderer, drawing an
 * octahedron (cosine shading from its normals) with dynem_session_draw in a loop, at
 * most every 2 ms (a render loop's pace, which leaves the CPUs to the pipeline). */
typedef struct render_loop {
    dynem_session* s;
    atomic_int done;
    atomic_int ready;           /* set up (or skipped): the pipeline may start */
    int skipped;                /* no EGL context on this machine */
    atomic_long draws;          /* read by the pusher while drawing goes on */
    long no_data, failed;
    char why[256];
    uint8_t pixels[RW * RH * 4]; /* the last draw, after the pipeline stopped */
} render_loop;

static dynem_render_asset* octahedron_asset(dynem_renderer* r)
{
    static const float p[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
    uint32_t idx[24];
    for (int f = 0; f < 8; ++f) { /* one face per octant, wound outwards */
        uint32_t x = f & 1, y = 2 + (f >> 1 & 1), z = 4 + (f >> 2);
        int odd = (f & 1) ^ (f >> 1 & 1) ^ (f >> 2);
        idx[3 * f] = x, idx[3 * f + 1] = odd ? z : y, idx[3 * f + 2] = odd ? y : z;
    }
    dynem_render_mesh_desc md = {.vertex_count = 6, .positions = &p[0][0], .normals = &p[0][0], .index_count = 24,
                                 .indices = idx, .cosine_fallback = 1, .base_color_factor = {0.8f, 0.8f, 0.8f, 1}};
    dynem_render_mesh* mesh = NULL;
    dynem_render_asset* a = NULL;
    if (dynem_render_mesh_create(r, &md, &mesh) != DYNEM_OK) return NULL;
    if (dynem_render_asset_from_meshes(r, &mesh, 1, NULL, &a) != DYNEM_OK) dynem_render_mesh_destroy(mesh);
    return a;
}

/* A pinhole camera 3 m from the origin looking at it along +z; the octahedron at the origin. */
static dynem_render_frame_desc octahedron_frame(void)
{
    dynem_render_frame_desc fd = {.struct_size = sizeof fd, .clear = 1};
    fd.camera = (dynem_camera){.width = RW, .height = RH, .intrinsics = {.fx = 60, .fy = 60, .cx = 31.5f, .cy = 23.5f}};
    for (int k = 0; k < 4; ++k) fd.camera.pose[5 * k] = 1, fd.model[5 * k] = k < 3 ? 0.5f : 1;
    fd.camera.pose[14] = -3;
    return fd;
}

static int render_setup(render_loop* rl, dynem_headless** h, dynem_context** ctx, dynem_renderer** r,
                        dynem_render_asset** a)
{
    if (dynem_headless_create(RW, RH, h, rl->why, sizeof rl->why)) return -1;
    dynem_renderer_desc rd = {.get_proc_address = dynem_headless_get_proc, .loader_user_data = *h};
    if (dynem_context_create(NULL, ctx) != DYNEM_OK || dynem_renderer_create(*ctx, &rd, r) != DYNEM_OK ||
        !(*a = octahedron_asset(*r))) {
        snprintf(rl->why, sizeof rl->why, "renderer: %s", dynem_last_error());
        return -1;
    }
    return 0;
}

static void* render_main(void* arg)
{
    render_loop* rl = arg;
    dynem_headless* h = NULL;
    dynem_context* ctx = NULL;
    dynem_renderer* r = NULL;
    dynem_render_asset* a = NULL;
    if (render_setup(rl, &h, &ctx, &r, &a)) rl->skipped = 1;
    atomic_store(&rl->ready, 1);
    dynem_render_frame_desc fd = octahedron_frame();
    while (!rl->skipped && !atomic_load(&rl->done)) {
        dynem_status st = dynem_session_draw(rl->s, r, a, &fd);
        if (st == DYNEM_OK) atomic_fetch_add(&rl->draws, 1);
        rl->no_data += st == DYNEM_ERROR_NO_DATA;
        if (st != DYNEM_OK && st != DYNEM_ERROR_NO_DATA && !rl->failed++)
            snprintf(rl->why, sizeof rl->why, "%s", dynem_last_error());
        if (atomic_load(&rl->draws) % 32 == 0) dynem_headless_finish(h);
        nanosleep(&(struct timespec){.tv_nsec = 2000000}, NULL);
    }
    if (!rl->skipped && dynem_session_draw(rl->s, r, a, &fd) == DYNEM_OK) dynem_headless_read_rgba(h, rl->pixels);
    dynem_render_asset_destroy(a);
    dynem_renderer_destroy(r);
    dynem_context_destroy(ctx);
    dynem_headless_destroy(h);
    return NULL;
}

static void expect_render_loop_ok(const render_loop* rl)
{
    if (rl->skipped) {
        print_message("render thread skipped (no GL context): %s\n", rl->why);
        return;
    }
    if (rl->failed) print_error("dynem_session_draw failed %ld times: %s\n", rl->failed, rl->why);
    assert_int_equal(rl->failed, 0);
    assert_true(atomic_load(&rl->draws) > 0);
    const uint8_t* centre = rl->pixels + ((size_t)RH / 2 * RW + RW / 2) * 4;
    assert_true(centre[0] + centre[1] + centre[2] > 0); /* the lit object, not the black clear */
    assert_true(rl->pixels[0] + rl->pixels[1] + rl->pixels[2] == 0);
}

static void test_four_threads(void** state)
{
    (void)state;
    const char* env = getenv("DYNEM_SESSION_FRAMES");
    int n = env ? atoi(env) : 300;
    if (n < FRAMES) n = FRAMES;
    dynem_session* s = session_new(NULL, 0, 4);
    reader r = {.s = s};
    render_loop* rl = calloc(1, sizeof *rl);
    assert_non_null(rl);
    rl->s = s;
    atomic_init(&r.done, 0);
    atomic_init(&rl->done, 0);
    atomic_init(&rl->ready, 0);
    atomic_init(&rl->draws, 0);
    /* llvmpipe's rasteriser threads synchronise through futexes that ThreadSanitizer
     * cannot see (Mesa is not instrumented), so their hand-offs would be reported as races
     * inside Mesa: rasterise on the render thread itself (set before any thread starts). */
    setenv("LP_NUM_THREADS", "0", 0);
    pthread_t th, render;
    assert_int_equal(pthread_create(&th, NULL, reader_main, &r), 0);
    assert_int_equal(pthread_create(&render, NULL, render_main, rl), 0);
    while (!atomic_load(&rl->ready)) sched_yield(); /* drawing overlaps the whole pipeline */
    for (int i = 0; i < n; ++i) {
        push_frame(s, i);
        /* now and then wait for the worker, so that many frames are published while the
         * reader reads, not only dropped: each flush processes at least the last 4 */
        if (i % 6 == 5) assert_int_equal(dynem_session_flush(s), DYNEM_OK);
    }
    assert_int_equal(dynem_session_flush(s), DYNEM_OK);
    while (!rl->skipped && atomic_load(&rl->draws) == 0) sched_yield(); /* at least one lit draw */
    atomic_store(&r.done, 1);
    atomic_store(&rl->done, 1);
    pthread_join(th, NULL);
    pthread_join(render, NULL);
    dynem_session_stats st = stats_of(s);
    assert_int_equal(st.depth_pushed, n);
    assert_int_equal(st.depth_processed + st.depth_dropped, n);
    assert_true(st.depth_processed >= (uint64_t)n / 3);
    assert_int_equal(st.failed, 0);
    assert_int_equal(r.torn, 0);
    assert_int_equal(r.backwards, 0);
    expect_render_loop_ok(rl);
    dynem_session_lighting l = lighting_of(s);
    assert_int_equal(l.version, st.depth_processed);
    print_message("%d frames: %lu processed, %lu dropped, %ld snapshot reads, %ld draws (%ld before the first frame)\n",
                  n, (unsigned long)st.depth_processed, (unsigned long)st.depth_dropped, r.reads, atomic_load(&rl->draws),
                  rl->no_data);
    free(rl);
    dynem_session_destroy(s);
}

static void test_bad_input(void** state)
{
    (void)state;
    dynem_session* s = NULL;
    dynem_session_desc d = session_desc(0, 0);
    assert_int_equal(dynem_session_create(context, &d, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_session_create(NULL, &d, &s), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(s);
    dynem_session_desc bad[] = {d, d, d, d, d};
    bad[0].bands = 17, bad[1].queue_depth = DYNEM_SESSION_MAX_QUEUE + 1, bad[2].band_tolerance = NAN;
    bad[3].synchronous = 2, bad[4].acquirer.em_width = 100000;
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
        assert_int_not_equal(dynem_session_create(context, &bad[i], &s), DYNEM_OK);
        assert_null(s);
    }
    d.struct_size = sizeof d + 8;
    assert_int_equal(dynem_session_create(context, &d, &s), DYNEM_ERROR_UNSUPPORTED);
    assert_int_equal(dynem_session_push_depth(NULL, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    dynem_session_destroy(NULL);

    for (int mode = 0; mode < 2; ++mode) {
        s = session_new(NULL, mode, 0);
        dynem_session_lighting l = {.struct_size = sizeof l};
        assert_int_equal(dynem_session_lighting_get(s, &l), DYNEM_ERROR_NO_DATA);
        assert_int_equal(dynem_session_push_colour(s, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
        dynem_colour_frame c;
        dynem_depth_frame df;
        frame_descs(0, &c, &df);
        dynem_colour_frame c2 = c;
        c2.camera.width = 3; /* odd NV21 */
        assert_int_equal(dynem_session_push_colour(s, &c2), DYNEM_ERROR_INVALID_ARGUMENT);
        assert_non_null(strstr(dynem_last_error(), "dynem_session_push_colour"));
        c2 = c, c2.camera.pose[0] = NAN;
        assert_int_equal(dynem_session_push_colour(s, &c2), DYNEM_ERROR_INVALID_ARGUMENT);
        dynem_depth_frame d2 = df;
        d2.points = NULL;
        assert_int_equal(dynem_session_push_depth(s, &d2), DYNEM_ERROR_INVALID_ARGUMENT);
        d2 = df, d2.timestamp = INFINITY;
        assert_int_equal(dynem_session_push_depth(s, &d2), DYNEM_ERROR_INVALID_ARGUMENT);
        d2 = df, d2.camera.width = 100, d2.camera.height = 50; /* not the desc's depth size */
        assert_int_equal(dynem_session_push_depth(s, &d2), DYNEM_ERROR_INVALID_ARGUMENT); /* at push, both modes */
        assert_non_null(strstr(dynem_last_error(), "100x50"));
        float o[3] = {0, NAN, 0};
        assert_int_equal(dynem_session_set_origin(s, o), DYNEM_ERROR_INVALID_ARGUMENT);
        /* a NaN point passes the push checks; the acquirer refuses it when processing */
        float* pts = malloc((size_t)df.point_count * 16);
        memcpy(pts, df.points, (size_t)df.point_count * 16);
        pts[1] = NAN;
        d2 = df, d2.points = pts;
        dynem_status st = dynem_session_push_depth(s, &d2);
        assert_int_equal(st, mode ? DYNEM_ERROR_INVALID_ARGUMENT : DYNEM_OK); /* mode 1: synchronous */
        assert_int_equal(dynem_session_flush(s), DYNEM_OK);
        dynem_session_stats ss = stats_of(s);
        assert_int_equal(ss.failed, 1);
        assert_int_equal(ss.last_failure, DYNEM_ERROR_INVALID_ARGUMENT);
        assert_non_null(strstr(ss.last_failure_message, "NaN"));
        free(pts);
        /* a push after the failed ones works as usual */
        for (int i = 0; i < 3; ++i) push_frame(s, i);
        assert_int_equal(dynem_session_flush(s), DYNEM_OK);
        l = lighting_of(s);
        assert_int_equal(l.stats.index, 2);
        assert_int_equal(stats_of(s).depth_processed, 3);
        l.struct_size = sizeof l + 4;
        assert_int_equal(dynem_session_lighting_get(s, &l), DYNEM_ERROR_UNSUPPORTED);
        dynem_session_destroy(s);
    }
    assert_string_equal(dynem_session_stage_name(DYNEM_SESSION_STAGE_SH), "sh");
    assert_string_equal(dynem_session_stage_name(0), "rgbd");
    assert_null(dynem_session_stage_name(DYNEM_SESSION_STAGE_COUNT));
}

/* set_origin queued between pushes in worker mode lands between the same frames as in
 * synchronous mode: identical lighting. */
static void test_set_origin_between_pushes(void** state)
{
    (void)state;
    dynem_session_lighting l[2];
    for (int mode = 0; mode < 2; ++mode) {
        dynem_session* s = session_new(NULL, mode == 0, FRAMES);
        dynem_session_desc d = session_desc(1, 0);
        float o[3] = {d.acquirer.origin[0], d.acquirer.origin[1] + 0.03f, d.acquirer.origin[2]};
        for (int i = 0; i < 20; ++i) {
            if (i == 8) assert_int_equal(dynem_session_set_origin(s, o), DYNEM_OK);
            push_frame(s, i);
        }
        assert_int_equal(dynem_session_flush(s), DYNEM_OK);
        l[mode] = lighting_of(s);
        dynem_session_destroy(s);
    }
    assert_memory_equal(l[0].sh, l[1].sh, sizeof l[0].sh);
    assert_int_equal(l[0].frame_index, l[1].frame_index);
}

/* The SH of the acquirer's EM translated to p (an independent translation and a fresh
 * projection through the public calls). */
static void translated_projection(const dynem_acquirer* a, const float p[3], float (*coeffs)[3],
                                  dynem_em_buffers* keep)
{
    dynem_em_view em;
    assert_int_equal(dynem_acquirer_em(a, &em), DYNEM_OK);
    size_t n = (size_t)em.width * em.height;
    dynem_em_buffers b = {.width = em.width, .height = em.height, .colour = malloc(n * 12), .depth = malloc(n * 4),
                          .known = malloc(n)};
    dynem_translate_desc td = {.struct_size = sizeof td};
    assert_int_equal(dynem_em_translate(&td, &em, p, &b, NULL), DYNEM_OK);
    dynem_em_view v = {.width = b.width, .height = b.height, .colour = b.colour, .depth = b.depth, .known = b.known,
                       .known_count = b.known_count};
    dynem_sh_projector_desc pd = {.width = em.width, .height = em.height, .bands = BANDS, .level = 1};
    dynem_sh_projector* pr;
    assert_int_equal(dynem_sh_projector_create(&pd, &pr), DYNEM_OK);
    assert_int_equal(dynem_sh_projector_project(pr, &v, coeffs), DYNEM_OK);
    dynem_sh_projector_destroy(pr);
    if (keep) *keep = b;
    else free(b.colour), free(b.depth), free(b.known);
}

/* set_object_position: a temporary translation lights from a translated copy (made at
 * once and after every accepted frame with a tiny period), the EM keeps its origin and
 * its frames; ending it gives the EM's own lighting back; a permanent one replaces the EM
 * with its translation. Worker and synchronous sessions publish the same bytes. */
static void test_object_position(void** state)
{
    (void)state;
    dynem_session_lighting last[2];
    for (int mode = 0; mode < 2; ++mode) {
        dynem_session_desc d = session_desc(mode == 0, FRAMES);
        d.translate_period = 1e-9; /* every accepted frame */
        dynem_session* s = NULL;
        assert_int_equal(dynem_session_create(context, &d, &s), DYNEM_OK);
        const float* o = d.acquirer.origin;
        float p[3] = {o[0] + 0.1f, o[1], o[2] - 0.05f};
        float want[BANDS * BANDS][3];
        for (int i = 0; i < 10; ++i) push_frame(s, i);
        assert_int_equal(dynem_session_set_object_position(s, p, DYNEM_MOVE_TEMPORARY), DYNEM_OK);
        assert_int_equal(dynem_session_flush(s), DYNEM_OK);
        dynem_session_lighting l = lighting_of(s);
        assert_int_equal(l.translated, 1);
        assert_memory_equal(l.lighting_origin, p, sizeof p);
        assert_memory_equal(l.em_origin, o, sizeof l.em_origin);
        assert_true(checksum_ok(&l));
        translated_projection(dynem_session_acquirer(s), p, want, NULL);
        assert_true(max_rel_diff((const float(*)[3])l.sh, (const float(*)[3])want, BANDS * BANDS) < 1e-6);
        float here[BANDS * BANDS][3]; /* and it is not the EM's own lighting */
        full_projection((dynem_acquirer*)dynem_session_acquirer(s), here);
        assert_true(max_rel_diff((const float(*)[3])l.sh, (const float(*)[3])here, BANDS * BANDS) > 1e-3);
        for (int i = 10; i < 16; ++i) push_frame(s, i); /* the EM goes on at its origin */
        assert_int_equal(dynem_session_flush(s), DYNEM_OK);
        l = lighting_of(s);
        dynem_em_view em;
        assert_int_equal(dynem_acquirer_em(dynem_session_acquirer(s), &em), DYNEM_OK);
        assert_memory_equal(em.origin, o, sizeof em.origin);
        translated_projection(dynem_session_acquirer(s), p, want, NULL);
        assert_int_equal(l.translated, 1);
        assert_true(max_rel_diff((const float(*)[3])l.sh, (const float(*)[3])want, BANDS * BANDS) < 1e-6);
        assert_int_equal(dynem_session_set_object_position(s, NULL, DYNEM_MOVE_TEMPORARY), DYNEM_OK);
        assert_int_equal(dynem_session_flush(s), DYNEM_OK);
        l = lighting_of(s);
        full_projection((dynem_acquirer*)dynem_session_acquirer(s), want);
        assert_int_equal(l.translated, 0);
        assert_memory_equal(l.lighting_origin, o, sizeof l.lighting_origin);
        assert_true(max_rel_diff((const float(*)[3])l.sh, (const float(*)[3])want, BANDS * BANDS) < 1e-5);
        /* permanent: the EM becomes its translation; acquisition goes on from p */
        dynem_em_buffers b;
        translated_projection(dynem_session_acquirer(s), p, want, &b);
        assert_int_equal(dynem_session_set_object_position(s, p, DYNEM_MOVE_PERMANENT), DYNEM_OK);
        assert_int_equal(dynem_session_flush(s), DYNEM_OK);
        assert_int_equal(dynem_acquirer_em(dynem_session_acquirer(s), &em), DYNEM_OK);
        assert_memory_equal(em.origin, p, sizeof p);
        assert_int_equal(em.known_count, b.known_count);
        assert_memory_equal(em.known, b.known, (size_t)EMW * EMH);
        assert_memory_equal(em.colour, b.colour, sizeof(float) * 3 * EMW * EMH);
        free(b.colour), free(b.depth), free(b.known);
        l = lighting_of(s);
        assert_int_equal(l.translated, 0);
        assert_memory_equal(l.lighting_origin, p, sizeof p);
        assert_true(max_rel_diff((const float(*)[3])l.sh, (const float(*)[3])want, BANDS * BANDS) < 1e-5);
        for (int i = 16; i < 22; ++i) push_frame(s, i);
        assert_int_equal(dynem_session_flush(s), DYNEM_OK);
        last[mode] = lighting_of(s);
        dynem_session_stats st = stats_of(s);
        assert_int_equal(st.failed, 0);
        dynem_session_destroy(s);
    }
    assert_memory_equal(last[0].sh, last[1].sh, sizeof last[0].sh);
    assert_int_equal(last[0].frame_index, last[1].frame_index);
    /* bad input: nothing queued, nothing changed */
    dynem_session* s = session_new(NULL, 1, 0);
    float nan3[3] = {0, NAN, 0}, ok3[3] = {0, 0, 0};
    assert_int_equal(dynem_session_set_object_position(s, nan3, DYNEM_MOVE_TEMPORARY), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_session_set_object_position(s, ok3, (dynem_object_move)7), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_session_set_object_position(NULL, ok3, DYNEM_MOVE_TEMPORARY), DYNEM_ERROR_INVALID_ARGUMENT);
    dynem_session_lighting l = {.struct_size = sizeof l};
    assert_int_equal(dynem_session_lighting_get(s, &l), DYNEM_ERROR_NO_DATA);
    dynem_session_destroy(s);
    dynem_session_desc bd = session_desc(1, 0);
    bd.translate_period = -1;
    assert_int_equal(dynem_session_create(context, &bd, &s), DYNEM_ERROR_INVALID_ARGUMENT);
    bd.translate_period = 0, bd.translate_operator = (dynem_translate_operator)5;
    assert_int_equal(dynem_session_create(context, &bd, &s), DYNEM_ERROR_INVALID_ARGUMENT);
}

/* The snapshot says how much of the sphere was seen and which policy lit the rest; on a
 * partial scan a policy that lights the unseen part raises the band-0 energy above ZERO's. */
static void test_snapshot_coverage_and_unseen(void** state)
{
    (void)state;
    static const dynem_sh_unseen pols[] = {DYNEM_SH_UNSEEN_ZERO, DYNEM_SH_UNSEEN_LATITUDE, DYNEM_SH_UNSEEN_DEFAULT};
    dynem_session_lighting l[3];
    for (int k = 0; k < 3; ++k) {
        dynem_session_desc d = session_desc(1, 0);
        d.unseen = pols[k];
        dynem_session* s = NULL;
        assert_int_equal(dynem_session_create(context, &d, &s), DYNEM_OK);
        for (int i = 0; i < 6; ++i) push_frame(s, i);
        assert_int_equal(dynem_session_flush(s), DYNEM_OK);
        l[k] = lighting_of(s);
        dynem_session_destroy(s);
        print_message("unseen %s: coverage %.3f, c00 %.4g\n", dynem_sh_unseen_name(l[k].unseen), l[k].coverage,
                      l[k].sh[0][0]);
        assert_true(l[k].coverage > 0.02 && l[k].coverage < 0.9); /* a partial scan */
        assert_true(fabs(l[k].coverage - l[k].covered_solid_angle / (4 * M_PI)) < 1e-12);
        assert_true(l[k].coverage == l[0].coverage);
    }
    assert_int_equal(l[0].unseen, DYNEM_SH_UNSEEN_ZERO);
    assert_int_equal(l[1].unseen, DYNEM_SH_UNSEEN_LATITUDE);
    assert_true(l[2].unseen != DYNEM_SH_UNSEEN_DEFAULT && dynem_sh_unseen_name(l[2].unseen)); /* resolved */
    for (int ch = 0; ch < 3; ++ch) assert_true(l[1].sh[0][ch] > 1.2 * l[0].sh[0][ch]);
    dynem_session_desc bd = session_desc(1, 0);
    bd.unseen = (dynem_sh_unseen)5;
    dynem_session* s = NULL;
    assert_int_equal(dynem_session_create(context, &bd, &s), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "unseen"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_snapshot_coverage_and_unseen),
        cmocka_unit_test(test_sync_and_worker_identical),
        cmocka_unit_test(test_matches_full_projection_sync),
        cmocka_unit_test(test_matches_full_projection_worker),
        cmocka_unit_test(test_rejected_frame_keeps_lighting),
        cmocka_unit_test(test_full_queue_drops_oldest_depth),
        cmocka_unit_test(test_four_threads),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_set_origin_between_pushes),
        cmocka_unit_test(test_object_position),
    };
    return cmocka_run_group_tests(tests, group_setup, group_teardown);
}
