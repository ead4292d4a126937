#!/usr/bin/env bash
# rehab-clinic's CPU with the device status stream, against a reference
# clinic that reads every device's full-rate DeviceState, in the same run:
# N simulated devices (bench_fleet, rehab_local: one host, SHM + loopback)
# publish DeviceState at --rate-hz, the recorder's DeviceStateBatch and the
# clinic's DeviceStatus (2 Hz and on a change), as rehab-device does; a
# rehab-recorder stores the batches; two clinics read the fleet at once,
# each with its own database:
#   new   rehab-clinic of --build (DeviceStatus only)
#   ref   --reference BIN: a rehab-clinic built from a revision whose clinic
#         reads DeviceState (e.g. the commit before the status topic)
# Both get the same profiles file (--build's copy of deploy/dds). CPU is
# utime+stime from /proc/PID/stat over the fleet's publishing window, in %
# of one core; one table at the end.
#
#   deploy/netns-exec tests/bench/run_bench_clinic_status.sh --reference BIN \
#       [--devices 20] [--rate-hz 100] [--seconds 60] [--build DIR (default build)] [--out DIR]
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
devices=20 rate=100 seconds=60 build=$root/build out="" reference=""
while (($#)); do
  case "$1" in
    --devices) devices=$2; shift 2 ;;
    --rate-hz) rate=$2; shift 2 ;;
    --seconds) seconds=$2; shift 2 ;;
    --build) build=$(cd "$2" && pwd); shift 2 ;;
    --reference) reference=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    -h|--help) sed -n '2,19p' "$0"; exit 0 ;;
    *) echo "run_bench_clinic_status: unknown argument $1 (see --help)" >&2; exit 1 ;;
  esac
done
[[ "${REHAB_IN_NETNS:-}" == 1 ]] || { echo "run inside deploy/netns-exec (as root)" >&2; exit 1; }
[[ -x "$reference" ]] || { echo "--reference BIN: a rehab-clinic that reads DeviceState" >&2; exit 1; }
[[ "$devices" =~ ^[0-9]+$ ]] && ((devices >= 1 && devices <= 100)) || { echo "--devices must be 1..100" >&2; exit 1; }
[[ "$seconds" =~ ^[0-9]+$ ]] && ((seconds >= 10)) || { echo "--seconds must be a whole number >= 10" >&2; exit 1; }
bin=$build/bin fleet=$build/bench/bench_fleet profiles=$build/share/rehablink/rehab_profiles.xml
for b in "$bin/rehab-clinic" "$bin/rehab-recorder" "$fleet"; do
  [[ -x "$b" ]] || { echo "missing $b (bench_fleet needs -DREHAB_BUILD_BENCHMARKS=ON)" >&2; exit 1; }
done
[[ -f "$profiles" ]] || { echo "missing $profiles" >&2; exit 1; }
out=${out:-$(mktemp -d -t rehab-bench-status.XXXXXX)}
mkdir -p "$out"
unset REHAB_DDS_SECURITY_DIR REHAB_DDS_REQUIRE_SECURITY REHAB_DISCOVERY_SERVER REHAB_DDS_PEERS REHAB_DDS_TCP_PORT REHAB_DDS_PROFILE
export REHAB_DDS_PROFILES=$profiles
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  sleep 3
  for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap cleanup EXIT
cpu_ticks() { awk '{print $14 + $15}' "/proc/$1/stat"; }

echo "# run_bench_clinic_status: $devices devices, state ${rate} Hz each, ${seconds}s, output $out"
"$bin/rehab-recorder" --db "$out/site.db" --dds-profile rehab_local >"$out/recorder.log" 2>&1 & P_REC=$!; pids+=($P_REC)
"$bin/rehab-clinic" --db "$out/new.db" --port 0 --participant-id clinic-new --dds-profile rehab_local \
  >"$out/clinic-new.log" 2>&1 & P_NEW=$!; pids+=($P_NEW)
"$reference" --db "$out/ref.db" --port 0 --participant-id clinic-ref --dds-profile rehab_local --dds-profiles-file "$profiles" \
  >"$out/clinic-ref.log" 2>&1 & P_REF=$!; pids+=($P_REF)
sleep 2
# One process per device (as run_bench_load.sh; a bench_fleet process with
# many participants of rehab_local does not get past its set-up), started
# together by a start file once every one matched the clinic side.
fleet_pids=() go=$out/go
for i in $(seq 1 "$devices"); do
  "$fleet" --devices 1 --first "$i" --seconds "$seconds" --rate-hz "$rate" --batch 10 --profile rehab_local \
    --match-timeout-s 90 --start-file "$go" >"$out/fleet-$i.log" 2>"$out/fleet-$i.err" &
  fleet_pids+=($!); pids+=($!)
done
for _ in $(seq 1 600); do
  ready=$(cat "$out"/fleet-*.log 2>/dev/null | grep -c '^READY' || true)
  ((ready == devices)) && break
  sleep 0.2
done
((ready == devices)) || { echo "$ready of $devices simulated devices got ready (see $out/fleet-*.err)" >&2; exit 1; }
touch "$go"
sleep 3  # past the start-up burst (DeviceInfo, transient-local replays)
hz=$(getconf CLK_TCK)
t0=$(date +%s.%N); n0=$(cpu_ticks $P_NEW); r0=$(cpu_ticks $P_REF); c0=$(cpu_ticks $P_REC)
sleep $((seconds - 6))
t1=$(date +%s.%N); n1=$(cpu_ticks $P_NEW); r1=$(cpu_ticks $P_REF); c1=$(cpu_ticks $P_REC)
alive() { [[ -r /proc/$1/stat ]] && [[ $(awk '{print $3}' "/proc/$1/stat") != Z ]]; }
for p in $P_NEW $P_REF $P_REC; do
  alive $p || { echo "process $p ended during the window (see $out/*.log): no figures" >&2; exit 1; }
done
for p in "${fleet_pids[@]}"; do wait "$p" || true; done
pct() { awk -v a="$1" -v b="$2" -v t0="$t0" -v t1="$t1" -v hz="$hz" 'BEGIN { printf "%.1f", 100 * (b - a) / hz / (t1 - t0) }'; }
printf '| clinic | reads | CPU %% of one core (%.0f s window) |\n|---|---|---|\n' "$(awk -v a=$t0 -v b=$t1 'BEGIN{print b-a}')"
printf '| reference | DeviceState (%s devices x %s Hz) | %s |\n' "$devices" "$rate" "$(pct $r0 $r1)"
printf '| new | DeviceStatus (%s devices x 2 Hz + changes) | %s |\n' "$devices" "$(pct $n0 $n1)"
printf '| (recorder, shared) | DeviceStateBatch | %s |\n' "$(pct $c0 $c1)"
awk '/^FLEET/ { for (i = 2; i <= NF; ++i) { split($i, kv, "="); if (kv[1] == "published" || kv[1] == "failed") sum[kv[1]] += kv[2] } }
     END { printf "fleet: %d state samples published, %d failed\n", sum["published"], sum["failed"] }' "$out"/fleet-*.log
