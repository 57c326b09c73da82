/* test_em_state.c — acquirer state files (dynem_acquirer_save / _load, plugin/em_file.c)
 * and the session's (dynem_session_save / _load): a round trip is bit-exact and
 * acquisition goes on after a load exactly as if it had never stopped; every truncation
 * of a small file and many corrupted bytes are refused (or, for a corruption the file
 * format cannot see, give an EM that still passes every check) with the acquirer
 * unchanged; each field the load checks is refused when wrong; saves are atomic. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <dirent.h>
#include <errno.h>
#include <float.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <unistd.h>

#include "acquire_internal.h"
#include "dynem/session.h"
#include "synth.h"

#define FRAMES 16
#define HALF 8
#define DW 56
#define DH 43
#define EMW 200
#define EMH 100
#define BANDS 4

static dynem__synth* synth;
static dynem__synth_frame frames[FRAMES];
static dynem_context* context;
static char dir[64]; /* the test's scratch directory */

static int group_setup(void** state)
{
    (void)state;
    dynem__synth_desc sd = {.seed = 3, .frames = 240, .depth_width = DW, .depth_height = DH,
                            .colour_width = 80, .colour_height = 60};
    if (dynem_context_create(NULL, &context) != DYNEM_OK || !(synth = dynem__synth_create(&sd))) return -1;
    for (int i = 0; i < FRAMES; ++i) {
        if (!dynem__synth_frame_alloc(synth, &frames[i])) return -1;
        dynem__synth_render(synth, i, &frames[i]);
    }
    snprintf(dir, sizeof dir, "/tmp/dynem-test-em-state-XXXXXX");
    return mkdtemp(dir) ? 0 : -1;
}

static void remove_dir_contents(const char* d)
{
    DIR* h = opendir(d);
    for (struct dirent* e; h && (e = readdir(h));) {
        if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, "..")) continue;
        char p[512];
        snprintf(p, sizeof p, "%s/%s", d, e->d_name);
        struct stat st;
        if (!lstat(p, &st) && S_ISDIR(st.st_mode)) remove_dir_contents(p), rmdir(p);
        else unlink(p);
    }
    if (h) closedir(h);
}

static int group_teardown(void** state)
{
    (void)state;
    for (int i = 0; i < FRAMES; ++i) dynem__synth_frame_free(&frames[i]);
    dynem__synth_destroy(synth);
    dynem_context_destroy(context);
    remove_dir_contents(dir);
    rmdir(dir);
    return 0;
}

static const char* scratch(const char* name)
{
    static char p[4][256];
    static int k;
    k = (k + 1) % 4;
    snprintf(p[k], sizeof p[k], "%s/%s", dir, name);
    return p[k];
}

static dynem_acquirer* acquirer_new(int em_w, int em_h)
{
    dynem_acquirer_desc d = {.struct_size = sizeof d, .depth_width = DW, .depth_height = DH, .em_width = em_w,
                             .em_height = em_h};
    dynem__synth_origin(synth, d.origin);
    dynem_acquirer* a = NULL;
    assert_int_equal(dynem_acquirer_create(context, &d, &a), DYNEM_OK);
    return a;
}

/* Frames [from, to) of the sweep; the stats of the last in *last (may be NULL). */
static void feed(dynem_acquirer* a, int from, int to, dynem_frame_stats* last)
{
    for (int i = from; i < to; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame d;
        dynem__synth_colour_desc(synth, &frames[i], &c);
        dynem__synth_depth_desc(&frames[i], &d);
        assert_int_equal(dynem_acquirer_submit_colour(a, &c), DYNEM_OK);
        assert_int_equal(dynem_acquirer_submit_depth(a, &d), DYNEM_OK);
    }
    if (last) {
        *last = (dynem_frame_stats){.struct_size = sizeof *last};
        assert_int_equal(dynem_acquirer_last_stats(a, last), DYNEM_OK);
    }
}

/* FNV-1a over the EM (colour, depth, known, origin) and the whole saved state. */
static uint64_t acquirer_hash(const dynem_acquirer* a)
{
    dynem_em_view v;
    assert_int_equal(dynem_acquirer_em(a, &v), DYNEM_OK);
    dynem__acquirer_state st;
    memset(&st, 0, sizeof st); /* padding */
    dynem__acquirer_get_state(a, &st);
    dynem_colour_correction c;
    dynem_acquirer_correction(a, &c);
    size_t n = (size_t)v.width * v.height;
    const uint8_t* parts[6] = {(const uint8_t*)v.colour, (const uint8_t*)v.depth, v.known,
                               (const uint8_t*)v.origin, (const uint8_t*)&st, (const uint8_t*)&c};
    size_t sizes[6] = {n * 12, n * 4, n, sizeof v.origin, sizeof st, sizeof c};
    uint64_t h = 1469598103934665603ull;
    for (int p = 0; p < 6; ++p)
        for (size_t i = 0; i < sizes[p]; ++i) h = (h ^ parts[p][i]) * 1099511628211ull;
    return h ^ v.known_count;
}

static void assert_same_em(const dynem_acquirer* a, const dynem_acquirer* b)
{
    dynem_em_view u, v;
    dynem_acquirer_em(a, &u);
    dynem_acquirer_em(b, &v);
    assert_int_equal(u.width, v.width);
    assert_int_equal(u.height, v.height);
    size_t n = (size_t)u.width * u.height;
    assert_memory_equal(u.colour, v.colour, n * 12);
    assert_memory_equal(u.depth, v.depth, n * 4);
    assert_memory_equal(u.known, v.known, n);
    assert_memory_equal(u.origin, v.origin, sizeof u.origin);
    assert_int_equal(u.known_count, v.known_count);
}

/* Every field of the stats but the times. */
static void assert_same_stats(const dynem_frame_stats* a, const dynem_frame_stats* b)
{
    assert_int_equal(a->index, b->index);
    assert_memory_equal(&a->timestamp, &b->timestamp, sizeof a->timestamp);
    assert_memory_equal(&a->colour_timestamp, &b->colour_timestamp, sizeof a->colour_timestamp);
    assert_int_equal(a->points, b->points);
    assert_int_equal(a->placed, b->placed);
    assert_int_equal(a->reliable, b->reliable);
    assert_int_equal(a->filled, b->filled);
    assert_int_equal(a->pairs, b->pairs);
    assert_memory_equal(&a->mse, &b->mse, sizeof a->mse);
    assert_int_equal(a->accepted, b->accepted);
    assert_int_equal(a->outcome, b->outcome);
    assert_int_equal(a->em_pixels_changed, b->em_pixels_changed);
    assert_memory_equal(&a->correction, &b->correction, sizeof a->correction);
}

static uint8_t* file_bytes(const char* path, size_t* size)
{
    FILE* f = fopen(path, "rb");
    assert_non_null(f);
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    uint8_t* b = malloc((size_t)n + 1);
    assert_non_null(b);
    assert_int_equal(fread(b, 1, (size_t)n, f), (size_t)n);
    fclose(f);
    *size = (size_t)n;
    return b;
}

static void write_bytes(const char* path, const uint8_t* b, size_t n)
{
    FILE* f = fopen(path, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(b, 1, n, f), n);
    assert_int_equal(fclose(f), 0);
}

/* Loading path into a must fail as FORMAT or IO, naming the file, with a unchanged. */
static void assert_refused(dynem_acquirer* a, const char* path, const char* field)
{
    uint64_t h = acquirer_hash(a);
    dynem_status st = dynem_acquirer_load(a, path);
    if (st != DYNEM_ERROR_FORMAT && st != DYNEM_ERROR_IO) print_error("status %d: %s\n", st, dynem_last_error());
    assert_true(st == DYNEM_ERROR_FORMAT || st == DYNEM_ERROR_IO);
    assert_non_null(strstr(dynem_last_error(), path));
    if (field && !strstr(dynem_last_error(), field)) print_error("expected '%s' in: %s\n", field, dynem_last_error());
    if (field) assert_non_null(strstr(dynem_last_error(), field));
    assert_true(acquirer_hash(a) == h);
}

/* ------------------------------------------------------------------ round trip */

static void test_round_trip_and_continuation(void** state)
{
    (void)state;
    dynem_acquirer* a = acquirer_new(EMW, EMH);
    feed(a, 0, HALF, NULL);
    dynem_em_view v;
    dynem_acquirer_em(a, &v);
    assert_true(v.known_count > 1000); /* a real EM, not an empty one */
    dynem__acquirer_state sa;
    dynem__acquirer_get_state(a, &sa);
    int identity = 1;
    for (int i = 0; i < 16; ++i) identity &= sa.M[i] == (i % 5 == 0);
    assert_false(identity); /* the correction has been estimated: it must travel */
    const char* path = scratch("state.exr");
    assert_int_equal(dynem_acquirer_save(a, path), DYNEM_OK);

    /* another origin and EM before the load: everything must be replaced */
    dynem_acquirer* b = acquirer_new(EMW, EMH);
    const float elsewhere[3] = {0.5f, 1, -0.25f};
    assert_int_equal(dynem_acquirer_set_origin(b, elsewhere), DYNEM_OK);
    feed(b, 12, 14, NULL);
    assert_int_equal(dynem_acquirer_load(b, path), DYNEM_OK);
    assert_same_em(a, b);
    dynem__acquirer_state sb;
    dynem__acquirer_get_state(b, &sb);
    assert_memory_equal(sa.M, sb.M, sizeof sa.M);
    assert_memory_equal(sa.Minv, sb.Minv, sizeof sa.Minv);
    assert_int_equal(sa.frames, sb.frames);
    assert_int_equal(sa.frames, HALF);
    assert_int_equal(sa.have_prev_device, sb.have_prev_device);
    assert_memory_equal(sa.prev_device, sb.prev_device, sizeof sa.prev_device);
    dynem_colour_correction ca, cb;
    dynem_acquirer_correction(a, &ca), dynem_acquirer_correction(b, &cb);
    assert_memory_equal(&ca, &cb, sizeof ca);
    const uint32_t* texels;
    uint32_t n_changed = 1;
    assert_int_equal(dynem_acquirer_changed_texels(b, &texels, &n_changed), DYNEM_OK);
    assert_int_equal(n_changed, 0); /* a projector must project the loaded EM in full */

    /* the file is an EM file too */
    int w, h;
    float *col, *dep, org[3];
    uint8_t* known;
    assert_int_equal(dynem_em_read_exr(context, path, &w, &h, &col, &dep, &known, org), DYNEM_OK);
    assert_int_equal(w, EMW);
    assert_int_equal(h, EMH);
    assert_memory_equal(col, v.colour, (size_t)w * h * 12);
    assert_memory_equal(dep, v.depth, (size_t)w * h * 4);
    assert_memory_equal(known, v.known, (size_t)w * h);
    assert_memory_equal(org, v.origin, sizeof org);
    dynem_em_free(col), dynem_em_free(dep), dynem_em_free(known);

    /* the same next frames: the same EM and stats, frame by frame */
    int accepted = 0;
    for (int i = HALF; i < FRAMES; ++i) {
        dynem_frame_stats s1, s2;
        feed(a, i, i + 1, &s1);
        feed(b, i, i + 1, &s2);
        assert_same_stats(&s1, &s2);
        assert_same_em(a, b);
        accepted += s1.accepted;
    }
    assert_true(accepted >= (FRAMES - HALF) / 2); /* the continuation did write the EM */
    assert_true(acquirer_hash(a) == acquirer_hash(b));
    dynem_acquirer_destroy(a);
    dynem_acquirer_destroy(b);
}

/* A state file larger than the writer's 4 MB runs (1024 × 512: 10.5 MB, so several runs
 * and their write-back), every float bit pattern the contract allows (random colours and
 * depths, random known texels), back bit-exact through the loader and through OpenEXRCore's
 * own decoder (dynem_em_read_exr). */
static void test_large_round_trip(void** state)
{
    (void)state;
    enum { LW = 1024, LH = 512, LN = LW * LH };
    float* colour = malloc(sizeof(float) * 3 * LN);
    float* depth = malloc(sizeof(float) * LN);
    uint8_t* known = malloc(LN);
    assert_non_null(colour), assert_non_null(depth), assert_non_null(known);
    uint32_t x = 12345;
    for (int i = 0; i < LN; ++i) {
        x = x * 1664525u + 1013904223u;
        known[i] = (x >> 28) < 11; /* about 70 % */
        for (int c = 0; c < 3; ++c) {
            x = x * 1664525u + 1013904223u;
            colour[3 * i + c] = known[i] ? (float)(x >> 8) * 0x1p-20f : 0; /* 0 .. 16, all mantissa bits */
        }
        x = x * 1664525u + 1013904223u;
        depth[i] = known[i] ? 0.05f + (float)(x >> 8) * 0x1p-22f : 0;
    }
    const dynem_em_view em = {LW, LH, colour, depth, known, {0.25f, 1.5f, -2}, 0};
    dynem_acquirer* a = acquirer_new(LW, LH);
    dynem_acquirer* b = acquirer_new(LW, LH);
    assert_int_equal(dynem_acquirer_set_em(a, &em), DYNEM_OK);
    const char* path = scratch("large.exr");
    assert_int_equal(dynem_acquirer_save(a, path), DYNEM_OK);
    assert_int_equal(dynem_acquirer_load(b, path), DYNEM_OK);
    assert_same_em(a, b);
    dynem_em_view v;
    dynem_acquirer_em(b, &v);
    assert_memory_equal(v.colour, colour, sizeof(float) * 3 * LN);
    assert_memory_equal(v.depth, depth, sizeof(float) * LN);
    int w, h;
    float *col, *dep, org[3];
    uint8_t* kn;
    assert_int_equal(dynem_em_read_exr(context, path, &w, &h, &col, &dep, &kn, org), DYNEM_OK);
    assert_int_equal(w, LW);
    assert_int_equal(h, LH);
    assert_memory_equal(col, colour, sizeof(float) * 3 * LN);
    assert_memory_equal(dep, depth, sizeof(float) * LN);
    for (int i = 0; i < LN; ++i) assert_int_equal(kn[i] != 0, known[i]);
    assert_memory_equal(org, em.origin, sizeof org);
    dynem_em_free(col), dynem_em_free(dep), dynem_em_free(kn);
    dynem_acquirer_destroy(a);
    dynem_acquirer_destroy(b);
    free(colour), free(depth), free(known);
}

/* A fresh acquirer (no frame yet: identity, no previous device) round-trips too. */
static void test_empty_acquirer_round_trip(void** state)
{
    (void)state;
    dynem_acquirer* a = acquirer_new(64, 32);
    dynem_acquirer* b = acquirer_new(64, 32);
    feed(b, 0, 3, NULL);
    const char* path = scratch("empty.exr");
    assert_int_equal(dynem_acquirer_save(a, path), DYNEM_OK);
    assert_int_equal(dynem_acquirer_load(b, path), DYNEM_OK);
    assert_true(acquirer_hash(a) == acquirer_hash(b));
    dynem_acquirer_destroy(a);
    dynem_acquirer_destroy(b);
}

/* ------------------------------------------------------------------ damaged files */

/* A small state file (SMALL_W × SMALL_H EM) and a victim acquirer holding another state
 * (also saved, to restore it after a corrupted file that loads). */
#define SMALL_W 32
#define SMALL_H 16
typedef struct small_case {
    dynem_acquirer* src;
    dynem_acquirer* victim;
    uint8_t* bytes;
    size_t size;
    const char* good;
    const char* bad;
    const char* victim_file;
} small_case;

static void small_case_make(small_case* k)
{
    k->src = acquirer_new(SMALL_W, SMALL_H);
    feed(k->src, 0, 6, NULL);
    k->victim = acquirer_new(SMALL_W, SMALL_H);
    feed(k->victim, 10, 13, NULL);
    k->good = scratch("small.exr");
    k->bad = scratch("damaged.exr");
    k->victim_file = scratch("victim.exr");
    assert_int_equal(dynem_acquirer_save(k->src, k->good), DYNEM_OK);
    assert_int_equal(dynem_acquirer_save(k->victim, k->victim_file), DYNEM_OK);
    k->bytes = file_bytes(k->good, &k->size);
}

static void small_case_free(small_case* k)
{
    free(k->bytes);
    dynem_acquirer_destroy(k->src);
    dynem_acquirer_destroy(k->victim);
}

static void test_every_truncation(void** state)
{
    (void)state;
    small_case k;
    small_case_make(&k);
    assert_true(k.size > 1000);
    for (size_t len = 0; len < k.size; ++len) {
        write_bytes(k.bad, k.bytes, len);
        assert_refused(k.victim, k.bad, NULL);
    }
    /* and the whole file loads */
    write_bytes(k.bad, k.bytes, k.size);
    assert_int_equal(dynem_acquirer_load(k.victim, k.bad), DYNEM_OK);
    assert_true(acquirer_hash(k.victim) == acquirer_hash(k.src));
    print_message("every truncation of a %zu-byte file refused\n", k.size);
    small_case_free(&k);
}

/* Corrupted bytes — every header byte with three patterns, every fifth pixel byte (all
 * four bytes of the floats, as 5 and 4 are coprime) inverted: refused with the victim
 * unchanged, or (state files are uncompressed: no checksum sees a changed colour)
 * loaded, and then the victim's EM passes every check load makes. Never a crash (the
 * suite runs under ASan). */
static void test_corrupt_bytes(void** state)
{
    (void)state;
    small_case k;
    small_case_make(&k);
    const uint64_t before = acquirer_hash(k.victim);
    uint8_t* b = malloc(k.size);
    assert_non_null(b);
    int refused = 0, loaded = 0;
    const uint8_t patterns[3] = {0xff, 0x01, 0x80};
    const size_t pixel_bytes = (size_t)SMALL_W * SMALL_H * 5 * 4, header = k.size - pixel_bytes;
    for (size_t off = 0; off < k.size; off += off < header ? 1 : 5)
        for (int p = 0; p < (off < header ? 3 : 1); ++p) {
            memcpy(b, k.bytes, k.size);
            b[off] ^= patterns[p];
            write_bytes(k.bad, b, k.size);
            dynem_status st = dynem_acquirer_load(k.victim, k.bad);
            if (st != DYNEM_OK) {
                assert_true(st == DYNEM_ERROR_FORMAT || st == DYNEM_ERROR_IO);
                assert_true(acquirer_hash(k.victim) == before);
                ++refused;
                continue;
            }
            ++loaded;
            dynem_em_view v;
            dynem_acquirer_em(k.victim, &v);
            uint32_t known = 0;
            for (int i = 0; i < v.width * v.height; ++i) {
                if (!v.known[i]) {
                    assert_true(v.depth[i] == 0 && v.colour[3 * i] == 0 && v.colour[3 * i + 1] == 0 &&
                                v.colour[3 * i + 2] == 0);
                    continue;
                }
                ++known;
                for (int c = 0; c < 3; ++c) assert_true(v.colour[3 * i + c] >= 0 && v.colour[3 * i + c] <= FLT_MAX);
                assert_true(v.depth[i] > 0 && v.depth[i] <= FLT_MAX);
            }
            assert_int_equal(known, v.known_count);
            dynem_colour_correction c;
            dynem_acquirer_correction(k.victim, &c);
            for (int i = 0; i < 12; ++i) assert_true(isfinite(c.matrix[i]) && isfinite(c.inverse[i]));
            /* back to the victim's own state for the next offset */
            assert_int_equal(dynem_acquirer_load(k.victim, k.victim_file), DYNEM_OK);
            assert_true(acquirer_hash(k.victim) == before);
        }
    print_message("%zu-byte file, %d corruptions: %d refused, %d loaded (valid)\n", k.size, refused + loaded, refused,
                  loaded);
    assert_true(refused > 0 && loaded > 0);
    free(b);
    small_case_free(&k);
}

/* The offset of the value of attribute `name` of `type` in the header (EXR: name\0
 * type\0 int32 size, value), or 0. */
static size_t attr_value_offset(const uint8_t* b, size_t n, const char* name, const char* type)
{
    size_t ln = strlen(name) + 1, lt = strlen(type) + 1;
    for (size_t i = 8; i + ln + lt + 4 <= n; ++i)
        if (!memcmp(b + i, name, ln) && !memcmp(b + i + ln, type, lt)) return i + ln + lt + 4;
    return 0;
}

static void put_i32(uint8_t* p, int32_t v) { memcpy(p, &v, 4); } /* EXR is little-endian, as x86 / ARM */

static void test_header_fields_refused(void** state)
{
    (void)state;
    small_case k;
    small_case_make(&k);
    uint8_t* b = malloc(k.size);
    assert_non_null(b);
    size_t off;

    /* other versions */
    const int32_t versions[3] = {0, 2, -1};
    for (int i = 0; i < 3; ++i) {
        memcpy(b, k.bytes, k.size);
        assert_true((off = attr_value_offset(b, k.size, "dynemStateVersion", "int")) > 0);
        put_i32(b + off, versions[i]);
        write_bytes(k.bad, b, k.size);
        assert_refused(k.victim, k.bad, "dynemStateVersion");
    }
    /* each state attribute missing (renamed: same length, so the file stays well-formed) */
    const char* attrs[] = {"dynemStateVersion", "dynemOrigin", "dynemCorrection", "dynemCorrectionInverse",
                           "dynemFrames", "dynemHavePrevDevice", "dynemPrevDevice"};
    const char* types[] = {"int", "v3f", "floatvector", "floatvector", "int", "int", "v3f"};
    for (int i = 0; i < 7; ++i) {
        memcpy(b, k.bytes, k.size);
        assert_true((off = attr_value_offset(b, k.size, attrs[i], types[i])) > 0);
        size_t name_at = off - 4 - strlen(types[i]) - 1 - strlen(attrs[i]) - 1;
        b[name_at] = 'x'; /* "xynem..." */
        write_bytes(k.bad, b, k.size);
        assert_refused(k.victim, k.bad, attrs[i]);
    }
    /* values the load range-checks */
    memcpy(b, k.bytes, k.size);
    assert_true((off = attr_value_offset(b, k.size, "dynemHavePrevDevice", "int")) > 0);
    put_i32(b + off, 2);
    write_bytes(k.bad, b, k.size);
    assert_refused(k.victim, k.bad, "dynemHavePrevDevice");
    const float bad_floats[2] = {NAN, INFINITY};
    for (int i = 0; i < 2; ++i) {
        memcpy(b, k.bytes, k.size);
        assert_true((off = attr_value_offset(b, k.size, "dynemOrigin", "v3f")) > 0);
        memcpy(b + off + 4, &bad_floats[i], 4);
        write_bytes(k.bad, b, k.size);
        assert_refused(k.victim, k.bad, "dynemOrigin");
        memcpy(b, k.bytes, k.size);
        assert_true((off = attr_value_offset(b, k.size, "dynemPrevDevice", "v3f")) > 0);
        memcpy(b + off + 8, &bad_floats[i], 4);
        write_bytes(k.bad, b, k.size);
        assert_refused(k.victim, k.bad, "dynemPrevDevice");
    }
    /* the frame counter is a uint32 in an int's bits: 2^32 − 1 goes through */
    memcpy(b, k.bytes, k.size);
    assert_true((off = attr_value_offset(b, k.size, "dynemFrames", "int")) > 0);
    put_i32(b + off, -1);
    write_bytes(k.bad, b, k.size);
    assert_int_equal(dynem_acquirer_load(k.victim, k.bad), DYNEM_OK);
    dynem__acquirer_state st;
    dynem__acquirer_get_state(k.victim, &st);
    assert_int_equal(st.frames, UINT32_MAX);
    free(b);
    small_case_free(&k);
}

/* States the acquirer never makes, saved through the normal path, then refused. */
static void save_state_and_expect_refusal(const small_case* k, const dynem__acquirer_state* st, const char* field)
{
    dynem_acquirer* a = acquirer_new(SMALL_W, SMALL_H);
    feed(a, 0, 6, NULL);
    dynem__acquirer_set_state(a, st);
    assert_int_equal(dynem_acquirer_save(a, k->bad), DYNEM_OK);
    assert_refused(k->victim, k->bad, field);
    dynem_acquirer_destroy(a);
}

static void test_bad_correction_refused(void** state)
{
    (void)state;
    small_case k;
    small_case_make(&k);
    dynem__acquirer_state good;
    dynem__acquirer_get_state(k.src, &good);
    dynem__acquirer_state st = good;
    st.M[5] = NAN;
    save_state_and_expect_refusal(&k, &st, "dynemCorrection");
    st = good;
    st.Minv[12] = INFINITY;
    save_state_and_expect_refusal(&k, &st, "dynemCorrectionInverse");
    /* singular: a zero gain */
    st = good;
    st.M[0] = st.M[1] = st.M[2] = 0;
    save_state_and_expect_refusal(&k, &st, "singular");
    /* invertible, but Minv is not its inverse */
    st = good;
    st.Minv[0] *= 1.01f;
    save_state_and_expect_refusal(&k, &st, "dynemCorrectionInverse");
    /* not affine */
    st = good;
    st.M[3] = 0.5f;
    save_state_and_expect_refusal(&k, &st, "dynemCorrection");
    small_case_free(&k);
}

/* Texel values: written into a source acquirer's own buffers (the view's pointers are
 * its memory), which save writes as they are. */
static void test_bad_texels_refused(void** state)
{
    (void)state;
    small_case k;
    small_case_make(&k);
    for (int kind = 0; kind < 4; ++kind) {
        dynem_acquirer* a = acquirer_new(SMALL_W, SMALL_H);
        feed(a, 0, 6, NULL);
        dynem_em_view v;
        dynem_acquirer_em(a, &v);
        int known_i = -1, unknown_i = -1;
        for (int i = 0; i < v.width * v.height; ++i) {
            if (v.known[i] && known_i < 0) known_i = i;
            if (!v.known[i] && unknown_i < 0) unknown_i = i;
        }
        assert_true(known_i >= 0 && unknown_i >= 0);
        float* colour = (float*)v.colour;
        float* depth = (float*)v.depth;
        const char* field = NULL;
        if (kind == 0) depth[known_i] = -0.5f, field = "Z";
        if (kind == 1) depth[known_i] = NAN, field = "Z";
        if (kind == 2) colour[3 * known_i + 1] = -1e-3f, field = "R, G, B";
        if (kind == 3) colour[3 * unknown_i] = 0.25f, field = "unknown texel";
        assert_int_equal(dynem_acquirer_save(a, k.bad), DYNEM_OK);
        assert_refused(k.victim, k.bad, field);
        dynem_acquirer_destroy(a);
    }
    small_case_free(&k);
}

static void test_wrong_files_refused(void** state)
{
    (void)state;
    small_case k;
    small_case_make(&k);
    /* another EM size */
    dynem_acquirer* big = acquirer_new(2 * SMALL_W, 2 * SMALL_H);
    feed(big, 0, 2, NULL);
    assert_int_equal(dynem_acquirer_save(big, k.bad), DYNEM_OK);
    assert_refused(k.victim, k.bad, "dataWindow");
    dynem_acquirer_destroy(big);
    /* an EM file without state */
    dynem_em_view v;
    dynem_acquirer_em(k.src, &v);
    assert_int_equal(dynem_em_write_exr(context, k.bad, &v), DYNEM_OK);
    assert_refused(k.victim, k.bad, "dynemStateVersion");
    /* not an EXR, no file, a directory */
    write_bytes(k.bad, (const uint8_t*)"not an exr file\n", 16);
    assert_refused(k.victim, k.bad, NULL);
    assert_refused(k.victim, scratch("absent.exr"), NULL);
    assert_refused(k.victim, dir, NULL);
    /* NULLs */
    assert_int_equal(dynem_acquirer_load(NULL, k.good), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_acquirer_load(k.victim, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_acquirer_save(NULL, k.good), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_acquirer_save(k.src, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_acquirer_save(k.src, ""), DYNEM_ERROR_INVALID_ARGUMENT);
    small_case_free(&k);
}

/* ------------------------------------------------------------------ atomic saves */

static int entries(const char* d)
{
    int n = 0;
    DIR* h = opendir(d);
    for (struct dirent* e; h && (e = readdir(h));) n += strcmp(e->d_name, ".") && strcmp(e->d_name, "..");
    if (h) closedir(h);
    return n;
}

static void test_atomic_save(void** state)
{
    (void)state;
    char sub[256];
    snprintf(sub, sizeof sub, "%s/atomic", dir);
    assert_int_equal(mkdir(sub, 0755), 0);
    char path[300];
    snprintf(path, sizeof path, "%s/state.exr", sub);
    dynem_acquirer* a = acquirer_new(64, 32);
    feed(a, 0, 6, NULL);
    /* a directory that does not exist: IO, and nothing created */
    char missing[300];
    snprintf(missing, sizeof missing, "%s/no-such-dir/state.exr", sub);
    assert_int_equal(dynem_acquirer_save(a, missing), DYNEM_ERROR_IO);
    assert_non_null(strstr(dynem_last_error(), missing));
    struct stat st;
    assert_int_not_equal(stat(missing, &st), 0);
    assert_int_equal(entries(sub), 0);

    assert_int_equal(dynem_acquirer_save(a, path), DYNEM_OK);
    assert_int_equal(entries(sub), 1); /* no temporary left */
    assert_int_equal(stat(path, &st), 0);
    assert_int_equal(st.st_mode & 0777, 0644);
    size_t n1;
    uint8_t* old = file_bytes(path, &n1);

    /* a save that fails while writing (the file size limit: root ignores permissions but
     * not RLIMIT_FSIZE) leaves the old file as it was and no temporary */
    feed(a, 6, 10, NULL);
    struct rlimit saved, small = {.rlim_cur = 2048};
    assert_int_equal(getrlimit(RLIMIT_FSIZE, &saved), 0);
    small.rlim_max = saved.rlim_max;
    void (*prev)(int) = signal(SIGXFSZ, SIG_IGN);
    assert_int_equal(setrlimit(RLIMIT_FSIZE, &small), 0);
    dynem_status s = dynem_acquirer_save(a, path);
    assert_int_equal(setrlimit(RLIMIT_FSIZE, &saved), 0);
    signal(SIGXFSZ, prev);
    assert_int_equal(s, DYNEM_ERROR_IO);
    assert_non_null(strstr(dynem_last_error(), path));
    assert_int_equal(entries(sub), 1);
    size_t n2;
    uint8_t* now = file_bytes(path, &n2);
    assert_int_equal(n1, n2);
    assert_memory_equal(old, now, n1);
    free(now);

    /* rename onto a directory fails: the temporary goes too */
    char target_dir[300];
    snprintf(target_dir, sizeof target_dir, "%s/a-directory", sub);
    assert_int_equal(mkdir(target_dir, 0755), 0);
    char inside[340];
    snprintf(inside, sizeof inside, "%s/keep", target_dir);
    write_bytes(inside, (const uint8_t*)"x", 1);
    assert_int_equal(dynem_acquirer_save(a, target_dir), DYNEM_ERROR_IO);
    assert_int_equal(entries(sub), 2);

    /* and a successful save replaces the file with the new state */
    assert_int_equal(dynem_acquirer_save(a, path), DYNEM_OK);
    assert_int_equal(entries(sub), 2);
    now = file_bytes(path, &n2);
    assert_true(n1 != n2 || memcmp(old, now, n1));
    dynem_acquirer* b = acquirer_new(64, 32);
    assert_int_equal(dynem_acquirer_load(b, path), DYNEM_OK);
    assert_true(acquirer_hash(a) == acquirer_hash(b));
    free(old), free(now);
    dynem_acquirer_destroy(a);
    dynem_acquirer_destroy(b);
}

/* ------------------------------------------------------------------ sessions */

static dynem_session* session_new_up(const float up[3])
{
    dynem_session_desc d = {.struct_size = sizeof d, .bands = BANDS, .synchronous = 1};
    if (up) memcpy(d.up, up, sizeof d.up);
    d.acquirer = (dynem_acquirer_desc){.struct_size = sizeof d.acquirer, .depth_width = DW, .depth_height = DH,
                                       .em_width = EMW, .em_height = EMH};
    dynem__synth_origin(synth, d.acquirer.origin);
    dynem_session* s = NULL;
    assert_int_equal(dynem_session_create(context, &d, &s), DYNEM_OK);
    return s;
}

static dynem_session* session_new(void) { return session_new_up(NULL); }

static void session_feed(dynem_session* s, int from, int to)
{
    for (int i = from; i < to; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame d;
        dynem__synth_colour_desc(synth, &frames[i], &c);
        dynem__synth_depth_desc(&frames[i], &d);
        assert_int_equal(dynem_session_push_colour(s, &c), DYNEM_OK);
        assert_int_equal(dynem_session_push_depth(s, &d), DYNEM_OK);
    }
}

static void assert_lighting_close(const dynem_session* a, const dynem_session* b)
{
    dynem_session_lighting la = {.struct_size = sizeof la}, lb = {.struct_size = sizeof lb};
    assert_int_equal(dynem_session_lighting_get(a, &la), DYNEM_OK);
    assert_int_equal(dynem_session_lighting_get(b, &lb), DYNEM_OK);
    double scale = 0, worst = 0;
    for (int i = 0; i < BANDS * BANDS; ++i)
        for (int c = 0; c < 3; ++c) scale = fmax(scale, fabs(la.sh[i][c]));
    for (int i = 0; i < BANDS * BANDS; ++i)
        for (int c = 0; c < 3; ++c) worst = fmax(worst, fabs((double)la.sh[i][c] - lb.sh[i][c]));
    assert_true(scale > 0);
    if (!(worst <= 1e-6 * scale)) print_error("SH differ by %g (scale %g)\n", worst, scale);
    assert_true(worst <= 1e-6 * scale);
    assert_memory_equal(&la.correction, &lb.correction, sizeof la.correction);
    assert_int_equal(la.frame_index, lb.frame_index);
}

static void test_session_save_load(void** state)
{
    (void)state;
    dynem_session* a = session_new();
    session_feed(a, 0, HALF);
    const char* path = scratch("session.exr");
    assert_int_equal(dynem_session_save(a, path), DYNEM_OK);
    dynem_session* b = session_new();
    session_feed(b, 12, 13); /* some other state first */
    assert_int_equal(dynem_session_load(b, path), DYNEM_OK);
    assert_same_em(dynem_session_acquirer(a), dynem_session_acquirer(b));
    dynem_session_lighting lb = {.struct_size = sizeof lb};
    assert_int_equal(dynem_session_lighting_get(b, &lb), DYNEM_OK); /* lighting right after the load */
    for (int i = HALF; i < FRAMES; ++i) {
        session_feed(a, i, i + 1);
        session_feed(b, i, i + 1);
        assert_same_em(dynem_session_acquirer(a), dynem_session_acquirer(b));
        assert_lighting_close(a, b);
    }
    /* a refused load leaves the session's lighting as it was */
    dynem_session_lighting before = {.struct_size = sizeof before}, after = {.struct_size = sizeof after};
    assert_int_equal(dynem_session_lighting_get(b, &before), DYNEM_OK);
    assert_int_equal(dynem_session_load(b, scratch("absent.exr")), DYNEM_ERROR_IO);
    assert_int_equal(dynem_session_lighting_get(b, &after), DYNEM_OK);
    assert_memory_equal(before.sh, after.sh, sizeof before.sh);
    dynem_session_destroy(a);
    dynem_session_destroy(b);
}

/* The file records the session's up (its EM is in that up's aligned frame): a session
 * with another up refuses it, unchanged; one with the same up (any length) takes it; a
 * plain acquirer file counts as +Y. */
static void test_session_up_recorded(void** state)
{
    (void)state;
    const float down[3] = {0, -1, 0}, down2[3] = {0, -2, 0}, tilted[3] = {1e-5f, -1, 0};
    dynem_session* a = session_new_up(down);
    session_feed(a, 0, HALF);
    const char* path = scratch("session_down.exr");
    assert_int_equal(dynem_session_save(a, path), DYNEM_OK);
    float up[3] = {9, 9, 9};
    assert_int_equal(dynem_session_state_up(path, up), DYNEM_OK);
    assert_true(up[0] == 0 && up[1] == -1 && up[2] == 0);

    const float* refusing[2] = {NULL, tilted};
    for (int i = 0; i < 2; ++i) {
        dynem_session* b = session_new_up(refusing[i]);
        session_feed(b, 12, 13);
        uint64_t before = acquirer_hash(dynem_session_acquirer(b));
        assert_int_equal(dynem_session_load(b, path), DYNEM_ERROR_INVALID_ARGUMENT);
        const char* msg = dynem_last_error();
        assert_non_null(strstr(msg, "(0, -1, 0)"));
        assert_non_null(strstr(msg, i ? "(1e-05, -1, 0)" : "(0, 1, 0)"));
        assert_true(acquirer_hash(dynem_session_acquirer(b)) == before);
        dynem_session_destroy(b);
    }
    dynem_session* c = session_new_up(down2);
    assert_int_equal(dynem_session_load(c, path), DYNEM_OK);
    assert_same_em(dynem_session_acquirer(a), dynem_session_acquirer(c));
    dynem_session_destroy(c);

    /* without the attribute: +Y */
    const char* plain = scratch("acquirer_plain.exr");
    assert_int_equal(dynem_acquirer_save(dynem_session_acquirer(a), plain), DYNEM_OK);
    assert_int_equal(dynem_session_state_up(plain, up), DYNEM_OK);
    assert_true(up[0] == 0 && up[1] == 1 && up[2] == 0);
    assert_int_equal(dynem_session_load(a, plain), DYNEM_ERROR_INVALID_ARGUMENT);
    dynem_session* d = session_new();
    assert_int_equal(dynem_session_load(d, plain), DYNEM_OK);
    dynem_session_destroy(d);
    /* not a state file: refused, up untouched */
    up[0] = 7;
    assert_int_equal(dynem_session_state_up(scratch("absent.exr"), up), DYNEM_ERROR_IO);
    assert_true(up[0] == 7);
    dynem_session_destroy(a);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_round_trip_and_continuation),
        cmocka_unit_test(test_empty_acquirer_round_trip),
        cmocka_unit_test(test_large_round_trip),
        cmocka_unit_test(test_every_truncation),
        cmocka_unit_test(test_corrupt_bytes),
        cmocka_unit_test(test_header_fields_refused),
        cmocka_unit_test(test_bad_correction_refused),
        cmocka_unit_test(test_bad_texels_refused),
        cmocka_unit_test(test_wrong_files_refused),
        cmocka_unit_test(test_atomic_save),
        cmocka_unit_test(test_session_save_load),
        cmocka_unit_test(test_session_up_recorded),
    };
    return cmocka_run_group_tests_name("acquirer state files", tests, group_setup, group_teardown);
}
