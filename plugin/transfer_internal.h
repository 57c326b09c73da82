/* transfer_internal.h — the bake's sampler, shared with the bench's bare-Embree loop so
 * that both trace exactly the same rays; and the closed-form free transfer (transfer_free.c,
 * in every build) that the bake's complement estimator starts from. */
#ifndef DYNEM_TRANSFER_INTERNAL_H
#define DYNEM_TRANSFER_INTERNAL_H

#include <stdint.h>

/* Per-target scramble keys from (seed, target index). */
void dynem__bake_scramble(uint64_t seed, uint32_t index, uint32_t* s1, uint32_t* s2);
/* Directions first … first+count-1 (scrambled Sobol, cosine or uniform hemisphere around
 * n) and their weights f/pdf. */
void dynem__bake_directions(const double n[3], const double t[3], const double b[3], uint32_t s1, uint32_t s2, int uniform,
                            uint32_t first, uint32_t count, float (*dirs)[3], float* weight);

/* The projected clamped cosine around the unit normal n, in double (bands² values): the
 * transfer of an unoccluded vertex (dynem_bake_free_transfer without its checks). */
void dynem__bake_free_transfer_d(int bands, const double n[3], double* out);

#endif
