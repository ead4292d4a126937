#!/usr/bin/env bash
# Link cut between home and clinic during an exercise, over a veth
# pair between two network namespaces, "clinic" (10.77.1.1: rehab-clinic,
# rehab-recorder) and "home" (10.77.1.2, its own /dev/shm: rehab-device on the
# simulated SPINDLE), profile rehab_lan (UDP, multicast discovery):
#   1. a prescribed session runs; the link is cut (ip link set down);
#   2. the device trips clinic_link_lost and goes to a protective stop; the
#      detection delay after the heartbeat deadline is measured (the stop to
#      rest is bounded separately: Safety.ProtectiveStopReachesRestWithin50msOnSpindle);
#   3. the link returns: the device stays stopped until REARM from the clinic;
#   4. the recorder marked the gap; the clinic sees the device again and its
#      prescription still accepted.
#   test_link_cut.sh BIN_DIR
source "$(dirname "$0")/lib.sh"
bin=$1
root=$(cd "$(dirname "$0")/../.." && pwd)
export REHAB_DDS_PROFILES="$root/deploy/dds/rehab_profiles.xml"
now_ms() { date +%s%3N; }

unshare --net sleep 600 & CL=$!; pids+=($CL)
unshare --net --mount --propagation private sh -c 'mount -t tmpfs rehab-home-shm /dev/shm && exec sleep 600' & HO=$!; pids+=($HO)
ns_anchors=($CL $HO)
sleep 0.3
ip link add rehab-lc type veth peer name rehab-lh
ip link set rehab-lc netns $CL
ip link set rehab-lh netns $HO
clinic() { nsenter --net=/proc/$CL/ns/net "$@"; }
home() { nsenter --net=/proc/$HO/ns/net --mount=/proc/$HO/ns/mnt "$@"; }
for ns in clinic home; do
  dev=rehab-lc; addr=10.77.1.1; [[ $ns == home ]] && { dev=rehab-lh; addr=10.77.1.2; }
  $ns ip link set lo up
  $ns ip addr add $addr/24 dev $dev
  $ns ip link set $dev multicast on
  $ns ip link set $dev up
  $ns ip route add 224.0.0.0/4 dev $dev
done
ok "veth link home (10.77.1.2) - clinic (10.77.1.1)"

D=$LOGS/data; mkdir -p $D/device
pw=$D/pw; head -c 18 /dev/urandom | base64 >$pw; chmod 600 $pw
export REHAB_SERVER=http://127.0.0.1:18471 REHAB_USER=lc-therapist REHAB_CONSOLE_TOKEN_FILE=$D/token
nsenter --net=/proc/$CL/ns/net "$bin/rehab-clinic" --db $D/clinic.db --port 18471 --dds-profile rehab_lan \
  --bootstrap-admin $REHAB_USER --bootstrap-password-file $pw >$LOGS/clinic.log 2>&1 & pids+=($!)
nsenter --net=/proc/$CL/ns/net "$bin/rehab-recorder" --db $D/site.db --dds-profile rehab_lan >$LOGS/recorder.log 2>&1 & pids+=($!)
nsenter --net=/proc/$HO/ns/net --mount=/proc/$HO/ns/mnt "$bin/rehab-device" --model spindle --hardware sim --device-id lc-dev --dds-profile rehab_lan \
  --state-dir $D/device --rt try --seed 3 >$LOGS/device.log 2>&1 & DEV=$!; pids+=($DEV)
console() { clinic "$bin/rehab-console" --password-file $pw "$@"; }
for _ in $(seq 1 100); do clinic curl -fsS $REHAB_SERVER/api/health >/dev/null 2>&1 && break; sleep 0.2; done
console login >/dev/null
for _ in $(seq 1 150); do console --json devices list 2>/dev/null | grep -q '"lc-dev"' && break; sleep 0.2; done
console patients add --id P-LC >/dev/null
console prescribe --patient P-LC --device-id lc-dev --file "$root/tests/deploy/plans/pitcher-10.toml" >/dev/null
acked=0
for _ in $(seq 1 150); do console --json prescriptions list 2>/dev/null | grep -qE '"delivery": ?"accepted"' && { acked=1; break; }; sleep 0.2; done
((acked)) && ok "the home device accepted the prescription over the link" || { fail "no acknowledgement"; finish; }

state() { home "$bin/rehab-cmd" --device-id lc-dev wait-state --timeout-s 5 2>/dev/null | python3 -c 'import json,sys; s=json.loads(sys.stdin.read()); print(s["mode"], s["safety"])'; }
lccmd() { clinic "$bin/rehab-cmd" --dds-profile rehab_lan --device-id lc-dev --issuer clinic "$@"; }
start_session lccmd >/dev/null || fail "start not started"
sleep 3
read -r mode safety < <(state)
expect_eq "the session runs (mode passive_trajectory=2, safety ok=0)" "$mode $safety" "2 0"

echo "# cut the link"
t_cut=$(now_ms)
home ip link set rehab-lh down
tripped=""
for _ in $(seq 1 100); do
  tripped=$(grep -m1 "fault clinic_link_lost raised" $LOGS/device.log || true)
  [[ -n "$tripped" ]] && break
  sleep 0.05
done
t_trip=$(now_ms)
if [[ -n "$tripped" ]]; then
  # "measured X, limit Y": time since the last heartbeat when the fault tripped, and the deadline.
  read -r meas lim < <(sed -E 's/.*measured ([0-9.]+), limit ([0-9.]+).*/\1 \2/' <<<"$tripped")
  late_ms=$(python3 -c "print(round(($meas - $lim) * 1000, 1))")
  echo "measured: clinic_link_lost tripped $late_ms ms after the ${lim} s heartbeat deadline (log seen $((t_trip - t_cut)) ms after the cut)"
  python3 -c "import sys; sys.exit(0 if $meas - $lim < 0.1 else 1)" && ok "protective stop within 100 ms of the deadline ($late_ms ms)" ||
    fail "protective stop $late_ms ms after the deadline (target < 100 ms)"
else
  fail "no clinic_link_lost within 5 s of the cut"
fi
read -r mode safety < <(state)
expect_eq "the device holds in protective stop (mode 7, safety 2)" "$mode $safety" "7 2"

# Longer than the state writer's history (256 samples, 2.56 s at 100 Hz):
# reliability cannot refill the outage, so the recorder must see a gap.
sleep 3
echo "# the link returns"
home ip link set rehab-lh up
home ip route add 224.0.0.0/4 dev rehab-lh 2>/dev/null || true
sleep 4
read -r mode safety < <(state)
expect_eq "still stopped after the link returns, until re-arm" "$safety" "2"
# A re-arm is refused while the device does not hear the clinic again (the
# fault's cause must clear first); on a loaded machine the heartbeat can take
# longer than the 4 s above to come back, so re-arm again as an operator
# would, every 5 s for up to 30 s.
rearmed=0
for _attempt in $(seq 1 6); do
  clinic "$bin/rehab-cmd" --dds-profile rehab_lan --device-id lc-dev --issuer clinic rearm >/dev/null
  for _ in $(seq 1 20); do read -r mode safety < <(state); [[ "$safety" == 0 ]] && { rearmed=1; break; }; sleep 0.25; done
  ((rearmed)) && break
done
((rearmed)) && ok "REARM from the clinic over the restored link clears the stop" || fail "REARM did not clear the stop (safety $safety)"

console --json devices list >$D/devices.json 2>/dev/null || true
grep -q '"online": *true' $D/devices.json && ok "the clinic sees the device online again" || fail "the clinic does not see the device online: $(cat $D/devices.json)"
console --json prescriptions list 2>/dev/null | grep -qE '"delivery": ?"accepted"' && ok "the prescription is still accepted" || fail "prescription delivery state lost"

# Stop the services cleanly (SIGTERM: pids 2.. are the services themselves,
# nsenter execs them; each must be gone within 20 s), then read what the
# recorder stored.
stop_services 20 clinic=${pids[2]} recorder=${pids[3]} device=${pids[4]}
for n in clinic recorder device; do
  rc=${stopped_rc[$n]}
  if [[ "$rc" == 0 ]]; then ok "$n stopped cleanly on SIGTERM"
  elif [[ "$rc" != killed ]]; then fail "$n exited with status $rc on SIGTERM"
  fi
done
sid=$("$bin/rehab-review" sessions --db $D/site.db --json --device-id lc-dev | python3 -c 'import json,sys
s=json.loads(sys.stdin.read()); s=s.get("sessions", s) if isinstance(s, dict) else s; print(s[-1]["session_id"] if s else "")')
show=$("$bin/rehab-review" show "$sid" --db $D/site.db 2>&1 || true)
gaps=$(sed -nE 's/.*lost ([0-9]+) in ([0-9]+) gap.*/\2/p' <<<"$show" | head -1)
lost=$(sed -nE 's/.*lost ([0-9]+) in ([0-9]+) gap.*/\1/p' <<<"$show" | head -1)
expect_gt "the recorder marked the gap of the cut (lost ${lost:-?} samples)" "${gaps:-0}" 0
finish
