/* envmap.c — stage 6 (paper §6.1): the equirect RGB-D environment map and its update.
 *
 * Mapping (docs/ARCHITECTURE.md): direction d from the origin, θ = acos(y) from +Y,
 * φ = atan2(x, z) wrapped to [0, 2π); texel (u, v) = (⌊φ W / 2π⌋, ⌊θ H / π⌋), u wraps
 * at the seam (φ = 0 = +Z), v clamps at the poles. Depth = range from the origin.
 *
 * Which pixels are written: those linked to all four grid neighbours, i.e. inside one
 * surface: each neighbour has an EM location, the sensor depths agree (3 % + 1 cm) and
 * both or neither clip (a channel above exposure_high). A pixel on a depth edge or on
 * the border of a clipped region samples a colour that may belong to the other side
 * (the colour pixel is up to half a pixel off, and a clipped light is 4–5× brighter than
 * its surround), and its direction from the origin is the least certain; the pixels
 * around it still cover the texels near the edge in other frames.
 *
 * Gaps: a depth pixel spans ~1.6 texels on a wall 2 m away, so one frame's pixels leave
 * one-texel gaps between their texels; a farther surface seen from the device through
 * such a gap (the wall over a panel's top edge, hidden from the origin) would land there
 * and stay. When a written pixel's linked right (lower) neighbour lands exactly two
 * texels to the right (below), the texel between gets their mean, through the same rules.
 *
 * Measured on acquire.frame (synthetic sweep, the same seen set): colour error
 * 6.3 → 4.2 %, texels holding the wrong surface 1.5 → 0.3 %, coverage 96.2 → 96.1 %,
 * for ~0.3 ms. Drawing the RGB-D image as triangles instead (every texel between linked
 * pixels filled) gets 3.8 % and 99 % coverage, but took 2.7–3.7 ms a frame in scalar C,
 * past the 2 ms budget (see the closing note of issue 3).
 *
 * Rules for a corrected pixel of range r on the ray of unit direction û, device at D,
 * s = (D − o)·û its projection on the ray, stored depth p:
 *  - trusted sphere |D − o| ≤ trusted_radius: replace colour, average depth (no checks);
 *  - backface: s > r, or s > p, means the device sits beyond the surface along the ray
 *    and sees its back (the side the origin does not see): skipped;
 *  - unknown texel: written;
 *  - nearer surface r < p − 3σ(r): it hides the stored one: colour and depth replaced;
 *  - same surface |r − p| ≤ 3σ(r) (σ the depth noise model, so noisy re-observations
 *    still update): colour replaced, depth = (p + r)/2 (the paper's mean; averaging a
 *    nearer surface's depth with the one it hides would leave neither's);
 *  - farther surface: removal only when the device is within removal_distance of the ray
 *    o + t·û (t ≥ 0), i.e. the sensor's frustum really contains the old surface: colour
 *    and depth replaced (the old surface is gone, averaging would keep half of it);
 *  - otherwise skipped. */
#include "acquire_internal.h"

#include <math.h>
#include <string.h>

#define PI_F 3.14159265358979f

/* atan2 from Abramowitz & Stegun 4.4.49 (|error| ≤ 2e-8 on [0, 1]) plus octant
 * folding: ~5× faster than libm's and accurate to float precision. */
static inline float fast_atan2(float y, float x)
{
    float ax = fabsf(x), ay = fabsf(y);
    float mx = ax > ay ? ax : ay, mn = ax > ay ? ay : ax;
    float a = mn / (mx > 0 ? mx : 1.f), s = a * a;
    float r = a * (1.f + s * (-0.3333314528f + s * (0.1999355085f + s * (-0.1420889944f +
              s * (0.1065626393f + s * (-0.0752896400f + s * (0.0429096138f + s * (-0.0161657367f +
              s * 0.0028662257f))))))));
    r = ay > ax ? 0.5f * PI_F - r : r;
    r = x < 0 ? PI_F - r : r;
    return y < 0 ? -r : r;
}

float dynem__atan2(float y, float x) { return fast_atan2(y, x); }

static inline int32_t texel_of(int width, int height, const float d[3])
{
    float phi = fast_atan2(d[0], d[2]);
    if (phi < 0) phi += 2 * PI_F;
    float theta = fast_atan2(sqrtf(d[0] * d[0] + d[2] * d[2]), d[1]);
    int u = (int)(phi * (width / (2 * PI_F)));
    int v = (int)(theta * (height / PI_F));
    if (u >= width) u -= width;
    if (u < 0) u = 0;
    if (v >= height) v = height - 1;
    if (v < 0) v = 0;
    return (int32_t)v * width + u;
}

int32_t dynem__em_texel(int width, int height, const float d[3]) { return texel_of(width, height, d); }

void dynem__em_texel_dir(int width, int height, int32_t texel, float d[3])
{
    int u = texel % width, v = texel / width;
    double phi = 2 * 3.14159265358979323846 * (u + 0.5) / width;
    double theta = 3.14159265358979323846 * (v + 0.5) / height;
    d[0] = (float)(sin(theta) * sin(phi));
    d[1] = (float)cos(theta);
    d[2] = (float)(sin(theta) * cos(phi));
}

void dynem__em_clear(dynem__em* em)
{
    size_t n = (size_t)em->width * em->height;
    memset(em->colour, 0, n * 3 * sizeof(float));
    memset(em->depth, 0, n * sizeof(float));
    memset(em->known, 0, n);
    memset(em->stamp, 0, n);
    em->changed_count = 0;
    em->known_count = 0;
    em->frame_stamp = 0;
}

/* Branch-free over every pixel (a select keeps the invalid ones harmless) so that the
 * compiler vectorises it: atan2, sqrt and the division for 4–8 pixels at once. In:
 * texel[i] = 1 where the pixel has depth and colour; out: its texel or −1. */
DYNEM__VECTOR_LOOP
static void locate(int n, const float* restrict xyz, const float* restrict depth, const float m[16], const float o[3],
                   int W, int H, float* restrict along, float* restrict range, int32_t* restrict texel)
{
    const float Dx = m[12] - o[0], Dy = m[13] - o[1], Dz = m[14] - o[2]; /* the device, from the origin */
    const float m0 = m[0], m1 = m[1], m2 = m[2], m4 = m[4], m5 = m[5], m6 = m[6], m8 = m[8], m9 = m[9], m10 = m[10];
    const float tx = m[12] - o[0], ty = m[13] - o[1], tz = m[14] - o[2];
    const float su = W / (2 * PI_F), sv = H / PI_F;
    for (int i = 0; i < n; ++i) {
        int valid = texel[i];
        /* xyz of other pixels may hold anything (NaN included): select, then compute */
        float x = xyz[i], y = xyz[n + i], z = depth[i];
        x = valid ? x : 0, y = valid ? y : 0, z = valid ? z : 0;
        float dx = m0 * x + m4 * y + m8 * z + tx, dy = m1 * x + m5 * y + m9 * z + ty, dz = m2 * x + m6 * y + m10 * z + tz;
        float r = sqrtf(dx * dx + dy * dy + dz * dz);
        valid &= r >= 1e-3f; /* at the origin: no direction */
        float inv = 1 / (valid ? r : 1.f);
        float ux = dx * inv, uy = dy * inv, uz = dz * inv;
        along[i] = Dx * ux + Dy * uy + Dz * uz;
        range[i] = r;
        float phi = fast_atan2(ux, uz);
        phi = phi < 0 ? phi + 2 * PI_F : phi;
        float theta = fast_atan2(sqrtf(ux * ux + uz * uz), uy);
        int u = (int)(phi * su), v = (int)(theta * sv);
        u = u >= W ? u - W : u;
        u = u < 0 ? 0 : u;
        v = v >= H ? H - 1 : (v < 0 ? 0 : v);
        texel[i] = valid ? v * W + u : -1;
    }
}

/* 1 where the pixel has colour and depth (measured or filled), else 0 */
DYNEM__VECTOR_LOOP
static void locate_mask(int n, const uint8_t* restrict flags, int32_t* restrict mask)
{
    for (int i = 0; i < n; ++i) {
        int f = flags[i];
        mask[i] = ((f & DYNEM__PX_COLOUR) != 0) & ((f & (DYNEM__PX_DEPTH | DYNEM__PX_FILLED)) != 0);
    }
}

void dynem__em_locate(dynem__rgbd* im, const dynem__em* em, const dynem__frame_geom* g)
{
    const int n = im->width * im->height;
    locate_mask(n, im->flags, im->texel);
    locate(n, im->xyz, im->z, g->depth_to_world, em->origin, em->width, em->height, im->along, im->range, im->texel);
}

/* M c, clamped at 0, for every pixel (planar out), and whether a channel clips (above
 * clip before correction), branch-free (vectorised). */
DYNEM__VECTOR_LOOP
static void correct_all(int n, const float* restrict rgb, const float M[16], float clip, float* restrict out,
                        uint8_t* restrict clipped)
{
    const float m0 = M[0], m1 = M[1], m2 = M[2], m4 = M[4], m5 = M[5], m6 = M[6], m8 = M[8], m9 = M[9], m10 = M[10],
                t0 = M[12], t1 = M[13], t2 = M[14];
    for (int i = 0; i < n; ++i) {
        float r = rgb[3 * i], g = rgb[3 * i + 1], b = rgb[3 * i + 2];
        float o0 = m0 * r + m4 * g + m8 * b + t0, o1 = m1 * r + m5 * g + m9 * b + t1, o2 = m2 * r + m6 * g + m10 * b + t2;
        out[i] = o0 > 0 ? o0 : 0, out[n + i] = o1 > 0 ? o1 : 0, out[2 * n + i] = o2 > 0 ? o2 : 0;
        clipped[i] = (uint8_t)((r > clip) | (g > clip) | (b > clip));
    }
}

/* Links (DYNEM__LINK_*) of one row of pixels, branch-free (vectorised): two neighbours
 * lie on one surface when both have EM locations, both or neither clip, and their sensor
 * depths differ by at most 3 % + 1 cm (a plane at 80° incidence changes depth by ~3 % per
 * pixel; the noise at 4 m is 3.4 cm, 0.85 %; a depth edge jumps by many times either). */
#define LINK_RELATIVE 0.03f
#define LINK_ABSOLUTE 0.01f
DYNEM__VECTOR_LOOP
static void link_row(int w, const int32_t* restrict texel, const float* restrict z, const uint8_t* restrict clipped,
                     bool last_row, uint8_t* restrict links)
{
    for (int x = 0; x < w; ++x) {
        /* out-of-grid neighbours read the pixel itself; the masks drop those links */
        const int right = x + 1 < w ? x + 1 : x, down = last_row ? x : x + w;
        const float za = z[x], zb = z[right], zd = z[down];
        const int va = texel[x] >= 0, vb = texel[right] >= 0, vd = texel[down] >= 0;
        const float mb = za < zb ? za : zb, md = za < zd ? za : zd;
        int lr = va & vb & (clipped[x] == clipped[right]) & (fabsf(za - zb) <= LINK_RELATIVE * mb + LINK_ABSOLUTE);
        int ld = va & vd & (clipped[x] == clipped[down]) & (fabsf(za - zd) <= LINK_RELATIVE * md + LINK_ABSOLUTE);
        lr &= x + 1 < w;
        ld &= !last_row;
        links[x] = (uint8_t)(lr * DYNEM__LINK_RIGHT | ld * DYNEM__LINK_DOWN);
    }
}

/* One pixel through the rules at the top of the file. Known ⇔ depth > 0 (ranges are
 * ≥ 1 mm, see locate), which spares the known array a cache line per pixel. */
static inline void apply_rules(dynem__em* em, const dynem__em_rules* rules, bool trusted, float D2, float rem2,
                               int32_t t, const float c[3], float r, float s)
{
    const float p = em->depth[t];
    float depth = r;
    if (trusted) {
        depth = p > 0 ? 0.5f * (p + r) : r;
    } else {
        if (s > r) return;     /* backface of the current observation */
        if (p > 0) {
            if (s > p) return; /* backface of the stored surface */
            const float tol = 3 * (rules->noise_a + rules->noise_b * r * r);
            if (r > p + tol) { /* farther: removal, or nothing */
                /* distance² of the device from the ray o + t·û, t ≥ 0: |D|² − s² (s > 0), else |D|² */
                const float sp = s > 0 ? s : 0;
                if (D2 - sp * sp > rem2) return;
            } else if (r >= p - tol) {
                depth = 0.5f * (p + r); /* the same surface (a nearer one replaces) */
            }
        }
    }
    float* dst = &em->colour[3 * (size_t)t];
    dst[0] = c[0], dst[1] = c[1], dst[2] = c[2];
    em->depth[t] = depth;
    if (!(p > 0)) em->known[t] = 1, em->known_count++;
    if (em->stamp[t] != em->frame_stamp) {
        em->stamp[t] = (uint8_t)em->frame_stamp;
        em->changed[em->changed_count++] = (uint32_t)t;
    }
}

uint32_t dynem__em_update(dynem__em* em, dynem__rgbd* im, const float M[16], const dynem__frame_geom* g,
                          const dynem__em_rules* rules)
{
    if (++em->frame_stamp > 255) { /* wrap: every 255 frames, one clear (2 MB at 2000×1000) */
        memset(em->stamp, 0, (size_t)em->width * em->height);
        em->frame_stamp = 1;
    }
    em->changed_count = 0;
    const float D[3] = {g->device[0] - em->origin[0], g->device[1] - em->origin[1], g->device[2] - em->origin[2]};
    const float D2 = D[0] * D[0] + D[1] * D[1] + D[2] * D[2];
    const bool trusted = sqrtf(D2) <= rules->trusted_radius;
    const float rem2 = rules->removal_distance * rules->removal_distance;
    const int w = im->width, h = im->height;
    const size_t n = (size_t)w * h;
    /* scratch: frame.c's colour-camera planes and z-buffer, no longer needed */
    float* corrected = im->cam;
    uint8_t* clipped = (uint8_t*)im->occ;
    correct_all((int)n, im->rgb, M, rules->clip, corrected, clipped);
    for (int y = 0; y < h; ++y)
        link_row(w, im->texel + (size_t)y * w, im->z + (size_t)y * w, clipped + (size_t)y * w, y + 1 == h,
                 im->links + (size_t)y * w);
    const int all = DYNEM__LINK_RIGHT | DYNEM__LINK_DOWN;
    for (int y = 1; y + 1 < h; ++y) {
        const uint8_t* L = im->links + (size_t)y * w;
        for (int x = 1; x + 1 < w; ++x) {
            const int i = y * w + x;
            if (i + 16 < (int)n) { /* scattered texels, an EM far bigger than the caches: fetch ahead */
                int32_t ta = im->texel[i + 16];
                if (ta >= 0) __builtin_prefetch(&em->colour[3 * (size_t)ta], 1), __builtin_prefetch(&em->depth[ta], 1),
                    __builtin_prefetch(&em->stamp[ta], 1);
            }
            if ((L[x] & all) != all || !(L[x - 1] & DYNEM__LINK_RIGHT) || !(L[x - w] & DYNEM__LINK_DOWN)) continue;
            const float c[3] = {corrected[i], corrected[n + i], corrected[2 * n + i]};
            const int32_t t = im->texel[i];
            apply_rules(em, rules, trusted, D2, rem2, t, c, im->range[i], im->along[i]);
            /* a one-texel gap to the linked right / lower neighbour's texel: their mean */
            const int j[2] = {i + 1, i + w};
            const int32_t step[2] = {1, em->width};
            for (int k = 0; k < 2; ++k) {
                const int q = j[k];
                if (im->texel[q] - t != 2 * step[k]) continue;
                const float m[3] = {0.5f * (c[0] + corrected[q]), 0.5f * (c[1] + corrected[n + q]),
                                    0.5f * (c[2] + corrected[2 * n + q])};
                apply_rules(em, rules, trusted, D2, rem2, t + step[k], m, 0.5f * (im->range[i] + im->range[q]),
                            0.5f * (im->along[i] + im->along[q]));
            }
        }
    }
    return em->changed_count;
}
