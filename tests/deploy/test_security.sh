#!/usr/bin/env bash
# DDS-Security of the deployment (docs/deployment.md), inside a private
# network namespace. Every negative check runs beside a positive control in
# the same run, so a library that ignored security would fail the test.
source "$(dirname "$0")/lib.sh"
S="--profile rehab_local_secure"

echo "# 1. who receives and who injects"
T=7
bg clinic $S --security-dir $M/clinic --pub rehab/prescription@device/dev-1 --sub 'rehab/device_state@device/*' --duration $T
bg dev1 $S --security-dir $M/device-dev-1 --sub rehab/prescription@device/dev-1 --sub rehab/command@device/dev-1 --pub rehab/device_state@device/dev-1 --duration $T
bg dev2 $S --security-dir $M/device-dev-2 --sub rehab/prescription@device/dev-2 --duration $T
bg open --profile rehab_local --sub rehab/prescription@device/dev-1 --duration $T
bg openinj --profile rehab_local --pub rehab/device_state@device/dev-1 --pub rehab/command@device/dev-1 --duration $T
bg foreign $S --security-dir $F/device-dev-1 --sub rehab/prescription@device/dev-1 --pub rehab/device_state@device/dev-1 --duration $T
bg fclinic $S --security-dir $F/clinic --pub rehab/prescription@device/dev-1 --pub rehab/command@device/dev-1 --duration $T
bg forged $S --security-dir $BAD/forged-permissions --pub rehab/prescription@device/dev-1 --pub rehab/command@device/dev-1 --duration $T
wait
expect_gt "device dev-1 receives the clinic's prescriptions" "$(summary_count dev1 sub:rehab/prescription)" 20
expect_gt "the clinic receives dev-1's state" "$(summary_count clinic sub:rehab/device_state)" 20
expect_eq "dev-1's prescription reader matched only the clinic (no open, foreign or forged writer)" "$(max_matched dev1 sub rehab/prescription)" 1
expect_eq "the clinic's state reader matched only dev-1" "$(max_matched clinic sub rehab/device_state)" 1
expect_eq "the clinic's prescription writer matched only dev-1 (not dev-2, not the open or foreign reader)" "$(max_matched clinic pub rehab/prescription)" 1
expect_eq "device dev-2 reads nothing addressed to dev-1" "$(summary_count dev2 sub:rehab/prescription)" 0
expect_eq "a participant without security receives nothing" "$(summary_count open sub:rehab/prescription)" 0
expect_eq "a participant without security matches nothing" "$(max_matched open sub rehab/prescription)" 0
expect_eq "a participant without security injects nothing (state, commands)" "$(max_matched openinj pub rehab/device_state)$(max_matched openinj pub rehab/command)" 00
expect_eq "dev-1's command reader matched no open, foreign or forged writer" "$(max_matched dev1 sub rehab/command)" 0
expect_eq "a participant certified by a foreign CA receives nothing from us (only its own foreign peer)" "$(max_matched foreign sub rehab/prescription)" 1
expect_eq "a foreign-CA device matches none of our readers" "$(max_matched foreign pub rehab/device_state)" 0
expect_eq "a stolen device identity with forged (foreign-signed) permissions matches nothing" "$(max_matched forged pub rehab/prescription)" 0

echo "# 2. least privilege of a device, the recorder and the calibration service"
refused() {  # refused WHAT IDENTITY-DIR PROBE-ARGS...
  local what=$1 dir=$2; shift 2
  local out rc=0
  out=$("$PROBE" $S --security-dir "$dir" "$@" --duration 0.1 2>&1) || rc=$?
  if [[ $rc -eq 4 && "$out" == *"refused by this identity's DDS-Security permissions"* ]]; then ok "$what: refused"
  else fail "$what: expected refusal (exit 4), got exit $rc: $(tail -c 300 <<<"$out")"; fi
}
allowed() {
  local what=$1 dir=$2; shift 2
  local out rc=0
  out=$("$PROBE" $S --security-dir "$dir" "$@" --duration 0.1 2>&1) || rc=$?
  if [[ $rc -eq 0 ]]; then ok "$what: allowed"; else fail "$what: expected success, got exit $rc: $(tail -c 300 <<<"$out")"; fi
}
D1=$M/device-dev-1
allowed "dev-1 publishes its own state" $D1 --pub rehab/device_state@device/dev-1
refused "dev-1 publishes dev-2's state" $D1 --pub rehab/device_state@device/dev-2
refused "dev-1 publishes state in partition *" $D1 --pub 'rehab/device_state@*'
refused "dev-1 publishes state in partition device/*" $D1 --pub 'rehab/device_state@device/*'
refused "dev-1 publishes state in partition device/dev-?" $D1 --pub 'rehab/device_state@device/dev-?'
refused "dev-1 publishes state in the default partition" $D1 --pub rehab/device_state
refused "dev-1 publishes state in its own and dev-2's partition" $D1 --pub rehab/device_state@device/dev-1,device/dev-2
refused "dev-1 publishes a prescription (own partition)" $D1 --pub rehab/prescription@device/dev-1
refused "dev-1 publishes a command" $D1 --pub rehab/command@device/dev-1
allowed "dev-1 reads its own prescriptions and commands" $D1 --sub rehab/prescription@device/dev-1 --sub rehab/command@device/dev-1
refused "dev-1 reads dev-2's prescriptions" $D1 --sub rehab/prescription@device/dev-2
refused "dev-1 reads every device's prescriptions" $D1 --sub 'rehab/prescription@device/*'
refused "dev-1 reads device state" $D1 --sub rehab/device_state@device/dev-1
allowed "the recorder reads every device" $M/recorder --sub 'rehab/device_state@device/*' --sub 'rehab/prescription@device/*' --sub 'rehab/command@device/*'
refused "the recorder publishes state" $M/recorder --pub rehab/device_state@device/dev-1
refused "the recorder publishes a prescription" $M/recorder --pub rehab/prescription@device/dev-1
refused "the recorder publishes a command" $M/recorder --pub rehab/command@device/dev-1
refused "the recorder publishes a heartbeat" $M/recorder --pub rehab/heartbeat@clinic
allowed "the Foxglove bridge reads every device's state" $M/bridge --sub 'rehab/device_state@device/*'
if [[ -n "${BRIDGE:-}" ]]; then  # rehab-bridge itself: its three readers in device/* (it exits only on a signal)
  out=$(REHAB_DDS_SECURITY_DIR=$M/bridge timeout 5 "$BRIDGE" --port 0 --dds-profile rehab_local_secure 2>&1) || true
  [[ "$out" == *'"ready":true'* ]] && ok "rehab-bridge starts with the bridge identity (state, faults, events of device/*)" ||
    fail "rehab-bridge did not start with the bridge identity: $(tail -c 300 <<<"$out")"
  out=$(REHAB_DDS_SECURITY_DIR=$M/recorder timeout 5 "$BRIDGE" --port 0 --dds-profile rehab_local_secure 2>&1) || true
  [[ "$out" == *'"ready":true'* ]] && ok "rehab-bridge starts with the recorder identity too (it reads everything)" ||
    fail "rehab-bridge did not start with the recorder identity: $(tail -c 300 <<<"$out")"
  out=$(REHAB_DDS_SECURITY_DIR=$M/device-dev-1 timeout 5 "$BRIDGE" --port 0 --dds-profile rehab_local_secure 2>&1) && rc=0 || rc=$?
  [[ $rc -eq 1 && "$out" == *"permissions"* ]] && ok "rehab-bridge with a device identity: refused (exit 1)" ||
    fail "rehab-bridge with a device identity: expected a refusal, got exit $rc: $(tail -c 300 <<<"$out")"
fi
allowed "the Foxglove bridge reads one device (--device-id)" $M/bridge --sub rehab/device_state@device/dev-1
refused "the Foxglove bridge publishes a command" $M/bridge --pub rehab/command@device/dev-1
refused "the Foxglove bridge publishes state" $M/bridge --pub rehab/device_state@device/dev-1
refused "the Foxglove bridge reads prescriptions" $M/bridge --sub 'rehab/prescription@device/*'
allowed "the calibration service commands a device" $M/calibrate --pub rehab/command@device/dev-1
refused "the calibration service publishes a prescription" $M/calibrate --pub rehab/prescription@device/dev-1
allowed "the clinic publishes prescriptions and commands" $M/clinic --pub rehab/prescription@device/dev-2 --pub rehab/command@device/dev-2
refused "the clinic publishes device state" $M/clinic --pub rehab/device_state@device/dev-1
refused "the discovery identity publishes anything" $M/discovery --pub rehab/heartbeat@clinic
# The clinic link: only the clinic writes heartbeats, in "clinic"; the device reads them only there.
allowed "the clinic publishes its heartbeat" $M/clinic --pub rehab/heartbeat@clinic
allowed "dev-1 reads the clinic's heartbeat" $D1 --sub rehab/heartbeat@clinic
refused "dev-1 reads heartbeats in its own partition" $D1 --sub rehab/heartbeat@device/dev-1
refused "dev-1 publishes a heartbeat in clinic" $D1 --pub rehab/heartbeat@clinic
DISP=$M/display-dev-1
allowed "the display commands its device" $DISP --pub rehab/command@device/dev-1
refused "the display publishes a heartbeat in clinic" $DISP --pub rehab/heartbeat@clinic
refused "the display publishes a heartbeat in its device's partition" $DISP --pub rehab/heartbeat@device/dev-1
refused "the display commands another device" $DISP --pub rehab/command@device/dev-2

echo "# 3. a device's key in the sample does not cross partitions"
bg spoof $S --security-dir $D1 --pub rehab/device_state@device/dev-1 --id dev-2 --duration 5
bg watch2 $S --security-dir $M/clinic --sub rehab/device_state@device/dev-2 --duration 5
bg watch1 $S --security-dir $M/clinic --sub rehab/device_state@device/dev-1 --print-keys --duration 5
wait
expect_eq "a reader of dev-2's partition gets nothing from dev-1 claiming to be dev-2" "$(summary_count watch2 sub:rehab/device_state)" 0
expect_gt "the claim arrives only in dev-1's partition (the consumer drops key != partition)" "$(log watch1 | grep -c 'key=dev-2' || true)" 0

echo "# 4. tampered, forged-in-time and expired documents"
refused_identity() {  # refused_identity WHAT DIR [PATTERN]
  local out rc=0
  out=$("$PROBE" $S --security-dir "$2" --duration 0.1 2>&1) || rc=$?
  if [[ $rc -eq 3 && "$out" == *"DDS-Security refused this identity"*"${3:-}"* ]]; then ok "$1: refused"
  else fail "$1: expected the participant to be refused (exit 3), got exit $rc: $(tail -c 300 <<<"$out")"; fi
}
allowed "the untampered bundle of dev-1" $D1
refused_identity "permissions modified after signing (one byte)" $BAD/tampered-permissions
refused_identity "governance modified after signing" $BAD/tampered-governance
refused_identity "expired permissions (valid certificate)" $M/device-dev-3 "the permissions expired"
refused_identity "permissions not yet valid" $M/device-dev-4 "not valid before"
refused_identity "expired certificate" $M/device-dev-5
echo "# 5. on the wire: sample contents are encrypted"
# UDP-only copies of the local profiles (shared memory would keep the
# traffic off the wire), in a generated profiles file.
prof="$LOGS/profiles.xml"
src="$(dirname "$0")/../../deploy/dds/rehab_profiles.xml"
udp_profile() {  # udp_profile NAME EXTRA
  cat <<X
    <participant profile_name="$1">
      <rtps>
        <userTransports><transport_id>rehab_udp_loopback</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config><leaseDuration><sec>5</sec></leaseDuration><leaseAnnouncement><sec>1</sec></leaseAnnouncement></discovery_config>
          <initialPeersList><locator><udpv4><address>127.0.0.1</address></udpv4></locator></initialPeersList>
          <metatrafficUnicastLocatorList><locator><udpv4><address>127.0.0.1</address></udpv4></locator></metatrafficUnicastLocatorList>
        </builtin>
        $2
      </rtps>
    </participant>
X
}
{ sed -n '1,/<!-- ===== device service ===== -->/p' "$src" | sed '$d'
  udp_profile rehab_test_udp ""
  udp_profile rehab_test_udp_secure '<propertiesPolicy><properties><property><name>rehab.security</name><value>required</value></property></properties></propertiesPolicy>'
  sed -n '/<!-- ===== device service ===== -->/,$p' "$src"; } >"$prof"
wire() {  # wire NAME PROFILE CLINIC-ARGS -- DEVICE-ARGS: prints the sniffer's line
  local n=$1 profile=$2; shift 2
  local cargs=() dargs=()
  while [[ $1 != -- ]]; do cargs+=("$1"); shift; done; shift
  dargs=("$@")
  python3 "$(dirname "$0")/sniff.py" lo 5 RX-PLAINTEXT-7f3a >"$LOGS/$n-sniff.log" & local sp=$!
  sleep 0.3
  bg $n-c --profiles-file "$prof" --profile $profile "${cargs[@]}" --pub rehab/prescription@device/dev-1 --marker RX-PLAINTEXT-7f3a --duration 4.5
  bg $n-d --profiles-file "$prof" --profile $profile "${dargs[@]}" --sub rehab/prescription@device/dev-1 --duration 4
  wait $sp; wait
  cat "$LOGS/$n-sniff.log"
}
line=$(wire plain rehab_test_udp --)
m=$(sed 's/.*marker=//' <<<"$line")
expect_gt "control: without security the prescription text is visible on the wire ($line)" "$m" 0
line=$(wire secure rehab_test_udp_secure --security-dir $M/clinic -- --security-dir $D1)
expect_gt "the secure device received the prescriptions over UDP" "$(summary_count secure-d sub:rehab/prescription)" 10
expect_eq "with DDS-Security no frame carries the prescription text ($line)" "$(sed 's/.*marker=//' <<<"$line")" 0
finish
