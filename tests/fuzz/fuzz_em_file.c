/* fuzz_em_file.c — the EM file and acquirer-state readers (plugin/em_file.c):
 * dynem_em_read_exr, dynem_acquirer_load and the session's header-only up reader, on one
 * input each. They take a path, so the input goes into an in-memory file (memfd) read
 * through /proc/self/fd: no disk traffic per execution. The acquirer's EM is the small
 * size of the corpus's state files (make_corpus.sh), so its loads can succeed. */
#include "dynem/acquire.h"
#include "em_state.h"
#include "fuzz_limits.h"
#include "internal.h"

#include <math.h>
#include <stdint.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

/* The EM size of the corpus's state files (tests/fuzz/make_corpus.sh). */
#define FUZZ_EM_WIDTH 32
#define FUZZ_EM_HEIGHT 16

static dynem_acquirer* fuzz_acquirer(void)
{
    static dynem_context* ctx; /* both live for the whole process */
    static dynem_acquirer* acq;
    if (!acq) {
        dynem_acquirer_desc desc = {.em_width = FUZZ_EM_WIDTH, .em_height = FUZZ_EM_HEIGHT};
        FUZZ_REQUIRE(dynem_context_create(NULL, &ctx) == DYNEM_OK);
        FUZZ_REQUIRE(dynem_acquirer_create(ctx, &desc, &acq) == DYNEM_OK);
    }
    return acq;
}

/* An in-memory file holding data; *path names it. -1 if memfd is unavailable. */
static int memory_file(const uint8_t* data, size_t size, char* path, size_t cap)
{
    int fd = memfd_create("fuzz_em_file", 0);
    if (fd < 0) return -1;
    for (size_t done = 0; done < size;) {
        ssize_t n = write(fd, data + done, size - done);
        if (n <= 0) {
            close(fd);
            return -1;
        }
        done += (size_t)n;
    }
    snprintf(path, cap, "/proc/self/fd/%d", fd);
    return fd;
}

static void read_em(const char* path)
{
    int w = -1, h = -1;
    float *colour = NULL, *depth = NULL, origin[3];
    uint8_t* known = NULL;
    dynem_status st = dynem_em_read_exr(NULL, path, &w, &h, &colour, &depth, &known, origin);
    FUZZ_NOTE("dynem_em_read_exr", st);
    if (st != DYNEM_OK) {
        FUZZ_REQUIRE(!colour && !depth && !known);
        return;
    }
    FUZZ_REQUIRE(w >= 1 && h >= 1 && colour && depth && known);
    size_t n = (size_t)w * h;
    volatile float sink = 0.0f; /* every texel is read: ASan checks the sizes */
    for (size_t i = 0; i < n; ++i) {
        FUZZ_REQUIRE(known[i] <= 1);
        sink += depth[i] * 0.0f + colour[3 * i + 2] * 0.0f;
    }
    (void)sink;
    dynem_em_free(colour), dynem_em_free(depth), dynem_em_free(known);
}

/* A refused load leaves the acquirer as it was: its EM view keeps its size and buffers. */
static void load_state(const char* path)
{
    dynem_acquirer* acq = fuzz_acquirer();
    dynem_em_view before, after;
    dynem_acquirer_em(acq, &before);
    dynem_status st = dynem_acquirer_load(acq, path);
    FUZZ_NOTE("dynem_acquirer_load", st);
    dynem_acquirer_em(acq, &after);
    FUZZ_REQUIRE(after.width == FUZZ_EM_WIDTH && after.height == FUZZ_EM_HEIGHT);
    if (st != DYNEM_OK) FUZZ_REQUIRE(dynem_last_error()[0] != 0);
    if (st == DYNEM_OK) {
        size_t n = (size_t)after.width * after.height;
        for (size_t i = 0; i < n; ++i)
            if (after.known[i]) FUZZ_REQUIRE(after.depth[i] > 0 && isfinite(after.colour[3 * i]));
    }
    float up[3];
    if (dynem__state_file_up(NULL, path, up) == DYNEM_OK) FUZZ_REQUIRE(isfinite(up[0] + up[1] + up[2]));
}

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size)
{
    dynem__image_max_pixels = FUZZ_MAX_IMAGE_PIXELS;
    char path[64];
    int fd = memory_file(data, size, path, sizeof path);
    if (fd < 0) return 0;
    read_em(path);
    load_state(path);
    close(fd);
    return 0;
}
