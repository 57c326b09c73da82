/* cmd_synth.c — `dynem synth OUT_DIR [--frames N] [--seed S]`: writes the synthetic
 * RGB-D sequence of tests/support/synth.h with its ground truth.
 *
 * Layout (read back by `dynem replay`):
 *   sequence.json        {"format": "dynem-synth-1", "seed", "origin": [x,y,z],
 *                         "depth": {"width","height","intrinsics"}, "colour": {"width",
 *                         "height","format":"nv21","intrinsics"}, "frames": [{"index",
 *                         "timestamp","depth_file","points","depth_pose",
 *                         "colour_timestamp","colour_file","colour_pose","exposure",
 *                         "white_balance":[r,g,b]}], "ground_truth": {"em": "gt-em.exr",
 *                         "preview": "gt-em.png", "width", "height"}}
 *                        intrinsics = {"fx","fy","cx","cy","distortion":[...]}; poses are
 *                        16 numbers, column-major, sensor → world.
 *   depth-NNNNNN.bin     points × (x, y, z, confidence) float32 little-endian, depth frame
 *   colour-NNNNNN.nv21   Y plane (w·h bytes) then interleaved VU (w·h/2 bytes)
 *   gt-em.exr            true radiance (scene-linear R, G, B; the camera records
 *                        exposure · white_balance ⊙ radiance) and Z = range from the origin,
 *                        2000 × 1000, seen from the origin
 *   gt-em.png            its preview (sRGB, clipped)
 *
 * --world-rotation AX,AY,AZ,DEG turns the whole world (every pose and the origin) by DEG
 * degrees about the axis (right-handed): the same recording in another convention, whose
 * up is then Q·(0, 1, 0) (sequence.json "world_rotation": [ax, ay, az, deg], the unit
 * axis; tests/test_up_cli.sh). The ground truth stays in the unturned, +Y-up frame (its
 * EXR origin is the unturned origin). */
#include "cli.h"
#include "png_io.h"
#include "synth.h"

#include <cjson/cJSON.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

static cJSON* floats(const float* v, int n)
{
    cJSON* a = cJSON_CreateArray();
    for (int i = 0; i < n; ++i) cJSON_AddItemToArray(a, cJSON_CreateNumber(v[i]));
    return a;
}

static cJSON* intrinsics_json(const dynem_intrinsics* k)
{
    cJSON* o = cJSON_CreateObject();
    cJSON_AddNumberToObject(o, "fx", k->fx);
    cJSON_AddNumberToObject(o, "fy", k->fy);
    cJSON_AddNumberToObject(o, "cx", k->cx);
    cJSON_AddNumberToObject(o, "cy", k->cy);
    cJSON_AddItemToObject(o, "distortion", floats(k->distortion, k->distortion_count));
    return o;
}

static int write_file(const char* path, const void* data, size_t size)
{
    FILE* f = fopen(path, "wb");
    if (!f || fwrite(data, 1, size, f) != size || fclose(f)) {
        fprintf(stderr, "dynem synth: cannot write %s: %s\n", path, strerror(errno));
        if (f) fclose(f);
        return -1;
    }
    return 0;
}

/* sRGB encoding in float, as the previews have always been written (the double-precision
 * dynem_srgb_encode of tools/render_scene.h rounds a few texels one level apart). */
static float preview_srgb(float v)
{
    return v <= 0.0031308f ? 12.92f * v : 1.055f * powf(v, 1 / 2.4f) - 0.055f;
}

/* sRGB 8-bit preview of a linear RGB map (clipped), unknown texels black. */
int dynem_cli_write_em_png(const char* path, const float* colour, const uint8_t* known, int W, int H)
{
    uint8_t* px = malloc((size_t)W * H * 3);
    if (!px) return -1;
    for (size_t i = 0; i < (size_t)W * H * 3; ++i) {
        float v = known && !known[i / 3] ? 0 : colour[i];
        v = v < 0 ? 0 : (v > 1 ? 1 : v);
        px[i] = (uint8_t)(255 * preview_srgb(v) + 0.5f);
    }
    int rc = dynem_png_write(path, px, W, H, 3);
    free(px);
    return rc;
}

/* Q (row-major) from an axis and an angle in degrees (Rodrigues, in double). */
static void axis_angle(const double axis[3], double deg, double q[9])
{
    double c = cos(deg * M_PI / 180), s = sin(deg * M_PI / 180), x = axis[0], y = axis[1], z = axis[2];
    double m[9] = {c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s,
                   y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s,
                   z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)};
    memcpy(q, m, sizeof m);
}

/* p ← Q p for a point or direction. */
static void turn(const double q[9], float p[3])
{
    double v[3] = {p[0], p[1], p[2]};
    for (int k = 0; k < 3; ++k) p[k] = (float)(q[3 * k] * v[0] + q[3 * k + 1] * v[1] + q[3 * k + 2] * v[2]);
}

/* A column-major camera → world pose turned: Q · pose. */
static void turn_pose(const double q[9], float pose[16])
{
    for (int c = 0; c < 4; ++c) turn(q, pose + 4 * c);
}

/* --world-rotation AX,AY,AZ,DEG: the unit axis into axis_deg[0..2], the angle into [3]. */
static int parse_world_rotation(const char* v, double axis_deg[4])
{
    char extra;
    if (sscanf(v, "%lf,%lf,%lf,%lf%c", &axis_deg[0], &axis_deg[1], &axis_deg[2], &axis_deg[3], &extra) == 4) {
        double l = sqrt(axis_deg[0] * axis_deg[0] + axis_deg[1] * axis_deg[1] + axis_deg[2] * axis_deg[2]);
        if (l > 1e-9 && isfinite(l) && fabs(axis_deg[3]) <= 360) {
            for (int k = 0; k < 3; ++k) axis_deg[k] /= l;
            return 0;
        }
    }
    fprintf(stderr, "dynem synth: --world-rotation expects AX,AY,AZ,DEG (a non-zero finite axis, |DEG| <= 360), got '%s'\n", v);
    return -1;
}

DYNEM_COMMAND_OPTIONS(synth,
    {"--frames", "N", "240", "frames in the sequence, 1..100000"},
    {"--view-frames", "V", "0", "of those, the last V: the device steps back and looks at the object site"},
    {"--seed", "S", "1", "random seed of the room and the trajectory, 0..2^31-1"},
    {"--world-rotation", "AX,AY,AZ,DEG", "none", "turn the world (poses, origin) by DEG about the axis: up becomes Q*(0,1,0)"})

DYNEM_COMMAND(synth, "synth OUT_DIR [--frames N] [--seed S] [--view-frames V] [--world-rotation AX,AY,AZ,DEG]",
              "write a synthetic RGB-D sequence with ground truth (see tools/cmd_synth.c)")
{
    const char* out = NULL;
    long frames = 240, seed = 1, view_frames = 0;
    double rot_axis_deg[4] = {0, 1, 0, 0}, q[9];
    for (int i = 1; i < argc; ++i) {
        if (!strcmp(argv[i], "--frames")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v || dynem_cli_parse_int("--frames", v, 1, 100000, &frames)) return 2;
        } else if (!strcmp(argv[i], "--view-frames")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v || dynem_cli_parse_int("--view-frames", v, 0, 100000, &view_frames)) return 2;
        } else if (!strcmp(argv[i], "--world-rotation")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v || parse_world_rotation(v, rot_axis_deg)) return 2;
        } else if (!strcmp(argv[i], "--seed")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v || dynem_cli_parse_int("--seed", v, 0, 0x7fffffff, &seed)) return 2;
        } else if (argv[i][0] == '-') {
            return dynem_cli_unknown_option("synth", argv[i]);
        } else if (out) {
            fprintf(stderr, "dynem synth: more than one OUT_DIR ('%s')\n", argv[i]);
            return 2;
        } else {
            out = argv[i];
        }
    }
    if (!out) {
        fprintf(stderr, "usage: dynem synth OUT_DIR [--frames N] [--seed S] [--view-frames V] [--world-rotation AX,AY,AZ,DEG]\n");
        return 2;
    }
    if (mkdir(out, 0777) && errno != EEXIST) {
        fprintf(stderr, "dynem synth: cannot create %s: %s\n", out, strerror(errno));
        return 1;
    }
    if (view_frames >= frames) {
        fprintf(stderr, "dynem synth: --view-frames must be smaller than --frames\n");
        return 2;
    }
    dynem__synth_desc sd = {.seed = (uint32_t)seed, .frames = (int)frames, .view_frames = (int)view_frames};
    dynem__synth* s = dynem__synth_create(&sd);
    dynem__synth_frame f;
    if (!s || !dynem__synth_frame_alloc(s, &f)) {
        fprintf(stderr, "dynem synth: out of memory\n");
        dynem__synth_destroy(s);
        return 1;
    }
    int dw, dh, cw, ch;
    dynem__synth_sizes(s, NULL, &dw, &dh, &cw, &ch);
    float origin[3], turned_origin[3];
    dynem__synth_origin(s, origin);
    axis_angle(rot_axis_deg, rot_axis_deg[3], q);
    memcpy(turned_origin, origin, sizeof origin);
    turn(q, turned_origin);
    cJSON* root = cJSON_CreateObject();
    cJSON_AddStringToObject(root, "format", "dynem-synth-1");
    cJSON_AddNumberToObject(root, "seed", (double)seed);
    cJSON_AddItemToObject(root, "origin", floats(rot_axis_deg[3] != 0 ? turned_origin : origin, 3));
    if (rot_axis_deg[3] != 0) {
        float v[4] = {(float)rot_axis_deg[0], (float)rot_axis_deg[1], (float)rot_axis_deg[2], (float)rot_axis_deg[3]};
        cJSON_AddItemToObject(root, "world_rotation", floats(v, 4));
    }
    cJSON* list = cJSON_CreateArray();
    char path[4096], name[64];
    int rc = 0;
    for (int i = 0; i < frames && !rc; ++i) {
        dynem__synth_render(s, i, &f);
        if (rot_axis_deg[3] != 0) turn_pose(q, f.depth_pose), turn_pose(q, f.colour_pose);
        if (i == 0) {
            cJSON* d = cJSON_AddObjectToObject(root, "depth");
            cJSON_AddNumberToObject(d, "width", dw);
            cJSON_AddNumberToObject(d, "height", dh);
            cJSON_AddItemToObject(d, "intrinsics", intrinsics_json(&f.depth_k));
            cJSON* c = cJSON_AddObjectToObject(root, "colour");
            cJSON_AddNumberToObject(c, "width", cw);
            cJSON_AddNumberToObject(c, "height", ch);
            cJSON_AddStringToObject(c, "format", "nv21");
            cJSON_AddItemToObject(c, "intrinsics", intrinsics_json(&f.colour_k));
        }
        cJSON* e = cJSON_CreateObject();
        cJSON_AddNumberToObject(e, "index", i);
        cJSON_AddNumberToObject(e, "timestamp", f.depth_time);
        snprintf(name, sizeof name, "depth-%06d.bin", i);
        cJSON_AddStringToObject(e, "depth_file", name);
        snprintf(path, sizeof path, "%s/%s", out, name);
        rc |= write_file(path, f.points, sizeof(float) * 4 * f.point_count);
        cJSON_AddNumberToObject(e, "points", f.point_count);
        cJSON_AddItemToObject(e, "depth_pose", floats(f.depth_pose, 16));
        cJSON_AddNumberToObject(e, "colour_timestamp", f.colour_time);
        snprintf(name, sizeof name, "colour-%06d.nv21", i);
        cJSON_AddStringToObject(e, "colour_file", name);
        snprintf(path, sizeof path, "%s/%s", out, name);
        rc |= write_file(path, f.nv21, (size_t)cw * ch * 3 / 2);
        cJSON_AddItemToObject(e, "colour_pose", floats(f.colour_pose, 16));
        cJSON_AddNumberToObject(e, "exposure", f.exposure);
        cJSON_AddItemToObject(e, "white_balance", floats(f.wb, 3));
        cJSON_AddItemToArray(list, e);
    }
    cJSON_AddItemToObject(root, "frames", list);
    const int W = 2000, H = 1000;
    float* L = malloc(sizeof(float) * 3 * W * H);
    float* D = malloc(sizeof(float) * W * H);
    uint8_t* K = malloc((size_t)W * H);
    if (!rc && L && D && K) {
        dynem__synth_ground_truth(s, origin, W, H, L, D);
        for (int t = 0; t < W * H; ++t) K[t] = D[t] > 0;
        dynem_em_view v = {.width = W, .height = H, .colour = L, .depth = D, .known = K};
        memcpy(v.origin, origin, sizeof origin);
        snprintf(path, sizeof path, "%s/gt-em.exr", out);
        if (dynem_em_write_exr(NULL, path, &v) != DYNEM_OK) {
            fprintf(stderr, "dynem synth: %s\n", dynem_last_error());
            rc = -1;
        }
        snprintf(path, sizeof path, "%s/gt-em.png", out);
        rc |= dynem_cli_write_em_png(path, L, K, W, H);
        cJSON* gt = cJSON_AddObjectToObject(root, "ground_truth");
        cJSON_AddStringToObject(gt, "em", "gt-em.exr");
        cJSON_AddStringToObject(gt, "preview", "gt-em.png");
        cJSON_AddNumberToObject(gt, "width", W);
        cJSON_AddNumberToObject(gt, "height", H);
    } else if (!rc) {
        fprintf(stderr, "dynem synth: out of memory\n");
        rc = -1;
    }
    free(L), free(D), free(K);
    char* text = cJSON_Print(root);
    snprintf(path, sizeof path, "%s/sequence.json", out);
    if (!rc) rc = write_file(path, text, strlen(text));
    free(text);
    cJSON_Delete(root);
    dynem__synth_frame_free(&f);
    dynem__synth_destroy(s);
    if (!rc) printf("dynem synth: %ld frames in %s\n", frames, out);
    return rc ? 1 : 0;
}
