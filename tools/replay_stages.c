/* replay_stages.c — the pipeline of `dynem replay` through a synchronous dynem_session,
 * rendering and timings (see the header). */
#include "replay_stages.h"
#include "dynem/scene.h"

#include "bench.h"
#include "dynem/render.h"
#include "frame_io.h"
#include "placement.h"
#include "render_session.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum { MAX_SHEET = 64 };

/* Timing rows, in pipeline order: the session's stages (the acquirer's and the SH
 * update), then rendering and the total. */
enum { ROW_SH = DYNEM_SESSION_STAGE_SH, ROW_RENDER = DYNEM_SESSION_STAGE_COUNT, ROW_TOTAL, ROW_COUNT };
static const char* const row_labels[ROW_COUNT] = {
    "RGB-D image (NV21 sample, sRGB-linear)", "mark reliable", "hole filling", "collect paired samples",
    "colour correction matrix + MSE", "project samples to EM*", "SH coefficients*", "render frame",
    "total per depth frame"};

typedef struct samples {
    double* v;
    int n, cap;
} samples;

struct replay_stages {
    replay_options o;
    int bands;
    dynem_session* pipeline;
    dynem_session_lighting lighting; /* the latest snapshot (valid when have_lighting) */
    int have_lighting;
    cJSON* lighting_frames;
    cJSON* engine_frames;
    samples rows[ROW_COUNT];
    dynem_render_session* session;
    uint8_t* background;
    uint8_t* frame;
    uint8_t* sheet[MAX_SHEET];
    int sheet_count, rendered, frame_w, frame_h;
    float model[16];
    float centre[3];         /* world bounding-box centre of the placed object */
    double last_sh_ms, last_render_ms;
};

static void add_sample(samples* s, double ms)
{
    if (s->n == s->cap) {
        int cap = s->cap ? 2 * s->cap : 64;
        double* v = realloc(s->v, (size_t)cap * sizeof *v);
        if (!v) return;
        s->v = v, s->cap = cap;
    }
    s->v[s->n++] = ms;
}


static cJSON* float_array(const float* v, int n)
{
    cJSON* a = cJSON_CreateArray();
    for (int i = 0; i < n; ++i) cJSON_AddItemToArray(a, cJSON_CreateNumber(v[i]));
    return a;
}

/* The object's model matrix as given (object_model), or its bounding-box centre at the EM
 * origin (the lighting is the radiance seen from that point, so that is where it is
 * exact), or its bottom centre at object_at (standing on a surface near the origin);
 * scaled, upright along up and turned (tools/placement.h). */
static void place_at_origin(replay_stages* rs, const float origin[3])
{
    dynem_render_asset_info info = dynem_render_session_info(rs->session);
    placement_object o = {.scale = rs->o.object_scale, .yaw_deg = rs->o.object_yaw_deg};
    memcpy(o.bounds_min, info.bounds_min, sizeof o.bounds_min);
    memcpy(o.bounds_max, info.bounds_max, sizeof o.bounds_max);
    memcpy(o.up, rs->o.up, sizeof o.up);
    if (rs->o.object_model) memcpy(rs->model, rs->o.object_model, sizeof rs->model);
    else if (rs->o.object_at) placement_model(&o, rs->o.object_at, rs->model);
    else placement_model_centred(&o, origin, rs->model);
    float lo[3], hi[3];
    placement_world_bounds(&o, rs->model, lo, hi, rs->centre);
}

int replay_stages_open(const replay_options* opts, replay_stages** out)
{
    replay_stages* rs = calloc(1, sizeof *rs);
    if (!rs) return -1;
    rs->o = *opts;
    rs->bands = opts->bands ? opts->bands : 5;
    rs->lighting_frames = cJSON_CreateArray();
    rs->engine_frames = cJSON_CreateArray();
    *out = rs;
    return 0;
}

int replay_stages_start(replay_stages* rs, dynem_context* ctx, const dynem_acquirer_desc* acquirer)
{
    /* synchronous: each push does the work before returning, in push order, so the run
     * is deterministic and every depth frame's stats can be read after its push */
    dynem_session_desc d = {.struct_size = sizeof d, .acquirer = *acquirer, .bands = rs->bands,
                            .band_tolerance = rs->o.band_tolerance, .synchronous = 1,
                            .up = {rs->o.up[0], rs->o.up[1], rs->o.up[2]}, .unseen = rs->o.unseen};
    if (dynem_session_create(ctx, &d, &rs->pipeline) != DYNEM_OK) {
        fprintf(stderr, "dynem replay: %s\n", dynem_last_error());
        return -1;
    }
    return 0;
}

int replay_stages_load_em(replay_stages* rs, const char* path)
{
    if (dynem_session_load(rs->pipeline, path) == DYNEM_OK) return 0;
    fprintf(stderr, "dynem replay: --load-em: %s\n", dynem_last_error());
    return -1;
}

int replay_stages_save_em(replay_stages* rs, const char* path)
{
    if (dynem_session_save(rs->pipeline, path) == DYNEM_OK) return 0;
    fprintf(stderr, "dynem replay: --save-em: %s\n", dynem_last_error());
    return -1;
}

const dynem_acquirer* replay_stages_acquirer(const replay_stages* rs) { return dynem_session_acquirer(rs->pipeline); }

const dynem_session* replay_stages_session(const replay_stages* rs) { return rs->pipeline; }

/* The session's latest lighting: none before the first accepted frame with EM data
 * (the coefficients are then written as zeros); rejected frames keep the previous one. */
static void fetch_lighting(replay_stages* rs)
{
    rs->lighting = (dynem_session_lighting){.struct_size = sizeof rs->lighting};
    rs->have_lighting = dynem_session_lighting_get(rs->pipeline, &rs->lighting) == DYNEM_OK;
    if (!rs->have_lighting) rs->lighting = (dynem_session_lighting){.struct_size = sizeof rs->lighting};
}

/* The correction as the column-major 4×4 affine on (r, g, b, 1) that lighting.json has
 * always held: [M | b] over (0, 0, 0, 1); all zero = identity. */
static void correction_affine4x4(const dynem_colour_correction* c, float out[16])
{
    int identity = 1;
    for (int i = 0; i < 12; ++i) identity &= c->matrix[i] == 0;
    memset(out, 0, 16 * sizeof *out);
    for (int col = 0; col < 4; ++col)
        for (int row = 0; row < 3; ++row) out[4 * col + row] = identity ? (col == row) : c->matrix[3 * col + row];
    out[15] = 1;
}

/* One frame of engine-lighting.json: every dynem_engine_lighting field (zeros before the
 * first lighting); layout in engine_lighting_layout. */
static cJSON* engine_lighting_json(const dynem_engine_lighting* g, uint32_t index)
{
    cJSON* e = cJSON_CreateObject();
    cJSON_AddNumberToObject(e, "index", index);
    cJSON* a = cJSON_AddArrayToObject(e, "unity_l2");
    for (int ch = 0; ch < 3; ++ch) cJSON_AddItemToArray(a, float_array(g->unity_sh[ch], 9));
    cJSON* u = cJSON_AddArrayToObject(e, "unity_shader");
    for (int i = 0; i < 7; ++i) cJSON_AddItemToArray(u, float_array(g->unity_shader[i], 4));
    if (g->has_main_light) {
        cJSON* d = cJSON_AddObjectToObject(e, "main_light");
        cJSON_AddItemToObject(d, "direction", float_array(g->main_light_direction, 3));
        cJSON_AddItemToObject(d, "colour", float_array(g->main_light_colour, 3));
        cJSON_AddItemToObject(d, "unity_forward", float_array(g->unity_light_forward, 3));
    } else {
        cJSON_AddNullToObject(e, "main_light");
    }
    cJSON_AddItemToObject(e, "arcore_colour_correction", float_array(g->arcore_colour_correction, 4));
    cJSON_AddItemToObject(e, "arcore_sh", float_array(g->arcore_sh, 27));
    cJSON_AddItemToObject(e, "webxr_sh", float_array(g->webxr_sh, 27));
    return e;
}

/* The "layout" object of engine-lighting.json: what each field holds (dynem/engine.h). */
static cJSON* engine_lighting_layout(void)
{
    static const char* const fields[][2] = {
        {"unity_l2", "Unity SphericalHarmonicsL2 sh[channel][9], Unity world (z = -z of dynem's): coefficients of "
                     "(1, y, z, x, xy, yz, 3z^2-1, xz, x^2-y^2) in E_a(n)/pi of the ambient: the first 3 bands "
                     "without the main light, c_i - s*C*Y_i(d) (dynem/engine.h)"},
        {"unity_shader", "unity_SHAr, SHAg, SHAb, SHBr, SHBg, SHBb, SHC (float4 each): ShadeSH9(n) = E_a(n)/pi"},
        {"main_light", "null without band 1; direction: dynem world, unit, towards the light (d); colour: linear RGB "
                       "K of a light shaded albedo*K*max(n.l,0) (Unity) = s*C/pi, C = dynem_sh_dominant_light's "
                       "colour, s in [0, 1] the largest fraction leaving the ambient non-negative (ARCore and "
                       "three.js intensity: pi*K); unity_forward: the Unity Light's transform.forward"},
        {"arcore_colour_correction", "LightEstimate.getColorCorrection: RGB scales with G = 1 in gamma space "
                                     "(linear^(1/2.2)), mean pixel intensity (sRGB-encoded luminance), of the "
                                     "whole environment's band 0 (main light included)"},
        {"arcore_sh", "getEnvironmentalHdrAmbientSphericalHarmonics: 27 floats coefficient-major (c0.rgb, c1.rgb, "
                      "...), radiance in ARCore's basis, dynem world: hello_ar's factors and shader give E_a(n)/pi "
                      "(the ambient, as unity_l2)"},
        {"webxr_sh", "XRLightEstimate.sphericalHarmonicsCoefficients: 27 floats coefficient-major, radiance in "
                     "three.js's SphericalHarmonics3 basis, dynem world: getIrradianceAt(n) gives E_a(n) (the "
                     "ambient, as unity_l2)"},
    };
    cJSON* o = cJSON_CreateObject();
    for (size_t i = 0; i < sizeof fields / sizeof fields[0]; ++i)
        cJSON_AddStringToObject(o, fields[i][0], fields[i][1]);
    return o;
}

static void record_lighting(replay_stages* rs, const dynem_frame_stats* st)
{
    const dynem_session_lighting* l = &rs->lighting;
    int n = rs->bands * rs->bands;
    float affine[16];
    correction_affine4x4(&st->correction, affine);
    cJSON* f = cJSON_CreateObject();
    cJSON_AddNumberToObject(f, "index", st->index);
    cJSON_AddBoolToObject(f, "accepted", st->accepted);
    cJSON_AddNumberToObject(f, "mse", st->mse);
    cJSON_AddNumberToObject(f, "coverage", l->coverage); /* share of the sphere seen or filled */
    cJSON_AddItemToObject(f, "correction", float_array(affine, 16));
    cJSON* c = cJSON_AddArrayToObject(f, "coeffs");
    for (int i = 0; i < n; ++i) cJSON_AddItemToArray(c, float_array(l->sh[i], 3));
    cJSON_AddItemToArray(rs->lighting_frames, f);

    cJSON_AddItemToArray(rs->engine_frames, engine_lighting_json(&l->engine, st->index));
}

static int open_session(replay_stages* rs, const dynem_colour_frame* c)
{
    char err[512];
    dynem_render_session_desc d = {.asset = rs->o.mesh, .procedural = rs->o.procedural,
                                   .width = (uint32_t)c->camera.width, .height = (uint32_t)c->camera.height};
    if (dynem_render_session_open(&d, &rs->session, err, sizeof err)) {
        fprintf(stderr, "dynem replay: --mesh %s: %s\n", rs->o.mesh ? rs->o.mesh : rs->o.procedural, err);
        return -1;
    }
    rs->frame_w = c->camera.width, rs->frame_h = c->camera.height;
    size_t bytes = (size_t)rs->frame_w * rs->frame_h * 4;
    rs->background = malloc(bytes);
    rs->frame = malloc(bytes);
    if (!rs->background || !rs->frame) return -1;
    place_at_origin(rs, rs->lighting.em_origin); /* world (the acquirer's is gravity-aligned) */
    if (rs->o.out_dir)
        printf("dynem replay: rendering %s on %s\n", rs->o.mesh, dynem_render_session_gl_info(rs->session));
    return 0;
}

/* Whether the object's centre (the EM origin) lands in the camera image, in front. */
static int object_in_view(const replay_stages* rs, const dynem_colour_frame* c)
{
    const float* P = c->camera.pose; /* camera-to-world, column-major: columns are the axes */
    float d[3] = {rs->centre[0] - P[12], rs->centre[1] - P[13], rs->centre[2] - P[14]};
    float x = d[0] * P[0] + d[1] * P[1] + d[2] * P[2], y = d[0] * P[4] + d[1] * P[5] + d[2] * P[6];
    float z = d[0] * P[8] + d[1] * P[9] + d[2] * P[10];
    if (!(z > 0.05f)) return 0;
    const dynem_intrinsics* k = &c->camera.intrinsics;
    float u = k->fx * x / z + k->cx, v = k->fy * y / z + k->cy;
    return u >= 0 && v >= 0 && u < c->camera.width && v < c->camera.height;
}

static int write_frame(replay_stages* rs, uint32_t index, int on_sheet)
{
    if (!rs->o.out_dir) return 0;
    char path[4096], err[512];
    snprintf(path, sizeof path, "%s/frame-%04u.png", rs->o.out_dir, index);
    if (dynem_frame_png_write(path, rs->frame_w, rs->frame_h, rs->frame, err, sizeof err)) {
        fprintf(stderr, "dynem replay: %s\n", err);
        return -1;
    }
    if (!on_sheet) return 0;
    int limit = rs->o.sheet_frames > 0 ? rs->o.sheet_frames : 12;
    if (limit > MAX_SHEET) limit = MAX_SHEET;
    /* Keep every k-th frame so the sheet spans the sequence: thin out when full. */
    if (rs->sheet_count == limit) {
        for (int i = 0; i < limit / 2; ++i) {
            free(rs->sheet[i]);
            rs->sheet[i] = rs->sheet[2 * i + 1];
            rs->sheet[2 * i + 1] = NULL;
        }
        for (int i = limit / 2; i < limit; ++i) free(rs->sheet[i]), rs->sheet[i] = NULL;
        rs->sheet_count = limit / 2;
    }
    size_t bytes = (size_t)rs->frame_w * rs->frame_h * 4;
    if ((rs->sheet[rs->sheet_count] = malloc(bytes))) memcpy(rs->sheet[rs->sheet_count++], rs->frame, bytes);
    return 0;
}

static int render(replay_stages* rs, const dynem_frame_stats* st, const dynem_colour_frame* c, double* ms)
{
    *ms = 0;
    if ((!rs->o.mesh && !rs->o.procedural) || !rs->have_lighting) return 0;
    if (!rs->session && open_session(rs, c)) return -1;
    if (c->camera.width != rs->frame_w || c->camera.height != rs->frame_h) {
        fprintf(stderr, "dynem replay: colour frame size changed (%dx%d)\n", c->camera.width, c->camera.height);
        return -1;
    }
    double t0 = dynem_bench_now_ms();
    if (dynem_colour_frame_to_rgba8(c, rs->background) != DYNEM_OK) {
        fprintf(stderr, "dynem replay: background: %s\n", dynem_last_error());
        return -1;
    }
    /* The virtual camera is the colour camera's pinhole (its lens distortion is not
     * applied to the virtual object); the lighting and tint are the snapshot's. */
    const dynem_session_lighting* l = &rs->lighting;
    /* the renderer takes world-frame SH, as dynem_session_draw gives them (desc.up) */
    float world_sh[DYNEM_SH_MAX_COEFFS][3];
    if (dynem_session_lighting_world_sh(l, world_sh) != DYNEM_OK) {
        fprintf(stderr, "dynem replay: render: %s\n", dynem_last_error());
        return -1;
    }
    dynem_render_frame_desc d = {.struct_size = sizeof d, .camera = c->camera, .background_rgba8 = rs->background,
                                 .background_width = (uint32_t)c->camera.width,
                                 .background_height = (uint32_t)c->camera.height, .sh_bands = rs->bands,
                                 .sh = (const float(*)[3])world_sh, .correction = l->correction,
                                 .shade_bands = rs->o.band_tolerance > 0 ? l->shade_bands : 0};
    memcpy(d.model, rs->model, sizeof d.model);
    char err[512];
    if (dynem_render_session_frame(rs->session, &d, rs->frame, err, sizeof err)) {
        fprintf(stderr, "dynem replay: render: %s\n", err);
        return -1;
    }
    *ms = dynem_bench_now_ms() - t0;
    rs->rendered++;
    return write_frame(rs, st->index, object_in_view(rs, c));
}

/* One frame pair; the depth frame is `depth` (points) or, when that is NULL, `image`. */
static int run_frame(replay_stages* rs, const dynem_colour_frame* colour, const dynem_depth_frame* depth,
                     const dynem_depth_image* image, dynem_frame_stats* st)
{
    double t0 = dynem_bench_now_ms(), render_ms = 0;
    dynem_frame_stats before = {.struct_size = sizeof before};
    int had_frame = dynem_acquirer_last_stats(replay_stages_acquirer(rs), &before) == DYNEM_OK;
    if (dynem_session_push_colour(rs->pipeline, colour) != DYNEM_OK) return 1; /* refused: nothing changed */
    dynem_status pushed = depth ? dynem_session_push_depth(rs->pipeline, depth)
                                : dynem_session_push_depth_image(rs->pipeline, image);
    double pipeline_ms = dynem_bench_now_ms() - t0;
    *st = (dynem_frame_stats){.struct_size = sizeof *st};
    int have_frame = dynem_acquirer_last_stats(replay_stages_acquirer(rs), st) == DYNEM_OK;
    /* A refused depth frame (push-time, per-point or per-pixel checks) never reached the
     * acquirer: it is skipped (its colour frame stays in the pairing ring, as with the
     * acquirer itself). A frame the acquirer processed counts even if the SH update after
     * it failed. */
    if (pushed != DYNEM_OK && (!have_frame || (had_frame && st->index == before.index))) return 1;
    fetch_lighting(rs);
    /* the snapshot's stage times are this frame's once lighting exists; before, no SH ran */
    double sh_ms = rs->have_lighting && st->accepted ? rs->lighting.stage_ms[DYNEM_SESSION_STAGE_SH] : 0;
    record_lighting(rs, st);
    if (render(rs, st, colour, &render_ms)) return -1;
    for (int k = 0; k < DYNEM_ACQUIRE_STAGE_COUNT; ++k) add_sample(&rs->rows[k], st->stage_ms[k]);
    if (st->accepted) add_sample(&rs->rows[ROW_SH], sh_ms);
    if (render_ms > 0) add_sample(&rs->rows[ROW_RENDER], render_ms);
    add_sample(&rs->rows[ROW_TOTAL], pipeline_ms + render_ms);
    rs->last_sh_ms = sh_ms, rs->last_render_ms = render_ms;
    return 0;
}

int replay_stages_frame(replay_stages* rs, const dynem_colour_frame* colour, const dynem_depth_frame* depth,
                        dynem_frame_stats* st)
{
    return run_frame(rs, colour, depth, NULL, st);
}

int replay_stages_frame_image(replay_stages* rs, const dynem_colour_frame* colour, const dynem_depth_image* image,
                              dynem_frame_stats* st)
{
    return run_frame(rs, colour, NULL, image, st);
}

void replay_stages_last_ms(const replay_stages* rs, double* sh_ms, double* render_ms)
{
    *sh_ms = rs->last_sh_ms, *render_ms = rs->last_render_ms;
}

static int write_json(const char* dir, const char* name, cJSON* root)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    char* text = cJSON_Print(root);
    FILE* f = fopen(path, "w");
    int ok = f && text && fputs(text, f) >= 0;
    if (f && fclose(f)) ok = 0;
    free(text);
    if (!ok) fprintf(stderr, "dynem replay: cannot write %s\n", path);
    return ok ? 0 : -1;
}

static int write_timings(replay_stages* rs)
{
    cJSON* root = cJSON_CreateObject();
    cJSON* rows = cJSON_AddArrayToObject(root, "stages");
    printf("\n%-42s %12s %9s %6s\n", "process (per depth frame)", "median ms", "p99 ms", "n");
    for (int r = 0; r < ROW_COUNT; ++r) {
        samples* s = &rs->rows[r]; /* nearest-rank p99: the largest sample below 100 frames */
        double m = dynem_bench_median(s->v, s->n), p = dynem_bench_quantile(s->v, s->n, 0.99);
        cJSON* o = cJSON_CreateObject();
        cJSON_AddStringToObject(o, "stage", r < DYNEM_SESSION_STAGE_COUNT ? dynem_session_stage_name(r)
                                            : r == ROW_RENDER ? "render" : "total");
        cJSON_AddStringToObject(o, "label", row_labels[r]);
        if (rs->rows[r].n) cJSON_AddNumberToObject(o, "median_ms", m), cJSON_AddNumberToObject(o, "p99_ms", p);
        cJSON_AddNumberToObject(o, "n", rs->rows[r].n);
        cJSON_AddItemToArray(rows, o);
        if (rs->rows[r].n) printf("%-42s %12.3f %9.3f %6d\n", row_labels[r], m, p, rs->rows[r].n);
        else printf("%-42s %12s %9s %6d\n", row_labels[r], "-", "-", 0);
    }
    printf("(* only while the EM is recorded: accepted frames)\n");
    cJSON_AddNumberToObject(root, "rendered_frames", rs->rendered);
    int rc = write_json(rs->o.out_dir, "timings.json", root);
    cJSON_Delete(root);
    return rc;
}

int replay_stages_close(replay_stages* rs, int write)
{
    if (!rs) return 0;
    int rc = 0;
    if (write && rs->o.out_dir) {
        cJSON* l = cJSON_CreateObject();
        cJSON_AddNumberToObject(l, "bands", rs->bands);
        /* coeffs are in the gravity-aligned frame: a world direction d is lit at
         * world_to_lighting · d (row-major 3×3) */
        float r[9];
        dynem_up_rotation(rs->o.up, r); /* checked when the session was made */
        const float plus_y[3] = {0, 1, 0}, *up = rs->o.up[0] || rs->o.up[1] || rs->o.up[2] ? rs->o.up : plus_y;
        cJSON_AddItemToObject(l, "up", float_array(up, 3));
        cJSON_AddItemToObject(l, "world_to_lighting", float_array(r, 9));
        /* what lit the directions never seen (the policy the session resolved) */
        const char* unseen = dynem_sh_unseen_name(rs->lighting.unseen ? rs->lighting.unseen : rs->o.unseen);
        cJSON_AddStringToObject(l, "unseen", unseen ? unseen : "?");
        cJSON_AddItemToObject(l, "frames", rs->lighting_frames);
        rs->lighting_frames = NULL;
        rc |= write_json(rs->o.out_dir, "lighting.json", l);
        cJSON_Delete(l);
        cJSON* e = cJSON_CreateObject();
        cJSON_AddItemToObject(e, "layout", engine_lighting_layout());
        cJSON_AddItemToObject(e, "frames", rs->engine_frames);
        rs->engine_frames = NULL;
        rc |= write_json(rs->o.out_dir, "engine-lighting.json", e);
        cJSON_Delete(e);
        rc |= write_timings(rs);
        if (rs->sheet_count) {
            char path[4096], err[512];
            snprintf(path, sizeof path, "%s/contact-sheet.png", rs->o.out_dir);
            if (dynem_contact_sheet_write(path, (const uint8_t* const*)rs->sheet, rs->sheet_count, rs->frame_w,
                                          rs->frame_h, NULL, err, sizeof err))
                fprintf(stderr, "dynem replay: %s\n", err), rc = -1;
        }
    }
    cJSON_Delete(rs->lighting_frames);
    cJSON_Delete(rs->engine_frames);
    for (int r = 0; r < ROW_COUNT; ++r) free(rs->rows[r].v);
    for (int i = 0; i < rs->sheet_count; ++i) free(rs->sheet[i]);
    dynem_render_session_close(rs->session);
    dynem_session_destroy(rs->pipeline);
    free(rs->background), free(rs->frame);
    free(rs);
    return rc ? -1 : 0;
}
