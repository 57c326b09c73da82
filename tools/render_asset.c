/* render_asset.c — assets for the tools' renders (see render_asset.h). */
#include "render_asset.h"

#include "render_scene.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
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

static int fail(char* err, size_t err_size, const char* fmt, ...)
{
    if (err && err_size) {
        va_list ap;
        va_start(ap, fmt);
        vsnprintf(err, err_size, fmt, ap);
        va_end(ap);
    }
    return -1;
}

void dynem_render_asset_free(dynem_render_asset* a)
{
    if (!a) return;
    for (int i = 0; i < a->mesh_count; ++i) dynem_render_mesh_destroy(a->meshes[i]);
    free(a->meshes);
    dynem_render_plane_destroy(a->plane);
    memset(a, 0, sizeof *a);
}

static void bounds_of(const float* p, uint32_t n, float lo[3], float hi[3])
{
    for (int k = 0; k < 3; ++k) lo[k] = INFINITY, hi[k] = -INFINITY;
    for (uint32_t v = 0; v < n; ++v)
        for (int k = 0; k < 3; ++k)
            if (isfinite(p[3 * v + k])) lo[k] = fminf(lo[k], p[3 * v + k]), hi[k] = fmaxf(hi[k], p[3 * v + k]);
}

int dynem_render_asset_procedural(dynem_context* ctx, dynem_renderer* r, const char* name, dynem_render_asset* out,
                                  char* err, size_t err_size)
{
    (void)ctx;
    memset(out, 0, sizeof *out);
    dynem_scene_mesh mesh, plane;
    const float centre[3] = {0, 0.1f, 0};
    int bands = 5;
    if (!strcmp(name, "sphere")) {
        if (dynem_scene_sphere(96, 48, 0.1f, centre, bands, &mesh)) return fail(err, err_size, "out of memory");
    } else if (!strcmp(name, "blob")) {
        if (dynem_scene_blob(bands, &mesh)) return fail(err, err_size, "out of memory");
    } else {
        return fail(err, err_size, "unknown procedural mesh '%s' (sphere or blob)", name);
    }
    if (dynem_scene_plane(48, 0.3f, 0.0f, 0, 0, 0.12f, bands, &plane)) {
        dynem_scene_mesh_free(&mesh);
        return fail(err, err_size, "out of memory");
    }
    out->meshes = calloc(1, sizeof *out->meshes);
    dynem_render_mesh_desc md = {.vertex_count = mesh.vertex_count, .positions = mesh.positions,
                                 .normals = mesh.normals, .index_count = mesh.index_count, .indices = mesh.indices,
                                 .transfer_bands = bands, .transfer = mesh.transfer,
                                 .base_color_factor = {0.8f, 0.75f, 0.7f, 1}};
    dynem_render_plane_desc pd = {.vertex_count = plane.vertex_count, .positions = plane.positions,
                                  .index_count = plane.index_count, .indices = plane.indices, .transfer_bands = bands,
                                  .transfer_with = plane.transfer, .transfer_without = plane.transfer_without};
    int rc = 0;
    if (!out->meshes || dynem_render_mesh_create(r, &md, &out->meshes[0]) != DYNEM_OK ||
        dynem_render_plane_create(r, &pd, &out->plane) != DYNEM_OK)
        rc = fail(err, err_size, "upload: %s", dynem_last_error());
    else {
        out->mesh_count = 1;
        out->bands = bands;
        out->vertex_count = mesh.vertex_count;
        bounds_of(mesh.positions, mesh.vertex_count, out->bounds_min, out->bounds_max);
    }
    dynem_scene_mesh_free(&mesh);
    dynem_scene_mesh_free(&plane);
    if (rc) {
        if (out->meshes && !out->mesh_count) out->mesh_count = out->meshes[0] ? 1 : 0;
        dynem_render_asset_free(out);
    }
    return rc;
}

#if DYNEM_HAVE_ASSET
static int upload_primitive(dynem_renderer* r, const dynem_asset* a, const dynem_asset_primitive* p,
                            int cosine_fallback, dynem_render_mesh** out, char* err, size_t err_size)
{
    uint32_t* idx = malloc(sizeof *idx * (p->index_count ? p->index_count : 1));
    if (!idx) return fail(err, err_size, "out of memory");
    for (uint32_t i = 0; i < p->index_count; ++i) idx[i] = a->indices[p->first_index + i] - p->first_vertex;
    size_t nc = (size_t)a->transfer_bands * a->transfer_bands;
    dynem_render_mesh_desc md = {
        .vertex_count = p->vertex_count, .positions = a->positions + 3 * (size_t)p->first_vertex,
        .normals = a->normals + 3 * (size_t)p->first_vertex, .texcoords = a->texcoords + 2 * (size_t)p->first_vertex,
        .index_count = p->index_count, .indices = idx, .transfer_bands = a->transfer_bands,
        .transfer = a->transfer ? a->transfer + nc * p->first_vertex : NULL, .transfer_stride = (uint32_t)nc,
        .cosine_fallback = cosine_fallback};
    if (md.transfer && md.transfer_bands > DYNEM_RENDER_MAX_MESH_BANDS) {
        /* more bands than 16 vertex attributes hold: shade with the first 7 (the rest of
         * each vertex's coefficients is skipped by the stride) */
        fprintf(stderr, "dynem: asset has %d-band transfer, the renderer uses the first %d\n", md.transfer_bands,
                DYNEM_RENDER_MAX_MESH_BANDS);
        md.transfer_bands = DYNEM_RENDER_MAX_MESH_BANDS;
    }
    memcpy(md.base_color_factor, p->base_color_factor, sizeof md.base_color_factor);
    uint8_t* texels = NULL;
    if (p->base_color_image >= 0 && (uint32_t)p->base_color_image < a->image_count) {
        const dynem_asset_image* im = &a->images[p->base_color_image];
        int w = 0, h = 0, n = 0;
        if (im->data && im->size < (size_t)1 << 30)
            texels = stbi_load_from_memory(im->data, (int)im->size, &w, &h, &n, 4);
        if (texels) {
            md.base_color_rgba8 = texels;
            md.base_color_width = (uint32_t)w;
            md.base_color_height = (uint32_t)h;
        } else {
            fprintf(stderr, "dynem: base colour image %d not decoded (%s); using the factor only\n",
                    p->base_color_image, im->uri ? im->uri : im->mime_type);
        }
    }
    int rc = dynem_render_mesh_create(r, &md, out) == DYNEM_OK ? 0 : fail(err, err_size, "%s", dynem_last_error());
    stbi_image_free(texels);
    free(idx);
    return rc;
}
#endif

int dynem_render_asset_load(dynem_context* ctx, dynem_renderer* r, const char* path, int cosine_fallback,
                            dynem_render_asset* out, char* err, size_t err_size)
{
    memset(out, 0, sizeof *out);
#if DYNEM_HAVE_ASSET
    dynem_asset* a = NULL;
    if (dynem_asset_load(ctx, path, NULL, &a) != DYNEM_OK) return fail(err, err_size, "%s", dynem_last_error());
    int rc = 0;
    if (!a->transfer_bands && !cosine_fallback)
        rc = fail(err, err_size,
                  "%s has no _DYNEM_T* transfer attributes: bake it with `dynem bake`, or pass --cosine for plain "
                  "unshadowed shading",
                  path);
    if (!rc && !(out->meshes = calloc(a->primitive_count ? a->primitive_count : 1, sizeof *out->meshes)))
        rc = fail(err, err_size, "out of memory");
    for (uint32_t i = 0; !rc && i < a->primitive_count; ++i) {
        rc = upload_primitive(r, a, &a->primitives[i], cosine_fallback, &out->meshes[i], err, err_size);
        if (!rc) out->mesh_count++;
    }
    if (!rc && a->transfer_bands && a->plane.vertex_count) {
        dynem_render_plane_desc pd = {.vertex_count = a->plane.vertex_count, .positions = a->plane.positions,
                                      .index_count = a->plane.index_count, .indices = a->plane.indices,
                                      .transfer_bands = a->transfer_bands, .transfer_with = a->plane.transfer_with,
                                      .transfer_without = a->plane.transfer_without};
        if (pd.transfer_bands > DYNEM_RENDER_MAX_PLANE_BANDS) {
            fprintf(stderr, "dynem: shadow plane has %d bands, the renderer takes %d: shading it with %d\n",
                    pd.transfer_bands, DYNEM_RENDER_MAX_PLANE_BANDS, DYNEM_RENDER_MAX_PLANE_BANDS);
            pd.transfer_stride = (uint32_t)(pd.transfer_bands * pd.transfer_bands);
            pd.transfer_bands = DYNEM_RENDER_MAX_PLANE_BANDS;
        }
        if (dynem_render_plane_create(r, &pd, &out->plane) != DYNEM_OK)
            rc = fail(err, err_size, "shadow plane: %s", dynem_last_error());
    }
    if (!rc) {
        out->bands = out->mesh_count ? dynem_render_mesh_bands(out->meshes[0]) : 0;
        out->vertex_count = a->vertex_count;
        memcpy(out->bounds_min, a->bounds_min, sizeof out->bounds_min);
        memcpy(out->bounds_max, a->bounds_max, sizeof out->bounds_max);
        if (!out->mesh_count) rc = fail(err, err_size, "%s has no triangles", path);
    }
    dynem_asset_free(a);
    if (rc) dynem_render_asset_free(out);
    return rc;
#else
    (void)ctx, (void)r, (void)cosine_fallback;
    return fail(err, err_size, "cannot load %s: this build has no glTF importer (dynem/asset.h); use --procedural",
                path);
#endif
}

dynem_status dynem_render_asset_draw(dynem_renderer* r, const dynem_render_asset* a, const dynem_render_frame_desc* d)
{
    dynem_render_frame_desc f = *d;
    f.plane = a->plane;
    if (!a->mesh_count) return dynem_render_frame(r, &f);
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

int dynem_sh_json_read(const char* path, int* bands, float** coeffs, char* err, size_t err_size)
{
    *coeffs = NULL;
    FILE* fp = fopen(path, "rb");
    if (!fp) return fail(err, err_size, "cannot open %s", path);
    fseek(fp, 0, SEEK_END);
    long size = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    if (size <= 0 || size > (64L << 20)) {
        fclose(fp);
        return fail(err, err_size, "%s: empty or too large", path);
    }
    char* text = malloc((size_t)size + 1);
    size_t got = text ? fread(text, 1, (size_t)size, fp) : 0;
    fclose(fp);
    if (!text || got != (size_t)size) {
        free(text);
        return fail(err, err_size, "%s: read failed", path);
    }
    text[size] = 0;
    cJSON* root = cJSON_Parse(text);
    free(text);
    int rc = 0;
    const cJSON* jb = root ? cJSON_GetObjectItemCaseSensitive(root, "bands") : NULL;
    const cJSON* jc = root ? cJSON_GetObjectItemCaseSensitive(root, "coeffs") : NULL;
    if (!root) rc = fail(err, err_size, "%s: not JSON", path);
    else if (!cJSON_IsNumber(jb) || jb->valuedouble < 1 || jb->valuedouble > 16 || jb->valuedouble != (int)jb->valuedouble)
        rc = fail(err, err_size, "%s: \"bands\" must be an integer in 1..16", path);
    else if (!cJSON_IsArray(jc) || cJSON_GetArraySize(jc) != jb->valueint * jb->valueint)
        rc = fail(err, err_size, "%s: \"coeffs\" must hold bands² = %d [r, g, b] triples", path,
                  jb->valueint * jb->valueint);
    if (!rc) {
        int n = jb->valueint * jb->valueint, k = 0;
        float* c = malloc(sizeof *c * 3 * (size_t)n);
        if (!c) rc = fail(err, err_size, "out of memory");
        const cJSON* triple = NULL;
        cJSON_ArrayForEach(triple, jc)
        {
            if (rc) break;
            if (!cJSON_IsArray(triple) || cJSON_GetArraySize(triple) != 3) {
                rc = fail(err, err_size, "%s: coeffs[%d] is not [r, g, b]", path, k);
                break;
            }
            for (int ch = 0; ch < 3; ++ch) {
                const cJSON* v = cJSON_GetArrayItem(triple, ch);
                if (!cJSON_IsNumber(v) || !isfinite(v->valuedouble)) {
                    rc = fail(err, err_size, "%s: coeffs[%d][%d] is not a finite number", path, k, ch);
                    break;
                }
                c[3 * k + ch] = (float)v->valuedouble;
            }
            k++;
        }
        if (rc) free(c);
        else *coeffs = c, *bands = jb->valueint;
    }
    cJSON_Delete(root);
    return rc;
}

void dynem_render_default_camera(const float lo[3], const float hi[3], uint32_t width, uint32_t height,
                                 dynem_render_camera* out)
{
    double centre[3], radius = 0;
    for (int k = 0; k < 3; ++k) {
        centre[k] = 0.5 * (lo[k] + hi[k]);
        radius += 0.25 * (hi[k] - lo[k]) * (hi[k] - lo[k]);
    }
    radius = fmax(sqrt(radius), 1e-3);
    double f = 0.9 * (width > height ? height : width); /* ~58° vertical field of view */
    double dist = 2.2 * radius * f / (0.5 * (width > height ? height : width));
    const double dir[3] = {-0.42, 0.45, -0.79}; /* from the front-left, above */
    double eye[3];
    for (int k = 0; k < 3; ++k) eye[k] = centre[k] + dist * dir[k] / 1.0;
    *out = (dynem_render_camera){.fx = (float)f, .fy = (float)f, .cx = (float)(width - 1) / 2.0f,
                                 .cy = (float)(height - 1) / 2.0f, .width = width, .height = height,
                                 .near_plane = (float)(0.05 * dist), .far_plane = (float)(20 * dist)};
    dynem_scene_look_at(eye, centre, out->pose);
}
