/* test_sh_basis.c — basis vs closed forms (l ≤ 2) and orthonormality by quadrature. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "dynem/sh.h"

static void closed_forms(const double d[3], double* y)
{
    const double pi = 3.14159265358979323846;
    double x = d[0], up = d[1], z = d[2];
    y[0] = 0.5 * sqrt(1 / pi);
    double c1 = sqrt(3 / (4 * pi));
    y[1] = c1 * x, y[2] = c1 * up, y[3] = c1 * z;
    /* l = 2 in the SH frame (X, Y, Z) = (z, x, y): Y_2,-2 ∝ XY, Y_2,-1 ∝ YZ, Y_2,0 ∝ 3Z²-1,
     * Y_2,1 ∝ XZ, Y_2,2 ∝ X²-Y². */
    double X = z, Y = x, Z = up;
    y[4] = 0.5 * sqrt(15 / pi) * X * Y;
    y[5] = 0.5 * sqrt(15 / pi) * Y * Z;
    y[6] = 0.25 * sqrt(5 / pi) * (3 * Z * Z - 1);
    y[7] = 0.5 * sqrt(15 / pi) * X * Z;
    y[8] = 0.25 * sqrt(15 / pi) * (X * X - Y * Y);
}

static void test_matches_closed_forms(void** state)
{
    (void)state;
    srand(7);
    double dirs[64][3] = {{0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {1e-12, 1, 0}, {0, 0, -1}};
    for (int i = 5; i < 64; ++i)
        for (int k = 0; k < 3; ++k) dirs[i][k] = 2.0 * rand() / RAND_MAX - 1.0;
    for (int i = 0; i < 64; ++i) {
        double n = sqrt(dirs[i][0] * dirs[i][0] + dirs[i][1] * dirs[i][1] + dirs[i][2] * dirs[i][2]);
        double u[3] = {dirs[i][0] / n, dirs[i][1] / n, dirs[i][2] / n};
        double ref[9], got[9];
        closed_forms(u, ref);
        assert_int_equal(dynem_sh_eval_basis_d(3, dirs[i], got), DYNEM_OK);
        for (int k = 0; k < 9; ++k) assert_true(fabs(got[k] - ref[k]) < 1e-12);
    }
}

static void test_orthonormal_16_bands(void** state)
{
    (void)state;
    /* Gauss–Legendre in cos θ (exact for the degree ≤ 30 polynomials in cos θ that products
     * of l ≤ 15 functions give) × uniform φ (exact for |m1 ± m2| < NP): the Gram matrix is
     * then computed exactly up to rounding, so any deviation is the basis's. */
    enum { B = 16, N = B * B, NT = 24, NP = 48 };
    static double gram[N][N];
    double basis[N], x[NT], w[NT];
    const double pi = 3.14159265358979323846;
    for (int i = 0; i < NT; ++i) { /* Newton on the Legendre recurrence */
        double z = cos(pi * (i + 0.75) / (NT + 0.5)), pp = 1;
        for (int it = 0; it < 100; ++it) {
            double p1 = 1, p2 = 0;
            for (int j = 1; j <= NT; ++j) {
                double p3 = p2;
                p2 = p1, p1 = ((2.0 * j - 1) * z * p2 - (j - 1.0) * p3) / j;
            }
            pp = NT * (z * p1 - p2) / (z * z - 1);
            double z1 = z;
            z = z1 - p1 / pp;
            if (fabs(z - z1) < 1e-16) break;
        }
        x[i] = z, w[i] = 2 / ((1 - z * z) * pp * pp);
    }
    for (int i = 0; i < NT; ++i) {
        double st = sqrt(1 - x[i] * x[i]);
        for (int j = 0; j < NP; ++j) {
            double phi = 2 * pi * (j + 0.5) / NP, wt = w[i] * 2 * pi / NP;
            double d[3] = {st * sin(phi), x[i], st * cos(phi)};
            assert_int_equal(dynem_sh_eval_basis_d(B, d, basis), DYNEM_OK);
            for (int a = 0; a < N; ++a)
                for (int b = 0; b <= a; ++b) gram[a][b] += wt * basis[a] * basis[b];
        }
    }
    double worst = 0;
    for (int a = 0; a < N; ++a)
        for (int b = 0; b <= a; ++b) worst = fmax(worst, fabs(gram[a][b] - (a == b)));
    printf("16-band Gram matrix: max |G - I| = %.3g\n", worst);
    assert_true(worst < 1e-6);
    assert_true(worst < 1e-12); /* in fact exact to rounding */
}

static void test_bad_input(void** state)
{
    (void)state;
    float out[DYNEM_SH_MAX_COEFFS];
    float zero[3] = {0, 0, 0}, nan3[3] = {NAN, 0, 1}, ok[3] = {0, 1, 0};
    assert_int_equal(dynem_sh_eval_basis(3, zero, out), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_eval_basis(3, nan3, out), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_eval_basis(0, ok, out), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_eval_basis(17, ok, out), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_eval_basis(3, NULL, out), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_sh_eval_basis(16, ok, out), DYNEM_OK);
    for (int i = 0; i < 256; ++i) assert_true(isfinite(out[i]));
}

/* The header allows any non-zero finite length: 1e±200 (whose square overflows or
 * underflows a double) and the extremes of the double range normalise exactly like the
 * unit vector; Inf, NaN and zero are still refused. */
static void test_extreme_lengths(void** state)
{
    (void)state;
    const double unit[3][3] = {{1, 0, 0}, {0, -1, 0}, {0.6, 0, -0.8}};
    const double scales[] = {1e200, 1e-200, 1e308, 4.9e-324 /* smallest subnormal */, 1e-300};
    for (int d = 0; d < 3; ++d) {
        double ref[DYNEM_SH_MAX_COEFFS], got[DYNEM_SH_MAX_COEFFS];
        assert_int_equal(dynem_sh_eval_basis_d(16, unit[d], ref), DYNEM_OK);
        for (size_t s = 0; s < sizeof scales / sizeof scales[0]; ++s) {
            double dir[3] = {unit[d][0] * scales[s], unit[d][1] * scales[s], unit[d][2] * scales[s]};
            if (scales[s] < 1e-320 && d == 2) continue; /* 0.6 × subnormal is not 0.6:0.8 any more */
            assert_int_equal(dynem_sh_eval_basis_d(16, dir, got), DYNEM_OK);
            for (int k = 0; k < DYNEM_SH_MAX_COEFFS; ++k) assert_true(fabs(got[k] - ref[k]) < 1e-12);
        }
    }
    double out[DYNEM_SH_MAX_COEFFS];
    const double bad[3][3] = {{INFINITY, 0, 0}, {1e300, NAN, 0}, {0, 0, 0}};
    for (int k = 0; k < 3; ++k) assert_int_equal(dynem_sh_eval_basis_d(3, bad[k], out), DYNEM_ERROR_INVALID_ARGUMENT);
    float tiny[3] = {0, 1e-45f, 0}, big[3] = {3e38f, 3e38f, 0}; /* float extremes */
    float fo[9];
    assert_int_equal(dynem_sh_eval_basis(3, tiny, fo), DYNEM_OK);
    assert_true(fabsf(fo[2] - 0.48860251f) < 1e-6f); /* Y_1,0 at +Y = √(3/(4π)) */
    assert_int_equal(dynem_sh_eval_basis(3, big, fo), DYNEM_OK);
    assert_true(fabsf(fo[1] - 0.48860251f / sqrtf(2.0f)) < 1e-6f);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_matches_closed_forms),
        cmocka_unit_test(test_orthonormal_16_bands),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_extreme_lengths),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
