/* placement.h — where a virtual object goes in a recorded scene, for `dynem replay --mesh`
 * and `dynem render`: its scale, its rotation about the world's up axis, a hit test on
 * the first depth frame (the object stands on the surface under a pixel), a default
 * surface, and a default EM origin inside the scanned volume when there is no object.
 *
 *   placement_depth d;  placement_depth_from_image(&depth_image, &d, why, n);  // or _from_points
 *   placement_surface s;
 *   placement_hit_pixel(&d, u, v, up, &s, why, n)      // or placement_default_surface(&d, up, &s, ...)
 *   placement_object o = {.bounds_min = .., .bounds_max = .., .scale = 2, .yaw_deg = 30, .up = ..};
 *   float model[16];  placement_model(&o, s.point, model);   // the bounds' bottom centre on s.point
 *   placement_depth_free(&d);
 *
 * Conventions: the asset's own up is +Y (glTF); world points and directions are in the
 * poses' frame; matrices are column-major; `up` all zero means +Y. The object stands
 * upright: the asset's +Y maps to `up`, and at yaw 0 its +Z points along the world axis
 * least aligned with up, made horizontal (+Z for up = ±Y, so up = +Y, yaw 0 is the
 * identity). Only rigid rotation and uniform scale: the baked transfer stays valid (the
 * renderer rotates the SH into the object's frame; uniform scale changes no visibility).
 * Functions returning int give 0, or -1 with the reason in why (a sentence, no prefix). */
#ifndef DYNEM_PLACEMENT_H
#define DYNEM_PLACEMENT_H

#include "dynem/acquire.h"

#include <stddef.h>

/* A surface is "horizontal" when its normal is within this angle of up. */
#define PLACEMENT_MAX_TILT_DEG 15.0

/* One depth frame as a pixel grid of camera-frame points. */
typedef struct placement_depth {
    int width, height;
    float* xyz;            /* width × height × 3, metres, row 0 = top; z = 0: no depth */
    dynem_intrinsics k;    /* the camera (Brown distortion allowed: dynem/dynem.h) */
    float pose[16];        /* camera → world, column-major (OpenCV axes) */
} placement_depth;

/* From sensor-frame points (synthetic frames): each point goes to the pixel it projects
 * to with the frame's intrinsics and distortion (the nearest wins), width × height. */
int placement_depth_from_points(const dynem_depth_frame* f, int width, int height, placement_depth* out, char* why,
                                size_t why_size);
/* From a depth image (UINT16 at units_per_metre, or FLOAT32 metres; pinhole). */
int placement_depth_from_image(const dynem_depth_image* img, placement_depth* out, char* why, size_t why_size);
void placement_depth_free(placement_depth* d);

typedef struct placement_surface {
    float point[3];        /* world: the pixel's ray on the fitted local plane */
    float normal[3];       /* world, unit, on the camera's side */
    float tilt_deg;        /* angle between normal and up */
    int u, v;              /* the depth pixel */
} placement_surface;

/* The surface under depth pixel (u, v) (column, row; pixel centres at integers): the
 * pixel back-projected, the local plane fitted to its neighbours (7 × 7 pixels on the same
 * surface). Refused when the pixel is outside the image or has no depth, too few
 * neighbours, or the plane is tilted more than PLACEMENT_MAX_TILT_DEG from up. */
int placement_hit_pixel(const placement_depth* d, double u, double v, const float up[3], placement_surface* out,
                        char* why, size_t why_size);
/* The dominant horizontal surface in view: horizontal samples on a grid over the image
 * (PLACEMENT_MAX_TILT_DEG), grouped by height along up (±2 cm); the largest group wins,
 * and its sample nearest the image centre is the point. Refused when none is horizontal. */
int placement_default_surface(const placement_depth* d, const float up[3], placement_surface* out, char* why,
                              size_t why_size);
/* An EM origin inside the scanned volume: PLACEMENT_ORIGIN_FRACTION of the median depth
 * of the central pixels (the middle fifth of each axis) along the optical axis. Refused
 * when fewer than 16 central pixels have depth. median_out may be NULL. */
#define PLACEMENT_ORIGIN_FRACTION 0.5
int placement_default_origin(const placement_depth* d, float origin[3], float* median_out, char* why,
                             size_t why_size);

typedef struct placement_object {
    float bounds_min[3], bounds_max[3]; /* asset space */
    float scale;           /* uniform; 0 = 1 (ignored when size > 0) */
    float size;            /* > 0: scale so that the largest extent of the bounds is this (metres) */
    float yaw_deg;         /* rotation about up */
    float up[3];           /* world up; all zero = +Y */
} placement_object;

/* The scale placement_model applies. */
float placement_scale(const placement_object* o);
/* The object's rotation, asset → world (3×3 column-major): upright along up, then yaw. */
void placement_rotation(const placement_object* o, double rot[9]);
/* Model matrix putting the bounds' bottom centre (centre of x and z, minimum y, asset
 * space) on `base`, upright along up. */
void placement_model(const placement_object* o, const float base[3], float model[16]);
/* The same with the bounds' centre on `centre`. */
void placement_model_centred(const placement_object* o, const float centre[3], float model[16]);
/* The same about the asset's own origin (no translation: [s·R | 0]). */
void placement_model_about_origin(const placement_object* o, float model[16]);
/* World axis-aligned bounds of the 8 transformed corners, and their centre. */
void placement_world_bounds(const placement_object* o, const float model[16], float lo[3], float hi[3],
                            float centre[3]);

/* The CLI options, shared by replay and render. */
typedef struct placement_cli {
    float scale, size, yaw_deg;
    int have_scale, have_size, have_yaw, have_pixel;
    double pixel[2];
} placement_cli;
/* argv[*i] one of --object-scale S, --object-size METRES, --object-rotation DEG,
 * --place-at-pixel U,V (the last only where allow_pixel): 1 consumed (and *i advanced), 0
 * not a placement option, -1 refused with one line on stderr naming `command`. */
int placement_cli_option(const char* command, int argc, char** argv, int* i, int allow_pixel, placement_cli* pc);

/* What `dynem replay` decides at its first frame: the object's model matrix (when there
 * is an object) and the EM origin. Origin, first match: --origin; the object's bounds
 * centre after placement (the paper centres the EM on the virtual object); the
 * sequence's own; placement_default_origin; 1 m ahead of the first camera. Object base,
 * first match: --object-at; --place-at-pixel (a refusal is an error); the default
 * surface; else (with the reason printed) the bounds centre at the default origin. */
typedef struct placement_plan {
    const placement_cli* cli;        /* scale, size, yaw, pixel */
    const float* object_at;          /* or NULL */
    const float* origin;             /* --origin, or NULL */
    const float* sequence_origin;    /* or NULL */
    int has_object;
    float bounds_min[3], bounds_max[3];
    float up[3];                     /* all zero = +Y */
} placement_plan;
/* Before the first frame: refuses placement options without an object (has_object) and
 * --object-at with --place-at-pixel (exit code 2), reads the bounds of the asset at
 * `mesh` when there is one (1 when it cannot be read); prints why on stderr, prefixed
 * "dynem replay: ". Returns the exit code, 0 = go on. */
int placement_plan_prepare(placement_plan* p, const char* mesh);
/* first: the first depth frame (points with their grid size, or an image). Fills
 * model (when has_object), origin; prints where the object and the origin went on
 * stdout, prefixed "dynem replay: ". 0, or -1 with the reason in why. */
int placement_plan_run(const placement_plan* p, const dynem_depth_frame* points, int width, int height,
                       const dynem_depth_image* image, float model[16], float origin[3], char* why, size_t why_size);

#endif
