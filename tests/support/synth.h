/* synth.h — a deterministic synthetic RGB-D sequence with ground truth (test support: the
 * dynem_testsupport library, used by `dynem synth`, the acquisition tests and the bench).
 *
 * Scene (world metres, +Y up): a 4 × 2.6 × 5 m room (x ∈ [−2, 2], y ∈ [0, 2.6],
 * z ∈ [−2.5, 2.5]) with smoothly patterned Lambertian walls, floor and ceiling, a table
 * (box, top at y = 0.75), three coloured panels (red, green, blue) standing on it around
 * the object site, an emissive ceiling light (over-exposes), and a light-emitting
 * "screen" on the +Z wall (across the EM seam) whose depth the ToF sensor cannot measure
 * (confidence 0.1–0.3, very noisy: hole filling supplies it). The EM origin (object site) is 10 cm above the table centre.
 * Camera path: the device circles 20 cm around the origin looking outward, two yaw
 * turns with pitch oscillating ±65°, 5 Hz depth. Depth: ToF-like, σ = 1.5 mm + 2 mm·z²
 * along the ray, range 0.15–4.5 m, 2 % dropouts, low confidence at grazing angles.
 * Colour: its own intrinsics (5-coefficient distortion) and extrinsics (4 cm baseline,
 * 1° yaw), simulated auto-exposure (toward a mean level, smoothed) and white-balance
 * drift, clipping, sRGB encoding, 8-bit quantisation, NV21 (4:2:0, full-range BT.601). */
#ifndef DYNEM_SYNTH_H
#define DYNEM_SYNTH_H

#include "dynem/acquire.h"

#include <stdbool.h>
#include <stdint.h>

typedef struct dynem__synth_desc {
    uint32_t seed;
    int frames;                 /* 0 = 240 */
    int depth_width, depth_height;   /* 0 = 224 × 172 */
    int colour_width, colour_height; /* 0 = 320 × 240 (even) */
    bool no_drift;              /* exposure 1, white balance 1 */
    int view_frames;            /* of `frames`, the last ones: the device steps back and
                                   orbits the object site at 0.65 m, looking at it (where an
                                   AR user watches the virtual object); 0 = none */
} dynem__synth_desc;

typedef struct dynem__synth dynem__synth;

typedef struct dynem__synth_frame {
    float* points;              /* depth_width·depth_height·4 capacity */
    uint32_t point_count;
    float depth_pose[16];
    dynem_intrinsics depth_k;
    double depth_time;
    uint8_t* nv21;              /* colour_width·colour_height·3/2 capacity (Y then VU) */
    float colour_pose[16];
    dynem_intrinsics colour_k;
    double colour_time;
    float exposure, wb[3];      /* applied: camera value = exposure · wb ⊙ radiance */
} dynem__synth_frame;

dynem__synth* dynem__synth_create(const dynem__synth_desc* desc);
void dynem__synth_destroy(dynem__synth* s);
void dynem__synth_sizes(const dynem__synth* s, int* frames, int* dw, int* dh, int* cw, int* ch);
void dynem__synth_origin(const dynem__synth* s, float origin[3]);
/* Allocates the frame buffers for this sequence (free with dynem__synth_frame_free). */
bool dynem__synth_frame_alloc(const dynem__synth* s, dynem__synth_frame* f);
void dynem__synth_frame_free(dynem__synth_frame* f);
/* Renders frame i (deterministic from seed and i, any order). */
void dynem__synth_render(const dynem__synth* s, int i, dynem__synth_frame* f);
/* True radiance (scene-linear, 3 per texel) and range from the origin of every texel of
 * a W×H equirect map at origin; either output may be NULL. */
void dynem__synth_ground_truth(const dynem__synth* s, const float origin[3], int W, int H, float* radiance,
                               float* depth);
/* Radiance and range along one ray (false: no hit). Exposed for tests. */
bool dynem__synth_cast(const dynem__synth* s, const float o[3], const float d[3], float radiance[3], float* t,
                       float* confidence_scale);
/* Fills a colour frame / depth frame desc pointing into f. */
void dynem__synth_depth_desc(const dynem__synth_frame* f, dynem_depth_frame* d);
void dynem__synth_colour_desc(const dynem__synth* s, const dynem__synth_frame* f, dynem_colour_frame* c);


/* EM quality against the ground truth, on every stride-th texel in u and v.
 * seen: the texel's true surface point lies in the depth frustum (range 0.15–4.5 m) and
 * in the colour image of one of the first `frames` frames, visible from both cameras.
 * coverage = known ∩ seen / seen. Colour: relative RMS ‖EM − g⊙L‖ / ‖g⊙L‖ over known ∩
 * seen texels, g = the reference frame's exposure·white balance, excluding texels whose
 * reference value clips (any channel > 0.95: the light); "interior" also excludes texels
 * within one texel of a true depth discontinuity (> 3 %). Depth: RMS of EM − true range. */
typedef struct dynem__em_eval {
    uint32_t seen, covered;
    double coverage;
    double colour_rel_rms, colour_rel_rms_interior;
    double depth_rms, depth_rms_interior;
    double wrong_surface;       /* share of covered texels whose depth is off by > 5 cm + 2 % */
    double depth_rms_right_surface; /* depth RMS over the others */
    double colour_rel_rms_right_surface; /* colour error over the others */
    /* right-surface texels away from depth AND colour edges (no 3×3 neighbour whose true
     * radiance differs by > 10 % in a channel): what a texel-sized point sample can get
     * right — at an edge the texel holds one side or the other */
    double colour_rel_rms_smooth;
    /* the same texels (colour_rel_rms's set) against the texel's mean radiance: 4×4
     * stratified rays over the texel's (φ, θ) cell, each clipped at 1 as the sensor clips,
     * instead of the centre ray alone. An EM texel stands for the radiance over its solid
     * angle (what the SH projection integrates), and a sample landing anywhere in the
     * texel is an unbiased estimate of that mean, not of the centre ray's value. */
    double colour_rel_rms_texel_mean;
} dynem__em_eval;
void dynem__synth_evaluate(const dynem__synth* s, const dynem_em_view* em, int frames, int stride,
                           const float ref_gain[3], dynem__em_eval* out);
/* Overrides the exposure / white balance applied to frame i (measurements). */
void dynem__synth_set_gain(dynem__synth* s, int i, float exposure, const float wb[3]);
/* The depth-sensor pose of frame i (no rendering). */
void dynem__synth_pose(const dynem__synth* s, int i, float pose[16]);

#endif
