/* bench_memory.c — pipeline.memory: the peak resident memory a session adds, at the
 * default 2000×1000 EM, over the synthetic sweep (224×172, 60 depth frames, synchronous
 * mode). Each variant runs in a forked child so the peak (VmHWM) is the session's alone;
 * error.session_mb = VmHWM at the end − VmRSS just before dynem_session_create, for the
 * exact SH level (the default) and DYNEM_SH_LEVEL_FAST. Goal (issue 15): ≤ 48 MB. */
#include "bench.h"
#include "dynem/session.h"
#include "synth.h"

#include <malloc.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

enum { MEMORY_FRAMES = 60 };

/* kB of a /proc/self/status field ("VmRSS", "VmHWM"); -1 when unreadable. */
static long status_kb(const char* field)
{
    FILE* f = fopen("/proc/self/status", "r");
    char line[256];
    long kb = -1;
    size_t n = strlen(field);
    while (f && fgets(line, sizeof line, f))
        if (!strncmp(line, field, n) && line[n] == ':') kb = strtol(line + n + 1, NULL, 10);
    if (f) fclose(f);
    return kb;
}

/* The child's work: MB the session added at its peak, or a negative value on failure. */
static double session_peak_mb(int sh_level)
{
    dynem__synth_desc sd = {.seed = 1, .frames = MEMORY_FRAMES};
    dynem__synth* s = dynem__synth_create(&sd);
    dynem__synth_frame f;
    dynem_context* ctx = NULL;
    if (!s || !dynem__synth_frame_alloc(s, &f) || dynem_context_create(NULL, &ctx) != DYNEM_OK) return -1;
    dynem_session_desc d = {.struct_size = sizeof d, .synchronous = 1, .sh_level = sh_level};
    dynem__synth_origin(s, d.acquirer.origin);
    long before = status_kb("VmRSS");
    dynem_session* session = NULL;
    if (dynem_session_create(ctx, &d, &session) != DYNEM_OK) return -1;
    for (int i = 0; i < MEMORY_FRAMES; ++i) {
        dynem_colour_frame c;
        dynem_depth_frame df;
        dynem__synth_render(s, i, &f);
        dynem__synth_colour_desc(s, &f, &c);
        dynem__synth_depth_desc(&f, &df);
        dynem_session_push_colour(session, &c);
        dynem_session_push_depth(session, &df);
    }
    long peak = status_kb("VmHWM");
    return before < 0 || peak < 0 ? -1 : (peak - before) / 1024.0;
}

/* Runs session_peak_mb in a child (the parent's own peak does not count). */
static double forked_peak_mb(int sh_level)
{
    int fd[2];
    if (pipe(fd)) return -1;
    pid_t pid = fork();
    if (pid == 0) {
        /* glibc's default thresholds, whatever an earlier entry set (replay.synthetic pins
         * larger ones): the figure is a fresh app's */
        mallopt(M_MMAP_THRESHOLD, 128 * 1024), mallopt(M_TRIM_THRESHOLD, 128 * 1024);
        double mb = session_peak_mb(sh_level);
        ssize_t w = write(fd[1], &mb, sizeof mb);
        _exit(w == (ssize_t)sizeof mb ? 0 : 1);
    }
    close(fd[1]);
    double mb = -1;
    if (pid < 0 || read(fd[0], &mb, sizeof mb) != (ssize_t)sizeof mb) mb = -1;
    close(fd[0]);
    if (pid > 0) waitpid(pid, NULL, 0);
    return mb;
}

DYNEM_BENCH(pipeline_memory, "pipeline.memory")
{
    dynem_bench_param(b, "em", 2000 * 1000);
    dynem_bench_param(b, "frames", MEMORY_FRAMES);
    dynem_bench_set_reps(b, 1, 0);
    double exact = -1, fast = -1;
    while (dynem_bench_iterate(b)) {
        exact = forked_peak_mb(1);
        fast = forked_peak_mb(DYNEM_SH_LEVEL_FAST);
    }
    if (exact < 0 || fast < 0) {
        dynem_bench_skip(b, "the child session failed");
        return;
    }
    dynem_bench_error(b, "session_mb", exact);
    dynem_bench_error(b, "session_mb_level_fast", fast);
}
