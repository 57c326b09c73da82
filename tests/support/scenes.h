/* scenes.h — a small reader of the 7-Scenes frames in ../shared/data/rgbd/7scenes (test
 * support: the dynem_testsupport library; stb_image, not `dynem replay`'s reader in
 * tools/, so tests that compare against replay compare two readers).
 *
 *   char dir[4096];
 *   if (dynem__scenes_dir(dir, sizeof dir)) return 77;          // absent: skip
 *   float K[4]; dynem__scenes_intrinsics(dir, K);               // fx fy cx cy (640×480)
 *   dynem__scenes_frame f; dynem__scenes_load(dir, 150, &f);    // frame-000150.*
 *   dynem__scenes_points(&f, K, 2, points, &n);                 // every 2nd pixel
 *   dynem__scenes_free(&f);
 *
 * Frames: depth PNG 16-bit millimetres (0 = none), colour PNG as RGBA8, pose text
 * (row-major 4×4 camera → world, made column-major here); timestamp = id / 30 s. */
#ifndef DYNEM_TESTS_SCENES_H
#define DYNEM_TESTS_SCENES_H

#include <stddef.h>
#include <stdint.h>

typedef struct dynem__scenes_frame {
    uint16_t* depth;            /* width × height millimetres */
    int width, height;
    uint8_t* rgba;              /* colour_width × colour_height × 4 */
    int colour_width, colour_height;
    float pose[16];             /* camera → world, column-major */
    double timestamp;
} dynem__scenes_frame;

/* The 7-Scenes directory ($DYNEM_DATA_DIR or the build's data dir + /rgbd/7scenes) into
 * dir; 0 when it exists, -1 (with a note on stderr) when it does not. */
int dynem__scenes_dir(const char* data_dir, char* dir, size_t n);
/* camera-intrinsics.txt: K = fx, fy, cx, cy. 0 or -1. */
int dynem__scenes_intrinsics(const char* dir, float K[4]);
/* Frame `id` (frame-%06d.*); 0, or -1 with nothing allocated. */
int dynem__scenes_load(const char* dir, int id, dynem__scenes_frame* f);
void dynem__scenes_free(dynem__scenes_frame* f);
/* The frame's measured pixels (every step-th in x and y, starting at 0) as a point cloud
 * of the RGB-D image of (width/step) × (height/step): (x, y, z, 1) with z = mm / 1000 and
 * x = ((float)(step·i) − cx) / fx · z (float, in that order), row by row, unmeasured
 * pixels left out. points: room for (width/step)·(height/step)·4 floats. */
void dynem__scenes_points(const dynem__scenes_frame* f, const float K[4], int step, float* points, uint32_t* count);

#endif
