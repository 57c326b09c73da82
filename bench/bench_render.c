/* bench_render.c — the renderer on llvmpipe at 1280×720: SH-transfer shading against a
 * flat-colour shader on the same mesh (error.flat_ratio, goal ≤ 1.5×; the flat shader is
 * the object program replaced through the public shader_source override, so both draws
 * take the same path and differ only in the shaders), the band-count
 * variant (time saved, error cost), the full composite, and PSNR against the CPU
 * reference. Mesh: the Stanford bunny (../shared/data/meshes/bunny.glb) with analytic
 * unshadowed 5-band transfer when the build has the glTF importer, else the procedural
 * "blob" (35,072 vertices, similar size). */
#include "bench.h"
#include "headless.h"
#include "render_tool.h"
#include "render_scene.h"

#include "dynem/render.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(__has_include)
#  if __has_include("dynem/asset.h")
#    define BENCH_HAVE_ASSET 1
#    include "dynem/asset.h"
#  endif
#endif

enum { BW = 1280, BH = 720, BENCH_BANDS = 5, REPS = 31 }; /* interleaved repetitions for the ratios */

/* The bench mesh as a scene mesh (owned copies), plus its name. */
static int bench_mesh(dynem_scene_mesh* m, const char** name)
{
#if BENCH_HAVE_ASSET
    char path[1024];
    snprintf(path, sizeof path, "%s/meshes/bunny.glb", dynem_bench_data_dir());
    dynem_asset* a = NULL;
    if (dynem_asset_load(NULL, path, NULL, &a) == DYNEM_OK) {
        memset(m, 0, sizeof *m);
        m->vertex_count = a->vertex_count;
        m->index_count = a->index_count;
        m->positions = malloc(sizeof(float) * 3 * a->vertex_count);
        m->normals = malloc(sizeof(float) * 3 * a->vertex_count);
        m->indices = malloc(sizeof(uint32_t) * a->index_count);
        if (m->positions && m->normals && m->indices) {
            memcpy(m->positions, a->positions, sizeof(float) * 3 * a->vertex_count);
            memcpy(m->normals, a->normals, sizeof(float) * 3 * a->vertex_count);
            memcpy(m->indices, a->indices, sizeof(uint32_t) * a->index_count);
        }
        dynem_asset_free(a);
        *name = "bunny.glb (analytic transfer)";
        return m->positions && m->normals && m->indices ? dynem_scene_analytic_transfer(m, BENCH_BANDS) : -1;
    }
#endif
    *name = "procedural blob (no importer or no bunny.glb)";
    return dynem_scene_blob(BENCH_BANDS, m);
}

static void bounds(const dynem_scene_mesh* m, float lo[3], float hi[3])
{
    for (int k = 0; k < 3; ++k) lo[k] = INFINITY, hi[k] = -INFINITY;
    for (uint32_t v = 0; v < m->vertex_count; ++v)
        for (int k = 0; k < 3; ++k) lo[k] = fminf(lo[k], m->positions[3 * v + k]), hi[k] = fmaxf(hi[k], m->positions[3 * v + k]);
}

/* The flat-colour baseline: position only, one constant colour (the renderer inserts its
 * #define lines after #version; this program ignores them). */
static const char* flat_shader_source(const char* name, void* user)
{
    (void)user;
    if (!strcmp(name, "object.vert.glsl"))
        return "#version 300 es\nprecision highp float;\nuniform mat4 u_mvp;\n"
               "layout(location = 0) in vec3 a_position;\n"
               "void main() { gl_Position = u_mvp * vec4(a_position, 1.0); }\n";
    if (!strcmp(name, "object.frag.glsl"))
        return "#version 300 es\nprecision highp float;\nout vec4 o_color;\n"
               "void main() { o_color = vec4(0.8, 0.8, 0.8, 1.0); }\n";
    return NULL;
}

static double timed(dynem_headless* h, dynem_renderer* r, const dynem_render_frame_desc* d)
{
    double t0 = dynem_bench_now_ms();
    dynem_status s = dynem_render_frame(r, d);
    dynem_headless_finish(h);
    return s == DYNEM_OK ? dynem_bench_now_ms() - t0 : NAN;
}

DYNEM_BENCH(render_bunny, "render.bunny")
{
    char why[256] = "";
    dynem_headless* h = NULL;
    if (dynem_headless_create(BW, BH, &h, why, sizeof why)) {
        dynem_bench_skip(b, why);
        return;
    }
    dynem_scene_mesh mesh = {0}, plane = {0};
    const char* mesh_name = "";
    dynem_renderer *r = NULL, *flat_r = NULL;
    dynem_render_mesh *gm = NULL, *flat_gm = NULL;
    dynem_render_plane* gp = NULL;
    uint8_t *img = malloc((size_t)BW * BH * 4), *ref = malloc((size_t)BW * BH * 4), *mask = malloc((size_t)BW * BH);
    uint8_t* background = malloc((size_t)BW * BH * 4);
    double* radiance = NULL;
    float sh[BENCH_BANDS * BENCH_BANDS * 3];
    dynem_renderer_desc rd = {.get_proc_address = dynem_headless_get_proc, .loader_user_data = h};
    dynem_renderer_desc flat_rd = rd;
    flat_rd.shader_source = flat_shader_source;
    if (!img || !ref || !mask || !background || bench_mesh(&mesh, &mesh_name) ||
        dynem_renderer_create(NULL, &rd, &r) != DYNEM_OK || dynem_renderer_create(NULL, &flat_rd, &flat_r) != DYNEM_OK) {
        dynem_bench_skip(b, "set-up failed");
        goto done;
    }
    float lo[3], hi[3];
    bounds(&mesh, lo, hi);
    float extent = fmaxf(hi[0] - lo[0], hi[2] - lo[2]);
    if (dynem_scene_plane(48, extent, lo[1], 0.5f * (lo[0] + hi[0]), 0.5f * (lo[2] + hi[2]), 0.5f * extent,
                          BENCH_BANDS, &plane)) {
        dynem_bench_skip(b, "plane set-up failed");
        goto done;
    }
    dynem_render_mesh_desc md = {.vertex_count = mesh.vertex_count, .positions = mesh.positions,
                                 .index_count = mesh.index_count, .indices = mesh.indices,
                                 .transfer_bands = BENCH_BANDS, .transfer = mesh.transfer,
                                 .base_color_factor = {0.8f, 0.75f, 0.7f, 1}};
    dynem_render_plane_desc pd = {.vertex_count = plane.vertex_count, .positions = plane.positions,
                                  .index_count = plane.index_count, .indices = plane.indices,
                                  .transfer_bands = BENCH_BANDS, .transfer_with = plane.transfer,
                                  .transfer_without = plane.transfer_without};
    if (dynem_render_mesh_create(r, &md, &gm) != DYNEM_OK || dynem_render_plane_create(r, &pd, &gp) != DYNEM_OK ||
        dynem_render_mesh_create(flat_r, &md, &flat_gm) != DYNEM_OK) {
        dynem_bench_skip(b, dynem_last_error());
        goto done;
    }
    for (size_t p = 0; p < (size_t)BW * BH; ++p)
        background[4 * p] = 180, background[4 * p + 1] = 170, background[4 * p + 2] = 160, background[4 * p + 3] = 255;
    dynem_scene_lighting(BENCH_BANDS, sh);
    dynem_render_frame_desc d = {.clear = 1, .sh_bands = BENCH_BANDS, .sh = (const float(*)[3])sh, .mesh = gm};
    dynem_render_default_camera(lo, hi, BW, BH, &d.camera, &d.near_plane, &d.far_plane);
    d.model[0] = d.model[5] = d.model[10] = d.model[15] = 1;
    dynem_bench_param_str(b, "mesh", mesh_name);
    dynem_bench_param(b, "vertices", mesh.vertex_count);
    dynem_bench_param(b, "triangles", mesh.index_count / 3);
    dynem_bench_param(b, "width", BW);
    dynem_bench_param(b, "height", BH);
    dynem_bench_param(b, "bands", BENCH_BANDS);
    dynem_bench_param_str(b, "gl", dynem_renderer_gl_info(r));

    /* warm-up of every program (first draws JIT-compile) */
    dynem_render_frame_desc d3 = d, full = d, flat = d;
    d3.shade_bands = 3;
    full.plane = gp, full.background_rgba8 = background, full.background_width = BW, full.background_height = BH;
    flat.mesh = flat_gm;
    for (int i = 0; i < 2; ++i) timed(h, r, &d), timed(h, flat_r, &flat), timed(h, r, &d3), timed(h, r, &full);

    while (dynem_bench_iterate(b)) {
        dynem_render_frame(r, &d);
        dynem_headless_finish(h);
    }
    /* interleaved runs for the ratios (same load on the shared machine for each) */
    double sh_ms[REPS], flat_ms[REPS], b3_ms[REPS], full_ms[REPS];
    for (int i = 0; i < REPS; ++i) {
        sh_ms[i] = timed(h, r, &d);
        flat_ms[i] = timed(h, flat_r, &flat);
        b3_ms[i] = timed(h, r, &d3);
        full_ms[i] = timed(h, r, &full);
        dynem_bench_sample(b, "render.bunny.flat", flat_ms[i]);
        dynem_bench_sample(b, "render.bunny.bands3", b3_ms[i]);
        dynem_bench_sample(b, "render.bunny.composite", full_ms[i]);
    }
    double m_sh = dynem_bench_median(sh_ms, REPS), m_flat = dynem_bench_median(flat_ms, REPS),
           m_b3 = dynem_bench_median(b3_ms, REPS);
    dynem_bench_error(b, "flat_ratio", m_sh / m_flat);
    /* minima (arrays are sorted by dynem_bench_median()): less sensitive to other load on the machine */
    dynem_bench_error(b, "flat_ratio_min", sh_ms[0] / flat_ms[0]);
    dynem_bench_sample_error(b, "render.bunny.bands3", "ms_saved_vs_5band_min", sh_ms[0] - b3_ms[0]);

    /* accuracy: GL against the CPU reference (double), 5 bands and the 3-band variant */
    radiance = malloc(sizeof(double) * 3 * mesh.vertex_count);
    const double identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    dynem_ref_frame rf = {.camera = d.camera, .near_plane = d.near_plane, .far_plane = d.far_plane, .mesh = &mesh,
                          .radiance = radiance, .albedo = {0.8, 0.75, 0.7}};
    int n = 0;
    for (int pass = 0; radiance && pass < 2; ++pass) {
        int bands = pass ? 3 : BENCH_BANDS;
        dynem_scene_vertex_radiance(&mesh, identity, bands, sh, NULL, radiance);
        dynem_render_frame(r, pass ? &d3 : &d);
        dynem_headless_read_rgba(h, img);
        dynem_ref_render(&rf, ref, mask, NULL);
        double psnr = dynem_ref_psnr(img, ref, mask, BW, BH, 2, &n);
        if (!pass) dynem_bench_error(b, "psnr_vs_cpu_db", psnr);
        else dynem_bench_sample_error(b, "render.bunny.bands3", "psnr_vs_cpu_3band_db", psnr);
    }
    /* the variant's error cost: 3-band render against the 5-band CPU reference, and the
     * relative RMS radiance difference per vertex */
    if (radiance) {
        double* r5 = malloc(sizeof(double) * 3 * mesh.vertex_count);
        if (r5) {
            dynem_scene_vertex_radiance(&mesh, identity, BENCH_BANDS, sh, NULL, r5);
            dynem_scene_vertex_radiance(&mesh, identity, 3, sh, NULL, radiance);
            double se = 0, s2 = 0;
            for (size_t k = 0; k < (size_t)3 * mesh.vertex_count; ++k)
                se += (radiance[k] - r5[k]) * (radiance[k] - r5[k]), s2 += r5[k] * r5[k];
            dynem_bench_sample_error(b, "render.bunny.bands3", "rel_rms_radiance_vs_5band", sqrt(se / s2));
            memcpy(radiance, r5, sizeof(double) * 3 * mesh.vertex_count);
            dynem_ref_render(&rf, ref, mask, NULL);
            dynem_render_frame(r, &d3);
            dynem_headless_read_rgba(h, img);
            dynem_bench_sample_error(b, "render.bunny.bands3", "psnr_vs_5band_cpu_db",
                                     dynem_ref_psnr(img, ref, mask, BW, BH, 2, &n));
            free(r5);
        }
    }
    dynem_bench_sample_error(b, "render.bunny.bands3", "ms_saved_vs_5band", m_sh - m_b3);
    dynem_bench_error(b, "object_pixels", n);
done:
    free(radiance);
    dynem_render_mesh_destroy(gm);
    dynem_render_mesh_destroy(flat_gm);
    dynem_render_plane_destroy(gp);
    dynem_renderer_destroy(r);
    dynem_renderer_destroy(flat_r);
    dynem_headless_destroy(h);
    dynem_scene_mesh_free(&mesh);
    dynem_scene_mesh_free(&plane);
    free(img), free(ref), free(mask), free(background);
}
