/* test_api_misuse.c — every public entry point misused (issue 19, item 4): NULL for each
 * pointer, wrong struct sizes, calls out of order, absurd values (1e30 / NaN coordinates,
 * 0×0, 65535×65535 and overflowing frame sizes, negative strides, huge counts). Each must
 * return a failure status (not crash), leave a message in dynem_last_error() (and, for
 * objects made from a context, in its log), and leave the object usable: the same valid
 * calls afterwards give bit-identical results to a fresh object's.
 *
 * test_every_public_function_has_a_case reads the public headers (include/dynem/) and fails when a function
 * declared there has no entry in `covered` below (or an entry names a removed one). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "dynem/acquire.h"
#include "dynem/asset.h"
#include "dynem/bake.h"
#include "dynem/engine.h"
#include "dynem/image.h"
#include "dynem/render.h"
#include "dynem/scene.h"
#include "dynem/session.h"
#include "dynem/sh.h"
#include "dynem/translate.h"
#include "dynem/unity.h"
#include "internal.h"
#include "synth.h"

/* The functions this file misuses, one name each (checked against the headers). */
static const char* const covered[] = {
    /* dynem.h */
    "dynem_version", "dynem_version_string", "dynem_status_string", "dynem_last_error", "dynem_context_create",
    "dynem_context_destroy", "dynem_log",
    /* acquire.h */
    "dynem_acquire_stage_name", "dynem_frame_outcome_string", "dynem_acquirer_create", "dynem_acquirer_destroy",
    "dynem_acquirer_submit_colour", "dynem_acquirer_submit_depth", "dynem_acquirer_submit_depth_image",
    "dynem_acquirer_changed_texels", "dynem_acquirer_set_origin", "dynem_acquirer_set_em", "dynem_acquirer_reset",
    "dynem_acquirer_em", "dynem_acquirer_correction", "dynem_colour_correction_from_matrix",
    "dynem_acquirer_last_stats", "dynem_colour_frame_to_rgba8", "dynem_em_write_exr", "dynem_em_read_exr",
    "dynem_em_free", "dynem_acquirer_save", "dynem_acquirer_load",
    /* session.h */
    "dynem_session_create", "dynem_session_destroy", "dynem_session_push_colour", "dynem_session_push_depth",
    "dynem_session_push_depth_image", "dynem_session_set_origin", "dynem_session_reset",
    "dynem_session_set_object_position", "dynem_session_save", "dynem_session_load", "dynem_session_state_up",
    "dynem_session_flush", "dynem_session_lighting_get", "dynem_session_stats_get", "dynem_session_stage_name",
    "dynem_session_lighting_world_sh", "dynem_session_draw", "dynem_session_acquirer",
    /* translate.h */
    "dynem_em_translate", "dynem_em_compare",
    /* sh.h */
    "dynem_sh_eval_basis", "dynem_sh_eval_basis_d", "dynem_sh_eval", "dynem_sh_unseen_name", "dynem_sh_unseen_parse",
    "dynem_sh_projector_create", "dynem_sh_projector_destroy", "dynem_sh_projector_project",
    "dynem_sh_projector_update", "dynem_sh_projector_stats", "dynem_sh_project_reference", "dynem_sh_cosine_lobe",
    "dynem_sh_to_irradiance", "dynem_sh_irradiance", "dynem_sh_irradiance_batch", "dynem_sh_window",
    "dynem_sh_window_lanczos", "dynem_sh_min_irradiance", "dynem_sh_rotate", "dynem_sh_rotation_blocks",
    "dynem_sh_bands_for_tolerance", "dynem_sh_to_unity_l2", "dynem_sh_dominant_light",
    /* engine.h, scene.h, image.h */
    "dynem_engine_lighting_from_sh", "dynem_pose_from_opengl_camera", "dynem_pose_from_unity_camera",
    "dynem_estimate_up", "dynem_estimate_up_points", "dynem_up_rotation", "dynem_image_sniff", "dynem_image_load",
    "dynem_image_decode", "dynem_image_free",
    /* asset.h, bake.h */
    "dynem_asset_load", "dynem_asset_load_memory", "dynem_asset_from_arrays", "dynem_asset_free", "dynem_bake",
    "dynem_bake_result_free", "dynem_bake_free_transfer", "dynem_bake_write_glb", "dynem_bake_write_glb_ex",
    /* render.h (without a GL context: the checks before any GL call) */
    "dynem_renderer_create", "dynem_renderer_destroy", "dynem_renderer_gl_info", "dynem_render_mesh_create",
    "dynem_render_mesh_destroy", "dynem_render_mesh_bands", "dynem_render_plane_create", "dynem_render_plane_destroy",
    "dynem_render_projection", "dynem_render_asset_load", "dynem_render_asset_from_meshes",
    "dynem_render_asset_get_info", "dynem_render_asset_draw", "dynem_render_asset_destroy", "dynem_render_frame",
    /* unity.h */
    "UnityPluginLoad", "UnityPluginUnload", "dynem_unity_render_event_func", "dynem_unity_render_event_and_data_func",
    "dynem_unity_event_id", "dynem_unity_set_session", "dynem_unity_set_asset_path", "dynem_unity_set_draw",
    "dynem_unity_set_logger",
};

/* ---------------------------------------------------------------- the checks */

static int log_errors; /* ERROR messages the shared context's logger received */
static char log_last[1024];
static void count_log(dynem_log_level level, const char* message, void* user)
{
    (void)user;
    if (level == DYNEM_LOG_ERROR) log_errors++, snprintf(log_last, sizeof log_last, "%s", message);
}
static dynem_context* ctx;

/* Empties dynem_last_error() so each check sees the message of its own call. */
static void clear_error(void) { dynem__fail(NULL, DYNEM_OK, "%s", ""); }

/* Each broken expectation is reported and counted, and the test goes on, so one run lists
 * them all; a test with any fails in its teardown. */
static int broken;
#define BROKEN(...) (print_error(__VA_ARGS__), print_error("\n"), broken++)
static void check_failed(dynem_status st, dynem_status want, int logs_before, int logged, const char* call,
                         int line)
{
    if (st == DYNEM_OK) {
        BROKEN("line %d: %s returned DYNEM_OK", line, call);
        return;
    }
    if (want != DYNEM_OK && st != want)
        BROKEN("line %d: %s returned %s, expected %s (%s)", line, call, dynem_status_string(st),
               dynem_status_string(want), dynem_last_error());
    if ((unsigned)st >= DYNEM_STATUS_COUNT) BROKEN("line %d: %s returned status %d", line, call, (int)st);
    if (!dynem_last_error()[0]) BROKEN("line %d: %s failed without a message", line, call);
    if (logged && log_errors == logs_before)
        BROKEN("line %d: %s failed without logging through the context (%s)", line, call, dynem_last_error());
}
static int reset_broken(void** state)
{
    (void)state;
    broken = 0;
    return 0;
}
static int fail_if_broken(void** state)
{
    (void)state;
    if (broken) print_error("%d broken expectation(s)\n", broken);
    return broken ? -1 : 0;
}
/* want = DYNEM_OK: any failure status. */
#define MISUSE(want, call)                                                                                     \
    do {                                                                                                       \
        clear_error();                                                                                         \
        int before_ = log_errors;                                                                              \
        check_failed((call), (want), before_, 0, #call, __LINE__);                                             \
    } while (0)
/* The same, and the message must also have reached the shared context's logger. */
#define MISUSE_LOGGED(want, call)                                                                              \
    do {                                                                                                       \
        clear_error();                                                                                         \
        int before_ = log_errors;                                                                              \
        check_failed((call), (want), before_, 1, #call, __LINE__);                                             \
    } while (0)
#define OK(call)                                                                                               \
    do {                                                                                                       \
        dynem_status st_ = (call);                                                                             \
        if (st_ != DYNEM_OK) fail_msg("line %d: %s: %s", __LINE__, #call, dynem_last_error());                \
    } while (0)

static const float identity_pose[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
static const float nan_xyz[3] = {NAN, 0, 0}, huge_xyz[3] = {1e30f, 0, 0}, inf_xyz[3] = {0, INFINITY, 0};

/* ---------------------------------------------------------------- fixtures */

enum { DW = 32, DH = 24, CW = 64, CH = 48, EW = 128, EH = 64, FRAMES = 6 };
static dynem__synth* synth;
static dynem__synth_frame frames[FRAMES];

static int setup(void** state)
{
    (void)state;
    dynem_context_desc cd = {.logger = {count_log, NULL, DYNEM_LOG_DEBUG}};
    if (dynem_context_create(&cd, &ctx) != DYNEM_OK) return -1;
    dynem__synth_desc sd = {.seed = 5, .frames = 120, .depth_width = DW, .depth_height = DH, .colour_width = CW,
                            .colour_height = CH};
    if (!(synth = dynem__synth_create(&sd))) return -1;
    for (int i = 0; i < FRAMES; ++i) {
        if (!dynem__synth_frame_alloc(synth, &frames[i])) return -1;
        dynem__synth_render(synth, i * 7, &frames[i]);
    }
    return 0;
}

static int teardown(void** state)
{
    (void)state;
    for (int i = 0; i < FRAMES; ++i) dynem__synth_frame_free(&frames[i]);
    dynem__synth_destroy(synth);
    dynem_context_destroy(ctx);
    return 0;
}

static void frame_descs(int i, dynem_colour_frame* c, dynem_depth_frame* d)
{
    dynem__synth_colour_desc(synth, &frames[i], c);
    dynem__synth_depth_desc(&frames[i], d);
}

static dynem_acquirer_desc small_acquirer(void)
{
    dynem_acquirer_desc d = {.depth_width = DW, .depth_height = DH, .em_width = EW, .em_height = EH};
    dynem__synth_origin(synth, d.origin);
    return d;
}

static dynem_acquirer* new_acquirer(void)
{
    dynem_acquirer_desc d = small_acquirer();
    dynem_acquirer* a = NULL;
    OK(dynem_acquirer_create(ctx, &d, &a));
    return a;
}

/* The valid frames, colour then depth; the EM, correction and stats must match another
 * acquirer's bit for bit (fed the same way). */
static void feed_valid(dynem_acquirer* a)
{
    for (int i = 0; i < FRAMES; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame d;
        frame_descs(i, &c, &d);
        OK(dynem_acquirer_submit_colour(a, &c));
        OK(dynem_acquirer_submit_depth(a, &d));
    }
}

static void assert_same_acquirer(const dynem_acquirer* a, const dynem_acquirer* b)
{
    dynem_em_view va, vb;
    OK(dynem_acquirer_em(a, &va));
    OK(dynem_acquirer_em(b, &vb));
    assert_int_equal(va.width, vb.width);
    assert_int_equal(va.height, vb.height);
    assert_int_equal(va.known_count, vb.known_count);
    assert_true(va.known_count > 0); /* the comparison means something */
    const size_t n = (size_t)va.width * va.height;
    assert_memory_equal(va.colour, vb.colour, n * 3 * sizeof(float));
    assert_memory_equal(va.depth, vb.depth, n * sizeof(float));
    assert_memory_equal(va.known, vb.known, n);
    assert_memory_equal(va.origin, vb.origin, sizeof va.origin);
    dynem_colour_correction ca, cb;
    OK(dynem_acquirer_correction(a, &ca));
    OK(dynem_acquirer_correction(b, &cb));
    assert_memory_equal(&ca, &cb, sizeof ca);
    dynem_frame_stats sa = {.struct_size = sizeof sa}, sb = {.struct_size = sizeof sb};
    OK(dynem_acquirer_last_stats(a, &sa));
    OK(dynem_acquirer_last_stats(b, &sb));
    assert_int_equal(sa.index, sb.index);
    assert_int_equal(sa.em_pixels_changed, sb.em_pixels_changed);
}

/* ---------------------------------------------------------------- the headers' list */

static int is_covered(const char* name)
{
    for (size_t i = 0; i < sizeof covered / sizeof covered[0]; ++i)
        if (!strcmp(covered[i], name)) return 1;
    return 0;
}

/* Appends the names of DYNEM_API functions declared in one header. */
static void scan_header(const char* path, char names[][64], int* count, int cap)
{
    FILE* f = fopen(path, "r");
    assert_non_null(f);
    char line[1024];
    while (fgets(line, sizeof line, f)) {
        const char* p = strstr(line, "DYNEM_API ");
        if (!p || strstr(line, "#")) continue; /* the macro's own definition */
        const char* paren = strchr(p, '(');
        if (!paren) continue;
        const char* end = paren;
        while (end > p && end[-1] == ' ') --end;
        const char* start = end;
        while (start > p && (start[-1] == '_' || (start[-1] >= 'a' && start[-1] <= 'z') ||
                             (start[-1] >= 'A' && start[-1] <= 'Z') || (start[-1] >= '0' && start[-1] <= '9')))
            --start;
        assert_true(*count < cap && end - start < 64);
        memcpy(names[*count], start, (size_t)(end - start));
        names[(*count)++][end - start] = 0;
    }
    fclose(f);
}

static void test_every_public_function_has_a_case(void** state)
{
    (void)state;
    static char names[512][64];
    int count = 0;
    const char* dir = DYNEM_SOURCE_DIR "/include/dynem";
    DIR* d = opendir(dir);
    assert_non_null(d);
    struct dirent* e;
    while ((e = readdir(d))) {
        size_t n = strlen(e->d_name);
        if (n < 3 || strcmp(e->d_name + n - 2, ".h")) continue;
        char path[1024];
        snprintf(path, sizeof path, "%s/%s", dir, e->d_name);
        scan_header(path, names, &count, 512);
    }
    closedir(d);
    assert_true(count >= 100); /* the scan found the API, not nothing */
    int missing = 0;
    for (int i = 0; i < count; ++i) {
        if (!is_covered(names[i])) print_error("no misuse case for %s\n", names[i]), missing++;
        /* plugin/dynem.map exports dynem_* and the two Unity entry points only */
        if (strncmp(names[i], "dynem_", 6) && strcmp(names[i], "UnityPluginLoad") &&
            strcmp(names[i], "UnityPluginUnload"))
            print_error("%s is declared DYNEM_API but plugin/dynem.map does not export it\n", names[i]), missing++;
    }
    for (size_t i = 0; i < sizeof covered / sizeof covered[0]; ++i) {
        int found = 0;
        for (int k = 0; k < count; ++k) found |= !strcmp(names[k], covered[i]);
        if (!found) print_error("covered[] names %s, which no header declares\n", covered[i]), missing++;
    }
    assert_int_equal(missing, 0);
}

/* ---------------------------------------------------------------- dynem.h */

static void test_core(void** state)
{
    (void)state;
    assert_int_equal(dynem_version(), DYNEM_VERSION);
    assert_non_null(dynem_version_string());
    assert_string_equal(dynem_status_string((dynem_status)-1), "unknown status");
    assert_string_equal(dynem_status_string(DYNEM_STATUS_COUNT), "unknown status");
    assert_string_equal(dynem_status_string((dynem_status)0x7fffffff), "unknown status");
    dynem_context* c = (dynem_context*)0x1;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_context_create(NULL, NULL));
    dynem_context_desc big = {.struct_size = sizeof big + 4};
    MISUSE(DYNEM_ERROR_UNSUPPORTED, dynem_context_create(&big, &c));
    assert_null(c);
    dynem_context_desc tiny = {.struct_size = 2};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_context_create(&tiny, &c));
    dynem_context_desc level = {.logger = {count_log, NULL, (dynem_log_level)99}};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_context_create(&level, &c));
    assert_null(c);
    dynem_context_destroy(NULL);
    dynem_log(NULL, DYNEM_LOG_ERROR, "dropped");
    dynem_log(ctx, DYNEM_LOG_ERROR, NULL);
    int before = log_errors;
    dynem_log(ctx, (dynem_log_level)-5, "below DEBUG: dropped");
    dynem_log(ctx, (dynem_log_level)1000, "above ERROR");
    assert_true(log_errors <= before + 1);
    /* last_error survives a successful call and is per thread: not checked here (test_core) */
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_context_create(NULL, NULL));
    assert_string_not_equal(dynem_last_error(), "");
}

/* ---------------------------------------------------------------- acquire.h */

static void test_acquirer_create(void** state)
{
    (void)state;
    dynem_acquirer* a = (dynem_acquirer*)0x1;
    dynem_acquirer_desc d = small_acquirer();
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_create(ctx, &d, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_create(NULL, &d, &a));
    assert_null(a);
    dynem_acquirer_desc cases[12];
    int n = 0;
    cases[n] = d, cases[n++].struct_size = sizeof d + 8;
    cases[n] = d, cases[n++].em_width = 65535, cases[n - 1].em_height = 65535;
    cases[n] = d, cases[n++].em_width = 32768, cases[n - 1].em_height = 16384; /* 2^29 texels */
    cases[n] = d, cases[n++].em_width = -4;
    cases[n] = d, cases[n++].depth_width = 65535, cases[n - 1].depth_height = 65535;
    cases[n] = d, cases[n++].depth_width = -1;
    cases[n] = d, cases[n++].origin[0] = NAN;
    cases[n] = d, cases[n++].origin[1] = INFINITY;
    cases[n] = d, cases[n++].origin[2] = 1e30f;
    cases[n] = d, cases[n++].confidence_threshold = NAN;
    cases[n] = d, cases[n++].colour_buffer = 1 << 30;
    cases[n] = d, cases[n++].colour_model = (dynem_colour_model)77;
    for (int i = 0; i < n; ++i) {
        a = (dynem_acquirer*)0x1;
        MISUSE_LOGGED(DYNEM_OK, dynem_acquirer_create(ctx, &cases[i], &a));
        if (a) BROKEN("acquirer case %d was accepted", i), dynem_acquirer_destroy(a);
    }
    dynem_acquirer_destroy(NULL);
}

static void misuse_colour(dynem_acquirer* a)
{
    dynem_colour_frame good, c;
    dynem_depth_frame d;
    frame_descs(0, &good, &d);
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(NULL, &good));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, NULL));
    c = good, c.struct_size = sizeof c + 1;
    MISUSE_LOGGED(DYNEM_OK, dynem_acquirer_submit_colour(a, &c));
    c = good, c.struct_size = 1;
    MISUSE_LOGGED(DYNEM_OK, dynem_acquirer_submit_colour(a, &c));
    c = good, c.format = (dynem_pixel_format)0;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.camera.width = c.camera.height = 0;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.camera.width = c.camera.height = 65535;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.camera.width = 65536, c.camera.height = 65536; /* w·h overflows 32 bits */
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.camera.width = -CW;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.camera.width = CW + 1; /* NV21: odd */
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.strides[0] = -CW;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.strides[1] = -1;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.planes[0] = NULL;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.planes[1] = NULL;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.format = DYNEM_PIXEL_YUV420, c.chroma_pixel_stride = 3, c.planes[2] = c.planes[1];
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.format = DYNEM_PIXEL_YUV420, c.planes[2] = NULL;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.camera.pose[12] = NAN;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.camera.pose[0] = 1e30f;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.camera.intrinsics.fx = NAN;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.camera.intrinsics.distortion_count = 1 << 30;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    c = good, c.timestamp = NAN;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_colour(a, &c));
    uint8_t rgba[4];
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_colour_frame_to_rgba8(NULL, rgba));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_colour_frame_to_rgba8(&good, NULL));
    c = good, c.camera.width = c.camera.height = 65535;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_colour_frame_to_rgba8(&c, rgba));
}

static void misuse_depth(dynem_acquirer* a)
{
    dynem_colour_frame c;
    dynem_depth_frame good, d;
    frame_descs(0, &c, &good);
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth(NULL, &good));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth(a, NULL));
    d = good, d.struct_size = sizeof d * 2;
    MISUSE_LOGGED(DYNEM_OK, dynem_acquirer_submit_depth(a, &d));
    d = good, d.points = NULL;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth(a, &d));
    d = good, d.point_count = UINT32_MAX; /* refused before a point is read */
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth(a, &d));
    d = good, d.camera.width = d.camera.height = 65535;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth(a, &d));
    d = good, d.camera.width = -DW, d.camera.height = -DH;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth(a, &d));
    d = good, d.camera.pose[13] = INFINITY;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth(a, &d));
    d = good, d.camera.pose[3] = 0.5f; /* bottom row not (0 0 0 1) */
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth(a, &d));
    d = good, d.timestamp = -INFINITY;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth(a, &d));
    d = good, d.camera.pose[12] = 1e30f;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth(a, &d));
    /* per-point values: a copy of the cloud with one bad coordinate each */
    float* pts = malloc((size_t)good.point_count * 4 * sizeof(float));
    assert_non_null(pts);
    const float bad_values[] = {NAN, INFINITY, -INFINITY};
    for (size_t k = 0; k < sizeof bad_values / sizeof bad_values[0]; ++k) {
        memcpy(pts, good.points, (size_t)good.point_count * 4 * sizeof(float));
        pts[4 * (good.point_count / 2) + k] = bad_values[k];
        d = good, d.points = pts;
        MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth(a, &d));
    }
    memcpy(pts, good.points, (size_t)good.point_count * 4 * sizeof(float));
    pts[4 * 3 + 3] = 2.0f; /* confidence outside [0, 1] */
    d = good, d.points = pts;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth(a, &d));
    free(pts);
}

static void misuse_depth_image(dynem_acquirer* a)
{
    uint16_t depth[DW * DH];
    for (int i = 0; i < DW * DH; ++i) depth[i] = (uint16_t)(1000 + i % 50);
    dynem_depth_image good = {.format = DYNEM_DEPTH_UINT16, .depth = depth};
    good.camera.width = DW, good.camera.height = DH;
    good.camera.intrinsics = (dynem_intrinsics){.fx = 30, .fy = 30, .cx = DW / 2.0f, .cy = DH / 2.0f};
    memcpy(good.camera.pose, identity_pose, sizeof identity_pose);
    dynem_depth_image im;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth_image(NULL, &good));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth_image(a, NULL));
    im = good, im.struct_size = 0xffffffffu;
    MISUSE_LOGGED(DYNEM_OK, dynem_acquirer_submit_depth_image(a, &im));
    im = good, im.format = (dynem_depth_format)9;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth_image(a, &im));
    im = good, im.camera.width = im.camera.height = 0;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth_image(a, &im));
    im = good, im.camera.width = im.camera.height = 65535;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth_image(a, &im));
    im = good, im.camera.width = DW * 2048, im.camera.height = DH * 2048; /* w·h overflows int */
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth_image(a, &im));
    im = good, im.depth_stride = -2 * DW;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth_image(a, &im));
    im = good, im.depth_stride = 1;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth_image(a, &im));
    im = good, im.depth = NULL;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth_image(a, &im));
    im = good, im.confidence_format = DYNEM_CONFIDENCE_UINT8; /* confidence NULL */
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth_image(a, &im));
    im = good, im.confidence_format = (dynem_confidence_format)42, im.confidence = (const uint8_t*)depth;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth_image(a, &im));
    im = good, im.units_per_metre = NAN;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth_image(a, &im));
    im = good, im.units_per_metre = 1e30f;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth_image(a, &im));
    im = good, im.camera.intrinsics.distortion_count = 5;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth_image(a, &im));
    im = good, im.camera.intrinsics.fx = 0;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_submit_depth_image(a, &im));
}

static void misuse_state(dynem_acquirer* a)
{
    const uint32_t* texels = NULL;
    uint32_t count = 0;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_changed_texels(NULL, &texels, &count));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_changed_texels(a, NULL, &count));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_changed_texels(a, &texels, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_origin(NULL, huge_xyz));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_origin(a, NULL));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_origin(a, nan_xyz));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_origin(a, inf_xyz));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_origin(a, huge_xyz));
    dynem_em_view view;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_em(NULL, &view));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_em(a, NULL));
    dynem_colour_correction cc;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_correction(NULL, &cc));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_correction(a, NULL));
    const float singular[12] = {0}, nan_m[12] = {NAN, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0};
    const float id_m[12] = {1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_colour_correction_from_matrix(NULL, &cc));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_colour_correction_from_matrix(id_m, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_colour_correction_from_matrix(singular, &cc));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_colour_correction_from_matrix(nan_m, &cc));
    dynem_frame_stats st = {.struct_size = sizeof st};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_last_stats(NULL, &st));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_last_stats(a, NULL));
    st.struct_size = sizeof st + 64;
    MISUSE(DYNEM_OK, dynem_acquirer_last_stats(a, &st));
    dynem_acquirer_reset(NULL);
}

/* set_em: wrong size, missing arrays, bad texels; nothing changes. */
static void misuse_set_em(dynem_acquirer* a)
{
    const size_t n = (size_t)EW * EH;
    float* colour = calloc(n * 3, sizeof(float));
    float* depth = calloc(n, sizeof(float));
    uint8_t* known = calloc(n, 1);
    assert_true(colour && depth && known);
    for (size_t i = 0; i < n; ++i) depth[i] = 1, known[i] = 1;
    dynem_em_view good = {.width = EW, .height = EH, .colour = colour, .depth = depth, .known = known,
                          .known_count = (uint32_t)n};
    dynem_em_view v;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_em(NULL, &good));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_em(a, NULL));
    v = good, v.width = 0, v.height = 0;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_em(a, &v));
    v = good, v.width = 65535, v.height = 65535;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_em(a, &v));
    v = good, v.depth = NULL;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_em(a, &v));
    v = good, v.known = NULL;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_em(a, &v));
    v = good, v.origin[0] = NAN;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_em(a, &v));
    v = good, v.origin[0] = 1e30f;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_em(a, &v));
    colour[3 * (n / 2)] = NAN;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_em(a, &good));
    colour[3 * (n / 2)] = 0, depth[n / 3] = -1;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_em(a, &good));
    depth[n / 3] = INFINITY;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_set_em(a, &good));
    free(colour), free(depth), free(known);
}

static void misuse_files(dynem_acquirer* a)
{
    dynem_em_view view;
    OK(dynem_acquirer_em(a, &view));
    const char* missing = "/nonexistent-dir/em.exr";
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_write_exr(ctx, NULL, &view));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_write_exr(ctx, "/tmp/x.exr", NULL));
    MISUSE_LOGGED(DYNEM_ERROR_IO, dynem_em_write_exr(ctx, missing, &view));
    dynem_em_view v = view;
    v.width = v.height = 0;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_write_exr(ctx, "/tmp/x.exr", &v));
    v = view, v.width = v.height = 65535;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_write_exr(ctx, "/tmp/x.exr", &v));
    v = view, v.width = DYNEM_EM_MAX_SIDE, v.height = DYNEM_EM_MAX_TEXELS / DYNEM_EM_MAX_SIDE + 1; /* sides ok, texels not */
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_write_exr(ctx, "/tmp/x.exr", &v));
    v = view, v.colour = NULL;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_write_exr(ctx, "/tmp/x.exr", &v));
    int w = 7, h = 7;
    float* colour = NULL;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_read_exr(ctx, NULL, &w, &h, &colour, NULL, NULL, NULL));
    MISUSE_LOGGED(DYNEM_ERROR_IO, dynem_em_read_exr(ctx, missing, &w, &h, &colour, NULL, NULL, NULL));
    MISUSE_LOGGED(DYNEM_OK, dynem_em_read_exr(ctx, DYNEM_SOURCE_DIR "/CMakeLists.txt", &w, &h, &colour, NULL, NULL,
                                              NULL));
    MISUSE_LOGGED(DYNEM_OK, dynem_em_read_exr(ctx, "/tmp", &w, &h, &colour, NULL, NULL, NULL));
    assert_null(colour);
    dynem_em_free(NULL);
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_save(NULL, "/tmp/x.state"));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_save(a, NULL));
    MISUSE_LOGGED(DYNEM_ERROR_IO, dynem_acquirer_save(a, "/nonexistent-dir/x.state"));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_load(NULL, "/tmp/x.state"));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_acquirer_load(a, NULL));
    MISUSE_LOGGED(DYNEM_ERROR_IO, dynem_acquirer_load(a, missing));
    MISUSE_LOGGED(DYNEM_OK, dynem_acquirer_load(a, DYNEM_SOURCE_DIR "/CMakeLists.txt"));
    MISUSE_LOGGED(DYNEM_OK, dynem_acquirer_load(a, "/tmp"));
    MISUSE_LOGGED(DYNEM_OK, dynem_acquirer_load(a, "/dev/zero"));
    /* a valid EM file of another size than the acquirer's */
    char path[] = "/tmp/dynem-misuse-XXXXXX.exr";
    int fd = mkstemps(path, 4);
    assert_true(fd >= 0);
    close(fd);
    float c3[4 * 2 * 3] = {0}, z[8] = {0};
    uint8_t k[8] = {0};
    dynem_em_view other = {.width = 4, .height = 2, .colour = c3, .depth = z, .known = k};
    OK(dynem_em_write_exr(ctx, path, &other));
    MISUSE_LOGGED(DYNEM_ERROR_FORMAT, dynem_acquirer_load(a, path));
    remove(path);
}

static void test_acquirer_misuse_leaves_it_usable(void** state)
{
    (void)state;
    dynem_acquirer* a = new_acquirer();
    dynem_acquirer* fresh = new_acquirer();
    /* calls out of order on the fresh one: no frame yet */
    dynem_frame_stats st = {.struct_size = sizeof st};
    MISUSE(DYNEM_ERROR_NO_DATA, dynem_acquirer_last_stats(a, &st));
    const uint32_t* texels;
    uint32_t count = 99;
    OK(dynem_acquirer_changed_texels(a, &texels, &count));
    assert_int_equal(count, 0);
    dynem_depth_frame d;
    dynem_colour_frame c;
    frame_descs(0, &c, &d);
    OK(dynem_acquirer_submit_depth(a, &d)); /* depth before any colour: skipped, not an error */
    OK(dynem_acquirer_last_stats(a, &st));
    assert_int_equal(st.outcome, DYNEM_FRAME_NO_COLOUR);
    dynem_acquirer_reset(a);
    misuse_colour(a);
    misuse_depth(a);
    misuse_depth_image(a);
    misuse_state(a);
    misuse_set_em(a);
    misuse_files(a);
    dynem_acquirer_reset(a); /* the NO_COLOUR frame above counted; reset is part of the API */
    feed_valid(a);
    feed_valid(fresh);
    assert_same_acquirer(a, fresh);
    /* and misuse after frames leaves the EM as it was */
    misuse_colour(a);
    misuse_depth(a);
    misuse_depth_image(a);
    misuse_state(a);
    misuse_set_em(a);
    misuse_files(a);
    assert_same_acquirer(a, fresh);
    dynem_acquirer_destroy(a);
    dynem_acquirer_destroy(fresh);
}

/* Finite but absurd points (1e30 m, 1e-30 m, a whole cloud at one pixel): accepted or
 * refused, never a crash, an overflowing cast (UBSan) or a non-finite EM texel. */
static void test_acquirer_absurd_points(void** state)
{
    (void)state;
    const float scales[] = {1e30f, 1e15f, 1e-30f, 0.0f};
    for (size_t k = 0; k < sizeof scales / sizeof scales[0]; ++k) {
        dynem_acquirer* a = new_acquirer();
        for (int i = 0; i < FRAMES; ++i) {
            dynem_colour_frame c;
            dynem_depth_frame d;
            frame_descs(i, &c, &d);
            float* pts = malloc((size_t)d.point_count * 4 * sizeof(float) + 16);
            assert_non_null(pts);
            for (uint32_t j = 0; j < d.point_count; ++j) {
                for (int q = 0; q < 3; ++q) pts[4 * j + q] = d.points[4 * j + q] * scales[k];
                pts[4 * j + 3] = d.points[4 * j + 3];
            }
            if (k == 3) /* every point on the optical axis, 1 m away */
                for (uint32_t j = 0; j < d.point_count; ++j) pts[4 * j] = 0, pts[4 * j + 1] = 0, pts[4 * j + 2] = 1;
            d.points = pts;
            OK(dynem_acquirer_submit_colour(a, &c));
            dynem_status st = dynem_acquirer_submit_depth(a, &d);
            if (st != DYNEM_OK) assert_int_equal(st, DYNEM_ERROR_INVALID_ARGUMENT);
            free(pts);
        }
        dynem_em_view v;
        OK(dynem_acquirer_em(a, &v));
        for (size_t t = 0; t < (size_t)v.width * v.height; ++t) {
            if (!v.known[t]) continue;
            assert_true(isfinite(v.depth[t]) && v.depth[t] > 0);
            for (int q = 0; q < 3; ++q) assert_true(isfinite(v.colour[3 * t + q]) && v.colour[3 * t + q] >= 0);
        }
        dynem_acquirer_destroy(a);
    }
}

static void test_acquirer_names(void** state)
{
    (void)state;
    assert_null(dynem_acquire_stage_name(-1));
    assert_null(dynem_acquire_stage_name(DYNEM_ACQUIRE_STAGE_COUNT));
    assert_null(dynem_acquire_stage_name(1 << 30));
    assert_string_equal(dynem_frame_outcome_string((dynem_frame_outcome)-1), "unknown outcome");
    assert_string_equal(dynem_frame_outcome_string(DYNEM_FRAME_OUTCOME_COUNT), "unknown outcome");
}

/* ---------------------------------------------------------------- session.h */

static dynem_session_desc small_session(void)
{
    dynem_session_desc d = {.struct_size = sizeof d, .acquirer = small_acquirer(), .bands = 3, .synchronous = 1};
    return d;
}

static void feed_session(dynem_session* s)
{
    for (int i = 0; i < FRAMES; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame d;
        frame_descs(i, &c, &d);
        OK(dynem_session_push_colour(s, &c));
        OK(dynem_session_push_depth(s, &d));
    }
    OK(dynem_session_flush(s));
}

static void assert_same_lighting(const dynem_session* a, const dynem_session* b)
{
    dynem_session_lighting la = {.struct_size = sizeof la}, lb = {.struct_size = sizeof lb};
    OK(dynem_session_lighting_get(a, &la));
    OK(dynem_session_lighting_get(b, &lb));
    assert_int_equal(la.frame_index, lb.frame_index);
    assert_memory_equal(la.sh, lb.sh, sizeof la.sh);
    assert_memory_equal(&la.correction, &lb.correction, sizeof la.correction);
    assert_memory_equal(la.em_origin, lb.em_origin, sizeof la.em_origin);
    assert_same_acquirer(dynem_session_acquirer(a), dynem_session_acquirer(b));
}

static void test_session_create(void** state)
{
    (void)state;
    dynem_session* s = (dynem_session*)0x1;
    dynem_session_desc good = small_session(), d;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_create(ctx, &good, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_create(NULL, &good, &s));
    dynem_session_desc cases[12];
    int n = 0;
    d = good, d.struct_size = sizeof d + 16, cases[n++] = d;
    d = good, d.struct_size = 3, cases[n++] = d;
    d = good, d.bands = DYNEM_SH_MAX_BANDS + 1, cases[n++] = d;
    d = good, d.bands = -1, cases[n++] = d;
    d = good, d.queue_depth = DYNEM_SESSION_MAX_QUEUE + 1, d.synchronous = 0, cases[n++] = d;
    d = good, d.sh_level = 4097, cases[n++] = d;
    d = good, d.translate_period = NAN, cases[n++] = d;
    d = good, d.up[0] = NAN, cases[n++] = d;
    d = good, d.band_tolerance = INFINITY, cases[n++] = d;
    d = good, d.window = (dynem_sh_window_kind)99, cases[n++] = d;
    d = good, d.acquirer.em_width = 65535, d.acquirer.em_height = 65535, cases[n++] = d;
    d = good, d.acquirer.origin[0] = 1e30f, cases[n++] = d;
    for (int i = 0; i < n; ++i) {
        s = (dynem_session*)0x1;
        MISUSE_LOGGED(DYNEM_OK, dynem_session_create(ctx, &cases[i], &s));
        if (s) BROKEN("session case %d was accepted", i), dynem_session_destroy(s);
    }
    dynem_session_destroy(NULL);
}

static void misuse_session(dynem_session* s)
{
    dynem_colour_frame c, cg;
    dynem_depth_frame d, dg;
    frame_descs(1, &cg, &dg);
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_push_colour(NULL, &cg));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_push_colour(s, NULL));
    c = cg, c.camera.width = c.camera.height = 65535;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_push_colour(s, &c));
    c = cg, c.strides[0] = -1;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_push_colour(s, &c));
    c = cg, c.struct_size = 1u << 31;
    MISUSE_LOGGED(DYNEM_OK, dynem_session_push_colour(s, &c));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_push_depth(NULL, &dg));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_push_depth(s, NULL));
    d = dg, d.point_count = UINT32_MAX;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_push_depth(s, &d));
    d = dg, d.camera.pose[14] = NAN;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_push_depth(s, &d));
    dynem_depth_image im = {.format = DYNEM_DEPTH_FLOAT32};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_push_depth_image(NULL, &im));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_push_depth_image(s, NULL));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_push_depth_image(s, &im)); /* 0×0, no depth */
    im.camera.width = 65535, im.camera.height = 65535, im.depth = &im;
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_push_depth_image(s, &im));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_set_origin(NULL, huge_xyz));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_set_origin(s, NULL));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_set_origin(s, nan_xyz));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_set_origin(s, huge_xyz));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_reset(NULL));
    const float here[3] = {0, 1, 0};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_set_object_position(NULL, here, DYNEM_MOVE_TEMPORARY));
    OK(dynem_session_set_object_position(s, NULL, DYNEM_MOVE_TEMPORARY)); /* NULL: ends a translation */
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_set_object_position(s, inf_xyz, DYNEM_MOVE_PERMANENT));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_set_object_position(s, huge_xyz, DYNEM_MOVE_PERMANENT));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_set_object_position(s, here, (dynem_object_move)7));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_save(NULL, "/tmp/x.state"));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_save(s, NULL));
    MISUSE_LOGGED(DYNEM_ERROR_IO, dynem_session_save(s, "/nonexistent-dir/x.state"));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_load(NULL, "/tmp/x.state"));
    MISUSE_LOGGED(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_load(s, NULL));
    MISUSE_LOGGED(DYNEM_ERROR_IO, dynem_session_load(s, "/nonexistent-dir/x.state"));
    MISUSE_LOGGED(DYNEM_OK, dynem_session_load(s, DYNEM_SOURCE_DIR "/CMakeLists.txt"));
    float up[3];
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_state_up(NULL, up));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_state_up("/tmp/x.state", NULL));
    MISUSE(DYNEM_ERROR_IO, dynem_session_state_up("/nonexistent-dir/x.state", up));
    MISUSE(DYNEM_OK, dynem_session_state_up(DYNEM_SOURCE_DIR "/CMakeLists.txt", up));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_flush(NULL));
    dynem_session_lighting l = {.struct_size = sizeof l};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_lighting_get(NULL, &l));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_lighting_get(s, NULL));
    l.struct_size = sizeof l + 8;
    MISUSE(DYNEM_OK, dynem_session_lighting_get(s, &l));
    l.struct_size = 2;
    MISUSE(DYNEM_OK, dynem_session_lighting_get(s, &l));
    dynem_session_stats st = {.struct_size = sizeof st};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_stats_get(NULL, &st));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_stats_get(s, NULL));
    st.struct_size = sizeof st + 1;
    MISUSE(DYNEM_OK, dynem_session_stats_get(s, &st));
    float world_sh[DYNEM_SH_MAX_COEFFS][3];
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_session_lighting_world_sh(NULL, world_sh));
    dynem_session_lighting zero = {0};
    MISUSE(DYNEM_OK, dynem_session_lighting_world_sh(&zero, NULL));
    zero.bands = 99;
    MISUSE(DYNEM_OK, dynem_session_lighting_world_sh(&zero, world_sh));
    /* draw before a renderer exists (no GL here): refused */
    dynem_render_frame_desc frame = {0};
    MISUSE(DYNEM_OK, dynem_session_draw(s, NULL, NULL, &frame));
    MISUSE(DYNEM_OK, dynem_session_draw(NULL, NULL, NULL, &frame));
    MISUSE(DYNEM_OK, dynem_session_draw(s, NULL, NULL, NULL));
    assert_null(dynem_session_acquirer(NULL));
}

static void test_session_misuse_leaves_it_usable(void** state)
{
    (void)state;
    for (int worker = 0; worker <= 1; ++worker) {
        dynem_session_desc d = small_session();
        d.synchronous = !worker;
        d.queue_depth = DYNEM_SESSION_MAX_QUEUE; /* nothing dropped: bit-identical to synchronous */
        dynem_session *s = NULL, *fresh = NULL;
        OK(dynem_session_create(ctx, &d, &s));
        OK(dynem_session_create(ctx, &d, &fresh));
        dynem_session_lighting l = {.struct_size = sizeof l};
        MISUSE(DYNEM_ERROR_NO_DATA, dynem_session_lighting_get(s, &l)); /* before any frame */
        misuse_session(s);
        OK(dynem_session_flush(s));
        feed_session(s);
        feed_session(fresh);
        assert_same_lighting(s, fresh);
        misuse_session(s);
        OK(dynem_session_flush(s));
        assert_same_lighting(s, fresh);
        dynem_session_stats st = {.struct_size = sizeof st};
        OK(dynem_session_stats_get(s, &st));
        assert_int_equal(st.failed, 0); /* every bad push was refused at push time */
        dynem_session_destroy(s);
        dynem_session_destroy(fresh);
    }
    assert_null(dynem_session_stage_name(-1));
    assert_null(dynem_session_stage_name(DYNEM_SESSION_STAGE_COUNT));
}

/* ---------------------------------------------------------------- translate.h */

static void test_translate(void** state)
{
    (void)state;
    enum { W = 16, H = 8, N = W * H };
    static float colour[N * 3], depth[N], ocolour[N * 3], odepth[N];
    static uint8_t known[N], oknown[N];
    for (int i = 0; i < N; ++i) depth[i] = 2, known[i] = 1, colour[3 * i] = 0.5f;
    dynem_em_view em = {.width = W, .height = H, .colour = colour, .depth = depth, .known = known,
                        .known_count = N};
    dynem_em_buffers out = {.width = W, .height = H, .colour = ocolour, .depth = odepth, .known = oknown}, o;
    const float to[3] = {0.1f, 0, 0};
    dynem_em_view e;
    dynem_translate_desc td = {0};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(NULL, NULL, to, &out, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(NULL, &em, NULL, &out, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(NULL, &em, to, NULL, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(NULL, &em, nan_xyz, &out, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(NULL, &em, huge_xyz, &out, NULL));
    td.struct_size = sizeof td + 4;
    MISUSE(DYNEM_OK, dynem_em_translate(&td, &em, to, &out, NULL));
    td = (dynem_translate_desc){.threads = 65};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(&td, &em, to, &out, NULL));
    td = (dynem_translate_desc){.threads = -1};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(&td, &em, to, &out, NULL));
    td = (dynem_translate_desc){.op = (dynem_translate_operator)5};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(&td, &em, to, &out, NULL));
    td = (dynem_translate_desc){.op = DYNEM_TRANSLATE_GARDNER, .gardner_radius = NAN};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(&td, &em, to, &out, NULL));
    o = out, o.width = W * 2;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(NULL, &em, to, &o, NULL));
    o = out, o.depth = NULL;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(NULL, &em, to, &o, NULL));
    o = out, o.colour = colour; /* aliases the input */
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(NULL, &em, to, &o, NULL));
    e = em, e.width = 65535, e.height = 65535;
    o = out, o.width = 65535, o.height = 65535;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(NULL, &e, to, &o, NULL));
    e = em, e.width = DYNEM_EM_MAX_SIDE, e.height = DYNEM_EM_MAX_TEXELS / DYNEM_EM_MAX_SIDE + 1;
    o = out, o.width = e.width, o.height = e.height;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(NULL, &e, to, &o, NULL));
    e = em, e.width = 0, e.height = 0;
    o = out, o.width = 0, o.height = 0;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(NULL, &e, to, &o, NULL));
    e = em, e.origin[1] = 1e30f;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(NULL, &e, to, &out, NULL));
    depth[5] = NAN;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_translate(NULL, &em, to, &out, NULL));
    depth[5] = 2;
    dynem_translate_stats ts = {.struct_size = sizeof ts + 4};
    MISUSE(DYNEM_OK, dynem_em_translate(NULL, &em, to, &out, &ts));
    OK(dynem_em_translate(NULL, &em, to, &out, NULL));
    dynem_em_metrics m = {.struct_size = sizeof m};
    dynem_em_view ov = {.width = W, .height = H, .colour = ocolour, .depth = odepth, .known = oknown};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_compare(NULL, &em, &m));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_compare(&ov, NULL, &m));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_compare(&ov, &em, NULL));
    e = em, e.width = W / 2;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_compare(&ov, &e, &m));
    e = em, e.colour = NULL;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_em_compare(&ov, &e, &m));
    m.struct_size = sizeof m + 4;
    MISUSE(DYNEM_OK, dynem_em_compare(&ov, &em, &m));
}

/* ---------------------------------------------------------------- sh.h */

static void test_sh_maths(void** state)
{
    (void)state;
    const float dir[3] = {0, 1, 0};
    const double ddir[3] = {0, 1, 0};
    float basis[DYNEM_SH_MAX_COEFFS], rgb[3], sh[DYNEM_SH_MAX_COEFFS][3] = {{1, 1, 1}};
    double dbasis[DYNEM_SH_MAX_COEFFS];
    const float nan_dir[3] = {NAN, 0, 1}, zero_dir[3] = {0, 0, 0};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_eval_basis(0, dir, basis));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_eval_basis(DYNEM_SH_MAX_BANDS + 1, dir, basis));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_eval_basis(3, NULL, basis));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_eval_basis(3, dir, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_eval_basis(3, nan_dir, basis));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_eval_basis(3, zero_dir, basis));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_eval_basis_d(-3, ddir, dbasis));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_eval_basis_d(3, NULL, dbasis));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_eval_basis_d(3, ddir, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_eval(1 << 20, sh, dir, rgb));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_eval(3, NULL, dir, rgb));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_eval(3, sh, NULL, rgb));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_eval(3, sh, dir, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_eval(3, sh, nan_dir, rgb));
    assert_null(dynem_sh_unseen_name((dynem_sh_unseen)-1));
    assert_null(dynem_sh_unseen_name((dynem_sh_unseen)1000));
    dynem_sh_unseen u = DYNEM_SH_UNSEEN_ZERO;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_unseen_parse(NULL, &u));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_unseen_parse("bogus", &u));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_unseen_parse("zero", NULL));
    assert_int_equal(u, DYNEM_SH_UNSEEN_ZERO);
    assert_true(isnan(dynem_sh_cosine_lobe(-1)));
    assert_true(isfinite(dynem_sh_cosine_lobe(1 << 20)));
    float irr[DYNEM_SH_MAX_COEFFS][3];
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_to_irradiance(0, sh, irr));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_to_irradiance(3, NULL, irr));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_to_irradiance(3, sh, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_irradiance(3, sh, NULL, rgb));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_irradiance(3, NULL, dir, rgb));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_irradiance(3, sh, dir, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_irradiance(3, sh, nan_dir, rgb));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_irradiance(-1, sh, dir, rgb));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_irradiance_batch(3, sh, SIZE_MAX, NULL, rgb));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_irradiance_batch(3, sh, 1, dir, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_irradiance_batch(3, NULL, 1, dir, rgb));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_irradiance_batch(99, sh, 1, dir, rgb));
    float w[DYNEM_SH_MAX_COEFFS][3] = {{1, 1, 1}};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_window(3, NULL, DYNEM_SH_WINDOW_LANCZOS, 3, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_window(3, w, (dynem_sh_window_kind)42, 3, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_window(3, w, DYNEM_SH_WINDOW_HANN, NAN, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_window(0, w, DYNEM_SH_WINDOW_HANN, 3, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_window_lanczos(3, NULL, 3, 1));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_window_lanczos(3, w, NAN, 1));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_window_lanczos(3, w, 3, INFINITY));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_window_lanczos(17, w, 3, 1));
    assert_true(w[0][0] == 1.0f); /* nothing applied */
    double mn;
    float mdir[3];
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_min_irradiance(3, NULL, &mn, mdir));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_min_irradiance(3, sh, NULL, mdir));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_min_irradiance(0, sh, &mn, mdir));
    float nan_sh[DYNEM_SH_MAX_COEFFS][3] = {{NAN, 0, 0}};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_min_irradiance(3, nan_sh, &mn, mdir));
    const float rot[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, not_rot[9] = {2, 0, 0, 0, 1, 0, 0, 0, 1};
    const float nan_rot[9] = {NAN, 0, 0, 0, 1, 0, 0, 0, 1}, mirror[9] = {-1, 0, 0, 0, 1, 0, 0, 0, 1};
    float out[DYNEM_SH_MAX_COEFFS][3];
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_rotate(3, NULL, sh, out));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_rotate(3, rot, NULL, out));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_rotate(3, rot, sh, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_rotate(3, not_rot, sh, out));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_rotate(3, nan_rot, sh, out));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_rotate(3, mirror, sh, out));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_rotate(17, rot, sh, out));
    static double blocks[DYNEM_SH_MAX_BANDS * DYNEM_SH_MAX_COEFFS * 4];
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_rotation_blocks(3, NULL, blocks));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_rotation_blocks(3, rot, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_rotation_blocks(0, rot, blocks));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_rotation_blocks(3, nan_rot, blocks));
    int ob;
    double bound;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_bands_for_tolerance(3, sh, NAN, &ob, &bound));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_bands_for_tolerance(3, sh, -1, &ob, &bound));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_bands_for_tolerance(3, NULL, 0.1, &ob, &bound));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_bands_for_tolerance(3, sh, 0.1, NULL, &bound));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_bands_for_tolerance(0, sh, 0.1, &ob, &bound));
    float u9[3][9], shader[7][4];
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_to_unity_l2(3, NULL, u9, shader));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_to_unity_l2(0, sh, u9, shader));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_to_unity_l2(3, sh, NULL, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_to_unity_l2(3, nan_sh, u9, shader));
    float ldir[3], lrgb[3];
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_dominant_light(3, NULL, ldir, lrgb));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_dominant_light(3, sh, NULL, lrgb));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_dominant_light(3, sh, ldir, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_dominant_light(-2, sh, ldir, lrgb));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_dominant_light(3, nan_sh, ldir, lrgb));
}

static void test_sh_projector(void** state)
{
    (void)state;
    enum { W = 32, H = 16, N = W * H };
    static float colour[N * 3];
    static uint8_t known[N];
    for (int i = 0; i < N; ++i) colour[3 * i] = (float)(i % 7) / 7, colour[3 * i + 1] = 0.5f, known[i] = i % 5 != 0;
    dynem_em_view em = {.width = W, .height = H, .colour = colour, .known = known};
    dynem_sh_projector_desc good = {.width = W, .height = H, .bands = 3, .incremental = 1}, d;
    dynem_sh_projector* p = (dynem_sh_projector*)0x1;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_projector_create(&good, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_projector_create(NULL, &p));
    dynem_sh_projector_desc cases[11];
    int n = 0;
    d = good, d.struct_size = sizeof d + 1, cases[n++] = d;
    d = good, d.width = 0, d.height = 0, cases[n++] = d;
    d = good, d.width = 65535, d.height = 65535, cases[n++] = d;
    d = good, d.width = -W, cases[n++] = d;
    d = good, d.width = DYNEM_EM_MAX_SIDE, d.height = DYNEM_EM_MAX_TEXELS / DYNEM_EM_MAX_SIDE + 1, cases[n++] = d;
    d = good, d.bands = DYNEM_SH_MAX_BANDS + 1, cases[n++] = d;
    d = good, d.fill_radius = 255, cases[n++] = d;
    d = good, d.level = 4097, cases[n++] = d;
    d = good, d.resync_drift = NAN, cases[n++] = d;
    d = good, d.resync_interval = -1, cases[n++] = d;
    d = good, d.unseen = (dynem_sh_unseen)99, cases[n++] = d;
    for (int i = 0; i < n; ++i) {
        p = (dynem_sh_projector*)0x1;
        MISUSE(DYNEM_OK, dynem_sh_projector_create(&cases[i], &p));
        if (p) BROKEN("projector case %d was accepted", i), dynem_sh_projector_destroy(p);
    }
    dynem_sh_projector_destroy(NULL);
    dynem_sh_projector *a = NULL, *fresh = NULL;
    OK(dynem_sh_projector_create(&good, &a));
    OK(dynem_sh_projector_create(&good, &fresh));
    float ca[DYNEM_SH_MAX_COEFFS][3], cf[DYNEM_SH_MAX_COEFFS][3];
    const uint32_t changed[2] = {3, N}; /* N is out of range */
    MISUSE(DYNEM_ERROR_STATE, dynem_sh_projector_update(a, &em, changed, 1, ca)); /* before project */
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_projector_project(NULL, &em, ca));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_projector_project(a, NULL, ca));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_projector_project(a, &em, NULL));
    dynem_em_view e = em;
    e.width = W / 2;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_projector_project(a, &e, ca));
    e = em, e.colour = NULL;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_projector_project(a, &e, ca));
    /* NaN and huge texels: counted as invalid / refused with OVERFLOW, never NaN out (sh.h) */
    colour[7] = NAN;
    OK(dynem_sh_projector_project(a, &em, ca));
    for (int i = 0; i < 9; ++i) assert_true(isfinite(ca[i][0]) && isfinite(ca[i][1]) && isfinite(ca[i][2]));
    for (int i = 0; i < N; i += 3) colour[3 * i] = 3e38f; /* far above DYNEM_SH_MAX_RADIANCE */
    dynem_status big = dynem_sh_projector_project(a, &em, ca);
    assert_true(big == DYNEM_OK || big == DYNEM_ERROR_OVERFLOW);
    if (big == DYNEM_OK)
        for (int i = 0; i < 9; ++i) assert_true(isfinite(ca[i][0]) && isfinite(ca[i][1]) && isfinite(ca[i][2]));
    for (int i = 0; i < N; ++i) colour[3 * i] = (float)(i % 7) / 7;
    colour[7] = 0.25f;
    OK(dynem_sh_projector_project(a, &em, ca));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_projector_update(NULL, &em, changed, 1, ca));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_projector_update(a, NULL, changed, 1, ca));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_projector_update(a, &em, NULL, 1, ca));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_projector_update(a, &em, changed, 1, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_projector_update(a, &em, changed, 2, ca));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_projector_update(a, &em, changed, SIZE_MAX, ca));
    dynem_sh_stats st;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_projector_stats(NULL, &st));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_projector_stats(a, NULL));
    /* usable: the same project and update as on a fresh projector */
    OK(dynem_sh_projector_project(a, &em, ca));
    OK(dynem_sh_projector_project(fresh, &em, cf));
    assert_memory_equal(ca, cf, 9 * sizeof ca[0]);
    colour[3 * 3] = 0.9f;
    OK(dynem_sh_projector_update(a, &em, changed, 1, ca));
    OK(dynem_sh_projector_update(fresh, &em, changed, 1, cf));
    assert_memory_equal(ca, cf, 9 * sizeof ca[0]);
    dynem_sh_projector_destroy(a);
    dynem_sh_projector_destroy(fresh);
    double dc[DYNEM_SH_MAX_COEFFS][3];
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_project_reference(W, H, 3, 0, NULL, known, dc, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_project_reference(W, H, 3, 0, colour, known, NULL, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_project_reference(0, 0, 3, 0, colour, known, dc, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_project_reference(65535, 65535, 3, 0, colour, known, dc, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_project_reference(W, H, 0, 0, colour, known, dc, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_sh_project_reference(W, H, 3, 1000, colour, known, dc, NULL));
}

/* ---------------------------------------------------------------- engine.h, scene.h, image.h */

static void test_engine_scene_image(void** state)
{
    (void)state;
    float sh[DYNEM_SH_MAX_COEFFS][3] = {{1, 1, 1}}, nan_sh[DYNEM_SH_MAX_COEFFS][3] = {{NAN, 1, 1}};
    dynem_engine_lighting el;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_engine_lighting_from_sh(0, sh, NULL, &el));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_engine_lighting_from_sh(17, sh, NULL, &el));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_engine_lighting_from_sh(3, NULL, NULL, &el));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_engine_lighting_from_sh(3, sh, NULL, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_engine_lighting_from_sh(3, nan_sh, NULL, &el));
    dynem_colour_correction bad_cc = {.matrix = {NAN}};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_engine_lighting_from_sh(3, sh, &bad_cc, &el));
    float out[16], nan_pose[16];
    memcpy(nan_pose, identity_pose, sizeof nan_pose);
    nan_pose[12] = NAN;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_pose_from_opengl_camera(NULL, out));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_pose_from_opengl_camera(identity_pose, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_pose_from_opengl_camera(nan_pose, out));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_pose_from_unity_camera(NULL, out));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_pose_from_unity_camera(identity_pose, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_pose_from_unity_camera(nan_pose, out));

    dynem_up_estimate est = {.struct_size = sizeof est};
    dynem_depth_image im = {0};
    dynem_depth_frame fr = {0};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_estimate_up(ctx, NULL, 1, NULL, &est));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_estimate_up(ctx, &im, 1, NULL, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_estimate_up(ctx, &im, -1, NULL, &est));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_estimate_up(ctx, &im, DYNEM_UP_MAX_FRAMES + 1, NULL, &est));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_estimate_up(ctx, &im, 1, NULL, &est)); /* 0×0, no depth */
    dynem_up_desc ud = {.struct_size = sizeof ud + 4};
    MISUSE(DYNEM_OK, dynem_estimate_up(ctx, &im, 1, &ud, &est));
    ud = (dynem_up_desc){.cone_deg = NAN};
    MISUSE(DYNEM_OK, dynem_estimate_up(ctx, &im, 1, &ud, &est));
    est.struct_size = sizeof est + 4;
    MISUSE(DYNEM_OK, dynem_estimate_up(ctx, &im, 1, NULL, &est));
    est.struct_size = sizeof est;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_estimate_up_points(ctx, NULL, 1, NULL, &est));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_estimate_up_points(ctx, &fr, 1, NULL, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_estimate_up_points(ctx, &fr, -5, NULL, &est));
    fr.point_count = UINT32_MAX;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_estimate_up_points(ctx, &fr, 1, NULL, &est));
    fr.point_count = 0, fr.camera.width = fr.camera.height = 65535;
    memcpy(fr.camera.pose, identity_pose, sizeof identity_pose);
    fr.camera.intrinsics = (dynem_intrinsics){.fx = 100, .fy = 100, .cx = 50, .cy = 50};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_estimate_up_points(ctx, &fr, 1, NULL, &est));
    float R[9];
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_up_rotation(NULL, R));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_up_rotation(nan_xyz, R));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_up_rotation(inf_xyz, R));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_up_rotation(huge_xyz, NULL));

    assert_int_equal(dynem_image_sniff(NULL, 0), DYNEM_IMAGE_UNKNOWN);
    assert_int_equal(dynem_image_sniff(NULL, 100), DYNEM_IMAGE_UNKNOWN);
    assert_int_equal(dynem_image_sniff("#", 1), DYNEM_IMAGE_UNKNOWN);
    dynem_image img = {.width = 3};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_image_load(NULL, &img));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_image_load("/tmp/x.hdr", NULL));
    MISUSE(DYNEM_ERROR_IO, dynem_image_load("/nonexistent-dir/x.hdr", &img));
    MISUSE(DYNEM_OK, dynem_image_load("/tmp", &img));
    assert_null(img.rgb);
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_image_decode(NULL, 10, &img));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_image_decode("PF\n", 3, NULL));
    MISUSE(DYNEM_OK, dynem_image_decode("garbage", 7, &img));
    static const char pfm_huge[] = "PF\n65535 65535\n-1.0\n";
    MISUSE(DYNEM_OK, dynem_image_decode(pfm_huge, sizeof pfm_huge - 1, &img));
    static const char pfm_overflow[] = "PF\n4294967297 3\n-1.0\n";
    MISUSE(DYNEM_OK, dynem_image_decode(pfm_overflow, sizeof pfm_overflow - 1, &img));
    static const char pfm_negative[] = "PF\n-4 -4\n-1.0\n";
    MISUSE(DYNEM_OK, dynem_image_decode(pfm_negative, sizeof pfm_negative - 1, &img));
    static const char hdr_huge[] = "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 65535 +X 65535\n";
    MISUSE(DYNEM_OK, dynem_image_decode(hdr_huge, sizeof hdr_huge - 1, &img));
    assert_null(img.rgb);
    assert_int_equal(img.width, 0);
    dynem_image_free(NULL);
    dynem_image_free(&img);
}

/* ---------------------------------------------------------------- asset.h, bake.h */

static void test_asset_bake(void** state)
{
    (void)state;
    dynem_asset* a = (dynem_asset*)0x1;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_asset_load(ctx, NULL, NULL, &a));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_asset_load(ctx, "/tmp/x.glb", NULL, NULL));
    MISUSE_LOGGED(DYNEM_ERROR_IO, dynem_asset_load(ctx, "/nonexistent-dir/x.glb", NULL, &a));
    MISUSE_LOGGED(DYNEM_OK, dynem_asset_load(ctx, "/tmp", NULL, &a));
    MISUSE_LOGGED(DYNEM_OK, dynem_asset_load(ctx, "/dev/zero", NULL, &a));
    MISUSE_LOGGED(DYNEM_OK, dynem_asset_load(ctx, DYNEM_SOURCE_DIR "/CMakeLists.txt", NULL, &a));
    dynem_asset_options opt = {.struct_size = sizeof opt + 4};
    MISUSE(DYNEM_ERROR_UNSUPPORTED, dynem_asset_load(ctx, "/tmp/x.glb", &opt, &a));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_asset_load_memory(ctx, NULL, 10, NULL, &a));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_asset_load_memory(ctx, "x", 1, NULL, NULL));
    MISUSE_LOGGED(DYNEM_OK, dynem_asset_load_memory(ctx, NULL, 0, NULL, &a));
    MISUSE_LOGGED(DYNEM_OK, dynem_asset_load_memory(ctx, "glTF\2\0\0\0\xff\xff\xff\xff", 12, NULL, &a));
    static const char json_huge[] = "{\"asset\":{\"version\":\"2.0\"},\"buffers\":[{\"byteLength\":1e300}]}";
    MISUSE_LOGGED(DYNEM_OK, dynem_asset_load_memory(ctx, json_huge, sizeof json_huge - 1, NULL, &a));
    assert_ptr_equal(a, (dynem_asset*)0x1); /* *out untouched on failure */
    const float pos[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0}, nan_pos[9] = {NAN, 0, 0, 1, 0, 0, 0, 1, 0};
    const uint32_t idx[3] = {0, 1, 2}, bad_idx[3] = {0, 1, 3};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_asset_from_arrays(ctx, NULL, NULL, 3, idx, 3, &a));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_asset_from_arrays(ctx, pos, NULL, 3, idx, 3, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_asset_from_arrays(ctx, pos, NULL, 0, idx, 3, &a));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_asset_from_arrays(ctx, pos, NULL, 3, idx, 2, &a));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_asset_from_arrays(ctx, pos, NULL, 3, bad_idx, 3, &a));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_asset_from_arrays(ctx, pos, NULL, 4, NULL, 0, &a));
    /* huge counts: refused against the vertex limit before the arrays are read */
    MISUSE(DYNEM_ERROR_OVERFLOW, dynem_asset_from_arrays(ctx, pos, NULL, 0xfffffffcu, NULL, 0, &a));
    MISUSE(DYNEM_OK, dynem_asset_from_arrays(ctx, pos, NULL, 3, idx, 0xfffffffdu, &a));
    assert_ptr_equal(a, (dynem_asset*)0x1);
    dynem_asset_free(NULL);
    dynem_asset* tri = NULL;
    OK(dynem_asset_from_arrays(ctx, pos, NULL, 3, idx, 3, &tri));
    dynem_asset* nan_tri = NULL;
    /* NaN positions are counted in the report, not refused (asset.h) */
    OK(dynem_asset_from_arrays(ctx, nan_pos, NULL, 3, idx, 3, &nan_tri));
    dynem_asset_free(nan_tri);

    dynem_bake_result* r = (dynem_bake_result*)0x1;
    dynem_bake_desc bd = {.bands = 3, .rays = 16, .plane_resolution = -1, .threads = 1};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake(ctx, NULL, &bd, &r));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake(ctx, tri, &bd, NULL));
    dynem_bake_desc b2 = bd;
    b2.bands = DYNEM_BAKE_MAX_BANDS + 1;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake(ctx, tri, &b2, &r));
    b2 = bd, b2.rays = -1;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake(ctx, tri, &b2, &r));
    b2 = bd, b2.struct_size = sizeof b2 + 8;
    MISUSE(DYNEM_OK, dynem_bake(ctx, tri, &b2, &r));
    b2 = bd, b2.tolerance = NAN, b2.adaptive = 1;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake(ctx, tri, &b2, &r));
    b2 = bd, b2.plane_margin = INFINITY, b2.plane_resolution = 4;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake(ctx, tri, &b2, &r));
    b2 = bd, b2.plane_resolution = 1 << 30;
    MISUSE(DYNEM_OK, dynem_bake(ctx, tri, &b2, &r));
    assert_ptr_equal(r, (dynem_bake_result*)0x1);
    dynem_asset forged_asset = *tri; /* the fields are public: a count beyond the limit */
    forged_asset.vertex_count = (1u << 30) + 1;
    MISUSE(DYNEM_ERROR_OVERFLOW, dynem_bake(ctx, &forged_asset, &bd, &r));
    assert_ptr_equal(r, (dynem_bake_result*)0x1);
    dynem_bake_result_free(NULL);
    const float nrm[3] = {0, 0, 1};
    float tr[DYNEM_BAKE_MAX_BANDS * DYNEM_BAKE_MAX_BANDS];
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake_free_transfer(0, nrm, tr));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake_free_transfer(DYNEM_BAKE_MAX_BANDS + 1, nrm, tr));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake_free_transfer(3, NULL, tr));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake_free_transfer(3, nrm, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake_free_transfer(3, nan_xyz, tr));
    dynem_bake_result* good = NULL;
    OK(dynem_bake(ctx, tri, &bd, &good));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake_write_glb(ctx, NULL, good, "/tmp/x.glb"));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake_write_glb(ctx, tri, good, NULL));
    MISUSE(DYNEM_ERROR_IO, dynem_bake_write_glb(ctx, tri, good, "/nonexistent-dir/x.glb"));
    dynem_bake_result forged = *good;
    MISUSE(DYNEM_OK, dynem_bake_write_glb(ctx, tri, &forged, "/tmp/dynem-misuse-never.glb"));
    dynem_glb_write_options wo = {.struct_size = sizeof wo + 4};
    MISUSE(DYNEM_ERROR_UNSUPPORTED, dynem_bake_write_glb_ex(ctx, tri, good, &wo, "/tmp/dynem-misuse-never.glb"));
    wo = (dynem_glb_write_options){.draco = 1, .draco_position_bits = 99};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake_write_glb_ex(ctx, tri, good, &wo, "/tmp/dynem-misuse-never.glb"));
    wo = (dynem_glb_write_options){.quantize = 1, .draco = 1};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake_write_glb_ex(ctx, tri, good, &wo, "/tmp/dynem-misuse-never.glb"));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_bake_write_glb_ex(ctx, NULL, good, NULL, "/tmp/x.glb"));
    /* usable: the same bake again gives the same transfer */
    dynem_bake_result* again = NULL;
    OK(dynem_bake(ctx, tri, &bd, &again));
    assert_int_equal(again->vertex_count, good->vertex_count);
    assert_memory_equal(again->transfer, good->transfer,
                        (size_t)good->vertex_count * good->colour_channels * good->coeffs * sizeof(float));
    dynem_bake_result_free(again);
    dynem_bake_result_free(good);
    dynem_asset_free(tri);
}

/* ---------------------------------------------------------------- render.h (no GL context) */

static dynem_gl_proc no_gl(const char* name, void* user)
{
    (void)name, (void)user;
    return NULL;
}

static void test_render_without_gl(void** state)
{
    (void)state;
    dynem_renderer* r = (dynem_renderer*)0x1;
    dynem_renderer_desc rd = {.get_proc_address = no_gl};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_renderer_create(ctx, &rd, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_renderer_create(ctx, NULL, &r));
    rd.get_proc_address = NULL;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_renderer_create(ctx, &rd, &r));
    rd = (dynem_renderer_desc){.struct_size = sizeof rd + 4, .get_proc_address = no_gl};
    MISUSE(DYNEM_ERROR_UNSUPPORTED, dynem_renderer_create(ctx, &rd, &r));
    rd = (dynem_renderer_desc){.get_proc_address = no_gl}; /* a loader that finds nothing */
    MISUSE_LOGGED(DYNEM_ERROR_GL, dynem_renderer_create(ctx, &rd, &r));
    assert_null(r);
    dynem_renderer_destroy(NULL);
    assert_non_null(dynem_renderer_gl_info(NULL));
    dynem_render_mesh* m = (dynem_render_mesh*)0x1;
    dynem_render_mesh_desc md = {0};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_render_mesh_create(NULL, &md, &m));
    dynem_render_mesh_destroy(NULL);
    assert_int_equal(dynem_render_mesh_bands(NULL), 0);
    dynem_render_plane* pl = (dynem_render_plane*)0x1;
    dynem_render_plane_desc pd = {0};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_render_plane_create(NULL, &pd, &pl));
    dynem_render_plane_destroy(NULL);
    dynem_camera cam = {.width = 64, .height = 48, .intrinsics = {.fx = 50, .fy = 50, .cx = 32, .cy = 24}};
    memcpy(cam.pose, identity_pose, sizeof identity_pose);
    float proj[16];
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_render_projection(NULL, 0.1f, 10, proj));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_render_projection(&cam, 0.1f, 10, NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_render_projection(&cam, 10, 0.1f, proj));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_render_projection(&cam, NAN, 10, proj));
    dynem_camera c2 = cam;
    c2.width = c2.height = 0;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_render_projection(&c2, 0.1f, 10, proj));
    c2 = cam, c2.intrinsics.fx = 1e30f * 1e30f;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_render_projection(&c2, 0.1f, 10, proj));
    dynem_render_asset* ra = (dynem_render_asset*)0x1;
    dynem_render_asset_desc ad = {.path = "/tmp/x.glb"};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_render_asset_load(NULL, &ad, &ra));
    dynem_render_mesh* meshes[1] = {NULL};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_render_asset_from_meshes(NULL, meshes, 1, NULL, &ra));
    dynem_render_asset_info info;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_render_asset_get_info(NULL, &info));
    dynem_render_frame_desc fd = {0};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_render_asset_draw(NULL, NULL, &fd));
    dynem_render_asset_destroy(NULL);
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_render_frame(NULL, &fd));
    /* *out is left alone or set to NULL, never to a half-made object */
    assert_true(ra == NULL || ra == (dynem_render_asset*)0x1);
    assert_true(m == NULL || m == (dynem_render_mesh*)0x1);
    assert_true(pl == NULL || pl == (dynem_render_plane*)0x1);
}

/* ---------------------------------------------------------------- unity.h */

static int unity_logs;
static void count_unity_log(dynem_log_level level, const char* message, void* user)
{
    (void)level, (void)message, (void)user;
    unity_logs++;
}

static void test_unity(void** state)
{
    (void)state;
    dynem_unity_set_logger(count_unity_log, NULL);
    UnityPluginUnload(); /* before any load: nothing to do */
    int before = unity_logs;
    UnityPluginLoad(NULL);
    assert_true(unity_logs > before); /* "NULL interfaces: logged, nothing done" */
    assert_int_equal(dynem_unity_event_id(DYNEM_UNITY_EVENT_DRAW), -1); /* nothing was loaded */
    assert_int_equal(dynem_unity_event_id((dynem_unity_event)-1), -1);
    assert_int_equal(dynem_unity_event_id((dynem_unity_event)1000), -1);
    assert_non_null(dynem_unity_render_event_func());
    assert_non_null(dynem_unity_render_event_and_data_func());
    dynem_unity_render_event_func()(12345);            /* an unknown event id: ignored */
    dynem_unity_render_event_and_data_func()(-1, NULL); /* likewise */
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_unity_set_asset_path(NULL));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_unity_set_asset_path(""));
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_unity_set_draw(NULL));
    dynem_unity_draw d = {0};
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_unity_set_draw(&d)); /* projection all zero */
    d.projection[0] = d.projection[5] = d.projection[10] = d.projection[15] = 1;
    d.struct_size = sizeof d + 4;
    MISUSE(DYNEM_OK, dynem_unity_set_draw(&d));
    d.struct_size = 0, d.view[3] = NAN;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_unity_set_draw(&d));
    d.view[3] = 0, d.viewport[2] = -5;
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_unity_set_draw(&d));
    d.viewport[2] = 0, d.model[0] = d.model[5] = d.model[10] = d.model[15] = 1; /* det > 0 */
    MISUSE(DYNEM_ERROR_INVALID_ARGUMENT, dynem_unity_set_draw(&d));
    OK(dynem_unity_set_session(NULL)); /* detach with nothing attached: valid */
    dynem_unity_set_logger(NULL, NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(test_every_public_function_has_a_case, reset_broken, fail_if_broken),
        cmocka_unit_test_setup_teardown(test_core, reset_broken, fail_if_broken),
        cmocka_unit_test_setup_teardown(test_acquirer_create, reset_broken, fail_if_broken),
        cmocka_unit_test_setup_teardown(test_acquirer_absurd_points, reset_broken, fail_if_broken),
        cmocka_unit_test_setup_teardown(test_acquirer_names, reset_broken, fail_if_broken),
        cmocka_unit_test_setup_teardown(test_acquirer_misuse_leaves_it_usable, reset_broken, fail_if_broken),
        cmocka_unit_test_setup_teardown(test_session_create, reset_broken, fail_if_broken),
        cmocka_unit_test_setup_teardown(test_session_misuse_leaves_it_usable, reset_broken, fail_if_broken),
        cmocka_unit_test_setup_teardown(test_translate, reset_broken, fail_if_broken),
        cmocka_unit_test_setup_teardown(test_sh_maths, reset_broken, fail_if_broken),
        cmocka_unit_test_setup_teardown(test_sh_projector, reset_broken, fail_if_broken),
        cmocka_unit_test_setup_teardown(test_engine_scene_image, reset_broken, fail_if_broken),
        cmocka_unit_test_setup_teardown(test_asset_bake, reset_broken, fail_if_broken),
        cmocka_unit_test_setup_teardown(test_render_without_gl, reset_broken, fail_if_broken),
        cmocka_unit_test_setup_teardown(test_unity, reset_broken, fail_if_broken),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
