/* cli_sh_image.c — lat-long image → SH coefficients, shared by `dynem sh` and
 * `dynem render --sh`, so that both give the same numbers for the same file. */
#include "cli_sh_image.h"
#include "frame_io.h"
#include "render_tool.h"

#include "dynem/image.h"

#include <stdlib.h>
#include <string.h>
#include <strings.h>

int dynem_cli_sh_project_image(const char* path, int bands, int level, float (*c)[3])
{
    dynem_image img;
    if (dynem_image_load(path, &img)) return -1;
    dynem_sh_projector* p = NULL;
    dynem_sh_projector_desc d = {.width = img.width, .height = img.height, .bands = bands, .level = level};
    dynem_em_view em = {.width = img.width, .height = img.height, .colour = img.rgb, .known = img.known};
    int rc = dynem_sh_projector_create(&d, &p) || dynem_sh_projector_project(p, &em, c) ? -1 : 0;
    dynem_sh_projector_destroy(p);
    dynem_image_free(&img);
    return rc;
}

int dynem_cli_is_image_path(const char* path)
{
    const char* dot = strrchr(path, '.');
    return dot && (!strcasecmp(dot, ".hdr") || !strcasecmp(dot, ".pfm") || !strcasecmp(dot, ".exr"));
}

int dynem_cli_sh_read(const char* path, int* bands, float** coeffs, char* err, size_t err_size)
{
    if (!dynem_cli_is_image_path(path)) return dynem_sh_json_read(path, bands, coeffs, err, err_size);
    enum { IMAGE_BANDS = 5 }; /* dynem sh's default */
    float (*c)[3] = malloc(sizeof *c * IMAGE_BANDS * IMAGE_BANDS);
    *coeffs = NULL;
    if (!c) return dynem_tool_fail(err, err_size, "out of memory");
    if (dynem_cli_sh_project_image(path, IMAGE_BANDS, 1, c)) {
        free(c);
        return dynem_tool_fail(err, err_size, "%s", dynem_last_error());
    }
    *bands = IMAGE_BANDS, *coeffs = &c[0][0];
    return 0;
}
