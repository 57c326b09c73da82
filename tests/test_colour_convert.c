/* test_colour_convert.c — dynem_colour_frame_to_rgba8 (dynem/acquire.h): NV21 through the
 * full-range BT.601 (JFIF) formula, worked out here by hand (R = Y + 1.402 (V − 128),
 * G = Y − 0.344136 (U − 128) − 0.714136 (V − 128), B = Y + 1.772 (U − 128), rounded,
 * clamped), one VU pair per 2×2 block, padded rows; RGBA8 copied row by row; bad frames
 * refused with the output untouched. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "dynem/acquire.h"

#include <string.h>

static dynem_colour_frame frame(dynem_pixel_format format, int w, int h)
{
    dynem_colour_frame c = {.struct_size = sizeof c, .format = format,
                            .camera = {.width = w, .height = h, .intrinsics = {.fx = 100, .fy = 100, .cx = 1, .cy = 1}}};
    for (int k = 0; k < 4; ++k) c.camera.pose[5 * k] = 1;
    return c;
}

static void test_nv21_formula_and_chroma_blocks(void** state)
{
    (void)state;
    /* 4×2 image, rows padded to 6 bytes; two VU pairs (V, U) per chroma row */
    uint8_t y[2 * 6] = {100, 100, 128, 128, 0xEE, 0xEE, 100, 250, 128, 20, 0xEE, 0xEE};
    uint8_t vu[6] = {200, 50, 128, 128, 0xEE, 0xEE};
    dynem_colour_frame c = frame(DYNEM_PIXEL_NV21, 4, 2);
    c.planes[0] = y, c.planes[1] = vu, c.strides[0] = 6, c.strides[1] = 6;
    uint8_t out[4 * 2 * 4];
    assert_int_equal(dynem_colour_frame_to_rgba8(&c, out), DYNEM_OK);
    /* Y 100, V 200, U 50: R = 100 + 100.944 = 200.944, G = 100 + 26.843 − 51.418 = 75.425,
     * B = 100 − 138.216 < 0 */
    const uint8_t block0[4] = {201, 75, 0, 255};
    assert_memory_equal(out + 0, block0, 4);
    assert_memory_equal(out + 4, block0, 4);                /* (1, 0) shares the pair */
    assert_memory_equal(out + 4 * 4, block0, 4);            /* (0, 1) too */
    /* Y 250 with the same pair: R = 350.9 → 255, G = 225.4 → 225, B = 111.78 → 112 */
    const uint8_t bright[4] = {255, 225, 112, 255};
    assert_memory_equal(out + 4 * 5, bright, 4);
    /* neutral chroma: grey = Y */
    const uint8_t grey128[4] = {128, 128, 128, 255}, grey20[4] = {20, 20, 20, 255};
    assert_memory_equal(out + 4 * 2, grey128, 4);
    assert_memory_equal(out + 4 * 7, grey20, 4);
}

static void test_rgba_copied_with_stride(void** state)
{
    (void)state;
    uint8_t px[2 * 12];
    for (int i = 0; i < 24; ++i) px[i] = (uint8_t)(7 * i + 3);
    dynem_colour_frame c = frame(DYNEM_PIXEL_RGBA8, 2, 2);
    c.planes[0] = px, c.strides[0] = 12;
    uint8_t out[16];
    assert_int_equal(dynem_colour_frame_to_rgba8(&c, out), DYNEM_OK);
    assert_memory_equal(out, px, 8);
    assert_memory_equal(out + 8, px + 12, 8);
}

static void test_bad_frames_refused(void** state)
{
    (void)state;
    uint8_t y[16] = {0}, vu[8] = {0}, out[64];
    memset(out, 0x5A, sizeof out);
    dynem_colour_frame c = frame(DYNEM_PIXEL_NV21, 4, 4);
    c.planes[0] = y, c.planes[1] = vu;
    assert_int_equal(dynem_colour_frame_to_rgba8(NULL, out), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_colour_frame_to_rgba8(&c, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    dynem_colour_frame bad = c;
    bad.planes[1] = NULL;
    assert_int_equal(dynem_colour_frame_to_rgba8(&bad, out), DYNEM_ERROR_INVALID_ARGUMENT);
    bad = c, bad.camera.width = 3; /* NV21 needs even sizes */
    assert_int_equal(dynem_colour_frame_to_rgba8(&bad, out), DYNEM_ERROR_INVALID_ARGUMENT);
    bad = c, bad.strides[0] = 2; /* shorter than a row */
    assert_int_equal(dynem_colour_frame_to_rgba8(&bad, out), DYNEM_ERROR_INVALID_ARGUMENT);
    bad = c, bad.format = (dynem_pixel_format)99;
    assert_int_equal(dynem_colour_frame_to_rgba8(&bad, out), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "dynem_colour_frame_to_rgba8"));
    for (size_t i = 0; i < sizeof out; ++i) assert_int_equal(out[i], 0x5A);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_nv21_formula_and_chroma_blocks),
        cmocka_unit_test(test_rgba_copied_with_stride),
        cmocka_unit_test(test_bad_frames_refused),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
