#!/usr/bin/env bash
# The platform as a clinic installs and runs it (docs/deployment.md section 4,
# "Packages"): three machines (network and mount namespaces on one bridge),
# each with its own `dpkg --root` install of only the packages it gets:
#   clinic.test      10.77.4.1  common + clinic + tools: rehab-clinic (HTTPS 8470),
#                               rehab-recorder, rehab-calibrate; rehab-cmd, rehab-review
#   home.test        10.77.4.2  common + device: rehab-device dev-1, rehab-display
#   workstation.test 10.77.4.3  common + tools: the therapist's rehab-console
# Configured by the documented manual steps: DDS-Security bundles and the web
# certificate from the installed rehab-pki, each /etc/rehablink/<unit>.env
# from the shipped .env.example. Every service is started from its installed
# unit file by run_unit below, a small stand-in for systemd (none here).
# Checks: the console on the workstation logs in over HTTPS (verified against
# the web CA), registers a patient and prescribes to dev-1; the device
# acknowledges it; a session started with rehab-cmd on the clinic host is
# stored by the recorder in the default site database, where rehab-review (a
# member of rehablink-therapists, default --db) finds it; every service stops
# on SIGTERM within its unit's stop timeout with exit 0.
#   test_three_hosts.sh BUILD_DIR VERSION
source "$(dirname "$0")/lib.sh"
build=$(cd "$1" && pwd)
version=$2
src=$(cd "$(dirname "$0")/../.." && pwd)
chmod 0711 "$LOGS"  # the services (user rehablink) reach their credentials and notify sockets below it
deb() { echo "$build/package/rehablink-$1_${version}_amd64.deb"; }
for p in common device clinic tools; do
  [[ -f $(deb $p) ]] || { echo "FAIL - $(deb $p) missing: cmake --build $build --target package"; exit 1; }
done

# ---- run_unit: a unit file's service the way systemd starts it ------------------
# run_unit MACHINE_PID UNIT_FILE LOG: reads the installed unit's [Service]
# keys and runs its ExecStart in machine MACHINE_PID in the background
# (pid in $unit_pid), with:
#   * a clean environment: PATH, HOME/USER/LOGNAME/SHELL of User=, then every
#     Environment= (in order), then every EnvironmentFile= (which override
#     them; a missing file fails the start unless it is "-"-prefixed);
#   * ExecStart's words with $VAR (split on whitespace) and ${VAR} (one word)
#     substituted from that environment;
#   * User=/Group= (resolved in the machine root's passwd and group, no
#     supplementary groups), UMask=, LimitRTPRIO=/LimitMEMLOCK= (prlimit),
#     WorkingDirectory= (default /);
#   * StateDirectory= (made under /var/lib owned by the user, mode
#     StateDirectoryMode=, default 0755; $STATE_DIRECTORY);
#   * LoadCredential=ID:PATH (PATH copied to a directory of the service's
#     user, mode 0400; $CREDENTIALS_DIRECTORY and the specifier %d);
#   * Type=notify: $NOTIFY_SOCKET, and the start waits for READY=1 within
#     TimeoutStartSec= (default 90 s), as systemctl start does.
# Not emulated: the sandboxing (Protect*, Private*, ReadOnlyPaths,
# ReadWritePaths, RestrictAddressFamilies, SystemCallFilter, capability sets,
# NoNewPrivileges, MemoryDenyWriteExecute), Restart=, WatchdogSec= (the
# WATCHDOG=1 messages are received, not enforced), supplementary groups,
# ExecStart prefixes (-@:+!, refused), specifiers other than %d and %%.
# unit_stop_timeout[UNIT] gets TimeoutStopSec= (default 90 s).
declare -A unit_stop_timeout=()
unit_pid=
unit_key() { sed -n '/^\[Service\]/,/^\[/p' "$1" | sed -n "s/^$2=//p"; }
run_unit() {
  local m=$1 root=$2 unit=$3 log=$4 f name line k v w words=() argv=() envs=() user group uid gid home umask_ wd
  f="$root/usr/lib/systemd/system/$unit.service"
  name=$unit
  [[ -f $f ]] || { fail "$unit: $f not installed"; return 1; }
  local creds="$LOGS/creds-$name" notify="$LOGS/notify-$name"
  user=$(unit_key "$f" User) group=$(unit_key "$f" Group)
  uid=$(awk -F: -v u="$user" '$1 == u {print $3}' "$root/etc/passwd")
  gid=$(awk -F: -v g="${group:-$user}" '$1 == g {print $3}' "$root/etc/group")
  home=$(awk -F: -v u="$user" '$1 == u {print $6}' "$root/etc/passwd")
  [[ -n $uid && -n $gid ]] || { fail "$unit: User=$user Group=$group not in the root's passwd/group"; return 1; }
  declare -A env=([PATH]=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin [HOME]=$home [USER]=$user
    [LOGNAME]=$user [SHELL]=/usr/sbin/nologin)
  spec() { local s=${1//%%/$'\x01'}; s=${s//%d/$creds}; [[ $s != *%* ]] || { fail "$unit: unsupported specifier in '$1'"; return 1; }; printf '%s' "${s//$'\x01'/%}"; }
  # LoadCredential=
  mkdir -p "$creds"; chmod 0500 "$creds"
  while IFS= read -r line; do
    [[ -n $line ]] || continue
    k=${line%%:*} v=${line#*:}
    on "$m" cp "$v" "$creds/$k" || { fail "$unit: LoadCredential $v unreadable"; return 1; }
    chmod 0400 "$creds/$k"
  done < <(unit_key "$f" LoadCredential)
  chown -R "$uid:$gid" "$creds"
  env[CREDENTIALS_DIRECTORY]=$creds
  # StateDirectory=
  v=$(unit_key "$f" StateDirectory)
  if [[ -n $v ]]; then
    on "$m" install -d -o "$uid" -g "$gid" -m "$(unit_key "$f" StateDirectoryMode | grep . || echo 0755)" "/var/lib/$v"
    env[STATE_DIRECTORY]=/var/lib/$v
  fi
  while IFS= read -r line; do
    [[ -n $line ]] || continue
    line=$(spec "$line") || return 1
    for w in $line; do env[${w%%=*}]=${w#*=}; done   # unquoted assignments only (all the units have)
  done < <(unit_key "$f" Environment)
  while IFS= read -r v; do
    [[ -n $v ]] || continue
    local optional=0; [[ $v == -* ]] && { optional=1; v=${v#-}; }
    if ! on "$m" test -r "$v"; then
      ((optional)) && continue
      fail "$unit: EnvironmentFile $v missing (systemd would not start it)"; return 1
    fi
    while IFS= read -r line; do
      [[ $line =~ ^[[:space:]]*(#|$) ]] && continue
      k=${line%%=*} v=${line#*=}
      [[ $v =~ ^\"(.*)\"$ || $v =~ ^\'(.*)\'$ ]] && v=${BASH_REMATCH[1]}
      env[$k]=$v
    done < <(on "$m" cat "$v")
  done < <(unit_key "$f" EnvironmentFile)
  if [[ $(unit_key "$f" Type) == notify ]]; then
    rm -f "$notify"
    python3 - "$notify" >"$notify.msgs" <<'PY' &
import os, socket, sys
s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
s.bind(sys.argv[1]); os.chmod(sys.argv[1], 0o666)
while True:
    print(s.recv(4096).decode(errors="replace").replace("\n", " "), flush=True)
PY
    pids+=($!)
    for _ in $(seq 1 50); do [[ -S $notify ]] && break; sleep 0.05; done
    env[NOTIFY_SOCKET]=$notify
  fi
  # ExecStart=
  line=$(unit_key "$f" ExecStart)
  [[ $line == [-@:+!]* ]] && { fail "$unit: ExecStart prefix not emulated: $line"; return 1; }
  line=$(spec "$line") || return 1
  read -ra words <<<"$line"
  for w in "${words[@]}"; do
    if [[ $w =~ ^\$([A-Za-z_][A-Za-z0-9_]*)$ ]]; then
      read -ra v <<<"${env[${BASH_REMATCH[1]}]:-}"; argv+=("${v[@]}")
    else
      while [[ $w =~ \$\{([A-Za-z_][A-Za-z0-9_]*)\} ]]; do w=${w/"${BASH_REMATCH[0]}"/${env[${BASH_REMATCH[1]}]:-}}; done
      argv+=("$w")
    fi
  done
  for k in "${!env[@]}"; do envs+=("$k=${env[$k]}"); done
  local limits=()
  v=$(unit_key "$f" LimitRTPRIO)
  # A container without CAP_SYS_RESOURCE cannot raise these hard limits (systemd could).
  if [[ -n $v ]] && prlimit --rtprio="$v" true 2>/dev/null; then limits+=(--rtprio="$v")
  elif [[ -n $v ]]; then echo "note: $unit: LimitRTPRIO=$v cannot be granted on this machine (not emulated)"; fi
  v=$(unit_key "$f" LimitMEMLOCK); v=${v/infinity/unlimited}
  if [[ -n $v ]] && prlimit --memlock="$v" true 2>/dev/null; then limits+=(--memlock="$v")
  elif [[ -n $v ]]; then echo "note: $unit: LimitMEMLOCK=$v cannot be granted on this machine (not emulated)"; fi
  ((${#limits[@]})) && limits=(prlimit "${limits[@]}" --)
  umask_=$(unit_key "$f" UMask) wd=$(unit_key "$f" WorkingDirectory)
  unit_stop_timeout[$name]=$(unit_key "$f" TimeoutStopSec | grep . || echo 90)
  echo "# $unit: ${argv[*]}  (uid $uid, umask ${umask_:-0022})" >"$log"
  # nsenter itself (not the function on, whose background subshell would get
  # the SIGTERM), exec'ing down to the service: $! is the service's pid.
  nsenter --net=/proc/$m/ns/net --mount=/proc/$m/ns/mnt -- sh -c 'umask "$1"; cd "$2" && shift 2 && exec "$@"' sh "${umask_:-0022}" "${wd:-/}" \
    env -i "${envs[@]}" "${limits[@]}" setpriv --reuid "$uid" --regid "$gid" --clear-groups -- "${argv[@]}" \
    >>"$log" 2>&1 &
  unit_pid=$!; pids+=($!)
  if [[ -n ${env[NOTIFY_SOCKET]:-} ]]; then
    local t; t=$(unit_key "$f" TimeoutStartSec | grep . || echo 90)
    for _ in $(seq 1 $((t * 10))); do
      grep -q '^READY=1' "$notify.msgs" 2>/dev/null && { ok "$unit started (READY=1)"; return 0; }
      [[ -d /proc/$unit_pid ]] && [[ $(awk '{print $3}' /proc/$unit_pid/stat) != Z ]] || break
      sleep 0.1
    done
    fail "$unit sent no READY=1 (log: $(tail -3 "$log" | tr '\n' ' '))"; return 1
  fi
  sleep 0.5
  if [[ -d /proc/$unit_pid && $(awk '{print $3}' /proc/$unit_pid/stat) != Z ]]; then ok "$unit started"
  else fail "$unit exited at start (log: $(tail -3 "$log" | tr '\n' ' '))"; return 1; fi
}

# ---- three machines, each with only its packages ------------------------------
hosts=$'10.77.4.1 clinic.test\n10.77.4.2 home.test\n10.77.4.3 workstation.test'
RC=$LOGS/root-clinic RH=$LOGS/root-home RW=$LOGS/root-workstation
dpkg_root_install $RC $(deb common) $(deb clinic) $(deb tools) & i1=$!
dpkg_root_install $RH $(deb common) $(deb device) & i2=$!
dpkg_root_install $RW $(deb common) $(deb tools) & i3=$!
for n in 1:clinic 2:home 3:workstation; do
  i=i${n%%:*}; r=$LOGS/root-${n#*:}
  if wait ${!i}; then ok "${n#*:}: dpkg --root installed its packages"
  else fail "${n#*:}: dpkg --root failed: $(tail -5 $r.dpkg.log)"; finish; fi
  out=$(root_deps_ok $r) && ok "${n#*:}: every rehablink package dependency is installed" || fail "${n#*:}: $out"
done
start_machine CL $RC "$hosts"; start_machine HO $RH "$hosts"; start_machine WS $RW "$hosts"
sleep 0.3
plug $CL rehab-c 10.77.4.1/24; plug $HO rehab-h 10.77.4.2/24; plug $WS rehab-w 10.77.4.3/24
[[ $(on $WS getent hosts clinic.test) == 10.77.4.1* && $(on $HO getent hosts clinic.test) == 10.77.4.1* ]] &&
  ok "three machines on one LAN (bridge), names from their /etc/hosts" || { fail "clinic.test does not resolve"; finish; }
for m in CL HO WS; do
  out=$(on ${!m} sh -c 'ldd /usr/bin/rehab-* 2>&1 | grep "not found"' || true)
  [[ -z $out ]] && ok "$m: every installed rehab-* finds its libraries" || fail "$m: libraries not found: $out"
done

# ---- by hand, as docs/deployment.md section 4 says ------------------------------
# The CA machine (here: this namespace) issues the bundles and the web
# certificate with the installed rehab-pki.
pki=$LOGS/pki
{
  $RC/usr/bin/rehab-pki init --pki $pki --org "RehabLink three-host test" &&
  $RC/usr/bin/rehab-pki governance --pki $pki &&
  for r in clinic recorder calibrate; do $RC/usr/bin/rehab-pki identity --pki $pki --role $r || exit 1; done &&
  $RC/usr/bin/rehab-pki identity --pki $pki --role device --device-id dev-1 &&
  $RC/usr/bin/rehab-pki identity --pki $pki --role display --device-id dev-1 &&
  $RC/usr/bin/rehab-pki web --pki $pki --dns clinic.test --ip 10.77.4.1
} >$LOGS/pki.log 2>&1 && ok "rehab-pki: bundles and the web certificate" || { fail "rehab-pki: $(tail -5 $LOGS/pki.log)"; finish; }
bundle() {  # bundle ROOT SERVICE NAME: /etc/rehablink/security/SERVICE, key root-only
  local d=$1/etc/rehablink/security/$2
  install -d -m 0755 $d
  install -m 0644 $pki/identities/$3/{identity_ca.pem,cert.pem,permissions_ca.pem,governance.p7s,permissions.p7s} $d/
  install -m 0600 $pki/identities/$3/key.pem $d/
}
for s in clinic recorder calibrate; do bundle $RC $s $s; done
bundle $RH device device-dev-1; bundle $RH display display-dev-1
rl_uid=$(awk -F: '$1 == "rehablink" {print $3}' $RC/etc/passwd)
tgid=$(awk -F: '$1 == "rehablink-therapists" {print $3}' $RC/etc/group)
install -m 0644 $pki/web/clinic.test/cert.pem $RC/etc/rehablink/web/cert.pem
install -m 0600 -o $rl_uid $pki/web/clinic.test/key.pem $RC/etc/rehablink/web/key.pem
install -m 0644 $pki/web/clinic.test/ca.pem $RW/etc/rehablink/clinic-ca.pem   # the therapists' CA file
pw=$LOGS/admin.pw; head -c 18 /dev/urandom | base64 >$pw; chmod 600 $pw
install -m 0600 -o $rl_uid $pw $RC/etc/rehablink/bootstrap-admin.pw
# Env files from the shipped examples: the clinic's name, HTTPS and the first
# account for rehab-clinic; the device also names the clinic operator's
# rehab-cmd (11815), which the test uses to start the session.
envfile() {  # envfile ROOT UNIT SED_SCRIPT
  local ex=$1/usr/share/doc/rehablink/examples/$2.env.example
  [[ -f $ex ]] || { fail "$ex not installed"; return 0; }
  sed -e 's/clinic\.example\.org/clinic.test/g' -e "$3" $ex >$1/etc/rehablink/$2.env
}
envfile $RC rehab-clinic 's|^REHAB_CLINIC_ARGS=.*|& --listen 0.0.0.0 --allow-remote --allowed-host clinic.test --tls-cert /etc/rehablink/web/cert.pem --tls-key /etc/rehablink/web/key.pem --bootstrap-admin therapist --bootstrap-password-file /etc/rehablink/bootstrap-admin.pw|'
envfile $RC rehab-recorder ''
envfile $RC rehab-calibrate ''
rt=require
prlimit --rtprio=90 true 2>/dev/null || rt=none  # no SCHED_FIFO for the service user here (see run_unit)
envfile $RH rehab-device "s|^REHAB_DDS_PEERS=.*|&;clinic.test:11815|; /^REHAB_DEVICE_ARGS=/s|--rt require|--rt $rt|"
envfile $RH rehab-display ''

# ---- the services, from their units -------------------------------------------
declare -A P=()
run_unit $CL $RC rehab-calibrate $LOGS/calibrate.log && P[calibrate]=$unit_pid
run_unit $CL $RC rehab-recorder $LOGS/recorder.log && P[recorder]=$unit_pid
run_unit $CL $RC rehab-clinic $LOGS/clinic.log && P[clinic]=$unit_pid
run_unit $HO $RH rehab-device $LOGS/device.log && P[device]=$unit_pid
run_unit $HO $RH rehab-display $LOGS/display.log && P[display]=$unit_pid
((${#P[@]} == 5)) || finish
grep -q "listening on https://" $LOGS/clinic.log && ok "rehab-clinic serves HTTPS" || fail "rehab-clinic does not say https"

# ---- the therapist's workstation ----------------------------------------------
console() { on $WS env REHAB_CONSOLE_TOKEN_FILE=$LOGS/token rehab-console --server https://clinic.test:8470 \
  --ca-file /etc/rehablink/clinic-ca.pem --user therapist --password-file $pw "$@"; }
console login >$LOGS/console.log 2>&1 && ok "rehab-console on the workstation logged in over HTTPS (web CA)" ||
  { fail "console login: $(tail -3 $LOGS/console.log)"; finish; }
online=0
# Bounded in seconds, not polls: a loaded machine makes each console call slower,
# and the test must fail with its logs before CTest's timeout kills it.
t_on=$SECONDS
while ((SECONDS - t_on < 60)); do console --json devices list 2>/dev/null | grep -q '"dev-1"' && { online=1; break; }; sleep 0.2; done
((online)) && ok "the clinic sees dev-1 (secure TCP from home, $((SECONDS - t_on)) s)" || {
  fail "dev-1 did not appear at the clinic within $((SECONDS - t_on)) s (device: $(tail -3 $LOGS/device.log | tr '\n' ' '); clinic: $(tail -3 $LOGS/clinic.log | tr '\n' ' '))"
  finish; }
console patients add --id P-3H >>$LOGS/console.log 2>&1 && ok "patient P-3H registered" || fail "patients add: $(tail -2 $LOGS/console.log)"
console prescribe --patient P-3H --device-id dev-1 --file $src/tests/deploy/plans/pitcher-10.toml >>$LOGS/console.log 2>&1 ||
  fail "prescribe refused: $(tail -2 $LOGS/console.log)"
acked=0
t_ack=$SECONDS
while ((SECONDS - t_ack < 30)); do
  console --json prescriptions list 2>/dev/null | grep -qE '"delivery": ?"accepted"' && { acked=1; break; }; sleep 0.2
done
((acked)) && ok "dev-1 acknowledged the prescription (accepted)" || fail "no acknowledgement of the prescription"

# ---- a session, recorded; rehab-review on the clinic host ----------------------
# rehab-cmd as the clinic's operator (root: the clinic bundle's key is root-only).
cmd() { on $CL env REHAB_DDS_PROFILES=/usr/share/rehablink/rehab_profiles.xml REHAB_DDS_SECURITY_DIR=/etc/rehablink/security/clinic \
  REHAB_DDS_REQUIRE_SECURITY=1 REHAB_DDS_TCP_PORT=11815 "REHAB_DDS_PEERS=127.0.0.1:11812;127.0.0.1:11813;127.0.0.1:11814" \
  rehab-cmd --dds-profile rehab_wan_secure --device-id dev-1 --issuer three-host-test --timeout-s 15 "$@"; }
start_session cmd >$LOGS/cmd.log 2>&1 && ok "session started (rehab-cmd on the clinic host)" || fail "start: $(tail -2 $LOGS/cmd.log)"
# The clinic's own check says when the session reaches the site database
# ("recording": "recorded", from the recorder's reports); the recorder's secure
# link to the home can come up seconds after the clinic's. Then 3 s more.
recording="" t_rec=$SECONDS
while ((SECONDS - t_rec < 30)); do
  recording=$(console --json devices list 2>/dev/null | python3 -c 'import json,sys
d=json.load(sys.stdin); d=d.get("devices", d) if isinstance(d, dict) else d
print(next((x["recording"]["state"] for x in d if x.get("device_id", x.get("id")) == "dev-1"), ""))' 2>/dev/null || true)
  [[ $recording == recorded ]] && break; sleep 0.2
done
[[ $recording == recorded ]] && ok "the clinic sees dev-1's session recorded" ||
  fail "dev-1's session is '$recording' at the clinic after $((SECONDS - t_rec)) s, not recorded (device: $(grep -m2 -E 'refused|fault .* raised' $LOGS/device.log | tr '\n' ' ')recorder: $(grep -v '^$' $LOGS/recorder.log | tail -1))"
sleep 3
cmd stop >>$LOGS/cmd.log 2>&1 || fail "stop: $(tail -2 $LOGS/cmd.log)"
sleep 1

stop_args=()
for n in "${!P[@]}"; do stop_args+=("$n=${P[$n]}"); done
# One bound for all: the smallest stop timeout of the five units.
limit=$(printf '%s\n' "${unit_stop_timeout[@]}" | sort -n | head -1)
stop_services "$limit" "${stop_args[@]}"
for n in "${!P[@]}"; do
  [[ ${stopped_rc[$n]} == 0 ]] && ok "$n stopped on SIGTERM with exit 0 (within $limit s)" ||
    fail "$n: exit ${stopped_rc[$n]} on SIGTERM (log: $(tail -2 $LOGS/$n.log | tr '\n' ' '))"
done
# The shipped units and env examples use the current option names only.
dep=$(grep -h "deprecated" $LOGS/{calibrate,recorder,clinic,device,display}.log || true)
[[ -z $dep ]] && ok "no deprecated option in the shipped units and env files" || fail "deprecated options: $dep"
# A therapist (group rehablink-therapists) on the clinic host, default --db.
review() { on $CL setpriv --reuid 4003 --regid 4003 --groups $tgid rehab-review "$@"; }
sessions=$(review sessions --device-id dev-1 --json 2>$LOGS/review.err || true)
sid=$(python3 -c 'import json,sys
s=json.loads(sys.argv[1] or "[]"); s=s.get("sessions", s) if isinstance(s, dict) else s; print(s[-1]["session_id"] if s else "")' "$sessions")
[[ -n $sid ]] && ok "rehab-review (default site database) lists dev-1's session $sid" ||
  fail "rehab-review finds no session of dev-1: $(head -c 300 $LOGS/review.err)"
if [[ -n $sid ]]; then
  show=$(review show "$sid" 2>&1) || fail "rehab-review show: $show"
  echo "$show" | head -6 | sed 's/^/# /'
  n=$(sed -n 's/^samples recorded \([0-9]*\),.*/\1/p' <<<"$show")
  expect_gt "rehab-review show: state samples the recorder stored" "${n:-0}" 100
  grep -q "patient P-3H" <<<"$show" && ok "the session is P-3H's (the prescription's patient)" || fail "the session names no P-3H"
fi
finish
