/* bench_em_file.c — acquirer state files (dynem_acquirer_save / _load, plugin/em_file.c)
 * at 2000×1000 (issue 16: goal ≤ 50 ms each).
 *
 * The EM: the synthetic room's sweep (tests/support/synth.c, seed 1, the first FRAMES
 * frames: one yaw turn at ±65° pitch) through an acquirer at the object site, as
 * bench_translate.c builds it (set-up, not timed).
 *
 * em.save: median ms of dynem_acquirer_save (temporary file, fsync, rename, directory
 *   fsync) into a directory under $TMPDIR (or /tmp); param file_bytes; siblings
 *   em.save.alternating and em.save.disk_floor (errors: its parts), 7 runs each in
 *   turn: the same bytes written with plain pwrite, fsync, rename and directory fsync,
 *   the least any atomic save of them costs on this disk.
 * em.load: median ms of dynem_acquirer_load of that file into a second acquirer (read,
 *   every check, apply); error bit_exact (1 = EM and correction equal the saved ones).
 * em.codecs: the same file written with each lossless OpenEXR compression (NONE, RLE,
 *   ZIPS, ZIP at its default level and at level 1, PIZ), each then loaded by
 *   dynem_acquirer_load: write ms, load ms, size, bit-exactness. Table in
 *   bench/results/em_file.md. The library writes one codec only, so these files are
 *   written here with OpenEXRCore (the library's own dependency, linked to the CLI for
 *   this entry) in the layout em_file.c writes (the same channels and attributes); the NONE row's
 *   size (the library's codec) equals em.save's file when the layouts agree (checked:
 *   param layout_matches). */
#include "bench.h"
#include "bench_results.h"
#include "dynem/acquire.h"
#include "synth.h"

#include <OpenEXR/openexr.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

enum { EM_W = 2000, EM_H = 1000, FRAMES = 120, CODEC_REPS = 5 };

/* ---- the EM */

static dynem_acquirer* acquirer_new(dynem_context* ctx, const float origin[3])
{
    dynem_acquirer_desc d = {.struct_size = sizeof d, .em_width = EM_W, .em_height = EM_H};
    memcpy(d.origin, origin, sizeof d.origin);
    dynem_acquirer* a = NULL;
    return dynem_acquirer_create(ctx, &d, &a) == DYNEM_OK ? a : NULL;
}

/* The sweep's first FRAMES frames into a; the last depth pose's position into device. */
static int acquire(dynem__synth* s, dynem_acquirer* a, float device[3])
{
    dynem__synth_frame f;
    if (!dynem__synth_frame_alloc(s, &f)) return 0;
    for (int i = 0; i < FRAMES; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame df;
        dynem__synth_render(s, i, &f);
        dynem__synth_colour_desc(s, &f, &c);
        dynem__synth_depth_desc(&f, &df);
        dynem_acquirer_submit_colour(a, &c);
        dynem_acquirer_submit_depth(a, &df);
        memcpy(device, &df.camera.pose[12], 3 * sizeof(float));
    }
    dynem__synth_frame_free(&f);
    return 1;
}

/* The EM and correction of a and b are the same bits. */
static int same_state(const dynem_acquirer* a, const dynem_acquirer* b)
{
    dynem_em_view u, v;
    dynem_colour_correction cu, cv;
    dynem_acquirer_em(a, &u), dynem_acquirer_em(b, &v);
    dynem_acquirer_correction(a, &cu), dynem_acquirer_correction(b, &cv);
    size_t n = (size_t)u.width * u.height;
    return u.width == v.width && u.height == v.height && !memcmp(u.colour, v.colour, n * 12) &&
           !memcmp(u.depth, v.depth, n * 4) && !memcmp(u.known, v.known, n) && !memcmp(u.origin, v.origin, 12) &&
           !memcmp(&cu, &cv, sizeof cu);
}

static long file_size(const char* path)
{
    struct stat st;
    return stat(path, &st) ? -1 : (long)st.st_size;
}

/* ---- the disk's floor: the bytes of a saved file written as plainly as the disk allows */

typedef struct floor_parts {
    double write_ms, fsync_ms, rename_ms, dirsync_ms, total_ms;
    double release_ms; /* the replaced file's last close (its blocks freed): not in total */
} floor_parts;

/* The bytes of a saved file (buf) written to a temporary in dir with 4 MB pwrites, fsync,
 * renamed over dir/floor.bin (which exists after the first call, as a state file does
 * when it is saved again), the directory fsynced: what any atomic save of these bytes
 * costs on this disk. The replaced file is held open across the rename so that freeing
 * its blocks, which dynem_acquirer_save's rename() does, is timed apart (the last close).
 * False on an I/O error. */
static int disk_floor(const char* dir, const uint8_t* buf, size_t n, floor_parts* out)
{
    char tmp[320], dst[320];
    snprintf(tmp, sizeof tmp, "%s/floor.tmp", dir), snprintf(dst, sizeof dst, "%s/floor.bin", dir);
    const double t0 = dynem_bench_now_ms();
    int fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd < 0) return 0;
    int ok = 1;
    for (size_t done = 0; done < n && ok;) {
        const size_t k = n - done < (4u << 20) ? n - done : (4u << 20);
        const ssize_t w = pwrite(fd, buf + done, k, (off_t)done);
        ok = w > 0, done += ok ? (size_t)w : 0;
    }
    const double t1 = dynem_bench_now_ms();
    ok &= fsync(fd) == 0;
    const double t2 = dynem_bench_now_ms();
    const int replaced = open(dst, O_PATH | O_NOFOLLOW);
    ok &= close(fd) == 0 && rename(tmp, dst) == 0;
    const double t3 = dynem_bench_now_ms();
    const int d = open(dir, O_RDONLY | O_DIRECTORY);
    ok &= d >= 0 && fsync(d) == 0;
    if (d >= 0) close(d);
    const double t4 = dynem_bench_now_ms();
    if (replaced >= 0) close(replaced);
    *out = (floor_parts){t1 - t0, t2 - t1, t3 - t2, t4 - t3, t4 - t0, dynem_bench_now_ms() - t4};
    return ok;
}

static uint8_t* read_all(const char* path, size_t* n)
{
    const long size = file_size(path);
    FILE* f = size > 0 ? fopen(path, "rb") : NULL;
    uint8_t* buf = f ? malloc((size_t)size) : NULL;
    *n = buf && fread(buf, 1, (size_t)size, f) == (size_t)size ? (size_t)size : 0;
    if (f) fclose(f);
    if (!*n) free(buf), buf = NULL;
    return buf;
}

/* ---- OpenEXRCore: the calls write_codec makes, in one table */

#define EXR_FUNCTIONS(X)                                                                                          \
    X(exr_start_write) X(exr_add_part) X(exr_initialize_required_attr_simple) X(exr_set_zip_compression_level)  \
    X(exr_add_channel) X(exr_attr_set_v3f) X(exr_attr_set_int) X(exr_attr_set_float_vector) X(exr_write_header) \
    X(exr_get_scanlines_per_chunk) X(exr_write_scanline_chunk_info) X(exr_encoding_initialize)                  \
    X(exr_encoding_update) X(exr_encoding_choose_default_routines) X(exr_encoding_run) X(exr_encoding_destroy)  \
    X(exr_finish)

static struct {
#define X(name) __typeof__(name)* name;
    EXR_FUNCTIONS(X)
#undef X
} exr;

static int exr_resolve(void)
{
    int ok = 1;
#define X(name) ok &= (exr.name = name) != NULL;
    EXR_FUNCTIONS(X)
#undef X
    return ok;
}

/* What a state file holds besides the EM (dynem/acquire.h: save), from the public API. */
typedef struct saved_state {
    float M[16], Minv[16];
    int32_t frames;
    float device[3];
} saved_state;

static void affine_4x4(const float m[12], float out[16])
{
    memset(out, 0, 16 * sizeof *out);
    out[15] = 1;
    for (int c = 0; c < 4; ++c)
        for (int r = 0; r < 3; ++r) out[c * 4 + r] = m[c * 3 + r];
}

/* The state file em_file.c writes, with the given compression (zip_level < 0: default). */
static int write_codec(const char* path, const dynem_em_view* em, const saved_state* st, exr_compression_t comp,
                       int zip_level)
{
    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    exr_context_t f = NULL;
    if (exr.exr_start_write(&f, path, EXR_WRITE_FILE_DIRECTLY, &init)) return 0;
    const int W = em->width, H = em->height;
    int part = 0;
    exr_result_t rv = exr.exr_add_part(f, "em", EXR_STORAGE_SCANLINE, &part);
    if (!rv) rv = exr.exr_initialize_required_attr_simple(f, part, W, H, comp);
    if (!rv && zip_level >= 0) rv = exr.exr_set_zip_compression_level(f, part, zip_level);
    const char* names[] = {"A", "B", "G", "R", "Z"};
    for (int c = 0; c < 5 && !rv; ++c)
        rv = exr.exr_add_channel(f, part, names[c], EXR_PIXEL_FLOAT, EXR_PERCEPTUALLY_LINEAR, 1, 1);
    exr_attr_v3f_t o = {.x = em->origin[0], .y = em->origin[1], .z = em->origin[2]};
    exr_attr_v3f_t dev = {.x = st->device[0], .y = st->device[1], .z = st->device[2]};
    if (!rv) rv = exr.exr_attr_set_v3f(f, part, "dynemOrigin", &o);
    if (!rv) rv = exr.exr_attr_set_int(f, part, "dynemStateVersion", 1);
    if (!rv) rv = exr.exr_attr_set_float_vector(f, part, "dynemCorrection", 16, st->M);
    if (!rv) rv = exr.exr_attr_set_float_vector(f, part, "dynemCorrectionInverse", 16, st->Minv);
    if (!rv) rv = exr.exr_attr_set_int(f, part, "dynemFrames", st->frames);
    if (!rv) rv = exr.exr_attr_set_int(f, part, "dynemHavePrevDevice", 1);
    if (!rv) rv = exr.exr_attr_set_v3f(f, part, "dynemPrevDevice", &dev);
    if (!rv) rv = exr.exr_write_header(f);
    int32_t lpc = 1;
    if (!rv) rv = exr.exr_get_scanlines_per_chunk(f, part, &lpc);
    float* alpha = rv ? NULL : malloc((size_t)W * lpc * sizeof(float));
    if (!alpha) rv = EXR_ERR_OUT_OF_MEMORY;
    exr_encode_pipeline_t enc = EXR_ENCODE_PIPELINE_INITIALIZER;
    int enc_init = 0;
    for (int y = 0; y < H && !rv; y += lpc) {
        exr_chunk_info_t ci;
        if ((rv = exr.exr_write_scanline_chunk_info(f, part, y, &ci))) break;
        rv = enc_init ? exr.exr_encoding_update(f, part, &ci, &enc) : exr.exr_encoding_initialize(f, part, &ci, &enc);
        if (rv) break;
        size_t row0 = (size_t)ci.start_y * W;
        for (size_t i = 0; i < (size_t)ci.height * W; ++i) alpha[i] = em->known[row0 + i] ? 1.f : 0.f;
        for (int c = 0; c < enc.channel_count; ++c) {
            exr_coding_channel_info_t* ch = &enc.channels[c];
            int k = strchr("RGB", ch->channel_name[0]) ? (int)(strchr("RGB", ch->channel_name[0]) - "RGB") : -1;
            ch->encode_from_ptr = ch->channel_name[0] == 'A' ? (const uint8_t*)alpha
                                  : k >= 0                  ? (const uint8_t*)(em->colour + row0 * 3 + k)
                                                            : (const uint8_t*)(em->depth + row0);
            ch->user_pixel_stride = k >= 0 ? 12 : 4;
            ch->user_line_stride = ch->user_pixel_stride * W;
            ch->user_data_type = EXR_PIXEL_FLOAT;
            ch->user_bytes_per_element = 4;
        }
        if (!enc_init) {
            enc_init = 1;
            if ((rv = exr.exr_encoding_choose_default_routines(f, part, &enc))) break;
        }
        rv = exr.exr_encoding_run(f, part, &enc);
    }
    if (enc_init) exr.exr_encoding_destroy(f, &enc);
    free(alpha);
    exr_result_t fin = exr.exr_finish(&f);
    return !rv && !fin;
}

/* ---- entries */

typedef struct fixture {
    dynem_context* ctx;
    dynem__synth* s;
    dynem_acquirer* src;
    dynem_acquirer* dst;
    float device[3];
    char dir[256], path[300];
} fixture;

static int fixture_make(fixture* x)
{
    memset(x, 0, sizeof *x);
    dynem__synth_desc sd = {.seed = 1, .frames = 240};
    float origin[3];
    const char* t = getenv("TMPDIR");
    snprintf(x->dir, sizeof x->dir, "%s/dynem-bench-em-XXXXXX", t && *t ? t : "/tmp");
    if (dynem_context_create(NULL, &x->ctx) != DYNEM_OK || !(x->s = dynem__synth_create(&sd)) || !mkdtemp(x->dir))
        return 0;
    dynem__synth_origin(x->s, origin);
    snprintf(x->path, sizeof x->path, "%s/state.exr", x->dir);
    x->src = acquirer_new(x->ctx, origin);
    x->dst = acquirer_new(x->ctx, origin);
    return x->src && x->dst && acquire(x->s, x->src, x->device);
}

static void fixture_free(fixture* x)
{
    char codec_file[320];
    snprintf(codec_file, sizeof codec_file, "%s/codec.exr", x->dir); /* em.codecs' */
    unlink(x->path), unlink(codec_file);
    if (x->dir[0]) rmdir(x->dir);
    dynem_acquirer_destroy(x->src);
    dynem_acquirer_destroy(x->dst);
    if (x->s) dynem__synth_destroy(x->s);
    dynem_context_destroy(x->ctx);
}

static fixture shared;
static int shared_state; /* 0 = not made, 1 = ready, -1 = failed */

static fixture* get_fixture(dynem_bench* b)
{
    if (!shared_state) shared_state = fixture_make(&shared) ? 1 : -1;
    if (shared_state < 0) dynem_bench_skip(b, "could not build the EM or a temporary directory");
    return shared_state > 0 ? &shared : NULL;
}

__attribute__((destructor)) static void release_fixture(void)
{
    if (shared_state) fixture_free(&shared);
}

/* Medians of `reps` saves and floors, alternating (so that the machine's load and the
 * disk's state hit both alike). */
static int save_against_floor(fixture* x, int reps, double* save_ms, floor_parts* fl)
{
    size_t n;
    if (dynem_acquirer_save(x->src, x->path) != DYNEM_OK) return 0;
    uint8_t* buf = read_all(x->path, &n);
    if (!buf) return 0;
    double s[16], p[6][16];
    int ok = disk_floor(x->dir, buf, n, fl); /* floor.bin exists from here on */
    for (int r = 0; r < reps && ok; ++r) {
        const double t0 = dynem_bench_now_ms();
        ok &= dynem_acquirer_save(x->src, x->path) == DYNEM_OK;
        s[r] = dynem_bench_now_ms() - t0;
        ok &= disk_floor(x->dir, buf, n, fl);
        p[0][r] = fl->write_ms, p[1][r] = fl->fsync_ms, p[2][r] = fl->rename_ms, p[3][r] = fl->dirsync_ms;
        p[4][r] = fl->total_ms, p[5][r] = fl->release_ms;
    }
    free(buf);
    char tmp[320];
    snprintf(tmp, sizeof tmp, "%s/floor.bin", x->dir), unlink(tmp);
    if (!ok) return 0;
    *save_ms = dynem_bench_median(s, reps);
    *fl = (floor_parts){dynem_bench_median(p[0], reps), dynem_bench_median(p[1], reps), dynem_bench_median(p[2], reps),
                        dynem_bench_median(p[3], reps), dynem_bench_median(p[4], reps), dynem_bench_median(p[5], reps)};
    return 1;
}

static void em_params(dynem_bench* b, const fixture* x)
{
    dynem_em_view v;
    dynem_acquirer_em(x->src, &v);
    dynem_bench_param(b, "width", EM_W);
    dynem_bench_param(b, "height", EM_H);
    dynem_bench_param(b, "frames", FRAMES);
    dynem_bench_param(b, "known_fraction", (double)v.known_count / ((double)EM_W * EM_H));
}

DYNEM_BENCH(em_save, "em.save")
{
    fixture* x = get_fixture(b);
    if (!x) return;
    em_params(b, x);
    dynem_bench_set_reps(b, 7, 1);
    int ok = 1;
    while (dynem_bench_iterate(b)) ok &= dynem_acquirer_save(x->src, x->path) == DYNEM_OK;
    if (!ok) {
        dynem_bench_skip(b, dynem_last_error());
        return;
    }
    dynem_bench_param(b, "file_bytes", (double)file_size(x->path));
    double save_ms;
    floor_parts fl;
    if (!save_against_floor(x, 7, &save_ms, &fl)) return;
    dynem_bench_sample(b, "em.save.alternating", save_ms);
    dynem_bench_sample(b, "em.save.disk_floor", fl.total_ms);
    dynem_bench_sample_error(b, "em.save.disk_floor", "write_ms", fl.write_ms);
    dynem_bench_sample_error(b, "em.save.disk_floor", "fsync_ms", fl.fsync_ms);
    dynem_bench_sample_error(b, "em.save.disk_floor", "rename_ms", fl.rename_ms);
    dynem_bench_sample_error(b, "em.save.disk_floor", "dirsync_ms", fl.dirsync_ms);
    dynem_bench_sample_error(b, "em.save.disk_floor", "release_ms", fl.release_ms);
}

DYNEM_BENCH(em_load, "em.load")
{
    fixture* x = get_fixture(b);
    if (!x) return;
    if (dynem_acquirer_save(x->src, x->path) != DYNEM_OK) {
        dynem_bench_skip(b, dynem_last_error());
        return;
    }
    em_params(b, x);
    dynem_bench_param(b, "file_bytes", (double)file_size(x->path));
    dynem_bench_set_reps(b, 7, 1);
    int ok = 1;
    while (dynem_bench_iterate(b)) ok &= dynem_acquirer_load(x->dst, x->path) == DYNEM_OK;
    if (!ok) {
        dynem_bench_skip(b, dynem_last_error());
        return;
    }
    dynem_bench_error(b, "bit_exact", same_state(x->src, x->dst));
}

typedef struct codec {
    const char* name;
    exr_compression_t comp;
    int zip_level;
    double write_ms, load_ms;
    long bytes;
    int exact;
} codec;

static void write_table(const codec* c, int n, long save_bytes, double save_ms, double load_ms, double save_alt_ms,
                        const floor_parts* fl)
{
    char dir[1024], path[1100], load[64];
    snprintf(dir, sizeof dir, "%s", dynem_bench_results_dir());
    mkdir(dir, 0755);
    snprintf(path, sizeof path, "%s/em_file.md", dir);
    FILE* f = fopen(path, "w");
    if (!f) return;
    dynem_bench_load_average(load, sizeof load);
    fprintf(f, "# em.codecs — OpenEXR compression of acquirer state files\n\n"
               "Written by `dynem bench --only em.codecs` (bench/bench_em_file.c). EM: 2000×1000 from the synthetic "
               "sweep (tests/support/synth.c, seed 1, the first %d frames) through an acquirer, the layout "
               "dynem_acquirer_save writes (float A B G R Z, state attributes). Write: OpenEXRCore straight to the "
               "file (no fsync); load: dynem_acquirer_load (read, every check, apply). Median of %d runs each. "
               "Only the lossless codecs (PXR24, B44, DWA lose float bits). Goal (issue 16): save and load ≤ 50 ms "
               "each.\n\nMachine load average when this table was written: %s.\n\n"
               "| codec | write ms | load ms | MB | of raw | bit-exact |\n|---|---:|---:|---:|---:|:---:|\n",
            FRAMES, CODEC_REPS, load);
    const double raw = (double)EM_W * EM_H * 5 * 4;
    for (int i = 0; i < n; ++i)
        fprintf(f, "| %s | %.1f | %.1f | %.2f | %.0f %% | %s |\n", c[i].name, c[i].write_ms, c[i].load_ms,
                c[i].bytes / 1e6, 100.0 * c[i].bytes / raw, c[i].exact ? "yes" : "NO");
    fprintf(f, "\nThe library's own calls on the same EM (median of %d, same run): dynem_acquirer_save %.1f ms "
               "(NONE, %.2f MB; with the temporary's fsync, the rename and the directory's fsync), "
               "dynem_acquirer_load %.1f ms. `em.save` and `em.load` time the same calls as entries of their own.\n",
            CODEC_REPS, save_ms, save_bytes / 1e6, load_ms);
    fprintf(f, "\nWhere a save's time goes: the same bytes written as plainly as the disk allows (4 MB pwrites, "
               "fsync, rename over the previous file, directory fsync; no early write-back, which the library "
               "starts after every 4 MB with sync_file_range; medians of %d, alternating with "
               "dynem_acquirer_save, which took %.1f ms in those runs): %.1f ms = write %.1f + fsync %.1f + rename "
               "%.1f + directory fsync %.1f; then the last close of the replaced file, which frees its blocks, "
               "%.1f ms (timed apart by holding it open; in dynem_acquirer_save its rename() does it). A save adds the packing of the rows (colour planes, known → A) and OpenEXRCore's chunk "
               "table to the floor's work, and takes time off its fsync by writing back while it packs.\n",
            CODEC_REPS, save_alt_ms, fl->total_ms, fl->write_ms, fl->fsync_ms, fl->rename_ms, fl->dirsync_ms,
            fl->release_ms);
    fclose(f);
}

DYNEM_BENCH(em_codecs, "em.codecs")
{
    fixture* x = get_fixture(b);
    if (!x) return;
    if (!exr_resolve()) {
        dynem_bench_skip(b, "OpenEXRCore's symbols are not in the process");
        return;
    }
    em_params(b, x);
#define CODEC(label, c, level) {.name = label, .comp = c, .zip_level = level}
    codec c[] = {CODEC("NONE", EXR_COMPRESSION_NONE, -1), CODEC("RLE", EXR_COMPRESSION_RLE, -1),
                 CODEC("ZIPS", EXR_COMPRESSION_ZIPS, -1), CODEC("ZIP (default level)", EXR_COMPRESSION_ZIP, -1),
                 CODEC("ZIP level 1", EXR_COMPRESSION_ZIP, 1), CODEC("PIZ", EXR_COMPRESSION_PIZ, -1)};
#undef CODEC
    const int n = (int)(sizeof c / sizeof c[0]);
    dynem_em_view em;
    dynem_acquirer_em(x->src, &em);
    dynem_colour_correction cc;
    dynem_acquirer_correction(x->src, &cc);
    dynem_frame_stats fs = {.struct_size = sizeof fs};
    dynem_acquirer_last_stats(x->src, &fs);
    saved_state st = {.frames = (int32_t)(fs.index + 1)};
    affine_4x4(cc.matrix, st.M), affine_4x4(cc.inverse, st.Minv);
    memcpy(st.device, x->device, sizeof st.device);
    char path[320];
    snprintf(path, sizeof path, "%s/codec.exr", x->dir);
    dynem_bench_set_reps(b, 1, 0);
    while (dynem_bench_iterate(b)) {
        for (int i = 0; i < n; ++i) {
            double w[CODEC_REPS], l[CODEC_REPS];
            int ok = 1;
            for (int r = 0; r < CODEC_REPS; ++r) {
                double t0 = dynem_bench_now_ms();
                ok &= write_codec(path, &em, &st, c[i].comp, c[i].zip_level);
                double t1 = dynem_bench_now_ms();
                ok &= dynem_acquirer_load(x->dst, path) == DYNEM_OK;
                w[r] = t1 - t0, l[r] = dynem_bench_now_ms() - t1;
            }
            c[i].write_ms = dynem_bench_median(w, CODEC_REPS), c[i].load_ms = dynem_bench_median(l, CODEC_REPS);
            c[i].bytes = file_size(path);
            c[i].exact = ok && same_state(x->src, x->dst);
            if (!ok) fprintf(stderr, "em.codecs: %s: %s\n", c[i].name, dynem_last_error());
            dynem_acquirer_reset(x->dst);
        }
    }
    double ts[CODEC_REPS], tl[CODEC_REPS];
    int ok = 1;
    for (int r = 0; r < CODEC_REPS; ++r) {
        double t0 = dynem_bench_now_ms();
        ok &= dynem_acquirer_save(x->src, x->path) == DYNEM_OK;
        double t1 = dynem_bench_now_ms();
        ok &= dynem_acquirer_load(x->dst, x->path) == DYNEM_OK;
        ts[r] = t1 - t0, tl[r] = dynem_bench_now_ms() - t1;
    }
    if (!ok) {
        dynem_bench_skip(b, dynem_last_error());
        return;
    }
    long save_bytes = file_size(x->path);
    for (int i = 0; i < n; ++i) {
        char key[64];
        const char* id[] = {"none", "rle", "zips", "zip", "zip1", "piz"};
        snprintf(key, sizeof key, "%s_write_ms", id[i]), dynem_bench_error(b, key, c[i].write_ms);
        snprintf(key, sizeof key, "%s_load_ms", id[i]), dynem_bench_error(b, key, c[i].load_ms);
        snprintf(key, sizeof key, "%s_bytes", id[i]), dynem_bench_error(b, key, (double)c[i].bytes);
        snprintf(key, sizeof key, "%s_bit_exact", id[i]), dynem_bench_error(b, key, c[i].exact);
    }
    dynem_bench_param(b, "layout_matches", c[0].bytes == save_bytes);
    double save_alt = NAN;
    floor_parts fl = {NAN, NAN, NAN, NAN, NAN, NAN};
    if (!save_against_floor(x, CODEC_REPS, &save_alt, &fl)) fprintf(stderr, "em.codecs: the disk floor failed\n");
    write_table(c, n, save_bytes, dynem_bench_median(ts, CODEC_REPS), dynem_bench_median(tl, CODEC_REPS), save_alt, &fl);
}
