/* cli_sh_image.h — SH coefficients of a lat-long image file, as `dynem sh` computes them,
 * for the commands that take lighting (`dynem sh`, `dynem render --sh`). */
#ifndef DYNEM_CLI_SH_IMAGE_H
#define DYNEM_CLI_SH_IMAGE_H

#include "dynem/sh.h"

#include <stddef.h>

/* Loads a .hdr/.pfm/.exr lat-long image (EXR alpha = known mask) and projects it to
 * `bands` bands with the library's projector at `level` (1 = exact; dynem/sh.h), no
 * window: c[0 .. bands²). 0, or -1 with dynem_last_error() set. */
int dynem_cli_sh_project_image(const char* path, int bands, int level, float (*c)[3]);

/* 1 when path names an image dynem_image_load reads (.hdr, .pfm, .exr, any case). */
int dynem_cli_is_image_path(const char* path);

/* Lighting for a renderer from either a `dynem sh --json` file or an image (projected as
 * `dynem sh IMAGE --json` does: 5 bands, exact, no window). *coeffs is malloc'd (bands²
 * triples). 0, or -1 with a one-line message in err. */
int dynem_cli_sh_read(const char* path, int* bands, float** coeffs, char* err, size_t err_size);

#endif
