/* png_io.c — libpng helpers for the CLI (png_io.h). Colour goes through the simplified
 * API; depth through the low-level API with no transformation requested, so libpng
 * hands back the stored samples (the simplified API would gamma-convert them). */
#include "png_io.h"

#include "frame_io.h"

#include <errno.h>
#include <png.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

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

int dynem_png_check_file(const char* path, char* err, size_t err_size)
{
    struct stat st;
    if (stat(path, &st)) return dynem_tool_fail(err, err_size, "%s: %s", path, strerror(errno));
    if (!S_ISREG(st.st_mode)) return dynem_tool_fail(err, err_size, "%s is not a regular file", path);
    if (st.st_size == 0) return dynem_tool_fail(err, err_size, "%s is empty (0 bytes), not a PNG image", path);
    FILE* f = fopen(path, "rb");
    if (!f) return dynem_tool_fail(err, err_size, "%s: %s", path, strerror(errno));
    png_byte sig[8];
    size_t got = fread(sig, 1, sizeof sig, f);
    fclose(f);
    if (got != sizeof sig || png_sig_cmp(sig, 0, sizeof sig))
        return dynem_tool_fail(err, err_size, "%s is not a PNG file (no PNG signature)", path);
    return 0;
}

/* libpng's "Read Error" means the file ended before the image did. */
static int fail_decode(char* err, size_t err_size, const char* path, const char* libpng_message)
{
    if (strstr(libpng_message, "Read Error"))
        return dynem_tool_fail(err, err_size, "%s is truncated (the file ends inside the image data)", path);
    return dynem_tool_fail(err, err_size, "%s is a corrupt PNG (%s)", path, libpng_message);
}

static int fail_too_large(char* err, size_t err_size, const char* path, unsigned w, unsigned h)
{
    return dynem_tool_fail(err, err_size, "%s is %ux%u: PNG frames are limited to %d pixels on a side", path, w, h,
                           DYNEM_PNG_MAX_SIDE);
}

int dynem_png_read_8bit(const char* path, int channels, uint8_t** out, int* width, int* height, char* err,
                        size_t err_size)
{
    *out = NULL;
    if (dynem_png_check_file(path, err, err_size)) return -1;
    png_image img = {.version = PNG_IMAGE_VERSION};
    if (!png_image_begin_read_from_file(&img, path)) return fail_decode(err, err_size, path, img.message);
    if (img.width == 0 || img.height == 0 || img.width > DYNEM_PNG_MAX_SIDE || img.height > DYNEM_PNG_MAX_SIDE) {
        png_image_free(&img);
        return fail_too_large(err, err_size, path, img.width, img.height);
    }
    img.format = channels == 4 ? PNG_FORMAT_RGBA : PNG_FORMAT_RGB;
    uint8_t* buf = malloc(PNG_IMAGE_SIZE(img));
    if (!buf) {
        png_image_free(&img);
        return dynem_tool_fail(err, err_size, "%s: out of memory (%ux%u)", path, img.width, img.height);
    }
    if (!png_image_finish_read(&img, NULL, buf, 0, NULL)) {
        free(buf);
        png_image_free(&img);
        return fail_decode(err, err_size, path, img.message);
    }
    *out = buf;
    *width = (int)img.width, *height = (int)img.height;
    return 0;
}

int dynem_png_read_rgb8(const char* path, uint8_t** out, int* width, int* height, char* err, size_t err_size)
{
    return dynem_png_read_8bit(path, 3, out, width, height, err, err_size);
}

/* ------------------------------------------------------------- depth */

static void on_png_error(png_structp png, png_const_charp message)
{
    snprintf(png_get_error_ptr(png), 256, "%s", message);
    png_longjmp(png, 1);
}

static void on_png_warning(png_structp png, png_const_charp message) { (void)png, (void)message; }

static const char* colour_type_name(int colour_type)
{
    switch (colour_type) {
    case PNG_COLOR_TYPE_GRAY: return "greyscale";
    case PNG_COLOR_TYPE_GRAY_ALPHA: return "grey+alpha";
    case PNG_COLOR_TYPE_RGB: return "RGB";
    case PNG_COLOR_TYPE_RGB_ALPHA: return "RGBA";
    case PNG_COLOR_TYPE_PALETTE: return "palette";
    default: return "unknown colour type";
    }
}

/* Everything that can longjmp lives here, so the caller's locals are never clobbered.
 * No png_set_gamma / png_set_alpha_mode / png_set_expand: with no transformation
 * requested, libpng returns the samples as stored and only parses the ancillary chunks. */
static int read_depth_rows(png_structp png, png_infop info, FILE* f, const char* path, char* libpng_message,
                           uint16_t** out, int* width, int* height, char* err, size_t err_size)
{
    uint16_t* volatile pixels = NULL;
    if (setjmp(png_jmpbuf(png))) {
        free(pixels);
        return fail_decode(err, err_size, path, libpng_message);
    }
    png_init_io(png, f);
    png_read_info(png, info);
    png_uint_32 w, h;
    int bit_depth, colour_type;
    png_get_IHDR(png, info, &w, &h, &bit_depth, &colour_type, NULL, NULL, NULL);
    if (bit_depth != 16 || colour_type != PNG_COLOR_TYPE_GRAY)
        return dynem_tool_fail(err, err_size, "%s is a %d-bit %s PNG; a depth image must be 16-bit greyscale (one channel)",
                               path, bit_depth, colour_type_name(colour_type));
    if (w > DYNEM_PNG_MAX_SIDE || h > DYNEM_PNG_MAX_SIDE) return fail_too_large(err, err_size, path, w, h);
    if (*width > 0 && *height > 0 && (w != (png_uint_32)*width || h != (png_uint_32)*height))
        return dynem_tool_fail(err, err_size, "%s is %ux%u, expected %dx%d", path, w, h, *width, *height);
    pixels = malloc(sizeof(uint16_t) * w * h);
    if (!pixels) return dynem_tool_fail(err, err_size, "%s: out of memory (%ux%u)", path, w, h);
#if __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    png_set_swap(png); /* PNG stores 16-bit samples big-endian */
#endif
    int passes = png_set_interlace_handling(png);
    png_read_update_info(png, info);
    for (int pass = 0; pass < passes; ++pass)
        for (png_uint_32 y = 0; y < h; ++y) png_read_row(png, (png_bytep)(pixels + (size_t)y * w), NULL);
    png_read_end(png, NULL);
    *out = pixels;
    *width = (int)w, *height = (int)h;
    return 0;
}

int dynem_png_read_depth16(const char* path, uint16_t** out, int* width, int* height, char* err, size_t err_size)
{
    *out = NULL;
    if (dynem_png_check_file(path, err, err_size)) return -1;
    FILE* f = fopen(path, "rb");
    if (!f) return dynem_tool_fail(err, err_size, "%s: %s", path, strerror(errno));
    char libpng_message[256] = "";
    png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, libpng_message, on_png_error, on_png_warning);
    png_infop info = png ? png_create_info_struct(png) : NULL;
    int rc = info ? read_depth_rows(png, info, f, path, libpng_message, out, width, height, err, err_size)
                  : dynem_tool_fail(err, err_size, "%s: out of memory", path);
    png_destroy_read_struct(png ? &png : NULL, info ? &info : NULL, NULL);
    fclose(f);
    return rc;
}
