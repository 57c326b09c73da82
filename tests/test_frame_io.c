/* test_frame_io.c — PNG frames (libpng) round trip, contact sheet box filter, bad input;
 * depth PNGs read as raw samples whatever their ancillary chunks (png_io.h), other
 * formats and empty / truncated files refused with a message naming the file. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <png.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "frame_io.h"
#include "png_io.h"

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

/* Ancillary chunks a depth PNG may carry; libpng's simplified API would apply the first
 * three to the samples. */
enum { CHUNK_NONE, CHUNK_GAMMA, CHUNK_SRGB, CHUNK_ICCP };

/* An iCCP chunk (name, method 0, a zlib stream stored uncompressed) holding a 128-byte
 * profile header of zeros: written by hand, as libpng would refuse to write it. */
static void write_iccp_chunk(png_structp png)
{
    enum { PROFILE = 128 };
    png_byte chunk[3 + 2 + 5 + PROFILE + 4] = {'x', 0, 0, 0x78, 0x01, 0x01, PROFILE, 0, (png_byte)~PROFILE, 0xff};
    uint32_t adler = 1 + (uint32_t)PROFILE * 65536; /* Adler-32 of PROFILE zero bytes: a = 1, b = PROFILE */
    for (int i = 0; i < 4; ++i) chunk[sizeof chunk - 4 + i] = (png_byte)(adler >> (24 - 8 * i));
    png_write_chunk(png, (png_const_bytep) "iCCP", chunk, sizeof chunk);
}

/* A w×h PNG of `channels` 16-bit samples (grey, or grey + alpha), host-order input. */
static void write_png16(const char* path, const uint16_t* samples, int w, int h, int channels, int chunk)
{
    FILE* f = fopen(path, "wb");
    assert_non_null(f);
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, NULL, NULL, NULL);
    png_infop info = png_create_info_struct(png);
    assert_int_equal(setjmp(png_jmpbuf(png)), 0);
    png_init_io(png, f);
    png_set_IHDR(png, info, (png_uint_32)w, (png_uint_32)h, 16,
                 channels == 2 ? PNG_COLOR_TYPE_GRAY_ALPHA : PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    if (chunk == CHUNK_GAMMA) png_set_gAMA(png, info, 1 / 2.2);
    if (chunk == CHUNK_SRGB) png_set_sRGB_gAMA_and_cHRM(png, info, PNG_sRGB_INTENT_PERCEPTUAL);
    png_write_info(png, info);
    if (chunk == CHUNK_ICCP) write_iccp_chunk(png);
    png_set_swap(png);
    for (int y = 0; y < h; ++y) png_write_row(png, (png_const_bytep)(samples + (size_t)y * w * channels));
    png_write_end(png, NULL);
    png_destroy_write_struct(&png, &info);
    fclose(f);
}

/* 1585 mm once read as 18 mm through a gAMA chunk: every chunk must leave the samples be. */
static void test_depth_png_raw_whatever_the_chunks(void** state)
{
    (void)state;
    enum { W = 5, H = 3 };
    uint16_t depth[W * H];
    for (int i = 0; i < W * H; ++i) depth[i] = (uint16_t)(i == 4 ? 0 : i == 7 ? 65535 : 1585 + 997 * i);
    const int chunks[] = {CHUNK_NONE, CHUNK_GAMMA, CHUNK_SRGB, CHUNK_ICCP};
    for (size_t k = 0; k < sizeof chunks / sizeof *chunks; ++k) {
        char path[256], err[512] = "";
        temp_path(path, sizeof path, "depth16.png");
        write_png16(path, depth, W, H, 1, chunks[k]);
        uint16_t* back = NULL;
        int w = 0, h = 0; /* any size */
        if (dynem_png_read_depth16(path, &back, &w, &h, err, sizeof err)) fail_msg("chunk %d: %s", chunks[k], err);
        assert_int_equal(w, W);
        assert_int_equal(h, H);
        assert_memory_equal(back, depth, sizeof depth);
        free(back);
        unlink(path);
    }
}

static void assert_depth_refused(const char* path, const char* what)
{
    char err[512] = "";
    uint16_t* out = (uint16_t*)0x1;
    int w = 0, h = 0;
    assert_int_equal(dynem_png_read_depth16(path, &out, &w, &h, err, sizeof err), -1);
    assert_null(out);
    if (!strstr(err, path) || !strstr(err, what)) fail_msg("message '%s' should name %s and say '%s'", err, path, what);
}

/* Grey + alpha once came back as depth × alpha; 8-bit and RGB are not depth either. */
static void test_depth_png_other_formats_refused(void** state)
{
    (void)state;
    char path[256];
    temp_path(path, sizeof path, "depth-ga.png");
    uint16_t ga[2 * 4] = {1585, 65535, 1585, 30000, 2000, 0, 2000, 65535};
    write_png16(path, ga, 2, 2, 2, CHUNK_NONE);
    assert_depth_refused(path, "16-bit grey+alpha");
    uint8_t rgba[4 * 4] = {0};
    char err[256];
    assert_int_equal(dynem_frame_png_write(path, 2, 2, rgba, err, sizeof err), 0);
    assert_depth_refused(path, "8-bit RGBA");
    unlink(path);
}

/* An empty file once gave libpng's bare "Read Error". */
static void test_empty_truncated_and_non_files(void** state)
{
    (void)state;
    char path[256];
    temp_path(path, sizeof path, "empty.png");
    fclose(fopen(path, "wb"));
    assert_depth_refused(path, "empty");
    uint8_t* rgb = (uint8_t*)0x1;
    int w, h;
    char err[512] = "";
    assert_int_equal(dynem_png_read_rgb8(path, &rgb, &w, &h, err, sizeof err), -1);
    assert_null(rgb);
    assert_non_null(strstr(err, "empty"));
    /* the first 60 bytes of a valid depth PNG: signature and header, the data cut off */
    uint16_t depth[64 * 64];
    for (int i = 0; i < 64 * 64; ++i) depth[i] = (uint16_t)(i * 2654435761u >> 16);
    write_png16(path, depth, 64, 64, 1, CHUNK_NONE);
    uint16_t* back = NULL;
    int want_w = 64, want_h = 32; /* another size than the caller expects, before decoding */
    assert_int_equal(dynem_png_read_depth16(path, &back, &want_w, &want_h, err, sizeof err), -1);
    assert_null(back);
    assert_non_null(strstr(err, "is 64x64, expected 64x32"));
    assert_int_equal(truncate(path, 60), 0);
    assert_depth_refused(path, "truncated");
    assert_int_equal(dynem_png_read_rgb8(path, &rgb, &w, &h, err, sizeof err), -1);
    assert_non_null(strstr(err, "truncated"));
    unlink(path);
    temp_path(path, sizeof path, "dir.png");
    assert_int_equal(mkdir(path, 0700), 0);
    assert_depth_refused(path, "not a regular file");
    rmdir(path);
}

/* The header's size is checked before anything is allocated for the pixels. */
static void test_oversized_header_refused(void** state)
{
    (void)state;
    char path[256];
    temp_path(path, sizeof path, "huge.png");
    FILE* f = fopen(path, "wb");
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, NULL, NULL, NULL);
    png_infop info = png_create_info_struct(png);
    assert_int_equal(setjmp(png_jmpbuf(png)), 0);
    png_set_user_limits(png, 1u << 30, 1u << 30);
    png_init_io(png, f);
    png_set_IHDR(png, info, 100000, 100000, 16, PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    static const png_byte some_data[8] = {0x78, 0x01};
    png_write_chunk(png, (png_const_bytep) "IDAT", some_data, sizeof some_data); /* a 20 GB image in 70 bytes */
    png_destroy_write_struct(&png, &info);
    fclose(f);
    assert_depth_refused(path, "limited to 16384");
    uint8_t* rgb = NULL;
    int w, h;
    char err[512] = "";
    assert_int_equal(dynem_png_read_rgb8(path, &rgb, &w, &h, err, sizeof err), -1);
    assert_non_null(strstr(err, "limited to 16384"));
    unlink(path);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_png_round_trip),
        cmocka_unit_test(test_contact_sheet_layout_and_filter),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_depth_png_raw_whatever_the_chunks),
        cmocka_unit_test(test_depth_png_other_formats_refused),
        cmocka_unit_test(test_empty_truncated_and_non_files),
        cmocka_unit_test(test_oversized_header_refused),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
