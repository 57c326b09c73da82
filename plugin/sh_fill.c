/* sh_fill.c — the missing-texel fill of the SH projection: the exact nearest-source map
 * (dist, label) of a whole EM, computed separably (row runs, then a forward and a
 * backward column sweep). sh_update.c repairs the same map in place. */
#include "dynem/sh.h"
#include "internal.h"
#include "sh_internal.h"
#include "fastpath.h"

#include <stdlib.h>
#include <string.h>

/* dist row: 0 for sources, UNREACHED otherwise; returns nonzero if any non-source. */
DYNEM__O3
static uint8_t init_dist_row(const uint8_t* restrict st, int n, uint8_t* restrict d)
{
    uint8_t any = 0;
    for (int i = 0; i < n; ++i) {
        uint8_t x = (uint8_t)(((st[i] & ST_MASK) != ST_SOURCE) * UNREACHED);
        d[i] = x;
        any |= x;
    }
    return any;
}

/* Non-source texels of run k = 1 … len between the sources at columns a and b = a + len + 1
 * (b may be ≥ W: the run wraps) of one row: horizontal distance min(k, len + 1 − k), the
 * nearer source, ties to the smaller column; only distances ≤ R are written. */
static void fill_run(uint8_t* d, int32_t* lab, int32_t base, int W, int a, int len, int R)
{
    int b = a + len + 1, ca = a, cb = b >= W ? b - W : b;
    int tie = ca < cb ? ca : cb;
    int k1 = len < R ? len : R; /* k ≤ R: near a (or b, in a short run) */
    int k2 = len + 1 - R > k1 + 1 ? len + 1 - R : k1 + 1;
    for (int k = 1; k <= len; ++k) {
        if (k == k1 + 1) {
            k = k2;
            if (k > len) break;
        }
        int dl = k, dr = len + 1 - k, col = a + k >= W ? a + k - W : a + k;
        d[col] = (uint8_t)(dl < dr ? dl : dr);
        lab[col] = base + (dl < dr ? ca : dr < dl ? cb : tie);
    }
}

/* One column step of the separable fill: row `to` takes (dist + 1, label) from row `from`
 * where that is lexicographically smaller. Sources (dist 0) have the implicit label of
 * their own index (from_base + u). 8 texels at a time (GCC vector extensions; groups of
 * sources are skipped). */
typedef uint32_t dynem__v8u __attribute__((vector_size(32)));
typedef uint8_t dynem__v8b __attribute__((vector_size(8)));
DYNEM__CLONES_V3 DYNEM__O3
static void fill_column_step(const uint8_t* restrict df, const int32_t* restrict lf, int32_t from_base,
                             uint8_t* restrict dt, int32_t* restrict lt, int W, int R)
{
    const dynem__v8u iota = {0, 1, 2, 3, 4, 5, 6, 7}, un = iota * 0 + UNREACHED, rv = iota * 0 + (uint32_t)R;
    int u = 0;
    for (; u + 8 <= W; u += 8) {
        uint64_t t8;
        memcpy(&t8, dt + u, 8);
        if (!t8) continue; /* eight sources */
        dynem__v8b db, tb;
        memcpy(&db, df + u, 8), memcpy(&tb, &t8, 8);
        dynem__v8u a = __builtin_convertvector(db, dynem__v8u), cur = __builtin_convertvector(tb, dynem__v8u);
        /* comparisons give all-ones lanes: select = (m & x) | (~m & y) */
        dynem__v8u m = (dynem__v8u)(a < rv), c = (m & (a + 1)) | (~m & un);
        dynem__v8u lower = (dynem__v8u)(c < cur), tie = (dynem__v8u)(c == cur) & (dynem__v8u)(c != un);
        dynem__v8u either = lower | tie;
        uint64_t any[4];
        memcpy(any, &either, 32);
        if (!(any[0] | any[1] | any[2] | any[3])) continue; /* nothing to improve: labels untouched */
        dynem__v8u lfv, ltv;
        memcpy(&lfv, lf + u, 32), memcpy(&ltv, lt + u, 32);
        m = (dynem__v8u)(a == 0);
        dynem__v8u lp = (m & (iota + (uint32_t)(from_base + u))) | (~m & lfv);
        dynem__v8u better = lower | (tie & (dynem__v8u)(lp < ltv));
        dynem__v8u nd = (better & c) | (~better & cur), nl = (better & lp) | (~better & ltv);
        dynem__v8b ndb = __builtin_convertvector(nd, dynem__v8b);
        memcpy(dt + u, &ndb, 8), memcpy(lt + u, &nl, 32);
    }
    for (; u < W; ++u) {
        int a = df[u], cur = dt[u];
        int c = a < R ? a + 1 : UNREACHED;
        int32_t lp = a == 0 ? from_base + u : lf[u], lc = lt[u];
        if (c < cur || (c == cur && c != UNREACHED && lp < lc)) dt[u] = (uint8_t)c, lt[u] = lp;
    }
}

/* First u ≥ from with d[u] != 0 (a non-source), or W. */
static int next_nonzero(const uint8_t* d, int from, int W)
{
    int u = from;
    for (; u + 8 <= W; u += 8) {
        uint64_t w;
        memcpy(&w, d + u, 8);
        if (w) return u + __builtin_ctzll(w) / 8;
    }
    for (; u < W; ++u)
        if (d[u]) return u;
    return W;
}

/* The fill of the whole EM: dist[g] = 4-connected distance to the nearest source (0 for
 * sources, UNREACHED beyond R), label[g] = that source's index, ties to the smallest.
 * Separable and exact for the metric |Δv| + min(|Δu|, W − |Δu|): first the nearest source
 * within each row (runs between consecutive sources, circular), then min over rows of
 * |Δv| + row distance by a forward and a backward sweep (each keeps the smaller label on
 * equal distance; a term that reaches a row through the wrong side is always strictly
 * longer than the direct one, so the ties are exact too). Rows without a non-source are
 * skipped (their dist is 0 and their labels implicit). */
/* Incremental projectors keep no states: their sources are the texels at dist 0. */
static uint8_t reset_dist_row(uint8_t* restrict d, int n)
{
    uint8_t any = 0;
    for (int i = 0; i < n; ++i) {
        uint8_t x = (uint8_t)((d[i] != 0) * UNREACHED);
        d[i] = x;
        any |= x;
    }
    return any;
}

/* lab16 rows to and from absolute labels (labels of texels outside (0, R] are junk both ways). */
static void decode_row(const dynem_sh_projector* p, int v, int32_t* out)
{
    for (int u = 0; u < p->W; ++u) out[u] = (int32_t)dynem__sh_label(p, (uint32_t)((size_t)v * p->W + u));
}

static void encode_row(dynem_sh_projector* p, int v, const int32_t* in)
{
    const uint8_t* d = p->dist + (size_t)v * p->W;
    for (int u = 0; u < p->W; ++u) {
        uint32_t g = (uint32_t)((size_t)v * p->W + u);
        if (d[u] != 0 && d[u] != UNREACHED) p->lab16[g] = dynem__sh_label_code(p, g, (uint32_t)in[u]);
    }
}

/* One column step (row `from` into row `to`) on whichever label store the projector has. */
static void column_step(dynem_sh_projector* p, int from, int to)
{
    size_t W = (size_t)p->W;
    uint8_t* dist = p->dist;
    if (!p->lab16) {
        fill_column_step(dist + from * W, p->label + from * W, (int32_t)(from * W), dist + to * W, p->label + to * W,
                         (int)W, p->radius);
        return;
    }
    int32_t *lf = p->labrow, *lt = p->labrow + W;
    decode_row(p, from, lf), decode_row(p, to, lt);
    fill_column_step(dist + from * W, lf, (int32_t)(from * W), dist + to * W, lt, (int)W, p->radius);
    encode_row(p, to, lt);
}

/* The fill of the whole EM: dist[g] = 4-connected distance to the nearest source (0 for
 * sources, UNREACHED beyond R), label[g] = that source's index, ties to the smallest.
 * Separable and exact for the metric |Δv| + min(|Δu|, W − |Δu|): first the nearest source
 * within each row (runs between consecutive sources, circular), then min over rows of
 * |Δv| + row distance by a forward and a backward sweep (each keeps the smaller label on
 * equal distance; a term that reaches a row through the wrong side is always strictly
 * longer than the direct one, so the ties are exact too). Rows without a non-source are
 * skipped (their dist is 0 and their labels implicit). The sources: p->state's, or for an
 * incremental projector the texels at dist 0. */
void dynem__sh_fill_full(dynem_sh_projector* p)
{
    int W = p->W, H = p->H, R = p->radius;
    uint8_t* dist = p->dist;
    uint8_t* need = p->rowflag;
    for (int v = 0; v < H; ++v)
        need[v] = (p->incremental ? reset_dist_row(dist + (size_t)v * W, W)
                                  : init_dist_row(p->state + (size_t)v * W, W, dist + (size_t)v * W)) != 0;
    if (R <= 0) return;
    for (int v = 0; v < H; ++v) {
        if (!need[v]) continue;
        uint8_t* d = dist + (size_t)v * W;
        int32_t* lab = p->lab16 ? p->labrow : p->label + (size_t)v * W;
        const uint8_t* z = memchr(d, 0, (size_t)W);
        if (!z) continue; /* no source in the row */
        int32_t base = (int32_t)((size_t)v * W);
        int first = (int)(z - d), pos = first;
        for (;;) { /* runs of non-sources: [s, b) after the source s − 1 */
            int s = next_nonzero(d, pos + 1, W);
            if (s >= W) { /* the last texel is a source: the wrap run is [0, first) */
                if (first > 0) fill_run(d, lab, base, W, W - 1, first, R);
                break;
            }
            z = memchr(d + s, 0, (size_t)(W - s));
            if (!z) { /* the run wraps: [s, W) + [0, first) */
                fill_run(d, lab, base, W, s - 1, W - s + first, R);
                break;
            }
            pos = (int)(z - d);
            fill_run(d, lab, base, W, s - 1, pos - s, R);
        }
        if (p->lab16) encode_row(p, v, lab);
    }
    for (int v = 1; v < H; ++v)
        if (need[v]) column_step(p, v - 1, v);
    for (int v = H - 2; v >= 0; --v)
        if (need[v]) column_step(p, v + 1, v);
}

dynem_status dynem__sh_ensure_fill_scratch(dynem_sh_projector* p)
{
    if (p->dist) return DYNEM_OK;
    size_t n = (size_t)p->W * p->H;
    int small = p->incremental && p->radius > 0 && p->radius <= 127; /* offsets fit int8 */
    int none = p->incremental && p->radius < 0;                      /* no fill, no labels */
    p->dist = malloc(n);
    if (small) {
        p->lab16 = calloc(n, sizeof *p->lab16);
        p->labrow = malloc(2 * (size_t)p->W * sizeof *p->labrow);
    } else if (!none) {
        p->label = malloc(n * sizeof *p->label);
    }
    if (p->incremental) { /* the queues of update() */
        p->qa = malloc(n * sizeof *p->qa);
        p->qb = malloc(n * sizeof *p->qb);
        p->queued = calloc((n + 63) / 64, sizeof *p->queued);
    }
    int labels_ok = none || (small ? p->lab16 && p->labrow : p->label != NULL);
    if (!p->dist || !labels_ok || (p->incremental && (!p->qa || !p->qb || !p->queued))) {
        free(p->dist), free(p->label), free(p->lab16), free(p->labrow), free(p->qa), free(p->qb), free(p->queued);
        p->dist = NULL, p->label = NULL, p->lab16 = NULL, p->labrow = NULL, p->qa = p->qb = NULL, p->queued = NULL;
        return dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_sh_projector: out of memory (fill scratch)");
    }
    return DYNEM_OK;
}
