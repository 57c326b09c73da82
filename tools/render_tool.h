/* render_tool.h — helpers the tools share around the renderer: procedural assets (for
 * tests, the bench and `dynem render --procedural`), SH coefficient files in
 * `dynem sh --json` format, and a default camera framing an asset. Baked glTF assets are
 * loaded by the library: dynem_render_asset_load (dynem/render.h). */
#ifndef DYNEM_RENDER_TOOL_H
#define DYNEM_RENDER_TOOL_H

#include "dynem/render.h"
#include <stddef.h>

/* "sphere" (r 0.1 m) or "blob" (~35k vertices, bunny-sized): analytic unshadowed transfer
 * (5 bands) and a shadow plane with a soft synthetic contact shadow. 0 or -1 + message. */
int dynem_tool_procedural_asset(dynem_renderer* r, const char* name, dynem_render_asset** out, char* err,
                                size_t err_size);

/* Reads {"bands": N, "window": "...", "coeffs": [[r, g, b], ...]} (N² triples). *coeffs is
 * malloc'd. 0 or -1 with a message. */
int dynem_sh_json_read(const char* path, int* bands, float** coeffs, char* err, size_t err_size);

/* A camera looking at the bounds' centre from the front-above-left, framing them, and
 * near/far planes around them. */
void dynem_render_default_camera(const float bounds_min[3], const float bounds_max[3], uint32_t width,
                                 uint32_t height, dynem_camera* out, float* near_plane, float* far_plane);

#endif
