/* test_bake.c — transfer and shadow plane against closed forms; import of procedural,
 * real (../shared/data/meshes) and malformed assets. Small ray counts: ASan stays fast. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cjson/cJSON.h>

#include "dynem/bake.h"
#include "dynem/sh.h"
#include "meshgen.h"

#define PI 3.14159265358979323846

static dynem_asset* gen(const char* kind, int detail)
{
    dynem_asset* a = NULL;
    assert_int_equal(dynem__meshgen(NULL, kind, detail, &a), DYNEM_OK);
    return a;
}

static dynem_bake_result* bake(const dynem_asset* a, dynem_bake_desc d)
{
    dynem_bake_result* r = NULL;
    dynem_status st = dynem_bake(NULL, a, &d, &r);
    if (st) fprintf(stderr, "bake failed: %s\n", dynem_last_error());
    assert_int_equal(st, DYNEM_OK);
    return r;
}

/* The closed form from the SH basis itself: T_lm = Â_l/π · Y_lm(n), Y in double from
 * dynem_sh_eval_basis_d (a wrong axis or a mirror in the baker gets it wrong). */
static void expected_free(int bands, const float nf[3], double* out)
{
    double n[3] = {nf[0], nf[1], nf[2]}, y[DYNEM_SH_MAX_COEFFS];
    assert_int_equal(dynem_sh_eval_basis_d(bands, n, y), DYNEM_OK);
    for (int l = 0; l < bands; ++l)
        for (int m = -l; m <= l; ++m) out[l * (l + 1) + m] = dynem_sh_cosine_lobe(l) / PI * y[l * (l + 1) + m];
}

static double band_energy(const float* t, int l)
{
    double e = 0;
    for (int m = -l; m <= l; ++m) e += (double)t[l * (l + 1) + m] * t[l * (l + 1) + m];
    return e;
}

/* Convex shapes: transfer = projected clamped cosine; energies 1 : 4/3 : 5/16 (band 0, 1, 2). */
static void check_convex(const char* kind, int detail)
{
    dynem_asset* a = gen(kind, detail);
    dynem_bake_desc d = {.rays = 2048, .plane_resolution = -1, .estimator = DYNEM_BAKE_ESTIMATOR_PLAIN, .bands = 3};
    dynem_bake_result* r = bake(a, d);
    assert_int_equal(r->stats.rays_occluded, 0); /* no self-shadowing acne at all */
    double worst1 = 0, worst2 = 0, worst_dc = 0, worst_c = 0;
    uint32_t oblique = 0; /* normals away from every axis */
    for (uint32_t i = 0; i < a->vertex_count; ++i) {
        const float* t = r->transfer + (size_t)i * r->coeffs;
        const float* nv = a->normals + 3 * (size_t)i;
        double ref[9];
        expected_free(3, nv, ref);
        for (int c = 0; c < 9; ++c) worst_c = fmax(worst_c, fabs(t[c] - ref[c]));
        oblique += fabsf(nv[0]) > 0.2f && fabsf(nv[1]) > 0.2f && fabsf(nv[2]) > 0.2f;
        double e0 = band_energy(t, 0);
        worst1 = fmax(worst1, fabs(band_energy(t, 1) / e0 - 4.0 / 3.0));
        worst2 = fmax(worst2, fabs(band_energy(t, 2) / e0 - 5.0 / 16.0));
        worst_dc = fmax(worst_dc, fabs(t[0] - 0.5 / sqrt(PI)));
    }
    fprintf(stderr, "%s plain: worst coefficient error %.2e (%.4f of Y00), %u oblique normals\n", kind, worst_c,
            worst_c / (0.5 / sqrt(PI)), oblique);
    assert_true(worst_c < 0.02 * 0.5 / sqrt(PI)); /* every coefficient, per vertex */
    if (!strcmp(kind, "sphere")) assert_true(oblique >= 20);
    assert_true(worst_dc < 2e-3);
    assert_true(worst1 < 0.02);
    assert_true(worst2 < 0.02);
    dynem_bake_result_free(r);
    /* complement estimator: exact for unoccluded vertices */
    d.estimator = DYNEM_BAKE_ESTIMATOR_COMPLEMENT, d.rays = 64;
    r = bake(a, d);
    for (uint32_t i = 0; i < a->vertex_count; ++i) {
        float ref[9];
        assert_int_equal(dynem_bake_free_transfer(3, a->normals + 3 * i, ref), DYNEM_OK);
        for (int c = 0; c < 9; ++c) assert_true(fabsf(r->transfer[i * 9 + c] - ref[c]) < 1e-6f);
    }
    assert_true(fabs(band_energy(r->transfer, 1) / band_energy(r->transfer, 0) - 4.0 / 3.0) < 1e-5);
    assert_true(fabs(band_energy(r->transfer, 2) / band_energy(r->transfer, 0) - 5.0 / 16.0) < 1e-5);
    dynem_bake_result_free(r);
    dynem_asset_free(a);
}

static void test_triangle_closed_form(void** s) { (void)s; check_convex("triangle", 0); }
static void test_sphere_closed_form(void** s) { (void)s; check_convex("sphere", 2); }

/* Uniform environment of radiance 1 (L_00 = 2√π) on an unoccluded vertex gives 1. */
static void test_free_transfer_is_albedo(void** s)
{
    (void)s;
    float n[3] = {0.3f, -0.5f, 0.8f}, t[64];
    assert_int_equal(dynem_bake_free_transfer(8, n, t), DYNEM_OK);
    assert_true(fabs(t[0] * 2 * sqrt(PI) - 1.0) < 1e-6);
    /* every coefficient against Â_l/π · Y_lm(n), for normals off every axis and plane */
    const float normals[][3] = {{0.3f, -0.5f, 0.8f}, {-0.7f, 0.2f, 0.1f}, {0.15f, 0.9f, -0.4f}, {-0.5f, -0.45f, -0.7f},
                                {0.6f, 0.6f, 0.52f}};
    for (size_t k = 0; k < sizeof normals / sizeof normals[0]; ++k) {
        float len = sqrtf(normals[k][0] * normals[k][0] + normals[k][1] * normals[k][1] + normals[k][2] * normals[k][2]);
        float u[3] = {normals[k][0] / len, normals[k][1] / len, normals[k][2] / len};
        double ref[64];
        expected_free(8, u, ref);
        assert_int_equal(dynem_bake_free_transfer(8, normals[k], t), DYNEM_OK); /* any length */
        for (int c = 0; c < 64; ++c) assert_true(fabs(t[c] - ref[c]) < 1e-6);
    }
    float zero[3] = {0, 0, 0};
    assert_int_equal(dynem_bake_free_transfer(8, zero, t), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_bake_free_transfer(9, n, t), DYNEM_ERROR_INVALID_ARGUMENT);
}

static void test_box_floor_is_dark(void** s)
{
    (void)s;
    dynem_asset* a = gen("box", 0);
    for (int plain = 0; plain < 2; ++plain) {
        dynem_bake_desc d = {.rays = 256, .plane_resolution = -1, .estimator = (dynem_bake_estimator)plain};
        dynem_bake_result* r = bake(a, d);
        for (uint32_t v = DYNEM_MESHGEN_BOX_FLOOR_FIRST; v < DYNEM_MESHGEN_BOX_FLOOR_FIRST + 3; ++v)
            for (int c = 0; c < r->coeffs; ++c) /* complement: the QMC error of the free part */
                assert_true(fabsf(r->transfer[v * r->coeffs + c]) < (plain ? 1e-7f : 0.005f));
        dynem_bake_result_free(r);
    }
    dynem_asset_free(a);
}

static double plane_alpha(const dynem_bake_result* r, uint32_t v)
{
    return 1.0 - r->plane_transfer_with[(size_t)v * r->coeffs] / r->plane_transfer_without[(size_t)v * r->coeffs];
}

static void test_disc_shadow_plane(void** s)
{
    (void)s;
    dynem_asset* a = gen("disc", 64);
    dynem_bake_desc d = {.rays = 1024, .plane_resolution = 20, .plane_margin = 5.0f, .bands = 3};
    dynem_bake_result* r = bake(a, d);
    assert_int_equal(r->plane_vertex_count, 21 * 21);
    uint32_t centre = 10 * 21 + 10;
    assert_true(fabsf(r->plane_positions[3 * centre]) < 1e-5f && fabsf(r->plane_positions[3 * centre + 2]) < 1e-5f);
    assert_true(fabsf(r->plane_positions[3 * centre + 1]) < 1e-6f); /* lowest point: y = 0 */
    double h = DYNEM_MESHGEN_DISC_HEIGHT, expect = 1.0 / (1.0 + h * h); /* R = 1; the 64-gon is a bit smaller */
    double got = plane_alpha(r, centre);
    assert_true(fabs(got - expect) < 0.02);
    assert_true(plane_alpha(r, 0) < 0.01); /* a corner, ~8 radii away */
    assert_true(plane_alpha(r, 21 * 21 - 1) < 0.01);
    dynem_bake_result_free(r);
    dynem_asset_free(a);
}

static void test_deterministic_across_threads(void** s)
{
    (void)s;
    dynem_asset* a = gen("disc", 32);
    dynem_bake_desc d = {.rays = 200, .plane_resolution = 8, .threads = 1, .seed = 42};
    dynem_bake_result* r1 = bake(a, d);
    d.threads = 3;
    dynem_bake_result* r3 = bake(a, d);
    assert_memory_equal(r1->transfer, r3->transfer, sizeof(float) * r1->vertex_count * r1->coeffs);
    assert_memory_equal(r1->plane_transfer_with, r3->plane_transfer_with, sizeof(float) * r1->plane_vertex_count * r1->coeffs);
    d.seed = 43;
    dynem_bake_result* r4 = bake(a, d);
    assert_true(memcmp(r1->plane_transfer_with, r4->plane_transfer_with, sizeof(float) * r1->plane_vertex_count * r1->coeffs));
    dynem_bake_result_free(r1), dynem_bake_result_free(r3), dynem_bake_result_free(r4);
    dynem_asset_free(a);
}

static double rms_vs(const dynem_bake_result* r, const dynem_bake_result* ref)
{
    double e = 0;
    size_t n = (size_t)ref->plane_vertex_count * ref->coeffs;
    for (size_t i = 0; i < n; ++i) e += pow(r->plane_transfer_with[i] - ref->plane_transfer_with[i], 2);
    return sqrt(e / n);
}

static void test_convergence_with_rays(void** s)
{
    (void)s;
    dynem_asset* a = gen("disc", 32);
    dynem_bake_desc d = {.rays = 8192, .plane_resolution = 10, .plane_margin = 1.0f, .bands = 3};
    dynem_bake_result* ref = bake(a, d);
    double err[3];
    int rays[3] = {32, 256, 2048};
    for (int k = 0; k < 3; ++k) {
        d.rays = rays[k], d.seed = 7;
        dynem_bake_result* r = bake(a, d);
        err[k] = rms_vs(r, ref);
        dynem_bake_result_free(r);
    }
    /* Monte Carlo would give a factor √8 ≈ 2.8 per step; demand at least 2 */
    assert_true(err[1] < err[0] / 2);
    assert_true(err[2] < err[1] / 2);
    dynem_bake_result_free(ref);
    dynem_asset_free(a);
}

/* RMS over the coefficients of one target's error against ref, in units of free T_00;
 * returns the RMS over all targets (vertices and plane), *worst the largest. */
static double adaptive_error(const dynem_bake_result* r, const dynem_bake_result* ref, double tol, double* worst,
                             uint32_t* over)
{
    const double t00 = 0.5 / sqrt(PI);
    double sum2 = 0;
    uint32_t n = 0;
    *worst = 0, *over = 0;
    for (int set = 0; set < 2; ++set) {
        uint32_t count = set ? r->plane_vertex_count : r->vertex_count;
        const float* got = set ? r->plane_transfer_with : r->transfer;
        const float* want = set ? ref->plane_transfer_with : ref->transfer;
        for (uint32_t v = 0; v < count; ++v) {
            double e2 = 0;
            for (int c = 0; c < r->coeffs; ++c)
                e2 += pow((double)got[(size_t)v * r->coeffs + c] - want[(size_t)v * r->coeffs + c], 2);
            double rms = sqrt(e2 / r->coeffs) / t00;
            sum2 += rms * rms, *worst = fmax(*worst, rms), n++, *over += rms > tol;
        }
    }
    return sqrt(sum2 / n);
}

static void test_adaptive_saves_rays(void** s)
{
    (void)s;
    dynem_asset* a = gen("disc", 32);
    /* the promise: RMS coefficient error ≲ tolerance · free T_00, against a fixed-count
     * bake at 8× the maximum (another seed: independent points) */
    dynem_bake_desc fd = {.rays = 16384, .plane_resolution = 10, .plane_margin = 1.0f, .seed = 99};
    dynem_bake_result* ref = bake(a, fd);
    const float tols[2] = {0.01f, 0.003f};
    uint64_t saved[2];
    for (int k = 0; k < 2; ++k) {
        dynem_bake_desc d = {.rays = 2048, .plane_resolution = 10, .plane_margin = 1.0f, .adaptive = 1, .tolerance = tols[k]};
        dynem_bake_result* r = bake(a, d);
        assert_true(r->stats.rays_saved > 0);
        assert_true(r->stats.rays_skipped > 0); /* plane rays that miss the disc's box */
        assert_int_equal(ref->coeffs, r->coeffs);
        double worst;
        uint32_t over;
        double all = adaptive_error(r, ref, tols[k], &worst, &over);
        saved[k] = r->stats.rays_saved;
        fprintf(stderr, "adaptive tol %.3f: RMS error %.4f of T00 (worst %.4f, %u targets above tol), %.0f%% rays saved\n",
                tols[k], all, worst, over,
                100.0 * r->stats.rays_saved / (double)(r->stats.rays_saved + r->stats.rays_traced + r->stats.rays_skipped));
        assert_true(all <= tols[k]);
        assert_true(worst <= 3 * tols[k]);
        dynem_bake_result_free(r);
    }
    assert_true(saved[1] < saved[0]); /* a tighter tolerance spends more */
    dynem_bake_result_free(ref);
    dynem_asset_free(a);
}

static void test_bad_desc(void** s)
{
    (void)s;
    dynem_asset* a = gen("triangle", 0);
    dynem_bake_result* r = NULL;
    dynem_bake_desc d = {.bands = 9};
    assert_int_equal(dynem_bake(NULL, a, &d, &r), DYNEM_ERROR_INVALID_ARGUMENT);
    d = (dynem_bake_desc){.rays = -1};
    assert_int_equal(dynem_bake(NULL, a, &d, &r), DYNEM_ERROR_INVALID_ARGUMENT);
    d = (dynem_bake_desc){.struct_size = sizeof d + 8};
    assert_true(dynem_bake(NULL, a, &d, &r) != DYNEM_OK);
    d = (dynem_bake_desc){.bounces = 17};
    assert_int_equal(dynem_bake(NULL, a, &d, &r), DYNEM_ERROR_INVALID_ARGUMENT);
    d = (dynem_bake_desc){.albedo = {2, 0, 0}};
    assert_int_equal(dynem_bake(NULL, a, &d, &r), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_bake(NULL, NULL, NULL, &r), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(r);
    dynem_asset_free(a);
}

/* Spherical cavity: direct = f, B bounces = f Σ_{k≤B} (ρ(1−f))^k, per colour channel. */
static void test_cavity_interreflection(void** s)
{
    (void)s;
    dynem_asset* a = gen("cavity", 3);
    /* f from the tessellation: the missing share of the icosphere's area */
    double kept = 0;
    for (uint32_t t = 0; t < a->index_count; t += 3) {
        const float *p0 = a->positions + 3 * a->indices[t], *p1 = a->positions + 3 * a->indices[t + 1],
                    *p2 = a->positions + 3 * a->indices[t + 2];
        double e1[3], e2[3];
        for (int k = 0; k < 3; ++k) e1[k] = p1[k] - p0[k], e2[k] = p2[k] - p0[k];
        double cx = e1[1] * e2[2] - e1[2] * e2[1], cy = e1[2] * e2[0] - e1[0] * e2[2], cz = e1[0] * e2[1] - e1[1] * e2[0];
        kept += 0.5 * sqrt(cx * cx + cy * cy + cz * cz);
    }
    dynem_asset* full = gen("sphere", 3);
    double all = 0;
    for (uint32_t t = 0; t < full->index_count; t += 3) {
        const float *p0 = full->positions + 3 * full->indices[t], *p1 = full->positions + 3 * full->indices[t + 1],
                    *p2 = full->positions + 3 * full->indices[t + 2];
        double e1[3], e2[3];
        for (int k = 0; k < 3; ++k) e1[k] = p1[k] - p0[k], e2[k] = p2[k] - p0[k];
        double cx = e1[1] * e2[2] - e1[2] * e2[1], cy = e1[2] * e2[0] - e1[0] * e2[2], cz = e1[0] * e2[1] - e1[1] * e2[0];
        all += 0.5 * sqrt(cx * cx + cy * cy + cz * cz);
    }
    dynem_asset_free(full);
    double f = 1 - kept / all;
    float rho[3] = {0.9f, 0.6f, 0.3f};
    dynem_bake_desc d = {.rays = 512, .plane_resolution = -1, .bands = 2, .bounces = 2,
                         .albedo = {rho[0], rho[1], rho[2]}};
    dynem_bake_result* r = bake(a, d);
    assert_int_equal(r->colour_channels, 3);
    double k00 = 2 * sqrt(PI); /* uniform radiance 1: E = T_00 · 2√π */
    for (int ch = 0; ch < 3; ++ch) {
        double x = rho[ch] * (1 - f), expect = f * (1 + x + x * x), sum = 0;
        int n = 0;
        for (uint32_t v = 0; v < a->vertex_count; ++v) {
            if (a->positions[3 * v + 1] > 0.3f) continue; /* away from the rim's tessellation */
            sum += r->transfer[(size_t)v * 3 * r->coeffs + ch * r->coeffs] * k00, n++;
        }
        fprintf(stderr, "cavity f %.3f, channel %d: mean %.4f, expected %.4f (%d vertices)\n", f, ch, sum / n, expect, n);
        assert_true(fabs(sum / n - expect) < 0.03);
    }
    /* written and read back as RGB */
    char path[] = "/tmp/dynem_test_rgb_XXXXXX";
    int fd = mkstemp(path);
    close(fd);
    assert_int_equal(dynem_bake_write_glb(NULL, a, r, path), DYNEM_OK);
    dynem_asset* b = NULL;
    assert_int_equal(dynem_asset_load(NULL, path, NULL, &b), DYNEM_OK);
    assert_int_equal(b->transfer_channels, 3);
    assert_memory_equal(b->transfer, r->transfer, sizeof(float) * 3 * r->coeffs * a->vertex_count);
    /* re-baked scalar over it: the RGB attributes are gone */
    dynem_bake_desc d1 = {.rays = 8, .plane_resolution = -1, .bands = 2};
    dynem_bake_result* r1 = bake(b, d1);
    assert_int_equal(dynem_bake_write_glb(NULL, b, r1, path), DYNEM_OK);
    dynem_asset* c = NULL;
    assert_int_equal(dynem_asset_load(NULL, path, NULL, &c), DYNEM_OK);
    assert_int_equal(c->transfer_channels, 1);
    assert_memory_equal(c->transfer, r1->transfer, sizeof(float) * r1->coeffs * a->vertex_count);
    unlink(path);
    dynem_asset_free(c), dynem_asset_free(b), dynem_bake_result_free(r1);
    dynem_bake_result_free(r);
    /* no bounces: the direct part alone */
    d.bounces = 0;
    r = bake(a, d);
    assert_int_equal(r->colour_channels, 1);
    double sum = 0;
    int n = 0;
    for (uint32_t v = 0; v < a->vertex_count; ++v)
        if (a->positions[3 * v + 1] <= 0.3f) sum += r->transfer[(size_t)v * r->coeffs] * k00, n++;
    assert_true(fabs(sum / n - f) < 0.02);
    dynem_bake_result_free(r);
    dynem_asset_free(a);
}

/* dynem_asset's fields are public: a hand-built one with a bad index, count or array is
 * refused before any read through it (ASan would catch an out-of-bounds read). */
static void test_bad_hand_built_asset(void** s)
{
    (void)s;
    dynem_asset* good = gen("triangle", 0); /* 3 vertices */
    uint32_t idx_far[3] = {0, 1, 7}, idx_huge[3] = {0, 0x40000000u, 2}, idx_tail[6] = {0, 1, 2, 0, 2, 3};
    struct {
        const uint32_t* indices;
        uint32_t index_count, vertex_count;
        int null_positions;
        dynem_status want;
        const char* message;
    } bad[] = {
        {idx_far, 3, 3, 0, DYNEM_ERROR_INVALID_ARGUMENT, "indices[2] = 7 out of range (vertex_count 3)"},
        {idx_huge, 3, 3, 0, DYNEM_ERROR_INVALID_ARGUMENT, "indices[1] = 1073741824 out of range"},
        {idx_tail, 6, 3, 0, DYNEM_ERROR_INVALID_ARGUMENT, "indices[5] = 3 out of range"}, /* in the 2nd triangle */
        {idx_tail, 4, 3, 0, DYNEM_ERROR_INVALID_ARGUMENT, "index_count 4 is not a multiple of 3"},
        {idx_tail, 3, 3, 1, DYNEM_ERROR_INVALID_ARGUMENT, "NULL positions"},
        {idx_tail, 3, 0x80000000u, 0, DYNEM_ERROR_OVERFLOW, "vertex_count 2147483648 too large"},
        {NULL, 3, 3, 0, DYNEM_ERROR_INVALID_ARGUMENT, "NULL"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
        dynem_asset a = *good; /* same arrays, other indices/counts */
        a.indices = bad[i].indices, a.index_count = bad[i].index_count, a.vertex_count = bad[i].vertex_count;
        if (bad[i].null_positions) a.positions = NULL;
        dynem_bake_result* r = NULL;
        dynem_bake_desc d = {.rays = 8, .plane_resolution = 2, .bands = 2};
        dynem_status st = dynem_bake(NULL, &a, &d, &r);
        if (st != bad[i].want) fprintf(stderr, "case %zu: status %d: %s\n", i, (int)st, dynem_last_error());
        assert_int_equal(st, bad[i].want);
        assert_null(r);
        if (!strstr(dynem_last_error(), bad[i].message)) fprintf(stderr, "case %zu: '%s'\n", i, dynem_last_error());
        assert_non_null(strstr(dynem_last_error(), bad[i].message));
    }
    /* the same struct with valid indices bakes */
    uint32_t ok_idx[3] = {0, 1, 2};
    dynem_asset a = *good;
    a.indices = ok_idx;
    dynem_bake_result* r = bake(&a, (dynem_bake_desc){.rays = 8, .plane_resolution = 2, .bands = 2});
    assert_true(fabsf(r->transfer[0] - 0.2821f) < 1e-3f);
    dynem_bake_result_free(r);
    dynem_asset_free(good);
}

/* ---- coordinate range and ray offsets -------------------------------------------- */
static const char* regress_path(const char* name)
{
    static char buf[1024];
    const char* dir = getenv("DYNEM_SOURCE_DIR");
    snprintf(buf, sizeof buf, "%s/tests/regress/%s", dir ? dir : DYNEM_SOURCE_DIR, name);
    return buf;
}

static dynem_status bake_status(const dynem_asset* a, dynem_bake_desc d, dynem_bake_result** r)
{
    *r = NULL;
    dynem_status st = dynem_bake(NULL, a, &d, r);
    if (st) assert_null(*r);
    return st;
}

static void assert_result_finite(const dynem_bake_result* r)
{
    size_t n = (size_t)r->vertex_count * r->coeffs * r->colour_channels;
    for (size_t i = 0; i < n; ++i) assert_true(isfinite(r->transfer[i]));
    for (size_t i = 0; i < 3 * (size_t)r->plane_vertex_count; ++i) assert_true(isfinite(r->plane_positions[i]));
    for (size_t i = 0; i < (size_t)r->plane_vertex_count * r->coeffs; ++i)
        assert_true(isfinite(r->plane_transfer_with[i]) && isfinite(r->plane_transfer_without[i]));
}

/* Coordinates beyond ±DYNEM_BAKE_MAX_COORDINATE are refused by name (Embree asserted on
 * the rays of a vertex at 1e20; 3e38 gave a NaN shadow plane). */
static void test_coordinate_range(void** s)
{
    (void)s;
    const struct {
        const char* file;
        const char* message;
    } bad[] = {
        {"C0-cavity-one-vertex-z-1e+20.glb", "vertex 5 at z = 1e+20 is outside the bake's coordinate range ±1e+15"},
        {"57-huge-coords-1e38.glb", "vertex 0 at x = 3e+38 is outside"},
    };
    dynem_bake_desc d = {.rays = 16, .bands = 2, .plane_resolution = 4};
    for (int i = 0; i < 2; ++i) {
        dynem_asset* a = NULL;
        assert_int_equal(dynem_asset_load(NULL, regress_path(bad[i].file), NULL, &a), DYNEM_OK);
        dynem_bake_result* r;
        assert_int_equal(bake_status(a, d, &r), DYNEM_ERROR_INVALID_ARGUMENT);
        if (!strstr(dynem_last_error(), bad[i].message)) fprintf(stderr, "%s: '%s'\n", bad[i].file, dynem_last_error());
        assert_non_null(strstr(dynem_last_error(), bad[i].message));
        dynem_asset_free(a);
    }
    /* a triangle at the limit bakes, with the widest plane margin, to finite numbers; just past it, refused */
    for (int k = 0; k < 2; ++k) {
        float m = k ? 2 * DYNEM_BAKE_MAX_COORDINATE : DYNEM_BAKE_MAX_COORDINATE;
        float p[] = {-m, 0, -m, 0, 0, m, m, 0, -m};
        dynem_asset* a = NULL;
        assert_int_equal(dynem_asset_from_arrays(NULL, p, NULL, 3, NULL, 0, &a), DYNEM_OK);
        dynem_bake_result* r;
        dynem_bake_desc wide = {.rays = 16, .bands = 2, .plane_resolution = 4, .plane_margin = 100};
        assert_int_equal(bake_status(a, wide, &r), k ? DYNEM_ERROR_INVALID_ARGUMENT : DYNEM_OK);
        if (!k) {
            assert_result_finite(r);
            assert_true(fabsf(r->transfer[0] - 0.2821f) < 1e-3f);
            dynem_bake_result_free(r);
        }
        dynem_asset_free(a);
    }
}

/* T00 of the cavity's inner vertices (y ≤ 0.3, as in test_cavity_interreflection). */
static double cavity_mean_t00(const dynem_asset* a, const dynem_bake_result* r, uint32_t skip_vertex)
{
    double sum = 0;
    int n = 0;
    for (uint32_t v = 0; v < a->vertex_count; ++v)
        if (v != skip_vertex && a->positions[3 * v + 1] <= 0.3f) sum += r->transfer[(size_t)v * r->coeffs], n++;
    return sum / n;
}

/* One cavity vertex moved to z = 1e6: the ray offset is per vertex, so the other
 * vertices keep their occlusion (the global offset put every origin outside the cavity:
 * T00 0.282, unoccluded). */
static void test_one_far_vertex_keeps_occlusion(void** s)
{
    (void)s;
    dynem_asset* clean = gen("cavity", 3);
    dynem_asset* moved = NULL;
    assert_int_equal(dynem_asset_load(NULL, regress_path("C0-cavity-one-vertex-z-1e+06.glb"), NULL, &moved), DYNEM_OK);
    assert_int_equal(moved->vertex_count, clean->vertex_count);
    assert_true(moved->positions[3 * 5 + 2] == 1e6f);
    dynem_bake_desc d = {.rays = 128, .bands = 2, .plane_resolution = 4};
    dynem_bake_result* rc = bake(clean, d);
    dynem_bake_result* rm = bake(moved, d);
    assert_result_finite(rm);
    double want = cavity_mean_t00(clean, rc, 5), got = cavity_mean_t00(moved, rm, 5);
    fprintf(stderr, "cavity T00: clean %.4f, one vertex at z = 1e6: %.4f\n", want, got);
    assert_true(want > 0.06 && want < 0.08); /* f ≈ 0.25 of the free 0.282 */
    assert_true(fabs(got - want) < 0.002);
    dynem_bake_result_free(rc), dynem_bake_result_free(rm);
    dynem_asset_free(clean), dynem_asset_free(moved);
}

static char g_warning[512];
static void capture_warning(dynem_log_level level, const char* message, void* user)
{
    (void)user;
    if (level == DYNEM_LOG_WARN) snprintf(g_warning, sizeof g_warning, "%s", message);
}

/* An asset far from the origin for its size has coarse float positions: its rays would
 * start off its surface and the bake would be silently unshadowed (T00 0.089 instead of
 * 0.070 at 1e5, the free 0.282 beyond). Mostly such vertices: refused; a few: a warning. */
static void test_far_from_origin_refused(void** s)
{
    (void)s;
    dynem_asset* cavity = gen("cavity", 3);
    uint32_t n = cavity->vertex_count, ni = cavity->index_count;
    float* p = malloc(sizeof(float) * 3 * (n + 3));
    uint32_t* idx = malloc(sizeof(uint32_t) * (ni + 3));
    memcpy(idx, cavity->indices, sizeof(uint32_t) * ni);
    for (uint32_t v = 0; v < 3 * n; ++v) p[v] = cavity->positions[v] + (v % 3 == 0 ? 1e5f : 0.0f);
    dynem_asset* far = NULL;
    assert_int_equal(dynem_asset_from_arrays(NULL, p, cavity->normals, n, idx, ni, &far), DYNEM_OK);
    dynem_bake_desc d = {.rays = 64, .bands = 2, .plane_resolution = -1};
    dynem_bake_result* r;
    assert_int_equal(bake_status(far, d, &r), DYNEM_ERROR_INVALID_ARGUMENT);
    fprintf(stderr, "%s\n", dynem_last_error());
    assert_non_null(strstr(dynem_last_error(), "too coarse"));
    assert_non_null(strstr(dynem_last_error(), "move the asset near the origin"));
    dynem_asset_free(far);
    /* the cavity in place plus one small triangle far away: baked, with a warning */
    memcpy(p, cavity->positions, sizeof(float) * 3 * n);
    const float tiny[9] = {1e4f, 0, 0, 1e4f, 0, 0.01f, 1e4f + 0.01f, 0, 0};
    memcpy(p + 3 * n, tiny, sizeof tiny);
    for (int k = 0; k < 3; ++k) idx[ni + k] = n + k;
    assert_int_equal(dynem_asset_from_arrays(NULL, p, NULL, n + 3, idx, ni + 3, &far), DYNEM_OK);
    dynem_context* ctx = NULL;
    dynem_context_desc cd = {.logger = {.func = capture_warning, .min_level = DYNEM_LOG_WARN}};
    assert_int_equal(dynem_context_create(&cd, &ctx), DYNEM_OK);
    g_warning[0] = 0;
    r = NULL;
    assert_int_equal(dynem_bake(ctx, far, &d, &r), DYNEM_OK);
    assert_non_null(strstr(g_warning, "3 of"));
    assert_non_null(strstr(g_warning, "less occluded"));
    assert_int_equal(r->stats.coarse_vertices, 3);
    assert_result_finite(r);
    dynem_bake_result_free(r);
    dynem_context_destroy(ctx);
    dynem_asset_free(far), dynem_asset_free(cavity);
    free(p), free(idx);
}

/* A hand-built asset's public bounds are not trusted (the plane and the ray offsets
 * come from the positions): NaN or huge bounds made NaN planes and invalid rays. */
static void test_lying_bounds(void** s)
{
    (void)s;
    dynem_asset* a = gen("sphere", 1);
    dynem_asset lie = *a;
    for (int k = 0; k < 3; ++k) lie.bounds_min[k] = -5, lie.bounds_max[k] = 5;
    dynem_bake_result* r = bake(&lie, (dynem_bake_desc){.rays = 16, .bands = 2, .plane_resolution = 4});
    assert_result_finite(r);
    assert_float_equal(r->plane_positions[1], a->bounds_min[1], 1e-6); /* the plane at the lowest vertex */
    dynem_bake_result_free(r);
    dynem_asset_free(a);
}

/* ---- import --------------------------------------------------------------------- */
static const char* kTri =
    "{\"asset\":{\"version\":\"2.0\"},\"buffers\":[{\"byteLength\":36,\"uri\":"
    "\"data:application/octet-stream;base64,AACAvwAAAAAAAIC/AAAAAAAAAAAAAIA/AACAPwAAAAAAAIC/\"}],"
    "\"bufferViews\":[{\"buffer\":0,\"byteLength\":36}],"
    "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":%s,\"type\":\"VEC3\","
    "\"min\":[-1,0,-1],\"max\":[1,0,1]}],"
    "\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":%s}%s}]}],"
    "\"nodes\":[{\"mesh\":0,\"translation\":[0,5,0],\"scale\":[2,2,2]}],\"scenes\":[{\"nodes\":[0]}]}";

static dynem_status load_json(const char* count, const char* attr, const char* extra, dynem_asset** out)
{
    char buf[2048];
    snprintf(buf, sizeof buf, kTri, count, attr, extra);
    return dynem_asset_load_memory(NULL, buf, strlen(buf), NULL, out);
}

static void test_import_data_uri_transform(void** s)
{
    (void)s;
    dynem_asset* a = NULL;
    assert_int_equal(load_json("3", "0", "", &a), DYNEM_OK);
    assert_int_equal(a->vertex_count, 3);
    assert_int_equal(a->index_count, 3); /* non-indexed → 0,1,2 */
    assert_true(fabsf(a->positions[0] + 2) < 1e-6f && fabsf(a->positions[1] - 5) < 1e-6f);
    assert_true(fabsf(a->normals[1] - 1) < 1e-6f); /* generated, +Y */
    assert_int_equal(a->report.generated_normals, 1);
    dynem_asset_free(a);
}

static void test_import_bad_inputs(void** s)
{
    (void)s;
    dynem_asset* a = NULL;
    assert_int_equal(load_json("4", "0", "", &a), DYNEM_ERROR_FORMAT);         /* reads past view */
    assert_int_equal(load_json("4294967295", "0", "", &a), DYNEM_ERROR_FORMAT); /* huge count */
    assert_int_equal(load_json("3", "7", "", &a), DYNEM_ERROR_FORMAT);         /* accessor out of range */
    assert_int_equal(load_json("3", "0", ",\"mode\":1", &a), DYNEM_ERROR_UNSUPPORTED);
    assert_int_equal(load_json("3", "0", ",\"indices\":5", &a), DYNEM_ERROR_FORMAT);
    assert_int_equal(load_json("3", "0", ",\"extensions\":{\"KHR_draco_mesh_compression\":{\"bufferView\":9,\"attributes\":{}}}", &a),
                     DYNEM_ERROR_FORMAT);
    assert_true(strlen(dynem_last_error()) > 10);
    const char junk[] = "glTF\x02\0\0\0\xff\xff\xff\x7f";
    assert_int_equal(dynem_asset_load_memory(NULL, junk, sizeof junk - 1, NULL, &a), DYNEM_ERROR_FORMAT);
    assert_int_equal(dynem_asset_load_memory(NULL, "XXXXnotgltf", 11, NULL, &a), DYNEM_ERROR_FORMAT);
    assert_int_equal(dynem_asset_load_memory(NULL, "DRACO\x02\x02\x01", 8, NULL, &a) != DYNEM_OK, 1);
    assert_int_equal(dynem_asset_load_memory(NULL, "", 0, NULL, &a), DYNEM_ERROR_FORMAT);
    assert_int_equal(dynem_asset_load(NULL, "/nonexistent/x.glb", NULL, &a), DYNEM_ERROR_IO);
    assert_int_equal(dynem_asset_load(NULL, NULL, NULL, &a), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_null(a);
}

/* Subtests skipped because ../shared/data is absent: main then exits 77 (skipped). */
static int data_absent;

static char* data_path(const char* name)
{
    static char buf[1024];
    const char* dir = getenv("DYNEM_DATA_DIR");
    snprintf(buf, sizeof buf, "%s/meshes/%s", dir ? dir : DYNEM_DATA_DIR, name);
    return access(buf, R_OK) == 0 ? buf : NULL;
}

/* For the skip message: where the file was looked for. */
static const char* missing_path(const char* name)
{
    static char buf[1024];
    const char* dir = getenv("DYNEM_DATA_DIR");
    snprintf(buf, sizeof buf, "%s/meshes/%s", dir ? dir : DYNEM_DATA_DIR, name);
    return buf;
}

static unsigned char* slurp(const char* path, size_t* n)
{
    FILE* f = fopen(path, "rb");
    assert_non_null(f);
    fseek(f, 0, SEEK_END);
    *n = (size_t)ftell(f);
    rewind(f);
    unsigned char* b = malloc(*n);
    assert_int_equal(fread(b, 1, *n, f), *n);
    fclose(f);
    return b;
}

/* KHR_mesh_quantization (UNSIGNED_SHORT positions, strided), indexed, one mesh on two
 * nodes (scale; 180° about Z: a mirror-free flip that turns the triangle to face -Y). */
static const char* kQuantized =
    "{\"asset\":{\"version\":\"2.0\"},\"extensionsUsed\":[\"KHR_mesh_quantization\"],"
    "\"extensionsRequired\":[\"KHR_mesh_quantization\"],\"buffers\":[{\"byteLength\":32,\"uri\":"
    "\"data:application/octet-stream;base64,AAAAAAAAAAABAAAAAgAAAAIAAAAAAAAAAAABAAIAAAA=\"}],"
    "\"bufferViews\":[{\"buffer\":0,\"byteLength\":24,\"byteStride\":8,\"target\":34962},"
    "{\"buffer\":0,\"byteOffset\":24,\"byteLength\":6,\"target\":34963}],"
    "\"accessors\":[{\"bufferView\":0,\"componentType\":5123,\"count\":3,\"type\":\"VEC3\",\"min\":[0,0,0],"
    "\"max\":[2,0,2]},{\"bufferView\":1,\"componentType\":5123,\"count\":3,\"type\":\"SCALAR\"}],"
    "\"meshes\":[{\"primitives\":[{\"attributes\":{\"POSITION\":0},\"indices\":1}]}],"
    "\"nodes\":[{\"mesh\":0,\"scale\":[0.5,0.5,0.5]},{\"mesh\":0,\"translation\":[3,0,0],\"rotation\":[0,0,1,0]}],"
    "\"scenes\":[{\"nodes\":[0,1]}]}";

static void test_quantized_instanced(void** s)
{
    (void)s;
    dynem_asset* a = NULL;
    assert_int_equal(dynem_asset_load_memory(NULL, kQuantized, strlen(kQuantized), NULL, &a), DYNEM_OK);
    assert_int_equal(a->vertex_count, 6);
    assert_int_equal(a->primitive_count, 2);
    assert_true(a->report.quantized_accessors >= 1);
    const float* p = a->positions;
    assert_true(fabsf(p[3] - 0.5f) < 1e-6f && fabsf(p[5] - 1.0f) < 1e-6f); /* node 0, vertex 1 */
    assert_true(fabsf(p[12] - 2.0f) < 1e-6f && fabsf(p[14] - 2.0f) < 1e-6f); /* node 1, vertex 1 */
    assert_true(fabsf(a->normals[1] - 1) < 1e-6f && fabsf(a->normals[10] + 1) < 1e-6f);
    assert_int_equal(a->indices[3], 3); /* second instance: absolute indices */
    dynem_bake_desc d = {.rays = 32, .plane_resolution = 2, .bands = 2};
    dynem_bake_result* r = bake(a, d);
    char path[] = "/tmp/dynem_test_quant_XXXXXX";
    int fd = mkstemp(path);
    close(fd);
    assert_int_equal(dynem_bake_write_glb(NULL, a, r, path), DYNEM_OK);
    dynem_asset* b = NULL;
    assert_int_equal(dynem_asset_load(NULL, path, NULL, &b), DYNEM_OK);
    assert_int_equal(b->vertex_count, 6);
    assert_memory_equal(b->transfer, r->transfer, sizeof(float) * 4 * 6); /* per instance, not shared */
    assert_true(r->transfer[2] > 0.3f && r->transfer[3 * 4 + 2] < -0.3f);  /* T_1,0 ∝ y: up vs down facing */
    unlink(path);
    dynem_asset_free(b);
    dynem_bake_result_free(r);
    dynem_asset_free(a);
}

/* NaN position, a degenerate triangle, a duplicate vertex: counted, skipped, no NaN out. */
static void test_bad_geometry_counted(void** s)
{
    (void)s;
    float p[] = {-1, 0, -1, 0, 0, 1, 1, 0, -1, /* good */
                 NAN, 0, 0, 0, 0, 1, 1, 0, 1,  /* NaN corner */
                 2, 0, 0, 3, 0, 0, 4, 0, 0,    /* collinear: zero area */
                 -1, 0, -1, 5, 0, 5, 6, 0, 5}; /* first vertex repeats vertex 0 */
    dynem_asset* a = NULL;
    assert_int_equal(dynem_asset_from_arrays(NULL, p, NULL, 12, NULL, 0, &a), DYNEM_OK);
    assert_int_equal(a->report.nan_vertices, 1);
    assert_int_equal(a->report.degenerate_triangles, 2);
    assert_true(a->report.duplicate_vertices >= 1);
    assert_true(isfinite(a->bounds_min[0]) && a->bounds_max[0] == 6);
    dynem_bake_desc d = {.rays = 16, .plane_resolution = 2, .bands = 2};
    dynem_bake_result* r = bake(a, d);
    for (uint32_t i = 0; i < 12 * 4; ++i) assert_true(isfinite(r->transfer[i]));
    for (int c = 0; c < 4; ++c) assert_true(r->transfer[3 * 4 + c] == 0); /* the NaN vertex */
    assert_true(fabsf(r->transfer[0] - 0.2821f) < 1e-3f);                 /* the good triangle */
    dynem_bake_result_free(r);
    dynem_asset_free(a);
    /* all triangles bad: no scene */
    float q[] = {0, 0, 0, 1, 0, 0, 2, 0, 0};
    assert_int_equal(dynem_asset_from_arrays(NULL, q, NULL, 3, NULL, 0, &a), DYNEM_OK);
    r = NULL;
    assert_int_equal(dynem_bake(NULL, a, &d, &r), DYNEM_ERROR_NO_DATA);
    assert_null(r);
    dynem_asset_free(a);
    uint32_t bad_idx[3] = {0, 1, 7};
    assert_int_equal(dynem_asset_from_arrays(NULL, q, NULL, 3, bad_idx, 3, &a), DYNEM_ERROR_INVALID_ARGUMENT);
}

static void test_truncated_and_corrupt_glb(void** s)
{
    (void)s;
    const char* p = data_path("bunny-draco.glb");
    if (!p) {
        fprintf(stderr, "SKIP: %s absent\n", missing_path("bunny-draco.glb"));
        data_absent++;
        skip();
    }
    size_t n;
    unsigned char* b = slurp(p, &n);
    dynem_asset* a = NULL;
    size_t cuts[] = {0, 3, 11, 19, 40, n / 2, n - 1};
    for (size_t i = 0; i < sizeof cuts / sizeof *cuts; ++i)
        assert_true(dynem_asset_load_memory(NULL, b, cuts[i], NULL, &a) != DYNEM_OK);
    /* flip bytes in the Draco payload (end of the file) and the JSON: error or a valid
     * decode, never a crash */
    for (size_t k = 0; k < 64; ++k) {
        unsigned char* c = malloc(n);
        memcpy(c, b, n);
        size_t at = k < 32 ? n - 1 - (k * 997) % (n / 2) : 20 + (k * 131) % 600;
        c[at] ^= (unsigned char)(0x5A + k);
        if (dynem_asset_load_memory(NULL, c, n, NULL, &a) == DYNEM_OK) dynem_asset_free(a), a = NULL;
        free(c);
    }
    b[0] = 'x';
    assert_int_equal(dynem_asset_load_memory(NULL, b, n, NULL, &a), DYNEM_ERROR_FORMAT);
    free(b);
}

static void test_real_assets(void** s)
{
    (void)s;
    const char* names[] = {"bunny.glb", "bunny-draco.glb", "box-draco.glb", "duck.glb"};
    int absent = 0;
    for (int i = 0; i < 4; ++i) {
        const char* p = data_path(names[i]);
        if (!p) {
            fprintf(stderr, "SKIP: %s absent\n", missing_path(names[i]));
            absent++;
            continue;
        }
        dynem_asset* a = NULL;
        assert_int_equal(dynem_asset_load(NULL, p, NULL, &a), DYNEM_OK);
        assert_true(a->vertex_count > 0 && a->index_count % 3 == 0);
        uint32_t zero = 0;
        for (uint32_t v = 0; v < a->vertex_count; ++v) {
            const float* nn = a->normals + 3 * v;
            float l2 = nn[0] * nn[0] + nn[1] * nn[1] + nn[2] * nn[2];
            if (l2 == 0) zero++;
            else assert_true(fabsf(l2 - 1) < 1e-3f);
        }
        assert_true(zero <= a->report.unreferenced_vertices); /* only vertices no triangle uses */
        fprintf(stderr, "%s: %u vertices, %u triangles, draco %u, generated normals %u, unreferenced %u, duplicates %u\n",
                names[i], a->vertex_count, a->index_count / 3, a->report.draco_primitives, a->report.generated_normals,
                a->report.unreferenced_vertices, a->report.duplicate_vertices);
        if (i == 0) assert_true(a->report.generated_normals > 0); /* bunny.glb has no normals */
        if (i == 1 || i == 2) assert_true(a->report.draco_primitives > 0);
        if (i == 3) {
            assert_true(a->image_count > 0);
            assert_true(a->primitives[0].base_color_image >= 0);
            assert_non_null(a->images[a->primitives[0].base_color_image].data);
            assert_true(a->bounds_max[1] - a->bounds_min[1] < 10); /* node scale 0.01 applied (raw ~160) */
        }
        dynem_asset_free(a);
    }
    if (absent) data_absent++, skip(); /* the present ones were checked; the test is incomplete */
}

/* Bunny ears: thin geometry near the top; the tips must see most of the sky. */
static void test_bunny_ears_no_acne(void** s)
{
    (void)s;
    const char* p = data_path("bunny.glb");
    if (!p) {
        fprintf(stderr, "SKIP: %s absent\n", missing_path("bunny.glb"));
        data_absent++;
        skip();
    }
    dynem_asset* a = NULL;
    assert_int_equal(dynem_asset_load(NULL, p, NULL, &a), DYNEM_OK);
    dynem_bake_desc d = {.rays = 64, .plane_resolution = -1, .bands = 1};
    dynem_bake_result* r = bake(a, d);
    /* the 0.5 % highest vertices */
    float top = a->bounds_max[1] - 0.02f * (a->bounds_max[1] - a->bounds_min[1]);
    double sum = 0;
    int count = 0, dark = 0;
    for (uint32_t v = 0; v < a->vertex_count; ++v) {
        if (a->positions[3 * v + 1] < top || a->normals[3 * v + 1] < 0.3f) continue;
        double ratio = r->transfer[v] / (0.5 / sqrt(PI));
        sum += ratio, count++, dark += ratio < 0.5;
    }
    assert_true(count > 5);
    fprintf(stderr, "ears: %d upward tip vertices, mean visibility %.3f, %d below 0.5\n", count, sum / count, dark);
    assert_true(sum / count > 0.85);
    assert_int_equal(dark, 0);
    dynem_bake_result_free(r);
    dynem_asset_free(a);
}

static void test_round_trip(void** s)
{
    (void)s;
    dynem_asset* a = gen("disc", 16);
    dynem_bake_desc d = {.rays = 64, .plane_resolution = 4, .bands = 3};
    dynem_bake_result* r = bake(a, d);
    char path[] = "/tmp/dynem_test_bake_XXXXXX";
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    close(fd);
    assert_int_equal(dynem_bake_write_glb(NULL, a, r, path), DYNEM_OK);
    dynem_asset* b = NULL;
    assert_int_equal(dynem_asset_load(NULL, path, NULL, &b), DYNEM_OK);
    assert_int_equal(b->transfer_bands, 3);
    assert_int_equal(b->vertex_count, a->vertex_count); /* the plane is not part of the object */
    assert_memory_equal(b->transfer, r->transfer, sizeof(float) * 9 * a->vertex_count);
    assert_int_equal(b->plane.vertex_count, 25);
    assert_memory_equal(b->plane.transfer_with, r->plane_transfer_with, sizeof(float) * 9 * 25);
    assert_memory_equal(b->plane.transfer_without, r->plane_transfer_without, sizeof(float) * 9 * 25);
    assert_int_equal(dynem_bake_write_glb(NULL, a, r, "/nonexistent/dir/x.glb"), DYNEM_ERROR_IO);
    /* quantised: error within half a step of the scale (max |T|) */
    dynem_glb_write_options wo = {.quantize = 1};
    assert_int_equal(dynem_bake_write_glb_ex(NULL, a, r, &wo, path), DYNEM_OK);
    dynem_asset* q = NULL;
    assert_int_equal(dynem_asset_load(NULL, path, NULL, &q), DYNEM_OK);
    float scale = 0, worst = 0;
    for (uint32_t i = 0; i < 9 * a->vertex_count; ++i) scale = fmaxf(scale, fabsf(r->transfer[i]));
    for (uint32_t i = 0; i < 9 * 25; ++i) scale = fmaxf(scale, fmaxf(fabsf(r->plane_transfer_with[i]), fabsf(r->plane_transfer_without[i])));
    for (uint32_t i = 0; i < 9 * a->vertex_count; ++i) worst = fmaxf(worst, fabsf(q->transfer[i] - r->transfer[i]));
    for (uint32_t i = 0; i < 9 * 25; ++i) worst = fmaxf(worst, fabsf(q->plane.transfer_with[i] - r->plane_transfer_with[i]));
    assert_true(worst <= scale / 65534.0f * 1.01f + 1e-7f);
    assert_true(worst > 0);
    dynem_asset_free(q);
    unlink(path);
    dynem_asset_free(b);
    dynem_bake_result_free(r);
    dynem_asset_free(a);
}

/* ---- Draco output -------------------------------------------------------------- */

/* A bumpy height field: every position distinct, occlusion in the dips. */
static dynem_asset* bumpy_grid(int res)
{
    int n = res + 1;
    float* p = malloc(sizeof(float) * 3 * n * n);
    uint32_t* idx = malloc(sizeof(uint32_t) * 6 * res * res);
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) {
            float x = -1 + 2.0f * i / res, z = -1 + 2.0f * j / res;
            float* q = &p[3 * (j * n + i)];
            q[0] = x, q[1] = 0.35f * sinf(4.0f * x) * cosf(3.0f * z), q[2] = z;
        }
    uint32_t k = 0;
    for (int j = 0; j < res; ++j)
        for (int i = 0; i < res; ++i) {
            uint32_t a = j * n + i, b = a + 1, c = a + n, d = c + 1;
            idx[k++] = a, idx[k++] = c, idx[k++] = b, idx[k++] = b, idx[k++] = c, idx[k++] = d;
        }
    dynem_asset* out = NULL;
    assert_int_equal(dynem_asset_from_arrays(NULL, p, NULL, (uint32_t)(n * n), idx, k, &out), DYNEM_OK);
    free(p), free(idx);
    return out;
}

/* Draco's quantisation bound for one VEC4 transfer group (coefficients 4g … 4g+3) of
 * count vertices: half a step of the largest per-component extent. */
static double draco_bound(const float* t, uint32_t count, int coeffs, int stride, int g, int bits)
{
    double range = 0;
    for (int c = 0; c < 4 && 4 * g + c < coeffs; ++c) {
        double lo = INFINITY, hi = -INFINITY;
        for (uint32_t i = 0; i < count; ++i) lo = fmin(lo, t[i * stride + 4 * g + c]), hi = fmax(hi, t[i * stride + 4 * g + c]);
        range = fmax(range, hi - lo);
    }
    return range / (2.0 * (pow(2.0, bits) - 1.0)) * 1.0001 + 2e-7; /* + float dequantisation rounding */
}

/* For each of the n loaded vertices (Draco's order), the original vertex nearest in
 * position; asserts it is within the position quantisation error and unambiguous. */
static uint32_t* match_by_position(const float* loaded, uint32_t n, const float* orig, uint32_t m, double tol)
{
    uint32_t* map = malloc(sizeof(uint32_t) * n);
    for (uint32_t j = 0; j < n; ++j) {
        double best = INFINITY, second = INFINITY;
        for (uint32_t i = 0; i < m; ++i) {
            double d2 = 0;
            for (int k = 0; k < 3; ++k) d2 += pow((double)loaded[3 * j + k] - orig[3 * i + k], 2);
            if (d2 < best) second = best, best = d2, map[j] = i;
            else if (d2 < second) second = d2;
        }
        assert_true(sqrt(best) <= tol);
        assert_true(sqrt(second) > 4 * tol);
    }
    return map;
}

/* Worst |loaded − original| over every coefficient, as a fraction of the group's bound;
 * also the worst error of the shading Σ T_lm L_lm under a fixed environment against
 * its bound Σ |L_lm| bound_lm. */
static double check_transfer(const float* got, const float* want, const uint32_t* map, uint32_t n, uint32_t m, int coeffs,
                             int bits, double* shade_ratio)
{
    double worst = 0, bound[16];
    int groups = (coeffs + 3) / 4;
    for (int g = 0; g < groups; ++g) bound[g] = draco_bound(want, m, coeffs, coeffs, g, bits);
    *shade_ratio = 0;
    for (uint32_t j = 0; j < n; ++j) {
        double e = 0, eb = 0;
        for (int c = 0; c < coeffs; ++c) {
            double L = 1.0 / (1 + c) * ((c % 2) ? -1 : 1); /* some environment */
            double d = (double)got[j * coeffs + c] - want[map[j] * coeffs + c];
            worst = fmax(worst, fabs(d) / bound[c / 4]);
            e += L * d, eb += fabs(L) * bound[c / 4];
        }
        *shade_ratio = fmax(*shade_ratio, fabs(e) / eb);
    }
    return worst;
}

static char* temp_path(char* buf, size_t n, const char* tag)
{
    snprintf(buf, n, "/tmp/dynem_test_draco_%s_%d.glb", tag, (int)getpid());
    return buf;
}

static int files_equal(const char* a, const char* b)
{
    size_t na = 0, nb = 0;
    unsigned char *x = slurp(a, &na), *y = slurp(b, &nb);
    int eq = x && y && na == nb && !memcmp(x, y, na);
    free(x), free(y);
    return eq;
}

static void test_draco_round_trip(void** s)
{
    (void)s;
    const int res = 12, nv = (res + 1) * (res + 1);
    dynem_asset* a = bumpy_grid(res);
    assert_int_equal(a->report.duplicate_vertices, 0);
    dynem_bake_desc d = {.rays = 32, .plane_resolution = 4, .bands = 3, .seed = 3};
    dynem_bake_result* r = bake(a, d);
    char p1[128], p2[128], plain[128];
    assert_int_equal(dynem_bake_write_glb(NULL, a, r, temp_path(plain, sizeof plain, "plain")), DYNEM_OK);
    const int bit_depths[2] = {12, 7};
    for (int bi = 0; bi < 2; ++bi) {
        int bits = bit_depths[bi];
        dynem_glb_write_options wo = {.draco = 1, .draco_transfer_bits = bi ? bits : 0}; /* 0 = default 12 */
        assert_int_equal(dynem_bake_write_glb_ex(NULL, a, r, &wo, temp_path(p1, sizeof p1, "a")), DYNEM_OK);
        assert_int_equal(dynem_bake_write_glb_ex(NULL, a, r, &wo, temp_path(p2, sizeof p2, "b")), DYNEM_OK);
        assert_true(files_equal(p1, p2)); /* deterministic */
        size_t nd = 0, np = 0;
        unsigned char* bytes = slurp(p1, &nd);
        free(slurp(plain, &np));
        assert_non_null(strstr((const char*)bytes + 20, "\"extensionsRequired\":[\"KHR_draco_mesh_compression\"]"));
        free(bytes);
        assert_true(nd * 2 < np);
        dynem_asset* b = NULL;
        assert_int_equal(dynem_asset_load(NULL, p1, NULL, &b), DYNEM_OK);
        assert_int_equal(b->report.draco_primitives, 1);
        assert_int_equal(b->transfer_bands, 3);
        assert_int_equal(b->vertex_count, (uint32_t)nv); /* distinct vertices: none merged */
        /* positions: 14 bits over the largest extent (2) */
        double ptol = 2.0 / (2.0 * 16383) * sqrt(3.0) * 1.01;
        uint32_t* map = match_by_position(b->positions, b->vertex_count, a->positions, a->vertex_count, ptol);
        double shade = 0, worst = check_transfer(b->transfer, r->transfer, map, b->vertex_count, a->vertex_count, 9, bits, &shade);
        fprintf(stderr, "draco %d bits: object worst error %.3f of the bound, shading %.3f of its bound, %zu vs %zu bytes\n",
                bits, worst, shade, nd, np);
        assert_true(worst <= 1.0);
        assert_true(worst > 0.3); /* really quantised at this depth, not finer */
        assert_true(shade <= 1.0);
        free(map);
        /* the plane, with and without the object */
        assert_int_equal(b->plane.vertex_count, 25);
        map = match_by_position(b->plane.positions, 25, r->plane_positions, 25, 1e-3);
        double s1, s2;
        assert_true(check_transfer(b->plane.transfer_with, r->plane_transfer_with, map, 25, 25, 9, bits, &s1) <= 1.0);
        assert_true(check_transfer(b->plane.transfer_without, r->plane_transfer_without, map, 25, 25, 9, bits, &s2) <= 1.0);
        assert_true(s1 <= 1.0 && s2 <= 1.0);
        free(map);
        dynem_asset_free(b);
    }
    unlink(p2), unlink(plain);
    /* a mesh-only write (no result) is Draco too */
    dynem_glb_write_options wo = {.draco = 1};
    assert_int_equal(dynem_bake_write_glb_ex(NULL, a, NULL, &wo, p1), DYNEM_OK);
    dynem_asset* c = NULL;
    assert_int_equal(dynem_asset_load(NULL, p1, NULL, &c), DYNEM_OK);
    assert_int_equal(c->report.draco_primitives, 1);
    assert_int_equal(c->transfer_bands, 0);
    dynem_asset_free(c);
    unlink(p1);
    dynem_bake_result_free(r);
    dynem_asset_free(a);
}

static void test_draco_bad_options(void** s)
{
    (void)s;
    dynem_asset* a = gen("triangle", 0);
    dynem_bake_result* r = bake(a, (dynem_bake_desc){.rays = 8, .plane_resolution = 2});
    char path[128];
    temp_path(path, sizeof path, "bad");
    unlink(path);
    struct {
        dynem_glb_write_options wo;
        const char* message;
    } bad[] = {
        {{.draco = 1, .draco_transfer_bits = 31}, "draco_transfer_bits = 31 out of range"},
        {{.draco = 1, .draco_position_bits = -1}, "draco_position_bits = -1 out of range"},
        {{.draco = 1, .draco_normal_bits = 99}, "draco_normal_bits = 99 out of range"},
        {{.draco = 1, .draco_normal_bits = 1}, "draco_normal_bits = 1 out of range (0 = default, 2"},
        {{.draco_texcoord_bits = 8}, "draco_texcoord_bits set without draco"},
        {{.draco = 1, .quantize = 1}, "exclusive"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; ++i) {
        assert_int_equal(dynem_bake_write_glb_ex(NULL, a, r, &bad[i].wo, path), DYNEM_ERROR_INVALID_ARGUMENT);
        assert_non_null(strstr(dynem_last_error(), bad[i].message));
        assert_int_equal(access(path, F_OK), -1); /* nothing written */
    }
    /* NaN positions: Draco quantisation needs finite bounds */
    const float nan_pos[9] = {0, 0, 0, 1, 0, 0, NAN, 0, 1};
    dynem_asset* na = NULL;
    assert_int_equal(dynem_asset_from_arrays(NULL, nan_pos, NULL, 3, NULL, 0, &na), DYNEM_OK);
    dynem_glb_write_options dw = {.draco = 1};
    assert_int_equal(dynem_bake_write_glb_ex(NULL, na, NULL, &dw, path), DYNEM_ERROR_UNSUPPORTED);
    assert_non_null(strstr(dynem_last_error(), "NaN/Inf positions"));
    assert_int_equal(access(path, F_OK), -1);
    dynem_asset_free(na);
    /* an older caller's struct (before the Draco fields) gets a plain file */
    dynem_glb_write_options old = {.struct_size = (uint32_t)offsetof(dynem_glb_write_options, draco), .draco = 1};
    assert_int_equal(dynem_bake_write_glb_ex(NULL, a, r, &old, path), DYNEM_OK);
    size_t n = 0;
    unsigned char* bytes = slurp(path, &n);
    assert_non_null(bytes);
    assert_null(strstr((const char*)bytes + 20, "KHR_draco_mesh_compression"));
    free(bytes);
    unlink(path);
    dynem_bake_result_free(r);
    dynem_asset_free(a);
}

/* Real assets: the Draco bunny, the textured duck with node transforms; re-encoded and
 * read back with the same triangle count and transfer per matched vertex. */
static void test_draco_real_assets(void** s)
{
    (void)s;
    char* path = data_path("duck.glb");
    if (!path) {
        fprintf(stderr, "SKIP: %s absent\n", missing_path("duck.glb"));
        data_absent++;
        skip();
    }
    dynem_asset* a = NULL;
    assert_int_equal(dynem_asset_load(NULL, path, NULL, &a), DYNEM_OK);
    dynem_bake_result* r = bake(a, (dynem_bake_desc){.rays = 4, .plane_resolution = 2, .bands = 2});
    char out[128];
    dynem_glb_write_options wo = {.draco = 1};
    assert_int_equal(dynem_bake_write_glb_ex(NULL, a, r, &wo, temp_path(out, sizeof out, "duck")), DYNEM_OK);
    dynem_asset* b = NULL;
    assert_int_equal(dynem_asset_load(NULL, out, NULL, &b), DYNEM_OK);
    assert_int_equal(b->primitive_count, a->primitive_count);
    assert_int_equal(b->index_count, a->index_count);
    assert_int_equal(b->report.draco_primitives, a->primitive_count);
    assert_int_equal(b->primitives[0].base_color_image, a->primitives[0].base_color_image);
    assert_true(b->vertex_count <= a->vertex_count);
    /* object-space bounds survive (node transform kept, 14-bit positions) */
    for (int k = 0; k < 3; ++k) {
        double ext = a->bounds_max[k] - a->bounds_min[k];
        assert_true(fabs(b->bounds_min[k] - a->bounds_min[k]) < 1e-3 * ext + 1e-4);
        assert_true(fabs(b->bounds_max[k] - a->bounds_max[k]) < 1e-3 * ext + 1e-4);
    }
    dynem_asset_free(b);
    unlink(out);
    dynem_bake_result_free(r);
    dynem_asset_free(a);
}

/* ---- Draco in a .gltf: data: URI and external buffers ---------------------------- */
static char* base64(const unsigned char* p, size_t n)
{
    static const char abc[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    char* out = malloc(4 * ((n + 2) / 3) + 1);
    size_t o = 0;
    for (size_t i = 0; i < n; i += 3) {
        uint32_t v = (uint32_t)p[i] << 16 | (i + 1 < n ? (uint32_t)p[i + 1] << 8 : 0) | (i + 2 < n ? p[i + 2] : 0);
        out[o++] = abc[v >> 18 & 63], out[o++] = abc[v >> 12 & 63];
        out[o++] = i + 1 < n ? abc[v >> 6 & 63] : '=';
        out[o++] = i + 2 < n ? abc[v & 63] : '=';
    }
    out[o] = 0;
    return out;
}

/* Our Draco writer's GLB turned into .gltf JSON with buffer 0 at uri (NULL: a data: URI
 * of the BIN chunk) and the Draco POSITION id replaced by position_id (-1: kept). */
static char* draco_gltf(const unsigned char* glb, size_t n, const char* uri, int position_id, uint32_t* position_was)
{
    uint32_t json_len, bin_len;
    memcpy(&json_len, glb + 12, 4);
    assert_true(20 + (size_t)json_len + 8 <= n);
    memcpy(&bin_len, glb + 20 + json_len, 4);
    const unsigned char* bin = glb + 28 + json_len;
    cJSON* doc = cJSON_ParseWithLength((const char*)glb + 20, json_len);
    assert_non_null(doc);
    cJSON* buf = cJSON_GetArrayItem(cJSON_GetObjectItem(doc, "buffers"), 0);
    assert_non_null(buf);
    uint32_t blen = (uint32_t)cJSON_GetObjectItem(buf, "byteLength")->valuedouble;
    assert_true(blen <= bin_len && bin_len - blen < 4); /* the chunk is padded to 4 */
    if (uri) {
        cJSON_AddStringToObject(buf, "uri", uri);
    } else {
        char* b64 = base64(bin, blen);
        char* data = malloc(strlen(b64) + 64);
        sprintf(data, "data:application/octet-stream;base64,%s", b64);
        cJSON_AddStringToObject(buf, "uri", data);
        free(b64), free(data);
    }
    int draco = 0;
    cJSON* mesh;
    cJSON_ArrayForEach(mesh, cJSON_GetObjectItem(doc, "meshes"))
    {
        cJSON* prim;
        cJSON_ArrayForEach(prim, cJSON_GetObjectItem(mesh, "primitives"))
        {
            cJSON* dr = cJSON_GetObjectItem(cJSON_GetObjectItem(prim, "extensions"), "KHR_draco_mesh_compression");
            if (!dr) continue;
            cJSON* pos = cJSON_GetObjectItem(cJSON_GetObjectItem(dr, "attributes"), "POSITION");
            assert_non_null(pos);
            *position_was = (uint32_t)pos->valuedouble;
            if (position_id >= 0) cJSON_SetNumberValue(pos, position_id);
            draco++;
        }
    }
    assert_int_equal(draco, 1);
    char* text = cJSON_PrintUnformatted(doc);
    cJSON_Delete(doc);
    return text;
}

static void test_draco_gltf_buffers(void** s)
{
    (void)s;
    dynem_asset* a = bumpy_grid(6);
    char glb_path[128];
    dynem_glb_write_options wo = {.draco = 1};
    assert_int_equal(dynem_bake_write_glb_ex(NULL, a, NULL, &wo, temp_path(glb_path, sizeof glb_path, "gltfsrc")), DYNEM_OK);
    size_t n = 0;
    unsigned char* glb = slurp(glb_path, &n);
    unlink(glb_path);
    uint32_t pos_id = 0;
    /* data: URI, the ids as written: loads, same mesh */
    char* text = draco_gltf(glb, n, NULL, -1, &pos_id);
    dynem_asset* b = NULL;
    assert_int_equal(dynem_asset_load_memory(NULL, text, strlen(text), NULL, &b), DYNEM_OK);
    assert_int_equal(b->report.draco_primitives, 1);
    assert_int_equal(b->vertex_count, a->vertex_count);
    assert_int_equal(b->index_count, a->index_count);
    dynem_asset_free(b), b = NULL;
    free(text);
    /* a Draco POSITION id that the compressed mesh lacks: a clear error, not a crash */
    text = draco_gltf(glb, n, NULL, 99, &pos_id);
    assert_int_equal(dynem_asset_load_memory(NULL, text, strlen(text), NULL, &b), DYNEM_ERROR_FORMAT);
    assert_null(b);
    assert_non_null(strstr(dynem_last_error(), "Draco attribute POSITION id 99 not in the compressed mesh"));
    free(text);
    /* the same with an external (percent-encoded) .bin beside a .gltf file */
    char dir[] = "/tmp/dynem_test_gltfbuf_XXXXXX", path[256], bin_path[256];
    assert_non_null(mkdtemp(dir));
    uint32_t json_len, bin_len;
    memcpy(&json_len, glb + 12, 4);
    memcpy(&bin_len, glb + 20 + json_len, 4);
    snprintf(bin_path, sizeof bin_path, "%s/draco mesh.bin", dir);
    FILE* f = fopen(bin_path, "wb");
    assert_non_null(f);
    text = draco_gltf(glb, n, "x", -1, &pos_id); /* the buffer's byteLength */
    cJSON* doc = cJSON_Parse(text);
    uint32_t blen = (uint32_t)cJSON_GetObjectItem(cJSON_GetArrayItem(cJSON_GetObjectItem(doc, "buffers"), 0), "byteLength")->valuedouble;
    cJSON_Delete(doc), free(text);
    assert_true(blen <= bin_len);
    assert_int_equal(fwrite(glb + 28 + json_len, 1, blen, f), blen);
    fclose(f);
    snprintf(path, sizeof path, "%s/mesh.gltf", dir);
    for (int bad = 0; bad < 2; ++bad) {
        text = draco_gltf(glb, n, "draco%20mesh.bin", bad ? 99 : -1, &pos_id);
        f = fopen(path, "wb");
        assert_non_null(f);
        fputs(text, f);
        fclose(f);
        free(text);
        dynem_status st = dynem_asset_load(NULL, path, NULL, &b);
        if (bad) {
            assert_int_equal(st, DYNEM_ERROR_FORMAT);
            assert_null(b);
            assert_non_null(strstr(dynem_last_error(), "Draco attribute POSITION id 99 not in the compressed mesh"));
        } else {
            assert_int_equal(st, DYNEM_OK);
            assert_int_equal(b->vertex_count, a->vertex_count);
            dynem_asset_free(b), b = NULL;
        }
    }
    /* the external buffer missing: an error naming it */
    unlink(bin_path);
    assert_int_equal(dynem_asset_load(NULL, path, NULL, &b), DYNEM_ERROR_FORMAT);
    assert_non_null(strstr(dynem_last_error(), "draco%20mesh.bin"));
    unlink(path);
    rmdir(dir);
    free(glb);
    dynem_asset_free(a);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_free_transfer_is_albedo),
        cmocka_unit_test(test_triangle_closed_form),
        cmocka_unit_test(test_sphere_closed_form),
        cmocka_unit_test(test_box_floor_is_dark),
        cmocka_unit_test(test_disc_shadow_plane),
        cmocka_unit_test(test_deterministic_across_threads),
        cmocka_unit_test(test_convergence_with_rays),
        cmocka_unit_test(test_adaptive_saves_rays),
        cmocka_unit_test(test_bad_desc),
        cmocka_unit_test(test_bad_hand_built_asset),
        cmocka_unit_test(test_cavity_interreflection),
        cmocka_unit_test(test_coordinate_range),
        cmocka_unit_test(test_one_far_vertex_keeps_occlusion),
        cmocka_unit_test(test_far_from_origin_refused),
        cmocka_unit_test(test_lying_bounds),
        cmocka_unit_test(test_import_data_uri_transform),
        cmocka_unit_test(test_import_bad_inputs),
        cmocka_unit_test(test_quantized_instanced),
        cmocka_unit_test(test_bad_geometry_counted),
        cmocka_unit_test(test_truncated_and_corrupt_glb),
        cmocka_unit_test(test_real_assets),
        cmocka_unit_test(test_bunny_ears_no_acne),
        cmocka_unit_test(test_round_trip),
        cmocka_unit_test(test_draco_round_trip),
        cmocka_unit_test(test_draco_bad_options),
        cmocka_unit_test(test_draco_real_assets),
        cmocka_unit_test(test_draco_gltf_buffers),
    };
    int failed = cmocka_run_group_tests(tests, NULL, NULL);
    if (failed || !data_absent) return failed;
    /* cmocka's skip() passes: report the test skipped (ctest SKIP_RETURN_CODE 77) */
    printf("SKIPPED: %d subtest(s) need %s, absent (set DYNEM_DATA_DIR); the other subtests passed\n", data_absent,
           "the meshes of ../shared/data/meshes");
    return 77;
}
