/* sh_basis.c — real SH basis by a normalised associated-Legendre recurrence.
 *
 * Why this form: Y_lm = √2 · P̄_l^m(y) · Re/Im (z + i x)^m, where P̄ folds the
 * normalisation K_lm into the recurrence (no factorials, so no overflow at l = 15), and
 * (z + i x)^m = sin^m θ · e^{imφ} supplies the sin^m θ factor of P_l^m by complex
 * multiplication (no atan2, no division by sin θ at the poles). */
#include "dynem/sh.h"
#include "internal.h"

#include <math.h>

static dynem_status check_args(int bands, const void* dir, const void* out, const char* fn)
{
    if (bands < 1 || bands > DYNEM_SH_MAX_BANDS)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: bands %d outside [1, %d]", fn, bands,
                           DYNEM_SH_MAX_BANDS);
    if (!dir || !out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    return DYNEM_OK;
}

/* The recurrence, in double; dir must be unit length. */
static void eval_unit(int bands, double x, double y, double z, double* out)
{
    const double sqrt2 = 1.4142135623730951;
    double pmm = 0.28209479177387814; /* P̄_0^0 = 1/(2√π) */
    double cm = 1.0, sm = 0.0;        /* Re, Im of (z + i x)^m */
    for (int m = 0; m < bands; ++m) {
        if (m > 0) {
            pmm *= sqrt((2.0 * m + 1.0) / (2.0 * m));
            double c = cm * z - sm * x, s = cm * x + sm * z;
            cm = c, sm = s;
        }
        double scale_c = m ? sqrt2 * cm : 1.0, scale_s = sqrt2 * sm;
        double p_lm2 = 0.0, p_lm1 = pmm; /* P̄_{l-2}^m, P̄_{l-1}^m */
        for (int l = m; l < bands; ++l) {
            double p;
            if (l == m) {
                p = pmm;
            } else if (l == m + 1) {
                p = y * sqrt(2.0 * m + 3.0) * pmm;
            } else {
                double a = sqrt((4.0 * l * l - 1.0) / ((double)l * l - (double)m * m));
                double b = sqrt(((l - 1.0) * (l - 1.0) - (double)m * m) / (4.0 * (l - 1.0) * (l - 1.0) - 1.0));
                p = a * (y * p_lm1 - b * p_lm2);
            }
            if (l > m) p_lm2 = p_lm1, p_lm1 = p;
            int centre = l * (l + 1);
            out[centre + m] = p * scale_c;
            if (m) out[centre - m] = p * scale_s;
        }
    }
}

static dynem_status normalise(double* x, double* y, double* z, const char* fn)
{
    double len = sqrt(*x * *x + *y * *y + *z * *z);
    if (!isfinite(len) || len == 0.0)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: direction is zero or not finite", fn);
    *x /= len, *y /= len, *z /= len;
    return DYNEM_OK;
}

dynem_status dynem_sh_eval_basis_d(int bands, const double dir[3], double* out)
{
    dynem_status st = check_args(bands, dir, out, "dynem_sh_eval_basis_d");
    if (st) return st;
    double x = dir[0], y = dir[1], z = dir[2];
    if ((st = normalise(&x, &y, &z, "dynem_sh_eval_basis_d"))) return st;
    eval_unit(bands, x, y, z, out);
    return DYNEM_OK;
}

dynem_status dynem_sh_eval_basis(int bands, const float dir[3], float* out)
{
    dynem_status st = check_args(bands, dir, out, "dynem_sh_eval_basis");
    if (st) return st;
    double x = dir[0], y = dir[1], z = dir[2];
    if ((st = normalise(&x, &y, &z, "dynem_sh_eval_basis"))) return st;
    double tmp[DYNEM_SH_MAX_COEFFS];
    eval_unit(bands, x, y, z, tmp);
    for (int i = 0; i < bands * bands; ++i) out[i] = (float)tmp[i];
    return DYNEM_OK;
}
