/* cmd_replay.c — `dynem replay SEQ --out DIR [--frames N] [--origin X,Y,Z]`: runs a
 * recorded sequence through the public session ABI (dynem/session.h, synchronous: the
 * frames in order, deterministic; tools/replay_stages.c), like a device would.
 *
 * A sequence can be run in parts, as an app that restarts would (dynem_session_save /
 * _load, docs/SESSION.md "Saving and loading"): --first K starts at sequence position K
 * (0-based; --frames N then counts from there), --load-em F loads an acquirer state file
 * into the session before the first frame (its EM, origin and colour state replace
 * --origin's), --save-em F saves one after the last frame (atomically). Running 0..5
 * with --save-em and then 6..11 with --first 6 --load-em gives the EM of one run over
 * 0..11, bit for bit (tests/test_replay_persist.sh): without --up, --load-em takes the up
 * the file records (dynem_session_state_up), not a new estimate.
 *
 * Layouts (detected from the files in SEQ):
 *  - synthetic (`dynem synth`): sequence.json + depth-*.bin + colour-*.nv21;
 *  - Microsoft 7-Scenes: frame-N.color.png (RGB8), frame-N.depth.png (16-bit mm, 0 =
 *    invalid), frame-N.pose.txt (4×4 camera → world, row-major text), camera-
 *    intrinsics.txt (3×3 K); depth and colour registered;
 *  - TUM RGB-D: rgb.txt, depth.txt, groundtruth.txt (t tx ty tz qx qy qz qw), depth PNG
 *    16-bit with 5000 units per metre, intrinsics 525/525/319.5/239.5 unless SEQ has a
 *    camera-intrinsics.txt; each depth frame takes the nearest colour and pose (≤ 20 ms).
 * --depth-scale overrides the depth PNG units per metre (7-Scenes 1000, TUM 5000; 1 to 1e6);
 * --mse-threshold the colour-correction gate (noisier sensors need more; 1e-12 to 1e30).
 * --splat points writes pixels instead of the default triangles (dynem/acquire.h).
 * --up X,Y,Z gives the world's up direction in the poses' frame (dynem_session_desc.up:
 * EM and SH are built gravity-aligned); --up auto estimates it from the first 10 frames
 * (dynem_estimate_up, dynem/scene.h) and prints it with its method. Default: auto for the
 * real layouts (7-Scenes worlds have +Y roughly down, TUM's +Z up: a convention the files
 * do not state), +Y for the synthetic one (its own convention); docs/SCENE.md.
 * Real sequences become depth images as a device gives them (DYNEM_DEPTH_UINT16 at the
 * layout's units per metre, the 640×480 depth camera with its K; the session turns every
 * 2nd pixel into the points of a 320×240 RGB-D image, confidence 1: k = 2 in
 * dynem/acquire.h) and NV21 colour frames. Placement (tools/placement.h): with --mesh the
 * object stands on --object-at, on the surface under --place-at-pixel U,V (a first-frame
 * depth pixel), or on the first frame's dominant horizontal surface, upright along the up
 * axis, scaled by --object-scale / --object-size and turned by --object-rotation; the EM
 * origin is then the object's bounds centre. Without an object: the synthetic sequence's
 * own origin; for real sequences half the first frame's median central depth ahead of its
 * camera (inside the scanned volume; 1 m ahead when that frame has no central depth).
 * Writes DIR/em.exr (R G B A Z), em.png, em-depth.png and frames.json =
 * {"frames": [{"index", "accepted", "outcome", "points", "placed", "reliable", "filled",
 * "pairs", "mse", "em_pixels_changed"}], "skipped": [...]}, plus (tools/replay_stages.c) lighting.json =
 * {"bands": N, "up", "world_to_lighting", "frames": [{"index", "accepted", "mse", "correction",
 * "coeffs"}]} (SH of the EM, linear, reference colour space, in the gravity-aligned frame:
 * a world direction d is lit at world_to_lighting · d, row-major; em.exr is in that frame too), engine-lighting.json (Unity L2 +
 * dominant light per frame) and timings.json with the per-stage table; with --mesh
 * BAKED.glb also frame-NNNN.png (the object rendered over each camera frame) and
 * contact-sheet.png. One loop iteration per depth frame.
 *
 * What is checked, and what happens:
 *  - DIR is created (one level) and must be a writable directory before any frame runs.
 *  - sequence.json: nesting at most DYNEM_TOOL_JSON_MAX_DEPTH (64) levels, checked before
 *    parsing; depth.width/height integers in [3, 4096], colour.width/height integers in
 *    [2, 16384], intrinsics and origin finite floats, distortion at most 5 of them; a
 *    violation stops the run with a message naming the field. Per frame, the file names,
 *    poses (16 finite floats) and timestamps (finite) are checked when the frame loads.
 *  - A frame that cannot be loaded (a missing or unreadable depth / colour / pose file, a
 *    bad field, a depth PNG that is not 16-bit greyscale, sizes that do not match) or
 *    that the acquirer refuses is skipped with a warning naming the file and why; the run
 *    goes on and writes what was computed; frames.json then lists the skipped sequence
 *    positions (0-based) in "skipped". Exit 1 only when no frame could be used.
 *  - Depth PNGs are read as raw samples (tools/png_io.h): gAMA/sRGB/iCCP never change them.
 *  - Colour frames of another size than the depth frames: with the same aspect ratio the
 *    colour intrinsics are scaled to the colour size, pixel centres kept (cx' = (cx +
 *    ½)·s − ½, OpenCV convention), with a note; another aspect ratio skips the frame.
 *  - 7-Scenes frames are enumerated from all three kinds of file, so a frame missing one
 *    of them is reported, not dropped silently; the frame number must be decimal digits
 *    (no sign); two names for one number (frame-151.* beside frame-000151.*) keep the
 *    six-digit one, with a warning.
 *  - TUM: a timestamp or pose value that is not finite, or a zero quaternion, stops the
 *    run with file:line; association sorts the lists (O(n log n), tools/tum_assoc.h).
 *  - Every text or binary file the sequence names must be a regular file of at most
 *    REPLAY_MAX_FILE_BYTES (512 MiB); that bounds the memory one frame can demand. */
#include "bench.h"
#include "cli.h"
#include "frame_io.h"
#include "headless.h"
#include "json_depth.h"
#include "placement.h"
#include "png_io.h"
#include "replay_stages.h"
#include "tum_assoc.h"
#include "dynem/scene.h"
#include "dynem/session.h"

#include <cjson/cJSON.h>
#include <ctype.h>
#include <dirent.h>
#include <stdbool.h>
#include <errno.h>
#include <fcntl.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define REPLAY_MAX_FILE_BYTES (512L << 20)

int dynem_cli_write_em_png(const char* path, const float* colour, const uint8_t* known, int W, int H);

typedef struct scene_frame {
    int id;     /* the frame number */
    int digits; /* as many digits as the file names have (frame-000151: 6) */
} scene_frame;

/* One depth frame as a source gives it: points (synthetic) or a depth image (real). */
typedef struct replay_depth {
    bool is_image;
    dynem_depth_frame points;
    dynem_depth_image image;
} replay_depth;

typedef struct source source;
struct source {
    int count;
    int depth_width, depth_height;
    float origin[3];
    bool has_origin;
    /* fills the two frames (buffers owned by the source, valid until the next load);
     * -1 with the reason in why */
    int (*load)(source* s, int i, replay_depth* d, dynem_colour_frame* c);
    void (*close)(source* s);
    char dir[2048];
    char why[4096 + 512];        /* why the last load failed */
    cJSON* json;                 /* synthetic */
    scene_frame* scenes;         /* 7-Scenes frames, by number */
    char (*tum_rgb)[256], (*tum_depth)[256];
    double* tum_time;
    float (*tum_pose)[16];
    float K[4];                  /* fx fy cx cy of the real camera */
    float depth_scale;           /* depth PNG units per metre; 0 = the layout's own */
    bool colour_scale_noted;
    float* points;               /* synthetic */
    uint16_t* depth16;           /* real: the depth image */
    uint8_t* nv21;
    size_t nv21_cap;
};

/* The whole file, NUL-terminated; NULL with the reason in why (why may be NULL). */
static char* read_file(const char* path, size_t* size, char* why, size_t why_size)
{
    /* non-blocking open: a FIFO the sequence names is refused at fstat instead of blocking
     * the run (regular files read as usual) */
    int fd = open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    FILE* f = fd >= 0 ? fdopen(fd, "rb") : NULL;
    if (fd >= 0 && !f) close(fd);
    struct stat st;
    if (!f || fstat(fileno(f), &st)) {
        dynem_tool_fail(why, why_size, "cannot open %s: %s", path, strerror(errno));
        if (f) fclose(f);
        return NULL;
    }
    char* buf = NULL;
    if (!S_ISREG(st.st_mode)) dynem_tool_fail(why, why_size, "%s is not a regular file", path);
    else if (st.st_size > REPLAY_MAX_FILE_BYTES)
        dynem_tool_fail(why, why_size, "%s is larger than %ld MiB", path, REPLAY_MAX_FILE_BYTES >> 20);
    else if (!(buf = malloc((size_t)st.st_size + 1))) dynem_tool_fail(why, why_size, "%s: out of memory", path);
    else if (fread(buf, 1, (size_t)st.st_size, f) != (size_t)st.st_size) {
        dynem_tool_fail(why, why_size, "cannot read %s", path);
        free(buf), buf = NULL;
    }
    fclose(f);
    if (buf) buf[st.st_size] = 0;
    if (size && buf) *size = (size_t)st.st_size;
    return buf;
}

static char* read_text(const char* path, size_t* size) { return read_file(path, size, NULL, 0); }

static bool exists(const char* dir, const char* name)
{
    char p[4096];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    struct stat st;
    return stat(p, &st) == 0;
}

/* The next line of a text being cut in place ('\n' and a trailing '\r' removed), or NULL
 * at the end. */
static char* next_line(char** cursor)
{
    char* line = *cursor;
    if (!line) return NULL;
    char* nl = strchr(line, '\n');
    *cursor = nl ? nl + 1 : NULL;
    if (nl) *nl = 0;
    else if (!*line) return NULL;
    size_t n = strlen(line);
    if (n && line[n - 1] == '\r') line[n - 1] = 0;
    return line;
}

static bool all_finite(const float* v, int n)
{
    for (int i = 0; i < n; ++i)
        if (!isfinite(v[i])) return false;
    return true;
}

/* ------------------------------------------------------------- synthetic */

/* "depth.width", or "origin" for a member of the root (where = ""). */
static const char* field_name(char* buf, size_t n, const char* where, const char* key)
{
    snprintf(buf, n, "%s%s%s", where, *where ? "." : "", key);
    return buf;
}

/* Every number is range-checked in double before it is converted: a missing member, a
 * string or 1e10 must not reach an int or float conversion. */
static int json_number(const cJSON* o, const char* where, const char* key, double lo, double hi, bool integer,
                       double* out, char* why, size_t n)
{
    char expected[64];
    if (hi >= FLT_MAX) snprintf(expected, sizeof expected, "a finite number");
    else snprintf(expected, sizeof expected, "%s in [%g, %g]", integer ? "an integer" : "a number", lo, hi);
    char name[96];
    field_name(name, sizeof name, where, key);
    const cJSON* v = cJSON_GetObjectItem(o, key);
    if (!cJSON_IsNumber(v))
        return dynem_tool_fail(why, n, "sequence.json: %s is %s (expected %s)", name, v ? "not a number" : "missing",
                               expected);
    double x = v->valuedouble;
    if (!(x >= lo && x <= hi) || (integer && x != floor(x)))
        return dynem_tool_fail(why, n, "sequence.json: %s = %g is out of range (expected %s)", name, x, expected);
    *out = x;
    return 0;
}

static int json_int(const cJSON* o, const char* where, const char* key, int lo, int hi, int* out, char* why, size_t n)
{
    double x;
    if (json_number(o, where, key, lo, hi, true, &x, why, n)) return -1;
    *out = (int)x;
    return 0;
}

static int json_float(const cJSON* o, const char* where, const char* key, float* out, char* why, size_t n)
{
    double x;
    if (json_number(o, where, key, -FLT_MAX, FLT_MAX, false, &x, why, n)) return -1;
    *out = (float)x;
    return 0;
}

/* Member `key` of `o`: an array of count floats, count in [min_n, max_n]. */
static int json_floats(const cJSON* o, const char* where, const char* key, float* out, int min_n, int max_n,
                       int* count, char* why, size_t n)
{
    char name[96];
    field_name(name, sizeof name, where, key);
    const cJSON* a = cJSON_GetObjectItem(o, key);
    int size = cJSON_IsArray(a) ? cJSON_GetArraySize(a) : -1;
    if ((size < min_n || size > max_n) && max_n == min_n)
        return dynem_tool_fail(why, n, "sequence.json: %s must be an array of %d numbers", name, min_n);
    if (size < min_n || size > max_n)
        return dynem_tool_fail(why, n, "sequence.json: %s must be an array of %d to %d numbers", name, min_n, max_n);
    int i = 0;
    for (const cJSON* v = a->child; v; v = v->next, ++i) {
        if (!cJSON_IsNumber(v) || !(fabs(v->valuedouble) <= FLT_MAX))
            return dynem_tool_fail(why, n, "sequence.json: %s[%d] is not a finite number (or beyond float range)", name, i);
        out[i] = (float)v->valuedouble;
    }
    if (count) *count = size;
    return 0;
}

static int json_intrinsics(const cJSON* parent, const char* where, dynem_intrinsics* k, char* why, size_t n)
{
    memset(k, 0, sizeof *k);
    const cJSON* o = cJSON_GetObjectItem(parent, "intrinsics");
    char at[64];
    snprintf(at, sizeof at, "%s.intrinsics", where);
    if (!cJSON_IsObject(o)) return dynem_tool_fail(why, n, "sequence.json: %s is missing", at);
    return json_float(o, at, "fx", &k->fx, why, n) || json_float(o, at, "fy", &k->fy, why, n) ||
                   json_float(o, at, "cx", &k->cx, why, n) || json_float(o, at, "cy", &k->cy, why, n) ||
                   json_floats(o, at, "distortion", k->distortion, 0, 5, &k->distortion_count, why, n)
               ? -1
               : 0;
}

static int json_time(const cJSON* o, const char* where, const char* key, double* out, char* why, size_t n)
{
    return json_number(o, where, key, -DBL_MAX, DBL_MAX, false, out, why, n);
}

static int synth_load(source* s, int i, replay_depth* depth, dynem_colour_frame* c)
{
    *depth = (replay_depth){.is_image = false};
    dynem_depth_frame* d = &depth->points;
    const size_t n = sizeof s->why;
    const cJSON* e = cJSON_GetArrayItem(cJSON_GetObjectItem(s->json, "frames"), i);
    const cJSON* dj = cJSON_GetObjectItem(s->json, "depth");
    const cJSON* cj = cJSON_GetObjectItem(s->json, "colour");
    char where[32];
    snprintf(where, sizeof where, "frames[%d]", i);
    const char* dn = cJSON_GetStringValue(cJSON_GetObjectItem(e, "depth_file"));
    const char* cn = cJSON_GetStringValue(cJSON_GetObjectItem(e, "colour_file"));
    if (!dn || !cn) return dynem_tool_fail(s->why, n, "sequence.json: %s needs depth_file and colour_file", where);
    *d = (dynem_depth_frame){.struct_size = sizeof *d};
    *c = (dynem_colour_frame){.struct_size = sizeof *c, .format = DYNEM_PIXEL_NV21};
    if (json_int(cj, "colour", "width", 2, 16384, &c->camera.width, s->why, n) ||
        json_int(cj, "colour", "height", 2, 16384, &c->camera.height, s->why, n) ||
        json_floats(e, where, "depth_pose", d->camera.pose, 16, 16, NULL, s->why, n) ||
        json_floats(e, where, "colour_pose", c->camera.pose, 16, 16, NULL, s->why, n) ||
        json_intrinsics(dj, "depth", &d->camera.intrinsics, s->why, n) ||
        json_intrinsics(cj, "colour", &c->camera.intrinsics, s->why, n) ||
        json_time(e, where, "timestamp", &d->timestamp, s->why, n) ||
        json_time(e, where, "colour_timestamp", &c->timestamp, s->why, n))
        return -1;
    int cw = c->camera.width, ch = c->camera.height;
    char p[4096];
    size_t size = 0;
    snprintf(p, sizeof p, "%s/%s", s->dir, dn);
    free(s->points);
    if (!(s->points = (float*)read_file(p, &size, s->why, n))) return -1;
    if (size % 16) return dynem_tool_fail(s->why, n, "%s: %zu bytes is not a whole number of points (16 bytes each)", p, size);
    d->points = s->points;
    d->point_count = (uint32_t)(size / 16);
    snprintf(p, sizeof p, "%s/%s", s->dir, cn);
    free(s->nv21);
    if (!(s->nv21 = (uint8_t*)read_file(p, &size, s->why, n))) return -1;
    if (size != (size_t)cw * ch * 3 / 2)
        return dynem_tool_fail(s->why, n, "%s: %zu bytes, a %dx%d NV21 frame has %zu", p, size, cw, ch,
                               (size_t)cw * ch * 3 / 2);
    c->planes[0] = s->nv21, c->planes[1] = s->nv21 + (size_t)cw * ch;
    c->strides[0] = c->strides[1] = cw;
    return 0;
}

/* The fields every frame shares, checked once so that a bad one stops the run at once. */
static int check_synth_header(source* s, char* why, size_t n)
{
    const cJSON* dj = cJSON_GetObjectItem(s->json, "depth");
    const cJSON* cj = cJSON_GetObjectItem(s->json, "colour");
    dynem_intrinsics k;
    int cw, ch;
    if (!cJSON_IsArray(cJSON_GetObjectItem(s->json, "frames")))
        return dynem_tool_fail(why, n, "sequence.json: frames must be an array");
    if (!cJSON_IsObject(dj) || !cJSON_IsObject(cj))
        return dynem_tool_fail(why, n, "sequence.json: the depth and colour objects are required");
    return json_floats(s->json, "", "origin", s->origin, 3, 3, NULL, why, n) ||
                   json_int(dj, "depth", "width", 3, 4096, &s->depth_width, why, n) ||
                   json_int(dj, "depth", "height", 3, 4096, &s->depth_height, why, n) ||
                   json_int(cj, "colour", "width", 2, 16384, &cw, why, n) ||
                   json_int(cj, "colour", "height", 2, 16384, &ch, why, n) ||
                   json_intrinsics(dj, "depth", &k, why, n) || json_intrinsics(cj, "colour", &k, why, n)
               ? -1
               : 0;
}

static int open_synth(source* s)
{
    char p[4096], why[4096 + 256];
    snprintf(p, sizeof p, "%s/sequence.json", s->dir);
    size_t size = 0;
    char* text = read_file(p, &size, why, sizeof why);
    if (text && dynem_tool_json_depth_exceeds(text, size, DYNEM_TOOL_JSON_MAX_DEPTH))
        dynem_tool_fail(why, sizeof why, "%s nests arrays/objects deeper than %d levels", p, DYNEM_TOOL_JSON_MAX_DEPTH);
    else if (text && !(s->json = cJSON_Parse(text)))
        dynem_tool_fail(why, sizeof why, "%s is not valid JSON (near byte %td)", p, cJSON_GetErrorPtr() - text);
    free(text);
    if (!s->json || check_synth_header(s, why, sizeof why)) {
        fprintf(stderr, "dynem replay: %s: %s\n", s->dir, why);
        return -2;
    }
    s->count = cJSON_GetArraySize(cJSON_GetObjectItem(s->json, "frames"));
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

/* The camera's K is that of the depth image (dw × dh). A colour image of the same aspect
 * gets K scaled to its size with pixel centres kept in place (integer = centre, as the
 * acquirer samples); another aspect cannot be the same camera view and is refused. */
static int colour_intrinsics(source* s, int dw, int dh, int cw, int ch, const char* colour_png, dynem_intrinsics* k)
{
    if ((long)cw * dh != (long)ch * dw)
        return dynem_tool_fail(s->why, sizeof s->why,
                               "%s is %dx%d, the depth frame %dx%d: another aspect ratio, so the camera intrinsics "
                               "do not apply to it", colour_png, cw, ch, dw, dh);
    if (cw == dw) {
        *k = (dynem_intrinsics){.fx = s->K[0], .fy = s->K[1], .cx = s->K[2], .cy = s->K[3]};
        return 0;
    }
    double scale = (double)cw / dw;
    *k = (dynem_intrinsics){.fx = (float)(s->K[0] * scale), .fy = (float)(s->K[1] * scale),
                            .cx = (float)((s->K[2] + 0.5) * scale - 0.5), .cy = (float)((s->K[3] + 0.5) * scale - 0.5)};
    if (!s->colour_scale_noted) {
        s->colour_scale_noted = true;
        fprintf(stderr, "dynem replay: note: colour frames are %dx%d, depth frames %dx%d: colour intrinsics scaled by %g "
                "(fx %.2f fy %.2f cx %.2f cy %.2f)\n", cw, ch, dw, dh, scale, k->fx, k->fy, k->cx, k->cy);
    }
    return 0;
}

/* The two PNGs of one frame, checked against the RGB-D size and each other; on failure
 * the caller frees what was read. */
static int read_frame_pngs(source* s, const char* depth_png, const char* colour_png, uint16_t** z16, int* dw, int* dh,
                           uint8_t** rgb, int* cw, int* ch, dynem_intrinsics* colour_k)
{
    const size_t n = sizeof s->why;
    *dw = 2 * s->depth_width, *dh = 2 * s->depth_height; /* checked before decoding */
    if (dynem_png_read_depth16(depth_png, z16, dw, dh, s->why, n)) return -1;
    if (dynem_png_read_rgb8(colour_png, rgb, cw, ch, s->why, n)) return -1;
    if ((*cw | *ch) & 1)
        return dynem_tool_fail(s->why, n, "%s has odd dimensions %dx%d (NV21 needs even)", colour_png, *cw, *ch);
    return colour_intrinsics(s, *dw, *dh, *cw, *ch, colour_png, colour_k);
}

/* The source's NV21 buffer, grown to hold a frame. */
static int reserve_nv21(source* s, size_t nv21_bytes, const char* colour_png)
{
    uint8_t* nv = nv21_bytes > s->nv21_cap ? realloc(s->nv21, nv21_bytes) : s->nv21;
    if (nv) s->nv21 = nv, s->nv21_cap = nv21_bytes > s->nv21_cap ? nv21_bytes : s->nv21_cap;
    return nv ? 0 : dynem_tool_fail(s->why, sizeof s->why, "out of memory for %s", colour_png);
}

/* Depth PNG (16-bit, `scale` units per metre) + RGB PNG + pose → a depth image of the
 * full-resolution camera (the session subsamples it to the RGB-D size) and an NV21 frame. */
static int load_real(source* s, const char* depth_png, const char* colour_png, const float pose[16], double t,
                     float scale, replay_depth* depth, dynem_colour_frame* c)
{
    uint16_t* z16 = NULL;
    uint8_t* col = NULL;
    int dw = 0, dh = 0, cw = 0, ch = 0;
    dynem_intrinsics ck;
    if (read_frame_pngs(s, depth_png, colour_png, &z16, &dw, &dh, &col, &cw, &ch, &ck) ||
        reserve_nv21(s, (size_t)cw * ch * 3 / 2, colour_png)) {
        free(z16), free(col);
        return -1;
    }
    uint8_t* nv = s->nv21;
    rgb_to_nv21(col, cw, ch, nv);
    free(col);
    free(s->depth16);
    s->depth16 = z16;
    *depth = (replay_depth){.is_image = true};
    dynem_depth_image* d = &depth->image;
    *d = (dynem_depth_image){.struct_size = sizeof *d, .format = DYNEM_DEPTH_UINT16, .units_per_metre = scale,
                             .depth = z16, .timestamp = t};
    d->camera = (dynem_camera){.width = dw, .height = dh,
                               .intrinsics = {.fx = s->K[0], .fy = s->K[1], .cx = s->K[2], .cy = s->K[3]}};
    memcpy(d->camera.pose, pose, 64);
    *c = (dynem_colour_frame){.struct_size = sizeof *c, .format = DYNEM_PIXEL_NV21,
                              .camera = {.width = cw, .height = ch, .intrinsics = ck},
                              .planes = {nv, nv + (size_t)cw * ch}, .strides = {cw, cw}, .timestamp = t};
    memcpy(c->camera.pose, pose, 64);
    return 0;
}

static int read_intrinsics(source* s, float fx, float fy, float cx, float cy)
{
    s->K[0] = fx, s->K[1] = fy, s->K[2] = cx, s->K[3] = cy;
    char p[4096];
    snprintf(p, sizeof p, "%s/camera-intrinsics.txt", s->dir);
    if (!exists(s->dir, "camera-intrinsics.txt")) return 0;
    char why[4096 + 256];
    char* text = read_file(p, NULL, why, sizeof why);
    if (!text) {
        fprintf(stderr, "dynem replay: %s\n", why);
        return -2;
    }
    float k[9];
    int got = sscanf(text, "%f %f %f %f %f %f %f %f %f", &k[0], &k[1], &k[2], &k[3], &k[4], &k[5], &k[6], &k[7], &k[8]);
    free(text);
    if (got != 9 || !all_finite(k, 9) || !(k[0] > 0) || !(k[4] > 0)) {
        fprintf(stderr, "dynem replay: %s: expected a 3x3 matrix of finite numbers with fx, fy > 0\n", p);
        return -2;
    }
    s->K[0] = k[0], s->K[1] = k[4], s->K[2] = k[2], s->K[3] = k[5];
    return 0;
}

/* A 4×4 row-major camera → world matrix in text → column-major pose. */
static int read_pose_txt(const char* path, float pose[16], char* why, size_t why_size)
{
    char* text = read_file(path, NULL, why, why_size);
    if (!text) return -1;
    float m[16];
    int got = sscanf(text, "%f %f %f %f %f %f %f %f %f %f %f %f %f %f %f %f", &m[0], &m[1], &m[2], &m[3], &m[4],
                     &m[5], &m[6], &m[7], &m[8], &m[9], &m[10], &m[11], &m[12], &m[13], &m[14], &m[15]);
    free(text);
    if (got != 16 || !all_finite(m, 16))
        return dynem_tool_fail(why, why_size, "%s: expected 16 finite numbers (a 4x4 matrix)", path);
    for (int r = 0; r < 4; ++r)
        for (int col = 0; col < 4; ++col) pose[col * 4 + r] = m[r * 4 + col];
    return 0;
}

static int scenes_load(source* s, int i, replay_depth* d, dynem_colour_frame* c)
{
    const scene_frame* f = &s->scenes[i];
    char dp[4096], cp[4096], pp[4096];
    snprintf(dp, sizeof dp, "%s/frame-%0*d.depth.png", s->dir, f->digits, f->id);
    snprintf(cp, sizeof cp, "%s/frame-%0*d.color.png", s->dir, f->digits, f->id);
    snprintf(pp, sizeof pp, "%s/frame-%0*d.pose.txt", s->dir, f->digits, f->id);
    float pose[16];
    if (read_pose_txt(pp, pose, s->why, sizeof s->why)) return -1;
    return load_real(s, dp, cp, pose, f->id / 30.0, s->depth_scale ? s->depth_scale : 1000.f, d, c);
}

static int by_number_then_digits(const void* a, const void* b)
{
    const scene_frame *x = a, *y = b;
    if (x->id != y->id) return x->id < y->id ? -1 : 1;
    return (x->digits > y->digits) - (x->digits < y->digits);
}

/* 1 for a 7-Scenes frame file ("frame-<digits>.color.png|depth.png|pose.txt"), 0 for any
 * other name, -1 (with a warning) for a frame file whose number is not 1-9 digits. */
static int parse_scene_name(const char* dir, const char* name, scene_frame* f)
{
    static const char* const kinds[] = {".color.png", ".depth.png", ".pose.txt"};
    size_t len = strlen(name), number_len = 0;
    bool frame_file = false;
    if (strncmp(name, "frame-", 6)) return 0;
    for (int k = 0; k < 3 && !frame_file; ++k) {
        size_t kl = strlen(kinds[k]);
        if ((frame_file = len >= 6 + kl && !strcmp(name + len - kl, kinds[k]))) number_len = len - 6 - kl;
    }
    if (!frame_file) return 0;
    const char* digits = name + 6;
    size_t ok = 0;
    while (ok < number_len && isdigit((unsigned char)digits[ok])) ++ok;
    if (!number_len || ok != number_len || number_len > 9) {
        fprintf(stderr, "dynem replay: warning: %s/%s ignored: the frame number must be 1 to 9 decimal digits (no sign)\n",
                dir, name);
        return -1;
    }
    *f = (scene_frame){.id = atoi(digits), .digits = (int)number_len};
    return 1;
}

/* Sorted by number; one entry per number. Two spellings of one number (frame-151 beside
 * frame-000151) would replay one frame twice: the six-digit one (7-Scenes' own) wins. */
static int dedupe_scenes(source* s)
{
    qsort(s->scenes, (size_t)s->count, sizeof *s->scenes, by_number_then_digits);
    int unique = 0; /* first: one entry per spelling (each frame has three files) */
    for (int i = 0; i < s->count; ++i)
        if (!unique || by_number_then_digits(&s->scenes[unique - 1], &s->scenes[i])) s->scenes[unique++] = s->scenes[i];
    int out = 0;
    for (int i = 0; i < unique;) {
        int end = i, kept = i;
        while (end < unique && s->scenes[end].id == s->scenes[i].id) kept = s->scenes[end].digits == 6 ? end : kept, ++end;
        for (int k = i; k < end; ++k)
            if (k != kept)
                fprintf(stderr, "dynem replay: warning: %s/frame-%0*d.* ignored: frame %d is also frame-%0*d.*\n",
                        s->dir, s->scenes[k].digits, s->scenes[k].id, s->scenes[k].id, s->scenes[kept].digits,
                        s->scenes[kept].id);
        s->scenes[out++] = s->scenes[kept];
        i = end;
    }
    s->count = out;
    return out;
}

static int open_7scenes(source* s)
{
    DIR* dir = opendir(s->dir);
    if (!dir) return -1;
    int cap = 0;
    struct dirent* e;
    while ((e = readdir(dir))) {
        scene_frame f;
        if (parse_scene_name(s->dir, e->d_name, &f) != 1) continue;
        if (s->count == cap) {
            cap = cap ? 2 * cap : 64;
            scene_frame* grown = realloc(s->scenes, sizeof *grown * (size_t)cap);
            if (!grown) {
                closedir(dir);
                fprintf(stderr, "dynem replay: %s: out of memory listing frames\n", s->dir);
                return -2;
            }
            s->scenes = grown;
        }
        s->scenes[s->count++] = f;
    }
    closedir(dir);
    if (!s->count || !dedupe_scenes(s)) return -1;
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

/* TUM: "timestamp filename" lines; '#' comments. The count; -1 when the file cannot be
 * read; -2 (with a message) on a timestamp that is not finite (it cannot be associated). */
static int tum_list(const char* dir, const char* name, double** times, char (**files)[256])
{
    char p[4096];
    snprintf(p, sizeof p, "%s/%s", dir, name);
    char* text = read_text(p, NULL);
    if (!text) return -1;
    int n = 0, cap = 0, line_no = 0;
    char* cursor = text;
    for (char* line; (line = next_line(&cursor));) {
        double t;
        char f[256];
        ++line_no;
        if (line[0] == '#' || sscanf(line, "%lf %255s", &t, f) != 2) continue;
        if (!isfinite(t)) {
            fprintf(stderr, "dynem replay: %s:%d: timestamp is not finite\n", p, line_no);
            n = -2;
            break;
        }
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

/* "t tx ty tz qx qy qz qw" → a column-major camera → world pose. */
static int tum_pose(const char* path, int line_no, const float v[7], float m[16])
{
    if (!all_finite(v, 7)) {
        fprintf(stderr, "dynem replay: %s:%d: pose (tx ty tz qx qy qz qw) is not finite\n", path, line_no);
        return -1;
    }
    double qn = sqrt((double)v[3] * v[3] + (double)v[4] * v[4] + (double)v[5] * v[5] + (double)v[6] * v[6]);
    if (!(qn > 0)) {
        fprintf(stderr, "dynem replay: %s:%d: the quaternion (qx qy qz qw) is zero, not a rotation\n", path, line_no);
        return -1;
    }
    float qx = v[3], qy = v[4], qz = v[5], qw = v[6];
    float qf = sqrtf(qx * qx + qy * qy + qz * qz + qw * qw);
    if (qf > 0 && isfinite(qf)) qx /= qf, qy /= qf, qz /= qf, qw /= qf; /* float, as replay always did */
    else qx = (float)(v[3] / qn), qy = (float)(v[4] / qn), qz = (float)(v[5] / qn), qw = (float)(v[6] / qn);
    float r[16] = {1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + qz * qw), 2 * (qx * qz - qy * qw), 0,
                   2 * (qx * qy - qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz + qx * qw), 0,
                   2 * (qx * qz + qy * qw), 2 * (qy * qz - qx * qw), 1 - 2 * (qx * qx + qy * qy), 0,
                   v[0], v[1], v[2], 1};
    memcpy(m, r, sizeof r);
    return 0;
}

static int tum_load(source* s, int i, replay_depth* d, dynem_colour_frame* c)
{
    char dp[4096], cp[4096];
    snprintf(dp, sizeof dp, "%s/%s", s->dir, s->tum_depth[i]);
    snprintf(cp, sizeof cp, "%s/%s", s->dir, s->tum_rgb[i]);
    return load_real(s, dp, cp, s->tum_pose[i], s->tum_time[i], s->depth_scale ? s->depth_scale : 5000.f, d, c);
}

/* groundtruth.txt: times and poses; the count, or -2 (with a message). */
static int tum_groundtruth(const char* dir, double** times, float (**poses)[16])
{
    char p[4096];
    snprintf(p, sizeof p, "%s/groundtruth.txt", dir);
    char* text = read_text(p, NULL);
    int n = 0, cap = 0, line_no = 0;
    char* cursor = text;
    for (char* line; n >= 0 && (line = next_line(&cursor));) {
        double t;
        float v[7];
        ++line_no;
        if (line[0] == '#' || sscanf(line, "%lf %f %f %f %f %f %f %f", &t, &v[0], &v[1], &v[2], &v[3], &v[4], &v[5], &v[6]) != 8)
            continue;
        if (!isfinite(t)) {
            fprintf(stderr, "dynem replay: %s:%d: timestamp is not finite\n", p, line_no);
            n = -2;
        } else if (grow2((void**)times, sizeof(double), (void**)poses, sizeof(float[16]), n, &cap)) {
            fprintf(stderr, "dynem replay: %s: out of memory\n", p);
            n = -2;
        } else if (tum_pose(p, line_no, v, (*poses)[n])) {
            n = -2;
        } else {
            (*times)[n++] = t;
        }
    }
    free(text);
    return n;
}

/* Each depth frame with a colour frame and a pose within 20 ms of it. */
static int tum_associate(source* s, const double* rt, char (*rf)[256], int nr, const double* dt, char (*df)[256],
                         int nd, const double* gt_t, float (*gt)[16], int ng)
{
    int* colour_of = malloc(sizeof(int) * (size_t)nd);
    int* pose_of = malloc(sizeof(int) * (size_t)nd);
    s->tum_rgb = malloc(256 * (size_t)nd);
    s->tum_depth = malloc(256 * (size_t)nd);
    s->tum_time = malloc(sizeof(double) * nd);
    s->tum_pose = malloc(sizeof(float[16]) * nd);
    int rc = colour_of && pose_of && s->tum_rgb && s->tum_depth && s->tum_time && s->tum_pose &&
                     !dynem_nearest_times(rt, nr, dt, nd, colour_of) && !dynem_nearest_times(gt_t, ng, dt, nd, pose_of)
                 ? 0
                 : -1;
    for (int i = 0; !rc && i < nd; ++i) {
        int br = colour_of[i], bg = pose_of[i];
        if (fabs(rt[br] - dt[i]) > 0.02 || fabs(gt_t[bg] - dt[i]) > 0.02) continue;
        int k = s->count++;
        memcpy(s->tum_pose[k], gt[bg], sizeof gt[bg]);
        memcpy(s->tum_rgb[k], rf[br], 256);
        memcpy(s->tum_depth[k], df[i], 256);
        s->tum_time[k] = dt[i];
    }
    free(colour_of), free(pose_of);
    return rc;
}

static int open_tum(source* s)
{
    double *rt = NULL, *dt = NULL, *gt_t = NULL;
    char(*rf)[256] = NULL, (*df)[256] = NULL;
    float(*gt)[16] = NULL;
    int nr = tum_list(s->dir, "rgb.txt", &rt, &rf), nd = nr > 0 ? tum_list(s->dir, "depth.txt", &dt, &df) : -1;
    int ng = nd > 0 ? tum_groundtruth(s->dir, &gt_t, &gt) : -1;
    int rc = nr == -2 || nd == -2 || ng == -2 ? -2 : -1;
    if (nr > 0 && nd > 0 && ng > 0) rc = tum_associate(s, rt, rf, nr, dt, df, nd, gt_t, gt, ng) || !s->count ? -1 : 0;
    free(rt), free(dt), free(rf), free(df), free(gt_t), free(gt);
    if (rc) return rc;
    s->depth_width = 320, s->depth_height = 240;
    s->load = tum_load;
    return read_intrinsics(s, 525, 525, 319.5f, 239.5f);
}

static void source_close(source* s)
{
    cJSON_Delete(s->json);
    free(s->scenes), free(s->tum_rgb), free(s->tum_depth), free(s->tum_time), free(s->tum_pose);
    free(s->points), free(s->depth16), free(s->nv21);
}

/* The layout SEQ (s->dir) holds, detected from its files, opened. 0, -1 (none found) or
 * -2 (a bad file; a message was printed). */
static int source_open(source* s)
{
    return exists(s->dir, "sequence.json")                               ? open_synth(s)
           : exists(s->dir, "rgb.txt") && exists(s->dir, "depth.txt") ? open_tum(s)
                                                                        : open_7scenes(s);
}

/* tests/fuzz/fuzz_sequence.c includes this file with DYNEM_REPLAY_SOURCES_ONLY defined to
 * reach the static readers above (source_open, s.load, source_close) without the command. */
#ifndef DYNEM_REPLAY_SOURCES_ONLY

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

static int write_outputs(dynem_context* ctx, const dynem_acquirer* acq, const char* out, cJSON* frames,
                         cJSON* skipped)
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
    if (cJSON_GetArraySize(skipped)) cJSON_AddItemToObject(root, "skipped", skipped); /* absent when none */
    else cJSON_Delete(skipped);
    char* text = cJSON_Print(root);
    snprintf(p, sizeof p, "%s/frames.json", out);
    FILE* f = fopen(p, "w");
    if (!f || fputs(text, f) < 0 || fclose(f)) fprintf(stderr, "dynem replay: cannot write %s\n", p), rc = -1;
    free(text);
    cJSON_Delete(root);
    return rc;
}

/* --out: created if absent (one level); it must be a directory we can write into, checked
 * before any frame is processed. */
static int prepare_out_dir(const char* out)
{
    struct stat st;
    if (mkdir(out, 0777) && errno != EEXIST) {
        fprintf(stderr, "dynem replay: --out %s: cannot create it: %s\n", out, strerror(errno));
        return -1;
    }
    if (stat(out, &st) || !S_ISDIR(st.st_mode)) {
        fprintf(stderr, "dynem replay: --out %s exists and is not a directory\n", out);
        return -1;
    }
    if (access(out, W_OK | X_OK)) {
        fprintf(stderr, "dynem replay: --out %s: cannot write into it: %s\n", out, strerror(errno));
        return -1;
    }
    return 0;
}

/* --up auto: the estimate from the first frames (docs/SCENE.md: how many, and why) */
#define UP_AUTO_FRAMES 10
/* --up's default for real layouts (7-Scenes, TUM): 1 = auto, 0 = +Y */
#define REPLAY_UP_AUTO_DEFAULT 1

/* One loaded depth frame copied out of the source's buffers (they are reused per load). */
static int keep_depth(const replay_depth* d, dynem_depth_image* im, dynem_depth_frame* pf, void** owned)
{
    size_t bytes = d->is_image ? (size_t)d->image.depth_stride * d->image.camera.height
                               : (size_t)d->points.point_count * 4 * sizeof(float);
    if (d->is_image && !d->image.depth_stride) /* tight rows */
        bytes = (size_t)d->image.camera.width * d->image.camera.height * (d->image.format == DYNEM_DEPTH_FLOAT32 ? 4 : 2);
    if (!(*owned = malloc(bytes ? bytes : 1))) return -1;
    memcpy(*owned, d->is_image ? d->image.depth : (const void*)d->points.points, bytes);
    if (d->is_image) *im = d->image, im->depth = *owned, im->confidence = NULL, im->confidence_format = 0;
    else *pf = d->points, pf->points = *owned;
    return 0;
}

/* --up auto: dynem_estimate_up(_points) over the first UP_AUTO_FRAMES loadable frames from
 * `first`; prints the estimate and its method. 0 (up unchanged when no frame loads: the
 * run then reports each), or -1 with a message. */
static int estimate_sequence_up(source* s, int first, int count, float up[3])
{
    int n = 0, images = 0, want = count < UP_AUTO_FRAMES ? count : UP_AUTO_FRAMES;
    dynem_depth_image im[UP_AUTO_FRAMES];
    dynem_depth_frame pf[UP_AUTO_FRAMES];
    void* owned[UP_AUTO_FRAMES];
    for (int i = first; i < first + count && n < want; ++i) {
        replay_depth d;
        dynem_colour_frame c;
        if (s->load(s, i, &d, &c)) continue; /* reported when the run reaches it */
        if (keep_depth(&d, &im[n], &pf[n], &owned[n])) break;
        if (!d.is_image && !pf[n].camera.width) /* 0 × 0: the acquirer's size, which the estimate needs */
            pf[n].camera.width = s->depth_width, pf[n].camera.height = s->depth_height;
        images += d.is_image;
        n++;
    }
    int rc = -1;
    dynem_up_estimate e = {.struct_size = sizeof e};
    if (!n) rc = 0; /* +Y: no frame loads, and the run says why */
    else if (images != 0 && images != n) fprintf(stderr, "dynem replay: --up auto: mixed depth frames\n");
    else if ((images ? dynem_estimate_up(NULL, im, n, NULL, &e) : dynem_estimate_up_points(NULL, pf, n, NULL, &e)) !=
             DYNEM_OK)
        fprintf(stderr, "dynem replay: --up auto: %s\n", dynem_last_error());
    else {
        static const char* names[] = {"default", "camera", "floor", "combined"};
        double c = e.up[0] * e.camera_up[0] + e.up[1] * e.camera_up[1] + e.up[2] * e.camera_up[2];
        printf("dynem replay: up (%.4f, %.4f, %.4f) estimated from %d frames by %s (support %.3f; the cameras' mean "
               "up is %.1f deg from it)\n",
               e.up[0], e.up[1], e.up[2], n, names[e.method], e.support, acos(c > 1 ? 1 : c) * 180 / M_PI);
        memcpy(up, e.up, sizeof e.up);
        rc = 0;
    }
    for (int i = 0; i < n; ++i) free(owned[i]);
    return rc;
}

/* --up X,Y,Z (finite, not all zero) or auto (*is_auto). 0, or -1 with a message. */
static int parse_up(const char* text, float up[3], bool* is_auto)
{
    char extra;
    *is_auto = !strcmp(text, "auto");
    if (*is_auto) return 0;
    if (sscanf(text, "%f,%f,%f%c", &up[0], &up[1], &up[2], &extra) == 3 && dynem_up_rotation(up, (float[9]){0}) == DYNEM_OK &&
        (up[0] != 0 || up[1] != 0 || up[2] != 0))
        return 0;
    fprintf(stderr, "dynem replay: --up expects X,Y,Z (finite, not all zero) or auto, got '%s'\n", text);
    return -1;
}

#define REPLAY_USAGE "replay SEQ --out DIR [options] (dynem replay --help lists them)"

DYNEM_COMMAND_OPTIONS(replay,
    {"--out", "DIR", NULL, "output directory (required; created)"},
    {"--first", "K", "0", "start at sequence position K (0-based)"},
    {"--frames", "N", "all", "replay at most N frames from --first"},
    {"--origin", "X,Y,Z", "the object's bounds centre, else the sequence's, else half the first frame's median central depth ahead", "EM origin, world metres"},
    {"--up", "X,Y,Z|auto", "auto (7-Scenes, TUM), 0,1,0 (synthetic), --load-em F's", "the world's up in the poses' frame; auto: estimated from the first 10 frames"},
    {"--load-em", "F", NULL, "start from a saved acquirer state (its EM, origin and colour state)"},
    {"--save-em", "F", NULL, "save the acquirer state after the last frame (atomically)"},
    {"--bands", "N", "5", "SH bands, 1..16"},
    {"--unseen", "zero|scale|hemisphere|latitude", "latitude", "how directions the scan never saw light the object (docs/SH.md)"},
    {"--depth-scale", "U", "1000 (7-Scenes), 5000 (TUM)", "depth PNG units per metre, 1..1e6"},
    {"--mse-threshold", "T", "0.01", "the absolute gate's bound: reject a frame whose residual MSE exceeds T; giving it selects --mse-gate absolute"},
    {"--mse-gate", "absolute|relative", "relative (absolute with --mse-threshold)", "the colour gate: residual MSE against --mse-threshold, or the scale-free residual and depth test (docs/ACQUISITION.md)"},
    {"--splat", "points|triangles", "triangles", "how depth pixels are written into the EM"},
    {"--mesh", "BAKED.glb", NULL, "render this baked asset into frame-NNNN.png and contact-sheet.png"},
    {"--object-at", "X,Y,Z", "the --place-at-pixel surface, else the first frame's dominant horizontal surface", "with --mesh: the asset's base centre, world metres"},
    {"--object-scale", "S", "1", "with --mesh: scale the asset by S"},
    {"--object-size", "M", "the asset's own size", "with --mesh: fit the asset's largest extent to M metres"},
    {"--object-rotation", "DEG", "0", "with --mesh: yaw about the up axis, degrees"},
    {"--place-at-pixel", "U,V", "on the dominant horizontal surface in front of the first camera", "with --mesh: stand the asset on the surface hit at this pixel (column,row) of the first depth frame; refused without depth or tilted > 15° from horizontal"},
    {"--band-tolerance", "T", "off", "with --mesh: shade with the fewest bands within this irradiance error, in (0, 1)"},
    {"--gl", "egl|osmesa", "egl", "headless GL backend for --mesh (osmesa runs dynem-osmesa)"})

DYNEM_COMMAND(replay, REPLAY_USAGE,
              "run a synthetic / 7-Scenes / TUM sequence: acquisition, SH lighting, optional render")
{
    const char *seq = NULL, *out = NULL, *origin_text = NULL, *load_em = NULL, *save_em = NULL, *up_text = NULL;
    long max_frames = -1, bands = 5, first = 0;
    double depth_scale = 0, mse_threshold = 0;
    dynem_em_splat splat = DYNEM_EM_SPLAT_DEFAULT;
    dynem_mse_gate mse_gate = DYNEM_MSE_GATE_DEFAULT; /* relative; absolute with --mse-threshold */
    replay_options ro = {0};
    float object_at[3], object_model[16];
    placement_cli placement = {0};
    int placement_arg;
    for (int i = 1; i < argc; ++i) {
        if (!strcmp(argv[i], "--out")) {
            if (!(out = dynem_cli_value(argc, argv, &i))) return 2;
        } else if (!strcmp(argv[i], "--frames")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v || dynem_cli_parse_int("--frames", v, 1, 10000000, &max_frames)) return 2;
        } else if (!strcmp(argv[i], "--first")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v || dynem_cli_parse_int("--first", v, 0, 10000000, &first)) return 2;
        } else if (!strcmp(argv[i], "--load-em")) {
            if (!(load_em = dynem_cli_value(argc, argv, &i))) return 2;
        } else if (!strcmp(argv[i], "--save-em")) {
            if (!(save_em = dynem_cli_value(argc, argv, &i))) return 2;
        } else if (!strcmp(argv[i], "--up")) {
            if (!(up_text = dynem_cli_value(argc, argv, &i))) return 2;
        } else if (!strcmp(argv[i], "--origin")) {
            if (!(origin_text = dynem_cli_value(argc, argv, &i))) return 2;
        } else if (!strcmp(argv[i], "--depth-scale") || !strcmp(argv[i], "--mse-threshold")) {
            /* both become floats: bounded ranges (1e6 units per metre = 1 µm) */
            bool is_scale = argv[i][2] == 'd';
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v || dynem_cli_parse_double_range(argv[i - 1], v, is_scale ? 1 : 1e-12, is_scale ? 1e6 : 1e30,
                                                   is_scale ? &depth_scale : &mse_threshold))
                return 2;
        } else if (!strcmp(argv[i], "--mse-gate")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v) return 2;
            if (!strcmp(v, "absolute")) mse_gate = DYNEM_MSE_GATE_ABSOLUTE;
            else if (!strcmp(v, "relative")) mse_gate = DYNEM_MSE_GATE_RELATIVE;
            else {
                fprintf(stderr, "dynem replay: --mse-gate expects absolute or relative\n");
                return 2;
            }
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
        } else if (!strcmp(argv[i], "--unseen")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v) return 2;
            if (dynem_sh_unseen_parse(v, &ro.unseen) != DYNEM_OK) {
                fprintf(stderr, "dynem replay: --unseen: %s\n", dynem_last_error());
                return 2;
            }
        } else if (!strcmp(argv[i], "--gl")) {
            if (!dynem_cli_value(argc, argv, &i)) return 2; /* handled by dynem_headless_select */
        } else if ((placement_arg = placement_cli_option("replay", argc, argv, &i, 1, &placement))) {
            if (placement_arg < 0) return 2; /* --object-scale/-size/-rotation, --place-at-pixel */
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
    placement_plan plan = {.cli = &placement, .object_at = ro.object_at, .has_object = ro.mesh != NULL};
    int placement_rc = placement_plan_prepare(&plan, ro.mesh); /* the asset's bounds */
    if (placement_rc) return placement_rc;
    ro.object_model = ro.mesh ? object_model : NULL; /* filled at the first frame */
    bool up_auto = false;
    if (up_text && parse_up(up_text, ro.up, &up_auto)) return 2;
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
    int rc = source_open(&s);
    if (rc || s.count == 0) {
        if (rc != -2) fprintf(stderr, "dynem replay: %s: no synthetic, 7-Scenes or TUM sequence found\n", seq);
        source_close(&s);
        return 1;
    }
    if (first >= s.count) {
        fprintf(stderr, "dynem replay: --first %ld: %s has %d frames (0 to %d)\n", first, seq, s.count, s.count - 1);
        source_close(&s);
        return 2;
    }
    if (prepare_out_dir(out)) {
        source_close(&s);
        return 1;
    }
    const int left = s.count - (int)first;
    const int count = max_frames > 0 && max_frames < left ? (int)max_frames : left;
    if (!up_text && load_em) { /* the loaded EM is aligned to the up it was saved with */
        if (dynem_session_state_up(load_em, ro.up) != DYNEM_OK) {
            fprintf(stderr, "dynem replay: --load-em: %s\n", dynem_last_error());
            source_close(&s);
            return 1;
        }
        printf("dynem replay: up (%.4f, %.4f, %.4f) from %s\n", ro.up[0], ro.up[1], ro.up[2], load_em);
    } else if (!up_text)
        up_auto = REPLAY_UP_AUTO_DEFAULT && !s.json; /* real layouts: docs/SCENE.md */
    if (up_auto && estimate_sequence_up(&s, (int)first, count, ro.up)) {
        source_close(&s);
        return 1;
    }
    dynem_context* ctx = NULL;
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
    cJSON *frames = cJSON_CreateArray(), *skipped = cJSON_CreateArray();
    int accepted = 0, started = 0;
    for (int i = (int)first; i < (int)first + count && !rc; ++i) {
        replay_depth d;
        dynem_colour_frame c;
        if (s.load(&s, i, &d, &c)) {
            fprintf(stderr, "dynem replay: warning: frame %d skipped: %s\n", i, s.why);
            cJSON_AddItemToArray(skipped, cJSON_CreateNumber(i));
            continue;
        }
        if (!started) {
            dynem_acquirer_desc desc = {.struct_size = sizeof desc, .depth_width = s.depth_width,
                                        .depth_height = s.depth_height, .mse_threshold = (float)mse_threshold,
                                        .em_splat = splat, .mse_gate = mse_gate};
            /* the object on the first frame's surfaces, the EM origin on it (tools/placement.h) */
            plan.origin = origin_text ? origin : NULL, plan.sequence_origin = s.has_origin ? s.origin : NULL;
            memcpy(plan.up, ro.up, sizeof plan.up);
            char why[320];
            if (placement_plan_run(&plan, d.is_image ? NULL : &d.points, s.depth_width, s.depth_height,
                                   d.is_image ? &d.image : NULL, object_model, desc.origin, why, sizeof why)) {
                fprintf(stderr, "dynem replay: %s\n", why);
                rc = 2;
                break;
            }
            if (replay_stages_start(stages, ctx, &desc) || (load_em && replay_stages_load_em(stages, load_em))) {
                rc = 1;
                break;
            }
            started = 1;
            /* the EM origin in the world: the snapshot's (a loaded EM is lit at once), else the
             * one given (the acquirer holds it turned into the aligned frame) */
            dynem_session_lighting l = {.struct_size = sizeof l};
            float world_origin[3];
            if (dynem_session_lighting_get(replay_stages_session(stages), &l) == DYNEM_OK)
                memcpy(world_origin, l.em_origin, sizeof world_origin);
            else
                memcpy(world_origin, desc.origin, sizeof world_origin);
            char from[32] = "";
            if (first) snprintf(from, sizeof from, ", from frame %ld", first);
            printf("dynem replay: %d frames, EM origin (%.3f, %.3f, %.3f)%s%s%s\n", count, world_origin[0],
                   world_origin[1], world_origin[2], from, load_em ? ", loaded from " : "", load_em ? load_em : "");
        }
        dynem_frame_stats st;
        int r = d.is_image ? replay_stages_frame_image(stages, &c, &d.image, &st)
                           : replay_stages_frame(stages, &c, &d.points, &st);
        if (r == 1) {
            fprintf(stderr, "dynem replay: warning: frame %d skipped: %s\n", i, dynem_last_error());
            cJSON_AddItemToArray(skipped, cJSON_CreateNumber(i));
            continue;
        }
        accepted += r == 0 && st.accepted;
        if (r == 0) cJSON_AddItemToArray(frames, stats_json(&st));
        rc = r ? 1 : 0;
    }
    int skipped_count = cJSON_GetArraySize(skipped);
    if (!rc && !cJSON_GetArraySize(frames)) {
        fprintf(stderr, "dynem replay: %s: none of the %d frames could be used\n", seq, count);
        rc = 1;
    }
    if (!rc) rc = write_outputs(ctx, replay_stages_acquirer(stages), out, frames, skipped) ? 1 : 0;
    else cJSON_Delete(frames), cJSON_Delete(skipped);
    if (!rc && save_em && replay_stages_save_em(stages, save_em)) rc = 1;
    if (replay_stages_close(stages, started && !rc)) rc = 1;
    char skipped_note[48] = "";
    if (skipped_count) snprintf(skipped_note, sizeof skipped_note, ", %d skipped (see the warnings)", skipped_count);
    if (!rc)
        printf("dynem replay: %d/%d frames accepted%s; wrote %s/em.exr, em.png, em-depth.png, frames.json, lighting.json, "
               "engine-lighting.json, timings.json%s%s%s\n",
               accepted, count, skipped_note, out, ro.mesh ? ", frame-NNNN.png, contact-sheet.png" : "",
               save_em ? ", " : "", save_em ? save_em : "");
    dynem_context_destroy(ctx);
    source_close(&s);
    return rc;
}
#endif /* DYNEM_REPLAY_SOURCES_ONLY */
