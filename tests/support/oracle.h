/* oracle.h — an independent reference of the camera model and the equirect mapping, in
 * double precision, written from the conventions of docs/ARCHITECTURE.md and OpenCV's
 * documented Brown model, not from the library's code (header-only).
 *
 * Tests and the synthetic sequence (tests/support/synth.c) compute their expectations and ground
 * truth with it, so that a wrong but self-consistent camera model or equirect mapping in
 * the library (plugin/camera.c, plugin/envmap.c) cannot pass them. It must never call the
 * library; it reads only the public dynem_intrinsics struct.
 *
 * Camera: OpenCV pinhole + Brown. x' = X/Z, y' = Y/Z, r² = x'² + y'²,
 *   radial = 1 + k1 r² + k2 r⁴ + k3 r⁶,
 *   x'' = x' radial + 2 p1 x'y' + p2 (r² + 2x'²),  y'' = y' radial + p1 (r² + 2y'²) + 2 p2 x'y',
 *   u = fx x'' + cx, v = fy y'' + cy.
 *   distortion_count 3: (k1, k2, k3); 5: (k1, k2, p1, p2, k3) (OpenCV order); 0: none.
 * Equirect: θ = acos(y/|d|), φ = atan2(x, z) wrapped to [0, 2π); texel (u, v) of a W×H
 *   map has its centre at φ = 2π (u + ½)/W, θ = π (v + ½)/H; row 0 is +Y. */
#ifndef DYNEM_TESTS_ORACLE_H
#define DYNEM_TESTS_ORACLE_H

#include "dynem/acquire.h"
#include <math.h>
#include <stdbool.h>
#include <stdint.h>

#define ORACLE_PI 3.14159265358979323846

typedef struct oracle_brown {
    double k1, k2, k3, p1, p2;
} oracle_brown;

/* The named coefficients of the library's distortion array (layout of dynem_intrinsics). */
static inline oracle_brown oracle_brown_of(const dynem_intrinsics* k)
{
    const float* c = k->distortion;
    if (k->distortion_count == 3) return (oracle_brown){.k1 = c[0], .k2 = c[1], .k3 = c[2]};
    if (k->distortion_count == 5) return (oracle_brown){.k1 = c[0], .k2 = c[1], .p1 = c[2], .p2 = c[3], .k3 = c[4]};
    return (oracle_brown){0};
}

/* Normalised undistorted (x', y') → distorted (x'', y''). */
static inline void oracle_distort(const oracle_brown* b, double x, double y, double* xd, double* yd)
{
    const double r2 = x * x + y * y;
    const double radial = 1 + b->k1 * r2 + b->k2 * r2 * r2 + b->k3 * r2 * r2 * r2;
    *xd = x * radial + 2 * b->p1 * x * y + b->p2 * (r2 + 2 * x * x);
    *yd = y * radial + b->p1 * (r2 + 2 * y * y) + 2 * b->p2 * x * y;
}

/* Camera point → pixel; false for a point not in front of the camera (Z ≤ 0). */
static inline bool oracle_project(const dynem_intrinsics* k, const double p[3], double* u, double* v)
{
    if (!(p[2] > 0)) return false;
    const oracle_brown b = oracle_brown_of(k);
    double xd, yd;
    oracle_distort(&b, p[0] / p[2], p[1] / p[2], &xd, &yd);
    *u = k->fx * xd + k->cx;
    *v = k->fy * yd + k->cy;
    return true;
}

/* Pixel → normalised undistorted (x', y') (the ray (x', y', 1)): Newton's method on the
 * distortion with its analytic Jacobian, to a step below 1e-12 (false: no convergence). */
static inline bool oracle_unproject(const dynem_intrinsics* k, double u, double v, double* x, double* y)
{
    const oracle_brown b = oracle_brown_of(k);
    const double xd = (u - k->cx) / k->fx, yd = (v - k->cy) / k->fy;
    double xu = xd, yu = yd;
    for (int it = 0; it < 100; ++it) {
        double fx, fy;
        oracle_distort(&b, xu, yu, &fx, &fy);
        const double r2 = xu * xu + yu * yu;
        const double radial = 1 + b.k1 * r2 + b.k2 * r2 * r2 + b.k3 * r2 * r2 * r2;
        const double dradial = b.k1 + 2 * b.k2 * r2 + 3 * b.k3 * r2 * r2; /* d radial / d r² */
        const double jxx = radial + 2 * xu * xu * dradial + 2 * b.p1 * yu + 6 * b.p2 * xu;
        const double jyy = radial + 2 * yu * yu * dradial + 6 * b.p1 * yu + 2 * b.p2 * xu;
        const double jxy = 2 * xu * yu * dradial + 2 * b.p1 * xu + 2 * b.p2 * yu; /* = jyx */
        const double det = jxx * jyy - jxy * jxy;
        if (!(fabs(det) > 1e-300)) return false;
        const double ex = fx - xd, ey = fy - yd;
        const double sx = (jyy * ex - jxy * ey) / det, sy = (jxx * ey - jxy * ex) / det;
        xu -= sx, yu -= sy;
        if (fabs(sx) < 1e-12 && fabs(sy) < 1e-12) {
            *x = xu, *y = yu;
            return true;
        }
    }
    return false;
}

/* Unit direction of the centre of texel (u, v) of a W×H equirect map. */
static inline void oracle_equirect_dir(int W, int H, int u, int v, double d[3])
{
    const double phi = 2 * ORACLE_PI * (u + 0.5) / W, theta = ORACLE_PI * (v + 0.5) / H;
    d[0] = sin(theta) * sin(phi), d[1] = cos(theta), d[2] = sin(theta) * cos(phi);
}

/* Texel index (v·W + u) of direction d (any length > 0; −1 for d = 0 or non-finite). */
static inline int32_t oracle_equirect_texel(int W, int H, const double d[3])
{
    const double len = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    if (!(len > 0 && len < INFINITY)) return -1;
    double phi = atan2(d[0], d[2]);
    if (phi < 0) phi += 2 * ORACLE_PI;
    const double c = d[1] / len, theta = acos(c > 1 ? 1 : c < -1 ? -1 : c);
    int u = (int)floor(phi * W / (2 * ORACLE_PI)), v = (int)floor(theta * H / ORACLE_PI);
    if (u >= W) u -= W; /* φ rounded up to 2π */
    if (v >= H) v = H - 1; /* θ = π */
    return (int32_t)v * W + u;
}

/* The same for a float direction (as the tests hold points). */
static inline int32_t oracle_equirect_texel_f(int W, int H, const float d[3])
{
    const double dd[3] = {d[0], d[1], d[2]};
    return oracle_equirect_texel(W, H, dd);
}

#endif
