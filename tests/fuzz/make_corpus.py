#!/usr/bin/env python3
"""make_corpus.py — the seeds tests/fuzz/make_corpus.sh writes without the CLI:
Radiance .hdr and PFM variants (image corpus), and glTF variants derived from the CLI's
GLB files: .gltf with a data: uri, .gltf + external buffer in fuzz_gltf_files.c's input
layout, raw Draco (.drc) streams cut out of KHR_draco_mesh_compression GLBs.
usage: make_corpus.py images DIR | gltf GLB_DIR GLTF_DIR GLTF_FILES_DIR"""
import base64, json, math, os, struct, sys

SEPARATOR = b"\n#fuzz-file#\n"  # fuzz_gltf_files.c's FUZZ_FILE_SEPARATOR


def texel(x, y, c):
    return 0.05 + 0.9 * abs(math.sin(0.37 * x + 0.71 * y + 1.3 * c))


def rgbe(r, g, b):
    m = max(r, g, b)
    if m < 1e-32:
        return bytes(4)
    f, e = math.frexp(m)
    s = f * 256.0 / m
    return bytes([int(r * s), int(g * s), int(b * s), e + 128])


def hdr_header(w, h, extra=b"", ys=b"-"):
    return b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n" + extra + b"\n" + ys + b"Y %d +X %d\n" % (h, w)


def hdr_flat(w, h):
    return b"".join(rgbe(*(texel(x, y, c) for c in range(3))) for y in range(h) for x in range(w))


def hdr_rle(w, h):
    out = bytearray()
    for y in range(h):
        px = [rgbe(*(texel(x // 3, y, c) for c in range(3))) for x in range(w)]
        out += bytes([2, 2, w >> 8, w & 255])
        for ch in range(4):
            vals = [p[ch] for p in px]
            x = 0
            while x < w:  # runs where values repeat, literals elsewhere
                run = 1
                while x + run < w and run < 127 and vals[x + run] == vals[x]:
                    run += 1
                if run >= 3:
                    out += bytes([128 + run, vals[x]])
                    x += run
                else:
                    n = min(w - x, 128, 2)
                    out += bytes([n]) + bytes(vals[x:x + n])
                    x += n
    return bytes(out)


def hdr_old_repeat(w, h):
    out = bytearray()
    for y in range(h):
        out += rgbe(texel(0, y, 0), texel(0, y, 1), texel(0, y, 2))
        out += bytes([1, 1, 1, w - 1])  # old-style run: repeat the previous pixel
    return bytes(out)


def pfm(w, h, colour, little):
    ch = 3 if colour else 1
    head = b"%s\n%d %d\n%s\n" % (b"PF" if colour else b"Pf", w, h, b"-1.0" if little else b"1.0")
    fmt = "<f" if little else ">f"
    return head + b"".join(struct.pack(fmt, texel(x, y, c)) for y in range(h) for x in range(w) for c in range(ch))


def images(d):
    files = {
        "flat-4x3.hdr": hdr_header(4, 3) + hdr_flat(4, 3),
        "flat-bottom-up-5x2.hdr": hdr_header(5, 2, ys=b"+") + hdr_flat(5, 2),
        "rle-40x6.hdr": hdr_header(40, 6) + hdr_rle(40, 6),
        "rle-exposure-16x4.hdr": hdr_header(16, 4, b"EXPOSURE=2.5\nEXPOSURE=0.5\n") + hdr_rle(16, 4),
        "old-repeat-6x3.hdr": hdr_header(6, 3) + hdr_old_repeat(6, 3),
        "colour-le-8x4.pfm": pfm(8, 4, True, True),
        "colour-be-3x5.pfm": pfm(3, 5, True, False),
        "grey-le-7x2.pfm": pfm(7, 2, False, True),
        "grey-be-4x4.pfm": pfm(4, 4, False, False),
    }
    for name, data in files.items():
        with open(os.path.join(d, name), "wb") as f:
            f.write(data)


def read_glb(path):
    data = open(path, "rb").read()
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2, path
    at, doc, binary = 12, None, b""
    while at + 8 <= length:
        n, kind = struct.unpack_from("<II", data, at)
        chunk = data[at + 8:at + 8 + n]
        if kind == 0x4E4F534A:
            doc = json.loads(chunk.decode("utf-8").rstrip(" \0"))
        elif kind == 0x004E4942:
            binary = chunk
        at += 8 + n
    return doc, binary


def gltf_variants(glb_dir, gltf_dir, files_dir):
    for name in sorted(os.listdir(glb_dir)):
        if not name.endswith(".glb"):
            continue
        stem = name[:-4]
        doc, binary = read_glb(os.path.join(glb_dir, name))
        if not doc.get("buffers"):
            continue
        binary = binary[:doc["buffers"][0]["byteLength"]]  # the BIN chunk is padded to 4
        # self-contained .gltf: the BIN chunk as a base64 data: uri
        inline = json.loads(json.dumps(doc))
        inline["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(binary).decode()
        with open(os.path.join(gltf_dir, stem + "-data-uri.gltf"), "w") as f:
            json.dump(inline, f, separators=(",", ":"))
        # .gltf + external buffer (fuzz_gltf_files.c: part k is written as bK.bin)
        external = json.loads(json.dumps(doc))
        external["buffers"][0]["uri"] = "b1.bin"
        with open(os.path.join(files_dir, stem + "-external.fuzz"), "wb") as f:
            f.write(json.dumps(external, separators=(",", ":")).encode() + SEPARATOR + binary)
        # raw Draco streams
        for mesh in doc.get("meshes", []):
            for prim in mesh.get("primitives", []):
                ext = prim.get("extensions", {}).get("KHR_draco_mesh_compression")
                if ext:
                    view = doc["bufferViews"][ext["bufferView"]]
                    start = view.get("byteOffset", 0)
                    with open(os.path.join(gltf_dir, stem + ".drc"), "wb") as f:
                        f.write(binary[start:start + view["byteLength"]])
    # hand-written external-uri cases: percent-encoding, a sub-directory, two buffers, the
    # symlink and the file outside the directory (both must be refused), an image
    tri = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                          "min": [0, 0, 0], "max": [1, 1, 0]},
                         {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}],
           "bufferViews": [{"buffer": 0, "byteLength": 36}, {"buffer": 1, "byteLength": 6}],
           "buffers": [{"uri": "b1.bin", "byteLength": 36}, {"uri": "b%32.bin", "byteLength": 6}]}
    pos = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)
    idx = struct.pack("<3H", 0, 1, 2)
    cases = {"two-buffers-percent": (tri, [pos, idx])}
    for uri, label in (("link.bin", "symlink-outside"), ("../outside.bin", "dotdot-outside"),
                       ("sub/../b2.bin", "sub-dotdot"), ("sub", "directory")):
        d = json.loads(json.dumps(tri))
        d["buffers"][1]["uri"] = uri
        cases[label] = (d, [pos, idx])
    img = json.loads(json.dumps(tri))
    img["images"] = [{"uri": "b3.bin", "mimeType": "image/png"}]
    img["textures"] = [{"source": 0}]
    img["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    img["meshes"][0]["primitives"][0]["material"] = 0
    cases["image-uri"] = (img, [pos, idx, b"\x89PNG\r\n\x1a\n"])
    for label, (d, parts) in cases.items():
        with open(os.path.join(files_dir, label + ".fuzz"), "wb") as f:
            f.write(SEPARATOR.join([json.dumps(d, separators=(",", ":")).encode()] + parts))


if __name__ == "__main__":
    if sys.argv[1:2] == ["images"]:
        images(sys.argv[2])
    elif sys.argv[1:2] == ["gltf"]:
        gltf_variants(*sys.argv[2:5])
    else:
        sys.exit(__doc__)
