#!/usr/bin/env bash
# run_fuzz.sh BUILD_DIR [NAME...] — runs each libFuzzer target of a -DDYNEM_FUZZ=ON tree
# (BUILD_DIR/bin/fuzz/fuzz_NAME; all of them when no NAME is given) for FUZZ_SECONDS
# (default 60) each, over its committed corpus and regressions (read only: new inputs go
# to BUILD_DIR/fuzz-work/NAME, kept between runs). Extra flags: tests/fuzz/NAME.options
# (e.g. -max_len=), dictionary: tests/fuzz/NAME.dict. A crash, leak, timeout or OOM
# fails the run and its input's path is printed (BUILD_DIR/fuzz-findings/NAME/); copy it
# into tests/fuzz/regress/NAME/ once fixed. Each target's exec/s, coverage (cov:) and
# features (ft:) go to BUILD_DIR/fuzz-report.md. `make fuzz` runs this.
set -uo pipefail
build=${1:?usage: run_fuzz.sh BUILD_DIR [NAME...]}
shift
src=$(cd "$(dirname "$0")" && pwd)
seconds=${FUZZ_SECONDS:-60}
bin=$build/bin/fuzz
report=$build/fuzz-report.md
[ -d "$bin" ] || { echo "run_fuzz: no $bin (build with -DDYNEM_FUZZ=ON, target fuzz_targets)" >&2; exit 2; }
names=("$@")
if ((${#names[@]} == 0)); then
  for f in "$bin"/fuzz_*; do [ -x "$f" ] && names+=("$(basename "$f" | sed 's/^fuzz_//')"); done
fi
((${#names[@]})) || { echo "run_fuzz: no fuzz targets in $bin" >&2; exit 2; }

export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0:symbolize=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-halt_on_error=1:print_stacktrace=1}
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$src/../lsan.supp:print_suppressions=0}

{
  echo "# fuzz report ($(date -u '+%Y-%m-%d %H:%M UTC'), ${seconds} s per target, load $(cut -d' ' -f1-3 /proc/loadavg))"
  echo
  echo "| target | result | runs | exec/s | cov | ft | corpus | peak RSS MB |"
  echo "|---|---|---:|---:|---:|---:|---:|---:|"
} > "$report"

failed=0
for name in "${names[@]}"; do
  exe=$bin/fuzz_$name
  [ -x "$exe" ] || { echo "run_fuzz: no target $exe" >&2; failed=1; continue; }
  work=$build/fuzz-work/$name findings=$build/fuzz-findings/$name
  mkdir -p "$work" "$findings"
  dirs=("$work")
  for d in "$src/corpus/$name" "$src/regress/$name"; do [ -d "$d" ] && dirs+=("$d"); done
  flags=(-max_total_time="$seconds" -print_final_stats=1 -artifact_prefix="$findings/")
  [ -f "$src/$name.dict" ] && flags+=(-dict="$src/$name.dict")
  # shellcheck disable=SC2207
  [ -f "$src/$name.options" ] && flags+=($(grep -v '^#' "$src/$name.options"))
  log=$build/fuzz-work/$name.log
  echo "== fuzz_$name (${seconds} s) =="
  before=$(ls "$findings" | wc -l)
  "$exe" "${flags[@]}" "${dirs[@]}" > "$log" 2>&1
  rc=$?
  last=$(grep -E '^#[0-9]+' "$log" | tail -n 1)
  field() { sed -n "s/.* $1: *\([0-9][0-9]*\).*/\1/p" <<<"$last"; }
  stat() { sed -n "s/^stat::$1: *\([0-9][0-9]*\).*/\1/p" "$log" | tail -n 1; }
  runs=$(stat number_of_executed_units) eps=$(stat average_exec_per_sec) rss=$(stat peak_rss_mb)
  corp=$(sed -n 's/.* corp: *\([0-9][0-9]*\/[0-9a-zA-Z]*\).*/\1/p' <<<"$last")
  result=clean
  if ((rc != 0)); then
    result="FINDING (exit $rc)"
    failed=1
    grep -E '^(==[0-9]+==ERROR|SUMMARY|.*runtime error|fuzz contract broken|ERROR: libFuzzer)' "$log" | head -n 5 |
      grep . || tail -n 5 "$log"
    new=$(ls -t "$findings" | head -n $(( $(ls "$findings" | wc -l) - before )))
    for f in $new; do echo "run_fuzz: finding: $findings/$f"; done
    echo "run_fuzz: log: $log"
  fi
  echo "$last"
  echo "| $name | $result | ${runs:-?} | ${eps:-?} | $(field cov) | $(field ft) | ${corp:-?} | ${rss:-?} |" >> "$report"
done
echo "run_fuzz: report in $report"
exit $failed
