#!/usr/bin/env bash
# `dynem render --sh` takes a lat-long image as well as `dynem sh --json` output: the
# image and the JSON that `dynem sh --json` writes from it light the object identically
# (the same projector code), and differently from the built-in lighting (the image is
# really used); the coefficients of `dynem sh --json` match an independent double-precision
# projection (bands 0-1) of the image and the closed forms of a band-1 map. Skipped (77)
# only when no GL context can be made.
set -uo pipefail
bin="$DYNEM_BIN/dynem"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
command -v python3 >/dev/null || { echo "SKIP: python3 not found"; exit 77; }

if ! "$bin" render --procedural sphere --size 64,48 -o "$tmp/probe.png" >"$tmp/probe.log" 2>&1; then
  if grep -q "EGL" "$tmp/probe.log"; then echo "SKIP: no EGL context: $(cat "$tmp/probe.log")"; exit 77; fi
  fail "probe render: $(cat "$tmp/probe.log")"
fi

# 128x64 lat-long PFM: a dim blue sky above, warm ground below, one bright small light
# up and to the side, so that every band up to 4 carries energy
python3 - "$tmp/probe.pfm" <<'PY'
import math, struct, sys
w, h = 128, 64
rows = []
for y in range(h):  # PFM rows run bottom to top
    theta = math.pi * (h - 1 - y + 0.5) / h
    row = []
    for x in range(w):
        phi = 2 * math.pi * (x + 0.5) / w
        d = (math.sin(theta) * math.cos(phi), math.cos(theta), math.sin(theta) * math.sin(phi))
        sky = max(d[1], 0)
        c = [0.2 + 0.1 * sky, 0.25 + 0.2 * sky, 0.3 + 0.6 * sky] if d[1] > 0 else [0.35, 0.25, 0.15]
        light = (0.5, 0.8, 0.33)
        cosang = sum(a * b for a, b in zip(d, light)) / math.sqrt(sum(a * a for a in light))
        if cosang > 0.97:
            c = [v + 20 for v in c]
        row += c
    rows.append(struct.pack("<%df" % len(row), *row))
with open(sys.argv[1], "wb") as f:
    f.write(b"PF\n%d %d\n-1\n" % (w, h))
    f.write(b"".join(rows))
PY

"$bin" sh "$tmp/probe.pfm" --json >"$tmp/probe.json" || fail "dynem sh --json"
# The coefficients themselves, against references that share no code with the projector
# (dynem/sh.h: polar axis +Y, row 0 = top, texel (u, v) centred at phi = 2 pi (u + 1/2) / W,
# theta = pi (v + 1/2) / H, x = sin theta sin phi, z = sin theta cos phi, texel weight its
# exact solid angle (2 pi / W)(cos theta0 - cos theta1), Y00 = 1/(2 sqrt pi), Y1m = c (x, y, z)
# for m = -1, 0, 1, c = sqrt(3 / (4 pi))):
#  - probe.pfm: bands 0 and 1 summed in double over the file's texels, the same rule, so
#    only rounding (float texels and sums, the JSON's 9 digits; 4e-8 seen) is left: allow
#    1e-6 of the radiance scale c sum |L| dOmega;
#  - a band-1 map L(d) = a + b.d per channel: closed forms c00 = 2 sqrt(pi) a,
#    c1,m = sqrt(4 pi / 3) (bx, by, bz), every band 2..4 coefficient 0; the basis taken at
#    the texel centre is a midpoint rule in theta, off by O(dtheta^2) of the coefficient
#    scale, so allow (pi / H)^2 of it (1.5e-4 at H = 256; 1/8 of that seen).
python3 - "$tmp/linear.pfm" <<'PY'
import math, struct, sys
w, h = 512, 256
a = [1.0, 0.5, 2.0]
b = [[0.2, 0.3, -0.4], [-0.1, 0.0, 0.25], [0.0, -0.5, 0.3]]  # (x, y, z) per channel; L > 0
with open(sys.argv[1], "wb") as f:
    f.write(b"PF\n%d %d\n-1\n" % (w, h))
    for v in reversed(range(h)):  # PFM rows run bottom to top
        theta = math.pi * (v + 0.5) / h
        row = []
        for u in range(w):
            phi = 2 * math.pi * (u + 0.5) / w
            d = (math.sin(theta) * math.sin(phi), math.cos(theta), math.sin(theta) * math.cos(phi))
            row += [a[c] + sum(bk * dk for bk, dk in zip(b[c], d)) for c in range(3)]
        f.write(struct.pack("<%df" % len(row), *row))
PY
"$bin" sh "$tmp/linear.pfm" --json >"$tmp/linear.json" || fail "dynem sh --json linear.pfm"
python3 - "$tmp/probe.pfm" "$tmp/probe.json" "$tmp/linear.json" <<'PY' || fail "dynem sh --json coefficients"
import json, math, struct, sys

def read_pfm(path):  # -> rows top first, each a list of (r, g, b)
    data = open(path, "rb").read()
    head = data.split(b"\n", 3)
    assert head[0] == b"PF" and float(head[2]) < 0, head[:3]
    w, h = map(int, head[1].split())
    px = struct.unpack("<%df" % (w * h * 3), head[3][:w * h * 12])
    rows = [[px[(y * w + x) * 3:(y * w + x) * 3 + 3] for x in range(w)] for y in range(h)]
    return w, h, rows[::-1]

def project_band01(path):
    w, h, rows = read_pfm(path)
    c, k = math.sqrt(3 / (4 * math.pi)), 0.5 / math.sqrt(math.pi)
    out, sums = [[0.0] * 3 for _ in range(4)], [0.0] * 3
    for v in range(h):
        t0, t1, theta = math.pi * v / h, math.pi * (v + 1) / h, math.pi * (v + 0.5) / h
        area = 2 * math.pi / w * (math.cos(t0) - math.cos(t1))
        for u in range(w):
            phi = 2 * math.pi * (u + 0.5) / w
            y = [k, c * math.sin(theta) * math.sin(phi), c * math.cos(theta), c * math.sin(theta) * math.cos(phi)]
            for ch in range(3):
                sums[ch] += abs(rows[v][u][ch]) * c * area
                for i in range(4): out[i][ch] += rows[v][u][ch] * y[i] * area
    return out, max(sums)

def coeffs(path):
    j = json.load(open(path))
    assert j["bands"] == 5 and len(j["coeffs"]) == 25, (j["bands"], len(j["coeffs"]))
    return j["coeffs"]

got = coeffs(sys.argv[2])
want, scale = project_band01(sys.argv[1])
for i in range(4):
    for ch in range(3):
        assert abs(got[i][ch] - want[i][ch]) <= 1e-6 * scale, ("probe", i, ch, got[i][ch], want[i][ch], scale)

got = coeffs(sys.argv[3])
a = [1.0, 0.5, 2.0]
b = [[0.2, 0.3, -0.4], [-0.1, 0.0, 0.25], [0.0, -0.5, 0.3]]
h = 256  # linear.pfm's rows
tol = (math.pi / h) ** 2 * 2 * math.sqrt(math.pi) * max(a)
for ch in range(3):
    want = [2 * math.sqrt(math.pi) * a[ch]] + [math.sqrt(4 * math.pi / 3) * bk for bk in b[ch]] + [0.0] * 21
    for i in range(25):
        assert abs(got[i][ch] - want[i]) <= tol, ("linear", i, ch, got[i][ch], want[i], tol)
PY

for sh in probe.json probe.pfm; do
  "$bin" render --procedural sphere --size 160,120 --sh "$tmp/$sh" -o "$tmp/$sh.png" >"$tmp/log" 2>&1 ||
    fail "render --sh $sh: $(cat "$tmp/log")"
  [ -s "$tmp/log" ] && grep -q "built-in" "$tmp/log" && fail "render --sh $sh used the built-in lighting"
done
"$bin" compare "$tmp/probe.json.png" "$tmp/probe.pfm.png" --max-diff 1 ||
  fail "the image and its dynem sh --json differ by more than 1/255"
"$bin" render --procedural sphere --size 160,120 -o "$tmp/builtin.png" >/dev/null 2>&1 || fail "render, built-in lighting"
if "$bin" compare "$tmp/probe.pfm.png" "$tmp/builtin.png" --max-diff 8 >/dev/null; then
  fail "the image's lighting renders like the built-in test lighting: the image was not used"
fi
# a coefficient finite in double but beyond float range would light with Inf (fuzz_sh_json)
printf '{"bands": 1, "coeffs": [[1e39, 0, 0]]}' >"$tmp/huge.json"
if "$bin" render --procedural sphere --size 16,12 --sh "$tmp/huge.json" -o "$tmp/huge.png" >"$tmp/log" 2>&1; then
  fail "render --sh accepted a coefficient of 1e39"
fi
grep -qF "coeffs[0][0] is not a finite number in float range" "$tmp/log" || fail "1e39 coefficient message: $(cat "$tmp/log")"
echo "ok: render --sh IMAGE = render --sh (dynem sh IMAGE --json)"
