/* gltf_shim.cpp — the only C++ in libdynem: tinygltf (+ Draco) import into flat arrays
 * (dynem/asset.h) and the baked-glb writer (dynem_bake_write_glb, dynem/bake.h).
 *
 * Why C++: tinygltf and Draco are C++ libraries. Everything crosses the boundary as
 * plain C structs; every entry point catches all exceptions.
 *
 * Why the writer edits JSON instead of using tinygltf's writer: the output must keep
 * the original content (unknown extensions, extras, Draco-compressed primitives) as it
 * was; tinygltf's model drops what it does not know and holds decoded Draco data. So the
 * source document is kept as nlohmann::json and extended, and the buffers are merged
 * into one GLB BIN chunk. tinygltf still does the reading (buffers, data URIs, Draco).
 *
 * Robustness: tinygltf trusts some indices (notably in its Draco path), so the JSON is
 * checked structurally first (validate_document); every accessor read below is bounds-
 * checked in 64-bit arithmetic against its buffer view and buffer. */
#define TINYGLTF_IMPLEMENTATION
#define TINYGLTF_ENABLE_DRACO
#define TINYGLTF_NO_STB_IMAGE       /* images are carried as encoded bytes, not decoded */
#define TINYGLTF_NO_STB_IMAGE_WRITE /* we write with our own JSON editing, not tinygltf */
#include <tiny_gltf.h>

#include <draco/compression/decode.h>
#include <draco/compression/expert_encode.h>
#include <draco/mesh/mesh.h>

extern "C" {
#include "dynem/asset.h"
#include "dynem/bake.h"
#include "internal.h"
}

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cfloat>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <new>
#include <set>
#include <string>
#include <unordered_map>
#include <vector>

using json = nlohmann::json;

namespace {

constexpr uint32_t kDefaultMaxVertices = 50000000u;
constexpr uint64_t kMaxFileBytes = DYNEM_ASSET_MAX_FILE_BYTES;
const char* const kPlaneName = "_DYNEM_PLANE";

struct Failure {
    dynem_status status;
    std::string message;
};

[[noreturn]] void fail(dynem_status st, const std::string& msg) { throw Failure{st, msg}; }

/* ---- files: regular files only, read whole, size-capped --------------------------- */

/* The bytes of the regular file at path; `what` names it in messages. Directories,
 * FIFOs, devices and files that report size 0 (/proc) are refused before reading:
 * O_NONBLOCK keeps a FIFO from blocking the open, fstat's size bounds the read. */
std::vector<uint8_t> read_regular_file(const std::string& path, const std::string& what)
{
    int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) fail(DYNEM_ERROR_IO, "cannot open " + what + ": " + std::strerror(errno));
    std::unique_ptr<int, void (*)(int*)> guard(&fd, [](int* f) { ::close(*f); });
    struct stat st;
    if (::fstat(fd, &st) != 0) fail(DYNEM_ERROR_IO, "cannot stat " + what + ": " + std::strerror(errno));
    if (S_ISDIR(st.st_mode)) fail(DYNEM_ERROR_IO, what + " is a directory, not a file");
    if (!S_ISREG(st.st_mode)) fail(DYNEM_ERROR_IO, what + " is not a regular file (a FIFO, device or socket)");
    if (st.st_size == 0) fail(DYNEM_ERROR_FORMAT, what + " is empty (or a special file that reports size 0, e.g. in /proc)");
    if ((uint64_t)st.st_size > kMaxFileBytes)
        fail(DYNEM_ERROR_OVERFLOW, what + " has " + std::to_string((uint64_t)st.st_size) + " bytes, more than the limit of " +
                                       std::to_string(kMaxFileBytes));
    std::vector<uint8_t> bytes((size_t)st.st_size);
    size_t got = 0;
    while (got < bytes.size()) {
        ssize_t n = ::read(fd, bytes.data() + got, bytes.size() - got);
        if (n < 0 && errno == EINTR) continue;
        if (n < 0) fail(DYNEM_ERROR_IO, "cannot read " + what + ": " + std::strerror(errno));
        if (n == 0) fail(DYNEM_ERROR_IO, "cannot read " + what + ": it shrank while being read");
        got += (size_t)n;
    }
    return bytes;
}

/* ---- external resources: only files inside the asset's own directory -------------- */

/* realpath() as a string, "" when it cannot be resolved (errno set). */
std::string real_path(const std::string& path)
{
    char* r = ::realpath(path.c_str(), nullptr);
    if (!r) return std::string();
    std::string s(r);
    std::free(r);
    return s;
}

bool is_inside(const std::string& real, const std::string& dir_real)
{
    if (dir_real.empty() || real.size() <= dir_real.size() || real.compare(0, dir_real.size(), dir_real) != 0) return false;
    return dir_real.back() == '/' || real[dir_real.size()] == '/'; /* on a path-component boundary */
}

/* The directory external uris resolve in (realpath'd once); empty for memory loads,
 * where no external uri resolves. */
struct AssetDir {
    std::string path, real;
};

/* What a glTF uri names, after percent-decoding (glTF uris are URI-encoded, so
 * %2e%2e is ".."), joining to the asset's directory and resolving "..", "." and
 * symlinks: the real path of a regular file inside that directory, or a failure naming
 * the uri. `missing_ok`: a file that does not exist gives "" (images: tinygltf warns). */
std::string resolve_uri(const AssetDir& dir, const std::string& uri, const std::string& at, bool missing_ok)
{
    const std::string what = at + " '" + uri + "'";
    std::string decoded = tinygltf::dlib::urldecode(uri);
    if (decoded.empty()) fail(DYNEM_ERROR_FORMAT, what + " is empty");
    if (decoded[0] == '/' || decoded[0] == '\\') fail(DYNEM_ERROR_FORMAT, what + " is an absolute path (external files must be relative to the asset)");
    size_t colon = decoded.find(':'), slash = decoded.find('/');
    if (colon != std::string::npos && (slash == std::string::npos || colon < slash))
        fail(DYNEM_ERROR_UNSUPPORTED, what + " has a scheme; only data: URIs and relative paths are supported");
    if (dir.real.empty()) fail(DYNEM_ERROR_FORMAT, what + ": an external file needs the asset loaded from a file (dynem_asset_load)");
    std::string real = real_path(dir.path + "/" + decoded);
    if (real.empty()) {
        if (errno == ENOENT && missing_ok) return std::string();
        fail(DYNEM_ERROR_FORMAT, "cannot load " + what + ": " + std::strerror(errno));
    }
    if (real == dir.real) fail(DYNEM_ERROR_FORMAT, what + " names the asset's directory, not a file");
    if (!is_inside(real, dir.real))
        fail(DYNEM_ERROR_FORMAT, what + " resolves to '" + real + "', outside the asset's directory '" + dir.real + "'");
    struct stat st;
    if (::stat(real.c_str(), &st) != 0 || !S_ISREG(st.st_mode))
        fail(DYNEM_ERROR_FORMAT, what + " is not a regular file");
    return real;
}

/* Every external buffer and image uri of the document, checked before tinygltf reads
 * any (its own messages would not say why, and it would read outside). */
void check_external_uris(const json& doc, const AssetDir& dir)
{
    for (const char* key : {"buffers", "images"}) {
        auto arr = doc.find(key);
        if (arr == doc.end() || !arr->is_array()) continue;
        for (size_t i = 0; i < arr->size(); ++i) {
            const json& o = (*arr)[i];
            if (!o.is_object() || !o.contains("uri")) continue;
            std::string at = std::string(key) + "[" + std::to_string(i) + "].uri";
            if (!o["uri"].is_string()) fail(DYNEM_ERROR_FORMAT, at + " is not a string");
            const std::string uri = o["uri"].get<std::string>();
            if (uri.rfind("data:", 0) == 0) continue;
            resolve_uri(dir, uri, at, std::strcmp(key, "images") == 0);
        }
    }
}

/* tinygltf's file system, confined: it sees only regular files inside the asset's
 * directory (its FindFile also tries the working directory; that resolves outside and
 * is refused here too), read by read_regular_file. */
bool fs_exists(const std::string& path, void* user)
{
    const AssetDir* dir = static_cast<const AssetDir*>(user);
    std::string real = real_path(path);
    return !real.empty() && is_inside(real, dir->real);
}
std::string fs_expand(const std::string& path, void*) { return path; } /* no ~ or $VAR expansion */
bool fs_read(std::vector<unsigned char>* out, std::string* err, const std::string& path, void* user)
{
    const AssetDir* dir = static_cast<const AssetDir*>(user);
    try {
        std::string real = real_path(path);
        if (real.empty() || !is_inside(real, dir->real)) fail(DYNEM_ERROR_FORMAT, "'" + path + "' is outside the asset's directory");
        *out = read_regular_file(real, "'" + path + "'");
        return true;
    } catch (const Failure& f) {
        if (err) *err += f.message;
    } catch (const std::bad_alloc&) {
        if (err) *err += "out of memory";
    }
    return false;
}
bool fs_write(std::string* err, const std::string&, const std::vector<unsigned char>&, void*)
{
    if (err) *err += "the importer writes no files";
    return false;
}
tinygltf::FsCallbacks confined_fs(const AssetDir& dir)
{
    return tinygltf::FsCallbacks{&fs_exists, &fs_expand, &fs_read, &fs_write, const_cast<AssetDir*>(&dir)};
}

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

/* ---- checked accessor reads ------------------------------------------------------ */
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

struct AccessorView {
    const uint8_t* base = nullptr; /* NULL: all zeros (accessor without buffer view) */
    uint64_t count = 0, stride = 0;
    int comps = 0, ctype = 0;
    bool normalized = false;
    double get(uint64_t i, int c) const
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
            int16_t v; std::memcpy(&v, p, 2);
            return normalized ? std::max(v / 32767.0, -1.0) : v;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
            uint16_t v; std::memcpy(&v, p, 2);
            return normalized ? v / 65535.0 : v;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
            uint32_t v; std::memcpy(&v, p, 4);
            return v;
        }
        default: {
            float v; std::memcpy(&v, p, 4);
            return v;
        }
        }
    }
};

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
bool is_index(const json& o, const char* key, size_t limit)
{
    auto it = o.find(key);
    if (it == o.end()) return true;
    return it->is_number_integer() && it->get<int64_t>() >= 0 && (uint64_t)it->get<int64_t>() < limit;
}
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

void plan_scene(const json& doc, const std::vector<int>& roots)
{
    ScenePlan plan{doc, std::vector<char>(array_size(doc, "nodes"), 0)};
    for (int r : roots) plan.visit((size_t)r, 0);
}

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
        uint32_t version, length, json_len, json_type;
        std::memcpy(&version, data + 4, 4);
        std::memcpy(&length, data + 8, 4);
        std::memcpy(&json_len, data + 12, 4);
        std::memcpy(&json_type, data + 16, 4);
        if (version != 2) fail(DYNEM_ERROR_UNSUPPORTED, "GLB version " + std::to_string(version) + " (need 2)");
        if (length > size) fail(DYNEM_ERROR_FORMAT, "GLB truncated: header says " + std::to_string(length) +
                                                        " bytes, file has " + std::to_string(size));
        if (json_type != 0x4E4F534Au || (uint64_t)json_len + 20 > length)
            fail(DYNEM_ERROR_FORMAT, "GLB JSON chunk malformed");
        doc = parse_json_bounded(data + 20, json_len, "GLB JSON chunk");
        uint64_t next = 20 + (uint64_t)json_len;
        if (next + 8 <= length) {
            uint32_t blen, btype;
            std::memcpy(&blen, data + next, 4);
            std::memcpy(&btype, data + next + 4, 4);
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
    prim.index_count = mesh.num_faces() * 3;
    a->indices.resize(prim.index_count);
    for (uint32_t f = 0; f < mesh.num_faces(); ++f)
        for (int k = 0; k < 3; ++k) a->indices[3 * (size_t)f + k] = mesh.face(draco::FaceIndex(f))[k].value();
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

/* ---- writer ---------------------------------------------------------------------- */
struct GlbWriter {
    json doc;
    std::vector<uint8_t> bin;
    float quant_scale = 0; /* > 0: transfer as normalized SHORT, value = q/32767 · scale */

    size_t append(const void* data, size_t n)
    {
        while (bin.size() % 8) bin.push_back(0);
        size_t off = bin.size();
        const uint8_t* p = static_cast<const uint8_t*>(data);
        bin.insert(bin.end(), p, p + n);
        return off;
    }
    int add_view(const void* data, size_t n, int target)
    {
        size_t off = append(data, n);
        json v = {{"buffer", 0}, {"byteOffset", off}, {"byteLength", n}};
        if (target) v["target"] = target;
        doc["bufferViews"].push_back(v);
        return (int)doc["bufferViews"].size() - 1;
    }
    int add_accessor(const void* data, size_t count, int ctype, const char* type, int comps, int target,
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
    void add_transfer(json& attrs, const char* prefix, const float* t, size_t count, int coeffs, int stride)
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
};

/* ---- Draco writer (KHR_draco_mesh_compression) ----------------------------------- */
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
    const std::string label = std::string(fn) + ": '" + path + "'";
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
