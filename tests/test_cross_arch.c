/* test_cross_arch.c — results agree across architectures and compilers: the EM colour
 * of a synthetic sweep (tests/support/synth.h, fixed seed), its SH coefficients and a
 * bake's transfer (the cavity mesh with a shadow plane, fixed seed) are written to
 * $DYNEM_BUILD_DIR/cross_arch.txt and compared with a reference written the same way by
 * another build: $DYNEM_CROSS_ARCH_REF (CMake cache DYNEM_CROSS_ARCH_REF_FILE; in a cross
 * build by default build/cross_arch.txt, the x86-64 GCC release tree's own run; none in a
 * native tree). Skipped (77) when there is no reference, or it is absent.
 *
 * Tolerances (issue 18): EM colour within 1e-5 relative (per texel: the largest channel
 * difference over the reference texel's largest channel), SH coefficients within 1e-6 of
 * the largest coefficient, transfer within 1e-6 absolute; the known masks must be equal.
 * The measured largest differences are printed either way (docs/ARM64.md). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dynem/acquire.h"
#include "dynem/bake.h"
#include "dynem/sh.h"
#include "meshgen.h"
#include "synth.h"

#define EM_TOLERANCE 1e-5
#define SH_TOLERANCE 1e-6
#define TRANSFER_TOLERANCE 1e-6

/* The sweep: small enough for qemu (a few seconds), long enough that the colour
 * correction, the surface rules and the hole filling all run. */
#define SEED 5
#define FRAMES 40
#define DW 112
#define DH 86
#define CW 160
#define CH 120
#define EMW 256
#define EMH 128
#define BANDS 5
#define BAKE_SEED 12345u

#define FORMAT "dynem-cross-arch 1"

typedef struct results {
    int em_width, em_height;
    uint8_t* known;         /* W·H */
    float* colour;          /* W·H·3 */
    float correction[12];
    int bands;
    float sh[BANDS * BANDS][3];
    uint32_t transfer_count, plane_count; /* floats */
    float* transfer;        /* vertex transfer, then nothing else */
    float* plane;           /* plane_transfer_with */
} results;

static results mine, ref;

static void results_free(results* r)
{
    free(r->known);
    free(r->colour);
    free(r->transfer);
    free(r->plane);
    memset(r, 0, sizeof *r);
}

static int acquire_sweep(results* r)
{
    dynem__synth_desc sd = {.seed = SEED, .frames = FRAMES, .depth_width = DW, .depth_height = DH,
                            .colour_width = CW, .colour_height = CH};
    dynem__synth* s = dynem__synth_create(&sd);
    dynem__synth_frame f;
    dynem_acquirer_desc ad = {.struct_size = sizeof ad, .depth_width = DW, .depth_height = DH, .em_width = EMW,
                              .em_height = EMH};
    dynem_acquirer* acq = NULL;
    dynem_context* ctx = NULL;
    if (!s || !dynem__synth_frame_alloc(s, &f)) return -1;
    dynem__synth_origin(s, ad.origin);
    int rc = !dynem_context_create(NULL, &ctx) && !dynem_acquirer_create(ctx, &ad, &acq) ? 0 : -1;
    for (int i = 0; i < FRAMES && !rc; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame d;
        dynem__synth_render(s, i, &f);
        dynem__synth_colour_desc(s, &f, &c);
        dynem__synth_depth_desc(&f, &d);
        if (dynem_acquirer_submit_colour(acq, &c) || dynem_acquirer_submit_depth(acq, &d)) rc = -1;
    }
    dynem_em_view v;
    dynem_colour_correction cc;
    if (!rc && !dynem_acquirer_em(acq, &v) && !dynem_acquirer_correction(acq, &cc)) {
        size_t n = (size_t)v.width * v.height;
        r->em_width = v.width;
        r->em_height = v.height;
        r->known = malloc(n);
        r->colour = malloc(n * 3 * sizeof(float));
        if (r->known && r->colour) {
            memcpy(r->known, v.known, n);
            memcpy(r->colour, v.colour, n * 3 * sizeof(float));
            memcpy(r->correction, cc.matrix, sizeof r->correction);
        } else {
            rc = -1;
        }
        dynem_sh_projector* p = NULL;
        dynem_sh_projector_desc pd = {.struct_size = sizeof pd, .width = v.width, .height = v.height, .bands = BANDS};
        r->bands = BANDS;
        if (rc || dynem_sh_projector_create(&pd, &p) || dynem_sh_projector_project(p, &v, r->sh)) rc = -1;
        dynem_sh_projector_destroy(p);
    } else {
        rc = -1;
    }
    dynem_acquirer_destroy(acq);
    dynem_context_destroy(ctx);
    dynem__synth_frame_free(&f);
    dynem__synth_destroy(s);
    return rc;
}

/* Cavity: every vertex is partly occluded, so the rays' hits (Embree) matter. */
static int bake_cavity(results* r)
{
    dynem_asset* a = NULL;
    dynem_bake_result* b = NULL;
    dynem_bake_desc d = {.struct_size = sizeof d, .bands = BANDS, .rays = 256, .plane_resolution = 8,
                         .seed = BAKE_SEED, .threads = 2};
    if (dynem__meshgen(NULL, "cavity", 2, &a) || dynem_bake(NULL, a, &d, &b)) {
        fprintf(stderr, "bake: %s\n", dynem_last_error());
        dynem_asset_free(a);
        return -1;
    }
    r->transfer_count = b->vertex_count * (uint32_t)(b->colour_channels * b->coeffs);
    r->plane_count = b->plane_vertex_count * (uint32_t)b->coeffs;
    r->transfer = malloc(r->transfer_count * sizeof(float));
    r->plane = malloc(r->plane_count * sizeof(float) + 1);
    int rc = r->transfer && r->plane ? 0 : -1;
    if (!rc) {
        memcpy(r->transfer, b->transfer, r->transfer_count * sizeof(float));
        memcpy(r->plane, b->plane_transfer_with, r->plane_count * sizeof(float));
    }
    dynem_bake_result_free(b);
    dynem_asset_free(a);
    return rc;
}

/* %a: hexadecimal floats, exact and independent of either libc's decimal conversion. */
static void write_floats(FILE* f, const char* name, const float* v, size_t n)
{
    fprintf(f, "%s %zu\n", name, n);
    for (size_t i = 0; i < n; ++i) fprintf(f, "%a\n", (double)v[i]);
}

static int results_write(const results* r, const char* path)
{
    FILE* f = fopen(path, "w");
    if (!f) return -1;
    size_t n = (size_t)r->em_width * r->em_height;
    fprintf(f, FORMAT "\nem %d %d\nknown ", r->em_width, r->em_height);
    for (size_t i = 0; i < n; ++i) fputc(r->known[i] ? '1' : '0', f);
    fputc('\n', f);
    write_floats(f, "colour", r->colour, n * 3);
    write_floats(f, "correction", r->correction, 12);
    write_floats(f, "sh", &r->sh[0][0], (size_t)r->bands * r->bands * 3);
    write_floats(f, "transfer", r->transfer, r->transfer_count);
    write_floats(f, "plane", r->plane, r->plane_count);
    return fclose(f) ? -1 : 0;
}

static int read_floats(FILE* f, const char* name, float* v, size_t n)
{
    char got[32];
    size_t count;
    if (fscanf(f, "%31s %zu", got, &count) != 2 || strcmp(got, name) || count != n) return -1;
    for (size_t i = 0; i < n; ++i) {
        double x;
        if (fscanf(f, "%la", &x) != 1) return -1;
        v[i] = (float)x;
    }
    return 0;
}

/* The reference must have this build's sizes (the same sweep and bake). */
static int results_read(results* r, const results* like, const char* path)
{
    FILE* f = fopen(path, "r");
    char line[64];
    int rc = -1;
    if (!f) return -1;
    size_t n = (size_t)like->em_width * like->em_height;
    *r = (results){.em_width = like->em_width, .em_height = like->em_height, .bands = like->bands,
                   .transfer_count = like->transfer_count, .plane_count = like->plane_count};
    r->known = malloc(n + 1);
    r->colour = malloc(n * 3 * sizeof(float));
    r->transfer = malloc(r->transfer_count * sizeof(float));
    r->plane = malloc(r->plane_count * sizeof(float) + 1);
    int w, h;
    char* mask = malloc(n + 2);
    if (r->known && r->colour && r->transfer && r->plane && mask && fgets(line, sizeof line, f) &&
        !strncmp(line, FORMAT "\n", sizeof FORMAT) && fscanf(f, "em %d %d known ", &w, &h) == 2 &&
        w == like->em_width && h == like->em_height && fread(mask, 1, n, f) == n) {
        rc = 0;
        for (size_t i = 0; i < n; ++i) {
            if (mask[i] != '0' && mask[i] != '1') rc = -1;
            r->known[i] = mask[i] == '1';
        }
        if (!rc && (read_floats(f, "colour", r->colour, n * 3) || read_floats(f, "correction", r->correction, 12) ||
                    read_floats(f, "sh", &r->sh[0][0], (size_t)r->bands * r->bands * 3) ||
                    read_floats(f, "transfer", r->transfer, r->transfer_count) ||
                    read_floats(f, "plane", r->plane, r->plane_count)))
            rc = -1;
    }
    free(mask);
    fclose(f);
    if (rc) results_free(r);
    return rc;
}

static void known_masks_agree(void** state)
{
    (void)state;
    size_t n = (size_t)mine.em_width * mine.em_height, differ = 0, known = 0;
    for (size_t i = 0; i < n; ++i) {
        differ += mine.known[i] != ref.known[i];
        known += ref.known[i] != 0;
    }
    printf("EM known texels: %zu in the reference, %zu differ\n", known, differ);
    assert_true(known > n / 4); /* the sweep saw most of the room */
    assert_int_equal(differ, 0);
}

static void em_colour_agrees(void** state)
{
    (void)state;
    size_t n = (size_t)mine.em_width * mine.em_height, over = 0, worst_texel = 0;
    double worst = 0;
    for (size_t i = 0; i < n; ++i) {
        if (!mine.known[i] || !ref.known[i]) continue;
        double scale = FLT_MIN, diff = 0;
        for (int c = 0; c < 3; ++c) {
            scale = fmax(scale, fabs(ref.colour[i * 3 + c]));
            diff = fmax(diff, fabs((double)mine.colour[i * 3 + c] - ref.colour[i * 3 + c]));
        }
        double rel = diff / scale;
        over += rel > EM_TOLERANCE;
        if (rel > worst) worst = rel, worst_texel = i;
    }
    printf("EM colour: largest relative difference %.3g (texel %zu), %zu texels over %.0e\n", worst, worst_texel,
           over, EM_TOLERANCE);
    assert_int_equal(over, 0);
}

static void colour_correction_agrees(void** state)
{
    (void)state;
    double worst = 0;
    /* a plain compare: fmax over this fixed-length loop crashes aarch64 GCC 12.2's
       vectoriser (internal compiler error in vect_transform_reduction) */
    for (int i = 0; i < 12; ++i) {
        double d = fabs((double)mine.correction[i] - ref.correction[i]);
        if (d > worst) worst = d;
    }
    printf("colour correction: largest difference %.3g\n", worst);
    assert_true(worst <= EM_TOLERANCE);
}

/* Largest |a − b| over the coefficients, and the largest |b|. */
static double sh_difference(const float (*a)[3], const float (*b)[3], int bands, double* largest)
{
    double worst = 0;
    *largest = 0;
    for (int k = 0; k < bands * bands; ++k)
        for (int c = 0; c < 3; ++c) {
            double d = fabs((double)a[k][c] - b[k][c]), m = fabs(b[k][c]);
            if (d > worst) worst = d;
            if (m > *largest) *largest = m;
        }
    return worst;
}

/* Both the SH of this build's own EM and, apart from the EM's differences, this build's
 * projection of the reference's EM. */
static void sh_agrees(void** state)
{
    (void)state;
    double largest, worst = sh_difference(mine.sh, ref.sh, mine.bands, &largest);
    printf("SH: largest difference %.3g of the largest coefficient %.4g (%.3g relative)\n", worst, largest,
           worst / largest);
    float of_ref[BANDS * BANDS][3];
    dynem_sh_projector* p = NULL;
    dynem_sh_projector_desc pd = {.struct_size = sizeof pd, .width = ref.em_width, .height = ref.em_height,
                                  .bands = ref.bands};
    dynem_em_view v = {.width = ref.em_width, .height = ref.em_height, .colour = ref.colour, .known = ref.known};
    assert_int_equal(dynem_sh_projector_create(&pd, &p), DYNEM_OK);
    assert_int_equal(dynem_sh_projector_project(p, &v, of_ref), DYNEM_OK);
    dynem_sh_projector_destroy(p);
    double same_em = sh_difference(of_ref, ref.sh, ref.bands, &largest);
    printf("SH of the reference's EM: largest difference %.3g (%.3g relative)\n", same_em, same_em / largest);
    assert_true(largest > 0);
    assert_true(worst <= SH_TOLERANCE * largest);
    assert_true(same_em <= SH_TOLERANCE * largest);
}

static double largest_difference(const float* a, const float* b, uint32_t n, uint32_t* over)
{
    double worst = 0;
    *over = 0;
    for (uint32_t i = 0; i < n; ++i) {
        double d = fabs((double)a[i] - b[i]);
        *over += d > TRANSFER_TOLERANCE;
        worst = fmax(worst, d);
    }
    return worst;
}

static void transfer_agrees(void** state)
{
    (void)state;
    uint32_t over_vertex, over_plane;
    double vertex = largest_difference(mine.transfer, ref.transfer, mine.transfer_count, &over_vertex);
    double plane = largest_difference(mine.plane, ref.plane, mine.plane_count, &over_plane);
    printf("transfer: largest difference %.3g (%u of %u over %.0e), plane %.3g (%u of %u)\n", vertex, over_vertex,
           mine.transfer_count, TRANSFER_TOLERANCE, plane, over_plane, mine.plane_count);
    assert_int_equal(over_vertex, 0);
    assert_int_equal(over_plane, 0);
}

static const char* env_or(const char* name, const char* fallback)
{
    const char* v = getenv(name);
    return v && *v ? v : fallback;
}

int main(void)
{
    char own[4096];
    snprintf(own, sizeof own, "%s/cross_arch.txt", env_or("DYNEM_BUILD_DIR", "."));
    if (acquire_sweep(&mine) || bake_cavity(&mine)) {
        fprintf(stderr, "test_cross_arch: computing the results failed: %s\n", dynem_last_error());
        return 1;
    }
    if (results_write(&mine, own)) {
        fprintf(stderr, "test_cross_arch: cannot write %s\n", own);
        return 1;
    }
    const char* reference = env_or("DYNEM_CROSS_ARCH_REF", "");
    if (!*reference || !strcmp(reference, own)) {
        printf("test_cross_arch: wrote %s; no other build's reference given (DYNEM_CROSS_ARCH_REF): skipped\n", own);
        results_free(&mine);
        return 77;
    }
    FILE* exists = fopen(reference, "r");
    if (!exists) {
        printf("test_cross_arch: wrote %s; the reference %s is absent (run the x86-64 release tree's "
               "test_cross_arch first): skipped\n", own, reference);
        results_free(&mine);
        return 77;
    }
    fclose(exists);
    if (results_read(&ref, &mine, reference)) {
        fprintf(stderr, "test_cross_arch: %s is not a result of this sweep and bake (format, sizes)\n", reference);
        results_free(&mine);
        return 1;
    }
    printf("test_cross_arch: %s against the reference %s\n", own, reference);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(known_masks_agree), cmocka_unit_test(em_colour_agrees),
        cmocka_unit_test(colour_correction_agrees), cmocka_unit_test(sh_agrees), cmocka_unit_test(transfer_agrees),
    };
    int failed = cmocka_run_group_tests(tests, NULL, NULL);
    results_free(&mine);
    results_free(&ref);
    return failed;
}
