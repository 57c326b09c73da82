/* replay_stages.h — the pipeline of `dynem replay` per frame pair, driven through the
 * public session (dynem/session.h, synchronous mode): acquisition and SH lighting in the
 * library, then optional rendering of a baked asset over the camera image, and the
 * per-stage timing table (the paper's Table 1) from the session's stage times.
 *
 *   replay_stages* rs;  replay_stages_open(&opts, &rs);
 *   at the first frame: replay_stages_start(rs, ctx, &acquirer_desc);
 *   per frame pair:     replay_stages_frame(rs, &colour, &depth, &stats);   // points
 *                  or   replay_stages_frame_image(rs, &colour, &image, &stats);  // a depth image
 *   at the end:         replay_stages_close(rs, 1);   // writes lighting.json, timings.json, ...
 */
#ifndef DYNEM_REPLAY_STAGES_H
#define DYNEM_REPLAY_STAGES_H

#include "dynem/session.h"

typedef struct replay_options {
    const char* out_dir;     /* NULL: write nothing (the bench) */
    int bands;               /* SH bands for lighting.json; 0 = 5 */
    const char* mesh;        /* baked .glb to render, or NULL (no rendering) */
    const char* procedural;  /* or a procedural asset ("blob", "sphere"; render_tool.h) */
    double band_tolerance;   /* > 0: shade with the fewest bands within this irradiance error */
    const float* object_at;  /* world point for the bottom centre of the object's bounds;
                                NULL = bounds centre at the EM origin */
    int sheet_frames;        /* frames on the contact sheet (those showing the object); 0 = 12 */
    float up[3];             /* the world's up direction in the poses' frame (resolved: never
                                "auto"); 0,0,0 = +Y. Goes to the session desc; the object
                                stands upright along it */
    float object_scale;      /* uniform scale of the asset; 0 = 1 (or from object_size) */
    float object_yaw_deg;    /* rotation about the up axis, degrees */
    const float* object_model; /* the object's model matrix (tools/placement.h: dynem replay
                                  places it at the first frame), or NULL: from object_at,
                                  object_scale, object_yaw_deg and up */
    dynem_sh_unseen unseen;  /* the session's policy for directions never seen; 0 = default */
} replay_options;

typedef struct replay_stages replay_stages;

int replay_stages_open(const replay_options* opts, replay_stages** out);
/* Creates the session (its acquirer from `acquirer`). 0, or -1 with a message on stderr. */
int replay_stages_start(replay_stages* rs, dynem_context* ctx, const dynem_acquirer_desc* acquirer);
/* Pushes one colour + depth frame through the session, then records the lighting and
 * renders. 0 with the depth frame's stats in *st; 1 when the session refused a frame
 * (dynem_last_error(); nothing changed); -1 with a message on stderr. */
int replay_stages_frame(replay_stages* rs, const dynem_colour_frame* colour, const dynem_depth_frame* depth,
                        dynem_frame_stats* st);
/* The same with a depth image (dynem_session_push_depth_image) for the depth frame. */
int replay_stages_frame_image(replay_stages* rs, const dynem_colour_frame* colour, const dynem_depth_image* depth,
                              dynem_frame_stats* st);
/* Loads an acquirer state file into the session (dynem_session_load; after start, before
 * the first frame) or saves one (dynem_session_save). 0, or -1 with a message on stderr
 * (a refused load leaves the session as it was). */
int replay_stages_load_em(replay_stages* rs, const char* path);
int replay_stages_save_em(replay_stages* rs, const char* path);
/* The session's acquirer, for its EM and stats (dynem_session_acquirer). */
const dynem_acquirer* replay_stages_acquirer(const replay_stages* rs);
/* The session itself, for its read-only calls (dynem_session_lighting_get, _stats_get). */
const dynem_session* replay_stages_session(const replay_stages* rs);
/* Milliseconds of the last frame's SH update and render (0 when not run). */
void replay_stages_last_ms(const replay_stages* rs, double* sh_ms, double* render_ms);
/* Writes lighting.json, engine-lighting.json, timings.json, the contact sheet; prints the
 * timing table; frees rs. Returns 0 or -1. */
int replay_stages_close(replay_stages* rs, int write);

#endif
