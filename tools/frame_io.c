/* frame_io.c — PNG frames through libpng's simplified API, and contact sheets. */
#include "frame_io.h"
#include "png_io.h"

#include <math.h>
#include <png.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int dynem_tool_fail(char* err, size_t err_size, const char* fmt, ...)
{
    if (err && err_size) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err, err_size, fmt, ap);
        va_end(ap);
    }
    return -1;
}

int dynem_frame_png_write(const char* path, int width, int height, const uint8_t* rgba, char* err, size_t err_size)
{
    if (!path || !rgba || width <= 0 || height <= 0 || width > 65535 || height > 65535)
        return dynem_tool_fail(err, err_size, "png_write: bad arguments (%dx%d)", width, height);
    png_image image;
    memset(&image, 0, sizeof image);
    image.version = PNG_IMAGE_VERSION;
    image.width = (png_uint_32)width;
    image.height = (png_uint_32)height;
    image.format = PNG_FORMAT_RGBA;
    if (!png_image_write_to_file(&image, path, 0, rgba, width * 4, NULL)) {
        int r = dynem_tool_fail(err, err_size, "png_write %s: %s", path, image.message);
        png_image_free(&image);
        return r;
    }
    return 0;
}

int dynem_frame_png_read(const char* path, int* width, int* height, uint8_t** out_rgba, char* err, size_t err_size)
{
    if (!path || !width || !height || !out_rgba) return dynem_tool_fail(err, err_size, "png_read: NULL argument");
    return dynem_png_read_8bit(path, 4, out_rgba, width, height, err, err_size);
}

int dynem_contact_sheet(const uint8_t* const* frames, int count, int width, int height,
                        const dynem_contact_sheet_desc* desc, uint8_t** out_rgba, int* out_width, int* out_height,
                        char* err, size_t err_size)
{
    if (!frames || count <= 0 || width <= 0 || height <= 0 || !out_rgba || !out_width || !out_height)
        return dynem_tool_fail(err, err_size, "contact_sheet: bad arguments");
    for (int i = 0; i < count; ++i)
        if (!frames[i]) return dynem_tool_fail(err, err_size, "contact_sheet: frame %d is NULL", i);
    dynem_contact_sheet_desc d = desc ? *desc : (dynem_contact_sheet_desc){0};
    int columns = d.columns > 0 ? d.columns : (int)ceil(sqrt((double)count));
    int tw = d.thumb_width > 0 ? d.thumb_width : 320;
    if (tw > width) tw = width;
    int th = (int)((long)height * tw / width);
    if (th < 1) th = 1;
    int gap = d.gap > 0 ? d.gap : 4;
    int rows = (count + columns - 1) / columns;
    long sw = (long)columns * (tw + gap) + gap, sh = (long)rows * (th + gap) + gap;
    if (sw > 32768 || sh > 32768) return dynem_tool_fail(err, err_size, "contact_sheet: %ldx%ld is too large", sw, sh);
    uint8_t* sheet = malloc((size_t)sw * sh * 4);
    if (!sheet) return dynem_tool_fail(err, err_size, "contact_sheet: out of memory");
    for (long i = 0; i < sw * sh; ++i) sheet[4 * i] = sheet[4 * i + 1] = sheet[4 * i + 2] = 96, sheet[4 * i + 3] = 255;
    for (int f = 0; f < count; ++f) {
        long ox = gap + (long)(f % columns) * (tw + gap), oy = gap + (long)(f / columns) * (th + gap);
        for (int y = 0; y < th; ++y) {
            int y0 = (int)((long)y * height / th), y1 = (int)((long)(y + 1) * height / th);
            if (y1 <= y0) y1 = y0 + 1;
            for (int x = 0; x < tw; ++x) {
                int x0 = (int)((long)x * width / tw), x1 = (int)((long)(x + 1) * width / tw);
                if (x1 <= x0) x1 = x0 + 1;
                unsigned sum[4] = {0, 0, 0, 0}, n = 0;
                for (int sy = y0; sy < y1; ++sy)
                    for (int sx = x0; sx < x1; ++sx, ++n)
                        for (int c = 0; c < 4; ++c) sum[c] += frames[f][((size_t)sy * width + sx) * 4 + c];
                uint8_t* dst = sheet + ((size_t)(oy + y) * sw + ox + x) * 4;
                for (int c = 0; c < 3; ++c) dst[c] = (uint8_t)((sum[c] + n / 2) / n);
                dst[3] = 255;
            }
        }
    }
    *out_rgba = sheet;
    *out_width = (int)sw;
    *out_height = (int)sh;
    return 0;
}

int dynem_contact_sheet_write(const char* path, const uint8_t* const* frames, int count, int width, int height,
                              const dynem_contact_sheet_desc* desc, char* err, size_t err_size)
{
    uint8_t* sheet = NULL;
    int w = 0, h = 0;
    if (dynem_contact_sheet(frames, count, width, height, desc, &sheet, &w, &h, err, err_size)) return -1;
    int r = dynem_frame_png_write(path, w, h, sheet, err, err_size);
    free(sheet);
    return r;
}
