/* fuzz_image.c — the HDR image readers (dynem/image.h): Radiance .hdr (RLE and flat),
 * PFM and OpenEXR (OpenEXRCore), from memory, by content. Checks the header's contract
 * besides memory safety: success gives a W×H image within the limits whose pixels can all
 * be read; failure leaves *out zeroed. */
#include "dynem/image.h"
#include "fuzz_limits.h"
#include "internal.h"

#include <stdint.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size)
{
    dynem__image_max_pixels = FUZZ_MAX_IMAGE_PIXELS;
    dynem_image img;
    memset(&img, 0xAB, sizeof img); /* the reader must overwrite it either way */
    dynem_status st = dynem_image_decode(size ? data : NULL, size, &img);
    FUZZ_NOTE("dynem_image_decode", st);
    if (st != DYNEM_OK) {
        FUZZ_REQUIRE(img.width == 0 && img.height == 0 && !img.rgb && !img.known);
        FUZZ_REQUIRE(dynem_last_error()[0] != 0);
        return 0;
    }
    FUZZ_REQUIRE(img.width >= 1 && img.height >= 1 && img.rgb);
    FUZZ_REQUIRE((uint64_t)img.width * (uint64_t)img.height <= FUZZ_MAX_IMAGE_PIXELS);
    /* Read every texel (ASan: the buffer really holds W·H·3 floats; known W·H bytes). */
    size_t n = (size_t)img.width * (size_t)img.height;
    volatile float sink = 0.0f;
    for (size_t i = 0; i < 3 * n; i += 1) sink += img.rgb[i] * 0.0f;
    if (img.known)
        for (size_t i = 0; i < n; ++i) FUZZ_REQUIRE(img.known[i] <= 1);
    (void)sink;
    dynem_image_free(&img);
    FUZZ_REQUIRE(!img.rgb && img.width == 0);
    return 0;
}
