/* test_fuzz_findings.c — unit tests for what the file-parser fuzz targets (tests/fuzz/)
 * found, each against the file that shows it (the fuzz inputs themselves are replayed by
 * ctest fuzz_replay_NAME from tests/fuzz/regress/NAME/).
 *
 * EM reader: a header that promises far more texels than its file holds used to pass the
 * offset-table check (8 bytes per chunk), so dynem_em_read_exr allocated 21 bytes per
 * promised texel and wrote 4 of them before the first chunk failed to decode: an 11 kB
 * file claiming 65536 × 1024 cost 1.4 GB of address space and 256 MB written. Now every
 * chunk's data must lie in the file first ("truncated", nothing allocated). */
#include "dynem/acquire.h"
#include "dynem/asset.h"

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

/* The EM size of the state file the test crafts from. */
enum { EM_W = 32, EM_H = 16 };

static char* temp_path(void)
{
    static char path[64];
    snprintf(path, sizeof path, "/tmp/dynem-test-fuzz-XXXXXX");
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    close(fd);
    return path;
}

static uint8_t* read_file(const char* path, size_t* size)
{
    FILE* f = fopen(path, "rb");
    assert_non_null(f);
    fseek(f, 0, SEEK_END);
    *size = (size_t)ftell(f);
    fseek(f, 0, SEEK_SET);
    uint8_t* data = malloc(*size);
    assert_non_null(data);
    assert_int_equal(fread(data, 1, *size, f), *size);
    fclose(f);
    return data;
}

static void write_file(const char* path, const uint8_t* data, size_t size)
{
    FILE* f = fopen(path, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(data, 1, size, f), size);
    fclose(f);
}

/* A real, uncompressed (one scanline per chunk) state file of the small EM. */
static void write_state_file(const char* path)
{
    dynem_context* ctx = NULL;
    dynem_acquirer* acq = NULL;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    dynem_acquirer_desc desc = {.em_width = EM_W, .em_height = EM_H};
    assert_int_equal(dynem_acquirer_create(ctx, &desc, &acq), DYNEM_OK);
    assert_int_equal(dynem_acquirer_save(acq, path), DYNEM_OK);
    dynem_acquirer_destroy(acq);
    dynem_context_destroy(ctx);
}

/* Rewrites the file's dataWindow (box2i: min.x, min.y, max.x, max.y, little-endian). */
static void set_data_window(uint8_t* data, size_t size, int32_t max_x, int32_t max_y)
{
    static const char key[] = "dataWindow\0box2i"; /* name, type, then a 4-byte size */
    uint8_t* at = memmem(data, size, key, sizeof key);
    assert_non_null(at);
    at += sizeof key + 4;
    assert_true(at + 16 <= data + size);
    int32_t box[4] = {0, 0, max_x, max_y};
    for (int i = 0; i < 4; ++i)
        for (int b = 0; b < 4; ++b) at[4 * i + b] = (uint8_t)((uint32_t)box[i] >> (8 * b));
}

static void test_em_header_promising_more_texels_than_the_file_holds(void** state)
{
    (void)state;
    char* path = temp_path();
    write_state_file(path);
    int w = 0, h = 0;
    float* colour = NULL;
    assert_int_equal(dynem_em_read_exr(NULL, path, &w, &h, &colour, NULL, NULL, NULL), DYNEM_OK);
    assert_int_equal(w, EM_W);
    assert_int_equal(h, EM_H);
    dynem_em_free(colour);

    size_t size = 0;
    uint8_t* data = read_file(path, &size);
    /* 1024 chunks: their offset table (8 kB) fits in the file, their data does not */
    assert_true(1024 * 8 <= size && size < 65536u * 1024 * 4);
    set_data_window(data, size, 65535, 1023);
    write_file(path, data, size);
    colour = NULL;
    w = h = -1;
    assert_int_equal(dynem_em_read_exr(NULL, path, &w, &h, &colour, NULL, NULL, NULL), DYNEM_ERROR_FORMAT);
    assert_non_null(strstr(dynem_last_error(), "is truncated (1024 chunks)"));
    assert_null(colour);
    assert_int_equal(w, -1);
    free(data);
    unlink(path);
}

/* glTF import: a raw Draco file whose (sequentially coded) face indices point beyond its
 * points was imported as is, and the importer's own passes over the triangles read past
 * every vertex array (ASan: heap-buffer-overflow in count_quality). Draco's decoder does
 * not check them; the importer now does. */
static void test_drc_face_index_beyond_the_points(void** state)
{
    (void)state;
    const char* path = DYNEM_SOURCE_DIR "/tests/fuzz/regress/gltf/drc-sequential-face-index-beyond-points.drc";
    dynem_asset* asset = NULL;
    assert_int_equal(dynem_asset_load(NULL, path, NULL, &asset), DYNEM_ERROR_FORMAT);
    assert_null(asset);
    assert_non_null(strstr(dynem_last_error(), ">= point count"));
}

/* glTF import: a raw Draco file whose POSITION attribute is typed bool made Draco load
 * arbitrary bytes as bool while converting it (UBSan: "load of value 211, which is not a
 * valid value for type 'const bool'"); now refused before any conversion. */
static void test_drc_bool_attribute(void** state)
{
    (void)state;
    const char* path = DYNEM_SOURCE_DIR "/tests/fuzz/regress/gltf/drc-bool-attribute-byte-211.drc";
    dynem_asset* asset = NULL;
    assert_int_equal(dynem_asset_load(NULL, path, NULL, &asset), DYNEM_ERROR_FORMAT);
    assert_null(asset);
    assert_non_null(strstr(dynem_last_error(), "no numeric type"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_em_header_promising_more_texels_than_the_file_holds),
        cmocka_unit_test(test_drc_face_index_beyond_the_points),
        cmocka_unit_test(test_drc_bool_attribute),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
