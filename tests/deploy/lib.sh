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
# Start a session and wait until the device's state shows it:
# start_session RUNNER [start options]; RUNNER runs rehab-cmd with the
# device's options (a function or a command). A start the device refused
# because its control loop ran late ten cycles in a row (loop_overrun_streak:
# this machine is not real-time, and a loaded VM stalls for tens of ms) is
# re-armed and sent again, once, and said; any other refusal or no effect
# fails. rehab-cmd's output lands on stderr.
start_session() {
  local runner=$1 out rc=0
  shift
  out=$("$runner" start --wait "$@" 2>&1) || rc=$?
  if ((rc == 3)) && [[ "$out" == *loop_overrun_streak* ]]; then
    echo "# start refused after a late-cycle streak of the device's loop (not a real-time machine); re-armed, sent again: $out" >&2
    rc=0
    "$runner" rearm --wait >/dev/null 2>&1 && out=$("$runner" start --wait "$@" 2>&1) || rc=$?
  fi
  ((rc == 0)) || echo "$out" >&2
  return $rc
}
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

# ---- machines: network + mount namespaces that see an installed root -----------
# dpkg_root_install ROOT DEB...: the packages into a throw-away root, as
# test_packages.sh does (maintainer scripts chrootless with DPKG_ROOT: the
# account and the tmpfiles.d directories are made in ROOT). --force-depends:
# the root's dpkg database knows none of Debian's libraries (the host's are
# used); dependencies between our packages are checked by root_deps_ok.
dpkg_root_install() {
  local r=$1; shift
  rm -rf "$r"
  mkdir -p "$r/etc" "$r/var/lib/dpkg/info" "$r/var/lib/dpkg/updates" "$r/var/lib/dpkg/triggers"
  : >"$r/var/lib/dpkg/status"
  dpkg --root="$r" --force-script-chrootless --force-depends --log=/dev/null -i "$@" >"$r.dpkg.log" 2>&1
}
# root_deps_ok ROOT: every rehablink-* package an installed package depends on
# is installed in ROOT too (prints the missing ones).
root_deps_ok() {
  local missing
  missing=$(dpkg-query --admindir="$1/var/lib/dpkg" -W -f='${Package}: ${Depends}\n' |
    awk -v db="$1/var/lib/dpkg/status" 'BEGIN{while((getline l < db)>0) if(l ~ /^Package: /){split(l,a," "); have[a[2]]=1}}
      {n=split($0,d,/[,|]/); for(i=1;i<=n;i++) if(match(d[i],/rehablink-[a-z]+/)){p=substr(d[i],RSTART,RLENGTH); if(!(p in have)) print $1, "needs", p}}')
  [[ -z $missing ]] || { echo "$missing"; return 1; }
}
# start_machine PID_VAR ROOT HOSTS_LINES: a machine of its own (network and
# mount namespace, own /dev/shm) in which ROOT's installed files are at their
# real paths: ROOT/usr over /usr (read-only overlay), ROOT/etc/rehablink and
# ROOT/var/lib/rehablink bound to /etc/rehablink and /var/lib/rehablink, an
# /etc/hosts with HOSTS_LINES; everything else is this machine's. The anchor's
# pid goes into PID_VAR, pids and ns_anchors.
start_machine() {
  local -n _pid=$1
  local r=$2 layer
  layer=$(mktemp -d "$LOGS/layer.XXXX")
  mkdir -p "$layer/etc/rehablink" "$layer/varlib/rehablink"
  { cat /etc/hosts; printf '%s\n' "$3"; } >"$layer/etc/hosts"
  chmod -R a+rX "$layer"
  unshare --net --mount --propagation private sh -c '
    mount -t overlay rehab-usr -o "lowerdir=$1/usr:/usr" /usr &&
    mount -t overlay rehab-etc -o "lowerdir=$2/etc:/etc" /etc &&
    mount --bind "$1/etc/rehablink" /etc/rehablink &&
    mount -t overlay rehab-varlib -o "lowerdir=$2/varlib:/var/lib" /var/lib &&
    mount --bind "$1/var/lib/rehablink" /var/lib/rehablink &&
    mount -t tmpfs -o mode=1777 rehab-shm /dev/shm && exec sleep 600' sh "$r" "$layer" &
  _pid=$!; pids+=($!); ns_anchors+=($!)
}
# on PID CMD...: CMD inside machine PID (exec'd, so $! of `on ... &` is CMD's pid).
on() { local p=$1; shift; nsenter --net=/proc/$p/ns/net --mount=/proc/$p/ns/mnt -- "$@"; }
# plug PID IFNAME ADDR/LEN: a veth from machine PID to the bridge rehab-br
# (made on first use in this namespace), the LAN the machines share.
plug() {
  ip link show rehab-br >/dev/null 2>&1 || { ip link add rehab-br type bridge; ip link set rehab-br up; }
  ip link add "$2" type veth peer name "$2-b"
  ip link set "$2" netns "$1"
  ip link set "$2-b" master rehab-br up
  on "$1" ip link set lo up
  on "$1" ip addr add "$3" dev "$2"
  on "$1" ip link set "$2" up
}
