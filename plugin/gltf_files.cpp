/* gltf_files.cpp — the importer's files: regular files only, read whole and size-capped;
 * external uris and tinygltf's file system confined to the asset's own directory. */
#include "gltf_internal.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>

namespace dynem_gltf {

constexpr uint64_t kMaxFileBytes = DYNEM_ASSET_MAX_FILE_BYTES;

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

namespace {

bool is_inside(const std::string& real, const std::string& dir_real)
{
    if (dir_real.empty() || real.size() <= dir_real.size() || real.compare(0, dir_real.size(), dir_real) != 0) return false;
    return dir_real.back() == '/' || real[dir_real.size()] == '/'; /* on a path-component boundary */
}

} // namespace

/* What a glTF uri names, after percent-decoding (glTF uris are URI-encoded, so
 * %2e%2e is ".."), joining to the asset's directory and resolving "..", "." and
 * symlinks: the real path of a regular file inside that directory, or a failure naming
 * the uri. `missing_ok`: a file that does not exist gives "" (images: tinygltf warns). */
std::string resolve_uri(const AssetDir& dir, const std::string& uri, const std::string& at, bool missing_ok)
{
    const std::string what = at + " '" + uri + "'";
    std::string decoded = uri_decoded(uri);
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

namespace {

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

} // namespace

tinygltf::FsCallbacks confined_fs(const AssetDir& dir)
{
    return tinygltf::FsCallbacks{&fs_exists, &fs_expand, &fs_read, &fs_write, const_cast<AssetDir*>(&dir)};
}

} // namespace dynem_gltf
