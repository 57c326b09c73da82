#!/usr/bin/env bash
# test_replay_persist.sh — a sequence replayed in two parts, as an app that restarts
# (`dynem replay --save-em` after frames 0..5, `--first 6 --load-em` for 6..11), ends
# where one uninterrupted replay of 0..11 ends: the same em.exr and state file byte for
# byte, the same per-frame stats for 6..11, the same colour correction; the SH of the
# last frame equal to float rounding (the resumed run projects the loaded EM in full
# where the uninterrupted one updated incrementally: dynem/sh.h, "to float rounding").
# Bad uses of the options are refused with a message.
set -euo pipefail
bin="${DYNEM_BIN:?}/dynem"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$bin" synth "$tmp/seq" --frames 12 --seed 5 >/dev/null
"$bin" replay "$tmp/seq" --out "$tmp/full" --bands 4 --save-em "$tmp/full-state.exr" >"$tmp/log-full"
"$bin" replay "$tmp/seq" --out "$tmp/a" --bands 4 --frames 6 --save-em "$tmp/half.exr" >"$tmp/log-a"
[ -s "$tmp/half.exr" ] || { echo "--save-em wrote nothing"; exit 1; }
"$bin" replay "$tmp/seq" --out "$tmp/b" --bands 4 --first 6 --load-em "$tmp/half.exr" \
    --save-em "$tmp/resumed-state.exr" >"$tmp/log-b"
grep -q "loaded from $tmp/half.exr" "$tmp/log-b" || { echo "no load note"; cat "$tmp/log-b"; exit 1; }
# the two parts leave no temporary beside the files they saved
[ "$(ls -A "$tmp" | grep -c '^\.')" = 0 ] || { echo "temporary files left: $(ls -A "$tmp")"; exit 1; }
cmp "$tmp/full/em.exr" "$tmp/b/em.exr" || { echo "em.exr differs from the uninterrupted run"; exit 1; }
cmp "$tmp/full-state.exr" "$tmp/resumed-state.exr" || { echo "state files differ"; exit 1; }
if cmp -s "$tmp/full/em.exr" "$tmp/a/em.exr"; then echo "the half-way EM equals the final one: no test"; exit 1; fi
node - "$tmp/full" "$tmp/b" <<'JS'
const fs = require('fs');
const [full, resumed] = process.argv.slice(2);
const fail = (m) => { console.error(m); process.exit(1); };
const read = (d, f) => JSON.parse(fs.readFileSync(`${d}/${f}`));
const F = read(full, 'frames.json').frames, R = read(resumed, 'frames.json').frames;
if (F.length !== 12 || R.length !== 6) fail(`frames ${F.length} / ${R.length}`);
for (let i = 0; i < 6; ++i) {
  const a = F[6 + i], b = R[i];
  for (const k of Object.keys(a)) if (a[k] !== b[k]) fail(`frame ${a.index}: ${k} ${a[k]} vs ${b[k]}`);
}
if (!R.some((f) => f.accepted)) fail('no resumed frame was accepted: no test');
const LF = read(full, 'lighting.json').frames, LR = read(resumed, 'lighting.json').frames;
const lf = LF[LF.length - 1], lr = LR[LR.length - 1];
if (lf.index !== 11 || lr.index !== 11) fail(`last indices ${lf.index} / ${lr.index}`);
if (lf.correction.some((v, i) => v !== lr.correction[i])) fail('corrections differ');
const a = lf.coeffs.flat(), b = lr.coeffs.flat();
const norm = Math.sqrt(a.reduce((s, v) => s + v * v, 0));
const worst = Math.max(...a.map((v, i) => Math.abs(v - b[i])));
const same = a.every((v, i) => v === b[i]);
console.log(`last SH: ${same ? 'bit-identical' : `max |difference| ${worst.toExponential(2)}, relative ${(worst / norm).toExponential(2)}`}`);
if (!(norm > 0.1)) fail('no lighting: no test');
if (!(worst <= 1e-6 * norm)) fail('the resumed lighting differs beyond float rounding');
JS
# refused: a missing state file, a state file of another EM size (set by the sequence:
# an EM file without state stands in), --first past the end
if "$bin" replay "$tmp/seq" --out "$tmp/c" --load-em "$tmp/absent.exr" >/dev/null 2>"$tmp/err"; then
    echo "a missing --load-em file was accepted"; exit 1
fi
grep -q "absent.exr" "$tmp/err" || { echo "no message naming the file"; cat "$tmp/err"; exit 1; }
if "$bin" replay "$tmp/seq" --out "$tmp/c" --load-em "$tmp/full/em.exr" >/dev/null 2>"$tmp/err"; then
    echo "an EM file without state was accepted"; exit 1
fi
grep -q "dynemStateVersion" "$tmp/err" || { echo "no message naming the field"; cat "$tmp/err"; exit 1; }
set +e
"$bin" replay "$tmp/seq" --out "$tmp/c" --first 12 >/dev/null 2>"$tmp/err"
rc=$?
set -e
[ "$rc" = 2 ] && grep -q -- "--first 12" "$tmp/err" || { echo "--first 12 of 12: rc $rc"; cat "$tmp/err"; exit 1; }
if "$bin" replay "$tmp/seq" --out "$tmp/c" --save-em "$tmp/no-such-dir/s.exr" >/dev/null 2>"$tmp/err"; then
    echo "--save-em into a missing directory succeeded"; exit 1
fi
grep -q "no-such-dir" "$tmp/err" || { echo "no message naming the file"; cat "$tmp/err"; exit 1; }
echo "replay in two parts = one uninterrupted replay"
