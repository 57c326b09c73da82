#!/usr/bin/env bash
# test_up_cli.sh — `dynem replay --up X,Y,Z|auto` and `dynem synth --world-rotation`:
#  - the synthetic room turned by a world rotation Q (synth --world-rotation), replayed with
#    --up Q·(0,1,0) and with --up auto, gives the lighting of the unturned replay: band
#    energies Σ_m c_lm² (rotation-invariant) within the bound test_up_axis.c measures for
#    this comparison, lighting.json's "up" and "world_to_lighting" (R·up = +Y); the
#    auto estimate is within 1.5° of Q·(0,1,0) (docs/SCENE.md);
#  - the real 7-Scenes frames (world +Y roughly down) and a TUM-layout copy made here
#    (rgb.txt, depth.txt, groundtruth.txt with the poses turned to a Z-up world: (x, y, z)
#    → (x, z, −y)): the default for real layouts (auto) prints an estimate within 2.5° of
#    the floor's normal (tests/test_up_axis.c fits it over all 50 frames), and the TUM
#    copy's estimate is that normal turned;
#  - bad --up values are refused (exit 2, one line).
# The 7-Scenes part is skipped, with a message, without ../shared/data.
set -euo pipefail
bin="${DYNEM_BIN:?}/dynem"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

for bad in "1,2" "nan,1,0" "0,0,0" "1e-40,0,0" "up"; do
  rc=0
  "$bin" replay "$tmp/none" --out "$tmp/o" --up "$bad" 2>"$tmp/err" || rc=$?
  [ "$rc" = 2 ] || fail "--up $bad: exit $rc"
  [ "$(wc -l <"$tmp/err")" = 1 ] && grep -q -- "--up" "$tmp/err" || { cat "$tmp/err"; fail "--up $bad: message"; }
done
rc=0
"$bin" synth "$tmp/x" --frames 2 --world-rotation 0,0,0,30 2>"$tmp/err" >/dev/null || rc=$?
[ "$rc" = 2 ] || fail "--world-rotation with a zero axis: exit $rc"

# ---- synthetic, turned ----------------------------------------------------------------
axis="0.3,-0.5,0.8"; deg=130
"$bin" synth "$tmp/plain" --frames 12 --seed 4 >/dev/null
"$bin" synth "$tmp/turned" --frames 12 --seed 4 --world-rotation "$axis,$deg" >/dev/null
grep -q '"world_rotation"' "$tmp/turned/sequence.json" || fail "sequence.json lacks world_rotation"
up=$(awk -v a="$axis" -v deg="$deg" 'BEGIN { split(a, v, ","); l = sqrt(v[1]^2 + v[2]^2 + v[3]^2);
  x = v[1] / l; y = v[2] / l; z = v[3] / l; t = deg * atan2(0, -1) / 180; c = cos(t); s = sin(t);
  # Q·(0,1,0): the second column of the axis-angle rotation
  printf "%.7f,%.7f,%.7f", x * y * (1 - c) - z * s, c + y * y * (1 - c), z * y * (1 - c) + x * s }')
"$bin" replay "$tmp/plain" --out "$tmp/o-plain" --bands 4 >/dev/null
"$bin" replay "$tmp/turned" --out "$tmp/o-given" --bands 4 --up "$up" >/dev/null
"$bin" replay "$tmp/turned" --out "$tmp/o-auto" --bands 4 --up auto >"$tmp/auto.log"
grep -q "estimated from 10 frames by combined" "$tmp/auto.log" || { cat "$tmp/auto.log"; fail "no estimate printed"; }
node - "$tmp" "$up" <<'JS'
const fs = require('fs');
const [dir, upText] = process.argv.slice(2);
const fail = (m) => { console.error('FAIL: ' + m); process.exit(1); };
const read = (n) => JSON.parse(fs.readFileSync(`${dir}/${n}/lighting.json`));
const energies = (L) => {
  const c = L.frames[L.frames.length - 1].coeffs, e = [];
  for (let l = 0; l < L.bands; ++l)
    for (let ch = 0; ch < 3; ++ch) {
      let s = 0;
      for (let m = -l; m <= l; ++m) s += c[l * l + l + m][ch] ** 2;
      e.push(s);
    }
  return e;
};
const truth = upText.split(',').map(Number);
const angle = (a, b) => {
  const d = a.reduce((s, v, i) => s + v * b[i], 0) / Math.hypot(...a) / Math.hypot(...b);
  return Math.acos(Math.min(1, Math.max(-1, d))) * 180 / Math.PI;
};
const plain = read('o-plain'), ep = energies(plain);
if (plain.up.join() !== '0,1,0' || plain.world_to_lighting.join() !== '1,0,0,0,1,0,0,0,1') fail('plain run not +Y');
for (const n of ['o-given', 'o-auto']) {
  const L = read(n), e = energies(L), R = L.world_to_lighting;
  const ru = [0, 1, 2].map((i) => R[3 * i] * L.up[0] + R[3 * i + 1] * L.up[1] + R[3 * i + 2] * L.up[2]);
  if (angle(ru, [0, 1, 0]) > 1e-3) fail(`${n}: world_to_lighting does not take up to +Y`);
  const worst = Math.max(...e.map((v, i) => Math.abs(v - ep[i]) / ep[i]));
  const upErr = angle(L.up, truth);
  console.log(`${n}: up ${upErr.toFixed(3)} deg from Q*(0,1,0), band energies within ${worst.toExponential(2)} of the unturned run`);
  if (n === 'o-given' && upErr > 1e-4) fail('--up not recorded');
  if (n === 'o-auto' && upErr > 1.5) fail('auto estimate beyond 1.5 deg');
  if (!(worst <= 0.15)) fail(`${n}: band energies differ by ${worst}`);
}
JS

# ---- 7-Scenes and its TUM layout --------------------------------------------------------
scenes="${DYNEM_DATA_DIR:-}/rgbd/7scenes"
if [ ! -f "$scenes/frame-000150.pose.txt" ]; then
  echo "skipped: the 7-Scenes frames are absent ($scenes; set DYNEM_DATA_DIR)"
  exit 0
fi
ref="0.0160,-0.8836,-0.4680"     # test_up_axis.c: the floor's normal over the 50 frames
tum_ref="0.0160,-0.4680,0.8836"  # the same, (x, y, z) → (x, z, −y)
mkdir "$tmp/tum"
cp "$scenes/camera-intrinsics.txt" "$tmp/tum/"
: >"$tmp/tum/rgb.txt"; : >"$tmp/tum/depth.txt"; : >"$tmp/tum/groundtruth.txt"
for id in $(seq 150 159); do
  n=$(printf "%06d" "$id"); t=$(awk -v i="$id" 'BEGIN { printf "%.6f", i / 30 }')
  ln -s "$scenes/frame-$n.color.png" "$tmp/tum/rgb-$n.png"
  ln -s "$scenes/frame-$n.depth.png" "$tmp/tum/depth-$n.png"
  echo "$t rgb-$n.png" >>"$tmp/tum/rgb.txt"
  echo "$t depth-$n.png" >>"$tmp/tum/depth.txt"
  # pose rows r1..r3 (camera → world); the TUM world is T·world with T = (x, z, −y)
  awk -v t="$t" 'NR <= 3 { for (j = 1; j <= 4; ++j) m[NR, j] = $j }
    END {
      for (j = 1; j <= 4; ++j) { r[1, j] = m[1, j]; r[2, j] = m[3, j]; r[3, j] = -m[2, j] }
      tr = r[1, 1] + r[2, 2] + r[3, 3]
      if (tr > 0) { s = sqrt(tr + 1) * 2; w = s / 4; x = (r[3, 2] - r[2, 3]) / s; y = (r[1, 3] - r[3, 1]) / s; z = (r[2, 1] - r[1, 2]) / s }
      else if (r[1, 1] > r[2, 2] && r[1, 1] > r[3, 3]) { s = sqrt(1 + r[1, 1] - r[2, 2] - r[3, 3]) * 2; w = (r[3, 2] - r[2, 3]) / s; x = s / 4; y = (r[1, 2] + r[2, 1]) / s; z = (r[1, 3] + r[3, 1]) / s }
      else if (r[2, 2] > r[3, 3]) { s = sqrt(1 + r[2, 2] - r[1, 1] - r[3, 3]) * 2; w = (r[1, 3] - r[3, 1]) / s; x = (r[1, 2] + r[2, 1]) / s; y = s / 4; z = (r[2, 3] + r[3, 2]) / s }
      else { s = sqrt(1 + r[3, 3] - r[1, 1] - r[2, 2]) * 2; w = (r[2, 1] - r[1, 2]) / s; x = (r[1, 3] + r[3, 1]) / s; y = (r[2, 3] + r[3, 2]) / s; z = s / 4 }
      printf "%s %.7f %.7f %.7f %.9f %.9f %.9f %.9f\n", t, r[1, 4], r[2, 4], r[3, 4], x, y, z, w
    }' "$scenes/frame-$n.pose.txt" >>"$tmp/tum/groundtruth.txt"
done
check_up() { # log, reference, what
  local got
  got=$(sed -n 's/^dynem replay: up (\(.*\)) estimated from.*/\1/p' "$1" | tr -d ' ')
  [ -n "$got" ] || { cat "$1"; fail "$3: no estimate printed"; }
  awk -v a="$got" -v b="$2" -v what="$3" 'BEGIN { split(a, u, ","); split(b, v, ",");
    d = (u[1] * v[1] + u[2] * v[2] + u[3] * v[3]) / sqrt(u[1]^2 + u[2]^2 + u[3]^2) / sqrt(v[1]^2 + v[2]^2 + v[3]^2);
    if (d > 1) d = 1; e = atan2(sqrt(1 - d * d), d) * 180 / atan2(0, -1);
    printf "%s: up (%s), %.2f deg from the reference\n", what, a, e; exit !(e <= 2.5) }' ||
    fail "$3: estimate beyond 2.5 deg"
}
"$bin" replay "$scenes" --out "$tmp/o-7s" --frames 3 --bands 3 >"$tmp/7s.log"
check_up "$tmp/7s.log" "$ref" "7-Scenes (default: auto)"
"$bin" replay "$tmp/tum" --out "$tmp/o-tum" --frames 3 --bands 3 --depth-scale 1000 >"$tmp/tum.log"
check_up "$tmp/tum.log" "$tum_ref" "7-Scenes, TUM layout (default: auto)"
"$bin" replay "$scenes" --out "$tmp/o-7s-y" --frames 1 --bands 3 --up 0,1,0 >"$tmp/7s-y.log"
! grep -q "estimated" "$tmp/7s-y.log" || fail "--up 0,1,0 still estimated"

# ---- 7-Scenes in two parts with the default (auto) up ----------------------------------
# --load-em takes the up the state file records (its EM is in that up's aligned frame), not
# an estimate from the frames after --first: the two parts end where one run ends, byte for
# byte. Both the full run and the first part estimate from frames 0..9.
"$bin" replay "$scenes" --out "$tmp/p-full" --frames 14 --bands 3 --save-em "$tmp/p-full.exr" >"$tmp/p-full.log"
"$bin" replay "$scenes" --out "$tmp/p-a" --frames 10 --bands 3 --save-em "$tmp/p-half.exr" >"$tmp/p-a.log"
"$bin" replay "$scenes" --out "$tmp/p-b" --first 10 --frames 4 --bands 3 --load-em "$tmp/p-half.exr" \
  --save-em "$tmp/p-resumed.exr" >"$tmp/p-b.log"
grep -q "^dynem replay: up (.*) from $tmp/p-half.exr" "$tmp/p-b.log" || { cat "$tmp/p-b.log"; fail "resumed run: up not taken from the file"; }
! grep -q "estimated" "$tmp/p-b.log" || fail "resumed run estimated its up anew"
cmp "$tmp/p-full/em.exr" "$tmp/p-b/em.exr" || fail "7-Scenes resumed: em.exr differs from the uninterrupted run"
cmp "$tmp/p-full.exr" "$tmp/p-resumed.exr" || fail "7-Scenes resumed: state files differ"
# an explicit, different --up is refused by the load, naming both ups
rc=0
"$bin" replay "$scenes" --out "$tmp/p-c" --first 10 --frames 1 --bands 3 --up 0,1,0 --load-em "$tmp/p-half.exr" \
  >/dev/null 2>"$tmp/p-c.err" || rc=$?
[ "$rc" != 0 ] && grep -q "this session's up is (0, 1, 0)" "$tmp/p-c.err" || { cat "$tmp/p-c.err"; fail "--up 0,1,0 with a 7-Scenes state file: rc $rc"; }
echo "7-Scenes in two parts (auto up) = one run"
