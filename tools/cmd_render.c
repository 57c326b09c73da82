/* cmd_render.c — `dynem render`: one test frame of a baked asset (or a procedural one)
 * lit by SH coefficients, composited over a background, written as PNG. */
#include "cli.h"
#include "cli_sh_image.h"
#include "frame_io.h"
#include "headless.h"
#include "placement.h"
#include "render_session.h"
#include "render_tool.h"
#include "render_scene.h"

#include "dynem/acquire.h"
#include "dynem/render.h"

#include <cglm/cglm.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Parses min_n..max_n comma-separated finite numbers within the float range into out.
 * Prints how many were expected, or which value is not a number, and returns -1. */
static int parse_floats(const char* opt, const char* text, float* out, int min_n, int max_n, int* got)
{
    int count = 1;
    for (const char* q = text; *q; ++q) count += *q == ',';
    if (count < min_n || count > max_n) {
        if (min_n == max_n)
            fprintf(stderr, "dynem: %s expects %d comma-separated numbers, got %d in '%s'\n", opt, min_n, count, text);
        else
            fprintf(stderr, "dynem: %s expects %d to %d comma-separated numbers, got %d in '%s'\n", opt, min_n, max_n,
                    count, text);
        return -1;
    }
    const char* p = text;
    for (int k = 0; k < count; ++k) {
        char* end = NULL;
        double v = strtod(p, &end);
        int len = (int)strcspn(p, ",");
        if (end == p || end != p + len || !isfinite(v) || fabs(v) > FLT_MAX) {
            fprintf(stderr, "dynem: %s: value %d of %d ('%.*s') is not a finite number, in '%s'\n", opt, k + 1, count,
                    len, p, text);
            return -1;
        }
        out[k] = (float)v;
        p += len + 1;
    }
    if (got) *got = count;
    return 0;
}

typedef struct render_options {
    const char *input, *procedural, *sh_path, *out, *background;
    float camera[6], eye[3], target[3], correction[12], rotate_y, shadow_opacity;
    int have_camera, have_eye, have_target, bands, cosine, have_rotate_y;
    placement_cli placement; /* --object-scale, --object-size, --object-rotation */
    uint32_t width, height;
} render_options;

static int parse_options(int argc, char** argv, render_options* o)
{
    memset(o, 0, sizeof *o);
    o->width = 640, o->height = 480;
    for (int i = 1; i < argc; ++i) {
        const char* a = argv[i];
        const char* v = NULL;
        int n = 0;
#define VALUE() if (!(v = dynem_cli_value(argc, argv, &i))) return -1
        if (!strcmp(a, "--sh")) { VALUE(); o->sh_path = v; }
        else if (!strcmp(a, "-o") || !strcmp(a, "--out")) { VALUE(); o->out = v; }
        else if (!strcmp(a, "--procedural")) { VALUE(); o->procedural = v; }
        else if (!strcmp(a, "--background")) { VALUE(); o->background = v; }
        else if (!strcmp(a, "--gl")) { VALUE(); }
        else if (!strcmp(a, "--cosine")) o->cosine = 1;
        else if (!strcmp(a, "--camera")) {
            VALUE();
            if (parse_floats(a, v, o->camera, 6, 6, NULL)) return -1;
            if (!(o->camera[4] >= 1 && o->camera[5] >= 1 && o->camera[4] <= 8192 && o->camera[5] <= 8192)) {
                fprintf(stderr, "dynem: --camera W,H must be in 1..8192\n");
                return -1;
            }
            o->have_camera = 1, o->width = (uint32_t)o->camera[4], o->height = (uint32_t)o->camera[5];
        } else if (!strcmp(a, "--size")) {
            VALUE();
            float wh[2];
            if (parse_floats(a, v, wh, 2, 2, NULL)) return -1; /* it says why: one line per failure */
            if (!(wh[0] >= 1 && wh[1] >= 1 && wh[0] <= 8192 && wh[1] <= 8192)) {
                fprintf(stderr, "dynem: --size expects W,H in 1..8192\n");
                return -1;
            }
            o->width = (uint32_t)wh[0], o->height = (uint32_t)wh[1];
        } else if (!strcmp(a, "--eye")) { VALUE(); if (parse_floats(a, v, o->eye, 3, 3, NULL)) return -1; o->have_eye = 1; }
        else if (!strcmp(a, "--target")) { VALUE(); if (parse_floats(a, v, o->target, 3, 3, NULL)) return -1; o->have_target = 1; }
        else if (!strcmp(a, "--correction")) {
            VALUE();
            if (parse_floats(a, v, o->correction, 9, 12, &n)) return -1;
            if (n != 9 && n != 12) {
                fprintf(stderr, "dynem: --correction takes 9 (3×3) or 12 (3×4 affine) numbers, column-major\n");
                return -1;
            }
        } else if (!strcmp(a, "--rotate-y")) {
            double d;
            VALUE();
            if (dynem_cli_parse_double(a, v, &d)) return -1;
            o->rotate_y = (float)fmod(d, 360.0); /* the same turn; keeps the float cast in range */
            o->have_rotate_y = 1;
        } else if (!strcmp(a, "--bands")) {
            long b;
            VALUE();
            if (dynem_cli_parse_int(a, v, 1, 16, &b)) return -1;
            o->bands = (int)b;
        } else if ((n = placement_cli_option("render", argc, argv, &i, 0, &o->placement))) {
            if (n < 0) return -1;
        } else if (a[0] == '-') {
            dynem_cli_unknown_option("render", a);
            return -1;
        } else if (!o->input) o->input = a;
        else {
            fprintf(stderr, "dynem render: one input only (got %s and %s)\n", o->input, a);
            return -1;
        }
#undef VALUE
    }
    if (!o->out) {
        fprintf(stderr, "dynem render: -o OUT.png is required\n");
        return -1;
    }
    if (!o->input == !o->procedural) {
        fprintf(stderr, "dynem render: give BAKED.glb or --procedural sphere|blob\n");
        return -1;
    }
    if (o->have_rotate_y && o->placement.have_yaw) {
        fprintf(stderr, "dynem render: --rotate-y and --object-rotation are the same turn: give one\n");
        return -1;
    }
    if (o->placement.have_yaw) o->rotate_y = o->placement.yaw_deg;
    return 0;
}

/* look_at needs a view direction that is not zero and not vertical (its "down" is -Y). */
static int check_view(const double eye[3], const double target[3])
{
    double z[3], len = 0, horizontal;
    for (int k = 0; k < 3; ++k) z[k] = target[k] - eye[k], len = fmax(len, fabs(z[k]));
    if (len == 0) {
        fprintf(stderr, "dynem render: --eye and --target coincide (%g,%g,%g): no view direction\n", eye[0], eye[1],
                eye[2]);
        return -1;
    }
    horizontal = hypot(z[0] / len, z[2] / len) / hypot(hypot(z[0] / len, z[1] / len), z[2] / len);
    if (horizontal < 1e-6) {
        fprintf(stderr, "dynem render: the view from --eye to --target is vertical: the camera's roll is undefined "
                        "(move the eye sideways)\n");
        return -1;
    }
    return 0;
}

/* The renderer takes a correction with its inverse, as the acquirer computes both; this
 * command takes the forward [M | b] (current → reference, as dynem replay writes it) and
 * inverts it by the acquirer's rule. All zero = identity. */
static int correction_with_inverse(const float forward[12], dynem_colour_correction* out, char* err, size_t err_size)
{
    memset(out, 0, sizeof *out);
    float scale = 0;
    for (int i = 0; i < 12; ++i) scale = fmaxf(scale, fabsf(forward[i]));
    if (scale == 0) return 0;
    if (dynem_colour_correction_from_matrix(forward, out) != DYNEM_OK)
        return dynem_tool_fail(err, err_size, "--correction: %s", dynem_last_error());
    return 0;
}

static int render_main(const render_options* o)
{
    int rc = 1;
    char err[512] = "";
    int sh_bands = 0;
    float* sh = NULL;
    uint8_t *background = NULL, *pixels = NULL;
    int bw = 0, bh = 0;
    dynem_render_session* s = NULL;

    if (o->sh_path) {
        if (dynem_cli_sh_read(o->sh_path, &sh_bands, &sh, err, sizeof err)) goto done; /* JSON or an image */
    } else {
        sh_bands = 5;
        sh = malloc(sizeof *sh * 75);
        if (!sh) goto done;
        dynem_scene_lighting(sh_bands, sh);
        fprintf(stderr, "dynem render: no --sh given, using the built-in test lighting\n");
    }
    if (o->background) {
        if (dynem_frame_png_read(o->background, &bw, &bh, &background, err, sizeof err)) goto done;
    } else if ((background = malloc((size_t)o->width * o->height * 4))) {
        /* a neutral backdrop (light grey, darker towards the bottom) so the shadow reads */
        bw = (int)o->width, bh = (int)o->height;
        for (int y = 0; y < bh; ++y)
            for (int x = 0; x < bw; ++x) {
                uint8_t* p = background + ((size_t)y * bw + x) * 4;
                p[0] = p[1] = p[2] = (uint8_t)(210 - 50 * y / bh), p[3] = 255;
            }
    }
    dynem_colour_correction correction;
    if (correction_with_inverse(o->correction, &correction, err, sizeof err)) goto done;
    dynem_render_session_desc sd = {.asset = o->input, .procedural = o->procedural, .cosine_fallback = o->cosine,
                                    .width = o->width, .height = o->height};
    if (dynem_render_session_open(&sd, &s, err, sizeof err)) goto done;
    dynem_render_asset_info info = dynem_render_session_info(s);
    /* scale and turn about the asset's origin (tools/placement.h, up = +Y); the default
     * camera frames the scaled bounds, before the turn */
    placement_object placed = {.scale = o->placement.scale, .size = o->placement.size, .yaw_deg = o->rotate_y};
    memcpy(placed.bounds_min, info.bounds_min, sizeof placed.bounds_min);
    memcpy(placed.bounds_max, info.bounds_max, sizeof placed.bounds_max);
    const float scale = placement_scale(&placed);
    for (int k = 0; k < 3; ++k) info.bounds_min[k] *= scale, info.bounds_max[k] *= scale;
    const dynem_render_asset_info* asset = &info;

    dynem_render_frame_desc d = {.sh_bands = sh_bands, .sh = (const float(*)[3])sh, .shade_bands = o->bands,
                                 .background_rgba8 = background, .background_width = (uint32_t)bw,
                                 .background_height = (uint32_t)bh, .correction = correction};
    dynem_render_default_camera(asset->bounds_min, asset->bounds_max, o->width, o->height, &d.camera, &d.near_plane,
                                &d.far_plane);
    if (o->have_camera) {
        dynem_intrinsics* k = &d.camera.intrinsics;
        k->fx = o->camera[0], k->fy = o->camera[1], k->cx = o->camera[2], k->cy = o->camera[3];
    }
    if (o->have_eye || o->have_target) {
        double eye[3], target[3];
        for (int k = 0; k < 3; ++k) {
            eye[k] = o->have_eye ? o->eye[k] : d.camera.pose[12 + k];
            target[k] = o->have_target ? o->target[k] : 0.5 * (asset->bounds_min[k] + asset->bounds_max[k]);
        }
        if (check_view(eye, target)) goto done;
        dynem_scene_look_at(eye, target, d.camera.pose);
    }
    placement_model_about_origin(&placed, d.model);
    if (scale != 1 || o->rotate_y != 0)
        printf("dynem render: object scaled by %.4g and turned %.4g deg about +Y (about its origin); bounds (%.3f, "
               "%.3f, %.3f) to (%.3f, %.3f, %.3f) before the turn\n", scale, o->rotate_y, info.bounds_min[0],
               info.bounds_min[1], info.bounds_min[2], info.bounds_max[0], info.bounds_max[1], info.bounds_max[2]);
    pixels = malloc((size_t)o->width * o->height * 4);
    if (!pixels) goto done;
    if (dynem_render_session_frame(s, &d, pixels, err, sizeof err)) goto done;
    if (dynem_frame_png_write(o->out, (int)o->width, (int)o->height, pixels, err, sizeof err)) goto done;
    printf("dynem render: %s (%u vertices, %d-band transfer, %d-band lighting) -> %s (%ux%u, %s)\n",
           o->input ? o->input : o->procedural, asset->vertex_count, asset->bands, sh_bands, o->out, o->width,
           o->height, dynem_render_session_gl_info(s));
    rc = 0;
done:
    if (rc && err[0]) fprintf(stderr, "dynem render: %s\n", err);
    dynem_render_session_close(s);
    free(sh), free(background), free(pixels);
    return rc;
}

DYNEM_COMMAND_OPTIONS(render,
    {"-o, --out", "OUT.png", NULL, "output PNG (required)"},
    {"--procedural", "sphere|blob", NULL, "a procedural asset instead of BAKED.glb"},
    {"--sh", "COEFFS.json|IMAGE", "built-in test lighting", "SH lighting: dynem sh --json output, or a lat-long .hdr/.pfm/.exr projected as dynem sh does"},
    {"--bands", "N", "all", "shade with at most N bands, 1..16"},
    {"--size", "W,H", "640,480", "image size, 1..8192"},
    {"--camera", "fx,fy,cx,cy,W,H", "framing the asset", "pinhole intrinsics and image size"},
    {"--eye", "x,y,z", "front, above, left of the asset", "camera position, world metres"},
    {"--target", "x,y,z", "the asset's bounds centre", "point the camera looks at"},
    {"--rotate-y", "DEG", "0", "turn the asset about +Y, degrees"},
    {"--object-scale", "S", "1", "scale the asset by S"},
    {"--object-size", "M", "the asset's own size", "fit the asset's largest extent to M metres"},
    {"--object-rotation", "DEG", "0", "yaw about the up axis, degrees"},
    {"--background", "IMG.png", "a grey gradient", "image composited behind the object"},
    {"--correction", "m0..m8[,b0,b1,b2]", "identity", "colour correction (current -> reference, column-major), applied inverted"},
    {"--cosine", NULL, NULL, "an asset without transfer: unshadowed cosine shading"},
    {"--gl", "egl|osmesa", "egl", "headless GL backend (osmesa runs dynem-osmesa)"})

DYNEM_COMMAND(render,
              "render BAKED.glb|--procedural sphere|blob [--sh COEFFS.json] -o OUT.png [--camera fx,fy,cx,cy,W,H] "
              "[--size W,H] [--eye x,y,z] [--target x,y,z] [--background IMG.png] [--correction m0..m8[,b0,b1,b2]] "
              "[--rotate-y DEG] [--bands N] [--cosine] [--gl egl|osmesa]",
              "render one SH-lit test frame to PNG")
{
    if (dynem_headless_select(argc, argv)) return 2;
    render_options o;
    if (parse_options(argc, argv, &o)) return 2;
    return render_main(&o);
}
