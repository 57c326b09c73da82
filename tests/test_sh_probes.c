/* test_sh_probes.c — on the real light probes (../shared/data/probes, every .hdr): N-band SH
 * irradiance of the fast float path vs the exact N-band truncation computed in double,
 * and both vs brute-force cosine convolution of the same image in double. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "dynem/image.h"
#include "dynem/sh.h"
#include "sh_test_util.h"

enum { NORMALS = 160 };

static void normals_set(double (*n)[3])
{
    uint64_t s = 99;
    double fixed[6][3] = {{0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {1, 0, 0}, {0, 0, -1}, {-1, 0, 0}}; /* poles, seam */
    for (int k = 0; k < NORMALS; ++k) {
        double v[3];
        if (k < 6) v[0] = fixed[k][0], v[1] = fixed[k][1], v[2] = fixed[k][2];
        else
            do {
                for (int c = 0; c < 3; ++c) v[c] = 2 * tu_uniform(&s) - 1;
            } while (v[0] * v[0] + v[1] * v[1] + v[2] * v[2] > 1 || v[0] * v[0] + v[1] * v[1] + v[2] * v[2] < 1e-2);
        double len = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        for (int c = 0; c < 3; ++c) n[k][c] = v[c] / len;
    }
}

static void brute_force(const dynem_image* img, double (*n)[3], double (*E)[3])
{
    int W = img->width, H = img->height;
    for (int k = 0; k < NORMALS; ++k) E[k][0] = E[k][1] = E[k][2] = 0;
    for (int v = 0; v < H; ++v) {
        double dw = (2 * TPI / W) * (cos(TPI * v / H) - cos(TPI * (v + 1) / H));
        for (int u = 0; u < W; ++u) {
            double d[3];
            tu_texel_dir(W, H, u, v, d);
            const float* L = img->rgb + 3 * ((size_t)v * W + u);
            for (int k = 0; k < NORMALS; ++k) {
                double c = n[k][0] * d[0] + n[k][1] * d[1] + n[k][2] * d[2];
                if (c > 0)
                    for (int ch = 0; ch < 3; ++ch) E[k][ch] += L[ch] * c * dw;
            }
        }
    }
}

static void test_probes(void** state)
{
    (void)state;
    const char* names[] = {"ennis", "pisa", "uffizi", "wells"};
    static double n[NORMALS][3], bf[NORMALS][3];
    normals_set(n);
    int found = 0;
    for (int pi = 0; pi < 4; ++pi) {
        char path[512];
        snprintf(path, sizeof path, "%s/probes/%s.hdr", DYNEM_DATA_DIR, names[pi]);
        FILE* f = fopen(path, "rb");
        if (!f) continue; /* absent: main() already made sure at least one is there */
        fclose(f);
        dynem_image img;
        assert_int_equal(dynem_image_load(path, &img), DYNEM_OK); /* present must load */
        found++;
        brute_force(&img, n, bf);
        double bf_rms = 0;
        for (int k = 0; k < NORMALS; ++k)
            for (int ch = 0; ch < 3; ++ch) bf_rms += bf[k][ch] * bf[k][ch];
        bf_rms = sqrt(bf_rms / (3.0 * NORMALS));
        int band_list[] = {2, 3, 5, 8, 12};
        double prev_trunc = INFINITY;
        for (int bi = 0; bi < 5; ++bi) {
            int B = band_list[bi];
            static double ref[DYNEM_SH_MAX_COEFFS][3];
            float fast[DYNEM_SH_MAX_COEFFS][3];
            assert_int_equal(dynem_sh_project_reference(img.width, img.height, B, 0, img.rgb, NULL, ref, NULL), DYNEM_OK);
            dynem_sh_projector* p = NULL;
            dynem_sh_projector_desc d = {.width = img.width, .height = img.height, .bands = B};
            assert_int_equal(dynem_sh_projector_create(&d, &p), DYNEM_OK);
            assert_int_equal(dynem_sh_projector_project(p, TU_EM(img.width, img.height, img.rgb, NULL), fast), DYNEM_OK);
            dynem_sh_projector_destroy(p);
            double impl = 0, trunc = 0;
            for (int k = 0; k < NORMALS; ++k) {
                double y[DYNEM_SH_MAX_COEFFS], exact[3] = {0, 0, 0};
                dynem_sh_eval_basis_d(B, n[k], y);
                for (int l = 0; l < B; ++l)
                    for (int i = l * l; i < (l + 1) * (l + 1); ++i)
                        for (int ch = 0; ch < 3; ++ch) exact[ch] += dynem_sh_cosine_lobe(l) * ref[i][ch] * y[i];
                float nf[3] = {(float)n[k][0], (float)n[k][1], (float)n[k][2]}, e[3];
                assert_int_equal(dynem_sh_irradiance(B, (const float (*)[3])fast, nf, e), DYNEM_OK);
                for (int ch = 0; ch < 3; ++ch) {
                    impl = fmax(impl, fabs(e[ch] - exact[ch]));
                    trunc += (exact[ch] - bf[k][ch]) * (exact[ch] - bf[k][ch]);
                }
            }
            impl /= bf_rms;
            trunc = sqrt(trunc / (3.0 * NORMALS)) / bf_rms;
            printf("%-7s %2d bands: truncation %.4f %% rel RMS, implementation max %.2e rel\n", names[pi], B,
                   100 * trunc, impl);
            assert_true(impl < 1e-4);
            if (B == 5) assert_true(trunc < 0.02); /* about 0.5–1.2 % on these probes */
            if (B >= 3) assert_true(trunc < prev_trunc * 1.05);
            prev_trunc = trunc;
        }
        dynem_image_free(&img);
    }
    assert_true(found > 0);
}

int main(void)
{
    char path[512];
    snprintf(path, sizeof path, "%s/probes/pisa.hdr", DYNEM_DATA_DIR);
    FILE* f = fopen(path, "rb");
    if (!f) {
        printf("SKIP: no probes under %s/probes (../shared/data absent)\n", DYNEM_DATA_DIR);
        return 77;
    }
    fclose(f);
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_probes)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
