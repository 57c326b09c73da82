/* png_io.h — small libpng helpers for the CLI (8-bit RGB/grey writing, 8-bit RGB and
 * 16-bit grey reading). Return 0 on success, -1 with a message on stderr. */
#ifndef DYNEM_PNG_IO_H
#define DYNEM_PNG_IO_H
#include <stdint.h>
int dynem_png_write(const char* path, const uint8_t* pixels, int width, int height, int channels);
/* Reads an 8-bit RGB(A)/grey PNG as RGB8, or a 16-bit grey PNG as uint16 (host order).
 * *out is malloc'ed; *channels = 3 (RGB8) or 1 (16-bit). */
int dynem_png_read(const char* path, void** out, int* width, int* height, int* channels);
#endif
