/* bad_frames.h — frame sequences held as RGBA8 colour + point clouds, and the bad frames
 * a colour gate must reject, made from good ones in memory (test support: the
 * dynem_testsupport library, for tests/test_mse_gate.c and bench/bench_mse_gate.c).
 *
 *   dynem__gate_seq q;
 *   dynem__gate_seq_synth(&q, 160);                    // or dynem__gate_seq_scenes(&q, dir, 150, 50)
 *   dynem_colour_frame c; dynem_depth_frame d;
 *   dynem__gate_seq_frame(&q, i, DYNEM__BAD_NONE, &c, &d);  // good frame i
 *   dynem__gate_seq_frame(&q, i, DYNEM__BAD_SWAP, &c, &d);  // frame i, another frame's colour
 *   dynem__gate_seq_free(&q);
 *
 * The descs point into the sequence's buffers, valid until the next call. The bad kinds:
 * - POSE_*: both cameras' poses carry a tracking error (pose · [R | t] in the sensor
 *   frame: a rotation about an axis and a shift along another, both from the frame
 *   index): 5 cm + 5°, 10 cm + 10°, 20 cm + 15°.
 * - SWAP: the colour image of the frame n/2 further on (mod n), with frame i's colour pose
 *   and timestamp: a mis-paired colour frame.
 * - EXPOSURE: the lower half of the image at twice the light (linear, re-encoded to sRGB
 *   and clipped at 255), the upper half as it was: an exposure change part-way through
 *   the frame (rolling shutter, a light switched on) that no single colour correction
 *   fits. A global gain is not a bad frame: the colour correction removes it by design.
 * - CLIP: the whole frame at four times the light, clipped: over-exposed. Listed apart
 *   (the gate need not reject it: its unclipped pairs fit one gain, and clipped pairs
 *   and pixels are left out of the fit and of the EM's surface links). */
#ifndef DYNEM_TESTS_BAD_FRAMES_H
#define DYNEM_TESTS_BAD_FRAMES_H

#include "dynem/acquire.h"
#include "scenes.h"
#include "synth.h"

#include <stdint.h>

typedef enum dynem__bad_kind {
    DYNEM__BAD_NONE = 0,
    DYNEM__BAD_POSE_5,
    DYNEM__BAD_POSE_10,
    DYNEM__BAD_POSE_20,
    DYNEM__BAD_SWAP,
    DYNEM__BAD_EXPOSURE,
    DYNEM__BAD_CLIP,
    DYNEM__BAD_COUNT
} dynem__bad_kind;

/* "good", "pose_5cm_5deg", "pose_10cm_10deg", "pose_20cm_15deg", "swap", "exposure_split", "clip" */
const char* dynem__bad_kind_name(dynem__bad_kind kind);

typedef struct dynem__gate_seq {
    int frames;
    int depth_width, depth_height;  /* the acquirer's RGB-D image size for this sequence */
    float origin[3];                /* synthetic: the room's object site; 7-Scenes: 1 m ahead of the first camera */
    dynem__synth* synth;            /* synthetic: rendered on demand */
    dynem__synth_frame sf;
    dynem__scenes_frame* scenes;    /* 7-Scenes: all frames decoded */
    float K[4];
    int step;
    float* points;
    uint8_t* rgba;                  /* the frame's colour, writable (the injections) */
    uint8_t* other;                 /* scratch: the swapped frame's colour */
    int colour_width, colour_height;
} dynem__gate_seq;

/* The synthetic room (synth.h: seed 1, drift on, default sizes), `frames` frames. 0 on
 * success, -1 on failure (out of memory). */
int dynem__gate_seq_synth(dynem__gate_seq* q, int frames);
/* `frames` 7-Scenes frames from frame `first` in dir (scenes.h), every second pixel
 * (320×240, as `dynem replay` takes them). 0, or -1 when a frame does not load. */
int dynem__gate_seq_scenes(dynem__gate_seq* q, const char* dir, int first, int frames);
/* Frame i, good or with the injected fault. 0, or -1 on failure. */
int dynem__gate_seq_frame(dynem__gate_seq* q, int i, dynem__bad_kind kind, dynem_colour_frame* c,
                          dynem_depth_frame* d);
/* Frame i (good or with the fault) submitted to an acquirer, colour then depth; its stats
 * in *st. 0 (DYNEM_OK), or nonzero when the frame could not be made or was refused. */
int dynem__gate_seq_feed(dynem_acquirer* a, dynem__gate_seq* q, int i, dynem__bad_kind kind, dynem_frame_stats* st);
void dynem__gate_seq_free(dynem__gate_seq* q);

/* pose · [R | t]: R a rotation by angle (radians) about a unit axis, t a shift of
 * `shift` metres along another, both chosen from k (deterministic). */
void dynem__bad_pose(float pose[16], float angle, float shift, int k);
/* Rows [y0, y1) of an sRGB RGBA8 image at `gain` times the light (linear), clipped. */
void dynem__bad_exposure(uint8_t* rgba, int width, int y0, int y1, float gain);

#endif
