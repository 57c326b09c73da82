/* cmd_replay.c — `dynem replay SEQ --out DIR [--frames N] [--origin X,Y,Z]`: runs a
 * recorded sequence through the public acquisition ABI, like a device would.
 *
 * Layouts (detected from the files in SEQ):
 *  - synthetic (`dynem synth`): sequence.json + depth-*.bin + colour-*.nv21;
 *  - Microsoft 7-Scenes: frame-N.color.png (RGB8), frame-N.depth.png (16-bit mm, 0 =
 *    invalid), frame-N.pose.txt (4×4 camera → world, row-major text), camera-
 *    intrinsics.txt (3×3 K); depth and colour registered;
 *  - TUM RGB-D: rgb.txt, depth.txt, groundtruth.txt (t tx ty tz qx qy qz qw), depth PNG
 *    16-bit with 5000 units per metre, intrinsics 525/525/319.5/239.5 unless SEQ has a
 *    camera-intrinsics.txt; each depth frame takes the nearest colour and pose (≤ 20 ms).
 * --depth-scale overrides the depth PNG units per metre (7-Scenes 1000, TUM 5000);
 * --mse-threshold the colour-correction gate (noisier sensors need more than the default).
 * --splat points writes pixels instead of the default triangles (dynem/acquire.h).
 * Real sequences become point clouds (depth subsampled 2× to a 320×240 RGB-D image,
 * confidence 1) and NV21 colour frames. Default EM origin: the synthetic sequence's own;
 * for real sequences 1 m in front of the first camera (P₀ · (0, 0, 1)).
 * Writes DIR/em.exr (R G B A Z), em.png, em-depth.png and frames.json =
 * {"frames": [{"index", "accepted", "outcome", "points", "placed", "reliable", "filled",
 * "pairs", "mse", "em_pixels_changed"}]}, plus (tools/replay_stages.c) lighting.json =
 * {"bands": N, "frames": [{"index", "accepted", "mse", "correction", "coeffs"}]} (SH of
 * the EM, linear, reference colour space, world frame), engine-lighting.json (Unity L2 +
 * dominant light per frame) and timings.json with the per-stage table; with --mesh
 * BAKED.glb also frame-NNNN.png (the object rendered over each camera frame) and
 * contact-sheet.png. One loop iteration per depth frame. */
#include "bench.h"
#include "cli.h"
#include "headless.h"
#include "png_io.h"
#include "replay_stages.h"
#include "dynem/acquire.h"

#include <cjson/cJSON.h>
#include <dirent.h>
#include <stdbool.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

int dynem_cli_write_em_png(const char* path, const float* colour, const uint8_t* known, int W, int H);

typedef struct source source;
struct source {
    int count;
    int depth_width, depth_height;
    float origin[3];
    bool has_origin;
    /* fills the two frames (buffers owned by the source, valid until the next load) */
    int (*load)(source* s, int i, dynem_depth_frame* d, dynem_colour_frame* c);
    void (*close)(source* s);
    char dir[2048];
    cJSON* json;                 /* synthetic */
    int* ids;                    /* 7-Scenes frame numbers */
    char (*tum_rgb)[256], (*tum_depth)[256];
    double* tum_time;
    float (*tum_pose)[16];
    float K[4];                  /* fx fy cx cy of the real camera */
    float depth_scale;           /* depth PNG units per metre; 0 = the layout's own */
    float* points;
    uint8_t* nv21;
    size_t nv21_cap;
};

static char* read_text(const char* path, size_t* size)
{
    FILE* f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char* buf = n >= 0 ? malloc((size_t)n + 1) : NULL;
    if (buf && fread(buf, 1, (size_t)n, f) != (size_t)n) free(buf), buf = NULL;
    fclose(f);
    if (buf) buf[n] = 0;
    if (size && buf) *size = (size_t)n;
    return buf;
}

static bool exists(const char* dir, const char* name)
{
    char p[4096];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    struct stat st;
    return stat(p, &st) == 0;
}

/* ------------------------------------------------------------- synthetic */

static int json_floats(const cJSON* a, float* out, int n)
{
    if (!cJSON_IsArray(a) || cJSON_GetArraySize(a) != n) return -1;
    for (int i = 0; i < n; ++i) {
        const cJSON* v = cJSON_GetArrayItem(a, i);
        if (!cJSON_IsNumber(v)) return -1;
        out[i] = (float)v->valuedouble;
    }
    return 0;
}

static int json_intrinsics(const cJSON* o, dynem_intrinsics* k)
{
    memset(k, 0, sizeof *k);
    const cJSON* d = cJSON_GetObjectItem(o, "distortion");
    if (!cJSON_IsArray(d) || cJSON_GetArraySize(d) > 5) return -1;
    k->fx = (float)cJSON_GetNumberValue(cJSON_GetObjectItem(o, "fx"));
    k->fy = (float)cJSON_GetNumberValue(cJSON_GetObjectItem(o, "fy"));
    k->cx = (float)cJSON_GetNumberValue(cJSON_GetObjectItem(o, "cx"));
    k->cy = (float)cJSON_GetNumberValue(cJSON_GetObjectItem(o, "cy"));
    k->distortion_count = cJSON_GetArraySize(d);
    return json_floats(d, k->distortion, k->distortion_count);
}

static int synth_load(source* s, int i, dynem_depth_frame* d, dynem_colour_frame* c)
{
    const cJSON* e = cJSON_GetArrayItem(cJSON_GetObjectItem(s->json, "frames"), i);
    const cJSON* dj = cJSON_GetObjectItem(s->json, "depth");
    const cJSON* cj = cJSON_GetObjectItem(s->json, "colour");
    int cw = (int)cJSON_GetNumberValue(cJSON_GetObjectItem(cj, "width"));
    int ch = (int)cJSON_GetNumberValue(cJSON_GetObjectItem(cj, "height"));
    const char* dn = cJSON_GetStringValue(cJSON_GetObjectItem(e, "depth_file"));
    const char* cn = cJSON_GetStringValue(cJSON_GetObjectItem(e, "colour_file"));
    if (!e || !dn || !cn || cw <= 0 || ch <= 0 || cw > 16384 || ch > 16384) return -1;
    *d = (dynem_depth_frame){.struct_size = sizeof *d};
    *c = (dynem_colour_frame){.struct_size = sizeof *c, .format = DYNEM_PIXEL_NV21, .width = cw, .height = ch};
    if (json_floats(cJSON_GetObjectItem(e, "depth_pose"), d->pose, 16) ||
        json_floats(cJSON_GetObjectItem(e, "colour_pose"), c->pose, 16) ||
        json_intrinsics(cJSON_GetObjectItem(dj, "intrinsics"), &d->intrinsics) ||
        json_intrinsics(cJSON_GetObjectItem(cj, "intrinsics"), &c->intrinsics))
        return -1;
    d->timestamp = cJSON_GetNumberValue(cJSON_GetObjectItem(e, "timestamp"));
    c->timestamp = cJSON_GetNumberValue(cJSON_GetObjectItem(e, "colour_timestamp"));
    char p[4096];
    size_t size = 0;
    snprintf(p, sizeof p, "%s/%s", s->dir, dn);
    free(s->points);
    s->points = (float*)read_text(p, &size);
    if (!s->points || size % 16) return -1;
    d->points = s->points;
    d->point_count = (uint32_t)(size / 16);
    snprintf(p, sizeof p, "%s/%s", s->dir, cn);
    free(s->nv21);
    s->nv21 = (uint8_t*)read_text(p, &size);
    if (!s->nv21 || size != (size_t)cw * ch * 3 / 2) return -1;
    c->planes[0] = s->nv21, c->planes[1] = s->nv21 + (size_t)cw * ch;
    c->strides[0] = c->strides[1] = cw;
    return 0;
}

static int open_synth(source* s)
{
    char p[4096];
    snprintf(p, sizeof p, "%s/sequence.json", s->dir);
    char* text = read_text(p, NULL);
    s->json = text ? cJSON_Parse(text) : NULL;
    free(text);
    const cJSON* frames = cJSON_GetObjectItem(s->json, "frames");
    const cJSON* dj = cJSON_GetObjectItem(s->json, "depth");
    if (!cJSON_IsArray(frames) || !dj || json_floats(cJSON_GetObjectItem(s->json, "origin"), s->origin, 3)) {
        fprintf(stderr, "dynem replay: %s is not a dynem synthetic sequence\n", p);
        return -1;
    }
    s->count = cJSON_GetArraySize(frames);
    s->depth_width = (int)cJSON_GetNumberValue(cJSON_GetObjectItem(dj, "width"));
    s->depth_height = (int)cJSON_GetNumberValue(cJSON_GetObjectItem(dj, "height"));
    s->has_origin = true;
    s->load = synth_load;
    return 0;
}

/* ------------------------------------------------------------- real RGB-D */

static void rgb_to_nv21(const uint8_t* rgb, int W, int H, uint8_t* out)
{
    uint8_t* vu = out + (size_t)W * H;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            const uint8_t* p = rgb + 3 * ((size_t)y * W + x);
            out[(size_t)y * W + x] = (uint8_t)lrintf(fminf(255, 0.299f * p[0] + 0.587f * p[1] + 0.114f * p[2]));
        }
    for (int y = 0; y < H; y += 2)
        for (int x = 0; x < W; x += 2) {
            float u = 0, v = 0;
            for (int k = 0; k < 4; ++k) {
                const uint8_t* p = rgb + 3 * ((size_t)(y + k / 2) * W + x + (k & 1));
                u += -0.168736f * p[0] - 0.331264f * p[1] + 0.5f * p[2] + 128;
                v += 0.5f * p[0] - 0.418688f * p[1] - 0.081312f * p[2] + 128;
            }
            vu[(size_t)(y / 2) * W + x] = (uint8_t)lrintf(fminf(fmaxf(v / 4, 0), 255));
            vu[(size_t)(y / 2) * W + x + 1] = (uint8_t)lrintf(fminf(fmaxf(u / 4, 0), 255));
        }
}

/* Depth PNG (16-bit, `scale` units per metre) + RGB PNG + pose → frames. */
static int load_real(source* s, const char* depth_png, const char* colour_png, const float pose[16], double t,
                     float scale, dynem_depth_frame* d, dynem_colour_frame* c)
{
    void *dep = NULL, *col = NULL;
    int dw, dh, dc, cw, ch, cc;
    if (dynem_png_read(depth_png, &dep, &dw, &dh, &dc)) return -1;
    if (dc != 1 || dynem_png_read(colour_png, &col, &cw, &ch, &cc) || cc != 3 || (cw | ch) & 1) {
        if (dc != 1) fprintf(stderr, "dynem replay: %s is not a 16-bit depth image\n", depth_png);
        else if (col && cc != 3) fprintf(stderr, "dynem replay: %s is not an 8-bit colour image\n", colour_png);
        else if (col) fprintf(stderr, "dynem replay: %s has odd dimensions %dx%d (NV21 needs even)\n", colour_png, cw, ch);
        free(dep), free(col);
        return -1;
    }
    const uint16_t* z16 = dep;
    int W = dw / 2, H = dh / 2;
    if (W != s->depth_width || H != s->depth_height) {
        fprintf(stderr, "dynem replay: %s is %dx%d, expected %dx%d\n", depth_png, dw, dh, 2 * s->depth_width,
                2 * s->depth_height);
        free(dep), free(col);
        return -1;
    }
    float* pts = realloc(s->points, sizeof(float) * 4 * W * H);
    size_t need = (size_t)cw * ch * 3 / 2;
    uint8_t* nv = need > s->nv21_cap ? realloc(s->nv21, need) : s->nv21;
    if (pts) s->points = pts;
    if (nv) s->nv21 = nv, s->nv21_cap = need > s->nv21_cap ? need : s->nv21_cap;
    if (!pts || !nv) {
        free(dep), free(col);
        return -1;
    }
    uint32_t n = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            uint16_t raw = z16[(size_t)(2 * y) * dw + 2 * x];
            if (!raw) continue;
            float z = raw / scale, *p = &pts[4 * n++];
            p[0] = (2 * x - s->K[2]) / s->K[0] * z, p[1] = (2 * y - s->K[3]) / s->K[1] * z, p[2] = z, p[3] = 1;
        }
    rgb_to_nv21(col, cw, ch, nv);
    free(dep), free(col);
    *d = (dynem_depth_frame){.struct_size = sizeof *d, .points = pts, .point_count = n, .timestamp = t,
                             .intrinsics = {.fx = s->K[0] / 2, .fy = s->K[1] / 2, .cx = s->K[2] / 2, .cy = s->K[3] / 2}};
    memcpy(d->pose, pose, 64);
    *c = (dynem_colour_frame){.struct_size = sizeof *c, .format = DYNEM_PIXEL_NV21, .width = cw, .height = ch,
                              .planes = {nv, nv + (size_t)cw * ch}, .strides = {cw, cw}, .timestamp = t,
                              .intrinsics = {.fx = s->K[0], .fy = s->K[1], .cx = s->K[2], .cy = s->K[3]}};
    memcpy(c->pose, pose, 64);
    return 0;
}

static int read_intrinsics(source* s, float fx, float fy, float cx, float cy)
{
    s->K[0] = fx, s->K[1] = fy, s->K[2] = cx, s->K[3] = cy;
    char p[4096];
    snprintf(p, sizeof p, "%s/camera-intrinsics.txt", s->dir);
    char* text = read_text(p, NULL);
    if (!text) return 0;
    float k[9];
    int got = sscanf(text, "%f %f %f %f %f %f %f %f %f", &k[0], &k[1], &k[2], &k[3], &k[4], &k[5], &k[6], &k[7], &k[8]);
    free(text);
    if (got != 9 || !(k[0] > 0) || !(k[4] > 0)) {
        fprintf(stderr, "dynem replay: %s: expected a 3x3 matrix\n", p);
        return -1;
    }
    s->K[0] = k[0], s->K[1] = k[4], s->K[2] = k[2], s->K[3] = k[5];
    return 0;
}

static int cmp_int(const void* a, const void* b) { return *(const int*)a - *(const int*)b; }

static int scenes_load(source* s, int i, dynem_depth_frame* d, dynem_colour_frame* c)
{
    char dp[4096], cp[4096], pp[4096];
    snprintf(dp, sizeof dp, "%s/frame-%06d.depth.png", s->dir, s->ids[i]);
    snprintf(cp, sizeof cp, "%s/frame-%06d.color.png", s->dir, s->ids[i]);
    snprintf(pp, sizeof pp, "%s/frame-%06d.pose.txt", s->dir, s->ids[i]);
    char* text = read_text(pp, NULL);
    float m[16], pose[16];
    int got = text ? sscanf(text, "%f %f %f %f %f %f %f %f %f %f %f %f %f %f %f %f", &m[0], &m[1], &m[2], &m[3], &m[4],
                            &m[5], &m[6], &m[7], &m[8], &m[9], &m[10], &m[11], &m[12], &m[13], &m[14], &m[15])
                     : 0;
    free(text);
    if (got != 16) {
        fprintf(stderr, "dynem replay: %s: expected 16 numbers\n", pp);
        return -1;
    }
    for (int r = 0; r < 4; ++r)
        for (int col = 0; col < 4; ++col) pose[col * 4 + r] = m[r * 4 + col]; /* row-major text → column-major */
    return load_real(s, dp, cp, pose, s->ids[i] / 30.0, s->depth_scale ? s->depth_scale : 1000.f, d, c);
}

static int open_7scenes(source* s)
{
    DIR* dir = opendir(s->dir);
    if (!dir) return -1;
    int cap = 0;
    struct dirent* e;
    while ((e = readdir(dir))) {
        int id;
        char tail[32];
        if (sscanf(e->d_name, "frame-%d.%31s", &id, tail) == 2 && !strcmp(tail, "color.png")) {
            if (s->count == cap) {
                cap = cap ? 2 * cap : 64;
                int* ids = realloc(s->ids, sizeof(int) * cap);
                if (!ids) break;
                s->ids = ids;
            }
            s->ids[s->count++] = id;
        }
    }
    closedir(dir);
    if (!s->count) return -1;
    qsort(s->ids, s->count, sizeof(int), cmp_int);
    s->depth_width = 320, s->depth_height = 240;
    s->load = scenes_load;
    return read_intrinsics(s, 585, 585, 320, 240);
}

/* Grows two parallel arrays to hold n + 1 entries; on failure both keep their old blocks
 * (freed by the caller) and -1 is returned. */
static int grow2(void** a, size_t a_elem, void** b, size_t b_elem, int n, int* cap)
{
    if (n < *cap) return 0;
    int c = *cap ? 2 * *cap : 256;
    void* na = realloc(*a, a_elem * (size_t)c);
    if (na) *a = na;
    void* nb = na ? realloc(*b, b_elem * (size_t)c) : NULL;
    if (nb) *b = nb;
    if (!na || !nb) return -1;
    *cap = c;
    return 0;
}

/* TUM: "timestamp filename" lines; '#' comments. */
static int tum_list(const char* dir, const char* name, double** times, char (**files)[256])
{
    char p[4096];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    char* text = read_text(p, NULL);
    if (!text) return -1;
    int n = 0, cap = 0;
    for (char* line = strtok(text, "\n"); line; line = strtok(NULL, "\n")) {
        double t;
        char f[256];
        if (line[0] == '#' || sscanf(line, "%lf %255s", &t, f) != 2) continue;
        if (grow2((void**)times, sizeof(double), (void**)files, 256, n, &cap)) {
            n = -1;
            break;
        }
        (*times)[n] = t;
        memcpy((*files)[n++], f, 256);
    }
    free(text);
    return n;
}

static int tum_load(source* s, int i, dynem_depth_frame* d, dynem_colour_frame* c)
{
    char dp[4096], cp[4096];
    snprintf(dp, sizeof dp, "%s/%s", s->dir, s->tum_depth[i]);
    snprintf(cp, sizeof cp, "%s/%s", s->dir, s->tum_rgb[i]);
    return load_real(s, dp, cp, s->tum_pose[i], s->tum_time[i], s->depth_scale ? s->depth_scale : 5000.f, d, c);
}

static int open_tum(source* s)
{
    double *rt = NULL, *dt = NULL;
    char(*rf)[256] = NULL, (*df)[256] = NULL;
    int nr = tum_list(s->dir, "rgb.txt", &rt, &rf), nd = tum_list(s->dir, "depth.txt", &dt, &df);
    char p[4096];
    snprintf(p, sizeof p, "%s/groundtruth.txt", s->dir);
    char* text = read_text(p, NULL);
    int ng = 0, cap = 0;
    double* gt_t = NULL;
    float(*gt)[7] = NULL;
    for (char* line = text ? strtok(text, "\n") : NULL; line; line = strtok(NULL, "\n")) {
        double t;
        float v[7];
        if (line[0] == '#' || sscanf(line, "%lf %f %f %f %f %f %f %f", &t, &v[0], &v[1], &v[2], &v[3], &v[4], &v[5], &v[6]) != 8)
            continue;
        if (grow2((void**)&gt_t, sizeof(double), (void**)&gt, sizeof(float[7]), ng, &cap)) {
            ng = -1;
            break;
        }
        gt_t[ng] = t;
        memcpy(gt[ng++], v, sizeof v);
    }
    free(text);
    int rc = -1;
    if (nr > 0 && nd > 0 && ng > 0 && gt && gt_t) {
        s->tum_rgb = malloc(256 * (size_t)nd);
        s->tum_depth = malloc(256 * (size_t)nd);
        s->tum_time = malloc(sizeof(double) * nd);
        s->tum_pose = malloc(sizeof(float[16]) * nd);
        for (int i = 0; s->tum_rgb && s->tum_depth && s->tum_time && s->tum_pose && i < nd; ++i) {
            int br = 0, bg = 0;
            for (int k = 1; k < nr; ++k) if (fabs(rt[k] - dt[i]) < fabs(rt[br] - dt[i])) br = k;
            for (int k = 1; k < ng; ++k) if (fabs(gt_t[k] - dt[i]) < fabs(gt_t[bg] - dt[i])) bg = k;
            if (fabs(rt[br] - dt[i]) > 0.02 || fabs(gt_t[bg] - dt[i]) > 0.02) continue;
            const float* v = gt[bg];
            float qx = v[3], qy = v[4], qz = v[5], qw = v[6];
            float qn = sqrtf(qx * qx + qy * qy + qz * qz + qw * qw);
            qx /= qn, qy /= qn, qz /= qn, qw /= qn;
            float m[16] = {1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + qz * qw), 2 * (qx * qz - qy * qw), 0,
                           2 * (qx * qy - qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz + qx * qw), 0,
                           2 * (qx * qz + qy * qw), 2 * (qy * qz - qx * qw), 1 - 2 * (qx * qx + qy * qy), 0,
                           v[0], v[1], v[2], 1};
            int k = s->count++;
            memcpy(s->tum_pose[k], m, sizeof m);
            memcpy(s->tum_rgb[k], rf[br], 256);
            memcpy(s->tum_depth[k], df[i], 256);
            s->tum_time[k] = dt[i];
        }
        rc = s->count > 0 ? 0 : -1;
    }
    free(rt), free(dt), free(rf), free(df), free(gt_t), free(gt);
    if (rc) return rc;
    s->depth_width = 320, s->depth_height = 240;
    s->load = tum_load;
    return read_intrinsics(s, 525, 525, 319.5f, 239.5f);
}

static void source_close(source* s)
{
    cJSON_Delete(s->json);
    free(s->ids), free(s->tum_rgb), free(s->tum_depth), free(s->tum_time), free(s->tum_pose);
    free(s->points), free(s->nv21);
}

/* ------------------------------------------------------------- the loop */

static cJSON* stats_json(const dynem_frame_stats* st)
{
    cJSON* o = cJSON_CreateObject();
    cJSON_AddNumberToObject(o, "index", st->index);
    cJSON_AddBoolToObject(o, "accepted", st->accepted);
    cJSON_AddStringToObject(o, "outcome", dynem_frame_outcome_string(st->outcome));
    cJSON_AddNumberToObject(o, "timestamp", st->timestamp);
    cJSON_AddNumberToObject(o, "points", st->points);
    cJSON_AddNumberToObject(o, "placed", st->placed);
    cJSON_AddNumberToObject(o, "reliable", st->reliable);
    cJSON_AddNumberToObject(o, "filled", st->filled);
    cJSON_AddNumberToObject(o, "pairs", st->pairs);
    cJSON_AddNumberToObject(o, "mse", st->mse);
    cJSON_AddNumberToObject(o, "em_pixels_changed", st->em_pixels_changed);
    return o;
}

static int write_outputs(dynem_context* ctx, dynem_acquirer* acq, const char* out, cJSON* frames)
{
    dynem_em_view v;
    dynem_acquirer_em(acq, &v);
    char p[4096];
    int rc = 0;
    snprintf(p, sizeof p, "%s/em.exr", out);
    if (dynem_em_write_exr(ctx, p, &v) != DYNEM_OK) fprintf(stderr, "dynem replay: %s\n", dynem_last_error()), rc = -1;
    snprintf(p, sizeof p, "%s/em.png", out);
    rc |= dynem_cli_write_em_png(p, v.colour, v.known, v.width, v.height);
    size_t n = (size_t)v.width * v.height;
    float dmax = 0;
    for (size_t i = 0; i < n; ++i) if (v.known[i] && v.depth[i] > dmax) dmax = v.depth[i];
    uint8_t* g = malloc(n);
    if (g) {
        for (size_t i = 0; i < n; ++i) g[i] = v.known[i] && dmax > 0 ? (uint8_t)(255 - 230 * v.depth[i] / dmax) : 0;
        snprintf(p, sizeof p, "%s/em-depth.png", out);
        rc |= dynem_png_write(p, g, v.width, v.height, 1);
        free(g);
    }
    cJSON* root = cJSON_CreateObject();
    cJSON_AddItemToObject(root, "frames", frames);
    char* text = cJSON_Print(root);
    snprintf(p, sizeof p, "%s/frames.json", out);
    FILE* f = fopen(p, "w");
    if (!f || fputs(text, f) < 0 || fclose(f)) fprintf(stderr, "dynem replay: cannot write %s\n", p), rc = -1;
    free(text);
    cJSON_Delete(root);
    return rc;
}

#define REPLAY_USAGE                                                                                    \
    "replay SEQ --out DIR [--frames N] [--origin X,Y,Z] [--bands N] [--depth-scale U] [--mse-threshold T] " \
    "[--splat points|triangles] [--mesh BAKED.glb "                                                         \
    "[--object-at X,Y,Z] [--band-tolerance T] [--gl egl|osmesa]]"

DYNEM_COMMAND(replay, REPLAY_USAGE,
              "run a synthetic / 7-Scenes / TUM sequence: acquisition, SH lighting, optional render")
{
    const char *seq = NULL, *out = NULL, *origin_text = NULL;
    long max_frames = -1, bands = 5;
    double depth_scale = 0, mse_threshold = 0;
    dynem_em_splat splat = DYNEM_EM_SPLAT_DEFAULT;
    replay_options ro = {0};
    float object_at[3];
    for (int i = 1; i < argc; ++i) {
        if (!strcmp(argv[i], "--out")) {
            if (!(out = dynem_cli_value(argc, argv, &i))) return 2;
        } else if (!strcmp(argv[i], "--frames")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v || dynem_cli_parse_int("--frames", v, 1, 10000000, &max_frames)) return 2;
        } else if (!strcmp(argv[i], "--origin")) {
            if (!(origin_text = dynem_cli_value(argc, argv, &i))) return 2;
        } else if (!strcmp(argv[i], "--depth-scale") || !strcmp(argv[i], "--mse-threshold")) {
            int is_scale = argv[i][2] == 'd';
            const char* v = dynem_cli_value(argc, argv, &i);
            double x;
            if (!v || dynem_cli_parse_double(argv[i - 1], v, &x)) return 2;
            if (!(x > 0)) {
                fprintf(stderr, "dynem replay: %s must be positive\n", argv[i - 1]);
                return 2;
            }
            *(is_scale ? &depth_scale : &mse_threshold) = x;
        } else if (!strcmp(argv[i], "--splat")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v) return 2;
            if (!strcmp(v, "points")) splat = DYNEM_EM_SPLAT_POINTS;
            else if (!strcmp(v, "triangles")) splat = DYNEM_EM_SPLAT_TRIANGLES;
            else {
                fprintf(stderr, "dynem replay: --splat expects points or triangles\n");
                return 2;
            }
        } else if (!strcmp(argv[i], "--bands")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v || dynem_cli_parse_int("--bands", v, 1, 16, &bands)) return 2;
        } else if (!strcmp(argv[i], "--object-at")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            char extra;
            if (!v || sscanf(v, "%f,%f,%f%c", &object_at[0], &object_at[1], &object_at[2], &extra) != 3 ||
                !isfinite(object_at[0]) || !isfinite(object_at[1]) || !isfinite(object_at[2])) {
                fprintf(stderr, "dynem replay: --object-at expects X,Y,Z (metres)\n");
                return 2;
            }
            ro.object_at = object_at;
        } else if (!strcmp(argv[i], "--mesh")) {
            if (!(ro.mesh = dynem_cli_value(argc, argv, &i))) return 2;
        } else if (!strcmp(argv[i], "--band-tolerance")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v || dynem_cli_parse_double("--band-tolerance", v, &ro.band_tolerance)) return 2;
            if (!(ro.band_tolerance > 0 && ro.band_tolerance < 1)) {
                fprintf(stderr, "dynem replay: --band-tolerance must be in (0, 1)\n");
                return 2;
            }
        } else if (!strcmp(argv[i], "--gl")) {
            if (!dynem_cli_value(argc, argv, &i)) return 2; /* handled by dynem_headless_select */
        } else if (argv[i][0] == '-' || seq) {
            fprintf(stderr, "dynem replay: unexpected argument '%s'\n", argv[i]);
            return 2;
        } else {
            seq = argv[i];
        }
    }
    if (!seq || !out) {
        fprintf(stderr, "usage: dynem " REPLAY_USAGE "\n");
        return 2;
    }
    if (dynem_headless_select(argc, argv)) return 2; /* --gl osmesa re-runs in dynem-osmesa */
    FILE* mesh_file = ro.mesh ? fopen(ro.mesh, "rb") : NULL;
    if (ro.mesh && !mesh_file) {
        fprintf(stderr, "dynem replay: --mesh %s: %s\n", ro.mesh, strerror(errno));
        return 1;
    }
    if (mesh_file) fclose(mesh_file);
    float origin[3];
    if (origin_text) {
        char extra;
        if (sscanf(origin_text, "%f,%f,%f%c", &origin[0], &origin[1], &origin[2], &extra) != 3 ||
            !isfinite(origin[0]) || !isfinite(origin[1]) || !isfinite(origin[2])) {
            fprintf(stderr, "dynem replay: --origin expects X,Y,Z (metres), got '%s'\n", origin_text);
            return 2;
        }
    }
    source s = {0};
    snprintf(s.dir, sizeof s.dir, "%s", seq);
    s.depth_scale = (float)depth_scale;
    int rc = exists(seq, "sequence.json") ? open_synth(&s)
             : exists(seq, "rgb.txt") && exists(seq, "depth.txt") ? open_tum(&s)
                                                                   : open_7scenes(&s);
    if (rc || s.count == 0) {
        fprintf(stderr, "dynem replay: %s: no synthetic, 7-Scenes or TUM sequence found\n", seq);
        source_close(&s);
        return 1;
    }
    if (mkdir(out, 0777) && errno != EEXIST) {
        fprintf(stderr, "dynem replay: cannot create %s: %s\n", out, strerror(errno));
        source_close(&s);
        return 1;
    }
    int count = max_frames > 0 && max_frames < s.count ? (int)max_frames : s.count;
    dynem_context* ctx = NULL;
    dynem_acquirer* acq = NULL;
    dynem_context_create(NULL, &ctx);
    ro.out_dir = out;
    ro.bands = (int)bands;
    replay_stages* stages = NULL;
    if (replay_stages_open(&ro, &stages)) {
        fprintf(stderr, "dynem replay: out of memory\n");
        source_close(&s);
        dynem_context_destroy(ctx);
        return 1;
    }
    cJSON* frames = cJSON_CreateArray();
    int accepted = 0;
    for (int i = 0; i < count && !rc; ++i) {
        dynem_depth_frame d;
        dynem_colour_frame c;
        if (s.load(&s, i, &d, &c)) {
            fprintf(stderr, "dynem replay: cannot load frame %d of %s\n", i, seq);
            rc = 1;
            break;
        }
        if (!acq) {
            dynem_acquirer_desc desc = {.struct_size = sizeof desc, .depth_width = s.depth_width,
                                        .depth_height = s.depth_height, .mse_threshold = (float)mse_threshold,
                                        .em_splat = splat};
            if (origin_text) memcpy(desc.origin, origin, sizeof origin);
            else if (s.has_origin) memcpy(desc.origin, s.origin, sizeof origin);
            else for (int k = 0; k < 3; ++k) desc.origin[k] = d.pose[8 + k] + d.pose[12 + k]; /* 1 m ahead */
            if (dynem_acquirer_create(ctx, &desc, &acq) != DYNEM_OK) {
                fprintf(stderr, "dynem replay: %s\n", dynem_last_error());
                rc = 1;
                break;
            }
            printf("dynem replay: %d frames, EM origin (%.3f, %.3f, %.3f)\n", count, desc.origin[0], desc.origin[1],
                   desc.origin[2]);
        }
        double t0 = dynem_bench_now_ms();
        if (dynem_acquirer_submit_colour(acq, &c) != DYNEM_OK || dynem_acquirer_submit_depth(acq, &d) != DYNEM_OK) {
            fprintf(stderr, "dynem replay: frame %d: %s\n", i, dynem_last_error());
            rc = 1;
            break;
        }
        dynem_frame_stats st = {.struct_size = sizeof st};
        dynem_acquirer_last_stats(acq, &st);
        accepted += st.accepted;
        cJSON_AddItemToArray(frames, stats_json(&st));
        double acquire_ms = dynem_bench_now_ms() - t0;
        rc = replay_stages_frame(stages, acq, &st, &c, acquire_ms) ? 1 : 0;
    }
    if (acq && !rc) rc = write_outputs(ctx, acq, out, frames) ? 1 : 0;
    else cJSON_Delete(frames);
    if (replay_stages_close(stages, acq && !rc)) rc = 1;
    if (!rc)
        printf("dynem replay: %d/%d frames accepted; wrote %s/em.exr, em.png, em-depth.png, frames.json, lighting.json, "
               "engine-lighting.json, timings.json%s\n",
               accepted, count, out, ro.mesh ? ", frame-NNNN.png, contact-sheet.png" : "");
    dynem_acquirer_destroy(acq);
    dynem_context_destroy(ctx);
    source_close(&s);
    return rc;
}
