/* bench_sources.h — the frame sequences the pipeline entries replay, one frame at a time:
 * the synthetic room (tests/support/synth.h) or the 7-Scenes frames of ../shared/data
 * (tests/support/scenes.h: 640×480 points of every pixel + RGBA8 colour, as
 * `dynem replay` reads them). Rendering, decoding and the point cloud happen in
 * dynem_bench_source_frame, outside whatever the caller times. */
#ifndef DYNEM_BENCH_SOURCES_H
#define DYNEM_BENCH_SOURCES_H

#include "dynem/acquire.h"
#include "scenes.h"
#include "synth.h"

typedef struct dynem_bench_source {
    int frames, depth_w, depth_h;
    dynem__synth* s; /* synthetic */
    dynem__synth_frame f;
    int have_f;
    char dir[4096]; /* 7-Scenes */
    int first;
    float K[4];
    dynem__scenes_frame raw;
    int have_raw;
    float* points;
} dynem_bench_source;

/* The synthetic room: seed 1, `frames` frames of which `view_frames` look at the object
 * site; sizes 0 = the synthesiser's defaults. Returns 0 on failure. */
int dynem_bench_source_synth(dynem_bench_source* q, int frames, int view_frames, int depth_w, int depth_h,
                             int colour_w, int colour_h);
/* `frames` 7-Scenes frames from frame `first`; 0 when the data is absent. */
int dynem_bench_source_scenes(dynem_bench_source* q, int first, int frames);
/* Frame i as the acquirer's colour and depth descs, valid until the next call; 0 when it
 * did not load (or is not 640×480). */
int dynem_bench_source_frame(dynem_bench_source* q, int i, dynem_colour_frame* c, dynem_depth_frame* d);
/* The EM origin `dynem replay` uses: the room's object site, or 1 m in front of the first
 * 7-Scenes camera. 0 on failure. */
int dynem_bench_source_origin(dynem_bench_source* q, float origin[3]);
void dynem_bench_source_free(dynem_bench_source* q);

#endif
