#!/usr/bin/env bash
# kill -9 of each service in turn during a session. One
# network namespace (the test's own), profile rehab_local, SQLite stores and
# the device's state directory in a temporary directory; rehab-clinic,
# rehab-recorder, rehab-calibrate serve, rehab-device (simulated SPINDLE)
# and rehab-calibrate mocap-sim as run-demo starts them. A prescribed session
# (one passive block, 60 s, stopped explicitly) runs while:
#   1. the recorder is killed and restarted on the same database: it
#      continues the same session row (recorder_resumed event), loses at most
#      the 200 ms before the kill, marks the outage as a gap, the file passes
#      PRAGMA integrity_check and rows + lost = the device's sequence range;
#      while it is down the clinic flags the running session "not_recorded"
#      (the recorder's progress reports stopped), and "recorded" once the
#      restarted recorder stores again;
#   2. the clinic is killed: by design the device trips clinic_link_lost
#      (heartbeat deadline 1 s) and holds in a protective stop with the
#      session paused, not ended; state keeps flowing to the recorder. The
#      clinic restarted on the same database still has the patient, the
#      assignment, the prescription (accepted), the login session, and
#      publishes the prescription again; REARM + RESUME continue the session;
#   3. rehab-calibrate serve is killed in the middle of a capture (it
#      persists nothing; the request dies with it, the device's excitation
#      block ends on its own duration); restarted, it answers a new request
#      (version numbering continues from the device's DeviceInfo), and the
#      device applies it (persisted in --state-dir);
#   4. a second session runs and the device is killed: recorder and clinic
#      keep running, the clinic shows the device offline; restarted with the
#      same --id and --state-dir it comes up idle (not moving, no session),
#      with the persisted calibration version, gets its prescription again
#      from the clinic; the recorder logs the sequence reset, and no stored
#      row is lost.
# After each step every service not killed is checked alive (kill -0).
#   test_kill9.sh BIN_DIR     (inside deploy/netns-exec, as root)
# Optional: REHAB_CAL_REQUEST=path of rehab-cal-request (default BIN_DIR/rehab-cal-request).
bin=${1:?usage: test_kill9.sh BIN_DIR}
# lib.sh wants the probe and a PKI path (this test uses no security).
: "${PROBE:=$bin/rehab-dds-probe}"
: "${PKI:=unused}"
export PROBE PKI
source "$(dirname "$0")/lib.sh"
root=$(cd "$(dirname "$0")/../.." && pwd)
export REHAB_DDS_PROFILES="$root/deploy/dds/rehab_profiles.xml"
calreq=${REHAB_CAL_REQUEST:-$bin/rehab-cal-request}
T0=$(date +%s%N)
now_ns() { date +%s%N; }
elapsed() { echo "$(( ($(now_ns) - T0) / 1000000000 ))s"; }
step() { echo "# [$(elapsed)] $*"; }
die() { fail "$*"; finish; }

D=$LOGS/data; mkdir -p "$D/device"
DEV=k9-dev PAT=P-K9 S1=k9-session-1 S2=k9-session-2
pw=$D/pw; head -c 18 /dev/urandom | base64 >"$pw"; chmod 600 "$pw"
export REHAB_SERVER=http://127.0.0.1:18472 REHAB_USER=k9-therapist REHAB_CONSOLE_TOKEN_FILE=$D/token
export REHAB_DATA_DIR=$D

# Services: started here directly (so $! is the service itself), logs appended across restarts.
declare -A PID
start_clinic() {
  "$bin/rehab-clinic" --db "$D/clinic.db" --port 18472 --bootstrap-admin "$REHAB_USER" \
    --bootstrap-password-file "$pw" >>"$LOGS/clinic.log" 2>&1 &
  PID[clinic]=$!
}
start_recorder() { "$bin/rehab-recorder" --db "$D/site.db" >>"$LOGS/recorder.log" 2>&1 & PID[recorder]=$!; }
start_calibrate() { "$bin/rehab-calibrate" serve >>"$LOGS/calibrate.log" 2>&1 & PID[calibrate]=$!; }
start_device() {
  "$bin/rehab-device" --model spindle --hardware sim --device-id $DEV --state-dir "$D/device" --rt try --seed 9 \
    >>"$LOGS/device.log" 2>&1 &
  PID[device]=$!
  echo "${PID[device]}" >"$D/device.pid"
}
# Fast DDS 2.9.1's writer / flow-controller deadlock (docs/deployment.md,
# known limits) can stall the device's DDS publisher thread after the
# clinic's restart; its watchdog then stops the device. When the device says
# so, its threads' stacks are taken with gdb (it exits 5 s later) into
# device-stall-stacks.txt.
stall_watch() {
  local taken=0
  while sleep 0.2; do
    if ((taken == 0)) && grep -q "DDS side stalled" "$LOGS/device.log" 2>/dev/null; then
      taken=1
      if command -v gdb >/dev/null; then
        gdb -p "$(cat "$D/device.pid")" -batch -ex "thread apply all bt" >"$LOGS/device-stall-stacks.txt" 2>&1
      else echo "gdb not installed: no stacks" >"$LOGS/device-stall-stacks.txt"; fi
    fi
  done
}
# kill -0, and not a zombie waiting to be reaped.
running() {
  [[ "$1" =~ ^[1-9][0-9]*$ && -e /proc/$1 ]] && kill -0 "$1" 2>/dev/null &&
    [[ "$(awk '{print $3}' "/proc/$1/stat" 2>/dev/null)" != Z ]]
}
sig() { [[ "$2" =~ ^[1-9][0-9]*$ ]] && kill "-$1" "$2" 2>/dev/null || true; }  # never kill 0 (the process group)
# Every service but the ones named is running.
others_alive() {
  local n up=() bad=()
  for n in clinic recorder calibrate device; do
    [[ " $* " == *" $n "* ]] && continue
    if running "${PID[$n]:-0}"; then up+=("$n"); else bad+=("$n"); fi
  done
  if ((${#bad[@]})); then fail "not running any more: ${bad[*]} (logs in $LOGS)"; else ok "still running: ${up[*]}"; fi
  # A live process is not enough: the device must still publish (see docs/deployment.md: a Fast DDS
  # 2.9.1 deadlock can leave rehab-device running with its DDS threads stuck).
  if [[ " $* " != *" device "* ]] && running "${PID[device]:-0}"; then
    local q1 q2
    read -r _ _ q1 < <(state); q2=$(seq_after "$q1")
    [[ "$q1" =~ ^[0-9]+$ && "$q2" =~ ^[0-9]+$ ]] && (( q2 > q1 )) && ok "rehab-device still publishes state ($q1 -> $q2)" ||
      fail "rehab-device runs but publishes no state ($q1 -> $q2): DDS stack stuck? (logs in $LOGS)"
  fi
}
kill9() {  # kill9 NAME: SIGKILL and reap, record the time
  running "${PID[$1]}" || die "$1 was no longer running before its kill -9 (log $LOGS/$1.log)"
  sig 9 "${PID[$1]}"
  wait "${PID[$1]}" 2>/dev/null || true
  KILLED_NS=$(now_ns)
  PID[$1]=0
}
stop_services() {
  local n
  for n in device calibrate recorder clinic; do sig TERM "${PID[$n]:-0}"; done
  sig TERM "${MOCAP:-0}"
}
# At exit: SIGTERM, 15 s, then SIGKILL (a service stuck in its DDS stack would hang the test).
on_exit() {
  local n end=$(( $(date +%s) + 15 ))
  stop_services
  for n in device calibrate recorder clinic; do
    while running "${PID[$n]:-0}" && (( $(date +%s) < end )); do sleep 0.1; done
    running "${PID[$n]:-0}" && { echo "# $n did not stop within 15 s of SIGTERM: SIGKILL"; sig 9 "${PID[$n]}"; }
  done
  sig 9 "${MOCAP:-0}"
  sig 9 "${STALL_WATCH:-0}"
  if [[ -s "$LOGS/device-stall-stacks.txt" ]]; then
    echo "note: Fast DDS 2.9.1 defect - the device's DDS side stalled; its stacks at the stall: $LOGS/device-stall-stacks.txt"
    echo "note: the publisher thread's frames:"
    awk '/^Thread /{if (b ~ /publisher_loop/) print b; b=$0; next} {b=b "\n" $0} END{if (b ~ /publisher_loop/) print b}' \
      "$LOGS/device-stall-stacks.txt" | head -40 || true
  fi
  cleanup
}
trap on_exit EXIT

console() { "$bin/rehab-console" --password-file "$pw" "$@"; }
health() { curl -fs "$REHAB_SERVER/api/health" -o /dev/null 2>/dev/null; }
q() { sqlite3 -readonly -cmd ".timeout 5000" "$1" "$2"; }
site() { q "$D/site.db" "$1"; }
sref() { site "SELECT id FROM sessions WHERE device_id='$DEV' AND session_id='$1'"; }
# Stored samples: in blocks (sample_blocks, one per commit, merged per 2000), and rows of older databases.
stored_in() { echo "((SELECT count(*) FROM state_samples WHERE session_ref $1) + (SELECT coalesce(sum(samples),0) FROM sample_blocks WHERE session_ref $1))"; }
rows() { site "SELECT $(stored_in "=(SELECT id FROM sessions WHERE device_id='$DEV' AND session_id='$1')")"; }
integrity() { q "$1" "PRAGMA integrity_check" 2>&1 | tr '\n' ' ' | sed 's/ $//'; }
# "mode safety sequence": from the clinic's live view while it runs (no DDS participant per
# look: each rehab-cmd wait-state is a DeviceState reader that comes and goes), else from
# the device itself (rehab-cmd wait-state).
state() {
  if running "${PID[clinic]:-0}" && health; then
    local f
    read -r -a f < <(clinic_dev)
    echo "${f[5]:--} ${f[6]:--} ${f[7]:--}"
    return
  fi
  "$bin/rehab-cmd" --device-id $DEV wait-state --timeout-s 5 2>/dev/null |
    python3 -c 'import json,sys; s=json.loads(sys.stdin.read()); print(s["mode"], s["safety"], s["sequence_number"])' 2>/dev/null ||
    echo "- - -"
}
# The sequence number state() shows once it passes $1, polled for up to 3 s
# (the clinic's view advances with the device's DeviceStatus, every 500 ms),
# else the last one read.
seq_after() {
  local q end=$(( $(date +%s) + 3 ))
  while :; do
    read -r _ _ q < <(state)
    [[ "$q" =~ ^[0-9]+$ && "$1" =~ ^[0-9]+$ ]] && (( q > $1 )) && break
    (( $(date +%s) < end )) || break
    sleep 0.2
  done
  echo "$q"
}
# The clinic's view of whether the device's session reaches the site
# database ("recorded", "not_recorded", "pending", "idle", "offline").
recording_of() {
  local f
  read -r -a f < <(clinic_dev)
  echo "${f[8]:--}"
}
recording_is() { [[ "$(recording_of)" == "$1" ]]; }
# The clinic's view of the device:
#   "online calibration_version assigned_patient live_session started_utc_ns mode safety sequence recording"
# (mode and safety as the idl numbers: idle 0, hold 1, passive 2, protective stop 7; ok 0, protective stop 2).
clinic_dev() {
  console --json devices list 2>/dev/null | python3 -c '
import json, sys
j = json.loads(sys.stdin.read() or "{}")
ds = j.get("devices", []) if isinstance(j, dict) else j
for d in ds:
    if d.get("id") == sys.argv[1]:
        live = d.get("live") or {}
        rep = d.get("report") or {}
        modes = ["idle", "hold", "passive_trajectory", "cooperative_spring", "admittance", "assist_as_needed",
                 "rom_assessment", "protective_stop"]
        safeties = ["ok", "warning", "protective_stop", "emergency_stop", "fault"]
        m = live.get("mode"); sf = live.get("safety")
        print(str(d.get("online")).lower(), d.get("calibration_version", "-"), d.get("assigned_patient_id") or "-",
              live.get("session_id") or "-", rep.get("started_utc_ns", "-"),
              modes.index(m) if m in modes else "-", safeties.index(sf) if sf in safeties else "-",
              live.get("sequence", "-"), (d.get("recording") or {}).get("state", "-"))
        break
else:
    print("- - - - - - - - -")' $DEV 2>/dev/null || echo "- - - - - - - - -"
}
wait_for() {  # wait_for TIMEOUT_S CMD...: until CMD succeeds
  local end=$(( $(date +%s) + $1 )); shift
  until "$@"; do (( $(date +%s) < end )) || return 1; sleep 0.2; done
}
rows_above() { (( $(rows "$1") > $2 )); }
log_since() { tail -n +$(( $2 + 1 )) "$LOGS/$1.log"; }
loglines() { wc -l <"$LOGS/$1.log"; }

# ------------------------------------------------------------ 1. the platform and a session
step "1. start clinic, recorder, calibrate serve, device (sim SPINDLE), mocap-sim; prescribe; start a session"
for b in rehab-clinic rehab-recorder rehab-calibrate rehab-device rehab-console rehab-cmd rehab-dds-probe; do
  [[ -x "$bin/$b" ]] || die "missing $bin/$b"
done
command -v sqlite3 >/dev/null || die "sqlite3 is not installed"
start_clinic; start_recorder; start_calibrate; start_device
stall_watch & STALL_WATCH=$!
"$bin/rehab-calibrate" mocap-sim --device-id $DEV --offsets 1.5,-2,2.5 --noise-deg 0.1 --frame-deg 2,-1,4 \
  --dropout 0.02 --seed 3 >"$LOGS/mocap.log" 2>&1 & MOCAP=$!
wait_for 20 health || die "rehab-clinic did not come up"
"$bin/rehab-cmd" --device-id $DEV wait-state --timeout-s 20 >/dev/null || die "no state from $DEV"
console login >/dev/null || die "login failed"
known() { console --json devices list 2>/dev/null | grep -q "\"$DEV\""; }
wait_for 30 known || die "the clinic did not discover $DEV"
console patients add --id $PAT >/dev/null || die "patients add failed"
console assign --patient $PAT --device-id $DEV >/dev/null || die "assign failed"
cat >"$D/plan.toml" <<'PLAN'
plan_format = 1
model = "spindle"
notes = "kill -9 test: one long passive block"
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
duration_s = 60
rest_s = 0
PLAN
console prescribe --patient $PAT --device-id $DEV --file "$D/plan.toml" >/dev/null || die "prescribe failed"
accepted() { console --json prescriptions list 2>/dev/null | grep -qE '"delivery": ?"accepted"'; }
wait_for 30 accepted || die "the device did not accept the prescription"
ok "$DEV accepted the prescription"
k9cmd() { "$bin/rehab-cmd" --device-id $DEV --issuer k9 "$@"; }
start_session k9cmd --session-id $S1 >/dev/null || die "start failed"
wait_for 15 rows_above $S1 200 || die "the recorder stores no samples of $S1"
read -r mode safety _ < <(state)
expect_eq "session $S1 runs (mode passive_trajectory=2, safety ok=0)" "$mode $safety" "2 0"
ok "the recorder stores $S1 ($(rows $S1) samples so far)"
wait_for 5 recording_is recorded && ok "the clinic sees $S1 recorded (the recorder's progress reports)" ||
  fail "the clinic's recording state of $DEV is $(recording_of), not recorded"

# ------------------------------------------------------------ 2. recorder
step "2. kill -9 rehab-recorder mid-session"
kill9 recorder
t_kill=$KILLED_NS
expect_eq "site.db after the kill: integrity_check" "$(integrity "$D/site.db")" "ok"
read -r last_seq last_t < <(site "SELECT max(last_seq), max(t_last_utc_ns) FROM sample_blocks WHERE session_ref=$(sref $S1)" | tr '|' ' ')
rows_killed=$(rows $S1)
lost_tail_ms=$(( (t_kill - last_t) / 1000000 ))
echo "measured: last stored sample $lost_tail_ms ms before the kill (seq $last_seq, $rows_killed rows)"
(( lost_tail_ms <= 200 )) && ok "at most 200 ms of samples not yet committed at the kill ($lost_tail_ms ms)" ||
  fail "the last committed sample is $lost_tail_ms ms older than the kill (limit 200 ms)"
others_alive recorder
read -r m1 _ q1 < <(state); q2=$(seq_after "$q1"); read -r m2 _ _ < <(state)
[[ "$m2" == 2 && "$q2" =~ ^[0-9]+$ && "$q1" =~ ^[0-9]+$ ]] && (( q2 > q1 )) &&
  ok "the device keeps publishing state and moving (seq $q1 -> $q2, mode $m2)" || fail "device state: $m1/$q1 then $m2/$q2"
curl -fsS "$REHAB_SERVER/api/health" -o /dev/null && ok "the clinic API answers" || fail "the clinic API does not answer"
read -r online _ < <(clinic_dev)
expect_eq "the clinic sees the device online" "$online" "true"
# The session runs on with no recorder: the clinic flags it within its
# 10 s window (recording_stale_after), and clears the flag once stored again.
wait_for 20 recording_is not_recorded &&
  ok "the clinic flags $S1 not recorded ($(( ($(now_ns) - t_kill) / 1000000 )) ms after the kill)" ||
  fail "the clinic does not flag $S1 (recording state $(recording_of))"
start_recorder
t_restart=$(now_ns)
wait_for 20 rows_above $S1 $((rows_killed + 100)) || fail "the restarted recorder stores nothing more of $S1"
echo "measured: recorder down $(( (t_restart - t_kill) / 1000000 )) ms; storing again $(( ($(now_ns) - t_restart) / 1000000 )) ms after the restart"
wait_for 10 recording_is recorded && ok "the clinic sees $S1 recorded again after the restart" ||
  fail "the clinic's recording state stays $(recording_of) after the restart"
expect_eq "one session row for $S1 (continued, not duplicated)" "$(site "SELECT count(*) FROM sessions WHERE session_id='$S1'")" "1"
ref1=$(sref $S1)
resumed=$(site "SELECT count(*) FROM events WHERE session_ref=$ref1 AND kind=1001")
expect_gt "a recorder_resumed event in $S1" "$resumed" 0
gap=$(site "SELECT first_missing, count, before_utc_ns FROM gaps WHERE session_ref=$ref1 AND first_missing=$((last_seq + 1))" | tr '|' ' ')
if [[ -n "$gap" ]]; then
  read -r g_first g_count g_before <<<"$gap"
  [[ "$g_before" == "$last_t" ]] || echo "note: the gap's before_utc_ns is $g_before, the last sample before it was at $last_t"
  # The restarted recorder's first block starts with the first sample after the gap.
  t_after=$(site "SELECT min(t_first_utc_ns) FROM sample_blocks WHERE session_ref=$ref1 AND first_seq >= $((g_first + g_count))")
  outage_ms=$(( (${t_after:-0} - last_t) / 1000000 ))
  ok "the outage is a gap: $g_count samples from seq $g_first (first sample after it ${outage_ms} ms after the last before)"
  # State at a nominal 100 Hz (a loaded machine publishes a little less): the gap is the hole
  # in time, never more than it holds; the exact account is the sequence check after step 3.
  expect_eq "gap within the outage at 100 Hz (90-100 % of $((outage_ms / 10)))" \
    "$(( g_count * 10 >= outage_ms * 9 / 10 - 20 && g_count <= outage_ms / 10 + 1 ))" 1
else
  fail "no gap starting at seq $((last_seq + 1)): $(site "SELECT first_missing, count FROM gaps WHERE session_ref=$ref1")"
fi
expect_eq "site.db after the restart: integrity_check" "$(integrity "$D/site.db")" "ok"
others_alive

# ------------------------------------------------------------ 3. clinic
step "3. kill -9 rehab-clinic mid-session"
tok=$(awk '{print $NF}' "$D/token")
n_dev=$(loglines device)
rows3=$(rows $S1)
kill9 clinic
others_alive clinic
expect_eq "clinic.db after the kill: integrity_check" "$(integrity "$D/clinic.db")" "ok"
tripped=""
for _ in $(seq 1 60); do
  tripped=$(log_since device $n_dev | grep -m1 "fault clinic_link_lost raised" || true)
  [[ -n "$tripped" ]] && break
  sleep 0.1
done
trip_ms=$(( ($(now_ns) - KILLED_NS) / 1000000 ))
[[ -n "$tripped" ]] && ok "by design the device trips clinic_link_lost without the clinic's heartbeat (seen ${trip_ms} ms after the kill; deadline 1 s)" ||
  fail "no clinic_link_lost within 6 s of the clinic's death"
read -r mode safety q1 < <(state)
expect_eq "the device holds in protective stop (mode 7, safety 2)" "$mode $safety" "7 2"
sleep 0.5
read -r _ _ q2 < <(state)
[[ "$q1" =~ ^[0-9]+$ && "$q2" =~ ^[0-9]+$ ]] && (( q2 > q1 )) && ok "device state still flows ($q1 -> $q2)" || fail "device state stopped: $q1 -> $q2"
wait_for 5 rows_above $S1 $((rows3 + 100)) && ok "the recorder keeps storing $S1 without the clinic" || fail "the recorder stopped storing $S1"
t_clinic_kill=$KILLED_NS
paused() { (( $(site "SELECT count(*) FROM events WHERE session_ref=$ref1 AND kind=6 AND t_utc_ns > $t_clinic_kill") > 0 )); }
wait_for 5 paused && ok "the session is paused (PAUSE event stored), not ended" || fail "no PAUSE event of $S1 after the clinic's death"
expect_eq "$S1 still open in the recorder" "$(site "SELECT end_reason FROM sessions WHERE id=$ref1")" "0"
sleep 1
start_clinic
t_restart=$(now_ns)
wait_for 20 health || die "the restarted clinic does not answer"
echo "measured: clinic answering $(( ($(now_ns) - t_restart) / 1000000 )) ms after its restart"
curl -fsS -H "Authorization: Bearer $tok" "$REHAB_SERVER/api/me" -o /dev/null &&
  ok "the therapist's login session survived the restart (token accepted)" || fail "the login token was lost"
console --json patients list 2>/dev/null | grep -q "\"$PAT\"" && ok "patient $PAT still there" || fail "patient $PAT lost"
accepted && ok "the prescription is still there and accepted" || fail "prescription or its delivery state lost: $(console prescriptions list 2>&1)"
read -r online _ assigned _ < <(clinic_dev)
expect_eq "device $DEV still assigned to $PAT" "$assigned" "$PAT"
is_online() { read -r o _ < <(clinic_dev); [[ "$o" == true ]]; }
wait_for 10 is_online && ok "the restarted clinic sees the device online" || fail "the restarted clinic does not see $DEV online"
"$PROBE" --profile rehab_local --sub rehab/prescription@device/$DEV --print-keys --until-samples 1 --timeout 15 >"$LOGS/probe-rx.log" 2>&1 || true
grep -q "sample rehab/prescription key=$DEV" "$LOGS/probe-rx.log" &&
  ok "the restarted clinic publishes the prescription again (a new reader gets it)" ||
  fail "no prescription for $DEV on the topic after the clinic restart: $(tail -3 "$LOGS/probe-rx.log")"
read -r mode safety _ < <(state)
expect_eq "the device stays stopped after the clinic returns, until re-arm" "$safety" "2"
"$bin/rehab-cmd" --device-id $DEV --issuer k9 rearm >/dev/null || fail "rearm not sent"
rearmed() { read -r m s _ < <(state); [[ "$s" == 0 ]]; }
wait_for 5 rearmed && ok "REARM clears the stop (the session stays paused)" || fail "REARM did not clear the stop"
"$bin/rehab-cmd" --device-id $DEV --issuer k9 resume >/dev/null || fail "resume not sent"
resumed_mode() { read -r m s _ < <(state); [[ "$m $s" == "2 0" ]]; }
wait_for 5 resumed_mode && ok "RESUME continues the passive block" || fail "RESUME did not restart the block: $(state)"
read -r _ _ _ live_sid _ < <(clinic_dev)
expect_eq "the device is still in $S1" "$live_sid" "$S1"
others_alive
# End session 1 (the calibration's excitation needs the device out of a session).
sleep 1
"$bin/rehab-cmd" --device-id $DEV --issuer k9 stop >/dev/null || fail "stop not sent"
stopped() { [[ "$(site "SELECT end_reason FROM sessions WHERE id=$ref1")" == 1 ]]; }
wait_for 10 stopped && ok "$S1 ends as stopped in the recorder" || fail "$S1 not stopped: end_reason $(site "SELECT end_reason FROM sessions WHERE id=$ref1")"
sleep 1.5  # the recorder's late-sample grace
read -r s1_rows s1_lost s1_first s1_last s1_rec < <(site "SELECT $(stored_in "=$ref1"), samples_lost, first_sequence, last_sequence, samples_recorded FROM sessions WHERE id=$ref1" | tr '|' ' ')
# Gaps inside first..last (a leading gap before the first sample lies outside).
s1_gapsum=$(site "SELECT coalesce(sum(count),0) FROM gaps WHERE session_ref=$ref1 AND first_missing > $s1_first")
expect_eq "$S1: stored rows = samples_recorded" "$s1_rows" "$s1_rec"
expect_eq "$S1: rows + gaps cover the sequence range $s1_first..$s1_last (nothing silent)" \
  "$((s1_rows + s1_gapsum))" "$((s1_last - s1_first + 1))"
echo "measured: $S1 stored $s1_rows samples, lost $s1_lost in $(site "SELECT gaps FROM sessions WHERE id=$ref1") gap(s)"

# ------------------------------------------------------------ 4. calibration service
step "4. kill -9 rehab-calibrate serve in the middle of a capture"
if [[ -x "$calreq" ]]; then
  n_cal=$(loglines calibrate)
  "$calreq" --device-id $DEV --request-id k9-cal-1 --capture-s 10 --excitation --no-wait --timeout-s 15 >/dev/null ||
    fail "request k9-cal-1 not sent"
  capturing() { log_since calibrate $n_cal | grep -q "request k9-cal-1"; }
  wait_for 10 capturing || fail "serve did not take request k9-cal-1"
  sleep 2
  read -r mode _ < <(state)
  expect_eq "the device runs the excitation (mode 2) when serve dies" "$mode" "2"
  kill9 calibrate
  others_alive calibrate
else
  echo "# (no $calreq: serve is killed idle, and only its restart is checked)"
  kill9 calibrate
  others_alive calibrate
fi
sleep 0.5
n_cal=$(loglines calibrate)
start_calibrate
serving() { log_since calibrate $n_cal | grep -q "waiting for calibration requests"; }
wait_for 10 serving && ok "serve restarted (it persists nothing: results, versions and applied offsets are the device's)" ||
  fail "serve did not come back: $(log_since calibrate $n_cal | tail -3)"
if [[ -x "$calreq" ]]; then
  # The killed serve's excitation block runs on to its end (the device keeps
  # its last command): wait until it has. The new capture then starts from
  # wherever that block left the handle; killed in its second phase (the
  # screwdriver's turns, +-60 deg about Z'), the ladle's approach back takes
  # 2-3 s of the first phase, and 10 s (5 per phase) left too little cone
  # (1.1 and 3.7 deg about base X, refused, in 2 runs at load 10), so the
  # capture is rehab-console calibrate's default 20 s.
  not_moving() { read -r mode _ < <(state); [[ "$mode" != 2 ]]; }
  wait_for 15 not_moving || fail "the killed serve's excitation still runs 15 s later: $(state)"
  res=$("$calreq" --device-id $DEV --request-id k9-cal-2 --capture-s 20 --excitation --timeout-s 45 2>&1) || true
  echo "result: $res"
  read -r st ver < <(python3 -c 'import json,sys
try:
    j=json.loads(sys.argv[1]); print(j["status"], j["version"])
except Exception:
    print("- -")' "$res")
  expect_eq "the restarted serve answers a new request (succeeded, version 1)" "$st $ver" "succeeded 1"
  log_since calibrate $n_cal | grep -q "k9-cal-1" && fail "the request of the killed serve came back" ||
    ok "the request in flight died with serve (volatile: the requester retries)"
  "$bin/rehab-cmd" --device-id $DEV --issuer k9 accept-calibration --version 1 >/dev/null || fail "accept not sent"
  cal1() { read -r _ c _ < <(clinic_dev); [[ "$c" == 1 ]]; }
  wait_for 10 cal1 && ok "the device applied calibration version 1 (DeviceInfo)" || fail "calibration version 1 not applied: $(clinic_dev)"
  last_line=$(tail -1 "$D/device/calibration-$DEV.txt" 2>/dev/null || true)
  [[ "$last_line" == "1 "* ]] && ok "calibration 1 persisted in the device's --state-dir" || fail "calibration file: '$last_line'"
fi
others_alive

# ------------------------------------------------------------ 5. device
step "5. kill -9 rehab-device mid-session"
# The capture ends in HOLD; start the second session.
start_session k9cmd --session-id $S2 >/dev/null || fail "start $S2 not started"
wait_for 15 rows_above $S2 200 || die "the recorder stores no samples of $S2"
ref2=$(sref $S2)
read -r _ _ _ _ started0 _ < <(clinic_dev)
counts() {
  site "SELECT $(stored_in "IS NOT NULL"), (SELECT count(*) FROM sessions), (SELECT count(*) FROM events),
    (SELECT count(*) FROM faults), (SELECT count(*) FROM gaps), (SELECT count(*) FROM prescriptions),
    (SELECT count(*) FROM commands), $(stored_in "=$ref1")" | tr '|' ' '
}
n_dev=$(loglines device)
kill9 device
t_kill=$KILLED_NS
sleep 0.5
read -r c_samples c_sessions c_events c_faults c_gaps c_rx c_cmd c_s1 < <(counts)
s2_rows=$(rows $S2)
others_alive device
curl -fsS "$REHAB_SERVER/api/health" -o /dev/null && ok "the clinic API answers" || fail "the clinic API does not answer"
offline() { read -r o _ < <(clinic_dev); [[ "$o" == false ]]; }
wait_for 8 offline && ok "the clinic shows $DEV offline" || fail "the clinic still shows $DEV online"
expect_eq "the recorder stored no more of $S2 (and lost nothing)" "$(rows $S2)" "$s2_rows"
expect_eq "site.db after the device's death: integrity_check" "$(integrity "$D/site.db")" "ok"
start_device
"$bin/rehab-cmd" --device-id $DEV wait-state --timeout-s 20 >/dev/null || die "the restarted device publishes no state"
cal_now() { read -r o c _ s st _ < <(clinic_dev); [[ "$o" == true && "$st" != "$started0" ]]; }
wait_for 10 cal_now || fail "the clinic did not see the restarted device"
sleep 0.3
# Not moving and in no session: idle and safe (mode 0, safety 0) for 4 s. A
# restarted device with a persisted calibration used to trip
# joint_velocity_limit about 3 s after start: the simulated patient chased the
# cursor, offset from the true pose by the calibration (fixed; unit test
# Calibration.StartupCalibrationIdleStaysStillForSeconds).
idle_ok=1
for _ in 1 2 3 4 5 6 7 8; do
  read -r mode safety _ < <(state)
  [[ "$mode $safety" == "0 0" ]] || idle_ok=0
  sleep 0.5
done
((idle_ok)) && ok "the restarted device stays idle and safe for 4 s (mode 0, safety 0)" ||
  fail "after the restart: mode $mode safety $safety; $(log_since device $n_dev | grep -o 'fault .* raised.*' | tr '\n' ';')"
read -r online calv _ live_sid _ < <(clinic_dev)
if [[ -x "$calreq" ]]; then
  expect_eq "the restarted device reports its persisted calibration (version)" "$calv" "1"
fi
expect_eq "the restarted device is in no session" "$live_sid" "-"
# The killed session never gets a STOP: the recorder closes it, aborted (2),
# at its last sample once the restarted device's numbering begins again.
s2_closed() { [[ "$(site "SELECT end_reason FROM sessions WHERE device_id='$DEV' AND session_id='$S2'")" == 2 ]]; }
wait_for 10 s2_closed && ok "the recorder closed the killed device's session $S2 (aborted)" ||
  fail "session $S2 is still open in the recorder (end_reason $(site "SELECT end_reason FROM sessions WHERE session_id='$S2'"))"
redelivered() { log_since device $n_dev | grep -q "prescription .* accepted"; }
wait_for 10 redelivered && ok "the clinic re-delivered the prescription; the device accepted it again" ||
  fail "no prescription accepted after the restart"
accepted && ok "the clinic still shows the prescription accepted" || fail "prescription delivery state after the device restart"
reset() { [[ "$(site "SELECT count(*) FROM events WHERE device_id='$DEV' AND kind=1000 AND t_utc_ns > $t_kill")" -gt 0 ]]; }
wait_for 10 reset && ok "the recorder logged the device's sequence reset (recorder_sequence_reset)" ||
  fail "no recorder_sequence_reset event after the device restart"
read -r n_samples n_sessions n_events n_faults n_gaps n_rx n_cmd n_s1 < <(counts)
expect_eq "$S1 rows unchanged" "$n_s1" "$c_s1"
expect_eq "$S2 rows unchanged" "$(rows $S2)" "$s2_rows"
lost=""
for pair in "samples $n_samples $c_samples" "sessions $n_sessions $c_sessions" "events $n_events $c_events" \
  "faults $n_faults $c_faults" "gaps $n_gaps $c_gaps" "prescriptions $n_rx $c_rx" "commands $n_cmd $c_cmd"; do
  read -r name now before <<<"$pair"
  (( now >= before )) || lost+=" $name($before->$now)"
done
[[ -z "$lost" ]] && ok "no stored row lost (samples $c_samples->$n_samples, events $c_events->$n_events, faults $c_faults->$n_faults)" ||
  fail "rows lost:$lost"
s2_end=$(site "SELECT end_reason FROM sessions WHERE id=$ref2")
echo "note: $S2 end_reason $s2_end in the recorder (0 = open: the killed device never sent STOP/ABORT and the restarted one does not know the session)"
others_alive

# ------------------------------------------------------------ clean stop
step "stop every service with SIGTERM"
stop_services
bad=""
end=$(( $(date +%s) + 30 ))
for n in device calibrate recorder clinic; do
  while running "${PID[$n]}" && (( $(date +%s) < end )); do sleep 0.1; done
  running "${PID[$n]}" && { sig 9 "${PID[$n]}"; bad+=" $n(no exit within 30 s of SIGTERM)"; }
  rc=0; wait "${PID[$n]}" || rc=$?
  ((rc == 0)) || bad+=" $n($rc)"
  PID[$n]=0
done
[[ -z "$bad" ]] && ok "every restarted service stops cleanly (exit 0)" || fail "unclean exits:$bad"
expect_eq "site.db at the end: integrity_check" "$(integrity "$D/site.db")" "ok"
expect_eq "clinic.db at the end: integrity_check" "$(integrity "$D/clinic.db")" "ok"
echo "measured: whole test $(elapsed)"
finish
