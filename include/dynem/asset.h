/*
 * dynem/asset.h — glTF 2.0 / Draco asset import into flat arrays (cgltf style:
 * options struct, one result object, one free).
 *
 * Reads .gltf (external, embedded or data-URI buffers), .glb and raw Draco meshes
 * (.drc), including KHR_draco_mesh_compression and KHR_mesh_quantization. All triangle
 * primitives of the default scene's nodes are flattened into one vertex array in the
 * scene's root ("object") space: positions by the node's world matrix, normals by its
 * inverse-transpose (renormalised). Each glTF primitive *instance* (node × primitive)
 * is one dynem_asset_primitive covering a contiguous vertex range whose order is the
 * primitive's own vertex order (no welding), so per-vertex data (e.g. baked transfer)
 * maps 1:1 back onto the glTF accessors.
 *
 * USE
 *   1. dynem_asset_load(ctx, "model.glb", NULL, &asset);   (or _load_memory, _from_arrays)
 *   2. read asset->positions / normals / indices / primitives (and transfer, plane for a
 *      baked file); asset->report says what was repaired or generated;
 *   3. hand it to dynem_bake (bake.h), or let dynem_render_asset_load (render.h) do
 *      steps 1-2 for the renderer;
 *   4. dynem_asset_free(asset).
 *
 * CONTRACT
 * - dynem_asset_load*() returns DYNEM_OK and a new asset, or a status + message
 *   (dynem_last_error) and *out untouched. Never throws, never aborts on bad files.
 * - Missing normals: area-weighted smooth normals over vertices welded by position.
 * - Points/lines/strips/fans: DYNEM_ERROR_UNSUPPORTED ("mode ... not supported").
 * - Degenerate triangles (zero area, repeated index, NaN corner) stay in `indices` (so
 *   index ranges stay 1:1 with the file) but are counted in the report; consumers that
 *   trace rays skip them. NaN/Inf positions are counted and their normals set to 0.
 * - Baked files (written by dynem_bake_write_glb, dynem/bake.h) come back with their
 *   transfer (`_DYNEM_T*`) and the shadow plane (`_DYNEM_PLANE` node) filled in.
 * - Free with dynem_asset_free (NULL is a no-op). The asset is immutable after load and
 *   may be read from several threads.
 *
 * LIMITS (hostile or careless files are refused cheaply, before anything large is
 * allocated; each with a status and a message naming the file, uri or field):
 * - The file and each external resource: a regular file (directories, FIFOs and devices
 *   are DYNEM_ERROR_IO, files that report size 0, such as /proc's, DYNEM_ERROR_FORMAT;
 *   none is read) of at most DYNEM_ASSET_MAX_FILE_BYTES (DYNEM_ERROR_OVERFLOW). The whole
 *   file is held in memory and tinygltf copies its buffers: about 2-3x the file size
 *   while loading.
 * - External buffer and image uris (percent-decoded) must name a regular file inside the
 *   asset's own directory after resolving "..", "." and symlinks (realpath); absolute
 *   paths, uris with a scheme other than data:, and anything resolving outside are
 *   refused (DYNEM_ERROR_FORMAT / UNSUPPORTED). A missing image is a warning (its data
 *   is NULL); a missing buffer an error. dynem_asset_load_memory has no directory: only
 *   data: uris and the GLB chunk.
 * - JSON (a .gltf or a GLB's JSON chunk) nested deeper than DYNEM_ASSET_MAX_JSON_DEPTH
 *   arrays/objects is refused before parsing (the parsers recurse per level).
 * - Nodes: the scene's nodes must form disjoint trees, as glTF requires (a node reached
 *   twice: shared child, repeated scene root or cycle, is refused), at most
 *   DYNEM_ASSET_MAX_NODE_DEPTH levels deep; so flattening is linear in the node count.
 *   At most DYNEM_ASSET_MAX_PRIMITIVE_INSTANCES primitive instances (nodes × their
 *   mesh's primitives; one dynem_asset_primitive, 56 bytes, each, plus its vertices).
 * - Every accessor read is checked against its bufferView, buffer and the bytes the
 *   file holds. An accessor without bufferView (all zeros) may have at most
 *   DYNEM_ASSET_MAX_ZERO_ACCESSOR_COUNT elements; sparse accessors are unsupported.
 *   Vertices: at most max_vertices (about 40 bytes each in the asset, more while
 *   loading); a Draco mesh is checked against it as soon as it is decoded.
 * - Indices must be UNSIGNED_BYTE/SHORT/INT (not normalized) and < the vertex count.
 * - extras.dynem_transfer of a baked file: bands an integer 1 … DYNEM_BAKE_MAX_BANDS,
 *   colour_channels 1 or 3, quantization_scale a finite number > 0.
 * - Memory: an allocation failure anywhere in the import is DYNEM_ERROR_OUT_OF_MEMORY,
 *   except inside tinygltf's JSON parsing, where nlohmann::json (3.11) can let
 *   std::bad_alloc reach a noexcept frame, and the C++ runtime calls std::terminate
 *   (tests/test_api_misuse_alloc.c counts those points: 1 in ~100 tried).
 */
#ifndef DYNEM_ASSET_H
#define DYNEM_ASSET_H

#include "dynem/dynem.h"

#ifdef __cplusplus
extern "C" {
#endif

#define DYNEM_ASSET_MAX_FILE_BYTES 2000000000ull
#define DYNEM_ASSET_MAX_JSON_DEPTH 128 /* core glTF needs < 10; the rest is for extras */
#define DYNEM_ASSET_MAX_NODE_DEPTH 64
#define DYNEM_ASSET_MAX_PRIMITIVE_INSTANCES 262144u
#define DYNEM_ASSET_MAX_ZERO_ACCESSOR_COUNT 1048576u

typedef struct dynem_asset_options {
    uint32_t struct_size;      /* 0 or sizeof(dynem_asset_options); smaller (older) = missing fields 0 */
    int force_smooth_normals;  /* 1: ignore the file's normals and generate smooth ones */
    uint32_t max_vertices;     /* 0 = 50,000,000: larger files fail with DYNEM_ERROR_OVERFLOW */
} dynem_asset_options;

typedef struct dynem_asset_report {
    uint32_t primitives;           /* triangle primitive instances imported */
    uint32_t nodes;                /* nodes with a mesh in the scene */
    uint32_t draco_primitives;     /* primitives decoded from KHR_draco_mesh_compression */
    uint32_t quantized_accessors;  /* non-float POSITION/NORMAL/TEXCOORD accessors */
    uint32_t generated_normals;    /* primitives whose normals were generated */
    uint32_t degenerate_triangles; /* zero-area or repeated-index triangles */
    uint32_t nan_vertices;         /* vertices with a NaN/Inf position */
    uint32_t duplicate_vertices;   /* vertices whose position repeats an earlier one */
    uint32_t bad_normals;          /* zero/NaN normals replaced by generated ones */
    uint32_t unreferenced_vertices;/* used by no triangle (normal 0 if generated) */
} dynem_asset_report;

typedef struct dynem_asset_primitive {
    uint32_t first_vertex, vertex_count; /* range in the asset's vertex arrays */
    uint32_t first_index, index_count;   /* range in asset->indices (absolute indices) */
    int32_t node, mesh, primitive;       /* glTF indices (-1 for .drc / arrays) */
    int32_t material;                    /* glTF material index or -1 */
    float base_color_factor[4];          /* linear RGBA, (1,1,1,1) without material */
    int32_t base_color_image;            /* index into asset->images, -1 = none */
    int32_t base_color_texcoord;         /* TEXCOORD_n set of the base colour texture */
} dynem_asset_primitive;

typedef struct dynem_asset_image {
    const char* uri;       /* the file's uri for external images (NULL if embedded) */
    const char* mime_type; /* "image/png", "image/jpeg", ... or "" */
    const uint8_t* data;   /* encoded bytes (PNG/JPEG), NULL if the file could not be read */
    size_t size;
} dynem_asset_image;

/* The shadow plane of a baked asset (all zero when absent). */
typedef struct dynem_asset_plane {
    uint32_t vertex_count, index_count;
    const float* positions;        /* [vertex_count][3] */
    const uint32_t* indices;       /* [index_count] triangles */
    const float* transfer_with;    /* [vertex_count][bands²]: object present */
    const float* transfer_without; /* [vertex_count][bands²]: object absent */
} dynem_asset_plane;

typedef struct dynem_asset {
    uint32_t vertex_count, index_count;
    const float* positions;  /* [vertex_count][3], object space */
    const float* normals;    /* [vertex_count][3], unit (0 for NaN vertices) */
    const float* texcoords;  /* [vertex_count][2], TEXCOORD_0 (0 where absent) */
    const uint32_t* indices; /* [index_count], triangles, absolute vertex indices */
    uint32_t primitive_count;
    const dynem_asset_primitive* primitives;
    uint32_t image_count;
    const dynem_asset_image* images;
    float bounds_min[3], bounds_max[3]; /* of the finite positions */
    /* Baked transfer, if the file has it: bands > 0, [vertex_count][channels][bands²];
     * channels = 1 (scalar) or 3 (RGB, from interreflection with coloured albedo). */
    int transfer_bands, transfer_channels;
    const float* transfer;
    dynem_asset_plane plane;
    dynem_asset_report report;
    void* internal_; /* the parsed source document, for writing (do not touch) */
} dynem_asset;

/* path: .gltf, .glb or .drc (by content: glTF JSON, "glTF" magic or "DRACO" magic).
 * opts may be NULL (defaults). ctx may be NULL (no logging). */
DYNEM_API dynem_status dynem_asset_load(dynem_context* ctx, const char* path, const dynem_asset_options* opts,
                                        dynem_asset** out);
/* The same from memory: .glb, .drc or self-contained .gltf JSON (external uris fail). */
DYNEM_API dynem_status dynem_asset_load_memory(dynem_context* ctx, const void* data, size_t size,
                                               const dynem_asset_options* opts, dynem_asset** out);
/* An asset from raw arrays (copied): normals may be NULL (generated); indices NULL means
 * non-indexed triangles (vertex_count % 3 == 0). Used for procedural meshes. */
DYNEM_API dynem_status dynem_asset_from_arrays(dynem_context* ctx, const float* positions, const float* normals,
                                               uint32_t vertex_count, const uint32_t* indices, uint32_t index_count,
                                               dynem_asset** out);
DYNEM_API void dynem_asset_free(dynem_asset* asset);

#ifdef __cplusplus
}
#endif

#endif
