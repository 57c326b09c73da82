/* cmd_bake.c — `dynem bake`: per-vertex SH transfer + shadow plane into a glTF binary. */
#include "cli.h"
#include "dynem/bake.h"

#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

typedef struct progress_state {
    struct timespec start;
    int tty;
    int last_width;
} progress_state;

static double since(const struct timespec* t0)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (now.tv_sec - t0->tv_sec) + (now.tv_nsec - t0->tv_nsec) * 1e-9;
}

/* A bar with ETA on a terminal; nothing otherwise (the summary line follows). */
static int on_progress(uint64_t done, uint64_t total, void* user)
{
    progress_state* p = user;
    if (!p->tty || total == 0) return 0;
    double frac = (double)done / (double)total, el = since(&p->start);
    double eta = frac > 0.001 ? el * (1.0 - frac) / frac : 0.0;
    char bar[41];
    int fill = (int)(frac * 40);
    for (int i = 0; i < 40; ++i) bar[i] = i < fill ? '#' : '.';
    bar[40] = 0;
    fprintf(stderr, "\r[%s] %5.1f%%  %6.1f s  ETA %6.1f s ", bar, 100 * frac, el, eta);
    if (done >= total) fputc('\n', stderr);
    fflush(stderr);
    return 0;
}

DYNEM_COMMAND_OPTIONS(bake,
    {"-o", "OUT.glb", NULL, "output glTF binary (.glb; required)"},
    {"--bands", "N", "5", "SH bands of the transfer, 1..8"},
    {"--rays", "R", "1024", "rays per vertex (the maximum with --adaptive)"},
    {"--bounces", "B", "0", "interreflection bounces, 0..16"},
    {"--plane", "RES", "32", "shadow plane quads per side; 0 = no shadow plane"},
    {"--margin", "M", "0.5", "shadow plane margin around the footprint, times the largest extent"},
    {"--threads", "T", "all cores", "worker threads"},
    {"--seed", "S", "0", "ray scramble seed"},
    {"--albedo", "A|R,G,B", "0.8", "surface albedo for --bounces (times the base colour), in [0, 1]"},
    {"--adaptive", "TOL", NULL, "stop a vertex once its estimated RMS error / free T00 < TOL (off by default)"},
    {"--uniform", NULL, NULL, "uniform hemisphere sampling instead of cosine-weighted"},
    {"--plain", NULL, NULL, "plain Monte Carlo estimator instead of free transfer minus occluded part"},
    {"--quantize", NULL, NULL, "write the transfer as normalised 16-bit integers (smaller file)"},
    {"--draco", NULL, NULL, "write Draco-compressed (KHR_draco_mesh_compression)"},
    {"--draco-bits", "N", "12", "with --draco: quantisation bits of the transfer attributes, 1..30"},
    {"--draco-position-bits", "N", "14", "with --draco: position bits, 1..30"},
    {"--draco-normal-bits", "N", "10", "with --draco: normal bits (octahedral), 2..30"},
    {"--draco-texcoord-bits", "N", "12", "with --draco: texture coordinate and other float attribute bits, 1..30"})

DYNEM_COMMAND(bake,
              "bake IN -o OUT.glb [--bands N] [--rays R] [--bounces B] [--plane RES] [--threads T] [--seed S] "
              "[--albedo R,G,B] [--quantize] [--uniform] [--plain] [--adaptive TOL] [--margin M] [--draco [--draco-bits N] "
              "[--draco-position-bits N] [--draco-normal-bits N] [--draco-texcoord-bits N]]",
              "bake SH visibility transfer and a shadow plane into a glTF binary")
{
    const char *in = NULL, *outp = NULL;
    dynem_bake_desc d = {0};
    dynem_glb_write_options wo = {0};
    for (int i = 1; i < argc; ++i) {
        const char* a = argv[i];
        long v;
        double x;
        if (!strcmp(a, "-o")) {
            if (!(outp = dynem_cli_value(argc, argv, &i))) return 2;
        } else if (!strcmp(a, "--bands")) {
            if (dynem_cli_parse_int(a, dynem_cli_value(argc, argv, &i), 1, DYNEM_BAKE_MAX_BANDS, &v)) return 2;
            d.bands = (int)v;
        } else if (!strcmp(a, "--rays")) {
            if (dynem_cli_parse_int(a, dynem_cli_value(argc, argv, &i), 1, 1 << 24, &v)) return 2;
            d.rays = (int)v;
        } else if (!strcmp(a, "--bounces")) {
            if (dynem_cli_parse_int(a, dynem_cli_value(argc, argv, &i), 0, 16, &v)) return 2;
            d.bounces = (int)v;
        } else if (!strcmp(a, "--plane")) {
            if (dynem_cli_parse_int(a, dynem_cli_value(argc, argv, &i), 0, 4096, &v)) return 2;
            d.plane_resolution = v ? (int)v : -1; /* --plane 0: no plane */
        } else if (!strcmp(a, "--threads")) {
            if (dynem_cli_parse_int(a, dynem_cli_value(argc, argv, &i), 1, 1024, &v)) return 2;
            d.threads = (int)v;
        } else if (!strcmp(a, "--seed")) {
            if (dynem_cli_parse_int(a, dynem_cli_value(argc, argv, &i), 0, 0x7FFFFFFFL, &v)) return 2;
            d.seed = (uint64_t)v;
        } else if (!strcmp(a, "--margin")) {
            if (dynem_cli_parse_double_range(a, dynem_cli_value(argc, argv, &i), 0, 100, &x)) return 2;
            d.plane_margin = (float)x;
        } else if (!strcmp(a, "--adaptive")) {
            if (dynem_cli_parse_double_range(a, dynem_cli_value(argc, argv, &i), 1e-6, 1, &x)) return 2;
            d.adaptive = 1, d.tolerance = (float)x;
        } else if (!strcmp(a, "--albedo")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            float rgb[3];
            char tail;
            int n = v ? sscanf(v, "%f,%f,%f%c", &rgb[0], &rgb[1], &rgb[2], &tail) : 0;
            if (n == 1) rgb[1] = rgb[2] = rgb[0];
            if (n != 1 && n != 3) {
                fprintf(stderr, "dynem bake: --albedo expects A or R,G,B in [0, 1]\n");
                return 2;
            }
            memcpy(d.albedo, rgb, sizeof rgb);
        } else if (!strcmp(a, "--quantize")) {
            wo.quantize = 1;
        } else if (!strcmp(a, "--draco")) {
            wo.draco = 1;
        } else if (!strcmp(a, "--draco-bits") || !strcmp(a, "--draco-position-bits") || !strcmp(a, "--draco-normal-bits") ||
                   !strcmp(a, "--draco-texcoord-bits")) {
            long lo = !strcmp(a, "--draco-normal-bits") ? 2 : 1; /* octahedral normals: 2 bits at least */
            if (dynem_cli_parse_int(a, dynem_cli_value(argc, argv, &i), lo, DYNEM_DRACO_MAX_BITS, &v)) return 2;
            int* dst = !strcmp(a, "--draco-bits")            ? &wo.draco_transfer_bits
                       : !strcmp(a, "--draco-position-bits") ? &wo.draco_position_bits
                       : !strcmp(a, "--draco-normal-bits")   ? &wo.draco_normal_bits
                                                             : &wo.draco_texcoord_bits;
            *dst = (int)v;
        } else if (!strcmp(a, "--uniform")) {
            d.sampling = DYNEM_BAKE_SAMPLING_UNIFORM;
        } else if (!strcmp(a, "--plain")) {
            d.estimator = DYNEM_BAKE_ESTIMATOR_PLAIN;
        } else if (a[0] == '-') {
            return dynem_cli_unknown_option("bake", a);
        } else if (!in) {
            in = a;
        } else {
            fprintf(stderr, "dynem bake: more than one input ('%s')\n", a);
            return 2;
        }
    }
    if (!in || !outp) {
        fprintf(stderr, "usage: dynem bake IN -o OUT.glb [options]\n");
        return 2;
    }
    if (!wo.draco && (wo.draco_transfer_bits || wo.draco_position_bits || wo.draco_normal_bits || wo.draco_texcoord_bits)) {
        fprintf(stderr, "dynem bake: --draco-*-bits need --draco\n");
        return 2;
    }
    if (wo.draco && wo.quantize) {
        fprintf(stderr, "dynem bake: --quantize and --draco are exclusive (Draco quantises the transfer itself)\n");
        return 2;
    }
    dynem_asset* asset = NULL;
    if (dynem_asset_load(NULL, in, NULL, &asset) != DYNEM_OK) {
        fprintf(stderr, "dynem bake: %s\n", dynem_last_error());
        return 1;
    }
    progress_state ps = {.tty = isatty(2)};
    clock_gettime(CLOCK_MONOTONIC, &ps.start);
    d.progress = on_progress, d.progress_user_data = &ps;
    dynem_bake_result* r = NULL;
    int rc = 0;
    if (dynem_bake(NULL, asset, &d, &r) != DYNEM_OK || dynem_bake_write_glb_ex(NULL, asset, r, &wo, outp) != DYNEM_OK) {
        fprintf(stderr, "dynem bake: %s\n", dynem_last_error());
        rc = 1;
    } else {
        const dynem_asset_report* rep = &asset->report;
        double rays = (double)r->stats.rays_traced;
        printf("bake: %u vertices, %u plane vertices, %d bands, %d rays/vertex%s, %.2f Mrays traced "
               "(%.2f M skipped, %.2f M saved), %.2f s, %.2f Mrays/s, %d threads; "
               "degenerate %u, nan %u, duplicate %u -> %s\n",
               asset->vertex_count, r->plane_vertex_count, r->bands, r->desc.rays, r->desc.adaptive ? " (adaptive)" : "",
               rays * 1e-6, r->stats.rays_skipped * 1e-6, r->stats.rays_saved * 1e-6, r->stats.seconds,
               r->stats.seconds > 0 ? rays * 1e-6 / r->stats.seconds : 0.0, r->stats.threads, rep->degenerate_triangles,
               rep->nan_vertices, rep->duplicate_vertices, outp);
        if (r->stats.coarse_vertices)
            fprintf(stderr, "dynem bake: warning: %u vertices lie so far from the origin that their ray offsets "
                            "exceed a tenth of their edges (move the asset near the origin)\n",
                    r->stats.coarse_vertices);
    }
    dynem_bake_result_free(r);
    dynem_asset_free(asset);
    return rc;
}
