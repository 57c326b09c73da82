/* fuzz_sequence_png.c — the PNG readers behind `dynem replay`'s real layouts (tools/png_io.c):
 * 16-bit depth frames (dynem_png_read_depth16, any size or the 640x480 replay asks for)
 * and colour frames (dynem_png_read_rgb8 / _8bit RGBA). Input: one selector byte, then
 * the file, written to one temporary file per process (the readers take paths). The
 * bundles of fuzz_sequence reach these readers too, but through 640x480 depth only and
 * at a fraction of the speed.
 *
 * Checked besides "no crash, no leak, no UB": a success returns a buffer of exactly the
 * size it reports (every byte is read: ASan sees a short one), sizes within
 * DYNEM_PNG_MAX_SIDE and, for depth asked at a size, that size; a failure leaves a message
 * and no buffer. */
#include "png_io.h"
#include "fuzz_limits.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static char png_path[256];

static void remove_png_file(void) { unlink(png_path); }

static volatile unsigned pixel_checksum;

static void touch(const uint8_t* p, size_t n)
{
    unsigned sum = 0;
    for (size_t i = 0; i < n; ++i) sum += p[i];
    pixel_checksum += sum;
}

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size)
{
    if (size < 1) return 0;
    if (!png_path[0]) {
        const char* tmp = getenv("TMPDIR"); /* else tmpfs where there is one: no disk writeback */
        if (!tmp || !*tmp) tmp = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
        snprintf(png_path, sizeof png_path, "%s/dynem-fuzz-png-%ld.png", tmp, (long)getpid());
        atexit(remove_png_file);
    }
    FILE* f = fopen(png_path, "wb");
    FUZZ_REQUIRE(f && fwrite(data + 1, 1, size - 1, f) == size - 1 && fclose(f) == 0);
    const int reader = data[0] % 4;
    char err[512] = "";
    int w = reader == 1 ? 640 : 0, h = reader == 1 ? 480 : 0, rc;
    uint8_t* pixels = NULL;
    size_t bytes_per_pixel;
    if (reader <= 1) {
        uint16_t* depth = NULL;
        rc = dynem_png_read_depth16(png_path, &depth, &w, &h, err, sizeof err);
        pixels = (uint8_t*)depth, bytes_per_pixel = 2;
        if (rc == 0 && reader == 1) FUZZ_REQUIRE(w == 640 && h == 480);
    } else {
        const int channels = reader == 2 ? 3 : 4;
        rc = reader == 2 ? dynem_png_read_rgb8(png_path, &pixels, &w, &h, err, sizeof err)
                         : dynem_png_read_8bit(png_path, 4, &pixels, &w, &h, err, sizeof err);
        bytes_per_pixel = (size_t)channels;
    }
    if (rc == 0) {
        FUZZ_REQUIRE(pixels && w >= 1 && h >= 1 && w <= DYNEM_PNG_MAX_SIDE && h <= DYNEM_PNG_MAX_SIDE);
        touch(pixels, (size_t)w * (size_t)h * bytes_per_pixel);
    } else {
        FUZZ_REQUIRE(!pixels && err[0]);
    }
    free(pixels);
    return 0;
}
