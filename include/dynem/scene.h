/*
 * dynem/scene.h — what a recorded sequence says about the world itself: which way is up.
 *
 * dynem builds its EM and SH in a gravity-aligned frame (+Y up). Poses from other tools
 * come in other conventions: KinectFusion-style sequences (7-Scenes) use the first
 * camera's frame (+Y down, roughly), TUM RGB-D's motion-capture world has +Z up, ARKit /
 * ARCore give +Y up. The session takes the world's up direction (dynem_session_desc.up,
 * session.h) and turns the world by dynem_up_rotation() before anything is built; this
 * header estimates that direction from the frames when the convention is unknown.
 *
 * Use:
 *   dynem_up_estimate e = {.struct_size = sizeof e};
 *   dynem_estimate_up(ctx, images, n, NULL, &e);         // depth images (ARCore, Kinect PNGs)
 *   or dynem_estimate_up_points(ctx, frames, n, NULL, &e); // point clouds (dynem_depth_frame)
 *   session_desc.up = e.up;
 *
 * Methods (plugin/scene_up.c; errors measured on real and synthetic sequences and the
 * reasons for the default: docs/SCENE.md):
 *   CAMERA    the mean of the cameras' "up" (−y image axis, OpenCV) in the world: a
 *             handheld or head-mounted device is held roughly level, so this is gravity
 *             up to the device's mean pitch and roll.
 *   FLOOR     the dominant plane orientation of the frames: surface normals from the depth
 *             images (neighbouring grid cells, turned to face the camera), the direction
 *             with the most surface area within bin_deg of it, refined by mean shift. Picks
 *             a wall or the ceiling whenever they fill more of the view than the floor.
 *   COMBINED  the room's plane axes (axial: a floor and a ceiling, or facing walls, count
 *             alike): the dominant one, the dominant one orthogonal to it (within 10°),
 *             and their cross product; up is the axis nearest CAMERA, on its side, refined
 *             on its own normals. CAMERA's error only has to stay below 45° (the axes are
 *             90° apart), the result's error is the planes'. With one plane axis only: that
 *             axis or the direction across it nearest CAMERA. Falls back to CAMERA (method
 *             reported) without normals or when the result is beyond cone_deg of CAMERA.
 *
 * CONTRACT
 * - Bad input → DYNEM_ERROR_INVALID_ARGUMENT with a message, *out unchanged: NULL with a
 *   non-zero count, count outside 1 … DYNEM_UP_MAX_FRAMES, a pose that is not rigid
 *   (dynem/acquire.h's rule), intrinsics not finite or fx, fy ≤ 0, an image size outside
 *   3 … 16384, an unknown depth format, a stride shorter than a row, desc values outside
 *   their ranges. Frames with too few measured pixels simply contribute no normals.
 * - The cameras' y axes cancelling out (their mean shorter than 1e-6: as many frames
 *   upside down as upright) leave no camera up: camera_up is 0,0,0, CAMERA and COMBINED
 *   fall back to FLOOR (method reported); with no plane normal either,
 *   DYNEM_ERROR_INVALID_ARGUMENT with a message, *out unchanged.
 * - Deterministic (no randomness), single-threaded, memory O(normals) (at most about
 *   40 × 30 per frame).
 * - The result is a unit vector in the poses' world frame.
 *
 * LIMITS: at most DYNEM_UP_MAX_FRAMES frames per call; each frame's own limits are the
 * acquirer's (dynem/acquire.h: point_count ≤ 2^26, pose and intrinsics ranges).
 */
#ifndef DYNEM_SCENE_H
#define DYNEM_SCENE_H

#include "dynem/acquire.h"

#ifdef __cplusplus
extern "C" {
#endif

#define DYNEM_UP_MAX_FRAMES 10000

typedef enum dynem_up_method {
    DYNEM_UP_METHOD_DEFAULT = 0, /* = COMBINED (the most accurate on the sequences measured) */
    DYNEM_UP_METHOD_CAMERA,      /* mean camera up */
    DYNEM_UP_METHOD_FLOOR,       /* dominant plane normal, any orientation */
    DYNEM_UP_METHOD_COMBINED     /* the room's plane axis nearest CAMERA */
} dynem_up_method;

typedef struct dynem_up_desc {
    uint32_t struct_size;        /* 0 or sizeof(dynem_up_desc) */
    dynem_up_method method;      /* 0 = DEFAULT */
    float cone_deg;              /* COMBINED: the result is refused (CAMERA used) when farther
                                    than this from the cameras' up; 0 = 60; (0, 90] */
    float bin_deg;               /* normals within this angle of a direction support it;
                                    0 = 15; (0, 45] */
    int grid_columns;            /* normals from a grid of about this many columns per frame
                                    (longer baselines, less depth noise); 0 = 40; 8 … 1024 */
    float min_support;           /* COMBINED: least fraction of the normals' area on the
                                    second plane axis to use it; 0 = 0.02; [0, 1] */
} dynem_up_desc;

typedef struct dynem_up_estimate {
    uint32_t struct_size;        /* set by the caller: 0 or sizeof(dynem_up_estimate) */
    float up[3];                 /* unit, world frame: the method's result */
    dynem_up_method method;      /* the method that gave up (COMBINED may fall back to CAMERA) */
    float camera_up[3];          /* CAMERA's result (0,0,0 when the cameras' y axes cancel) */
    float floor_up[3];           /* FLOOR's result (0,0,0 when no normal was found) */
    float combined_up[3];        /* COMBINED's result (0,0,0 when it fell back to CAMERA) */
    float camera_spread_deg;     /* RMS angle of the cameras' up around camera_up */
    float support;               /* fraction of the normals' area within bin_deg of up
                                    (COMBINED: of ±up; 0 for CAMERA) */
    uint32_t normals;            /* normals used */
} dynem_up_estimate;

/* From depth images with their poses (dynem_depth_image: any of its depth formats; the
 * confidence image is ignored). desc may be NULL (defaults). */
DYNEM_API dynem_status dynem_estimate_up(dynem_context* ctx, const dynem_depth_image* images, int count,
                                         const dynem_up_desc* desc, dynem_up_estimate* out);
/* From point clouds (dynem_depth_frame: points in the depth camera's frame, projected into
 * camera.width × camera.height with its intrinsics to find neighbours; the camera's size must
 * be given, no 0 × 0 default). Points with confidence < 0.5 are ignored. */
DYNEM_API dynem_status dynem_estimate_up_points(dynem_context* ctx, const dynem_depth_frame* frames, int count,
                                                const dynem_up_desc* desc, dynem_up_estimate* out);

/* The rotation the session applies to its world (dynem_session_desc.up): the smallest
 * rotation taking unit(up) to +Y, row-major 3×3 (world → gravity-aligned). up = 0,0,0 or
 * any positive multiple of +Y gives the identity exactly; up antiparallel to +Y (within
 * 1e-6 rad) gives the 180° turn about X (y → −y, z → −z), so a KinectFusion-style world
 * keeps its x axis. Not finite, or shorter than 1e-30 but not all zero:
 * DYNEM_ERROR_INVALID_ARGUMENT, out untouched. The aligned frame is defined up to a turn
 * about the up axis: this choice keeps the world's azimuth as far as it can. */
DYNEM_API dynem_status dynem_up_rotation(const float up[3], float world_to_aligned[9]);

#ifdef __cplusplus
}
#endif

#endif
