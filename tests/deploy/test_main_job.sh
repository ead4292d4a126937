#!/usr/bin/env bash
# The README's main job, end to end, with the loopback check: runs
# `deploy/run-demo --no-build` for MODEL (spindle | ulrr) with its packets
# counted by destination and an extra interface present (tests/device/dds/check_loopback_only.sh), then
# checks what a user is promised: the session is stored with its three
# blocks and no lost samples, the report exists, every service shut down.
#   test_main_job.sh BUILD_DIR MODEL
set -euo pipefail
here=$(cd "$(dirname "$0")/../.." && pwd)
build=$1
model=${2:-spindle}
work=$(mktemp -d -t rehab-main-job.XXXXXX)
data=$work/data   # run-demo starts from an empty data directory
flag=()
[[ "$model" == ulrr ]] && flag=(--ulrr)
fail() { echo "FAIL - $*" >&2; echo "logs: $work" >&2; exit 1; }

"$here/tests/device/dds/check_loopback_only.sh" \
  "$here/deploy/run-demo" --no-build --build-dir "$build" --data-dir "$data" --port 18470 "${flag[@]}" \
  >"$work/run-demo.out" 2>&1 || { tail -40 "$work/run-demo.out" >&2; fail "run-demo or the loopback check failed"; }
grep -a "check_loopback_only\|PASS" "$work/run-demo.out"
# The device's loop figures (overruns, how late it woke) say how loaded the machine was.
grep -h "stopped after" "$data/logs/device.log" || true

json=$("$build/bin/rehab-review" sessions --db "$data/site.db" --json --device-id "$model-demo")
read -r n sid status < <(python3 -c 'import json,sys
s = json.loads(sys.stdin.read()); s = s.get("sessions", s) if isinstance(s, dict) else s
print(len(s), s[-1]["session_id"] if s else "-", s[-1].get("status", "") if s else "-")' <<<"$json")
[[ "$n" == 1 ]] || fail "expected one stored session, got $n"
[[ "$status" == stopped ]] || fail "session $sid status '$status', expected stopped"
show=$("$build/bin/rehab-review" show "$sid" --db "$data/site.db")
blocks=$(grep -c '^block [0-9]' <<<"$show" || true)
((blocks == 3)) || fail "expected 3 exercise blocks in the session, got $blocks"
grep -q "lost 0 in 0 gap" <<<"$show" || fail "samples were lost: $(grep lost <<<"$show")"
[[ -s "$data/report-$sid.html" ]] || fail "no report at $data/report-$sid.html"
grep -q "done; data in" "$work/run-demo.out" || fail "run-demo did not shut down cleanly"
if grep -qE "exited with status" "$work/run-demo.out"; then fail "a service exited badly: $(grep 'exited with status' "$work/run-demo.out")"; fi
echo "ok - $model: session $sid stored (3 blocks, no loss), report written, clean shutdown, loopback only"
rm -rf "$work"
