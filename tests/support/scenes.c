/* scenes.c — the 7-Scenes reader of the tests (scenes.h), on stb_image. */
#include "scenes.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#define STB_IMAGE_STATIC
#define STB_IMAGE_IMPLEMENTATION
#define STBI_ONLY_PNG
#if defined(__GNUC__)
#    pragma GCC diagnostic ignored "-Wunused-function" /* reported at the end of the file: not popped */
#    pragma GCC diagnostic push
#    pragma GCC diagnostic ignored "-Wsign-compare"
#endif
#include <stb_image.h>
#if defined(__GNUC__)
#    pragma GCC diagnostic pop
#endif

int dynem__scenes_dir(const char* data_dir, char* dir, size_t n)
{
    const char* env = getenv("DYNEM_DATA_DIR");
    snprintf(dir, n, "%s/rgbd/7scenes", env && *env ? env : data_dir);
    struct stat sb;
    if (stat(dir, &sb) == 0 && S_ISDIR(sb.st_mode)) return 0;
    fprintf(stderr, "skipped: the 7-Scenes frames (%s) are absent\n", dir);
    return -1;
}

static int read_floats(const char* path, float* out, int n)
{
    FILE* f = fopen(path, "r");
    int got = 0;
    while (f && got < n && fscanf(f, "%f", &out[got]) == 1) got++;
    if (f) fclose(f);
    return got == n ? 0 : -1;
}

int dynem__scenes_intrinsics(const char* dir, float K[4])
{
    char p[4200];
    float k[9];
    snprintf(p, sizeof p, "%s/camera-intrinsics.txt", dir);
    if (read_floats(p, k, 9)) return -1;
    K[0] = k[0], K[1] = k[4], K[2] = k[2], K[3] = k[5];
    return 0;
}

int dynem__scenes_load(const char* dir, int id, dynem__scenes_frame* f)
{
    memset(f, 0, sizeof *f);
    char p[4200];
    float m[16];
    snprintf(p, sizeof p, "%s/frame-%06d.pose.txt", dir, id);
    if (read_floats(p, m, 16)) return -1;
    for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) f->pose[4 * c + r] = m[4 * r + c];
    int n;
    snprintf(p, sizeof p, "%s/frame-%06d.depth.png", dir, id);
    f->depth = stbi_load_16(p, &f->width, &f->height, &n, 1);
    snprintf(p, sizeof p, "%s/frame-%06d.color.png", dir, id);
    f->rgba = f->depth ? stbi_load(p, &f->colour_width, &f->colour_height, &n, 4) : NULL;
    f->timestamp = id / 30.0;
    if (f->rgba) return 0;
    dynem__scenes_free(f);
    return -1;
}

void dynem__scenes_free(dynem__scenes_frame* f)
{
    stbi_image_free(f->depth);
    stbi_image_free(f->rgba);
    f->depth = NULL, f->rgba = NULL;
}

void dynem__scenes_points(const dynem__scenes_frame* f, const float K[4], int step, float* points, uint32_t* count)
{
    const int W = f->width / step, H = f->height / step;
    uint32_t n = 0;
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            uint16_t raw = f->depth[(size_t)(step * y) * f->width + step * x];
            if (!raw) continue; /* 0 = no measurement */
            float z = raw / 1000.0f, *q = &points[4 * n++];
            q[0] = ((float)(step * x) - K[2]) / K[0] * z, q[1] = ((float)(step * y) - K[3]) / K[1] * z;
            q[2] = z, q[3] = 1;
        }
    *count = n;
}
