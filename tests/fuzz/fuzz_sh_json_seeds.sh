#!/usr/bin/env bash
# fuzz_sh_json_seeds.sh DYNEM OUT_DIR — the seed corpus of fuzz_sh_json: `dynem sh --json`
# files (what `dynem render --sh` reads) of the synthetic room's ground-truth EM, at 1, 2,
# 3 (Lanczos-windowed) and 5 bands.
set -euo pipefail
cli=${1:?usage: fuzz_sh_json_seeds.sh DYNEM OUT_DIR} out=${2:?usage: fuzz_sh_json_seeds.sh DYNEM OUT_DIR}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$cli" synth "$tmp/room" --frames 1 >/dev/null
mkdir -p "$out"
for b in 1 2 5; do "$cli" sh "$tmp/room/gt-em.exr" --bands $b --json > "$out/bands$b.json"; done
"$cli" sh "$tmp/room/gt-em.exr" --bands 3 --window lanczos --json > "$out/lanczos3.json"
