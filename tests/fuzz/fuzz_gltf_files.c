/* fuzz_gltf_files.c — the glTF import from a file with external resources
 * (dynem_asset_load on a path, plugin/gltf_files.cpp): buffer and image uris resolved
 * against the asset's directory, percent-decoding, the containment check (realpath),
 * missing files, directories and symlinks.
 *
 * Input: parts separated by FUZZ_FILE_SEPARATOR. Part 0 is written as asset/model.gltf,
 * part k (k >= 1) as asset/bK.bin, in a per-process scratch directory that also holds
 * fixtures the uris may name: asset/sub/ (a directory), outside.bin (beside asset/: must
 * be refused) and asset/link.bin (a symlink to it: must be refused too). The bK.bin files
 * are removed after each input, so every input sees the same directory. */
#include "dynem/asset.h"
#include "fuzz_gltf_check.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define FUZZ_FILE_SEPARATOR "\n#fuzz-file#\n"
#define FUZZ_MAX_FILES 8

static char scratch[256]; /* the scratch root; asset/ below it */

static void remove_scratch(void)
{
    char path[320];
    const char* names[] = {"asset/sub", "asset/link.bin", "asset/model.gltf", "asset", "outside.bin"};
    for (size_t i = 0; i < sizeof names / sizeof *names; ++i) {
        snprintf(path, sizeof path, "%s/%s", scratch, names[i]);
        if (remove(path) != 0) (void)0; /* best effort: a missing one is fine */
    }
    rmdir(scratch);
}

static int write_file(const char* path, const uint8_t* data, size_t size)
{
    FILE* f = fopen(path, "wb");
    if (!f) return -1;
    int ok = size == 0 || fwrite(data, 1, size, f) == size;
    return fclose(f) == 0 && ok ? 0 : -1;
}

static int make_scratch(void)
{
    const char* base = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
    snprintf(scratch, sizeof scratch, "%s/dynem-fuzz-gltf-XXXXXX", base);
    if (!mkdtemp(scratch)) return -1;
    char path[320];
    snprintf(path, sizeof path, "%s/asset", scratch);
    if (mkdir(path, 0700)) return -1;
    snprintf(path, sizeof path, "%s/asset/sub", scratch);
    if (mkdir(path, 0700)) return -1;
    snprintf(path, sizeof path, "%s/outside.bin", scratch);
    static const uint8_t outside[64] = {1};
    if (write_file(path, outside, sizeof outside)) return -1;
    snprintf(path, sizeof path, "%s/asset/link.bin", scratch);
    if (symlink("../outside.bin", path)) return -1;
    atexit(remove_scratch);
    return 0;
}

/* The next part of [*at, end): its length; *at moves past it and its separator. */
static size_t next_part(const uint8_t** at, const uint8_t* end, const uint8_t** part)
{
    const size_t sep = sizeof FUZZ_FILE_SEPARATOR - 1;
    *part = *at;
    for (const uint8_t* p = *at; p + sep <= end; ++p)
        if (!memcmp(p, FUZZ_FILE_SEPARATOR, sep)) {
            *at = p + sep;
            return (size_t)(p - *part);
        }
    *at = end;
    return (size_t)(end - *part);
}

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size)
{
    if (!scratch[0] && make_scratch()) {
        fprintf(stderr, "fuzz_gltf_files: cannot make the scratch directory\n");
        abort();
    }
    const uint8_t *at = data, *end = data + size, *part;
    char model[320], path[320];
    size_t n = next_part(&at, end, &part);
    snprintf(model, sizeof model, "%s/asset/model.gltf", scratch);
    FUZZ_REQUIRE(write_file(model, part, n) == 0);
    int files = 0;
    while (at < end && files < FUZZ_MAX_FILES) {
        n = next_part(&at, end, &part);
        snprintf(path, sizeof path, "%s/asset/b%d.bin", scratch, ++files);
        FUZZ_REQUIRE(write_file(path, part, n) == 0);
    }
    dynem_asset_options opts = {.struct_size = sizeof opts, .max_vertices = FUZZ_MAX_VERTICES};
    dynem_asset* asset = NULL;
    dynem_status st = dynem_asset_load(NULL, model, &opts, &asset);
    FUZZ_NOTE("dynem_asset_load", st);
    fuzz_check_asset(st, asset);
    for (int k = 1; k <= files; ++k) {
        snprintf(path, sizeof path, "%s/asset/b%d.bin", scratch, k);
        unlink(path);
    }
    return 0;
}
