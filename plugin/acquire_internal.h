/* acquire_internal.h — the acquisition stages' shared types (not installed).
 * One stage per file: frame.c, reliability.c, holes.c, colour.c, envmap.c; camera.c holds
 * the camera geometry and checks they share; acquire.c orchestrates them. See include/dynem/acquire.h for the behaviour. */
#ifndef DYNEM_ACQUIRE_INTERNAL_H
#define DYNEM_ACQUIRE_INTERNAL_H

#include "dynem/acquire.h"
#include "internal.h"

#include <math.h>
#include <stdbool.h>
#include <stdint.h>

/* For the branch-free per-pixel loops (vectorised; cmake/library/acquire.cmake gives
 * these files -fno-math-errno -fno-trapping-math -ffp-contract=fast): DYNEM__VECTOR_LOOP
 * (fastpath.h): O3, and on x86-64 AVX-512 and AVX2 clones picked at load time. The AVX-512
 * clone gives the triangle kernel 32 vector registers (docs/ACQUISITION.md has the
 * timings), and wider loops elsewhere. */
#include "fastpath.h"

/* RGB-D pixel flags */
enum {
    DYNEM__PX_DEPTH = 1,     /* confident measured depth */
    DYNEM__PX_COLOUR = 2,    /* colour sampled */
    DYNEM__PX_EXPOSED = 4,   /* well exposed */
    DYNEM__PX_FLAT = 8,      /* passes the χ² flatness test */
    DYNEM__PX_RELIABLE = 16, /* depth + colour + exposed + flat */
    DYNEM__PX_FILLED = 32    /* depth from hole filling */
};

/* A colour image the stages sample (points into the ring's copy or the caller's). */
typedef struct dynem__image {
    dynem_pixel_format format;
    int width, height;
    const uint8_t* planes[2];
    int strides[2];
} dynem__image;

/* The RGB-D image at the depth resolution. */
typedef struct dynem__rgbd {
    int width, height;
    float* xyz;       /* planar: x at [i], y at [n + i] (n = pixels; z is z[i]), depth-sensor frame; valid where z[i] > 0 */
    float* z;         /* 0 = no depth */
    float* rgb;       /* 3 per pixel, linear */
    uint8_t* flags;
    float* cam;       /* planar u, v, z (at [i], [n + i], [2n + i]): the point in the colour image
                       * (after dynem__rgbd_colour_filled: of the filled pixels' list; then
                       * envmap.c's scratch) */
    float* occ;       /* colour-camera z-buffer (depth-image-sized grid over the colour image) */
    float occ_sx, occ_sy; /* colour pixel → grid cell scale */
    float* rays;      /* 2 per pixel: undistorted normalised (x/z, y/z) of the pixel centre */
    dynem_intrinsics rays_for; /* intrinsics the ray table was built for */
    bool rays_valid;
    /* scratch for hole filling */
    float* fill_num;
    float* fill_den;
    float* run_depth;
    float* run_dist;
    /* EM location of each pixel (envmap.c, dynem__em_locate) */
    int32_t* texel;   /* -1 = not projected */
    float* range;     /* distance from the EM origin */
    uint8_t* links;   /* DYNEM__LINK_* bits: which grid neighbours lie on the same surface, and
                       * DYNEM__STEP_* bits: depth steps to them (envmap.c) */
    float* uv;        /* planar continuous EM coordinates: u (texel units) at [i], v at [n + i] */
    float* along;     /* (device − origin)·û, û the unit direction origin → point (backface / removal tests) */
    /* the trusted pairs of this frame (colour.c), 6 floats each: c (this frame), r (EM) */
    float* pairs;
    uint32_t pair_count;
    /* of the reliable pixels on known EM texels with no clipped channel (the pair candidates,
     * colour.c): their count and those nearer than the EM's depth (the RELATIVE gate) */
    uint32_t pair_candidates, pair_nearer;
} dynem__rgbd;

/* Geometry of one frame. */
typedef struct dynem__frame_geom {
    float depth_to_world[16];
    float depth_to_colour[16];
    float device[3];  /* depth sensor position, world */
} dynem__frame_geom;

/* The EM. */
typedef struct dynem__em {
    int width, height;
    float* colour;    /* 3 per texel */
    float* depth;
    uint8_t* known;
    uint64_t* written; /* one bit per texel: written in this frame, to list changed texels once
                        * (250 KB at 2000×1000: stays in the cache, where a byte per texel did
                        * not); cleared through the list */
    uint32_t* changed;
    uint32_t changed_count;
    uint32_t known_count;
    float origin[3];
} dynem__em;

typedef struct dynem__em_rules {
    float trusted_radius, removal_distance;
    float noise_a, noise_b;   /* same-surface tolerance 3σ(range) */
    float clip;               /* a channel above it is clipped (exposure_high) */
    bool triangles;           /* DYNEM_EM_SPLAT_TRIANGLES */
} dynem__em_rules;

/* links of an RGB-D pixel to its right / lower neighbour: both have EM locations, their
 * depths agree and both or neither clip (envmap.c) */
enum {
    DYNEM__LINK_RIGHT = 1, DYNEM__LINK_DOWN = 2, DYNEM__LINK_DIAG = 4,
    /* depth steps (both pixels located, depths beyond the link tolerance): this pixel is
     * the nearer of it and its right / lower neighbour, or that neighbour is */
    DYNEM__STEP_RIGHT_NEAR = 8, DYNEM__STEP_RIGHT_FAR = 16, DYNEM__STEP_DOWN_NEAR = 32, DYNEM__STEP_DOWN_FAR = 64
};

/* ---- frame geometry, checks and camera model (camera.c; the frame checks: acquire.c) ---- */
/* The frame's geometry from the depth sensor's and the colour camera's poses (both
 * validated rigid transforms). */
void dynem__frame_geom_make(const float depth_pose[16], const float colour_pose[16], dynem__frame_geom* g);
/* [R | t]⁻¹ = [Rᵀ | −Rᵀt] of a rigid 4×4 (cglm mat4, 16-byte aligned), in place; the
 * bottom row is set to (0 0 0 1). One rounding order everywhere (EM bit-identity). */
void dynem__rigid_invert(float m[4][4]);
/* Pose check: finite, bottom row (0 0 0 1), orthonormal rotation with det > 0. Returns
 * NULL when valid or a static description of the problem. */
const char* dynem__pose_problem(const float pose[16]);
const char* dynem__intrinsics_problem(const dynem_intrinsics* k);
/* What is wrong with a colour frame as a whole (format, size, planes, strides, pose,
 * intrinsics, timestamp), or NULL; fills in the default strides. A message with numbers
 * is formatted into buf. The acquirer's and the session's push checks. */
const char* dynem__colour_frame_problem(dynem_colour_frame* c, char* buf, size_t n);
/* The same for a depth frame: point count and pointer, pose, intrinsics, timestamp (not
 * the points' values, not the camera size: dynem__depth_size_problem). */
const char* dynem__depth_frame_problem(const dynem_depth_frame* c, char* buf, size_t n);
/* What is wrong with a depth frame's camera size for an acquirer made for depth_width ×
 * depth_height (0 × 0 = that size, else equal), or NULL. */
/* Both checks against this acquirer's depth size: what dynem_acquirer_submit_depth refuses
 * about the frame as a whole (the session's push-time check). */
const char* dynem__acquirer_depth_frame_problem(const dynem_acquirer* a, const dynem_depth_frame* d, char* buf,
                                                size_t n);
const char* dynem__depth_size_problem(const dynem_camera* camera, int depth_width, int depth_height, char* buf,
                                      size_t n);
/* ---- depth images (depth_image.c) ---- */
/* What dynem_acquirer_submit_depth_image refuses about an image as a whole for an RGB-D
 * image of depth_width × depth_height (format, units_per_metre, the k-times rule, pinhole
 * camera, pose, intrinsics, timestamp, pointers, strides, confidence format), or NULL;
 * fills in the defaults (units_per_metre, strides) and *k. Messages go into buf (at
 * least 256 bytes for the whole text). */
const char* dynem__depth_image_problem(dynem_depth_image* img, int depth_width, int depth_height, int* k, char* buf,
                                       size_t n);
/* The same against this acquirer's depth size (the session's push-time check). */
const char* dynem__acquirer_depth_image_problem(const dynem_acquirer* a, dynem_depth_image* img, int* k, char* buf,
                                                size_t n);
/* Bytes per depth sample of a valid format (2 or 4). */
int dynem__depth_sample_bytes(dynem_depth_format format);
/* acquire.c: the acquirer's depth size, its context, and its scratch for a depth image's
 * points: 4·w·h + w + h floats, allocated at the first call and kept (NULL: out of memory). */
void dynem__acquirer_depth_size(const dynem_acquirer* a, int* width, int* height);
dynem_context* dynem__acquirer_context(const dynem_acquirer* a);
float* dynem__acquirer_point_scratch(dynem_acquirer* a);
/* ---- colour frames (colour_convert.c) ---- */
/* Bytes of a checked colour frame copied tightly by dynem__colour_copy: w·h + w·h/2 for
 * NV21 and YUV420 (as NV21), 4·w·h for RGBA8. */
size_t dynem__colour_copy_bytes(const dynem_colour_frame* c);
/* Copies a checked frame tightly into dst (dynem__colour_copy_bytes), YUV420 as NV21 (V, U
 * interleaved: the same samples, so the same results), and sets *out to c with the
 * copy's format, planes and tight strides. */
void dynem__colour_copy(const dynem_colour_frame* c, uint8_t* dst, dynem_colour_frame* out);
float dynem__srgb_to_linear(float v);
float dynem__linear_to_srgb(float v);
/* Projects a sensor-frame point to pixel coordinates; false when z <= 0. */
bool dynem__project(const dynem_intrinsics* k, const float p[3], float* u, float* v);
/* Undistorts pixel (u, v) to the normalised ray (x, y) (iterative). */
void dynem__unproject(const dynem_intrinsics* k, float u, float v, float* x, float* y);

/* ---- stage 1: frame.c ---- */
/* Samples the colour image at the projection of a colour-camera-frame point; false when
 * it falls outside. rgb is linear. */
bool dynem__sample_colour(const dynem__image* img, const dynem_intrinsics* ck, const float p_colour[3],
                          float rgb[3]);
/* Builds the RGB-D image; returns the number of points placed. */
uint32_t dynem__rgbd_build(dynem__rgbd* im, const float* points, uint32_t count, float confidence_threshold,
                           const dynem_intrinsics* dk, const dynem__frame_geom* g, const dynem__image* img,
                           const dynem_intrinsics* ck);
/* Makes sure im->rays matches dk. */
void dynem__rgbd_prepare_rays(dynem__rgbd* im, const dynem_intrinsics* dk);
/* Samples colour for filled pixels at their reconstructed points. */
void dynem__rgbd_colour_filled(dynem__rgbd* im, const dynem__frame_geom* g, const dynem__image* img,
                               const dynem_intrinsics* ck);
/* Full-range BT.601 (JFIF) conversion used for NV21. */
static inline void dynem__yuv_to_rgb(float y, float u, float v, float rgb[3])
{
    u -= 128.f, v -= 128.f;
    rgb[0] = y + 1.402f * v;
    rgb[1] = y - 0.344136f * u - 0.714136f * v;
    rgb[2] = y + 1.772f * u;
}

/* ---- stage 2: reliability.c ---- */
/* Labels DYNEM__PX_EXPOSED / FLAT / RELIABLE; returns the reliable count, *exposed the
 * number of well-exposed coloured pixels and *coloured the coloured pixels. */
uint32_t dynem__label_reliable(dynem__rgbd* im, float lo, float hi, float chi2, float noise_a, float noise_b,
                               uint32_t* exposed, uint32_t* coloured);

/* ---- stage 3: holes.c ---- */
/* Fills the holes; returns their count. Scratch: fill_num, fill_den, run_depth, run_dist,
 * and (many holes: the sweeps) uv and pairs, which later stages fill. */
uint32_t dynem__fill_holes(dynem__rgbd* im);

/* ---- stages 4–5: colour.c ---- */
typedef struct dynem__pair_sums {
    double n;
    double cc[4][4];  /* Σ c̃ c̃ᵀ, c̃ = (r, g, b, 1) */
    double cr[4][3];  /* Σ c̃ rᵀ */
    double rr;        /* Σ |r|² */
} dynem__pair_sums;
/* Collects the trusted pairs into im->pairs (and im->pair_count); returns the count.
 * Pairs with a channel above clip (this frame or the EM: a clipped channel has no
 * ratio) are left out. */
uint32_t dynem__collect_pairs(dynem__rgbd* im, const dynem__em* em, float max_depth_diff, float clip);
/* Normal-equation sums of the stored pairs; with M, only those whose residual
 * |M c − r|² ≤ max_residual2 (the robust second pass of the 3×3 / affine fits). Returns
 * their count. */
uint32_t dynem__pair_sums_inliers(const float* pairs, uint32_t count, const float* M, float max_residual2,
                                  dynem__pair_sums* sums);
/* MSE (per channel) of M on the stored pairs. */
double dynem__pairs_mse(const float* pairs, uint32_t count, const float M[16]);
/* Per-channel gains, robustly (the diagonal model): the intensity-weighted median ratio
 * r/c per channel, then the ratio of sums Σr / Σc over the pairs whose channels all lie
 * within tol of it, ridge-pulled toward prev. out: diag(g); returns the inlier count. */
uint32_t dynem__robust_gains(const float* pairs, uint32_t count, const float prev[16], float out[16]);
/* MSE (per channel) of M on the pairs behind the sums. */
double dynem__pair_mse(const dynem__pair_sums* s, const float M[16]);
/* Least squares from the sums, regularised toward prev (column-major 4×4 affine). Writes
 * the matrix and the MSE of it on the pairs. model: a dynem_colour_model. */
void dynem__solve_correction(const dynem__pair_sums* s, int model, const float prev[16], float out[16],
                             double* mse);
/* The RELATIVE gate (dynem_mse_gate, acquire.h). Colour: the mean of |M c − r|² /
 * (|r|² + 3·0.006²) over the 90 % of the pairs where it is smallest. Geometry: true when
 * at least 4·min_pairs candidates were seen and under 10 % of them agree with the EM's
 * depth, unless 90 % or more lie in front of it (a new surface, not a wrong pose). */
double dynem__trimmed_relative_residual(const float* pairs, uint32_t count, const float M[16]);
bool dynem__depths_contradict_em(const dynem__rgbd* im, int min_pairs);
/* Inverse of an affine colour matrix; false when singular (|det| < 1e-6). */
bool dynem__colour_inverse(const float m[16], float inv[16]);

/* ---- stage 6: envmap.c ---- */
/* Texel of a direction (any non-zero length). */
int32_t dynem__em_texel(int width, int height, const float d[3]);
/* Direction of a texel centre (unit). */
void dynem__em_texel_dir(int width, int height, int32_t texel, float d[3]);
/* atan2 from Abramowitz & Stegun 4.4.49 (|error| ≤ 2e-8 on [0, 1]) plus octant
 * folding: ~5× faster than libm's and accurate to float precision. Inline, so the
 * per-pixel loops of envmap.c and translate.c vectorise it and agree on every texel. */
static inline float dynem__fast_atan2(float y, float x)
{
    float ax = fabsf(x), ay = fabsf(y);
    float mx = ax > ay ? ax : ay, mn = ax > ay ? ay : ax;
    float a = mn / (mx > 0 ? mx : 1.f), s = a * a;
    float r = a * (1.f + s * (-0.3333314528f + s * (0.1999355085f + s * (-0.1420889944f +
              s * (0.1065626393f + s * (-0.0752896400f + s * (0.0429096138f + s * (-0.0161657367f +
              s * 0.0028662257f))))))));
    r = ay > ax ? 0.5f * 3.14159265358979f - r : r;
    r = x < 0 ? 3.14159265358979f - r : r;
    return y < 0 ? -r : r;
}
float dynem__atan2(float y, float x);
/* Range, texel, continuous (u, v) (im->uv, for the triangles) and (device − origin)·
 * direction of every pixel with depth and colour. */
void dynem__em_locate(dynem__rgbd* im, const dynem__em* em, const dynem__frame_geom* g);
/* Writes the frame's pixels inside surfaces into the EM through the update rules;
 * returns the number of distinct texels changed. Uses im->cam and im->occ as scratch
 * and fills im->links. */
uint32_t dynem__em_update(dynem__em* em, dynem__rgbd* im, const float correction[16],
                          const dynem__frame_geom* g, const dynem__em_rules* rules);
void dynem__em_clear(dynem__em* em);
/* Empties the list of texels written in the last frame (and their bits). */
void dynem__em_forget_changes(dynem__em* em);

/* ---- acquire.c ---- */
/* (per-stage times: dynem_frame_stats.stage_ms, names: dynem_acquire_stage_name) */
/* EM texels changed by the last accepted frame (for the SH incremental update). Valid
 * until the next submit_depth. */
const uint32_t* dynem__acquirer_changed_texels(const dynem_acquirer* acq, uint32_t* count);

/* What an acquirer state file holds besides the EM (em_file.c: dynem_acquirer_save/_load):
 * enough that acquisition goes on as if it had never stopped. */
typedef struct dynem__acquirer_state {
    float M[16], Minv[16];   /* the colour correction (current → reference) and its inverse,
                                column-major 4×4 on (r, g, b, 1), bit-exact */
    uint32_t frames;         /* depth frames submitted so far (stats.index of the next) */
    int have_prev_device;    /* the last depth frame's device position, for max_pose_jump */
    float prev_device[3];
} dynem__acquirer_state;

void dynem__acquirer_get_state(const dynem_acquirer* acq, dynem__acquirer_state* out);
/* Sets the state (checked by the caller: finite, M invertible with Minv its inverse) and
 * empties the colour pairing ring (its frames belong to another time). */
void dynem__acquirer_set_state(dynem_acquirer* acq, const dynem__acquirer_state* st);

#endif
