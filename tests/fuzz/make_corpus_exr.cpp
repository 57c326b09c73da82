// make_corpus_exr.cpp — writes the OpenEXR seeds of the image and em_file fuzz corpora
// (run by tests/fuzz/make_corpus.sh, not part of the build): images in the variants
// dynem_image_decode handles (scanline/tiled, NONE/RLE/ZIPS/ZIP/PIZ, half/float/uint,
// RGB/RGBA/Y, a layer prefix), EM files by dynem_em_write_exr and acquirer state files by
// dynem_acquirer_save (32×16 EM, the size fuzz_em_file.c's acquirer has), also
// re-encoded with the other lossless compressions the state loader accepts.
// usage: make_corpus_exr IMAGE_DIR EM_DIR
#include "dynem/acquire.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <ImfTiledOutputFile.h>
#include <half.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

using namespace OPENEXR_IMF_NAMESPACE;

static float texel(int x, int y, int c) { return 0.05f + 0.9f * std::fabs(std::sin(0.37f * x + 0.71f * y + 1.3f * c)); }

struct planes {
    std::vector<float> f;
    std::vector<half> h;
    std::vector<unsigned> u;
};

// Channels named by `names` (each one letter, optionally prefixed), of `type`.
static void write_image(const std::string& path, int W, int H, const std::vector<std::string>& names, PixelType type,
                        Compression comp, bool tiled)
{
    Header header(W, H);
    header.compression() = comp;
    if (tiled) header.setTileDescription(TileDescription(8, 8, ONE_LEVEL));
    std::vector<planes> data(names.size());
    FrameBuffer fb;
    for (size_t c = 0; c < names.size(); ++c) {
        header.channels().insert(names[c], Channel(type));
        planes& p = data[c];
        p.f.resize((size_t)W * H), p.h.resize((size_t)W * H), p.u.resize((size_t)W * H);
        for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x) {
                float v = names[c].back() == 'A' ? (float)((x + y) % 2) : texel(x, y, (int)c);
                p.f[(size_t)y * W + x] = v, p.h[(size_t)y * W + x] = half(v), p.u[(size_t)y * W + x] = (unsigned)(v * 100);
            }
        char* base = type == FLOAT ? (char*)p.f.data() : type == HALF ? (char*)p.h.data() : (char*)p.u.data();
        size_t bytes = type == HALF ? 2 : 4;
        fb.insert(names[c], Slice(type, base, bytes, bytes * W));
    }
    if (tiled) {
        TiledOutputFile out(path.c_str(), header);
        out.setFrameBuffer(fb);
        out.writeTiles(0, out.numXTiles() - 1, 0, out.numYTiles() - 1);
    } else {
        OutputFile out(path.c_str(), header);
        out.setFrameBuffer(fb);
        out.writePixels(H);
    }
}

// The same file (all float channels, attributes kept) with another compression.
static void recompress(const std::string& in_path, const std::string& out_path, Compression comp)
{
    InputFile in(in_path.c_str());
    Header header = in.header();
    header.compression() = comp;
    const Imath::Box2i dw = header.dataWindow();
    int W = dw.max.x - dw.min.x + 1, H = dw.max.y - dw.min.y + 1;
    std::vector<std::vector<float>> store;
    FrameBuffer fb;
    for (ChannelList::ConstIterator it = header.channels().begin(); it != header.channels().end(); ++it) {
        store.emplace_back((size_t)W * H);
        fb.insert(it.name(), Slice(FLOAT, (char*)store.back().data(), 4, 4 * (size_t)W));
    }
    in.setFrameBuffer(fb);
    in.readPixels(dw.min.y, dw.max.y);
    OutputFile out(out_path.c_str(), header);
    out.setFrameBuffer(fb);
    out.writePixels(H);
}

static int write_em_files(const std::string& dir)
{
    const int W = 32, H = 16;
    std::vector<float> colour((size_t)W * H * 3), depth((size_t)W * H);
    std::vector<uint8_t> known((size_t)W * H);
    for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
            size_t i = (size_t)y * W + x;
            known[i] = (x * 7 + y * 3) % 5 != 0;
            for (int c = 0; c < 3; ++c) colour[3 * i + c] = known[i] ? texel(x, y, c) : 0.0f;
            depth[i] = known[i] ? 1.0f + 0.1f * (float)((x + y) % 9) : 0.0f;
        }
    dynem_em_view em = {W, H, colour.data(), depth.data(), known.data(), {0.25f, 1.5f, -0.5f}, 0};
    if (dynem_em_write_exr(nullptr, (dir + "/em-32x16.exr").c_str(), &em)) return 1;
    dynem_acquirer_desc desc = {};
    desc.em_width = W, desc.em_height = H;
    dynem_context* ctx = nullptr;
    dynem_acquirer* acq = nullptr;
    if (dynem_context_create(nullptr, &ctx) || dynem_acquirer_create(ctx, &desc, &acq)) return 1;
    std::string empty = dir + "/state-empty-32x16.exr", full = dir + "/state-32x16.exr";
    int bad = dynem_acquirer_save(acq, empty.c_str()) || dynem_acquirer_set_em(acq, &em) ||
              dynem_acquirer_save(acq, full.c_str());
    dynem_acquirer_destroy(acq);
    dynem_context_destroy(ctx);
    if (bad) return 1;
    recompress(full, dir + "/state-32x16-zip.exr", ZIP_COMPRESSION);
    recompress(full, dir + "/state-32x16-rle.exr", RLE_COMPRESSION);
    recompress(full, dir + "/state-32x16-piz.exr", PIZ_COMPRESSION);
    return 0;
}

int main(int argc, char** argv)
{
    if (argc != 3) {
        std::fprintf(stderr, "usage: %s IMAGE_DIR EM_DIR\n", argv[0]);
        return 2;
    }
    std::string img = argv[1];
    try {
        write_image(img + "/rgb-float-none.exr", 16, 8, {"R", "G", "B"}, FLOAT, NO_COMPRESSION, false);
        write_image(img + "/rgb-half-zip.exr", 24, 20, {"R", "G", "B"}, HALF, ZIP_COMPRESSION, false);
        write_image(img + "/rgba-half-piz.exr", 16, 16, {"A", "B", "G", "R"}, HALF, PIZ_COMPRESSION, false);
        write_image(img + "/y-float-rle.exr", 9, 7, {"Y"}, FLOAT, RLE_COMPRESSION, false);
        write_image(img + "/rgb-uint-zips.exr", 8, 5, {"R", "G", "B"}, UINT, ZIPS_COMPRESSION, false);
        write_image(img + "/rgb-half-tiled-zip.exr", 20, 12, {"R", "G", "B"}, HALF, ZIP_COMPRESSION, true);
        write_image(img + "/layer-rgb-float-none.exr", 6, 4, {"diffuse.R", "diffuse.G", "diffuse.B"}, FLOAT,
                    NO_COMPRESSION, false);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "make_corpus_exr: %s\n", e.what());
        return 1;
    }
    int rc = write_em_files(argv[2]);
    if (rc) std::fprintf(stderr, "make_corpus_exr: EM/state files: %s\n", dynem_last_error());
    return rc;
}
