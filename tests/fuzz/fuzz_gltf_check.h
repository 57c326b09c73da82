/* fuzz_gltf_check.h — the asset contract the glTF fuzz targets check after each load
 * (dynem/asset.h): every range inside its arrays, every index below the vertex count,
 * every array readable to its end (ASan checks the sizes), then dynem_asset_free. */
#ifndef DYNEM_FUZZ_GLTF_CHECK_H
#define DYNEM_FUZZ_GLTF_CHECK_H

#include "dynem/asset.h"
#include "fuzz_limits.h"

#include <math.h>

/* Vertices per input: large enough for every seed, small enough to stay fast. */
#define FUZZ_MAX_VERTICES (1u << 18)

static inline void fuzz_check_asset(dynem_status st, dynem_asset* asset)
{
    if (st != DYNEM_OK) {
        FUZZ_REQUIRE(asset == NULL);
        FUZZ_REQUIRE(dynem_last_error()[0] != 0);
        return;
    }
    FUZZ_REQUIRE(asset != NULL);
    FUZZ_REQUIRE(asset->vertex_count <= FUZZ_MAX_VERTICES);
    volatile float sink = 0.0f;
    for (uint32_t v = 0; v < asset->vertex_count; ++v) {
        for (int k = 0; k < 3; ++k) sink += asset->positions[3 * v + k] * 0.0f + asset->normals[3 * v + k] * 0.0f;
        if (asset->texcoords) sink += asset->texcoords[2 * v + 1] * 0.0f;
    }
    for (uint32_t i = 0; i < asset->index_count; ++i) FUZZ_REQUIRE(asset->indices[i] < asset->vertex_count);
    for (uint32_t p = 0; p < asset->primitive_count; ++p) {
        const dynem_asset_primitive* prim = &asset->primitives[p];
        FUZZ_REQUIRE((uint64_t)prim->first_vertex + prim->vertex_count <= asset->vertex_count);
        FUZZ_REQUIRE((uint64_t)prim->first_index + prim->index_count <= asset->index_count);
        FUZZ_REQUIRE(prim->index_count % 3 == 0);
        FUZZ_REQUIRE(prim->base_color_image < (int32_t)asset->image_count);
        for (uint32_t i = 0; i < prim->index_count; ++i) {
            uint32_t v = asset->indices[prim->first_index + i];
            FUZZ_REQUIRE(v >= prim->first_vertex && v - prim->first_vertex < prim->vertex_count);
        }
    }
    for (uint32_t i = 0; i < asset->image_count; ++i) {
        const dynem_asset_image* img = &asset->images[i];
        FUZZ_REQUIRE(img->mime_type != NULL);
        if (img->data && img->size) sink += (float)img->data[img->size - 1];
    }
    if (asset->transfer_bands > 0) {
        size_t n = (size_t)asset->vertex_count * (size_t)asset->transfer_channels *
                   (size_t)(asset->transfer_bands * asset->transfer_bands);
        FUZZ_REQUIRE(asset->transfer_channels == 1 || asset->transfer_channels == 3);
        if (n) sink += asset->transfer[n - 1] * 0.0f;
    }
    const dynem_asset_plane* plane = &asset->plane;
    for (uint32_t i = 0; i < plane->index_count; ++i) FUZZ_REQUIRE(plane->indices[i] < plane->vertex_count);
    if (plane->vertex_count) sink += plane->positions[3 * plane->vertex_count - 1] * 0.0f;
    (void)sink;
    dynem_asset_free(asset);
}

#endif
