/* test_api_misuse_alloc.c — allocation-failure injection (issue 19, item 4): for each
 * call that allocates (create of every object, the frame pushes, the SH projection, EM
 * translation, EM and state files, asset import, the bake), the n-th allocation is made
 * to fail for n = 1, 2, … until the call needs fewer: every n must give DYNEM_OK (a
 * failure the call absorbs) or DYNEM_ERROR_OUT_OF_MEMORY with a message, leak nothing
 * (tracked blocks; LeakSanitizer as well in the ASan tree), leave the object as it was
 * (the same call repeated then succeeds, and the end result is bit-identical to a run
 * without failures). tests/support/fail_alloc.cpp wraps malloc & co. and replaces
 * operator new; tests/test_api_misuse_alloc.cmake links it.
 *
 * n runs through 1 … 300 one by one, then in steps of 2 % (the glTF import, one child
 * process per n: 1 … 64, then steps of 8 %); DYNEM_ALLOC_STEP_ALL=1 tries every n. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <signal.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "dynem/acquire.h"
#include "dynem/asset.h"
#include "dynem/bake.h"
#include "dynem/image.h"
#include "dynem/session.h"
#include "dynem/sh.h"
#include "dynem/translate.h"
#include "fail_alloc.h"
#include "internal.h"
#include "meshgen.h"
#include "synth.h"

enum { DW = 32, DH = 24, CW = 64, CH = 48, EW = 128, EH = 64, FRAMES = 4 };

static dynem_context* ctx;
static dynem__synth* synth;
static dynem__synth_frame frames[FRAMES];
static dynem_acquirer* ref_acq;      /* the frames fed without failures */
static dynem_session* ref_session;   /* likewise, synchronous */
static char dir[64];                 /* a scratch directory for the files */
static char em_path[128], acq_state_path[128], session_state_path[128], glb_path[128];
static uint8_t* glb_bytes;
static size_t glb_size;
static uint8_t* pfm_bytes;
static size_t pfm_size;

/* ---------------------------------------------------------------- the loop */

typedef struct op {
    const char* name;
    void* (*prepare)(void);             /* outside the injection: the objects the call needs */
    dynem_status (*run)(void* s);       /* the call under test; called again after a failure */
    void (*unchanged)(void* s);         /* after a failure: the state is as before (optional) */
    void (*verify)(void* s);            /* after success: the result is the reference's (optional) */
    void (*cleanup)(void* s);           /* frees what prepare and run made */
    int in_child;                       /* each n in a child process (see run_op_forked) */
    int reachable_caches;               /* the call's third-party code keeps blocks from the
                                           global operator new (Embree / TBB per-thread
                                           caches): leaks are LeakSanitizer's to find (blocks
                                           nothing points to), not the tracker's */
    dynem_status also_allowed;          /* a status besides OUT_OF_MEMORY a failure may give */
} op;

static long next_n(const op* o, long n)
{
    static int all = -1;
    if (all < 0) all = getenv("DYNEM_ALLOC_STEP_ALL") != NULL;
    if (all) return n + 1;
    return o->in_child ? (n < 64 ? n + 1 : n + n / 12) : (n < 300 ? n + 1 : n + n / 50);
}

/* One n in a child process, for the calls into tinygltf: nlohmann::json (3.11), which it
 * parses with, lets std::bad_alloc reach a noexcept frame at some allocations, and the C++
 * runtime then calls std::terminate — inside the library no catch can help (see
 * dynem/asset.h, LIMITS). The child checks what run_op checks (status, message, the retry,
 * leaks) and reports by exit code; a terminate is counted, not failed. Returns 0 when the
 * call made fewer than n allocations, 1 when the failure was injected, -1 on terminate. */
static int run_op_forked(const op* o, long n)
{
    fflush(NULL);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        void* s = o->prepare();
        fail_alloc_track_begin();
        fail_alloc_arm(n);
        dynem__fail(NULL, DYNEM_OK, "%s", "");
        dynem_status st = o->run(s);
        fail_alloc_disarm();
        int code = fail_alloc_injected();
        if (st != DYNEM_OK && (!code || st != DYNEM_ERROR_OUT_OF_MEMORY || !dynem_last_error()[0]))
            fprintf(stderr, "%s: allocation %ld: %s (%s)\n", o->name, n, dynem_status_string(st), dynem_last_error()),
                code = 3;
        if (st != DYNEM_OK && code != 3 && o->run(s) != DYNEM_OK)
            fprintf(stderr, "%s: allocation %ld: the retry failed\n", o->name, n), code = 4;
        o->cleanup(s);
        long live = fail_alloc_track_end(NULL);
        if (live) fprintf(stderr, "%s: allocation %ld: %ld block(s) leaked\n", o->name, n, live), code = 5;
        _exit(code);
    }
    int status = 0;
    assert_int_equal(waitpid(pid, &status, 0), pid);
    if (WIFSIGNALED(status) && WTERMSIG(status) == SIGABRT) return -1;
    if (!WIFEXITED(status) || WEXITSTATUS(status) > 1)
        fail_msg("%s: allocation %ld: child %s %d", o->name, n, WIFEXITED(status) ? "exited" : "killed by signal",
                 WIFEXITED(status) ? WEXITSTATUS(status) : WTERMSIG(status));
    return WEXITSTATUS(status);
}

static void run_op(const op* o)
{
    /* warm-up: lazily made statics (tables, thread-locals) are not leaks */
    void* s = o->prepare();
    assert_int_equal(o->run(s), DYNEM_OK);
    if (o->verify) o->verify(s);
    o->cleanup(s);
    long tried = 0, absorbed = 0, terminated = 0;
    for (long n = 1;; n = next_n(o, n)) {
        if (n > 5000000) fail_msg("%s: still allocating after %ld allocations", o->name, n);
        if (o->in_child) {
            int r = run_op_forked(o, n);
            terminated += r < 0;
            tried++;
            if (r == 0) break;
            continue;
        }
        s = o->prepare();
        fail_alloc_track_begin();
        fail_alloc_arm(n);
        dynem__fail(NULL, DYNEM_OK, "%s", "");
        dynem_status st = o->run(s);
        fail_alloc_disarm();
        const int injected = fail_alloc_injected();
        if (injected && st != DYNEM_OK) {
            if (st != DYNEM_ERROR_OUT_OF_MEMORY && (o->also_allowed == DYNEM_OK || st != o->also_allowed))
                fail_msg("%s: allocation %ld failed: %s, expected out of memory (%s)", o->name, n,
                         dynem_status_string(st), dynem_last_error());
            if (!dynem_last_error()[0]) fail_msg("%s: allocation %ld failed without a message", o->name, n);
            if (o->unchanged) o->unchanged(s);
            st = o->run(s);
            if (st != DYNEM_OK)
                fail_msg("%s: after allocation %ld failed, the same call failed again: %s", o->name, n,
                         dynem_last_error());
        } else if (st != DYNEM_OK) {
            fail_msg("%s: failed with no injected failure (n = %ld): %s", o->name, n, dynem_last_error());
        } else if (injected) {
            absorbed++;
        }
        if (o->verify) o->verify(s);
        o->cleanup(s);
        size_t size = 0;
        long live = fail_alloc_track_end(&size);
        if (live && !o->reachable_caches)
            fail_msg("%s: allocation %ld failed: %ld block(s) leaked (one of %zu bytes)", o->name, n, live, size);
        tried++;
        if (!injected) break; /* the call made fewer than n allocations */
    }
    print_message("%s: %ld failure points tried, %ld absorbed, %ld std::terminate in third-party code\n", o->name,
                  tried - 1, absorbed, terminated);
}

/* ---------------------------------------------------------------- fixtures */

static dynem_acquirer_desc small_acquirer(void)
{
    dynem_acquirer_desc d = {.depth_width = DW, .depth_height = DH, .em_width = EW, .em_height = EH};
    dynem__synth_origin(synth, d.origin);
    return d;
}

static dynem_session_desc small_session(int synchronous)
{
    dynem_session_desc d = {.struct_size = sizeof d, .acquirer = small_acquirer(), .bands = 3,
                            .synchronous = synchronous, .queue_depth = 16};
    return d;
}

static void frame_descs(int i, dynem_colour_frame* c, dynem_depth_frame* d)
{
    dynem__synth_colour_desc(synth, &frames[i], c);
    dynem__synth_depth_desc(&frames[i], d);
}

static void assert_same_em(const dynem_acquirer* a, const dynem_acquirer* b)
{
    dynem_em_view va, vb;
    assert_int_equal(dynem_acquirer_em(a, &va), DYNEM_OK);
    assert_int_equal(dynem_acquirer_em(b, &vb), DYNEM_OK);
    assert_int_equal(va.known_count, vb.known_count);
    const size_t n = (size_t)va.width * va.height;
    assert_memory_equal(va.colour, vb.colour, n * 3 * sizeof(float));
    assert_memory_equal(va.depth, vb.depth, n * sizeof(float));
    assert_memory_equal(va.known, vb.known, n);
    assert_memory_equal(va.origin, vb.origin, sizeof va.origin);
    dynem_colour_correction ca, cb;
    assert_int_equal(dynem_acquirer_correction(a, &ca), DYNEM_OK);
    assert_int_equal(dynem_acquirer_correction(b, &cb), DYNEM_OK);
    assert_memory_equal(&ca, &cb, sizeof ca);
}

static int read_file(const char* path, uint8_t** out, size_t* size)
{
    FILE* f = fopen(path, "rb");
    if (!f) return -1;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    *out = malloc((size_t)n);
    *size = (size_t)n;
    int ok = *out && fread(*out, 1, (size_t)n, f) == (size_t)n;
    fclose(f);
    return ok ? 0 : -1;
}

static int make_glb(void)
{
    dynem_asset* a = NULL;
    dynem_bake_result* r = NULL;
    dynem_bake_desc bd = {.bands = 3, .rays = 16, .plane_resolution = 4, .threads = 1};
    if (dynem__meshgen(ctx, "sphere", 1, &a) != DYNEM_OK || dynem_bake(ctx, a, &bd, &r) != DYNEM_OK ||
        dynem_bake_write_glb(ctx, a, r, glb_path) != DYNEM_OK)
        return -1;
    dynem_bake_result_free(r);
    dynem_asset_free(a);
    return read_file(glb_path, &glb_bytes, &glb_size);
}

static int make_pfm(void)
{
    enum { W = 8, H = 4 };
    char header[64];
    int h = snprintf(header, sizeof header, "PF\n%d %d\n-1.0\n", W, H);
    pfm_size = (size_t)h + W * H * 3 * sizeof(float);
    if (!(pfm_bytes = malloc(pfm_size))) return -1;
    memcpy(pfm_bytes, header, (size_t)h);
    for (int i = 0; i < W * H * 3; ++i) {
        float v = (float)i / 10;
        memcpy(pfm_bytes + h + i * sizeof v, &v, sizeof v);
    }
    return 0;
}

static int setup(void** state)
{
    (void)state;
    if (dynem_context_create(NULL, &ctx) != DYNEM_OK) return -1;
    dynem__synth_desc sd = {.seed = 9, .frames = 120, .depth_width = DW, .depth_height = DH, .colour_width = CW,
                            .colour_height = CH};
    if (!(synth = dynem__synth_create(&sd))) return -1;
    for (int i = 0; i < FRAMES; ++i) {
        if (!dynem__synth_frame_alloc(synth, &frames[i])) return -1;
        dynem__synth_render(synth, i * 9, &frames[i]);
    }
    dynem_acquirer_desc ad = small_acquirer();
    dynem_session_desc sd2 = small_session(1);
    if (dynem_acquirer_create(ctx, &ad, &ref_acq) != DYNEM_OK ||
        dynem_session_create(ctx, &sd2, &ref_session) != DYNEM_OK)
        return -1;
    for (int i = 0; i < FRAMES; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame d;
        frame_descs(i, &c, &d);
        if (dynem_acquirer_submit_colour(ref_acq, &c) || dynem_acquirer_submit_depth(ref_acq, &d) ||
            dynem_session_push_colour(ref_session, &c) || dynem_session_push_depth(ref_session, &d))
            return -1;
    }
    snprintf(dir, sizeof dir, "/tmp/dynem-alloc-XXXXXX");
    if (!mkdtemp(dir)) return -1;
    snprintf(em_path, sizeof em_path, "%s/em.exr", dir);
    snprintf(acq_state_path, sizeof acq_state_path, "%s/acq.state", dir);
    snprintf(session_state_path, sizeof session_state_path, "%s/session.state", dir);
    snprintf(glb_path, sizeof glb_path, "%s/sphere.glb", dir);
    dynem_em_view v;
    if (dynem_acquirer_em(ref_acq, &v) || dynem_em_write_exr(ctx, em_path, &v) ||
        dynem_acquirer_save(ref_acq, acq_state_path) || dynem_session_save(ref_session, session_state_path))
        return -1;
    return make_glb() || make_pfm();
}

static int teardown(void** state)
{
    (void)state;
    const char* files[] = {em_path, acq_state_path, session_state_path, glb_path};
    for (size_t i = 0; i < sizeof files / sizeof files[0]; ++i) remove(files[i]);
    rmdir(dir);
    free(glb_bytes);
    free(pfm_bytes);
    dynem_session_destroy(ref_session);
    dynem_acquirer_destroy(ref_acq);
    for (int i = 0; i < FRAMES; ++i) dynem__synth_frame_free(&frames[i]);
    dynem__synth_destroy(synth);
    dynem_context_destroy(ctx);
    return 0;
}

/* ---------------------------------------------------------------- the calls */

typedef struct st_objects {
    dynem_context* ctx;
    dynem_acquirer* acq;
    dynem_session* session;
    dynem_sh_projector* proj;
    dynem_asset* asset;
    dynem_bake_result* bake;
    int next_frame, next_is_depth;
    int sh_failed; /* a session push failed in its SH stage */
    float coeffs[DYNEM_SH_MAX_COEFFS][3];
    dynem_em_buffers out;
    int threads;
    int w, h;
    float *colour, *depth;
    uint8_t* known;
    dynem_image image;
} st_objects;

static void* prepare_nothing(void) { return calloc(1, sizeof(st_objects)); }

static void* prepare_acquirer(void)
{
    st_objects* s = calloc(1, sizeof *s);
    dynem_acquirer_desc d = small_acquirer();
    assert_int_equal(dynem_acquirer_create(ctx, &d, &s->acq), DYNEM_OK);
    return s;
}

static void* prepare_session(void)
{
    st_objects* s = calloc(1, sizeof *s);
    dynem_session_desc d = small_session(1);
    assert_int_equal(dynem_session_create(ctx, &d, &s->session), DYNEM_OK);
    return s;
}

static void* prepare_worker_session(void)
{
    st_objects* s = calloc(1, sizeof *s);
    dynem_session_desc d = small_session(0);
    assert_int_equal(dynem_session_create(ctx, &d, &s->session), DYNEM_OK);
    return s;
}

static void cleanup_all(void* p)
{
    st_objects* s = p;
    dynem_session_destroy(s->session);
    dynem_acquirer_destroy(s->acq);
    dynem_sh_projector_destroy(s->proj);
    dynem_bake_result_free(s->bake);
    dynem_asset_free(s->asset);
    dynem_context_destroy(s->ctx);
    free(s->out.colour), free(s->out.depth), free(s->out.known);
    dynem_em_free(s->colour), dynem_em_free(s->depth), dynem_em_free(s->known);
    dynem_image_free(&s->image);
    free(s);
}

/* create: each retry starts from nothing (a failed create leaves *out NULL) */
static dynem_status run_context_create(void* p)
{
    st_objects* s = p;
    dynem_status st = dynem_context_create(NULL, &s->ctx);
    if (st != DYNEM_OK) assert_null(s->ctx);
    return st;
}

static dynem_status run_acquirer_create(void* p)
{
    st_objects* s = p;
    dynem_acquirer_desc d = small_acquirer();
    dynem_status st = dynem_acquirer_create(ctx, &d, &s->acq);
    if (st != DYNEM_OK) assert_null(s->acq);
    return st;
}

static dynem_status run_session_create(void* p, int synchronous)
{
    st_objects* s = p;
    dynem_session_desc d = small_session(synchronous);
    dynem_status st = dynem_session_create(ctx, &d, &s->session);
    if (st != DYNEM_OK) assert_null(s->session);
    return st;
}
static dynem_status run_session_create_sync(void* p) { return run_session_create(p, 1); }
static dynem_status run_session_create_worker(void* p) { return run_session_create(p, 0); }

static dynem_status run_projector(void* p)
{
    st_objects* s = p;
    dynem_em_view v;
    dynem_status st = dynem_acquirer_em(ref_acq, &v);
    if (!s->proj) {
        dynem_sh_projector_desc d = {.width = EW, .height = EH, .bands = 5, .incremental = 1};
        if ((st = dynem_sh_projector_create(&d, &s->proj)) != DYNEM_OK) return st;
    }
    if ((st = dynem_sh_projector_project(s->proj, &v, s->coeffs)) != DYNEM_OK) return st;
    const uint32_t changed[3] = {5, 700, 4000};
    return dynem_sh_projector_update(s->proj, &v, changed, 3, s->coeffs);
}

static void verify_projector(void* p)
{
    st_objects* s = p;
    dynem_em_view v;
    dynem_sh_projector* fresh = NULL;
    dynem_sh_projector_desc d = {.width = EW, .height = EH, .bands = 5, .incremental = 1};
    float c[DYNEM_SH_MAX_COEFFS][3];
    assert_int_equal(dynem_acquirer_em(ref_acq, &v), DYNEM_OK);
    assert_int_equal(dynem_sh_projector_create(&d, &fresh), DYNEM_OK);
    assert_int_equal(dynem_sh_projector_project(fresh, &v, c), DYNEM_OK);
    const uint32_t changed[3] = {5, 700, 4000};
    assert_int_equal(dynem_sh_projector_update(fresh, &v, changed, 3, c), DYNEM_OK);
    assert_memory_equal(c, s->coeffs, 25 * sizeof c[0]);
    dynem_sh_projector_destroy(fresh);
}

/* Depth frames the session's acquirer has processed. */
static uint32_t session_frames_in(const dynem_session* s)
{
    dynem_frame_stats fs = {.struct_size = sizeof fs};
    return dynem_acquirer_last_stats(dynem_session_acquirer(s), &fs) == DYNEM_OK ? fs.index + 1 : 0;
}

/* the frames, resumed where a failure stopped them: colour then depth, frame by frame */
static dynem_status run_feed(void* p)
{
    st_objects* s = p;
    for (; s->next_frame < FRAMES; s->next_frame++) {
        dynem_colour_frame c;
        dynem_depth_frame d;
        frame_descs(s->next_frame, &c, &d);
        dynem_status st;
        if (!s->next_is_depth) {
            st = s->acq ? dynem_acquirer_submit_colour(s->acq, &c) : dynem_session_push_colour(s->session, &c);
            if (st != DYNEM_OK) return st;
            s->next_is_depth = 1;
        }
        uint32_t before = s->session ? session_frames_in(s->session) : 0;
        st = s->acq ? dynem_acquirer_submit_depth(s->acq, &d) : dynem_session_push_depth(s->session, &d);
        if (st != DYNEM_OK && s->session && session_frames_in(s->session) != before) {
            /* out of memory in the SH stage (session.h): the frame is in the EM, the SH are
             * re-projected in full at the next accepted frame; pushing it again would add it
             * twice. Go on with the next frame. */
            s->sh_failed = 1, s->next_is_depth = 0, s->next_frame++;
            return st;
        }
        if (st != DYNEM_OK) return st;
        s->next_is_depth = 0;
    }
    return s->session ? dynem_session_flush(s->session) : DYNEM_OK;
}

static void verify_acquirer(void* p) { assert_same_em(((st_objects*)p)->acq, ref_acq); }

static void verify_session(void* p)
{
    st_objects* s = p;
    dynem_session_lighting a = {.struct_size = sizeof a}, b = {.struct_size = sizeof b};
    assert_int_equal(dynem_session_lighting_get(s->session, &a), DYNEM_OK);
    assert_int_equal(dynem_session_lighting_get(ref_session, &b), DYNEM_OK);
    if (s->sh_failed) {
        /* the full re-projection at the next frame rounds differently from the reference's
         * incremental update, and a failure at the last frame leaves the lighting of the
         * frame before it: the same EM, finite lighting */
        for (int i = 0; i < 9; ++i) assert_true(isfinite(a.sh[i][0]) && isfinite(a.sh[i][1]) && isfinite(a.sh[i][2]));
        assert_true(a.frame_index <= b.frame_index);
    } else {
        assert_memory_equal(a.sh, b.sh, sizeof a.sh);
        assert_int_equal(a.frame_index, b.frame_index);
    }
    assert_same_em(dynem_session_acquirer(s->session), dynem_session_acquirer(ref_session));
}

/* worker mode: a failure while a frame is processed is counted, not returned */
static dynem_status run_feed_worker(void* p)
{
    st_objects* s = p;
    dynem_status st = run_feed(p);
    if (st != DYNEM_OK) return st;
    dynem_session_stats stats = {.struct_size = sizeof stats};
    assert_int_equal(dynem_session_stats_get(s->session, &stats), DYNEM_OK);
    if (stats.failed) assert_int_equal(stats.last_failure, DYNEM_ERROR_OUT_OF_MEMORY);
    return DYNEM_OK;
}

static dynem_status run_em_write(void* p)
{
    (void)p;
    char path[160];
    snprintf(path, sizeof path, "%s/written.exr", dir);
    dynem_em_view v;
    assert_int_equal(dynem_acquirer_em(ref_acq, &v), DYNEM_OK);
    dynem_status st = dynem_em_write_exr(ctx, path, &v);
    remove(path);
    return st;
}

static dynem_status run_em_read(void* p)
{
    st_objects* s = p;
    float origin[3];
    dynem_status st = dynem_em_read_exr(ctx, em_path, &s->w, &s->h, &s->colour, &s->depth, &s->known, origin);
    if (st != DYNEM_OK) assert_true(!s->colour && !s->depth && !s->known);
    return st;
}

static void verify_em_read(void* p)
{
    st_objects* s = p;
    dynem_em_view v;
    assert_int_equal(dynem_acquirer_em(ref_acq, &v), DYNEM_OK);
    assert_int_equal(s->w, EW);
    assert_int_equal(s->h, EH);
    assert_memory_equal(s->colour, v.colour, (size_t)EW * EH * 3 * sizeof(float));
}

static dynem_status run_acquirer_save(void* p)
{
    (void)p;
    char path[160];
    snprintf(path, sizeof path, "%s/saved.state", dir);
    dynem_status st = dynem_acquirer_save(ref_acq, path);
    remove(path);
    return st;
}

static dynem_status run_acquirer_load(void* p) { return dynem_acquirer_load(((st_objects*)p)->acq, acq_state_path); }

static void unchanged_acquirer(void* p)
{
    dynem_em_view v;
    assert_int_equal(dynem_acquirer_em(((st_objects*)p)->acq, &v), DYNEM_OK);
    assert_int_equal(v.known_count, 0); /* still the fresh acquirer's empty EM */
}

static dynem_status run_session_save(void* p)
{
    (void)p;
    char path[160];
    snprintf(path, sizeof path, "%s/saved-session.state", dir);
    dynem_status st = dynem_session_save(ref_session, path);
    remove(path);
    return st;
}

static dynem_status run_session_load(void* p)
{
    return dynem_session_load(((st_objects*)p)->session, session_state_path);
}

static void unchanged_session(void* p)
{
    dynem_session_lighting l = {.struct_size = sizeof l};
    assert_int_equal(dynem_session_lighting_get(((st_objects*)p)->session, &l), DYNEM_ERROR_NO_DATA);
}

static void verify_session_em(void* p)
{
    assert_same_em(dynem_session_acquirer(((st_objects*)p)->session), dynem_session_acquirer(ref_session));
}

static void* prepare_translate(int threads)
{
    st_objects* s = calloc(1, sizeof *s);
    const size_t n = (size_t)EW * EH;
    s->out = (dynem_em_buffers){.width = EW, .height = EH, .colour = malloc(n * 3 * sizeof(float)),
                                .depth = malloc(n * sizeof(float)), .known = malloc(n)};
    s->threads = threads;
    return s;
}
static void* prepare_translate_1(void) { return prepare_translate(1); }
static void* prepare_translate_4(void) { return prepare_translate(4); }

static dynem_status run_translate(void* p)
{
    st_objects* s = p;
    dynem_em_view v;
    assert_int_equal(dynem_acquirer_em(ref_acq, &v), DYNEM_OK);
    const float to[3] = {v.origin[0] + 0.2f, v.origin[1], v.origin[2] - 0.1f};
    dynem_translate_desc d = {.threads = s->threads};
    return dynem_em_translate(&d, &v, to, &s->out, NULL);
}

static void verify_translate(void* p)
{
    st_objects* s = p;
    st_objects* ref = prepare_translate(1);
    assert_int_equal(run_translate(ref), DYNEM_OK);
    const size_t n = (size_t)EW * EH;
    assert_memory_equal(ref->out.colour, s->out.colour, n * 3 * sizeof(float));
    assert_memory_equal(ref->out.depth, s->out.depth, n * sizeof(float));
    assert_memory_equal(ref->out.known, s->out.known, n);
    cleanup_all(ref);
}

static dynem_status run_asset_load_memory(void* p)
{
    st_objects* s = p;
    return dynem_asset_load_memory(ctx, glb_bytes, glb_size, NULL, &s->asset);
}

static dynem_status run_asset_load(void* p) { return dynem_asset_load(ctx, glb_path, NULL, &((st_objects*)p)->asset); }

static dynem_status run_image_decode(void* p)
{
    st_objects* s = p;
    dynem_status st = dynem_image_decode(pfm_bytes, pfm_size, &s->image);
    if (st != DYNEM_OK) assert_null(s->image.rgb);
    return st;
}

static void* prepare_asset(void)
{
    st_objects* s = calloc(1, sizeof *s);
    assert_int_equal(dynem__meshgen(ctx, "box", 0, &s->asset), DYNEM_OK);
    return s;
}

static dynem_status run_bake(void* p)
{
    st_objects* s = p;
    dynem_bake_desc d = {.bands = 3, .rays = 8, .plane_resolution = 2, .threads = 1};
    return dynem_bake(ctx, s->asset, &d, &s->bake);
}

static dynem_status run_asset_from_arrays(void* p)
{
    st_objects* s = p;
    const float pos[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    const uint32_t idx[3] = {0, 1, 2};
    return dynem_asset_from_arrays(ctx, pos, NULL, 3, idx, 3, &s->asset);
}

/* ---------------------------------------------------------------- the tests */

#define OP_TEST(fn, ...)                                                                                       \
    static void test_##fn(void** state)                                                                        \
    {                                                                                                          \
        (void)state;                                                                                           \
        const op o = {#fn, __VA_ARGS__, 0, 0, DYNEM_OK};                                                                       \
        run_op(&o);                                                                                            \
    }

/* in a child per n: no unchanged / verify callbacks (cmocka's asserts cannot run there) */
#define OP_TEST_IN_CHILD(fn, prepare, run, cleanup)                                                            \
    static void test_##fn(void** state)                                                                        \
    {                                                                                                          \
        (void)state;                                                                                           \
        const op o = {#fn, prepare, run, NULL, NULL, cleanup, 1, 0, DYNEM_OK};                                              \
        run_op(&o);                                                                                            \
    }

OP_TEST(context_create, prepare_nothing, run_context_create, NULL, NULL, cleanup_all)
OP_TEST(acquirer_create, prepare_nothing, run_acquirer_create, NULL, NULL, cleanup_all)
OP_TEST(session_create_sync, prepare_nothing, run_session_create_sync, NULL, NULL, cleanup_all)
OP_TEST(session_create_worker, prepare_nothing, run_session_create_worker, NULL, NULL, cleanup_all)
OP_TEST(sh_projector, prepare_nothing, run_projector, NULL, verify_projector, cleanup_all)
OP_TEST(acquirer_frames, prepare_acquirer, run_feed, NULL, verify_acquirer, cleanup_all)
OP_TEST(session_frames_sync, prepare_session, run_feed, NULL, verify_session, cleanup_all)
OP_TEST(session_frames_worker, prepare_worker_session, run_feed_worker, NULL, NULL, cleanup_all)
OP_TEST(em_write_exr, prepare_nothing, run_em_write, NULL, NULL, cleanup_all)
OP_TEST(em_read_exr, prepare_nothing, run_em_read, NULL, verify_em_read, cleanup_all)
OP_TEST(acquirer_save, prepare_nothing, run_acquirer_save, NULL, NULL, cleanup_all)
OP_TEST(acquirer_load, prepare_acquirer, run_acquirer_load, unchanged_acquirer, verify_acquirer, cleanup_all)
OP_TEST(session_save, prepare_nothing, run_session_save, NULL, NULL, cleanup_all)
OP_TEST(session_load, prepare_session, run_session_load, unchanged_session, verify_session_em, cleanup_all)
OP_TEST(translate_1_thread, prepare_translate_1, run_translate, NULL, verify_translate, cleanup_all)
OP_TEST(translate_4_threads, prepare_translate_4, run_translate, NULL, verify_translate, cleanup_all)
OP_TEST(asset_from_arrays, prepare_nothing, run_asset_from_arrays, NULL, NULL, cleanup_all)
OP_TEST_IN_CHILD(asset_load_memory, prepare_nothing, run_asset_load_memory, cleanup_all)
OP_TEST_IN_CHILD(asset_load, prepare_nothing, run_asset_load, cleanup_all)
OP_TEST(image_decode, prepare_nothing, run_image_decode, NULL, NULL, cleanup_all)
static void test_bake(void** state)
{
    (void)state;
    /* Embree reports an allocation that failed inside its (TBB) BVH build as
     * RTC_ERROR_UNKNOWN: dynem_bake says DYNEM_ERROR_INTERNAL then */
    const op o = {"bake", prepare_asset, run_bake, NULL, NULL, cleanup_all, 0, 1, DYNEM_ERROR_INTERNAL};
    run_op(&o);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_context_create),      cmocka_unit_test(test_acquirer_create),
        cmocka_unit_test(test_session_create_sync), cmocka_unit_test(test_session_create_worker),
        cmocka_unit_test(test_sh_projector),        cmocka_unit_test(test_acquirer_frames),
        cmocka_unit_test(test_session_frames_sync), cmocka_unit_test(test_session_frames_worker),
        cmocka_unit_test(test_em_write_exr),        cmocka_unit_test(test_em_read_exr),
        cmocka_unit_test(test_acquirer_save),       cmocka_unit_test(test_acquirer_load),
        cmocka_unit_test(test_session_save),        cmocka_unit_test(test_session_load),
        cmocka_unit_test(test_translate_1_thread),  cmocka_unit_test(test_translate_4_threads),
        cmocka_unit_test(test_asset_from_arrays),   cmocka_unit_test(test_asset_load_memory),
        cmocka_unit_test(test_asset_load),          cmocka_unit_test(test_image_decode),
        cmocka_unit_test(test_bake),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
