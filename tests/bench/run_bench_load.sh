#!/usr/bin/env bash
# Load benchmark: N simulated home devices (bench_fleet, one DDS
# participant and identity each) against one clinic stack over a veth pair
# between two network namespaces, with security on and off in the same
# invocation, one comparison table at the end.
#
#   flock /tmp/rehab-bench.lock deploy/netns-exec tests/bench/run_bench_load.sh \
#       [--devices 50] [--seconds 300] [--rate-hz 100] [--batch 10] [--modes secure,open] [--stagger-ms 1000] \
#       [--match-timeout-s 120 (a device not matched by then is counted, not waited for)] \
#       [--build DIR (default build)] [--out DIR] [--keep]
#
# Namespaces: "clinic" 10.77.4.1 (rehab-clinic TCP 11812 + HTTP, rehab-recorder
# 11813, rehab-calibrate serve 11814, the Discovery Server 11811 in open mode)
# and "home" 10.77.4.2 (own /dev/shm: bench_fleet). Modes:
#   secure  rehab_wan_secure: TCP, DDS-Security (PKI made here: clinic,
#           recorder, calibrate and N device identities), discovery by TCP peers
#           (Fast DDS 2.9.1 has no secure Discovery Server: docs/deployment.md section 3)
#   open    rehab_wan: TCP, no security, the Discovery Server (+ the peer
#           hint of the clinic's ports that home clients need in Fast DDS 2.9.1)
# The home participants use copies of those profiles without the shared-memory
# transport ("bench_home_*", written into OUT/profiles.xml): on the real
# network each home is its own host, and 50 participants of one process must
# not find each other through /dev/shm. BENCH_HOME_PROFILE=NAME overrides the
# home profile of the secure mode (diagnosis: e.g. rehab_wan_secure itself).
# BENCH_REJOIN_AFTER_S=S: each simulated device climbs rehab-device's
# clinic-link ladder (--clinic-silence-s S): the clinic's heartbeat writer
# matched and silent for S seconds, it recreates its readers, then its
# participant, with a doubling back-off (bench_fleet --rejoin-after-s).
# State: like rehab-device, every sample goes out as DeviceState (--rate-hz)
# and, --batch samples per message (20 ms age limit), as DeviceStateBatch,
# the stream the recorder stores; the clinic reads the devices' low-rate
# DeviceStatus. --batch 0: per-sample
# only, and the recorder runs with --per-sample-state.
# Schedule: patients are added while the fleet starts; the fleet runs a
# session per device for --seconds; every device is prescribed twice
# through the clinic's HTTP API (rehab-console), at 25 % and 65 % of the run.
# A start-up still waiting after $BENCH_STACKS_AFTER_S s (default 60) leaves
# gdb's stacks of the clinic-side processes, the Discovery Server and one
# waiting home in OUT/MODE/logs/stacks-*.txt (kept with --keep).
# Measured over the fleet's publishing window:
#   recorder: published (fleet) vs stored (the session's state_samples rows and sample_blocks) vs
#     lost (the gaps the recorder recorded); silent = published - stored - lost
#   prescription: issued (clinic.db) -> received by the device (fleet, same
#     clock) and -> acknowledgement stored by the clinic (delivery.acked_utc_ns)
#   CPU: utime+stime from /proc/PID/stat over the window (% of one core);
#     peak RSS: VmHWM; the fleet reports its own (getrusage)
#   the longest silence of the clinic's heartbeat at any device (rehab-device
#     trips clinic_link_lost at 1 s)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
devices=50 seconds=300 rate=100 batch=10 modes=secure,open build=$root/build out="" keep=0 stagger_ms=1000 match_timeout=120
stacks_after=${BENCH_STACKS_AFTER_S:-60}
while (($#)); do
  case "$1" in
    --devices) devices=$2; shift 2 ;;
    --seconds) seconds=$2; shift 2 ;;
    --rate-hz) rate=$2; shift 2 ;;
    --batch) batch=$2; shift 2 ;;
    --modes) modes=$2; shift 2 ;;
    --stagger-ms) stagger_ms=$2; shift 2 ;;
    --match-timeout-s) match_timeout=$2; shift 2 ;;
    --build) build=$(cd "$2" && pwd); shift 2 ;;
    --out) out=$2; shift 2 ;;
    --keep) keep=1; shift ;;
    -h|--help) sed -n '2,40p' "$0"; exit 0 ;;
    *) echo "run_bench_load: unknown argument $1 (see --help)" >&2; exit 1 ;;
  esac
done
[[ "$devices" =~ ^[0-9]+$ ]] && ((devices >= 1 && devices <= 500)) || { echo "--devices must be 1..500" >&2; exit 1; }
[[ "$seconds" =~ ^[0-9]+$ ]] && ((seconds >= 10)) || { echo "--seconds must be a whole number >= 10" >&2; exit 1; }
[[ "$batch" =~ ^[0-9]+$ ]] && ((batch <= 64)) || { echo "--batch must be 0..64 samples" >&2; exit 1; }
[[ "${REHAB_IN_NETNS:-}" == 1 ]] || { echo "run inside deploy/netns-exec (as root)" >&2; exit 1; }
bin=$build/bin fleet_bin=$build/bench/bench_fleet
for b in "$bin/rehab-clinic" "$bin/rehab-recorder" "$bin/rehab-calibrate" "$bin/rehab-console" "$fleet_bin"; do
  [[ -x "$b" ]] || { echo "missing $b (build it; bench_fleet needs -DREHAB_BUILD_BENCHMARKS=ON)" >&2; exit 1; }
done
command -v fastdds >/dev/null || { echo "fastdds not found (fastdds-tools)" >&2; exit 1; }
out=${out:-$(mktemp -d -t rehab-bench-load.XXXXXX)}
mkdir -p "$out"
unset REHAB_DDS_SECURITY_DIR REHAB_DDS_REQUIRE_SECURITY REHAB_DISCOVERY_SERVER REHAB_DDS_PEERS REHAB_DDS_TCP_PORT \
  REHAB_DDS_PROFILE ROS_DISCOVERY_SERVER
echo "# run_bench_load: $devices devices, ${seconds}s, state ${rate} Hz per device, batches of $batch, modes $modes, output $out"
echo "# $(date -u +%FT%TZ) $(uptime)"

# ---- PKI (reused from an earlier run into the same --out)
pki=$out/pki
if [[ ! -d "$pki/identities/device-fleet-$(printf %03d "$devices")" ]]; then
  rm -rf "$pki"
  t0=$(date +%s)
  "$root/deploy/security/rehab-pki" init --pki "$pki" >/dev/null
  "$root/deploy/security/rehab-pki" governance --pki "$pki" >/dev/null
  for r in clinic recorder calibrate; do "$root/deploy/security/rehab-pki" identity --pki "$pki" --role $r >/dev/null; done
  for i in $(seq 1 "$devices"); do
    "$root/deploy/security/rehab-pki" identity --pki "$pki" --role device --device-id "fleet-$(printf %03d "$i")" >/dev/null
  done
  echo "# PKI: $((devices + 3)) identities in $(( $(date +%s) - t0 )) s"
fi

# ---- profiles: the deployment's, plus home copies without shared memory
profiles=$out/profiles.xml
python3 - "$root/deploy/dds/rehab_profiles.xml" "$profiles" <<'PY'
import copy, sys, xml.etree.ElementTree as ET
ns = "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"
ET.register_namespace("", ns)
tree = ET.parse(sys.argv[1])
profiles = tree.getroot().find(f"{{{ns}}}profiles")
for p in list(profiles.findall(f"{{{ns}}}participant")):
    name = p.get("profile_name")
    if name not in ("rehab_wan", "rehab_wan_secure"):
        continue
    home = copy.deepcopy(p)
    home.set("profile_name", name.replace("rehab_", "bench_home_"))
    ut = home.find(f"{{{ns}}}rtps/{{{ns}}}userTransports")
    for t in list(ut):
        if t.text == "rehab_shm":
            ut.remove(t)
    profiles.append(home)
tree.write(sys.argv[2], xml_declaration=True, encoding="UTF-8")
PY
export REHAB_DDS_PROFILES=$profiles

C=10.77.4.1
ns_pids=()
kill_ns() {  # every process in the network namespace of anchor $1
  local ns p
  ns=$(readlink "/proc/$1/ns/net" 2>/dev/null) || return 0
  for p in /proc/[0-9]*; do
    [[ "$(readlink "$p/ns/net" 2>/dev/null)" == "$ns" ]] && kill -9 "${p#/proc/}" 2>/dev/null
  done
  return 0
}
cleanup() {
  local p
  for p in "${ns_pids[@]}"; do kill_ns "$p"; kill -9 "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap cleanup EXIT

cpu_ticks() {  # utime+stime of PID in clock ticks
  awk '{sub(/^.*\) /, ""); print $12 + $13}' "/proc/$1/stat" 2>/dev/null || echo 0
}
hwm_kb() { awk '/^VmHWM:/{print $2}' "/proc/$1/status" 2>/dev/null || echo 0; }
ns_pid_of() {  # ns_pid_of ANCHOR COMM: the first process named COMM in the anchor's namespace
  local ns p
  ns=$(readlink "/proc/$1/ns/net")
  for p in /proc/[0-9]*; do
    [[ "$(readlink "$p/ns/net" 2>/dev/null)" == "$ns" && "$(cat "$p/comm" 2>/dev/null)" == "$2"* ]] && { echo "${p#/proc/}"; return 0; }
  done
  return 1
}

# dump_stacks DIR PID...: every thread's stack of each PID (gdb), in DIR/stacks-COMM-PID.txt.
dump_stacks() {
  local dir=$1 p; shift
  command -v gdb >/dev/null || { echo "# start-up stalled; no gdb for stacks"; return 0; }
  for p in "$@"; do
    [[ -n $p && -d /proc/$p ]] || continue
    gdb -p "$p" -batch -ex "thread apply all bt" >"$dir/stacks-$(cat /proc/$p/comm)-$p.txt" 2>&1 || true
  done
  echo "# start-up stalled: stacks in $dir/stacks-*.txt"
}
# first_waiting_fleet DIR PID...: the first fleet process not READY yet.
first_waiting_fleet() {
  local dir=$1 i=0 p; shift
  for p in "$@"; do
    i=$((i + 1))
    grep -q '^READY' "$dir/fleet-$i.out" 2>/dev/null || { echo "$p"; return 0; }
  done
}

run_mode() {
  local mode=$1
  local d=$out/$mode
  rm -rf "$d"; mkdir -p "$d/logs"
  local L=$d/logs
  unshare --net sleep $((seconds + 900)) & local CL=$!
  unshare --net --mount --propagation private sh -c "mount -t tmpfs rehab-home-shm /dev/shm && exec sleep $((seconds + 900))" & local HO=$!
  ns_pids+=($CL $HO)
  sleep 0.3
  ip link add rehab-bc type veth peer name rehab-bh
  ip link set rehab-bc netns $CL
  ip link set rehab-bh netns $HO
  local inC="nsenter --net=/proc/$CL/ns/net" inH="nsenter --net=/proc/$HO/ns/net --mount=/proc/$HO/ns/mnt"
  $inC ip link set lo up; $inC ip addr add $C/24 dev rehab-bc; $inC ip link set rehab-bc up
  $inH ip link set lo up; $inH ip addr add 10.77.4.2/24 dev rehab-bh; $inH ip link set rehab-bh up

  local prof home_prof sec_clinic="" sec_rec="" sec_cal="" fleet_pki=() ds_env=""
  # One direction only between listening participants (docs/deployment.md section 3).
  local peers_c="$C:11813;$C:11814" peers_r="$C:11814" peers_k=""
  if [[ $mode == secure ]]; then
    prof=rehab_wan_secure home_prof=${BENCH_HOME_PROFILE:-bench_home_wan_secure}
    sec_clinic="REHAB_DDS_SECURITY_DIR=$pki/identities/clinic" sec_rec="REHAB_DDS_SECURITY_DIR=$pki/identities/recorder"
    sec_cal="REHAB_DDS_SECURITY_DIR=$pki/identities/calibrate"
    fleet_pki=(--pki "$pki")
  else
    prof=rehab_wan home_prof=bench_home_wan
    ds_env="REHAB_DISCOVERY_SERVER=$C:11811"
    $inC env REHAB_DISCOVERY_LISTEN=$C:11811 "$root/deploy/dds/rehab-discovery-server" >$L/discovery.log 2>&1 &
  fi
  local pw=$d/pw; head -c 18 /dev/urandom | base64 >$pw; chmod 600 $pw
  export REHAB_SERVER=http://127.0.0.1:18473 REHAB_USER=bench-therapist REHAB_CONSOLE_TOKEN_FILE=$d/token
  $inC env $sec_clinic $ds_env REHAB_DDS_TCP_PORT=11812 REHAB_DDS_PEERS="$peers_c" "$bin/rehab-clinic" --db $d/clinic.db \
    --port 18473 --dds-profile $prof --bootstrap-admin $REHAB_USER --bootstrap-password-file $pw >$L/clinic.log 2>&1 &
  local P_CLINIC=$!
  # The recorder stores the batches; with --batch 0 the fleet sends per-sample state only.
  local rec_state=()
  ((batch > 0)) || rec_state=(--per-sample-state)
  $inC env $sec_rec $ds_env REHAB_DDS_TCP_PORT=11813 REHAB_DDS_PEERS="$peers_r" "$bin/rehab-recorder" --db $d/site.db \
    --dds-profile $prof --stats-s 30 "${rec_state[@]}" >$L/recorder.log 2>&1 &
  local P_REC=$!
  $inC env $sec_cal $ds_env REHAB_DDS_TCP_PORT=11814 REHAB_DDS_PEERS="$peers_k" "$bin/rehab-calibrate" serve \
    --dds-profile $prof --quiet >$L/calibrate.log 2>&1 &
  local P_CAL=$!
  console() { $inC "$bin/rehab-console" --password-file $pw "$@"; }
  for _ in $(seq 1 100); do $inC curl -fsS $REHAB_SERVER/api/health >/dev/null 2>&1 && break; sleep 0.2; done
  console login >/dev/null

  local t_fleet
  t_fleet=$(date +%s.%N)
  # One process per simulated device (see bench_fleet.cpp), started together
  # by a start file once all of them matched the clinic side.
  local fleet_pids=() go=$d/go
  for i in $(seq 1 "$devices"); do
    $inH env $ds_env REHAB_DDS_PEERS="$C:11812;$C:11813;$C:11814" "$fleet_bin" --devices 1 --first $i --seconds $seconds \
      --rate-hz $rate --batch $batch --rejoin-after-s ${BENCH_REJOIN_AFTER_S:-0} --profile $home_prof "${fleet_pki[@]}" --match-timeout-s $match_timeout --start-file $go \
      >$L/fleet-$i.out 2>$L/fleet-$i.err &
    fleet_pids+=($!)
    # Homes come online over time (--stagger-ms). All 50 secure participants
    # at once deadlocked Fast DDS 2.9.1's TCP transport here: every receive
    # thread of the clinic services waited on the receiver's mutex held by a
    # thread blocked in a full-socket sendmsg of a handshake resend, so no
    # socket was read (docs/deployment.md section 10).
    ((stagger_ms > 0)) && sleep "$(printf '%d.%03d' $((stagger_ms / 1000)) $((stagger_ms % 1000)))"
  done
  for i in $(seq 1 "$devices"); do console patients add --id "P-fleet-$(printf %03d "$i")" >/dev/null; done
  local ready=0 waited=0 unmatched=0
  while ((ready + unmatched < devices)); do
    # The live processes first, then those that said they timed out: one that
    # says so and exits in between is counted twice, never missed.
    local alive=0; for p in "${fleet_pids[@]}"; do kill -0 $p 2>/dev/null && alive=$((alive + 1)); done
    ready=$(cat $L/fleet-*.out 2>/dev/null | grep -c '^READY' || true)
    # A device whose clinic-side endpoints did not all match in time exits 6 and is counted.
    unmatched=$(grep -l "did not match within" $L/fleet-*.err 2>/dev/null | wc -l)
    ((alive + unmatched >= devices)) || { echo "# $mode: $((devices - alive)) fleet process(es) exited before READY: $(cat $L/fleet-*.err | grep -v '^$' | tail -2)"; kill_ns $CL; kill_ns $HO; return 1; }
    (( ++waited % 15 == 0 )) && echo "# $mode: $ready of $devices devices matched after $waited s"
    # A start-up that stalls leaves the evidence: the stacks of every
    # clinic-side process and of one home still waiting, once.
    ((waited == stacks_after && ready + unmatched < devices)) && dump_stacks "$L" $P_CLINIC $P_REC $P_CAL \
      "$( [[ $mode == open ]] && ns_pid_of $CL fast-discovery || true)" "$(first_waiting_fleet "$L" "${fleet_pids[@]}")"
    sleep 1
  done
  touch $go
  local setup_s
  setup_s=$(python3 -c "import time; print(round(time.time() - $t_fleet, 1))")
  local DS_PID=""
  [[ $mode == open ]] && DS_PID=$(ns_pid_of $CL fast-discovery || true)
  declare -A c0
  local names=(clinic recorder calibrate discovery) pids=($P_CLINIC $P_REC $P_CAL ${DS_PID:-0})
  local t0; t0=$(date +%s.%N)
  for k in 0 1 2 3; do c0[$k]=$(cpu_ticks ${pids[$k]}); done
  echo "# $mode: fleet ready after ${setup_s} s; publishing for ${seconds} s"

  # Two prescription rounds, at 25 % and 65 % of the run.
  local start_s; start_s=$(date +%s)
  for frac in 25 50 65; do
    sleep $(( start_s + seconds * frac / 100 - $(date +%s) > 0 ? start_s + seconds * frac / 100 - $(date +%s) : 0 ))
    if ((frac == 50)); then
      # The clinic's view at mid-run: which devices it sees recorded (the
      # recorder's progress reports against the state it receives itself).
      console --json devices list >$d/devices-mid.json 2>>$L/prescribe.log || true
      continue
    fi
    for i in $(seq 1 "$devices"); do
      local id; id=$(printf %03d "$i")
      console prescribe --patient "P-fleet-$id" --device-id "fleet-$id" --file "$here/../deploy/plans/pitcher-10.toml" >>$L/prescribe.log 2>&1 ||
        echo "prescribe fleet-$id failed" >>$L/prescribe.log
    done
    echo "# $mode: prescribed round at ${frac} %"
  done
  while (( $(cat $L/fleet-*.out 2>/dev/null | grep -c '^FLEET' || true) < devices )); do
    local alive=0; for p in "${fleet_pids[@]}"; do kill -0 $p 2>/dev/null && alive=$((alive + 1)); done
    ((alive > 0)) || break
    sleep 0.5
  done
  local t1; t1=$(date +%s.%N)
  local rows=()
  for k in 0 1 2 3; do
    local p=${pids[$k]}
    if [[ $p == 0 ]]; then rows+=("${names[$k]} - -"); continue; fi
    rows+=("${names[$k]} $(( $(cpu_ticks $p) - ${c0[$k]} )) $(hwm_kb $p)")
  done
  printf '%s\n' "${rows[@]}" >$d/cpu.txt
  echo "window $t0 $t1 $(getconf CLK_TCK)" >>$d/cpu.txt
  for p in "${fleet_pids[@]}"; do wait $p || echo "# $mode: a fleet process exited with $?"; done
  cat $L/fleet-*.out >$L/fleet.out
  sleep 2  # the recorder's last commit of the session tail
  # Bounded stop: a service still up 30 s after SIGTERM is reported and killed.
  for p in $P_CLINIC $P_CAL $P_REC ${DS_PID}; do kill -TERM $p 2>/dev/null || true; done
  local end=$(( $(date +%s) + 30 )) k rc
  for k in 0 1 2; do
    local p=${pids[$k]}
    while [[ "$(awk '{print $3}' /proc/$p/stat 2>/dev/null || echo gone)" != @(Z|gone) ]] && (( $(date +%s) < end )); do sleep 0.2; done
    if [[ "$(awk '{print $3}' /proc/$p/stat 2>/dev/null || echo gone)" != @(Z|gone) ]]; then
      echo "# $mode: ${names[$k]} still running 30 s after SIGTERM: killed"; kill -9 $p 2>/dev/null || true
    fi
    rc=0; wait $p 2>/dev/null || rc=$?
    echo "${names[$k]} $rc" >>$d/exit.txt
  done
  kill_ns $CL; kill_ns $HO
  echo "# $mode: done"
}

IFS=, read -r -a mode_list <<<"$modes"
for m in "${mode_list[@]}"; do
  [[ $m == secure || $m == open ]] || { echo "unknown mode $m (secure, open)" >&2; exit 1; }
  run_mode $m || echo "# $m: FAILED (logs in $out/$m/logs)"
done

python3 - "$out" "$devices" "$seconds" "$rate" "${mode_list[@]}" <<'PY'
import os, re, sqlite3, statistics, sys
out, n, secs, rate = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
modes = sys.argv[5:]
def kv(line):
    return dict(x.split("=", 1) for x in line.split()[1:] if "=" in x)
def pct(v, q):
    if not v: return None
    v = sorted(v); i = min(len(v) - 1, max(0, int(round(q / 100 * (len(v) - 1)))))
    return v[i]
res = {}
for m in modes:
    d = os.path.join(out, m); r = {}
    fo = os.path.join(d, "logs", "fleet.out")
    if not os.path.exists(fo): continue
    lines = open(fo).read().splitlines()
    dev = {kv(l)["device"]: kv(l) for l in lines if l.startswith("DEVICE ")}
    fl = [kv(l) for l in lines if l.startswith("FLEET ")]
    fleet = {"failed": sum(int(f["failed"]) for f in fl), "skipped_ticks": sum(int(f["skipped_ticks"]) for f in fl),
             "cpu_s": sum(float(f["cpu_s"]) for f in fl), "wall_s": max([float(f["wall_s"]) for f in fl] or [0]),
             "maxrss_kb": sum(int(f["maxrss_kb"]) for f in fl), "max_rss_one": max([int(f["maxrss_kb"]) for f in fl] or [0]),
             "max_late_ms": max([float(f["max_late_ms"]) for f in fl] or [0])}
    ready = {"setup_s": max([float(kv(l)["setup_s"]) for l in lines if l.startswith("READY ")] or [0])}
    r["devices fully matched (others never published)"] = f"{sum(1 for l in lines if l.startswith('READY '))} of {n}"
    rx = {}
    for l in lines:
        if l.startswith("RX "):
            k = kv(l); rx[(k["prescription"], int(k["version"]))] = (k["device"], int(k["utc"]))
    published = sum(int(v["published"]) for v in dev.values())
    r["published"] = published
    r["fleet failed writes"] = int(fleet.get("failed", 0))
    r["fleet failed batch writes"] = sum(int(v.get("batch_failed", 0)) for v in dev.values())
    r["fleet rejoins (BENCH_REJOIN_AFTER_S)"] = sum(int(f.get("rejoins", 0)) for f in fl)
    r["fleet reader recreations / recoveries"] = "%d / %d" % (sum(int(f.get("reader_recreations", 0)) for f in fl),
                                                             sum(int(f.get("recoveries", 0)) for f in fl))
    r["fleet skipped ticks"] = int(fleet.get("skipped_ticks", 0))
    stored = lost = gaps = 0; silent_devices = 0; worst = 0.0
    if os.path.exists(os.path.join(d, "site.db")):
        db = sqlite3.connect(os.path.join(d, "site.db"))
        for did, v in dev.items():
            row = db.execute("select s.id, s.samples_lost, s.gaps from sessions s where s.device_id=? and s.session_id=?",
                             (did, "S-" + did)).fetchone()
            if row is None:
                silent_devices += 1; worst = max(worst, 100.0); continue
            # Rows (the row format) plus the samples of the session's compressed blocks (the default).
            st = db.execute("select count(*) from state_samples where session_ref=?", (row[0],)).fetchone()[0]
            st += db.execute("select coalesce(sum(samples),0) from sample_blocks where session_ref=?",
                             (row[0],)).fetchone()[0]
            stored += st; lost += row[1]; gaps += row[2]
            p = int(v["published"])
            worst = max(worst, 100.0 * (p - st) / p if p else 0.0)
    r["stored"] = stored
    r["lost (recorded gaps)"] = lost
    r["gap rows"] = gaps
    r["silent (published-stored-lost)"] = published - stored - lost
    r["stored %"] = round(100.0 * stored / published, 3) if published else 0
    r["worst device not stored %"] = round(worst, 3)
    r["devices without a session"] = silent_devices
    # The clinic's recording state of each fleet device at mid-run.
    mid = os.path.join(d, "devices-mid.json")
    if os.path.exists(mid):
        import json
        try:
            ds = json.load(open(mid)).get("devices", [])
            states = {}
            for x in ds:
                if x.get("id") in dev:
                    st = (x.get("recording") or {}).get("state", "none")
                    states[st] = states.get(st, 0) + 1
            r["clinic recording state at mid-run"] = ", ".join(f"{k} {v}" for k, v in sorted(states.items())) or "-"
        except ValueError:
            r["clinic recording state at mid-run"] = "unreadable"
    # prescriptions
    lat_rx, lat_ack, issued_n, acked_n = [], [], 0, 0
    cdb = os.path.join(d, "clinic.db")
    if os.path.exists(cdb):
        db = sqlite3.connect(cdb)
        # acked_utc_ns stays when a later version supersedes an accepted one.
        for pid, ver, issued, state, acked in db.execute(
                "select v.prescription_id, v.version, v.issued_utc_ns, d.state, d.acked_utc_ns from prescription_versions v "
                "join delivery d on d.prescription_id=v.prescription_id and d.version=v.version"):
            issued_n += 1
            if (pid, ver) in rx: lat_rx.append((rx[(pid, ver)][1] - issued) / 1e6)
            if acked > 0 and state != "rejected":
                acked_n += 1; lat_ack.append((acked - issued) / 1e6)
    r["prescriptions issued"] = issued_n
    r["received by the device"] = len(lat_rx)
    r["acknowledged (accepted, some later superseded)"] = acked_n
    for name, v in (("issue->device ms", lat_rx), ("issue->ack stored ms", lat_ack)):
        r[name + " p50/p99/max"] = "/".join("-" if x is None else f"{x:.0f}" for x in (pct(v, 50), pct(v, 99), max(v) if v else None))
    hb = [float(v["hb_max_gap_ms"]) for v in dev.values()]
    r["clinic heartbeat max gap ms"] = f"{max(hb):.0f}" if hb else "-"
    # rehab-device trips clinic_link_lost after 1 s without the clinic's heartbeat.
    r["devices with a heartbeat silence > 1 s"] = sum(1 for g in hb if g > 1000.0)
    # "Deaf": at most one heartbeat heard in the whole run; with the clinic's writers still matched at the end?
    deaf = [v for v in dev.values() if int(v.get("hb", 0)) <= 1]
    r["deaf devices (<= 1 heartbeat): hb writer matched / alive / prescription writer matched"] = (
        f"{len(deaf)}: " + "/".join(str(sum(1 for v in deaf if int(v.get(k, 0)) > 0)) for k in ("hb_writers", "hb_alive", "rx_writers"))
        if deaf else "0")
    r["slowest device setup to matched s"] = ready.get("setup_s", "-")
    # CPU and memory
    cpu = os.path.join(d, "cpu.txt")
    if os.path.exists(cpu):
        cl = open(cpu).read().splitlines()
        _, t0, t1, tck = cl[-1].split(); win = float(t1) - float(t0); tck = float(tck)
        for l in cl[:-1]:
            name, ticks, hwm = l.split()
            r[f"{name} CPU % / peak RSS MB"] = "n/a" if ticks == "-" else f"{100 * int(ticks) / tck / win:.1f} / {int(hwm) / 1024:.0f}"
        fw = float(fleet.get("wall_s", 0) or 0)
        if fw:
            r["fleet CPU % / peak RSS MB (all processes)"] = f"{100 * float(fleet['cpu_s']) / fw:.1f} / {int(fleet['maxrss_kb']) / 1024:.0f}"
            r["fleet peak RSS MB of one device"] = f"{int(fleet['max_rss_one']) / 1024:.0f}"
            r["fleet publisher max lateness ms"] = f"{fleet['max_late_ms']:.0f}"
    ex = os.path.join(d, "exit.txt")
    if os.path.exists(ex):
        r["service exit codes (clinic, recorder, calibrate)"] = ", ".join(l.split()[1] for l in open(ex).read().splitlines())
    res[m] = r
keys = []
for r in res.values():
    for k in r:
        if k not in keys: keys.append(k)
print(f"\n## Load benchmark: {n} devices, {secs} s, DeviceState {rate:g} Hz per device (+ batches for the recorder)")
print("| metric | " + " | ".join(res) + " |")
print("|---|" + "---|" * len(res))
for k in keys:
    print(f"| {k} | " + " | ".join(str(res[m].get(k, "-")) for m in res) + " |")
PY
[[ $keep == 1 ]] || find "$out" -name '*.db*' -delete
echo "# $(date -u +%FT%TZ) $(uptime)"
