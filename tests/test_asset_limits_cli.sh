#!/usr/bin/env bash
# dynem bake on hostile inputs (issue 12): the robustness probe's files in tests/regress/
# and non-regular inputs. Each must end quickly (timeout) with exit 1 and a message naming
# the input and what is wrong with it: never a signal, a hang or gigabytes of memory
# (ulimit -v in the plain build; ASan needs its large address space, so not there).
set -uo pipefail
bin="$DYNEM_BIN/dynem"
regress="$DYNEM_SOURCE_DIR/tests/regress"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
"$bin" help | grep -q "^  bake " || { echo "SKIP: this dynem has no bake command"; exit 77; }

# expect_bake INPUT MESSAGE: exit 1 within 30 s, stderr containing MESSAGE (fixed string)
expect_bake() {
  local in="$1" want="$2" rc
  (
    [ "${DYNEM_SANITIZE:-0}" = 1 ] || ulimit -v 2000000
    exec timeout 30 "$bin" bake "$in" -o "$tmp/out.glb" --rays 4 --plane 2
  ) >"$tmp/log" 2>&1
  rc=$?
  [ $rc = 1 ] || fail "bake $in: exit $rc (want 1): $(head -c 600 "$tmp/log")"
  grep -qF -- "$want" "$tmp/log" || fail "bake $in: message '$(head -c 600 "$tmp/log")' lacks '$want'"
  [ ! -e "$tmp/out.glb" ] || fail "bake $in wrote an output"
}

expect_bake "$regress/90-deep-extras-100000.glb" "90-deep-extras-100000.glb': GLB JSON chunk nests deeper than 128 levels"
expect_bake "$regress/66-node-dag-explosion-64x2-no-mesh-below.glb" "nodes[60] is reached twice in the scene"
expect_bake "$regress/19b-no-bufferview-count-49999998.glb" "accessor 0 has no bufferView and count 49999998"
expect_bake "$regress/36-index-signed-byte.glb" "componentType 5120 is not an index type"
expect_bake "$regress/buf-passwd.gltf" \
  "buf-passwd.gltf': buffers[1].uri '../../../../../../../../etc/passwd' resolves to '/etc/passwd', outside the asset's directory"

# the "Messages that mislead" of the issue: a directory, a buffer uri '.', /proc files
mkdir "$tmp/dir"
expect_bake "$tmp/dir" "'$tmp/dir' is a directory, not a file"
mkfifo "$tmp/fifo"
expect_bake "$tmp/fifo" "'$tmp/fifo' is not a regular file"
expect_bake /dev/zero "'/dev/zero' is not a regular file"
[ -r /proc/self/maps ] && expect_bake /proc/self/maps "'/proc/self/maps' is empty (or a special file that reports size 0"
# a triangle document: `tri` opens the buffers array with a data-URI buffer (left open)
tri='"buffers":[{"byteLength":36,"uri":"data:application/octet-stream;base64,AACAvwAAAAAAAIC/AAAAAAAAAAAAAIA/AACAPwAAAAAAAIC/"}'
body='"bufferViews":[{"buffer":0,"byteLength":36}],
"accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3"}],
"meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],"nodes":[{"mesh":0}],"scenes":[{"nodes":[0]}]'
echo "{\"asset\":{\"version\":\"2.0\"},$tri,{\"byteLength\":36,\"uri\":\".\"}],$body}" >"$tmp/dot.gltf"
expect_bake "$tmp/dot.gltf" "dot.gltf': buffers[1].uri '.' names the asset's directory, not a file"
echo "{\"asset\":{\"version\":\"2.0\"},$tri,{\"byteLength\":36,\"uri\":\"/proc/self/maps\"}],$body}" >"$tmp/proc.gltf"
expect_bake "$tmp/proc.gltf" "buffers[1].uri '/proc/self/maps' is an absolute path"
echo "{\"asset\":{\"version\":\"2.0\"},$tri,{\"byteLength\":36,\"uri\":\"fifo\"}],$body}" >"$tmp/fifo.gltf"
expect_bake "$tmp/fifo.gltf" "buffers[1].uri 'fifo' is not a regular file"

# the same document with only its data-URI buffer bakes
echo "{\"asset\":{\"version\":\"2.0\"},$tri],$body}" >"$tmp/ok.gltf"
"$bin" bake "$tmp/ok.gltf" -o "$tmp/ok.glb" --rays 4 --plane 2 >"$tmp/log" 2>&1 || fail "good triangle: $(cat "$tmp/log")"
grep -q "bake: 3 vertices" "$tmp/log" || fail "good triangle: $(cat "$tmp/log")"
echo "PASS"
