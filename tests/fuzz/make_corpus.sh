#!/usr/bin/env bash
# make_corpus.sh BUILD_DIR — regenerates the seed corpora of the file-parser fuzz targets
# (tests/fuzz/corpus/{image,gltf,gltf_files,em_file}/) from our own tools: BUILD_DIR is a
# normal (non-fuzz) tree with the CLI and libdynem.so built. Procedural meshes from
# `dynem mesh`, baked (transfer + shadow plane), Draco-compressed and quantized by
# `dynem bake`; their .gltf / data-uri / external-buffer / raw .drc variants and the .hdr
# and .pfm seeds by make_corpus.py; EXR images, EM files and acquirer state files by
# make_corpus_exr.cpp (compiled here against BUILD_DIR's library and OpenEXR), raw Draco
# encodings by make_corpus_drc.cpp (libdraco). The seeds
# are small (each target's corpus well under 1 MB); commit the result.
set -euo pipefail
build=$(cd "${1:?usage: make_corpus.sh BUILD_DIR}" && pwd)
here=$(cd "$(dirname "$0")" && pwd)
src=$(cd "$here/../.." && pwd)
cli=$build/bin/dynem
[ -x "$cli" ] || { echo "make_corpus: no $cli" >&2; exit 2; }
corpus=$here/corpus
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for t in image gltf gltf_files em_file; do
  mkdir -p "$corpus/$t"
  find "$corpus/$t" -maxdepth 1 -type f ! -name '.*' -delete
done

# glTF: procedural meshes, then baked variants of two of them
mkdir -p "$tmp/glb"
for m in triangle box disc; do "$cli" mesh $m -o "$tmp/glb/$m.glb" >/dev/null; done
"$cli" mesh sphere --detail 1 -o "$tmp/glb/sphere.glb" >/dev/null
"$cli" mesh cavity --detail 1 -o "$tmp/glb/cavity.glb" >/dev/null
bake=(--bands 2 --rays 8 --plane 4 --threads 1)
"$cli" bake "$tmp/glb/box.glb" -o "$tmp/glb/box-baked.glb" "${bake[@]}" >/dev/null
"$cli" bake "$tmp/glb/box.glb" -o "$tmp/glb/box-baked-quantized.glb" "${bake[@]}" --quantize >/dev/null
"$cli" bake "$tmp/glb/sphere.glb" -o "$tmp/glb/sphere-baked-draco.glb" "${bake[@]}" --draco >/dev/null
"$cli" bake "$tmp/glb/triangle.glb" -o "$tmp/glb/triangle-baked-rgb.glb" --bands 3 --rays 8 --plane 2 \
  --threads 1 --albedo 0.8,0.5,0.2 --bounces 1 >/dev/null
cp "$tmp"/glb/*.glb "$corpus/gltf/"
python3 "$here/make_corpus.py" gltf "$tmp/glb" "$corpus/gltf" "$corpus/gltf_files"
python3 "$here/make_corpus.py" images "$corpus/image"

# raw Draco streams in the encodings the baker does not write
c++ -std=c++17 -O1 -o "$tmp/make_corpus_drc" "$here/make_corpus_drc.cpp" -ldraco
"$tmp/make_corpus_drc" "$corpus/gltf"

# OpenEXR images, EM and state files
# shellcheck disable=SC2046
c++ -std=c++17 -O1 -o "$tmp/make_corpus_exr" "$here/make_corpus_exr.cpp" -I"$src/include" \
  $(pkg-config --cflags --libs OpenEXR) -L"$build/lib" -ldynem -Wl,-rpath,"$build/lib"
"$tmp/make_corpus_exr" "$corpus/image" "$corpus/em_file"
cp "$corpus/em_file/em-32x16.exr" "$corpus/image/em-32x16.exr"

for t in image gltf gltf_files em_file; do
  echo "make_corpus: $t: $(find "$corpus/$t" -type f ! -name '.*' | wc -l) files, $(du -sk "$corpus/$t" | cut -f1) kB"
done
