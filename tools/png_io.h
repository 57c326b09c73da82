/* png_io.h — small libpng helpers for the CLI: 8-bit RGB/grey writing, colour frames read
 * as RGB8 and depth frames read as raw 16-bit samples.
 *
 * Readers refuse, with a message naming the file: anything that is not a regular file, an
 * empty file, a file that is not a PNG, a truncated or corrupt PNG, and an image over
 * DYNEM_PNG_MAX_SIDE pixels on a side (checked from the header, before allocating: at most
 * 16384² × 3 bytes = 768 MiB for a colour frame, × 2 bytes = 512 MiB for a depth frame).
 * Read functions return 0, or -1 with the message in err (err may be NULL). */
#ifndef DYNEM_PNG_IO_H
#define DYNEM_PNG_IO_H
#include <stddef.h>
#include <stdint.h>

#define DYNEM_PNG_MAX_SIDE 16384

/* 0 on success, -1 with a message on stderr. */
int dynem_png_write(const char* path, const uint8_t* pixels, int width, int height, int channels);

/* Any 8- or 16-bit PNG as RGB8 (libpng's simplified API: palette, grey and 16-bit are
 * converted, alpha composited on black, gAMA/sRGB/iCCP honoured: these are colours).
 * *out (width*height*3 bytes) is malloc'ed. */
int dynem_png_read_rgb8(const char* path, uint8_t** out, int* width, int* height, char* err, size_t err_size);
/* The same with channels = 3 (RGB8) or 4 (RGBA8, alpha kept). */
int dynem_png_read_8bit(const char* path, int channels, uint8_t** out, int* width, int* height, char* err,
                        size_t err_size);

/* A depth PNG: 16-bit greyscale only (7-Scenes and TUM depth; one channel). The samples
 * are returned as stored (host byte order), whatever the ancillary chunks say: gAMA,
 * sRGB, iCCP, sBIT and tRNS are not applied, since depth is a measurement, not a
 * colour. Any other bit depth or colour type (8-bit, grey+alpha, RGB, palette) is
 * rejected with a message naming the format. width × height must be *width × *height
 * when those are > 0 on entry (checked from the header, before decoding). *out is
 * malloc'ed. */
int dynem_png_read_depth16(const char* path, uint16_t** out, int* width, int* height, char* err, size_t err_size);

/* The checks every reader makes before libpng sees the file: a regular, non-empty file
 * starting with the PNG signature. 0, or -1 with the message in err. */
int dynem_png_check_file(const char* path, char* err, size_t err_size);
#endif
