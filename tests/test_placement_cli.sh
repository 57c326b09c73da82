#!/usr/bin/env bash
# test_placement_cli.sh — object placement through `dynem replay --mesh` and `dynem render`
# (tools/placement.c; its maths is tested against the analytic room in test_placement.c):
#  - --place-at-pixel on the synthetic room's table (the first view frame) puts the base on
#    the table top (y = 0.75) within 1 cm, and the EM origin at the placed bounds' centre;
#  - --object-size fits the largest world extent; --object-rotation turns the bounds;
#  - the default placement stands the object on the floor or the table (y = 0 or 0.75);
#  - a wall pixel, a pixel outside the frame, bad values and placement options without
#    --mesh are refused with one line and exit 2;
#  - dynem render: --object-rotation 90 (and --rotate-y 90) renders what the unturned asset
#    gives seen from the eye and target turned back by 90 deg about +Y, under the sky turned
#    back the same way (a lat-long column roll by W/4, exact): the whole scene turned rigidly
#    gives the same picture, so this holds only if the model matrix turns the asset and its
#    shadow plane the right way and the lighting is turned into the asset's frame;
#    --object-scale with the default framing renders the same image (uniform scale changes
#    no transfer and the shadow plane scales with the object), with a fixed camera a
#    different one.
set -euo pipefail
bin="${DYNEM_BIN:?}/dynem"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

"$bin" synth "$tmp/seq" --frames 12 --view-frames 4 --seed 1 >/dev/null
"$bin" mesh box -o "$tmp/box.glb" >/dev/null
"$bin" bake "$tmp/box.glb" -o "$tmp/box-baked.glb" --rays 64 >/dev/null 2>&1

# "object base (x, y, z) ..." and "EM origin (x, y, z): ..." lines -> numbers
base_of() { sed -n 's/^dynem replay: object base (\([^)]*\)).*/\1/p' "$1" | tr -d ' '; }
bounds_of() { sed -n 's/.*world bounds (\([^)]*\)) to (\([^)]*\)).*/\1,\2/p' "$1" | tr -d ' '; }
origin_of() { sed -n 's/^dynem replay: EM origin (\([^)]*\)):.*/\1/p' "$1" | tr -d ' '; }

# place by pixel: the first view frame (sequence position 8) looks at the table
"$bin" replay "$tmp/seq" --first 8 --frames 2 --out "$tmp/o1" --mesh "$tmp/box-baked.glb" --object-size 0.1 \
  --object-rotation 30 --place-at-pixel 112,110 >"$tmp/log1" 2>&1 || { cat "$tmp/log1"; fail "place-at-pixel run"; }
python3 - "$(base_of "$tmp/log1")" "$(bounds_of "$tmp/log1")" "$(origin_of "$tmp/log1")" <<'PY' || fail "place-at-pixel"
import sys
base = [float(v) for v in sys.argv[1].split(',')]
b = [float(v) for v in sys.argv[2].split(',')]
origin = [float(v) for v in sys.argv[3].split(',')]
lo, hi = b[:3], b[3:]
assert abs(base[1] - 0.75) < 0.01, base                      # on the table top
assert abs(base[0]) < 0.6 and abs(base[2]) < 0.45, base
assert abs(lo[1] - base[1]) < 1e-3, (lo, base)               # standing on it
ext = [h - l for h, l in zip(hi, lo)]
# a unit box fitted to 0.1 m, turned 30 deg about +Y: x, z extents 0.1 (cos 30 + sin 30)
assert abs(ext[1] - 0.1) < 2e-3 and abs(ext[0] - 0.1366) < 2e-3 and abs(ext[2] - 0.1366) < 2e-3, ext
for k in range(3): assert abs(origin[k] - 0.5 * (lo[k] + hi[k])) < 2e-3, (origin, lo, hi)
PY
grep -q "EM origin (.*): the object's bounds centre" "$tmp/log1" || fail "the EM origin does not follow the object"

# default placement: the floor or the table
"$bin" replay "$tmp/seq" --frames 2 --out "$tmp/o2" --mesh "$tmp/box-baked.glb" --object-scale 0.05 >"$tmp/log2" 2>&1 ||
  { cat "$tmp/log2"; fail "default placement run"; }
grep -q "dominant horizontal surface" "$tmp/log2" || { cat "$tmp/log2"; fail "no default surface"; }
python3 -c "
import sys; y = float(sys.argv[1].split(',')[1])
assert abs(y) < 0.01 or abs(y - 0.75) < 0.01, y" "$(base_of "$tmp/log2")" || fail "default base not on floor or table"

# refusals: one line, exit 2, nothing rendered
refuse() {
  local want=$1; shift
  set +e; "$bin" "$@" >"$tmp/out" 2>"$tmp/err"; local rc=$?; set -e
  [ $rc = 2 ] || { cat "$tmp/out" "$tmp/err"; fail "$* exited $rc, want 2"; }
  [ "$(wc -l <"$tmp/err")" = 1 ] || { cat "$tmp/err"; fail "$*: want one error line"; }
  grep -q -- "$want" "$tmp/err" || { cat "$tmp/err"; fail "$*: message lacks '$want'"; }
}
r=(replay "$tmp/seq" --first 8 --frames 1 --out "$tmp/o3")
refuse "tilted" "${r[@]}" --mesh "$tmp/box-baked.glb" --place-at-pixel 20,20
refuse "outside" "${r[@]}" --mesh "$tmp/box-baked.glb" --place-at-pixel 5000,20
refuse "not both" "${r[@]}" --mesh "$tmp/box-baked.glb" --place-at-pixel 112,110 --object-at 0,0.75,0
refuse "need --mesh" "${r[@]}" --object-scale 2
refuse "need --mesh" "${r[@]}" --place-at-pixel 112,110
for bad in 0 -1 nan inf 1e9 x; do
  refuse "--object-scale expects" "${r[@]}" --mesh "$tmp/box-baked.glb" --object-scale "$bad"
  refuse "--object-size expects" "${r[@]}" --mesh "$tmp/box-baked.glb" --object-size "$bad"
done
refuse "--object-rotation expects" "${r[@]}" --mesh "$tmp/box-baked.glb" --object-rotation nan
refuse "--place-at-pixel expects" "${r[@]}" --mesh "$tmp/box-baked.glb" --place-at-pixel 1
refuse "not both" "${r[@]}" --mesh "$tmp/box-baked.glb" --object-scale 2 --object-size 0.1
[ ! -e "$tmp/o3/frame-0008.png" ] || fail "a refused placement rendered a frame"

# dynem render --object-rotation: a sky with a warm light towards +x and a cold one towards
# -z, above (dynem/sh.h: row 0 = +Y, azimuth atan2(x, z) = 2 pi (u + 1/2) / W), and the same
# sky turned back by 90 deg about +Y: L'(d) = L(R d), R (x, y, z) = (z, y, -x) adds 90 deg to
# the azimuth, so L' is L with its columns rolled by W/4
python3 - "$tmp/sky.pfm" "$tmp/sky-turned-back.pfm" <<'PY'
import math, struct, sys
w, h = 64, 32
rows = []
for v in range(h):
    theta = math.pi * (v + 0.5) / h
    row = []
    for u in range(w):
        phi = 2 * math.pi * (u + 0.5) / w
        d = (math.sin(theta) * math.sin(phi), math.cos(theta), math.sin(theta) * math.cos(phi))
        sky = 0.3 + 0.2 * max(d[1], 0)
        warm, cold = max(0.0, d[0]) ** 8, max(0.0, 0.6 * d[1] - 0.8 * d[2]) ** 8
        row.append([sky + 3 * warm, sky + 1.2 * warm + 0.6 * cold, sky + 3 * cold])
    rows.append(row)
def write(path, rows):
    with open(path, "wb") as f:
        f.write(b"PF\n%d %d\n-1\n" % (w, h))
        for row in reversed(rows):  # PFM rows run bottom to top
            f.write(struct.pack("<%df" % (3 * w), *[x for c in row for x in c]))
write(sys.argv[1], rows)
write(sys.argv[2], [row[w // 4:] + row[:w // 4] for row in rows])
PY
# eye and target turned back: R^-1 (x, y, z) = (-z, y, x)
view=(--procedural blob --size 160,120 --sh "$tmp/sky.pfm" --eye 0.3,0.25,0.45 --target 0.02,0.08,-0.01)
"$bin" render --procedural blob --size 160,120 --sh "$tmp/sky-turned-back.pfm" --eye -0.45,0.25,0.3 \
  --target 0.01,0.08,0.02 -o "$tmp/turned-back.png" >/dev/null 2>&1 || fail "render, the turned-back scene"
for turn in --object-rotation --rotate-y; do
  "$bin" render "${view[@]}" "$turn" 90 -o "$tmp/turned.png" >/dev/null 2>&1 || fail "render $turn 90"
  "$bin" compare "$tmp/turned.png" "$tmp/turned-back.png" --max-diff 2 >/dev/null ||
    fail "render $turn 90 differs from the unturned scene seen from the turned-back camera and sky"
done
"$bin" render --procedural blob --size 160,120 --rotate-y 30 -o "$tmp/a.png" >/dev/null 2>&1
"$bin" render --procedural blob --size 160,120 --rotate-y 30 --object-scale 2.5 -o "$tmp/c.png" >/dev/null 2>&1
"$bin" compare "$tmp/c.png" "$tmp/a.png" --min-psnr 40 --max-diff 24 >/dev/null ||
  fail "render --object-scale with the default framing changed the picture"
cam=(--eye 0.3,0.3,0.5 --target 0,0.07,0)
"$bin" render --procedural blob --size 160,120 "${cam[@]}" -o "$tmp/d.png" >/dev/null 2>&1
"$bin" render --procedural blob --size 160,120 "${cam[@]}" --object-size 0.3 -o "$tmp/e.png" >/dev/null 2>&1
"$bin" compare "$tmp/e.png" "$tmp/d.png" --min-psnr 30 >/dev/null && fail "render --object-size changed nothing"
refuse "same turn" render --procedural blob --rotate-y 30 --object-rotation 30 -o "$tmp/f.png"
refuse "--object-size expects" render --procedural blob --object-size -2 -o "$tmp/f.png"
echo "placement cli ok"
