/* bench_sources.c — the pipeline entries' frame sequences (bench_sources.h). */
#include "bench_sources.h"

#include "bench.h"

#include <stdlib.h>
#include <string.h>

int dynem_bench_source_synth(dynem_bench_source* q, int frames, int view_frames, int depth_w, int depth_h,
                             int colour_w, int colour_h)
{
    dynem__synth_desc sd = {.seed = 1, .frames = frames, .view_frames = view_frames, .depth_width = depth_w,
                            .depth_height = depth_h, .colour_width = colour_w, .colour_height = colour_h};
    q->frames = frames;
    if (!(q->s = dynem__synth_create(&sd))) return 0;
    dynem__synth_sizes(q->s, NULL, &q->depth_w, &q->depth_h, NULL, NULL);
    return q->have_f = dynem__synth_frame_alloc(q->s, &q->f);
}

int dynem_bench_source_scenes(dynem_bench_source* q, int first, int frames)
{
    if (dynem__scenes_dir(dynem_bench_data_dir(), q->dir, sizeof q->dir) || dynem__scenes_intrinsics(q->dir, q->K))
        return 0;
    q->first = first, q->frames = frames, q->depth_w = 640, q->depth_h = 480;
    return (q->points = malloc(sizeof(float) * 4 * 640 * 480)) != NULL;
}

void dynem_bench_source_free(dynem_bench_source* q)
{
    if (q->have_f) dynem__synth_frame_free(&q->f);
    dynem__synth_destroy(q->s);
    if (q->have_raw) dynem__scenes_free(&q->raw);
    free(q->points);
}

static void pinhole(dynem_camera* cam, int w, int h, const float K[4], const float pose[16])
{
    *cam = (dynem_camera){.width = w, .height = h, .intrinsics = {.fx = K[0], .fy = K[1], .cx = K[2], .cy = K[3]}};
    memcpy(cam->pose, pose, 16 * sizeof *pose);
}

int dynem_bench_source_frame(dynem_bench_source* q, int i, dynem_colour_frame* c, dynem_depth_frame* d)
{
    if (q->s) {
        dynem__synth_render(q->s, i, &q->f);
        dynem__synth_colour_desc(q->s, &q->f, c);
        dynem__synth_depth_desc(&q->f, d);
        return 1;
    }
    if (q->have_raw) dynem__scenes_free(&q->raw), q->have_raw = 0;
    if (dynem__scenes_load(q->dir, q->first + i, &q->raw)) return 0;
    q->have_raw = 1;
    if (q->raw.width != 640 || q->raw.height != 480) return 0;
    uint32_t n = 0;
    dynem__scenes_points(&q->raw, q->K, 1, q->points, &n);
    *c = (dynem_colour_frame){.struct_size = sizeof *c, .format = DYNEM_PIXEL_RGBA8, .planes = {q->raw.rgba},
                              .timestamp = q->raw.timestamp};
    pinhole(&c->camera, q->raw.colour_width, q->raw.colour_height, q->K, q->raw.pose);
    *d = (dynem_depth_frame){.struct_size = sizeof *d, .points = q->points, .point_count = n,
                             .timestamp = q->raw.timestamp};
    pinhole(&d->camera, 640, 480, q->K, q->raw.pose);
    return 1;
}

int dynem_bench_source_origin(dynem_bench_source* q, float origin[3])
{
    if (q->s) {
        dynem__synth_origin(q->s, origin);
        return 1;
    }
    dynem__scenes_frame f; /* 1 m in front of the first camera, as `dynem replay` */
    if (dynem__scenes_load(q->dir, q->first, &f)) return 0;
    for (int r = 0; r < 3; ++r) origin[r] = f.pose[12 + r] + f.pose[8 + r];
    dynem__scenes_free(&f);
    return 1;
}
