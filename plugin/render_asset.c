/* render_asset.c — baked glTF assets for the renderer: import (dynem/asset.h, when the
 * build has the importer), one render mesh per primitive, the shadow plane, textures
 * decoded with stb_image. See dynem/render.h. */
#include "dynem/render.h"
#include "internal.h"
#include "render_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#if defined(__has_include)
#  if __has_include("dynem/asset.h")
#    define DYNEM_HAVE_ASSET 1
#    include "dynem/asset.h"
#    define STB_IMAGE_STATIC
#    define STB_IMAGE_IMPLEMENTATION
#    define STBI_ONLY_PNG
#    define STBI_ONLY_JPEG
#    if defined(__GNUC__)
/* stb_image with STB_IMAGE_STATIC declares statics it never defines (reported at the end
 * of the file, so this stays on for the whole file) */
#      pragma GCC diagnostic ignored "-Wunused-function"
#      pragma GCC diagnostic push
#      pragma GCC diagnostic ignored "-Wsign-compare"
#    endif
#    include <stb_image.h>
#    if defined(__GNUC__)
#      pragma GCC diagnostic pop
#    endif
#  endif
#endif

struct dynem_render_asset {
    dynem_renderer* renderer;
    int mesh_count;
    dynem_render_mesh** meshes;
    dynem_render_plane* plane;
    dynem_render_asset_info info;
};

void dynem_render_asset_destroy(dynem_render_asset* a)
{
    if (!a) return;
    for (int i = 0; i < a->mesh_count; ++i) dynem_render_mesh_destroy(a->meshes[i]);
    free(a->meshes);
    dynem_render_plane_destroy(a->plane);
    free(a);
}

static void fill_info(dynem_render_asset* a)
{
    dynem_render_asset_info* info = &a->info;
    memset(info, 0, sizeof *info);
    info->mesh_count = a->mesh_count;
    info->has_plane = a->plane != NULL;
    info->bands = a->mesh_count ? dynem_render_mesh_bands(a->meshes[0]) : 0;
    for (int k = 0; k < 3; ++k) info->bounds_min[k] = INFINITY, info->bounds_max[k] = -INFINITY;
    for (int i = 0; i < a->mesh_count; ++i) {
        float lo[3], hi[3];
        uint32_t n = 0;
        dynem__render_mesh_extent(a->meshes[i], lo, hi, &n);
        info->vertex_count += n;
        for (int k = 0; k < 3; ++k)
            info->bounds_min[k] = fminf(info->bounds_min[k], lo[k]), info->bounds_max[k] = fmaxf(info->bounds_max[k], hi[k]);
    }
}

dynem_status dynem_render_asset_from_meshes(dynem_renderer* r, dynem_render_mesh* const* meshes, int count,
                                            dynem_render_plane* plane, dynem_render_asset** out)
{
    dynem_context* ctx = r ? dynem__renderer_context(r) : NULL;
    if (!out) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_asset_from_meshes: out_asset is NULL");
    *out = NULL;
    if (!r || !meshes || count < 1)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_asset_from_meshes: need a renderer and >= 1 mesh");
    for (int i = 0; i < count; ++i)
        if (!meshes[i] || dynem__render_mesh_renderer(meshes[i]) != r)
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_asset_from_meshes: mesh %d is NULL or from another renderer", i);
    if (plane && dynem__render_plane_renderer(plane) != r)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_asset_from_meshes: plane from another renderer");
    dynem_render_asset* a = calloc(1, sizeof *a);
    dynem_render_mesh** list = malloc(sizeof *list * (size_t)count);
    if (!a || !list) {
        free(a), free(list);
        return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "render_asset_from_meshes: out of memory");
    }
    memcpy(list, meshes, sizeof *list * (size_t)count);
    *a = (dynem_render_asset){.renderer = r, .mesh_count = count, .meshes = list, .plane = plane};
    fill_info(a);
    *out = a;
    return DYNEM_OK;
}

dynem_status dynem_render_asset_get_info(const dynem_render_asset* a, dynem_render_asset_info* out)
{
    if (!a || !out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "render_asset_get_info: NULL argument");
    *out = a->info;
    return DYNEM_OK;
}

dynem_status dynem_render_asset_draw(dynem_renderer* r, const dynem_render_asset* a, const dynem_render_frame_desc* d)
{
    if (!r || !a || !d) return dynem__fail(r ? dynem__renderer_context(r) : NULL, DYNEM_ERROR_INVALID_ARGUMENT,
                                           "render_asset_draw: NULL argument");
    if (a->renderer != r)
        return dynem__fail(dynem__renderer_context(r), DYNEM_ERROR_INVALID_ARGUMENT, "render_asset_draw: asset from another renderer");
    dynem_render_frame_desc f;
    dynem_status rs = dynem__read_desc(dynem__renderer_context(r), &f, sizeof f, d, "dynem_render_frame_desc");
    if (rs != DYNEM_OK) return rs;
    f.plane = a->plane;
    for (int i = 0; i < a->mesh_count; ++i) {
        f.mesh = a->meshes[i];
        dynem_status s = dynem_render_frame(r, &f);
        if (s != DYNEM_OK) return s;
        f.clear = 0;
        f.background_rgba8 = NULL;
        f.plane = NULL;
    }
    return DYNEM_OK;
}

#if DYNEM_HAVE_ASSET
static dynem_status upload_primitive(dynem_renderer* r, const dynem_asset* a, const dynem_asset_primitive* p,
                                     int cosine_fallback, dynem_render_mesh** out)
{
    dynem_context* ctx = dynem__renderer_context(r);
    uint32_t* idx = malloc(sizeof *idx * (p->index_count ? p->index_count : 1));
    if (!idx) return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "render_asset_load: out of memory");
    for (uint32_t i = 0; i < p->index_count; ++i) idx[i] = a->indices[p->first_index + i] - p->first_vertex;
    size_t nc = (size_t)a->transfer_bands * a->transfer_bands;
    dynem_render_mesh_desc md = {
        .vertex_count = p->vertex_count, .positions = a->positions + 3 * (size_t)p->first_vertex,
        .normals = a->normals + 3 * (size_t)p->first_vertex, .texcoords = a->texcoords + 2 * (size_t)p->first_vertex,
        .index_count = p->index_count, .indices = idx, .transfer_bands = a->transfer_bands,
        .transfer = a->transfer ? a->transfer + nc * p->first_vertex : NULL, .transfer_stride = (uint32_t)nc,
        .cosine_fallback = cosine_fallback};
    memcpy(md.base_color_factor, p->base_color_factor, sizeof md.base_color_factor);
    if (md.transfer && md.transfer_bands > DYNEM_RENDER_MAX_MESH_BANDS) {
        /* more bands than 16 vertex attributes hold: the stride skips the rest */
        dynem__logf(ctx, DYNEM_LOG_WARN, "render_asset_load: %d-band transfer, shading with the first %d",
                    md.transfer_bands, DYNEM_RENDER_MAX_MESH_BANDS);
        md.transfer_bands = DYNEM_RENDER_MAX_MESH_BANDS;
    }
    uint8_t* texels = NULL;
    if (p->base_color_image >= 0 && (uint32_t)p->base_color_image < a->image_count) {
        const dynem_asset_image* im = &a->images[p->base_color_image];
        int w = 0, h = 0, n = 0;
        if (im->data && im->size < (size_t)1 << 30) texels = stbi_load_from_memory(im->data, (int)im->size, &w, &h, &n, 4);
        if (texels) {
            md.base_color_rgba8 = texels;
            md.base_color_width = (uint32_t)w;
            md.base_color_height = (uint32_t)h;
        } else {
            dynem__logf(ctx, DYNEM_LOG_WARN, "render_asset_load: base colour image %d (%s) not decoded; factor only",
                        p->base_color_image, im->uri ? im->uri : im->mime_type);
        }
    }
    dynem_status s = dynem_render_mesh_create(r, &md, out);
    stbi_image_free(texels);
    free(idx);
    return s;
}

static dynem_status upload_plane(dynem_renderer* r, const dynem_asset* a, dynem_render_plane** out)
{
    dynem_render_plane_desc pd = {.vertex_count = a->plane.vertex_count, .positions = a->plane.positions,
                                  .index_count = a->plane.index_count, .indices = a->plane.indices,
                                  .transfer_bands = a->transfer_bands, .transfer_with = a->plane.transfer_with,
                                  .transfer_without = a->plane.transfer_without,
                                  .transfer_stride = (uint32_t)(a->transfer_bands * a->transfer_bands)};
    if (pd.transfer_bands > DYNEM_RENDER_MAX_PLANE_BANDS) {
        dynem__logf(dynem__renderer_context(r), DYNEM_LOG_INFO,
                    "render_asset_load: shadow plane has %d bands, shading it with %d", pd.transfer_bands,
                    DYNEM_RENDER_MAX_PLANE_BANDS);
        pd.transfer_bands = DYNEM_RENDER_MAX_PLANE_BANDS;
    }
    return dynem_render_plane_create(r, &pd, out);
}
#endif

dynem_status dynem_render_asset_load(dynem_renderer* r, const dynem_render_asset_desc* desc, dynem_render_asset** out)
{
    dynem_context* ctx = r ? dynem__renderer_context(r) : NULL;
    if (!out) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_asset_load: out_asset is NULL");
    *out = NULL;
    if (!r || !desc) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_asset_load: NULL renderer or desc");
    dynem_render_asset_desc local;
    dynem_status s = dynem__read_desc(ctx, &local, sizeof local, desc, "dynem_render_asset_desc");
    if (s != DYNEM_OK) return s;
    const dynem_render_asset_desc* d = &local; /* only the caller's struct_size bytes were read */
    if (!d->path) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "render_asset_load: desc has no path");
#if DYNEM_HAVE_ASSET
    dynem_asset* a = NULL;
    if ((s = dynem_asset_load(ctx, d->path, NULL, &a)) != DYNEM_OK) return s;
    if (!a->transfer_bands && !d->cosine_fallback) {
        dynem_asset_free(a);
        return dynem__fail(ctx, DYNEM_ERROR_FORMAT,
                           "%s has no _DYNEM_T* transfer attributes: bake it with `dynem bake`, or use the cosine "
                           "fallback (--cosine) for plain unshadowed shading",
                           d->path);
    }
    if (!a->primitive_count) {
        dynem_asset_free(a);
        return dynem__fail(ctx, DYNEM_ERROR_FORMAT, "%s has no triangles", d->path);
    }
    dynem_render_mesh** meshes = calloc(a->primitive_count, sizeof *meshes);
    dynem_render_plane* plane = NULL;
    if (!meshes) s = dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "render_asset_load: out of memory");
    for (uint32_t i = 0; s == DYNEM_OK && i < a->primitive_count; ++i)
        s = upload_primitive(r, a, &a->primitives[i], d->cosine_fallback, &meshes[i]);
    if (s == DYNEM_OK && a->transfer_bands && a->plane.vertex_count) s = upload_plane(r, a, &plane);
    if (s == DYNEM_OK) s = dynem_render_asset_from_meshes(r, meshes, (int)a->primitive_count, plane, out);
    if (s != DYNEM_OK) {
        for (uint32_t i = 0; meshes && i < a->primitive_count; ++i) dynem_render_mesh_destroy(meshes[i]);
        dynem_render_plane_destroy(plane);
    }
    free(meshes);
    dynem_asset_free(a);
    return s;
#else
    return dynem__fail(ctx, DYNEM_ERROR_UNSUPPORTED, "render_asset_load %s: this build has no glTF importer (dynem/asset.h)",
                       d->path);
#endif
}
