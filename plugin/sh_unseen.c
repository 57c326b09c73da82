/* sh_unseen.c — the light of the directions no source covers (sh.h, dynem_sh_unseen).
 * At a coarse level the inner (cell) projector applies the policy, a cell's uncovered
 * fraction counting as unseen: exact up to the level's cell-centre approximation.
 *
 * Why an additive term: the skipped texels of one row all take one colour c_v, so their
 * contribution to the coefficients is c_v × (the row's weights × Σ over its skipped texels
 * of the column factors) — the same separable form as the projection itself. The
 * projection keeps, per row, the used-colour sum of its covered texels and the column
 * factor sums of its skipped ones (an incremental projector per segment, so an update
 * refreshes only its dirty rows); the policy's colours and the term are computed as the
 * coefficients are written: O(H + rows with skipped texels × B²), however the EM changed.
 * The result equals projecting the EM with every skipped texel painted in its policy
 * colour (dynem__sh_project_reference_policy does exactly that, texel by texel). */
#include "dynem/sh.h"
#include "internal.h"
#include "sh_internal.h"
#include "fastpath.h"

#include <string.h>

static const char* const unseen_names[] = {"default", "zero", "scale", "hemisphere", "latitude"};

const char* dynem_sh_unseen_name(dynem_sh_unseen u)
{
    return (unsigned)u < sizeof unseen_names / sizeof *unseen_names ? unseen_names[u] : NULL;
}

dynem_status dynem_sh_unseen_parse(const char* name, dynem_sh_unseen* out)
{
    if (!name || !out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_sh_unseen_parse: NULL argument");
    for (size_t i = 0; i < sizeof unseen_names / sizeof *unseen_names; ++i)
        if (!strcmp(name, unseen_names[i])) {
            *out = (dynem_sh_unseen)i;
            return DYNEM_OK;
        }
    return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT,
                       "unseen policy \"%s\" is not one of default, zero, scale, hemisphere, latitude", name);
}

/* A row counts as covered above this many texels' worth (counts are whole at level 1; a
 * coarse level's cells count by their covered fraction). */
#define COVERED_MIN 1e-6

/* 2v + 1 ≤ H: the row's centre is at or above the horizon (θ ≤ π/2). */
static int upper_row(int v, int H) { return 2 * v + 1 <= H; }

void dynem__sh_unseen_row_colours(dynem_sh_unseen policy, int W, int H, const double* solid,
                                  const double (*seen)[3], const double* unseen_n, size_t unseen_stride,
                                  int32_t* near, double (*out)[3])
{
    double sum[3][3] = {{0}}, sa[3] = {0}; /* upper, lower, all: Σ solid × colour, Σ solid */
    memset(out, 0, sizeof(double) * 3 * (size_t)H);
    for (int v = 0; v < H; ++v) {
        double n = W - unseen_n[(size_t)v * unseen_stride];
        if (!(n > COVERED_MIN)) continue;
        int g = upper_row(v, H) ? 0 : 1;
        for (int ch = 0; ch < 3; ++ch) sum[g][ch] += solid[v] * seen[v][ch];
        sa[g] += solid[v] * n;
    }
    for (int ch = 0; ch < 3; ++ch) sum[2][ch] = sum[0][ch] + sum[1][ch];
    sa[2] = sa[0] + sa[1];
    if (!(sa[2] > 0.0)) return; /* nothing covered: nothing to extend */
    if (policy == DYNEM_SH_UNSEEN_SCALE || policy == DYNEM_SH_UNSEEN_HEMISPHERE) {
        for (int v = 0; v < H; ++v) {
            int g = policy == DYNEM_SH_UNSEEN_SCALE ? 2 : upper_row(v, H) ? 0 : 1;
            if (!(sa[g] > 0.0)) g = 2; /* a hemisphere never seen takes the seen mean */
            for (int ch = 0; ch < 3; ++ch) out[v][ch] = sum[g][ch] / sa[g];
        }
        return;
    }
    if (policy != DYNEM_SH_UNSEEN_LATITUDE) return;
    /* the row's own covered mean; a row with none takes the nearest row that has one (the
     * mean of the two when a row above and one below are as near) */
    int last = -1;
    for (int v = 0; v < H; ++v) {
        if (W - unseen_n[(size_t)v * unseen_stride] > COVERED_MIN) last = v;
        near[v] = last;
    }
    int next = -1;
    for (int v = H - 1; v >= 0; --v) {
        double n = W - unseen_n[(size_t)v * unseen_stride];
        if (n > COVERED_MIN) {
            next = v;
            for (int ch = 0; ch < 3; ++ch) out[v][ch] = seen[v][ch] / n;
            continue;
        }
        int a = near[v], b = next; /* a < v < b, either may be missing (-1) */
        int use_a = a >= 0 && (b < 0 || v - a <= b - v), use_b = b >= 0 && (a < 0 || b - v <= v - a);
        double na = use_a ? W - unseen_n[(size_t)a * unseen_stride] : 1.0;
        double nb = use_b ? W - unseen_n[(size_t)b * unseen_stride] : 1.0;
        for (int ch = 0; ch < 3; ++ch) {
            double ca = use_a ? seen[a][ch] / na : 0.0, cb = use_b ? seen[b][ch] / nb : 0.0;
            out[v][ch] = use_a && use_b ? 0.5 * (ca + cb) : ca + cb;
        }
    }
}

/* Row v's skipped texels' basis sums: Y[lm] = the row's weight of (l, |m|) × U[factor of m],
 * so the row's term is Y ⊗ its colour (kept until the row's skipped set changes). */
static void row_basis(const dynem_sh_projector* p, int v, double* Y)
{
    const double* w = p->roww + (size_t)v * p->B * p->B;
    const double* U = p->row_unseen + (size_t)v * p->nf;
    for (int l = 0; l < p->B; ++l)
        for (int m = -l; m <= l; ++m) Y[l * (l + 1) + m] = w[l * (l + 1) + abs(m)] * U[trig_index(m)];
}

void dynem__sh_unseen_add(dynem_sh_projector* p, double (*acc)[3])
{
    /* (a coarse level's partly covered cells are unseen in part without a skipped cell) */
    if (p->unseen == DYNEM_SH_UNSEEN_ZERO || (!p->stats.skipped && !p->weight) || !p->row_seen) return;
    const int H = p->H, nf = p->nf, n = p->B * p->B;
    dynem__sh_unseen_row_colours(p->unseen, p->W, H, p->solid, (const double(*)[3])p->row_seen, p->row_unseen,
                                 (size_t)nf, p->row_near, (double(*)[3])p->row_colour);
    for (int v = 0; v < H; ++v) {
        const double* c = p->row_colour + 3 * (size_t)v;
        if (!(p->row_unseen[(size_t)v * nf] > COVERED_MIN) || (c[0] == 0.0 && c[1] == 0.0 && c[2] == 0.0)) continue;
        double* Y = p->row_basis + (size_t)v * n;
        if (p->row_changed[v]) row_basis(p, v, Y), p->row_changed[v] = 0;
        const double c0 = c[0], c1 = c[1], c2 = c[2];
        for (int i = 0; i < n; ++i) acc[i][0] += Y[i] * c0, acc[i][1] += Y[i] * c1, acc[i][2] += Y[i] * c2;
    }
}

/* Σ x[i] · t[i] over n terms: float lanes of 8 within blocks of 128, double across (the
 * projection's own rounding scheme, vectorised). */
DYNEM__CLONES_V3 DYNEM__O3_CONTRACT_FAST
static double dot(const float* restrict x, const float* restrict t, int n)
{
    DYNEM__CONTRACT_FAST_HERE
    double sum = 0.0;
    for (int i0 = 0; i0 < n; i0 += 128) {
        int end = i0 + 128 < n ? i0 + 128 : n, i = i0;
        float a[8] = {0, 0, 0, 0, 0, 0, 0, 0};
        for (; i + 8 <= end; i += 8)
            for (int j = 0; j < 8; ++j) a[j] += x[i + j] * t[i + j];
        for (; i < end; ++i) a[0] += x[i] * t[i];
        sum += (double)a[0] + a[1] + a[2] + a[3] + a[4] + a[5] + a[6] + a[7];
    }
    return sum;
}

/* A non-incremental full projection: each incomplete row's unseen share per texel
 * (p->state: 1 for a skipped texel; a coarse level's filled cell 1 − its weight, as
 * weighted_segment counts it) as a mask, folded at the mirror columns (cos mφ is even,
 * sin mφ odd about the row's middle: the projection's tcos / tsin tables over half the row). */
void dynem__sh_unseen_rows_full(dynem_sh_projector* p)
{
    const int W = p->W, H = p->H, nf = p->nf, half = p->half;
    float* mask = p->scratch;
    float *P = p->pm, *M = p->pm + half;
    memset(p->row_unseen, 0, sizeof(double) * (size_t)nf * H);
    memset(p->row_changed, 1, (size_t)H);
    for (int v = 0; v < H; ++v) {
        if (p->row_ok[v]) continue;
        const uint8_t* st = p->state + (size_t)v * W;
        const float* wt = p->weight ? p->weight + (size_t)v * W : NULL;
        int any = 0;
        for (int u = 0; u < W; ++u) {
            int s = st[u] & ST_MASK;
            mask[u] = s == ST_SKIPPED ? 1.0f : s == ST_FILLED && wt ? 1.0f - wt[u] : 0.0f;
            any |= mask[u] != 0.0f;
        }
        if (!any) continue;
        for (int u = 0; u < W / 2; ++u) P[u] = mask[u] + mask[W - 1 - u], M[u] = mask[u] - mask[W - 1 - u];
        if (W & 1) P[half - 1] = mask[half - 1], M[half - 1] = 0.0f;
        double* U = p->row_unseen + (size_t)v * nf;
        U[0] = dot(P, p->tcos, half);
        for (int m = 1; m < p->B; ++m) {
            U[2 * m - 1] = dot(P, p->tcos + (size_t)m * half, half);
            U[2 * m] = dot(M, p->tsin + (size_t)(m - 1) * half, half);
        }
    }
}

/* A coarse level's inner projector: a filled cell is covered by its weight (covered
 * fraction) only, the rest of it is unseen too, and the weights change without the skipped
 * set changing: the segment's unseen sums are recomputed from its texels (seg_unseen). */
static void weighted_segment(dynem_sh_projector* p, int v, int s)
{
    const int nf = p->nf, u0 = s << SEG_SHIFT, n = p->W - u0 < SEG_W ? p->W - u0 : SEG_W;
    const size_t k = (size_t)v * p->nseg + s, g0 = (size_t)v * p->W + u0, fw = (size_t)p->nseg * SEG_W;
    float* out = p->seg_unseen + k * nf;
    double* U = p->row_unseen + (size_t)v * nf;
    const uint8_t* dist = p->dist + g0;
    float mask[SEG_W];
    for (int j = 0; j < SEG_W; ++j) {
        int d = j < n ? dist[j] : 0;
        mask[j] = d == 0 ? 0.0f : d > p->radius ? 1.0f : 1.0f - p->weight[g0 + j];
    }
    for (int f = 0; f < nf; ++f) {
        float nv = (float)dot(mask, p->ftrig + (size_t)f * fw + u0, SEG_W);
        U[f] += (double)nv - (double)out[f], out[f] = nv; /* the row's sum follows its segments' */
    }
}

/* U += sign × Σ over the texels base + j (bit j of x) of their column factors, a run of
 * set bits at a time: prefix[b] − prefix[a]. */
static void add_runs(const dynem_sh_projector* p, double* U, int base, uint64_t x, double sign)
{
    const int nf = p->nf;
    while (x) {
        int a = __builtin_ctzll(x);
        uint64_t rest = ~(x >> a); /* zero when the run reaches bit 63 */
        int len = rest ? __builtin_ctzll(rest) : 64 - a;
        const double* pa = p->trig_prefix + (size_t)(base + a) * nf;
        const double* pb = p->trig_prefix + (size_t)(base + a + len) * nf;
        for (int f = 0; f < nf; ++f) U[f] += sign * (pb[f] - pa[f]);
        x = a + len < 64 ? x & ~((((uint64_t)1 << len) - 1) << a) : x & (((uint64_t)1 << a) - 1);
    }
}

/* The segment's skipped texels as bits (bit j = texel j): none, all, or from the fill map
 * (the partly seen segments of the coverage's edge only). */
static void skip_bits(const dynem_sh_projector* p, int v, int s, int skipped, uint64_t bits[SEG_WORDS])
{
    const int u0 = s << SEG_SHIFT, n = p->W - u0 < SEG_W ? p->W - u0 : SEG_W;
    for (int w = 0; w < SEG_WORDS; ++w) {
        int m = n - 64 * w; /* texels of this word */
        bits[w] = !skipped || m <= 0 ? 0 : m >= 64 ? ~(uint64_t)0 : ((uint64_t)1 << m) - 1;
    }
    if (!skipped || skipped == n) return;
    const uint8_t* dist = p->dist + (size_t)v * p->W + u0;
    const int R = p->radius < 0 ? 0 : p->radius; /* no fill: every non-source is skipped */
    for (int w = 0; w < SEG_WORDS; ++w) {
        uint64_t b = 0;
        for (int j = 0; j < 64 && 64 * w + j < n; ++j) b |= (uint64_t)(dist[64 * w + j] > R) << j;
        bits[w] = b;
    }
}

void dynem__sh_unseen_segment(dynem_sh_projector* p, int v, int s, int sources, int filled)
{
    const size_t k = (size_t)v * p->nseg + s;
    const int n = p->W - (s << SEG_SHIFT) < SEG_W ? p->W - (s << SEG_SHIFT) : SEG_W;
    uint64_t* old = p->seg_skip + k * SEG_WORDS, skip[SEG_WORDS];
    skip_bits(p, v, s, n - sources - filled, skip);
    if (p->seg_unseen) {
        /* (its sums are ≥ 0 per texel: a zero count before means nothing to remove) */
        if (filled || skip[0] || skip[1] || p->seg_unseen[k * p->nf] != 0.0f) weighted_segment(p, v, s);
        old[0] = skip[0], old[1] = skip[1];
        p->row_changed[v] = 1;
        return;
    }
    /* the exact path: the row's sums change by the factors of the texels that became or
     * stopped being skipped (most re-evaluated segments were only recoloured: none), a run
     * of them at a time from the prefix sums (coverage grows in runs) */
    const int u0 = s << SEG_SHIFT;
    double* U = p->row_unseen + (size_t)v * p->nf;
    for (int w = 0; w < SEG_WORDS; ++w) {
        uint64_t added = skip[w] & ~old[w], removed = old[w] & ~skip[w];
        if (!(added | removed)) continue;
        p->row_changed[v] = 1;
        add_runs(p, U, u0 + 64 * w, added, 1.0);
        add_runs(p, U, u0 + 64 * w, removed, -1.0);
        old[w] = skip[w];
    }
}
