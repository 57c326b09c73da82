/* gltf_tinygltf.cpp — tinygltf's implementation (with its Draco decoder), compiled in this
 * one translation unit; the other glTF files include only its declarations. */
#define TINYGLTF_IMPLEMENTATION
#define TINYGLTF_ENABLE_DRACO
#include "gltf_internal.hpp"

/* Its percent-decoder is file-local to the implementation. */
std::string dynem_gltf::uri_decoded(const std::string& uri) { return tinygltf::dlib::urldecode(uri); }
