/* bench_bake.c — transfer bake speed against error.
 *   bake.bunny  the Stanford bunny, 5 bands, 1024 rays/vertex, all cores; error.embree_ratio
 *               = bake wall time / Embree time of a bare loop tracing as many rays with the
 *               same distribution (cosine-weighted stratified directions per vertex from
 *               the bench's own generator: the bake's sampler is inside the library; 16-wide
 *               occlusion packets, same threads, same run; direction generation untimed
 *               there).
 *   bake.sweep  rays 64 … 16384: seconds and RMS transfer error against a 16384-ray bake
 *               with another seed (relative to the mean DC term); also uniform vs cosine
 *               sampling, plain vs complement estimator and adaptive vs fixed count at equal
 *               error. Writes bench/results/bake_sweep.md and .svg.
 *   bake.draco  the bunny at 1024 rays written as float, --quantize and Draco at 8…16 transfer
 *               bits: bytes, write/load ms and the transfer error each adds (read back, vertices
 *               matched by position). Writes bench/results/bake_draco.md. */
#include "bench.h"
#include "dynem/bake.h"

#include <cglm/cglm.h>
#include <embree3/rtcore.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static dynem_asset* load_bunny(dynem_bench* b)
{
    char path[1024];
    const char* cands[2];
    snprintf(path, sizeof path, "%s/meshes/bunny-draco.glb", dynem_bench_data_dir());
    cands[0] = path;
    cands[1] = DYNEM_SOURCE_DIR "/build/npm/node_modules/draco3dgltf/bunny.drc";
    for (int i = 0; i < 2; ++i) {
        dynem_asset* a = NULL;
        if (access(cands[i], R_OK) == 0 && dynem_asset_load(NULL, cands[i], NULL, &a) == DYNEM_OK) {
            dynem_bench_param_str(b, "mesh", cands[i]);
            return a;
        }
    }
    dynem_bench_skip(b, "no bunny: ../shared/data/meshes/bunny-draco.glb and build/npm/.../bunny.drc absent");
    return NULL;
}

/* ---- bare Embree loop --------------------------------------------------------------- */

static uint32_t hash32(uint32_t x)
{
    x ^= x >> 16, x *= 0x7feb352du, x ^= x >> 15, x *= 0x846ca68bu, x ^= x >> 16;
    return x;
}

static float radical_inverse2(uint32_t k)
{
    k = (k << 16) | (k >> 16);
    k = ((k & 0x00ff00ffu) << 8) | ((k & 0xff00ff00u) >> 8);
    k = ((k & 0x0f0f0f0fu) << 4) | ((k & 0xf0f0f0f0u) >> 4);
    k = ((k & 0x33333333u) << 2) | ((k & 0xccccccccu) >> 2);
    k = ((k & 0x55555555u) << 1) | ((k & 0xaaaaaaaau) >> 1);
    return (float)(k * 0x1p-32);
}

/* count cosine-weighted directions around the unit normal n: a Hammersley set rotated
 * per vertex (Cranley–Patterson, from a hash of the index), as the bake's rays are
 * distributed; a zero normal (NaN vertex) gets +Y. */
static void cosine_directions(const float nf[3], uint32_t vertex, int count, float (*dirs)[3])
{
    vec3 n = {nf[0], nf[1], nf[2]}, t, bt;
    if (glm_vec3_norm2(n) == 0) n[1] = 1;
    vec3 other = {fabsf(n[0]) < 0.9f ? 1.0f : 0.0f, fabsf(n[0]) < 0.9f ? 0.0f : 1.0f, 0};
    glm_vec3_crossn(n, other, t);
    glm_vec3_cross(n, t, bt);
    float r1 = (float)(hash32(vertex) * 0x1p-32), r2 = (float)(hash32(vertex ^ 0x9e3779b9u) * 0x1p-32);
    for (int k = 0; k < count; ++k) {
        float u = fmodf((k + 0.5f) / count + r1, 1.0f), v = fmodf(radical_inverse2((uint32_t)k) + r2, 1.0f);
        float r = sqrtf(u), phi = 2 * (float)M_PI * v, z = sqrtf(1 - u);
        for (int c = 0; c < 3; ++c) dirs[k][c] = r * cosf(phi) * t[c] + r * sinf(phi) * bt[c] + z * n[c];
    }
}
typedef struct raw_job {
    RTCScene scene;
    const dynem_asset* a;
    int rays;
    float eps;
    atomic_uint next;
    atomic_uint_fast64_t occluded;
} raw_job;

static double cpu_ms(clockid_t clock)
{
    struct timespec ts;
    clock_gettime(clock, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static void* raw_worker(void* arg)
{
    raw_job* j = arg;
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    struct RTCRay16 ray __attribute__((aligned(64)));
    int valid[16] __attribute__((aligned(64)));
    float(*dirs)[3] = malloc(sizeof(float) * 3 * (size_t)j->rays);
    uint64_t occ = 0;
    double traced_ms = 0, traced_cpu = 0;
    for (;;) {
        uint32_t v = atomic_fetch_add(&j->next, 1);
        if (v >= j->a->vertex_count) break;
        const float *p = j->a->positions + 3 * v, *nf = j->a->normals + 3 * v;
        cosine_directions(nf, v, j->rays, dirs); /* untimed */
        float o[3] = {p[0] + nf[0] * j->eps, p[1] + nf[1] * j->eps, p[2] + nf[2] * j->eps};
        double t0 = dynem_bench_now_ms(), c0 = cpu_ms(CLOCK_THREAD_CPUTIME_ID);
        for (int base = 0; base < j->rays; base += 16) {
            for (int k = 0; k < 16; ++k) {
                const float* d = dirs[base + k < j->rays ? base + k : j->rays - 1];
                valid[k] = base + k < j->rays ? -1 : 0;
                ray.org_x[k] = o[0], ray.org_y[k] = o[1], ray.org_z[k] = o[2];
                ray.dir_x[k] = d[0], ray.dir_y[k] = d[1], ray.dir_z[k] = d[2];
                ray.tnear[k] = j->eps, ray.tfar[k] = INFINITY, ray.mask[k] = 0xFFFFFFFFu, ray.time[k] = 0, ray.flags[k] = 0;
            }
            rtcOccluded16(valid, j->scene, &ctx, &ray);
            for (int k = 0; k < 16; ++k) occ += ray.tfar[k] == -INFINITY;
        }
        traced_ms += dynem_bench_now_ms() - t0;
        traced_cpu += cpu_ms(CLOCK_THREAD_CPUTIME_ID) - c0;
    }
    free(dirs);
    atomic_fetch_add(&j->occluded, occ);
    double* out = malloc(2 * sizeof *out);
    if (out) out[0] = traced_ms, out[1] = traced_cpu;
    return out;
}

/* wall ms of the tracing (slowest thread); *cpu: CPU ms of the tracing, all threads */
static double raw_embree_ms(const dynem_asset* a, int rays, int threads, double* cpu)
{
    RTCDevice dev = rtcNewDevice(NULL);
    RTCScene scene = rtcNewScene(dev);
    rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
    rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_HIGH);
    RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    float* v = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 12, a->vertex_count);
    uint32_t* idx = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 12, a->index_count / 3);
    memcpy(v, a->positions, 12 * (size_t)a->vertex_count);
    memcpy(idx, a->indices, 4 * (size_t)a->index_count);
    rtcCommitGeometry(g);
    rtcAttachGeometry(scene, g);
    rtcReleaseGeometry(g);
    rtcCommitScene(scene);
    float diag = 0;
    for (int k = 0; k < 3; ++k) diag += powf(a->bounds_max[k] - a->bounds_min[k], 2);
    raw_job j = {.scene = scene, .a = a, .rays = rays, .eps = 1e-5f * sqrtf(diag)};
    pthread_t th[64];
    if (threads > 64) threads = 64;
    for (int i = 0; i < threads; ++i) pthread_create(&th[i], NULL, raw_worker, &j);
    double ms = 0; /* wall time of the tracing alone: the slowest thread's Embree time */
    *cpu = 0;
    for (int i = 0; i < threads; ++i) {
        void* ret = NULL;
        pthread_join(th[i], &ret);
        if (ret) ms = fmax(ms, ((double*)ret)[0]), *cpu += ((double*)ret)[1];
        free(ret);
    }
    rtcReleaseScene(scene);
    rtcReleaseDevice(dev);
    return ms;
}

static int cores(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n > 0 ? (int)n : 1;
}

DYNEM_BENCH(bake_bunny, "bake.bunny")
{
    dynem_asset* a = load_bunny(b);
    if (!a) return;
    dynem_bench_set_reps(b, 3, 1);
    dynem_bench_param(b, "vertices", a->vertex_count);
    dynem_bench_param(b, "bands", 5);
    dynem_bench_param(b, "rays", 1024);
    dynem_bench_param(b, "threads", cores());
    dynem_bake_desc d = {.bands = 5, .rays = 1024, .plane_resolution = -1};
    double bake_ms = 0, raw_ms = 0, bake_cpu = 0, raw_cpu = 0;
    int reps = 0;
    dynem_bake_result* r = NULL;
    while (dynem_bench_iterate(b)) {
        dynem_bake_result_free(r), r = NULL;
        double t0 = dynem_bench_now_ms(), c0 = cpu_ms(CLOCK_PROCESS_CPUTIME_ID);
        dynem_bake(NULL, a, &d, &r);
        double t1 = dynem_bench_now_ms(), c1 = cpu_ms(CLOCK_PROCESS_CPUTIME_ID);
        double rc = 0, raw = raw_embree_ms(a, 1024, cores(), &rc);
        bake_ms += t1 - t0, raw_ms += raw, bake_cpu += c1 - c0, raw_cpu += rc, reps++;
        dynem_bench_sample(b, "bake.bunny.bake_only", t1 - t0);
        dynem_bench_sample(b, "bake.bunny.embree_raw", raw);
    }
    /* The main entry's samples include the raw loop; the siblings hold each part. CPU
     * time is the robust figure on a shared machine (wall time includes other jobs). */
    if (r && reps) {
        dynem_bench_error(b, "embree_ratio", bake_ms / raw_ms);
        dynem_bench_error(b, "embree_ratio_cpu", bake_cpu / raw_cpu);
        dynem_bench_error(b, "bake_seconds", bake_ms / reps / 1000.0);
        dynem_bench_error(b, "bake_cpu_seconds", bake_cpu / reps / 1000.0);
        dynem_bench_error(b, "mrays_per_s", r->stats.rays_traced / (bake_ms / reps / 1000.0) * 1e-6);
        dynem_bench_error(b, "occluded_fraction", (double)r->stats.rays_occluded / r->stats.rays_traced);
        printf("bake.bunny: %u vertices, bake %.2f s wall / %.2f s CPU, raw Embree %.2f s wall / %.2f s CPU, "
               "ratio %.3f wall / %.3f CPU, %.2f Mrays/s\n",
               a->vertex_count, bake_ms / reps / 1000, bake_cpu / reps / 1000, raw_ms / reps / 1000,
               raw_cpu / reps / 1000, bake_ms / raw_ms, bake_cpu / raw_cpu,
               r->stats.rays_traced / (bake_ms / reps / 1000.0) * 1e-6);
    }
    dynem_bake_result_free(r);
    dynem_asset_free(a);
}

/* RMS over all vertices and coefficients, relative to the mean reference DC. */
static double rms_rel(const dynem_bake_result* r, const dynem_bake_result* ref)
{
    double e = 0, dc = 0;
    size_t n = (size_t)ref->vertex_count * ref->coeffs;
    for (size_t i = 0; i < n; ++i) e += pow((double)r->transfer[i] - ref->transfer[i], 2);
    for (uint32_t v = 0; v < ref->vertex_count; ++v) dc += ref->transfer[(size_t)v * ref->coeffs];
    return sqrt(e / n) / (dc / ref->vertex_count);
}

typedef struct row {
    char what[48];
    int rays;
    double seconds, rays_cast, error;
} row;

static void run_row(dynem_bench* b, const dynem_asset* a, const dynem_bake_result* ref, dynem_bake_desc d,
                    const char* what, row* out)
{
    dynem_bake_result* r = NULL;
    d.seed = 1;
    double t0 = dynem_bench_now_ms();
    if (dynem_bake(NULL, a, &d, &r) != DYNEM_OK) return;
    double ms = dynem_bench_now_ms() - t0;
    snprintf(out->what, sizeof out->what, "%s", what);
    out->rays = d.rays;
    out->seconds = ms / 1000;
    out->rays_cast = (double)(r->stats.rays_traced + r->stats.rays_skipped) / a->vertex_count;
    out->error = rms_rel(r, ref);
    char name[96];
    snprintf(name, sizeof name, "bake.sweep.%s.r%d", what, d.rays);
    dynem_bench_sample(b, name, ms);
    dynem_bench_sample_error(b, name, "rms_rel_dc", out->error);
    dynem_bench_sample_error(b, name, "rays_per_vertex_cast", out->rays_cast);
    printf("  %-22s rays %6d  cast/vertex %8.1f  %7.2f s  rms/DC %.5f\n", what, d.rays, out->rays_cast, out->seconds,
           out->error);
    fflush(stdout);
    dynem_bake_result_free(r);
}

static void write_svg(const char* path, const row* rows, int n)
{
    FILE* f = fopen(path, "w");
    if (!f) return;
    /* log-log: x = seconds, y = error */
    double x0 = 1e9, x1 = 0, y0 = 1e9, y1 = 0;
    for (int i = 0; i < n; ++i) {
        x0 = fmin(x0, rows[i].seconds), x1 = fmax(x1, rows[i].seconds);
        y0 = fmin(y0, rows[i].error), y1 = fmax(y1, rows[i].error);
    }
    x0 = log10(x0) - 0.1, x1 = log10(x1) + 0.1, y0 = log10(y0) - 0.1, y1 = log10(y1) + 0.1;
    fprintf(f, "<svg xmlns='http://www.w3.org/2000/svg' width='640' height='420' font-family='sans-serif' font-size='11'>\n"
               "<rect width='640' height='420' fill='white'/><text x='320' y='18' text-anchor='middle' font-size='13'>"
               "bunny transfer: RMS error / mean DC vs seconds (log-log)</text>\n"
               "<line x1='60' y1='380' x2='620' y2='380' stroke='black'/><line x1='60' y1='40' x2='60' y2='380' stroke='black'/>\n"
               "<text x='340' y='410' text-anchor='middle'>seconds</text>"
               "<text x='15' y='210' transform='rotate(-90 15 210)' text-anchor='middle'>RMS / DC</text>\n");
    for (double e = ceil(x0); e <= x1; e += 1) /* decade ticks */
        fprintf(f, "<text x='%.1f' y='395' text-anchor='middle'>%g</text>\n", 60 + 560 * (e - x0) / (x1 - x0), pow(10, e));
    for (double e = ceil(y0); e <= y1; e += 1)
        fprintf(f, "<text x='56' y='%.1f' text-anchor='end'>%g</text>\n", 384 - 340 * (e - y0) / (y1 - y0), pow(10, e));
    const char* colours[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"};
    char seen[8][48];
    int nseen = 0;
    for (int i = 0; i < n; ++i) {
        int c = 0;
        for (; c < nseen && strcmp(seen[c], rows[i].what); ++c) {}
        if (c == nseen && nseen < 8) memcpy(seen[nseen++], rows[i].what, sizeof seen[0]);
        double px = 60 + 560 * (log10(rows[i].seconds) - x0) / (x1 - x0);
        double py = 380 - 340 * (log10(rows[i].error) - y0) / (y1 - y0);
        fprintf(f, "<circle cx='%.1f' cy='%.1f' r='4' fill='%s'/><text x='%.1f' y='%.1f'>%d</text>\n", px, py,
                colours[c % 5], px + 6, py - 4, rows[i].rays);
    }
    for (int c = 0; c < nseen; ++c)
        fprintf(f, "<circle cx='450' cy='%d' r='4' fill='%s'/><text x='460' y='%d'>%s</text>\n", 60 + 16 * c,
                colours[c % 5], 64 + 16 * c, seen[c]);
    double g = log10(0.01);
    if (g > y0 && g < y1)
        fprintf(f, "<line x1='60' x2='620' y1='%.1f' y2='%.1f' stroke='gray' stroke-dasharray='4'/><text x='64' y='%.1f'>1%% goal</text>\n",
                380 - 340 * (g - y0) / (y1 - y0), 380 - 340 * (g - y0) / (y1 - y0), 376 - 340 * (g - y0) / (y1 - y0));
    fprintf(f, "</svg>\n");
    fclose(f);
}

DYNEM_BENCH(bake_sweep, "bake.sweep")
{
    dynem_asset* a = load_bunny(b);
    if (!a) return;
    dynem_bench_set_reps(b, 1, 0);
    const char* quick = getenv("DYNEM_BAKE_SWEEP_QUICK"); /* smaller top end while iterating */
    int top = quick ? 4096 : 16384;
    dynem_bake_desc base = {.bands = 5, .plane_resolution = -1};
    dynem_bake_result* ref = NULL;
    base.rays = top, base.seed = 12345;
    printf("bake.sweep: reference %d rays, %u vertices\n", top, a->vertex_count);
    while (dynem_bench_iterate(b)) dynem_bake(NULL, a, &base, &ref); /* the main entry times the reference */
    if (!ref) { dynem_asset_free(a); return; }
    row rows[32];
    memset(rows, 0, sizeof rows);
    int n = 0;
    for (int rays = 64; rays <= top; rays *= 4) {
        dynem_bake_desc d = base;
        d.rays = rays;
        run_row(b, a, ref, d, "cosine", &rows[n++]);
    }
    for (int rays = 256; rays <= 1024; rays *= 4) {
        dynem_bake_desc d = base;
        d.rays = rays, d.sampling = DYNEM_BAKE_SAMPLING_UNIFORM;
        run_row(b, a, ref, d, "uniform", &rows[n++]);
        d.sampling = DYNEM_BAKE_SAMPLING_COSINE, d.estimator = DYNEM_BAKE_ESTIMATOR_PLAIN;
        run_row(b, a, ref, d, "cosine-plain", &rows[n++]);
    }
    int fixed_rows = 0; /* the cosine rows come first */
    while (fixed_rows < n && !strcmp(rows[fixed_rows].what, "cosine")) fixed_rows++;
    float tols[3] = {0.01f, 0.005f, 0.0025f};
    double equal_rays[32] = {0};
    for (int i = 0; i < 3; ++i) {
        dynem_bake_desc d = base;
        d.rays = 4096, d.adaptive = 1, d.tolerance = tols[i];
        char what[48];
        snprintf(what, sizeof what, "adaptive-tol%.4f", tols[i]);
        row* rw = &rows[n];
        run_row(b, a, ref, d, what, &rows[n++]);
        /* fixed-count rays with the same error: log-log interpolation of the cosine rows */
        for (int k = 0; k + 1 < fixed_rows; ++k)
            if (rows[k].error >= rw->error && rows[k + 1].error <= rw->error) {
                double sl = log(rows[k].error / rows[k + 1].error) / log((double)rows[k + 1].rays / rows[k].rays);
                equal_rays[n - 1] = rows[k].rays * pow(rows[k].error / rw->error, 1.0 / sl);
            }
        char name[96];
        snprintf(name, sizeof name, "bake.sweep.%s.r%d", what, d.rays);
        if (equal_rays[n - 1] > 0) {
            dynem_bench_sample_error(b, name, "fixed_rays_same_error", equal_rays[n - 1]);
            dynem_bench_sample_error(b, name, "rays_saved_pct", 100.0 * (1.0 - rw->rays_cast / equal_rays[n - 1]));
        }
    }
    char path[1024], name_buf[32];
    snprintf(path, sizeof path, "%s/bench/results/bake_sweep.md", DYNEM_SOURCE_DIR);
    FILE* f = fopen(path, "w");
    if (f) {
        double load[3] = {0, 0, 0};
        FILE* la = fopen("/proc/loadavg", "r");
        if (la) {
            if (fscanf(la, "%lf %lf %lf", &load[0], &load[1], &load[2]) != 3) load[0] = load[1] = load[2] = 0;
            fclose(la);
        }
        fprintf(f, "# bake.sweep — bunny (%u vertices), 5 bands, %d threads\n\n"
                   "Machine load at the end (1/5/15 min): %.2f %.2f %.2f — seconds are wall time on shared cores.\n\n"
                   "Error = RMS over all vertices and 25 coefficients of (T − T_ref), divided by the mean DC of T_ref;\n"
                   "T_ref = %d rays, another seed. `cast/vertex` counts traced + box-skipped rays.\n\n"
                   "| variant | rays (max) | cast/vertex | seconds | RMS / DC | fixed-count rays at that error |\n"
                   "|---|---:|---:|---:|---:|---:|\n",
                a->vertex_count, cores(), load[0], load[1], load[2], top);
        for (int i = 0; i < n; ++i)
            fprintf(f, "| %s | %d | %.1f | %.2f | %.5f | %s |\n", rows[i].what, rows[i].rays, rows[i].rays_cast,
                    rows[i].seconds, rows[i].error, equal_rays[i] > 0 ? (snprintf(name_buf, sizeof name_buf, "%.0f", equal_rays[i]), name_buf) : "");
        fclose(f);
    }
    snprintf(path, sizeof path, "%s/bench/results/bake_sweep.svg", DYNEM_SOURCE_DIR);
    write_svg(path, rows, n);
    dynem_bake_result_free(ref);
    dynem_asset_free(a);
}

/* ---- bake.draco: file size and the transfer error each output format adds -------------- */
typedef struct cell_entry {
    uint64_t key;
    uint32_t index;
} cell_entry;

static int cmp_cell(const void* x, const void* y)
{
    const cell_entry *a = x, *b = y;
    return a->key < b->key ? -1 : a->key > b->key ? 1 : (a->index > b->index) - (a->index < b->index);
}

static uint64_t cell_key(int64_t i, int64_t j, int64_t k)
{
    return ((uint64_t)(i & 0x1FFFFF) << 42) | ((uint64_t)(j & 0x1FFFFF) << 21) | (uint64_t)(k & 0x1FFFFF);
}

/* For each vertex of b (Draco's order), the nearest vertex of a by position (grid search). */
static uint32_t* match_vertices(const dynem_asset* a, const dynem_asset* b)
{
    double ext = 0;
    for (int k = 0; k < 3; ++k) ext = fmax(ext, a->bounds_max[k] - a->bounds_min[k]);
    double cell = ext / 128 + 1e-30;
    cell_entry* grid = malloc(sizeof *grid * a->vertex_count);
    uint32_t* map = malloc(sizeof *map * b->vertex_count);
    for (uint32_t i = 0; i < a->vertex_count; ++i) {
        const float* p = &a->positions[3 * i];
        grid[i].key = cell_key((int64_t)floor((p[0] - a->bounds_min[0]) / cell), (int64_t)floor((p[1] - a->bounds_min[1]) / cell),
                               (int64_t)floor((p[2] - a->bounds_min[2]) / cell));
        grid[i].index = i;
    }
    qsort(grid, a->vertex_count, sizeof *grid, cmp_cell);
    for (uint32_t j = 0; j < b->vertex_count; ++j) {
        const float* q = &b->positions[3 * j];
        int64_t c[3];
        for (int k = 0; k < 3; ++k) c[k] = (int64_t)floor((q[k] - a->bounds_min[k]) / cell);
        double best = INFINITY;
        map[j] = 0;
        for (int dx = -1; dx <= 1; ++dx)
            for (int dy = -1; dy <= 1; ++dy)
                for (int dz = -1; dz <= 1; ++dz) {
                    cell_entry probe = {cell_key(c[0] + dx, c[1] + dy, c[2] + dz), 0};
                    size_t lo = 0, hi = a->vertex_count;
                    while (lo < hi) {
                        size_t mid = (lo + hi) / 2;
                        if (cmp_cell(&grid[mid], &probe) < 0) lo = mid + 1; else hi = mid;
                    }
                    for (size_t s = lo; s < a->vertex_count && grid[s].key == probe.key; ++s) {
                        const float* p = &a->positions[3 * grid[s].index];
                        double d2 = pow(p[0] - q[0], 2) + pow(p[1] - q[1], 2) + pow(p[2] - q[2], 2);
                        if (d2 < best) best = d2, map[j] = grid[s].index;
                    }
                }
    }
    free(grid);
    return map;
}

typedef struct format_row {
    char what[32];
    double bytes, write_ms, load_ms, rms_rel, max_rel, shade_rms_rel;
    uint32_t vertices;
} format_row;

static long file_size(const char* path)
{
    FILE* f = fopen(path, "rb");
    if (!f) return -1;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fclose(f);
    return n;
}

/* Writes r in one format, reads it back through the importer, and measures the transfer
 * error against the float bake (RMS and max over matched vertices and all coefficients,
 * and the RMS of the shading Σ T L under the environment L_lm = 1/(1+i), all relative
 * to the mean DC). */
static int measure_format(dynem_bench* b, const dynem_asset* a, const dynem_bake_result* r, const char* what,
                          dynem_glb_write_options wo, format_row* out)
{
    char path[256];
    snprintf(path, sizeof path, "/tmp/dynem_bench_draco_%d.glb", (int)getpid());
    double t0 = dynem_bench_now_ms();
    if (dynem_bake_write_glb_ex(NULL, a, r, &wo, path) != DYNEM_OK) return -1;
    double t1 = dynem_bench_now_ms();
    dynem_asset* back = NULL;
    if (dynem_asset_load(NULL, path, NULL, &back) != DYNEM_OK) return -1;
    double t2 = dynem_bench_now_ms();
    memset(out, 0, sizeof *out);
    snprintf(out->what, sizeof out->what, "%s", what);
    out->bytes = (double)file_size(path);
    out->write_ms = t1 - t0, out->load_ms = t2 - t1;
    out->vertices = back->vertex_count;
    uint32_t* map = back->vertex_count == a->vertex_count && !wo.draco ? NULL : match_vertices(a, back);
    int nc = r->coeffs;
    double dc = 0, e2 = 0, emax = 0, s2 = 0;
    for (uint32_t v = 0; v < a->vertex_count; ++v) dc += r->transfer[(size_t)v * nc];
    dc /= a->vertex_count;
    for (uint32_t j = 0; j < back->vertex_count; ++j) {
        uint32_t i = map ? map[j] : j;
        double s = 0;
        for (int c = 0; c < nc; ++c) {
            double d = (double)back->transfer[(size_t)j * nc + c] - r->transfer[(size_t)i * nc + c];
            e2 += d * d, emax = fmax(emax, fabs(d)), s += d / (1 + c);
        }
        s2 += s * s;
    }
    out->rms_rel = sqrt(e2 / ((double)back->vertex_count * nc)) / dc;
    out->max_rel = emax / dc;
    out->shade_rms_rel = sqrt(s2 / back->vertex_count) / dc;
    free(map);
    dynem_asset_free(back);
    unlink(path);
    char name[96];
    snprintf(name, sizeof name, "bake.draco.%s", what);
    dynem_bench_sample(b, name, out->write_ms);
    dynem_bench_sample_error(b, name, "bytes", out->bytes);
    dynem_bench_sample_error(b, name, "rms_rel_dc", out->rms_rel);
    dynem_bench_sample_error(b, name, "max_rel_dc", out->max_rel);
    dynem_bench_sample_error(b, name, "load_ms", out->load_ms);
    printf("  %-14s %9.0f bytes  write %7.1f ms  load %7.1f ms  %6u vertices  RMS/DC %.2e  max/DC %.2e  shading RMS/DC %.2e\n",
           what, out->bytes, out->write_ms, out->load_ms, out->vertices, out->rms_rel, out->max_rel, out->shade_rms_rel);
    fflush(stdout);
    return 0;
}

DYNEM_BENCH(bake_draco, "bake.draco")
{
    dynem_asset* a = load_bunny(b);
    if (!a) return;
    dynem_bench_set_reps(b, 1, 0);
    dynem_bake_desc d = {.bands = 5, .rays = 1024, .seed = 1}; /* with the default 32×32 plane */
    dynem_bake_result* r = NULL;
    while (dynem_bench_iterate(b)) dynem_bake(NULL, a, &d, &r); /* the main entry times the bake */
    if (!r) { dynem_asset_free(a); return; }
    printf("bake.draco: %u vertices, %d bands, %d rays, plane %d\n", a->vertex_count, r->bands, d.rays, r->plane_resolution);
    format_row rows[16];
    int n = 0;
    measure_format(b, a, r, "float", (dynem_glb_write_options){0}, &rows[n++]);
    measure_format(b, a, r, "quantize", (dynem_glb_write_options){.quantize = 1}, &rows[n++]);
    const int bits[] = {8, 10, 12, 14, 16};
    for (size_t k = 0; k < sizeof bits / sizeof bits[0]; ++k) {
        char what[32];
        snprintf(what, sizeof what, "draco%d", bits[k]);
        if (measure_format(b, a, r, what, (dynem_glb_write_options){.draco = 1, .draco_transfer_bits = bits[k]}, &rows[n]) == 0)
            n++;
    }
    char path[1024];
    snprintf(path, sizeof path, "%s/bench/results/bake_draco.md", DYNEM_SOURCE_DIR);
    FILE* f = fopen(path, "w");
    if (f) {
        fprintf(f, "# bake.draco — bunny (%u vertices), %d bands, %d rays/vertex, %d×%d shadow plane\n\n"
                   "Each output format written, read back through dynem_asset_load, and compared with the float bake\n"
                   "(Draco: vertices matched by position). Errors over all vertices and %d coefficients, relative to\n"
                   "the mean DC; shading = Σ T_lm L_lm under L_lm = 1/(1+i). For scale: the 1024-ray Monte Carlo\n"
                   "noise of the bake itself is 0.22 %% RMS/DC (bake_sweep.md). Draco positions 14 bits, normals 10.\n\n"
                   "| format | bytes | vs float | write ms | load ms | vertices | RMS/DC | max/DC | shading RMS/DC |\n"
                   "|---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
                a->vertex_count, r->bands, d.rays, r->plane_resolution, r->plane_resolution, r->coeffs);
        for (int i = 0; i < n; ++i)
            fprintf(f, "| %s | %.0f | %.3f | %.1f | %.1f | %u | %.2e | %.2e | %.2e |\n", rows[i].what, rows[i].bytes,
                    rows[i].bytes / rows[0].bytes, rows[i].write_ms, rows[i].load_ms, rows[i].vertices, rows[i].rms_rel,
                    rows[i].max_rel, rows[i].shade_rms_rel);
        fclose(f);
    }
    dynem_bake_result_free(r);
    dynem_asset_free(a);
}
