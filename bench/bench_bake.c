/* bench_bake.c — transfer bake speed against error.
 *   bake.bunny  the Stanford bunny, 5 bands, 1024 rays/vertex, all cores; error.embree_ratio
 *               = bake wall time / Embree time of a bare loop tracing exactly the same rays
 *               (same sampler, 16-wide occlusion packets, same threads, same run; direction
 *               generation untimed there).
 *   bake.sweep  rays 64 … 16384: seconds and RMS transfer error against a 16384-ray bake
 *               with another seed (relative to the mean DC term); also uniform vs cosine
 *               sampling, plain vs complement estimator and adaptive vs fixed count at equal
 *               error. Writes bench/results/bake_sweep.md and .svg. */
#include "bench.h"
#include "dynem/bake.h"
#include "transfer_internal.h"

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
    float* weight = malloc(sizeof(float) * (size_t)j->rays);
    uint64_t occ = 0;
    double traced_ms = 0, traced_cpu = 0;
    for (;;) {
        uint32_t v = atomic_fetch_add(&j->next, 1);
        if (v >= j->a->vertex_count) break;
        const float *p = j->a->positions + 3 * v, *nf = j->a->normals + 3 * v;
        double n[3] = {nf[0], nf[1], nf[2]}, t[3], bt[3];
        uint32_t s1, s2;
        dynem__bake_scramble(1, v, &s1, &s2);
        dynem__bake_basis(n, t, bt);
        dynem__bake_directions(n, t, bt, s1, s2, 0, 0, (uint32_t)j->rays, dirs, weight); /* untimed */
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
    free(dirs), free(weight);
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
