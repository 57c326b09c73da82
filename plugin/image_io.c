/* image_io.c — HDR image readers (Radiance RGBE, PFM, OpenEXR via OpenEXRCore).
 *
 * Every reader works on a memory buffer (files are read whole first), so the same code
 * paths serve files, embedded data and fuzzing. All sizes are checked before any
 * allocation; any byte past the buffer is a truncation error, never a read. */
#include "dynem/image.h"
#include "internal.h"

#include <ctype.h>
#include <errno.h>
#include <fcntl.h>
#include <float.h>
#include <math.h>
#include <openexr.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define MAX_SIDE 65536
#define MAX_PIXELS (1u << 28)
#define MIN_EXPOSURE 1e-30
#define MAX_EXPOSURE 1e30

uint64_t dynem__image_max_pixels = MAX_PIXELS;

static dynem_status check_size(long w, long h, const char* what)
{
    if (w < 1 || h < 1)
        return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: zero or negative image size %ldx%ld", what, w, h);
    if (w > MAX_SIDE || h > MAX_SIDE || (uint64_t)w * (uint64_t)h > dynem__image_max_pixels)
        return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: image size %ldx%ld exceeds the limit (65536 per side, %llu pixels)",
                           what, w, h, (unsigned long long)dynem__image_max_pixels);
    return DYNEM_OK;
}

static dynem_status alloc_image(int w, int h, dynem_image* out, const char* what)
{
    out->rgb = calloc((size_t)w * h * 3, sizeof(float));
    if (!out->rgb) return dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory for %dx%d", what, w, h);
    out->width = w, out->height = h;
    return DYNEM_OK;
}

void dynem_image_free(dynem_image* img)
{
    if (!img) return;
    free(img->rgb), free(img->known);
    img->rgb = NULL, img->known = NULL, img->width = img->height = 0;
}

dynem_image_format dynem_image_sniff(const void* data, size_t size)
{
    const unsigned char* b = data;
    if (!b || size < 2) return DYNEM_IMAGE_UNKNOWN;
    if (b[0] == '#' && b[1] == '?') return DYNEM_IMAGE_RADIANCE;
    if (b[0] == 'P' && (b[1] == 'F' || b[1] == 'f')) return DYNEM_IMAGE_PFM;
    if (size >= 4 && b[0] == 0x76 && b[1] == 0x2f && b[2] == 0x31 && b[3] == 0x01) return DYNEM_IMAGE_EXR;
    return DYNEM_IMAGE_UNKNOWN;
}

/* ---- Radiance RGBE -------------------------------------------------------------------- */

typedef struct cursor {
    const unsigned char* p;
    size_t n, at;
} cursor;

/* Next header line into buf (without '\n'); -1 at end of buffer. */
static int next_line(cursor* c, char* buf, size_t cap)
{
    if (c->at >= c->n) return -1;
    size_t k = 0;
    while (c->at < c->n && c->p[c->at] != '\n') {
        if (k + 1 < cap) buf[k++] = (char)c->p[c->at];
        c->at++;
    }
    if (c->at >= c->n) return -1; /* a header line must end with '\n' */
    c->at++;
    buf[k] = 0;
    return (int)k;
}

/* 0, or -1 when a channel exceeds the float range after the EXPOSURE division. */
static int rgbe_to_float(const unsigned char* e, float* out, double scale)
{
    if (e[3] == 0) {
        out[0] = out[1] = out[2] = 0.0f;
        return 0;
    }
    double f = ldexp(1.0, (int)e[3] - (128 + 8)) * scale;
    for (int ch = 0; ch < 3; ++ch) {
        double v = e[ch] * f;
        if (v > FLT_MAX) return -1; /* checked in double: the float cast would be UB */
        out[ch] = (float)v;
    }
    return 0;
}

/* One scanline of W RGBE pixels into line (4W bytes). */
static dynem_status read_scanline(cursor* c, int W, unsigned char* line, int row)
{
    const char* what = "Radiance .hdr";
    const unsigned char* p = c->p;
    if (W >= 8 && W < 32768 && c->at + 4 <= c->n && p[c->at] == 2 && p[c->at + 1] == 2 && !(p[c->at + 2] & 0x80)) {
        int w = (p[c->at + 2] << 8) | p[c->at + 3];
        if (w != W)
            return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: row %d: RLE scanline width %d, expected %d", what, row, w, W);
        c->at += 4;
        for (int ch = 0; ch < 4; ++ch)
            for (int x = 0; x < W;) {
                if (c->at >= c->n) return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: truncated at row %d", what, row);
                int count = p[c->at++];
                if (count > 128) {
                    count -= 128;
                    if (x + count > W || c->at >= c->n)
                        return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: row %d: RLE run overflows the scanline", what,
                                           row);
                    unsigned char v = p[c->at++];
                    for (int k = 0; k < count; ++k) line[4 * (x++) + ch] = v;
                } else {
                    if (count == 0 || x + count > W)
                        return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: row %d: bad RLE literal count %d", what, row,
                                           count);
                    if (c->at + (size_t)count > c->n)
                        return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: truncated at row %d", what, row);
                    for (int k = 0; k < count; ++k) line[4 * (x++) + ch] = p[c->at++];
                }
            }
        return DYNEM_OK;
    }
    /* flat pixels, with the old-style (1,1,1,n) repeat runs */
    int shift = 0;
    for (int x = 0; x < W;) {
        if (c->at + 4 > c->n) return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: truncated at row %d", what, row);
        const unsigned char* q = p + c->at;
        c->at += 4;
        if (q[0] == 1 && q[1] == 1 && q[2] == 1) {
            if (x == 0 || shift > 24)
                return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: row %d: repeat run without a pixel", what, row);
            size_t count = (size_t)q[3] << shift;
            if (x + count > (size_t)W)
                return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: row %d: repeat run overflows the scanline", what, row);
            for (size_t k = 0; k < count; ++k, ++x) memcpy(line + 4 * x, line + 4 * (x - 1), 4);
            shift += 8;
        } else {
            memcpy(line + 4 * (x++), q, 4);
            shift = 0;
        }
    }
    return DYNEM_OK;
}

static dynem_status decode_radiance(const unsigned char* data, size_t size, dynem_image* out)
{
    const char* what = "Radiance .hdr";
    cursor c = {data, size, 0};
    char line[512];
    double exposure = 1.0;
    int len = next_line(&c, line, sizeof line);
    if (len < 2 || line[0] != '#' || line[1] != '?')
        return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: missing '#?' signature line", what);
    for (;;) {
        len = next_line(&c, line, sizeof line);
        if (len < 0) return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: header ends before the resolution line", what);
        if (len == 0) break;
        if (!strncmp(line, "FORMAT=", 7)) {
            if (strcmp(line + 7, "32-bit_rle_rgbe"))
                return dynem__fail(NULL, DYNEM_ERROR_UNSUPPORTED, "%s: FORMAT=%s (only 32-bit_rle_rgbe)", what, line + 7);
        } else if (!strncmp(line, "EXPOSURE=", 9)) {
            char* end;
            double e = strtod(line + 9, &end);
            if (!(e > 0.0) || !isfinite(e))
                return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: bad EXPOSURE '%s'", what, line + 9);
            exposure *= e;
            /* the pixels are divided by the product: keep it where that cannot turn every
             * pixel into Inf or 0 */
            if (!(exposure >= MIN_EXPOSURE && exposure <= MAX_EXPOSURE))
                return dynem__fail(NULL, DYNEM_ERROR_FORMAT,
                                   "%s: the product of the EXPOSURE lines (%g after '%s') is outside [1e-30, 1e30]",
                                   what, exposure, line + 9);
        }
    }
    if (next_line(&c, line, sizeof line) < 0)
        return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: missing resolution line", what);
    char ys, xs, ya, xa;
    long h, w;
    int consumed = 0;
    if (sscanf(line, "%c%c %ld %c%c %ld%n", &ys, &ya, &h, &xs, &xa, &w, &consumed) != 6 || ya != 'Y' || xa != 'X' ||
        (ys != '-' && ys != '+') || (xs != '+' && xs != '-') || line[consumed] != 0)
        return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: bad resolution line '%s'", what, line);
    if (xs != '+')
        return dynem__fail(NULL, DYNEM_ERROR_UNSUPPORTED, "%s: orientation '%s' (only ±Y H +X W)", what, line);
    dynem_status st = check_size(w, h, what);
    if (st) return st;
    /* Every scanline takes at least 4 bytes (an RLE header or one RGBE pixel): a header
     * that promises more rows than the data can hold fails before any allocation. */
    if ((size_t)h * 4 > c.n - c.at)
        return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: truncated: %ld rows need at least %ld bytes, %zu left", what,
                           h, 4 * h, c.n - c.at);
    unsigned char* row = malloc((size_t)w * 4);
    if (!row) return dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", what);
    if ((st = alloc_image((int)w, (int)h, out, what))) {
        free(row);
        return st;
    }
    for (int y = 0; y < h; ++y) {
        if ((st = read_scanline(&c, (int)w, row, y))) {
            free(row);
            dynem_image_free(out);
            return st;
        }
        int dst = ys == '-' ? y : (int)h - 1 - y; /* "+Y" stores the bottom row first */
        float* o = out->rgb + (size_t)dst * w * 3;
        for (int x = 0; x < w; ++x)
            if (rgbe_to_float(row + 4 * x, o + 3 * x, 1.0 / exposure)) {
                free(row);
                dynem_image_free(out);
                return dynem__fail(NULL, DYNEM_ERROR_FORMAT,
                                   "%s: pixel (%d, %d) is not a finite float after dividing by EXPOSURE %g", what, x,
                                   dst, exposure);
            }
    }
    free(row);
    return DYNEM_OK;
}

/* ---- PFM --------------------------------------------------------------------------------- */

static int pfm_token(cursor* c, char* buf, size_t cap)
{
    while (c->at < c->n && isspace(c->p[c->at])) c->at++;
    size_t k = 0;
    while (c->at < c->n && !isspace(c->p[c->at])) {
        if (k + 1 >= cap) return -1;
        buf[k++] = (char)c->p[c->at++];
    }
    buf[k] = 0;
    return k ? 0 : -1;
}

static dynem_status decode_pfm(const unsigned char* data, size_t size, dynem_image* out)
{
    const char* what = "PFM";
    cursor c = {data, size, 0};
    char t[64];
    if (pfm_token(&c, t, sizeof t) || (strcmp(t, "PF") && strcmp(t, "Pf")))
        return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: missing PF/Pf signature", what);
    int channels = t[1] == 'F' ? 3 : 1;
    long dims[2];
    for (int k = 0; k < 2; ++k) {
        char* end;
        errno = 0;
        if (pfm_token(&c, t, sizeof t)) return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: truncated header", what);
        dims[k] = strtol(t, &end, 10);
        if (*end || errno) return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: bad size '%s'", what, t);
    }
    dynem_status st = check_size(dims[0], dims[1], what);
    if (st) return st;
    char* end;
    if (pfm_token(&c, t, sizeof t)) return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: truncated header", what);
    double scale = strtod(t, &end);
    if (*end || scale == 0.0 || !isfinite(scale))
        return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: bad scale/endianness '%s'", what, t);
    if (c.at >= c.n || !isspace(c.p[c.at])) return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: truncated header", what);
    c.at++; /* exactly one whitespace byte before the raster */
    int w = (int)dims[0], h = (int)dims[1];
    size_t need = (size_t)w * h * channels * 4;
    if (c.n - c.at < need)
        return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: truncated raster (%zu of %zu bytes)", what, c.n - c.at, need);
    if ((st = alloc_image(w, h, out, what))) return st;
    int little = scale < 0;
    const unsigned char* p = c.p + c.at;
    for (int y = 0; y < h; ++y) {
        float* o = out->rgb + (size_t)(h - 1 - y) * w * 3; /* PFM rows run bottom to top */
        for (int x = 0; x < w; ++x)
            for (int ch = 0; ch < 3; ++ch) {
                const unsigned char* b = p + ((size_t)(y * (size_t)w + x) * channels + (channels == 3 ? ch : 0)) * 4;
                uint32_t u = little ? (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 | (uint32_t)b[3] << 24
                                    : (uint32_t)b[3] | (uint32_t)b[2] << 8 | (uint32_t)b[1] << 16 | (uint32_t)b[0] << 24;
                float f;
                memcpy(&f, &u, 4);
                o[3 * x + ch] = f;
            }
    }
    return DYNEM_OK;
}

/* ---- OpenEXR (OpenEXRCore) --------------------------------------------------------------- */

typedef struct exr_mem {
    const unsigned char* p;
    size_t n;
    char msg[256];
} exr_mem;

static int64_t exr_mem_read(exr_const_context_t ctx, void* user, void* buf, uint64_t sz, uint64_t off,
                            exr_stream_error_func_ptr_t err)
{
    (void)ctx, (void)err;
    exr_mem* m = user;
    if (off >= m->n) return 0;
    uint64_t k = m->n - off < sz ? m->n - off : sz;
    memcpy(buf, m->p + off, k);
    return (int64_t)k;
}

static int64_t exr_mem_size(exr_const_context_t ctx, void* user)
{
    (void)ctx;
    return (int64_t)((exr_mem*)user)->n;
}

static void exr_quiet(exr_const_context_t ctx, exr_result_t code, const char* msg)
{
    /* Keep the first message for our own error text instead of printing to stderr. */
    exr_mem* m = NULL;
    if (exr_get_user_data(ctx, (void**)&m) == EXR_ERR_SUCCESS && m && !m->msg[0])
        snprintf(m->msg, sizeof m->msg, "%s: %s", exr_get_error_code_as_string(code), msg ? msg : "");
}

static dynem_status exr_fail(exr_mem* m, exr_result_t rv, const char* step)
{
    return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "OpenEXR: %s failed: %s", step,
                       m->msg[0] ? m->msg : exr_get_default_error_message(rv));
}

/* Channel slot: 0,1,2 = R,G,B; 3 = Y; 4 = A; -1 = ignored. Accepts "R" or "layer.R". */
static int exr_slot(const char* name)
{
    const char* dot = strrchr(name, '.');
    const char* base = dot ? dot + 1 : name;
    if (!strcmp(base, "R")) return 0;
    if (!strcmp(base, "G")) return 1;
    if (!strcmp(base, "B")) return 2;
    if (!strcmp(base, "Y")) return 3;
    if (!strcmp(base, "A")) return 4;
    return -1;
}

/* Where the chunks go: straight into the output image (R, G, B interleaved, or Y into
 * channel 0 and replicated at the end), alpha thresholded into the known mask. Only a
 * chunk-sized scratch is extra (a sink for unwanted channels + the chunk's alpha), so the
 * decode needs the output's 12 bytes per pixel (+1 with alpha), no full-size planes. */
typedef struct exr_target {
    float* rgb;
    uint8_t* known; /* NULL: no alpha wanted */
    int W, H, grey;
    float* scratch;
    size_t scratch_cap; /* floats */
} exr_target;

static exr_result_t exr_grow_scratch(exr_target* t, size_t floats)
{
    if (floats <= t->scratch_cap) return EXR_ERR_SUCCESS;
    float* s = realloc(t->scratch, floats * sizeof *s);
    if (!s) return EXR_ERR_OUT_OF_MEMORY;
    t->scratch = s, t->scratch_cap = floats;
    return EXR_ERR_SUCCESS;
}

static void exr_route(exr_coding_channel_info_t* ch, uint8_t* ptr, int32_t pixel_stride, int32_t line_stride)
{
    ch->decode_to_ptr = ptr;
    ch->user_pixel_stride = pixel_stride;
    ch->user_line_stride = line_stride;
    ch->user_data_type = EXR_PIXEL_FLOAT;
    ch->user_bytes_per_element = sizeof(float);
}

/* Decodes one chunk whose top-left pixel is (x0, y0) of the data window. */
static exr_result_t exr_chunk(exr_context_t ctx, const exr_chunk_info_t* ci, int x0, int y0, exr_target* t)
{
    exr_decode_pipeline_t dec = EXR_DECODE_PIPELINE_INITIALIZER;
    exr_result_t rv = exr_decoding_initialize(ctx, 0, ci, &dec);
    if (rv != EXR_ERR_SUCCESS) return rv;
    int cw = 1, chh = 1; /* the largest channel extent: the scratch layout */
    for (int c = 0; c < dec.channel_count; ++c) {
        const exr_coding_channel_info_t* ch = &dec.channels[c];
        if (ch->width < 0 || ch->height < 0 || x0 + ch->width > t->W || y0 + ch->height > t->H) {
            exr_decoding_destroy(ctx, &dec);
            return EXR_ERR_CORRUPT_CHUNK;
        }
        cw = ch->width > cw ? ch->width : cw, chh = ch->height > chh ? ch->height : chh;
    }
    size_t area = (size_t)cw * chh;
    if ((rv = exr_grow_scratch(t, 2 * area))) {
        exr_decoding_destroy(ctx, &dec);
        return rv;
    }
    float* sink = t->scratch; /* unwanted channels: skipping them (NULL) trips some
                                 OpenEXRCore 3.1 unpackers */
    float* alpha = t->scratch + area;
    int alpha_w = 0, alpha_h = 0;
    for (int c = 0; c < dec.channel_count; ++c) {
        exr_coding_channel_info_t* ch = &dec.channels[c];
        int slot = ch->x_samples == 1 && ch->y_samples == 1 ? exr_slot(ch->channel_name) : -1;
        int to_rgb = t->grey ? slot == 3 : slot >= 0 && slot < 3;
        if (to_rgb)
            exr_route(ch, (uint8_t*)(t->rgb + 3 * ((size_t)y0 * t->W + x0) + (t->grey ? 0 : slot)),
                      3 * sizeof(float), (int32_t)(3 * sizeof(float) * t->W));
        else if (slot == 4 && t->known)
            exr_route(ch, (uint8_t*)alpha, sizeof(float), (int32_t)(sizeof(float) * cw)), alpha_w = ch->width,
                alpha_h = ch->height;
        else
            exr_route(ch, (uint8_t*)sink, sizeof(float), (int32_t)(sizeof(float) * cw));
    }
    rv = exr_decoding_choose_default_routines(ctx, 0, &dec);
    if (rv == EXR_ERR_SUCCESS) rv = exr_decoding_run(ctx, 0, &dec);
    exr_decoding_destroy(ctx, &dec);
    if (rv == EXR_ERR_SUCCESS) /* alpha → known mask (the EM file convention: A = 1 known) */
        for (int y = 0; y < alpha_h; ++y)
            for (int x = 0; x < alpha_w; ++x)
                t->known[(size_t)(y0 + y) * t->W + x0 + x] = alpha[(size_t)y * cw + x] > 0.5f;
    return rv;
}

static dynem_status exr_read_all(exr_context_t ctx, exr_mem* m, int y_min, exr_target* t)
{
    exr_storage_t storage;
    exr_result_t rv = exr_get_storage(ctx, 0, &storage);
    if (rv) return exr_fail(m, rv, "exr_get_storage");
    if (storage == EXR_STORAGE_SCANLINE) {
        int32_t lines;
        if ((rv = exr_get_scanlines_per_chunk(ctx, 0, &lines)) || lines < 1)
            return exr_fail(m, rv, "exr_get_scanlines_per_chunk");
        for (long y = y_min; y < (long)y_min + t->H; y += lines) {
            exr_chunk_info_t ci;
            if ((rv = exr_read_scanline_chunk_info(ctx, 0, (int)y, &ci))) return exr_fail(m, rv, "reading a scanline chunk");
            int y0 = ci.start_y - y_min;
            if (y0 < 0 || y0 >= t->H) return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "OpenEXR: chunk outside the data window");
            if ((rv = exr_chunk(ctx, &ci, 0, y0, t))) return exr_fail(m, rv, "decoding a scanline chunk");
        }
        return DYNEM_OK;
    }
    if (storage == EXR_STORAGE_TILED) {
        int32_t tw, th;
        if ((rv = exr_get_tile_sizes(ctx, 0, 0, 0, &tw, &th)) || tw < 1 || th < 1)
            return exr_fail(m, rv, "exr_get_tile_sizes");
        for (int ty = 0; ty < (t->H + th - 1) / th; ++ty)
            for (int tx = 0; tx < (t->W + tw - 1) / tw; ++tx) {
                exr_chunk_info_t ci;
                if ((rv = exr_read_tile_chunk_info(ctx, 0, tx, ty, 0, 0, &ci))) return exr_fail(m, rv, "reading a tile");
                if ((rv = exr_chunk(ctx, &ci, tx * tw, ty * th, t))) return exr_fail(m, rv, "decoding a tile");
            }
        return DYNEM_OK;
    }
    return dynem__fail(NULL, DYNEM_ERROR_UNSUPPORTED, "OpenEXR: deep images are not supported");
}

/* Which of R, G, B (bits 0-2), Y (3), A (4) the header lists at full resolution. */
static unsigned exr_channels_present(exr_context_t ctx)
{
    const exr_attr_chlist_t* list = NULL;
    unsigned seen = 0;
    if (exr_get_channels(ctx, 0, &list) || !list) return 0;
    for (int c = 0; c < list->num_channels; ++c) {
        const exr_attr_chlist_entry_t* e = &list->entries[c];
        int slot = e->x_sampling == 1 && e->y_sampling == 1 && e->name.str ? exr_slot(e->name.str) : -1;
        if (slot >= 0) seen |= 1u << slot;
    }
    return seen;
}

static dynem_status decode_exr(const unsigned char* data, size_t size, dynem_image* out)
{
    exr_mem m = {data, size, {0}};
    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    init.user_data = &m;
    init.read_fn = exr_mem_read;
    init.size_fn = exr_mem_size;
    init.error_handler_fn = exr_quiet;
    init.max_image_width = MAX_SIDE;
    init.max_image_height = MAX_SIDE;
    exr_context_t ctx = NULL;
    exr_result_t rv = exr_start_read(&ctx, "<memory>", &init);
    if (rv != EXR_ERR_SUCCESS) {
        exr_finish(&ctx);
        return exr_fail(&m, rv, "exr_start_read");
    }
    exr_attr_box2i_t dw;
    dynem_status st = DYNEM_OK;
    exr_target t = {0};
    if ((rv = exr_get_data_window(ctx, 0, &dw))) {
        st = exr_fail(&m, rv, "exr_get_data_window");
        goto done;
    }
    long W = (long)dw.max.x - dw.min.x + 1, H = (long)dw.max.y - dw.min.y + 1;
    if ((st = check_size(W, H, "OpenEXR"))) goto done;
    int32_t chunks = 0;
    /* Each chunk has an 8-byte offset-table entry: a file too short for its own table is
     * truncated, whatever its header says (fail before allocating the image). */
    if ((rv = exr_get_chunk_count(ctx, 0, &chunks)) || chunks < 1 || (size_t)chunks * 8 > size) {
        st = dynem__fail(NULL, DYNEM_ERROR_FORMAT, "OpenEXR: truncated: %d chunks do not fit in %zu bytes", chunks, size);
        goto done;
    }
    unsigned seen = exr_channels_present(ctx);
    int rgb = (seen & 7) == 7, grey = (seen & 8) != 0;
    if (!rgb && !grey) {
        st = dynem__fail(NULL, DYNEM_ERROR_UNSUPPORTED, "OpenEXR: no full-resolution R,G,B or Y channels");
        goto done;
    }
    if ((st = alloc_image((int)W, (int)H, out, "OpenEXR"))) goto done;
    size_t n = (size_t)W * H;
    if ((seen & 16) && !(out->known = calloc(n, 1))) {
        st = dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "OpenEXR: out of memory for the %ldx%ld alpha mask", W, H);
        goto done;
    }
    t = (exr_target){.rgb = out->rgb, .known = out->known, .W = (int)W, .H = (int)H, .grey = !rgb};
    if ((st = exr_read_all(ctx, &m, dw.min.y, &t))) goto done;
    if (t.grey)
        for (size_t i = 0; i < n; ++i) out->rgb[3 * i + 1] = out->rgb[3 * i + 2] = out->rgb[3 * i];
done:
    if (st) dynem_image_free(out);
    free(t.scratch);
    exr_finish(&ctx);
    return st;
}

/* ---- entry points ------------------------------------------------------------------------ */

dynem_status dynem_image_decode(const void* data, size_t size, dynem_image* out)
{
    if (!out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_image_decode: out is NULL");
    memset(out, 0, sizeof *out);
    if (!data && size) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_image_decode: data is NULL");
    if (size == 0) return dynem__fail(NULL, DYNEM_ERROR_FORMAT, "image: empty (0-byte) input");
    switch (dynem_image_sniff(data, size)) {
    case DYNEM_IMAGE_RADIANCE: return decode_radiance(data, size, out);
    case DYNEM_IMAGE_PFM: return decode_pfm(data, size, out);
    case DYNEM_IMAGE_EXR: return decode_exr(data, size, out);
    default:
        return dynem__fail(NULL, DYNEM_ERROR_FORMAT,
                           "image: unknown format (expected Radiance '#?', PFM 'PF'/'Pf' or OpenEXR magic)");
    }
}

/* Reads a whole regular file of at most DYNEM_IMAGE_MAX_FILE_BYTES. Opened non-blocking
 * and checked with fstat before any read, so a FIFO, a device (/dev/zero) or a
 * directory fails at once instead of blocking or reading without end. */
static dynem_status read_regular_file(const char* path, unsigned char** out, size_t* out_size)
{
    *out = NULL, *out_size = 0;
    int fd = open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) return dynem__fail(NULL, DYNEM_ERROR_IO, "%s: cannot open: %s", path, strerror(errno));
    struct stat sb;
    dynem_status st = DYNEM_OK;
    if (fstat(fd, &sb))
        st = dynem__fail(NULL, DYNEM_ERROR_IO, "%s: cannot stat: %s", path, strerror(errno));
    else if (!S_ISREG(sb.st_mode))
        st = dynem__fail(NULL, DYNEM_ERROR_IO, "%s: not a regular file (%s)", path,
                         S_ISDIR(sb.st_mode) ? "a directory" : S_ISFIFO(sb.st_mode) ? "a FIFO" : "a device or socket");
    else if ((uint64_t)sb.st_size > DYNEM_IMAGE_MAX_FILE_BYTES)
        st = dynem__fail(NULL, DYNEM_ERROR_FORMAT, "%s: %lld bytes, larger than the %llu-byte image file limit", path,
                         (long long)sb.st_size, (unsigned long long)DYNEM_IMAGE_MAX_FILE_BYTES);
    size_t n = st ? 0 : (size_t)sb.st_size, got = 0;
    unsigned char* buf = st ? NULL : malloc(n ? n : 1);
    if (!st && !buf) st = dynem__fail(NULL, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory for %zu bytes", path, n);
    while (!st && got < n) {
        ssize_t k = read(fd, buf + got, n - got);
        if (k < 0 && errno == EINTR) continue;
        if (k <= 0) st = dynem__fail(NULL, DYNEM_ERROR_IO, "%s: read error after %zu of %zu bytes", path, got, n);
        else got += (size_t)k;
    }
    close(fd);
    if (st) {
        free(buf);
        return st;
    }
    *out = buf, *out_size = n;
    return DYNEM_OK;
}

dynem_status dynem_image_load(const char* path, dynem_image* out)
{
    if (!out) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_image_load: out is NULL");
    memset(out, 0, sizeof *out);
    if (!path) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_image_load: path is NULL");
    unsigned char* buf = NULL;
    size_t n = 0;
    dynem_status st = read_regular_file(path, &buf, &n);
    if (st) return st;
    st = dynem_image_decode(buf, n, out);
    free(buf);
    if (st) {
        char msg[1024];
        snprintf(msg, sizeof msg, "%s", dynem_last_error());
        return dynem__fail(NULL, st, "%s: %s", path, msg);
    }
    return DYNEM_OK;
}
