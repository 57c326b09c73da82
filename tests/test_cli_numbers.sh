#!/usr/bin/env bash
# Number options whose value has a range say that range when it is missed (a value cast to
# float must be checked before the cast: 1e300 used to reach the library as Inf).
set -uo pipefail
bin="$DYNEM_BIN/dynem"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
"$bin" help | grep -q "^  bake " || { echo "SKIP: this build has no 'dynem bake'"; exit 77; }

for tol in 1e300 0 -0.1 nan inf 2 1e-7 0.01x ""; do
  "$bin" bake "$tmp/none.glb" -o "$tmp/out.glb" --adaptive "$tol" >/dev/null 2>"$tmp/err"
  got=$?
  [ "$got" = 2 ] || fail "--adaptive '$tol': exit $got: $(cat "$tmp/err")"
  grep -qF -- "--adaptive expects a number in [1e-06, 1], got '$tol'" "$tmp/err" \
    || fail "--adaptive '$tol' message: $(cat "$tmp/err")"
done
# inside the range the option parses (the missing asset is what fails then)
"$bin" bake "$tmp/none.glb" -o "$tmp/out.glb" --adaptive 0.005 >/dev/null 2>"$tmp/err" && fail "missing asset accepted"
grep -q -- "--adaptive" "$tmp/err" && fail "0.005 refused: $(cat "$tmp/err")"
echo "cli numbers ok"
