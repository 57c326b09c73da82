/* render_mesh.c — the renderer's meshes and shadow planes: validation, transfer packing
 * (zero-padded vec4s, or the cosine fallback), the vertex-cache order, upload. */
#include "render_gl.h"
#include "render_internal.h"
#include "dynem/sh.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* ---------------------------------------------------------------------------------
 * Meshes. */

static dynem_status check_geometry(dynem_context* ctx, const char* what, uint32_t vertex_count, const float* positions,
                                   uint32_t index_count, const uint32_t* indices)
{
    if (!vertex_count || !positions)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: vertex_count and positions are required", what);
    if (vertex_count > (1u << 26))
        return dynem__fail(ctx, DYNEM_ERROR_OVERFLOW, "%s: %u vertices is too many", what, vertex_count);
    if (!all_finite(positions, (size_t)vertex_count * 3))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: positions contain NaN or Inf", what);
    if (index_count) {
        if (!indices || index_count % 3)
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: index_count %u needs indices, multiple of 3",
                               what, index_count);
        if (index_count > (1u << 28))
            return dynem__fail(ctx, DYNEM_ERROR_OVERFLOW, "%s: %u indices is too many", what, index_count);
        for (uint32_t i = 0; i < index_count; ++i)
            if (indices[i] >= vertex_count)
                return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: index %u = %u out of range (%u vertices)",
                                   what, i, indices[i], vertex_count);
    } else if (vertex_count % 3) {
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: non-indexed vertex_count %u not a multiple of 3",
                           what, vertex_count);
    }
    return DYNEM_OK;
}

/* Packs transfer into nvec vec4s per vertex (zero-padded); NULL src = unshadowed cosine
 * transfer (Â_l/π) Y_lm(n) from the normals. */
static float* pack_transfer(uint32_t n, int bands, int nvec, const float* src, uint32_t stride, const float* normals)
{
    int coeffs = bands * bands;
    float* out = calloc((size_t)n * nvec * 4, sizeof *out);
    if (!out) return NULL;
    static const double a_hat_over_pi[3] = {1.0, 2.0 / 3.0, 0.25};
    for (uint32_t v = 0; v < n; ++v) {
        float* dst = out + (size_t)v * nvec * 4;
        if (src) {
            memcpy(dst, src + (size_t)v * stride, (size_t)coeffs * sizeof *dst);
        } else {
            double dir[3] = {normals[3 * v], normals[3 * v + 1], normals[3 * v + 2]}, y[9];
            if (dynem_sh_eval_basis_d(3, dir, y) != DYNEM_OK) continue; /* zero normal: black */
            for (int l = 0; l < 3; ++l)
                for (int m = -l; m <= l; ++m) dst[l * (l + 1) + m] = (float)(a_hat_over_pi[l] * y[l * (l + 1) + m]);
        }
    }
    return out;
}

/* Triangle order for vertex reuse: sorted along a Morton curve of the centroids, so
 * neighbouring triangles (sharing vertices) are drawn together. Scanned meshes often
 * come in an order that makes software vertex pipelines (llvmpipe's draw module caches
 * shaded vertices per chunk) shade each vertex several times. Returns a malloc'd copy or
 * NULL (allocation failure). */
typedef struct keyed_triangle {
    uint32_t key, triangle;
} keyed_triangle;

static int by_key(const void* a, const void* b)
{
    const keyed_triangle *x = a, *y = b;
    return x->key != y->key ? (x->key > y->key) - (x->key < y->key) : (x->triangle > y->triangle) - (x->triangle < y->triangle);
}

static uint32_t spread_bits(uint32_t v) /* 10 bits -> every third bit */
{
    v &= 0x3ff;
    v = (v | v << 16) & 0x030000ff;
    v = (v | v << 8) & 0x0300f00f;
    v = (v | v << 4) & 0x030c30c3;
    v = (v | v << 2) & 0x09249249;
    return v;
}

/* Vertex-cache misses of an index order: a direct-mapped cache of 256 entries keyed by
 * the index, like the fetch/shade cache of Mesa's draw module (llvmpipe). */
static size_t cache_misses(const uint32_t* indices, uint32_t count)
{
    uint32_t cache[256];
    memset(cache, 0xff, sizeof cache);
    size_t misses = 0;
    for (uint32_t i = 0; i < count; ++i) {
        uint32_t slot = indices[i] & 255;
        if (cache[slot] != indices[i]) cache[slot] = indices[i], misses++;
    }
    return misses;
}

static uint32_t* locality_order(const float* pos, uint32_t vertex_count, const uint32_t* indices, uint32_t count)
{
    uint32_t tris = count / 3;
    keyed_triangle* keys = malloc(sizeof *keys * (tris ? tris : 1));
    uint32_t* out = malloc(sizeof *out * (count ? count : 1));
    if (!keys || !out) {
        free(keys), free(out);
        return NULL;
    }
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (uint32_t v = 0; v < vertex_count; ++v)
        for (int k = 0; k < 3; ++k) lo[k] = fminf(lo[k], pos[3 * v + k]), hi[k] = fmaxf(hi[k], pos[3 * v + k]);
    for (uint32_t t = 0; t < tris; ++t) {
        uint32_t code = 0;
        for (int k = 0; k < 3; ++k) {
            float c = (pos[3 * indices[3 * t] + k] + pos[3 * indices[3 * t + 1] + k] + pos[3 * indices[3 * t + 2] + k]) / 3;
            float u = hi[k] > lo[k] ? (c - lo[k]) / (hi[k] - lo[k]) : 0;
            code |= spread_bits((uint32_t)fminf(1023, fmaxf(0, u * 1023))) << k;
        }
        keys[t] = (keyed_triangle){code, t};
    }
    qsort(keys, tris, sizeof *keys, by_key);
    for (uint32_t t = 0; t < tris; ++t) memcpy(out + 3 * t, indices + 3 * keys[t].triangle, 3 * sizeof *out);
    free(keys);
    return out;
}

/* Renumbers vertices in first-use order of `indices` (unreferenced ones last): out_idx
 * gets the new indices, perm[new] = old. */
static void renumber(const uint32_t* indices, uint32_t count, uint32_t n, uint32_t* remap, uint32_t* out_idx,
                     uint32_t* perm)
{
    memset(remap, 0xff, sizeof *remap * n);
    uint32_t next = 0;
    for (uint32_t i = 0; i < count; ++i) {
        uint32_t v = indices[i];
        if (remap[v] == UINT32_MAX) remap[v] = next, perm[next++] = v;
        out_idx[i] = remap[v];
    }
    for (uint32_t v = 0; v < n; ++v)
        if (remap[v] == UINT32_MAX) perm[next++] = v;
}

typedef struct upload_arrays {
    uint32_t* indices;
    float *positions, *texcoords, *transfer;
} upload_arrays;

static void upload_arrays_free(upload_arrays* a)
{
    free(a->indices), free(a->positions), free(a->texcoords), free(a->transfer);
    memset(a, 0, sizeof *a);
}

/* The upload order: triangles as given or along the Morton curve, whichever misses the
 * vertex cache less after vertices are renumbered by first use (meshes generated in strips
 * are often best as they are). false (nothing allocated) on allocation failure: the caller
 * uploads the arrays unchanged. */
static bool reorder_for_cache(const dynem_render_mesh_desc* d, const float* packed, int nvec, upload_arrays* out)
{
    uint32_t n = d->vertex_count, count = d->index_count;
    memset(out, 0, sizeof *out);
    uint32_t* morton = locality_order(d->positions, n, d->indices, count);
    uint32_t *remap = malloc(sizeof *remap * n), *perm = malloc(sizeof *perm * n), *perm2 = malloc(sizeof *perm2 * n);
    uint32_t* idx2 = malloc(sizeof *idx2 * count);
    out->indices = malloc(sizeof *out->indices * count);
    out->positions = malloc(sizeof(float) * 3 * n);
    out->texcoords = d->texcoords ? malloc(sizeof(float) * 2 * n) : NULL;
    out->transfer = malloc(sizeof(float) * 4 * nvec * (size_t)n);
    bool ok = morton && remap && perm && perm2 && idx2 && out->indices && out->positions && out->transfer &&
              (!d->texcoords || out->texcoords);
    if (ok) {
        renumber(d->indices, count, n, remap, out->indices, perm);
        renumber(morton, count, n, remap, idx2, perm2);
        if (cache_misses(idx2, count) < cache_misses(out->indices, count)) {
            memcpy(out->indices, idx2, sizeof *idx2 * count);
            memcpy(perm, perm2, sizeof *perm * n);
        }
        for (uint32_t v = 0; v < n; ++v) {
            uint32_t o = perm[v];
            memcpy(out->positions + 3 * (size_t)v, d->positions + 3 * (size_t)o, 3 * sizeof(float));
            if (d->texcoords) memcpy(out->texcoords + 2 * (size_t)v, d->texcoords + 2 * (size_t)o, 2 * sizeof(float));
            memcpy(out->transfer + (size_t)v * 4 * nvec, packed + (size_t)o * 4 * nvec, sizeof(float) * 4 * nvec);
        }
    } else {
        upload_arrays_free(out);
    }
    free(morton), free(remap), free(perm), free(perm2), free(idx2);
    return ok;
}

static GLuint upload_indices(const gl_api* gl, uint32_t count, const uint32_t* indices)
{
    if (!count) return 0;
    GLuint ibo = 0;
    gl->GenBuffers(1, &ibo);
    gl->BindBuffer(GL_ELEMENT_ARRAY_BUFFER, ibo); /* recorded in the bound (own) VAO */
    gl->BufferData(GL_ELEMENT_ARRAY_BUFFER, (GLsizeiptr)count * 4, indices, GL_STATIC_DRAW);
    return ibo;
}

static void upload_base_texture(const gl_api* gl, dynem_render_mesh* m, const dynem_render_mesh_desc* d)
{
    gl->ActiveTexture(GL_TEXTURE0);
    gl->GenTextures(1, &m->texture);
    gl->BindTexture(GL_TEXTURE_2D, m->texture);
    dynem__gl_set_unpack_state(gl);
    gl->TexImage2D(GL_TEXTURE_2D, 0, GL_SRGB8_ALPHA8, (GLsizei)d->base_color_width, (GLsizei)d->base_color_height, 0,
                   GL_RGBA, GL_UNSIGNED_BYTE, d->base_color_rgba8);
    gl->GenerateMipmap(GL_TEXTURE_2D);
    gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_LINEAR);
    gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_REPEAT);
    gl->TexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_REPEAT);
}

static dynem_status check_mesh_desc(dynem_renderer* r, const dynem_render_mesh_desc* d, int* bands, uint32_t* stride)
{
    dynem_context* ctx = r->ctx;
    dynem_status s;
    if ((s = check_geometry(ctx, "render_mesh_create", d->vertex_count, d->positions, d->index_count, d->indices)))
        return s;
    size_t n = d->vertex_count;
    if (d->transfer) {
        if (d->transfer_bands < 1 || d->transfer_bands > DYNEM_RENDER_MAX_MESH_BANDS)
            return dynem__fail(ctx, DYNEM_ERROR_UNSUPPORTED, "render_mesh_create: transfer_bands %d not in 1..%d",
                               d->transfer_bands, DYNEM_RENDER_MAX_MESH_BANDS);
        *bands = d->transfer_bands;
        *stride = d->transfer_stride ? d->transfer_stride : (uint32_t)(*bands * *bands);
        if (*stride < (uint32_t)(*bands * *bands))
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: transfer_stride %u < bands² %d",
                               *stride, *bands * *bands);
        if (!all_finite(d->transfer, n * *stride))
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: transfer contains NaN or Inf");
    } else if (d->cosine_fallback) {
        if (!d->normals)
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT,
                               "render_mesh_create: cosine_fallback needs normals (the mesh has no transfer)");
        if (!all_finite(d->normals, n * 3))
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: normals contain NaN or Inf");
        *bands = 3;
        *stride = 0;
    } else {
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT,
                           "render_mesh_create: the mesh has no SH transfer (bake it with `dynem bake`, or set "
                           "cosine_fallback for plain unshadowed shading)");
    }
    if (d->texcoords && !all_finite(d->texcoords, n * 2))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: texcoords contain NaN or Inf");
    if (d->base_color_rgba8) {
        if (!d->texcoords)
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: base colour texture needs texcoords");
        if (!d->base_color_width || !d->base_color_height || d->base_color_width > 16384 || d->base_color_height > 16384)
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: base colour texture size %ux%u",
                               d->base_color_width, d->base_color_height);
    }
    if (!all_finite(d->base_color_factor, 4))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: base_color_factor not finite");
    return DYNEM_OK;
}

dynem_status dynem_render_mesh_create(dynem_renderer* r, const dynem_render_mesh_desc* desc, dynem_render_mesh** out_mesh)
{
    if (!out_mesh) return dynem__fail(r ? r->ctx : NULL, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: out_mesh is NULL");
    *out_mesh = NULL;
    if (!r || !desc) return dynem__fail(r ? r->ctx : NULL, DYNEM_ERROR_INVALID_ARGUMENT, "render_mesh_create: NULL renderer or desc");
    dynem_render_mesh_desc local;
    dynem_status s = dynem__read_desc(r->ctx, &local, sizeof local, desc, "dynem_render_mesh_desc");
    if (s != DYNEM_OK) return s;
    const dynem_render_mesh_desc* d = &local; /* only the caller's struct_size bytes were read */
    int bands = 0;
    uint32_t stride = 0;
    if ((s = check_mesh_desc(r, d, &bands, &stride)) != DYNEM_OK) return s;
    if (!dynem__gl_context_current(r)) return dynem__fail(r->ctx, DYNEM_ERROR_GL, "render_mesh_create: no current GL context");

    uint32_t n = d->vertex_count;
    int nvec = nvec_for_bands(bands);
    dynem_render_mesh* m = calloc(1, sizeof *m);
    float* packed = pack_transfer(n, bands, nvec, d->transfer, stride, d->normals);
    if (!m || !packed) {
        free(m);
        free(packed);
        return dynem__fail(r->ctx, DYNEM_ERROR_OUT_OF_MEMORY, "render_mesh_create: out of memory (%u vertices)", n);
    }
    *m = (dynem_render_mesh){.renderer = r, .vertex_count = n, .index_count = d->index_count, .bands = bands,
                             .nvec = nvec, .has_texcoords = d->texcoords != NULL};
    for (int k = 0; k < 3; ++k) m->bounds_min[k] = INFINITY, m->bounds_max[k] = -INFINITY;
    for (uint32_t v = 0; v < n; ++v)
        for (int k = 0; k < 3; ++k) {
            m->bounds_min[k] = fminf(m->bounds_min[k], d->positions[3 * v + k]);
            m->bounds_max[k] = fmaxf(m->bounds_max[k], d->positions[3 * v + k]);
        }
    bool factor_zero = !d->base_color_factor[0] && !d->base_color_factor[1] && !d->base_color_factor[2] &&
                       !d->base_color_factor[3];
    for (int i = 0; i < 4; ++i) m->base_color[i] = factor_zero ? 1.0f : d->base_color_factor[i];

    upload_arrays reordered = {0};
    bool use_reordered = d->index_count && reorder_for_cache(d, packed, nvec, &reordered);
    const float* positions = use_reordered ? reordered.positions : d->positions;
    const float* texcoords = use_reordered ? reordered.texcoords : d->texcoords;
    const float* transfer = use_reordered ? reordered.transfer : packed;
    const uint32_t* indices = use_reordered ? reordered.indices : d->indices;

    const gl_api* gl = &r->gl;
    gl_state saved;
    dynem__gl_state_save(r, &saved);
    size_t pos_bytes = (size_t)n * 12, uv_bytes = d->texcoords ? (size_t)n * 8 : 0, t_bytes = (size_t)n * nvec * 16;
    gl->GenVertexArrays(1, &m->vao);
    gl->BindVertexArray(m->vao);
    gl->GenBuffers(1, &m->vbo);
    gl->BindBuffer(GL_ARRAY_BUFFER, m->vbo);
    gl->BufferData(GL_ARRAY_BUFFER, (GLsizeiptr)(pos_bytes + uv_bytes + t_bytes), NULL, GL_STATIC_DRAW);
    gl->BufferSubData(GL_ARRAY_BUFFER, 0, (GLsizeiptr)pos_bytes, positions);
    if (uv_bytes) gl->BufferSubData(GL_ARRAY_BUFFER, (GLintptr)pos_bytes, (GLsizeiptr)uv_bytes, texcoords);
    gl->BufferSubData(GL_ARRAY_BUFFER, (GLintptr)(pos_bytes + uv_bytes), (GLsizeiptr)t_bytes, transfer);
    gl->VertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 12, (const void*)0);
    gl->EnableVertexAttribArray(0);
    if (uv_bytes) {
        gl->VertexAttribPointer(1, 2, GL_FLOAT, GL_FALSE, 8, (const void*)pos_bytes);
        gl->EnableVertexAttribArray(1);
    }
    for (int k = 0; k < nvec; ++k)
        gl->VertexAttribPointer((GLuint)(TRANSFER_LOCATION + k), 4, GL_FLOAT, GL_FALSE, nvec * 16,
                                (const void*)(pos_bytes + uv_bytes + (size_t)k * 16));
    m->ibo = upload_indices(gl, d->index_count, indices);
    gl->BindVertexArray(0);
    if (d->base_color_rgba8) upload_base_texture(gl, m, d);
    upload_arrays_free(&reordered);
    free(packed);
    s = dynem__gl_finish_call(r, &saved, DYNEM_OK, "render_mesh_create");
    if (s != DYNEM_OK) {
        dynem_render_mesh_destroy(m);
        return s;
    }
    *out_mesh = m;
    return DYNEM_OK;
}

void dynem_render_mesh_destroy(dynem_render_mesh* m)
{
    if (!m) return;
    const gl_api* gl = &m->renderer->gl;
    if (dynem__gl_context_current(m->renderer)) {
        gl->DeleteVertexArrays(1, &m->vao);
        gl->DeleteBuffers(1, &m->vbo);
        if (m->ibo) gl->DeleteBuffers(1, &m->ibo);
        if (m->texture) gl->DeleteTextures(1, &m->texture);
    }
    free(m);
}

int dynem_render_mesh_bands(const dynem_render_mesh* m) { return m ? m->bands : 0; }

void dynem__render_mesh_extent(const dynem_render_mesh* m, float lo[3], float hi[3], uint32_t* vertex_count)
{
    memcpy(lo, m->bounds_min, sizeof m->bounds_min);
    memcpy(hi, m->bounds_max, sizeof m->bounds_max);
    *vertex_count = m->vertex_count;
}

dynem_renderer* dynem__render_mesh_renderer(const dynem_render_mesh* m) { return m->renderer; }
dynem_renderer* dynem__render_plane_renderer(const dynem_render_plane* p) { return p->renderer; }

/* Border fade per vertex: smoothstep of the distance to the footprint's bounding
 * rectangle (the two widest axes of the bounds), over `fraction` of its half-size. */
static void plane_fade(const float* pos, uint32_t n, float fraction, float* out)
{
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (uint32_t v = 0; v < n; ++v)
        for (int k = 0; k < 3; ++k) lo[k] = fminf(lo[k], pos[3 * v + k]), hi[k] = fmaxf(hi[k], pos[3 * v + k]);
    int thin = 0;
    for (int k = 1; k < 3; ++k)
        if (hi[k] - lo[k] < hi[thin] - lo[thin]) thin = k;
    int a = (thin + 1) % 3, b = (thin + 2) % 3;
    float half = 0.5f * fminf(hi[a] - lo[a], hi[b] - lo[b]), width = fraction * half;
    for (uint32_t v = 0; v < n; ++v) {
        if (!(fraction > 0) || !(width > 0)) {
            out[v] = 1;
            continue;
        }
        const float* p = pos + 3 * v;
        float d = fminf(fminf(p[a] - lo[a], hi[a] - p[a]), fminf(p[b] - lo[b], hi[b] - p[b]));
        float t = fminf(1, fmaxf(0, d / width));
        out[v] = t * t * (3 - 2 * t);
    }
}

dynem_status dynem_render_plane_create(dynem_renderer* r, const dynem_render_plane_desc* desc,
                                       dynem_render_plane** out_plane)
{
    dynem_context* ctx = r ? r->ctx : NULL;
    if (!out_plane) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_plane_create: out_plane is NULL");
    *out_plane = NULL;
    if (!r || !desc) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_plane_create: NULL renderer or desc");
    dynem_render_plane_desc local;
    dynem_status s = dynem__read_desc(ctx, &local, sizeof local, desc, "dynem_render_plane_desc");
    if (s != DYNEM_OK) return s;
    const dynem_render_plane_desc* d = &local; /* only the caller's struct_size bytes were read */
    if ((s = check_geometry(ctx, "render_plane_create", d->vertex_count, d->positions, d->index_count, d->indices)))
        return s;
    int bands = d->transfer_bands;
    if (bands < 1 || bands > DYNEM_RENDER_MAX_PLANE_BANDS)
        return dynem__fail(ctx, DYNEM_ERROR_UNSUPPORTED, "render_plane_create: transfer_bands %d not in 1..%d", bands,
                           DYNEM_RENDER_MAX_PLANE_BANDS);
    uint32_t stride = d->transfer_stride ? d->transfer_stride : (uint32_t)(bands * bands);
    size_t n = d->vertex_count;
    if (!d->transfer_with || !d->transfer_without)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT,
                           "render_plane_create: transfer_with and transfer_without are required");
    if (stride < (uint32_t)(bands * bands))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_plane_create: transfer_stride %u < bands²", stride);
    if (!all_finite(d->transfer_with, n * stride) || !all_finite(d->transfer_without, n * stride))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_plane_create: transfer contains NaN or Inf");
    if (!isfinite(d->edge_fade) || d->edge_fade > 1)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_plane_create: edge_fade %g not <= 1", d->edge_fade);
    if (!dynem__gl_context_current(r)) return dynem__fail(ctx, DYNEM_ERROR_GL, "render_plane_create: no current GL context");

    int nvec = nvec_for_bands(bands);
    dynem_render_plane* p = calloc(1, sizeof *p);
    float* with = pack_transfer((uint32_t)n, bands, nvec, d->transfer_with, stride, NULL);
    float* without = pack_transfer((uint32_t)n, bands, nvec, d->transfer_without, stride, NULL);
    float* fade = malloc(n * sizeof *fade);
    if (!p || !with || !without || !fade) {
        free(p), free(with), free(without), free(fade);
        return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "render_plane_create: out of memory");
    }
    *p = (dynem_render_plane){.renderer = r, .vertex_count = (uint32_t)n, .index_count = d->index_count,
                              .bands = bands, .nvec = nvec};
    const gl_api* gl = &r->gl;
    gl_state saved;
    dynem__gl_state_save(r, &saved);
    plane_fade(d->positions, (uint32_t)n, d->edge_fade ? d->edge_fade : 0.25f, fade);
    size_t pos_bytes = n * 12, t_bytes = n * nvec * 16, fade_bytes = n * 4;
    gl->GenVertexArrays(1, &p->vao);
    gl->BindVertexArray(p->vao);
    gl->GenBuffers(1, &p->vbo);
    gl->BindBuffer(GL_ARRAY_BUFFER, p->vbo);
    gl->BufferData(GL_ARRAY_BUFFER, (GLsizeiptr)(pos_bytes + 2 * t_bytes + fade_bytes), NULL, GL_STATIC_DRAW);
    gl->BufferSubData(GL_ARRAY_BUFFER, 0, (GLsizeiptr)pos_bytes, d->positions);
    gl->BufferSubData(GL_ARRAY_BUFFER, (GLintptr)pos_bytes, (GLsizeiptr)t_bytes, with);
    gl->BufferSubData(GL_ARRAY_BUFFER, (GLintptr)(pos_bytes + t_bytes), (GLsizeiptr)t_bytes, without);
    gl->BufferSubData(GL_ARRAY_BUFFER, (GLintptr)(pos_bytes + 2 * t_bytes), (GLsizeiptr)fade_bytes, fade);
    gl->VertexAttribPointer(0, 3, GL_FLOAT, GL_FALSE, 12, (const void*)0);
    gl->EnableVertexAttribArray(0);
    gl->VertexAttribPointer(PLANE_FADE_LOCATION, 1, GL_FLOAT, GL_FALSE, 4, (const void*)(pos_bytes + 2 * t_bytes));
    gl->EnableVertexAttribArray(PLANE_FADE_LOCATION);
    for (int k = 0; k < nvec; ++k) {
        gl->VertexAttribPointer((GLuint)(1 + k), 4, GL_FLOAT, GL_FALSE, nvec * 16,
                                (const void*)(pos_bytes + (size_t)k * 16));
        gl->VertexAttribPointer((GLuint)(PLANE_WITHOUT_LOCATION + k), 4, GL_FLOAT, GL_FALSE, nvec * 16,
                                (const void*)(pos_bytes + t_bytes + (size_t)k * 16));
    }
    p->ibo = upload_indices(gl, d->index_count, d->indices);
    gl->BindVertexArray(0);
    free(with);
    free(without);
    free(fade);
    s = dynem__gl_finish_call(r, &saved, DYNEM_OK, "render_plane_create");
    if (s != DYNEM_OK) {
        dynem_render_plane_destroy(p);
        return s;
    }
    *out_plane = p;
    return DYNEM_OK;
}

void dynem_render_plane_destroy(dynem_render_plane* p)
{
    if (!p) return;
    if (dynem__gl_context_current(p->renderer)) {
        p->renderer->gl.DeleteVertexArrays(1, &p->vao);
        p->renderer->gl.DeleteBuffers(1, &p->vbo);
        if (p->ibo) p->renderer->gl.DeleteBuffers(1, &p->ibo);
    }
    free(p);
}
