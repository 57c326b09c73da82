/* test_csharp_binding.c — the C# binding (examples/unity/Dynem.cs) as a real P/Invoke
 * client of the libdynem.so this test links: Dynem.cs + tests/csharp/BindingTest.cs are
 * compiled with Mono's `mcs -unsafe` and run under `mono` with LD_LIBRARY_PATH on the
 * build's lib/ directory.
 * - Layout: a table of sizeof / offsetof, field sizes and field type classes (float, int32,
 *   uint32, pointer, enum, struct …, with array element counts) of every struct Dynem.cs
 *   mirrors, generated from one field list below (LAYOUTS), and the value of every C enum
 *   constant Dynem.cs mirrors (ENUMS), checked on the C# side against Marshal.SizeOf /
 *   Marshal.OffsetOf, the C# field types (fixed buffers: element type and length) and the
 *   C# enum values, both ways (a C# field, struct, enum or enum member missing from the table
 *   fails too). A table with one offset moved, one field's type class swapped or one enum
 *   value changed must make the C# side fail (the check can fail).
 * - Lighting: a synthetic sequence (tests/support/synth.h: NV21 and padded, pixel-stride-2
 *   YUV_420_888 colour; depth as point clouds, then as DEPTH16-style uint16 images with a
 *   confidence image) written to a file, pushed by C# through the binding into a synchronous
 *   session and by this test through the C API into another one. Same library, same frames,
 *   synchronous mode: the published lighting, the counters, dynem_engine_lighting_from_sh on
 *   the snapshot, dynem_pose_from_unity_camera, dynem_sh_to_unity_l2 of the snapshot's SH
 *   (the full ambient an app without a main light uses) and the library's strings must be identical,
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
#include "dynem/sh.h"
#include "dynem/unity.h"
#include "synth.h"

enum { DW = 112, DH = 86, CW = 160, CH = 120, EM_W = 200, EM_H = 100, BANDS = 3, FRAMES = 10, FIRST_IMAGE = 6 };

/* ---------------------------------------------------------------- layout table */

/* Every struct Dynem.cs mirrors, with all its fields in declaration order, each marked with
 * what it is: F(field) a number or pointer (its class from its C type), E(field) an enum,
 * N(field) a nested struct, V(field) / V2(field) a 1-D / 2-D array of numbers (one C#
 * fixed buffer, flattened row-major), A(field, n) an array of n pointers (one IntPtr per
 * element in C#: field_0 …). A wrong marker fails the table's generation (the class's
 * size or the C type's kind does not match). */
#define LAYOUTS(S)                                                                                                  \
    S(dynem_logger, F(func) F(user_data) E(min_level))                                                              \
    S(dynem_context_desc, F(struct_size) N(logger))                                                                 \
    S(dynem_intrinsics, F(fx) F(fy) F(cx) F(cy) F(distortion_count) V(distortion))                                  \
    S(dynem_camera, F(width) F(height) N(intrinsics) V(pose))                                                       \
    S(dynem_colour_correction, V(matrix) V(inverse))                                                                \
    S(dynem_acquirer_desc,                                                                                          \
      F(struct_size) F(depth_width) F(depth_height) F(em_width) F(em_height) F(confidence_threshold)               \
          F(exposure_low) F(exposure_high) F(flatness_chi2) F(depth_noise_a) F(depth_noise_b) F(pair_depth_diff)    \
              F(removal_distance) F(trusted_radius) F(mse_threshold) E(colour_model) F(min_pairs)                   \
                  F(min_exposed_fraction) F(max_colour_dt) F(max_pose_jump) F(colour_buffer) V(origin)              \
                      E(em_splat) E(mse_gate) F(mse_gate_factor))                                                                                  \
    S(dynem_depth_frame, F(struct_size) F(points) F(point_count) N(camera) F(timestamp))                            \
    S(dynem_colour_frame,                                                                                           \
      F(struct_size) E(format) N(camera) A(planes, 3) V(strides) F(chroma_pixel_stride) F(timestamp))               \
    S(dynem_depth_image, F(struct_size) E(format) F(units_per_metre) N(camera) F(depth) F(depth_stride)             \
                             E(confidence_format) F(confidence) F(confidence_stride) F(timestamp))                  \
    S(dynem_frame_stats, F(struct_size) F(index) F(timestamp) F(colour_timestamp) F(points) F(placed) F(reliable)   \
                             F(filled) F(pairs) F(mse) F(accepted) E(outcome) F(em_pixels_changed) N(correction)    \
                                 V(stage_ms))                                                                       \
    S(dynem_engine_lighting, V2(unity_sh) V2(unity_shader) F(has_main_light) V(main_light_direction)               \
                                 V(unity_light_forward) V(main_light_colour) V(arcore_colour_correction)            \
                                     V(arcore_sh) V(webxr_sh))                                                      \
    S(dynem_session_desc, F(struct_size) N(acquirer) F(bands) F(band_tolerance) E(window) F(window_width)           \
                              F(synchronous) F(queue_depth) F(sh_level) E(translate_operator)                       \
                                  F(translate_period) V(up) E(unseen))                                                              \
    S(dynem_session_lighting, F(struct_size) F(version) F(frame_index) F(timestamp) F(bands) F(shade_bands) V2(sh)  \
                                  N(correction) F(covered_solid_angle) N(engine) N(stats) V(stage_ms)               \
                                      V(lighting_origin) V(em_origin) F(translated) V(world_to_lighting) F(coverage) E(unseen) F(checksum))                    \
    S(dynem_session_stats, F(struct_size) F(colour_pushed) F(depth_pushed) F(depth_processed) F(depth_accepted)    \
                               F(depth_dropped) F(colour_dropped) F(failed) F(queued_depth) E(last_failure)         \
                                   V(last_failure_message))                                                         \
    S(dynem_unity_draw, F(struct_size) V(view) V(projection) V(model) V(viewport) V(shadow_color) F(shadow_opacity))

/* Every C enum Dynem.cs mirrors, every constant: X(C# enum, C# member, C constant). The
 * counts (DYNEM_STATUS_COUNT …) are not mirrored. */
#define ENUMS(X)                                                                                                    \
    X(Status, Ok, DYNEM_OK) X(Status, InvalidArgument, DYNEM_ERROR_INVALID_ARGUMENT)                              \
    X(Status, OutOfMemory, DYNEM_ERROR_OUT_OF_MEMORY) X(Status, Io, DYNEM_ERROR_IO)                               \
    X(Status, Format, DYNEM_ERROR_FORMAT) X(Status, Unsupported, DYNEM_ERROR_UNSUPPORTED)                         \
    X(Status, State, DYNEM_ERROR_STATE) X(Status, NoData, DYNEM_ERROR_NO_DATA)                                    \
    X(Status, Overflow, DYNEM_ERROR_OVERFLOW) X(Status, Gl, DYNEM_ERROR_GL) X(Status, Internal, DYNEM_ERROR_INTERNAL) \
    X(LogLevel, Debug, DYNEM_LOG_DEBUG) X(LogLevel, Info, DYNEM_LOG_INFO) X(LogLevel, Warn, DYNEM_LOG_WARN)      \
    X(LogLevel, Error, DYNEM_LOG_ERROR)                                                                           \
    X(ColourModel, Default, DYNEM_COLOUR_MODEL_DEFAULT) X(ColourModel, Linear3x3, DYNEM_COLOUR_MODEL_LINEAR3X3)   \
    X(ColourModel, Affine, DYNEM_COLOUR_MODEL_AFFINE) X(ColourModel, None, DYNEM_COLOUR_MODEL_NONE)               \
    X(ColourModel, Diagonal, DYNEM_COLOUR_MODEL_DIAGONAL)                                                         \
    X(EmSplat, Default, DYNEM_EM_SPLAT_DEFAULT) X(EmSplat, Points, DYNEM_EM_SPLAT_POINTS)                         \
    X(EmSplat, Triangles, DYNEM_EM_SPLAT_TRIANGLES)                                                               \
    X(PixelFormat, NV21, DYNEM_PIXEL_NV21) X(PixelFormat, RGBA8, DYNEM_PIXEL_RGBA8)                               \
    X(PixelFormat, YUV420, DYNEM_PIXEL_YUV420)                                                                    \
    X(DepthFormat, UInt16, DYNEM_DEPTH_UINT16) X(DepthFormat, Float32, DYNEM_DEPTH_FLOAT32)                       \
    X(DepthFormat, AndroidDepth16, DYNEM_DEPTH_ANDROID_DEPTH16)                                                   \
    X(ConfidenceFormat, None, DYNEM_CONFIDENCE_NONE) X(ConfidenceFormat, UInt8, DYNEM_CONFIDENCE_UINT8)           \
    X(ConfidenceFormat, Levels, DYNEM_CONFIDENCE_LEVELS)                                                          \
    X(FrameOutcome, Accepted, DYNEM_FRAME_ACCEPTED) X(FrameOutcome, MseRejected, DYNEM_FRAME_MSE_REJECTED)        \
    X(FrameOutcome, NoColour, DYNEM_FRAME_NO_COLOUR) X(FrameOutcome, Empty, DYNEM_FRAME_EMPTY)                    \
    X(FrameOutcome, PoseJump, DYNEM_FRAME_POSE_JUMP) X(FrameOutcome, BadlyExposed, DYNEM_FRAME_BADLY_EXPOSED)     \
    X(FrameOutcome, Singular, DYNEM_FRAME_SINGULAR)                                                               \
    X(ShWindowKind, None, DYNEM_SH_WINDOW_NONE) X(ShWindowKind, Lanczos, DYNEM_SH_WINDOW_LANCZOS)                 \
    X(ShWindowKind, Hann, DYNEM_SH_WINDOW_HANN) X(ShWindowKind, Auto, DYNEM_SH_WINDOW_AUTO)                       \
    X(UnityEvent, Create, DYNEM_UNITY_EVENT_CREATE) X(UnityEvent, Draw, DYNEM_UNITY_EVENT_DRAW)                   \
    X(UnityEvent, Release, DYNEM_UNITY_EVENT_RELEASE)                                                             \
    X(TranslateOperator, Reproject, DYNEM_TRANSLATE_REPROJECT) X(TranslateOperator, Gardner, DYNEM_TRANSLATE_GARDNER) \
    X(ObjectMove, Temporary, DYNEM_MOVE_TEMPORARY) X(ObjectMove, Permanent, DYNEM_MOVE_PERMANENT)              \
    X(MseGate, Default, DYNEM_MSE_GATE_DEFAULT) X(MseGate, Absolute, DYNEM_MSE_GATE_ABSOLUTE)                     \
    X(MseGate, Relative, DYNEM_MSE_GATE_RELATIVE)                                                                 \
    X(ShUnseen, Default, DYNEM_SH_UNSEEN_DEFAULT) X(ShUnseen, Zero, DYNEM_SH_UNSEEN_ZERO)                         \
    X(ShUnseen, Scale, DYNEM_SH_UNSEEN_SCALE) X(ShUnseen, Hemisphere, DYNEM_SH_UNSEEN_HEMISPHERE)                 \
    X(ShUnseen, Latitude, DYNEM_SH_UNSEEN_LATITUDE)

/* The class of a C number or pointer, as the table writes it: b uint8/char, i int32,
 * u uint32, l int64, q uint64, f float, d double, p pointer; '?' for anything else.
 * (An enum is an integer to the compiler: E() marks it, class e.) */
#define SIGNED_INTEGER(x) _Generic((x), signed char: 1, short: 1, int: 1, long: 1, long long: 1, default: 0)
#define TYPE_CLASS(x) type_class(__builtin_classify_type(x), sizeof(x), SIGNED_INTEGER(x))
enum { KIND_INTEGER = 1, KIND_CHAR = 2, KIND_POINTER = 5, KIND_REAL = 8, KIND_RECORD = 12 }; /* GCC/Clang */

static char type_class(int kind, size_t size, int is_signed)
{
    if ((kind == KIND_INTEGER || kind == KIND_CHAR) && size == 1) return 'b';
    if (kind == KIND_INTEGER && size == 4) return is_signed ? 'i' : 'u';
    if (kind == KIND_INTEGER && size == 8) return is_signed ? 'l' : 'q';
    if (kind == KIND_REAL) return size == 4 ? 'f' : size == 8 ? 'd' : '?';
    if (kind == KIND_POINTER && size == sizeof(void*)) return 'p';
    return kind == KIND_RECORD ? 's' : '?';
}

/* Writes one field's line and checks that the list tiles the struct: a field left out of
 * LAYOUTS leaves a gap wider than the next field's alignment needs. */
typedef struct layout_cursor {
    FILE* out;
    const char* type;
    size_t end;
    int gaps;
} layout_cursor;

typedef struct field_type {
    char type_class; /* of the field, or of an array's elements */
    size_t count;    /* array elements, 1 for a scalar */
    int marker_ok;   /* the LAYOUTS marker fits the C type */
} field_type;

static void emit_field(layout_cursor* c, const char* name, size_t offset, size_t size, size_t align, field_type t)
{
    fprintf(c->out, "field %s %s %zu %zu %c %zu\n", c->type, name, offset, size, t.type_class, t.count);
    if (offset < c->end || offset - c->end >= align) {
        fprintf(stderr, "layout list: %s.%s at %zu, previous field ends at %zu\n", c->type, name, offset, c->end);
        ++c->gaps;
    }
    if (!t.marker_ok || t.type_class == '?') {
        fprintf(stderr, "layout list: %s.%s: its marker (F/E/N/V/V2/A) does not fit its C type\n", c->type, name);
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

#define MEMBER(f) (((cur*)0)->f)
#define FIELD(f, t) emit_field(&c, #f, offsetof(cur, f), sizeof MEMBER(f), __alignof__(MEMBER(f)), t);
#define SCALAR(x, cls) ((field_type){(cls), 1, TYPE_CLASS(x) != 's' && TYPE_CLASS(x) != '?'})
#define F(f) FIELD(f, SCALAR(MEMBER(f), TYPE_CLASS(MEMBER(f))))
#define IS_ENUM_SIZED(x) (sizeof(x) == 4 && __builtin_classify_type(x) == KIND_INTEGER)
#define E(f) FIELD(f, ((field_type){'e', 1, IS_ENUM_SIZED(MEMBER(f))}))
#define N(f) FIELD(f, ((field_type){'s', 1, TYPE_CLASS(MEMBER(f)) == 's'}))
/* an array of numbers: its element's class, and sizeof / sizeof element elements */
#define ARRAY_OF(f, element)                                                                                        \
    ((field_type){TYPE_CLASS(element), sizeof MEMBER(f) / sizeof(element),                                          \
                  TYPE_CLASS(element) != 'p' && TYPE_CLASS(element) != 's'})
#define V(f) FIELD(f, ARRAY_OF(f, MEMBER(f)[0]))
#define V2(f) FIELD(f, ARRAY_OF(f, MEMBER(f)[0][0]))
#define A(f, n)                                                                                                     \
    for (int k = 0; k < (n); ++k) {                                                                                 \
        char element[64];                                                                                           \
        snprintf(element, sizeof element, "%s_%d", #f, k);                                                          \
        emit_field(&c, element, offsetof(cur, f) + k * sizeof MEMBER(f)[0], sizeof MEMBER(f)[0],                    \
                   __alignof__(MEMBER(f)[0]),                                                                       \
                   (field_type){TYPE_CLASS(MEMBER(f)[0]), 1,                                                        \
                                TYPE_CLASS(MEMBER(f)[0]) == 'p' && (n) == sizeof MEMBER(f) / sizeof MEMBER(f)[0]}); \
    }
#define S(T, fields)                                                                                                \
    {                                                                                                               \
        typedef T cur;                                                                                              \
        c.type = #T, c.end = 0;                                                                                     \
        fprintf(out, "struct %s %zu\n", #T, sizeof(T));                                                             \
        fields emit_end(&c, sizeof(T));                                                                             \
    }
#define ENUM_LINE(type, member, constant) fprintf(out, "enum %s %s %d\n", #type, #member, (int)(constant));

/* How write_layout falsifies one line (to show the C# side catches it). */
typedef enum mutation { MUTATE_NONE, MUTATE_OFFSET, MUTATE_CLASS, MUTATE_ENUM } mutation;

/* The line as written, or falsified when `target` names its field (enum member): offset + 4,
 * class swapped (f ↔ i, u ↔ i, others → f), or enum value + 1. */
static void write_line(FILE* f, const char* line, mutation m, const char* target)
{
    char type[64], name[64], cls;
    size_t offset, bytes, count;
    int value;
    if (m != MUTATE_NONE && m != MUTATE_ENUM &&
        sscanf(line, "field %63s %63s %zu %zu %c %zu", type, name, &offset, &bytes, &cls, &count) == 6 &&
        !strcmp(name, target)) {
        if (m == MUTATE_OFFSET) offset += 4;
        else cls = cls == 'f' ? 'i' : cls == 'i' ? 'f' : cls == 'u' ? 'i' : 'f';
        fprintf(f, "field %s %s %zu %zu %c %zu\n", type, name, offset, bytes, cls, count);
    } else if (m == MUTATE_ENUM && sscanf(line, "enum %63s %63s %d", type, name, &value) == 3 &&
               !strcmp(name, target)) {
        fprintf(f, "enum %s %s %d\n", type, name, value + 1);
    } else {
        fprintf(f, "%s\n", line);
    }
}

/* The table (fields and enum constants), with one line falsified by `m` (write_line). */
static int write_layout(const char* path, mutation m, const char* target)
{
    char* text = NULL;
    size_t size = 0;
    FILE* out = open_memstream(&text, &size);
    if (!out) return -1;
    layout_cursor c = {.out = out};
    fprintf(out, "version %u %s\n", dynem_version(), dynem_version_string());
    LAYOUTS(S)
    ENUMS(ENUM_LINE)
    fclose(out);
    FILE* f = fopen(path, "w");
    int ok = f != NULL && c.gaps == 0;
    for (char* line = strtok(text, "\n"); line && f; line = strtok(NULL, "\n")) write_line(f, line, m, target);
    if (f) ok = !fclose(f) && ok;
    free(text);
    return ok ? 0 : -1;
}
#undef ENUM_LINE
#undef S
#undef A
#undef V2
#undef V
#undef ARRAY_OF
#undef N
#undef E
#undef IS_ENUM_SIZED
#undef F
#undef SCALAR
#undef FIELD
#undef MEMBER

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
                      const dynem_engine_lighting* from_sh, const float pose[16], const float full_l2[3][9])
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
    put(b, full_l2, 3 * sizeof full_l2[0]);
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
    float pose[16], full_l2[3][9];
    assert_int_equal(dynem_session_lighting_get(g.session, &l), DYNEM_OK);
    assert_int_equal(dynem_session_stats_get(g.session, &s), DYNEM_OK);
    assert_int_equal(dynem_engine_lighting_from_sh(l.bands, (const float(*)[3])l.sh, &l.correction, &e), DYNEM_OK);
    assert_int_equal(dynem_pose_from_unity_camera(g.unity_camera, pose), DYNEM_OK);
    assert_int_equal(dynem_sh_to_unity_l2(l.bands, (const float(*)[3])l.sh, full_l2, NULL), DYNEM_OK);
    print_message("C API: %llu depth frames, %llu accepted (%d as depth images), lighting version %llu\n",
                  (unsigned long long)s.depth_processed, (unsigned long long)s.depth_accepted, FRAMES - FIRST_IMAGE,
                  (unsigned long long)l.version);
    /* the sequence exercises what it should: every frame taken, depth images among the accepted */
    assert_int_equal(s.depth_processed, FRAMES);
    assert_int_equal(s.failed, 0);
    assert_true(l.stats.index == FRAMES - 1 && l.frame_index >= FIRST_IMAGE);
    serialise(&g.expected, &l, &s, &e, pose, (const float(*)[9])full_l2);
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
    assert_int_equal(write_layout(g.layout, MUTATE_NONE, NULL), 0);
    int st = mono("layout", g.layout);
    if (st) print_log();
    assert_int_equal(st, 0);
}

/* Runs the layout check on a table with one line falsified; it must fail, naming `needle`. */
static void expect_caught(mutation m, const char* target, const char* needle)
{
    char falsified[128];
    snprintf(falsified, sizeof falsified, "%s.falsified", g.layout);
    assert_int_equal(write_layout(falsified, m, target), 0);
    assert_int_equal(mono("layout", falsified), 1);
    size_t n;
    char* text = (char*)read_file(g.log, &n);
    assert_non_null(text);
    int named = memmem(text, n, needle, strlen(needle)) != NULL;
    if (!named) {
        print_error("the log lacks \"%s\"\n", needle);
        print_log();
    }
    free(text);
    unlink(falsified);
    assert_true(named);
}

/* The check can fail: a table whose offset of one field is off by 4 (what a field missing
 * in Dynem.cs looks like from the other side), whose type class of one field is swapped
 * (int ↔ float, uint → int: what a mistyped C# field of the right size looks like), or
 * whose value of one enum constant is off by one is caught, naming the field or constant. */
static void test_a_wrong_table_is_caught(void** state)
{
    (void)state;
    const char* offsets[] = {"chroma_pixel_stride", "covered_solid_angle", "shadow_opacity"};
    for (size_t i = 0; i < sizeof offsets / sizeof *offsets; ++i) {
        char needle[96];
        snprintf(needle, sizeof needle, ".%s: Marshal.OffsetOf", offsets[i]);
        expect_caught(MUTATE_OFFSET, offsets[i], needle);
    }
    const char* classes[] = {"distortion_count", "confidence_threshold", "points", "view", "viewport", "min_level"};
    for (size_t i = 0; i < sizeof classes / sizeof *classes; ++i) {
        char needle[96];
        snprintf(needle, sizeof needle, ".%s: C# type", classes[i]);
        expect_caught(MUTATE_CLASS, classes[i], needle);
    }
    expect_caught(MUTATE_ENUM, "AndroidDepth16", "Dynem.DepthFormat.AndroidDepth16 = 3, C 4");
    expect_caught(MUTATE_ENUM, "Release", "Dynem.UnityEvent.Release = 2, C 3");
}

static void test_lighting_through_the_binding_equals_the_c_api(void** state)
{
    (void)state;
    assert_int_equal(write_layout(g.layout, MUTATE_NONE, NULL), 0);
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
        cmocka_unit_test(test_a_wrong_table_is_caught),
        cmocka_unit_test(test_lighting_through_the_binding_equals_the_c_api),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
