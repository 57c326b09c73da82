/* render_scene.c — procedural test scenes and the CPU reference rasteriser (double). */
#include "render_scene.h"

#include "dynem/sh.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

double dynem_scene_a_hat(int l)
{
    if (l == 0) return M_PI;
    if (l == 1) return 2 * M_PI / 3;
    if (l % 2) return 0;
    /* 2π (−1)^(l/2−1) / ((l+2)(l−1)) · l! / (2^l ((l/2)!)²), the ratio built iteratively */
    double binom = 1; /* l! / (2^l ((l/2)!)^2) */
    for (int k = 1; k <= l / 2; ++k) binom *= (double)(2 * k - 1) / (2 * k);
    double sign = (l / 2 - 1) % 2 ? -1 : 1;
    return 2 * M_PI * sign / ((l + 2.0) * (l - 1.0)) * binom;
}

static void analytic_transfer(int bands, const double n[3], double k, float* out)
{
    double y[DYNEM_SH_MAX_COEFFS];
    if (dynem_sh_eval_basis_d(bands, n, y) != DYNEM_OK) {
        memset(out, 0, sizeof(float) * bands * bands);
        return;
    }
    for (int l = 0; l < bands; ++l)
        for (int m = -l; m <= l; ++m) out[l * (l + 1) + m] = (float)(k * dynem_scene_a_hat(l) / M_PI * y[l * (l + 1) + m]);
}

static int alloc_mesh(dynem_scene_mesh* m, uint32_t nv, uint32_t ni, int bands, int plane)
{
    memset(m, 0, sizeof *m);
    m->vertex_count = nv;
    m->index_count = ni;
    m->bands = bands;
    m->positions = calloc((size_t)nv * 3, sizeof(float));
    m->normals = calloc((size_t)nv * 3, sizeof(float));
    m->texcoords = calloc((size_t)nv * 2, sizeof(float));
    m->indices = calloc(ni, sizeof(uint32_t));
    m->transfer = calloc((size_t)nv * bands * bands, sizeof(float));
    if (plane) {
        m->transfer_without = calloc((size_t)nv * bands * bands, sizeof(float));
        m->occlusion = calloc(nv, sizeof(float));
    }
    if (!m->positions || !m->normals || !m->texcoords || !m->indices || !m->transfer ||
        (plane && (!m->transfer_without || !m->occlusion))) {
        dynem_scene_mesh_free(m);
        return -1;
    }
    return 0;
}

void dynem_scene_mesh_free(dynem_scene_mesh* m)
{
    if (!m) return;
    free(m->positions), free(m->normals), free(m->texcoords), free(m->indices);
    free(m->transfer), free(m->transfer_without), free(m->occlusion);
    memset(m, 0, sizeof *m);
}

static void grid_indices(uint32_t* idx, int cols, int rows)
{
    size_t k = 0;
    for (int j = 0; j < rows; ++j)
        for (int i = 0; i < cols; ++i) {
            uint32_t a = (uint32_t)(j * (cols + 1) + i), b = a + 1, c = a + (uint32_t)(cols + 1), d = c + 1;
            idx[k++] = a, idx[k++] = c, idx[k++] = b;
            idx[k++] = b, idx[k++] = c, idx[k++] = d;
        }
}

/* Sphere-topology grid with radius function; normals area-weighted from the triangles. */
static int radial_mesh(int slices, int stacks, const float c[3], int bands, double (*radius)(double, double, double),
                       double r0, dynem_scene_mesh* out)
{
    uint32_t nv = (uint32_t)((slices + 1) * (stacks + 1)), ni = (uint32_t)(slices * stacks * 6);
    if (alloc_mesh(out, nv, ni, bands, 0)) return -1;
    for (int j = 0; j <= stacks; ++j)
        for (int i = 0; i <= slices; ++i) {
            double theta = M_PI * j / stacks, phi = 2 * M_PI * i / slices;
            double d[3] = {sin(theta) * sin(phi), cos(theta), sin(theta) * cos(phi)};
            double r = radius ? radius(theta, phi, r0) : r0;
            size_t v = (size_t)j * (slices + 1) + i;
            for (int a = 0; a < 3; ++a) out->positions[3 * v + a] = (float)(c[a] + r * d[a]);
            out->texcoords[2 * v] = (float)i / slices;
            out->texcoords[2 * v + 1] = (float)j / stacks;
        }
    grid_indices(out->indices, slices, stacks);
    double* n = calloc((size_t)nv * 3, sizeof *n);
    if (!n) {
        dynem_scene_mesh_free(out);
        return -1;
    }
    for (uint32_t t = 0; t < ni; t += 3) {
        const float* p[3];
        for (int k = 0; k < 3; ++k) p[k] = out->positions + 3 * out->indices[t + k];
        double e1[3], e2[3];
        for (int a = 0; a < 3; ++a) e1[a] = p[1][a] - p[0][a], e2[a] = p[2][a] - p[0][a];
        double f[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
        for (int k = 0; k < 3; ++k)
            for (int a = 0; a < 3; ++a) n[3 * out->indices[t + k] + a] += f[a];
    }
    /* the seam and the poles: vertices that coincide share one normal */
    for (int j = 0; j <= stacks; ++j) {
        size_t first = (size_t)j * (slices + 1), last = first + slices;
        for (int a = 0; a < 3; ++a) n[3 * first + a] = n[3 * last + a] = n[3 * first + a] + n[3 * last + a];
    }
    for (int pole = 0; pole < 2; ++pole) {
        size_t row = pole ? (size_t)stacks * (slices + 1) : 0;
        double s[3] = {0, 0, 0};
        for (int i = 0; i < slices; ++i)
            for (int a = 0; a < 3; ++a) s[a] += n[3 * (row + i) + a];
        for (int i = 0; i <= slices; ++i)
            for (int a = 0; a < 3; ++a) n[3 * (row + i) + a] = s[a];
    }
    for (uint32_t v = 0; v < nv; ++v) {
        double* q = n + 3 * v;
        double len = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
        for (int a = 0; a < 3; ++a) q[a] = len > 0 ? q[a] / len : 0;
        for (int a = 0; a < 3; ++a) out->normals[3 * v + a] = (float)q[a];
        analytic_transfer(bands, q, 1.0, out->transfer + (size_t)v * bands * bands);
    }
    free(n);
    return 0;
}

int dynem_scene_sphere(int slices, int stacks, float r, const float c[3], int bands, dynem_scene_mesh* out)
{
    return radial_mesh(slices, stacks, c, bands, NULL, r, out);
}

static double blob_radius(double theta, double phi, double r0)
{
    return r0 * (1 + 0.12 * sin(3 * theta) * cos(4 * phi) + 0.06 * cos(5 * theta) + 0.04 * sin(7 * phi) * sin(theta));
}

int dynem_scene_blob(int bands, dynem_scene_mesh* out)
{
    const float c[3] = {0, 0.085f, 0};
    return radial_mesh(255, 136, c, bands, blob_radius, 0.075, out); /* 256 × 137 = 35,072 vertices */
}

int dynem_scene_plane(int res, float half, float y, float cx, float cz, float r, int bands, dynem_scene_mesh* out)
{
    uint32_t nv = (uint32_t)((res + 1) * (res + 1)), ni = (uint32_t)(res * res * 6);
    if (alloc_mesh(out, nv, ni, bands, 1)) return -1;
    const double up[3] = {0, 1, 0};
    for (int j = 0; j <= res; ++j)
        for (int i = 0; i <= res; ++i) {
            size_t v = (size_t)j * (res + 1) + i;
            double x = cx - half + 2.0 * half * i / res, z = cz - half + 2.0 * half * j / res;
            out->positions[3 * v] = (float)x, out->positions[3 * v + 1] = y, out->positions[3 * v + 2] = (float)z;
            double dx = x - cx, dz = z - cz, d2 = dx * dx + dz * dz, d = sqrt(d2);
            double k = 1 - 0.85 * exp(-d2 / (r * r));
            double tilt = 0.6 * exp(-d2 / (r * r));
            double n[3] = {d > 0 ? tilt * dx / d : 0, 1, d > 0 ? tilt * dz / d : 0};
            double len = sqrt(n[0] * n[0] + 1 + n[2] * n[2]);
            for (int a = 0; a < 3; ++a) n[a] /= len, out->normals[3 * v + a] = (float)n[a];
            out->occlusion[v] = (float)k;
            out->texcoords[2 * v] = (float)i / res, out->texcoords[2 * v + 1] = (float)j / res;
            analytic_transfer(bands, n, k, out->transfer + v * bands * bands);
            analytic_transfer(bands, up, 1.0, out->transfer_without + v * bands * bands);
        }
    grid_indices(out->indices, res, res);
    return 0;
}

void dynem_scene_lighting(int bands, float* out)
{
    const double ambient[3] = {0.20, 0.22, 0.26}, key[3] = {2.3, 1.95, 1.4};
    double d[3] = {-0.45, 0.75, 0.5}, y[DYNEM_SH_MAX_COEFFS];
    dynem_sh_eval_basis_d(bands, d, y);
    for (int l = 0; l < bands; ++l)
        for (int m = -l; m <= l; ++m) {
            int k = l * (l + 1) + m;
            double g = exp(-l * (l + 1) / 16.0);
            for (int c = 0; c < 3; ++c) out[3 * k + c] = (float)(key[c] * g * y[k] + (k == 0 ? ambient[c] * 2 * sqrt(M_PI) : 0));
        }
}

void dynem_scene_vertex_radiance(const dynem_scene_mesh* m, const double rot[9], int bands, const float* sh,
                                 const float* k_or_null, double* out)
{
    double y[DYNEM_SH_MAX_COEFFS];
    for (uint32_t v = 0; v < m->vertex_count; ++v) {
        const float* n = m->normals + 3 * v;
        double w[3];
        for (int i = 0; i < 3; ++i) w[i] = rot[i] * n[0] + rot[3 + i] * n[1] + rot[6 + i] * n[2];
        double s[3] = {0, 0, 0};
        if (dynem_sh_eval_basis_d(bands, w, y) == DYNEM_OK)
            for (int l = 0; l < bands; ++l)
                for (int mm = -l; mm <= l; ++mm) {
                    int k = l * (l + 1) + mm;
                    for (int c = 0; c < 3; ++c) s[c] += dynem_scene_a_hat(l) / M_PI * y[k] * sh[3 * k + c];
                }
        double kv = k_or_null ? k_or_null[v] : 1.0;
        for (int c = 0; c < 3; ++c) out[3 * v + c] = kv * s[c];
    }
}

double dynem_srgb_encode(double c)
{
    c = c < 0 ? 0 : c > 1 ? 1 : c;
    return c <= 0.0031308 ? 12.92 * c : 1.055 * pow(c, 1 / 2.4) - 0.055;
}

double dynem_srgb_decode(double e) { return e <= 0.04045 ? e / 12.92 : pow((e + 0.055) / 1.055, 2.4); }

/* ---------------------------------------------------------------------------------- */

static void mat_mul4(const double* a, const double* b, double* out)
{
    double t[16];
    for (int c = 0; c < 4; ++c)
        for (int r = 0; r < 4; ++r) {
            double s = 0;
            for (int k = 0; k < 4; ++k) s += a[k * 4 + r] * b[c * 4 + k];
            t[c * 4 + r] = s;
        }
    memcpy(out, t, sizeof t);
}

/* clip = P · V · M, written out from the OpenCV model (independent of the library). */
static void clip_from_object(const dynem_ref_frame* f, double out[16])
{
    const dynem_camera* c = &f->camera;
    const dynem_intrinsics* k = &c->intrinsics;
    double n = f->near_plane ? f->near_plane : 0.05, fa = f->far_plane ? f->far_plane : 100.0;
    double P[16] = {0};
    P[0] = 2 * k->fx / c->width, P[8] = 2 * (k->cx + 0.5) / c->width - 1;
    P[5] = -2 * k->fy / c->height, P[9] = 1 - 2 * (k->cy + 0.5) / c->height;
    P[10] = (fa + n) / (fa - n), P[14] = -2 * fa * n / (fa - n), P[11] = 1;
    double pose[16], V[16], M[16];
    int zero = 1;
    for (int i = 0; i < 16; ++i) zero &= c->pose[i] == 0;
    for (int i = 0; i < 16; ++i) pose[i] = zero ? (i % 5 == 0) : c->pose[i];
    memset(V, 0, sizeof V);
    for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) V[b * 4 + a] = pose[a * 4 + b];
    for (int a = 0; a < 3; ++a) V[12 + a] = -(pose[a * 4] * pose[12] + pose[a * 4 + 1] * pose[13] + pose[a * 4 + 2] * pose[14]);
    V[15] = 1;
    zero = 1;
    for (int i = 0; i < 16; ++i) zero &= f->model[i] == 0;
    for (int i = 0; i < 16; ++i) M[i] = zero ? (i % 5 == 0) : f->model[i];
    mat_mul4(V, M, out);
    mat_mul4(P, out, out);
}

typedef struct raster_vertex {
    double x, y, z, inv_w; /* window coords (y up, GL), NDC depth, 1/w */
} raster_vertex;

static void project(const double mvp[16], const float* p, int w, int h, raster_vertex* out)
{
    double c[4];
    for (int r = 0; r < 4; ++r) c[r] = mvp[r] * p[0] + mvp[4 + r] * p[1] + mvp[8 + r] * p[2] + mvp[12 + r];
    out->inv_w = 1 / c[3];
    out->x = (c[0] * out->inv_w + 1) * 0.5 * w;
    out->y = (c[1] * out->inv_w + 1) * 0.5 * h;
    out->z = c[2] * out->inv_w;
}

/* Calls back per covered pixel centre with perspective-correct barycentrics. */
typedef void (*pixel_fn)(void* user, int x, int y_gl, double z, const double bary[3], uint32_t tri);

static void rasterise(const dynem_scene_mesh* m, const double mvp[16], int w, int h, pixel_fn fn, void* user)
{
    for (uint32_t t = 0; t < m->index_count; t += 3) {
        raster_vertex v[3];
        int behind = 0;
        for (int k = 0; k < 3; ++k) {
            project(mvp, m->positions + 3 * m->indices[t + k], w, h, &v[k]);
            behind |= !(v[k].inv_w > 0);
        }
        if (behind) continue; /* test scenes keep geometry in front of the camera */
        double area = (v[1].x - v[0].x) * (v[2].y - v[0].y) - (v[2].x - v[0].x) * (v[1].y - v[0].y);
        if (fabs(area) < 1e-12) continue;
        double minx = fmin(v[0].x, fmin(v[1].x, v[2].x)), maxx = fmax(v[0].x, fmax(v[1].x, v[2].x));
        double miny = fmin(v[0].y, fmin(v[1].y, v[2].y)), maxy = fmax(v[0].y, fmax(v[1].y, v[2].y));
        int x0 = (int)fmax(0, floor(minx)), x1 = (int)fmin(w - 1, ceil(maxx));
        int y0 = (int)fmax(0, floor(miny)), y1 = (int)fmin(h - 1, ceil(maxy));
        for (int y = y0; y <= y1; ++y)
            for (int x = x0; x <= x1; ++x) {
                double px = x + 0.5, py = y + 0.5, l[3];
                for (int k = 0; k < 3; ++k) {
                    const raster_vertex *a = &v[(k + 1) % 3], *b = &v[(k + 2) % 3];
                    l[k] = ((b->x - a->x) * (py - a->y) - (px - a->x) * (b->y - a->y)) / area;
                }
                if (l[0] < 0 || l[1] < 0 || l[2] < 0) continue;
                double z = l[0] * v[0].z + l[1] * v[1].z + l[2] * v[2].z;
                if (z < -1 || z > 1) continue;
                double pc[3], s = 0;
                for (int k = 0; k < 3; ++k) pc[k] = l[k] * v[k].inv_w, s += pc[k];
                for (int k = 0; k < 3; ++k) pc[k] /= s;
                fn(user, x, y, z, pc, t);
            }
    }
}

typedef struct ref_state {
    const dynem_ref_frame* f;
    const dynem_scene_mesh* m;
    double* depth;
    double* colour; /* linear-encoded output in [0,1], 3 per pixel (already display-encoded) */
    uint8_t* mask;
    double* alpha;
    int w, h;
    double minv[9], off[3];
} ref_state;

static void object_pixel(void* user, int x, int y, double z, const double b[3], uint32_t t)
{
    ref_state* s = user;
    size_t p = (size_t)(s->h - 1 - y) * s->w + x;
    if (z >= s->depth[p]) return;
    s->depth[p] = z;
    double ref[3];
    for (int c = 0; c < 3; ++c) {
        double sum = 0;
        for (int k = 0; k < 3; ++k) sum += b[k] * s->f->radiance[3 * s->m->indices[t + k] + c];
        ref[c] = s->f->albedo[c] * sum;
    }
    for (int r = 0; r < 3; ++r) {
        double live = s->minv[r] * ref[0] + s->minv[3 + r] * ref[1] + s->minv[6 + r] * ref[2] + s->off[r];
        s->colour[3 * p + r] = dynem_srgb_encode(live);
    }
    if (s->mask) s->mask[p] = 2;
}

static void plane_pixel(void* user, int x, int y, double z, const double b[3], uint32_t t)
{
    ref_state* s = user;
    size_t p = (size_t)(s->h - 1 - y) * s->w + x;
    if (z > s->depth[p]) return;
    double ew = 0, eo = 0, fade = 0;
    for (int k = 0; k < 3; ++k) {
        uint32_t v = s->m->indices[t + k];
        ew += b[k] * s->f->e_with[v];
        eo += b[k] * s->f->e_without[v];
        fade += b[k] * (s->f->fade ? s->f->fade[v] : 1.0);
    }
    double a = eo > 1e-8 ? fmin(1, fmax(0, 1 - ew / eo)) * fade : 0;
    a *= s->f->shadow_opacity ? s->f->shadow_opacity : 1;
    for (int c = 0; c < 3; ++c) {
        double sc = dynem_srgb_encode(s->f->shadow_color[c]);
        s->colour[3 * p + c] = sc * a + s->colour[3 * p + c] * (1 - a);
    }
    if (s->mask) s->mask[p] = 1;
    if (s->alpha) s->alpha[p] = a;
}

static void invert_correction(const double* corr, double minv[9], double off[3])
{
    double m[9], b[3] = {0, 0, 0};
    int zero = 1;
    for (int i = 0; i < 12; ++i) zero &= corr[i] == 0;
    for (int i = 0; i < 9; ++i) m[i] = zero ? (i % 4 == 0) : corr[i];
    if (!zero)
        for (int i = 0; i < 3; ++i) b[i] = corr[9 + i];
    /* Gauss–Jordan on the 3×3 (column-major m[c*3+r]) */
    double a[3][6];
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 6; ++c) a[r][c] = c < 3 ? m[c * 3 + r] : (c - 3 == r);
    for (int c = 0; c < 3; ++c) {
        int piv = c;
        for (int r = c + 1; r < 3; ++r)
            if (fabs(a[r][c]) > fabs(a[piv][c])) piv = r;
        for (int k = 0; k < 6; ++k) {
            double t = a[c][k];
            a[c][k] = a[piv][k], a[piv][k] = t;
        }
        double d = a[c][c];
        for (int k = 0; k < 6; ++k) a[c][k] /= d;
        for (int r = 0; r < 3; ++r)
            if (r != c) {
                double f = a[r][c];
                for (int k = 0; k < 6; ++k) a[r][k] -= f * a[c][k];
            }
    }
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) minv[c * 3 + r] = a[r][3 + c];
    for (int r = 0; r < 3; ++r) off[r] = -(minv[r] * b[0] + minv[3 + r] * b[1] + minv[6 + r] * b[2]);
}

void dynem_ref_render(const dynem_ref_frame* f, uint8_t* out, uint8_t* mask, double* alpha_out)
{
    int w = (int)f->camera.width, h = (int)f->camera.height;
    size_t n = (size_t)w * h;
    ref_state s = {.f = f, .w = w, .h = h, .mask = mask, .alpha = alpha_out};
    s.depth = malloc(n * sizeof *s.depth);
    s.colour = malloc(n * 3 * sizeof *s.colour);
    if (!s.depth || !s.colour) {
        free(s.depth), free(s.colour);
        return;
    }
    for (size_t p = 0; p < n; ++p) {
        s.depth[p] = 1.0;
        for (int c = 0; c < 3; ++c) s.colour[3 * p + c] = f->background ? f->background[4 * p + c] / 255.0 : 0;
        if (mask) mask[p] = 0;
        if (alpha_out) alpha_out[p] = -1;
    }
    invert_correction(f->correction, s.minv, s.off);
    double mvp[16];
    clip_from_object(f, mvp);
    if (f->plane) {
        s.m = f->plane;
        rasterise(f->plane, mvp, w, h, plane_pixel, &s);
    }
    if (f->mesh) {
        s.m = f->mesh;
        rasterise(f->mesh, mvp, w, h, object_pixel, &s);
    }
    for (size_t p = 0; p < n; ++p) {
        for (int c = 0; c < 3; ++c) out[4 * p + c] = (uint8_t)lrint(fmin(1, fmax(0, s.colour[3 * p + c])) * 255);
        out[4 * p + 3] = 255;
    }
    free(s.depth);
    free(s.colour);
}

void dynem_scene_look_at(const double eye[3], const double target[3], float pose[16])
{
    double z[3], x[3], y[3], down[3] = {0, -1, 0};
    for (int a = 0; a < 3; ++a) z[a] = target[a] - eye[a];
    double len = sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2]);
    for (int a = 0; a < 3; ++a) z[a] /= len;
    x[0] = down[1] * z[2] - down[2] * z[1], x[1] = down[2] * z[0] - down[0] * z[2], x[2] = down[0] * z[1] - down[1] * z[0];
    len = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    for (int a = 0; a < 3; ++a) x[a] /= len;
    y[0] = z[1] * x[2] - z[2] * x[1], y[1] = z[2] * x[0] - z[0] * x[2], y[2] = z[0] * x[1] - z[1] * x[0];
    memset(pose, 0, 16 * sizeof *pose);
    for (int a = 0; a < 3; ++a) {
        pose[a] = (float)x[a], pose[4 + a] = (float)y[a], pose[8 + a] = (float)z[a], pose[12 + a] = (float)eye[a];
    }
    pose[15] = 1;
}

double dynem_ref_psnr(const uint8_t* a, const uint8_t* ref, const uint8_t* mask, int w, int h, int want, int* count)
{
    double se = 0;
    int n = 0;
    for (int y = 1; y < h - 1; ++y)
        for (int x = 1; x < w - 1; ++x) {
            int inside = 1;
            for (int dy = -1; dy <= 1 && inside; ++dy)
                for (int dx = -1; dx <= 1; ++dx) inside &= mask[(size_t)(y + dy) * w + x + dx] == want;
            if (!inside) continue;
            for (int c = 0; c < 3; ++c) {
                double e = (double)a[((size_t)y * w + x) * 4 + c] - ref[((size_t)y * w + x) * 4 + c];
                se += e * e;
            }
            n++;
        }
    if (count) *count = n;
    double mse = n ? se / (3.0 * n) : 0;
    return mse > 0 ? 10 * log10(255.0 * 255.0 / mse) : 99;
}

int dynem_scene_analytic_transfer(dynem_scene_mesh* m, int bands)
{
    free(m->transfer);
    m->bands = bands;
    m->transfer = calloc((size_t)m->vertex_count * bands * bands, sizeof(float));
    if (!m->transfer) return -1;
    for (uint32_t v = 0; v < m->vertex_count; ++v) {
        double n[3] = {m->normals[3 * v], m->normals[3 * v + 1], m->normals[3 * v + 2]};
        analytic_transfer(bands, n, 1.0, m->transfer + (size_t)v * bands * bands);
    }
    return 0;
}
