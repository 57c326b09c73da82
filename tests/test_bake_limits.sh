#!/usr/bin/env bash
# dynem bake on huge but finite coordinates (issue 12, item 1): a vertex beyond the
# bake's coordinate range (±1e15) is refused with exit 1 and a message naming it, and no
# file (Embree aborted on z = 1e20; 3e38 wrote NaN plane vertices); one cavity vertex at
# z = 1e6 bakes with the cavity still occluded (the global ray offset left it unshadowed,
# T00 0.282 instead of 0.070); a cavity far from the origin for its size is refused.
set -uo pipefail
bin="$DYNEM_BIN/dynem"
reg="$DYNEM_SOURCE_DIR/tests/regress"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

refused() { # file, expected message part
  local out rc
  out=$(timeout 60 "$bin" bake "$1" -o "$tmp/out.glb" --rays 8 --plane 4 2>&1); rc=$?
  [ $rc = 1 ] || fail "$(basename "$1"): exit $rc, expected 1 ($out)"
  [[ "$out" == *"$2"* ]] || fail "$(basename "$1"): message '$out' lacks '$2'"
  [ -e "$tmp/out.glb" ] && fail "$(basename "$1"): a file was written"
  return 0
}
refused "$reg/C0-cavity-one-vertex-z-1e+20.glb" "vertex 5 at z = 1e+20 is outside the bake's coordinate range ±1e+15"
refused "$reg/57-huge-coords-1e38.glb" "vertex 0 at x = 3e+38 is outside"

# T00 (the first float of the first _DYNEM_T0 accessor) of the cavity's floor vertex 0
t00() {
  python3 - "$1" <<'PY'
import json, struct, sys
b = open(sys.argv[1], "rb").read()
n = struct.unpack_from("<I", b, 12)[0]
j = json.loads(b[20:20 + n]); binary = b[20 + n + 8:]
acc = j["accessors"][j["meshes"][0]["primitives"][0]["attributes"]["_DYNEM_T0"]]
view = j["bufferViews"][acc["bufferView"]]
print(struct.unpack_from("<f", binary, view.get("byteOffset", 0) + acc.get("byteOffset", 0))[0])
PY
}
command -v python3 >/dev/null || { echo "SKIP: no python3"; exit 77; }
"$bin" mesh cavity -o "$tmp/cavity.glb" >/dev/null || fail "mesh cavity"
"$bin" bake "$tmp/cavity.glb" -o "$tmp/clean.glb" --rays 32 --bands 2 --plane 4 >/dev/null || fail "bake clean cavity"
"$bin" bake "$reg/C0-cavity-one-vertex-z-1e+06.glb" -o "$tmp/moved.glb" --rays 32 --bands 2 --plane 4 >/dev/null ||
  fail "bake the cavity with one vertex at z = 1e6"
clean=$(t00 "$tmp/clean.glb") && moved=$(t00 "$tmp/moved.glb") || fail "reading T00"
python3 -c "import sys; c, m = float(sys.argv[1]), float(sys.argv[2]); sys.exit(not (c < 0.15 and abs(m - c) < 0.01))" \
  "$clean" "$moved" || fail "cavity vertex 0: T00 $moved with one vertex at z = 1e6, $clean clean"

# the whole cavity moved to x = 1e5: float positions too coarse for its 0.14 edges
python3 - "$tmp/cavity.glb" "$tmp/far.glb" <<'PY' || fail "making the far cavity"
import json, struct, sys
b = bytearray(open(sys.argv[1], "rb").read())
n = struct.unpack_from("<I", b, 12)[0]
j = json.loads(b[20:20 + n]); base = 20 + n + 8
acc = j["accessors"][j["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
off = base + j["bufferViews"][acc["bufferView"]].get("byteOffset", 0) + acc.get("byteOffset", 0)
for v in range(acc["count"]):
    x, = struct.unpack_from("<f", b, off + 12 * v)
    struct.pack_into("<f", b, off + 12 * v, x + 1e5)
acc["min"][0] += 1e5; acc["max"][0] += 1e5
js = json.dumps(j).encode(); js += b" " * (-len(js) % 4)
rest = b[20 + n:]
out = struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(js) + len(rest)) + struct.pack("<II", len(js), 0x4E4F534A) + js + rest
open(sys.argv[2], "wb").write(out)
PY
refused "$tmp/far.glb" "too coarse to bake: move the asset near the origin"
echo "bake limits ok (cavity vertex 0: T00 $clean clean, $moved with one vertex at z = 1e6)"
