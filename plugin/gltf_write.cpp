/* gltf_write.cpp — the baked-glb writer (dynem_bake_write_glb, dynem/bake.h). It edits
 * the source's JSON instead of using tinygltf's writer: the output must keep the original
 * content (unknown extensions, extras, Draco-compressed primitives) as it was, and
 * tinygltf's model drops what it does not know and holds decoded Draco data. So the
 * document is kept as JSON and extended, and the buffers are merged into one BIN chunk.
 * Byte order: glTF buffers and GLB headers are little-endian; the writer copies host
 * floats and integers as they are in memory, so it builds only for little-endian hosts
 * (every target dynem supports: x86-64, arm64; the baker runs on desktops). */
#include "gltf_internal.hpp"

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "the glb writer stores host-order values: little-endian only");

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <unordered_map>

namespace dynem_gltf {

/* ---- GLB buffers and accessors ------------------------------------------------- */

size_t GlbWriter::append(const void* data, size_t n)
{
    while (bin.size() % 8) bin.push_back(0);
    size_t off = bin.size();
    const uint8_t* p = static_cast<const uint8_t*>(data);
    bin.insert(bin.end(), p, p + n);
    return off;
}
int GlbWriter::add_view(const void* data, size_t n, int target)
{
    size_t off = append(data, n);
    json v = {{"buffer", 0}, {"byteOffset", off}, {"byteLength", n}};
    if (target) v["target"] = target;
    doc["bufferViews"].push_back(v);
    return (int)doc["bufferViews"].size() - 1;
}
int GlbWriter::add_accessor(const void* data, size_t count, int ctype, const char* type, int comps, int target,
                            bool minmax)
{
    int csize = ctype == TINYGLTF_COMPONENT_TYPE_FLOAT || ctype == TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT ? 4 : 2;
    int view = add_view(data, count * comps * csize, target);
    json a = {{"bufferView", view}, {"componentType", ctype}, {"count", count}, {"type", type}};
    if (minmax && ctype == TINYGLTF_COMPONENT_TYPE_FLOAT) {
        const float* f = static_cast<const float*>(data);
        json lo = json::array(), hi = json::array();
        for (int c = 0; c < comps; ++c) {
            float l = INFINITY, h = -INFINITY;
            for (size_t i = 0; i < count; ++i)
                if (std::isfinite(f[i * comps + c])) l = std::min(l, f[i * comps + c]), h = std::max(h, f[i * comps + c]);
            if (!(l <= h)) l = h = 0;
            lo.push_back(l), hi.push_back(h);
        }
        a["min"] = lo, a["max"] = hi;
    }
    doc["accessors"].push_back(a);
    return (int)doc["accessors"].size() - 1;
}
/* coeffs per vertex, stride = coeffs: VEC4 groups, zero-padded */
void GlbWriter::add_transfer(json& attrs, const char* prefix, const float* t, size_t count, int coeffs, int stride)
{
    int groups = (coeffs + 3) / 4;
    std::vector<float> tmp(count * 4);
    if (quant_scale > 0) {
        std::vector<int16_t> q(count * 4);
        for (int g = 0; g < groups; ++g) {
            for (size_t i = 0; i < count; ++i)
                for (int c = 0; c < 4; ++c) {
                    float v = (4 * g + c < coeffs) ? t[i * stride + 4 * g + c] / quant_scale : 0.0f;
                    q[i * 4 + c] = (int16_t)std::lrint(std::max(-1.0f, std::min(1.0f, v)) * 32767.0f);
                }
            int view = add_view(q.data(), q.size() * 2, 34962);
            doc["accessors"].push_back({{"bufferView", view}, {"componentType", TINYGLTF_COMPONENT_TYPE_SHORT},
                                        {"normalized", true}, {"count", count}, {"type", "VEC4"}});
            attrs[std::string(prefix) + std::to_string(g)] = (int)doc["accessors"].size() - 1;
        }
        return;
    }
    for (int g = 0; g < groups; ++g) {
        for (size_t i = 0; i < count; ++i)
            for (int c = 0; c < 4; ++c)
                tmp[i * 4 + c] = (4 * g + c < coeffs) ? t[i * stride + 4 * g + c] : 0.0f;
        attrs[std::string(prefix) + std::to_string(g)] =
            add_accessor(tmp.data(), count, TINYGLTF_COMPONENT_TYPE_FLOAT, "VEC4", 4, 34962, false);
    }
}

namespace {

void require_extension(json& doc, const char* name)
{
    for (const char* key : {"extensionsUsed", "extensionsRequired"}) {
        if (!doc.contains(key) || !doc[key].is_array()) doc[key] = json::array();
        bool have = false;
        for (const json& e : doc[key]) have = have || (e.is_string() && e.get<std::string>() == name);
        if (!have) doc[key].push_back(name);
    }
}

std::string mime_from_uri(const std::string& uri)
{
    auto ends = [&](const char* s) {
        size_t n = std::strlen(s);
        if (uri.size() < n) return false;
        std::string tail = uri.substr(uri.size() - n);
        std::transform(tail.begin(), tail.end(), tail.begin(), ::tolower);
        return tail == s;
    };
    if (ends(".png")) return "image/png";
    if (ends(".jpg") || ends(".jpeg")) return "image/jpeg";
    if (ends(".webp")) return "image/webp";
    if (ends(".ktx2")) return "image/ktx2";
    return "";
}

void copy_source(GlbWriter& w, const AssetImpl* a)
{
    w.doc = a->source.doc;
    /* merge buffers: base offset per source buffer */
    std::vector<size_t> base;
    for (size_t i = 0; i < a->source.nbuf; ++i) {
        const std::vector<unsigned char>& b = a->source.model->buffers[i].data;
        base.push_back(w.append(b.data(), b.size()));
    }
    if (w.doc.contains("bufferViews"))
        for (json& v : w.doc["bufferViews"]) {
            size_t b = v.value("buffer", 0);
            v["buffer"] = 0;
            v["byteOffset"] = v.value("byteOffset", (uint64_t)0) + base.at(b);
        }
    /* embed external images */
    if (w.doc.contains("images"))
        for (size_t i = 0; i < w.doc["images"].size(); ++i) {
            json& img = w.doc["images"][i];
            if (!img.contains("uri") || !img["uri"].is_string()) continue;
            std::string uri = img["uri"];
            if (uri.rfind("data:", 0) == 0) continue; /* a data URI is self-contained */
            if (i >= a->image_bytes.size() || !a->image_present[i]) {
                dynem__logf(nullptr, DYNEM_LOG_WARN, "glb writer: image '%s' not readable; uri kept", uri.c_str());
                continue;
            }
            std::string mime = a->image_mimes[i].empty() ? mime_from_uri(uri) : a->image_mimes[i];
            if (mime.empty()) continue;
            img.erase("uri");
            img["bufferView"] = w.add_view(a->image_bytes[i].data(), a->image_bytes[i].size(), 0);
            img["mimeType"] = mime;
        }
}

void build_fresh(GlbWriter& w, const AssetImpl* a)
{
    w.doc = json::object();
    w.doc["asset"] = {{"version", "2.0"}};
    w.doc["bufferViews"] = json::array();
    w.doc["accessors"] = json::array();
    w.doc["meshes"] = json::array();
    w.doc["nodes"] = json::array();
    /* one mesh, one primitive per dynem primitive */
    json mesh = {{"name", "mesh"}, {"primitives", json::array()}};
    for (const dynem_asset_primitive& p : a->primitives) {
        json attrs;
        attrs["POSITION"] = w.add_accessor(&a->positions[3 * (size_t)p.first_vertex], p.vertex_count,
                                           TINYGLTF_COMPONENT_TYPE_FLOAT, "VEC3", 3, 34962, true);
        attrs["NORMAL"] = w.add_accessor(&a->normals[3 * (size_t)p.first_vertex], p.vertex_count,
                                         TINYGLTF_COMPONENT_TYPE_FLOAT, "VEC3", 3, 34962, false);
        std::vector<uint32_t> local(p.index_count);
        for (uint32_t i = 0; i < p.index_count; ++i) local[i] = a->indices[p.first_index + i] - p.first_vertex;
        int ind = w.add_accessor(local.data(), local.size(), TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, "SCALAR", 1, 34963, false);
        mesh["primitives"].push_back({{"attributes", attrs}, {"indices", ind}, {"mode", 4}});
    }
    w.doc["meshes"].push_back(mesh);
    w.doc["nodes"].push_back({{"name", "object"}, {"mesh", 0}});
    w.doc["scenes"] = json::array({{{"nodes", json::array({0})}}});
    w.doc["scene"] = 0;
}

/* The json primitive object of an asset primitive, cloning meshes used by more than one
 * node (transfer is per instance). */
json& target_primitive(GlbWriter& w, std::unordered_map<int, int>& mesh_owner, std::unordered_map<int, int>& node_mesh,
                       const dynem_asset_primitive& p, size_t index)
{
    if (p.node < 0) return w.doc["meshes"][0]["primitives"][index];
    auto nm = node_mesh.find(p.node);
    if (nm == node_mesh.end()) {
        int mesh = p.mesh;
        auto owner = mesh_owner.find(mesh);
        if (owner == mesh_owner.end()) {
            mesh_owner[mesh] = p.node;
        } else {
            json copy = w.doc["meshes"][mesh];
            w.doc["meshes"].push_back(copy);
            mesh = (int)w.doc["meshes"].size() - 1;
            w.doc["nodes"][p.node]["mesh"] = mesh;
        }
        nm = node_mesh.emplace(p.node, mesh).first;
    }
    return w.doc["meshes"][nm->second]["primitives"][p.primitive];
}

json extras_block(const dynem_bake_result* r)
{
    const dynem_bake_desc& d = r->desc;
    return {{"format_version", DYNEM_BAKE_FORMAT_VERSION},
            {"bands", r->bands},
            {"coefficients", r->coeffs},
            {"attributes", "_DYNEM_T0.. VEC4 FLOAT, SH index l(l+1)+m, zero-padded"},
            {"normalisation", "T_lm = (1/pi) * integral V(w) max(n.w,0) Y_lm(w) dw; radiance = albedo * sum T_lm L_lm"},
            {"sh_convention", "real orthonormal, polar axis +Y, phi = atan2(x,z), no Condon-Shortley phase"},
            {"space", "scene root (object) space, node transforms applied"},
            {"rays_per_vertex", d.rays},
            {"sampling", d.sampling == DYNEM_BAKE_SAMPLING_UNIFORM ? "uniform hemisphere" : "cosine-weighted hemisphere"},
            {"sequence", "Sobol (0,2) 2D, random digit scramble per vertex"},
            {"estimator", d.estimator == DYNEM_BAKE_ESTIMATOR_PLAIN ? "plain" : "complement (closed-form free - occluded)"},
            {"adaptive", d.adaptive != 0},
            {"tolerance", d.adaptive ? d.tolerance : 0.0f},
            {"bounces", d.bounces},
            {"colour_channels", r->colour_channels},
            {"seed", d.seed},
            {"plane", r->plane_resolution
                          ? json{{"node", kPlaneName}, {"resolution", r->plane_resolution},
                                 {"with", "_DYNEM_T*"}, {"without", "_DYNEM_F*"},
                                 {"alpha", "1 - E_with / E_without"}}
                          : json(nullptr)},
            {"generator", std::string("dynem ") + dynem_version_string()}};
}

/* The mesh of an earlier bake's plane node (re-bake), or -1. */
int old_plane_mesh(const json& doc)
{
    if (!doc.contains("nodes") || !doc["nodes"].is_array()) return -1;
    for (const json& n : doc["nodes"])
        if (n.is_object() && n.value("name", std::string()) == kPlaneName && n.contains("mesh") && n["mesh"].is_number_integer()) {
            int m = n["mesh"].get<int>();
            return m >= 0 && (size_t)m < array_size(doc, "meshes") ? m : -1;
        }
    return -1;
}

/* Re-bake: the old plane's accessor of that attribute (or its indices), if claimable. */
int claim_old_plane(const json& doc, int old, const std::string& name, Claims* claims)
{
    if (old < 0 || !claims) return -1;
    const json& mesh = doc["meshes"][old];
    if (!mesh.is_object() || !mesh.contains("primitives") || !mesh["primitives"].is_array() || mesh["primitives"].empty())
        return -1;
    const json& p = mesh["primitives"][0];
    const json* ref = name.empty() ? (p.contains("indices") ? &p["indices"] : nullptr)
                                   : (p.contains("attributes") && p["attributes"].contains(name) ? &p["attributes"][name] : nullptr);
    return ref && ref->is_number_integer() ? claims->claim(ref->get<int>()) : -1;
}

/* The plane as mesh + node `_DYNEM_PLANE`; a re-bake replaces the old plane's mesh in
 * place (and, for Draco, reuses its accessors). */
void add_plane(GlbWriter& w, const dynem_bake_result* r, const WriteOptions& opt, Claims* claims)
{
    int old = old_plane_mesh(w.doc);
    std::vector<float> up(3 * (size_t)r->plane_vertex_count, 0.0f);
    for (uint32_t i = 0; i < r->plane_vertex_count; ++i) up[3 * i + 1] = 1.0f;
    json prim;
    if (opt.draco) {
        std::vector<DracoAttr> attrs(2);
        attrs[0].name = "POSITION", attrs[0].comps = 3;
        attrs[0].f.assign(r->plane_positions, r->plane_positions + 3 * (size_t)r->plane_vertex_count);
        attrs[1].name = "NORMAL", attrs[1].comps = 3, attrs[1].f = up;
        transfer_attrs(attrs, "_DYNEM_T", r->plane_transfer_with, r->plane_vertex_count, r->coeffs, r->coeffs, nullptr, nullptr);
        transfer_attrs(attrs, "_DYNEM_F", r->plane_transfer_without, r->plane_vertex_count, r->coeffs, r->coeffs, nullptr,
                       nullptr);
        for (DracoAttr& at : attrs) at.reuse = claim_old_plane(w.doc, old, at.name, claims);
        std::vector<uint32_t> idx(r->plane_indices, r->plane_indices + r->plane_index_count);
        encode_draco(w, prim, attrs, idx, r->plane_vertex_count, claim_old_plane(w.doc, old, "", claims), opt.bits,
                     "shadow plane");
    } else {
        json attrs;
        attrs["POSITION"] = w.add_accessor(r->plane_positions, r->plane_vertex_count, TINYGLTF_COMPONENT_TYPE_FLOAT,
                                           "VEC3", 3, 34962, true);
        attrs["NORMAL"] = w.add_accessor(up.data(), r->plane_vertex_count, TINYGLTF_COMPONENT_TYPE_FLOAT, "VEC3", 3, 34962, false);
        w.add_transfer(attrs, "_DYNEM_T", r->plane_transfer_with, r->plane_vertex_count, r->coeffs, r->coeffs);
        w.add_transfer(attrs, "_DYNEM_F", r->plane_transfer_without, r->plane_vertex_count, r->coeffs, r->coeffs);
        int ind = w.add_accessor(r->plane_indices, r->plane_index_count, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, "SCALAR", 1,
                                 34963, false);
        prim = {{"attributes", attrs}, {"indices", ind}, {"mode", 4}};
    }
    json mesh = {{"name", kPlaneName}, {"primitives", json::array({prim})}};
    if (old >= 0) { /* re-bake of a baked file: replace the old plane */
        w.doc["meshes"][old] = std::move(mesh);
        return;
    }
    if (!w.doc.contains("meshes")) w.doc["meshes"] = json::array();
    w.doc["meshes"].push_back(std::move(mesh));
    if (!w.doc.contains("nodes")) w.doc["nodes"] = json::array();
    for (json& n : w.doc["nodes"]) /* a plane node without a usable mesh */
        if (n.is_object() && n.value("name", std::string()) == kPlaneName) {
            n["mesh"] = (int)w.doc["meshes"].size() - 1;
            return;
        }
    w.doc["nodes"].push_back({{"name", kPlaneName}, {"mesh", (int)w.doc["meshes"].size() - 1}});
    int node = (int)w.doc["nodes"].size() - 1;
    if (!w.doc.contains("scenes") || !w.doc["scenes"].is_array() || w.doc["scenes"].empty()) {
        /* no scene: make one of the root nodes (what the importer flattened) + the plane */
        std::vector<char> child(w.doc["nodes"].size(), 0);
        for (const json& n : w.doc["nodes"])
            if (n.contains("children"))
                for (const json& c : n["children"]) child[c.get<size_t>()] = 1;
        json roots = json::array();
        for (size_t i = 0; i + 1 < child.size(); ++i)
            if (!child[i]) roots.push_back(i);
        w.doc["scenes"] = json::array({{{"nodes", roots}}});
        w.doc["scene"] = 0;
    }
    size_t scene = 0; /* the importer's default scene (tinygltf: an integer "scene", else 0) */
    if (w.doc.contains("scene") && w.doc["scene"].is_number_unsigned() && w.doc["scene"].get<uint64_t>() < w.doc["scenes"].size())
        scene = w.doc["scene"].get<size_t>();
    w.doc["scenes"][scene]["nodes"].push_back(node);
}

float max_abs_transfer(const dynem_bake_result* r)
{
    float m = 0;
    size_t n = (size_t)r->vertex_count * r->coeffs * r->colour_channels;
    for (size_t i = 0; i < n; ++i) m = std::max(m, std::fabs(r->transfer[i]));
    size_t np = (size_t)r->plane_vertex_count * r->coeffs;
    for (size_t i = 0; r->plane_resolution > 0 && i < np; ++i)
        m = std::max(m, std::max(std::fabs(r->plane_transfer_with[i]), std::fabs(r->plane_transfer_without[i])));
    return m > 0 && std::isfinite(m) ? m : 1.0f;
}

/* The writer reads the result's arrays by its sizes: it must be dynem_bake's, unchanged
 * (dynem__bake_result_problem), made for this asset (its vertex count, kept privately in
 * the AssetImpl, not the caller-visible field), with plane indices in range (the one array
 * whose values address memory). */
void check_result(const AssetImpl* a, const dynem_bake_result* r)
{
    const std::string at = "bake result: ";
    if (const char* problem = dynem__bake_result_problem(r)) fail(DYNEM_ERROR_INVALID_ARGUMENT, at + problem);
    uint64_t vertices = a->positions.size() / 3;
    if (r->vertex_count != vertices)
        fail(DYNEM_ERROR_INVALID_ARGUMENT, at + std::to_string(r->vertex_count) + " vertices, the asset has " +
                                               std::to_string(vertices));
    for (uint32_t i = 0; i < r->plane_index_count; ++i)
        if (r->plane_indices[i] >= r->plane_vertex_count)
            fail(DYNEM_ERROR_INVALID_ARGUMENT, at + "plane_indices[" + std::to_string(i) + "] = " +
                                                   std::to_string(r->plane_indices[i]) + " out of range");
}

void write_glb(const AssetImpl* a, const dynem_bake_result* r, const char* path, const WriteOptions& opt)
{
    if (r) check_result(a, r);
    GlbWriter w;
    if (r && opt.quantize) w.quant_scale = max_abs_transfer(r);
    if (a->source.has_doc)
        copy_source(w, a);
    else
        build_fresh(w, a);
    if (!w.doc.contains("bufferViews")) w.doc["bufferViews"] = json::array();
    if (!w.doc.contains("accessors")) w.doc["accessors"] = json::array();
    Claims claims;
    if (opt.draco) {
        std::vector<std::pair<int, int>> ours;
        for (size_t i = 0; i < a->primitives.size(); ++i)
            ours.emplace_back(a->source.has_doc ? a->primitives[i].mesh : 0,
                              a->source.has_doc ? a->primitives[i].primitive : (int)i);
        int old_plane = r && r->plane_resolution > 0 ? old_plane_mesh(w.doc) : -1;
        for (size_t pi = 0; old_plane >= 0 && pi < w.doc["meshes"][old_plane].value("primitives", json::array()).size(); ++pi)
            ours.emplace_back(old_plane, (int)pi);
        claims = make_claims(w.doc, ours);
        std::unordered_map<int, int> mesh_owner, node_mesh;
        for (size_t i = 0; i < a->primitives.size(); ++i)
            draco_primitive(w, a, r, i, target_primitive(w, mesh_owner, node_mesh, a->primitives[i], i), claims, opt.bits);
        require_extension(w.doc, "KHR_draco_mesh_compression");
    }
    if (r) {
        std::unordered_map<int, int> mesh_owner, node_mesh;
        int stride = r->coeffs * r->colour_channels;
        for (size_t i = 0; i < a->primitives.size() && !opt.draco; ++i) {
            const dynem_asset_primitive& p = a->primitives[i];
            json& prim = target_primitive(w, mesh_owner, node_mesh, p, i);
            for (auto it = prim["attributes"].begin(); it != prim["attributes"].end();) /* re-bake: drop old ones */
                it = it.key().rfind("_DYNEM_", 0) == 0 ? prim["attributes"].erase(it) : std::next(it);
            const float* t = r->transfer + (size_t)p.first_vertex * stride;
            static const char* const names[3] = {"_DYNEM_T", "_DYNEM_TG", "_DYNEM_TB"};
            for (int ch = 0; ch < r->colour_channels; ++ch)
                w.add_transfer(prim["attributes"], names[ch], t + ch * r->coeffs, p.vertex_count, r->coeffs, stride);
        }
        if (r->plane_resolution > 0) add_plane(w, r, opt, opt.draco ? &claims : nullptr);
        json& ex = w.doc["extras"];
        if (!ex.is_object()) ex = json::object();
        ex["dynem_transfer"] = extras_block(r);
        if (r->colour_channels == 3)
            ex["dynem_transfer"]["colour"] = "RGB: _DYNEM_T* = red, _DYNEM_TG* = green, _DYNEM_TB* = blue";
        if (w.quant_scale > 0) {
            ex["dynem_transfer"]["quantization"] = "VEC4 normalized SHORT: T = q / 32767 * quantization_scale";
            ex["dynem_transfer"]["quantization_scale"] = w.quant_scale;
        }
        if (opt.draco)
            ex["dynem_transfer"]["draco"] = {
                {"position_bits", opt.bits.position}, {"normal_bits", opt.bits.normal},
                {"texcoord_bits", opt.bits.texcoord}, {"transfer_bits", opt.bits.transfer},
                {"transfer_error", "per coefficient <= range / (2 (2^transfer_bits - 1)), range = largest per-component "
                                   "extent of that VEC4 attribute within its primitive"}};
    }
    if (opt.draco && known_extensions_only(w.doc)) compact_views(w);
    w.doc["buffers"] = json::array({{{"byteLength", w.bin.size()}}});
    if (w.bin.empty()) w.doc.erase("buffers");
    std::string js = w.doc.dump();
    while (js.size() % 4) js.push_back(' ');
    while (w.bin.size() % 4) w.bin.push_back(0);
    uint64_t total = 12 + 8 + js.size() + (w.bin.empty() ? 0 : 8 + w.bin.size());
    if (total > UINT32_MAX) fail(DYNEM_ERROR_OVERFLOW, "output larger than 4 GiB");
    std::vector<uint8_t> out;
    out.reserve(total);
    auto u32 = [&](uint32_t v) {
        uint8_t b[4];
        std::memcpy(b, &v, 4);
        out.insert(out.end(), b, b + 4);
    };
    out.insert(out.end(), {'g', 'l', 'T', 'F'});
    u32(2), u32((uint32_t)total);
    u32((uint32_t)js.size()), u32(0x4E4F534Au);
    out.insert(out.end(), js.begin(), js.end());
    if (!w.bin.empty()) {
        u32((uint32_t)w.bin.size()), u32(0x004E4942u);
        out.insert(out.end(), w.bin.begin(), w.bin.end());
    }
    FILE* f = std::fopen(path, "wb");
    if (!f) fail(DYNEM_ERROR_IO, std::string("cannot open '") + path + "' for writing: " + std::strerror(errno));
    size_t wrote = std::fwrite(out.data(), 1, out.size(), f);
    int closed = std::fclose(f);
    if (wrote != out.size() || closed != 0) fail(DYNEM_ERROR_IO, std::string("write to '") + path + "' failed");
}

} // namespace

} // namespace dynem_gltf

using namespace dynem_gltf;

extern "C" {

dynem_status dynem_bake_write_glb(dynem_context* ctx, const dynem_asset* asset, const dynem_bake_result* result,
                                  const char* path)
{
    const char* fn = "dynem_bake_write_glb";
    if (!asset || !path || !asset->internal_)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL asset or path", fn);
    return guarded(ctx, fn, [&] { write_glb(static_cast<const AssetImpl*>(asset->internal_), result, path, WriteOptions()); });
}

dynem_status dynem_bake_write_glb_ex(dynem_context* ctx, const dynem_asset* asset, const dynem_bake_result* result,
                                     const dynem_glb_write_options* opts, const char* path)
{
    const char* fn = "dynem_bake_write_glb_ex";
    if (!asset || !path || !asset->internal_)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL asset or path", fn);
    /* fields past an older caller's struct_size read as 0 (defaults) */
    dynem_glb_write_options o;
    dynem_status st = dynem__read_desc(ctx, &o, sizeof o, opts, "dynem_glb_write_options");
    if (st) return st;
    WriteOptions wo;
    wo.quantize = o.quantize != 0;
    wo.draco = o.draco != 0;
    struct {
        const char* name;
        int value, min; /* octahedral normals need 2 bits at least */
        int* dst;
    } bits[] = {{"draco_position_bits", o.draco_position_bits, 1, &wo.bits.position},
                {"draco_normal_bits", o.draco_normal_bits, 2, &wo.bits.normal},
                {"draco_texcoord_bits", o.draco_texcoord_bits, 1, &wo.bits.texcoord},
                {"draco_transfer_bits", o.draco_transfer_bits, 1, &wo.bits.transfer}};
    for (const auto& b : bits) {
        if (b.value < 0 || (b.value > 0 && b.value < b.min) || b.value > DYNEM_DRACO_MAX_BITS)
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: %s = %d out of range (0 = default, %d … %d)", fn,
                               b.name, b.value, b.min, DYNEM_DRACO_MAX_BITS);
        if (b.value && !wo.draco)
            return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: %s set without draco", fn, b.name);
        if (b.value) *b.dst = b.value;
    }
    if (wo.draco && wo.quantize)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT,
                           "%s: quantize and draco are exclusive (Draco quantises the transfer itself)", fn);
    return guarded(ctx, fn, [&] { write_glb(static_cast<const AssetImpl*>(asset->internal_), result, path, wo); });
}

} // extern "C"
