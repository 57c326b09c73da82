#!/usr/bin/env bash
# `dynem CMD --help` for every command, from the option tables (tools/cli.h):
#  - --help, -h and `dynem help CMD` print the same text, on stdout, exit 0;
#  - every option in the help is known to the command's parser (given with a value and
#    then an unknown sentinel option, the parser names the sentinel or the option's value,
#    never the option itself as unknown);
#  - every option literal the parser compares (a "--xxx" or "-x" string in its source) is
#    in the help;
#  - the README's command table is `dynem help --markdown`, byte for byte.
# Regenerate the README table after changing an option table: paste `dynem help --markdown`
# between the two <!-- dynem help --markdown: begin/end --> markers in README.md (its
# "Commands" section has the one-line sed command that does it).
set -uo pipefail
bin="$DYNEM_BIN/dynem"
src="$DYNEM_SOURCE_DIR"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*"; failed=1; }
failed=0

# Options in a help table whose parser is being written in another change (issue 17
# items 1-4): their "not unknown" check is skipped until they exist. Drop an entry once
# its parser is merged (the test says when one is accepted already).
PENDING=()
is_pending() { local e; for e in "${PENDING[@]}"; do [ "$e" = "$1 $2" ] && return 0; done; return 1; }

# The source files whose parser a command runs (the CLI's --gl is also read by
# tools/headless_common.c, which every GL command parses too).
sources_of() {
  case $1 in
    bench) echo "$src/bench/bench.c" ;;
    version) ;;
    *) echo "$src/tools/cmd_$1.c" ;;
  esac
}

commands=$("$bin" help --markdown | sed -n 's/^| `dynem \([a-z]*\)`.*/\1/p')
[ "$(wc -w <<<"$commands")" -ge 10 ] || fail "expected at least 10 commands in 'dynem help --markdown', got: $commands"
for want in synth replay translate sh bake render mesh compare bench version; do
  grep -qx "$want" <<<"$commands" || fail "'dynem help --markdown' lacks $want"
done

sentinel=--zz-not-an-option
for cmd in $commands; do
  "$bin" "$cmd" --help >"$tmp/help" 2>"$tmp/err"; rc=$?
  [ $rc = 0 ] || fail "dynem $cmd --help: exit $rc"
  [ -s "$tmp/err" ] && fail "dynem $cmd --help wrote to stderr: $(cat "$tmp/err")"
  head -1 "$tmp/help" | grep -q "^usage: dynem $cmd" || fail "dynem $cmd --help: no usage line"
  grep -q '^options:$' "$tmp/help" || fail "dynem $cmd --help: no options section"
  "$bin" "$cmd" -h >"$tmp/h" 2>/dev/null && cmp -s "$tmp/help" "$tmp/h" || fail "dynem $cmd -h differs from --help"
  "$bin" help "$cmd" >"$tmp/h" 2>/dev/null && cmp -s "$tmp/help" "$tmp/h" || fail "dynem help $cmd differs from --help"

  # option lines: "  NAMES [ARG]  text": names and argument before the first two spaces
  sed -n '/^options:$/,$p' "$tmp/help" | tail -n +2 | sed 's/^  //; s/  .*//' >"$tmp/lefts"
  : >"$tmp/names"
  while read -r -a tok; do
    arg=""
    last=${tok[${#tok[@]}-1]}
    [ "${last:0:1}" != - ] && arg=$last
    for t in "${tok[@]}"; do
      t=${t%,}
      [ "${t:0:1}" = - ] && echo "$t" >>"$tmp/names"
      [ "${t:0:1}" = - ] || continue
      case $t in --help | -h) continue ;; esac
      if is_pending "$cmd" "$t"; then
        "$bin" "$cmd" "$t" ${arg:+1} $sentinel >/dev/null 2>"$tmp/err" </dev/null
        grep -Eq "(unknown option|unexpected argument) '?$t'?( |$)" "$tmp/err" ||
          echo "note: pending option $cmd $t is accepted now: drop it from PENDING"
        continue
      fi
      value=""
      if [ -n "$arg" ]; then value=${arg%%|*}; [ "$value" = "$arg" ] && value=1; fi
      timeout 30 "$bin" "$cmd" "$t" ${value:+"$value"} $sentinel >/dev/null 2>"$tmp/err" </dev/null; rc=$?
      if grep -Eq "(unknown option|unexpected argument) '?$t'?( |$)" "$tmp/err"; then
        fail "dynem $cmd: '$t' is in the help but its parser does not know it"
      elif ! grep -q -e "$sentinel" -e "$t" "$tmp/err"; then
        fail "dynem $cmd $t ${value} $sentinel: neither the sentinel nor $t named: $(cat "$tmp/err")"
      fi
      [ $rc = 0 ] && fail "dynem $cmd $t ${value} $sentinel: exit 0"
      [ "$(wc -l <"$tmp/err")" = 1 ] || fail "dynem $cmd $t ${value} $sentinel: not one error line: $(cat "$tmp/err")"
    done
  done <"$tmp/lefts"

  # every option literal its parser compares is in the help
  for f in $(sources_of "$cmd"); do
    for lit in $(grep -o '"--*[a-z][a-z0-9-]*"' "$f" | tr -d '"' | sort -u); do
      grep -qx -- "$lit" "$tmp/names" || fail "dynem $cmd: $f compares '$lit', which its help does not list"
    done
  done
done

# the sentinel itself: one line naming it and pointing at the help (the commands of
# tools/cmd_*.c share dynem_cli_unknown_option)
for cmd in synth sh bake render mesh compare translate; do
  "$bin" "$cmd" $sentinel >/dev/null 2>"$tmp/err"
  grep -qx "dynem $cmd: unknown option '$sentinel' (see 'dynem $cmd --help')" "$tmp/err" ||
    fail "dynem $cmd $sentinel: $(cat "$tmp/err")"
done

"$bin" help no-such-command >/dev/null 2>"$tmp/err" && fail "dynem help no-such-command: exit 0"
[ "$(wc -l <"$tmp/err")" = 1 ] || fail "dynem help no-such-command: not one line: $(cat "$tmp/err")"

# README.md's table = dynem help --markdown
sed -n '/^<!-- dynem help --markdown: begin -->$/,/^<!-- dynem help --markdown: end -->$/p' "$src/README.md" |
  sed '1d;$d' >"$tmp/readme-table"
[ -s "$tmp/readme-table" ] || fail "README.md: no table between the <!-- dynem help --markdown: begin/end --> markers"
"$bin" help --markdown >"$tmp/generated"
diff -u "$tmp/readme-table" "$tmp/generated" >"$tmp/diff" ||
  fail "README.md's command table differs from 'dynem help --markdown' (paste its output between the markers):
$(cat "$tmp/diff")"

[ $failed = 0 ] && echo "ok: $(wc -w <<<"$commands") commands, help, parsers and README agree"
exit $failed
