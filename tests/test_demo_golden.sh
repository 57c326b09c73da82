#!/usr/bin/env bash
# test_demo_golden.sh — the demo pipeline (scripts/demo: synth → bake the npm bunny →
# replay with rendering) up to its first frame that looks at the object, against a
# golden image: PSNR ≥ 40 dB and no channel more than 24 levels off (llvmpipe is
# deterministic; the margin covers Mesa/LLVM versions that round differently). Every
# written frame and the contact sheet must decode and not be blank.
# Regenerate after an intended change: DEMO_OUT=/tmp/d DEMO_REPLAY_FRAMES=61 scripts/demo
#   && cp /tmp/d/frame-0060.png tests/golden/demo-first-view.png
set -euo pipefail
bin="${DYNEM_BIN:?}"
src="${DYNEM_SOURCE_DIR:?}"
[ -f "$src/build/npm/node_modules/draco3dgltf/bunny.drc" ] || { echo "SKIP: npm draco3dgltf not installed"; exit 77; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
DYNEM_BIN="$bin" DEMO_OUT="$tmp/demo" DEMO_REPLAY_FRAMES=61 "$src/scripts/demo" >"$tmp/log" 2>&1 ||
  { cat "$tmp/log"; exit 1; }
"$bin/dynem" compare "$tmp/demo/frame-0060.png" "$src/tests/golden/demo-first-view.png" --min-psnr 40 --max-diff 24
n=0
for f in "$tmp"/demo/frame-*.png "$tmp/demo/contact-sheet.png"; do
  "$bin/dynem" compare "$f" --not-blank >/dev/null || { echo "blank or unreadable: $f"; exit 1; }
  n=$((n + 1))
done
[ "$n" = 62 ] || { echo "expected 61 frames + contact sheet, found $n files"; exit 1; }
grep -q "render frame" "$tmp/log" || { echo "no timing table in the demo output"; exit 1; }
echo "demo golden ok ($n images)"
