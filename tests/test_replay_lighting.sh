#!/usr/bin/env bash
# test_replay_lighting.sh — `dynem replay` writes lighting.json whose last coefficients,
# built by incremental SH updates frame after frame, equal an independent full
# projection of the final EM file (`dynem sh em.exr`); engine-lighting.json's values equal
# this script's own evaluation of lighting.json's coefficients the way each engine consumes
# them (Unity ShadeSH9, ARCore hello_ar, three.js getIrradianceAt: the ambient = the
# coefficients without the removable part s of the main light, whose s this script checks
# is the largest with a non-negative ambient; main light, ARCore colour correction:
# dynem/engine.h, docs/ENGINES.md); timings.json is well formed; rejected frames keep the
# previous lighting.
set -euo pipefail
bin="${DYNEM_BIN:?}/dynem"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$bin" synth "$tmp/seq" --frames 10 --seed 5 >/dev/null
"$bin" replay "$tmp/seq" --out "$tmp/out" --bands 4 >"$tmp/log"
grep -q "SH coefficients" "$tmp/log" || { echo "no timing table"; cat "$tmp/log"; exit 1; }
# at the session's SH level (DYNEM_SH_LEVEL_DEFAULT, dynem/sh.h: exact): the same definition
"$bin" sh "$tmp/out/em.exr" --bands 4 --level 1 --json >"$tmp/full.json"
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
for (const k of ['unity_l2', 'unity_shader', 'main_light', 'arcore_colour_correction', 'arcore_sh', 'webxr_sh'])
  if (typeof E.layout[k] !== 'string') fail(`layout lacks ${k}`);
if (E.frames.length !== L.frames.length) fail('engine-lighting.json frame count');
/* The last accepted frame: its snapshot's correction is the one lighting.json records. */
const li = L.frames.map((f) => f.accepted).lastIndexOf(true);
const e = E.frames[li], lf = L.frames[li];
if (e.index !== lf.index) fail('frame index mismatch');
if (e.unity_l2.length !== 3 || e.unity_l2[0].length !== 9 || e.unity_shader.length !== 7) fail('unity shapes');
if (e.arcore_sh.length !== 27 || e.webxr_sh.length !== 27 || e.arcore_colour_correction.length !== 4) fail('27/4 shapes');
/* Our own evaluation. Basis (dynem/sh.h): polar axis +Y, azimuth atan2(x, z), no
 * Condon–Shortley phase, by the trigonometric formula; E/π = Σ (Â_l/π) c_lm Y_lm. */
const c = lf.coeffs.slice(0, 9);
/* Main light (dynem/engine.h): luminance-weighted band-1 direction d (towards the light),
 * C = (c1·d)/√(3/4π) per channel; colour s·C/π; Unity forward = −d with z negated. */
const lum = [0.2126, 0.7152, 0.0722];
const v = [1, 2, 3].map((i) => lum.reduce((s, w, ch) => s + w * c[i][ch], 0)), vn = Math.hypot(...v);
const d = v.map((x) => x / vn), m = e.main_light;
const near = (a, b, tol) => a.every((x, i) => Math.abs(x - b[i]) <= tol);
if (!m || !near(m.direction, d, 1e-5)) fail(`main light direction ${m && m.direction} vs ${d}`);
const C = [0, 1, 2].map((ch) => (c[1][ch] * d[0] + c[2][ch] * d[1] + c[3][ch] * d[2]) / Math.sqrt(3 / (4 * Math.PI)));
const big = [0, 1, 2].reduce((b, ch) => (Math.abs(C[ch]) > Math.abs(C[b]) ? ch : b), 0);
const sFrac = Math.PI * m.colour[big] / C[big];
if (!(sFrac >= 0 && sFrac <= 1 + 1e-6)) fail(`light fraction s = ${sFrac}`);
if (!near(m.colour, C.map((x) => sFrac * x / Math.PI), 1e-6 * Math.max(...C.map(Math.abs))))
  fail(`main light colour ${m.colour} is not s*C/pi, C = ${C}`);
if (!near(m.unity_forward, [-d[0], -d[1], d[2]], 1e-5)) fail(`unity forward ${m.unity_forward}`);
/* The synthetic room's brightest source is the ceiling light: it must point up. */
if (!(d[1] > 0.5)) fail(`main light should point up, got ${d}`);
const basis = ([x, y, z]) => {
  const ct = y, st = Math.sqrt(Math.max(0, 1 - y * y)), p = Math.atan2(x, z), PI = Math.PI;
  const k1 = Math.sqrt(3 / (4 * PI)), k2 = Math.sqrt(15 / (4 * PI)), k20 = Math.sqrt(5 / (16 * PI));
  return [0.5 / Math.sqrt(PI), k1 * st * Math.sin(p), k1 * ct, k1 * st * Math.cos(p),
          0.5 * k2 * st * st * Math.sin(2 * p), k2 * st * ct * Math.sin(p), k20 * (3 * ct * ct - 1),
          k2 * st * ct * Math.cos(p), 0.5 * k2 * st * st * Math.cos(2 * p)];
};
const lobe = [1, 2 / 3, 2 / 3, 2 / 3, 1 / 4, 1 / 4, 1 / 4, 1 / 4, 1 / 4]; /* Â_l / π */
const yd = basis(d);
const ambientOf = (s) => c.map((ci, i) => ci.map((x, ch) => x - s * C[ch] * yd[i])); /* c − s·C·Y(d) */
const amb = ambientOf(sFrac);
const eOf = (k, n, ch) => Math.PI * basis(n).reduce((s, y, i) => s + lobe[i] * k[i][ch] * y, 0);
const eOverPi = (n, ch) => eOf(amb, n, ch) / Math.PI;
/* Lowest E over the sphere and channels: 20000 Fibonacci points, then a compass search
 * (tangent steps, renormalised) from the 5 lowest down to 1e-9 rad. */
const sphereMin = (k) => {
  const f = (n) => Math.min(eOf(k, n, 0), eOf(k, n, 1), eOf(k, n, 2)), N = 20000, pts = [];
  for (let i = 0; i < N; ++i) {
    const y = 1 - 2 * (i + 0.5) / N, r = Math.sqrt(1 - y * y), p = i * Math.PI * (3 - Math.sqrt(5));
    const n = [r * Math.cos(p), y, r * Math.sin(p)];
    pts.push([f(n), n]);
  }
  pts.sort((a, b) => a[0] - b[0]);
  let best = Infinity;
  for (let [val, n] of pts.slice(0, 5)) {
    for (let h = 0.02, steps = 0; h > 1e-9 && steps < 4000; ++steps) {
      const a = Math.abs(n[0]) < 0.9 ? [1, 0, 0] : [0, 1, 0];
      const u0 = [n[1] * a[2] - n[2] * a[1], n[2] * a[0] - n[0] * a[2], n[0] * a[1] - n[1] * a[0]], un = Math.hypot(...u0);
      const u = u0.map((x) => x / un), w = [n[1] * u[2] - n[2] * u[1], n[2] * u[0] - n[0] * u[2], n[0] * u[1] - n[1] * u[0]];
      let moved = false;
      for (const [p, q] of [[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [1, -1], [-1, 1], [-1, -1]]) {
        const t = n.map((x, k2) => x + h * (p * u[k2] + q * w[k2])), tn = Math.hypot(...t), cand = t.map((x) => x / tn);
        const v2 = f(cand);
        if (v2 < val - 1e-15 * (1 + Math.abs(val))) { val = v2; n = cand; moved = true; break; } /* not ulp noise */
      }
      if (!moved) h /= 2;
    }
    best = Math.min(best, val);
  }
  return best;
};
/* s is the largest fraction whose ambient stays ≥ min(0, the coefficients' own minimum) in
 * every channel, within 1e-6 of B = max_ch Σ_l Â_l √((2l+1)/4π) ‖c_l‖ (dynem/engine.h). */
const B = Math.max(...[0, 1, 2].map((ch) => [[0, 1], [1, 4], [4, 9]].reduce((s, [a0, a1], l) =>
  s + [Math.PI, 2 * Math.PI / 3, Math.PI / 4][l] * Math.sqrt((2 * l + 1) / (4 * Math.PI)) *
      Math.hypot(...c.slice(a0, a1).map((ci) => ci[ch])), 0)));
const own = sphereMin(c), lowest = Math.min(0, own), after = sphereMin(amb);
const more = sFrac < 1 - 1e-6 ? sphereMin(ambientOf(sFrac + 1e-3)) : NaN;
console.log(`main light fraction s = ${sFrac.toFixed(6)}: min E of the coefficients ${(own / B).toExponential(2)}, ` +
            `of the ambient ${(after / B).toExponential(2)}, with s + 1e-3 ${(more / B).toExponential(2)} (of B = ${B.toFixed(3)})`);
if (!(after >= lowest - 1e-6 * B)) fail('the ambient goes below the allowed minimum');
if (sFrac < 1 - 1e-6 && !(more < lowest)) fail('s is not the largest admissible fraction');
const shadeSH9 = (S, n, ch) => {
  const [x, y, z] = n, A = S[ch], B = S[3 + ch];
  return A[0] * x + A[1] * y + A[2] * z + A[3] + B[0] * x * y + B[1] * y * z + B[2] * z * z + B[3] * z * x +
         S[6][ch] * (x * x - y * y);
};
const arF = [0.282095, -0.325735, 0.325735, -0.325735, 0.273137, -0.273137, 0.078848, -0.273137, 0.136569];
const arcore = (a, [x, y, z], ch) => [1, y, z, x, y * x, y * z, 3 * z * z - 1, z * x, x * x - y * y]
  .reduce((s, P, i) => s + a[3 * i + ch] * arF[i] * P, 0);
const three = (w, [x, y, z], ch) => {
  const C = (i) => w[3 * i + ch];
  return C(0) * 0.886227 + C(1) * 2 * 0.511664 * y + C(2) * 2 * 0.511664 * z + C(3) * 2 * 0.511664 * x +
         C(4) * 2 * 0.429043 * x * y + C(5) * 2 * 0.429043 * y * z + C(6) * (0.743125 * z * z - 0.247708) +
         C(7) * 2 * 0.429043 * x * z + C(8) * 0.429043 * (x * x - y * y);
};
let peak = 0, errU = 0, errA = 0, errT = 0, errP = 0;
for (let i = 0; i < 300; ++i) {
  const y = 1 - 2 * (i + 0.5) / 300, r = Math.sqrt(1 - y * y), p = i * Math.PI * (3 - Math.sqrt(5));
  const n = [r * Math.cos(p), y, r * Math.sin(p)];
  for (let ch = 0; ch < 3; ++ch) {
    const ref = eOverPi(n, ch); /* the ambient's; relative to the whole environment's peak */
    peak = Math.max(peak, Math.abs(eOf(c, n, ch) / Math.PI));
    errU = Math.max(errU, Math.abs(shadeSH9(e.unity_shader, [n[0], n[1], -n[2]], ch) - ref));
    errA = Math.max(errA, Math.abs(arcore(e.arcore_sh, n, ch) - ref));
    errT = Math.max(errT, Math.abs(three(e.webxr_sh, n, ch) / Math.PI - ref));
  }
}
for (let ch = 0; ch < 3; ++ch) { /* unity_shader is unity_l2 packed as Unity packs it */
  const s = e.unity_l2[ch];
  const want = [[s[3], s[1], s[2], s[0] - s[6]], [s[4], s[5], 3 * s[6], s[7]]];
  for (let j = 0; j < 4; ++j)
    errP = Math.max(errP, Math.abs(e.unity_shader[ch][j] - want[0][j]), Math.abs(e.unity_shader[3 + ch][j] - want[1][j]));
  errP = Math.max(errP, Math.abs(e.unity_shader[6][ch] - s[8]));
}
console.log(`engine ambient SH vs own evaluation of c - s*C*Y(d) (relative): Unity ${(errU / peak).toExponential(2)}, ARCore ` +
            `${(errA / peak).toExponential(2)}, three.js ${(errT / peak).toExponential(2)}`);
if (!(peak > 0.05) || errU / peak > 1e-5 || errA / peak > 1e-5 || errT / peak > 1e-5 || errP > 1e-5 * peak)
  fail('engine SH outputs differ from the coefficients\' irradiance');
/* ARCore colour correction: mean radiance (band 0) as the camera sees it (the recorded
 * correction c_ref = M c_cur + b inverted), G-normalised, gamma-space scales (^(1/2.2)),
 * sRGB-encoded Rec. 709 luminance. */
const A = lf.correction, mean = [0, 1, 2].map((ch) => c[0][ch] * 0.5 / Math.sqrt(Math.PI));
const ident = A.every((x) => x === 0);
const M = ident ? [[1, 0, 0], [0, 1, 0], [0, 0, 1]] : [0, 1, 2].map((r) => [A[r], A[4 + r], A[8 + r]]);
const b = ident ? [0, 0, 0] : [A[12], A[13], A[14]], rhs = mean.map((x, r) => x - b[r]);
const det3 = (m) => m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                    m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
const seen = [0, 1, 2].map((col) => det3(M.map((row, r) => row.map((x, k) => (k === col ? rhs[r] : x)))) / det3(M));
const srgb = (x) => (x <= 0.0031308 ? 12.92 * x : 1.055 * Math.pow(x, 1 / 2.4) - 0.055);
const L709 = seen[0] * 0.2126 + seen[1] * 0.7152 + seen[2] * 0.0722;
const cc = [Math.pow(seen[0] / seen[1], 1 / 2.2), 1, Math.pow(seen[2] / seen[1], 1 / 2.2), Math.min(1, srgb(L709))];
console.log(`ARCore colour correction ${e.arcore_colour_correction.map((x) => x.toFixed(4))} vs own ${cc.map((x) => x.toFixed(4))}`);
if (!(seen[1] > 0) || !near(e.arcore_colour_correction, cc, 1e-5)) fail('ARCore colour correction differs');
const T = JSON.parse(fs.readFileSync(dir + '/timings.json'));
for (const s of T.stages) /* p99 beside the median, the percentile of the same samples */
  if (s.n > 0 && !(Number.isFinite(s.median_ms) && Number.isFinite(s.p99_ms) && s.p99_ms >= s.median_ms))
    fail(`timings.json stage ${s.stage}: median ${s.median_ms} p99 ${s.p99_ms}`);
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
