#!/usr/bin/env python3
"""fuzz_sequence_seeds.py DYNEM OUT_DIR [PNG_OUT_DIR] — the seed corpora of fuzz_sequence (and
of fuzz_sequence_png, the PNG files alone, in PNG_OUT_DIR): small bundles
(fuzz_sequence.c's format: NAME "\\n" CONTENT, entries joined by "\\n--file--\\n") of the
three layouts `dynem replay` reads.

- synthetic: sequence.json as `dynem synth --frames 2` writes it, its colour frames cut to
  8x6 NV21 and its point files to their first 48 points;
- 7-Scenes and TUM: 640x480 16-bit depth PNGs (the size replay expects, mostly zero so
  they compress to a few hundred bytes), 64x48 colour PNGs (RGB, grey, palette, RGBA),
  poses taken from the synthetic sequence, lists and intrinsics as the datasets write them;
  plus a few near-misses (8-bit depth, odd colour size, another aspect).
PNG files are written here with zlib (no dependency); the replay side reads them with
libpng."""
import json
import os
import struct
import subprocess
import sys
import tempfile
import zlib

SEP = b"\n--file--\n"


def bundle(files):
    return SEP.join(name.encode() + b"\n" + data for name, data in files)


def png(width, height, colour_type, bit_depth, rows, palette=None):
    def chunk(kind, data):
        c = kind + data
        return struct.pack(">I", len(data)) + c + struct.pack(">I", zlib.crc32(c) & 0xFFFFFFFF)
    raw = b"".join(b"\0" + r for r in rows)
    out = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, bit_depth, colour_type, 0, 0, 0))
    if palette:
        out += chunk(b"PLTE", palette)
    return out + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")


def depth_png(width=640, height=480, bit_depth=16, mm=1500):
    rows = []
    for y in range(height):
        if bit_depth == 16:
            # a measured block in the centre, the rest 0 = no measurement
            row = b"".join(struct.pack(">H", mm + x if 200 <= x < 440 and 160 <= y < 320 else 0) for x in range(width))
        else:
            row = bytes(100 if 200 <= x < 440 else 0 for x in range(width))
        rows.append(row)
    return png(width, height, 0, bit_depth, rows)


def colour_png(width=64, height=48, kind="rgb"):
    if kind == "rgb":
        rows = [bytes(v for x in range(width) for v in (x * 4 % 256, y * 5 % 256, 128)) for y in range(height)]
        return png(width, height, 2, 8, rows)
    if kind == "rgba":
        rows = [bytes(v for x in range(width) for v in (x * 4 % 256, y * 5 % 256, 90, 200)) for y in range(height)]
        return png(width, height, 6, 8, rows)
    if kind == "grey":
        return png(width, height, 0, 8, [bytes((x + y) % 256 for x in range(width)) for y in range(height)])
    palette = bytes(v for i in range(4) for v in (i * 60, 255 - i * 60, 100))
    return png(width, height, 3, 8, [bytes((x // 8 + y // 8) % 4 for x in range(width)) for y in range(height)], palette)


def pose_text(col_major):
    m = [[col_major[c * 4 + r] for c in range(4)] for r in range(4)]
    return "".join(" ".join("%.7e" % v for v in row) + "\n" for row in m).encode()


def synth_sequence(dynem):
    with tempfile.TemporaryDirectory() as d:
        subprocess.run([dynem, "synth", d, "--frames", "2"], check=True, stdout=subprocess.DEVNULL)
        seq = json.load(open(os.path.join(d, "sequence.json")))
        points = [open(os.path.join(d, f["depth_file"]), "rb").read()[: 48 * 16] for f in seq["frames"]]
    return seq, points


def synth_bundles(seq, points):
    seq = json.loads(json.dumps(seq))
    seq["colour"]["width"], seq["colour"]["height"] = 8, 6
    nv21 = bytes((i * 7) % 256 for i in range(8 * 6 * 3 // 2))
    files = [("sequence.json", json.dumps(seq).encode())]
    for f, p in zip(seq["frames"], points):
        files += [(f["depth_file"], p), (f["colour_file"], nv21)]
    yield "synth-2frames", bundle(files)
    one = json.loads(json.dumps(seq))
    one["frames"] = one["frames"][:1]
    one["depth"]["intrinsics"].pop("distortion")
    yield "synth-1frame-compact", bundle([("sequence.json", json.dumps(one, separators=(",", ":")).encode()),
                                          (one["frames"][0]["depth_file"], points[0][:160]),
                                          (one["frames"][0]["colour_file"], nv21)])
    yield "synth-bad-sizes", bundle([("sequence.json", json.dumps(seq).encode()),
                                     (seq["frames"][0]["depth_file"], points[0][:100]),
                                     (seq["frames"][0]["colour_file"], nv21[:50])])


K_TEXT = b"585 0 320\n0 585 240\n0 0 1\n"


def scenes_bundles(seq):
    poses = [f["depth_pose"] for f in seq["frames"]]
    d16 = depth_png()
    files = []
    for i, (p, kind) in enumerate(zip(poses, ["rgb", "palette"])):
        files += [("frame-%06d.pose.txt" % i, pose_text(p)), ("frame-%06d.depth.png" % i, d16),
                  ("frame-%06d.color.png" % i, colour_png(kind=kind))]
    yield "7scenes-2frames", bundle(files + [("camera-intrinsics.txt", K_TEXT)])
    yield "7scenes-no-intrinsics-grey", bundle([("frame-000000.pose.txt", pose_text(poses[0])),
                                                ("frame-000000.depth.png", d16),
                                                ("frame-000000.color.png", colour_png(kind="grey"))])
    yield "7scenes-near-misses", bundle([("frame-1.pose.txt", pose_text(poses[0])),
                                         ("frame-1.depth.png", depth_png(bit_depth=8)),
                                         ("frame-1.color.png", colour_png(63, 48)),
                                         ("frame-000001.pose.txt", b"1 0 0 0\n0 1 0 0\n0 0 1 nan\n0 0 0 1\n"),
                                         ("frame-000001.depth.png", d16),
                                         ("frame-000001.color.png", colour_png(64, 64, "rgba")),
                                         ("frame-000002.color.png", colour_png()),
                                         ("camera-intrinsics.txt", b"585 0 320 0 585 240 0 0\n")])


def tum_bundles(seq):
    d16 = depth_png()
    t0 = 1305031102.175304
    rgb = "# color images\n# file: 'x.bag'\n# timestamp filename\n"
    depth = "# depth maps\n# timestamp filename\n"
    gt = "# ground truth trajectory\n# timestamp tx ty tz qx qy qz qw\n"
    for i in range(2):
        rgb += "%.6f rgb/%.6f.png\n" % (t0 + 0.033 * i, t0 + 0.033 * i)
        depth += "%.6f depth/%.6f.png\n" % (t0 + 0.033 * i + 0.004, t0 + 0.033 * i + 0.004)
        gt += "%.4f 1.3405 0.6266 1.6575 0.6574 0.6126 -0.2949 -0.3248\n" % (t0 + 0.033 * i + 0.001)
    # TUM names its files rgb/T.png: here (no subdirectories in a bundle) they are flat
    rgb_flat = rgb.replace("rgb/", "rgb-")
    depth_flat = depth.replace("depth/", "depth-")
    files = [("rgb.txt", rgb_flat.encode()), ("depth.txt", depth_flat.encode()), ("groundtruth.txt", gt.encode())]
    for line in rgb_flat.splitlines():
        if line and line[0] != "#":
            files.append((line.split()[1], colour_png()))
    for line in depth_flat.splitlines():
        if line and line[0] != "#":
            files.append((line.split()[1], d16))
    yield "tum-2frames", bundle(files)
    yield "tum-intrinsics-crlf", bundle([(n, d.replace(b"\n", b"\r\n") if n.endswith(".txt") else d) for n, d in files]
                                        + [("camera-intrinsics.txt", b"525 0 319.5 0 525 239.5 0 0 1\n")])
    yield "tum-bad-values", bundle([("rgb.txt", b"1 a.png\ninf b.png\n"), ("depth.txt", b"1 d.png\n"),
                                    ("groundtruth.txt", b"1 0 0 0 0 0 0 0\n")])


def png_seeds():
    """fuzz_sequence_png's inputs: a selector byte (0 depth any size, 1 depth 640x480, 2 RGB,
    3 RGBA) and the file."""
    yield "depth-640x480", bytes([1]) + depth_png()
    yield "depth-any-64x48", bytes([0]) + depth_png(64, 48)
    yield "depth-8bit", bytes([0]) + depth_png(32, 24, bit_depth=8)
    for kind in ("rgb", "rgba", "grey", "palette"):
        yield "colour-%s-rgb8" % kind, bytes([2]) + colour_png(16, 12, kind)
    yield "colour-rgb-rgba8", bytes([3]) + colour_png(16, 12, "rgb")


def write_all(out, gens):
    os.makedirs(out, exist_ok=True)
    for gen in gens:
        for name, data in gen:
            with open(os.path.join(out, name), "wb") as f:
                f.write(data)


def main():
    dynem, out = sys.argv[1], sys.argv[2]
    seq, points = synth_sequence(dynem)
    write_all(out, (synth_bundles(seq, points), scenes_bundles(seq), tum_bundles(seq)))
    if len(sys.argv) > 3:
        write_all(sys.argv[3], (png_seeds(),))


if __name__ == "__main__":
    main()
