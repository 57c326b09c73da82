/* sh_project.c — SH projection of a lat-long EM: separable fast path, missing-texel fill,
 * incremental update, and a direct double-precision reference.
 *
 * Why separable: the EM's rows are latitude circles of the SH polar axis (+Y), so every
 * basis function factors into a row weight (normalised Legendre × sin^m θ × solid angle,
 * precomputed in double) and a column factor (cos mφ or sin mφ, precomputed). A full
 * projection is then 2B−1 dot products per row plus B² multiply-adds per row.
 *
 * Speed: each row is read once from memory (prefetched during the previous row's
 * arithmetic), de-interleaved into R, G, B planes while validated, and summed against
 * three column factors at a time (9 float8 accumulators, FMA where the CPU has it).
 *
 * Accuracy: the per-row dot products run in float over blocks of 128 texels (8 lanes
 * per sum, so 16 terms per lane) and are added to per-lane double accumulators per
 * block, so the rounding error is O(16 ε_f) per block instead of O(W·H ε_f) for one
 * float sum; everything after the row sums is double.
 *
 * Missing texels: the full projection computes the exact nearest-source map (dist,
 * label) separably (fill_full: row runs, then a forward and a backward column sweep);
 * an incremental projector keeps that map and update() repairs it in place (raise the
 * cells of removed sources, lower from new sources and the cleared cells' borders,
 * refresh recoloured sources' cells), so an update costs what actually changed, not the
 * bounding box of the changes. Both give the same map as a BFS from scratch. */
#include "dynem/sh.h"
#include "internal.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define PI_D 3.14159265358979323846
#define UNREACHED 255

enum { ST_SKIPPED = 0, ST_SOURCE = 1, ST_FILLED = 2, ST_MASK = 3, ST_INVALID = 4, ST_PENDING = 8 };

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
    int32_t* label;
    uint32_t *qa, *qb;
    uint8_t* state;   /* per texel: ST_* */
    uint8_t* row_ok;  /* H */
    uint8_t* rowflag; /* H: fill scratch */
    float* scratch;   /* 3W */
    /* incremental state */
    float* used;      /* W*H*3: the colour each texel contributed */
    uint32_t* list;   /* W*H: texels to refresh in update() */
    uint32_t* rowcnt; /* H: texels marked ST_LISTED per row */
    uint64_t divm;    /* g / W = (g · divm) >> divk */
    int divk;
    int has_state;
    double acc[DYNEM_SH_MAX_COEFFS][3];
    double drift_bound;
    dynem_sh_stats stats;
};

static int trig_index(int m) { return m == 0 ? 0 : m > 0 ? 2 * m - 1 : -2 * m; }

static int texel_valid(const float* c)
{
    /* NaN fails both comparisons; +Inf fails the second. */
    return c[0] >= 0.0f && c[0] <= FLT_MAX && c[1] >= 0.0f && c[1] <= FLT_MAX && c[2] >= 0.0f && c[2] <= FLT_MAX;
}

static int row_all_valid(const float* r, int n3)
{
    int ok = 1;
    for (int i = 0; i < n3; ++i) ok &= (r[i] >= 0.0f) & (r[i] <= FLT_MAX);
    return ok;
}

static int row_all_known(const uint8_t* k, int w)
{
    int ok = 1;
    for (int i = 0; i < w; ++i) ok &= k[i] != 0;
    return ok;
}

/* ---- geometry tables ---------------------------------------------------------------- */

static double row_solid_angle(int W, int H, int v)
{
    /* cos θ0 − cos θ1 = 2 sin θc sin(Δθ/2): no cancellation near the poles. */
    double tc = PI_D * (v + 0.5) / H;
    return (2.0 * PI_D / W) * 2.0 * sin(tc) * sin(PI_D / (2.0 * H));
}

static void row_weights(int B, int W, int H, int v, double* out)
{
    double tc = PI_D * (v + 0.5) / H;
    double dir[3] = {0.0, cos(tc), sin(tc)};
    dynem_sh_eval_basis_d(B, dir, out);
    double w = row_solid_angle(W, H, v);
    for (int i = 0; i < B * B; ++i) out[i] *= w;
}

static void column_factors(int nf, int W, int u, double* out)
{
    double phi = 2.0 * PI_D * (u + 0.5) / W;
    out[0] = 1.0;
    for (int f = 1; f < nf; f += 2) {
        int m = (f + 1) / 2;
        out[f] = cos(m * phi);
        out[f + 1] = sin(m * phi);
    }
}

/* ---- missing-texel fill --------------------------------------------------------------- */

/* dist row: 0 for sources, UNREACHED otherwise; returns nonzero if any non-source. */
#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
__attribute__((optimize("O3")))
#endif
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
#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
__attribute__((target_clones("arch=x86-64-v3", "default"), optimize("O3")))
#endif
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
static void fill_full(dynem_sh_projector* p)
{
    int W = p->W, H = p->H, R = p->radius;
    uint8_t* dist = p->dist;
    int32_t* label = p->label;
    uint8_t* need = p->rowflag;
    for (int v = 0; v < H; ++v)
        need[v] = init_dist_row(p->state + (size_t)v * W, W, dist + (size_t)v * W) != 0;
    if (R <= 0) return;
    for (int v = 0; v < H; ++v) {
        if (!need[v]) continue;
        uint8_t* d = dist + (size_t)v * W;
        int32_t* lab = label + (size_t)v * W;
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
    }
    for (int v = 1; v < H; ++v)
        if (need[v])
            fill_column_step(dist + (size_t)(v - 1) * W, label + (size_t)(v - 1) * W, (int32_t)((size_t)(v - 1) * W),
                             dist + (size_t)v * W, label + (size_t)v * W, W, R);
    for (int v = H - 2; v >= 0; --v)
        if (need[v])
            fill_column_step(dist + (size_t)(v + 1) * W, label + (size_t)(v + 1) * W, (int32_t)((size_t)(v + 1) * W),
                             dist + (size_t)v * W, label + (size_t)v * W, W, R);
}

static dynem_status ensure_fill_scratch(dynem_sh_projector* p)
{
    if (p->dist) return DYNEM_OK;
    size_t n = (size_t)p->W * p->H;
    p->dist = malloc(n);
    p->label = malloc(n * sizeof *p->label);
    if (p->incremental) { /* the queues of update() */
        p->qa = malloc(n * sizeof *p->qa);
        p->qb = malloc(n * sizeof *p->qb);
    }
    if (!p->dist || !p->label || (p->incremental && (!p->qa || !p->qb))) {
        free(p->dist), free(p->label), free(p->qa), free(p->qb);
        p->dist = NULL, p->label = NULL, p->qa = p->qb = NULL;
        return dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_sh_projector: out of memory (fill scratch)");
    }
    return DYNEM_OK;
}

/* ---- the separable kernel ------------------------------------------------------------ */

/* S[f][ch] = Σ_u plane_ch[u] · factor_f(u): three factors at a time (9 float8
 * accumulators + 3 data + 1 factor vector fit the 16 AVX registers), float within
 * 128-texel blocks, double across blocks. */
#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
__attribute__((target_clones("arch=x86-64-v3", "default"), optimize("O3", "fp-contract=fast")))
#endif
static void row_sums(const float* restrict planes, const float* restrict trig, int W, int nf3, double (*restrict S)[3])
{
    /* here W is the plane length: the R, G, B planes are consecutive, W floats each */
    const float* restrict R = planes;
    const float* restrict G = planes + W;
    const float* restrict Bl = planes + 2 * W;
    for (int g = 0; g < nf3; g += 3) {
        const float* restrict t0 = trig + (size_t)g * W;
        const float* restrict t1 = t0 + W;
        const float* restrict t2 = t1 + W;
        double d[9][8] = {{0}}; /* per-lane double sums across blocks (vector adds) */
        for (int i0 = 0; i0 < W; i0 += 128) {
            int end = i0 + 128 < W ? i0 + 128 : W;
            float a[9][8] = {{0}};
            int u = i0;
            for (; u + 8 <= end; u += 8)
                for (int j = 0; j < 8; ++j) {
                    float r = R[u + j], gg = G[u + j], b = Bl[u + j];
                    float c0 = t0[u + j], c1 = t1[u + j], c2 = t2[u + j];
                    a[0][j] += r * c0, a[1][j] += gg * c0, a[2][j] += b * c0;
                    a[3][j] += r * c1, a[4][j] += gg * c1, a[5][j] += b * c1;
                    a[6][j] += r * c2, a[7][j] += gg * c2, a[8][j] += b * c2;
                }
            for (; u < end; ++u) {
                a[0][0] += R[u] * t0[u], a[1][0] += G[u] * t0[u], a[2][0] += Bl[u] * t0[u];
                a[3][0] += R[u] * t1[u], a[4][0] += G[u] * t1[u], a[5][0] += Bl[u] * t1[u];
                a[6][0] += R[u] * t2[u], a[7][0] += G[u] * t2[u], a[8][0] += Bl[u] * t2[u];
            }
            for (int k = 0; k < 9; ++k)
                for (int j = 0; j < 8; ++j) d[k][j] += a[k][j];
        }
        for (int k = 0; k < 9; ++k) {
            double s = 0.0;
            for (int j = 0; j < 8; ++j) s += d[k][j];
            S[g + k / 3][k % 3] = s;
        }
    }
}

#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
__attribute__((target_clones("arch=x86-64-v3", "default"), optimize("O3", "fp-contract=fast")))
#endif
static int deinterleave(const float* restrict r, int W, float* restrict planes, const float* next)
{
    int ok = 1; /* every value finite and >= 0 (NaN fails both tests) */
    for (int u0 = 0; u0 < W; u0 += 64) {
        /* spread the next row's prefetches over this row (a burst would stall) */
        if (next)
            for (int k = 0; k < 192 && 3 * u0 + k < 3 * W; k += 16) __builtin_prefetch(next + 3 * u0 + k, 0, 3);
        int end = u0 + 64 < W ? u0 + 64 : W;
        for (int u = u0; u < end; ++u) {
            float a = r[3 * u], b = r[3 * u + 1], c = r[3 * u + 2];
            planes[u] = a, planes[W + u] = b, planes[2 * W + u] = c;
            ok &= (a >= 0.0f) & (a <= FLT_MAX) & (b >= 0.0f) & (b <= FLT_MAX) & (c >= 0.0f) & (c <= FLT_MAX);
        }
    }
    return ok;
}

/* cos mφ is even and sin mφ odd under u ↔ W−1−u (φ ↔ 2π − φ): sums and differences of
 * mirrored columns halve the multiply-adds. An odd W's middle column (φ = π) is its own
 * mirror: P = x, M = 0. */
#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
__attribute__((target_clones("arch=x86-64-v3", "default"), optimize("O3")))
#endif
static void mirror(const float* restrict planes, int W, int half, float* restrict pm)
{
    for (int ch = 0; ch < 3; ++ch) {
        const float* restrict x = planes + (size_t)ch * W;
        float* restrict P = pm + (size_t)ch * half;
        float* restrict M = pm + (size_t)(3 + ch) * half;
        for (int u = 0; u < W / 2; ++u) P[u] = x[u] + x[W - 1 - u], M[u] = x[u] - x[W - 1 - u];
        if (W & 1) P[half - 1] = x[half - 1], M[half - 1] = 0.0f;
    }
}

/* Adds the de-interleaved row in p->planes (row v) to acc. */
static void add_planes(const dynem_sh_projector* p, int v, double (*acc)[3])
{
    double S[2 * DYNEM_SH_MAX_BANDS + 2][3], Sc[DYNEM_SH_MAX_BANDS + 2][3], Ss[DYNEM_SH_MAX_BANDS + 2][3];
    mirror(p->planes, p->W, p->half, p->pm);
    row_sums(p->pm, p->tcos, p->half, p->nc3, Sc);
    if (p->ns3) row_sums(p->pm + 3 * (size_t)p->half, p->tsin, p->half, p->ns3, Ss);
    for (int ch = 0; ch < 3; ++ch) {
        S[0][ch] = Sc[0][ch];
        for (int m = 1; m < p->B; ++m) S[2 * m - 1][ch] = Sc[m][ch], S[2 * m][ch] = Ss[m - 1][ch];
    }
    const double* w = p->roww + (size_t)v * p->B * p->B;
    for (int l = 0; l < p->B; ++l)
        for (int m = -l; m <= l; ++m) {
            int c = l * (l + 1);
            double wl = w[c + abs(m)];
            const double* s = S[trig_index(m)];
            acc[c + m][0] += wl * s[0], acc[c + m][1] += wl * s[1], acc[c + m][2] += wl * s[2];
        }
}

static int add_row(const dynem_sh_projector* p, int v, const float* r, double (*acc)[3], int require_valid)
{
    if (!deinterleave(r, p->W, p->planes, NULL) && require_valid) return 0;
    add_planes(p, v, acc);
    return 1;
}

/* ---- create / destroy ----------------------------------------------------------------- */

dynem_status dynem_sh_projector_create(const dynem_sh_projector_desc* desc, dynem_sh_projector** out)
{
    const char* fn = "dynem_sh_projector_create";
    if (!out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: out is NULL", fn);
    *out = NULL;
    if (!desc) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: desc is NULL", fn);
    dynem_sh_projector_desc d;
    dynem_status st = dynem__read_desc(NULL, &d, sizeof d, desc, "dynem_sh_projector_desc");
    if (st) return st;
    if (d.width < 1 || d.height < 1 || d.width > 65536 || d.height > 65536 ||
        (uint64_t)d.width * (uint64_t)d.height > (1u << 28))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: EM size %dx%d outside [1, 65536]² / 2^28 texels", fn,
                           d.width, d.height);
    int B = d.bands ? d.bands : 5;
    if (B < 1 || B > DYNEM_SH_MAX_BANDS)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: bands %d outside [1, %d]", fn, d.bands,
                           DYNEM_SH_MAX_BANDS);
    if (d.fill_radius > 254)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: fill_radius %d > 254", fn, d.fill_radius);
    if (d.resync_interval < 0 || !(d.resync_drift >= 0.0))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: negative or NaN resync settings", fn);

    dynem_sh_projector* p = calloc(1, sizeof *p);
    if (!p) return dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    p->W = d.width, p->H = d.height, p->B = B, p->nf = 2 * B - 1;
    p->radius = d.fill_radius == 0 ? 50 : d.fill_radius;
    p->incremental = d.incremental != 0;
    p->resync_interval = d.resync_interval ? d.resync_interval : 1000;
    p->resync_drift = d.resync_drift > 0 ? d.resync_drift : 1e-9;
    size_t W = (size_t)p->W, H = (size_t)p->H, n = W * H;
    p->half = (p->W + 1) / 2;
    p->nc3 = (B + 2) / 3 * 3, p->ns3 = (B - 1 + 2) / 3 * 3;
    p->tcos = calloc((size_t)p->nc3 * p->half, sizeof(float));
    p->tsin = calloc((size_t)(p->ns3 ? p->ns3 : 1) * p->half, sizeof(float));
    p->planes = malloc(3 * W * sizeof(float));
    p->pm = malloc(6 * (size_t)p->half * sizeof(float));
    p->trig = malloc((size_t)p->nf * W * sizeof(double));
    p->roww = malloc(H * B * B * sizeof(double));
    p->solid = malloc(H * sizeof(double));
    p->row_ok = malloc(H);
    p->rowflag = malloc(H);
    p->scratch = malloc(3 * W * sizeof(float));
    p->state = malloc(n);
    int bad = !p->tcos || !p->tsin || !p->pm || !p->planes || !p->rowflag || !p->trig || !p->roww || !p->solid ||
              !p->row_ok || !p->scratch || !p->state;
    if (!bad && p->incremental) {
        p->used = malloc(3 * n * sizeof(float));
        p->list = malloc(n * sizeof *p->list);
        p->rowcnt = calloc(H, sizeof *p->rowcnt);
        bad = !p->used || !p->list || !p->rowcnt || ensure_fill_scratch(p) != DYNEM_OK;
    }
    if (bad) {
        dynem_sh_projector_destroy(p);
        return dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory for a %dx%d EM", fn, p->W, p->H);
    }
    /* W ≤ 2^L, k = 29 + L, m = ⌊2^k / W⌋ + 1 = (2^k + e) / W with 0 < e ≤ W: for g < 2^28,
     * g·e < 2^(28+L) < 2^k, so ⌊g·m / 2^k⌋ = ⌊g / W⌋, and g·m < 2^58 */
    int L = 0;
    while ((1u << L) < (unsigned)p->W) L++;
    p->divk = 29 + L, p->divm = ((uint64_t)1 << p->divk) / (uint64_t)p->W + 1;
    for (int u = 0; u < p->W; ++u) {
        double* t = p->trig + (size_t)u * p->nf;
        column_factors(p->nf, p->W, u, t);
        for (int f = 0; f < p->nf; ++f)
            if (u < p->half) {
                if (f == 0) p->tcos[u] = (float)t[0];
                else if (f & 1) p->tcos[(size_t)((f + 1) / 2) * p->half + u] = (float)t[f];
                else p->tsin[(size_t)(f / 2 - 1) * p->half + u] = (float)t[f];
            }
    }
    for (int v = 0; v < p->H; ++v) {
        double* w = p->roww + (size_t)v * B * B;
        row_weights(B, p->W, p->H, v, w);
        p->solid[v] = row_solid_angle(p->W, p->H, v);
        for (int i = 0; i < B * B; ++i) p->wmax = fmax(p->wmax, fabs(w[i]));
    }
    *out = p;
    return DYNEM_OK;
}

void dynem_sh_projector_destroy(dynem_sh_projector* p)
{
    if (!p) return;
    free(p->tcos), free(p->tsin), free(p->pm), free(p->planes), free(p->trig), free(p->roww), free(p->solid);
    free(p->row_ok), free(p->rowflag), free(p->scratch), free(p->state), free(p->used);
    free(p->list), free(p->rowcnt);
    free(p->dist), free(p->label), free(p->qa), free(p->qb);
    free(p);
}

/* ---- full projection ------------------------------------------------------------------ */

static int is_source(const float* rgb, const uint8_t* known, size_t i, int* invalid)
{
    if (known && !known[i]) return *invalid = 0, 0;
    int ok = texel_valid(rgb + 3 * i);
    *invalid = !ok;
    return ok;
}

/* Writes the used colour of every texel of row v into out (3W floats) from the fill
 * labels, and counts. */
static void build_row(dynem_sh_projector* p, const float* rgb, int v, float* out, dynem_sh_stats* s)
{
    size_t W = (size_t)p->W;
    memcpy(out, rgb + 3 * (size_t)v * W, 3 * W * sizeof(float)); /* sources keep their colour */
    uint64_t sources = 0, filled = 0, skipped = 0, invalid = 0;
    const uint8_t* srow = p->state + (size_t)v * W;
    for (size_t u = 0; u < W; ++u) {
        if ((u & 7) == 0 && u + 8 <= W) { /* eight sources at once */
            uint64_t w;
            memcpy(&w, srow + u, 8);
            if (w == 0x0101010101010101ull * ST_SOURCE) {
                sources += 8, u += 7;
                continue;
            }
        }
        size_t g = v * W + u;
        uint8_t st = p->state[g];
        invalid += (st & ST_INVALID) != 0;
        if ((st & ST_MASK) == ST_SOURCE) {
            sources++;
            continue;
        }
        if (p->radius >= 0 && p->dist[g] != UNREACHED && p->dist[g] <= p->radius) {
            const float* c = rgb + 3 * (size_t)p->label[g];
            out[3 * u] = c[0], out[3 * u + 1] = c[1], out[3 * u + 2] = c[2];
            p->state[g] = (st & ST_INVALID) | ST_FILLED;
            filled++;
        } else {
            out[3 * u] = out[3 * u + 1] = out[3 * u + 2] = 0.0f;
            p->state[g] = st & ST_INVALID;
            skipped++;
        }
    }
    s->sources += sources, s->filled += filled, s->skipped += skipped, s->invalid += invalid;
    s->covered_solid_angle += p->solid[v] * (double)(sources + filled);
}

/* Writes the float coefficients, or fails with DYNEM_ERROR_OVERFLOW (nothing written, the
 * incremental state dropped) when one is beyond the float range: radiance above
 * DYNEM_SH_MAX_RADIANCE can overflow the float row sums or the float result. */
static dynem_status write_coeffs(dynem_sh_projector* p, const double (*acc)[3], float (*coeffs)[3], const char* fn)
{
    int B = p->B;
    for (int i = 0; i < B * B; ++i)
        for (int ch = 0; ch < 3; ++ch)
            if (!(fabs(acc[i][ch]) <= FLT_MAX)) {
                p->has_state = 0;
                return dynem__fail(NULL, DYNEM_ERROR_OVERFLOW,
                                   "%s: SH coefficient %d (channel %d) is %s: the EM's radiance is too large for float "
                                   "coefficients (texel values up to %g are supported)",
                                   fn, i, ch, isfinite(acc[i][ch]) ? "beyond the float range" : "not finite",
                                   DYNEM_SH_MAX_RADIANCE);
            }
    for (int i = 0; i < B * B; ++i)
        for (int ch = 0; ch < 3; ++ch) coeffs[i][ch] = (float)acc[i][ch];
    return DYNEM_OK;
}

/* States of row v from the de-interleaved planes (contiguous: vectorises). */
#if defined(__GNUC__) && defined(__x86_64__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
__attribute__((optimize("O3")))
#endif
static void row_states_planes(dynem_sh_projector* p, const uint8_t* known, size_t v)
{
    size_t W = (size_t)p->W;
    const float *R = p->planes, *G = p->planes + W, *Bl = p->planes + 2 * W;
    const uint8_t* k = known ? known + v * W : NULL;
    uint8_t* st = p->state + v * W;
    for (size_t u = 0; u < W; ++u) {
        int ok = (R[u] >= 0.0f) & (R[u] <= FLT_MAX) & (G[u] >= 0.0f) & (G[u] <= FLT_MAX) & (Bl[u] >= 0.0f) &
                 (Bl[u] <= FLT_MAX);
        int kn = k ? k[u] != 0 : 1;
        st[u] = (uint8_t)(kn * (ok ? ST_SOURCE : ST_INVALID));
    }
}

static void row_states(dynem_sh_projector* p, const float* rgb, const uint8_t* known, size_t v)
{
    size_t W = (size_t)p->W;
    const float* c = rgb + 3 * v * W;
    const uint8_t* k = known ? known + v * W : NULL;
    uint8_t* st = p->state + v * W;
    for (size_t u = 0; u < W; ++u) { /* branch-free: known ? (valid ? source : invalid) : skipped */
        int ok = (c[3 * u] >= 0.0f) & (c[3 * u] <= FLT_MAX) & (c[3 * u + 1] >= 0.0f) & (c[3 * u + 1] <= FLT_MAX) &
                 (c[3 * u + 2] >= 0.0f) & (c[3 * u + 2] <= FLT_MAX);
        int kn = k ? k[u] != 0 : 1;
        st[u] = (uint8_t)(kn * (ok ? ST_SOURCE : ST_INVALID));
    }
}

/* Row v de-interleaved into p->planes with the used colours: sources their own, filled
 * texels their source's, skipped zero (one pass over the row); counts. */
static void patched_planes(dynem_sh_projector* p, const float* rgb, int v, dynem_sh_stats* s)
{
    size_t W = (size_t)p->W;
    float* P = p->planes;
    const float* r = rgb + 3 * (size_t)v * W;
    uint64_t sources = 0, filled = 0, skipped = 0, invalid = 0;
    const uint8_t* srow = p->state + (size_t)v * W;
    for (size_t u = 0; u < W; ++u) {
        if ((u & 7) == 0 && u + 8 <= W) { /* eight sources at once */
            uint64_t w;
            memcpy(&w, srow + u, 8);
            if (w == 0x0101010101010101ull * ST_SOURCE) {
                for (size_t j = u; j < u + 8; ++j) P[j] = r[3 * j], P[W + j] = r[3 * j + 1], P[2 * W + j] = r[3 * j + 2];
                sources += 8, u += 7;
                continue;
            }
        }
        size_t g = v * W + u;
        uint8_t st = p->state[g];
        invalid += (st & ST_INVALID) != 0;
        if ((st & ST_MASK) == ST_SOURCE) {
            P[u] = r[3 * u], P[W + u] = r[3 * u + 1], P[2 * W + u] = r[3 * u + 2];
            sources++;
            continue;
        }
        if (p->radius >= 0 && p->dist[g] != UNREACHED && p->dist[g] <= p->radius) {
            const float* c = rgb + 3 * (size_t)p->label[g];
            P[u] = c[0], P[W + u] = c[1], P[2 * W + u] = c[2];
            p->state[g] = (st & ST_INVALID) | ST_FILLED;
            filled++;
        } else {
            P[u] = P[W + u] = P[2 * W + u] = 0.0f;
            p->state[g] = st & ST_INVALID;
            skipped++;
        }
    }
    s->sources += sources, s->filled += filled, s->skipped += skipped, s->invalid += invalid;
    s->covered_solid_angle += p->solid[v] * (double)(sources + filled);
}

/* Per-texel states and the global fill, for the rows not flagged ok (row_ok must be set:
 * 1 = every texel known and valid). */
static dynem_status prepare_missing(dynem_sh_projector* p, const float* rgb, const uint8_t* known, int all_ok,
                                    int states_done)
{
    size_t W = (size_t)p->W, H = (size_t)p->H;
    if (all_ok && !p->incremental) return DYNEM_OK;
    if (p->radius >= 0 && !all_ok) {
        dynem_status st = ensure_fill_scratch(p);
        if (st) return st;
    }
    for (size_t v = 0; v < H; ++v) {
        if (p->row_ok[v]) memset(p->state + v * W, ST_SOURCE, W);
        else if (!states_done) row_states(p, rgb, known, v);
    }
    if (p->radius >= 0 && !all_ok)
        fill_full(p);
    else if (p->radius >= 0 && p->incremental)
        memset(p->dist, 0, W * H); /* update() continues from the global fill map */
    return DYNEM_OK;
}

/* For the reference: row flags from a full scan, then states and fill. */
static dynem_status prepare(dynem_sh_projector* p, const float* rgb, const uint8_t* known)
{
    size_t W = (size_t)p->W, H = (size_t)p->H;
    int all_ok = 1;
    for (size_t v = 0; v < H; ++v) {
        p->row_ok[v] = (!known || row_all_known(known + v * W, (int)W)) && row_all_valid(rgb + 3 * v * W, (int)(3 * W));
        all_ok &= p->row_ok[v];
    }
    return prepare_missing(p, rgb, known, all_ok, 0);
}

/* One pass over the EM for the complete rows (de-interleave, validate and sum while the
 * row is in cache); the fill machinery only runs when some row is incomplete. */
static dynem_status project_full(dynem_sh_projector* p, const float* rgb, const uint8_t* known, float (*coeffs)[3])
{
    size_t W = (size_t)p->W, H = (size_t)p->H;
    if (p->radius >= 0 && known && !p->dist) { /* fail before any work if the fill cannot run */
        for (size_t v = 0; v < H; ++v)
            if (!row_all_known(known + v * W, (int)W)) {
                dynem_status st = ensure_fill_scratch(p);
                if (st) return st;
                break;
            }
    }
    dynem_sh_stats s = {0};
    s.resyncs = p->stats.resyncs;
    double acc[DYNEM_SH_MAX_COEFFS][3] = {{0}};
    int all_ok = 1;
    for (size_t v = 0; v < H; ++v) {
        const float* r = rgb + 3 * v * W;
        /* the next row is prefetched while this one is processed */
        int valid = deinterleave(r, p->W, p->planes, v + 1 < H ? r + 3 * W : NULL);
        int ok = valid && (!known || row_all_known(known + v * W, (int)W));
        if (ok) add_planes(p, (int)v, acc);
        p->row_ok[v] = (uint8_t)ok;
        all_ok &= ok;
        if (ok) {
            s.sources += W;
            s.covered_solid_angle += p->solid[v] * (double)W;
            if (p->incremental) memcpy(p->used + 3 * v * W, r, 3 * W * sizeof(float));
        } else {
            row_states_planes(p, known, v); /* while the row is in cache */
        }
    }
    dynem_status st = prepare_missing(p, rgb, known, all_ok, 1);
    if (st) return st; /* cannot happen: the scratch was allocated above */
    if (!all_ok)
        for (size_t v = 0; v < H; ++v) {
            if (p->row_ok[v]) continue;
            if (p->incremental) {
                float* dst = p->used + 3 * v * W;
                build_row(p, rgb, (int)v, dst, &s);
                add_row(p, (int)v, dst, acc, 0);
            } else {
                patched_planes(p, rgb, (int)v, &s);
                add_planes(p, (int)v, acc);
            }
        }
    memcpy(p->acc, acc, sizeof acc);
    p->drift_bound = 0.0;
    p->has_state = p->incremental;
    p->stats = s;
    return write_coeffs(p, (const double (*)[3])acc, coeffs, "dynem_sh_projector_project");
}

dynem_status dynem_sh_projector_project(dynem_sh_projector* p, const float* rgb, const uint8_t* known,
                                        float (*coeffs)[3])
{
    if (!p || !rgb || !coeffs)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_sh_projector_project: NULL argument");
    return project_full(p, rgb, known, coeffs);
}

/* ---- incremental update ------------------------------------------------------------------ */

/* Adds row sums S[f][ch] (Σ over the row's changed texels of Δcolour × factor f) to the
 * accumulators through row v's Legendre weights. */
static void flush_row(dynem_sh_projector* p, int v, double (*S)[3])
{
    const double* w = p->roww + (size_t)v * p->B * p->B;
    for (int l = 0; l < p->B; ++l)
        for (int m = -l; m <= l; ++m) {
            int c = l * (l + 1);
            double wl = w[c + abs(m)];
            const double* sf = S[trig_index(m)];
            p->acc[c + m][0] += wl * sf[0], p->acc[c + m][1] += wl * sf[1], p->acc[c + m][2] += wl * sf[2];
        }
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
    uint8_t st = p->state[g];
    if ((st & (ST_MASK | ST_PENDING)) == ST_SOURCE) return; /* an unchanged source: nothing moved */
    const float* c;
    uint8_t ns;
    if ((st & ST_MASK) == ST_SOURCE) {
        c = rgb + 3 * g, ns = ST_SOURCE;
    } else if (have_fill && p->dist[li] != UNREACHED && p->dist[li] <= p->radius) {
        c = rgb + 3 * (size_t)p->label[li], ns = ST_FILLED;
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
        c = rgb + 3 * (size_t)p->label[g], ns = ST_FILLED;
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
        if (o[0] == n[0] && o[1] == n[1] && o[2] == n[2]) continue;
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

dynem_status dynem_sh_projector_update(dynem_sh_projector* p, const float* rgb, const uint8_t* known,
                                       const uint32_t* changed, size_t n, float (*coeffs)[3])
{
    const char* fn = "dynem_sh_projector_update";
    if (!p || !rgb || !coeffs || (n && !changed))
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    if (!p->incremental)
        return dynem__fail(NULL, DYNEM_ERROR_STATE, "%s: projector was created without desc.incremental", fn);
    if (!p->has_state)
        return dynem__fail(NULL, DYNEM_ERROR_STATE, "%s: call dynem_sh_projector_project() first", fn);
    uint64_t total = (uint64_t)p->W * p->H;
    for (size_t i = 0; i < n; ++i)
        if (changed[i] >= total)
            return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: changed[%zu] = %u is outside the %dx%d EM", fn,
                               i, changed[i], p->W, p->H);
    if (p->stats.updates_since_resync + 1 >= (uint64_t)p->resync_interval) {
        uint64_t resyncs = p->stats.resyncs + 1;
        dynem_status st = project_full(p, rgb, known, coeffs);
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
        dynem_status st = project_full(p, rgb, known, coeffs);
        p->stats.resyncs = resyncs;
        return st;
    }
    return write_coeffs(p, (const double (*)[3])p->acc, coeffs, fn);
}

dynem_status dynem_sh_projector_stats(const dynem_sh_projector* p, dynem_sh_stats* out)
{
    if (!p || !out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_sh_projector_stats: NULL argument");
    *out = p->stats;
    return DYNEM_OK;
}

/* ---- reference ------------------------------------------------------------------------- */

dynem_status dynem_sh_project_reference(int width, int height, int bands, int fill_radius, const float* rgb,
                                        const uint8_t* known, double (*coeffs)[3], dynem_sh_stats* stats)
{
    const char* fn = "dynem_sh_project_reference";
    if (!rgb || !coeffs) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    dynem_sh_projector* p = NULL;
    dynem_sh_projector_desc d = {.width = width, .height = height, .bands = bands, .fill_radius = fill_radius};
    if (bands == 0) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: bands 0", fn);
    dynem_status st = dynem_sh_projector_create(&d, &p);
    if (st) return st;
    if ((st = prepare(p, rgb, known))) {
        dynem_sh_projector_destroy(p);
        return st;
    }
    int B = p->B;
    size_t W = (size_t)width;
    dynem_sh_stats s = {0};
    double acc[DYNEM_SH_MAX_COEFFS][3] = {{0}};
    double y[DYNEM_SH_MAX_COEFFS];
    for (int v = 0; v < height; ++v) {
        const float* r = rgb + 3 * (size_t)v * W;
        if (p->row_ok[v]) {
            s.sources += W;
            s.covered_solid_angle += p->solid[v] * (double)W;
        } else {
            build_row(p, rgb, v, p->scratch, &s);
            r = p->scratch;
        }
        double row[DYNEM_SH_MAX_COEFFS][3] = {{0}};
        double theta = PI_D * (v + 0.5) / height, dw = p->solid[v];
        for (size_t u = 0; u < W; ++u) {
            double phi = 2.0 * PI_D * (u + 0.5) / width;
            double dir[3] = {sin(theta) * sin(phi), cos(theta), sin(theta) * cos(phi)};
            dynem_sh_eval_basis_d(B, dir, y);
            for (int i = 0; i < B * B; ++i)
                for (int ch = 0; ch < 3; ++ch) row[i][ch] += r[3 * u + ch] * y[i];
        }
        for (int i = 0; i < B * B; ++i)
            for (int ch = 0; ch < 3; ++ch) acc[i][ch] += row[i][ch] * dw;
    }
    memcpy(coeffs, acc, (size_t)B * B * sizeof acc[0]);
    if (stats) *stats = s;
    dynem_sh_projector_destroy(p);
    return DYNEM_OK;
}
