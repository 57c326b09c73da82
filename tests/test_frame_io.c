/* test_frame_io.c — PNG frames (libpng) round trip, contact sheet box filter, bad input. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "frame_io.h"

static void temp_path(char* out, size_t n, const char* name)
{
    snprintf(out, n, "/tmp/dynem-frame-io-%d-%s", (int)getpid(), name);
}

static void test_png_round_trip(void** state)
{
    (void)state;
    enum { W = 37, H = 19 };
    uint8_t img[W * H * 4];
    for (int i = 0; i < W * H * 4; ++i) img[i] = (uint8_t)(i * 7 + i / 13);
    char path[256];
    temp_path(path, sizeof path, "rt.png");
    char err[256] = "";
    assert_int_equal(dynem_frame_png_write(path, W, H, img, err, sizeof err), 0);
    int w = 0, h = 0;
    uint8_t* back = NULL;
    assert_int_equal(dynem_frame_png_read(path, &w, &h, &back, err, sizeof err), 0);
    assert_int_equal(w, W);
    assert_int_equal(h, H);
    assert_memory_equal(back, img, sizeof img);
    free(back);
    unlink(path);
}

static void test_contact_sheet_layout_and_filter(void** state)
{
    (void)state;
    enum { W = 8, H = 4, N = 5 };
    uint8_t frames[N][W * H * 4];
    const uint8_t* ptrs[N];
    for (int f = 0; f < N; ++f) {
        for (int p = 0; p < W * H; ++p) {
            /* left half 40·f, right half 40·f + 20, plus 0/4/8/12 inside each 2×2 block: a
             * thumbnail pixel is the block's mean (+6); nearest sampling would miss it */
            int x = p % W, y = p / W;
            uint8_t v = (uint8_t)(40 * f + (x >= W / 2 ? 20 : 0) + 4 * (x % 2) + 8 * (y % 2));
            frames[f][4 * p] = v, frames[f][4 * p + 1] = (uint8_t)(v + 1), frames[f][4 * p + 2] = (uint8_t)(255 - v);
            frames[f][4 * p + 3] = 255;
        }
        ptrs[f] = frames[f];
    }
    dynem_contact_sheet_desc d = {.columns = 3, .thumb_width = 4, .gap = 2};
    uint8_t* sheet = NULL;
    int sw = 0, sh = 0;
    char err[256];
    assert_int_equal(dynem_contact_sheet(ptrs, N, W, H, &d, &sheet, &sw, &sh, err, sizeof err), 0);
    assert_int_equal(sw, 3 * (4 + 2) + 2);
    assert_int_equal(sh, 2 * (2 + 2) + 2);
    for (int f = 0; f < N; ++f) {
        int ox = 2 + (f % 3) * 6, oy = 2 + (f / 3) * 4;
        const uint8_t* left = sheet + ((size_t)oy * sw + ox) * 4;
        const uint8_t* right = sheet + ((size_t)(oy + 1) * sw + ox + 3) * 4;
        assert_int_equal(left[0], 40 * f + 6);
        assert_int_equal(left[1], 40 * f + 7);
        assert_int_equal(right[0], 40 * f + 20 + 6);
        assert_int_equal(right[2], 255 - (40 * f + 20 + 6));
    }
    /* the empty sixth cell and the gaps are the mid-grey backdrop */
    const uint8_t* empty = sheet + ((size_t)(2 + 4) * sw + 2 + 2 * 6) * 4;
    assert_int_equal(empty[0], 96);
    assert_int_equal(sheet[0], 96);
    free(sheet);

    char path[256];
    temp_path(path, sizeof path, "sheet.png");
    assert_int_equal(dynem_contact_sheet_write(path, ptrs, N, W, H, NULL, err, sizeof err), 0);
    int w = 0, h = 0;
    uint8_t* back = NULL;
    assert_int_equal(dynem_frame_png_read(path, &w, &h, &back, err, sizeof err), 0);
    assert_int_equal(w, 3 * (W + 4) + 4); /* default: ceil(sqrt 5) = 3 columns, thumbs clamp to W */
    free(back);
    unlink(path);
}

static void test_bad_input(void** state)
{
    (void)state;
    char err[256] = "";
    uint8_t px[4] = {0};
    assert_int_equal(dynem_frame_png_write("/nonexistent-dir/x.png", 1, 1, px, err, sizeof err), -1);
    assert_non_null(strstr(err, "/nonexistent-dir/x.png"));
    assert_int_equal(dynem_frame_png_write("/tmp/x.png", 0, 1, px, err, sizeof err), -1);
    assert_int_equal(dynem_frame_png_write("/tmp/x.png", 1, 1, NULL, NULL, 0), -1);
    int w, h;
    uint8_t* out = (uint8_t*)0x1;
    assert_int_equal(dynem_frame_png_read("/nonexistent.png", &w, &h, &out, err, sizeof err), -1);
    assert_null(out);
    char path[256];
    temp_path(path, sizeof path, "junk.png");
    FILE* f = fopen(path, "wb");
    fputs("\x89PNG\r\n\x1a\nthis is not a png", f);
    fclose(f);
    assert_int_equal(dynem_frame_png_read(path, &w, &h, &out, err, sizeof err), -1);
    assert_null(out);
    unlink(path);
    const uint8_t* frames[1] = {NULL};
    uint8_t* sheet = NULL;
    int sw, sh;
    assert_int_equal(dynem_contact_sheet(frames, 1, 4, 4, NULL, &sheet, &sw, &sh, err, sizeof err), -1);
    assert_int_equal(dynem_contact_sheet(frames, 0, 4, 4, NULL, &sheet, &sw, &sh, err, sizeof err), -1);
    assert_null(sheet);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_png_round_trip),
        cmocka_unit_test(test_contact_sheet_layout_and_filter),
        cmocka_unit_test(test_bad_input),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
