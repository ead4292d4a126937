#!/usr/bin/env bash
# Every rehab-* tool speaks the shared command-line style (device/cli/options.hpp):
# the shared option names in its --help, exit code 64 for a usage error, the
# deprecated spellings still accepted with a one-line warning, --log-level
# honoured, journald priorities under systemd and timestamps off it.
# Each check parses options only or stops before any DDS participant exists.
#   test_shared_options.sh TOOL=PATH ...
set -u
declare -A bin
for pair in "$@"; do bin[${pair%%=*}]=${pair#*=}; done
work=$(mktemp -d); trap 'rm -rf "$work"' EXIT
failures=0
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }

# has_options TOOL "SUBCOMMAND ..." OPTION...: `TOOL SUBCOMMAND --help` lists each option.
has_options() {
  local tool=$1 sub=$2; shift 2
  local help; help=$("${bin[$tool]}" $sub --help 2>&1) || { fail "$tool $sub --help exits $?"; return; }
  for o in "$@"; do grep -q -- "$o\b" <<<"$help" || fail "$tool $sub --help does not list $o"; done
}
has_options rehab-device "" --dds-domain --dds-profile --device-id --model --log-level
has_options rehab-display "" --dds-domain --dds-profile --device-id --listen --log-level
has_options rehab-bridge "" --dds-domain --dds-profile --device-id --listen --log-level
has_options rehab-clinic "" --dds-domain --dds-profile --listen --db --log-level
has_options rehab-recorder "" --dds-domain --dds-profile --db --log-level
has_options rehab-calibrate "" --log-level
has_options rehab-calibrate serve --dds-domain --dds-profile --device-id
has_options rehab-calibrate mocap-sim --dds-domain --dds-profile --device-id
has_options rehab-calibrate fit --model --json
has_options rehab-calibrate simulate --model
has_options rehab-cmd "" --dds-domain --dds-profile --device-id --json --log-level
has_options rehab-console "" --db --json --log-level
has_options rehab-console prescribe --device-id
has_options rehab-console "devices add" --device-id --model
has_options rehab-console calibrate --device-id
has_options rehab-console "calibration show" --device-id --json
has_options rehab-console "calibration accept" --device-id
has_options rehab-console "calibration reject" --device-id
has_options rehab-review "" --db --json --log-level
has_options rehab-review sessions --device-id --db --json
has_options rehab-kin "" --json --log-level
has_options rehab-pki "" --dds-domain --device-id --json --log-level

# Every tool: the exit codes in --help, and 64 with one line for a usage error.
for tool in "${!bin[@]}"; do
  help=$("${bin[$tool]}" --help 2>&1)
  grep -q "64  usage" <<<"$help" && grep -q "70  internal error" <<<"$help" || fail "$tool --help lacks the exit codes"
  "${bin[$tool]}" --no-such-option >"$work/out" 2>"$work/err"; rc=$?
  ((rc == 64)) || fail "$tool --no-such-option exits $rc, not 64: $(cat "$work/err")"
  [[ $(wc -l <"$work/err") == 1 ]] || fail "$tool --no-such-option: not one line on stderr: $(cat "$work/err")"
done

# expect RC WARNING-OLD WARNING-NEW MESSAGE -- TOOL ARGS...: the old spelling was
# taken (the run got past parsing to MESSAGE, exit RC) and warned about once.
expect() {
  local want=$1 old=$2 new=$3 msg=$4; shift 5
  local tool=$1; shift
  "${bin[$tool]}" "$@" >"$work/out" 2>"$work/err"; local rc=$?
  ((rc == want)) || fail "$tool $*: exit $rc, not $want: $(cat "$work/err")"
  [[ $(grep -c -- "warning: $old is deprecated; use $new" "$work/err") == 1 ]] || fail "$tool $*: no deprecation warning for $old: $(cat "$work/err")"
  grep -q -- "$msg" "$work/err" "$work/out" || fail "$tool $*: '$msg' not said: $(cat "$work/err")"
}
expect 64 --device --model "needs --hardware canopen" -- rehab-device --device spindle --device-id x --can-if virtual
expect 64 --id --device-id "needs --hardware canopen" -- rehab-device --model spindle --id x --can-if virtual
expect 64 --bind --listen "is not a port" -- rehab-display --bind 127.0.0.1 --device-id x --port 65535
expect 64 --bind --listen 'listen: "localhost"' -- rehab-bridge --bind localhost
expect 64 --host --listen "allow-remote" -- rehab-clinic --host 0.0.0.0 --dds off --db "$work/clinic.db"
expect 3 --domain --dds-domain "$work/none" -- rehab-recorder --domain 3 --db "$work/none/site.db"
expect 3 --profile --dds-profile "$work/none" -- rehab-recorder --profile rehab_local --db "$work/none/site.db"
expect 64 --domain --dds-domain "device-id" -- rehab-cmd --domain 3 --device-id 'a b' start
expect 0 --device --model "" -- rehab-calibrate simulate --device spindle --samples 100 --noise-deg 0.1 --output "$work/s.csv"
expect 3 --device --device-id "absent.db" -- rehab-review sessions --device d1 --db "$work/absent.db"
expect 0 --id --device-id "dev-9" -- rehab-console --db "$work/console.db" devices add --id dev-9 --model ulrr
expect 0 --device --device-id "" -- rehab-console --db "$work/console.db" assign --device dev-9 --patient ''
expect 5 --device --device-id "no calibration" -- rehab-console --db "$work/console.db" calibration show --device dev-9
expect 1 --id --device-id "no identity CA" -- rehab-pki identity --pki "$work/none" --role device --id dev-1
expect 1 --domain --dds-domain "no identity CA" -- rehab-pki identity --pki "$work/none" --role clinic --domain 3
[[ -f "$work/clinic.db" ]] && fail "rehab-clinic opened its database before refusing --host 0.0.0.0"
# A tool's own option checks are usage errors too (64, one line).
"${bin[rehab-display]}" --device-id x --language 'no such tag!' >/dev/null 2>"$work/err"; rc=$?
((rc == 64)) && [[ $(wc -l <"$work/err") == 1 ]] || fail "rehab-display --language 'no such tag!': exit $rc, not 64 with one line: $(cat "$work/err")"

# --log-level error hides the warning, not the error.
"${bin[rehab-review]}" --log-level error sessions --device d1 --db "$work/absent.db" 2>"$work/err"
grep -q "deprecated" "$work/err" && fail "--log-level error still shows warnings: $(cat "$work/err")"
grep -q "^rehab-review: error: " "$work/err" || fail "--log-level error hides the error: $(cat "$work/err")"

# Under systemd (stderr is the journal's stream): <N> priorities, no timestamp.
: >"$work/journal"
JOURNAL_STREAM=$(stat -c '%d:%i' "$work/journal") "${bin[rehab-recorder]}" --domain 1 --db "$work/none/site.db" 2>>"$work/journal"
grep -q '^<4>rehab-recorder: warning: --domain is deprecated' "$work/journal" || fail "no <4> warning in the journal: $(cat "$work/journal")"
grep -q '^<3>rehab-recorder: error: ' "$work/journal" || fail "no <3> error in the journal: $(cat "$work/journal")"
: >"$work/journal"
JOURNAL_STREAM=$(stat -c '%d:%i' "$work/journal") "${bin[rehab-pki]}" identity --pki "$work/none" --role clinic --domain 1 2>>"$work/journal"
grep -q '^<4>rehab-pki: warning: --domain is deprecated' "$work/journal" && grep -q '^<3>rehab-pki: error: ' "$work/journal" ||
  fail "rehab-pki: no <4> warning and <3> error in the journal: $(cat "$work/journal")"
# rehab-pki: a command that fails unexpectedly (here openssl, exit 3) is an internal error (70).
mkdir -p "$work/fakebin" && printf '#!/bin/sh\nexit 3\n' >"$work/fakebin/openssl" && chmod +x "$work/fakebin/openssl"
PATH="$work/fakebin:$PATH" "${bin[rehab-pki]}" init --pki "$work/pki70" >/dev/null 2>"$work/err"; rc=$?
((rc == 70)) && grep -q "rehab-pki: error: internal error" "$work/err" || fail "rehab-pki with a failing openssl: exit $rc, not 70: $(cat "$work/err")"
# On a terminal or a file: a service stamps its lines, a tool does not.
"${bin[rehab-recorder]}" --db "$work/none/site.db" 2>"$work/err"
grep -qE '^20[0-9]{2}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}:[0-9]{2}\.[0-9]{3}Z rehab-recorder: error: ' "$work/err" ||
  fail "the recorder's error line is not stamped: $(cat "$work/err")"
grep -q '^<' "$work/err" && fail "a priority prefix off the journal: $(cat "$work/err")"

((failures == 0)) && echo "all tools speak the shared command-line style (${#bin[@]} tools)"
exit $((failures > 0))
