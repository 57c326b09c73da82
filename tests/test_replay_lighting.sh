#!/usr/bin/env bash
# test_replay_lighting.sh — `dynem replay` writes lighting.json whose last coefficients,
# built by incremental SH updates frame after frame, equal an independent full
# projection of the final EM file (`dynem sh em.exr`); engine-lighting.json and
# timings.json are well formed; rejected frames keep the previous lighting.
set -euo pipefail
bin="${DYNEM_BIN:?}/dynem"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$bin" synth "$tmp/seq" --frames 10 --seed 5 >/dev/null
"$bin" replay "$tmp/seq" --out "$tmp/out" --bands 4 >"$tmp/log"
grep -q "SH coefficients" "$tmp/log" || { echo "no timing table"; cat "$tmp/log"; exit 1; }
"$bin" sh "$tmp/out/em.exr" --bands 4 --json >"$tmp/full.json"
node - "$tmp/out" "$tmp/full.json" <<'JS'
const fs = require('fs');
const [dir, fullPath] = process.argv.slice(2);
const L = JSON.parse(fs.readFileSync(dir + '/lighting.json'));
const full = JSON.parse(fs.readFileSync(fullPath));
const fail = (m) => { console.error(m); process.exit(1); };
if (L.bands !== 4 || L.frames.length !== 10) fail(`bands ${L.bands}, frames ${L.frames.length}`);
for (const f of L.frames) {
  if (f.coeffs.length !== 16 || f.correction.length !== 16) fail('bad frame shape');
  if (f.coeffs.flat().some((v) => !Number.isFinite(v))) fail('non-finite coefficient');
}
const last = L.frames[L.frames.length - 1].coeffs.flat(), ref = full.coeffs.flat();
const norm = Math.sqrt(ref.reduce((s, v) => s + v * v, 0));
const diff = Math.sqrt(last.reduce((s, v, i) => s + (v - ref[i]) ** 2, 0));
console.log(`incremental vs full projection of em.exr: relative ${(diff / norm).toExponential(2)}`);
if (!(norm > 0.1) || !(diff / norm < 1e-5)) fail('incremental lighting differs from the full projection');
const E = JSON.parse(fs.readFileSync(dir + '/engine-lighting.json'));
const e = E.frames[E.frames.length - 1];
if (e.unity_l2.length !== 3 || e.unity_l2[0].length !== 9) fail('unity_l2 shape');
const d = e.dominant_light.direction;
if (Math.abs(Math.hypot(...d) - 1) > 1e-4) fail('dominant light direction not unit');
/* The synthetic room's brightest source is the ceiling light: it must point up. */
if (!(d[1] > 0.5)) fail(`dominant light should point up, got ${d}`);
const T = JSON.parse(fs.readFileSync(dir + '/timings.json'));
if (!T.stages.some((s) => s.stage === 'sh' && s.n === L.frames.filter((f) => f.accepted).length))
  fail('SH timing rows do not match the accepted frames');
JS
# A gate far below the frames' MSE rejects the frames that have paired samples: their lighting must
# stay that of the last accepted frame.
# (40 frames of the sweep: consecutive views overlap, so frames have paired samples)
"$bin" synth "$tmp/seq40" --frames 40 --seed 5 >/dev/null
"$bin" replay "$tmp/seq40" --out "$tmp/gate" --bands 2 --mse-threshold 1e-7 >/dev/null
node - "$tmp/gate" <<'JS'
const L = JSON.parse(require('fs').readFileSync(process.argv[2] + '/lighting.json'));
const rejected = L.frames.filter((f) => !f.accepted).length;
if (rejected < 5) { console.error(`only ${rejected} frames rejected`); process.exit(1); }
for (let i = 1; i < L.frames.length; ++i)
  if (!L.frames[i].accepted && JSON.stringify(L.frames[i].coeffs) !== JSON.stringify(L.frames[i - 1].coeffs)) {
    console.error(`rejected frame ${i} changed the lighting`); process.exit(1);
  }
console.log(`${rejected} rejected frames kept the previous lighting`);
JS
if "$bin" replay "$tmp/seq" --out "$tmp/o2" --bands 0 2>/dev/null; then echo "--bands 0 accepted"; exit 1; fi
if "$bin" replay "$tmp/seq" --out "$tmp/o3" --band-tolerance 2 2>/dev/null; then echo "bad tolerance accepted"; exit 1; fi
if "$bin" replay "$tmp/seq" --out "$tmp/o4" --mesh "$tmp/missing.glb" 2>/dev/null; then echo "missing mesh accepted"; exit 1; fi
echo "replay lighting ok"
