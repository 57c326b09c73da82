/* test_replay_session.c — `dynem replay` is an honest client of the session: its
 * lighting.json and frames.json equal, bit for bit, what a synchronous dynem_session
 * driven directly with the same synthetic frames (tests/support/synth.h, the frames
 * `dynem synth` writes) publishes: per frame the accepted flag, the MSE, the correction
 * (as the 4×4 affine lighting.json holds) and every SH coefficient; em.exr is the
 * session's EM (dynem_session_acquirer). The file formats (cJSON's round-trip printing,
 * float EXR channels) carry floats exactly, so the comparison is exact.
 * Two runs: the default gate (all accepted) and a gate far below the frames' MSE
 * (rejected frames keep the previous lighting). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "dynem/session.h"
#include "synth.h"

#include <cjson/cJSON.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

enum { FRAMES = 12, SEED = 3 };

static char* slurp(const char* path)
{
    FILE* f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char* text = malloc((size_t)n + 1);
    if (text && fread(text, 1, (size_t)n, f) != (size_t)n) free(text), text = NULL;
    if (text) text[n] = 0;
    fclose(f);
    return text;
}

static cJSON* read_json(const char* dir, const char* name)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    char* text = slurp(path);
    assert_non_null(text);
    cJSON* root = cJSON_Parse(text);
    free(text);
    assert_non_null(root);
    return root;
}

static void run(const char* command)
{
    int rc = system(command);
    if (rc != 0) fail_msg("'%s' exited with %d", command, rc);
}

/* Element i of the column-major 4×4 affine lighting.json holds for a correction: [M | b]
 * (3×4, column-major) over the row (0, 0, 0, 1); an all-zero correction is the identity. */
static float affine_element(const dynem_colour_correction* c, int i, int identity)
{
    int col = i / 4, row = i % 4;
    if (row == 3) return col == 3;
    return identity ? (float)(row == col) : c->matrix[3 * col + row];
}

static void assert_floats(const cJSON* array, const float* want, int n, const char* what, int frame)
{
    assert_int_equal(cJSON_GetArraySize(array), n);
    int i = 0;
    for (const cJSON* v = array->child; v; v = v->next, ++i)
        if ((float)v->valuedouble != want[i])
            fail_msg("frame %d: %s[%d] = %.9g in the CLI's output, %.9g from the session", frame, what, i,
                     v->valuedouble, (double)want[i]);
}

/* Replays the synthetic sequence with the CLI, then drives a session with the same frames
 * and compares frame by frame. Returns the number of rejected frames. */
static int compare_run(const char* tmp, int bands, double mse_threshold)
{
    char cmd[8192], out[4096], gate[64] = "";
    snprintf(out, sizeof out, "%s/out-b%d", tmp, bands);
    if (mse_threshold > 0) snprintf(gate, sizeof gate, " --mse-threshold %.9g", mse_threshold);
    snprintf(cmd, sizeof cmd, "'%s/dynem' replay '%s/seq' --out '%s' --bands %d%s >/dev/null", DYNEM_BIN_DIR, tmp, out,
             bands, gate);
    run(cmd);
    cJSON* lighting = read_json(out, "lighting.json");
    cJSON* frames = read_json(out, "frames.json");
    const cJSON* lf = cJSON_GetObjectItem(lighting, "frames");
    const cJSON* ff = cJSON_GetObjectItem(frames, "frames");
    assert_int_equal(cJSON_GetArraySize(lf), FRAMES);
    assert_int_equal(cJSON_GetArraySize(ff), FRAMES);

    dynem__synth* s = dynem__synth_create(&(dynem__synth_desc){.seed = SEED, .frames = FRAMES});
    dynem__synth_frame f;
    assert_non_null(s);
    assert_true(dynem__synth_frame_alloc(s, &f));
    dynem_context* ctx = NULL;
    assert_int_equal(dynem_context_create(NULL, &ctx), DYNEM_OK);
    dynem_session_desc d = {.struct_size = sizeof d, .bands = bands, .synchronous = 1,
                            .acquirer = {.struct_size = sizeof d.acquirer, .mse_threshold = (float)mse_threshold}};
    dynem__synth_origin(s, d.acquirer.origin);
    dynem_session* session = NULL;
    assert_int_equal(dynem_session_create(ctx, &d, &session), DYNEM_OK);
    int rejected = 0;
    const cJSON* lj = lf->child;
    const cJSON* fj = ff->child;
    for (int i = 0; i < FRAMES; ++i, lj = lj->next, fj = fj->next) {
        dynem_colour_frame c;
        dynem_depth_frame z;
        dynem__synth_render(s, i, &f);
        dynem__synth_colour_desc(s, &f, &c);
        dynem__synth_depth_desc(&f, &z);
        assert_int_equal(dynem_session_push_colour(session, &c), DYNEM_OK);
        assert_int_equal(dynem_session_push_depth(session, &z), DYNEM_OK);
        dynem_session_lighting l = {.struct_size = sizeof l};
        assert_int_equal(dynem_session_lighting_get(session, &l), DYNEM_OK); /* frame 0 is always accepted */
        const dynem_frame_stats* st = &l.stats;
        assert_int_equal(st->index, (uint32_t)i);
        assert_int_equal(cJSON_GetObjectItem(lj, "index")->valueint, i);
        assert_int_equal(cJSON_IsTrue(cJSON_GetObjectItem(lj, "accepted")), st->accepted != 0);
        assert_int_equal(cJSON_IsTrue(cJSON_GetObjectItem(fj, "accepted")), st->accepted != 0);
        assert_int_equal(cJSON_GetObjectItem(fj, "pairs")->valueint, (int)st->pairs);
        assert_int_equal(cJSON_GetObjectItem(fj, "em_pixels_changed")->valueint, (int)st->em_pixels_changed);
        assert_true((float)cJSON_GetObjectItem(lj, "mse")->valuedouble == st->mse);
        float m[16];
        int identity = 1;
        for (int e = 0; e < 12; ++e) identity &= st->correction.matrix[e] == 0;
        for (int e = 0; e < 16; ++e) m[e] = affine_element(&st->correction, e, identity);
        assert_floats(cJSON_GetObjectItem(lj, "correction"), m, 16, "correction", i);
        const cJSON* coeffs = cJSON_GetObjectItem(lj, "coeffs");
        assert_int_equal(cJSON_GetArraySize(coeffs), bands * bands);
        int k = 0;
        for (const cJSON* rgb = coeffs->child; rgb; rgb = rgb->next, ++k) assert_floats(rgb, l.sh[k], 3, "coeffs", i);
        rejected += !st->accepted;
    }
    /* em.exr is the session's EM (dynem_session_acquirer), texel for texel */
    assert_null(dynem_session_acquirer(NULL));
    dynem_em_view em;
    assert_int_equal(dynem_acquirer_em(dynem_session_acquirer(session), &em), DYNEM_OK);
    char path[4096 + 16];
    snprintf(path, sizeof path, "%s/em.exr", out);
    int w = 0, h = 0;
    float *colour = NULL, *depth = NULL;
    uint8_t* known = NULL;
    assert_int_equal(dynem_em_read_exr(ctx, path, &w, &h, &colour, &depth, &known, NULL), DYNEM_OK);
    assert_int_equal(w, em.width);
    assert_int_equal(h, em.height);
    size_t texels = (size_t)w * h;
    assert_memory_equal(known, em.known, texels);
    for (size_t t = 0; t < texels; ++t)
        if (em.known[t]) {
            assert_memory_equal(colour + 3 * t, em.colour + 3 * t, 3 * sizeof(float));
            assert_true(depth[t] == em.depth[t]);
        }
    dynem_em_free(colour), dynem_em_free(depth), dynem_em_free(known);
    dynem_session_destroy(session);
    dynem_context_destroy(ctx);
    dynem__synth_frame_free(&f);
    dynem__synth_destroy(s);
    cJSON_Delete(lighting);
    cJSON_Delete(frames);
    return rejected;
}

static void test_replay_equals_session(void** state)
{
    (void)state;
    char tmp[] = "/tmp/dynem-replay-session-XXXXXX", cmd[8192];
    assert_non_null(mkdtemp(tmp));
    snprintf(cmd, sizeof cmd, "'%s/dynem' synth '%s/seq' --frames %d --seed %d >/dev/null", DYNEM_BIN_DIR, tmp, FRAMES,
             SEED);
    run(cmd);
    assert_int_equal(compare_run(tmp, 4, 0), 0);
    /* frames with paired samples are rejected by this gate: they must keep the lighting */
    assert_true(compare_run(tmp, 2, 1e-7) >= 3);
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmp);
    run(cmd);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_replay_equals_session)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
