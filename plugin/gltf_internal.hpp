/* gltf_internal.hpp — what the glTF files share (the only C++ in libdynem: tinygltf and
 * Draco are C++ libraries). Everything crosses the C boundary as plain structs; every
 * entry point catches all exceptions (guarded).
 *   gltf_files.cpp     files and external URIs, confined to the asset's directory
 *   gltf_validate.cpp  checks of the JSON before tinygltf reads it
 *   gltf_import.cpp    tinygltf (+ Draco) import into flat arrays (dynem/asset.h)
 *   gltf_write.cpp     the baked-glb writer (dynem_bake_write_glb, dynem/bake.h)
 *   gltf_draco.cpp     the writer's Draco encoding (KHR_draco_mesh_compression)
 *   gltf_tinygltf.cpp  tinygltf's implementation, compiled once */
#ifndef DYNEM_GLTF_INTERNAL_HPP
#define DYNEM_GLTF_INTERNAL_HPP

#define TINYGLTF_NO_STB_IMAGE       /* images are carried as encoded bytes, not decoded */
#define TINYGLTF_NO_STB_IMAGE_WRITE /* we write with our own JSON editing, not tinygltf */
#include <tiny_gltf.h>
#include <nlohmann/json.hpp> /* tinygltf includes it only with its implementation */

extern "C" {
#include "dynem/asset.h"
#include "dynem/bake.h"
#include "internal.h"
}

#include <cstring>
#include <map>
#include <memory>
#include <new>
#include <string>
#include <utility>
#include <vector>

namespace dynem_gltf {

using json = nlohmann::json;

constexpr uint32_t kDefaultMaxVertices = 50000000u;
constexpr const char* kPlaneName = "_DYNEM_PLANE";

struct Failure {
    dynem_status status;
    std::string message;
};

[[noreturn]] inline void fail(dynem_status st, const std::string& msg) { throw Failure{st, msg}; }

/* body() with every exception turned into a status and a message prefixed by fn. */
template <class F>
dynem_status guarded(dynem_context* ctx, const char* fn, F&& body)
{
    try {
        body();
        return DYNEM_OK;
    } catch (const Failure& f) {
        return dynem__fail(ctx, f.status, "%s: %s", fn, f.message.c_str());
    } catch (const std::bad_alloc&) {
        return dynem__fail(ctx, DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    } catch (const std::exception& e) {
        return dynem__fail(ctx, DYNEM_ERROR_FORMAT, "%s: %s", fn, e.what());
    } catch (...) {
        return dynem__fail(ctx, DYNEM_ERROR_INTERNAL, "%s: unknown C++ exception", fn);
    }
}

/* ---- files (gltf_files.cpp) -------------------------------------------------------- */

/* The directory external uris resolve in (realpath'd once); empty for memory loads,
 * where no external uri resolves. */
struct AssetDir {
    std::string path, real;
};

std::vector<uint8_t> read_regular_file(const std::string& path, const std::string& what);
std::string real_path(const std::string& path);
std::string resolve_uri(const AssetDir& dir, const std::string& uri, const std::string& at, bool missing_ok);
void check_external_uris(const json& doc, const AssetDir& dir);
tinygltf::FsCallbacks confined_fs(const AssetDir& dir);
std::string uri_decoded(const std::string& uri); /* tinygltf's, in gltf_tinygltf.cpp */

/* ---- JSON checks (gltf_validate.cpp) ----------------------------------------------- */

bool starts_like_json_object(const uint8_t* p, size_t n);
json parse_json_bounded(const uint8_t* p, size_t n, const char* what);
int json_int_in(const json& o, const char* key, int fallback, int lo, int hi, const std::string& what);
size_t array_size(const json& doc, const char* key);
void validate_document(const json& doc);
void validate_draco_ids(const json& doc, const uint8_t* bin, size_t bin_size, bool glb, const AssetDir& dir,
                        uint32_t max_vertices);
std::vector<int> scene_roots(const json& doc);
void plan_scene(const json& doc, const std::vector<int>& roots);

/* ---- the asset (gltf_import.cpp) --------------------------------------------------- */

/* The parsed source, kept for the writer. */
struct Source {
    bool has_doc = false;
    json doc;      /* the glTF JSON as read */
    size_t nbuf = 0; /* doc["buffers"].size(): model->buffers[0, nbuf) are the file's */
    /* tinygltf's model: the file's buffers, then the ones its Draco decoder added (the
     * Draco writer re-reads every primitive's attributes from it). */
    std::shared_ptr<tinygltf::Model> model;
};

struct AssetImpl {
    dynem_asset pub;
    std::vector<float> positions, normals, texcoords, transfer;
    std::vector<uint32_t> indices;
    std::vector<dynem_asset_primitive> primitives;
    std::vector<dynem_asset_image> images;
    std::vector<std::string> image_uris, image_mimes;
    std::vector<std::vector<uint8_t>> image_bytes;
    std::vector<uint8_t> image_present;
    std::vector<float> plane_positions, plane_with, plane_without;
    std::vector<uint32_t> plane_indices;
    Source source;
    float quant_scale = 0; /* baked files written quantised: stored value × scale */
    AssetImpl() { std::memset(&pub, 0, sizeof pub); }
};

int component_size(int type);

/* One accessor's elements, bounds-checked (view_accessor) before any read. */
struct AccessorView {
    const uint8_t* base = nullptr; /* NULL: all zeros (accessor without buffer view) */
    uint64_t count = 0, stride = 0;
    int comps = 0, ctype = 0;
    bool normalized = false;
    double get(uint64_t i, int c) const;
};

AccessorView view_accessor(const tinygltf::Model& m, int index, const char* what, int want_comps_min,
                           int want_comps_max);

/* ---- the writer (gltf_write.cpp) --------------------------------------------------- */

struct GlbWriter {
    json doc;
    std::vector<uint8_t> bin;
    float quant_scale = 0; /* > 0: transfer as normalized SHORT, value = q/32767 · scale */

    size_t append(const void* data, size_t n);
    int add_view(const void* data, size_t n, int target);
    int add_accessor(const void* data, size_t count, int ctype, const char* type, int comps, int target, bool minmax);
    void add_transfer(json& attrs, const char* prefix, const float* t, size_t count, int coeffs, int stride);
};

/* ---- Draco writer (gltf_draco.cpp) ------------------------------------------------- */

struct DracoBits {
    int position = 14, normal = 10, texcoord = 12, transfer = 12;
};

struct WriteOptions {
    bool quantize = false, draco = false;
    DracoBits bits;
};

/* One vertex attribute to encode: float, or an unsigned integer attribute (JOINTS_n)
 * that is kept exact (no quantisation). */
struct DracoAttr {
    std::string name;
    int comps = 0;
    int ctype = TINYGLTF_COMPONENT_TYPE_FLOAT; /* glTF componentType of the output accessor */
    std::vector<float> f;                      /* [n][comps] when ctype is FLOAT */
    std::vector<uint32_t> u;                   /* [n][comps] otherwise */
    int reuse = -1;                            /* accessor index to overwrite, -1 = append */
};

/* Which accessors a re-encoded primitive may overwrite in place: those referenced only
 * by the primitives being re-encoded (each claimed once; later users append). Keeps the
 * accessor count and leaves the old data unreferenced, for compact_views to drop. */
struct Claims {
    std::vector<int> total, ours;
    std::vector<char> taken;
    bool enabled = false;
    int claim(int accessor)
    {
        if (!enabled || accessor < 0 || (size_t)accessor >= total.size()) return -1;
        if (taken[accessor] || total[accessor] != ours[accessor]) return -1;
        taken[accessor] = 1;
        return accessor;
    }
};

bool known_extensions_only(const json& doc);
Claims make_claims(const json& doc, const std::vector<std::pair<int, int>>& reencoded);
void encode_draco(GlbWriter& w, json& prim, std::vector<DracoAttr>& attrs, const std::vector<uint32_t>& idx, uint32_t n,
                  int reuse_indices, const DracoBits& bits, const std::string& where);
void transfer_attrs(std::vector<DracoAttr>& out, const char* prefix, const float* t, size_t count, int coeffs, int stride,
                    const std::map<std::string, int>* old_attrs, Claims* claims);
void draco_primitive(GlbWriter& w, const AssetImpl* a, const dynem_bake_result* r, size_t i, json& prim, Claims& claims,
                     const DracoBits& bits);
void compact_views(GlbWriter& w);

} // namespace dynem_gltf

#endif
