/* gltf_draco.cpp — the glb writer's Draco encoding (KHR_draco_mesh_compression): each
 * primitive re-read from the source, encoded with the edgebreaker, its accessors replaced
 * in place where only re-encoded primitives use them, and the freed views dropped. */
#include "gltf_internal.hpp"

#include <draco/compression/decode.h>
#include <draco/compression/expert_encode.h>
#include <draco/mesh/mesh.h>

#include <algorithm>
#include <cmath>
#include <set>

namespace dynem_gltf {

namespace {

draco::GeometryAttribute::Type draco_type(const std::string& name)
{
    if (name == "POSITION") return draco::GeometryAttribute::POSITION;
    if (name == "NORMAL") return draco::GeometryAttribute::NORMAL;
    if (name.rfind("TEXCOORD_", 0) == 0) return draco::GeometryAttribute::TEX_COORD;
    if (name.rfind("COLOR_", 0) == 0) return draco::GeometryAttribute::COLOR;
    return draco::GeometryAttribute::GENERIC;
}

int draco_bits_for(const std::string& name, const DracoBits& b)
{
    if (name == "POSITION") return b.position;
    if (name == "NORMAL") return b.normal;
    if (name.rfind("_DYNEM_", 0) == 0) return b.transfer;
    return b.texcoord;
}

const char* vec_type(int comps)
{
    static const char* const names[5] = {"", "SCALAR", "VEC2", "VEC3", "VEC4"};
    return names[comps];
}

} // namespace

/* Extensions known not to reference buffer views or accessors beyond what
 * count_references / compact_views see; anything else turns compaction off. */
bool known_extensions_only(const json& doc)
{
    static const char* const safe[] = {"KHR_materials_",  "KHR_texture_",    "KHR_lights_punctual", "KHR_mesh_quantization",
                                       "KHR_draco_mesh_compression", "EXT_texture_webp", "EXT_texture_avif",
                                       "KHR_xmp_json_ld", "KHR_animation_pointer"};
    auto it = doc.find("extensionsUsed");
    if (it == doc.end() || !it->is_array()) return true;
    for (const json& e : *it) {
        if (!e.is_string()) return false;
        std::string name = e.get<std::string>();
        bool ok = false;
        for (const char* s : safe) ok = ok || name.rfind(s, 0) == 0;
        if (!ok) return false;
    }
    return true;
}

namespace {

/* Every place glTF 2.0 core references an accessor. */
template <class F>
void for_each_accessor_ref(const json& doc, F&& fn)
{
    auto ref = [&](const json& o, const char* key, int mesh, int prim) {
        if (o.is_object() && o.contains(key) && o[key].is_number_integer()) fn(o[key].get<int>(), mesh, prim);
    };
    if (doc.contains("meshes") && doc["meshes"].is_array())
        for (size_t mi = 0; mi < doc["meshes"].size(); ++mi) {
            const json& mesh = doc["meshes"][mi];
            if (!mesh.is_object() || !mesh.contains("primitives")) continue;
            for (size_t pi = 0; pi < mesh["primitives"].size(); ++pi) {
                const json& p = mesh["primitives"][pi];
                if (p.contains("attributes"))
                    for (auto& kv : p["attributes"].items())
                        if (kv.value().is_number_integer()) fn(kv.value().get<int>(), (int)mi, (int)pi);
                ref(p, "indices", (int)mi, (int)pi);
                if (p.contains("targets") && p["targets"].is_array())
                    for (const json& t : p["targets"])
                        for (auto& kv : t.items())
                            if (kv.value().is_number_integer()) fn(kv.value().get<int>(), -1, -1);
            }
        }
    if (doc.contains("skins") && doc["skins"].is_array())
        for (const json& s : doc["skins"]) ref(s, "inverseBindMatrices", -1, -1);
    if (doc.contains("animations") && doc["animations"].is_array())
        for (const json& an : doc["animations"])
            if (an.is_object() && an.contains("samplers"))
                for (const json& s : an["samplers"]) ref(s, "input", -1, -1), ref(s, "output", -1, -1);
}

} // namespace

Claims make_claims(const json& doc, const std::vector<std::pair<int, int>>& reencoded)
{
    Claims c;
    size_t n = array_size(doc, "accessors");
    c.total.assign(n, 0), c.ours.assign(n, 0), c.taken.assign(n, 0);
    c.enabled = known_extensions_only(doc);
    const std::set<std::pair<int, int>> ours(reencoded.begin(), reencoded.end()); /* linear in many primitives */
    for_each_accessor_ref(doc, [&](int acc, int mesh, int prim) {
        if (acc < 0 || (size_t)acc >= n) return;
        c.total[acc]++;
        if (mesh >= 0 && ours.count(std::make_pair(mesh, prim))) c.ours[acc]++;
    });
    return c;
}

/* Encodes one triangle primitive (n vertices, local indices) with the Draco edgebreaker
 * and rewrites prim: attributes and indices become accessors without bufferView whose
 * counts (and POSITION's min/max) come from decoding the result, as a loader sees it. */
void encode_draco(GlbWriter& w, json& prim, std::vector<DracoAttr>& attrs, const std::vector<uint32_t>& idx, uint32_t n,
                  int reuse_indices, const DracoBits& bits, const std::string& where)
{
    if (n == 0 || idx.empty()) fail(DYNEM_ERROR_NO_DATA, where + ": nothing to Draco-encode");
    draco::Mesh mesh;
    mesh.set_num_points(n);
    size_t nf = idx.size() / 3;
    mesh.SetNumFaces(nf);
    for (size_t f = 0; f < nf; ++f) {
        draco::Mesh::Face face;
        for (int k = 0; k < 3; ++k) face[k] = draco::PointIndex(idx[3 * f + k]);
        mesh.SetFace(draco::FaceIndex((uint32_t)f), face);
    }
    std::vector<int> ids;
    for (const DracoAttr& at : attrs) {
        bool is_float = at.ctype == TINYGLTF_COMPONENT_TYPE_FLOAT;
        draco::DataType dt = is_float ? draco::DT_FLOAT32
                             : at.ctype == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE  ? draco::DT_UINT8
                             : at.ctype == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT ? draco::DT_UINT16
                                                                                  : draco::DT_UINT32;
        int esize = is_float ? 4 : component_size(at.ctype);
        draco::GeometryAttribute ga;
        ga.Init(draco_type(at.name), nullptr, (uint8_t)at.comps, dt, false, (int64_t)esize * at.comps, 0);
        int id = mesh.AddAttribute(ga, true, n);
        draco::PointAttribute* pa = mesh.attribute(id);
        std::vector<uint8_t> value((size_t)esize * at.comps);
        for (uint32_t i = 0; i < n; ++i) {
            if (is_float) {
                std::memcpy(value.data(), &at.f[(size_t)i * at.comps], value.size());
            } else {
                for (int c = 0; c < at.comps; ++c) {
                    uint32_t v = at.u[(size_t)i * at.comps + c];
                    std::memcpy(&value[(size_t)c * esize], &v, esize); /* little endian */
                }
            }
            pa->SetAttributeValue(draco::AttributeValueIndex(i), value.data());
        }
        ids.push_back(pa->unique_id());
    }
    /* merge equal values per attribute and then equal points: smaller, same content */
    mesh.DeduplicateAttributeValues();
    mesh.DeduplicatePointIds();
    draco::ExpertEncoder enc(mesh);
    for (size_t k = 0; k < attrs.size(); ++k)
        if (attrs[k].ctype == TINYGLTF_COMPONENT_TYPE_FLOAT) {
            const draco::PointAttribute* pa = mesh.GetAttributeByUniqueId(ids[k]);
            int att_id = mesh.GetAttributeIdByUniqueId(ids[k]);
            if (!pa || att_id < 0) fail(DYNEM_ERROR_INTERNAL, where + ": Draco attribute lost");
            enc.SetAttributeQuantization(att_id, draco_bits_for(attrs[k].name, bits));
        }
    enc.SetSpeedOptions(3, 3); /* draco_encoder's default compression level 7 */
    enc.SetEncodingMethod(draco::MESH_EDGEBREAKER_ENCODING);
    draco::EncoderBuffer eb;
    draco::Status st = enc.EncodeToBuffer(&eb);
    if (!st.ok()) fail(DYNEM_ERROR_INTERNAL, where + ": Draco encode failed: " + st.error_msg());

    draco::DecoderBuffer db;
    db.Init(eb.data(), eb.size());
    draco::Decoder dec;
    auto res = dec.DecodeMeshFromBuffer(&db);
    if (!res.ok()) fail(DYNEM_ERROR_INTERNAL, where + ": Draco re-decode failed: " + res.status().error_msg());
    const draco::Mesh& out = *res.value();
    uint32_t np = out.num_points();
    auto place = [&](json acc, int reuse) {
        if (reuse >= 0) {
            w.doc["accessors"][reuse] = std::move(acc);
            return reuse;
        }
        w.doc["accessors"].push_back(std::move(acc));
        return (int)w.doc["accessors"].size() - 1;
    };
    json jattrs = json::object(), ext_attrs = json::object();
    for (size_t k = 0; k < attrs.size(); ++k) {
        const DracoAttr& at = attrs[k];
        const draco::PointAttribute* pa = out.GetAttributeByUniqueId(ids[k]);
        if (!pa) fail(DYNEM_ERROR_INTERNAL, where + ": Draco attribute " + at.name + " missing after decode");
        json acc = {{"componentType", at.ctype}, {"count", np}, {"type", vec_type(at.comps)}};
        if (at.name == "POSITION") {
            float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY}, v[3];
            for (uint32_t i = 0; i < np; ++i) {
                pa->ConvertValue<float>(pa->mapped_index(draco::PointIndex(i)), 3, v);
                for (int c = 0; c < 3; ++c) lo[c] = std::min(lo[c], v[c]), hi[c] = std::max(hi[c], v[c]);
            }
            acc["min"] = {lo[0], lo[1], lo[2]};
            acc["max"] = {hi[0], hi[1], hi[2]};
        }
        jattrs[at.name] = place(acc, at.reuse);
        ext_attrs[at.name] = ids[k];
    }
    int ctype = np <= 65535 ? TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT : TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
    int ind = place({{"componentType", ctype}, {"count", (uint64_t)out.num_faces() * 3}, {"type", "SCALAR"}}, reuse_indices);
    int view = w.add_view(eb.data(), eb.size(), 0);
    prim["attributes"] = jattrs;
    prim["indices"] = ind;
    prim["mode"] = 4;
    if (!prim.contains("extensions") || !prim["extensions"].is_object()) prim["extensions"] = json::object();
    prim["extensions"]["KHR_draco_mesh_compression"] = {{"bufferView", view}, {"attributes", ext_attrs}};
}

/* The transfer groups of one channel as VEC4 float attributes, zero-padded. */
void transfer_attrs(std::vector<DracoAttr>& out, const char* prefix, const float* t, size_t count, int coeffs, int stride,
                    const std::map<std::string, int>* old_attrs, Claims* claims)
{
    for (int g = 0; g < (coeffs + 3) / 4; ++g) {
        DracoAttr at;
        at.name = std::string(prefix) + std::to_string(g);
        at.comps = 4;
        at.f.assign(count * 4, 0.0f);
        for (size_t i = 0; i < count; ++i)
            for (int c = 0; c < 4 && 4 * g + c < coeffs; ++c) at.f[i * 4 + c] = t[i * stride + 4 * g + c];
        if (old_attrs && claims) { /* re-bake: reuse the old transfer accessor of the same name */
            auto it = old_attrs->find(at.name);
            if (it != old_attrs->end()) at.reuse = claims->claim(it->second);
        }
        out.push_back(std::move(at));
    }
}

namespace {

/* The attributes of an asset primitive as the file has them (its local space), read
 * back through tinygltf's model (Draco-decoded where the source was compressed). */
void source_attrs(const AssetImpl* a, const dynem_asset_primitive& p, const json& prim, std::vector<DracoAttr>& attrs,
                  std::vector<uint32_t>& idx, int* reuse_indices, Claims& claims, const std::string& where)
{
    uint32_t n = p.vertex_count;
    auto finite_positions = [&](const DracoAttr& at) {
        for (float v : at.f)
            if (!std::isfinite(v))
                fail(DYNEM_ERROR_UNSUPPORTED, where + ": NaN/Inf positions cannot be Draco-compressed (quantisation "
                                                      "needs finite bounds); write without --draco");
    };
    if (!a->source.has_doc) { /* procedural / .drc: what build_fresh wrote */
        const char* names[2] = {"POSITION", "NORMAL"};
        const std::vector<float>* src[2] = {&a->positions, &a->normals};
        for (int k = 0; k < 2; ++k) {
            DracoAttr at;
            at.name = names[k];
            at.comps = 3;
            at.f.assign(src[k]->begin() + 3 * (size_t)p.first_vertex, src[k]->begin() + 3 * ((size_t)p.first_vertex + n));
            at.reuse = claims.claim(prim["attributes"].value(names[k], -1));
            if (k == 0) finite_positions(at);
            attrs.push_back(std::move(at));
        }
        idx.resize(p.index_count);
        for (uint32_t i = 0; i < p.index_count; ++i) idx[i] = a->indices[p.first_index + i] - p.first_vertex;
        *reuse_indices = claims.claim(prim.value("indices", -1));
        return;
    }
    const tinygltf::Model& m = *a->source.model;
    const tinygltf::Primitive& tp = m.meshes[p.mesh].primitives[p.primitive];
    if (!tp.targets.empty())
        fail(DYNEM_ERROR_UNSUPPORTED, where + ": morph targets cannot be Draco-compressed; write without --draco");
    for (const auto& kv : tp.attributes) {
        if (kv.first.rfind("_DYNEM_", 0) == 0) continue; /* re-bake: replaced */
        AccessorView v = view_accessor(m, kv.second, (where + " " + kv.first).c_str(), 1, 4);
        if (v.count != n) fail(DYNEM_ERROR_FORMAT, where + ": " + kv.first + " count differs from POSITION count");
        DracoAttr at;
        at.name = kv.first;
        at.comps = v.comps;
        bool geometric = at.name == "POSITION" || at.name == "NORMAL" || at.name == "TANGENT" ||
                         at.name.rfind("TEXCOORD_", 0) == 0;
        bool integer = !geometric && !v.normalized && v.ctype != TINYGLTF_COMPONENT_TYPE_FLOAT &&
                       (v.ctype == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE || v.ctype == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT ||
                        v.ctype == TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT);
        if (integer) {
            at.ctype = v.ctype;
            at.u.resize((size_t)n * v.comps);
            for (uint32_t i = 0; i < n; ++i)
                for (int c = 0; c < v.comps; ++c) at.u[(size_t)i * v.comps + c] = (uint32_t)v.get(i, c);
        } else {
            at.f.resize((size_t)n * v.comps);
            for (uint32_t i = 0; i < n; ++i)
                for (int c = 0; c < v.comps; ++c) at.f[(size_t)i * v.comps + c] = (float)v.get(i, c);
        }
        if (at.name == "POSITION") finite_positions(at);
        at.reuse = claims.claim(kv.second);
        attrs.push_back(std::move(at));
    }
    if (tp.indices >= 0) {
        AccessorView iv = view_accessor(m, tp.indices, (where + " indices").c_str(), 1, 1);
        idx.resize(iv.count);
        for (uint64_t i = 0; i < iv.count; ++i) idx[i] = (uint32_t)iv.get(i, 0);
        *reuse_indices = claims.claim(tp.indices);
    } else {
        idx.resize(n);
        for (uint32_t i = 0; i < n; ++i) idx[i] = i;
    }
    for (uint32_t k : idx)
        if (k >= n) fail(DYNEM_ERROR_FORMAT, where + ": index out of range");
}

} // namespace

/* Drops buffer views nothing references any more (the data the Draco primitives
 * replaced) and packs the BIN chunk; every view is in buffer 0 here. */
void compact_views(GlbWriter& w)
{
    json& views = w.doc["bufferViews"];
    size_t nv = views.size();
    std::vector<char> used(nv, 0);
    auto mark = [&](const json& o) {
        if (o.is_object() && o.contains("bufferView") && o["bufferView"].is_number_integer() &&
            o["bufferView"].get<int64_t>() >= 0 && o["bufferView"].get<uint64_t>() < nv)
            used[o["bufferView"].get<size_t>()] = 1;
    };
    auto each = [&](const char* key, auto fn) {
        if (w.doc.contains(key) && w.doc[key].is_array())
            for (json& o : w.doc[key]) fn(o);
    };
    auto draco_ext = [](json& p) -> json* {
        if (!p.is_object() || !p.contains("extensions") || !p["extensions"].is_object() ||
            !p["extensions"].contains("KHR_draco_mesh_compression"))
            return nullptr;
        return &p["extensions"]["KHR_draco_mesh_compression"];
    };
    each("accessors", [&](json& acc) {
        mark(acc);
        if (acc.contains("sparse") && acc["sparse"].is_object()) {
            if (acc["sparse"].contains("indices")) mark(acc["sparse"]["indices"]);
            if (acc["sparse"].contains("values")) mark(acc["sparse"]["values"]);
        }
    });
    each("images", [&](json& img) { mark(img); });
    each("meshes", [&](json& mesh) {
        if (mesh.is_object() && mesh.contains("primitives"))
            for (json& p : mesh["primitives"])
                if (json* e = draco_ext(p)) mark(*e);
    });
    std::vector<int64_t> remap(nv, -1);
    std::vector<uint8_t> bin;
    json kept = json::array();
    for (size_t i = 0; i < nv; ++i) {
        if (!used[i]) continue;
        json v = views[i];
        uint64_t off = v.value("byteOffset", (uint64_t)0), len = v.value("byteLength", (uint64_t)0);
        if (off > w.bin.size() || len > w.bin.size() - off) fail(DYNEM_ERROR_INTERNAL, "buffer view outside the BIN chunk");
        while (bin.size() % 8) bin.push_back(0);
        v["byteOffset"] = bin.size();
        bin.insert(bin.end(), w.bin.begin() + off, w.bin.begin() + off + len);
        remap[i] = (int64_t)kept.size();
        kept.push_back(std::move(v));
    }
    auto fix = [&](json& o) {
        if (o.is_object() && o.contains("bufferView") && o["bufferView"].is_number_integer() &&
            o["bufferView"].get<int64_t>() >= 0 && o["bufferView"].get<uint64_t>() < nv)
            o["bufferView"] = remap[o["bufferView"].get<size_t>()];
    };
    each("accessors", [&](json& acc) {
        fix(acc);
        if (acc.contains("sparse") && acc["sparse"].is_object()) {
            if (acc["sparse"].contains("indices")) fix(acc["sparse"]["indices"]);
            if (acc["sparse"].contains("values")) fix(acc["sparse"]["values"]);
        }
    });
    each("images", fix);
    each("meshes", [&](json& mesh) {
        if (mesh.is_object() && mesh.contains("primitives"))
            for (json& p : mesh["primitives"])
                if (json* e = draco_ext(p)) fix(*e);
    });
    views = std::move(kept);
    w.bin = std::move(bin);
}

/* Replaces an asset primitive's json by its Draco encoding (with its transfer). */
void draco_primitive(GlbWriter& w, const AssetImpl* a, const dynem_bake_result* r, size_t i, json& prim, Claims& claims,
                     const DracoBits& bits)
{
    const dynem_asset_primitive& p = a->primitives[i];
    std::string where = p.mesh >= 0 ? "meshes[" + std::to_string(p.mesh) + "].primitives[" + std::to_string(p.primitive) + "]"
                                    : "primitive " + std::to_string(i);
    std::vector<DracoAttr> attrs;
    std::vector<uint32_t> idx;
    int reuse_indices = -1;
    source_attrs(a, p, prim, attrs, idx, &reuse_indices, claims, where);
    if (r) {
        const std::map<std::string, int>* old =
            a->source.has_doc ? &a->source.model->meshes[p.mesh].primitives[p.primitive].attributes : nullptr;
        int stride = r->coeffs * r->colour_channels;
        const float* t = r->transfer + (size_t)p.first_vertex * stride;
        static const char* const names[3] = {"_DYNEM_T", "_DYNEM_TG", "_DYNEM_TB"};
        for (int ch = 0; ch < r->colour_channels; ++ch)
            transfer_attrs(attrs, names[ch], t + ch * r->coeffs, p.vertex_count, r->coeffs, stride, old, &claims);
    }
    encode_draco(w, prim, attrs, idx, p.vertex_count, reuse_indices, bits, where);
}

} // namespace dynem_gltf
