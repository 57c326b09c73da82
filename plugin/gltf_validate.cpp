/* gltf_validate.cpp — checks of the glTF JSON before tinygltf reads it (tinygltf trusts
 * some indices, notably in its Draco path): nesting depth, structure and indices, the
 * Draco streams' ids and sizes, and the scene's node graph. */
#include "gltf_internal.hpp"

#include <draco/compression/decode.h>

#include <cmath>
#include <cstdint>

namespace dynem_gltf {

namespace {

/* ---- JSON nesting bound ----------------------------------------------------------- */

/* nlohmann (our parse and tinygltf's) recurses once per nesting level without a bound:
 * deep input would exhaust the stack. Returns the byte offset where the nesting first
 * exceeds max_depth, or SIZE_MAX. Brackets inside strings (escapes included) do not
 * count; whether the text is valid JSON is left to the parser. */
size_t json_too_deep_at(const uint8_t* p, size_t n, int max_depth)
{
    int depth = 0;
    bool in_string = false;
    for (size_t i = 0; i < n; ++i) {
        uint8_t c = p[i];
        if (in_string) {
            if (c == '\\') ++i;
            else if (c == '"') in_string = false;
        } else if (c == '"') {
            in_string = true;
        } else if (c == '[' || c == '{') {
            if (++depth > max_depth) return i;
        } else if ((c == ']' || c == '}') && depth > 0) { /* a stray closer cannot buy depth */
            --depth;
        }
    }
    return SIZE_MAX;
}

} // namespace

/* A glTF JSON starts with '{' after an optional UTF-8 BOM and white space (so a binary
 * file is "not a glTF file", not "nested too deep"). */
bool starts_like_json_object(const uint8_t* p, size_t n)
{
    size_t i = n >= 3 && std::memcmp(p, "\xEF\xBB\xBF", 3) == 0 ? 3 : 0;
    while (i < n && (p[i] == ' ' || p[i] == '\t' || p[i] == '\n' || p[i] == '\r')) ++i;
    return i < n && p[i] == '{';
}

json parse_json_bounded(const uint8_t* p, size_t n, const char* what)
{
    size_t at = json_too_deep_at(p, n, DYNEM_ASSET_MAX_JSON_DEPTH);
    if (at != SIZE_MAX)
        fail(DYNEM_ERROR_FORMAT, std::string(what) + " nests deeper than " + std::to_string(DYNEM_ASSET_MAX_JSON_DEPTH) +
                                     " levels (at byte " + std::to_string(at) + ")");
    return json::parse(p, p + n, nullptr, false);
}

/* ---- structural checks before tinygltf sees the document ------------------------ */

/* o[key] as an int in [lo, hi] (fallback when absent). JSON numbers may be any double
 * (1e20, -1e20, 2.5): checked as finite integers in range before converting. */
int json_int_in(const json& o, const char* key, int fallback, int lo, int hi, const std::string& what)
{
    auto it = o.find(key);
    if (it == o.end()) {
        if (fallback >= lo && fallback <= hi) return fallback;
        fail(DYNEM_ERROR_FORMAT, what + " is missing");
    }
    double v = it->is_number() ? it->get<double>() : NAN;
    if (!(v >= lo && v <= hi) || v != std::floor(v))
        fail(DYNEM_ERROR_FORMAT, what + " = " + it->dump() + " is not an integer in " + std::to_string(lo) + " … " +
                                     std::to_string(hi));
    return (int)v;
}

namespace {

bool is_index(const json& o, const char* key, size_t limit)
{
    auto it = o.find(key);
    if (it == o.end()) return true;
    return it->is_number_integer() && it->get<int64_t>() >= 0 && (uint64_t)it->get<int64_t>() < limit;
}

} // namespace

size_t array_size(const json& doc, const char* key)
{
    auto it = doc.find(key);
    return (it != doc.end() && it->is_array()) ? it->size() : 0;
}
void validate_document(const json& doc)
{
    if (!doc.is_object()) fail(DYNEM_ERROR_FORMAT, "glTF JSON root is not an object");
    size_t nacc = array_size(doc, "accessors"), nviews = array_size(doc, "bufferViews"),
           nbuf = array_size(doc, "buffers"), nmesh = array_size(doc, "meshes"), nnodes = array_size(doc, "nodes");
    auto each = [&](const char* key, auto fn) {
        auto it = doc.find(key);
        if (it == doc.end()) return;
        if (!it->is_array()) fail(DYNEM_ERROR_FORMAT, std::string("glTF '") + key + "' is not an array");
        size_t i = 0;
        for (const json& o : *it) {
            if (!o.is_object()) fail(DYNEM_ERROR_FORMAT, std::string("glTF ") + key + "[" + std::to_string(i) + "] is not an object");
            fn(o, i++);
        }
    };
    /* tinygltf trusts views when it hands image bytes to the loader: check each view
     * against its buffer's declared byteLength (tinygltf checks the data against that). */
    each("bufferViews", [&](const json& o, size_t i) {
        std::string at = "bufferViews[" + std::to_string(i) + "]";
        if (!o.contains("buffer") || !is_index(o, "buffer", nbuf)) fail(DYNEM_ERROR_FORMAT, at + ".buffer out of range");
        const json& buf = doc["buffers"][o["buffer"].get<size_t>()];
        auto num = [&](const json& obj, const char* key, bool required) -> uint64_t {
            auto it = obj.find(key);
            if (it == obj.end()) {
                if (required) fail(DYNEM_ERROR_FORMAT, at + ": missing " + key);
                return 0;
            }
            if (!it->is_number_unsigned()) fail(DYNEM_ERROR_FORMAT, at + ": " + key + " is not a non-negative integer");
            return it->get<uint64_t>();
        };
        if (!buf.is_object()) fail(DYNEM_ERROR_FORMAT, at + ": its buffer is not an object");
        uint64_t off = num(o, "byteOffset", false), len = num(o, "byteLength", true), blen = num(buf, "byteLength", true);
        if (off > blen || len > blen - off) fail(DYNEM_ERROR_FORMAT, at + " exceeds its buffer's byteLength");
    });
    each("accessors", [&](const json& o, size_t i) {
        std::string at = "accessors[" + std::to_string(i) + "]";
        if (!is_index(o, "bufferView", nviews)) fail(DYNEM_ERROR_FORMAT, at + ".bufferView out of range");
        /* tinygltf's Draco path sizes buffers from these unchecked */
        auto ct = o.find("componentType");
        if (ct == o.end() || !ct->is_number_integer() || component_size(ct->get<int>()) == 0 ||
            ct->get<int64_t>() != ct->get<int>())
            fail(DYNEM_ERROR_FORMAT, at + ".componentType invalid");
        auto ty = o.find("type");
        if (ty == o.end() || !ty->is_string() || tinygltf::GetNumComponentsInType(
                                                     ty->get<std::string>() == "SCALAR" ? TINYGLTF_TYPE_SCALAR
                                                     : ty->get<std::string>() == "VEC2" ? TINYGLTF_TYPE_VEC2
                                                     : ty->get<std::string>() == "VEC3" ? TINYGLTF_TYPE_VEC3
                                                     : ty->get<std::string>() == "VEC4" ? TINYGLTF_TYPE_VEC4
                                                     : ty->get<std::string>() == "MAT2" ? TINYGLTF_TYPE_MAT2
                                                     : ty->get<std::string>() == "MAT3" ? TINYGLTF_TYPE_MAT3
                                                     : ty->get<std::string>() == "MAT4" ? TINYGLTF_TYPE_MAT4
                                                                                         : -1) <= 0)
            fail(DYNEM_ERROR_FORMAT, at + ".type invalid");
    });
    each("nodes", [&](const json& o, size_t i) {
        if (!is_index(o, "mesh", nmesh)) fail(DYNEM_ERROR_FORMAT, "nodes[" + std::to_string(i) + "].mesh out of range");
        if (o.contains("children")) {
            if (!o["children"].is_array()) fail(DYNEM_ERROR_FORMAT, "nodes[" + std::to_string(i) + "].children is not an array");
            for (const json& c : o["children"])
                if (!c.is_number_integer() || c.get<int64_t>() < 0 || (uint64_t)c.get<int64_t>() >= nnodes)
                    fail(DYNEM_ERROR_FORMAT, "nodes[" + std::to_string(i) + "].children out of range");
        }
    });
    each("meshes", [&](const json& o, size_t i) {
        auto pit = o.find("primitives");
        if (pit == o.end() || !pit->is_array()) fail(DYNEM_ERROR_FORMAT, "meshes[" + std::to_string(i) + "] has no primitives array");
        for (const json& p : *pit) {
            if (!p.is_object() || !p.contains("attributes") || !p["attributes"].is_object())
                fail(DYNEM_ERROR_FORMAT, "meshes[" + std::to_string(i) + "]: primitive without attributes");
            if (!is_index(p, "indices", nacc)) fail(DYNEM_ERROR_FORMAT, "meshes[" + std::to_string(i) + "]: indices out of range");
            for (auto& kv : p["attributes"].items())
                if (!kv.value().is_number_integer() || kv.value().get<int64_t>() < 0 ||
                    (uint64_t)kv.value().get<int64_t>() >= nacc)
                    fail(DYNEM_ERROR_FORMAT, "meshes[" + std::to_string(i) + "]: attribute " + kv.key() + " out of range");
            auto ext = p.find("extensions");
            if (ext == p.end() || !ext->is_object()) continue;
            auto dr = ext->find("KHR_draco_mesh_compression");
            if (dr == ext->end()) continue;
            if (!dr->is_object() || !dr->contains("bufferView") || !is_index(*dr, "bufferView", nviews) ||
                !dr->contains("attributes") || !(*dr)["attributes"].is_object())
                fail(DYNEM_ERROR_FORMAT, "meshes[" + std::to_string(i) + "]: malformed KHR_draco_mesh_compression");
            if (p.contains("indices")) {
                int ict = doc["accessors"][p["indices"].get<size_t>()]["componentType"].get<int>();
                if (ict != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && ict != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
                    ict != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
                    fail(DYNEM_ERROR_FORMAT, "meshes[" + std::to_string(i) + "]: Draco indices must be unsigned integers");
            }
            for (auto& kv : (*dr)["attributes"].items())
                if (!kv.value().is_number_integer() || !p["attributes"].contains(kv.key()))
                    fail(DYNEM_ERROR_FORMAT, "meshes[" + std::to_string(i) + "]: Draco attribute " + kv.key() +
                                                 " has no matching primitive attribute");
        }
    });
}

namespace {

/* The bytes of doc.buffers[i], resolved the way tinygltf resolves them (so that what is
 * checked is what it will decode): in a GLB a buffer without uri is the BIN chunk; a
 * data: URI is decoded (tinygltf's decoder, size checked against byteLength); anything
 * else is an external file inside the asset's directory (resolve_uri), whose size must
 * be byteLength. A buffer that cannot be resolved fails here (tinygltf would fail too). */
struct BufferCache {
    const json& doc;
    const uint8_t* bin;
    size_t bin_size;
    bool glb;
    const AssetDir& dir;
    std::map<size_t, std::vector<unsigned char>> loaded;

    std::pair<const uint8_t*, size_t> get(size_t i)
    {
        const json& buf = doc["buffers"][i];
        uint64_t blen = buf.value("byteLength", (uint64_t)0);
        const std::string at = "buffers[" + std::to_string(i) + "]";
        if (!buf.contains("uri")) {
            if (!glb) fail(DYNEM_ERROR_FORMAT, at + " has no uri (and this is not a GLB)");
            if (!bin || blen > bin_size) fail(DYNEM_ERROR_FORMAT, at + ": byteLength exceeds the GLB BIN chunk");
            return {bin, (size_t)blen};
        }
        if (!buf["uri"].is_string()) fail(DYNEM_ERROR_FORMAT, at + ".uri is not a string");
        auto it = loaded.find(i);
        if (it == loaded.end()) {
            const std::string uri = buf["uri"].get<std::string>();
            std::vector<unsigned char> bytes;
            if (tinygltf::IsDataURI(uri)) {
                std::string mime;
                if (!tinygltf::DecodeDataURI(&bytes, mime, uri, (size_t)blen, true))
                    fail(DYNEM_ERROR_FORMAT, at + ": data URI does not decode to byteLength " + std::to_string(blen) + " bytes");
            } else {
                if (uri.rfind("data:", 0) == 0) fail(DYNEM_ERROR_FORMAT, at + ": unsupported data URI (need base64 octet-stream)");
                const std::string what = at + ".uri '" + uri + "'";
                bytes = read_regular_file(resolve_uri(dir, uri, at + ".uri", false), what);
                if (bytes.size() != blen)
                    fail(DYNEM_ERROR_FORMAT, what + " has " + std::to_string(bytes.size()) + " bytes, byteLength says " +
                                                 std::to_string(blen));
            }
            it = loaded.emplace(i, std::move(bytes)).first;
        }
        return {it->second.data(), it->second.size()};
    }
};

} // namespace

/* Draco attribute ids must exist in the decoded mesh (tinygltf dereferences them
 * unchecked). Checked for every Draco primitive, whatever holds its buffer. */
void validate_draco_ids(const json& doc, const uint8_t* bin, size_t bin_size, bool glb, const AssetDir& dir,
                        uint32_t max_vertices)
{
    if (!doc.contains("meshes")) return;
    BufferCache buffers{doc, bin, bin_size, glb, dir, {}};
    for (const json& mesh : doc["meshes"])
        for (const json& p : mesh["primitives"]) {
            if (!p.contains("extensions") || !p["extensions"].is_object() ||
                !p["extensions"].contains("KHR_draco_mesh_compression"))
                continue;
            const json& dr = p["extensions"]["KHR_draco_mesh_compression"];
            const json& bv = doc["bufferViews"][dr["bufferView"].get<size_t>()];
            auto data = buffers.get(bv.value("buffer", (size_t)0));
            uint64_t off = bv.value("byteOffset", (uint64_t)0), len = bv.value("byteLength", (uint64_t)0);
            if (off > data.second || len > data.second - off) fail(DYNEM_ERROR_FORMAT, "Draco bufferView exceeds its buffer");
            draco::DecoderBuffer db;
            db.Init(reinterpret_cast<const char*>(data.first + off), len);
            draco::Decoder dec;
            auto res = dec.DecodeMeshFromBuffer(&db);
            if (!res.ok()) fail(DYNEM_ERROR_FORMAT, std::string("Draco decode failed: ") + res.status().error_msg());
            /* before tinygltf decodes it again and sizes its buffers from these counts */
            if (res.value()->num_points() > max_vertices || (uint64_t)res.value()->num_faces() * 3 > UINT32_MAX)
                fail(DYNEM_ERROR_OVERFLOW, "Draco mesh with " + std::to_string(res.value()->num_points()) + " points and " +
                                               std::to_string(res.value()->num_faces()) + " faces exceeds the limit of " +
                                               std::to_string(max_vertices) + " vertices");
            for (auto& kv : dr["attributes"].items())
                if (!res.value()->GetAttributeByUniqueId(kv.value().get<uint32_t>()))
                    fail(DYNEM_ERROR_FORMAT, "Draco attribute " + kv.key() + " id " + std::to_string(kv.value().get<uint32_t>()) +
                                                 " not in the compressed mesh");
        }
}

/* The scene's node trees, flattened. glTF requires disjoint strict trees (a node has at
 * most one parent, a scene lists a root once); a node reached twice (shared child,
 * repeated root, cycle) is refused, so each node is visited once and flattening is
 * linear in the node count. plan_scene checks that on the JSON and counts the primitive
 * instances (many nodes may share one mesh of many primitives) before tinygltf builds
 * its model; build_node then walks the same roots in tinygltf's model. */

/* The default scene's root nodes (scene "scene", else 0); without scenes, every node
 * that is nobody's child. validate_document has checked the nodes' children. */
std::vector<int> scene_roots(const json& doc)
{
    size_t nnodes = array_size(doc, "nodes"), nscenes = array_size(doc, "scenes");
    int64_t scene = doc.contains("scene") && doc["scene"].is_number_integer() ? doc["scene"].get<int64_t>() : 0;
    if (scene < 0) scene = 0;
    std::vector<int> roots;
    if ((uint64_t)scene < nscenes) {
        const json& sc = doc["scenes"][(size_t)scene];
        if (!sc.is_object() || !sc.contains("nodes")) return roots;
        if (!sc["nodes"].is_array()) fail(DYNEM_ERROR_FORMAT, "scenes[" + std::to_string(scene) + "].nodes is not an array");
        for (const json& r : sc["nodes"]) {
            if (!r.is_number_integer() || r.get<int64_t>() < 0 || (uint64_t)r.get<int64_t>() >= nnodes)
                fail(DYNEM_ERROR_FORMAT, "scenes[" + std::to_string(scene) + "].nodes: node " + r.dump() + " out of range");
            roots.push_back(r.get<int>());
        }
        return roots;
    }
    std::vector<char> child(nnodes, 0);
    for (size_t i = 0; i < nnodes; ++i) {
        const json& n = doc["nodes"][i];
        if (n.contains("children"))
            for (const json& c : n["children"]) child[c.get<size_t>()] = 1;
    }
    for (size_t i = 0; i < nnodes; ++i)
        if (!child[i]) roots.push_back((int)i);
    return roots;
}

namespace {

struct ScenePlan {
    const json& doc;
    std::vector<char> reached;
    uint64_t instances = 0;

    void visit(size_t node, int depth)
    {
        if (depth > DYNEM_ASSET_MAX_NODE_DEPTH)
            fail(DYNEM_ERROR_FORMAT, "node hierarchy deeper than " + std::to_string(DYNEM_ASSET_MAX_NODE_DEPTH) + " levels");
        if (reached[node])
            fail(DYNEM_ERROR_FORMAT, "nodes[" + std::to_string(node) +
                                         "] is reached twice in the scene (shared child, repeated root or cycle; glTF "
                                         "requires disjoint node trees)");
        reached[node] = 1;
        const json& n = doc["nodes"][node];
        bool plane = n.contains("name") && n["name"].is_string() && n["name"].get<std::string>() == kPlaneName;
        if (n.contains("mesh") && !plane) instances += doc["meshes"][n["mesh"].get<size_t>()]["primitives"].size();
        if (instances > DYNEM_ASSET_MAX_PRIMITIVE_INSTANCES)
            fail(DYNEM_ERROR_OVERFLOW, "the scene has more than " + std::to_string(DYNEM_ASSET_MAX_PRIMITIVE_INSTANCES) +
                                           " primitive instances (nodes × their mesh's primitives)");
        if (n.contains("children"))
            for (const json& c : n["children"]) visit(c.get<size_t>(), depth + 1);
    }
};

} // namespace

void plan_scene(const json& doc, const std::vector<int>& roots)
{
    ScenePlan plan{doc, std::vector<char>(array_size(doc, "nodes"), 0)};
    for (int r : roots) plan.visit((size_t)r, 0);
}

} // namespace dynem_gltf
