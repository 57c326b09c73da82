/*
 * dynem/translate.h — EM translation (paper §6.2): an RGB-D environment map seen from a
 * new origin, and the measures that compare two EMs (paper §8, Fig. 9).
 *
 * Use:
 *   1. dynem_translate_desc d = {.struct_size = sizeof d};          (zero = reprojection)
 *   2. dynem_em_buffers out = {W, H, colour, depth, known};        (caller-owned arrays)
 *      dynem_em_translate(&d, &em, new_origin, &out, &stats);
 *   3. dynem_em_compare(&out_view, &truth_view, &metrics) for data loss and correlation.
 *
 * CONTRACT
 * - Input: a dynem_em_view (dynem/dynem.h) with colour, depth and known (depth = range from
 *   em->origin in metres, > 0 where known; row 0 = up = +Y, column 0 at +Z as
 *   dynem/acquire.h defines the EM's directions). Output: caller-owned arrays of the same
 *   size, fully written (unknown texels: colour 0, depth 0, known 0), origin set; the
 *   output may not alias the input (DYNEM_ERROR_INVALID_ARGUMENT if it does).
 * - DYNEM_TRANSLATE_REPROJECT: each known texel's world point (origin + depth × its
 *   direction) is seen from new_origin; it lands on the texel of its new direction with
 *   its new range; where several land on one texel the nearest wins; the gaps that the
 *   translation opens between neighbouring texels of one surface are closed as the
 *   acquisition closes them: the EM's texel centres are drawn as triangles between
 *   neighbours on one surface (ranges within 11.4·δ·r + 1 cm, δ the texel spacing), never
 *   across a depth edge, whose uncovered background stays unknown (plugin/translate.c,
 *   docs/TRANSLATE.md). Any thread count gives bit-identical output.
 * - DYNEM_TRANSLATE_GARDNER: Gardner et al. 2017's warping operator, the baseline the
 *   paper compares with: the EM's depth is ignored and every surface is taken to lie at
 *   the same distance (desc.gardner_radius); see docs/TRANSLATE.md.
 * - A zero translation returns the input unchanged (bit-exact), for both operators.
 * - desc NULL = all defaults. The call allocates about 12 bytes per texel of scratch for the
 *   reprojection and frees it before returning.
 * - Bad input (NULL, sizes, output arrays overlapping the input or each other, non-finite
 *   or |component| > 1e6 origins, a negative, zero, NaN or infinite depth of a known
 *   texel, an unknown operator, threads outside 0..64, gardner_radius < 0):
 *   DYNEM_ERROR_INVALID_ARGUMENT with a message, the output untouched.
 * - LIMITS: width, height ≥ 2 and at most DYNEM_EM_MAX_TEXELS texels (dynem.h); origins
 *   ≤ DYNEM_MAX_ORIGIN; above: DYNEM_ERROR_INVALID_ARGUMENT before the scratch is allocated.
 */
#ifndef DYNEM_TRANSLATE_H
#define DYNEM_TRANSLATE_H

#include "dynem/dynem.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum dynem_translate_operator {
    DYNEM_TRANSLATE_REPROJECT = 0, /* depth reprojection (the paper's method) */
    DYNEM_TRANSLATE_GARDNER = 1    /* Gardner et al. 2017: no depth, one assumed distance */
} dynem_translate_operator;

typedef struct dynem_translate_desc {
    uint32_t struct_size;          /* 0 or sizeof(dynem_translate_desc) */
    dynem_translate_operator op;   /* 0 = DYNEM_TRANSLATE_REPROJECT */
    float gardner_radius;          /* GARDNER: the distance every surface is assumed at, m;
                                      0 = 1 m (see docs/TRANSLATE.md) */
    int threads;                   /* 0 or 1 = the calling thread only; > 1 = up to that many
                                      threads (at most 64) */
} dynem_translate_desc;

/* A caller-owned EM to write: width × height as the input, colour W·H·3, depth W·H,
 * known W·H; origin is written. */
typedef struct dynem_em_buffers {
    int width, height;
    float* colour;
    float* depth;
    uint8_t* known;
    float origin[3];
    uint32_t known_count;          /* written: known texels of the result */
} dynem_em_buffers;

typedef struct dynem_translate_stats {
    uint32_t struct_size;          /* 0 or sizeof(dynem_translate_stats) */
    uint32_t moved;                /* known input texels that landed on a texel */
    uint32_t occluded;             /* of those, hidden by a nearer one on the same texel */
    uint32_t gap_filled;           /* output texels known only through the gap rule */
    double covered_in_sr, covered_out_sr; /* known solid angle before and after */
} dynem_translate_stats;

/* Translates em to new_origin (world coordinates) into out. stats may be NULL. */
DYNEM_API dynem_status dynem_em_translate(const dynem_translate_desc* desc, const dynem_em_view* em,
                                          const float new_origin[3], dynem_em_buffers* out,
                                          dynem_translate_stats* stats);

/* Comparison of an EM with a ground truth of the same size (paper §8, Fig. 9). */
typedef struct dynem_em_metrics {
    uint32_t struct_size;          /* 0 or sizeof(dynem_em_metrics) */
    double data_loss;              /* 1 − (solid angle known in em) / (solid angle known in
                                      truth), over the texels known in truth; ≥ 0 */
    double correlation;            /* solid-angle-weighted Pearson correlation of colour over
                                      the texels known in both, per channel, averaged
                                      (Gutiérrez et al. 2018's weighting for equirectangular
                                      images); NaN when fewer than two such texels */
    double correlation_rgb[3];
    double overlap_sr;             /* solid angle known in both */
} dynem_em_metrics;

DYNEM_API dynem_status dynem_em_compare(const dynem_em_view* em, const dynem_em_view* truth,
                                        dynem_em_metrics* out);

#ifdef __cplusplus
}
#endif

#endif
