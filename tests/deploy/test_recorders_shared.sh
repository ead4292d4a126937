#!/usr/bin/env bash
# Two rehab-recorder --share-devices on one PostgreSQL site database, three
# simulated devices in sessions, rehab-clinic watching; then kill -9 of one
# recorder mid-session:
#   1. each recorder records the devices rendezvous hashing gives it (rec-a:
#      sh-dev-2 and sh-dev-3, rec-b: sh-dev-1), every session is stored and
#      the clinic sees every device "recorded";
#   2. rec-a is killed: rec-b takes its devices over within the bound (its
#      membership refresh, 0.5 s, plus a commit: a killed recorder's
#      connection closes, so its locks and membership go at once, before its
#      lease; checked as the gap's span in sample time, <= 3 s on this
#      loaded machine), continues the same session rows, and records the
#      samples nobody stored as a gap; the clinic never flags a device not
#      recorded;
#   3. the sessions stop and rec-b stops (SIGTERM): for every session one
#      row, stored + lost = its sequence range, no sample stored twice (the
#      blocks' sequence ranges never overlap), and a recorder_resumed event
#      naming the taker in each session taken over.
# One network namespace: the recorders coordinate through PostgreSQL (its
# Unix socket), and each receives every device over DDS as it would on its
# own host, so separate hosts would add nothing to what is checked here.
#   test_recorders_shared.sh BIN_DIR     (inside deploy/netns-exec, as root)
bin=${1:?usage: test_recorders_shared.sh BIN_DIR}
: "${PROBE:=$bin/rehab-dds-probe}"
: "${PKI:=unused}"
export PROBE PKI
source "$(dirname "$0")/lib.sh"
root=$(cd "$(dirname "$0")/../.." && pwd)
export REHAB_DDS_PROFILES="$root/deploy/dds/rehab_profiles.xml"
now_ns() { date +%s%N; }
die() { fail "$*"; exit 1; }

D=$LOGS/data; mkdir -p "$D"
DEVS=(sh-dev-1 sh-dev-2 sh-dev-3)
declare -A OWNER=([sh-dev-1]=rec-b [sh-dev-2]=rec-a [sh-dev-3]=rec-a)  # rendezvous_owner over {rec-a, rec-b}
pw=$D/pw; head -c 18 /dev/urandom | base64 >"$pw"; chmod 600 "$pw"
export REHAB_SERVER=http://127.0.0.1:18473 REHAB_USER=sh-therapist REHAB_CONSOLE_TOKEN_FILE=$D/token
export REHAB_DATA_DIR=$D

declare -A PID
PG_STATE=$D/pg
sig() { [[ "$2" =~ ^[1-9][0-9]*$ ]] && kill "-$1" "$2" 2>/dev/null || true; }  # never kill 0 (the process group)
on_exit() {
  local n
  for n in "${!PID[@]}"; do sig TERM "${PID[$n]}"; done
  sleep 2
  for n in "${!PID[@]}"; do sig 9 "${PID[$n]}"; done
  "$root/deploy/postgres/test-server" stop "$PG_STATE" >/dev/null 2>&1 || true
  cleanup
  if ((failures)); then echo "$failures check(s) failed; logs in $LOGS"; exit 1; fi
  rm -rf "$LOGS"; echo "all checks passed"
}
trap on_exit EXIT

for b in rehab-clinic rehab-recorder rehab-device rehab-console rehab-cmd; do
  [[ -x "$bin/$b" ]] || die "missing $bin/$b"
done
PG=$("$root/deploy/postgres/test-server" start "$PG_STATE" | tail -1) || die "cannot start the PostgreSQL test server"
SITE_URI="$PG$([[ "$PG" == *\?* ]] && echo '&' || echo '?')site=shared"
sql() { psql -X -At -v ON_ERROR_STOP=1 "$PG" -c "SET search_path = rehab_recording; $1" 2>>"$LOGS/psql.log" | tail -1; }

start_recorder() {  # start_recorder ID
  "$bin/rehab-recorder" --db "$SITE_URI" --share-devices --recorder-id "$1" --lease-ms 2000 --stats-s 1 \
    >>"$LOGS/$1.log" 2>&1 &
  PID[$1]=$!
}
"$bin/rehab-clinic" --db "$D/clinic.db" --port 18473 --bootstrap-admin "$REHAB_USER" \
  --bootstrap-password-file "$pw" >>"$LOGS/clinic.log" 2>&1 &
PID[clinic]=$!
start_recorder rec-a
start_recorder rec-b
for d in "${DEVS[@]}"; do
  mkdir -p "$D/$d"
  "$bin/rehab-device" --model spindle --hardware sim --device-id "$d" --state-dir "$D/$d" --rt try --seed 7 \
    >>"$LOGS/$d.log" 2>&1 &
  PID[$d]=$!
done

console() { "$bin/rehab-console" --password-file "$pw" "$@"; }
health() { curl -fs "$REHAB_SERVER/api/health" -o /dev/null 2>/dev/null; }
wait_for() {  # wait_for TIMEOUT_S CMD...
  local end=$(( $(date +%s) + $1 )); shift
  until "$@"; do (( $(date +%s) < end )) || return 1; sleep 0.2; done
}
# The clinic's recording state of every device: "dev=state ..."
recording_states() {
  console --json devices list 2>/dev/null | python3 -c '
import json, sys
j = json.loads(sys.stdin.read() or "{}")
ds = j.get("devices", []) if isinstance(j, dict) else j
print(" ".join("%s=%s" % (d.get("id"), (d.get("recording") or {}).get("state", "-")) for d in ds if d.get("id", "").startswith("sh-dev-")))
' 2>/dev/null
}
all_recorded() { local s; s=$(recording_states); [[ $(grep -o "=recorded" <<<"$s" | wc -l) == "${#DEVS[@]}" ]]; }
sref() { sql "SELECT id FROM sessions WHERE site_id='shared' AND device_id='$1' AND session_id='S-$1'"; }
rows() { sql "SELECT coalesce(sum(samples),0) FROM sample_blocks WHERE session_ref=(SELECT id FROM sessions WHERE site_id='shared' AND device_id='$1' AND session_id='S-$1')"; }
rows_above() { (( $(rows "$1") > $2 )); }

# ------------------------------------------------------------ 1. sessions on three devices
echo "# 1. clinic, rec-a, rec-b, ${DEVS[*]}; prescribe and start a session on each"
wait_for 30 health || die "rehab-clinic did not come up"
console login >/dev/null || die "login failed"
cat >"$D/plan.toml" <<'PLAN'
plan_format = 1
model = "spindle"
notes = "shared recorders test: one long passive block"
[limits]
rom_x_deg = [-60, 60]
rom_y_deg = [-60, 60]
rom_z_deg = [-90, 90]
max_speed_deg_s = 120
max_force_n = 40
max_torque_nm = 4
[schedule]
sessions_per_day = 2
sessions_per_week = 10
[[blocks]]
mode = "passive_trajectory"
adl_task = "pitcher"
duration_s = 300
rest_s = 0
PLAN
i=0
for d in "${DEVS[@]}"; do
  i=$((i + 1))
  known() { console --json devices list 2>/dev/null | grep -q "\"$d\""; }
  wait_for 40 known || die "the clinic did not discover $d"
  console patients add --id "P-SH$i" >/dev/null || die "patients add failed"
  console assign --patient "P-SH$i" --device-id "$d" >/dev/null || die "assign $d failed"
  console prescribe --patient "P-SH$i" --device-id "$d" --file "$D/plan.toml" >/dev/null || die "prescribe $d failed"
done
accepted_all() { [[ $(console --json prescriptions list 2>/dev/null | grep -cE '"delivery": ?"accepted"') -ge ${#DEVS[@]} ]]; }
wait_for 40 accepted_all || die "the devices did not all accept their prescriptions"
for d in "${DEVS[@]}"; do
  shcmd() { "$bin/rehab-cmd" --device-id "$d" --issuer sh "$@"; }
  start_session shcmd --session-id "S-$d" >/dev/null || die "start on $d failed"
done
for d in "${DEVS[@]}"; do
  wait_for 30 rows_above "$d" 200 || die "no samples of $d stored ($(rows "$d"))"
done
ok "every session is stored: $(for d in "${DEVS[@]}"; do echo -n "$d=$(rows "$d") "; done)"
held() { grep -o "devices held [0-9]* of [0-9]* recorders" "$LOGS/$1.log" | tail -1 | awk '{print $3}'; }
wait_for 10 eval '[[ "$(held rec-a)" == 2 && "$(held rec-b)" == 1 ]]' &&
  ok "rec-a holds 2 devices, rec-b 1 (rendezvous hashing)" || fail "devices held: rec-a $(held rec-a), rec-b $(held rec-b)"
wait_for 15 all_recorded && ok "the clinic sees every device recorded ($(recording_states))" ||
  fail "the clinic's recording states: $(recording_states)"

# ------------------------------------------------------------ 2. kill -9 of rec-a
echo "# 2. kill -9 rec-a mid-session"
declare -A before
for d in "${DEVS[@]}"; do before[$d]=$(rows "$d"); done
sig 9 "${PID[rec-a]}"; wait "${PID[rec-a]}" 2>/dev/null || true; PID[rec-a]=0
t_kill=$(now_ns)
taken_over() {
  local d
  for d in sh-dev-2 sh-dev-3; do
    [[ $(sql "SELECT count(*) FROM sample_blocks WHERE session_ref=$(sref $d) AND t_first_utc_ns > $t_kill") -gt 0 ]] || return 1
  done
}
wait_for 15 taken_over || die "rec-b did not take over sh-dev-2 and sh-dev-3 ($(tail -3 "$LOGS/rec-b.log"))"
echo "measured: rec-b's blocks of rec-a's devices seen $(( ($(now_ns) - t_kill) / 1000000 )) ms after the kill (psql polls, slow under load)"
# The hand-over as stored: the hole in sample time between rec-a's last
# stored sample and rec-b's first (the gap's before and after stamps). No
# hole at all is the best case, not a failure: rec-a was killed just after
# a commit and rec-b claimed the device before its next batch arrived (seen
# under --repeat); step 3 then checks that nothing is missing.
for d in sh-dev-2 sh-dev-3; do
  span=$(sql "SELECT (after_utc_ns - before_utc_ns) / 1000000 FROM gaps WHERE session_ref=$(sref $d) ORDER BY first_missing DESC LIMIT 1")
  if [[ -z "$span" ]]; then
    echo "measured: $d: no gap at the hand-over (nothing lost; accounted in step 3)"
    continue
  fi
  [[ "$span" =~ ^[0-9]+$ ]] || { fail "$d: the hand-over gap's span is not a number: $span"; continue; }
  echo "measured: $d not stored for $span ms of sample time at the hand-over"
  # Bound: a membership refresh (0.5 s) + a commit (50 ms) + the DDS path; 3 s on this loaded machine.
  (( span <= 3000 )) && ok "$d: hand-over gap within 3 s ($span ms)" || fail "$d: hand-over gap of $span ms"
done
bad_state=""
for _ in 1 2 3; do  # the clinic's view after the hand-over (each look is a rehab-console call)
  s=$(recording_states)
  [[ "$s" == *not_recorded* ]] && bad_state=$s
  sleep 0.5
done
[[ -z "$bad_state" ]] && ok "the clinic never flagged a device not recorded ($(recording_states))" ||
  fail "the clinic flagged: $bad_state"
all_recorded && ok "every device recorded after the hand-over" || fail "recording states: $(recording_states)"
for d in "${DEVS[@]}"; do
  rows_above "$d" "${before[$d]}" && ok "$d still stored ($(rows "$d") > ${before[$d]})" || fail "$d: no new samples"
done
wait_for 5 eval '[[ "$(held rec-b)" == 3 ]]' && ok "rec-b holds all 3 devices" || fail "rec-b holds $(held rec-b)"

# ------------------------------------------------------------ 3. stop and account
echo "# 3. stop the sessions, SIGTERM rec-b, check every session"
sleep 2
ended() { [[ $(sql "SELECT count(*) FROM sessions WHERE site_id='shared' AND device_id='$1' AND ended_utc_ns IS NOT NULL") == 1 ]]; }
# rehab-cmd waits for the device's acknowledgement; on a loaded machine it may
# time out although the device stopped: the stored end decides, up to 3 tries.
for d in "${DEVS[@]}"; do
  for try in 1 2 3; do
    "$bin/rehab-cmd" --device-id "$d" --issuer sh stop >>"$LOGS/cmd.log" 2>&1 || echo "# stop on $d: try $try not acknowledged"
    wait_for 10 ended "$d" && break
  done
  ended "$d" && ok "$d: session ended in the store" || fail "$d: the session did not end in the store"
done
sleep 2
running() { local st; st=$(awk '{print $3}' "/proc/$1/stat" 2>/dev/null || echo gone); [[ "$st" != Z && "$st" != gone ]]; }
sig TERM "${PID[rec-b]}"
for _ in $(seq 1 150); do running "${PID[rec-b]}" || break; sleep 0.1; done
if running "${PID[rec-b]}"; then fail "rec-b did not stop within 15 s of SIGTERM"; sig 9 "${PID[rec-b]}"; fi
rc=0; wait "${PID[rec-b]}" || rc=$?; PID[rec-b]=0
expect_eq "rec-b exits 0 on SIGTERM" "$rc" 0
for d in "${DEVS[@]}"; do
  ref=$(sref "$d")
  expect_eq "$d: one session row" "$(sql "SELECT count(*) FROM sessions WHERE site_id='shared' AND device_id='$d'")" 1
  read -r rec lost gaps first last < <(sql "SELECT samples_recorded, samples_lost, gaps, first_sequence, last_sequence FROM sessions WHERE id=$ref" | tr '|' ' ')
  stored=$(rows "$d")
  expect_eq "$d: stored samples = samples_recorded" "$stored" "$rec"
  expect_eq "$d: stored + lost = the sequence range $first..$last" "$((rec + lost))" "$((last - first + 1))"
  overlaps=$(sql "SELECT count(*) FROM (SELECT first_seq, lag(last_seq) OVER (ORDER BY first_seq) AS prev FROM sample_blocks WHERE session_ref=$ref) x WHERE first_seq <= prev")
  expect_eq "$d: no sample stored twice (overlapping blocks)" "$overlaps" 0
  if [[ ${OWNER[$d]} == rec-a ]]; then
    # A hand-over loses what arrived between rec-a's last commit and rec-b's
    # claim, or nothing; either way the loss is a gap and no gap is silent.
    expect_eq "$d: the hand-over's loss is all in gaps (lost $lost, gaps $gaps)" \
      "$(sql "SELECT coalesce(sum(count), 0) FROM gaps WHERE session_ref=$ref")" "$lost"
    (( lost > 0 )) || echo "measured: $d: nothing lost at the hand-over"
    expect_gt "$d: a recorder_resumed event naming rec-b" \
      "$(sql "SELECT count(*) FROM events WHERE session_ref=$ref AND kind=1001 AND detail LIKE '%taken over by recorder rec-b%'")" 0
    echo "measured: $d lost $lost samples in $gaps gap(s) at the hand-over ($(sql "SELECT string_agg(count::text || ' from ' || first_missing, ', ') FROM gaps WHERE session_ref=$ref"))"
  else
    expect_eq "$d (rec-b's own): no gap" "$gaps" 0
  fi
done
expect_eq "no recorder is a member any more" "$(sql "SELECT count(*) FROM recorder_members WHERE site_id='shared' AND member_id='rec-b'")" 0
