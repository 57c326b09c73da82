/* colour.c — stages 4–5 (paper §5): paired samples and the colour correction matrix.
 *
 * Pairs: one reliable RGB-D pixel in four (every other row, every other pixel of it,
 * shifted by one from one such row to the next) whose EM texel is known and whose range
 * from the EM origin agrees with the stored depth to max_depth_diff (1 cm) pairs its
 * colour c (this frame, linear) with the stored colour r (reference colour space); pairs
 * with a clipped channel are left out. One in four: the gathers from the EM are the
 * stage's cost, and 3–5k pairs a frame still pin three gains far below their bias
 * (measurements: docs/ACQUISITION.md). The pairs are stored (6 floats each) for the
 * robust passes, which then need no EM access. The candidates (reliable, unclipped, on
 * a known texel) and those of them nearer than the EM's depth are counted on the way: the
 * RELATIVE gate's geometric test (below).
 *
 * Per-channel gains (the default model): dynem__robust_gains below.
 *
 * 3×3 / affine: X = argmin Σ |Xᵀ c̃ − r|² + Σ λ_k (X − X_prev)_k², c̃ = c (diagonal, 3×3) or (c, 1) (affine);
 * the ridge term pulls whatever the pairs do not determine (one colour, few pairs, all
 * saturated) toward the previous accepted matrix, so the result is always finite and
 * bounded (entries also clamped to ±16). On the gains λ = 1e-3 · tr(Σ c cᵀ)/3 + 1e-6 n
 * + 1e-9, small against a well-spread pair set (eigenvalues O(n · mean |c|²)); on the
 * cross-channel terms and offsets 1e-3 · n, so they move only when the hues demand it.
 * Both make every system positive definite. Solved in double by Cholesky, per output.
 * MSE: mean over pairs and channels of the squared residual, from the same sums. */
#include "acquire_internal.h"

#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <string.h>

static void add_pair(float fcc[10], float fcr[4][3], float* frr, const float* c, const float* r)
{
    fcc[0] += c[0] * c[0], fcc[1] += c[0] * c[1], fcc[2] += c[0] * c[2], fcc[3] += c[0];
    fcc[4] += c[1] * c[1], fcc[5] += c[1] * c[2], fcc[6] += c[1];
    fcc[7] += c[2] * c[2], fcc[8] += c[2];
    for (int o = 0; o < 3; ++o) {
        fcr[0][o] += c[0] * r[o], fcr[1][o] += c[1] * r[o], fcr[2][o] += c[2] * r[o], fcr[3][o] += r[o];
    }
    *frr += r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
}

/* float sums over a block (≤ a few hundred pairs) flushed into double: float
 * accumulators over ~40k pairs would lose precision. */
static void flush(double cc[4][4], double cr[4][3], double* rr, float fcc[10], float fcr[4][3], float* frr, float fn)
{
    cc[0][0] += fcc[0], cc[0][1] += fcc[1], cc[0][2] += fcc[2], cc[0][3] += fcc[3];
    cc[1][1] += fcc[4], cc[1][2] += fcc[5], cc[1][3] += fcc[6];
    cc[2][2] += fcc[7], cc[2][3] += fcc[8], cc[3][3] += fn;
    for (int a = 0; a < 4; ++a)
        for (int o = 0; o < 3; ++o) cr[a][o] += fcr[a][o], fcr[a][o] = 0;
    *rr += *frr;
    memset(fcc, 0, 10 * sizeof(float));
    *frr = 0;
}

static void finish_sums(dynem__pair_sums* s, double cc[4][4], double cr[4][3], double rr, uint32_t n)
{
    for (int a = 0; a < 4; ++a)
        for (int b = 0; b < a; ++b) cc[a][b] = cc[b][a];
    s->n = n;
    memcpy(s->cc, cc, sizeof s->cc);
    memcpy(s->cr, cr, sizeof s->cr);
    s->rr = rr;
}

#define PREFETCH_AHEAD 16

uint32_t dynem__collect_pairs(dynem__rgbd* im, const dynem__em* em, float max_depth_diff, float clip)
{
    uint32_t pairs = 0, candidates = 0, nearer = 0;
    float* out = im->pairs;
    const int w = im->width, h = im->height;
    for (int y = 0; y < h; y += 2)
        for (int x = (y & 2) >> 1; x < w; x += 2) {
            const size_t i = (size_t)y * w + x;
            if (x + 2 * PREFETCH_AHEAD < w) {
                int32_t ta = im->texel[i + 2 * PREFETCH_AHEAD];
                if (ta >= 0) __builtin_prefetch(&em->depth[ta]), __builtin_prefetch(&em->colour[3 * (size_t)ta]);
            }
            if (!(im->flags[i] & DYNEM__PX_RELIABLE)) continue;
            int32_t t = im->texel[i];
            if (t < 0) continue;
            const float p = em->depth[t]; /* known ⇔ depth > 0: the known plane is one more cache line */
            if (!(p > 0)) continue;
            const float* c = &im->rgb[3 * i];
            const float* r = &em->colour[3 * (size_t)t];
            if (c[0] > clip || c[1] > clip || c[2] > clip || r[0] > clip || r[1] > clip || r[2] > clip) continue;
            candidates++;
            nearer += im->range[i] < p - max_depth_diff;
            if (fabsf(p - im->range[i]) > max_depth_diff) continue;
            out[0] = c[0], out[1] = c[1], out[2] = c[2], out[3] = r[0], out[4] = r[1], out[5] = r[2];
            out += 6;
            pairs++;
        }
    im->pair_count = pairs;
    im->pair_candidates = candidates, im->pair_nearer = nearer;
    return pairs;
}

double dynem__pairs_mse(const float* restrict pairs, uint32_t count, const float M[16])
{
    if (count == 0) return 0;
    const float m0 = M[0], m1 = M[1], m2 = M[2], m4 = M[4], m5 = M[5], m6 = M[6], m8 = M[8], m9 = M[9], m10 = M[10],
                t0 = M[12], t1 = M[13], t2 = M[14];
    double e = 0;
    for (uint32_t k0 = 0; k0 < count; k0 += 256) { /* float per block, double across */
        uint32_t k1 = count - k0 < 256 ? count : k0 + 256;
        float f = 0;
        for (uint32_t k = k0; k < k1; ++k) {
            const float* c = pairs + 6 * (size_t)k;
            float e0 = m0 * c[0] + m4 * c[1] + m8 * c[2] + t0 - c[3];
            float e1 = m1 * c[0] + m5 * c[1] + m9 * c[2] + t1 - c[4];
            float e2 = m2 * c[0] + m6 * c[1] + m10 * c[2] + t2 - c[5];
            f += e0 * e0 + e1 * e1 + e2 * e2;
        }
        e += f;
    }
    return e / (3.0 * count);
}

uint32_t dynem__pair_sums_inliers(const float* pairs, uint32_t count, const float* M, float max_residual2,
                                  dynem__pair_sums* s)
{
    double cc[4][4] = {{0}}, cr[4][3] = {{0}}, rr = 0;
    float fcc[10] = {0}, fcr[4][3] = {{0}}, frr = 0;
    uint32_t n_in = 0, block = 0;
    for (uint32_t k = 0; k < count; ++k) {
        const float *c = pairs + 6 * (size_t)k, *r = c + 3;
        if (M) {
            float e2 = 0;
            for (int o = 0; o < 3; ++o) {
                float e = M[o] * c[0] + M[4 + o] * c[1] + M[8 + o] * c[2] + M[12 + o] - r[o];
                e2 += e * e;
            }
            if (e2 > max_residual2) continue;
        }
        add_pair(fcc, fcr, &frr, c, r);
        n_in++;
        if (++block == 256) flush(cc, cr, &rr, fcc, fcr, &frr, (float)block), block = 0;
    }
    flush(cc, cr, &rr, fcc, fcr, &frr, (float)block);
    finish_sums(s, cc, cr, rr, n_in);
    return n_in;
}

/* ---------------------------------------------------------------- robust gains
 *
 * Gain per channel = Σ r / Σ c over the pairs near the c-weighted median ratio r/c: not
 * biased by the noise in c as least squares (Σ c r / Σ c²) is, and the mismatched pairs
 * drop out (why, with the measurements: docs/ACQUISITION.md, "Colour correction"). The
 * median comes from a histogram of log2(r/c) read off the float bits (exponent and the top
 * mantissa bits: bins of ~0.5 %), weighted by c: no logarithm per pair. The n pairs of
 * one quantised colour share one rounding error, so such a group counts n^(-1/3) per pair;
 * groups come from a hash of the colour's float bits (GROUP_BITS buckets: a collision
 * only merges two groups). */
#define RATIO_BINS 1024          /* log2 ratio in [−4, 4), 128 bins per octave */
#define RATIO_TOL 0.2f           /* inlier: |r − g c| ≤ tol·(r + g c)/2 + floor, every channel */
#define RATIO_FLOOR 0.006f       /* absolute tolerance: quantisation of dark channels */
#define RATIO_ITERATIONS 2
#define HIST_STEP 4
#define GROUP_BITS 12

static const float group_weight_table[33] = {0.0f, 1.0000000f, 0.7937005f, 0.6933613f, 0.6299605f, 0.5848035f, 0.5503212f, 0.5227580f, 0.5000000f, 0.4807499f, 0.4641589f, 0.4496443f, 0.4367902f, 0.4252904f, 0.4149133f, 0.4054801f, 0.3968503f, 0.3889111f, 0.3815714f, 0.3747562f, 0.3684031f, 0.3624601f, 0.3568829f, 0.3516339f, 0.3466806f, 0.3419952f, 0.3375532f, 0.3333333f, 0.3293169f, 0.3254873f, 0.3218298f, 0.3183314f, 0.3149803f};

static inline uint32_t group_of(const float c[3])
{
    uint32_t u[3];
    memcpy(u, c, sizeof u);
    return ((u[0] * 0x9E3779B1u) ^ (u[1] * 0x85EBCA77u) ^ (u[2] * 0xC2B2AE3Du)) >> (32 - GROUP_BITS);
}

/* n^(-1/3) for each group's pair count n */
static void group_weights(const float* pairs, uint32_t count, float weight[1 << GROUP_BITS])
{
    uint32_t n[1 << GROUP_BITS];
    memset(n, 0, sizeof n);
    for (uint32_t k = 0; k < count; ++k) n[group_of(pairs + 6 * (size_t)k)]++;
    for (int g = 0; g < 1 << GROUP_BITS; ++g)
        weight[g] = n[g] <= 32 ? group_weight_table[n[g]] : 1.0f / cbrtf((float)n[g]);
}

/* bin of a positive ratio: its float bits without the low 16 mantissa bits, 1.0 at
 * bin RATIO_BINS / 2 (0x3F80 = the top bits of 1.0f) */
static inline int ratio_bin(float ratio)
{
    union { float f; uint32_t u; } v = {ratio};
    return (int)(v.u >> 16) - 0x3F80 + RATIO_BINS / 2;
}

static float bin_ratio(int bin) /* the bin's centre */
{
    union { float f; uint32_t u; } v;
    v.u = ((uint32_t)(bin - RATIO_BINS / 2 + 0x3F80) << 16) | 0x8000u;
    return v.f;
}

/* Σwc, Σwr per channel over the pairs whose every channel lies in the band around g
 * (w: the pair's group weight). */
static uint32_t band_sums(const float* pairs, uint32_t count, const float* weight, const double g[3], double sc[3],
                          double sr[3])
{
    float fc[3] = {0}, fr[3] = {0};
    uint32_t n_in = 0, block = 0;
    const float g0 = (float)g[0], g1 = (float)g[1], g2 = (float)g[2];
    for (int o = 0; o < 3; ++o) sc[o] = sr[o] = 0;
    for (uint32_t k = 0; k < count; ++k) {
        const float *c = pairs + 6 * (size_t)k, *r = c + 3;
        /* symmetric in c and r: a bound on g c alone would keep more of the pairs whose
         * c is noisy upward, a bias */
        float e0 = g0 * c[0], e1 = g1 * c[1], e2 = g2 * c[2];
        if (!(fabsf(r[0] - e0) <= RATIO_TOL * 0.5f * (e0 + r[0]) + RATIO_FLOOR &&
              fabsf(r[1] - e1) <= RATIO_TOL * 0.5f * (e1 + r[1]) + RATIO_FLOOR &&
              fabsf(r[2] - e2) <= RATIO_TOL * 0.5f * (e2 + r[2]) + RATIO_FLOOR))
            continue;
        const float w = weight[group_of(c)];
        for (int o = 0; o < 3; ++o) fc[o] += w * c[o], fr[o] += w * r[o];
        n_in++;
        if (++block == 256) {
            for (int o = 0; o < 3; ++o) sc[o] += fc[o], sr[o] += fr[o], fc[o] = fr[o] = 0;
            block = 0;
        }
    }
    for (int o = 0; o < 3; ++o) sc[o] += fc[o], sr[o] += fr[o];
    return n_in;
}

uint32_t dynem__robust_gains(const float* pairs, uint32_t count, const float prev[16], float out[16])
{
    static const float min_c = 1e-3f;
    float hist[3][RATIO_BINS];
    memset(hist, 0, sizeof hist);
    /* every HIST_STEP-th pair: the median only centres the first band */
    for (uint32_t k = 0; k < count; k += HIST_STEP) {
        const float *c = pairs + 6 * (size_t)k, *r = c + 3;
        for (int o = 0; o < 3; ++o) {
            if (!(c[o] > min_c && r[o] > min_c)) continue;
            int b = ratio_bin(r[o] / c[o]);
            if (b >= 0 && b < RATIO_BINS) hist[o][b] += c[o];
        }
    }
    float median[3];
    for (int o = 0; o < 3; ++o) {
        double total = 0, acc = 0;
        for (int b = 0; b < RATIO_BINS; ++b) total += hist[o][b];
        median[o] = prev[o * 5];
        if (!(total > 0)) continue;
        for (int b = 0; b < RATIO_BINS; ++b) {
            acc += hist[o][b];
            if (acc >= 0.5 * total) { median[o] = bin_ratio(b); break; }
        }
    }
    /* the band is centred on the median, itself biased by noise in c (r/c is skewed):
     * re-centre it on the ratio of sums (twice: a third pass moves the sweep's EM error by
     * < 0.01 %) */
    double g[3] = {median[0], median[1], median[2]};
    uint32_t n_in = 0;
    float weight[1 << GROUP_BITS];
    group_weights(pairs, count, weight);
    for (int it = 0; it < RATIO_ITERATIONS; ++it) {
        double sc[3], sr[3];
        n_in = band_sums(pairs, count, weight, g, sc, sr);
        for (int o = 0; o < 3; ++o) {
            /* ridge toward the previous gain: λ = 1e-3 Σwc (+ a floor for no pairs at all) */
            double lambda = 1e-3 * sc[o] + 1e-9, v = (sr[o] + lambda * prev[o * 5]) / (sc[o] + lambda);
            g[o] = !isfinite(v) ? prev[o * 5] : (v > 16 ? 16 : (v < 1.0 / 16 ? 1.0 / 16 : v));
        }
    }
    memset(out, 0, 16 * sizeof(float));
    for (int o = 0; o < 3; ++o) out[o * 5] = (float)g[o];
    out[15] = 1;
    return n_in;
}

/* Solves A X = B for SPD A (dim ≤ 4), three right-hand sides. Returns false when the
 * factorisation breaks down (cannot happen with λ > 0, kept as a guard). */
static bool cholesky_solve(int dim, double A[4][4], double B[4][3], double X[4][3])
{
    double L[4][4] = {{0}};
    for (int i = 0; i < dim; ++i)
        for (int j = 0; j <= i; ++j) {
            double s = A[i][j];
            for (int k = 0; k < j; ++k) s -= L[i][k] * L[j][k];
            if (i == j) {
                if (!(s > 0)) return false;
                L[i][i] = sqrt(s);
            } else {
                L[i][j] = s / L[j][j];
            }
        }
    for (int o = 0; o < 3; ++o) {
        double y[4];
        for (int i = 0; i < dim; ++i) {
            double s = B[i][o];
            for (int k = 0; k < i; ++k) s -= L[i][k] * y[k];
            y[i] = s / L[i][i];
        }
        for (int i = dim - 1; i >= 0; --i) {
            double s = y[i];
            for (int k = i + 1; k < dim; ++k) s -= L[k][i] * X[k][o];
            X[i][o] = s / L[i][i];
        }
    }
    return true;
}

void dynem__solve_correction(const dynem__pair_sums* s, int model, const float prev[16], float out[16],
                             double* mse)
{
    const bool affine = model == DYNEM_COLOUR_MODEL_AFFINE, diagonal = model == DYNEM_COLOUR_MODEL_DIAGONAL;
    const int dim = affine ? 4 : 3;
    double X[4][3] = {{0}};
    /* Ridge weights: small on the gains (the diagonal, well determined by any spread of
     * brightness), strong on the cross-channel terms and offsets, which only a wide
     * spread of hues determines and which otherwise soak up noise (errors in the
     * variables shrink them toward zero frame after frame, a drift that compounds). */
    double lambda_gain = 1e-3 * (s->cc[0][0] + s->cc[1][1] + s->cc[2][2]) / 3 + 1e-6 * s->n + 1e-9;
    double lambda_cross = 1e-3 * s->n + 1e-9;
    for (int o = 0; o < 3 && diagonal; ++o) /* per-channel gains: scalar ridge solves */
        X[o][o] = (s->cr[o][o] + lambda_gain * prev[o * 5]) / (s->cc[o][o] + lambda_gain);
    for (int o = 0; o < 3 && !diagonal; ++o) {
        double A[4][4] = {{0}}, B[4][3] = {{0}}, x[4][3] = {{0}};
        for (int a = 0; a < dim; ++a) {
            for (int b = 0; b < dim; ++b) A[a][b] = s->cc[a][b];
            double lambda = a == o ? lambda_gain : lambda_cross;
            A[a][a] += lambda;
            B[a][0] = s->cr[a][o] + lambda * prev[a * 4 + o];
        }
        if (!cholesky_solve(dim, A, B, x)) {
            for (int a = 0; a < dim; ++a) x[a][0] = prev[a * 4 + o];
        }
        for (int a = 0; a < dim; ++a) X[a][o] = x[a][0];
    }
    for (int a = 0; a < dim; ++a)
        for (int o = 0; o < 3; ++o) {
            double v = X[a][o];
            X[a][o] = !isfinite(v) ? prev[a * 4 + o] : (v > 16 ? 16 : (v < -16 ? -16 : v));
        }
    /* MSE = (Σ|r|² − 2 Σ X∘B₀ + Σ_o X_oᵀ A₀ X_o) / 3n with the unregularised sums */
    if (s->n > 0) {
        double e = s->rr;
        for (int o = 0; o < 3; ++o)
            for (int a = 0; a < dim; ++a) {
                e -= 2 * X[a][o] * s->cr[a][o];
                for (int b = 0; b < dim; ++b) e += X[a][o] * s->cc[a][b] * X[b][o];
            }
        *mse = fmax(e, 0) / (3 * s->n);
    } else {
        *mse = 0;
    }
    memset(out, 0, 16 * sizeof(float));
    for (int a = 0; a < dim; ++a)
        for (int o = 0; o < 3; ++o) out[a * 4 + o] = (float)X[a][o];
    out[15] = 1;
}

double dynem__pair_mse(const dynem__pair_sums* s, const float M[16])
{
    if (s->n <= 0) return 0;
    double e = s->rr;
    for (int o = 0; o < 3; ++o)
        for (int a = 0; a < 4; ++a) {
            double xa = M[a * 4 + o];
            e -= 2 * xa * s->cr[a][o];
            for (int b = 0; b < 4; ++b) e += xa * s->cc[a][b] * M[b * 4 + o];
        }
    return fmax(e, 0) / (3 * s->n);
}

/* ---------------------------------------------------------------- RELATIVE gate
 *
 * Why these two figures (measurements: docs/ACQUISITION.md, "The gate"): the MSE over all
 * pairs is dominated by the few pairs no correction explains (specular highlights, colour
 * edges, parallax), whose share grows with the sensor's noise and with the EM's age, so an
 * absolute bound rejects good real frames, and one rejection leaves the next frames an
 * older EM and a larger MSE. Each pair's residual relative to its own reference colour
 * (|M c − r|² / (|r|² + 3 f²), f the quantisation floor of dark channels), averaged over
 * the 90 % of pairs where it is smallest, is moved neither by the scene's brightness nor by
 * a few outliers, and it weighs a dark region as much as a bright one, while a mismatch
 * over a tenth of the pairs or more (another frame's colour, an exposure change over part
 * of the image, a wrong pose) still shows. A wrong pose often leaves too few pairs to fit
 * at all: then the depths say it. */
#define TRIM_KEEP 0.9            /* share of the pairs (smallest residuals) the colour figure keeps */
#define TRIM_FLOOR2 (3 * RATIO_FLOOR * RATIO_FLOOR)
#define TRIM_OCTAVE_BINS 8       /* histogram of the relative residual on its float bits: ~9 % bins */
#define TRIM_MIN_EXP (127 - 40)  /* values below 2^-40 share the first bin, above 2^16 the last */
#define TRIM_BINS ((127 + 16 - TRIM_MIN_EXP) * TRIM_OCTAVE_BINS)
#define GEOMETRY_MIN_AGREE 0.1   /* of the candidates, at least this share agree in depth */
#define GEOMETRY_NEW_SURFACE 0.9 /* this share (or more) in front of the EM: a new surface */

static inline int residual_bin(float v)
{
    union { float f; uint32_t u; } b = {v};
    int k = (int)(b.u >> (23 - 3)) - TRIM_MIN_EXP * TRIM_OCTAVE_BINS; /* exponent and top 3 mantissa bits */
    return k < 0 ? 0 : (k >= TRIM_BINS ? TRIM_BINS - 1 : k);
}

double dynem__trimmed_relative_residual(const float* pairs, uint32_t count, const float M[16])
{
    if (count == 0) return 0;
    /* one pass: per bin, the count and the sum; the kept share then ends inside one bin,
     * taken in proportion (its values differ by < 9 %) */
    uint32_t n[TRIM_BINS] = {0};
    double sum[TRIM_BINS] = {0};
    for (uint32_t k = 0; k < count; ++k) {
        const float *c = pairs + 6 * (size_t)k, *r = c + 3;
        float e2 = 0, r2 = 0;
        for (int o = 0; o < 3; ++o) {
            float e = M[o] * c[0] + M[4 + o] * c[1] + M[8 + o] * c[2] + M[12 + o] - r[o];
            e2 += e * e, r2 += r[o] * r[o];
        }
        const float rel = e2 / (r2 + TRIM_FLOOR2);
        const int b = residual_bin(rel);
        n[b]++, sum[b] += rel;
    }
    const double keep = TRIM_KEEP * count;
    double kept = 0, total = 0;
    for (int b = 0; b < TRIM_BINS && kept < keep; ++b) {
        if (!n[b]) continue;
        const double share = fmin(1.0, (keep - kept) / n[b]);
        kept += share * n[b], total += share * sum[b];
    }
    return total / kept;
}

bool dynem__depths_contradict_em(const dynem__rgbd* im, int min_pairs)
{
    const double n = im->pair_candidates;
    if (n < 4.0 * min_pairs || n == 0) return false; /* too few to judge: new ground */
    return im->pair_count < GEOMETRY_MIN_AGREE * n && im->pair_nearer < GEOMETRY_NEW_SURFACE * n;
}

bool dynem__colour_inverse(const float m[16], float inv[16])
{
    double a = m[0], b = m[4], c = m[8], d = m[1], e = m[5], f = m[9], g = m[2], h = m[6], k = m[10];
    double det = a * (e * k - f * h) - b * (d * k - f * g) + c * (d * h - e * g);
    if (!(fabs(det) >= 1e-6)) return false;
    double r[3][3] = {{(e * k - f * h) / det, (c * h - b * k) / det, (b * f - c * e) / det},
                      {(f * g - d * k) / det, (a * k - c * g) / det, (c * d - a * f) / det},
                      {(d * h - e * g) / det, (b * g - a * h) / det, (a * e - b * d) / det}};
    float out[16] = {0};
    for (int row = 0; row < 3; ++row)
        for (int col = 0; col < 3; ++col) out[col * 4 + row] = (float)r[row][col];
    for (int row = 0; row < 3; ++row)
        out[12 + row] = (float)-(r[row][0] * m[12] + r[row][1] * m[13] + r[row][2] * m[14]);
    out[15] = 1;
    memcpy(inv, out, sizeof out);
    return true;
}
