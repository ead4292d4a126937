#!/usr/bin/env bash
# "Security disabled by mistake": a participant or service that must be
# secure refuses to start rather than run open. Arguments: NAME=BINARY pairs
# of the services built in this tree (rehab-recorder, rehab-clinic, ...).
source "$(dirname "$0")/lib.sh"
tmp=$(mktemp -d -t rehab-refuse.XXXXXX)
refuses() {  # refuses WHAT PATTERN ENV... -- COMMAND...
  local what=$1 pattern=$2; shift 2
  local envs=()
  while [[ $1 != -- ]]; do envs+=("$1"); shift; done
  shift
  local out rc=0
  out=$(env "${envs[@]}" timeout 30 "$@" 2>&1) || rc=$?
  if [[ $rc -ne 0 && $rc -ne 124 && "$out" == *"$pattern"* ]]; then ok "$what: refused (exit $rc)"
  else fail "$what: expected a refusal naming '$pattern', got exit $rc: $(tail -c 300 <<<"$out")"; fi
}
P=("$PROBE" --pub rehab/device_state@device/dev-1 --duration 2)
refuses "secure profile without security files" "required by profile 'rehab_local_secure'" X=1 -- "${P[@]}" --profile rehab_local_secure
refuses "secure LAN profile without security files" "required by profile 'rehab_lan_secure'" X=1 -- "${P[@]}" --profile rehab_lan_secure
refuses "secure WAN profile without security files" "required by profile 'rehab_wan_secure'" X=1 -- "${P[@]}" --profile rehab_wan_secure
refuses "REHAB_DDS_REQUIRE_SECURITY=1 on an open profile" "required by REHAB_DDS_REQUIRE_SECURITY" REHAB_DDS_REQUIRE_SECURITY=1 -- "${P[@]}" --profile rehab_local
refuses "a bad REHAB_DDS_REQUIRE_SECURITY value" "REHAB_DDS_REQUIRE_SECURITY must be" REHAB_DDS_REQUIRE_SECURITY=maybe -- "${P[@]}"
mkdir -p "$tmp/nokey" && cp "$M/device-dev-1"/* "$tmp/nokey/" && rm "$tmp/nokey/key.pem"
refuses "a bundle without its private key" "private key not readable" REHAB_DDS_SECURITY_DIR="$tmp/nokey" -- "${P[@]}" --profile rehab_local_secure
refuses "a bundle without its private key, even on an open profile" "private key not readable" REHAB_DDS_SECURITY_DIR="$tmp/nokey" -- "${P[@]}" --profile rehab_local
refuses "one security file configured, the others missing" "these files are not" REHAB_DDS_CERTIFICATE="$M/device-dev-1/cert.pem" -- "${P[@]}" --profile rehab_local
refuses "a Fast DDS build that would ignore security" "does not enforce it" REHAB_DDS_TEST_ASSUME_NO_SECURITY=1 -- "${P[@]}" --profile rehab_local_secure --security-dir "$M/device-dev-1"
# positive control: the same bundle starts
out=$("$PROBE" --profile rehab_local_secure --security-dir "$M/device-dev-1" --pub rehab/device_state@device/dev-1 --duration 0.2 2>&1) &&
  [[ "$out" == *"secure=1"* ]] && ok "the complete bundle starts a secure participant" || fail "the complete bundle did not start: $out"
out=$(REHAB_DDS_SECURITY_DIR="$M/device-dev-1" "$PROBE" --profile rehab_local --pub rehab/device_state@device/dev-1 --duration 0.2 2>&1) &&
  [[ "$out" == *"secure=1"* ]] && ok "a configured bundle secures even an open profile" || fail "REHAB_DDS_SECURITY_DIR ignored: $out"

# WAN configuration errors are named, never defaulted
W=("$PROBE" --duration 0.2)
refuses "a discovery-client profile without a server" "names no server" X=1 -- "${W[@]}" --profile rehab_wan
refuses "a bad GUID prefix" "is not 12 hex bytes" REHAB_DISCOVERY_SERVER=44.53@127.0.0.1:11811 -- "${W[@]}" --profile rehab_wan
refuses "a server without port" "needs a port" REHAB_DISCOVERY_SERVER=127.0.0.1 -- "${W[@]}" --profile rehab_wan
refuses "an unresolvable server" "cannot resolve" REHAB_DISCOVERY_SERVER=no-such-host.invalid:11811 -- "${W[@]}" --profile rehab_wan
refuses "a TCP peer without port" "needs a port" REHAB_DDS_PEERS=127.0.0.1 -- "${W[@]}" --profile rehab_wan_secure --security-dir "$M/device-dev-1"
refuses "a TCP port on a profile without TCP" "has no TCPv4 transport" REHAB_DDS_TCP_PORT=11899 -- "${W[@]}" --profile rehab_local

for spec in "$@"; do
  name=${spec%%=*} bin=${spec#*=}
  case $name in
    rehab-recorder) args=(--db "$tmp/recorder.db") ;;
    rehab-clinic) args=(--db "$tmp/clinic.db" --port 0) ;;
    rehab-display) args=(--device-id dev-1 --port 0 --ws-port 0) ;;
    rehab-bridge) args=(--device-id dev-1 --port 0) ;;
    rehab-device) args=(--model spindle --device-id dev-1 --state-dir "$tmp" --rt none --duration-s 10) ;;
    *) args=() ;;  # a service without a case here starts with no arguments
  esac
  refuses "$name with REHAB_DDS_REQUIRE_SECURITY=1 and no bundle" "DDS-Security is required" REHAB_DDS_REQUIRE_SECURITY=1 -- "$bin" "${args[@]}"
done
rm -rf "$tmp"
finish
