/* test_up_axis.c — the world's up direction (dynem/scene.h, dynem_session_desc.up).
 *
 * - dynem_up_rotation against its definition: R·unit(up) = +Y, orthonormal, det +1, the
 *   smallest such rotation (angle = acos(up·Y)), exact identity for +Y multiples, the
 *   documented 180° turn about X for −Y; just off ±Y (1e-7 … 0.1 rad) still orthonormal to
 *   1e-6 and taken by dynem_sh_rotate; bad up refused (also by dynem_session_create).
 * - set_origin and set_object_position (temporary, permanent) in a turned world against the
 *   gravity-aligned and the unturned runs; the snapshot's world_to_lighting against its
 *   definition; dynem_session_lighting_world_sh against the unturned SH turned by Q.
 * - Cameras whose y axes cancel: FLOOR (said so) or a refusal, never a zero up.
 * - The synthetic room turned by random world rotations Q, run with up = Q·(0,1,0),
 *   against the gravity-aligned run (band energies Σ_m c_lm² to 1e-3 relative, the same
 *   dominant light) and against the unturned run (see test_synth_turned_matches).
 * - The estimate (dynem_estimate_up / _points) on the turned synthetic sequences, on the
 *   real 7-Scenes frames (world +Y roughly down) and on their TUM layout (Z up), within
 *   the errors docs/SCENE.md states. The 7-Scenes reference is independent of the
 *   estimator: a RANSAC plane fit on the points of all 50 frames (the largest plane
 *   whose normal is within 45° of the cameras' up: the kitchen counter), refined by least
 *   squares. The 7-Scenes tests skip (with a message) without ../shared/data. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "dynem/scene.h"
#include "dynem/session.h"
#include "scenes.h"
#include "synth.h"

enum { SYNTH_FRAMES = 30, BANDS = 4, EM_W = 800, EM_H = 400, UP_FRAMES = 10, SCENES_FIRST = 150, SCENES_N = 50 };

/* Bounds stated in docs/SCENE.md (COMBINED, the default, from UP_FRAMES frames). */
#define SYNTH_UP_BOUND_DEG 1.5
#define SCENES_UP_BOUND_DEG 2.5
#define LIGHT_DIR_BOUND_DEG 5.0

static double dot3(const double a[3], const double b[3]) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static double angle_deg(const double a[3], const double b[3])
{
    double la = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]), lb = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
    double c = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / (la * lb);
    return acos(c > 1 ? 1 : c < -1 ? -1 : c) * 180 / M_PI;
}

static double angle_deg_f(const float a[3], const double b[3])
{
    double d[3] = {a[0], a[1], a[2]};
    return angle_deg(d, b);
}

/* Q (row-major) about a unit axis by deg. */
static void axis_angle(const double ax[3], double deg, double q[9])
{
    double c = cos(deg * M_PI / 180), s = sin(deg * M_PI / 180), x = ax[0], y = ax[1], z = ax[2];
    double m[9] = {c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s,
                   y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s,
                   z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)};
    memcpy(q, m, sizeof m);
}

static double lcg(uint32_t* s)
{
    *s = *s * 1664525u + 1013904223u;
    return (*s >> 8) / 16777216.0;
}

/* A random rotation: uniform axis, angle in [20°, 180°]. */
static void random_rotation(uint32_t* seed, double q[9])
{
    double z = 2 * lcg(seed) - 1, phi = 2 * M_PI * lcg(seed), r = sqrt(1 - z * z);
    double ax[3] = {r * cos(phi), r * sin(phi), z};
    axis_angle(ax, 20 + 160 * lcg(seed), q);
}

static void mul(const double q[9], const double v[3], double out[3])
{
    for (int k = 0; k < 3; ++k) out[k] = q[3 * k] * v[0] + q[3 * k + 1] * v[1] + q[3 * k + 2] * v[2];
}

static void mul_t(const double q[9], const double v[3], double out[3])
{
    for (int k = 0; k < 3; ++k) out[k] = q[k] * v[0] + q[3 + k] * v[1] + q[6 + k] * v[2];
}

/* A random world turn q, the world's up in it (upf = q·(0,1,0)), R = dynem_up_rotation(upf)
 * and A = R·q: the turn about +Y that the gravity-aligned frame keeps. */
static void turned_world(uint32_t* seed, double q[9], float upf[3], double R[9], double A[9])
{
    double y[3] = {0, 1, 0}, up[3];
    random_rotation(seed, q);
    mul(q, y, up);
    float Rf[9];
    for (int k = 0; k < 3; ++k) upf[k] = (float)up[k];
    assert_int_equal(dynem_up_rotation(upf, Rf), DYNEM_OK);
    for (int i = 0; i < 9; ++i) R[i] = Rf[i], A[i] = 0;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            for (int k = 0; k < 3; ++k) A[3 * i + j] += R[3 * i + k] * q[3 * k + j];
}

static void turn_pose(const double q[9], float pose[16])
{
    for (int c = 0; c < 4; ++c) {
        double v[3] = {pose[4 * c], pose[4 * c + 1], pose[4 * c + 2]}, o[3];
        mul(q, v, o);
        for (int k = 0; k < 3; ++k) pose[4 * c + k] = (float)o[k];
    }
}

/* ---------------------------------------------------------------- rotation */

static void test_rotation_definition(void** state)
{
    (void)state;
    uint32_t seed = 7;
    for (int t = 0; t < 200; ++t) {
        double z = 2 * lcg(&seed) - 1, phi = 2 * M_PI * lcg(&seed), r = sqrt(1 - z * z), len = 0.01 + 10 * lcg(&seed);
        float up[3] = {(float)(len * r * cos(phi)), (float)(len * z), (float)(len * r * sin(phi))};
        float R[9];
        assert_int_equal(dynem_up_rotation(up, R), DYNEM_OK);
        double u[3] = {up[0], up[1], up[2]}, ru[3], RR[9] = {0};
        double l = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
        for (int k = 0; k < 3; ++k) u[k] /= l;
        for (int k = 0; k < 3; ++k) ru[k] = R[3 * k] * u[0] + R[3 * k + 1] * u[1] + R[3 * k + 2] * u[2];
        assert_true(fabs(ru[0]) < 1e-6 && fabs(ru[1] - 1) < 1e-6 && fabs(ru[2]) < 1e-6);
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j)
                for (int k = 0; k < 3; ++k) RR[3 * i + j] += (double)R[3 * k + i] * R[3 * k + j];
        for (int i = 0; i < 9; ++i) assert_true(fabs(RR[i] - (i % 4 == 0)) < 1e-6);
        double det = R[0] * ((double)R[4] * R[8] - (double)R[5] * R[7]) - R[1] * ((double)R[3] * R[8] - (double)R[5] * R[6]) +
                     R[2] * ((double)R[3] * R[7] - (double)R[4] * R[6]);
        assert_true(fabs(det - 1) < 1e-6);
        /* smallest: its angle (from the trace) is the angle between up and +Y */
        double angle = acos(fmin(1, fmax(-1, (R[0] + R[4] + R[8] - 1) / 2.0)));
        if (u[1] > -0.999) assert_true(fabs(angle - acos(u[1])) < 1e-5);
    }
    static const float id[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, flip[9] = {1, 0, 0, 0, -1, 0, 0, 0, -1};
    float R[9];
    assert_int_equal(dynem_up_rotation((float[3]){0, 0, 0}, R), DYNEM_OK);
    assert_memory_equal(R, id, sizeof id);
    assert_int_equal(dynem_up_rotation((float[3]){0, 3, 0}, R), DYNEM_OK);
    assert_memory_equal(R, id, sizeof id);
    assert_int_equal(dynem_up_rotation((float[3]){0, -2, 0}, R), DYNEM_OK);
    assert_memory_equal(R, flip, sizeof flip);
    memcpy(R, id, sizeof id);
    assert_int_equal(dynem_up_rotation((float[3]){NAN, 1, 0}, R), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_up_rotation((float[3]){0, INFINITY, 0}, R), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_up_rotation((float[3]){1e-38f, 0, 0}, R), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_memory_equal(R, id, sizeof id); /* untouched */
}

/* |R·unit(up) − Y| and |RᵀR − I| (max component), in double. */
static void rotation_errors(const float up[3], const float R[9], double* e_up, double* e_ortho)
{
    double u[3] = {up[0], up[1], up[2]}, l = sqrt(dot3(u, u));
    *e_up = *e_ortho = 0;
    for (int k = 0; k < 3; ++k) {
        double ru = (R[3 * k] * u[0] + R[3 * k + 1] * u[1] + R[3 * k + 2] * u[2]) / l;
        *e_up = fmax(*e_up, fabs(ru - (k == 1)));
    }
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            double rr = 0;
            for (int k = 0; k < 3; ++k) rr += (double)R[3 * k + i] * R[3 * k + j];
            *e_ortho = fmax(*e_ortho, fabs(rr - (i == j)));
        }
}

/* Just off ±Y (ε from 1e-7 to 1e-1 rad, several azimuths): still a rotation taking up to
 * +Y. Near −Y the Rodrigues denominator 1 + c cancels (computed directly, R is off
 * orthonormal by 3.6e-4 at ε = 1e-6 and dynem_sh_rotate refuses it). */
static void test_rotation_near_poles(void** state)
{
    (void)state;
    double worst_up = 0, worst_ortho = 0;
    for (int pole = -1; pole <= 1; pole += 2)
        for (double eps = 1e-7; eps <= 0.11; eps *= 1.5)
            for (int a = 0; a < 7; ++a) {
                double phi = 0.3 + a * 2 * M_PI / 7;
                float up[3] = {(float)(sin(eps) * cos(phi)), (float)(pole * cos(eps)), (float)(sin(eps) * sin(phi))}, R[9];
                assert_int_equal(dynem_up_rotation(up, R), DYNEM_OK);
                double e_up, e_ortho;
                rotation_errors(up, R, &e_up, &e_ortho);
                worst_up = fmax(worst_up, e_up), worst_ortho = fmax(worst_ortho, e_ortho);
                if (e_up > 1e-6 || e_ortho > 1e-6)
                    printf("pole %d, eps %.3g, phi %.2f: R up off +Y by %.2e, RtR off I by %.2e\n", pole, eps, phi, e_up,
                           e_ortho);
                assert_true(e_up <= 1e-6 && e_ortho <= 1e-6);
                /* the session's SH turn takes it */
                float sh[16][3] = {{1, 1, 1}, {0.2f, 0.1f, 0}}, out[16][3];
                assert_int_equal(dynem_sh_rotate(4, R, (const float(*)[3])sh, out), DYNEM_OK);
            }
    printf("near the poles: R up off +Y by %.2e, RtR off I by %.2e at worst\n", worst_up, worst_ortho);
}

static void test_session_refuses_bad_up(void** state)
{
    (void)state;
    dynem_context* ctx = NULL;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    const float bad[][3] = {{NAN, 1, 0}, {0, -INFINITY, 0}, {1e-38f, 0, -1e-39f}};
    for (int i = 0; i < 3; ++i) {
        dynem_session_desc d = {.struct_size = sizeof d, .synchronous = 1, .up = {bad[i][0], bad[i][1], bad[i][2]}};
        dynem_session* s = (dynem_session*)&d;
        assert_int_equal(dynem_session_create(ctx, &d, &s), DYNEM_ERROR_INVALID_ARGUMENT);
        assert_null(s);
        assert_non_null(strstr(dynem_last_error(), "desc.up"));
    }
    dynem_context_destroy(ctx);
}

/* ---------------------------------------------------------------- synthetic, turned */

typedef struct run_result {
    dynem_session_lighting l;
    uint64_t accepted;
} run_result;

/* What happens half-way through a run (at a point of the unturned world, turned with it). */
typedef enum midway { MIDWAY_NONE, MIDWAY_SET_ORIGIN, MIDWAY_OBJECT_TEMPORARY, MIDWAY_OBJECT_PERMANENT } midway;

static void turn_point(const double* q, const float p[3], float out[3])
{
    double v[3] = {p[0], p[1], p[2]}, o[3] = {p[0], p[1], p[2]};
    if (q) mul(q, v, o);
    for (int k = 0; k < 3; ++k) out[k] = (float)o[k];
}

static void run_synth_midway(const double* q, int with_up, midway what, const float at[3], run_result* out);

/* The synthetic room's first SYNTH_FRAMES frames through a synchronous session, the world
 * turned by q (NULL: not turned) and desc.up = q·(0,1,0) (or +Y when with_up is 0). */
static void run_synth(const double* q, int with_up, run_result* out) { run_synth_midway(q, with_up, MIDWAY_NONE, NULL, out); }

/* run_synth with `what` done at `at` (unturned world; turned by q) before frame SYNTH_FRAMES / 2. */
static void run_synth_midway(const double* q, int with_up, midway what, const float at[3], run_result* out)
{
    dynem_context* ctx = NULL;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    dynem__synth_desc sd = {.seed = 3, .frames = SYNTH_FRAMES};
    dynem__synth* syn = dynem__synth_create(&sd);
    dynem__synth_frame f;
    assert_true(syn && dynem__synth_frame_alloc(syn, &f));
    double o[3], y[3] = {0, 1, 0}, up[3] = {0, 1, 0};
    float origin[3];
    dynem__synth_origin(syn, origin);
    if (q) {
        double v[3] = {origin[0], origin[1], origin[2]};
        mul(q, v, o);
        if (with_up) mul(q, y, up);
        for (int k = 0; k < 3; ++k) origin[k] = (float)o[k];
    }
    dynem_session_desc d = {.struct_size = sizeof d, .bands = BANDS, .synchronous = 1,
                            .acquirer = {.em_width = EM_W, .em_height = EM_H},
                            .up = {(float)up[0], (float)up[1], (float)up[2]}};
    memcpy(d.acquirer.origin, origin, sizeof origin);
    dynem_session* s = NULL;
    assert_int_equal(dynem_session_create(ctx, &d, &s), DYNEM_OK);
    for (int i = 0; i < SYNTH_FRAMES; ++i) {
        if (i == SYNTH_FRAMES / 2 && what != MIDWAY_NONE) {
            float p[3];
            turn_point(q, at, p);
            dynem_status st = what == MIDWAY_SET_ORIGIN ? dynem_session_set_origin(s, p)
                              : dynem_session_set_object_position(
                                    s, p, what == MIDWAY_OBJECT_TEMPORARY ? DYNEM_MOVE_TEMPORARY : DYNEM_MOVE_PERMANENT);
            assert_int_equal(st, DYNEM_OK);
        }
        dynem__synth_render(syn, i, &f);
        dynem_depth_frame df;
        dynem_colour_frame cf;
        dynem__synth_depth_desc(&f, &df);
        dynem__synth_colour_desc(syn, &f, &cf);
        if (q) turn_pose(q, df.camera.pose), turn_pose(q, cf.camera.pose);
        assert_int_equal(dynem_session_push_colour(s, &cf), DYNEM_OK);
        assert_int_equal(dynem_session_push_depth(s, &df), DYNEM_OK);
    }
    out->l = (dynem_session_lighting){.struct_size = sizeof out->l};
    assert_int_equal(dynem_session_lighting_get(s, &out->l), DYNEM_OK);
    dynem_session_stats st = {.struct_size = sizeof st};
    dynem_session_stats_get(s, &st);
    out->accepted = st.depth_accepted;
    dynem_session_destroy(s);
    dynem__synth_frame_free(&f);
    dynem__synth_destroy(syn);
    dynem_context_destroy(ctx);
}

static void band_energies(const float (*sh)[3], double e[BANDS][3])
{
    for (int l = 0; l < BANDS; ++l)
        for (int c = 0; c < 3; ++c) {
            e[l][c] = 0;
            for (int m = -l; m <= l; ++m) e[l][c] += (double)sh[l * l + l + m][c] * sh[l * l + l + m][c];
        }
}

static double energy_error(const run_result* a, const run_result* b)
{
    double ea[BANDS][3], eb[BANDS][3], worst = 0;
    band_energies((const float(*)[3])a->l.sh, ea);
    band_energies((const float(*)[3])b->l.sh, eb);
    for (int l = 0; l < BANDS; ++l)
        for (int c = 0; c < 3; ++c) worst = fmax(worst, fabs(ea[l][c] - eb[l][c]) / eb[l][c]);
    return worst;
}

static void dominant_dir(const run_result* r, double d[3])
{
    float dir[3], rgb[3];
    assert_int_equal(dynem_sh_dominant_light(BANDS, (const float(*)[3])r->l.sh, dir, rgb), DYNEM_OK);
    for (int k = 0; k < 3; ++k) d[k] = dir[k];
}

/* For each random Q: the run in Q's world with up = Q·(0,1,0) against
 *  - the gravity-aligned run (the world turned by A = R·Q, a turn about +Y, up +Y: what the
 *    session builds from the turned input): the same EM up to float rounding, so band
 *    energies to 1e-3, coefficients to 1e-3 of c00, the same dominant light;
 *  - the unturned run: its EM is sampled on a grid turned about +Y (the aligned frame keeps
 *    Q's azimuth), and the small, clipped ceiling light at this EM size (800 × 400) moves
 *    c00 by up to 1.3 % and the dominant light by up to 3.5° (measured, docs/SCENE.md): band
 *    energies within 0.15, the dominant light mapped back to the original world (Qᵀ Rᵀ)
 *    within LIGHT_DIR_BOUND_DEG, the world-frame coefficients (world_to_lighting's
 *    transpose applied, as dynem_session_draw does) equal to the unturned ones turned by Q
 *    within 3e-2 of c00 — a wrong turn (Q instead of Qᵀ, R instead of Rᵀ) is off by tens of
 *    degrees —; the EM origin reported in Q's world. */
static void test_synth_turned_matches(void** state)
{
    (void)state;
    run_result ref;
    run_synth(NULL, 0, &ref);
    static const float id[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    assert_memory_equal(ref.l.world_to_lighting, id, sizeof id);
    float ref_world[DYNEM_SH_MAX_COEFFS][3];
    assert_int_equal(dynem_session_lighting_world_sh(&ref.l, ref_world), DYNEM_OK);
    assert_memory_equal(ref_world, ref.l.sh, sizeof(float[3]) * BANDS * BANDS); /* +Y: untouched */
    assert_int_equal(dynem_session_lighting_world_sh(NULL, ref_world), DYNEM_ERROR_INVALID_ARGUMENT);
    double dref[3];
    dominant_dir(&ref, dref);
    uint32_t seed = 2024;
    for (int t = 0; t < 3; ++t) {
        double q[9], R[9], A[9];
        float upf[3];
        turned_world(&seed, q, upf, R, A);
        run_result got, aligned;
        run_synth(q, 1, &got);
        run_synth(A, 0, &aligned);
        assert_int_equal(got.accepted, ref.accepted);
        assert_int_equal(aligned.accepted, ref.accepted);
        /* the snapshot's rotation against its definition, not against dynem_up_rotation */
        double e_up, e_ortho;
        rotation_errors(upf, got.l.world_to_lighting, &e_up, &e_ortho);
        assert_true(e_up <= 1e-6 && e_ortho <= 1e-6);

        double e_aligned = energy_error(&got, &aligned), e_ref = energy_error(&got, &ref), c_aligned = 0;
        for (int i = 0; i < BANDS * BANDS; ++i)
            for (int c = 0; c < 3; ++c)
                c_aligned = fmax(c_aligned, fabs(got.l.sh[i][c] - aligned.l.sh[i][c]) / fabs(aligned.l.sh[0][c]));
        double dg[3], da[3], dw[3], d0[3];
        dominant_dir(&got, dg), dominant_dir(&aligned, da);
        mul_t(R, dg, dw), mul_t(q, dw, d0);
        double light_aligned = angle_deg(dg, da), light_ref = angle_deg(d0, dref);
        /* world-frame coefficients = the unturned ones turned by Q (sh.h: rot column-major) */
        float world[DYNEM_SH_MAX_COEFFS][3], want[DYNEM_SH_MAX_COEFFS][3], qc[9];
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 3; ++j) qc[3 * j + i] = (float)q[3 * i + j];
        assert_int_equal(dynem_session_lighting_world_sh(&got.l, world), DYNEM_OK); /* as dynem_session_draw */
        assert_int_equal(dynem_sh_rotate(BANDS, qc, (const float(*)[3])ref.l.sh, want), DYNEM_OK);
        double coeff_ref = 0;
        for (int i = 0; i < BANDS * BANDS; ++i)
            for (int c = 0; c < 3; ++c) coeff_ref = fmax(coeff_ref, fabs(world[i][c] - want[i][c]) / fabs(ref.l.sh[0][c]));
        double o0[3] = {ref.l.em_origin[0], ref.l.em_origin[1], ref.l.em_origin[2]}, o[3], origin_err = 0;
        mul(q, o0, o);
        for (int k = 0; k < 3; ++k) origin_err = fmax(origin_err, fabs(got.l.em_origin[k] - o[k]));
        printf("turned world %d: against the gravity-aligned run: band energies %.2e, coeffs %.2e of c00, light %.4f "
               "deg; against the unturned run: band energies %.2e, world coeffs %.2e of c00, light %.3f deg; origin "
               "%.1e m\n",
               t, e_aligned, c_aligned, light_aligned, e_ref, coeff_ref, light_ref, origin_err);
        assert_true(e_aligned <= 1e-3);
        assert_true(c_aligned <= 1e-3);
        assert_true(light_aligned <= 0.01);
        assert_true(e_ref <= 0.15);
        assert_true(coeff_ref <= 3e-2);
        assert_true(light_ref <= LIGHT_DIR_BOUND_DEG);
        assert_true(origin_err <= 1e-5);
    }
}

/* set_origin and set_object_position (temporary, permanent) half-way, in Q's world with
 * up = Q·(0,1,0), at Q·p: against the gravity-aligned run (A = R·Q, up +Y, at A·p) to
 * float rounding (band energies and coefficients 1e-3, light 0.01°), against the unturned
 * run at p within the bounds of test_synth_turned_matches; the origins reported in Q's
 * world (lighting_origin = Q·p; em_origin Q·p, or Q·(the first origin) for a temporary
 * move). A slip (Rᵀ for R) in these two entry points moves the point by metres. */
static void test_synth_turned_origin_and_object(void** state)
{
    (void)state;
    dynem_context* ctx = NULL;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    dynem__synth_desc sd = {.seed = 3, .frames = SYNTH_FRAMES};
    dynem__synth* syn = dynem__synth_create(&sd);
    assert_non_null(syn);
    float o0[3];
    dynem__synth_origin(syn, o0);
    dynem__synth_destroy(syn);
    dynem_context_destroy(ctx);
    const float at[3] = {o0[0] + 0.3f, o0[1] - 0.1f, o0[2] + 0.2f};
    const midway whats[3] = {MIDWAY_SET_ORIGIN, MIDWAY_OBJECT_TEMPORARY, MIDWAY_OBJECT_PERMANENT};
    const char* names[3] = {"set_origin", "object, temporary", "object, permanent"};
    uint32_t seed = 77;
    for (int t = 0; t < 2; ++t) {
        double q[9], R[9], A[9];
        float upf[3];
        turned_world(&seed, q, upf, R, A);
        for (int w = 0; w < 3; ++w) {
            run_result ref, got, aligned;
            run_synth_midway(NULL, 0, whats[w], at, &ref);
            run_synth_midway(q, 1, whats[w], at, &got);
            run_synth_midway(A, 0, whats[w], at, &aligned);
            float qp[3], qo[3];
            turn_point(q, at, qp), turn_point(q, o0, qo);
            const float* em_want = whats[w] == MIDWAY_OBJECT_TEMPORARY ? qo : qp;
            double origin_err = 0;
            for (int k = 0; k < 3; ++k)
                origin_err = fmax(origin_err, fmax(fabs(got.l.lighting_origin[k] - qp[k]), fabs(got.l.em_origin[k] - em_want[k])));
            double e_aligned = energy_error(&got, &aligned), e_ref = energy_error(&got, &ref), c_aligned = 0;
            for (int i = 0; i < BANDS * BANDS; ++i)
                for (int c = 0; c < 3; ++c)
                    c_aligned = fmax(c_aligned, fabs(got.l.sh[i][c] - aligned.l.sh[i][c]) / fabs(aligned.l.sh[0][c]));
            double dg[3], da[3], dr[3], dw[3], d0[3];
            dominant_dir(&got, dg), dominant_dir(&aligned, da), dominant_dir(&ref, dr);
            mul_t(R, dg, dw), mul_t(q, dw, d0);
            double light_aligned = angle_deg(dg, da), light_ref = angle_deg(d0, dr);
            printf("turned world %d, %s: against the gravity-aligned run: band energies %.2e, coeffs %.2e of c00, light "
                   "%.4f deg; against the unturned run: band energies %.2e, light %.3f deg; origins %.1e m\n",
                   t, names[w], e_aligned, c_aligned, light_aligned, e_ref, light_ref, origin_err);
            assert_true(origin_err <= 1e-5);
            assert_true(e_aligned <= 1e-3);
            assert_true(c_aligned <= 1e-3);
            assert_true(light_aligned <= 0.01);
            /* a translated EM resampled on the turned grid: measured up to 0.18 (permanent) */
            assert_true(e_ref <= (whats[w] == MIDWAY_SET_ORIGIN ? 0.15 : 0.25));
            assert_true(light_ref <= LIGHT_DIR_BOUND_DEG);
        }
    }
}

/* ---------------------------------------------------------------- estimate: synthetic */

static const char* method_name(dynem_up_method m)
{
    return m == DYNEM_UP_METHOD_CAMERA ? "camera" : m == DYNEM_UP_METHOD_FLOOR ? "floor" : "combined";
}

/* The three methods' errors (degrees) against truth; the default's error returned. */
static double report(const char* what, const dynem_up_estimate* e, const double truth[3])
{
    double zero[3] = {0, 0, 0};
    (void)zero;
    double ec = angle_deg_f(e->camera_up, truth), ef = angle_deg_f(e->floor_up, truth),
           eb = e->combined_up[0] || e->combined_up[1] || e->combined_up[2] ? angle_deg_f(e->combined_up, truth) : NAN;
    double ed = angle_deg_f(e->up, truth);
    printf("%s: camera %.2f deg (spread %.1f), floor %.2f, combined %.2f; default (%s, support %.3f) %.2f deg, %u normals; "
           "up (%.4f, %.4f, %.4f)\n",
           what, ec, e->camera_spread_deg, ef, eb, method_name(e->method), e->support, ed, e->normals, e->up[0], e->up[1],
           e->up[2]);
    return ed;
}

static void test_estimate_synth_turned(void** state)
{
    (void)state;
    dynem__synth_desc sd = {.seed = 5, .frames = 240};
    dynem__synth* syn = dynem__synth_create(&sd);
    assert_non_null(syn);
    dynem__synth_frame f[UP_FRAMES];
    dynem_depth_frame d[UP_FRAMES];
    for (int i = 0; i < UP_FRAMES; ++i) {
        assert_true(dynem__synth_frame_alloc(syn, &f[i]));
        dynem__synth_render(syn, i, &f[i]);
    }
    uint32_t seed = 99;
    for (int t = 0; t < 5; ++t) {
        double q[9], y[3] = {0, 1, 0}, truth[3];
        if (t) random_rotation(&seed, q);
        else axis_angle(y, 0, q);
        mul(q, y, truth);
        for (int i = 0; i < UP_FRAMES; ++i) {
            dynem__synth_depth_desc(&f[i], &d[i]);
            dynem__synth_sizes(syn, NULL, &d[i].camera.width, &d[i].camera.height, NULL, NULL);
            turn_pose(q, d[i].camera.pose);
        }
        dynem_up_estimate e = {.struct_size = sizeof e};
        assert_int_equal(dynem_estimate_up_points(NULL, d, UP_FRAMES, NULL, &e), DYNEM_OK);
        char what[64];
        snprintf(what, sizeof what, "synthetic, world turned (%d)", t);
        assert_true(report(what, &e, truth) <= SYNTH_UP_BOUND_DEG);
        /* the plane estimate is rotation-equivariant: the same support whatever the turn */
        assert_true(e.support > 0.05f);
    }
    for (int i = 0; i < UP_FRAMES; ++i) dynem__synth_frame_free(&f[i]);
    dynem__synth_destroy(syn);
}

static void test_estimate_bad_input(void** state)
{
    (void)state;
    uint16_t depth[16 * 16] = {0};
    dynem_depth_image im = {.struct_size = sizeof im, .format = DYNEM_DEPTH_UINT16, .depth = depth,
                            .camera = {.width = 16, .height = 16, .intrinsics = {.fx = 10, .fy = 10, .cx = 8, .cy = 8},
                                       .pose = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}}};
    dynem_up_estimate e = {.struct_size = sizeof e}, before;
    assert_int_equal(dynem_estimate_up(NULL, &im, 1, NULL, &e), DYNEM_OK); /* no normals: camera up */
    assert_int_equal(e.method, DYNEM_UP_METHOD_CAMERA);
    assert_true(fabsf(e.up[1] + 1) < 1e-6f); /* −(image y) = −Y with an identity pose */
    before = e;
    assert_int_equal(dynem_estimate_up(NULL, NULL, 1, NULL, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_estimate_up(NULL, &im, 0, NULL, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_int_equal(dynem_estimate_up(NULL, &im, 1, NULL, NULL), DYNEM_ERROR_INVALID_ARGUMENT);
    dynem_depth_image bad = im;
    bad.camera.pose[0] = 2;
    assert_int_equal(dynem_estimate_up(NULL, &bad, 1, NULL, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    bad = im, bad.camera.intrinsics.fx = NAN;
    assert_int_equal(dynem_estimate_up(NULL, &bad, 1, NULL, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    bad = im, bad.format = 99;
    assert_int_equal(dynem_estimate_up(NULL, &bad, 1, NULL, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    bad = im, bad.depth_stride = 8;
    assert_int_equal(dynem_estimate_up(NULL, &bad, 1, NULL, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    dynem_up_desc ud = {.struct_size = sizeof ud, .cone_deg = 91};
    assert_int_equal(dynem_estimate_up(NULL, &im, 1, &ud, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    float pts[4] = {0, 0, NAN, 1};
    dynem_depth_frame pf = {.struct_size = sizeof pf, .points = pts, .point_count = 1, .camera = im.camera};
    assert_int_equal(dynem_estimate_up_points(NULL, &pf, 1, NULL, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_memory_equal(&e, &before, sizeof e); /* untouched by every refusal */
}

/* Cameras whose y axes cancel (one upright, one turned 180° about its optical axis) give
 * no camera up: with a plane in view the estimate falls back to FLOOR (a unit vector, the
 * method saying so) for every method; without one it fails, out untouched. */
static void test_estimate_cancelling_cameras(void** state)
{
    (void)state;
    enum { W = 16 };
    static uint16_t wall[W * W], none[W * W];
    for (int i = 0; i < W * W; ++i) wall[i] = 1000; /* a plane 1 m ahead, facing the camera */
    dynem_depth_image im[2];
    for (int i = 0; i < 2; ++i) {
        float sg = i ? -1.0f : 1.0f; /* 180° about z: x → −x, y → −y */
        im[i] = (dynem_depth_image){.struct_size = sizeof im[i], .format = DYNEM_DEPTH_UINT16, .depth = wall,
                                    .camera = {.width = W, .height = W,
                                               .intrinsics = {.fx = 10, .fy = 10, .cx = W / 2.0f, .cy = W / 2.0f},
                                               .pose = {sg, 0, 0, 0, 0, sg, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}}};
    }
    const dynem_up_method methods[] = {DYNEM_UP_METHOD_DEFAULT, DYNEM_UP_METHOD_CAMERA, DYNEM_UP_METHOD_FLOOR,
                                       DYNEM_UP_METHOD_COMBINED};
    for (int m = 0; m < 4; ++m) {
        dynem_up_desc ud = {.struct_size = sizeof ud, .method = methods[m]};
        dynem_up_estimate e = {.struct_size = sizeof e};
        assert_int_equal(dynem_estimate_up(NULL, im, 2, &ud, &e), DYNEM_OK);
        assert_int_equal(e.method, DYNEM_UP_METHOD_FLOOR);
        double len = sqrt((double)e.up[0] * e.up[0] + (double)e.up[1] * e.up[1] + (double)e.up[2] * e.up[2]);
        assert_true(fabs(len - 1) < 1e-6);
        assert_true(fabsf(e.up[2] + 1) < 1e-4f); /* the plane's normal: −Z, towards the cameras */
        assert_true(e.camera_up[0] == 0 && e.camera_up[1] == 0 && e.camera_up[2] == 0);
    }
    im[0].depth = im[1].depth = none;
    dynem_up_estimate e = {.struct_size = sizeof e}, before;
    memset(&e.up, 0x55, sizeof e.up);
    before = e;
    assert_int_equal(dynem_estimate_up(NULL, im, 2, NULL, &e), DYNEM_ERROR_INVALID_ARGUMENT);
    assert_non_null(strstr(dynem_last_error(), "cancel"));
    assert_memory_equal(&e, &before, sizeof e);
}

/* ---------------------------------------------------------------- estimate: 7-Scenes */

static char scenes[4096];
static float K[4];
static dynem__scenes_frame sf[SCENES_N];
static int scenes_loaded;

static int load_scenes(void)
{
    if (scenes_loaded) return scenes_loaded > 0 ? 0 : -1;
    scenes_loaded = -1;
    if (dynem__scenes_dir(DYNEM_DATA_DIR, scenes, sizeof scenes) || dynem__scenes_intrinsics(scenes, K)) return -1;
    for (int i = 0; i < SCENES_N; ++i)
        if (dynem__scenes_load(scenes, SCENES_FIRST + i, &sf[i])) return -1;
    scenes_loaded = 1;
    return 0;
}

static void scenes_images(const double* q, int n, dynem_depth_image* im)
{
    for (int i = 0; i < n; ++i) {
        im[i] = (dynem_depth_image){.struct_size = sizeof im[i], .format = DYNEM_DEPTH_UINT16, .depth = sf[i].depth};
        im[i].camera = (dynem_camera){.width = sf[i].width, .height = sf[i].height,
                                      .intrinsics = {.fx = K[0], .fy = K[1], .cx = K[2], .cy = K[3]}};
        memcpy(im[i].camera.pose, sf[i].pose, sizeof sf[i].pose);
        if (q) turn_pose(q, im[i].camera.pose);
    }
}

/* The symmetric 3×3 a's eigenvector of the smallest eigenvalue (cyclic Jacobi). */
static void smallest_eigenvector(double a[9], double v[3])
{
    double e[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    for (int sweep = 0; sweep < 50; ++sweep)
        for (int p = 0; p < 2; ++p)
            for (int r = p + 1; r < 3; ++r) {
                double apr = a[3 * p + r];
                if (fabs(apr) < 1e-30) continue;
                double th = (a[3 * r + r] - a[3 * p + p]) / (2 * apr);
                double t = (th >= 0 ? 1 : -1) / (fabs(th) + sqrt(th * th + 1)), c = 1 / sqrt(t * t + 1), s = t * c;
                for (int k = 0; k < 3; ++k) { /* a ← Jᵀ a J, e ← e J */
                    double akp = a[3 * k + p], akr = a[3 * k + r];
                    a[3 * k + p] = c * akp - s * akr, a[3 * k + r] = s * akp + c * akr;
                }
                for (int k = 0; k < 3; ++k) {
                    double apk = a[3 * p + k], ark = a[3 * r + k];
                    a[3 * p + k] = c * apk - s * ark, a[3 * r + k] = s * apk + c * ark;
                }
                for (int k = 0; k < 3; ++k) {
                    double ekp = e[3 * k + p], ekr = e[3 * k + r];
                    e[3 * k + p] = c * ekp - s * ekr, e[3 * k + r] = s * ekp + c * ekr;
                }
            }
    int m = a[0] <= a[4] && a[0] <= a[8] ? 0 : a[4] <= a[8] ? 1 : 2;
    for (int k = 0; k < 3; ++k) v[k] = e[3 * k + m];
}

/* World points of frame i's pixels in [x0, x1) × [y0, y1), every step-th, appended to p. */
static size_t scenes_points(int i, int x0, int y0, int x1, int y1, int step, double (*p)[3], size_t n)
{
    const float* P = sf[i].pose;
    for (int y = y0; y < y1; y += step)
        for (int x = x0; x < x1; x += step) {
            double z = sf[i].depth[(size_t)y * sf[i].width + x] / 1000.0;
            if (!(z > 0)) continue;
            double c[3] = {(x - K[2]) / K[0] * z, (y - K[3]) / K[1] * z, z};
            for (int k = 0; k < 3; ++k) p[n][k] = P[k] * c[0] + P[4 + k] * c[1] + P[8 + k] * c[2] + P[12 + k];
            n++;
        }
    return n;
}

/* The least-squares plane (unit normal with n_y < 0, offset) of the points within `band`
 * of the plane (n, d) (all points when band is 0); the inliers' count. */
static size_t fit_plane(const double (*p)[3], size_t n, double band, double nrm[3], double* d)
{
    double m[3] = {0, 0, 0}, C[9] = {0};
    size_t in = 0;
    for (size_t i = 0; i < n; ++i)
        if (!band || fabs(dot3(nrm, p[i]) - *d) < band) {
            for (int k = 0; k < 3; ++k) m[k] += p[i][k];
            in++;
        }
    for (int k = 0; k < 3; ++k) m[k] /= in;
    for (size_t i = 0; i < n; ++i)
        if (!band || fabs(dot3(nrm, p[i]) - *d) < band)
            for (int r = 0; r < 3; ++r)
                for (int c = 0; c < 3; ++c) C[3 * r + c] += (p[i][r] - m[r]) * (p[i][c] - m[c]);
    smallest_eigenvector(C, nrm);
    if (nrm[1] > 0) for (int k = 0; k < 3; ++k) nrm[k] = -nrm[k];
    *d = dot3(nrm, m);
    return in;
}

/* A horizontal surface of the kitchen fitted over all 50 frames: seeded by a hand-picked
 * patch of one frame (checked by eye in the colour image), then 5 rounds of least squares
 * on every frame's points (every 4th pixel) within 3 cm of the plane. */
static void scenes_surface(const char* what, int frame, int x0, int y0, int x1, int y1, int first, int last, double band,
                           double nrm[3])
{
    size_t cap = (size_t)SCENES_N * 160 * 120;
    double(*p)[3] = malloc(cap * sizeof *p), d;
    assert_non_null(p);
    size_t n = scenes_points(frame, x0, y0, x1, y1, 1, p, 0);
    fit_plane((const double(*)[3])p, n, 0, nrm, &d);
    n = 0;
    for (int i = first; i <= last; ++i) n = scenes_points(i, 0, 0, sf[i].width, sf[i].height, 4, p, n);
    size_t in = 0;
    for (int r = 0; r < 5; ++r) in = fit_plane((const double(*)[3])p, n, band, nrm, &d);
    printf("7-Scenes %s: (%.4f, %.4f, %.4f), d = %.3f m, %zu of %zu points\n", what, nrm[0], nrm[1], nrm[2], d, in, n);
    free(p);
}

/* The reference up of the 50 frames: the floor's normal (frame 150, the tiles at pixels
 * [330, 410) × [430, 480)), checked against the wooden table's (frame 199, [560, 640) ×
 * [450, 480)), which must agree within 8° (both horizontal; measured 5.9°). Up = −normal's sign
 * convention here: n_y < 0, the world's +Y pointing roughly down. */
static void scenes_reference(double up[3])
{
    double table[3];
    scenes_surface("floor", 0, 330, 430, 410, 480, 0, SCENES_N - 1, 0.03, up);
    scenes_surface("table", 49, 560, 450, 640, 480, 40, SCENES_N - 1, 0.015, table);
    printf("floor and table normals %.2f deg apart\n", angle_deg(up, table));
    assert_true(angle_deg(up, table) < 8); /* docs/SCENE.md: the table lies near the image corner */
}

static void test_estimate_7scenes(void** state)
{
    (void)state;
    if (load_scenes()) {
        printf("7-Scenes frames absent (DYNEM_DATA_DIR or %s/rgbd/7scenes): skipped\n", DYNEM_DATA_DIR);
        skip();
    }
    double ref[3];
    scenes_reference(ref);
    printf("7-Scenes reference up (%.4f, %.4f, %.4f)\n", ref[0], ref[1], ref[2]);
    /* the world's +Y points roughly down: the reference must say so */
    assert_true(ref[1] < -0.8);
    /* TUM layout: the same frames in a world with Z up, x kept: (x, y, z) → (x, z, −y) */
    double tum[9] = {1, 0, 0, 0, 0, 1, 0, -1, 0}, tum_ref[3];
    mul(tum, ref, tum_ref);
    dynem_depth_image im[SCENES_N];
    const int counts[] = {1, UP_FRAMES, SCENES_N};
    for (int layout = 0; layout < 2; ++layout)
        for (int c = 0; c < 3; ++c) {
            scenes_images(layout ? tum : NULL, counts[c], im);
            dynem_up_estimate e = {.struct_size = sizeof e};
            assert_int_equal(dynem_estimate_up(NULL, im, counts[c], NULL, &e), DYNEM_OK);
            char what[64];
            snprintf(what, sizeof what, "7-Scenes%s, %d frames", layout ? " (TUM layout)" : "", counts[c]);
            double err = report(what, &e, layout ? tum_ref : ref);
            assert_true(err <= SCENES_UP_BOUND_DEG);
        }
}

static int teardown(void** state)
{
    (void)state;
    for (int i = 0; i < SCENES_N && scenes_loaded; ++i) dynem__scenes_free(&sf[i]);
    return 0;
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_rotation_definition),
        cmocka_unit_test(test_rotation_near_poles),
        cmocka_unit_test(test_session_refuses_bad_up),
        cmocka_unit_test(test_estimate_bad_input),
        cmocka_unit_test(test_estimate_cancelling_cameras),
        cmocka_unit_test(test_estimate_synth_turned),
        cmocka_unit_test(test_estimate_7scenes),
        cmocka_unit_test(test_synth_turned_matches),
        cmocka_unit_test(test_synth_turned_origin_and_object),
    };
    return cmocka_run_group_tests(tests, NULL, teardown);
}
