// test_image_io.cpp — HDR readers against independent encoders/decoders: stb_image
// (Radiance, on the real probes and on files stb_image_write makes), the OpenEXR C++ API
// (scanline, tiled, luminance-only files), hand-made PFM and flat-RGBE files; bad input.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"
#pragma GCC diagnostic ignored "-Wsign-compare"
#pragma GCC diagnostic ignored "-Wunused-but-set-variable"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#define STB_IMAGE_IMPLEMENTATION
#define STB_IMAGE_WRITE_IMPLEMENTATION
#define STBI_ONLY_HDR
#include <stb_image.h>
#include <stb_image_write.h>
#pragma GCC diagnostic pop

#include <ImfRgbaFile.h>
#include <ImfTiledRgbaFile.h>
#include <ImfArray.h>
#include <ImfRgbaFile.h>

#include "dynem/image.h"

#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>
// cmocka last: its skip()/fail() macros would clash with OpenEXR and iostream names.
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
extern "C" {
#include <cmocka.h>

/* Subtests skipped because ../shared/data is absent: main then exits 77 (skipped). */
static int data_absent;
}

static std::string tmp_path(const char* name)
{
    const char* dir = getenv("TMPDIR");
    return std::string(dir ? dir : "/tmp") + "/dynem_test_" + std::to_string(getpid()) + "_" + name;
}

static std::vector<unsigned char> read_file(const std::string& p)
{
    std::vector<unsigned char> b;
    FILE* f = fopen(p.c_str(), "rb");
    if (!f) return b;
    int c;
    while ((c = fgetc(f)) != EOF) b.push_back((unsigned char)c);
    fclose(f);
    return b;
}

static void write_file(const std::string& p, const void* d, size_t n)
{
    FILE* f = fopen(p.c_str(), "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(d, 1, n, f), n);
    fclose(f);
}

static void compare_with_stb(const std::string& path)
{
    int w, h, c;
    float* ref = stbi_loadf(path.c_str(), &w, &h, &c, 3);
    assert_non_null(ref);
    dynem_image img;
    assert_int_equal(dynem_image_load(path.c_str(), &img), DYNEM_OK);
    assert_int_equal(img.width, w);
    assert_int_equal(img.height, h);
    assert_null(img.known);
    for (size_t i = 0; i < (size_t)w * h * 3; ++i) assert_true(img.rgb[i] == ref[i]);
    dynem_image_free(&img);
    stbi_image_free(ref);
}

static void test_probes_match_stb(void**)
{
    const char* names[] = {"ennis", "pisa", "uffizi", "wells"};
    int found = 0;
    for (const char* n : names) {
        std::string p = std::string(DYNEM_DATA_DIR) + "/probes/" + n + ".hdr";
        if (read_file(p).empty()) continue;
        compare_with_stb(p);
        found++;
    }
    if (!found) {
        printf("skipped: no probes in %s/probes (../shared/data absent)\n", DYNEM_DATA_DIR);
        data_absent++;
        skip();
    }
}

static std::vector<float> pattern(int w, int h, int seed)
{
    std::vector<float> v((size_t)w * h * 3);
    for (size_t i = 0; i < v.size(); ++i) v[i] = (float)(std::pow(2.0, (int)((i * 7 + seed) % 23) - 11) * (1 + (i % 5)));
    return v;
}

static void test_radiance_rle_and_flat(void**)
{
    /* stb_image_write: RLE scanlines for width ≥ 8, flat for narrower images */
    for (int w : {3, 8, 97, 300}) {
        int h = 5 + w % 7;
        std::vector<float> px = pattern(w, h, w);
        for (int i = 0; i < w; ++i) px[3 * i] = px[3 * i + 1] = px[3 * i + 2] = 1.5f; /* long runs */
        std::string p = tmp_path(("rle" + std::to_string(w) + ".hdr").c_str());
        assert_true(stbi_write_hdr(p.c_str(), w, h, 3, px.data()) != 0);
        compare_with_stb(p);
        remove(p.c_str());
    }
    /* a flat (uncompressed) file of width ≥ 8, written by hand, with a (1,1,1,n) run and +Y order */
    int w = 10, h = 2;
    std::string hdr = "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nEXPOSURE=2\n\n+Y 2 +X 10\n";
    std::vector<unsigned char> b(hdr.begin(), hdr.end());
    for (int y = 0; y < h; ++y) {
        unsigned char pix[4] = {(unsigned char)(64 + y), 128, 200, 130};
        b.insert(b.end(), pix, pix + 4);
        unsigned char run[4] = {1, 1, 1, (unsigned char)(w - 1)};
        b.insert(b.end(), run, run + 4);
    }
    dynem_image img;
    assert_int_equal(dynem_image_decode(b.data(), b.size(), &img), DYNEM_OK);
    assert_int_equal(img.width, w);
    double f = std::ldexp(1.0, 130 - 136) / 2.0; /* EXPOSURE=2 undone */
    for (int x = 0; x < w; ++x) {
        assert_true(img.rgb[3 * x] == (float)(65 * f));           /* top row = file's last (+Y) */
        assert_true(img.rgb[3 * (w + x)] == (float)(64 * f));
        assert_true(img.rgb[3 * x + 2] == (float)(200 * f));
    }
    dynem_image_free(&img);
}

static std::vector<unsigned char> make_pfm(int w, int h, int ch, bool little, const std::vector<float>& rows_bottom_up)
{
    std::string head = std::string(ch == 3 ? "PF" : "Pf") + "\n" + std::to_string(w) + " " + std::to_string(h) + "\n" +
                       (little ? "-1.0" : "1.0") + "\n";
    std::vector<unsigned char> b(head.begin(), head.end());
    for (float f : rows_bottom_up) {
        uint32_t u;
        memcpy(&u, &f, 4);
        for (int k = 0; k < 4; ++k) b.push_back((unsigned char)(little ? u >> (8 * k) : u >> (8 * (3 - k))));
    }
    return b;
}

static void test_pfm(void**)
{
    int w = 7, h = 4;
    for (int ch : {1, 3})
        for (bool little : {true, false}) {
            std::vector<float> data((size_t)w * h * ch);
            for (size_t i = 0; i < data.size(); ++i) data[i] = (float)i * 0.25f - 1.0f;
            std::vector<unsigned char> b = make_pfm(w, h, ch, little, data);
            dynem_image img;
            assert_int_equal(dynem_image_decode(b.data(), b.size(), &img), DYNEM_OK);
            for (int y = 0; y < h; ++y)
                for (int x = 0; x < w; ++x)
                    for (int c = 0; c < 3; ++c) {
                        size_t src = ((size_t)(h - 1 - y) * w + x) * ch + (ch == 3 ? c : 0);
                        assert_true(img.rgb[((size_t)y * w + x) * 3 + c] == data[src]);
                    }
            dynem_image_free(&img);
        }
}

static void check_exr(const std::string& p, int w, int h, const Imf::Array2D<Imf::Rgba>& px, bool grey)
{
    dynem_image img;
    assert_int_equal(dynem_image_load(p.c_str(), &img), DYNEM_OK);
    assert_int_equal(img.width, w);
    assert_int_equal(img.height, h);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
            const Imf::Rgba& q = px[y][x];
            float* o = img.rgb + ((size_t)y * w + x) * 3;
            if (grey) {
                /* WRITE_Y stores luminance; all three outputs equal it (px = Imf's read-back) */
                assert_true(o[0] == o[1] && o[1] == o[2]);
                assert_true(o[0] == (float)q.g);
            } else {
                assert_true(o[0] == (float)q.r && o[1] == (float)q.g && o[2] == (float)q.b);
            }
        }
    dynem_image_free(&img);
}

static void test_exr_scanline_tiled_grey(void**)
{
    int w = 37, h = 21;
    Imf::Array2D<Imf::Rgba> px(h, w);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) px[y][x] = Imf::Rgba(0.5f + x, 0.25f * y, (float)(x * y) / 64.0f, 1.0f);
    for (Imf::Compression comp : {Imf::NO_COMPRESSION, Imf::ZIP_COMPRESSION, Imf::PIZ_COMPRESSION}) {
        std::string p = tmp_path("scan.exr");
        {
            Imf::RgbaOutputFile f(p.c_str(), w, h, Imf::WRITE_RGB, 1, Imath::V2f(0, 0), 1, Imf::INCREASING_Y, comp);
            f.setFrameBuffer(&px[0][0], 1, w);
            f.writePixels(h);
        }
        check_exr(p, w, h, px, false);
        remove(p.c_str());
    }
    std::string p = tmp_path("tiled.exr");
    {
        Imf::TiledRgbaOutputFile f(p.c_str(), w, h, 16, 8, Imf::ONE_LEVEL, Imf::ROUND_DOWN, Imf::WRITE_RGBA);
        f.setFrameBuffer(&px[0][0], 1, w);
        f.writeTiles(0, f.numXTiles() - 1, 0, f.numYTiles() - 1);
    }
    check_exr(p, w, h, px, false);
    {
        dynem_image img;
        assert_int_equal(dynem_image_load(p.c_str(), &img), DYNEM_OK);
        assert_non_null(img.known); /* alpha 1 everywhere: all known */
        for (int i = 0; i < w * h; ++i) assert_int_equal(img.known[i], 1);
        dynem_image_free(&img);
    }
    remove(p.c_str());
    /* an EM-style file: alpha 0 marks unknown texels */
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) px[y][x].a = (x + y) % 3 ? 1.0f : 0.0f;
    p = tmp_path("alpha.exr");
    {
        Imf::RgbaOutputFile f(p.c_str(), w, h, Imf::WRITE_RGBA);
        f.setFrameBuffer(&px[0][0], 1, w);
        f.writePixels(h);
    }
    {
        dynem_image img;
        assert_int_equal(dynem_image_load(p.c_str(), &img), DYNEM_OK);
        assert_non_null(img.known);
        for (int y = 0; y < h; ++y)
            for (int x = 0; x < w; ++x) assert_int_equal(img.known[y * w + x], (x + y) % 3 ? 1 : 0);
        dynem_image_free(&img);
    }
    remove(p.c_str());
    p = tmp_path("grey.exr");
    {
        Imf::RgbaOutputFile f(p.c_str(), w, h, Imf::WRITE_Y);
        f.setFrameBuffer(&px[0][0], 1, w);
        f.writePixels(h);
    }
    Imf::Array2D<Imf::Rgba> back(h, w);
    {
        Imf::RgbaInputFile f(p.c_str());
        f.setFrameBuffer(&back[0][0], 1, w);
        f.readPixels(0, h - 1);
    }
    check_exr(p, w, h, back, true);
    /* truncated EXR: clear error, no crash */
    std::vector<unsigned char> b = read_file(p);
    dynem_image img;
    for (size_t cut : {b.size() / 2, (size_t)40, (size_t)4}) {
        assert_int_equal(dynem_image_decode(b.data(), cut, &img), DYNEM_ERROR_FORMAT);
        assert_null(img.rgb);
    }
    remove(p.c_str());
}

static void test_bad_input(void**)
{
    dynem_image img;
    assert_int_equal(dynem_image_decode("", 0, &img), DYNEM_ERROR_FORMAT);
    assert_int_equal(dynem_image_decode("GIF89a", 6, &img), DYNEM_ERROR_FORMAT);
    assert_int_equal(dynem_image_load("/nonexistent/x.hdr", &img), DYNEM_ERROR_IO);
    assert_int_equal(dynem_image_decode(NULL, 0, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    std::string p = tmp_path("empty.hdr");
    write_file(p, "", 0);
    assert_int_equal(dynem_image_load(p.c_str(), &img), DYNEM_ERROR_FORMAT);
    assert_true(strstr(dynem_last_error(), "empty") != NULL);
    remove(p.c_str());
    /* std::string literals keep the embedded NUL bytes of the RLE cases. */
    using namespace std::string_literals;
    const struct {
        std::string data;
        const char* message;
    } cases[] = {
        {"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 0 +X 16\n"s, "zero or negative image size"},
        {"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 4 X 16\n"s, "bad resolution line"},
        {"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n"s, "ends before the resolution line"},
        {"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 99999999 +X 99999999\n"s, "exceeds the limit"},
        {"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 2 +X 16\n\x02\x02\x00\x10\x05\x01"s, "truncated"},
        {"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1 +X 16\n\x02\x02\x00\x11"s, "RLE scanline width 17, expected 16"},
        {"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1 +X 16\n\x02\x02\x00\x10\xff\x01"s, "run overflows"},
        {"#?RADIANCE\n\n-Y 1 +X 2\n\x01\x01\x01\x05"s, "repeat run without a pixel"},
        {"PF\n0 0\n-1\n"s, "zero or negative image size"},
        {"PF\n4 4\n-1\n\x01\x02"s, "truncated raster"},
        {"PF\n4 4\n0\n"s, "bad scale"},
        {"PF\n-3 4\n-1\n"s, "zero or negative image size"},
    };
    for (const auto& c : cases) {
        assert_int_not_equal(dynem_image_decode(c.data.data(), c.data.size(), &img), DYNEM_OK);
        assert_null(img.rgb);
        if (!strstr(dynem_last_error(), c.message)) {
            printf("expected '%s', got '%s'\n", c.message, dynem_last_error());
            fail();
        }
    }
    const char* xyze = "#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 1 +X 1\n\x80\x80\x80\x80";
    assert_int_equal(dynem_image_decode(xyze, strlen(xyze), &img), DYNEM_ERROR_UNSUPPORTED);
    /* truncated real probe */
    std::string probe = std::string(DYNEM_DATA_DIR) + "/probes/pisa.hdr";
    std::vector<unsigned char> b = read_file(probe);
    if (b.empty()) {
        printf("skipped: the truncated-probe check (%s absent)\n", probe.c_str());
        data_absent++;
    } else {
        assert_int_equal(dynem_image_decode(b.data(), b.size() - 100, &img), DYNEM_ERROR_FORMAT);
        assert_true(strstr(dynem_last_error(), "truncated") != NULL);
        b[200] ^= 0x7f; /* corrupt a run byte somewhere in the raster */
        dynem_status st = dynem_image_decode(b.data(), b.size(), &img);
        if (st == DYNEM_OK) dynem_image_free(&img); /* a flipped byte may stay valid */
    }
}

/* EXPOSURE lines multiply: a product that underflows (two 1e-200) would make every pixel
 * Inf, one that overflows (two 1e200) would zero the image. Both are refused, as is a
 * product outside [1e-30, 1e30] and a pixel that leaves the float range when divided. */
static void test_exposure_edges(void**)
{
    using namespace std::string_literals;
    const std::string mid = "\x80\x80\x80\x80"s, bright = "\xff\xff\xff\xff"s; /* 0.5 and 255·2^119 */
    const struct {
        std::string exposure, pixel;
        const char* message;
    } bad[] = {
        {"EXPOSURE=1e-200\nEXPOSURE=1e-200\n", mid, "outside [1e-30, 1e30]"},
        {"EXPOSURE=1e200\nEXPOSURE=1e200\n", mid, "outside [1e-30, 1e30]"},
        {"EXPOSURE=1e-20\nEXPOSURE=1e-20\n", mid, "outside [1e-30, 1e30]"},
        {"EXPOSURE=1e-30\n", bright, "not a finite float"},
    };
    dynem_image img;
    for (const auto& c : bad) {
        std::string f = "#?RADIANCE\n" + c.exposure + "\n-Y 1 +X 1\n" + c.pixel;
        assert_int_equal(dynem_image_decode(f.data(), f.size(), &img), DYNEM_ERROR_FORMAT);
        assert_null(img.rgb);
        if (!strstr(dynem_last_error(), c.message)) {
            printf("expected '%s', got '%s'\n", c.message, dynem_last_error());
            fail();
        }
    }
    /* at the ends of the range the pixels are still exact */
    std::string f = "#?RADIANCE\nEXPOSURE=1e-15\nEXPOSURE=1e-15\n\n-Y 1 +X 1\n" + mid;
    assert_int_equal(dynem_image_decode(f.data(), f.size(), &img), DYNEM_OK);
    assert_true(img.rgb[0] == (float)(0.5 / (1e-15 * 1e-15)));
    dynem_image_free(&img);
    f = "#?RADIANCE\nEXPOSURE=1e30\n\n-Y 1 +X 1\n" + bright;
    assert_int_equal(dynem_image_decode(f.data(), f.size(), &img), DYNEM_OK);
    assert_true(img.rgb[2] == (float)(255 * std::ldexp(1.0, 119) / 1e30));
    dynem_image_free(&img);
}

/* dynem_image_load reads regular files only, and at most DYNEM_IMAGE_MAX_FILE_BYTES
 * (a sparse file just over it is refused from its size, without reading it). FIFOs and
 * /dev/zero are covered in test_sh_cli.sh, under a timeout. */
static void test_load_refuses_non_regular_and_huge(void**)
{
    dynem_image img;
    std::string dir = tmp_path("dir.hdr");
    assert_int_equal(mkdir(dir.c_str(), 0700), 0);
    assert_int_equal(dynem_image_load(dir.c_str(), &img), DYNEM_ERROR_IO);
    assert_non_null(strstr(dynem_last_error(), "not a regular file (a directory)"));
    rmdir(dir.c_str());
    std::string big = tmp_path("sparse.pfm");
    FILE* f = fopen(big.c_str(), "wb");
    assert_non_null(f);
    fputs("PF\n16384 16384\n-1\n", f);
    fclose(f);
    assert_int_equal(truncate(big.c_str(), (off_t)DYNEM_IMAGE_MAX_FILE_BYTES + 1), 0);
    assert_int_equal(dynem_image_load(big.c_str(), &img), DYNEM_ERROR_FORMAT);
    assert_non_null(strstr(dynem_last_error(), "larger than the 2147483648-byte image file limit"));
    assert_null(img.rgb);
    remove(big.c_str());
}

/* Peak memory of an EXR decode, in bytes per pixel, measured as the rise of the maximum
 * resident set in a forked child (so earlier tests do not mask it). */
static double exr_decode_peak_bytes_per_pixel(const std::vector<unsigned char>& file, int w, int h)
{
    int fds[2];
    assert_int_equal(pipe(fds), 0);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        struct rusage before, after;
        getrusage(RUSAGE_SELF, &before);
        dynem_image img;
        double per_pixel = -1;
        if (dynem_image_decode(file.data(), file.size(), &img) == DYNEM_OK && img.rgb[3 * (size_t)w * h - 1] == 0.25f &&
            img.known && img.known[(size_t)w * h - 1] == 1) {
            getrusage(RUSAGE_SELF, &after);
            per_pixel = (after.ru_maxrss - before.ru_maxrss) * 1024.0 / ((double)w * h);
        }
        if (write(fds[1], &per_pixel, sizeof per_pixel) != sizeof per_pixel) _exit(2);
        _exit(0);
    }
    close(fds[1]);
    double per_pixel = -2;
    assert_int_equal(read(fds[0], &per_pixel, sizeof per_pixel), (ssize_t)sizeof per_pixel);
    close(fds[0]);
    int status = 0;
    waitpid(pid, &status, 0);
    return per_pixel;
}

/* The EXR reader decodes straight into the output (12 B/px + 1 for the alpha mask) plus
 * one chunk of scratch: a 2048×2048 RGBA ZIP file (a few kB: one constant colour) must
 * not cost the 29+ B/px that full-size float planes next to the output did. */
static void test_exr_peak_memory(void**)
{
    const int w = 2048, h = 2048;
    const int rows = 16; /* one ZIP chunk */
    std::vector<Imf::Rgba> block((size_t)w * rows, Imf::Rgba(1.0f, 0.5f, 0.25f, 1.0f));
    std::string p = tmp_path("const.exr");
    {
        Imf::RgbaOutputFile f(p.c_str(), w, h, Imf::WRITE_RGBA, 1, Imath::V2f(0, 0), 1, Imf::INCREASING_Y,
                              Imf::ZIP_COMPRESSION);
        for (int y = 0; y < h; y += rows) { /* the same 16 rows again and again */
            f.setFrameBuffer(block.data() - (ptrdiff_t)y * w, 1, w);
            f.writePixels(rows);
        }
    }
    std::vector<unsigned char> b = read_file(p);
    remove(p.c_str());
    assert_true(b.size() < (size_t)w * h / 8); /* the point: a small file */
    double per_pixel = exr_decode_peak_bytes_per_pixel(b, w, h);
    printf("EXR %dx%d (%zu bytes): peak %.1f bytes per pixel\n", w, h, b.size(), per_pixel);
    assert_true(per_pixel >= 0); /* decoded, with the right last pixel */
    const char* sanitize = getenv("DYNEM_SANITIZE");
    if (sanitize && !strcmp(sanitize, "1")) {
        printf("note: resident-set bound not checked under ASan (shadow memory, quarantine)\n");
        return;
    }
    assert_true(per_pixel >= 12.0); /* the output itself is resident: the measure works */
    assert_true(per_pixel < 16.0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_probes_match_stb),
        cmocka_unit_test(test_radiance_rle_and_flat),
        cmocka_unit_test(test_pfm),
        cmocka_unit_test(test_exr_scanline_tiled_grey),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_exposure_edges),
        cmocka_unit_test(test_load_refuses_non_regular_and_huge),
        cmocka_unit_test(test_exr_peak_memory),
    };
    int failed = cmocka_run_group_tests(tests, NULL, NULL);
    if (failed || !data_absent) return failed;
    /* cmocka's skip() passes: report the test skipped (ctest SKIP_RETURN_CODE 77) */
    printf("SKIPPED: %d subtest(s) need %s, absent (set DYNEM_DATA_DIR); the other subtests passed\n", data_absent,
           "the probes of ../shared/data/probes");
    return 77;
}
