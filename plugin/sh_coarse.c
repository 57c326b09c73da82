/* sh_coarse.c — the coarse level of the SH projection (desc.level = 2^k > 1).
 *
 * Why: 5 bands resolve about 36° on the sphere; a 2000×1000 EM has 0.18° texels. The
 * exact path's cost in the live pipeline is the 50-px nearest-source fill of hundreds of
 * thousands of missing texels, whose sources (and so colours) one frame can move or
 * recolour. Here the fill is split in two:
 *  - WHERE the fill reaches (which fine texels are within the radius of a source) is kept
 *    exact, at full resolution, as a capped distance map (one byte per texel, no labels).
 *    It only changes where new sources push the covered region out, so its update is a
 *    BFS over the texels whose distance drops (a removed source, rare, recomputes it).
 *    The lighting is very sensitive to this: moving the coverage boundary by one or two
 *    texels changes a small EM's irradiance by a percent (docs/SH.md).
 *  - WHICH colour a filled texel takes is taken at the coarse level: cells of 2^k × 2^k
 *    texels; a cell with sources fills with the mean of its edge sources (the exact fill
 *    copies edge texels into the holes), a cell without takes the fill colour of the
 *    nearest cell with sources (the inner projector's exact fill on the cell grid, with a
 *    separate fill colour, radius large enough to reach every cell with a covered
 *    texel), weighted by its covered fraction (the inner projector's per-texel weight).
 * The cells form an ordinary lat-long EM (a cell's solid angle is the sum of its texels',
 * exactly: the rows' cos θ bounds telescope), projected by an exact inner projector
 * (level 1). update() rebuilds the cells of the changed texels and of the texels whose
 * coverage changed from the fine EM, and hands the cells whose value changed to the inner
 * projector's update (whose fill repair is 4^k times smaller than the exact path's). */
#include "dynem/sh.h"
#include "internal.h"
#include "sh_internal.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define PI_D 3.14159265358979323846

/* The largest factor used (levels above it resolve to it): a cell's source flags fit
 * the stack, and 16 × 16 texels (2.9° at 2000×1000) is far below what 16 bands resolve. */
#define DYNEM_SH_MAX_LEVEL_FACTOR 16

int dynem__sh_coarse_factor(int level, int incremental, int W, int H, int radius)
{
    (void)incremental; /* both kinds resolve level 0 alike (exact) */
    if (level == 0) level = DYNEM_SH_LEVEL_DEFAULT;
    if (level > DYNEM_SH_MAX_LEVEL_FACTOR) level = DYNEM_SH_MAX_LEVEL_FACTOR;
    int f = 1;
    /* with a fill, a cell with a source must be covered whole: 2(f − 1) ≤ radius */
    while (2 * f <= level && W % (2 * f) == 0 && H % (2 * f) == 0 && (radius < 0 || 2 * (2 * f - 1) <= radius)) f *= 2;
    return f;
}

/* Fine row v's texel solid angle (sh_project.c's formula). */
static double fine_row_solid_angle(int W, int H, int v)
{
    double tc = PI_D * (v + 0.5) / H;
    return (2.0 * PI_D / W) * 2.0 * sin(tc) * sin(PI_D / (2.0 * H));
}

static inline __attribute__((always_inline)) int fine_source(const float* rgb, const uint8_t* known, size_t g)
{
    const float* c = rgb + 3 * g;
    return (!known || known[g]) && c[0] >= 0.0f && c[0] <= FLT_MAX && c[1] >= 0.0f && c[1] <= FLT_MAX &&
           c[2] >= 0.0f && c[2] <= FLT_MAX;
}

dynem_status dynem__sh_coarse_create(const dynem_sh_projector_desc* d, int B, int factor, dynem_sh_projector** out)
{
    const char* fn = "dynem_sh_projector_create";
    dynem_sh_projector* p = calloc(1, sizeof *p);
    if (!p) return dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    p->W = d->width, p->H = d->height, p->B = B, p->incremental = d->incremental != 0, p->unseen = d->unseen;
    p->radius = d->fill_radius == 0 ? 50 : d->fill_radius;
    p->factor = factor;
    while ((1 << p->shift) < factor) p->shift++;
    p->cw = p->W >> p->shift, p->ch = p->H >> p->shift;
    /* the inner fill must reach every cell holding a covered texel: a texel within R of a
     * source lies within (R + 2(f − 1)) / f cells of the source's cell */
    int cr = p->radius < 0 ? -1 : (p->radius + 2 * factor - 2) / factor;
    dynem_sh_projector_desc cd = {.struct_size = sizeof cd, .width = p->cw, .height = p->ch, .bands = B,
                                  .fill_radius = cr, .incremental = d->incremental,
                                  .resync_interval = d->resync_interval, .resync_drift = d->resync_drift, .level = 1,
                                  .unseen = d->unseen};
    size_t nc = (size_t)p->cw * p->ch;
    p->solid = malloc((size_t)p->H * sizeof *p->solid);
    p->csolid = malloc((size_t)p->ch * sizeof *p->csolid);
    p->ccol = calloc(3 * nc, sizeof *p->ccol);
    p->cphi = calloc(nc, sizeof *p->cphi);
    p->cfill = calloc(3 * nc, sizeof *p->cfill);
    p->cknown = calloc(nc, 1);
    p->cdirty = calloc(nc, 1);
    p->clist = malloc(nc * sizeof *p->clist);
    p->cq = malloc(nc * sizeof *p->cq);
    p->ctog = malloc(nc * sizeof *p->ctog);
    p->budget = d->update_budget;
    if (p->radius >= 0) p->fdist = malloc((size_t)p->W * p->H);
    dynem_status st = DYNEM_ERROR_OUT_OF_MEMORY;
    int bad = !p->solid || !p->csolid || !p->ccol || !p->cphi || !p->cfill || !p->cknown || !p->cdirty || !p->clist ||
              !p->cq || !p->ctog || (p->radius >= 0 && !p->fdist);
    if (bad || (st = dynem_sh_projector_create(&cd, &p->coarse)) != DYNEM_OK) {
        dynem_sh_projector_destroy(p);
        return st == DYNEM_ERROR_OUT_OF_MEMORY
                   ? dynem__fail(NULL, st, "%s: out of memory for a %dx%d EM (coarse level %d)", fn, d->width,
                                 d->height, factor)
                   : st;
    }
    p->coarse->weight = p->cphi;
    if (p->coarse->seg_skip) { /* its weights can change alone: per-segment unseen sums */
        p->coarse->seg_unseen = calloc((size_t)p->ch * p->coarse->nseg * p->coarse->nf, sizeof(float));
        if (!p->coarse->seg_unseen) {
            dynem_sh_projector_destroy(p);
            return dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory for a %dx%d EM (coarse level %d)",
                               fn, d->width, d->height, factor);
        }
    }
    if (p->fdist) p->coarse->fill_rgb = p->cfill;
    for (int v = 0; v < p->H; ++v) p->solid[v] = fine_row_solid_angle(p->W, p->H, v);
    for (int cv = 0; cv < p->ch; ++cv) {
        double s = 0.0;
        for (int j = 0; j < factor; ++j) s += p->solid[(cv << p->shift) + j];
        p->csolid[cv] = s * factor;
    }
    int L = 0; /* g / W by a multiply, as in sh_project.c's create */
    while ((1u << L) < (unsigned)p->W) L++;
    p->divk = 29 + L, p->divm = ((uint64_t)1 << p->divk) / (uint64_t)p->W + 1;
    *out = p;
    return DYNEM_OK;
}

void dynem__sh_coarse_destroy(dynem_sh_projector* p)
{
    dynem_sh_projector_destroy(p->coarse);
    free(p->solid), free(p->csolid), free(p->ccol), free(p->cphi), free(p->cfill), free(p->cknown), free(p->cdirty);
    free(p->clist), free(p->cq), free(p->ctog), free(p->fdist), free(p->fq);
    free(p);
}

/* ---- the fine coverage map ------------------------------------------------------------ */

/* d + 1 capped at the radius (beyond it: UNREACHED) */
static inline uint8_t step_dist(uint8_t d, int R)
{
    return d == UNREACHED || d >= R ? UNREACHED : (uint8_t)(d + 1);
}

/* The whole map, separably: the L1 distance |Δv| + min(|Δu|, W − |Δu|) is a row
 * distance (circular: two laps each way) then a forward and a backward column sweep. */
static void fine_dist_full(dynem_sh_projector* p, const float* rgb, const uint8_t* known)
{
    int W = p->W, H = p->H, R = p->radius;
    for (int v = 0; v < H; ++v) {
        uint8_t* d = p->fdist + (size_t)v * W;
        int any = 0;
        for (int u = 0; u < W; ++u) {
            int s = fine_source(rgb, known, (size_t)v * W + u);
            d[u] = s ? 0 : UNREACHED;
            any |= s;
        }
        if (!any) continue;
        /* two laps each way; the second stops where the carry no longer improves */
        uint8_t c = UNREACHED;
        for (int lap = 0; lap < 2; ++lap)
            for (int u = 0; u < W; ++u) {
                if (lap && c >= d[u]) break;
                if (c < d[u]) d[u] = c;
                c = step_dist(d[u], R);
            }
        c = UNREACHED;
        for (int lap = 0; lap < 2; ++lap)
            for (int u = W - 1; u >= 0; --u) {
                if (lap && c >= d[u]) break;
                if (c < d[u]) d[u] = c;
                c = step_dist(d[u], R);
            }
    }
    for (int v = 1; v < H; ++v) {
        const uint8_t* a = p->fdist + (size_t)(v - 1) * W;
        uint8_t* d = p->fdist + (size_t)v * W;
        for (int u = 0; u < W; ++u) {
            uint8_t c = step_dist(a[u], R);
            if (c < d[u]) d[u] = c;
        }
    }
    for (int v = H - 2; v >= 0; --v) {
        const uint8_t* a = p->fdist + (size_t)(v + 1) * W;
        uint8_t* d = p->fdist + (size_t)v * W;
        for (int u = 0; u < W; ++u) {
            uint8_t c = step_dist(a[u], R);
            if (c < d[u]) d[u] = c;
        }
    }
}

static int fq_push(dynem_sh_projector* p, size_t* n, uint32_t g)
{
    if (*n == p->fq_cap) {
        size_t cap = p->fq_cap ? 2 * p->fq_cap : 4096;
        uint32_t* q = realloc(p->fq, cap * sizeof *q);
        if (!q) return 0;
        p->fq = q, p->fq_cap = cap;
    }
    p->fq[(*n)++] = g;
    return 1;
}

static inline uint32_t cell_of(const dynem_sh_projector* p, uint32_t g)
{
    uint32_t v = (uint32_t)(((uint64_t)g * p->divm) >> p->divk), u = g - v * (uint32_t)p->W;
    return (v >> p->shift) * (uint32_t)p->cw + (u >> p->shift);
}

/* ---- cells ------------------------------------------------------------------------------ */

typedef struct cell_value {
    float colour[3]; /* the cell's own radiance (its texels' mean: sources, and the filled
                        ones at the edge colour) */
    float fill[3];   /* the colour it gives the cells it fills */
    float phi;       /* covered fraction */
    uint8_t known;   /* has a source */
} cell_value;

/* Source-status changes a reduce_cell pass finds (detect mode): new sources get distance
 * 0 and join the BFS queue, and the cells beside a changed texel on a cell border are
 * queued (their edge sources may change); a source that went away sets `removed`. */
typedef struct detect {
    size_t nq;
    int removed, oom;
} detect;

static void pending_push(dynem_sh_projector* p, uint32_t c);

/* cdirty flags: in the pending ring; coverage grew in this update; in clist. (A cell whose
 * fill colour changed is listed like any changed cell: the inner projector takes a listed
 * source to have new colours, its fill colour included.) */
enum { CELL_PENDING = 1, CELL_GREW = 2, CELL_LISTED = 4 };

/* Whether source g (row v, column u) has a 4-neighbour that is not a source: the exact
 * fill copies such edge texels into the holes, so they give a cell's fill colour. Read
 * from the coverage map (0 = a source): a neighbour in a cell not rebuilt yet in this
 * update may be stale, but its cell's rebuild finds the change and queues this cell
 * again (source_changed), so the update ends consistent. */
static inline int edge_source(const dynem_sh_projector* p, size_t g, size_t u, size_t v)
{
    size_t W = (size_t)p->W;
    const uint8_t* d = p->fdist;
    return (v > 0 && d[g - W]) || (v + 1 < (size_t)p->H && d[g + W]) || d[u > 0 ? g - 1 : g + W - 1] ||
           d[u + 1 < W ? g + 1 : g - u];
}

/* Texel g changed between source and not: its distance, and the cells beside it. */
static void source_changed(dynem_sh_projector* p, size_t g, size_t u, size_t v, int src, detect* det)
{
    if (!src) {
        det->removed = 1;
        return;
    }
    p->fdist[g] = 0;
    det->oom |= !fq_push(p, &det->nq, (uint32_t)g);
    size_t W = (size_t)p->W, m = (size_t)p->factor - 1;
    if (v > 0 && (v & m) == 0) pending_push(p, cell_of(p, (uint32_t)(g - W)));
    if (v + 1 < (size_t)p->H && (v & m) == m) pending_push(p, cell_of(p, (uint32_t)(g + W)));
    if ((u & m) == 0) pending_push(p, cell_of(p, (uint32_t)(u > 0 ? g - 1 : g + W - 1)));
    if ((u & m) == m) pending_push(p, cell_of(p, (uint32_t)(u + 1 < W ? g + 1 : g - u)));
}

/* Cell c from the fine EM and the coverage map (sh.h, "Coarse level"). With a fill: the
 * fill colour is the solid-angle-weighted mean of the cell's edge sources (of all its
 * sources when none is an edge), and the cell's own colour the mean over its texels of
 * the sources' colours and, for its non-source texels, the fill colour. Without: the
 * sources' w·c over the whole cell (uncovered texels count zero). Row by row in a fixed
 * order, so a rebuilt cell is bit-identical to a full rebuild. det (may be NULL): also
 * brings the map's sources up to date with the EM's. */
static cell_value reduce_cell(dynem_sh_projector* p, const float* rgb, const uint8_t* known, uint32_t c, detect* det)
{
    int f = p->factor, cu = (int)(c % (uint32_t)p->cw), cv = (int)(c / (uint32_t)p->cw);
    size_t W = (size_t)p->W;
    double s[3] = {0, 0, 0}, e[3] = {0, 0, 0}, wsrc = 0.0, wedge = 0.0, wcov = 0.0;
    uint8_t is_src[DYNEM_SH_MAX_LEVEL_FACTOR * DYNEM_SH_MAX_LEVEL_FACTOR];
    /* the sources first, so that the edge tests below see the cell's new ones */
    for (int j = 0; j < f; ++j) {
        size_t v = (size_t)(cv << p->shift) + (size_t)j, u0 = (size_t)cu << p->shift, g0 = v * W + u0;
        for (int i = 0; i < f; ++i) {
            int src = fine_source(rgb, known, g0 + i);
            is_src[j * f + i] = (uint8_t)src;
            if (det && p->fdist && src != (p->fdist[g0 + i] == 0)) source_changed(p, g0 + i, u0 + i, v, src, det);
        }
    }
    for (int j = 0; j < f; ++j) {
        size_t v = (size_t)(cv << p->shift) + (size_t)j, u0 = (size_t)cu << p->shift, g0 = v * W + u0;
        double rs[3] = {0, 0, 0}, re[3] = {0, 0, 0};
        int nsrc = 0, nedge = 0, ncov = 0;
        for (int i = 0; i < f; ++i) {
            size_t g = g0 + i;
            if (!is_src[j * f + i]) {
                ncov += p->fdist && p->fdist[g] != UNREACHED;
                continue;
            }
            const float* x = rgb + 3 * g;
            rs[0] += x[0], rs[1] += x[1], rs[2] += x[2], nsrc++;
            if (p->fdist && edge_source(p, g, u0 + i, v)) re[0] += x[0], re[1] += x[1], re[2] += x[2], nedge++;
        }
        double w = p->solid[v];
        for (int k = 0; k < 3; ++k) s[k] += w * rs[k], e[k] += w * re[k];
        wsrc += w * nsrc, wedge += w * nedge, wcov += w * ncov;
    }
    cell_value r = {{0, 0, 0}, {0, 0, 0}, 0.0f, wsrc > 0.0};
    double omega = p->csolid[cv];
    if (!r.known) {
        r.phi = (float)(wcov / omega);
    } else if (!p->fdist) {
        for (int k = 0; k < 3; ++k) r.colour[k] = (float)(s[k] / omega);
        r.phi = (float)(wsrc / omega);
    } else {
        /* every texel of a cell with a source is covered (2(f − 1) ≤ radius) */
        for (int k = 0; k < 3; ++k) {
            double fill = wedge > 0.0 ? e[k] / wedge : s[k] / wsrc;
            r.fill[k] = (float)fill;
            r.colour[k] = (float)((s[k] + (omega - wsrc) * fill) / omega);
        }
        r.phi = 1.0f;
    }
    return r;
}

/* Stores cell c's value; returns whether it changed. Keeps the counts and covered sum. */
static int store_cell(dynem_sh_projector* p, uint32_t c, const cell_value* r)
{
    float *col = p->ccol + 3 * (size_t)c, *fill = p->cfill + 3 * (size_t)c;
    if (r->known == p->cknown[c] && r->phi == p->cphi[c] && !memcmp(r->colour, col, sizeof r->colour) &&
        !memcmp(r->fill, fill, sizeof r->fill))
        return 0;
    memcpy(fill, r->fill, sizeof r->fill);
    double omega = p->csolid[c / (uint32_t)p->cw];
    p->n_src += (int64_t)r->known - p->cknown[c];
    p->n_part += (int64_t)(!r->known && r->phi > 0) - (!p->cknown[c] && p->cphi[c] > 0);
    p->covered += omega * ((double)r->phi - p->cphi[c]);
    p->cknown[c] = r->known, p->cphi[c] = r->phi;
    col[0] = r->colour[0], col[1] = r->colour[1], col[2] = r->colour[2];
    return 1;
}


static void list_cell(dynem_sh_projector* p, uint32_t c, size_t* k)
{
    if (p->cdirty[c] & CELL_LISTED) return;
    p->cdirty[c] |= CELL_LISTED;
    p->clist[(*k)++] = c;
}

/* Pending cells: a FIFO ring of cw*ch entries (each cell at most once: CELL_PENDING). */
static void pending_push(dynem_sh_projector* p, uint32_t c)
{
    if (p->cdirty[c] & CELL_PENDING) return;
    size_t nc = (size_t)p->cw * p->ch, t = p->cq_head + p->cq_len;
    p->cdirty[c] |= CELL_PENDING;
    p->cq[t >= nc ? t - nc : t] = c;
    p->cq_len++;
}

static uint32_t pending_pop(dynem_sh_projector* p)
{
    size_t nc = (size_t)p->cw * p->ch;
    uint32_t c = p->cq[p->cq_head];
    p->cq_head = p->cq_head + 1 == nc ? 0 : p->cq_head + 1;
    p->cq_len--;
    p->cdirty[c] &= (uint8_t)~CELL_PENDING;
    return c;
}

static dynem_em_view cell_view(const dynem_sh_projector* p)
{
    return (dynem_em_view){.width = p->cw, .height = p->ch, .colour = p->ccol, .known = p->cknown};
}

dynem_status dynem__sh_coarse_project(dynem_sh_projector* p, const dynem_em_view* em, float (*coeffs)[3])
{
    if (p->fdist) fine_dist_full(p, em->colour, em->known);
    memset(p->cdirty, 0, (size_t)p->cw * p->ch); /* everything is rebuilt below */
    p->cq_head = p->cq_len = 0;
    p->n_src = p->n_part = 0, p->covered = 0.0;
    size_t nc = (size_t)p->cw * p->ch;
    for (uint32_t c = 0; c < nc; ++c) {
        cell_value r = reduce_cell(p, em->colour, em->known, c, NULL);
        p->cknown[c] = r.known, p->cphi[c] = r.phi;
        memcpy(p->ccol + 3 * (size_t)c, r.colour, sizeof r.colour);
        memcpy(p->cfill + 3 * (size_t)c, r.fill, sizeof r.fill);
        p->n_src += r.known, p->n_part += !r.known && r.phi > 0;
        p->covered += p->csolid[c / (uint32_t)p->cw] * r.phi;
    }
    dynem_em_view cv = cell_view(p);
    dynem_status st = dynem_sh_projector_project(p->coarse, &cv, coeffs);
    p->has_state = p->coarse->has_state;
    return st;
}

/* Lowers the map from the new sources queued in fq[0 .. n) (their distance already 0):
 * a BFS over the texels whose distance drops; a texel that becomes covered lists its
 * cell in ctog (once: CELL_GREW) unless the cell is pending anyway. 0: out of memory. */
static int fine_dist_lower(dynem_sh_projector* p, size_t n, size_t* ntog)
{
    uint32_t W = (uint32_t)p->W, H = (uint32_t)p->H;
    int R = p->radius;
    for (size_t k = 0; k < n; ++k) {
        uint32_t x = p->fq[k], v = (uint32_t)(((uint64_t)x * p->divm) >> p->divk), u = x - v * W;
        uint8_t nd = step_dist(p->fdist[x], R);
        if (nd == UNREACHED) continue;
        uint32_t nb[4];
        int c = 0;
        if (v > 0) nb[c++] = x - W;
        if (v + 1 < H) nb[c++] = x + W;
        nb[c++] = u > 0 ? x - 1 : x + W - 1;
        nb[c++] = u + 1 < W ? x + 1 : x - u;
        for (int j = 0; j < c; ++j) {
            uint32_t y = nb[j];
            if (p->fdist[y] <= nd) continue;
            if (p->fdist[y] == UNREACHED) {
                uint32_t cell = cell_of(p, y);
                if (!(p->cdirty[cell] & (CELL_PENDING | CELL_GREW)))
                    p->cdirty[cell] |= CELL_GREW, p->ctog[(*ntog)++] = cell;
            }
            p->fdist[y] = nd;
            if (!fq_push(p, &n, y)) return 0;
        }
    }
    return 1;
}

/* The update: the changed texels' cells join the pending queue; up to `budget` of them
 * (oldest first; all when 0) are rebuilt, which also finds the map's new and removed
 * sources; the map is lowered from the new ones and the cells whose coverage grew are
 * rebuilt too; the cells whose value changed go to the inner projector's update. */
dynem_status dynem__sh_coarse_update(dynem_sh_projector* p, const dynem_em_view* em, const uint32_t* changed,
                                     size_t n, float (*coeffs)[3])
{
    for (size_t i = 0; i < n; ++i) pending_push(p, cell_of(p, changed[i]));
    size_t nc = (size_t)p->cw * p->ch;
    if (p->budget == 0 && p->cq_len > nc / 16) { /* many: rebuild them in memory order */
        size_t j = 0;
        for (uint32_t c = 0; c < nc; ++c)
            if (p->cdirty[c] & CELL_PENDING) p->cq[j++] = c;
        p->cq_head = 0;
    }
    /* cells that detection queues (beside a changed border texel) join this update's pass */
    size_t limit = p->budget > 0 ? (size_t)p->budget : SIZE_MAX, k = 0, ntog = 0;
    detect det = {0};
    for (size_t j = 0; j < limit && p->cq_len; ++j) {
        uint32_t c = pending_pop(p);
        cell_value r = reduce_cell(p, em->colour, em->known, c, &det);
        if (store_cell(p, c, &r)) list_cell(p, c, &k);
    }
    if (det.removed || det.oom || (det.nq && !fine_dist_lower(p, det.nq, &ntog))) {
        /* a source went away (its coverage must be recomputed: rare) or no memory for
         * the BFS queue: rebuild everything from the EM */
        uint64_t resyncs = p->coarse->stats.resyncs;
        dynem_status st = dynem__sh_coarse_project(p, em, coeffs);
        p->coarse->stats.resyncs = resyncs + 1;
        return st;
    }
    for (size_t j = 0; j < ntog; ++j) {
        uint32_t c = p->ctog[j];
        p->cdirty[c] &= (uint8_t)~CELL_GREW;
        cell_value r = reduce_cell(p, em->colour, em->known, c, NULL);
        if (store_cell(p, c, &r)) list_cell(p, c, &k);
    }
    for (size_t j = 0; j < k; ++j) p->cdirty[p->clist[j]] &= (uint8_t)~CELL_LISTED;
    dynem_em_view cv = cell_view(p);
    dynem_status st = dynem_sh_projector_update(p->coarse, &cv, p->clist, k, coeffs);
    p->has_state = p->coarse->has_state;
    return st;
}

/* The inner projector's counters, with cells counted by the coarse definition. */
void dynem__sh_coarse_stats(const dynem_sh_projector* p, dynem_sh_stats* out)
{
    *out = p->coarse->stats;
    uint64_t nc = (uint64_t)p->cw * p->ch;
    out->sources = (uint64_t)p->n_src, out->filled = (uint64_t)p->n_part;
    out->skipped = nc - out->sources - out->filled, out->invalid = 0;
    out->covered_solid_angle = p->covered;
}
