#!/usr/bin/env bash
# One error line per failure: typical failures of every command (missing file, bad option
# value, unknown option, corrupt input, missing arguments) exit non-zero and print exactly
# one line on stderr, "dynem CMD: ..." (or "usage: dynem ..."). A library error used to
# print twice (the render context's log callback, then the command), and a bad --size once
# per parse step.
set -uo pipefail
bin="$DYNEM_BIN/dynem"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
failed=0
checked=0

# expect_one_line WANT_STATUS CMD ARGS...: exit status WANT_STATUS, one stderr line
expect_one_line() {
  local want=$1; shift
  (cd "$tmp" && timeout 60 "$bin" "$@") >/dev/null 2>"$tmp/err"; local rc=$?
  checked=$((checked + 1))
  if [ "$rc" != "$want" ]; then
    echo "FAIL: dynem $*: exit $rc, expected $want: $(cat "$tmp/err")"; failed=1
  elif [ "$(wc -l <"$tmp/err")" != 1 ] || ! grep -Eq '^(usage: )?dynem' "$tmp/err"; then
    echo "FAIL: dynem $*: expected one 'dynem ...' (or 'usage: dynem ...') line on stderr, got:"; cat "$tmp/err"; failed=1
  fi
}

echo "not an image" >"$tmp/garbage.hdr"
echo "not JSON" >"$tmp/garbage.json"
echo "not glTF" >"$tmp/garbage.glb"
echo "not EXR" >"$tmp/garbage.exr"
echo "not PNG" >"$tmp/garbage.png"
mkdir -p "$tmp/badseq"; echo "{" >"$tmp/badseq/sequence.json"
printf '{"bands": 1, "window": "none", "coeffs": [[1, 1, 1]]}\n' >"$tmp/ok.json"

# missing file
expect_one_line 1 sh "$tmp/absent.hdr"
expect_one_line 1 bake "$tmp/absent.glb" -o "$tmp/out.glb"
expect_one_line 1 translate "$tmp/absent.exr" --to 0,0,0
expect_one_line 1 compare "$tmp/absent.png" --not-blank
expect_one_line 1 replay "$tmp/absent" --out "$tmp/r"
expect_one_line 1 render --procedural sphere --sh "$tmp/absent.json" -o "$tmp/o.png"
expect_one_line 1 render --procedural sphere --sh "$tmp/absent.hdr" -o "$tmp/o.png"
expect_one_line 1 render "$tmp/absent.glb" --sh "$tmp/ok.json" -o "$tmp/o.png"

# bad option value
expect_one_line 2 synth "$tmp/s" --frames x
expect_one_line 2 replay "$tmp/badseq" --out "$tmp/r" --bands 99
expect_one_line 2 sh "$tmp/garbage.hdr" --window foo
expect_one_line 2 bake "$tmp/garbage.glb" -o "$tmp/out.glb" --rays 0
expect_one_line 2 render --procedural sphere -o "$tmp/o.png" --size 0,0
expect_one_line 2 render --procedural sphere -o "$tmp/o.png" --size 1
expect_one_line 2 render --procedural sphere -o "$tmp/o.png" --eye 1,2
expect_one_line 2 translate "$tmp/garbage.exr" --to 1,2
expect_one_line 2 compare "$tmp/garbage.png" --max-diff 300
expect_one_line 2 mesh sphere -o "$tmp/m.glb" --detail -1

# unknown option
for cmd in synth replay translate sh bake render mesh compare bench; do
  expect_one_line 2 "$cmd" --no-such-option
done
expect_one_line 2 no-such-command

# missing arguments: the usage line
for cmd in synth replay translate sh bake mesh compare; do
  expect_one_line 2 "$cmd"
done

# corrupt input
expect_one_line 1 sh "$tmp/garbage.hdr"
expect_one_line 1 bake "$tmp/garbage.glb" -o "$tmp/out.glb"
expect_one_line 1 translate "$tmp/garbage.exr" --to 0,0,0
expect_one_line 1 compare "$tmp/garbage.png" --not-blank
expect_one_line 1 replay "$tmp/badseq" --out "$tmp/r"
expect_one_line 1 render --procedural sphere --sh "$tmp/garbage.json" -o "$tmp/o.png"
expect_one_line 1 render --procedural sphere --sh "$tmp/garbage.hdr" -o "$tmp/o.png"
# the library's own refusal of a corrupt asset (needs a GL context; without one the
# context's failure is the one line)
expect_one_line 1 render "$tmp/garbage.glb" --sh "$tmp/ok.json" -o "$tmp/o.png"

# a replay that starts and then meets a corrupt asset or state file
"$bin" synth "$tmp/seq" --frames 2 >/dev/null || { echo "FAIL: dynem synth"; exit 1; }
expect_one_line 1 replay "$tmp/seq" --out "$tmp/r" --mesh "$tmp/garbage.glb"
expect_one_line 1 replay "$tmp/seq" --out "$tmp/r" --load-em "$tmp/garbage.exr"

[ $failed = 0 ] && echo "ok: $checked failures, one line each"
exit $failed
