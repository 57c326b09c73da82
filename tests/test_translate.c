/* test_translate.c — EM translation (dynem/translate.h): identity, the analytic synthetic
 * room seen from a displaced origin (depths, data loss against a brute-force visibility
 * count, correlation), a sphere scene where Gardner et al.'s assumption holds exactly,
 * there and back, the metrics against a brute-force double implementation, thread
 * independence, bad input, and the paper's Fig. 7 case (reprojection beats Gardner at
 * 10 cm) against an acquirer at the displaced origin. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dynem/acquire.h"
#include "dynem/translate.h"
#include "synth.h"

#define PI_D 3.14159265358979323846
enum { W = 512, H = 256 };

typedef struct em_arrays {
    int w, h;
    float* colour;
    float* depth;
    uint8_t* known;
    float origin[3];
    uint32_t known_count;
} em_arrays;

static em_arrays em_alloc(int w, int h)
{
    em_arrays e = {.w = w, .h = h};
    e.colour = calloc((size_t)w * h * 3, sizeof(float));
    e.depth = calloc((size_t)w * h, sizeof(float));
    e.known = calloc((size_t)w * h, 1);
    assert_true(e.colour && e.depth && e.known);
    return e;
}

static void em_free(em_arrays* e) { free(e->colour), free(e->depth), free(e->known); }

static dynem_em_view view_of(const em_arrays* e)
{
    dynem_em_view v = {.width = e->w, .height = e->h, .colour = e->colour, .depth = e->depth, .known = e->known,
                       .known_count = e->known_count};
    memcpy(v.origin, e->origin, sizeof v.origin);
    return v;
}

static dynem_em_buffers buffers_of(em_arrays* e)
{
    return (dynem_em_buffers){.width = e->w, .height = e->h, .colour = e->colour, .depth = e->depth, .known = e->known};
}

static void take_result(em_arrays* e, const dynem_em_buffers* b)
{
    memcpy(e->origin, b->origin, sizeof e->origin);
    e->known_count = b->known_count;
}

static dynem__synth* room(void)
{
    dynem__synth_desc sd = {.seed = 1, .frames = 60, .view_frames = 0};
    dynem__synth* s = dynem__synth_create(&sd);
    assert_non_null(s);
    return s;
}

/* The room's analytic EM at origin o: radiance and range of every texel centre's ray. */
static em_arrays analytic_em(const dynem__synth* s, const float o[3])
{
    em_arrays e = em_alloc(W, H);
    dynem__synth_ground_truth(s, o, W, H, e.colour, e.depth);
    for (int i = 0; i < W * H; ++i) e.known[i] = e.depth[i] > 0, e.known_count += e.known[i];
    memcpy(e.origin, o, sizeof e.origin);
    return e;
}

static void texel_dir(int w, int h, int i, double d[3])
{
    const double t = PI_D * (i / w + 0.5) / h, p = 2 * PI_D * (i % w + 0.5) / w;
    d[0] = sin(t) * sin(p), d[1] = cos(t), d[2] = sin(t) * cos(p);
}

static em_arrays translated(const em_arrays* in, const float o[3], dynem_translate_operator op, int threads,
                            dynem_translate_stats* st)
{
    em_arrays out = em_alloc(in->w, in->h);
    dynem_em_view v = view_of(in);
    dynem_em_buffers b = buffers_of(&out);
    dynem_translate_desc d = {.struct_size = sizeof d, .op = op, .threads = threads};
    assert_int_equal(dynem_em_translate(&d, &v, o, &b, st), DYNEM_OK);
    take_result(&out, &b);
    return out;
}

static dynem_em_metrics compare(const em_arrays* a, const em_arrays* truth)
{
    dynem_em_view va = view_of(a), vt = view_of(truth);
    dynem_em_metrics m = {.struct_size = sizeof m};
    assert_int_equal(dynem_em_compare(&va, &vt, &m), DYNEM_OK);
    return m;
}

/* ------------------------------------------------------------------ brute-force references */

/* Solid angle of row v from cos θ0 − cos θ1 directly (the library uses the product form). */
static long double ref_solid_angle(int w, int h, int v)
{
    return (2.0L * PI_D / w) * (cosl(PI_D * (long double)v / h) - cosl(PI_D * (long double)(v + 1) / h));
}

/* Weighted Pearson correlation, one pass, textbook form in long double. */
static void ref_metrics(const em_arrays* a, const em_arrays* t, double* loss, double rgb[3])
{
    long double wt = 0, wb = 0, s[3][5] = {{0}};
    for (int i = 0; i < a->w * a->h; ++i) {
        const long double w = ref_solid_angle(a->w, a->h, i / a->w);
        if (!t->known[i]) continue;
        wt += w;
        if (!a->known[i]) continue;
        wb += w;
        for (int c = 0; c < 3; ++c) {
            const long double x = a->colour[3 * i + c], y = t->colour[3 * i + c];
            s[c][0] += w * x, s[c][1] += w * y, s[c][2] += w * x * x, s[c][3] += w * y * y, s[c][4] += w * x * y;
        }
    }
    *loss = (double)(1 - wb / wt);
    for (int c = 0; c < 3; ++c) {
        const long double mx = s[c][0] / wb, my = s[c][1] / wb;
        const long double cov = s[c][4] / wb - mx * my, vx = s[c][2] / wb - mx * mx, vy = s[c][3] / wb - my * my;
        rgb[c] = (double)(cov / sqrtl(vx * vy));
    }
}

/* The solid angle, as a share of the sphere known at o2, of the texels at o2 whose
 * surface point o (the EM's origin) does not see: what a translation must lose. */
static double occluded_share(const dynem__synth* s, const em_arrays* truth2, const float o[3])
{
    double lost = 0, all = 0;
    for (int i = 0; i < W * H; ++i) {
        if (!truth2->known[i]) continue;
        double d[3];
        texel_dir(W, H, i, d);
        const double w = (double)ref_solid_angle(W, H, i / W);
        float p[3], q[3], L[3], r = 0;
        for (int k = 0; k < 3; ++k) p[k] = (float)(truth2->origin[k] + truth2->depth[i] * d[k]) - o[k];
        const float len = sqrtf(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
        for (int k = 0; k < 3; ++k) q[k] = p[k] / len;
        all += w;
        if (!dynem__synth_cast(s, o, q, L, &r, NULL) || r < len - (0.001f + 0.002f * len)) lost += w;
    }
    return lost / all;
}

/* Known texels of e whose range lies outside the true ranges over the (2k+1)² texels around
 * it (± 0.1 % + 1 mm of float rounding). A target centre's value comes from source points
 * within a texel or two of its ray (a triangle's corners, or a point inside the texel), so
 * it lies between their true ranges; k = 2 covers a magnification of 2 (a surface 20 cm
 * away approached by 10 cm). */
static int depth_outliers(const em_arrays* e, const em_arrays* truth, int k)
{
    int bad = 0;
    for (int i = 0; i < e->w * e->h; ++i) {
        if (!e->known[i]) continue;
        const int u = i % e->w, v = i / e->w;
        float lo = INFINITY, hi = 0;
        for (int dv = -k; dv <= k; ++dv)
            for (int du = -k; du <= k; ++du) {
                const int vv = v + dv < 0 ? 0 : (v + dv >= e->h ? e->h - 1 : v + dv), uu = (u + du + e->w) % e->w;
                const float r = truth->depth[vv * e->w + uu];
                if (r > 0) lo = fminf(lo, r), hi = fmaxf(hi, r);
            }
        if (!(e->depth[i] >= lo * 0.999f - 1e-3f && e->depth[i] <= hi * 1.001f + 1e-3f)) bad++;
    }
    return bad;
}

/* ------------------------------------------------------------------ tests */

static void test_zero_is_identity(void** state)
{
    (void)state;
    dynem__synth* s = room();
    float o[3];
    dynem__synth_origin(s, o);
    em_arrays in = analytic_em(s, o);
    for (int i = 0; i < W * H; i += 7) in.known[i] = 0, in.depth[i] = 0; /* some unknown texels */
    in.known_count = 0;
    for (int i = 0; i < W * H; ++i) in.known_count += in.known[i];
    for (int op = 0; op < 2; ++op) {
        dynem_translate_stats st = {.struct_size = sizeof st};
        em_arrays out = translated(&in, o, (dynem_translate_operator)op, 1, &st);
        assert_memory_equal(out.colour, in.colour, sizeof(float) * 3 * W * H);
        assert_memory_equal(out.depth, in.depth, sizeof(float) * W * H);
        assert_memory_equal(out.known, in.known, (size_t)W * H);
        assert_int_equal(out.known_count, in.known_count);
        assert_memory_equal(out.origin, o, sizeof o);
        assert_true(st.covered_in_sr == st.covered_out_sr && st.covered_in_sr > 0);
        em_free(&out);
    }
    em_free(&in);
    dynem__synth_destroy(s);
}

/* The analytic room from o, translated by t, against the analytic room from o + t. */
static void check_room_translation(const float t[3], double* corr_reproject, double* corr_gardner)
{
    dynem__synth* s = room();
    float o[3], o2[3];
    dynem__synth_origin(s, o);
    for (int k = 0; k < 3; ++k) o2[k] = o[k] + t[k];
    em_arrays in = analytic_em(s, o), truth = analytic_em(s, o2);
    dynem_translate_stats st = {.struct_size = sizeof st};
    em_arrays rp = translated(&in, o2, DYNEM_TRANSLATE_REPROJECT, 1, &st);
    em_arrays ga = translated(&in, o2, DYNEM_TRANSLATE_GARDNER, 1, NULL);
    dynem_em_metrics mr = compare(&rp, &truth), mg = compare(&ga, &truth);
    const double must_lose = occluded_share(s, &truth, o);
    const int outliers = depth_outliers(&rp, &truth, 2);
    print_message("t = (%.2f %.2f %.2f): reprojection corr %.4f loss %.4f (occluded from o: %.4f), depth outliers %d "
                  "of %u; gardner corr %.4f loss %.4f; moved %u occluded %u gap-filled %u\n",
                  t[0], t[1], t[2], mr.correlation, mr.data_loss, must_lose, outliers, rp.known_count,
                  mg.correlation, mg.data_loss, st.moved, st.occluded, st.gap_filled);
    /* every texel o sees lands (triangles close the magnification gaps); beyond what o
     * cannot see, only the one-texel seams along depth edges where no triangle is drawn */
    assert_true(mr.data_loss >= must_lose - 0.002 && mr.data_loss <= must_lose + 0.01);
    assert_true(outliers <= (int)(rp.known_count / 2000)); /* ≤ 0.05 %: texels at depth edges */
    assert_true(mr.correlation > 0.98);
    assert_int_equal(st.moved, in.known_count);
    assert_true(st.gap_filled > 0 && st.occluded > 0);
    assert_true(fabs(st.covered_out_sr - 4 * PI_D * (1 - mr.data_loss)) < 1e-3);
    *corr_reproject = mr.correlation, *corr_gardner = mg.correlation;
    em_free(&in), em_free(&truth), em_free(&rp), em_free(&ga);
    dynem__synth_destroy(s);
}

static void test_room_translation(void** state)
{
    (void)state;
    const float ts[3][3] = {{0.1f, 0, 0}, {-0.05f, 0.08f, 0.12f}, {0.3f, 0, 0}};
    for (int k = 0; k < 3; ++k) {
        double cr, cg;
        check_room_translation(ts[k], &cr, &cg);
        assert_true(cr > cg); /* the paper's Fig. 7 comparison, analytically */
    }
}

/* A sphere of radius R around o, coloured by direction: Gardner's assumption holds
 * exactly, so both operators must reproduce the sphere seen from o + t. */
static void sphere_em(em_arrays* e, const float c[3], const float o[3], float R)
{
    for (int i = 0; i < e->w * e->h; ++i) {
        double d[3];
        texel_dir(e->w, e->h, i, d);
        /* o + s d on |x − c| = R */
        double oc[3], b = 0, cc = 0;
        for (int k = 0; k < 3; ++k) oc[k] = o[k] - c[k], b += oc[k] * d[k], cc += oc[k] * oc[k];
        const double sd = -b + sqrt(b * b - cc + (double)R * R);
        double p[3];
        for (int k = 0; k < 3; ++k) p[k] = (o[k] + sd * d[k] - c[k]) / R;
        e->depth[i] = (float)sd, e->known[i] = 1;
        e->colour[3 * i] = (float)(1.5 + sin(3 * p[0]) * cos(2 * p[1]));
        e->colour[3 * i + 1] = (float)(1.5 + sin(2 * p[2] + p[1]));
        e->colour[3 * i + 2] = (float)(1.5 + cos(4 * p[0] * p[2]));
    }
    e->known_count = (uint32_t)(e->w * e->h);
    memcpy(e->origin, o, sizeof e->origin);
}

static void test_sphere_scene_both_operators(void** state)
{
    (void)state;
    const float c[3] = {0.3f, 1.2f, -0.4f}, t[3] = {0.15f, -0.1f, 0.2f}, R = 1.5f;
    float o2[3];
    for (int k = 0; k < 3; ++k) o2[k] = c[k] + t[k];
    em_arrays in = em_alloc(W, H), truth = em_alloc(W, H);
    sphere_em(&in, c, c, R), sphere_em(&truth, c, o2, R);
    em_arrays rp = translated(&in, o2, DYNEM_TRANSLATE_REPROJECT, 1, NULL);
    dynem_em_view v = view_of(&in);
    em_arrays ga = em_alloc(W, H);
    dynem_em_buffers b = buffers_of(&ga);
    dynem_translate_desc d = {.op = DYNEM_TRANSLATE_GARDNER, .gardner_radius = R};
    assert_int_equal(dynem_em_translate(&d, &v, o2, &b, NULL), DYNEM_OK);
    take_result(&ga, &b);
    dynem_em_metrics mr = compare(&rp, &truth), mg = compare(&ga, &truth);
    double worst_g = 0;
    for (int i = 0; i < W * H; ++i)
        if (ga.known[i]) worst_g = fmax(worst_g, fabs(ga.depth[i] - truth.depth[i]) / truth.depth[i]);
    print_message("sphere: reprojection corr %.6f loss %.5f; gardner corr %.6f loss %.5f, max depth rel err %.2g\n",
                  mr.correlation, mr.data_loss, mg.correlation, mg.data_loss, worst_g);
    assert_true(mg.data_loss == 0 && mr.data_loss < 1e-3);
    assert_true(mg.correlation > 0.9999 && mr.correlation > 0.9999);
    assert_true(worst_g < 1e-5); /* Gardner's range is the sphere's, in float */
    assert_true(depth_outliers(&rp, &truth, 1) == 0);
    em_free(&in), em_free(&truth), em_free(&rp), em_free(&ga);
}

/* There and back: what survives is the original (within the interpolation), what is lost
 * is what data_loss says. */
static void test_there_and_back(void** state)
{
    (void)state;
    dynem__synth* s = room();
    float o[3], o2[3];
    dynem__synth_origin(s, o);
    memcpy(o2, o, sizeof o);
    o2[0] += 0.2f, o2[2] -= 0.1f;
    em_arrays in = analytic_em(s, o);
    em_arrays there = translated(&in, o2, DYNEM_TRANSLATE_REPROJECT, 1, NULL);
    em_arrays back = translated(&there, o, DYNEM_TRANSLATE_REPROJECT, 2, NULL);
    dynem_em_metrics m = compare(&back, &in);
    double lost = 0, all = 0, ref_loss, ref_rgb[3];
    int gained = 0;
    for (int i = 0; i < W * H; ++i) {
        const double w = (double)ref_solid_angle(W, H, i / W);
        all += w * in.known[i], lost += w * (in.known[i] && !back.known[i]), gained += back.known[i] && !in.known[i];
    }
    ref_metrics(&back, &in, &ref_loss, ref_rgb);
    const int outliers = depth_outliers(&back, &in, 2);
    print_message("there and back (0.2, 0, -0.1): loss %.4f (counted %.4f), corr %.5f, depth outliers %d\n",
                  m.data_loss, lost / all, m.correlation, outliers);
    assert_int_equal(gained, 0);
    assert_true(fabs(m.data_loss - lost / all) < 1e-9);
    const double must_lose = occluded_share(s, &in, o2); /* what o2 cannot see of o's view */
    print_message("  o's view hidden from o2: %.4f\n", must_lose);
    assert_true(m.data_loss >= must_lose - 0.002 && m.data_loss <= must_lose + 0.01);
    assert_true(m.correlation > 0.98);
    assert_true(outliers <= (int)(back.known_count / 2000));
    em_free(&in), em_free(&there), em_free(&back);
    dynem__synth_destroy(s);
}

static void random_em(em_arrays* e, uint64_t seed, double known_share)
{
    for (int i = 0; i < e->w * e->h; ++i) {
        seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
        const double u = (double)(seed >> 11) / 9007199254740992.0;
        e->known[i] = u < known_share;
        e->depth[i] = e->known[i] ? (float)(0.5 + 3 * u) : 0;
        for (int c = 0; c < 3; ++c) {
            seed = seed * 6364136223846793005ULL + 1442695040888963407ULL;
            e->colour[3 * i + c] = (float)((seed >> 40) * (1.0 / 16777216.0)) + (float)(c * 0.2 * (i % 97) / 97.0);
        }
    }
}

static void test_metrics_brute_force(void** state)
{
    (void)state;
    const int sizes[3][2] = {{64, 32}, {200, 100}, {7, 3}};
    for (int k = 0; k < 3; ++k) {
        em_arrays a = em_alloc(sizes[k][0], sizes[k][1]), t = em_alloc(sizes[k][0], sizes[k][1]);
        random_em(&a, 11 + k, 0.7), random_em(&t, 12 + k, 0.9);
        for (int i = 0; i < a.w * a.h; i += 3) /* correlated in part */
            for (int c = 0; c < 3; ++c) a.colour[3 * i + c] = 2 * t.colour[3 * i + c] + 0.1f;
        dynem_em_metrics m = compare(&a, &t);
        double loss, rgb[3];
        ref_metrics(&a, &t, &loss, rgb);
        print_message("%dx%d: loss %.12f (ref %.12f) corr %.12f %.12f %.12f (ref %.12f %.12f %.12f)\n", a.w, a.h,
                      m.data_loss, loss, m.correlation_rgb[0], m.correlation_rgb[1], m.correlation_rgb[2], rgb[0],
                      rgb[1], rgb[2]);
        assert_true(fabs(m.data_loss - loss) < 1e-12);
        for (int c = 0; c < 3; ++c) assert_true(fabs(m.correlation_rgb[c] - rgb[c]) < 1e-9);
        assert_true(fabs(m.correlation - (rgb[0] + rgb[1] + rgb[2]) / 3) < 1e-9);
        /* an affine copy correlates exactly; a negated one anti-correlates */
        memcpy(a.known, t.known, (size_t)a.w * a.h);
        for (int i = 0; i < 3 * a.w * a.h; ++i) a.colour[i] = 3 * t.colour[i] + 1;
        m = compare(&a, &t);
        assert_true(fabs(m.correlation - 1) < 1e-6 && m.data_loss == 0);
        for (int i = 0; i < 3 * a.w * a.h; ++i) a.colour[i] = -t.colour[i];
        m = compare(&a, &t);
        assert_true(fabs(m.correlation + 1) < 1e-9);
        em_free(&a), em_free(&t);
    }
    /* nothing in common: no correlation (NaN), all lost */
    em_arrays a = em_alloc(16, 8), t = em_alloc(16, 8);
    for (int i = 0; i < 16 * 8; ++i) a.known[i] = i & 1, t.known[i] = !(i & 1);
    dynem_em_metrics m = compare(&a, &t);
    assert_true(isnan(m.correlation) && m.data_loss == 1 && m.overlap_sr == 0);
    em_free(&a), em_free(&t);
}

static void test_threads_bit_identical(void** state)
{
    (void)state;
    dynem__synth* s = room();
    float o[3], o2[3];
    dynem__synth_origin(s, o);
    memcpy(o2, o, sizeof o);
    o2[0] += 0.25f, o2[1] -= 0.3f; /* rows move between bands */
    em_arrays in = analytic_em(s, o);
    const int threads[3] = {2, 3, 7};
    for (int op = 0; op < 2; ++op) {
        dynem_translate_stats s1 = {.struct_size = sizeof s1};
        em_arrays one = translated(&in, o2, (dynem_translate_operator)op, 1, &s1);
        for (int k = 0; k < 3; ++k) {
            dynem_translate_stats sk = {.struct_size = sizeof sk};
            em_arrays many = translated(&in, o2, (dynem_translate_operator)op, threads[k], &sk);
            assert_memory_equal(one.colour, many.colour, sizeof(float) * 3 * W * H);
            assert_memory_equal(one.depth, many.depth, sizeof(float) * W * H);
            assert_memory_equal(one.known, many.known, (size_t)W * H);
            assert_int_equal(one.known_count, many.known_count);
            assert_memory_equal(&s1, &sk, sizeof s1);
            em_free(&many);
        }
        em_free(&one);
    }
    em_free(&in);
    dynem__synth_destroy(s);
}

/* Every bad input: INVALID_ARGUMENT, and the output's bytes as they were. */
static void expect_rejected(const dynem_translate_desc* d, const dynem_em_view* v, const float* o, dynem_em_buffers* b,
                            const em_arrays* out)
{
    assert_int_equal(dynem_em_translate(d, v, o, b, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_true(strlen(dynem_last_error()) > 0);
    for (int i = 0; i < out->w * out->h; ++i) {
        assert_int_equal(out->known[i], 0xab);
        assert_true(isnan(out->depth[i]));
    }
}

static void test_bad_input(void** state)
{
    (void)state;
    enum { w = 32, h = 16 };
    em_arrays in = em_alloc(w, h), out = em_alloc(w, h);
    random_em(&in, 5, 0.8);
    memset(out.known, 0xab, w * h);
    for (int i = 0; i < w * h; ++i) out.depth[i] = NAN;
    dynem_em_view v = view_of(&in);
    dynem_em_buffers b = buffers_of(&out);
    const float o[3] = {0.1f, 0, 0}, zero[3] = {0, 0, 0};
    for (int op = 0; op < 2; ++op) {
        dynem_translate_desc d = {.op = (dynem_translate_operator)op};
        expect_rejected(&d, NULL, o, &b, &out);
        expect_rejected(&d, &v, NULL, &b, &out);
        expect_rejected(&d, &v, o, NULL, &out);
        dynem_em_view nv = v;
        nv.depth = NULL;
        expect_rejected(&d, &nv, o, &b, &out);
        dynem_em_buffers bb = b;
        bb.width = w / 2;
        expect_rejected(&d, &v, o, &bb, &out);
        bb = b, bb.known = NULL;
        expect_rejected(&d, &v, o, &bb, &out);
        bb = b, bb.colour = (float*)in.colour + 5; /* aliasing the input */
        expect_rejected(&d, &v, o, &bb, &out);
        bb = b, bb.depth = out.colour + 7;           /* out arrays overlapping */
        expect_rejected(&d, &v, o, &bb, &out);
        const float nan_o[3] = {0, NAN, 0}, far_o[3] = {2e6f, 0, 0}, inf_o[3] = {0, 0, INFINITY};
        expect_rejected(&d, &v, nan_o, &b, &out);
        expect_rejected(&d, &v, far_o, &b, &out);
        expect_rejected(&d, &v, inf_o, &b, &out);
        nv = v, nv.origin[0] = NAN;
        expect_rejected(&d, &nv, o, &b, &out);
        dynem_translate_desc dd = d;
        dd.threads = -1;
        expect_rejected(&dd, &v, o, &b, &out);
        dd.threads = 65;
        expect_rejected(&dd, &v, o, &b, &out);
        dd = d, dd.gardner_radius = -1;
        expect_rejected(&dd, &v, o, &b, &out);
        dd = d, dd.op = (dynem_translate_operator)7;
        expect_rejected(&dd, &v, o, &b, &out);
        /* bad depths of known texels, also for the identity */
        const float bad_depths[3] = {-1.f, NAN, INFINITY};
        for (int k = 0; k < 3; ++k) {
            const int i = 77;
            const uint8_t keep_known = in.known[i];
            const float keep = in.depth[i];
            in.known[i] = 1, in.depth[i] = bad_depths[k];
            expect_rejected(&d, &v, o, &b, &out);
            expect_rejected(&d, &v, zero, &b, &out);
            in.known[i] = keep_known, in.depth[i] = keep;
        }
    }
    /* a negative depth of an unknown texel is not read */
    in.known[3] = 0, in.depth[3] = -5;
    assert_int_equal(dynem_em_translate(NULL, &v, o, &b, NULL), DYNEM_OK);
    /* metrics */
    dynem_em_metrics m = {.struct_size = sizeof m};
    dynem_em_view small = v;
    small.width = w / 2;
    assert_int_equal(dynem_em_compare(&v, &small, &m), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_em_compare(NULL, &v, &m), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_em_compare(&v, &v, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    small = v, small.known = NULL;
    assert_int_equal(dynem_em_compare(&v, &small, &m), DYNEM_ERROR_INVALID_ARGUMENT);
    m.struct_size = sizeof m + 8;
    assert_int_equal(dynem_em_compare(&v, &v, &m), DYNEM_ERROR_UNSUPPORTED);
    em_free(&in), em_free(&out);
}

/* ------------------------------------------------------------------ the paper's Fig. 7 case */

enum { SYNTH_W = 1000, SYNTH_H = 500, SYNTH_FRAMES = 48 };

static void feed(dynem__synth* s, dynem_acquirer* const* acq, int n)
{
    dynem__synth_frame f;
    assert_true(dynem__synth_frame_alloc(s, &f));
    for (int i = 0; i < SYNTH_FRAMES; ++i) {
        dynem__synth_render(s, i, &f);
        dynem_colour_frame c;
        dynem_depth_frame d;
        dynem__synth_colour_desc(s, &f, &c);
        dynem__synth_depth_desc(&f, &d);
        for (int k = 0; k < n; ++k) {
            assert_int_equal(dynem_acquirer_submit_colour(acq[k], &c), DYNEM_OK);
            assert_int_equal(dynem_acquirer_submit_depth(acq[k], &d), DYNEM_OK);
        }
    }
    dynem__synth_frame_free(&f);
}

static void test_synthetic_room_fig7(void** state)
{
    (void)state;
    dynem__synth_desc sd = {.seed = 1, .frames = 240};
    dynem__synth* s = dynem__synth_create(&sd);
    assert_non_null(s);
    dynem_acquirer_desc d = {.em_width = SYNTH_W, .em_height = SYNTH_H};
    dynem__synth_origin(s, d.origin);
    dynem_context* ctx;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    dynem_acquirer* acq[2];
    assert_int_equal(dynem_acquirer_create(ctx, &d, &acq[0]), DYNEM_OK);
    float o2[3] = {d.origin[0] + 0.1f, d.origin[1], d.origin[2]};
    memcpy(d.origin, o2, sizeof o2);
    assert_int_equal(dynem_acquirer_create(ctx, &d, &acq[1]), DYNEM_OK);
    feed(s, acq, 2);
    dynem_em_view em, truth;
    dynem_acquirer_em(acq[0], &em), dynem_acquirer_em(acq[1], &truth);
    em_arrays rp = em_alloc(SYNTH_W, SYNTH_H), ga = em_alloc(SYNTH_W, SYNTH_H);
    dynem_em_buffers br = buffers_of(&rp), bg = buffers_of(&ga);
    dynem_translate_desc dr = {0}, dg = {.op = DYNEM_TRANSLATE_GARDNER};
    assert_int_equal(dynem_em_translate(&dr, &em, o2, &br, NULL), DYNEM_OK);
    assert_int_equal(dynem_em_translate(&dg, &em, o2, &bg, NULL), DYNEM_OK);
    take_result(&rp, &br), take_result(&ga, &bg);
    dynem_em_metrics mr = {0}, mg = {0}, m0 = {0};
    assert_int_equal(dynem_em_compare(&(dynem_em_view){SYNTH_W, SYNTH_H, rp.colour, rp.depth, rp.known, {0}, 0}, &truth, &mr),
                     DYNEM_OK);
    assert_int_equal(dynem_em_compare(&(dynem_em_view){SYNTH_W, SYNTH_H, ga.colour, ga.depth, ga.known, {0}, 0}, &truth, &mg),
                     DYNEM_OK);
    assert_int_equal(dynem_em_compare(&em, &truth, &m0), DYNEM_OK); /* not translated at all */
    print_message("synthetic room, 10 cm along x, %d frames %dx%d: reprojection corr %.4f loss %.4f; gardner corr "
                  "%.4f loss %.4f; untranslated corr %.4f\n",
                  SYNTH_FRAMES, SYNTH_W, SYNTH_H, mr.correlation, mr.data_loss, mg.correlation, mg.data_loss,
                  m0.correlation);
    assert_true(mr.correlation > mg.correlation);
    assert_true(mr.correlation > m0.correlation);
    em_free(&rp), em_free(&ga);
    dynem_acquirer_destroy(acq[0]), dynem_acquirer_destroy(acq[1]);
    dynem_context_destroy(ctx);
    dynem__synth_destroy(s);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_zero_is_identity),
        cmocka_unit_test(test_room_translation),
        cmocka_unit_test(test_sphere_scene_both_operators),
        cmocka_unit_test(test_there_and_back),
        cmocka_unit_test(test_metrics_brute_force),
        cmocka_unit_test(test_threads_bit_identical),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_synthetic_room_fig7),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
