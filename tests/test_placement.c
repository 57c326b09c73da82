/* test_placement.c — tools/placement.c against independent references: the synthetic
 * room's analytic ray cast (tests/support/synth.c) for the hit test and the default
 * surface, closed-form bounds for scale / size / rotation, and the renderer's SH rotation
 * (plugin/render_frame.c) against analytic transfer shaded at the world normal for a
 * placed (up-aligned, yawed, scaled) object. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dynem/sh.h"
#include "oracle.h"
#include "placement.h"
#include "render_internal.h"
#include "render_scene.h"
#include "synth.h"

static const float UP_Y[3] = {0, 1, 0};

/* The synthetic room's frame i as a placement grid. */
static void synth_grid(dynem__synth* s, int i, placement_depth* g)
{
    dynem__synth_frame f;
    assert_true(dynem__synth_frame_alloc(s, &f));
    dynem__synth_render(s, i, &f);
    dynem_depth_frame d;
    dynem__synth_depth_desc(&f, &d);
    int frames, dw, dh, cw, ch;
    dynem__synth_sizes(s, &frames, &dw, &dh, &cw, &ch);
    char why[256];
    assert_int_equal(placement_depth_from_points(&d, dw, dh, g, why, sizeof why), 0);
    dynem__synth_frame_free(&f);
}

/* The analytic surface under pixel (u, v) of grid g: the true ray hit (world). */
static int true_hit(const dynem__synth* s, const placement_depth* g, double u, double v, double hit[3])
{
    double rx, ry;
    if (!oracle_unproject(&g->k, u, v, &rx, &ry)) return 0;
    const float* P = g->pose;
    float d[3], L[3], t;
    for (int r = 0; r < 3; ++r) d[r] = (float)(P[r] * rx + P[4 + r] * ry + P[8 + r]);
    if (!dynem__synth_cast(s, &P[12], d, L, &t, NULL)) return 0;
    for (int r = 0; r < 3; ++r) hit[r] = P[12 + r] + (double)t * d[r];
    return 1;
}

/* Whether the whole 7 × 7 window around pixel (u, v), the hit test's fit window, sees one
 * horizontal surface of the room (the same height: floor or table top). */
static int window_on_one_horizontal(const dynem__synth* s, const placement_depth* g, int u, int v, double height)
{
    for (int dy = -3; dy <= 3; ++dy)
        for (int dx = -3; dx <= 3; ++dx) {
            double h[3];
            if (!true_hit(s, g, u + dx, v + dy, h) || fabs(h[1] - height) > 1e-4) return 0;
        }
    return 1;
}

/* A horizontal surface of the room: floor (y = 0) or table top (y = 0.75, |x| ≤ 0.6,
 * |z| ≤ 0.45); the panels and walls are vertical. */
static int on_horizontal(const double p[3], double margin)
{
    if (fabs(p[1]) < 1e-3) return 1;
    return fabs(p[1] - 0.75) < 1e-3 && fabs(p[0]) < 0.6 - margin && fabs(p[2]) < 0.45 - margin;
}

static const placement_object test_object = {.bounds_min = {-0.03f, 0.02f, -0.05f}, .bounds_max = {0.05f, 0.18f, 0.04f},
                                             .scale = 1.7f, .yaw_deg = 25};

static void base_of(const placement_object* o, const float model[16], double out[3])
{
    double local[3] = {0.5 * (o->bounds_min[0] + o->bounds_max[0]), o->bounds_min[1],
                       0.5 * (o->bounds_min[2] + o->bounds_max[2])};
    for (int r = 0; r < 3; ++r) out[r] = model[r] * local[0] + model[4 + r] * local[1] + model[8 + r] * local[2] + model[12 + r];
}

/* Placement by pixel: the object's base lies on the analytic surface under the pixel
 * within 1 cm, at that surface's height within 1 cm; vertical surfaces are refused. */
static void test_place_at_pixel_on_synthetic_room(void** state)
{
    (void)state;
    dynem__synth_desc sd = {.seed = 3, .frames = 40, .view_frames = 8};
    dynem__synth* s = dynem__synth_create(&sd);
    assert_non_null(s);
    const int frames[] = {5, 32, 35}; /* looking down at the table and floor; the first view frame */
    int placed = 0, refused_vertical = 0, refused_horizontal = 0;
    double worst = 0;
    for (size_t fi = 0; fi < sizeof frames / sizeof frames[0]; ++fi) {
        placement_depth g;
        synth_grid(s, frames[fi], &g);
        for (int v = 6; v < g.height - 6; v += 11)
            for (int u = 6; u < g.width - 6; u += 13) {
                double hit[3];
                if (!true_hit(s, &g, u, v, hit)) continue;
                placement_surface ps;
                char why[256] = "";
                int rc = placement_hit_pixel(&g, u, v, UP_Y, &ps, why, sizeof why);
                if (!on_horizontal(hit, 0.05)) {
                    /* a wall or panel: vertical, so refused if the fit found it */
                    if (rc == 0) {
                        /* near an edge a fit can see the horizontal neighbour: the point must still be on it */
                        assert_true(fabs(ps.point[1]) < 0.01 || fabs(ps.point[1] - 0.75) < 0.01);
                    } else if (strstr(why, "tilted")) {
                        refused_vertical++;
                    }
                    continue;
                }
                if (!window_on_one_horizontal(s, &g, u, v, hit[1])) continue; /* an edge in the window */
                if (rc) { /* dropouts: refused with a reason */
                    refused_horizontal++;
                    continue;
                }
                assert_true(why[0] == 0);
                placement_object o = test_object;
                float model[16];
                placement_model(&o, ps.point, model);
                double base[3];
                base_of(&o, model, base);
                double dist = sqrt((base[0] - hit[0]) * (base[0] - hit[0]) + (base[1] - hit[1]) * (base[1] - hit[1]) +
                                   (base[2] - hit[2]) * (base[2] - hit[2]));
                if (dist > worst) worst = dist;
                if (dist >= 0.01)
                    printf("frame %d pixel (%d, %d): base %.1f mm from the true hit (%.3f, %.3f, %.3f), tilt %.1f\n",
                           frames[fi], u, v, dist * 1000, hit[0], hit[1], hit[2], ps.tilt_deg);
                assert_true(dist < 0.01);
                assert_true(fabs(base[1] - (hit[1] > 0.5 ? 0.75 : 0.0)) < 0.01);
                assert_true(ps.tilt_deg <= PLACEMENT_MAX_TILT_DEG);
                placed++;
            }
        placement_depth_free(&g);
    }
    printf("place-at-pixel: %d placements, worst base offset %.2f mm; %d horizontal pixels refused (dropouts); %d "
           "vertical pixels refused\n", placed, worst * 1000, refused_horizontal, refused_vertical);
    assert_true(placed >= 30 && refused_horizontal * 10 < placed);
    assert_true(refused_vertical >= 10);
    dynem__synth_destroy(s);
}

/* The default surface of the first frames lands on the table or the floor. */
static void test_default_surface_on_table_or_floor(void** state)
{
    (void)state;
    dynem__synth_desc sd = {.seed = 1, .frames = 40, .view_frames = 8};
    dynem__synth* s = dynem__synth_create(&sd);
    assert_non_null(s);
    const int frames[] = {0, 5, 32, 35};
    for (size_t fi = 0; fi < sizeof frames / sizeof frames[0]; ++fi) {
        placement_depth g;
        synth_grid(s, frames[fi], &g);
        placement_surface ps;
        char why[256];
        int rc = placement_default_surface(&g, UP_Y, &ps, why, sizeof why);
        if (rc) fprintf(stderr, "frame %d: %s\n", frames[fi], why);
        assert_int_equal(rc, 0);
        double hit[3];
        assert_true(true_hit(s, &g, ps.u, ps.v, hit));
        printf("default surface, frame %d: pixel (%d, %d), (%.3f, %.3f, %.3f), tilt %.1f deg\n", frames[fi], ps.u, ps.v,
               ps.point[0], ps.point[1], ps.point[2], ps.tilt_deg);
        assert_true(on_horizontal(hit, 0));
        assert_true(fabs(ps.point[1] - hit[1]) < 0.01);
        placement_depth_free(&g);
    }
    dynem__synth_destroy(s);
}

/* A grid with no horizontal surface (a wall straight ahead) gives no default surface,
 * and the default origin lies halfway to it. */
static void test_wall_only(void** state)
{
    (void)state;
    placement_depth g = {.width = 40, .height = 30, .k = {.fx = 30, .fy = 30, .cx = 19.5f, .cy = 14.5f}};
    g.xyz = calloc((size_t)g.width * g.height * 3, sizeof *g.xyz);
    float pose[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0.5f, 1.2f, -0.3f, 1};
    memcpy(g.pose, pose, sizeof pose);
    for (int y = 0; y < g.height; ++y)
        for (int x = 0; x < g.width; ++x) {
            float* q = g.xyz + 3 * ((size_t)y * g.width + x);
            q[2] = 2.0f, q[0] = (x - g.k.cx) / g.k.fx * 2, q[1] = (y - g.k.cy) / g.k.fy * 2;
        }
    placement_surface ps;
    char why[256];
    assert_int_equal(placement_default_surface(&g, UP_Y, &ps, why, sizeof why), -1);
    assert_non_null(strstr(why, "horizontal"));
    assert_int_equal(placement_hit_pixel(&g, 20, 15, UP_Y, &ps, why, sizeof why), -1);
    assert_non_null(strstr(why, "tilted 90 deg"));
    /* a camera looking along +Z with the wall's normal along up = −Z: horizontal then */
    const float up_z[3] = {0, 0, -1};
    assert_int_equal(placement_hit_pixel(&g, 20, 15, up_z, &ps, why, sizeof why), 0);
    assert_true(fabsf(ps.point[2] - (2.0f - 0.3f)) < 1e-5f && ps.tilt_deg < 1e-3f);
    float origin[3], median;
    assert_int_equal(placement_default_origin(&g, origin, &median, why, sizeof why), 0);
    assert_true(fabsf(median - 2) < 1e-6f);
    assert_true(fabsf(origin[0] - 0.5f) < 1e-6f && fabsf(origin[1] - 1.2f) < 1e-6f &&
                fabsf(origin[2] - (-0.3f + 2 * (float)PLACEMENT_ORIGIN_FRACTION)) < 1e-6f);
    /* outside, no depth */
    assert_int_equal(placement_hit_pixel(&g, 40, 3, UP_Y, &ps, why, sizeof why), -1);
    assert_non_null(strstr(why, "outside"));
    g.xyz[3 * (5 * g.width + 5) + 2] = 0;
    assert_int_equal(placement_hit_pixel(&g, 5, 5, UP_Y, &ps, why, sizeof why), -1);
    assert_non_null(strstr(why, "no depth"));
    memset(g.xyz, 0, sizeof *g.xyz * 3 * (size_t)g.width * g.height);
    assert_int_equal(placement_default_origin(&g, origin, NULL, why, sizeof why), -1);
    free(g.xyz);
}

/* A 16-bit depth image (units_per_metre 5000, a row stride with padding) of the floor seen
 * straight down from 1.2 m: the hit lies on the floor under the pixel's ray. */
static void test_depth_image_floor(void** state)
{
    (void)state;
    enum { W = 64, H = 48, STRIDE = 2 * W + 6 };
    uint8_t* raw = calloc(STRIDE, H);
    const uint16_t z = 6000; /* 1.2 m at 5000 units per metre */
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) memcpy(raw + (size_t)y * STRIDE + 2 * x, &z, 2);
    /* camera → world: x → +X, y (image down) → +Z, z (forward) → −Y; at (0.2, 1.2, −0.1) */
    dynem_depth_image img = {.format = DYNEM_DEPTH_UINT16, .units_per_metre = 5000, .depth = raw, .depth_stride = STRIDE,
                             .camera = {.width = W, .height = H, .intrinsics = {.fx = 50, .fy = 50, .cx = 31.5f, .cy = 23.5f},
                                        .pose = {1, 0, 0, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0.2f, 1.2f, -0.1f, 1}}};
    placement_depth g;
    char why[256];
    assert_int_equal(placement_depth_from_image(&img, &g, why, sizeof why), 0);
    placement_surface ps;
    assert_int_equal(placement_hit_pixel(&g, 10.25, 30, UP_Y, &ps, why, sizeof why), 0);
    const double want[3] = {0.2 + (10.25 - 31.5) / 50 * 1.2, 0, -0.1 + (30 - 23.5) / 50 * 1.2};
    for (int k = 0; k < 3; ++k) assert_true(fabs(ps.point[k] - want[k]) < 1e-5);
    assert_true(ps.tilt_deg < 1e-3f && fabsf(ps.normal[1] - 1) < 1e-6f);
    assert_int_equal(placement_default_surface(&g, UP_Y, &ps, why, sizeof why), 0);
    assert_true(fabsf(ps.point[1]) < 1e-5f && abs(ps.u - 31) <= 1 && abs(ps.v - 23) <= 1); /* nearest the centre */
    placement_depth_free(&g);
    free(raw);
}

static double det3(const float m[16])
{
    return m[0] * (m[5] * m[10] - m[9] * m[6]) - m[4] * (m[1] * m[10] - m[9] * m[2]) + m[8] * (m[1] * m[6] - m[5] * m[2]);
}

/* Scale, size and rotation give the bounds worked out by hand. */
static void test_scale_size_rotation_bounds(void** state)
{
    (void)state;
    placement_object o = {.bounds_min = {-0.1f, 0.0f, -0.05f}, .bounds_max = {0.1f, 0.3f, 0.05f}, .scale = 2};
    const float base[3] = {1, 0.75f, -2};
    float m[16], lo[3], hi[3], c[3];
    placement_model(&o, base, m);
    placement_world_bounds(&o, m, lo, hi, c);
    const float want_lo[3] = {0.8f, 0.75f, -2.1f}, want_hi[3] = {1.2f, 1.35f, -1.9f};
    for (int k = 0; k < 3; ++k) assert_true(fabsf(lo[k] - want_lo[k]) < 1e-6f && fabsf(hi[k] - want_hi[k]) < 1e-6f);
    assert_true(fabs(det3(m) - 8) < 1e-5);
    /* size: the largest extent (0.3) becomes 1.5 m: scale 5 */
    o.size = 1.5f;
    assert_true(fabsf(placement_scale(&o) - 5) < 1e-6f);
    placement_model_centred(&o, base, m);
    placement_world_bounds(&o, m, lo, hi, c);
    assert_true(fabsf(hi[1] - lo[1] - 1.5f) < 1e-5f && fabsf(hi[0] - lo[0] - 1.0f) < 1e-5f);
    for (int k = 0; k < 3; ++k) assert_true(fabsf(c[k] - base[k]) < 1e-6f);
    /* yaw 90 about +Y: x extent ↔ z extent; asset +Z → world +X */
    o.size = 0, o.scale = 1, o.yaw_deg = 90;
    placement_model(&o, base, m);
    placement_world_bounds(&o, m, lo, hi, c);
    assert_true(fabsf(hi[0] - lo[0] - 0.1f) < 1e-6f && fabsf(hi[2] - lo[2] - 0.2f) < 1e-6f);
    assert_true(fabsf(m[8] - 1) < 1e-6f && fabsf(m[9]) < 1e-6f && fabsf(m[10]) < 1e-6f);
    /* up = −Y (7-Scenes): the object hangs "up" towards −Y from its base, not mirrored */
    o.yaw_deg = 0;
    o.up[1] = -3; /* any length */
    placement_model(&o, base, m);
    placement_world_bounds(&o, m, lo, hi, c);
    assert_true(fabsf(hi[1] - 0.75f) < 1e-6f && fabsf(lo[1] - (0.75f - 0.3f)) < 1e-6f);
    assert_true(fabs(det3(m) - 1) < 1e-5);
    double b[3];
    base_of(&o, m, b);
    for (int k = 0; k < 3; ++k) assert_true(fabs(b[k] - base[k]) < 1e-6);
    /* up = +Z (TUM): asset +Y → +Z */
    o.up[1] = 0, o.up[2] = 1;
    placement_model(&o, base, m);
    assert_true(fabsf(m[6] - 1) < 1e-6f && fabs(det3(m) - 1) < 1e-5);
}

/* Rodrigues: rotation by angle a about unit axis k, column-major. */
static void axis_angle(const double k[3], double a, double out[9])
{
    double c = cos(a), s = sin(a), t = 1 - c;
    double m[3][3] = {{t * k[0] * k[0] + c, t * k[0] * k[1] - s * k[2], t * k[0] * k[2] + s * k[1]},
                      {t * k[0] * k[1] + s * k[2], t * k[1] * k[1] + c, t * k[1] * k[2] - s * k[0]},
                      {t * k[0] * k[2] - s * k[1], t * k[1] * k[2] + s * k[0], t * k[2] * k[2] + c}}; /* row-major */
    for (int r = 0; r < 3; ++r)
        for (int col = 0; col < 3; ++col) out[3 * col + r] = m[r][col];
}

static void mul3(const double a[9], const double b[9], double out[9])
{
    for (int col = 0; col < 3; ++col)
        for (int r = 0; r < 3; ++r) {
            double s = 0;
            for (int k = 0; k < 3; ++k) s += a[3 * k + r] * b[3 * col + k];
            out[3 * col + r] = s;
        }
}

/* A placed object (up = −Y, yaw 37°, scale 2.5) lights as its world normals say: the
 * renderer's path (rotation from the model matrix, SH into the object frame, dot with the
 * object-frame transfer) against analytic transfer at R·n under the world SH, R built
 * independently (180° about z, then yaw about the world up). Equivalently: the rotated
 * object under the world SH shades as the unrotated one under the SH rotated by Rᵀ. */
static void test_rotated_object_lighting(void** state)
{
    (void)state;
    enum { BANDS = 5, N = BANDS * BANDS };
    dynem_scene_mesh sphere;
    const float c0[3] = {0, 0.1f, 0};
    assert_int_equal(dynem_scene_sphere(24, 12, 0.1f, c0, BANDS, &sphere), 0);
    float world[N][3];
    dynem_scene_lighting(BANDS, world[0]);
    placement_object o = {.scale = 2.5f, .yaw_deg = 37, .up = {0, -1, 0}};
    o.bounds_min[0] = -0.1f, o.bounds_min[1] = 0, o.bounds_min[2] = -0.1f;
    o.bounds_max[0] = 0.1f, o.bounds_max[1] = 0.2f, o.bounds_max[2] = 0.1f;
    float model[16];
    placement_model(&o, (const float[3]){0.3f, 1.1f, 2.0f}, model);

    double flip[9], yaw[9], want[9], rot[9];
    axis_angle((const double[3]){0, 0, 1}, M_PI, flip);
    axis_angle((const double[3]){0, -1, 0}, 37 * M_PI / 180, yaw);
    mul3(yaw, flip, want);
    assert_int_equal(dynem__model_rotation(model, rot), DYNEM_OK); /* the renderer's, from a scaled matrix */
    for (int i = 0; i < 9; ++i) assert_true(fabs(rot[i] - want[i]) < 1e-6);

    float object_sh[N][3];
    assert_int_equal(dynem__sh_rotate_lighting(BANDS, (const float(*)[3])world, rot, object_sh), DYNEM_OK);
    double* ref = malloc(sizeof(double) * 3 * sphere.vertex_count);
    dynem_scene_vertex_radiance(&sphere, want, BANDS, world[0], NULL, ref);
    double worst = 0, peak = 0;
    for (uint32_t v = 0; v < sphere.vertex_count; ++v)
        for (int ch = 0; ch < 3; ++ch) {
            double s = 0;
            for (int k = 0; k < N; ++k) s += (double)sphere.transfer[(size_t)v * N + k] * object_sh[k][ch];
            worst = fmax(worst, fabs(s - ref[3 * v + ch]));
            peak = fmax(peak, fabs(ref[3 * v + ch]));
        }
    printf("rotated placement: max per-vertex radiance error %.3g of peak %.3g\n", worst, peak);
    assert_true(peak > 0.1);
    assert_true(worst < 1e-4 * peak);
    /* and the up-flip alone is not the identity: the lighting does change */
    double* unrotated = malloc(sizeof(double) * 3 * sphere.vertex_count);
    const double identity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    dynem_scene_vertex_radiance(&sphere, identity, BANDS, world[0], NULL, unrotated);
    double differ = 0;
    for (uint32_t v = 0; v < 3 * sphere.vertex_count; ++v) differ = fmax(differ, fabs(unrotated[v] - ref[v]));
    assert_true(differ > 0.05 * peak);
    free(ref), free(unrotated);
    dynem_scene_mesh_free(&sphere);
}

static int cli(placement_cli* pc, const char* opt, const char* value)
{
    char* argv[] = {"x", (char*)opt, (char*)value};
    int i = 1;
    return placement_cli_option("test", value ? 3 : 2, argv, &i, 1, pc);
}

/* Bad option values are refused with one line; good ones parsed. */
static void test_options(void** state)
{
    (void)state;
    placement_cli pc = {0};
    const char* bad_numbers[] = {"0", "-1", "nan", "inf", "-inf", "1e9", "abc", "", "2x"};
    for (size_t i = 0; i < sizeof bad_numbers / sizeof bad_numbers[0]; ++i) {
        assert_int_equal(cli(&pc, "--object-scale", bad_numbers[i]), -1);
        assert_int_equal(cli(&pc, "--object-size", bad_numbers[i]), -1);
    }
    assert_int_equal(cli(&pc, "--object-rotation", "nan"), -1);
    assert_int_equal(cli(&pc, "--object-rotation", "400"), -1);
    const char* bad_pixels[] = {"3", "3,", ",4", "a,b", "-1,2", "1,2,3", "nan,1", "1,inf", "1;2"};
    for (size_t i = 0; i < sizeof bad_pixels / sizeof bad_pixels[0]; ++i)
        assert_int_equal(cli(&pc, "--place-at-pixel", bad_pixels[i]), -1);
    assert_int_equal(cli(&pc, "--object-scale", NULL), -1);
    assert_int_equal(pc.have_scale + pc.have_size + pc.have_yaw + pc.have_pixel, 0);
    assert_int_equal(cli(&pc, "--object-scale", "0.5"), 1);
    assert_int_equal(cli(&pc, "--object-size", "0.2"), -1); /* not both */
    assert_int_equal(cli(&pc, "--object-rotation", "-90"), 1);
    assert_int_equal(cli(&pc, "--place-at-pixel", "320.5,240"), 1);
    assert_true(pc.have_scale && pc.scale == 0.5f && pc.have_yaw && pc.yaw_deg == -90 && pc.have_pixel &&
                pc.pixel[0] == 320.5 && pc.pixel[1] == 240);
    assert_int_equal(cli(&pc, "--other", "1"), 0);
    char* argv[] = {"x", "--place-at-pixel", "1,2"};
    int i = 1;
    assert_int_equal(placement_cli_option("render", 3, argv, &i, 0, &pc), 0); /* not a render option */
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_place_at_pixel_on_synthetic_room),
        cmocka_unit_test(test_default_surface_on_table_or_floor),
        cmocka_unit_test(test_wall_only),
        cmocka_unit_test(test_depth_image_floor),
        cmocka_unit_test(test_scale_size_rotation_bounds),
        cmocka_unit_test(test_rotated_object_lighting),
        cmocka_unit_test(test_options),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
