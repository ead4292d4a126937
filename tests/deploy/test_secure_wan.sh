#!/usr/bin/env bash
# The real services over the secure WAN profile: rehab_wan_secure
# (TCP, unicast discovery to the clinic's ports, DDS-Security with the test
# PKI of make_test_pki.sh), two network namespaces joined by a veth pair:
#   clinic 10.77.3.1: rehab-clinic (TCP 11812), rehab-recorder (11813),
#                     rehab-calibrate serve (11814), rehab-cmd (11815, the
#                     operator's tool, clinic identity)
#   home   10.77.3.2 (own /dev/shm): rehab-device dev-1 (connects out)
# Checks: a prescription made through the clinic API reaches the device and
# is acknowledged; a session started from the clinic streams state that the
# recorder stores; the dev-2 identity cannot create a writer in device/dev-1,
# and what it writes into its own partition claiming to be dev-1 is dropped
# by the recorder and the clinic. (Fast DDS 2.9.1 has no secure Discovery
# Server, docs/deployment.md section 3: the secure WAN profile discovers by
# TCP peers, which is what runs here.)
#   test_secure_wan.sh BIN_DIR   (build/bin, or an installed root's usr/bin)
source "$(dirname "$0")/lib.sh"
bin=$(cd "$1" && pwd)  # absolute: nsenter --mount starts in the namespace's root
root=$(cd "$(dirname "$0")/../.." && pwd)
# The profiles beside the binaries (a build tree's copy, or the installed
# packages' in test_deploy_secure_wan_installed), else the source's.
export REHAB_DDS_PROFILES="$root/deploy/dds/rehab_profiles.xml"
[[ -f "$bin/../share/rehablink/rehab_profiles.xml" ]] && REHAB_DDS_PROFILES="$bin/../share/rehablink/rehab_profiles.xml"
for b in rehab-clinic rehab-recorder rehab-calibrate rehab-device rehab-console rehab-cmd rehab-review; do
  [[ -x "$bin/$b" ]] || { echo "missing $bin/$b (build it)"; exit 1; }
done

unshare --net sleep 300 & CL=$!; pids+=($CL)
unshare --net --mount --propagation private sh -c 'mount -t tmpfs rehab-home-shm /dev/shm && exec sleep 300' & HO=$!; pids+=($HO)
ns_anchors=($CL $HO)
sleep 0.3
ip link add rehab-sc type veth peer name rehab-sh
ip link set rehab-sc netns $CL
ip link set rehab-sh netns $HO
clinic() { nsenter --net=/proc/$CL/ns/net "$@"; }
home() { nsenter --net=/proc/$HO/ns/net --mount=/proc/$HO/ns/mnt "$@"; }
clinic ip link set lo up; clinic ip addr add 10.77.3.1/24 dev rehab-sc; clinic ip link set rehab-sc up
home ip link set lo up; home ip addr add 10.77.3.2/24 dev rehab-sh; home ip link set rehab-sh up
ok "veth link home (10.77.3.2) - clinic (10.77.3.1)"

C=10.77.3.1
clinic_peers="$C:11812;$C:11813;$C:11814"
# Listening participants name only those after them (clinic -> recorder ->
# calibrate), as docs/deployment.md section 3 says: two that dial each other
# at once lost Fast DDS 2.9.1's TCP framing in 7 of 8 runs here (fixed by
# patch 0005), and with 0005 a pair still stays deaf in about 1 round in 40
# (test_fastdds_tcp_mutual_dial; deploy/fastdds/README.md, "0005: status").
# ids BUNDLE TCP_PORT PEERS: a service's DDS environment (as env(1) arguments,
# so that nsenter execs the service itself and $! is its pid).
ids() { echo "REHAB_DDS_SECURITY_DIR=$1 REHAB_DDS_TCP_PORT=${2#0} REHAB_DDS_PEERS=$3"; }  # port 0: none (connects out)
in_clinic="nsenter --net=/proc/$CL/ns/net env"
in_home="nsenter --net=/proc/$HO/ns/net --mount=/proc/$HO/ns/mnt env"
D=$LOGS/data; mkdir -p $D/device
pw=$D/pw; head -c 18 /dev/urandom | base64 >$pw; chmod 600 $pw
export REHAB_SERVER=http://127.0.0.1:18472 REHAB_USER=sw-therapist REHAB_CONSOLE_TOKEN_FILE=$D/token
$in_clinic $(ids $M/clinic 11812 "$C:11813;$C:11814") "$bin/rehab-clinic" --db $D/clinic.db --port 18472 \
  --dds-profile rehab_wan_secure --bootstrap-admin $REHAB_USER --bootstrap-password-file $pw >$LOGS/clinic.log 2>&1 & pids+=($!); P_clinic=$!
$in_clinic $(ids $M/recorder 11813 "$C:11814") "$bin/rehab-recorder" --db $D/site.db \
  --dds-profile rehab_wan_secure --stats-s 0 --per-sample-state >$LOGS/recorder.log 2>&1 & pids+=($!); P_recorder=$!
$in_clinic $(ids $M/calibrate 11814 "") "$bin/rehab-calibrate" serve \
  --dds-profile rehab_wan_secure >$LOGS/calibrate.log 2>&1 & pids+=($!); P_calibrate=$!
# The device listens on no port (home connects out); 11815 is the clinic's operator tool.
$in_home $(ids $M/device-dev-1 0 "$clinic_peers;$C:11815") "$bin/rehab-device" --model spindle --hardware sim \
  --device-id dev-1 --dds-profile rehab_wan_secure --state-dir $D/device --rt none --seed 5 >$LOGS/device.log 2>&1 & pids+=($!); P_device=$!
cmd() { $in_clinic $(ids $M/clinic 11815 "$clinic_peers") "$bin/rehab-cmd" --dds-profile rehab_wan_secure \
  --device-id dev-1 --issuer sw-test --timeout-s 15 "$@"; }

console() { clinic "$bin/rehab-console" --password-file $pw "$@"; }
for _ in $(seq 1 100); do clinic curl -fsS $REHAB_SERVER/api/health >/dev/null 2>&1 && break; sleep 0.2; done
console login >/dev/null || { fail "console login"; finish; }
online=0
# 60 s: the device's first secure handshake with the clinic took over 30 s
# in one CI run.
for _ in $(seq 1 300); do console --json devices list 2>/dev/null | grep -q '"dev-1"' && { online=1; break; }; sleep 0.2; done
((online)) && ok "the clinic sees dev-1 (DeviceInfo over secure TCP)" || { fail "dev-1 never appeared at the clinic"; finish; }
console patients add --id P-SW >/dev/null
console prescribe --patient P-SW --device-id dev-1 --file "$root/tests/deploy/plans/pitcher-10.toml" >/dev/null || fail "prescribe refused"
acked=0
for _ in $(seq 1 150); do
  console --json prescriptions list 2>/dev/null | grep -qE '"delivery": ?"accepted"' && { acked=1; break; }
  sleep 0.2
done
((acked)) && ok "the prescription reached dev-1 and was acknowledged (accepted)" || fail "no acknowledgement of the prescription"
grep -q "prescription" $LOGS/device.log && ok "the device logged the prescription" || fail "the device log names no prescription"

# Key spoofing from a real device identity (dev-2), both ways. One spoofer
# writes per-sample rehab/device_state; the recorder reads it because of
# --per-sample-state above (by default it reads only device_state_batch,
# through the same take_from_devices check); rehab-calibrate reads it only
# from the device it captures, in that device's partition. Another
# writes rehab/device_status, the clinic's view of a device.
if home "$PROBE" --profile rehab_wan_secure --security-dir $M/device-dev-2 --peers "$clinic_peers" --name spoof-w \
  --pub rehab/device_state@device/dev-1 --duration 1 >$LOGS/spoof-other-partition.log 2>&1; then
  fail "dev-2 could create a writer in partition device/dev-1"
else
  grep -q "refused by this identity" $LOGS/spoof-other-partition.log &&
    ok "dev-2 cannot create a writer in device/dev-1 (refused by its permissions)" ||
    fail "dev-2's writer in device/dev-1 failed for another reason: $(tail -2 $LOGS/spoof-other-partition.log)"
fi
# Every clinic-side reader (the recorder of the state, the clinic of the
# status) must match its spoofer while it publishes: at least 15 s, and on
# until it matched, at most 25 s. Once, each. Debian's 2.9.1 sometimes never
# completed a secure TCP handshake, and the spoofers were started again as
# new participants up to three times; on the patched library (0012-0014,
# 0024) no retry was taken in 20 runs (10 of this test, 10 of its installed
# variant, 25 Dec 2026), so there is none.
spoofer() {  # spoofer TOPIC LOG
  home "$PROBE" --profile rehab_wan_secure --security-dir $M/device-dev-2 --peers "$clinic_peers" --name "$2" \
    --pub rehab/$1@device/dev-2 --id dev-1 --rate 20 --duration 15 --matched-at-least 1 --timeout 25 \
    >"$LOGS/$2.log" 2>&1
}
spoofer device_state spoof-key & spoof=$!; pids+=($spoof)
spoofer device_status spoof-status & spoof_st=$!; pids+=($spoof_st)

start_session cmd >/dev/null && ok "session started from the clinic (rehab-cmd, clinic identity)" || fail "start not started"
sleep 6
cmd stop >/dev/null || fail "stop not delivered"
wait $spoof 2>/dev/null || true
wait $spoof_st 2>/dev/null || true
expect_gt "the dev-2 state spoofer matched the recorder (so its samples did arrive)" \
  "$(max_matched spoof-key pub rehab/device_state)" 0
expect_gt "the dev-2 status spoofer matched the clinic (so its samples did arrive)" \
  "$(max_matched spoof-status pub rehab/device_status)" 0
sleep 2
grep -qE "dropped [0-9]+ device_state sample\(s\) whose device id is not their writer's partition" $LOGS/recorder.log &&
  ok "the recorder dropped dev-2's samples claiming dev-1" || fail "the recorder did not report dropping the spoofed samples"
grep -qE "dropped [0-9]+ device_(status|info) sample\(s\)" $LOGS/clinic.log &&
  ok "the clinic dropped dev-2's samples claiming dev-1" || fail "the clinic did not report dropping the spoofed samples"

# Stop the services cleanly (SIGTERM; nsenter execs them), then read what the recorder stored.
# Each must be gone within 20 s and exit 0: a participant's teardown is
# bounded (10 s) even if a TCP transport wedged (device/dds/fastdds_log.hpp),
# but since patch 0005 none should (a wedge exits 75, which fails here).
stop_services 20 clinic=$P_clinic recorder=$P_recorder calibrate=$P_calibrate device=$P_device
for n in clinic recorder calibrate device; do
  rc=${stopped_rc[$n]}
  if [[ "$rc" == 0 ]]; then ok "$n stopped cleanly on SIGTERM"
  elif [[ "$rc" != killed ]]; then fail "$n exited with status $rc on SIGTERM"
  fi
done
expect_small_logs 5000000 clinic recorder calibrate device
sessions=$("$bin/rehab-review" sessions --db $D/site.db --json --device-id dev-1 2>$LOGS/review.err || true)
sid=$(python3 -c 'import json,sys
s=json.loads(sys.argv[1] or "[]"); s=s.get("sessions", s) if isinstance(s, dict) else s; print(s[-1]["session_id"] if s else "")' "$sessions")
[[ -n "$sid" ]] && ok "the recorder stored dev-1's session $sid" || { fail "no session of dev-1 in the recorder's database"; finish; }
show=$("$bin/rehab-review" show "$sid" --db $D/site.db 2>&1 || true)
echo "$show" | head -12 | sed 's/^/# /'
python3 - "$D/site.db" "$sid" <<'PY' && ok "the session's state samples are stored under dev-1 only" || fail "no stored state for the session"
import sqlite3, sys
db = sqlite3.connect(sys.argv[1])
# Samples in blocks (sample_blocks: one per commit, merged per 2000 samples).
rows = db.execute("select s.device_id, coalesce(sum(x.samples), 0) from sessions s left join sample_blocks x "
                  "on x.session_ref = s.id where s.session_id = ? group by s.device_id", (sys.argv[2],)).fetchall()
devices = [r[0] for r in db.execute("select device_id from devices")]
print(f"# session {sys.argv[2]}: {rows}; devices known to the recorder: {devices}")
sys.exit(0 if len(rows) == 1 and rows[0][0] == "dev-1" and rows[0][1] > 100 and devices == ["dev-1"] else 1)
PY
finish
