/* cmd_sh.c — `dynem sh IMAGE`: SH radiance coefficients of a lat-long HDR image. */
#include "cli.h"
#include "cli_sh_image.h"
#include "dynem/sh.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int parse_window(const char* text, dynem_sh_window_kind* out)
{
    static const char* const names[] = {"none", "lanczos", "hann", "auto"};
    for (int k = 0; k < 4; ++k)
        if (text && !strcmp(text, names[k])) return *out = (dynem_sh_window_kind)k, 0;
    fprintf(stderr, "dynem sh: --window expects none, lanczos, hann or auto, got '%s'\n", text ? text : "");
    return -1;
}

static void print_coeffs(int bands, const float (*c)[3], const char* window, int json, double bound)
{
    if (json) {
        printf("{\"bands\": %d, \"window\": \"%s\", \"coeffs\": [", bands, window);
        for (int i = 0; i < bands * bands; ++i)
            printf("%s[%.9g, %.9g, %.9g]", i ? ", " : "", c[i][0], c[i][1], c[i][2]);
        printf("]}\n");
        return;
    }
    printf("# SH radiance coefficients, %d bands, window %s (index l(l+1)+m; polar axis +Y; linear RGB)\n", bands,
           window);
    if (bound >= 0) printf("# irradiance truncation bound (relative RMS): %.3g\n", bound);
    for (int l = 0; l < bands; ++l)
        for (int m = -l; m <= l; ++m) {
            const float* v = c[l * (l + 1) + m];
            printf("%2d %3d  %14.7g %14.7g %14.7g\n", l, m, v[0], v[1], v[2]);
        }
}

DYNEM_COMMAND_OPTIONS(sh,
    {"--bands", "N", "5", "SH bands to project, 1..16"},
    {"--tolerance", "T", NULL, "instead of --bands: the fewest bands whose irradiance truncation bound (relative RMS) is below T"},
    {"--window", "none|lanczos|hann|auto", "none", "deringing window applied to the coefficients"},
    {"--level", "L", "1", "the projector's level: 1 = exact; 2^k = cells of 2^k x 2^k texels (dynem/sh.h)"},
    {"--json", NULL, NULL, "print {\"bands\", \"window\", \"coeffs\"} (what dynem render --sh reads) instead of a table"})

DYNEM_COMMAND(sh, "sh IMAGE [--bands N | --tolerance T] [--window none|lanczos|hann|auto] [--level L] [--json]",
              "print the SH coefficients of a lat-long .hdr/.pfm/.exr (EXR alpha = known mask)")
{
    const char* path = NULL;
    long bands = 0, level = 1; /* --level: the projector's (sh.h); 1 = exact */
    double tolerance = -1;
    dynem_sh_window_kind window = DYNEM_SH_WINDOW_NONE;
    const char* window_name = "none";
    int json = 0;
    for (int i = 1; i < argc; ++i) {
        const char* v;
        if (!strcmp(argv[i], "--bands")) {
            if (!(v = dynem_cli_value(argc, argv, &i)) || dynem_cli_parse_int("--bands", v, 1, DYNEM_SH_MAX_BANDS, &bands))
                return 2;
        } else if (!strcmp(argv[i], "--tolerance")) {
            if (!(v = dynem_cli_value(argc, argv, &i)) || dynem_cli_parse_double("--tolerance", v, &tolerance)) return 2;
            if (tolerance < 0) {
                fprintf(stderr, "dynem sh: --tolerance must be >= 0\n");
                return 2;
            }
        } else if (!strcmp(argv[i], "--window")) {
            if (!(v = dynem_cli_value(argc, argv, &i)) || parse_window(v, &window)) return 2;
            window_name = v;
        } else if (!strcmp(argv[i], "--level")) {
            if (!(v = dynem_cli_value(argc, argv, &i)) || dynem_cli_parse_int("--level", v, 1, 4096, &level)) return 2;
        } else if (!strcmp(argv[i], "--json")) {
            json = 1;
        } else if (argv[i][0] == '-' && argv[i][1]) {
            return dynem_cli_unknown_option("sh", argv[i]);
        } else if (!path) {
            path = argv[i];
        } else {
            fprintf(stderr, "dynem sh: more than one IMAGE\n");
            return 2;
        }
    }
    if (!path) {
        fprintf(stderr, "usage: dynem sh IMAGE [--bands N | --tolerance T] [--window none|lanczos|hann|auto] [--level L] "
                        "[--json]\n");
        return 2;
    }
    if (bands && tolerance >= 0) {
        fprintf(stderr, "dynem sh: --bands and --tolerance are exclusive\n");
        return 2;
    }
    int project_bands = tolerance >= 0 ? DYNEM_SH_MAX_BANDS : (bands ? (int)bands : 5);
    float c[DYNEM_SH_MAX_COEFFS][3];
    double bound = -1;
    int out_bands = project_bands;
    if (dynem_cli_sh_project_image(path, project_bands, (int)level, c) ||
        (tolerance >= 0 && dynem_sh_bands_for_tolerance(project_bands, (const float (*)[3])c, tolerance, &out_bands, &bound)) ||
        dynem_sh_window(out_bands, c, window, 0, NULL)) {
        fprintf(stderr, "dynem sh: %s\n", dynem_last_error());
        return 1;
    }
    print_coeffs(out_bands, (const float (*)[3])c, window_name, json, bound);
    return 0;
}
