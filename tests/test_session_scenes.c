/* test_session_scenes.c — worker and synchronous sessions (dynem/session.h) publish
 * identical snapshots for real Kinect frames: the 7-Scenes frames in ../shared/data/rgbd
 * (skipped, exit 77, when absent). Per frame (worker flushed after each push) and after a
 * burst pushed without waiting (the worker's queue holding many frames at once).
 *
 * The frames come from the tests' own 7-Scenes reader (tests/support/scenes.h): depth
 * PNG (16-bit mm) subsampled 2× to a 320×240 point cloud, colour PNG as an RGBA8 frame,
 * pose text (row-major 4×4 camera → world). Both modes only have to agree with each other. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dynem/session.h"
#include "scenes.h"

enum { FRAMES = 12, FIRST = 150, DW = 320, DH = 240, BANDS = 4 };

typedef struct scene_frame {
    dynem__scenes_frame raw;
    float* points;              /* DW·DH·4, point_count used */
    uint32_t point_count;
} scene_frame;

static char dir[4096];
static float K[4]; /* fx, fy, cx, cy of the 640×480 images */
static scene_frame frames[FRAMES];

/* ---------------------------------------------------------------- loader */

static int load_frame(int id, scene_frame* f)
{
    if (dynem__scenes_load(dir, id, &f->raw)) return -1;
    if (f->raw.width != 2 * DW || f->raw.height != 2 * DH || !(f->points = malloc(sizeof(float) * 4 * DW * DH)))
        return -1;
    dynem__scenes_points(&f->raw, K, 2, f->points, &f->point_count);
    return 0;
}

static void frame_descs(const scene_frame* f, dynem_colour_frame* c, dynem_depth_frame* d)
{
    *c = (dynem_colour_frame){.struct_size = sizeof *c, .format = DYNEM_PIXEL_RGBA8, .planes = {f->raw.rgba},
                              .timestamp = f->raw.timestamp};
    c->camera = (dynem_camera){.width = f->raw.colour_width, .height = f->raw.colour_height,
                               .intrinsics = {.fx = K[0], .fy = K[1], .cx = K[2], .cy = K[3]}};
    memcpy(c->camera.pose, f->raw.pose, sizeof f->raw.pose);
    *d = (dynem_depth_frame){.struct_size = sizeof *d, .points = f->points, .point_count = f->point_count,
                             .timestamp = f->raw.timestamp};
    d->camera = (dynem_camera){.width = DW, .height = DH,
                               .intrinsics = {.fx = K[0] / 2, .fy = K[1] / 2, .cx = K[2] / 2, .cy = K[3] / 2}};
    memcpy(d->camera.pose, f->raw.pose, sizeof f->raw.pose);
}

static int group_setup(void** state)
{
    (void)state;
    if (dynem__scenes_intrinsics(dir, K)) return -1;
    for (int i = 0; i < FRAMES; ++i)
        if (load_frame(FIRST + i, &frames[i])) {
            fprintf(stderr, "cannot load 7-Scenes frame %d from %s\n", FIRST + i, dir);
            return -1;
        }
    return 0;
}

static int group_teardown(void** state)
{
    (void)state;
    for (int i = 0; i < FRAMES; ++i) free(frames[i].points), dynem__scenes_free(&frames[i].raw);
    return 0;
}

/* ---------------------------------------------------------------- sessions */

static dynem_session* session_new(dynem_context* ctx, int synchronous)
{
    dynem_session_desc d = {.struct_size = sizeof d, .bands = BANDS, .band_tolerance = 0.02,
                            .window = DYNEM_SH_WINDOW_AUTO, .synchronous = synchronous, .queue_depth = FRAMES};
    d.acquirer = (dynem_acquirer_desc){.struct_size = sizeof d.acquirer, .depth_width = DW, .depth_height = DH,
                                       .em_width = 512, .em_height = 256};
    for (int r = 0; r < 3; ++r) /* 1 m in front of the first camera, as `dynem replay` */
        d.acquirer.origin[r] = frames[0].raw.pose[12 + r] + frames[0].raw.pose[8 + r];
    dynem_session* s = NULL;
    assert_int_equal(dynem_session_create(ctx, &d, &s), DYNEM_OK);
    return s;
}

static void push(dynem_session* s, int i)
{
    dynem_colour_frame c;
    dynem_depth_frame d;
    frame_descs(&frames[i], &c, &d);
    assert_int_equal(dynem_session_push_colour(s, &c), DYNEM_OK);
    assert_int_equal(dynem_session_push_depth(s, &d), DYNEM_OK);
}

/* Everything a snapshot says but its timings (and the checksum over them), field by
 * field into a zeroed struct, so that padding never differs. */
static dynem_session_lighting canonical(const dynem_session_lighting* l)
{
    dynem_session_lighting c;
    memset(&c, 0, sizeof c);
    c.version = l->version, c.frame_index = l->frame_index, c.timestamp = l->timestamp;
    c.bands = l->bands, c.shade_bands = l->shade_bands;
    memcpy(c.sh, l->sh, sizeof c.sh);
    c.correction = l->correction;
    c.covered_solid_angle = l->covered_solid_angle;
    c.engine = l->engine; /* all floats and one int: no padding */
    const dynem_frame_stats* s = &l->stats;
    dynem_frame_stats* t = &c.stats;
    t->index = s->index, t->timestamp = s->timestamp, t->colour_timestamp = s->colour_timestamp;
    t->points = s->points, t->placed = s->placed, t->reliable = s->reliable, t->filled = s->filled;
    t->pairs = s->pairs, t->mse = s->mse, t->accepted = s->accepted, t->outcome = s->outcome;
    t->em_pixels_changed = s->em_pixels_changed, t->correction = s->correction;
    return c;
}

/* The snapshot after frame i, or a zeroed one while there is none (NO_DATA). */
static dynem_session_lighting snapshot(dynem_session* s)
{
    dynem_session_lighting l = {.struct_size = sizeof l};
    dynem_status st = dynem_session_lighting_get(s, &l);
    assert_true(st == DYNEM_OK || st == DYNEM_ERROR_NO_DATA);
    if (st != DYNEM_OK) memset(&l, 0, sizeof l);
    return canonical(&l);
}

static void expect_same(const dynem_session_lighting* a, const dynem_session_lighting* b, int frame)
{
    if (memcmp(a, b, sizeof *a)) print_error("snapshots differ after 7-Scenes frame %d\n", FIRST + frame);
    assert_memory_equal(a, b, sizeof *a);
}

static void test_worker_and_sync_identical(void** state)
{
    (void)state;
    dynem_context* ctx;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    static dynem_session_lighting want[FRAMES];
    dynem_session* sync = session_new(ctx, 1);
    dynem_session* worker = session_new(ctx, 0);
    int accepted = 0;
    for (int i = 0; i < FRAMES; ++i) {
        push(sync, i);
        push(worker, i);
        assert_int_equal(dynem_session_flush(worker), DYNEM_OK);
        want[i] = snapshot(sync);
        dynem_session_lighting got = snapshot(worker);
        expect_same(&want[i], &got, i);
        accepted += want[i].stats.accepted;
    }
    dynem_session_destroy(worker);
    dynem_session_destroy(sync);
    print_message("%d of %d 7-Scenes frames accepted\n", accepted, FRAMES);
    assert_true(accepted >= FRAMES / 2); /* lighting to compare, not only rejections */
    assert_true(want[FRAMES - 1].sh[0][0] > 0);

    /* a burst: every frame queued before the worker catches up, then one flush */
    worker = session_new(ctx, 0);
    for (int i = 0; i < FRAMES; ++i) push(worker, i);
    assert_int_equal(dynem_session_flush(worker), DYNEM_OK);
    dynem_session_stats st = {.struct_size = sizeof st};
    assert_int_equal(dynem_session_stats_get(worker, &st), DYNEM_OK);
    assert_int_equal(st.depth_dropped, 0);
    assert_int_equal(st.colour_dropped, 0);
    dynem_session_lighting got = snapshot(worker);
    expect_same(&want[FRAMES - 1], &got, FRAMES - 1);
    dynem_session_destroy(worker);
    dynem_context_destroy(ctx);
}

int main(void)
{
    if (dynem__scenes_dir(DYNEM_DATA_DIR, dir, sizeof dir)) return 77;
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_worker_and_sync_identical),
    };
    return cmocka_run_group_tests(tests, group_setup, group_teardown);
}
