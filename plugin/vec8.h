/* vec8.h — the 8-lane vectors of the block rasterisers (envmap.c's draw_blocks, which
 * splats the acquisition's triangles, and translate.c's, which splats the EM's own mesh).
 * GCC / clang vector extensions: AVX-512 (32 registers) in the x86-64-v4 clone, AVX2 in
 * the v3 one, SSE2 pairs in the default one. */
#ifndef DYNEM_VEC8_H
#define DYNEM_VEC8_H

#include <stdint.h>
#include <string.h>

typedef float vf8 __attribute__((vector_size(32)));
typedef int32_t vi8 __attribute__((vector_size(32)));
typedef uint32_t vu8 __attribute__((vector_size(32)));

#define WINDOW_MAX 32     /* candidate texel centres a group's window may have */
#define WINDOW_FALLBACK 4 /* the largest box in a group that would need more */

#define VLOAD(dst, src) memcpy(&(dst), (src), sizeof(dst))
#define VSEL(m, a, b) ((vf8)(((vi8)(a) & (m)) | ((vi8)(b) & ~(m))))
#define VMIN(a, b) VSEL((a) < (b), a, b)
#define VMAX(a, b) VSEL((a) > (b), a, b)

#endif
