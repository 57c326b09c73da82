#!/usr/bin/env bash
# dynem bake on the real assets of ../shared/data/meshes (bunny.glb, bunny-draco.glb,
# box-draco.glb, duck.glb): plain and --draco bakes, re-bakes of baked files, a .gltf with
# an external .bin and a percent-encoded external image (made from duck.glb), a truncated
# bunny (a message and exit 1); every output passes the Khronos glTF-Validator with 0
# errors and every --draco output decodes with Google's Draco decoder.
# Exit 77 (SKIP) when any asset is absent (the present ones are still checked) or node /
# the validator is missing: a missing data set never counts as a pass.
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
have() { [ -f "$data/$1" ]; }

absent=()
for f in bunny.glb bunny-draco.glb box-draco.glb duck.glb; do
  have "$f" || absent+=("$f")
done
if ((${#absent[@]} == 4)); then
  echo "SKIP: no real assets in $data (../shared/data absent)"
  exit 77
fi
have_node=0
command -v node >/dev/null && [ -d "$npm/gltf-validator" ] && have_node=1

for f in bunny.glb bunny-draco.glb box-draco.glb duck.glb; do
  have "$f" || continue
  "$bin" bake "$data/$f" -o "$tmp/${f%.glb}-baked.glb" --rays $rays --plane 8 || fail "bake $f"
done
for f in bunny-draco.glb box-draco.glb duck.glb; do
  have "$f" || continue
  "$bin" bake "$data/$f" -o "$tmp/${f%.glb}-baked.draco.glb" --rays 4 --plane 4 --draco >/dev/null || fail "bake $f --draco"
done
if have duck.glb; then
  "$bin" bake "$tmp/duck-baked.glb" -o "$tmp/duck-rebaked.glb" --rays 4 --plane 4 >/dev/null || fail "re-bake of a baked file"
  "$bin" bake "$tmp/duck-baked.glb" -o "$tmp/duck-rebaked.draco.glb" --rays 4 --plane 4 --draco >/dev/null ||
    fail "--draco re-bake of a baked file"
  "$bin" bake "$tmp/duck-baked.draco.glb" -o "$tmp/duck-draco-plain-rebaked.glb" --rays 4 --plane 4 >/dev/null ||
    fail "plain re-bake of a Draco file"
  "$bin" bake "$data/duck.glb" -o "$tmp/duck-bounce-baked.glb" --rays 8 --plane 4 --bounces 1 >/dev/null || fail "bounce bake"
  if ((have_node)); then
    # a .gltf with an external .bin and an external (percent-encoded) image, made from duck.glb
    node -e '
      const fs=require("fs"); const b=fs.readFileSync(process.argv[1]);
      const jl=b.readUInt32LE(12); const j=JSON.parse(b.slice(20,20+jl).toString());
      const bl=j.buffers[0].byteLength; fs.writeFileSync(process.argv[2]+"/duck.bin", b.slice(28+jl,28+jl+bl));
      const bin=b.slice(28+jl,28+jl+bl);
      if (j.images && j.images.length && j.images[0].bufferView !== undefined) {
        const v=j.bufferViews[j.images[0].bufferView], o=v.byteOffset||0;
        fs.writeFileSync(process.argv[2]+"/duck image.png", bin.slice(o,o+v.byteLength));
        delete j.images[0].bufferView; delete j.images[0].mimeType; j.images[0].uri="duck%20image.png"; }
      j.buffers[0].uri="duck.bin"; fs.writeFileSync(process.argv[2]+"/duck.gltf", JSON.stringify(j));' "$data/duck.glb" "$tmp" \
      || fail "making duck.gltf"
    "$bin" bake "$tmp/duck.gltf" -o "$tmp/duck-gltf-baked.glb" --rays 4 --plane 4 >/dev/null || fail "bake .gltf + .bin"
    node -e '
      const fs=require("fs"); const b=fs.readFileSync(process.argv[1]); const j=JSON.parse(b.slice(20,20+b.readUInt32LE(12)));
      const im=j.images[0]; if (im.uri || im.bufferView === undefined || im.mimeType !== "image/png") process.exit(1);' \
      "$tmp/duck-gltf-baked.glb" || fail "external image not embedded in the glb"
  fi
fi
if have bunny.glb; then
  mkdir -p "$tmp/bad"
  head -c 600000 "$data/bunny.glb" > "$tmp/bad/cut.glb"
  out=$("$bin" bake "$tmp/bad/cut.glb" -o "$tmp/bad/x.glb" 2>&1); rc=$?
  [ $rc = 1 ] || fail "truncated bunny: exit $rc ($out)"
  [ -n "$out" ] || fail "truncated bunny: no message"
fi

if ((have_node)); then
  node "$src/tests/validate_gltf.mjs" "$npm" "$tmp"/*.glb || fail "glTF-Validator reported errors"
  if [ -d "$npm/draco3dgltf" ]; then
    node "$src/tests/check_draco_gltf.mjs" "$npm" "$tmp"/*.draco.glb || fail "Draco primitives inconsistent"
  else
    echo "SKIP: Draco check: $npm/draco3dgltf absent"; exit 77
  fi
else
  echo "SKIP: validation: node or $npm/gltf-validator absent (run scripts/install-deps)"; exit 77
fi
if ((${#absent[@]})); then
  echo "SKIP: ${absent[*]} absent in $data (the others passed)"
  exit 77
fi
echo "ok"
