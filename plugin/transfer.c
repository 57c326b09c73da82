/* transfer.c — per-vertex SH visibility transfer and shadow-plane transfer (Embree 3).
 *
 * One "target" = a point + unit normal (an asset vertex or a shadow-plane grid vertex).
 * Each target's rays come from its own scrambled Sobol sequence, seeded by (seed, target
 * index), and its coefficients are summed in double on one thread: the result does not
 * depend on the thread count or on scheduling, so files are byte-identical.
 *
 * Rays go to Embree in 16-wide occlusion packets (rtcOccluded16): the 16 rays of a
 * packet share the origin, which keeps BVH traversal coherent near the root.
 *
 * Origins: the ray starts at the vertex offset along its normal by eps and ignores hits
 * closer than eps. From a point on a triangle's plane a ray meets that plane only at
 * t = 0, so every hit on the vertex's own triangles is numerical (t ≈ 0) and tnear
 * removes it; at a convex vertex no direction in n's hemisphere can re-enter the mesh,
 * so a closed convex mesh sees zero occluded rays (tested on a sphere). eps is per
 * target (ray_offset): one far-away vertex must not push every other vertex's rays off
 * its surface.
 *
 * Range: every finite coordinate is within ±DYNEM_BAKE_MAX_COORDINATE, so origins and
 * plane vertices stay far inside Embree's valid ray range (|org| ≤ 1.844e18; beyond it
 * Embree asserts), and the result is checked to be finite before it is returned. */
#include "dynem/bake.h"
#include "dynem/sh.h"
#include "internal.h"
#include "transfer_internal.h"
#include "fastpath.h"

#include <embree3/rtcore.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#define PI 3.14159265358979323846
#define ADAPTIVE_ROUND 64    /* first adaptive stage: a (0,6,2)-net of the Sobol sequence */
#define ADAPTIVE_MIN_RAYS 128
#define CHUNK 8              /* targets per work item */

typedef struct target_set {
    uint32_t count;
    const float* positions; /* [count][3] */
    const float* normals;   /* [count][3] */
    const float* eps;       /* [count]: ray offset (ray_offset) */
    float* out;             /* [count][coeffs] */
    uint32_t index_base;    /* seed index of target 0 (vertices and plane differ) */
} target_set;

typedef struct bake_job {
    RTCScene scene;
    int bands, coeffs, rays;
    dynem_bake_desc desc;
    float lo[3], hi[3]; /* mesh bounds, expanded by a rounding margin */
    const target_set* sets;
    int set_count;
    uint32_t total_targets;
    atomic_uint next;
    atomic_int cancel;
    atomic_int finished_threads;
    atomic_uint_fast64_t rays_done, traced, skipped, occluded, saved;
} bake_job;

/* ---- sampling --------------------------------------------------------------------- */
static uint64_t splitmix64(uint64_t x)
{
    x += 0x9E3779B97F4A7C15ull;
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
    return x ^ (x >> 31);
}

static uint32_t reverse_bits(uint32_t v)
{
    v = ((v >> 1) & 0x55555555u) | ((v & 0x55555555u) << 1);
    v = ((v >> 2) & 0x33333333u) | ((v & 0x33333333u) << 2);
    v = ((v >> 4) & 0x0F0F0F0Fu) | ((v & 0x0F0F0F0Fu) << 4);
    v = ((v >> 8) & 0x00FF00FFu) | ((v & 0x00FF00FFu) << 8);
    return (v >> 16) | (v << 16);
}

/* Sobol dimension 2 (primitive polynomial x + 1), bit by bit. */
static uint32_t sobol2_slow(uint32_t i)
{
    uint32_t r = 0;
    for (uint32_t v = 1u << 31; i; i >>= 1, v ^= v >> 1)
        if (i & 1) r ^= v;
    return r;
}

/* The generator matrix is linear over GF(2): one table per index byte, bit-reversed
 * (reversal is linear over XOR too). */
static uint32_t sobol2r_table[4][256];
static pthread_once_t sobol2_once = PTHREAD_ONCE_INIT;
static void sobol2_init(void)
{
    for (int byte = 0; byte < 4; ++byte)
        for (uint32_t v = 0; v < 256; ++v) sobol2r_table[byte][v] = reverse_bits(sobol2_slow(v << (8 * byte)));
}
/* reverse_bits(sobol2_slow(i)), by table */
static inline uint32_t sobol2_reversed(uint32_t i)
{
    return sobol2r_table[0][i & 255] ^ sobol2r_table[1][(i >> 8) & 255] ^ sobol2r_table[2][(i >> 16) & 255] ^
           sobol2r_table[3][i >> 24];
}

/* Owen-style nested scramble by hashing (Laine & Karras 2011) on bit-reversed values:
 * keeps the (0,2) net structure and decorrelates neighbouring vertices. Takes and returns
 * the *reversed* representation (the integer whose bit k is the 2^-(k+1) digit... reversed). */
static uint32_t lk_hash(uint32_t x, uint32_t seed)
{
    x += seed;
    x ^= x * 0x6c50b47cu;
    x ^= x * 0xb82f1e52u;
    x ^= x * 0xc7afe638u;
    x ^= x * 0x8d22f6e6u;
    return x;
}

/* cos and sin of 2πu, u in [0, 1): quadrant reduction + Taylor series on [-π/4, π/4]
 * in float, branch-free (|error| < 1e-6; libm's double sincos was 15 % of a bake). */
static inline void sincos_turns(float u, float* c, float* s)
{
    float t = u * 4.0f;
    int q = (int)(t + 0.5f);
    float x = (t - (float)q) * (float)(PI / 2), x2 = x * x;
    float sn = x * (1 - x2 * (1.0f / 6) * (1 - x2 * (1.0f / 20) * (1 - x2 * (1.0f / 42) * (1 - x2 * (1.0f / 72)))));
    float cs = 1 - x2 * 0.5f * (1 - x2 * (1.0f / 12) * (1 - x2 * (1.0f / 30) * (1 - x2 * (1.0f / 56))));
    int odd = q & 1, neg_c = ((q + 1) >> 1) & 1, neg_s = (q >> 1) & 1;
    float cc = odd ? sn : cs, ss = odd ? cs : sn;
    *c = neg_c ? -cc : cc;
    *s = neg_s ? -ss : ss;
}

/* Branchless orthonormal basis (Duff et al. 2017). */
static void onb(const double n[3], double t[3], double b[3])
{
    double s = n[2] >= 0 ? 1.0 : -1.0;
    double a = -1.0 / (s + n[2]);
    double c = n[0] * n[1] * a;
    t[0] = 1 + s * n[0] * n[0] * a, t[1] = s * c, t[2] = -s * n[0];
    b[0] = c, b[1] = s + n[1] * n[1] * a, b[2] = -n[1];
}

/* Directions first … first+count-1 of a target's sequence, and their weights f/pdf, at
 * most DIRECTION_BLOCK at a time. One formulation for every CPU: GCC vectorises the loops
 * (8 lanes in the AVX2 clone); no FMA, the same float operations in the same order on
 * every path, so the rays do not depend on the CPU. */
#define DIRECTION_BLOCK 16
DYNEM__CLONES_AVX2 DYNEM__O3
static void directions_block(const float nf[3], const float tf[3], const float bf[3], uint32_t s1, uint32_t s2, int uniform,
                             uint32_t first, uint32_t count, float (*restrict dirs)[3], float* restrict weight)
{
    float u1[DIRECTION_BLOCK], u2[DIRECTION_BLOCK], z[DIRECTION_BLOCK], r[DIRECTION_BLOCK];
    for (uint32_t k = 0; k < count; ++k) {
        /* top 24 bits: exact in float, and u < 1 strictly */
        u1[k] = (float)(reverse_bits(lk_hash(first + k, s1)) >> 8) * (1.0f / 16777216.0f);
        u2[k] = (float)(reverse_bits(lk_hash(sobol2_reversed(first + k), s2)) >> 8) * (1.0f / 16777216.0f);
    }
    if (uniform)
        for (uint32_t k = 0; k < count; ++k) {
            float r2 = 1.0f - u1[k] * u1[k];
            z[k] = u1[k], r[k] = sqrtf(r2 > 0.0f ? r2 : 0.0f);
            weight[k] = 2.0f * u1[k]; /* (cos/π) / (1/2π) */
        }
    else
        for (uint32_t k = 0; k < count; ++k) {
            z[k] = sqrtf(1.0f - u1[k]), r[k] = sqrtf(u1[k]);
            weight[k] = 1.0f; /* (cos/π) / (cos/π) */
        }
    for (uint32_t k = 0; k < count; ++k) {
        float c, s;
        sincos_turns(u2[k], &c, &s);
        float x = r[k] * c, y = r[k] * s;
        for (int j = 0; j < 3; ++j) dirs[k][j] = (x * tf[j] + y * bf[j]) + z[k] * nf[j];
    }
}

void dynem__bake_directions(const double n[3], const double t[3], const double b[3], uint32_t s1, uint32_t s2, int uniform,
                            uint32_t first, uint32_t count, float (*dirs)[3], float* weight)
{
    pthread_once(&sobol2_once, sobol2_init);
    const float nf[3] = {(float)n[0], (float)n[1], (float)n[2]}, tf[3] = {(float)t[0], (float)t[1], (float)t[2]},
                bf[3] = {(float)b[0], (float)b[1], (float)b[2]};
    for (uint32_t k = 0; k < count; k += DIRECTION_BLOCK) {
        uint32_t lanes = count - k < DIRECTION_BLOCK ? count - k : DIRECTION_BLOCK;
        directions_block(nf, tf, bf, s1, s2, uniform, first + k, lanes, dirs + k, weight + k);
    }
}

void dynem__bake_scramble(uint64_t seed, uint32_t index, uint32_t* s1, uint32_t* s2)
{
    uint64_t h = splitmix64(seed ^ splitmix64(index));
    *s1 = (uint32_t)h, *s2 = (uint32_t)(h >> 32);
}

/* ---- one target ------------------------------------------------------------------------ */
/* True if the ray [tnear, ∞) cannot touch the (expanded) mesh bounds. */
static int escapes_bounds(const bake_job* job, const float o[3], const float d[3], float tnear)
{
    float t0 = tnear, t1 = INFINITY;
    for (int k = 0; k < 3; ++k) {
        float inv = 1.0f / d[k];
        float a = (job->lo[k] - o[k]) * inv, b = (job->hi[k] - o[k]) * inv;
        if (d[k] == 0.0f) {
            if (o[k] < job->lo[k] || o[k] > job->hi[k]) return 1;
            continue;
        }
        if (a > b) { float s = a; a = b; b = s; }
        t0 = a > t0 ? a : t0;
        t1 = b < t1 ? b : t1;
        if (t0 > t1) return 1;
    }
    return 0;
}

typedef struct ray_counts {
    uint64_t traced, skipped, occluded;
} ray_counts;

/* Traces rays [first, first+count) of the target; adds to acc (in the estimator's sense)
 * and returns this round's DC contribution (for the adaptive error estimate). */
static double trace_rays(bake_job* job, struct RTCIntersectContext* ctx, const float o[3], float eps, const double n[3],
                         const double t[3], const double b[3], uint32_t s1, uint32_t s2, uint32_t first, uint32_t count,
                         double* acc, ray_counts* rc)
{
    /* an origin farther than eps inside the box cannot leave it before tnear */
    int check_bounds = 0;
    for (int k = 0; k < 3; ++k) check_bounds |= o[k] - job->lo[k] < 2 * eps || job->hi[k] - o[k] < 2 * eps;
    const int plain = job->desc.estimator == DYNEM_BAKE_ESTIMATOR_PLAIN;
    const int uniform = job->desc.sampling == DYNEM_BAKE_SAMPLING_UNIFORM;
    const int coeffs = job->coeffs;
    /* zeroed: the lanes a packet leaves invalid (the last packet's tail, skipped rays)
     * still hold a legal ray (tnear 0 ≤ tfar); Embree's arm64 build asserts on every lane */
    struct RTCRay16 ray __attribute__((aligned(64)));
    memset(&ray, 0, sizeof ray);
    int valid[16] __attribute__((aligned(64)));
    float dirs[16][3], weight[16];
    int skip[16];
    double dc = 0;
    for (uint32_t base = 0; base < count; base += 16) {
        uint32_t lanes = count - base < 16 ? count - base : 16;
        int any = 0;
        dynem__bake_directions(n, t, b, s1, s2, uniform, first + base, lanes, dirs, weight);
        for (uint32_t k = 0; k < 16; ++k) {
            valid[k] = 0;
            if (k >= lanes) continue;
            skip[k] = check_bounds && escapes_bounds(job, o, dirs[k], eps);
            if (skip[k]) continue;
            valid[k] = -1;
            any = 1;
            ray.org_x[k] = o[0], ray.org_y[k] = o[1], ray.org_z[k] = o[2];
            ray.dir_x[k] = dirs[k][0], ray.dir_y[k] = dirs[k][1], ray.dir_z[k] = dirs[k][2];
            ray.tnear[k] = eps, ray.tfar[k] = INFINITY;
            ray.time[k] = 0, ray.mask[k] = 0xFFFFFFFFu, ray.id[k] = k, ray.flags[k] = 0;
        }
        if (any) rtcOccluded16(valid, job->scene, ctx, &ray);
        for (uint32_t k = 0; k < lanes; ++k) {
            int occluded = !skip[k] && ray.tfar[k] == -INFINITY;
            rc->skipped += skip[k] != 0;
            rc->traced += !skip[k];
            rc->occluded += occluded;
            /* plain sums visible rays; complement subtracts occluded ones */
            if (plain ? occluded : !occluded) continue;
            float y[DYNEM_BAKE_MAX_BANDS * DYNEM_BAKE_MAX_BANDS];
            dynem_sh_eval_basis(job->bands, dirs[k], y);
            double w = plain ? weight[k] : -weight[k];
            for (int c = 0; c < coeffs; ++c) acc[c] += w * y[c];
            dc += w * y[0];
        }
    }
    return dc;
}

static void bake_target(bake_job* job, struct RTCIntersectContext* ctx, const target_set* set, uint32_t i)
{
    const int coeffs = job->coeffs;
    float* out = set->out + (size_t)i * coeffs;
    const float* p = set->positions + 3 * (size_t)i;
    const float* nf = set->normals + 3 * (size_t)i;
    double n[3] = {nf[0], nf[1], nf[2]};
    double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    memset(out, 0, sizeof(float) * coeffs);
    if (!isfinite(len) || len < 1e-6 || !isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2])) {
        atomic_fetch_add(&job->rays_done, (uint64_t)job->rays);
        return;
    }
    for (int k = 0; k < 3; ++k) n[k] /= len;
    double t[3], b[3];
    onb(n, t, b);
    uint32_t s1, s2;
    dynem__bake_scramble(job->desc.seed, set->index_base + i, &s1, &s2);
    const float eps = set->eps[i];
    float o[3];
    for (int k = 0; k < 3; ++k) o[k] = p[k] + (float)n[k] * eps;

    double acc[DYNEM_BAKE_MAX_BANDS * DYNEM_BAKE_MAX_BANDS] = {0};
    ray_counts rc = {0, 0, 0};
    uint32_t cast = 0;
    if (job->desc.adaptive) {
        /* Doubling stages 64, 128, 256, …: each stage's point set is a (0,m,2)-net, and
         * the change between consecutive stages is a QMC-consistent error estimate (the
         * error at N is about 2^-0.77 ≈ 0.6 of the change from N/2 to N on the bunny).
         * A batch-variance estimate would assume Monte Carlo's N^-1/2 and overspend. */
        double free0 = 0.5 / sqrt(PI); /* T_00 of an unoccluded vertex */
        double tol = job->desc.tolerance * free0;
        double prev[DYNEM_BAKE_MAX_BANDS * DYNEM_BAKE_MAX_BANDS];
        uint32_t stage = ADAPTIVE_ROUND < (uint32_t)job->rays ? ADAPTIVE_ROUND : (uint32_t)job->rays;
        trace_rays(job, ctx, o, eps, n, t, b, s1, s2, 0, stage, acc, &rc);
        cast = stage;
        while (cast < (uint32_t)job->rays) {
            for (int c = 0; c < coeffs; ++c) prev[c] = acc[c] / cast;
            uint32_t more = cast < (uint32_t)job->rays - cast ? cast : (uint32_t)job->rays - cast;
            trace_rays(job, ctx, o, eps, n, t, b, s1, s2, cast, more, acc, &rc);
            cast += more;
            double change = 0;
            for (int c = 0; c < coeffs; ++c) change += (acc[c] / cast - prev[c]) * (acc[c] / cast - prev[c]);
            if (cast >= ADAPTIVE_MIN_RAYS && 0.6 * sqrt(change / coeffs) < tol) break;
        }
        atomic_fetch_add(&job->saved, (uint64_t)job->rays - cast);
    } else {
        cast = (uint32_t)job->rays;
        trace_rays(job, ctx, o, eps, n, t, b, s1, s2, 0, cast, acc, &rc);
    }
    double base[DYNEM_BAKE_MAX_BANDS * DYNEM_BAKE_MAX_BANDS] = {0};
    if (job->desc.estimator != DYNEM_BAKE_ESTIMATOR_PLAIN) dynem__bake_free_transfer_d(job->bands, n, base);
    for (int c = 0; c < coeffs; ++c) out[c] = (float)(base[c] + acc[c] / cast);
    atomic_fetch_add(&job->rays_done, (uint64_t)job->rays);
    atomic_fetch_add(&job->traced, rc.traced);
    atomic_fetch_add(&job->skipped, rc.skipped);
    atomic_fetch_add(&job->occluded, rc.occluded);
}

static void* worker(void* arg)
{
    bake_job* job = arg;
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    for (;;) {
        if (atomic_load(&job->cancel)) break;
        uint32_t start = atomic_fetch_add(&job->next, CHUNK);
        if (start >= job->total_targets) break;
        uint32_t end = start + CHUNK < job->total_targets ? start + CHUNK : job->total_targets;
        for (uint32_t g = start; g < end; ++g) {
            uint32_t local = g;
            int s = 0;
            while (local >= job->sets[s].count) local -= job->sets[s++].count;
            bake_target(job, &ctx, &job->sets[s], local);
        }
    }
    atomic_fetch_add(&job->finished_threads, 1);
    return NULL;
}

/* ---- set-up ------------------------------------------------------------------------------- */
static void embree_error(void* user, enum RTCError code, const char* str)
{
    dynem__logf(user, DYNEM_LOG_ERROR, "embree error %d: %s", (int)code, str ? str : "");
}

static int triangle_ok(const float* P, const uint32_t* t)
{
    if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) return 0;
    const float *a = P + 3 * (size_t)t[0], *b = P + 3 * (size_t)t[1], *c = P + 3 * (size_t)t[2];
    double e1[3], e2[3];
    for (int k = 0; k < 3; ++k) {
        if (!isfinite(a[k]) || !isfinite(b[k]) || !isfinite(c[k])) return 0;
        e1[k] = (double)b[k] - a[k], e2[k] = (double)c[k] - a[k];
    }
    double x = e1[1] * e2[2] - e1[2] * e2[1], y = e1[2] * e2[0] - e1[0] * e2[2], z = e1[0] * e2[1] - e1[1] * e2[0];
    return x * x + y * y + z * z > 0;
}

/* tris_out: the kept triangles (Embree primID order) and their asset triangle index. */
static dynem_status build_scene(dynem_context* ctx, const dynem_asset* asset, RTCDevice* out_dev, RTCScene* out_scene,
                                uint32_t** tris_out, uint32_t** src_out, uint32_t* count_out)
{
    RTCDevice dev = rtcNewDevice(NULL);
    if (!dev) {
        enum RTCError e = rtcGetDeviceError(NULL);
        return dynem__fail(ctx, e == RTC_ERROR_OUT_OF_MEMORY ? DYNEM_ERROR_OUT_OF_MEMORY : DYNEM_ERROR_INTERNAL,
                           "dynem_bake: rtcNewDevice failed (%d)", (int)e);
    }
    rtcSetDeviceErrorFunction(dev, embree_error, ctx);
    uint32_t good = 0;
    for (uint32_t i = 0; i + 2 < asset->index_count; i += 3) good += (uint32_t)triangle_ok(asset->positions, asset->indices + i);
    if (good == 0) {
        rtcReleaseDevice(dev);
        return dynem__fail(ctx, DYNEM_ERROR_NO_DATA, "dynem_bake: the asset has no non-degenerate triangle");
    }
    RTCScene scene = rtcNewScene(dev);
    rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST);
    rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_HIGH);
    RTCGeometry geom = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
    float* v = rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                                       asset->vertex_count);
    uint32_t* idx = rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), good);
    if (!v || !idx) {
        rtcReleaseGeometry(geom);
        rtcReleaseScene(scene);
        rtcReleaseDevice(dev);
        return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_bake: Embree buffers");
    }
    for (uint32_t i = 0; i < asset->vertex_count; ++i)
        for (int k = 0; k < 3; ++k) {
            float x = asset->positions[3 * (size_t)i + k];
            v[3 * (size_t)i + k] = isfinite(x) ? x : 0.0f; /* unused by any kept triangle */
        }
    uint32_t* tris = malloc(sizeof(uint32_t) * 3 * (size_t)good);
    uint32_t* src = malloc(sizeof(uint32_t) * (size_t)good);
    if (!tris || !src) {
        free(tris), free(src);
        rtcReleaseGeometry(geom), rtcReleaseScene(scene), rtcReleaseDevice(dev);
        return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_bake: triangles");
    }
    uint32_t w = 0;
    for (uint32_t i = 0; i + 2 < asset->index_count; i += 3)
        if (triangle_ok(asset->positions, asset->indices + i)) {
            memcpy(idx + 3 * (size_t)w, asset->indices + i, 12);
            memcpy(tris + 3 * (size_t)w, asset->indices + i, 12);
            src[w++] = i / 3;
        }
    rtcCommitGeometry(geom);
    rtcAttachGeometry(scene, geom);
    rtcReleaseGeometry(geom);
    rtcCommitScene(scene);
    /* an allocation that failed inside Embree (no scene, a BVH build out of memory) is a
     * device error, not a crash: tracing that scene would give wrong transfer */
    enum RTCError e = rtcGetDeviceError(dev);
    if (!scene || e != RTC_ERROR_NONE) {
        free(tris), free(src);
        if (scene) rtcReleaseScene(scene);
        rtcReleaseDevice(dev);
        return dynem__fail(ctx, !scene || e == RTC_ERROR_OUT_OF_MEMORY ? DYNEM_ERROR_OUT_OF_MEMORY : DYNEM_ERROR_INTERNAL,
                           "dynem_bake: Embree scene build failed (error %d)", (int)e);
    }
    *tris_out = tris;
    *src_out = src;
    *count_out = good;
    *out_dev = dev;
    *out_scene = scene;
    return DYNEM_OK;
}

static dynem_status fill_defaults(dynem_context* ctx, const dynem_bake_desc* in, dynem_bake_desc* d)
{
    dynem_status st = dynem__read_desc(ctx, d, sizeof *d, in, "dynem_bake_desc");
    if (st) return st;
    if (!d->bands) d->bands = 5;
    if (!d->rays) d->rays = 1024;
    if (!d->plane_resolution) d->plane_resolution = 32;
    if (d->plane_margin == 0) d->plane_margin = 0.5f;
    if (d->tolerance == 0) d->tolerance = 0.005f;
    if (d->albedo[0] == 0 && d->albedo[1] == 0 && d->albedo[2] == 0) d->albedo[0] = d->albedo[1] = d->albedo[2] = 0.8f;
    long cores = sysconf(_SC_NPROCESSORS_ONLN);
    if (!d->threads) d->threads = cores > 0 ? (int)cores : 1;
    if (d->bands < 1 || d->bands > DYNEM_BAKE_MAX_BANDS)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_bake: bands %d outside [1, %d]", d->bands,
                           DYNEM_BAKE_MAX_BANDS);
    if (d->rays < 1 || d->rays > (1 << 24))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_bake: rays %d outside [1, 2^24]", d->rays);
    if (d->bounces < 0 || d->bounces > 16)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_bake: bounces %d outside [0, 16]", d->bounces);
    for (int c = 0; c < 3; ++c)
        if (!isfinite(d->albedo[c]) || d->albedo[c] < 0 || d->albedo[c] > 1)
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_bake: albedo outside [0, 1]");
    if (d->plane_resolution > 4096)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_bake: plane resolution %d > 4096", d->plane_resolution);
    if (!isfinite(d->plane_margin) || d->plane_margin < 0 || d->plane_margin > 100)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_bake: plane margin outside [0, 100]");
    if (!isfinite(d->tolerance) || d->tolerance <= 0)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_bake: tolerance must be > 0");
    if (d->threads < 1 || d->threads > 1024)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_bake: threads %d outside [1, 1024]", d->threads);
    if ((unsigned)d->sampling > DYNEM_BAKE_SAMPLING_UNIFORM || (unsigned)d->estimator > DYNEM_BAKE_ESTIMATOR_PLAIN)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_bake: unknown sampling or estimator");
    return DYNEM_OK;
}

/* lo, hi: the checked bounds (finite_bounds), so the plane's coordinates stay within
 * (1 + 2 · 100 margin) × DYNEM_BAKE_MAX_COORDINATE. */
static int make_plane(dynem_bake_result* r, const float lo[3], const float hi[3], const dynem_bake_desc* d)
{
    int res = d->plane_resolution;
    float ext[3], margin;
    for (int k = 0; k < 3; ++k) ext[k] = hi[k] - lo[k];
    margin = d->plane_margin * fmaxf(ext[0], fmaxf(ext[1], ext[2]));
    float x0 = lo[0] - margin, x1 = hi[0] + margin;
    float z0 = lo[2] - margin, z1 = hi[2] + margin;
    uint32_t side = (uint32_t)res + 1;
    r->plane_resolution = res;
    r->plane_vertex_count = side * side;
    r->plane_index_count = (uint32_t)res * res * 6;
    r->plane_positions = malloc(sizeof(float) * 3 * r->plane_vertex_count);
    r->plane_indices = malloc(sizeof(uint32_t) * r->plane_index_count);
    r->plane_transfer_with = calloc((size_t)r->plane_vertex_count * r->coeffs, sizeof(float));
    r->plane_transfer_without = calloc((size_t)r->plane_vertex_count * r->coeffs, sizeof(float));
    if (!r->plane_positions || !r->plane_indices || !r->plane_transfer_with || !r->plane_transfer_without) return 0;
    for (uint32_t j = 0; j < side; ++j)
        for (uint32_t i = 0; i < side; ++i) {
            float* p = r->plane_positions + 3 * (size_t)(j * side + i);
            p[0] = x0 + (x1 - x0) * i / res;
            p[1] = lo[1];
            p[2] = z0 + (z1 - z0) * j / res;
        }
    uint32_t* t = r->plane_indices;
    for (uint32_t j = 0; j < (uint32_t)res; ++j)
        for (uint32_t i = 0; i < (uint32_t)res; ++i) {
            uint32_t v00 = j * side + i, v10 = v00 + 1, v01 = v00 + side, v11 = v01 + 1;
            /* counter-clockwise seen from +Y */
            *t++ = v00, *t++ = v01, *t++ = v10;
            *t++ = v10, *t++ = v01, *t++ = v11;
        }
    float up[3] = {0, 1, 0};
    float free_up[DYNEM_BAKE_MAX_BANDS * DYNEM_BAKE_MAX_BANDS];
    dynem_bake_free_transfer(r->bands, up, free_up);
    for (uint32_t i = 0; i < r->plane_vertex_count; ++i)
        memcpy(r->plane_transfer_without + (size_t)i * r->coeffs, free_up, sizeof(float) * r->coeffs);
    return 1;
}

/* ---- interreflection (Sloan, Kautz & Snyder 2002, §5) ----------------------------------
 * Bounce b: T_b(p) = (1/π) ∫ (1 − V) max(n·ω, 0) ρ(q) T_{b−1}(q) dω, q = the first hit along
 * ω (front side only), T_{b−1}(q) interpolated from the hit triangle's vertices; the total
 * is Σ_b T_b. ρ = desc.albedo × the primitive's base colour factor (textures ignored), per
 * channel when coloured. */
typedef struct bounce_job {
    const bake_job* base;
    uint32_t count;
    const float *upos, *unrm;   /* unique vertices */
    const float* ueps;          /* their ray offsets */
    const uint32_t* tris;       /* kept triangles (asset vertex indices) */
    const float* tri_albedo;    /* [tri][3] */
    const uint32_t* unique_of;  /* asset vertex -> unique index */
    const float* vnormals;      /* asset normals */
    const float* prev;          /* [unique][channels][coeffs] */
    float* next;
    int channels, bounce;
    atomic_uint next_i;
    atomic_uint_fast64_t traced;
} bounce_job;

static void bounce_target(bounce_job* j, struct RTCIntersectContext* ctx, uint32_t i)
{
    const bake_job* job = j->base;
    const int coeffs = job->coeffs, stride = coeffs * j->channels, rays = job->rays;
    const int uniform = job->desc.sampling == DYNEM_BAKE_SAMPLING_UNIFORM;
    float* out = j->next + (size_t)i * stride;
    memset(out, 0, sizeof(float) * stride);
    const float *p = j->upos + 3 * (size_t)i, *nf = j->unrm + 3 * (size_t)i;
    double n[3] = {nf[0], nf[1], nf[2]}, len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (!isfinite(len) || len < 1e-6 || !isfinite(p[0] + p[1] + p[2])) return;
    for (int k = 0; k < 3; ++k) n[k] /= len;
    double t[3], b[3];
    onb(n, t, b);
    uint32_t s1, s2;
    dynem__bake_scramble(job->desc.seed ^ (0x9E3779B97F4A7C15ull * (uint64_t)j->bounce), i, &s1, &s2);
    const float eps = j->ueps[i];
    float o[3];
    for (int k = 0; k < 3; ++k) o[k] = p[k] + (float)n[k] * eps;
    double acc[3 * DYNEM_BAKE_MAX_BANDS * DYNEM_BAKE_MAX_BANDS] = {0};
    struct RTCRayHit16 rh __attribute__((aligned(64)));
    int valid[16] __attribute__((aligned(64)));
    float dirs[16][3], weight[16];
    uint64_t traced = 0;
    for (int base = 0; base < rays; base += 16) {
        int lanes = rays - base < 16 ? rays - base : 16;
        dynem__bake_directions(n, t, b, s1, s2, uniform, (uint32_t)base, (uint32_t)lanes, dirs, weight);
        for (int k = 0; k < 16; ++k) {
            valid[k] = k < lanes ? -1 : 0;
            const float* d = dirs[k < lanes ? k : 0];
            rh.ray.org_x[k] = o[0], rh.ray.org_y[k] = o[1], rh.ray.org_z[k] = o[2];
            rh.ray.dir_x[k] = d[0], rh.ray.dir_y[k] = d[1], rh.ray.dir_z[k] = d[2];
            rh.ray.tnear[k] = eps, rh.ray.tfar[k] = INFINITY;
            rh.ray.time[k] = 0, rh.ray.mask[k] = 0xFFFFFFFFu, rh.ray.id[k] = (unsigned)k, rh.ray.flags[k] = 0;
            rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID, rh.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
        }
        rtcIntersect16(valid, job->scene, ctx, &rh);
        traced += (uint64_t)lanes;
        for (int k = 0; k < lanes; ++k) {
            if (rh.hit.geomID[k] == RTC_INVALID_GEOMETRY_ID) continue;
            uint32_t prim = rh.hit.primID[k];
            const uint32_t* tri = j->tris + 3 * (size_t)prim;
            float bary[3] = {1.0f - rh.hit.u[k] - rh.hit.v[k], rh.hit.u[k], rh.hit.v[k]};
            float facing = 0;
            for (int c = 0; c < 3; ++c)
                for (int v = 0; v < 3; ++v) facing += bary[v] * j->vnormals[3 * (size_t)tri[v] + c] * dirs[k][c];
            if (facing >= 0) continue; /* the back of a surface: no bounce light */
            for (int ch = 0; ch < j->channels; ++ch) {
                double w = weight[k] * j->tri_albedo[3 * (size_t)prim + ch];
                for (int v = 0; v < 3; ++v) {
                    const float* tv = j->prev + (size_t)j->unique_of[tri[v]] * stride + ch * coeffs;
                    double wv = w * bary[v];
                    for (int c = 0; c < coeffs; ++c) acc[ch * coeffs + c] += wv * tv[c];
                }
            }
        }
    }
    for (int c = 0; c < stride; ++c) out[c] = (float)(acc[c] / rays);
    atomic_fetch_add(&j->traced, traced);
}

static void* bounce_worker(void* arg)
{
    bounce_job* j = arg;
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    for (;;) {
        uint32_t start = atomic_fetch_add(&j->next_i, CHUNK);
        if (start >= j->count) break;
        uint32_t end = start + CHUNK < j->count ? start + CHUNK : j->count;
        for (uint32_t i = start; i < end; ++i) bounce_target(j, &ctx, i);
    }
    return NULL;
}

static dynem_status run_bounce(dynem_context* ctx, bounce_job* j, int threads)
{
    pthread_t* th = calloc((size_t)threads, sizeof *th);
    if (!th) return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_bake: threads");
    int started = 0;
    for (; started < threads; ++started)
        if (pthread_create(&th[started], NULL, bounce_worker, j) != 0) break;
    if (started == 0) bounce_worker(j); /* no thread: do it here */
    for (int i = 0; i < started; ++i) pthread_join(th[i], NULL);
    free(th);
    return DYNEM_OK;
}

/* Per kept triangle: desc.albedo × base colour factor of its primitive. Returns 1 if any
 * channel differs (coloured → RGB transfer). */
static int triangle_albedo(const dynem_asset* a, const dynem_bake_desc* d, const uint32_t* src, uint32_t ntris,
                           float* out)
{
    int coloured = 0;
    for (uint32_t t = 0; t < ntris; ++t) {
        uint32_t first = src[t] * 3;
        float f[3] = {1, 1, 1};
        for (uint32_t p = 0; p < a->primitive_count; ++p) {
            const dynem_asset_primitive* pr = &a->primitives[p];
            if (first >= pr->first_index && first < pr->first_index + pr->index_count) {
                for (int c = 0; c < 3; ++c) f[c] = pr->base_color_factor[c];
                break;
            }
        }
        for (int c = 0; c < 3; ++c) out[3 * (size_t)t + c] = fminf(1.0f, fmaxf(0.0f, d->albedo[c] * f[c]));
        coloured |= out[3 * (size_t)t] != out[3 * (size_t)t + 1] || out[3 * (size_t)t] != out[3 * (size_t)t + 2];
    }
    return coloured;
}

static int asset_coloured(const dynem_asset* a, const dynem_bake_desc* d)
{
    if (d->bounces == 0) return 0;
    if (d->albedo[0] != d->albedo[1] || d->albedo[0] != d->albedo[2]) return 1;
    for (uint32_t p = 0; p < a->primitive_count; ++p) {
        const float* f = a->primitives[p].base_color_factor;
        if (f[0] != f[1] || f[0] != f[2]) return 1;
    }
    return 0;
}

/* Runs the bounces on the unique vertices; *total gets Σ_b T_b ([unique][channels][coeffs]). */
static dynem_status interreflect(dynem_context* ctx, const bake_job* job, const dynem_asset* a, const float* upos,
                                 const float* unrm, uint32_t unique, const float* direct, const uint32_t* unique_of,
                                 const uint32_t* tris, const uint32_t* src, uint32_t ntris, int channels, float* total,
                                 uint64_t* traced)
{
    const int coeffs = job->coeffs, stride = coeffs * channels;
    size_t n = (size_t)unique * stride;
    float* prev = malloc(sizeof(float) * n);
    float* next = malloc(sizeof(float) * n);
    float* alb = malloc(sizeof(float) * 3 * (size_t)ntris);
    if (!prev || !next || !alb) {
        free(prev), free(next), free(alb);
        return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_bake: bounce buffers");
    }
    triangle_albedo(a, &job->desc, src, ntris, alb);
    for (uint32_t i = 0; i < unique; ++i)
        for (int ch = 0; ch < channels; ++ch)
            memcpy(prev + (size_t)i * stride + ch * coeffs, direct + (size_t)i * coeffs, sizeof(float) * coeffs);
    memcpy(total, prev, sizeof(float) * n);
    dynem_status st = DYNEM_OK;
    for (int bounce = 1; bounce <= job->desc.bounces && !st; ++bounce) {
        bounce_job bj = {.base = job, .count = unique, .upos = upos, .unrm = unrm, .ueps = job->sets[0].eps,
                         .tris = tris, .tri_albedo = alb,
                         .unique_of = unique_of, .vnormals = a->normals, .prev = prev, .next = next,
                         .channels = channels, .bounce = bounce};
        atomic_init(&bj.next_i, 0);
        atomic_init(&bj.traced, 0);
        st = run_bounce(ctx, &bj, job->desc.threads);
        *traced += atomic_load(&bj.traced);
        for (size_t k = 0; k < n; ++k) total[k] += next[k];
        float* swap = prev;
        prev = next, next = swap;
    }
    free(prev), free(next), free(alb);
    return st;
}

/* ---------------------------------------------------------------- live results */
/* The writer reads a result's arrays by its sizes, so it must not trust a result whose
 * sizes a caller changed, a copy, or a freed one: every result dynem_bake hands out is
 * recorded here, as made, until dynem_bake_result_free. */
typedef struct live_result {
    const dynem_bake_result* at;
    dynem_bake_result made;
} live_result;

static pthread_mutex_t live_lock = PTHREAD_MUTEX_INITIALIZER;
static live_result* live;
static size_t live_count, live_capacity;

static int record_live_result(const dynem_bake_result* r)
{
    pthread_mutex_lock(&live_lock);
    int ok = 1;
    if (live_count == live_capacity) {
        size_t cap = live_capacity ? 2 * live_capacity : 16;
        live_result* grown = realloc(live, cap * sizeof *grown);
        if (grown) live = grown, live_capacity = cap;
        else ok = 0;
    }
    if (ok) live[live_count++] = (live_result){r, *r};
    pthread_mutex_unlock(&live_lock);
    return ok;
}

static void forget_live_result(const dynem_bake_result* r)
{
    pthread_mutex_lock(&live_lock);
    for (size_t i = 0; i < live_count; ++i)
        if (live[i].at == r) {
            live[i] = live[--live_count];
            break;
        }
    if (live_count == 0) free(live), live = NULL, live_capacity = 0;
    pthread_mutex_unlock(&live_lock);
}

static const char* changed_field(const dynem_bake_result* r, const dynem_bake_result* m)
{
#define DYNEM_SAME(field) if (memcmp(&r->field, &m->field, sizeof r->field)) return #field
    DYNEM_SAME(bands); DYNEM_SAME(coeffs); DYNEM_SAME(colour_channels); DYNEM_SAME(vertex_count);
    DYNEM_SAME(transfer); DYNEM_SAME(plane_resolution); DYNEM_SAME(plane_vertex_count);
    DYNEM_SAME(plane_index_count); DYNEM_SAME(plane_positions); DYNEM_SAME(plane_indices);
    DYNEM_SAME(plane_transfer_with); DYNEM_SAME(plane_transfer_without); DYNEM_SAME(desc.bands);
    DYNEM_SAME(desc.bounces);
#undef DYNEM_SAME
    return NULL;
}

const char* dynem__bake_result_problem(const dynem_bake_result* r)
{
    static _Thread_local char message[96];
    const char* problem = "not a result of dynem_bake (a copy, or already freed)";
    pthread_mutex_lock(&live_lock);
    for (size_t i = 0; i < live_count; ++i)
        if (live[i].at == r) {
            const char* field = changed_field(r, &live[i].made);
            if (field) snprintf(message, sizeof message, "its %s was changed after dynem_bake", field);
            problem = field ? message : NULL;
            break;
        }
    pthread_mutex_unlock(&live_lock);
    return problem;
}

void dynem_bake_result_free(dynem_bake_result* r)
{
    if (!r) return;
    forget_live_result(r);
    free(r->transfer);
    free(r->plane_positions);
    free(r->plane_indices);
    free(r->plane_transfer_with);
    free(r->plane_transfer_without);
    free(r);
}

static double now_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* Runs the job on desc.threads threads; the caller's thread reports progress. */
static dynem_status run_job(dynem_context* ctx, bake_job* job)
{
    int nt = job->desc.threads;
    pthread_t* th = calloc((size_t)nt, sizeof *th);
    if (!th) return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_bake: threads");
    int started = 0;
    for (; started < nt; ++started)
        if (pthread_create(&th[started], NULL, worker, job) != 0) break;
    if (started == 0) {
        free(th);
        return dynem__fail(ctx, DYNEM_ERROR_INTERNAL, "dynem_bake: cannot start a thread");
    }
    uint64_t total = (uint64_t)job->total_targets * job->rays;
    /* poll every 5 ms (short bakes end promptly), report every 100 ms */
    for (int tick = 0; atomic_load(&job->finished_threads) < started; ++tick) {
        struct timespec ts = {0, 5 * 1000 * 1000};
        if (job->desc.progress && tick % 20 == 0 &&
            job->desc.progress(atomic_load(&job->rays_done), total, job->desc.progress_user_data))
            atomic_store(&job->cancel, 1);
        nanosleep(&ts, NULL);
    }
    for (int i = 0; i < started; ++i) pthread_join(th[i], NULL);
    free(th);
    if (atomic_load(&job->cancel)) return dynem__fail(ctx, DYNEM_ERROR_STATE, "dynem_bake: cancelled");
    if (job->desc.progress) job->desc.progress(total, total, job->desc.progress_user_data);
    return DYNEM_OK;
}

/* Vertices with the same position and normal get the same transfer (computed once):
 * saves rays and keeps UV seams seamless. Returns the representative of each vertex. */
static uint32_t* unique_vertices(const dynem_asset* a, uint32_t* out_unique)
{
    uint32_t n = a->vertex_count, cap = 16;
    while (cap < 2 * n) cap *= 2;
    uint32_t* table = malloc(sizeof(uint32_t) * cap);
    uint32_t* rep = malloc(sizeof(uint32_t) * (n ? n : 1));
    if (!table || !rep) {
        free(table), free(rep);
        return NULL;
    }
    memset(table, 0xFF, sizeof(uint32_t) * cap);
    uint32_t unique = 0;
    for (uint32_t i = 0; i < n; ++i) {
        uint32_t key[6];
        memcpy(key, a->positions + 3 * (size_t)i, 12);
        memcpy(key + 3, a->normals + 3 * (size_t)i, 12);
        uint64_t h = 0;
        for (int k = 0; k < 6; ++k) h = splitmix64(h ^ key[k]);
        uint32_t slot = (uint32_t)h & (cap - 1);
        for (;;) {
            uint32_t j = table[slot];
            if (j == UINT32_MAX) {
                table[slot] = i, rep[i] = i, unique++;
                break;
            }
            if (!memcmp(a->positions + 3 * (size_t)j, key, 12) && !memcmp(a->normals + 3 * (size_t)j, key + 3, 12)) {
                rep[i] = j;
                break;
            }
            slot = (slot + 1) & (cap - 1);
        }
    }
    free(table);
    *out_unique = unique;
    return rep;
}

/* dynem_asset's fields are public: a hand-built asset is checked before anything reads
 * through its indices (the loaders' assets pass by construction). */
static dynem_status validate_asset(dynem_context* ctx, const dynem_asset* a)
{
    if (!a->positions || !a->normals || !a->indices)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_bake: asset has NULL positions, normals or indices");
    if (a->index_count % 3)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_bake: index_count %u is not a multiple of 3",
                           a->index_count);
    /* the vertex hash table has 2·vertex_count slots (power of two), the results
     * vertex_count · bands² · 3 floats */
    int too_many = a->vertex_count > (UINT32_MAX >> 2);
#if SIZE_MAX < UINT64_MAX
    too_many |= (uint64_t)a->vertex_count * sizeof(float) * 3 * DYNEM_BAKE_MAX_BANDS * DYNEM_BAKE_MAX_BANDS > SIZE_MAX;
#endif
    if (too_many)
        return dynem__fail(ctx, DYNEM_ERROR_OVERFLOW, "dynem_bake: vertex_count %u too large", a->vertex_count);
    if (a->primitive_count && !a->primitives)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_bake: primitive_count %u with NULL primitives",
                           a->primitive_count);
    for (uint32_t i = 0; i < a->index_count; ++i)
        if (a->indices[i] >= a->vertex_count)
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT,
                               "dynem_bake: indices[%u] = %u out of range (vertex_count %u)", i, a->indices[i],
                               a->vertex_count);
    return DYNEM_OK;
}

/* ---- coordinate range, ray offsets and the result check ------------------------------ */
/* Checks every finite coordinate against DYNEM_BAKE_MAX_COORDINATE and returns the bounds
 * of the finite vertices (as the importer computes them: a hand-built asset's public
 * bounds are not trusted, the plane and the ray offsets are derived from these). */
static dynem_status finite_bounds(dynem_context* ctx, const dynem_asset* a, float lo[3], float hi[3])
{
    for (int k = 0; k < 3; ++k) lo[k] = INFINITY, hi[k] = -INFINITY;
    for (uint32_t i = 0; i < a->vertex_count; ++i) {
        const float* q = a->positions + 3 * (size_t)i;
        for (int k = 0; k < 3; ++k)
            if (isfinite(q[k]) && fabsf(q[k]) > DYNEM_BAKE_MAX_COORDINATE)
                return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT,
                                   "dynem_bake: vertex %u at %c = %g is outside the bake's coordinate range ±%g", i,
                                   "xyz"[k], q[k], DYNEM_BAKE_MAX_COORDINATE);
        if (!isfinite(q[0]) || !isfinite(q[1]) || !isfinite(q[2])) continue;
        for (int k = 0; k < 3; ++k) lo[k] = fminf(lo[k], q[k]), hi[k] = fmaxf(hi[k], q[k]);
    }
    for (int k = 0; k < 3; ++k)
        if (!(lo[k] <= hi[k])) lo[k] = hi[k] = 0; /* no finite vertex */
    return DYNEM_OK;
}

/* The ray offset (origin push along n, and tnear) of a target at p whose own triangles'
 * longest edge is `edge`: above the float error of hitting those triangles, which grows
 * with the coordinates' magnitude (4e-6 |p|, ~67 ulp) and with the triangles' size. */
static float ray_offset(const float p[3], float edge)
{
    float m = fmaxf(fabsf(p[0]), fmaxf(fabsf(p[1]), fabsf(p[2])));
    return 1e-5f * edge + 4e-6f * (isfinite(m) ? m : 0.0f);
}

/* Longest kept edge at each unique vertex (0 where no kept triangle touches it). */
static float* longest_edges(const dynem_asset* a, const uint32_t* tris, uint32_t ntris, const uint32_t* unique_of,
                            uint32_t unique)
{
    float* edge = calloc(unique ? unique : 1, sizeof *edge);
    if (!edge) return NULL;
    for (uint32_t t = 0; t < ntris; ++t)
        for (int c = 0; c < 3; ++c) {
            uint32_t v0 = tris[3 * (size_t)t + c], v1 = tris[3 * (size_t)t + (c + 1) % 3];
            const float *p0 = a->positions + 3 * (size_t)v0, *p1 = a->positions + 3 * (size_t)v1;
            double dx = (double)p1[0] - p0[0], dy = (double)p1[1] - p0[1], dz = (double)p1[2] - p0[2];
            float len = (float)sqrt(dx * dx + dy * dy + dz * dz);
            edge[unique_of[v0]] = fmaxf(edge[unique_of[v0]], len);
            edge[unique_of[v1]] = fmaxf(edge[unique_of[v1]], len);
        }
    return edge;
}

/* A vertex so far from the origin, for its edge lengths, that its ray offset exceeds a
 * tenth of its longest edge is "coarse": its rays start off its own neighbourhood and
 * see little of its occlusion (float positions there are ~1e-6 of |p| apart). Baking
 * an asset made mostly of such vertices would silently give an unshadowed result. */
#define COARSE_OFFSET_FRACTION 0.1f

/* Offsets of the unique vertices (into eps_out) and how many are coarse; fails if more
 * than half are. */
static dynem_status vertex_offsets(dynem_context* ctx, const dynem_asset* a, const float* upos, uint32_t unique,
                                   const uint32_t* tris, uint32_t ntris, const uint32_t* unique_of, float* eps_out,
                                   uint32_t* coarse_out)
{
    float* edge = longest_edges(a, tris, ntris, unique_of, unique);
    if (!edge) return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_bake: edge lengths");
    uint32_t used = 0, coarse = 0, first = 0;
    for (uint32_t u = 0; u < unique; ++u) {
        eps_out[u] = ray_offset(upos + 3 * (size_t)u, edge[u]);
        if (edge[u] == 0) continue;
        used++;
        if (eps_out[u] > COARSE_OFFSET_FRACTION * edge[u] && !coarse++) first = u;
    }
    const float* p = upos + 3 * (size_t)first;
    float e = edge[first];
    free(edge);
    *coarse_out = coarse;
    if (coarse == 0) return DYNEM_OK;
    if (coarse > used / 2)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT,
                           "dynem_bake: %u of %u vertices (e.g. at (%g, %g, %g), longest edge %g) lie more than %g "
                           "edge lengths from the origin, where float positions are too coarse to bake: move the "
                           "asset near the origin",
                           coarse, used, p[0], p[1], p[2], e, COARSE_OFFSET_FRACTION / 4e-6f);
    dynem__logf(ctx, DYNEM_LOG_WARN,
                "dynem_bake: %u of %u vertices (e.g. at (%g, %g, %g), longest edge %g) lie more than %g edge lengths "
                "from the origin, where float positions are too coarse: they will look less occluded",
                coarse, used, p[0], p[1], p[2], e, COARSE_OFFSET_FRACTION / 4e-6f);
    return DYNEM_OK;
}

/* Offsets of the plane's vertices: their own triangles are the grid cells. */
static void plane_offsets(const dynem_bake_result* r, float* eps_out)
{
    const float* p = r->plane_positions;
    float dx = p[3 * (size_t)r->plane_vertex_count - 3] - p[0], dz = p[3 * (size_t)r->plane_vertex_count - 1] - p[2];
    float cell = sqrtf(dx * dx + dz * dz) / (float)r->plane_resolution;
    for (uint32_t i = 0; i < r->plane_vertex_count; ++i) eps_out[i] = ray_offset(p + 3 * (size_t)i, cell);
}

static int all_finite(const float* v, size_t n)
{
    for (size_t i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* The inputs are checked, so a non-finite number here is a bug: never hand it on. */
static dynem_status check_result(dynem_context* ctx, const dynem_bake_result* r)
{
    size_t nv = (size_t)r->vertex_count * r->coeffs * r->colour_channels, np = (size_t)r->plane_vertex_count;
    if (!all_finite(r->transfer, nv) ||
        (np && (!all_finite(r->plane_positions, 3 * np) || !all_finite(r->plane_transfer_with, np * r->coeffs) ||
                !all_finite(r->plane_transfer_without, np * r->coeffs))))
        return dynem__fail(ctx, DYNEM_ERROR_INTERNAL, "dynem_bake: the result has a NaN or infinite value (a bug)");
    return DYNEM_OK;
}

dynem_status dynem_bake(dynem_context* ctx, const dynem_asset* asset, const dynem_bake_desc* desc_in,
                        dynem_bake_result** out)
{
    if (!asset || !out) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "dynem_bake: NULL asset or out");
    if (asset->vertex_count == 0 || asset->index_count < 3)
        return dynem__fail(ctx, DYNEM_ERROR_NO_DATA, "dynem_bake: empty asset");
    dynem_status vst = validate_asset(ctx, asset);
    if (vst) return vst;
    float lo[3], hi[3];
    if ((vst = finite_bounds(ctx, asset, lo, hi))) return vst;
    dynem_bake_desc d;
    dynem_status st = fill_defaults(ctx, desc_in, &d);
    if (st) return st;
    double t0 = now_seconds();

    dynem_bake_result* r = calloc(1, sizeof *r);
    if (!r) return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_bake: result");
    r->bands = d.bands, r->coeffs = d.bands * d.bands, r->colour_channels = asset_coloured(asset, &d) ? 3 : 1;
    r->vertex_count = asset->vertex_count;
    r->desc = d;
    r->transfer = calloc((size_t)asset->vertex_count * r->coeffs * r->colour_channels, sizeof(float));
    uint32_t *tris = NULL, *src = NULL, ntris = 0;
    float* total = NULL;
    uint32_t unique = 0;
    uint32_t* rep = unique_vertices(asset, &unique);
    size_t un = unique ? unique : 1;
    float *upos = malloc(sizeof(float) * 3 * un), *unrm = malloc(sizeof(float) * 3 * un), *ueps = malloc(sizeof(float) * un);
    float* uout = malloc(sizeof(float) * r->coeffs * un);
    uint32_t* where = malloc(sizeof(uint32_t) * asset->vertex_count); /* vertex -> unique index */
    float *plane_normals = NULL, *plane_eps = NULL;
    RTCDevice dev = NULL;
    RTCScene scene = NULL;
    bake_job* job = NULL;
    if (!r->transfer || !rep || !upos || !unrm || !ueps || !uout || !where ||
        (d.plane_resolution > 0 && !make_plane(r, lo, hi, &d))) {
        st = dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_bake: %u vertices", asset->vertex_count);
        goto done;
    }
    uint32_t u = 0;
    for (uint32_t i = 0; i < asset->vertex_count; ++i)
        if (rep[i] == i) { /* a representative */
            memcpy(upos + 3 * (size_t)u, asset->positions + 3 * (size_t)i, 12);
            memcpy(unrm + 3 * (size_t)u, asset->normals + 3 * (size_t)i, 12);
            where[i] = u++;
        }
    for (uint32_t i = 0; i < asset->vertex_count; ++i) where[i] = where[rep[i]];
    if ((st = build_scene(ctx, asset, &dev, &scene, &tris, &src, &ntris))) goto done;
    if ((st = vertex_offsets(ctx, asset, upos, unique, tris, ntris, where, ueps, &r->stats.coarse_vertices))) goto done;
    target_set sets[2];
    int nsets = 0;
    sets[nsets++] = (target_set){unique, upos, unrm, ueps, uout, 0};
    if (r->plane_resolution > 0) {
        plane_normals = malloc(sizeof(float) * 3 * r->plane_vertex_count);
        plane_eps = malloc(sizeof(float) * r->plane_vertex_count);
        if (!plane_normals || !plane_eps) {
            st = dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_bake: plane");
            goto done;
        }
        for (uint32_t i = 0; i < r->plane_vertex_count; ++i)
            plane_normals[3 * i] = 0, plane_normals[3 * i + 1] = 1, plane_normals[3 * i + 2] = 0;
        plane_offsets(r, plane_eps);
        sets[nsets++] = (target_set){r->plane_vertex_count, r->plane_positions, plane_normals, plane_eps,
                                     r->plane_transfer_with, 0x80000000u};
    }

    job = calloc(1, sizeof *job);
    if (!job) {
        st = dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_bake: job");
        goto done;
    }
    job->scene = scene;
    job->bands = d.bands, job->coeffs = r->coeffs, job->rays = d.rays, job->desc = d;
    /* the escape test's box: the bounds plus a rounding margin (a wider box only skips fewer rays) */
    double diag = 0, maxabs = 0;
    for (int k = 0; k < 3; ++k) {
        diag += ((double)hi[k] - lo[k]) * ((double)hi[k] - lo[k]);
        maxabs = fmax(maxabs, fmax(fabs(lo[k]), fabs(hi[k])));
    }
    float margin = (float)(1e-5 * sqrt(diag) + 4e-6 * maxabs);
    for (int k = 0; k < 3; ++k) job->lo[k] = lo[k] - margin, job->hi[k] = hi[k] + margin;
    job->sets = sets, job->set_count = nsets;
    for (int s = 0; s < nsets; ++s) job->total_targets += sets[s].count;
    st = run_job(ctx, job);
    r->stats.rays_traced = atomic_load(&job->traced);
    r->stats.rays_skipped = atomic_load(&job->skipped);
    r->stats.rays_occluded = atomic_load(&job->occluded);
    r->stats.rays_saved = atomic_load(&job->saved);
    r->stats.threads = d.threads;
    const float* final = uout;
    if (!st && d.bounces > 0) {
        total = malloc(sizeof(float) * (size_t)unique * r->coeffs * r->colour_channels);
        if (!total) st = dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_bake: bounces");
        uint64_t traced = 0;
        if (!st)
            st = interreflect(ctx, job, asset, upos, unrm, unique, uout, where, tris, src, ntris, r->colour_channels,
                              total, &traced);
        r->stats.rays_traced += traced;
        final = total;
    }
    if (st) goto done;
    /* scatter representatives to all vertices */
    size_t stride = (size_t)r->coeffs * r->colour_channels;
    for (uint32_t i = 0; i < asset->vertex_count; ++i)
        memcpy(r->transfer + (size_t)i * stride, final + (size_t)where[i] * stride, sizeof(float) * stride);
    st = check_result(ctx, r);
    r->stats.seconds = now_seconds() - t0;

done:
    free(job);
    if (scene) rtcReleaseScene(scene);
    if (dev) rtcReleaseDevice(dev);
    free(rep), free(upos), free(unrm), free(ueps), free(uout), free(plane_normals), free(plane_eps), free(tris),
        free(src), free(where), free(total);
    if (!st && !record_live_result(r)) st = dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "dynem_bake: result record");
    if (st) {
        dynem_bake_result_free(r);
        return st;
    }
    *out = r;
    return DYNEM_OK;
}
