#!/usr/bin/env bash
# `dynem sh`: JSON format exactly as specified, values on a constant PFM (closed form),
# --tolerance/--window on a real probe, and usage/file errors with their exit codes.
set -euo pipefail
dynem="$DYNEM_BIN/dynem"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
command -v python3 >/dev/null || { echo "skipped: python3 not found"; exit 77; }

# 16x8 PFM of constant radiance 1: c00 = 2*sqrt(pi), band 1 exactly 0 by symmetry
python3 - "$tmp/one.pfm" <<'PY'
import struct, sys
w, h = 16, 8
with open(sys.argv[1], "wb") as f:
    f.write(b"PF\n%d %d\n-1.0\n" % (w, h))
    f.write(struct.pack("<%df" % (w * h * 3), *([1.0] * (w * h * 3))))
PY
out=$("$dynem" sh "$tmp/one.pfm" --bands 3 --json)
echo "$out"
python3 - "$out" <<'PY'
import json, math, re, sys
text = sys.argv[1]
assert re.fullmatch(r'\{"bands": 3, "window": "none", "coeffs": \[(\[[^\]]+\](, )?){9}\]\}', text), text
j = json.loads(text)
assert list(j.keys()) == ["bands", "window", "coeffs"]
assert len(j["coeffs"]) == 9 and all(len(c) == 3 for c in j["coeffs"])
assert abs(j["coeffs"][0][0] - 2 * math.sqrt(math.pi)) < 1e-6, j["coeffs"][0]
assert all(abs(v) < 1e-6 for c in j["coeffs"][1:4] for v in c)
PY

probe="$DYNEM_DATA_DIR/probes/pisa.hdr"
if [ -f "$probe" ]; then
  out=$("$dynem" sh "$probe" --tolerance 0.01 --window auto --json)
  python3 - "$out" <<'PY'
import json, sys
j = json.loads(sys.argv[1])
assert j["window"] == "auto" and 1 <= j["bands"] <= 16 and len(j["coeffs"]) == j["bands"] ** 2, j
PY
  "$dynem" sh "$probe" --bands 5 --window hann | grep -q "^ 4   4"
  "$dynem" sh "$probe" >/dev/null
else
  probe_absent=1 # the other checks still run; the test then reports itself skipped
fi

expect() { # expect CODE CMD...
  local want=$1; shift
  set +e; "$@" >/dev/null 2>"$tmp/err"; local got=$?; set -e
  [ "$got" = "$want" ] || { echo "expected exit $want, got $got: $*"; cat "$tmp/err"; exit 1; }
  [ "$want" = 0 ] || [ -s "$tmp/err" ] || { echo "no message: $*"; exit 1; }
}
: >"$tmp/empty.hdr"
printf '#?RADIANCE\n\n-Y 4 +X 8\n' >"$tmp/trunc.hdr"
expect 1 "$dynem" sh "$tmp/missing.hdr"
expect 1 "$dynem" sh "$tmp/empty.hdr"
expect 1 "$dynem" sh "$tmp/trunc.hdr"
expect 2 "$dynem" sh
expect 2 "$dynem" sh "$tmp/one.pfm" --bands 0
expect 2 "$dynem" sh "$tmp/one.pfm" --bands 17
expect 2 "$dynem" sh "$tmp/one.pfm" --bands 3 --tolerance 0.1
expect 2 "$dynem" sh "$tmp/one.pfm" --window box
expect 2 "$dynem" sh "$tmp/one.pfm" --tolerance -1
expect 2 "$dynem" sh "$tmp/one.pfm" --frobnicate

# Not a regular file: a FIFO (no writer: a blocking open would wait forever), a device
# that never ends (/dev/zero: reading it whole would take all memory) and a directory
# fail at once. timeout turns a hang into a failure; ulimit -v bounds the memory
# (not under ASan, which reserves terabytes of address space).
mkfifo "$tmp/pipe.hdr"
limit=""; [ "${DYNEM_SANITIZE:-0}" = 1 ] || limit="ulimit -v 1000000;"
for f in "$tmp/pipe.hdr" /dev/zero "$tmp"; do
  set +e; timeout 20 bash -c "$limit exec \"\$0\" sh \"\$1\"" "$dynem" "$f" >/dev/null 2>"$tmp/err"; got=$?; set -e
  [ "$got" = 1 ] || { echo "dynem sh $f: exit $got (124 = hung): $(cat "$tmp/err")"; exit 1; }
  grep -q "not a regular file" "$tmp/err" || { echo "dynem sh $f: $(cat "$tmp/err")"; exit 1; }
done

# EXPOSURE lines whose product underflows (Inf pixels) or overflows (a zero image)
for e in 1e-200 1e200; do
  printf '#?RADIANCE\nEXPOSURE=%s\nEXPOSURE=%s\n\n-Y 1 +X 1\n\x80\x80\x80\x80' $e $e >"$tmp/exp.hdr"
  expect 1 "$dynem" sh "$tmp/exp.hdr"
  grep -q "product of the EXPOSURE lines" "$tmp/err" || { echo "EXPOSURE $e: $(cat "$tmp/err")"; exit 1; }
done

# radiance 3e38 everywhere: the coefficients overflow float; an error, never "inf"
python3 - "$tmp/huge.pfm" <<'PY'
import struct, sys
w, h = 16, 8
with open(sys.argv[1], "wb") as f:
    f.write(b"PF\n%d %d\n-1.0\n" % (w, h))
    f.write(struct.pack("<%df" % (w * h * 3), *([3e38] * (w * h * 3))))
PY
set +e; out=$("$dynem" sh "$tmp/huge.pfm" 2>"$tmp/err"); got=$?; set -e
[ "$got" = 1 ] || { echo "huge radiance: exit $got, output: $out"; exit 1; }
grep -q "too large for float coefficients" "$tmp/err" || { echo "huge radiance: $(cat "$tmp/err")"; exit 1; }
if [ -n "${probe_absent:-}" ]; then
  echo "SKIPPED: the probe checks need $probe (../shared/data; set DYNEM_DATA_DIR), absent; the other checks passed"
  exit 77
fi
echo "dynem sh ok"
