/* sh_project.c — SH projection of a lat-long EM: the projector's tables, the separable
 * fast path of the full projection, and a direct double-precision reference. The
 * missing-texel fill map is sh_fill.c's, the incremental update sh_update.c's.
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
 * label) separably (sh_fill.c: row runs, then a forward and a backward column sweep);
 * an incremental projector keeps that map and per-segment contributions, and update()
 * (sh_update.c) repairs the map in place and re-evaluates the segments it dirtied, so an
 * update costs what actually changed, not the bounding box of the changes. */
#include "dynem/sh.h"
#include "internal.h"
#include "sh_internal.h"
#include "fastpath.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#define PI_D 3.14159265358979323846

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

/* ---- the separable kernel ------------------------------------------------------------ */

/* S[f][ch] = Σ_u plane_ch[u] · factor_f(u): three factors at a time (9 float8
 * accumulators + 3 data + 1 factor vector fit the 16 AVX registers), float within
 * 128-texel blocks, double across blocks. */
DYNEM__CLONES_V3 DYNEM__O3_CONTRACT_FAST
static void row_sums(const float* restrict planes, const float* restrict trig, int W, int nf3, double (*restrict S)[3])
{
    DYNEM__CONTRACT_FAST_HERE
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

DYNEM__CLONES_V3 DYNEM__O3_CONTRACT_FAST
static int deinterleave(const float* restrict r, int W, float* restrict planes, const float* next)
{
    DYNEM__CONTRACT_FAST_HERE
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
DYNEM__CLONES_V3 DYNEM__O3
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

/* Adds the de-interleaved row in p->planes (row v) to acc; keeps its colour sum for the
 * unseen policy. */
static void add_planes(dynem_sh_projector* p, int v, double (*acc)[3])
{
    double S[2 * DYNEM_SH_MAX_BANDS + 2][3], Sc[DYNEM_SH_MAX_BANDS + 2][3], Ss[DYNEM_SH_MAX_BANDS + 2][3];
    mirror(p->planes, p->W, p->half, p->pm);
    row_sums(p->pm, p->tcos, p->half, p->nc3, Sc);
    if (p->ns3) row_sums(p->pm + 3 * (size_t)p->half, p->tsin, p->half, p->ns3, Ss);
    for (int ch = 0; ch < 3; ++ch) {
        S[0][ch] = Sc[0][ch];
        for (int m = 1; m < p->B; ++m) S[2 * m - 1][ch] = Sc[m][ch], S[2 * m][ch] = Ss[m - 1][ch];
    }
    if (p->row_seen) memcpy(p->row_seen + 3 * (size_t)v, S[0], sizeof S[0]);
    dynem__sh_add_row_sums(p, v, S, acc);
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
    if (d.update_budget < 0)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: update_budget %d < 0", fn, d.update_budget);
    if (d.level < 0 || d.level > 4096)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: level %d outside [0, 4096]", fn, d.level);
    if ((int)d.unseen < DYNEM_SH_UNSEEN_DEFAULT || (int)d.unseen > DYNEM_SH_UNSEEN_LATITUDE)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: unseen %d is not a dynem_sh_unseen", fn,
                           (int)d.unseen);
    if (d.unseen == DYNEM_SH_UNSEEN_DEFAULT) d.unseen = DYNEM__SH_UNSEEN_CHOICE;
    int factor = dynem__sh_coarse_factor(d.level, d.incremental, d.width, d.height,
                                         d.fill_radius == 0 ? 50 : d.fill_radius);
    if (factor > 1) return dynem__sh_coarse_create(&d, B, factor, out);

    dynem_sh_projector* p = calloc(1, sizeof *p);
    if (!p) return dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    p->W = d.width, p->H = d.height, p->B = B, p->nf = 2 * B - 1;
    p->radius = d.fill_radius == 0 ? 50 : d.fill_radius;
    p->incremental = d.incremental != 0;
    p->resync_interval = d.resync_interval ? d.resync_interval : 1000;
    p->resync_drift = d.resync_drift > 0 ? d.resync_drift : 1e-9;
    p->unseen = d.unseen;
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
    if (!p->incremental) p->state = malloc(n); /* incremental: sh_update.c keeps none */
    int policy = p->unseen != DYNEM_SH_UNSEEN_ZERO;
    if (policy) {
        p->row_seen = calloc(3 * H, sizeof(double)), p->row_colour = calloc(3 * H, sizeof(double));
        p->row_unseen = calloc((size_t)p->nf * H, sizeof(double)), p->row_near = calloc(H, sizeof(int32_t));
        p->row_basis = malloc((size_t)B * B * H * sizeof(double)), p->row_changed = malloc(H);
        if (p->row_changed) memset(p->row_changed, 1, H);
    }
    int bad = !p->tcos || !p->tsin || !p->pm || !p->planes || !p->rowflag || !p->trig || !p->roww || !p->solid ||
              !p->row_ok || !p->scratch || (!p->incremental && !p->state) ||
              (policy && (!p->row_seen || !p->row_colour || !p->row_unseen || !p->row_near || !p->row_basis ||
                          !p->row_changed));
    if (!bad && p->incremental) {
        p->nseg = (p->W + SEG_W - 1) / SEG_W;
        size_t segs = H * (size_t)p->nseg;
        p->list = malloc(n * sizeof *p->list);
        p->ftrig = calloc((size_t)(p->nf + 2) / 3 * 3 * p->nseg * SEG_W, sizeof(float));
        p->seg_sum = malloc(segs * (size_t)p->nf * 3 * sizeof(float));
        p->seg_box = malloc(segs * 4 * sizeof(uint16_t));
        p->seg_cnt = malloc(segs * 3);
        p->seg_flag = calloc(segs, 1);
        p->seg_prefix = malloc((H + 1) * (size_t)(p->nseg + 1) * sizeof(int32_t));
        p->seg_mask = calloc(segs * SEG_WORDS, sizeof(uint64_t));
        if (policy) {
            p->seg_skip = calloc(segs * SEG_WORDS, sizeof(uint64_t));
            p->trig_prefix = malloc((W + 1) * (size_t)p->nf * sizeof(double));
        }
        bad = (policy && (!p->seg_skip || !p->trig_prefix)) || !p->seg_mask || !p->list || !p->ftrig || !p->seg_sum || !p->seg_box || !p->seg_cnt || !p->seg_flag || !p->seg_prefix ||
              dynem__sh_ensure_fill_scratch(p) != DYNEM_OK;
    }
    if (bad) {
        const int W = p->W, H = p->H; /* read before p is freed */
        dynem_sh_projector_destroy(p);
        return dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory for a %dx%d EM", fn, W, H);
    }
    /* W ≤ 2^L, k = 29 + L, m = ⌊2^k / W⌋ + 1 = (2^k + e) / W with 0 < e ≤ W: for g < 2^28,
     * g·e < 2^(28+L) < 2^k, so ⌊g·m / 2^k⌋ = ⌊g / W⌋, and g·m < 2^58 */
    int L = 0;
    while ((1u << L) < (unsigned)p->W) L++;
    p->divk = 29 + L, p->divm = ((uint64_t)1 << p->divk) / (uint64_t)p->W + 1;
    size_t fw = (size_t)p->nseg * SEG_W; /* ftrig's row length */
    for (int u = 0; u < p->W; ++u) {
        double* t = p->trig + (size_t)u * p->nf;
        column_factors(p->nf, p->W, u, t);
        if (p->ftrig)
            for (int f = 0; f < p->nf; ++f) p->ftrig[(size_t)f * fw + u] = (float)t[f];
        for (int f = 0; f < p->nf; ++f)
            if (u < p->half) {
                if (f == 0) p->tcos[u] = (float)t[0];
                else if (f & 1) p->tcos[(size_t)((f + 1) / 2) * p->half + u] = (float)t[f];
                else p->tsin[(size_t)(f / 2 - 1) * p->half + u] = (float)t[f];
            }
    }
    if (p->trig_prefix) {
        memset(p->trig_prefix, 0, sizeof(double) * (size_t)p->nf);
        for (int u = 0; u < p->W; ++u)
            for (int f = 0; f < p->nf; ++f)
                p->trig_prefix[(size_t)(u + 1) * p->nf + f] =
                    p->trig_prefix[(size_t)u * p->nf + f] + p->trig[(size_t)u * p->nf + f];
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
    if (p->factor > 1) {
        dynem__sh_coarse_destroy(p);
        return;
    }
    free(p->tcos), free(p->tsin), free(p->pm), free(p->planes), free(p->trig), free(p->roww), free(p->solid);
    free(p->row_ok), free(p->rowflag), free(p->scratch), free(p->state);
    free(p->list), free(p->ftrig), free(p->seg_sum), free(p->seg_box), free(p->seg_cnt), free(p->seg_flag);
    free(p->seg_prefix), free(p->seg_mask);
    free(p->row_seen), free(p->row_colour), free(p->row_unseen), free(p->row_near), free(p->seg_unseen), free(p->seg_skip), free(p->trig_prefix);
    free(p->row_basis), free(p->row_changed);
    free(p->dist), free(p->label), free(p->lab16), free(p->labrow), free(p->qa), free(p->qb), free(p->queued);
    free(p);
}

/* ---- full projection ------------------------------------------------------------------ */

/* The used colour of every texel of row v from the fill labels: sources their own,
 * filled texels their source's, skipped zero, at out[ch·cs + u·ts] (interleaved: cs = 1,
 * ts = 3; planes: cs = W, ts = 1); sources are written only with copy_sources (otherwise
 * out holds them already). One pass over the row; counts. Inlined into both callers, so
 * each gets its own loop with constant strides. */
static inline __attribute__((always_inline)) void used_colours(dynem_sh_projector* p, const float* rgb, int v,
                                                               float* out, size_t cs, size_t ts, int copy_sources,
                                                               dynem_sh_stats* s)
{
    size_t W = (size_t)p->W;
    const float* r = rgb + 3 * (size_t)v * W;
    uint64_t sources = 0, filled = 0, skipped = 0, invalid = 0;
    const uint8_t* srow = p->state + (size_t)v * W;
    for (size_t u = 0; u < W; ++u) {
        if ((u & 7) == 0 && u + 8 <= W) { /* eight sources at once */
            uint64_t w;
            memcpy(&w, srow + u, 8);
            if (w == 0x0101010101010101ull * ST_SOURCE) {
                if (copy_sources)
                    for (size_t j = u; j < u + 8; ++j)
                        out[j * ts] = r[3 * j], out[cs + j * ts] = r[3 * j + 1], out[2 * cs + j * ts] = r[3 * j + 2];
                sources += 8, u += 7;
                continue;
            }
        }
        size_t g = v * W + u;
        uint8_t st = p->state[g];
        invalid += (st & ST_INVALID) != 0;
        if ((st & ST_MASK) == ST_SOURCE) {
            if (copy_sources) out[u * ts] = r[3 * u], out[cs + u * ts] = r[3 * u + 1], out[2 * cs + u * ts] = r[3 * u + 2];
            sources++;
            continue;
        }
        if (p->radius >= 0 && p->dist[g] != UNREACHED && p->dist[g] <= p->radius) {
            const float* c = (p->fill_rgb ? p->fill_rgb : rgb) + 3 * (size_t)p->label[g];
            float w = p->weight ? p->weight[g] : 1.0f;
            out[u * ts] = c[0] * w, out[cs + u * ts] = c[1] * w, out[2 * cs + u * ts] = c[2] * w;
            p->state[g] = (st & ST_INVALID) | ST_FILLED;
            filled++;
        } else {
            out[u * ts] = out[cs + u * ts] = out[2 * cs + u * ts] = 0.0f;
            p->state[g] = st & ST_INVALID;
            skipped++;
        }
    }
    s->sources += sources, s->filled += filled, s->skipped += skipped, s->invalid += invalid;
    s->covered_solid_angle += p->solid[v] * (double)(sources + filled);
}

/* Writes the used colour of every texel of row v into out (3W floats, interleaved). */
static void build_row(dynem_sh_projector* p, const float* rgb, int v, float* out, dynem_sh_stats* s)
{
    size_t W = (size_t)p->W;
    memcpy(out, rgb + 3 * (size_t)v * W, 3 * W * sizeof(float)); /* sources keep their colour */
    used_colours(p, rgb, v, out, 1, 3, 0, s);
}

/* Writes the float coefficients, or fails with DYNEM_ERROR_OVERFLOW (nothing written, the
 * incremental state dropped) when one is beyond the float range: radiance above
 * DYNEM_SH_MAX_RADIANCE can overflow the float row sums or the float result. */
dynem_status dynem__sh_write_coeffs(dynem_sh_projector* p, const double (*acc_in)[3], float (*coeffs)[3], const char* fn)
{
    int B = p->B;
    double acc[DYNEM_SH_MAX_COEFFS][3];
    memcpy(acc, acc_in, sizeof(double) * 3 * (size_t)B * B);
    dynem__sh_unseen_add(p, acc); /* the unseen directions' light (sh_unseen.c) */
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
DYNEM__O3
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

/* Row v de-interleaved into p->planes with the used colours; counts. */
static void patched_planes(dynem_sh_projector* p, const float* rgb, int v, dynem_sh_stats* s)
{
    used_colours(p, rgb, v, p->planes, (size_t)p->W, 1, 1, s);
}

/* Per-texel states and the global fill, for the rows not flagged ok (row_ok must be set:
 * 1 = every texel known and valid). */
static dynem_status prepare_missing(dynem_sh_projector* p, const float* rgb, const uint8_t* known, int all_ok,
                                    int states_done)
{
    size_t W = (size_t)p->W, H = (size_t)p->H;
    if (all_ok && !p->incremental) return DYNEM_OK;
    if (p->radius >= 0 && !all_ok) {
        dynem_status st = dynem__sh_ensure_fill_scratch(p);
        if (st) return st;
    }
    for (size_t v = 0; v < H; ++v) {
        if (p->row_ok[v]) memset(p->state + v * W, ST_SOURCE, W);
        else if (!states_done) row_states(p, rgb, known, v);
    }
    if (p->radius >= 0 && !all_ok)
        dynem__sh_fill_full(p);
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
dynem_status dynem__sh_project_full(dynem_sh_projector* p, const float* rgb, const uint8_t* known, float (*coeffs)[3])
{
    if (p->incremental) return dynem__sh_project_incremental(p, rgb, known, coeffs);
    size_t W = (size_t)p->W, H = (size_t)p->H;
    if (p->radius >= 0 && known && !p->dist) { /* fail before any work if the fill cannot run */
        for (size_t v = 0; v < H; ++v)
            if (!row_all_known(known + v * W, (int)W)) {
                dynem_status st = dynem__sh_ensure_fill_scratch(p);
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
        } else {
            row_states_planes(p, known, v); /* while the row is in cache */
        }
    }
    dynem_status st = prepare_missing(p, rgb, known, all_ok, 1);
    if (st) return st; /* cannot happen: the scratch was allocated above */
    if (!all_ok)
        for (size_t v = 0; v < H; ++v) {
            if (p->row_ok[v]) continue;
            patched_planes(p, rgb, (int)v, &s);
            add_planes(p, (int)v, acc);
        }
    /* (a coarse level's partly covered cells are unseen in part without a skipped cell) */
    if (p->row_unseen && (s.skipped || p->weight)) dynem__sh_unseen_rows_full(p);
    memcpy(p->acc, acc, sizeof acc);
    p->drift_bound = 0.0;
    p->has_state = p->incremental;
    p->stats = s;
    return dynem__sh_write_coeffs(p, (const double (*)[3])acc, coeffs, "dynem_sh_projector_project");
}

/* The view's checks shared by project and update: present, with colour, the projector's size. */
dynem_status dynem__sh_check_view(const dynem_sh_projector* p, const dynem_em_view* em, const char* fn)
{
    if (!em) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: em view is NULL", fn);
    if (!em->colour) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: em->colour is NULL", fn);
    if (em->width != p->W || em->height != p->H)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: em view is %dx%d, the projector %dx%d", fn,
                           em->width, em->height, p->W, p->H);
    return DYNEM_OK;
}

dynem_status dynem_sh_projector_project(dynem_sh_projector* p, const dynem_em_view* em, float (*coeffs)[3])
{
    const char* fn = "dynem_sh_projector_project";
    if (!p || !coeffs) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    dynem_status st = dynem__sh_check_view(p, em, fn);
    if (st != DYNEM_OK) return st;
    if (p->factor > 1) return dynem__sh_coarse_project(p, em, coeffs);
    return dynem__sh_project_full(p, em->colour, em->known, coeffs);
}

dynem_status dynem_sh_projector_stats(const dynem_sh_projector* p, dynem_sh_stats* out)
{
    if (!p || !out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_sh_projector_stats: NULL argument");
    if (p->factor > 1) dynem__sh_coarse_stats(p, out);
    else *out = p->stats;
    out->unseen = p->unseen;
    return DYNEM_OK;
}

/* ---- reference ------------------------------------------------------------------------- */

/* Row v's used colours (sources, fill; skipped texels the policy's colour c, or zero
 * without one) into p->scratch (3W floats); counts into s. */
static const float* reference_row(dynem_sh_projector* p, const float* rgb, int v, const double* c, dynem_sh_stats* s)
{
    size_t W = (size_t)p->W;
    if (p->row_ok[v]) {
        s->sources += W;
        s->covered_solid_angle += p->solid[v] * (double)W;
        return rgb + 3 * (size_t)v * W;
    }
    build_row(p, rgb, v, p->scratch, s);
    if (c)
        for (size_t u = 0; u < W; ++u)
            if ((p->state[(size_t)v * W + u] & ST_MASK) == ST_SKIPPED)
                for (int ch = 0; ch < 3; ++ch) p->scratch[3 * u + ch] = (float)c[ch];
    return p->scratch;
}

/* The policy's colour of each row's skipped texels (H × 3, allocated), from the texels'
 * used colours in double; NULL when out of memory. */
static double* reference_colours(dynem_sh_projector* p, const float* rgb, dynem_sh_unseen unseen)
{
    size_t W = (size_t)p->W, H = (size_t)p->H;
    double* seen = calloc(3 * H, sizeof(double));
    double* skipped = calloc(H, sizeof(double));
    double* out = calloc(3 * H, sizeof(double));
    int32_t* near = calloc(H, sizeof(int32_t));
    if (seen && skipped && out && near) {
        dynem_sh_stats ignored = {0};
        for (size_t v = 0; v < H; ++v) {
            const float* r = reference_row(p, rgb, (int)v, NULL, &ignored);
            for (size_t u = 0; u < W; ++u) {
                if (!p->row_ok[v] && (p->state[v * W + u] & ST_MASK) == ST_SKIPPED) skipped[v] += 1.0;
                else
                    for (int ch = 0; ch < 3; ++ch) seen[3 * v + ch] += r[3 * u + ch];
            }
        }
        dynem__sh_unseen_row_colours(unseen, p->W, p->H, p->solid, (const double(*)[3])seen, skipped, 1, near,
                                     (double(*)[3])out);
    } else {
        free(out), out = NULL;
    }
    free(seen), free(skipped), free(near);
    return out;
}

dynem_status dynem__sh_project_reference_policy(int width, int height, int bands, int fill_radius,
                                                dynem_sh_unseen unseen, const float* rgb, const uint8_t* known,
                                                double (*coeffs)[3], dynem_sh_stats* stats)
{
    const char* fn = "dynem_sh_project_reference";
    if (!rgb || !coeffs) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    dynem_sh_projector* p = NULL;
    if ((int)unseen < DYNEM_SH_UNSEEN_DEFAULT || (int)unseen > DYNEM_SH_UNSEEN_LATITUDE)
        return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: unseen %d is not a dynem_sh_unseen", fn,
                           (int)unseen);
    if (unseen == DYNEM_SH_UNSEEN_DEFAULT) unseen = DYNEM__SH_UNSEEN_CHOICE;
    /* the projector only supplies the tables and the fill: its own policy stays unused */
    dynem_sh_projector_desc d = {.width = width, .height = height, .bands = bands, .fill_radius = fill_radius,
                                 .unseen = DYNEM_SH_UNSEEN_ZERO};
    if (bands == 0) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: bands 0", fn);
    dynem_status st = dynem_sh_projector_create(&d, &p);
    if (st) return st;
    if ((st = prepare(p, rgb, known))) {
        dynem_sh_projector_destroy(p);
        return st;
    }
    double* colour = NULL;
    if (unseen != DYNEM_SH_UNSEEN_ZERO && !(colour = reference_colours(p, rgb, unseen))) {
        dynem_sh_projector_destroy(p);
        return dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    }
    int B = p->B;
    size_t W = (size_t)width;
    dynem_sh_stats s = {0};
    double acc[DYNEM_SH_MAX_COEFFS][3] = {{0}};
    double y[DYNEM_SH_MAX_COEFFS];
    for (int v = 0; v < height; ++v) {
        const float* r = reference_row(p, rgb, v, colour ? colour + 3 * (size_t)v : NULL, &s);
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
    s.unseen = unseen; /* resolved above: never DEFAULT */
    if (stats) *stats = s;
    free(colour);
    dynem_sh_projector_destroy(p);
    return DYNEM_OK;
}

dynem_status dynem_sh_project_reference(int width, int height, int bands, int fill_radius, const float* rgb,
                                        const uint8_t* known, double (*coeffs)[3], dynem_sh_stats* stats)
{
    return dynem__sh_project_reference_policy(width, height, bands, fill_radius, DYNEM_SH_UNSEEN_DEFAULT, rgb, known,
                                              coeffs, stats);
}
