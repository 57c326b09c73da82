/*
 * dynem/sh.h — real spherical harmonics (SH): basis evaluation. Pure maths: no
 * context, no I/O, reentrant.
 *
 * Convention (docs/ARCHITECTURE.md): real orthonormal SH, coefficient index
 * l(l+1)+m, polar axis = world +Y, azimuth φ = atan2(x, z), no Condon–Shortley phase:
 *   Y_0,0 = 1/(2√π),  Y_1,-1 = c·x,  Y_1,0 = c·y,  Y_1,1 = c·z,  c = √(3/(4π)).
 * A "band count" B covers l = 0 … B-1 and has B² coefficients; 1 ≤ B ≤ DYNEM_SH_MAX_BANDS.
 */
#ifndef DYNEM_SH_H
#define DYNEM_SH_H

#include "dynem/dynem.h"

#ifdef __cplusplus
extern "C" {
#endif

#define DYNEM_SH_MAX_BANDS 16
#define DYNEM_SH_MAX_COEFFS (DYNEM_SH_MAX_BANDS * DYNEM_SH_MAX_BANDS)

/* Evaluates all B² basis functions at the direction dir (any non-zero finite length;
 * it is normalised). Stable recurrence on x, y, z: no trigonometry, no division by
 * sin θ, exact at the poles. out must hold bands*bands values. */
DYNEM_API dynem_status dynem_sh_eval_basis(int bands, const float dir[3], float* out);
DYNEM_API dynem_status dynem_sh_eval_basis_d(int bands, const double dir[3], double* out);

#ifdef __cplusplus
}
#endif

#endif
