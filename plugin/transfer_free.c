/* transfer_free.c — the closed-form transfer of an unoccluded vertex (the projected
 * clamped cosine, dynem_bake_free_transfer). Pure SH maths, no rays: it is part of every
 * build, also a runtime one without the baker (-DDYNEM_WITH_BAKE=OFF), and the bake's
 * complement estimator starts from it (transfer.c). */
#include "dynem/bake.h"
#include "dynem/sh.h"
#include "internal.h"
#include "transfer_internal.h"

#include <math.h>

/* I_l = ∫_0^1 x P_l(x) dx */
static double clamped_cosine_moment(int l)
{
    if (l == 0) return 0.5;
    if (l == 1) return 1.0 / 3.0;
    if (l % 2) return 0.0;
    double f = 1.0; /* l! / (2^l ((l/2)!)^2) */
    for (int k = 1; k <= l; ++k) f *= k / 2.0;
    for (int k = 1; k <= l / 2; ++k) f /= (double)k * k;
    double sign = ((l / 2 - 1) % 2) ? -1.0 : 1.0;
    return sign * f / ((l - 1.0) * (l + 2.0));
}

void dynem__bake_free_transfer_d(int bands, const double n[3], double* out)
{
    double y[DYNEM_SH_MAX_COEFFS];
    dynem_sh_eval_basis_d(bands, n, y);
    for (int l = 0; l < bands; ++l) {
        double k = 2.0 * clamped_cosine_moment(l);
        for (int m = -l; m <= l; ++m) out[l * (l + 1) + m] = k * y[l * (l + 1) + m];
    }
}

dynem_status dynem_bake_free_transfer(int bands, const float n[3], float* out)
{
    if (bands < 1 || bands > DYNEM_BAKE_MAX_BANDS || !n || !out)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_bake_free_transfer: bands %d outside [1, %d] or NULL",
                           bands, DYNEM_BAKE_MAX_BANDS);
    double d[3] = {n[0], n[1], n[2]}, len = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    if (!isfinite(len) || len == 0)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_bake_free_transfer: normal is zero or not finite");
    double t[DYNEM_SH_MAX_COEFFS];
    for (int k = 0; k < 3; ++k) d[k] /= len;
    dynem__bake_free_transfer_d(bands, d, t);
    for (int i = 0; i < bands * bands; ++i) out[i] = (float)t[i];
    return DYNEM_OK;
}
