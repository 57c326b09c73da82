/* bake_stubs.c — the baker's entry points in a runtime build (-DDYNEM_WITH_BAKE=OFF).
 *
 * Such a build leaves out Embree (transfer.c), the glTF writer (gltf_write.cpp) and the
 * Draco encoder (gltf_draco.cpp), but keeps the C ABI of dynem/bake.h whole, so a host
 * links against either build and learns at run time which one it got. Compiled instead
 * of those files, never with them. dynem_bake_free_transfer is closed form and stays
 * real in both builds (transfer_free.c). */
#include "dynem/bake.h"
#include "internal.h"

static dynem_status no_baker(dynem_context* ctx, const char* fn)
{
    return dynem__fail(ctx, DYNEM_ERROR_UNSUPPORTED, "%s: this build has no baker: configure with -DDYNEM_WITH_BAKE=ON",
                       fn);
}

dynem_status dynem_bake(dynem_context* ctx, const dynem_asset* asset, const dynem_bake_desc* desc,
                        dynem_bake_result** out)
{
    (void)asset, (void)desc, (void)out;
    return no_baker(ctx, "dynem_bake");
}

/* No result can exist without dynem_bake: nothing to free. */
void dynem_bake_result_free(dynem_bake_result* result) { (void)result; }

dynem_status dynem_bake_write_glb(dynem_context* ctx, const dynem_asset* asset, const dynem_bake_result* result,
                                  const char* path)
{
    (void)asset, (void)result, (void)path;
    return no_baker(ctx, "dynem_bake_write_glb");
}

dynem_status dynem_bake_write_glb_ex(dynem_context* ctx, const dynem_asset* asset, const dynem_bake_result* result,
                                     const dynem_glb_write_options* opts, const char* path)
{
    (void)asset, (void)result, (void)opts, (void)path;
    return no_baker(ctx, "dynem_bake_write_glb_ex");
}
