/* colour.c — stages 4–5 (paper §5): paired samples and the colour correction matrix.
 *
 * Pairs: every reliable RGB-D pixel whose EM texel is known and whose range from the EM
 * origin agrees with the stored depth to max_depth_diff (1 cm) pairs its colour c (this
 * frame, linear) with the stored colour r (reference colour space). Only the sums the
 * normal equations need are kept (no per-pair storage).
 *
 * Matrix: X = argmin Σ |Xᵀ c̃ − r|² + Σ λ_k (X − X_prev)_k², c̃ = c (diagonal, 3×3) or (c, 1) (affine);
 * the ridge term pulls whatever the pairs do not determine (one colour, few pairs, all
 * saturated) toward the previous accepted matrix, so the result is always finite and
 * bounded (entries also clamped to ±16). On the gains λ = 1e-3 · tr(Σ c cᵀ)/3 + 1e-6 n
 * + 1e-9, small against a well-spread pair set (eigenvalues O(n · mean |c|²)); on the
 * cross-channel terms and offsets 1e-3 · n, so they move only when the hues demand it.
 * Both make every system positive definite. Solved in double by Cholesky, per output.
 * MSE: mean over pairs and channels of the squared residual, from the same sums. */
#include "acquire_internal.h"

#include <math.h>
#include <string.h>

uint32_t dynem__collect_pairs(const dynem__rgbd* im, const dynem__em* em, float max_depth_diff,
                              const float* M, float max_residual2, dynem__pair_sums* s)
{
    memset(s, 0, sizeof *s);
    /* float accumulators per pixel would lose precision over ~40k pairs; double sums
     * cost little next to the memory traffic. */
    double cc[4][4] = {{0}}, cr[4][3] = {{0}}, rr = 0;
    uint32_t pairs = 0;
    /* float sums over one image row (≤ a few hundred pairs), flushed into double */
    for (int y = 0; y < im->height; ++y) {
        float fcc[10] = {0}, fcr[4][3] = {{0}}, frr = 0, fn = 0;
        for (size_t i = (size_t)y * im->width, end = i + im->width; i < end; ++i) {
            if (!(im->flags[i] & DYNEM__PX_RELIABLE)) continue;
            int32_t t = im->texel[i];
            if (t < 0 || !em->known[t]) continue;
            if (fabsf(em->depth[t] - im->range[i]) > max_depth_diff) continue;
            const float* c = &im->rgb[3 * i];
            const float* r = &em->colour[3 * (size_t)t];
            if (M) { /* second, robust pass: only pairs the first fit explains */
                float e2 = 0;
                for (int o = 0; o < 3; ++o) {
                    float e = M[o] * c[0] + M[4 + o] * c[1] + M[8 + o] * c[2] + M[12 + o] - r[o];
                    e2 += e * e;
                }
                if (e2 > max_residual2) continue;
            }
            fcc[0] += c[0] * c[0], fcc[1] += c[0] * c[1], fcc[2] += c[0] * c[2], fcc[3] += c[0];
            fcc[4] += c[1] * c[1], fcc[5] += c[1] * c[2], fcc[6] += c[1];
            fcc[7] += c[2] * c[2], fcc[8] += c[2];
            for (int o = 0; o < 3; ++o) {
                fcr[0][o] += c[0] * r[o], fcr[1][o] += c[1] * r[o], fcr[2][o] += c[2] * r[o], fcr[3][o] += r[o];
            }
            frr += r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
            fn += 1;
        }
        if (fn == 0) continue;
        cc[0][0] += fcc[0], cc[0][1] += fcc[1], cc[0][2] += fcc[2], cc[0][3] += fcc[3];
        cc[1][1] += fcc[4], cc[1][2] += fcc[5], cc[1][3] += fcc[6];
        cc[2][2] += fcc[7], cc[2][3] += fcc[8], cc[3][3] += fn;
        for (int a = 0; a < 4; ++a)
            for (int o = 0; o < 3; ++o) cr[a][o] += fcr[a][o];
        rr += frr;
        pairs += (uint32_t)fn;
    }
    for (int a = 0; a < 4; ++a)
        for (int b = 0; b < a; ++b) cc[a][b] = cc[b][a];
    s->n = pairs;
    memcpy(s->cc, cc, sizeof cc);
    memcpy(s->cr, cr, sizeof cr);
    s->rr = rr;
    return pairs;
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
