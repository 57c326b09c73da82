#!/usr/bin/env bash
# test_acquire_replay.sh — `dynem synth` → `dynem replay` round trip, the 7-Scenes
# sequence (skipped when ../shared/data is absent) and a TUM-layout copy of it.
set -euo pipefail
bin="${DYNEM_BIN:?}/dynem"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
count() { grep -o "\"$2\":[[:space:]]*$3" "$1" | wc -l; }

# synthetic round trip: files on disk, replayed through the public ABI
"$bin" synth "$tmp/seq" --frames 6 --seed 2 >/dev/null
for f in sequence.json depth-000000.bin colour-000005.nv21 gt-em.exr gt-em.png; do
  [ -s "$tmp/seq/$f" ] || { echo "synth: missing $f"; exit 1; }
done
"$bin" replay "$tmp/seq" --out "$tmp/out" >/dev/null
[ "$(count "$tmp/out/frames.json" index '[0-9]*')" = 6 ] || { echo "synth replay: expected 6 frames"; exit 1; }
[ "$(count "$tmp/out/frames.json" accepted true)" -ge 5 ] || { echo "synth replay: too few accepted"; cat "$tmp/out/frames.json"; exit 1; }
for f in em.exr em.png em-depth.png; do [ -s "$tmp/out/$f" ] || { echo "replay: missing $f"; exit 1; }; done
# bad arguments
if "$bin" replay "$tmp/seq" --out "$tmp/o2" --origin 1,2 2>/dev/null; then echo "bad --origin accepted"; exit 1; fi
if "$bin" replay "$tmp/nonexistent" --out "$tmp/o3" 2>/dev/null; then echo "missing sequence accepted"; exit 1; fi

scenes="${DYNEM_DATA_DIR:-}/rgbd/7scenes"
if [ ! -f "$scenes/camera-intrinsics.txt" ]; then
  echo "SKIP: $scenes absent (7-Scenes part)"
  exit 77
fi
"$bin" replay "$scenes" --out "$tmp/7s" --frames 8
[ "$(count "$tmp/7s/frames.json" index '[0-9]*')" = 8 ] || { echo "7-Scenes: expected 8 frames"; exit 1; }
acc=$(count "$tmp/7s/frames.json" accepted true)
[ "$acc" -ge 6 ] || { echo "7-Scenes: only $acc of 8 frames accepted"; cat "$tmp/7s/frames.json"; exit 1; }
[ "$(stat -c %s "$tmp/7s/em.png")" -gt 20000 ] || { echo "7-Scenes: em.png nearly empty"; exit 1; }

# the same frames in the TUM layout (poses as quaternions), when python3 is there
if command -v python3 >/dev/null; then
  mkdir -p "$tmp/tum"
  python3 - "$scenes" "$tmp/tum" <<'PY'
import math, os, sys
src, dst = sys.argv[1], sys.argv[2]
rgb, dep, gt = [], [], []
for k, n in enumerate(range(150, 158)):
    t = 1000.0 + k / 30.0
    m = [[float(v) for v in l.split()] for l in open(f"{src}/frame-{n:06d}.pose.txt") if l.strip()]
    r = [row[:3] for row in m[:3]]
    w = math.sqrt(max(0.0, 1 + r[0][0] + r[1][1] + r[2][2])) / 2
    x = (r[2][1] - r[1][2]) / (4 * w); y = (r[0][2] - r[2][0]) / (4 * w); z = (r[1][0] - r[0][1]) / (4 * w)
    os.symlink(f"{src}/frame-{n:06d}.color.png", f"{dst}/c{k}.png")
    os.symlink(f"{src}/frame-{n:06d}.depth.png", f"{dst}/d{k}.png")
    rgb.append(f"{t:.6f} c{k}.png"); dep.append(f"{t:.6f} d{k}.png")
    gt.append(f"{t:.6f} {m[0][3]} {m[1][3]} {m[2][3]} {x} {y} {z} {w}")
for name, lines in (("rgb.txt", rgb), ("depth.txt", dep), ("groundtruth.txt", gt)):
    open(f"{dst}/{name}", "w").write("# TUM-style\n" + "\n".join(lines) + "\n")
open(f"{dst}/camera-intrinsics.txt", "w").write(open(f"{src}/camera-intrinsics.txt").read())
PY
  # the fixture links 7-Scenes depth PNGs (1000 units per metre, TUM's own are 5000)
  "$bin" replay "$tmp/tum" --out "$tmp/tumout" --depth-scale 1000 >/dev/null
  [ "$(count "$tmp/tumout/frames.json" index '[0-9]*')" = 8 ] || { echo "TUM: expected 8 frames"; exit 1; }
  # Same frames, poses as quaternions: the same EM, so the same lighting (a wrong
  # quaternion convention, depth scale or timestamp pairing would change it).
  "$bin" sh "$tmp/7s/em.exr" --bands 3 --json >"$tmp/7s.json"
  "$bin" sh "$tmp/tumout/em.exr" --bands 3 --json >"$tmp/tum.json"
  node -e '
    const fs = require("fs");
    const a = JSON.parse(fs.readFileSync(process.argv[1])).coeffs.flat();
    const b = JSON.parse(fs.readFileSync(process.argv[2])).coeffs.flat();
    const n = Math.hypot(...a), d = Math.hypot(...a.map((v, i) => v - b[i]));
    console.log(`TUM vs 7-Scenes lighting: relative ${(d / n).toExponential(2)}`);
    if (!(n > 0.05) || !(d / n < 1e-2)) process.exit(1);' "$tmp/7s.json" "$tmp/tum.json" ||
    { echo "TUM replay differs from the 7-Scenes replay of the same frames"; exit 1; }
fi
echo "replay: synthetic, 7-Scenes ($acc/8 accepted) and TUM layouts OK"
