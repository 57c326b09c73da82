/* bad_frames.c — sequences as RGBA8 + points, and injected bad frames (bad_frames.h). */
#include "bad_frames.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

const char* dynem__bad_kind_name(dynem__bad_kind kind)
{
    static const char* const names[DYNEM__BAD_COUNT] = {"good", "pose_5cm_5deg", "pose_10cm_10deg", "pose_20cm_15deg",
                                                         "swap", "exposure_split", "clip"};
    return (unsigned)kind < DYNEM__BAD_COUNT ? names[kind] : NULL;
}

void dynem__bad_pose(float pose[16], float angle, float shift, int k)
{
    float ax[3] = {sinf(1.3f * k), cosf(0.7f * k), sinf(2.1f * k + 1)};
    float l = sqrtf(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2]);
    for (int i = 0; i < 3; ++i) ax[i] /= l;
    /* the shift's direction: the axis's components rotated (a unit vector, not the axis) */
    const float dir[3] = {ax[1], ax[2], ax[0]};
    const float c = cosf(angle), s = sinf(angle), t = 1 - c;
    const float R[16] = {t * ax[0] * ax[0] + c,         t * ax[0] * ax[1] + s * ax[2], t * ax[0] * ax[2] - s * ax[1], 0,
                         t * ax[0] * ax[1] - s * ax[2], t * ax[1] * ax[1] + c,         t * ax[1] * ax[2] + s * ax[0], 0,
                         t * ax[0] * ax[2] + s * ax[1], t * ax[1] * ax[2] - s * ax[0], t * ax[2] * ax[2] + c,         0,
                         shift * dir[0],                shift * dir[1],                shift * dir[2],                1};
    float P[16];
    for (int col = 0; col < 4; ++col) /* column-major pose · R */
        for (int row = 0; row < 4; ++row) {
            float v = 0;
            for (int m = 0; m < 4; ++m) v += pose[m * 4 + row] * R[col * 4 + m];
            P[col * 4 + row] = v;
        }
    memcpy(pose, P, sizeof P);
}

static float srgb_to_linear(float v)
{
    return v <= 0.04045f ? v / 12.92f : powf((v + 0.055f) / 1.055f, 2.4f);
}

static float linear_to_srgb(float v)
{
    return v <= 0.0031308f ? 12.92f * v : 1.055f * powf(v, 1 / 2.4f) - 0.055f;
}

void dynem__bad_exposure(uint8_t* rgba, int width, int y0, int y1, float gain)
{
    uint8_t lut[256];
    for (int v = 0; v < 256; ++v) {
        float e = linear_to_srgb(fminf(gain * srgb_to_linear(v / 255.0f), 1.0f)) * 255.0f + 0.5f;
        lut[v] = (uint8_t)(e > 255 ? 255 : e);
    }
    for (size_t p = (size_t)y0 * width; p < (size_t)y1 * width; ++p)
        for (int ch = 0; ch < 3; ++ch) rgba[4 * p + ch] = lut[rgba[4 * p + ch]];
}

int dynem__gate_seq_synth(dynem__gate_seq* q, int frames)
{
    memset(q, 0, sizeof *q);
    dynem__synth_desc sd = {.seed = 1, .frames = frames};
    if (!(q->synth = dynem__synth_create(&sd)) || !dynem__synth_frame_alloc(q->synth, &q->sf)) {
        dynem__gate_seq_free(q);
        return -1;
    }
    dynem__synth_sizes(q->synth, &q->frames, &q->depth_width, &q->depth_height, &q->colour_width, &q->colour_height);
    dynem__synth_origin(q->synth, q->origin);
    q->rgba = malloc((size_t)q->colour_width * q->colour_height * 4);
    if (!q->rgba) {
        dynem__gate_seq_free(q);
        return -1;
    }
    return 0;
}

int dynem__gate_seq_scenes(dynem__gate_seq* q, const char* dir, int first, int frames)
{
    memset(q, 0, sizeof *q);
    q->step = 2;
    q->scenes = calloc((size_t)frames, sizeof *q->scenes);
    if (!q->scenes || dynem__scenes_intrinsics(dir, q->K)) {
        dynem__gate_seq_free(q);
        return -1;
    }
    for (; q->frames < frames; q->frames++) {
        dynem__scenes_frame* f = &q->scenes[q->frames];
        if (dynem__scenes_load(dir, first + q->frames, f) || f->width != q->scenes[0].width ||
            f->height != q->scenes[0].height || f->colour_width != q->scenes[0].colour_width ||
            f->colour_height != q->scenes[0].colour_height) {
            dynem__gate_seq_free(q);
            return -1;
        }
    }
    q->depth_width = q->scenes[0].width / q->step, q->depth_height = q->scenes[0].height / q->step;
    q->colour_width = q->scenes[0].colour_width, q->colour_height = q->scenes[0].colour_height;
    for (int r = 0; r < 3; ++r) q->origin[r] = q->scenes[0].pose[12 + r] + q->scenes[0].pose[8 + r];
    q->points = malloc(sizeof(float) * 4 * (size_t)q->depth_width * q->depth_height);
    q->rgba = malloc((size_t)q->colour_width * q->colour_height * 4);
    if (!q->points || !q->rgba) {
        dynem__gate_seq_free(q);
        return -1;
    }
    return 0;
}

void dynem__gate_seq_free(dynem__gate_seq* q)
{
    if (q->synth) dynem__synth_frame_free(&q->sf), dynem__synth_destroy(q->synth);
    for (int i = 0; q->scenes && i < q->frames; ++i) dynem__scenes_free(&q->scenes[i]);
    free(q->scenes);
    free(q->points);
    free(q->rgba);
    memset(q, 0, sizeof *q);
}

static void pinhole(dynem_camera* cam, int w, int h, const float K[4], float scale, const float pose[16])
{
    *cam = (dynem_camera){.width = w, .height = h,
                          .intrinsics = {.fx = K[0] / scale, .fy = K[1] / scale, .cx = K[2] / scale, .cy = K[3] / scale}};
    memcpy(cam->pose, pose, 16 * sizeof *pose);
}

/* Frame i's colour image (of frame `image`: the swap) into q->rgba, and both descs. */
static int load_frame(dynem__gate_seq* q, int i, int image, dynem_colour_frame* c, dynem_depth_frame* d)
{
    const size_t bytes = (size_t)q->colour_width * q->colour_height * 4;
    if (q->synth) {
        dynem_colour_frame nv;
        if (image != i) {
            dynem__synth_render(q->synth, image, &q->sf);
            dynem__synth_colour_desc(q->synth, &q->sf, &nv);
            if (dynem_colour_frame_to_rgba8(&nv, q->rgba) != DYNEM_OK) return -1;
        }
        dynem__synth_render(q->synth, i, &q->sf);
        dynem__synth_colour_desc(q->synth, &q->sf, &nv);
        if (image == i && dynem_colour_frame_to_rgba8(&nv, q->rgba) != DYNEM_OK) return -1;
        dynem__synth_depth_desc(&q->sf, d);
        *c = nv;
        c->format = DYNEM_PIXEL_RGBA8;
        memset(c->planes, 0, sizeof c->planes);
        memset(c->strides, 0, sizeof c->strides);
        c->planes[0] = q->rgba;
        return 0;
    }
    const dynem__scenes_frame* f = &q->scenes[i];
    memcpy(q->rgba, q->scenes[image].rgba, bytes);
    uint32_t n = 0;
    dynem__scenes_points(f, q->K, q->step, q->points, &n);
    *c = (dynem_colour_frame){.struct_size = sizeof *c, .format = DYNEM_PIXEL_RGBA8, .planes = {q->rgba},
                              .timestamp = f->timestamp};
    pinhole(&c->camera, q->colour_width, q->colour_height, q->K, 1, f->pose);
    *d = (dynem_depth_frame){.struct_size = sizeof *d, .points = q->points, .point_count = n, .timestamp = f->timestamp};
    pinhole(&d->camera, q->depth_width, q->depth_height, q->K, (float)q->step, f->pose);
    return 0;
}

int dynem__gate_seq_frame(dynem__gate_seq* q, int i, dynem__bad_kind kind, dynem_colour_frame* c, dynem_depth_frame* d)
{
    if (i < 0 || i >= q->frames || (unsigned)kind >= DYNEM__BAD_COUNT) return -1;
    const int image = kind == DYNEM__BAD_SWAP ? (i + q->frames / 2) % q->frames : i;
    if (load_frame(q, i, image, c, d)) return -1;
    static const float pose_error[3][2] = {{0.05f, 5}, {0.10f, 10}, {0.20f, 15}}; /* metres, degrees */
    switch (kind) {
    case DYNEM__BAD_POSE_5:
    case DYNEM__BAD_POSE_10:
    case DYNEM__BAD_POSE_20: {
        const float* e = pose_error[kind - DYNEM__BAD_POSE_5];
        dynem__bad_pose(d->camera.pose, e[1] * 3.14159265f / 180, e[0], i);
        dynem__bad_pose(c->camera.pose, e[1] * 3.14159265f / 180, e[0], i);
        break;
    }
    case DYNEM__BAD_EXPOSURE:
        dynem__bad_exposure(q->rgba, q->colour_width, q->colour_height / 2, q->colour_height, 2.0f);
        break;
    case DYNEM__BAD_CLIP:
        dynem__bad_exposure(q->rgba, q->colour_width, 0, q->colour_height, 4.0f);
        break;
    default:
        break;
    }
    return 0;
}

int dynem__gate_seq_feed(dynem_acquirer* a, dynem__gate_seq* q, int i, dynem__bad_kind kind, dynem_frame_stats* st)
{
    dynem_colour_frame c;
    dynem_depth_frame d;
    *st = (dynem_frame_stats){.struct_size = sizeof *st};
    if (dynem__gate_seq_frame(q, i, kind, &c, &d) || dynem_acquirer_submit_colour(a, &c) ||
        dynem_acquirer_submit_depth(a, &d))
        return -1;
    return dynem_acquirer_last_stats(a, st);
}
