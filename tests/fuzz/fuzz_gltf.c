/* fuzz_gltf.c — the glTF import from memory (dynem_asset_load_memory, dynem/asset.h):
 * .glb (JSON + BIN chunks), self-contained .gltf JSON with data: uris, raw Draco (.drc),
 * KHR_draco_mesh_compression and KHR_mesh_quantization, baked transfer extras. External
 * uris are the job of fuzz_gltf_files.c. */
#include "dynem/asset.h"
#include "fuzz_gltf_check.h"

#include <stdint.h>

int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size)
{
    dynem_asset_options opts = {.struct_size = sizeof opts, .max_vertices = FUZZ_MAX_VERTICES};
    dynem_asset* asset = NULL;
    dynem_status st = dynem_asset_load_memory(NULL, size ? data : NULL, size, &opts, &asset);
    FUZZ_NOTE("dynem_asset_load_memory", st);
    fuzz_check_asset(st, asset);
    /* the other normals path: generated smooth normals over welded positions */
    if (st == DYNEM_OK) {
        opts.force_smooth_normals = 1;
        asset = NULL;
        st = dynem_asset_load_memory(NULL, data, size, &opts, &asset);
        fuzz_check_asset(st, asset);
    }
    return 0;
}
