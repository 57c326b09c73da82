/* frame.c — stage 1 (paper §4.1): point cloud + colour image → RGB-D image at the depth
 * sensor's resolution. Each confident point is moved into the colour camera, distorted
 * and projected there, the colour image is sampled at that one spot (no full decode) and
 * sRGB-linearised; the point is placed in the RGB-D image through the depth intrinsics
 * and distortion, the closest point winning a pixel. The camera model and checks the
 * other stages share are camera.c's. */
#include "acquire_internal.h"

#include <math.h>
#include <string.h>

/* ---------------------------------------------------------------- sRGB linearisation */

/* Linearisation of an 8-bit-scale value in [0, 255] (NV21 → RGB gives fractions): the
 * sRGB curve's linear segment, and above it a degree-8 polynomial fitted (least squares
 * in relative error, Chebyshev nodes) to ((x + 0.055) / 1.055)^2.4 on [0.04045, 1]: max
 * error 7.9e-6 absolute, 1.7e-5 relative. Branch-free, so yuv_to_linear vectorises with
 * no table gathers (0.13 → 0.05 ms for a 224×172 image's 116k values). NaN and
 * out-of-range values clamp into [0, 255] first. 8-bit RGBA goes through lin8_table. */
static float lin8_table[256];
static void build_tables(void)
{
    for (int i = 0; i < 256; ++i) lin8_table[i] = dynem__srgb_to_linear(i / 255.f);
}
static void ensure_tables(void)
{
    /* Benign race: every thread writes the same values; the flag is set last. */
    static volatile int ready;
    if (!ready) {
        build_tables();
        ready = 1;
    }
}

static inline __attribute__((always_inline)) float lin_from_255(float v)
{
    v = v >= 0 ? v : 0; /* NaN too */
    v = v <= 255 ? v : 255;
    const float x = v * (1.f / 255.f);
    float p = -0.180822008f;
    p = p * x + 0.775721407f, p = p * x - 1.42687181f, p = p * x + 1.51738665f, p = p * x - 1.12840359f;
    p = p * x + 0.930089619f, p = p * x + 0.476161502f, p = p * x + 0.0358889411f, p = p * x + 0.000841362084f;
    return x <= 0.04045f ? x * (1.f / 12.92f) : p;
}

/* ---------------------------------------------------------------- sampling */

/* NV21 byte offsets of pixel (x, y): its luma, and its 2×2 block's V (Cr; U follows) */
static inline __attribute__((always_inline)) int nv21_luma(int x, int y, int luma_stride) { return y * luma_stride + x; }
static inline __attribute__((always_inline)) int nv21_chroma(int x, int y, int chroma_stride)
{
    return (y >> 1) * chroma_stride + (x & ~1);
}

/* Nearest pixel (centres at integer coordinates), linear RGB. (rgbd_build samples NV21
 * images in bulk: nv21_offsets, yuv_to_linear.) */
static inline bool sample_at(const dynem__image* img, float u, float v, float rgb[3])
{
    /* the upper bounds before the cast: a float beyond int range must not be converted */
    if (!(u >= -0.5f && v >= -0.5f && u < img->width - 0.5f && v < img->height - 0.5f)) return false;
    int x = (int)(u + 0.5f), y = (int)(v + 0.5f);
    if (x >= img->width || y >= img->height) return false;
    if (img->format == DYNEM_PIXEL_NV21) {
        float Y = img->planes[0][nv21_luma(x, y, img->strides[0])];
        const uint8_t* vu = img->planes[1] + nv21_chroma(x, y, img->strides[1]);
        float c[3];
        dynem__yuv_to_rgb(Y, vu[1], vu[0], c);
        rgb[0] = lin_from_255(c[0]), rgb[1] = lin_from_255(c[1]), rgb[2] = lin_from_255(c[2]);
    } else {
        const uint8_t* px = img->planes[0] + (size_t)y * img->strides[0] + (size_t)x * 4;
        rgb[0] = lin8_table[px[0]], rgb[1] = lin8_table[px[1]], rgb[2] = lin8_table[px[2]];
    }
    return true;
}

bool dynem__sample_colour(const dynem__image* img, const dynem_intrinsics* ck, const float pc[3], float rgb[3])
{
    float u, v;
    ensure_tables();
    return dynem__project(ck, pc, &u, &v) && sample_at(img, u, v, rgb);
}

/* ---------------------------------------------------------------- batches
 * The same projection for many points at once, branch-free so the compiler vectorises
 * it (cmake/library/acquire.cmake): one form covers 0, 3 and 5 coefficients (the missing
 * ones are zero, which leaves the values of distort() in camera.c unchanged). Points at
 * z ≤ 1e-6 get u = v = −1e9 (outside every image). */
typedef struct lens {
    float fx, fy, cx, cy, k1, k2, k3, p1, p2;
} lens;

static lens lens_of(const dynem_intrinsics* k)
{
    lens l = {k->fx, k->fy, k->cx, k->cy, 0, 0, 0, 0, 0};
    const float* c = k->distortion;
    if (k->distortion_count == 3) l.k1 = c[0], l.k2 = c[1], l.k3 = c[2];
    if (k->distortion_count == 5) l.k1 = c[0], l.k2 = c[1], l.p1 = c[2], l.p2 = c[3], l.k3 = c[4];
    return l;
}

static inline void lens_apply(const lens* l, float X, float Y, float Z, float* u, float* v)
{
    int ok = Z > 1e-6f;
    float inv = 1 / (ok ? Z : 1.f), x = X * inv, y = Y * inv;
    float r2 = x * x + y * y, radial = 1 + r2 * (l->k1 + r2 * (l->k2 + r2 * l->k3));
    float xd = x * radial + 2 * l->p1 * x * y + l->p2 * (r2 + 2 * x * x);
    float yd = y * radial + l->p1 * (r2 + 2 * y * y) + 2 * l->p2 * x * y;
    *u = ok ? l->fx * xd + l->cx : -1e9f;
    *v = ok ? l->fy * yd + l->cy : -1e9f;
}

/* The RGB-D pixel of each point (x, y, z, confidence), or −1: below the confidence
 * threshold, at or behind the sensor, or outside the image (NaN / Inf fail too). */
DYNEM__VECTOR_LOOP
static void pixels_of_points(const lens* restrict l, const float* restrict p, int count, float conf_thr, int W, int H,
                             int32_t* restrict px)
{
    const lens L = *l;
    const float fw = (float)W, fh = (float)H;
    for (int i = 0; i < count; ++i) {
        float x = p[4 * i], y = p[4 * i + 1], z = p[4 * i + 2], c = p[4 * i + 3], u, v;
        lens_apply(&L, x, y, z, &u, &v);
        u += 0.5f, v += 0.5f;
        int in = (c >= conf_thr) & (z > 1e-6f) & (u >= 0) & (v >= 0) & (u < fw) & (v < fh);
        u = in ? u : 0, v = in ? v : 0; /* no cast of an out-of-range float */
        px[i] = in ? (int)v * W + (int)u : -1;
    }
}

/* every pixel's point (planar x, y; z = 0: none) into the colour camera: (u, v, z) planes */
DYNEM__VECTOR_LOOP
static void project_pixels(const lens* restrict l, const float m[16], int n, const float* restrict xyz,
                           const float* restrict depth, float* restrict cu, float* restrict cv, float* restrict cz)
{
    const lens L = *l;
    const float m0 = m[0], m1 = m[1], m2 = m[2], m4 = m[4], m5 = m[5], m6 = m[6], m8 = m[8], m9 = m[9], m10 = m[10];
    const float tx = m[12], ty = m[13], tz = m[14];
    for (int i = 0; i < n; ++i) {
        float z = depth[i];
        int has = z > 0;
        float x = xyz[i], y = xyz[n + i]; /* 0 where no point (rgbd_build clears them) */
        float X = m0 * x + m4 * y + m8 * z + tx, Y = m1 * x + m5 * y + m9 * z + ty, Z = m2 * x + m6 * y + m10 * z + tz;
        Z = has ? Z : 0;
        lens_apply(&L, X, Y, Z, &cu[i], &cv[i]);
        cz[i] = Z;
    }
}

/* ---------------------------------------------------------------- RGB-D image */

void dynem__rgbd_prepare_rays(dynem__rgbd* im, const dynem_intrinsics* dk)
{
    if (im->rays_valid && !memcmp(&im->rays_for, dk, sizeof *dk)) return;
    for (int y = 0; y < im->height; ++y)
        for (int x = 0; x < im->width; ++x) {
            size_t i = (size_t)y * im->width + x;
            dynem__unproject(dk, (float)x, (float)y, &im->rays[2 * i], &im->rays[2 * i + 1]);
        }
    im->rays_for = *dk;
    im->rays_valid = true;
}

DYNEM__VECTOR_LOOP
static void fill_infinity(float* restrict v, size_t n)
{
    for (size_t i = 0; i < n; ++i) v[i] = INFINITY;
}

/* Coarse z-buffer of the points as the colour camera sees them: a grid of the depth
 * image's size laid over the colour image. */
static void colour_occlusion_begin(dynem__rgbd* im, const dynem__image* img)
{
    im->occ_sx = (float)im->width / img->width;
    im->occ_sy = (float)im->height / img->height;
    fill_infinity(im->occ, (size_t)im->width * im->height);
}

/* The occlusion-grid cell of every pixel's colour-image position, branch-free
 * (vectorised); −1: no point, or outside the colour image. */
DYNEM__VECTOR_LOOP
static void occ_cells(int n, const float* restrict cu, const float* restrict cv, const float* restrict depth, int iw,
                      int ih, float sx, float sy, int gw, int gh, int32_t* restrict cell)
{
    const float umax = iw - 0.5f, vmax = ih - 0.5f;
    for (int i = 0; i < n; ++i) {
        float u = cu[i], v = cv[i];
        int in = (depth[i] > 0) & (u >= -0.5f) & (v >= -0.5f) & (u < umax) & (v < vmax); /* NaN fails */
        u = in ? u : 0, v = in ? v : 0; /* no cast of an out-of-range float */
        int cx = (int)((u + 0.5f) * sx), cy = (int)((v + 0.5f) * sy);
        cx = cx < gw ? cx : gw - 1;
        cy = cy < gh ? cy : gh - 1;
        cell[i] = in ? cy * gw + cx : -1;
    }
}

/* occ_min[cell] = min of occ over the cell's 3×3 neighbourhood (clamped at the grid's
 * edges), two separable passes: the occlusion test then reads one cell, not nine. */
DYNEM__VECTOR_LOOP
static void min3_rows(const float* restrict in, float* restrict out, int W, int H)
{
    for (int y = 0; y < H; ++y) {
        const float* r = in + (size_t)y * W;
        float* o = out + (size_t)y * W;
        o[0] = W > 1 ? fminf(r[0], r[1]) : r[0];
        for (int x = 1; x < W - 1; ++x) {
            float m = r[x - 1] < r[x] ? r[x - 1] : r[x];
            o[x] = m < r[x + 1] ? m : r[x + 1];
        }
        if (W > 1) o[W - 1] = fminf(r[W - 2], r[W - 1]);
    }
}

DYNEM__VECTOR_LOOP
static void min3_cols(const float* restrict in, float* restrict out, int W, int H)
{
    for (int y = 0; y < H; ++y) {
        const float* a = in + (size_t)(y > 0 ? y - 1 : y) * W;
        const float* b = in + (size_t)y * W;
        const float* c = in + (size_t)(y < H - 1 ? y + 1 : y) * W;
        float* o = out + (size_t)y * W;
        for (int x = 0; x < W; ++x) {
            float m = a[x] < b[x] ? a[x] : b[x];
            o[x] = m < c[x] ? m : c[x];
        }
    }
}

/* A point at colour-camera depth z whose occlusion cell holds a nearer surface, beyond
 * the noise, is hidden from the colour camera. */
static inline bool hidden_from_colour(float occ_min, float z) { return occ_min < z * 0.97f - 0.01f; }

/* NV21: the byte offsets of every pixel's nearest luma and chroma sample (−1: none: no
 * depth or outside the colour image, cell −1; the cell's bounds are sample_at's), and its
 * depth flag; branch-free (vectorised). */
DYNEM__VECTOR_LOOP
static void nv21_offsets(int n, const float* restrict cu, const float* restrict cv, const float* restrict depth,
                         const int32_t* restrict cell, int luma_stride, int chroma_stride, int32_t* restrict luma,
                         int32_t* restrict chroma, uint8_t* restrict flags)
{
    for (int i = 0; i < n; ++i) {
        const int in = cell[i] >= 0;
        const float u = in ? cu[i] : 0, v = in ? cv[i] : 0; /* no cast of an out-of-range float */
        const int x = (int)(u + 0.5f), y = (int)(v + 0.5f);
        luma[i] = in ? nv21_luma(x, y, luma_stride) : -1;
        chroma[i] = nv21_chroma(x, y, chroma_stride);
        flags[i] = (uint8_t)((depth[i] > 0) * DYNEM__PX_DEPTH);
    }
}

/* RGBA8: the byte offset of every pixel's nearest sample (−1: none: no depth or outside
 * the colour image, cell −1, or sample_at's bounds), and its depth flag; branch-free
 * (vectorised). */
DYNEM__VECTOR_LOOP
static void rgba_offsets(int n, const float* restrict cu, const float* restrict cv, const float* restrict depth,
                         const int32_t* restrict cell, int iw, int ih, int stride, int32_t* restrict offset,
                         uint8_t* restrict flags)
{
    for (int i = 0; i < n; ++i) {
        const int in = cell[i] >= 0;
        const float u = in ? cu[i] : 0, v = in ? cv[i] : 0; /* no cast of an out-of-range float */
        const int x = (int)(u + 0.5f), y = (int)(v + 0.5f);
        offset[i] = (in & (x < iw) & (y < ih)) ? y * stride + 4 * x : -1;
        flags[i] = (uint8_t)((depth[i] > 0) * DYNEM__PX_DEPTH);
    }
}

/* RGBA8: the byte offset of the sample of each colour-image position (u, v), or −1 where
 * sample_at finds none; branch-free (vectorised). */
DYNEM__VECTOR_LOOP
static void rgba_sample_offsets(int n, const float* restrict cu, const float* restrict cv, int iw, int ih, int stride,
                                int32_t* restrict offset)
{
    const float umax = iw - 0.5f, vmax = ih - 0.5f;
    for (int i = 0; i < n; ++i) {
        float u = cu[i], v = cv[i];
        const int in = (u >= -0.5f) & (v >= -0.5f) & (u < umax) & (v < vmax); /* NaN fails */
        u = in ? u : 0, v = in ? v : 0; /* no cast of an out-of-range float */
        const int x = (int)(u + 0.5f), y = (int)(v + 0.5f);
        offset[i] = (in & (x < iw) & (y < ih)) ? y * stride + 4 * x : -1;
    }
}

/* planar Y, Cb, Cr on the 0–255 scale to linear RGB, 3 per pixel (vectorised) */
DYNEM__VECTOR_LOOP
static void yuv_to_linear(int n, const float* restrict Y, const float* restrict U, const float* restrict V,
                          float* restrict rgb)
{
    for (int i = 0; i < n; ++i) {
        float c[3];
        dynem__yuv_to_rgb(Y[i], U[i], V[i], c);
        rgb[3 * i] = lin_from_255(c[0]), rgb[3 * i + 1] = lin_from_255(c[1]), rgb[3 * i + 2] = lin_from_255(c[2]);
    }
}

uint32_t dynem__rgbd_build(dynem__rgbd* im, const float* points, uint32_t count, float conf_thr,
                           const dynem_intrinsics* dk, const dynem__frame_geom* g, const dynem__image* img,
                           const dynem_intrinsics* ck)
{
    ensure_tables();
    size_t n = (size_t)im->width * im->height;
    memset(im->z, 0, n * sizeof *im->z);
    memset(im->xyz, 0, 2 * n * sizeof *im->xyz);
    memset(im->flags, 0, n);
    uint32_t placed = 0;
    const lens dl = lens_of(dk), cl = lens_of(ck);
    enum { CHUNK = 256 };
    int32_t pix[CHUNK];
    for (uint32_t i0 = 0; i0 < count; i0 += CHUNK) {
        int m = count - i0 < CHUNK ? (int)(count - i0) : CHUNK;
        pixels_of_points(&dl, points + 4 * (size_t)i0, m, conf_thr, im->width, im->height, pix);
        for (int k = 0; k < m; ++k) {
            int32_t px = pix[k];
            if (px < 0) continue;
            const float* p = points + 4 * ((size_t)i0 + k);
            float zo = im->z[px];
            if (zo > 0 && zo <= p[2]) continue; /* a closer point holds the pixel */
            placed += zo == 0;
            im->z[px] = p[2];
            im->xyz[px] = p[0], im->xyz[n + px] = p[1];
        }
    }
    /* colour only for the winners: one sample per pixel, skipping points the colour
     * camera cannot see (hidden behind a nearer point from its viewpoint: the baseline
     * between the sensors makes it see behind depth edges differently) */
    const bool nv21 = img->format == DYNEM_PIXEL_NV21;
    colour_occlusion_begin(im, img);
    project_pixels(&cl, g->depth_to_colour, (int)n, im->xyz, im->z, im->cam, im->cam + n, im->cam + 2 * n); /* (u, v, z) planes */
    /* scratch: the EM texel array, which dynem__em_locate fills later */
    int32_t* cell = im->texel;
    occ_cells((int)n, im->cam, im->cam + n, im->z, img->width, img->height, im->occ_sx, im->occ_sy, im->width,
              im->height, cell);
    for (size_t px = 0; px < n; ++px) {
        int32_t k = cell[px];
        if (k < 0) continue;
        float z = im->cam[2 * n + px];
        im->occ[k] = im->occ[k] < z ? im->occ[k] : z;
    }
    /* scratch: the hole-filling sums, which fill_holes reinitialises */
    float* occ_min = im->fill_den;
    min3_rows(im->occ, im->fill_num, im->width, im->height);
    min3_cols(im->fill_num, occ_min, im->width, im->height);
    if (nv21) { /* three passes: where to sample (vectorised), the visible ones' bytes, the conversion (vectorised) */
        int32_t* luma = (int32_t*)im->run_depth; /* scratch: hole filling's, later */
        int32_t* chroma = (int32_t*)im->run_dist;
        nv21_offsets((int)n, im->cam, im->cam + n, im->z, cell, img->strides[0], img->strides[1], luma, chroma,
                     im->flags);
        const uint8_t *Y = img->planes[0], *VU = img->planes[1];
        const float* cz = im->cam + 2 * n;
        float *py = im->pairs, *pu = py + n, *pv = pu + n; /* scratch: the pairs are collected later */
        for (size_t px = 0; px < n; ++px) {
            py[px] = pu[px] = pv[px] = 0; /* pixels without colour: anything harmless */
            if (luma[px] < 0) continue;
            if (hidden_from_colour(occ_min[cell[px]], cz[px])) continue;
            im->flags[px] |= DYNEM__PX_COLOUR;
            py[px] = Y[luma[px]], pu[px] = VU[chroma[px] + 1], pv[px] = VU[chroma[px]]; /* Y, U (Cb), V (Cr) */
        }
        yuv_to_linear((int)n, py, pu, pv, im->rgb);
        return placed;
    }
    /* RGBA8: where to sample (vectorised), then the visible ones' bytes through the table */
    int32_t* offset = (int32_t*)im->run_depth; /* scratch: hole filling's, later */
    rgba_offsets((int)n, im->cam, im->cam + n, im->z, cell, img->width, img->height, img->strides[0], offset,
                 im->flags);
    const uint8_t* rgba = img->planes[0];
    const float* cz = im->cam + 2 * n;
    for (size_t px = 0; px < n; ++px) {
        const int32_t o = offset[px];
        if (o < 0 || hidden_from_colour(occ_min[cell[px]], cz[px])) continue;
        im->flags[px] |= DYNEM__PX_COLOUR;
        float* rgb = &im->rgb[3 * px];
        rgb[0] = lin8_table[rgba[o]], rgb[1] = lin8_table[rgba[o + 1]], rgb[2] = lin8_table[rgba[o + 2]];
    }
    return placed;
}

void dynem__rgbd_colour_filled(dynem__rgbd* im, const dynem__frame_geom* g, const dynem__image* img,
                               const dynem_intrinsics* ck)
{
    ensure_tables();
    const int n = im->width * im->height;
    /* the filled pixels (a few percent) in a list, projected together (vectorised) */
    int32_t* list = im->texel; /* scratch: dynem__em_locate fills it later */
    float* xyz = im->pairs;    /* scratch (3 per listed pixel): the pairs are collected later */
    int count = 0;
    int px = 0;
    for (; px + 8 <= n; px += 8) { /* 8 flags at a time: the filled pixels come in holes */
        uint64_t word;
        memcpy(&word, im->flags + px, sizeof word);
        if (!(word & 0x0101010101010101ull * DYNEM__PX_FILLED)) continue;
        for (int q = px; q < px + 8; ++q) list[count] = q, count += (im->flags[q] & DYNEM__PX_FILLED) != 0;
    }
    for (; px < n; ++px) list[count] = px, count += (im->flags[px] & DYNEM__PX_FILLED) != 0;
    if (!count) return;
    float* depth = xyz + 2 * (size_t)count;
    for (int k = 0; k < count; ++k) {
        const int px = list[k];
        const float z = im->z[px], x = im->rays[2 * (size_t)px] * z, y = im->rays[2 * (size_t)px + 1] * z;
        im->xyz[px] = x, im->xyz[n + px] = y;
        xyz[k] = x, xyz[count + k] = y, depth[k] = z;
    }
    const lens cl = lens_of(ck);
    project_pixels(&cl, g->depth_to_colour, count, xyz, depth, im->cam, im->cam + n, im->cam + 2 * (size_t)n);
    if (img->format != DYNEM_PIXEL_NV21) { /* RGBA8: where (vectorised), then the bytes through the table */
        int32_t* offset = (int32_t*)im->run_depth; /* scratch: hole filling is done */
        rgba_sample_offsets(count, im->cam, im->cam + n, img->width, img->height, img->strides[0], offset);
        const uint8_t* rgba = img->planes[0];
        for (int k = 0; k < count; ++k) {
            const int32_t o = offset[k];
            if (o < 0) continue;
            float* rgb = &im->rgb[3 * (size_t)list[k]];
            rgb[0] = lin8_table[rgba[o]], rgb[1] = lin8_table[rgba[o + 1]], rgb[2] = lin8_table[rgba[o + 2]];
            im->flags[list[k]] |= DYNEM__PX_COLOUR;
        }
        return;
    }
    for (int k = 0; k < count; ++k)
        if (sample_at(img, im->cam[k], im->cam[n + k], &im->rgb[3 * (size_t)list[k]]))
            im->flags[list[k]] |= DYNEM__PX_COLOUR;
}
