# Helpers of the deployment tests (sourced). Needs PROBE (rehab-dds-probe)
# and PKI (make_test_pki.sh output) in the environment; runs inside
# deploy/netns-exec (a private network namespace).
set -euo pipefail
: "${PROBE:?PROBE must name rehab-dds-probe}"
: "${PKI:?PKI must name the test PKI (make_test_pki.sh)}"
[[ "${REHAB_IN_NETNS:-}" == 1 ]] || { echo "run inside deploy/netns-exec" >&2; exit 1; }
unset REHAB_DDS_SECURITY_DIR REHAB_DDS_REQUIRE_SECURITY REHAB_DISCOVERY_SERVER REHAB_DDS_PEERS REHAB_DDS_TCP_PORT \
  REHAB_DDS_PROFILE REHAB_DDS_IDENTITY_CA REHAB_DDS_CERTIFICATE REHAB_DDS_PRIVATE_KEY REHAB_DDS_PERMISSIONS_CA \
  REHAB_DDS_GOVERNANCE REHAB_DDS_PERMISSIONS ROS_DISCOVERY_SERVER
M="$PKI/main/identities" F="$PKI/foreign/identities" BAD="$PKI/bad"
LOGS=$(mktemp -d -t rehab-deploy-test.XXXXXX)
failures=0
pids=()
# Namespaces a test creates ("clinic", "home"), each held open by an anchor
# process: at exit every process inside them is killed, including the
# services started through nsenter (whose $! is only a subshell).
ns_anchors=()
kill_namespace() {
  local ns p
  ns=$(readlink "/proc/$1/ns/net" 2>/dev/null) || return 0
  for p in /proc/[0-9]*; do
    [[ "$(readlink "$p/ns/net" 2>/dev/null)" == "$ns" ]] && kill -9 "${p#/proc/}" 2>/dev/null
  done
  return 0
}
cleanup() {
  local p
  # Namespaces first: killing an anchor (it is in pids too) ends its namespace's name.
  for p in "${ns_anchors[@]}"; do kill_namespace "$p"; done
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap cleanup EXIT
ok() { echo "ok   - $*"; }
fail() { echo "FAIL - $*"; failures=$((failures + 1)); }
# Run the probe in the background: bg NAME ARGS...; its log is $LOGS/NAME.log.
bg() { local n=$1; shift; "$PROBE" "$@" >"$LOGS/$n.log" 2>&1 & pids+=($!); }
log() { sed 's/\x1b\[[0-9;]*m//g' "$LOGS/$1.log"; }
# Fields of the probe's summary line: summary_count NAME KIND:TOPIC -> samples (pub: written)
summary_count() { log "$1" | awk -v k="$2" '$2=="summary"{for(i=3;i<=NF;i++){split($i,a,"=");if(a[1]==k){split(a[2],b,"/");print b[1]}}}'; }
# Highest match count an endpoint ever had: max_matched NAME KIND TOPIC
max_matched() { log "$1" | awk -v k="$2" -v t="$3" 'BEGIN{m=0}$2=="matched"&&$3==k&&$4==t{split($5,a,"=");if(a[2]>m)m=a[2]}END{print m}'; }
first_time() { log "$1" | awk -v e="$2" '$2==e{print $1; exit}'; }
expect_eq() { if [[ "$2" == "$3" ]]; then ok "$1 ($2)"; else fail "$1: expected $3, got $2"; fi; }
expect_gt() { if (( $2 > $3 )); then ok "$1 ($2)"; else fail "$1: expected > $3, got $2"; fi; }
# Bounded stop of services started in the background (SIGTERM to all at
# once, then up to LIMIT_S for each): stop_services LIMIT_S NAME=PID...
# A service still running then is killed and fails the test; each exit
# status lands in stopped_rc[NAME]. (kill -0 cannot tell: an exited child
# stays a zombie until waited, hence /proc/PID/stat.)
declare -A stopped_rc=()
stop_services() {
  local limit=$1 np name pid end state rc; shift
  for np in "$@"; do kill -TERM "${np#*=}" 2>/dev/null || true; done
  end=$(( $(date +%s) + limit ))
  for np in "$@"; do
    name=${np%%=*} pid=${np#*=}
    while :; do
      state=$(awk '{print $3}' "/proc/$pid/stat" 2>/dev/null || echo gone)
      [[ "$state" == Z || "$state" == gone ]] && break
      (( $(date +%s) >= end )) && break
      sleep 0.1
    done
    if [[ "$state" != Z && "$state" != gone ]]; then
      kill -9 "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true
      fail "$name did not stop within $limit s of SIGTERM (killed)"; stopped_rc[$name]=killed; continue
    fi
    rc=0; wait "$pid" 2>/dev/null || rc=$?
    stopped_rc[$name]=$rc
  done
}
# Logs stay bounded (Fast DDS's log is rate limited, device/dds/fastdds_log.hpp):
# expect_small_logs MAX_BYTES NAME...
expect_small_logs() {
  local max=$1 n size; shift
  for n in "$@"; do
    size=$(stat -c %s "$LOGS/$n.log" 2>/dev/null || echo 0)
    ((size <= max)) && ok "$n.log stays bounded ($size bytes)" || fail "$n.log grew to $size bytes (> $max)"
  done
}
finish() {
  if ((failures)); then echo "$failures check(s) failed; logs in $LOGS"; exit 1; fi
  rm -rf "$LOGS"; echo "all checks passed"
}
