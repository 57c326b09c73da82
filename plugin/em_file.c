/* em_file.c — EM files: OpenEXR (OpenEXRCore C API), scanline, float channels R, G, B
 * (linear colour, reference colour space), A (1 = known texel, 0 = unknown) and Z (range
 * from the origin, metres; 0 where unknown), attribute "dynemOrigin" (v3f, world metres).
 * Row 0 = top, as in memory.
 *
 * Acquirer state files (dynem_acquirer_save / _load) are the same file plus attributes:
 *   dynemStateVersion      int, STATE_VERSION
 *   dynemCorrection        floatvector[16], M (current → reference), column-major 4×4
 *   dynemCorrectionInverse floatvector[16], its inverse as the acquirer holds it
 *   dynemFrames            int, the frame counter's uint32 bits
 *   dynemHavePrevDevice    int, 0 or 1
 *   dynemPrevDevice        v3f, the last depth frame's device position
 *   dynemUp                v3f, optional: the world's up the EM was aligned to (a session's
 *                          desc.up, unit; absent = +Y; plugin/em_state.h)
 * Floats go through the file as their bits (float channels and attributes), so a round
 * trip is bit-exact. Compression: EM files ZIP (as always); state files NONE, chosen by
 * measurement (bench/bench_em_file.c, bench/results/em_file.md) against the 50 ms goal for
 * a 2000×1000 save and load: every lossless codec costs 2–10× the time of NONE, far more
 * than the I/O its smaller file saves (ZIP level 1: a fifth of the bytes, 3–4× the load
 * and 7× the write time). The reader takes any lossless codec. A NONE file is written
 * without the encoder (write_rows_uncompressed packs each row itself) through fd_sink
 * (4 MB writes whose write-back starts at once); where its save's time goes:
 * bench/results/em_file.md. */
#include "internal.h"
#include "acquire_internal.h"
#include "dynem/acquire.h"
#include "em_state.h"

#include <errno.h>
#include <fcntl.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <openexr.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

enum { STATE_VERSION = 1 };
#define STATE_COMPRESSION EXR_COMPRESSION_NONE

static _Thread_local char exr_message[512];

static void on_exr_error(exr_const_context_t ctxt, exr_result_t code, const char* msg)
{
    (void)ctxt;
    snprintf(exr_message, sizeof exr_message, "%s (%s)", msg ? msg : "", exr_get_error_code_as_string(code));
}

static dynem_status exr_fail(dynem_context* ctx, const char* fn, const char* path, exr_result_t rv)
{
    dynem_status st = rv == EXR_ERR_FILE_ACCESS || rv == EXR_ERR_READ_IO || rv == EXR_ERR_WRITE_IO ? DYNEM_ERROR_IO
                                                                                                  : DYNEM_ERROR_FORMAT;
    return dynem__fail(ctx, st, "%s: %s: %s", fn, path,
                       exr_message[0] ? exr_message : exr_get_error_code_as_string(rv));
}

/* An OpenEXRCore read context on path, its errors collected for exr_fail. */
static dynem_status open_for_read(dynem_context* ctx, const char* fn, const char* path, exr_context_t* f)
{
    exr_message[0] = 0;
    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    init.error_handler_fn = on_exr_error;
    *f = NULL;
    exr_result_t rv = exr_start_read(f, path, &init);
    return rv ? exr_fail(ctx, fn, path, rv) : DYNEM_OK;
}

/* ---------------------------------------------------------------- writing */

/* The state file's temporary: OpenEXRCore's writes gathered into runs of SINK_BYTES, each
 * written with one pwrite (a NONE file is a thousand 40 kB chunks, and their headers
 * apart) and its write-back to the disk started at once (sync_file_range), so that the
 * disk writes while the rest is encoded; the fsync before the rename still makes it all
 * durable. */
enum { SINK_BYTES = 4 << 20 };
typedef struct fd_sink {
    int fd;
    uint8_t* buf;
    size_t len;        /* bytes gathered, from offset */
    uint64_t offset;
    int error;         /* errno of a failed write; 0 */
} fd_sink;

static int sink_flush(fd_sink* s)
{
    size_t done = 0;
    while (done < s->len && !s->error) {
        ssize_t w = pwrite(s->fd, s->buf + done, s->len - done, (off_t)(s->offset + done));
        if (w < 0 && errno == EINTR) continue;
        if (w <= 0) s->error = w < 0 ? errno : ENOSPC;
        else done += (size_t)w;
    }
#if defined(SYNC_FILE_RANGE_WRITE)
    if (!s->error && s->len) sync_file_range(s->fd, (off_t)s->offset, (off_t)s->len, SYNC_FILE_RANGE_WRITE);
#endif
    s->offset += s->len, s->len = 0;
    return s->error ? -1 : 0;
}

static int64_t fd_write(exr_const_context_t ctxt, void* userdata, const void* buffer, uint64_t sz, uint64_t offset,
                        exr_stream_error_func_ptr_t error_cb)
{
    fd_sink* s = userdata;
    if (offset != s->offset + s->len || s->len + sz > SINK_BYTES) { /* not the next byte, or full */
        if (sink_flush(s)) goto failed;
        s->offset = offset;
    }
    if (sz >= SINK_BYTES) { /* larger than a run: straight through */
        s->len = 0;
        const uint8_t* p = buffer;
        for (uint64_t done = 0; done < sz;) {
            ssize_t w = pwrite(s->fd, p + done, (size_t)(sz - done), (off_t)(offset + done));
            if (w < 0 && errno == EINTR) continue;
            if (w <= 0) {
                s->error = w < 0 ? errno : ENOSPC;
                goto failed;
            }
            done += (uint64_t)w;
        }
        s->offset = offset + sz;
        return (int64_t)sz;
    }
    memcpy(s->buf + s->len, buffer, (size_t)sz);
    s->len += (size_t)sz;
    return (int64_t)sz;
failed:
    if (error_cb) error_cb(ctxt, EXR_ERR_WRITE_IO, "write failed: %s", strerror(s->error));
    return -1;
}

/* The EM (and, with st, the acquirer state) as one EXR part: to path, or through fd when
 * sink (path then only names the file in messages). */
/* Where EXR channel `name` (A, R, G, B or Z) of the rows from row0 lives in memory:
 * interleaved colour, the depth plane, or `alpha` (already at row0); its strides in bytes.
 * NULL for any other name (the decoder skips such a channel). */
static const uint8_t* channel_layout(const char* name, const float* colour, const float* depth, const float* alpha,
                                     size_t row0, int W, int32_t* pixel_stride, int32_t* line_stride)
{
    *pixel_stride = 4, *line_stride = 4 * W;
    if (!name || !name[0] || name[1]) return NULL;
    switch (name[0]) {
    case 'A': return (const uint8_t*)alpha;
    case 'Z': return (const uint8_t*)(depth + row0);
    case 'R': case 'G': case 'B':
        *pixel_stride = 12, *line_stride = 12 * W;
        return (const uint8_t*)(colour + row0 * 3 + (name[0] == 'R' ? 0 : name[0] == 'G' ? 1 : 2));
    }
    return NULL;
}

/* Row y of an uncompressed chunk as the file holds it: the channels in name order (A, B, G,
 * R, Z), W little-endian floats each. Vectorised. */
DYNEM__VECTOR_LOOP
static void pack_row(int W, const float* restrict colour, const float* restrict depth, const uint8_t* restrict known,
                     float* restrict out)
{
    float *a = out, *b = out + W, *g = out + 2 * W, *r = out + 3 * W;
    for (int i = 0; i < W; ++i) {
        a[i] = known[i] ? 1.f : 0.f;
        b[i] = colour[3 * i + 2], g[i] = colour[3 * i + 1], r[i] = colour[3 * i];
    }
    memcpy(out + 4 * W, depth, (size_t)W * sizeof(float));
}

/* NONE: every chunk is one row of packed floats (no encoder: its generic per-sample
 * packing cost most of a state file's save); row buffer 5 W floats. */
static exr_result_t write_rows_uncompressed(exr_context_t f, int part, const dynem_em_view* em, float* row)
{
    _Static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "EXR floats are little-endian, as in memory");
    const int W = em->width;
    exr_result_t rv = EXR_ERR_SUCCESS;
    for (int y = 0; y < em->height && !rv; ++y) {
        const size_t o = (size_t)y * W;
        pack_row(W, em->colour + 3 * o, em->depth + o, em->known + o, row);
        rv = exr_write_scanline_chunk(f, part, y, row, (uint64_t)W * 5 * sizeof(float));
    }
    return rv;
}

static dynem_status write_exr(dynem_context* ctx, const char* fn, const char* path, fd_sink* sink, const dynem_em_view* em,
                              const dynem__acquirer_state* st, const float* up, exr_compression_t compression,
                              int zip_level)
{
    exr_message[0] = 0;
    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    init.error_handler_fn = on_exr_error;
    if (sink) init.user_data = sink, init.write_fn = fd_write;
    exr_context_t f = NULL;
    exr_result_t rv = exr_start_write(&f, path, EXR_WRITE_FILE_DIRECTLY, &init);
    if (rv != EXR_ERR_SUCCESS) return exr_fail(ctx, fn, path, rv);
    const int W = em->width, H = em->height;
    float* alpha = NULL;
    exr_encode_pipeline_t enc = EXR_ENCODE_PIPELINE_INITIALIZER;
    bool enc_init = false;
    int part = 0;
    rv = exr_add_part(f, "em", EXR_STORAGE_SCANLINE, &part);
    if (!rv) rv = exr_initialize_required_attr_simple(f, part, W, H, compression);
    if (!rv && zip_level >= 0) rv = exr_set_zip_compression_level(f, part, zip_level);
    const char* names[] = {"A", "B", "G", "R", "Z"};
    for (int c = 0; c < 5 && !rv; ++c) rv = exr_add_channel(f, part, names[c], EXR_PIXEL_FLOAT, EXR_PERCEPTUALLY_LINEAR, 1, 1);
    exr_attr_v3f_t o = {.x = em->origin[0], .y = em->origin[1], .z = em->origin[2]};
    if (!rv) rv = exr_attr_set_v3f(f, part, "dynemOrigin", &o);
    if (st) {
        exr_attr_v3f_t dev = {.x = st->prev_device[0], .y = st->prev_device[1], .z = st->prev_device[2]};
        int32_t frames;
        memcpy(&frames, &st->frames, sizeof frames); /* the uint32's bits */
        if (!rv) rv = exr_attr_set_int(f, part, "dynemStateVersion", STATE_VERSION);
        if (!rv) rv = exr_attr_set_float_vector(f, part, "dynemCorrection", 16, st->M);
        if (!rv) rv = exr_attr_set_float_vector(f, part, "dynemCorrectionInverse", 16, st->Minv);
        if (!rv) rv = exr_attr_set_int(f, part, "dynemFrames", frames);
        if (!rv) rv = exr_attr_set_int(f, part, "dynemHavePrevDevice", st->have_prev_device ? 1 : 0);
        if (!rv) rv = exr_attr_set_v3f(f, part, "dynemPrevDevice", &dev);
    }
    if (up) {
        exr_attr_v3f_t u = {.x = up[0], .y = up[1], .z = up[2]};
        if (!rv) rv = exr_attr_set_v3f(f, part, "dynemUp", &u);
    }
    if (!rv) rv = exr_write_header(f);
    int32_t lpc = 1;
    if (!rv) rv = exr_get_scanlines_per_chunk(f, part, &lpc);
    if (!rv) {
        alpha = malloc((size_t)W * (lpc > 5 ? lpc : 5) * sizeof(float)); /* NONE: one packed row */
        if (!alpha) {
            exr_finish(&f);
            return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
        }
    }
    if (compression == EXR_COMPRESSION_NONE) {
        rv = write_rows_uncompressed(f, part, em, alpha);
        goto finish;
    }
    for (int y = 0; y < H && !rv; y += lpc) {
        exr_chunk_info_t ci;
        rv = exr_write_scanline_chunk_info(f, part, y, &ci);
        if (rv) break;
        rv = enc_init ? exr_encoding_update(f, part, &ci, &enc) : exr_encoding_initialize(f, part, &ci, &enc);
        if (rv) break;
        int rows = ci.height;
        size_t row0 = (size_t)(ci.start_y) * W;
        for (size_t i = 0; i < (size_t)rows * W; ++i) alpha[i] = em->known[row0 + i] ? 1.f : 0.f;
        for (int c = 0; c < enc.channel_count; ++c) {
            exr_coding_channel_info_t* ch = &enc.channels[c];
            int32_t pixel_stride, line_stride;
            const uint8_t* base = channel_layout(ch->channel_name, em->colour, em->depth, alpha, row0, W, &pixel_stride,
                                                 &line_stride);
            ch->encode_from_ptr = base;
            ch->user_pixel_stride = pixel_stride;
            ch->user_line_stride = line_stride;
            ch->user_data_type = EXR_PIXEL_FLOAT;
            ch->user_bytes_per_element = 4;
        }
        if (!enc_init) {
            rv = exr_encoding_choose_default_routines(f, part, &enc);
            enc_init = true;
            if (rv) break;
        }
        rv = exr_encoding_run(f, part, &enc);
    }
finish:
    if (enc_init) exr_encoding_destroy(f, &enc);
    free(alpha);
    exr_result_t fin = exr_finish(&f);
    if (rv) return exr_fail(ctx, fn, path, rv);
    if (fin) return exr_fail(ctx, fn, path, fin);
    return DYNEM_OK;
}

static bool em_view_ok(const dynem_em_view* em)
{
    return em && em->colour && em->depth && em->known;
}

dynem_status dynem_em_write_exr(dynem_context* ctx, const char* path, const dynem_em_view* em)
{
    const char* fn = "dynem_em_write_exr";
    if (!path || !em_view_ok(em)) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    /* the reader's limits: never a file it refuses, nor rows of a view larger than any EM */
    if (em->width < 1 || em->height < 1 || em->width > DYNEM_EM_MAX_SIDE || em->height > DYNEM_EM_MAX_SIDE ||
        (uint64_t)em->width * (uint64_t)em->height > DYNEM_EM_MAX_TEXELS)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: size %dx%d out of range (%d per side, 2^28 texels)",
                           fn, em->width, em->height, DYNEM_EM_MAX_SIDE);
    return write_exr(ctx, fn, path, NULL, em, NULL, NULL, EXR_COMPRESSION_ZIP, -1);
}

/* ---------------------------------------------------------------- reading */

/* Decodes the five channels of part 0 into the W×H buffers (colour interleaved RGB);
 * a channel the file lacks leaves its buffer as it was. */
static exr_result_t decode_em(exr_context_t f, const exr_attr_box2i_t* dw, int32_t lpc, float* colour, float* depth,
                              float* alpha)
{
    const long W = (long)dw->max.x - dw->min.x + 1, H = (long)dw->max.y - dw->min.y + 1;
    exr_result_t rv = EXR_ERR_SUCCESS;
    exr_decode_pipeline_t dec = EXR_DECODE_PIPELINE_INITIALIZER;
    bool dec_init = false;
    for (long y = dw->min.y; y <= dw->max.y && !rv; y += lpc) {
        exr_chunk_info_t ci;
        rv = exr_read_scanline_chunk_info(f, 0, (int)y, &ci);
        if (rv) break;
        rv = dec_init ? exr_decoding_update(f, 0, &ci, &dec) : exr_decoding_initialize(f, 0, &ci, &dec);
        if (rv) break;
        size_t row0 = (size_t)(ci.start_y - dw->min.y) * W;
        if (ci.start_y < dw->min.y || ci.start_y - dw->min.y + ci.height > H) {
            rv = EXR_ERR_CORRUPT_CHUNK;
            break;
        }
        for (int c = 0; c < dec.channel_count; ++c) {
            exr_coding_channel_info_t* ch = &dec.channels[c];
            int32_t ps, ls;
            uint8_t* base = (uint8_t*)channel_layout(ch->channel_name, colour, depth, alpha + row0, row0, (int)W, &ps, &ls);
            ch->decode_to_ptr = base;
            ch->user_pixel_stride = ps;
            ch->user_line_stride = ls;
            ch->user_data_type = EXR_PIXEL_FLOAT;
            ch->user_bytes_per_element = 4;
        }
        if (!dec_init) {
            rv = exr_decoding_choose_default_routines(f, 0, &dec);
            dec_init = true;
            if (rv) break;
        }
        rv = exr_decoding_run(f, 0, &dec);
    }
    if (dec_init) exr_decoding_destroy(f, &dec);
    return rv;
}

/* A scanline file's chunks each lie in the file and, together, fit in it (a legal file's
 * chunks never overlap): a small crafted header that promises a W·H EM its bytes cannot
 * hold fails here, before the reader allocates (and fills) 21 bytes per texel; only real
 * compressed data, by its codec's own ratio, can still expand. Other storage passes:
 * the callers refuse it by name. */
static bool chunk_data_fits(exr_const_context_t f, uint64_t file_size)
{
    exr_storage_t storage;
    exr_attr_box2i_t dw;
    int32_t lpc = 0;
    if (exr_get_storage(f, 0, &storage) || storage != EXR_STORAGE_SCANLINE) return true;
    if (exr_get_data_window(f, 0, &dw) || exr_get_scanlines_per_chunk(f, 0, &lpc) || lpc < 1) return false;
    uint64_t total = 0;
    for (int64_t y = dw.min.y; y <= dw.max.y; y += lpc) {
        exr_chunk_info_t ci;
        if (exr_read_scanline_chunk_info(f, 0, (int)y, &ci)) return false;
        total += ci.packed_size;
        if (total > file_size) return false;
    }
    return true;
}

/* Each chunk has an 8-byte offset-table entry and its data: a header-only or truncated
 * file fails here, before any W·H allocation. */
static bool chunks_fit(exr_const_context_t f, const char* path, int32_t* chunks)
{
    struct stat file_info;
    *chunks = 0;
    return exr_get_chunk_count(f, 0, chunks) == EXR_ERR_SUCCESS && !stat(path, &file_info) && *chunks >= 1 &&
           (long long)*chunks * 8 <= (long long)file_info.st_size &&
           chunk_data_fits(f, (uint64_t)file_info.st_size);
}

dynem_status dynem_em_read_exr(dynem_context* ctx, const char* path, int* width, int* height, float** out_colour,
                               float** out_depth, uint8_t** out_known, float origin[3])
{
    const char* fn = "dynem_em_read_exr";
    if (!path || !width || !height) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    exr_context_t f;
    dynem_status opened = open_for_read(ctx, fn, path, &f);
    if (opened != DYNEM_OK) return opened;
    exr_result_t rv;
    exr_attr_box2i_t dw;
    exr_storage_t storage;
    const exr_attr_chlist_t* chl = NULL;
    int32_t lpc = 1;
    rv = exr_get_storage(f, 0, &storage);
    if (!rv) rv = exr_get_data_window(f, 0, &dw);
    if (!rv) rv = exr_get_channels(f, 0, &chl);
    if (!rv) rv = exr_get_scanlines_per_chunk(f, 0, &lpc);
    if (rv) {
        exr_finish(&f);
        return exr_fail(ctx, fn, path, rv);
    }
    long W = (long)dw.max.x - dw.min.x + 1, H = (long)dw.max.y - dw.min.y + 1;
    bool have[5] = {0};
    const char* names = "ABGRZ";
    for (int i = 0; i < chl->num_channels; ++i) {
        const exr_attr_chlist_entry_t* e = &chl->entries[i];
        const char* p = e->name.length == 1 ? strchr(names, e->name.str[0]) : NULL;
        if (p && e->x_sampling == 1 && e->y_sampling == 1) have[p - names] = true;
    }
    int32_t chunks = 0;
    if (!chunks_fit(f, path, &chunks)) {
        exr_finish(&f);
        return dynem__fail(ctx, DYNEM_ERROR_FORMAT, "%s: %s is truncated (%d chunks)", fn, path, chunks);
    }
    if (storage != EXR_STORAGE_SCANLINE || W < 1 || H < 1 || W > DYNEM_EM_MAX_SIDE || H > DYNEM_EM_MAX_SIDE ||
        (uint64_t)W * (uint64_t)H > dynem__image_max_pixels ||
        !have[1] || !have[2] || !have[3] || !have[4]) {
        exr_finish(&f);
        return dynem__fail(ctx, DYNEM_ERROR_FORMAT, "%s: %s is not a dynem EM file (scanline, channels R G B Z)", fn, path);
    }
    size_t n = (size_t)W * H;
    float* colour = malloc(n * 3 * sizeof(float));
    float* depth = malloc(n * sizeof(float));
    float* alpha = malloc(n * sizeof(float));
    uint8_t* known = malloc(n);
    if (!colour || !depth || !alpha || !known) {
        free(colour), free(depth), free(alpha), free(known);
        exr_finish(&f);
        return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    }
    for (size_t i = 0; i < n; ++i) alpha[i] = 1;
    rv = decode_em(f, &dw, lpc, colour, depth, alpha);
    exr_attr_v3f_t o = {0};
    bool have_origin = exr_attr_get_v3f(f, 0, "dynemOrigin", &o) == EXR_ERR_SUCCESS;
    exr_finish(&f);
    if (rv) {
        free(colour), free(depth), free(alpha), free(known);
        return exr_fail(ctx, fn, path, rv);
    }
    for (size_t i = 0; i < n; ++i) known[i] = alpha[i] > 0.5f;
    free(alpha);
    *width = (int)W, *height = (int)H;
    if (origin) origin[0] = have_origin ? o.x : 0, origin[1] = have_origin ? o.y : 0, origin[2] = have_origin ? o.z : 0;
    if (out_colour) *out_colour = colour; else free(colour);
    if (out_depth) *out_depth = depth; else free(depth);
    if (out_known) *out_known = known; else free(known);
    return DYNEM_OK;
}

void dynem_em_free(void* p) { free(p); }

/* ---------------------------------------------------------------- acquirer state files */

/* The directory part of path ("." when it has none), into dir. */
static void parent_dir(const char* path, char* dir, size_t n)
{
    const char* slash = strrchr(path, '/');
    if (!slash) snprintf(dir, n, ".");
    else if (slash == path) snprintf(dir, n, "/");
    else snprintf(dir, n, "%.*s", (int)(slash - path), path);
}

/* Makes a rename in dir durable. Filesystems that cannot fsync a directory (EINVAL)
 * have nothing to flush. */
static int fsync_dir(const char* dir)
{
    int fd = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd < 0) return -1;
    int rc = fsync(fd) && errno != EINVAL ? -1 : 0;
    close(fd);
    return rc;
}

static dynem_status save_state(const dynem_acquirer* acq, const char* path, const float* up, const char* fn)
{
    if (!acq) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: acquirer is NULL", fn);
    dynem_context* ctx = dynem__acquirer_context(acq);
    if (!path || !*path) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: path is NULL or empty", fn);
    size_t len = strlen(path);
    if (len >= PATH_MAX - 16 || path[len - 1] == '/')
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: %s is not a file path", fn, path);
    dynem_em_view em;
    dynem_acquirer_em(acq, &em);
    dynem__acquirer_state st;
    dynem__acquirer_get_state(acq, &st);
    /* the temporary beside the target, so that rename() replaces it in one step */
    char tmp[2 * PATH_MAX], dir[PATH_MAX];
    parent_dir(path, dir, sizeof dir);
    const char* base = strrchr(path, '/') ? strrchr(path, '/') + 1 : path;
    snprintf(tmp, sizeof tmp, "%s/.%.200s.XXXXXX", dir, base); /* within NAME_MAX */
    int fd = mkostemp(tmp, O_CLOEXEC);
    if (fd < 0)
        return dynem__fail(ctx, DYNEM_ERROR_IO, "%s: %s: cannot create a temporary file in %s: %s", fn, path, dir,
                           strerror(errno));
    fchmod(fd, 0644); /* mkstemp's 0600 would make a saved session private by accident */
    fd_sink sink = {.fd = fd, .buf = malloc(SINK_BYTES)};
    dynem_status s = sink.buf ? write_exr(ctx, fn, path, &sink, &em, &st, up, STATE_COMPRESSION, -1)
                              : dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    if (s == DYNEM_OK && sink_flush(&sink))
        s = dynem__fail(ctx, DYNEM_ERROR_IO, "%s: %s: write failed: %s", fn, path, strerror(sink.error));
    free(sink.buf);
    if (s == DYNEM_OK && fsync(fd))
        s = dynem__fail(ctx, DYNEM_ERROR_IO, "%s: %s: fsync: %s", fn, path, strerror(errno));
    if (close(fd) && s == DYNEM_OK) s = dynem__fail(ctx, DYNEM_ERROR_IO, "%s: %s: close: %s", fn, path, strerror(errno));
    /* rename() also frees the replaced file's blocks (10–15 ms for 40 MB on ext4: bench
     * em.save.disk_floor); deferring that to a thread of ours was measured, and not kept:
     * a plugin's library must not leave threads running that outlive the call */
    if (s == DYNEM_OK && rename(tmp, path))
        s = dynem__fail(ctx, DYNEM_ERROR_IO, "%s: %s: rename: %s", fn, path, strerror(errno));
    if (s != DYNEM_OK) {
        unlink(tmp); /* the old file, if any, is untouched */
        return s;
    }
    if (fsync_dir(dir))
        s = dynem__fail(ctx, DYNEM_ERROR_IO, "%s: %s is written but its directory could not be synced: %s", fn, path,
                        strerror(errno));
    return s;
}

dynem_status dynem_acquirer_save(const dynem_acquirer* acq, const char* path)
{
    return save_state(acq, path, NULL, "dynem_acquirer_save");
}

dynem_status dynem__acquirer_save_up(const dynem_acquirer* acq, const char* path, const float up[3])
{
    return save_state(acq, path, up, "dynem_session_save");
}

/* What a state file holds, read in full before anything is applied. */
typedef struct state_file {
    int width, height;
    float* colour;
    float* depth;
    float* alpha;
    uint8_t* known;
    float origin[3];
    float up[3]; /* dynemUp, +Y when absent */
    dynem__acquirer_state st;
} state_file;

static void state_file_free(state_file* s)
{
    free(s->colour), free(s->depth), free(s->alpha), free(s->known);
}

typedef struct load_ctx {
    dynem_context* ctx;
    const char* path;
} load_ctx;

#define LOAD_FN "dynem_acquirer_load"

static dynem_status load_fail(const load_ctx* l, const char* field, const char* why)
{
    return dynem__fail(l->ctx, DYNEM_ERROR_FORMAT, LOAD_FN ": %s: %s: %s", l->path, field, why);
}

/* The optional "dynemUp": absent = +Y; present, a finite unit vector (as saved). */
static dynem_status read_up(const load_ctx* l, exr_const_context_t f, float up[3])
{
    exr_attr_v3f_t u;
    if (exr_attr_get_v3f(f, 0, "dynemUp", &u)) {
        const exr_attribute_t* a = NULL;
        if (exr_get_attribute_by_name(f, 0, "dynemUp", &a) == EXR_ERR_SUCCESS)
            return load_fail(l, "dynemUp", "not a v3f");
        up[0] = 0, up[1] = 1, up[2] = 0;
        return DYNEM_OK;
    }
    double len = sqrt((double)u.x * u.x + (double)u.y * u.y + (double)u.z * u.z);
    if (!(fabs(len - 1) <= 1e-5)) return load_fail(l, "dynemUp", "not a finite unit vector");
    up[0] = u.x, up[1] = u.y, up[2] = u.z;
    return DYNEM_OK;
}

/* The header: one scanline part of W×H, lossless, exactly the channels A B G R Z (float,
 * 1×1 sampling), the origin and the state attributes. */
static dynem_status check_header(const load_ctx* l, exr_context_t f, int W, int H, state_file* out)
{
    int parts = 0;
    exr_storage_t storage;
    exr_compression_t comp;
    exr_attr_box2i_t dw;
    const exr_attr_chlist_t* chl = NULL;
    if (exr_get_count(f, &parts) || parts != 1) return load_fail(l, "parts", "the file must have exactly one part");
    if (exr_get_storage(f, 0, &storage) || storage != EXR_STORAGE_SCANLINE)
        return load_fail(l, "storage", "not scanline");
    if (exr_get_compression(f, 0, &comp) ||
        !(comp == EXR_COMPRESSION_NONE || comp == EXR_COMPRESSION_RLE || comp == EXR_COMPRESSION_ZIPS ||
          comp == EXR_COMPRESSION_ZIP || comp == EXR_COMPRESSION_PIZ))
        return load_fail(l, "compression", "not a lossless one (NONE, RLE, ZIPS, ZIP, PIZ)");
    if (exr_get_data_window(f, 0, &dw)) return load_fail(l, "dataWindow", "missing");
    if (dw.min.x != 0 || dw.min.y != 0 || (long)dw.max.x + 1 != W || (long)dw.max.y + 1 != H) {
        char why[160];
        snprintf(why, sizeof why, "(%d, %d)-(%d, %d); the acquirer's EM is %dx%d", dw.min.x, dw.min.y, dw.max.x,
                 dw.max.y, W, H);
        return load_fail(l, "dataWindow", why);
    }
    if (exr_get_channels(f, 0, &chl) || chl->num_channels != 5)
        return load_fail(l, "channels", "must be exactly A, B, G, R, Z");
    const char* names = "ABGRZ"; /* the list is sorted by name */
    for (int i = 0; i < 5; ++i) {
        const exr_attr_chlist_entry_t* e = &chl->entries[i];
        if (e->name.length != 1 || e->name.str[0] != names[i])
            return load_fail(l, "channels", "must be exactly A, B, G, R, Z");
        if (e->pixel_type != EXR_PIXEL_FLOAT || e->x_sampling != 1 || e->y_sampling != 1)
            return load_fail(l, "channels", "every channel must be 32-bit float, sampled 1x1");
    }
    int32_t chunks;
    if (!chunks_fit(f, l->path, &chunks)) return load_fail(l, "offsets", "the file is truncated");

    int32_t version;
    exr_result_t rv = exr_attr_get_int(f, 0, "dynemStateVersion", &version);
    if (rv) return load_fail(l, "dynemStateVersion", "missing (an EM file without acquirer state?)");
    if (version != STATE_VERSION) {
        char why[96];
        snprintf(why, sizeof why, "%d; this build reads version %d", version, STATE_VERSION);
        return load_fail(l, "dynemStateVersion", why);
    }
    exr_attr_v3f_t o, dev;
    if (exr_attr_get_v3f(f, 0, "dynemOrigin", &o)) return load_fail(l, "dynemOrigin", "missing or not a v3f");
    out->origin[0] = o.x, out->origin[1] = o.y, out->origin[2] = o.z;
    for (int k = 0; k < 3; ++k)
        if (!isfinite(out->origin[k]) || fabsf(out->origin[k]) > 1e6f)
            return load_fail(l, "dynemOrigin", "not finite (or beyond 1e6 m)");
    const char* vec_names[2] = {"dynemCorrection", "dynemCorrectionInverse"};
    float* vec_out[2] = {out->st.M, out->st.Minv};
    for (int v = 0; v < 2; ++v) {
        int32_t sz = 0;
        const float* vals = NULL;
        if (exr_attr_get_float_vector(f, 0, vec_names[v], &sz, &vals) || !vals)
            return load_fail(l, vec_names[v], "missing or not a float vector");
        if (sz != 16) return load_fail(l, vec_names[v], "must hold 16 floats (a 4x4 matrix)");
        memcpy(vec_out[v], vals, 16 * sizeof(float));
    }
    int32_t frames, have_prev;
    if (exr_attr_get_int(f, 0, "dynemFrames", &frames)) return load_fail(l, "dynemFrames", "missing or not an int");
    memcpy(&out->st.frames, &frames, sizeof frames);
    if (exr_attr_get_int(f, 0, "dynemHavePrevDevice", &have_prev))
        return load_fail(l, "dynemHavePrevDevice", "missing or not an int");
    if (have_prev != 0 && have_prev != 1) return load_fail(l, "dynemHavePrevDevice", "must be 0 or 1");
    out->st.have_prev_device = have_prev;
    if (exr_attr_get_v3f(f, 0, "dynemPrevDevice", &dev)) return load_fail(l, "dynemPrevDevice", "missing or not a v3f");
    out->st.prev_device[0] = dev.x, out->st.prev_device[1] = dev.y, out->st.prev_device[2] = dev.z;
    for (int k = 0; k < 3; ++k)
        if (!isfinite(out->st.prev_device[k])) return load_fail(l, "dynemPrevDevice", "not finite");
    return read_up(l, f, out->up);
}

/* The correction: finite affine matrices (bottom row 0 0 0 1), M invertible by the
 * acquirer's own rule, Minv·M = I within 1e-4. */
static dynem_status check_correction(const load_ctx* l, const dynem__acquirer_state* st)
{
    const float* m[2] = {st->M, st->Minv};
    const char* names[2] = {"dynemCorrection", "dynemCorrectionInverse"};
    for (int v = 0; v < 2; ++v) {
        for (int i = 0; i < 16; ++i)
            if (!isfinite(m[v][i])) return load_fail(l, names[v], "not finite");
        if (m[v][3] != 0 || m[v][7] != 0 || m[v][11] != 0 || m[v][15] != 1)
            return load_fail(l, names[v], "not an affine colour matrix (bottom row must be 0 0 0 1)");
    }
    float inv[16];
    if (!dynem__colour_inverse(st->M, inv)) return load_fail(l, "dynemCorrection", "singular (|det M| < 1e-6)");
    double worst = 0;
    for (int c = 0; c < 4; ++c)
        for (int r = 0; r < 4; ++r) {
            double s = 0;
            for (int k = 0; k < 4; ++k) s += (double)st->Minv[k * 4 + r] * st->M[c * 4 + k];
            double e = fabs(s - (r == c));
            if (e > worst) worst = e;
        }
    if (!(worst <= 1e-4)) return load_fail(l, "dynemCorrectionInverse", "not the inverse of dynemCorrection (1e-4)");
    return DYNEM_OK;
}

/* Texels: A exactly 0 or 1; known ones with finite colour ≥ 0 and finite depth > 0 (what
 * dynem_acquirer_set_em accepts), unknown ones all zeros (as saved). */
static dynem_status check_texels(const load_ctx* l, state_file* s)
{
    size_t n = (size_t)s->width * s->height;
    for (size_t i = 0; i < n; ++i) {
        float a = s->alpha[i];
        const float* c = s->colour + 3 * i;
        float d = s->depth[i];
        const char* field = NULL;
        const char* why = NULL;
        if (a == 1.0f) {
            if (!(c[0] >= 0 && c[0] <= FLT_MAX && c[1] >= 0 && c[1] <= FLT_MAX && c[2] >= 0 && c[2] <= FLT_MAX))
                field = "R, G, B", why = "negative or not finite at a known texel";
            else if (!(d > 0 && d <= FLT_MAX))
                field = "Z", why = "not finite and > 0 at a known texel";
        } else if (a == 0.0f) {
            /* bit patterns: a -0.0 is not what save writes either */
            uint32_t bits[4];
            memcpy(bits, c, 12), memcpy(bits + 3, &d, 4);
            if (bits[0] | bits[1] | bits[2] | bits[3]) field = "R, G, B, Z", why = "not zero at an unknown texel";
        } else {
            field = "A", why = "not 0 or 1";
        }
        if (field) {
            char msg[160];
            snprintf(msg, sizeof msg, "%s (texel %zu: u %zu, v %zu)", why, i, i % (size_t)s->width,
                     i / (size_t)s->width);
            return load_fail(l, field, msg);
        }
        s->known[i] = a == 1.0f;
    }
    return DYNEM_OK;
}

/* Reads and checks the whole file for an EM of W×H into s (freed by the caller). */
static dynem_status read_state(const load_ctx* l, int W, int H, state_file* s)
{
    exr_context_t f;
    dynem_status opened = open_for_read(l->ctx, LOAD_FN, l->path, &f);
    if (opened != DYNEM_OK) return opened;
    exr_result_t rv;
    dynem_status st = check_header(l, f, W, H, s);
    int32_t lpc = 1;
    if (st == DYNEM_OK && exr_get_scanlines_per_chunk(f, 0, &lpc)) st = load_fail(l, "compression", "no chunk size");
    size_t n = (size_t)W * H;
    if (st == DYNEM_OK) {
        s->width = W, s->height = H;
        /* not zeroed: the chunks cover every row of every channel (check_header), or the
         * decode fails and nothing is used */
        s->colour = malloc(n * 3 * sizeof(float)), s->depth = malloc(n * sizeof(float));
        s->alpha = malloc(n * sizeof(float)), s->known = malloc(n);
        if (!s->colour || !s->depth || !s->alpha || !s->known)
            st = dynem__fail(l->ctx, DYNEM_ERROR_OUT_OF_MEMORY, LOAD_FN ": %s: out of memory", l->path);
    }
    if (st == DYNEM_OK) {
        exr_attr_box2i_t dw;
        dw.min.x = 0, dw.min.y = 0, dw.max.x = W - 1, dw.max.y = H - 1;
        rv = decode_em(f, &dw, lpc, s->colour, s->depth, s->alpha);
        if (rv) st = exr_fail(l->ctx, LOAD_FN, l->path, rv);
    }
    exr_finish(&f);
    if (st == DYNEM_OK) st = check_correction(l, &s->st);
    if (st == DYNEM_OK) st = check_texels(l, s);
    return st;
}

/* The file's up against the caller's (NULL: not checked). */
static dynem_status check_up(const load_ctx* l, const float file_up[3], const float* up)
{
    if (!up) return DYNEM_OK;
    for (int k = 0; k < 3; ++k)
        if (!(fabs((double)file_up[k] - up[k]) <= DYNEM__STATE_UP_TOLERANCE))
            return dynem__fail(l->ctx, DYNEM_ERROR_INVALID_ARGUMENT,
                               "dynem_session_load: %s: the file's EM is aligned to up (%.7g, %.7g, %.7g), this "
                               "session's up is (%.7g, %.7g, %.7g): create the session with the file's up",
                               l->path, (double)file_up[0], (double)file_up[1], (double)file_up[2], (double)up[0],
                               (double)up[1], (double)up[2]);
    return DYNEM_OK;
}

static dynem_status load_state(dynem_acquirer* acq, const char* path, const float* up)
{
    if (!acq) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, LOAD_FN ": acquirer is NULL");
    load_ctx l = {dynem__acquirer_context(acq), path};
    if (!path) return dynem__fail(l.ctx, DYNEM_ERROR_INVALID_ARGUMENT, LOAD_FN ": path is NULL");
    dynem_em_view cur;
    dynem_acquirer_em(acq, &cur);
    state_file s = {0};
    dynem_status st = read_state(&l, cur.width, cur.height, &s);
    if (st == DYNEM_OK) st = check_up(&l, s.up, up);
    if (st == DYNEM_OK) {
        dynem_em_view em = {.width = s.width, .height = s.height, .colour = s.colour, .depth = s.depth,
                            .known = s.known};
        memcpy(em.origin, s.origin, sizeof em.origin);
        /* set_em checks what check_texels did: it cannot refuse now, and changes nothing
         * if it did */
        st = dynem_acquirer_set_em(acq, &em);
        if (st == DYNEM_OK) dynem__acquirer_set_state(acq, &s.st);
    }
    state_file_free(&s);
    return st;
}

dynem_status dynem_acquirer_load(dynem_acquirer* acq, const char* path) { return load_state(acq, path, NULL); }

dynem_status dynem__acquirer_load_up(dynem_acquirer* acq, const char* path, const float up[3])
{
    return load_state(acq, path, up);
}

dynem_status dynem__state_file_up(dynem_context* ctx, const char* path, float up[3])
{
    const char* fn = "dynem_session_state_up";
    if (!path || !up) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    exr_context_t f;
    dynem_status opened = open_for_read(ctx, fn, path, &f);
    if (opened != DYNEM_OK) return opened;
    load_ctx l = {ctx, path};
    float u[3];
    int32_t version;
    dynem_status st = exr_attr_get_int(f, 0, "dynemStateVersion", &version)
                          ? load_fail(&l, "dynemStateVersion", "missing (an EM file without acquirer state?)")
                          : read_up(&l, f, u);
    exr_finish(&f);
    if (st == DYNEM_OK) memcpy(up, u, sizeof u);
    return st;
}
