/* cmd_translate.c — `dynem translate`: an EM file (em.exr, as `dynem replay` writes it)
 * seen from a new origin (dynem/translate.h), written out, and compared with a ground
 * truth EM file (data loss and correlation, the paper's Fig. 9 measures). */
#include "cli.h"
#include "dynem/acquire.h"
#include "dynem/translate.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct em_file {
    int w, h;
    float *colour, *depth;
    uint8_t* known;
    float origin[3];
} em_file;

static int read_em(dynem_context* ctx, const char* path, em_file* e)
{
    if (dynem_em_read_exr(ctx, path, &e->w, &e->h, &e->colour, &e->depth, &e->known, e->origin) == DYNEM_OK) return 0;
    fprintf(stderr, "dynem translate: %s: %s\n", path, dynem_last_error());
    return 1;
}

static dynem_em_view view_of(const em_file* e)
{
    dynem_em_view v = {.width = e->w, .height = e->h, .colour = e->colour, .depth = e->depth, .known = e->known};
    memcpy(v.origin, e->origin, sizeof v.origin);
    for (size_t i = 0; i < (size_t)e->w * e->h; ++i) v.known_count += e->known[i] != 0;
    return v;
}

static void free_em(em_file* e) { dynem_em_free(e->colour), dynem_em_free(e->depth), dynem_em_free(e->known); }

static int parse_vec3(const char* opt, const char* v, float out[3])
{
    char extra;
    if (v && sscanf(v, "%f,%f,%f%c", &out[0], &out[1], &out[2], &extra) == 3 && isfinite(out[0]) &&
        isfinite(out[1]) && isfinite(out[2]))
        return 0;
    fprintf(stderr, "dynem translate: %s wants X,Y,Z (metres, finite)\n", opt);
    return 1;
}

typedef struct options {
    const char *in, *out, *truth;
    float to[3];
    int have_to, by;
    dynem_translate_desc d;
} options;

static int parse(int argc, char** argv, options* o)
{
    for (int i = 1; i < argc; ++i) {
        const char* a = argv[i];
        if (!strcmp(a, "--to") || !strcmp(a, "--by")) {
            if (parse_vec3(a, dynem_cli_value(argc, argv, &i), o->to)) return 2;
            o->have_to = 1, o->by = a[2] == 'b';
        } else if (!strcmp(a, "--op")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (v && !strcmp(v, "reproject")) o->d.op = DYNEM_TRANSLATE_REPROJECT;
            else if (v && !strcmp(v, "gardner")) o->d.op = DYNEM_TRANSLATE_GARDNER;
            else return fprintf(stderr, "dynem translate: --op is reproject or gardner\n"), 2;
        } else if (!strcmp(a, "--gardner-radius")) {
            double r;
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v || dynem_cli_parse_double_range(a, v, 1e-3, 1e6, &r)) return 2;
            o->d.gardner_radius = (float)r;
        } else if (!strcmp(a, "--threads")) {
            long t;
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v || dynem_cli_parse_int(a, v, 1, 64, &t)) return 2;
            o->d.threads = (int)t;
        } else if (!strcmp(a, "--out") || !strcmp(a, "--truth")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v) return 2;
            *(a[2] == 'o' ? &o->out : &o->truth) = v;
        } else if (a[0] == '-') {
            return dynem_cli_unknown_option("translate", a);
        } else if (!o->in) {
            o->in = a;
        } else {
            return fprintf(stderr, "dynem translate: one input EM\n"), 2;
        }
    }
    if (!o->in || !o->have_to)
        return fprintf(stderr, "usage: dynem translate EM.exr --to X,Y,Z | --by DX,DY,DZ [--op reproject|gardner] "
                               "[--gardner-radius M] [--threads N] [--out OUT.exr] [--truth TRUTH.exr]\n"),
               2;
    return 0;
}

/* Prints the comparison with the truth file; 0 on success. */
static int compare(dynem_context* ctx, const char* path, const dynem_em_view* got)
{
    em_file t = {0};
    if (read_em(ctx, path, &t)) return 1;
    dynem_em_view tv = view_of(&t);
    dynem_em_metrics m = {.struct_size = sizeof m};
    dynem_status st = dynem_em_compare(got, &tv, &m);
    if (st == DYNEM_OK)
        printf("data loss %.6f  correlation %.6f (r %.6f g %.6f b %.6f)  overlap %.4f sr\n", m.data_loss,
               m.correlation, m.correlation_rgb[0], m.correlation_rgb[1], m.correlation_rgb[2], m.overlap_sr);
    else fprintf(stderr, "dynem translate: %s\n", dynem_last_error());
    free_em(&t);
    return st != DYNEM_OK;
}

DYNEM_COMMAND_OPTIONS(translate,
    {"--to", "X,Y,Z", NULL, "the new origin, world metres (this or --by is required)"},
    {"--by", "DX,DY,DZ", NULL, "the new origin relative to the EM's"},
    {"--op", "reproject|gardner", "reproject", "depth reprojection, or Gardner et al.'s operator"},
    {"--gardner-radius", "M", "1", "Gardner operator: the distance every surface is assumed at, metres"},
    {"--threads", "N", "1", "worker threads, 1..64"},
    {"--out", "OUT.exr", NULL, "write the translated EM"},
    {"--truth", "TRUTH.exr", NULL, "compare with a ground-truth EM: data loss and correlation"})

DYNEM_COMMAND(translate,
              "translate EM.exr --to X,Y,Z | --by DX,DY,DZ [--op reproject|gardner] [--gardner-radius M] "
              "[--threads N] [--out OUT.exr] [--truth TRUTH.exr]",
              "an EM seen from a new origin (paper §6.2); with --truth, data loss and correlation")
{
    options o = {.d = {.struct_size = sizeof(dynem_translate_desc)}};
    int rc = parse(argc, argv, &o);
    if (rc) return rc;
    dynem_context* ctx = NULL;
    em_file in = {0};
    if (dynem_context_create(NULL, &ctx) != DYNEM_OK || read_em(ctx, o.in, &in)) {
        dynem_context_destroy(ctx);
        return 1;
    }
    if (o.by)
        for (int k = 0; k < 3; ++k) o.to[k] += in.origin[k];
    size_t n = (size_t)in.w * in.h;
    dynem_em_buffers out = {.width = in.w, .height = in.h, .colour = malloc(n * 3 * sizeof(float)),
                            .depth = malloc(n * sizeof(float)), .known = malloc(n)};
    dynem_translate_stats ts = {.struct_size = sizeof ts};
    dynem_em_view iv = view_of(&in);
    dynem_status st = out.colour && out.depth && out.known ? dynem_em_translate(&o.d, &iv, o.to, &out, &ts)
                                                            : DYNEM_ERROR_OUT_OF_MEMORY;
    if (st != DYNEM_OK) {
        fprintf(stderr, "dynem translate: %s\n", dynem_last_error());
        rc = 1;
    } else {
        printf("origin %g,%g,%g -> %g,%g,%g (%s): known %u -> %u texels, %.4f -> %.4f sr covered, %u occluded, "
               "%u gap-filled\n",
               in.origin[0], in.origin[1], in.origin[2], o.to[0], o.to[1], o.to[2],
               o.d.op == DYNEM_TRANSLATE_GARDNER ? "gardner" : "reproject", iv.known_count, out.known_count,
               ts.covered_in_sr, ts.covered_out_sr, ts.occluded, ts.gap_filled);
        dynem_em_view ov = {.width = out.width, .height = out.height, .colour = out.colour, .depth = out.depth,
                            .known = out.known, .known_count = out.known_count};
        memcpy(ov.origin, out.origin, sizeof ov.origin);
        if (o.out && dynem_em_write_exr(ctx, o.out, &ov) != DYNEM_OK) {
            fprintf(stderr, "dynem translate: %s: %s\n", o.out, dynem_last_error());
            rc = 1;
        }
        if (!rc && o.truth) rc = compare(ctx, o.truth, &ov);
    }
    free(out.colour), free(out.depth), free(out.known);
    free_em(&in);
    dynem_context_destroy(ctx);
    return rc;
}
