#!/usr/bin/env bash
# The shared library exports only the public ABI: dynem_* (and the Unity entry points).
set -euo pipefail
lib="$DYNEM_BUILD_DIR/lib/libdynem.so"
[ -f "$lib" ] || { echo "missing $lib"; exit 1; }
exports=$(nm -D --defined-only "$lib" | awk '$2 ~ /^[TDBRVWi]$/ {print $3}')
[ -n "$exports" ] || { echo "no exports at all in $lib"; exit 1; }
bad=$(printf '%s\n' "$exports" | grep -Ev '^(dynem_[a-z0-9_]+|UnityPluginLoad|UnityPluginUnload)$' || true)
if [ -n "$bad" ]; then
  echo "unexpected exported symbols:"; printf '  %s\n' $bad; exit 1
fi
for must in dynem_version dynem_status_string dynem_context_create dynem_context_destroy dynem_last_error; do
  printf '%s\n' "$exports" | grep -qx "$must" || { echo "missing export $must"; exit 1; }
done
# Internal helpers must not leak out.
! printf '%s\n' "$exports" | grep -q '^dynem__' || { echo "internal dynem__ symbols exported"; exit 1; }
echo "exports ok: $(printf '%s\n' "$exports" | wc -l) symbols"
