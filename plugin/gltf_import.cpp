/* gltf_import.cpp — glTF/GLB (through tinygltf, Draco included) and .drc files flattened
 * into the asset's arrays (dynem/asset.h): node transforms applied, every accessor read
 * bounds-checked in 64-bit arithmetic against its buffer view and buffer.
 * Byte order and alignment: glTF buffers and the GLB header and chunk headers are
 * little-endian (glTF 2.0 spec, "Binary Data Storage", "GLB File Format"); they are read
 * byte by byte into host values (le16 / le32 below), on any host. A hostile file may put
 * an accessor at an offset or stride that is no multiple of its component size (the spec
 * forbids it; nothing here relies on it): no buffer byte is read through a wider
 * pointer, so such a file reads as its bytes say and traps on no CPU
 * (tests/test_byte_order.c, under UBSan's alignment check). */
#include "gltf_internal.hpp"

#include <draco/compression/decode.h>
#include <draco/mesh/mesh.h>

#include <algorithm>
#include <cerrno>
#include <cfloat>
#include <climits>
#include <cmath>
#include <cstring>
#include <string>
#include <unordered_map>

namespace dynem_gltf {

namespace {

/* ---- small maths -------------------------------------------------------------- */
struct Mat4 {
    double m[16]; /* column-major */
};
Mat4 identity()
{
    Mat4 r{};
    r.m[0] = r.m[5] = r.m[10] = r.m[15] = 1;
    return r;
}
Mat4 mul(const Mat4& a, const Mat4& b)
{
    Mat4 r{};
    for (int c = 0; c < 4; ++c)
        for (int row = 0; row < 4; ++row) {
            double s = 0;
            for (int k = 0; k < 4; ++k) s += a.m[k * 4 + row] * b.m[c * 4 + k];
            r.m[c * 4 + row] = s;
        }
    return r;
}
Mat4 node_matrix(const tinygltf::Node& n)
{
    Mat4 r = identity();
    if (n.matrix.size() == 16) {
        for (int i = 0; i < 16; ++i) r.m[i] = n.matrix[i];
        return r;
    }
    double t[3] = {0, 0, 0}, q[4] = {0, 0, 0, 1}, s[3] = {1, 1, 1};
    if (n.translation.size() == 3) for (int i = 0; i < 3; ++i) t[i] = n.translation[i];
    if (n.rotation.size() == 4) for (int i = 0; i < 4; ++i) q[i] = n.rotation[i];
    if (n.scale.size() == 3) for (int i = 0; i < 3; ++i) s[i] = n.scale[i];
    double x = q[0], y = q[1], z = q[2], w = q[3];
    double R[9] = {1 - 2 * (y * y + z * z), 2 * (x * y + z * w),     2 * (x * z - y * w),
                   2 * (x * y - z * w),     1 - 2 * (x * x + z * z), 2 * (y * z + x * w),
                   2 * (x * z + y * w),     2 * (y * z - x * w),     1 - 2 * (x * x + y * y)};
    for (int c = 0; c < 3; ++c)
        for (int row = 0; row < 3; ++row) r.m[c * 4 + row] = R[c * 3 + row] * s[c];
    r.m[12] = t[0], r.m[13] = t[1], r.m[14] = t[2];
    return r;
}
/* Inverse-transpose of the upper 3x3 (cofactor matrix; scale does not matter since
 * normals are renormalised) and the determinant's sign (mirror = flipped winding). */
void normal_matrix(const Mat4& a, double out[9], double* det)
{
    auto e = [&](int row, int col) { return a.m[col * 4 + row]; };
    double c00 = e(1, 1) * e(2, 2) - e(1, 2) * e(2, 1), c01 = e(1, 2) * e(2, 0) - e(1, 0) * e(2, 2),
           c02 = e(1, 0) * e(2, 1) - e(1, 1) * e(2, 0);
    double c10 = e(0, 2) * e(2, 1) - e(0, 1) * e(2, 2), c11 = e(0, 0) * e(2, 2) - e(0, 2) * e(2, 0),
           c12 = e(0, 1) * e(2, 0) - e(0, 0) * e(2, 1);
    double c20 = e(0, 1) * e(1, 2) - e(0, 2) * e(1, 1), c21 = e(0, 2) * e(1, 0) - e(0, 0) * e(1, 2),
           c22 = e(0, 0) * e(1, 1) - e(0, 1) * e(1, 0);
    *det = e(0, 0) * c00 + e(0, 1) * c01 + e(0, 2) * c02;
    /* cofactor matrix C (C_ij = cofactor of a_ij) = det · inverse-transpose; store
     * column-major: out[col*3+row] = C[row][col]. */
    double C[3][3] = {{c00, c01, c02}, {c10, c11, c12}, {c20, c21, c22}};
    for (int row = 0; row < 3; ++row)
        for (int col = 0; col < 3; ++col) out[col * 3 + row] = C[row][col];
}

} // namespace

int component_size(int type)
{
    switch (type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return 1;
    case TINYGLTF_COMPONENT_TYPE_SHORT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return 2;
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return 4;
    default: return 0;
    }
}

/* Little-endian 16 / 32-bit values at any address (the compiler makes them one load). */
static uint16_t le16(const uint8_t* p) { return (uint16_t)(p[0] | p[1] << 8); }
static uint32_t le32(const uint8_t* p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

double AccessorView::get(uint64_t i, int c) const
{
    if (!base) return 0.0;
    const uint8_t* p = base + i * stride + (uint64_t)c * component_size(ctype);
    switch (ctype) {
    case TINYGLTF_COMPONENT_TYPE_BYTE: {
        int8_t v; std::memcpy(&v, p, 1);
        return normalized ? std::max(v / 127.0, -1.0) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return normalized ? p[0] / 255.0 : p[0];
    case TINYGLTF_COMPONENT_TYPE_SHORT: {
        uint16_t u = le16(p);
        int16_t v; std::memcpy(&v, &u, 2);
        return normalized ? std::max(v / 32767.0, -1.0) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
        uint16_t v = le16(p);
        return normalized ? v / 65535.0 : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: return le32(p);
    default: {
        uint32_t u = le32(p);
        float v; std::memcpy(&v, &u, 4);
        return v;
    }
    }
}

AccessorView view_accessor(const tinygltf::Model& m, int index, const char* what, int want_comps_min,
                           int want_comps_max)
{
    if (index < 0 || (size_t)index >= m.accessors.size())
        fail(DYNEM_ERROR_FORMAT, std::string(what) + ": accessor " + std::to_string(index) + " out of range");
    const tinygltf::Accessor& a = m.accessors[index];
    AccessorView v;
    v.ctype = a.componentType;
    v.normalized = a.normalized;
    int cs = component_size(a.componentType);
    int comps = tinygltf::GetNumComponentsInType(a.type);
    if (cs == 0 || comps <= 0 || comps < want_comps_min || comps > want_comps_max)
        fail(DYNEM_ERROR_FORMAT, std::string(what) + ": accessor " + std::to_string(index) +
                                     " has an unexpected type/componentType");
    if (a.sparse.isSparse)
        fail(DYNEM_ERROR_UNSUPPORTED, std::string(what) + ": sparse accessors are not supported");
    v.comps = comps;
    v.count = a.count;
    if (a.count == 0) return v;
    if (a.bufferView < 0) { /* zeros, per the spec: nothing in the file bounds the count */
        if (a.count > DYNEM_ASSET_MAX_ZERO_ACCESSOR_COUNT)
            fail(DYNEM_ERROR_OVERFLOW, std::string(what) + ": accessor " + std::to_string(index) + " has no bufferView and count " +
                                           std::to_string(a.count) + " (more than the limit of " +
                                           std::to_string(DYNEM_ASSET_MAX_ZERO_ACCESSOR_COUNT) + " for all-zero accessors)");
        return v;
    }
    if ((size_t)a.bufferView >= m.bufferViews.size())
        fail(DYNEM_ERROR_FORMAT, std::string(what) + ": bufferView out of range");
    const tinygltf::BufferView& bv = m.bufferViews[a.bufferView];
    if (bv.buffer < 0 || (size_t)bv.buffer >= m.buffers.size())
        fail(DYNEM_ERROR_FORMAT, std::string(what) + ": buffer out of range");
    const std::vector<unsigned char>& buf = m.buffers[bv.buffer].data;
    uint64_t elem = (uint64_t)cs * (uint64_t)comps;
    uint64_t stride = bv.byteStride ? (uint64_t)bv.byteStride : elem;
    if (stride < elem) fail(DYNEM_ERROR_FORMAT, std::string(what) + ": byteStride smaller than the element");
    uint64_t view_off = bv.byteOffset, view_len = bv.byteLength, acc_off = a.byteOffset;
    if (view_off > buf.size() || view_len > buf.size() - view_off)
        fail(DYNEM_ERROR_FORMAT, std::string(what) + ": bufferView exceeds its buffer");
    /* count up to 2^32 and stride < 2^8·... : products stay far below 2^64 */
    uint64_t count = a.count;
    if (count > (1ull << 32)) fail(DYNEM_ERROR_OVERFLOW, std::string(what) + ": accessor count too large");
    uint64_t need = acc_off + (count - 1) * stride + elem;
    if (acc_off > view_len || need > view_len)
        fail(DYNEM_ERROR_FORMAT, std::string(what) + ": accessor " + std::to_string(index) + " (count " +
                                     std::to_string(count) + ") reads past its bufferView");
    v.base = buf.data() + view_off + acc_off;
    v.stride = stride;
    return v;
}

namespace {

/* ---- building the flat arrays -------------------------------------------------- */
struct Builder {
    AssetImpl* a;
    uint32_t max_vertices;
    bool force_smooth;

    uint32_t reserve_vertices(uint64_t n)
    {
        uint64_t total = a->positions.size() / 3 + n;
        if (total > max_vertices)
            fail(DYNEM_ERROR_OVERFLOW, "asset has more than " + std::to_string(max_vertices) + " vertices");
        return (uint32_t)(a->positions.size() / 3);
    }

    /* Smooth area-weighted normals for vertices [v0, v0+n) from triangles idx
     * (absolute), welded by exact position. flip: mirrored transform. */
    void smooth_normals(uint32_t v0, uint32_t n, const uint32_t* idx, uint64_t nidx, bool only_bad)
    {
        struct Key {
            uint32_t x, y, z;
            bool operator==(const Key& o) const { return x == o.x && y == o.y && z == o.z; }
        };
        struct Hash {
            size_t operator()(const Key& k) const
            {
                return (size_t)(k.x * 73856093u) ^ (size_t)(k.y * 19349663u) ^ (size_t)(k.z * 83492791u);
            }
        };
        std::unordered_map<Key, uint32_t, Hash> weld;
        std::vector<uint32_t> rep(n);
        const float* P = a->positions.data();
        for (uint32_t i = 0; i < n; ++i) {
            Key k;
            std::memcpy(&k.x, &P[3 * (v0 + i) + 0], 4);
            std::memcpy(&k.y, &P[3 * (v0 + i) + 1], 4);
            std::memcpy(&k.z, &P[3 * (v0 + i) + 2], 4);
            auto ins = weld.emplace(k, i);
            rep[i] = ins.first->second;
        }
        std::vector<double> acc(3 * (size_t)n, 0.0);
        for (uint64_t t = 0; t + 2 < nidx; t += 3) {
            uint32_t i0 = idx[t] - v0, i1 = idx[t + 1] - v0, i2 = idx[t + 2] - v0;
            const float *p0 = &P[3 * (v0 + i0)], *p1 = &P[3 * (v0 + i1)], *p2 = &P[3 * (v0 + i2)];
            double e1[3], e2[3], c[3];
            for (int k = 0; k < 3; ++k) e1[k] = (double)p1[k] - p0[k], e2[k] = (double)p2[k] - p0[k];
            c[0] = e1[1] * e2[2] - e1[2] * e2[1];
            c[1] = e1[2] * e2[0] - e1[0] * e2[2];
            c[2] = e1[0] * e2[1] - e1[1] * e2[0];
            if (!std::isfinite(c[0] + c[1] + c[2])) continue;
            for (uint32_t v : {i0, i1, i2})
                for (int k = 0; k < 3; ++k) acc[3 * rep[v] + k] += c[k];
        }
        float* N = a->normals.data();
        for (uint32_t i = 0; i < n; ++i) {
            float* dst = &N[3 * (v0 + i)];
            if (only_bad) {
                double l2 = (double)dst[0] * dst[0] + (double)dst[1] * dst[1] + (double)dst[2] * dst[2];
                if (std::isfinite(l2) && l2 > 1e-12) continue;
                a->pub.report.bad_normals++;
            }
            const double* s = &acc[3 * rep[i]];
            double len = std::sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
            for (int k = 0; k < 3; ++k) dst[k] = (len > 0 && std::isfinite(len)) ? (float)(s[k] / len) : 0.0f;
        }
    }

    void count_quality(uint32_t v0, uint32_t n, const uint32_t* idx, uint64_t nidx)
    {
        const float* P = a->positions.data();
        std::unordered_map<std::string, uint32_t> seen;
        seen.reserve(n);
        for (uint32_t i = 0; i < n; ++i) {
            const float* p = &P[3 * (v0 + i)];
            if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) {
                a->pub.report.nan_vertices++;
                float* nn = &a->normals[3 * (v0 + i)];
                nn[0] = nn[1] = nn[2] = 0;
                continue;
            }
            if (!seen.emplace(std::string(reinterpret_cast<const char*>(p), 12), i).second)
                a->pub.report.duplicate_vertices++;
        }
        std::vector<char> used(n, 0);
        for (uint64_t t = 0; t < nidx; ++t)
            if (idx[t] >= v0 && idx[t] - v0 < n) used[idx[t] - v0] = 1;
        for (uint32_t i = 0; i < n; ++i) a->pub.report.unreferenced_vertices += !used[i];
        for (uint64_t t = 0; t + 2 < nidx; t += 3) {
            uint32_t i0 = idx[t], i1 = idx[t + 1], i2 = idx[t + 2];
            const float *p0 = &P[3 * i0], *p1 = &P[3 * i1], *p2 = &P[3 * i2];
            double e1[3], e2[3];
            for (int k = 0; k < 3; ++k) e1[k] = (double)p1[k] - p0[k], e2[k] = (double)p2[k] - p0[k];
            double c0 = e1[1] * e2[2] - e1[2] * e2[1], c1 = e1[2] * e2[0] - e1[0] * e2[2],
                   c2 = e1[0] * e2[1] - e1[1] * e2[0];
            double area2 = c0 * c0 + c1 * c1 + c2 * c2;
            if (i0 == i1 || i1 == i2 || i0 == i2 || !(area2 > 0.0) || !std::isfinite(area2))
                a->pub.report.degenerate_triangles++;
        }
    }

    /* Appends one primitive instance; P/N/UV in object space already. */
    void finish_primitive(dynem_asset_primitive prim, uint32_t v0, uint32_t n, bool have_normals)
    {
        prim.first_vertex = v0;
        prim.vertex_count = n;
        const uint32_t* idx = a->indices.data() + prim.first_index;
        count_quality(v0, n, idx, prim.index_count);
        if (!have_normals || force_smooth) {
            smooth_normals(v0, n, idx, prim.index_count, false);
            a->pub.report.generated_normals++;
        } else {
            smooth_normals(v0, n, idx, prim.index_count, true);
        }
        /* NaN vertices keep zero normals */
        for (uint32_t i = 0; i < n; ++i) {
            const float* p = &a->positions[3 * (v0 + i)];
            if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
                a->normals[3 * (v0 + i)] = a->normals[3 * (v0 + i) + 1] = a->normals[3 * (v0 + i) + 2] = 0;
        }
        a->primitives.push_back(prim);
        a->pub.report.primitives++;
    }

    void add_indices(const AccessorView* iv, uint64_t vertex_count, uint32_t v0, dynem_asset_primitive* prim)
    {
        uint64_t n = iv ? iv->count : vertex_count;
        if (n % 3) fail(DYNEM_ERROR_FORMAT, "triangle primitive with " + std::to_string(n) + " indices (not a multiple of 3)");
        if (a->indices.size() + n > (uint64_t)UINT32_MAX) fail(DYNEM_ERROR_OVERFLOW, "too many indices");
        prim->first_index = (uint32_t)a->indices.size();
        prim->index_count = (uint32_t)n; /* push_back grows geometrically: linear over many primitives */
        for (uint64_t i = 0; i < n; ++i) {
            uint64_t k = iv ? (uint64_t)iv->get(i, 0) : i;
            if (k >= vertex_count)
                fail(DYNEM_ERROR_FORMAT, "index " + std::to_string(k) + " >= vertex count " + std::to_string(vertex_count));
            a->indices.push_back(v0 + (uint32_t)k);
        }
    }
};

/* glTF indices are UNSIGNED_BYTE, UNSIGNED_SHORT or UNSIGNED_INT, not normalized;
 * anything else (a signed -1 would become a huge index) is refused. */
void check_index_type(const AccessorView& iv, const std::string& what)
{
    bool is_unsigned = iv.ctype == TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE || iv.ctype == TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT ||
                       iv.ctype == TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
    if (!is_unsigned || iv.normalized)
        fail(DYNEM_ERROR_FORMAT, what + ": componentType " + std::to_string(iv.ctype) + (iv.normalized ? " normalized" : "") +
                                     " is not an index type (glTF allows only unsigned byte 5121, short 5123, int 5125)");
}

int find_attribute(const tinygltf::Primitive& p, const char* name)
{
    auto it = p.attributes.find(name);
    return it == p.attributes.end() ? -1 : it->second;
}

void import_primitive(Builder& b, const tinygltf::Model& m, int node, int mesh, int pi, const Mat4& world)
{
    const tinygltf::Primitive& p = m.meshes[mesh].primitives[pi];
    std::string where = "meshes[" + std::to_string(mesh) + "].primitives[" + std::to_string(pi) + "]";
    if (p.mode != TINYGLTF_MODE_TRIANGLES)
        fail(DYNEM_ERROR_UNSUPPORTED, where + ": mode " + std::to_string(p.mode) +
                                          " not supported (only TRIANGLES = 4)");
    int ipos = find_attribute(p, "POSITION");
    if (ipos < 0) fail(DYNEM_ERROR_FORMAT, where + ": no POSITION attribute");
    AssetImpl* a = b.a;
    AccessorView pos = view_accessor(m, ipos, (where + " POSITION").c_str(), 3, 3);
    uint32_t v0 = b.reserve_vertices(pos.count);
    uint32_t n = (uint32_t)pos.count;
    int inrm = b.force_smooth ? -1 : find_attribute(p, "NORMAL");
    int iuv = find_attribute(p, "TEXCOORD_0");
    AccessorView nrm, uv;
    if (inrm >= 0) {
        nrm = view_accessor(m, inrm, (where + " NORMAL").c_str(), 3, 3);
        if (nrm.count != pos.count) fail(DYNEM_ERROR_FORMAT, where + ": NORMAL count differs from POSITION count");
    }
    if (iuv >= 0) {
        uv = view_accessor(m, iuv, (where + " TEXCOORD_0").c_str(), 2, 2);
        if (uv.count != pos.count) fail(DYNEM_ERROR_FORMAT, where + ": TEXCOORD_0 count differs from POSITION count");
    }
    for (const AccessorView* v : {&pos, &nrm, &uv})
        if (v->comps && v->ctype != TINYGLTF_COMPONENT_TYPE_FLOAT) a->pub.report.quantized_accessors++;
    if (p.extensions.count("KHR_draco_mesh_compression")) a->pub.report.draco_primitives++;

    double nm[9], det;
    normal_matrix(world, nm, &det);
    a->positions.resize(3 * ((size_t)v0 + n));
    a->normals.resize(3 * ((size_t)v0 + n));
    a->texcoords.resize(2 * ((size_t)v0 + n));
    for (uint32_t i = 0; i < n; ++i) {
        double x = pos.get(i, 0), y = pos.get(i, 1), z = pos.get(i, 2);
        for (int r = 0; r < 3; ++r)
            a->positions[3 * ((size_t)v0 + i) + r] =
                (float)(world.m[r] * x + world.m[4 + r] * y + world.m[8 + r] * z + world.m[12 + r]);
        if (inrm >= 0) {
            double nx = nrm.get(i, 0), ny = nrm.get(i, 1), nz = nrm.get(i, 2), o[3];
            for (int r = 0; r < 3; ++r) o[r] = nm[r] * nx + nm[3 + r] * ny + nm[6 + r] * nz;
            double len = std::sqrt(o[0] * o[0] + o[1] * o[1] + o[2] * o[2]);
            for (int r = 0; r < 3; ++r)
                a->normals[3 * ((size_t)v0 + i) + r] = (len > 0 && std::isfinite(len)) ? (float)(o[r] / len) : 0.0f;
        }
        if (iuv >= 0) {
            a->texcoords[2 * ((size_t)v0 + i)] = (float)uv.get(i, 0);
            a->texcoords[2 * ((size_t)v0 + i) + 1] = (float)uv.get(i, 1);
        }
    }
    dynem_asset_primitive prim{};
    prim.node = node, prim.mesh = mesh, prim.primitive = pi, prim.material = p.material;
    prim.base_color_factor[0] = prim.base_color_factor[1] = prim.base_color_factor[2] = prim.base_color_factor[3] = 1;
    prim.base_color_image = -1;
    if (p.material >= 0 && (size_t)p.material < m.materials.size()) {
        const tinygltf::PbrMetallicRoughness& pbr = m.materials[p.material].pbrMetallicRoughness;
        for (size_t k = 0; k < 4 && k < pbr.baseColorFactor.size(); ++k) prim.base_color_factor[k] = (float)pbr.baseColorFactor[k];
        int tex = pbr.baseColorTexture.index;
        if (tex >= 0 && (size_t)tex < m.textures.size()) {
            int src = m.textures[tex].source;
            if (src >= 0 && (size_t)src < m.images.size()) prim.base_color_image = src;
            prim.base_color_texcoord = pbr.baseColorTexture.texCoord;
        }
    }
    if (p.indices >= 0) {
        AccessorView iv = view_accessor(m, p.indices, (where + " indices").c_str(), 1, 1);
        check_index_type(iv, where + " indices");
        b.add_indices(&iv, n, v0, &prim);
    } else {
        b.add_indices(nullptr, n, v0, &prim);
    }
    /* A flipped (mirroring) transform reverses the winding; keep front faces front. */
    if (det < 0)
        for (uint32_t t = prim.first_index; t + 2 < prim.first_index + prim.index_count; t += 3)
            std::swap(a->indices[t + 1], a->indices[t + 2]);
    b.finish_primitive(prim, v0, n, inrm >= 0);

    /* Baked transfer, if present (written by dynem_bake_write_glb): [vertex][channel][coeff]. */
    int bands = a->pub.transfer_bands, channels = a->pub.transfer_channels;
    if (bands > 0) {
        int coeffs = bands * bands, groups = (coeffs + 3) / 4, stride = coeffs * channels;
        static const char* const names[3] = {"_DYNEM_T", "_DYNEM_TG", "_DYNEM_TB"};
        a->transfer.resize((size_t)(v0 + n) * stride, 0.0f);
        double scale = a->quant_scale > 0 ? a->quant_scale : 1.0;
        for (int ch = 0; ch < channels; ++ch)
            for (int g = 0; g < groups; ++g) {
                int it = find_attribute(p, (names[ch] + std::to_string(g)).c_str());
                if (it < 0) continue;
                AccessorView tv = view_accessor(m, it, (where + " " + names[ch]).c_str(), 4, 4);
                if (tv.count != n) fail(DYNEM_ERROR_FORMAT, where + ": transfer count differs from POSITION count");
                for (uint32_t i = 0; i < n; ++i)
                    for (int c = 0; c < 4 && 4 * g + c < coeffs; ++c)
                        a->transfer[(size_t)(v0 + i) * stride + ch * coeffs + 4 * g + c] = (float)(tv.get(i, c) * scale);
            }
    }
}

void read_plane(AssetImpl* a, const tinygltf::Model& m, int mesh, const Mat4& world)
{
    if (m.meshes[mesh].primitives.empty()) return;
    const tinygltf::Primitive& p = m.meshes[mesh].primitives[0];
    int bands = a->pub.transfer_bands;
    int ipos = find_attribute(p, "POSITION");
    if (ipos < 0 || p.indices < 0 || bands <= 0) return;
    AccessorView pos = view_accessor(m, ipos, "plane POSITION", 3, 3);
    AccessorView iv = view_accessor(m, p.indices, "plane indices", 1, 1);
    check_index_type(iv, "plane indices");
    uint32_t n = (uint32_t)pos.count;
    int coeffs = bands * bands, groups = (coeffs + 3) / 4;
    a->plane_positions.resize(3 * (size_t)n);
    for (uint32_t i = 0; i < n; ++i) {
        double x = pos.get(i, 0), y = pos.get(i, 1), z = pos.get(i, 2);
        for (int r = 0; r < 3; ++r)
            a->plane_positions[3 * i + r] = (float)(world.m[r] * x + world.m[4 + r] * y + world.m[8 + r] * z + world.m[12 + r]);
    }
    for (uint64_t i = 0; i < iv.count; ++i) {
        uint64_t k = (uint64_t)iv.get(i, 0);
        if (k >= n) fail(DYNEM_ERROR_FORMAT, "plane index out of range");
        a->plane_indices.push_back((uint32_t)k);
    }
    a->plane_with.assign((size_t)n * coeffs, 0.0f);
    a->plane_without.assign((size_t)n * coeffs, 0.0f);
    for (int which = 0; which < 2; ++which)
        for (int g = 0; g < groups; ++g) {
            int it = find_attribute(p, ((which ? "_DYNEM_F" : "_DYNEM_T") + std::to_string(g)).c_str());
            if (it < 0) continue;
            AccessorView tv = view_accessor(m, it, "plane transfer", 4, 4);
            if (tv.count != n) fail(DYNEM_ERROR_FORMAT, "plane transfer count differs from POSITION count");
            std::vector<float>& dst = which ? a->plane_without : a->plane_with;
            for (uint32_t i = 0; i < n; ++i)
                for (int c = 0; c < 4 && 4 * g + c < coeffs; ++c)
                    dst[(size_t)i * coeffs + 4 * g + c] = (float)(tv.get(i, c) * (a->quant_scale > 0 ? a->quant_scale : 1.0));
        }
}

/* The roots plan_scene checked (gltf_validate.cpp), walked in tinygltf's model. */
void build_node(Builder& b, const tinygltf::Model& m, int node, const Mat4& parent)
{
    const tinygltf::Node& n = m.nodes[node];
    Mat4 world = mul(parent, node_matrix(n));
    if (n.mesh >= 0) {
        if (n.name == kPlaneName) {
            read_plane(b.a, m, n.mesh, world);
        } else {
            b.a->pub.report.nodes++;
            for (size_t pi = 0; pi < m.meshes[n.mesh].primitives.size(); ++pi)
                import_primitive(b, m, node, n.mesh, (int)pi, world);
        }
    }
    for (int c : n.children) build_node(b, m, c, world);
}

bool keep_image_bytes(tinygltf::Image* img, const int, std::string*, std::string*, int, int, const unsigned char* bytes,
                      int size, void*)
{
    img->image.assign(bytes, bytes + size); /* encoded bytes, not pixels */
    img->as_is = true;
    return true;
}

bool is_glb(const uint8_t* d, size_t n) { return n >= 4 && std::memcmp(d, "glTF", 4) == 0; }
bool is_draco(const uint8_t* d, size_t n) { return n >= 5 && std::memcmp(d, "DRACO", 5) == 0; }

void import_gltf(AssetImpl* a, Builder& b, const uint8_t* data, size_t size, const AssetDir& dir)
{
    json doc;
    const uint8_t* bin = nullptr;
    size_t bin_size = 0;
    if (is_glb(data, size)) {
        if (size < 20) fail(DYNEM_ERROR_FORMAT, "GLB shorter than its header");
        const uint32_t version = le32(data + 4), length = le32(data + 8), json_len = le32(data + 12),
                       json_type = le32(data + 16);
        if (version != 2) fail(DYNEM_ERROR_UNSUPPORTED, "GLB version " + std::to_string(version) + " (need 2)");
        if (length > size) fail(DYNEM_ERROR_FORMAT, "GLB truncated: header says " + std::to_string(length) +
                                                        " bytes, file has " + std::to_string(size));
        if (json_type != 0x4E4F534Au || (uint64_t)json_len + 20 > length)
            fail(DYNEM_ERROR_FORMAT, "GLB JSON chunk malformed");
        doc = parse_json_bounded(data + 20, json_len, "GLB JSON chunk");
        uint64_t next = 20 + (uint64_t)json_len;
        if (next + 8 <= length) {
            const uint32_t blen = le32(data + next), btype = le32(data + next + 4);
            if (btype == 0x004E4942u && next + 8 + blen <= length) bin = data + next + 8, bin_size = blen;
        }
    } else {
        if (!starts_like_json_object(data, size)) fail(DYNEM_ERROR_FORMAT, "not a glTF file (neither JSON nor a known magic)");
        doc = parse_json_bounded(data, size, "glTF JSON");
    }
    if (doc.is_discarded()) fail(DYNEM_ERROR_FORMAT, "not a glTF file (JSON parse error or wrong magic)");
    validate_document(doc);
    const std::vector<int> roots = scene_roots(doc);
    plan_scene(doc, roots);
    check_external_uris(doc, dir);
    validate_draco_ids(doc, bin, bin_size, is_glb(data, size), dir, b.max_vertices);

    tinygltf::TinyGLTF loader;
    loader.SetImageLoader(keep_image_bytes, nullptr);
    loader.SetFsCallbacks(confined_fs(dir));
    tinygltf::Model m;
    std::string err, warn;
    if (size > UINT32_MAX) fail(DYNEM_ERROR_OVERFLOW, "file larger than 4 GiB");
    bool ok = is_glb(data, size)
                  ? loader.LoadBinaryFromMemory(&m, &err, &warn, data, (unsigned)size, dir.path)
                  : loader.LoadASCIIFromString(&m, &err, &warn, reinterpret_cast<const char*>(data), (unsigned)size, dir.path);
    if (!ok) {
        while (!err.empty() && err.back() == '\n') err.pop_back();
        /* tinygltf turns its own exceptions into text: an allocation that failed in it is
         * still out of memory, not a malformed file */
        if (err.find("bad_alloc") != std::string::npos) throw std::bad_alloc();
        fail(DYNEM_ERROR_FORMAT, "glTF load failed: " + (err.empty() ? std::string("unknown error") : err));
    }
    if (!warn.empty()) dynem__logf(nullptr, DYNEM_LOG_WARN, "glTF: %s", warn.c_str());

    /* baked transfer metadata */
    if (doc.contains("extras") && doc["extras"].is_object() && doc["extras"].contains("dynem_transfer")) {
        const json& t = doc["extras"]["dynem_transfer"];
        if (!t.is_object()) fail(DYNEM_ERROR_FORMAT, "extras.dynem_transfer is not an object");
        a->pub.transfer_bands = json_int_in(t, "bands", 0, 1, DYNEM_BAKE_MAX_BANDS, "extras.dynem_transfer.bands");
        a->pub.transfer_channels = json_int_in(t, "colour_channels", 1, 1, 3, "extras.dynem_transfer.colour_channels");
        if (a->pub.transfer_channels == 2) fail(DYNEM_ERROR_FORMAT, "extras.dynem_transfer.colour_channels must be 1 or 3");
        if (t.contains("quantization_scale") && t["quantization_scale"].is_number()) {
            double q = t["quantization_scale"].get<double>();
            if (!(q > 0) || !(q <= FLT_MAX))
                fail(DYNEM_ERROR_FORMAT, "extras.dynem_transfer.quantization_scale must be a finite number > 0");
            a->quant_scale = (float)q;
        }
    }
    /* images: encoded bytes + uri + mime */
    for (const tinygltf::Image& img : m.images) {
        a->image_uris.push_back(img.uri);
        a->image_mimes.push_back(img.mimeType);
        a->image_bytes.push_back(img.image);
        a->image_present.push_back(!img.image.empty());
    }
    if (m.nodes.size() != array_size(doc, "nodes") || m.meshes.size() != array_size(doc, "meshes"))
        fail(DYNEM_ERROR_INTERNAL, "tinygltf's nodes/meshes differ from the JSON's");
    for (int r : roots) build_node(b, m, r, identity());
    if (a->primitives.empty()) fail(DYNEM_ERROR_NO_DATA, "no triangle meshes in the scene");

    a->source.has_doc = true;
    a->source.doc = std::move(doc);
    size_t nbuf = array_size(a->source.doc, "buffers");
    if (nbuf > m.buffers.size()) fail(DYNEM_ERROR_INTERNAL, "buffer count mismatch");
    a->source.nbuf = nbuf;
    a->source.model = std::make_shared<tinygltf::Model>(std::move(m));
}

void import_drc(AssetImpl* a, Builder& b, const uint8_t* data, size_t size)
{
    draco::DecoderBuffer db;
    db.Init(reinterpret_cast<const char*>(data), size);
    draco::Decoder dec;
    auto geom = draco::Decoder::GetEncodedGeometryType(&db);
    if (!geom.ok() || geom.value() != draco::TRIANGULAR_MESH)
        fail(DYNEM_ERROR_UNSUPPORTED, "Draco file is not a triangle mesh (point clouds are not supported)");
    auto res = dec.DecodeMeshFromBuffer(&db);
    if (!res.ok()) fail(DYNEM_ERROR_FORMAT, std::string("Draco decode failed: ") + res.status().error_msg());
    const draco::Mesh& mesh = *res.value();
    const draco::PointAttribute* pa = mesh.GetNamedAttribute(draco::GeometryAttribute::POSITION);
    if (!pa || pa->num_components() < 3) fail(DYNEM_ERROR_FORMAT, "Draco mesh without 3D positions");
    const draco::PointAttribute* na = mesh.GetNamedAttribute(draco::GeometryAttribute::NORMAL);
    const draco::PointAttribute* ta = mesh.GetNamedAttribute(draco::GeometryAttribute::TEX_COORD);
    /* Draco converts a bool attribute by loading its bytes as bool: any byte but 0/1 is
     * undefined behaviour (UBSan, tests/fuzz/fuzz_gltf.c); glTF has no bool type anyway. */
    for (const draco::PointAttribute* at : {pa, na, ta})
        if (at && (at->data_type() == draco::DT_BOOL || at->data_type() == draco::DT_INVALID))
            fail(DYNEM_ERROR_FORMAT, "Draco attribute '" + std::string(at->TypeToString(at->attribute_type())) +
                                         "' has no numeric type (bool or invalid)");
    uint32_t n = mesh.num_points();
    uint32_t v0 = b.reserve_vertices(n);
    a->positions.resize(3 * (size_t)n);
    a->normals.resize(3 * (size_t)n);
    a->texcoords.resize(2 * (size_t)n);
    for (uint32_t i = 0; i < n; ++i) {
        draco::PointIndex pi(i);
        pa->ConvertValue<float>(pa->mapped_index(pi), 3, &a->positions[3 * (size_t)i]);
        if (na && na->num_components() >= 3) na->ConvertValue<float>(na->mapped_index(pi), 3, &a->normals[3 * (size_t)i]);
        if (ta && ta->num_components() >= 2) ta->ConvertValue<float>(ta->mapped_index(pi), 2, &a->texcoords[2 * (size_t)i]);
    }
    dynem_asset_primitive prim{};
    prim.node = prim.mesh = prim.primitive = prim.material = -1;
    prim.base_color_factor[0] = prim.base_color_factor[1] = prim.base_color_factor[2] = prim.base_color_factor[3] = 1;
    prim.base_color_image = -1;
    prim.first_index = 0;
    if (mesh.num_faces() > UINT32_MAX / 3) fail(DYNEM_ERROR_OVERFLOW, "Draco mesh with too many faces");
    prim.index_count = mesh.num_faces() * 3;
    a->indices.resize(prim.index_count);
    /* Draco's sequential decoder does not check face indices against the point count
     * (found by tests/fuzz/fuzz_gltf.c): a wild one would be read past every array. */
    for (uint32_t f = 0; f < mesh.num_faces(); ++f)
        for (int k = 0; k < 3; ++k) {
            uint32_t v = mesh.face(draco::FaceIndex(f))[k].value();
            if (v >= n)
                fail(DYNEM_ERROR_FORMAT, "Draco face " + std::to_string(f) + ": index " + std::to_string(v) +
                                             " >= point count " + std::to_string(n));
            a->indices[3 * (size_t)f + k] = v;
        }
    a->pub.report.draco_primitives++;
    b.finish_primitive(prim, v0, n, na != nullptr);
}

void publish(AssetImpl* a)
{
    dynem_asset& p = a->pub;
    p.vertex_count = (uint32_t)(a->positions.size() / 3);
    p.index_count = (uint32_t)a->indices.size();
    p.positions = a->positions.data();
    p.normals = a->normals.data();
    p.texcoords = a->texcoords.data();
    p.indices = a->indices.data();
    p.primitive_count = (uint32_t)a->primitives.size();
    p.primitives = a->primitives.data();
    a->images.resize(a->image_uris.size());
    for (size_t i = 0; i < a->images.size(); ++i) {
        bool external = !a->image_uris[i].empty() && a->image_uris[i].rfind("data:", 0) != 0;
        a->images[i].uri = external ? a->image_uris[i].c_str() : nullptr;
        a->images[i].mime_type = a->image_mimes[i].c_str();
        a->images[i].data = a->image_present[i] ? a->image_bytes[i].data() : nullptr;
        a->images[i].size = a->image_present[i] ? a->image_bytes[i].size() : 0;
    }
    p.image_count = (uint32_t)a->images.size();
    p.images = a->images.data();
    if (p.transfer_bands > 0) {
        a->transfer.resize((size_t)p.vertex_count * p.transfer_bands * p.transfer_bands * p.transfer_channels, 0.0f);
        p.transfer = a->transfer.data();
    }
    if (!a->plane_positions.empty()) {
        p.plane.vertex_count = (uint32_t)(a->plane_positions.size() / 3);
        p.plane.index_count = (uint32_t)a->plane_indices.size();
        p.plane.positions = a->plane_positions.data();
        p.plane.indices = a->plane_indices.data();
        p.plane.transfer_with = a->plane_with.data();
        p.plane.transfer_without = a->plane_without.data();
    }
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (uint32_t i = 0; i < p.vertex_count; ++i) {
        const float* q = &a->positions[3 * (size_t)i];
        if (!std::isfinite(q[0]) || !std::isfinite(q[1]) || !std::isfinite(q[2])) continue;
        for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], q[k]), hi[k] = std::max(hi[k], q[k]);
    }
    for (int k = 0; k < 3; ++k) {
        p.bounds_min[k] = lo[k] <= hi[k] ? lo[k] : 0.0f;
        p.bounds_max[k] = lo[k] <= hi[k] ? hi[k] : 0.0f;
    }
    p.internal_ = a;
}

/* The caller's options, read within their struct_size (an older, smaller struct's
 * missing fields are the defaults). */
dynem_status read_opts(dynem_context* ctx, const dynem_asset_options* opts, dynem_asset** out, const char* fn,
                       dynem_asset_options* dst)
{
    if (!out) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: out is NULL", fn);
    return dynem__read_desc(ctx, dst, sizeof *dst, opts, "dynem_asset_options");
}

/* fn: the entry point and the input, as messages name them ("dynem_asset_load: 'x.glb'"). */
dynem_status load_common(dynem_context* ctx, const uint8_t* data, size_t size, const AssetDir& dir,
                         const dynem_asset_options& opts, dynem_asset** out, const char* fn)
{
    std::unique_ptr<AssetImpl> a;
    dynem_status st = guarded(ctx, fn, [&] {
        a.reset(new AssetImpl());
        Builder b{a.get(), kDefaultMaxVertices, false};
        if (opts.max_vertices) b.max_vertices = opts.max_vertices;
        if (opts.force_smooth_normals) b.force_smooth = true;
        if (size == 0) fail(DYNEM_ERROR_FORMAT, "empty file");
        if (is_draco(data, size))
            import_drc(a.get(), b, data, size);
        else
            import_gltf(a.get(), b, data, size, dir);
        publish(a.get());
    });
    if (st == DYNEM_OK) *out = &a.release()->pub;
    return st;
}

} // namespace

} // namespace dynem_gltf

using namespace dynem_gltf;

extern "C" {

dynem_status dynem_asset_load(dynem_context* ctx, const char* path, const dynem_asset_options* opts, dynem_asset** out)
{
    const char* fn = "dynem_asset_load";
    dynem_asset_options o;
    dynem_status st = read_opts(ctx, opts, out, fn, &o);
    if (st) return st;
    if (!path) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: path is NULL", fn);
    std::vector<uint8_t> bytes;
    AssetDir dir;
    st = guarded(ctx, fn, [&] {
        bytes = read_regular_file(path, std::string("'") + path + "'");
        std::string p(path);
        size_t slash = p.find_last_of('/');
        dir.path = slash == std::string::npos ? std::string(".") : slash == 0 ? std::string("/") : p.substr(0, slash);
        dir.real = real_path(dir.path);
        if (dir.real.empty()) fail(DYNEM_ERROR_IO, "cannot resolve the directory of '" + p + "': " + std::strerror(errno));
    });
    if (st) return st;
    std::string label; /* built inside guarded too: no exception may cross the C boundary */
    st = guarded(ctx, fn, [&] { label = std::string(fn) + ": '" + path + "'"; });
    if (st) return st;
    return load_common(ctx, bytes.data(), bytes.size(), dir, o, out, label.c_str());
}

dynem_status dynem_asset_load_memory(dynem_context* ctx, const void* data, size_t size, const dynem_asset_options* opts,
                                     dynem_asset** out)
{
    const char* fn = "dynem_asset_load_memory";
    dynem_asset_options o;
    dynem_status st = read_opts(ctx, opts, out, fn, &o);
    if (st) return st;
    if (!data && size) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: data is NULL", fn);
    static const uint8_t empty = 0;
    /* no directory: external uris resolve nowhere (resolve_uri says so) */
    return load_common(ctx, data ? static_cast<const uint8_t*>(data) : &empty, size, AssetDir{}, o, out, fn);
}

dynem_status dynem_asset_from_arrays(dynem_context* ctx, const float* positions, const float* normals,
                                     uint32_t vertex_count, const uint32_t* indices, uint32_t index_count,
                                     dynem_asset** out)
{
    const char* fn = "dynem_asset_from_arrays";
    if (!out || !positions || vertex_count == 0)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: NULL or empty argument", fn);
    if (!indices && vertex_count % 3)
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: non-indexed vertex count not a multiple of 3", fn);
    if (indices && (index_count == 0 || index_count % 3))
        return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: index count %u not a positive multiple of 3", fn,
                           index_count);
    std::unique_ptr<AssetImpl> a;
    dynem_status st = guarded(ctx, fn, [&] {
        a.reset(new AssetImpl());
        Builder b{a.get(), kDefaultMaxVertices, false};
        b.reserve_vertices(vertex_count);
        a->positions.assign(positions, positions + 3 * (size_t)vertex_count);
        a->normals.assign(3 * (size_t)vertex_count, 0.0f);
        if (normals) a->normals.assign(normals, normals + 3 * (size_t)vertex_count);
        a->texcoords.assign(2 * (size_t)vertex_count, 0.0f);
        dynem_asset_primitive prim{};
        prim.node = prim.mesh = prim.primitive = prim.material = -1;
        prim.base_color_factor[0] = prim.base_color_factor[1] = prim.base_color_factor[2] = prim.base_color_factor[3] = 1;
        prim.base_color_image = -1;
        prim.index_count = indices ? index_count : vertex_count;
        for (uint32_t i = 0; i < prim.index_count; ++i) {
            uint32_t k = indices ? indices[i] : i;
            if (k >= vertex_count) fail(DYNEM_ERROR_INVALID_ARGUMENT, "index out of range");
            a->indices.push_back(k);
        }
        b.finish_primitive(prim, 0, vertex_count, normals != nullptr);
        publish(a.get());
    });
    if (st == DYNEM_OK) *out = &a.release()->pub;
    return st;
}

void dynem_asset_free(dynem_asset* asset)
{
    if (!asset) return;
    delete static_cast<AssetImpl*>(asset->internal_);
}

} // extern "C"
