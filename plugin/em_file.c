/* em_file.c — EM files: OpenEXR (OpenEXRCore C API), scanline, ZIP compression, float
 * channels R, G, B (linear colour, reference colour space), A (1 = known texel, 0 =
 * unknown) and Z (range from the origin, metres; 0 where unknown), attribute
 * "dynemOrigin" (v3f, world metres). Row 0 = top, as in memory. */
#include "internal.h"
#include "dynem/acquire.h"

#include <openexr.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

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

dynem_status dynem_em_write_exr(dynem_context* ctx, const char* path, const dynem_em_view* em)
{
    const char* fn = "dynem_em_write_exr";
    if (!path || !em || !em->colour || !em->depth || !em->known)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    if (em->width < 1 || em->height < 1 || em->width > 65536 || em->height > 65536)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: size %dx%d out of range", fn, em->width, em->height);
    exr_message[0] = 0;
    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    init.error_handler_fn = on_exr_error;
    exr_context_t f = NULL;
    exr_result_t rv = exr_start_write(&f, path, EXR_WRITE_FILE_DIRECTLY, &init);
    if (rv != EXR_ERR_SUCCESS) return exr_fail(ctx, fn, path, rv);
    const int W = em->width, H = em->height;
    float* alpha = NULL;
    exr_encode_pipeline_t enc = EXR_ENCODE_PIPELINE_INITIALIZER;
    bool enc_init = false;
    int part = 0;
    rv = exr_add_part(f, "em", EXR_STORAGE_SCANLINE, &part);
    if (!rv) rv = exr_initialize_required_attr_simple(f, part, W, H, EXR_COMPRESSION_ZIP);
    const char* names[] = {"A", "B", "G", "R", "Z"};
    for (int c = 0; c < 5 && !rv; ++c) rv = exr_add_channel(f, part, names[c], EXR_PIXEL_FLOAT, EXR_PERCEPTUALLY_LINEAR, 1, 1);
    exr_attr_v3f_t o = {.x = em->origin[0], .y = em->origin[1], .z = em->origin[2]};
    if (!rv) rv = exr_attr_set_v3f(f, part, "dynemOrigin", &o);
    if (!rv) rv = exr_write_header(f);
    int32_t lpc = 1;
    if (!rv) rv = exr_get_scanlines_per_chunk(f, part, &lpc);
    if (!rv) {
        alpha = malloc((size_t)W * lpc * sizeof(float));
        if (!alpha) {
            exr_finish(&f);
            return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
        }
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
            const uint8_t* base;
            int32_t pixel_stride = 4, line_stride = 4 * W;
            switch (ch->channel_name[0]) {
            case 'A': base = (const uint8_t*)alpha; break;
            case 'R': base = (const uint8_t*)(em->colour + row0 * 3 + 0), pixel_stride = 12, line_stride = 12 * W; break;
            case 'G': base = (const uint8_t*)(em->colour + row0 * 3 + 1), pixel_stride = 12, line_stride = 12 * W; break;
            case 'B': base = (const uint8_t*)(em->colour + row0 * 3 + 2), pixel_stride = 12, line_stride = 12 * W; break;
            default: base = (const uint8_t*)(em->depth + row0); break;
            }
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
    if (enc_init) exr_encoding_destroy(f, &enc);
    free(alpha);
    exr_result_t fin = exr_finish(&f);
    if (rv) return exr_fail(ctx, fn, path, rv);
    if (fin) return exr_fail(ctx, fn, path, fin);
    return DYNEM_OK;
}

dynem_status dynem_em_read_exr(dynem_context* ctx, const char* path, int* width, int* height, float** out_colour,
                               float** out_depth, uint8_t** out_known, float origin[3])
{
    const char* fn = "dynem_em_read_exr";
    if (!path || !width || !height) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL argument", fn);
    exr_message[0] = 0;
    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    init.error_handler_fn = on_exr_error;
    exr_context_t f = NULL;
    exr_result_t rv = exr_start_read(&f, path, &init);
    if (rv) return exr_fail(ctx, fn, path, rv);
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
    struct stat file_info;
    if (!rv) rv = exr_get_chunk_count(f, 0, &chunks);
    /* Each chunk has an 8-byte offset-table entry: a header-only file fails here, before
     * the W·H allocations. */
    if (rv || stat(path, &file_info) || chunks < 1 || (long long)chunks * 8 > (long long)file_info.st_size) {
        exr_finish(&f);
        return dynem__fail(ctx, DYNEM_ERROR_FORMAT, "%s: %s is truncated (%d chunks)", fn, path, chunks);
    }
    if (storage != EXR_STORAGE_SCANLINE || W < 1 || H < 1 || W > 65536 || H > 65536 || W * H > (1L << 28) ||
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
    exr_decode_pipeline_t dec = EXR_DECODE_PIPELINE_INITIALIZER;
    bool dec_init = false;
    for (long y = dw.min.y; y <= dw.max.y && !rv; y += lpc) {
        exr_chunk_info_t ci;
        rv = exr_read_scanline_chunk_info(f, 0, (int)y, &ci);
        if (rv) break;
        rv = dec_init ? exr_decoding_update(f, 0, &ci, &dec) : exr_decoding_initialize(f, 0, &ci, &dec);
        if (rv) break;
        size_t row0 = (size_t)(ci.start_y - dw.min.y) * W;
        if (ci.start_y < dw.min.y || ci.start_y - dw.min.y + ci.height > H) {
            rv = EXR_ERR_CORRUPT_CHUNK;
            break;
        }
        for (int c = 0; c < dec.channel_count; ++c) {
            exr_coding_channel_info_t* ch = &dec.channels[c];
            uint8_t* base = NULL;
            int32_t ps = 4, ls = 4 * (int32_t)W;
            if (ch->channel_name && ch->channel_name[0] && !ch->channel_name[1]) {
                switch (ch->channel_name[0]) {
                case 'A': base = (uint8_t*)(alpha + row0); break;
                case 'R': base = (uint8_t*)(colour + row0 * 3 + 0), ps = 12, ls = 12 * (int32_t)W; break;
                case 'G': base = (uint8_t*)(colour + row0 * 3 + 1), ps = 12, ls = 12 * (int32_t)W; break;
                case 'B': base = (uint8_t*)(colour + row0 * 3 + 2), ps = 12, ls = 12 * (int32_t)W; break;
                case 'Z': base = (uint8_t*)(depth + row0); break;
                }
            }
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

/* Acquirer state files: being written (issue 16, item 4). */
dynem_status dynem_acquirer_save(const dynem_acquirer* acq, const char* path)
{
    (void)acq, (void)path;
    return dynem__fail(NULL, DYNEM_ERROR_UNSUPPORTED, "dynem_acquirer_save: not implemented yet");
}

dynem_status dynem_acquirer_load(dynem_acquirer* acq, const char* path)
{
    (void)acq, (void)path;
    return dynem__fail(NULL, DYNEM_ERROR_UNSUPPORTED, "dynem_acquirer_load: not implemented yet");
}
