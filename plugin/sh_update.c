/* sh_update.c — the level-1 incremental projector: per-segment contributions (the full
 * projection of an incremental projector and the re-evaluation of dirty segments), the
 * in-place repair of the nearest-source fill map, and dynem_sh_projector_update. */
#include "dynem/sh.h"
#include "internal.h"
#include "sh_internal.h"
#include "fastpath.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

static int texel_valid(const float* c)
{
    /* NaN fails both comparisons; +Inf fails the second. */
    return c[0] >= 0.0f && c[0] <= FLT_MAX && c[1] >= 0.0f && c[1] <= FLT_MAX && c[2] >= 0.0f && c[2] <= FLT_MAX;
}

/* Known with a finite, non-negative colour (sh.h: a source). */
static int is_source(const float* rgb, const uint8_t* known, size_t i)
{
    return (!known || known[i]) && texel_valid(rgb + 3 * i);
}

/* ---- segments ------------------------------------------------------------------------
 * Level-1 incremental state: each row is cut into segments of SEG_W texels, and each
 * segment keeps its contribution (its row sums Σ used colour × column factor, one per
 * factor and channel), its status counts and the box of segments holding the sources
 * of its filled texels. An update marks dirty the segments of the changed texels and of
 * every texel whose fill (dist, label) the repair changed, and of every segment whose box
 * holds a recoloured source; it then re-evaluates the dirty segments from the EM and the
 * fill map and adds the differences of their sums. The projector keeps no copy of the
 * colours: a segment's new sums come from the current EM, its old ones are stored, so
 * the accumulators always equal the sum of the stored segments (no drift), and the cost
 * follows the dirty segments, not the texels whose fill source moved or was recoloured. */
enum { SEG_DIRTY = 1, SEG_RECOLOURED = 2 };

static inline uint32_t row_of(const dynem_sh_projector* p, uint32_t g);

static inline size_t seg_of(const dynem_sh_projector* p, uint32_t g, uint32_t* row)
{
    uint32_t v = row_of(p, g);
    if (row) *row = v;
    return (size_t)v * p->nseg + ((g - v * (uint32_t)p->W) >> SEG_SHIFT);
}

static inline void seg_mark(dynem_sh_projector* p, uint32_t g)
{
    uint32_t v;
    size_t k = seg_of(p, g, &v);
    p->seg_flag[k] |= SEG_DIRTY;
    p->rowflag[v] = 1;
}

/* The used colours of segment s of row v (sources their own, filled texels their
 * source's, times the weight if any; skipped zero) into c, with the counts and the box of
 * the filled texels' sources. general: the projector has weights or fill colours (a
 * coarse level's inner projector); the exact path gets its own copy without them. */
static inline __attribute__((always_inline)) void seg_gather(dynem_sh_projector* p, const float* rgb,
                                                             const uint8_t* known, int v, int s, float (*c)[SEG_W],
                                                             int cnt[3], uint32_t box[4], const int general)
{
    const int W = p->W, R = p->radius;
    const int u0 = s << SEG_SHIFT, n = W - u0 < SEG_W ? W - u0 : SEG_W;
    const size_t g0 = (size_t)v * W + u0;
    const uint8_t* dist = p->dist + g0;
    const float* fsrc = general && p->fill_rgb ? p->fill_rgb : rgb;
    const float* x0 = rgb + 3 * g0;
    int src = 0, fill = 0, inv = 0;
    uint32_t bv0 = 0xFFFF, bv1 = 0, bs0 = 0xFFFF, bs1 = 0, last = UINT32_MAX;
    int j = 0;
    while (j < n) {
        uint64_t d8 = 1;
        if (j + 8 <= n) memcpy(&d8, dist + j, 8);
        if (d8 == 0) { /* eight sources (never invalid) */
            for (int q = j; q < j + 8; ++q) c[0][q] = x0[3 * q], c[1][q] = x0[3 * q + 1], c[2][q] = x0[3 * q + 2];
            src += 8, j += 8;
            continue;
        }
        const int d = dist[j];
        if (d == 0) {
            c[0][j] = x0[3 * j], c[1][j] = x0[3 * j + 1], c[2][j] = x0[3 * j + 2], src++;
        } else {
            inv += (!known || known[g0 + j]) && !texel_valid(x0 + 3 * j);
            if (d <= R) {
                const uint32_t L = dynem__sh_label(p, (uint32_t)(g0 + j));
                const float* x = fsrc + 3 * (size_t)L;
                const float w = general && p->weight ? p->weight[g0 + j] : 1.0f;
                c[0][j] = x[0] * w, c[1][j] = x[1] * w, c[2][j] = x[2] * w, fill++;
                if (L != last) { /* a run of texels filled from one source: its box once */
                    last = L;
                    const uint32_t lv = row_of(p, L), ls = (L - lv * (uint32_t)W) >> SEG_SHIFT;
                    bv0 = lv < bv0 ? lv : bv0, bv1 = lv > bv1 ? lv : bv1;
                    bs0 = ls < bs0 ? ls : bs0, bs1 = ls > bs1 ? ls : bs1;
                }
            } else {
                c[0][j] = c[1][j] = c[2][j] = 0.0f;
            }
        }
        j++;
    }
    for (; j < SEG_W; ++j) c[0][j] = c[1][j] = c[2][j] = 0.0f;
    cnt[0] = src, cnt[1] = fill, cnt[2] = inv;
    box[0] = bv0, box[1] = bv1, box[2] = bs0, box[3] = bs1;
}

static void seg_gather_exact(dynem_sh_projector* p, const float* rgb, const uint8_t* known, int v, int s,
                             float (*c)[SEG_W], int cnt[3], uint32_t box[4])
{
    seg_gather(p, rgb, known, v, s, c, cnt, box, 0);
}

static void seg_gather_general(dynem_sh_projector* p, const float* rgb, const uint8_t* known, int v, int s,
                               float (*c)[SEG_W], int cnt[3], uint32_t box[4])
{
    seg_gather(p, rgb, known, v, s, c, cnt, box, 1);
}

/* Row sums of one segment's colours c (float lanes of 8 terms, reduced in double, stored
 * / SEG_W: finite for any source ≤ DYNEM_SH_MAX_RADIANCE); adds new − old into D. */
DYNEM__CLONES_V3 DYNEM__O3_CONTRACT_FAST
static void seg_sums(const float* restrict ftrig, size_t fw, int u0, int nf, const float (*restrict c)[SEG_W],
                     float* restrict old, double (*restrict D)[3])
{
    DYNEM__CONTRACT_FAST_HERE
    const int nf3 = (nf + 2) / 3 * 3;
    for (int f = 0; f < nf3; f += 3) {
        const float* restrict t0 = ftrig + (size_t)f * fw + u0;
        const float* restrict t1 = t0 + fw;
        const float* restrict t2 = t1 + fw;
        float a[9][8];
        for (int q = 0; q < 9; ++q)
            for (int j = 0; j < 8; ++j) a[q][j] = 0.0f;
        for (int u = 0; u < SEG_W; u += 8)
            for (int j = 0; j < 8; ++j) {
                float r = c[0][u + j], g = c[1][u + j], b = c[2][u + j];
                float x0 = t0[u + j], x1 = t1[u + j], x2 = t2[u + j];
                a[0][j] += r * x0, a[1][j] += g * x0, a[2][j] += b * x0;
                a[3][j] += r * x1, a[4][j] += g * x1, a[5][j] += b * x1;
                a[6][j] += r * x2, a[7][j] += g * x2, a[8][j] += b * x2;
            }
        for (int q = 0; q < 9 && f + q / 3 < nf; ++q) {
            double sum = 0.0;
            for (int j = 0; j < 8; ++j) sum += a[q][j];
            float nv = (float)(sum * (1.0 / SEG_W));
            float* o = old + 3 * (f + q / 3) + q % 3;
            D[f + q / 3][q % 3] += ((double)nv - (double)*o) * SEG_W;
            *o = nv;
        }
    }
}

/* Re-evaluates segment s of row v (colours, counts, box, sums) and adds new − old sums
 * into D and the count changes into dc. */
static void seg_eval(dynem_sh_projector* p, const float* rgb, const uint8_t* known, int v, int s, double (*D)[3],
                     int64_t dc[3])
{
    float c[3][SEG_W];
    int cnt[3];
    uint32_t bx[4];
    if (p->weight || p->fill_rgb) seg_gather_general(p, rgb, known, v, s, c, cnt, bx);
    else seg_gather_exact(p, rgb, known, v, s, c, cnt, bx);
    size_t k = (size_t)v * p->nseg + s;
    uint8_t* sc = p->seg_cnt + 3 * k;
    for (int i = 0; i < 3; ++i) dc[i] += cnt[i] - sc[i], sc[i] = (uint8_t)cnt[i];
    uint16_t* box = p->seg_box + 4 * k;
    for (int i = 0; i < 4; ++i) box[i] = (uint16_t)bx[i];
    seg_sums(p->ftrig, (size_t)p->nseg * SEG_W, s << SEG_SHIFT, p->nf, (const float(*)[SEG_W])c,
             p->seg_sum + k * (size_t)p->nf * 3, D);
    if (p->row_unseen) dynem__sh_unseen_segment(p, v, s, cnt[0], cnt[1]);
}

/* Re-evaluates the dirty segments row by row, adds their change to the accumulators and
 * the counters, clears the marks. all: every segment (the full projection). */
static void seg_flush(dynem_sh_projector* p, const float* rgb, const uint8_t* known, int all)
{
    const int H = p->H, nseg = p->nseg, nf = p->nf;
    double D[2 * DYNEM_SH_MAX_BANDS][3];
    uint64_t evaluated = 0;
    for (int v = 0; v < H; ++v) {
        if (!all && !p->rowflag[v]) continue;
        p->rowflag[v] = 0;
        memset(D, 0, sizeof(double) * 3 * (size_t)nf);
        int64_t dc[3] = {0, 0, 0};
        uint8_t* fl = p->seg_flag + (size_t)v * nseg;
        int any = 0;
        for (int s = 0; s < nseg; ++s) {
            if (!all && !(fl[s] & SEG_DIRTY)) continue;
            fl[s] = 0, any = 1;
            seg_eval(p, rgb, known, v, s, D, dc);
            evaluated += (uint64_t)(p->W - (s << SEG_SHIFT) < SEG_W ? p->W - (s << SEG_SHIFT) : SEG_W);
        }
        if (!any) continue;
        if (p->row_seen) /* factor 0: the change of the row's covered colour sum */
            for (int ch = 0; ch < 3; ++ch) p->row_seen[3 * (size_t)v + ch] += D[0][ch];
        double dm = 0.0;
        for (int f = 0; f < nf; ++f) dm = fmax(dm, fmax(fabs(D[f][0]), fmax(fabs(D[f][1]), fabs(D[f][2]))));
        p->drift_bound += DBL_EPSILON * dm * p->wmax * nf;
        dynem__sh_add_row_sums(p, v, D, p->acc);
        dynem_sh_stats* st = &p->stats;
        int64_t skipped = -(dc[0] + dc[1]); /* a segment's texel count is fixed */
        st->sources += (uint64_t)dc[0], st->filled += (uint64_t)dc[1], st->invalid += (uint64_t)dc[2];
        st->skipped += (uint64_t)skipped;
        st->covered_solid_angle += p->solid[v] * (double)(dc[0] + dc[1]);
    }
    p->stats.touched = evaluated;
}

/* Marks dirty every segment with filled texels whose source box holds a segment flagged
 * SEG_RECOLOURED (prefix counts over the segment grid: O(segments)), and clears those flags. */
static void seg_mark_dependents(dynem_sh_projector* p)
{
    const int H = p->H, nseg = p->nseg, P = nseg + 1;
    int32_t* pre = p->seg_prefix;
    memset(pre, 0, sizeof(int32_t) * (size_t)P);
    for (int v = 0; v < H; ++v) {
        const uint8_t* fl = p->seg_flag + (size_t)v * nseg;
        int32_t *above = pre + (size_t)v * P, *row = above + P, run = 0;
        row[0] = 0;
        for (int s = 0; s < nseg; ++s) run += (fl[s] & SEG_RECOLOURED) != 0, row[s + 1] = above[s + 1] + run;
    }
    for (int v = 0; v < H; ++v) {
        uint8_t* fl = p->seg_flag + (size_t)v * nseg;
        for (int s = 0; s < nseg; ++s) {
            size_t k = (size_t)v * nseg + s;
            fl[s] &= (uint8_t)~SEG_RECOLOURED;
            if ((fl[s] & SEG_DIRTY) || !p->seg_cnt[3 * k + 1]) continue;
            const uint16_t* b = p->seg_box + 4 * k;
            int32_t n = pre[(size_t)(b[1] + 1) * P + b[3] + 1] - pre[(size_t)b[0] * P + b[3] + 1] -
                        pre[(size_t)(b[1] + 1) * P + b[2]] + pre[(size_t)b[0] * P + b[2]];
            if (n) fl[s] |= SEG_DIRTY, p->rowflag[v] = 1;
        }
    }
}

dynem_status dynem__sh_project_incremental(dynem_sh_projector* p, const float* rgb, const uint8_t* known,
                                           float (*coeffs)[3])
{
    size_t H = (size_t)p->H, n = (size_t)p->W * H;
    for (size_t g = 0; g < n; ++g) p->dist[g] = (uint8_t)(!is_source(rgb, known, g) * UNREACHED);
    dynem__sh_fill_full(p); /* dist 0 = source, UNREACHED = skipped without a fill */
    dynem_sh_stats s = {0};
    s.resyncs = p->stats.resyncs;
    for (size_t v = 0; v < H; ++v) /* every segment starts empty: its evaluation adds all of it */
        for (int k = 0; k < p->nseg; ++k) {
            size_t i = v * (size_t)p->nseg + k;
            int len = p->W - (k << SEG_SHIFT) < SEG_W ? p->W - (k << SEG_SHIFT) : SEG_W;
            memset(p->seg_sum + i * (size_t)p->nf * 3, 0, sizeof(float) * (size_t)p->nf * 3);
            memset(p->seg_cnt + 3 * i, 0, 3);
            s.skipped += (uint64_t)len;
        }
    memset(p->seg_flag, 0, H * (size_t)p->nseg);
    if (p->row_unseen) { /* the row aggregates start empty with the segments */
        if (p->seg_unseen) memset(p->seg_unseen, 0, sizeof(float) * H * (size_t)p->nseg * p->nf);
        memset(p->seg_skip, 0, sizeof(uint64_t) * H * (size_t)p->nseg * SEG_WORDS);
        memset(p->row_unseen, 0, sizeof(double) * H * (size_t)p->nf);
        memset(p->row_seen, 0, sizeof(double) * 3 * H);
        memset(p->row_changed, 1, H);
    }
    p->stats = s;
    memset(p->acc, 0, sizeof p->acc);
    p->drift_bound = 0.0;
    seg_flush(p, rgb, known, 1);
    p->stats.touched = 0;
    p->drift_bound = 0.0;
    p->has_state = 1;
    return dynem__sh_write_coeffs(p, (const double (*)[3])p->acc, coeffs, "dynem_sh_projector_project");
}

/* Incremental fill (radius ≥ 0): dist/label are kept as the global map of the last
 * projection (label implicit = own index where dist = 0) and repaired in place, exactly:
 *  1. raise: every removed source's cell (the texels labelled with it: connected, since
 *     each such texel at distance d has a neighbour with the same label at d − 1) is
 *     cleared to UNREACHED;
 *  2. lower: a layered BFS from the new sources (layer 0) and from the texels bordering
 *     the cleared cells (layer = their distance) relaxes (dist, label) lexicographically.
 *     Every value left untouched is the exact distance to a source that still exists, so
 *     the result is the same fixed point a BFS from scratch reaches.
 * Every texel whose (dist, label) changes marks its segment dirty. Cost O(changes + cells
 * cleared + texels relabelled), independent of the spread of the changes over the EM. */

static inline uint32_t fill_label(const dynem_sh_projector* p, uint32_t g)
{
    return p->dist[g] ? dynem__sh_label(p, g) : g;
}

static inline uint32_t row_of(const dynem_sh_projector* p, uint32_t g)
{
    return dynem__sh_row_of(p, g);
}

/* the fill repair's queue marks, one bit per texel */
static inline int queued(const dynem_sh_projector* p, uint32_t g)
{
    return (int)(p->queued[g >> 6] >> (g & 63)) & 1;
}

static inline void set_queued(dynem_sh_projector* p, uint32_t g, int on)
{
    uint64_t b = (uint64_t)1 << (g & 63);
    p->queued[g >> 6] = on ? p->queued[g >> 6] | b : p->queued[g >> 6] & ~b;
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

/* The removed sources are p->list[0 .. nrem), the new ones p->qa[0 .. nins) (the first
 * seeds of the BFS). */
static void repair_fill(dynem_sh_projector* p, size_t nrem, size_t nins)
{
    int R = p->radius;
    size_t total = (size_t)p->W * p->H, ns = 0;
    uint8_t* dist = p->dist;
    uint32_t nb[4];
    /* 1. raise (all removals before any insertion: a new source inside a removed cell
     * must not cut the cell's traversal); cleared texels → qb */
    size_t nc = 0;
    for (size_t i = 0; i < nrem; ++i) {
        uint32_t c = p->list[i];
        size_t q0 = nc;
        dist[c] = UNREACHED;
        p->qb[nc++] = c;
        for (size_t k = q0; k < nc; ++k) {
            int nn = neighbours(p, p->qb[k], nb);
            for (int j = 0; j < nn; ++j) {
                uint32_t y = nb[j];
                if (dist[y] != UNREACHED && dist[y] != 0 && dynem__sh_label(p, y) == c) {
                    dist[y] = UNREACHED;
                    p->qb[nc++] = y;
                    seg_mark(p, y);
                }
            }
        }
    }
    for (size_t i = 0; i < nins; ++i) { /* insertions: already the first seeds */
        uint32_t c = p->qa[i];
        dist[c] = 0;
        if (R > 0) set_queued(p, c, 1);
    }
    if (R > 0) ns = nins;
    /* seeds around the cleared cells: their reached, non-cleared neighbours */
    for (size_t k = 0; k < nc; ++k) {
        int nn = neighbours(p, p->qb[k], nb);
        for (int j = 0; j < nn; ++j) {
            uint32_t y = nb[j];
            if (dist[y] < R && !queued(p, y)) p->qa[ns++] = y, set_queued(p, y, 1);
        }
    }
    if (!ns) return;
    /* 2. lower: a ring of layers from the seeds sorted by distance (counting sort into qb);
     * without removals every seed is a new source (layer 0) and they are the ring's first
     * layer as they stand in qa (no sort, qb untouched) */
    uint32_t* ring = p->qa;
    size_t head = 0, tail = 0, used = 0, start[257];
    if (!nc) {
        for (int d = 0; d < 257; ++d) start[d] = ns; /* no seeds join later layers */
        tail = ns == total ? 0 : ns, used = ns;
    } else {
        size_t count[256] = {0};
        for (size_t k = 0; k < ns; ++k) count[dist[p->qa[k]]]++;
        size_t pos = 0;
        for (int d = 0; d < 256; ++d) {
            size_t c = count[d];
            count[d] = pos, pos += c;
        }
        memcpy(start, count, sizeof(size_t) * 256);
        start[256] = ns;
        for (size_t k = 0; k < ns; ++k) {
            uint32_t x = p->qa[k];
            set_queued(p, x, 0);
            p->qb[count[dist[x]]++] = x;
        }
    }
    for (int d = 0; d < R; ++d) {
        for (size_t k = start[d]; k < start[d + 1]; ++k) { /* seeds of layer d join it */
            uint32_t x = p->qb[k]; /* unless improved (then queued at its new layer) */
            if (dist[x] != d || queued(p, x)) continue;
            set_queued(p, x, 1);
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
            set_queued(p, x, 0);
            if (dist[x] != d) continue; /* improved since it was queued: already done */
            uint32_t L = fill_label(p, x);
            int nn = neighbours(p, x, nb);
            for (int j = 0; j < nn; ++j) {
                uint32_t y = nb[j];
                int dy = dist[y];
                if (d + 1 < dy || (d + 1 == dy && L < dynem__sh_label(p, y))) {
                    dist[y] = (uint8_t)(d + 1), dynem__sh_set_label(p, y, L);
                    seg_mark(p, y);
                    if (d + 1 < R && !queued(p, y)) {
                        set_queued(p, y, 1);
                        ring[tail] = y, tail = tail + 1 == total ? 0 : tail + 1, used++;
                    }
                }
            }
        }
    }
    while (used) { /* only seeds of layer ≥ R can remain: nothing to relax */
        set_queued(p, ring[head], 0);
        head = head + 1 == total ? 0 : head + 1, used--;
    }
}

static double max_abs_acc(const dynem_sh_projector* p)
{
    double m = 0.0;
    for (int i = 0; i < p->B * p->B; ++i)
        for (int ch = 0; ch < 3; ++ch) m = fmax(m, fabs(p->acc[i][ch]));
    return m;
}

/* The changed texels into their segments' masks (duplicates merge), the segments marked
 * dirty: random access to one bit per texel, the EM itself is read in order afterwards. */
static void mark_changed(dynem_sh_projector* p, const uint32_t* changed, size_t n)
{
    for (size_t i = 0; i < n; ++i) {
        uint32_t g = changed[i], v;
        size_t k = seg_of(p, g, &v);
        uint32_t j = (g - v * (uint32_t)p->W) & (SEG_W - 1);
        p->seg_mask[k * SEG_WORDS + (j >> 6)] |= (uint64_t)1 << (j & 63);
        p->seg_flag[k] |= SEG_DIRTY;
        p->rowflag[v] = 1;
    }
}

/* The changed texels' new states, segment by segment in memory order: the removed sources
 * go to p->list, the new ones to p->qa (*nins of them); the segments of sources that stay
 * sources are flagged recoloured (the caller lists texels it wrote: a listed source is
 * taken to have a new colour, or at a coarse level's inner projector a new fill colour).
 * Flagging only the sources that border a non-source (the only possible fill sources)
 * marks fewer segments on scattered recolours, but its four reads per texel cost more
 * than they save on real sequences (docs/SH.md). Returns the number of removals;
 * *recoloured: any. */
static size_t apply_states(dynem_sh_projector* p, const float* rgb, const uint8_t* known, size_t* nins,
                           int* recoloured)
{
    const int H = p->H, nseg = p->nseg;
    size_t nrem = 0, nin = 0;
    for (int v = 0; v < H; ++v) {
        if (!p->rowflag[v]) continue;
        for (int s = 0; s < nseg; ++s) {
            size_t k = (size_t)v * nseg + s;
            if (!(p->seg_flag[k] & SEG_DIRTY)) continue;
            int rec = 0;
            for (int w = 0; w < SEG_WORDS; ++w) {
                uint64_t m = p->seg_mask[k * SEG_WORDS + w];
                if (!m) continue;
                p->seg_mask[k * SEG_WORDS + w] = 0;
                uint32_t g0 = (uint32_t)((size_t)v * p->W + ((size_t)s << SEG_SHIFT) + 64 * (size_t)w);
                while (m) {
                    uint32_t g = g0 + (uint32_t)__builtin_ctzll(m);
                    m &= m - 1;
                    int src = is_source(rgb, known, g);
                    int was = p->dist[g] == 0; /* the fill map is exact up to the last update */
                    if (was && !src) p->list[nrem++] = g;
                    else if (!was && src) p->qa[nin++] = g;
                    rec |= was && src;
                }
            }
            if (rec) p->seg_flag[k] |= SEG_RECOLOURED, *recoloured = 1;
        }
    }
    *nins = nin;
    return nrem;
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
    int recoloured = 0;
    size_t nins;
    mark_changed(p, changed, n);
    size_t nrem = apply_states(p, rgb, known, &nins, &recoloured);
    if (p->radius > 0 && nrem + nins > (size_t)p->W * p->H / 8) {
        /* so many sources come or go (a first look at a new part of the scene) that the
         * separable fill of the whole EM and every segment re-evaluated beat the BFS
         * (demo: 600 k new sources, 32 ms against 12) */
        for (size_t i = 0; i < nrem; ++i) p->dist[p->list[i]] = UNREACHED;
        for (size_t i = 0; i < nins; ++i) p->dist[p->qa[i]] = 0;
        dynem__sh_fill_full(p);
        seg_flush(p, rgb, known, 1);
    } else {
        if (p->radius >= 0) {
            repair_fill(p, nrem, nins);
        } else {
            for (size_t i = 0; i < nrem; ++i) p->dist[p->list[i]] = UNREACHED;
            for (size_t i = 0; i < nins; ++i) p->dist[p->qa[i]] = 0;
        }
        if (p->radius > 0 && recoloured) seg_mark_dependents(p);
        else if (recoloured)
            for (size_t k = 0; k < (size_t)p->H * p->nseg; ++k) p->seg_flag[k] &= (uint8_t)~SEG_RECOLOURED;
        seg_flush(p, rgb, known, 0);
    }
    if (p->drift_bound > p->resync_drift * max_abs_acc(p)) {
        uint64_t resyncs = p->stats.resyncs + 1;
        dynem_status st = dynem__sh_project_full(p, rgb, known, coeffs);
        p->stats.resyncs = resyncs;
        return st;
    }
    return dynem__sh_write_coeffs(p, (const double (*)[3])p->acc, coeffs, fn);
}
