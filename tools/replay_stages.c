/* replay_stages.c — SH lighting, rendering and timings for `dynem replay` (see the header). */
#include "replay_stages.h"

#include "acquire_internal.h"
#include "bench.h"
#include "dynem/render.h"
#include "dynem/sh.h"
#include "frame_io.h"
#include "render_session.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum { MAX_SHEET = 64 };

/* Timing rows, in pipeline order; the acquisition rows come from the acquirer. */
enum { ROW_ACQ0 = 0, ROW_SH = DYNEM__STAGE_COUNT, ROW_RENDER, ROW_TOTAL, ROW_COUNT };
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
    dynem_sh_projector* projector;
    float (*coeffs)[3];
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
    float centre[3];         /* object-space bounding-box centre */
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

static int cmp_double(const void* a, const void* b)
{
    double x = *(const double*)a, y = *(const double*)b;
    return (x > y) - (x < y);
}

static double median(samples* s)
{
    if (!s->n) return NAN;
    qsort(s->v, (size_t)s->n, sizeof(double), cmp_double);
    return s->n % 2 ? s->v[s->n / 2] : 0.5 * (s->v[s->n / 2 - 1] + s->v[s->n / 2]);
}

static cJSON* float_array(const float* v, int n)
{
    cJSON* a = cJSON_CreateArray();
    for (int i = 0; i < n; ++i) cJSON_AddItemToArray(a, cJSON_CreateNumber(v[i]));
    return a;
}

/* Places the asset's bounding-box centre at the EM origin (the lighting is the radiance
 * seen from that point, so that is where it is exact), or its bottom centre at
 * --object-at (standing on a surface near the origin). */
static void place_at_origin(replay_stages* rs, const float origin[3])
{
    dynem_render_asset_info info = dynem_render_session_info(rs->session);
    memset(rs->model, 0, sizeof rs->model);
    rs->model[0] = rs->model[5] = rs->model[10] = rs->model[15] = 1;
    for (int k = 0; k < 3; ++k) {
        rs->centre[k] = 0.5f * (info.bounds_min[k] + info.bounds_max[k]);
        rs->model[12 + k] = origin[k] - rs->centre[k];
    }
    if (rs->o.object_at)
        for (int k = 0; k < 3; ++k)
            rs->model[12 + k] = rs->o.object_at[k] - (k == 1 ? info.bounds_min[1] : rs->centre[k]);
}

int replay_stages_open(const replay_options* opts, replay_stages** out)
{
    replay_stages* rs = calloc(1, sizeof *rs);
    if (!rs) return -1;
    rs->o = *opts;
    rs->bands = opts->bands ? opts->bands : 5;
    rs->coeffs = calloc((size_t)rs->bands * rs->bands, sizeof *rs->coeffs);
    rs->lighting_frames = cJSON_CreateArray();
    rs->engine_frames = cJSON_CreateArray();
    if (!rs->coeffs) return replay_stages_close(rs, 0), -1;
    *out = rs;
    return 0;
}

/* Lighting for this frame: a full projection the first time the EM has data, then an
 * O(changed texels) update per accepted frame; rejected frames keep the lighting. */
static int update_lighting(replay_stages* rs, dynem_acquirer* acq, const dynem_frame_stats* st, double* ms)
{
    dynem_em_view em;
    if (dynem_acquirer_em(acq, &em) != DYNEM_OK) return -1;
    *ms = 0;
    if (!st->accepted || em.known_count == 0) return 0;
    double t0 = dynem_bench_now_ms();
    dynem_status s;
    if (!rs->projector) {
        dynem_sh_projector_desc d = {.struct_size = sizeof d, .width = em.width, .height = em.height,
                                     .bands = rs->bands, .incremental = 1};
        if ((s = dynem_sh_projector_create(&d, &rs->projector)) == DYNEM_OK)
            s = dynem_sh_projector_project(rs->projector, em.colour, em.known, rs->coeffs);
    } else {
        uint32_t n = 0;
        const uint32_t* changed = NULL;
        if ((s = dynem_acquirer_changed_texels(acq, &changed, &n)) == DYNEM_OK)
            s = dynem_sh_projector_update(rs->projector, em.colour, em.known, changed, n, rs->coeffs);
    }
    if (s != DYNEM_OK) {
        fprintf(stderr, "dynem replay: SH: %s\n", dynem_last_error());
        return -1;
    }
    *ms = dynem_bench_now_ms() - t0;
    rs->have_lighting = 1;
    return 0;
}

static void record_lighting(replay_stages* rs, const dynem_frame_stats* st)
{
    int n = rs->bands * rs->bands;
    cJSON* f = cJSON_CreateObject();
    cJSON_AddNumberToObject(f, "index", st->index);
    cJSON_AddBoolToObject(f, "accepted", st->accepted);
    cJSON_AddNumberToObject(f, "mse", st->mse);
    cJSON_AddItemToObject(f, "correction", float_array(st->correction, 16));
    cJSON* c = cJSON_AddArrayToObject(f, "coeffs");
    for (int i = 0; i < n; ++i) cJSON_AddItemToArray(c, float_array(rs->coeffs[i], 3));
    cJSON_AddItemToArray(rs->lighting_frames, f);

    cJSON* e = cJSON_CreateObject();
    cJSON_AddNumberToObject(e, "index", st->index);
    float l2[3][9], dir[3], rgb[3];
    if (rs->bands >= 2 && dynem_sh_to_unity_l2(rs->bands, (const float(*)[3])rs->coeffs, l2, NULL) == DYNEM_OK) {
        cJSON* a = cJSON_AddArrayToObject(e, "unity_l2");
        for (int ch = 0; ch < 3; ++ch) cJSON_AddItemToArray(a, float_array(l2[ch], 9));
    }
    if (rs->bands >= 2 && dynem_sh_dominant_light(rs->bands, (const float(*)[3])rs->coeffs, dir, rgb) == DYNEM_OK) {
        cJSON* d = cJSON_AddObjectToObject(e, "dominant_light");
        cJSON_AddItemToObject(d, "direction", float_array(dir, 3));
        cJSON_AddItemToObject(d, "colour", float_array(rgb, 3));
    }
    cJSON_AddItemToArray(rs->engine_frames, e);
}

static void nv21_to_rgba(const dynem_colour_frame* c, uint8_t* out)
{
    int ys = c->strides[0] ? c->strides[0] : c->width, vs = c->strides[1] ? c->strides[1] : c->width;
    for (int y = 0; y < c->height; ++y)
        for (int x = 0; x < c->width; ++x) {
            const uint8_t* vu = c->planes[1] + (size_t)(y / 2) * vs + (x & ~1);
            float rgb[3];
            dynem__yuv_to_rgb(c->planes[0][(size_t)y * ys + x], vu[1], vu[0], rgb);
            uint8_t* p = out + 4 * ((size_t)y * c->width + x);
            for (int k = 0; k < 3; ++k) p[k] = (uint8_t)lrintf(fminf(fmaxf(rgb[k], 0), 255));
            p[3] = 255;
        }
}

static void copy_rgba(const dynem_colour_frame* c, uint8_t* out)
{
    int s = c->strides[0] ? c->strides[0] : 4 * c->width;
    for (int y = 0; y < c->height; ++y) memcpy(out + (size_t)y * 4 * c->width, c->planes[0] + (size_t)y * s, 4 * (size_t)c->width);
}

static int open_session(replay_stages* rs, dynem_acquirer* acq, const dynem_colour_frame* c)
{
    char err[512];
    dynem_render_session_desc d = {.asset = rs->o.mesh, .procedural = rs->o.procedural,
                                   .width = (uint32_t)c->width, .height = (uint32_t)c->height};
    if (dynem_render_session_open(&d, &rs->session, err, sizeof err)) {
        fprintf(stderr, "dynem replay: --mesh %s: %s\n", rs->o.mesh ? rs->o.mesh : rs->o.procedural, err);
        return -1;
    }
    rs->frame_w = c->width, rs->frame_h = c->height;
    size_t bytes = (size_t)c->width * c->height * 4;
    rs->background = malloc(bytes);
    rs->frame = malloc(bytes);
    if (!rs->background || !rs->frame) return -1;
    dynem_em_view em;
    dynem_acquirer_em(acq, &em);
    place_at_origin(rs, em.origin);
    if (rs->o.out_dir)
        printf("dynem replay: rendering %s on %s\n", rs->o.mesh, dynem_render_session_gl_info(rs->session));
    return 0;
}

/* Whether the object's centre (the EM origin) lands in the camera image, in front. */
static int object_in_view(const replay_stages* rs, const dynem_colour_frame* c)
{
    const float* P = c->pose; /* camera-to-world, column-major: columns are the axes */
    float d[3] = {rs->model[12] + rs->centre[0] - P[12], rs->model[13] + rs->centre[1] - P[13],
                  rs->model[14] + rs->centre[2] - P[14]};
    float x = d[0] * P[0] + d[1] * P[1] + d[2] * P[2], y = d[0] * P[4] + d[1] * P[5] + d[2] * P[6];
    float z = d[0] * P[8] + d[1] * P[9] + d[2] * P[10];
    if (!(z > 0.05f)) return 0;
    float u = c->intrinsics.fx * x / z + c->intrinsics.cx, v = c->intrinsics.fy * y / z + c->intrinsics.cy;
    return u >= 0 && v >= 0 && u < c->width && v < c->height;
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

static int render(replay_stages* rs, dynem_acquirer* acq, const dynem_frame_stats* st, const dynem_colour_frame* c,
                  double* ms)
{
    *ms = 0;
    if ((!rs->o.mesh && !rs->o.procedural) || !rs->have_lighting) return 0;
    if (!rs->session && open_session(rs, acq, c)) return -1;
    if (c->width != rs->frame_w || c->height != rs->frame_h) {
        fprintf(stderr, "dynem replay: colour frame size changed (%dx%d)\n", c->width, c->height);
        return -1;
    }
    double t0 = dynem_bench_now_ms();
    if (c->format == DYNEM_PIXEL_NV21) nv21_to_rgba(c, rs->background);
    else copy_rgba(c, rs->background);
    dynem_render_frame_desc d = {.struct_size = sizeof d, .background_rgba8 = rs->background,
                                 .background_width = (uint32_t)c->width, .background_height = (uint32_t)c->height,
                                 .sh_bands = rs->bands, .sh = &rs->coeffs[0][0]};
    /* The virtual camera is the colour camera's pinhole (its lens distortion is not
     * applied to the virtual object). */
    d.camera = (dynem_render_camera){.fx = c->intrinsics.fx, .fy = c->intrinsics.fy, .cx = c->intrinsics.cx,
                                     .cy = c->intrinsics.cy, .width = (uint32_t)c->width,
                                     .height = (uint32_t)c->height};
    memcpy(d.camera.pose, c->pose, sizeof d.camera.pose);
    memcpy(d.model, rs->model, sizeof d.model);
    if (dynem_render_correction_from_affine(st->correction, d.correction) != DYNEM_OK) {
        fprintf(stderr, "dynem replay: correction: %s\n", dynem_last_error());
        return -1;
    }
    if (rs->o.band_tolerance > 0) {
        int b = rs->bands;
        if (dynem_sh_bands_for_tolerance(rs->bands, (const float(*)[3])rs->coeffs, rs->o.band_tolerance, &b, NULL) ==
            DYNEM_OK)
            d.shade_bands = b;
    }
    char err[512];
    if (dynem_render_session_frame(rs->session, &d, rs->frame, err, sizeof err)) {
        fprintf(stderr, "dynem replay: render: %s\n", err);
        return -1;
    }
    *ms = dynem_bench_now_ms() - t0;
    rs->rendered++;
    return write_frame(rs, st->index, object_in_view(rs, c));
}

int replay_stages_frame(replay_stages* rs, dynem_acquirer* acq, const dynem_frame_stats* st,
                        const dynem_colour_frame* colour, double acquire_ms)
{
    double stage_ms[DYNEM__STAGE_COUNT], sh_ms = 0, render_ms = 0;
    dynem__acquirer_stage_ms(acq, stage_ms);
    if (update_lighting(rs, acq, st, &sh_ms)) return -1;
    record_lighting(rs, st);
    if (render(rs, acq, st, colour, &render_ms)) return -1;
    for (int k = 0; k < DYNEM__STAGE_COUNT; ++k) add_sample(&rs->rows[ROW_ACQ0 + k], stage_ms[k]);
    if (st->accepted) add_sample(&rs->rows[ROW_SH], sh_ms);
    if (render_ms > 0) add_sample(&rs->rows[ROW_RENDER], render_ms);
    add_sample(&rs->rows[ROW_TOTAL], acquire_ms + sh_ms + render_ms);
    rs->last_sh_ms = sh_ms, rs->last_render_ms = render_ms;
    return 0;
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
    printf("\n%-42s %12s %6s\n", "process (median per depth frame)", "elapsed ms", "n");
    for (int r = 0; r < ROW_COUNT; ++r) {
        double m = median(&rs->rows[r]);
        cJSON* o = cJSON_CreateObject();
        cJSON_AddStringToObject(o, "stage", r < DYNEM__STAGE_COUNT ? dynem__stage_names[r]
                                            : r == ROW_SH ? "sh" : r == ROW_RENDER ? "render" : "total");
        cJSON_AddStringToObject(o, "label", row_labels[r]);
        if (rs->rows[r].n) cJSON_AddNumberToObject(o, "median_ms", m);
        cJSON_AddNumberToObject(o, "n", rs->rows[r].n);
        cJSON_AddItemToArray(rows, o);
        if (rs->rows[r].n) printf("%-42s %12.3f %6d\n", row_labels[r], m, rs->rows[r].n);
        else printf("%-42s %12s %6d\n", row_labels[r], "-", 0);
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
        cJSON_AddItemToObject(l, "frames", rs->lighting_frames);
        rs->lighting_frames = NULL;
        rc |= write_json(rs->o.out_dir, "lighting.json", l);
        cJSON_Delete(l);
        cJSON* e = cJSON_CreateObject();
        cJSON_AddStringToObject(e, "layout", "Unity SphericalHarmonicsL2 sh[channel][9] (dynem_sh_to_unity_l2)");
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
    dynem_sh_projector_destroy(rs->projector);
    free(rs->background), free(rs->frame), free(rs->coeffs);
    free(rs);
    return rc ? -1 : 0;
}
