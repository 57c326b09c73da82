/* colour_convert.c — a colour frame as 8-bit RGBA (dynem/acquire.h,
 * dynem_colour_frame_to_rgba8): the camera image a renderer draws behind the object,
 * converted with the acquirer's own NV21 formula so both see the same pixels. */
#include "acquire_internal.h"

#include <math.h>
#include <string.h>

static void nv21_to_rgba8(const dynem_colour_frame* c, uint8_t* out)
{
    const int w = c->camera.width, h = c->camera.height;
    for (int y = 0; y < h; ++y) {
        const uint8_t* luma = c->planes[0] + (size_t)y * c->strides[0];
        const uint8_t* vu_row = c->planes[1] + (size_t)(y / 2) * c->strides[1];
        uint8_t* p = out + 4 * (size_t)y * w;
        for (int x = 0; x < w; ++x, p += 4) {
            const uint8_t* vu = vu_row + (x & ~1); /* 4:2:0, V then U */
            float rgb[3];
            dynem__yuv_to_rgb(luma[x], vu[1], vu[0], rgb);
            for (int k = 0; k < 3; ++k) p[k] = (uint8_t)lrintf(fminf(fmaxf(rgb[k], 0), 255));
            p[3] = 255;
        }
    }
}

static void copy_rgba8(const dynem_colour_frame* c, uint8_t* out)
{
    const size_t row = 4 * (size_t)c->camera.width;
    for (int y = 0; y < c->camera.height; ++y) memcpy(out + row * y, c->planes[0] + (size_t)c->strides[0] * y, row);
}

dynem_status dynem_colour_frame_to_rgba8(const dynem_colour_frame* frame, uint8_t* out)
{
    const char* fn = "dynem_colour_frame_to_rgba8";
    if (!frame || !out)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: %s is NULL", fn, frame ? "out" : "frame");
    dynem_colour_frame c;
    dynem_status st = dynem__read_desc(NULL, &c, sizeof c, frame, "dynem_colour_frame");
    if (st != DYNEM_OK) return st;
    char buf[128];
    const char* problem = dynem__colour_frame_problem(&c, buf, sizeof buf); /* also fills default strides */
    if (problem) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: %s", fn, problem);
    if (c.format == DYNEM_PIXEL_NV21) nv21_to_rgba8(&c, out);
    else copy_rgba8(&c, out);
    return DYNEM_OK;
}
