#!/usr/bin/env bash
# test_platform.sh — the platform logic of cmake/platform.cmake, configured here without
# an Android NDK or Xcode: a probe project (languages NONE, so no compiler is needed)
# includes the file with CMAKE_SYSTEM_NAME set to Android, iOS or left as the host's, and
# prints what it chose. Android gets a mock NDK sysroot holding libEGL.so and
# libGLESv3.so (empty files: find_library only looks for them), searched ONLY there, as
# the NDK's toolchain file sets it; with an empty sysroot the configure must fail rather
# than take the host's Mesa libraries. Then CMakePresets.json: it parses and has the
# presets docs/PLATFORMS.md names, the Android one with the NDK invocation.
# What this cannot test (no NDK, no macOS): compiling and linking for those targets.
set -euo pipefail
src=${DYNEM_SOURCE_DIR:-$(cd "$(dirname "$0")/.." && pwd)}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
status=0
fail() { echo "FAIL: $*"; status=1; }

mkdir -p "$tmp/probe"
cat >"$tmp/probe/CMakeLists.txt" <<EOF
cmake_minimum_required(VERSION 3.25)
project(dynem_platform_probe NONE)
if(MOCK_SYSTEM_NAME)
  set(CMAKE_SYSTEM_NAME \${MOCK_SYSTEM_NAME}) # as a toolchain file would
endif()
if(MOCK_SYSROOT) # what android.toolchain.cmake sets up
  set(CMAKE_SYSROOT \${MOCK_SYSROOT})
  set(CMAKE_FIND_ROOT_PATH \${MOCK_SYSROOT})
  set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
  set(CMAKE_SYSTEM_LIBRARY_PATH /usr/lib/aarch64-linux-android/24)
endif()
include("$src/cmake/platform.cmake")
dynem_platform_defaults()
message(STATUS "RESULT platform=\${DYNEM_PLATFORM}")
message(STATUS "RESULT bake=\${DYNEM_DEFAULT_WITH_BAKE}")
message(STATUS "RESULT shared=\${DYNEM_DEFAULT_SHARED_LIBS}")
dynem_platform_gl()
get_target_property(egl dynem_platform::egl INTERFACE_LINK_LIBRARIES)
get_target_property(gles dynem_platform::gles INTERFACE_LINK_LIBRARIES)
message(STATUS "RESULT egl=\${egl}")
message(STATUS "RESULT gles=\${gles}")
if(TARGET PkgConfig::EGL AND TARGET PkgConfig::GLES)
  message(STATUS "RESULT pkgconfig_targets=yes")
else()
  message(STATUS "RESULT pkgconfig_targets=no")
endif()
EOF

# probe NAME CMAKE_ARGS...: configure the probe; results in $tmp/NAME.out ("key=value")
probe() {
  local name=$1
  shift
  cmake -S "$tmp/probe" -B "$tmp/build-$name" "$@" >"$tmp/$name.log" 2>&1 || return 1
  sed -n 's/^-- RESULT //p' "$tmp/$name.log" >"$tmp/$name.out"
}
# expect NAME KEY VALUE-REGEX
expect() {
  local got
  got=$(sed -n "s/^$2=//p" "$tmp/$1.out")
  [[ $got =~ ^$3$ ]] || fail "$1: $2 = '$got', expected /$3/"
}

# the host (Linux): bake and shared by default, GL from pkg-config
if probe host; then
  expect host platform Linux
  expect host bake ON
  expect host shared ON
  expect host egl "PkgConfig::EGL"
  expect host gles "PkgConfig::GLES"
  expect host pkgconfig_targets yes
else
  fail "host probe failed to configure: $(tail -5 "$tmp/host.log")"
fi

# Android, mock NDK sysroot
ndk="$tmp/sysroot"
mkdir -p "$ndk/usr/lib/aarch64-linux-android/24"
touch "$ndk/usr/lib/aarch64-linux-android/24/libEGL.so" "$ndk/usr/lib/aarch64-linux-android/24/libGLESv3.so"
if probe android -DMOCK_SYSTEM_NAME=Android -DMOCK_SYSROOT="$ndk"; then
  expect android platform Android
  expect android bake OFF
  expect android shared ON
  expect android egl "$ndk/usr/lib/aarch64-linux-android/24/libEGL.so"
  expect android gles "$ndk/usr/lib/aarch64-linux-android/24/libGLESv3.so"
  expect android pkgconfig_targets no
else
  fail "Android probe failed to configure: $(tail -5 "$tmp/android.log")"
fi
# Android without the GL libraries in the sysroot: an error, not the host's libraries
mkdir -p "$tmp/empty-sysroot/usr/lib"
if probe android-empty -DMOCK_SYSTEM_NAME=Android -DMOCK_SYSROOT="$tmp/empty-sysroot"; then
  fail "Android with no libEGL/libGLESv3 in the sysroot configured (took: $(grep -E '^(egl|gles)=' "$tmp/android-empty.out" | tr '\n' ' '))"
else
  grep -q "libEGL / libGLESv3 not found in the NDK sysroot" "$tmp/android-empty.log" ||
    fail "Android, empty sysroot: not the expected message: $(grep -A2 'CMake Error' "$tmp/android-empty.log" | head -3)"
fi

# iOS: static, no bake, the OpenGLES framework and no EGL
if probe ios -DMOCK_SYSTEM_NAME=iOS; then
  expect ios platform iOS
  expect ios bake OFF
  expect ios shared OFF
  expect ios gles "-framework OpenGLES"
  expect ios egl "(|NOTFOUND|egl-NOTFOUND)"
  expect ios pkgconfig_targets no
else
  fail "iOS probe failed to configure: $(tail -5 "$tmp/ios.log")"
fi

# CMakePresets.json: parses (cmake itself), the presets, the NDK and Xcode invocations
presets=$(cd "$src" && cmake --list-presets=all 2>&1) || fail "cmake --list-presets: $presets"
for p in default clang asan runtime static android-arm64 ios; do
  grep -q "\"$p\"" <<<"$presets" || fail "CMakePresets.json has no configure preset '$p'"
done
python3 - "$src/CMakePresets.json" <<'EOF' || status=1
import json, sys
presets = {p["name"]: p for p in json.load(open(sys.argv[1]))["configurePresets"]}
def cache(name):
    vals, p = {}, presets[name]
    chain = [p]
    while "inherits" in p:
        p = presets[p["inherits"]]
        chain.append(p)
    for q in reversed(chain):
        vals.update(q.get("cacheVariables", {}))
    return vals
want = {
    "android-arm64": {"ANDROID_ABI": "arm64-v8a", "ANDROID_PLATFORM": "android-24", "DYNEM_WITH_BAKE": "OFF"},
    "ios": {"CMAKE_SYSTEM_NAME": "iOS", "BUILD_SHARED_LIBS": "OFF", "DYNEM_WITH_BAKE": "OFF"},
    "static": {"BUILD_SHARED_LIBS": "OFF", "DYNEM_WITH_BAKE": "OFF"},
    "asan": {"DYNEM_SANITIZE": "ON"},
    "clang": {"CMAKE_C_COMPILER": "clang-14"},
}
bad = [f"{n}: {k} = {cache(n).get(k)!r}, want {v!r}" for n, kv in want.items() for k, v in kv.items() if cache(n).get(k) != v]
if not presets["android-arm64"].get("toolchainFile", "").endswith("/build/cmake/android.toolchain.cmake"):
    bad.append("android-arm64: toolchainFile is not the NDK's build/cmake/android.toolchain.cmake")
if presets["ios"].get("generator") != "Xcode":
    bad.append("ios: generator is not Xcode")
for b in bad:
    print("FAIL: CMakePresets.json", b)
sys.exit(1 if bad else 0)
EOF

[ "$status" = 0 ] && echo "platform logic ok: host (bake, shared, pkg-config GL), Android (no bake, NDK libEGL/libGLESv3, error without them), iOS (static, no bake, OpenGLES framework); presets ok"
exit "$status"
