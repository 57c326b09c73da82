/* replay_stages.h — what `dynem replay` does after acquisition on each depth frame:
 * SH lighting (incremental projection of the EM), optional rendering of a baked asset
 * over the camera image, and the per-stage timing table (the paper's Table 1).
 *
 *   replay_stages* rs;  replay_stages_open(&opts, &rs);
 *   per depth frame:    replay_stages_frame(rs, acq, &stats, &colour_frame, acquire_ms);
 *   at the end:         replay_stages_close(rs);   // writes lighting.json, timings.json, ...
 */
#ifndef DYNEM_REPLAY_STAGES_H
#define DYNEM_REPLAY_STAGES_H

#include "dynem/acquire.h"

typedef struct replay_options {
    const char* out_dir;     /* NULL: write nothing (the bench) */
    int bands;               /* SH bands for lighting.json; 0 = 5 */
    const char* mesh;        /* baked .glb to render, or NULL (no rendering) */
    const char* procedural;  /* or a procedural asset ("blob", "sphere"; render_tool.h) */
    double band_tolerance;   /* > 0: shade with the fewest bands within this irradiance error */
    const float* object_at;  /* world point for the bottom centre of the object's bounds;
                                NULL = bounds centre at the EM origin */
    int sheet_frames;        /* frames on the contact sheet (those showing the object); 0 = 12 */
} replay_options;

typedef struct replay_stages replay_stages;

int replay_stages_open(const replay_options* opts, replay_stages** out);
/* After each depth frame (accepted or not). 0, or -1 with a message on stderr. */
int replay_stages_frame(replay_stages* rs, dynem_acquirer* acq, const dynem_frame_stats* st,
                        const dynem_colour_frame* colour, double acquire_ms);
/* Milliseconds of the last frame's SH update and render (0 when not run). */
void replay_stages_last_ms(const replay_stages* rs, double* sh_ms, double* render_ms);
/* Writes lighting.json, engine-lighting.json, timings.json, the contact sheet; prints the
 * timing table; frees rs. Returns 0 or -1. */
int replay_stages_close(replay_stages* rs, int write);

#endif
