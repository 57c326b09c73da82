/* png_io.c — libpng helpers for the CLI. */
#include "png_io.h"

#include <png.h>
#include <stdio.h>
#include <stdlib.h>

int dynem_png_write(const char* path, const uint8_t* pixels, int width, int height, int channels)
{
    png_image img = {.version = PNG_IMAGE_VERSION, .width = (png_uint_32)width, .height = (png_uint_32)height,
                     .format = channels == 1 ? PNG_FORMAT_GRAY : (channels == 4 ? PNG_FORMAT_RGBA : PNG_FORMAT_RGB)};
    if (!png_image_write_to_file(&img, path, 0, pixels, 0, NULL)) {
        fprintf(stderr, "dynem: cannot write %s: %s\n", path, img.message);
        return -1;
    }
    return 0;
}

int dynem_png_read(const char* path, void** out, int* width, int* height, int* channels)
{
    png_image img = {.version = PNG_IMAGE_VERSION};
    if (!png_image_begin_read_from_file(&img, path)) {
        fprintf(stderr, "dynem: cannot read %s: %s\n", path, img.message);
        return -1;
    }
    int sixteen = (img.format & PNG_FORMAT_FLAG_LINEAR) && !(img.format & PNG_FORMAT_FLAG_COLOR);
    img.format = sixteen ? PNG_FORMAT_LINEAR_Y : PNG_FORMAT_RGB;
    size_t size = PNG_IMAGE_SIZE(img);
    void* buf = malloc(size);
    if (!buf) {
        png_image_free(&img);
        fprintf(stderr, "dynem: out of memory reading %s\n", path);
        return -1;
    }
    if (!png_image_finish_read(&img, NULL, buf, 0, NULL)) {
        fprintf(stderr, "dynem: cannot decode %s: %s\n", path, img.message);
        free(buf);
        return -1;
    }
    *out = buf;
    *width = (int)img.width, *height = (int)img.height, *channels = sixteen ? 1 : 3;
    return 0;
}
