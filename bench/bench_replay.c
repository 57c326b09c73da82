/* bench_replay.c — replay.synthetic: the whole pipeline per depth frame as `dynem replay
 * --mesh` runs it (colour + depth pushed to a synchronous dynem_session → stages 1–6 →
 * incremental SH → render over the camera image, read back; tools/replay_stages.c), on
 * the synthetic room with a viewing phase; the object is
 * the procedural ~35k-vertex "blob" with analytic transfer (no bake in the bench).
 * replay.synthetic.render: ms per rendered frame (background upload, plane, object,
 * read-back); replay.synthetic.sh: ms of the SH update per accepted frame. */
#include "bench.h"
#include "headless.h"
#include "replay_stages.h"
#include "synth.h"

#include <stdlib.h>

#define FRAMES 60
#define VIEW_FRAMES 30

DYNEM_BENCH(replay_synthetic, "replay.synthetic")
{
    dynem__synth_desc sd = {.seed = 1, .frames = FRAMES, .view_frames = VIEW_FRAMES};
    dynem__synth* s = dynem__synth_create(&sd);
    dynem__synth_frame* f = calloc(FRAMES, sizeof *f);
    dynem_context* ctx = NULL;
    replay_stages* rs = NULL;
    replay_options ro = {.procedural = "blob"};
    int rendered = 0; /* the sensor simulation is set-up, not pipeline: render all frames first */
    while (s && f && rendered < FRAMES && dynem__synth_frame_alloc(s, &f[rendered]))
        dynem__synth_render(s, rendered, &f[rendered]), rendered++;
    if (rendered < FRAMES || dynem_context_create(NULL, &ctx) || replay_stages_open(&ro, &rs)) {
        dynem_bench_skip(b, "setup failed (out of memory?)");
        goto done;
    }
    dynem_acquirer_desc ad = {.struct_size = sizeof ad};
    dynem__synth_origin(s, ad.origin);
    if (replay_stages_start(rs, ctx, &ad)) {
        dynem_bench_skip(b, "session creation failed");
        goto done;
    }
    dynem_bench_param(b, "frames", FRAMES);
    dynem_bench_param(b, "view_frames", VIEW_FRAMES);
    dynem_bench_param_str(b, "mesh", "procedural blob, 35k vertices, 5 bands");
    dynem_bench_param_str(b, "gl", dynem_headless_backend());
    dynem_bench_set_reps(b, FRAMES - 4, 4); /* the first frames JIT-compile the shaders */
    int i = 0, failures = 0;
    while (dynem_bench_iterate(b)) {
        dynem_colour_frame c;
        dynem_depth_frame d;
        dynem__synth_colour_desc(s, &f[i], &c);
        dynem__synth_depth_desc(&f[i], &d);
        dynem_frame_stats st = {.struct_size = sizeof st};
        if (replay_stages_frame(rs, &c, &d, &st)) failures++;
        double sh_ms, render_ms;
        replay_stages_last_ms(rs, &sh_ms, &render_ms);
        if (i >= 4) {
            if (render_ms > 0) dynem_bench_sample(b, "replay.synthetic.render", render_ms);
            if (st.accepted) dynem_bench_sample(b, "replay.synthetic.sh", sh_ms);
        }
        i++;
    }
    dynem_bench_error(b, "failures", failures);
done:
    replay_stages_close(rs, 0);
    dynem_context_destroy(ctx);
    for (int k = 0; f && k < rendered; ++k) dynem__synth_frame_free(&f[k]);
    free(f);
    dynem__synth_destroy(s);
}
