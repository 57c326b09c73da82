/* sh_basis.c — real SH basis by a normalised associated-Legendre recurrence.
 *
 * Why this form: Y_lm = √2 · P̄_l^m(y) · Re/Im (z + i x)^m, where P̄ folds the
 * normalisation K_lm into the recurrence (no factorials, so no overflow at l = 15), and
 * (z + i x)^m = sin^m θ · e^{imφ} supplies the sin^m θ factor of P_l^m by complex
 * multiplication (no atan2, no division by sin θ at the poles). */
#include "dynem/sh.h"
#include "internal.h"

#include <math.h>
#include <pthread.h>

static dynem_status check_args(int bands, const void* dir, const void* out, const char* fn)
{
    if (bands < 1 || bands > DYNEM_SH_MAX_BANDS)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: bands %d outside [1, %d]", fn, bands,
                           DYNEM_SH_MAX_BANDS);
    if (!dir || !out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    return DYNEM_OK;
}

/* Recurrence constants for every (l, m) up to the maximum band count, computed once
 * (pthread_once: the table is shared by all threads, read-only after init). */
static struct {
    double pmm_step[DYNEM_SH_MAX_BANDS];                      /* √((2m+1)/(2m)) */
    double a[DYNEM_SH_MAX_BANDS][DYNEM_SH_MAX_BANDS];         /* a_lm, indexed [m][l] */
    double b[DYNEM_SH_MAX_BANDS][DYNEM_SH_MAX_BANDS];         /* b_lm, indexed [m][l] */
    double first[DYNEM_SH_MAX_BANDS];                         /* √(2m+3) */
} K;
static pthread_once_t K_once = PTHREAD_ONCE_INIT;

static void init_constants(void)
{
    for (int m = 0; m < DYNEM_SH_MAX_BANDS; ++m) {
        K.pmm_step[m] = m ? sqrt((2.0 * m + 1.0) / (2.0 * m)) : 1.0;
        K.first[m] = sqrt(2.0 * m + 3.0);
        for (int l = m + 2; l < DYNEM_SH_MAX_BANDS; ++l) {
            K.a[m][l] = sqrt((4.0 * l * l - 1.0) / ((double)l * l - (double)m * m));
            K.b[m][l] = sqrt(((l - 1.0) * (l - 1.0) - (double)m * m) / (4.0 * (l - 1.0) * (l - 1.0) - 1.0));
        }
    }
}

/* The recurrence, in double; dir must be unit length. */
void dynem__sh_eval_unit(int bands, double x, double y, double z, double* out)
{
    pthread_once(&K_once, init_constants);
    const double sqrt2 = 1.4142135623730951;
    double pmm = 0.28209479177387814; /* P̄_0^0 = 1/(2√π) */
    double cm = 1.0, sm = 0.0;        /* Re, Im of (z + i x)^m */
    for (int m = 0; m < bands; ++m) {
        if (m > 0) {
            pmm *= K.pmm_step[m];
            double c = cm * z - sm * x, s = cm * x + sm * z;
            cm = c, sm = s;
        }
        double scale_c = m ? sqrt2 * cm : 1.0, scale_s = sqrt2 * sm;
        double p_lm2 = pmm, p_lm1 = m + 1 < bands ? y * K.first[m] * pmm : 0.0; /* P̄_m^m, P̄_{m+1}^m */
        int centre = m * (m + 1);
        out[centre + m] = pmm * scale_c;
        if (m) out[centre - m] = pmm * scale_s;
        if (m + 1 < bands) {
            centre = (m + 1) * (m + 2);
            out[centre + m] = p_lm1 * scale_c;
            if (m) out[centre - m] = p_lm1 * scale_s;
        }
        for (int l = m + 2; l < bands; ++l) {
            double p = K.a[m][l] * (y * p_lm1 - K.b[m][l] * p_lm2);
            p_lm2 = p_lm1, p_lm1 = p;
            centre = l * (l + 1);
            out[centre + m] = p * scale_c;
            if (m) out[centre - m] = p * scale_s;
        }
    }
}

/* Scales by the largest component first, so any non-zero finite vector normalises:
 * squaring 1e±200 directly would overflow to Inf or underflow to 0. */
static dynem_status normalise(double* x, double* y, double* z, const char* fn)
{
    double big = fmax(fabs(*x), fmax(fabs(*y), fabs(*z)));
    if (!isfinite(*x) || !isfinite(*y) || !isfinite(*z) || big == 0.0)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: direction is zero or not finite", fn);
    double sx = *x / big, sy = *y / big, sz = *z / big;
    double len = sqrt(sx * sx + sy * sy + sz * sz); /* in [1, √3] */
    *x = sx / len, *y = sy / len, *z = sz / len;
    return DYNEM_OK;
}

/* The basis at direction (x, y, z), normalised first: the public entry points' shared work. */
static dynem_status basis_at(int bands, double x, double y, double z, double* out, const char* fn)
{
    dynem_status st = normalise(&x, &y, &z, fn);
    if (st) return st;
    dynem__sh_eval_unit(bands, x, y, z, out);
    return DYNEM_OK;
}

dynem_status dynem_sh_eval_basis_d(int bands, const double dir[3], double* out)
{
    const char* fn = "dynem_sh_eval_basis_d";
    dynem_status st = check_args(bands, dir, out, fn);
    return st ? st : basis_at(bands, dir[0], dir[1], dir[2], out, fn);
}

dynem_status dynem_sh_eval_basis(int bands, const float dir[3], float* out)
{
    const char* fn = "dynem_sh_eval_basis";
    dynem_status st = check_args(bands, dir, out, fn);
    if (st) return st;
    double tmp[DYNEM_SH_MAX_COEFFS];
    if ((st = basis_at(bands, dir[0], dir[1], dir[2], tmp, fn))) return st;
    for (int i = 0; i < bands * bands; ++i) out[i] = (float)tmp[i];
    return DYNEM_OK;
}
