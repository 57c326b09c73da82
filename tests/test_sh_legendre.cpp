// test_sh_legendre.cpp — the SH basis against C++17 std::sph_legendre (an independent
// evaluation, in double) at random directions and exactly at the poles and the seam.
// Our basis has no Condon–Shortley phase; std::sph_legendre includes (−1)^m.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <vector>

#include "dynem/sh.h"

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

static void reference(int B, const double d[3], double* out)
{
    double theta = std::acos(std::fmax(-1.0, std::fmin(1.0, d[1]))), phi = std::atan2(d[0], d[2]);
    for (int l = 0; l < B; ++l)
        for (int m = -l; m <= l; ++m) {
            int am = m < 0 ? -m : m;
            double p = std::sph_legendre(l, am, theta) * ((am & 1) ? -1.0 : 1.0);
            double v = m == 0 ? p : m > 0 ? std::sqrt(2.0) * p * std::cos(am * phi) : std::sqrt(2.0) * p * std::sin(am * phi);
            out[l * (l + 1) + m] = v;
        }
}

static void test_against_sph_legendre(void**)
{
    const int B = DYNEM_SH_MAX_BANDS;
    std::vector<std::vector<double>> dirs = {
        {0, 1, 0}, {0, -1, 0},                 // poles
        {0, 0, 1}, {0, 0.6, 0.8}, {0, -0.6, 0.8}, // seam φ = 0
        {-1e-300, 0, 1}, {-1e-9, 0.3, 0.95},  // just before the seam (φ → 2π)
        {1, 0, 0}, {0, 0, -1}, {-1, 0, 0}, {1e-12, 1, 0}, {0, -1, 1e-12},
    };
    uint64_t s = 42;
    for (int k = 0; k < 500; ++k) {
        std::vector<double> v(3);
        for (double& x : v) {
            s ^= s << 13, s ^= s >> 7, s ^= s << 17;
            x = (double)(s >> 11) / 9007199254740992.0 * 2 - 1;
        }
        dirs.push_back(v);
    }
    double worst = 0;
    for (auto& v : dirs) {
        double n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
        double d[3] = {v[0] / n, v[1] / n, v[2] / n};
        double got[DYNEM_SH_MAX_COEFFS], ref[DYNEM_SH_MAX_COEFFS];
        assert_int_equal(dynem_sh_eval_basis_d(B, v.data(), got), DYNEM_OK);
        reference(B, d, ref);
        for (int i = 0; i < B * B; ++i) {
            assert_true(std::isfinite(got[i]));
            worst = std::fmax(worst, std::fabs(got[i] - ref[i]));
        }
        float vf[3] = {(float)v[0], (float)v[1], (float)v[2]}, gf[DYNEM_SH_MAX_COEFFS];
        assert_int_equal(dynem_sh_eval_basis(B, vf, gf), DYNEM_OK);
        for (int i = 0; i < B * B; ++i) assert_true(std::isfinite(gf[i]));
    }
    std::printf("max |ours − std::sph_legendre| over %zu directions, 16 bands: %.3g\n", dirs.size(), worst);
    assert_true(worst < 1e-10); // std::sph_legendre itself is good to ~1e-11 at l = 15
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_against_sph_legendre)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
