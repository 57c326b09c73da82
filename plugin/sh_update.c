/* sh_update.c — incremental SH update: the changed texels' colour deltas go into the
 * accumulators through their row weights and column factors; with a fill radius the
 * nearest-source map is repaired in place (update_with_fill); drift and the resync
 * interval trigger a full projection. */
#include "dynem/sh.h"
#include "internal.h"
#include "sh_internal.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

static int texel_valid(const float* c)
{
    /* NaN fails both comparisons; +Inf fails the second. */
    return c[0] >= 0.0f && c[0] <= FLT_MAX && c[1] >= 0.0f && c[1] <= FLT_MAX && c[2] >= 0.0f && c[2] <= FLT_MAX;
}

static int is_source(const float* rgb, const uint8_t* known, size_t i, int* invalid)
{
    if (known && !known[i]) return *invalid = 0, 0;
    int ok = texel_valid(rgb + 3 * i);
    *invalid = !ok;
    return ok;
}

/* Adds row sums S[f][ch] (Σ over the row's changed texels of Δcolour × factor f) to the
 * accumulators, and clears them. */
static void flush_row(dynem_sh_projector* p, int v, double (*S)[3])
{
    dynem__sh_add_row_sums(p, v, S, p->acc);
    memset(S, 0, sizeof(double) * 3 * (size_t)p->nf);
}

/* Δ of texel g into its row's sums S (S non-NULL), or straight into the accumulators. */
static void apply_delta(dynem_sh_projector* p, int u, int v, const float* oldc, const float* newc, double (*S)[3])
{
    double d[3] = {(double)newc[0] - oldc[0], (double)newc[1] - oldc[1], (double)newc[2] - oldc[2]};
    double dm = fmax(fabs(d[0]), fmax(fabs(d[1]), fabs(d[2])));
    p->drift_bound += DBL_EPSILON * dm * p->wmax;
    const double* t = p->trig + (size_t)u * p->nf;
    if (S) {
        for (int f = 0; f < p->nf; ++f) S[f][0] += d[0] * t[f], S[f][1] += d[1] * t[f], S[f][2] += d[2] * t[f];
        return;
    }
    const double* w = p->roww + (size_t)v * p->B * p->B;
    for (int l = 0; l < p->B; ++l)
        for (int m = -l; m <= l; ++m) {
            int c = l * (l + 1);
            double wl = w[c + abs(m)] * t[trig_index(m)];
            p->acc[c + m][0] += wl * d[0], p->acc[c + m][1] += wl * d[1], p->acc[c + m][2] += wl * d[2];
        }
}

/* The colour filled texel g contributes: its source's, times its weight when the
 * projector has weights (the coarse level's covered fraction; wc: room for the product). */
static inline const float* filled_colour(const dynem_sh_projector* p, const float* rgb, size_t g, float wc[3])
{
    const float* c = (p->fill_rgb ? p->fill_rgb : rgb) + 3 * (size_t)p->label[g];
    if (!p->weight) return c;
    float w = p->weight[g];
    wc[0] = c[0] * w, wc[1] = c[1] * w, wc[2] = c[2] * w;
    return wc;
}

static void count_status(dynem_sh_stats* s, uint8_t st, double solid, int sign)
{
    uint64_t d = sign > 0 ? 1u : (uint64_t)-1; /* unsigned wrap-around subtracts */
    switch (st & ST_MASK) {
    case ST_SOURCE: s->sources += d, s->covered_solid_angle += sign * solid; break;
    case ST_FILLED: s->filled += d, s->covered_solid_angle += sign * solid; break;
    default: s->skipped += d; break;
    }
    if (st & ST_INVALID) s->invalid += d;
}

/* Re-evaluates texel g = (u, v)'s used colour and status from the fill map and applies
 * the change of contribution. */
static void refresh_texel(dynem_sh_projector* p, const float* rgb, int u, int v, int have_fill, double (*S)[3])
{
    static const float zero[3] = {0, 0, 0};
    size_t g = (size_t)v * p->W + u, li = g;
    float wc[3];
    uint8_t st = p->state[g];
    if ((st & (ST_MASK | ST_PENDING)) == ST_SOURCE) return; /* an unchanged source: nothing moved */
    const float* c;
    uint8_t ns;
    if ((st & ST_MASK) == ST_SOURCE) {
        c = rgb + 3 * g, ns = ST_SOURCE;
    } else if (have_fill && p->dist[li] != UNREACHED && p->dist[li] <= p->radius) {
        c = filled_colour(p, rgb, li, wc), ns = ST_FILLED;
    } else {
        c = zero, ns = ST_SKIPPED;
    }
    ns |= st & ST_INVALID;
    double solid = p->solid[v];
    if (!(st & ST_PENDING)) count_status(&p->stats, st, solid, -1);
    count_status(&p->stats, ns, solid, +1);
    float* old = p->used + 3 * g;
    if (old[0] != c[0] || old[1] != c[1] || old[2] != c[2]) {
        apply_delta(p, u, v, old, c, S);
        old[0] = c[0], old[1] = c[1], old[2] = c[2];
        p->stats.touched++;
    }
    p->state[g] = ns;
}

static void mark_changed(dynem_sh_projector* p, const float* rgb, const uint8_t* known, uint32_t g)
{
    uint8_t st = p->state[g];
    if (st & ST_PENDING) return;
    count_status(&p->stats, st, p->solid[g / (uint32_t)p->W], -1);
    int inv;
    int src = is_source(rgb, known, g, &inv);
    p->state[g] = (uint8_t)((src ? ST_SOURCE : ST_SKIPPED) | (inv ? ST_INVALID : 0) | ST_PENDING);
}

/* Incremental fill (radius ≥ 0): dist/label are kept as the global map of the last
 * projection (label implicit = own index where dist = 0) and repaired in place, exactly:
 *  1. raise: every removed source's cell (the texels labelled with it: connected, since
 *     each such texel at distance d has a neighbour with the same label at d − 1) is
 *     cleared to UNREACHED;
 *  2. lower: a layered BFS from the new sources (layer 0) and from the texels bordering
 *     the cleared cells (layer = their distance) relaxes (dist, label) lexicographically.
 *     Every value left untouched is the exact distance to a source that still exists, so
 *     the result is the same fixed point a BFS from scratch reaches;
 *  3. refresh: the changed texels, every texel whose (dist, label) changed, and the cells
 *     of recoloured sources; their Δ goes into per-row sums flushed once per row.
 * Cost O(changes + cells cleared + texels relabelled), independent of the spread of the
 * changes over the EM. */
enum { ST_LISTED = 16, ST_QUEUED = 32, ST_CELL = 64, ST_WASSRC = 128 };

/* refresh_texel for a marked texel of update_with_fill (st = its row's states): clears
 * the marks, counts the status change into dc (unchanged sources are never marked
 * without ST_PENDING... but may be: they count −1 +1 = 0). */
static inline void refresh_fill_texel(dynem_sh_projector* p, const float* rgb, int u, int v, uint8_t* st,
                                      double (*S)[3], int64_t dc[4])
{
    static const float zero[3] = {0, 0, 0};
    size_t g = (size_t)v * p->W + u;
    float wc[3];
    uint8_t o = st[u];
    const float* c;
    uint8_t ns;
    if ((o & ST_MASK) == ST_SOURCE) {
        if (!(o & ST_PENDING)) { /* an unchanged source: nothing moved */
            st[u] = o & (uint8_t)~(ST_LISTED | ST_WASSRC);
            return;
        }
        c = rgb + 3 * g, ns = ST_SOURCE;
    } else if (p->dist[g] != UNREACHED) {
        c = filled_colour(p, rgb, g, wc), ns = ST_FILLED;
    } else {
        c = zero, ns = ST_SKIPPED;
    }
    ns |= o & ST_INVALID;
    if (!(o & ST_PENDING)) dc[o & ST_MASK]--, dc[3] -= (o & ST_INVALID) != 0; /* mark_changed did it otherwise */
    dc[ns & ST_MASK]++, dc[3] += (ns & ST_INVALID) != 0;
    float* old = p->used + 3 * g;
    if (old[0] != c[0] || old[1] != c[1] || old[2] != c[2]) {
        apply_delta(p, u, v, old, c, S);
        old[0] = c[0], old[1] = c[1], old[2] = c[2];
        p->stats.touched++;
    }
    st[u] = ns;
}

static inline uint32_t fill_label(const dynem_sh_projector* p, uint32_t g)
{
    return p->dist[g] ? (uint32_t)p->label[g] : g;
}

/* g / W by a multiply (exact for g < 2^28, see create) */
static inline uint32_t row_of(const dynem_sh_projector* p, uint32_t g)
{
    return (uint32_t)(((uint64_t)g * p->divm) >> p->divk);
}

static inline int neighbours(const dynem_sh_projector* p, uint32_t g, uint32_t nb[4])
{
    uint32_t W = (uint32_t)p->W, v = row_of(p, g);
    int u = (int)(g - v * W), n = 0;
    if (v > 0) nb[n++] = g - W;
    if (v + 1 < (uint32_t)p->H) nb[n++] = g + W;
    nb[n++] = u > 0 ? g - 1 : g + W - 1;
    nb[n++] = u + 1 < (int)W ? g + 1 : g - (uint32_t)u;
    return n;
}

/* Marks g for the refresh (ST_LISTED, counted per row: the refresh scans the marked rows
 * in memory order). */
static inline void list_add(dynem_sh_projector* p, uint32_t g)
{
    if (p->state[g] & ST_LISTED) return;
    p->state[g] |= ST_LISTED;
    p->rowcnt[row_of(p, g)]++;
}

static void update_with_fill(dynem_sh_projector* p, const float* rgb, size_t nu)
{
    int W = p->W, H = p->H, R = p->radius;
    size_t total = (size_t)W * H, ns = 0;
    uint8_t* dist = p->dist;
    int32_t* label = p->label;
    uint32_t nb[4];
    /* the unique changed texels are p->list[0 .. nu), with ST_LISTED and their old
     * source flag ST_WASSRC set. 1. raise (all removals before any insertion: a new source
     * inside a removed cell must not cut the cell's traversal); cleared texels → qb */
    size_t nc = 0;
    for (size_t i = 0; i < nu; ++i) {
        uint32_t c = p->list[i];
        if (!(p->state[c] & ST_WASSRC) || (p->state[c] & ST_MASK) == ST_SOURCE) continue;
        size_t q0 = nc;
        dist[c] = UNREACHED;
        p->qb[nc++] = c;
        for (size_t k = q0; k < nc; ++k) {
            int nn = neighbours(p, p->qb[k], nb);
            for (int j = 0; j < nn; ++j) {
                uint32_t y = nb[j];
                if (dist[y] != UNREACHED && dist[y] != 0 && (uint32_t)label[y] == c) {
                    dist[y] = UNREACHED;
                    p->qb[nc++] = y;
                    list_add(p, y);
                }
            }
        }
    }
    for (size_t i = 0; i < nu; ++i) { /* insertions */
        uint32_t c = p->list[i];
        if ((p->state[c] & ST_WASSRC) || (p->state[c] & ST_MASK) != ST_SOURCE) continue;
        dist[c] = 0;
        if (R > 0) p->qa[ns++] = c, p->state[c] |= ST_QUEUED;
    }
    /* seeds around the cleared cells: their reached, non-cleared neighbours */
    for (size_t k = 0; k < nc; ++k) {
        int nn = neighbours(p, p->qb[k], nb);
        for (int j = 0; j < nn; ++j) {
            uint32_t y = nb[j];
            if (dist[y] < R && !(p->state[y] & ST_QUEUED)) p->qa[ns++] = y, p->state[y] |= ST_QUEUED;
        }
    }
    /* 2. lower: seeds sorted by distance (counting sort into qb), then a ring of layers */
    if (ns) {
        size_t count[256] = {0};
        for (size_t k = 0; k < ns; ++k) count[dist[p->qa[k]]]++;
        size_t pos = 0;
        for (int d = 0; d < 256; ++d) {
            size_t c = count[d];
            count[d] = pos, pos += c;
        }
        size_t start[257];
        memcpy(start, count, sizeof(size_t) * 256);
        start[256] = ns;
        for (size_t k = 0; k < ns; ++k) {
            uint32_t x = p->qa[k];
            p->state[x] &= (uint8_t)~ST_QUEUED;
            p->qb[count[dist[x]]++] = x;
        }
        uint32_t* ring = p->qa; /* the seeds now live in qb */
        size_t head = 0, tail = 0, used = 0;
        for (int d = 0; d < R; ++d) {
            for (size_t k = start[d]; k < start[d + 1]; ++k) { /* seeds of layer d join it */
                uint32_t x = p->qb[k]; /* unless improved (then queued at its new layer) */
                if (dist[x] != d || (p->state[x] & ST_QUEUED)) continue;
                p->state[x] |= ST_QUEUED;
                ring[tail] = x, tail = tail + 1 == total ? 0 : tail + 1, used++;
            }
            size_t layer = used;
            if (!layer) {
                if (start[d + 1] == ns) break;
                continue;
            }
            for (size_t k = 0; k < layer; ++k) {
                uint32_t x = ring[head];
                head = head + 1 == total ? 0 : head + 1, used--;
                p->state[x] &= (uint8_t)~ST_QUEUED;
                if (dist[x] != d) continue; /* improved since it was queued: already done */
                uint32_t L = fill_label(p, x);
                int nn = neighbours(p, x, nb);
                for (int j = 0; j < nn; ++j) {
                    uint32_t y = nb[j];
                    int dy = dist[y];
                    if (d + 1 < dy || (d + 1 == dy && L < (uint32_t)label[y])) {
                        dist[y] = (uint8_t)(d + 1), label[y] = (int32_t)L;
                        list_add(p, y);
                        if (d + 1 < R && !(p->state[y] & ST_QUEUED)) {
                            p->state[y] |= ST_QUEUED;
                            ring[tail] = y, tail = tail + 1 == total ? 0 : tail + 1, used++;
                        }
                    }
                }
            }
        }
        while (used) { /* only seeds of layer ≥ R can remain: nothing to relax */
            p->state[ring[head]] &= (uint8_t)~ST_QUEUED;
            head = head + 1 == total ? 0 : head + 1, used--;
        }
    }
    /* 3a. cells of recoloured sources (labels are final now) */
    for (size_t i = 0; i < nu; ++i) {
        uint32_t c = p->list[i];
        if (!(p->state[c] & ST_WASSRC) || (p->state[c] & ST_MASK) != ST_SOURCE) continue;
        const float *o = p->used + 3 * (size_t)c, *n = rgb + 3 * (size_t)c;
        if (o[0] == n[0] && o[1] == n[1] && o[2] == n[2] && !(p->fill_changed && p->fill_changed[c])) continue;
        size_t q = 0;
        p->qa[q++] = c;
        for (size_t k = 0; k < q; ++k) {
            uint32_t x = p->qa[k];
            int nn = neighbours(p, x, nb);
            for (int j = 0; j < nn; ++j) {
                uint32_t y = nb[j];
                if (dist[y] == dist[x] + 1 && dist[y] <= R && (uint32_t)label[y] == c && !(p->state[y] & ST_CELL)) {
                    p->state[y] |= ST_CELL;
                    p->qa[q++] = y;
                    list_add(p, y);
                }
            }
        }
        for (size_t k = 1; k < q; ++k) p->state[p->qa[k]] &= (uint8_t)~ST_CELL;
    }
    /* 3b. refresh, row by row in memory order (the marked texels are scattered: a list in
     * BFS order would miss the cache on every colour) */
    double sums[2 * DYNEM_SH_MAX_BANDS][3] = {{0}};
    int64_t dc[4] = {0};
    for (int v = 0; v < H; ++v) {
        uint32_t cnt = p->rowcnt[v];
        if (!cnt) continue;
        p->rowcnt[v] = 0;
        uint8_t* st = p->state + (size_t)v * W;
        uint64_t before = p->stats.touched;
        for (int u0 = 0; cnt; u0 += 8) {
            uint64_t m = 0;
            if (u0 + 8 <= W) {
                memcpy(&m, st + u0, 8);
                m &= 0x1010101010101010ull * (ST_LISTED / 16);
            } else {
                for (int j = 0; u0 + j < W; ++j) m |= (uint64_t)(st[u0 + j] & ST_LISTED) << (8 * j);
            }
            while (m) {
                int u = u0 + __builtin_ctzll(m) / 8;
                m &= m - 1;
                refresh_fill_texel(p, rgb, u, v, st, sums, dc);
                cnt--;
            }
        }
        /* status counts of the row: ST_SKIPPED, ST_SOURCE, ST_FILLED, invalid */
        p->stats.skipped += (uint64_t)dc[0], p->stats.sources += (uint64_t)dc[1], p->stats.filled += (uint64_t)dc[2];
        p->stats.invalid += (uint64_t)dc[3];
        p->stats.covered_solid_angle += p->solid[v] * (double)(dc[1] + dc[2]);
        dc[0] = dc[1] = dc[2] = dc[3] = 0;
        if (p->stats.touched != before) flush_row(p, v, sums);
    }
}

static double max_abs_acc(const dynem_sh_projector* p)
{
    double m = 0.0;
    for (int i = 0; i < p->B * p->B; ++i)
        for (int ch = 0; ch < 3; ++ch) m = fmax(m, fabs(p->acc[i][ch]));
    return m;
}

dynem_status dynem_sh_projector_update(dynem_sh_projector* p, const dynem_em_view* em, const uint32_t* changed,
                                       size_t n, float (*coeffs)[3])
{
    const char* fn = "dynem_sh_projector_update";
    if (!p || !coeffs || (n && !changed))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    dynem_status vst = dynem__sh_check_view(p, em, fn);
    if (vst != DYNEM_OK) return vst;
    const float* rgb = em->colour;
    const uint8_t* known = em->known;
    if (!p->incremental)
        return dynem__fail(NULL, DYNEM_ERROR_STATE, "%s: projector was created without desc.incremental", fn);
    if (!p->has_state)
        return dynem__fail(NULL, DYNEM_ERROR_STATE, "%s: call dynem_sh_projector_project() first", fn);
    uint64_t total = (uint64_t)p->W * p->H;
    for (size_t i = 0; i < n; ++i)
        if (changed[i] >= total)
            return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: changed[%zu] = %u is outside the %dx%d EM", fn,
                               i, changed[i], p->W, p->H);
    if (p->factor > 1) return dynem__sh_coarse_update(p, em, changed, n, coeffs);
    if (p->stats.updates_since_resync + 1 >= (uint64_t)p->resync_interval) {
        uint64_t resyncs = p->stats.resyncs + 1;
        dynem_status st = dynem__sh_project_full(p, rgb, known, coeffs);
        p->stats.resyncs = resyncs;
        return st;
    }
    p->stats.updates_since_resync++;
    p->stats.touched = 0;
    if (p->radius >= 0) {
        size_t nu = 0;
        for (size_t i = 0; i < n; ++i) {
            uint32_t g = changed[i];
            uint8_t st = p->state[g];
            if (st & ST_PENDING) continue; /* a duplicate */
            mark_changed(p, rgb, known, g);
            p->state[g] |= (uint8_t)((st & ST_MASK) == ST_SOURCE ? ST_WASSRC : 0);
            list_add(p, g);
            p->list[nu++] = g;
        }
        if (nu) update_with_fill(p, rgb, nu);
    } else {
        for (size_t i = 0; i < n; ++i) mark_changed(p, rgb, known, changed[i]);
        for (size_t i = 0; i < n; ++i)
            refresh_texel(p, rgb, (int)(changed[i] % (uint32_t)p->W), (int)(changed[i] / (uint32_t)p->W), 0, NULL);
    }
    if (p->drift_bound > p->resync_drift * max_abs_acc(p)) {
        uint64_t resyncs = p->stats.resyncs + 1;
        dynem_status st = dynem__sh_project_full(p, rgb, known, coeffs);
        p->stats.resyncs = resyncs;
        return st;
    }
    return dynem__sh_write_coeffs(p, (const double (*)[3])p->acc, coeffs, fn);
}
