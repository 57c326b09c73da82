/* test_csharp_binding.c — the C# binding (examples/unity/Dynem.cs) as a real P/Invoke
 * client of the libdynem.so this test links: Dynem.cs + tests/csharp/BindingTest.cs are
 * compiled with Mono's `mcs -unsafe` and run under `mono` with LD_LIBRARY_PATH on the
 * build's lib/ directory.
 * - Layout: a table of sizeof / offsetof (and field sizes) of every struct Dynem.cs mirrors,
 *   generated from one field list below (LAYOUTS), checked on the C# side against
 *   Marshal.SizeOf / Marshal.OffsetOf, both ways (a C# field or struct missing from the table
 *   fails too). A table with one offset moved must make the C# side fail (the check can fail).
 * - Lighting: a synthetic sequence (tests/support/synth.h: NV21 and padded, pixel-stride-2
 *   YUV_420_888 colour; depth as point clouds, then as DEPTH16-style uint16 images with a
 *   confidence image) written to a file, pushed by C# through the binding into a synchronous
 *   session and by this test through the C API into another one. Same library, same frames,
 *   synchronous mode: the published lighting, the counters, dynem_engine_lighting_from_sh on
 *   the snapshot, dynem_pose_from_unity_camera and the library's strings must be identical,
 *   byte for byte.
 * Skipped (77) without mcs / mono, and in sanitizer builds: mono cannot load a library
 * built with ASan / TSan (their runtimes must come first in the process). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "dynem/session.h"
#include "dynem/unity.h"
#include "synth.h"

enum { DW = 112, DH = 86, CW = 160, CH = 120, EM_W = 200, EM_H = 100, BANDS = 3, FRAMES = 10, FIRST_IMAGE = 6 };

/* ---------------------------------------------------------------- layout table */

/* Every struct Dynem.cs mirrors, with all its fields in declaration order. F(field);
 * A(field, n): an array of n pointers, one IntPtr per element in C# (field_0 …). */
#define LAYOUTS(S)                                                                                                  \
    S(dynem_logger, F(func) F(user_data) F(min_level))                                                              \
    S(dynem_context_desc, F(struct_size) F(logger))                                                                 \
    S(dynem_intrinsics, F(fx) F(fy) F(cx) F(cy) F(distortion_count) F(distortion))                                  \
    S(dynem_camera, F(width) F(height) F(intrinsics) F(pose))                                                       \
    S(dynem_colour_correction, F(matrix) F(inverse))                                                                \
    S(dynem_acquirer_desc,                                                                                          \
      F(struct_size) F(depth_width) F(depth_height) F(em_width) F(em_height) F(confidence_threshold)               \
          F(exposure_low) F(exposure_high) F(flatness_chi2) F(depth_noise_a) F(depth_noise_b) F(pair_depth_diff)    \
              F(removal_distance) F(trusted_radius) F(mse_threshold) F(colour_model) F(min_pairs)                   \
                  F(min_exposed_fraction) F(max_colour_dt) F(max_pose_jump) F(colour_buffer) F(origin)              \
                      F(em_splat))                                                                                  \
    S(dynem_depth_frame, F(struct_size) F(points) F(point_count) F(camera) F(timestamp))                            \
    S(dynem_colour_frame,                                                                                           \
      F(struct_size) F(format) F(camera) A(planes, 3) F(strides) F(chroma_pixel_stride) F(timestamp))               \
    S(dynem_depth_image, F(struct_size) F(format) F(units_per_metre) F(camera) F(depth) F(depth_stride)             \
                             F(confidence_format) F(confidence) F(confidence_stride) F(timestamp))                  \
    S(dynem_frame_stats, F(struct_size) F(index) F(timestamp) F(colour_timestamp) F(points) F(placed) F(reliable)   \
                             F(filled) F(pairs) F(mse) F(accepted) F(outcome) F(em_pixels_changed) F(correction)    \
                                 F(stage_ms))                                                                       \
    S(dynem_engine_lighting, F(unity_sh) F(unity_shader) F(has_main_light) F(main_light_direction)                 \
                                 F(unity_light_forward) F(main_light_colour) F(arcore_colour_correction)            \
                                     F(arcore_sh) F(webxr_sh))                                                      \
    S(dynem_session_desc, F(struct_size) F(acquirer) F(bands) F(band_tolerance) F(window) F(window_width)           \
                              F(synchronous) F(queue_depth))                                                        \
    S(dynem_session_lighting, F(struct_size) F(version) F(frame_index) F(timestamp) F(bands) F(shade_bands) F(sh)   \
                                  F(correction) F(covered_solid_angle) F(engine) F(stats) F(stage_ms) F(checksum))  \
    S(dynem_session_stats, F(struct_size) F(colour_pushed) F(depth_pushed) F(depth_processed) F(depth_accepted)    \
                               F(depth_dropped) F(colour_dropped) F(failed) F(queued_depth) F(last_failure)         \
                                   F(last_failure_message))                                                         \
    S(dynem_unity_draw, F(struct_size) F(view) F(projection) F(model) F(viewport) F(shadow_color) F(shadow_opacity))

/* Writes one field's line and checks that the list tiles the struct: a field left out of
 * LAYOUTS leaves a gap wider than the next field's alignment needs. */
typedef struct layout_cursor {
    FILE* out;
    const char* type;
    size_t end;
    int gaps;
} layout_cursor;

static void emit_field(layout_cursor* c, const char* name, size_t offset, size_t size, size_t align)
{
    fprintf(c->out, "field %s %s %zu %zu\n", c->type, name, offset, size);
    if (offset < c->end || offset - c->end >= align) {
        fprintf(stderr, "layout list: %s.%s at %zu, previous field ends at %zu\n", c->type, name, offset, c->end);
        ++c->gaps;
    }
    c->end = offset + size;
}

static void emit_end(layout_cursor* c, size_t size)
{
    if (size < c->end || size - c->end >= 8) {
        fprintf(stderr, "layout list: %s is %zu bytes, its last listed field ends at %zu\n", c->type, size, c->end);
        ++c->gaps;
    }
}

#define F(f) emit_field(&c, #f, offsetof(cur, f), sizeof(((cur*)0)->f), __alignof__(((cur*)0)->f));
#define A(f, n)                                                                                                     \
    for (int k = 0; k < (n); ++k) {                                                                                 \
        char element[64];                                                                                           \
        snprintf(element, sizeof element, "%s_%d", #f, k);                                                          \
        emit_field(&c, element, offsetof(cur, f) + k * sizeof(((cur*)0)->f[0]), sizeof(((cur*)0)->f[0]),            \
                   __alignof__(((cur*)0)->f[0]));                                                                   \
    }
#define S(T, fields)                                                                                                \
    {                                                                                                               \
        typedef T cur;                                                                                              \
        c.type = #T, c.end = 0;                                                                                     \
        fprintf(out, "struct %s %zu\n", #T, sizeof(T));                                                             \
        fields emit_end(&c, sizeof(T));                                                                             \
    }

/* The table, with one field's offset moved by `shift` bytes when `shifted` names it. */
static int write_layout(const char* path, const char* shifted, long shift)
{
    char* text = NULL;
    size_t size = 0;
    FILE* out = open_memstream(&text, &size);
    if (!out) return -1;
    layout_cursor c = {.out = out};
    fprintf(out, "version %u %s\n", dynem_version(), dynem_version_string());
    LAYOUTS(S)
    fclose(out);
    FILE* f = fopen(path, "w");
    int ok = f != NULL && c.gaps == 0;
    for (char* line = strtok(text, "\n"); line && f; line = strtok(NULL, "\n")) {
        char type[64], name[64];
        size_t offset, bytes;
        if (shifted && sscanf(line, "field %63s %63s %zu %zu", type, name, &offset, &bytes) == 4 &&
            !strcmp(name, shifted))
            fprintf(f, "field %s %s %ld %zu\n", type, name, (long)offset + shift, bytes);
        else
            fprintf(f, "%s\n", line);
    }
    if (f) ok = !fclose(f) && ok;
    free(text);
    return ok ? 0 : -1;
}
#undef S
#undef A
#undef F

/* ---------------------------------------------------------------- the sequence */

typedef struct byte_buffer {
    uint8_t* data;
    size_t size, capacity;
} byte_buffer;

static void put(byte_buffer* b, const void* p, size_t n)
{
    if (b->size + n > b->capacity) {
        size_t cap = b->capacity ? b->capacity : 1 << 16;
        while (cap < b->size + n) cap *= 2;
        uint8_t* grown = realloc(b->data, cap);
        assert_non_null(grown);
        b->data = grown, b->capacity = cap;
    }
    memcpy(b->data + b->size, p, n);
    b->size += n;
}
static void put_i32(byte_buffer* b, int32_t v) { put(b, &v, sizeof v); }
static void put_u32(byte_buffer* b, uint32_t v) { put(b, &v, sizeof v); }
static void put_u64(byte_buffer* b, uint64_t v) { put(b, &v, sizeof v); }
static void put_f32(byte_buffer* b, float v) { put(b, &v, sizeof v); }
static void put_f64(byte_buffer* b, double v) { put(b, &v, sizeof v); }
static void put_f32s(byte_buffer* b, const float* v, size_t n) { put(b, v, n * sizeof *v); }
static void put_blob(byte_buffer* b, const void* p, size_t n)
{
    put_i32(b, (int32_t)n);
    put(b, p, n);
}
static void put_string(byte_buffer* b, const char* s)
{
    s = s ? s : "(null)";
    put_blob(b, s, strlen(s));
}

static void put_camera(byte_buffer* b, const dynem_camera* c)
{
    put_i32(b, c->width), put_i32(b, c->height);
    put_f32(b, c->intrinsics.fx), put_f32(b, c->intrinsics.fy);
    put_f32(b, c->intrinsics.cx), put_f32(b, c->intrinsics.cy);
    put_i32(b, c->intrinsics.distortion_count);
    put_f32s(b, c->intrinsics.distortion, 5);
    put_f32s(b, c->pose, 16);
}

static struct {
    char dir[64], layout[96], frames[96], output[96], exe[96], log[96];
    dynem_context* ctx;
    dynem_session* session; /* the C API's, over the same frames */
    byte_buffer file;       /* what BindingTest.cs reads */
    byte_buffer expected;   /* serialise() of the C API's results */
    float unity_camera[16];
} g;

/* Colour frame i: even i NV21 as the synth gives it; odd i the same picture as Android's
 * YUV_420_888 gives NV21 memory (U = VU + 1, V = VU, pixel stride 2) with padded rows. */
static void colour_record(const dynem__synth* synth, const dynem__synth_frame* f, int i)
{
    dynem_colour_frame c;
    dynem__synth_colour_desc(synth, f, &c);
    c.camera.width = CW, c.camera.height = CH;
    uint8_t* luma = (uint8_t*)c.planes[0];
    uint8_t* chroma = (uint8_t*)c.planes[1];
    size_t luma_size = (size_t)CW * CH, chroma_size = (size_t)CW * CH / 2;
    uint8_t *padded_luma = NULL, *padded_chroma = NULL;
    if (i % 2) {
        const int stride = CW + 16;
        padded_luma = calloc((size_t)stride * CH, 1);
        padded_chroma = calloc((size_t)stride * CH / 2, 1);
        assert_true(padded_luma && padded_chroma);
        for (int y = 0; y < CH; ++y) memcpy(padded_luma + (size_t)y * stride, luma + (size_t)y * CW, CW);
        for (int y = 0; y < CH / 2; ++y) memcpy(padded_chroma + (size_t)y * stride, chroma + (size_t)y * CW, CW);
        c.format = DYNEM_PIXEL_YUV420, c.chroma_pixel_stride = 2;
        c.planes[0] = luma = padded_luma, c.planes[1] = padded_chroma + 1, c.planes[2] = padded_chroma;
        c.strides[0] = c.strides[1] = c.strides[2] = stride;
        chroma = padded_chroma;
        luma_size = (size_t)stride * CH, chroma_size = (size_t)stride * CH / 2;
    }
    put(&g.file, i % 2 ? "Y" : "C", 1);
    put_camera(&g.file, &c.camera);
    put_f64(&g.file, c.timestamp);
    put_i32(&g.file, c.format), put_i32(&g.file, c.chroma_pixel_stride);
    for (int k = 0; k < 3; ++k) put_i32(&g.file, c.strides[k]);
    put_blob(&g.file, luma, luma_size);
    put_blob(&g.file, chroma, chroma_size);
    put_i32(&g.file, (int32_t)(c.planes[1] - chroma));
    put_i32(&g.file, c.planes[2] ? (int32_t)(c.planes[2] - chroma) : -1);
    assert_int_equal(dynem_session_push_colour(g.session, &c), DYNEM_OK);
    free(padded_luma);
    free(padded_chroma);
}

static void depth_points_record(const dynem__synth_frame* f)
{
    dynem_depth_frame d;
    dynem__synth_depth_desc(f, &d);
    put(&g.file, "D", 1);
    put_camera(&g.file, &d.camera);
    put_f64(&g.file, d.timestamp);
    put_u32(&g.file, d.point_count);
    put_f32s(&g.file, d.points, (size_t)d.point_count * 4);
    assert_int_equal(dynem_session_push_depth(g.session, &d), DYNEM_OK);
}

/* The frame's points as a uint16 millimetre image of a pinhole depth camera with the
 * synth's fx, fy, cx, cy (nearest pixel), rows padded, and a uint8 confidence image. */
static void depth_image_record(const dynem__synth_frame* f)
{
    const int depth_stride = 2 * DW + 8, confidence_stride = DW + 4;
    uint8_t* depth = calloc((size_t)depth_stride * DH, 1);
    uint8_t* confidence = calloc((size_t)confidence_stride * DH, 1);
    assert_true(depth && confidence);
    const dynem_intrinsics* k = &f->depth_k;
    for (uint32_t i = 0; i < f->point_count; ++i) {
        const float* p = f->points + 4 * i;
        if (!(p[2] > 0)) continue;
        long u = lroundf(k->fx * p[0] / p[2] + k->cx), v = lroundf(k->fy * p[1] / p[2] + k->cy);
        long mm = lroundf(p[2] * 1000);
        if (u < 0 || v < 0 || u >= DW || v >= DH || mm < 1 || mm > 65535) continue;
        uint16_t z = (uint16_t)mm;
        memcpy(depth + (size_t)v * depth_stride + 2 * u, &z, sizeof z);
        confidence[(size_t)v * confidence_stride + u] = (uint8_t)lroundf(p[3] * 255);
    }
    dynem_depth_image d = {.struct_size = sizeof d, .format = DYNEM_DEPTH_UINT16, .units_per_metre = 1000,
                           .camera = {.width = DW, .height = DH,
                                      .intrinsics = {.fx = k->fx, .fy = k->fy, .cx = k->cx, .cy = k->cy}},
                           .depth = depth, .depth_stride = depth_stride,
                           .confidence_format = DYNEM_CONFIDENCE_UINT8, .confidence = confidence,
                           .confidence_stride = confidence_stride, .timestamp = f->depth_time};
    memcpy(d.camera.pose, f->depth_pose, sizeof d.camera.pose);
    put(&g.file, "I", 1);
    put_camera(&g.file, &d.camera);
    put_f64(&g.file, d.timestamp);
    put_i32(&g.file, d.format);
    put_f32(&g.file, d.units_per_metre);
    put_i32(&g.file, d.depth_stride);
    put_blob(&g.file, depth, (size_t)depth_stride * DH);
    put_i32(&g.file, d.confidence_format);
    put_i32(&g.file, d.confidence_stride);
    put_blob(&g.file, confidence, (size_t)confidence_stride * DH);
    assert_int_equal(dynem_session_push_depth_image(g.session, &d), DYNEM_OK);
    free(depth);
    free(confidence);
}

/* ---------------------------------------------------------------- what both sides report */

static void put_correction(byte_buffer* b, const dynem_colour_correction* c)
{
    put_f32s(b, c->matrix, 12);
    put_f32s(b, c->inverse, 12);
}

static void put_engine(byte_buffer* b, const dynem_engine_lighting* e)
{
    put_f32s(b, &e->unity_sh[0][0], 27);
    put_f32s(b, &e->unity_shader[0][0], 28);
    put_i32(b, e->has_main_light);
    put_f32s(b, e->main_light_direction, 3);
    put_f32s(b, e->unity_light_forward, 3);
    put_f32s(b, e->main_light_colour, 3);
    put_f32s(b, e->arcore_colour_correction, 4);
    put_f32s(b, e->arcore_sh, 27);
    put_f32s(b, e->webxr_sh, 27);
}

/* BindingTest.cs writes the same values in the same order (WriteLighting, WriteStats, …);
 * the stage times are left out (they differ from run to run), and with them the checksum. */
static void serialise(byte_buffer* b, const dynem_session_lighting* l, const dynem_session_stats* s,
                      const dynem_engine_lighting* from_sh, const float pose[16])
{
    put_u64(b, l->version), put_u32(b, l->frame_index), put_f64(b, l->timestamp);
    put_i32(b, l->bands), put_i32(b, l->shade_bands);
    put_f32s(b, &l->sh[0][0], (size_t)l->bands * l->bands * 3);
    put_correction(b, &l->correction);
    put_f64(b, l->covered_solid_angle);
    put_engine(b, &l->engine);
    const dynem_frame_stats* st = &l->stats;
    put_u32(b, st->index), put_f64(b, st->timestamp), put_f64(b, st->colour_timestamp);
    put_u32(b, st->points), put_u32(b, st->placed), put_u32(b, st->reliable), put_u32(b, st->filled);
    put_u32(b, st->pairs), put_f32(b, st->mse), put_i32(b, st->accepted), put_i32(b, st->outcome);
    put_u32(b, st->em_pixels_changed);
    put_correction(b, &st->correction);
    put_string(b, dynem_frame_outcome_string(st->outcome));
    put_u64(b, s->colour_pushed), put_u64(b, s->depth_pushed), put_u64(b, s->depth_processed);
    put_u64(b, s->depth_accepted), put_u64(b, s->failed), put_i32(b, s->last_failure);
    put_engine(b, from_sh);
    put_f32s(b, pose, 16);
    for (int i = 0; i <= DYNEM_SESSION_STAGE_COUNT; ++i) put_string(b, dynem_session_stage_name(i));
    put_string(b, dynem_status_string(DYNEM_ERROR_INVALID_ARGUMENT));
}

/* A Unity camera's localToWorldMatrix: yaw 0.3 rad (Quaternion.Euler(0, yaw, 0)), at (0.5, 1.5, −2). */
static void unity_camera_matrix(float m[16])
{
    float c = cosf(0.3f), s = sinf(0.3f);
    const float v[16] = {c, 0, -s, 0, 0, 1, 0, 0, s, 0, c, 0, 0.5f, 1.5f, -2.0f, 1};
    memcpy(m, v, sizeof v);
}

static void make_sequence(void)
{
    dynem__synth_desc sd = {.seed = 3, .frames = 240, .depth_width = DW, .depth_height = DH,
                            .colour_width = CW, .colour_height = CH};
    dynem__synth* synth = dynem__synth_create(&sd);
    assert_non_null(synth);
    dynem_session_desc d = {.struct_size = sizeof d, .bands = BANDS, .synchronous = 1};
    d.acquirer = (dynem_acquirer_desc){.struct_size = sizeof d.acquirer, .depth_width = DW, .depth_height = DH,
                                       .em_width = EM_W, .em_height = EM_H};
    dynem__synth_origin(synth, d.acquirer.origin);
    assert_int_equal(dynem_session_create(g.ctx, &d, &g.session), DYNEM_OK);
    put_i32(&g.file, DW), put_i32(&g.file, DH), put_i32(&g.file, EM_W), put_i32(&g.file, EM_H);
    put_f32s(&g.file, d.acquirer.origin, 3);
    put_i32(&g.file, BANDS);
    unity_camera_matrix(g.unity_camera);
    put_f32s(&g.file, g.unity_camera, 16);
    dynem__synth_frame f;
    assert_true(dynem__synth_frame_alloc(synth, &f));
    for (int i = 0; i < FRAMES; ++i) {
        dynem__synth_render(synth, i, &f);
        colour_record(synth, &f, i);
        if (i < FIRST_IMAGE) depth_points_record(&f);
        else depth_image_record(&f);
    }
    put(&g.file, "E", 1);
    dynem__synth_frame_free(&f);
    dynem__synth_destroy(synth);
}

static void expected_results(void)
{
    dynem_session_lighting l = {.struct_size = sizeof l};
    dynem_session_stats s = {.struct_size = sizeof s};
    dynem_engine_lighting e;
    float pose[16];
    assert_int_equal(dynem_session_lighting_get(g.session, &l), DYNEM_OK);
    assert_int_equal(dynem_session_stats_get(g.session, &s), DYNEM_OK);
    assert_int_equal(dynem_engine_lighting_from_sh(l.bands, (const float(*)[3])l.sh, &l.correction, &e), DYNEM_OK);
    assert_int_equal(dynem_pose_from_unity_camera(g.unity_camera, pose), DYNEM_OK);
    print_message("C API: %llu depth frames, %llu accepted (%d as depth images), lighting version %llu\n",
                  (unsigned long long)s.depth_processed, (unsigned long long)s.depth_accepted, FRAMES - FIRST_IMAGE,
                  (unsigned long long)l.version);
    /* the sequence exercises what it should: every frame taken, depth images among the accepted */
    assert_int_equal(s.depth_processed, FRAMES);
    assert_int_equal(s.failed, 0);
    assert_true(l.stats.index == FRAMES - 1 && l.frame_index >= FIRST_IMAGE);
    serialise(&g.expected, &l, &s, &e, pose);
}

/* ---------------------------------------------------------------- running Mono */

static int write_file(const char* path, const void* data, size_t n)
{
    FILE* f = fopen(path, "wb");
    if (!f) return -1;
    int ok = fwrite(data, 1, n, f) == n;
    return !fclose(f) && ok ? 0 : -1;
}

static uint8_t* read_file(const char* path, size_t* n)
{
    FILE* f = fopen(path, "rb");
    if (!f) return NULL;
    uint8_t* data = NULL;
    size_t cap = 0;
    *n = 0;
    for (;;) {
        if (*n == cap) {
            uint8_t* grown = realloc(data, cap = cap ? 2 * cap : 4096);
            if (!grown) break;
            data = grown;
        }
        size_t got = fread(data + *n, 1, cap - *n, f);
        *n += got;
        if (!got) break;
    }
    fclose(f);
    return data;
}

static void print_log(void)
{
    size_t n;
    uint8_t* text = read_file(g.log, &n);
    if (text) fprintf(stderr, "---- %s\n%.*s----\n", g.log, (int)n, (const char*)text);
    free(text);
}

/* Runs argv with stdout and stderr into g.log; the exit status, or -1. */
static int run(char* const argv[])
{
    fflush(NULL);
    pid_t pid = fork();
    if (pid < 0) return -1;
    if (pid == 0) {
        int fd = open(g.log, O_WRONLY | O_CREAT | O_TRUNC, 0644);
        if (fd >= 0) dup2(fd, 1), dup2(fd, 2);
        execvp(argv[0], argv);
        _exit(127);
    }
    int status;
    while (waitpid(pid, &status, 0) < 0)
        if (errno != EINTR) return -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

static int on_path(const char* program)
{
    const char* path = getenv("PATH");
    char dir[4096], file[4200];
    for (const char* p = path ? path : ""; *p;) {
        size_t n = strcspn(p, ":");
        snprintf(dir, sizeof dir, "%.*s", (int)n, p);
        snprintf(file, sizeof file, "%s/%s", n ? dir : ".", program);
        if (access(file, X_OK) == 0) return 1;
        p += n + (p[n] == ':');
    }
    return 0;
}

static int mono(const char* mode, const char* layout)
{
    char* argv[] = {"mono", "--debug", g.exe, (char*)mode, (char*)layout, g.frames, g.output, NULL};
    if (!strcmp(mode, "layout")) argv[5] = NULL;
    return run(argv);
}

/* ---------------------------------------------------------------- tests */

static void test_struct_layouts_match(void** state)
{
    (void)state;
    assert_int_equal(write_layout(g.layout, NULL, 0), 0);
    int st = mono("layout", g.layout);
    if (st) print_log();
    assert_int_equal(st, 0);
}

/* The check can fail: a table whose offset of one field is off by 4 (what a field missing
 * or mistyped in Dynem.cs looks like from the other side) is caught, naming the field. */
static void test_a_wrong_offset_is_caught(void** state)
{
    (void)state;
    char shifted[128];
    snprintf(shifted, sizeof shifted, "%s.shifted", g.layout);
    const char* fields[] = {"chroma_pixel_stride", "covered_solid_angle", "shadow_opacity"};
    for (size_t i = 0; i < sizeof fields / sizeof *fields; ++i) {
        assert_int_equal(write_layout(shifted, fields[i], 4), 0);
        assert_int_equal(mono("layout", shifted), 1);
        size_t n;
        char* text = (char*)read_file(g.log, &n);
        assert_non_null(text);
        char needle[96];
        snprintf(needle, sizeof needle, ".%s: Marshal.OffsetOf", fields[i]);
        int named = memmem(text, n, needle, strlen(needle)) != NULL;
        if (!named) print_log();
        free(text);
        assert_true(named);
    }
    unlink(shifted);
}

static void test_lighting_through_the_binding_equals_the_c_api(void** state)
{
    (void)state;
    assert_int_equal(write_layout(g.layout, NULL, 0), 0);
    int st = mono("session", g.layout);
    if (st) print_log();
    assert_int_equal(st, 0);
    size_t n;
    uint8_t* got = read_file(g.output, &n);
    assert_non_null(got);
    size_t first = 0;
    while (first < n && first < g.expected.size && got[first] == g.expected.data[first]) ++first;
    if (n != g.expected.size || first < n)
        print_error("C# wrote %zu bytes, the C API %zu; first difference at byte %zu\n", n, g.expected.size, first);
    assert_int_equal(n, g.expected.size);
    assert_memory_equal(got, g.expected.data, n);
    free(got);
}

/* ---------------------------------------------------------------- setup */

static int skip_reason(void)
{
    int sanitized = 0;
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
    sanitized = 1;
#endif
    const char* sanitize_env = getenv("DYNEM_SANITIZE");
    if (sanitized || (sanitize_env && !strcmp(sanitize_env, "1"))) {
        fprintf(stderr, "test_csharp_binding: skipped in a sanitizer build: mono cannot load a libdynem.so built "
                        "with ASan/TSan (their runtime must be the process's first library)\n");
        return 1;
    }
    if (!on_path("mcs") || !on_path("mono")) {
        fprintf(stderr, "test_csharp_binding: skipped, mcs or mono not on PATH (Debian mono-mcs, mono-runtime: "
                        "scripts/install-deps)\n");
        return 1;
    }
    return 0;
}

static int setup(void** state)
{
    (void)state;
    snprintf(g.dir, sizeof g.dir, "/tmp/dynem_csharp_XXXXXX");
    if (!mkdtemp(g.dir)) return -1;
    snprintf(g.layout, sizeof g.layout, "%s/layout.txt", g.dir);
    snprintf(g.frames, sizeof g.frames, "%s/frames.bin", g.dir);
    snprintf(g.output, sizeof g.output, "%s/lighting.bin", g.dir);
    snprintf(g.exe, sizeof g.exe, "%s/BindingTest.exe", g.dir);
    snprintf(g.log, sizeof g.log, "%s/log.txt", g.dir);
    /* DllImport("dynem") finds the libdynem.so this test links */
    char library_dir[4096];
    snprintf(library_dir, sizeof library_dir, "%s", DYNEM_LIBRARY_FILE);
    char* slash = strrchr(library_dir, '/');
    if (slash) *slash = 0;
    setenv("LD_LIBRARY_PATH", library_dir, 1);
    char out_arg[128];
    snprintf(out_arg, sizeof out_arg, "-out:%s", g.exe);
    char* mcs[] = {"mcs", "-unsafe", "-debug", "-warnaserror+", out_arg,
                   DYNEM_SOURCE_DIR "/examples/unity/Dynem.cs", DYNEM_SOURCE_DIR "/tests/csharp/BindingTest.cs", NULL};
    if (run(mcs)) {
        print_log();
        return -1;
    }
    if (dynem_context_create(NULL, &g.ctx) != DYNEM_OK) return -1;
    make_sequence();
    expected_results();
    return write_file(g.frames, g.file.data, g.file.size);
}

static int teardown(void** state)
{
    (void)state;
    dynem_session_destroy(g.session);
    dynem_context_destroy(g.ctx);
    free(g.file.data);
    free(g.expected.data);
    const char* files[] = {g.layout, g.frames, g.output, g.exe, g.log};
    for (size_t i = 0; i < sizeof files / sizeof *files; ++i) unlink(files[i]);
    char mdb[128];
    snprintf(mdb, sizeof mdb, "%s.mdb", g.exe);
    unlink(mdb);
    rmdir(g.dir);
    return 0;
}

int main(void)
{
    if (skip_reason()) return 77;
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_struct_layouts_match),
        cmocka_unit_test(test_a_wrong_offset_is_caught),
        cmocka_unit_test(test_lighting_through_the_binding_equals_the_c_api),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
