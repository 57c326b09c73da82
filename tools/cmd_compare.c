/* cmd_compare.c — `dynem compare`: golden-image and not-blank checks for PNG frames
 * (tests of `dynem render`, the demo's first frame, replay frames). */
#include "cli.h"
#include "frame_io.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* Blank = (almost) one colour: fewer than 8 distinct grey levels or RGB std-dev < 2. */
static int is_blank(const uint8_t* p, int w, int h, double* stddev, int* levels)
{
    size_t n = (size_t)w * h;
    double sum = 0, sum2 = 0;
    unsigned char seen[256] = {0};
    *levels = 0;
    for (size_t i = 0; i < n; ++i)
        for (int c = 0; c < 3; ++c) {
            double v = p[4 * i + c];
            sum += v, sum2 += v * v;
            if (!seen[p[4 * i + c]]) seen[p[4 * i + c]] = 1, ++*levels;
        }
    double mean = sum / (3.0 * n);
    *stddev = sqrt(fmax(0, sum2 / (3.0 * n) - mean * mean));
    return *levels < 8 || *stddev < 2;
}

DYNEM_COMMAND_OPTIONS(compare,
    {"--min-psnr", "DB", NULL, "fail when PSNR(A, B) is below DB"},
    {"--max-diff", "N", NULL, "fail when any channel differs by more than N (0..255)"},
    {"--not-blank", NULL, NULL, "fail when A is (almost) one colour"})

DYNEM_COMMAND(compare, "compare A.png [B.png] [--min-psnr DB] [--max-diff N] [--not-blank]",
              "compare two PNG frames (PSNR, max difference) or check one is not blank")
{
    const char *a_path = NULL, *b_path = NULL;
    double min_psnr = -1;
    long max_diff = -1;
    int not_blank = 0;
    for (int i = 1; i < argc; ++i) {
        if (!strcmp(argv[i], "--min-psnr")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v || dynem_cli_parse_double("--min-psnr", v, &min_psnr)) return 2;
        } else if (!strcmp(argv[i], "--max-diff")) {
            const char* v = dynem_cli_value(argc, argv, &i);
            if (!v || dynem_cli_parse_int("--max-diff", v, 0, 255, &max_diff)) return 2;
        } else if (!strcmp(argv[i], "--not-blank")) {
            not_blank = 1;
        } else if (argv[i][0] == '-') {
            return dynem_cli_unknown_option("compare", argv[i]);
        } else if (!a_path) a_path = argv[i];
        else if (!b_path) b_path = argv[i];
        else {
            fprintf(stderr, "dynem compare: at most two images\n");
            return 2;
        }
    }
    if (!a_path || (!b_path && !not_blank)) {
        fprintf(stderr, "usage: dynem compare A.png [B.png] [--min-psnr DB] [--max-diff N] [--not-blank]\n");
        return 2;
    }
    char err[512];
    int aw, ah, bw = 0, bh = 0, rc = 0;
    uint8_t *a = NULL, *b = NULL;
    if (dynem_frame_png_read(a_path, &aw, &ah, &a, err, sizeof err) ||
        (b_path && dynem_frame_png_read(b_path, &bw, &bh, &b, err, sizeof err))) {
        fprintf(stderr, "dynem compare: %s\n", err);
        free(a);
        return 1;
    }
    if (not_blank) {
        double sd;
        int levels;
        int blank = is_blank(a, aw, ah, &sd, &levels);
        printf("%s: %dx%d, %d distinct channel values, std-dev %.2f%s\n", a_path, aw, ah, levels, sd,
               blank ? " — BLANK" : "");
        rc |= blank;
    }
    if (b) {
        if (aw != bw || ah != bh) {
            printf("size differs: %dx%d vs %dx%d\n", aw, ah, bw, bh);
            rc = 1;
        } else {
            double se = 0;
            int worst = 0;
            for (size_t i = 0; i < (size_t)aw * ah; ++i)
                for (int c = 0; c < 3; ++c) {
                    int d = abs((int)a[4 * i + c] - (int)b[4 * i + c]);
                    worst = d > worst ? d : worst;
                    se += (double)d * d;
                }
            double mse = se / (3.0 * aw * ah), psnr = mse > 0 ? 10 * log10(255.0 * 255.0 / mse) : 99;
            int bad = (min_psnr >= 0 && psnr < min_psnr) || (max_diff >= 0 && worst > max_diff);
            printf("PSNR %.2f dB, max difference %d%s\n", psnr, worst, bad ? " — outside tolerance" : "");
            rc |= bad;
        }
    }
    free(a), free(b);
    return rc;
}
