/* test_image_mutants.c — the image readers against the class of input the robustness
 * probe mutated (issue 12): a Radiance RLE .hdr, a PFM and an OpenEXR (ZIP, with alpha)
 * with bytes overwritten, truncated, or with a header number replaced by a hostile value
 * (0, -1, huge, 1e-200, nan). Every mutant must decode or fail with a message; a decoded
 * image must have a size within the documented limits, and its SH projection must give
 * finite coefficients or fail with a status (never Inf/NaN). Deterministic; under
 * ASan+UBSan an out-of-bounds access or an overflowing conversion aborts the test. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "dynem/acquire.h"
#include "dynem/image.h"
#include "dynem/sh.h"
#include "mutant_util.h"

#if defined(__GNUC__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wsign-compare"
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"
#endif
#define STB_IMAGE_WRITE_IMPLEMENTATION
#define STB_IMAGE_WRITE_STATIC
#include <stb_image_write.h>
#if defined(__GNUC__)
#pragma GCC diagnostic pop
#endif

enum { W = 32, H = 16, MUTANTS_PER_KIND = 400 };

static uint64_t rng_state = 0x2545F4914F6CDD1Dull;
static uint32_t rng(void) { return mutant_rng(&rng_state); }

static void pattern(float* rgb)
{
    for (int i = 0; i < W * H * 3; ++i) rgb[i] = (float)(0.05 + (i * 37 % 101) / 25.0);
}

static bytes radiance_base(const char* tmp)
{
    float rgb[W * H * 3];
    pattern(rgb);
    assert_true(stbi_write_hdr(tmp, W, H, 3, rgb) != 0); /* RLE scanlines (width ≥ 8) */
    bytes plain = mutant_read_file(tmp);
    /* two EXPOSURE lines (their product divides the pixels) for the number mutations */
    const char* format = "FORMAT=32-bit_rle_rgbe\n";
    const char* exposure = "EXPOSURE=2\nEXPOSURE=0.5\n";
    uint8_t* at = memmem(plain.data, plain.size, format, strlen(format));
    assert_non_null(at);
    size_t split = (size_t)(at - plain.data) + strlen(format), n = strlen(exposure);
    bytes b = {.size = plain.size + n, .data = malloc(plain.size + n)};
    assert_non_null(b.data);
    memcpy(b.data, plain.data, split);
    memcpy(b.data + split, exposure, n);
    memcpy(b.data + split + n, plain.data + split, plain.size - split);
    free(plain.data);
    return b;
}

static bytes pfm_base(void)
{
    char header[64];
    int n = snprintf(header, sizeof header, "PF\n%d %d\n-1.0\n", W, H);
    bytes b = {.size = (size_t)n + sizeof(float) * W * H * 3};
    b.data = malloc(b.size);
    assert_non_null(b.data);
    memcpy(b.data, header, (size_t)n);
    float rgb[W * H * 3];
    pattern(rgb);
    memcpy(b.data + n, rgb, sizeof rgb);
    return b;
}

static bytes exr_base(const char* tmp)
{
    static float rgb[W * H * 3], depth[W * H];
    static uint8_t known[W * H];
    pattern(rgb);
    for (int i = 0; i < W * H; ++i) depth[i] = 1 + i % 7, known[i] = i % 5 != 0;
    dynem_em_view em = {.width = W, .height = H, .colour = rgb, .depth = depth, .known = known};
    assert_int_equal(dynem_em_write_exr(NULL, tmp, &em), DYNEM_OK);
    return mutant_read_file(tmp);
}

/* A copy with the k-th number of the text header (before the pixel data) replaced. */
static bytes replace_header_number(const bytes* b, size_t header_end)
{
    static const char* hostile[] = {"0", "-1", "65537", "2147483648", "99999999999", "1e-200", "1e200", "nan", "-0"};
    size_t starts[64], ends[64], count = 0;
    for (size_t i = 0; i < header_end && count < 64; ++i) {
        if (!(b->data[i] >= '0' && b->data[i] <= '9')) continue;
        size_t e = i;
        while (e < header_end && strchr("0123456789.eE+-", b->data[e])) ++e;
        starts[count] = i, ends[count++] = e, i = e;
    }
    assert_true(count > 0);
    size_t k = rng() % count;
    const char* text = hostile[rng() % (sizeof hostile / sizeof *hostile)];
    size_t n = strlen(text), cut = ends[k] - starts[k];
    bytes m = {.size = b->size - cut + n};
    m.data = malloc(m.size);
    assert_non_null(m.data);
    memcpy(m.data, b->data, starts[k]);
    memcpy(m.data + starts[k], text, n);
    memcpy(m.data + starts[k] + n, b->data + ends[k], b->size - ends[k]);
    return m;
}

static size_t text_header_end(const bytes* b)
{
    if (b->data[0] == 'P') { /* PFM: three lines */
        size_t lines = 0, i = 0;
        while (i < b->size && lines < 3) lines += b->data[i++] == '\n';
        return i;
    }
    for (size_t i = 0; i + 1 < b->size; ++i) /* Radiance: the resolution line after a blank line */
        if (b->data[i] == '\n' && b->data[i + 1] == '\n') {
            size_t e = i + 2;
            while (e < b->size && b->data[e] != '\n') ++e;
            return e;
        }
    return 0;
}

static bytes mutate(const bytes* base, int kind)
{
    size_t header = text_header_end(base);
    if (kind == 1 && header) return replace_header_number(base, header);
    bytes m = {.size = base->size, .data = malloc(base->size)};
    assert_non_null(m.data);
    memcpy(m.data, base->data, base->size);
    if (kind == 2) {
        m.size = rng() % base->size;
        return m;
    }
    for (uint32_t k = 1 + rng() % 6; k--;) m.data[rng() % m.size] = (uint8_t)rng();
    return m;
}

/* Decodes; a decoded image is projected: finite coefficients or a failure. */
static int run_mutant(const bytes* m, int radiance)
{
    dynem_image img;
    dynem_status st = dynem_image_decode(m->data, m->size, &img);
    if (st != DYNEM_OK) {
        assert_true(strlen(dynem_last_error()) > 0);
        assert_null(img.rgb);
        return 0;
    }
    assert_true(img.width >= 1 && img.height >= 1 && (uint64_t)img.width * img.height <= (1u << 28));
    assert_non_null(img.rgb);
    if (radiance) /* RGBE pixels divided by the EXPOSURE product: finite, as promised */
        for (size_t i = 0; i < (size_t)img.width * img.height * 3; ++i) assert_true(isfinite(img.rgb[i]));
    dynem_sh_projector* p = NULL;
    dynem_sh_projector_desc d = {.width = img.width, .height = img.height, .bands = 3};
    assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_OK);
    float coeffs[9][3];
    st = dynem_sh_projector_project(p, &(dynem_em_view){.width = img.width, .height = img.height, .colour = img.rgb, .known = img.known}, coeffs);
    if (st == DYNEM_OK)
        for (int i = 0; i < 9; ++i)
            for (int c = 0; c < 3; ++c) assert_true(isfinite(coeffs[i][c]));
    else
        assert_true(strlen(dynem_last_error()) > 0);
    dynem_sh_projector_destroy(p);
    dynem_image_free(&img);
    return 1;
}

static void test_mutants(void** s)
{
    (void)s;
    char tmp[] = "/tmp/dynem-image-mutants-XXXXXX";
    int fd = mkstemp(tmp);
    assert_true(fd >= 0);
    close(fd);
    bytes bases[3] = {radiance_base(tmp), pfm_base(), exr_base(tmp)};
    const char* names[3] = {"hdr", "pfm", "exr"};
    for (int f = 0; f < 3; ++f) {
        for (int kind = 0; kind < 3; ++kind) {
            if (kind == 1 && !text_header_end(&bases[f])) continue; /* EXR: binary header */
            int decoded = 0;
            for (int i = 0; i < MUTANTS_PER_KIND; ++i) {
                bytes m = mutate(&bases[f], kind);
                decoded += run_mutant(&m, f == 0);
                free(m.data);
            }
            print_message("%s, mutation %d: %d of %d decoded\n", names[f], kind, decoded, MUTANTS_PER_KIND);
            assert_true(decoded < MUTANTS_PER_KIND); /* the failure path was taken too */
        }
        free(bases[f].data);
    }
    unlink(tmp);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_mutants)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
