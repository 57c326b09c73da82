#!/usr/bin/env bash
# libdynem.so exports exactly the public ABI: every defined dynamic symbol is a function
# that include/dynem/*.h declares with DYNEM_API (the Unity entry points UnityPluginLoad /
# UnityPluginUnload are the only other names allowed, once they exist), and every such
# function is exported. No test fixture (synthetic room, procedural meshes), bench hook
# or dynem__ internal, and nothing from the libraries it links. And the CLI binaries
# (dynem, dynem-osmesa) are clients of libdynem.so: they load it (NEEDED libdynem.so.0)
# and define none of the library's own symbols (no plugin/ object linked in).
set -euo pipefail
export LC_ALL=C # one collation for sort and comm
lib="$DYNEM_BUILD_DIR/lib/libdynem.so"
headers=("$DYNEM_SOURCE_DIR"/include/dynem/*.h)
[ -f "$lib" ] || { echo "missing $lib"; exit 1; }
fail() { echo "FAIL: $*"; status=1; }
status=0

# The header's ABI: function names after DYNEM_API, comments and preprocessor lines
# removed (the DYNEM_API definition itself is a #define).
declared=$(perl -0777 -ne 's{/\*.*?\*/}{}gs; s{//[^\n]*}{}g; s{^\s*#[^\n]*}{}mg;
  print "$1\n" while /\bDYNEM_API\b[^;{]*?\b([A-Za-z_]\w*)\s*\(/g' "${headers[@]}" | sort -u)
[ "$(printf '%s\n' "$declared" | grep -c .)" -ge 50 ] ||
  { echo "parsed only $(printf '%s\n' "$declared" | grep -c .) DYNEM_API functions from the headers"; exit 1; }

exports=$(nm -D --defined-only "$lib" | awk 'NF == 3 {print $3}' | sed 's/@.*//' | sort -u)
[ -n "$exports" ] || { echo "no exports at all in $lib"; exit 1; }
allowed=$(printf '%s\nUnityPluginLoad\nUnityPluginUnload\n' "$declared" | sort -u)

extra=$(comm -23 <(printf '%s\n' "$exports") <(printf '%s\n' "$allowed"))
if [ -n "$extra" ]; then
  fail "libdynem.so exports symbols no public header declares:"
  printf '%s\n' "$extra" | c++filt | sed 's/^/  /'
  fixtures=$(printf '%s\n' "$extra" | grep -E '^dynem__|synth|meshgen|bench' || true)
  [ -z "$fixtures" ] || fail "of which internals or test/bench fixtures: $(echo $fixtures)"
fi
missing=$(comm -13 <(printf '%s\n' "$exports") <(printf '%s\n' "$declared"))
[ -z "$missing" ] || fail "declared with DYNEM_API but not exported: $(echo $missing)"

# The library's own symbols: every dynem_* / dynem__* name and the C++ glTF shim
# (namespace dynem_gltf) defined in libdynem.so's full symbol table (hidden ones
# included). A CLI that defines any of them has plugin/ objects linked in.
own=$(nm --defined-only "$lib" 2>/dev/null | awk 'NF == 3 {print $3}' |
  grep -E '^dynem_|10dynem_gltf' | sort -u || true)
[ "$(printf '%s\n' "$own" | grep -c '^dynem__')" -gt 0 ] ||
  { echo "$lib has no symbol table with its internals (stripped?): cannot check the CLI"; exit 1; }
for exe in dynem dynem-osmesa; do
  bin="$DYNEM_BUILD_DIR/bin/$exe" # the binary itself (an emulated tree's DYNEM_BIN holds wrappers)
  [ -x "$bin" ] || { fail "missing $bin"; continue; }
  readelf -d "$bin" | grep -q 'NEEDED.*\[libdynem\.so\.0\]' ||
    fail "$exe does not load libdynem.so.0 (NEEDED: $(readelf -d "$bin" | sed -n 's/.*NEEDED.*\[\(.*\)\]/\1/p' | tr '\n' ' '))"
  inside=$(comm -12 <(nm --defined-only "$bin" | awk 'NF == 3 {print $3}' | sort -u) <(printf '%s\n' "$own"))
  if [ -n "$inside" ]; then
    fail "$exe defines $(printf '%s\n' "$inside" | wc -l) of libdynem's own symbols (library objects linked in), e.g.:"
    printf '%s\n' "$inside" | awk '/^_Z/ {cxx[++n] = $0; next} {print} END {for (i = 1; i <= n; ++i) print cxx[i]}' |
      c++filt | cut -c1-100 | sed -n '1,8s/^/  /p'
  fi
done
[ "$status" = 0 ] && echo "exports ok: $(printf '%s\n' "$exports" | wc -l) public functions; dynem, dynem-osmesa load libdynem.so"
exit "$status"
