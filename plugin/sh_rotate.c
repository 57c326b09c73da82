/* sh_rotate.c — rotation of real SH coefficient vectors for any band count by the
 * Ivanic–Ruedenberg recurrence (J. Phys. Chem. 1996, with the 1998 erratum): band l's
 * rotation matrix from band 1's and band l−1's.
 *
 * Why band 1 = rot itself: our band-1 functions are c·(x, y, z) in world axes (m = −1, 0,
 * 1), so rotating the environment by rot maps their coefficients by rot. In the SH frame
 * (X, Y, Z) = (z, x, y) these are (Y, Z, X), the order the recurrence is written in. */
#include "dynem/sh.h"
#include "internal.h"

#include <math.h>
#include <stdlib.h>

typedef struct blocks {
    double* b[DYNEM_SH_MAX_BANDS];
} blocks;

static double elem(const blocks* r, int l, int m, int n) { return r->b[l][(m + l) * (2 * l + 1) + (n + l)]; }

static double P(const blocks* r, int i, int a, int b, int l)
{
    if (b == l) return elem(r, 1, i, 1) * elem(r, l - 1, a, l - 1) - elem(r, 1, i, -1) * elem(r, l - 1, a, -l + 1);
    if (b == -l) return elem(r, 1, i, 1) * elem(r, l - 1, a, -l + 1) + elem(r, 1, i, -1) * elem(r, l - 1, a, l - 1);
    return elem(r, 1, i, 0) * elem(r, l - 1, a, b);
}

static double U(const blocks* r, int m, int n, int l) { return P(r, 0, m, n, l); }

static double V(const blocks* r, int m, int n, int l)
{
    if (m == 0) return P(r, 1, 1, n, l) + P(r, -1, -1, n, l);
    if (m > 0) {
        double d = m == 1;
        return P(r, 1, m - 1, n, l) * sqrt(1.0 + d) - P(r, -1, -m + 1, n, l) * (1.0 - d);
    }
    double d = m == -1;
    return P(r, 1, m + 1, n, l) * (1.0 - d) + P(r, -1, -m - 1, n, l) * sqrt(1.0 + d);
}

static double Wf(const blocks* r, int m, int n, int l)
{
    if (m > 0) return P(r, 1, m + 1, n, l) + P(r, -1, -m - 1, n, l);
    return P(r, 1, m - 1, n, l) - P(r, -1, -m + 1, n, l); /* m < 0 (m = 0 has w = 0) */
}

static void band(blocks* r, int l)
{
    for (int m = -l; m <= l; ++m)
        for (int n = -l; n <= l; ++n) {
            double d = m == 0, am = abs(m);
            double denom = abs(n) == l ? 2.0 * l * (2.0 * l - 1.0) : (double)(l + n) * (l - n);
            double u = sqrt((double)(l + m) * (l - m) / denom);
            double v = 0.5 * sqrt((1.0 + d) * (l + am - 1.0) * (l + am) / denom) * (1.0 - 2.0 * d);
            double w = -0.5 * sqrt((l - am - 1.0) * (l - am) / denom) * (1.0 - d);
            double x = 0.0;
            if (u != 0.0) x += u * U(r, m, n, l);
            if (v != 0.0) x += v * V(r, m, n, l);
            if (w != 0.0) x += w * Wf(r, m, n, l);
            r->b[l][(m + l) * (2 * l + 1) + (n + l)] = x;
        }
}

static size_t block_offset(int l) { return (size_t)l * (2 * l - 1) * (2 * l + 1) / 3; } /* Σ_{k<l} (2k+1)² */

double dynem__rotation_error(const float* m, int stride, double* det)
{
    double worst = 0.0;
    for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) {
            double dot = 0.0;
            for (int k = 0; k < 3; ++k) dot += (double)m[a * stride + k] * m[b * stride + k];
            worst = fmax(worst, fabs(dot - (a == b)));
        }
    const float* c0 = m;
    const float* c1 = m + stride;
    const float* c2 = m + 2 * stride;
    *det = c0[0] * ((double)c1[1] * c2[2] - (double)c1[2] * c2[1]) -
           c1[0] * ((double)c0[1] * c2[2] - (double)c0[2] * c2[1]) +
           c2[0] * ((double)c0[1] * c1[2] - (double)c0[2] * c1[1]);
    return worst;
}

static dynem_status check_rotation(const float rot[9], const char* fn)
{
    for (int i = 0; i < 9; ++i)
        if (!isfinite(rot[i])) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: rotation is not finite", fn);
    double det;
    double worst = dynem__rotation_error(rot, 3, &det);
    if (worst > 1e-4 || fabs(det - 1.0) > 1e-4)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT,
                           "%s: not a rotation (|RᵀR − I| = %.3g, det = %.6g; need ≤ 1e-4 and +1)", fn, worst, det);
    return DYNEM_OK;
}

dynem_status dynem_sh_rotation_blocks(int bands, const float rot[9], double* out)
{
    const char* fn = "dynem_sh_rotation_blocks";
    if (bands < 1 || bands > DYNEM_SH_MAX_BANDS)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: bands %d outside [1, %d]", fn, bands,
                           DYNEM_SH_MAX_BANDS);
    if (!rot || !out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    dynem_status st = check_rotation(rot, fn);
    if (st) return st;
    blocks r;
    for (int l = 0; l < bands; ++l) r.b[l] = out + block_offset(l);
    r.b[0][0] = 1.0;
    if (bands > 1)
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) r.b[1][i * 3 + j] = rot[j * 3 + i]; /* column-major → row i, col j */
    for (int l = 2; l < bands; ++l) band(&r, l);
    return DYNEM_OK;
}

dynem_status dynem_sh_rotate(int bands, const float rot[9], const float (*in)[3], float (*out)[3])
{
    const char* fn = "dynem_sh_rotate";
    if (!in || !out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    for (int i = 0; bands >= 1 && bands <= DYNEM_SH_MAX_BANDS && i < bands * bands; ++i)
        if (!isfinite(in[i][0]) || !isfinite(in[i][1]) || !isfinite(in[i][2]))
            return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: coefficient %d is not finite", fn, i);
    double* m = malloc(block_offset(DYNEM_SH_MAX_BANDS) * sizeof *m);
    if (!m) return dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    dynem_status st = dynem_sh_rotation_blocks(bands, rot, m);
    if (st) {
        free(m);
        return st;
    }
    double tmp[DYNEM_SH_MAX_COEFFS][3];
    for (int l = 0; l < bands; ++l) {
        const double* b = m + block_offset(l);
        int n = 2 * l + 1, c0 = l * l;
        for (int i = 0; i < n; ++i)
            for (int ch = 0; ch < 3; ++ch) {
                double s = 0.0;
                for (int j = 0; j < n; ++j) s += b[i * n + j] * in[c0 + j][ch];
                tmp[c0 + i][ch] = s;
            }
    }
    for (int i = 0; i < bands * bands; ++i)
        for (int ch = 0; ch < 3; ++ch) out[i][ch] = (float)tmp[i][ch];
    free(m);
    return DYNEM_OK;
}
