#!/usr/bin/env bash
# test_replay_limits.sh — `dynem replay` on broken and hostile sequences (issue 12): every
# bad input is named in a message, a frame that cannot be loaded is skipped and counted
# while the rest is written, and good frames give the results they give in a clean
# sequence. Fixtures are generated here: a small 7-Scenes layout (node writes the PNGs,
# with the ancillary chunks and formats under test), TUM lists pointing at it, and
# mutated `dynem synth` sequences.
set -euo pipefail
bin="${DYNEM_BIN:?}/dynem"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*"; exit 1; }
# expect_fail NAME PATTERN CMD...: CMD must exit non-zero and say PATTERN on stderr
expect_fail() {
  local name=$1 pattern=$2; shift 2
  if "$@" >"$tmp/out.log" 2>"$tmp/err.log"; then fail "$name: accepted"; fi
  grep -qF -- "$pattern" "$tmp/err.log" || { cat "$tmp/err.log"; fail "$name: message should say '$pattern'"; }
}
# replay_ok NAME SEQ OUT [ARGS...]: must succeed; its stderr is kept in $tmp/err.log
replay_ok() {
  local name=$1 seq=$2 out=$3; shift 3
  "$bin" replay "$seq" --out "$out" "$@" >"$tmp/out.log" 2>"$tmp/err.log" || { local rc=$?; cat "$tmp/err.log"; fail "$name: exit $rc"; }
}
json() { node -e "const j = JSON.parse(require('fs').readFileSync(process.argv[1])); console.log(JSON.stringify($2))" "$1"; }
said() { grep -qF -- "$1" "$tmp/err.log" || { cat "$tmp/err.log"; fail "$2: stderr should say '$1'"; }; }

# ---------------------------------------------------------------- 7-Scenes fixture
# 4 frames of a static camera facing a wavy wall 1.2-1.8 m away; colour constant over 2×2
# blocks (so NV21 chroma of a 2× upscaled copy is the same). Variants: gama (depth PNGs
# with gAMA / sRGB chunks), ga (16-bit grey+alpha depth), big (colour 1280×960, the same
# picture), wide (colour 640×360).
node - "$tmp" <<'JS'
const fs = require('fs'), zlib = require('zlib'), root = process.argv[2];
const table = Array.from({length: 256}, (_, n) => {
  let c = n;
  for (let k = 0; k < 8; ++k) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
  return c >>> 0;
});
const crc32 = (buf) => { let c = 0xffffffff; for (const b of buf) c = table[(c ^ b) & 255] ^ (c >>> 8); return (c ^ 0xffffffff) >>> 0; };
function chunk(type, data) {
  const td = Buffer.concat([Buffer.from(type, 'latin1'), data]), out = Buffer.alloc(8 + data.length + 4);
  out.writeUInt32BE(data.length, 0); td.copy(out, 4); out.writeUInt32BE(crc32(td), 8 + data.length);
  return out;
}
// samples(x, y) → the pixel's samples; bits 8 or 16; type: 0 grey, 2 RGB, 4 grey+alpha
function png(w, h, bits, type, channels, samples, extra = []) {
  const ihdr = Buffer.alloc(13);
  ihdr.writeUInt32BE(w, 0); ihdr.writeUInt32BE(h, 4); ihdr[8] = bits; ihdr[9] = type;
  const bps = bits / 8, stride = 1 + w * channels * bps, raw = Buffer.alloc(h * stride);
  for (let y = 0; y < h; ++y)
    for (let x = 0; x < w; ++x) {
      const s = samples(x, y), at = y * stride + 1 + x * channels * bps;
      for (let c = 0; c < channels; ++c) bps === 2 ? raw.writeUInt16BE(s[c], at + 2 * c) : (raw[at + c] = s[c]);
    }
  const sig = Buffer.from([137, 80, 78, 71, 13, 10, 26, 10]);
  return Buffer.concat([sig, chunk('IHDR', ihdr), ...extra, chunk('IDAT', zlib.deflateSync(raw)), chunk('IEND', Buffer.alloc(0))]);
}
const depth_mm = (x, y) => Math.round(1500 + 300 * Math.sin(x / 60) * Math.cos(y / 45));
const colour = (x, y) => { const X = x >> 1, Y = y >> 1; return [128 + Math.round(100 * Math.sin(X / 9)), 128 + Math.round(100 * Math.cos(Y / 7)), (X ^ Y) & 255]; };
const gama = chunk('gAMA', Buffer.from([0, 0, 0xb1, 0x8f])), srgb = chunk('sRGB', Buffer.from([0]));
const depth = png(640, 480, 16, 0, 1, (x, y) => [depth_mm(x, y)]);
const variants = {
  plain: {},
  gama: {depth: (k) => png(640, 480, 16, 0, 1, (x, y) => [depth_mm(x, y)], k % 2 ? [srgb, gama] : [gama])},
  ga: {depth: () => png(640, 480, 16, 4, 2, (x, y) => [depth_mm(x, y), 40000])},
  big: {colour: () => png(1280, 960, 8, 2, 3, (x, y) => colour(x >> 1, y >> 1))},
  wide: {colour: () => png(640, 360, 8, 2, 3, colour)},
};
const plain_colour = png(640, 480, 8, 2, 3, colour);
const once = (f) => { const made = {}; return (k) => made[k % 2] || (made[k % 2] = f(k)); }; /* frames share images */
for (const [name, v] of Object.entries(variants)) {
  if (v.depth) v.depth = once(v.depth);
  if (v.colour) v.colour = once(v.colour);
  const dir = `${root}/${name}`;
  fs.mkdirSync(dir);
  fs.writeFileSync(`${dir}/camera-intrinsics.txt`, '585 0 320\n0 585 240\n0 0 1\n');
  for (let k = 0; k < 4; ++k) {
    const stem = `${dir}/frame-${String(k).padStart(6, '0')}`;
    fs.writeFileSync(`${stem}.depth.png`, v.depth ? v.depth(k) : depth);
    fs.writeFileSync(`${stem}.color.png`, v.colour ? v.colour(k) : plain_colour);
    fs.writeFileSync(`${stem}.pose.txt`, '1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n');
  }
}
JS
frames() { json "$1/frames.json" 'j.frames.length'; }
skipped() { json "$1/frames.json" 'j.skipped || []'; }

replay_ok plain "$tmp/plain" "$tmp/o-plain"
[ "$(frames "$tmp/o-plain")" = 4 ] || fail "plain: expected 4 frames"
[ "$(json "$tmp/o-plain/frames.json" 'j.frames.filter((f) => f.placed > 10000).length')" = 4 ] ||
  fail "plain: frames placed too few points"

# Item 9: gAMA / sRGB chunks on depth PNGs change nothing (they once turned 1585 mm into 18 mm).
# Item 10, in the same run: an unpadded duplicate (frame-1.* beside frame-000001.*) is one
# frame, not two; a signed frame number (frame--5) is not a frame at all.
for k in color.png depth.png pose.txt; do
  cp "$tmp/gama/frame-000001.$k" "$tmp/gama/frame-1.$k"
  cp "$tmp/gama/frame-000001.$k" "$tmp/gama/frame--5.$k"
done
replay_ok gama "$tmp/gama" "$tmp/o-gama"
said "frame-1.* ignored: frame 1 is also frame-000001.*" duplicate
said "frame--5.color.png ignored: the frame number must be 1 to 9 decimal digits (no sign)" negative-id
cmp -s "$tmp/o-plain/frames.json" "$tmp/o-gama/frames.json" || fail "gAMA/sRGB depth PNGs (or duplicates) replay differently"
cmp -s "$tmp/o-plain/em.exr" "$tmp/o-gama/em.exr" || fail "gAMA/sRGB depth PNGs give another EM"
# ...and grey+alpha depth (once multiplied by alpha) is refused, naming file and format.
expect_fail grey+alpha "frame-000000.depth.png is a 16-bit grey+alpha PNG" "$bin" replay "$tmp/ga" --out "$tmp/o-ga"
grep -qF "none of the 4 frames could be used" "$tmp/err.log" || fail "grey+alpha: no summary"

# Item 10: colour 2× the depth size: intrinsics scaled (with a note), the same EM.
replay_ok big "$tmp/big" "$tmp/o-big"
said "colour intrinsics scaled by 2" "colour 2x"
node -e '
  const fs = require("fs"), last = (p) => JSON.parse(fs.readFileSync(p)).frames.at(-1).coeffs.flat();
  const a = last(process.argv[1]), b = last(process.argv[2]);
  const n = Math.hypot(...a), d = Math.hypot(...a.map((v, i) => v - b[i]));
  console.log(`colour 2x vs registered colour: SH relative difference ${(d / n).toExponential(2)}`);
  if (!(n > 0.05) || !(d / n < 1e-3)) process.exit(1);' "$tmp/o-plain/lighting.json" "$tmp/o-big/lighting.json" ||
  fail "colour at 2x the depth size was not sampled at the same points"
# another aspect ratio cannot be registered with the depth: every frame skipped
expect_fail wide "frame-000000.color.png is 640x360, the depth frame 640x480: another aspect ratio" \
  "$bin" replay "$tmp/wide" --out "$tmp/o-wide"

# Item 10: a missing depth file mid-sequence, a missing colour file, an empty PNG, a bad
# pose: each frame is skipped with a warning naming the file; the rest is written.
cp -r "$tmp/plain" "$tmp/holes"
rm "$tmp/holes/frame-000001.depth.png" "$tmp/holes/frame-000002.color.png"
: >"$tmp/holes/frame-000003.depth.png"
replay_ok holes "$tmp/holes" "$tmp/o-holes"
said "frame 1 skipped: $tmp/holes/frame-000001.depth.png: No such file" missing-depth
said "frame 2 skipped: $tmp/holes/frame-000002.color.png: No such file" missing-colour
said "frame 3 skipped: $tmp/holes/frame-000003.depth.png is empty (0 bytes)" empty-png
[ "$(frames "$tmp/o-holes")" = 1 ] && [ "$(skipped "$tmp/o-holes")" = "[1,2,3]" ] || fail "holes: frames.json"
grep -qF ", 3 skipped" "$tmp/out.log" || fail "holes: the summary should count the skipped frames"
for f in em.exr lighting.json; do [ -s "$tmp/o-holes/$f" ] || fail "holes: $f not written"; done
echo "0 0 nan 1" >"$tmp/holes/frame-000000.pose.txt"
expect_fail all-skipped "frame-000000.pose.txt: expected 16 finite numbers" "$bin" replay "$tmp/holes" --out "$tmp/o-none"

# Options that become floats must fit one.
expect_fail depth-scale "--depth-scale expects a number in [1, 1e+06], got '1e300'" \
  "$bin" replay "$tmp/plain" --out "$tmp/o-ds" --depth-scale 1e300

# --out that cannot be written is refused before any frame is processed.
: >"$tmp/a-file"
expect_fail out-file "--out $tmp/a-file exists and is not a directory" "$bin" replay "$tmp/plain" --out "$tmp/a-file"
grep -q "EM origin" "$tmp/out.log" && fail "out-file: frames were processed before the --out check"

# ---------------------------------------------------------------- TUM lists
# Item 11 and its messages: the fixture's frames as TUM lists.
mk_tum() { # DIR GROUNDTRUTH-LINE-2
  mkdir -p "$1"
  for k in 0 1 2 3; do
    ln -sf "$tmp/plain/frame-00000$k.color.png" "$1/c$k.png"
    ln -sf "$tmp/plain/frame-00000$k.depth.png" "$1/d$k.png"
  done
  printf '# rgb\n10.00 c0.png\n10.10 c1.png\n10.20 c2.png\n10.30 c3.png\n' >"$1/rgb.txt"
  printf '# depth\n10.001 d0.png\n10.101 d1.png\n10.201 d2.png\n10.301 d3.png\n' >"$1/depth.txt"
  printf '# t tx ty tz qx qy qz qw\n10.0 0 0 0 0 0 0 1\n%s\n10.2 0 0 0 0 0 0 1\n10.3 0 0 0 0 0 0 1\n' "$2" >"$1/groundtruth.txt"
}
mk_tum "$tmp/tum" "10.1 0 0 0 0 0 0 1"
mk_tum "$tmp/tum-zero" "10.1 0 0 0 0 0 0 0"
expect_fail zero-quaternion "groundtruth.txt:3: the quaternion (qx qy qz qw) is zero" \
  "$bin" replay "$tmp/tum-zero" --out "$tmp/o-tz"
mk_tum "$tmp/tum-nan" "10.1 0 0 0 nan 0 0 1"
expect_fail nan-quaternion "groundtruth.txt:3: pose (tx ty tz qx qy qz qw) is not finite" \
  "$bin" replay "$tmp/tum-nan" --out "$tmp/o-tn"
# 100,000-line lists: association sorts (it was a 2·10^10-step double loop, minutes);
# --frames 1 loads one frame. The timeout (60 s against about 1 s on a quiet machine, and
# 8 s under ASan on a 2-core machine at load 12) only guards against the quadratic scan
# coming back.
node -e '
  const fs = require("fs"), d = process.argv[1], n = 100000;
  const t = (i) => (1305031102 + i / 30).toFixed(6);
  const lines = (f) => Array.from({length: n}, (_, i) => f(i)).join("\n") + "\n";
  fs.writeFileSync(d + "/rgb.txt", lines((i) => `${t(i)} c${i % 4}.png`));
  fs.writeFileSync(d + "/depth.txt", lines((i) => `${t(n - 1 - i)} d${i % 4}.png`));
  fs.writeFileSync(d + "/groundtruth.txt", lines((i) => `${t(i)} 0 0 0 0 0 0 1`));' "$tmp/tum"
timeout 60 "$bin" replay "$tmp/tum" --out "$tmp/o-tum-big" --depth-scale 1000 --frames 1 >"$tmp/out.log" 2>"$tmp/err.log" ||
  { rc=$?; cat "$tmp/err.log"; fail "100k-line TUM lists: exit $rc"; }
grep -qF "1 frames, EM origin" "$tmp/out.log" || fail "100k-line TUM lists: expected one frame"

# ---------------------------------------------------------------- sequence.json
# Items 2 and 6: every number is checked before it is converted; nesting is bounded
# before cJSON parses.
"$bin" synth "$tmp/seq" --frames 2 --seed 3 >/dev/null
mutate() { # NAME JS-STATEMENT-ON-j
  rm -rf "$tmp/$1" && cp -r "$tmp/seq" "$tmp/$1"
  node -e 'const fs = require("fs"), p = process.argv[1]; const j = JSON.parse(fs.readFileSync(p));
           '"$2"'; fs.writeFileSync(p, JSON.stringify(j));' "$tmp/$1/sequence.json"
}
mutate no-width 'delete j.depth.width'
expect_fail missing-width "sequence.json: depth.width is missing (expected an integer in [3, 4096])" \
  "$bin" replay "$tmp/no-width" --out "$tmp/o-s"
mutate huge-width 'j.depth.width = 1e10'
expect_fail huge-width "sequence.json: depth.width = 1e+10 is out of range" "$bin" replay "$tmp/huge-width" --out "$tmp/o-s"
mutate half-height 'j.colour.height = 240.5'
expect_fail fractional-height "sequence.json: colour.height = 240.5 is out of range (expected an integer" \
  "$bin" replay "$tmp/half-height" --out "$tmp/o-s"
mutate string-fx 'j.colour.intrinsics.fx = "585"'
expect_fail string-fx "sequence.json: colour.intrinsics.fx is not a number" "$bin" replay "$tmp/string-fx" --out "$tmp/o-s"
mutate huge-origin 'j.origin[1] = 1e300'
expect_fail huge-origin "sequence.json: origin[1] is not a finite number" \
  "$bin" replay "$tmp/huge-origin" --out "$tmp/o-s"
mutate huge-pose 'j.frames[1].depth_pose[3] = 1e300'
replay_ok huge-pose "$tmp/huge-pose" "$tmp/o-hp"
said "frame 1 skipped: sequence.json: frames[1].depth_pose[3] is not a finite number" huge-pose
[ "$(skipped "$tmp/o-hp")" = "[1]" ] || fail "huge pose: frame 1 should be listed as skipped"
# a FIFO named as a frame file is refused at once, not waited on (a blocking open would hang)
mutate fifo 'j.frames[1].depth_file = "pipe"'
mkfifo "$tmp/fifo/pipe"
timeout 120 "$bin" replay "$tmp/fifo" --out "$tmp/o-fifo" >"$tmp/out.log" 2>"$tmp/err.log" ||
  { cat "$tmp/err.log"; fail "fifo: exit $? (124: blocked on the FIFO)"; }
said "frame 1 skipped: $tmp/fifo/pipe is not a regular file" fifo
rm -rf "$tmp/deep" && cp -r "$tmp/seq" "$tmp/deep"
node -e 'const fs = require("fs"), p = process.argv[1], n = 100000;
         fs.writeFileSync(p, fs.readFileSync(p, "utf8").replace(/}\s*$/, `, "extras": ${"[".repeat(n)}${"]".repeat(n)}}`));' \
  "$tmp/deep/sequence.json"
expect_fail deep-json "sequence.json nests arrays/objects deeper than 64 levels" "$bin" replay "$tmp/deep" --out "$tmp/o-s"
echo "replay limits: every broken sequence named its fault; skipped frames counted; good frames unchanged"
