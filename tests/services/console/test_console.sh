#!/usr/bin/env bash
# rehab-console against a real rehab-clinic (DDS off): login, add, prescribe,
# and the documented exit codes: 3 unreachable, 4 not logged in, 5 not found,
# 6 validation failed (every field printed), 7 conflict; --db local mode; a
# patient's time zone and language; sessions without a site database (the
# sessions with one: tests/services/clinic/e2e/console.e2e.mjs).
set -uo pipefail
clinic="$1"; console="$2"; src="$3"
work=$(mktemp -d)
trap 'kill $pid 2>/dev/null; wait $pid 2>/dev/null; rm -rf "$work"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }
expect() {  # expect CODE command...
  local want=$1; shift
  "$@" >"$work/out" 2>"$work/err"; local got=$?
  [[ $got == "$want" ]] || { cat "$work/out" "$work/err" >&2; fail "$* -> exit $got, expected $want"; }
}
export REHAB_CONSOLE_TOKEN_FILE="$work/token" REHAB_BOOTSTRAP_PASSWORD="console test password"
"$clinic" --db "$work/c.db" --port 0 --dds off --bootstrap-admin admin >"$work/clinic.out" 2>"$work/clinic.err" &
pid=$!
for _ in $(seq 1 200); do grep -q listening "$work/clinic.out" && break; sleep 0.1; done
url=$(grep -o 'http://127.0.0.1:[0-9]*' "$work/clinic.out") || fail "rehab-clinic did not start: $(cat "$work/clinic.err")"
export REHAB_SERVER=$url
c="$console"

expect 0 "$c" --help
expect 3 "$c" --server http://127.0.0.1:1 patients list
expect 4 "$c" patients list
grep -q "log in" "$work/err" || fail "no login hint"
REHAB_PASSWORD=wrong expect 4 "$c" login --user admin
REHAB_PASSWORD="console test password" expect 0 "$c" login --user admin
expect 0 "$c" devices add --device-id ulrr-1 --model ulrr
expect 0 "$c" patients add --id P-1 --alias "test"
expect 5 "$c" patients show P-404
expect 8 "$c" patients add --id P-2 --alias "zone" --time-zone Mars/Olympus
grep -q "Mars/Olympus" "$work/err" || fail "the unknown zone is not named"
expect 5 "$c" patients show P-2
expect 0 "$c" patients add --id P-3 --alias "zone" --time-zone America/Los_Angeles --language es
expect 0 "$c" patients show P-3
grep -q "time zone: America/Los_Angeles, language: es" "$work/out" || fail "zone and language not shown: $(cat "$work/out")"
expect 64 "$c" patients update P-1
expect 0 "$c" patients update P-1 --time-zone Australia/Brisbane --language ar
grep -q "time zone Australia/Brisbane, language ar" "$work/out" || fail "update not shown: $(cat "$work/out")"
expect 8 "$c" patients update P-1 --language "not a tag"
expect 0 "$c" patients show P-1
grep -q "time zone: Australia/Brisbane, language: ar" "$work/out" || fail "a refused update changed the patient: $(cat "$work/out")"
expect 0 "$c" patients update P-1 --time-zone ""
expect 0 "$c" patients show P-1
grep -q "(the clinic's), language: ar" "$work/out" || fail "'' is not the clinic's zone: $(cat "$work/out")"
expect 9 "$c" sessions list --patient P-1
grep -q "no site database" "$work/err" || fail "sessions without a site database: $(cat "$work/err")"
expect 64 "$c" sessions show ulrr-1
expect 64 "$c" prescribe --patient P-1 --device-id ulrr-1
sed 's/speed_mm_s": 100/speed_mm_s": 400/; s/"k_n_mm": 0.02/"k_n_mm": 5/' "$src/deploy/clinic/plans/ulrr-short.json" > "$work/bad.json"
expect 6 "$c" prescribe --patient P-1 --device-id ulrr-1 --file "$work/bad.json"
grep -q "blocks\[0\].speed_mm_s" "$work/err" || fail "speed field not named"
grep -q "blocks\[1\].k_n_mm" "$work/err" || fail "K field not named"
expect 0 "$c" prescribe --patient P-1 --device-id ulrr-1 --file "$src/deploy/clinic/plans/ulrr-short.json"
expect 0 "$c" prescribe --patient P-1 --device-id ulrr-1 --file "$src/deploy/clinic/plans/ulrr-short.json" --base-version 1
expect 7 "$c" prescribe --patient P-1 --device-id ulrr-1 --file "$src/deploy/clinic/plans/ulrr-short.json" --base-version 1
grep -q "is at version 2" "$work/err" || fail "conflict message"
expect 0 "$c" --json prescriptions list --patient P-1
rx=$(grep -o '"id": "RX-[A-Z0-9]*"' "$work/out" | head -1 | cut -d'"' -f4)
[[ -n $rx ]] || fail "no prescription id in the JSON"
expect 0 "$c" history "$rx"
[[ $(grep -c "$rx" "$work/out") == 2 ]] || fail "history should list 2 versions"
expect 0 "$c" revoke "$rx" --reason "test done" --base-version 2
expect 0 "$c" adherence --patient P-1
# Whole sessions, and the patient's week from Monday.
grep -Eq "this week \(from Monday [0-9]{4}-[0-9]{2}-[0-9]{2}\): [0-9]+ of [0-9]+ sessions due so far" "$work/out" ||
  fail "adherence does not give this week in whole sessions"
! grep -Eq "of [0-9]+\.[0-9]" "$work/out" || fail "adherence shows a fraction of a session"
expect 0 "$c" --db "$work/c.db" audit --limit 5
grep -q "prescription.revoke" "$work/out" || fail "the audit misses the revocation"
expect 0 "$c" logout
echo "console test: ok"
