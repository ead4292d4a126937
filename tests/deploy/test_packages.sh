#!/usr/bin/env bash
# The Debian packages as a clinic installs them (docs/deployment.md,
# "Packages"): the four .deb files of `cmake --build BUILD --target package`
# are installed with dpkg into a throw-away root (BUILD/package/root, made
# anew; maintainer scripts run chrootless with DPKG_ROOT, so the service
# account and directories are created there), then the installed files are
# checked and run:
#   * dependencies: none on Debian's unpatched libfastrtps2.9, each on rehablink-common;
#   * the service account, the therapists' group, the directories and modes of tmpfiles.d;
#     the installed recorder writes the site database as the service user and a
#     member of rehablink-therapists reads it with rehab-review, a non-member cannot;
#   * every unit runs a binary the packages installed (systemd-analyze verify is clean);
#     every executable has its man page; rehab-clinic and rehab-recorder send
#     READY=1 to $NOTIFY_SOCKET (their units are Type=notify);
#   * each installed executable answers --version naming the patched Fast DDS it
#     loaded (rehab-pki: its release and commit), and every ELF file resolves
#     libfastrtps in the root's private lib dir;
#   * the installed rehab-clinic, started as the HTTPS docs say (--allow-remote,
#     a certificate from the installed rehab-pki), answers /api/health over
#     HTTPS with that certificate; --allow-remote without TLS is refused (exit 64).
# Leaves the root in place for test_deploy_secure_wan_installed (fixture
# packages_installed).
#   test_packages.sh BUILD_DIR VERSION FASTDDS_VERSION   (e.g. 0.1.0 2.9.1+rehab.2)
set -euo pipefail
usage="usage: test_packages.sh BUILD_DIR VERSION FASTDDS_VERSION"
build=$(cd "${1:?$usage}" && pwd)
version=${2:?$usage}
fastdds=${3:?$usage}
[[ "${REHAB_IN_NETNS:-}" == 1 ]] || { echo "run inside deploy/netns-exec" >&2; exit 1; }
failures=0
ok() { echo "ok   - $*"; }
fail() { echo "FAIL - $*"; failures=$((failures + 1)); }
pids=()
work=$(mktemp -d -t rehab-packages.XXXXXX)
cleanup() {
  local p
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  # The bind mount first: rm -rf would go through it into the installed root.
  if [[ -n ${RU:-} && $RU != "${R:-}" ]] && mountpoint -q "$RU" && ! umount "$RU"; then
    echo "FAIL - cannot unmount $RU; $work left in place" >&2
    return
  fi
  rm -rf "$work"
}
trap cleanup EXIT

debs=()
for p in common device clinic tools; do
  f="$build/package/rehablink-${p}_${version}_amd64.deb"
  [[ -f $f ]] || { echo "FAIL - $f missing: cmake --build $build --target package"; exit 1; }
  debs+=("$f")
done
# Packages older than the binaries they hold would test an old build.
if [[ "$build/bin/rehab-device" -nt "${debs[1]}" ]]; then
  fail "rehablink-device is older than build/bin/rehab-device: run cmake --build $build --target package"
fi

# ---- dependencies ---------------------------------------------------------------
for f in "${debs[@]}"; do
  name=$(dpkg-deb -f "$f" Package) deps=$(dpkg-deb -f "$f" Depends)
  if [[ $deps == *libfastrtps* ]]; then
    fail "$name depends on Debian's Fast DDS ($deps)"
  elif [[ $name != rehablink-common && $deps != *"rehablink-common (= $version)"* ]]; then
    fail "$name does not depend on rehablink-common (= $version): $deps"
  else
    ok "$name: $(du -k "$f" | cut -f1) KB, installed $(dpkg-deb -f "$f" Installed-Size) KB; depends $deps"
  fi
done

# ---- install into a throw-away root --------------------------------------------
R="$build/package/root"
rm -rf "$R"
mkdir -p "$R/etc" "$R/var/lib/dpkg/info" "$R/var/lib/dpkg/updates" "$R/var/lib/dpkg/triggers"
: >"$R/var/lib/dpkg/status"
# --force-depends: the root's dpkg database knows none of Debian's libraries
# (the host's are used: the checks below run the binaries with them).
if dpkg --root="$R" --force-script-chrootless --force-depends --log=/dev/null -i "${debs[@]}" \
    >"$work/dpkg.log" 2>&1; then
  ok "dpkg --root installed the four packages"
else
  fail "dpkg --root failed:"; grep -v "depends on\|is not installed" "$work/dpkg.log" | tail -20
  exit 1
fi
status=$(dpkg-query --admindir="$R/var/lib/dpkg" -W -f='${Package} ${Status}\n' | grep -vc "install ok installed" || true)
((status == 0)) || fail "packages not configured: $(dpkg-query --admindir="$R/var/lib/dpkg" -W -f='${Package} ${Status}\n')"

# ---- service account, directories ------------------------------------------------
uid=$(awk -F: '$1 == "rehablink" {print $3}' "$R/etc/passwd" 2>/dev/null || true)
gid=$(awk -F: '$1 == "rehablink" {print $3}' "$R/etc/group" 2>/dev/null || true)
tgid=$(awk -F: '$1 == "rehablink-therapists" {print $3}' "$R/etc/group" 2>/dev/null || true)
if [[ -n $uid && -n $gid && -n $tgid ]]; then
  ok "sysusers.d: user rehablink ($uid), groups rehablink ($gid), rehablink-therapists ($tgid)"
else
  fail "sysusers.d did not create rehablink and rehablink-therapists (uid '$uid', gids '$gid' '$tgid')"
fi
check_path() {  # PATH MODE UID GID (numeric, as in the root's passwd)
  local got
  got=$(stat -c '%a %u %g' "$R$1" 2>/dev/null || echo missing)
  if [[ $got == "$2 $3 $4" ]]; then ok "$1: $got"; else fail "$1: '$got', expected '$2 $3 $4'"; fi
}
check_path /etc/rehablink 755 0 0
check_path /etc/rehablink/web 750 0 "$gid"
check_path /var/lib/rehablink 755 0 0
check_path /var/lib/rehablink/clinic 700 "$uid" "$gid"
check_path /var/lib/rehablink/site 2750 "$uid" "$tgid"
check_path /var/lib/rehablink/site/site.db 640 "$uid" "$tgid"

# ---- the site database: written by the service user, read by a therapist -------
# The installed recorder as the service account (umask 077, as under its unit)
# on the database tmpfiles.d made; rehab-review as a member of
# rehablink-therapists (and as a user outside it) while it runs.
# Those users must reach the root: in a checkout below a directory only root
# may enter (mktemp -d makes 0700) they cannot, so the same tree is then
# bind-mounted where they can, in this test's private mount namespace
# (deploy/netns-exec; never in the host's).
RU=$R
if ! setpriv --reuid 4003 --regid 4003 --clear-groups test -x "$R/usr/bin"; then
  if [[ $(readlink /proc/self/ns/mnt) == "$(readlink /proc/1/ns/mnt)" ]]; then
    echo "FAIL - other users cannot reach $R, and this is not a private mount namespace: run it with deploy/netns-exec"
    exit 1
  fi
  RU=$work/root
  mkdir "$RU" && chmod 0711 "$work" && chmod 0755 "$RU" && mount --bind "$R" "$RU"
fi
site="$RU/var/lib/rehablink/site/site.db"
(umask 077; exec setpriv --reuid "$uid" --regid "$gid" --clear-groups "$RU/usr/bin/rehab-recorder" --db "$site") \
  >"$work/recorder.log" 2>&1 &
rec=$!; pids+=($rec)
for _ in $(seq 1 50); do [[ -e "$site-wal" && -e "$site-shm" ]] && break; sleep 0.2; done
got=$( (stat -c '%a %u %g' "$site" "$site-wal" "$site-shm" 2>&1 || true) | sort -u | tr '\n' ' ')
if [[ $got == "640 $uid $tgid " ]]; then ok "the recorder's site.db, -wal and -shm: $got"
else fail "site.db, -wal, -shm while the recorder writes: '$got', expected '640 $uid $tgid'"; cat "$work/recorder.log"; fi
if out=$(setpriv --reuid 4003 --regid 4003 --groups "$tgid" "$RU/usr/bin/rehab-review" sessions --db "$site" 2>&1) &&
   [[ $out == *"session(s)"* ]]; then
  ok "a therapist (group rehablink-therapists) reads the site database beside the running recorder"
else
  fail "a therapist cannot read the site database: $out"
fi
if setpriv --reuid 4004 --regid 4004 --clear-groups "$RU/usr/bin/rehab-review" sessions --db "$site" >/dev/null 2>&1; then
  fail "a user outside rehablink-therapists read the site database"
fi
kill "$rec" 2>/dev/null || true; wait "$rec" 2>/dev/null || true

# ---- files: units, man pages, profiles ---------------------------------------------
exes=(rehab-device rehab-display rehab-clinic rehab-recorder rehab-calibrate rehab-bridge
      rehab-console rehab-review rehab-cmd rehab-kin)
for u in rehab-device rehab-display rehab-clinic rehab-recorder rehab-calibrate rehab-pki-check@; do
  f="$R/usr/lib/systemd/system/$u.service"
  [[ -f $f ]] || { fail "unit $u.service not installed"; continue; }
  exe=$(sed -n 's/^ExecStart=\([^ ]*\).*/\1/p' "$f")
  if [[ -x "$R$exe" ]]; then ok "$u.service runs $exe (installed)"; else fail "$u.service runs $exe: not installed"; fi
done
for u in rehab-clinic rehab-recorder rehab-device; do
  grep -qx 'Type=notify' "$R/usr/lib/systemd/system/$u.service" || fail "$u.service is not Type=notify"
done
# systemd's own check of the units as shipped (ExecStart moved into the root:
# verify requires the binary to exist); any message is a defect.
mkdir -p "$work/units"
for u in rehab-device rehab-display rehab-clinic rehab-recorder rehab-calibrate; do
  sed "s|^ExecStart=/usr/bin/|ExecStart=$R/usr/bin/|" "$R/usr/lib/systemd/system/$u.service" >"$work/units/$u.service"
done
if out=$(cd "$work/units" && SYSTEMD_LOG_LEVEL=notice systemd-analyze verify "$work"/units/*.service 2>&1) && [[ -z $out ]]; then
  ok "systemd-analyze verify: the five service units are clean"
else
  fail "systemd-analyze verify: $out"
fi
missing=()
for e in "${exes[@]}" rehab-pki; do
  [[ -s "$R/usr/share/man/man1/$e.1" ]] || missing+=("man1/$e.1")
  [[ -f "$R/usr/share/bash-completion/completions/$e" ]] || missing+=("completions/$e")
done
for f in usr/share/rehablink/rehab_profiles.xml usr/lib/sysusers.d/rehablink.conf usr/lib/tmpfiles.d/rehablink.conf \
         usr/bin/rehab-pki usr/share/doc/rehablink/deployment.md \
         usr/share/rehablink/web/{index.html,app.js,style.css,calibration.js,calibration.css}; do
  [[ -e "$R/$f" ]] || missing+=("$f")
done
if ((${#missing[@]})); then fail "not installed: ${missing[*]}"; else ok "man pages, completions, profiles, sysusers/tmpfiles, docs installed"; fi
# The bash completion as bash-completion loads it: subcommands and options from --help.
comp=$(PATH="$R/usr/bin:$PATH" bash -c 'source "$1"
  COMP_WORDS=(rehab-review s); COMP_CWORD=1; _rehablink; echo "${COMPREPLY[*]}"
  COMP_WORDS=(rehab-review sessions --dev); COMP_CWORD=2; _rehablink; echo "${COMPREPLY[*]}"
  COMP_WORDS=(rehab-pki ide); COMP_CWORD=1; _rehablink; echo "${COMPREPLY[*]}"' _ \
  "$R/usr/share/bash-completion/completions/rehab-review" 2>&1 || true)
if [[ $comp == $'sessions show\n--device-id\nidentity' ]]; then ok "bash completion: subcommands and options of the installed tools"
else fail "bash completion of rehab-review / rehab-pki: '$comp'"; fi

# ---- the installed binaries load the private patched Fast DDS ----------------------
private=$(realpath "$R/usr/lib/rehablink")
for e in "${exes[@]}"; do
  x="$R/usr/bin/$e"
  [[ -x $x ]] || { fail "$e not installed"; continue; }
  line=$("$x" --version 2>&1) || { fail "$e --version exited $?: $line"; continue; }
  lib=$(ldd "$x" | awk '$1 ~ /^libfastrtps\.so/ {print $3}')
  case $e in
    rehab-console | rehab-kin) want="not loaded" ;;
    *) want=$fastdds ;;
  esac
  if [[ $line != "$e $version (git "*", Fast DDS $want)" ]]; then
    fail "$e --version: '$line' (expected '$e $version (git ..., Fast DDS $want)')"
  elif [[ -n $lib && $(dirname "$(realpath "$lib")") != "$private"/fastdds-* ]]; then
    fail "$e loads $lib, not the private copy in $private"
  else
    ok "$line${lib:+ <- $(realpath "$lib")}"
  fi
done
# rehab-pki (a script): the same version line, filled in at packaging.
line=$("$R/usr/bin/rehab-pki" --version 2>&1) || fail "rehab-pki --version exited $?: $line"
[[ $line == "rehab-pki $version (git "*", Fast DDS not loaded)" ]] && ok "$line" ||
  fail "rehab-pki --version: '$line' (expected 'rehab-pki $version (git ..., Fast DDS not loaded)')"
# The dynamic loader's own account for the device (not ldd's guess).
if LD_DEBUG=libs "$R/usr/bin/rehab-device" --version 2>&1 >/dev/null |
    grep -E 'calling init: .*/libfastrtps\.so' | grep -q "$R/usr/bin/../lib/rehablink/"; then
  ok "rehab-device: the loader initialised libfastrtps from the root's lib/rehablink (LD_DEBUG)"
else
  fail "rehab-device: LD_DEBUG shows no libfastrtps from $R/usr/lib/rehablink"
fi

# ---- Type=notify: rehab-clinic and rehab-recorder tell systemd they are ready -----
# A datagram socket standing in for systemd's ($NOTIFY_SOCKET); the first
# message each sends must be READY=1, and only once it serves.
notify_of() {  # NAME ARGS...: prints what NAME sent to $NOTIFY_SOCKET within 20 s
  local name=$1 sock="$work/notify-$1" msg p; shift
  python3 - "$sock" >"$work/notify-$name.txt" <<'PY' &
import socket, sys
s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
s.bind(sys.argv[1]); s.settimeout(20)
try:
    print(s.recv(4096).decode(errors="replace"))
except socket.timeout:
    print("(nothing)")
PY
  p=$!
  for _ in $(seq 1 50); do [[ -S $sock ]] && break; sleep 0.1; done
  NOTIFY_SOCKET=$sock "$@" >"$work/notify-$name.log" 2>&1 &
  local svc=$!
  wait "$p" || true
  kill "$svc" 2>/dev/null || true; wait "$svc" 2>/dev/null || true
  cat "$work/notify-$name.txt"
}
msg=$(notify_of clinic "$R/usr/bin/rehab-clinic" --db "$work/notify.db" --port 18493)
[[ $msg == READY=1* ]] && ok "rehab-clinic notified systemd: $msg" || fail "rehab-clinic sent '$msg' to NOTIFY_SOCKET, not READY=1"
msg=$(notify_of recorder "$R/usr/bin/rehab-recorder" --db "$work/notify-site.db")
[[ $msg == READY=1* ]] && ok "rehab-recorder notified systemd: $msg" || fail "rehab-recorder sent '$msg' to NOTIFY_SOCKET, not READY=1"

# ---- rehab-clinic over HTTPS (certificate from the installed rehab-pki) ------------
pki="$work/pki"
if "$R/usr/bin/rehab-pki" init --pki "$pki" --org "RehabLink package test" >"$work/pki.log" 2>&1 &&
   "$R/usr/bin/rehab-pki" web --pki "$pki" --dns clinic.test --ip 127.0.0.1 >>"$work/pki.log" 2>&1; then
  ok "rehab-pki (installed) issued the web certificate for clinic.test"
else
  fail "rehab-pki init/web failed:"; tail -20 "$work/pki.log"
fi
web="$pki/web/clinic.test" port=18491
cat >"$work/pw" <<<"package-test-password-1"
chmod 600 "$work/pw"
"$R/usr/bin/rehab-clinic" --db "$work/clinic.db" --listen 0.0.0.0 --port $port --allow-remote \
  --allowed-host clinic.test --tls-cert "$web/cert.pem" --tls-key "$web/key.pem" \
  --bootstrap-admin admin --bootstrap-password-file "$work/pw" >"$work/clinic.log" 2>&1 &
pids+=($!)
health=""
for _ in $(seq 1 100); do
  health=$(curl -sS --max-time 2 --cacert "$web/ca.pem" --resolve "clinic.test:$port:127.0.0.1" \
           "https://clinic.test:$port/api/health" 2>/dev/null) && break
  health=""
  sleep 0.2
done
if [[ $health == *'"schema_version"'* ]] && grep -q "listening on https://" "$work/clinic.log"; then
  ok "installed rehab-clinic answers https://clinic.test:$port/api/health, verified with the web CA: ${health:0:120}"
else
  fail "no HTTPS /api/health from the installed rehab-clinic ('$health'); log:"; tail -20 "$work/clinic.log"
fi
if curl -s --max-time 2 "http://127.0.0.1:$port/api/health" 2>/dev/null | grep -q '{'; then
  fail "the HTTPS port answered plain HTTP"
fi
rc=0
"$R/usr/bin/rehab-clinic" --db "$work/clinic2.db" --listen 0.0.0.0 --port $((port + 1)) --allow-remote --dds off \
  >"$work/remote.log" 2>&1 || rc=$?
if ((rc == 64)); then ok "--allow-remote without TLS refused (exit 64): $(head -c 160 "$work/remote.log")"
else fail "--allow-remote without TLS: exit $rc, expected 64: $(head -c 300 "$work/remote.log")"; fi

if ((failures)); then echo "$failures check(s) failed"; exit 1; fi
echo "all checks passed"
