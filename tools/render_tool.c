/* render_tool.c — procedural assets, SH JSON files, default camera (render_tool.h). */
#include "render_tool.h"
#include "frame_io.h"
#include "json_depth.h"

#include "render_scene.h"

#include <cjson/cJSON.h>
#include <errno.h>
#include <fcntl.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

int dynem_tool_procedural_asset(dynem_renderer* r, const char* name, dynem_render_asset** out, char* err,
                                size_t err_size)
{
    *out = NULL;
    dynem_scene_mesh mesh, plane;
    const float centre[3] = {0, 0.1f, 0};
    const int bands = 5;
    if (!strcmp(name, "sphere")) {
        if (dynem_scene_sphere(96, 48, 0.1f, centre, bands, &mesh)) return dynem_tool_fail(err, err_size, "out of memory");
    } else if (!strcmp(name, "blob")) {
        if (dynem_scene_blob(bands, &mesh)) return dynem_tool_fail(err, err_size, "out of memory");
    } else {
        return dynem_tool_fail(err, err_size, "unknown procedural mesh '%s' (sphere or blob)", name);
    }
    if (dynem_scene_plane(48, 0.3f, 0.0f, 0, 0, 0.12f, bands, &plane)) {
        dynem_scene_mesh_free(&mesh);
        return dynem_tool_fail(err, err_size, "out of memory");
    }
    dynem_render_mesh_desc md = {.vertex_count = mesh.vertex_count, .positions = mesh.positions,
                                 .normals = mesh.normals, .index_count = mesh.index_count, .indices = mesh.indices,
                                 .transfer_bands = bands, .transfer = mesh.transfer,
                                 .base_color_factor = {0.8f, 0.75f, 0.7f, 1}};
    dynem_render_plane_desc pd = {.vertex_count = plane.vertex_count, .positions = plane.positions,
                                  .index_count = plane.index_count, .indices = plane.indices, .transfer_bands = bands,
                                  .transfer_with = plane.transfer, .transfer_without = plane.transfer_without};
    dynem_render_mesh* m = NULL;
    dynem_render_plane* p = NULL;
    int rc = 0;
    if (dynem_render_mesh_create(r, &md, &m) != DYNEM_OK || dynem_render_plane_create(r, &pd, &p) != DYNEM_OK ||
        dynem_render_asset_from_meshes(r, &m, 1, p, out) != DYNEM_OK) {
        rc = dynem_tool_fail(err, err_size, "upload: %s", dynem_last_error());
        dynem_render_mesh_destroy(m);
        dynem_render_plane_destroy(p);
    }
    dynem_scene_mesh_free(&mesh);
    dynem_scene_mesh_free(&plane);
    return rc;
}

int dynem_sh_json_read(const char* path, int* bands, float** coeffs, char* err, size_t err_size)
{
    *coeffs = NULL;
    /* non-blocking open + fstat: a FIFO or device fails at once instead of blocking */
    int fd = open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) return dynem_tool_fail(err, err_size, "cannot open %s: %s", path, strerror(errno));
    struct stat sb;
    if (fstat(fd, &sb) || !S_ISREG(sb.st_mode)) {
        close(fd);
        return dynem_tool_fail(err, err_size, "%s: not a regular file", path);
    }
    long size = (long)sb.st_size;
    if (size <= 0 || size > (64L << 20)) {
        close(fd);
        return dynem_tool_fail(err, err_size, "%s: empty or larger than 64 MiB", path);
    }
    char* text = malloc((size_t)size + 1);
    FILE* fp = text ? fdopen(fd, "rb") : NULL;
    size_t got = fp ? fread(text, 1, (size_t)size, fp) : 0;
    if (fp) fclose(fp);
    else close(fd);
    if (!text || got != (size_t)size) {
        free(text);
        return dynem_tool_fail(err, err_size, "%s: read failed", path);
    }
    text[size] = 0;
    if (dynem_tool_json_depth_exceeds(text, (size_t)size, DYNEM_TOOL_JSON_MAX_DEPTH)) {
        free(text);
        return dynem_tool_fail(err, err_size, "%s: JSON nested deeper than %d levels", path, DYNEM_TOOL_JSON_MAX_DEPTH);
    }
    cJSON* root = cJSON_Parse(text);
    free(text);
    int rc = 0;
    const cJSON* jb = root ? cJSON_GetObjectItemCaseSensitive(root, "bands") : NULL;
    const cJSON* jc = root ? cJSON_GetObjectItemCaseSensitive(root, "coeffs") : NULL;
    if (!root) rc = dynem_tool_fail(err, err_size, "%s: not JSON", path);
    else if (!cJSON_IsNumber(jb) || jb->valuedouble < 1 || jb->valuedouble > 16 || jb->valuedouble != (int)jb->valuedouble)
        rc = dynem_tool_fail(err, err_size, "%s: \"bands\" must be an integer in 1..16", path);
    else if (!cJSON_IsArray(jc) || cJSON_GetArraySize(jc) != jb->valueint * jb->valueint)
        rc = dynem_tool_fail(err, err_size, "%s: \"coeffs\" must hold bands² = %d [r, g, b] triples", path,
                  jb->valueint * jb->valueint);
    if (!rc) {
        int n = jb->valueint * jb->valueint, k = 0;
        float* c = malloc(sizeof *c * 3 * (size_t)n);
        if (!c) rc = dynem_tool_fail(err, err_size, "out of memory");
        const cJSON* triple = NULL;
        cJSON_ArrayForEach(triple, jc)
        {
            if (rc) break;
            if (!cJSON_IsArray(triple) || cJSON_GetArraySize(triple) != 3) {
                rc = dynem_tool_fail(err, err_size, "%s: coeffs[%d] is not [r, g, b]", path, k);
                break;
            }
            for (int ch = 0; ch < 3; ++ch) {
                const cJSON* v = cJSON_GetArrayItem(triple, ch);
                /* beyond FLT_MAX the float cast below would be Inf: refused like Inf itself */
                if (!cJSON_IsNumber(v) || !(fabs(v->valuedouble) <= FLT_MAX)) {
                    rc = dynem_tool_fail(err, err_size, "%s: coeffs[%d][%d] is not a finite number in float range",
                                         path, k, ch);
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
                                 dynem_camera* out, float* near_plane, float* far_plane)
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
    *out = (dynem_camera){.width = (int)width, .height = (int)height,
                          .intrinsics = {.fx = (float)f, .fy = (float)f, .cx = (float)(width - 1) / 2.0f,
                                         .cy = (float)(height - 1) / 2.0f}};
    *near_plane = (float)(0.05 * dist), *far_plane = (float)(20 * dist);
    dynem_scene_look_at(eye, centre, out->pose);
}
