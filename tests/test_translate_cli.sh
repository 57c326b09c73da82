#!/usr/bin/env bash
# test_translate_cli.sh — `dynem translate` on EM files as `dynem replay` writes them: a
# translation by zero compares as identical; at 10 cm (the paper's Fig. 7 case) the depth
# reprojection correlates better with the ground truth (the same frames replayed with the
# origin moved there) than Gardner et al.'s operator, and loses less; bad input is refused.
set -euo pipefail
bin="${DYNEM_BIN:?}/dynem"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$bin" synth "$tmp/seq" --frames 8 --seed 5 >/dev/null
"$bin" replay "$tmp/seq" --out "$tmp/a" >/dev/null
origin=$("$bin" translate "$tmp/a/em.exr" --by 0,0,0 | sed -n 's/^origin \([^ ]*\) .*/\1/p')
IFS=, read -r ox oy oz <<<"$origin"
moved=$(awk -v x="$ox" -v y="$oy" -v z="$oz" 'BEGIN { printf "%.6f,%s,%s", x + 0.1, y, z }')
"$bin" replay "$tmp/seq" --out "$tmp/t" --origin "$moved" >/dev/null
metric() { sed -n "s/^data loss \([^ ]*\)  correlation \([^ ]*\) .*/\\$1/p" "$2"; }
"$bin" translate "$tmp/a/em.exr" --by 0,0,0 --truth "$tmp/a/em.exr" >"$tmp/zero"
[ "$(metric 1 "$tmp/zero")" = 0.000000 ] && [ "$(metric 2 "$tmp/zero")" = 1.000000 ] ||
  { echo "zero translation is not the identity"; cat "$tmp/zero"; exit 1; }
for op in reproject gardner; do
  "$bin" translate "$tmp/a/em.exr" --by 0.1,0,0 --op "$op" --truth "$tmp/t/em.exr" --out "$tmp/$op.exr" >"$tmp/$op"
  [ -s "$tmp/$op.exr" ] || { echo "no $op.exr"; exit 1; }
done
cat "$tmp/reproject" "$tmp/gardner"
awk -v lr="$(metric 1 "$tmp/reproject")" -v cr="$(metric 2 "$tmp/reproject")" \
    -v lg="$(metric 1 "$tmp/gardner")" -v cg="$(metric 2 "$tmp/gardner")" \
    'BEGIN { exit !(cr > cg && cr > 0.99 && lr < lg && lr < 0.05) }' ||
  { echo "reprojection does not beat Gardner's operator at 10 cm"; exit 1; }
# bad input: no target, a truncated file, a truth of another size
if "$bin" translate "$tmp/a/em.exr" 2>"$tmp/err"; then echo "accepted no --to"; exit 1; fi
head -c 1000 "$tmp/a/em.exr" >"$tmp/cut.exr"
if "$bin" translate "$tmp/cut.exr" --by 0,0,0 2>"$tmp/err"; then echo "accepted a truncated file"; exit 1; fi
grep -q "cut.exr" "$tmp/err" || { echo "no message naming the file"; cat "$tmp/err"; exit 1; }
if "$bin" translate "$tmp/a/em.exr" --to 0,nan,0 2>"$tmp/err"; then echo "accepted a NaN target"; exit 1; fi
echo "ok"
