#!/usr/bin/env bash
# Installs into a temporary prefix and builds examples/minimal-host against it twice:
# with CMake's find_package(dynem) and with pkg-config. Both binaries must run.
set -euo pipefail
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cmake --install "$DYNEM_BUILD_DIR" --prefix "$tmp/prefix" >/dev/null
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
