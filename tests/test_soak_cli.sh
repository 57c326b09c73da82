#!/usr/bin/env bash
# test_soak_cli.sh — a short `dynem soak` (issue 19 item 3): the run exits 0, and its JSON
# says every action ran as often as scheduled (origin moves, translations and their ends,
# save + load round trips with the lighting back to float rounding, asset reloads), every
# frame was processed with none dropped or failed, no snapshot was torn, and the lighting
# stayed finite and inside the room's range. The memory slope is reported, never judged
# here (noisy). With --render, the render asset is reloaded and drawn too. Bad options are refused with exit status 2. Shorter under the sanitizers.
set -euo pipefail
bin="${DYNEM_BIN:?}/dynem"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
if [ "${DYNEM_SANITIZE:-0}" = 1 ]; then
    frames=600; every=(--sample-every 50 --warmup 200 --move-every 200 --translate-every 100 --translate-for 30 --save-every 150 --reload-every 300)
else
    frames=1500; every=(--sample-every 50 --warmup 500 --move-every 500 --translate-every 250 --translate-for 50 --save-every 300 --reload-every 500)
fi
"$bin" soak --frames "$frames" --cycle 40 "${every[@]}" --json "$tmp/soak.json" >"$tmp/log" ||
    { echo "dynem soak failed"; cat "$tmp/log"; exit 1; }
cat "$tmp/log"
node - "$tmp/soak.json" "$frames" "${every[@]}" <<'JS'
const fs = require('fs');
const [file, framesText, ...opts] = process.argv.slice(2);
const fail = (m) => { console.error(m); process.exit(1); };
const j = JSON.parse(fs.readFileSync(file));
const F = Number(framesText), every = {};
for (let i = 0; i < opts.length; i += 2) every[opts[i].slice(2)] = Number(opts[i + 1]);
const due = (n) => Math.floor((F - 1) / n); // actions at frames n, 2n, … below F
const c = j.counts, s = j.session, L = j.lighting;
if (j.errors !== 0 || j.first_error !== '') fail(`errors ${j.errors}: ${j.first_error}`);
if (c.frames !== F || s.depth_pushed !== F || s.depth_processed !== F) fail(`frames ${c.frames} ${s.depth_pushed} ${s.depth_processed}`);
if (s.depth_dropped !== 0 || s.failed !== 0) fail(`dropped ${s.depth_dropped}, failed ${s.failed}`);
if (!(s.depth_accepted > F / 4)) fail(`only ${s.depth_accepted} of ${F} frames accepted`);
const translations = due(every['translate-every']);
const permanent = Math.floor(translations / 3);
let ends = 0; // each temporary translation ends translate-for frames later
for (let k = 0; k < translations; ++k) if (k % 3 !== 2 && (k + 1) * every['translate-every'] + every['translate-for'] < F) ++ends;
const want = {
  origin_moves: due(every['move-every']), translations_permanent: permanent,
  translations_temporary: translations - permanent, translation_ends: ends,
  saves: due(every['save-every']), loads: due(every['save-every']), asset_reloads: due(every['reload-every']),
};
// samples at frames 0, K, 2K, … and the last frame; the first ones may come before any lighting
const samples = Math.floor((F - 1) / every['sample-every']) + 1 + ((F - 1) % every['sample-every'] ? 1 : 0);
for (const [k, v] of Object.entries(want)) if (c[k] !== v) fail(`${k}: ${c[k]}, scheduled ${v}`);
if (!(c.lighting_checks >= samples - 2 && c.lighting_checks <= samples)) fail(`lighting checks ${c.lighting_checks} of ${samples} samples`);
if (!(c.loads_compared >= 1)) fail('no load was compared with the saved lighting');
if (!(L.load_max_rel_diff <= 1e-5)) fail(`loaded lighting off by ${L.load_max_rel_diff}`);
if (!(c.reader_reads > 0) || j.torn_snapshots !== 0) fail(`reader ${c.reader_reads} reads, ${j.torn_snapshots} torn`);
if (L.finite !== true) fail('lighting not finite');
for (let ch = 0; ch < 3; ++ch) {
  const lo = L.dc_bound_low[ch], hi = L.dc_bound_high[ch];
  if (!(lo > 0 && hi > lo && hi < 20)) fail(`implausible room range [${lo}, ${hi}]`);
  if (!(L.dc_min[ch] >= lo && L.dc_max[ch] <= hi && L.dc_min[ch] <= L.dc_max[ch])) fail(`DC ${L.dc_min[ch]}..${L.dc_max[ch]} outside [${lo}, ${hi}]`);
}
const m = j.memory;
if (!(m.max_rss_kib > 0) || m.rss_kib.length !== samples) fail(`memory samples ${m.rss_kib.length}`);
if (!(m.samples_fitted >= 3) || typeof m.rss_slope_kib_per_10k_frames !== 'number') fail('no memory slope');
console.log(`soak ok: ${F} frames, ${s.depth_accepted} accepted, RSS slope ${m.rss_slope_kib_per_10k_frames.toFixed(1)} KiB/10k frames (not judged)`);
JS
# --render: the render asset reloaded and drawn with the session's lighting at each asset
# reload (headless EGL; skipped with a note where no context can be made)
if "$bin" soak --frames 200 --cycle 20 --sample-every 50 --warmup 100 --move-every 0 --translate-every 0 \
    --save-every 0 --reload-every 50 --render --json "$tmp/render.json" >"$tmp/log" 2>&1; then
    node -e '
const j = JSON.parse(require("fs").readFileSync(process.argv[1]));
const c = j.counts;
if (j.errors !== 0 || c.asset_reloads !== 3 || c.render_reloads !== 3 || c.draws !== 3)
  { console.error(`--render: ${j.errors} errors, ${c.asset_reloads} reloads, ${c.render_reloads} render reloads, ${c.draws} draws`); process.exit(1); }' "$tmp/render.json"
elif grep -q "no headless GL context" "$tmp/log"; then
    echo "note: --render not checked: $(grep -o 'no headless GL context.*' "$tmp/log")"
else
    echo "dynem soak --render failed"; cat "$tmp/log"; exit 1
fi
# refused: a warm-up as long as the run, a zero frame count, a translation lasting until the
# next, an unknown option
for bad in "--frames 100 --warmup 100" "--frames 0" "--translate-every 100 --translate-for 100" "--bogus"; do
    set +e
    # shellcheck disable=SC2086
    "$bin" soak $bad >/dev/null 2>"$tmp/err"
    rc=$?
    set -e
    [ "$rc" = 2 ] || { echo "soak $bad: exit $rc, want 2"; exit 1; }
    [ -s "$tmp/err" ] || { echo "soak $bad: no message"; exit 1; }
done
echo "test_soak_cli: ok"
