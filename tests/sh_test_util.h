/* sh_test_util.h — small helpers shared by the SH tests (header-only). */
#ifndef SH_TEST_UTIL_H
#define SH_TEST_UTIL_H

#include "dynem/dynem.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>

/* An EM view of a test's arrays, as dynem_sh_projector_project / update read it. */
#define TU_EM(w_, h_, rgb_, known_) \
    (&(dynem_em_view){.width = (w_), .height = (h_), .colour = (rgb_), .known = (known_)})

#define TPI 3.14159265358979323846

static inline uint64_t tu_rng(uint64_t* s)
{
    *s ^= *s << 13, *s ^= *s >> 7, *s ^= *s << 17;
    return *s;
}
static inline double tu_uniform(uint64_t* s) { return (double)(tu_rng(s) >> 11) * (1.0 / 9007199254740992.0); }

static inline void tu_texel_dir(int W, int H, int u, int v, double d[3])
{
    double t = TPI * (v + 0.5) / H, p = 2 * TPI * (u + 0.5) / W;
    d[0] = sin(t) * sin(p), d[1] = cos(t), d[2] = sin(t) * cos(p);
}

/* max |a − b| / max |b| over n RGB triples */
static inline double tu_rel_dev_fd(int n, const float (*a)[3], const double (*b)[3])
{
    double num = 0, den = 0;
    for (int i = 0; i < n; ++i)
        for (int c = 0; c < 3; ++c) num = fmax(num, fabs(a[i][c] - b[i][c])), den = fmax(den, fabs(b[i][c]));
    return den > 0 ? num / den : num;
}

/* Gauss–Legendre nodes/weights on [-1, 1] by Newton on the Legendre recurrence. */
static inline void tu_gauss_legendre(int n, double* x, double* w)
{
    for (int i = 0; i < n; ++i) {
        double z = cos(TPI * (i + 0.75) / (n + 0.5)), pp = 0;
        for (int it = 0; it < 100; ++it) {
            double p1 = 1, p2 = 0;
            for (int j = 1; j <= n; ++j) {
                double p3 = p2;
                p2 = p1;
                p1 = ((2.0 * j - 1) * z * p2 - (j - 1.0) * p3) / j;
            }
            pp = n * (z * p1 - p2) / (z * z - 1);
            double z1 = z;
            z = z1 - p1 / pp;
            if (fabs(z - z1) < 1e-15) break;
        }
        x[i] = z, w[i] = 2 / ((1 - z * z) * pp * pp);
    }
}

#endif
