/* replay_main.c — the main() of a fuzz target outside libFuzzer: runs the target's
 * LLVMFuzzerTestOneInput once over every file of the directories (or files) given, so
 * that every tree's ctest (release, clang, ASan+UBSan) replays the committed corpus and
 * every crash input ever found (tests/fuzz/regress/NAME/) in seconds. With
 * -DDYNEM_FUZZ=ON the targets link libFuzzer's main instead (cmake/parts/fuzz.cmake).
 *
 * A crash, sanitizer report or leak ends the process like libFuzzer would; a non-zero
 * return from the target (libFuzzer reserves -1 to mean "reject") is reported and fails
 * the run. Hidden files (.gitkeep) are skipped; a missing directory is an error, and so
 * is a run that found no input at all (a replay over nothing proves nothing). */
#include <dirent.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);
/* Optional, as in libFuzzer. */
__attribute__((weak)) int LLVMFuzzerInitialize(int* argc, char*** argv);

/* Inputs slower than this are named: a slow replay is a timeout finding waiting. */
#define REPLAY_SLOW_SECONDS 2.0

static double now_seconds(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static uint8_t* read_whole_file(const char* path, size_t* size) {
    FILE* f = fopen(path, "rb");
    if (!f) return NULL;
    uint8_t* data = NULL;
    if (fseek(f, 0, SEEK_END) == 0) {
        long n = ftell(f);
        if (n >= 0 && fseek(f, 0, SEEK_SET) == 0) {
            /* +1: a zero-length input still gets a valid, distinct pointer */
            data = malloc((size_t)n + 1);
            if (data && fread(data, 1, (size_t)n, f) != (size_t)n) {
                free(data);
                data = NULL;
            }
            *size = (size_t)n;
        }
    }
    fclose(f);
    return data;
}

/* Runs one input; returns 0 on success. */
static int replay_file(const char* path) {
    size_t size = 0;
    uint8_t* data = read_whole_file(path, &size);
    if (!data) {
        fprintf(stderr, "replay: cannot read %s\n", path);
        return 1;
    }
    /* Copy into an exact-size buffer so ASan catches a read one past the end. */
    uint8_t* exact = malloc(size ? size : 1);
    if (!exact) {
        free(data);
        return 1;
    }
    memcpy(exact, data, size);
    free(data);
    double t0 = now_seconds();
    int rc = LLVMFuzzerTestOneInput(exact, size);
    double dt = now_seconds() - t0;
    free(exact);
    if (dt > REPLAY_SLOW_SECONDS) fprintf(stderr, "replay: slow input (%.1f s): %s\n", dt, path);
    if (rc != 0 && rc != -1) {
        fprintf(stderr, "replay: target returned %d on %s\n", rc, path);
        return 1;
    }
    return 0;
}

static int is_directory(const char* path) {
    struct stat st;
    return stat(path, &st) == 0 && S_ISDIR(st.st_mode);
}

static int compare_names(const void* a, const void* b) {
    return strcmp(*(char* const*)a, *(char* const*)b);
}

/* Replays every regular, non-hidden file of dir, in name order (reproducible logs). */
static int replay_directory(const char* dir, int* count) {
    DIR* d = opendir(dir);
    if (!d) {
        fprintf(stderr, "replay: cannot open directory %s\n", dir);
        return 1;
    }
    char** names = NULL;
    size_t n = 0, cap = 0;
    int failures = 0;
    for (struct dirent* e; (e = readdir(d));) {
        if (e->d_name[0] == '.') continue;
        if (n == cap) {
            cap = cap ? 2 * cap : 64;
            char** grown = realloc(names, cap * sizeof *names);
            if (!grown) { failures = 1; break; }
            names = grown;
        }
        names[n] = strdup(e->d_name);
        if (!names[n]) { failures = 1; break; }
        n++;
    }
    closedir(d);
    if (n) qsort(names, n, sizeof *names, compare_names);
    for (size_t i = 0; i < n; i++) {
        size_t len = strlen(dir) + strlen(names[i]) + 2;
        char* path = malloc(len);
        if (path) {
            snprintf(path, len, "%s/%s", dir, names[i]);
            if (!is_directory(path)) {
                failures += replay_file(path);
                (*count)++;
            }
        } else {
            failures++;
        }
        free(path);
        free(names[i]);
    }
    free(names);
    return failures;
}

int main(int argc, char** argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s DIR|FILE...  (runs the fuzz target once per file)\n", argv[0]);
        return 2;
    }
    if (LLVMFuzzerInitialize) LLVMFuzzerInitialize(&argc, &argv);
    int failures = 0, count = 0;
    for (int i = 1; i < argc; i++) {
        if (is_directory(argv[i])) {
            failures += replay_directory(argv[i], &count);
        } else {
            failures += replay_file(argv[i]);
            count++;
        }
    }
    printf("replay: %d inputs, %d failures\n", count, failures);
    if (count == 0) {
        fprintf(stderr, "replay: no inputs found\n");
        return 1;
    }
    return failures ? 1 : 0;
}
