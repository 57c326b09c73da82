/*
 * dynem/acquire.h — environment acquisition: depth + colour frames and poses to a
 * colour-corrected RGB-D equirect environment map (EM). Paper §4–6.1.
 *
 * Per depth frame (dynem_acquirer_submit_depth), in order, one file each in plugin/:
 *   1. frame.c        RGB-D image at the depth resolution: each point → colour camera →
 *                     distortion + intrinsics → NV21/RGBA sampled at that spot (nearest
 *                     pixel) → sRGB-linearised; placed through the depth intrinsics +
 *                     distortion (closest point wins a pixel). Points with confidence <
 *                     threshold are dropped (the pixel becomes a hole). Points hidden from
 *                     the colour camera by a nearer point (the sensors' baseline) get no
 *                     colour: sampling them would paint the occluder's colour behind it.
 *   2. reliability.c  a pixel is *reliable* when it has confident depth, is well exposed
 *                     (not all RGB < exposure_low, not all > exposure_high) and passes a
 *                     χ² flatness test on its 8 neighbours' depths (Mitsunaga & Nayar).
 *                     A flat pixel then takes the depth of its fitted 3×3 plane (1/3
 *                     of the sensor noise; beyond the paper, see reliability.c).
 *   3. holes.c        holes get the weighted mean depth of the nearest depth-reliable
 *                     (confident + flat) pixel along the 8 directions, w_n = 1 − x_n/w
 *                     (x_n: distance in pixels, w: image width); their colour is then
 *                     sampled at the reconstructed point.
 *   4–5. colour.c     reliable pixels landing on known EM texels whose depths agree to
 *                     pair_depth_diff form the pairs (a channel above exposure_high, in
 *                     the frame or the EM, has no ratio: such pairs are left out). A
 *                     colour correction matrix maps this frame into the reference colour
 *                     space (the first accepted frame). Default model: per-channel gains,
 *                     estimated robustly — the intensity-weighted median ratio r/c, then
 *                     the ratio of sums Σr/Σc over the pairs within a band around it
 *                     (re-centred twice), ridge-pulled toward the previous gains: least
 *                     squares Σcr/Σc² is biased low by the noise in c (errors in
 *                     variables), and each frame is corrected against an EM written by
 *                     earlier corrected frames, so a small bias compounds. Pairs come
 *                     from one pixel in four; pairs sharing one quantised colour (a flat
 *                     region, rounded the same way) count n^(-1/3) each. On the
 *                     synthetic sweep (`dynem bench`, acquire.frame) the gains give
 *                     2.9 % EM colour error against 13 % (3×3) and 17 % (affine), and
 *                     recover a known exposure/WB change to 0.30 % (3×3: 7.7 %, affine:
 *                     9.9 %, acquire.colour_matrix). Exposure and white balance are
 *                     per-channel gains; the 3×3's extra terms fit noise, and least
 *                     squares with noise in c (8 bits, NV21 chroma shared by 2×2 pixels)
 *                     against the small chroma spread of a near-grey scene mixes the
 *                     channels: after 60 frames with no drift at all its diagonal is
 *                     0.96 / 0.98 / 0.94 and its cross terms ~0.02, a desaturation each
 *                     frame inherits from the EM it is fitted against. Taking an 8-bit
 *                     quantisation noise model off the normal equations cuts that drift
 *                     to ~1 % but not the sweep's error (21 %): the chroma noise depends
 *                     on the texture and couples the channels. The 3×3 and affine models
 *                     are least squares ridge-regularised toward the previous accepted
 *                     matrix (degenerate pair sets — few, one colour, saturated — give a
 *                     finite, bounded matrix), refitted on the pairs within 3 RMS of the
 *                     first fit. MSE (of the final matrix over all pairs) above
 *                     mse_threshold: the frame is rejected (not projected) and the
 *                     previous matrix stays current. Fewer than min_pairs pairs (a view
 *                     of new ground, the first frame): the previous matrix is used.
 *   6. envmap.c       neighbouring pixels are linked when they lie on one surface (both
 *                     have depth and colour, their depths agree to 3 % + 1 cm, both or
 *                     neither clip). By default (DYNEM_EM_SPLAT_TRIANGLES) the image is
 *                     drawn as triangles between linked pixels: every texel centre
 *                     inside takes the barycentric blend of the corners' corrected
 *                     colour and range (no gaps; nothing drawn across a depth edge or a
 *                     clip border; a pixel on the near side of a depth step draws with
 *                     its inward neighbour's colour). DYNEM_EM_SPLAT_POINTS (cheaper,
 *                     less accurate) writes the texel of each pixel linked to its 4
 *                     neighbours, and the texel between it and its linked right / lower
 *                     neighbour's, when one texel lies between, gets their mean. Rules
 *                     for each write: trusted sphere (device within trusted_radius of
 *                     the origin): replace; backface (device projects beyond the surface
 *                     on the origin→texel ray): skip; nearer surface (range < stored −
 *                     3σ(range)): replace colour and depth; same surface (within ±3σ):
 *                     replace the colour, average the depth; farther: only when the
 *                     device lies within removal_distance of the ray origin→texel
 *                     (removal: colour and depth replaced, the old surface being gone).
 *
 * CONTRACT (see also dynem/dynem.h)
 * - Frames are validated completely before anything changes: on any failure the EM, the
 *   correction matrix, the colour buffer and the stats are as before the call.
 * - Bad input → DYNEM_ERROR_INVALID_ARGUMENT: NULL pointers with a non-zero count,
 *   non-finite pose / intrinsics / distortion / timestamp, a pose whose bottom row is not
 *   (0 0 0 1) or whose rotation is not orthonormal within 1e-3 (max |RᵀR − I|) with
 *   det > 0 — such poses are REJECTED, not normalised —, any point coordinate or
 *   confidence that is NaN/Inf, confidences outside [0, 1], bad image sizes/strides.
 * - Valid but useless frames return DYNEM_OK and are reported in the stats with
 *   accepted = 0 and an outcome: empty cloud, no colour frame within max_colour_dt,
 *   pose jump > max_pose_jump from the previous depth frame, badly exposed (fewer than
 *   min_exposed_fraction well-exposed pixels: all-black / all-white frames), MSE gate.
 * - Points at z ≤ 0 (behind the sensor or at it, e.g. (0,0,0) "no return" points), or
 *   within 1 mm of the EM origin, are skipped, not errors.
 * - Colour pairing: submit_colour copies the image into a small ring (colour_buffer
 *   frames). submit_depth pairs with the buffered frame nearest in time; if none is
 *   within max_colour_dt the depth frame is skipped (outcome DYNEM_FRAME_NO_COLOUR). A
 *   colour frame that arrives after its depth frame ("late") cannot be used for it: the
 *   host should submit colour first (it usually runs at 30 Hz against depth's 5 Hz).
 * - Pointers returned by dynem_acquirer_em() stay valid until the next call that changes
 *   the acquirer (submit_depth, set_origin, reset, destroy).
 * - Conventions (docs/ARCHITECTURE.md): poses map sensor → world, column-major float[16];
 *   sensor frames OpenCV-style (x right, y down, z forward); pixel centres at integer
 *   coordinates (OpenCV); world +Y up; EM equirect with row 0 = up, column 0 at +Z.
 */
#ifndef DYNEM_ACQUIRE_H
#define DYNEM_ACQUIRE_H

#include "dynem/dynem.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Pinhole + Brown distortion, as Tango / ARCore / OpenCV report it. For a point (X,Y,Z)
 * in the sensor frame: x = X/Z, y = Y/Z, r² = x²+y², radial = 1 + k1 r² + k2 r⁴ + k3 r⁶;
 * 3 coefficients = (k1, k2, k3); 5 coefficients = (k1, k2, p1, p2, k3) with OpenCV's
 * tangential terms; 0 = no distortion. Pixel = (fx·x_d + cx, fy·y_d + cy). */
typedef struct dynem_intrinsics {
    float fx, fy, cx, cy;
    int distortion_count;       /* 0, 3 or 5 */
    float distortion[5];
} dynem_intrinsics;

typedef enum dynem_colour_model {
    DYNEM_COLOUR_MODEL_DEFAULT = 0, /* = DIAGONAL, chosen by measurement (acquire.frame in bench/bench_acquire.c) */
    DYNEM_COLOUR_MODEL_LINEAR3X3,   /* c' = M c */
    DYNEM_COLOUR_MODEL_AFFINE,      /* c' = M c + t */
    DYNEM_COLOUR_MODEL_NONE,        /* no correction: M = I, MSE gate off (for comparisons) */
    DYNEM_COLOUR_MODEL_DIAGONAL     /* c' = diag(g) c: per-channel gains only */
} dynem_colour_model;

/* How the RGB-D image goes into the EM (plugin/envmap.c). */
typedef enum dynem_em_splat {
    DYNEM_EM_SPLAT_DEFAULT = 0, /* = TRIANGLES */
    DYNEM_EM_SPLAT_POINTS,      /* each pixel inside a surface writes its texel (+ one-texel gaps):
                                   acquire.frame.points ~1.3 ms, colour error 3.8 %, coverage 96 % */
    DYNEM_EM_SPLAT_TRIANGLES    /* the image drawn as triangles between linked pixels: every
                                   texel centre inside gets the barycentric blend; acquire.frame
                                   ~1.5 ms, colour error 2.9 %, coverage 99.4 % */
} dynem_em_splat;

typedef struct dynem_acquirer_desc {
    uint32_t struct_size;          /* 0 or sizeof(dynem_acquirer_desc) */
    int depth_width, depth_height; /* RGB-D image size; 0 = 224 × 172 */
    int em_width, em_height;       /* EM size; 0 = 2000 × 1000 (em_width = 2·em_height) */
    float confidence_threshold;    /* 0 = 0.7 */
    float exposure_low, exposure_high; /* 0 = 0.05 / 0.95 (linear-light, all channels) */
    float flatness_chi2;           /* χ² threshold, 6 dof; 0 = 16.8 (p = 0.99) */
    float depth_noise_a, depth_noise_b; /* σ(z) = a + b z² metres; 0 = 0.0015 / 0.002 */
    float pair_depth_diff;         /* metres; 0 = 0.01 */
    float removal_distance;        /* metres; 0 = 0.03 */
    float trusted_radius;          /* metres; 0 = 0.10 */
    float mse_threshold;           /* mean squared linear-RGB residual per channel; 0 = DYNEM_DEFAULT_MSE_THRESHOLD */
    dynem_colour_model colour_model;
    int min_pairs;                 /* fewer trusted pairs: no estimate, previous matrix; 0 = 64 */
    float min_exposed_fraction;    /* 0 = 0.05 */
    float max_colour_dt;           /* seconds; 0 = 0.1 */
    float max_pose_jump;           /* metres between consecutive depth frames; 0 = 1.0 */
    int colour_buffer;             /* colour frames kept for pairing; 0 = 3 */
    float origin[3];               /* EM origin, world metres (0,0,0 default) */
    dynem_em_splat em_splat;       /* 0 = TRIANGLES */
} dynem_acquirer_desc;

/* Chosen from the sweep in `dynem bench` (acquire.mse_gate) by the rule "no good frame of
 * the drifting synthetic sweep rejected": good frames have MSE up to 7.8e-3 (one frame;
 * the next ones below 5e-3, median 2.4e-4 — the robust gains fit the inlier pairs, so
 * the few mismatched pairs weigh more in the MSE over all pairs than under the earlier
 * least-squares fit, whose good frames stayed below 3e-3 and whose default was 5e-3);
 * at 1e-2 none is rejected, at 5e-3 0.6 %, at 2e-3 8 %. Frames with a subtle tracking
 * error (1.5°, 3 cm) on that smooth scene are NOT separable by MSE (median 3.5e-4;
 * > 90 % pass at 5e-3): the gate catches gross mismatches only. The paper's value (5e-2)
 * accepts every frame of both kinds. On the real 7-Scenes frames (Kinect, KinectFusion
 * poses) MSE runs 1e-3–2.5e-2 (median 3.3e-3), so 1e-2 rejects 21 of the first 50 frames
 * there (the earlier fit at 5e-3: 22): raise it for noisier sensors. */
#define DYNEM_DEFAULT_MSE_THRESHOLD 1e-2f

typedef struct dynem_depth_frame {
    uint32_t struct_size;          /* 0 or sizeof(dynem_depth_frame) */
    const float* points;           /* point_count × (x, y, z, confidence), depth-sensor frame, metres */
    uint32_t point_count;
    float pose[16];                /* depth sensor → world, column-major */
    dynem_intrinsics intrinsics;   /* of the RGB-D image (desc depth_width × depth_height) */
    double timestamp;              /* seconds, any epoch shared with the colour frames */
} dynem_depth_frame;

typedef enum dynem_pixel_format {
    DYNEM_PIXEL_NV21 = 1,          /* planes[0] = Y (w×h), planes[1] = interleaved V,U (w/2 × h/2 pairs); full-range BT.601 (JFIF) */
    DYNEM_PIXEL_RGBA8              /* planes[0] = RGBA, sRGB-encoded, alpha ignored */
} dynem_pixel_format;

typedef struct dynem_colour_frame {
    uint32_t struct_size;          /* 0 or sizeof(dynem_colour_frame) */
    dynem_pixel_format format;
    int width, height;             /* NV21: both even */
    const uint8_t* planes[2];
    int strides[2];                /* bytes per row; 0 = tight (width, width for VU; 4·width RGBA) */
    float pose[16];                /* colour camera → world, column-major */
    dynem_intrinsics intrinsics;
    double timestamp;
} dynem_colour_frame;

typedef enum dynem_frame_outcome {
    DYNEM_FRAME_ACCEPTED = 0,      /* projected into the EM */
    DYNEM_FRAME_MSE_REJECTED,      /* correction MSE above the threshold */
    DYNEM_FRAME_NO_COLOUR,         /* no colour frame within max_colour_dt */
    DYNEM_FRAME_EMPTY,             /* no usable point */
    DYNEM_FRAME_POSE_JUMP,         /* device moved more than max_pose_jump since the last depth frame */
    DYNEM_FRAME_BADLY_EXPOSED,     /* too few well-exposed pixels (all black / all white) */
    DYNEM_FRAME_SINGULAR,          /* the estimated matrix is not invertible */
    DYNEM_FRAME_OUTCOME_COUNT
} dynem_frame_outcome;

typedef struct dynem_frame_stats {
    uint32_t struct_size;          /* 0 or sizeof(dynem_frame_stats) */
    uint32_t index;                /* depth frames processed so far, from 0 */
    double timestamp, colour_timestamp;
    uint32_t points;               /* points submitted */
    uint32_t placed;               /* confident points that landed in the RGB-D image */
    uint32_t reliable;             /* reliable pixels (confident, exposed, flat) */
    uint32_t filled;               /* holes filled */
    uint32_t pairs;                /* trusted paired samples */
    float mse;                     /* of the fitted matrix on the pairs; -1 when not estimated */
    int accepted;                  /* 1 = projected into the EM */
    dynem_frame_outcome outcome;
    uint32_t em_pixels_changed;    /* distinct EM texels written */
    float correction[16];          /* the current matrix after this frame */
} dynem_frame_stats;

/* A read-only view of the EM: colour W·H·3 floats (linear, reference colour space,
 * row-major, row 0 = top), depth W·H floats (range from the origin, metres; 0 =
 * unknown), known W·H bytes (1 = texel has data). */
typedef struct dynem_em_view {
    int width, height;
    const float* colour;
    const float* depth;
    const uint8_t* known;
    float origin[3];
    uint32_t known_count;
} dynem_em_view;

typedef struct dynem_acquirer dynem_acquirer;

DYNEM_API const char* dynem_frame_outcome_string(dynem_frame_outcome outcome);

DYNEM_API dynem_status dynem_acquirer_create(dynem_context* ctx, const dynem_acquirer_desc* desc,
                                             dynem_acquirer** out);
DYNEM_API void dynem_acquirer_destroy(dynem_acquirer* acq);

/* Copies the image into the pairing ring (the oldest slot is reused). */
DYNEM_API dynem_status dynem_acquirer_submit_colour(dynem_acquirer* acq, const dynem_colour_frame* frame);
/* Runs stages 1–6 for one depth frame; stats via dynem_acquirer_last_stats(). */
DYNEM_API dynem_status dynem_acquirer_submit_depth(dynem_acquirer* acq, const dynem_depth_frame* frame);

/* The EM texel indices (row-major, v·W + u) that the last depth frame wrote; count 0
 * when it was rejected. Feed them to dynem_sh_projector_update() for O(changed) SH
 * lighting. The array belongs to the acquirer and stays valid until the next
 * submit_depth, set_origin, reset or destroy. */
DYNEM_API dynem_status dynem_acquirer_changed_texels(const dynem_acquirer* acq, const uint32_t** texels,
                                                     uint32_t* count);

/* Moves the EM origin: the EM is cleared (its depths are relative to the old origin);
 * the correction matrix and reference colour space are kept. */
DYNEM_API dynem_status dynem_acquirer_set_origin(dynem_acquirer* acq, const float origin[3]);
/* Clears EM, colour buffer, correction (back to identity) and frame count. */
DYNEM_API void dynem_acquirer_reset(dynem_acquirer* acq);

DYNEM_API dynem_status dynem_acquirer_em(const dynem_acquirer* acq, dynem_em_view* out);
/* Current (last accepted) correction, column-major 4×4 affine on (r, g, b, 1), and its
 * inverse (reference space → current camera space, for tinting rendered objects). Either
 * pointer may be NULL. */
DYNEM_API dynem_status dynem_acquirer_correction(const dynem_acquirer* acq, float matrix[16], float inverse[16]);
/* Stats of the last depth frame; DYNEM_ERROR_NO_DATA before the first. */
DYNEM_API dynem_status dynem_acquirer_last_stats(const dynem_acquirer* acq, dynem_frame_stats* out);

/* EM files (plugin/em_file.c): OpenEXR scanline, ZIP, float channels R, G, B (colour),
 * A (1 = known) and Z (depth, metres); attribute "dynemOrigin" (v3f). */
DYNEM_API dynem_status dynem_em_write_exr(dynem_context* ctx, const char* path, const dynem_em_view* em);
/* Reads such a file; *out_colour (W·H·3), *out_depth (W·H), *out_known (W·H) are malloc'ed
 * (free with dynem_em_free); any output pointer may be NULL; origin may be NULL. */
DYNEM_API dynem_status dynem_em_read_exr(dynem_context* ctx, const char* path, int* width, int* height,
                                         float** out_colour, float** out_depth, uint8_t** out_known,
                                         float origin[3]);
DYNEM_API void dynem_em_free(void* p);

#ifdef __cplusplus
}
#endif

#endif
