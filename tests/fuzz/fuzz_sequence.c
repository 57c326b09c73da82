/* fuzz_sequence.c — `dynem replay`'s sequence readers (tools/cmd_replay.c): the synthetic
 * layout (sequence.json, depth-*.bin points, colour-*.nv21), 7-Scenes (frame-N.pose.txt,
 * camera-intrinsics.txt, 16-bit depth and colour PNGs) and TUM (rgb.txt, depth.txt,
 * groundtruth.txt, the same PNGs).
 *
 * The input is a bundle of files, written into a fresh directory that the readers then
 * open as replay does (layout detected from the files, every frame loaded, up to
 * MAX_LOADS):
 *   NAME "\n" CONTENT { "\n--file--\n" NAME "\n" CONTENT }
 * NAME: 1 to 64 of [A-Za-z0-9._-] (not "." or ".."), so every file stays in the
 * directory; an entry with another name is dropped. tests/fuzz/fuzz_sequence_seeds.py
 * writes the seed corpus in this form.
 *
 * Beyond "no crash, no leak": a frame the reader returns must be as large as it says —
 * every byte its sizes promise is read (ASan sees a short buffer) and the colour frame
 * goes through the library's own checks and conversion (dynem_colour_frame_to_rgba8). */
#define DYNEM_REPLAY_SOURCES_ONLY 1
#include "cmd_replay.c" /* tools/, on the include path (fuzz_sequence.cmake) */

#include "fuzz_limits.h"

#include <stdint.h>

#define MAX_FILES 16
#define MAX_LOADS 4
#define NAME_MAX_LEN 64
static const char SEPARATOR[] = "\n--file--\n";

static char bundle_dir[256];

/* One directory per process ($TMPDIR or /tmp), emptied before every input. */
static int make_bundle_dir(void)
{
    const char* tmp = getenv("TMPDIR"); /* else tmpfs where there is one: no disk writeback */
    if (!tmp || !*tmp) tmp = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
    snprintf(bundle_dir, sizeof bundle_dir, "%s/dynem-fuzz-sequence-XXXXXX", tmp);
    if (!mkdtemp(bundle_dir)) {
        fprintf(stderr, "fuzz_sequence: mkdtemp %s: %s\n", bundle_dir, strerror(errno));
        abort();
    }
    return 0;
}

static void empty_bundle_dir(void)
{
    DIR* d = opendir(bundle_dir);
    FUZZ_REQUIRE(d);
    char p[512];
    for (struct dirent* e; (e = readdir(d));) {
        if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, "..")) continue;
        snprintf(p, sizeof p, "%s/%s", bundle_dir, e->d_name);
        unlink(p);
    }
    closedir(d);
}

static void remove_bundle_dir(void)
{
    empty_bundle_dir();
    rmdir(bundle_dir);
}

static bool safe_name(const char* name, size_t len)
{
    if (!len || len > NAME_MAX_LEN || (len <= 2 && !strncmp(name, "..", len))) return false;
    for (size_t i = 0; i < len; ++i)
        if (!isalnum((unsigned char)name[i]) && !strchr("._-", name[i])) return false;
    return true;
}

static const uint8_t* find_separator(const uint8_t* p, const uint8_t* end)
{
    const size_t n = sizeof SEPARATOR - 1;
    for (; (size_t)(end - p) >= n; ++p)
        if (*p == '\n' && !memcmp(p, SEPARATOR, n)) return p;
    return end;
}

static void write_entry(const uint8_t* p, const uint8_t* end)
{
    const uint8_t* nl = memchr(p, '\n', (size_t)(end - p));
    if (!nl || !safe_name((const char*)p, (size_t)(nl - p))) return;
    char path[512];
    snprintf(path, sizeof path, "%s/%.*s", bundle_dir, (int)(nl - p), (const char*)p);
    FILE* f = fopen(path, "wb");
    if (!f) return;
    fwrite(nl + 1, 1, (size_t)(end - nl - 1), f);
    fclose(f);
}

static void write_bundle(const uint8_t* data, size_t size)
{
    const uint8_t *p = data, *end = data + size;
    for (int files = 0; p < end && files < MAX_FILES; ++files) {
        const uint8_t* next = find_separator(p, end);
        write_entry(p, next);
        p = next == end ? end : next + sizeof SEPARATOR - 1;
    }
}

/* Reads every byte the frame's sizes promise; the sum only keeps the loads alive. */
static volatile unsigned frame_checksum;

static void touch(const void* p, size_t n)
{
    const uint8_t* b = p;
    unsigned sum = 0;
    for (size_t i = 0; i < n; ++i) sum += b[i];
    frame_checksum += sum;
}

static void check_frame(const replay_depth* d, const dynem_colour_frame* c)
{
    if (d->is_image) {
        const dynem_depth_image* im = &d->image;
        FUZZ_REQUIRE(im->format == DYNEM_DEPTH_UINT16 && im->camera.width > 0 && im->camera.height > 0);
        touch(im->depth, (size_t)im->camera.width * (size_t)im->camera.height * 2);
    } else {
        touch(d->points.points, (size_t)d->points.point_count * 16);
    }
    const int w = c->camera.width, h = c->camera.height;
    FUZZ_REQUIRE(w >= 2 && h >= 2 && w <= 16384 && h <= 16384); /* the readers' own bounds */
    touch(c->planes[0], (size_t)c->strides[0] * (size_t)(h - 1) + (size_t)w);
    if ((w | h) & 1) return; /* not NV21: the library refuses it, as the replay loop sees */
    touch(c->planes[1], (size_t)c->strides[1] * (size_t)(h / 2 - 1) + (size_t)w);
    uint8_t* rgba = malloc((size_t)w * (size_t)h * 4);
    if (!rgba) return;
    dynem_colour_frame_to_rgba8(c, rgba);
    free(rgba);
}

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size)
{
    if (!bundle_dir[0]) {
        make_bundle_dir();
        atexit(remove_bundle_dir);
    }
    empty_bundle_dir();
    write_bundle(data, size);
    source s = {0};
    snprintf(s.dir, sizeof s.dir, "%s", bundle_dir);
    if (source_open(&s) == 0)
        for (int i = 0; i < s.count && i < MAX_LOADS; ++i) {
            replay_depth d;
            dynem_colour_frame c;
            if (s.load(&s, i, &d, &c) == 0) check_frame(&d, &c);
        }
    source_close(&s);
    return 0;
}
