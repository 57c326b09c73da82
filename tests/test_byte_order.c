/* test_byte_order.c — every file reader reads the byte order its format defines, from
 * bytes written out by hand here (never produced from host values, so a reader that
 * used the host's order would fail on the other kind of host, and one that swapped on
 * this host fails here), at addresses and offsets that are no multiple of 4 (the ASan +
 * UBSan tree checks alignment: a read through a float* or uint32_t* there would stop it).
 *   PFM: scale > 0 = big-endian, < 0 = little-endian; the same values either way.
 *   Radiance RGBE: bytes only; the RLE scanline header's width is big-endian.
 *   GLB: header and chunk headers little-endian, buffer data little-endian; an accessor
 *        whose offset and stride are no multiple of 4 reads as its bytes say.
 *   Acquirer state files (OpenEXR): magic and version little-endian, float texels stored
 *        little-endian (plugin/em_file.c builds only for little-endian hosts).
 *   16-bit depth PNG (tools/png_io.c): samples big-endian in the file. */
#include "dynem/acquire.h"
#include "dynem/asset.h"
#include "dynem/image.h"
#include "png_io.h"

#include <float.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>
#include <png.h>

/* Float values and their IEEE-754 bits, most significant byte first, by hand. */
typedef struct known_float {
    float value;
    uint8_t be[4];
} known_float;
static const known_float floats[] = {
    {1.0f, {0x3f, 0x80, 0x00, 0x00}},    {-2.5f, {0xc0, 0x20, 0x00, 0x00}},
    {0.15625f, {0x3e, 0x20, 0x00, 0x00}}, {65504.0f, {0x47, 0x7f, 0xe0, 0x00}},
    {FLT_MAX, {0x7f, 0x7f, 0xff, 0xff}}, {0x1.000002p-126f, {0x00, 0x80, 0x00, 0x01}},
};
enum { NFLOATS = sizeof floats / sizeof floats[0] }; /* 6 = a 2x1 RGB PFM */

/* A copy of n bytes at an odd address inside a larger allocation (freed with free(*base)). */
static uint8_t* at_odd_address(const void* bytes, size_t n, void** base)
{
    uint8_t* b = malloc(n + 8);
    assert_non_null(b);
    *base = b;
    uint8_t* p = b + 1 + ((uintptr_t)(b + 1) % 2 == 0); /* odd */
    memcpy(p, bytes, n);
    return p;
}

/* "PF\n2 1\n<scale>\n" and the six floats in the order the scale says. */
static size_t pfm_bytes(const char* scale, int little, uint8_t* out)
{
    size_t n = (size_t)sprintf((char*)out, "PF\n2 1\n%s\n", scale);
    for (int i = 0; i < NFLOATS; ++i)
        for (int k = 0; k < 4; ++k) out[n++] = floats[i].be[little ? 3 - k : k];
    return n;
}

static void test_pfm_both_orders_same_values(void** state)
{
    (void)state;
    static const struct {
        const char* scale;
        int little;
    } files[] = {{"1.0", 0}, {"-1.0", 1}, {"4", 0}, {"-0.5", 1}};
    for (size_t f = 0; f < sizeof files / sizeof files[0]; ++f) {
        uint8_t bytes[128];
        size_t n = pfm_bytes(files[f].scale, files[f].little, bytes);
        void* base;
        const uint8_t* odd = at_odd_address(bytes, n, &base);
        dynem_image img;
        assert_int_equal(dynem_image_decode(odd, n, &img), DYNEM_OK);
        assert_int_equal(img.width, 2), assert_int_equal(img.height, 1);
        for (int i = 0; i < NFLOATS; ++i) {
            if (img.rgb[i] != floats[i].value)
                fail_msg("PFM scale %s: value %d is %a, want %a", files[f].scale, i, (double)img.rgb[i],
                         (double)floats[i].value);
        }
        dynem_image_free(&img);
        free(base);
    }
}

/* Radiance: a flat pixel (128, 64, 32, e = 129) is (1, 0.5, 0.25): 2^(129-136) · (128, 64, 32);
 * an RLE scanline 02 02 00 08 is 8 pixels wide (big-endian width; 0x0800 would be refused). */
static void test_radiance_rle_width_big_endian(void** state)
{
    (void)state;
    const char head[] = "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1 +X 8\n";
    uint8_t bytes[128];
    size_t n = strlen(head);
    memcpy(bytes, head, n);
    const uint8_t rle[] = {0x02, 0x02, 0x00, 0x08, 0x88, 128, 0x88, 64, 0x88, 32, 0x88, 129};
    memcpy(bytes + n, rle, sizeof rle);
    n += sizeof rle;
    void* base;
    const uint8_t* odd = at_odd_address(bytes, n, &base);
    dynem_image img;
    assert_int_equal(dynem_image_decode(odd, n, &img), DYNEM_OK);
    assert_int_equal(img.width, 8);
    for (int x = 0; x < 8; ++x) {
        assert_true(img.rgb[3 * x] == 1.0f);
        assert_true(img.rgb[3 * x + 1] == 0.5f);
        assert_true(img.rgb[3 * x + 2] == 0.25f);
    }
    dynem_image_free(&img);
    /* the same width bytes read the other way round would be 2048: refused, not misread */
    memcpy(bytes, "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1 +X 2048\n", strlen(head) + 3);
    n = strlen(head) + 3;
    memcpy(bytes + n, rle, sizeof rle);
    assert_int_equal(dynem_image_decode(bytes, n + sizeof rle, &img), DYNEM_ERROR_FORMAT);
    free(base);
}

/* ---- GLB ------------------------------------------------------------------------------ */

static size_t put_le32(uint8_t* p, uint32_t v)
{
    for (int k = 0; k < 4; ++k) p[k] = (uint8_t)(v >> (8 * k));
    return 4;
}

/* A GLB of one triangle: positions (FLOAT VEC3) at byte `pad` of the BIN chunk with
 * byteStride `stride`, indices (UNSIGNED_SHORT) after them at an odd offset. Floats are
 * the hand-written big-endian bits of `floats` reversed (little-endian). */
static size_t triangle_glb(uint8_t* out, size_t cap, unsigned pad, unsigned stride)
{
    uint8_t bin[256] = {0};
    static const int corner[3][3] = {{0, 1, 2}, {3, 0, 1}, {2, 3, 0}}; /* floats[] per coordinate */
    for (int v = 0; v < 3; ++v)
        for (int c = 0; c < 3; ++c)
            for (int k = 0; k < 4; ++k) bin[pad + v * stride + 4 * c + k] = floats[corner[v][c]].be[3 - k];
    unsigned pos_len = 2 * stride + 12, idx_at = pad + pos_len + 1; /* odd */
    const uint8_t idx[6] = {0, 0, 1, 0, 2, 0};                    /* 0, 1, 2 as LE uint16 */
    memcpy(bin + idx_at, idx, sizeof idx);
    unsigned bin_len = (idx_at + 6 + 3) & ~3u;
    char json[1024];
    int jn = snprintf(json, sizeof json,
                      "{\"asset\":{\"version\":\"2.0\"},\"scene\":0,\"scenes\":[{\"nodes\":[0]}],\"nodes\":[{\"mesh\":0}],"
                      "\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0},\"indices\":1}]}],"
                      "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":3,\"type\":\"VEC3\","
                      "\"min\":[0.15625,-2.5,-2.5],\"max\":[65504,65504,1]},"
                      "{\"bufferView\":1,\"componentType\":5123,\"count\":3,\"type\":\"SCALAR\"}],"
                      "\"bufferViews\":[{\"buffer\":0,\"byteOffset\":%u,\"byteLength\":%u,\"byteStride\":%u},"
                      "{\"buffer\":0,\"byteOffset\":%u,\"byteLength\":6}],"
                      "\"buffers\":[{\"byteLength\":%u}]}",
                      pad, pos_len, stride, idx_at, bin_len);
    while (jn % 4) json[jn++] = ' ';
    size_t total = 12 + 8 + (size_t)jn + 8 + bin_len;
    assert_true(total <= cap);
    uint8_t* p = out;
    memcpy(p, "glTF", 4), p += 4;
    p += put_le32(p, 2);
    p += put_le32(p, (uint32_t)total);
    p += put_le32(p, (uint32_t)jn);
    memcpy(p, "JSON", 4), p += 4; /* chunk type 0x4E4F534A, little-endian */
    memcpy(p, json, (size_t)jn), p += jn;
    p += put_le32(p, bin_len);
    memcpy(p, "BIN\0", 4), p += 4; /* 0x004E4942 */
    memcpy(p, bin, bin_len), p += bin_len;
    return (size_t)(p - out);
}

static void check_triangle(const uint8_t* glb, size_t n, const char* what)
{
    static const int corner[3][3] = {{0, 1, 2}, {3, 0, 1}, {2, 3, 0}};
    dynem_asset* a = NULL;
    dynem_status st = dynem_asset_load_memory(NULL, glb, n, NULL, &a);
    if (st != DYNEM_OK) fail_msg("%s: %s", what, dynem_last_error());
    assert_int_equal(a->vertex_count, 3);
    assert_int_equal(a->index_count, 3);
    for (int v = 0; v < 3; ++v) {
        assert_int_equal(a->indices[v], (uint32_t)v);
        for (int c = 0; c < 3; ++c)
            if (a->positions[3 * v + c] != floats[corner[v][c]].value)
                fail_msg("%s: vertex %d coordinate %d is %a, want %a", what, v, c, (double)a->positions[3 * v + c],
                         (double)floats[corner[v][c]].value);
    }
    dynem_asset_free(a);
}

static void test_glb_little_endian(void** state)
{
    (void)state;
    uint8_t glb[2048];
    size_t n = triangle_glb(glb, sizeof glb, 0, 12);
    check_triangle(glb, n, "aligned GLB");
    /* the version read the other way round (0x02000000) is refused, not read as 2 */
    uint8_t bad[2048];
    memcpy(bad, glb, n);
    put_le32(bad + 4, 0x02000000u);
    dynem_asset* a = NULL;
    assert_int_equal(dynem_asset_load_memory(NULL, bad, n, NULL, &a), DYNEM_ERROR_UNSUPPORTED);
    assert_null(a);
}

/* A hostile file: positions at byte 1, 2 or 3 of the BIN chunk (the spec asks for a
 * multiple of 4; tinygltf checks only the stride), indices at an odd offset, the whole
 * file at an odd address. */
static void test_glb_misaligned_accessors(void** state)
{
    (void)state;
    uint8_t glb[2048];
    for (unsigned pad = 1; pad <= 3; ++pad) {
        size_t n = triangle_glb(glb, sizeof glb, pad, 16);
        void* base;
        const uint8_t* odd = at_odd_address(glb, n, &base);
        char what[64];
        snprintf(what, sizeof what, "misaligned GLB (bufferView offset %u)", pad);
        check_triangle(odd, n, what);
        free(base);
    }
}

/* ---- acquirer state files (OpenEXR, uncompressed) --------------------------------------- */

static int contains(const uint8_t* hay, size_t n, const uint8_t* needle, size_t k)
{
    for (size_t i = 0; i + k <= n; ++i)
        if (!memcmp(hay + i, needle, k)) return 1;
    return 0;
}

static void test_state_file_little_endian(void** state)
{
    (void)state;
    enum { W = 64, H = 32 };
    dynem_acquirer_desc d = {.struct_size = sizeof d, .em_width = W, .em_height = H};
    dynem_context* ctx = NULL;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    dynem_acquirer* acq = NULL;
    if (dynem_acquirer_create(ctx, &d, &acq) != DYNEM_OK) fail_msg("dynem_acquirer_create: %s", dynem_last_error());
    static float colour[W * H * 3], depth[W * H];
    static uint8_t known[W * H];
    /* one texel with a colour and a depth whose bits are written below by hand */
    const uint32_t red_bits = 0x41a2b3c4u, depth_bits = 0x40c1d2e3u; /* 20.337776, 6.0569930 */
    memcpy(&colour[3 * 100], &red_bits, 4);
    colour[3 * 100 + 1] = colour[3 * 100 + 2] = 1.0f;
    memcpy(&depth[100], &depth_bits, 4);
    known[100] = 1;
    const dynem_em_view em = {W, H, colour, depth, known, {0, 0, 0}, 1};
    if (dynem_acquirer_set_em(acq, &em) != DYNEM_OK) fail_msg("dynem_acquirer_set_em: %s", dynem_last_error());
    char path[] = "/tmp/dynem_byte_order_XXXXXX";
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    close(fd);
    assert_int_equal(dynem_acquirer_save(acq, path), DYNEM_OK);
    FILE* f = fopen(path, "rb");
    assert_non_null(f);
    static uint8_t file[1 << 20];
    size_t n = fread(file, 1, sizeof file, f);
    fclose(f);
    remove(path);
    assert_true(n > 8 && n < sizeof file);
    const uint8_t magic[4] = {0x76, 0x2f, 0x31, 0x01}; /* 20000630, little-endian */
    assert_memory_equal(file, magic, 4);
    assert_int_equal(file[4], 2); /* version 2 in the low byte */
    const uint8_t red_le[4] = {0xc4, 0xb3, 0xa2, 0x41}, red_be[4] = {0x41, 0xa2, 0xb3, 0xc4};
    const uint8_t depth_le[4] = {0xe3, 0xd2, 0xc1, 0x40}, depth_be[4] = {0x40, 0xc1, 0xd2, 0xe3};
    assert_true(contains(file, n, red_le, 4));
    assert_true(contains(file, n, depth_le, 4));
    assert_false(contains(file, n, red_be, 4));
    assert_false(contains(file, n, depth_be, 4));
    dynem_acquirer_destroy(acq);
    dynem_context_destroy(ctx);
}

/* ---- 16-bit depth PNG ------------------------------------------------------------------ */

/* Rows handed to libpng with no transformation are the file's bytes: 0x06 0x31 is 1585 mm. */
static void test_depth_png_big_endian(void** state)
{
    (void)state;
    enum { W = 3 };
    const uint8_t row[2 * W] = {0x06, 0x31, 0xff, 0x00, 0x00, 0x01}; /* 1585, 65280, 1 */
    char path[] = "/tmp/dynem_byte_order_png_XXXXXX";
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    FILE* f = fdopen(fd, "wb");
    assert_non_null(f);
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, NULL, NULL, NULL);
    png_infop info = png_create_info_struct(png);
    assert_int_equal(setjmp(png_jmpbuf(png)), 0);
    png_init_io(png, f);
    png_set_IHDR(png, info, W, 1, 16, PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
                 PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    png_write_row(png, row);
    png_write_end(png, NULL);
    png_destroy_write_struct(&png, &info);
    fclose(f);
    uint16_t* depth = NULL;
    int w = 0, h = 0;
    char err[512] = "";
    int rc = dynem_png_read_depth16(path, &depth, &w, &h, err, sizeof err);
    remove(path);
    if (rc) fail_msg("dynem_png_read_depth16: %s", err);
    assert_int_equal(w, W), assert_int_equal(h, 1);
    assert_int_equal(depth[0], 1585);
    assert_int_equal(depth[1], 65280);
    assert_int_equal(depth[2], 1);
    free(depth);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_pfm_both_orders_same_values),
        cmocka_unit_test(test_radiance_rle_width_big_endian),
        cmocka_unit_test(test_glb_little_endian),
        cmocka_unit_test(test_glb_misaligned_accessors),
        cmocka_unit_test(test_state_file_little_endian),
        cmocka_unit_test(test_depth_png_big_endian),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
