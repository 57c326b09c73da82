/* sh_internal.h — internals shared by the SH sources (not installed): the projector's
 * state, shared by sh_project.c (tables, full projection, reference), sh_fill.c (the
 * missing-texel fill map) and sh_update.c (the incremental update). */
#ifndef DYNEM_SH_INTERNAL_H
#define DYNEM_SH_INTERNAL_H

#include "dynem/sh.h"

#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

/* All bands² basis values at the unit direction (x, y, z), no argument checks. */
void dynem__sh_eval_unit(int bands, double x, double y, double z, double* out);

/* ---- the projector ------------------------------------------------------------------- */

#define UNREACHED 255

/* Per-texel state of a non-incremental projector (dynem_sh_projector.state): the status
 * in ST_MASK, the invalid flag above it. */
enum { ST_SKIPPED = 0, ST_SOURCE = 1, ST_FILLED = 2, ST_MASK = 3, ST_INVALID = 4 };

struct dynem_sh_projector {
    int W, H, B, nf, radius, incremental, resync_interval;
    double resync_drift;
    int half;         /* (W+1)/2: columns u and W−1−u are mirror images (φ ↔ 2π − φ) */
    int nc3, ns3;     /* B cos factors, B−1 sin factors, each rounded up to a multiple of 3 */
    float* tcos;      /* nc3 × half: cos(m φ_u) for u < half (padding factors are zero) */
    float* tsin;      /* ns3 × half: sin(m φ_u), m ≥ 1 */
    float* planes;    /* 3W: the current row de-interleaved (R, G, B) */
    float* pm;        /* 6 × half: mirror sums P = x_u + x_{W−1−u}, differences M */
    double* trig;     /* W × nf: f = 0: 1; 2m−1: cos mφ; 2m: sin mφ */
    double* roww;     /* H × B²: solid angle × basis at (θ_v, φ = 0), slots m ≥ 0 */
    double* solid;    /* H: texel solid angle of row v */
    double wmax;      /* max |roww × trig|, for the drift bound */
    /* fill scratch (W*H each), lazily allocated */
    uint8_t* dist;
    int32_t* label;   /* the fill source of each filled texel (absolute index), or NULL when
                         lab16 holds the labels */
    uint16_t* lab16;  /* incremental with 0 < radius ≤ 127: the labels as the source's offset
                         (du, dv: int8 each, du the shortest way round the seam) */
    int32_t* labrow;  /* 2W with lab16: two rows of absolute labels for the full fill */
    uint32_t *qa, *qb;
    uint64_t* queued; /* incremental: one bit per texel, in the fill repair's queue */
    uint8_t* state;   /* per texel: ST_* (not kept by incremental projectors: dist says what is
                         a source, the EM which texels are invalid) */
    uint8_t* row_ok;  /* H */
    uint8_t* rowflag; /* H: fill scratch */
    float* scratch;   /* 3W */
    /* incremental state (level 1): the EM is cut into segments of SEG_W texels of one row
     * (sh_update.c); each keeps its contribution, so update() re-evaluates the segments
     * whose texels' used colours may have changed instead of tracking every texel's */
    uint32_t* list;   /* W*H: update() scratch, the sources removed (the added ones are the
                         fill repair's first seeds, in qa) */
    int nseg;         /* segments per row: ceil(W / SEG_W) */
    float* ftrig;     /* nf3 × nseg·SEG_W: column factor f of column u (zero past W and nf) */
    float* seg_sum;   /* H·nseg × nf × 3: the segment's row sums Σ colour × factor, / SEG_W */
    uint16_t* seg_box; /* H·nseg × 4: rows and segments (v0, v1, s0, s1) holding the sources of
                          the segment's filled texels; v0 > v1 when it has none */
    uint8_t* seg_cnt; /* H·nseg × 3: sources, filled, invalid texels */
    uint8_t* seg_flag; /* H·nseg: SEG_DIRTY, SEG_RECOLOURED (sh_update.c) */
    int32_t* seg_prefix; /* (H+1)·(nseg+1): prefix counts of recoloured segments */
    uint64_t* seg_mask; /* H·nseg × SEG_WORDS: update() scratch, bit j = texel j of the segment
                           changed */
    uint64_t divm;    /* g / W = (g · divm) >> divk */
    int divk;
    int has_state;
    double acc[DYNEM_SH_MAX_COEFFS][3];
    double drift_bound;
    dynem_sh_stats stats;
    const float* weight;  /* W*H or NULL (= 1): factor of each filled texel's colour (set by
                             the coarse level on its inner projector: the covered fraction) */
    const float* fill_rgb; /* W*H*3 or NULL (= the EM's colour): the colour a filled texel
                             takes from its source (the coarse level's edge colour) */
    /* coarse level (sh_coarse.c; factor > 1): only W, H, B, incremental, has_state,
     * solid, divm/divk and the fields below are set; `coarse` projects the cells */
    int factor, shift;    /* factor = 1 << shift */
    int cw, ch;           /* cells: (W >> shift) × (H >> shift) */
    dynem_sh_projector* coarse;
    float* ccol;          /* cw*ch*3: each cell's own radiance (sh.h, "Coarse level") */
    uint8_t* cknown;      /* cw*ch: the cell has a source */
    uint8_t* cdirty;      /* cw*ch: flags (sh_coarse.c: pending, grew, listed, fill changed) */
    uint32_t* clist;      /* cw*ch: update() scratch, the cells handed to `coarse` */
    uint32_t* cq;         /* cw*ch: ring of the pending cells, oldest first */
    size_t cq_head, cq_len;
    uint32_t* ctog;       /* cw*ch: update() scratch, the cells whose coverage grew */
    int budget;           /* desc.update_budget: most pending cells rebuilt per update, 0 = all */
    float* cphi;          /* cw*ch: covered fraction (the inner projector's weight) */
    float* cfill;         /* cw*ch*3: the colour a cell gives the cells it fills (its edge
                             sources' mean: the inner projector's fill_rgb) */
    double* csolid;       /* ch: a cell's solid angle per cell row */
    uint8_t* fdist;       /* W*H with fill: fine distance to the nearest source, capped
                             (UNREACHED beyond the radius); 0 = a source */
    uint32_t* fq;         /* the fine BFS queue, fq_cap entries (grown on demand) */
    size_t fq_cap;
    double covered;       /* Σ cells' solid angle × covered fraction */
    int64_t n_src, n_part; /* cells with a source; other cells with some coverage */
    /* the unseen policy (sh_unseen.c): the skipped texels' light, added to the
     * coefficients as they are written, from per-row aggregates of the last projection */
    dynem_sh_unseen unseen; /* resolved: never DYNEM_SH_UNSEEN_DEFAULT */
    double* row_seen;     /* H × 3: Σ used colour over the row's covered (source or filled) texels */
    double* row_unseen;   /* H × nf: Σ column factor f over the row's skipped texels (f = 0: their count) */
    int32_t* row_near;    /* H: scratch, the nearest rows with a covered texel (LATITUDE) */
    double* row_colour;   /* H × 3: scratch, the policy's colour of each row's skipped texels */
    double* row_basis;    /* H × B²: each row's skipped texels' basis sums (sh_unseen.c) */
    uint8_t* row_changed; /* H: the row's skipped set changed since its row_basis */
    uint64_t* seg_skip;   /* incremental: H·nseg × SEG_WORDS, its skipped texels (bit j = texel j) */
    double* trig_prefix;  /* incremental: (W + 1) × nf, Σ over the columns before u of factor f */
    float* seg_unseen;    /* a coarse level's inner projector: H·nseg × nf, the segment's share
                             of row_unseen (its weights change alone; NULL otherwise) */
};

/* The policy DYNEM_SH_UNSEEN_DEFAULT resolves to (measured: docs/SH.md, bench
 * lighting.coverage_sweep). */
#define DYNEM__SH_UNSEEN_CHOICE DYNEM_SH_UNSEEN_LATITUDE

/* g / W by a multiply (exact for g < 2^28, see create) */
static inline uint32_t dynem__sh_row_of(const dynem_sh_projector* p, uint32_t g)
{
    return (uint32_t)(((uint64_t)g * p->divm) >> p->divk);
}

/* The fill source of texel g (meaningful where 0 < dist ≤ radius), and its store. */
static inline uint32_t dynem__sh_label(const dynem_sh_projector* p, uint32_t g)
{
    if (!p->lab16) return (uint32_t)p->label[g];
    uint32_t W = (uint32_t)p->W, v = dynem__sh_row_of(p, g), x = p->lab16[g];
    int u = (int)(g - v * W) + (int8_t)(x & 0xFF);
    u += u < 0 ? (int)W : u >= (int)W ? -(int)W : 0;
    return (uint32_t)((int)v + (int8_t)(x >> 8)) * W + (uint32_t)u;
}

static inline uint16_t dynem__sh_label_code(const dynem_sh_projector* p, uint32_t g, uint32_t L)
{
    int W = p->W, v = (int)dynem__sh_row_of(p, g), lv = (int)dynem__sh_row_of(p, L);
    int du = (int)(L - (uint32_t)lv * (uint32_t)W) - (int)(g - (uint32_t)v * (uint32_t)W);
    du += 2 * du > W ? -W : 2 * du <= -W ? W : 0; /* the shortest way round the seam */
    return (uint16_t)((uint8_t)(int8_t)du | (uint16_t)((uint8_t)(int8_t)(lv - v)) << 8);
}

static inline void dynem__sh_set_label(dynem_sh_projector* p, uint32_t g, uint32_t L)
{
    if (p->lab16) p->lab16[g] = dynem__sh_label_code(p, g, L);
    else p->label[g] = (int32_t)L;
}

/* Index of cos mφ (m > 0) or sin |m|φ (m < 0) among the column factors. */
static inline int trig_index(int m) { return m == 0 ? 0 : m > 0 ? 2 * m - 1 : -2 * m; }

/* acc[lm] += row v's weight of (l, |m|) × S[trig_index(m)]: a row's sums S[f][ch] (its
 * colours, or its changes, times column factor f) into the coefficients. */
static inline void dynem__sh_add_row_sums(const dynem_sh_projector* p, int v, double (*S)[3], double (*acc)[3])
{
    const double* w = p->roww + (size_t)v * p->B * p->B;
    for (int l = 0; l < p->B; ++l)
        for (int m = -l; m <= l; ++m) {
            int c = l * (l + 1);
            double wl = w[c + abs(m)];
            const double* s = S[trig_index(m)];
            acc[c + m][0] += wl * s[0], acc[c + m][1] += wl * s[1], acc[c + m][2] += wl * s[2];
        }
}

/* Segment width of the incremental state: 128 texels (64 measured the same speed with
 * twice the memory, docs/SH.md); a segment's float lane sums (16 terms each) stay finite
 * up to DYNEM_SH_MAX_RADIANCE. */
#define SEG_W 128
#define SEG_SHIFT 7
#define SEG_WORDS (SEG_W / 64)

/* sh_update.c: the full projection of an incremental level-1 projector (fill map, every
 * segment's contribution). */
dynem_status dynem__sh_project_incremental(dynem_sh_projector* p, const float* rgb, const uint8_t* known,
                                           float (*coeffs)[3]);

/* sh_fill.c: the exact nearest-source map of the whole EM from p->state (dist, label;
 * see there), and its scratch (allocated once; DYNEM_ERROR_OUT_OF_MEMORY otherwise). */
void dynem__sh_fill_full(dynem_sh_projector* p);
dynem_status dynem__sh_ensure_fill_scratch(dynem_sh_projector* p);

/* sh_project.c, for sh_update.c: the full projection (also the resync), the float
 * coefficients out of the double accumulators (DYNEM_ERROR_OVERFLOW beyond float), the
 * view's checks. */
dynem_status dynem__sh_project_full(dynem_sh_projector* p, const float* rgb, const uint8_t* known, float (*coeffs)[3]);
dynem_status dynem__sh_write_coeffs(dynem_sh_projector* p, const double (*acc)[3], float (*coeffs)[3], const char* fn);
dynem_status dynem__sh_check_view(const dynem_sh_projector* p, const dynem_em_view* em, const char* fn);

/* sh_unseen.c. unseen_add: the policy's light over the skipped texels added to acc (the
 * coefficients being written), from row_seen / row_unseen; no-op for ZERO or when nothing
 * is skipped. unseen_rows_full: the row aggregates of a non-incremental full projection
 * (row_seen already holds each row's used-colour sum), from p->state. unseen_segment:
 * segment s of row v was re-evaluated (with these source and filled counts): row v's
 * row_unseen follows (the update adds each row's
 * colour-sum change to row_seen: the rows follow their segments without reading the
 * clean ones). */
void dynem__sh_unseen_add(dynem_sh_projector* p, double (*acc)[3]);
void dynem__sh_unseen_rows_full(dynem_sh_projector* p);
void dynem__sh_unseen_segment(dynem_sh_projector* p, int v, int s, int sources, int filled);
/* The colour the policy gives the skipped texels of each row (out: H × 3; zero when
 * nothing is covered), from each row's covered colour sum seen[v] and skipped count
 * unseen_n[v] (row v has W texels of solid angle solid[v]); near: H ints of scratch. */
void dynem__sh_unseen_row_colours(dynem_sh_unseen policy, int W, int H, const double* solid,
                                  const double (*seen)[3], const double* unseen_n, size_t unseen_stride,
                                  int32_t* near, double (*out)[3]);
/* Reference projection (double, direct basis evaluation) with an explicit policy: every
 * skipped texel takes the policy's colour (computed from the texels in double). */
dynem_status dynem__sh_project_reference_policy(int width, int height, int bands, int fill_radius,
                                                dynem_sh_unseen unseen, const float* rgb, const uint8_t* known,
                                                double (*coeffs)[3], dynem_sh_stats* stats);

/* sh_coarse.c: the coarse level. coarse_factor: the factor a desc's level resolves to
 * (1 = exact); coarse_create: the projector for factor > 1 (d validated, B resolved);
 * project/update: the public calls' work once their arguments are checked. */
int dynem__sh_coarse_factor(int level, int incremental, int W, int H, int radius);
dynem_status dynem__sh_coarse_create(const dynem_sh_projector_desc* d, int B, int factor, dynem_sh_projector** out);
void dynem__sh_coarse_destroy(dynem_sh_projector* p);
dynem_status dynem__sh_coarse_project(dynem_sh_projector* p, const dynem_em_view* em, float (*coeffs)[3]);
dynem_status dynem__sh_coarse_update(dynem_sh_projector* p, const dynem_em_view* em, const uint32_t* changed,
                                     size_t n, float (*coeffs)[3]);
void dynem__sh_coarse_stats(const dynem_sh_projector* p, dynem_sh_stats* out);

#endif
