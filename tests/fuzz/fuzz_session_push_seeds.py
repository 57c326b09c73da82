#!/usr/bin/env python3
"""fuzz_session_push_seeds.py OUT_DIR — seed scripts for fuzz_session_push: byte strings in
the format its decoder reads (keep the two in step: the field order below is the order of
the next_* calls in fuzz_session_push.c). Each seed makes an 8x6 RGB-D session with a
64x32 EM and pushes frames the acquirer can accept (colour first, depth after it, the
same pose), then varies one thing: the colour format and layout, the depth source, the
commands between frames, sizes that must be refused."""
import os
import sys

OP_COLOUR, OP_POINTS, OP_IMAGE, OP_ORIGIN, OP_FLUSH, OP_OBJECT, OP_SNAPSHOT, OP_SAVE = 0, 3, 5, 7, 8, 9, 10, 11


def session(bands=3, depth_size=0, em=0, unseen=0, origin_z=None):
    # depth size, EM size, splat/model/gate, colour_buffer, origin flag (+ x, y, z), bands, window, level, up flag,
    # unseen
    origin = bytes([0]) if origin_z is None else bytes([200]) + typical(128) + typical(128) + typical(origin_z)
    return bytes([depth_size, em, 0, 0]) + origin + bytes([bands, 0, 0, 0, unseen])


def typical(b):  # next_float's "typical range" branch: lo + (hi - lo) * b / 255
    return bytes([0, b])


def intrinsics():  # fx, fy in [0.3 side, 2 side]; cx, cy in [0, side]; no distortion
    return typical(67) + typical(67) + typical(128) + typical(128) + bytes([0])


def pose(step):  # near-identity quaternion, translation step/64 m along x
    return bytes([0, 127, 127, 127, 255, 128 + step, 128, 128])


def time(dt):  # forward by dt/256 s
    return bytes([0, dt])


def colour(fmt, w, h, step, dt, layout=0):
    out = bytes([OP_COLOUR, fmt, w - 2, h - 2]) + intrinsics() + pose(step) + time(dt) + bytes([0])
    out += bytes([0, 17, 5])  # tight Y stride, fill
    if fmt == 0:  # NV21
        out += bytes([0, 90, 3])
    elif fmt == 2:  # YUV420: layout, U stride, (V stride), fill(s)
        out += bytes([layout, 0]) + (b"" if layout & 4 else bytes([0]))
        out += bytes([60, 7]) if (layout & 8 and layout % 4 == 2) else bytes([60, 7, 200, 9])
    return out + bytes([0, 0])  # no NULL plane, no extra conversion


def points(n_rows, step, dt):
    count = 16 * n_rows
    out = bytes([OP_POINTS, 0, count // 4])
    out += bytes([20]) * count  # a flat wall 2 m ahead (reliable: flat)
    return out + bytes([0]) + intrinsics() + pose(step) + time(dt) + bytes([0])


def depth_image(fmt, k, step, dt, confidence=0):
    out = bytes([OP_IMAGE, fmt, 1 if fmt == 0 else 0, k - 1]) + intrinsics() + pose(step) + bytes([0])
    out += time(dt) + bytes([0, confidence, 0, 10])  # struct size, confidence format, stride, pattern
    if confidence >= 128:
        out += bytes([0, 3, 1, 0])  # confidence stride, fill, (levels: mod 3)
    else:
        out += bytes([0])
    return out + bytes([0])  # depth pointer kept


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    frames = b"".join(colour(0, 16, 12, i, 10) + points(16, i, 5) for i in range(3))
    seeds = {
        "nv21-points": session() + frames + bytes([OP_SNAPSHOT, 0]),
        "nv21-image16": session() + b"".join(colour(0, 16, 12, i, 10) + depth_image(0, 2, i, 5) for i in range(3)),
        "yuv-semiplanar-image16": session(bands=5, origin_z=170) + b"".join(
            colour(2, 16, 12, i, 10, layout=2 | 4 | 8) + depth_image(0, 2, i, 5) for i in range(3)),
        "yuv-planar-float-levels": session(bands=2, origin_z=150) + b"".join(
            colour(2, 32, 24, i, 10, layout=1) + depth_image(1, 1, i, 5, confidence=200) for i in range(2)),
        "rgba-android16-commands": session(bands=4, unseen=2) + colour(1, 16, 12, 0, 10) + depth_image(2, 3, 0, 5)
        + bytes([OP_ORIGIN, 0, 100, 0, 128, 0, 90, 0]) + colour(1, 16, 12, 1, 10) + points(8, 1, 5)
        + bytes([OP_OBJECT, 0, 140, 0, 128, 0, 128, 200, 0]) + colour(1, 16, 12, 2, 10) + points(8, 2, 5)
        + bytes([OP_SAVE, 0, 0, OP_FLUSH, 250, OP_SNAPSHOT, 0]),
        "refused-sizes": session() + bytes([OP_COLOUR, 0, 230, 231]) + intrinsics() + pose(0) + time(3) + bytes([0, 0])
        + bytes([OP_POINTS, 245, 0]) + intrinsics() + pose(0) + time(3) + bytes([0])
        + bytes([OP_IMAGE, 0, 1, 224]) + intrinsics() + pose(0) + bytes([0]) + time(3) + bytes([0, 0, 0]) + frames,
    }
    for name, data in seeds.items():
        with open(os.path.join(out, name), "wb") as f:
            f.write(data)


if __name__ == "__main__":
    main()
