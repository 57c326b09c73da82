/* render_asset.h — what the tools render: a baked glTF (through the importer,
 * dynem/asset.h, when the build has it) or a procedural scene, uploaded as render meshes
 * (one per glTF primitive, own base colour) plus the shadow plane; and SH coefficient
 * files in `dynem sh --json` format. For `dynem render` and `dynem replay --mesh`. */
#ifndef DYNEM_RENDER_ASSET_H
#define DYNEM_RENDER_ASSET_H

#include "dynem/render.h"
#include <stddef.h>

typedef struct dynem_render_asset {
    int mesh_count;
    dynem_render_mesh** meshes;
    dynem_render_plane* plane;     /* NULL if the asset has none */
    float bounds_min[3], bounds_max[3];
    int bands;                     /* transfer bands (3 for the cosine fallback) */
    uint32_t vertex_count;         /* all meshes together */
} dynem_render_asset;

/* A baked .glb/.gltf: transfer from its _DYNEM_T* attributes, the _DYNEM_PLANE shadow
 * plane, base colour factor and texture (PNG/JPEG decoded with stb_image). No transfer:
 * fails unless cosine_fallback. 0 or -1 with a message in err. */
int dynem_render_asset_load(dynem_context* ctx, dynem_renderer* r, const char* path, int cosine_fallback,
                            dynem_render_asset* out, char* err, size_t err_size);
/* "sphere" (r 0.1 m) or "blob" (~35k vertices, bunny-sized): analytic unshadowed transfer
 * (5 bands) and a shadow plane with a soft synthetic contact shadow. */
int dynem_render_asset_procedural(dynem_context* ctx, dynem_renderer* r, const char* name, dynem_render_asset* out,
                                  char* err, size_t err_size);
void dynem_render_asset_free(dynem_render_asset* a);

/* Draws every mesh of the asset with one frame desc (its mesh/plane fields are filled in:
 * clear, background and plane on the first draw only). */
dynem_status dynem_render_asset_draw(dynem_renderer* r, const dynem_render_asset* a, const dynem_render_frame_desc* d);

/* Reads {"bands": N, "window": "...", "coeffs": [[r, g, b], ...]} (N² triples). *coeffs is
 * malloc'd. 0 or -1 with a message. */
int dynem_sh_json_read(const char* path, int* bands, float** coeffs, char* err, size_t err_size);

/* A camera looking at the bounds' centre from the front-above-left, framing them. */
void dynem_render_default_camera(const float bounds_min[3], const float bounds_max[3], uint32_t width,
                                 uint32_t height, dynem_render_camera* out);

#endif
