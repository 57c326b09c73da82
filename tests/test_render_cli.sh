#!/usr/bin/env bash
# `dynem render` end to end on both backends: the PNG decodes, is not blank, shows the
# object over the backdrop; --gl osmesa goes through dynem-osmesa; bad input fails clearly.
set -uo pipefail
bin="$DYNEM_BIN/dynem"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

# A context is needed: skip (77) only if neither backend can make one.
if ! "$bin" render --procedural sphere --size 64,48 -o "$tmp/probe.png" >"$tmp/probe.log" 2>&1; then
  if grep -q "EGL" "$tmp/probe.log"; then echo "SKIP: no EGL context: $(cat "$tmp/probe.log")"; exit 77; fi
  fail "probe render: $(cat "$tmp/probe.log")"
fi

cat >"$tmp/sh.json" <<'JSON'
{"bands": 3, "window": "none", "coeffs": [[1.2, 1.1, 1.0], [0.1, 0.1, 0.1], [0.6, 0.55, 0.5], [0.2, 0.2, 0.2],
 [0, 0, 0], [0, 0, 0], [0.1, 0.1, 0.1], [0, 0, 0], [0, 0, 0]]}
JSON
for gl in egl osmesa; do
  out="$tmp/frame-$gl.png"
  "$bin" render --procedural blob --sh "$tmp/sh.json" --size 160,120 --rotate-y 30 --gl $gl -o "$out" \
    >"$tmp/$gl.log" 2>&1 || fail "render --gl $gl: $(cat "$tmp/$gl.log")"
  grep -q ", $gl," "$tmp/$gl.log" || fail "--gl $gl did not run the $gl backend: $(cat "$tmp/$gl.log")"
  [ -s "$out" ] || fail "no $out"
done
# decode both and compare: same scene, two GL stacks (python3's zlib reads the PNGs)
python3 - "$tmp/frame-egl.png" "$tmp/frame-osmesa.png" <<'PY' || fail "frames differ or are blank"
import sys, zlib, struct
def read(path):
    data = open(path, 'rb').read()
    assert data[:8] == b'\x89PNG\r\n\x1a\n'
    pos, idat, w = 8, b'', 0
    while pos < len(data):
        n, kind = struct.unpack('>I4s', data[pos:pos + 8]); body = data[pos + 8:pos + 8 + n]; pos += 12 + n
        if kind == b'IHDR': w, h, depth, ctype = struct.unpack('>IIBB', body[:10]); assert depth == 8 and ctype == 6
        if kind == b'IDAT': idat += body
    raw, stride, rows, prev = zlib.decompress(idat), w * 4, [], bytearray(w * 4)
    for y in range(h):
        f, line = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - 4] if i >= 4 else 0; b = prev[i]; c = prev[i - 4] if i >= 4 else 0
            p = [0, a, b, (a + b) // 2][f] if f < 4 else (a if abs(b - c) <= abs(a - c) and abs(b - c) <= abs(a + b - 2 * c) else (b if abs(a - c) <= abs(a + b - 2 * c) else c))
            if f == 4:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            line[i] = (line[i] + p) & 255
        rows.append(line); prev = line
    return w, h, rows
w1, h1, a = read(sys.argv[1]); w2, h2, b = read(sys.argv[2])
assert (w1, h1) == (w2, h2) == (160, 120), (w1, h1, w2, h2)
values = set(); diff = 0
for ra, rb in zip(a, b):
    values.update(ra[0::4]); diff = max(diff, max(abs(x - y) for x, y in zip(ra, rb)))
centre = a[60][80 * 4:80 * 4 + 3]; corner = a[2][2 * 4:2 * 4 + 3]
print("distinct red values", len(values), "max egl/osmesa diff", diff, "centre", list(centre), "corner", list(corner))
assert len(values) > 40          # not blank: shaded object, shadow, backdrop
assert diff <= 2                  # both llvmpipe paths agree
assert list(centre) != list(corner)
PY

# golden frame: tolerance PSNR >= 45 dB and no channel off by more than 16 levels (absorbs
# Mesa/LLVM rounding changes; a 5° turn of the object already fails it: max diff 68)
golden="$DYNEM_SOURCE_DIR/tests/golden/render-blob-160x120.png"
for gl in egl osmesa; do
  "$bin" render --procedural blob --size 160,120 --rotate-y 30 --gl $gl -o "$tmp/golden-$gl.png" >/dev/null 2>&1 \
    || fail "golden render --gl $gl"
  "$bin" compare "$tmp/golden-$gl.png" "$golden" --min-psnr 45 --max-diff 16 --not-blank || fail "golden --gl $gl"
done
"$bin" render --procedural blob --size 160,120 --rotate-y 35 -o "$tmp/turned.png" >/dev/null 2>&1
"$bin" compare "$tmp/turned.png" "$golden" --min-psnr 45 --max-diff 16 >/dev/null && fail "golden check accepts a turned object"
python3 - "$tmp/blank.png" <<'PY'
import sys, zlib, struct
w, h = 16, 8
raw = b''.join(b'\x00' + bytes([90, 90, 90, 255]) * w for _ in range(h))
chunk = lambda k, d: struct.pack('>I', len(d)) + k + d + struct.pack('>I', zlib.crc32(k + d) & 0xffffffff)
open(sys.argv[1], 'wb').write(b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', w, h, 8, 6, 0, 0, 0))
                              + chunk(b'IDAT', zlib.compress(raw)) + chunk(b'IEND', b''))
PY
"$bin" compare "$tmp/blank.png" --not-blank >/dev/null && fail "--not-blank accepts a blank frame"
"$bin" compare "$tmp/blank.png" "$golden" >/dev/null && fail "size mismatch accepted"

# bad input: clear messages, non-zero exit
"$bin" render --procedural sphere -o "$tmp/x.png" --sh "$tmp/missing.json" 2>"$tmp/e1" && fail "missing sh accepted"
grep -q "cannot open" "$tmp/e1" || fail "missing sh message: $(cat "$tmp/e1")"
echo '{"bands": 2, "coeffs": [[1,1,1]]}' >"$tmp/bad.json"
"$bin" render --procedural sphere -o "$tmp/x.png" --sh "$tmp/bad.json" 2>"$tmp/e2" && fail "short coeffs accepted"
grep -q "bands² = 4" "$tmp/e2" || fail "short coeffs message: $(cat "$tmp/e2")"
"$bin" render --procedural sphere -o "$tmp/x.png" --gl vulkan 2>"$tmp/e3" && fail "--gl vulkan accepted"
grep -q "egl or osmesa" "$tmp/e3" || fail "--gl message: $(cat "$tmp/e3")"
"$bin" render --procedural cube -o "$tmp/x.png" 2>"$tmp/e4" && fail "unknown procedural accepted"
"$bin" render --procedural sphere -o "$tmp/x.png" --correction 1,0,0,0,1,0,0,0 2>"$tmp/e5" && fail "8-number correction accepted"
"$bin" render --procedural sphere -o "$tmp/x.png" --correction 1,2,3,2,4,6,0,0,1 2>"$tmp/e6" && fail "singular correction accepted"
grep -q "singular" "$tmp/e6" || fail "singular message: $(cat "$tmp/e6")"
# number lists name the value that is not a number, or say how many were expected
"$bin" render --procedural sphere -o "$tmp/x.png" --camera nan,500,320,240,640,480 2>"$tmp/e9" && fail "nan camera accepted"
grep -qF "value 1 of 6 ('nan') is not a finite number" "$tmp/e9" || fail "nan camera message: $(cat "$tmp/e9")"
"$bin" render --procedural sphere -o "$tmp/x.png" --eye 1,2,1e39 2>"$tmp/e9" && fail "eye beyond float accepted"
grep -qF "value 3 of 3 ('1e39') is not a finite number" "$tmp/e9" || fail "1e39 eye message: $(cat "$tmp/e9")"
"$bin" render --procedural sphere -o "$tmp/x.png" --camera 500,500,320 2>"$tmp/e9" && fail "3-number camera accepted"
grep -qF "expects 6 comma-separated numbers, got 3" "$tmp/e9" || fail "short camera message: $(cat "$tmp/e9")"
# a view that look_at cannot orient: no direction, or straight down
"$bin" render --procedural sphere -o "$tmp/x.png" --eye 0,0,0 --target 0,0,0 2>"$tmp/e9" && fail "eye = target accepted"
grep -q "eye and --target coincide" "$tmp/e9" || fail "eye = target message: $(cat "$tmp/e9")"
"$bin" render --procedural sphere -o "$tmp/x.png" --eye 0,2,0 --target 0,0,0 2>"$tmp/e9" && fail "vertical view accepted"
grep -q "is vertical" "$tmp/e9" || fail "vertical view message: $(cat "$tmp/e9")"
# SH JSON nested 100000 deep (cJSON would recurse into it) and just past the limit
for depth in 100000 65; do
  python3 -c "import sys; d=int(sys.argv[1]); print('{\"bands\": 1, \"coeffs\": ' + '['*(d-1) + ']'*(d-1) + '}')" $depth >"$tmp/deep.json"
  "$bin" render --procedural sphere -o "$tmp/x.png" --sh "$tmp/deep.json" 2>"$tmp/e9" && fail "JSON depth $depth accepted"
  grep -qF "deep.json: JSON nested deeper than 64 levels" "$tmp/e9" || fail "deep JSON message: $(cat "$tmp/e9")"
done
mkfifo "$tmp/sh.fifo" # no writer: a blocking open would wait forever
timeout 20 "$bin" render --procedural sphere -o "$tmp/x.png" --sh "$tmp/sh.fifo" 2>"$tmp/e9"
[ $? = 1 ] && grep -q "sh.fifo: not a regular file" "$tmp/e9" || fail "--sh FIFO: $(cat "$tmp/e9")"
"$bin" render "$tmp/none.glb" -o "$tmp/x.png" 2>"$tmp/e7" && fail "missing glb accepted"
[ -s "$tmp/e7" ] || fail "missing glb: no message"

# The baked-glb path, when this build has the importer and baker (dynem mesh / dynem bake).
if "$bin" help | grep -q "^  bake " && "$bin" help | grep -q "^  mesh "; then
  "$bin" mesh sphere -o "$tmp/sphere.glb" --detail 2 >/dev/null || fail "dynem mesh"
  "$bin" render "$tmp/sphere.glb" -o "$tmp/x.png" 2>"$tmp/e8" && fail "unbaked glb accepted"
  grep -q "_DYNEM_T" "$tmp/e8" || fail "unbaked glb message: $(cat "$tmp/e8")"
  "$bin" render "$tmp/sphere.glb" --cosine --size 96,72 -o "$tmp/cos.png" >/dev/null 2>&1 || fail "--cosine render"
  "$bin" bake "$tmp/sphere.glb" -o "$tmp/baked.glb" --rays 64 --plane 16 >/dev/null 2>&1 || fail "dynem bake"
  for gl in egl osmesa; do
    "$bin" render "$tmp/baked.glb" --size 96,72 --gl $gl -o "$tmp/baked-$gl.png" >"$tmp/b.log" 2>&1 \
      || fail "baked render --gl $gl: $(cat "$tmp/b.log")"
    grep -q "5-band transfer" "$tmp/b.log" || fail "baked transfer not used: $(cat "$tmp/b.log")"
  done
  cmp -s "$tmp/baked-egl.png" "$tmp/baked-osmesa.png" || echo "note: egl and osmesa baked frames differ bytewise"
  echo "baked glb path ok"
else
  echo "note: no importer/baker in this build: the baked-glb path is not exercised"
fi
echo "render cli ok"
