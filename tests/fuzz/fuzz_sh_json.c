/* fuzz_sh_json.c — the SH coefficient file reader of `dynem render` / `dynem sh`
 * (tools/render_tool.c dynem_sh_json_read: {"bands": N, "window": "...", "coeffs":
 * [[r, g, b], ...]}). The reader takes a path: the input is written to one temporary
 * file per process, rewritten for every input.
 *
 * Checked besides "no crash, no leak, no UB": on success bands is in 1..16 and all
 * bands² × 3 coefficients are finite floats (the renderer gets them as they are); on
 * failure a message and no coefficients. */
#include "render_tool.h"
#include "fuzz_limits.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

static char json_path[256];

static void remove_json_file(void) { unlink(json_path); }

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size)
{
    if (!json_path[0]) {
        const char* tmp = getenv("TMPDIR"); /* else tmpfs where there is one: no disk writeback */
        if (!tmp || !*tmp) tmp = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
        snprintf(json_path, sizeof json_path, "%s/dynem-fuzz-sh-%ld.json", tmp, (long)getpid());
        atexit(remove_json_file);
    }
    FILE* f = fopen(json_path, "wb");
    FUZZ_REQUIRE(f && fwrite(data, 1, size, f) == size && fclose(f) == 0);
    int bands = -1;
    float* coeffs = NULL;
    char err[512] = "";
    if (dynem_sh_json_read(json_path, &bands, &coeffs, err, sizeof err) == 0) {
        FUZZ_REQUIRE(bands >= 1 && bands <= 16 && coeffs);
        for (int i = 0; i < 3 * bands * bands; ++i) FUZZ_REQUIRE(isfinite(coeffs[i]));
    } else {
        FUZZ_REQUIRE(!coeffs && err[0]);
    }
    free(coeffs);
    return 0;
}
