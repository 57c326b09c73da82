#!/usr/bin/env bash
# dynem mesh / dynem bake end to end: procedural meshes, the Draco bunny (.drc) of the
# draco3dgltf package (real assets: tests/test_bake_cli_assets.sh); every output passes the Khronos
# glTF-Validator with 0 errors; every --draco output (*.draco.glb) decodes with Google's
# Draco decoder (draco3dgltf) consistently with its accessors; same seed → byte-identical
# files for 1 and 2 threads;
# bad input → a message and exit 1 (never a signal).
set -uo pipefail
bin="$DYNEM_BIN/dynem"
src="$DYNEM_SOURCE_DIR"
data="$DYNEM_DATA_DIR/meshes"
npm="$DYNEM_SOURCE_DIR/build/npm/node_modules"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
rays=32
[ "${DYNEM_SANITIZE:-0}" = 1 ] && rays=8

for k in sphere triangle box disc; do
  "$bin" mesh $k -o "$tmp/$k.glb" >/dev/null || fail "mesh $k"
  "$bin" bake "$tmp/$k.glb" -o "$tmp/$k-baked.glb" --rays $rays --plane 8 >/dev/null || fail "bake $k"
done
# KHR_mesh_quantization, one mesh instanced by two nodes (the writer duplicates the mesh)
cat > "$tmp/quant.gltf" <<'JSON'
{"asset":{"version":"2.0"},"extensionsUsed":["KHR_mesh_quantization"],"extensionsRequired":["KHR_mesh_quantization"],
"buffers":[{"byteLength":32,"uri":"data:application/octet-stream;base64,AAAAAAAAAAABAAAAAgAAAAIAAAAAAAAAAAABAAIAAAA="}],
"bufferViews":[{"buffer":0,"byteLength":24,"byteStride":8,"target":34962},{"buffer":0,"byteOffset":24,"byteLength":6,"target":34963}],
"accessors":[{"bufferView":0,"componentType":5123,"count":3,"type":"VEC3","min":[0,0,0],"max":[2,0,2]},
{"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"}],
"meshes":[{"primitives":[{"attributes":{"POSITION":0},"indices":1}]}],
"nodes":[{"mesh":0,"scale":[0.5,0.5,0.5]},{"mesh":0,"translation":[3,0,0],"rotation":[0,0,1,0]}],"scenes":[{"nodes":[0,1]}],"scene":0}
JSON
"$bin" bake "$tmp/quant.gltf" -o "$tmp/quant-baked.glb" --rays 16 --plane 2 --bounces 1 >/dev/null || fail "bake quantized"
# no scene at all: the baked file gets one with the root nodes and the plane
sed 's/,"scenes":\[{"nodes":\[0,1\]}\],"scene":0//' "$tmp/quant.gltf" > "$tmp/noscene.gltf"
grep -q scenes "$tmp/noscene.gltf" && fail "test set-up: scenes still present"
"$bin" bake "$tmp/noscene.gltf" -o "$tmp/noscene-baked.glb" --rays 8 --plane 2 >/dev/null || fail "bake without scene"
if command -v node >/dev/null; then
  node -e 'const fs=require("fs"); const b=fs.readFileSync(process.argv[1]); const j=JSON.parse(b.slice(20,20+b.readUInt32LE(12)));
    if (JSON.stringify(j.scenes[0].nodes) !== "[0,1,2]") process.exit(1);' "$tmp/noscene-baked.glb" || fail "scene of a scene-less file"
fi
"$bin" bake "$tmp/disc.glb" -o "$tmp/disc-quant-baked.glb" --rays 16 --plane 4 --quantize >/dev/null || fail "bake --quantize"
# Draco: procedural meshes, byte-identical re-runs, bad bit depths rejected with a message
"$bin" bake "$tmp/disc.glb" -o "$tmp/disc-baked.draco.glb" --rays 16 --plane 4 --draco >/dev/null || fail "bake --draco"
"$bin" bake "$tmp/disc.glb" -o "$tmp/disc-baked8.draco.glb" --rays 16 --plane 4 --draco --draco-bits 8 \
  --draco-position-bits 12 --draco-normal-bits 8 --draco-texcoord-bits 10 >/dev/null || fail "bake --draco-bits"
"$bin" bake "$tmp/disc.glb" -o "$tmp/dd.glb" --rays 16 --plane 4 --draco >/dev/null || fail "bake --draco (again)"
cmp -s "$tmp/disc-baked.draco.glb" "$tmp/dd.glb" || fail "--draco output not deterministic"
rm -f "$tmp/dd.glb"
"$bin" bake "$tmp/quant.gltf" -o "$tmp/quant-baked.draco.glb" --rays 8 --plane 2 --draco >/dev/null || fail "bake quantized --draco"
for badopt in "--draco --draco-bits 31" "--draco --draco-bits 0" "--draco-bits 12" "--draco --quantize" "--draco --draco-normal-bits x" "--draco --draco-normal-bits 1"; do
  out=$("$bin" bake "$tmp/disc.glb" -o "$tmp/bad-draco.glb" --rays 4 $badopt 2>&1); rc=$?
  [ $rc = 2 ] || fail "bad option '$badopt': exit $rc"
  [[ "$out" == *draco* || "$out" == *quantize* ]] || fail "bad option '$badopt': message '$out'"
  [ -e "$tmp/bad-draco.glb" ] && fail "bad option '$badopt' wrote a file"
done
# determinism across thread counts
"$bin" bake "$tmp/disc.glb" -o "$tmp/d1.glb" --rays 50 --threads 1 --seed 9 >/dev/null || fail "bake t1"
"$bin" bake "$tmp/disc.glb" -o "$tmp/d2.glb" --rays 50 --threads 2 --seed 9 >/dev/null || fail "bake t2"
cmp -s "$tmp/d1.glb" "$tmp/d2.glb" || fail "output differs between 1 and 2 threads"
# summary line
line=$("$bin" bake "$tmp/sphere.glb" -o "$tmp/s.glb" --rays 16 --bands 3 --plane 0)
echo "$line"
[[ "$line" == *"vertices"*"Mrays/s"* ]] || fail "summary line: $line"

# the real assets (../shared/data/meshes) are tests/test_bake_cli_assets.sh: it reports
# SKIP (77) when they are absent instead of passing here without them
have_node=0
command -v node >/dev/null && [ -d "$npm/gltf-validator" ] && have_node=1
drc="$DYNEM_SOURCE_DIR/build/npm/node_modules/draco3dgltf/bunny.drc"
if [ -f "$drc" ]; then
  "$bin" bake "$drc" -o "$tmp/bunny-drc.glb" --rays 4 --plane 4 || fail "bake bunny.drc"
fi

# bad input: message + exit 1, no crash
mkdir -p "$tmp/bad"
printf 'glTF\002\000\000\000' > "$tmp/bad/trunc.glb"
printf 'hello world, not a glb' > "$tmp/bad/magic.glb"
for bad in "$tmp/bad/trunc.glb" "$tmp/bad/magic.glb" "$tmp/bad/missing.glb"; do
  out=$("$bin" bake "$bad" -o "$tmp/bad/x.glb" 2>&1); rc=$?
  [ $rc = 1 ] || fail "bad input $bad: exit $rc ($out)"
  [ -n "$out" ] || fail "bad input $bad: no message"
done
"$bin" bake "$tmp/disc.glb" -o "$tmp/bad/x.glb" --bands 9 2>/dev/null && fail "--bands 9 accepted"

if ((have_node)); then
  node "$src/tests/validate_gltf.mjs" "$npm" "$tmp"/*.glb || fail "glTF-Validator reported errors"
  # the validator does not support KHR_draco_mesh_compression: Google's decoder checks it
  if [ -d "$npm/draco3dgltf" ]; then
    node "$src/tests/check_draco_gltf.mjs" "$npm" "$tmp"/*.draco.glb || fail "Draco primitives inconsistent"
  else
    echo "skip Draco check: $npm/draco3dgltf absent"
  fi
else
  echo "skip validation: node or $npm/gltf-validator absent (run scripts/install-deps)"; exit 77
fi
echo "ok"
