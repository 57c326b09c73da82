/* frame_io.h — frame images for the tools: RGBA8 PNG write/read (libpng) and a contact
 * sheet (a grid of downscaled frames in one image). Pixels are RGBA8, top row first,
 * tightly packed (width*4 bytes per row). Functions return 0 or -1 with a message in
 * err (err may be NULL). */
#ifndef DYNEM_FRAME_IO_H
#define DYNEM_FRAME_IO_H

#include <stddef.h>
#include <stdint.h>

/* The tools' error convention: formats into err (if err and err_size) and returns -1, so
 * a function can `return dynem_tool_fail(err, err_size, "...", ...);`. */
int dynem_tool_fail(char* err, size_t err_size, const char* fmt, ...) __attribute__((format(printf, 3, 4)));

int dynem_frame_png_write(const char* path, int width, int height, const uint8_t* rgba, char* err, size_t err_size);
/* *out_rgba is malloc'd (free it); any PNG colour type is converted to RGBA8; the file
 * checks and size limit of dynem_png_read_8bit (png_io.h) apply. */
int dynem_frame_png_read(const char* path, int* width, int* height, uint8_t** out_rgba, char* err, size_t err_size);

typedef struct dynem_contact_sheet_desc {
    int columns;      /* 0 = ceil(sqrt(count)) */
    int thumb_width;  /* 0 = 320; height follows the frames' aspect */
    int gap;          /* pixels between thumbnails; 0 = 4 */
} dynem_contact_sheet_desc;

/* Box-filters count frames of width×height into a grid on a mid-grey background;
 * *out_rgba is malloc'd. */
int dynem_contact_sheet(const uint8_t* const* frames, int count, int width, int height,
                        const dynem_contact_sheet_desc* desc, uint8_t** out_rgba, int* out_width, int* out_height,
                        char* err, size_t err_size);
/* dynem_contact_sheet + dynem_frame_png_write. */
int dynem_contact_sheet_write(const char* path, const uint8_t* const* frames, int count, int width, int height,
                              const dynem_contact_sheet_desc* desc, char* err, size_t err_size);

#endif
