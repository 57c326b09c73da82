/* internal.h — shared internals of libdynem (not installed). */
#ifndef DYNEM_INTERNAL_H
#define DYNEM_INTERNAL_H

#include "dynem/dynem.h"
#include <stdarg.h>

#if defined(__GNUC__)
#  define DYNEM_PRINTF(fmt_index, args_index) __attribute__((format(printf, fmt_index, args_index)))
#else
#  define DYNEM_PRINTF(fmt_index, args_index)
#endif

struct dynem_context {
    dynem_logger logger;
};

/* Records a failure: formats the message into the thread's last-error buffer, logs it
 * through ctx's logger (ctx may be NULL) and returns status, so callers can write
 * `return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "...", ...);`. */
dynem_status dynem__fail(dynem_context* ctx, dynem_status status, const char* fmt, ...) DYNEM_PRINTF(3, 4);

/* printf-style logging through ctx's logger (ctx may be NULL). */
void dynem__logf(dynem_context* ctx, dynem_log_level level, const char* fmt, ...) DYNEM_PRINTF(3, 4);

/* Checks a desc's struct_size: 0 or <= known size is accepted (smaller = older caller
 * whose missing tail is treated as zero). Returns DYNEM_OK or a failure. */
dynem_status dynem__check_struct_size(dynem_context* ctx, uint32_t given, size_t known, const char* what);

/* Reads a caller's desc (whose first field is `uint32_t struct_size`) into *dst, `known`
 * bytes: only the bytes within the caller's struct_size are read (an older, smaller
 * struct's missing tail stays zero = the defaults); struct_size 0 means `known`. Rejects
 * a size larger than `known`, or one too small to hold the struct_size field itself.
 * src == NULL leaves *dst all zero. dst->struct_size is set to `known` on success. */
dynem_status dynem__read_desc(dynem_context* ctx, void* dst, size_t known, const void* src, const char* what);

/* The size of a caller's struct (a desc read, or an out-struct written) whose first
 * field is `uint32_t struct_size`: that size (an older caller's smaller struct), or
 * `known` for 0. Rejects a size larger than `known` or smaller than the field itself. */
dynem_status dynem__caller_struct_size(dynem_context* ctx, const void* caller, size_t known, const char* what, size_t* n);

/* How far the 3×3 whose columns start at m, m + stride, m + 2·stride (column-major
 * 3×3: stride 3; the rotation of a 4×4: stride 4) is from a rotation: max |RᵀR − I|,
 * in double; *det gets its determinant. The entries must be finite (sh_rotate.c). */
double dynem__rotation_error(const float* m, int stride, double* det);

/* NULL when r is a result that dynem_bake made, not yet freed, whose sizes and arrays are
 * as dynem_bake left them; otherwise what is wrong ("not a result of dynem_bake ...", or
 * the name of the field that was changed). Compares r's address before reading it, so a
 * freed or foreign pointer is safe to ask about. */
struct dynem_bake_result;
const char* dynem__bake_result_problem(const struct dynem_bake_result* r);

/* The pixel limit of the image and EM readers (image_io.c, em_file.c; 2^28 as documented).
 * Only the fuzz targets lower it, once before the first decode, so a crafted header
 * that promises gigabytes is refused through the same check instead of filling them. */
extern uint64_t dynem__image_max_pixels;

#endif
