// make_corpus_drc.cpp — raw Draco seeds for the gltf fuzz corpus (run by
// tests/fuzz/make_corpus.sh, not part of the build): the encodings `dynem bake --draco`
// does not write (sequential connectivity; positions + normals + texcoords; 8-bit and
// 16-bit face indices) and a point cloud (refused, by its own message).
// usage: make_corpus_drc DIR
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>
#include <draco/point_cloud/point_cloud.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

static int add_attribute(draco::PointCloud* pc, draco::GeometryAttribute::Type type, int comps, int n, float seed)
{
    draco::GeometryAttribute ga;
    ga.Init(type, nullptr, comps, draco::DT_FLOAT32, false, sizeof(float) * comps, 0);
    int id = pc->AddAttribute(ga, true, n);
    for (int i = 0; i < n; ++i) {
        float v[3];
        for (int c = 0; c < comps; ++c) v[c] = std::sin(seed + 0.9f * i + 1.7f * c);
        pc->attribute(id)->SetAttributeValue(draco::AttributeValueIndex(i), v);
    }
    return id;
}

// A strip of n points, n-2 triangles.
static std::unique_ptr<draco::Mesh> strip_mesh(int n, bool normals, bool texcoords)
{
    auto mesh = std::make_unique<draco::Mesh>();
    mesh->set_num_points(n);
    add_attribute(mesh.get(), draco::GeometryAttribute::POSITION, 3, n, 0.1f);
    if (normals) add_attribute(mesh.get(), draco::GeometryAttribute::NORMAL, 3, n, 0.7f);
    if (texcoords) add_attribute(mesh.get(), draco::GeometryAttribute::TEX_COORD, 2, n, 1.3f);
    for (int i = 0; i + 2 < n; ++i) {
        draco::Mesh::Face f;
        f[0] = draco::PointIndex(i), f[1] = draco::PointIndex(i % 2 ? i + 2 : i + 1),
        f[2] = draco::PointIndex(i % 2 ? i + 1 : i + 2);
        mesh->AddFace(f);
    }
    return mesh;
}

static bool write(const std::string& path, const draco::EncoderBuffer& eb)
{
    FILE* f = std::fopen(path.c_str(), "wb");
    if (!f) return false;
    bool ok = std::fwrite(eb.data(), 1, eb.size(), f) == eb.size();
    return std::fclose(f) == 0 && ok;
}

static bool encode_mesh(const std::string& path, draco::Mesh& mesh, int method, int speed, int bits)
{
    draco::Encoder enc;
    enc.SetEncodingMethod(method);
    enc.SetSpeedOptions(speed, speed);
    if (bits) enc.SetAttributeQuantization(draco::GeometryAttribute::POSITION, bits);
    draco::EncoderBuffer eb;
    return enc.EncodeMeshToBuffer(mesh, &eb).ok() && write(path, eb);
}

int main(int argc, char** argv)
{
    if (argc != 2) {
        std::fprintf(stderr, "usage: %s DIR\n", argv[0]);
        return 2;
    }
    std::string d = argv[1];
    auto small = strip_mesh(12, true, true), big = strip_mesh(300, false, false), plain = strip_mesh(6, false, true);
    bool ok = encode_mesh(d + "/seq-pnt-12.drc", *small, draco::MESH_SEQUENTIAL_ENCODING, 10, 0) &&
              encode_mesh(d + "/seq-quantized-300.drc", *big, draco::MESH_SEQUENTIAL_ENCODING, 5, 11) &&
              encode_mesh(d + "/edgebreaker-pnt-12.drc", *small, draco::MESH_EDGEBREAKER_ENCODING, 0, 14) &&
              encode_mesh(d + "/edgebreaker-uv-6.drc", *plain, draco::MESH_EDGEBREAKER_ENCODING, 7, 0);
    draco::PointCloud pc;
    pc.set_num_points(5);
    add_attribute(&pc, draco::GeometryAttribute::POSITION, 3, 5, 0.3f);
    draco::Encoder enc;
    draco::EncoderBuffer eb;
    ok = ok && enc.EncodePointCloudToBuffer(pc, &eb).ok() && write(d + "/point-cloud-5.drc", eb);
    if (!ok) std::fprintf(stderr, "make_corpus_drc: an encode failed\n");
    return ok ? 0 : 1;
}
