/*
 * dynem/bake.h — offline SH visibility transfer (Sloan, Kautz & Snyder 2002) per vertex
 * of an imported asset (dynem/asset.h), plus a shadow plane, written back into glTF.
 * Offline: run it at build time or in a tool, not in the app (it needs Embree; see BUILDS).
 *
 * USE
 *   1. dynem_asset_load(ctx, "model.glb", NULL, &asset);                   (asset.h)
 *   2. dynem_bake(ctx, asset, &(dynem_bake_desc){.bands = 5, .rays = 1024}, &result);
 *   3. dynem_bake_write_glb(ctx, asset, result, "model.baked.glb");
 *      (or dynem_bake_write_glb_ex with {.quantize = 1} or {.draco = 1} for smaller files)
 *   4. dynem_bake_result_free(result); dynem_asset_free(asset);
 *   At run time, dynem_render_asset_load (render.h) reads the baked file.
 * Estimators, sampling, the size/accuracy of each output format: docs/BAKE.md.
 *
 * Transfer, in object space (SH convention of docs/ARCHITECTURE.md):
 *     T_lm(p) = (1/π) ∫ V(p, ω) max(n·ω, 0) Y_lm(ω) dω
 * so that outgoing radiance = albedo · Σ T_lm L_lm; an unoccluded vertex in a uniform
 * environment of radiance 1 gives exactly albedo. Visibility V by Embree 3 occlusion
 * packets from the vertex, directions from a per-vertex scrambled 2D Sobol sequence
 * mapped cosine-weighted (default) or uniformly onto the hemisphere around n.
 *
 * Default estimator ("complement"): T = T_free(n) − (1/N) Σ_occluded Y(ω_i), where
 * T_free(n) is the closed-form projected clamped cosine: an unoccluded vertex is exact,
 * noise comes only from occluded directions. Rays that leave the mesh's bounding box
 * without entering it are known to escape and are not traced.
 *
 * Shadow plane: a grid on y = the lowest point of the asset, footprint = the bounding
 * box's xz extent plus a margin; at each grid vertex transfer with the object present
 * (`transfer_with`) and absent (`transfer_without`, closed form), normal +Y. A renderer
 * sets alpha = 1 − E_with / E_without, E = Σ T_lm L_lm.
 *
 * Determinism: every vertex is computed independently from (seed, vertex index), so the
 * result (and the written file) is byte-identical for any thread count.
 *
 * BUILDS: the baker is compiled with the CMake option DYNEM_WITH_BAKE (ON by default).
 * A runtime build (-DDYNEM_WITH_BAKE=OFF: what an app ships, without Embree, the glTF
 * writer and the Draco encoder) keeps every function of this header, so a host links
 * against either: there dynem_bake, dynem_bake_write_glb and dynem_bake_write_glb_ex
 * return DYNEM_ERROR_UNSUPPORTED ("this build has no baker: configure with
 * -DDYNEM_WITH_BAKE=ON") and write nothing (*out included), dynem_bake_result_free does
 * nothing, and dynem_bake_free_transfer (closed form) works as in a full build. Baked
 * files load in both builds (dynem_asset_load, dynem_render_asset_load).
 *
 * CONTRACT: dynem_bake() returns a new result or a status + message; the asset is
 * only read, and checked first (its fields are public): NULL arrays, index_count not a
 * multiple of 3 or an index >= vertex_count give DYNEM_ERROR_INVALID_ARGUMENT,
 * vertex_count > 2^30 DYNEM_ERROR_OVERFLOW. Threads: dynem_bake starts desc.threads
 * worker threads (0 = all cores) and joins them before it returns. The progress
 * callback runs on the calling thread (~10 times a second) and returning non-zero from
 * it cancels the bake (DYNEM_ERROR_STATE).
 *
 * COORDINATES: every finite position coordinate must lie within ±DYNEM_BAKE_MAX_COORDINATE
 * (else DYNEM_ERROR_INVALID_ARGUMENT naming the vertex), which keeps every ray and plane
 * vertex inside Embree's valid range (|origin| ≤ 1.844e18). Vertices with a NaN or
 * infinite coordinate are ignored (transfer 0, no triangle through them). Each vertex's
 * rays start at an offset of 1e-5 × its longest edge + 4e-6 × its largest |coordinate|
 * along its normal, and ignore hits nearer than that: float positions far from the origin
 * are coarse, and a vertex whose offset exceeds a tenth of its longest edge (|coordinate|
 * above ~25 000 edge lengths) sees too little of its neighbourhood's occlusion. A warning
 * names such vertices (and stats.coarse_vertices counts them); if they are more than
 * half of the vertices that have triangles, the bake fails (DYNEM_ERROR_INVALID_ARGUMENT)
 * instead of returning an unshadowed result: centre the asset near the origin. The
 * shadow plane's and the rays' extents come from the positions, not from the asset's
 * bounds fields. A result never holds a NaN or infinite value.
 *
 * LIMITS: vertex_count ≤ 2^30 (above: DYNEM_ERROR_OVERFLOW before any allocation; the
 * result holds bands² floats per vertex, 256 bytes at 8 bands), bands ≤
 * DYNEM_BAKE_MAX_BANDS, coordinates above; written files: dynem/asset.h's LIMITS. An
 * allocation that fails inside Embree's BVH build is reported by Embree as an unknown
 * error: DYNEM_ERROR_INTERNAL (an out-of-memory Embree names: DYNEM_ERROR_OUT_OF_MEMORY).
 */
#ifndef DYNEM_BAKE_H
#define DYNEM_BAKE_H

#include "dynem/asset.h"

#ifdef __cplusplus
extern "C" {
#endif

#define DYNEM_BAKE_FORMAT_VERSION 1
#define DYNEM_BAKE_MAX_BANDS 8
/* Largest |coordinate| of a finite vertex position the bake accepts (see COORDINATES). */
#define DYNEM_BAKE_MAX_COORDINATE 1e15f

typedef enum dynem_bake_sampling {
    DYNEM_BAKE_SAMPLING_COSINE = 0, /* pdf = cos θ / π (default) */
    DYNEM_BAKE_SAMPLING_UNIFORM     /* pdf = 1 / 2π over the hemisphere */
} dynem_bake_sampling;

typedef enum dynem_bake_estimator {
    DYNEM_BAKE_ESTIMATOR_COMPLEMENT = 0, /* closed-form free transfer − occluded part (default) */
    DYNEM_BAKE_ESTIMATOR_PLAIN           /* (1/N) Σ V_i f(ω_i) / pdf: the textbook estimate */
} dynem_bake_estimator;

/* done/total in rays (approximate for the adaptive mode); return non-zero to cancel. */
typedef int (*dynem_bake_progress_fn)(uint64_t done, uint64_t total, void* user_data);

typedef struct dynem_bake_desc {
    uint32_t struct_size;     /* 0 or sizeof(dynem_bake_desc) */
    int bands;                /* 1 … 8, 0 = 5 */
    int rays;                 /* rays per vertex (max for adaptive), 0 = 1024 */
    int bounces;              /* interreflection bounces (Sloan 2002 §5), 0 = none */
    int plane_resolution;     /* quads per side of the shadow plane, 0 = 32, < 0 = no plane */
    float plane_margin;       /* margin around the footprint, × max extent; 0 = 0.5 */
    int threads;              /* 0 = all cores */
    uint64_t seed;            /* scramble seed */
    dynem_bake_sampling sampling;
    dynem_bake_estimator estimator;
    float albedo[3];          /* for bounces, times base colour; 0,0,0 = (0.8,0.8,0.8) */
    int adaptive;             /* 1: stop a vertex once its error estimate < tolerance */
    float tolerance;          /* adaptive: estimated RMS coefficient error / free T_00; 0 = 0.005 */
    dynem_bake_progress_fn progress;
    void* progress_user_data;
} dynem_bake_desc;

typedef struct dynem_bake_stats {
    uint64_t rays_traced;     /* rays handed to Embree */
    uint64_t rays_skipped;    /* rays known to escape (bounding box) */
    uint64_t rays_occluded;
    uint64_t rays_saved;      /* adaptive: rays not cast after convergence */
    double seconds;           /* wall time of dynem_bake */
    int threads;
    uint32_t coarse_vertices; /* unique vertices too far from the origin for their edges
                                 (see COORDINATES): their occlusion is underestimated */
} dynem_bake_stats;

typedef struct dynem_bake_result {
    int bands, coeffs;        /* coeffs = bands² */
    int colour_channels;      /* 1 = scalar transfer; 3 = RGB (bounces with coloured albedo) */
    uint32_t vertex_count;
    float* transfer;          /* [vertex_count][colour_channels][coeffs] */
    int plane_resolution;     /* 0 = no plane */
    uint32_t plane_vertex_count, plane_index_count;
    float* plane_positions;   /* [plane_vertex_count][3] */
    uint32_t* plane_indices;
    float* plane_transfer_with;    /* [plane_vertex_count][coeffs] */
    float* plane_transfer_without; /* [plane_vertex_count][coeffs] */
    dynem_bake_desc desc;     /* the desc with defaults filled in */
    dynem_bake_stats stats;
} dynem_bake_result;

DYNEM_API dynem_status dynem_bake(dynem_context* ctx, const dynem_asset* asset, const dynem_bake_desc* desc,
                                  dynem_bake_result** out);
DYNEM_API void dynem_bake_result_free(dynem_bake_result* result);

/* The projected clamped cosine around the unit normal n (bands² values): the transfer of
 * an unoccluded vertex, T_lm = 2 I_l Y_lm(n), I_l = ∫_0^1 x P_l(x) dx. */
DYNEM_API dynem_status dynem_bake_free_transfer(int bands, const float n[3], float* out);

/* Writes a glTF 2.0 binary: the asset's original content (buffers merged into one BIN
 * chunk, external images embedded) plus `_DYNEM_T0…` VEC4 FLOAT attributes per primitive
 * (coefficients in index order, zero-padded), the plane as node/mesh `_DYNEM_PLANE`
 * (its `_DYNEM_T*` = with the object, `_DYNEM_F*` = without) and an asset-level
 * `extras.dynem_transfer` block. result may be NULL (the mesh only, e.g. for
 * procedural meshes). Meshes instanced by several nodes are duplicated per node, since
 * transfer differs per instance.
 * The result must be one that dynem_bake made for this asset, not yet freed, with its
 * sizes and array pointers unchanged: the writer reads the arrays by those sizes, so it
 * refuses (DYNEM_ERROR_INVALID_ARGUMENT, naming the field) a result with a changed field,
 * a copy of a result, a freed result, one made for an asset with another vertex count,
 * and plane indices out of range. */
DYNEM_API dynem_status dynem_bake_write_glb(dynem_context* ctx, const dynem_asset* asset,
                                            const dynem_bake_result* result, const char* path);

typedef struct dynem_glb_write_options {
    uint32_t struct_size; /* 0 or sizeof(dynem_glb_write_options) */
    int quantize;         /* 1: transfer as VEC4 normalized SHORT × extras.quantization_scale
                             (= max |T|): error ≤ scale / 65534 per coefficient; half the
                             attribute bytes */
    /* Draco (KHR_draco_mesh_compression, required by the file): every primitive the
     * writer emits (the asset's, with their other attributes, and the plane) is
     * re-encoded by the Draco edgebreaker with indices; each attribute is quantised to
     * the given bits (0 = default; 1 … 30). Draco may reorder and merge vertices, so a
     * loader gets the per-vertex data in Draco's order (our importer does). Transfer
     * error ≤ range / (2 (2^bits − 1)) per coefficient, range = the largest per-
     * component extent of that VEC4 within the primitive: each bit fewer doubles it
     * (sizes and errors per bit count: docs/BAKE.md). Not combinable with quantize.
     * Positions must be finite; morph targets are refused. */
    int draco;
    int draco_position_bits;  /* 0 = 14 */
    int draco_normal_bits;    /* 0 = 10 (octahedral: 2 … 30) */
    int draco_texcoord_bits;  /* 0 = 12; also COLOR, TANGENT, WEIGHTS and other float attributes */
    int draco_transfer_bits;  /* 0 = 12: _DYNEM_T*, _DYNEM_TG*, _DYNEM_TB*, _DYNEM_F* */
} dynem_glb_write_options;

#define DYNEM_DRACO_MAX_BITS 30

/* dynem_bake_write_glb with options (opts may be NULL). */
DYNEM_API dynem_status dynem_bake_write_glb_ex(dynem_context* ctx, const dynem_asset* asset,
                                               const dynem_bake_result* result, const dynem_glb_write_options* opts,
                                               const char* path);

#ifdef __cplusplus
}
#endif

#endif
