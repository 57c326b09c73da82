#!/usr/bin/env bash
# Installs into a temporary prefix; the installed CLI (bin/dynem, bin/dynem-osmesa) runs
# from it. Builds examples/minimal-host against it twice:
# with CMake's find_package(dynem) and with pkg-config. Both binaries must run. Then
# builds examples/lighting-from-hdr and runs it on a constant-radiance PFM: the
# irradiance must be π at every normal.
set -euo pipefail
if [ -n "${DYNEM_EMULATOR:-}" ]; then
  echo "skipped: emulated cross build (the examples would be built for the host against target libraries)"
  exit 77
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cmake --install "$DYNEM_BUILD_DIR" --prefix "$tmp/prefix" >/dev/null

# The installed CLI runs from the prefix alone (its RPATH: the installed library, not the
# build tree's), and --gl osmesa finds the installed dynem-osmesa beside it.
cli="$tmp/prefix/bin/dynem"
[ -x "$cli" ] && [ -x "$tmp/prefix/bin/dynem-osmesa" ] || { echo "cmake --install: no bin/dynem and bin/dynem-osmesa"; exit 1; }
loaded=$(ldd "$cli" | awk '/libdynem\.so/ { print $3 }')
case $(realpath "$loaded") in "$(realpath "$tmp/prefix")"/lib*) ;;
  *) echo "installed dynem loads '$loaded', not the installed libdynem.so"; exit 1 ;; esac
out=$("$cli" version)
echo "installed CLI: $out"
grep -q "^dynem 0.1.0$" <<<"$out"
"$cli" help | grep -q "^  replay " || { echo "installed 'dynem help' lists no replay"; exit 1; }
"$cli" bake --help | grep -q -- "--rays R" || { echo "installed 'dynem bake --help' lists no --rays"; exit 1; }
"$tmp/prefix/bin/dynem-osmesa" version | grep -q "^dynem 0.1.0$"
"$cli" render --procedural sphere --size 32,24 --gl osmesa -o "$tmp/osmesa.png" | grep -q osmesa ||
  { echo "installed 'dynem render --gl osmesa' did not run dynem-osmesa"; exit 1; }
example="$DYNEM_SOURCE_DIR/examples/minimal-host"
san_flags=()
if [ "${DYNEM_SANITIZE:-0}" = 1 ]; then san_flags=(-DCMAKE_C_FLAGS=-fsanitize=address,undefined); fi
cmake -S "$example" -B "$tmp/cmake-build" -DCMAKE_PREFIX_PATH="$tmp/prefix" "${san_flags[@]}" >/dev/null
cmake --build "$tmp/cmake-build" >/dev/null
out=$(LD_LIBRARY_PATH="$tmp/prefix/lib" "$tmp/cmake-build/minimal-host")
echo "find_package: $out"
grep -q "dynem 0.1.0" <<<"$out"

libdir=$(ls -d "$tmp/prefix"/lib*/pkgconfig | head -1)
cflags=$(PKG_CONFIG_PATH="$libdir" pkg-config --cflags dynem)
libs=$(PKG_CONFIG_PATH="$libdir" pkg-config --libs dynem)
san=""
[ "${DYNEM_SANITIZE:-0}" = 1 ] && san="-fsanitize=address,undefined"
cc -std=c11 -Wall -Wextra -Werror $san $cflags "$example/main.c" $libs -o "$tmp/pc-host"
out=$(LD_LIBRARY_PATH="$(dirname "$libdir")" "$tmp/pc-host")
echo "pkg-config: $out"
grep -q "dynem 0.1.0" <<<"$out"

example="$DYNEM_SOURCE_DIR/examples/lighting-from-hdr"
cmake -S "$example" -B "$tmp/light-build" -DCMAKE_PREFIX_PATH="$tmp/prefix" "${san_flags[@]}" >/dev/null
cmake --build "$tmp/light-build" >/dev/null
# 256x128 PFM, little-endian (scale -1), every texel radiance (0.5, 1, 2): one texel,
# doubled 15 times
printf '\x00\x00\x00\x3f\x00\x00\x80\x3f\x00\x00\x00\x40' >"$tmp/texels"
for i in $(seq 15); do cat "$tmp/texels" "$tmp/texels" >"$tmp/t2" && mv "$tmp/t2" "$tmp/texels"; done
{ printf 'PF\n256 128\n-1\n'; cat "$tmp/texels"; } >"$tmp/const.pfm"
out=$(LD_LIBRARY_PATH="$(dirname "$libdir")" "$tmp/light-build/lighting-from-hdr" "$tmp/const.pfm")
echo "$out"
awk 'function off(v, want) { return (v - want) / want > 1e-4 || (want - v) / want > 1e-4 }
     { pi = 3.14159265; if (off($3, 0.5 * pi) || off($4, pi) || off($5, 2 * pi)) bad = 1 }
     END { exit (NR == 4 && !bad) ? 0 : 1 }' <<<"$out" || { echo "constant radiance must give irradiance pi x (0.5, 1, 2)"; exit 1; }

# examples/session-room: the whole pipeline through dynem_session on a room whose ceiling
# is the brightest surface: every view accepted, the dominant light straight up.
example="$DYNEM_SOURCE_DIR/examples/session-room"
cmake -S "$example" -B "$tmp/room-build" -DCMAKE_PREFIX_PATH="$tmp/prefix" "${san_flags[@]}" >/dev/null
cmake --build "$tmp/room-build" >/dev/null
out=$(LD_LIBRARY_PATH="$(dirname "$libdir")" "$tmp/room-build/session-room")
echo "$out"
grep -q "^frames 16 accepted 16 dropped 0$" <<<"$out" || { echo "session-room: every view must be accepted"; exit 1; }
awk '/^dominant light/ { if ($4 > 0.99) up = 1 } END { exit up ? 0 : 1 }' <<<"$out" ||
  { echo "session-room: the dominant light must point up (+Y)"; exit 1; }
