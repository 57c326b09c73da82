/* render_scene.h — procedural scenes for the renderer's tests, bench and `dynem render`
 * (until baked assets are wired in), and a CPU reference rasteriser in double.
 *
 * Meshes carry analytic unshadowed transfer T_lm = (Â_l/π) Y_lm(n), so a reference can
 * shade any rotation without the renderer's SH rotation: Σ T'L' = Σ (Â_l/π) Y_lm(R n) L_lm. */
#ifndef DYNEM_RENDER_SCENE_H
#define DYNEM_RENDER_SCENE_H

#include "dynem/render.h"
#include <stdint.h>

typedef struct dynem_scene_mesh {
    uint32_t vertex_count, index_count;
    float* positions;  /* 3 per vertex */
    float* normals;    /* 3 per vertex (the transfer's normal: analytic transfer) */
    float* texcoords;  /* 2 per vertex */
    uint32_t* indices;
    int bands;
    float* transfer;   /* bands² per vertex */
    float* transfer_without; /* planes only: the object-absent transfer */
    float* occlusion;  /* planes only: k in transfer_with = k · analytic(normals) */
} dynem_scene_mesh;

/* Clamped-cosine SH convolution weight Â_l (closed form, any l). */
double dynem_scene_a_hat(int l);
/* UV sphere, radius r, centred at c; analytic transfer for `bands`. */
int dynem_scene_sphere(int slices, int stacks, float r, const float c[3], int bands, dynem_scene_mesh* out);
/* "Blobby" closed mesh of about 35k vertices (bunny-sized: stands on y = 0, ~0.15 m tall),
 * a displaced sphere; analytic transfer of its normals. */
int dynem_scene_blob(int bands, dynem_scene_mesh* out);
/* Shadow plane: res×res grid, half-size `half`, height y, under a sphere at (cx, cz) of
 * radius r: transfer_without = analytic cosine (up), transfer_with = k · analytic
 * transfer of a normal tilted away from the sphere, k = 1 − 0.85 exp(−d²/r²). */
int dynem_scene_plane(int res, float half, float y, float cx, float cz, float r, int bands, dynem_scene_mesh* out);
void dynem_scene_mesh_free(dynem_scene_mesh* m);

/* Test lighting, world frame: ambient + a warm key light from the upper front-left,
 * band-limited (a smooth lobe), bands² × RGB. */
void dynem_scene_lighting(int bands, float* out);

/* Radiance transfer sum S_v = Σ (Â_l/π) Y_lm(R n_v) L_lm (double), for analytic meshes:
 * rot = object rotation (3×3 column-major), sh = world lighting. out: 3 per vertex. */
void dynem_scene_vertex_radiance(const dynem_scene_mesh* m, const double rot[9], int bands, const float* sh,
                                 const float* k_or_null, double* out);

typedef struct dynem_ref_frame {
    dynem_camera camera;           /* pinhole (distortion ignored), as the renderer's frame desc */
    float near_plane, far_plane;   /* metres; 0 = 0.05 and 100 */
    float model[16];               /* all zero = identity */
    const uint8_t* background;     /* camera size, top row first; NULL = black */
    const dynem_scene_mesh* mesh;
    const double* radiance;        /* S_v per vertex (3) */
    double albedo[3];              /* linear */
    double correction[12];         /* [M | b]; all zero = identity */
    const dynem_scene_mesh* plane;
    const double* e_with;          /* luminance per plane vertex */
    const double* e_without;
    const double* fade;            /* border fade per plane vertex; NULL = 1 */
    double shadow_color[3];        /* linear */
    double shadow_opacity;
} dynem_ref_frame;

/* Rasterises in double with pixel-centre sampling, perspective-correct interpolation and
 * a depth test, the renderer's shading and compositing. out: RGBA8 top-first; mask (may be
 * NULL): 0 background, 1 plane, 2 object, per pixel; alpha_out (may be NULL): the
 * plane's alpha per pixel (−1 where there is no plane). */
void dynem_ref_render(const dynem_ref_frame* f, uint8_t* out, uint8_t* mask, double* alpha_out);

/* sRGB transfer (IEC 61966-2-1). */
double dynem_srgb_encode(double linear);
double dynem_srgb_decode(double encoded);

/* Camera-to-world pose (OpenCV axes: z toward target, y toward world −Y) at eye. */
void dynem_scene_look_at(const double eye[3], const double target[3], float pose[16]);

/* PSNR (dB, RGB) of a against ref over pixels whose 3×3 neighbourhood in mask equals
 * `want` (no silhouette pixels); count = pixels used. 99 when identical. */
double dynem_ref_psnr(const uint8_t* a, const uint8_t* ref, const uint8_t* mask, int w, int h, int want, int* count);
/* Fills m->transfer (allocating it) with analytic unshadowed transfer of m->normals. */
int dynem_scene_analytic_transfer(dynem_scene_mesh* m, int bands);

#endif
