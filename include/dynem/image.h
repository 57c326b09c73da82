/*
 * dynem/image.h — HDR image readers: Radiance .hdr (RLE and flat scanlines), PFM
 * (colour "PF" and grey "Pf"), OpenEXR (via OpenEXRCore; scanline or tiled, any
 * compression the library supports, half/float/uint channels R,G,B or Y, optional layer
 * prefix). Reentrant; no context.
 *
 * USE
 *   1. dynem_image img; dynem_image_load("probe.hdr", &img);   (or dynem_image_decode)
 *   2. img.rgb (img.width × img.height × 3 linear floats; img.known for EM files) is
 *      ready for dynem_sh_projector_project (sh.h) as a lat-long EM;
 *   3. dynem_image_free(&img).
 *
 * Output: linear RGB floats, W*H*3, row-major, row 0 = the top of the image (for a
 * lat-long EM: +Y, see docs/ARCHITECTURE.md). Grey images are replicated to RGB. Radiance
 * EXPOSURE headers are undone (pixels are divided by their product); the product must
 * lie in [1e-30, 1e30] and every divided pixel must stay a finite float, else
 * DYNEM_ERROR_FORMAT. Zero-size, truncated or corrupt files fail with DYNEM_ERROR_FORMAT
 * (DYNEM_ERROR_IO when the file cannot be read, DYNEM_ERROR_UNSUPPORTED for valid variants
 * not handled: XYZE .hdr, rotated .hdr orientations, deep EXR).
 *
 * Limits and memory:
 *  - image size: 65536 per side and 2^28 pixels; the decoded image costs 12 bytes per
 *    pixel (3 GiB at the limit), +1 byte per pixel for an EXR alpha mask. Decoding needs
 *    no more than that besides the input buffer and, for EXR, one chunk of scratch.
 *  - sizes are checked against the data before allocating: a PFM must hold its whole
 *    raster, a .hdr at least 4 bytes per scanline, an EXR its whole chunk offset table.
 *    Compressed data (RLE, EXR) can still expand a small file to the full 12 B/px.
 *  - dynem_image_load reads regular files only (a FIFO, device or directory fails with
 *    DYNEM_ERROR_IO at once, without blocking) of at most DYNEM_IMAGE_MAX_FILE_BYTES
 *    (larger: DYNEM_ERROR_FORMAT); the whole file is held in memory while decoding.
 */
#ifndef DYNEM_IMAGE_H
#define DYNEM_IMAGE_H

#include "dynem/dynem.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The largest file dynem_image_load reads (2 GiB). */
#define DYNEM_IMAGE_MAX_FILE_BYTES ((uint64_t)1 << 31)

typedef struct dynem_image {
    int width, height;
    float* rgb;     /* width*height*3; free with dynem_image_free() */
    uint8_t* known; /* width*height (1 = A > 0.5) when an OpenEXR file has an A channel
                       (the EM file convention: A = 1 known, 0 unknown), else NULL */
} dynem_image;

typedef enum dynem_image_format {
    DYNEM_IMAGE_UNKNOWN = 0,
    DYNEM_IMAGE_RADIANCE,
    DYNEM_IMAGE_PFM,
    DYNEM_IMAGE_EXR
} dynem_image_format;

/* Format from the first bytes ("#?", "PF"/"Pf", the EXR magic 76 2f 31 01). */
DYNEM_API dynem_image_format dynem_image_sniff(const void* data, size_t size);

/* Reads a file / decodes a buffer of any of the formats above (by content, not name).
 * On failure *out is zeroed. */
DYNEM_API dynem_status dynem_image_load(const char* path, dynem_image* out);
DYNEM_API dynem_status dynem_image_decode(const void* data, size_t size, dynem_image* out);

/* Frees the pixels and zeroes the struct; NULL or an empty image is a no-op. */
DYNEM_API void dynem_image_free(dynem_image* img);

#ifdef __cplusplus
}
#endif

#endif
