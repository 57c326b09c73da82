#!/usr/bin/env bash
# test_static_build.sh — the static library (-DBUILD_SHARED_LIBS=OFF: libdynem.a) has the
# same public ABI as libdynem.so and works for a host that links it, as iOS links plugins
# (Unity's DllImport("__Internal")):
#   1. its default-visibility global symbols are exactly the DYNEM_API functions of
#      include/dynem/*.h (the set tests/test_exports.sh checks libdynem.so against), each
#      matched by a global pattern of the version script plugin/dynem.map; the Unity entry
#      points UnityPluginLoad / UnityPluginUnload are in it;
#   2. installed (cmake --install), it brings libdynem.a, dynemConfig.cmake and dynem.pc and
#      no libdynem.so; examples/minimal-host, lighting-from-hdr and session-room build
#      against it with find_package(dynem) and run with no libdynem at run time;
#      minimal-host builds with `pkg-config --static` too;
#   3. a Unity-like host linked statically: UnityPluginLoad with a fake IUnityGraphics
#      (Metal, as on iOS) reserves the event ids, UnityPluginUnload releases them.
# Runs in a static tree (make test-static: build-static/, runtime library only); a shared
# tree skips it (exit 77). DYNEM_BUILD_DIR, DYNEM_SOURCE_DIR as ctest sets them.
set -euo pipefail
export LC_ALL=C
build=${DYNEM_BUILD_DIR:?DYNEM_BUILD_DIR: the static build tree}
src=${DYNEM_SOURCE_DIR:-$(cd "$(dirname "$0")/.." && pwd)}
lib="$build/lib/libdynem.a"
if [ ! -f "$lib" ]; then
  echo "skipped: $build has no lib/libdynem.a (a shared tree); make test-static checks the static library"
  exit 77
fi
status=0
fail() { echo "FAIL: $*"; status=1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
san_c=()
san_cmake=()
if [ "${DYNEM_SANITIZE:-0}" = 1 ]; then
  san_c=("-fsanitize=address,undefined")
  san_cmake=("-DCMAKE_C_FLAGS=-fsanitize=address,undefined" "-DCMAKE_CXX_FLAGS=-fsanitize=address,undefined")
fi

# ---- 1. the public set -----------------------------------------------------------------
declared=$(perl -0777 -ne 's{/\*.*?\*/}{}gs; s{//[^\n]*}{}g; s{^\s*#[^\n]*}{}mg;
  print "$1\n" while /\bDYNEM_API\b[^;{]*?\b([A-Za-z_]\w*)\s*\(/g' "$src"/include/dynem/*.h | sort -u)
[ "$(grep -c . <<<"$declared")" -ge 50 ] || { echo "parsed only $(grep -c . <<<"$declared") DYNEM_API functions"; exit 1; }
# GLOBAL (not WEAK: C++ template instances from the std headers), DEFAULT visibility,
# defined (section index not UND): what a host can link to. Hidden internals (dynem__*,
# the glTF shim) are global in the archive too (that is what static means) but hidden.
public=$(readelf -sW "$lib" | awk '$5 == "GLOBAL" && $6 == "DEFAULT" && $7 != "UND" {print $8}' | sort -u)
[ -n "$public" ] || { echo "no public symbols in $lib"; exit 1; }
extra=$(comm -23 <(printf '%s\n' "$public") <(printf '%s\n' "$declared"))
missing=$(comm -13 <(printf '%s\n' "$public") <(printf '%s\n' "$declared"))
[ -z "$extra" ] || fail "libdynem.a exports what no header declares: $(tr '\n' ' ' <<<"$extra" | cut -c1-300)"
[ -z "$missing" ] || fail "declared with DYNEM_API but not in libdynem.a: $(tr '\n' ' ' <<<"$missing")"
for f in UnityPluginLoad UnityPluginUnload; do
  grep -qx "$f" <<<"$public" || fail "no $f in libdynem.a (Unity on iOS links the plugin statically)"
done
# The version script's global patterns (dynem_*, UnityPluginLoad, ...) as shell globs.
patterns=$(sed -n '/global:/,/local:/p' "$src/plugin/dynem.map" | tr -d ' \t;' | grep -v -e 'global:' -e 'local:' -e '^$')
unmatched=""
while read -r sym; do
  ok=0
  for p in $patterns; do
    # shellcheck disable=SC2053  # the pattern is a glob on purpose
    [[ $sym == $p ]] && { ok=1; break; }
  done
  [ "$ok" = 1 ] || unmatched+=" $sym"
done <<<"$public"
[ -z "$unmatched" ] || fail "public in libdynem.a but outside plugin/dynem.map's global patterns:$unmatched"
# and, where a shared tree is at hand (make test-static passes build/), libdynem.so's exports
shared=${DYNEM_SHARED_BUILD_DIR:-}/lib/libdynem.so
if [ -n "${DYNEM_SHARED_BUILD_DIR:-}" ] && [ -f "$shared" ]; then
  so=$(nm -D --defined-only "$shared" | awk 'NF == 3 {print $3}' | sed 's/@.*//' | sort -u)
  if [ "$so" = "$public" ]; then
    echo "public set = the exports of $shared ($(grep -c . <<<"$so"))"
  else
    fail "libdynem.a's public set differs from $shared's exports: $(diff <(echo "$so") <(echo "$public") | grep '^[<>]' | head -5 | tr '\n' ' ')"
  fi
fi
hidden_internal=$(readelf -sW "$lib" | awk '$6 == "HIDDEN" && $7 != "UND" && $8 ~ /^dynem__/' | wc -l)
[ "$hidden_internal" -gt 0 ] || fail "no hidden dynem__ internals in libdynem.a (built without -fvisibility=hidden?)"
echo "public set: $(grep -c . <<<"$public") symbols = the DYNEM_API functions, Unity entry points included; $hidden_internal hidden internals"

# ---- 2. install, find_package and pkg-config ---------------------------------------------
cmake --install "$build" --prefix "$tmp/prefix" >/dev/null
libdir=$(ls -d "$tmp/prefix"/lib*/ | head -1)
[ -f "$libdir/libdynem.a" ] || fail "cmake --install put no libdynem.a in $libdir"
! ls "$libdir"/libdynem.so* >/dev/null 2>&1 || fail "a static install must not contain libdynem.so"
[ -f "$libdir/cmake/dynem/dynemConfig.cmake" ] && [ -f "$libdir/pkgconfig/dynem.pc" ] ||
  fail "no dynemConfig.cmake or dynem.pc installed"

# build NAME: examples/NAME against the installed static library (find_package(dynem)).
build_example() {
  cmake -S "$src/examples/$1" -B "$tmp/$1" -DCMAKE_PREFIX_PATH="$tmp/prefix" "${san_cmake[@]}" >"$tmp/$1.log" 2>&1 &&
    cmake --build "$tmp/$1" >>"$tmp/$1.log" 2>&1 || { cat "$tmp/$1.log"; return 1; }
}
static_exe() { # no libdynem at run time: it is inside
  ! readelf -d "$1" | grep -q 'NEEDED.*libdynem' || { echo "$1 loads a shared libdynem"; return 1; }
}
if build_example minimal-host; then
  out=$("$tmp/minimal-host/minimal-host" 2>&1) || fail "minimal-host (find_package, static) failed: $out"
  grep -q "^dynem 0.1.0$" <<<"$out" || fail "minimal-host printed: $out"
  static_exe "$tmp/minimal-host/minimal-host" || fail "minimal-host is not statically linked to dynem"
  echo "find_package, static: $(grep '^dynem' <<<"$out")"
else
  fail "examples/minimal-host does not build against the static install"
fi

pc=$(dirname "$libdir/pkgconfig/dynem.pc")
cflags=$(PKG_CONFIG_PATH="$pc" pkg-config --cflags dynem)
libs=$(PKG_CONFIG_PATH="$pc" pkg-config --static --libs dynem)
# shellcheck disable=SC2086  # pkg-config output is a list of flags
if cc -std=c11 -Wall -Wextra -Werror "${san_c[@]}" $cflags "$src/examples/minimal-host/main.c" $libs -o "$tmp/pc-host"; then
  out=$("$tmp/pc-host" 2>&1) || fail "minimal-host (pkg-config --static) failed: $out"
  grep -q "^dynem 0.1.0$" <<<"$out" || fail "pkg-config minimal-host printed: $out"
  echo "pkg-config --static ($libs): $(grep '^dynem' <<<"$out")"
else
  fail "minimal-host does not link with pkg-config --static --libs dynem ($libs)"
fi

if build_example lighting-from-hdr; then
  # 256x128 PFM, little-endian (scale -1), every texel radiance (0.5, 1, 2)
  printf '\x00\x00\x00\x3f\x00\x00\x80\x3f\x00\x00\x00\x40' >"$tmp/texels"
  for _ in $(seq 15); do cat "$tmp/texels" "$tmp/texels" >"$tmp/t2" && mv "$tmp/t2" "$tmp/texels"; done
  { printf 'PF\n256 128\n-1\n'; cat "$tmp/texels"; } >"$tmp/const.pfm"
  out=$("$tmp/lighting-from-hdr/lighting-from-hdr" "$tmp/const.pfm")
  awk 'function off(v, want) { return (v - want) / want > 1e-4 || (want - v) / want > 1e-4 }
       { pi = 3.14159265; if (off($3, 0.5 * pi) || off($4, pi) || off($5, 2 * pi)) bad = 1 }
       END { exit (NR == 4 && !bad) ? 0 : 1 }' <<<"$out" ||
    fail "lighting-from-hdr (static): constant radiance must give irradiance pi x (0.5, 1, 2); got: $out"
  static_exe "$tmp/lighting-from-hdr/lighting-from-hdr" || fail "lighting-from-hdr is not statically linked"
else
  fail "examples/lighting-from-hdr does not build against the static install"
fi
if build_example session-room; then
  out=$("$tmp/session-room/session-room")
  grep -q "^frames 16 accepted 16 dropped 0$" <<<"$out" || fail "session-room (static): every view must be accepted: $out"
  awk '/^dominant light/ { if ($4 > 0.99) up = 1 } END { exit up ? 0 : 1 }' <<<"$out" ||
    fail "session-room (static): the dominant light must point up (+Y)"
else
  fail "examples/session-room does not build against the static install"
fi
echo "examples lighting-from-hdr, session-room: built against libdynem.a, ran"

# ---- 3. a Unity-like host, linked statically ---------------------------------------------
cat >"$tmp/unity_host.c" <<'EOF'
/* What Unity on iOS does with a statically linked plugin: the app registers
 * UnityPluginLoad/Unload (UnityRegisterRenderingPluginV5) and calls them directly. */
#include <dynem/unity.h>
#include <stdio.h>
#include <string.h>

static int reserved_first = -1, reserve_calls;
static int renderer(void) { return DYNEM_UNITY_RENDERER_METAL; }
static void on_event(dynem_unity_device_event_fn f) { (void)f; }
static int reserve(int count) { ++reserve_calls; return count == 3 ? (reserved_first = 40) : -1; }
static dynem_unity_graphics graphics = {renderer, on_event, on_event, reserve};
static void* get_split(uint64_t high, uint64_t low)
{
    return high == DYNEM_UNITY_GRAPHICS_GUID_HIGH && low == DYNEM_UNITY_GRAPHICS_GUID_LOW ? &graphics : NULL;
}
static void* get(dynem_unity_guid g) { return get_split(g.high, g.low); }

int main(void)
{
    dynem_unity_interfaces ifs = {.GetInterface = get, .GetInterfaceSplit = get_split};
    if (dynem_unity_event_id(DYNEM_UNITY_EVENT_CREATE) != -1) return printf("event id before UnityPluginLoad\n"), 1;
    UnityPluginLoad(&ifs);
    int create = dynem_unity_event_id(DYNEM_UNITY_EVENT_CREATE), release = dynem_unity_event_id(DYNEM_UNITY_EVENT_RELEASE);
    if (reserve_calls != 1 || create != reserved_first || release != reserved_first + 2)
        return printf("UnityPluginLoad: reserve calls %d, ids %d..%d (want %d..%d)\n", reserve_calls, create, release,
                      reserved_first, reserved_first + 2), 1;
    if (!dynem_unity_render_event_func()) return printf("no render event callback\n"), 1;
    UnityPluginUnload();
    if (dynem_unity_event_id(DYNEM_UNITY_EVENT_CREATE) != -1) return printf("event id after UnityPluginUnload\n"), 1;
    printf("unity host (static): event ids %d..%d reserved, released at unload\n", create, release);
    return 0;
}
EOF
# shellcheck disable=SC2086
if cc -std=c11 -Wall -Wextra -Werror "${san_c[@]}" $cflags "$tmp/unity_host.c" $libs -o "$tmp/unity-host"; then
  out=$("$tmp/unity-host" 2>&1) || fail "Unity-like static host: $out"
  echo "$out" | tail -1
else
  fail "the Unity-like host does not link against libdynem.a"
fi

[ "$status" = 0 ] && echo "static library ok: $(du -k "$lib" | cut -f1) KiB, public ABI = libdynem.so's"
exit "$status"
