/* colour_convert.c — colour frames copied and converted: the tight copy the acquirer's
 * pairing ring and the session's queue keep (YUV_420_888 turned into NV21, so the stages
 * see one 4:2:0 layout), and a frame as 8-bit RGBA (dynem/acquire.h,
 * dynem_colour_frame_to_rgba8): the camera image a renderer draws behind the object,
 * converted with the acquirer's own NV21 formula so both see the same pixels. */
#include "acquire_internal.h"

#include <math.h>
#include <string.h>

/* Where a 4:2:0 frame's U and V samples are: sample i of chroma row y is at
 * u + y·u_stride + i·pixel_stride (and the same for v). NV21 is the case V, U interleaved
 * in one plane: v = planes[1], u = planes[1] + 1, pixel stride 2. */
typedef struct chroma_planes {
    const uint8_t *u, *v;
    int u_stride, v_stride, pixel_stride;
} chroma_planes;

static chroma_planes chroma_of(const dynem_colour_frame* c)
{
    if (c->format == DYNEM_PIXEL_NV21)
        return (chroma_planes){c->planes[1] + 1, c->planes[1], c->strides[1], c->strides[1], 2};
    return (chroma_planes){c->planes[1], c->planes[2], c->strides[1], c->strides[2], c->chroma_pixel_stride};
}

size_t dynem__colour_copy_bytes(const dynem_colour_frame* c)
{
    const size_t w = (size_t)c->camera.width, h = (size_t)c->camera.height;
    return c->format == DYNEM_PIXEL_RGBA8 ? 4 * w * h : w * h + w * (h / 2);
}

/* Chroma rows as NV21's interleaved V, U (w bytes each, tight). */
static void copy_chroma_as_vu(const dynem_colour_frame* c, uint8_t* vu)
{
    const chroma_planes ch = chroma_of(c);
    const int w = c->camera.width, half = w / 2, ps = ch.pixel_stride;
    for (int y = 0; y < c->camera.height / 2; ++y, vu += w) {
        const uint8_t* u = ch.u + (size_t)y * ch.u_stride;
        const uint8_t* v = ch.v + (size_t)y * ch.v_stride;
        for (int i = 0; i < half; ++i) vu[2 * i] = v[i * ps], vu[2 * i + 1] = u[i * ps];
    }
}

void dynem__colour_copy(const dynem_colour_frame* c, uint8_t* dst, dynem_colour_frame* out)
{
    const int w = c->camera.width, h = c->camera.height;
    const bool rgba = c->format == DYNEM_PIXEL_RGBA8;
    const size_t row = rgba ? 4 * (size_t)w : (size_t)w;
    for (int y = 0; y < h; ++y) memcpy(dst + row * y, c->planes[0] + (size_t)c->strides[0] * y, row);
    *out = *c;
    out->planes[0] = dst, out->strides[0] = (int)row;
    out->planes[1] = out->planes[2] = NULL, out->strides[1] = out->strides[2] = 0;
    out->chroma_pixel_stride = 0;
    if (rgba) return;
    uint8_t* vu = dst + row * h;
    if (c->format == DYNEM_PIXEL_NV21)
        for (int y = 0; y < h / 2; ++y) memcpy(vu + (size_t)w * y, c->planes[1] + (size_t)c->strides[1] * y, (size_t)w);
    else
        copy_chroma_as_vu(c, vu);
    out->format = DYNEM_PIXEL_NV21;
    out->planes[1] = vu, out->strides[1] = w;
}

static void yuv_to_rgba8(const dynem_colour_frame* c, uint8_t* out)
{
    const int w = c->camera.width, h = c->camera.height;
    const chroma_planes ch = chroma_of(c);
    for (int y = 0; y < h; ++y) {
        const uint8_t* luma = c->planes[0] + (size_t)y * c->strides[0];
        const uint8_t* u_row = ch.u + (size_t)(y / 2) * ch.u_stride;
        const uint8_t* v_row = ch.v + (size_t)(y / 2) * ch.v_stride;
        uint8_t* p = out + 4 * (size_t)y * w;
        for (int x = 0; x < w; ++x, p += 4) {
            const size_t i = (size_t)(x / 2) * ch.pixel_stride; /* 4:2:0 */
            float rgb[3];
            dynem__yuv_to_rgb(luma[x], u_row[i], v_row[i], rgb);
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
    char buf[160];
    const char* problem = dynem__colour_frame_problem(&c, buf, sizeof buf); /* also fills default strides */
    if (problem) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: %s", fn, problem);
    if (c.format == DYNEM_PIXEL_RGBA8) copy_rgba8(&c, out);
    else yuv_to_rgba8(&c, out);
    return DYNEM_OK;
}
