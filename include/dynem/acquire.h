/*
 * dynem/acquire.h — environment acquisition: depth + colour frames and poses to a
 * colour-corrected RGB-D equirect environment map (EM). Paper §4–6.1.
 *
 * USE
 *   1. dynem_acquirer_create(ctx, &(dynem_acquirer_desc){.origin = {x, y, z}}, &acq);
 *      (zero fields = defaults: 224×172 RGB-D image, 2000×1000 EM)
 *   2. per colour frame (~30 Hz): dynem_acquirer_submit_colour(acq, &colour);
 *   3. per depth frame (~5 Hz):   dynem_acquirer_submit_depth(acq, &depth);
 *      (or, for a depth image as ARCore / ARKit give it, dynem_acquirer_submit_depth_image)
 *      then dynem_acquirer_last_stats(acq, &stats) (accepted? outcome?),
 *      dynem_acquirer_changed_texels(acq, &texels, &n) → dynem_sh_projector_update (sh.h),
 *      dynem_acquirer_correction(acq, &correction) → the renderer's tint (render.h);
 *   4. dynem_acquirer_em(acq, &view) for the EM itself (dynem_em_write_exr to save it);
 *   5. dynem_acquirer_set_origin / dynem_acquirer_reset when the scene moves or restarts;
 *   6. dynem_acquirer_destroy(acq).
 *
 * Per depth frame, in order (one file each in plugin/; details, measurements and the
 * reasons for the defaults: docs/ACQUISITION.md):
 *   1. frame.c        RGB-D image at the depth resolution: points with confidence <
 *                     threshold dropped; colour sampled from the paired colour frame
 *                     (nearest pixel, sRGB-linearised); points the colour camera cannot
 *                     see (hidden by a nearer point) get no colour.
 *   2. reliability.c  reliable = confident depth, well exposed (not all RGB <
 *                     exposure_low, not all > exposure_high) and flat (χ² test on the
 *                     3×3 depths); a flat pixel takes its fitted plane's depth.
 *   3. holes.c        holes get the weighted mean depth of the nearest depth-reliable
 *                     pixel along 8 directions, then their colour.
 *   4–5. colour.c     pairs (reliable pixel, known EM texel at the same depth within
 *                     pair_depth_diff, no clipped channel) → colour correction into the
 *                     reference colour space (the first accepted frame); colour_model
 *                     picks per-channel gains (default), 3×3 or affine. The gate
 *                     (mse_gate: the residual against the pairs' own colour, and the
 *                     depths against the EM's) rejects a mismatched frame, previous matrix
 *                     kept. Fewer than min_pairs pairs: previous matrix used.
 *   6. envmap.c       corrected pixels inside one surface go into the EM (em_splat:
 *                     triangles, default, or points), by the nearer-surface /
 *                     same-surface (±3σ depth noise) / removal (device within
 *                     removal_distance of the ray) / backface / trusted-sphere rules.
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
 *
 * LIMITS (checked before anything is allocated or read; above them
 * DYNEM_ERROR_INVALID_ARGUMENT with a message, nothing changed)
 * - RGB-D image (desc depth_width × depth_height): 3 … 4096 per side (~100 bytes per
 *   pixel of scratch: 1.7 GB at the largest). EM: 4 … 32768 × 2 … 16384 and at most
 *   DYNEM_EM_MAX_TEXELS (dynem.h) texels, ~21 bytes each (5.6 GB at the largest); origin
 *   finite with each |component| ≤ DYNEM_MAX_ORIGIN. colour_buffer ≤ 16.
 * - Colour frames: 2 … 16384 pixels per side (a ring slot holds the copy: 1.5 bytes per
 *   pixel for NV21 / YUV420, 4 for RGBA, allocated at the first frame of that size).
 *   Depth frames: point_count ≤ 2^26, camera 0 × 0 or the desc's size. Depth images: k
 *   times the desc's size, k ≤ 16 (≤ 65536 per side), strides ≥ the row. Poses: each
 *   |translation| ≤ 1e6 m; intrinsics ≤ 1e6; distortion ≤ 1e3.
 * - EM files (dynem_em_write_exr / _read_exr, state files): ≤ DYNEM_EM_MAX_SIDE per side
 *   and DYNEM_EM_MAX_TEXELS texels, written and read (a larger header: DYNEM_ERROR_FORMAT);
 *   a state file's EM must be the acquirer's size.
 */
#ifndef DYNEM_ACQUIRE_H
#define DYNEM_ACQUIRE_H

#include "dynem/dynem.h"

#ifdef __cplusplus
extern "C" {
#endif

/* dynem_intrinsics, dynem_camera, dynem_colour_correction and dynem_em_view: dynem/dynem.h. */

typedef enum dynem_colour_model {
    DYNEM_COLOUR_MODEL_DEFAULT = 0, /* = DIAGONAL (the most accurate on the bench: docs/ACQUISITION.md) */
    DYNEM_COLOUR_MODEL_LINEAR3X3,   /* c' = M c */
    DYNEM_COLOUR_MODEL_AFFINE,      /* c' = M c + t */
    DYNEM_COLOUR_MODEL_NONE,        /* no correction: M = I, MSE gate off (for comparisons) */
    DYNEM_COLOUR_MODEL_DIAGONAL     /* c' = diag(g) c: per-channel gains only */
} dynem_colour_model;

/* How the RGB-D image goes into the EM (plugin/envmap.c). */
typedef enum dynem_em_splat {
    DYNEM_EM_SPLAT_DEFAULT = 0, /* = TRIANGLES */
    DYNEM_EM_SPLAT_POINTS,      /* each pixel inside a surface writes its texel (+ one-texel gaps):
                                   a little cheaper, leaves gaps (docs/ACQUISITION.md) */
    DYNEM_EM_SPLAT_TRIANGLES    /* the image drawn as triangles between linked pixels: every
                                   texel centre inside gets the barycentric blend (no gaps) */
} dynem_em_splat;

/* The colour-correction gate: when a frame's residual after correction says its colour
 * does not match the EM (wrong pose, wrong pairing, exposure jump), it is rejected
 * (outcome DYNEM_FRAME_MSE_REJECTED, the previous matrix kept). Measurements and the
 * reasons: docs/ACQUISITION.md, "The MSE gate". Stateless: each frame is judged alone. */
typedef enum dynem_mse_gate {
    DYNEM_MSE_GATE_DEFAULT = 0,    /* = RELATIVE; = ABSOLUTE when mse_threshold is set (non-zero) */
    DYNEM_MSE_GATE_ABSOLUTE,       /* MSE over all pairs > mse_threshold (linear-RGB units: a
                                      noisy sensor or a dark scene moves it) */
    DYNEM_MSE_GATE_RELATIVE        /* scale-free, robust to a few outlying pairs: rejected when
                                      each pair's |M c − r|² / (|r|² + 3·0.006²), averaged over
                                      the 90 % of the pairs where it is smallest, exceeds
                                      mse_gate_factor, or when, of at least
                                      4·min_pairs candidate pixels (reliable, unclipped, on known
                                      texels), under 10 % agree with the EM's depth to
                                      pair_depth_diff (a wrong pose, which often leaves too few
                                      pairs to fit) unless 90 % or more lie in front of it (a
                                      new surface, which the EM's rules take) */
} dynem_mse_gate;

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
    float mse_threshold;           /* ABSOLUTE gate: mean squared linear-RGB residual per channel;
                                      0 = DYNEM_DEFAULT_MSE_THRESHOLD */
    dynem_colour_model colour_model;
    int min_pairs;                 /* fewer trusted pairs: no estimate, previous matrix; 0 = 64 */
    float min_exposed_fraction;    /* 0 = 0.05 */
    float max_colour_dt;           /* seconds; 0 = 0.1 */
    float max_pose_jump;           /* metres between consecutive depth frames; 0 = 1.0 */
    int colour_buffer;             /* colour frames kept for pairing; 0 = DYNEM_DEFAULT_COLOUR_BUFFER */
    float origin[3];               /* EM origin, world metres (0,0,0 default) */
    dynem_em_splat em_splat;       /* 0 = TRIANGLES */
    dynem_mse_gate mse_gate;       /* how a frame's colour residual is judged; 0 = RELATIVE, or
                                      ABSOLUTE when mse_threshold is set */
    float mse_gate_factor;         /* RELATIVE gate: bound on the trimmed relative residual
                                      (a squared relative error: 0.07 ≈ 26 % RMS);
                                      0 = DYNEM_DEFAULT_MSE_GATE_FACTOR */
} dynem_acquirer_desc;

/* Default mse_threshold (ABSOLUTE gate). It rejects gross mismatches (wrong pose, wrong
 * pairing), not subtle tracking errors; noisy sensors (Kinect-class depth) may need a
 * higher value. How it was chosen: docs/ACQUISITION.md. */
#define DYNEM_DEFAULT_MSE_THRESHOLD 1e-2f
/* Default mse_gate_factor (RELATIVE gate): above the good frames of real (Kinect) and
 * synthetic sequences, below what a tenth of mismatched pairs gives. docs/ACQUISITION.md. */
#define DYNEM_DEFAULT_MSE_GATE_FACTOR 0.07f
/* Default colour_buffer (the pairing ring's size). */
#define DYNEM_DEFAULT_COLOUR_BUFFER 3

typedef struct dynem_depth_frame {
    uint32_t struct_size;          /* 0 or sizeof(dynem_depth_frame) */
    const float* points;           /* point_count × (x, y, z, confidence), depth-sensor frame, metres */
    uint32_t point_count;
    dynem_camera camera;           /* the depth sensor: pose = sensor → world; intrinsics of the
                                      RGB-D image; width × height = desc depth_width ×
                                      depth_height (0 × 0 = those) */
    double timestamp;              /* seconds, any epoch shared with the colour frames */
} dynem_depth_frame;

typedef enum dynem_pixel_format {
    DYNEM_PIXEL_NV21 = 1,          /* planes[0] = Y (w×h), planes[1] = interleaved V,U (w/2 × h/2 pairs); full-range BT.601 (JFIF) */
    DYNEM_PIXEL_RGBA8,             /* planes[0] = RGBA, sRGB-encoded, alpha ignored */
    DYNEM_PIXEL_YUV420             /* YUV_420_888 (Android Image, AR Foundation XRCpuImage planes):
                                      planes[0] = Y (w×h), planes[1] = U (Cb), planes[2] = V (Cr),
                                      w/2 × h/2 samples each, chroma_pixel_stride bytes apart (1 =
                                      planar I420, 2 = semi-planar as Android gives it; U and V
                                      may be views into one interleaved buffer); full-range BT.601
                                      as NV21. Taken as the NV21 of the same picture: the same
                                      samples give bit-identical results. */
} dynem_pixel_format;

typedef struct dynem_colour_frame {
    uint32_t struct_size;          /* 0 or sizeof(dynem_colour_frame) */
    dynem_pixel_format format;
    dynem_camera camera;           /* the colour camera: image size (NV21, YUV420: both even),
                                      intrinsics, pose = camera → world */
    const uint8_t* planes[3];      /* per format above; unused planes ignored */
    int strides[3];                /* bytes per row; 0 = tight (Y: width; NV21 VU: width; RGBA:
                                      4·width; YUV420 U, V: chroma_pixel_stride · width/2) */
    int chroma_pixel_stride;       /* YUV420 only: 1 or 2 (0 = 1); ignored otherwise */
    double timestamp;
} dynem_colour_frame;

/* ---- depth images (as AR SDKs deliver depth) ----------------------------------------- */

typedef enum dynem_depth_format {
    DYNEM_DEPTH_UINT16 = 1,        /* uint16, units_per_metre per metre (0 = 1000: millimetres):
                                      ARCore acquireDepthImage16Bits / acquireRawDepthImage16Bits,
                                      AR Foundation DepthUint16, Kinect-style PNGs (7-Scenes 1000,
                                      TUM 5000). 0 = no measurement. */
    DYNEM_DEPTH_FLOAT32,           /* float, metres: ARKit sceneDepth / smoothedSceneDepth, AR
                                      Foundation DepthFloat32. 0, negative, NaN, Inf or beyond
                                      1e6 m = no measurement (not an error). */
    DYNEM_DEPTH_ANDROID_DEPTH16    /* Android ImageFormat.DEPTH16: bits 0–12 millimetres, bits
                                      13–15 confidence (0 = 1, 1 = 0, n = (n − 1)/7), used when
                                      no confidence image is given. 0 mm = no measurement. */
} dynem_depth_format;

typedef enum dynem_confidence_format {
    DYNEM_CONFIDENCE_NONE = 0,     /* no confidence image: every measured pixel has confidence 1
                                      (ANDROID_DEPTH16: its own bits) */
    DYNEM_CONFIDENCE_UINT8,        /* uint8 0–255 → c / 255 (ARCore raw depth confidence image) */
    DYNEM_CONFIDENCE_LEVELS        /* uint8 ARConfidenceLevel: 0 low, 1 medium, 2 high → 0, 0.5, 1
                                      (ARKit confidenceMap); a value > 2 at a pixel the acquirer
                                      reads (k·x, k·y; measured or not) refuses the frame. With
                                      the default confidence_threshold 0.7 only "high" is kept; set
                                      it to 0.5 to keep "medium" too. */
} dynem_confidence_format;

/* A depth image and its camera. Each measured pixel (x, y) with depth z becomes the point
 * ((x − cx)/fx · z, (y − cy)/fy · z, z, confidence) of the depth camera (pinhole: no
 * distortion; z along the optical axis, as all these SDKs give it). The image must be k
 * times the acquirer's RGB-D image (desc depth_width × depth_height) in both axes, k an
 * integer 1 … 16: pixel (k·x, k·y) gives RGB-D pixel (x, y), whose intrinsics are
 * fx/k, fy/k, cx/k, cy/k (so k = 1 keeps every pixel). For ARKit's 256×192 or ARCore's
 * 160×120, set the acquirer's depth_width × depth_height to the image size (or a divisor).
 * The points are computed in float as ((float)(k·x) − cx) / fx · z, row by row, unmeasured
 * pixels left out: the same bits as a point cloud converted that way, so both give the
 * same EM; stats.points counts them. */
typedef struct dynem_depth_image {
    uint32_t struct_size;          /* 0 or sizeof(dynem_depth_image) */
    dynem_depth_format format;
    float units_per_metre;         /* UINT16 only (ignored otherwise); 0 = 1000; finite, 1 … 1e6 */
    dynem_camera camera;           /* the depth camera: width × height of the image (no 0 × 0
                                      default), its pinhole intrinsics (distortion_count 0), pose
                                      = depth camera → world (OpenCV axes) */
    const void* depth;             /* width × height samples, row 0 = top */
    int depth_stride;              /* bytes per row; 0 = tight */
    dynem_confidence_format confidence_format;
    const uint8_t* confidence;     /* width × height bytes, the same pixels; NULL with NONE */
    int confidence_stride;         /* bytes per row; 0 = width */
    double timestamp;              /* seconds, any epoch shared with the colour frames */
} dynem_depth_image;

typedef enum dynem_frame_outcome {
    DYNEM_FRAME_ACCEPTED = 0,      /* projected into the EM */
    DYNEM_FRAME_MSE_REJECTED,      /* rejected by the colour gate (mse_gate) */
    DYNEM_FRAME_NO_COLOUR,         /* no colour frame within max_colour_dt */
    DYNEM_FRAME_EMPTY,             /* no usable point */
    DYNEM_FRAME_POSE_JUMP,         /* device moved more than max_pose_jump since the last depth frame */
    DYNEM_FRAME_BADLY_EXPOSED,     /* too few well-exposed pixels (all black / all white) */
    DYNEM_FRAME_SINGULAR,          /* the estimated matrix is not invertible */
    DYNEM_FRAME_OUTCOME_COUNT
} dynem_frame_outcome;

/* The acquirer's stages (paper §4–6.1), indices into dynem_frame_stats.stage_ms. */
enum {
    DYNEM_ACQUIRE_STAGE_RGBD = 0,    /* 1: points → RGB-D image (frame.c) */
    DYNEM_ACQUIRE_STAGE_RELIABILITY, /* 2: reliable pixels (reliability.c) */
    DYNEM_ACQUIRE_STAGE_HOLES,       /* 3: hole filling (holes.c) */
    DYNEM_ACQUIRE_STAGE_PAIRS,       /* 4: pairs against the EM (colour.c) */
    DYNEM_ACQUIRE_STAGE_COLOUR,      /* 5: colour correction fit (colour.c) */
    DYNEM_ACQUIRE_STAGE_ENVMAP,      /* 6: EM update (envmap.c) */
    DYNEM_ACQUIRE_STAGE_COUNT
};
/* "rgbd", "reliability", "holes", "pairs", "colour", "envmap"; NULL out of range. */
DYNEM_API const char* dynem_acquire_stage_name(int stage);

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
    dynem_colour_correction correction; /* the current correction after this frame */
    double stage_ms[DYNEM_ACQUIRE_STAGE_COUNT]; /* this frame's time per stage (dynem_acquire_stage_name);
                                      0 for a stage the frame did not reach */
} dynem_frame_stats;


typedef struct dynem_acquirer dynem_acquirer;

DYNEM_API const char* dynem_frame_outcome_string(dynem_frame_outcome outcome);

DYNEM_API dynem_status dynem_acquirer_create(dynem_context* ctx, const dynem_acquirer_desc* desc,
                                             dynem_acquirer** out);
DYNEM_API void dynem_acquirer_destroy(dynem_acquirer* acq);

/* Copies the image into the pairing ring (the oldest slot is reused). */
DYNEM_API dynem_status dynem_acquirer_submit_colour(dynem_acquirer* acq, const dynem_colour_frame* frame);
/* Runs stages 1–6 for one depth frame; stats via dynem_acquirer_last_stats(). */
DYNEM_API dynem_status dynem_acquirer_submit_depth(dynem_acquirer* acq, const dynem_depth_frame* frame);
/* The same for a depth image: its measured pixels become the frame's points (see
 * dynem_depth_image), in the acquirer's own scratch memory. Checked as a whole first
 * (format, sizes, the k-times rule, strides, pointers, camera, timestamp,
 * units_per_metre), then per pixel (confidence levels > 2): either failure is
 * DYNEM_ERROR_INVALID_ARGUMENT with nothing changed. */
DYNEM_API dynem_status dynem_acquirer_submit_depth_image(dynem_acquirer* acq, const dynem_depth_image* image);

/* The EM texel indices (row-major, v·W + u) that the last depth frame wrote; count 0
 * when it was rejected. Feed them to dynem_sh_projector_update() for O(changed) SH
 * lighting. The array belongs to the acquirer and stays valid until the next
 * submit_depth, set_origin, reset or destroy. */
DYNEM_API dynem_status dynem_acquirer_changed_texels(const dynem_acquirer* acq, const uint32_t** texels,
                                                     uint32_t* count);

/* Moves the EM origin: the EM is cleared (its depths are relative to the old origin);
 * the correction matrix and reference colour space are kept. */
DYNEM_API dynem_status dynem_acquirer_set_origin(dynem_acquirer* acq, const float origin[3]);
/* Replaces the EM with em (the acquirer's size; colour, depth and known all given): its
 * origin, and for every known texel its colour (finite, ≥ 0) and depth (finite, > 0;
 * unknown texels are stored as zeros) — e.g. a translated EM (dynem/translate.h) or one
 * read from a file. The correction, the reference colour space and the frame counter are
 * kept; the changed list is emptied (an SH projector must project the new EM in full).
 * Bad input: DYNEM_ERROR_INVALID_ARGUMENT with the texel named, nothing changed. em may
 * be the acquirer's own view only if unchanged (a no-op then). */
DYNEM_API dynem_status dynem_acquirer_set_em(dynem_acquirer* acq, const dynem_em_view* em);
/* Clears EM, colour buffer, correction (back to identity) and frame count. */
DYNEM_API void dynem_acquirer_reset(dynem_acquirer* acq);

DYNEM_API dynem_status dynem_acquirer_em(const dynem_acquirer* acq, dynem_em_view* out);
/* Current (last accepted) correction, current → reference, and its inverse (reference →
 * current camera, for tinting rendered objects), both computed when the frame was
 * accepted. Identity before the first estimate. */
DYNEM_API dynem_status dynem_acquirer_correction(const dynem_acquirer* acq, dynem_colour_correction* out);
/* A correction from its forward 3×4 [M | b] (current → reference, e.g. as `dynem replay`
 * writes it), inverted by the acquirer's own rule: |det M| ≥ 1e-6 (else
 * DYNEM_ERROR_INVALID_ARGUMENT, out untouched), inverse computed in double. */
DYNEM_API dynem_status dynem_colour_correction_from_matrix(const float matrix[12], dynem_colour_correction* out);
/* Stats of the last depth frame; DYNEM_ERROR_NO_DATA before the first. */
DYNEM_API dynem_status dynem_acquirer_last_stats(const dynem_acquirer* acq, dynem_frame_stats* out);

/* The frame's image as 8-bit RGBA (R, G, B, 255; sRGB-encoded as the camera gave it),
 * tight rows, row 0 = top: e.g. the background a renderer draws (render.h). NV21 and YUV420
 * go through the acquirer's own full-range BT.601 (JFIF) conversion, rounded to nearest and
 * clamped to [0, 255]; RGBA8 is copied. The frame must pass the acquirer's frame checks
 * (dynem_acquirer_submit_colour). out: camera.width · camera.height · 4 bytes. */
DYNEM_API dynem_status dynem_colour_frame_to_rgba8(const dynem_colour_frame* frame, uint8_t* out);

/* EM files (plugin/em_file.c): OpenEXR scanline, ZIP, float channels R, G, B (colour),
 * A (1 = known) and Z (depth, metres); attribute "dynemOrigin" (v3f). */
DYNEM_API dynem_status dynem_em_write_exr(dynem_context* ctx, const char* path, const dynem_em_view* em);
/* Reads such a file; *out_colour (W·H·3), *out_depth (W·H), *out_known (W·H) are malloc'ed
 * (free with dynem_em_free); any output pointer may be NULL; origin may be NULL. At most
 * 65536 per side and 2^28 texels (21 bytes each while reading); a file whose chunks do not
 * all lie within it is refused (DYNEM_ERROR_FORMAT, "truncated") before anything W·H-sized
 * is allocated. */
DYNEM_API dynem_status dynem_em_read_exr(dynem_context* ctx, const char* path, int* width, int* height,
                                         float** out_colour, float** out_depth, uint8_t** out_known,
                                         float origin[3]);
DYNEM_API void dynem_em_free(void* p);

/* Acquirer state files (plugin/em_file.c): the EM file above (readable by
 * dynem_em_read_exr) with the state that lets acquisition go on as if it had never
 * stopped — a format version, the colour correction in both directions (bit-exact), the
 * frame counter and the last device position. save writes atomically: a temporary file in
 * the same directory, fsync, rename over path (a crash leaves the old file or the new one,
 * never a torn one). load checks every field (version, EM size = the acquirer's, channels,
 * values: known texels with finite colour ≥ 0 and depth > 0, an invertible correction whose
 * inverse matches, finite origin and device position) and refuses a truncated, corrupt,
 * mismatched or other-version file with DYNEM_ERROR_FORMAT (DYNEM_ERROR_IO when it cannot
 * be read) and a message naming the file and the field, leaving the acquirer unchanged;
 * on success the EM, origin and state are replaced (the pairing ring is emptied; an SH
 * projector must project the EM in full). */
DYNEM_API dynem_status dynem_acquirer_save(const dynem_acquirer* acq, const char* path);
DYNEM_API dynem_status dynem_acquirer_load(dynem_acquirer* acq, const char* path);

#ifdef __cplusplus
}
#endif

#endif
